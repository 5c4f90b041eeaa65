#!/usr/bin/env bash
# The README's first command: set everything up, build beed, and run the main job.
# (Until the collector lands, the main job is `beed doctor`: an installation check that loads
# libtorch, renders a MuJoCo frame headless into ./data/doctor/ and prints versions and paths.)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh "$@"
. scripts/env.sh
echo "==> building beed (release; the first build takes a few minutes)"
cargo build --release --locked -p daemon --bin beed
echo "==> beed doctor"
target_dir="${CARGO_TARGET_DIR:-$root/target}"
"$target_dir/release/beed" doctor --out "${BEED_DATA_DIR:-$root/data}/doctor"
