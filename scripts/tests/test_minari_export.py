"""scripts/export/to_minari.py on a freshly collected beed version: `minari.load_dataset` reads
it, and its episodes (count, lengths, actions, rewards, the T + 1 observations with the final
one last, truncation at the end) equal the version's, read independently with pyarrow. A
version without final observations is refused with the reason. Needs the release `beed`
(cargo build --release) or $BEED_BIN."""
import glob
import io
import os
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BEED = os.environ.get("BEED_BIN", os.path.join(ROOT, "target", "release", "beed"))
EXPORT = os.path.join(ROOT, "scripts", "export", "to_minari.py")


def collect(data, env=None):
    subprocess.run(
        [BEED, "collect", "--data-dir", str(data), "--domain", "drawer", "--preset", "tiny",
         "--method", "random", "--episodes", "3", "--episode-length", "7", "--examples", "2",
         "--dataset", "mx", "--run-id", "mx", "--seed", "4"],
        check=True, env=dict(os.environ, MUJOCO_GL="egl", **(env or {})),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    versions = sorted(glob.glob(str(data / "datasets" / "mx" / "versions" / "v*")))
    return versions[-1]


def rows(version, pattern):
    files = sorted(glob.glob(os.path.join(version, pattern)))
    return pa.concat_tables([pq.read_table(f) for f in files]).to_pylist()


def png(cell):
    """The frame, channel-first as the export stores it."""
    return np.asarray(Image.open(io.BytesIO(cell["bytes"])).convert("RGB")).transpose(2, 0, 1)


def test_minari_reads_the_export_and_it_equals_the_version(tmp_path):
    version = collect(tmp_path / "data")
    out = tmp_path / "minari"
    r = subprocess.run([sys.executable, EXPORT, version, str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "beed/drawer/mx-v" in r.stdout, r.stdout

    os.environ["MINARI_DATASETS_PATH"] = str(out)
    import minari
    (dataset_id,) = minari.list_local_datasets().keys()
    ds = minari.load_dataset(dataset_id)
    frames = rows(version, "data/*/*.parquet")
    finals = {f["episode_index"]: f for f in rows(version, "meta/final_observations/*/*.parquet")}
    episodes = rows(version, "meta/episodes/*/*.parquet")
    assert ds.total_episodes == len(episodes) == 3
    assert ds.total_steps == len(frames) == 3 * 7
    for ep, meta in zip(ds.iterate_episodes(), episodes):
        i = meta["episode_index"]
        mine = [f for f in frames if f["episode_index"] == i]
        t = len(mine)
        assert ep.id == i and len(ep) == t == meta["length"]
        np.testing.assert_array_equal(ep.actions, np.asarray([f["action"] for f in mine], np.float32))
        np.testing.assert_allclose(ep.rewards, [f["next.reward"] for f in mine], rtol=0, atol=1e-6)
        assert not ep.terminations.any()
        assert list(ep.truncations) == [False] * (t - 1) + [True]
        # T + 1 observations: the steps', then the final observation (bit-exact images).
        assert ep.observations["image"].shape == (t + 1, 3, 64, 64)
        assert ep.observations["image"].dtype == np.uint8
        for k, f in enumerate(mine):
            np.testing.assert_array_equal(ep.observations["image"][k], png(f["observation.image"]))
        last = finals[i]
        np.testing.assert_array_equal(ep.observations["image"][t], png(last["observation.image"]))
        np.testing.assert_array_equal(ep.observations["state"][t],
                                      np.asarray(last["observation.state"], np.float32))
        np.testing.assert_array_equal(ep.observations["environment_state"][t],
                                      np.asarray(last["observation.environment_state"], np.float32))
    assert ds.spec.action_space.shape == (5,)
    assert ds.spec.observation_space["state"].shape == (5,)


def test_a_version_without_final_observations_is_refused_with_the_reason(tmp_path):
    version = collect(tmp_path / "data", {"BEED_TEST_OMIT_FINAL_OBSERVATIONS": "1"})
    r = subprocess.run([sys.executable, EXPORT, version, str(tmp_path / "m")],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert "no final observation" in r.stderr and "schema 1.1" in r.stderr, r.stderr


def test_a_folder_that_is_not_a_version_is_refused(tmp_path):
    r = subprocess.run([sys.executable, EXPORT, str(tmp_path), str(tmp_path / "m")],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "not a beed dataset version" in r.stderr, r.stderr


def test_beed_export_minari_pulls_the_version_and_writes_it(tmp_path):
    """The command a user runs: `beed export minari SOURCE NAME@vN OUT` pulls the version
    (checked against its manifest), writes it, and leaves no staging folder behind; a missing
    version and a Python without the packages are clear errors."""
    data = tmp_path / "data"
    version = collect(data)
    v = os.path.basename(version)
    out = tmp_path / "out"
    r = subprocess.run([BEED, "export", "minari", str(data), f"mx@{v}", str(out),
                        "--python", sys.executable], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(out)) == ["beed"], os.listdir(out)
    os.environ["MINARI_DATASETS_PATH"] = str(out)
    import minari
    ds = minari.load_dataset(f"beed/drawer/mx-v{int(v[1:])}")
    assert ds.total_episodes == 3
    r = subprocess.run([BEED, "export", "minari", str(data), "mx@v99", str(tmp_path / "o2"),
                        "--python", sys.executable], capture_output=True, text=True)
    assert r.returncode != 0 and "no version v000099" in r.stderr, r.stderr
    r = subprocess.run([BEED, "export", "minari", str(data), "mx", str(tmp_path / "o3"),
                        "--python", "/usr/bin/python3"], capture_output=True, text=True)
    assert r.returncode != 0 and "lacks" in r.stderr, r.stderr

