#!/usr/bin/env python3
"""Can the discriminators separate a run's examples from its agent frames, given its encoder?

    bench/python scripts/analysis/disc_capacity.py DATA_DIR RUN_ID [DATASET] [STEPS...]

Loads DATA_DIR/runs/RUN_ID/checkpoint/vae.safetensors, encodes (posterior mean, in PyTorch) the
run's examples and 3000 frames of its dataset's CURRENT version, holds out a fifth of each, and
trains fresh 3-member ensembles of the paper's discriminator (FC 128-64-64-1 with spectral norm,
Adam 1e-3, batches of 32 positives + 32 negatives, BCE plus the paper's mixup, alpha = 1) on the
rest for each STEPS (default 400 = one step per episode of a 400-episode run, and 8000 = twenty).
Prints the ensemble-max score on held-out examples and frames, and the held-out ROC AUC. A
capacity check on frozen latents: the run's own discriminators also see crops and a moving encoder.
"""
import glob, io, os, sys

import numpy as np
import pyarrow.parquet as pq
import torch
import torch.nn.functional as F
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from encoder_probe import ENCODER, load_safetensors  # noqa: E402


def encode(W, x):
    h = x
    for i, (k, s) in enumerate(ENCODER):
        h = F.relu(F.conv2d(h, W[f"enc{i}.weight"], W[f"enc{i}.bias"], stride=s, padding=1 if s == 1 else 0))
    h = F.relu(F.linear(h.flatten(1), W["enc_fc1.weight"], W["enc_fc1.bias"]))
    o = F.linear(h, W["enc_fc2.weight"], W["enc_fc2.bias"])
    return o[:, : o.shape[1] // 2]


def disc(dim):
    sn = torch.nn.utils.parametrizations.spectral_norm
    return torch.nn.Sequential(sn(torch.nn.Linear(dim, 128)), torch.nn.ReLU(), sn(torch.nn.Linear(128, 64)),
                               torch.nn.ReLU(), sn(torch.nn.Linear(64, 64)), torch.nn.ReLU(),
                               sn(torch.nn.Linear(64, 1)))


def auc(pos, neg):
    s = np.concatenate([pos, neg])
    r = s.argsort().argsort() + 1
    return (r[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


def train(pos, neg, steps, rng):
    members = [disc(pos.shape[1]) for _ in range(3)]
    for m in members:
        opt = torch.optim.Adam(m.parameters(), lr=1e-3)
        for _ in range(steps):
            p = pos[torch.from_numpy(rng.integers(0, len(pos), 32))]
            n = neg[torch.from_numpy(rng.integers(0, len(neg), 32))]
            x, y = torch.cat([p, n]), torch.cat([torch.ones(32), torch.zeros(32)])
            lam = torch.from_numpy(rng.beta(1.0, 1.0, 64).astype(np.float32))
            j = torch.randperm(64)
            xm, ym = lam[:, None] * x + (1 - lam[:, None]) * x[j], lam * y + (1 - lam) * y[j]
            loss = F.binary_cross_entropy_with_logits(m(xm).squeeze(1), ym)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return lambda z: torch.stack([torch.sigmoid(m(z).squeeze(1)) for m in members]).max(0).values


def main():
    data, run = sys.argv[1], sys.argv[2]
    ds = sys.argv[3] if len(sys.argv) > 3 else run
    steps = [int(s) for s in sys.argv[4:]] or [400, 8000]
    torch.manual_seed(0)
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    W = {k: torch.from_numpy(v.copy()) for k, v in load_safetensors(f"{data}/runs/{run}/checkpoint/vae.safetensors").items()}
    to_x = lambda a: torch.from_numpy(a.transpose(0, 3, 1, 2).astype(np.float32) / 255)
    ex = np.stack([np.asarray(Image.open(p).convert("RGB")) for p in sorted(glob.glob(f"{data}/runs/{run}/examples/*.png"))])
    v = open(f"{data}/datasets/{ds}/CURRENT").read().strip()
    imgs = []
    for f in sorted(glob.glob(f"{data}/datasets/{ds}/versions/{v}/data/*/*.parquet")):
        imgs += pq.read_table(f, columns=["observation.image"]).column("observation.image").to_pylist()
    pick = rng.choice(len(imgs), min(3000, len(imgs)), replace=False)
    fr = np.stack([np.asarray(Image.open(io.BytesIO(imgs[i]["bytes"])).convert("RGB")) for i in pick])
    with torch.no_grad():
        ze = torch.cat([encode(W, to_x(ex[i : i + 256])) for i in range(0, len(ex), 256)])
        zf = torch.cat([encode(W, to_x(fr[i : i + 256])) for i in range(0, len(fr), 256)])
    pe, pf = rng.permutation(len(ze)), rng.permutation(len(zf))
    ke, kf = len(ze) * 4 // 5, len(zf) * 4 // 5
    print(f"{run}@{v}: {len(ze)} examples, {len(zf)} of {len(imgs)} frames; latent std per dim "
          f"frames {zf.std(0).mean():.4f}, examples {ze.std(0).mean():.4f}")
    for s in steps:
        score = train(ze[pe[:ke]], zf[pf[:kf]], s, rng)
        with torch.no_grad():
            a, b = score(ze[pe[ke:]]).numpy(), score(zf[pf[kf:]]).numpy()
        print(f"{s:6d} steps: held-out score examples {a.mean():.3f}, frames {b.mean():.3f}, AUC {auc(a, b):.3f}")


if __name__ == "__main__":
    main()
