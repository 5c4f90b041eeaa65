"""The issue-14 queue scripts under scripts/interaction/: how they read a run's status and how
they fail. A setup error (no binary) must not mark a run failed, because lanes.sh skips failed
runs until a person looks at them; an unknown run name must be refused before anything starts."""
import json
import os
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HERE = os.path.join(ROOT, "scripts", "interaction")


def sh(*args, env=None):
    return subprocess.run(["bash", *args], capture_output=True, text=True, timeout=60,
                          env={**os.environ, **(env or {})})


def test_status_reads_state_json_and_says_none_without_one(tmp_path):
    run = tmp_path / "runs" / "door-bee-s0"
    run.mkdir(parents=True)
    (run / "state.json").write_text(json.dumps({"status": "stopped", "episodes_done": 7}))
    assert sh(f"{HERE}/status.sh", str(tmp_path), "door-bee-s0").stdout.strip() == "stopped"
    assert sh(f"{HERE}/status.sh", str(tmp_path), "door-smm-s0").stdout.strip() == "none"
    (run / "state.json").write_text("{truncated")
    assert sh(f"{HERE}/status.sh", str(tmp_path), "door-bee-s0").stdout.strip() == "none"


def test_run_refuses_an_unknown_name_before_starting(tmp_path):
    r = sh(f"{HERE}/run.sh", str(tmp_path), "door/bee-typo-s3")
    assert r.returncode == 2
    assert "unknown run name 'bee-typo'" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_a_missing_binary_is_a_setup_error_not_a_failed_run(tmp_path):
    missing = str(tmp_path / "no-beed")
    r = sh(f"{HERE}/run.sh", str(tmp_path), "door/bee-s7", env={"BEED": missing})
    assert r.returncode == 3
    assert f"no beed binary at {missing}" in r.stderr and "cargo build" in r.stderr
    # The lane stops on it, leaves no claim behind and marks nothing failed, so that the same
    # lanes.sh command resumes the queue once the binary is built.
    r = sh(f"{HERE}/lanes.sh", str(tmp_path), "1", env={"BEED": missing})
    if "nothing left" in r.stdout:
        pytest.skip("every run of the queue is committed, so no lane starts one")
    assert f"no beed binary at {missing}" in r.stderr
    assert os.listdir(tmp_path / "failed") == []
    assert os.listdir(tmp_path / "claims") == []


def test_the_queue_is_round_2s_order_and_list_starts_nothing(tmp_path):
    r = sh(f"{HERE}/lanes.sh", str(tmp_path), "--list")
    assert r.returncode == 0, r.stderr
    rows = [line.split() for line in r.stdout.splitlines()]
    runs = [run for run, _ in rows]
    # Per domain Random's three seeds first, then the learned methods seed by seed.
    assert runs[:8] == ["door/random-s0", "door/random-s1", "door/random-s2", "door/bee-s0",
                        "door/smm-s0", "door/smm-released-s0", "door/disagreement-s0", "door/bee-s1"]
    # Parts 2.1-2.3: every method of the protocol, seeds 0-2, in every domain, before part 2.4.
    first = runs.index("blocks/bee-released-examples-s0")
    for d in ("door", "drawer", "blocks"):
        for m in ("bee", "smm", "smm-released", "disagreement", "random"):
            for seed in range(3):
                assert runs.index(f"{d}/{m}-s{seed}") < first
    assert len(runs) == len(set(runs)) == 84
    # A committed run says so; an empty data folder starts nothing and claims nothing.
    assert dict(rows)["door/random-s0"] == "committed"
    assert {st for _, st in rows} <= {"committed", "queued"}
    assert not (tmp_path / "claims").exists()


def test_table1_trains_on_three_seeds_plus_half_as_many_random_episodes(tmp_path):
    # Every door run finished but smm's seed 2: bee trains on its three seeds plus the extra
    # Random dataset and plans on both door tasks; smm waits.
    for m in ("bee", "smm", "smm-released", "disagreement", "random"):
        for s in (0, 1, 2):
            if (m, s) != ("smm", 2):
                # Round 2's door/bee-s1 is Round 7's run, under its own run id and dataset (its
                # committed config.toml says which).
                name = "door-bee-a9-vae-lr-s1" if (m, s) == ("bee", 1) else f"door-{m}-s{s}"
                run = tmp_path / "runs" / name
                run.mkdir(parents=True)
                (run / "state.json").write_text(json.dumps({"status": "finished"}))
    r = sh(f"{HERE}/table1.sh", str(tmp_path), "120",
           env={"DRY_RUN": "1", "BEE_OFFLINE": "/bin/true", "BEED": "/bin/true",
                # An empty results folder, so that the rows committed so far skip nothing here.
                "TABLE1_OUT": str(tmp_path / "out")})
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    # The extra Random dataset goes through run.sh (which resumes it), 600 episodes at seed 100.
    collect = [x for x in lines if x.startswith("+ env EPISODES=600")]
    assert collect and all(x.endswith(f"/run.sh {tmp_path} door/random-s100") and "RESULTS=" in x
                           for x in collect), collect
    train = [x for x in lines if "train sv2p" in x and "sv2p-door-bee" in x]
    assert len(train) == 1, lines
    for d in ("door-bee-s0", "door-bee-a9-vae-lr-s1", "door-bee-s2", "door-random-s100"):
        assert f"--dataset {d} " in train[0], train[0]
    plans = [x for x in lines if "eval foresight" in x and "sv2p-door-bee" in x]
    assert [p.split("--task ")[1].split()[0] for p in plans] == ["door-5", "door-3"]
    assert all("--trials 120" in p for p in plans)
    assert any(x.startswith("door/smm: pending") and "door-smm-s2" in x for x in lines), lines
    assert any("--random-baseline" in x for x in lines if "sv2p-door-random" in x)
    assert not any("sv2p-door-smm " in x for x in lines)
    # No drawer or blocks run exists: those rows are pending, and a dry run writes nothing.
    assert any(x.startswith("drawer/bee: pending") for x in lines)
    assert not (tmp_path / "table1").exists()
    cfg = open(os.path.join(ROOT, "docs", "results", "interaction", "door", "bee-s1", "config.toml")).read()
    assert 'run_id = "door-bee-a9-vae-lr-s1"' in cfg and 'dataset = "door-bee-a9-vae-lr-s1"' in cfg


def test_the_foresight_table_marks_missing_rows_pending(tmp_path):
    d = tmp_path / "door-5" / "bee"
    d.mkdir(parents=True)
    (d / "foresight.csv").write_text(
        "policy,dataset,trials,successes,rate,ci_low,ci_high,seconds_per_trial\n"
        "sv2p,door-bee@v1,100,40,0.4,0.309,0.498,2.5\n")
    r = subprocess.run(["python3", os.path.join(ROOT, "scripts", "analysis", "foresight_table.py"),
                        str(tmp_path), "bee", "random"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "| door-5 | bee | 100 | 40 | 0.400 | [0.309, 0.498] | 2.5 |" in r.stdout
    assert "| door-5 | random | pending |" in r.stdout
    assert "| open-drawer | bee | pending |" in r.stdout
    assert (tmp_path / "table.md").read_text() == r.stdout


def write_metrics(path, rows, cols=("episode", "interaction", "reward_loss", "plan_s")):
    path.write_text(",".join(cols) + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return str(path)


def same_metrics(*paths):
    return subprocess.run(["python3", f"{HERE}/same_metrics.py", *paths], capture_output=True, text=True)


def test_same_metrics_ignores_timings_and_names_the_first_difference(tmp_path):
    a = write_metrics(tmp_path / "a.csv", [(0, 1, 0.69, 3.1), (1, 0, 0.52, 2.9)])
    b = write_metrics(tmp_path / "b.csv", [(0, 1, 0.69, 7.4), (1, 0, 0.52, 8.0)])
    r = same_metrics(a, b)
    assert r.returncode == 0 and "identical over 2 episodes" in r.stdout, r.stdout
    c = write_metrics(tmp_path / "c.csv", [(0, 1, 0.69, 3.1), (1, 1, 0.52, 2.9)])
    r = same_metrics(a, c)
    assert r.returncode == 1 and "episode 1, interaction: 0 vs 1" in r.stdout, r.stdout
    # A newer binary's extra column is named, not compared; a shorter (unfinished) run fails.
    cols = ("episode", "interaction", "reward_loss", "plan_s", "encoder_active")
    d = write_metrics(tmp_path / "d.csv", [(0, 1, 0.69, 1.0, 0.07), (1, 0, 0.52, 1.0, 0.06)], cols)
    r = same_metrics(a, d)
    assert r.returncode == 0 and "not compared: encoder_active" in r.stdout, r.stdout
    e = write_metrics(tmp_path / "e.csv", [(0, 1, 0.69, 1.0, 0.07)], cols)
    r = same_metrics(a, e)
    assert r.returncode == 1 and "first 1 episodes, but 2 vs 1" in r.stdout, r.stdout
    # A missing file is a usage error (2), not a difference (1).
    r = same_metrics(a, str(tmp_path / "missing.csv"))
    assert r.returncode == 2 and "cannot read it" in r.stderr, r.stderr


def test_recollect_needs_a_committed_run_to_check_against(tmp_path):
    r = sh(f"{HERE}/run.sh", str(tmp_path), "door/bee-s7", env={"RECOLLECT": "1"})
    assert r.returncode == 2
    assert "no committed metrics.csv" in r.stderr
    assert not (tmp_path / "runs").exists()
