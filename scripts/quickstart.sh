#!/usr/bin/env bash
# The README's first command: set everything up, build beed, check the installation
# (`beed doctor`), and run the main job: a short simulated BEE collection (blocks domain, pink
# target, `tiny` preset) into ./data (override with BEED_DATA_DIR), whose dataset it then lists.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh "$@"
. scripts/env.sh
echo "==> building beed (release; the first build takes a few minutes)"
cargo build --release --locked -p daemon --bin beed
target_dir="${CARGO_TARGET_DIR:-$root/target}"
beed="$target_dir/release/beed"
data="${BEED_DATA_DIR:-$root/data}"
echo "==> beed doctor"
"$beed" doctor --out "$data/doctor"
echo "==> beed collect: 12 episodes of BEE on the blocks domain (tiny models, about a minute)"
"$beed" collect --data-dir "$data" --domain blocks --target pink --method bee --preset tiny \
  --episodes 12 --examples 20 --dataset quickstart-blocks-bee --run-id "quickstart-$(date +%s)"
ds="$data/datasets/quickstart-blocks-bee"
v="$ds/versions/$(cat "$ds/CURRENT")"
echo "==> the dataset: $v (a LeRobot v3.0 root; columns described in schema/DATASET.md)"
cat <<PY
Load it from Python:
  import pyarrow.parquet as pq, glob
  frames = pq.ParquetDataset(sorted(glob.glob("$v/data/*/*.parquet"))).read().to_pandas()
or, with lerobot >= 0.4 installed:
  from lerobot.datasets.lerobot_dataset import LeRobotDataset
  ds = LeRobotDataset("beed/quickstart", root="$v")
PY
