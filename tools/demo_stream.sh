#!/usr/bin/env bash
# demo_stream.sh TABLE.vtab OUTDIR [TASK.json]: stream a planned table to two drive processes over
# a real vcan0 and print their DONE reports. Runs inside tools/vcan/vcan_run.sh (real SocketCAN).
# A version-2 table plays in closed loop, so each drive needs an encoder: with TASK (and the
# plan.json beside TABLE) each drive reads a simulated joint (scara-drive --plant, the spec of
# python -m scara_can.plant, as the CAN end-to-end test does); a drive without one refuses it.
set -u
cd "$(dirname "$0")/.."
table=$1
out=${VCAN_OUT:-$2}
task=${3:-}
mkdir -p "$out"
plant=(); plant2=()
if [ -n "$task" ] && build/bin/scara-vtab-tool info "$table" | grep -q "voltage table version 2"; then
    plan=$(dirname "$table")/plan.json
    plant=(--plant "$(.venv/bin/python -m scara_can.plant "$task" "$plan" 1)") || exit 1
    plant2=(--plant "$(.venv/bin/python -m scara_can.plant "$task" "$plan" 2)") || exit 1
fi
# the emulated VM can stall processes, for over a second when other VMs share the cores:
# generous tick slack and heartbeat timeouts (the real-time limits: tests/firmware)
for node in 1 2; do
    if [ "$node" = 1 ]; then args=("${plant[@]}"); else args=("${plant2[@]}"); fi
    build/bin/scara-drive --node "$node" --if vcan0 --log "$out/drive$node.log" \
        --tick-slack-us 3000000 --hb-timeout-ms 3000 --exit-on-done --quiet "${args[@]}" &
done
sleep 0.3
build/bin/scara-stream "$table" --if vcan0 --nodes 1,2 --report "$out/stream.json" \
    --hb-timeout-ms 4500 --max-skew 5000
rc=$?
wait
.venv/bin/python - "$out/stream.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print(f"stream: {r['result']}: upload {r['upload_s']:.3f} s, {r['data_frames']} data frames "
      f"({r['resent']} resent), start skew {r['max_skew']} ticks")
for n in r["nodes"]:
    same = "equals" if n["played_crc"] == n["table_crc"] else "DIFFERS FROM"
    print(f"  node {n['node']} (joint {n['joint']}): DONE, {n['n_samples']} samples played, "
          f"CRC 0x{n['played_crc']:08x} {same} the table's 0x{n['table_crc']:08x}")
PY
exit $rc
