#!/usr/bin/env bash
# The README's test command: installs what is missing, builds Release and runs the default suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh --tests
scripts/build.sh
status=0
ctest --preset release -j "$(nproc)" --timeout 600 "$@" || status=$?
# The fuzz step: the libFuzzer targets (clang, ASan + UBSan, build/fuzz) replay every committed
# corpus and regression file, then fuzz 5 s each from a fixed seed (scripts/fuzz.sh).
scripts/fuzz.sh check || status=1
exit "$status"
