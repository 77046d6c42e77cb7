#!/usr/bin/env python3
"""Plot a scara-sim run: plan and simulation overlaid, into PNGs (matplotlib, Agg backend).

    plot_sim.py OUTDIR [--plan TRAJECTORY.csv] [--task TASK.json] [-o PNGDIR]

Reads OUTDIR/sim.csv and OUTDIR/sim.json (the task file is taken from sim.json unless --task
is given) and writes, atomically, into PNGDIR (default OUTDIR):
  sim_tip.png      the path curve, the simulated tip and (with --plan) the planned tip
  sim_joints.png   per joint against time, simulation solid, plan dashed: q and q̇ (rad for
                   revolute joints, m for scara_rrp's prismatic joint 3, each in its own row),
                   the current I, its rate İ as the replayed table makes it (both one-sided
                   values at every sample boundary, where the held voltage steps), and U
                   (the table as held); limits dashed, limit plus the plan's acceptance
                   tolerance dotted; the first 30 ms and the 30 ms either side of the end of
                   the table in panels of their own (tools/plot_plan.py's layout)
  sim_error.png    distance of the tip from the path curve (and the time-aligned error), with
                   the verdict's tolerance
"""

import argparse
import json
import math
import pathlib
import sys

import numpy as np

# the layout, units and limit lines of tools/plot_plan.py (this script's own folder)
from plot_plan import (JOINT_COLORS, LIMIT_STYLE, UNITS, TimeRows, acceptance_tolerance, derived,
                       joint_groups, legend_outside, peak_label, plt, save_all)


def _read_csv(path):
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: data[name] for name in data.dtype.names}


def replay_current_rate(task, sim, n):
    """İ of the replay at every output time (the sample boundaries): (U - R I - Kb N qd) / L
    with the voltage before and after the step, so both one-sided rates. Returns t (each time
    twice) and the rate (2 len(t), n); NaN for a joint without inductance."""
    m = task.motors
    t = np.repeat(sim["t"], 2)
    rate = np.full((len(t), n), np.nan)
    for j in range(n):
        if not m.L[j] > 0:
            continue
        u_after = sim[f"U{j + 1}"]
        u_before = np.concatenate([[0.0], u_after[:-1]])
        base = m.R[j] * sim[f"I{j + 1}"] + m.Kb[j] * m.gear[j] * sim[f"qd{j + 1}"]
        rate[0::2, j] = (u_before - base) / m.L[j]
        rate[1::2, j] = (u_after - base) / m.L[j]
    return t, rate


def fig_joints(task, meta, sim, plan, plan_ref, tol, n):
    tf = meta["table"]["duration_s"]
    m, lim = task.motors, task.limits
    groups = joint_groups(task)
    rows = TimeRows(2 * len(groups) + 3, tf, f"{meta['task']}: joints as replayed (solid: simulation; "
                    f"dashed: plan)", row_height=1.7, tol=tol, t_end=float(sim["t"][-1]),
                    after=min(0.030, tf / 4))
    t = sim["t"]
    r = 0
    for key, name, bound in (("q", "q", None), ("qd", "q̇", lim.qd_max)):
        for kind, joints in groups:
            for j in joints:
                rows.plot(r, t, sim[f"{key}{j + 1}"], color=JOINT_COLORS[j], linewidth=1.2, label=f"joint {j + 1}")
                if plan is not None:
                    rows.plot(r, plan["t"], plan[f"{key}{j + 1}"], color="0.2", linewidth=0.8,
                              linestyle=(0, (4, 2)), label="plan")
                if bound is not None and math.isfinite(bound[j]):
                    peak = float(np.max(np.abs(sim[f"{key}{j + 1}"])))
                    rows.limit(r, bound[j], JOINT_COLORS[j], peak_label(name, j, bound[j], UNITS[kind][key], peak), tol)
            rows.finish_row(r, f"{name} [{UNITS[kind][key]}]", ends_share_scale=key == "q")
            r += 1
    th, rate = replay_current_rate(task, sim, n)
    for j in range(n):
        rows.plot(r, t, sim[f"I{j + 1}"], color=JOINT_COLORS[j], linewidth=1.2, label=f"joint {j + 1}")
        rows.plot(r + 1, th, rate[:, j], color=JOINT_COLORS[j], linewidth=0.9)
        rows.plot(r + 2, t, sim[f"U{j + 1}"], method="step", where="post", color=JOINT_COLORS[j], linewidth=1.2)
        if plan is not None:
            rows.plot(r, plan["t"], plan[f"I{j + 1}"], color="0.2", linewidth=0.8, linestyle=(0, (4, 2)))
            rows.plot(r + 1, plan["t"], plan_ref["dI"][:, j], color="0.2", linewidth=0.8, linestyle=(0, (4, 2)))
            rows.plot(r + 2, plan["t"], plan[f"U{j + 1}"], color="0.2", linewidth=0.8, linestyle=(0, (4, 2)))
        for row, bound, name, unit, y in ((r, m.I_max, "I", "A", sim[f"I{j + 1}"]),
                                          (r + 1, m.dI_max, "İ", "A/s", rate[:, j]),
                                          (r + 2, m.U_max, "U", "V", sim[f"U{j + 1}"])):
            if math.isfinite(bound[j]):
                rows.limit(row, bound[j], JOINT_COLORS[j],
                           peak_label(name, j, bound[j], unit, float(np.nanmax(np.abs(y)))), tol)
    rows.finish_row(r, "I [A]")
    rows.finish_row(r + 1, "İ as replayed [A/s]")
    rows.finish_row(r + 2, "U, table [V]")
    for start, main, end in rows.rows:
        for ax in (main, end):
            ax.axvline(tf, color="0.5", linewidth=0.8, label="end of the table" if ax is main else None)
    return rows.close_layout()


def fig_error(meta, model, sim, plan, planar, tf):
    """The tip's distance from the path curve (and, with a plan, the time-aligned error)
    against the verdict's tolerance, log scale."""
    fig, ax = plt.subplots(figsize=(9, 4.2), layout="constrained")
    ax.plot(sim["t"], sim["dist"] * 1e3, color="C0", lw=1, label="distance to the path curve")
    if plan is not None:
        t_sim = sim["t"]
        tip = model.path_derivs(plan["gamma"])[0]
        keep = (plan["t"] >= t_sim[0]) & (plan["t"] <= t_sim[-1])
        xs = np.interp(plan["t"][keep], t_sim, sim["x"])
        ys = np.interp(plan["t"][keep], t_sim, sim["y"])
        zs = np.interp(plan["t"][keep], t_sim, sim["z"])
        d = np.stack([xs, ys, zs], axis=1) - tip[keep]
        if planar:
            d[:, 2] = 0.0
        ax.plot(plan["t"][keep], np.linalg.norm(d, axis=1) * 1e3, color="C1", lw=1,
                label="time-aligned error (interpolated)")
    tol_mm = meta["verdict"]["tolerance_m"] * 1e3
    ax.axhline(tol_mm, color="C3", **LIMIT_STYLE, label=f"verdict tolerance {tol_mm:g} mm")
    ax.axvline(tf, color="0.5", lw=0.8, label="end of the table")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [mm]")
    ax.set_yscale("symlog", linthresh=1e-4)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.set_title(meta["verdict"]["line"], fontsize=8)
    legend_outside(fig, [ax])
    return fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir", type=pathlib.Path)
    ap.add_argument("--plan", type=pathlib.Path)
    ap.add_argument("--task", type=pathlib.Path)
    ap.add_argument("-o", "--png-dir", type=pathlib.Path)
    args = ap.parse_args(argv)
    meta = json.loads((args.outdir / "sim.json").read_text())
    sim = _read_csv(args.outdir / "sim.csv")
    plan = _read_csv(args.plan) if args.plan else None
    png = args.png_dir or args.outdir
    n = int(meta["table"]["n_joints"])
    tf = meta["table"]["duration_s"]

    from scara_ref import Model, load_task

    task = load_task(args.task or meta["task_file"])
    model = Model(task)
    gamma_f = meta["path_distance"]["gamma_f"]
    curve = model.path_derivs(np.linspace(0.0, gamma_f, 2001))[0]
    planar = n == 2
    plan_ref = derived(task, plan)[1] if plan is not None else None
    tol = acceptance_tolerance({})

    # tip
    fig, ax = plt.subplots(figsize=(7.8, 6), layout="constrained")
    ax.plot(curve[:, 0], curve[:, 1], color="0.7", lw=4, label="path r(γ)")
    ax.plot(sim["x"], sim["y"], color="C0", lw=1.2, label="simulated tip")
    if plan is not None:
        tip = model.path_derivs(plan["gamma"])[0]
        ax.plot(tip[:, 0], tip[:, 1], "--", color="C1", lw=1, label="planned tip r(γ(t))")
    ax.plot(*curve[0, :2], "o", color="k", ms=4, label="start")
    ax.plot(*curve[-1, :2], "s", color="k", ms=4, label="end")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.set_title(f"{meta['task']}: max distance to path {meta['path_distance']['max_m'] * 1e3:.4f} mm"
                 + ("" if planar else " (3-D; the plane shown)"), fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    figs = {png / "sim_tip.png": fig,
            png / "sim_joints.png": fig_joints(task, meta, sim, plan, plan_ref, tol, n),
            png / "sim_error.png": fig_error(meta, model, sim, plan, planar, tf)}
    try:
        save_all(figs)  # the three as one set (scara_ref.fileio): all new, or all as they were
    except OSError as err:
        print(f"plot_sim: {err}: nothing written", file=sys.stderr)
        return 6
    finally:
        for f in figs.values():
            plt.close(f)
    print(f"plots: {png / 'sim_tip.png'}, {png / 'sim_joints.png'}, {png / 'sim_error.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
