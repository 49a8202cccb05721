#!/bin/sh
# Integration tests against the real daemon binary (`rapid serve`): starts it on free loopback
# ports with temporary state dirs. The binary: $RAPID_BIN, else build/release, build/dev,
# build-lead, build-py (the first with `serve`). Extra arguments go to unittest (e.g. -k test_ws).
# Exits non-zero on any failure.
#
# The tests and the example use the installed Python client: a venv at $RAPID_PY_VENV (ctest:
# the build directory's py-venv; default build/py-venv), made from $PYTHON (default Debian's
# /usr/bin/python3) with --system-site-packages, so that it sees Debian's python3-websocket,
# setuptools and wheel, and clients/python installed into it with `pip install
# --no-build-isolation --no-index` (no package index needed). The venv is made and the client
# reinstalled only when the client's files (or $PYTHON) changed since the last install.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
base_python=${PYTHON:-/usr/bin/python3}
venv=${RAPID_PY_VENV:-$repo/build/py-venv}
case $venv in /*) ;; *) venv="$(pwd)/$venv" ;; esac
client="$repo/clients/python"
python="$venv/bin/python"

# What the venv was made from, and what the installed client was built from (every file of the
# client but what a build writes).
python_id() {
  echo "python: $(command -v "$base_python") $("$base_python" -c 'import sys; print(sys.version)' | head -1)"
}
client_id() {
  (cd "$client" && find . \( -name build -o -name dist -o -name '*.egg-info' -o -name __pycache__ \) -prune \
     -o -type f ! -name '*.pyc' -print | LC_ALL=C sort | xargs sha256sum) | sha256sum | cut -d' ' -f1
}

install_client() {
  want_python=$(python_id)
  want_client=$(client_id)
  if [ -x "$python" ] && [ "$(cat "$venv/.rapid-python" 2>/dev/null)" = "$want_python" ] &&
     "$python" -c "import sys" 2>/dev/null; then
    if [ "$(cat "$venv/.rapid-client" 2>/dev/null)" = "$want_client" ] &&
       "$python" -c "import rapid_client" 2>/dev/null; then
      return 0
    fi
  else
    if ! "$base_python" -c "import setuptools, wheel" 2>/dev/null; then
      echo "error: $base_python lacks setuptools or wheel, which the client's install needs (Debian's /usr/bin/python3 with python3-setuptools python3-wheel has them)" >&2
      return 1
    fi
    echo "making the venv $venv from $base_python" >&2
    rm -f "$venv/.rapid-python"
    if ! "$base_python" -m venv --clear --system-site-packages "$venv" >&2; then
      echo "error: $base_python -m venv failed (Debian: apt-get install python3-venv)" >&2
      return 1
    fi
    echo "$want_python" >"$venv/.rapid-python"
  fi
  echo "installing clients/python into $venv" >&2
  rm -f "$venv/.rapid-client"
  # Built from a copy: a build writes build/ and *.egg-info next to its sources, and two runs
  # (two build directories) would share them in the source tree.
  src=$(mktemp -d)
  tar -C "$client" --exclude=./build --exclude=./dist --exclude='*.egg-info' --exclude=__pycache__ \
    -cf - . | tar -C "$src" -xf -
  status=0
  "$python" -m pip install --quiet --no-build-isolation --no-index --force-reinstall --no-deps \
    --disable-pip-version-check "$src" >&2 || status=$?
  rm -rf "$src"
  if [ "$status" -ne 0 ]; then
    echo "error: pip install --no-build-isolation of clients/python into $venv failed" >&2
    return 1
  fi
  echo "$want_client" >"$venv/.rapid-client"
}

mkdir -p "$(dirname "$venv")"
# One install at a time per venv (two runs sharing one build directory).
exec 9>"$venv.lock"
flock 9
install_client
flock -u 9

# The WebSocket tests are part of the suite: without the module they would be skipped, and a
# run that skips them for a missing package is not a pass.
if ! "$python" -c "import websocket" 2>/dev/null; then
  echo "error: $python has no websocket module (apt-get install python3-websocket, or the client's ws extra); the WebSocket tests need it" >&2
  exit 2
fi
cd "$repo"
# No daemon binary would skip every test: that is a failure here, not a pass.
if ! bin=$(cd "$here" && "$python" -c "import harness, sys; b = harness.find_binary(); print(b or ''); sys.exit(0 if b else 1)"); then
  echo "error: no rapid binary with a serve subcommand (set RAPID_BIN, or build build/release)" >&2
  exit 2
fi
echo "daemon binary: $bin" >&2
exec "$python" -m unittest discover -s tests/integration -t tests/integration -v "$@"
