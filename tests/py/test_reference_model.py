"""The NumPy reference model (reference_py/scara_ref/model.py) against the spec's own checks:
every derivative against central finite differences of the function it differentiates,
IK/FK closure, the skew symmetry of Mdot - 2C, dissipativity of friction and contact, and
the armature circuit. Runs on every shipped task (tools/tasks/*.json) and on the reference's
own tasks (tests/data/reference/*.json)."""

import copy
from pathlib import Path

import numpy as np
import pytest

from scara_ref import SINGULAR_TOL, KinematicsError, Model, load_task

ROOT = Path(__file__).resolve().parents[2]
TASK_FILES = sorted((ROOT / "tools" / "tasks").glob("*.json")) + sorted(
    (ROOT / "tests" / "data" / "reference").glob("*.json"))

# Finite differences: the 5-point central stencil has truncation error h^4 |f^(5)| / 30 and
# rounding error <= 1.5 eps max|f| / h. With h = 1e-4 (in gamma: rad or m; in t: s) both are
# below ~1e-11 relative to the scale of the quantity for these smooth paths and motions; the
# tolerance FD_RTOL = 1e-7, relative to the largest |derivative| over the samples, leaves
# four orders of margin for the growth of high derivatives (spline pieces ~0.1 m long,
# q'''' ~ 1/sin q2) yet catches any wrong term, which shows up at 1e-3 or worse. Where the
# derivative is 0 (a line's r''), the rounding bound, with a factor 100 margin, is the floor.
FD_STEP = 1e-4
FD_RTOL = 1e-7
# The smoothed Coulomb laws vary on the time scale eps / |qdd| (friction: eps = 0.02 rad/s;
# contact: 1e-3 m/s, i.e. ~1e-3 s at the small speeds sampled): a 1e-6 s step keeps the
# truncation error ~ (1e-6 / 1e-3)^4 = 1e-12 relative; rounding grows to ~1e-10, still far
# below FD_RTOL.
SHARP_STEP = 1e-5


def assert_derivative(analytic, f, x, what, h=FD_STEP, scale=0.0):
    """analytic = d f / dx at x, checked with the 5-point central stencil. `scale` is the
    quantity's natural size where it may vanish identically (on an arc about the base
    q'' = q''' = 0, computed from terms of size q'^k that leave rounding noise)."""
    fm2, fm1, fp1, fp2 = (f(x + k * h) for k in (-2, -1, 1, 2))
    numeric = (fm2 - 8 * fm1 + 8 * fp1 - fp2) / (12 * h)
    largest = max(np.max(np.abs(v)) for v in (fm2, fm1, fp1, fp2))
    rounding = 100 * 1.5 * np.finfo(float).eps * largest / h
    scale = max(scale, np.max(np.abs(analytic)))
    err = np.max(np.abs(analytic - numeric))
    assert err <= FD_RTOL * scale + rounding, f"{what}: |error| {err:.3g}, scale {scale:.3g}"


def fd_at_zero(analytic, f, what, h=FD_STEP):
    """analytic = d f(t) / dt at t = 0."""
    assert_derivative(analytic, f, 0.0, what, h)


def _path_type(file):
    import json
    return json.loads(file.read_text())["path"]["type"]


@pytest.fixture(params=TASK_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def model(request):
    return Model(load_task(request.param))


@pytest.fixture(params=[f for f in TASK_FILES if _path_type(f) in ("line", "arc")],
                ids=lambda p: f"{p.parent.name}/{p.name}")
def line_or_arc_model(request):
    return Model(load_task(request.param))


@pytest.fixture(params=[f for f in TASK_FILES if _path_type(f) == "spline"],
                ids=lambda p: f"{p.parent.name}/{p.name}")
def spline_model(request):
    return Model(load_task(request.param))


def path_samples(model, count=41):
    """gamma over [0, gamma_f], away (by 10 FD steps) from a spline's inner knots, where r''''
    is only continuous and a stencil across the knot would not measure the derivative."""
    path = model.task.path
    gamma = np.linspace(0.0, path.gamma_f, count)
    if path.type == "spline":
        knots = np.cumsum(np.linalg.norm(np.diff(path.points, axis=0), axis=1))[:-1]
        gamma = gamma[np.min(np.abs(gamma[:, None] - knots), axis=1) > 10 * FD_STEP]
    return gamma


# -- paths and joint paths -------------------------------------------------------------------

def test_path_derivatives_match_finite_differences(model):
    gamma = path_samples(model)
    r = model.path_derivs(gamma)
    for k in range(1, 5):
        assert_derivative(r[k], lambda g: model.path_derivs(g)[k - 1], gamma, f"r^({k})")


def test_joint_path_derivatives_match_finite_differences(model):
    gamma = path_samples(model)
    q = model.joint_path(gamma)
    for k in range(1, 5):
        assert_derivative(q[k], lambda g: model.joint_path(g)[k - 1], gamma, f"q^({k})",
                          scale=np.max(np.abs(q[1])) ** k)


def test_joint_path_follows_the_path(model):
    """FK of the joint path is the path, to rounding (1e-12 m for arms < 1 m)."""
    gamma = path_samples(model)
    np.testing.assert_allclose(model.fk(model.joint_path(gamma)[0]), model.path_derivs(gamma)[0],
                               rtol=0, atol=1e-12)


def test_joint_path_starts_on_the_principal_branch_and_stays_continuous(model):
    gamma = np.linspace(0.0, model.task.path.gamma_f, 2001)
    q = model.joint_path(gamma)
    assert -np.pi < q[0, 0, 0] <= np.pi
    assert np.all(model.task.path.elbow * q[0, :, 1] > 0)
    # Continuity: each step is what q' predicts, to O(step^3) (far below a 2 pi jump).
    steps = np.diff(q[0], axis=0)
    predicted = 0.5 * (q[1, 1:] + q[1, :-1]) * np.diff(gamma)[:, None]
    assert np.max(np.abs(steps - predicted)) < 1e-6


def test_branch_does_not_depend_on_the_other_samples(model):
    """q1 at a gamma is the same whether it is asked alone or among others, in any order."""
    gamma = np.linspace(0.0, model.task.path.gamma_f, 9)[::-1]
    together = model.joint_path(gamma)[0]
    alone = np.array([model.joint_path(g)[0, 0] for g in gamma])
    np.testing.assert_allclose(together, alone, rtol=0, atol=1e-12)


def test_winding_arc_unwraps_q1():
    """An arc about the base that winds twice: q2 constant, q1 = theta - const, continuous
    through every +-pi, and the total turn equals theta1 - theta0 (to rounding)."""
    model = Model(load_task(ROOT / "tests" / "data" / "reference" / "arc_winding.json"))
    path = model.task.path
    gamma = np.linspace(0.0, path.gamma_f, 7)
    q = model.joint_path(gamma)[0]
    theta = path.theta0 + np.sign(path.theta1 - path.theta0) * gamma / path.radius
    np.testing.assert_allclose(q[:, 0] - theta, q[0, 0] - theta[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[:, 1], q[0, 1], rtol=0, atol=1e-12)
    assert abs(q[-1, 0] - q[0, 0]) > 2 * 2 * np.pi - 0.1


def test_spiral_matches_model_md_section_8():
    """r(0) = [0, 0.2]; r(200 deg) = [-0.248996, -0.342055] by the formula, which model.md
    sec. 8 prints to five places as [-0.24900, -0.34205] (so within half a unit in the fifth
    place, 5e-6); and r''' with the corrected rho''' = 0.3 cos g - 0.1 g sin g, written
    out independently."""
    model = Model(load_task(ROOT / "tests" / "data" / "reference" / "thesis_spiral.json"))
    r = model.path_derivs([0.0, np.radians(200.0)])[0]
    np.testing.assert_allclose(r[0], [0.0, 0.2, 0.0], rtol=0, atol=1e-15)
    g = np.radians(200.0)
    rho = 0.4 - 0.1 * g * np.cos(g)
    np.testing.assert_allclose(r[1], [rho * np.sin(g), 0.5 * rho * np.cos(g), 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r[1], [-0.24900, -0.34205, 0.0], rtol=0, atol=5e-6)
    g = np.linspace(-1.0, 4.0, 11)
    c, s = np.cos(g), np.sin(g)
    rho = 0.4 - 0.1 * g * c
    rho1 = -0.1 * (c - g * s)
    rho2 = 0.2 * s + 0.1 * g * c
    rho3 = 0.3 * c - 0.1 * g * s
    x3 = rho3 * s + 3 * rho2 * c - 3 * rho1 * s - rho * c
    y3 = 0.5 * (rho3 * c - 3 * rho2 * s - 3 * rho1 * c + rho * s)
    np.testing.assert_allclose(model.path_derivs(g)[3][:, :2], np.stack([x3, y3], 1), rtol=0, atol=1e-14)


def test_line_and_arc_are_arc_length_parametrised(line_or_arc_model):
    model = line_or_arc_model
    path = model.task.path
    gamma = path_samples(model)
    r = model.path_derivs(gamma)
    np.testing.assert_allclose(np.linalg.norm(r[1], axis=1), 1.0, rtol=0, atol=1e-14)
    if path.type == "line":
        assert np.all(r[2:] == 0)
        np.testing.assert_allclose(r[0][[0, -1]], [path.p0, path.p1], rtol=0, atol=1e-15)
    else:
        np.testing.assert_allclose(np.linalg.norm(r[0] - path.center, axis=1), path.radius,
                                   rtol=1e-14)


def test_spline_interpolates_with_natural_ends_and_c4_knots(spline_model):
    model = spline_model
    path = model.task.path
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path.points, axis=0), axis=1))])
    r = model.path_derivs(knots)
    np.testing.assert_allclose(r[0], path.points, rtol=0, atol=1e-14)
    scale = np.max(np.abs(r), axis=(1, 2))
    for k in (3, 4):
        assert np.max(np.abs(r[k][[0, -1]])) <= 1e-11 * scale[k], f"r^({k}) at the ends"
    # Left and right limits at the inner knots agree up to r'''' (C4); tolerance: one ulp-ish
    # step of 1e-9 m times the next derivative, plus rounding.
    offset = 1e-9
    left, right = model.path_derivs(knots[1:-1] - offset), model.path_derivs(knots[1:-1] + offset)
    for k in range(5):
        assert np.max(np.abs(left[k] - right[k])) <= 1e-9 * scale[k] + 4 * offset * scale[min(k + 1, 4)]


def test_three_point_spline_is_the_interpolating_parabola():
    """lib/core/README.md: with 3 points the natural quintic spline is the parabola through
    them (at the chord-length knots); compared to 1e-12 m."""
    task = load_task(ROOT / "tests" / "data" / "reference" / "rrp_spline.json")
    task.path.points = task.path.points[[0, 2, 4]]
    chords = np.linalg.norm(np.diff(task.path.points, axis=0), axis=1)
    task.path.gamma_f = chords.sum()
    t = np.concatenate([[0.0], np.cumsum(chords)])
    gamma = np.linspace(-0.1, task.path.gamma_f + 0.1, 17)
    parabola = np.stack([np.polyval(np.polyfit(t, task.path.points[:, d], 2), gamma)
                         for d in range(3)], axis=1)
    np.testing.assert_allclose(Model(task).path_derivs(gamma)[0], parabola, rtol=0, atol=1e-12)


# -- kinematics ------------------------------------------------------------------------------

def random_configurations(model, count=200, seed=1):
    """q on the task's elbow branch, at least 1.2x the singular tolerance from sin q2 = 0."""
    rng = np.random.default_rng(seed)
    q = np.zeros((count, model.n))
    q[:, 0] = rng.uniform(-np.pi, np.pi, count)
    margin = np.arcsin(1.2 * SINGULAR_TOL)
    q[:, 1] = model.elbow * rng.uniform(margin, np.pi - margin, count)
    if model.n == 3:
        q[:, 2] = rng.uniform(-0.2, 0.3, count)
    return q


def test_ik_inverts_fk(model):
    """IK(FK(q)) = q: acos loses at most eps / |sin q2| ~ 1e-14 rad here, so 1e-10 rad."""
    q = random_configurations(model)
    back = model.ik(model.fk(q))
    np.testing.assert_allclose(back, q, rtol=0, atol=1e-10)
    assert np.all((back[:, 0] > -np.pi) & (back[:, 0] <= np.pi))
    np.testing.assert_allclose(model.fk(back), model.fk(q), rtol=0, atol=1e-13)


def test_ik_refuses_unreachable_and_near_singular_points(model):
    reach = model.l1 + model.l2
    with pytest.raises(KinematicsError) as err:
        model.ik([[0.0, 0.9 * reach, 0.0], [1.01 * reach, 0.0, 0.0]])
    assert (err.value.reason, err.value.index) == ("unreachable", 1)
    nearly_straight = model.fk(np.array([[0.3, 0.04] + [0.0] * (model.n - 2)]))
    with pytest.raises(KinematicsError) as err:
        model.ik(nearly_straight)
    assert err.value.reason == "near-singular"
    model.ik(model.fk(np.array([[0.3, model.elbow * 0.06] + [0.0] * (model.n - 2)])))


def test_joint_path_reports_where_the_path_leaves_the_workspace():
    """A line running out past the reach l1 + l2 is refused where |sin q2| drops below 0.05,
    i.e. at |r| = sqrt(l1^2 + l2^2 + 2 l1 l2 sqrt(1 - 0.05^2)), to within the unwrapping
    grid's spacing (gamma_f / 64). The near-singular band (0.6 mm here) is narrower than that
    spacing, so the first failing grid point may already be beyond the reach."""
    task = load_task(ROOT / "tests" / "data" / "reference" / "line_negative.json")
    task.path.p0, task.path.p1 = np.array([0.3, 0.0, 0.0]), np.array([0.6, 0.0, 0.0])
    task.path.gamma_f = 0.3
    l1, l2 = task.robot.l1, task.robot.l2
    where = np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.sqrt(1 - SINGULAR_TOL**2)) - 0.3
    with pytest.raises(KinematicsError) as err:
        Model(task).joint_path(np.linspace(0.0, 0.3, 5))
    assert err.value.reason in ("near-singular", "unreachable")
    assert where <= err.value.gamma <= where + 0.3 / 64


# -- dynamics --------------------------------------------------------------------------------

def random_motion(model, count=50, seed=2):
    """q, q_dot, q_ddot, q_dddot at t = 0 of the cubic q(t) = q0 + qd t + qdd t^2/2 + qddd t^3/6,
    and that cubic (for finite differences in t). Speeds include small ones, where the
    smoothed Coulomb laws are steep (scale eps: ~0.02 rad/s, ~0.001 m/s)."""
    rng = np.random.default_rng(seed)
    q0 = random_configurations(model, count, seed)
    qd = rng.normal(size=(count, model.n)) * np.where(np.arange(count) % 3 == 0, 0.05, 1.0)[:, None]
    qdd = rng.normal(size=(count, model.n))
    qddd = rng.normal(size=(count, model.n))

    def at(t):
        return (q0 + qd * t + qdd * t**2 / 2 + qddd * t**3 / 6, qd + qdd * t + qddd * t**2 / 2,
                qdd + qddd * t, qddd)

    return (q0, qd, qdd, qddd), at


def test_jacobian_is_dr_dq_and_jacobian_dot_its_rate(model):
    (q, qd, _, _), at = random_motion(model)
    for i in range(model.n):
        dq = np.zeros(model.n)
        dq[i] = 1.0
        fd_at_zero(model.jacobian(q)[:, :, i], lambda s: model.fk(q + s * dq)[:, : model.n], f"J[:, {i}]")
    fd_at_zero(model.jacobian_dot(q, qd), lambda t: model.jacobian(at(t)[0]), "Jdot")


def test_mass_and_bias_rates_match_finite_differences(model):
    (q, qd, qdd, _), at = random_motion(model)
    fd_at_zero(model.mass_dot(q, qd), lambda t: model.mass(at(t)[0]), "Mdot")
    fd_at_zero(model.bias_dot(q, qd, qdd), lambda t: model.bias(*at(t)[:2]), "cdot")


def test_bias_is_coriolis_matrix_times_velocity(model):
    (q, qd, _, _), _ = random_motion(model)
    np.testing.assert_allclose(model.bias(q, qd),
                               np.einsum("nij,nj->ni", model.coriolis_matrix(q, qd), qd),
                               rtol=0, atol=1e-14)


def test_mass_dot_minus_two_c_is_skew_symmetric(model):
    (q, qd, _, _), _ = random_motion(model)
    S = model.mass_dot(q, qd) - 2 * model.coriolis_matrix(q, qd)
    np.testing.assert_allclose(S + S.transpose(0, 2, 1), 0.0, rtol=0, atol=1e-14)


def test_mass_is_symmetric_positive_definite(model):
    M = model.mass(random_configurations(model))
    np.testing.assert_array_equal(M, M.transpose(0, 2, 1))
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_friction_and_contact_rates_match_finite_differences(model):
    (q, qd, qdd, _), at = random_motion(model)
    _, tau_f_dot = model.friction(qd, qdd)
    fd_at_zero(tau_f_dot, lambda t: model.friction(*at(t)[1:3])[0], "tau_f_dot", SHARP_STEP)
    for contact in ("coulomb", "viscous"):
        variant = with_contact(model, contact)
        _, F_dot, _, tau_ext_dot = variant.contact(q, qd, qdd)
        fd_at_zero(F_dot, lambda t: variant.contact(*at(t)[:3])[0], f"F_dot ({contact})", SHARP_STEP)
        fd_at_zero(tau_ext_dot, lambda t: variant.contact(*at(t)[:3])[2],
                   f"tau_ext_dot ({contact})", SHARP_STEP)


def with_contact(model, kind, mu=0.3, normal_force=2.0):
    """The same robot with tip contact of the given model (the shipped task may have none)."""
    task = copy.deepcopy(model.task)
    task.contact.model, task.contact.mu, task.contact.normal_force = kind, mu, normal_force
    return Model(task)


def test_torque_rate_matches_finite_differences(model):
    (q, qd, qdd, qddd), at = random_motion(model)
    for variant in (model, with_contact(model, "coulomb")):
        _, tau_dot = variant.torque(q, qd, qdd, qddd)
        fd_at_zero(tau_dot, lambda t: variant.torque(*at(t))[0], "tau_dot", SHARP_STEP)


def test_friction_and_contact_never_add_energy(model):
    """Friction torque has the sign of the joint speed (the motor pays it), and the contact
    force opposes the tip velocity: the power of the plane on the robot, v.F = qd.J^T F, is
    never positive. Checked exactly (no tolerance) over speeds from 1e-6 to ~3."""
    (q, qd, qdd, _), _ = random_motion(model, count=300)
    qd = qd * np.logspace(-6, 0, len(qd))[:, None]
    tau_f, _ = model.friction(qd, qdd)
    assert np.all(qd * tau_f >= 0)
    for contact in ("coulomb", "viscous"):
        F, _, tau_ext, _ = with_contact(model, contact).contact(q, qd, qdd)
        v = np.einsum("nij,nj->ni", model.jacobian(q)[:, :2, :], qd)
        assert np.all(np.sum(v * F, axis=1) <= 0)
        assert np.all(np.sum(qd * tau_ext, axis=1) <= 1e-18)  # = v.F up to rounding


def test_contact_acts_in_the_plane_only(model):
    (q, qd, qdd, _), _ = random_motion(model)
    F, _, tau_ext, tau_ext_dot = with_contact(model, "coulomb").contact(q, qd, qdd)
    assert F.shape == (len(q), 2)
    if model.n == 3:
        assert np.all(tau_ext[:, 2] == 0) and np.all(tau_ext_dot[:, 2] == 0)


def test_gravity_only_on_the_vertical_axis(model):
    G = model.gravity(random_configurations(model, 5))
    np.testing.assert_array_equal(G[:, :2], 0.0)
    if model.n == 3:
        np.testing.assert_array_equal(G[:, 2], -model.task.robot.m3 * model.task.robot.g)


# -- along a trajectory ----------------------------------------------------------------------

def trajectory(model, duration=3.0):
    """gamma(t) = gamma_f s(t / T) with the septic s = 35u^4 - 84u^5 + 70u^6 - 20u^7 (rest to
    rest, zero jerk at both ends), and its first three time derivatives. Past u = 1/2 it is
    evaluated as s(u) = 1 - s(1 - u): near the end the polynomial's large terms would cancel
    and leave rounding noise in gamma_dot, which steep smoothed friction turns into noise in
    tau that finite differences amplify."""
    gf = model.task.path.gamma_f
    coef = np.array([-20.0, 70.0, -84.0, 35.0, 0.0, 0.0, 0.0, 0.0])

    def at(t):
        u = np.asarray(t, float) / duration
        late = u > 0.5
        w = np.where(late, 1 - u, u)
        values = [np.polyval(np.polyder(coef, k), w) for k in range(4)]
        # With w = 1 - u: s(u) = 1 - s(w), s'(u) = s'(w), s''(u) = -s''(w), s'''(u) = s'''(w).
        values[0] = np.where(late, 1 - values[0], values[0])
        values[2] = np.where(late, -values[2], values[2])
        return tuple(gf * v / duration**k for k, v in enumerate(values))

    return at


def test_evaluate_rates_match_finite_differences_in_time(model):
    """qd, qdd, qddd from the joint path (model.md §1), tau_dot, dI: each the time derivative
    of the quantity before it, along a real motion gamma(t)."""
    at = trajectory(model)
    t = np.linspace(0.05, 2.95, 59)
    if model.task.path.type == "spline":
        knots = np.cumsum(np.linalg.norm(np.diff(model.task.path.points, axis=0), axis=1))[:-1]
        t = t[np.min(np.abs(at(t)[0][:, None] - knots), axis=1) > 1e-3]
    out = model.evaluate(*at(t))
    for rate, key, step in (("qd", "q", FD_STEP), ("qdd", "qd", FD_STEP), ("qddd", "qdd", FD_STEP),
                            ("tau_dot", "tau", SHARP_STEP), ("dI", "I", SHARP_STEP)):
        assert_derivative(out[rate], lambda s: model.evaluate(*at(s))[key], t, f"{rate} = d {key}/dt",
                          step)


def test_voltage_obeys_the_armature_circuit(model):
    """L dI/dt = U - R I - Kb N qd with dI/dt by finite differences, and tau = N Kt I
    (model.md §5); the circuit to FD_RTOL of the voltage scale, the torque to rounding."""
    at = trajectory(model)
    t = np.linspace(0.1, 2.9, 29)
    out = model.evaluate(*at(t))
    m = model.task.motors
    inductive = m.L > 0
    emf_drop = out["U"] - m.R * out["I"] - m.Kb * m.gear * out["qd"]
    assert_derivative(emf_drop[:, inductive] / m.L[inductive],
                      lambda s: model.evaluate(*at(s))["I"][:, inductive], t,
                      "(U - R I - Kb N qd) / L = dI/dt", SHARP_STEP)
    np.testing.assert_allclose(emf_drop[:, ~inductive], 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.gear * m.Kt * out["I"], out["tau"], rtol=1e-14, atol=1e-15)


def test_rest_at_both_ends(model):
    """gamma_dot = gamma_ddot = gamma_dddot = 0: no motion, so tau = G, and for scara2r
    U = 0 exactly (model.md §6)."""
    out = model.evaluate([0.0, model.task.path.gamma_f], 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out["tau"], model.gravity(out["q"]))
    if model.n == 2:
        np.testing.assert_array_equal(out["U"], 0.0)
