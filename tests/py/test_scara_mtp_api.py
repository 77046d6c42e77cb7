"""The Python binding (tools/scara_mtp): the same plans, files, errors and simulations as the
CLIs, with the GIL released while C runs.

The CLIs are the oracle: scara-plan and scara-sim call the same library through their own C
code, so equal results mean the binding passes the task, the settings and the table through
unchanged. Comparisons are exact (file bytes; sim.json's numbers within cJSON's printing, see
CJSON_REL) because both sides run the same double arithmetic on the same inputs; plan.json
differs only in its wall_s and cpu_s lines (the planner's own timing).
"""

import json
import math
import os
import shutil
import stat
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import BUILD, ROOT, TASKS, fail_on_call

import scara_mtp as sm
from scara_mtp import files as sm_files

PLAN = BUILD / "bin" / "scara-plan"
SIM = BUILD / "bin" / "scara-sim"
BAD = ROOT / "tests" / "data" / "tasks" / "bad"
LINE = ROOT / "tools" / "tasks" / "line.json"
RRP = ROOT / "tools" / "tasks" / "thesis_rrp.json"
FILES = ("plan.json", "table.vtab", "table.csv", "trajectory.csv")
TIMEOUT = 600
# sim.json is printed by cJSON, which prints 15 digits when they read back within
# DBL_EPSILON x the value (its compare_double), so a printed number may be 1 ulp off the
# double computed: the same computation agrees within 2 ulp
CJSON_REL = 2 * 2.220446049250313e-16


def cli_plan(task, outdir, *args):
    return subprocess.run([str(PLAN), str(task), "-o", str(outdir), "--quiet", *map(str, args)],
                          capture_output=True, text=True, timeout=TIMEOUT)


def without_wall(text: bytes) -> list[bytes]:
    timing = (b'"wall_s"', b'"cpu_s"')
    return [line for line in text.splitlines() if not line.lstrip().startswith(timing)]


@pytest.fixture(scope="module")
def line_plan():
    return sm.plan(LINE)


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_plan_gives_the_clis_tf_and_bytes_on_every_shipped_task(task, tmp_path):
    proc = cli_plan(task, tmp_path / "cli")
    assert proc.returncode == 0, proc.stderr
    p = sm.plan(task)
    cli_json = json.loads((tmp_path / "cli" / "plan.json").read_text())
    assert f"{p.tf:.9g}" == f"{cli_json['tf']:.9g}"  # plan.json prints %.9g
    assert f"{p.dense_dt_max:.6g}" == f"{cli_json['dense_dt_max']:.6g}"  # and this %.6g
    assert p.dense_dt_max >= p.tf / p.dense_grid * (1 - 1e-12)  # the largest spacing, not less than the mean
    p.save(tmp_path / "py")
    for name in ("table.vtab", "table.csv", "trajectory.csv"):
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    assert without_wall((tmp_path / "py" / "plan.json").read_bytes()) == \
        without_wall((tmp_path / "cli" / "plan.json").read_bytes())
    # the arrays are the files' content
    assert p.table.shape == (p.task.n_joints, cli_json["table"]["samples"])
    assert p.trajectory["t"][-1] == pytest.approx(p.table.shape[1] * p.table_period, abs=1e-6)
    assert p.max_violation_dense == pytest.approx(cli_json["max_violation_dense"], rel=1e-5)  # %.6g


def test_plan_of_a_dict_is_the_plan_of_its_file(line_plan):
    task = json.loads(LINE.read_text())
    p = sm.plan(task)
    assert p.files["table.vtab"] == line_plan.files["table.vtab"]
    assert p.task.source == "<dict>"


def test_plan_overrides_act_as_the_cli_flags(tmp_path):
    proc = cli_plan(LINE, tmp_path / "cli", "--method", "thesis", "--grid", "800")
    assert proc.returncode == 0, proc.stderr
    p = sm.plan(LINE, method="thesis", grid=800)
    assert p.method == "thesis" and p.grid == 800
    assert p.files["table.vtab"] == (tmp_path / "cli" / "table.vtab").read_bytes()


def test_table_version_and_loop_as_scara_plan_writes_them(tmp_path):
    """--table-version 1 (open-loop voltages) is the setting table_version=1; the default
    version-2 plan carries the loop the render designed."""
    proc = cli_plan(LINE, tmp_path / "v1", "--table-version", "1", "--grid", "500", "--control-points", "15")
    assert proc.returncode == 0, proc.stderr
    p1 = sm.plan(LINE, grid=500, control_points=15, table_version=1)
    assert p1.table_version == 1 and p1.loop == []
    assert p1.files["table.vtab"] == (tmp_path / "v1" / "table.vtab").read_bytes()
    p2 = sm.plan(LINE, grid=500, control_points=15)
    assert p2.table_version == 2 and len(p2.loop) == 2 and all(lp["kp"] > 0 for lp in p2.loop)


@pytest.mark.parametrize("kwargs", [{"method": "fast"}, {"grid": 5}, {"grid": 2.5}, {"control_points": 9},
                                    {"control_points": 10_000}])
def test_plan_refuses_bad_overrides_before_planning(kwargs):
    with pytest.raises(ValueError):
        sm.plan(LINE, **kwargs)


def test_plan_refuses_an_unknown_keyword():
    with pytest.raises(TypeError, match="colour"):
        sm.plan(LINE, colour="red")


def _bad_files():
    rows = [line.split("\t") for line in (BAD / "EXPECTED.tsv").read_text().splitlines()
            if line and not line.startswith("#")]
    return [(BAD / f, field) for f, field in rows]


def test_task_errors_carry_the_c_field_path_and_the_clis_line():
    bad = _bad_files()
    assert len(bad) > 100
    proc = subprocess.run([str(BUILD / "bin" / "scara-task-check"), *[str(f) for f, _ in bad]],
                          capture_output=True, text=True, timeout=TIMEOUT)
    cli_lines = {line.split(": ", 1)[0]: line for line in (proc.stdout + proc.stderr).splitlines()}
    for f, field in bad:
        with pytest.raises(sm.TaskError) as ei:
            sm.load_task(f)
        err = ei.value
        assert err.field == field, f.name
        assert err.status == "SCARA_E_FORMAT" and err.file == str(f)
        assert str(err) == cli_lines[str(f)], f.name
        assert str(err) == f"{f}: {err.field}: {err.reason}"


def test_task_error_of_a_dict_names_the_field():
    task = json.loads(LINE.read_text())
    task["motors"][1]["R"] = -1.0
    with pytest.raises(sm.TaskError) as ei:
        sm.plan(task)
    assert ei.value.field == "motors[1].R" and ei.value.file == "<dict>"
    assert str(ei.value).startswith("motors[1].R: ")


def test_unreadable_task_file_is_a_task_error_at_dollar(tmp_path):
    with pytest.raises(sm.TaskError) as ei:
        sm.load_task(tmp_path / "missing.json")
    assert ei.value.status == "SCARA_E_IO" and ei.value.field == "$"


def _variant(**changes):
    t = json.loads(LINE.read_text())
    for path, value in changes.items():
        obj = t
        keys = path.split(".")
        for k in keys[:-1]:
            obj = obj[int(k)] if k.isdigit() else obj[k]
        obj[int(keys[-1]) if keys[-1].isdigit() else keys[-1]] = value
    return t


@pytest.mark.parametrize("change,exc,code", [
    ({"path.p1": [0.7, 0.0]}, sm.PathRefusedError, 3),      # beyond l1 + l2 = 0.51 m
    ({"motors.0.I_max": 0.01}, sm.InfeasibleError, 4),       # below the Coulomb friction's current
])
def test_planner_failures_raise_what_the_cli_exits_with(change, exc, code, tmp_path):
    task = _variant(**change)
    (tmp_path / "t.json").write_text(json.dumps(task))
    proc = cli_plan(tmp_path / "t.json", tmp_path / "out")
    assert proc.returncode == code
    with pytest.raises(exc) as ei:
        sm.plan(task)
    assert isinstance(ei.value, sm.PlanError)
    assert ei.value.message in proc.stderr  # the planner's own message, as the CLI prints it
    if exc is sm.PathRefusedError:
        assert 0 < ei.value.fail_gamma < task_gamma_f(task)


def task_gamma_f(task):
    return math.dist(task["path"]["p0"], task["path"]["p1"])


def test_plan_control_points_raises_the_count_only_where_the_knots_are_predicted_to_lose_much():
    """The automatic number of coefficients (scara_plan_control_points): all_joint_limits, whose
    knots of 60 the planner predicts to lose 0.57 % of the interior's time (over its 0.44 %),
    gets 4/3 of them, line (0.09 %) keeps 60; a given count is taken as it is, and more
    coefficients are predicted to lose less."""
    ajl = ROOT / "tests" / "data" / "tasks" / "good" / "all_joint_limits.json"
    auto = sm.plan_control_points(ajl)
    assert auto["k"] == 80 and auto["loss"] > 0.0044
    fixed = sm.plan_control_points(ajl, control_points=70)
    assert fixed["k"] == 70 and fixed["loss"] < auto["loss"]
    line = sm.plan_control_points(LINE)
    assert line["k"] == 60 and line["loss"] < 0.0044


def test_plan_gap_starts_its_levels_at_the_count_the_default_plan_uses():
    """scara_plan_gap resolves the automatic count itself (a library caller gets the CLI's levels)
    and plans each level with exactly its count; its first level is the default plan."""
    ajl = ROOT / "tests" / "data" / "tasks" / "good" / "all_joint_limits.json"
    g = sm.plan_gap(ajl, grid=1000)
    assert g["k"] == [80, 107, 133]
    assert g["tf"][0] == sm.plan(ajl, grid=1000).tf


def test_plan_ends_on_finer_knots_by_the_warm_start_without_a_jerk_limit_and_the_refine_with_one():
    """Round 7 (lib/plan/README.md): thesis_spiral_torque (no jerk limit, knots of 60 predicted
    to lose 0.31 % without headroom) moves to a finer basis by the warm start and keeps it;
    thesis_rrp (jerk limits, 0.28 %) takes the refine instead; line (0.09 %) neither."""
    tst = sm.plan(ROOT / "tools" / "tasks" / "thesis_spiral_torque.json", u_headroom=0.0, i_headroom=0.0)
    assert (tst.warm_from, tst.warm_kept, tst.refine_steps) == (60, True, 0)
    assert tst.warm_tf_from > 0.0
    rrp = sm.plan(RRP, u_headroom=0.0, i_headroom=0.0)
    assert rrp.warm_from == 0 and rrp.refine_steps > 0
    assert rrp.tf_refine_out < rrp.tf_refine_in
    line = sm.plan(LINE)
    assert (line.warm_from, line.refine_steps) == (0, 0)


def test_path_margins_and_plan_gap_say_what_scara_info_and_scara_plan_gap_print(tmp_path):
    """The planner's path analysis, static check and gap (lib/plan), through the binding, as
    the CLIs print them (they print 3 to 6 digits: compared at that precision)."""
    info = subprocess.run([str(BUILD / "bin" / "scara-info"), str(LINE)], capture_output=True, text=True,
                          timeout=TIMEOUT).stdout
    m = sm.path_margins(LINE)
    assert m["ok"] and m["static"]["ok"]
    assert f"min |sin q2| = {m['min_abs_sin_q2']:.3f}" in info
    assert f"tip {m['min_reach']:.3f} .. {m['max_reach']:.3f} m" in info
    assert f"minimum time {m['t_velocity']:.4f} s" in info
    assert f"({m['static']['breakaway_current'][0]:.3f} A, I_max" in info
    far = _variant(**{"path.p1": [0.7, 0.0]})
    assert not sm.path_margins(far)["ok"] and "gamma" in sm.path_margins(far)["message"]
    # a joint range the path leaves: followable, but no timing meets it (scara-info says the same)
    q_max = [m["q_max"][0] + 1.0, m["q_max"][1] - 0.1]
    narrow = _variant(**{"limits.q_min": [m["q_min"][0] - 1.0, m["q_min"][1] - 1.0], "limits.q_max": q_max})
    s = sm.path_margins(narrow)
    assert s["ok"] and not s["static"]["ok"]
    assert s["static"]["message"].startswith("infeasible: the path leaves the range of joint 2")
    proc = cli_plan(LINE, tmp_path / "g", "--gap", "--grid", "500", "--control-points", "15")
    assert proc.returncode == 0, proc.stderr
    g = sm.plan_gap(LINE, grid=500, control_points=15)
    assert g["k"] == [15, 20, 25]
    assert f"gap {100 * g['gap']:+.3f} % to t_f(K -> inf) = {g['tf_inf']:.6f} s" in proc.stdout
    assert ", ".join(f"{t:.6f}" for t in g["tf"]) in proc.stdout


def test_plan_exposes_nlopts_records_and_the_excess_per_limit(line_plan):
    assert line_plan.solves and all(r["evaluations"] > 0 and r["grid"] > 0 for r in line_plan.solves)
    assert sum(r["evaluations"] for r in line_plan.solves) <= line_plan.iterations
    worst = max(float(np.max(v)) for v in line_plan.excess.values())
    assert worst == pytest.approx(line_plan.max_violation_dense, abs=1e-12)


def test_progress_callback_sees_the_solve_and_its_exception_is_raised():
    seen = []
    p = sm.plan(LINE, grid=500, control_points=15, progress=seen.append)
    assert seen and all(isinstance(s, sm.Progress) for s in seen)
    assert [s.iteration for s in seen] == sorted(s.iteration for s in seen)
    assert seen[-1].iteration <= p.iterations

    def boom(_):
        raise RuntimeError("stop")

    with pytest.raises(RuntimeError, match="stop"):
        sm.plan(LINE, grid=500, control_points=15, progress=boom)


def _two_threads_beside_a_ticker(call):
    """call(0) and call(1) in two threads released together, while a third thread records
    time.monotonic() every ~1 ms; returns ([call(0), call(1)], ticks)."""
    ticks, out = [], [None, None]
    stop = threading.Event()
    barrier = threading.Barrier(2)

    def ticker():
        while not stop.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.001)

    def run(k):
        barrier.wait()
        out[k] = call(k)

    th = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    tt = threading.Thread(target=ticker)
    tt.start()
    for t in th:
        t.start()
    for t in th:
        t.join()
    stop.set()
    tt.join()
    return out, ticks


def test_plan_releases_the_gil_two_plans_overlap_in_threads():
    """Two plans in two threads: their C solves (Plan.solve_interval, taken right around the
    call) overlap, and a third Python thread keeps running meanwhile. Were the GIL held in C,
    the ticker would stall for a whole solve and the solves would be disjoint. With 100
    coefficients, so that a solve lasts ~2 s whatever the default plan costs (the default RRP
    plan went 0.5 -> 0.19 s and made the first check below meaningless)."""
    plans, ticks = _two_threads_beside_a_ticker(lambda k: sm.plan(RRP, control_points=100))
    (a0, a1), (b0, b1) = plans[0].solve_interval, plans[1].solve_interval
    shortest = min(a1 - a0, b1 - b0)
    overlap = min(a1, b1) - max(a0, b0)
    assert shortest > 0.2  # long enough for the checks below to mean something
    assert overlap > 0.5 * shortest
    inside = np.array([t for t in ticks if max(a0, b0) <= t <= min(a1, b1)])
    # the ticker sleeps 1 ms; on 2 shared cores with two solves running it may wait a few
    # scheduler slices, never a solve's length
    assert len(inside) > 10
    assert np.max(np.diff(inside)) < 0.25 * shortest


def test_plan_reports_the_cpu_time_of_its_solve_on_the_calling_thread():
    """Plan.solve_cpu is this thread's CPU time inside scara_plan_solve: more than nothing, no
    more than the whole plan() call took of this thread, and no more than the solve's wall time
    (one thread cannot use more CPU than time passes)."""
    c0 = time.thread_time()
    p = sm.plan(LINE)
    whole = time.thread_time() - c0
    a0, a1 = p.solve_interval
    assert 0 < p.solve_cpu <= whole
    assert p.solve_cpu <= (a1 - a0) + 1e-3  # 1 ms: the two clocks are read a few calls apart


@pytest.fixture(scope="module")
def py_plans():
    """sm.plan of a shipped task, made once per module: plans[task]."""
    made = {}

    class Plans:
        def __getitem__(self, task):
            if task not in made:
                made[task] = sm.plan(task)
            return made[task]

    return Plans()


def _cli_sim(task, plan_dir, out, *args):
    proc = subprocess.run([str(SIM), str(task), str(plan_dir / "table.vtab"), "-o", str(out), "--plan",
                           str(plan_dir / "trajectory.csv"), *args], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "sim.json").read_text())


def _same(a, b):
    """Equal to scara-sim's printed double (cJSON, CJSON_REL); None is JSON's null (scara-sim
    prints a non-finite number, e.g. an unlimited quantity's limit, as null)."""
    if b is None:
        return a is None or not math.isfinite(a)
    return a == pytest.approx(b, rel=CJSON_REL, abs=0)


def assert_same_figures(s, ref):
    """Every figure of sim.json (tools/cli/scara_sim.c) against the Simulation's."""
    assert s.loop == ref["loop"]["mode"]
    assert s.table_version == ref["table"]["version"]
    d, f, h = ref["path_distance"], ref["final"], ref["hold"]
    pairs = {"max_path_distance": (s.max_path_distance, d["max_m"]), "t_max_distance": (s.t_max_distance, d["t_at_max_s"]),
             "path_rms": (s.path_rms, d["rms_m"]), "distance_at_tf": (s.distance_at_tf, d["at_tf_m"]),
             "error_at_tf": (s.error_at_tf, f["error_at_tf_m"]),
             "error_after_settle": (s.error_after_settle, f["error_after_settle_m"]),
             "tracking_error": (s.tracking_error, ref["plan"]["tip_error_max_m"]),
             "tracking_rms": (s.tracking_rms, ref["plan"]["tip_error_rms_m"]),
             "hold_duration": (s.hold_duration, h["duration_s"]), "hold_error": (s.hold_error, h["tip_error_max_m"]),
             "energy_residual": (s.energy_residual, ref["energy"]["at_end"]["residual_J"])}
    for j in range(s.task.n_joints):
        for name in sm.api.PEAK_NAMES:
            for key in ("peak", "limit", "ratio", "over_by"):
                pairs[f"peaks[{name}][{key}][{j}]"] = (s.peaks[name][key][j], ref["peaks"][name][key][j])
        pairs[f"q_min[{j}]"] = (s.q_min[j], ref["peaks"]["q_min"][j])
        pairs[f"q_max[{j}]"] = (s.q_max[j], ref["peaks"]["q_max"][j])
        pairs[f"hold_joint_error[{j}]"] = (s.hold_joint_error[j], h["joint_error_max"][j])
        pairs[f"hold_u_peak[{j}]"] = (s.hold_u_peak[j], h["U_peak"][j])
        pairs[f"hold_i_peak[{j}]"] = (s.hold_i_peak[j], h["I_peak"][j])
        if s.loop == "closed":
            rj, dj = ref["loop"]["joints"][j], s.drives[j]
            pairs[f"saturated_s[{j}]"] = (s.saturated_s[j], rj["saturated_s"])
            pairs[f"error_peak[{j}]"] = (dj["error_peak"], rj["error_peak"])
            assert (dj["state"], dj["fault"], dj["done_crc_ok"]) == (rj["drive_state"], rj["fault"], rj["done_crc_matches"])
    wrong = {k: v for k, v in pairs.items() if not _same(*v)}
    assert not wrong, wrong
    assert {n: s.peaks[n]["within"] for n in sm.api.PEAK_NAMES} == {n: ref["peaks"][n]["within"] for n in sm.api.PEAK_NAMES}
    assert s.peaks_within == ref["peaks"]["all_within"]
    assert s.stats["steps"] == ref["cvode"]["steps"] and s.stats["restarts"] == ref["cvode"]["restarts"]
    assert s.drives_ok == (ref["loop"]["drives_ok"] if s.loop == "closed" else None)
    assert s.passed() == ref["verdict"]["pass"]


MODES = {"closed": ([], {}), "open-loop": (["--open-loop"], {"open_loop": True}),
         "closed-perturbed": (["--perturb", "inertia=+10%,R=+5%"], {"perturb": "inertia=+10%,R=+5%"})}


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_simulate_gives_scara_sims_figures_closed_and_open_loop(task, mode, tmp_path, py_plans):
    """A version-2 table (scara-plan's default) closed loop through the drive cores, its
    feed-forward alone (--open-loop), and closed loop under model errors: every figure
    scara-sim prints in sim.json, the same double (both run tools/cosim and lib/sim on the
    same inputs; the figures are computed from the same points in the same order)."""
    args, kwargs = MODES[mode]
    p = py_plans[task]
    assert p.table_version == 2
    p.save(tmp_path / "plan")
    ref = _cli_sim(task, tmp_path / "plan", tmp_path / "sim", *args)
    s = sm.simulate(task, p, **kwargs)
    assert s.loop == ("open" if mode == "open-loop" else "closed")
    assert_same_figures(s, ref)
    if s.loop == "closed":
        # one point a tick, with each drive's error of that tick: sim.csv's e1.. columns
        assert s.loop_error.shape == (len(s.t), s.task.n_joints)
        rows = np.loadtxt(tmp_path / "sim" / "sim.csv", delimiter=",", skiprows=1, ndmin=2)
        assert rows.shape[0] == len(s.t)
        np.testing.assert_allclose(rows[:, -s.task.n_joints:], s.loop_error, rtol=1e-6, atol=0)  # %.6e in the CSV
        # the default settle, 0.5 s, of drive ticks holding the last reference (times k T: rounding)
        assert s.hold_duration == pytest.approx(0.5, abs=1e-12)


def test_simulate_a_version1_table_and_perturbation_sets_as_scara_sim(tmp_path, py_plans):
    """A version-1 table plays open loop whatever open_loop says; perturb="combined" is
    scara-sim's combined set."""
    p1 = sm.plan(LINE, table_version=1)
    p1.save(tmp_path / "plan")
    ref = _cli_sim(LINE, tmp_path / "plan", tmp_path / "sim", "--perturb", "combined")
    s = sm.simulate(LINE, p1, perturb="combined")
    assert s.loop == "open" and s.table_version == 1 and s.drives is None and s.loop_error is None
    assert_same_figures(s, ref)
    assert s.max_path_distance > 1e-3  # open loop a model error costs millimetres (README's table)
    closed = sm.simulate(LINE, py_plans[LINE], perturb="combined")
    assert closed.max_path_distance < 0.1 * s.max_path_distance  # the loop is what keeps the tip


def test_simulate_takes_a_vtab_file_or_volts(tmp_path, line_plan):
    line_plan.save(tmp_path)
    a = sm.simulate(LINE, tmp_path / "table.vtab")
    assert a.loop == "closed" and a.tracking_error is None
    assert a.max_path_distance == sm.simulate(LINE, line_plan).max_path_distance
    b = sm.simulate(LINE, (line_plan.table, line_plan.table_period))  # volts only: open loop
    c = sm.simulate(LINE, (tmp_path / "table.vtab").read_bytes(), open_loop=True)
    assert b.loop == c.loop == "open" and b.max_path_distance == c.max_path_distance
    with pytest.raises(ValueError, match="joints"):
        sm.simulate(RRP, line_plan)
    with pytest.raises(ValueError, match="perturb"):
        sm.simulate(LINE, line_plan, perturb="mass=+10%")
    with pytest.raises(ValueError, match="open-loop options"):
        sm.simulate(LINE, line_plan, hold="linear")
    with pytest.raises(ValueError, match="encoder_cpr"):
        sm.simulate(LINE, line_plan, encoder_cpr=0)


def test_simulate_refuses_a_version2_table_the_drives_cannot_tick_with_the_reason(tmp_path):
    """As scara-sim: a period that is not whole microseconds cannot be played closed loop."""
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref import vtab
    loop = [dict(q_lsb_p=1000, q0=0, u_sat_uv=20_000_000, u_hold=0, safe_state=0, kp=1.0, ki=0.0,
                 kd=0.0, tau_d=0.0, e_max=1.0)] * 2
    data = vtab.encode_vtab2(np.zeros((2, 10), dtype=np.int16), np.zeros((2, 10), dtype=np.int64), 1500,
                             [1000, 1000], loop)
    with pytest.raises(sm.SimulationError, match="whole microseconds") as exc:
        sm.simulate(LINE, data)
    assert exc.value.status == "SCARA_E_FORMAT"
    assert sm.simulate(LINE, data, open_loop=True).loop == "open"  # its feed-forward still plays


def test_closed_loop_simulations_release_the_gil_and_run_independently_in_threads(py_plans):
    """Two closed-loop runs in two threads overlap in time, a third Python thread keeps
    ticking meanwhile, and each gives the figures of the same run alone (the drive cores and
    their ports belong to the run: nothing is shared)."""
    spiral = TASKS[[t.stem for t in TASKS].index("thesis_spiral")]
    jobs = [(spiral, py_plans[spiral], "inertia=+10%"), (RRP, py_plans[RRP], "")]
    alone = [sm.simulate(t, p, perturb=x) for t, p, x in jobs]
    spans = [None, None]

    def run(k):
        t0 = time.monotonic()
        r = sm.simulate(jobs[k][0], jobs[k][1], perturb=jobs[k][2])
        spans[k] = (t0, time.monotonic())
        return r

    out, ticks = _two_threads_beside_a_ticker(run)
    for a, b in zip(alone, out):
        assert b.loop == "closed"
        assert np.array_equal(a.q, b.q) and np.array_equal(a.u, b.u) and np.array_equal(a.loop_error, b.loop_error)
    (a0, a1), (b0, b1) = spans
    c_wall = min(s.stats["wall_time"] for s in out)  # the C run alone, without the Python around it
    overlap = min(a1, b1) - max(a0, b0)
    assert c_wall > 0.2  # long enough for the checks below to mean something
    assert overlap > 0.5 * c_wall
    inside = np.array([t for t in ticks if max(a0, b0) <= t <= min(a1, b1)])
    # the ticker sleeps 1 ms; on 2 shared cores it may wait a few scheduler slices, never a run's length
    assert len(inside) > 10
    assert np.max(np.diff(inside)) < 0.25 * c_wall


def test_check_runs_the_reference_recheck(line_plan, tmp_path):
    report = sm.check(LINE, line_plan)
    assert report["ok"] and not report["violations"]
    assert report["tf"] == pytest.approx(line_plan.tf, rel=1e-8)
    # a plan whose table no longer matches its trajectory fails the re-check
    line_plan.save(tmp_path)
    tab = bytearray((tmp_path / "table.csv").read_bytes())
    lines = tab.decode().splitlines()
    cols = lines[400].split(",")
    cols[1] = f"{float(cols[1]) + 0.5:.6f}"
    lines[400] = ",".join(cols)
    (tmp_path / "table.csv").write_text("\n".join(lines) + "\n")
    assert not sm.check(LINE, tmp_path)["ok"]


# ---- Plan.save: the set is replaced whole or not at all ----------------------------------------

def test_save_replaces_the_four_files_and_keeps_the_rest(line_plan, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for n in FILES:
        (out / n).write_text("old")
    (out / "notes.txt").write_text("mine")
    (out / "sim").mkdir()
    (out / "sim" / "sim.json").write_text("{}")
    line_plan.save(out)
    for n in FILES:
        assert (out / n).read_bytes() == line_plan.files[n]
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "sim" / "sim.json").read_text() == "{}"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left


def test_save_that_fails_midway_leaves_the_old_set(line_plan, tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    for n in FILES:
        (out / n).write_text("old")
    calls = fail_on_call(monkeypatch, sm_files, "_write_new", 3)
    with pytest.raises(OSError):
        line_plan.save(out)
    assert len(calls) == 3
    assert all((out / n).read_text() == "old" for n in FILES)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_save_writes_into_a_special_file_instead_of_renaming_over_it(line_plan, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink("/dev/null", out / "trajectory.csv")
    line_plan.save(out)
    assert os.readlink(out / "trajectory.csv") == "/dev/null"
    assert (out / "table.vtab").read_bytes() == line_plan.files["table.vtab"]


def test_save_writes_through_a_symlink_and_keeps_modes_as_the_cli(line_plan, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    elsewhere = tmp_path / "drive" / "current.vtab"
    elsewhere.parent.mkdir()
    elsewhere.write_bytes(b"old table")
    os.symlink(os.path.relpath(elsewhere, out), out / "table.vtab")
    (out / "plan.json").write_text("old")
    os.chmod(out / "plan.json", 0o600)
    line_plan.save(out)
    assert (out / "table.vtab").is_symlink()
    assert elsewhere.read_bytes() == line_plan.files["table.vtab"]
    assert stat.S_IMODE(os.stat(out / "plan.json").st_mode) == 0o600
    assert (out / "plan.json").read_bytes() == line_plan.files["plan.json"]
    assert not [p for p in elsewhere.parent.iterdir() if p.name.startswith(".")]
    (out / "table.csv").unlink()
    (out / "table.csv").mkdir()
    with pytest.raises(IsADirectoryError):
        line_plan.save(out)
    assert (out / "plan.json").read_bytes() == line_plan.files["plan.json"]


def test_save_refuses_a_file_in_place_of_the_directory(line_plan, tmp_path):
    f = tmp_path / "out"
    f.write_text("a file")
    with pytest.raises(NotADirectoryError):
        line_plan.save(f)
    assert f.read_text() == "a file"
    with pytest.raises(OSError):
        line_plan.save("/dev/null")


def test_save_creates_a_new_directory_with_the_umask_mode(line_plan, tmp_path):
    old = os.umask(0o027)
    try:
        line_plan.save(tmp_path / "a" / "b")
    finally:
        os.umask(old)
    mode = stat.S_IMODE(os.stat(tmp_path / "a" / "b").st_mode)
    assert mode == 0o750
    assert stat.S_IMODE(os.stat(tmp_path / "a" / "b" / "plan.json").st_mode) == 0o640


@pytest.mark.parametrize("readme", ["README.md", "tools/scara_mtp/README.md"])
def test_readme_notebook_example_runs(readme):
    text = (ROOT / readme).read_text()
    start = text.index("```python\nimport scara_mtp as sm\n")
    code = text[start + len("```python\n"):text.index("```", start + 10)]
    assert len(code.strip().splitlines()) == 5  # the five lines the README promises
    out = ROOT / "build" / "out" / "line"
    shutil.rmtree(out, ignore_errors=True)
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        exec(compile(code, readme, "exec"), {})
    finally:
        os.chdir(cwd)
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)


def _demo(task, plan_dir):
    return subprocess.run([sys.executable, "-m", "scara_mtp.demo", str(task), str(plan_dir)], capture_output=True,
                          text=True, timeout=TIMEOUT, cwd=ROOT)


def test_demo_line_shows_the_python_plan_identical_to_the_clis_and_its_closed_loop_run(tmp_path):
    """make demo's Python line (tools/demo.sh: python -m scara_mtp.demo TASK OUT after
    scara-plan TASK -o OUT): one line, the CLI's t_f, the table byte-identical, closed loop."""
    assert cli_plan(LINE, tmp_path / "cli").returncode == 0
    proc = _demo(LINE, tmp_path / "cli")
    assert proc.returncode == 0, proc.stderr
    (line,) = proc.stdout.splitlines()
    tf = json.loads((tmp_path / "cli" / "plan.json").read_text())["tf"]
    assert line.startswith(f"python ({sm.library_version()}): scara_mtp.plan(")
    assert f"tf = {tf:.4f} s" in line and "byte-identical to scara-plan's: True" in line
    assert "simulate (closed loop)" in line and line.endswith("PASS")


def test_demo_line_says_so_when_the_clis_table_differs(tmp_path):
    assert cli_plan(LINE, tmp_path / "cli", "--grid", 500).returncode == 0  # another plan than the default's
    proc = _demo(LINE, tmp_path / "cli")
    assert proc.returncode == 1 and "byte-identical to scara-plan's: False" in proc.stdout


# ---- the build ---------------------------------------------------------------------------------

def _load_builder():
    import importlib.util
    spec = importlib.util.spec_from_file_location("scara_mtp_build", ROOT / "tools/scara_mtp/scara_mtp/_build.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("old,new", [
    ("    unsigned grid;\n    double table_dt;", "    double grid;\n    double table_dt;"),
    ("scara_status_t scara_plan_solve(const scara_plan_problem_t *problem, scara_plan_result_t *res);",
     "scara_status_t scara_plan_solve(const scara_plan_problem_t *problem, scara_robot_t *res);"),
], ids=["field-type", "prototype"])
def test_a_declaration_that_differs_from_the_header_fails_the_build(old, new, tmp_path):
    """The cdef is checked against the real headers: the binding cannot silently read a field
    or call a function with another layout than the C library's."""
    b = _load_builder()
    assert old in b.CDEF
    b.CDEF = b.CDEF.replace(old, new)
    ffi = b.make_ffi(absolute_sources=True)
    with pytest.raises(Exception, match="CompileError|VerificationError|failed"):
        ffi.compile(tmpdir=str(tmp_path))


def test_library_version_is_the_build_the_makefile_made():
    proc = subprocess.run(["make", "-s", "--no-print-directory", "print-build-id"], cwd=ROOT, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    assert sm.library_version() == proc.stdout.strip()


def _build_id(context, *files):
    proc = subprocess.run(["bash", str(ROOT / "tools/setup/build_id.sh"), *map(str, files)], input=context,
                          capture_output=True, text=True, check=True)
    return proc.stdout.strip()


def test_build_id_changes_with_any_byte_of_a_source_or_of_the_context_and_only_then(tmp_path):
    """tools/setup/build_id.sh, what the task hash's planner identity is made of."""
    a, b = tmp_path / "a.c", tmp_path / "b.h"
    a.write_bytes(b"int f(void) { return 1; }\n")
    b.write_bytes(b"#define N 4\n")
    ctx = "gcc (Debian 12.2.0-14) 12.2.0\n-O2\n2.7.1\n"
    first = _build_id(ctx, a, b)
    assert len(first) == 16 and all(c in "0123456789abcdef" for c in first)
    assert _build_id(ctx, a, b) == first  # the same inputs, the same identity
    ids = {first}
    a.write_bytes(b"int f(void) { return 2; }\n")
    ids.add(_build_id(ctx, a, b))
    ids.add(_build_id(ctx.replace("-O2", "-O3"), a, b))
    b.write_bytes(b"#define N 5\n")
    ids.add(_build_id(ctx, a, b))
    # the boundary between two files counts: moving a byte from one to the next is another build
    a.write_bytes(b"int f(void) { return 2; }\n#")
    b.write_bytes(b"define N 5\n")
    ids.add(_build_id(ctx, a, b))
    assert len(ids) == 5


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """`make install` into a staging folder: the prefix (libscara.{a,so}, libscara_cosim.{a,so},
    the headers, scara.pc)."""
    stage = tmp_path_factory.mktemp("stage")
    proc = subprocess.run(["make", "-s", "-C", str(ROOT), "install", f"DESTDIR={stage}", "PREFIX=/opt/scara"],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return stage / "opt" / "scara"


@pytest.mark.parametrize("kind", ["shared", "static"])
def test_pip_builds_the_package_against_an_installed_libscara(kind, installed, tmp_path):
    """pip wheel of a copy of tools/scara_mtp outside the repository, with SCARA_PREFIX naming
    what `make install` installs: its libscara.so and libscara_cosim.so (linked, the run path),
    or, in a prefix that has only the archives, the static libscara.a and libscara_cosim.a
    (linked in with the libraries of scara.pc). The wheel's extension loads and plans, with the
    C library from there."""
    if kind == "shared":
        prefix = installed
        assert (prefix / "lib" / "libscara.so").exists() and (prefix / "lib" / "libscara_cosim.so").exists()
    else:
        prefix = tmp_path / "prefix"
        shutil.copytree(installed, prefix, symlinks=True, ignore=shutil.ignore_patterns("*.so", "*.so.*"))
        assert (prefix / "lib" / "libscara.a").exists() and not list((prefix / "lib").glob("*.so*"))
    src = tmp_path / "src"
    shutil.copytree(ROOT / "tools" / "scara_mtp", src,
                    ignore=shutil.ignore_patterns("build", "*.so", "__pycache__", "*.egg-info"))
    env = {**os.environ, "SCARA_PREFIX": str(prefix)}
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-build-isolation", "--no-deps",
                           "-w", str(tmp_path / "wheels"), str(src)], capture_output=True, text=True,
                          env=env, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (wheel,) = (tmp_path / "wheels").glob("scara_mtp-*.whl")
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = ("import scara_mtp, sys; p = scara_mtp.plan(sys.argv[1], grid=500, control_points=15); "
            "maps = open('/proc/self/maps').read(); "
            "print(scara_mtp.__file__); print(sorted({l.split()[-1] for l in maps.splitlines() if 'scara' in l})); "
            "print(p.tf)")
    run = subprocess.run([sys.executable, "-c", code, str(LINE)], capture_output=True, text=True,
                         env={**env, "PYTHONPATH": str(site)}, timeout=TIMEOUT, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    file, libs, tf = run.stdout.splitlines()
    assert Path(file).is_relative_to(site)
    mapped = [Path(x) for x in eval(libs)]  # the files of this process with "scara" in the name
    if kind == "shared":
        assert {m.name for m in mapped if m.is_relative_to(prefix / "lib")} >= {"libscara.so.0.1.0",
                                                                               "libscara_cosim.so.0.1.0"}
    else:  # linked in: no libscara.so at all, the extension from the wheel
        assert not [m for m in mapped if m.name.startswith("libscara")]
    # nothing from the repository's build: the wheel's extension and the prefix's libraries
    assert all(m.is_relative_to(tmp_path) or m.is_relative_to(prefix) for m in mapped), mapped
    assert float(tf) > 0
