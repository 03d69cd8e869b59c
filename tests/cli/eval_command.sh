#!/usr/bin/env bash
# Checks `gcray eval`: --help, an unknown method (exit 1), a missing dataset (exit 2, naming
# dataset.json), and a small end-to-end run on two rendered scenes (N 2:3, 2 subsets, gt-noise)
# that prints the tables with exact ones for the noiseless source and writes JSON and Markdown;
# --merge of two separate runs equal to the joint run, and its refusals; --colmap-matcher-arg
# and --colmap-mapper-arg reaching a (fake) colmap's matcher and mapper.
# Usage: eval_command.sh <path-to-gcray>
set -u
gcray="$1"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
source "$(dirname "${BASH_SOURCE[0]}")/expect.sh"

expect 0 "usage: gcray eval" eval --help
expect 0 "eval " --help
expect 1 "unknown method 'nope'" eval --data "$tmp" --method nope
expect 1 "at least one --method" eval --data "$tmp"
expect 1 "gt-noise:x" eval --data "$tmp" --method gt-noise:x
expect 1 "\-\-views" eval --data "$tmp" --method gt-noise --views 1:3
expect 2 "dataset.json" eval --data "$tmp/missing" --method gt-noise

data="$tmp/data"
"$gcray" render --out "$data" --procedural --seeds 0:2 --views 4 --size 32 \
    --gt-mesh-resolution 0 >/dev/null 2>&1 || { echo "FAIL: render"; exit 1; }
out=$("$gcray" eval --data "$data" --method gt-noise --method gt-noise:20 --views 2:3 \
    --subsets 2 --out "$tmp/r.json" --markdown "$tmp/r.md" 2>"$tmp/err")
rc=$?
[[ $rc -eq 0 ]] || { echo "FAIL: eval exited $rc: $(cat "$tmp/err")"; fail=1; }
for want in "### Rotation accuracy @15°" "### Translation accuracy @0.1" \
    "### Camera-centre accuracy @0.1" "| Method | N=2 | N=3 |" "| gt-noise | 1.000 | 1.000 |" \
    "| gt-noise:20 |" "2 scenes, 2 subsets per scene and N"; do
    grep -qF -- "$want" <<<"$out" || { echo "FAIL: tables lack '$want': $out"; fail=1; }
done
[[ $(grep -c "| gt-noise | 1.000 | 1.000 |" <<<"$out") -eq 4 ]] ||
    { echo "FAIL: noiseless gt-noise is not 1 in all four accuracy tables: $out"; fail=1; }
grep -qF "| gt-noise | 0.0 | 0.0 |" <<<"$out" ||
    { echo "FAIL: noiseless gt-noise's median rotation error is not 0: $out"; fail=1; }
grep -q "eval: \[2/2\] proc_000001 gt-noise" "$tmp/err" || { echo "FAIL: no progress"; fail=1; }
[[ "$(cat "$tmp/r.md")" == "$out" ]] || { echo "FAIL: --markdown differs from stdout"; fail=1; }
grep -q '"format": "gcray.eval"' "$tmp/r.json" || { echo "FAIL: no JSON report"; fail=1; }
[[ $(grep -c '"subset":' "$tmp/r.json") -eq 16 ]] ||
    { echo "FAIL: expected 2 scenes x 2 N x 2 subsets x 2 methods = 16 subsets"; fail=1; }
"$gcray" eval --data "$data" --method gt-noise --views 2 --subsets 1 --json 2>/dev/null |
    grep -q '"aggregates"' || { echo "FAIL: --json"; fail=1; }

# --merge: the two methods run apart and merged print the joint run's tables; a report of
# another protocol, a method twice and --merge with --method are refused.
for m in gt-noise gt-noise:20; do
    "$gcray" eval --data "$data" --method "$m" --views 2:3 --subsets 2 --out "$tmp/part-$m.json" \
        >/dev/null 2>&1 || { echo "FAIL: eval --method $m"; fail=1; }
done
merged=$("$gcray" eval --merge "$tmp/part-gt-noise.json" --merge "$tmp/part-gt-noise:20.json" \
    --out "$tmp/merged.json" 2>"$tmp/err")
[[ "$merged" == "$out" ]] || { echo "FAIL: merged tables differ from the joint run's:
$merged"; fail=1; }
[[ -s "$tmp/merged.json" ]] || { echo "FAIL: --merge wrote no --out"; fail=1; }
"$gcray" eval --data "$data" --method floor --views 2:3 --subsets 1 --out "$tmp/one.json" \
    >/dev/null 2>&1 || { echo "FAIL: eval floor"; fail=1; }
expect 2 "one.json: 1 subsets per N against 2" eval --merge "$tmp/part-gt-noise.json" \
    --merge "$tmp/one.json"
expect 2 "is in an earlier report too" eval --merge "$tmp/part-gt-noise.json" \
    --merge "$tmp/part-gt-noise.json"
expect 1 "no --data or --method" eval --merge "$tmp/one.json" --method floor
expect 2 "missing.json" eval --merge "$tmp/missing.json"

# --colmap-mapper-arg words reach `colmap mapper` in order (a fake colmap on PATH records its
# calls and builds no model, so every subset is a miss, not an error).
mkdir -p "$tmp/bin"
printf '#!/bin/sh\necho "$@" >>"%s/colmap-calls"\nexit 0\n' "$tmp" >"$tmp/bin/colmap"
chmod +x "$tmp/bin/colmap"
out=$(PATH="$tmp/bin:$PATH" "$gcray" eval --data "$data" --method colmap --views 2 --subsets 1 \
    --colmap-mapper-arg --Mapper.init_min_num_inliers --colmap-mapper-arg=15 \
    --colmap-matcher-arg --SiftMatching.guided_matching --colmap-matcher-arg 1 2>"$tmp/err")
rc=$?
[[ $rc -eq 0 ]] || { echo "FAIL: eval with a model-less colmap exited $rc: $(cat "$tmp/err")"; fail=1; }
grep -q "^mapper .*--Mapper.init_min_num_inliers 15" "$tmp/colmap-calls" ||
    { echo "FAIL: mapper args not passed: $(cat "$tmp/colmap-calls" 2>&1)"; fail=1; }
grep -q "^exhaustive_matcher .*--SiftMatching.guided_matching 1" "$tmp/colmap-calls" ||
    { echo "FAIL: matcher args not passed: $(cat "$tmp/colmap-calls" 2>&1)"; fail=1; }
grep -qF -- "| colmap | 0.000 |" <<<"$out" || { echo "FAIL: colmap misses not scored: $out"; fail=1; }
# One camera per view by default (the rigs' fields of view differ), one shared on request.
grep -q "^feature_extractor .*--ImageReader.single_camera 0" "$tmp/colmap-calls" ||
    { echo "FAIL: COLMAP should get one camera per view by default"; fail=1; }
rm -f "$tmp/colmap-calls"
PATH="$tmp/bin:$PATH" "$gcray" eval --data "$data" --method colmap --views 2 --subsets 1 \
    --colmap-single-camera >/dev/null 2>&1
grep -q "^feature_extractor .*--ImageReader.single_camera 1" "$tmp/colmap-calls" ||
    { echo "FAIL: --colmap-single-camera did not reach COLMAP"; fail=1; }
expect 1 "colmap-mapper-arg needs a value" eval --data "$data" --method colmap --colmap-mapper-arg
expect 1 "colmap-matcher-arg needs a value" eval --data "$data" --method colmap --colmap-matcher-arg

# A scene whose cameras.json is damaged is named.
echo "{" >"$data/proc_000001/cameras.json"
expect 2 "proc_000001/cameras.json" eval --data "$data" --method gt-noise

[[ $fail -eq 0 ]] && echo "all eval checks passed"
exit $fail
