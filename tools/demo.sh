#!/usr/bin/env bash
# demo.sh: the main job on the thesis case (make demo): model summary, plan, voltage table,
# plots, plant simulation of the table, and streaming it to two drives over SocketCAN.
set -euo pipefail
cd "$(dirname "$0")/.."
task=${1:-tools/tasks/thesis_spiral.json}
out=build/demo
rm -rf "$out.tmp" && mkdir -p "$out"
echo "== model summary"
build/bin/scara-info "$task"
echo
echo "== plan (auto) -> $out"
build/bin/scara-plan "$task" -o "$out"
.venv/bin/python -m scara_ref.plancheck "$task" "$out" | tail -n 3 || echo "demo: the reference re-check reported a violation (see above)"
# the same plan from Python (tools/scara_mtp, cffi), and simulated: one line
.venv/bin/python -m scara_mtp.demo "$task" "$out" || echo "demo: the Python line reported a difference (see above)"
if [ -f tools/plot_plan.py ]; then
    .venv/bin/python tools/plot_plan.py "$out" --task "$task" >/dev/null && echo "plots: $out/plots/"
fi
echo
echo "== simulate the table on the plant (SUNDIALS CVODE)"
build/bin/scara-sim "$task" "$out/table.vtab" -o "$out/sim" --plan "$out/trajectory.csv"
echo
echo "== stream the table to two drives over SocketCAN (real vcan; QEMU if this kernel lacks CAN)"
tools/vcan/vcan_run.sh --timeout 300 --out "$out/can" -- tools/demo_stream.sh "$out/table.vtab" "$out/can" "$task"
