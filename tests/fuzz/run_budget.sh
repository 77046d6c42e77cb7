#!/usr/bin/env bash
# run_budget.sh FUZZER SECONDS RUNS JOBS CORPUS SEEDS -- [libFuzzer flags...]
#
# Runs a libFuzzer binary for SECONDS, or (RUNS non-empty) for RUNS executions in total, over
# JOBS parallel processes sharing CORPUS (new units) and SEEDS (read only), and ends with one
# line "FUZZER: N executions in S s (R exec/s), J jobs, no crash". Exit status non-zero if any
# job found a crash (its log and the crash file are named).
set -euo pipefail
fuzzer=$1 seconds=$2 runs=$3 jobs=$4 corpus=$5 seeds=$6
shift 6
[ "${1:-}" = "--" ] && shift
mkdir -p "$corpus"
logs=$(mktemp -d "${TMPDIR:-/tmp}/fuzzlogs.XXXXXX")
trap 'rm -rf "$logs"' EXIT
budget=(-max_total_time="$seconds")
if [ -n "$runs" ]; then
    budget=(-runs=$(( (runs + jobs - 1) / jobs )))
fi
t0=$(date +%s.%N)
pids=()
for ((j = 0; j < jobs; j++)); do
    "$fuzzer" "${budget[@]}" -print_final_stats=1 -artifact_prefix="build/fuzz/" "$@" \
        "$corpus" "$seeds" >"$logs/job$j.log" 2>&1 &
    pids+=($!)
done
rc=0
for ((j = 0; j < jobs; j++)); do
    if ! wait "${pids[$j]}"; then
        rc=1
        echo "$(basename "$fuzzer"): job $j failed:" >&2
        grep -E "ERROR|SUMMARY|Test unit written" "$logs/job$j.log" >&2 || tail -n 20 "$logs/job$j.log" >&2
    fi
done
t1=$(date +%s.%N)
total=$(cat "$logs"/job*.log | awk '/stat::number_of_executed_units/ {s += $NF} END {print s + 0}')
awk -v n="$total" -v a="$t0" -v b="$t1" -v j="$jobs" -v f="$(basename "$fuzzer")" -v rc="$rc" \
    'BEGIN { s = b - a; printf "%s: %d executions in %.0f s (%.0f exec/s), %d job%s, %s\n",
             f, n, s, n / s, j, j == 1 ? "" : "s", rc ? "CRASH" : "no crash" }'
exit "$rc"
