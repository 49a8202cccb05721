#!/usr/bin/env bash
# The libFuzzer targets of fuzz/ (request bodies, WebSocket messages, request targets and query
# strings, track files, config, tournament shards for `rapid tournament merge`), built
# by preset "fuzz" (clang, ASan + UBSan, build/fuzz; only the targets and what they link):
#
#   scripts/fuzz.sh check     # scripts/test.sh's fuzz step: every committed corpus and regression
#                             # file replayed, then 5 s of fuzzing per target from -seed=1 (ctest)
#   scripts/fuzz.sh [SECONDS] # long run: each target in turn for SECONDS (default 60; 3600 for an
#                             # hour each), random seed, new inputs kept in build/fuzz/fuzz/work/
#
# Crashing inputs land in build/fuzz/fuzz/work/<corpus>/crash-*. A crash found is fixed and its
# input committed to fuzz/corpus/<corpus>/regression-<what>.<ext>, so every later run replays it.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh  # clang, its sanitizer and libFuzzer runtimes, llvm-symbolizer
command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ missing after install_deps.sh" >&2; exit 2; }
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz -j "$(nproc)"
if [ "${1:-}" = check ]; then
  exec ctest --test-dir build/fuzz/fuzz -j "$(nproc)" --output-on-failure
fi
seconds="${1:-60}"
status=0
for t in fuzz_request_bodies fuzz_ws_messages fuzz_request_target fuzz_track_files fuzz_config \
  fuzz_tournament_shards; do
  corpus="${t#fuzz_}"
  fuzz/run.sh long "build/fuzz/fuzz/$t" "fuzz/corpus/$corpus" "build/fuzz/fuzz/work/$corpus" \
    "$seconds" || status=1
done
exit $status
