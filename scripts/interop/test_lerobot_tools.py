"""LeRobot's own dataset tools on beed versions: `lerobot.datasets.dataset_tools` (the API behind
`lerobot-edit-dataset`) merges two versions, splits one and deletes an episode, and each result
loads in LeRobotDataset with the episodes, frames, actions and images it should have. Runs in the LeRobot
venv of scripts/interop.sh (lerobot needs torch < 2.11, so it cannot share d3rlpy's venv).
Needs the release `beed` (cargo build --release) or $BEED_BIN."""
import os

import numpy as np
from beed_data import collect

os.environ.setdefault("HF_HUB_OFFLINE", "1")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BEED = os.environ.get("BEED_BIN", os.path.join(ROOT, "target", "release", "beed"))
LENGTH = 7


def actions(ds):
    """Every episode's actions and camera frames side by side, in episode order, as
    LeRobotDataset returns them."""
    out = {}
    for i in range(len(ds)):
        item = ds[i]
        row = np.concatenate([item["action"].numpy(), item["observation.image"].numpy().ravel()])
        out.setdefault(int(item["episode_index"]), []).append(row)
    return [np.stack(out[k]) for k in sorted(out)]


def test_merge_split_and_delete_give_datasets_lerobot_loads(tmp_path):
    from lerobot.datasets.dataset_tools import delete_episodes, merge_datasets, split_dataset
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    a = LeRobotDataset("beed/a", root=collect(BEED, tmp_path / "data", "a", 3, LENGTH, 1))
    b = LeRobotDataset("beed/b", root=collect(BEED, tmp_path / "data", "b", 2, LENGTH, 2))
    acts_a, acts_b = actions(a), actions(b)
    assert [len(x) for x in acts_a] == [LENGTH] * 3

    def reload(repo_id, root, episodes):
        ds = LeRobotDataset(repo_id, root=root)
        assert ds.num_episodes == episodes and ds.num_frames == episodes * LENGTH, repo_id
        last = ds[len(ds) - 1]
        assert int(last["index"]) == ds.num_frames - 1
        assert tuple(ds[0]["observation.image"].shape)[0] == 3
        return ds

    merge_datasets([a, b], output_repo_id="beed/merged", output_dir=tmp_path / "merged")
    merged = reload("beed/merged", tmp_path / "merged", 5)
    for got, want in zip(actions(merged), acts_a + acts_b):
        np.testing.assert_array_equal(got, want)

    parts = split_dataset(a, splits={"train": [0, 2], "val": [1]}, output_dir=tmp_path / "split")
    for name, kept in [("train", [0, 2]), ("val", [1])]:
        part = reload(parts[name].repo_id, parts[name].root, len(kept))
        for got, i in zip(actions(part), kept):
            np.testing.assert_array_equal(got, acts_a[i])

    delete_episodes(a, episode_indices=[1], output_dir=tmp_path / "deleted", repo_id="beed/deleted")
    deleted = reload("beed/deleted", tmp_path / "deleted", 2)
    # The results are LeRobot datasets, not beed versions: LeRobot does not carry the files it
    # does not know (the final observations, the checksummed manifest). The README says so.
    print("after delete_episodes:", sorted(os.listdir(tmp_path / "deleted")),
          sorted(os.listdir(tmp_path / "deleted" / "meta")))
    for got, i in zip(actions(deleted), [0, 2]):
        np.testing.assert_array_equal(got, acts_a[i])
    print("lerobot dataset_tools on beed versions: merge 3+2 -> 5, split 3 -> 2+1, delete 1 of 3: all load")
