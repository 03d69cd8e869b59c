#!/usr/bin/env bash
# One PyTorch comparison case: reference_dump writes a checkpoint, a batch and gcray's results for
# a config; check_model.py recomputes them with the independent PyTorch reference in float64 and
# compares every tensor. Exit 77 (CTest skip) where Debian's python3-torch is missing.
#   run_check.sh REFERENCE_DUMP CONFIG OUT_DIR [reference_dump options...]
set -euo pipefail
dump="$1"; config="$2"; out="$3"; shift 3
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# Debian's interpreter: the one python3-torch installs into (a pyenv python may come first on PATH).
python="${GCRAY_PYTHON:-/usr/bin/python3}"
if ! "$python" -c 'import torch, numpy' 2>/dev/null; then
  echo "run_check: skipped: $python cannot import torch and numpy (apt-get install python3-torch)"
  exit 77
fi
rm -rf "$out"
"$dump" --config "$config" --out "$out" "$@"
"$python" "$here/check_model.py" --weights "$out/weights.safetensors" --batch "$out/batch.safetensors" \
  --gcray "$out/gcray.safetensors" --tol 1e-4 --threads 2 --report "$out/report.json"
