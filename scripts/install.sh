#!/usr/bin/env bash
# Installs fastcal's dependencies from Debian 12's packages and builds it (Release)
# into ./build. Run as root (or with sudo available). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
packages=(build-essential cmake pkg-config
  libeigen3-dev libsuitesparse-dev libopenblas-dev libceres-dev libhdf5-dev hdf5-tools
  libcli11-dev libtomlplusplus-dev nlohmann-json3-dev libspdlog-dev libfmt-dev libssl-dev libcpp-httplib-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  calculix-ccx python3 python3-numpy python3-h5py python3-matplotlib
  liberfa-dev python3-astropy
  pybind11-dev python3-dev python3-pytest
  slurm-wlm munge)
missing=()
for p in "${packages[@]}"; do dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo_cmd apt-get update -q
  $sudo_cmd apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
echo "built: build/app/fastcal"
