"""Orthogonal collocation at Gauss–Legendre points on a mesh aligned with the torque kinks.

The transcription of ``dy/ds = f(s, y, p)`` on a periodic mesh of ``K`` intervals: per interval
the start value ``Y_k0`` and the values ``Y_k1..Y_kd`` at the ``d`` Gauss points are unknowns.
Gauss collocation has order ``2d`` at the mesh points when the right-hand side is smooth inside
each interval, so the mesh (see :mod:`.mesh`) puts a boundary on every kink of ``M_D``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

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

    def interpolation(self, tau: np.ndarray, derivative: int = 0) -> np.ndarray:
        """L[j, m] = L_j(tau_m) (or its ``derivative``-th tau-derivative) at the points ``tau``."""
        return np.array([b(tau) for b in self._derivative_basis(derivative)])

    @lru_cache(maxsize=4)
    def _derivative_basis(self, derivative: int) -> tuple:
        return tuple(b.deriv(derivative) if derivative else b for b in self._basis)

    @cached_property
    def monomial(self) -> np.ndarray:
        """M[j, :] = coefficients of L_j in tau, highest power first: ``Y(tau) = polyval(Y_nodes @ M, tau)``."""
        return np.array([np.pad(b.coeffs, (self.degree + 1 - b.coeffs.size, 0)) for b in self._basis])


@dataclass(frozen=True)
class PeriodicCollocation:
    """Periodic collocation of ``dy/ds = f(s, y, p)`` with quadrature ``dq/ds = g(s, y, p)``.

    ``y = offset + scale * w``; the ODE gets ``offset`` and ``scale * w`` separately.

    The unknown vector is ``w = [Y_00, Y_01..Y_0d, Y_10, ...]`` (``K (d + 1) ny`` entries) and
    the residual ``[collocation; continuity]`` has as many entries; the last continuity
    condition closes the orbit (``Y_K0 = Y_00``).
    """

    ode: ca.Function  # (s, y_ref, y_dev, p) -> (dy/ds, dq/ds) at y = y_ref + y_dev
    intervals: int
    degree: int

    @property
    def ny(self) -> int:
        return self.ode.size1_in(1)

    @property
    def n_unknowns(self) -> int:
        return self.intervals * (self.degree + 1) * self.ny

    period: float = 4 * np.pi

    @property
    def nominal_width(self) -> float:
        """Typical interval width, the scale of the collocation residuals."""
        return self.period / self.intervals

    @cached_property
    def scheme(self) -> GaussLegendre:
        return GaussLegendre(self.degree)

    def nodes(self, mesh: np.ndarray) -> np.ndarray:
        """Independent variable at every unknown, shape (K, d + 1)."""
        h = np.diff(mesh)
        tau = np.concatenate([[0.0], self.scheme.points])
        return mesh[:-1, None] + h[:, None] * tau[None, :]

    def interval_function(self, jacobians: bool = True) -> ca.Function:
        """One interval in scaled unknowns: (yb, s0, h, p, scale, offset) -> (res, end, quad, J_res, J_end).

        ``Y_j = offset + scale * yb_j`` for ``yb`` = [yb_0; ..; yb_d] (``ny (d + 1)``), so that the
        derivative ``sum_j C_jr Y_j`` is formed from the small deviations only (no cancellation
        of the large mean speed). ``res`` = h (Y'(tau_r) - f) / (scale h_nom) at the Gauss points, with the nominal
        width ``h_nom`` (not h: intervals squeezed between two kinks keep their precision);
        ``end`` = (Y(1) - offset) / scale; ``J_res``, ``J_end`` their Jacobians in ``yb``.
        """
        ny, d = self.ny, self.degree
        yb = ca.SX.sym("yb", ny * (d + 1))
        s0, h = ca.SX.sym("s0"), ca.SX.sym("h")
        p = ca.SX.sym("p", self.ode.size1_in(3))
        scale = ca.SX.sym("scale", ny)
        offset = ca.SX.sym("offset", ny)
        dev = ca.reshape(yb, ny, d + 1)
        c, dend, tau, weights = self.scheme.derivative, self.scheme.end, self.scheme.points, self.scheme.weights
        residual, quad = [], 0
        for r in range(d):
            f, g = self.ode(s0 + h * tau[r], offset, scale * dev[:, r + 1], p)
            residual.append((ca.mtimes(dev, ca.DM(c[:, r])) - h * f / scale) / self.nominal_width)
            quad += weights[r] * h * g
        res = ca.vertcat(*residual)
        end = ca.mtimes(dev, ca.DM(dend))
        names_in = ["yb", "s0", "h", "p", "scale", "offset"]
        if not jacobians:
            return ca.Function("interval", [yb, s0, h, p, scale, offset], [res, end, quad], names_in, ["res", "end", "quad"])
        return ca.Function(
            "interval_jacobian", [yb, s0, h, p, scale, offset],
            [res, end, quad, ca.jacobian(res, yb), ca.jacobian(end, yb)], names_in, ["res", "end", "quad", "J_res", "J_end"],
        )

    def bordered_jacobian(self, n_p: int) -> ca.Function:
        """(w, p_nlp, e) -> (G, [dG/dw, (dG/dp) e]): the residual and its Jacobian bordered by
        the derivative along a parameter direction ``e`` (continuation), from one mapped call."""
        ny, d, k_n = self.ny, self.degree, self.intervals
        one = self.interval_function()
        yb, s0, h, p, scale, offset = (ca.SX.sym(n, one.size1_in(i)) for i, n in enumerate(one.name_in()))
        e = ca.SX.sym("e", n_p)
        res, end, _, j_res, j_end = one(yb, s0, h, p, scale, offset)
        bordered = ca.Function("interval_bordered", [yb, s0, h, p, scale, offset, e],
                               [res, end, j_res, j_end, ca.jtimes(res, p, e)])
        w = ca.MX.sym("w", self.n_unknowns)
        p_nlp = ca.MX.sym("p_nlp", n_p + 2 * ny + k_n + 1)
        direction = ca.MX.sym("e", n_p)
        mesh = p_nlp[n_p + 2 * ny:]
        blocks = ca.reshape(w, ny * (d + 1), k_n)
        res, end, j_res, j_end, d_res = bordered.map(k_n)(
            blocks, mesh[:-1].T, (mesh[1:] - mesh[:-1]).T, p_nlp[:n_p], p_nlp[n_p:n_p + ny],
            p_nlp[n_p + ny:n_p + 2 * ny], direction)
        starts = ca.horzcat(blocks[:ny, 1:], blocks[:ny, :1])
        g = ca.vertcat(ca.vec(res), ca.vec(starts - end))
        jac = ca.horzcat(self.assemble_jacobian(j_res, j_end), ca.vertcat(ca.vec(d_res), ca.MX(k_n * ny, 1)))
        return ca.Function("bordered_jacobian", [w, p_nlp, direction], [g, jac], ["w", "p", "e"], ["g", "jac"])

    def parameter_jacobian(self, n_p: int) -> ca.Function:
        """(w, p_nlp) -> dG/dp (``n_unknowns`` x ``n_p``): the residual's Jacobian in the model
        parameters, from the mapped interval function (the continuity rows are zero)."""
        ny, d, k_n = self.ny, self.degree, self.intervals
        one = self.interval_function(jacobians=False)
        yb, s0, h, p, scale, offset = (ca.SX.sym(n, one.size1_in(i)) for i, n in enumerate(one.name_in()))
        res = one(yb, s0, h, p, scale, offset)[0]
        jp = ca.Function("interval_parameter_jacobian", [yb, s0, h, p, scale, offset], [ca.jacobian(res, p)])
        w = ca.MX.sym("w", self.n_unknowns)
        p_nlp = ca.MX.sym("p_nlp", n_p + 2 * ny + k_n + 1)
        mesh = p_nlp[n_p + 2 * ny:]
        blocks = ca.reshape(w, ny * (d + 1), k_n)
        out = jp.map(k_n)(blocks, mesh[:-1].T, (mesh[1:] - mesh[:-1]).T, p_nlp[:n_p],
                          p_nlp[n_p:n_p + ny], p_nlp[n_p + ny:n_p + 2 * ny])
        jac = ca.vertcat(*ca.horzsplit(out, n_p), ca.MX(k_n * ny, n_p))
        return ca.Function("parameter_jacobian", [w, p_nlp], [jac], ["w", "p"], ["jac_p"])

    @cached_property
    def _jacobian_pattern(self) -> tuple[ca.Sparsity, list[int], int]:
        """Sparsity of the residual's Jacobian in ``w``, the permutation that takes the entries
        ``[vec(J_res); vec(J_end); shift ones]`` of the mapped blocks to its nonzeros, and the
        number of shift ones. One nonzero-gather instead of splitting and re-joining 2K blocks
        (which the MX virtual machine does slowly)."""
        ny, d, k_n = self.ny, self.degree, self.intervals
        width, n_res = ny * (d + 1), ny * d
        k, j, i = np.meshgrid(np.arange(k_n), np.arange(width), np.arange(n_res), indexing="ij")
        rows_res, cols_res = (k * n_res + i), (k * width + j)  # vec order of J_res: (k width + j) n_res + i
        order_res = ((k * width + j) * n_res + i).ravel()
        k, j, i = np.meshgrid(np.arange(k_n), np.arange(width), np.arange(ny), indexing="ij")
        rows_end, cols_end = (k_n * n_res + k * ny + i), (k * width + j)
        order_end = ((k * width + j) * ny + i).ravel()
        k, i = np.meshgrid(np.arange(k_n), np.arange(ny), indexing="ij")
        rows_shift, cols_shift = (k_n * n_res + k * ny + i).ravel(), (((k + 1) % k_n) * width + i).ravel()
        rows = np.concatenate([np.empty(order_res.size, int), np.empty(order_end.size, int), rows_shift])
        cols = np.concatenate([np.empty(order_res.size, int), np.empty(order_end.size, int), cols_shift])
        rows[order_res], cols[order_res] = rows_res.ravel(), cols_res.ravel()
        rows[order_res.size + order_end], cols[order_res.size + order_end] = rows_end.ravel(), cols_end.ravel()
        perm = np.lexsort((rows, cols))
        n = self.n_unknowns
        colind = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])
        pattern = ca.Sparsity(n, n, colind.tolist(), rows[perm].tolist())
        return pattern, perm.tolist(), rows_shift.size

    def assemble_jacobian(self, j_res, j_end):
        """The residual's Jacobian in ``w`` from the mapped blocks (MX, ``n_unknowns`` square)."""
        pattern, perm, n_shift = self._jacobian_pattern
        entries = ca.vertcat(ca.vec(j_res), -ca.vec(j_end), ca.DM.ones(n_shift))
        return ca.MX(pattern, entries[perm])

    def nlp_functions(self, n_p: int) -> dict[str, ca.Function]:
        """Residual, its Jacobian and the period quadrature in the scaled unknowns ``w``.

        Inputs ``(w, p_nlp)`` with ``p_nlp = [p (n_p); scale (ny); offset (ny); mesh (K + 1)]``
        and node values ``offset + scale * w``; the mesh is a parameter, so it can follow the
        kinks of the torque without a rebuild. The residual is
        ``[collocation of every interval; continuity Y_{k+1,0} - Y_k(1)]`` (periodic wrap).
        Built from one mapped interval function, so building is cheap and the Jacobian exact.
        """
        ny, d, k_n = self.ny, self.degree, self.intervals
        w = ca.MX.sym("w", self.n_unknowns)
        p_nlp = ca.MX.sym("p_nlp", n_p + 2 * ny + k_n + 1)
        p, scale, offset = p_nlp[:n_p], p_nlp[n_p:n_p + ny], p_nlp[n_p + ny:n_p + 2 * ny]
        mesh = p_nlp[n_p + 2 * ny:]
        blocks = ca.reshape(w, ny * (d + 1), k_n)
        h = mesh[1:] - mesh[:-1]
        args = (blocks, mesh[:-1].T, h.T, p, scale, offset)
        starts = ca.horzcat(blocks[:ny, 1:], blocks[:ny, :1])
        res, end, quad = self.interval_function(jacobians=False).map(k_n)(*args)
        g = ca.vertcat(ca.vec(res), ca.vec(starts - end))
        # the Jacobian's map gives the residual too: jac_g evaluates one map, not two
        res_j, end_j, _, j_res, j_end = self.interval_function().map(k_n)(*args)
        g_j = ca.vertcat(ca.vec(res_j), ca.vec(starts - end_j))
        jac = self.assemble_jacobian(j_res, j_end)
        period = ca.sum2(quad)
        names = ["w", "p"]
        return {
            "g": ca.Function("g", [w, p_nlp], [g], names, ["g"]),
            "jac_g": ca.Function("jac_g", [w, p_nlp], [g_j, jac], ["x", "p"], ["g", "jac_g_x"]),
            "period": ca.Function("period", [w, p_nlp], [period], names, ["period"]),
            "blocks": ca.Function("blocks", [w, p_nlp], [j_res, j_end], names, ["J_res", "J_end"]),
        }

    def monodromy_multipliers(self, j_res: np.ndarray, j_end: np.ndarray) -> np.ndarray:
        """Multipliers of the cycle map, largest modulus first, by condensation.

        Per interval the collocation values are eliminated from the linearized equations,
        ``dY_end = (E_0 - E_c G_c^-1 G_0) dY_0``, and the transition matrices multiplied.
        """
        ny, d, k_n = self.ny, self.degree, self.intervals
        width = ny * (d + 1)
        g = np.asarray(j_res).reshape(ny * d, k_n, width).transpose(1, 0, 2)  # (K, ny d, width)
        e = np.asarray(j_end).reshape(ny, k_n, width).transpose(1, 0, 2)  # (K, ny, width)
        phis = e[:, :, :ny] - e[:, :, ny:] @ np.linalg.solve(g[:, :, ny:], g[:, :, :ny])  # all intervals at once
        monodromy = np.eye(ny)
        for phi in phis:
            monodromy = phi @ monodromy
        mult = np.linalg.eigvals(monodromy)
        return mult[np.argsort(-np.abs(mult))]

    def node_values(self, w: np.ndarray) -> np.ndarray:
        """Unpack ``w`` into node values of shape (K, d + 1, ny)."""
        return np.asarray(w, dtype=float).reshape(self.intervals, self.degree + 1, self.ny)

    def interpolate(self, w: np.ndarray, mesh: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The collocation polynomials at arbitrary ``s`` (taken modulo the period), shape (m, ny)."""
        values = self.node_values(w)
        period = mesh[-1] - mesh[0]
        s = mesh[0] + np.mod(np.asarray(s, dtype=float) - mesh[0], period)
        k = np.clip(np.searchsorted(mesh, s, side="right") - 1, 0, self.intervals - 1)
        tau = (s - mesh[k]) / (mesh[k + 1] - mesh[k])
        basis = self.scheme.interpolation(tau)  # (d + 1, m)
        return np.einsum("mjn,jm->mn", values[k], basis)

    def evaluate(self, w: np.ndarray, mesh: np.ndarray, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
        """The collocation polynomials on ``per_interval`` points per interval (plus the end).

        Returns ``(s, y)`` with ``s`` of shape (m,) and ``y`` of shape (m, ny).
        """
        values = self.node_values(w)
        tau = np.arange(per_interval) / per_interval
        basis = self.scheme.interpolation(tau)  # (d + 1, m)
        h = np.diff(mesh)
        s = (mesh[:-1, None] + h[:, None] * tau[None, :]).ravel()
        y = np.einsum("kjn,jm->kmn", values, basis).reshape(-1, self.ny)
        return np.append(s, mesh[-1]), np.vstack([y, values[0, 0]])
