#!/usr/bin/env bash
# Installs what is missing, then configures and builds the Release preset (build/release).
#   scripts/build.sh            # every target (the tests' command)
#   scripts/build.sh rapid      # only these targets (the main command needs only `rapid`)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
cmake --preset release >/dev/null
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build --preset release -j "$(nproc)" "${targets[@]}"
