#!/usr/bin/env bash
# Installs the Debian 12 packages RAPID builds and tests with: the one list, checked on a fresh
# Debian 12 (scripts/fresh_check.sh). Idempotent and non-interactive: packages already present are
# left alone, and apt is only called when something is missing.
set -euo pipefail
# Usage: scripts/install_deps.sh [--tests]

PACKAGES=(
  build-essential cmake pkg-config git
  # Ipopt's pkg-config file names -llapack -lblas, but coinor-libipopt-dev does not depend on
  # their -dev packages (the .so links): without these two the first link fails.
  coinor-libipopt-dev liblapack-dev libblas-dev
  libeigen3-dev nlohmann-json3-dev libcli11-dev doctest-dev
  libspdlog-dev libcpp-httplib-dev libsqlite3-dev libboost-dev
  python3 python3-websocket curl
  clang libclang-rt-14-dev llvm
  ros-core libroscpp-dev python3-rospy libtf2-msgs-dev libstd-srvs-dev ros-std-msgs
  ros-geometry-msgs python3-tf2-msgs python3-std-srvs python3-geometry-msgs
)

# Only the tests need these (--tests; scripts/test.sh and tests/browser/run.sh pass it).
TEST_PACKAGES=(
  # The integration tests install the Python client into a venv (pip, no index needed).
  python3-venv python3-wheel python3-setuptools
  # systemd-analyze, for deploy_unit's `systemd-analyze verify deploy/rapid.service` (a
  # debootstrap minbase has no systemd; verify needs no running systemd).
  systemd
  # The fleet test (tests/integration/test_fleet.py): two daemons behind HAProxy with
  # deploy/haproxy.cfg.
  haproxy
  # The dashboard's browser tests: Debian's chromium and Node.js (18 on Debian 12).
  chromium nodejs
  # scripts/sweep.py --slurm against a one-node Slurm the test starts itself (slurm_sweep).
  slurm-wlm munge
)
# Debian's npm is its own package; a Node.js from elsewhere (NodeSource's nodejs carries npm and
# conflicts with Debian's) already gives the command.
command -v npm >/dev/null || TEST_PACKAGES+=(npm)
if [ "${1:-}" = "--tests" ]; then PACKAGES+=("${TEST_PACKAGES[@]}"); fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install_deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
