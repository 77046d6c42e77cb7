#!/usr/bin/env bash
# e2e_scenario.sh: the end-to-end CAN run. Runs INSIDE tools/vcan/vcan_run.sh (real vcan0).
#
#   1. scara-stream uploads a 2 x 15000-sample table to two scara-drive processes and plays
#      it; candump -L logs the whole bus (decoded later with the DBC).
#   2. the python-can streamer (scara-can-stream) drives a C drive (interop), while python-can's
#      own logger records the bus as .asc (converted to .blf with python-can's logconvert);
#      then it plays the version-2 table of step 6 on a C drive in closed loop.
#   3. the host is killed mid-run while an impostor goes on with its heartbeats (issue 12
#      item 2): the drive faults anyway; then the C streamer runs again with --clear-faults.
#   4. a drive playing is sent SIGTERM: it applies 0 V before it exits (issue 12 item 6).
#   5. a logged run (--log-decimation 4, a simulated joint behind the drive: --plant) recorded with
#      `python -m can.logger` as a candump .log; its report goes to /dev/full, which must
#      fail loudly and stay a device (issue 12 item 8).
#   6. a version-2 table (scara-plan, thesis_spiral) uploads to two drives and plays in closed
#      loop, each drive's encoder reading a simulated joint (scara-drive --plant, in the
#      drive's tick time); the drives log the joint position every tick ('P' lines).
# Results go to $VCAN_OUT (or build/can-e2e); tests/py/test_can_e2e.py checks them.
# Usage: e2e_scenario.sh [--bench|--v2]   (--bench: step 1 only; --v2: step 6 only)
set -u
cd "$(dirname "$0")/../.."
OUT=${VCAN_OUT:-build/can-e2e}
mkdir -p "$OUT"
PY=.venv/bin/python
IF=vcan0
# The VM is emulated (TCG): processes can stall, for over a second when other VMs share the
# two cores, so the sim-drives get generous tick slack and heartbeat timeouts here; the
# real-time limits are tested deterministically in tests/firmware/test_fw_faults.c.
SLACK=${E2E_TICK_SLACK_US:-3000000}
HBMS=${E2E_HB_TIMEOUT_MS:-3000}
# The host's side of the same allowance, for every scara-stream below: by default a drive
# heartbeat silent for 200 ms fails the run (test D9 of test_fw_faults checks that limit), and
# under emulation a drive process was seen to get no CPU for 213 ms (step 5, load average 7),
# for 137 ms in step 1. The skew check (4 samples by default) is relaxed for the same reason;
# the deterministic clean run of test_fw_faults measures a skew of at most 1 sample.
HOST_VM=(--hb-timeout-ms "${E2E_HOST_HB_TIMEOUT_MS:-4500}" --max-skew 5000)
bench=0
v2only=0
[ "${1:-}" = "--bench" ] && bench=1
[ "${1:-}" = "--v2" ] && v2only=1
echo "mode=${VCAN_MODE:-?} kernel=$(uname -r)" >"$OUT/env.txt"

$PY tests/can/make_table.py "$OUT/table.vtab" --joints 2 --samples 15000
$PY tests/can/make_table.py "$OUT/small.vtab" --joints 1 --samples 2000
# the closed-loop table, planned on the host before anything runs on the bus
build/bin/scara-plan tools/tasks/thesis_spiral.json -o "$OUT/v2plan" --quiet >"$OUT/v2plan.out" 2>&1
PLANT1=$($PY -m scara_can.plant tools/tasks/thesis_spiral.json "$OUT/v2plan/plan.json" 1)
PLANT2=$($PY -m scara_can.plant tools/tasks/thesis_spiral.json "$OUT/v2plan/plan.json" 2)
# the joint behind the logged run (step 5); tests/py/test_can_e2e.py integrates it again
LOG_PLANT="J=0.01,Fv=0.01,R=2,L=0.002,Kt=0.05,Kb=0.05,N=10"

# python-can's logger cannot size its socket's receive buffer (candump: -r), and the default
# (about 200 kB, a few hundred CAN frames) overflows when the emulated guest stalls the logger
# during an upload burst: raise the default for the sockets opened from now on. Only in the
# throw-away guest: in host mode these sysctls may be the machine's own (not per namespace).
if [ "${VCAN_MODE:-}" = vm ]; then
    { echo 16777216 >/proc/sys/net/core/rmem_max && echo 8388608 >/proc/sys/net/core/rmem_default; } \
        2>/dev/null || echo "e2e: could not raise net.core.rmem_default" >&2
fi
echo "rmem_default=$(cat /proc/sys/net/core/rmem_default 2>/dev/null)" >>"$OUT/env.txt"
candump -L -r 16777216 "$IF" >"$OUT/run.log" 2>"$OUT/candump.err" &
dump=$!
sleep 0.3
# python-can's own logger, stoppable with SIGINT although a background job of a script (which
# starts with SIGINT ignored, and then Python would not turn it into KeyboardInterrupt). exec:
# $! is then python itself.
can_logger() {
    exec $PY -c 'import runpy, signal
signal.signal(signal.SIGINT, signal.default_int_handler)
runpy.run_module("can.logger", run_name="__main__", alter_sys=True)' "$@"
}
wait_for() { # FILE: until it exists (at most 60 s)
    local i
    for ((i = 0; i < 600; i++)); do
        [ -e "$1" ] && return 0
        sleep 0.1
    done
    echo "e2e: $1 did not appear" >&2
}
drive() { # node log extra...
    local n=$1 log=$2
    shift 2
    build/bin/scara-drive --node "$n" --if "$IF" --log "$log" --tick-slack-us "$SLACK" \
        --hb-timeout-ms "$HBMS" --quiet "$@" &
}

closed_loop() {
    # ---- 6: a version-2 table in closed loop against simulated joints ----------------------
    drive 1 "$OUT/drive_v2_1.log" --exit-on-done --plant "$PLANT1"
    local v1=$!
    drive 2 "$OUT/drive_v2_2.log" --exit-on-done --plant "$PLANT2"
    local v2=$!
    sleep 0.3
    build/bin/scara-stream "$OUT/v2plan/table.vtab" --if "$IF" --nodes 1,2 --report "$OUT/stream_v2.json" \
        "${HOST_VM[@]}" 2>"$OUT/stream_v2.err"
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
    "${HOST_VM[@]}" 2>"$OUT/stream.err"
echo $? >"$OUT/stream.rc"
wait $d1; echo $? >"$OUT/drive1.rc"
wait $d2; echo $? >"$OUT/drive2.rc"

if [ "$bench" = 0 ]; then
    # ---- 2: python-can streamer -> C drive, python-can's logger in .asc (and .blf) ---------
    can_logger -i socketcan -c "$IF" -f "$OUT/py.asc" >"$OUT/logger.out" \
        2>"$OUT/logger.err" &
    lg=$!
    wait_for "$OUT/py.asc" # python starts slowly under emulation
    drive 1 "$OUT/drive_py.log" --exit-on-done
    d1=$!
    sleep 0.3
    .venv/bin/scara-can-stream "$OUT/small.vtab" -i socketcan -c "$IF" --nodes 1 \
        --report "$OUT/pystream.json" 2>"$OUT/pystream.err"
    echo $? >"$OUT/pystream.rc"
    wait $d1; echo $? >"$OUT/drive_py.rc"
    kill -INT $lg; wait $lg; echo $? >"$OUT/logger.rc"
    $PY -m can.logconvert "$OUT/py.asc" "$OUT/py.blf" >"$OUT/logconvert.out" 2>&1
    echo $? >"$OUT/logconvert.rc"
    # the python-can streamer with the version-2 table: its blob (192-byte header, 4-byte
    # records) plays in closed loop on a C drive reading a simulated joint
    drive 1 "$OUT/drive_pyv2.log" --exit-on-done --plant "$PLANT1"
    d1=$!
    sleep 0.3
    .venv/bin/scara-can-stream "$OUT/v2plan/table.vtab" -i socketcan -c "$IF" --nodes 1 \
        --report "$OUT/pystream_v2.json" 2>"$OUT/pystream_v2.err"
    echo $? >"$OUT/pystream_v2.rc"
    wait $d1; echo $? >"$OUT/drive_pyv2.rc"

    # ---- 3: host killed mid-run, an impostor keeps beating; the drive goes safe anyway; a
    #         new host clears and runs ---------------------------------------------------------
    drive 1 "$OUT/drive_kill.log"
    d1=$!
    $PY tests/can/impostor.py -c "$IF" --seconds 6 --ready "$OUT/impostor.ready" \
        >"$OUT/impostor.out" 2>&1 &
    imp=$!
    wait_for "$OUT/impostor.ready"
    build/bin/scara-stream "$OUT/table.vtab" --if "$IF" --nodes 1 --quiet "${HOST_VM[@]}" 2>"$OUT/kill1.err" &
    s=$!
    sleep 4 # upload (< 2 s even under emulation), then a few seconds into the 15 s run
    kill -KILL $s 2>/dev/null
    wait $s 2>/dev/null
    wait $imp; echo $? >"$OUT/impostor.rc" # 6 s of its heartbeats > the drive's timeout
    build/bin/scara-stream "$OUT/small.vtab" --if "$IF" --nodes 1 --clear-faults \
        --report "$OUT/kill2.json" "${HOST_VM[@]}" 2>"$OUT/kill2.err"
    echo $? >"$OUT/kill2.rc"
    sleep 0.3
    kill -TERM $d1; wait $d1

    # ---- 4: SIGTERM to a drive that is playing: 0 V before it exits ------------------------
    drive 1 "$OUT/drive_term.log"
    d1=$!
    sleep 0.3
    build/bin/scara-stream "$OUT/table.vtab" --if "$IF" --nodes 1 --quiet "${HOST_VM[@]}" 2>"$OUT/term.err" &
    s=$!
    sleep 5 # upload, then about three seconds into the 15 s run
    kill -TERM $d1; wait $d1; echo $? >"$OUT/drive_term.rc"
    wait $s; echo $? >"$OUT/term.rc"

    # ---- 5: a logged run recorded by python-can; the report into /dev/full ------------------
    can_logger -i socketcan -c "$IF" -f "$OUT/ident.log" >"$OUT/ident_logger.out" \
        2>"$OUT/ident_logger.err" &
    lg=$!
    wait_for "$OUT/ident.log"
    drive 1 "$OUT/drive_ident.log" --exit-on-done --plant "$LOG_PLANT" --encoder-cpr 4096
    d1=$!
    sleep 0.3
    build/bin/scara-stream "$OUT/small.vtab" --if "$IF" --nodes 1 --log-decimation 4 \
        --report /dev/full --quiet "${HOST_VM[@]}" 2>"$OUT/ident.err"
    echo $? >"$OUT/ident.rc"
    wait $d1; echo $? >"$OUT/drive_ident.rc"
    sleep 0.3
    kill -INT $lg; wait $lg; echo $? >"$OUT/ident_logger.rc"
    stat -c %F /dev/full >"$OUT/devfull.type"

    closed_loop
fi
sleep 0.3
kill -INT $dump 2>/dev/null
wait $dump 2>/dev/null
echo done >"$OUT/finished"
exit 0
