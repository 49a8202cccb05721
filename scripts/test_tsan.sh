#!/usr/bin/env bash
# The interior-point solver's tests and the threaded planners' test under ThreadSanitizer (preset
# tsan: gcc, build/tsan; only test_ipm, test_ipm_realtime, test_planner_threads and test_admission
# (the daemon's solve slots, turnstiles and in-process races with their simulation threads) are built,
# docs/solver_ipm.md "Real time"). test_ipm_realtime solves corpus problems on four threads at
# once; test_planner_threads runs closed loops of RAPID, reactive MPC and SE-IBR planners (solver
# ipm, certificates included) on four threads at once. Ipopt and MUMPS are not instrumented: these tests
# do not call them (OcpTnlp is only ipm's evaluator there). Any report fails the run.
#
#   scripts/test_tsan.sh             # configure, build, run them; extra arguments go to doctest
#
# Wall time on this 2-core machine, shared: the build ~25 min once (the solver, sim and io
# libraries instrumented), the tests about a minute.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"
cmake --preset tsan >/dev/null
nice -n 19 cmake --build --preset tsan -j "${RAPID_TSAN_JOBS:-2}"
# halt_on_error: the first race fails the binary (exit code 66), its report on stderr.
export TSAN_OPTIONS="halt_on_error=1:exitcode=66:second_deadlock_stack=1"
for t in test_ipm test_ipm_realtime test_planner_threads test_admission; do
  echo "== $t (ThreadSanitizer)"
  nice -n 19 "build/tsan/tests/$t" "$@"
done
