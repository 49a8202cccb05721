#!/usr/bin/env bash
# Installs the Debian 12 packages RAPID builds and tests with. Idempotent and non-interactive:
# packages already present are left alone, and apt is only called when something is missing.
set -euo pipefail

PACKAGES=(
  build-essential cmake pkg-config git
  coinor-libipopt-dev libeigen3-dev nlohmann-json3-dev libcli11-dev doctest-dev
  libspdlog-dev libcpp-httplib-dev libsqlite3-dev libboost-dev
  python3 python3-websocket curl
  clang libclang-rt-14-dev llvm
  ros-core libroscpp-dev python3-rospy libtf2-msgs-dev libstd-srvs-dev ros-std-msgs
  ros-geometry-msgs python3-tf2-msgs python3-std-srvs python3-geometry-msgs
)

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
