#!/usr/bin/env python3
"""Where a plan loses time against a reference plan of the same task (prints only; not a test).

    .venv/bin/python tools/bench/gap_split.py TASK.json REF_OUTDIR OUTDIR [OUTDIR...] [--bins N]

REF_OUTDIR and each OUTDIR are scara-plan output folders of TASK.json (auto method, phase
form): typically the reference is the same task planned with more coefficients (or with
SLSQP's tolerances tightened) and OUTDIR the default plan. For each OUTDIR:

- t_f and the time spent in the first and last knot interval of v;
- the time lost against the reference, split into the ends (xi < 0.1, xi > 0.9) and the
  interior, and the part of it in the first and the last knot interval: t(xi) = int_0^xi dxi' / sqrt(v(xi')) from plan.json's "profile" (knots,
  coefficients; v = xi_dot^2 in 1/s^2), differences of the two plans' t(xi);
- with --bins N, that loss in N equal bins of xi, and the knots in each;
- the coefficients of v whose support meets every limit with room: the largest |value| / limit
  over the support, at 20001 points of xi, evaluated independently with scara_ref's model
  (reference_py; the motion from P7 and w = sqrt(v) as lib/plan/README.md "Methods" writes it),
  listed when below 99.5 %.

For a task whose only limits are joint speeds (and ranges) it also prints the infimum of t_f,
int_0^gamma_f max_j |q_j'(gamma)| / qd_max_j dgamma: the motion at the speed limits everywhere,
which no plan reaches (it needs an infinite acceleration at both ends).
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.interpolate import BSpline

ROOT = Path(__file__).resolve().parents[2]
try:
    from scara_ref.model import Model
    from scara_ref.task import load_task
except ImportError:  # not installed into the venv: use the source tree
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref.model import Model
    from scara_ref.task import load_task

N_XI = 200001  # points of the time integral
N_SLACK = 20001  # points of the limit evaluation
SLACK_SHOWN = 0.995  # coefficients whose support stays below this share of every limit
# P7 = 35 x^4 - 84 x^5 + 70 x^6 - 20 x^7 (model.md section 7, lib/plan/README.md "Methods")
P7 = np.poly1d([-20.0, 70.0, -84.0, 35.0, 0.0, 0.0, 0.0, 0.0])


def profile(outdir):
    plan = json.loads((Path(outdir) / "plan.json").read_text())
    p = plan["profile"]
    if p.get("form") != "phase":
        raise SystemExit(f"{outdir}: not a phase-form (auto) plan")
    return plan, BSpline(np.array(p["knots"]), np.array(p["coef"]), p["degree"]), np.array(p["knots"])


def time_of_xi(bs, xi):
    w = 1.0 / np.sqrt(bs(xi))
    return np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(xi))])


def slack(model, plan, bs, knots):
    p = plan["profile"]
    gf, deg = p["gamma_f"], p["degree"]
    xi = np.linspace(0.0, 1.0, N_SLACK)
    v, v1, v2 = bs(xi), bs(xi, 1), bs(xi, 2)
    w = np.sqrt(v)
    w1 = v1 / (2.0 * w)
    w2 = (v2 - 2.0 * w1**2) / (2.0 * w)
    p1, p2, p3 = P7.deriv(1)(xi), P7.deriv(2)(xi), P7.deriv(3)(xi)
    g = np.clip(gf * P7(xi), 0.0, gf)
    gd = gf * p1 * w
    gdd = gf * (p2 * w**2 + p1 * w * w1)
    gddd = gf * (p3 * w**3 + 3.0 * p2 * w**2 * w1 + p1 * (w**2 * w2 + w * w1**2))
    e = model.evaluate(g, gd, gdd, gddd)
    lim = plan["limits"]
    ratios, names = [], []
    for key in ("qd", "qdd", "qddd", "I", "U", "dI"):
        for j, b in enumerate(lim.get(key, [])):
            if b:
                ratios.append(np.abs(e[key][:, j]) / b)
                names.append(f"{key}{j + 1}")
    if not ratios:
        return 0.0, []
    r = np.array(ratios)
    worst, which = r.max(axis=0), r.argmax(axis=0)
    out = []
    for i in range(len(p["coef"])):
        sel = (xi >= knots[i]) & (xi <= knots[i + deg + 1])
        k = np.argmax(worst[sel])
        if worst[sel][k] < SLACK_SHOWN:
            out.append(f"c{i} [{knots[i]:.4f}, {knots[i + deg + 1]:.4f}] {worst[sel][k]:.3f} {names[which[sel][k]]}")
    return float(worst.max()), out


def speed_infimum(task, model):
    lim = task.limits
    others = [getattr(lim, a, None) for a in ("qdd_max", "qddd_max")]
    motors = task.motors
    motor_limits = [getattr(motors, a, None) for a in ("U_max", "I_max", "dI_max", "I_rms_max")]
    if any(o is not None and np.any(np.isfinite(o)) for o in others + motor_limits):
        return None
    qd_max = np.asarray(lim.qd_max, dtype=float)
    gf = task.path.gamma_f
    g = np.linspace(0.0, gf, 100001)
    e = model.evaluate(g, np.ones_like(g), np.zeros_like(g), np.zeros_like(g))
    rate = np.max(np.abs(e["qd"]) / qd_max, axis=1)  # dt / dgamma at the speed limits
    return float(np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(g)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("ref")
    ap.add_argument("outdirs", nargs="+")
    ap.add_argument("--bins", type=int, default=0)
    args = ap.parse_args(argv)
    task = load_task(args.task)
    model = Model(task)
    xi = np.linspace(0.0, 1.0, N_XI)
    plan_r, bs_r, _ = profile(args.ref)
    t_r = time_of_xi(bs_r, xi)
    print(f"reference {args.ref}: t_f {plan_r['tf']:.6f} s, K = {len(plan_r['profile']['coef'])}")
    inf = speed_infimum(task, model)
    if inf is not None:
        print(f"speed limits alone: infimum of t_f {inf:.6f} s (not reached: infinite acceleration at both ends)")
    i1, i9 = np.searchsorted(xi, 0.1), np.searchsorted(xi, 0.9)
    for d in args.outdirs:
        plan, bs, knots = profile(d)
        t = time_of_xi(bs, xi)
        inner = np.unique(knots)
        a, b = np.searchsorted(xi, inner[1]), np.searchsorted(xi, inner[-2])
        dt = (t - t_r) * 1e3
        print(f"{d}: t_f {plan['tf']:.6f} s, K = {len(plan['profile']['coef'])}; first knot interval "
              f"[0, {inner[1]:.5f}] {1e3 * t[a]:.3f} ms, last [{inner[-2]:.5f}, 1] {1e3 * (t[-1] - t[b]):.3f} ms")
        print(f"   against the reference: {dt[-1]:+.3f} ms = xi < 0.1 {dt[i1]:+.3f} + interior "
              f"{dt[i9] - dt[i1]:+.3f} + xi > 0.9 {dt[-1] - dt[i9]:+.3f} ms; of it in the first knot interval "
              f"{dt[a]:+.3f} ms, in the last {dt[-1] - dt[b]:+.3f} ms")
        if args.bins > 0:
            edges = np.linspace(0.0, 1.0, args.bins + 1)
            idx = np.minimum(np.searchsorted(xi, edges), len(xi) - 1)
            loss = np.diff(dt[idx])
            nk = np.histogram(inner[1:-1], edges)[0]
            print("   per bin (xi: ms, knots): " + " ".join(
                f"{e:.3f}:{v:+.2f}({n})" for e, v, n in zip(edges[:-1], loss, nk)))
        worst, room = slack(model, plan, bs, knots)
        print(f"   largest |value| / limit {worst:.4f}; coefficients with room (< {100 * SLACK_SHOWN:.1f} % over "
              f"their support): {'; '.join(room) if room else 'none'}")


if __name__ == "__main__":
    main()
