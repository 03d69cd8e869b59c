#!/usr/bin/env bash
# Configures and builds gcray into ./build (Release, warnings as errors). Extra arguments are
# passed to CMake, e.g. -DGCRAY_KERNELS_ONLY=ON.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${GCRAY_BUILD_DIR:-$root/build}"
# ccache, when installed, makes rebuilds of unchanged sources (another clone, a CI rerun) cheap.
launcher=()
if command -v ccache >/dev/null; then
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
fi
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DGCRAY_WERROR=ON "${launcher[@]}" "$@" >/dev/null
cmake --build "$build" -j "$(nproc)"
