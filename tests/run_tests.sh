#!/usr/bin/env bash
# Runs every suite of `make test` and ends with one line "N passed, N failed" over all of
# them (CI reads that line; it does not read Unity's own summary).
#   1. Unity binaries: build/tests/<variant>/test_* (variants: host, float, asan, firmware)
#   2. checks: tests/checks/*.sh, one result each (exit 0 = pass)
#   3. pytest: tests/py
# Exit status is non-zero if anything failed or if a suite could not run at all.
set -u
cd "$(dirname "$0")/.."
passed=0
failed=0
broken=()
log_dir=build/test-logs
mkdir -p "$log_dir"

for bin in build/tests/*/test_*; do
    [ -x "$bin" ] || continue
    variant=$(basename "$(dirname "$bin")")
    name="$variant/$(basename "$bin")"
    log="$log_dir/${variant}_$(basename "$bin").log"
    "$bin" >"$log" 2>&1
    rc=$?
    # Unity's closing line: "N Tests N Failures N Ignored"
    summary=$(grep -E '^[0-9]+ Tests [0-9]+ Failures [0-9]+ Ignored' "$log" | tail -n 1)
    if [ -z "$summary" ]; then
        echo "FAIL  $name: no Unity summary (exit $rc), see $log"
        tail -n 20 "$log"
        failed=$((failed + 1))
        broken+=("$name")
        continue
    fi
    read -r tests _ failures _ ignored _ <<<"$summary"
    # an ignored test is neither passed nor counted as a pass
    passed=$((passed + tests - failures - ignored))
    failed=$((failed + failures))
    if [ "$failures" -ne 0 ] || [ "$rc" -ne 0 ]; then
        echo "FAIL  $name: $summary"
        grep -E ':FAIL' "$log" | head -n 20
        [ "$failures" -eq 0 ] && { failed=$((failed + 1)); broken+=("$name"); }
    else
        echo "ok    $name: $summary"
    fi
done

for check in tests/checks/*.sh; do
    [ -f "$check" ] || continue
    name="check/$(basename "$check" .sh)"
    log="$log_dir/check_$(basename "$check" .sh).log"
    if bash "$check" >"$log" 2>&1; then
        echo "ok    $name"
        passed=$((passed + 1))
    else
        echo "FAIL  $name, see $log"
        tail -n 20 "$log"
        failed=$((failed + 1))
    fi
done

py_log="$log_dir/pytest.log"
.venv/bin/python -m pytest tests/py -q -p no:cacheprovider 2>&1 | tee "$py_log" | tail -n 30
py_summary=$(grep -E '^(=+ )?[0-9]+ (passed|failed)|no tests ran' "$py_log" | tail -n 1)
py_passed=$(grep -oE '[0-9]+ passed' <<<"$py_summary" | grep -oE '[0-9]+' || echo 0)
py_failed=$(grep -oE '[0-9]+ failed' <<<"$py_summary" | grep -oE '[0-9]+' || echo 0)
py_errors=$(grep -oE '[0-9]+ errors?' <<<"$py_summary" | grep -oE '[0-9]+' || echo 0)
py_skipped=$(grep -oE '[0-9]+ skipped' <<<"$py_summary" | grep -oE '[0-9]+' || echo 0)
if [ -z "$py_summary" ] || [ "${py_passed:-0}" -eq 0 ]; then
    echo "FAIL  pytest: no test ran"
    failed=$((failed + 1))
fi
passed=$((passed + ${py_passed:-0}))
failed=$((failed + ${py_failed:-0} + ${py_errors:-0}))

echo
echo "${passed} passed, ${failed} failed, ${py_skipped:-0} skipped"
[ "$failed" -eq 0 ]
