#!/usr/bin/env bash
# Runs one libFuzzer target, for ctest (fuzz/CMakeLists.txt) and scripts/fuzz.sh:
#
#   fuzz/run.sh replay BIN CORPUS WORK             # every file in CORPUS once (seeds, regressions)
#   fuzz/run.sh fuzz BIN CORPUS WORK SECONDS SEED  # fuzz from CORPUS for SECONDS with -seed=SEED
#   fuzz/run.sh long BIN CORPUS WORK SECONDS       # the same, random seed, WORK/corpus kept
#
# New inputs go to WORK/corpus (emptied first by `fuzz`, so a run is reproducible from its seed;
# kept by `long`, so long runs build on each other), crashing inputs to WORK/crash-*, libFuzzer's output to WORK/<mode>.log (its tail is printed on failure).
# Any sanitizer report fails the run: UBSan halts like ASan does.
set -euo pipefail
mode="$1" bin="$2" corpus="$3" work="$4"
export ASAN_OPTIONS="${ASAN_OPTIONS:-halt_on_error=1:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}"
mkdir -p "$work"
log="$work/$mode.log"
name="$(basename "$bin")"
fail() {
  echo "fuzz: $name $mode FAILED (log $log; crashing inputs $work/crash-*)" >&2
  tail -40 "$log" >&2
  ls "$work"/crash-* "$work"/timeout-* "$work"/leak-* "$work"/oom-* 2>/dev/null >&2 || true
  exit 1
}
case "$mode" in
  replay)
    mapfile -t files < <(find "$corpus" -type f | sort)
    [ "${#files[@]}" -gt 0 ] || { echo "fuzz: no corpus files in $corpus" >&2; exit 1; }
    "$bin" -timeout=30 -rss_limit_mb=4096 "${files[@]}" >"$log" 2>&1 || fail
    echo "fuzz: $name replayed ${#files[@]} files from $corpus"
    ;;
  fuzz | long)
    seconds="$5" seed="${6:-0}"  # libFuzzer: -seed=0 picks a random seed
    if [ "$mode" = fuzz ]; then rm -rf "$work/corpus"; fi
    mkdir -p "$work/corpus"
    "$bin" -seed="$seed" -max_total_time="$seconds" -max_len=65536 -timeout=30 -rss_limit_mb=4096 \
      -print_final_stats=1 -artifact_prefix="$work/" "$work/corpus" "$corpus" >"$log" 2>&1 || fail
    seed="$(grep -oE 'Seed: [0-9]+' "$log" | head -1 | cut -d' ' -f2)"
    runs="$(grep -E '^stat::number_of_executed_units' "$log" | awk '{print $2}')"
    echo "fuzz: $name $runs runs in $seconds s (seed $seed), $(find "$work/corpus" -type f | wc -l) inputs in $work/corpus"
    ;;
  *)
    echo "usage: fuzz/run.sh replay|fuzz|long BIN CORPUS WORK [SECONDS [SEED]]" >&2
    exit 2
    ;;
esac
