#!/bin/bash
# Issue 31 part 4, Table 1 on round 2's data (docs/results/PROTOCOL.md), five tasks:
#   scripts/interaction/table1.sh DATA_DIR [TRIALS]
# Per domain and method, SV2P is trained the paper's way: on the union of the method's round-2
# datasets of seeds 0-2 (DOMAIN-METHOD-s0..s2 in DATA_DIR, as run.sh names them) plus a Random
# dataset of half their episodes (DOMAIN/random-s100: 600 episodes at seed 100, so that none of
# its episodes repeats Random's seeds 0-2; collected here by run.sh when absent, which resumes it
# after an interruption and copies its metrics.csv and config.toml to
# docs/results/downstream-round2/collected/). Then visual foresight runs
# TRIALS trials (default 100) per model on each of the domain's tasks, plus the random-actions
# row (with the Random model's trials):
#   drawer: open-drawer; door: door-5 and door-3; blocks: green-block-left and blue-block-right.
# door-3 uses the 5-distractor door data (round 2 has no 3-distractor runs); the blocks tasks use
# the pink-target blocks runs, as the paper did. A method whose three runs have not all finished
# is left pending. Finished steps are skipped, and an interrupted foresight evaluation keeps its
# finished trials (OUT/trials.csv), so run the same command again after an interruption. THREADS (default 1) sets libtorch's threads; ITERATIONS overrides the cpu
# preset's SV2P iterations. DRY_RUN=1 prints the commands and runs nothing.
# Checkpoints: DATA_DIR/table1/; results: docs/results/downstream-round2/<task>/<method>/ and
# docs/results/downstream-round2/table.md (TABLE1_OUT=DIR writes them under DIR instead).
set -eu
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd); repo=$(cd "$here/../.." && pwd)
D=${1:?usage: scripts/interaction/table1.sh DATA_DIR [TRIALS]}; TRIALS=${2:-100}; THREADS=${THREADS:-1}
OFF=${BEE_OFFLINE:-${CARGO_TARGET_DIR:-$repo/target}/release/bee-offline}
BEED=${BEED:-${CARGO_TARGET_DIR:-$repo/target}/release/beed}
OUT=${TABLE1_OUT:-$repo/docs/results/downstream-round2}
METHODS="bee smm smm-released disagreement random"
for b in "$OFF" "$BEED"; do
  [ -x "$b" ] || { echo "table1.sh: no binary at $b: build it (cargo build --release) or set BEE_OFFLINE / BEED" >&2; exit 3; }
done
run() { if [ "${DRY_RUN:-0}" = 1 ]; then echo "+ $*"; else "$@"; fi; }
# KEY (run_id or dataset) of DOMAIN/NAME-sSEED: from its committed config.toml (a run counted
# under another name, such as door/bee-s1, keeps its own), else run.sh's DOMAIN-NAME-sSEED.
key_of() {
  local cfg="$repo/docs/results/interaction/$2/$3-s$4/config.toml" v=""
  [ -f "$cfg" ] && v=$(sed -n "s/^$1 = \"\(.*\)\"\$/\1/p" "$cfg" | head -1)
  echo "${v:-$2-$3-s$4}"
}
tasks_of() { case $1 in drawer) echo open-drawer ;; door) echo door-5 door-3 ;; blocks) echo green-block-left blue-block-right ;; esac; }
iters=(); [ -n "${ITERATIONS:-}" ] && iters=(--iterations "$ITERATIONS")
for domain in door drawer blocks; do
  extra="$domain-random-s100"
  for m in $METHODS; do
    sets=(); pending=""
    for s in 0 1 2; do
      id=$(key_of run_id "$domain" "$m" "$s")
      [ "$("$here/status.sh" "$D" "$id")" = finished ] || pending="$pending $id"
      sets+=(--dataset "$(key_of dataset "$domain" "$m" "$s")")
    done
    if [ -n "$pending" ]; then
      echo "$domain/$m: pending, not finished in $D:$pending"; continue
    fi
    if [ "$("$here/status.sh" "$D" "$extra")" != finished ]; then
      echo "$(date -u +%FT%TZ) collecting $extra (600 Random episodes, seed 100)"
      run env EPISODES=600 RESULTS="$OUT/collected" BEED="$BEED" "$here/run.sh" "$D" "$domain/random-s100"
    fi
    ck="$D/table1/sv2p-$domain-$m"
    if [ ! -f "$ck/model.safetensors" ]; then
      echo "$(date -u +%FT%TZ) training SV2P on $domain/$m seeds 0-2 + $extra"
      run "$OFF" train sv2p --data-dir "$D" "${sets[@]}" --dataset "$extra" --preset cpu \
        "${iters[@]}" --out "$ck" --force --quiet --seed 0 --threads "$THREADS"
    fi
    for task in $(tasks_of "$domain"); do
      res="$OUT/$task/$m"
      [ -f "$res/foresight.csv" ] && continue
      echo "$(date -u +%FT%TZ) foresight $task with the $domain/$m model ($TRIALS trials)"
      rb=(); [ "$m" = random ] && rb=(--random-baseline)
      run mkdir -p "$res"
      run "$OFF" eval foresight --model "$ck" --task "$task" --trials "$TRIALS" --out "$res" \
        --threads "$THREADS" "${rb[@]}"
      run cp "$ck/model.json" "$ck/validation.json" "$ck/loss.png" "$res/"
    done
  done
done
[ "${DRY_RUN:-0}" = 1 ] || python3 "$repo/scripts/analysis/foresight_table.py" "$OUT" $METHODS
