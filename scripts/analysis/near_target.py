"""How close a run's gripper stays to the blocks domain's target, per block of episodes.

Reads a dataset version's Parquet frames (pyarrow only) and prints, for every 50 episodes, the
mean gripper-to-target distance, the fraction of steps with the gripper within 6 cm of the target
in x-y, and the mean gripper height. The interaction metric (target moved >= 5 cm) misses an
explorer that hovers over the target the way the example images show; this shows it.

    ~/.cache/beed/venv-test/bin/python scripts/analysis/near_target.py DATA_DIR/datasets/blocks-bee [--target pink]
"""
import argparse, glob, json, os

import numpy as np
import pyarrow.parquet as pq

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("dataset", help="a dataset folder (its CURRENT version is read) or a version folder")
ap.add_argument("--target", default="pink", help="block colour (default pink)")
ap.add_argument("--every", type=int, default=50, help="episodes per row")
a = ap.parse_args()
d = a.dataset
if os.path.exists(os.path.join(d, "CURRENT")):
    d = os.path.join(d, "versions", open(os.path.join(d, "CURRENT")).read().strip())
info = json.load(open(os.path.join(d, "meta", "info.json")))
names = info["features"]["observation.environment_state"]["names"]
k = names.index(f"block_{a.target}.x")
cols = ["observation.state", "observation.environment_state", "episode_index"]
t = pq.ParquetDataset(sorted(glob.glob(os.path.join(d, "data", "*", "*.parquet")))).read(columns=cols)
s = np.array(t.column("observation.state").to_pylist())
e = np.array(t.column("observation.environment_state").to_pylist())
ep = np.array(t.column("episode_index").to_pylist())
dist = np.linalg.norm(s[:, :3] - e[:, k : k + 3], axis=1)
dxy = np.linalg.norm(s[:, :2] - e[:, k : k + 2], axis=1)
print(f"{d}: {ep.max() + 1} episodes, target {a.target}")
print("episodes | mean distance (m) | steps within 6 cm (xy) | mean gripper z (m)")
for lo in range(0, ep.max() + 1, a.every):
    m = (ep >= lo) & (ep < lo + a.every)
    print(f"{lo}-{lo + a.every - 1} | {dist[m].mean():.3f} | {(dxy[m] < 0.06).mean():.3f} | {s[m, 2].mean():.3f}")
