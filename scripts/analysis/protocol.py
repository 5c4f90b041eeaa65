#!/usr/bin/env python3
"""The tables of docs/results/PROTOCOL.md from committed runs (standard library only).

    python3 scripts/analysis/protocol.py [ROOT]      # ROOT: docs/results/interaction

ROOT holds DOMAIN/NAME-sSEED/metrics.csv. NAME is the method (bee, smm, smm-released,
disagreement, random, or a variant such as bee-released-examples). Per run it prints the primary
endpoint (interaction over episodes 100-399), the secondary (300-399) and, where the column
exists, `moved_released` over 100-399, each marked when the run failed (its encoder dead by the
probe for 25 episodes in a row after the warm-up, or fewer than 400 episodes). Per domain and
method: the mean over seeds with a 95% t-interval. Per domain and baseline: BEE / baseline with
a delta-method interval on the log ratio, and the claim check (point >= 2 and lower end >= 1
against every baseline); a domain where BEE or a baseline has fewer than 3 seeds is "not
decided", with what the check reads on the runs so far. Exits 2 when ROOT holds no runs.
"""
import csv
import math
import os
import re
import sys

BASELINES = ["smm", "smm-released", "disagreement", "random"]
SEEDS = 3  # the protocol's seeds per method and domain (0-2); fewer leaves a verdict pending
WARMUP, END, LAST = 100, 400, 100
DEAD_WINDOW = 25

# Two-sided 95% quantiles of Student's t, by degrees of freedom.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 12: 2.179, 15: 2.131, 20: 2.086, 30: 2.042, 60: 2.000,
        1e9: 1.960}


def t975(df):
    """t quantile at (possibly fractional) df: linear in 1/df between tabulated points."""
    if df < 1:
        df = 1.0
    keys = sorted(T975)
    for lo, hi in zip(keys, keys[1:]):
        if lo <= df <= hi:
            w = (1 / lo - 1 / df) / (1 / lo - 1 / hi)
            return T975[lo] + w * (T975[hi] - T975[lo])
    return T975[keys[-1]]


def read_run(path):
    """Per run: endpoints and whether it failed."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    ep = {int(r["episode"]): r for r in rows}
    flag = lambda r, k: int(r[k]) if r.get(k, "") not in ("", None) else None

    def rate(lo, hi, key="interaction"):
        v = [flag(ep[i], key) for i in range(lo, hi) if i in ep]
        v = [x for x in v if x is not None]
        return (sum(v) / len(v), len(v)) if v else (None, 0)

    primary, n = rate(WARMUP, END)
    dead_run, longest = 0, 0
    for i in range(WARMUP, END):
        alive = flag(ep[i], "encoder_alive") if i in ep else None
        dead_run = dead_run + 1 if alive == 0 else 0
        longest = max(longest, dead_run)
    reasons = []
    if longest >= DEAD_WINDOW:
        reasons.append(f"encoder dead {longest} episodes in a row")
    if len(rows) < END:
        reasons.append(f"{len(rows)} of {END} episodes")
    return {
        "primary": primary,
        "n": n,
        "secondary": rate(END - LAST, END)[0],
        "moved_released": rate(WARMUP, END, "moved_released")[0],
        "failed": "; ".join(reasons),
    }


def load(root):
    runs = {}
    for domain in sorted(os.listdir(root)):
        d = os.path.join(root, domain)
        if not os.path.isdir(d):
            continue
        for name in sorted(os.listdir(d)):
            m = re.fullmatch(r"(.+)-s(\d+)", name)
            p = os.path.join(d, name, "metrics.csv")
            if m and os.path.isfile(p):
                runs.setdefault(domain, {}).setdefault(m.group(1), {})[int(m.group(2))] = read_run(p)
    return runs


def summary(values):
    """(mean, sd, n, half-width of the 95% t-interval) over seeds."""
    n = len(values)
    m = sum(values) / n
    if n < 2:
        return m, float("nan"), n, float("nan")
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    return m, sd, n, t975(n - 1) * sd / math.sqrt(n)


def ratio(a, b):
    """BEE / baseline of seed means, with a delta-method 95% interval on the log ratio."""
    (ma, sa, na, _), (mb, sb, nb, _) = a, b
    if mb == 0:
        return float("inf"), None
    if ma == 0:
        return 0.0, None
    va, vb = (sa / ma) ** 2 / na, (sb / mb) ** 2 / nb
    if any(math.isnan(v) for v in (va, vb)):
        return ma / mb, None
    se = math.sqrt(va + vb)
    if se == 0:
        return ma / mb, (ma / mb, ma / mb)
    df = (va + vb) ** 2 / ((va**2 / (na - 1)) + (vb**2 / (nb - 1)))
    h = t975(df) * se
    r = ma / mb
    return r, (r * math.exp(-h), r * math.exp(h))


def fmt(x, d=3):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{d}f}"


def report(runs, endpoint="primary", out=sys.stdout, drop_failed=False):
    p = lambda *a: print(*a, file=out)
    if drop_failed:
        runs = {d: {m: {s: r for s, r in ss.items() if not r["failed"]} for m, ss in ms.items()}
                for d, ms in runs.items()}
    p(f"\n## Endpoint: {endpoint}{' (failed runs left out)' if drop_failed else ''}\n")
    p("| domain | method | seeds | per seed | mean | 95% t-interval |")
    p("|---|---|---|---|---|---|")
    stats = {}
    for domain, methods in runs.items():
        for method, seeds in sorted(methods.items()):
            vals = {s: r[endpoint] for s, r in sorted(seeds.items()) if r[endpoint] is not None}
            if not vals:
                continue
            st = summary(list(vals.values()))
            stats[(domain, method)] = st
            per = ", ".join(
                f"s{s} {fmt(v)}{' (failed: ' + seeds[s]['failed'] + ')' if seeds[s]['failed'] else ''}"
                for s, v in vals.items()
            )
            lo, hi = st[0] - st[3], st[0] + st[3]
            p(f"| {domain} | {method} | {st[2]} | {per} | {fmt(st[0])} | [{fmt(lo)}, {fmt(hi)}] |")
    p("\n| domain | BEE / baseline | ratio | 95% interval | ≥ 2 and lower end ≥ 1 |")
    p("|---|---|---|---|---|")
    verdicts, missing = {}, {}
    for domain in runs:
        short = [m for m in ["bee"] + BASELINES
                 if (domain, m) not in stats or stats[(domain, m)][2] < SEEDS]
        missing[domain] = short
        if (domain, "bee") not in stats:
            # Only baselines so far: no ratio to print, and the verdict says BEE has no run.
            verdicts[domain] = None
            continue
        ok = True
        for b in BASELINES:
            if (domain, b) not in stats:
                p(f"| {domain} | {b} | not run | | no |")
                ok = False
                continue
            r, ci = ratio(stats[(domain, "bee")], stats[(domain, b)])
            passed = ci is not None and r >= 2 and ci[0] >= 1
            ok &= passed
            cis = "not defined" if ci is None else f"[{fmt(ci[0], 2)}, {fmt(ci[1], 2)}]"
            p(f"| {domain} | {b} | {fmt(r, 2)} | {cis} | {'yes' if passed else 'no'} |")
        verdicts[domain] = ok if not short else None
    p(f"\n| domain | BEE ≥ 2× every baseline ({endpoint}) |\n|---|---|")
    for d, ok in verdicts.items():
        if ok is None:
            if (d, "bee") not in stats:
                reading = "BEE has no run yet"
            else:
                reading = "on the runs so far it " + (
                    "would hold" if rule_ok(stats, d) else "does not hold")
            p(f"| {d} | not decided: fewer than {SEEDS} seeds of {', '.join(missing[d])}; "
              f"{reading} |")
        else:
            p(f"| {d} | {'holds' if ok else 'does not hold'} |")
    return stats, verdicts


def rule_ok(stats, domain):
    """The claim check on whatever runs exist (a baseline not run fails it)."""
    for b in BASELINES:
        if (domain, b) not in stats:
            return False
        r, ci = ratio(stats[(domain, "bee")], stats[(domain, b)])
        if ci is None or r < 2 or ci[0] < 1:
            return False
    return True


def main(argv):
    root = argv[1] if len(argv) > 1 else os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "results", "interaction")
    runs = load(root)
    if not runs:
        print(f"protocol.py: no DOMAIN/NAME-sSEED/metrics.csv under {root}", file=sys.stderr)
        return 2
    report(runs, "primary")
    report(runs, "primary", drop_failed=True)
    for e in ["secondary", "moved_released"]:
        report(runs, e)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
