"""The minimally augmented Neimark–Sacker system: the steady collocation in two parameters plus
the two real test functions of a pair of Floquet multipliers ``exp(+-i theta)`` on the unit
circle and the arclength condition (docs/continuation.md, "Neimark–Sacker curves").

Unknowns ``z = [w; u1; u2; theta]`` with ``p = p_base + e1 u1 + e2 u2`` and ``theta`` [rad] the
pair's angle. Equations:

- ``G(w, p) = 0``: the steady collocation residual;
- ``Re g = Im g = 0``: ``g`` is the last component of the solution of the complex bordered
  system ``[A b; c^H 0] [v; g] = [0; 1]``, where ``A`` is ``G_w`` with the closing continuity
  rows ``Y_K0 = exp(i theta) Y_00`` (the variational equation's solution with
  ``x(4 pi) = exp(i theta) x(0)``). ``A`` is singular, and ``g`` vanishes, exactly where
  ``exp(i theta)`` is a multiplier. The complex borders ``b`` (on the closing rows) and ``c``
  (on ``Y_00``) are the left and right null vectors of ``A`` at the last point;
- the pseudo-arclength condition in (tracked states of w, u1, u2, theta).

The complex system is solved in its real form ``[[N_r, -N_i], [N_i, N_r]]`` (CSparse LU). Its
derivatives: ``g_z = -l^T (A v)_z`` with ``l`` from ``N^T l = e_n``; the collocation rows'
share ``l^T (G_w v)_z`` is bilinear in (``l``, ``v``), so it takes four real calls of
:meth:`.PeriodicCollocation.mapped_fold_gradient`; ``theta`` enters the closing rows only:
``g_theta = -i exp(i theta) l_K^T v_0``. ``theta`` stays regular where the pair reaches +1 or -1
on the curve (a 1:1 or 1:2 resonance): there the curve turns in ``theta`` and comes back with
the conjugate pair, so ``sin(theta)`` changes sign.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .branch_system import tracked
from .fold_system import FoldEvaluation, FoldSystem, Frame, sparse_solves
from .periodic import SteadySolver


@dataclass(frozen=True, eq=False)
class NeimarkSackerSystem(FoldSystem):
    """The Neimark–Sacker system of one steady solver and two parameter indices (built once, kept
    on it): :class:`.FoldSystem`'s Newton corrector and tangent on three scaled parameters
    ``u = (u1, u2, theta)``; ``bordered``/``bordered_both`` solve the real form of the complex
    bordered system."""

    def evaluate(self, z: np.ndarray, frame: Frame, with_jacobian: bool = True) -> FoldEvaluation:
        """The system at z (residual [G; Re g; Im g; arclength]); ``v`` and ``psi`` of the
        evaluation are complex (``psi`` solves ``N^H psi = e_n``: the conjugate of ``l``)."""
        colloc = self.steady.colloc
        n, ny = colloc.n_unknowns, colloc.ny
        w, u = z[:n], z[n:]
        p = frame.parameters(u)
        system = colloc.evaluate_system(w, p, frame.scale, frame.offset, frame.mesh, self.columns)
        entries = system.jacobian_entries()
        rotation = complex(math.cos(u[2]), math.sin(u[2]))
        closing = entries.copy()
        closing[-ny:] = rotation.real
        b, c = np.asarray(frame.b, dtype=complex), np.asarray(frame.c, dtype=complex)
        imag = np.concatenate([np.full(ny, rotation.imag), b.imag, -c.imag])  # N_i: closing rows, column b, row c^H
        m_nonzeros = np.concatenate([closing, b.real, c.real, [0.0], closing, b.real, c.real, [0.0], -imag, imag])[self.m_perm]
        if with_jacobian:
            x, y = self._call("bordered_both", self.bordered_both, m_nonzeros)
            psi = y[:n] + 1j * y[n + 1:2 * n + 1]
        else:
            x, psi = self._call("bordered", self.bordered, m_nonzeros)[0], None
        v = x[:n] + 1j * x[n + 1:2 * n + 1]
        g = complex(x[n], x[2 * n + 1])
        track = self.track
        weight = frame.state_weight / track.size
        arc = weight * float(frame.t_w[track] @ (w[track] - frame.w_pred[track])) + float(frame.t_u @ (u - frame.u_pred))
        evaluation = FoldEvaluation(np.concatenate([system.g, [g.real, g.imag, arc]]), system, v, psi)
        if with_jacobian:
            ell = np.conj(psi)
            lam = np.array([frame.e1[self.columns[0]], frame.e2[self.columns[1]]])
            mesh = np.asarray(frame.mesh, dtype=float)
            n_col = colloc.intervals * colloc.degree * ny
            gradient = colloc.mapped_fold_gradient(self.columns)

            def contracted(left: np.ndarray, right: np.ndarray) -> np.ndarray:
                h_yb, h_p = self._call("gradient", gradient, w, mesh[:-1], np.diff(mesh), p, frame.scale, frame.offset,
                                       right, left[:n_col])
                return np.concatenate([h_yb, h_p * lam])

            h = (contracted(ell.real, v.real) - contracted(ell.imag, v.imag)
                 + 1j * (contracted(ell.real, v.imag) + contracted(ell.imag, v.real)))
            g_theta = -1j * rotation * complex(ell[self.b_rows] @ v[self.c_cols])
            g_z = np.concatenate([-h, [g_theta]])  # [g_w; g_u1; g_u2; g_theta]
            evaluation.g_z = g_z
            big_g_u1, big_g_u2 = (system.parameter_derivative(d) for d in (np.array([lam[0], 0.0]), np.array([0.0, lam[1]])))
            g_w, g_u = g_z[:n], g_z[n:]
            evaluation.jacobian = np.concatenate([
                entries, big_g_u1, [g_u[0].real, g_u[0].imag, frame.t_u[0]], big_g_u2,
                [g_u[1].real, g_u[1].imag, frame.t_u[1]], [g_u[2].real, g_u[2].imag, frame.t_u[2]],
                g_w.real, g_w.imag, frame.t_w[track] * weight])[self.j_perm]
        return evaluation


def neimark_sacker_system(steady: SteadySolver, columns: tuple[int, int]) -> NeimarkSackerSystem:
    """The Neimark–Sacker system of ``steady`` in the parameters ``p[columns]`` (built once, kept
    on ``steady``)."""
    key = ("neimark_sacker", tuple(int(c) for c in columns))
    if key not in steady.cache:
        steady.cache[key] = _build(steady, key[1])
    return steady.cache[key]


def _build(steady: SteadySolver, columns: tuple[int, int]) -> NeimarkSackerSystem:
    colloc = steady.colloc
    n, ny, n_col = colloc.n_unknowns, colloc.ny, colloc.intervals * colloc.degree * colloc.ny
    track = tracked(colloc)
    every, collocation = np.arange(n), np.arange(n_col)
    b_rows, c_cols = n - ny + np.arange(ny), np.arange(ny)
    # the real form [[N_r, -N_i], [N_i, N_r]] of N = [A b; c^H 0] (n + 1 square): entries
    # [A_r (the Jacobian's pattern); b_r; c_r; corner; the same shifted by n + 1; -N_i; N_i], with
    # N_i on (closing rows, Y_00), column b and row c^H
    jac_pattern, jac_perm = colloc.extended_pattern(n, np.zeros(0, int), np.zeros(0, int))
    nz_rows, nz_cols = (np.asarray(x, dtype=int) for x in jac_pattern.get_triplet())
    j_rows, j_cols = np.empty_like(nz_rows), np.empty_like(nz_cols)
    j_rows[jac_perm], j_cols[jac_perm] = nz_rows, nz_cols
    border_rows = np.concatenate([b_rows, np.full(c_cols.size + 1, n)])
    border_cols = np.concatenate([np.full(b_rows.size, n), c_cols, [n]])
    imag_rows = np.concatenate([b_rows, b_rows, np.full(c_cols.size, n)])
    imag_cols = np.concatenate([c_cols, np.full(b_rows.size, n), c_cols])
    shift = n + 1
    m_pattern, m_perm = colloc.extended_pattern(2 * shift, np.concatenate(
        [border_rows, j_rows + shift, border_rows + shift, imag_rows, imag_rows + shift]), np.concatenate(
        [border_cols, j_cols + shift, border_cols + shift, imag_cols + shift, imag_cols]))
    # [G_w G_u1 G_u2 0; Re g_z; Im g_z; arclength]: entries [jacobian; column u1 (G_u1, Re, Im, t);
    # column u2; column theta (Re, Im, t); Re g_w (row n); Im g_w (row n + 1); arc_w (row n + 2)]
    border = np.concatenate([collocation, [n, n + 1, n + 2]])
    theta = np.array([n, n + 1, n + 2])
    j_pattern, j_perm = colloc.extended_pattern(
        n + 3, np.concatenate([border, border, theta, np.full(n, n), np.full(n, n + 1), np.full(track.size, n + 2)]),
        np.concatenate([np.full(border.size, n), np.full(border.size, n + 1), np.full(3, n + 2), every, every, track]))
    bordered, bordered_both, newton = sparse_solves("ns", m_pattern, j_pattern, n)
    return NeimarkSackerSystem(steady=steady, columns=columns, flip=False, track=track, bordered=bordered,
                               bordered_both=bordered_both, newton=newton, m_perm=m_perm, j_perm=j_perm, b_rows=b_rows,
                               c_cols=c_cols)
