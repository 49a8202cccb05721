#!/usr/bin/env bash
# Builds the libFuzzer targets (preset "fuzz": clang, ASan + UBSan) and fuzzes each for SECONDS
# (default 60) from its committed corpus in fuzz/corpus/<target>; new inputs go to
# build/fuzz/corpus/<target>, crashes to build/fuzz/crashes/. Long run: scripts/fuzz.sh 3600.
# A crash found is fixed and its input committed to fuzz/corpus/<target> as a regression case.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
command -v clang++ >/dev/null || { echo "fuzz.sh: needs clang (apt-get install clang)" >&2; exit 2; }
cmake --preset fuzz >/dev/null
targets=(fuzz_request_bodies fuzz_track_files fuzz_config)
cmake --build --preset fuzz -j "$(nproc)" --target "${targets[@]}"
mkdir -p build/fuzz/crashes
status=0
for t in "${targets[@]}"; do
  seeds="fuzz/corpus/${t#fuzz_}"
  work="build/fuzz/corpus/${t#fuzz_}"
  mkdir -p "$work"
  echo "== $t: ${seconds}s from $seeds" >&2
  if ! "build/fuzz/fuzz/$t" -max_total_time="$seconds" -max_len=65536 -timeout=10 \
      -artifact_prefix="build/fuzz/crashes/$t-" "$work" "$seeds" 2>"build/fuzz/$t.log"; then
    echo "fuzz.sh: $t FAILED (build/fuzz/$t.log, inputs in build/fuzz/crashes/)" >&2
    tail -30 "build/fuzz/$t.log" >&2
    status=1
  else
    grep -E "^#[0-9]+.*DONE|Done [0-9]+ runs" "build/fuzz/$t.log" | tail -1 >&2 || true
  fi
done
exit $status
