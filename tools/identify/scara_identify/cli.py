"""Console programs: scara-identify, scara-excite, scara-simlog, scara-truth (README.md).

Exit codes: 0 done, 1 usage, 2 invalid task file or unusable logs, 4 excitation could not be
planned, 5 the simulator failed, 6 I/O error.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

from . import estimate, excite, report, simlog
from .regressor import Regressor
from .taskio import read_doc, task_text, write_task

from scara_ref import fileio
from scara_ref.task import TaskError


def _err(prog, msg, code):
    print(f"{prog}: {msg}", file=sys.stderr)
    return code


def truth_values(true_task):
    """Every identified quantity of a task, by the report's names (for --truth)."""
    reg = Regressor.from_task(true_task)
    out = dict(zip(reg.names, reg.theta(true_task)))
    m = true_task.motors
    for j in range(true_task.robot.n):
        out.update({f"R{j + 1}": m.R[j], f"L{j + 1}": m.L[j], f"Kb{j + 1}": m.Kb[j], f"Kt{j + 1}": m.Kt[j]})
    return out


def main_identify(argv=None):
    prog = "scara-identify"
    ap = argparse.ArgumentParser(prog=prog, description="Identify the arm's base parameters, friction and "
                                 "motor constants from drive logs (IDIM-WLS); write a scara-task/1 file.")
    ap.add_argument("logs", nargs="+", help="drive logs: candump .log, .asc, .blf (LOG_Nn records) or .npz")
    ap.add_argument("--task", required=True, help="the nominal task (geometry, gears, smoothing, path, limits)")
    ap.add_argument("-o", "--out", required=True, help="the identified task file to write")
    ap.add_argument("--report", help="report prefix (default: OUT without .json, + _report): "
                    "PREFIX.json, PREFIX_U.png, PREFIX_I.png")
    ap.add_argument("--cpr", type=int, default=estimate.CPR, help="encoder counts per motor revolution (16384)")
    ap.add_argument("--f-diff", type=float, default=estimate.F_DIFF, help="differentiation low-pass, Hz")
    ap.add_argument("--f-par", type=float, default=estimate.F_PAR, help="parallel (decimation) filter, Hz")
    ap.add_argument("--max-rsd", type=float, default=estimate.MAX_RSD,
                    help="relative standard deviation above which a parameter is not identified (0.10)")
    ap.add_argument("--p-model", type=float, default=estimate.P_MODEL,
                    help="significance at which a free fit of the tick-mean current's lag refuses L (0.001)")
    ap.add_argument("--truth", help="the true task, for a simulated run: adds the errors to the report")
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args(argv)
    if not (a.cpr > 0 and 0 < a.f_par < a.f_diff and a.max_rsd > 0 and 0 <= a.p_model < 1):
        return _err(prog, "need --cpr > 0, 0 < --f-par < --f-diff, --max-rsd > 0, 0 <= --p-model < 1", 1)
    settings = estimate.Settings(a.cpr, a.f_diff, a.f_par, a.max_rsd, p_model=a.p_model)
    try:
        doc, task = read_doc(a.task)
        truth = truth_values(read_doc(a.truth)[1]) if a.truth else None
    except TaskError as err:
        return _err(prog, str(err), 2)
    try:
        runs = [estimate.load_run(p, task, settings) for p in a.logs]
        elec, mech, diag = estimate.identify(runs, task, settings)
    except estimate.IdentifyError as err:
        return _err(prog, str(err), 2)
    out_doc, notes = estimate.identified_doc(doc, task, elec, mech, diag)
    rows = report.param_rows(elec, mech, diag, truth)
    preds = report.predictions(diag["rows"], task, elec, mech, diag)
    prefix = a.report or str(Path(a.out).with_suffix("")) + "_report"
    try:
        files = [(a.out, task_text(out_doc)),
                 (prefix + ".json", report.report_json(rows, preds, a.logs, elec, mech, diag, settings, notes))]
        plots = {} if a.no_plots else report.plot(preds, a.logs, prefix)
        fileio.write_set(files + list(plots.items()))  # the task, the report and its plots: one set
    except TaskError as err:
        return _err(prog, f"the identified task is not valid: {err}", 2)
    except ValueError as err:
        return _err(prog, str(err), 1)
    except OSError as err:
        return _err(prog, f"{err.filename or a.out}: {err.strerror or err}", 6)
    print(report.table_text(rows))
    arm = elec.extra["armature"]
    print(f"mechanical: {mech.extra['rows']} rows x {len(mech.names)} parameters, cond {mech.extra['cond']:.3g}; "
          f"electrical: cond {', '.join(f'{c:.3g}' for c in elec.extra['cond'])}; L/R "
          f"{', '.join(f'{x:.3g}' for x in (a['tau'] * 1e3 for a in arm))} ms (tick {runs[0].period * 1e3:.3g} ms), "
          f"held-voltage model check p {', '.join(f'{x:.2g}' for x in (a['p'] for a in arm))}")
    for f, p in zip(a.logs, preds):
        print(f"{f}: rms prediction error U {', '.join(f'{x:.3g}' for x in p['rms_U'])} V, "
              f"I {', '.join(f'{x:.3g}' for x in p['rms_I'])} A")
    for note in notes:
        print(f"note: {note}")
    print(f"wrote {a.out}, {prefix}.json" + (", " + ", ".join(plots) if plots else ""))
    return 0


def main_excite(argv=None):
    prog = "scara-excite"
    ap = argparse.ArgumentParser(prog=prog, description="Exciting motions for identification: spline tasks "
                                 "planned by scara-plan within the nominal limits, chosen to minimise the "
                                 "condition number of the stacked base-parameter regressor.")
    ap.add_argument("task", help="the nominal task")
    ap.add_argument("-o", "--out", required=True, help="output folder: excite_K.json, excite_K/ (plans), excite.json")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--candidates", type=int, default=8)
    ap.add_argument("--points", type=int, default=8, help="spline points per candidate (3..32)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--headroom", type=float, default=excite.HEADROOM, help="fraction of U_max, I_max kept free")
    ap.add_argument("--loop-bandwidth", type=float, default=excite.EXCITE_LOOP_HZ,
                    help="the excitation tables' loop crossover, Hz (10: lower than the product's 30 Hz, whose "
                         "quantisation dither smears the friction the estimator models)")
    a = ap.parse_args(argv)
    if not (1 <= a.runs <= a.candidates and 3 <= a.points <= 32 and 0 <= a.headroom < 1
            and 0.5 <= a.loop_bandwidth <= 100):
        return _err(prog, "need 1 <= --runs <= --candidates, 3 <= --points <= 32, 0 <= --headroom < 1, "
                    "0.5 <= --loop-bandwidth <= 100", 1)
    try:
        excite.generate(a.task, a.out, a.runs, a.candidates, a.points, a.seed, a.headroom,
                        log=lambda m: print(f"{prog}: {m}", file=sys.stderr), loop_bandwidth=a.loop_bandwidth)
    except TaskError as err:
        return _err(prog, str(err), 2)
    except RuntimeError as err:
        return _err(prog, str(err), 4)
    except OSError as err:
        return _err(prog, f"{err.filename}: {err.strerror}", 6)
    print(Path(a.out) / "excite.json")
    return 0


def main_truth(argv=None):
    prog = "scara-truth"
    ap = argparse.ArgumentParser(prog=prog, description="A simulated 'true' arm: every physical parameter of "
                                 "the nominal task off by a uniform factor in [1 - spread, 1 + spread].")
    ap.add_argument("task")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--spread", type=float, default=0.30)
    a = ap.parse_args(argv)
    if not 0 <= a.spread < 1:
        return _err(prog, "--spread must be in [0, 1)", 1)
    try:
        doc, task = read_doc(a.task)
        out, _ = simlog.draw_true_doc(doc, task, a.seed, a.spread)
        write_task(a.out, out)
    except TaskError as err:
        return _err(prog, str(err), 2)
    except OSError as err:
        return _err(prog, f"{err.filename}: {err.strerror}", 6)
    return 0


def main_simlog(argv=None):
    prog = "scara-simlog"
    ap = argparse.ArgumentParser(prog=prog, description="Play a planned excitation table on a (true) arm with "
                                 "scara-sim and write the drive log the drives would send (LOG_Nn frames).")
    ap.add_argument("arm", help="task file whose robot, motors and contact are the simulated arm")
    ap.add_argument("excite", help="the excitation task (its path: where the arm starts)")
    ap.add_argument("table", help="the excitation's table.vtab")
    ap.add_argument("-o", "--out", required=True, help="log file: .log (candump), .asc or .blf")
    ap.add_argument("--seed", type=int, required=True, help="noise seed")
    ap.add_argument("--cpr", type=int, default=simlog.CPR)
    ap.add_argument("--sigma-u", type=float, default=simlog.SIGMA_U, help="voltage noise, V (0.01)")
    ap.add_argument("--sigma-i", type=float, default=simlog.SIGMA_I, help="current noise, A (0.005)")
    ap.add_argument("--settle", type=float, default=0.5, help="seconds logged after the table")
    ap.add_argument("--sim-dir", help="keep scara-sim's output here")
    ap.add_argument("--open-loop", action="store_true",
                    help="play a version-2 table's feed-forward alone (default: closed loop through the drive cores, "
                         "as the drives play it; the log has the applied voltage, feedback included)")
    a = ap.parse_args(argv)
    if not (a.cpr > 0 and a.sigma_u >= 0 and a.sigma_i >= 0 and a.settle >= 0):
        return _err(prog, "need --cpr > 0 and non-negative noise and settle", 1)
    try:
        simlog.log_format(a.out)  # before the simulation, not after
    except ValueError as err:
        return _err(prog, str(err), 1)
    try:
        k = simlog.simulate_log(a.arm, a.excite, a.table, a.out, a.seed, a.cpr, a.sigma_u, a.sigma_i,
                                a.settle, a.sim_dir, closed_loop=not a.open_loop)
    except TaskError as err:
        return _err(prog, str(err), 2)
    except RuntimeError as err:
        return _err(prog, str(err), 5)
    except OSError as err:
        return _err(prog, f"{err.filename}: {err.strerror}", 6)
    print(f"{a.out}: {k} records per joint")
    return 0


def main(argv=None):
    """python -m scara_identify {identify|excite|truth|simlog|validate} ..."""
    argv = sys.argv[1:] if argv is None else argv
    from . import validate

    progs = {"identify": main_identify, "excite": main_excite, "truth": main_truth, "simlog": main_simlog,
             "validate": validate.main}
    if not argv or argv[0] not in progs:
        print("usage: python -m scara_identify {identify|excite|truth|simlog|validate} ARGS (each has --help)",
              file=sys.stderr)
        return 1
    return progs[argv[0]](argv[1:])
