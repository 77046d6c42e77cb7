#!/usr/bin/env bash
# e2e_scenario.sh: the end-to-end CAN run. Runs INSIDE tests/vm/vcan_run.sh (real vcan0).
#
#   1. scara-stream uploads a 2 x 15000-sample table to two scara-drive processes and plays
#      it; candump -L logs the whole bus (decoded later with the DBC).
#   2. the python-can streamer (tools/can/stream.py) drives a C drive (interop), while the
#      python logger writes .asc and .blf.
#   3. the C streamer is run again with --clear-faults against a drive left in FAULT by a
#      host killed mid-run (S3 on a real socket).
# Results go to $VCAN_OUT (or build/can-e2e); tests/py/test_can_e2e.py checks them.
# Usage: e2e_scenario.sh [--bench]   (--bench: step 1 only)
set -u
cd "$(dirname "$0")/../.."
OUT=${VCAN_OUT:-build/can-e2e}
mkdir -p "$OUT"
PY=.venv/bin/python
IF=vcan0
# The VM is emulated (TCG): processes can stall for tens of milliseconds, so the sim-drives
# get generous tick slack and heartbeat timeouts here; the real-time limits are tested
# deterministically in tests/firmware/test_fw_faults.c.
SLACK=${E2E_TICK_SLACK_US:-1000000}
HBMS=${E2E_HB_TIMEOUT_MS:-1000}
bench=0
[ "${1:-}" = "--bench" ] && bench=1
echo "mode=${VCAN_MODE:-?} kernel=$(uname -r)" >"$OUT/env.txt"

$PY tests/can/make_table.py "$OUT/table.vtab" --joints 2 --samples 15000
$PY tests/can/make_table.py "$OUT/small.vtab" --joints 1 --samples 2000

candump -L -r 16777216 "$IF" >"$OUT/run.log" 2>"$OUT/candump.err" &
dump=$!
sleep 0.3
drive() { # node log extra...
    local n=$1 log=$2
    shift 2
    build/bin/scara-drive --node "$n" --if "$IF" --log "$log" --tick-slack-us "$SLACK" \
        --hb-timeout-ms "$HBMS" --quiet "$@" &
}

# ---- 1: C streamer, two C drives -----------------------------------------------------------
drive 1 "$OUT/drive1.log" --exit-on-done
d1=$!
drive 2 "$OUT/drive2.log" --exit-on-done
d2=$!
sleep 0.3
build/bin/scara-stream "$OUT/table.vtab" --if "$IF" --nodes 1,2 --report "$OUT/stream.json" \
    --hb-timeout-ms 1500 --max-skew 1000 2>"$OUT/stream.err"
echo $? >"$OUT/stream.rc"
wait $d1; echo $? >"$OUT/drive1.rc"
wait $d2; echo $? >"$OUT/drive2.rc"

if [ "$bench" = 0 ]; then
    # ---- 2: python-can streamer -> C drive, python logger in .asc and .blf -----------------
    $PY tools/can/logger.py --if "$IF" -o "$OUT/py.asc" -o "$OUT/py.blf" --duration 8 \
        2>"$OUT/logger.err" &
    lg=$!
    sleep 0.5
    drive 1 "$OUT/drive_py.log" --exit-on-done
    d1=$!
    sleep 0.3
    $PY tools/can/stream.py "$OUT/small.vtab" --if "$IF" --nodes 1 --report "$OUT/pystream.json" \
        2>"$OUT/pystream.err"
    echo $? >"$OUT/pystream.rc"
    wait $d1; echo $? >"$OUT/drive_py.rc"
    wait $lg; echo $? >"$OUT/logger.rc"

    # ---- 3: host killed mid-run, drive goes safe; a new host clears and runs ---------------
    drive 1 "$OUT/drive_kill.log"
    d1=$!
    sleep 0.3
    build/bin/scara-stream "$OUT/table.vtab" --if "$IF" --nodes 1 --quiet 2>"$OUT/kill1.err" &
    s=$!
    sleep 4 # upload (< 2 s even under emulation), then a few seconds into the 15 s run
    kill -KILL $s 2>/dev/null
    wait $s 2>/dev/null
    sleep 1.5 # > the drive's heartbeat timeout
    build/bin/scara-stream "$OUT/small.vtab" --if "$IF" --nodes 1 --clear-faults \
        --report "$OUT/kill2.json" 2>"$OUT/kill2.err"
    echo $? >"$OUT/kill2.rc"
    sleep 0.3
    kill -TERM $d1; wait $d1
fi
sleep 0.3
kill -INT $dump 2>/dev/null
wait $dump 2>/dev/null
echo done >"$OUT/finished"
exit 0
