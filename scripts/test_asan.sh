#!/usr/bin/env bash
# The whole default suite under AddressSanitizer + UBSan (preset asan: gcc, build/asan): every
# ctest test that scripts/test.sh runs (unit, derivative, integration against the real daemon,
# browser with Chromium, ROS with roscore), not in the default run because it is slow.
#
#   scripts/test_asan.sh                 # all of it; extra arguments go to ctest (-R, -E, ...)
#
# Every process the tests start inherits the sanitizer options below: the test binaries, the
# daemon, its `rapid worker` processes, the adapter. A report from any of them is written to
# build/asan/sanitizer-reports/ and fails the run; a test binary's own tree of processes has a
# directory of its own there, and its report fails that test too (`--run-test`, ctest's wrapper
# for every test binary, through CMAKE_CROSSCOMPILING_EMULATOR of the asan preset).
# Nothing is suppressed: no system library (Ipopt, MUMPS, roscpp, ...) reported a leak or an ODR
# violation in a full run. If one ever does, suppress it narrowly in a file of LSAN_OPTIONS'
# suppressions=, never our own code.
# RAPID_TIMEOUT_SCALE (20) tells the timing-sensitive tests to allow that many times longer for
# timeouts and deadlines (tests/support/timeout_scale.hpp, tests/integration/harness.py);
# load_smoke runs at a quarter of its rate with four times its deadlines (below).
#
# Wall time on this 2-core machine: ~12 min for the tests and load_smoke; the build/asan build
# ~45-60 min once (a fresh clone: 61 min in all, 2026-12-14, the machine shared).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
reports_root="$repo/build/asan/sanitizer-reports"

sanitizer_env() {  # $1: the directory the reports go to
  mkdir -p "$1"
  export ASAN_OPTIONS="halt_on_error=1:abort_on_error=0:detect_leaks=1:check_initialization_order=1:log_exe_name=1:log_path=$1/asan"
  export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:log_exe_name=1:log_path=$1/ubsan"
  # Solves are ~27 times slower here than in Release (rapid bench, 2 agents: 84 vs 3.1 ms median;
  # ASan's allocator maps fresh pages for Ipopt's and MUMPS's workspace at every solve).
  export RAPID_TIMEOUT_SCALE="${RAPID_TIMEOUT_SCALE:-20}"
}

# Prints the reports in $1 and returns 1 if there are any.
check_reports() {
  local files
  mapfile -t files < <(find "$1" -type f 2>/dev/null | sort)
  [ "${#files[@]}" -eq 0 ] && return 0
  for f in "${files[@]}"; do
    echo "==== sanitizer report ${f#"$repo"/} (process: $(basename "$f" | cut -d. -f2-)) ====" >&2
    head -60 "$f" >&2
  done
  return 1
}

if [ "${1:-}" = --run-test ]; then
  # ctest's wrapper of one test binary: its reports (and its children's) in a directory of its own.
  shift
  dir="$reports_root/$(basename "$1")"
  rm -rf "$dir"
  sanitizer_env "$dir"
  status=0
  "$@" || status=$?
  if ! check_reports "$dir"; then
    echo "test_asan: $(basename "$1"): sanitizer reports above (in ${dir#"$repo"/})" >&2
    [ "$status" -ne 0 ] || status=1
  fi
  exit "$status"
fi

cd "$repo"
scripts/install_deps.sh
cmake --preset asan >/dev/null
cmake --build --preset asan -j "$(nproc)"
rm -rf "$reports_root"
sanitizer_env "$reports_root/script-tests"  # integration, browser: sh/bash, not wrapped
status=0
ctest --preset asan -j "$(nproc)" --timeout 1800 -E '^load_smoke$' "$@" || status=$?
# load_smoke sends plans at 10 Hz with 100 ms deadlines: a rate no ASan build sustains even for
# one race. It runs here, alone as under ctest (RUN_SERIAL), at 2.5 Hz with 400 ms deadlines, its
# steady phase at half the capacity found (not 0.7) and 5 s of settling after the overload (not
# 2): ASan's solve times vary more (capacities of 2 to 7 races were found in runs minutes apart),
# and the clean 503s the daemon then answers are timing, not faults. Every check still runs.
if [ $# -eq 0 ]; then
  args=(--check --quick --rate 2.5 --deadline-ms 400 --margin-ms 200 --daemon-margin-ms 100
        --fraction 0.5 --settle 5)
  echo "test_asan: load_smoke as bench_load ${args[*]}" >&2
  (cd build/asan/tests && "$repo/scripts/test_asan.sh" --run-test ./bench_load "${args[@]}" \
    --json load_smoke.json >load_smoke.log 2>&1) || {
    echo "test_asan: load_smoke FAILED (build/asan/tests/load_smoke.log):" >&2
    grep -E "check .*FAILED|CHECK FAILED" build/asan/tests/load_smoke.log >&2 || tail -20 build/asan/tests/load_smoke.log >&2
    status=1
  }
else
  echo "test_asan: load_smoke not run (ctest arguments given: $*)" >&2
fi
if ! check_reports "$reports_root"; then
  echo "test_asan: FAILED: sanitizer reports (above; files in ${reports_root#"$repo"/})" >&2
  status=1
fi
exit "$status"
