"""Every (s, a, r, s', done) transition of a beed dataset version, with pyarrow only.

Usage: python transitions.py <data root>/datasets/<name>/versions/v000002
"""
import glob, os, sys

import pyarrow as pa
import pyarrow.parquet as pq

root = sys.argv[1]
OBS = ["observation.image", "observation.state", "observation.environment_state", "timestamp"]


def rows(pattern):
    # Sorted paths concatenated are in global order (frames by `index`, finals by episode).
    files = sorted(glob.glob(os.path.join(root, pattern)))
    return pa.concat_tables([pq.read_table(f) for f in files]).to_pylist() if files else []


def obs(row):
    # Images stay PNG (`{"bytes", "path"}`); decode with PIL.Image.open(io.BytesIO(img["bytes"])).
    return {k: row[k] for k in OBS if k in row}


frames = rows("data/*/*.parquet")  # one row per step: s, a, r, done
finals = {f["episode_index"]: f for f in rows("meta/final_observations/*/*.parquet")}

transitions = []  # (s, a, r, s', done); s' is None only in episodes stored before schema 1.1
for i, f in enumerate(frames):
    if not f["next.done"]:
        s_next = obs(frames[i + 1])  # the next row is the same episode's next step
    else:
        final = finals.get(f["episode_index"])  # the observation after the last action
        s_next = obs(final) if final is not None else None
    transitions.append((obs(f), f["action"], f["next.reward"], s_next, f["next.done"]))

print(f"{len(transitions)} transitions")
last0 = next(t for t, f in zip(transitions, frames) if f["episode_index"] == 0 and f["next.done"])
if last0[3] is not None:
    print(f"episode 0: the last transition has an s' (t = {last0[3]['timestamp']:.3f} s)")
else:
    print("episode 0: the last transition has no s' (stored before final observations)")
