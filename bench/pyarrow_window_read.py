"""The Python peer of the schema benchmark (schema/examples/dataset_bench.rs runs it through bench/python).

Reads the same training windows as the Rust reader (row group of the episode, rows start..start+H)
with pyarrow, decodes the PNGs with Pillow into uint8 arrays and the vectors into float32 arrays.
Prints steps/s."""
import io, json, sys, time

import numpy as np
import pyarrow.parquet as pq
from PIL import Image

windows = json.load(open(sys.argv[1]))
files = {}
cols = ["observation.image", "observation.state", "observation.environment_state", "action", "next.reward", "timestamp", "index"]
t0 = time.perf_counter()
check = 0
steps = 0
for path, rg, start, h in windows:
    f = files.get(path)
    if f is None:
        f = files[path] = pq.ParquetFile(path)
    t = f.read_row_group(rg, columns=cols).slice(start, h)
    imgs = np.stack([np.asarray(Image.open(io.BytesIO(d["bytes"])).convert("RGB")) for d in t.column("observation.image").to_pylist()])
    state = np.asarray(t.column("observation.state").combine_chunks().flatten(), dtype=np.float32).reshape(h, -1)
    action = np.asarray(t.column("action").combine_chunks().flatten(), dtype=np.float32).reshape(h, -1)
    reward = t.column("next.reward").to_numpy()
    check += int(imgs.reshape(-1)[100])
    steps += h
dt = time.perf_counter() - t0
print(f"python window read (pyarrow {pq.__name__ and __import__('pyarrow').__version__} + Pillow, same windows, 1 thread): {steps/dt:.0f} steps/s ({len(windows)} windows in {dt:.2f} s, check {check}) steps_per_s={steps/dt:.1f}")
