#!/usr/bin/env python3
"""Summarises scripts/analysis/learner_scaling.sh's runs (issue 33, part 7).

For each configuration folder DATA/k<K>-lag<L>/ it reads the wall time the script recorded,
the learner's state.json (busy fraction) and metrics.csv (train and checkpoint seconds), and
each collector's state.json (time spent waiting for a snapshot) and metrics.csv (policy_lag,
acting seconds). It prints one table row per configuration, the staleness distribution, and
what the per-episode times predict for one learner core per four collector cores.
"""
import argparse
import csv
import json
import pathlib
import statistics


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def state(path):
    return json.loads(path.read_text())


def summarise(d: pathlib.Path):
    k, lag = (int(x[1:] if x[0] == "k" else x[3:]) for x in d.name.split("-"))
    t0, t1, fail = d.joinpath("wall").read_text().split()
    wall = float(t1) - float(t0)
    runs = d / "runs"
    learner = state(runs / "learner" / "state.json")
    lrows = rows(runs / "learner" / "metrics.csv")
    actors = sorted(p for p in runs.iterdir() if p.name.startswith("actor-w"))
    lags, act_s, waits = [], [], []
    for a in actors:
        st = state(a / "state.json")
        waits.append((st.get("acting") or {}).get("wait_fraction", 0.0))
        for r in rows(a / "metrics.csv"):
            if r.get("policy_lag"):
                lags.append(int(r["policy_lag"]))
            act_s.append(float(r["plan_s"]) + float(r["step_s"]) + float(r["commit_s"]))
    episodes = learner["episodes_done"]
    lstate = learner.get("learner") or {}
    train = [float(r["train_s"]) + float(r["checkpoint_s"]) for r in lrows]
    return {
        "actors": k,
        "max_policy_lag": lag,
        "episodes": episodes,
        "failed": fail != "0",
        "wall_s": round(wall, 1),
        "episodes_per_s": round(episodes / wall, 4),
        "learner_busy_fraction": round(lstate.get("busy_fraction", float("nan")), 3),
        "learner_s_per_episode": round(statistics.median(train), 2) if train else None,
        "actor_s_per_episode": round(statistics.median(act_s), 2) if act_s else None,
        "actor_wait_fraction": round(statistics.mean(waits), 3) if waits else None,
        "staleness": {str(v): lags.count(v) for v in sorted(set(lags))},
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", type=pathlib.Path, help="the DATA folder learner_scaling.sh filled")
    ap.add_argument("--csv", type=pathlib.Path, help="also write the table here")
    a = ap.parse_args()
    out = [summarise(d) for d in sorted(a.data.iterdir()) if d.joinpath("wall").exists()]
    cols = list(out[0].keys()) if out else []
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in out:
        print("| " + " | ".join(str(r[c]) for c in cols) + " |")
    base = [r for r in out if r["actors"] == 1 and r["learner_s_per_episode"]]
    if base:
        tl, ta = base[0]["learner_s_per_episode"], base[0]["actor_s_per_episode"]
        print(f"\nPer episode, one core each (k=1): learner {tl} s, collector {ta} s.")
        for lag, pred in [(0, 4 / (ta + 4 * tl)), (4, min(1 / tl, 4 / ta))]:
            print(f"Predicted for 1 learner core + 4 collector cores at max_policy_lag {lag}: "
                  f"{pred:.3f} episodes/s")
    if a.csv:
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            for r in out:
                w.writerow({**r, "staleness": json.dumps(r["staleness"], sort_keys=True)})


if __name__ == "__main__":
    main()
