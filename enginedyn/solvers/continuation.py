"""Branches of periodic steady states by pseudo-arclength continuation in any config number.

The branch NLP extends the steady-state collocation (same mesh, same compiled interval
functions) by the continuation parameter ``u`` and the arclength condition. The parameter
vector is ``p = p_base + e u`` with ``e`` an NLP parameter, so any numeric config key can be
continued without rebuilding anything. Predictor: secant of the last two points, compared on one
mesh (the flexible mesh moves with the kinks); a corrector that moves more than half a step is
rejected and the step retried shorter along the exact tangent; the step size follows the
corrector's iterations and move. Special points: folds at the turn of the parameter (its
extremum by parabolic interpolation); period doubling and Neimark–Sacker by a change in the
number of Floquet multipliers outside the unit circle, located by bracketed regula falsi on a
test function; the stall where the minimum speed reaches zero.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from ..config import Config
from ..errors import ConvergenceError, InputError
from ..models import EngineModel, build_model
from ..results import Branch, PeriodicOrbit, SimulationResult, SpecialPoint
from .collocation import BufferedCall, SystemEvaluation
from . import periodic
from .collocation import PeriodicCollocation
from .sensitivity import OUTPUTS, select, sensitivity

RESCALE_LIMIT = 3.0  # largest scaled unknown before the run is rescaled at the current point
STALL_RATIO = 0.2  # speed_min / mean_speed below which a lost branch counts as a stall
LOCATE_TOL = 1e-6  # relative accuracy of the parameter at a special point
MAX_LOCATE_STEPS = 20
RETURNS_TO_CLOSE = 3  # successive points on earlier segments that make a closed loop (a narrow
# S-curve brings one or two points of its third strand next to its first)


NEWTON_MAX_ITER = 8  # a corrector that needs more falls back to IPOPT
MAX_MOVE = 0.5  # largest corrector move, in steps: a point farther from its predictor is rejected
GROW_MOVE, SHRINK_MOVE = 0.15, 0.3  # the step grows below, and shrinks above, this corrector move


@dataclass(frozen=True, eq=False)
class BranchSolver:
    """The branch system of one steady solver: unknowns [w; u], parameters below.

    ``evaluate`` (z, q) -> (residual, the collocation system at z), ``jacobian_nonzeros`` and
    ``solve`` serve the Newton corrector (as AUTO's: the predictor is close, the Jacobian exact),
    in NumPy from one mapped interval call per iterate, which also gives the Floquet blocks and
    the period of the converged point. ``jacobian`` (z, q) -> (residual, Jacobian) is the same as
    a CasADi function (for IPOPT and the tangent, with ``linsol``); ``solver`` is the same system
    as an IPOPT NLP, the fallback when Newton does not converge.
    """

    steady: periodic.SteadySolver
    solver: ca.Function
    jacobian: ca.Function
    linsol: ca.Linsol  # on the sparsity of ``jacobian``'s matrix
    n_p: int
    track: np.ndarray  # indices of w in the arclength condition
    pattern: ca.Sparsity  # of the bordered Jacobian [[G_w, G_u], [arc_w, arc_u]]
    perm: np.ndarray  # its nonzeros from [collocation entries; G_u; arclength row]
    lu_solve: ca.Function  # (nonzeros on pattern, rhs) -> Jacobian^-1 rhs (CSparse LU)
    _local: threading.local = field(default_factory=threading.local)  # per thread: its buffers

    def p_nlp(self, p_base, e, scale, offset, mesh, w_pred, u_pred, t_w, t_u):
        return np.concatenate([p_base, e, scale, offset, mesh, w_pred, [u_pred], t_w, [t_u]])

    def unpack(self, q: np.ndarray) -> list[np.ndarray]:
        """``q`` split as the arguments of :meth:`p_nlp`."""
        colloc = self.steady.colloc
        n_w, ny = colloc.n_unknowns, colloc.ny
        ends = np.cumsum([0, self.n_p, self.n_p, ny, ny, colloc.intervals + 1, n_w, 1, n_w, 1])
        return [q[i:j] for i, j in zip(ends[:-1], ends[1:])]

    def evaluate(self, z: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, SystemEvaluation]:
        """The branch residual [G; arclength] at z and the collocation system there, with the
        derivatives of G in the parameters that ``e`` moves."""
        p_base, e, scale, offset, mesh, w_pred, u_pred, t_w, t_u = self.unpack(q)
        w, u = z[:-1], float(z[-1])
        system = self.steady.colloc.evaluate_system(w, p_base + e * u, scale, offset, mesh, tuple(np.flatnonzero(e)))
        track = self.track  # the arclength condition of _branch_solver
        arc = float(t_w[track] @ (w[track] - w_pred[track])) / track.size + float(t_u[0]) * (u - float(u_pred[0]))
        return np.append(system.g, arc), system

    def jacobian_nonzeros(self, system: SystemEvaluation, q: np.ndarray) -> np.ndarray:
        """The nonzeros (on ``pattern``) of the branch Jacobian at the evaluation ``system``."""
        _, e, _, _, _, _, _, t_w, t_u = self.unpack(q)
        g_u = system.parameter_derivative(e[np.flatnonzero(e)])
        arc_row = np.append(t_w[self.track] / self.track.size, t_u)
        return np.concatenate([system.jacobian_entries(), g_u, arc_row])[self.perm]

    def solve(self, nonzeros: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Jacobian^-1 rhs for the Jacobian with these nonzeros (a fresh LU: for this size it
        costs less than passing a kept factorization in and out of CasADi)."""
        if not hasattr(self._local, "solve"):
            self._local.solve = BufferedCall(self.lu_solve)
        return self._local.solve(nonzeros, rhs)[0]


@lru_cache(maxsize=16)
def _tracked(colloc) -> np.ndarray:
    """Indices in w of the arclength metric: at the start of every interval the load speed and
    (flexible) the twists. The speed alone barely changes along a branch held at a resonance,
    and there the steps would grow until the corrector jumps to another branch."""
    ny, n_twists = colloc.ny, (colloc.ny - 1) // 2
    per_interval = list(range(n_twists)) + [ny - 1]
    return np.array([k * (colloc.degree + 1) * ny + i for k in range(colloc.intervals) for i in per_interval])


@lru_cache(maxsize=16)
def _branch_solver(steady: periodic.SteadySolver, n_p: int) -> BranchSolver:
    colloc = steady.colloc
    n_w, ny = colloc.n_unknowns, colloc.ny
    w, u = ca.MX.sym("w", n_w), ca.MX.sym("u")
    z = ca.vertcat(w, u)
    sizes = [n_p, n_p, ny, ny, colloc.intervals + 1, n_w, 1, n_w, 1]
    parts = [ca.MX.sym(name, n) for name, n in zip(("p_base", "e", "scale", "offset", "mesh", "w_pred", "u_pred", "t_w", "t_u"), sizes)]
    q = ca.vertcat(*parts)
    p_base, e, scale, offset, mesh, w_pred, u_pred, t_w, t_u = parts
    p_nlp = ca.vertcat(p_base + e * u, scale, offset, mesh)
    g, j_wu = colloc.bordered_jacobian(n_p)(w, p_nlp, e)  # [dG/dw, dG/du] from one mapped call
    # arclength in u and a few states at the start of every interval: a sparse row (a dense one
    # would fill the KKT factorization)
    track = _tracked(colloc).tolist()
    arc = ca.dot(t_w[track], w[track] - w_pred[track]) / len(track) + t_u * (u - u_pred)
    g_ext = ca.vertcat(g, arc)
    jac = ca.vertcat(j_wu, ca.jacobian(arc, z))
    jac_fn = ca.Function("jac_g", [z, q], [g_ext, jac], ["x", "p"], ["g", "jac_g_x"])
    zero_hessian = ca.Function(
        "hess_lag", [z, q, ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_w + 1)], [ca.MX(n_w + 1, n_w + 1)],
        ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    opts = {
        "print_time": False, "jac_g": jac_fn, "hess_lag": zero_hessian,
        "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": steady.tol, "ipopt.constr_viol_tol": steady.tol,
        "ipopt.acceptable_tol": 10 * steady.tol, "ipopt.acceptable_iter": 2, "ipopt.max_iter": 30,
        "ipopt.mu_init": 1e-8, "ipopt.nlp_scaling_method": "none",
        "ipopt.mumps_pivot_order": 0, "ipopt.mumps_scaling": 0,
    }
    solver = ca.nlpsol("branch", "ipopt", {"x": z, "p": q, "f": 0, "g": g_ext}, opts)
    linsol = ca.Linsol("branch_newton", "csparse", jac_fn.sparsity_out(1))
    pattern, perm = colloc.bordered_pattern(np.array(track))
    nonzeros, rhs = ca.MX.sym("nonzeros", pattern.nnz()), ca.MX.sym("rhs", n_w + 1)
    lu_solve = ca.Function("branch_newton_lu", [nonzeros, rhs], [ca.solve(ca.MX(pattern, nonzeros), rhs, "csparse")])
    return BranchSolver(steady=steady, solver=solver, jacobian=jac_fn, linsol=linsol, n_p=n_p, track=np.array(track),
                        pattern=pattern, perm=perm, lu_solve=lu_solve)


@dataclass
class _Point:
    """A converged point in scaled unknowns on its mesh, with its orbit."""

    w: np.ndarray
    u: float
    mesh: np.ndarray
    orbit: PeriodicOrbit
    colloc: PeriodicCollocation

    def w_on(self, mesh: np.ndarray) -> np.ndarray:
        """The unknowns of this point's collocation polynomials sampled at the nodes of ``mesh``.

        The flexible mesh moves with the kinks, and the interval that holds a kink changes when
        the kink passes a regular boundary: node values on two meshes are samples at different
        angles, so distances and secants compare the two points on one mesh.
        """
        return _resampled(self.colloc, self.w, self.mesh, mesh)


def _resampled(colloc: PeriodicCollocation, w: np.ndarray, mesh: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Unknowns (or a direction in them) on ``mesh``, as the same polynomials on ``target``
    (interpolation is linear and keeps constants, so it commutes with the scaling)."""
    if target is mesh or np.array_equal(target, mesh):
        return w
    return colloc.interpolate(w, mesh, colloc.nodes(target).ravel()).ravel()


class _Tracer:
    """State of one continuation run: scaling, parameter direction, corrector."""

    def __init__(self, model: EngineModel, key: str, start: float, stop: float):
        self.model = model
        self.key = key
        self.index = model.parameter_index(key)
        self.start, self.stop = float(start), float(stop)
        self.lam_scale = self.stop - self.start  # signed: u runs from 0 (start) to 1 (stop)
        self.steady = periodic.steady_solver(model)
        self.branch = _branch_solver(self.steady, len(model.p0))
        self.p_base = model.p0.copy()
        self.p_base[self.index] = self.start
        self.e = np.zeros(len(model.p0))
        self.e[self.index] = self.lam_scale
        self.scale = self.offset = None

    def value(self, u: float) -> float:
        return self.start + self.lam_scale * u

    def parameters(self, u: float) -> np.ndarray:
        return self.p_base + self.e * u

    def point_from_orbit(self, orbit: PeriodicOrbit, u: float) -> _Point:
        """Scaled unknowns of a steady orbit (fixes the scaling of the run on first use)."""
        colloc = self.steady.colloc
        nodes = np.asarray(orbit.node_values)
        if self.scale is None:
            self.scale, self.offset = periodic.unknown_scaling(self.steady, nodes)
        w = ((nodes.reshape(-1, colloc.ny) - self.offset) / self.scale).ravel()
        return _Point(w=w, u=u, mesh=np.asarray(orbit.mesh), orbit=orbit, colloc=colloc)

    def correct(self, pred_w, pred_u, t_w, t_u, mesh, start=None) -> tuple[dict, float] | None:
        """Solve the branch NLP on ``mesh`` with the predictor (and ``start`` = (w, u) as guess)."""
        q = self.branch.p_nlp(self.p_base, self.e, self.scale, self.offset, mesh, pred_w, pred_u, t_w, t_u)
        x0 = np.append(pred_w, pred_u) if start is None else np.append(*start)
        floor = 100 * self.steady.tol
        z, residual, iterations, status, system = self._newton(x0, q, floor)
        if residual > floor:  # IPOPT's globalization as the fallback
            system = None
            sol = self.branch.solver(x0=x0, p=q, lbg=0, ubg=0)
            stats = self.branch.solver.stats()
            z = np.asarray(sol["x"]).ravel()
            residual = float(np.max(np.abs(np.asarray(sol["g"])))) if stats["success"] else math.inf
            iterations += int(stats["iter_count"])
            status = str(stats["return_status"])
        w, u = z[:-1], float(z[-1])
        colloc = self.steady.colloc
        y_nodes = self.offset + w.reshape(-1, colloc.ny) * self.scale
        if not (residual <= floor and np.all(np.isfinite(z)) and bool(np.all(y_nodes[:, -1] > 0))):
            return None
        p = self.parameters(u)
        p_nlp = np.concatenate([p, self.scale, self.offset, mesh])
        sol = {"w": w, "p_nlp": p_nlp, "y_nodes": y_nodes.ravel(), "residual": residual, "converged": True,
               "status": status, "iterations": iterations}
        if system is not None:  # the Floquet blocks and the period at z, from Newton's last evaluation
            sol["blocks"], sol["period"] = (system.j_res, system.j_end), system.period
        return sol, u

    def _newton(self, z: np.ndarray, q: np.ndarray, floor: float):
        """Newton's method on the branch system from ``z``: (z, max |residual|, iterations, status,
        the collocation system at z).

        The Jacobian of the predictor is kept while the residual falls at least tenfold per
        iteration (chord steps); every iterate's evaluation has the entries of a fresh one.
        """
        branch = self.branch
        g, system = branch.evaluate(z, q)
        jac = branch.jacobian_nonzeros(system, q)
        residual = float(np.max(np.abs(g)))
        for iteration in range(NEWTON_MAX_ITER):
            if not np.isfinite(residual):
                return z, math.inf, iteration, "Newton diverged", None
            if residual <= floor:
                return z, residual, iteration, "Newton converged", system
            z = z - branch.solve(jac, g)
            previous = residual
            g, system = branch.evaluate(z, q)
            residual = float(np.max(np.abs(g)))
            if residual > 10 * previous:
                return z, math.inf, iteration + 1, "Newton diverged", None
            if residual > 0.1 * previous and residual > floor:  # slow: refresh the Jacobian
                jac = branch.jacobian_nonzeros(system, q)
        if residual <= floor:
            return z, residual, NEWTON_MAX_ITER, "Newton converged", system
        return z, residual, NEWTON_MAX_ITER, "Newton: too many iterations", None

    def tangent(self, point: _Point, along: tuple[np.ndarray, float] | None = None) -> tuple[np.ndarray, float]:
        """Unit tangent of the branch at ``point`` (AUTO's): the null direction of [G_w, G_u],
        from the bordered system [G_w, G_u; a^T] t = [0; 1] with ``along`` = a (on point's mesh;
        default: the parameter, i.e. dw/du = -G_w^-1 G_u), which orients it along a and stays
        regular at a fold; normalized in the arclength metric."""
        t_w, t_u = (np.zeros_like(point.w), 1.0) if along is None else along
        q = self.branch.p_nlp(self.p_base, self.e, self.scale, self.offset, point.mesh, point.w, point.u, t_w, t_u)
        _, jac = self.branch.jacobian(np.append(point.w, point.u), q)
        rhs = np.zeros(point.w.size + 1)
        rhs[-1] = 1.0
        self.branch.linsol.nfact(jac)
        t = np.asarray(self.branch.linsol.solve(jac, ca.DM(rhs))).ravel()
        track = _tracked(point.colloc)
        norm = math.sqrt(float(t[:-1][track] @ t[:-1][track]) / track.size + t[-1] ** 2)
        return t[:-1] / norm, float(t[-1]) / norm

    def step(self, prev: _Point, tangent: tuple[np.ndarray, float], ds: float) -> tuple[_Point, int, float] | None:
        """Predict along the tangent by ``ds`` and correct; the mesh follows the kinks.

        Returns the point, the corrector's iterations and its move from the predictor in units
        of ``ds`` (large where the branch bends within the step, or where the corrector has
        jumped to another branch through the arclength hyperplane).
        """
        t_w, t_u = tangent
        pred_w, pred_u = prev.w + ds * t_w, prev.u + ds * t_u
        mesh = prev.mesh
        result = self.correct(pred_w, pred_u, t_w, t_u, mesh)
        if result is None:
            return None
        sol, u = result
        colloc = self.steady.colloc
        for _ in range(periodic.MESH_PASSES - 1 if self.model.kind == "flexible" else 0):
            profile = periodic._Profile.collocated(colloc, sol["y_nodes"], mesh)
            new_mesh = self.steady.kink_mesh.mesh(profile.twist)
            if float(np.max(np.abs(new_mesh - mesh))) < periodic.MESH_TOLERANCE:
                break
            # re-solve on the mesh through the new kinks, from this solution moved onto it, with
            # the predictor and the tangent moved onto it too
            start = (_resampled(colloc, sol["w"], mesh, new_mesh), u)
            pred_w, t_w = (_resampled(colloc, v, mesh, new_mesh) for v in (pred_w, t_w))
            result = self.correct(pred_w, pred_u, t_w, t_u, new_mesh, start)
            if result is None:
                return None
            (sol, u), mesh = result, new_mesh
        orbit = periodic._post_process(self.model, self.steady, self.parameters(u), mesh, sol, sol["iterations"], 0.0,
                                       outputs=False)
        point = _Point(w=sol["w"], u=u, mesh=mesh, orbit=orbit, colloc=colloc)
        move = _distance(_Point(w=pred_w, u=pred_u, mesh=mesh, orbit=orbit, colloc=colloc), point) / ds
        return point, sol["iterations"], move


def _revisited(points: list[dict], skip: int = 6) -> int | None:
    """Index of an earlier branch point whose segment the newest point lies on, travelling the same
    way (a closed branch, which continuation would go round forever); None if there is none.

    Compared in (value, mean speed, twist_max, speed_min), each scaled by its range on the branch:
    the newest point within a tenth of its own step of an old segment counts as a return.
    """
    if len(points) < skip + 3:
        return None
    f = np.array([[p["value"], p["mean_speed"], p["twist_max"], p["speed_min"]] for p in points])
    span = np.ptp(f, axis=0)
    f = f / np.where(span > 0, span, 1.0)
    new, last = f[-1], f[-2]
    step = new - last
    size = float(np.linalg.norm(step))
    if size == 0:
        return None
    a, b = f[:-skip - 1], f[1:-skip]
    seg = b - a
    length2 = np.einsum("ij,ij->i", seg, seg)
    t = np.clip(np.einsum("ij,ij->i", new - a, seg) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * seg - new, axis=1)
    cos = np.einsum("ij,j->i", seg, step) / (np.sqrt(length2) * size + 1e-300)
    hits = np.flatnonzero((dist < 0.1 * size) & (cos > 0.9))
    return int(hits[0]) if hits.size else None


def _stall_value(points: list[dict]) -> float:
    """The parameter at which the minimum speed within the cycle reaches zero, beyond the last
    branch point: the kinetic energy at the slowest angle, ∝ speed_min², is smooth in the
    parameter there (speed_min itself goes as a square root), so a parabola through its last
    three values is extrapolated to its root nearest the last point."""
    values = np.array([p["value"] for p in points[-3:]])
    energy = np.array([p["speed_min"] for p in points[-3:]]) ** 2
    if values.size < 3 or np.ptp(values) == 0:
        return float(values[-1])
    roots = np.roots(np.polyfit(values - values[-1], energy, 2))
    roots = roots[np.isreal(roots)].real
    if roots.size == 0:
        return float(values[-1])
    step = abs(values[-1] - values[-2])
    root = roots[np.argmin(np.abs(roots))]
    # only a root just beyond the last point, the way the branch was going
    if abs(root) <= 10 * step and root * (values[-1] - values[-2]) >= 0:
        return float(values[-1] + root)
    return float(values[-1])


def _closed_loop(points: list[dict]) -> int | None:
    """Index of the earlier point the branch has come back to, if each of its last
    ``RETURNS_TO_CLOSE`` points lies on an earlier segment (:func:`_revisited`); None otherwise."""
    hit = None
    for k in range(RETURNS_TO_CLOSE):  # newest first: most points are no return at all
        hit = _revisited(points[:len(points) - k])
        if hit is None:
            return None
    return hit


def _secant(a: _Point, b: _Point) -> tuple[np.ndarray, float]:
    """Unit secant from a to b on b's mesh, in the arclength metric (the parameter and the
    tracked states)."""
    norm = _distance(a, b)
    return (b.w - a.w_on(b.mesh)) / norm, (b.u - a.u) / norm


def _distance(a: _Point, b: _Point) -> float:
    """Arclength-metric distance of a and b, compared on b's mesh."""
    d_w = (b.w - a.w_on(b.mesh))[_tracked(b.colloc)]
    return math.sqrt(float(d_w @ d_w) / d_w.size + (b.u - a.u) ** 2)


def _unstable(orbit: PeriodicOrbit) -> int:
    return int(np.sum(np.abs(orbit.floquet_multipliers) > 1.0))


def _crossing(a: PeriodicOrbit, b: PeriodicOrbit) -> tuple[str, Callable[[PeriodicOrbit], float]]:
    """Type of the stability change between two orbits and its test function, negative on the
    stable side: |mu| - 1 of the crossing multiplier, or -det(I + M) for a period doubling."""
    mult = np.asarray(b.floquet_multipliers if _unstable(b) > _unstable(a) else a.floquet_multipliers)
    outside = mult[np.abs(mult) > 1.0] if np.any(np.abs(mult) > 1.0) else mult
    mu = outside[np.argmin(np.abs(np.abs(outside) - 1.0))]
    if abs(mu.imag) > 1e-6 * abs(mu):
        kind = "neimark_sacker"
    elif mu.real < 0:
        kind = "period_doubling"
    else:
        kind = "fold"

    def test(orbit: PeriodicOrbit) -> float:
        m = np.asarray(orbit.floquet_multipliers)
        if kind == "period_doubling":
            # -det(I + monodromy): changes sign exactly where a real multiplier passes -1 (negative
            # before, as |mu| - 1), and stays continuous where that multiplier is half of a complex
            # pair on the other side (a pair meets on the negative axis before one passes -1)
            return float(-np.real(np.prod(1.0 + m)))
        if kind == "neimark_sacker":
            cands = m[np.abs(m.imag) > 1e-6 * np.abs(m)]
        else:
            cands = m[(np.abs(m.imag) <= 1e-6 * np.abs(m)) & (m.real > 0)]
        if cands.size == 0:
            return float("nan")
        return float(np.abs(cands[np.argmin(np.abs(np.abs(cands) - 1.0))]) - 1.0)

    return kind, test


def continuation(
    config: Config | EngineModel,
    param: str,
    start: float,
    stop: float,
    *,
    max_points: int = 200,
    ds: float | None = None,
    ds_min: float | None = None,
    ds_max: float | None = None,
    locate: bool = True,
    guess: PeriodicOrbit | SimulationResult | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress: bool | None = None,
    sensitivity_outputs: Sequence[str] | str | None = None,
    sensitivity_params: Sequence[str] | str = "all",
) -> Branch:
    """Trace the branch of periodic steady states from ``param = start`` towards ``stop``.

    Parameters
    ----------
    config
        Validated config or built model (structure fixed; numbers from it).
    param
        Dotted config key of a model parameter (``model.parameter_names``), e.g.
        ``operating_point.mean_effective_pressure`` or ``crankshaft.output_stiffness``.
    start, stop
        Parameter range [SI units of the key].
    max_points
        Upper bound on the number of branch points.
    ds, ds_min, ds_max
        Arclength steps in the scaled metric (parameter scaled by |stop - start|); defaults
        0.02, 1e-5, 0.1.
    locate
        Locate folds, period doublings and Neimark–Sacker points (secant on |mu| - 1).
    guess
        Warm start of the first point (as in :func:`~enginedyn.steady_state`), to pick one of
        several steady states at ``start``; default: the cold start of ``steady_state``.
    checkpoint, resume
        Write the branch after every point to ``checkpoint`` (JSON + NPZ, atomic); with
        ``resume`` continue from it instead of starting again.
    sensitivity_outputs, sensitivity_params
        With outputs (e.g. ``"mean_speed"``), every point also holds ``sensitivity``
        {output: {key: d output / d key}} for the parameters ``sensitivity_params``
        (see :func:`enginedyn.sensitivity`; derivatives for an increase of the key).

    Returns
    -------
    Branch
        Points (value, mean_speed, stable, speed_min, speed_max, twist_max, multipliers) in
        branch order and special points (fold, period_doubling, neimark_sacker, stall).
    """
    from tqdm import tqdm

    model = config if isinstance(config, EngineModel) else build_model(config)
    if param not in model.parameter_names:
        raise InputError(f"--param {param}: not a numeric parameter of this model; one of: {', '.join(model.parameter_names)}")
    if not (math.isfinite(start) and math.isfinite(stop)) or start == stop:
        raise InputError(f"--start/--stop: need two different finite values, got {start!r}, {stop!r}")
    ds_min = 1e-5 if ds_min is None else ds_min
    ds_max = 0.1 if ds_max is None else ds_max
    ds = min(0.02 if ds is None else ds, ds_max)
    tracer = _Tracer(model, param, start, stop)
    if sensitivity_outputs:  # validate the selection before the first solve
        sensitivity_outputs = select(sensitivity_outputs, OUTPUTS, "outputs")
        sensitivity_params = select(sensitivity_params, model.parameter_names, "params")

    def record(orbit: PeriodicOrbit, value: float) -> None:
        extra = {}
        if sensitivity_outputs:
            sens = sensitivity(model, orbit=orbit, outputs=sensitivity_outputs, params=sensitivity_params,
                               parameters=orbit.parameters)
            extra["sensitivity"] = sens.derivatives
        branch.add_point(orbit, value, extra)

    branch = Branch(parameter=param, start=float(start), stop=float(stop), config_name=model.config.name, model=model.kind)
    t0 = time.perf_counter()
    points: list[_Point] = []
    step = ds
    if resume and checkpoint is not None and Path(checkpoint).exists():
        branch, points, step = _load_checkpoint(checkpoint, tracer, ds)
    if not points:
        first = periodic.steady_state(model, parameters={param: start}, guess=guess, raise_on_failure=False)
        if not first.converged:
            raise ConvergenceError(f"no steady state at {param} = {start:g} to start the branch from ({first.status})", None)
        points.append(tracer.point_from_orbit(first, 0.0))
        record(first, start)
        # the second point along the branch's own tangent at the first (a steady solve at the next
        # parameter value may land on a neighbouring branch where branches lie close)
        result = tracer.step(points[0], tracer.tangent(points[0]), ds / 2)
        if result is not None:
            points.append(result[0])
            record(result[0].orbit, tracer.value(result[0].u))
        _save_checkpoint(checkpoint, branch, points, tracer, step)
    bar = tqdm(total=max_points, initial=len(branch.points), desc="sweep", unit="pt",
               disable=(None if progress is None else not progress), leave=False)
    exact = False  # predict along the exact tangent at b (after a rejected step) instead of the secant
    turn_at = crossing_at = -10  # point index at which a fold was last recorded: by the turn of u / by |mu| = 1
    try:
        while len(branch.points) < max_points and len(points) >= 2:
            a, b = points[-2], points[-1]
            if np.max(np.abs(b.w)) > RESCALE_LIMIT:
                # the branch has moved far from the point that set the scaling (e.g. the speed has
                # grown tenfold): rescale at b, or rounding in the residuals stalls the corrector
                tracer.scale = None
                b = tracer.point_from_orbit(b.orbit, b.u)
                a = tracer.point_from_orbit(a.orbit, a.u)
                points[-2:] = [a, b]
            if b.u >= 1.0 or b.u < -1e-9 and len(points) > 2:
                break
            tangent = _secant(a, b) if not exact else tracer.tangent(b, along=_secant(a, b))
            result = tracer.step(b, tangent, step)
            if result is None:
                step /= 2
                if step < ds_min:
                    # the engine stalls when the speed dips to zero within the cycle (it can no longer
                    # pass a compression); otherwise the corrector just gave up
                    if b.orbit.speed_min < STALL_RATIO * b.orbit.mean_speed:
                        value = _stall_value(branch.points)
                        branch.special_points.append(SpecialPoint(
                            "stall", value, b.orbit.mean_speed,
                            f"speed dips to {b.orbit.speed_min:.3g} rad/s within the cycle at {param} = "
                            f"{tracer.value(b.u):.9g}, the last steady state; reaches 0 at the value given"))
                        branch.end = "stall"
                    else:
                        branch.end = f"corrector failed at {param} = {tracer.value(b.u):.6g} (step below ds_min)"
                    break
                continue
            c, iterations, move = result
            if move > MAX_MOVE and step > ds_min:
                # the branch bends within the step, or c lies on another branch; the secant may
                # point off the branch (after a long step): retry shorter, along the exact tangent
                step = max(ds_min, step / 2)
                exact = True
                continue
            exact = False
            if c.u > 1.0:  # passed the end: land exactly on stop
                end = periodic.steady_state(model, parameters={param: stop}, guess=b.orbit, raise_on_failure=False)
                if end.converged:
                    c = tracer.point_from_orbit(end, 1.0)
            fold = (c.u - b.u) * (b.u - a.u) < 0
            n = len(points)  # index of c
            # a fold shows both as the turn of u and as a real multiplier through +1, in the same
            # step or in adjacent ones: record it once (the turn of u locates it)
            if fold:
                special = (_locate_fold(tracer, a, b, c) if locate else
                           SpecialPoint("fold", tracer.value(b.u), b.orbit.mean_speed))
                if crossing_at == n - 1 and branch.special_points and branch.special_points[-1].type == "fold":
                    branch.special_points[-1] = special
                else:
                    branch.special_points.append(special)
                turn_at = n
            if locate and _unstable(c.orbit) != _unstable(b.orbit):
                special = _locate(tracer, b, c, tangent)
                if special is not None and not (special.type == "fold" and turn_at >= n - 1):
                    branch.special_points.append(special)
                    if special.type == "fold":
                        crossing_at = n
            points.append(c)
            record(c.orbit, tracer.value(c.u))
            bar.update(1)
            if iterations <= 3 and move < GROW_MOVE:
                step = min(ds_max, step * 1.5)
            elif iterations > 6 or move > SHRINK_MOVE:
                step = max(ds_min, step * 0.7)
            _save_checkpoint(checkpoint, branch, points[-2:], tracer, step)
            if c.u >= 1.0 or c.u < 0.0 and tangent[1] < 0:
                branch.end = "reached stop" if c.u >= 1.0 else "returned past start"
                break
            revisited = _closed_loop(branch.points)
            if revisited is not None:
                branch.end = (f"closed loop: the branch came back to its point {revisited + 1} "
                              f"({param} = {branch.points[revisited]['value']:.6g}) and would go round again")
                break
    finally:
        bar.close()
    branch.wall_time = time.perf_counter() - t0
    _save_checkpoint(checkpoint, branch, points[-2:], tracer, step)
    return branch


def _locate(tracer: _Tracer, b: _Point, c: _Point, tangent) -> SpecialPoint | None:
    """Root of the crossing's test function along the step from b to c: regula falsi with the
    Illinois modification in the offset s of the arclength hyperplane (b at 0, c at its step),
    keeping the root bracketed (a test function can be far from linear across the step)."""
    kind, test = _crossing(b.orbit, c.orbit)
    track = _tracked(c.colloc)
    s_c = float((c.w - b.w_on(c.mesh))[track] @ _resampled(c.colloc, tangent[0], b.mesh, c.mesh)[track]) / track.size \
        + (c.u - b.u) * tangent[1]
    (s_lo, f_lo), (s_hi, f_hi) = (0.0, test(b.orbit)), (s_c, test(c.orbit))
    best, side = c, 0
    for _ in range(MAX_LOCATE_STEPS):
        if not (math.isfinite(f_lo) and math.isfinite(f_hi)) or f_lo * f_hi > 0 or f_lo == f_hi:
            break
        s = s_hi - f_hi * (s_hi - s_lo) / (f_hi - f_lo)
        result = tracer.step(b, tangent, s)
        if result is None:
            break
        point = result[0]
        f = test(point.orbit)
        previous, best = best.u, point
        if not math.isfinite(f):
            break
        if f * f_lo > 0:  # replaces the b side; halve the other end's value if it stays twice
            s_lo, f_lo = s, f
            f_hi = f_hi / 2 if side == -1 else f_hi
            side = -1
        else:
            s_hi, f_hi = s, f
            f_lo = f_lo / 2 if side == 1 else f_lo
            side = 1
        if f == 0 or abs(tracer.value(point.u) - tracer.value(previous)) <= LOCATE_TOL * max(abs(tracer.value(point.u)), 1e-300):
            break
    return SpecialPoint(kind, tracer.value(best.u), best.orbit.mean_speed,
                        f"multipliers {', '.join(f'{m:.6g}' for m in best.orbit.floquet_multipliers[:3])}")


def _locate_fold(tracer: _Tracer, a: _Point, b: _Point, c: _Point) -> SpecialPoint:
    """The extremum of the parameter along the branch near b: parabolic interpolation of
    u(sigma) through three points, new points by arclength steps from b, until u settles."""
    tangent = _secant(a, b)
    pts = [(-_distance(a, b), a), (0.0, b), (_distance(b, c), c)]
    best = b
    for _ in range(MAX_LOCATE_STEPS):
        (s0, p0), (s1, p1), (s2, p2) = sorted(pts, key=lambda q: q[0])
        u0, u1, u2 = p0.u, p1.u, p2.u
        denom = (s0 - s1) * (s0 - s2) * (s1 - s2)
        if denom == 0:
            break
        a2 = (s2 * (u1 - u0) + s1 * (u0 - u2) + s0 * (u2 - u1)) / denom
        a1 = (s2 ** 2 * (u0 - u1) + s1 ** 2 * (u2 - u0) + s0 ** 2 * (u1 - u2)) / denom
        if a2 == 0:
            break
        s_star = -a1 / (2 * a2)
        if not s0 < s_star < s2:
            s_star = s1
        result = tracer.step(b, tangent, s_star) if s_star != 0.0 else (b, 0, 0.0)
        if result is None:
            break
        point = result[0]
        change = abs(tracer.value(point.u) - tracer.value(best.u))
        best = point
        # keep the three points closest to the new one
        pts = sorted(pts + [(s_star, point)], key=lambda q: abs(q[0] - s_star))[:3]
        if change <= LOCATE_TOL * max(abs(tracer.value(point.u)), 1e-300):
            break
    return SpecialPoint("fold", tracer.value(best.u), best.orbit.mean_speed,
                        f"largest multiplier {np.max(np.abs(best.orbit.floquet_multipliers)):.6g}")


def _save_checkpoint(path, branch: Branch, last: list[_Point], tracer: _Tracer, step: float) -> None:
    """The branch JSON, and beside it the last two points, the run's scaling and the next step,
    so that a resumed run continues exactly as the uninterrupted one would."""
    if path is None:
        return
    from ..io.files import write_npz

    path = Path(path)
    branch.save(path)
    if last:
        arrays = {"scale": tracer.scale, "offset": tracer.offset, "step": np.array(step)}
        for i, pt in enumerate(last[-2:]):
            arrays[f"w{i}"], arrays[f"u{i}"], arrays[f"mesh{i}"] = pt.w, np.array(pt.u), pt.mesh
            arrays[f"nodes{i}"] = np.asarray(pt.orbit.node_values)
        write_npz(path.with_suffix(".state.npz"), arrays)


def _load_checkpoint(path, tracer: _Tracer, ds: float) -> tuple[Branch, list[_Point], float]:
    path = Path(path)
    branch = Branch.load(path)
    if branch.parameter != tracer.key or branch.start != tracer.start or branch.stop != tracer.stop:
        raise InputError(f"--resume: {path} holds a sweep of {branch.parameter} from {branch.start:g} to "
                         f"{branch.stop:g}, not of {tracer.key} from {tracer.start:g} to {tracer.stop:g}")
    state = path.with_suffix(".state.npz")
    points: list[_Point] = []
    step = ds
    if state.exists():
        with np.load(state) as z:
            if "scale" in z.files:  # the run's scaling and step (the stored w are in that scaling)
                tracer.scale, tracer.offset, step = z["scale"], z["offset"], float(z["step"])
            for i in range(2):
                if f"w{i}" not in z.files:
                    continue
                u = float(z[f"u{i}"])
                orbit = periodic.steady_state(tracer.model, parameters={tracer.key: tracer.value(u)},
                                              guess=PeriodicOrbit(converged=True, mean_speed=0, period=0, speed_min=0,
                                                                  speed_max=0, cyclic_irregularity=0, twist_max=0,
                                                                  stable=True, floquet_multipliers=np.zeros(0),
                                                                  degree=tracer.steady.colloc.degree,
                                                                  mesh=z[f"mesh{i}"], node_values=z[f"nodes{i}"]),
                                              raise_on_failure=False)
                if orbit.converged:
                    point = tracer.point_from_orbit(orbit, u)
                    if "scale" in z.files:  # the point exactly as it was (its orbit re-solved)
                        point = _Point(w=z[f"w{i}"], u=u, mesh=z[f"mesh{i}"], orbit=orbit, colloc=point.colloc)
                    points.append(point)
    return branch, points, step
