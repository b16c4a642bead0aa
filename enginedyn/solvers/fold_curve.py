"""Fold, period-doubling and Neimark–Sacker curves: a fold, a period doubling or a
Neimark–Sacker point of a one-parameter branch continued in a second parameter.

Pseudo-arclength continuation of the minimally augmented fold system (:mod:`.fold_system`) in
(w, u1, u2), each parameter scaled by its range (the branch's, and start2..stop2). The start
re-solves the fold on the branch's mesh: a steady state at the branch point nearest the fold,
then Newton's method on the fold system with the second parameter held. The predictor is the
secant of the last two points (one mesh, as for branches), the step control the branch's
(:class:`.branch_tracer.StepControl`), the flexible mesh follows the kinks at every point. A
cusp is where the second parameter turns along the curve (two folds of the one-parameter
branches meet and vanish; the quadratic coefficient of the fold's normal form changes sign). A
period doubling is continued the same way on the anti-periodic bordered system (``flip``), a
Neimark–Sacker point on the complex bordered system of :mod:`.ns_system`, with the pair's angle
theta as a third scaled unknown; its curve ends where theta reaches 0 or pi (a 1:1 or 1:2
resonance).
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import InputError, apply_failure_policy, check_failure_policy
from ..io.files import write_npz
from ..models import EngineModel, build_model
from ..results import Branch, FoldCurve, PeriodicOrbit, SpecialPoint
from . import periodic
from .branch_checkpoint import state_path
from .branch_system import tracked
from .branch_tracer import MAX_MOVE, StepControl, Tracer
from .collocation import PeriodicCollocation
from .fold_system import Frame, fold_system
from .kink_fold_system import kink_fold_system
from .mesh import PlacedKinks
from .ns_system import neimark_sacker_system
from .orbit import Profile, WarmStart, resampled
from .periodic import MeshSolution
from .special_points import codimension_two_tests, locate_turn

START_SPEED_MATCH = 0.02  # relative: the re-solved start must have the branch point's mean speed
# solves per point (flexible): the mesh is moved onto the kinks until they settle. Near a cusp
# each pass only halves the kinks' move, and a point on an unsettled mesh is off the curve of the
# settled ones by 4e-4 in scaled u2 (soft coupling, damping ratio 0.115)
MESH_PASSES = 12
# [rad] the last mesh move of settled passes where the curve turns in u2 (and in the steps that
# locate a cusp; elsewhere the steady solver's 1e-5): near a cusp the fold moves with the mesh far
# more than a steady state does. The soft coupling's cusp in zeta0 lies 5.4e-7 (1e-5 rad),
# 1.8e-7 (1e-6) and 1e-10 (1e-7) from where 1e-8 and 1e-10 put it (which agree to 1.5e-9); at
# its narrow cusp in k0, with 1e-5 rad, the curve's highest point lies 0.04 N m/rad beyond the turn
MESH_SETTLED = 1e-8
TURNING = 0.5  # a step whose tangent's u2 part is below this times the start's settles to MESH_SETTLED
MESH_HALVINGS = 4  # of a mesh move on which the corrector fails, before the point stays on the last mesh
SETTLE_RATIO = 0.8  # the largest ratio of two successive mesh moves that is extrapolated
MAX_SWING = 4.0  # the largest factor of a move that reverses the one before and is extrapolated
RESONANCES = ("resonance_1_1", "resonance_1_2")  # where a Neimark–Sacker curve ends
# The arclength metric weighs the states as much as the parameters along the start's tangent:
# with the parameters scaled by their ranges the states' part can be small (the soft coupling's
# fold curve in k0 from 1580 N m/rad: 1/1143 of the parameters'), and near a cusp, where the
# parameters stand still while the state runs from one fold to the other, a hyperplane normal to
# a parameter-dominated tangent cuts both folds.
MAX_STATE_WEIGHT = 1e4


@dataclass
class FoldPoint:
    """A converged point of a fold curve in scaled unknowns on its mesh: ``u`` = (u1, u2) (and
    theta [rad] on a Neimark–Sacker curve), the
    borders ``b``, ``c`` (the left and right null vectors of G_w there on the borders' entries,
    normalized), its orbit (None for a
    point restored from a checkpoint) and the normal form's quadratic coefficient."""

    w: np.ndarray
    u: np.ndarray
    mesh: np.ndarray
    b: np.ndarray
    c: np.ndarray
    colloc: PeriodicCollocation
    orbit: PeriodicOrbit | None = None
    quadratic: float = math.nan

    def w_on(self, mesh: np.ndarray) -> np.ndarray:
        return resampled(self.colloc.scheme, self.w, self.mesh, mesh)


def secant(a: FoldPoint, b: FoldPoint, state_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit secant from a to b on b's mesh (arclength metric: tracked states, their mean square
    weighted by ``state_weight``, u1, u2)."""
    norm = distance(a, b, state_weight)
    return (b.w - a.w_on(b.mesh)) / norm, (b.u - a.u) / norm


def distance(a: FoldPoint, b: FoldPoint, state_weight: float) -> float:
    d_w = (b.w - a.w_on(b.mesh))[tracked(b.colloc)]
    return math.sqrt(state_weight * float(d_w @ d_w) / d_w.size + float((b.u - a.u) @ (b.u - a.u)))


def balanced_weight(tangent: tuple[np.ndarray, np.ndarray], colloc: PeriodicCollocation) -> float:
    """The weight of the states' mean square that gives the states and the parameters equal parts
    of ``tangent`` (the u part: both parameters, and theta on a Neimark–Sacker curve), between 1
    and ``MAX_STATE_WEIGHT``."""
    t_w = tangent[0][tracked(colloc)]
    states, parameters = float(t_w @ t_w) / t_w.size, float(tangent[1] @ tangent[1])
    return float(np.clip(parameters / max(states, 1e-300), 1.0, MAX_STATE_WEIGHT))


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x)


def fold_stable(orbit: PeriodicOrbit, critical: complex = 1.0) -> bool:
    """Stability of a fold (``critical`` +1), period-doubling (-1) or Neimark–Sacker
    (``exp(i theta)``) orbit: every multiplier but the one nearest ``critical`` (and, for a
    complex one, the one nearest its conjugate) inside the unit circle."""
    m = np.asarray(orbit.floquet_multipliers)
    for mu in (critical, np.conj(critical)) if np.imag(critical) != 0 else (critical,):
        m = np.delete(m, np.argmin(np.abs(m - mu)))
    return bool(np.all(np.abs(m) < 1.0))


def settled_mesh(mesh: np.ndarray, move: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """The mesh the passes settle on, extrapolated from the last one ``mesh`` and its two last
    moves (``move`` onto it, ``previous`` before; None: ``mesh`` itself): each pass moves the
    kinks by a near-constant factor r of the pass before (0.57 on the soft coupling's fold curve
    in zeta0; -0.65 to -1.4, the kinks swinging back and forth, on its fold of the lower strand
    in k0 at 1235-1250 N m/rad), so the remaining moves add up to ``move`` r / (1 - r) (Aitken;
    for r <= -1, where the swings grow, the fixed point they swing about). Only for
    ``-MAX_SWING`` <= r <= ``SETTLE_RATIO`` and a mesh that stays increasing."""
    if previous is None:
        return mesh
    r = float(move @ previous) / max(float(previous @ previous), 1e-300)
    if not -MAX_SWING <= r <= SETTLE_RATIO or r == 0.0:
        return mesh
    settled = mesh + move * (r / (1.0 - r))
    return settled if bool(np.all(np.diff(settled) > 0)) else mesh


def critical_multiplier(kind: str, u: np.ndarray) -> complex:
    """The critical multiplier of a curve point of ``kind`` at ``u``: +1, -1 or ``exp(i theta)``."""
    if kind == "neimark_sacker":
        return complex(math.cos(u[2]), math.sin(u[2]))
    return 1.0 if kind == "fold" else -1.0


class FoldTracer:
    """One fold-curve run (``kind`` period_doubling or neimark_sacker: such a curve): the two
    parameters' directions, the scaling, the corrector."""

    def __init__(self, model: EngineModel, key: str, start: float, stop: float, key2: str, start2: float, stop2: float,
                 kind: str = "fold"):
        self.tracer = Tracer(model, key, start, stop)  # the scaling and the branch's parameter scale
        self.model, self.steady = model, self.tracer.steady
        self.key, self.key2 = key, key2
        self.i1, self.i2 = model.parameter_index(key), model.parameter_index(key2)
        self.start2, self.stop2 = float(start2), float(stop2)
        self.kind, self.flip = kind, kind == "period_doubling"
        columns = (self.i1, self.i2)
        self.system = neimark_sacker_system(self.steady, columns) if kind == "neimark_sacker" else \
            fold_system(self.steady, columns, self.flip)
        # a flexible engine's folds: the kinks of the mesh are unknowns (see kink_fold_system)
        self.kinks = kink_fold_system(self.steady, columns) if kind == "fold" and model.kind == "flexible" else None
        self.p_base = self.tracer.p_base.copy()
        self.p_base[self.i2] = self.start2
        self.e1 = self.tracer.e
        self.e2 = np.zeros(len(model.p0))
        self.e2[self.i2] = self.stop2 - self.start2
        self.state_weight = 1.0  # set from the start's tangent (balanced_weight)
        self.turn_scale = 0.0  # |u2 part| of the start's tangent (mesh_tolerance)

    def mesh_tolerance(self, tangent: tuple[np.ndarray, np.ndarray]) -> float:
        """[rad] The last mesh move that ends the passes of a step along ``tangent``:
        ``MESH_SETTLED`` where the curve turns in u2 (its u2 part below ``TURNING`` times the
        start's), else the steady solver's ``periodic.MESH_TOLERANCE``."""
        return MESH_SETTLED if abs(float(tangent[1][1])) < TURNING * self.turn_scale else periodic.MESH_TOLERANCE

    def values(self, u: np.ndarray) -> tuple[float, float]:
        """(param, param2) at u."""
        return self.tracer.value(float(u[0])), self.start2 + (self.stop2 - self.start2) * float(u[1])

    def u2(self, value2: float) -> float:
        return (value2 - self.start2) / (self.stop2 - self.start2)

    def frame(self, mesh, b, c, pred_w, pred_u, t_w, t_u) -> Frame:
        return Frame(p_base=self.p_base, e1=self.e1, e2=self.e2, scale=self.tracer.scale, offset=self.tracer.offset,
                     mesh=np.asarray(mesh), b=b, c=c, w_pred=pred_w, u_pred=np.asarray(pred_u, dtype=float),
                     t_w=t_w, t_u=np.asarray(t_u, dtype=float), state_weight=self.state_weight)

    def refine_borders(self, w: np.ndarray, u: np.ndarray, mesh: np.ndarray, b: np.ndarray, c: np.ndarray,
                       passes: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """Borders closer to the null vectors of G_w at (w, u): inverse iteration by the bordered
        system (its solutions v, psi are G_w^-1 b and G_w^-T c up to a factor)."""
        zero = np.zeros(u.size)
        placed = None
        if self.kinks is not None:
            placed, (w,) = self.placed(w, u, mesh, (w,))
            mesh = placed.mesh
        for _ in range(passes):
            frame = self.frame(mesh, b, c, w, u, w * 0, zero)
            ev = self.system.evaluate(np.concatenate([w, u]), frame) if placed is None else \
                self.kinks.evaluate(self.kinks.start(w, u, placed), frame, placed)
            b, c = self.borders(ev)
        return b, c

    def placed(self, w: np.ndarray, u: np.ndarray, mesh: np.ndarray, carried: tuple[np.ndarray, ...]
               ) -> tuple[PlacedKinks, list[np.ndarray]]:
        """The mesh through the kinks of the solution (w, u) on ``mesh`` and the vectors
        ``carried`` (on ``mesh``) resampled onto it."""
        p_nlp = self.steady.layout.pack(self.p_base + self.e1 * u[0] + self.e2 * u[1], self.tracer.scale,
                                        self.tracer.offset, mesh)
        y_nodes = self.steady.node_values(w, p_nlp)
        profile = Profile.collocated(self.steady.colloc.scheme, y_nodes.ravel(), mesh)
        kink_mesh = self.steady.kink_mesh
        placed = kink_mesh.placed(kink_mesh.kink_positions(profile.twists))
        return placed, [resampled(self.steady.colloc.scheme, x, mesh, placed.mesh) for x in carried]

    def borders(self, ev) -> tuple[np.ndarray, np.ndarray]:
        """The borders (b, c) from the bordered solutions of an evaluation: psi and v on the
        borders' entries, normalized."""
        return _unit(ev.psi[self.system.b_rows]), _unit(ev.v[self.system.c_cols])

    def correct(self, start_w, start_u, pred_w, pred_u, t_w, t_u, mesh, b, c,
                tolerance: float = MESH_SETTLED) -> tuple[FoldPoint, int] | None:
        """Solve the fold system from (start_w, start_u) on ``mesh``, then (flexible) on the mesh
        through the new kinks until they settle (at most ``MESH_PASSES`` solves), each time from
        the last solution moved onto it (a move on which Newton fails is halved, up to
        ``MESH_HALVINGS`` times, then the point stays on the last mesh); the point (its borders
        updated) and the Newton iterations of the first solve (the correction; the step control
        follows them)."""
        if self.kinks is not None:
            return self.correct_kinks(start_w, start_u, pred_w, pred_u, t_w, t_u, mesh, b, c)
        steady, scheme = self.steady, self.steady.colloc.scheme
        floor = 100 * steady.residual_floor
        iterations, n, move = 0, steady.colloc.n_unknowns, None
        passes = MESH_PASSES if self.model.kind == "flexible" else 1
        halvings, k, z, frame, last = 0, 0, None, None, (mesh, start_w, pred_w, t_w)
        while k < passes:
            frame_k = self.frame(mesh, b, c, pred_w, pred_u, t_w, t_u)
            result = self.system.correct(np.concatenate([start_w, start_u]), frame_k, floor)
            if result is None and k == 0:
                return None
            if result is None:  # Newton fails on the moved mesh: move it half as far from the last one
                if halvings == MESH_HALVINGS:
                    mesh, ev = last[0], self.system.evaluate(z, frame)  # (the failed passes reused the buffers)
                    break
                halvings += 1
                mesh = 0.5 * (last[0] + mesh)
                start_w, pred_w, t_w = (resampled(scheme, x, last[0], mesh) for x in last[1:])
                continue
            frame, (z, ev, its) = frame_k, result
            iterations = its if k == 0 else iterations
            w, u = z[:n], z[n:]
            p = frame.parameters(u)
            p_nlp = steady.layout.pack(p, frame.scale, frame.offset, mesh)
            y_nodes = steady.node_values(w, p_nlp)
            if not bool(np.all(y_nodes[:, -1] > 0)):
                return None
            new_mesh = steady.moved_mesh(y_nodes.ravel(), mesh, tolerance) if k < passes - 1 else None
            if new_mesh is None:
                break
            move, new_mesh = new_mesh - mesh, settled_mesh(new_mesh, new_mesh - mesh, move)
            last = (mesh, w, pred_w, t_w)
            start_w, start_u = resampled(scheme, w, mesh, new_mesh), u
            pred_w, t_w = (resampled(scheme, x, mesh, new_mesh) for x in (pred_w, t_w))
            mesh, k = new_mesh, k + 1
        if ev.psi is None:  # psi (the new border b) and the quadratic coefficient at the point
            ev = self.system.evaluate(z, frame)
        return self.fold_point(w, u, mesh, ev, frame, iterations)

    def correct_kinks(self, start_w, start_u, pred_w, pred_u, t_w, t_u, mesh, b, c) -> tuple[FoldPoint, int] | None:
        """:meth:`correct` on a flexible engine's fold: Newton's method on the system with the
        kinks as unknowns, from the mesh through the kinks of (start_w, start_u)."""
        steady = self.steady
        n = steady.colloc.n_unknowns
        p_nlp = steady.layout.pack(self.p_base + self.e1 * start_u[0] + self.e2 * start_u[1], self.tracer.scale,
                                   self.tracer.offset, mesh)
        if not bool(np.all(steady.node_values(start_w, p_nlp)[:, -1] > 0)):
            return None
        placed, (start_w, pred_w, t_w) = self.placed(start_w, start_u, mesh, (start_w, pred_w, t_w))
        frame = self.frame(placed.mesh, b, c, pred_w, pred_u, t_w, t_u)
        floor = 100 * steady.residual_floor
        result = self.kinks.correct(self.kinks.start(start_w, start_u, placed), frame, placed, floor)
        if result is None:  # (from a point off the fold) onto the fold on this mesh first, then free the kinks
            fixed = self.system.correct(np.concatenate([start_w, start_u]), frame, floor)
            if fixed is None:
                return None
            z = fixed[0]
            placed, (w, pred_w, t_w) = self.placed(z[:n], z[n:], placed.mesh, (z[:n], pred_w, t_w))
            frame = self.frame(placed.mesh, b, c, pred_w, pred_u, t_w, t_u)
            result = self.kinks.correct(self.kinks.start(w, z[n:], placed), frame, placed, floor)
            if result is None:
                return None
        z, ev, iterations = result
        d = placed.index.size
        mesh = self.kinks.mesh(z[n:n + d], placed)
        if ev.psi is None:
            ev = self.kinks.evaluate(z, frame, placed)
        frame = replace(frame, mesh=mesh)
        return self.fold_point(z[:n], z[n + d:], mesh, ev, frame, iterations)

    def fold_point(self, w, u, mesh, ev, frame: Frame, iterations: int) -> tuple[FoldPoint, int]:
        """The point (w, u) on ``mesh`` with its borders and orbit from the evaluation ``ev`` there."""
        steady = self.steady
        p = frame.parameters(u)
        p_nlp = steady.layout.pack(p, frame.scale, frame.offset, mesh)
        y_nodes = steady.node_values(w, p_nlp)
        b, c = self.borders(ev)
        sol = MeshSolution(w=w, p_nlp=p_nlp, y_nodes=y_nodes.ravel(), residual=float(np.max(np.abs(ev.residual))),
                           converged=True, status="Newton converged", iterations=iterations, period=ev.system.period,
                           blocks=(ev.system.j_res, ev.system.j_end))
        orbit = periodic.periodic_orbit(self.model, steady, p, mesh, sol, iterations, 0.0, outputs=False)
        return FoldPoint(w=w, u=u, mesh=mesh, b=b, c=c, colloc=steady.colloc, orbit=orbit, quadratic=ev.quadratic), iterations

    def tangent(self, point: FoldPoint, along: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Unit tangent of the fold curve at ``point``, oriented along ``along`` = (t_w, t_u)."""
        if self.kinks is not None:
            placed, (w, t_w) = self.placed(point.w, point.u, point.mesh, (point.w, along[0]))
            frame = self.frame(placed.mesh, point.b, point.c, w, point.u, t_w, along[1])
            return self.kinks.tangent(self.kinks.start(w, point.u, placed), frame, placed)
        frame = self.frame(point.mesh, point.b, point.c, point.w, point.u, *along)
        return self.system.tangent(np.concatenate([point.w, point.u]), frame)

    def step(self, prev: FoldPoint, tangent, ds: float, mesh_rate: np.ndarray | None = None,
             tolerance: float = MESH_SETTLED) -> tuple[FoldPoint, int, float] | None:
        """Predict along ``tangent`` by ``ds`` and correct: the point, Newton's iterations and the
        corrector's move from the predictor in units of ``ds``. With ``mesh_rate`` (the mesh's
        change per unit arclength, from the last two points) the corrector starts on the mesh
        predicted with it, where that stays increasing: the passes then start near the kinks.
        ``tolerance`` [rad]: the last mesh move that ends the passes."""
        t_w, t_u = tangent
        pred_w, pred_u = prev.w + ds * t_w, prev.u + ds * t_u
        mesh = prev.mesh
        if mesh_rate is not None and bool(np.all(np.diff(prev.mesh + ds * mesh_rate) > 0)):
            mesh = prev.mesh + ds * mesh_rate
            scheme = self.steady.colloc.scheme
            pred_w, t_w = (resampled(scheme, x, prev.mesh, mesh) for x in (pred_w, t_w))
        result = self.correct(pred_w, pred_u, pred_w, pred_u, t_w, t_u, mesh, prev.b, prev.c, tolerance)
        if result is None:
            return None
        point, iterations = result
        predictor = FoldPoint(w=pred_w, u=pred_u, mesh=mesh, b=prev.b, c=prev.c, colloc=prev.colloc)
        return point, iterations, distance(predictor, point, self.state_weight) / ds

    def at_value2(self, point: FoldPoint, u2: float) -> FoldPoint | None:
        """The fold at the second parameter's scaled value ``u2``, from ``point`` (hyperplane u2 = const)."""
        u = point.u.copy()
        u[1] = u2
        result = self.correct(point.w, u, point.w, u, np.zeros_like(point.w), np.eye(u.size)[1], point.mesh, point.b,
                              point.c)
        return None if result is None else result[0]


@single_threaded
def continue_special_point(
    config: Config | EngineModel,
    branch: Branch | str | Path,
    point: int,
    param2: str,
    start2: float,
    stop2: float,
    *,
    parameters: dict[str, float] | None = None,
    max_points: int = 200,
    ds: float | None = None,
    ds_min: float | None = None,
    ds_max: float | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress: bool | None = None,
    on_failure: str = "raise",
) -> FoldCurve:
    """Continue a fold, a period doubling or a Neimark–Sacker point of a one-parameter branch in a
    second parameter (the fold, period-doubling or Neimark–Sacker curve).

    Parameters
    ----------
    config
        The validated config or built model the branch was computed with.
    branch
        A :class:`~enginedyn.results.Branch` (from :func:`~enginedyn.continuation`) or the path
        of its JSON (``enginedyn sweep --json``).
    point
        The fold, period doubling or Neimark–Sacker point to continue: its 1-based index in
        ``branch.special_points``.
    param2
        Dotted config key of the second parameter (a model parameter other than the branch's).
    start2, stop2
        Range of the second parameter [SI units of the key]; its config value (that of the
        branch) must lie in it. The curve starts there and runs towards ``stop2``.
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (as for the branch).
    max_points
        Upper bound on the number of points of the curve.
    ds, ds_min, ds_max
        Arclength steps in the scaled metric (each parameter scaled by its range); defaults
        0.02, 1e-5, 0.1.
    checkpoint, resume
        Write the curve after every point to ``checkpoint`` (JSON + NPZ, atomic); with
        ``resume`` continue from it.
    progress
        Show a progress bar (default: when the output is a terminal).
    on_failure
        When the special point cannot be re-solved at the start: ``"raise"`` :class:`ConvergenceError`,
        ``"warn"`` or ``"ignore"``, then return the empty curve (its ``end`` says why).

    Returns
    -------
    FoldCurve
        Points (value, value2, mean_speed, stable, quadratic_coefficient (folds), angle
        (Neimark–Sacker: the pair's argument [rad]), multipliers) in curve order, special points
        (cusp, fold_flip, resonance_1_2, resonance_1_1, fold_neimark_sacker) and ``kind`` (fold,
        period_doubling or neimark_sacker). A Neimark–Sacker curve ends at a 1:1 or 1:2 resonance.
    """
    from tqdm import tqdm

    check_failure_policy(on_failure)
    branch = load_branch(branch)
    fold = special_point(branch, point, ("fold", "period_doubling", "neimark_sacker"))
    model = config if isinstance(config, EngineModel) else build_model(config)
    if parameters:
        model = replace(model, p0=model.parameters(parameters))
    for key in (branch.parameter, param2):
        if key not in model.parameter_names:
            raise InputError(f"{key!r}: not a numeric parameter of this model; one of: {', '.join(model.parameter_names)}")
    if param2 == branch.parameter:
        raise InputError(f"param2 {param2!r}: the branch's own parameter; a second one is needed")
    if not (math.isfinite(start2) and math.isfinite(stop2)) or start2 == stop2:
        raise InputError(f"start2/stop2: need two different finite values, got {start2!r}, {stop2!r}")
    value2 = float(model.p0[model.parameter_index(param2)])
    if not min(start2, stop2) <= value2 <= max(start2, stop2):
        raise InputError(f"start2/stop2: the branch's {param2} = {value2:g} lies outside {start2:g} .. {stop2:g}")
    ds_max = 0.1 if ds_max is None else ds_max
    control = StepControl(step=min(0.02 if ds is None else ds, ds_max), ds_min=1e-5 if ds_min is None else ds_min,
                          ds_max=ds_max)
    ft = FoldTracer(model, branch.parameter, branch.start, branch.stop, param2, start2, stop2, kind=fold.type)
    curve = FoldCurve(parameter=branch.parameter, start=branch.start, stop=branch.stop, config_name=model.config.name,
                      kind=fold.type,
                      model=model.kind, parameter2=param2, start2=float(start2), stop2=float(stop2))
    t0 = time.perf_counter()
    points: list[FoldPoint] = []
    if resume and checkpoint is not None and Path(checkpoint).exists():
        curve, points, control.step = _load(checkpoint, ft, curve, control.step)
    if not points:
        first = _start(ft, branch, fold, value2)
        if isinstance(first, str):
            curve.end = first
            return apply_failure_policy(curve, on_failure, first)
        _record(curve, ft, first)
        tangent = ft.tangent(first, (np.zeros_like(first.w), np.eye(first.u.size)[1]))  # towards stop2
        ft.state_weight = balanced_weight(tangent, ft.steady.colloc)
        tangent = ft.tangent(first, tangent)
        ft.turn_scale = abs(float(tangent[1][1]))
        result = ft.step(first, tangent, control.step / 2)
        points = [first] + ([result[0]] if result is not None else [])
        if result is not None:
            _record(curve, ft, result[0])
        _save(checkpoint, curve, points, ft, control.step)
    bar = tqdm(total=max_points, initial=len(curve.points), desc="sweep2", unit="pt",
               disable=(None if progress is None else not progress), leave=False)
    exact = False
    try:
        while len(curve.points) < max_points and len(points) >= 2:
            a, b = points[-2], points[-1]
            weight = ft.state_weight
            # (on a kink-following mesh the tangent of the system on one mesh is not the curve's:
            # the mesh moves with the state; only the secant of two settled points follows it)
            tangent = secant(a, b, weight)
            if exact and ft.model.kind != "flexible":
                tangent = ft.tangent(b, tangent)
            result = ft.step(b, tangent, control.step, mesh_rate=(b.mesh - a.mesh) / distance(a, b, weight),
                             tolerance=ft.mesh_tolerance(tangent))
            if result is None:
                if not control.halve():
                    curve.end = f"corrector failed at {ft.key2} = {ft.values(b.u)[1]:.6g} (step below ds_min)"
                    break
                continue
            c, iterations, move = result
            if move > MAX_MOVE and control.step <= control.ds_min:  # off the curve even at the shortest step
                curve.end = (f"corrector failed at {ft.key2} = {ft.values(b.u)[1]:.6g} (the point at ds_min lies "
                             f"{move:.3g} steps off its predictor)")
                break
            exact = control.rejects(move, 0.0)
            if exact:
                continue
            if c.u[1] > 1.0 or c.u[1] < 0.0:  # passed an end of the range: land exactly on it
                end = ft.at_value2(c, 1.0 if c.u[1] > 1.0 else 0.0)
                c = end if end is not None else c
            if ft.kind == "fold" and (c.u[1] - b.u[1]) * (b.u[1] - a.u[1]) < 0:
                curve.special_points.append(_cusp(ft, a, b, c))
            found = codimension_two(ft, b, c)
            curve.special_points.extend(found)
            resonance = [s for s in found if s.type in RESONANCES]
            if resonance:  # the curve comes back with the conjugate pair: it ends here
                curve.end = f"{resonance[0].type} at {ft.key2} = {resonance[0].value2:.6g}"
                break
            points.append(c)
            _record(curve, ft, c)
            bar.update(1)
            control.adapt(iterations, move)
            _save(checkpoint, curve, points[-2:], ft, control.step)
            if c.u[1] >= 1.0 or c.u[1] <= 0.0 and tangent[1][1] < 0:
                curve.end = "reached stop2" if c.u[1] >= 1.0 else "returned to start2"
                break
    finally:
        bar.close()
    curve.wall_time = time.perf_counter() - t0
    _save(checkpoint, curve, points[-2:], ft, control.step)
    return curve


def load_branch(branch: Branch | str | Path) -> Branch:
    """The branch itself, or the one in a branch JSON (``enginedyn sweep --json``)."""
    if isinstance(branch, Branch):
        return branch
    path = Path(branch)
    if not path.is_file():
        raise InputError(f"branch: no such file {path}")
    try:
        return Branch.load(path)
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"branch: {path} is not a branch JSON of enginedyn sweep ({exc})") from None


def special_point(branch: Branch, point: int, types: tuple[str, ...]) -> SpecialPoint:
    """The branch's special point ``point`` (from 1), which must be of one of ``types``."""
    found = branch.special_points
    if not isinstance(point, (int, np.integer)) or not 1 <= point <= len(found):
        raise InputError(f"point {point!r}: the branch has {len(found)} special point(s), numbered from 1")
    chosen = found[point - 1]
    if chosen.type not in types:
        names = " or ".join(t.replace("_", " ") for t in types)
        raise InputError(f"point {point}: a {chosen.type}, not a {names}; those are "
                         f"{[k + 1 for k, s in enumerate(found) if s.type in types] or 'none'}")
    return chosen


def _start(ft: FoldTracer, branch: Branch, fold: SpecialPoint, value2: float) -> FoldPoint | str:
    """The fold re-solved at the branch's second parameter, by Newton's method on the fold system
    at fixed u2 from the branch point nearest the fold: its steady state from uniform rotation
    at its mean speed or, when that lands elsewhere, its orbit by tracing the branch again up to
    it (:func:`_retraced`), then solved again from the point found. A message when both fail."""
    if not branch.points:
        return "the branch has no points"
    values = np.array([p["value"] for p in branch.points])
    speeds = np.array([p["mean_speed"] for p in branch.points])
    span_v, span_s = max(np.ptp(values), 1e-300), max(np.ptp(speeds), 1e-300)
    index = int(np.argmin(((values - fold.value) / span_v) ** 2 + ((speeds - fold.mean_speed) / span_s) ** 2))
    near = branch.points[index]
    tracer, colloc = ft.tracer, ft.steady.colloc
    u1 = (near["value"] - tracer.start) / tracer.lam_scale
    orbit = steady_near(ft.model, ft.key, near["value"], near["mean_speed"])
    if orbit is None:
        orbit = _retraced(ft, branch, index)
    where = f"{ft.key} = {near['value']:.6g}, {near['mean_speed']:.6g} rad/s"
    if orbit is None:
        return f"the branch point nearest the fold ({where}) could not be re-solved"
    pt = tracer.point_from_orbit(orbit, u1)
    u = np.array([u1, ft.u2(value2)])
    ny = colloc.ny
    uniform = np.full(ny, ny ** -0.5)
    if ft.kind == "neimark_sacker":  # theta: the argument of the pair nearest the unit circle
        m = np.array([complex(*z) for z in near["floquet_multipliers"]])
        pairs = m[m.imag > 1e-9 * np.abs(m)]
        if pairs.size == 0:
            return f"the branch point nearest the Neimark–Sacker point ({where}) has no complex multipliers"
        u = np.append(u, np.angle(pairs[np.argmin(np.abs(np.abs(pairs) - 1.0))]))
        uniform = uniform.astype(complex)
    b, c = ft.refine_borders(pt.w, u, pt.mesh, uniform, uniform, passes=3 if ft.kind != "neimark_sacker" else 6)
    first = ft.at_value2(FoldPoint(w=pt.w, u=u, mesh=pt.mesh, b=b, c=c, colloc=colloc), u[1])
    if first is None:
        return f"the fold system did not converge from the branch point nearest the fold ({where})"
    # once more from there: from the branch point the passes may stop before the kinks settle (a
    # Neimark-Sacker start of the low-damping soft coupling: 12 passes each 0.6-0.8 times the one
    # before, the point 3.2 Pa off the settled one); from the point they settle in a few
    again = ft.at_value2(first, first.u[1])
    return first if again is None else again


def steady_near(model: EngineModel, key: str, value: float, mean_speed: float) -> PeriodicOrbit | None:
    """The steady state at ``key`` = ``value`` from uniform rotation at ``mean_speed`` [rad/s]
    (a branch point's), if it converges there to within ``START_SPEED_MATCH``; else None."""
    steady = periodic.steady_solver(model)
    colloc = steady.colloc
    state = periodic.uniform_rotation(model, model.parameters({key: value}), mean_speed)
    guess = WarmStart(mesh=steady.kink_mesh.mesh(None), degree=colloc.degree,
                      node_values=np.broadcast_to(state, (colloc.intervals, colloc.degree + 1, colloc.ny)).copy())
    orbit = periodic.steady_state(model, parameters={key: value}, guess=guess, on_failure="ignore")
    if not orbit.converged or abs(orbit.mean_speed / mean_speed - 1.0) > START_SPEED_MATCH:
        return None
    return orbit


def _retraced(ft: FoldTracer, branch: Branch, index: int) -> WarmStart | None:
    """The polynomials of the branch's point ``index``, by running its continuation again up to
    that point (the checkpoint holds the last point); None when the new run does not reach the
    same point (a branch run with other step options)."""
    from .continuation import continuation

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "branch.json"
        again = continuation(ft.model, branch.parameter, branch.start, branch.stop, max_points=index + 1, locate=False,
                             checkpoint=path, progress=False, on_failure="ignore")
        want = branch.points[index]
        if len(again.points) != index + 1 or not math.isclose(again.points[-1]["value"], want["value"], rel_tol=1e-6) \
                or not math.isclose(again.points[-1]["mean_speed"], want["mean_speed"], rel_tol=1e-6):
            return None
        with np.load(state_path(path)) as z:
            last = 1 if "w1" in z.files else 0
            return WarmStart(mesh=z[f"mesh{last}"], node_values=z[f"nodes{last}"], degree=ft.steady.colloc.degree)


def _record(curve: FoldCurve, ft: FoldTracer, point: FoldPoint) -> None:
    value, value2 = ft.values(point.u)
    critical = critical_multiplier(ft.kind, point.u)
    extra = {"value2": value2, "stable": fold_stable(point.orbit, critical),
             "quadratic_coefficient": point.quadratic if ft.kind == "fold" else math.nan}
    if ft.kind == "neimark_sacker":
        extra["angle"] = abs(float(np.angle(critical)))
    curve.add_point(point.orbit, value, extra)


def _cusp(ft: FoldTracer, a: FoldPoint, b: FoldPoint, c: FoldPoint) -> SpecialPoint:
    """The turn of the second parameter near b (:func:`.special_points.locate_turn`, new points by
    arclength steps from b along the secant a -> b)."""
    weight = ft.state_weight
    tangent = secant(a, b, weight)

    def step(s: float) -> FoldPoint | None:
        result = ft.step(b, tangent, s) if s != 0.0 else (b,)  # (settled to MESH_SETTLED)
        return None if result is None else result[0]

    best = locate_turn([(-distance(a, b, weight), a), (0.0, b), (distance(b, c, weight), c)], step, lambda q: float(q.u[1]),
                       lambda u2: ft.values(np.array([0.0, u2]))[1])
    value, value2 = ft.values(best.u)
    orbit = best.orbit if best.orbit is not None else c.orbit
    return SpecialPoint("cusp", value, orbit.mean_speed,
                        f"{ft.key2} turns at {value2:.9g}; quadratic coefficient {a.quadratic:+.3g} before, "
                        f"{c.quadratic:+.3g} after", value2=value2)


def codimension_two(ft: FoldTracer, b: FoldPoint, c: FoldPoint) -> list[SpecialPoint]:
    """The codimension-two points between the curve points b and c
    (:func:`.special_points.codimension_two_tests`; on a Neimark–Sacker curve fold_neimark_sacker
    where a real multiplier passes +1 (-det(I - M), to which the pair adds a positive factor),
    and resonance_1_1 / resonance_1_2 where sin(theta) changes sign with cos(theta) positive /
    negative): where a test function changes sign, at the
    root of its linear interpolation in (value, value2, mean_speed), i.e. to the step size."""
    if b.orbit is None or c.orbit is None:  # a point restored from a checkpoint
        return []
    found = []
    if ft.kind == "neimark_sacker":
        tests = {"fold_neimark_sacker": lambda q: float(-np.real(np.prod(1.0 - np.asarray(q.orbit.floquet_multipliers)))),
                 "resonance": lambda q: math.sin(q.u[2])}
    else:
        tests = {kind: lambda q, test=test: test(np.asarray(q.orbit.floquet_multipliers))
                 for kind, test in codimension_two_tests(-1.0 if ft.flip else 1.0).items()}
    for kind, test in tests.items():
        f_b, f_c = test(b), test(c)
        if not f_b * f_c < 0:
            continue
        x = f_b / (f_b - f_c)
        if kind == "resonance":  # the pair's angle through 0 or pi
            kind = "resonance_1_1" if math.cos(b.u[2]) + x * (math.cos(c.u[2]) - math.cos(b.u[2])) > 0 else "resonance_1_2"
        (v_b, v2_b), (v_c, v2_c) = ft.values(b.u), ft.values(c.u)
        speed = b.orbit.mean_speed + x * (c.orbit.mean_speed - b.orbit.mean_speed)
        found.append(SpecialPoint(kind, v_b + x * (v_c - v_b), speed,
                                  f"between curve points at {ft.key2} = {v2_b:.9g} and {v2_c:.9g} "
                                  "(linear interpolation of its test function)", value2=v2_b + x * (v2_c - v2_b)))
    return found


def _save(path, curve: FoldCurve, last: list[FoldPoint], ft: FoldTracer, step: float) -> None:
    """The curve to ``path`` and the last two points beside it (atomic; nothing without a path)."""
    if path is None:
        return
    curve.save(path)
    arrays = {"scale": ft.tracer.scale, "offset": ft.tracer.offset, "step": np.array(step),
              "state_weight": np.array(ft.state_weight), "turn_scale": np.array(ft.turn_scale)}
    for i, pt in enumerate(last[-2:]):
        arrays |= {f"w{i}": pt.w, f"u{i}": pt.u, f"mesh{i}": pt.mesh, f"b{i}": pt.b, f"c{i}": pt.c}
    write_npz(state_path(path), arrays)


def _load(path, ft: FoldTracer, curve: FoldCurve, step: float) -> tuple[FoldCurve, list[FoldPoint], float]:
    """The curve and its last two points of a checkpoint written by :func:`_save` for the same run."""
    path = Path(path)
    saved = FoldCurve.load(path)
    same = (saved.parameter, saved.start, saved.stop, saved.parameter2, saved.start2, saved.stop2, saved.kind)
    if same != (curve.parameter, curve.start, curve.stop, curve.parameter2, curve.start2, curve.stop2, curve.kind):
        raise InputError(f"resume: {path} holds a {saved.kind} curve in {saved.parameter2} from {saved.start2:g} to "
                         f"{saved.stop2:g} of a branch in {saved.parameter}, not this one")
    state = state_path(path)
    if not state.exists():
        return saved, [], step
    with np.load(state) as z:
        ft.tracer.scale, ft.tracer.offset = z["scale"], z["offset"]
        ft.state_weight = float(z["state_weight"]) if "state_weight" in z.files else 1.0
        ft.turn_scale = float(z["turn_scale"]) if "turn_scale" in z.files else 0.0
        points = [FoldPoint(w=z[f"w{i}"], u=z[f"u{i}"], mesh=z[f"mesh{i}"], b=z[f"b{i}"], c=z[f"c{i}"],
                            colloc=ft.steady.colloc) for i in range(2) if f"w{i}" in z.files]
        return saved, points, float(z["step"])
