"""lib/sim (CVODE, BDF, variable step) against scara_ref.plant (fixed-step RK4 in NumPy on
scara_ref.model): two integrators and two implementations of the model, on the same table.

Tolerances (named, with reasons):
  Q_TOL  1e-6 rad (m)  the issue's bound. Measured on thesis_spiral: CVODE at its default
                       rtol 1e-9 is within ~5e-9 rad of a rtol 1e-11 run; RK4 at 0.5 ms steps
                       within ~1.5e-11 rad of it (thesis_rrp: RK4 at 0.2 ms, see I_TOL); so the agreement is ~5e-9 (thesis_rrp ~2e-10) and the bound leaves
                       a factor ~200 for other platforms' rounding, while a real model mismatch
                       (a friction term off by 1 %) moves q by ~1e-3 rad.
  I_TOL  1e-5 A        currents jump in slope at every 1 ms sample and relax with the fastest
                       electrical mode: -R/L = -800/s on thesis_spiral, but about -1800/s on
                       thesis_rrp's joint 3 (ball screw, N = 628: the back-EMF couples current and
                       speed strongly). RK4 needs |h lambda| well below 1 there: at 2 steps per
                       sample thesis_spiral agrees to ~3e-6 A, thesis_rrp to only 1.1e-4 A; at 5
                       steps (0.2 ms) to ~2e-6 A. CVODE's own error is ~1e-7 A.
  E_REL  1e-6          RK4's own energy residual, relative to the energy put in (measured ~1e-9
                       at 2 steps per sample).
"""

import json
import subprocess

import numpy as np
import pytest

from scara_ref import load_task
from scara_ref.plant import energy_residual, simulate, table_volts
from test_sim_replay import SIM, _need, _task, tables  # noqa: F401  (tables is a fixture)

Q_TOL = 1e-6
I_TOL = 1e-5
E_REL = 1e-6
SUBSTEPS = {"thesis_spiral": 2, "thesis_rrp": 5}  # RK4 steps per 1 ms table sample (see I_TOL)


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp"])
def test_sim_cvode_agrees_with_numpy_rk4(name, tables, tmp_path):
    _need(SIM)
    vtab, _ = tables.get(name)
    proc = subprocess.run([SIM, _task(name), vtab, "-o", tmp_path, "--settle", "0"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    res = json.loads((tmp_path / "sim.json").read_text())
    c = np.genfromtxt(tmp_path / "sim.csv", delimiter=",", names=True)
    task = load_task(_task(name))
    n = task.robot.n
    volts, period = table_volts(vtab)
    run = simulate(task, volts, period, substeps=SUBSTEPS[name])

    assert len(c) == volts.shape[1] + 1  # every sample boundary k T, k = 0 .. N
    np.testing.assert_allclose(c["t"], run["t"], atol=1e-9)
    q = np.stack([c[f"q{j + 1}"] for j in range(n)], axis=1)
    qd = np.stack([c[f"qd{j + 1}"] for j in range(n)], axis=1)
    current = np.stack([c[f"I{j + 1}"] for j in range(n)], axis=1)
    assert np.abs(q - run["q"]).max() <= Q_TOL
    assert np.abs(qd - run["qd"]).max() <= 10 * Q_TOL  # rad/s: qd changes ~10x faster than q
    assert np.abs(current - run["I"]).max() <= I_TOL

    # the energy terms of both, and RK4's own balance
    e_in = run["e_in"][-1]
    assert abs(energy_residual(run)) <= E_REL * e_in
    cv = res["energy"]["at_tf"]
    assert cv["electrical_in_J"] == pytest.approx(e_in, rel=1e-6)
    assert cv["copper_loss_J"] == pytest.approx(run["e_copper"][-1], rel=1e-6)
    assert cv["friction_dissipation_J"] == pytest.approx(run["e_friction"][-1], rel=1e-6)
    assert cv["contact_dissipation_J"] == pytest.approx(run["e_contact"][-1], rel=1e-6, abs=1e-12)
