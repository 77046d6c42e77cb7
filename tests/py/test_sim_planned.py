"""Every shipped task's *planned* table, played as a drive plays it (zero-order hold), on the
CVODE plant: the tip stays within 0.1 mm of the path, ends within 0.1 mm of r(gamma_f), keeps
time with the plan, and every limit holds as played (the planner's hold-aware current-rate
check and the simulation are independent computations of the same quantity)."""

import json
import subprocess

import numpy as np
import pytest

from conftest import BUILD, TASKS

TIP_TOL_M = 1e-4  # the 0.1 mm: room for 1 mV quantisation, not for a wrong hold or timing
# Played limits: the planner accepts 0.1 % over a limit on its check grid; the plant's state
# differs from the plan by the table's quantisation only (~1e-5 relative), so 0.2 % bounds it.
LIMIT_TOL = 2e-3


@pytest.fixture(scope="module")
def replays(tmp_path_factory, planned):
    """Each task's plan (planned once per pytest run, conftest.py) replayed by scara-sim."""
    out = {}
    for task in TASKS:
        d = tmp_path_factory.mktemp(task.stem)
        plan = planned(task.stem)
        # --open-loop: the table's voltages as a drive plays them, without the loop's corrections
        # (tests/py/test_sim_closed_loop.py plays the same tables closed loop)
        sim = subprocess.run([str(BUILD / "bin" / "scara-sim"), str(task), str(plan / "table.vtab"), "-o",
                              str(d / "sim"), "--plan", str(plan / "trajectory.csv"), "--open-loop"],
                             capture_output=True, text=True, timeout=600)
        assert sim.returncode == 0, sim.stderr
        out[task.stem] = (json.loads((d / "sim" / "sim.json").read_text()),
                          json.loads((plan / "plan.json").read_text()))
    return out


@pytest.mark.parametrize("name", [t.stem for t in TASKS])
def test_planned_table_replays_on_the_path(name, replays):
    sim, _ = replays[name]
    assert sim["path_distance"]["max_m"] <= TIP_TOL_M
    assert sim["final"]["error_at_tf_m"] <= TIP_TOL_M
    assert sim["verdict"]["pass"], sim["verdict"]["line"]


@pytest.mark.parametrize("name", [t.stem for t in TASKS])
def test_planned_table_keeps_every_limit_as_played(name, replays):
    sim, plan = replays[name]
    for limit in ("U", "I", "dI", "qd"):
        peak = np.array(sim["peaks"][limit]["peak"], dtype=float)
        bound = np.array([np.inf if b is None else b for b in sim["peaks"][limit]["limit"]], dtype=float)
        assert np.all(peak <= bound * (1 + LIMIT_TOL)), f"{limit}: played {peak} against {bound}"


@pytest.mark.parametrize("name", [t.stem for t in TASKS])
def test_planner_predicts_the_played_current_rate(name, replays):
    """plan.json's dI as played (table held, armature circuit integrated exactly) against CVODE."""
    sim, plan = replays[name]
    predicted = np.array(plan["dI_hold_peak"], dtype=float)
    played = np.array(sim["peaks"]["dI"]["peak"], dtype=float)
    # 1 %: the plant's currents follow the plan to the quantisation error; the rest is where
    # in a period the peak falls (the planner looks at period ends, CVODE at every step)
    np.testing.assert_allclose(played, predicted, rtol=1e-2)
