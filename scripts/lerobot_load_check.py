#!/usr/bin/env python3
"""Manual check, not run in CI (lerobot needs the full torch wheel, several GB): LeRobot's own
loader opens a version folder, e.g. one that `beed pull s3://bucket/prefix NAME DIR` fetched.

    scripts/setup.sh --interop     # the pinned LeRobot venv (lerobot 0.4.4, Python 3.11)
    ~/.cache/beed/venv-lerobot/bin/python scripts/lerobot_load_check.py DIR NAME
"""
import os
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402

root, name = sys.argv[1], sys.argv[2]
ds = LeRobotDataset(f"beed/{name}", root=root)
print("episodes", ds.num_episodes, "frames", ds.num_frames, "fps", ds.fps)
first = ds[0]
print({k: (tuple(v.shape) if hasattr(v, "shape") else v) for k, v in first.items()})
last = ds[len(ds) - 1]
print("last episode_index", int(last["episode_index"]), "index", int(last["index"]))
assert int(last["index"]) == ds.num_frames - 1 and int(last["episode_index"]) == ds.num_episodes - 1
