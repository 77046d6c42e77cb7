"""Validation against a known truth: the whole loop on simulated arms.

For each draw (seed): a true arm (scara-truth, every parameter off by up to +-30 %), the
exciting motions (scara-excite, shared by the draws) played on it by scara-sim, in closed loop
through the drive cores unless --log-loop open, and logged as the drives log (scara-simlog:
encoder quantisation, voltage and current noise), scara-identify on those logs, the task
replanned on the identified model (scara-plan), and on the true arm:

- open loop (the table's voltages alone): the replanned table and the nominal model's table;
- closed loop (the drive cores, as the drives play version-2 tables): the same two tables, and
  the identified task replanned with the headroom the loop was seen to use on the replanned
  table, plus a margin (headroom_from_use; or --headroom U,I):
  the distance to the path, peak |U| and |I| against the limits, the time at U_max, and how
  much of the plan's voltage headroom the loop's correction takes: peak |U - U_ff| over
  u_headroom U_max, all of it and its part below 10 Hz (what the model error costs, without
  the encoder's quantisation dither, which stays whatever the model).

Prints one or two lines per draw.

    python -m scara_identify validate tools/tasks/thesis_spiral.json --draws 1,2,3 [-o DIR]
"""
import argparse
import contextlib
import copy
import csv
import io
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy import signal

from . import _paths, cli, excite, simlog
from .taskio import read_doc, write_task

from scara_ref.vtab import read_vtab

INERTIAL = ("ZZ1R", "ZZ2", "l1MX2", "l1MY2", "m3")
FRICTION = ("Fv", "Fs", "mu_fn")
MOTOR = ("R", "Kt")
CORRECTION_HZ = 10.0  # the model-error part of the loop's correction: below this
# The headroom the identified task is replanned with is what the loop was seen to use when the
# identified table played (closed loop, on the arm: what its drive logs show), times this
# factor, rounded up to a hundredth, never above the plan's: voltage, the peak of the loop's
# correction |U - U_ff| over U_max (the quantisation dither included: with only its part
# below CORRECTION_HZ the dither clipped at U_max for up to 25 ms on thesis_spiral); current,
# the rise of each joint's peak |I| over its planned peak, over I_max. The factor: the rise
# grows when the replanned motion rides the current limit for longer (thesis_rrp: 0.080 of
# I_max at the default headroom, 0.116 at 0.11; with + 0.02 it went 0.6 % beyond I_max).
HEADROOM_FACTOR = 1.5


def headroom_from_use(m, factor=HEADROOM_FACTOR):
    """(u_headroom, i_headroom) for a replan, from loop_use() of a closed-loop run (above)."""
    up = lambda x, cap: float(min(cap, np.ceil(round(max(x, 0.0) * factor * 100, 6)) / 100))  # noqa: E731
    return up(m["du_frac"], m["headroom"][0]), up(m["I_add"], m["headroom"][1])


def _sim(task, plan_dir, out, open_loop):
    cmd = [_paths.program("scara-sim"), str(task), str(plan_dir / "table.vtab"), "-o", str(out),
           "--plan", str(plan_dir / "trajectory.csv")]
    if open_loop:
        cmd.append("--open-loop")  # the table's voltages alone
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"scara-sim failed: {res.stderr.strip()}")
    return json.loads((out / "sim.json").read_text())


def _plan(task, out, loop_bandwidth=None):
    status, err = excite.plan(task, out, loop_bandwidth)
    if status != 0:
        raise RuntimeError(f"scara-plan {task} failed ({status}): {err}")
    return json.loads((Path(out) / "plan.json").read_text())


def loop_use(sim_dir, plan_dir, task):
    """What the closed loop used, from scara-sim's outputs (sim.json, sim.csv) and the table
    played: path_mm (max distance to the path), U and I (peak over [0, t_f] as a fraction of
    the limits, worst joint), sat_s (time at U_max, summed over the joints), and the loop's
    correction U - U_ff at the ticks of the table, as a share of the plan's voltage headroom
    u_headroom U_max: du_share (its peak), du_low_share (the peak of its part below
    CORRECTION_HZ, zero-phase Butterworth of order 4), worst joint."""
    sim_dir, plan_dir = Path(sim_dir), Path(plan_dir)
    d = json.loads((sim_dir / "sim.json").read_text())
    plan = json.loads((plan_dir / "plan.json").read_text())
    header, samples = read_vtab(plan_dir / "table.vtab")
    n, N = header["n_joints"], header["n_samples"]
    T = header["period_ns"] * 1e-9
    with open(sim_dir / "sim.csv", newline="") as f:
        rows = list(csv.reader(f))
    col = {h: i for i, h in enumerate(rows[0])}
    body = np.array(rows[1:], dtype=float)
    t = body[:, col["t"]]
    k = np.round(t / T).astype(np.int64)
    tick = (np.abs(t - k * T) <= 1e-9) & (k >= 0) & (k < N)
    _, first = np.unique(k[tick], return_index=True)  # one row per tick (the plan adds others)
    idx = np.flatnonzero(tick)[first]
    if len(idx) != N:
        raise RuntimeError(f"{sim_dir}/sim.csv: {len(idx)} rows at the table's {N} ticks")
    h_u = plan["headroom"]["u"]
    du_share, low_share, du_frac = [], [], []
    b, a = signal.butter(4, 2 * CORRECTION_HZ * T)
    for j in range(n):
        u_ff = samples[j].astype(float) * header["lsb_uv"][j] * 1e-6
        du = body[idx, col[f"U{j + 1}"]] - u_ff
        room = h_u * task.motors.U_max[j]
        if not (np.isfinite(room) and room > 0):
            continue
        du_share.append(np.max(np.abs(du)) / room)
        du_frac.append(np.max(np.abs(du)) / task.motors.U_max[j])
        low_share.append(np.max(np.abs(signal.filtfilt(b, a, du))) / room)
    pk = d["peaks"]
    i_add = [(pk["I"]["peak"][j] - plan["peaks"]["I"][j]) / pk["I"]["limit"][j]
             for j in range(n) if pk["I"]["limit"][j] is not None and np.isfinite(pk["I"]["limit"][j])]
    return {
        "path_mm": d["path_distance"]["max_m"] * 1e3,
        "U": max(pk["U"]["ratio"]), "I": max(pk["I"]["ratio"]),
        "sat_s": sum(j["saturated_s"] for j in d["loop"]["joints"]),
        "du_share": max(du_share) if du_share else None,
        "du_low_share": max(low_share) if low_share else None,
        "du_frac": max(du_frac) if du_frac else 0.0, "I_add": max(i_add) if i_add else 0.0,
        "drives_ok": d["loop"].get("drives_ok", True),
        "tf": plan["tf"], "headroom": (h_u, plan["headroom"]["i"]),
    }


def tick_dither(sim_dir):
    """The largest over the joints of the rms change of the applied voltage from one tick to
    the next during the table (sim.csv rows of phase 0, one per tick without --plan): what the
    loop's response to the encoder's quantisation adds to a smooth feed-forward."""
    with open(Path(sim_dir) / "sim.csv", newline="") as f:
        rows = list(csv.reader(f))
    col = {h: i for i, h in enumerate(rows[0])}
    body = np.array(rows[1:], dtype=float)
    body = body[body[:, col["phase"]] == 0]
    n = sum(1 for h in col if h.startswith("U"))
    return float(max(np.sqrt(np.mean(np.diff(body[:, col[f"U{j + 1}"]]) ** 2)) for j in range(n)))


def group_of(name):
    base = name.rstrip("0123456789")
    if name in INERTIAL:
        return "inertial"
    if base in FRICTION or name in FRICTION:
        return "friction"
    if base in MOTOR:
        return "motor"
    return None


def with_headroom(task_path, out_path, u, i):
    """The task with planner.u_headroom, planner.i_headroom set (a copy, written to out_path)."""
    doc, _ = read_doc(task_path)
    doc = copy.deepcopy(doc)
    doc.setdefault("planner", {}).update(u_headroom=float(u), i_headroom=float(i))
    write_task(out_path, doc)
    return out_path


def run(nominal, workdir, draws, excite_seed=0, candidates=8, log=print, closed_draws=None,
        reduced=None, log_loop="closed", excite_loop_hz=excite.EXCITE_LOOP_HZ):
    """Returns {"excite": summary, "draws": [per-draw dict]}; every file stays in workdir.
    closed_draws: the seeds whose closed-loop comparison is run (None: every draw);
    reduced: (u, i) headroom of the last replan (None: headroom_from_use of the replanned
    table's closed-loop run); log_loop: how the excitation runs play for the logs, "closed"
    or "open"; excite_loop_hz: the excitation tables' loop crossover."""
    workdir = Path(workdir)
    ex = workdir / "excite"
    summary = excite.generate(nominal, ex, 3, candidates, 8, excite_seed, log=lambda m: None,
                              loop_bandwidth=excite_loop_hz)
    _plan(nominal, workdir / "nominal_plan")
    out = {"excite": summary, "draws": [], "log_loop": log_loop}
    for seed in draws:
        d = workdir / f"draw{seed}"
        d.mkdir(parents=True, exist_ok=True)
        true = d / "true.json"
        assert cli.main_truth([str(nominal), "--seed", str(seed), "-o", str(true)]) == 0
        logs, excite_mm, excite_du = [], [], []
        for k, r in enumerate(summary["runs"], start=1):
            logs.append(d / f"run{k}.log")
            simlog.simulate_log(true, ex / r["task"], ex / r["plan"] / "table.vtab", logs[-1], 1000 * seed + k,
                                keep_sim=d / f"excite_sim{k}", closed_loop=log_loop == "closed")
            excite_mm.append(json.loads((d / f"excite_sim{k}" / "sim.json").read_text())["path_distance"]["max_m"] * 1e3)
            excite_du.append(tick_dither(d / f"excite_sim{k}"))
        ident = d / "identified.json"
        with contextlib.redirect_stdout(io.StringIO()):  # its table is in the report (identified_report.json)
            code = cli.main_identify([str(p) for p in logs] + ["--task", str(nominal), "-o", str(ident),
                                                               "--truth", str(true)])
        if code != 0:
            raise RuntimeError(f"scara-identify failed ({code})")
        rep = json.loads((d / "identified_report.json").read_text())
        tf_identified = _plan(ident, d / "plan")["tf"]
        replanned = _sim(true, d / "plan", d / "sim_identified", open_loop=True)
        nominal_sim = _sim(true, workdir / "nominal_plan", d / "sim_nominal", open_loop=True)
        worst = {}
        for p in rep["parameters"]:
            g = group_of(p["name"])
            if g and p.get("error") is not None and p["identified"]:
                if abs(p["error"]) > abs(worst.get(g, (None, 0))[1]):
                    worst[g] = (p["name"], p["error"])
        res = {
            "seed": seed, "report": rep, "worst": worst, "excite_path_mm": excite_mm, "excite_du_rms": excite_du,
            "identified_max_mm": replanned["path_distance"]["max_m"] * 1e3,
            "nominal_max_mm": nominal_sim["path_distance"]["max_m"] * 1e3,
            "tf_identified": tf_identified,
        }
        if closed_draws is None or seed in closed_draws:
            _, true_task = read_doc(true)
            _sim(true, workdir / "nominal_plan", d / "cl_nominal", open_loop=False)
            _sim(true, d / "plan", d / "cl_identified", open_loop=False)
            used = loop_use(d / "cl_identified", d / "plan", true_task)
            low = with_headroom(ident, d / "identified_low_headroom.json", *(reduced or headroom_from_use(used)))
            _plan(low, d / "plan_low_headroom")
            _sim(true, d / "plan_low_headroom", d / "cl_low_headroom", open_loop=False)
            res["closed"] = {
                "nominal": loop_use(d / "cl_nominal", workdir / "nominal_plan", true_task),
                "identified": used,
                "low_headroom": loop_use(d / "cl_low_headroom", d / "plan_low_headroom", true_task),
            }
        out["draws"].append(res)
        for text in lines(res, log_loop, summary.get("loop_bandwidth_hz")):
            log(text)
    return out


def _pct(x):
    return "-" if x is None else f"{x * 100:.1f} %"


def lines(r, log_loop="closed", excite_hz=None):
    w = r["worst"]
    cell = lambda g: f"{w[g][0]} {w[g][1] * 100:+.3f}%" if g in w else "-"  # noqa: E731
    how = f"closed loop, {excite_hz:g} Hz" if log_loop == "closed" and excite_hz else log_loop + " loop"
    out = [(f"draw {r['seed']}: worst inertial {cell('inertial')}, friction {cell('friction')}, "
            f"motor {cell('motor')} (logs {how}: excitation within {max(r['excite_path_mm']):.3f} mm of its path, "
            f"voltage change per tick {max(r['excite_du_rms']):.3f} V rms); "
            f"open loop on the true arm: replanned {r['identified_max_mm']:.3f} mm, "
            f"nominal {r['nominal_max_mm']:.1f} mm from the path")]
    if "closed" in r:
        c = r["closed"]

        def use(m):
            return (f"{m['path_mm']:.4f} mm, U {m['U']:.3f} I {m['I']:.3f} of the limits, at U_max {m['sat_s']:.3f} s, "
                    f"correction {_pct(m['du_share'])} of the U headroom ({_pct(m['du_low_share'])} below "
                    f"{CORRECTION_HZ:g} Hz)")
        lo = c["low_headroom"]
        gain = (lo["tf"] - c["identified"]["tf"]) / c["identified"]["tf"]
        out.append(f"draw {r['seed']} closed loop on the true arm: nominal table (t_f {c['nominal']['tf']:.4f} s) "
                   f"{use(c['nominal'])}; replanned (t_f {c['identified']['tf']:.4f} s) {use(c['identified'])}; "
                   f"replanned with headroom {lo['headroom'][0]:g}/{lo['headroom'][1]:g}: t_f {lo['tf']:.4f} s "
                   f"({gain * 100:+.2f} %), {use(lo)}")
    return out


def line(r):
    return lines(r)[0]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="scara_identify validate", description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("--draws", default="1,2,3")
    ap.add_argument("--excite-seed", type=int, default=0)
    ap.add_argument("--log-loop", choices=("closed", "open"), default="closed",
                    help="how the excitation runs play for the logs (closed: through the drive cores)")
    ap.add_argument("--excite-loop-hz", type=float, default=excite.EXCITE_LOOP_HZ,
                    help="the excitation tables' loop crossover, Hz (10)")
    ap.add_argument("--no-closed-loop", action="store_true", help="skip the closed-loop comparison")
    ap.add_argument("--headroom", help="U,I: the lower headroom the identified task is replanned with "
                    "(default: 1.5 x what the loop used on the replanned table)")
    ap.add_argument("-o", "--out", help="keep every file here (default: a temporary folder)")
    a = ap.parse_args(argv)
    try:
        draws = [int(x) for x in a.draws.split(",")]
        reduced = tuple(float(x) for x in a.headroom.split(",")) if a.headroom else None
        if reduced is not None and (len(reduced) != 2 or not all(0 <= x < 0.5 for x in reduced)):
            raise ValueError
    except ValueError:
        print("scara_identify validate: --draws is a list of integers, --headroom two numbers in [0, 0.5)",
              file=sys.stderr)
        return 1
    kw = dict(closed_draws=set() if a.no_closed_loop else None, reduced=reduced, log_loop=a.log_loop,
              excite_loop_hz=a.excite_loop_hz)
    if a.out:
        res = run(a.task, a.out, draws, a.excite_seed, **kw)
    else:
        with tempfile.TemporaryDirectory() as d:
            res = run(a.task, d, draws, a.excite_seed, **kw)
    print(f"excitation: {len(res['excite']['runs'])} runs, "
          f"{sum(r['tf'] for r in res['excite']['runs']):.1f} s of motion, stacked cond "
          f"{res['excite']['cond_stacked']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
