"""Orthogonal collocation at Gauss–Legendre points on a mesh aligned with the torque kinks.

The transcription of ``dy/ds = f(s, y, p)`` on a periodic mesh of ``K`` intervals: per interval
the start value ``Y_k0`` and the values ``Y_k1..Y_kd`` at the ``d`` Gauss points are unknowns.
Gauss collocation has order ``2d`` at the mesh points when the right-hand side is smooth inside
each interval, so the mesh (see :mod:`.mesh`) puts a boundary on every kink of ``M_D``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from ..physics.cycle import CYCLE
from .condensation import Condensation, kinematic_states, multipliers
from .layout import VectorLayout

INTERVAL_INPUTS = ("yb", "s0", "h", "p", "scale", "offset")  # of every view of one interval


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
        """L[j, m] = L_j(tau_m) (or its ``derivative``-th tau-derivative) at the points ``tau``:
        Horner's rule on all d + 1 polynomials at once (the values of ``np.polyval``, bit for bit)."""
        tau = np.asarray(tau, dtype=float)
        coefficients = self._coefficients(derivative)
        values = np.zeros((coefficients.shape[0], *tau.shape))
        for column in coefficients.T:
            values = values * tau + column.reshape(-1, *(1,) * tau.ndim)
        return values

    @lru_cache(maxsize=16)
    def uniform_interpolation(self, per_interval: int) -> np.ndarray:
        """``interpolation(arange(m) / m)`` for ``m = per_interval``, computed once (read-only)."""
        basis = self.interpolation(np.arange(per_interval) / per_interval)
        basis.flags.writeable = False
        return basis

    @lru_cache(maxsize=4)
    def _coefficients(self, derivative: int) -> np.ndarray:
        """The coefficients of every ``d^n L_j / d tau^n`` (n = ``derivative``), highest power first,
        padded to d + 1 columns (read-only)."""
        polys = [b.deriv(derivative) if derivative else b for b in self._basis]
        coefficients = np.array([np.pad(b.coeffs, (self.degree + 1 - b.coeffs.size, 0)) for b in polys])
        coefficients.flags.writeable = False
        return coefficients

    @cached_property
    def monomial(self) -> np.ndarray:
        """M[j, :] = coefficients of L_j in tau, highest power first: ``Y(tau) = polyval(Y_nodes @ M, tau)``."""
        return np.array([np.pad(b.coeffs, (self.degree + 1 - b.coeffs.size, 0)) for b in self._basis])


class BufferedCall:
    """A CasADi function evaluated on NumPy buffers it owns (no conversion of the arguments to DM
    nor of the results back); returns copies of the results' nonzeros (column-major)."""

    def __init__(self, fn: ca.Function):
        self.name = fn.name()
        self.buffer, self._evaluate = fn.buffer()
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.args):
            self.buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buffer.set_res(i, memoryview(r))

    def __call__(self, *args) -> list[np.ndarray]:
        for buf, a in zip(self.args, args):
            buf[:] = a
        self._evaluate()
        if self.buffer.ret() != 0:
            raise RuntimeError(f"evaluation of {self.name} failed (return code {self.buffer.ret()})")
        return [r.copy() for r in self.res]


@dataclass(frozen=True, eq=False)
class SystemEvaluation:
    """The collocation system at one ``w`` (see :meth:`PeriodicCollocation.evaluate_system`)."""

    g: np.ndarray  # residual [collocation; continuity]
    j_res: np.ndarray  # (ny d, K ny (d + 1)): the intervals' Jacobians of the collocation residuals, side by side
    j_end: np.ndarray  # (ny, K ny (d + 1)): of the end values
    quad: np.ndarray  # (1, K): the quadrature (time) over each interval
    j_p: np.ndarray  # (ny d, K m): the collocation residuals' derivatives in the m parameters asked for

    @property
    def period(self) -> float:
        return float(np.sum(self.quad))

    def jacobian_entries(self) -> np.ndarray:
        """``[vec(J_res); -vec(J_end); shift ones]``: the entries of the residual's Jacobian in ``w``
        in the order of :meth:`PeriodicCollocation.extended_pattern`."""
        n_shift = self.j_end.shape[0] * self.quad.shape[1]  # ny K continuity rows
        return np.concatenate([self.j_res.ravel(order="F"), -self.j_end.ravel(order="F"), np.ones(n_shift)])

    def parameter_derivative(self, direction: np.ndarray) -> np.ndarray:
        """The collocation residuals' derivative along ``direction`` (weights of the m parameters)."""
        n_res, m = self.j_p.shape[0], len(direction)
        if m == 0:
            return np.zeros(n_res * self.quad.shape[1])
        return (self.j_p.reshape(n_res, -1, m) @ np.asarray(direction, dtype=float)).T.ravel()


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

    @cached_property
    def ny(self) -> int:
        return self.ode.size1_in(1)

    @cached_property
    def kinematic_states(self) -> np.ndarray:
        """The states whose rates depend on none of them (the twists of the flexible orbit), from
        the structure of the ODE's Jacobian (:func:`~.condensation.kinematic_states`)."""
        return kinematic_states(np.asarray(ca.DM(self.ode.sparsity_jac(2, 0), 1).full(), dtype=bool))

    @property
    def n_unknowns(self) -> int:
        return self.intervals * (self.degree + 1) * self.ny

    period: float = CYCLE

    @property
    def nominal_width(self) -> float:
        """Typical interval width, the scale of the collocation residuals."""
        return self.period / self.intervals

    @cached_property
    def scheme(self) -> GaussLegendre:
        return GaussLegendre(self.degree)

    def nodes(self, mesh: np.ndarray) -> np.ndarray:
        """Independent variable at every unknown, shape (K, d + 1)."""
        return node_angles(self.scheme, mesh)

    def layout(self, n_p: int) -> VectorLayout:
        """The NLP parameter vector ``[p (n_p); scale (ny); offset (ny); mesh (K + 1)]``: the model
        parameters, the scaling of the unknowns (``y = offset + scale * w``) and the mesh."""
        return _nlp_layout(n_p, self.ny, self.intervals)

    @cached_property
    def interval_expressions(self) -> tuple[tuple, ca.SX, ca.SX, ca.SX]:
        """The symbols ``(yb, s0, h, p, scale, offset)`` of one interval and its ``res``, ``end``
        and ``quad`` (see :meth:`interval_function`): every view below derives from these."""
        ny, d = self.ny, self.degree
        sizes = (ny * (d + 1), 1, 1, self.ode.size1_in(3), ny, ny)
        inputs = tuple(ca.SX.sym(name, n) for name, n in zip(INTERVAL_INPUTS, sizes))
        yb, s0, h, p, scale, offset = inputs
        dev = ca.reshape(yb, ny, d + 1)
        c, dend, tau, weights = self.scheme.derivative, self.scheme.end, self.scheme.points, self.scheme.weights
        residual, quad = [], 0
        for r in range(d):
            f, g = self.ode(s0 + h * tau[r], offset, scale * dev[:, r + 1], p)
            residual.append((ca.mtimes(dev, ca.DM(c[:, r])) - h * f / scale) / self.nominal_width)
            quad += weights[r] * h * g
        return inputs, ca.vertcat(*residual), ca.mtimes(dev, ca.DM(dend)), quad

    def interval_view(self, name: str, outputs: dict[str, ca.SX], extra: dict[str, ca.SX] | None = None) -> ca.Function:
        """A function of one interval's inputs (and ``extra`` symbols) with these outputs;
        common subexpressions merged (the d inlined ODE calls share everything that depends on
        p only: about half the instructions of the rigid interval, the same values bit for bit)."""
        extra = extra or {}
        inputs = [*self.interval_expressions[0], *extra.values()]
        return ca.Function(name, inputs, list(outputs.values()), [*INTERVAL_INPUTS, *extra], list(outputs), {"cse": True})

    @cached_property
    def _views(self) -> dict:
        return {}

    def interval_function(self, jacobians: bool = True) -> ca.Function:
        """One interval in scaled unknowns: (yb, s0, h, p, scale, offset) -> (res, end, quad, J_res, J_end).

        ``Y_j = offset + scale * yb_j`` for ``yb`` = [yb_0; ..; yb_d] (``ny (d + 1)``), so that the
        derivative ``sum_j C_jr Y_j`` is formed from the small deviations only (no cancellation
        of the large mean speed). ``res`` = h (Y'(tau_r) - f) / (scale h_nom) at the Gauss points, with the nominal
        width ``h_nom`` (not h: intervals squeezed between two kinks keep their precision);
        ``end`` = (Y(1) - offset) / scale; ``J_res``, ``J_end`` their Jacobians in ``yb``.
        Built once per collocation and flag.
        """
        key = ("interval", jacobians)
        if key not in self._views:
            (yb, *_), res, end, quad = self.interval_expressions
            outputs = {"res": res, "end": end, "quad": quad}
            if jacobians:
                outputs.update(J_res=ca.jacobian(res, yb), J_end=ca.jacobian(end, yb))
            self._views[key] = self.interval_view("interval_jacobian" if jacobians else "interval", outputs)
        return self._views[key]

    def _mapped(self, fn: ca.Function, w: ca.MX, nlp: tuple, *extra) -> list:
        """``fn`` (a view of :meth:`interval_view`) mapped over the intervals of ``w``, with the
        unpacked NLP parameters ``nlp`` (see :meth:`layout`)."""
        blocks = ca.reshape(w, self.ny * (self.degree + 1), self.intervals)
        mesh = nlp.mesh
        return fn.map(self.intervals)(blocks, mesh[:-1].T, (mesh[1:] - mesh[:-1]).T, nlp.p, nlp.scale, nlp.offset, *extra)

    def _residual(self, w: ca.MX, res: ca.MX, end: ca.MX) -> ca.MX:
        """``[collocation of every interval; continuity Y_{k+1,0} - Y_k(1)]`` (periodic wrap)."""
        blocks = ca.reshape(w, self.ny * (self.degree + 1), self.intervals)
        starts = ca.horzcat(blocks[:self.ny, 1:], blocks[:self.ny, :1])
        return ca.vertcat(ca.vec(res), ca.vec(starts - end))

    def bordered_jacobian(self, n_p: int) -> ca.Function:
        """(w, p_nlp, e) -> (G, [dG/dw, (dG/dp) e]): the residual and its Jacobian bordered by
        the derivative along a parameter direction ``e`` (continuation), from one mapped call."""
        (yb, _, _, p, *_), res, end, _ = self.interval_expressions
        e = ca.SX.sym("e", n_p)
        bordered = self.interval_view("interval_bordered", {
            "res": res, "end": end, "J_res": ca.jacobian(res, yb), "J_end": ca.jacobian(end, yb),
            "dres_e": ca.jtimes(res, p, e)}, {"e": e})
        w = ca.MX.sym("w", self.n_unknowns)
        p_nlp, nlp = self.layout(n_p).symbols()
        direction = ca.MX.sym("e", n_p)
        res, end, j_res, j_end, d_res = self._mapped(bordered, w, nlp, direction)
        jac = ca.horzcat(self.assemble_jacobian(j_res, j_end), ca.vertcat(ca.vec(d_res), ca.MX(self.intervals * self.ny, 1)))
        return ca.Function("bordered_jacobian", [w, p_nlp, direction], [self._residual(w, res, end), jac],
                           ["w", "p", "e"], ["g", "jac"])

    def parameter_jacobian(self, n_p: int) -> ca.Function:
        """(w, p_nlp) -> dG/dp (``n_unknowns`` x ``n_p``): the residual's Jacobian in the model
        parameters, from the mapped interval function (the continuity rows are zero)."""
        (_, _, _, p, *_), res, _, _ = self.interval_expressions
        jp = self.interval_view("interval_parameter_jacobian", {"J_p": ca.jacobian(res, p)})
        w = ca.MX.sym("w", self.n_unknowns)
        p_nlp, nlp = self.layout(n_p).symbols()
        out = self._mapped(jp, w, nlp)
        jac = ca.vertcat(*ca.horzsplit(out, n_p), ca.MX(self.intervals * self.ny, n_p))
        return ca.Function("parameter_jacobian", [w, p_nlp], [jac], ["w", "p"], ["jac_p"])

    def _jacobian_entries(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Rows and columns in the residual's Jacobian in ``w`` of the entries
        ``[vec(J_res); vec(J_end); shift ones]`` of the mapped blocks, and the number of shift ones."""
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
        return rows, cols, rows_shift.size

    @staticmethod
    def _pattern(n: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
        """The n x n sparsity with entries at (rows, cols) and the permutation that takes the entries
        (in that order) to its nonzeros (compressed columns)."""
        perm = np.lexsort((rows, cols))
        colind = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])
        return ca.Sparsity(n, n, colind.tolist(), rows[perm].tolist()), perm

    @cached_property
    def _jacobian_pattern(self) -> tuple[ca.Sparsity, np.ndarray, int]:
        """Sparsity of the residual's Jacobian in ``w``, the permutation that takes the entries
        ``[vec(J_res); vec(J_end); shift ones]`` of the mapped blocks to its nonzeros, and the
        number of shift ones. One nonzero-gather instead of splitting and re-joining 2K blocks
        (which the MX virtual machine does slowly)."""
        rows, cols, n_shift = self._jacobian_entries()
        pattern, perm = self._pattern(self.n_unknowns, rows, cols)
        return pattern, perm, n_shift

    def assemble_jacobian(self, j_res, j_end):
        """The residual's Jacobian in ``w`` from the mapped blocks (MX, ``n_unknowns`` square)."""
        pattern, perm, n_shift = self._jacobian_pattern
        entries = ca.vertcat(ca.vec(j_res), -ca.vec(j_end), ca.DM.ones(n_shift))
        return ca.MX(pattern, entries[perm.tolist()])

    @cached_property
    def _buffers(self) -> threading.local:
        return threading.local()  # per thread: a FunctionBuffer holds work vectors

    def mapped_evaluation(self, columns: tuple[int, ...] = ()) -> ca.Function:
        """The interval function with its Jacobians in ``yb`` and the residual's derivatives in
        the parameters ``p[columns]``, mapped over the intervals (built once per ``columns``):
        (blocks, s0, h, p, scale, offset) -> (res, end, quad, J_res, J_end, J_p)."""
        columns = tuple(int(c) for c in columns)
        key = ("evaluation", columns)
        if key not in self._views:
            (yb, _, _, p, *_), res, end, quad = self.interval_expressions
            # the derivatives in the few parameters needed, not jtimes along a symbolic direction,
            # which carries every parameter through the whole ODE (2.4x the instructions)
            j_p = ca.jacobian(res, ca.vertcat(*(p[c] for c in columns))) if columns else ca.SX(res.size1(), 0)
            outputs = {"res": res, "end": end, "quad": quad, "J_res": ca.jacobian(res, yb), "J_end": ca.jacobian(end, yb),
                       "J_p": j_p}
            fn = self.interval_view("interval_evaluation", {k: ca.densify(v) for k, v in outputs.items()})  # NumPy reads them as dense
            # p, scale and offset are the same for every interval (not repeated K times)
            self._views[key] = fn.map("interval_evaluations", "serial", self.intervals, [3, 4, 5], [])
        return self._views[key]

    def mapped_fold_gradient(self, columns: tuple[int, ...]) -> ca.Function:
        """The derivatives of ``H_k = psi_k^T (dres_k/dyb) v_k`` of every interval, in its
        unknowns ``yb`` and in the parameters ``p[columns]`` (the latter summed over the
        intervals), by AD: the second derivatives of the collocation residuals contracted with a
        right vector ``v`` (blocks as ``w``) and a left one ``psi`` (the collocation rows), which
        the fold test function of :mod:`.fold_system` needs. Built once per ``columns``:
        (blocks, s0, h, p, scale, offset, v, psi) -> (H_yb (ny (d + 1), K), H_p (len(columns)))."""
        columns = tuple(int(c) for c in columns)
        key = ("fold_gradient", columns)
        if key not in self._views:
            (yb, _, _, p, *_), res, _, _ = self.interval_expressions
            v, psi = ca.SX.sym("v", yb.size1()), ca.SX.sym("psi", res.size1())
            h = ca.dot(psi, ca.jtimes(res, yb, v))  # the end values are linear in yb: no second derivative
            fn = self.interval_view("interval_fold_gradient", {
                "H_yb": ca.densify(ca.gradient(h, yb)),
                "H_p": ca.densify(ca.jacobian(h, ca.vertcat(*(p[c] for c in columns))).T)}, {"v": v, "psi": psi})
            self._views[key] = fn.map("interval_fold_gradients", "serial", self.intervals, [3, 4, 5], [1])
        return self._views[key]

    def extended_pattern(self, n: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
        """Sparsity (n x n, ``n >= n_unknowns``) of the residual's Jacobian in ``w`` with further
        entries at (``rows``, ``cols``), and the permutation that takes
        ``[SystemEvaluation.jacobian_entries(); further entries]`` to its nonzeros."""
        j_rows, j_cols, _ = self._jacobian_entries()
        return self._pattern(n, np.concatenate([j_rows, np.asarray(rows, dtype=int)]),
                             np.concatenate([j_cols, np.asarray(cols, dtype=int)]))

    def _buffered(self, key, build) -> BufferedCall:
        """This thread's buffered call of the mapped function ``build()`` (made once per ``key``)."""
        if not hasattr(self._buffers, "calls"):
            self._buffers.calls = {}
        calls = self._buffers.calls
        if key not in calls:
            calls[key] = BufferedCall(build())
        return calls[key]

    def continuity(self, w: np.ndarray, end: np.ndarray) -> np.ndarray:
        """The continuity residuals ``Y_{k+1,0} - Y_k(1)`` (periodic wrap) from the end values."""
        starts = np.roll(np.asarray(w, dtype=float).reshape(self.intervals, -1)[:, :self.ny], -1, axis=0).ravel()
        return starts - end

    def evaluate_system(self, w: np.ndarray, p: np.ndarray, scale: np.ndarray, offset: np.ndarray,
                        mesh: np.ndarray, columns: tuple[int, ...] = ()) -> "SystemEvaluation":
        """The residual, the per-interval Jacobians, the quadrature and the residual's derivatives
        in ``p[columns]`` at ``w`` (NumPy), from one call of the mapped interval function."""
        columns = tuple(int(c) for c in columns)
        call = self._buffered(columns, lambda: self.mapped_evaluation(columns))
        mesh = np.asarray(mesh, dtype=float)
        # the blocks input (ny (d + 1), K) has the nonzeros of w, in order
        res, end, quad, j_res, j_end, j_p = call(w, mesh[:-1], np.diff(mesh), p, scale, offset)
        ny, n_res, k_n = self.ny, self.ny * self.degree, self.intervals
        # outputs come as column-major nonzeros: the transposes below are views of (K .., n_res) arrays
        return SystemEvaluation(g=np.concatenate([res, self.continuity(w, end)]), j_res=j_res.reshape(-1, n_res).T,
                                j_end=j_end.reshape(-1, ny).T, quad=quad.reshape(1, k_n),
                                j_p=j_p.reshape(-1, n_res).T)

    def evaluate_residual(self, w: np.ndarray, p: np.ndarray, scale: np.ndarray, offset: np.ndarray,
                          mesh: np.ndarray) -> np.ndarray:
        """The residual alone at ``w`` (NumPy; the chord steps of Newton's method): the mapped
        interval function without its derivatives, a third of the instructions (flexible)."""
        def build():
            _, res, end, _ = self.interval_expressions
            fn = self.interval_view("interval_residual", {"res": res, "end": end})
            return fn.map("interval_residuals", "serial", self.intervals, [3, 4, 5], [])

        mesh = np.asarray(mesh, dtype=float)
        res, end = self._buffered("residual", build)(w, mesh[:-1], np.diff(mesh), p, scale, offset)
        return np.concatenate([res, self.continuity(w, end)])

    def solve_jacobian(self, system: "SystemEvaluation", rhs: np.ndarray) -> np.ndarray:
        """``J^-1 rhs`` for the residual's Jacobian ``J`` in ``w`` at the evaluation ``system``: a
        sparse LU (CSparse) of its entries, on NumPy buffers (one factorization per call)."""
        pattern, perm, _ = self._jacobian_pattern

        def build():
            nonzeros, b = ca.MX.sym("nonzeros", pattern.nnz()), ca.MX.sym("rhs", self.n_unknowns)
            return ca.Function("jacobian_solve", [nonzeros, b], [ca.solve(ca.MX(pattern, nonzeros), b, "csparse")])

        return self._buffered("jacobian_solve", build)(system.jacobian_entries()[perm], rhs)[0]

    def nlp_functions(self, n_p: int) -> dict[str, ca.Function]:
        """Residual, its Jacobian and the period quadrature in the scaled unknowns ``w``.

        Inputs ``(w, p_nlp)`` with ``p_nlp`` as :meth:`layout` packs it and node values
        ``offset + scale * w``; the mesh is a parameter, so it can follow the kinks of the
        torque without a rebuild. The residual is as :meth:`_residual`. Built from the mapped
        interval function, so building is cheap and the Jacobian exact.
        """
        w = ca.MX.sym("w", self.n_unknowns)
        p_nlp, nlp = self.layout(n_p).symbols()
        res, end, quad = self._mapped(self.interval_function(jacobians=False), w, nlp)
        # the Jacobian's map gives the residual too: jac_g evaluates one map, not two
        res_j, end_j, _, j_res, j_end = self._mapped(self.interval_function(), w, nlp)
        names = ["w", "p"]
        return {
            "g": ca.Function("g", [w, p_nlp], [self._residual(w, res, end)], names, ["g"]),
            "jac_g": ca.Function("jac_g", [w, p_nlp], [self._residual(w, res_j, end_j), self.assemble_jacobian(j_res, j_end)],
                                 ["x", "p"], ["g", "jac_g_x"]),
            "period": ca.Function("period", [w, p_nlp], [ca.sum2(quad)], names, ["period"]),
        }

    def monodromy_multipliers(self, j_res: np.ndarray, j_end: np.ndarray) -> np.ndarray:
        """Multipliers of the cycle map, largest modulus first: the eigenvalues of the product of
        the intervals' transfer matrices of the condensed Jacobian (:mod:`.condensation`)."""
        return multipliers(Condensation(j_res, j_end, self.ny, kinematic=self.kinematic_states).transfer)

    def node_values(self, w: np.ndarray) -> np.ndarray:
        """Unpack ``w`` into node values of shape (K, d + 1, ny)."""
        return np.asarray(w, dtype=float).reshape(self.intervals, self.degree + 1, self.ny)

    def interpolate(self, w: np.ndarray, mesh: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The collocation polynomials at arbitrary ``s`` (taken modulo the period), shape (m, ny)."""
        return interpolate_nodes(self.scheme, self.node_values(w), mesh, s)

    def evaluate(self, w: np.ndarray, mesh: np.ndarray, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
        """The collocation polynomials on ``per_interval`` points per interval (plus the end).

        Returns ``(s, y)`` with ``s`` of shape (m,) and ``y`` of shape (m, ny).
        """
        return sample_nodes(self.scheme, self.node_values(w), mesh, per_interval)


@lru_cache(maxsize=64)
def _nlp_layout(n_p: int, ny: int, intervals: int) -> VectorLayout:
    return VectorLayout("nlp_parameters", (("p", n_p), ("scale", ny), ("offset", ny), ("mesh", intervals + 1)))


def node_angles(scheme: GaussLegendre, mesh: np.ndarray) -> np.ndarray:
    """The angle of every node, (K, d + 1) [rad]."""
    mesh = np.asarray(mesh, dtype=float)
    tau = np.concatenate([[0.0], scheme.points])
    return mesh[:-1, None] + np.diff(mesh)[:, None] * tau[None, :]


def interpolate_nodes(scheme: GaussLegendre, values: np.ndarray, mesh: np.ndarray, s: np.ndarray,
                      derivative: int = 0, states: np.ndarray | None = None) -> np.ndarray:
    """Polynomials through node values ``values`` (K, d + 1, ny) on ``mesh`` at angles ``s``
    (taken modulo the period onto the mesh window), shape (m, ny); ``derivative``: their
    derivative of that order in the angle; ``states`` (m,): only state ``states[i]`` at ``s[i]``,
    shape (m,)."""
    mesh = np.asarray(mesh, dtype=float)
    period = mesh[-1] - mesh[0]
    s = mesh[0] + np.mod(np.asarray(s, dtype=float) - mesh[0], period)
    k = np.clip(np.searchsorted(mesh, s, side="right") - 1, 0, mesh.size - 2)
    h = mesh[k + 1] - mesh[k]
    basis = scheme.interpolation((s - mesh[k]) / h, derivative) / h**derivative  # (d + 1, m)
    if states is not None:
        return np.einsum("mj,jm->m", values[k, :, np.asarray(states, dtype=int)], basis)
    return np.einsum("mjn,jm->mn", values[k], basis)


def sample_nodes(scheme: GaussLegendre, values: np.ndarray, mesh: np.ndarray, per_interval: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The polynomials through ``values`` (K, d + 1, ny) at ``per_interval`` uniform points per
    interval and the end: ``(s (m,), y (m, ny))``."""
    mesh = np.asarray(mesh, dtype=float)
    tau = np.arange(per_interval) / per_interval
    basis = scheme.uniform_interpolation(per_interval)  # (d + 1, m)
    s = (mesh[:-1, None] + np.diff(mesh)[:, None] * tau[None, :]).ravel()
    y = np.einsum("kjn,jm->kmn", values, basis).reshape(-1, values.shape[-1])
    return np.append(s, mesh[-1]), np.vstack([y, values[0, 0]])
