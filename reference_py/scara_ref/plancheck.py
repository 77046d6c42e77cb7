"""Independent check of a finished plan (the output of build/bin/scara-plan).

    report = check_plan("tools/tasks/thesis_spiral.json", "out/")
    python -m scara_ref.plancheck TASK.json OUTDIR      verdict on stdout, exit 1 on a violation

Everything is recomputed here from the task file and the plan's files, with this package's
own model (model.md §1-§6) and table reader: the C's values in trajectory.csv are compared
with the reference, never used to judge a limit. The motion is taken from the gamma, gamma_d,
gamma_dd, gamma_ddd columns of trajectory.csv (printed with 17 digits, i.e. exact doubles);
plan.json's "profile" is not interpreted (its form belongs to the optimiser).

What is checked (each entry of report["checks"] names one, with its value, bound and margin):

  files     plan.json is "scara-plan/1", status ok, names the task; trajectory.csv has the
            columns t, gamma.., q1.., qd1.., qdd1.., U1.., I1.. and rows at t = k T,
            k = 0..N; table.csv has N rows equal to the table's samples; table.vtab passes
            read_vtab (every rule of lib/vtab/README.md), has period T = planner.table_dt,
            n_joints = n, N samples, and the lsb_uV plan.json states.
  time      (N - 1) T < tf <= N T: the table covers [0, tf] and not a sample more; N = the
            plan's table.samples.
  ends      gamma = 0 and gamma_d = gamma_dd = gamma_ddd = 0 at t = 0; gamma = gamma_f and the
            three derivatives 0 at the last row (t = N T >= tf); gamma_d >= 0 throughout
            (GAMMA_D_TOL), gamma within [0, gamma_f]; for scara2r U = 0 V at both ends.
  state     q, qd, qdd, U, I of trajectory.csv against the reference evaluated at the row's
            gamma columns (STATE_TOL, the error measure of tests/py/test_c_vs_reference.py).
  limits    |U|, |I|, |dI|, |qd|, |qdd|, |qddd|, q_min <= q <= q_max at every row, and the RMS
            current (trapezoid over the rows on [0, tf], the state at tf being the rest state
            of the last row) against the task's limits, from the reference's values.
  table     every sample against the mean of the reference's U over its period (Simpson:
            rows k, k+1 and SUB - 1 Hermite-interpolated points between) within half an LSB
            plus SIMPSON tolerance; the
            played voltage |sample| <= U_max (1 + LIMIT_TOL) + lsb / 2; and the rows resolve
            U (RESOLUTION_LSB), without which neither the comparison nor a zero-order hold of
            one sample per period says much about the planned voltage.
  plan.json the limits it states are the task's; its peaks are at most the limits
            (1 + LIMIT_TOL), and no row exceeds a peak by more than the between-points bound
            below; its I_rms peaks agree with the trapezoid; every "active" span binds
            (>= 99 % of the limit, its own definition) at the rows inside it.

Tolerances, and why:

  LIMIT_TOL = 1e-3 (relative to the limit). The planner accepts a plan only if its worst
    violation on a grid 10x finer than its optimisation grid (spacing in t at most
    h = plan.json "dense_dt_max": tf / dense_grid in the thesis method's time form; the auto
    method's grid is graded in its own coordinate, up to ~4 tf / dense_grid apart near the
    ends) is <= 0.1 % (scara_plan_opts_t.tolerance). The rows at t = k T are in
    general not points of that grid. Between two grid points t_j < t < t_j+1 a C2 function
    exceeds the larger end value by at most h^2/8 max|f''| (linear-interpolation error), so a
    row may show at most
        limit (1 + LIMIT_TOL) + CURVATURE_SAFETY * h^2/8 * max|f''|,
    with |f''| estimated by second differences of the reference values over the rows around
    it (CURVATURE_SAFETY = 4 allows f'' to be larger inside a row interval than the 1 ms
    differences show). With h ~ 60 us this term is ~1e-9 s^2 |f''|: tiny, but it makes the
    bound a bound. A coarser grid cannot show more than the finer one otherwise: sampling
    only lowers a maximum.
  RMS: the trapezoid over the rows has an error estimated from the same trapezoid on every
    second row, |T_h - T_2h|, the larger of the two halves of the rows (the even and the odd
    ones); RMS_SAFETY = 4 times that (in the RMS) is added to LIMIT_TOL.
    Richardson's |T_h - T_2h| / 3 would hold in the asymptotic regime only, and a plan that
    starts or stops within a few periods is not in it at 1 ms (T_4h, T_2h, T_h then scatter
    by more than a factor 4 per halving: measured on the shipped arc task). (The planner's own
    RMS is a trapezoid on its 10x grid, far more accurate than ours.)
  STATE_TOL = 1e-9: the C and the reference compute the same formulas in double (measured
    ~1e-13 of each quantity's range); the CSV prints 12 significant digits (5e-13). Error
    measure |c - p| / max(|p|, 1e-3 max|p|) per column, as in test_c_vs_reference.py. Any
    misread formula shows up as O(1e-3) or more.
  SIMPSON: a sample is quantise((U(t_k) + 4 U(t_k + T/2) + U(t_k+1)) / 6), so it differs from
    the reference's Simpson mean S_k by at most lsb/2 (README's quantisation bound) plus the
    error of S_k itself. U(t_k), U(t_k+1) come from exact rows. The midpoint state is the
    degree-7 Hermite interpolant of gamma through gamma..gamma_ddd at both rows (exact for a
    quintic piece; an interval that contains tf is interpolated from row k to the rest state
    at tf instead, since the motion stops there with a jump in gamma's 4th derivative). Its
    error is measured, not assumed: the same interpolation over two intervals (rows k-1,
    k+1), evaluated at row k, gives the error e2(k) of U at twice the step; the error at the
    step itself is smaller (by 2^5 asymptotically, 2^2 for a C4 profile across a knot), so
    tol_k = SIMPSON_SAFETY * 4/6 * max(e2(k), e2(k+1)) + STATE_TOL * max|U| bounds the error
    of S_k (4/6 the midpoint's weight) with a safety factor of SIMPSON_SAFETY = 1 on top of
    the >= 4x that the halving gives.
  RESOLUTION_LSB = 50: the measured interpolation error e2 of U (above) must stay below
    50 LSB (50 mV at the usual 1 mV step, 0.25 % of a 20 V supply) at every row. Where it does
    not, U changes within one period by far more than the table's step: the SIMPSON tolerance
    there is no longer an LSB-level check, the 3-point rule is no longer the period's mean, and
    the drive's zero-order hold plays something else than the plan. Smooth plans show ~1e-8 V
    (1e-3 V at the C4 knots of a B-spline in time); a motion that starts or stops within a
    few periods shows 0.1-1 V.
  PRINT_REL = 5e-9: plan.json prints with %.9g; its peaks and RMS are compared with that slack.
  GAMMA_D_TOL = 1e-9 * max gamma_d: gamma_d >= 0 up to rounding (the planner imposes it).
  END_TOL = 1e-12 (relative to gamma_f, max gamma_d, ..): the end values are printed exactly.
"""

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from .model import Model
from .task import load_task
from .vtab import VtabError, read_vtab

FORMAT = "scara-plan/1"
LIMIT_TOL = 1e-3
CURVATURE_SAFETY = 4.0
RMS_SAFETY = 4.0
STATE_TOL = 1e-9
SIMPSON_SAFETY = 1.0
SUB = 8  # sub-intervals of the planner's composite Simpson mean (tools/cli/scara_plan.c)
GAMMA_D_TOL = 1e-9
END_TOL = 1e-12
PRINT_REL = 5e-9  # plan.json prints its numbers with %.9g: half a unit in the 9th digit
RESOLUTION_LSB = 50.0
BINDING = 0.99  # plan.json "active": value within 1 % of the limit on the check grid

# (report name, model key, task attribute) of the pointwise limits, in plan.json's order
POINT_LIMITS = (("U", "U", ("motors", "U_max")), ("I", "I", ("motors", "I_max")),
                ("dI", "dI", ("motors", "dI_max")), ("qd", "qd", ("limits", "qd_max")),
                ("qdd", "qdd", ("limits", "qdd_max")), ("qddd", "qddd", ("limits", "qddd_max")))
STATE_COLUMNS = ("q", "qd", "qdd", "U", "I")


def _bound(task, name, section, attr):
    """The limit the plan must meet: the task's, less the headroom the task leaves to the
    drive's loop for U and I (planner.u_headroom, planner.i_headroom; tools/tasks/README.md)."""
    b = np.asarray(getattr(getattr(task, section), attr), dtype=float)
    share = {"U": task.planner.u_headroom, "I": task.planner.i_headroom}.get(name, 0.0)
    return b * (1.0 - share)


class PlanFilesError(ValueError):
    """A plan directory that cannot be read at all (a missing or malformed file)."""


# ---- reading -------------------------------------------------------------------------------


def _read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise PlanFilesError(f"{path}: empty")
    header = [h.strip() for h in rows[0]]
    body = [r for r in rows[1:] if r]
    try:
        data = np.array(body, dtype=float) if body else np.zeros((0, len(header)))
    except ValueError as err:
        raise PlanFilesError(f"{path}: not numeric: {err}") from None
    if data.ndim != 2 or data.shape[1] != len(header):
        raise PlanFilesError(f"{path}: rows do not have {len(header)} columns")
    return header, data


def read_plan(outdir):
    """plan.json (dict), trajectory.csv and table.csv ((header, array) each), table.vtab
    ((header, int16 samples) or the VtabError)."""
    outdir = Path(outdir)
    missing = [n for n in ("plan.json", "trajectory.csv", "table.csv", "table.vtab")
               if not (outdir / n).is_file()]
    if missing:
        raise PlanFilesError(f"{outdir}: missing {', '.join(missing)}")
    try:
        plan = json.loads((outdir / "plan.json").read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise PlanFilesError(f"{outdir / 'plan.json'}: not JSON: {err}") from None
    traj = _read_csv(outdir / "trajectory.csv")
    table_csv = _read_csv(outdir / "table.csv")
    try:
        vtab = read_vtab(outdir / "table.vtab")
    except VtabError as err:
        vtab = err
    return plan, traj, table_csv, vtab


# ---- numerics ------------------------------------------------------------------------------


def _hermite_inverse(m):
    """Inverse of A with A @ c = (p, p', .., p^(m-1) at u = 0, then at u = 1) for the
    polynomial p(u) = sum c_i u^i of degree 2m - 1."""
    A = np.zeros((2 * m, 2 * m))
    for end, u in enumerate((0.0, 1.0)):
        for d in range(m):
            for i in range(d, 2 * m):
                A[m * end + d, i] = math.perm(i, d) * u ** (i - d)
    return np.linalg.inv(A)


_HERMITE_INV = {m: _hermite_inverse(m) for m in (3, 4)}


def _hermite(ya, yb, h, u, m, orders):
    """Derivatives `orders` (w.r.t. t) at t_a + u h of the degree 2m-1 Hermite interpolant
    through y, y', .., y^(m-1) given at t_a (ya, (k, m)) and t_a + h (yb)."""
    scale = h[:, None] ** np.arange(m)  # d/du = h d/dt
    c = np.hstack([ya * scale, yb * scale]) @ _HERMITE_INV[m].T  # monomial coefficients in u
    out = np.zeros((len(ya), len(orders)))
    for n, d in enumerate(orders):
        for i in range(d, 2 * m):
            out[:, n] += math.perm(i, d) * c[:, i] * u ** (i - d)
        out[:, n] /= h**d
    return out


def hermite_state(xa, xb, h, u):
    """(gamma, gamma_d, gamma_dd, gamma_ddd) at t_a + u h from the states xa at t_a and xb at
    t_a + h (arrays (k, 4); h, u broadcast over k). gamma from the degree-7 Hermite interpolant
    of gamma (all eight values); the derivatives from the degree-5 Hermite interpolant of
    gamma_d through gamma_d, gamma_dd, gamma_ddd at both ends, without the gamma values:
    gamma carries rounding of ~1 ulp of gamma_f (~1e-15), which the degree-7 interpolant's
    third derivative would amplify by ~840 / h^3 (~1e-3 rad/s^3 at h = 1 ms), whereas the
    rounding of gamma_d is amplified by only ~1 / h^2. Both are exact for a quintic gamma."""
    xa, xb = np.atleast_2d(xa).astype(float), np.atleast_2d(xb).astype(float)
    h = np.broadcast_to(np.asarray(h, float), (len(xa),)).copy()
    u = np.broadcast_to(np.asarray(u, float), (len(xa),)).copy()
    shift = np.zeros_like(xa)
    shift[:, 0] = xa[:, 0]
    g = _hermite(xa - shift, xb - shift, h, u, 4, (0,))[:, 0] + xa[:, 0]
    d = _hermite(xa[:, 1:], xb[:, 1:], h, u, 3, (0, 1, 2))
    return np.column_stack([g, d])


def trapezoid(t, y):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _local_max(a, width=2):
    """max of |a| over a window of +-width samples."""
    a = np.abs(a)
    out = a.copy()
    for s in range(1, width + 1):
        out[s:] = np.maximum(out[s:], a[:-s])
        out[:-s] = np.maximum(out[:-s], a[s:])
    return out


def _second_diff(f, dt):
    """|f''| per row from second differences (ends: the neighbour's value), shape of f."""
    d2 = np.zeros_like(f)
    if len(f) >= 3:
        d2[1:-1] = np.abs(f[2:] - 2 * f[1:-1] + f[:-2]) / dt**2
        d2[0], d2[-1] = d2[1], d2[-2]
    return d2


def _rel_err(c, p):
    """Error measure of test_c_vs_reference.py: |c - p| / max(|p|, 1e-3 max|p|)."""
    floor = 1e-3 * max(float(np.max(np.abs(p), initial=0.0)), 1e-300)
    e = np.abs(c - p) / np.maximum(np.abs(p), floor)
    return e


# ---- the check -----------------------------------------------------------------------------


class _Report:
    def __init__(self):
        self.checks = []

    def add(self, group, name, ok, value=None, bound=None, joint=None, where=None, detail="",
            severity="error"):
        entry = {"group": group, "name": name, "joint": joint, "ok": bool(ok), "severity": severity,
                 "value": None if value is None else float(value),
                 "bound": None if bound is None else float(bound),
                 "where": None if where is None else float(where), "detail": detail}
        self.checks.append(entry)
        return entry

    def limit(self, group, name, values, bound, tol, t, joint):
        """max |values| against bound + tol (tol per row or scalar)."""
        excess = np.abs(values) - (bound + tol)
        k = int(np.argmax(excess))
        worst = int(np.argmax(np.abs(values)))
        e = self.add(group, name, excess[k] <= 0, np.abs(values)[worst], bound, joint, t[worst],
                     f"max |{name}| {np.abs(values)[worst]:.6g} at t = {t[worst]:.4f} s, limit "
                     f"{bound:.6g} ({100 * (np.abs(values)[worst] / bound - 1):+.3f} %)")
        if excess[k] > 0:
            e["detail"] += f"; beyond limit + tolerance by {excess[k]:.3g} at t = {t[k]:.4f} s"
        return e


def check_plan(task_file, outdir):
    """Check the plan in outdir (scara-plan's four files) against task_file; returns a report:

        {"ok": bool, "task": name, "outdir": str, "tf": s, "n_samples": N,
         "checks": [{"group", "name", "joint", "ok", "value", "bound", "where", "detail"}],
         "violations": [the checks that failed], "warnings": [failed checks of severity
         "warning", which do not make "ok" false], "tolerances": {...}, "info": {...}}

    Severity: every check is an error except "rows resolve U", a warning: it says that the
    table check could not be made to LSB precision there (and that a zero-order hold cannot
    play the planned voltage), not that a sample or a limit is wrong.

    Raises PlanFilesError only if the files cannot be read at all; everything else, an
    invalid table included, is a failed check."""
    task = load_task(task_file)
    model = Model(task)
    n = task.robot.n
    plan, (thead, traj), (chead, table_csv), vtab = read_plan(outdir)
    rep = _Report()
    info = {}

    # -- files -------------------------------------------------------------------------------
    rep.add("files", "plan.json format", plan.get("format") == FORMAT, detail=f"{plan.get('format')!r}")
    rep.add("files", "plan.json status", plan.get("status") == "ok", detail=f"{plan.get('status')!r}")
    rep.add("files", "plan.json task", plan.get("task") == task.name,
            detail=f"{plan.get('task')!r} vs {task.name!r}")
    want = ["t", "gamma", "gamma_d", "gamma_dd", "gamma_ddd"] + [
        f"{c}{j + 1}" for c in STATE_COLUMNS for j in range(n)]
    if thead != want:
        rep.add("files", "trajectory.csv columns", False, detail=f"{thead} (expected {want})")
        return _finish(rep, task, outdir, plan, info)
    rep.add("files", "trajectory.csv columns", True, detail=f"{len(want)} columns")
    col = {name: traj[:, i] for i, name in enumerate(thead)}
    joint_cols = {c: np.column_stack([col[f"{c}{j + 1}"] for j in range(n)]) for c in STATE_COLUMNS}

    tf = float(plan.get("tf", float("nan")))
    dt = task.planner.table_dt
    table_info = plan.get("table", {})
    n_samples = int(table_info.get("samples", -1))
    rows = len(traj)
    info.update(tf=tf, rows=rows, method=plan.get("method"), n_samples=n_samples)
    rep.add("files", "trajectory rows = N + 1", rows == n_samples + 1 and rows >= 2,
            rows, n_samples + 1, detail=f"{rows} rows, plan.json table.samples = {n_samples}")
    if rows < 3 or rows != n_samples + 1 or not math.isfinite(tf):
        return _finish(rep, task, outdir, plan, info)
    N = n_samples
    t = np.arange(rows) * dt
    t_err = float(np.max(np.abs(col["t"] - t)))
    rep.add("files", "rows at t = k T", t_err <= 5e-7 + 1e-12 * t[-1], t_err, 5e-7,
            detail=f"|t - k T| <= {t_err:.2g} s (printed with 6 decimals)")
    period = float(table_info.get("period_s", float("nan")))
    rep.add("files", "plan.json table.period_s = planner.table_dt", abs(period - dt) <= 1e-12 * dt,
            period, dt)

    # -- time ----------------------------------------------------------------------------------
    slack = 1e-9 * max(tf, 1.0)
    rep.add("time", "(N-1) T < tf <= N T", (N - 1) * dt < tf <= N * dt + slack, tf, N * dt,
            detail=f"tf = {tf:.9g} s, N = {N}, N T = {N * dt:.9g} s")

    # -- vtab ------------------------------------------------------------------------------------
    if isinstance(vtab, VtabError):
        rep.add("table", "table.vtab valid", False, detail=str(vtab))
        vhdr = vsamples = None
    else:
        vhdr, vsamples = vtab
        rep.add("table", "table.vtab valid", True, detail=f"{vhdr['size']} bytes, CRC 0x{vhdr['file_crc']:08X}")
        rep.add("table", "vtab period = table_dt", vhdr["period_ns"] == round(dt * 1e9),
                vhdr["period_ns"], round(dt * 1e9))
        rep.add("table", "vtab n_joints", vhdr["n_joints"] == n, vhdr["n_joints"], n)
        rep.add("table", "vtab n_samples = N", vhdr["n_samples"] == N, vhdr["n_samples"], N)
        lsb_plan = table_info.get("lsb_uV")
        rep.add("table", "vtab lsb_uv = plan.json lsb_uV", list(vhdr["lsb_uv"]) == lsb_plan,
                detail=f"{vhdr['lsb_uv']} vs {lsb_plan}")
        crc_plan = table_info.get("crc32c")
        rep.add("table", "vtab joint CRCs = plan.json crc32c", list(vhdr["joint_crc"]) == crc_plan)
        if vhdr["n_joints"] != n or vhdr["n_samples"] != N:
            vsamples = None
    if vsamples is not None:
        lsb = np.array(vhdr["lsb_uv"], float) * 1e-6
        volts = vsamples.astype(float) * lsb[:, None]  # (n, N)
        csv_ok = (chead == ["t"] + [f"U{j + 1}" for j in range(n)] and table_csv.shape[0] == N)
        if csv_ok:
            dcsv = float(np.max(np.abs(table_csv[:, 1:].T - volts)))
            tcsv = float(np.max(np.abs(table_csv[:, 0] - t[:-1])))
            csv_ok = dcsv <= 5e-7 + 1e-12 and tcsv <= 5e-7
            detail = f"|table.csv - vtab| <= {dcsv:.2g} V"
        else:
            detail = f"header {chead}, {table_csv.shape[0]} rows (expected {N})"
        rep.add("table", "table.csv = table.vtab", csv_ok, detail=detail)

    # -- ends and monotonicity ---------------------------------------------------------------
    gf = task.path.gamma_f
    x = np.column_stack([col["gamma"], col["gamma_d"], col["gamma_dd"], col["gamma_ddd"]])
    scale = np.maximum(np.max(np.abs(x), axis=0), 1e-300)
    scale[0] = gf
    start_err = np.max(np.abs(x[0]) / scale)
    end_err = np.max(np.abs(x[-1] - [gf, 0, 0, 0]) / scale)
    rep.add("ends", "start at rest at gamma = 0", start_err <= END_TOL, start_err, END_TOL,
            detail=f"row 0: {x[0].tolist()}")
    rep.add("ends", "end at rest at gamma = gamma_f", end_err <= END_TOL, end_err, END_TOL,
            detail=f"row N (t = {t[-1]:.6g} s): {x[-1].tolist()}, gamma_f = {gf!r}")
    gd_min = float(np.min(col["gamma_d"]))
    rep.add("ends", "gamma_d >= 0", gd_min >= -GAMMA_D_TOL * scale[1], gd_min, -GAMMA_D_TOL * scale[1],
            where=t[int(np.argmin(col["gamma_d"]))], detail=f"min gamma_d {gd_min:.3g} rad/s")
    g_out = max(-float(np.min(col["gamma"])), float(np.max(col["gamma"])) - gf, 0.0)
    rep.add("ends", "0 <= gamma <= gamma_f", g_out <= END_TOL * gf, g_out, END_TOL * gf)
    # -- the reference along the rows -------------------------------------------------------
    ref = model.evaluate(np.clip(x[:, 0], 0.0, gf), x[:, 1], x[:, 2], x[:, 3])
    for c in STATE_COLUMNS:
        e = _rel_err(joint_cols[c], ref[c])
        k, j = np.unravel_index(int(np.argmax(e)), e.shape)
        rep.add("state", f"{c} = reference", e[k, j] <= STATE_TOL, e[k, j], STATE_TOL, j + 1, t[k],
                detail=f"worst relative error {e[k, j]:.2e} ({c}{j + 1} at t = {t[k]:.4f} s)")
    if task.robot.model == "scara2r":
        u_end = float(max(np.max(np.abs(ref["U"][0])), np.max(np.abs(ref["U"][-1]))))
        rep.add("ends", "U = 0 V at both ends (scara2r)", u_end <= 1e-9, u_end, 1e-9,
                detail=f"|U(0)|, |U(N T)| <= {u_end:.2g} V")
    info["U_start"] = ref["U"][0].tolist()
    info["U_end"] = ref["U"][-1].tolist()

    # -- limits at the rows ------------------------------------------------------------------
    dense = int(plan.get("dense_grid") or 0)
    # the check grid's largest spacing in t (graded in the auto method's own coordinate)
    h_dense = float(plan.get("dense_dt_max") or 0) or (tf / dense if dense > 0 else dt)
    between = CURVATURE_SAFETY * h_dense**2 / 8  # times |f''|
    peaks = plan.get("peaks", {})
    plan_limits = plan.get("limits", {})
    moving = t <= tf  # rows of the motion (the last row is the rest state after tf)
    for name, key, (section, attr) in POINT_LIMITS:
        bound = _bound(task, name, section, attr)
        for j in range(n):
            v = ref[key][:, j]
            curv = between * _local_max(_second_diff(v, dt))
            if math.isfinite(bound[j]):
                rep.limit("limits", name, v, bound[j], LIMIT_TOL * bound[j] + curv + STATE_TOL * np.max(np.abs(v)),
                          t, j + 1)
            _check_peak(rep, name, j, np.abs(v), curv, peaks, plan_limits, bound[j], t)
    lo, hi = task.limits.q_min, task.limits.q_max
    for j in range(n):
        q = ref["q"][:, j]
        curv = between * _local_max(_second_diff(q, dt))
        if math.isfinite(lo[j]) and math.isfinite(hi[j]):
            centre, half = 0.5 * (lo[j] + hi[j]), 0.5 * (hi[j] - lo[j])
            rep.limit("limits", "q", q - centre, half, LIMIT_TOL * half + curv, t, j + 1)
            rep.checks[-1]["detail"] += f" (|q - {centre:.4g}| against the half-width of [{lo[j]}, {hi[j]}])"
        elif math.isfinite(lo[j]) or math.isfinite(hi[j]):
            b = lo[j] if math.isfinite(lo[j]) else hi[j]
            over = (lo[j] - q) if math.isfinite(lo[j]) else (q - hi[j])
            k = int(np.argmax(over))
            rep.add("limits", "q", over[k] <= LIMIT_TOL * abs(b) + curv[k], q[k], b, j + 1, t[k])
        _check_peak(rep, "q", j, np.abs(q), curv, peaks, plan_limits, math.inf, t)

    # RMS current over [0, tf]: rows 0..N-1 and the rest state (last row) at tf
    tt = np.append(t[:N], tf)
    I2 = np.vstack([ref["I"][:N], ref["I"][-1:]]) ** 2
    tt2 = np.append(tt[:-1][::2], tf)
    I2_2 = np.vstack([I2[:-1][::2], I2[-1:]])
    # ... and on the other half of the rows (with the rest state at both ends): one parity's T_2h
    # can agree with T_h by chance (q_max_only at 1 ms: 4e-6 A apart, while the planner's RMS,
    # which a 0.1 ms table of the same task reproduces to 1e-9, is 3.4e-5 A from T_h)
    tt2o = np.concatenate([[0.0], tt[1:-1][::2], [tf]])
    I2_2o = np.vstack([I2[:1], I2[1:-1][::2], I2[-1:]])
    irms_plan = peaks.get("I_rms", [None] * n)
    for j in range(n):
        ms_h = trapezoid(tt, I2[:, j]) / tf
        ms_2h = trapezoid(tt2, I2_2[:, j]) / tf
        ms_2ho = trapezoid(tt2o, I2_2o[:, j]) / tf
        rms = math.sqrt(ms_h)
        dev = max(abs(ms_h - ms_2h), abs(ms_h - ms_2ho))
        err = RMS_SAFETY * dev / (2 * max(rms, 1e-300))  # d sqrt(m) = dm / 2 sqrt(m)
        bound = task.motors.I_rms_max[j]
        if math.isfinite(bound):
            rep.add("limits", "I_rms", rms <= bound * (1 + LIMIT_TOL) + err, rms, bound, j + 1,
                    detail=f"RMS {rms:.6g} A (trapezoid error estimate {err / RMS_SAFETY:.2g}), limit "
                    f"{bound:.6g} ({100 * (rms / bound - 1):+.3f} %)")
        p = irms_plan[j] if j < len(irms_plan) else None
        if p is not None:
            # the planner's trapezoid on its 10x grid: its own error is far below ours
            rep.add("plan.json", "peaks.I_rms = trapezoid", abs(p - rms) <= err + (STATE_TOL + PRINT_REL) * rms + 1e-12,
                    p, rms, j + 1, detail=f"plan.json {p:.9g} A, rows {rms:.9g} A (+- {err:.2g})")

    # plan.json's own summary
    for name, _, (section, attr) in POINT_LIMITS + (("I_rms", None, ("motors", "I_rms_max")),):
        bound = _bound(task, name, section, attr)
        stated = [math.inf if v is None else v for v in plan_limits.get(name, [None] * n)]
        rep.add("plan.json", f"limits.{name} = task", np.allclose(stated, bound, rtol=1e-8, atol=0)
                or np.array_equal(stated, bound), detail=f"{plan_limits.get(name)} vs {bound.tolist()}")
    viol = plan.get("max_violation_dense")
    rep.add("plan.json", "max_violation_dense <= LIMIT_TOL", viol is not None and viol <= LIMIT_TOL,
            viol, LIMIT_TOL)
    _check_spans(rep, plan, task, ref, t, dt, between)

    # -- table against the Simpson mean of the reference's U ----------------------------------
    if vsamples is not None:
        _check_table(rep, model, task, x, ref, t, tf, dt, N, volts, lsb, info)
        _check_hold(rep, task, ref, t, dt, N, volts)

    info["moving_rows"] = int(np.sum(moving))
    return _finish(rep, task, outdir, plan, info)


def _check_peak(rep, name, j, absv, curv, peaks, plan_limits, bound, t):
    """plan.json's peak for (name, joint j): no row above it by more than the between-points
    bound, and the peak itself within the limit's tolerance."""
    p = peaks.get(name, [None] * (j + 1))
    p = p[j] if j < len(p) else None
    if p is None:
        return
    # the floor: 1e-12 of the limit (or of 1 without one), rounding noise of a quantity that is
    # zero (a joint that does not move), where the planner's and the rows' roundings differ
    floor = 1e-12 * (bound if math.isfinite(bound) and bound > 0 else 1.0)
    over = absv - (p * (1 + PRINT_REL) + curv + STATE_TOL * np.max(absv) + floor)
    k = int(np.argmax(over))
    rep.add("plan.json", f"peaks.{name} >= rows", over[k] <= 0, float(np.max(absv)), p, j + 1, t[k],
            detail=f"rows max {np.max(absv):.9g}, plan.json {p:.9g}")
    if math.isfinite(bound) and name != "q":
        rep.add("plan.json", f"peaks.{name} <= limit", p <= bound * (1 + LIMIT_TOL) * (1 + PRINT_REL), p, bound,
                j + 1, detail=f"{p:.9g} ({100 * (p / bound - 1):+.4f} %)")


def _print_err(v):
    """Half a unit in the last digit of a number printed with %.6g (plan.json's span times)."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(v))) - 5) if v else 0.0


def _check_spans(rep, plan, task, ref, t, dt, between):
    """Every plan.json "active" span [t0, t1]: the first and the last point of the planner's
    check grid at >= 99 % of the limit, so the rows in (t0, t1) lie between binding grid points
    (whatever the grid's spacing in t): at >= 99 % of the limit, less the between-points bound.
    The times are printed with 6 digits: the window is shrunk by that."""
    bounds = {name: _bound(task, name, s, a) for name, _, (s, a) in POINT_LIMITS}
    lo, hi = task.limits.q_min, task.limits.q_max
    keys = {name: key for name, key, _ in POINT_LIMITS}
    spans = plan.get("active", [])
    bad, worst, checked = [], math.inf, 0
    for s in spans:
        name, j = s.get("limit"), int(s.get("joint", 0)) - 1
        t0, t1 = float(s.get("t0", 0)), float(s.get("t1", 0))
        inside = (t > t0 + _print_err(t0)) & (t < t1 - _print_err(t1))
        if not 0 <= j < task.robot.n:
            bad.append(f"span of {name} names joint {j + 1}")
            continue
        if name in keys:
            b = bounds[name][j]
            v = np.abs(ref[keys[name]][:, j])
        elif name == "q":
            b = 0.5 * (hi[j] - lo[j])
            v = np.abs(ref["q"][:, j] - 0.5 * (lo[j] + hi[j]))
        else:
            continue  # I_rms has no span in time
        if not math.isfinite(b):
            bad.append(f"span of {name} joint {j + 1}, which has no limit")
            continue
        if not inside.any():
            continue
        checked += 1
        curv = between * _local_max(_second_diff(v, dt))[inside]
        ratio = v[inside] / b
        worst = min(worst, float(np.min(ratio)))
        low = ratio < BINDING - curv / b - STATE_TOL
        if low.any():
            k = int(np.flatnonzero(inside)[np.argmax(low)])
            bad.append(f"{name} joint {j + 1} [{t0:.6g}, {t1:.6g}] s: row t = {t[k]:.4f} s at "
                       f"{100 * v[k] / b:.3f} % of the limit")
    detail = (f"{len(spans)} spans, {checked} with rows inside, lowest such row at {100 * worst:.3f} % of its limit"
              if worst != math.inf else f"{len(spans)} spans, none with rows inside")
    rep.add("plan.json", "active spans bind", not bad, None if worst == math.inf else worst, BINDING,
            detail="; ".join(bad[:3]) if bad else detail)


def _check_hold(rep, task, ref, t, dt, N, volts):
    """The current rate as a drive makes it: each sample held for a period, so the voltage steps
    at every boundary. The armature circuit L dI/dt = U - R I - e(t), e = Kb N qd from the
    reference's joint speeds at the rows, linear between rows, is stepped through the table
    with the exact solution for a held U; |dI/dt| at both ends of every period must stay
    within dI_max (1 + LIMIT_TOL). Written from model.md sec. 5, independently of the C."""
    m = task.motors
    n = task.robot.n
    emf = m.Kb * m.gear * ref["qd"]  # (rows, n)
    for j in range(n):
        if not (m.L[j] > 0 and np.isfinite(m.dI_max[j])):
            continue
        R, L = m.R[j], m.L[j]
        a = R / L
        decay = math.exp(-a * dt)
        u = np.append(volts[j, :N], 0.0)  # period N: 0 V after the table
        e = np.append(emf[:, j], emf[-1, j])[: N + 2]
        if len(e) < N + 2:
            e = np.pad(e, (0, N + 2 - len(e)), mode="edge")
        i0, peak, where = 0.0, 0.0, 0.0
        for k in range(N + 1):
            e0, e1 = e[k], e[k + 1]
            slope = (e1 - e0) / dt
            ip0 = (u[k] - e0) / R + slope * L / R ** 2
            ip1 = (u[k] - e1) / R + slope * L / R ** 2
            r0 = (u[k] - e0 - R * i0) / L
            r1 = -slope / R - a * (i0 - ip0) * decay
            i0 = ip1 + (i0 - ip0) * decay
            if max(abs(r0), abs(r1)) > peak:
                peak, where = max(abs(r0), abs(r1)), k * dt
        bound = m.dI_max[j]
        rep.add("limits", "dI as played (held table)", peak <= bound * (1 + LIMIT_TOL), peak, bound, j + 1,
                where, detail=f"max |dI/dt| {peak:.6g} A/s at t = {where:.4f} s, limit {bound:g} "
                f"({100 * (peak / bound - 1):+.3f} %)")


def _check_table(rep, model, task, x, ref, t, tf, dt, N, volts, lsb, info):
    """Samples = quantised Simpson means of the reference's U over each period, and the rows
    resolve U well enough for that comparison (and for a zero-order hold) to mean anything."""
    gf = task.path.gamma_f
    rest = np.array([gf, 0.0, 0.0, 0.0])

    def u_at(states):
        s = np.asarray(states)
        return model.evaluate(np.clip(s[:, 0], 0.0, gf), s[:, 1], s[:, 2], s[:, 3])["U"]

    # The planner's sample is the mean of U over its period by composite Simpson with SUB
    # sub-intervals. Inner points: Hermite from row k to row k+1; in the interval containing tf
    # from row k to the rest state at tf (the motion stops there: gamma's 4th derivative jumps),
    # and at rest beyond tf.
    last = N - 1  # (N-1) T < tf <= N T
    xb = x[1:N + 1].copy()
    h = np.full(N, dt)
    h_last = tf - t[last]
    if h_last > 0:
        xb[last], h[last] = rest, h_last
    acc = ref["U"][:N] + ref["U"][1:N + 1]
    for i in range(1, SUB):
        u = np.minimum(i * dt / SUB / h, 1.0)
        pts = hermite_state(x[:N], xb, h, u)
        if t[last] + i * dt / SUB >= tf:
            pts[last] = rest
        acc = acc + (4 if i % 2 else 2) * u_at(pts)
    simpson = acc / (3 * SUB)  # (N, n)

    # measured interpolation error of U at twice the step: rows k-1, k+1 -> row k
    e2 = np.zeros((N + 1, task.robot.n))
    if N >= 3:
        kk = np.arange(1, N - 1)  # rows k with k + 1 <= N - 1, i.e. before tf
        e2[kk] = np.abs(u_at(hermite_state(x[kk - 1], x[kk + 1], 2 * dt, 0.5)) - ref["U"][kk])
        hl = tf - t[N - 2]  # row N-1: from row N-2 to the rest state at tf
        e2[N - 1] = np.abs(u_at(hermite_state(x[N - 2:N - 1], rest[None], hl, dt / hl)) - ref["U"][N - 1])
        e2[0], e2[N] = e2[1], e2[N - 1]
    e2_win = _local_max(e2, 1)  # rows k-1 .. k+1
    tol = (SIMPSON_SAFETY * ((3 * SUB - 2) / (3 * SUB)) * np.maximum(e2_win[:N], e2_win[1:N + 1])
           + STATE_TOL * np.max(np.abs(ref["U"]), axis=0))
    diff = np.abs(volts.T - simpson)  # (N, n)
    excess = diff - (lsb[None, :] / 2 + tol)
    kw, jw = np.unravel_index(int(np.argmax(excess)), excess.shape)
    codes_match = np.mean(np.round(simpson / lsb) == np.round(volts.T / lsb))
    e = rep.add("table", "samples = Simpson mean of reference U", excess[kw, jw] <= 0,
                float(np.max(diff)), float(np.max(lsb) / 2), None, None,
                detail=f"max |sample - S_k| {np.max(diff) * 1e3:.4f} mV (half LSB {np.max(lsb) * 5e2:.3g} mV, "
                f"interpolation tolerance up to {np.max(tol) * 1e3:.3g} mV); {100 * codes_match:.3f} % of "
                f"the samples equal round(S_k / lsb)")
    if excess[kw, jw] > 0:
        e["joint"], e["where"] = int(jw) + 1, float(t[kw])
        e["detail"] += (f"; worst: joint {jw + 1} sample {kw} (t = {t[kw]:.4f} s): {volts[jw, kw]:.4f} V "
                        f"against S_k = {simpson[kw, jw]:.4f} V, beyond by {excess[kw, jw] * 1e3:.3f} mV")
    # resolution: the rows must resolve U to a few LSB for the table to stand for the motion
    res_tol = RESOLUTION_LSB * lsb[None, :]
    unresolved = e2[:N + 1] > res_tol
    rows_bad = np.flatnonzero(unresolved.any(axis=1))
    kr, jr = np.unravel_index(int(np.argmax(e2 / res_tol)), e2.shape)
    detail = (f"interpolation error of U between rows <= {np.max(e2) * 1e3:.3g} mV "
              f"(bound {RESOLUTION_LSB:g} LSB)")
    if rows_bad.size:
        detail = (f"{rows_bad.size} rows where U changes faster than the table period resolves "
                  f"(interpolation error over 2 T up to {e2[kr, jr]:.3g} V, joint {jr + 1} at t = {t[kr]:.4f} s; "
                  f"rows at t = {', '.join(f'{v:.3f}' for v in t[rows_bad][:6])}{' ...' if rows_bad.size > 6 else ''})")
    rep.add("table", "rows resolve U", not rows_bad.size, float(np.max(e2)), float(np.max(res_tol)),
            int(jr) + 1, float(t[kr]), detail=detail, severity="warning")
    info["simpson_tol_max_V"] = float(np.max(tol))
    info["table_first_V"] = volts[:, 0].tolist()
    info["table_last_V"] = volts[:, -1].tolist()
    umax = _bound(task, "U", "motors", "U_max")  # the headroom is the loop's, not the table's
    for j in range(task.robot.n):
        if math.isfinite(umax[j]):
            v = np.abs(volts[j])
            rep.add("table", "played |U| <= U_max", np.max(v) <= umax[j] * (1 + LIMIT_TOL) + lsb[j] / 2,
                    float(np.max(v)), umax[j], j + 1, t[int(np.argmax(v))],
                    detail=f"max |sample| {np.max(v):.4f} V")


def _finish(rep, task, outdir, plan, info):
    violations = [c for c in rep.checks if not c["ok"] and c["severity"] == "error"]
    warnings = [c for c in rep.checks if not c["ok"] and c["severity"] == "warning"]
    return {"ok": not violations, "warnings": warnings, "task": task.name, "outdir": str(outdir),
            "method": plan.get("method"), "tf": plan.get("tf"),
            "n_samples": info.get("n_samples"), "checks": rep.checks, "violations": violations,
            "tolerances": {"LIMIT_TOL": LIMIT_TOL, "CURVATURE_SAFETY": CURVATURE_SAFETY,
                           "RMS_SAFETY": RMS_SAFETY, "STATE_TOL": STATE_TOL,
                           "SIMPSON_SAFETY": SIMPSON_SAFETY, "GAMMA_D_TOL": GAMMA_D_TOL,
                           "END_TOL": END_TOL},
            "info": info}


def format_report(report, verbose=False):
    lines = [f"{report['task']} ({report['outdir']}): method {report['method']}, tf = {report['tf']} s"]
    for c in report["checks"]:
        if verbose or not c["ok"] or c["group"] == "limits":
            j = f" joint {c['joint']}" if c["joint"] else ""
            mark = "ok  " if c["ok"] else ("WARN" if c["severity"] == "warning" else "FAIL")
            lines.append(f"  {mark} {c['group']:9s} {c['name']}{j}: {c['detail']}")
    info = report.get("info", {})
    if "table_first_V" in info:
        fmt = lambda v: "[" + ", ".join(f"{x:.3f}" for x in v) + "]"  # noqa: E731
        lines.append(f"  info      table's first samples {fmt(info['table_first_V'])} V, last "
                     f"{fmt(info['table_last_V'])} V (then 0 V)")
    n_bad = len(report["violations"])
    n_warn = len(report.get("warnings", []))
    lines.append(f"verdict: {'PASS' if report['ok'] else 'FAIL'}: {len(report['checks'])} checks, "
                 f"{n_bad} violation{'s' * (n_bad != 1)}, {n_warn} warning{'s' * (n_warn != 1)}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m scara_ref.plancheck",
                                 description="Check a finished plan (scara-plan's OUTDIR) against its task, "
                                 "independently of the C. Exit 0: every check passed; 1: a violation "
                                 "(or the plan's files cannot be read).")
    ap.add_argument("task", help="TASK.json")
    ap.add_argument("outdir", help="the planner's OUTDIR")
    ap.add_argument("-v", "--verbose", action="store_true", help="list every check, not only limits and failures")
    ap.add_argument("--json", action="store_true", help="print the report as JSON")
    ap.add_argument("--strict", action="store_true", help="exit 1 on a warning too")
    args = ap.parse_args(argv)
    try:
        report = check_plan(args.task, args.outdir)
    except (PlanFilesError, OSError, ValueError) as err:
        print(f"FAIL: {err}")
        return 1
    print(json.dumps(report, indent=1) if args.json else format_report(report, args.verbose))
    return 0 if report["ok"] and not (args.strict and report["warnings"]) else 1


if __name__ == "__main__":
    sys.exit(main())
