#!/usr/bin/env python3
"""Criterion 4 of the encoder ablation (docs/results/encoder/README.md, round 4): criterion 2
at every probe from episode FROM on, read from replay CSVs (`encoder_health`) or a run's
metrics.csv. Prints, per file, the enc_fc1 units, the lowest convolution's channels and the
example spread / sigma at a few episodes, the first failing probe from FROM on, and the verdict.

Usage: python3 scripts/analysis/long_replay.py [--from 200] [--at 0,100,200,299] FILE...
"""
import argparse
import csv

MIN_CONV, MIN_FC, MIN_SNR, FLOOR = 0.25, 0.10, 0.15, 0.01


def rows(path):
    out = []
    with open(path) as f:
        for r in csv.DictReader(f):
            try:
                sigma = float(r.get("mean_sigma") or r.get("posterior_sigma"))
                conv = min(float(r[f"ch_enc{i}"]) for i in range(8))
                out.append(dict(ep=int(r["episode"]), fc=float(r["ch_fc1"]), conv=conv,
                                spread=float(r["example_spread"]), sigma=sigma))
            except (TypeError, ValueError, KeyError):
                continue  # rows without a probe (e.g. Random) or a torn line
    return out


def alive(p):
    return (p["conv"] >= MIN_CONV and p["fc"] >= MIN_FC
            and p["spread"] >= MIN_SNR * p["sigma"] and p["spread"] >= FLOOR)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="start", type=int, default=200)
    ap.add_argument("--at", default="0,100,200,299")
    ap.add_argument("files", nargs="+")
    a = ap.parse_args()
    at = [int(x) for x in a.at.split(",")]
    print("| file | " + " | ".join(f"ep {e}: fc1 / conv / spread÷σ" for e in at)
          + f" | min fc1 from {a.start} | first failing probe from {a.start} | criterion 4 |")
    print("|---|" + "---|" * (len(at) + 3))
    for path in a.files:
        ps = rows(path)
        cells = []
        for e in at:
            p = min(ps, key=lambda p: abs(p["ep"] - e)) if ps else None
            cells.append(f"{p['fc']:.3f} / {p['conv']:.2f} / {p['spread'] / p['sigma']:.2f} (ep {p['ep']})" if p else "-")
        late = [p for p in ps if p["ep"] >= a.start]
        bad = [p for p in late if not alive(p)]
        verdict = "no probe" if not late else ("fails" if bad else "passes")
        print(f"| {path} | " + " | ".join(cells)
              + f" | {min((p['fc'] for p in late), default=float('nan')):.3f}"
              + f" | {bad[0]['ep'] if bad else '-'} | {verdict} |")


if __name__ == "__main__":
    main()
