"""Orthogonal collocation at Gauss–Legendre points on a mesh aligned with the torque kinks.

The transcription of ``dy/ds = f(s, y, p)`` on a periodic mesh of ``K`` intervals: per interval
the start value ``Y_k0`` and the values ``Y_k1..Y_kd`` at the ``d`` Gauss points are unknowns.
Gauss collocation has order ``2d`` at the mesh points when the right-hand side is smooth inside
each interval, so mesh boundaries are placed on every dead centre, where ``M_D`` has its kinks.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class GaussLegendre:
    """Collocation coefficients of degree ``d`` on [0, 1] (points tau_0 = 0, tau_1..tau_d)."""

    degree: int

    @cached_property
    def points(self) -> np.ndarray:
        """Gauss–Legendre points in (0, 1)."""
        x, _ = np.polynomial.legendre.leggauss(self.degree)
        return (x + 1) / 2

    @cached_property
    def weights(self) -> np.ndarray:
        """Quadrature weights on [0, 1]."""
        _, w = np.polynomial.legendre.leggauss(self.degree)
        return w / 2

    @cached_property
    def _basis(self):
        tau = np.concatenate([[0.0], self.points])
        basis = []
        for j in range(self.degree + 1):
            poly = np.poly1d([1.0])
            for r in range(self.degree + 1):
                if r != j:
                    poly = poly * np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            basis.append(poly)
        return basis

    @cached_property
    def derivative(self) -> np.ndarray:
        """C[j, r] = dL_j/dtau at tau_r, r = 1..d: ``Y'(tau_r) = sum_j C[j, r] Y_j / h``."""
        deriv = [b.deriv() for b in self._basis]
        return np.array([[deriv[j](t) for t in self.points] for j in range(self.degree + 1)])

    @cached_property
    def end(self) -> np.ndarray:
        """D[j] = L_j(1): the end value of the interval polynomial."""
        return np.array([b(1.0) for b in self._basis])

    def interpolation(self, tau: np.ndarray) -> np.ndarray:
        """L[j, m] = L_j(tau_m) for evaluating the interval polynomial at ``tau``."""
        return np.array([b(tau) for b in self._basis])


def aligned_mesh(kinks: np.ndarray, period: float, intervals: int) -> np.ndarray:
    """Mesh boundaries on [0, period] that contain every kink, ``intervals`` intervals in all.

    The kink-to-kink segments get intervals in proportion to their length (at least one each).
    """
    cuts = np.unique(np.concatenate([[0.0, period], np.mod(kinks, period)]))
    cuts = cuts[np.concatenate([[True], np.diff(cuts) > 1e-9 * period])]
    if period - cuts[-1] > 1e-9 * period:
        cuts = np.append(cuts, period)
    cuts[-1] = period
    lengths = np.diff(cuts)
    if intervals < lengths.size:
        raise ValueError(f"{intervals} intervals cannot resolve {lengths.size} kink-to-kink segments")
    share = lengths / period * intervals
    counts = np.maximum(1, np.floor(share).astype(int))
    while counts.sum() < intervals:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > intervals:
        candidates = np.where(counts > 1)[0]
        counts[candidates[np.argmin((share - counts)[candidates])]] -= 1
    mesh = [cuts[0]]
    for a, b, n in zip(cuts[:-1], cuts[1:], counts):
        mesh.extend(a + (b - a) * np.arange(1, n + 1) / n)
    mesh = np.asarray(mesh)
    mesh[-1] = period
    return mesh


@dataclass(frozen=True)
class PeriodicCollocation:
    """Periodic collocation of ``dy/ds = f(s, y, p)`` with quadrature ``dq/ds = g(s, y, p)``.

    The unknown vector is ``w = [Y_00, Y_01..Y_0d, Y_10, ...]`` (``K (d + 1) ny`` entries) and
    the residual ``[collocation; continuity]`` has as many entries; the last continuity
    condition closes the orbit (``Y_K0 = Y_00``).
    """

    ode: ca.Function  # (s, y, p) -> (dy/ds, dq/ds)
    mesh: np.ndarray
    degree: int

    @property
    def ny(self) -> int:
        return self.ode.size1_in(1)

    @property
    def intervals(self) -> int:
        return self.mesh.size - 1

    @property
    def n_unknowns(self) -> int:
        return self.intervals * (self.degree + 1) * self.ny

    @cached_property
    def scheme(self) -> GaussLegendre:
        return GaussLegendre(self.degree)

    @cached_property
    def nodes(self) -> np.ndarray:
        """Independent variable at every unknown, shape (K, d + 1)."""
        h = np.diff(self.mesh)
        tau = np.concatenate([[0.0], self.scheme.points])
        return self.mesh[:-1, None] + h[:, None] * tau[None, :]

    def interval_function(self) -> ca.Function:
        """(Y0, Yc, s0, h, p) -> (collocation residual ny x d, end value ny, quadrature)."""
        ny, d = self.ny, self.degree
        y0 = ca.SX.sym("y0", ny)
        yc = ca.SX.sym("yc", ny, d)
        s0 = ca.SX.sym("s0")
        h = ca.SX.sym("h")
        p = ca.SX.sym("p", self.ode.size1_in(2))
        ys = ca.horzcat(y0, yc)
        c, dend, tau, weights = self.scheme.derivative, self.scheme.end, self.scheme.points, self.scheme.weights
        residual, quad = [], 0
        for r in range(d):
            slope = ca.mtimes(ys, ca.DM(c[:, r])) / h
            f, g = self.ode(s0 + h * tau[r], yc[:, r], p)
            residual.append(slope - f)
            quad += weights[r] * h * g
        end = ca.mtimes(ys, ca.DM(dend))
        return ca.Function("interval", [y0, yc, s0, h, p], [ca.horzcat(*residual), end, quad],
                           ["y0", "yc", "s0", "h", "p"], ["residual", "end", "quad"])

    def residual(self, w, p, scale):
        """(residual vector, quadrature over the period) as SX/MX in ``w`` (scaled by ``scale``)."""
        ny, d, k_n = self.ny, self.degree, self.intervals
        fn = self.interval_function()
        blocks = ca.reshape(w, ny * (d + 1), k_n)
        collocation, continuity = [], []
        quad = 0
        h = np.diff(self.mesh)
        for k in range(k_n):
            block = ca.reshape(blocks[:, k], ny, d + 1) * ca.repmat(scale, 1, d + 1)
            res, end, q = fn(block[:, 0], block[:, 1:], self.mesh[k], h[k], p)
            collocation.append(ca.vec(res / ca.repmat(scale, 1, d)) * h[k])
            nxt = ca.reshape(blocks[:, (k + 1) % k_n], ny, d + 1)[:, 0] * scale
            continuity.append((nxt - end) / scale)
            quad += q
        return ca.vertcat(*collocation, *continuity), quad

    def unknowns_from(self, values: np.ndarray) -> np.ndarray:
        """Pack node values of shape (K, d + 1, ny) into the unknown vector ``w`` (unscaled)."""
        return np.asarray(values, dtype=float).reshape(-1)

    def node_values(self, w: np.ndarray) -> np.ndarray:
        """Unpack ``w`` into node values of shape (K, d + 1, ny)."""
        return np.asarray(w, dtype=float).reshape(self.intervals, self.degree + 1, self.ny)

    def evaluate(self, w: np.ndarray, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
        """The collocation polynomials on ``per_interval`` points per interval (plus the end).

        Returns ``(s, y)`` with ``s`` of shape (m,) and ``y`` of shape (m, ny).
        """
        values = self.node_values(w)
        tau = np.arange(per_interval) / per_interval
        basis = self.scheme.interpolation(tau)  # (d + 1, m)
        h = np.diff(self.mesh)
        s = (self.mesh[:-1, None] + h[:, None] * tau[None, :]).ravel()
        y = np.einsum("kjn,jm->kmn", values, basis).reshape(-1, self.ny)
        return np.append(s, self.mesh[-1]), np.vstack([y, values[0, 0]])


def periodic_eigen_monodromy(blocks: list[np.ndarray]) -> np.ndarray:
    """Monodromy matrix from the per-interval transition matrices (in mesh order)."""
    m = np.eye(blocks[0].shape[0])
    for b in blocks:
        m = b @ m
    return m


def transition_blocks_function(colloc: PeriodicCollocation) -> ca.Function:
    """(Y0, Yc, s0, h, p) -> dY_end/dY0 with the collocation values eliminated (condensation)."""
    fn = colloc.interval_function()
    ny, d = colloc.ny, colloc.degree
    y0 = ca.SX.sym("y0", ny)
    yc = ca.SX.sym("yc", ny, d)
    s0, h = ca.SX.sym("s0"), ca.SX.sym("h")
    p = ca.SX.sym("p", fn.size1_in(4))
    res, end, _ = fn(y0, yc, s0, h, p)
    res, ycv = ca.vec(res), ca.vec(yc)
    g_c = ca.jacobian(res, ycv)
    g_0 = ca.jacobian(res, y0)
    e_c = ca.jacobian(end, ycv)
    e_0 = ca.jacobian(end, y0)
    phi = e_0 - ca.mtimes(e_c, ca.solve(g_c, g_0))
    return ca.Function("transition", [y0, yc, s0, h, p], [phi])


def default_intervals(segments: int) -> int:
    """Default number of intervals: 64 per cycle, at least 8 per kink-to-kink segment."""
    return max(64, 8 * segments)
