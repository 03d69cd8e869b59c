#!/usr/bin/env bash
# Checks the gcray tool's exit codes and messages: 0 ok, 1 usage, 3 device error.
# Usage: exit_codes.sh <path-to-gcray>
set -u
gcray="$1"
fail=0
source "$(dirname "${BASH_SOURCE[0]}")/expect.sh"
expect 1 "usage: gcray" 
expect 0 "commands:" --help
expect 1 "unknown command 'frobnicate'" frobnicate
expect 1 "unknown option --bogus" devices --bogus
expect 0 "usage: gcray devices" devices --help
expect 0 "usage: gcray selfcheck" selfcheck --help
expect 0 "\[0\]" devices
expect 0 "\"index\": 0" devices --json
expect 0 "\"passed\": 1" selfcheck --json --only elementwise
expect 1 "no self-check matches" selfcheck --only zzz
expect 3 "no OpenCL device matches selector 'no-such-device'" selfcheck --device no-such-device
expect 1 "needs a value" selfcheck --device
GCRAY_DEVICE=nothing-like-this expect 3 "nothing-like-this" selfcheck
exit $fail
