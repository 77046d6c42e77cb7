#!/usr/bin/env python3
"""plant_args.py TASK.json PLAN.json JOINT: the scara-drive --plant spec of one joint (1-based).

The joint's decoupled model (firmware/port/linux/sim_plant.h): the inertia the planner's loop
rule used (plan.json table.loop[].inertia: the mean of M_jj along the table), the task's
viscous and Coulomb friction and motor, and for scara_rrp's joint 3 its gravity load m3 g
(G = -m3 g: d grows downwards, gravity pulls that way). The coupling between joints is what
the plant leaves out, so the drive's loop sees it as a model error."""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "reference_py"))
from scara_ref.task import load_task  # noqa: E402

task, plan, joint = load_task(sys.argv[1]), json.loads(Path(sys.argv[2]).read_text()), int(sys.argv[3])
j = joint - 1
r, m = task.robot, task.motors
inertia = plan["table"]["loop"][j]["inertia"]
g = -r.m3 * r.g if (r.model == "scara_rrp" and j == 2) else 0.0
values = dict(J=inertia, Fv=r.viscous[j], Fs=r.coulomb[j], eps=r.smoothing, R=m.R[j], L=m.L[j],
              Kt=m.Kt[j], Kb=m.Kb[j], N=m.gear[j], G=g)
print(",".join(f"{k}={float(v)!r}" for k, v in values.items()))
