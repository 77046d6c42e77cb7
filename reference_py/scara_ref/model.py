"""The model of lib/core/model.md §1-§5, vectorised over N samples.

Shapes: gamma (N,); q, qd, ... (N, n); r (N, 3); J (N, n, n). Joint 3 of scara_rrp is the
prismatic axis d = -z. Tip contact acts in the plane only (lib/core/README.md).
"""

from math import comb

import numpy as np

from .paths import ORDERS, make_path

SINGULAR_TOL = 0.05  # |sin q2| below this is near-singular (lib/core/README.md)


class KinematicsError(ValueError):
    """The arm cannot follow a point: `reason` is "unreachable" or "near-singular",
    `index` the first failing sample, `gamma` its path parameter (None outside a path)."""

    def __init__(self, reason, index, gamma=None):
        where = f"gamma = {gamma!r}" if gamma is not None else f"sample {index}"
        super().__init__(f"{reason} at {where}")
        self.reason, self.index, self.gamma = reason, index, gamma


def _wrap(angle):
    """Angle mapped into (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2 * np.pi)


def _rows(a):
    return np.atleast_2d(np.asarray(a, dtype=float))


def _samples(a):
    return np.atleast_1d(np.asarray(a, dtype=float))


def _matvec(A, x):
    return np.einsum("nij,nj->ni", A, x)


def _tmatvec(A, x):
    return np.einsum("nji,nj->ni", A, x)


def _as_xy(z):
    """Complex numbers (N,) as planar vectors (N, 2)."""
    return np.stack([z.real, z.imag], axis=-1)


class Model:
    """Kinematics, dynamics and motors of one task (scara_ref.task.Task)."""

    def __init__(self, task):
        self.task = task
        robot = task.robot
        self.n, self.l1, self.l2 = robot.n, robot.l1, robot.l2
        self.elbow = task.path.elbow
        self._path = make_path(task.path)

    # -- path and kinematics (§1) -------------------------------------------------------

    def path_derivs(self, gamma):
        """r, r', r'', r''', r'''' at gamma: (5, N, 3)."""
        return self._path.derivs(_samples(gamma))

    def _links(self, q):
        """The two links as complex numbers l1 e^{i q1}, l2 e^{i (q1 + q2)}."""
        return self.l1 * np.exp(1j * q[:, 0]), self.l2 * np.exp(1j * (q[:, 0] + q[:, 1]))

    def fk(self, q):
        q = _rows(q)
        e1, e12 = self._links(q)
        r = np.zeros((len(q), 3))
        r[:, :2] = _as_xy(e1 + e12)
        if self.n == 3:
            r[:, 2] = -q[:, 2]
        return r

    def jacobian(self, q):
        """dr/dq (N, n, n); the planar columns are i p and i l2 e^{i q12} in complex form."""
        q = _rows(q)
        e1, e12 = self._links(q)
        J = np.zeros((len(q), self.n, self.n))
        J[:, :2, 0] = _as_xy(1j * (e1 + e12))
        J[:, :2, 1] = _as_xy(1j * e12)
        if self.n == 3:
            J[:, 2, 2] = -1.0
        return J

    def jacobian_dot(self, q, qd):
        """dJ/dt: d/dt (i l e^{i theta}) = -theta_dot l e^{i theta}."""
        q, qd = _rows(q), _rows(qd)
        e1, e12 = self._links(q)
        w1, w12 = qd[:, 0], qd[:, 0] + qd[:, 1]
        Jd = np.zeros((len(q), self.n, self.n))
        Jd[:, :2, 0] = _as_xy(-(w1 * e1 + w12 * e12))
        Jd[:, :2, 1] = _as_xy(-w12 * e12)
        return Jd

    def ik(self, r, gamma=None):
        """q with q1 in (-pi, pi] on the task's elbow branch; raises KinematicsError at the
        first sample that is unreachable (|c2| > 1) or near-singular (|sin q2| < 0.05)."""
        r = _rows(r)
        x, y = r[:, 0], r[:, 1]
        l1, l2 = self.l1, self.l2
        c2 = (x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2)
        unreachable = np.abs(c2) > 1
        singular = ~unreachable & (np.sqrt(np.maximum(1 - c2**2, 0)) < SINGULAR_TOL)
        failing = np.flatnonzero(unreachable | singular)
        if failing.size:
            i = failing[0]
            raise KinematicsError("unreachable" if unreachable[i] else "near-singular", i,
                                  None if gamma is None else float(gamma[i]))
        q = np.zeros((len(r), self.n))
        q[:, 1] = self.elbow * np.arccos(c2)
        q[:, 0] = _wrap(np.arctan2(y, x) - np.arctan2(l2 * np.sin(q[:, 1]), l1 + l2 * np.cos(q[:, 1])))
        if self.n == 3:
            q[:, 2] = -r[:, 2]
        return q

    def _q1_rate(self, q, r1):
        return np.linalg.solve(self.jacobian(q)[:, :2, :2], r1[:, :2, None])[:, 0, 0]

    def _ik_along(self, gamma):
        """IK on the branch whose q1 is continuous in gamma and starts at IK's value at 0.

        On a grid from 0 to every requested gamma, each step of q1 is the wrapped IK difference
        shifted by the multiple of 2 pi nearest to the trapezoidal integral of q1'. The grid is
        refined until every shift is unambiguous (residual < 0.1 rad, far below pi). A point
        the arm cannot follow is reported at the first failing grid gamma.
        """
        lo, hi = min(0.0, gamma.min()), max(0.0, gamma.max())
        for intervals in 64 * 4 ** np.arange(8):
            grid = np.unique(np.concatenate([[0.0], gamma, np.linspace(lo, hi, intervals + 1)]))
            r = self.path_derivs(grid)
            q = self.ik(r[0], grid)
            rate = self._q1_rate(q, r[1])
            predicted = 0.5 * (rate[1:] + rate[:-1]) * np.diff(grid)
            residual = _wrap(np.diff(q[:, 0]) - predicted)
            if np.max(np.abs(residual), initial=0.0) < 0.1:
                break
        else:
            raise RuntimeError("q1 could not be unwrapped along the path")
        q1 = np.concatenate([[0.0], np.cumsum(predicted + residual)])
        start = np.searchsorted(grid, 0.0)
        q[:, 0] = q1 - q1[start] + q[start, 0]
        return q[np.searchsorted(grid, gamma)]

    def joint_path(self, gamma):
        """q, q', q'', q''', q'''' along the path: (5, N, n)."""
        gamma = _samples(gamma)
        return self._joint_derivs(gamma, self.path_derivs(gamma))

    def _joint_derivs(self, gamma, r):
        """Joint derivatives by differentiating p = l1 e^{i theta1} + l2 e^{i theta12} with
        theta1 = q1, theta12 = q1 + q2: d^k e^{i theta}/d gamma^k = e^{i theta} B_k(i theta',
        ..., i theta^(k)) (complete Bell polynomials). B_k is linear in its last argument, whose
        coefficient is J q^(k), so each order solves J q^(k) = r^(k) - (p^(k) with q^(k) = 0)."""
        q = np.zeros((ORDERS, len(gamma), self.n))
        q[0] = self._ik_along(gamma)
        links = self._links(q[0])
        J = self.jacobian(q[0])[:, :2, :2]
        bell = [[np.ones(len(gamma))], [np.ones(len(gamma))]]  # B_0 .. B_{k-1} per angle
        x = [[None], [None]]  # x[a][m] = i theta_a^(m)
        for k in range(1, ORDERS):
            # B_k = sum_{j<k} C(k-1, j) B_{k-1-j} x_{j+1}; without its j = k-1 term (= x_k):
            rest = [sum(comb(k - 1, j) * bell[a][k - 1 - j] * x[a][j + 1] for j in range(k - 1))
                    for a in range(2)]
            known = _as_xy(links[0] * rest[0] + links[1] * rest[1])
            q[k][:, :2] = np.linalg.solve(J, (r[k][:, :2] - known)[..., None])[..., 0]
            for a, theta_k in enumerate((q[k][:, 0], q[k][:, 0] + q[k][:, 1])):
                x[a].append(1j * theta_k)
                bell[a].append(rest[a] + x[a][k])
        if self.n == 3:
            q[:, :, 2] = -r[:, :, 2]
        return q

    # -- dynamics (§2-§4) -------------------------------------------------------------------

    def _k_h(self, q):
        """k = l1MX2 cos q2 - l1MY2 sin q2 and h = -dk/dq2 = l1MX2 sin q2 + l1MY2 cos q2."""
        robot, q2 = self.task.robot, q[:, 1]
        k = robot.l1MX2 * np.cos(q2) - robot.l1MY2 * np.sin(q2)
        h = robot.l1MX2 * np.sin(q2) + robot.l1MY2 * np.cos(q2)
        return k, h

    def mass(self, q):
        q = _rows(q)
        robot = self.task.robot
        k, _ = self._k_h(q)
        M = np.zeros((len(q), self.n, self.n))
        M[:, 0, 0] = robot.ZZ1R + robot.ZZ2 + 2 * k + robot.Ia[0]
        M[:, 0, 1] = M[:, 1, 0] = robot.ZZ2 + k
        M[:, 1, 1] = robot.ZZ2 + robot.Ia[1]
        if self.n == 3:
            M[:, 2, 2] = robot.m3 + robot.Ia[2]
        return M

    def mass_dot(self, q, qd):
        """dM/dt = dM/dq2 qd2 (M depends on q2 only, through k; dk/dq2 = -h)."""
        q, qd = _rows(q), _rows(qd)
        _, h = self._k_h(q)
        Md = np.zeros((len(q), self.n, self.n))
        Md[:, 0, 0] = -2 * h * qd[:, 1]
        Md[:, 0, 1] = Md[:, 1, 0] = -h * qd[:, 1]
        return Md

    def coriolis_matrix(self, q, qd):
        """The C of model.md §2 (C qd = c, Mdot - 2C skew-symmetric)."""
        q, qd = _rows(q), _rows(qd)
        _, h = self._k_h(q)
        C = np.zeros((len(q), self.n, self.n))
        C[:, 0, 0] = -h * qd[:, 1]
        C[:, 0, 1] = -h * (qd[:, 0] + qd[:, 1])
        C[:, 1, 0] = h * qd[:, 0]
        return C

    def bias(self, q, qd):
        """c(q, qd) = [-h (2 qd1 qd2 + qd2^2), h qd1^2, 0]."""
        q, qd = _rows(q), _rows(qd)
        _, h = self._k_h(q)
        c = np.zeros((len(q), self.n))
        c[:, 0] = -h * (2 * qd[:, 0] * qd[:, 1] + qd[:, 1] ** 2)
        c[:, 1] = h * qd[:, 0] ** 2
        return c

    def bias_dot(self, q, qd, qdd):
        """dc/dt, with dh/dt = k qd2."""
        q, qd, qdd = _rows(q), _rows(qd), _rows(qdd)
        k, h = self._k_h(q)
        w1, w2, a1, a2 = qd[:, 0], qd[:, 1], qdd[:, 0], qdd[:, 1]
        cd = np.zeros((len(q), self.n))
        cd[:, 0] = -k * w2 * (2 * w1 * w2 + w2**2) - h * (2 * a1 * w2 + 2 * w1 * a2 + 2 * w2 * a2)
        cd[:, 1] = k * w2 * w1**2 + 2 * h * w1 * a1
        return cd

    def gravity(self, q):
        """G = 0 in the horizontal plane; scara_rrp's axis 3 holds G3 = -m3 g."""
        G = np.zeros((len(_rows(q)), self.n))
        if self.n == 3:
            G[:, 2] = -self.task.robot.m3 * self.task.robot.g
        return G

    def friction(self, qd, qdd):
        """tau_f = Fv qd + Fs tanh(qd / eps) (it opposes motion) and its time derivative."""
        qd, qdd = _rows(qd), _rows(qdd)
        robot = self.task.robot
        eps = robot.smoothing
        tau_f = robot.viscous * qd + robot.coulomb * np.tanh(qd / eps)
        decay = np.exp(-2 * np.abs(qd) / eps)  # sech^2 x = 4 e^{-2|x|} / (1 + e^{-2|x|})^2, no overflow
        tau_f_dot = (robot.viscous + robot.coulomb * 4 * decay / ((1 + decay) ** 2 * eps)) * qdd
        return tau_f, tau_f_dot

    def contact(self, q, qd, qdd):
        """Force of the plane on the tip F (N, 2), dF/dt, and their joint torques J^T F and
        d/dt (J^T F) (N, n), with v = J qd and a = J qdd + Jdot qd (planar rows of J)."""
        q, qd, qdd = _rows(q), _rows(qd), _rows(qdd)
        contact = self.task.contact
        J = self.jacobian(q)[:, :2, :]
        Jd = self.jacobian_dot(q, qd)[:, :2, :]
        v = _matvec(J, qd)
        a = _matvec(J, qdd) + _matvec(Jd, qd)
        gain = contact.mu * contact.normal_force
        match contact.model:
            case "none":
                F, Fd = np.zeros_like(v), np.zeros_like(v)
            case "viscous":
                F, Fd = -gain * v, -gain * a
            case "coulomb":
                speed = np.sqrt(np.sum(v**2, axis=1, keepdims=True) + contact.smoothing**2)
                F = -gain * v / speed
                Fd = -gain * (a / speed - v * np.sum(v * a, axis=1, keepdims=True) / speed**3)
            case other:
                raise ValueError(f"unknown contact model {other!r}")
        return F, Fd, _tmatvec(J, F), _tmatvec(Jd, F) + _tmatvec(J, Fd)

    def torque(self, q, qd, qdd, qddd):
        """Motor torque tau = M qdd + c + G + tau_f - J^T F and its time derivative (§4)."""
        q, qd, qdd, qddd = _rows(q), _rows(qd), _rows(qdd), _rows(qddd)
        M = self.mass(q)
        tau_f, tau_f_dot = self.friction(qd, qdd)
        _, _, tau_ext, tau_ext_dot = self.contact(q, qd, qdd)
        tau = _matvec(M, qdd) + self.bias(q, qd) + self.gravity(q) + tau_f - tau_ext
        tau_dot = (_matvec(self.mass_dot(q, qd), qdd) + _matvec(M, qddd)
                   + self.bias_dot(q, qd, qdd) + tau_f_dot - tau_ext_dot)
        return tau, tau_dot

    # -- motors (§5) and one constraint sample -------------------------------------------

    def motor(self, tau, tau_dot, qd):
        """Armature current I = tau / (N Kt), its rate, and the voltage U = R I + L dI + Kb N qd."""
        m = self.task.motors
        I = _rows(tau) / (m.gear * m.Kt)
        dI = _rows(tau_dot) / (m.gear * m.Kt)
        return I, dI, m.R * I + m.L * dI + m.Kb * m.gear * _rows(qd)

    def evaluate(self, gamma, gamma_d, gamma_dd, gamma_ddd):
        """Every constrained quantity at (gamma, gamma_dot, gamma_ddot, gamma_dddot), via the
        joint path: qd = q' gd, qdd = q' gdd + q'' gd^2, qddd = q' gddd + 3 q'' gd gdd + q''' gd^3."""
        g, gd, gdd, gddd = np.broadcast_arrays(*map(_samples, (gamma, gamma_d, gamma_dd, gamma_ddd)))
        r = self.path_derivs(g)
        q = self._joint_derivs(g, r)
        gd, gdd, gddd = gd[:, None], gdd[:, None], gddd[:, None]
        qd = q[1] * gd
        qdd = q[1] * gdd + q[2] * gd**2
        qddd = q[1] * gddd + 3 * q[2] * gd * gdd + q[3] * gd**3
        tau, tau_dot = self.torque(q[0], qd, qdd, qddd)
        I, dI, U = self.motor(tau, tau_dot, qd)
        return {"r": r[0], "q": q[0], "qd": qd, "qdd": qdd, "qddd": qddd,
                "tau": tau, "tau_dot": tau_dot, "I": I, "dI": dI, "U": U}
