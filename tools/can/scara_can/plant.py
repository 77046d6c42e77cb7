"""The scara-drive --plant spec of one joint of a planned task (1-based).

    python -m scara_can.plant TASK.json PLAN.json JOINT

The joint's decoupled model (firmware/port/linux/sim_plant.h): the inertia the planner's loop
rule used (plan.json table.loop[].inertia: the mean of M_jj along the table), the task's
viscous and Coulomb friction and motor, and for scara_rrp's joint 3 its gravity load m3 g
(G = -m3 g: d grows downwards, gravity pulls that way). The coupling between joints is what
the plant leaves out, so the drive's loop sees it as a model error. Used by tools/demo_stream.sh
and the CAN end-to-end run (tests/can/e2e_scenario.sh)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from scara_ref.task import load_task

from .cli import EXIT_USAGE, Parser


def plant_spec(task_file, plan_file, joint: int) -> str:
    """"J=...,Fv=...,Fs=...,eps=...,R=...,L=...,Kt=...,Kb=...,N=...,G=..." for joint (1-based)."""
    task, plan = load_task(task_file), json.loads(Path(plan_file).read_text())
    r, m = task.robot, task.motors
    if not 1 <= joint <= len(m.R):
        raise ValueError(f"joint {joint}: the task has joints 1..{len(m.R)}")
    j = joint - 1
    g = -r.m3 * r.g if (r.model == "scara_rrp" and j == 2) else 0.0
    values = dict(J=plan["table"]["loop"][j]["inertia"], Fv=r.viscous[j], Fs=r.coulomb[j], eps=r.smoothing,
                  R=m.R[j], L=m.L[j], Kt=m.Kt[j], Kb=m.Kb[j], N=m.gear[j], G=g)
    return ",".join(f"{k}={float(v)!r}" for k, v in values.items())


def main(argv=None) -> int:
    p = Parser(prog="python -m scara_can.plant", description=__doc__.split("\n\n")[0])
    p.add_argument("task", help="TASK.json")
    p.add_argument("plan", help="the plan.json scara-plan wrote for it")
    p.add_argument("joint", type=int, help="1-based")
    ns = p.parse_args(argv)
    try:
        print(plant_spec(ns.task, ns.plan, ns.joint))
    except ValueError as e:
        print(f"{p.prog}: {e}", file=sys.stderr)
        return EXIT_USAGE
    return 0


if __name__ == "__main__":
    sys.exit(main())
