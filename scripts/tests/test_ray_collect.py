"""scripts/ray_collect.py on a local Ray with 2 workers: one task's `beed` is killed with
SIGKILL mid-run, Ray retries it, and the final version holds exactly the requested episodes,
none twice. Needs the release `beed` (cargo build --release) or $BEED_BIN."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pyarrow.parquet as pq

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import ray_collect  # noqa: E402

BEED = os.environ.get("BEED_BIN", os.path.join(ROOT, "target", "release", "beed"))
os.environ.setdefault("MUJOCO_GL", "egl")
EPISODES = 3


def beed_pids(run_id, worker):
    """Pids of `beed collect` processes of worker `worker` of job `run_id`."""
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                args = f.read().split(b"\0")
        except OSError:
            continue
        # A process that merely mentions the job (no --worker) is skipped, not an error that
        # would abort the whole scan.
        if b"collect" in args and run_id.encode() in args and b"--worker" in args[:-1]:
            if args[args.index(b"--worker") + 1] == str(worker).encode():
                out.append(int(pid))
    return out


def test_a_killed_worker_is_retried_and_the_dataset_is_exact(tmp_path):
    data = tmp_path / "data"
    killed = []
    launcher_done = threading.Event()

    def killer():
        state = data / "runs" / "rayjob-w0" / "state.json"
        t0 = time.time()
        # Gives up when the launcher returns: the assert on `killed` then says what went wrong.
        while time.time() - t0 < 600 and not launcher_done.is_set():
            try:
                if json.loads(state.read_text()).get("episodes_done", 0) >= 1:
                    pids = beed_pids("rayjob", 0)
                    if pids:
                        for p in pids:
                            os.kill(p, signal.SIGKILL)
                        killed.extend(pids)
                        return
            except (OSError, ValueError):
                pass
            time.sleep(0.05)

    t = threading.Thread(target=killer)
    t.start()
    try:
        rc = ray_collect.main([
            "--workers", "2", "--data-dir", str(data), "--dataset", "ray-ds", "--run-id", "rayjob",
            "--episodes", str(EPISODES), "--beed", BEED, "--",
            "--domain", "drawer", "--preset", "tiny", "--method", "random", "--episode-length", "8",
            "--examples", "4",
        ])
    finally:
        launcher_done.set()
        t.join()
    assert rc == 0
    assert killed, ("the test should have killed worker 0's beed mid-run, but it never saw one "
                    "running after its first episode (did worker 0 finish between two polls?)")
    ds = data / "datasets" / "ray-ds"
    current = (ds / "CURRENT").read_text().strip()
    eps = pq.read_table(ds / "versions" / current / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    got = sorted((e["run_id"], e["run_episode_index"]) for e in eps)
    assert got == sorted((f"rayjob-w{i}", k) for i in range(2) for k in range(EPISODES))
    assert [e["episode_index"] for e in eps] == list(range(2 * EPISODES))
    # The retry resumed the killed run: it finished with all its episodes.
    state = json.loads((data / "runs" / "rayjob-w0" / "state.json").read_text())
    assert (state["status"], state["episodes_done"]) == ("finished", EPISODES)
    verify = subprocess.run([BEED, "verify", str(data), "ray-ds"], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_one_learner_and_two_workers_make_one_agent(tmp_path):
    """--learner: one `beed learn` task trains for both workers, which act with its snapshots;
    every episode names the learner's snapshot (or, in warm-up before its first one, the
    worker's own initial weights), and the learner trained on every episode."""
    data = tmp_path / "data"
    rc = ray_collect.main([
        "--workers", "2", "--data-dir", str(data), "--dataset", "ray-l", "--run-id", "rayl",
        "--episodes", "2", "--learner", "--max-policy-lag", "1", "--beed", BEED, "--",
        "--domain", "drawer", "--preset", "tiny", "--method", "bee", "--episode-length", "8",
        "--examples", "4",
    ])
    assert rc == 0
    ds = data / "datasets" / "ray-l"
    current = (ds / "CURRENT").read_text().strip()
    eps = pq.read_table(ds / "versions" / current / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert sorted((e["run_id"], e["run_episode_index"]) for e in eps) == [
        ("rayl-w0", 0), ("rayl-w0", 1), ("rayl-w1", 0), ("rayl-w1", 1)]
    learner = ray_collect.learner_id(ray_collect.parse(["--workers", "2", "--data-dir", "d",
        "--dataset", "x", "--run-id", "rayl", "--episodes", "2"]))
    for e in eps:
        assert e["policy_sha256"] and len(e["policy_sha256"]) == 64, e
        assert e["policy_run"] == learner or (e["run_episode_index"] == 0 and e["policy_run"] == e["run_id"]), e
    assert any(e["policy_run"] == learner for e in eps)
    state = json.loads((data / "runs" / learner / "state.json").read_text())
    assert (state["status"], state["episodes_done"]) == ("finished", 4)
    verify = subprocess.run([BEED, "verify", str(data), "ray-l"], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr
