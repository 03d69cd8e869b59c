#!/usr/bin/env bash
# The learnability study of issue 9 (docs/training.md): short runs from the same seed that differ
# in one thing each, every one trained for the same wall time and validated at its end on the
# same held-out scenes. Runs one arm per call, in the background-friendly way (no terminal
# needed); `scripts/study_table.py RUNS` prints the table.
#
#   scripts/training-study.sh ARM [HOURS]     ARM: base stem16 curric eps lr1e-3 notex wide
#   scripts/training-study.sh all [HOURS]     every arm in turn (skipping finished ones)
#
# Runs go to $GCRAY_RUNS (default /var/tmp/gcray-runs/study/ARM), data to $GCRAY_DATA (default
# /var/tmp/gcray-data; the untextured arm uses $GCRAY_DATA-notex).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/env.sh"
arm="${1:?usage: training-study.sh ARM|all [HOURS]}"
hours="${2:-0.5}"
if [[ "$arm" == all ]]; then
  for a in base stem16 curric eps lr1e-3 notex wide; do "$0" "$a" "$hours"; done
  exit 0
fi
runs="${GCRAY_RUNS:-/var/tmp/gcray-runs/study}"
data="${GCRAY_DATA:-/var/tmp/gcray-data}"
gcray="${GCRAY_BIN:-$root/build/examples/gcray}"
mkdir -p "$runs"
# An arm already run is skipped; one that was stopped (a session's end, SIGTERM) is resumed.
if [[ -f "$runs/$arm/options.json" ]]; then
  if grep -q '"type":"val"' "$runs/$arm/log.jsonl" 2>/dev/null; then
    echo "study: $arm is done ($runs/$arm)"; exit 0
  fi
  exec "$gcray" train --resume "$runs/$arm"
fi
config="$runs/$arm.toml"
cp "$root/configs/default.toml" "$config"
extra=()
# One change per arm; a config change edits the copy of configs/default.toml.
set_key() { sed -i "s|^$1 = [^#]*|$1 = $2 |" "$config"; }
case "$arm" in
  base) ;;
  eps) set_key prediction '"eps"' ;;
  wide) set_key width 96 ;;                 # every stage 96 wide (96 = 3 heads of 32)
  lr1e-3) extra+=(--lr 1e-3) ;;
  notex) extra+=(--no-textures); data="$data-notex" ;;
  stem16) set_key conv_stem 16 ;;
  curric) extra+=(--curriculum 3000:45) ;;  # views' spread 45 -> 180 degrees over 3000 steps
  *) echo "unknown arm $arm" >&2; exit 1 ;;
esac
sed -i "s|^name = .*|name = \"study-$arm\"|" "$config"
common=(--config "$config" --data "$data" --train-scenes 12000 --steps 100000 --warmup 500
        --validate-every 100000 "${extra[@]}")
# Data the arm lacks (notex's untextured renders) is rendered first, one worker per core, so
# the arm's clock starts with its data ready.
for w in 0 1; do
  "$gcray" train "${common[@]}" --prepare-only --prepare-worker "$w/2" >>"$runs/$arm.prepare.log" 2>&1 &
done
wait
exec "$gcray" train "${common[@]}" --run "$runs/$arm" --hours "$hours"
