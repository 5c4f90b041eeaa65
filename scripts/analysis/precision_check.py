"""The precision learning check (docs/results/precision.md), from two runs' metrics.csv.

Passes when, over the last 50 episodes, the bf16 run's mean VAE loss and mean dynamics loss are
within 5% of the fp32 run's, and its interaction rate over episodes 101-200 lies inside the fp32
run's 95% Wilson interval. Standard library only.

    python3 scripts/analysis/precision_check.py BF16_METRICS_CSV FP32_METRICS_CSV
"""
import csv
import math
import sys


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def mean(rs, key):
    v = [float(r[key]) for r in rs if r[key] not in ("", None)]
    return sum(v) / len(v)


def wilson(k, n, z=1.959964):
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def main():
    bf, fp = rows(sys.argv[1]), rows(sys.argv[2])
    assert len(bf) >= 200 and len(fp) >= 200, "both runs need 200 episodes"
    ok = True
    for key in ("vae_loss", "dynamics_loss"):
        b, f = mean(bf[150:200], key), mean(fp[150:200], key)
        rel = (b - f) / f
        good = abs(rel) <= 0.05
        ok &= good
        print(f"{key} over episodes 151-200: bf16 {b:.5g}, fp32 {f:.5g} ({rel:+.1%}) {'ok' if good else 'FAIL'}")
    kb = sum(int(r["interaction"]) for r in bf[100:200])
    kf = sum(int(r["interaction"]) for r in fp[100:200])
    lo, hi = wilson(kf, 100)
    good = lo <= kb / 100 <= hi
    ok &= good
    print(f"interaction rate over episodes 101-200: bf16 {kb / 100:.2f}, fp32 {kf / 100:.2f} "
          f"(95% Wilson interval {lo:.3f}-{hi:.3f}) {'ok' if good else 'FAIL'}")
    print("PASS" if ok else "FAIL")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
