#!/bin/bash
# The status of one collection run (running, stopped, finished, failed), read from its state.json;
# "none" when the run has no readable state yet: scripts/interaction/status.sh DATA_DIR RUN_ID
set -u
D=${1:?usage: scripts/interaction/status.sh DATA_DIR RUN_ID}; id=${2:?usage: scripts/interaction/status.sh DATA_DIR RUN_ID}
python3 -c "import json,sys;print(json.load(open(sys.argv[1]))['status'])" "$D/runs/$id/state.json" 2>/dev/null || echo none
