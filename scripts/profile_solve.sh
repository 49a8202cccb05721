#!/usr/bin/env bash
# Where a solve's time goes: callgrind instruction counts inside the planners' solves
# (SolveRunner::solve), for a closed-loop race of N RAPID agents from the oval's grid (20 steps),
# with either solver. Prints one JSON line of shares. Needs valgrind and a Release build.
#
#   scripts/profile_solve.sh N [ipm|ipopt] [HORIZON]     # default: ipm, horizon 5
#
# Shares of the instructions inside the solves (inclusive: a part contains what it calls):
# both:  callbacks (OcpTnlp's f, g, Jacobian, Hessian), of which track_projection
#        (Track::project, the frames of every agent and step at each new point).
# ipopt: MUMPS (linear solves), of which its per-call save/restore bookkeeping; ipopt_rest =
#        1 - mumps - callbacks.
# ipm:   riccati (the stage-wise factorisation and solves, ipm_linear.cpp); kkt_check (the
#        residuals of the final point, kkt_error in SolveRunner, its own evaluations included:
#        they are also in callbacks); ipm_rest = 1 - riccati - callbacks (line search, assembly
#        into the stage blocks, bookkeeping, and kkt_check's part outside its evaluations).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-2}
SOLVER=${2:-ipm}
T=${3:-5}
case "$SOLVER" in ipm | ipopt) ;; *) echo "solver: ipm or ipopt" >&2; exit 2 ;; esac
planners=$(printf 'rapid%.0s,' $(seq 1 "$N")); planners=${planners%,}
out=$(mktemp)
valgrind --tool=callgrind --callgrind-out-file="$out" \
  --toggle-collect='rapid::solver::detail::SolveRunner::solve(*' \
  build/release/apps/rapid/rapid sim --track oval --laps 3 --planners "$planners" --max-steps 20 \
  --solver "$SOLVER" --horizon "$T" --no-log >/dev/null 2>&1
total=$(callgrind_annotate "$out" | awk '/PROGRAM TOTALS/ {gsub(",","",$1); print $1}')
annotated=$(callgrind_annotate --inclusive=yes "$out")
inc() { awk -v f="$1" 'index($0, f) {gsub(",","",$1); print $1; exit}' <<<"$annotated"; }
sum() {
  local s=0 v
  for fn in "$@"; do v=$(inc "$fn"); s=$((s + ${v:-0})); done
  echo "$s"
}
cb=$(sum "OcpTnlp::eval_h(" "OcpTnlp::eval_jac_g(" "OcpTnlp::eval_g(" "OcpTnlp::eval_f(" \
  "OcpTnlp::eval_grad_f(")
proj=$(sum "rapid::solver::Track::project(")
if [ "$SOLVER" = ipopt ]; then
  mumps=$(sum "dmumps_c ")
  save=$(sum "dmumps_compute_memory_save")
  awk -v n="$N" -v T="$T" -v t="$total" -v m="$mumps" -v s="$save" -v c="$cb" -v p="$proj" 'BEGIN {
    printf "{\"solver\": \"ipopt\", \"agents\": %d, \"horizon\": %d, \"instructions\": %.0f, \"mumps\": %.3f, \"mumps_save_restore\": %.3f, \"callbacks\": %.3f, \"track_projection\": %.3f, \"ipopt_rest\": %.3f}\n",
           n, T, t, m / t, s / t, c / t, p / t, 1 - (m + c) / t }'
else
  kkt=$(sum "rapid::solver::detail::kkt_error(rapid::solver::detail::OcpProblem const&")
  lin=$(sum "RiccatiKktSolver::factor(" "RiccatiKktSolver::substitute(")
  awk -v n="$N" -v T="$T" -v t="$total" -v l="$lin" -v c="$cb" -v k="$kkt" -v p="$proj" 'BEGIN {
    printf "{\"solver\": \"ipm\", \"agents\": %d, \"horizon\": %d, \"instructions\": %.0f, \"riccati\": %.3f, \"callbacks\": %.3f, \"track_projection\": %.3f, \"kkt_check\": %.3f, \"ipm_rest\": %.3f}\n",
           n, T, t, l / t, c / t, p / t, k / t, 1 - (l + c) / t }'
fi
rm -f "$out"
