"""Branch switching: the period-2 branch at a period doubling, the other branch at a branch
point (docs/continuation.md).

Where a Floquet multiplier of a branch passes -1, orbits of period two engine cycles (1440 deg)
bifurcate. On the collocation of two cycles the period-1 orbit repeated twice is a solution,
and at the period doubling its Jacobian G_w has a one-dimensional kernel: the Floquet
eigenvector for -1, with its sign flipped on the second cycle (the variational solution with
x(4 pi) = -x(0)). It is found by inverse iteration with a sparse LU of G_w. The period-2
branch starts from the doubled orbit along that vector, the arclength hyperplane normal to it,
the parameter free (the switch of AUTO and BifurcationKit at a pitchfork), and is continued as
any branch (:func:`~.continuation.continuation` with ``cycles=2``): its stability from the
multipliers of the 1440 deg orbit.

At a branch point (a real multiplier +1 where the parameter does not turn) the null space of
[G_w G_u] is two-dimensional: the branch's own tangent and the kernel vector v of G_w span it.
The other branch leaves along the direction in that plane orthogonal to the branch's tangent in
the arclength metric (AUTO's switch), v less its component along the secant of the branch's
orbits either side of the point.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from ..config import Config
from ..errors import InputError, apply_failure_policy, check_failure_policy
from ..models import EngineModel, build_model
from ..physics.cycle import CYCLE
from ..results import Branch, PeriodicOrbit
from . import periodic
from .branch_system import tracked
from .branch_tracer import Point, Tracer, secant
from .fold_curve import load_branch, special_point, steady_near
from .orbit import cycle_difference
from .periodic import MeshSolution

CYCLES = 2  # the period of the switched branch, in engine cycles
INVERSE_ITERATIONS = 4  # of the kernel vector (one LU; each pass gains the ratio of the two smallest eigenvalues)
SPLIT = 1e-4  # smallest cycle difference, relative to the speed's range, of the first period-2 point


def switch_branch(
    config: Config | EngineModel,
    branch: Branch | str | Path,
    point: int,
    *,
    stop: float | None = None,
    parameters: dict[str, float] | None = None,
    max_points: int = 200,
    ds: float | None = None,
    ds_min: float | None = None,
    ds_max: float | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress: bool | None = None,
    error_tolerance: float | None = None,
    on_failure: str = "raise",
) -> Branch:
    """The branch that bifurcates at a period doubling (the period-2 branch) or at a branch point
    (the other branch of the same period) of a one-parameter branch.

    Parameters
    ----------
    config
        The validated config or built model the branch was computed with.
    branch
        A :class:`~enginedyn.results.Branch` (from :func:`~enginedyn.continuation`) or the path
        of its JSON (``enginedyn sweep --json``).
    point
        The period doubling or branch point: its 1-based index in ``branch.special_points``. At
        a branch point the branch's orbits must be period-1 orbits (``cycles`` 1, or period-1
        orbits continued over several cycles).
    stop
        Where the new branch runs to [SI units of the branch's parameter]; default the end of
        the branch's range on the side to which it bifurcates.
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (as for the branch).
    max_points
        Upper bound on the number of points of the new branch.
    ds, ds_min, ds_max
        Arclength steps in the scaled metric (as for :func:`~enginedyn.continuation`); ``ds``
        is also the first step off the period-1 branch (default 0.02).
    checkpoint, resume
        Write the branch after every point to ``checkpoint`` (JSON + NPZ, atomic); with
        ``resume`` continue from it.
    progress
        Show a progress bar (default: when the output is a terminal).
    error_tolerance
        Error control of the new branch's mesh, as for :func:`~enginedyn.continuation`.
    on_failure
        When the special point cannot be re-solved or no other branch is found next to it:
        ``"raise"`` :class:`ConvergenceError`, ``"warn"`` or ``"ignore"``, then return the empty
        branch (its ``end`` says why).

    Returns
    -------
    Branch
        From a period doubling, with ``cycles`` 2: points (value, mean_speed over the two
        cycles, stable, multipliers of the 1440 deg orbit, ``cycle_difference``); from a branch
        point, with the branch's ``cycles``. The first point is the special point itself,
        special points as for ``continuation``.
    """
    from .continuation import continuation

    check_failure_policy(on_failure)
    branch = load_branch(branch)
    special = special_point(branch, point, ("period_doubling", "branch_point"))
    at_flip = special.type == "period_doubling"
    cycles = CYCLES if at_flip else branch.cycles
    model = config if isinstance(config, EngineModel) else build_model(config)
    if parameters:
        model = replace(model, p0=model.parameters(parameters))
    if branch.parameter not in model.parameter_names:
        raise InputError(f"branch: its parameter {branch.parameter!r} is not a numeric parameter of this model")
    if stop is not None and (not math.isfinite(stop) or stop == special.value):
        raise InputError(f"stop: need a finite value other than the {special.type}'s {special.value:g}, got {stop!r}")
    if not at_flip and max(_near(branch, special.value, "cycle_difference")) > SPLIT * special.mean_speed:
        raise InputError(f"point {point}: a branch point of period-{cycles} orbits; switching there needs the "
                         "branch of period-1 orbits")
    ds = 0.02 if ds is None else ds
    key = branch.parameter
    where = f"the {special.type.replace('_', ' ')} at {key} = {special.value:.9g}"

    def failed(message: str) -> Branch:
        empty = Branch(parameter=key, start=special.value, stop=special.value if stop is None else float(stop),
                       config_name=model.config.name, model=model.kind, cycles=cycles, end=message)
        return apply_failure_policy(empty, on_failure, message)

    if resume and checkpoint is not None and Path(checkpoint).exists():
        saved = Branch.load(checkpoint)  # its range (the stop chosen on the first run) and the same run
        return continuation(model, key, saved.start, saved.stop, max_points=max_points, ds=ds, ds_min=ds_min,
                            ds_max=ds_max, checkpoint=checkpoint, resume=True, progress=progress, cycles=cycles,
                            error_tolerance=error_tolerance, on_failure=on_failure)
    orbit = steady_near(model, key, special.value, special.mean_speed)
    if orbit is None:
        return failed(f"{where} could not be re-solved")
    ends = (branch.start, branch.stop)
    probe = Tracer(model, key, special.value,
                   stop if stop is not None else max(ends, key=lambda v: abs(v - special.value)), cycles)
    first = repeated_point(probe, orbit)
    kernel = kernel_vector(probe, first)
    if at_flip:
        direction = kernel
    else:
        along = _branch_secant(probe, model, branch, special, first)
        if along is None:
            return failed(f"the branch's orbits either side of {where} could not be re-solved")
        direction = orthogonal_in_plane(first.colloc, kernel, along)
    result = probe.step(first, direction, ds)
    if result is None or not _left(probe, first, result[0], kernel, direction, None if at_flip else along, ds):
        return failed(f"no other branch found next to {where}")
    second = result[0]
    value = probe.value(second.u)
    if stop is None:  # the end of the branch's range on the side the new branch goes
        stop = next((v for v in ends if (v - special.value) * (value - special.value) > 0), probe.stop)

    def first_points(tracer: Tracer) -> list[Point]:
        tracer.scale, tracer.offset = probe.scale, probe.offset  # the scaling of the two points' w
        return [replace(first, u=0.0), replace(second, u=(value - tracer.start) / tracer.lam_scale)]

    return continuation(model, key, special.value, stop, max_points=max_points, ds=ds, ds_min=ds_min, ds_max=ds_max,
                        checkpoint=checkpoint, progress=progress, cycles=cycles, first_points=first_points,
                        error_tolerance=error_tolerance, on_failure=on_failure)


def _near(branch: Branch, value: float, field: str) -> list[float]:
    """``field`` of the branch's two points either side of ``value`` (the nearest pair that
    brackets it; 0 where a point lacks the field)."""
    return [float(branch.points[i].get(field, 0.0)) for i in _bracket(branch, value)]


def _bracket(branch: Branch, value: float) -> tuple[int, int]:
    """Indices of the consecutive branch points whose values bracket ``value``, nearest to it."""
    values = np.array([p["value"] for p in branch.points])
    pairs = [i for i in range(values.size - 1) if (values[i] - value) * (values[i + 1] - value) <= 0]
    if not pairs:
        raise InputError(f"branch: no two points either side of {value:g}")
    i = min(pairs, key=lambda k: abs(values[k] - value) + abs(values[k + 1] - value))
    return i, i + 1


def _branch_secant(tracer: Tracer, model: EngineModel, branch: Branch, special, at: Point
                   ) -> tuple[np.ndarray, float] | None:
    """The branch's unit secant through the branch point ``at`` (on its mesh): from the steady
    states at the branch's points either side, re-solved from their mean speeds; None when one
    does not converge there."""
    ends = []
    for i in _bracket(branch, special.value):
        value = branch.points[i]["value"]
        orbit = steady_near(model, tracer.key, value, branch.points[i]["mean_speed"])
        if orbit is None:
            return None
        ends.append(repeated_point(tracer, orbit, (value - tracer.start) / tracer.lam_scale))
    a, b = ends
    return secant(a, replace(b, w=b.w_on(at.mesh), mesh=at.mesh))


def orthogonal_in_plane(colloc, kernel: tuple[np.ndarray, float], along: tuple[np.ndarray, float]
                        ) -> tuple[np.ndarray, float]:
    """The unit direction in the plane of ``kernel`` (t_w, 0) and ``along`` orthogonal to
    ``along`` in the arclength metric: the kernel less its component along it."""
    track = tracked(colloc)

    def dot(x, y) -> float:
        return float(x[0][track] @ y[0][track]) / track.size + x[1] * y[1]

    c = dot(kernel, along) / dot(along, along)
    t_w, t_u = kernel[0] - c * along[0], kernel[1] - c * along[1]
    norm = math.sqrt(dot((t_w, t_u), (t_w, t_u)))
    return t_w / norm, t_u / norm


def _left(tracer: Tracer, first: Point, second: Point, kernel, direction, along, ds: float) -> bool:
    """Whether the first step from ``first`` landed on the other branch: at a period doubling
    when consecutive cycles differ; at a branch point when the step's component along the kernel
    vector is nearer the direction's than the branch's own (``along``)."""
    if along is None:
        return cycle_difference(second.orbit) >= SPLIT * (first.orbit.speed_max - first.orbit.speed_min)
    track = tracked(first.colloc)

    def on_kernel(t_w: np.ndarray) -> float:
        return abs(float(t_w[track] @ kernel[0][track]) / track.size)

    moved = on_kernel((second.w - first.w_on(second.mesh)) / ds)
    return moved > 0.5 * (on_kernel(direction[0]) + on_kernel(along[0]))


def repeated_point(tracer: Tracer, orbit: PeriodicOrbit, u: float = 0.0) -> Point:
    """The period-1 ``orbit`` repeated over ``tracer.cycles`` cycles, as a point of its branch
    system at ``u`` (its multipliers those of the orbit over those cycles: the period-1 ones to
    that power)."""
    steady = tracer.steady
    mesh = np.asarray(orbit.mesh)
    mesh_n = np.concatenate([mesh[:-1] + k * CYCLE for k in range(tracer.cycles)]
                            + [mesh[-1:] + (tracer.cycles - 1) * CYCLE])
    nodes_n = np.concatenate([np.asarray(orbit.node_values)] * tracer.cycles)
    p = tracer.parameters(u)
    if tracer.scale is None:
        tracer.scale, tracer.offset = steady.scaling(nodes_n)
    w, p_nlp = steady.scaled(nodes_n, p, mesh_n, tracer.scale, tracer.offset)
    sol = MeshSolution(w=w, p_nlp=p_nlp, y_nodes=nodes_n.ravel(), residual=orbit.max_residual, converged=True,
                       status=orbit.status, iterations=0)
    repeated = periodic.periodic_orbit(tracer.model, steady, p, mesh_n, sol, 0, 0.0, outputs=False)
    return Point(w=w, u=u, mesh=mesh_n, orbit=repeated, colloc=steady.colloc)


def kernel_vector(tracer: Tracer, point: Point) -> tuple[np.ndarray, float]:
    """The unit kernel vector of G_w at ``point`` (the doubled orbit at a period doubling, the
    orbit at a branch point), by inverse iteration with a sparse LU, as a direction
    (t_w, t_u = 0) of ``tracer``'s branch system, normalized in the arclength metric."""
    colloc = tracer.steady.colloc
    system = colloc.evaluate_system(point.w, tracer.parameters(point.u), tracer.scale, tracer.offset, point.mesh)
    n = colloc.n_unknowns
    pattern, perm = colloc.extended_pattern(n, np.zeros(0, int), np.zeros(0, int))
    colind, rows = pattern.get_ccs()
    g_w = sp.csc_matrix((system.jacobian_entries()[perm], rows, colind), shape=(n, n))
    lu = splu(g_w)
    v = np.random.default_rng(0).standard_normal(n)
    for _ in range(INVERSE_ITERATIONS):
        v = lu.solve(v)
        v /= np.linalg.norm(v)
    track = tracked(colloc)
    return v / math.sqrt(float(v[track] @ v[track]) / track.size), 0.0
