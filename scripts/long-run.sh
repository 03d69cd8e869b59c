#!/usr/bin/env bash
# The long run of issue 9 and its two ablations at equal budget (docs/training.md), resumable:
#
#   scripts/long-run.sh main 2      the default settings for 2 hours of training time
#   scripts/long-run.sh main 8      ... continued (same run, exactly) up to 8 hours
#   scripts/long-run.sh nosdf 2     --no-sdf-condition, same seed and data, as far as main at 2 h
#   scripts/long-run.sh nosurf 2    --no-surface-loss, same seed and data, as far as main at 2 h
#
# A run stopped by SIGTERM (a session's end) is resumed by the same command. When a run reaches
# its budget, its last checkpoint is also copied to RUN/at-<H>h.safetensors (and its step to
# RUN/at-<H>h.step), so the 2-hour point the ablations are compared with survives the main run's
# later checkpoints. The ablations train to main's step at H hours (--stop-at-step), not for H
# hours of wall time: on a shared machine the same hours buy a different number of steps, and
# the comparison is meant to be at equal work. On a machine that lost main's run folder,
# `long-run.sh main 2` trains main again to that step, for the checkpoint the ablations are
# measured against. Runs go to
# $GCRAY_RUNS (default /var/tmp/gcray-runs/long/ARM), data to $GCRAY_DATA (/var/tmp/gcray-data).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/env.sh"
arm="${1:?usage: long-run.sh main|nosdf|nosurf HOURS}"
hours="${2:?usage: long-run.sh main|nosdf|nosurf HOURS}"
runs="${GCRAY_RUNS:-/var/tmp/gcray-runs/long}"
data="${GCRAY_DATA:-/var/tmp/gcray-data}"
gcray="${GCRAY_BIN:-$root/build/examples/gcray}"
# The settings the study chose (docs/training.md): the schedule spans what 8 hours reach.
settings=(--config "$root/configs/default.toml" --data "$data" --train-scenes 30000
          --steps 50000 --warmup 1000 --validate-every 2500 --seed 0 --lr 1e-3)
extra=()
case "$arm" in
  main) ;;
  nosdf) extra+=(--no-sdf-condition) ;;
  nosurf) extra+=(--no-surface-loss) ;;
  *) echo "unknown arm $arm (main, nosdf, nosurf)" >&2; exit 1 ;;
esac
mkdir -p "$runs"
run="$runs/$arm"
step_file="$runs/main/at-${hours}h.step"
# The shipped run's first leg stopped at its 2-hour budget at step 14542 (the validation record
# at its end in weights/log.jsonl): on a machine that lost the run folders this is main's step.
if [[ ! -f "$step_file" && "$hours" == 2 ]]; then
  mkdir -p "$runs/main"
  echo 14542 >"$step_file"
  echo "long-run: $step_file is missing; wrote the shipped run's step at 2 h (14542)"
fi
budget=(--hours "$hours")
if [[ "$arm" != main ]]; then
  [[ -f "$step_file" ]] || { echo "long-run: $step_file is missing (run main to $hours h first)" >&2; exit 1; }
  budget=(--stop-at-step "$(cat "$step_file")")
elif [[ -f "$step_file" && ! -f "$run/at-${hours}h.safetensors" && "$hours" == 2 ]]; then
  # Main's 2-hour checkpoint was lost with its run folder: train main again to the same step
  # (the same seed and data give the same run, bit for bit), so the ablations' comparison and
  # eval rows have the checkpoint they are measured against.
  budget=(--stop-at-step "$(cat "$step_file")")
fi
console="$runs/$arm.console.log"
if [[ ! -f "$run/options.json" ]]; then
  # Render what the data split lacks with one worker per core (shards already there are kept).
  for w in 0 1; do
    "$gcray" train "${settings[@]}" --prepare-only --prepare-worker "$w/2" >>"$console" 2>&1 &
  done
  wait
fi
if [[ -f "$run/options.json" ]]; then
  "$gcray" train --resume "$run" "${budget[@]}" 2>&1 | tee -a "$console"
else
  "$gcray" train "${settings[@]}" "${extra[@]}" --run "$run" "${budget[@]}" 2>&1 |
    tee -a "$console"
fi
# Budget reached or schedule finished (not a SIGTERM): keep this point. A run stopped before
# its budget exits 3, so that a chain of runs stops with it:
#   nohup bash -c 'scripts/long-run.sh main 8 && scripts/long-run.sh nosdf 2 &&
#                  scripts/long-run.sh nosurf 2' >> /var/tmp/gcray-runs/long/chain.log 2>&1 &
if tail -3 "$console" | grep -q "time budget reached\|step budget reached\|finished at step"; then
  last=$(ls "$run/checkpoints" | grep '^step_' | sort | tail -1)
  cp "$run/checkpoints/$last" "$run/at-${hours}h.safetensors"
  step="${last#step_}"
  step="${step%.safetensors}"
  echo "$((10#$step))" >"$run/at-${hours}h.step"
  echo "long-run: kept $run/at-${hours}h.safetensors"
else
  echo "long-run: $arm stopped before its ${hours} h budget (resume with the same command)"
  exit 3
fi
