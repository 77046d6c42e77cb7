"""Validation against a known truth: the whole loop on simulated arms.

For each draw (seed): a true arm (scara-truth, every parameter off by up to +-30 %), the
exciting motions (scara-excite, shared by the draws) played on it by scara-sim and logged as
the drives log (scara-simlog: encoder quantisation, voltage and current noise), scara-identify
on those logs, the task replanned on the identified model (scara-plan), and both that table and
the nominal model's table played open loop on the true arm (scara-sim). Prints one table.

    python -m scara_identify validate tools/tasks/thesis_spiral.json --draws 1,2,3 [-o DIR]
"""
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from . import _paths, cli, excite

INERTIAL = ("ZZ1R", "ZZ2", "l1MX2", "l1MY2", "m3")
FRICTION = ("Fv", "Fs", "mu_fn")
MOTOR = ("R", "Kt")


def _sim(task, plan_dir, out):
    res = subprocess.run([_paths.program("scara-sim"), str(task), str(plan_dir / "table.vtab"), "-o", str(out),
                          "--plan", str(plan_dir / "trajectory.csv"), "--open-loop"],  # the table alone
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"scara-sim failed: {res.stderr.strip()}")
    return json.loads((out / "sim.json").read_text())


def _plan(task, out):
    status, err = excite.plan(task, out)
    if status != 0:
        raise RuntimeError(f"scara-plan {task} failed ({status}): {err}")


def group_of(name):
    base = name.rstrip("0123456789")
    if name in INERTIAL:
        return "inertial"
    if base in FRICTION or name in FRICTION:
        return "friction"
    if base in MOTOR:
        return "motor"
    return None


def run(nominal, workdir, draws, excite_seed=0, candidates=8, log=print):
    """Returns {"excite": summary, "draws": [per-draw dict]}; every file stays in workdir."""
    workdir = Path(workdir)
    ex = workdir / "excite"
    summary = excite.generate(nominal, ex, 3, candidates, 8, excite_seed, log=lambda m: None)
    _plan(nominal, workdir / "nominal_plan")
    out = {"excite": summary, "draws": []}
    for seed in draws:
        d = workdir / f"draw{seed}"
        d.mkdir(parents=True, exist_ok=True)
        true = d / "true.json"
        assert cli.main_truth([str(nominal), "--seed", str(seed), "-o", str(true)]) == 0
        logs = []
        for k, r in enumerate(summary["runs"], start=1):
            logs.append(d / f"run{k}.log")
            code = cli.main_simlog([str(true), str(ex / r["task"]), str(ex / r["plan"] / "table.vtab"),
                                    "-o", str(logs[-1]), "--seed", str(1000 * seed + k)])
            if code != 0:
                raise RuntimeError(f"scara-simlog failed ({code})")
        ident = d / "identified.json"
        code = cli.main_identify([str(p) for p in logs] + ["--task", str(nominal), "-o", str(ident),
                                                           "--truth", str(true)])
        if code != 0:
            raise RuntimeError(f"scara-identify failed ({code})")
        rep = json.loads((d / "identified_report.json").read_text())
        _plan(ident, d / "plan")
        replanned = _sim(true, d / "plan", d / "sim_identified")
        nominal_sim = _sim(true, workdir / "nominal_plan", d / "sim_nominal")
        worst = {}
        for p in rep["parameters"]:
            g = group_of(p["name"])
            if g and p.get("error") is not None and p["identified"]:
                if abs(p["error"]) > abs(worst.get(g, (None, 0))[1]):
                    worst[g] = (p["name"], p["error"])
        out["draws"].append({
            "seed": seed, "report": rep, "worst": worst,
            "identified_max_mm": replanned["path_distance"]["max_m"] * 1e3,
            "nominal_max_mm": nominal_sim["path_distance"]["max_m"] * 1e3,
            "tf_identified": json.loads((d / "plan" / "plan.json").read_text())["tf"],
        })
        log(line(out["draws"][-1]))
    return out


def line(r):
    w = r["worst"]
    cell = lambda g: f"{w[g][0]} {w[g][1] * 100:+.3f}%" if g in w else "-"  # noqa: E731
    return (f"draw {r['seed']}: worst inertial {cell('inertial')}, friction {cell('friction')}, "
            f"motor {cell('motor')}; open loop on the true arm: replanned {r['identified_max_mm']:.3f} mm, "
            f"nominal {r['nominal_max_mm']:.1f} mm from the path")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="scara_identify validate", description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("--draws", default="1,2,3")
    ap.add_argument("--excite-seed", type=int, default=0)
    ap.add_argument("-o", "--out", help="keep every file here (default: a temporary folder)")
    a = ap.parse_args(argv)
    draws = [int(x) for x in a.draws.split(",")]
    if a.out:
        res = run(a.task, a.out, draws, a.excite_seed)
    else:
        with tempfile.TemporaryDirectory() as d:
            res = run(a.task, d, draws, a.excite_seed)
    print(f"excitation: {len(res['excite']['runs'])} runs, "
          f"{sum(r['tf'] for r in res['excite']['runs']):.1f} s of motion, stacked cond "
          f"{res['excite']['cond_stacked']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
