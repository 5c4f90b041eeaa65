#!/bin/bash
# The encoder ablation's replays (docs/results/encoder/README.md), LANES at a time (default 2),
# one torch thread each: scripts/analysis/encoder_ablation.sh DATA EPISODES ITEM...
# where each ITEM is DOMAIN/ARM-sSEED[-bf16] (e.g. door/A0-s0, blocks/A1-s2-bf16). DATA holds a
# Random run's dataset per domain, named DOMAIN-random with its run folder DATA/runs/DOMAIN-random
# (beed collect --config scripts/interaction/DOMAIN.toml --method random --episodes 100
#  --dataset DOMAIN-random --run-id DOMAIN-random). Each replay's CSV goes to
# docs/results/encoder/DOMAIN/ARM-sSEED[-bf16].csv; an item whose CSV exists is skipped.
set -eu
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd); repo=$(cd "$here/../.." && pwd)
D=${1:?usage: encoder_ablation.sh DATA EPISODES ITEM...}; E=${2:?EPISODES}; shift 2
BIN=${BIN:-${CARGO_TARGET_DIR:-$repo/target}/release/examples/encoder_health}
[ -x "$BIN" ] || { echo "no $BIN: cargo build --release -p daemon --example encoder_health" >&2; exit 3; }
one() {
  item=$1; domain=${item%%/*}; rest=${item#*/}; arm=${rest%%-s*}; tail=${rest#*-s}
  seed=${tail%%-*}; flag=""; case $tail in *-bf16) flag=--bf16 ;; esac
  out="$repo/docs/results/encoder/$domain/$rest.csv"
  [ -f "$out" ] && { echo "$item: already in $out"; return 0; }
  mkdir -p "$(dirname "$out")"
  echo "$(date -u +%FT%TZ) $item: start"
  "$BIN" "$D" "$domain-random" "$D/runs/$domain-random/examples" "$E" "$arm" --seed "$seed" $flag \
    > "$out.part" 2> "$D/$domain-$rest.err" && mv "$out.part" "$out" \
    && echo "$(date -u +%FT%TZ) $item: done" || echo "$(date -u +%FT%TZ) $item: FAILED (see $D/$domain-$rest.err)"
}
export -f one; export D E BIN repo
printf '%s\n' "$@" | xargs -P "${LANES:-2}" -I{} bash -c 'one {}'
