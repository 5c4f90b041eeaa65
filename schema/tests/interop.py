"""Reads a Rust-written dataset with pyarrow, pandas, Pillow and the mcap readers, and checks
every value against what Rust wrote (expected.json). Exits non-zero with a message on a mismatch.

Usage: interop.py DATASET_DIR EXPECTED_JSON
"""
import glob, hashlib, io, json, os, sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

ds, expected_path = sys.argv[1], sys.argv[2]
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

    # The raw MCAP file, decoded with the embedded descriptors (no generated code).
    with open(os.path.join(ds, "raw", e["uuid"] + ".mcap"), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        md = {m.name: m.metadata for m in reader.iter_metadata()}
        check(md["beed.episode"]["uuid"] == e["uuid"] and md["beed.episode"]["task"] == e["task"], "MCAP metadata")
        check(md["beed.episode"]["episode_index"] == str(k), "MCAP episode_index")
        steps, images = [], []
        for schema_, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/step":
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
print(f"interop: ok ({len(exp['episodes'])} episodes, {len(index)} frames, {len(files)} data files)")
