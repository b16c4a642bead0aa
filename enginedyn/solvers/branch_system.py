"""The branch system of pseudo-arclength continuation: the steady collocation plus one parameter
and the arclength condition.

Unknowns ``z = [w; u]``: the steady state's scaled unknowns and the continuation parameter.
Its parameters ``q`` (see :data:`BranchSolver.layout`) hold ``p = p_base + e u`` (so any
numeric config key can be continued without a rebuild), the scaling, the mesh, and the
predictor ``(w_pred, u_pred)`` with the direction ``(t_w, t_u)`` of the arclength hyperplane
``t_w . (w - w_pred) / n + t_u (u - u_pred) = 0`` (over the tracked states only: a sparse row).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from .collocation import PeriodicCollocation, SystemEvaluation
from .condensation import Condensation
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

    ``evaluate`` (z, q) -> (residual, the collocation system at z), ``condensed`` and
    ``arclength_row`` serve the Newton corrector (as AUTO's: the predictor is close, the Jacobian
    exact), in NumPy from one mapped interval call per iterate and the condensed Jacobian
    (:mod:`.condensation`), which also give the Floquet multipliers, the tangent and the period
    of the converged point. ``jacobian`` (z, q) -> (residual, Jacobian) is the same as a CasADi
    function (for IPOPT); ``solver`` is the same system as an IPOPT NLP, the fallback when
    Newton does not converge (built on first use: a run that changes its mesh size builds branch
    systems that Newton alone solves).
    """

    steady: SteadySolver
    layout: VectorLayout  # of q
    nlp: dict  # the IPOPT problem of ``solver``: {"x", "p", "f", "g"}
    jacobian: ca.Function
    n_p: int
    track: np.ndarray  # indices of w in the arclength condition

    @cached_property
    def solver(self) -> ca.Function:
        """The branch system as an IPOPT NLP (square: zero objective and Hessian)."""
        z, q = self.nlp["x"], self.nlp["p"]
        n_z = z.size1()
        zero_hessian = ca.Function(
            "hess_lag", [z, q, ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_z)], [ca.MX(n_z, n_z)],
            ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        floor = self.steady.residual_floor
        opts = {
            "print_time": False, "jac_g": self.jacobian, "hess_lag": zero_hessian,
            "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": floor, "ipopt.constr_viol_tol": floor,
            "ipopt.acceptable_tol": 10 * floor, "ipopt.acceptable_iter": 2, "ipopt.max_iter": BRANCH_IPOPT_MAX_ITERATIONS,
            "ipopt.mu_init": 1e-8, "ipopt.nlp_scaling_method": "none",
            "ipopt.mumps_pivot_order": 0, "ipopt.mumps_scaling": 0,
        }
        return ca.nlpsol("branch", "ipopt", self.nlp, opts)

    def evaluate(self, z: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, SystemEvaluation]:
        """The branch residual [G; arclength] at z and the collocation system there, with the
        derivatives of G in the parameters that ``e`` moves."""
        part = self.layout.unpack(q)
        w, u = z[:-1], float(z[-1])
        system = self.steady.colloc.evaluate_system(w, part.p_base + part.e * u, part.scale, part.offset, part.mesh,
                                                    tuple(np.flatnonzero(part.e)))
        return np.append(system.g, self._arclength(part, w, u)), system

    def residual(self, z: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The branch residual [G; arclength] at z alone (a chord step's evaluation)."""
        part = self.layout.unpack(q)
        w, u = z[:-1], float(z[-1])
        g = self.steady.colloc.evaluate_residual(w, part.p_base + part.e * u, part.scale, part.offset, part.mesh)
        return np.append(g, self._arclength(part, w, u))

    def _arclength(self, part, w: np.ndarray, u: float) -> float:
        track = self.track
        return float(part.t_w[track] @ (w[track] - part.w_pred[track])) / track.size \
            + float(part.t_u[0]) * (u - float(part.u_pred[0]))

    def condensed(self, system: SystemEvaluation, q: np.ndarray) -> Condensation:
        """The collocation Jacobian at the evaluation ``system`` bordered by dG/du, condensed."""
        part = self.layout.unpack(q)
        column = np.zeros((system.g.size, 1))
        g_u = system.parameter_derivative(part.e[np.flatnonzero(part.e)])
        column[:g_u.size, 0] = g_u
        return Condensation(system.j_res, system.j_end, self.steady.colloc.ny, column)

    def arclength_row(self, t_w: np.ndarray, t_u: float) -> np.ndarray:
        """The arclength row (1, n_w + 1) of the direction (t_w, t_u): the tracked states and u."""
        row = np.zeros((1, t_w.size + 1))
        row[0, self.track] = t_w[self.track] / self.track.size
        row[0, -1] = t_u
        return row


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
    return BranchSolver(steady=steady, layout=layout, nlp={"x": z, "p": q, "f": 0, "g": g_ext}, jacobian=jac_fn,
                        n_p=n_p, track=np.array(track))
