"""A beed dataset version as a Minari dataset, written through Minari's own API (so the files
stay what the installed Minari reads, whatever its on-disk format becomes).

Usage: python to_minari.py VERSION_DIR OUT_DIR [--dataset-id ID]

VERSION_DIR is one version of a beed dataset (`<data>/datasets/<name>/versions/vNNNNNN`, local;
`beed pull` fetches one from a bucket). OUT_DIR becomes Minari's datasets root
(`MINARI_DATASETS_PATH`): load the result with `MINARI_DATASETS_PATH=OUT_DIR` and
`minari.load_dataset(ID)`. ID defaults to `beed/<domain>/<name>-v<N>`.

Each episode of T steps becomes one Minari episode with T actions, rewards, terminations and
truncations and T + 1 observations: the T step observations and the final observation (the
observation after the last action, `meta/final_observations/`). The observation space is a Dict
of `image` (uint8, channel-first 3×H×W, as PyTorch and d3rlpy's image encoders read it),
`state` (the proprio state, float32) and, in simulated datasets, `environment_state`
(float32); the action space is the dataset's action Box. Rewards are the
exploration rewards the collector computed (`next.reward`). beed episodes end at their length,
never in a terminal state, so `terminations` are all false and the last step of each episode
is `truncated`. Images are bit-exact: Minari 0.5 re-encodes a channel-last uint8 Box of 32×32 or
more as JPEG (about 28 dB PSNR on these frames), and stores any other Box as it is. Requires
numpy, pyarrow, Pillow, gymnasium and minari.
"""
import argparse
import glob
import io
import json
import os
import re
import sys

try:
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq
except ImportError as e:
    sys.exit(f"to_minari: {e}: this Python ({sys.executable}) lacks the exporter's packages; "
             "install numpy, pyarrow, Pillow, gymnasium and minari==0.5.4, or use the test venv "
             "of scripts/setup.sh --test")


class ExportError(Exception):
    """What is wrong with the input, and what to do about it."""


def table(root, pattern):
    files = sorted(glob.glob(os.path.join(root, pattern)))
    if not files:
        return None
    return pa.concat_tables([pq.read_table(f) for f in files])


def decode_images(column):
    from PIL import Image
    # Channel-first: exact in Minari's storage, and the layout PyTorch models take.
    return np.stack([np.asarray(Image.open(io.BytesIO(c["bytes"])).convert("RGB")).transpose(2, 0, 1)
                     for c in column])


def floats(rows, key):
    return np.asarray([r[key] for r in rows], dtype=np.float32)


def load_version(root):
    """The version's spec and its episodes, each as numpy arrays with T + 1 observations."""
    try:
        with open(os.path.join(root, "meta", "beed.json")) as f:
            beed = json.load(f)
    except FileNotFoundError:
        raise ExportError(f"{root} is not a beed dataset version (no meta/beed.json): give a "
                          "folder <data>/datasets/<name>/versions/vNNNNNN")
    spec = beed["env_spec"]
    eps = table(root, "meta/episodes/*/*.parquet")
    data = table(root, "data/*/*.parquet")
    if eps is None or data is None:
        raise ExportError(f"{root} has no episodes")
    finals = table(root, "meta/final_observations/*/*.parquet")
    final_of = {}
    if finals is not None:
        for r in finals.to_pylist():
            final_of[r["episode_index"]] = r
    frames = data.to_pylist()
    with_env = bool(spec.get("env_state_names"))
    episodes = []
    for e in eps.select(["episode_index", "length", "dataset_from_index", "seed", "method",
                         "domain", "run_id", "interaction"]).to_pylist():
        i = e["episode_index"]
        rows = frames[e["dataset_from_index"]:e["dataset_from_index"] + e["length"]]
        if len(rows) != e["length"] or any(r["episode_index"] != i for r in rows):
            raise ExportError(f"episode {i}: its frames are not where meta/episodes says; run "
                              "`beed verify` on the dataset")
        last = final_of.get(i)
        if last is None:
            raise ExportError(
                f"episode {i} has no final observation (it was stored before schema 1.1): "
                "Minari needs the observation after the last action; export a version cut by "
                "a newer beed, or drop the last transition of each episode yourself")
        obs_rows = rows + [last]
        obs = {"image": decode_images([r["observation.image"] for r in obs_rows]),
               "state": floats(obs_rows, "observation.state")}
        if with_env:
            obs["environment_state"] = floats(obs_rows, "observation.environment_state")
        t = len(rows)
        episodes.append({
            "id": i,
            "seed": e["seed"],
            "observations": obs,
            "actions": floats(rows, "action"),
            "rewards": np.asarray([r["next.reward"] for r in rows], dtype=np.float64),
            "terminations": np.zeros(t, dtype=bool),
            "truncations": np.arange(t) == t - 1,
            "interaction": e["interaction"],
            "method": e["method"],
        })
    return beed, spec, episodes


def spaces(spec):
    import gymnasium as gym
    img = spec["image"]
    inf = np.float32(np.inf)
    obs = {
        "image": gym.spaces.Box(0, 255, (img["channels"], img["height"], img["width"]), np.uint8),
        "state": gym.spaces.Box(-inf, inf, (len(spec["state_names"]),), np.float32),
    }
    if spec.get("env_state_names"):
        obs["environment_state"] = gym.spaces.Box(
            -inf, inf, (len(spec["env_state_names"]),), np.float32)
    act = gym.spaces.Box(np.asarray(spec["action_low"], np.float32),
                         np.asarray(spec["action_high"], np.float32), dtype=np.float32)
    return gym.spaces.Dict(obs), act


def export(root, out, dataset_id=None):
    """Writes the Minari dataset; returns its id."""
    root = os.path.abspath(root)
    beed, spec, episodes = load_version(root)
    m = re.search(r"datasets/([^/]+)/versions/v0*(\d+)$", root)
    name, number = (m.group(1), m.group(2)) if m else (os.path.basename(root), "0")
    dataset_id = dataset_id or f"beed/{spec['domain']}/{name}-v{number}"
    os.makedirs(out, exist_ok=True)
    os.environ["MINARI_DATASETS_PATH"] = os.path.abspath(out)
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError as e:
        raise ExportError(f"{e}: this Python ({sys.executable}) lacks minari; install "
                          "minari==0.5.4 and gymnasium, or use the test venv of "
                          "scripts/setup.sh --test")
    obs_space, act_space = spaces(spec)
    buffers = [EpisodeBuffer(id=e["id"], seed=e["seed"], observations=e["observations"],
                             actions=e["actions"], rewards=list(e["rewards"]),
                             terminations=list(e["terminations"]),
                             truncations=list(e["truncations"]))
               for e in episodes]
    methods = sorted({e["method"] for e in episodes})
    minari.create_dataset_from_buffers(
        dataset_id=dataset_id,
        buffer=buffers,
        observation_space=obs_space,
        action_space=act_space,
        algorithm_name=", ".join(methods),
        author="beed",
        description=(f"beed dataset '{name}', version {beed['version']}, domain "
                     f"{spec['domain']}, written by {beed['writer']}: exploration data "
                     f"({', '.join(methods)}); rewards are the collector's exploration rewards."),
        data_format="arrow",
    )
    return dataset_id


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("version_dir")
    p.add_argument("out_dir")
    p.add_argument("--dataset-id", default=None)
    a = p.parse_args()
    try:
        dataset_id = export(a.version_dir, a.out_dir, a.dataset_id)
    except ExportError as e:
        sys.exit(f"to_minari: {e}")
    print(f"wrote Minari dataset {dataset_id} under {os.path.abspath(a.out_dir)} "
          f"(load it with MINARI_DATASETS_PATH={os.path.abspath(a.out_dir)})")


if __name__ == "__main__":
    main()
