#!/usr/bin/env python3
"""Does the authors' own VAE recipe keep its encoder alive on our door? A PyTorch replay.

    bench/python scripts/analysis/released_vae_replay.py DATA_DIR DATASET EXAMPLES_DIR EPISODES [LR]

The released code's image VAE as written in stanford-iris-lab/batch-exploration@1b82a7c
(models/img_vae.py: SimpleVAE, VisualEncoderAttn, VisualReconModel; PyTorch's default
initialisation; the second half of the encoder's output is σ itself, clamped at 1e-5) and its
update (models/train.py:train_vae: per-pixel mean squared error of the uncropped frame from a
cropped one, plus β·the per-dimension mean KL, for the agent batch and the example batch,
summed; utils/utils.py:pix_augment, one crop offset per batch; Adam at 1e-3 over encoder and
decoder). It is written from that text, not copied. Fed like `encoder_health` (daemon/examples):
the dataset's first EPISODES episodes in order, 20 steps after each, on 32 frames drawn from the
episodes so far plus 32 examples. Prints, every 5 episodes, the fraction of positive outputs of
each encoder ReLU layer on a fixed probe set and the posterior mean's spread, as CSV.
"""
import glob, io, sys

import numpy as np
import pyarrow.parquet as pq
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image


class Encoder(nn.Module):
    def __init__(self, latent):
        super().__init__()
        spec = [(3, 32, 4, 2, 0), (32, 32, 3, 1, 1), (32, 64, 4, 2, 0), (64, 64, 3, 1, 1),
                (64, 128, 4, 2, 0), (128, 128, 3, 1, 1), (128, 256, 4, 2, 0), (256, 256, 3, 1, 1)]
        self.convs = nn.ModuleList(nn.Conv2d(i, o, k, stride=s, padding=p) for i, o, k, s, p in spec)
        self.fc1 = nn.Linear(1024, 512)
        self.fc2 = nn.Linear(512, 2 * latent)
        self.latent = latent

    def forward(self, x, record=None):
        h = x
        for c in self.convs:
            h = F.relu(c(h))
            if record is not None:
                record.append((h > 0).float().mean().item())
        h = F.relu(self.fc1(h.reshape(h.shape[0], -1)))
        if record is not None:
            record.append((h > 0).float().mean().item())
        o = self.fc2(h)
        return o[:, : self.latent], o[:, self.latent:].clamp(min=1e-5)


class Decoder(nn.Module):
    def __init__(self, latent):
        super().__init__()
        self.fc = nn.ModuleList([nn.Linear(latent, 128), nn.Linear(128, 128), nn.Linear(128, 128)])
        # The released module also builds four stride-1 transposed convs that forward never uses
        # (conv*_1); they get no gradient, so they are left out.
        self.deconvs = nn.ModuleList([nn.ConvTranspose2d(128, 128, 5, stride=2),
                                      nn.ConvTranspose2d(128, 64, 5, stride=2),
                                      nn.ConvTranspose2d(64, 32, 6, stride=2),
                                      nn.ConvTranspose2d(32, 3, 6, stride=2)])

    def forward(self, z):
        h = F.relu(self.fc[0](z))
        h = F.relu(self.fc[1](h))
        h = self.fc[2](h).view(-1, 128, 1, 1)  # no activation here, as released
        for d in self.deconvs[:-1]:
            h = F.relu(d(h))
        return torch.sigmoid(self.deconvs[-1](h))


def pix_augment(x, rng):
    p = F.pad(x, (4, 4, 4, 4), mode="replicate")
    dx, dy = rng.integers(0, 8, size=2)
    return p[:, :, dy : dy + 64, dx : dx + 64]


def part_loss(enc, dec, x, beta, rng):
    mu, std = enc(pix_augment(x, rng))
    z = mu + std * torch.randn_like(mu)
    kl = torch.distributions.kl_divergence(torch.distributions.Normal(mu, std),
                                           torch.distributions.Normal(torch.zeros_like(mu), torch.ones_like(std))).mean()
    return ((dec(z) - x) ** 2).mean() + beta * kl


def main():
    data, ds, exdir, episodes = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    lr = float(sys.argv[5]) if len(sys.argv) > 5 else 1e-3
    torch.manual_seed(0)
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    to_x = lambda a: torch.from_numpy(np.ascontiguousarray(a.transpose(0, 3, 1, 2))).float() / 255
    ex = np.stack([np.asarray(Image.open(p).convert("RGB")) for p in sorted(glob.glob(f"{exdir}/*.png"))])
    v = open(f"{data}/datasets/{ds}/CURRENT").read().strip()
    t = pq.read_table(sorted(glob.glob(f"{data}/datasets/{ds}/versions/{v}/data/*/*.parquet"))[0],
                      columns=["episode_index", "observation.image"])
    epi = np.asarray(t.column("episode_index").to_pylist())
    imgs = t.column("observation.image").to_pylist()
    eps = [np.stack([np.asarray(Image.open(io.BytesIO(imgs[i]["bytes"])).convert("RGB"))
                     for i in np.flatnonzero(epi == e)]) for e in range(episodes)]
    enc, dec = Encoder(256), Decoder(256)
    opt = torch.optim.Adam(list(enc.parameters()) + list(dec.parameters()), lr=lr)
    probe_f, probe_e = to_x(eps[-1][::5]), to_x(ex[:50])
    print("episode,vae_loss," + ",".join([f"enc{i}" for i in range(8)] + ["fc1"]) + ",frame_spread,example_spread")
    for k in range(episodes):
        total = 0.0
        for _ in range(20):
            agent = np.stack([eps[e][rng.integers(len(eps[e]))] for e in rng.integers(0, k + 1, size=32)])
            goals = ex[rng.integers(0, len(ex), size=32)]
            loss = part_loss(enc, dec, to_x(agent), 1e-3, rng) + part_loss(enc, dec, to_x(goals), 1e-3, rng)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item()
        if k < 5 or k % 5 == 4:
            with torch.no_grad():
                act = []
                mf, _ = enc(probe_f, act)
                me, _ = enc(probe_e)
            print(f"{k},{total / 20:.5f}," + ",".join(f"{a:.3f}" for a in act)
                  + f",{mf.std(0).mean().item():.4f},{me.std(0).mean().item():.4f}", flush=True)


if __name__ == "__main__":
    main()
