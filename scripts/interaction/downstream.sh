#!/bin/bash
# Issue 14 part 3, the downstream table at CPU scale: for door and drawer, train SV2P (`cpu` preset,
# 1500 iterations) on the seed-0 dataset of bee, smm, disagreement and random (all 400 episodes,
# warm-up included, the CURRENT version), then run visual foresight on door-5 / open-drawer with the
# paper's planner and TRIALS trials per model (default 50), plus a random-actions row.
#   scripts/interaction/downstream.sh DATA_DIR [TRIALS] [NAME...]
# NAMEs are run names as in run.sh (default: bee smm disagreement random); e.g. bee-vae-lr adds
# the live-encoder BEE's data (docs/results/README.md).
# THREADS (default 1, as every committed row ran) sets libtorch's threads for training and foresight.
# Checkpoints go to DATA_DIR/downstream/; the tables (foresight.md, foresight.csv, trials.csv,
# and each model's model.json, validation.json and loss.png) to docs/results/downstream/<task>/.
# Finished steps are skipped, so after an interruption run the same command again; a dataset
# whose run has not finished yet is skipped (run the command again once it has).
set -eu
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd); repo=$(cd "$here/../.." && pwd)
D=${1:?usage: scripts/interaction/downstream.sh DATA_DIR [TRIALS] [NAME...]}; TRIALS=${2:-50}; THREADS=${THREADS:-1}
shift $(( $# < 2 ? $# : 2 )); NAMES=("$@"); [ ${#NAMES[@]} -gt 0 ] || NAMES=(bee smm disagreement random)
OFF=${BEE_OFFLINE:-${CARGO_TARGET_DIR:-$repo/target}/release/bee-offline}
if [ ! -x "$OFF" ]; then
  echo "downstream.sh: no bee-offline binary at $OFF: build it (cargo build --release -p offline) or set BEE_OFFLINE to its path" >&2
  exit 3
fi
for pair in drawer:open-drawer door:door-5; do
  domain=${pair%%:*}; task=${pair#*:}; res="$repo/docs/results/downstream/$task"; mkdir -p "$res"
  for m in "${NAMES[@]}"; do
    ds="$domain-$m-s0"; ck="$D/downstream/sv2p-$ds"
    # A dataset whose run has not finished is left for a later call: the table marks it pending.
    status=$("$here/status.sh" "$D" "$ds")
    if [ "$status" != finished ]; then
      echo "$(date -u +%FT%TZ) $ds: its run has not finished in $D, so $task/$m stays pending"; continue
    fi
    if [ ! -f "$ck/model.safetensors" ]; then
      echo "$(date -u +%FT%TZ) training SV2P on $ds"
      "$OFF" train sv2p --data-dir "$D" --dataset "$ds" --preset cpu --out "$ck" --force --quiet --seed 0 --threads "$THREADS"
    fi
    mkdir -p "$res/$m"; cp "$ck"/model.json "$ck"/validation.json "$ck"/loss.png "$res/$m/" 2>/dev/null || true
    if [ ! -f "$res/$m/foresight.csv" ]; then
      echo "$(date -u +%FT%TZ) foresight $task with $ds ($TRIALS trials)"
      # The random-actions row rides with the Random dataset's model (same trials, same seeds).
      extra=(); [ "$m" = random ] && extra=(--random-baseline)
      "$OFF" eval foresight --model "$ck" --task "$task" --trials "$TRIALS" --out "$res/$m" --threads "$THREADS" "${extra[@]}"
    fi
  done
done
# One table (docs/results/downstream/table.md) from every foresight.csv: the data's method per row.
python3 - "$repo/docs/results/downstream" <<'PY'
import csv, glob, os, sys
root = sys.argv[1]
rows = []
for f in sorted(glob.glob(f"{root}/*/*/foresight.csv")):
    task, method = f.split(os.sep)[-3], f.split(os.sep)[-2]
    for r in csv.DictReader(open(f)):
        data = "random actions (no model)" if r["policy"] == "random actions" else method
        rows.append((task, data, r))
out = ["| task | data (400 episodes, seed 0) | dataset@version | trials | successes | success rate | 95% Wilson | s/trial |",
       "|---|---|---|---:|---:|---:|---|---:|"]
for task, data, r in rows:
    out.append(f"| {task} | {data} | {r['dataset']} | {r['trials']} | {r['successes']} | {float(r['rate']):.3f} | "
               f"[{float(r['ci_low']):.3f}, {float(r['ci_high']):.3f}] | {float(r['seconds_per_trial']):.1f} |")
for task in ("open-drawer", "door-5"):
    for m in ("bee", "smm", "disagreement", "random"):
        if not os.path.exists(f"{root}/{task}/{m}/foresight.csv"):
            out.append(f"| {task} | {m} | pending: its 400-episode run has not finished | | | | | |")
open(f"{root}/table.md", "w").write("\n".join(out) + "\n")
print("\n".join(out))
PY
echo "$(date -u +%FT%TZ) downstream done: docs/results/downstream/"
