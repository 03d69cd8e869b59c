#!/usr/bin/env bash
# Installs the built gcray into a temporary prefix and builds examples/consumer against it with
# find_package(gcray), then runs it: the installed headers and CMake package must be usable.
# Usage: find_package.sh <build-dir> <source-dir>
set -euo pipefail
build="$1" src="$2"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cmake --install "$build" --prefix "$tmp/prefix" >/dev/null
cmake -S "$src/examples/consumer" -B "$tmp/consumer" -DCMAKE_PREFIX_PATH="$tmp/prefix" >/dev/null
cmake --build "$tmp/consumer" >/dev/null
"$tmp/consumer/consumer"
