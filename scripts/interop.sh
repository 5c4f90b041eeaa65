#!/usr/bin/env bash
# The opt-in interop checks that need the full torch wheel (not in CI): sets up the interop venv
# (scripts/setup.sh --test --interop, about 5 GB the first time), builds the release beed, and
# runs scripts/interop/ in that venv: d3rlpy (IQL) trains from a `beed export minari` dataset.
# LeRobot video and LeRobot's own dataset tools are not checked here yet (issue 34, parts 2-3).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh --test --interop
. scripts/env.sh
cargo build --release --locked --workspace --bins
BEED_BIN="${CARGO_TARGET_DIR:-$root/target}/release/beed" \
  "$BEED_CACHE/venv-interop/bin/python" -m pytest -q -s -p no:cacheprovider scripts/interop "$@"
