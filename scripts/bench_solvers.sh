#!/usr/bin/env bash
# Solve time of both NLP solvers on the same problems (issue 14's benchmark), and the figure made
# from it: `rapid bench --solver ipm,ipopt` (ipm drives the closed loop, Ipopt re-solves each of the
# ego's problems from the same start, interleaved) for N = 2..20 agents at horizon 5, and for
# horizons 5..40 at N = 2, 5, 10. Writes OUT/bench_agents.json, OUT/bench_horizon_T.json and
# OUT/solve_time.svg (scripts/plot_bench.py). Needs a Release build. Prints the load before and
# after: the machine is shared, compare the solvers within one run.
#
#   scripts/bench_solvers.sh [OUT]      # default docs/figures
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/figures}
rapid=${RAPID:-build/release/apps/rapid/rapid}
mkdir -p "$out"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
"$rapid" bench --agents 2,3,5,8,10,15,20 --solver ipm,ipopt --steps 200 --track oval \
  --json "$out/bench_agents.json"
for T in 5 10 20 30 40; do
  "$rapid" bench --agents 2,5,10 --horizon "$T" --solver ipm,ipopt --steps 100 --track oval \
    --json "$out/bench_horizon_$T.json"
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 scripts/plot_bench.py --agents "$out/bench_agents.json" \
  --horizons "$out"/bench_horizon_*.json --svg "$out/solve_time.svg"
