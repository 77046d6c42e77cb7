"""The loop-gain rule (lib/core/scara_tune.c) against an independent computation in NumPy.

The C code discretises the plant exactly with a matrix exponential; here the same ZOH transfer
function comes from the sampling (aliasing) sum of the continuous one,
    P(e^{jwT}) = (1 - e^{-jwT}) / T * sum_m P(j w_m) / (j w_m),   w_m = w + 2 pi m / T,
a different route to the same number. The designed gains must then give, by this independent
plant and the controller's own difference equation, |L| = 1 and the requested phase margin at
the crossover, and a closed loop (the plant integrated by RK4 on a fine grid, the drive's delay
and ZOH) that follows a reference step.

Tolerances: ALIAS_REL 1e-6: the sum's tail beyond |m| = 4000 is below (w_c T / 2 pi m)^3 ~ 1e-10
relative, so 1e-6 leaves room for rounding in both codes; the step response is judged on
settling to 1 % within 2 s and an overshoot below 60 % (the defaults, PM 40 deg with the
integral zero at half the crossover, give 43-50 % on a step; the tables' references are smooth).
"""

import ctypes

import numpy as np
import pytest

from conftest import BUILD

ALIAS_REL = 1e-6


class Plant(ctypes.Structure):
    _fields_ = [("j", ctypes.c_double), ("fv", ctypes.c_double), ("r", ctypes.c_double),
                ("l", ctypes.c_double), ("kt", ctypes.c_double), ("kb", ctypes.c_double),
                ("gear", ctypes.c_double), ("period", ctypes.c_double), ("delay_ticks", ctypes.c_uint)]


class Spec(ctypes.Structure):
    _fields_ = [("bandwidth_hz", ctypes.c_double), ("phase_margin_deg", ctypes.c_double),
                ("integral_ratio", ctypes.c_double), ("filter_ratio", ctypes.c_double)]


class Gains(ctypes.Structure):
    _fields_ = [("kp", ctypes.c_double), ("ki", ctypes.c_double), ("kd", ctypes.c_double),
                ("tau_d", ctypes.c_double), ("crossover_hz", ctypes.c_double),
                ("phase_margin_deg", ctypes.c_double), ("gain_margin_db", ctypes.c_double),
                ("stiffness_v_per_rad", ctypes.c_double)]


# thesis_spiral joints 1 and 2 (J = mean M_jj), thesis_rrp joint 3 (J = m3): (J, Fv, R, L, Kt, Kb, N)
PLANTS = {
    "spiral_j1": (3.79, 0.07, 3.0, 0.005, 0.08, 0.08, 60.0),
    "spiral_j2": (0.08, 0.013, 4.0, 0.005, 0.06, 0.06, 30.0),
    "rrp_j3": (1.0, 2.0, 2.0, 0.001, 0.03, 0.03, 2 * np.pi / 0.01),
}
T = 1e-3


@pytest.fixture(scope="module")
def lib():
    so = BUILD / "lib" / "libscara_probe.so"
    if not so.exists():
        pytest.fail(f"{so} missing: run `make test` (it builds the probe library)")
    lib = ctypes.CDLL(str(so))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.scara_tune_plant_response.argtypes = [ctypes.POINTER(Plant), ctypes.c_double, dp, dp]
    lib.scara_tune_design.argtypes = [ctypes.POINTER(Plant), ctypes.POINTER(Spec), ctypes.POINTER(Gains)]
    lib.scara_tune_spec_default.argtypes = [ctypes.POINTER(Spec)]
    return lib


def plant_of(name):
    return Plant(*PLANTS[name], T, 1)


def p_continuous(s, j, fv, r, l, kt, kb, n):
    return n * kt / (s * ((l * s + r) * (j * s + fv) + kt * kb * n * n))


def p_zoh(w, params, m_max=4000):
    m = np.arange(-m_max, m_max + 1)
    wm = w + 2 * np.pi * m / T
    s = 1j * wm
    return (1 - np.exp(-1j * w * T)) / T * np.sum(p_continuous(s, *params) / s)


def c_of(w, g):
    zi = np.exp(-1j * w * T)
    a = g.tau_d / (g.tau_d + T)
    return g.kp + g.ki * T / (1 - zi) + g.kd * (1 - a) / T * (1 - zi) / (1 - a * zi)


@pytest.mark.parametrize("name", sorted(PLANTS))
@pytest.mark.parametrize("w", [1.0, 30.0, 188.5, 900.0, 3000.0])
def test_plant_response_ShouldEqualTheSamplingSumOfTheContinuousPlant(lib, name, w):
    re, im = ctypes.c_double(), ctypes.c_double()
    p = plant_of(name)
    assert lib.scara_tune_plant_response(ctypes.byref(p), w, ctypes.byref(re), ctypes.byref(im)) == 0
    ref = p_zoh(w, PLANTS[name])
    assert abs(complex(re.value, im.value) - ref) <= ALIAS_REL * abs(ref)


def design(lib, name, bw=None):
    spec = Spec()
    lib.scara_tune_spec_default(ctypes.byref(spec))
    if bw is not None:
        spec.bandwidth_hz = bw
    g = Gains()
    assert lib.scara_tune_design(ctypes.byref(plant_of(name)), ctypes.byref(spec), ctypes.byref(g)) == 0
    return spec, g


@pytest.mark.parametrize("name", sorted(PLANTS))
@pytest.mark.parametrize("bw", [10.0, None])
def test_design_ShouldCrossOverWithThePhaseMarginByAnIndependentPlant(lib, name, bw):
    spec, g = design(lib, name, bw)
    wc = 2 * np.pi * spec.bandwidth_hz
    loop = np.exp(-1j * wc * T) * c_of(wc, g) * p_zoh(wc, PLANTS[name])
    assert abs(abs(loop) - 1) <= ALIAS_REL * 10
    assert abs(np.degrees(np.angle(loop)) + 180 - spec.phase_margin_deg) <= 1e-4


def closed_loop_step(params, g, ticks=3000, sub=40, ref=1e-3):
    """The drive's loop on the continuous plant: RK4, sub steps a tick, U held; the output of
    tick k's computation applied from tick k + 1 (one tick of delay)."""
    j, fv, r, l, kt, kb, n = params
    a = g.tau_d / (g.tau_d + T)
    x = np.zeros(3)  # q, qd, I

    def f(x, u):
        q, qd, i = x
        return np.array([qd, (n * kt * i - fv * qd) / j, (u - r * i - kb * n * qd) / l])

    integ = deriv = e_prev = 0.0
    u_next = 0.0
    out = np.empty(ticks)
    h = T / sub
    for k in range(ticks):
        u = u_next
        e = ref - x[0]
        deriv = a * deriv + g.kd * (1 - a) / T * (e - e_prev)
        integ += g.ki * T * e
        e_prev = e
        u_next = g.kp * e + integ + deriv
        out[k] = x[0]
        for _ in range(sub):
            k1 = f(x, u)
            k2 = f(x + h / 2 * k1, u)
            k3 = f(x + h / 2 * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_design_ShouldGiveAClosedLoopThatFollowsAStep(lib, name):
    _, g = design(lib, name)
    y = closed_loop_step(PLANTS[name], g) / 1e-3
    assert np.all(np.isfinite(y))
    assert np.max(y) < 1.6, f"overshoot {np.max(y) - 1:.2f}"
    assert np.all(np.abs(y[-1000:] - 1) < 0.01), "not settled within 1 % in 2 s"
