#!/bin/bash
# plan_instructions.sh BIN [TASK...]: for each shipped task (tools/tasks/TASK.json; default all
# five), at its own headroom and at headroom 0 (planner.u_headroom = i_headroom = 0): t_f
# (plan.json "tf"), the instructions of the whole scara-plan process (callgrind) and the SLSQP
# evaluations of each run (plan.json "nlopt"."runs"). Prints only.
# Example: tools/bench/plan_instructions.sh build/bin/scara-plan thesis_spiral
set -u
root=$(cd "$(dirname "$0")/../.." && pwd)
[ $# -ge 1 ] && [ -x "$1" ] || { echo "usage: plan_instructions.sh SCARA_PLAN_BINARY [TASK...]" >&2; exit 2; }
command -v valgrind > /dev/null || { echo "plan_instructions: valgrind not found" >&2; exit 2; }
bin=$(readlink -f "$1"); shift
tasks=${*:-arc line thesis_rrp thesis_spiral thesis_spiral_torque}
w=$(mktemp -d); trap 'rm -rf "$w"' EXIT
for t in $tasks; do
    for h in own h0; do
        f=$root/tools/tasks/$t.json
        [ -f "$f" ] || { echo "plan_instructions: no $f" >&2; exit 2; }
        if [ $h = h0 ]; then
            python3 -c "import json, sys
d = json.load(open(sys.argv[1])); d.setdefault('planner', {})
d['planner']['u_headroom'] = d['planner']['i_headroom'] = 0
json.dump(d, open(sys.argv[2], 'w'))" "$f" "$w/${t}_h0.json"
            f=$w/${t}_h0.json
        fi
        ir=$(valgrind --tool=callgrind --callgrind-out-file=/dev/null "$bin" "$f" -o "$w/out_${t}_$h" -q 2>&1 |
            awk '/refs/ {print $NF}')
        python3 - "$w/out_${t}_$h" "$t" "$h" "$ir" <<'PY'
import json, sys
out, task, head, ir = sys.argv[1:5]
try:
    d = json.load(open(out + "/plan.json"))
except (OSError, ValueError) as e:
    print(f"{task:22s} {head:4s} no plan ({e})")
    sys.exit(0)
ev = [r["evaluations"] for r in d["nlopt"]["runs"]]
print(f"{task:22s} {head:4s} tf {d['tf']:.6f} instructions {int(ir.replace(',', '')) / 1e9:.3f} G evaluations {sum(ev)} {ev}")
PY
    done
done
