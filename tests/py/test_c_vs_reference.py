"""The C library against the independent NumPy reference (reference_py), on every shipped task.

At least 10^4 random valid samples per quantity. The error measure is
    max_i |c_i - p_i| / max(|p_i|, floor_q),   floor_q = 1e-3 * max_i |p_i|
i.e. relative, except for values below a thousandth of the quantity's own range (near its
zero crossings), which are measured against that floor: such a value is the difference of
terms of the size of the range, so both sides carry rounding errors of eps times the range
and a pure relative error of a near-zero value says nothing about either. Both sides compute
in double; measured agreement is ~1e-13 of the range, so TOL_DOUBLE = 1e-9 (the foundation
issue's figure) still catches any misread formula, which shows up as O(1). The figures are written to
build/test-logs/c_vs_reference.txt.
"""

import numpy as np
import pytest

from conftest import REPORTS, TASKS
from scara_ref.model import Model
from scara_ref.task import load_task

TOL_DOUBLE = 1e-9
N_SAMPLES = 10_000
_report = {}


def rel_err(c, p):
    c, p = np.asarray(c, float), np.asarray(p, float)
    floor = 1e-3 * max(np.max(np.abs(p)), 1e-300)
    return float(np.max(np.abs(c - p) / np.maximum(np.abs(p), floor)))


def random_x(rng, gamma_f, n):
    return np.column_stack([
        rng.uniform(0.0, gamma_f, n),
        rng.uniform(0.0, 2.0, n),
        rng.uniform(-10.0, 10.0, n),
        rng.uniform(-100.0, 100.0, n),
    ])


def record(task, kind, errors):
    _report.setdefault(task, {}).update({f"{kind}.{k}": v for k, v in errors.items()})
    REPORTS.mkdir(parents=True, exist_ok=True)
    lines = ["worst relative error, C vs NumPy reference, per task and quantity"]
    for t, errs in sorted(_report.items()):
        lines.append(f"{t}: worst {max(errs.values()):.2e}")
        lines += [f"  {k:28s} {v:.2e}" for k, v in sorted(errs.items())]
    (REPORTS / "c_vs_reference.txt").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("task_file", TASKS, ids=lambda p: p.stem)
def test_constraint_samples_agree_with_reference(task_file, probe_factory):
    probe = probe_factory(task_file)
    assert probe.jpath_status == 0, f"C refused the path at gamma {probe.fail_gamma}"
    model = Model(load_task(task_file))
    x = random_x(np.random.default_rng(1), probe.gamma_f, N_SAMPLES)
    c, status = probe.eval(x)
    assert np.all(status == 0)
    p = model.evaluate(x[:, 0], x[:, 1], x[:, 2], x[:, 3])
    errors = {k: rel_err(c[k], p[k]) for k in Probe_fields()}
    record(task_file.stem, "sample", errors)
    bad = {k: v for k, v in errors.items() if v > TOL_DOUBLE}
    assert not bad, f"worst relative errors above {TOL_DOUBLE}: {bad}"


def Probe_fields():
    return ("r", "q", "qd", "qdd", "qddd", "tau", "tau_dot", "I", "dI", "U")


@pytest.mark.parametrize("task_file", TASKS, ids=lambda p: p.stem)
def test_joint_path_derivatives_agree_with_reference(task_file, probe_factory):
    probe = probe_factory(task_file)
    model = Model(load_task(task_file))
    gamma = np.random.default_rng(2).uniform(0.0, probe.gamma_f, N_SAMPLES)
    r_c, q_c, status = probe.geom(gamma)
    assert np.all(status == 0)
    r_p = model.path_derivs(gamma)
    q_p = model.joint_path(gamma)
    errors = {}
    for k in range(5):
        errors[f"r^({k})"] = rel_err(r_c[k], r_p[k])
        errors[f"q^({k})"] = rel_err(q_c[k], q_p[k])
    record(task_file.stem, "path", errors)
    bad = {k: v for k, v in errors.items() if v > TOL_DOUBLE}
    assert not bad, f"worst relative errors above {TOL_DOUBLE}: {bad}"


@pytest.mark.parametrize("task_file", TASKS, ids=lambda p: p.stem)
@pytest.mark.parametrize("contact", ["task", "coulomb", "viscous"])
def test_joint_space_dynamics_agree_with_reference(task_file, contact, probe_factory, tmp_path):
    """tau, tau_dot and their parts at random joint states (not only on the path)."""
    import json

    spec = json.loads(task_file.read_text())
    if contact != "task":
        spec["contact"] = {"model": contact, "mu": 0.3, "normal_force": 2.0, "smoothing": 0.001}
    f = tmp_path / task_file.name
    f.write_text(json.dumps(spec))
    probe = probe_factory(f)
    model = Model(load_task(f))
    rng = np.random.default_rng(3)
    n = probe.n
    q = rng.uniform(-3, 3, (N_SAMPLES, n))
    qd, qdd, qddd = (rng.uniform(-s, s, (N_SAMPLES, n)) for s in (2.0, 10.0, 100.0))
    qd[::7] *= 1e-3  # inside the friction and contact smoothing bands
    c = probe.joint(q, qd, qdd, qddd)
    tau, tau_dot = model.torque(q, qd, qdd, qddd)
    tf, tfd = model.friction(qd, qdd)
    F, Fd, te, ted = model.contact(q, qd, qdd)
    p = {"tau": tau, "tau_dot": tau_dot, "mass": model.mass(q), "bias": model.bias(q, qd),
         "tau_f": tf, "tau_f_dot": tfd, "F": F, "F_dot": Fd, "tau_ext": te, "tau_ext_dot": ted}
    errors = {k: rel_err(c[k], p[k]) for k in p if np.any(p[k] != 0) or np.any(c[k] != 0)}
    record(f"{task_file.stem}/{contact}", "joint", errors)
    bad = {k: v for k, v in errors.items() if v > TOL_DOUBLE}
    assert not bad, f"worst relative errors above {TOL_DOUBLE}: {bad}"
