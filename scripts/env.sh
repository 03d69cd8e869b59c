# Sourced by the scripts: keeps PoCL's kernel cache in the build tree and bounds its threads.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export POCL_CACHE_DIR="${POCL_CACHE_DIR:-${GCRAY_BUILD_DIR:-$root/build}/pocl-cache}"
# gcray's own cache of program binaries (runtime/program_cache.hpp), beside PoCL's.
export GCRAY_CACHE_DIR="${GCRAY_CACHE_DIR:-${GCRAY_BUILD_DIR:-$root/build}/gcray-cache}"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-$(nproc)}"
