#!/bin/bash
# The resume check of issue 15 by hand: a tiny drawer BEE run (8 episodes, seed 5) straight through,
# and the same run stopped with SIGINT once 6 episodes are done, then resumed; prints, per episode,
# whether the losses and mean reward in metrics.csv are the same. Usage: scripts/resume_check.sh BEED_BINARY WORK_DIR
set -eu
B=${1:?usage: scripts/resume_check.sh BEED_BINARY WORK_DIR}; D=${2:?usage: scripts/resume_check.sh BEED_BINARY WORK_DIR}
rm -rf "$D/a" "$D/b"; mkdir -p "$D"
args="collect --domain drawer --preset tiny --episodes 8 --seed 5 --run-id same"
$B $args --data-dir $D/a >/dev/null 2>&1
$B $args --data-dir $D/b >/dev/null 2>&1 &
P=$!
while true; do n=$(python3 -c "import json;print(json.load(open('$D/b/runs/same/state.json'))['episodes_done'])" 2>/dev/null || echo 0); [ "$n" -ge 6 ] && break; sleep 0.05; done
kill -INT $P; wait $P || true
echo "stopped after $(python3 -c "import json;print(json.load(open('$D/b/runs/same/state.json'))['episodes_done'])") episodes"
$B collect --data-dir $D/b --resume same >/dev/null 2>&1
python3 - $D <<'PY'
import csv, sys
d=sys.argv[1]
A=list(csv.DictReader(open(d+'/a/runs/same/metrics.csv'))); B=list(csv.DictReader(open(d+'/b/runs/same/metrics.csv')))
for a,b in zip(A,B):
    diff=[k for k in ('vae_loss','dynamics_loss','reward_loss','mean_reward') if a[k]!=b[k]]
    print(a['episode'], 'same' if not diff else 'DIFFERS: '+', '.join(f"{k} {float(a[k]):.6g} vs {float(b[k]):.6g}" for k in diff))
PY
