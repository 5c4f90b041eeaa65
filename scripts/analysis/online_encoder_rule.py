#!/usr/bin/env python3
"""The figures of the encoder ablation's online rule (docs/results/encoder/README.md, Rounds 6-7)
from one run's metrics.csv: the episodes from 5 on where criterion 2 (`encoder_alive`) failed,
`enc_fc1`'s lowest and last channel fraction, its slope over episodes 200-399 and where a straight
line through them crosses 10%, the interaction over the planned episodes 100-399, and
`relevance_auc` per 100 episodes.

Usage: python3 scripts/analysis/online_encoder_rule.py RUN/metrics.csv
"""
import csv
import sys

import numpy as np


def main(path):
    rows = list(csv.DictReader(open(path)))
    ep = np.array([int(r["episode"]) for r in rows])
    alive = np.array([r["encoder_alive"] for r in rows])
    fc1 = np.array([float(r["ch_fc1"]) if r["ch_fc1"] else np.nan for r in rows])
    inter = np.array([int(r["interaction"]) for r in rows])
    auc = np.array([float(r["relevance_auc"]) if r.get("relevance_auc") else np.nan for r in rows])
    m = ep >= 5
    fails = ep[m & (alive != "1")]
    print(f"episodes {ep.min()}..{ep.max()} ({len(ep)}); criterion-2 failures from 5: {list(fails)}")
    print(f"enc_fc1 lowest from 5 {np.nanmin(fc1[m]):.3f} last {fc1[-1]:.3f}")
    w = (ep >= 200) & (ep <= 399) & ~np.isnan(fc1)
    if w.sum() > 10:
        b, a = np.polyfit(ep[w], fc1[w], 1)
        if b < 0:
            print(f"enc_fc1 slope 200..{ep[w].max()}: {b * 100:+.4f} per 100 episodes; "
                  f"10% crossing at episode {(0.1 - a) / b:.0f}")
        else:
            print(f"enc_fc1 slope 200..{ep[w].max()}: {b * 100:+.4f} per 100 episodes (not falling)")
    w = (ep >= 100) & (ep <= 399)
    if w.any():
        print(f"interaction 100..{ep[w].max()}: {inter[w].mean():.3f} over {w.sum()} episodes")
    for lo in range(0, 400, 100):
        w = (ep >= lo) & (ep < lo + 100) & ~np.isnan(auc)
        if w.any():
            print(f"relevance_auc {lo}-{lo + 99}: {auc[w].mean():.3f} (n={w.sum()})")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
