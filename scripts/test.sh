#!/usr/bin/env bash
# Installs what is missing, builds, and runs the whole test suite under CTest.
# --kernels-only builds and tests only runtime/ + kernels/ (OpenCL and a compiler).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cmake_args=()
deps_args=()
if [[ "${1:-}" == "--kernels-only" ]]; then
  cmake_args+=(-DGCRAY_KERNELS_ONLY=ON)
  deps_args+=(--kernels-only)
fi
"$root/scripts/install-deps.sh" "${deps_args[@]}"
"$root/scripts/build.sh" "${cmake_args[@]}"
source "$root/scripts/env.sh"
# No program binaries stored: on a cold cache (CI) PoCL would compile a generic work-group
# function of every kernel to hand each binary out, and no test launches those (docs/ci.md).
export GCRAY_PROGRAM_CACHE="${GCRAY_PROGRAM_CACHE:-locks}"
cd "${GCRAY_BUILD_DIR:-$root/build}"
# Four tests per core: many kernel tests spend most of their time waiting on small
# launches and reads (their CPU time is a fraction of their wall time), so they overlap well.
ctest --output-on-failure -j "$((4 * $(nproc)))"
