#!/usr/bin/env bash
# The opt-in interop checks that need full torch wheels (not in CI): sets up the interop venvs
# (scripts/setup.sh --test --interop, about 10 GB the first time), builds the release beed, and
# runs scripts/interop/ in those venvs: d3rlpy (IQL) trains from a `beed export minari` dataset
# (venv-interop); LeRobotDataset decodes the camera of beed's video versions (h264 and av1)
# within a stated PSNR of the PNG frames, with delta_timestamps at every frame, and LeRobot's
# own dataset tools merge, split and delete episodes of beed versions (venv-lerobot, lerobot
# 0.7.1 on Python >= 3.12).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh --test --interop
. scripts/env.sh
cargo build --release --locked --workspace --bins
export BEED_BIN="${CARGO_TARGET_DIR:-$root/target}/release/beed"
"$BEED_CACHE/venv-interop/bin/python" -m pytest -q -s -p no:cacheprovider scripts/interop/test_d3rlpy.py "$@"
"$BEED_CACHE/venv-lerobot/bin/python" -m pytest -q -s -p no:cacheprovider \
  scripts/interop/test_lerobot_video.py scripts/interop/test_lerobot_tools.py "$@"
