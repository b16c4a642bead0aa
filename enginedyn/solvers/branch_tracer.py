"""Predictor and corrector of pseudo-arclength continuation, and its step control.

A :class:`Tracer` holds one run's scaling and parameter direction; :meth:`Tracer.step`
predicts along a tangent and corrects by Newton's method on the branch system (IPOPT as the
fallback), moving the mesh onto the kinks as the steady solve does. Points are compared as
functions on one mesh (the flexible mesh moves with the kinks, so node values on two meshes are
samples at different angles). :class:`StepControl` grows the step on easy corrections, shrinks
it on hard ones and halves it on a failed or rejected one: a point far from its predictor, or a
step that bends away from the branch's tangent at its end (:func:`bend`, a neighbouring branch
that crosses the step close to the predictor). A fold ahead (:func:`fold_ahead`) is crossed in
a step only a little longer than the arclength to it.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ..models import EngineModel
from ..results import PeriodicOrbit
from . import periodic
from .branch_system import branch_solver, tracked
from .collocation import PeriodicCollocation
from .condensation import Condensation
from .orbit import Profile, resampled
from .periodic import MeshSolution

NEWTON_MAX_ITER = 8  # a corrector that needs more falls back to IPOPT
MAX_MOVE = 0.5  # largest corrector move, in steps: a point farther from its predictor is rejected
GROW_MOVE, SHRINK_MOVE = 0.15, 0.3  # the step grows below, and shrinks above, this corrector move
MAX_BEND = MAX_MOVE / 2  # largest bend of a step (see bend): along one branch it is about half the move
FOLD_APPROACH = 1.5  # a fold ahead is crossed by a step of at most this times the arclength to it


@dataclass
class Point:
    """A converged point in scaled unknowns on its mesh, with its orbit and (from its corrector)
    the condensed branch Jacobian there."""

    w: np.ndarray
    u: float
    mesh: np.ndarray
    orbit: PeriodicOrbit
    colloc: PeriodicCollocation
    condensed: Condensation | None = None

    def w_on(self, mesh: np.ndarray) -> np.ndarray:
        """The unknowns of this point's collocation polynomials sampled at the nodes of ``mesh``."""
        return resampled(self.colloc.scheme, self.w, self.mesh, mesh)


def secant(a: Point, b: Point) -> tuple[np.ndarray, float]:
    """Unit secant from a to b on b's mesh, in the arclength metric (the parameter and the
    tracked states)."""
    norm = distance(a, b)
    return (b.w - a.w_on(b.mesh)) / norm, (b.u - a.u) / norm


def distance(a: Point, b: Point) -> float:
    """Arclength-metric distance of a and b, compared on b's mesh."""
    d_w = (b.w - a.w_on(b.mesh))[tracked(b.colloc)]
    return math.sqrt(float(d_w @ d_w) / d_w.size + (b.u - a.u) ** 2)


def bend(b: Point, c: Point, tangent: tuple[np.ndarray, float]) -> float:
    """tan of the angle between the secant b -> c and the unit ``tangent`` at c (on c's mesh), in
    the arclength metric. On one smooth branch the turn over the step is shared by its two ends:
    the bend is about half the predictor's error along the previous secant. Where the corrector
    has landed on another branch that crosses the arclength hyperplane close to the predictor,
    that branch's tangent is far from the secant (0.9 at the knee of the resonance capture of the
    low-damping flexible engine, 6.1 bar, with a move of 0.2)."""
    s_w, s_u = secant(b, c)
    track = tracked(c.colloc)
    cos = abs(float(s_w[track] @ tangent[0][track]) / track.size + s_u * tangent[1])
    if not math.isfinite(cos):
        return 0.0  # no tangent at c (a singular branch Jacobian): the move decides
    return math.sqrt(max(0.0, 1.0 - cos * cos)) / cos if cos > 0 else math.inf


def fold_ahead(b: Point, c: Point) -> float:
    """Arclength from c to a fold ahead: where the real multiplier nearest +1 reaches +1, by
    linear extrapolation from b and c (at a fold it passes +1 linearly in arclength); inf unless
    it approaches +1."""
    def nearest(orbit: PeriodicOrbit) -> float:
        m = np.asarray(orbit.floquet_multipliers)
        real = m[(np.abs(m.imag) <= 1e-6 * np.abs(m)) & (m.real > 0)].real
        return float(real[np.argmin(np.abs(real - 1.0))]) - 1.0 if real.size else math.nan

    r_b, r_c = nearest(b.orbit), nearest(c.orbit)
    if not (r_b * r_c > 0 and abs(r_c) < abs(r_b)):
        return math.inf
    return abs(r_c) * distance(b, c) / (abs(r_b) - abs(r_c))


@dataclass
class StepControl:
    """The arclength step [scaled metric] between ``ds_min`` and ``ds_max``."""

    step: float
    ds_min: float
    ds_max: float

    def halve(self) -> bool:
        """Halve the step after a failed correction; False when it would fall below ``ds_min``."""
        self.step /= 2
        return self.step >= self.ds_min

    def rejects(self, move: float, bent: float) -> bool:
        """True (and the step halved, not below ``ds_min``) when the corrector moved more than
        ``MAX_MOVE`` steps off its predictor (the branch bends within the step, or the point lies
        on another branch) or the step bends by more than ``MAX_BEND`` (the point lies on a
        neighbouring branch that crosses the step close to the predictor)."""
        if (move > MAX_MOVE or bent > MAX_BEND) and self.step > self.ds_min:
            self.step = max(self.ds_min, self.step / 2)
            return True
        return False

    def adapt(self, iterations: int, move: float) -> None:
        """Grow the step after an easy correction, shrink it after a hard one."""
        if iterations <= 3 and move < GROW_MOVE:
            self.step = min(self.ds_max, self.step * 1.5)
        elif iterations > 6 or move > SHRINK_MOVE:
            self.step = max(self.ds_min, self.step * 0.7)

    def approach(self, to_fold: float) -> None:
        """Cross a fold ``to_fold`` ahead (arclength) in a step of at most ``FOLD_APPROACH`` times
        that: a longer step past its tip can land on a neighbouring branch next to it (the knee of
        a resonance capture)."""
        self.step = min(self.step, max(self.ds_min, FOLD_APPROACH * to_fold))


class Tracer:
    """State of one continuation run: scaling, parameter direction, corrector; the orbits'
    period in engine cycles ``cycles`` (2: a period-2 branch); the mesh size ``intervals`` (the
    ``solver.intervals`` setting, default the config's)."""

    def __init__(self, model: EngineModel, key: str, start: float, stop: float, cycles: int = 1,
                 intervals: int | None = None):
        self.model = model
        self.key = key
        self.index = model.parameter_index(key)
        self.start, self.stop = float(start), float(stop)
        self.lam_scale = self.stop - self.start  # signed: u runs from 0 (start) to 1 (stop)
        self.cycles = cycles
        self.set_intervals(intervals if intervals is not None else
                           (model.config.solver.intervals or periodic.DEFAULT_INTERVALS))
        self.p_base = model.p0.copy()
        self.p_base[self.index] = self.start
        self.e = np.zeros(len(model.p0))
        self.e[self.index] = self.lam_scale
        self.scale = self.offset = None

    def set_intervals(self, intervals: int) -> None:
        """Continue on ``intervals`` per cycle (the steady solver and branch system of that mesh
        size; the scaling and the parameter direction stay)."""
        self.intervals = int(intervals)
        self.steady = periodic.steady_solver(self.model, self.intervals, cycles=self.cycles)
        self.branch = branch_solver(self.steady, len(self.model.p0))

    def on_intervals(self, intervals: int) -> Tracer:
        """A copy of this run on ``intervals`` per cycle (:meth:`set_intervals`); this one is unchanged."""
        other = copy.copy(self)
        other.set_intervals(intervals)
        return other

    def value(self, u: float) -> float:
        return self.start + self.lam_scale * u

    def steady_at(self, value: float, guess, fallback: bool = False) -> PeriodicOrbit:
        """The steady state at ``key = value`` on the run's mesh size, from ``guess`` (as
        :func:`~.periodic.steady_state`'s, without its error control and failure policy)."""
        return periodic.steady_state_on_mesh(self.model, guess=guess, parameters={self.key: value},
                                             intervals=self.intervals, degree=None, tolerance=None,
                                             follow_kinks=True, fallback=fallback, cycles=self.cycles)

    def parameters(self, u: float) -> np.ndarray:
        return self.p_base + self.e * u

    def point_from_orbit(self, orbit: PeriodicOrbit, u: float) -> Point:
        """Scaled unknowns of a steady orbit (fixes the scaling of the run on first use)."""
        nodes = np.asarray(orbit.node_values)
        if self.scale is None:
            self.scale, self.offset = self.steady.scaling(nodes)
        w, _ = self.steady.scaled(nodes, self.parameters(u), np.asarray(orbit.mesh), self.scale, self.offset)
        return Point(w=w, u=u, mesh=np.asarray(orbit.mesh), orbit=orbit, colloc=self.steady.colloc)

    def _q(self, mesh, w_pred, u_pred, t_w, t_u) -> np.ndarray:
        return self.branch.layout.pack(self.p_base, self.e, self.scale, self.offset, mesh, w_pred, u_pred, t_w, t_u)

    def correct(self, pred_w, pred_u, t_w, t_u, mesh, start=None, steps: int = 0) -> tuple[MeshSolution, float] | None:
        """Solve the branch system on ``mesh`` from the predictor (or ``start`` = (w, u)), with at
        least ``steps`` Newton steps (a start whose residual is below the floor already, such as
        a solution sampled on a finer mesh, is still corrected to the new mesh's solution)."""
        q = self._q(mesh, pred_w, pred_u, t_w, t_u)
        x0 = np.append(pred_w, pred_u) if start is None else np.append(*start)
        floor = 100 * self.steady.residual_floor
        z, residual, iterations, status, system = self._newton(x0, q, floor, steps)
        if residual > floor:  # IPOPT's globalization as the fallback
            system = None
            sol = self.branch.solver(x0=x0, p=q, lbg=0, ubg=0)
            stats = self.branch.solver.stats()
            z = np.asarray(sol["x"]).ravel()
            residual = float(np.max(np.abs(np.asarray(sol["g"])))) if stats["success"] else math.inf
            iterations += int(stats["iter_count"])
            status = str(stats["return_status"])
        w, u = z[:-1], float(z[-1])
        p_nlp = self.steady.layout.pack(self.parameters(u), self.scale, self.offset, mesh)
        y_nodes = self.steady.node_values(w, p_nlp)
        if not (residual <= floor and np.all(np.isfinite(z)) and bool(np.all(y_nodes[:, -1] > 0))):
            return None
        # with Newton's last evaluation: the condensed Jacobian (Floquet multipliers, tangent) and
        # the period at z
        extra = {} if system is None else {"condensed": self.branch.condensed(system, q), "period": system.period}
        return MeshSolution(w=w, p_nlp=p_nlp, y_nodes=y_nodes.ravel(), residual=residual, converged=True, status=status,
                            iterations=iterations, **extra), u

    def _newton(self, z: np.ndarray, q: np.ndarray, floor: float, steps: int = 0):
        """Newton's method on the branch system from ``z``, at least ``steps`` steps: (z, max
        |residual|, iterations, status, the collocation system at z).

        The condensed Jacobian of the predictor is kept while the residual
        falls at least tenfold per iteration (chord steps, which evaluate the residual alone);
        the converged point's evaluation has the Jacobian's entries too.
        """
        branch = self.branch
        part = branch.layout.unpack(q)
        row = branch.arclength_row(part.t_w, float(part.t_u[0]))
        try:
            g, system = branch.evaluate(z, q)
            jac = branch.condensed(system, q).border(row)
            residual = float(np.max(np.abs(g)))
            for iteration in range(NEWTON_MAX_ITER + 1):
                if not np.isfinite(residual):
                    return z, math.inf, iteration, "Newton diverged", None
                if residual <= floor and iteration >= steps:
                    break
                if iteration == NEWTON_MAX_ITER:
                    return z, residual, iteration, "Newton: too many iterations", None
                z = z - jac.solve(g)
                previous = residual
                g, system = branch.residual(z, q), None
                residual = float(np.max(np.abs(g)))
                if residual > 10 * previous and residual > floor:
                    return z, math.inf, iteration + 1, "Newton diverged", None
                if residual > 0.1 * previous and residual > floor:  # slow: refresh the Jacobian
                    g, system = branch.evaluate(z, q)
                    jac = branch.condensed(system, q).border(row)
            if system is None:
                system = branch.evaluate(z, q)[1]
        except np.linalg.LinAlgError:
            return z, math.inf, NEWTON_MAX_ITER, "Newton: singular Jacobian", None
        return z, residual, iteration, "Newton converged", system

    def tangent(self, point: Point, along: tuple[np.ndarray, float] | None = None,
                condensed: Condensation | None = None) -> tuple[np.ndarray, float]:
        """Unit tangent of the branch at ``point`` (AUTO's): the null direction of [G_w, G_u],
        from the bordered system [G_w, G_u; a^T] t = [0; 1] with ``along`` = a (on point's mesh;
        default: the parameter, i.e. dw/du = -G_w^-1 G_u), which orients it along a and stays
        regular at a fold; normalized in the arclength metric. ``condensed``: the condensed
        Jacobian at the point when the caller has it (the corrector's last evaluation)."""
        t_w, t_u = (np.zeros_like(point.w), 1.0) if along is None else along
        if condensed is None:
            q = self._q(point.mesh, point.w, point.u, t_w, t_u)
            condensed = self.branch.condensed(self.branch.evaluate(np.append(point.w, point.u), q)[1], q)
        rhs = np.zeros(point.w.size + 1)
        rhs[-1] = 1.0
        t = condensed.border(self.branch.arclength_row(t_w, t_u)).solve(rhs)
        track = tracked(point.colloc)
        norm = math.sqrt(float(t[:-1][track] @ t[:-1][track]) / track.size + t[-1] ** 2)
        return t[:-1] / norm, float(t[-1]) / norm

    def step(self, prev: Point, tangent: tuple[np.ndarray, float], ds: float,
             with_bend: bool = False) -> tuple[Point, int, float, float | None] | None:
        """Predict along the tangent by ``ds`` and correct; the mesh follows the kinks.

        Returns the point, the corrector's iterations, its move from the predictor in units of
        ``ds`` (large where the branch bends within the step, or where the corrector has jumped
        to another branch through the arclength hyperplane) and, with ``with_bend``, the bend of
        the step (:func:`bend`, else None). The bend is taken on ``prev``'s mesh, before the mesh
        follows the kinks: on one mesh it shrinks with the step, while the secant to a point on
        its own mesh turns away from the tangent by an angle that does not (12-15 degrees at
        14 bar on the low-damping flexible engine, twist 0.53 rad).
        """
        t_w, t_u = tangent
        pred_w, pred_u = prev.w + ds * t_w, prev.u + ds * t_u
        mesh = prev.mesh
        result = self.correct(pred_w, pred_u, t_w, t_u, mesh)
        if result is None:
            return None
        sol, u = result
        colloc = self.steady.colloc
        bent = None
        if with_bend:
            first = Point(w=sol.w, u=u, mesh=mesh, orbit=prev.orbit, colloc=colloc)  # (orbit unused)
            bent = bend(prev, first, self.tangent(first, along=secant(prev, first), condensed=sol.condensed))
        settled = self._settled(sol, u, mesh, pred_w, pred_u, t_w, t_u)
        if settled is None:
            return None
        point, pred_w = settled
        move = distance(Point(w=pred_w, u=pred_u, mesh=point.mesh, orbit=point.orbit, colloc=colloc), point) / ds
        return point, point.orbit.iterations, move, bent

    def remeshed(self, point: Point, tangent: tuple[np.ndarray, float]) -> Point | None:
        """``point`` of this run (on any mesh size) on this tracer's mesh size: its polynomials
        sampled at the nodes of the mesh through its kinks, corrected in the arclength hyperplane
        through them normal to ``tangent`` (on ``point``'s mesh); None when the corrector fails."""
        scheme = self.steady.colloc.scheme
        profile = Profile.collocated(scheme, np.asarray(point.orbit.node_values), point.mesh)
        mesh = self.steady.kink_mesh.mesh(profile.twists)
        w, t_w = (resampled(scheme, v, point.mesh, mesh) for v in (point.w, tangent[0]))
        result = self.correct(w, point.u, t_w, tangent[1], mesh, steps=3)
        settled = None if result is None else self._settled(*result, mesh, w, point.u, t_w, tangent[1])
        return None if settled is None else settled[0]

    def _settled(self, sol: MeshSolution, u: float, mesh: np.ndarray, pred_w, pred_u, t_w, t_u
                 ) -> tuple[Point, np.ndarray] | None:
        """The point of a corrected solution, re-solved on the mesh through its kinks (flexible),
        with the predictor moved onto that mesh; None when a re-solve fails."""
        scheme = self.steady.colloc.scheme
        for _ in range(periodic.MESH_PASSES - 1 if self.model.kind == "flexible" else 0):
            new_mesh = self.steady.moved_mesh(sol.y_nodes, mesh)
            if new_mesh is None:
                break
            # re-solve on the mesh through the new kinks, from this solution moved onto it, with
            # the predictor and the tangent moved onto it too
            start = (resampled(scheme, sol.w, mesh, new_mesh), u)
            pred_w, t_w = (resampled(scheme, v, mesh, new_mesh) for v in (pred_w, t_w))
            result = self.correct(pred_w, pred_u, t_w, t_u, new_mesh, start)
            if result is None:
                return None
            (sol, u), mesh = result, new_mesh
        orbit = periodic.periodic_orbit(self.model, self.steady, self.parameters(u), mesh, sol, sol.iterations, 0.0,
                                        outputs=False)
        return Point(w=sol.w, u=u, mesh=mesh, orbit=orbit, colloc=self.steady.colloc, condensed=sol.condensed), pred_w
