#!/usr/bin/env bash
# Checks `gcray reconstruct` as a user meets it: --help and usage errors (exit 1); every kind of
# bad input (one photo, more than the model takes, missing / zero-byte / corrupt files, masks of
# the wrong size, empty or all foreground, a weights folder whose config.json disagrees with its
# weights) exits 2 naming the file and leaves nothing at --out; photos of mixed sizes with masks,
# and grey / 16-bit / RGBA photos without, give the whole output folder, which COLMAP's own
# model_converter reads when colmap is installed.
# Usage: reconstruct_command.sh <path-to-gcray> <path-to-configs/tiny.toml>
set -u
gcray="$1"
config="$2"
here="$(dirname "${BASH_SOURCE[0]}")"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
source "$here/expect.sh"

# Weights of the tiny config (max_views 3, 16x16 inputs): two training steps are enough here.
"$gcray" train --config "$config" --run "$tmp/run" --data "$tmp/data" --train-scenes 2 \
    --val-scenes 1 --steps 2 --views 2:3 --batch 1 --warmup 1 --validate-every 0 \
    >"$tmp/train.log" 2>&1 || { echo "FAIL: training the tiny weights: $(tail -5 "$tmp/train.log")"; exit 1; }
weights="$tmp/run/weights.safetensors"
# Photos with masks: two renders of one object at different sizes.
"$gcray" render --out "$tmp/big" --procedural --seeds 3:4 --views 3 --size 48 \
    --gt-mesh-resolution 0 >/dev/null 2>&1 || { echo "FAIL: render"; exit 1; }
"$gcray" render --out "$tmp/small" --procedural --seeds 3:4 --views 3 --size 40 \
    --gt-mesh-resolution 0 >/dev/null 2>&1 || { echo "FAIL: render"; exit 1; }
scene_big=$(ls -d "$tmp/big"/*/ | head -1)
scene_small=$(ls -d "$tmp/small"/*/ | head -1)
mkdir -p "$tmp/photos" "$tmp/masks"
cp "${scene_big}images/000.png" "$tmp/photos/p0.png"; cp "${scene_big}masks/000.png" "$tmp/masks/p0.png"
cp "${scene_big}images/001.png" "$tmp/photos/p1.png"; cp "${scene_big}masks/001.png" "$tmp/masks/p1.png"
cp "${scene_small}images/002.png" "$tmp/photos/p2.png"; cp "${scene_small}masks/002.png" "$tmp/masks/p2.png"
p=("$tmp/photos/p0.png" "$tmp/photos/p1.png" "$tmp/photos/p2.png")
run=(--weights "$weights" --steps 3 --mesh-resolution 16)

expect 0 "usage: gcray reconstruct" reconstruct --help
expect 1 "\-\-out DIR is required" reconstruct "${p[@]}"
expect 1 "unknown option --nope" reconstruct "${p[@]}" --out "$tmp/o" --nope
expect 1 "exclude each other" reconstruct "${p[@]}" --out "$tmp/o" --focal 50 --intrinsics x.json

# Bad input: exit 2, the file named, nothing at --out.
bad() {
    local pattern="$1"
    shift
    expect 2 "$pattern" reconstruct "$@" --out "$tmp/o" "${run[@]}"
    [[ ! -e "$tmp/o" ]] || { echo "FAIL: $tmp/o left behind by: $*"; fail=1; rm -rf "$tmp/o"; }
}
bad "1 photo" "${p[0]}"
cp "${p[0]}" "$tmp/photos/p3.png"
bad "at most 3" "${p[@]}" "$tmp/photos/p3.png"
bad "$tmp/photos/none.png" "${p[0]}" "$tmp/photos/none.png"
: >"$tmp/photos/zero.png"
bad "zero.png: empty file" "${p[0]}" "$tmp/photos/zero.png"
echo "not a png" >"$tmp/photos/junk.png"
bad "junk.png: corrupt" "${p[0]}" "$tmp/photos/junk.png"
mkdir -p "$tmp/badmasks"
cp "$tmp/masks/p2.png" "$tmp/badmasks/p0.png"                   # 40x40 for a 48x48 photo
bad "no mask for" "${p[1]}" "${p[0]}" --masks "$tmp/badmasks"
cp "$tmp/masks/p1.png" "$tmp/badmasks/p1.png"
bad "badmasks/p0.png: the mask is 40x40" "${p[0]}" "${p[1]}" --masks "$tmp/badmasks"
python3 "$here/make_photos.py" "$tmp/photos" || { echo "FAIL: make_photos.py"; exit 1; }
mkdir -p "$tmp/emptymask" "$tmp/fullmask"
# p0 with an all-background mask and with an all-foreground one (p1 keeps its good mask).
cp "$tmp/masks/p1.png" "$tmp/emptymask/p1.png"
cp "$tmp/masks/p1.png" "$tmp/fullmask/p1.png"
python3 - "$tmp/emptymask/p0.png" "$tmp/fullmask/p0.png" <<'PY'
import sys, struct, zlib
def write(path, value, w=48, h=48):
    raw = b"".join(b"\x00" + bytes([value]) * w for _ in range(h))
    def chunk(k, d):
        return struct.pack(">I", len(d)) + k + d + struct.pack(">I", zlib.crc32(k + d) & 0xFFFFFFFF)
    open(path, "wb").write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
write(sys.argv[1], 0)
write(sys.argv[2], 255)
PY
bad "no foreground" "${p[0]}" "${p[1]}" --masks "$tmp/emptymask"
bad "every pixel is foreground" "${p[0]}" "${p[1]}" --masks "$tmp/fullmask"
# A weights folder whose config.json is not the weights' own.
mkdir -p "$tmp/wfolder"
cp "$weights" "$tmp/wfolder/weights.safetensors"
sed 's/"image_size":16/"image_size":32/' "$tmp/run/config.json" >"$tmp/wfolder/config.json"
expect 2 "wfolder/config.json" reconstruct "${p[@]}" --out "$tmp/o" --weights "$tmp/wfolder" --steps 2
[[ ! -e "$tmp/o" ]] || { echo "FAIL: $tmp/o left behind by the weights mismatch"; fail=1; rm -rf "$tmp/o"; }
expect 2 "no weights" reconstruct "${p[@]}" --out "$tmp/o" --weights "$tmp/nothing"

# Mixed sizes with masks: the whole folder.
out="$tmp/out"
expect 0 "cameras: " reconstruct "${p[@]}" --masks "$tmp/masks" --out "$out" "${run[@]}"
for f in cameras.json colmap/cameras.txt colmap/images.txt colmap/points3D.txt transforms.json \
    preview.png reconstruction.json; do
    [[ -s "$out/$f" ]] || { echo "FAIL: $out/$f missing or empty"; fail=1; }
done
grep -q '"mask": "file"' "$out/reconstruction.json" || { echo "FAIL: mask origin not recorded"; fail=1; }
expect 1 "exists" reconstruct "${p[@]}" --masks "$tmp/masks" --out "$out" "${run[@]}"
expect 0 '"format": "gcray.reconstruction"' reconstruct "${p[@]}" --masks "$tmp/masks" --out "$out" \
    "${run[@]}" --overwrite --json --focal 60
if command -v colmap >/dev/null && [[ -s "$out/colmap/images.txt" ]]; then
    mkdir -p "$tmp/bin_model"
    colmap model_converter --input_path "$out/colmap" --output_path "$tmp/bin_model" \
        --output_type BIN >"$tmp/colmap.log" 2>&1 ||
        { echo "FAIL: colmap model_converter: $(tail -3 "$tmp/colmap.log")"; fail=1; }
    [[ -s "$tmp/bin_model/images.bin" ]] || { echo "FAIL: colmap wrote no images.bin"; fail=1; }
fi

# A rendered scene as it is on disk, scored against its own cameras.json (--truth).
expect 0 "pose errors against .*rotation acc@15" reconstruct "${scene_big}images/000.png" \
    "${scene_big}images/001.png" "${scene_big}images/002.png" --masks "${scene_big}masks" \
    --truth "${scene_big}cameras.json" --out "$tmp/truth" "${run[@]}"
grep -q '"pose errors": "pose errors against' "$tmp/truth/reconstruction.json" ||
    { echo "FAIL: reconstruction.json lacks the pose errors"; fail=1; }
expect 2 "cameras.json: no camera for p0.png" reconstruct "${p[@]}" --masks "$tmp/masks" \
    --truth "${scene_big}cameras.json" --out "$tmp/o" "${run[@]}"

# Grey, 16-bit and RGBA photos without masks: background rule and alpha, conversions recorded.
expect 0 "cameras: " reconstruct "$tmp/photos/grey.png" "$tmp/photos/deep.png" \
    "$tmp/photos/alpha.png" --out "$tmp/kinds" "${run[@]}"
for want in "grey replicated" "16-bit" '"mask": "alpha"' '"mask": "background"'; do
    grep -q "$want" "$tmp/kinds/reconstruction.json" ||
        { echo "FAIL: reconstruction.json lacks '$want'"; fail=1; }
done

# The README's main job: the shipped weights (the tree's weights/, found without --weights) on
# the bundled example, fewer steps and a coarser mesh to be quick; every output is written.
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
example="$here/examples/data/procedural/proc_900000000"
if [[ -f "$here/weights/weights.safetensors" ]]; then
    expect 0 "cameras: [0-6] of 6 recovered" reconstruct \
        "$example"/images/*.png --masks "$example/masks" --truth "$example/cameras.json" \
        --out "$tmp/shipped" --steps 5 --mesh-resolution 32
    for f in mesh.ply cameras.json transforms.json preview.png reconstruction.json; do
        [[ -s "$tmp/shipped/$f" ]] || { echo "FAIL: the shipped model's run wrote no $f"; fail=1; }
    done
    # The near-surface SDF lattice (the default) gives the dense lattice's mesh, byte for byte,
    # with the trained field at the README's 128^3, in fewer evaluations.
    for mode in near dense; do
        extra=()
        [[ $mode == dense ]] && extra=(--dense-sdf)
        expect 0 "mesh:" reconstruct "$example"/images/*.png --masks "$example/masks" \
            --out "$tmp/lattice-$mode" --steps 5 "${extra[@]}"
    done
    cmp -s "$tmp/lattice-near/mesh.ply" "$tmp/lattice-dense/mesh.ply" ||
        { echo "FAIL: the near-surface lattice's mesh differs from the dense one"; fail=1; }
    evaluations() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['mesh']['sdf_evaluations'])" "$1"; }
    near=$(evaluations "$tmp/lattice-near/reconstruction.json")
    dense=$(evaluations "$tmp/lattice-dense/reconstruction.json")
    [[ $dense -eq 2097152 && $near -lt $((dense / 2)) ]] ||
        { echo "FAIL: SDF evaluations near $near, dense $dense (want 128^3 and under half)"; fail=1; }
else
    echo "FAIL: no shipped weights in $here/weights"
    fail=1
fi

[[ $fail -eq 0 ]] && echo "all reconstruct checks passed"
exit $fail
