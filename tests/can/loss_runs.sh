#!/usr/bin/env bash
# loss_runs.sh PERCENT RUNS [SAMPLES]: whole runs under random frame loss on a real vcan.
# Runs INSIDE tools/vcan/vcan_run.sh (root, vcan0). vcan is reloaded with echo=1, so that every
# frame goes through the interface's queue (with echo=0 the CAN core hands a frame to the
# other sockets before the queue, and a qdisc drops nothing), and netem drops PERCENT % of the
# frames at the sender: a lost frame is lost for every receiver. Each run: two scara-drive
# processes, scara-stream with a 2 x SAMPLES table; the run's exit code and whether every
# sample the drives applied is the table's. Last line: "netem loss P %: S of N whole runs
# succeeded, W with a wrong sample". Results in $VCAN_OUT (or build/can-loss).
set -u
cd "$(dirname "$0")/../.."
pct=$1 runs=$2 samples=${3:-15000}
OUT=${VCAN_OUT:-build/can-loss}
mkdir -p "$OUT"
PY=.venv/bin/python
IF=vcan0
ip link del "$IF" 2>/dev/null
modprobe -r vcan 2>/dev/null
modprobe vcan echo=1 || { echo "loss_runs: cannot load vcan with echo=1" >&2; exit 125; }
modprobe sch_netem || { echo "loss_runs: no sch_netem" >&2; exit 125; }
ip link add dev "$IF" type vcan && ip link set "$IF" mtu 16 txqueuelen 1000 up
tc qdisc add dev "$IF" root netem loss "$pct%" || exit 125
$PY tests/can/make_table.py "$OUT/table.vtab" --joints 2 --samples "$samples"
ok=0 wrong=0
for ((r = 1; r <= runs; r++)); do
    for n in 1 2; do
        # the emulated VM stalls processes: generous tick slack and heartbeat timeout
        build/bin/scara-drive --node "$n" --if "$IF" --log "$OUT/run$r.drive$n.log" \
            --tick-slack-us 3000000 --hb-timeout-ms 3000 --exit-on-done --quiet &
    done
    sleep 0.3
    build/bin/scara-stream "$OUT/table.vtab" --if "$IF" --nodes 1,2 --hb-timeout-ms 4500 \
        --max-skew 5000 --quiet --report "$OUT/run$r.json" 2>"$OUT/run$r.err"
    rc=$?
    wait
    [ "$rc" = 0 ] && ok=$((ok + 1))
    good=$($PY - "$OUT/table.vtab" "$OUT/run$r.drive1.log" "$OUT/run$r.drive2.log" <<'PYEOF'
import sys
from scara_ref import vtab
_, cols = vtab.read_vtab(sys.argv[1])
for j, log in enumerate(sys.argv[2:]):
    for line in open(log):
        p = line.split()
        if p[0] == "O" and p[2] == "RUNNING" and int(p[4]) != cols[j][int(p[3])]:
            print("wrong"); sys.exit(0)
print("good")
PYEOF
)
    [ "$good" = good ] || wrong=$((wrong + 1))
    echo "run $r: exit $rc, applied samples $good" | tee -a "$OUT/summary.txt"
done
echo "netem loss $pct %: $ok of $runs whole runs succeeded, $wrong with a wrong sample" | tee -a "$OUT/summary.txt"
