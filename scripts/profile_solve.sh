#!/usr/bin/env bash
# Where a solve's time goes: callgrind instruction counts inside the Ipopt call, for a closed-loop
# race of N RAPID agents from the oval's grid (20 steps). Prints the shares of MUMPS, of MUMPS's
# per-call save/restore bookkeeping and of our callbacks. Needs valgrind and a Release build.
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-2}
planners=$(printf 'rapid%.0s,' $(seq 1 "$N")); planners=${planners%,}
out=$(mktemp)
valgrind --tool=callgrind --callgrind-out-file="$out" \
  --toggle-collect='rapid::solver::detail::IpoptRunner::solve*' \
  build/release/apps/rapid/rapid sim --track oval --laps 3 --planners "$planners" --max-steps 20 --no-log >/dev/null 2>&1
total=$(callgrind_annotate "$out" | awk '/PROGRAM TOTALS/ {gsub(",","",$1); print $1}')
annotated=$(callgrind_annotate --inclusive=yes "$out")
inc() { awk -v f="$1" 'index($0, f) {gsub(",","",$1); print $1; exit}' <<<"$annotated"; }
mumps=$(inc "dmumps_c ")
save=$(inc "dmumps_compute_memory_save")
cb=0
for fn in "OcpTnlp::eval_h(" "OcpTnlp::eval_jac_g(" "OcpTnlp::eval_g(" "OcpTnlp::eval_f(" "OcpTnlp::eval_grad_f("; do
  v=$(inc "$fn"); cb=$((cb + ${v:-0}))
done
awk -v n="$N" -v t="$total" -v m="$mumps" -v s="$save" -v c="$cb" 'BEGIN {
  printf "{\"agents\": %d, \"instructions\": %d, \"mumps\": %.3f, \"mumps_save_restore\": %.3f, \"callbacks\": %.3f, \"ipopt_rest\": %.3f}\n",
         n, t, m / t, s / t, c / t, 1 - (m + c) / t }'
rm -f "$out"
