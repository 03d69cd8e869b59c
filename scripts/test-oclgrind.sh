#!/usr/bin/env bash
# Runs the runtime and kernel tests on oclgrind, an OpenCL simulator that reports itself as a GPU
# and checks every access: out-of-bounds reads and writes, data races in local and global memory,
# barrier divergence, and (with --check-api) failing API calls. It is the strict second device for
# code paths no machine here runs natively; too slow for CI, so run it by hand after kernel work.
#
# Builds the kernels-only tree into build-oclgrind/ ($GCRAY_OCLGRIND_BUILD_DIR), runs each
# runtime_test_* and ops_test_* binary under oclgrind with a gtest filter that keeps the shapes small
# enough to simulate (the PoCL suite still runs them all), and prints per binary: pass/fail, the
# diagnostics oclgrind reported, and the wall time. Exits non-zero when a test fails or oclgrind
# reports anything other than the API errors two tests provoke on purpose.
#
#   scripts/test-oclgrind.sh [binary-name-substring...]   e.g. scripts/test-oclgrind.sh softmax
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${GCRAY_OCLGRIND_BUILD_DIR:-$root/build-oclgrind}"
logs="$build/oclgrind-logs"

command -v oclgrind >/dev/null || {
  echo "test-oclgrind: oclgrind not found; run scripts/install-deps.sh --kernels-only" >&2
  exit 1
}

# The gtest filter per binary under the simulator (binaries not named run every test). What is left
# out is a larger shape or a repetition of a path the kept tests run at small shapes; the simulator
# costs ~1000x a CPU device, so the full set takes hours. Note that oclgrind is a GPU, so every
# "DeviceDefaults" test here runs the GPU tunables (one row per work-item, local-memory tiles).
declare -A filter=(
  # Not the 301x333x310 products (~45 s each) nor the 133x97x211 repeat; 1..257-sized remain.
  [ops_test_gemm]='*:-*301x333x310*:Gemm.RepeatIsBitIdentical'
  # Not the full row-shape sweep (257 rows x 768 columns and longer); the finite-difference,
  # repeat, large-offset and aliasing tests still run every tunable set on small rows.
  [ops_test_layernorm]='*:-*ForwardAndBackwardMatchHostReference*'
  [ops_test_softmax]='*:-*ForwardAndBackwardMatchHostReference*'
  # Not the one-item-per-group tunable set over ~10^5 elements, nor the repeats.
  [ops_test_reduce]='*:-*/ScalarTiny:*RepeatedRunsAreBitIdentical*'
  # Not finite differences (a backward per element) nor shapes with 65+ keys and queries; the
  # LocalTiles cases are the GPU defaults, which every case runs on this device anyway.
  [ops_test_attention]='*:-AttentionFiniteDifferences.*:LocalTiles/*:*Tk130*:*Tq130_Tk65*:*_T65_*:*_T130_*'
  # Only the shapes with 1 to 333 points, and the argument checks.
  [ops_test_triplane]='Triplane.ForwardChannel*:Triplane.BackwardAccumulates*:Triplane.Empty*:Triplane.Reject*:*_P1_*:*_P17_*'
  [ops_test_sdf]='SdfHostReference.*:SdfRobustness.*:SdfErrors.*:SdfLayout.*:*/P1_*:*/P13_*:*/P257_*'
)

# API errors these tests provoke on purpose (binary:test); anywhere else an API error fails.
expected_api_errors=" runtime_test_errors:Errors.ClErrorNamesCodeCallAndLocation \
runtime_test_programs:Programs.BuildFailureThrowsWithBuildLog "

cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DGCRAY_KERNELS_ONLY=ON \
  -DGCRAY_WERROR=ON >/dev/null
cmake --build "$build" -j "${GCRAY_JOBS:-2}"
mkdir -p "$logs"

binaries=()
for exe in "$build"/tests/runtime_test_* "$build"/tests/ops_test_*; do
  [[ -f "$exe" && -x "$exe" ]] || continue
  name="$(basename "$exe")"
  if [[ $# -gt 0 ]]; then
    keep=0
    for want in "$@"; do [[ "$name" == *"$want"* ]] && keep=1; done
    [[ $keep -eq 1 ]] || continue
  fi
  binaries+=("$exe")
done
[[ ${#binaries[@]} -gt 0 ]] || { echo "test-oclgrind: no test binaries matched" >&2; exit 1; }

# Counts oclgrind's diagnostics in a log: every report starts at column 0 with one of these
# phrases (gtest's own lines start with '['). An API error inside a test named in
# expected_api_errors is counted apart.
count_diagnostics() { # <binary name> <log>
  awk -v bin="$1" -v expected="$expected_api_errors" '
    /^\[ RUN      \] / { test = $4 }
    /^(Invalid |Read-write data race|Write-write data race|Work-group divergence|Work-item divergence|Unaligned address|Uninitialized value|OCLGRIND FATAL ERROR|Work-item finished without waiting)/ {
      errors++; if (!(test in first)) first[test] = $0; next
    }
    /^Oclgrind - OpenCL runtime error detected/ {
      if (index(expected, " " bin ":" test " ") > 0) { allowed++ } else { errors++; first[test] = $0 }
    }
    END {
      printf "%d %d\n", errors + 0, allowed + 0
      for (t in first) printf "    in %s: %s\n", (t == "" ? "(outside a test)" : t), first[t]
    }' "$2"
}

export OCLGRIND_NUM_THREADS="${OCLGRIND_NUM_THREADS:-2}"
# gcray's on-disk program cache is on for this device; a fresh one per run keeps runs independent
# (and out of ~/.cache) while still exercising the binary write path.
export GCRAY_CACHE_DIR="$build/oclgrind-program-cache"
rm -rf "$GCRAY_CACHE_DIR"
failed=0
start_all=$SECONDS
printf "%-28s %-6s %7s %7s %8s\n" binary result tests errors wall
for exe in "${binaries[@]}"; do
  name="$(basename "$exe")"
  log="$logs/$name.log"
  t0=$(date +%s.%N)
  rc=0
  oclgrind --data-races --check-api "$exe" --gtest_filter="${filter[$name]:-*}" >"$log" 2>&1 || rc=$?
  t1=$(date +%s.%N)
  report="$(count_diagnostics "$name" "$log")"
  read -r errors allowed <<<"$(head -n1 <<<"$report")"
  ran=$(grep -c '^\[ RUN      \]' "$log" || true)
  passed=$(grep -c '^\[       OK \]' "$log" || true)
  result=pass
  if [[ $rc -ne 0 || $errors -ne 0 || $passed -ne $ran || $ran -eq 0 ]]; then
    result=FAIL
    failed=1
  fi
  note=""
  [[ $allowed -gt 0 ]] && note="  ($allowed expected API error(s))"
  [[ $rc -ne 0 ]] && note="$note  exit status $rc"
  printf "%-28s %-6s %3d/%-3d %7d %7.1fs%s\n" "$name" "$result" "$passed" "$ran" "$errors" \
    "$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')" "$note"
  if [[ $result == FAIL ]]; then
    tail -n +2 <<<"$report"
    grep -E '^\[  FAILED  \] [^ ]+ \(' "$log" | sed 's/^/    /' || true
    echo "    log: $log"
  fi
done
printf "total %ds for %d binaries; logs in %s\n" $((SECONDS - start_all)) ${#binaries[@]} "$logs"
exit $failed
