#!/usr/bin/env bash
# The README's main command: installs what is missing, builds Release and runs the demo race.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
mkdir -p out
exec build/release/apps/rapid/rapid sim --track hairpin --planners rapid,reactive --vmax 2.4,2.5 \
  --seed 1 --json out/race.json --svg out/race.svg "$@"
