"""Reads a Rust-written dataset with pyarrow, pandas, Pillow and the mcap readers, and checks
every value against what Rust wrote (expected.json), final observations included; runs the
transitions example on the version; loads it with LeRobotDataset where lerobot is installed.
Exits non-zero with a message on a mismatch.

Usage: interop.py DATASET_DIR EXPECTED_JSON TRANSITIONS_PY
"""
import glob, hashlib, io, json, os, subprocess, sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

ds, expected_path, transitions_py = sys.argv[1], sys.argv[2], sys.argv[3]
exp = json.load(open(expected_path))
cur = open(os.path.join(ds, "CURRENT")).read().strip()
root = os.path.join(ds, "versions", cur)

def check(cond, msg):
    if not cond:
        sys.exit(f"interop: {msg}")

def f32(x):
    return np.asarray(x, dtype=np.float32)

info = json.load(open(os.path.join(root, "meta/info.json")))
check(info["codebase_version"] == "v3.0", "codebase_version")
check(info["total_episodes"] == len(exp["episodes"]), "total_episodes")

# Data files: sorted paths concatenated are in global index order.
files = sorted(glob.glob(os.path.join(root, "data/*/*.parquet")))
check(len(files) == exp["data_files"], f"{len(files)} data files")
table = pa.concat_tables([pq.read_table(f) for f in files])
schema = pq.read_schema(files[0])
check(b"huggingface" in schema.metadata, "huggingface metadata missing from the Arrow schema")
hf = json.loads(schema.metadata[b"huggingface"])["info"]["features"]
check(set(hf) == set(info["features"]) == set(table.column_names), "feature sets differ")
check(all(f.nullable for f in schema), "a field is not nullable")
check(pa.types.is_fixed_size_list(schema.field("action").type), "action is not fixed_size_list")
check(schema.field("observation.image").type == pa.struct([("bytes", pa.binary()), ("path", pa.string())]), "image type")
index = table.column("index").to_numpy()
check((index == np.arange(len(index))).all(), "index is not the row position")

tasks = pd.read_parquet(os.path.join(root, "meta/tasks.parquet"))
check(tasks.index.name == "task", "tasks.parquet index is not `task`")
episodes = pd.read_parquet(os.path.join(root, "meta/episodes/chunk-000/file-000.parquet"))
check(list(episodes["episode_index"]) == list(range(len(exp["episodes"]))), "episode_index not contiguous")
stats = json.load(open(os.path.join(root, "meta/stats.json")))
check(np.asarray(stats["observation.image"]["mean"]).shape == (3, 1, 1), "image stats shape")
check(stats["action"]["count"] == [len(index)], "stats count")

rows = table.to_pydict()

# Final observations: one row per episode in meta/final_observations/, stored like the frames.
final_files = sorted(glob.glob(os.path.join(root, "meta/final_observations/*/*.parquet")))
check(len(final_files) == exp["final_files"], f"{len(final_files)} final observation files")
finals_table = pa.concat_tables([pq.read_table(f) for f in final_files])
fschema = pq.read_schema(final_files[0])
check(set(finals_table.column_names) == {"episode_index", "frame_index", "observation.image", "observation.state", "observation.environment_state", "timestamp"}, f"final columns {finals_table.column_names}")
check(fschema.field("observation.image").type == schema.field("observation.image").type, "final image type differs from the frames'")
check(fschema.field("observation.state").type == schema.field("observation.state").type, "final state type differs from the frames'")
check(b"huggingface" in fschema.metadata, "huggingface metadata missing from the final observations")
finals = {r["episode_index"]: r for r in finals_table.to_pylist()}
check(sorted(finals) == [e["episode_index"] for e in exp["episodes"] if e["final"]], "final observation episodes")
manifest = json.load(open(os.path.join(root, "manifest.json")))
listed = {f["path"]: f for f in manifest["files"]}
for f in final_files:
    rel = os.path.relpath(f, root)
    check(rel in listed, f"{rel} is not in the manifest")
    check(hashlib.sha256(open(f, "rb").read()).hexdigest() == listed[rel]["sha256"], f"{rel} sha256")
for e in exp["episodes"]:
    k = e["episode_index"]
    ep = episodes.iloc[k]
    lo, hi = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    check(hi - lo == e["length"] == int(ep["length"]), f"episode {k} length")
    check(ep["uuid"] == e["uuid"] and ep["seed"] == e["seed"] and ep["method"] == e["method"], f"episode {k} metadata")
    inter = ep["interaction"]
    check((e["interaction"] is None and pd.isna(inter)) or inter == e["interaction"], f"episode {k} interaction")
    check(tasks.iloc[rows["task_index"][lo]].name == e["task"] == ep["tasks"][0], f"episode {k} task")
    for key in ["observation.state", "observation.environment_state", "action", "action.clipped"]:
        got = f32(rows[key][lo:hi])
        check(np.array_equal(got, f32(e[key])), f"episode {k} {key} differs")
    check(np.array_equal(f32(rows["next.reward"][lo:hi]), f32(e["reward"])), f"episode {k} next.reward")
    check(np.array_equal(f32(rows["timestamp"][lo:hi]), f32(e["timestamp"])), f"episode {k} timestamp")
    check(rows["next.done"][lo:hi] == [False] * (hi - lo - 1) + [True], f"episode {k} next.done")
    check(rows["frame_index"][lo:hi] == list(range(hi - lo)), f"episode {k} frame_index")
    for t in range(hi - lo):
        img = rows["observation.image"][lo + t]
        check(img["path"] is None, "image path is not null")
        px = np.asarray(Image.open(io.BytesIO(img["bytes"])).convert("RGB"))
        check(px.shape == (64, 64, 3), "image shape")
        check(hashlib.sha256(px.tobytes()).hexdigest() == e["image_sha256"][t], f"episode {k} frame {t} image differs")
    fin = finals[k]
    check(fin["frame_index"] == e["length"], f"episode {k} final frame_index")
    for key in ["observation.state", "observation.environment_state"]:
        check(np.array_equal(f32(fin[key]), f32(e["final"][key])), f"episode {k} final {key} differs")
    check(f32(fin["timestamp"]) == f32(e["final"]["timestamp"]), f"episode {k} final timestamp")
    check(fin["timestamp"] >= rows["timestamp"][hi - 1], f"episode {k} final timestamp is before the last step")
    px = np.asarray(Image.open(io.BytesIO(fin["observation.image"]["bytes"])).convert("RGB"))
    check(hashlib.sha256(px.tobytes()).hexdigest() == e["final"]["image_sha256"], f"episode {k} final image differs")

    # The raw MCAP file, decoded with the embedded descriptors (no generated code).
    with open(os.path.join(ds, "raw", e["uuid"] + ".mcap"), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        md = {m.name: m.metadata for m in reader.iter_metadata()}
        check(md["beed.episode"]["uuid"] == e["uuid"] and md["beed.episode"]["task"] == e["task"], "MCAP metadata")
        # Indexes are assigned at the cut (schema 1.2): the raw file carries its commit stamp.
        check(int(md["beed.episode"]["commit_seq"]) == k + 1 and md["beed.episode"]["commit_writer"], "MCAP commit stamp")
        steps, images, final_images, final_obs = [], [], [], []
        for schema_, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/final/camera":
                check(message.sequence == e["length"], "final image sequence")
                final_images.append(hashlib.sha256(decoded.data).hexdigest())
            elif channel.topic == "/final/observation":
                check(schema_.name == "beed.FinalObservation", "final observation schema name")
                final_obs.append(decoded)
            elif channel.topic == "/step":
                check(schema_.name == "beed.Step", "step schema name")
                steps.append(decoded)
            elif channel.topic == "/camera":
                check(schema_.name in ("foxglove.RawImage", "foxglove.CompressedImage"), "image schema")
                check(decoded.encoding == "rgb8" and decoded.width == 64, "RawImage fields")
                images.append(hashlib.sha256(decoded.data).hexdigest())
        check(len(steps) == e["length"], f"episode {k}: {len(steps)} MCAP steps")
        check(np.array_equal(f32([list(s.action) for s in steps]), f32(e["action"])), f"episode {k} MCAP action")
        check(np.array_equal(f32([list(s.state) for s in steps]), f32(e["observation.state"])), f"episode {k} MCAP state")
        check(np.array_equal(f32([s.reward for s in steps]), f32(e["reward"])), f"episode {k} MCAP reward")
        check(images == e["image_sha256"], f"episode {k} MCAP images")
        check(final_images == [e["final"]["image_sha256"]], f"episode {k} MCAP final image")
        check(len(final_obs) == 1 and final_obs[0].frame_index == e["length"], f"episode {k} MCAP final observation")
        check(np.array_equal(f32(final_obs[0].state), f32(e["final"]["observation.state"])), f"episode {k} MCAP final state")
        check(np.array_equal(f32(final_obs[0].env_state), f32(e["final"]["observation.environment_state"])), f"episode {k} MCAP final env_state")
        check(f32(final_obs[0].timestamp) == f32(e["final"]["timestamp"]), f"episode {k} MCAP final timestamp")

# The documented pyarrow-only transitions example, on this version.
out = subprocess.run([sys.executable, transitions_py, root], capture_output=True, text=True)
check(out.returncode == 0, f"transitions.py failed:\n{out.stdout}{out.stderr}")
check(f"{len(index)} transitions" in out.stdout, f"transitions.py: {out.stdout}")
check("episode 0: the last transition has an s'" in out.stdout, f"transitions.py: {out.stdout}")

# LeRobot's loader ignores the extra files under meta/ (it reads info.json, stats.json,
# tasks.parquet, episodes/ and data/ only). The test venv has no lerobot; check where it is.
try:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
except ImportError:
    print("interop: lerobot is not installed: LeRobotDataset check skipped")
else:
    os.environ["HF_HUB_OFFLINE"] = "1"
    lds = LeRobotDataset("beed/interop", root=root)
    check(lds.num_frames == len(index) and lds.num_episodes == len(exp["episodes"]), "LeRobotDataset totals")
    last = lds[len(index) - 1]
    check(bool(last["next.done"]) and tuple(last["observation.image"].shape) == (3, 64, 64), "LeRobotDataset last frame")
    check(np.array_equal(last["action"].numpy(), f32(exp["episodes"][-1]["action"][-1])), "LeRobotDataset action")
    print(f"interop: LeRobotDataset loaded {lds.num_episodes} episodes, {lds.num_frames} frames")
print(f"interop: ok ({len(exp['episodes'])} episodes, {len(index)} frames, {len(files)} data files, {len(finals)} final observations)")
