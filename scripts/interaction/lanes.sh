#!/bin/bash
# Science round 2's interaction queue (issue 31, docs/results/PROTOCOL.md), in the issue's order,
# on N parallel lanes (default 2: one torch thread per run on a 2-core machine):
# scripts/interaction/lanes.sh DATA_DIR [N]. Each lane takes the first run that is neither
# committed (docs/results/interaction/...), nor claimed by a live lane, nor failed, and runs it
# with run.sh (which resumes a run that already has a folder). After an interruption, run the
# same command again. Logs: DATA_DIR/logs/. Round 1 (the old VAE recipe) is in
# docs/results/interaction-round1/ and is not run again.
# scripts/interaction/lanes.sh DATA_DIR --list prints the queue in order, each run with its
# state (committed, failed, running, started, queued), and starts nothing.
set -eu
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd); repo=$(cd "$here/../.." && pwd)
D=${1:?usage: scripts/interaction/lanes.sh DATA_DIR [LANES]}; N=${2:-2}
# Per domain, Random's three seeds first: they train nothing and finish in minutes, so a
# session that ends mid-queue has committed them; then the learned methods seed by seed.
M="bee smm smm-released disagreement"
QUEUE=()
add() { local d=$1 s=$2; shift 2; for m in "$@"; do QUEUE+=("$d/$m-s$s"); done; }
domain() { local d=$1; shift; for s in "$@"; do add $d $s random; done; for s in "$@"; do add $d $s $M; done; }
for d in door drawer blocks; do domain $d 0 1 2; done                            # 2.1-2.3
for s in 0 1 2; do add blocks $s bee-released-examples bee-released-disc bee-every-update; done  # 2.4
for d in door drawer blocks; do domain $d 3 4; done                              # 2.5
# The state of queue item DOMAIN/NAME-sSEED: committed, failed, running (a live lane holds it),
# started (it has a run folder) or queued. Lanes skip the committed and failed ones.
state_of() {
  local id="${1%%/*}-${1#*/}" pid
  if [ -f "$repo/docs/results/interaction/$1/metrics.csv" ]; then echo committed
  elif [ -e "$D/failed/$id" ]; then echo failed
  elif pid=$(cat "$D/claims/$id/pid" 2>/dev/null) && kill -0 "$pid" 2>/dev/null; then echo running
  elif [ -d "$D/runs/$id" ]; then echo started
  else echo queued; fi
}
if [ "$N" = --list ]; then
  for item in "${QUEUE[@]}"; do echo "$item $(state_of "$item")"; done
  exit 0
fi
mkdir -p "$D/claims" "$D/failed"

claim() {  # claim ID: atomically, or take over a claim whose lane died
  local c="$D/claims/$1"
  if mkdir "$c" 2>/dev/null; then echo "$BASHPID" > "$c/pid"; return 0; fi
  local pid; pid=$(cat "$c/pid" 2>/dev/null || true)
  if [ -n "$pid" ] && ! kill -0 "$pid" 2>/dev/null; then
    rm -rf "$c"; mkdir "$c" 2>/dev/null && { echo "$BASHPID" > "$c/pid"; return 0; }
  fi
  return 1
}

lane() {
  while true; do
    local picked=""
    for item in "${QUEUE[@]}"; do
      local domain=${item%%/*} rest=${item#*/}; local id="$domain-$rest"
      case $(state_of "$item") in committed|failed) continue ;; esac
      if claim "$id"; then picked=$item; break; fi
    done
    [ -z "$picked" ] && { echo "lane $1: nothing left"; return 0; }
    local id="${picked%%/*}-${picked#*/}"
    local rc=0; "$here/run.sh" "$D" "$picked" || rc=$?
    # 3: no binary (a setup error): stop the lane, and mark nothing failed.
    [ "$rc" = 3 ] && { rm -rf "$D/claims/$id"; return 3; }
    if [ "$rc" != 0 ]; then
      st=$("$here/status.sh" "$D" "$id")
      # A run stopped by a signal is resumed next time; one that failed waits for a person.
      if [ "$st" = failed ] || [ "$st" = none ]; then touch "$D/failed/$id"; echo "lane $1: $id failed (see $D/logs/$id.log)"; fi
      [ "$st" = stopped ] && { rm -rf "$D/claims/$id"; return 1; }
    fi
    rm -rf "$D/claims/$id"
  done
}

for i in $(seq 1 "$N"); do lane "$i" & sleep 2; done
wait
