#!/usr/bin/env bash
# Runs every suite of `make test`, one progress line per suite as it finishes, a summary per
# variant, and ends with exactly one line "N passed, N failed, N skipped" over all of them
# (CI reads that line; it does not read Unity's own summary).
#
#   1. Unity suites: exactly the binaries the Makefile builds from tests/unit/test_*.c and
#      tests/firmware/test_fw_*.c (`make print-test-bins`; never whatever lies in build/tests),
#      per variant: host (double), float (the MCU's precision), asan (ASan + UBSan), firmware
#   2. checks: tests/checks/*.sh, one result each (exit 0 = pass)
#   3. pytest: tests/py, streamed live (also kept in build/test-logs/pytest.log)
#
# Every suite runs under a timeout (SUITE_TIMEOUT for Unity suites and checks, PYTEST_TIMEOUT
# for the pytest run); a suite that times out, crashes or prints no summary is one failure.
# Unity's ignored tests and pytest's skipped tests are counted as skipped, never as passed.
# Exit status is non-zero if anything failed.
set -u
cd "$(dirname "$0")/.."
SUITE_TIMEOUT=${SUITE_TIMEOUT:-300}
PYTEST_TIMEOUT=${PYTEST_TIMEOUT:-1500}
log_dir=build/test-logs
mkdir -p "$log_dir"

passed=0 failed=0 skipped=0
declare -A v_pass v_fail v_skip v_suites
variants=()
failures=()
ignored_names=()

tally() { # variant passed failed skipped
    local v=$1
    if [ -z "${v_suites[$v]+x}" ]; then
        variants+=("$v")
        v_pass[$v]=0 v_fail[$v]=0 v_skip[$v]=0 v_suites[$v]=0
    fi
    v_suites[$v]=$((v_suites[$v] + 1))
    v_pass[$v]=$((v_pass[$v] + $2))
    v_fail[$v]=$((v_fail[$v] + $3))
    v_skip[$v]=$((v_skip[$v] + $4))
    passed=$((passed + $2))
    failed=$((failed + $3))
    skipped=$((skipped + $4))
}

seconds_since() { echo $(( $(date +%s%N) / 1000000 - $1 )) | awk '{printf "%.1f s", $1 / 1000}'; }
now_ms() { echo $(( $(date +%s%N) / 1000000 )); }

# ---- 1. Unity ------------------------------------------------------------------------------
bins=$(make --no-print-directory -s print-test-bins) || { echo "FAIL  make print-test-bins"; exit 1; }
n_bins=$(wc -w <<<"$bins")
echo "== Unity: $n_bins suites (host, float, asan, firmware), ${SUITE_TIMEOUT} s each"
for bin in $bins; do
    variant=$(basename "$(dirname "$bin")")
    name="$variant/$(basename "$bin")"
    log="$log_dir/${variant}_$(basename "$bin").log"
    if [ ! -x "$bin" ]; then
        echo "FAIL  $name: not built (the Makefile lists it: run make unit-tests)"
        tally "$variant" 0 1 0
        failures+=("$name (not built)")
        continue
    fi
    t0=$(now_ms)
    timeout --kill-after=10 "$SUITE_TIMEOUT" "$bin" >"$log" 2>&1
    rc=$?
    took=$(seconds_since "$t0")
    # Unity's closing line: "N Tests N Failures N Ignored"
    summary=$(grep -E '^[0-9]+ Tests [0-9]+ Failures [0-9]+ Ignored' "$log" | tail -n 1)
    if [ -z "$summary" ]; then
        why="no Unity summary (exit $rc)"
        [ "$rc" -eq 124 ] && why="timed out after ${SUITE_TIMEOUT} s"
        echo "FAIL  $name: $why, see $log"
        tail -n 20 "$log"
        tally "$variant" 0 1 0
        failures+=("$name ($why)")
        continue
    fi
    read -r tests _ fails _ ignored _ <<<"$summary"
    while IFS= read -r line; do ignored_names+=("$name: $line"); done < <(grep -E ':IGNORE' "$log" | sed 's/^[^:]*:[0-9]*://')
    ok=$((tests - fails - ignored))
    if [ "$fails" -ne 0 ] || [ "$rc" -ne 0 ]; then
        echo "FAIL  $name: $tests tests, $fails failed, $ignored ignored (exit $rc, $took), see $log"
        grep -E ':FAIL' "$log" | head -n 20
        # a non-zero exit without a failed test (a sanitizer report after the summary) is one failure
        [ "$fails" -eq 0 ] && fails=1
        failures+=("$name")
    else
        echo "ok    $name: $tests tests, $ignored ignored ($took)"
    fi
    tally "$variant" "$ok" "$fails" "$ignored"
done

# ---- 2. checks -----------------------------------------------------------------------------
echo "== checks: tests/checks/*.sh, ${SUITE_TIMEOUT} s each"
for check in tests/checks/*.sh; do
    [ -f "$check" ] || continue
    name="check/$(basename "$check" .sh)"
    log="$log_dir/check_$(basename "$check" .sh).log"
    t0=$(now_ms)
    timeout --kill-after=10 "$SUITE_TIMEOUT" bash "$check" >"$log" 2>&1
    rc=$?
    took=$(seconds_since "$t0")
    if [ "$rc" -eq 0 ]; then
        echo "ok    $name ($took)"
        tally checks 1 0 0
    else
        why="exit $rc"
        [ "$rc" -eq 124 ] && why="timed out after ${SUITE_TIMEOUT} s"
        echo "FAIL  $name: $why ($took), see $log"
        tail -n 20 "$log"
        tally checks 0 1 0
        failures+=("$name")
    fi
done

# ---- 3. pytest (live) ----------------------------------------------------------------------
py_log="$log_dir/pytest.log"
echo "== pytest: tests/py (${PYTEST_TIMEOUT} s in all)"
t0=$(now_ms)
timeout --kill-after=10 "$PYTEST_TIMEOUT" .venv/bin/python -m pytest tests/py -p no:cacheprovider \
    -o console_output_style=count -rfEs --durations=8 2>&1 | tee "$py_log"
py_rc=${PIPESTATUS[0]}
py_summary=$(grep -E '^=+ .*[0-9]+ (passed|failed|skipped|errors?)|no tests ran' "$py_log" | tail -n 1)
count() { grep -oE "[0-9]+ $1" <<<"$py_summary" | grep -oE '[0-9]+' | head -n 1; }
py_passed=$(count passed); py_failed=$(count failed); py_errors=$(count 'errors?'); py_skipped=$(count skipped)
py_passed=${py_passed:-0} py_failed=${py_failed:-0} py_errors=${py_errors:-0} py_skipped=${py_skipped:-0}
py_bad=$((py_failed + py_errors))
if [ "$py_rc" -eq 124 ]; then
    echo "FAIL  pytest: timed out after ${PYTEST_TIMEOUT} s ($(seconds_since "$t0"))"
    py_bad=$((py_bad + 1))
    failures+=("pytest (timed out)")
elif [ -z "$py_summary" ] || [ "$py_passed" -eq 0 ]; then
    echo "FAIL  pytest: no test ran (exit $py_rc)"
    py_bad=$((py_bad + 1))
    failures+=("pytest (no test ran)")
elif [ "$py_rc" -ne 0 ] && [ "$py_bad" -eq 0 ]; then
    echo "FAIL  pytest: exit $py_rc with no failed test"
    py_bad=1
    failures+=("pytest (exit $py_rc)")
elif [ "$py_bad" -ne 0 ]; then
    failures+=("pytest: $py_failed failed, $py_errors errors")
fi
tally pytest "$py_passed" "$py_bad" "$py_skipped"

# ---- summary -------------------------------------------------------------------------------
echo
echo "== summary"
for v in "${variants[@]}"; do
    printf '  %-9s %3d suite%s  %5d passed  %3d failed  %3d skipped\n' "$v" "${v_suites[$v]}" \
        "$([ "${v_suites[$v]}" -eq 1 ] && echo ' ' || echo s)" "${v_pass[$v]}" "${v_fail[$v]}" "${v_skip[$v]}"
done
for n in "${ignored_names[@]+"${ignored_names[@]}"}"; do echo "  ignored: $n"; done
for f in "${failures[@]+"${failures[@]}"}"; do echo "  FAILED: $f"; done
echo "${passed} passed, ${failed} failed, ${skipped} skipped"
[ "$failed" -eq 0 ]
