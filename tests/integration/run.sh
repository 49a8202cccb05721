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
exec "$python" -m unittest discover -s tests/integration -t tests/integration -v "$@"
