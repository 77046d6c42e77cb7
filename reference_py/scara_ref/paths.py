"""Cartesian paths r(gamma) and their derivatives r' ... r'''' (lib/core/README.md, "Paths").

Every path is defined for all finite gamma (splines continue with their end pieces), so
finite differences at the ends of [0, gamma_f] are well defined.
"""

from math import comb, factorial

import numpy as np

ORDERS = 5  # r, r', r'', r''', r''''


def _quarter_turns(angle, k):
    """cos and sin of angle + k*pi/2: the k-th derivatives of cos and sin."""
    return np.cos(angle + k * np.pi / 2), np.sin(angle + k * np.pi / 2)


class Spiral:
    """The thesis's spiral (model.md §8): r = [rho sin g, 0.5 rho cos g, 0],
    rho = 0.4 - 0.1 g cos g; derivatives by Leibniz's rule, d^k(g cos g) = g cos^(k) + k cos^(k-1)."""

    def derivs(self, gamma):
        out = np.zeros((ORDERS, gamma.size, 3))
        rho = [0.4 - 0.1 * gamma * np.cos(gamma)]
        for k in range(1, ORDERS):
            rho.append(-0.1 * (gamma * _quarter_turns(gamma, k)[0] + k * _quarter_turns(gamma, k - 1)[0]))
        for k in range(ORDERS):
            for j in range(k + 1):
                cos_kj, sin_kj = _quarter_turns(gamma, k - j)
                out[k, :, 0] += comb(k, j) * rho[j] * sin_kj
                out[k, :, 1] += 0.5 * comb(k, j) * rho[j] * cos_kj
        return out


class Line:
    """r = p0 + (p1 - p0) gamma / L: gamma is the arc length."""

    def __init__(self, p0, p1):
        self.p0 = p0
        self.direction = (p1 - p0) / np.linalg.norm(p1 - p0)

    def derivs(self, gamma):
        out = np.zeros((ORDERS, gamma.size, 3))
        out[0] = self.p0 + gamma[:, None] * self.direction
        out[1] = self.direction
        return out


class Arc:
    """theta = theta0 + sign(theta1 - theta0) gamma / R, r = c + R [cos theta, sin theta, 0]."""

    def __init__(self, center, radius, theta0, theta1):
        self.center, self.radius, self.theta0 = center, radius, theta0
        self.rate = np.sign(theta1 - theta0) / radius  # d theta / d gamma

    def derivs(self, gamma):
        out = np.zeros((ORDERS, gamma.size, 3))
        theta = self.theta0 + self.rate * gamma
        for k in range(ORDERS):
            cos_k, sin_k = _quarter_turns(theta, k)
            out[k, :, 0] = self.radius * self.rate**k * cos_k
            out[k, :, 1] = self.radius * self.rate**k * sin_k
        out[0] += self.center
        return out


def _falling(k, j):
    """d^j/du^j u^k = falling(k, j) u^(k-j)."""
    return factorial(k) // factorial(k - j) if k >= j else 0


class Spline:
    """Natural quintic spline through the points, knots at cumulative chord length.

    Each piece i is sum_k a[i, k] u^k in its local u = (gamma - t_i) / h_i in [0, 1], which
    keeps the dense system well scaled. Unknowns 6 per piece; equations: both end values of
    every piece (2S), continuity of r' ... r'''' at the S-1 inner knots (4(S-1)), and
    r''' = r'''' = 0 at both ends (4): 6S in all.
    """

    DEGREE = 5

    def __init__(self, points):
        chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
        self.knots = np.concatenate([[0.0], np.cumsum(chords)])
        self.h = chords
        pieces = len(chords)
        width = self.DEGREE + 1
        # Row of the j-th u-derivative at u = 0 and at u = 1, over the coefficients a_0..a_5.
        at0 = np.array([[_falling(k, j) * (k == j) for k in range(width)] for j in range(width)], float)
        at1 = np.array([[_falling(k, j) for k in range(width)] for j in range(width)], float)
        A = np.zeros((width * pieces, width * pieces))
        b = np.zeros((width * pieces, points.shape[1]))
        row = 0

        def cols(i):
            return slice(width * i, width * (i + 1))

        for i in range(pieces):
            A[row, cols(i)], b[row] = at0[0], points[i]
            A[row + 1, cols(i)], b[row + 1] = at1[0], points[i + 1]
            row += 2
        for i in range(1, pieces):
            for j in range(1, 5):
                # d^j r/d gamma^j = h^-j d^j/du^j; the row is multiplied by h_{i-1}^j.
                A[row, cols(i - 1)] = at1[j]
                A[row, cols(i)] = -at0[j] * (chords[i - 1] / chords[i]) ** j
                row += 1
        for j in (3, 4):
            A[row, cols(0)] = at0[j]
            A[row + 1, cols(pieces - 1)] = at1[j]
            row += 2
        self.coef = np.linalg.solve(A, b).reshape(pieces, width, -1)

    def derivs(self, gamma):
        piece = np.clip(np.searchsorted(self.knots, gamma, side="right") - 1, 0, len(self.h) - 1)
        h = self.h[piece]
        u = (gamma - self.knots[piece]) / h
        coef = self.coef[piece]  # (N, 6, dims)
        out = np.zeros((ORDERS, gamma.size, 3))
        powers = np.arange(self.DEGREE + 1)
        for j in range(ORDERS):
            weights = np.array([_falling(k, j) for k in powers], float)
            basis = weights * u[:, None] ** np.maximum(powers - j, 0)  # (N, 6)
            out[j, :, : coef.shape[2]] = np.einsum("nk,nkd->nd", basis, coef) / h[:, None] ** j
        return out


def make_path(path):
    """The path object of a task's `path` section (scara_ref.task.Path)."""
    match path.type:
        case "spiral":
            return Spiral()
        case "line":
            return Line(path.p0, path.p1)
        case "arc":
            return Arc(path.center, path.radius, path.theta0, path.theta1)
        case "spline":
            return Spline(path.points)
    raise ValueError(f"unknown path type {path.type!r}")
