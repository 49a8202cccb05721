#!/bin/sh
# Integration tests against the real daemon binary (`rapid serve`): starts it on free loopback
# ports with temporary state dirs. The binary: $RAPID_BIN, else build/release, build/dev,
# build-lead, build-py (the first with `serve`). Uses Debian's python3 (it has python3-websocket,
# which the WebSocket tests need); PYTHON overrides it. Extra arguments go to unittest
# (e.g. -k test_ws). Exits non-zero on any failure.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
python=${PYTHON:-/usr/bin/python3}
if ! "$python" -c "import websocket" 2>/dev/null; then
  echo "warning: $python has no websocket module (apt-get install python3-websocket): WebSocket tests will be skipped" >&2
fi
cd "$repo"
# No daemon binary would skip every test: that is a failure here, not a pass.
if ! bin=$(cd "$here" && "$python" -c "import harness, sys; b = harness.find_binary(); print(b or ''); sys.exit(0 if b else 1)"); then
  echo "error: no rapid binary with a serve subcommand (set RAPID_BIN, or build build/release)" >&2
  exit 2
fi
echo "daemon binary: $bin" >&2
exec "$python" -m unittest discover -s tests/integration -t tests/integration -v "$@"
