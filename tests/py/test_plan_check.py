"""scara-plan end to end: every shipped task is planned (auto) and its outputs pass the
independent check scara_ref.plancheck; the thesis method plans thesis_spiral, passes, and is
slower than auto; refused, infeasible, invalid and malformed invocations exit with the codes
of tools/cli/cli_exit.h and write nothing; and the checker itself catches broken plans.

Each planning runs once per pytest run (the session fixture `plans` of conftest.py, shared
with the other suites that need plans); the planner takes seconds per task. The tolerances are plancheck's (named and justified in its
docstring): LIMIT_TOL 0.1 % beyond a limit plus the between-grid-points bound, STATE_TOL 1e-9
against the reference, half an LSB plus the measured interpolation error for the table.
"""

import json
import os
import re
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

from conftest import PLAN, ROOT, TASK_DIR, TASKS, run_plan

try:
    from scara_ref import plancheck
except ImportError:  # not installed into the venv: use the source tree
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref import plancheck
from scara_ref.model import KinematicsError, Model
from scara_ref.task import load_task
from scara_ref.vtab import decode_vtab, encode_vtab, quantize

# tools/cli/cli_exit.h
CLI_OK, CLI_USAGE, CLI_INVALID_TASK, CLI_REFUSED_PATH, CLI_INFEASIBLE = 0, 1, 2, 3, 4


def assert_passes(task_file, outdir):
    """No violation; a warning (rows that do not resolve U) is shown in pytest's summary."""
    report = plancheck.check_plan(task_file, outdir)
    assert report["ok"], plancheck.format_report(report)
    for w in report["warnings"]:
        warnings.warn(f"{report['task']} ({report['method']}): {w['name']}: {w['detail']}", PlanWarning)
    return report


class PlanWarning(UserWarning):
    """A plan that passes but that plancheck warns about."""


# ---- every shipped task -------------------------------------------------------------------


@pytest.mark.parametrize("task_file", TASKS, ids=lambda p: p.stem)
def test_shipped_task_plans_and_passes_the_check(task_file, planned):
    outdir = planned(task_file.stem)
    assert sorted(os.listdir(outdir)) == ["plan.json", "table.csv", "table.vtab", "trajectory.csv"]
    report = assert_passes(task_file, outdir)
    assert report["method"] == "auto"
    limits = [c for c in report["checks"] if c["group"] == "limits"]
    assert limits, "no limit was checked"


CORPUS_GOOD = sorted((ROOT / "tests" / "data" / "tasks" / "good").glob("*.json"))


@pytest.mark.parametrize("task_file", CORPUS_GOOD, ids=lambda p: p.stem)
def test_corpus_task_plans_and_passes_the_check(task_file, tmp_path):
    """Every valid task of the corpus plans (its checks passing: exit 0) and its outputs pass
    the independent check, whatever the method and settings it asks for."""
    outdir = tmp_path / "out"
    proc = run_plan(task_file, outdir)
    assert proc.returncode == CLI_OK, f"{task_file.name}: exit {proc.returncode}: {proc.stderr}"
    assert_passes(task_file, outdir)


def test_slow_table_gets_the_fastest_loop_its_rate_allows(tmp_path):
    """planner_bounds plays at table_dt = 0.1 s: the default 30 Hz crossover is beyond what a
    10 Hz loop can have (the gain rule wants it below a fifth of Nyquist, 1 Hz here), so the
    version-2 table gets a slower loop instead of a refusal, and plan.json says which."""
    task_file = ROOT / "tests" / "data" / "tasks" / "good" / "planner_bounds.json"
    proc = run_plan(task_file, tmp_path)
    assert proc.returncode == CLI_OK, proc.stderr
    table = json.loads((tmp_path / "plan.json").read_text())["table"]
    assert table["version"] == 2
    nyquist = 0.5 / table["period_s"]
    for loop in table["loop"]:
        assert 0 < loop["bandwidth_hz"] < nyquist / 5, loop


def test_thesis_method_plans_passes_and_is_slower_than_auto(planned):
    task = TASK_DIR / "thesis_spiral.json"
    thesis = planned("thesis_spiral", "--method", "thesis")
    report = assert_passes(task, thesis)
    assert report["method"] == "thesis"
    auto = planned("thesis_spiral")
    tf_auto = json.loads((auto / "plan.json").read_text())["tf"]
    tf_thesis = json.loads((thesis / "plan.json").read_text())["tf"]
    assert tf_auto < tf_thesis, f"auto {tf_auto} s is not faster than the thesis method {tf_thesis} s"


# ---- refusals: exit code, message, and nothing written ------------------------------------


def variant(tmp_path, base, edit, name="variant.json"):
    data = json.loads((TASK_DIR / f"{base}.json").read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def run_into_empty_dir(tmp_path, task_file, *args):
    outdir = tmp_path / "out"
    outdir.mkdir()
    proc = run_plan(task_file, outdir, *args)
    assert os.listdir(outdir) == [], f"scara-plan wrote {os.listdir(outdir)} although it failed"
    return proc


def reference_failure(task_file, points=20001):
    """First gamma of a fine grid where the reference cannot follow the path."""
    task = load_task(task_file)
    gamma = np.linspace(0.0, task.path.gamma_f, points)
    with pytest.raises(KinematicsError) as err:
        Model(task).joint_path(gamma)
    return err.value, task.path.gamma_f / (points - 1)


@pytest.mark.parametrize("p0, p1", [([0.4, -0.1], [0.6, 0.0]), ([0.6, 0.0], [0.3, 0.1])],
                         ids=["ends_beyond_reach", "starts_beyond_reach"])
def test_path_leaving_the_workspace_is_refused(tmp_path, p0, p1):
    def edit(d):
        d["path"]["p0"], d["path"]["p1"] = p0, p1

    task = variant(tmp_path, "line", edit)
    proc = run_into_empty_dir(tmp_path, task)
    assert proc.returncode == CLI_REFUSED_PATH, proc.stderr
    m = re.search(r"refused at gamma = ([-+0-9.eE]+): (unreachable|near-singular)", proc.stderr)
    assert m, proc.stderr
    ref, step = reference_failure(task)
    assert m.group(2) == ref.reason
    # the C scans the path at SCARA_JPATH_SCAN + 1 points and names the first failing one
    scan = int(re.search(r"#define SCARA_JPATH_SCAN[ \t]+(\d+)",
                         (ROOT / "lib" / "core" / "scara_config.h").read_text()).group(1))
    c_step = load_task(task).path.gamma_f / scan
    assert -step - 1e-6 <= float(m.group(1)) - ref.gamma <= c_step + 1e-6, (m.group(1), ref.gamma, c_step)


def test_current_limit_below_coulomb_breakaway_is_infeasible(tmp_path):
    # joint 1 needs Fs / (N Kt) = 0.62 / (60 * 0.08) = 0.129 A just to move
    task = variant(tmp_path, "thesis_spiral", lambda d: d["motors"][0].update(I_max=0.1))
    proc = run_into_empty_dir(tmp_path, task)
    assert proc.returncode == CLI_INFEASIBLE, proc.stderr
    assert "infeasible" in proc.stderr and "I_max" in proc.stderr and "joint 1" in proc.stderr, proc.stderr
    assert "0.129" in proc.stderr, proc.stderr


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["robot"].pop("l1"), "robot.l1"),
    (lambda d: d["motors"][1].update(R=-1.0), "motors[1].R"),
    (lambda d: d.update(format="scara-task/2"), "format"),
], ids=["missing_l1", "negative_R", "wrong_format"])
def test_invalid_task_exits_2_naming_the_field(tmp_path, edit, field):
    task = variant(tmp_path, "thesis_spiral", edit)
    proc = run_into_empty_dir(tmp_path, task)
    assert proc.returncode == CLI_INVALID_TASK, proc.stderr
    assert f": {field}: " in proc.stderr, proc.stderr


@pytest.mark.parametrize("args", [
    [],
    ["{task}"],
    ["-o", "{out}"],
    ["{task}", "-o", "{out}", "--method", "fastest"],
    ["{task}", "-o", "{out}", "--grid", "5"],
    ["{task}", "-o", "{out}", "--control-points", "5"],
    ["{task}", "-o", "{out}", "--no-such-option"],
    ["{task}", "{task}", "-o", "{out}"],
], ids=["nothing", "no_outdir", "no_task", "bad_method", "grid_too_small", "too_few_control_points",
        "unknown_option", "two_tasks"])
def test_usage_errors_exit_1(tmp_path, args):
    outdir = tmp_path / "out"
    outdir.mkdir()
    argv = [a.format(task=TASK_DIR / "line.json", out=outdir) for a in args]
    proc = subprocess.run([str(PLAN), *argv], capture_output=True, text=True, timeout=60)
    assert proc.returncode == CLI_USAGE, (argv, proc.returncode, proc.stderr)
    assert proc.stderr.strip(), "no message"
    assert os.listdir(outdir) == []


# ---- the checker catches broken plans -----------------------------------------------------
#
# On a plan written here, not by scara-plan, so that these tests do not depend on the state
# of the optimiser: the septic smoothstep gamma = gamma_f P7(t / tf) at a slow tf, in exactly
# the planner's output formats, with the table made as the CLI makes it (Simpson, quantised).


def _p7(s):
    """P7(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7 and its first three derivatives."""
    return np.array([35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7,
                     140 * s**3 - 420 * s**4 + 420 * s**5 - 140 * s**6,
                     420 * s**2 - 1680 * s**3 + 2100 * s**4 - 840 * s**5,
                     840 * s - 5040 * s**2 + 8400 * s**3 - 4200 * s**4])


def write_synthetic_plan(task_file, outdir, tf, dense_factor=10):
    task = load_task(task_file)
    model, n, gf, dt = Model(task), task.robot.n, task.path.gamma_f, task.planner.table_dt

    def state(t):
        s = np.clip(np.asarray(t, float) / tf, 0.0, 1.0)
        return (gf * _p7(s) / tf ** np.arange(4)[:, None]).T

    def evaluate(t):
        x = state(t)
        return x, model.evaluate(x[:, 0], x[:, 1], x[:, 2], x[:, 3])

    N = int(np.ceil(tf / dt - 1e-9))
    t = np.arange(N + 1) * dt
    x, ref = evaluate(t)
    _, mid = evaluate((np.arange(N) + 0.5) * dt)
    volts = ((ref["U"][:N] + 4 * mid["U"] + ref["U"][1:]) / 6).T
    samples = np.array([quantize(v, 1000)[0] for v in volts])
    vtab = encode_vtab(samples, round(dt * 1e9), [1000] * n)
    header, _ = decode_vtab(vtab)
    dense = task.planner.grid * dense_factor
    _, d = evaluate(tf * np.arange(dense + 1) / dense)
    lo, hi = task.limits.q_min, task.limits.q_max
    # the limits a plan meets: U and I less the headroom left to the drive's loop
    limits = {"U": task.motors.U_max * (1 - task.planner.u_headroom),
              "I": task.motors.I_max * (1 - task.planner.i_headroom), "dI": task.motors.dI_max,
              "qd": task.limits.qd_max, "qdd": task.limits.qdd_max, "qddd": task.limits.qddd_max,
              "q": 0.5 * (hi - lo), "I_rms": task.motors.I_rms_max}
    peaks = {k: np.max(np.abs(d[k]), axis=0) for k in ("U", "I", "dI", "qd", "qdd", "qddd", "q")}
    w = np.full(dense + 1, 1.0 / dense)
    w[[0, -1]] *= 0.5
    peaks["I_rms"] = np.sqrt(w @ d["I"] ** 2)

    def js(v):
        return [float(a) if np.isfinite(a) else None for a in v]

    plan = {"format": "scara-plan/1", "task": task.name, "method": "synthetic", "status": "ok",
            "tf": tf, "grid": task.planner.grid, "dense_grid": dense,
            "max_violation_dense": max(float(np.max(peaks[k] / limits[k] - 1)) for k in limits
                                       if k != "q" and np.isfinite(limits[k]).any()),
            "active": [], "peaks": {k: js(v) for k, v in peaks.items()},
            "limits": {k: js(v) for k, v in limits.items()},
            "table": {"period_s": dt, "samples": N, "lsb_uV": [1000] * n,
                      "crc32c": header["joint_crc"]},
            "profile": {}}
    outdir.mkdir(parents=True, exist_ok=True)
    (outdir / "plan.json").write_text(json.dumps(plan, indent=1))
    (outdir / "table.vtab").write_bytes(vtab)
    rows = ["t," + ",".join(f"U{j + 1}" for j in range(n))]
    rows += [f"{k * dt:.6f}," + ",".join(f"{samples[j, k] * 1e-3:.6f}" for j in range(n)) for k in range(N)]
    (outdir / "table.csv").write_text("\n".join(rows) + "\n")
    cols = ["t", "gamma", "gamma_d", "gamma_dd", "gamma_ddd"] + [
        f"{c}{j + 1}" for c in ("q", "qd", "qdd", "U", "I") for j in range(n)]
    lines = [",".join(cols)]
    for k in range(N + 1):
        vals = [f"{t[k]:.6f}"] + [repr(float(v)) for v in x[k]]
        vals += [f"{ref[c][k, j]:.12g}" for c in ("q", "qd", "qdd", "U", "I") for j in range(n)]
        lines.append(",".join(vals))
    (outdir / "trajectory.csv").write_text("\n".join(lines) + "\n")
    return outdir


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory):
    """A plan that passes: thesis_rrp (every kind of limit is present), 2.5 x slower than its
    planned time so that no limit binds, and tf off the table grid."""
    task_file = TASK_DIR / "thesis_rrp.json"
    return task_file, write_synthetic_plan(task_file, tmp_path_factory.mktemp("synthetic"), 4.0004)


def broken_copy(tmp_path, outdir):
    copy = tmp_path / "plan"
    shutil.copytree(outdir, copy)
    return copy


def failed_checks(report):
    return {(c["group"], c["name"]) for c in report["violations"]}


@pytest.mark.parametrize("name, tf", [("thesis_spiral", 9.0004), ("line", 4.0)])
def test_checker_passes_a_slow_synthetic_plan(tmp_path, name, tf):
    task_file = TASK_DIR / f"{name}.json"
    report = assert_passes(task_file, write_synthetic_plan(task_file, tmp_path / "plan", tf))
    assert any(c["name"] == "U = 0 V at both ends (scara2r)" and c["ok"] for c in report["checks"])


def test_checker_passes_the_good_plan(good_plan):
    assert_passes(*good_plan)


def test_checker_catches_a_limit_the_plan_exceeds(good_plan, tmp_path):
    task_file, outdir = good_plan
    report = plancheck.check_plan(task_file, outdir)
    # the most binding current: lower its limit 1 % below what the plan reaches
    checks = [c for c in report["checks"] if c["group"] == "limits" and c["name"] == "I"]
    worst = max(checks, key=lambda c: c["value"] / c["bound"])
    j = worst["joint"] - 1
    task = variant(tmp_path, "thesis_rrp", lambda d: d["motors"][j].update(I_max=0.99 * worst["value"]))
    bad = plancheck.check_plan(task, outdir)
    assert ("limits", "I") in failed_checks(bad)


def test_checker_catches_a_wrong_table_sample(good_plan, tmp_path):
    task_file, outdir = good_plan
    copy = broken_copy(tmp_path, outdir)
    header, samples = decode_vtab((copy / "table.vtab").read_bytes())
    samples = samples.copy()
    samples[0, len(samples[0]) // 2] += 2  # 2 LSB: a valid table, a wrong voltage
    (copy / "table.vtab").write_bytes(encode_vtab(samples, header["period_ns"], header["lsb_uv"]))
    failed = failed_checks(plancheck.check_plan(task_file, copy))
    assert ("table", "samples = Simpson mean of reference U") in failed


def test_checker_catches_a_corrupt_table(good_plan, tmp_path):
    task_file, outdir = good_plan
    copy = broken_copy(tmp_path, outdir)
    data = bytearray((copy / "table.vtab").read_bytes())
    data[100] ^= 0x01
    (copy / "table.vtab").write_bytes(bytes(data))
    assert ("table", "table.vtab valid") in failed_checks(plancheck.check_plan(task_file, copy))


def test_checker_catches_a_state_column_that_disagrees(good_plan, tmp_path):
    task_file, outdir = good_plan
    copy = broken_copy(tmp_path, outdir)
    lines = (copy / "trajectory.csv").read_text().splitlines()
    header = lines[0].split(",")
    row = lines[len(lines) // 2].split(",")
    i = header.index("qd2")
    row[i] = repr(float(row[i]) * (1 + 1e-6))
    lines[len(lines) // 2] = ",".join(row)
    (copy / "trajectory.csv").write_text("\n".join(lines) + "\n")
    assert ("state", "qd = reference") in failed_checks(plancheck.check_plan(task_file, copy))


def test_checker_catches_a_wrong_tf(good_plan, tmp_path):
    task_file, outdir = good_plan
    copy = broken_copy(tmp_path, outdir)
    plan = json.loads((copy / "plan.json").read_text())
    plan["tf"] += 2 * plan["table"]["period_s"]
    (copy / "plan.json").write_text(json.dumps(plan))
    assert ("time", "(N-1) T < tf <= N T") in failed_checks(plancheck.check_plan(task_file, copy))


def test_checker_cli_exit_codes(good_plan, tmp_path):
    task_file, outdir = good_plan
    cmd = [sys.executable, "-m", "scara_ref.plancheck", str(task_file)]
    ok = subprocess.run(cmd + [str(outdir)], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "verdict: PASS" in ok.stdout
    copy = broken_copy(tmp_path, outdir)
    (copy / "table.vtab").write_bytes(b"VTAB")
    bad = subprocess.run(cmd + [str(copy)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and "verdict: FAIL" in bad.stdout, bad.stdout + bad.stderr
    (copy / "trajectory.csv").unlink()
    gone = subprocess.run(cmd + [str(copy)], capture_output=True, text=True, timeout=120)
    assert gone.returncode == 1 and "missing trajectory.csv" in gone.stdout
