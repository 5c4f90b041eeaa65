#!/usr/bin/env python3
"""Builds the workspace's unit and integration test binaries once, then runs them side by side.

`cargo test` runs its test binaries one after another. Ours are mostly single-threaded (libtorch
at one thread, subprocesses, fsyncs), so on a 2-core machine one binary at a time leaves a core
idle for much of the suite. This runs JOBS binaries at a time (default: the CPU count), the
slowest first by the times the previous run recorded (in the target folder), each in its
package's folder as cargo would, and prints each binary's output only when it fails. The
binaries in SERIAL time real processes against real deadlines (a watchdog, kills between
commits), so they run afterwards, alone, as `cargo test` would run them.

Usage: python3 scripts/test_binaries.py [--jobs N] [-- ARGS for every test binary]
"""
import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor


# (target name, package folder) of the binaries that must not share the machine.
SERIAL = {("crash", "schema"), ("panda", "daemon"), ("panda", "tests"), ("load", "tests")}


def build():
    """The test executables: [(name, path, package dir)], after building them."""
    # --tests: the libraries and binaries whose manifests leave `test = true` (those with unit
    # tests), and every integration test; not the examples, which clippy type-checks.
    cmd = ["cargo", "test", "--release", "--locked", "--workspace", "--tests",
           "--no-run", "--message-format=json-render-diagnostics"]
    out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    if out.returncode != 0:
        sys.exit(f"test_binaries: building the tests failed ({' '.join(cmd)})")
    found = []
    for line in out.stdout.splitlines():
        try:
            m = json.loads(line)
        except ValueError:
            continue
        if m.get("reason") == "compiler-artifact" and m.get("profile", {}).get("test") and m.get("executable"):
            name = f"{m['target']['name']} ({m['target']['kind'][0]}, {os.path.basename(os.path.dirname(m['manifest_path']))})"
            serial = (m["target"]["name"], os.path.basename(os.path.dirname(m["manifest_path"]))) in SERIAL
            found.append((name, m["executable"], os.path.dirname(m["manifest_path"]), serial))
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="binaries at a time")
    ap.add_argument("args", nargs="*", help="passed to every test binary (after --)")
    a = ap.parse_args()
    target = os.environ.get("CARGO_TARGET_DIR") or os.path.join(os.getcwd(), "target")
    times_path = os.path.join(target, "test-binary-times.json")
    try:
        with open(times_path) as f:
            last = json.load(f)
    except (OSError, ValueError):
        last = {}
    bins = build()
    # Slowest first; a binary with no recorded time counts as slow.
    bins.sort(key=lambda b: -last.get(b[0], 1e9))
    print(f"running {len(bins)} test binaries, {a.jobs} at a time", flush=True)

    def run(b):
        name, exe, cwd, _serial = b
        env = dict(os.environ, CARGO_MANIFEST_DIR=cwd)
        t0 = time.monotonic()
        p = subprocess.run([exe, *a.args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True, errors="replace")
        dt = time.monotonic() - t0
        summary = [l for l in p.stdout.splitlines() if l.startswith("test result:")]
        status = "ok" if p.returncode == 0 else f"FAILED (exit {p.returncode})"
        print(f"  {status:>6}  {dt:6.1f} s  {name}  {summary[-1][13:] if summary else ''}", flush=True)
        if p.returncode != 0:
            print(f"---- output of {name} ({exe}) ----\n{p.stdout}\n---- end of {name} ----", flush=True)
        return name, dt, p.returncode

    t0 = time.monotonic()
    with ThreadPoolExecutor(max_workers=a.jobs) as pool:
        results = list(pool.map(run, [b for b in bins if not b[3]]))
    print(f"  ({time.monotonic() - t0:.0f} s side by side; now the timed ones, alone)", flush=True)
    results += [run(b) for b in bins if b[3]]
    times = {n: round(dt, 1) for n, dt, _ in results}
    try:
        with open(times_path, "w") as f:
            json.dump(times, f, indent=1, sort_keys=True)
    except OSError:
        pass
    failed = [n for n, _, rc in results if rc != 0]
    if failed:
        sys.exit(f"test_binaries: {len(failed)} of {len(results)} test binaries failed: {', '.join(failed)}")
    print(f"all {len(results)} test binaries passed in {time.monotonic() - t0:.0f} s")


if __name__ == "__main__":
    main()
