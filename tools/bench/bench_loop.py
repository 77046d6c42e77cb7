#!/usr/bin/env python3
"""Closed-loop benchmark (prints only; not a test). Run by `make bench`, or directly:

    .venv/bin/python tools/bench/bench_loop.py [--tasks thesis_spiral,thesis_rrp] [--hold S]

For each task: one plan (scara-plan: a version-2 table, feed-forward and position reference
with the loop gains of lib/core/scara_tune), then scara-sim on the CVODE plant, for every model
error of the figures and all of them at once ("combined"), twice: open loop (--open-loop: the
table's feed-forward alone, as a version-1 drive plays it) and closed loop (the drive cores,
tick by tick, encoder of 16384 counts per motor turn, one tick of delay, saturation at U_max).
Printed per run: max distance of the tip to the path during the table, final error (the larger
of t_f and after the hold), time-aligned error against the plan, hold error (largest tip
distance from the end point while holding; for scara_rrp also joint 3's, in mm), peak |U|,
|I| and |dI/dt| as fractions of the plant's limits (over 1 means beyond by that much), and the
time the loop spent saturated at U_max. The hold lasts --hold seconds (default 2).
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "build" / "bin"
TASKS = ROOT / "tools" / "tasks"
PERTURBATIONS = ["", "inertia=+10%", "inertia=-10%", "friction=+20%", "friction=-20%", "R=+5%",
                 "Kt=-5%", "L=+20%", "combined"]


def run(cmd):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if p.returncode not in (0, 7):  # 7: the verdict is FAIL (--check), the outputs exist
        sys.exit(f"{cmd[0]} failed ({p.returncode}): {p.stderr.strip()}")
    return p


def worst(xs):
    return max(x for x in xs if x is not None)


def sim(task, plan, out, perturb, hold, open_loop):
    cmd = [BIN / "scara-sim", task, plan / "table.vtab", "-o", out, "--plan", plan / "trajectory.csv",
           "--settle", str(hold), "--check"]
    if perturb:
        cmd += ["--perturb", perturb]
    if open_loop:
        cmd += ["--open-loop"]
    run(cmd)
    d = json.loads((out / "sim.json").read_text())
    pk = d["peaks"]
    sat = sum(j["saturated_s"] for j in d["loop"].get("joints", []))
    return {
        "path": d["path_distance"]["max_m"] * 1e3,
        "final": max(d["final"]["error_at_tf_m"], d["final"]["error_after_settle_m"]) * 1e3,
        "aligned": d["plan"]["tip_error_max_m"] * 1e3,
        "hold": d["hold"]["tip_error_max_m"] * 1e3,
        "hold_j3": d["hold"]["joint_error_max"][2] * 1e3 if len(d["hold"]["joint_error_max"]) > 2 else None,
        "U": worst(pk["U"]["ratio"]), "I": worst(pk["I"]["ratio"]), "dI": worst(pk["dI"]["ratio"]),
        "sat": sat, "pass": d["verdict"]["pass"], "drives_ok": d["loop"].get("drives_ok", True),
    }


def fmt(x, digits=3):
    if x is None:
        return "-"
    return f"{x:.{digits}f}" if x < 100 else f"{x:.0f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="thesis_spiral,thesis_rrp")
    ap.add_argument("--hold", type=float, default=2.0)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_loop.") as tmp:
        tmp = Path(tmp)
        for name in args.tasks.split(","):
            task = TASKS / f"{name}.json"
            plan = tmp / name / "plan"
            run([BIN / "scara-plan", task, "-o", plan, "--quiet"])
            pj = json.loads((plan / "plan.json").read_text())
            loops = ", ".join(f"j{l['joint']} {l['bandwidth_hz']:g} Hz Kp {l['kp']:.4g} Ki {l['ki']:.4g} "
                              f"Kd {l['kd']:.4g} PM {l['phase_margin_deg']:.0f} GM {l['gain_margin_dB']:.1f} dB"
                              for l in pj["table"]["loop"])
            print(f"\n{name}: t_f {pj['tf']:.4f} s, headroom U {pj['headroom']['u']:g} I {pj['headroom']['i']:g}; "
                  f"{loops}")
            print("| model error | loop | max dist to path mm | final mm | time-aligned mm | hold mm"
                  + (" | hold j3 mm" if name == "thesis_rrp" else "")
                  + " | U/Umax | I/Imax | dI/dImax | saturated s |")
            print("|---|---|---|---|---|---|" + ("---|" if name == "thesis_rrp" else "") + "---|---|---|---|")
            for pert in PERTURBATIONS:
                for open_loop in (True, False):
                    r = sim(task, plan, tmp / name / "sim", pert, args.hold, open_loop)
                    print(f"| {pert or 'none'} | {'open' if open_loop else 'closed'} | {fmt(r['path'], 4)} | "
                          f"{fmt(r['final'], 4)} | {fmt(r['aligned'], 4)} | {fmt(r['hold'], 4)}"
                          + (f" | {fmt(r['hold_j3'], 4)}" if name == "thesis_rrp" else "")
                          + f" | {fmt(r['U'])} | {fmt(r['I'])} | {fmt(r['dI'])} | "
                          f"{fmt(r['sat']) if not open_loop else '-'} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
