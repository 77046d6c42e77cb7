#!/usr/bin/env python3
"""Figures of a finished plan, as PNGs in OUTDIR/plots/ (after the thesis's figures 5.2-5.12).

    .venv/bin/python tools/plot_plan.py OUTDIR [--task TASK.json]

OUTDIR is scara-plan's output directory (plan.json, trajectory.csv, table.vtab). The task is
found from plan.json's "task" name in tools/tasks/ unless --task is given. q, qd, qdd, U, I
are the trajectory's own columns; torques, their rates, qddd, dI and the tip's motion are
recomputed with scara_ref.model from its gamma columns; the current rate of the held table
(each sample held for a period, as the drive plays it) is integrated here from the table.

Every figure against time has three panels per row: the whole motion, and the first and the
last 30 ms on their own scales (the end transients: the start and stop of the C3 profile,
the table's first and last steps), shaded in the whole-motion panel. Units follow the joint
(rad for a revolute joint; m for the prismatic joint 3 of scara_rrp, in its own row) and the
path parameter (rad for the spiral, m of arc or chord length otherwise). Dashed: a limit;
dotted: the limit plus the plan's acceptance tolerance; the legend, above the panels, gives
each limit's peak use. Writes: path.png, gamma.png, joints.png, tip.png, torques.png,
currents.png (I; dI/dt planned and as the held table makes it), voltages.png (U and the
table's steps), voltage_ends.png (U and the held dI/dt over the first and last 30 ms, large).
"""

import argparse
import json
import math
import io
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
try:
    from scara_ref import plancheck
    from scara_ref.fileio import write_set
    from scara_ref.model import Model
    from scara_ref.task import load_task
    from scara_ref.vtab import read_vtab
except ImportError:  # not installed into the venv: use the source tree
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref import plancheck
    from scara_ref.fileio import write_set
    from scara_ref.model import Model
    from scara_ref.task import load_task
    from scara_ref.vtab import read_vtab

JOINT_COLORS = ("tab:blue", "tab:orange", "tab:green")
LIMIT_STYLE = dict(linestyle="--", linewidth=1.0)
TOL_STYLE = dict(linestyle=":", linewidth=1.0)
END_WINDOW = 0.030  # s: the first and last 30 ms get their own panels
END_SHADE = "0.92"
DPI = 110
UNITS = {  # per joint kind
    "revolute": {"q": "rad", "qd": "rad/s", "qdd": "rad/s²", "qddd": "rad/s³", "tau": "N·m",
                 "tau_dot": "N·m/s"},
    "prismatic": {"q": "m", "qd": "m/s", "qdd": "m/s²", "qddd": "m/s³", "tau": "N", "tau_dot": "N/s"},
}
FIGURES = ("path.png", "gamma.png", "joints.png", "tip.png", "torques.png", "currents.png",
           "voltages.png", "voltage_ends.png")


# ---- data --------------------------------------------------------------------------------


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


def held_current_rate(task, qd_rows, header, volts, sub=6):
    """dI/dt of each armature as the drive makes it: sample k held on [kT, (k+1)T), 0 V after
    the table; L dI/dt = U - R I - Kb N qd with the back-EMF linear between the rows (at kT),
    solved exactly per period from I = 0 at t = 0 (the same model as scara_ref.plancheck's
    held-table check). Returns t (sub + 1 points per period, both ends included, so the
    jump at every boundary shows) and the rate (len(t), n); joints without L or dI_max: NaN."""
    m, n = task.motors, task.robot.n
    T = header["period_ns"] * 1e-9
    N = header["n_samples"]
    s = np.linspace(0.0, T, sub + 1)
    t = (np.arange(N + 1)[:, None] * T + s[None, :]).ravel()
    rate = np.full((len(t), n), np.nan)
    emf = m.Kb * m.gear * qd_rows
    for j in range(n):
        if not m.L[j] > 0:
            continue
        R, L = m.R[j], m.L[j]
        a = R / L
        u = np.append(volts[j, :N], 0.0)
        e = np.append(emf[:, j], emf[-1, j])[: N + 2]
        e = np.pad(e, (0, max(0, N + 2 - len(e))), mode="edge")
        i0, out = 0.0, np.empty((N + 1, sub + 1))
        for k in range(N + 1):
            slope = (e[k + 1] - e[k]) / T
            ip0 = (u[k] - e[k]) / R + slope * L / R**2
            ip1 = (u[k] - e[k + 1]) / R + slope * L / R**2
            out[k] = -slope / R - a * (i0 - ip0) * np.exp(-a * s)
            i0 = ip1 + (i0 - ip0) * math.exp(-a * T)
        rate[:, j] = out.ravel()
    return t, rate


def acceptance_tolerance(plan):
    """Relative tolerance a plan is accepted with beyond a limit: plan.json's if it states one,
    else the independent check's (scara_ref.plancheck.LIMIT_TOL, the same 0.1 %)."""
    tol = plan.get("tolerance")
    return float(tol) if isinstance(tol, (int, float)) else plancheck.LIMIT_TOL


def joint_kinds(task):
    return ["revolute", "revolute"] + (["prismatic"] if task.robot.model == "scara_rrp" else [])


def joint_groups(task):
    """[(kind, [joints])]: the joints that share units, in order."""
    groups = []
    for j, kind in enumerate(joint_kinds(task)[: task.robot.n]):
        if groups and groups[-1][0] == kind:
            groups[-1][1].append(j)
        else:
            groups.append((kind, [j]))
    return groups


def gamma_unit(task):
    return "rad" if task.path.type == "spiral" else "m"


def joint_series(cols, prefix, n):
    return np.column_stack([cols[f"{prefix}{j + 1}"] for j in range(n)])


# ---- layout: rows of [first 30 ms | whole motion | last 30 ms] ----------------------------


class TimeRows:
    """A figure whose rows share time; each row is a whole-motion panel between two narrow
    panels for the ends, each on its own y scale."""

    def __init__(self, n_rows, tf, title, row_height=2.0, width=10.5, tol=None, t_end=None, after=None):
        """tf: the end of the motion; t_end: where the whole-motion panel ends (default tf);
        after: how far past tf the end panel reaches (default a tenth of its window)."""
        self.tf = tf
        self.tol = tol
        self.w = min(END_WINDOW, tf / 4)
        self.t_end = tf if t_end is None else t_end
        self.after = 0.1 * self.w if after is None else after
        self.fig = plt.figure(figsize=(width, 1.2 + row_height * n_rows), layout="constrained")
        gs = self.fig.add_gridspec(n_rows, 3, width_ratios=[1.15, 5, 1.15])
        self.rows = []
        for r in range(n_rows):
            main = self.fig.add_subplot(gs[r, 1], sharex=self.rows[0][1] if self.rows else None)
            start = self.fig.add_subplot(gs[r, 0], sharex=self.rows[0][0] if self.rows else None)
            end = self.fig.add_subplot(gs[r, 2], sharex=self.rows[0][2] if self.rows else None)
            self.rows.append((start, main, end))
        self.fig.suptitle(title, fontsize=11)
        self.limits = [[] for _ in range(n_rows)]  # (value, style) per row

    def axes(self, r):
        return self.rows[r]

    def plot(self, r, t, y, method="plot", ends=None, **kw):
        """Draw on the row's three panels; ends: extra keywords for the two end panels."""
        for i, ax in enumerate(self.rows[r]):
            getattr(ax, method)(t, y, **({**kw, **(ends or {}), "label": None} if i != 1 else kw))

    def limit(self, r, value, color, label, tol=None):
        """Dashed +-value (and dotted +-value (1 + tol)) on all three panels of row r."""
        if value is None or not math.isfinite(value):
            return
        for i, ax in enumerate(self.rows[r]):
            for sgn in (1, -1):
                ax.axhline(sgn * value, color=color, label=label if (i == 1 and sgn == 1) else None,
                           **LIMIT_STYLE)
                if tol is not None:
                    ax.axhline(sgn * value * (1 + tol), color=color, **TOL_STYLE)
        self.limits[r] += [value * (1 + (tol or 0.0)), -value * (1 + (tol or 0.0))]

    def finish_row(self, r, ylabel, ends_share_scale=False):
        """Labels, shading and y ranges of row r. ends_share_scale: the end panels take the
        whole-motion panel's y range (for slow quantities, e.g. positions, that barely move in
        30 ms: their own scale would only magnify rounding)."""
        start, main, end = self.rows[r]
        tf, w = self.tf, self.w
        main.set_ylabel(ylabel)
        main.set_xlim(0.0, self.t_end)
        start.set_xlim(0.0, w)
        end.set_xlim(tf - w, tf + self.after)
        main.axvspan(0.0, w, color=END_SHADE, zorder=0, lw=0)
        main.axvspan(tf - w, tf + self.after, color=END_SHADE, zorder=0, lw=0)
        for ax in (start, end):
            ax.set_facecolor("0.97")
        end.yaxis.tick_right()
        for ax in (start, main, end):
            ax.grid(True, alpha=0.3)
        if ends_share_scale:
            fit_ylim(main, [(0.0, self.t_end)], self.limits[r])
            start.set_ylim(main.get_ylim())
            end.set_ylim(main.get_ylim())
            return
        fit_ylim(start, [(0.0, w)], self.limits[r])
        fit_ylim(main, [(w, tf - w), (tf + self.after, self.t_end)], self.limits[r])
        fit_ylim(end, [(tf - w, tf + self.after)], self.limits[r])

    def close_layout(self):
        """Axis labels, tick formats, end-panel titles and the figure's legend."""
        tf = self.tf
        last = self.rows[-1]
        last[1].set_xlabel("t [s]")
        last[0].set_xlabel("t [ms]")
        last[2].set_xlabel("t − t_f [ms]")
        step = 10e-3 if self.w > 15e-3 else self.w / 3
        ticks = np.arange(0.0, self.w + 1e-12, step)
        for r, (start, main, end) in enumerate(self.rows):
            start.set_xticks(ticks)
            end.set_xticks(tf + (np.array([-self.w, 0.0, self.after]) if self.after > self.w / 2
                                 else np.arange(-self.w, self.after + 1e-12, step)))
            start.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{1e3 * x:.0f}"))
            end.xaxis.set_major_formatter(FuncFormatter(lambda x, _, tf=tf: f"{1e3 * (x - tf):.0f}"))
            if r < len(self.rows) - 1:
                for ax in (start, main, end):
                    ax.tick_params(labelbottom=False)
        self.rows[0][0].set_title(f"first {1e3 * self.w:.0f} ms", fontsize=9)
        self.rows[0][2].set_title(f"last {1e3 * self.w:.0f} ms", fontsize=9)
        legend_outside(self.fig, [ax for row in self.rows for ax in row], tol=self.tol)
        return self.fig


def fit_ylim(ax, spans, limits=()):
    """y range of a panel: its own data over the time spans [(a, b), ...], and the limit lines
    (y values) that lie within twice the data's range of it (a limit far off the data would
    flatten it; the legend still gives its value and use)."""
    ranges = [r for r in (_data_range(ax, a, b) for a, b in spans if b > a) if r[0] is not None]
    if not ranges:
        return
    lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
    rng = max(hi - lo, 1e-12)
    near = [v for v in limits if lo - 2 * rng <= v <= hi + 2 * rng]
    lo, hi = min([lo, *near]), max([hi, *near])
    pad = 0.08 * max(hi - lo, 1e-12)
    ax.set_ylim(lo - pad, hi + pad)


def _data_range(ax, a, b):
    """y range of the lines and collections drawn in ax over a <= x <= b (limit lines are
    horizontal Line2Ds spanning the axes: excluded, they are added by the caller)."""
    lo, hi = math.inf, -math.inf
    for line in ax.get_lines():
        x, y = (np.asarray(v, float) for v in line.get_data())
        if len(x) == 2 and x[0] == 0 and x[1] == 1:  # axhline
            continue
        sel = (x >= a) & (x <= b) & np.isfinite(y)
        if sel.any():
            lo, hi = min(lo, float(y[sel].min())), max(hi, float(y[sel].max()))
    return (None, None) if lo > hi else (lo, hi)


def legend_outside(fig, axes, ncol=None, tol=None):
    """One legend for the figure, below its panels (never over the data); with tol, one grey
    entry for every dotted acceptance line."""
    handles, labels, seen = [], [], set()
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab and not lab.startswith("_") and lab not in seen:
                seen.add(lab)
                handles.append(h)
                labels.append(lab)
    if tol is not None and any(l.get_linestyle() == ":" for ax in axes for l in ax.get_lines()):
        handles.append(plt.Line2D([], [], color="0.3", **TOL_STYLE))
        labels.append(f"limit + {100 * tol:g} % (the plan's acceptance tolerance)")
    if handles:
        fig.legend(handles, labels, loc="outside lower center", fontsize=8,
                   ncol=ncol or min(len(labels), 4), frameon=False)


def png_bytes(fig):
    """The figure as PNG bytes (rendered in memory: nothing is written until the set is)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png")
    return buf.getvalue()


def save_all(figs):
    """Write {path: figure} as one set of PNGs: all new, or all as they were (scara_ref.fileio).
    Returns the paths."""
    write_set([(path, png_bytes(fig)) for path, fig in figs.items()])
    return [Path(p) for p in figs]


def peak_label(name, j, value, unit, peak):
    use = f", peak {100 * peak / value:.2f} %" if value > 0 else ""
    return f"{name}{j + 1} limit {value:g} {unit}{use}"


def per_joint_rows(rows, r, t, y, joints, name, unit, limits=None, tol=None, method="plot", **kw):
    for j in joints:
        rows.plot(r, t, y[:, j], method=method, color=JOINT_COLORS[j], linewidth=1.3,
                  label=f"joint {j + 1}", **kw)
        if limits is not None and math.isfinite(limits[j]):
            rows.limit(r, limits[j], JOINT_COLORS[j],
                       peak_label(name, j, limits[j], unit, float(np.nanmax(np.abs(y[:, j])))), tol)
    rows.finish_row(r, f"{name} [{unit}]")


# ---- figures ------------------------------------------------------------------------------


def fig_path(task, model, cols, ref, title):
    fig, ax = plt.subplots(figsize=(7.6, 6.2), layout="constrained")
    l1, l2 = task.robot.l1, task.robot.l2
    phi = np.linspace(0, 2 * np.pi, 400)
    r_out, r_in = l1 + l2, abs(l1 - l2)
    ax.fill(r_out * np.cos(phi), r_out * np.sin(phi), color="0.93", zorder=0, label="reachable annulus")
    ax.fill(r_in * np.cos(phi), r_in * np.sin(phi), color="white", zorder=0)
    ax.plot(r_out * np.cos(phi), r_out * np.sin(phi), color="0.25", label="reach limits", **LIMIT_STYLE)
    ax.plot(r_in * np.cos(phi), r_in * np.sin(phi), color="0.25", **LIMIT_STYLE)
    gamma = np.linspace(0.0, task.path.gamma_f, 600)
    r = model.path_derivs(gamma)[0]
    ax.plot(r[:, 0], r[:, 1], color="tab:blue", linewidth=2, label="path r(γ)")
    ax.plot(*r[0, :2], "o", color="tab:green", markersize=9, label="start")
    ax.plot(*r[-1, :2], "s", color="tab:red", markersize=9, label="end")
    for k, colr in ((0, "tab:green"), (-1, "tab:red")):  # the arm at start and end
        q1, q2 = cols["q1"][k], cols["q2"][k]
        elbow = np.array([l1 * np.cos(q1), l1 * np.sin(q1)])
        tip = elbow + [l2 * np.cos(q1 + q2), l2 * np.sin(q1 + q2)]
        ax.plot([0, elbow[0], tip[0]], [0, elbow[1], tip[1]], "-", color=colr, alpha=0.5, linewidth=3)
    ax.plot(0, 0, "k+", markersize=10)
    tf = cols["t"][-1]
    for i, frac in enumerate(np.linspace(0.1, 0.9, 9)):  # where the tip is every 10 % of tf
        k = int(np.searchsorted(cols["t"], frac * tf))
        ax.plot(*ref["r"][k, :2], ".", color="k", markersize=5, label="tip at t [s]" if i == 0 else None)
        ax.annotate(f"{cols['t'][k]:.2f}", ref["r"][k, :2], fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    ax.set_title(f"{title}\npath in the plane", fontsize=10)
    return fig


def fig_gamma(cols, task, title):
    t, u = cols["t"], gamma_unit(task)
    rows = TimeRows(4, float(t[-1]), f"{title}: path parameter and its derivatives")
    for r, (key, lab) in enumerate(zip(("gamma", "gamma_d", "gamma_dd", "gamma_ddd"),
                                       (f"γ [{u}]", f"γ̇ [{u}/s]", f"γ̈ [{u}/s²]", f"γ⃛ [{u}/s³]"))):
        rows.plot(r, t, cols[key], color="tab:purple", linewidth=1.3)
        rows.finish_row(r, lab, ends_share_scale=key == "gamma")
    return rows


def fig_joints(task, cols, ref, tol, title):
    t, n, lim = cols["t"], task.robot.n, task.limits
    groups = joint_groups(task)
    rows = TimeRows(4 * len(groups), float(t[-1]), f"{title}: joint motion", row_height=1.75, tol=tol)
    series = (("q", joint_series(cols, "q", n), None), ("qd", joint_series(cols, "qd", n), lim.qd_max),
              ("qdd", joint_series(cols, "qdd", n), lim.qdd_max), ("qddd", ref["qddd"], lim.qddd_max))
    names = {"q": "q", "qd": "q̇", "qdd": "q̈", "qddd": "q⃛"}
    r = 0
    for key, y, limits in series:
        for kind, joints in groups:
            unit = UNITS[kind][key]
            if key == "q":  # a position range: lines at q_min and q_max, not +-
                for j in joints:
                    rows.plot(r, t, y[:, j], color=JOINT_COLORS[j], linewidth=1.3, label=f"joint {j + 1}")
                    for v, side in ((lim.q_min[j], "min"), (lim.q_max[j], "max")):
                        if math.isfinite(v):
                            for i, ax in enumerate(rows.axes(r)):
                                ax.axhline(v, color=JOINT_COLORS[j], label=(f"q{j + 1} {side} {v:g} {unit}"
                                                                            if i == 1 else None), **LIMIT_STYLE)
                            rows.limits[r].append(v)
                rows.finish_row(r, f"q [{unit}]", ends_share_scale=True)
            else:
                per_joint_rows(rows, r, t, y, joints, names[key], unit, limits, tol)
            r += 1
    return rows


def fig_tip(cols, ref, title):
    t = cols["t"]
    rows = TimeRows(3, float(t[-1]), f"{title}: tip motion")
    for r, (key, lab) in enumerate(zip(("r", "tip_v", "tip_a"),
                                       ("position [m]", "velocity [m/s]", "acceleration [m/s²]"))):
        for a, (axis, colr) in enumerate((("x", "tab:blue"), ("y", "tab:red"), ("z", "tab:green"))):
            if axis != "z" or np.any(ref[key][:, 2] != 0):
                rows.plot(r, t, ref[key][:, a], color=colr, linewidth=1.2, label=axis)
        if key != "r":
            rows.plot(r, t, np.linalg.norm(ref[key], axis=1), color="0.4", linewidth=0.9, label="|·|")
        rows.finish_row(r, lab, ends_share_scale=key == "r")
    return rows


def fig_torques(task, cols, ref, tol, title):
    t, m = cols["t"], task.motors
    groups = joint_groups(task)
    rows = TimeRows(2 * len(groups), float(t[-1]), f"{title}: joint torques (limits N·Kt·I_max, N·Kt·dI_max)",
                    tol=tol)
    r = 0
    for key, name, bound in (("tau", "τ", m.I_max * m.gear * m.Kt), ("tau_dot", "τ̇", m.dI_max * m.gear * m.Kt)):
        for kind, joints in groups:
            per_joint_rows(rows, r, t, ref[key], joints, name, UNITS[kind][key], bound, tol)
            r += 1
    return rows


def fig_currents(task, cols, ref, plan, held, tol, title):
    t, n, m = cols["t"], task.robot.n, task.motors
    th, rate = held
    rms = plan.get("peaks", {}).get("I_rms", [None] * n)
    text = ", ".join(f"I_rms{j + 1} = {v:.3f} A" + (f" (limit {m.I_rms_max[j]:g} A)"
                                                     if math.isfinite(m.I_rms_max[j]) else "")
                     for j, v in enumerate(rms) if v is not None)
    rows = TimeRows(2, float(t[-1]), f"{title}: armature currents; İ as the held table makes it (it"
                    " jumps by ΔU/L at every sample)" + (f"\n{text}" if text else ""),
                    row_height=2.6, tol=tol)
    per_joint_rows(rows, 0, t, joint_series(cols, "I", n), range(n), "I", "A", m.I_max, tol)
    for j in range(n):
        rows.plot(1, th, rate[:, j], color=JOINT_COLORS[j], linewidth=0.9, label=f"joint {j + 1}")
        rows.plot(1, t, ref["dI"][:, j], color="0.2", linewidth=0.8, linestyle=(0, (4, 2)),
                  label="İ planned (smooth U)" if j == 0 else None)
        if math.isfinite(m.dI_max[j]):
            rows.limit(1, m.dI_max[j], JOINT_COLORS[j],
                       peak_label("İ", j, m.dI_max[j], "A/s", float(np.nanmax(np.abs(rate[:, j])))), tol)
    rows.finish_row(1, "İ as played [A/s]")
    return rows


def table_steps(rows_or_axes, header, volts, n, r=0):
    """The table as the drive holds it: sample k on [kT, (k+1)T), 0 V after the last."""
    T = header["period_ns"] * 1e-9
    N = header["n_samples"]
    x = np.arange(N + 2) * T
    for j in range(n):
        y = np.append(volts[j], [0.0, 0.0])
        kw = dict(color=JOINT_COLORS[j], linewidth=1.3, label=f"joint {j + 1}")
        if isinstance(rows_or_axes, TimeRows):
            rows_or_axes.plot(r, x, y, method="step", where="post", **kw)
        else:
            for i, ax in enumerate(rows_or_axes):
                ax.step(x, y, where="post", **({**kw, "label": None} if i else kw))


def fig_voltages(task, cols, header, volts, tol, title):
    t, n, m = cols["t"], task.robot.n, task.motors
    U = joint_series(cols, "U", n)
    rows = TimeRows(1, float(t[-1]), f"{title}: motor voltages\n(solid steps: the table as the drive holds"
                    " each sample; dashed: the planned U)", row_height=3.6, tol=tol)
    table_steps(rows, header, volts, n)
    for j in range(n):
        rows.plot(0, t, U[:, j], color="0.2", linewidth=0.6, linestyle=(0, (4, 2)), zorder=3,
                  ends=dict(marker=".", markersize=3), label="U planned (trajectory rows; dots at the ends)"
                  if j == 0 else None)
        if math.isfinite(m.U_max[j]):
            rows.limit(0, m.U_max[j], JOINT_COLORS[j],
                       peak_label("U", j, m.U_max[j], "V", float(np.max(np.abs(volts[j])))), tol)
    rows.finish_row(0, "U [V]")
    return rows


def fig_voltage_ends(task, cols, header, volts, held, tol, title):
    """U and the held dI/dt over the first and last 30 ms, large: every table step shows."""
    t, n, m = cols["t"], task.robot.n, task.motors
    tf = float(t[-1])
    w = min(END_WINDOW, tf / 4)
    th, rate = held
    U = joint_series(cols, "U", n)
    fig, axes = plt.subplots(2, 2, figsize=(10.5, 7.0), sharex="col", layout="constrained")
    windows = ((0.0, w), (tf - w, tf + 0.1 * w))
    table_steps(axes[0], header, volts, n)
    for c, (a, b) in enumerate(windows):
        top, bottom = axes[0][c], axes[1][c]
        for j in range(n):
            top.plot(t, U[:, j], "o", color=JOINT_COLORS[j], markersize=3, mfc="none",
                     label="U planned (trajectory rows)" if c == 0 and j == 0 else None)
            bottom.plot(th, rate[:, j], color=JOINT_COLORS[j], linewidth=1.2)
            for ax, v, name, unit in ((top, m.U_max[j], "U", "V"), (bottom, m.dI_max[j], "İ", "A/s")):
                if math.isfinite(v):
                    for sgn in (1, -1):
                        ax.axhline(sgn * v, color=JOINT_COLORS[j], **LIMIT_STYLE,
                                   label=f"{name}{j + 1} limit {v:g} {unit}" if (c == 0 and sgn > 0) else None)
                        ax.axhline(sgn * v * (1 + tol), color=JOINT_COLORS[j], **TOL_STYLE)
        for ax, lims in ((top, m.U_max), (bottom, m.dI_max)):
            ax.set_xlim(a, b)
            ax.grid(True, alpha=0.3)
            fit_ylim(ax, [(a, b)], [s * v * (1 + tol) for v in lims[:n] if math.isfinite(v) for s in (1, -1)])
        ticks = np.arange(0.0, w + 1e-12, 5e-3)
        bottom.set_xticks(ticks if c == 0 else tf - ticks[::-1])
        top.set_title(("first" if c == 0 else "last") + f" {1e3 * w:.0f} ms", fontsize=9)
    axes[0][0].set_ylabel("U [V]")
    axes[1][0].set_ylabel("İ as played [A/s]")
    axes[1][0].set_xlabel("t [ms]")
    axes[1][1].set_xlabel("t − t_f [ms]")
    axes[1][0].xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{1e3 * x:.0f}"))
    axes[1][1].xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{1e3 * (x - tf):.0f}"))
    fig.suptitle(f"{title}: the ends as the drive plays them\n(steps: the table's samples, 0 V after"
                 " the last; İ: the armature current rate they make)", fontsize=10)
    legend_outside(fig, axes.ravel(), tol=tol)
    return fig


# ---- driver -------------------------------------------------------------------------------


def figures(outdir, task_file=None):
    """Every figure, drawn and not yet saved: {file name: Figure}."""
    plan, task, cols, header, volts = load(outdir, task_file)
    model, ref = derived(task, cols)
    held = held_current_rate(task, ref["qd"], header, volts)
    tol = acceptance_tolerance(plan)
    title = f"{task.name} ({plan.get('method')}, t_f = {plan.get('tf'):.4f} s)"
    figs = {
        "path.png": fig_path(task, model, cols, ref, title),
        "gamma.png": fig_gamma(cols, task, title),
        "joints.png": fig_joints(task, cols, ref, tol, title),
        "tip.png": fig_tip(cols, ref, title),
        "torques.png": fig_torques(task, cols, ref, tol, title),
        "currents.png": fig_currents(task, cols, ref, plan, held, tol, title),
        "voltages.png": fig_voltages(task, cols, header, volts, tol, title),
        "voltage_ends.png": fig_voltage_ends(task, cols, header, volts, held, tol, title),
    }
    return {name: f.close_layout() if isinstance(f, TimeRows) else f for name, f in figs.items()}


def plot_plan(outdir, task_file=None):
    """Write every figure into outdir/plots/ as one set (all new, or all as they were);
    returns their paths."""
    outdir = Path(outdir)
    figs = figures(outdir, task_file)
    out = outdir / "plots"
    try:
        return save_all({out / name: figs[name] for name in FIGURES})
    finally:
        for f in figs.values():
            plt.close(f)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir", help="scara-plan's OUTDIR")
    ap.add_argument("--task", help="TASK.json (default: tools/tasks/<plan.json task>.json)")
    args = ap.parse_args(argv)
    try:
        paths = plot_plan(args.outdir, args.task)
    except OSError as err:  # the figures are one set: none was written
        print(f"plot_plan: {err}: nothing written", file=sys.stderr)
        return 6
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
