#!/usr/bin/env bash
# e2e_scenario.sh: the end-to-end CAN run. Runs INSIDE tests/vm/vcan_run.sh (real vcan0).
#
#   1. scara-stream uploads a 2 x 15000-sample table to two scara-drive processes and plays
#      it; candump -L logs the whole bus (decoded later with the DBC).
#   2. the python-can streamer (tools/can/stream.py) drives a C drive (interop), while the
#      python logger writes .asc and .blf.
#   3. the C streamer is run again with --clear-faults against a drive left in FAULT by a
#      host killed mid-run (S3 on a real socket).
#   4. a version-2 table (scara-plan, thesis_spiral) uploads to two drives and plays in closed
#      loop, each drive's encoder reading a simulated joint (scara-drive --plant, in the
#      drive's tick time); the drives log the joint position every tick ('P' lines).
# Results go to $VCAN_OUT (or build/can-e2e); tests/py/test_can_e2e.py checks them.
# Usage: e2e_scenario.sh [--bench|--v2]   (--bench: step 1 only; --v2: step 4 only)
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
v2only=0
[ "${1:-}" = "--bench" ] && bench=1
[ "${1:-}" = "--v2" ] && v2only=1
echo "mode=${VCAN_MODE:-?} kernel=$(uname -r)" >"$OUT/env.txt"

$PY tests/can/make_table.py "$OUT/table.vtab" --joints 2 --samples 15000
$PY tests/can/make_table.py "$OUT/small.vtab" --joints 1 --samples 2000
# the closed-loop table, planned on the host before anything runs on the bus
build/bin/scara-plan tools/tasks/thesis_spiral.json -o "$OUT/v2plan" --quiet >"$OUT/v2plan.out" 2>&1
PLANT1=$($PY tests/can/plant_args.py tools/tasks/thesis_spiral.json "$OUT/v2plan/plan.json" 1)
PLANT2=$($PY tests/can/plant_args.py tools/tasks/thesis_spiral.json "$OUT/v2plan/plan.json" 2)

candump -L -r 16777216 "$IF" >"$OUT/run.log" 2>"$OUT/candump.err" &
dump=$!
sleep 0.3
drive() { # node log extra...
    local n=$1 log=$2
    shift 2
    build/bin/scara-drive --node "$n" --if "$IF" --log "$log" --tick-slack-us "$SLACK" \
        --hb-timeout-ms "$HBMS" --quiet "$@" &
}

closed_loop() {
    # ---- 4: a version-2 table in closed loop against simulated joints ----------------------
    drive 1 "$OUT/drive_v2_1.log" --exit-on-done --plant "$PLANT1"
    local v1=$!
    drive 2 "$OUT/drive_v2_2.log" --exit-on-done --plant "$PLANT2"
    local v2=$!
    sleep 0.3
    build/bin/scara-stream "$OUT/v2plan/table.vtab" --if "$IF" --nodes 1,2 --report "$OUT/stream_v2.json" \
        --hb-timeout-ms 1500 --max-skew 1000 2>"$OUT/stream_v2.err"
    echo $? >"$OUT/stream_v2.rc"
    wait $v1; echo $? >"$OUT/drive_v2_1.rc"
    wait $v2; echo $? >"$OUT/drive_v2_2.rc"
}

if [ "$v2only" = 1 ]; then
    closed_loop
    sleep 0.3
    kill -INT $dump 2>/dev/null
    wait $dump 2>/dev/null
    echo done >"$OUT/finished"
    exit 0
fi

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

    closed_loop
fi
sleep 0.3
kill -INT $dump 2>/dev/null
wait $dump 2>/dev/null
echo done >"$OUT/finished"
exit 0
