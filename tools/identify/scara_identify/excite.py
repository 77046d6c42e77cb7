"""Exciting motions: identification tasks (scara-task/1) planned by scara-plan, so that the
excitation itself meets every limit of the nominal model.

A candidate is a spline path through `points` Cartesian points drawn at random joint
configurations (default_rng(seed)) inside the joint limits, on the task's elbow branch and
away from the singularity (|sin q2| >= 0.35): successive points in joint space make every
joint reverse several times, and the minimum-time plan along it drives the motors to their
limits, so speeds, accelerations and the configuration dependence (cos q2, sin q2) all vary.
Each candidate is planned (scara-plan, the nominal model, U_max and I_max lowered by the
headroom so that the drive's voltage never saturates and the log's LogVolt field is never
exceeded); from its planned trajectory (q, qd, qdd) the base-parameter regressor of
regressor.py is stacked, and the runs are chosen greedily to minimise the condition number of
the stacked, column-normalised regressor of all chosen runs (Gautier & Khalil's criterion).
"""
import copy
import csv
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import _paths
from .regressor import Regressor
from .taskio import read_doc, write_task
from scara_ref.fileio import write_file
from scara_ref.model import KinematicsError, Model
from scara_ref.task import load_task

import scara_canlog  # noqa: E402

HEADROOM = 0.10  # fraction of U_max and I_max kept free during excitation
# The excitation tables' loop crossover (scara-plan --loop-bandwidth). The runs play in closed
# loop, as the drives play version-2 tables, so that the arm follows the excitation it was
# planned for (open loop on an arm 30 % off its model it leaves the path by tens of mm); but
# the product's 30 Hz loop turns the encoder's quantisation into 0.8-1.7 V rms of voltage
# change from tick to tick on thesis_spiral, whose speed dither (0.06 rad/s rms, 3 eps_v)
# smears the Coulomb friction the regressor models (Fv2 +15.6 % on draw 2). At 10 Hz the arm
# stays within 0.2 mm of the excitation path and the estimates are as good as open loop
# (tools/identify/README.md, "Closed-loop excitation").
EXCITE_LOOP_HZ = 10.0
DRAWS = 20  # spline draws per candidate until the arm can follow one


def _joint_box(task):
    """Per-joint sampling range: the task's q limits with a 15 % margin where given; q1 otherwise
    free; q2 on the elbow's side, between 0.7 and 2.4 rad from the stretched-out arm (the spline
    overshoots its points a little, and must stay reachable and non-singular)."""
    n = task.robot.n
    lim = task.limits
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    lo[1], hi[1] = (0.7, 2.4) if task.path.elbow > 0 else (-2.4, -0.7)
    for j in range(n):
        if np.isfinite(lim.q_min[j]) and np.isfinite(lim.q_max[j]):
            m = 0.15 * (lim.q_max[j] - lim.q_min[j])  # the spline overshoots its points
            lo[j], hi[j] = max(lo[j], lim.q_min[j] + m), min(hi[j], lim.q_max[j] - m)
    return lo, hi


def candidate_points(task, rng, points):
    """Joint configurations by a random walk: q1 steps of 0.4 to 1.2 rad of random sign (scaled
    down where q1's range is below 3 rad; kept inside it), q2 (and d) uniform in their ranges; returned as Cartesian points."""
    lo, hi = _joint_box(task)
    n = task.robot.n
    q = np.empty((points, n))
    q[0, 0] = rng.uniform(max(lo[0], -np.pi), min(hi[0], np.pi))
    for i in range(points):
        if i:
            span = min(hi[0] - lo[0], 2 * np.pi)
            step = rng.uniform(0.4, 1.2) * min(1.0, span / 3) * rng.choice((-1.0, 1.0))
            if not lo[0] <= q[i - 1, 0] + step <= hi[0]:
                step = -step
            q[i, 0] = np.clip(q[i - 1, 0] + step, lo[0], hi[0])
        for j in range(1, n):
            q[i, j] = rng.uniform(lo[j], hi[j])
    l1, l2 = task.robot.l1, task.robot.l2
    x = l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 0] + q[:, 1])
    y = l1 * np.sin(q[:, 0]) + l2 * np.sin(q[:, 0] + q[:, 1])
    pts = [[float(a), float(b)] for a, b in zip(x, y)]
    if n == 3:
        pts = [p + [float(-d)] for p, d in zip(pts, q[:, 2])]
    return pts


def followable(task_file):
    """Whether the arm can follow the path at all (scara_ref: reach, singularity, joint
    limits on a fine grid); the planner checks again."""
    t = load_task(task_file)
    try:
        q = Model(t).joint_path(np.linspace(0.0, t.path.gamma_f, 4001))[0]
    except KinematicsError:
        return False
    lim = t.limits
    return bool(np.all(q >= lim.q_min) and np.all(q <= lim.q_max))


def excitation_doc(doc, task, pts, name, headroom=HEADROOM):
    out = copy.deepcopy(doc)
    out["name"] = name
    out["path"] = {"type": "spline", "points": pts,
                   "elbow": "positive" if task.path.elbow > 0 else "negative"}
    vmax = scara_canlog.field_range(signal="LogVolt")[1]
    amax = scara_canlog.field_range(signal="LogCurr")[1]
    for j, m in enumerate(out["motors"]):
        u = task.motors.U_max[j]
        m["U_max"] = float(min(u if np.isfinite(u) else vmax, vmax) * (1 - headroom))
        i = task.motors.I_max[j]
        m["I_max"] = float(min(i if np.isfinite(i) else amax, amax) * (1 - headroom))
    return out


def plan(task_path, outdir, loop_bandwidth=None):
    """scara-plan TASK -o OUTDIR [--loop-bandwidth HZ]; returns (exit status, stderr): 0 planned,
    3 path refused, ..."""
    cmd = [_paths.program("scara-plan"), str(task_path), "-o", str(outdir), "--quiet"]
    if loop_bandwidth is not None:
        cmd += ["--loop-bandwidth", repr(float(loop_bandwidth))]
    res = subprocess.run(cmd, capture_output=True, text=True)
    return res.returncode, res.stderr.strip()


def trajectory_regressor(reg, traj_csv):
    with open(traj_csv, newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], np.array(rows[1:], dtype=float)
    col = {h: i for i, h in enumerate(head)}
    n = reg.n
    get = lambda p: np.stack([body[:, col[f"{p}{j + 1}"]] for j in range(n)], axis=1)  # noqa: E731
    Y = reg.Y(get("q"), get("qd"), get("qdd"))
    return Y.reshape(-1, Y.shape[2])


def cond(Y):
    norms = np.linalg.norm(Y, axis=0)
    keep = norms > 0
    s = np.linalg.svd(Y[:, keep] / norms[keep], compute_uv=False)
    return float(s[0] / s[-1])


def generate(nominal_path, outdir, runs=3, candidates=8, points=8, seed=0, headroom=HEADROOM, log=print,
             loop_bandwidth=EXCITE_LOOP_HZ):
    """Write OUTDIR/excite_K.json and OUTDIR/excite_K/ (its plan, a version-2 table whose loop
    has the crossover loop_bandwidth) for the `runs` chosen candidates, and OUTDIR/excite.json
    (the choice, every candidate's condition number). Returns that summary."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    doc, task = read_doc(nominal_path)
    reg = Regressor.from_task(task)
    rng = np.random.default_rng(seed)
    pool = []
    with tempfile.TemporaryDirectory(dir=outdir) as tmp:
        tmp = Path(tmp)
        for c in range(candidates):
            name = f"{doc['name'][:40]}_excite{c}"
            tfile = tmp / f"cand{c}.json"
            for attempt in range(DRAWS):
                cdoc = excitation_doc(doc, task, candidate_points(task, rng, points), name, headroom)
                write_task(tfile, cdoc)
                if followable(tfile):
                    break
            else:
                log(f"candidate {c}: skipped, the arm could not follow {DRAWS} splines drawn")
                continue
            status, err = plan(tfile, tmp / f"cand{c}", loop_bandwidth)
            if status != 0:
                log(f"candidate {c}: not planned ({status}: {err.splitlines()[-1] if err else ''})")
                continue
            Y = trajectory_regressor(reg, tmp / f"cand{c}" / "trajectory.csv")
            tf = json.loads((tmp / f"cand{c}" / "plan.json").read_text())["tf"]
            pool.append({"candidate": c, "doc": cdoc, "Y": Y, "cond": cond(Y), "tf": tf})
            log(f"candidate {c}: tf {tf:.3f} s, cond {pool[-1]['cond']:.3g}")
        if len(pool) < runs:
            raise RuntimeError(f"only {len(pool)} of {candidates} candidates could be planned; "
                               f"{runs} runs wanted: raise --candidates")
        chosen = []
        while len(chosen) < runs:
            best = min((p for p in pool if p not in chosen),
                       key=lambda p: cond(np.concatenate([c["Y"] for c in chosen] + [p["Y"]])))
            chosen.append(best)
        summary = {"nominal": str(nominal_path), "seed": seed, "headroom": headroom, "loop_bandwidth_hz": loop_bandwidth,
                   "candidates": [{"candidate": p["candidate"], "tf": p["tf"], "cond": p["cond"]} for p in pool],
                   "runs": [], "cond_stacked": cond(np.concatenate([c["Y"] for c in chosen]))}
        for k, p in enumerate(chosen, start=1):
            final = outdir / f"excite_{k}"
            if final.exists():
                for f in final.iterdir():
                    f.unlink()
                final.rmdir()
            (tmp / f"cand{p['candidate']}").rename(final)
            p["doc"]["name"] = f"{doc['name'][:40]}_excite_{k}"
            write_task(outdir / f"excite_{k}.json", p["doc"])
            summary["runs"].append({"task": f"excite_{k}.json", "plan": f"excite_{k}",
                                    "candidate": p["candidate"], "tf": p["tf"], "cond": p["cond"]})
    write_file(outdir / "excite.json", json.dumps(summary, indent=2) + "\n")
    log(f"chosen: {[p['candidate'] for p in chosen]}, stacked cond {summary['cond_stacked']:.3g}")
    return summary
