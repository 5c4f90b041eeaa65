#!/usr/bin/env bash
# Issue 33, part 7: episodes per second, the learner's busy fraction, the collectors' wait and
# the staleness of their snapshots, for 1 learner + K collectors (K = 1, 2, 4) at
# max_policy_lag 0 (the paper's algorithm) and K, on this machine. Every process runs here: on
# a 2-core machine K = 4 measures oversubscription, not scaling.
#
#   scripts/analysis/learner_scaling.sh DATA [EPISODES] [K...]
#
# DATA gets one data folder per configuration (delete it afterwards: the datasets are not
# results). EPISODES (default 12) is the total per configuration. The table goes to stdout
# and, with the per-configuration figures, to docs/results/learner/scaling.csv.
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
data=${1:?usage: learner_scaling.sh DATA [EPISODES] [K...]}
shift
episodes=${1:-12}
shift || true
ks=("$@")
[ ${#ks[@]} -eq 0 ] && ks=(1 2 4)
bin=${BIN:-$here/target/release/beed}
cfg=$here/scripts/analysis/learner_scaling.toml
mkdir -p "$data"
for k in "${ks[@]}"; do
  for lag in 0 "$k"; do
    d=$data/k$k-lag$lag
    [ -e "$d/done" ] && continue
    rm -rf "$d" && mkdir -p "$d"
    per=$(( episodes / k ))
    t0=$(date +%s.%N)
    nice -n 5 "$bin" learn --data-dir "$d" --config "$cfg" --run-id learner \
      --episodes $(( per * k )) >"$d/learner.log" 2>&1 &
    pids=($!)
    for w in $(seq 0 $(( k - 1 ))); do
      nice -n 5 "$bin" collect --data-dir "$d" --config "$cfg" --run-id actor --worker "$w" \
        --episodes "$per" --learner learner --max-policy-lag "$lag" >"$d/actor-$w.log" 2>&1 &
      pids+=($!)
    done
    fail=0
    for p in "${pids[@]}"; do wait "$p" || fail=1; done
    t1=$(date +%s.%N)
    echo "$t0 $t1 $fail" >"$d/wall"
    [ "$fail" = 0 ] && touch "$d/done"
    echo "k=$k lag=$lag: $(( per * k )) episodes in $(awk "BEGIN{print $t1 - $t0}") s (failed: $fail)" >&2
  done
done
python3 "$here/scripts/analysis/learner_scaling.py" "$data" --csv "$here/docs/results/learner/scaling.csv"
