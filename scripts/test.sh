#!/usr/bin/env bash
# The README's second command: set everything up and run the whole test suite, with the same
# formatting and lint gates as CI (.ci/run calls exactly this).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh --test "$@"
. scripts/env.sh
echo "==> pytest robot/bridge (the Panda bridge against its fake robot)"
"$BEED_CACHE/venv-test/bin/python" -m pytest -q robot/bridge/tests
echo "==> cargo fmt --check"
cargo fmt --all --check
echo "==> cargo clippy (warnings are errors)"
cargo clippy --release --locked --workspace --all-targets -- -D warnings
echo "==> cargo build (the end-to-end tests drive the real binaries)"
cargo build --release --locked --workspace --bins
echo "==> cargo test"
cargo test --release --locked --workspace
echo "==> pytest scripts/tests (the Ray launcher, on the release beed)"
BEED_BIN="${CARGO_TARGET_DIR:-$root/target}/release/beed" "$BEED_CACHE/venv-test/bin/python" -m pytest -q scripts/tests
echo "==> pytest tests/browser (the dashboard in headless Chromium, on the release beed)"
BEED_BIN="${CARGO_TARGET_DIR:-$root/target}/release/beed" "$BEED_CACHE/venv-test/bin/python" -m pytest -q tests/browser
