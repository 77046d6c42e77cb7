#!/usr/bin/env python3
"""Plot a scara-sim run: plan and simulation overlaid, into PNGs (matplotlib, Agg backend).

    plot_sim.py OUTDIR [--plan TRAJECTORY.csv] [--task TASK.json] [-o PNGDIR]

Reads OUTDIR/sim.csv and OUTDIR/sim.json (the task file is taken from sim.json unless --task
is given) and writes, atomically, into PNGDIR (default OUTDIR):
  sim_tip.png      the path curve, the simulated tip and (with --plan) the planned tip
  sim_joints.png   q, qd, I, U per joint against time, simulation solid, plan dashed
  sim_error.png    distance of the tip from the path curve (and the time-aligned error)
"""

import argparse
import json
import os
import pathlib
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path):
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".tmp.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)


def _read_csv(path):
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: data[name] for name in data.dtype.names}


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
    png.mkdir(parents=True, exist_ok=True)
    n = int(meta["table"]["n_joints"])
    tf = meta["table"]["duration_s"]

    from scara_ref import Model, load_task

    model = Model(load_task(args.task or meta["task_file"]))
    gamma_f = meta["path_distance"]["gamma_f"]
    curve = model.path_derivs(np.linspace(0.0, gamma_f, 2001))[0]
    planar = n == 2

    # tip
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.plot(curve[:, 0], curve[:, 1], color="0.7", lw=4, label="path r(γ)")
    ax.plot(sim["x"], sim["y"], color="C0", lw=1.2, label="simulated tip")
    if plan is not None:
        tip = model.path_derivs(plan["gamma"])[0]
        ax.plot(tip[:, 0], tip[:, 1], "--", color="C1", lw=1, label="planned tip r(γ(t))")
    ax.plot(*curve[0, :2], "o", color="k", ms=4)
    ax.plot(*curve[-1, :2], "s", color="k", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{meta['task']}: max distance to path {meta['path_distance']['max_m'] * 1e3:.4f} mm"
                 + ("" if planar else " (3-D)"))
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    _save(fig, png / "sim_tip.png")

    # joints
    fig, axes = plt.subplots(4, n, figsize=(4.2 * n, 9), sharex=True, squeeze=False)
    for j in range(n):
        for row, (key, unit) in enumerate((("q", "rad"), ("qd", "rad/s"), ("I", "A"), ("U", "V"))):
            ax = axes[row][j]
            if key == "U":
                ax.step(sim["t"], sim[f"U{j + 1}"], where="post", color="C0", lw=0.8, label="table (ZOH)")
            else:
                ax.plot(sim["t"], sim[f"{key}{j + 1}"], color="C0", lw=1, label="simulation")
            name = f"{key}{j + 1}"
            if plan is not None and name in plan:
                ax.plot(plan["t"], plan[name], "--", color="C1", lw=1, label="plan")
            ax.axvline(tf, color="0.6", lw=0.6)
            ax.set_ylabel(f"{name} ({'m' if (key == 'q' and j == 2) else unit})")
            ax.grid(alpha=0.3)
        axes[-1][j].set_xlabel("t (s)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{meta['task']}: joints (plan dashed; grey line: end of table)")
    fig.tight_layout()
    _save(fig, png / "sim_joints.png")

    # errors
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(sim["t"], sim["dist"] * 1e3, color="C0", lw=1, label="distance to path curve")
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
    ax.axhline(meta["verdict"]["tolerance_m"] * 1e3, color="C3", lw=0.8, ls=":", label="tolerance")
    ax.axvline(tf, color="0.6", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("mm")
    ax.set_yscale("symlog", linthresh=1e-4)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(meta["verdict"]["line"], fontsize=8)
    fig.tight_layout()
    _save(fig, png / "sim_error.png")
    print(f"plots: {png / 'sim_tip.png'}, {png / 'sim_joints.png'}, {png / 'sim_error.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
