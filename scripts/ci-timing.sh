#!/usr/bin/env bash
# Where CI's time goes: runs the steps of .ci/run (scripts/test.sh) on a clean clone of HEAD
# with cold caches (no ccache, fresh PoCL and program caches) and prints the seconds of each
# phase, the slowest compiles and the slowest tests. CI must stay under 15 minutes; run this on
# an otherwise idle machine, since every figure is wall time.
#
#   scripts/ci-timing.sh [CLONE_DIR]      (default /var/tmp/gcray-ci-timing; replaced)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
clone="${1:-/var/tmp/gcray-ci-timing}"
rm -rf "$clone"
git clone -q "$root" "$clone"
cd "$clone"
# The clone's own caches, as on a fresh CI machine.
unset POCL_CACHE_DIR GCRAY_CACHE_DIR GCRAY_BUILD_DIR
export CCACHE_DISABLE=1
# A compiler launcher that logs each compile's wall time and output file.
cat >"$clone/.time-compile" <<'EOF'
#!/usr/bin/env bash
start=$(date +%s.%N)
"$@"
rc=$?
out=""
prev=""
for a in "$@"; do [[ "$prev" == -o ]] && out="$a"; prev="$a"; done
echo "$(awk "BEGIN {print $(date +%s.%N) - $start}") ${out#*/build/}" >>"$(dirname "$0")/compile-times.txt"
exit $rc
EOF
chmod +x "$clone/.time-compile"
phase() { # phase NAME COMMAND...: runs it, records its seconds
  local t0 t1
  t0=$(date +%s.%N)
  "${@:2}"
  t1=$(date +%s.%N)
  printf '%-8s %7.1f s\n' "$1" "$(awk "BEGIN {print $t1 - $t0}")" >>"$clone/phases.txt"
}
: >"$clone/phases.txt"
phase install ./scripts/install-deps.sh
phase build ./scripts/build.sh -DCMAKE_CXX_COMPILER_LAUNCHER="$clone/.time-compile" \
  -DCMAKE_C_COMPILER_LAUNCHER="$clone/.time-compile"
source scripts/env.sh
# What scripts/test.sh sets before its ctest (docs/ci.md: no program binaries in the suite).
export GCRAY_PROGRAM_CACHE="${GCRAY_PROGRAM_CACHE:-locks}"
phase test bash -c "cd build && ctest -j $((4 * $(nproc))) --output-on-failure >../ctest.log || echo \"== some tests FAILED (ctest.log)\""
echo "== $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
cat phases.txt
echo "== compiles: $(wc -l <compile-times.txt), $(awk '{s += $1} END {printf "%.0f", s}' \
  compile-times.txt) s in all; the slowest:"
sort -rn compile-times.txt | head -15
echo "== tests: $(grep -c 'Test *#' ctest.log) run; the slowest:"
sort -k3 -rn build/Testing/Temporary/CTestCostData.txt | head -15
tail -3 ctest.log
