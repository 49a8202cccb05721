#!/usr/bin/env bash
# The README's test command: installs what is missing, builds Release and runs the default suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
ctest --preset release -j "$(nproc)" --timeout 600 "$@"
