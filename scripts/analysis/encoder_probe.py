#!/usr/bin/env python3
"""Independent check of a run's image encoder (numpy, no libtorch): is a ReLU layer dead?

    python3 scripts/analysis/encoder_probe.py DATA_DIR RUN_ID [DATASET]

Loads DATA_DIR/runs/RUN_ID/checkpoint/vae.safetensors, runs the encoder's eight convolutions and
two linear layers (bee/src/models/vae.rs) in numpy on 50 of the run's examples and, when the
dataset has a version, 50 frames of it, and prints per layer the fraction of channels ever
positive and of outputs positive, then the posterior mean's spread. Needs numpy, pillow and
pyarrow (the test venv has them).
"""
import glob, io, json, os, struct, sys

import numpy as np
import pyarrow.parquet as pq
from PIL import Image

ENCODER = [(4, 2), (3, 1), (4, 2), (3, 1), (4, 2), (3, 1), (4, 2), (3, 1)]  # (kernel, stride)


def load_safetensors(path):
    b = open(path, "rb").read()
    n = struct.unpack("<Q", b[:8])[0]
    header = json.loads(b[8 : 8 + n])
    out = {}
    for k, v in header.items():
        if k == "__metadata__":
            continue
        assert v["dtype"] == "F32", f"{k}: {v['dtype']}"
        s, e = v["data_offsets"]
        out[k] = np.frombuffer(b[8 + n + s : 8 + n + e], dtype=np.float32).reshape(v["shape"])
    return out


def conv(x, w, b, stride, pad):
    x = np.pad(x, ((0, 0), (0, 0), (pad, pad), (pad, pad)))
    n, c, h, wd = x.shape
    k = w.shape[2]
    oh, ow = (h - k) // stride + 1, (wd - k) // stride + 1
    st = x.strides
    cols = np.lib.stride_tricks.as_strided(
        x, (n, c, k, k, oh, ow), (st[0], st[1], st[2], st[3], st[2] * stride, st[3] * stride)
    )
    return np.einsum("nckhij,ockh->noij", cols, w, optimize=True) + b[None, :, None, None]


def encode(W, x, report):
    h = x
    for i, (k, s) in enumerate(ENCODER):
        h = np.maximum(conv(h, W[f"enc{i}.weight"], W[f"enc{i}.bias"], s, 1 if s == 1 else 0), 0)
        if report:
            alive = (h.reshape(h.shape[0], h.shape[1], -1) > 0).any(axis=(0, 2)).mean()
            print(f"enc{i}: channels ever > 0 {alive:.2f}, outputs > 0 {(h > 0).mean():.4f}")
    h = np.maximum(h.reshape(h.shape[0], -1) @ W["enc_fc1.weight"].T + W["enc_fc1.bias"], 0)
    if report:
        print(f"enc_fc1: units ever > 0 {(h > 0).any(0).mean():.2f}, outputs > 0 {(h > 0).mean():.4f}")
    o = h @ W["enc_fc2.weight"].T + W["enc_fc2.bias"]
    return o[:, : o.shape[1] // 2]


def main():
    data, run = sys.argv[1], sys.argv[2]
    ds = sys.argv[3] if len(sys.argv) > 3 else run
    W = load_safetensors(f"{data}/runs/{run}/checkpoint/vae.safetensors")
    to_x = lambda a: a.transpose(0, 3, 1, 2).astype(np.float32) / 255
    ex = np.stack([np.asarray(Image.open(p).convert("RGB"))
                   for p in sorted(glob.glob(f"{data}/runs/{run}/examples/*.png"))[:50]])
    cur = f"{data}/datasets/{ds}/CURRENT"
    if os.path.exists(cur):
        v = open(cur).read().strip()
        t = pq.read_table(sorted(glob.glob(f"{data}/datasets/{ds}/versions/{v}/data/*/*.parquet"))[0])
        imgs = t.column("observation.image").to_pylist()
        # A random draw: an even stride can land on every episode's (identical) first frame.
        pick = np.random.default_rng(0).choice(len(imgs), min(50, len(imgs)), replace=False)
        frames = np.stack([np.asarray(Image.open(io.BytesIO(imgs[i]["bytes"])).convert("RGB"))
                           for i in sorted(pick)])
        print(f"layers on {len(frames)} frames of {ds}@{v}:")
        mu_f = encode(W, to_x(frames), True)
        mu_e = encode(W, to_x(ex), False)
        print(f"posterior-mean std per dim: frames {mu_f.std(0).mean():.4f}, examples {mu_e.std(0).mean():.4f}")
        print(f"example-frame centroid gap {np.linalg.norm(mu_e.mean(0) - mu_f.mean(0)):.4f}")
    else:
        print(f"no version of {ds} yet; layers on {len(ex)} examples:")
        mu_e = encode(W, to_x(ex), True)
        print(f"posterior-mean std per dim over the examples {mu_e.std(0).mean():.4f}")


if __name__ == "__main__":
    main()
