#!/usr/bin/env bash
# The README's two commands on a fresh Debian 12, as a new user would run them: a chroot made by
# ../shared/tools/fresh-machine (debootstrap minbase + the compiler toolchain, cmake, git, python3,
# curl, nodejs, npm), reset to its pristine copy before each command, with this repository's
# committed HEAD copied in (uncommitted changes are NOT tried).
#
#   sudo scripts/fresh_check.sh [--dir DIR] [--only demo|test]
#
#   demo: scripts/demo.sh in the background until /healthz answers, then the demo race simulated
#         (POST .../simulate start) until its simulation is finished with a winner;
#   test: scripts/test.sh, which must exit 0 with every ctest test run and passed (none skipped).
#
# Prints each command's wall time and result and ends with one JSON line; the logs are kept in
# build/fresh_check/ (demo.log, test.log). Needs root (debootstrap, chroot, bind mounts). The first
# run makes DIR (about 5 minutes, kept with its pristine copy DIR.tar for later runs). The chroot
# shares the host's network: the daemon gets a free port of the host.
#
# Inside the chroot the same script runs with --inside demo|test (not for direct use).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

# All in one function, called on the last line: bash reads a script as it runs, and a script
# edited (or checked out anew) while a long run is under way would otherwise run the new text
# from the old offset.
main() {

if [ "${1:-}" = "--inside" ]; then
  what=$2
  seconds() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", (b - a) / 1e9 }'; }
  case $what in
  demo)
    port=$3
    base="http://127.0.0.1:$port"
    t0=$(date +%s%N)
    # demo.sh's own output (apt, the build, the daemon's log) goes to the outer log as it comes
    scripts/demo.sh --listen "127.0.0.1:$port" 2>&1 &
    pid=$!
    stop_daemon() { kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; }
    trap stop_daemon EXIT
    until curl -sf "$base/healthz" >/root/health.json 2>/dev/null; do
      if ! kill -0 "$pid" 2>/dev/null; then
        echo "demo: scripts/demo.sh exited before /healthz answered (its output is above)"
        exit 1
      fi
      sleep 1
    done
    t_ready=$(date +%s%N)
    echo "demo: /healthz answered $(cat /root/health.json) after $(seconds "$t0" "$t_ready") s"
    curl -sf -X POST "$base/api/v1/races/demo/simulate" -d '{"action": "start"}' >/dev/null
    for _ in $(seq 1 1200); do
      curl -sf "$base/api/v1/races/demo/simulation" >/root/simulation.json
      state=$(python3 -c 'import json; print(json.load(open("/root/simulation.json"))["state"])')
      [ "$state" = running ] || break
      sleep 0.5
    done
    t_done=$(date +%s%N)
    python3 - "$state" <<'PY'
import json, sys
sim = json.load(open("/root/simulation.json"))
r = sim.get("result", {})
ok = sys.argv[1] == "finished" and r.get("winner") is not None and not r.get("stalled", False)
print(f"demo: simulation {sys.argv[1]} at step {sim.get('step')} ({sim.get('time')} s of race time),"
      f" winner {r.get('winner')}, collisions {r.get('collisions')}, stalled {r.get('stalled')}")
sys.exit(0 if ok else 1)
PY
    echo "demo: race simulated in $(seconds "$t_ready" "$t_done") s"
    ;;
  test)
    scripts/test.sh
    ;;
  *) echo "fresh_check: --inside demo PORT | test" >&2; exit 2 ;;
  esac
  exit 0
fi

dir=/var/tmp/rapid-fresh-deb12
only=""
while [ $# -gt 0 ]; do
  case $1 in
  --dir) dir=$2; shift 2 ;;
  --only) only=$2; shift 2 ;;
  *) echo "usage: scripts/fresh_check.sh [--dir DIR] [--only demo|test]" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" -eq 0 ] || { echo "fresh_check: needs root (debootstrap, chroot)" >&2; exit 1; }
tool=${FRESH_MACHINE:-$repo/../shared/tools/fresh-machine}
[ -x "$tool" ] || [ -f "$tool" ] || { echo "fresh_check: no fresh-machine tool at $tool (set FRESH_MACHINE)" >&2; exit 1; }
if ! git -C "$repo" diff --quiet HEAD 2>/dev/null; then
  echo "fresh_check: note: uncommitted changes are not tried (the chroot gets HEAD $(git -C "$repo" rev-parse --short HEAD))" >&2
fi
out="$repo/build/fresh_check"
mkdir -p "$out"
[ -f "$dir.tar" ] || bash "$tool" make "$dir"

declare -A wall result
run_one() {
  local what=$1 cmd=$2 start end status=0
  # (head is not local: the JSON line below reports it)
  bash "$tool" reset "$dir" >/dev/null
  head=$(git -C "$repo" rev-parse --short HEAD)  # what `try` copies in, and the JSON reports
  echo "fresh_check: $what on a fresh Debian 12 ($dir, HEAD $head): $cmd"
  start=$(date +%s)
  bash "$tool" try "$dir" "$repo" "$cmd" >"$out/$what.log" 2>&1 || status=$?
  end=$(date +%s)
  wall[$what]=$((end - start))
  if [ "$what" = test ] && [ "$status" -eq 0 ]; then
    # every ctest test run and passed: "100% tests passed, 0 tests failed out of N", no skips
    if ! grep -qE '^100% tests passed, 0 tests failed out of [0-9]+' "$out/$what.log" ||
      grep -qE 'Skipped|\*\*\*Not Run|skipped=[0-9]|^# skipped [1-9]' "$out/$what.log"; then
      echo "fresh_check: test: ctest did not run and pass every test (see $out/test.log)"
      status=1
    fi
  fi
  result[$what]=$([ "$status" -eq 0 ] && echo passed || echo "failed ($status)")
  grep -E '^demo: |tests passed|tests failed|^fuzz' "$out/$what.log" | tail -n 8 || true
  echo "fresh_check: $what: ${result[$what]} in ${wall[$what]} s (log: $out/$what.log)"
}

port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
[ "$only" = test ] || run_one demo "scripts/fresh_check.sh --inside demo $port"
[ "$only" = demo ] || run_one test "scripts/fresh_check.sh --inside test"
bash "$tool" reset "$dir" >/dev/null

load=$(cut -d' ' -f1-3 /proc/loadavg)
json="{\"head\": \"$head\", \"load\": \"$load\""
for w in demo test; do
  [ -n "${result[$w]:-}" ] && json+=", \"$w\": {\"result\": \"${result[$w]}\", \"wall_s\": ${wall[$w]}}"
done
echo "$json}"
for w in demo test; do [ "${result[$w]:-passed}" = passed ] || exit 1; done
}

main "$@"
exit
