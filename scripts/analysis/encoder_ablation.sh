#!/bin/bash
# The encoder ablation's replays (docs/results/encoder/README.md), LANES at a time (default 2),
# one torch thread each: scripts/analysis/encoder_ablation.sh DATA EPISODES ITEM...
# where each ITEM is DOMAIN/ARM-sSEED[-bf16] (e.g. door/A0-s0, blocks/A1-s2-bf16). DATA holds a
# Random run's dataset per domain, named DOMAIN-random with its run folder DATA/runs/DOMAIN-random
# (beed collect --config scripts/interaction/DOMAIN.toml --method random --episodes 100
#  --dataset DOMAIN-random --run-id DOMAIN-random). Each replay's CSV goes to
# docs/results/encoder/DOMAIN/ARM-sSEED[-bf16].csv; an item whose CSV exists is skipped.
# SOURCE=NAME replays the dataset NAME of DATA (its examples in DATA/runs/NAME/examples) instead
# of DOMAIN-random, OUT=DIR writes the CSVs to docs/results/encoder/DIR/, and EVERY=K probes
# every K episodes (default 5), e.g. round 4's long replay of an online run:
#   SOURCE=door-bee-a9-bf16-s0 OUT=door-online EVERY=10 encoder_ablation.sh /work/online 300 door/A9-s0-bf16
set -eu
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd); repo=$(cd "$here/../.." && pwd)
D=${1:?usage: encoder_ablation.sh DATA EPISODES ITEM...}; E=${2:?EPISODES}; shift 2
BIN=${BIN:-${CARGO_TARGET_DIR:-$repo/target}/release/examples/encoder_health}
[ -x "$BIN" ] || { echo "no $BIN: cargo build --release -p daemon --example encoder_health" >&2; exit 3; }
one() {
  item=$1; domain=${item%%/*}; rest=${item#*/}; arm=${rest%%-s*}; tail=${rest#*-s}
  seed=${tail%%-*}; flag=""; case $tail in *-bf16) flag=--bf16 ;; esac
  src=${SOURCE:-$domain-random}
  out="$repo/docs/results/encoder/${OUT:-$domain}/$rest.csv"
  [ -f "$out" ] && { echo "$item: already in $out"; return 0; }
  mkdir -p "$(dirname "$out")"
  echo "$(date -u +%FT%TZ) $item: start"
  "$BIN" "$D" "$src" "$D/runs/$src/examples" "$E" "$arm" --seed "$seed" --every "${EVERY:-5}" $flag \
    > "$out.part" 2> "$D/${OUT:-$domain}-$rest.err" && mv "$out.part" "$out" \
    && echo "$(date -u +%FT%TZ) $item: done" || echo "$(date -u +%FT%TZ) $item: FAILED (see $D/$domain-$rest.err)"
}
export -f one; export D E BIN repo SOURCE OUT EVERY
printf '%s\n' "$@" | xargs -P "${LANES:-2}" -I{} bash -c 'one {}'
