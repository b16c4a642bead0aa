"""Branches of periodic steady states by pseudo-arclength continuation in any config number.

The branch system (:mod:`.branch_system`) extends the steady-state collocation (same mesh,
same compiled interval functions) by the continuation parameter ``u`` and the arclength
condition; ``p = p_base + e u`` with ``e`` an NLP parameter, so any numeric config key can be
continued without rebuilding anything. Predictor: secant of the last two points, compared on
one mesh (the flexible mesh moves with the kinks); a corrector that moves more than half a step,
or a step that bends away from the branch's tangent at its end, is rejected and the step retried
shorter along the exact tangent; a fold ahead is crossed in a short step; the step size follows
the corrector's iterations and move (:mod:`.branch_tracer`). Every point is self-checked as a
steady state is (:mod:`.selfcheck`): the branch ends at one that fails, recorded as not
converged with the reason and a warning, and is not continued from it. Special points are located by
:mod:`.special_points`; checkpoints are written by :mod:`.branch_checkpoint`. With an error
tolerance the mesh size follows the discretization error (:mod:`.branch_mesh`): checked at the
first point, every ``CHECK_EVERY`` points, at the last and at every special point, which is
located on a mesh on which its own estimate holds.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import ConvergenceWarning, InputError, apply_failure_policy, check_failure_policy
from ..models import EngineModel, build_model
from ..results import Branch, PeriodicOrbit, SimulationResult, SpecialPoint
from .branch_checkpoint import load_checkpoint, save_checkpoint
from .branch_mesh import BranchMesh, tangent_on
from .branch_tracer import Point, StepControl, Tracer, fold_ahead, secant
from .mesh_error import resolved_tolerance
from .orbit import cycle_difference
from .selfcheck import check_orbit
from .sensitivity import OUTPUTS, select, sensitivity
from .special_points import closed_loop, is_branch_point, locate_crossing, locate_fold, stall_value, unstable

RESCALE_LIMIT = 3.0  # largest scaled unknown before the run is rescaled at the current point
STALL_RATIO = 0.2  # speed_min / mean_speed below which a lost branch counts as a stall


@single_threaded
def continuation(
    config: Config | EngineModel,
    param: str,
    start: float,
    stop: float,
    *,
    parameters: dict[str, float] | None = None,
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
    sensitivity_keys: Sequence[str] | str = "all",
    cycles: int = 1,
    first_points: Callable[[Tracer], list[Point]] | None = None,
    error_tolerance: float | None = None,
    on_failure: str = "raise",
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
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector for the whole branch
        (no rebuild); ``param`` itself runs from ``start`` to ``stop``.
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
        ``resume`` continue from it instead of starting again (a checkpoint that cannot be read:
        a warning and a fresh start; one of another sweep or engine: :class:`InputError`).
    progress
        Show a progress bar (default: when the output is a terminal).
    sensitivity_outputs, sensitivity_keys
        With outputs (e.g. ``"mean_speed"``), every point also holds ``sensitivity``
        {output: {key: d output / d key}} for the parameters ``sensitivity_keys``
        (see :func:`enginedyn.sensitivity`; derivatives for an increase of the key).
    cycles
        The orbits' period in engine cycles (2: over 1440 deg, from a ``guess`` over two cycles
        or ``first_points``).
    first_points
        ``tracer -> [a, b]``: the branch's first two points, instead of a steady solve at
        ``start`` and a step along the tangent (branch switching, :func:`~enginedyn.switch_branch`).
    error_tolerance
        Largest relative discretization error (as :func:`~enginedyn.steady_state`'s; default the
        config's ``solver.error_tolerance``, else no control): the interval count is doubled
        where the estimate fails and halved where it is far within, checked at the first point,
        every 10th, the last and every special point; those points carry
        ``discretization_error``, every point its mesh's ``intervals``.
    on_failure
        When there is no steady state at ``start`` to begin from: ``"raise"``
        :class:`ConvergenceError`, ``"warn"`` or ``"ignore"``, then return the empty branch
        (its ``end`` says why).

    Returns
    -------
    Branch
        Points (value, mean_speed, stable, speed_min, speed_max, twist_max, multipliers,
        ``converged`` and ``self_check`` as a steady result's) in branch order and special points
        (fold, period_doubling, neimark_sacker, stall; with an error tolerance each with its
        ``discretization_error`` and ``intervals``). A point that fails its self-check ends the
        branch (``end`` says why; a :class:`~enginedyn.errors.ConvergenceWarning`).
    """
    from tqdm import tqdm

    check_failure_policy(on_failure)
    model = config if isinstance(config, EngineModel) else build_model(config)
    if parameters:
        model = replace(model, p0=model.parameters(parameters))
    if param not in model.parameter_names:
        raise InputError(f"param {param!r}: not a numeric parameter of this model; one of: {', '.join(model.parameter_names)}")
    if not (math.isfinite(start) and math.isfinite(stop)) or start == stop:
        raise InputError(f"start/stop: need two different finite values, got {start!r}, {stop!r}")
    ds_max = 0.1 if ds_max is None else ds_max
    control = StepControl(step=min(0.02 if ds is None else ds, ds_max), ds_min=1e-5 if ds_min is None else ds_min,
                          ds_max=ds_max)
    error_tolerance = resolved_tolerance(error_tolerance, model.config.solver.error_tolerance)
    mesh = BranchMesh(error_tolerance) if error_tolerance is not None else None
    tracer = Tracer(model, param, start, stop, cycles)
    if sensitivity_outputs:  # validate the selection before the first solve
        sensitivity_outputs = select(sensitivity_outputs, OUTPUTS, "outputs")
        sensitivity_keys = select(sensitivity_keys, model.parameter_names, "sensitivity_keys")

    def record(orbit: PeriodicOrbit, value: float, check: dict | None = None) -> bool:
        """Append the point with its self-check (``check``: the summary of one done already);
        False, with a warning and the branch's end, when it fails the check."""
        check = check or check_orbit(model, tracer.steady, orbit).summary()
        extra = {"converged": check["passed"], "self_check": check}
        if mesh is not None:
            extra["intervals"] = orbit.intervals
            if orbit.discretization_error is not None:
                extra["discretization_error"] = orbit.discretization_error
        if cycles > 1:
            extra["cycle_difference"] = cycle_difference(orbit)
        if sensitivity_outputs and check["passed"]:
            sens = sensitivity(model, orbit=orbit, outputs=sensitivity_outputs, keys=sensitivity_keys,
                               parameters=orbit.parameters)
            extra["sensitivity"] = sens.derivatives
        branch.add_point(orbit, value, extra)
        if not check["passed"]:
            branch.end = f"self-check failed at {param} = {value:.6g} (point {len(branch.points)}): {check['reason']}"
            warnings.warn(f"the branch ends, not continued: {branch.end}", ConvergenceWarning, stacklevel=3)
        return check["passed"]

    branch = Branch(parameter=param, start=float(start), stop=float(stop), config_name=model.config.name, model=model.kind,
                    cycles=cycles)
    t0 = time.perf_counter()
    points: list[Point] = []
    loaded = load_checkpoint(checkpoint, tracer, control.step) if resume and checkpoint and Path(checkpoint).exists() else None
    if loaded is not None:
        branch, points, control.step = loaded
    if not points and first_points is not None:
        points = first_points(tracer)
        for point in points:
            record(point.orbit, tracer.value(point.u))
        save_checkpoint(checkpoint, branch, points, tracer, control.step)
    if not points:
        first = tracer.steady_at(start, guess, fallback=True)
        if not first.converged:
            branch.end = f"no steady state at {param} = {start:g} to start the branch from ({first.status})"
            return apply_failure_policy(branch, on_failure, branch.end)
        points = _first_points(tracer, first, control.step, record, mesh)
        save_checkpoint(checkpoint, branch, points, tracer, control.step)
    bar = tqdm(total=max_points, initial=len(branch.points), desc="sweep", unit="pt",
               disable=(None if progress is None else not progress), leave=False)
    special = _SpecialPointLog(branch, tracer, locate, mesh)
    exact = False  # predict along the exact tangent at b (after a rejected step) instead of the secant
    try:
        while len(branch.points) < max_points and len(points) >= 2:
            a, b = _rescaled(tracer, points)
            if b.u >= 1.0 or b.u < -1e-9 and len(points) > 2:
                break
            tangent = secant(a, b) if not exact else tracer.tangent(b, along=secant(a, b), condensed=b.condensed)
            result = tracer.step(b, tangent, control.step, with_bend=True)
            if result is None:
                if not control.halve():
                    branch.end = _lost(branch, tracer, b)
                    break
                continue
            c, iterations, move, bent = result
            exact = control.rejects(move, bent)  # retried shorter, along the exact tangent
            if exact:
                continue
            if c.u > 1.0:  # passed the end: land exactly on stop
                end = tracer.steady_at(stop, b.orbit)
                if end.converged:
                    c = tracer.point_from_orbit(end, 1.0)
            if mesh is not None and (len(branch.points) % mesh.every == 0 or c.u >= 1.0 or special.ahead(a, b, c)):
                (a, b, c), tangent = _settled(mesh, tracer, a, b, c, tangent)
                points[-2:] = [a, b]
            bar.update(1)
            if not record(c.orbit, tracer.value(c.u)):
                break
            a, b, c, tangent = special.check(a, b, c, tangent, len(points))
            points[-2:] = [a, b]
            points.append(c)
            control.adapt(iterations, move)
            control.approach(fold_ahead(b, c))
            save_checkpoint(checkpoint, branch, points[-2:], tracer, control.step)
            if c.u >= 1.0 or c.u < 0.0 and tangent[1] < 0:
                branch.end = "reached stop" if c.u >= 1.0 else "returned past start"
                break
            back = closed_loop(branch.points)
            if back is not None:
                branch.end = (f"closed loop: the branch came back to its point {back + 1} "
                              f"({param} = {branch.points[back]['value']:.6g}) and would go round again")
                break
    finally:
        bar.close()
    branch.wall_time = time.perf_counter() - t0
    save_checkpoint(checkpoint, branch, points[-2:], tracer, control.step)
    return branch


def _settled(mesh: BranchMesh, tracer: Tracer, a: Point, b: Point, c: Point, tangent
             ) -> tuple[tuple[Point, Point, Point], tuple[np.ndarray, float]]:
    """The step's points on the mesh size whose estimate at c holds (:meth:`.BranchMesh.settle`),
    and the step's ``tangent`` (on b's mesh) moved onto b's new mesh."""
    (a, new_b, c), _ = mesh.settle(tracer, [a, b, c])
    return (a, new_b, c), tangent_on(tangent, b, new_b.mesh)


def _first_points(tracer: Tracer, first: PeriodicOrbit, ds: float, record, mesh: BranchMesh | None) -> list[Point]:
    """The steady state at the start and the next point along the branch's own tangent there (a
    steady solve at the next parameter value may land on a neighbouring branch where branches
    lie close); the start only when the next point fails its self-check. With error control the
    start is first brought onto the mesh size whose estimate holds (at the fixed start value)."""
    points = [tracer.point_from_orbit(first, 0.0)]
    intervals = tracer.intervals
    if mesh is not None:
        points, _ = mesh.settle(tracer, points)
    record(points[0].orbit, tracer.start, first.self_check if tracer.intervals == intervals else None)
    result = tracer.step(points[0], tracer.tangent(points[0]), ds / 2)
    if result is not None and record(result[0].orbit, tracer.value(result[0].u)):
        points.append(result[0])
    return points


def _rescaled(tracer: Tracer, points: list[Point]) -> tuple[Point, Point]:
    """The last two points, rescaled at the last one when the branch has moved far from the point
    that set the scaling (e.g. the speed has grown tenfold: rounding in the residuals would
    stall the corrector)."""
    a, b = points[-2], points[-1]
    if np.max(np.abs(b.w)) > RESCALE_LIMIT:
        tracer.scale = None
        b = tracer.point_from_orbit(b.orbit, b.u)
        a = tracer.point_from_orbit(a.orbit, a.u)
        points[-2:] = [a, b]
    return a, b


def _lost(branch: Branch, tracer: Tracer, b: Point) -> str:
    """How a branch ends whose corrector fails below the smallest step from its last point b: the
    engine stalls when the speed dips to zero within the cycle (it can no longer pass a
    compression; recorded as a special point), else the corrector just gave up."""
    value = tracer.value(b.u)
    if b.orbit.speed_min < STALL_RATIO * b.orbit.mean_speed:
        branch.special_points.append(SpecialPoint(
            "stall", stall_value(branch.points), b.orbit.mean_speed,
            f"speed dips to {b.orbit.speed_min:.3g} rad/s within the cycle at {tracer.key} = "
            f"{value:.9g}, the last steady state; reaches 0 at the value given"))
        return "stall"
    return f"corrector failed at {tracer.key} = {value:.6g} (step below ds_min)"


class _SpecialPointLog:
    """Folds and stability changes of a branch as its steps are taken.

    A fold shows both as the turn of u and as a real multiplier through +1, in the same step or
    in adjacent ones: it is recorded once (the turn of u locates it). A real multiplier through
    +1 where u does not turn is a branch point (:func:`.special_points.is_branch_point`). With
    error control (``mesh``) each is located on a mesh on which its own estimate holds.
    """

    def __init__(self, branch: Branch, tracer: Tracer, locate_points: bool, mesh: BranchMesh | None = None):
        self.branch, self.tracer, self.locate, self.mesh = branch, tracer, locate_points, mesh
        self.turn_at = self.crossing_at = -10  # index of the point at which a fold was last recorded

    def ahead(self, a: Point, b: Point, c: Point) -> bool:
        """Whether the step from b to c holds a special point to locate."""
        return (c.u - b.u) * (b.u - a.u) < 0 or self.locate and unstable(c.orbit) != unstable(b.orbit)

    def check(self, a: Point, b: Point, c: Point, tangent, n: int) -> tuple[Point, Point, Point, tuple]:
        """Record the special points of the step from b to the new point c (index ``n``). With
        error control, where the estimate at one fails, the step's points are refined and the
        points located again; returns the step's points and ``tangent`` (on b's mesh) as they end."""
        located = self._located(a, b, c, tangent, n)
        if self.mesh is not None and located:
            located = self._estimated(located, b, c)
            while _worst(located) > self.mesh.tolerance:
                intervals = self.tracer.intervals
                refined = self.mesh.refine(self.tracer, [a, b, c])
                if refined is None:
                    break
                moved = tangent_on(tangent, b, refined[1].mesh)
                again = self._estimated(self._located(*refined, moved, n), *refined[1:])
                # the same points, their estimates at least halved (else at the rounding floor)
                if [k for k, _, _ in again] != [k for k, _, _ in located] or not _worst(again) <= _worst(located) / 2:
                    self.tracer.set_intervals(intervals)
                    break
                (a, b, c), tangent, located = refined, moved, again
        found = self.branch.special_points
        for kind, point, _ in located:
            if kind == "turn":
                if self.crossing_at == n - 1 and found and found[-1].type == "fold":
                    found[-1] = point
                else:
                    found.append(point)
                self.turn_at = n
            else:
                found.append(point)
                if point.type == "fold":
                    self.crossing_at = n
        return a, b, c, tangent

    def _located(self, a: Point, b: Point, c: Point, tangent, n: int) -> list[tuple[str, SpecialPoint, Point]]:
        """The special points of the step, not yet recorded: ("turn" or "crossing", the point, the
        branch point it was located at)."""
        located = []
        turn_at = self.turn_at
        if (c.u - b.u) * (b.u - a.u) < 0:
            located.append(("turn", *(locate_fold(self.tracer, a, b, c) if self.locate else
                                      (SpecialPoint("fold", self.tracer.value(b.u), b.orbit.mean_speed), b))))
            turn_at = n
        if self.locate and unstable(c.orbit) != unstable(b.orbit):
            point, at = locate_crossing(self.tracer, b, c, tangent)
            if point.type == "fold" and turn_at < n - 1 and is_branch_point(self.tracer, a, b, c):
                point = replace(point, type="branch_point")
            if not (point.type == "fold" and turn_at >= n - 1):
                located.append(("crossing", point, at))
        return located

    def _estimated(self, located: list, b: Point, c: Point) -> list[tuple[str, SpecialPoint, Point]]:
        """``located`` with each special point's ``discretization_error`` (None when it could not
        be formed) and ``intervals``: the estimate at the branch point it was located at, against
        the point on twice the intervals in the hyperplane normal to the exact tangent there
        (oriented along the secant b -> c)."""
        estimated = []
        for kind, point, at in located:
            tangent = self.tracer.tangent(at, along=tangent_on(secant(b, c), c, at.mesh), condensed=at.condensed)
            found = self.mesh.estimate(self.tracer, at, tangent)
            point = replace(point, discretization_error=None if found is None else found[0], intervals=at.orbit.intervals)
            estimated.append((kind, point, at))
        return estimated


def _worst(located: list[tuple[str, SpecialPoint, Point]]) -> float:
    """The largest estimate of located special points (0 where none could be formed)."""
    return max((point.discretization_error or 0.0 for _, point, _ in located), default=0.0)
