#!/usr/bin/env bash
# The README's second command: set everything up and run the whole test suite, with the same
# formatting and lint gates as CI (.ci/run calls exactly this).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# Each phase says how long the one before it took, so the CI budget can be tracked.
last=$SECONDS; phase_name="setup"
phase() { echo "    ($phase_name took $((SECONDS - last)) s)"; last=$SECONDS; phase_name=$1; echo "==> $1"; }
trap 'echo "    ($phase_name took $((SECONDS - last)) s; total $SECONDS s)"' EXIT
bash scripts/setup.sh --test "$@"
. scripts/env.sh
# beed re-executes itself once to bound libgomp's spin at barriers unless GOMP_SPINCOUNT or
# OMP_WAIT_POLICY is set (bee/src/device.rs). The tests start beed and bee-offline often, so the
# same value here saves that second load of libtorch (about 0.5 s of CPU) each time, and bounds
# the spin of the test binaries that run libtorch themselves. The doctor test clears it to check
# the re-exec.
export GOMP_SPINCOUNT="${GOMP_SPINCOUNT:-10000}"
phase "pytest robot/bridge (the Panda bridge against its fake robot)"
"$BEED_CACHE/venv-test/bin/python" -m pytest -q robot/bridge/tests
phase "cargo fmt --check"
cargo fmt --all --check
phase "cargo clippy (warnings are errors)"
cargo clippy --release --locked --workspace --all-targets -- -D warnings
phase "cargo build and cargo test (one build of the binaries and test binaries, then the tests side by side: scripts/test_binaries.py)"
# One cargo invocation builds the release binaries (`beed`, `bee-offline`: the end-to-end tests
# drive them, and daemon's and offline's integration tests make cargo build them) and the test
# binaries, so the daemon library and its test-mode copy compile side by side instead of in two
# phases that each end on one busy core.
# Unit and integration tests only: the examples are benchmarks and diagnostics (clippy above
# type-checks them), and there are no doc tests, so linking eight more release binaries and
# running ten empty rustdoc passes would only cost CI time. The same binaries as
# `cargo test --release --locked --workspace --tests` (libraries with unit tests and every
# integration test; crates without unit tests say `test = false`), two at a time, the ones that
# time real deadlines alone at the end.
python3 scripts/test_binaries.py
phase "pytest scripts/tests and tests/browser, side by side (the Ray launcher; the dashboard in headless Chromium; both on the release beed)"
# The two suites spend much of their time starting Ray and Chromium, so side by side they took
# 104 s on 2 cores against 57 + 71 s one after the other. Each one's output is printed whole
# when both are done; the phase fails if either does.
export BEED_BIN="${CARGO_TARGET_DIR:-$root/target}/release/beed"
logs="$(mktemp -d)"
"$BEED_CACHE/venv-test/bin/python" -m pytest -q scripts/tests > "$logs/scripts.log" 2>&1 &
scripts_pid=$!
"$BEED_CACHE/venv-test/bin/python" -m pytest -q tests/browser > "$logs/browser.log" 2>&1 &
browser_pid=$!
failed=""
wait "$scripts_pid" || failed="$failed scripts/tests"
wait "$browser_pid" || failed="$failed tests/browser"
for suite in scripts browser; do echo "--- pytest ($suite)"; cat "$logs/$suite.log"; done
rm -rf "$logs"
if [ -n "$failed" ]; then echo "pytest failed:$failed" >&2; exit 1; fi
