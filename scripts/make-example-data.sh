#!/usr/bin/env bash
# Renders the bundled example scenes of examples/data/ (issue 10): three textured procedural
# objects from held-out seeds (never in a training split: those are 0..K-1 and >= 1e9) and two
# textured CGAL meshes (DESIGN.md section 7's real-mesh set), six 128x128 views each, with masks
# and the true cameras. The PNGs are committed; this script is how they were made.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/env.sh"
gcray="${GCRAY_BIN:-$root/build/examples/gcray}"
out="$root/examples/data"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
archive=""
for a in "${GCRAY_CGAL_DATA:-}" /usr/share/doc/libcgal-dev/data.tar.gz /var/cache/gcray/cgal-data.tar.gz; do
  [[ -n "$a" && -f "$a" ]] && { archive="$a"; break; }
done
[[ -n "$archive" ]] || { echo "make-example-data: no CGAL data archive (scripts/install-deps.sh)" >&2; exit 2; }
tar -xzf "$archive" -C "$tmp" data/meshes/elephant.off data/meshes/cow.off
rm -rf "$out.new"
"$gcray" render --out "$out.new/procedural" --procedural --seeds 900000000:900000003 --views 6 \
    --size 128 --gt-mesh-resolution 0
"$gcray" render --out "$out.new/meshes" --mesh "$tmp/data/meshes/elephant.off" \
    "$tmp/data/meshes/cow.off" --views 6 --size 128 --texture
rm -rf "$out"
mv "$out.new" "$out"
du -sh "$out"
