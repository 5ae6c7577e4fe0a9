#!/usr/bin/env bash
# Installs every Debian package arteria needs (idempotent, quiet when all is there),
# then configures and builds a Release tree in build/ (executables in build/bin/).
#   scripts/setup.sh            packages + build
#   scripts/setup.sh --bench    also the peers the benchmarks compare against
#   ARTERIA_BUILD_DIR=dir       build elsewhere (default: build)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build_dir=${ARTERIA_BUILD_DIR:-$root/build}

packages=(
  build-essential cmake ninja-build pkg-config git zlib1g-dev
  libeigen3-dev libsuitesparse-dev libcgal-dev libgmp-dev libmpfr-dev
  libhdf5-dev libgmsh-dev
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libnifti2-dev libcli11-dev libspdlog-dev libfmt-dev nlohmann-json3-dev libtbb-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libopenmpi-dev openmpi-bin
  python3-numpy python3-nibabel python3-scipy python3-meshio python3-h5py
)
bench_packages=(elastix plastimatch python3-dipy libopenvdb-dev clang libclang-rt-14-dev)
[[ "${1:-}" == "--bench" ]] && packages+=("${bench_packages[@]}")

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=""; [[ $(id -u) -ne 0 ]] && sudo_cmd="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo_cmd apt-get update -qq
  $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

jobs=$(nproc 2>/dev/null || echo 2)
if [[ ! -f "$build_dir/CMakeCache.txt" ]]; then
  cmake -S "$root" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
cmake --build "$build_dir" -j "$jobs"
