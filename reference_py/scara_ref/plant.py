"""Forward simulation of the plant of lib/core/model.md §2-§5 by fixed-step RK4: an
independent check of lib/sim (which integrates the same equations with CVODE's BDF).

    M(q) qdd = N Kt I - c(q, qd) - G(q) - tau_f(qd) + J^T F(q, qd)
    L dI/dt  = U - R I - Kb N qd          (L = 0: I = (U - Kb N qd) / R, algebraic)

Only scara_ref.model (the NumPy reference model) and scara_ref.vtab are used, never the C
library. The voltage is played as the drive plays a table (lib/vtab/README.md): sample k on
[k T, (k+1) T), 0 V after the last one; every RK4 step lies inside one sample interval
(`substeps` steps per sample), so the jumps of U fall on step boundaries and cost no accuracy.

Besides q, qd and I the integrator carries the energy integrals (e_in = ∫ U·I dt, ∫ I_j² dt,
e_friction = ∫ tau_f·qd dt, e_contact = -∫ (J^T F)·qd dt), as lib/sim does.

    from scara_ref import load_task
    from scara_ref.plant import simulate, table_volts
    volts, period = table_volts("move.vtab")
    run = simulate(load_task("task.json"), volts, period)   # run["q"]: (N + 1, n) at k T
"""

import numpy as np

from .model import Model
from .vtab import read_vtab


def table_volts(path):
    """The voltages of a table file: (volts (n_joints, n_samples) in V, period in s)."""
    header, samples = read_vtab(path)
    lsb = np.asarray(header["lsb_uv"], dtype=float)[:, None] * 1e-6
    return samples.astype(float) * lsb, header["period_ns"] * 1e-9


class Plant:
    """Right-hand side of the plant for one state y = [q, qd, I (joints with L > 0), e_in,
    e_friction, e_contact, ∫ I_j² (n)]."""

    def __init__(self, task):
        self.task, self.model = task, Model(task)
        self.n = n = task.robot.n
        m = task.motors
        self.R, self.L, self.Kt, self.Kb, self.N = (np.asarray(a, dtype=float)[:n]
                                                     for a in (m.R, m.L, m.Kt, m.Kb, m.gear))
        self.has_l = self.L > 0
        self.i_index = 2 * n + np.cumsum(self.has_l) - 1  # valid where has_l
        self.n_dyn = 2 * n + int(self.has_l.sum())
        self.size = self.n_dyn + 3 + n
        self._zero = np.zeros((1, n))

    def currents(self, y, u):
        """Armature currents: the states, or (U - Kb N qd) / R where L = 0."""
        n = self.n
        qd = y[n:2 * n]
        i = (u - self.Kb * self.N * qd) / self.R
        i[self.has_l] = y[self.i_index[self.has_l]]
        return i

    def rhs(self, y, u):
        """dy/dt at state y under voltages u (n,)."""
        n, model = self.n, self.model
        q, qd = y[None, :n], y[None, n:2 * n]
        i = self.currents(y, u)
        M = model.mass(q)[0]
        tau_f, _ = model.friction(qd, self._zero)
        _, _, tau_ext, _ = model.contact(q, qd, self._zero)
        rest = model.bias(q, qd)[0] + model.gravity(q)[0] + tau_f[0] - tau_ext[0]
        qdd = np.linalg.solve(M, self.N * self.Kt * i - rest)
        dy = np.empty(self.size)
        dy[:n] = y[n:2 * n]
        dy[n:2 * n] = qdd
        dI = (u - self.R * i - self.Kb * self.N * y[n:2 * n]) / np.where(self.has_l, self.L, 1.0)
        dy[2 * n:self.n_dyn] = dI[self.has_l]
        e = self.n_dyn
        dy[e] = u @ i
        dy[e + 1] = tau_f[0] @ y[n:2 * n]
        dy[e + 2] = -tau_ext[0] @ y[n:2 * n]
        dy[e + 3:] = i * i
        return dy

    def stored_energy(self, y, u):
        """Kinetic 1/2 qd^T M qd, potential -m3 g d (scara_rrp), inductive 1/2 sum L I^2."""
        n = self.n
        q, qd = y[None, :n], y[n:2 * n]
        kin = 0.5 * qd @ self.model.mass(q)[0] @ qd
        robot = self.task.robot
        pot = -robot.m3 * robot.g * y[2] if n == 3 else 0.0
        i = self.currents(y, u)
        ind = 0.5 * np.sum(self.L * i * i)
        return kin, pot, ind


def rest_current(task, q):
    """Currents that hold the arm at rest at q: G(q) / (N Kt)."""
    m = task.motors
    n = task.robot.n
    return Model(task).gravity(np.asarray(q, dtype=float)[None])[0] / (m.gear[:n] * m.Kt[:n])


def simulate(task, volts, period, substeps=4, settle_time=0.0, settle="zero", q0=None, i0=None):
    """RK4 with `substeps` steps per table sample, from rest at q0 (default: IK of the path
    start) with currents i0 (default: the holding currents), then `settle_time` seconds more
    at 0 V ("zero") or with the last sample held ("last"), in steps of period / substeps.

    Returns a dict of arrays at every sample boundary k T (k = 0 .. N) and then every period
    during the settle phase: t, q, qd, I (I with the voltage that applies from t on), and the
    energy terms e_in, e_copper, e_friction, e_contact, e_kin, e_pot, e_ind."""
    volts = np.atleast_2d(np.asarray(volts, dtype=float))
    plant = Plant(task)
    n = plant.n
    if volts.shape[0] != n:
        raise ValueError(f"the table has {volts.shape[0]} joints, the task {n}")
    if q0 is None:
        q0 = Model(task).joint_path(np.array([0.0]))[0][0]
    q0 = np.asarray(q0, dtype=float)
    if i0 is None:
        i0 = rest_current(task, q0)
    y = np.zeros(plant.size)
    y[:n] = q0
    y[2 * n:plant.n_dyn] = np.asarray(i0, dtype=float)[plant.has_l]

    n_samples = volts.shape[1]
    n_settle = int(round(settle_time / period))
    hold = volts[:, -1] if settle == "last" else np.zeros(n)
    h = period / substeps
    rows = n_samples + n_settle + 1
    out_y = np.empty((rows, plant.size))
    out_u = np.empty((rows, n))
    out_y[0] = y
    for k in range(n_samples + n_settle):
        u = volts[:, k] if k < n_samples else hold
        for _ in range(substeps):
            k1 = plant.rhs(y, u)
            k2 = plant.rhs(y + 0.5 * h * k1, u)
            k3 = plant.rhs(y + 0.5 * h * k2, u)
            k4 = plant.rhs(y + h * k3, u)
            y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        out_y[k + 1] = y
        out_u[k] = u
    out_u[-1] = hold if n_settle > 0 else 0.0  # the drive's 0 V after the table
    e = plant.n_dyn
    currents = np.array([plant.currents(yy, uu) for yy, uu in zip(out_y, out_u)])
    stored = np.array([plant.stored_energy(yy, uu) for yy, uu in zip(out_y, out_u)])
    i2 = out_y[:, e + 3:]
    return {
        "t": np.arange(rows) * period,
        "q": out_y[:, :n], "qd": out_y[:, n:2 * n], "I": currents, "U": out_u,
        "e_in": out_y[:, e], "e_friction": out_y[:, e + 1], "e_contact": out_y[:, e + 2],
        "i2_int": i2, "e_copper": i2 @ plant.R,
        "e_kin": stored[:, 0], "e_pot": stored[:, 1], "e_ind": stored[:, 2],
    }


def energy_residual(run, index=-1):
    """e_in - e_copper - e_friction - e_contact - change of (e_kin + e_pot + e_ind), J, from
    the start to row `index`."""
    stored = run["e_kin"] + run["e_pot"] + run["e_ind"]
    return (run["e_in"][index] - run["e_copper"][index] - run["e_friction"][index]
            - run["e_contact"][index] - (stored[index] - stored[0]))
