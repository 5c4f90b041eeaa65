#!/usr/bin/env python3
"""Builds the workspace's unit and integration test binaries once, then runs them side by side.

The same build makes the release binaries (`beed`, `bee-offline`) that the end-to-end tests and
scripts/tests drive: cargo builds a package's binaries for its integration tests, and this
checks that it did.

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
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor


# The release binaries that the end-to-end tests and scripts/tests run.
RELEASE_BINS = ("beed", "bee-offline")

# (target name, package folder) of the binaries that must not share the machine.
SERIAL = {("crash", "schema"), ("panda", "daemon"), ("panda", "tests"), ("load", "tests")}


def _json(line):
    """One line of cargo's JSON messages, or None."""
    try:
        return json.loads(line)
    except ValueError:
        return None


def build():
    """The test executables: [(name, path, package dir)], after building them."""
    # --tests: the libraries and binaries whose manifests leave `test = true` (those with unit
    # tests), and every integration test; not the examples, which clippy type-checks.
    cmd = ["cargo", "test", "--release", "--locked", "--workspace", "--tests",
           "--no-run", "--message-format=json-render-diagnostics"]
    out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    if out.returncode != 0:
        sys.exit(f"test_binaries: building the tests failed ({' '.join(cmd)})")
    artifacts = [m for m in map(_json, out.stdout.splitlines())
                 if m and m.get("reason") == "compiler-artifact" and m.get("executable")]
    # The end-to-end tests and scripts/tests drive the release binaries, which this build makes
    # because daemon's and offline's integration tests need them (there is no separate build).
    bins = {m["target"]["name"] for m in artifacts
            if m["target"]["kind"] == ["bin"] and not m.get("profile", {}).get("test")}
    missing = [b for b in RELEASE_BINS if b not in bins]
    if missing:
        sys.exit(f"test_binaries: the build made no {', '.join(missing)} binary; the end-to-end "
                 "tests need it (does its package still have integration tests?)")
    found = []
    for m in artifacts:
        if m.get("profile", {}).get("test"):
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
    t_build = time.monotonic()
    bins = build()
    print(f"built the binaries and test binaries in {time.monotonic() - t_build:.0f} s", flush=True)
    # Slowest first; a binary with no recorded time counts as slow.
    bins.sort(key=lambda b: -last.get(b[0], 1e9))
    print(f"running {len(bins)} test binaries, {a.jobs} at a time", flush=True)

    def run(b):
        name, exe, cwd, _serial = b
        env = dict(os.environ, CARGO_MANIFEST_DIR=cwd)
        t0 = time.monotonic()
        with tempfile.TemporaryFile() as log:
            p = subprocess.Popen([exe, *a.args], cwd=cwd, env=env, stdout=log,
                                 stderr=subprocess.STDOUT)
            # wait4 gives the binary's own CPU time (its children's included once reaped), so
            # the line shows how much of its wall time it kept a core busy.
            _, status, ru = os.wait4(p.pid, 0)
            rc = p.returncode = os.waitstatus_to_exitcode(status)  # so Popen never reaps it again
            dt = time.monotonic() - t0
            log.seek(0)
            out = log.read().decode(errors="replace")
        cpu = ru.ru_utime + ru.ru_stime
        summary = [l for l in out.splitlines() if l.startswith("test result:")]
        state = "ok" if rc == 0 else f"FAILED (exit {rc})"
        print(f"  {state:>6}  {dt:6.1f} s  cpu {cpu:6.1f} s  {name}  {summary[-1][13:] if summary else ''}",
              flush=True)
        if rc != 0:
            print(f"---- output of {name} ({exe}) ----\n{out}\n---- end of {name} ----", flush=True)
        return name, dt, rc

    t0 = time.monotonic()
    with ThreadPoolExecutor(max_workers=a.jobs) as pool:
        results = list(pool.map(run, [b for b in bins if not b[3]]))
    print(f"  ({time.monotonic() - t0:.0f} s side by side; now the timed ones, alone)", flush=True)
    results += [run(b) for b in bins if b[3]]
    # Only a full run's times order the next one: a filter or --list would record near-zero times.
    if not a.args:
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
