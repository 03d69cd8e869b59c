#!/usr/bin/env bash
# Pictures of a method's worst scenes for docs/results.md (issue 10): scripts/failure_analysis.py
# picks them from a `gcray eval` report, and `gcray reconstruct` of each scene's views (with its
# masks and, for the pose errors in the log, its true cameras) draws preview.png, copied to
# OUT/<scene>.png; the analysis's tables go to OUT/analysis.md.
#
#   scripts/failure-previews.sh REPORT.json DATA_DIR METHOD WEIGHTS OUT [--worst K] [--views N]
#                               [--steps K]   (the report's sampler: DDIM K; default DDPM)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/env.sh"
gcray="${GCRAY_BIN:-$root/build/examples/gcray}"
[[ $# -ge 5 ]] || { sed -n 2,8p "$0" | sed 's/^# \{0,1\}//' >&2; exit 1; }
report="$1" data="$2" method="$3" weights="$4" out="$5"
shift 5
worst=5 views=6 steps=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --worst) worst="$2"; shift 2 ;;
    --views) views="$2"; shift 2 ;;
    --steps) steps=(--steps "$2"); shift 2 ;;
    *) echo "failure-previews: unknown option $1" >&2; exit 1 ;;
  esac
done
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 "$root/scripts/failure_analysis.py" "$report" "$data" "$method" --worst "$worst" \
  >"$tmp/analysis.md"
grep -v '^WORST ' "$tmp/analysis.md" >"$out/analysis.md"
grep '^WORST ' "$tmp/analysis.md" | cut -d' ' -f2- | while read -r scene; do
  name=$(basename "$scene")
  mapfile -t images < <(ls "$scene"/images/*.png | head -n "$views")
  "$gcray" reconstruct "${images[@]}" --masks "$scene/masks" --truth "$scene/cameras.json" \
    --weights "$weights" "${steps[@]}" --out "$tmp/$name" >"$tmp/$name.log" 2>&1 ||
    { echo "failure-previews: reconstruct of $scene failed:" >&2; tail -3 "$tmp/$name.log" >&2; continue; }
  cp "$tmp/$name/preview.png" "$out/$name.png"
  echo "failure-previews: $out/$name.png ($(grep -m1 -i 'rotation' "$tmp/$name.log" || true))"
done
