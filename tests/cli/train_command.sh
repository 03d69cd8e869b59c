#!/usr/bin/env bash
# Checks `gcray train` as a batch job sees it: --help and usage errors (exit 1); a run killed
# with SIGKILL between checkpoints resumes from the last one and ends with the same losses, the
# same log and the same weights as an uninterrupted run; SIGTERM writes a checkpoint and exits 0;
# a corrupt checkpoint is refused on resume (exit 2, naming the file); the weights serve as
# `gcray eval --method model:WEIGHTS`, with surface metrics.
# Usage: train_command.sh <path-to-gcray> <path-to-configs/tiny.toml>
set -u
gcray="$1"
config="$2"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
source "$(dirname "${BASH_SOURCE[0]}")/expect.sh"

expect 0 "usage: gcray train" train --help
expect 1 "either --run DIR" train --config "$config"
expect 1 "cannot change on --resume" train --resume "$tmp/none" --lr 1
expect 1 "n_max" train --config "$config" --run "$tmp/bad" --views 3:2
expect 2 "no training run to resume" train --resume "$tmp/none"

common=(--config "$config" --data "$tmp/data" --train-scenes 6 --val-scenes 2 --steps 300
        --views 2:3 --batch 2 --warmup 10 --log-every 10 --validate-every 0 --keep-last 2)
# Render the data once, so that both runs time only training.
expect 0 "data ready" train "${common[@]}" --prepare-only
expect 0 "finished at step 300" train "${common[@]}" --run "$tmp/whole"
# A step budget stops the run there (checkpoint written); one beyond the schedule is refused.
expect 0 "step budget reached at step 40" train "${common[@]}" --run "$tmp/part" --stop-at-step 40
[[ -f "$tmp/part/checkpoints/step_00000040.safetensors" ]] || { echo "FAIL: no checkpoint at the step budget"; fail=1; }
expect 2 "stop_at_step must be in" train --resume "$tmp/part" --stop-at-step 301

# SIGKILL at some point after the first periodic checkpoints (every ~0.1 s), then resume. The
# waits below end as soon as the run gets there; their bound (150 s) only has to outlast a cold
# kernel build on a loaded machine, where 10 s once did not (the kill then came before any
# checkpoint existed).
wait_for() { # CONDITION...: polls it every 50 ms for up to 150 s
    for _ in $(seq 1 3000); do "$@" && return 0; sleep 0.05; done
    return 1
}
"$gcray" train "${common[@]}" --run "$tmp/killed" --checkpoint-minutes 0.002 >"$tmp/k.log" 2>&1 &
pid=$!
two_checkpoints() { [[ $(ls "$tmp/killed/checkpoints" 2>/dev/null | grep -c '^step_.*safetensors$') -ge 2 ]]; }
wait_for two_checkpoints || echo "note: no two checkpoints within 150 s"
kill -9 $pid 2>/dev/null
wait $pid 2>/dev/null
last=$(ls "$tmp/killed/checkpoints" | grep '^step_' | sort | tail -1)
echo "killed after $last"
[[ "$last" == "step_00000300.safetensors" ]] && echo "note: the run finished before the kill"
expect 0 "finished at step 300" train --resume "$tmp/killed"
# The same losses: every train record from the first one the resumed run wrote whole (records
# of an interval cut by the kill are averaged over fewer steps).
if ! diff <(grep '"type":"train"' "$tmp/whole/log.jsonl" | sed 's/"data_ms[^l]*"loss"/"loss"/;s/,"lr".*//' | tail -10) \
          <(grep '"type":"train"' "$tmp/killed/log.jsonl" | sed 's/"data_ms[^l]*"loss"/"loss"/;s/,"lr".*//' | tail -10); then
    echo "FAIL: the resumed run's last losses differ from the uninterrupted run's"
    fail=1
fi
if ! cmp -s "$tmp/whole/weights.safetensors" "$tmp/killed/weights.safetensors"; then
    echo "FAIL: the resumed run's weights differ from the uninterrupted run's"
    fail=1
fi
[[ $(ls "$tmp/killed/checkpoints" | grep -c '^step_') -le 2 ]] || { echo "FAIL: --keep-last 2 kept more"; fail=1; }

# The trained weights as an eval method (cropped file views -> sampler -> cameras).
"$gcray" render --out "$tmp/ds" --procedural --seeds 0:2 --views 3 --size 48 >/dev/null 2>&1
# A run folder names its weights (and its config.json is checked against them); the model's
# meshes get the surface tables, the floor (no mesh) stays out of them.
expect 0 "| model:$tmp/whole (DDIM 5) |" eval --data "$tmp/ds" --method "model:$tmp/whole" --method floor \
    --views 2:3 --subsets 2 --ddim-steps 5 --mesh-resolution 24 --surface-samples 2000 \
    --markdown "$tmp/eval.md" --out "$tmp/eval.json"
grep -q "### F-score@0.05" "$tmp/eval.md" || { echo "FAIL: no surface tables"; fail=1; }
# Every subset's prediction came through, its mesh included (one evaluator serves them all).
if grep -q '"status": "error"' "$tmp/eval.json"; then
    echo "FAIL: model subsets failed: $(grep -m1 '"reason"' "$tmp/eval.json")"; fail=1
fi
# A scene rendered from a mesh is scored against its mesh.ply (a closed tetrahedron here).
printf 'OFF\n4 4 0\n0.6 0.6 0.6\n-0.6 -0.6 0.6\n-0.6 0.6 -0.6\n0.6 -0.6 -0.6\n3 0 1 2\n3 0 3 1\n3 0 2 3\n3 1 3 2\n' \
    >"$tmp/tetra.off"
"$gcray" render --out "$tmp/meshds" --mesh "$tmp/tetra.off" --views 3 --size 48 >/dev/null 2>&1
expect 0 "### F-score@0.05" eval --data "$tmp/meshds" --method "model:$tmp/whole" --views 2 \
    --subsets 1 --ddim-steps 2 --mesh-resolution 24 --surface-samples 2000
awk '/### F-score@0.05/,/^$/' "$tmp/eval.md" | sed 1d | grep -q '^| floor' &&
    { echo "FAIL: the floor has a surface row"; fail=1; }
grep -q "floor predicts no mesh" "$tmp/eval.md" || { echo "FAIL: no note on the floor"; fail=1; }
expect 2 "missing.safetensors" eval --data "$tmp/ds" --method "model:$tmp/missing.safetensors"

# --diagnose: the run's held-out split through every row, Markdown on stdout and the JSON to
# --out; --checkpoint names another file of the run (refused when it is not a checkpoint). The
# run's val_views are 2, 4, 8 and its network takes 3 views: N = 2 only.
expect 0 "| DDIM 20 from GT at t=90 |" train --diagnose "$tmp/whole" --out "$tmp/diag.json"
python3 -c "import json, sys; d = json.load(open(sys.argv[1])); assert d['step'] == 300 and \
    d['ns'] == [2] and any(c['row'] == 'floor' and c['group'] == 'all' for c in d['cells'])" \
    "$tmp/diag.json" || { echo "FAIL: --diagnose wrote no usable JSON"; fail=1; }
first=$(ls "$tmp/whole/checkpoints" | grep '^step_' | sort | head -1)
expect 0 "(step " train --diagnose "$tmp/whole" --checkpoint "$tmp/whole/checkpoints/$first"
expect 2 "missing.safetensors" train --diagnose "$tmp/whole" --checkpoint "$tmp/missing.safetensors"
expect 1 "--checkpoint goes with" train --checkpoint "$tmp/whole/checkpoints/$first" \
    --resume "$tmp/whole"
expect 1 "--out goes with" train --validate "$tmp/whole" --out "$tmp/x.json"

# --export: the shippable folder (EMA weights, f16 when asked, config and provenance beside),
# refused over an existing folder without --overwrite; eval takes it as a weights folder, and a
# config.json that is not the weights' own is refused, naming the key.
expect 0 "exported step" train --export "$tmp/whole" --out "$tmp/shipped" --f16
for f in weights.safetensors config.json options.json log.jsonl; do
    [[ -f "$tmp/shipped/$f" ]] || { echo "FAIL: export wrote no $f"; fail=1; }
done
[[ $(stat -c %s "$tmp/shipped/weights.safetensors") -lt $(stat -c %s "$tmp/whole/weights.safetensors") ]] ||
    { echo "FAIL: the f16 export is not smaller than the f32 weights"; fail=1; }
expect 2 "exists" train --export "$tmp/whole" --out "$tmp/shipped"
expect 0 "exported step" train --export "$tmp/whole" --out "$tmp/shipped" --overwrite
expect 1 "needs --out" train --export "$tmp/whole"
expect 0 "| model:$tmp/shipped (DDIM 2) |" eval --data "$tmp/ds" --method "model:$tmp/shipped" --views 2 \
    --subsets 1 --ddim-steps 2 --mesh-resolution 0
# --init-from: a new run from the exported weights goes on at their step (the schedule and the
# data order continue) and starts where they left off, far below a fresh run's first losses.
init=("${common[@]}")
init[${#init[@]}]=--steps; init[${#init[@]}]=340   # the later --steps wins
expect 0 "init: parameters and EMA from .*(step 300" train "${init[@]}" --run "$tmp/init" \
    --init-from "$tmp/shipped"
first_loss() { grep -m1 '"type":"train"' "$1" | sed 's/.*"total":\([0-9.e+-]*\).*/\1/'; }
last_loss() { grep '"type":"train"' "$1" | tail -1 | sed 's/.*"total":\([0-9.e+-]*\).*/\1/'; }
first_step() { grep -m1 '"type":"train"' "$1" | sed 's/.*"step":\([0-9]*\).*/\1/'; }
[[ $(first_step "$tmp/init/log.jsonl") -eq 310 ]] ||
    { echo "FAIL: the run from weights did not go on at step 300"; fail=1; }
echo "losses: from weights first $(first_loss "$tmp/init/log.jsonl"); the run they came from" \
    "first $(first_loss "$tmp/whole/log.jsonl"), last $(last_loss "$tmp/whole/log.jsonl")"
# Nearer the end of the run the weights came from than its start.
python3 -c "import sys; a, b, c = map(float, sys.argv[1:]); sys.exit(0 if a < (b + c) / 2 else 1)" \
    "$(first_loss "$tmp/init/log.jsonl")" "$(first_loss "$tmp/whole/log.jsonl")" \
    "$(last_loss "$tmp/whole/log.jsonl")" ||
    { echo "FAIL: the run from weights starts at a fresh run's loss"; fail=1; }
sed '0,/^width = 32/s//width = 64/' "$config" >"$tmp/wider.toml"   # the encoder 64 wide
expect 2 "encoder" train "${init[@]}" --config "$tmp/wider.toml" --run "$tmp/init2" \
    --init-from "$tmp/shipped"
expect 1 "cannot change on --resume" train --resume "$tmp/init" --init-from "$tmp/shipped"

sed -i 's/"width": *32/"width": 64/' "$tmp/shipped/config.json"
expect 2 "not the config of" eval --data "$tmp/ds" --method "model:$tmp/shipped" --views 2
expect 1 "mesh-resolution" eval --data "$tmp/ds" --method floor --mesh-resolution 3

# SIGTERM: a checkpoint, exit 0, "stopped by signal".
"$gcray" train "${common[@]}" --steps 100000 --run "$tmp/term" >"$tmp/t.log" 2>&1 &
pid=$!
wait_for grep -q '^step ' "$tmp/t.log" || echo "note: no step line within 150 s"
kill -TERM $pid
wait $pid
rc=$?
if [[ $rc -ne 0 ]] || ! grep -q "stopped by signal" "$tmp/t.log"; then
    echo "FAIL: SIGTERM: exit $rc; output: $(cat "$tmp/t.log")"
    fail=1
else
    echo "ok: SIGTERM -> checkpoint, exit 0"
fi

# A damaged checkpoint is refused on resume, naming it.
ck=$(ls "$tmp/term/checkpoints"/step_* | tail -1)
truncate -s 1000 "$ck"
expect 2 "$(basename "$ck")" train --resume "$tmp/term"
exit $fail
