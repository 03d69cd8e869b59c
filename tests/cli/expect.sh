# Sourced by the CLI test scripts: expect <code> <pattern> <args...> runs "$gcray" with the
# arguments and records a failure (fail=1) unless it exits with <code> and its output (stdout and
# stderr) contains <pattern>. The caller sets gcray and fail=0 first and exits with $fail.
expect() {
    local code="$1" pattern="$2"
    shift 2
    local out rc
    out=$("$gcray" "$@" 2>&1)
    rc=$?
    if [[ $rc -ne $code ]]; then
        echo "FAIL: gcray $* exited $rc, expected $code; output: $out"
        fail=1
    elif ! grep -q -- "$pattern" <<<"$out"; then
        echo "FAIL: gcray $* output lacks '$pattern': $out"
        fail=1
    else
        echo "ok: gcray $* -> $rc"
    fi
}
