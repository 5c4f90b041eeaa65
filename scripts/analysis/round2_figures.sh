#!/usr/bin/env bash
# Science round 2's figures (issue 31, docs/results/PROTOCOL.md): per domain, each method's
# interaction rate over the last 100 episodes, the mean over its committed seeds with the 95%
# t-interval over seeds as the band, and the loss curves, drawn by `beed compare` from every
# committed docs/results/interaction/DOMAIN/NAME-sSEED/metrics.csv. Writes
# docs/results/interaction/DOMAIN.png and DOMAIN-losses.png and prints compare's tables.
#   scripts/analysis/round2_figures.sh
# BEED overrides the binary (default: $CARGO_TARGET_DIR/release/beed, else target/release/beed).
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
bin=${BEED:-${CARGO_TARGET_DIR:-$here/target}/release/beed}
[ -x "$bin" ] || { echo "round2_figures.sh: no beed binary at $bin: build it (cargo build --release -p daemon) or set BEED" >&2; exit 3; }
root=$here/docs/results/interaction
runs=()
for d in door drawer blocks; do
  for m in "$root/$d"/*/; do [ -f "$m/metrics.csv" ] && runs+=("${m%/}"); done
done
[ ${#runs[@]} -gt 0 ] || { echo "round2_figures.sh: no committed runs under $root" >&2; exit 2; }
"$bin" compare --group-by name --band t95 --out "$root" "${runs[@]}"
