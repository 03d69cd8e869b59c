#!/usr/bin/env bash
# The main job on the bundled default: install what is missing, build, list the OpenCL devices
# and run the kernel self-check on the selected device ($GCRAY_DEVICE or --device).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install-deps.sh"
"$root/scripts/build.sh"
source "$root/scripts/env.sh"
gcray="${GCRAY_BUILD_DIR:-$root/build}/examples/gcray"
"$gcray" devices
"$gcray" selfcheck "$@"
