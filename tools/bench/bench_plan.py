#!/usr/bin/env python3
"""Planner benchmark (prints only; not a test). Run by `make bench`, or directly:

    .venv/bin/python tools/bench/bench_plan.py [--quick]

1. scara-plan, methods auto and thesis, on thesis_spiral and thesis_spiral_torque: t_f and
   wall time (the process, measured here, and the planner's own wall_s from plan.json).
2. toppra (TOPP-RA, second order: torque and velocity limits only) on thesis_spiral_torque as
   a peer, with N = 5000 grid intervals: the path is toppra's SplineInterpolator through the
   joint path q(gamma) of scara_ref.model sampled at PATH_SAMPLES points, the dynamics
   scara_ref's M(q) qdd + c(q, qd) in a JointTorqueConstraint with the task's Coulomb
   friction as toppra's dry-friction term fs_coef * sign(q'(s)) (the task smooths it with
   tanh(qd / 0.02), i.e. the same 0.62 / 0.17 N m away from qd = 0; there is no viscous
   friction or contact in this task), torque limits N Kt I_max = [20, 7.5] N m, and a
   JointVelocityConstraint of [1.5, 2.0] rad/s. Then t_f and wall ratios auto / toppra, in
   the same run. toppra's profile is also evaluated with scara_ref's model (tanh friction)
   at its grid points, to show how well it keeps the limits it was given.
3. Refinement of auto on thesis_spiral: --control-points K = 20, 30, 40, 60, 80 (and the
   default, read from the size of the default run's profile), t_f and wall per level, one run
   at the finest K on a finer --grid, and the optimum estimated by extrapolation in 1/K:
   t_f(K) = t_f_inf + C K^-p, with p and t_f_inf solved from the three finest levels (three
   equations, three unknowns; least squares over all levels if those are not monotone).

4. Old and new side by side (--old REV, default OLD_REV: the planner before the projected model
   and the phase-plane start): REV's scara-plan is built from `git archive` into
   build/bench/old-COMMIT, then per shipped task (with --corpus also every corpus task) both
   plan alternately, best of BEST_OF wall times each, t_f and the ratio, and the largest t_f
   increase, and the SLSQP evaluations of each; with --callgrind also the instruction counts of
   both on every shipped task (valgrind --tool=callgrind, the figure that does not depend on the
   machine's load). An old planner from before the tasks' headroom fields (OLD_REV is one) plans
   the tasks as they are, with the full limits, and the new one their copies with both
   headrooms 0: like for like.
5. The gap sweep: `scara-plan --gap` (t_f at the default's K, 4/3 K and 5/3 K, K = 60 or the
   automatic count, and t_f(K) = t_f_inf + C K^-p)
   on every shipped and corpus task (tests/data/tasks/good), the gap of the default to its own
   extrapolation, and the worst.

--headroom H runs every section on copies of the tasks with planner.u_headroom = i_headroom = H
(H = 0: the limits themselves, as before the loop headroom existed and as toppra is given them;
a revision older than the headroom fields rejects such a copy).

Everything takes ~5-10 minutes (--quick: sections 1, 2 and 4 only).
"""

import argparse
import json
import re
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PLAN = ROOT / "build" / "bin" / "scara-plan"
TASKS = ROOT / "tools" / "tasks"
try:
    from scara_ref.model import Model
    from scara_ref.task import load_task
except ImportError:  # not installed into the venv: use the source tree
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref.model import Model
    from scara_ref.task import load_task

TOPPRA_N = 5000  # grid intervals (5001 gridpoints)
OLD_REV = "b4c4fe2"  # the planner before issue 9 (scara_eval in its loops, smoothstep start)
BEST_OF = 3
CORPUS = ROOT / "tests" / "data" / "tasks" / "good"
# scara-plan --gap's line (tools/cli/scara_plan.c)
GAP_LINE = re.compile(r"gap ([+-][\d.]+) % to t_f\(K -> inf\) = ([\d.]+) s \(K = (\d+), (\d+), (\d+): "
                      r"t_f = ([\d.]+), ([\d.]+), ([\d.]+) s; (.*)\)")
PATH_SAMPLES = 4001  # points of q(gamma) for the spline
LEVELS = (20, 30, 40, 60, 80)
PLAN_TIMEOUT = 300
HEADROOM = None  # --headroom: the planner.u_headroom / i_headroom every task is run with (None: its own)
HEADROOM_DIR = None  # where the copies are written


def task_file(task):
    """The file to plan: tools/tasks/TASK.json or the path given, or its copy with --headroom."""
    src = Path(task) if isinstance(task, Path) else TASKS / f"{task}.json"
    if HEADROOM is None:
        return src
    doc = json.loads(src.read_text())
    doc.setdefault("planner", {}).update({"u_headroom": HEADROOM, "i_headroom": HEADROOM})
    dst = HEADROOM_DIR / f"{src.parent.name}_{src.name}"
    dst.write_text(json.dumps(doc))
    return dst


def run_plan(task, outdir, *args):
    """(plan.json dict or None, wall seconds of the process, stderr's last line)."""
    t0 = time.perf_counter()
    proc = subprocess.run([str(PLAN), str(task_file(task)), "-o", str(outdir), "--quiet",
                           *map(str, args)], capture_output=True, text=True, timeout=PLAN_TIMEOUT)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        msg = (proc.stderr.strip().splitlines() or [""])[-1]
        return None, wall, f"exit {proc.returncode}: {msg}"
    return json.loads((Path(outdir) / "plan.json").read_text()), wall, ""


def section(title):
    print(f"\n== {title} " + "=" * max(0, 86 - len(title)))


# ---- 1. scara-plan ------------------------------------------------------------------------


def bench_methods(tmp):
    section("scara-plan: auto and thesis")
    print(f"{'task':22s} {'method':7s} {'t_f [s]':>10s} {'wall [s]':>9s} {'wall_s':>8s} {'iters':>6s} "
          f"{'worst dense':>11s}")
    results = {}
    for task in ("thesis_spiral", "thesis_spiral_torque"):
        for method in ("auto", "thesis"):
            plan, wall, err = run_plan(task, tmp / f"{task}_{method}", "--method", method)
            results[(task, method)] = (plan, wall)
            if plan is None:
                print(f"{task:22s} {method:7s} {'FAILED':>10s} {wall:9.2f}   {err}")
                continue
            print(f"{task:22s} {method:7s} {plan['tf']:10.5f} {wall:9.2f} {plan['wall_s']:8.2f} "
                  f"{plan['iterations']:6d} {100 * plan['max_violation_dense']:+10.4f}%")
    for task in ("thesis_spiral", "thesis_spiral_torque"):
        a, t = results[(task, "auto")][0], results[(task, "thesis")][0]
        if a and t:
            print(f"{task}: t_f thesis / auto = {t['tf'] / a['tf']:.3f}")
    return results


# ---- 2. toppra ----------------------------------------------------------------------------


def bench_toppra(auto_plan, auto_wall):
    section(f"toppra on thesis_spiral_torque (N = {TOPPRA_N} intervals)")
    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError as err:
        print(f"toppra not available ({err}): `.venv/bin/pip install toppra`")
        return
    import logging

    logging.getLogger("toppra").setLevel(logging.WARNING)
    task = load_task(TASKS / "thesis_spiral_torque.json")
    model = Model(task)
    robot, m = task.robot, task.motors
    assert not np.any(robot.viscous) and task.contact.model == "none", "the peer model needs these"
    tau_max = m.gear * m.Kt * m.I_max
    qd_max = task.limits.qd_max
    gf = task.path.gamma_f

    def inv_dyn(q, qd, qdd):
        q, qd, qdd = (np.asarray(v, float)[None, :] for v in (q, qd, qdd))
        return (np.einsum("nij,nj->ni", model.mass(q), qdd) + model.bias(q, qd) + model.gravity(q))[0]

    t0 = time.perf_counter()
    ss = np.linspace(0.0, gf, PATH_SAMPLES)
    qs = model.joint_path(ss)[0]
    t_path = time.perf_counter() - t0
    t1 = time.perf_counter()
    path = ta.SplineInterpolator(ss, qs)
    pc_vel = constraint.JointVelocityConstraint(np.column_stack([-qd_max, qd_max]))
    pc_tau = constraint.JointTorqueConstraint(inv_dyn, np.column_stack([-tau_max, tau_max]), robot.coulomb,
                                              discretization_scheme=constraint.DiscretizationType.Interpolation)
    grid = np.linspace(0.0, gf, TOPPRA_N + 1)
    instance = algo.TOPPRA([pc_vel, pc_tau], path, gridpoints=grid, solver_wrapper="seidel")
    sdd, sd, _ = instance.compute_parameterization(0, 0)
    t_solve = time.perf_counter() - t1
    if sd is None:
        print("toppra: infeasible / failed")
        return
    traj = instance.compute_trajectory(0, 0)
    # t_f from the grid: each interval at constant sdd, ds = (sd_i + sd_i+1) / 2 dt
    dt = 2 * np.diff(grid) / np.maximum(sd[1:] + sd[:-1], 1e-300)
    tf = float(np.sum(dt))
    print(f"path: {PATH_SAMPLES} samples of q(gamma) from scara_ref ({t_path:.2f} s), SplineInterpolator")
    print(f"torque limits {tau_max.round(4).tolist()} N m, dry friction fs = {robot.coulomb.tolist()} N m, "
          f"velocity limits {qd_max.tolist()} rad/s, solver seidel, Interpolation discretisation")
    print(f"toppra: t_f = {tf:.5f} s (trajectory duration {traj.duration:.5f} s), wall {t_solve:.3f} s "
          f"(+ {t_path:.2f} s for the path samples)")
    # its profile, on our model (tanh friction), at the grid points
    g_dd = np.append(sdd, sdd[-1])
    ev = model.evaluate(grid, sd, g_dd, np.zeros_like(grid))
    ratio = np.abs(ev["tau"]) / tau_max
    slow = np.abs(ev["qd"]) < 3 * robot.smoothing  # where tanh(qd / eps) differs from sign(qd)
    away = np.where(slow, 0.0, ratio).max(axis=0)
    near = np.where(slow, ratio, 0.0).max(axis=0)
    qd_ratio = np.max(np.abs(ev["qd"]) / qd_max, axis=0)
    print("toppra's profile on scara_ref's model (tanh friction) at its grid points: max |tau| / limit "
          f"{np.round(away, 5).tolist()} where |qd| >= 3 eps, {np.round(near, 5).tolist()} where |qd| < 3 eps "
          f"(velocity reversals: toppra's sign() friction jumps by 2 fs there); max |qd| / limit "
          f"{np.round(qd_ratio, 5).tolist()}")
    if auto_plan is not None:
        print(f"auto (scara-plan): t_f = {auto_plan['tf']:.5f} s, wall {auto_wall:.2f} s "
              f"(its own wall_s {auto_plan['wall_s']:.2f} s)")
        print(f"ratio auto / toppra: t_f {auto_plan['tf'] / tf:.4f}, wall {auto_wall / t_solve:.2f} "
              f"(with toppra's path sampling: {auto_wall / (t_solve + t_path):.2f})")
        print("  (toppra is second order: acceleration jumps, torque steps; scara-plan's profile is C3 with "
              "gamma_d = gamma_dd = gamma_ddd = 0 at both ends, so its t_f cannot reach toppra's)")
    return tf, t_solve


# ---- 3. refinement ------------------------------------------------------------------------


def extrapolate(ks, tfs):
    """Model tf(K) = tf_inf + C K^-p. Returns (tf_inf, C, p, how)."""
    ks, tfs = np.asarray(ks, float), np.asarray(tfs, float)
    if len(ks) >= 3:
        k3, t3 = ks[-3:], tfs[-3:]
        d1, d2 = t3[0] - t3[1], t3[1] - t3[2]
        if d1 > 0 and d2 > 0 and d1 > d2 * 1e-9:
            ratio = d1 / d2

            def f(p):
                return (k3[0] ** -p - k3[1] ** -p) / (k3[1] ** -p - k3[2] ** -p) - ratio

            lo, hi = 0.05, 12.0
            if f(lo) * f(hi) < 0:
                for _ in range(200):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
                p = 0.5 * (lo + hi)
                C = d2 / (k3[1] ** -p - k3[2] ** -p)
                return t3[2] - C * k3[2] ** -p, C, p, f"three finest levels K = {k3.astype(int).tolist()}"
    # fallback: least squares over all levels with p on a grid
    best = None
    for p in np.linspace(0.25, 8, 311):
        A = np.column_stack([np.ones_like(ks), ks**-p])
        coef, *_ = np.linalg.lstsq(A, tfs, rcond=None)
        res = float(np.sum((A @ coef - tfs) ** 2))
        if best is None or res < best[0]:
            best = (res, coef[0], coef[1], p)
    return best[1], best[2], best[3], "least squares over all levels (the finest three are not monotone)"


def bench_refinement(tmp, extra_grid, default_k):
    section("refinement of auto on thesis_spiral (--control-points K)")
    levels = sorted(set(LEVELS) | ({default_k} if default_k else set()))
    print(f"{'K':>4s} {'grid':>6s} {'t_f [s]':>11s} {'wall [s]':>9s} {'iters':>6s} {'worst dense':>11s}")
    rows = []
    for k in levels:
        plan, wall, err = run_plan("thesis_spiral", tmp / f"refine_{k}", "--control-points", k)
        if plan is None:
            print(f"{k:4d} {'':6s} {'FAILED':>11s} {wall:9.2f}  {err}")
            continue
        rows.append((k, plan["tf"], wall))
        print(f"{k:4d} {plan['grid']:6d} {plan['tf']:11.6f} {wall:9.2f} {plan['iterations']:6d} "
              f"{100 * plan['max_violation_dense']:+10.4f}%")
    if extra_grid:
        plan, wall, err = run_plan("thesis_spiral", tmp / "refine_grid", "--control-points", levels[-1],
                                   "--grid", extra_grid)
        if plan is None:
            print(f"{levels[-1]:4d} {extra_grid:6d} {'FAILED':>11s} {wall:9.2f}  {err}")
        else:
            print(f"{levels[-1]:4d} {plan['grid']:6d} {plan['tf']:11.6f} {wall:9.2f} {plan['iterations']:6d} "
                  f"{100 * plan['max_violation_dense']:+10.4f}%   (finer optimisation grid: its effect on t_f)")
    if len(rows) < 3:
        print("too few levels converged to extrapolate")
        return
    ks, tfs = [r[0] for r in rows], [r[1] for r in rows]
    mono = all(a >= b for a, b in zip(tfs, tfs[1:]))
    tf_inf, C, p, how = extrapolate(ks, tfs)
    print(f"model: t_f(K) = t_f_inf + C K^-p, fitted on the {how}")
    print(f"  t_f_inf = {tf_inf:.6f} s, C = {C:.4g}, p = {p:.2f}; t_f non-increasing in K: {'yes' if mono else 'NO'}")
    if default_k in ks:
        tf_def = tfs[ks.index(default_k)]
        print(f"  default K = {default_k}: t_f = {tf_def:.6f} s, gap to the extrapolated optimum "
              f"{tf_def - tf_inf:+.6f} s ({100 * (tf_def / tf_inf - 1):+.3f} %)")
    print(f"  finest K = {ks[-1]}: gap {100 * (tfs[-1] / tf_inf - 1):+.3f} %")
    if not mono:
        print("  (t_f is not monotone in K: the levels are local optima of a non-convex problem, so the "
              "extrapolation is only indicative)")


# ---- 4. old and new side by side ----------------------------------------------------------


def build_old(rev):
    """scara-plan of git revision rev, built once into build/bench/old-<its commit>; its path or None."""
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], capture_output=True,
                                text=True, check=True).stdout.strip()
    except subprocess.CalledProcessError as err:
        print(f"unknown revision {rev}: {err}")
        return None
    where = ROOT / "build" / "bench" / f"old-{commit}"
    binary = where / "build" / "bin" / "scara-plan"
    if binary.exists():
        return binary
    where.mkdir(parents=True, exist_ok=True)
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
        subprocess.run(["make", "-s", "-C", str(where), "build/bin/scara-plan"], capture_output=True, check=True,
                       timeout=900)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, FileNotFoundError) as err:
        print(f"could not build {rev}: {err}")
        return None
    return binary


def plan_with(binary, path, outdir, *args):
    t0 = time.perf_counter()
    proc = subprocess.run([str(binary), str(path), "-o", str(outdir), "--quiet", *map(str, args)],
                          capture_output=True, text=True, timeout=PLAN_TIMEOUT)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        return None, wall
    return json.loads((Path(outdir) / "plan.json").read_text()), wall


def instructions(binary, path, outdir):
    """Instructions executed by one plan (callgrind), or None without valgrind."""
    Path(outdir).mkdir(parents=True, exist_ok=True)
    out = Path(outdir) / "callgrind.out"
    try:
        proc = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(binary),
                               str(path), "-o", str(outdir), "--quiet"], capture_output=True, text=True,
                              timeout=1800)
    except FileNotFoundError:
        return None
    for line in proc.stderr.splitlines():
        if "refs:" in line:
            return int(line.split()[-1].replace(",", ""))
    return None


def bench_old_new(tmp, rev, callgrind, corpus):
    section(f"old ({rev}) and new side by side: best of {BEST_OF}, alternating")
    old = build_old(rev)
    if old is None:
        return
    probe, _ = plan_with(old, TASKS / "arc.json", tmp / "probe")
    # an old planner from before the tasks' headroom fields plans with the full limits (and
    # refuses the fields): the new one then plans the copies with both headrooms 0, like for like
    before_headroom = HEADROOM is None and probe is not None and "headroom" not in probe
    if before_headroom:
        print(f"{rev} predates planner.u_headroom / i_headroom: new planned with both 0, old on the tasks as they are")
    print(f"{'task':32s} {'t_f old':>9s} {'t_f new':>9s} {'d t_f':>8s} {'wall old':>9s} {'wall new':>9s} "
          f"{'old/new':>8s} {'planner old/new':>16s}")
    files = sorted(TASKS.glob("*.json")) + (sorted(CORPUS.glob("*.json")) if corpus else [])
    worst = (None, -np.inf)
    evals = {"old": 0, "new": 0}
    def paths_of(src):
        """{"old": file, "new": file} of one task."""
        global HEADROOM
        if not before_headroom:
            return {"old": task_file(src), "new": task_file(src)}
        HEADROOM = 0.0
        new = task_file(src)
        HEADROOM = None
        return {"old": src, "new": new}

    for src in files:
        paths = paths_of(src)
        best = {"old": (None, np.inf, np.inf), "new": (None, np.inf, np.inf)}
        for _ in range(BEST_OF):
            for name, binary in (("old", old), ("new", PLAN)):
                plan, wall = plan_with(binary, paths[name], tmp / f"on_{name}")
                if plan is not None and wall < best[name][1]:
                    best[name] = (plan, wall, min(best[name][2], plan["wall_s"]))
        po, pn = best["old"][0], best["new"][0]
        if po is None or pn is None:
            print(f"{src.stem:32s} {'FAILED' if po is None else po['tf']:>9} {'FAILED' if pn is None else pn['tf']:>9}")
            continue
        for name, plan in (("old", po), ("new", pn)):
            evals[name] += sum(r["evaluations"] for r in plan.get("nlopt", {}).get("runs", []))
        d_tf = 100 * (pn["tf"] / po["tf"] - 1)
        if d_tf > worst[1]:
            worst = (src.stem, d_tf)
        print(f"{src.stem:32s} {po['tf']:9.5f} {pn['tf']:9.5f} {d_tf:+7.3f}% "
              f"{best['old'][1]:9.3f} {best['new'][1]:9.3f} {best['old'][1] / best['new'][1]:8.2f} "
              f"{best['old'][2] / best['new'][2]:16.2f}")
    print(f"largest t_f increase new vs old: {worst[1]:+.3f} % ({worst[0]})")
    print(f"SLSQP evaluations over these tasks (plan.json nlopt runs): old {evals['old']}, new {evals['new']}")
    if callgrind:
        for task in sorted(TASKS.glob("*.json")):
            paths = paths_of(task)
            io, inew = instructions(old, paths["old"], tmp / "cg_old"), instructions(PLAN, paths["new"], tmp / "cg_new")
            if io and inew:
                print(f"{task.stem} instructions (callgrind, the whole scara-plan process): old {io / 1e9:.3f} G, "
                      f"new {inew / 1e9:.3f} G, ratio {io / inew:.2f}")


# ---- 5. the gap sweep ---------------------------------------------------------------------


def bench_gap_sweep(tmp):
    section("gap of the default (K coefficients, 60 or the automatic count) to its own K -> infinity "
            "extrapolation, every shipped and corpus task")
    files = sorted(TASKS.glob("*.json")) + sorted(CORPUS.glob("*.json"))
    worst = (None, -np.inf)
    print(f"{'task':32s} {'K':>4s} {'t_f(K)':>9s} {'t_f(4K/3)':>9s} {'t_f(5K/3)':>9s} {'t_f inf':>9s} {'gap':>8s}  fit")
    for src in files:
        proc = subprocess.run([str(PLAN), str(task_file(src)), "-o", str(tmp / "gap"), "--quiet", "--gap"],
                              capture_output=True, text=True, timeout=3 * PLAN_TIMEOUT)
        line = next((ln for ln in proc.stdout.splitlines() if ": gap " in ln), None)
        if proc.returncode != 0 or line is None:
            msg = (proc.stderr.strip().splitlines() or [""])[-1]
            print(f"{src.stem:32s} {'not planned':>9s}  ({msg})")
            continue
        m = GAP_LINE.search(line)
        gap, tf_inf, tfs = float(m.group(1)), float(m.group(2)), [float(m.group(k)) for k in (6, 7, 8)]
        fit = ("power law" if m.group(9) == "power law" else
               "infimum (joint speeds alone)" if m.group(9).startswith("joint speeds alone") else "shortest level")
        print(f"{src.stem:32s} {int(m.group(3)):4d} {tfs[0]:9.5f} {tfs[1]:9.5f} {tfs[2]:9.5f} {tf_inf:9.5f} "
              f"{gap:+7.3f}%  {fit}")
        if gap > worst[1]:
            worst = (src.stem, gap)
    print(f"worst gap: {worst[1]:+.3f} % ({worst[0]})")


def main(argv=None):
    ap = argparse.ArgumentParser(description="scara-plan benchmark (prints only)")
    ap.add_argument("--quick", action="store_true", help="skip the refinement study and the gap sweep")
    ap.add_argument("--old", default=OLD_REV, help="the revision to compare with (default %(default)s)")
    ap.add_argument("--callgrind", action="store_true", help="instruction counts of old and new (slow)")
    ap.add_argument("--grid", type=int, default=10000,
                    help="one extra refinement run at the finest K with this --grid (0: none)")
    ap.add_argument("--corpus", action="store_true", help="old and new also on every corpus task")
    ap.add_argument("--headroom", type=float, default=None,
                    help="run every task with planner.u_headroom = i_headroom = this (default: the task's own)")
    ap.add_argument("--only", choices=("methods", "old-new", "refinement", "gap"), default=None,
                    help="run one section only (methods includes toppra)")
    args = ap.parse_args(argv)
    global HEADROOM, HEADROOM_DIR
    HEADROOM = args.headroom
    if not PLAN.exists():
        print(f"{PLAN} missing: run `make all`")
        return 1
    start = time.perf_counter()
    print(f"bench_plan: {PLAN} ({os.cpu_count()} CPUs), runs one at a time")
    with tempfile.TemporaryDirectory(prefix="bench_plan_") as d:
        tmp = Path(d)
        HEADROOM_DIR = tmp
        if HEADROOM is not None:
            print(f"every task with planner.u_headroom = i_headroom = {HEADROOM}")
        want = (lambda name: args.only in (None, name))
        results = {}
        if want("methods") or want("refinement"):
            results = bench_methods(tmp)
        if want("methods"):
            auto_plan, auto_wall = results[("thesis_spiral_torque", "auto")]
            bench_toppra(auto_plan, auto_wall)
        if want("old-new"):
            bench_old_new(tmp, args.old, args.callgrind, args.corpus)
        if not args.quick and want("refinement"):
            default = results[("thesis_spiral", "auto")][0]
            # the default control-point count: the size of the default run's profile
            default_k = len(default["profile"]["coef"]) if default else None
            bench_refinement(tmp, args.grid, default_k)
        if not args.quick and want("gap"):
            bench_gap_sweep(tmp)
    print(f"\nbench_plan: {time.perf_counter() - start:.1f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
