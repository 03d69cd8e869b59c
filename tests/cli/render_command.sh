#!/usr/bin/env bash
# Checks `gcray render`: procedural and mesh scenes in the on-disk layout (also with --texture),
# that the loader (`gcray render --check`) accepts them and rejects a damaged one, --help, usage
# errors (exit 1), refusing to overwrite an existing scene (exit 2, files unchanged) and a missing
# mesh (exit 2).
# Usage: render_command.sh <path-to-gcray>
set -u
gcray="$1"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
source "$(dirname "${BASH_SOURCE[0]}")/expect.sh"
check_file() {
    if [[ ! -s "$1" ]]; then
        echo "FAIL: missing or empty $1"
        fail=1
    fi
}

out="$tmp/data"
expect 0 "usage: gcray render" render --help
expect 0 "render " --help
expect 0 "wrote 2 scenes" render --out "$out" --procedural --seeds 3:5 --views 4 --size 32 \
    --gt-mesh-resolution 24
for s in proc_000003 proc_000004; do
    for f in cameras.json scene.json object.json mesh.ply images/000.png images/003.png \
             masks/000.png masks/003.png; do
        check_file "$out/$s/$f"
    done
    [[ -e "$out/$s/images/004.png" ]] && { echo "FAIL: a fifth image in $s"; fail=1; }
done
check_file "$out/dataset.json"
ls -a "$out" | grep -q '\.tmp-' && { echo "FAIL: temporary folder left in $out"; fail=1; }
expect 0 "2 scenes, 8 views, all load" render --check --out "$out"

# An existing scene is refused before anything is rendered; its files stay as they were.
before=$(cksum "$out/proc_000004/cameras.json")
expect 2 "proc_000004: scene folder already exists" render --out "$out" --procedural \
    --seeds 4:6 --views 2 --size 32
[[ "$(cksum "$out/proc_000004/cameras.json")" == "$before" ]] ||
    { echo "FAIL: proc_000004 was changed"; fail=1; }
[[ -e "$out/proc_000005" ]] && { echo "FAIL: proc_000005 rendered despite the error"; fail=1; }
expect 0 "wrote 2 scenes" render --out "$out" --procedural --seeds 4:6 --views 2 --size 32 \
    --overwrite --gt-mesh-resolution 0
expect 0 "3 scenes, 8 views, all load" render --check --out "$out"

# A mesh scene: a closed cube in OFF.
cat >"$tmp/cube.off" <<'END_OFF'
OFF
8 12 0
-1 -1 -1
1 -1 -1
1 1 -1
-1 1 -1
-1 -1 1
1 -1 1
1 1 1
-1 1 1
3 0 2 1
3 0 3 2
3 4 5 6
3 4 6 7
3 0 1 5
3 0 5 4
3 2 3 7
3 2 7 6
3 1 2 6
3 1 6 5
3 0 4 7
3 0 7 3
END_OFF
expect 0 "wrote 1 scenes" render --out "$out" --mesh "$tmp/cube.off" --views 3 --size 32
check_file "$out/cube/mesh.ply"
check_file "$out/cube/images/002.png"
grep -q '"source": "mesh"' "$out/cube/scene.json" || { echo "FAIL: cube scene.json"; fail=1; }
expect 0 "\"scenes\": 4, \"views\": 11" render --check --out "$out" --json

# --texture: seeded solid textures on meshes and procedural objects; the scenes load back (a
# procedural object's texture travels in object.json).
expect 0 "wrote 1 scenes" render --out "$tmp/tex" --mesh "$tmp/cube.off" --views 2 --size 32 \
    --texture
expect 0 "wrote 2 scenes" render --out "$tmp/tex" --procedural --seeds 0:2 --views 2 --size 32 \
    --texture --gt-mesh-resolution 0
expect 0 "3 scenes, 6 views, all load" render --check --out "$tmp/tex"

# Bad input: missing mesh (named), a damaged scene (the file named), usage errors.
expect 2 "$tmp/nope.ply: mesh file does not exist" render --out "$out" --mesh "$tmp/nope.ply"
rm "$out/proc_000003/images/001.png"
expect 2 "proc_000003/images/001.png" render --check --out "$out"
expect 1 "unknown option --bogus" render --out "$out" --bogus
expect 1 "--out DIR is required" render --procedural --seeds 0:1
expect 1 "exactly one of" render --out "$out"
expect 1 "A < B" render --out "$out" --procedural --seeds 5:5
expect 1 "needs an integer" render --out "$out" --procedural --seeds 0:1 --views many
exit $fail
