#!/usr/bin/env python3
"""Whether two runs' metrics.csv agree on everything but wall-clock timings (the *_s columns):
scripts/interaction/same_metrics.py COMMITTED.csv RECOLLECTED.csv. Prints "identical ..." and
exits 0, or names the first episode and column that differ and exits 1; exits 2 on a file that
is missing or has no episodes. A recollected run (run.sh with RECOLLECT=1) is checked with it."""
import csv
import sys


def rows(path):
    try:
        with open(path, newline="") as f:
            r = list(csv.DictReader(f))
    except OSError as e:
        r, why = None, f"cannot read it: {e.strerror}"
    else:
        why = "it has no episodes"
    if not r:
        print(f"same_metrics: {path}: {why}", file=sys.stderr)
        sys.exit(2)
    return r


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    a, b = rows(sys.argv[1]), rows(sys.argv[2])
    # A newer binary may log more columns: the columns both have are compared, and named.
    cols = [c for c in a[0] if not c.endswith("_s") and c in b[0]]
    only = sorted(set(a[0]) ^ set(b[0]))
    if "episode" not in cols:
        print("same_metrics: no episode column in both files", file=sys.stderr)
        return 2
    for ra, rb in zip(a, b):
        for c in cols:
            if ra[c] != rb[c]:
                print(f"first difference: episode {ra['episode']}, {c}: {ra[c]} vs {rb[c]}")
                return 1
    if len(a) != len(b):
        print(f"identical over the first {min(len(a), len(b))} episodes, but {len(a)} vs {len(b)} episodes")
        return 1
    skipped = f"; in one file only, so not compared: {', '.join(only)}" if only else ""
    print(f"identical over {len(a)} episodes (timing columns ignored{skipped})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
