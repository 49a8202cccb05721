#!/usr/bin/env bash
# The README's main command: installs what is missing, builds `rapid` (Release) and runs the planning
# daemon with the built-in tracks and its demo race (dashboard at http://127.0.0.1:8080/).
# Extra arguments go to `rapid serve` (e.g. --listen 127.0.0.1:9000 --state-dir /tmp/rapid).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh rapid
cat >&2 <<'MSG'
rapid serve: starting. Try, from another shell:
  curl -s localhost:8080/api/v1/races
  curl -s -X POST localhost:8080/api/v1/races/demo/simulate -d '{"action": "start", "realtime": true}'
  curl -s localhost:8080/api/v1/races/demo/simulation
Stop with Ctrl-C (state is kept in the state directory; see docs/api.md).
MSG
exec build/release/apps/rapid/rapid serve "$@"
