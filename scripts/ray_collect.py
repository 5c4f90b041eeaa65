#!/usr/bin/env python3
"""Run N `beed collect --worker` processes as Ray tasks against one dataset, with retries.

Each task runs worker i of the job (run id JOB-wi, seed = base seed + i, --episodes per
worker). A task whose `beed` dies (killed, preempted, node lost) is retried by Ray; the retried
worker resumes its run from its checkpoint, and a commit repeated by the retry is recognised
as a duplicate, so no episode is lost or stored twice. When every task is done, the launcher
cuts the dataset (`beed cut`) and prints its new version.

    python scripts/ray_collect.py --workers 8 --data-dir s3://bucket/beed --dataset drawer-bee \\
        --run-id drawer-bee --episodes 50 -- --domain drawer --method bee

With --learner, one more task runs `beed learn` (run id JOB-learner-w0, retried and resumed
like a worker) and every worker acts with its snapshots (`beed collect --learner`) instead of
training its own models: one agent, N collectors; --max-policy-lag goes to the workers.

Arguments after `--` go to every `beed collect` (and to `beed learn`). Without --address, Ray starts locally with
--workers CPUs; with --address (e.g. `auto`), the tasks run on that cluster, where `beed` must
be on each node's PATH (or give --beed). Progress shows each worker's episodes (read from its
run folder when the data location is local; otherwise task completions only).
"""
import argparse
import json
import os
import subprocess
import sys
import time


def parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--workers", type=int, required=True, help="number of collectors (Ray tasks)")
    p.add_argument("--data-dir", required=True, help="data location: a folder shared by the workers, or s3://bucket/prefix")
    p.add_argument("--dataset", required=True, help="the dataset every worker writes")
    p.add_argument("--run-id", required=True, help="the job's name; worker i runs JOB-wi")
    p.add_argument("--episodes", type=int, required=True, help="episodes per worker")
    p.add_argument("--learner", action="store_true", help="one learner task trains for every worker (beed learn)")
    p.add_argument("--max-policy-lag", type=int, default=None, help="with --learner: the workers' max_policy_lag (default 0)")
    p.add_argument("--max-retries", type=int, default=3, help="Ray retries per task (default 3)")
    p.add_argument("--address", default=None, help="a Ray cluster to join (default: start one locally)")
    p.add_argument("--beed", default=os.environ.get("BEED_BIN", "beed"), help="the beed binary (default: $BEED_BIN or beed on PATH)")
    p.add_argument("collect_args", nargs=argparse.REMAINDER, help="-- then arguments for beed collect")
    a = p.parse_args(argv)
    if a.collect_args[:1] == ["--"]:
        a.collect_args = a.collect_args[1:]
    return a


def learner_id(a):
    """The learner's run id: `--worker 0` of job JOB-learner, so a retried task resumes it."""
    return f"{a.run_id}-learner-w0"


def worker_command(a, i):
    cmd = [a.beed, "collect", "--data-dir", a.data_dir, "--dataset", a.dataset,
           "--run-id", a.run_id, "--worker", str(i), "--episodes", str(a.episodes)]
    if a.learner:
        cmd += ["--learner", learner_id(a)]
        if a.max_policy_lag is not None:
            cmd += ["--max-policy-lag", str(a.max_policy_lag)]
    return cmd + a.collect_args


def learner_command(a):
    return [a.beed, "learn", "--data-dir", a.data_dir, "--dataset", a.dataset,
            "--run-id", f"{a.run_id}-learner", "--worker", "0",
            "--episodes", str(a.workers * a.episodes), *a.collect_args]


def episodes_done(a, i, run=None):
    if a.data_dir.startswith("s3://"):
        return None
    try:
        with open(os.path.join(a.data_dir, "runs", run or f"{a.run_id}-w{i}", "state.json")) as f:
            return json.load(f).get("episodes_done", 0)
    except (OSError, ValueError):
        return 0


def main(argv=None):
    a = parse(sys.argv[1:] if argv is None else argv)
    import ray

    if a.address:
        ray.init(address=a.address)
    else:
        ray.init(num_cpus=a.workers + int(a.learner), include_dashboard=False)

    @ray.remote(num_cpus=1, max_retries=a.max_retries, retry_exceptions=True)
    def collect(cmd):
        # Ray retries a task that raises: a killed or failed beed is one.
        r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} exited with {r.returncode}: {r.stderr[-2000:]}")
        return cmd[cmd.index("--worker") + 1]

    tasks = {collect.remote(worker_command(a, i)): i for i in range(a.workers)}
    if a.learner:
        tasks[collect.remote(learner_command(a))] = "learner"
    pending = list(tasks)
    total = a.workers * a.episodes
    last = None
    failed = []
    while pending:
        done, pending = ray.wait(pending, num_returns=len(pending), timeout=1.0)
        for ref in done:
            try:
                ray.get(ref)
            except Exception as e:  # retries exhausted
                failed.append((tasks[ref], e))
        counts = [episodes_done(a, i) for i in range(a.workers)]
        if None in counts:
            line = f"{len(tasks) - len(pending)}/{len(tasks)} tasks done"
        else:
            line = f"{sum(counts)}/{total} episodes  " + " ".join(f"w{i}:{c}" for i, c in enumerate(counts))
            if a.learner:
                line += f"  learner trained {episodes_done(a, 0, learner_id(a))}"
        if line != last:
            print(line, flush=True)
            last = line
    ray.shutdown()
    if failed:
        for i, e in failed:
            print(f"worker {i} failed after {a.max_retries} retries: {e}", file=sys.stderr)
        return 1
    cut = subprocess.run([a.beed, "cut", a.data_dir, a.dataset], capture_output=True, text=True)
    if cut.returncode != 0:
        print(cut.stderr, file=sys.stderr)
        return cut.returncode
    print(cut.stdout.strip(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
