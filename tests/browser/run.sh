#!/usr/bin/env bash
# The dashboard's browser tests: installs what is missing (Debian's chromium, Node.js and npm with
# apt; playwright-core from the lock file with npm ci, after checking that its engines accept this
# Node.js), then runs them against the real daemon.
# Screenshots, the exported SVG/JSON and the daemon's log land in tests/browser/artifacts/.
#
#   tests/browser/run.sh                      # all tests
#   tests/browser/run.sh --test-name-pattern=replay
#
# The daemon binary: $RAPID_BIN, else build-lead/apps/rapid/rapid, else build/release/apps/rapid/rapid.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"

# Chromium, Node.js and npm from Debian (scripts/install_deps.sh --tests: the one package list).
if [ ! -x /usr/bin/chromium ] || ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  "$repo/scripts/install_deps.sh" --tests
fi

cd "$here"
# The locked playwright-core must accept this Node.js (its engines field): say so clearly here
# rather than let Playwright fail inside the tests.
node check_node.mjs
# npm ci when playwright-core is missing or not the lock file's version.
want="$(node -p 'require("./package-lock.json").packages["node_modules/playwright-core"].version')"
have="$(node -p 'try { require("./node_modules/playwright-core/package.json").version } catch { "" }')"
if [ "$want" != "$have" ]; then
  npm ci --no-audit --no-fund
fi

if [ -z "${RAPID_BIN:-}" ]; then
  for candidate in "$repo/build-lead/apps/rapid/rapid" "$repo/build/release/apps/rapid/rapid"; do
    if [ -x "$candidate" ]; then RAPID_BIN="$candidate"; break; fi
  done
fi
if [ -z "${RAPID_BIN:-}" ] || [ ! -x "$RAPID_BIN" ]; then
  echo "run.sh: no rapid binary (set RAPID_BIN, or build it: cmake --preset release && cmake --build --preset release --target rapid)" >&2
  exit 1
fi
export RAPID_BIN
echo "run.sh: daemon $RAPID_BIN, browser /usr/bin/chromium ($(/usr/bin/chromium --version 2>/dev/null || echo '?'))"

status=0
node --test --test-concurrency=1 --test-reporter=spec "$@" check_node.test.mjs dashboard.test.mjs || status=$?
echo "run.sh: screenshots and exports in $here/artifacts/"
exit "$status"
