"""IDIM-LS (Gautier & Khalil): the base parameters of model.md from logged runs.

Per run (one log): encoder counts -> joint positions (the centre of each count, q = (c + 1/2)
2 pi / (cpr N)); a zero-phase Butterworth low-pass (forward-backward, order 4, cutoff f_diff)
and 5-point central differences give qd, qdd; then the regressors are built at the full rate
and "parallel filtered": every column and the measured side go through the same zero-phase
low-pass (cutoff f_par < f_diff) and are decimated, so the equations stay exact for the
linear parts while noise and the differentiation's errors above f_par are removed.

Electrical equation per joint, over each tick [kT, (k+1)T) on which the drive holds U_k, exact
for the held voltage (fit_armature):
    U_k = R Ibar_k + (L - R kappa) (I_k+1 - I_k)/T + Kb N ((q_k+1 - q_k)/T - kappa qdd_k),
    Ibar_k = (I_k + I_k+1)/2, kappa = kappa(L / R, T)  (_kappa: the mean current over the tick)
nonlinear in tau = L / R alone: the residual is profiled over tau (R and Kb linear for each tau)
and minimised; L's standard deviation comes from the Jacobian in (R, tau, Kb). L is "not
identifiable at this sampling" (nominal kept, the reason says so, with L/R against the tick)
when its relative standard deviation exceeds max_rsd or when a free fit of kappa explains the
rows better (F test at p_model): _flag_inductance.

Mechanical equation: N Kt I = Y(q, qd, qdd) theta, every joint's rows stacked, each joint's
rows weighted by 1/sigma_j (sigma_j from a first unweighted solve: Gautier's WLS). Kt is not
identifiable from positions, voltages and currents (theta and Kt can be scaled together with
identical motions, currents and voltages); it is taken as Kb times the nominal task's Kt/Kb
(1 for a power-conserving motor in SI, and in every shipped task), and its standard deviation
is propagated into theta's.

A parameter whose relative standard deviation exceeds max_rsd, or whose column is zero in
these logs, is "not identified": it is fixed at its nominal value and the others are solved
again; the report says so, with its standard deviation.
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import signal

from . import _paths  # noqa: F401  (puts tools/can on sys.path)
from .regressor import ELECTRICAL_NAMES, Regressor

import scara_canlog  # noqa: E402

CPR = 16384
F_DIFF = 40.0  # Hz: differentiation low-pass (far above the motion, far below 500 Hz)
F_PAR = 12.0  # Hz: parallel (decimation) filter
MAX_RSD = 0.10  # relative standard deviation above which a parameter is "not identified"
MIN_RECORDS = 500  # per run: well above the filters' edge transients
P_MODEL = 1e-3  # armature model consistency: a free kappa fitting better at this significance refuses L


class IdentifyError(ValueError):
    """Logs that cannot give an estimate; the message names the file and what is missing."""


@dataclass
class Run:
    """One run's measurements: t (K,), q (K, n) rad/m, U (K, n) V (applied over [t_k,
    t_k + T)), I (K, n) A, period T."""

    file: str
    t: np.ndarray
    q: np.ndarray
    U: np.ndarray
    I: np.ndarray
    period: float
    u_field: float = np.inf  # |U| at which the log's field saturates


@dataclass
class Settings:
    cpr: int = CPR
    f_diff: float = F_DIFF
    f_par: float = F_PAR
    max_rsd: float = MAX_RSD
    min_records: int = MIN_RECORDS
    p_model: float = P_MODEL


@dataclass
class Estimate:
    names: list
    nominal: np.ndarray
    value: np.ndarray
    std: np.ndarray
    identified: np.ndarray  # bool
    reason: list
    extra: dict = field(default_factory=dict)

    def as_dict(self):
        return {k: v for k, v in zip(self.names, self.value)}

    def rsd(self):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.value != 0, self.std / np.abs(self.value), np.inf)


def load_run(path, task, settings):
    """A Run from a CAN log (.log, .asc, .blf: tools/can/scara_canlog.read_log) or from arrays
    (.npz with t, counts, volts, amps, period: what `scara_canlog.py RUN.log -o RUN.npz` writes)."""
    n, gear = task.robot.n, task.motors.gear[:task.robot.n]
    path = str(path)
    if path.endswith(".npz"):
        try:
            z = np.load(path)
            t, counts, volts, amps = (np.asarray(z[k], dtype=float) for k in ("t", "counts", "volts", "amps"))
            period = float(z["period"])
        except (OSError, KeyError, ValueError) as err:
            raise IdentifyError(f"{path}: not a run archive (t, counts, volts, amps, period): {err}") from None
        u_field = np.inf
    else:
        try:
            r = scara_canlog.read_log(path, n)
        except scara_canlog.LogError as err:
            raise IdentifyError(str(err)) from None
        t, counts, volts, amps, period = r.t, r.counts.astype(float), r.volts, r.amps, r.period
        u_field = scara_canlog.field_range(signal="LogVolt")[1]
    for name, a in (("t", t), ("counts", counts), ("volts", volts), ("amps", amps)):
        if a.shape[0] != t.shape[0] or (a.ndim == 2 and a.shape[1] != n):
            raise IdentifyError(f"{path}: {name} has shape {a.shape}, expected ({len(t)}, {n})")
        bad = ~np.isfinite(a)
        if bad.any():
            k = np.argwhere(bad)[0]
            raise IdentifyError(f"{path}: {name} is not finite (NaN or inf) at record {k[0]}"
                                + (f", joint {k[1] + 1}" if a.ndim == 2 else "")
                                + f" ({int(bad.sum())} values)")
    if not (np.isfinite(period) and period > 0):
        raise IdentifyError(f"{path}: period {period!r} s is not > 0")
    gaps = np.flatnonzero(np.abs(np.diff(t) - period) > 0.5 * period)
    if gaps.size:
        k = gaps[0]
        raise IdentifyError(f"{path}: records missing between t = {t[k]:.6f} s and {t[k + 1]:.6f} s "
                            f"(period {period * 1e3:.3f} ms): a gap cannot be differentiated across")
    q = (counts + 0.5) * (2 * np.pi) / (settings.cpr * gear)
    return Run(path, t, q, volts, amps, period, u_field)


def check_run(run, task, settings):
    """Refuse what would give a silently bad estimate: too short, saturated voltage."""
    K = len(run.t)
    if K < settings.min_records:
        raise IdentifyError(f"{run.file}: too short: {K} records ({K * run.period:.3f} s), at least "
                            f"{settings.min_records} needed (the filters' edges alone take "
                            f"{2 * _edge(run.period, settings)} records)")
    u_max = np.minimum(task.motors.U_max[:task.robot.n], run.u_field)
    for j in range(task.robot.n):
        sat = np.abs(run.U[:, j]) >= u_max[j] - 1e-9
        if sat.any():
            k = np.flatnonzero(sat)
            raise IdentifyError(f"{run.file}: joint {j + 1}: voltage saturated (|U| >= {u_max[j]:g} V) in "
                                f"{k.size} records, first at t = {run.t[k[0]]:.6f} s: the applied voltage is "
                                f"not known there; plan the excitation below U_max")


def _edge(period, settings):
    """Records dropped at each end: the parallel filter's transient (3 time constants)."""
    return int(np.ceil(3.0 / (settings.f_par * period)))


def _lowpass(x, cutoff, period):
    b, a = signal.butter(4, cutoff * 2 * period)
    return signal.filtfilt(b, a, x, axis=0, padtype="odd", padlen=min(len(x) - 1, 3 * max(len(a), len(b)) * 20))


def _deriv(x, period):
    """First and second derivatives by 5-point central differences (one-sided at the ends)."""
    d1 = np.gradient(x, period, axis=0, edge_order=2)
    d2 = np.gradient(d1, period, axis=0, edge_order=2)
    d1[2:-2] = (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * period)
    d2[2:-2] = (-x[4:] + 16 * x[3:-1] - 30 * x[2:-2] + 16 * x[1:-3] - x[:-4]) / (12 * period**2)
    return d1, d2


def run_rows(run, task, reg, settings):
    """The filtered, decimated rows of one run: mechanical (Y (r, n, p), I (r, n)) and
    electrical (E (r, n, 3), U (r, n)), plus the full-rate signals for the report."""
    T = run.period
    qf = _lowpass(run.q, settings.f_diff, T)
    qd, qdd = _deriv(qf, T)
    Y = reg.Y(qf, qd, qdd)
    n = reg.n
    gear = task.motors.gear[:n]
    # electrical: one row per tick, U_k against the mean current, its rate, the mean speed
    v = np.diff(run.q, axis=0) / T
    E = np.stack([0.5 * (run.I[1:] + run.I[:-1]), np.diff(run.I, axis=0) / T, gear * v], axis=-1)
    Ue = run.U[:-1]
    acc = gear * 0.5 * (qdd[1:] + qdd[:-1])  # motor acceleration at mid-tick
    decim = max(1, int(np.floor(1.0 / (2.5 * settings.f_par * T))))
    edge = _edge(T, settings)
    par = lambda a: _lowpass(a, settings.f_par, T)[edge:-edge:decim]  # noqa: E731
    K = len(run.t)
    return {
        "E": par(E.reshape(K - 1, -1)).reshape(-1, n, 3), "Ue": par(Ue), "acc": par(acc),
        "full": {"t": run.t, "q": qf, "qd": qd, "qdd": qdd, "I": run.I, "U": run.U, "Y": Y},
        "decimation": decim, "edge": edge, "par": par,
    }


def mechanical_rows(row, T, kappa, motor_acc_gain):
    """Rows of N Kt Ibar = Ybar theta, one per tick: Ibar the current's mean over the tick
    (the exact formula of _kappa, with the identified L / R), Ybar the regressor at mid-tick.
    The sampled current is not what the sampled positions see: the voltage steps every tick
    and the current relaxes within it, a ripple that sampling at the ticks turns into a bias
    proportional to the voltage's rate; the mean current over the tick and the acceleration
    from positions sampled at the ticks are the same average."""
    f = row["full"]
    I, Y, qdd = f["I"], f["Y"], f["qdd"]
    dI = np.diff(I, axis=0) / T
    g1 = motor_acc_gain * 0.5 * (qdd[1:] + qdd[:-1])  # -slope of the current's target
    Ibar = 0.5 * (I[1:] + I[:-1]) - kappa * (dI + g1)
    Ybar = 0.5 * (Y[1:] + Y[:-1])
    K, n, p = Ybar.shape
    par = row["par"]
    return par(Ybar.reshape(K, -1)).reshape(-1, n, p), par(Ibar)


def _solve(A, b):
    """Least squares with the covariance scale: (x, residual, Cov / sigma^2 = (A^T A)^-1)."""
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    AtA_inv = np.linalg.pinv(A.T @ A)
    return x, b - A @ x, AtA_inv


def identify(runs, task, settings=Settings()):
    """Estimate every base parameter from the runs. Returns (electrical Estimate per joint as
    one Estimate, mechanical Estimate, diagnostics dict)."""
    if not runs:
        raise IdentifyError("no logs given")
    n = task.robot.n
    reg = Regressor.from_task(task)
    for r in runs:
        check_run(r, task, settings)
    rows = [run_rows(r, task, reg, settings) for r in runs]
    # a joint that never moves leaves its friction, and the inertia it alone excites, unknown
    peak = np.max([np.max(np.abs(r["full"]["qd"][r["edge"]:-r["edge"]]), axis=0) for r in rows], axis=0)
    for j in range(n):
        if peak[j] < 5 * task.robot.smoothing:
            raise IdentifyError(f"joint {j + 1} never moves in any log (peak speed {peak[j]:.3g} < "
                                f"5 eps_v = {5 * task.robot.smoothing:g}): its friction and inertia "
                                f"cannot be identified; log a motion that moves every joint")
    E = np.concatenate([r["E"] for r in rows])
    Ue = np.concatenate([r["Ue"] for r in rows])
    acc = np.concatenate([r["acc"] for r in rows])
    if any(abs(r.period - runs[0].period) > 1e-6 * runs[0].period for r in runs):
        raise IdentifyError("the logs have different periods: " + ", ".join(
            f"{r.file}: {r.period * 1e3:.3f} ms" for r in runs))
    gear = task.motors.gear[:n]

    # ---- electrical, per joint (module docstring): the armature model exact for the held voltage
    el_names, el_nom, el_val, el_std, el_sigma, el_cond, el_fit = [], [], [], [], [], [], []
    nominal_el = np.stack([task.motors.R[:n], task.motors.L[:n], task.motors.Kb[:n]], axis=1)
    T = runs[0].period
    for j in range(n):
        fit = fit_armature(E[:, j, :], Ue[:, j], acc[:, j], T)
        if not (fit["value"][0] > 0 and np.isfinite(fit["value"]).all()):
            raise IdentifyError(f"joint {j + 1}: the electrical equation does not fit these logs "
                                f"(R = {fit['value'][0]:.4g} ohm): is the logged current the armature current?")
        el_names += [f"{p}{j + 1}" for p in ELECTRICAL_NAMES]
        el_nom += list(nominal_el[j])
        el_val += list(fit["value"])
        el_std += list(np.sqrt(np.diag(fit["cov"])))
        el_sigma.append(fit["sigma"])
        el_cond.append(fit["cond"])
        el_fit.append(fit)
    el_val, el_std = np.array(el_val), np.array(el_std)
    elec = Estimate(el_names, np.array(el_nom), el_val.copy(), el_std, np.ones(3 * n, bool), [""] * (3 * n))
    _flag(elec, settings)
    for j, fit in enumerate(el_fit):
        _flag_inductance(elec, j, fit, T, settings)
    Kb = el_val[2::3]
    Kb_std = el_std[2::3]
    R_hat = el_val[0::3]
    # the tick-mean current needs L / R: the fitted one, also where L is not identified (its
    # effect on the mean current is then below the noise, whatever value is used)
    kappa = np.array([_kappa(f["tau"], T) for f in el_fit])
    mech_rows = [mechanical_rows(r, T, kappa, Kb * gear / R_hat) for r in rows]
    Y = np.concatenate([m[0] for m in mech_rows])
    I = np.concatenate([m[1] for m in mech_rows])
    ratio = task.motors.Kt[:n] / task.motors.Kb[:n]
    Kt, Kt_std = Kb * ratio, Kb_std * ratio

    # ---- mechanical: N Kt I = Y theta, WLS over the joints
    tau = gear * Kt * I  # (r, n)
    names = reg.names
    p = len(names)
    nominal = reg.theta(task)
    free = np.array([np.linalg.norm(Y[:, :, i]) > 1e-12 * max(1.0, np.linalg.norm(Y)) for i in range(p)])
    reason = ["" if f else "its column is zero in these logs" for f in free]
    fixed_at = {}  # parameter -> (estimate, std) when it was found not identified
    for _ in range(p):
        value, std, sigma, cond, jac_kt = _mech_wls(Y, tau, nominal, free, Kt)
        with np.errstate(divide="ignore", invalid="ignore"):
            std_kt = np.sqrt(std**2 + np.sum((jac_kt * Kt_std) ** 2, axis=1))
            rsd = np.where(value != 0, std_kt / np.abs(value), np.inf)
        worst = np.argmax(np.where(free, rsd, -1))
        if not free[worst] or rsd[worst] <= settings.max_rsd:
            break
        free[worst] = False
        fixed_at[worst] = (value[worst], std_kt[worst])
        reason[worst] = (f"relative standard deviation {rsd[worst] * 100:.3g} % > {settings.max_rsd * 100:g} % "
                         f"(estimate {value[worst]:.6g} +- {std_kt[worst]:.3g})")
    for i, (v, s) in fixed_at.items():
        std_kt[i] = s  # a fixed parameter keeps the standard deviation it was refused with
    mech = Estimate(list(names), nominal, value, std_kt, free.copy(), reason)
    mech.extra["refused_estimate"] = {names[i]: float(v) for i, (v, _) in fixed_at.items()}
    mech.extra.update(sigma=sigma, cond=cond, rows=int(Y.shape[0]))
    elec.extra.update(sigma=el_sigma, cond=el_cond, rows=int(E.shape[0]),
                      armature=[{k: f[k] for k in ("tau", "F", "p", "rss", "rss_free", "kappa_free", "kappa_free_std")}
                                for f in el_fit])
    diag = {"Kt": Kt, "Kt_std": Kt_std, "Kt_over_Kb": ratio, "rows": rows, "peak_speed": peak}
    return elec, mech, diag


def _kappa(tau, T):
    """Within tick k the current relaxes with time constant tau = L / R towards a target that
    drifts with the back-EMF, so its integral over the tick is not the trapezoid's: exactly
    (U held, speed linear in time) int I dt / T = (I_k + I_k+1)/2 - kappa (dI/T - g1), g1 the
    target's slope -Kb N qdd / R, with kappa = tau - T / (1 - exp(-T / tau)) + T/2 (0 for
    tau >> T: the trapezoid; tau - T/2 for tau << T: the current at the tick's end, lagging
    its target by tau). Put into U T = R int I + L dI + Kb N dq, the row keeps its form with
    L - R kappa in place of L and the speed shifted by -kappa qdd."""
    if tau <= 0:
        return -T / 2
    return tau - T / -np.expm1(-T / tau) + T / 2


def _dkappa(tau, T):
    """d kappa / d tau = 1 - (x/2 / sinh(x/2))^2, x = T / tau (0 for tau >> T, 1 for tau << T)."""
    x = T / tau
    if x > 1400:  # sinh overflows; the square is 0 to double precision long before
        return 1.0
    return 1.0 - (0.5 * x / np.sinh(0.5 * x)) ** 2


TAU_GRID = np.logspace(-3, 3, 241)  # tau / T searched: from a thousandth of a tick to 1000 ticks


def fit_armature(E, U, acc, T):
    """One joint's armature circuit from its rows: U = R Ibar + (L - R kappa) dI/T + Kb N (v - kappa qdd),
    E the columns (Ibar, dI/T, N v), acc = N qdd, kappa = _kappa(L / R, T): the model is exact
    for the held voltage (and a speed linear over the tick), with tau = L / R in it twice, in
    the current's rate and through kappa in the speed (the shift of the mean current by the
    back-EMF's drift, which for tau < T carries most of what the rows know about tau).

    Nonlinear in tau alone: for each tau the rows are linear in R and Kb, so the residual is
    profiled over a grid of tau (TAU_GRID, logarithmic) and its minimum refined; a fixed-point
    iteration on kappa (estimate L, recompute kappa, again) converges where the rows do not fit
    best when tau < T (it gave L 3.9 x the truth on thesis_rrp joint 3, tau = 0.38 ms).
    Covariance from the Jacobian in (R, tau, Kb), then L = R tau.

    The consistency check: the same rows with kappa free, as a fourth linear parameter
    (coefficient -Kb kappa of acc); an F test of the constrained against the free fit says
    whether the held-voltage model explains how the rows depend on the acceleration
    (F, p). Returns a dict: value (R, L, Kb), cov (3 x 3), tau, sigma, rss, cond, the free
    fit's kappa and its standard deviation, rss_free, F, p."""
    from scipy import optimize, stats

    def profile(tau):
        k = _kappa(tau, T)
        A = np.stack([E[:, 0] + (tau - k) * E[:, 1], E[:, 2] - k * acc], axis=1)
        x, *_ = np.linalg.lstsq(A, U, rcond=None)
        r = U - A @ x
        return float(r @ r), x

    grid = TAU_GRID * T
    rss = np.array([profile(t)[0] for t in grid])
    i = int(np.argmin(rss))
    lo, hi = np.log(grid[max(i - 1, 0)]), np.log(grid[min(i + 1, len(grid) - 1)])
    best = optimize.minimize_scalar(lambda lt: profile(np.exp(lt))[0], bounds=(lo, hi), method="bounded",
                                    options={"xatol": 1e-7})
    tau = float(np.exp(best.x)) if best.fun <= rss[i] else float(grid[i])
    rss_c, (R, Kb) = profile(tau)
    k, dk = _kappa(tau, T), _dkappa(tau, T)
    # Jacobian of the prediction in (R, tau, Kb)
    J = np.stack([E[:, 0] + (tau - k) * E[:, 1], R * (1 - dk) * E[:, 1] - Kb * dk * acc, E[:, 2] - k * acc], axis=1)
    m = len(U)
    s2 = rss_c / (m - 3)
    C = s2 * np.linalg.pinv(J.T @ J)
    G = np.array([[1.0, 0.0, 0.0], [tau, R, 0.0], [0.0, 0.0, 1.0]])  # (R, tau, Kb) -> (R, L, Kb)
    A4 = np.stack([E[:, 0], E[:, 1], E[:, 2], acc], axis=1)
    x4, r4, C4 = _solve(A4, U)
    rss_f = float(r4 @ r4)
    s2f = rss_f / (m - 4)
    F = max(rss_c - rss_f, 0.0) / s2f if s2f > 0 else 0.0
    kf = -x4[3] / x4[2]
    # kappa_free = -c / Kb: first-order propagation of (Kb, c)
    gk = np.array([0.0, 0.0, x4[3] / x4[2] ** 2, -1.0 / x4[2]])
    return {"value": np.array([R, R * tau, Kb]), "cov": G @ C @ G.T, "tau": tau, "sigma": float(np.sqrt(s2)),
            "rss": rss_c, "cond": _cond(J), "kappa": k, "kappa_free": float(kf),
            "kappa_free_std": float(np.sqrt(gk @ (s2f * C4) @ gk)), "rss_free": rss_f, "F": float(F),
            "p": float(stats.f.sf(F, 1, m - 4))}


def _flag(est, settings):
    rsd = est.rsd()
    for i, (name, r) in enumerate(zip(est.names, rsd)):
        if r > settings.max_rsd:
            est.identified[i] = False
            est.reason[i] = f"relative standard deviation {r * 100:.3g} % > {settings.max_rsd * 100:g} %"
            est.extra.setdefault("refused_estimate", {})[name] = float(est.value[i])
            est.value[i] = est.nominal[i]
    return est


def _flag_inductance(elec, j, fit, T, settings):
    """Joint j's L is not identifiable at this sampling when its relative standard deviation
    exceeds max_rsd (its effect on the sampled currents is below the noise: with L / R far
    below the tick the current has settled within each tick and shows tau only as the lag
    tau - T/2 of its mean), or when the held-voltage model does not explain the rows (the
    free fit of kappa is better at p < settings.p_model: a current sensor that filters or
    lags, a voltage not held over the tick...). Either way the nominal L is kept and the
    reason says why, with L / R against the tick."""
    i = 3 * j + 1
    est_L, std_L = fit["value"][1], np.sqrt(fit["cov"][1, 1])
    rsd = std_L / abs(est_L) if est_L != 0 else np.inf
    ratio = f"L/R = {fit['tau'] * 1e3:.3g} ms against the {T * 1e3:.3g} ms tick"
    why = None
    if rsd > settings.max_rsd:
        why = (f"not identifiable at this sampling ({ratio}): relative standard deviation "
               f"{rsd * 100:.3g} % > {settings.max_rsd * 100:g} % (estimate {est_L:.4g} +- {std_L:.2g} H)")
    elif fit["p"] < settings.p_model:
        why = (f"not identifiable at this sampling ({ratio}): the held-voltage armature model does not explain "
               f"the rows (kappa fitted freely {fit['kappa_free'] * 1e3:.4g} +- {fit['kappa_free_std'] * 1e3:.2g} ms, "
               f"from L/R {fit['kappa'] * 1e3:.4g} ms; F = {fit['F']:.3g}, p = {fit['p']:.2g} < {settings.p_model:g}; "
               f"estimate {est_L:.4g} +- {std_L:.2g} H)")
    if why:
        elec.identified[i] = False
        elec.extra.setdefault("refused_estimate", {})[elec.names[i]] = float(est_L)
        elec.value[i] = elec.nominal[i]
        elec.std[i] = std_L
        elec.reason[i] = why
    return elec


def _cond(A):
    """Condition number of A with unit-norm columns (independent of the parameters' units)."""
    norms = np.linalg.norm(A, axis=0)
    keep = norms > 0
    s = np.linalg.svd(A[:, keep] / norms[keep], compute_uv=False)
    return float(s[0] / s[-1])


def _mech_wls(Y, tau, nominal, free, Kt):
    """WLS of the mechanical equation with the non-free parameters fixed at nominal.

    Returns value, std, sigma per joint, cond of the weighted regressor, and d value / d Kt_j
    (p, n) for propagating Kt's uncertainty."""
    r, n, p = Y.shape
    fixed = ~free
    b = tau - np.einsum("rnp,p->rn", Y[:, :, fixed], nominal[fixed])
    A = Y[:, :, free]
    # first pass: unweighted, for each joint's residual sigma
    x0, *_ = np.linalg.lstsq(A.transpose(1, 0, 2).reshape(r * n, -1), b.T.reshape(-1), rcond=None)
    res = b - np.einsum("rnp,p->rn", A, x0)
    cols = np.array([np.count_nonzero(np.linalg.norm(A[:, j, :], axis=0)) for j in range(n)])
    sigma = np.sqrt(np.sum(res**2, axis=0) / np.maximum(r - cols, 1))
    w = 1.0 / sigma
    Aw = (A * w[None, :, None]).transpose(1, 0, 2).reshape(r * n, -1)
    bw = (b * w[None, :]).T.reshape(-1)
    x, resw, C = _solve(Aw, bw)
    s2 = resw @ resw / (len(bw) - A.shape[2])
    value = nominal.copy()
    value[free] = x
    std = np.zeros(p)
    std[free] = np.sqrt(s2 * np.diag(C))
    # tau_j scales with Kt_j: d x / d Kt_j = pinv(Aw) (bw restricted to joint j) / Kt_j
    jac = np.zeros((p, n))
    pinv = C @ Aw.T
    for j in range(n):
        bj = np.zeros((r, n))
        bj[:, j] = (tau[:, j]) * w[j] / Kt[j]
        jac[free, j] = pinv @ bj.T.reshape(-1)
    return value, std, sigma, _cond(Aw), jac


def identified_doc(doc, task, elec, mech, diag):
    """The nominal task document with the identified values (robot as base parameters, with
    Ia1 regrouped into ZZ1R; motors R, L, Kb, Kt; contact mu = mu fn / f_n); path, limits and
    planner unchanged. Returns (document, notes): a value outside the task format's range
    (e.g. an inertia slightly below 0 when the truth is 0) is not written: the nominal value is
    kept, and noted."""
    from .taskio import base_params_doc

    out = base_params_doc(doc, task)
    n = task.robot.n
    v = mech.as_dict()
    notes = []

    def at_least(name, x, lo, strict=False):
        if (x <= lo) if strict else (x < lo):
            notes.append(f"{name}: estimate {x:.6g} is outside the task format's range; written as the nominal")
            return None
        return float(x)

    robot = out["robot"]
    bp = robot["base_params"]
    for k in ("ZZ1R", "ZZ2"):
        x = at_least(k, v[k], 0.0, strict=True)
        bp[k] = x if x is not None else bp[k]
    bp["l1MX2"], bp["l1MY2"] = float(v["l1MX2"]), float(v["l1MY2"])
    bp["Ia"] = [0.0]  # regrouped into ZZ1R
    for j in range(1, n):
        x = at_least(f"Ia{j + 1}", v[f"Ia{j + 1}"], 0.0)
        bp["Ia"].append(x if x is not None else float(task.robot.Ia[j]))
    if n == 3:
        x = at_least("m3", v["m3"], 0.0, strict=True)
        robot["m3"] = x if x is not None else robot["m3"]
    fr = robot["friction"]
    for key, p in (("viscous", "Fv"), ("coulomb", "Fs")):
        for j in range(n):
            x = at_least(f"{p}{j + 1}", v[f"{p}{j + 1}"], 0.0)
            fr[key][j] = x if x is not None else fr[key][j]
    if "mu_fn" in v and "contact" in out:
        fn = out["contact"]["normal_force"]
        if fn > 0:
            mu = v["mu_fn"] / fn
            if mu >= 0:
                out["contact"]["mu"] = float(mu)
            else:
                notes.append(f"mu_fn: estimate {v['mu_fn']:.6g} < 0; nominal kept")
    ev = elec.as_dict()
    for j, m in enumerate(out["motors"]):
        for k in ("R", "L", "Kb"):
            x = ev[f"{k}{j + 1}"]
            ok = x > 0 if k != "L" else x >= 0
            if ok:
                m[k] = float(x)
            else:
                notes.append(f"{k}{j + 1}: estimate {x:.6g} outside the task format's range; nominal kept")
        m["Kt"] = float(diag["Kt"][j]) if diag["Kt"][j] > 0 else m["Kt"]
    out["name"] = (doc["name"][:52] + "_ident")
    return out, notes
