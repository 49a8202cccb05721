#!/bin/sh
# What the fleet's balancer adds per plan (docs/bench_server.md, "Through the balancer"): starts
# two daemons and HAProxy with deploy/haproxy.cfg on free loopback ports, then bench_server
# --url (daemon 0) --via (the balancer): one race on daemon 0, its plans alternating between the
# daemon and HAProxy, one keep-alive connection each. bench_server's JSON on stdout.
# Usage: tests/bench/bench_fleet.sh [BUILD_DIR (default build/release)] [bench_server options]
set -eu
repo=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$repo/build/release}
[ $# -gt 0 ] && shift
rapid="$build/apps/rapid/rapid"
bench="$build/tests/bench_server"
command -v haproxy >/dev/null || { echo "bench_fleet: no haproxy (apt-get install haproxy)" >&2; exit 2; }
[ -x "$rapid" ] && [ -x "$bench" ] || { echo "bench_fleet: build rapid and bench_server in $build" >&2; exit 2; }
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
tmp=$(mktemp -d)
pids=""
cleanup() {
  for p in $pids; do kill "$p" 2>/dev/null || true; done
  for p in $pids; do wait "$p" 2>/dev/null || true; done
  rm -rf "$tmp"
}
trap cleanup EXIT INT TERM
p0=$(free_port); p1=$(free_port); pb=$(free_port)
"$rapid" serve --listen "127.0.0.1:$p0" --state-dir "$tmp/0" --demo off >"$tmp/d0.out" 2>"$tmp/d0.log" &
pids="$pids $!"
"$rapid" serve --listen "127.0.0.1:$p1" --state-dir "$tmp/1" --demo off >"$tmp/d1.out" 2>"$tmp/d1.log" &
pids="$pids $!"
RAPID_FLEET_LISTEN="127.0.0.1:$pb" RAPID_DAEMON_0="127.0.0.1:$p0" RAPID_DAEMON_1="127.0.0.1:$p1" \
  haproxy -db -f "$repo/deploy/haproxy.cfg" >"$tmp/haproxy.log" 2>&1 &
pids="$pids $!"
# Until HAProxy's checks see daemon 0 (a daemon-0 race id answers the daemon's 404, not 503).
probe=$(python3 -c 'import zlib; print(next(f"probe-{i}" for i in range(99) if zlib.crc32(f"probe-{i}".encode()) % 2 == 0))')
for _ in $(seq 100); do
  code=$(curl -s -o /dev/null -w '%{http_code}' "127.0.0.1:$pb/api/v1/races/$probe" || true)
  [ "$code" = 404 ] && break
  sleep 0.1
done
[ "$code" = 404 ] || { echo "bench_fleet: the balancer does not reach daemon 0 ($code)" >&2; cat "$tmp/haproxy.log" >&2; exit 1; }
"$bench" --url "http://127.0.0.1:$p0" --via "http://127.0.0.1:$pb" "$@"
