"""The branch system of pseudo-arclength continuation: the steady collocation plus one parameter
and the arclength condition.

Unknowns ``z = [w; u]``: the steady state's scaled unknowns and the continuation parameter.
Its parameters ``q`` (see :data:`BranchSolver.layout`) hold ``p = p_base + e u`` (so any
numeric config key can be continued without a rebuild), the scaling, the mesh, and the
predictor ``(w_pred, u_pred)`` with the direction ``(t_w, t_u)`` of the arclength hyperplane
``t_w . (w - w_pred) / n + t_u (u - u_pred) = 0`` (over the tracked states only: a sparse row).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from .collocation import BufferedCall, PeriodicCollocation, SystemEvaluation
from .layout import VectorLayout
from .periodic import SteadySolver

BRANCH_IPOPT_MAX_ITERATIONS = 30  # of the fallback when Newton's method does not converge


@lru_cache(maxsize=16)
def tracked(colloc: PeriodicCollocation) -> np.ndarray:
    """Indices in w of the arclength metric: at the start of every interval the load speed and
    (flexible) the twists. The speed alone barely changes along a branch held at a resonance,
    and there the steps would grow until the corrector jumps to another branch."""
    ny, n_twists = colloc.ny, (colloc.ny - 1) // 2
    per_interval = list(range(n_twists)) + [ny - 1]
    return np.array([k * (colloc.degree + 1) * ny + i for k in range(colloc.intervals) for i in per_interval])


@dataclass(frozen=True, eq=False)
class BranchSolver:
    """The branch system of one steady solver.

    ``evaluate`` (z, q) -> (residual, the collocation system at z), ``jacobian_nonzeros`` and
    ``solve`` serve the Newton corrector (as AUTO's: the predictor is close, the Jacobian exact),
    in NumPy from one mapped interval call per iterate, which also gives the Floquet blocks and
    the period of the converged point. ``jacobian`` (z, q) -> (residual, Jacobian) is the same as
    a CasADi function (for IPOPT and the tangent, with ``linsol``); ``solver`` is the same system
    as an IPOPT NLP, the fallback when Newton does not converge.
    """

    steady: SteadySolver
    layout: VectorLayout  # of q
    solver: ca.Function
    jacobian: ca.Function
    linsol: ca.Linsol  # on the sparsity of ``jacobian``'s matrix
    n_p: int
    track: np.ndarray  # indices of w in the arclength condition
    pattern: ca.Sparsity  # of the bordered Jacobian [[G_w, G_u], [arc_w, arc_u]]
    perm: np.ndarray  # its nonzeros from [collocation entries; G_u; arclength row]
    lu_solve: ca.Function  # (nonzeros on pattern, rhs) -> Jacobian^-1 rhs (CSparse LU)
    _local: threading.local = field(default_factory=threading.local)  # per thread: its buffers

    def evaluate(self, z: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, SystemEvaluation]:
        """The branch residual [G; arclength] at z and the collocation system there, with the
        derivatives of G in the parameters that ``e`` moves."""
        part = self.layout.unpack(q)
        w, u = z[:-1], float(z[-1])
        system = self.steady.colloc.evaluate_system(w, part.p_base + part.e * u, part.scale, part.offset, part.mesh,
                                                    tuple(np.flatnonzero(part.e)))
        track = self.track
        arc = float(part.t_w[track] @ (w[track] - part.w_pred[track])) / track.size \
            + float(part.t_u[0]) * (u - float(part.u_pred[0]))
        return np.append(system.g, arc), system

    def jacobian_nonzeros(self, system: SystemEvaluation, q: np.ndarray) -> np.ndarray:
        """The nonzeros (on ``pattern``) of the branch Jacobian at the evaluation ``system``."""
        part = self.layout.unpack(q)
        g_u = system.parameter_derivative(part.e[np.flatnonzero(part.e)])
        arc_row = np.append(part.t_w[self.track] / self.track.size, part.t_u)
        return np.concatenate([system.jacobian_entries(), g_u, arc_row])[self.perm]

    def solve(self, nonzeros: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Jacobian^-1 rhs for the Jacobian with these nonzeros (a fresh LU: for this size it
        costs less than passing a kept factorization in and out of CasADi)."""
        if not hasattr(self._local, "solve"):
            self._local.solve = BufferedCall(self.lu_solve)
        return self._local.solve(nonzeros, rhs)[0]


def branch_solver(steady: SteadySolver, n_p: int) -> BranchSolver:
    """The branch system of ``steady`` for ``n_p`` model parameters (built once, kept on ``steady``)."""
    key = ("branch", n_p)
    if key not in steady.cache:
        steady.cache[key] = _build(steady, n_p)
    return steady.cache[key]


def _build(steady: SteadySolver, n_p: int) -> BranchSolver:
    colloc = steady.colloc
    n_w, ny = colloc.n_unknowns, colloc.ny
    layout = VectorLayout("branch_parameters", (
        ("p_base", n_p), ("e", n_p), ("scale", ny), ("offset", ny), ("mesh", colloc.intervals + 1),
        ("w_pred", n_w), ("u_pred", 1), ("t_w", n_w), ("t_u", 1)))
    w, u = ca.MX.sym("w", n_w), ca.MX.sym("u")
    z = ca.vertcat(w, u)
    q, part = layout.symbols()
    p_nlp = ca.vertcat(part.p_base + part.e * u, part.scale, part.offset, part.mesh)
    g, j_wu = colloc.bordered_jacobian(n_p)(w, p_nlp, part.e)  # [dG/dw, dG/du] from one mapped call
    # arclength in u and a few states at the start of every interval: a sparse row (a dense one
    # would fill the KKT factorization)
    track = tracked(colloc).tolist()
    arc = ca.dot(part.t_w[track], w[track] - part.w_pred[track]) / len(track) + part.t_u * (u - part.u_pred)
    g_ext = ca.vertcat(g, arc)
    jac = ca.vertcat(j_wu, ca.jacobian(arc, z))
    jac_fn = ca.Function("jac_g", [z, q], [g_ext, jac], ["x", "p"], ["g", "jac_g_x"])
    zero_hessian = ca.Function(
        "hess_lag", [z, q, ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_w + 1)], [ca.MX(n_w + 1, n_w + 1)],
        ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    floor = steady.residual_floor
    opts = {
        "print_time": False, "jac_g": jac_fn, "hess_lag": zero_hessian,
        "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": floor, "ipopt.constr_viol_tol": floor,
        "ipopt.acceptable_tol": 10 * floor, "ipopt.acceptable_iter": 2, "ipopt.max_iter": BRANCH_IPOPT_MAX_ITERATIONS,
        "ipopt.mu_init": 1e-8, "ipopt.nlp_scaling_method": "none",
        "ipopt.mumps_pivot_order": 0, "ipopt.mumps_scaling": 0,
    }
    solver = ca.nlpsol("branch", "ipopt", {"x": z, "p": q, "f": 0, "g": g_ext}, opts)
    linsol = ca.Linsol("branch_newton", "csparse", jac_fn.sparsity_out(1))
    pattern, perm = colloc.bordered_pattern(np.array(track))
    nonzeros, rhs = ca.MX.sym("nonzeros", pattern.nnz()), ca.MX.sym("rhs", n_w + 1)
    lu_solve = ca.Function("branch_newton_lu", [nonzeros, rhs], [ca.solve(ca.MX(pattern, nonzeros), rhs, "csparse")])
    return BranchSolver(steady=steady, layout=layout, solver=solver, jacobian=jac_fn, linsol=linsol, n_p=n_p,
                        track=np.array(track), pattern=pattern, perm=perm, lu_solve=lu_solve)
