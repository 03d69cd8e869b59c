#!/usr/bin/env bash
# The evaluation tables of docs/results.md (issue 10): renders the test sets once, then runs
# `gcray eval` on each with the methods given, writing SET.md and SET.json beside the data.
#
#   scripts/eval-results.sh SET [SET ...] -- METHOD [METHOD ...] [-- EVAL-OPTION ...]
#
# Sets (rendered to $GCRAY_EVAL_DIR, default /var/tmp/gcray-eval, on first use):
#   procedural     100 procedural scenes of seeds 2e9.. (never in a training or validation
#                  split: those are 0..K-1 and 1e9..), 8 views of 128^2, the training
#                  distribution of textures and lights
#   cgal-plain     ten closed CGAL meshes (libcgal-demo's data archive), untextured
#   cgal-textured  the same meshes with a seeded solid texture each
#   dense          10 procedural scenes of 30 views (COLMAP's sanity row: it works on this data
#                  when the views are dense)
# Methods and options are gcray eval's, e.g.
#   scripts/eval-results.sh procedural -- model:weights colmap floor -- --ddim-steps 20
# Results go to $GCRAY_EVAL_DIR/results/SET{.md,.json}; the command line is written on top of
# the Markdown so a table always says how it was made.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/env.sh"
gcray="${GCRAY_BIN:-$root/build/examples/gcray}"
dir="${GCRAY_EVAL_DIR:-/var/tmp/gcray-eval}"
sets=() methods=() options=()
part=sets
for a in "$@"; do
  if [[ "$a" == -- ]]; then
    [[ $part == sets ]] && part=methods || part=options
    continue
  fi
  case $part in
    sets) sets+=("$a") ;;
    methods) methods+=(--method "$a") ;;
    options) options+=("$a") ;;
  esac
done
if [[ ${#sets[@]} -eq 0 || ${#methods[@]} -eq 0 ]]; then
  sed -n 2,20p "$0" | sed 's/^# \{0,1\}//' >&2
  exit 1
fi
meshes=(armadillo bunny00 camel cow elephant bull dino elk pig mushroom)

cgal_meshes() { # extracts the meshes once, prints their paths
  local out="$dir/cgal-meshes"
  if [[ ! -d "$out" ]]; then
    local archive=""
    for a in "${GCRAY_CGAL_DATA:-}" /usr/share/doc/libcgal-dev/data.tar.gz \
             /var/cache/gcray/cgal-data.tar.gz; do
      [[ -n "$a" && -f "$a" ]] && { archive="$a"; break; }
    done
    [[ -n "$archive" ]] || { echo "eval-results: no CGAL data archive (scripts/install-deps.sh)" >&2; exit 2; }
    mkdir -p "$out.tmp"
    tar -xzf "$archive" -C "$out.tmp" $(printf 'data/meshes/%s.off ' "${meshes[@]}")
    mv "$out.tmp"/data/meshes/*.off "$out.tmp"
    rm -rf "$out.tmp/data"
    mv "$out.tmp" "$out"
  fi
  for m in "${meshes[@]}"; do echo "$out/$m.off"; done
}

render_set() { # renders SET into $dir/SET unless it is there
  local set="$1" out="$dir/$1"
  [[ -f "$out/dataset.json" ]] && return 0
  rm -rf "$out.tmp"
  case "$set" in
    procedural) "$gcray" render --out "$out.tmp" --procedural --seeds 2000000000:2000000100 \
                  --views 8 --size 128 --gt-mesh-resolution 0 ;;
    dense) "$gcray" render --out "$out.tmp" --procedural --seeds 2000000000:2000000010 \
             --views 30 --size 256 --gt-mesh-resolution 0 ;;
    cgal-plain) mapfile -t files < <(cgal_meshes)
                "$gcray" render --out "$out.tmp" --mesh "${files[@]}" --views 8 --size 128 ;;
    cgal-textured) mapfile -t files < <(cgal_meshes)
                   "$gcray" render --out "$out.tmp" --mesh "${files[@]}" --views 8 --size 128 \
                     --texture ;;
    *) echo "eval-results: unknown set $set (procedural, cgal-plain, cgal-textured, dense)" >&2
       exit 1 ;;
  esac
  mv "$out.tmp" "$out"
}

mkdir -p "$dir/results"
for set in "${sets[@]}"; do
  render_set "$set"
  views=(--views 2:8)
  [[ "$set" == dense ]] && views=(--views 30 --subsets 1)
  cmd=("$gcray" eval --data "$dir/$set" "${methods[@]}" "${views[@]}" "${options[@]}"
       --out "$dir/results/$set.json" --markdown "$dir/results/$set.md.tmp")
  echo "eval-results: ${cmd[*]}" >&2
  "${cmd[@]}" >/dev/null
  { echo "<!-- $(printf '%q ' "${cmd[@]}" | sed "s|$root/||g; s|\\.md\\.tmp|.md|") -->"; echo
    cat "$dir/results/$set.md.tmp"; } >"$dir/results/$set.md"
  rm -f "$dir/results/$set.md.tmp"
  echo "eval-results: $dir/results/$set.md" >&2
done
