#!/usr/bin/env python3
"""Table 1 of round 2 (issue 31 part 4) from the foresight.csv files that
scripts/interaction/table1.sh writes: one row per task and data method, the random-actions row
per task, Wilson intervals, and a pending row for each task and method that has no results yet.
Writes ROOT/table.md and prints it.

Usage: python3 scripts/analysis/foresight_table.py ROOT METHOD...
"""
import csv
import os
import sys

TASKS = ("open-drawer", "door-5", "door-3", "green-block-left", "blue-block-right")


def table(root, methods):
    out = ["| task | data (seeds 0-2 + half as many Random episodes) | trials | successes | success rate | 95% Wilson | s/trial |",
           "|---|---|---:|---:|---:|---|---:|"]
    for task in TASKS:
        for m in methods:
            f = os.path.join(root, task, m, "foresight.csv")
            if not os.path.exists(f):
                out.append(f"| {task} | {m} | pending | | | | |")
                continue
            for r in csv.DictReader(open(f)):
                data = "random actions (no model)" if r["policy"] == "random actions" else m
                out.append(f"| {task} | {data} | {r['trials']} | {r['successes']} | {float(r['rate']):.3f} | "
                           f"[{float(r['ci_low']):.3f}, {float(r['ci_high']):.3f}] | "
                           f"{float(r['seconds_per_trial']):.1f} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    text = table(sys.argv[1], sys.argv[2:])
    open(os.path.join(sys.argv[1], "table.md"), "w").write(text)
    print(text, end="")
