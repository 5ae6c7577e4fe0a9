#!/usr/bin/env bash
# Runs setup (packages + Release build), then the whole test suite with ctest.
#   scripts/test.sh [ctest arguments...]     e.g. scripts/test.sh -R Nifti
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build_dir=${ARTERIA_BUILD_DIR:-$root/build}
"$root/scripts/setup.sh"
cd "$build_dir"
ctest --output-on-failure -j "$(nproc 2>/dev/null || echo 2)" --timeout 900 "$@"
