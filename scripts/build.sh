#!/usr/bin/env bash
# Configures and builds gcray into ./build (Release, warnings as errors). Extra arguments are
# passed to CMake, e.g. -DGCRAY_KERNELS_ONLY=ON.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${GCRAY_BUILD_DIR:-$root/build}"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DGCRAY_WERROR=ON "$@" >/dev/null
cmake --build "$build" -j "$(nproc)"
