"""The inverse dynamic model of lib/core/model.md, written linear in the base parameters.

    tau = Y(q, qd, qdd) theta                     (mechanical, per joint, model.md §2-§4)
    U   = R I + L dI/dt + Kb N qd                 (electrical, per joint, model.md §5)

Base parameters (Khalil's regrouping): joint 1's actuator inertia Ia1 only ever appears in
M11 beside ZZ1R, so the two are one parameter, called ZZ1R here ("ZZ1R + Ia1"); Ia2 stays
separate (M22 = ZZ2 + Ia2 while M12 = ZZ2 + k). scara_rrp joint 3: M33 = m3 + Ia3 and
G3 = -m3 g, so m3 (the gravity parameter, column qdd3 - g) and Ia3 (column qdd3) are both
identifiable. Coulomb friction Fs tanh(qd / eps_v) is linear in Fs with eps_v known from the
task; tip contact enters as one parameter mu*fn with eps_t known. Nothing here calls
scara_ref or the C library: tests/py/test_identify_regressor.py compares both with Y theta.
"""

import numpy as np


def _tanh_ratio(qd, eps):
    return np.tanh(qd / eps)


class Regressor:
    """The base-parameter regressor of one arm, from its geometry and the known smoothing
    constants (a scara_ref.task.Task gives them; the inertial and friction values are not used).

    names: the parameter names in column order; Y(q, qd, qdd) has shape (N, n, p)."""

    def __init__(self, model, l1, l2, eps_v, contact_model="none", eps_t=1e-3, g=9.81):
        if model not in ("scara2r", "scara_rrp"):
            raise ValueError(f"unknown robot model {model!r}")
        self.model, self.l1, self.l2 = model, float(l1), float(l2)
        self.n = 2 if model == "scara2r" else 3
        self.eps_v, self.g = float(eps_v), float(g)
        self.contact_model, self.eps_t = contact_model, float(eps_t)
        n = self.n
        names = ["ZZ1R", "ZZ2", "l1MX2", "l1MY2", "Ia2"]
        if n == 3:
            names += ["m3", "Ia3"]
        names += [f"Fv{j + 1}" for j in range(n)] + [f"Fs{j + 1}" for j in range(n)]
        if contact_model != "none":
            names.append("mu_fn")
        self.names = names

    @classmethod
    def from_task(cls, task):
        r, c = task.robot, task.contact
        return cls(r.model, r.l1, r.l2, r.smoothing, c.model, c.smoothing, r.g)

    def theta(self, task):
        """The parameter vector of a task (scara_ref.task.Task), in `names` order."""
        r, c = task.robot, task.contact
        values = {"ZZ1R": r.ZZ1R + r.Ia[0], "ZZ2": r.ZZ2, "l1MX2": r.l1MX2, "l1MY2": r.l1MY2,
                  "Ia2": r.Ia[1], "mu_fn": c.mu * c.normal_force}
        if self.n == 3:
            values.update(m3=r.m3, Ia3=r.Ia[2])
        for j in range(self.n):
            values[f"Fv{j + 1}"] = r.viscous[j]
            values[f"Fs{j + 1}"] = r.coulomb[j]
        return np.array([values[k] for k in self.names])

    def contact_columns(self, q, qd):
        """d tau / d(mu fn): + J^T v / |v|_eps (coulomb) or + J^T v (viscous), v = J qd planar."""
        q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
        J = np.zeros((len(q), 2, 2))
        J[:, 0, 0] = -self.l1 * s1 - self.l2 * s12
        J[:, 0, 1] = -self.l2 * s12
        J[:, 1, 0] = self.l1 * c1 + self.l2 * c12
        J[:, 1, 1] = self.l2 * c12
        v = np.einsum("nij,nj->ni", J, qd[:, :2])
        if self.contact_model == "coulomb":
            v = v / np.sqrt(np.sum(v * v, axis=1, keepdims=True) + self.eps_t**2)
        elif self.contact_model != "viscous":
            raise ValueError(f"unknown contact model {self.contact_model!r}")
        return np.einsum("nji,nj->ni", J, v)

    def Y(self, q, qd, qdd):
        q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
        n, names = self.n, self.names
        Y = np.zeros((len(q), n, len(names)))
        col = {k: i for i, k in enumerate(names)}
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        a1, a2 = qdd[:, 0], qdd[:, 1]
        w1, w2 = qd[:, 0], qd[:, 1]
        cor1 = 2 * w1 * w2 + w2**2  # c1 = -h cor1, c2 = h w1^2
        Y[:, 0, col["ZZ1R"]] = a1
        Y[:, 0, col["ZZ2"]] = Y[:, 1, col["ZZ2"]] = a1 + a2
        # k = MX c2 - MY s2 and h = MX s2 + MY c2 in M11 (2k), M12 (k), c1 and c2:
        Y[:, 0, col["l1MX2"]] = c2 * (2 * a1 + a2) - s2 * cor1
        Y[:, 1, col["l1MX2"]] = c2 * a1 + s2 * w1**2
        Y[:, 0, col["l1MY2"]] = -s2 * (2 * a1 + a2) - c2 * cor1
        Y[:, 1, col["l1MY2"]] = -s2 * a1 + c2 * w1**2
        Y[:, 1, col["Ia2"]] = a2
        if n == 3:
            Y[:, 2, col["m3"]] = qdd[:, 2] - self.g
            Y[:, 2, col["Ia3"]] = qdd[:, 2]
        for j in range(n):
            Y[:, j, col[f"Fv{j + 1}"]] = qd[:, j]
            Y[:, j, col[f"Fs{j + 1}"]] = _tanh_ratio(qd[:, j], self.eps_v)
        if "mu_fn" in col:
            Y[:, :2, col["mu_fn"]] = self.contact_columns(q, qd)
        return Y


ELECTRICAL_NAMES = ("R", "L", "Kb")

