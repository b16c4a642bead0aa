"""The minimally augmented fold system: the steady collocation in two parameters plus the fold
test function and the arclength condition (docs/continuation.md, "Fold curves").

Unknowns ``z = [w; u1; u2]`` with ``p = p_base + e1 u1 + e2 u2``. Equations:

- ``G(w, p) = 0``: the steady collocation residual;
- ``g(w, p) = 0``: the last component of the solution of the bordered system
  ``[G_w b; c^T 0] [v; g] = [0; 1]`` (``b``, ``c`` approximate left and right null vectors of
  ``G_w``, updated at every point); ``g = 0`` exactly where ``G_w`` is singular, i.e. where a
  Floquet multiplier is +1. The borders are sparse: ``c`` on the start values ``Y_00`` (a
  periodic solution of the variational equation is fixed by its initial value), ``b`` on the
  closing continuity rows ``Y_K0 = Y_00``; dense ones would fill the LU (its ordering sees a
  dense row as coupling every unknown);
- the pseudo-arclength condition in (tracked states of w, u1, u2), the states' mean square
  weighted by ``Frame.state_weight``.

The period-doubling (flip) system is the same with ``G_w`` in the bordered system replaced by
the Jacobian of the variational equation's anti-periodic problem ``x(4 pi) = -x(0)``: the
closing continuity rows read ``Y_K0 = -Y_00``. It is singular exactly where a multiplier is
-1. The closing rows are constant in ``w``, so ``g_z`` comes from the same AD call.

Its derivatives ``g_z = -psi^T (G_w v)_z`` with ``psi`` from the transposed bordered system come
from one mapped AD call of the interval residual's second derivative
(:meth:`.PeriodicCollocation.mapped_fold_gradient`); the continuity rows are linear in ``w``.
Newton's method solves the system on one mesh in NumPy, with CSparse LUs.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .branch_system import tracked
from .collocation import BufferedCall, SystemEvaluation
from .periodic import SteadySolver

NEWTON_MAX_ITER = 10


@dataclass
class Frame:
    """What the fold system at one step is parameterized by: the two parameter directions, the
    scaling, the mesh, the borders ``b`` (on ``FoldSystem.b_rows``), ``c`` (on
    ``FoldSystem.c_cols``) and the arclength hyperplane through
    ``(w_pred, u_pred)`` normal to ``(t_w, t_u)`` (``u`` and ``t_u`` of length 2)."""

    p_base: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    scale: np.ndarray
    offset: np.ndarray
    mesh: np.ndarray
    b: np.ndarray
    c: np.ndarray
    w_pred: np.ndarray
    u_pred: np.ndarray
    t_w: np.ndarray
    t_u: np.ndarray
    state_weight: float = 1.0  # of the tracked states' mean square in the arclength metric

    def parameters(self, u: np.ndarray) -> np.ndarray:
        return self.p_base + self.e1 * u[0] + self.e2 * u[1]


@dataclass
class FoldEvaluation:
    """The fold system at one z: residual [G; g; arclength], the collocation system, the bordered
    solutions ``v`` (right, c^T v = 1) and, when the Jacobian is asked for, ``psi`` (left,
    b^T psi = 1), the Jacobian's nonzeros, the gradient of g and the quadratic coefficient
    psi^T G_ww[v, v] / (|psi| |v|^2)."""

    residual: np.ndarray
    system: SystemEvaluation
    v: np.ndarray
    psi: np.ndarray | None
    jacobian: np.ndarray | None = None
    g_z: np.ndarray | None = None  # [g_w; g_u1; g_u2]
    quadratic: float = math.nan


@dataclass(frozen=True, eq=False)
class FoldSystem:
    """The fold system of one steady solver and two parameter indices (built once, kept on it);
    with ``flip`` the period-doubling system."""

    steady: SteadySolver
    columns: tuple[int, int]
    flip: bool
    track: np.ndarray
    bordered: ca.Function  # nonzeros of [G_w b; c^T 0] -> its^-1 e_n
    bordered_both: ca.Function  # the same -> (its^-1 e_n, its^-T e_n)
    newton: ca.Function  # (nonzeros of the Jacobian, rhs) -> Jacobian^-1 rhs
    m_perm: np.ndarray
    j_perm: np.ndarray
    b_rows: np.ndarray  # rows of G_w that the border b has entries in (the closing continuity rows)
    c_cols: np.ndarray  # unknowns that the border c has entries at (the start values Y_00)
    _local: threading.local = field(default_factory=threading.local)

    def _call(self, name: str, fn: ca.Function, *args) -> list[np.ndarray]:
        calls = self._local.__dict__.setdefault("calls", {})
        if name not in calls:
            calls[name] = BufferedCall(fn)
        return calls[name](*args)

    def evaluate(self, z: np.ndarray, frame: Frame, with_jacobian: bool = True) -> FoldEvaluation:
        """The fold system at z; with ``with_jacobian`` also psi, the gradient of g and the
        Jacobian's nonzeros (on the pattern of [G_w G_u; g_z; arclength row] built here)."""
        colloc = self.steady.colloc
        n = colloc.n_unknowns
        w, u = z[:n], z[n:]
        p = frame.parameters(u)
        system = colloc.evaluate_system(w, p, frame.scale, frame.offset, frame.mesh, self.columns)
        entries = system.jacobian_entries()
        if not np.all(np.isfinite(entries)):  # e.g. a predictor past zero speed: no LU of NaNs
            return FoldEvaluation(np.full(n + 2, math.nan), system, np.full(n, math.nan), None)
        bordered = entries
        if self.flip:  # the closing rows' ones at Y_00 (the last ny entries): Y_K0 = -Y_00
            bordered = entries.copy()
            bordered[-colloc.ny:] = -1.0
        m_nonzeros = np.concatenate([bordered, frame.b, frame.c, [0.0]])[self.m_perm]
        if with_jacobian:  # psi only for the derivatives
            vg, psih = self._call("bordered_both", self.bordered_both, m_nonzeros)
            psi = psih[:n]
        else:
            vg, psi = self._call("bordered", self.bordered, m_nonzeros)[0], None
        v, g = vg[:n], float(vg[n])
        track = self.track
        weight = frame.state_weight / track.size
        arc = weight * float(frame.t_w[track] @ (w[track] - frame.w_pred[track])) + float(frame.t_u @ (u - frame.u_pred))
        evaluation = FoldEvaluation(np.concatenate([system.g, [g, arc]]), system, v, psi)
        if with_jacobian:
            lam = np.array([frame.e1[self.columns[0]], frame.e2[self.columns[1]]])
            mesh = np.asarray(frame.mesh, dtype=float)
            n_col = colloc.intervals * colloc.degree * colloc.ny
            h_yb, h_p = self._call("gradient", colloc.mapped_fold_gradient(self.columns), w, mesh[:-1], np.diff(mesh), p,
                                   frame.scale, frame.offset, v, psi[:n_col])
            g_w, g_u = -h_yb, -h_p * lam
            evaluation.g_z = np.concatenate([g_w, g_u])
            big_g_u1, big_g_u2 = (system.parameter_derivative(d) for d in (np.array([lam[0], 0.0]), np.array([0.0, lam[1]])))
            evaluation.jacobian = np.concatenate([
                entries, big_g_u1, [g_u[0], frame.t_u[0]], big_g_u2, [g_u[1], frame.t_u[1]], g_w,
                frame.t_w[track] * weight])[self.j_perm]
            evaluation.quadratic = float(h_yb @ v) / (float(np.linalg.norm(psi)) * float(v @ v))
        return evaluation

    def solve(self, jacobian: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        return self._call("newton", self.newton, jacobian, rhs)[0]

    def correct(self, z: np.ndarray, frame: Frame, floor: float):
        """Newton's method from z on ``frame``'s mesh (:func:`chord_newton`)."""
        return chord_newton(lambda x, full=True: self.evaluate(x, frame, with_jacobian=full), self.solve, z, floor)

    def tangent(self, z: np.ndarray, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Unit tangent of the fold curve at z (arclength metric), oriented along the hyperplane
        normal ``(frame.t_w, frame.t_u)``: [G_z; g_z; t^T] x = [0; 0; 1]."""
        ev = self.evaluate(z, frame)
        rhs = np.zeros(z.size)
        rhs[-1] = 1.0
        x = self.solve(ev.jacobian, rhs)
        n, track = self.steady.colloc.n_unknowns, self.track
        norm = math.sqrt(frame.state_weight * float(x[:n][track] @ x[:n][track]) / track.size + float(x[n:] @ x[n:]))
        return x[:n] / norm, x[n:] / norm


def chord_newton(evaluate, solve, z: np.ndarray, floor: float):
    """Newton's method from z on an augmented system: (z, the evaluation at z (with psi and the
    Jacobian only if its last iteration refreshed them), iterations), or None when it does not
    converge to max |residual| <= ``floor`` in ``NEWTON_MAX_ITER`` iterations. ``evaluate(z,
    full)`` gives the evaluation (with the Jacobian when ``full``), ``solve(jacobian, rhs)`` the
    Newton step. The Jacobian is kept while the residual falls at least tenfold per iteration
    (chord steps)."""
    ev = evaluate(z)
    jac = ev.jacobian
    residual = float(np.max(np.abs(ev.residual)))
    for iteration in range(NEWTON_MAX_ITER + 1):
        if not math.isfinite(residual):
            return None
        if residual <= floor:
            return z, ev, iteration
        if iteration == NEWTON_MAX_ITER:
            return None
        z = z - solve(jac, ev.residual)
        previous = residual
        ev = evaluate(z, False)
        residual = float(np.max(np.abs(ev.residual)))
        # (no divergence test on the residual: g is small beside G, and the first step from
        # a point off the fold raises G's residual while it moves onto the fold)
        if residual > 0.1 * previous and residual > floor:  # slow: refresh the Jacobian
            ev = evaluate(z)
            jac = ev.jacobian
    return None


def fold_system(steady: SteadySolver, columns: tuple[int, int], flip: bool = False) -> FoldSystem:
    """The fold system (with ``flip``: the period-doubling system) of ``steady`` in the
    parameters ``p[columns]`` (built once, kept on ``steady``)."""
    key = ("flip" if flip else "fold", tuple(int(c) for c in columns))
    if key not in steady.cache:
        steady.cache[key] = _build(steady, key[1], flip)
    return steady.cache[key]


def _build(steady: SteadySolver, columns: tuple[int, int], flip: bool) -> FoldSystem:
    colloc = steady.colloc
    n, n_col = colloc.n_unknowns, colloc.intervals * colloc.degree * colloc.ny
    track = tracked(colloc)
    every, collocation = np.arange(n), np.arange(n_col)
    # [G_w b; c^T 0]: entries [jacobian; b (column n); c (row n); corner]
    b_rows, c_cols = n - colloc.ny + np.arange(colloc.ny), np.arange(colloc.ny)
    m_pattern, m_perm = colloc.extended_pattern(n + 1, np.concatenate([b_rows, np.full(c_cols.size + 1, n)]),
                                                np.concatenate([np.full(b_rows.size, n), c_cols, [n]]))
    # [G_w G_u1 G_u2; g_w g_u1 g_u2; arc_w t_u1 t_u2]: entries [jacobian; column u1 (G_u1, g_u1,
    # t_u1); column u2; g_w (row n); arc_w (row n + 1, tracked states)]
    border = np.concatenate([collocation, [n, n + 1]])
    j_pattern, j_perm = colloc.extended_pattern(
        n + 2, np.concatenate([border, border, np.full(n, n), np.full(track.size, n + 1)]),
        np.concatenate([np.full(border.size, n), np.full(border.size, n + 1), every, track]))
    bordered, bordered_both, newton = sparse_solves("fold", m_pattern, j_pattern, n)
    return FoldSystem(steady=steady, columns=columns, flip=flip, track=track, bordered=bordered, bordered_both=bordered_both,
                      newton=newton, m_perm=m_perm, j_perm=j_perm, b_rows=b_rows, c_cols=c_cols)


def sparse_solves(name: str, m_pattern: ca.Sparsity, j_pattern: ca.Sparsity, row: int
                  ) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The CSparse solves of an augmented system: the bordered matrix (nonzeros on ``m_pattern``)
    against the unit vector ``e_row``, the same with its transpose too, and the Newton Jacobian
    (nonzeros on ``j_pattern``) against a right-hand side."""
    nz = ca.MX.sym("nonzeros", m_pattern.nnz())
    matrix, unit = ca.MX(m_pattern, nz), ca.DM.zeros(m_pattern.size1())
    unit[row] = 1.0
    bordered = ca.Function(f"{name}_bordered", [nz], [ca.solve(matrix, unit, "csparse")])
    bordered_both = ca.Function(f"{name}_bordered_both", [nz], [ca.solve(matrix, unit, "csparse"),
                                                                ca.solve(matrix.T, unit, "csparse")])
    nz, rhs = ca.MX.sym("nonzeros", j_pattern.nnz()), ca.MX.sym("rhs", j_pattern.size1())
    newton = ca.Function(f"{name}_newton", [nz, rhs], [ca.solve(ca.MX(j_pattern, nz), rhs, "csparse")])
    return bordered, bordered_both, newton
