"""scripts/analysis/protocol.py on a small fixture, against hand computations."""
import csv
import importlib.util
import io
import os

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location(
    "protocol", os.path.join(HERE, "..", "analysis", "protocol.py"))
protocol = importlib.util.module_from_spec(spec)
spec.loader.exec_module(protocol)


def write_run(root, domain, name, hits, episodes=400, dead_from=None):
    """A run whose episodes 100-399 interact `hits` times (the first ones), warm-up none."""
    d = os.path.join(root, domain, name)
    os.makedirs(d)
    with open(os.path.join(d, "metrics.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "interaction", "encoder_alive"])
        for i in range(episodes):
            hit = 1 if 100 <= i < 100 + hits else 0
            alive = 0 if dead_from is not None and i >= dead_from else 1
            w.writerow([i, hit, alive])


def fixture(tmp, baselines=protocol.BASELINES):
    root = str(tmp)
    for s, h in enumerate([180, 150, 210]):  # 0.6, 0.5, 0.7
        write_run(root, "door", f"bee-s{s}", h)
    for b in baselines:
        for s, h in enumerate([60, 75, 45]):  # 0.2, 0.25, 0.15
            write_run(root, "door", f"{b}-s{s}", h)
    return root


def test_seed_means_t_intervals_and_the_ratio(tmp_path):
    runs = protocol.load(fixture(tmp_path))
    out = io.StringIO()
    stats, verdict = protocol.report(runs, out=out)
    m, sd, n, half = stats[("door", "bee")]
    assert (round(m, 6), round(sd, 6), n) == (0.6, 0.1, 3)
    assert abs(half - 4.303 * 0.1 / 3 ** 0.5) < 1e-9
    r, (lo, hi) = protocol.ratio(stats[("door", "bee")], stats[("door", "random")])
    # By hand: se of the log ratio 0.17347, Welch df 3.4846, t 2.9562.
    assert abs(r - 3.0) < 1e-9
    assert abs(lo - 1.796) < 0.01 and abs(hi - 5.011) < 0.02, (lo, hi)
    assert verdict == {"door": True}
    assert "| door | random | 3.00 | [1.80, 5.01] | yes |" in out.getvalue()


def test_a_missing_baseline_leaves_the_claim_undecided_and_failed_runs_are_marked(tmp_path):
    root = fixture(tmp_path, baselines=["random"])
    write_run(root, "door", "smm-s0", 10, dead_from=150)
    write_run(root, "door", "disagreement-s0", 10, episodes=300)
    runs = protocol.load(root)
    out = io.StringIO()
    _, verdict = protocol.report(runs, out=out)
    text = out.getvalue()
    assert verdict == {"door": None}
    assert "| door | smm-released | not run | | no |" in text
    assert ("| door | not decided: fewer than 3 seeds of smm, smm-released, disagreement; "
            "on the runs so far it does not hold |") in text
    assert "failed: encoder dead 250 episodes in a row" in text
    assert "failed: 300 of 400 episodes" in text
    # A failed run counts in the mean, and is left out only in the table that says so.
    out = io.StringIO()
    stats, _ = protocol.report(runs, out=out, drop_failed=True)
    assert ("door", "smm") not in stats and "failed runs left out" in out.getvalue()


def test_every_seed_run_decides_the_claim_either_way(tmp_path):
    root = fixture(tmp_path)
    # BEE's seed 2 interacts as often as the baselines: the ratio falls under 2 everywhere.
    import shutil
    shutil.rmtree(os.path.join(root, "door", "bee-s2"))
    write_run(root, "door", "bee-s2", 45)
    out = io.StringIO()
    _, verdict = protocol.report(protocol.load(root), out=out)
    assert verdict == {"door": False}
    assert "| door | does not hold |" in out.getvalue()


def test_a_domain_with_baselines_only_is_listed_as_not_decided(tmp_path):
    root = fixture(tmp_path)
    for s in range(3):
        write_run(root, "drawer", f"random-s{s}", 30)
    out = io.StringIO()
    _, verdict = protocol.report(protocol.load(root), out=out)
    assert verdict == {"door": True, "drawer": None}
    assert ("| drawer | not decided: fewer than 3 seeds of bee, smm, smm-released, disagreement; "
            "BEE has no run yet |") in out.getvalue()
    assert "| drawer | random |" not in out.getvalue().split("BEE / baseline")[1], "no ratio rows"


def test_no_runs_exits_2(tmp_path):
    assert protocol.main(["protocol.py", str(tmp_path)]) == 2
