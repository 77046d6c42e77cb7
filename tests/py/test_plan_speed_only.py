"""Joint speeds alone (the corpus task minimal: qd_max and nothing above first order). The
shortest motion along the path is then known in closed form, the infimum int max_j |q_j'| /
qd_max_j dgamma (every point at the speed limit of the joint that binds there, an infinite
acceleration at both ends): scara_plan_gap takes the gap to it, computed here independently
with the reference model, and the default plan (plan_speed.c's convex solve) comes within
issue 9's 0.3 % of it without going below it."""

import json
import sys

import numpy as np
import pytest

from conftest import ROOT, run_plan

import scara_mtp as sm

try:
    from scara_ref.model import Model
    from scara_ref.task import load_task
except ImportError:
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref.model import Model
    from scara_ref.task import load_task

MINIMAL = ROOT / "tests" / "data" / "tasks" / "good" / "minimal.json"
# the planner's infimum is a trapezoid on 20 000 intervals of gamma; the reference's below is
# Simpson on 200 000: both far below this (the integrand has corners where the binding joint
# switches, where the trapezoid's error is of order h^2 times the jump of its slope, ~1e-8)
INFIMUM_RTOL = 1e-6
GAP_TARGET = 3e-3  # issue 9: within 0.3 % of the task's own K -> infinity limit


def reference_infimum(task_file, n=200_000):
    task = load_task(task_file)
    gamma = np.linspace(0.0, task.path.gamma_f, n + 1)
    dq = Model(task).joint_path(gamma)[1]
    qd_max = np.asarray(task.limits.qd_max, dtype=float)[: dq.shape[1]]
    rate = np.max(np.abs(dq) / qd_max, axis=1)  # dt / dgamma at the speed limits
    h = gamma[1] - gamma[0]
    return h / 3.0 * (rate[0] + rate[-1] + 4.0 * rate[1:-1:2].sum() + 2.0 * rate[2:-1:2].sum())


@pytest.fixture(scope="module")
def infimum():
    return reference_infimum(MINIMAL)


def test_gap_of_joint_speeds_alone_is_taken_to_the_closed_form_infimum(infimum, tmp_path):
    g = sm.plan_gap(MINIMAL)
    assert g["infimum"]
    assert g["tf_inf"] == pytest.approx(infimum, rel=INFIMUM_RTOL)
    assert g["gap"] == pytest.approx(g["tf"][0] / g["tf_inf"] - 1.0, abs=1e-12)
    # no motion is shorter than the infimum, at any number of coefficients
    assert all(tf > infimum for tf in g["tf"]), g
    proc = run_plan(MINIMAL, tmp_path / "out", "--gap")
    assert proc.returncode == 0, proc.stderr
    assert f"gap {100 * g['gap']:+.3f} % to t_f(K -> inf) = {g['tf_inf']:.6f} s" in proc.stdout
    assert "joint speeds alone: the infimum" in proc.stdout


def test_default_plan_of_joint_speeds_alone_comes_within_issue_9s_target_of_the_infimum(infimum):
    p = sm.plan(MINIMAL)
    assert infimum < p.tf <= infimum * (1.0 + GAP_TARGET), (p.tf, infimum)
    assert p.max_violation_dense <= 1e-3  # SCARA_PLAN_TOLERANCE
    # solved without SLSQP: the convex solve, then the repair and the checks
    assert p.solves == []
    assert p.newton_steps > 0


def test_plan_json_names_the_solver_that_planned_it(tmp_path):
    for task, solver in ((MINIMAL, "log-barrier Newton (joint speeds alone)"),
                         (ROOT / "tools" / "tasks" / "arc.json", "SLSQP (NLopt)")):
        proc = run_plan(task, tmp_path / task.stem)
        assert proc.returncode == 0, proc.stderr
        plan = json.loads((tmp_path / task.stem / "plan.json").read_text())
        assert plan["solver"] == solver
        assert (plan["newton_steps"] > 0) == (solver != "SLSQP (NLopt)")
        assert (plan["nlopt"]["runs_total"] == 0) == (solver != "SLSQP (NLopt)")


def test_gap_with_a_limit_above_first_order_is_the_extrapolation():
    # a current limit: no closed form, the three levels' own extrapolation
    g = sm.plan_gap(ROOT / "tools" / "tasks" / "line.json", grid=500, control_points=15)
    assert not g["infimum"]
    assert g["tf_inf"] == g["tf_fit"]


def test_heavier_arm_with_joint_speeds_alone_gets_a_table_the_format_can_hold(tmp_path):
    """The ends' ramp is bought with voltage the task does not bound; where the table would peak
    over 2000 V (the version-2 header holds u_sat = twice the peak, at most 4294 V) the ramp is
    lengthened and solved again (joint 1 ten times heavier than minimal's: three times)."""
    data = json.loads(MINIMAL.read_text())
    data["robot"]["base_params"]["ZZ1R"] *= 10.0
    task = tmp_path / "heavy.json"
    task.write_text(json.dumps(data))
    proc = run_plan(task, tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    table = np.genfromtxt(tmp_path / "out" / "table.csv", delimiter=",", names=True)
    assert max(np.abs(table["U1"]).max(), np.abs(table["U2"]).max()) <= 2000.0
