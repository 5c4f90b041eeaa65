#!/usr/bin/env bash
# The episode-compute table: `beed bench episode` for bee, disagreement and smm, in fp32 and
# bf16, at 1 and 2 threads (the two-thread figures use the training pipeline), printed as a
# Markdown table of episode_compute_ms. Then one `--compare` run (BEE, bf16 and fp32, 2 threads)
# against the PyTorch twin. Run it on an otherwise idle machine:
#   bench/episode_table.sh [episodes per figure, default 3]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$root/scripts/env.sh"
beed="${CARGO_TARGET_DIR:-$root/target}/release/beed"
[ -x "$beed" ] || { echo "build beed first: cargo build --release -p daemon" >&2; exit 2; }
n="${1:-3}"
ms() { "$beed" bench episode --episodes "$n" "$@" | awk '/^episode_compute_ms/ {print $2}'; }
echo "| method | fp32, 1 thread | fp32, 2 threads | bf16, 1 thread | bf16, 2 threads |"
echo "|---|---|---|---|---|"
for m in bee disagreement smm; do
  row="| $m"
  for p in fp32 bf16; do
    for t in 1 2; do
      row="$row | $(ms --method "$m" --precision "$p" --threads "$t")"
    done
  done
  echo "$row |"
done
for p in bf16 fp32; do
  "$beed" bench episode --episodes "$n" --threads 2 --precision "$p" --compare | grep -v "^  twin"
done
