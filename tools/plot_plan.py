#!/usr/bin/env python3
"""Figures of a finished plan, after the thesis's figures 5.2-5.12, as PNGs in OUTDIR/plots/.

    .venv/bin/python tools/plot_plan.py OUTDIR [--task TASK.json]

OUTDIR is scara-plan's output directory (plan.json, trajectory.csv, table.vtab). The task is
found from plan.json's "task" name in tools/tasks/ unless --task is given. Torques, their rates,
qddd, dI and the tip's motion are recomputed with scara_ref.model from the trajectory's gamma
columns; q, qd, qdd, U, I are the trajectory's own columns. Limits are dashed lines.

Writes: path.png (x-y with start, end and the reachable annulus), gamma.png (gamma and its
three derivatives), joints.png (q, qd, qdd, qddd), tip.png (tip x, y, their velocity and
acceleration), torques.png (tau, tau_dot), currents.png (I, dI), voltages.png (U and the
table's quantised steps), voltage_ends.png (the first and last 25 ms of U and of the table).
"""

import argparse
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
try:
    from scara_ref.model import Model
    from scara_ref.task import load_task
    from scara_ref.vtab import read_vtab
except ImportError:  # not installed into the venv: use the source tree
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref.model import Model
    from scara_ref.task import load_task
    from scara_ref.vtab import read_vtab

LIMIT_STYLE = dict(color="0.25", linestyle="--", linewidth=1.0)
JOINT_COLORS = ("tab:blue", "tab:orange", "tab:green")
DPI = 110


def load(outdir, task_file=None):
    outdir = Path(outdir)
    plan = json.loads((outdir / "plan.json").read_text())
    if task_file is None:
        task_file = ROOT / "tools" / "tasks" / f"{plan['task']}.json"
        if not task_file.exists():
            raise SystemExit(f"plot_plan: {task_file} not found: give --task TASK.json")
    task = load_task(task_file)
    data = np.genfromtxt(outdir / "trajectory.csv", delimiter=",", names=True)
    cols = {name: data[name] for name in data.dtype.names}
    header, samples = read_vtab(outdir / "table.vtab")
    volts = samples.astype(float) * (np.array(header["lsb_uv"], float)[:, None] * 1e-6)
    return plan, task, cols, header, volts


def derived(task, cols):
    """The reference's values along the rows (tau, tau_dot, qddd, dI, the tip's r, v, a)."""
    model = Model(task)
    gf = task.path.gamma_f
    g = np.clip(cols["gamma"], 0.0, gf)
    gd, gdd, gddd = cols["gamma_d"], cols["gamma_dd"], cols["gamma_ddd"]
    ref = model.evaluate(g, gd, gdd, gddd)
    r = model.path_derivs(g)
    ref["tip_v"] = r[1] * gd[:, None]
    ref["tip_a"] = r[1] * gdd[:, None] + r[2] * (gd**2)[:, None]
    return model, ref


def joint_series(cols, prefix, n):
    return np.column_stack([cols[f"{prefix}{j + 1}"] for j in range(n)])


def limit_lines(ax, values, symmetric=True, label="limit"):
    """Dashed lines at +-value (per joint, coloured as the joint if they differ)."""
    finite = [(j, v) for j, v in enumerate(values) if v is not None and math.isfinite(v)]
    same = len({v for _, v in finite}) == 1
    for i, (j, v) in enumerate(finite):
        style = dict(LIMIT_STYLE)
        if not same:
            style["color"] = JOINT_COLORS[j]
        lab = label if i == 0 else None
        if not same:
            lab = f"{label} {j + 1}"
        ax.axhline(v, label=lab, **style)
        if symmetric:
            ax.axhline(-v, **style)
        if same:
            break


def per_joint(ax, t, y, name, unit, limits=None, symmetric=True):
    for j in range(y.shape[1]):
        ax.plot(t, y[:, j], color=JOINT_COLORS[j], linewidth=1.3, label=f"{name}{j + 1}")
    if limits is not None:
        limit_lines(ax, limits, symmetric)
    ax.set_ylabel(f"{name} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)


def finish(fig, axes, path, title):
    axes = np.atleast_1d(axes).ravel()
    for ax in axes:
        ax.margins(x=0)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig_path(out, task, model, cols, ref, title):
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    l1, l2 = task.robot.l1, task.robot.l2
    phi = np.linspace(0, 2 * np.pi, 400)
    r_out, r_in = l1 + l2, abs(l1 - l2)
    ax.fill(r_out * np.cos(phi), r_out * np.sin(phi), color="0.93", zorder=0, label="reachable annulus")
    ax.fill(r_in * np.cos(phi), r_in * np.sin(phi), color="white", zorder=0)
    ax.plot(r_out * np.cos(phi), r_out * np.sin(phi), **LIMIT_STYLE)
    ax.plot(r_in * np.cos(phi), r_in * np.sin(phi), **LIMIT_STYLE)
    gamma = np.linspace(0.0, task.path.gamma_f, 600)
    r = model.path_derivs(gamma)[0]
    ax.plot(r[:, 0], r[:, 1], color="tab:blue", linewidth=2, label="path r(gamma)")
    ax.plot(*r[0, :2], "o", color="tab:green", markersize=9, label="start")
    ax.plot(*r[-1, :2], "s", color="tab:red", markersize=9, label="end")
    # the arm at start and end
    for k, colr in ((0, "tab:green"), (-1, "tab:red")):
        q1, q2 = cols["q1"][k], cols["q2"][k]
        elbow = np.array([l1 * np.cos(q1), l1 * np.sin(q1)])
        tip = elbow + [l2 * np.cos(q1 + q2), l2 * np.sin(q1 + q2)]
        ax.plot([0, elbow[0], tip[0]], [0, elbow[1], tip[1]], "-", color=colr, alpha=0.5, linewidth=3)
    ax.plot(0, 0, "k+", markersize=10)
    # time ticks along the path: where the tip is every 10 % of tf
    tf = cols["t"][-1]
    for frac in np.linspace(0.1, 0.9, 9):
        k = int(np.searchsorted(cols["t"], frac * tf))
        ax.plot(*ref["r"][k, :2], ".", color="k", markersize=5)
        ax.annotate(f"{cols['t'][k]:.2f}", ref["r"][k, :2], fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{title}\npath in the plane (dots: tip position at t in s)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "path.png", dpi=DPI)
    plt.close(fig)


def fig_gamma(out, cols, title):
    t = cols["t"]
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 8.5), sharex=True)
    for ax, key, lab in zip(axes, ("gamma", "gamma_d", "gamma_dd", "gamma_ddd"),
                            ("γ [rad]", "γ̇ [rad/s]", "γ̈ [rad/s²]", "γ⃛ [rad/s³]")):
        ax.plot(t, cols[key], color="tab:purple", linewidth=1.3)
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    return finish(fig, axes, out / "gamma.png", f"{title}: path parameter and its derivatives")


def fig_joints(out, task, cols, ref, title):
    t, n = cols["t"], task.robot.n
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 9.5), sharex=True)
    lim = task.limits
    q = joint_series(cols, "q", n)
    per_joint(axes[0], t, q, "q", "rad (m)")
    for j in range(n):
        for v in (lim.q_min[j], lim.q_max[j]):
            if math.isfinite(v):
                axes[0].axhline(v, **{**LIMIT_STYLE, "color": JOINT_COLORS[j]})
    per_joint(axes[1], t, joint_series(cols, "qd", n), "q̇", "rad/s", lim.qd_max)
    per_joint(axes[2], t, joint_series(cols, "qdd", n), "q̈", "rad/s²", lim.qdd_max)
    per_joint(axes[3], t, ref["qddd"], "q⃛", "rad/s³", lim.qddd_max)
    return finish(fig, axes, out / "joints.png", f"{title}: joint motion (dashed: limits)")


def fig_tip(out, cols, ref, title):
    t = cols["t"]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.5), sharex=True)
    for ax, key, lab in zip(axes, ("r", "tip_v", "tip_a"), ("position [m]", "velocity [m/s]", "acceleration [m/s²]")):
        ax.plot(t, ref[key][:, 0], color="tab:blue", label="x")
        ax.plot(t, ref[key][:, 1], color="tab:red", label="y")
        if np.any(ref[key][:, 2] != 0):
            ax.plot(t, ref[key][:, 2], color="tab:green", label="z")
        if key != "r":
            speed = np.linalg.norm(ref[key], axis=1)
            ax.plot(t, speed, color="0.4", linewidth=0.9, label="|·|")
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=4)
    return finish(fig, axes, out / "tip.png", f"{title}: tip motion")


def fig_torques(out, task, cols, ref, title):
    t = cols["t"]
    m = task.motors
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    per_joint(axes[0], t, ref["tau"], "τ", "N·m (N)", m.I_max * m.gear * m.Kt)
    per_joint(axes[1], t, ref["tau_dot"], "τ̇", "N·m/s", m.dI_max * m.gear * m.Kt)
    return finish(fig, axes, out / "torques.png",
                  f"{title}: joint torques (dashed: N·Kt·I_max, N·Kt·dI_max)")


def fig_currents(out, task, cols, ref, plan, title):
    t, n = cols["t"], task.robot.n
    m = task.motors
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    I = joint_series(cols, "I", n)
    per_joint(axes[0], t, I, "I", "A", m.I_max)
    rms = plan.get("peaks", {}).get("I_rms", [None] * n)
    text = ", ".join(f"I_rms{j + 1} = {r:.3f} A" + (f" (max {m.I_rms_max[j]:g})" if math.isfinite(m.I_rms_max[j]) else "")
                     for j, r in enumerate(rms) if r is not None)
    if text:
        axes[0].set_title(text, fontsize=8)
    per_joint(axes[1], t, ref["dI"], "İ", "A/s", m.dI_max)
    return finish(fig, axes, out / "currents.png", f"{title}: armature currents (dashed: limits)")


def table_steps(ax, header, volts, n, window=None):
    style = {"lw": 0.8, "ls": ":"} if window is None else {"lw": 1.6, "ls": "-"}
    T = header["period_ns"] * 1e-9
    N = header["n_samples"]
    edges = np.arange(N + 1) * T
    for j in range(n):
        lo, hi = 0, N
        if window is not None:
            lo, hi = max(int(window[0] / T) - 1, 0), min(int(np.ceil(window[1] / T)) + 1, N)
        # hold sample k on [kT, (k+1)T), then 0 V after the table (lib/vtab/README.md)
        x = np.append(edges[lo:hi + 1], edges[hi] + (T if hi == N else 0))
        y = np.append(volts[j, lo:hi], [0.0 if hi == N else volts[j, hi - 1]] * 2)
        ax.step(x, y, where="post", color=JOINT_COLORS[j], alpha=0.7, linewidth=style["lw"],
                linestyle=style["ls"], label=f"table {j + 1}")


def fig_voltages(out, task, cols, header, volts, title):
    t, n = cols["t"], task.robot.n
    U = joint_series(cols, "U", n)
    fig, ax = plt.subplots(1, 1, figsize=(7.5, 4.5))
    per_joint(ax, t, U, "U", "V", task.motors.U_max)
    table_steps(ax, header, volts, n)
    ax.legend(loc="best", fontsize=8, ncol=3)
    finish(fig, ax, out / "voltages.png", f"{title}: motor voltages (dotted: table, dashed: U_max)")

    # the two ends, where the table's zero-order hold shows
    tf = float(t[-1])
    span = min(0.025, tf / 2)
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 4.0), sharey=True)
    for ax, (a, b), name in zip(axes, ((0.0, span), (tf - span, tf + 0.003)), ("start", "end")):
        sel = (t >= a) & (t <= b)
        for j in range(n):
            ax.plot(t[sel], U[sel, j], "o--", color=JOINT_COLORS[j], markersize=3.5, linewidth=0.8,
                    label=f"U{j + 1} (trajectory rows)")
        table_steps(ax, header, volts, n, window=(a, b))
        ax.set_xlim(a, b)
        ax.set_title(f"{name}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("t [s]")
    # scale to the data (and the limits only if they are near it)
    lo = min(ax.dataLim.y0 for ax in axes)
    hi = max(ax.dataLim.y1 for ax in axes)
    pad = 0.12 * max(hi - lo, 0.1)
    umax = [v for v in task.motors.U_max if math.isfinite(v)]
    if umax and max(umax) <= max(abs(lo), abs(hi)) * 1.3:
        limit_lines(axes[0], task.motors.U_max)
        limit_lines(axes[1], task.motors.U_max)
        lo, hi = min(lo, -max(umax)), max(hi, max(umax))
    axes[0].set_ylim(lo - pad, hi + pad)
    axes[0].set_ylabel("U [V]")
    axes[0].legend(loc="best", fontsize=7)
    fig.suptitle(f"{title}: voltage at the ends (steps: table samples; after the table 0 V)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "voltage_ends.png", dpi=DPI)
    plt.close(fig)


FIGURES = ("path.png", "gamma.png", "joints.png", "tip.png", "torques.png", "currents.png",
           "voltages.png", "voltage_ends.png")


def plot_plan(outdir, task_file=None):
    """Write every figure into outdir/plots/; returns their paths."""
    outdir = Path(outdir)
    plan, task, cols, header, volts = load(outdir, task_file)
    model, ref = derived(task, cols)
    out = outdir / "plots"
    out.mkdir(exist_ok=True)
    title = f"{task.name} ({plan.get('method')}, tf = {plan.get('tf'):.4f} s)"
    fig_path(out, task, model, cols, ref, title)
    fig_gamma(out, cols, title)
    fig_joints(out, task, cols, ref, title)
    fig_tip(out, cols, ref, title)
    fig_torques(out, task, cols, ref, title)
    fig_currents(out, task, cols, ref, plan, title)
    fig_voltages(out, task, cols, header, volts, title)
    return [out / f for f in FIGURES]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir", help="scara-plan's OUTDIR")
    ap.add_argument("--task", help="TASK.json (default: tools/tasks/<plan.json task>.json)")
    args = ap.parse_args(argv)
    for path in plot_plan(args.outdir, args.task):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
