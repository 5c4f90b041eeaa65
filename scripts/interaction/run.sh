#!/bin/bash
# Issue 14's interaction runs, one after another: scripts/interaction/run.sh DATA_DIR RUN...
# where each RUN is DOMAIN/NAME-sSEED (e.g. blocks/bee-s0, door/smm-released-s1). NAME is one of
# bee, smm, smm-released, disagreement, random, bee-released-examples, bee-released-disc,
# bee-every-update; any of these with the suffixes -a9 (issue 30's VAE recipe A9), -bf16
# (precision = "bf16") and -vae-lr (vae_lr = 3e-4, the live-encoder condition of
# docs/results/README.md that is not in the issue's list), in that order, e.g. bee-a9-bf16;
# -batch-crops (crop_offsets = "per_batch", the released code's crops) may follow -a9
# (bee-a9-batch-crops-bf16 is issue 30's arm A11). The binary is $BEED (default: $CARGO_TARGET_DIR/release/beed, else target/release/beed);
# a run that already has a folder is resumed with the binary that started it (recorded in
# DATA_DIR/bin-of/<run-id>), so an interrupted queue is restarted with the same command. When a
# run finishes, its metrics.csv and config.toml are copied to
# docs/results/interaction/DOMAIN/NAME-sSEED/ (commit them).
# EPISODES=N collects N episodes instead of the domain config's 400, and RESULTS=DIR copies the
# outputs to DIR/DOMAIN/NAME-sSEED/ instead of docs/results/interaction/ (issue 30's step-6 bf16
# check: EPISODES=200 RESULTS=docs/results/precision/a10).
# RECOLLECT=1 collects a committed run again (e.g. to rebuild a dataset that a lost machine held,
# for downstream.sh): its outputs go to .../NAME-sSEED/recollected/, and same_metrics.py says
# whether they match the committed metrics.csv.
set -eu
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd); repo=$(cd "$here/../.." && pwd)
D=${1:?usage: scripts/interaction/run.sh DATA_DIR DOMAIN/NAME-sSEED...}; shift
BEED=${BEED:-${CARGO_TARGET_DIR:-$repo/target}/release/beed}
# A missing binary is a setup error: exit 3, not 1, so that lanes.sh does not mark the run failed.
need_bin() {
  [ -x "$1" ] && return 0
  echo "run.sh: no beed binary at $1: build it (cargo build --release -p daemon) or set BEED to its path" >&2
  exit 3
}
case ${RESULTS:-} in ""|/*) ;; *) RESULTS=$PWD/$RESULTS ;; esac
mkdir -p "$D/configs" "$D/bin-of" "$D/bin" "$D/logs"
for item in "$@"; do
  domain=${item%%/*}; rest=${item#*/}; name=${rest%-s*}; seed=${rest##*-s}
  id="$domain-$name-s$seed"; out="${RESULTS:-$repo/docs/results/interaction}/$domain/$name-s$seed"
  committed="$out"
  if [ "${RECOLLECT:-0}" = 1 ]; then
    [ -f "$out/metrics.csv" ] || { echo "RECOLLECT=1: $id has no committed metrics.csv in $out to check against" >&2; exit 2; }
    out="$out/recollected"
  fi
  if [ -f "$out/metrics.csv" ]; then echo "$id: already in $out"; continue; fi
  # Suffixes, in this order: -a9 (issue 30's recipe A9: the paper loss per pixel, sigma starting
  # at 0.1), -bf16 (precision = "bf16"), -vae-lr (vae_lr = 3e-4: the paper's lr killed our VAE's
  # encoder on the door, docs/results/README.md, "The encoder dies").
  base=$name; vae=""; recipe=""; prec=""
  case $base in *-vae-lr) base=${base%-vae-lr}; vae='vae_lr = 3e-4' ;; esac
  case $base in *-bf16) base=${base%-bf16}; prec='precision = "bf16"' ;; esac
  crops=""; case $base in *-batch-crops) base=${base%-batch-crops}; crops='crop_offsets = "per_batch"' ;; esac
  case $base in *-a9) base=${base%-a9}; recipe=$'vae_loss = "paper_per_pixel"\nvae_init_sigma = 0.1' ;; esac
  method=$base; extra=(); bee=""
  case $base in
    bee|smm|disagreement|random) ;;
    smm-released) method=smm; bee='smm_variant = "released"' ;;
    bee-released-examples) method=bee; extra=(--example-style released) ;;
    bee-released-disc) method=bee; bee='discriminator_loss = "released"' ;;
    bee-every-update) method=bee; bee='discriminator_schedule = "every_update"' ;;
    *) echo "unknown run name '$name' in '$item'" >&2; exit 2 ;;
  esac
  if [ -d "$D/runs/$id" ]; then
    bin=$(cat "$D/bin-of/$id"); need_bin "$bin"
    echo "$(date -u +%FT%TZ) $id: resuming with $bin"
    "$bin" collect --data-dir "$D" --resume "$id" >>"$D/logs/$id.log" 2>&1
  else
    need_bin "$BEED"; rev=$("$BEED" doctor 2>/dev/null | sed -n 's/.*(git \([0-9a-f]*\)).*/\1/p' | head -1)
    bin="$D/bin/beed-$rev"
    # Copy, then rename: two lanes starting at once must not overwrite a binary the other runs.
    [ -x "$bin" ] || { cp "$BEED" "$bin.$$" && mv -f "$bin.$$" "$bin"; }
    echo "$bin" > "$D/bin-of/$id"
    # A later key overrides one of the base file's [bee] table (precision), so filter it out.
    if [ -n "$prec" ]; then grep -v '^precision' "$here/$domain.toml" > "$D/configs/$id.toml"; else cp "$here/$domain.toml" "$D/configs/$id.toml"; fi
    for line in "$bee" "$vae" "$recipe" "$crops" "$prec"; do if [ -n "$line" ]; then printf '%b\n' "$line" >> "$D/configs/$id.toml"; fi; done
    echo "$(date -u +%FT%TZ) $id: starting with $bin"
    "$bin" collect --data-dir "$D" --config "$D/configs/$id.toml" --method "$method" --seed "$seed" \
      --dataset "$id" --run-id "$id" ${EPISODES:+--episodes "$EPISODES"} "${extra[@]}" >>"$D/logs/$id.log" 2>&1
  fi
  status=$("$here/status.sh" "$D" "$id")
  if [ "$status" != finished ]; then echo "$id: ended '$status' (see $D/logs/$id.log)" >&2; exit 1; fi
  mkdir -p "$out"; cp "$D/runs/$id/metrics.csv" "$D/runs/$id/config.toml" "$out/"
  echo "$(date -u +%FT%TZ) $id: finished, copied to $out"
  if [ "$out" != "$committed" ]; then
    echo "$(date -u +%FT%TZ) $id: against the committed run: $("$here/same_metrics.py" "$committed/metrics.csv" "$out/metrics.csv" || true)"
  fi
done
