"""The precision learning check over several seeds (docs/results/precision.md).

One seed per precision cannot tell a bf16 effect from run-to-run chaos: the dynamics loss swings
10x within a run. This compares, per seed, bf16 with fp32 on the issue's three figures (last-50
mean VAE loss, last-50 mean dynamics loss, interaction rate over episodes 101-200), and sets the
bf16-fp32 gap beside the spread between fp32 runs of different seeds. Standard library only.

    python3 scripts/analysis/precision_seeds.py DIR
DIR holds metrics-bf16-s<seed>.csv and metrics-fp32-s<seed>.csv (seed 0 may be metrics-bf16.csv).
"""
import csv
import glob
import math
import os
import re
import sys
from itertools import combinations


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def mean(v):
    return sum(v) / len(v)


def figures(rs):
    tail = rs[150:200]
    inter = [int(r["interaction"]) for r in rs[100:200] if r["interaction"] != ""]
    return {
        "vae": mean([float(r["vae_loss"]) for r in tail]),
        "dyn": mean([float(r["dynamics_loss"]) for r in tail]),
        "inter": sum(inter) / len(inter),
        "k": sum(inter),
        "n": len(inter),
    }


def wilson(k, n, z=1.959964):
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def load(d):
    runs = {}
    for path in glob.glob(os.path.join(d, "metrics-*.csv")):
        m = re.fullmatch(r"metrics-(bf16|fp32)(?:-s(\d+))?\.csv", os.path.basename(path))
        if not m:
            continue
        rs = rows(path)
        if len(rs) < 200:
            print(f"skipping {path}: {len(rs)} episodes, needs 200")
            continue
        runs[(m.group(1), int(m.group(2) or 0))] = figures(rs)
    return runs


def main():
    runs = load(sys.argv[1])
    seeds = sorted({s for (_, s) in runs})
    print("seed | precision | VAE last 50 | dynamics last 50 | interaction 101-200 [95% Wilson]")
    for s in seeds:
        for p in ("fp32", "bf16"):
            f = runs.get((p, s))
            if f:
                lo, hi = wilson(f["k"], f["n"])
                print(f"{s} | {p} | {f['vae']:.1f} | {f['dyn']:.4f} | {f['inter']:.2f} [{lo:.3f}, {hi:.3f}]")
    print()
    print("relative gap | bf16 vs fp32, same seed | fp32 vs fp32, different seeds")
    for key, name in (("vae", "VAE"), ("dyn", "dynamics")):
        same = [
            (runs[("bf16", s)][key] - runs[("fp32", s)][key]) / runs[("fp32", s)][key]
            for s in seeds
            if ("bf16", s) in runs and ("fp32", s) in runs
        ]
        fp = [runs[("fp32", s)][key] for s in seeds if ("fp32", s) in runs]
        cross = [abs(a - b) / min(a, b) for a, b in combinations(fp, 2)]
        print(
            f"{name} | {', '.join(f'{g:+.1%}' for g in same)} | "
            + (", ".join(f"{g:.1%}" for g in cross) or "n/a (one fp32 seed)")
        )
    pooled = {}
    for p in ("fp32", "bf16"):
        k = sum(runs[(p, s)]["k"] for s in seeds if (p, s) in runs)
        n = sum(runs[(p, s)]["n"] for s in seeds if (p, s) in runs)
        if n:
            pooled[p] = (k, n)
            lo, hi = wilson(k, n)
            print(f"pooled interaction 101-200, {p}: {k}/{n} = {k / n:.3f} [{lo:.3f}, {hi:.3f}]")


if __name__ == "__main__":
    main()
