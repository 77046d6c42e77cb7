"""The identification regressor (tools/identify/scara_identify/regressor.py) against the model:
Y(q, qd, qdd) theta equals the NumPy reference's torque (scara_ref, written from model.md) and the
C library's (tests/shim/scara_probe.c, probe_joint) on random states, for every shipped task and
the corpus tasks with other contact models, rotor inertias and the RRP axis."""
import pathlib
import sys

import numpy as np
import pytest

from conftest import ROOT, TASKS

sys.path.insert(0, str(ROOT / "tools" / "identify"))
from scara_identify.regressor import Regressor  # noqa: E402
from scara_ref.model import Model  # noqa: E402
from scara_ref.task import load_task  # noqa: E402

GOOD = ROOT / "tests" / "data" / "tasks" / "good"
CASES = TASKS + [GOOD / f for f in ("viscous_contact.json", "rrp_base_params_ia.json",
                                    "links_with_rotor_inertia.json", "minimal.json")]
# Y theta and the model's torque are the same sums in a different order: their difference is
# rounding, a few ulps of the largest term; 1e-10 of the torque's scale is the bound.
REL = 1e-10


def states(n, count, seed):
    """Random joint states, including speeds near and at zero (the tanh and |v|_eps corners)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (count, n))
    qd = rng.uniform(-3, 3, (count, n)) * rng.choice([1.0, 1e-2, 1e-4], size=(count, 1))
    qd[:10] = 0.0
    qdd = rng.uniform(-20, 20, (count, n))
    return q, qd, qdd


def _rel(a, b):
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    return np.max(np.abs(a - b) / scale)


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_identify_regressor_times_theta_equals_reference_torque(path):
    task = load_task(path)
    reg = Regressor.from_task(task)
    q, qd, qdd = states(task.robot.n, 5000, 1)
    tau, _ = Model(task).torque(q, qd, qdd, np.zeros_like(q))
    assert _rel(np.einsum("kjp,p->kj", reg.Y(q, qd, qdd), reg.theta(task)), tau) < REL


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_identify_regressor_times_theta_equals_c_torque(path, probe_factory):
    task = load_task(path)
    reg = Regressor.from_task(task)
    q, qd, qdd = states(task.robot.n, 5000, 2)
    tau = probe_factory(path).joint(q, qd, qdd, np.zeros_like(q))["tau"]
    assert _rel(np.einsum("kjp,p->kj", reg.Y(q, qd, qdd), reg.theta(task)), tau) < REL


def test_identify_regressor_columns_are_independent_on_a_rich_motion():
    """The base parameters are a base: on random states the stacked regressor has full rank
    with a moderate condition number (a parameter that is a combination of others would make
    it singular)."""
    for path in (ROOT / "tools" / "tasks" / "thesis_spiral.json", ROOT / "tools" / "tasks" / "thesis_rrp.json"):
        task = load_task(path)
        reg = Regressor.from_task(task)
        q, qd, qdd = states(task.robot.n, 2000, 3)
        Y = reg.Y(q, qd, qdd).reshape(-1, len(reg.names))
        s = np.linalg.svd(Y / np.linalg.norm(Y, axis=0), compute_uv=False)
        assert s[0] / s[-1] < 100, (path.name, s[0] / s[-1])


def test_identify_regressor_regroups_Ia1_into_ZZ1R():
    """Ia1 only appears beside ZZ1R (M11): moving inertia from Ia1 to ZZ1R changes neither
    theta nor the model's torque (so only their sum is identifiable)."""
    task = load_task(GOOD / "rrp_base_params_ia.json")
    assert task.robot.Ia[0] == 0.01
    reg = Regressor.from_task(task)
    theta = reg.theta(task)
    task.robot.ZZ1R += 0.01
    task.robot.Ia[0] = 0.0
    q, qd, qdd = states(3, 100, 4)
    tau, _ = Model(task).torque(q, qd, qdd, np.zeros_like(q))
    np.testing.assert_allclose(reg.theta(task), theta, rtol=1e-15)
    assert _rel(np.einsum("kjp,p->kj", reg.Y(q, qd, qdd), theta), tau) < REL
