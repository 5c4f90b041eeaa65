#!/usr/bin/env python3
"""Eager PyTorch twin of `beed bench episode` (daemon/src/tools/bench/episode.rs).

One BEE episode's compute on random data with the paper's model sizes, H = 10 and the LSTM
dynamics, written op for op like the Rust code in bee/src (same layers, same tensor ops, same
batch shapes), float32 on the CPU, eager mode (no torch.compile, no TorchScript):

- 5 plans, each: encode 1 frame (VAE mean, no grad); 1000×10×5 uniform actions in [-1, 1];
  one batched LSTM step per horizon step from the repeated latent; reward = max over the 3
  discriminators' sigmoid of every predicted latent (10000×256), summed over the 10 steps;
  top 5, one picked at random;
- 20 updates, each: a VAE step on 32 agent + 32 example frames (cropped); a dynamics step on
  32 sequences of 11 frames encoded without grad (VAE mean, no crop) and 10 actions;
- then one step of each of the 3 discriminators on its own 32 example + 32 agent frames,
  cropped, encoded without grad, with mixup (λ ~ U(0,1) per sample, random permutation).

Crop augmentation is the same two-gather approach as bee/src/augment.rs (replication pad 4,
row gather then column gather at an independent random offset per frame).

Prints `plan_ms`, `update_ms` and, last, `episode_compute_ms`, each the median of 5 episodes
after 1 warm-up, in the Rust program's format.

Options that only exist to measure differences against the Rust code (defaults = the brief):
  --adam torch   torch.optim.Adam (single-tensor CPU path, PyTorch's default on CPU)
  --adam rust    bee/src/optim.rs's Adam re-written op for op (zero_ grads, 12 unfused ops/param)
  --sn manual    bee/src/models/spectral.rs re-written (1 power iteration per training forward,
                 v recomputed from u also in eval; y = x·Wᵀ + b as matmul + add)
  --sn torch     torch.nn.utils.parametrizations.spectral_norm on nn.Linear (1 power iteration)

  --bf16         the strongest eager CPU recipe: torch.autocast("cpu", dtype=torch.bfloat16)
                 around forward and backward, channels_last model and inputs, and
                 torch.optim.Adam(fused=True)

Usage: bench/python bench/torch_episode.py [--threads 2] [--episodes 5] [--adam torch] [--sn manual] [--bf16]
"""

import argparse
import math
import random
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

FL = 64 * 64 * 3
LATENT = 256
ACTION = 5
HIDDEN = 128
SAMPLES = 1000
HORIZON = 10
ELITES = 5
BATCH = 32
UPDATES = 20
DISCRIMINATORS = 3
CROP_PAD = 4
BETA = 1e-3
LR = 1e-3
RANDOM_ACTION_PROB = 0.1
PLANS = 50 // 10  # episode length / replan_every
BF16 = False  # --bf16: autocast to bfloat16, channels_last, fused Adam


def autocast():
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=BF16)


def channels_last(x):
    return x.contiguous(memory_format=torch.channels_last) if BF16 else x


# ---------------------------------------------------------------- models


class Vae(nn.Module):
    """bee/src/models/vae.rs."""

    def __init__(self, latent=LATENT):
        super().__init__()
        spec = [(32, 4, 2), (32, 3, 1), (64, 4, 2), (64, 3, 1),
                (128, 4, 2), (128, 3, 1), (256, 4, 2), (256, 3, 1)]
        convs, cin = [], 3
        for cout, k, s in spec:
            convs.append(nn.Conv2d(cin, cout, k, stride=s, padding=1 if s == 1 else 0))
            cin = cout
        self.convs = nn.ModuleList(convs)
        self.fc1 = nn.Linear(256 * 2 * 2, 512)
        self.fc2 = nn.Linear(512, 2 * latent)
        self.dec_fc = nn.ModuleList([nn.Linear(latent, 128), nn.Linear(128, 128), nn.Linear(128, 128)])
        dspec = [(128, 5), (64, 5), (32, 6), (3, 6)]
        deconvs, cin = [], 128
        for cout, k in dspec:
            deconvs.append(nn.ConvTranspose2d(cin, cout, k, stride=2))
            cin = cout
        self.deconvs = nn.ModuleList(deconvs)

    def encode(self, x):
        h = x
        for c in self.convs:
            h = F.relu(c(h))
        h = F.relu(self.fc1(h.flatten(1)))
        mu, logvar = self.fc2(h).chunk(2, 1)
        return mu, logvar

    def embed(self, x):
        return self.encode(x)[0]

    def decode(self, z):
        h = z
        for l in self.dec_fc:
            h = F.relu(l(h))
        h = h.view(-1, 128, 1, 1)
        last = len(self.deconvs) - 1
        for i, d in enumerate(self.deconvs):
            h = d(h)
            h = torch.sigmoid(h) if i == last else F.relu(h)
        return h

    def loss(self, x, beta):
        mu, logvar = self.encode(x)
        std = (logvar * 0.5).exp()
        z = mu + std * torch.randn_like(std)
        recon_x = self.decode(z)
        recon = (recon_x - x).square().sum(dim=(1, 2, 3)).mean()
        kl = ((mu.square() + logvar.exp() - logvar - 1.0).sum(dim=1) * 0.5).mean()
        total = recon + kl * beta
        # The Rust VaeLoss reads recon and kl back as f64.
        return total, recon.item(), kl.item()


class Dynamics(nn.Module):
    """bee/src/models/dynamics.rs, LSTM kind: nn.LSTM(L+A, 128) stepped one step at a time."""

    def __init__(self, latent=LATENT, action=ACTION, hidden=HIDDEN):
        super().__init__()
        self.hidden = hidden
        self.lstm = nn.LSTM(latent + action, hidden, batch_first=True)
        self.head = nn.Sequential(
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, latent),
        )

    def initial_state(self, n):
        return (torch.zeros(1, n, self.hidden), torch.zeros(1, n, self.hidden))

    def step(self, z, a, state):
        x = torch.cat([z, a], 1)
        _, (h, c) = self.lstm(x.unsqueeze(1), state)
        return self.head(h.squeeze(0)), (h, c)

    def rollout(self, z0, actions):
        t = actions.shape[1]
        state = self.initial_state(z0.shape[0])
        z = z0
        out = []
        for i in range(t):
            z, state = self.step(z, actions.select(1, i), state)
            out.append(z)
        return torch.stack(out, 1)

    def loss(self, latents, actions):
        h = actions.shape[1]
        pred = self.rollout(latents.select(1, 0), actions)
        return F.mse_loss(pred, latents.narrow(1, 1, h))


def _normalize(v):
    return v / (v.norm() + 1e-12)


class SnLinear(nn.Module):
    """bee/src/models/spectral.rs: W / σ(W), σ by one power iteration per training forward."""

    def __init__(self, fan_in, fan_out):
        super().__init__()
        bound = 1.0 / math.sqrt(fan_in)
        self.weight = nn.Parameter(torch.empty(fan_out, fan_in).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(fan_out).uniform_(-bound, bound))
        self.register_buffer("u", _normalize(torch.randn(fan_out)))

    def sigma(self, update):
        with torch.no_grad():
            v = _normalize(self.weight.t().mv(self.u))
            if update:
                self.u.copy_(_normalize(self.weight.mv(v)))
            u = self.u
        return u.dot(self.weight.mv(v))

    def forward(self, x, train):
        w = self.weight / self.sigma(train)
        return x.matmul(w.t()) + self.bias


class TorchSnLinear(nn.Module):
    """The same layer with torch.nn.utils.parametrizations.spectral_norm (1 power iteration)."""

    def __init__(self, fan_in, fan_out):
        super().__init__()
        self.lin = nn.utils.parametrizations.spectral_norm(nn.Linear(fan_in, fan_out), n_power_iterations=1)

    def forward(self, x, train):
        self.lin.train(train)
        return self.lin(x)


class Discriminator(nn.Module):
    """bee/src/models/discriminator.rs: 256→128→64→64→1, SN on every layer, ReLU between."""

    def __init__(self, sn, latent=LATENT):
        super().__init__()
        layer = SnLinear if sn == "manual" else TorchSnLinear
        sizes = [latent, 128, 64, 64, 1]
        self.layers = nn.ModuleList([layer(a, b) for a, b in zip(sizes[:-1], sizes[1:])])

    def logits(self, z, train):
        h = z
        last = len(self.layers) - 1
        for i, l in enumerate(self.layers):
            h = l(h, train)
            if i != last:
                h = F.relu(h)
        return h.squeeze(-1)


# ---------------------------------------------------------------- optimizers


class TorchAdam:
    """torch.optim.Adam, PyTorch's defaults."""

    def __init__(self, module, lr):
        self.opt = torch.optim.Adam(module.parameters(), lr=lr, fused=BF16 or None)

    def backward_step(self, loss):
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()


class RustAdam:
    """bee/src/optim.rs written op for op."""

    def __init__(self, module, lr):
        self.params = [p for p in module.parameters() if p.requires_grad]
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]
        self.step, self.lr, self.b1, self.b2, self.eps = 0, lr, 0.9, 0.999, 1e-8

    def backward_step(self, loss):
        for p in self.params:
            if p.grad is not None:
                p.grad.zero_()
        loss.backward()
        self.step += 1
        bc1 = 1.0 - self.b1 ** self.step
        bc2 = 1.0 - self.b2 ** self.step
        with torch.no_grad():
            for p, m, v in zip(self.params, self.m, self.v):
                g = p.grad
                if g is None:
                    continue
                m.mul_(self.b1).add_(g * (1.0 - self.b1))
                v.mul_(self.b2).add_(g.square() * (1.0 - self.b2))
                denom = (v / bc2).sqrt() + self.eps
                update = (m / bc1) / denom * self.lr
                p.sub_(update)


# ---------------------------------------------------------------- data and augmentation


def frames_to_tensor(u8):
    """bee/src/models/mod.rs images_to_tensor: [N,H,W,3] u8 → [N,3,H,W] float in [0,1]
    (permute then convert, so the float tensor keeps the NHWC strides, as in Rust)."""
    return u8.permute(0, 3, 1, 2).to(torch.float32) / 255.0


def random_crop(x, pad):
    """bee/src/augment.rs: replication pad, then one row gather and one column gather."""
    n, c, h, w = x.shape
    padded = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    oy = torch.randint(2 * pad + 1, (n,))
    ox = torch.randint(2 * pad + 1, (n,))
    rows = torch.arange(h).unsqueeze(0) + oy.unsqueeze(1)
    cols = torch.arange(w).unsqueeze(0) + ox.unsqueeze(1)
    wp = w + 2 * pad
    rows = rows.view(n, 1, h, 1).expand(n, c, h, wp)
    picked = padded.gather(2, rows)
    cols = cols.view(n, 1, 1, w).expand(n, c, h, w)
    return picked.gather(3, cols)


class Replay:
    """bee/src/replay.rs: episodes of 51 u8 frames and 50 actions."""

    def __init__(self, frames, actions):
        self.frames = frames  # [E, T+1, 64, 64, 3] u8
        self.actions = actions  # [E, T, A] f32

    def sample_frames(self, n, rng):
        e, t1 = self.frames.shape[:2]
        idx = [(rng.randrange(e), rng.randrange(t1)) for _ in range(n)]
        return self.frames[[i for i, _ in idx], [j for _, j in idx]]

    def sample_sequences(self, n, h, rng):
        e, t = self.actions.shape[:2]
        fr, ac = [], []
        for _ in range(n):
            ep = rng.randrange(e)
            s = rng.randint(0, t - h)
            fr.append(self.frames[ep, s:s + h + 1])
            ac.append(self.actions[ep, s:s + h])
        return torch.stack(fr).view(n * (h + 1), 64, 64, 3), torch.stack(ac)


def sample_examples(examples, n, rng):
    k = examples.shape[0]
    return examples[[rng.randrange(k) for _ in range(n)]]


# ---------------------------------------------------------------- the explorer


class Explorer:
    def __init__(self, examples, adam, sn):
        opt = TorchAdam if adam == "torch" else RustAdam
        self.vae = Vae()
        if BF16:
            self.vae = self.vae.to(memory_format=torch.channels_last)
        self.vae_opt = opt(self.vae, LR)
        self.dyn = Dynamics()
        self.dyn_opt = opt(self.dyn, LR)
        self.discs = [Discriminator(sn) for _ in range(DISCRIMINATORS)]
        self.disc_opts = [opt(d, LR) for d in self.discs]
        self.examples = examples
        self.rng = random.Random(0)

    def begin_episode(self, index):
        s = (index * 0xD1B54A32D192ED03) % (1 << 64)
        torch.manual_seed(s >> 1)
        self.rng = random.Random(s)

    def embed(self, u8):
        with torch.no_grad():
            return self.vae.embed(frames_to_tensor(u8))

    def reward(self, z):
        probs = [d.logits(z, False).sigmoid() for d in self.discs]
        return torch.stack(probs, 0).amax(0)

    def plan(self, frame):
        """explore/mod.rs Explorer::plan + planner/cem.rs with 1 iteration (random shooting)."""
        z0 = self.embed(frame)
        with torch.no_grad():
            m, t, a = SAMPLES, HORIZON, ACTION
            seqs = torch.rand(m, t, a) * 2.0 + -1.0
            # world.rs rollout: K = 1 dynamics model, stacked; trajectory_score: mean over K.
            z = z0.expand(m, z0.shape[1])
            preds = torch.stack([self.dyn.rollout(z, seqs)], 0)
            p = preds.mean(0)
            r = self.reward(p.view(m * t, LATENT))
            s = r.view(m, t).sum(1).to(torch.float32).view(m)
            _, idx = s.topk(ELITES, 0, True, True)
            elite = seqs.index_select(0, idx)
            _mean = elite.mean(0)
            _std = elite.std(0, unbiased=False) + 1e-6
            top, idx = s.topk(ELITES, 0, True, True)
            choice = int(torch.randint(ELITES, (1,)).item())
            chosen = int(idx[choice].item())
            actions = seqs.select(0, chosen).flatten().tolist()
            _score = top[choice].item()
            _mean_score = s.mean().item()
        for i in range(0, len(actions), a):
            if self.rng.random() < RANDOM_ACTION_PROB:
                for j in range(i, i + a):
                    actions[j] = self.rng.uniform(-1.0, 1.0)
        return actions

    def vae_step(self, replay):
        agent = replay.sample_frames(BATCH, self.rng)
        ex = sample_examples(self.examples, BATCH, self.rng)
        x = torch.cat([frames_to_tensor(agent), frames_to_tensor(ex)], 0)
        total, _recon, _kl = self.vae.loss(channels_last(random_crop(x, CROP_PAD)), BETA)
        self.vae_opt.backward_step(total)
        return total.item()

    def dynamics_step(self, replay):
        frames, actions = replay.sample_sequences(BATCH, HORIZON, self.rng)
        z = self.embed(frames).view(BATCH, HORIZON + 1, -1)
        loss = self.dyn.loss(z, actions)
        self.dyn_opt.backward_step(loss)
        return loss.item()

    def disc_step(self, replay):
        total = 0.0
        for d, opt in zip(self.discs, self.disc_opts):
            pos = sample_examples(self.examples, BATCH, self.rng)
            neg = replay.sample_frames(BATCH, self.rng)
            x = torch.cat([frames_to_tensor(pos), frames_to_tensor(neg)], 0)
            with torch.no_grad():
                z = self.vae.embed(channels_last(random_crop(x, CROP_PAD))).float()
            y = torch.cat([torch.ones(BATCH), torch.zeros(BATCH)], 0)
            lam = torch.rand(2 * BATCH)  # Beta(1, 1)
            perm = torch.randperm(z.shape[0])
            lz = lam.unsqueeze(1)
            zm = z * lz + z.index_select(0, perm) * (1.0 - lz)
            ym = y * lam + y.index_select(0, perm) * (1.0 - lam)
            loss = F.binary_cross_entropy_with_logits(d.logits(zm, True), ym)
            opt.backward_step(loss)
            total += loss.item()
        return total / len(self.discs)

    def train(self, replay):
        vae, dyn = [], []
        for _ in range(UPDATES):
            vae.append(self.vae_step(replay))
            dyn.append(self.dynamics_step(replay))
        rew = self.disc_step(replay)
        return sum(vae) / len(vae), sum(dyn) / len(dyn), rew


def median(v):
    return sorted(v)[len(v) // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2, help="torch intra-op threads (0 = every core)")
    ap.add_argument("--episodes", type=int, default=5, help="timed episodes after 1 warm-up")
    ap.add_argument("--adam", choices=["torch", "rust"], default="torch")
    ap.add_argument("--sn", choices=["manual", "torch"], default="manual")
    ap.add_argument("--bf16", action="store_true", help="bf16 autocast, channels_last, fused Adam")
    args = ap.parse_args()
    global BF16
    BF16 = args.bf16

    threads = args.threads or torch.get_num_threads()
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)

    def noise(*shape):
        return torch.randint(0, 256, shape, dtype=torch.uint8, generator=gen)

    examples = noise(100, 64, 64, 3)
    frames = noise(20, 51, 64, 64, 3)
    acts = torch.tensor([((i * 7919) % 200) / 100.0 - 1.0 for i in range(50 * 5)], dtype=torch.float32)
    replay = Replay(frames, acts.view(1, 50, 5).expand(20, 50, 5).contiguous())
    frame = noise(1, 64, 64, 3)
    ex = Explorer(examples, args.adam, args.sn)
    print(
        f"torch_episode.py: paper models (L={LATENT}, LSTM dynamics, {DISCRIMINATORS} discriminators), "
        f"{PLANS} plans of {SAMPLES}×{HORIZON}, {UPDATES} updates, batch {BATCH}, torch threads {threads}, "
        f"torch {torch.__version__}, adam {args.adam}, sn {args.sn}, "
        f"{'bf16 autocast + channels_last + fused Adam' if BF16 else 'fp32'}"
    )
    plans, updates, totals = [], [], []
    for i in range(args.episodes + 1):
        ex.begin_episode(i)
        t0 = time.perf_counter()
        with autocast():
            for _ in range(PLANS):
                ex.plan(frame)
        plan_ms = (time.perf_counter() - t0) * 1e3
        t1 = time.perf_counter()
        with autocast():
            ex.train(replay)
        update_ms = (time.perf_counter() - t1) * 1e3
        if i > 0:
            plans.append(plan_ms)
            updates.append(update_ms)
            totals.append(plan_ms + update_ms)
    print(f"plan_ms {median(plans):.1f}  (per plan {median(plans) / 5.0:.1f})")
    print(f"update_ms {median(updates):.1f}")
    print(f"episode_compute_ms {median(totals):.1f}")


if __name__ == "__main__":
    main()
