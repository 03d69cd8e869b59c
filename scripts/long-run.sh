#!/usr/bin/env bash
# The long run of issue 9 and its two ablations at equal budget (docs/training.md), resumable:
#
#   scripts/long-run.sh main 2      the default settings for 2 hours of training time
#   scripts/long-run.sh main 8      ... continued (same run, exactly) up to 8 hours
#   scripts/long-run.sh nosdf 2     --no-sdf-condition, same seed and data, 2 hours
#   scripts/long-run.sh nosurf 2    --no-surface-loss, same seed and data, 2 hours
#
# A run stopped by SIGTERM (a session's end) is resumed by the same command. When a run reaches
# its budget, its last checkpoint is also copied to RUN/at-<H>h.safetensors, so the 2-hour point
# the ablations are compared with survives the main run's later checkpoints. Runs go to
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
console="$runs/$arm.console.log"
if [[ ! -f "$run/options.json" ]]; then
  # Render what the data split lacks with one worker per core (shards already there are kept).
  for w in 0 1; do
    "$gcray" train "${settings[@]}" --prepare-only --prepare-worker "$w/2" >>"$console" 2>&1 &
  done
  wait
fi
if [[ -f "$run/options.json" ]]; then
  "$gcray" train --resume "$run" --hours "$hours" 2>&1 | tee -a "$console"
else
  "$gcray" train "${settings[@]}" "${extra[@]}" --run "$run" --hours "$hours" 2>&1 |
    tee -a "$console"
fi
# Budget reached or schedule finished (not a SIGTERM): keep this point. A run stopped before
# its budget exits 3, so that a chain of runs stops with it:
#   nohup bash -c 'scripts/long-run.sh main 8 && scripts/long-run.sh nosdf 2 &&
#                  scripts/long-run.sh nosurf 2' >> /var/tmp/gcray-runs/long/chain.log 2>&1 &
if tail -3 "$console" | grep -q "time budget reached\|finished at step"; then
  last=$(ls "$run/checkpoints" | grep '^step_' | sort | tail -1)
  cp "$run/checkpoints/$last" "$run/at-${hours}h.safetensors"
  echo "long-run: kept $run/at-${hours}h.safetensors"
else
  echo "long-run: $arm stopped before its ${hours} h budget (resume with the same command)"
  exit 3
fi
