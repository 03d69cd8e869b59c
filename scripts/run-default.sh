#!/usr/bin/env bash
# The main job on the bundled default: install what is missing, build, list the OpenCL devices,
# then `gcray reconstruct` of a bundled example scene (examples/data/: six unposed 128x128
# views with masks) with the shipped weights (weights/). It prints the pose errors against the
# scene's true cameras and where the mesh, the cameras and the preview were written.
#
#   scripts/run-default.sh [gcray reconstruct options, e.g. --device 1 --steps 20]
#
# $GCRAY_SCENE picks another scene folder (images/, masks/, cameras.json), $GCRAY_OUT the output
# folder (default build/reconstruction, replaced on each run).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install-deps.sh"
"$root/scripts/build.sh"
source "$root/scripts/env.sh"
gcray="${GCRAY_BUILD_DIR:-$root/build}/examples/gcray"
scene="${GCRAY_SCENE:-$root/examples/data/procedural/proc_900000000}"
out="${GCRAY_OUT:-${GCRAY_BUILD_DIR:-$root/build}/reconstruction}"
"$gcray" devices
"$gcray" reconstruct "$scene"/images/*.png --masks "$scene/masks" --truth "$scene/cameras.json" \
  --out "$out" --overwrite "$@"
