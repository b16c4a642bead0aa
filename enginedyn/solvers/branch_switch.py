"""Branch switching at a period doubling: the period-2 branch (docs/continuation.md).

Where a Floquet multiplier of a branch passes -1, orbits of period two engine cycles (1440 deg)
bifurcate. On the collocation of two cycles the period-1 orbit repeated twice is a solution,
and at the period doubling its Jacobian G_w has a one-dimensional kernel: the Floquet
eigenvector for -1, with its sign flipped on the second cycle (the variational solution with
x(4 pi) = -x(0)). It is found by inverse iteration with a sparse LU of G_w. The period-2
branch starts from the doubled orbit along that vector, the arclength hyperplane normal to it,
the parameter free (the switch of AUTO and BifurcationKit at a pitchfork), and is continued as
any branch (:func:`~.continuation.continuation` with ``cycles=2``): its stability from the
multipliers of the 1440 deg orbit.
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
from .branch_tracer import Point, Tracer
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
    """The period-2 branch that bifurcates at a period doubling of a one-parameter branch.

    Parameters
    ----------
    config
        The validated config or built model the branch was computed with.
    branch
        A :class:`~enginedyn.results.Branch` (from :func:`~enginedyn.continuation`) or the path
        of its JSON (``enginedyn sweep --json``).
    point
        The period doubling: its 1-based index in ``branch.special_points``.
    stop
        Where the period-2 branch runs to [SI units of the branch's parameter]; default the end
        of the branch's range on the side to which the period-2 orbits bifurcate.
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (as for the branch).
    max_points
        Upper bound on the number of points of the period-2 branch.
    ds, ds_min, ds_max
        Arclength steps in the scaled metric (as for :func:`~enginedyn.continuation`); ``ds``
        is also the first step off the period-1 branch (default 0.02).
    checkpoint, resume
        Write the branch after every point to ``checkpoint`` (JSON + NPZ, atomic); with
        ``resume`` continue from it.
    progress
        Show a progress bar (default: when the output is a terminal).
    error_tolerance
        Error control of the period-2 branch's mesh, as for :func:`~enginedyn.continuation`.
    on_failure
        When the period doubling cannot be re-solved or no period-2 orbit is found next to it:
        ``"raise"`` :class:`ConvergenceError`, ``"warn"`` or ``"ignore"``, then return the empty
        branch (its ``end`` says why).

    Returns
    -------
    Branch
        With ``cycles`` 2: points (value, mean_speed over the two cycles, stable, multipliers of
        the 1440 deg orbit, ``cycle_difference``), the first the period doubling itself, and
        special points as for ``continuation``.
    """
    from .continuation import continuation

    check_failure_policy(on_failure)
    branch = load_branch(branch)
    flip = special_point(branch, point, ("period_doubling",))
    model = config if isinstance(config, EngineModel) else build_model(config)
    if parameters:
        model = replace(model, p0=model.parameters(parameters))
    if branch.parameter not in model.parameter_names:
        raise InputError(f"branch: its parameter {branch.parameter!r} is not a numeric parameter of this model")
    if stop is not None and (not math.isfinite(stop) or stop == flip.value):
        raise InputError(f"stop: need a finite value other than the period doubling's {flip.value:g}, got {stop!r}")
    ds = 0.02 if ds is None else ds
    key = branch.parameter

    def failed(message: str) -> Branch:
        empty = Branch(parameter=key, start=flip.value, stop=flip.value if stop is None else float(stop),
                       config_name=model.config.name, model=model.kind, cycles=CYCLES, end=message)
        return apply_failure_policy(empty, on_failure, message)

    if resume and checkpoint is not None and Path(checkpoint).exists():
        saved = Branch.load(checkpoint)  # its range (the stop chosen on the first run) and the same run
        return continuation(model, key, saved.start, saved.stop, max_points=max_points, ds=ds, ds_min=ds_min,
                            ds_max=ds_max, checkpoint=checkpoint, resume=True, progress=progress, cycles=CYCLES,
                            error_tolerance=error_tolerance, on_failure=on_failure)
    orbit = steady_near(model, key, flip.value, flip.mean_speed)
    if orbit is None:
        return failed(f"the period doubling at {key} = {flip.value:.9g} could not be re-solved")
    ends = (branch.start, branch.stop)
    probe = Tracer(model, key, flip.value, stop if stop is not None else max(ends, key=lambda v: abs(v - flip.value)),
                   CYCLES)
    first = doubled_point(probe, orbit)
    kernel = kernel_vector(probe, first)
    result = probe.step(first, kernel, ds)
    if result is None or cycle_difference(result[0].orbit) < SPLIT * (first.orbit.speed_max - first.orbit.speed_min):
        return failed(f"no period-2 orbit found next to the period doubling at {key} = {flip.value:.9g}")
    second = result[0]
    value = probe.value(second.u)
    if stop is None:  # the end of the branch's range on the side the period-2 orbits go
        stop = next((v for v in ends if (v - flip.value) * (value - flip.value) > 0), probe.stop)

    def first_points(tracer: Tracer) -> list[Point]:
        tracer.scale, tracer.offset = probe.scale, probe.offset  # the scaling of the two points' w
        return [replace(first, u=0.0), replace(second, u=(value - tracer.start) / tracer.lam_scale)]

    return continuation(model, key, flip.value, stop, max_points=max_points, ds=ds, ds_min=ds_min, ds_max=ds_max,
                        checkpoint=checkpoint, progress=progress, cycles=CYCLES, first_points=first_points,
                        error_tolerance=error_tolerance, on_failure=on_failure)


def doubled_point(tracer: Tracer, orbit: PeriodicOrbit) -> Point:
    """The period-1 ``orbit`` repeated twice, as a point of ``tracer``'s two-cycle branch system
    at u = 0 (its multipliers those of the 1440 deg orbit, the squares of the period-1 ones)."""
    steady = tracer.steady
    mesh = np.asarray(orbit.mesh)
    mesh2 = np.concatenate([mesh[:-1], mesh + CYCLE])
    nodes2 = np.concatenate([np.asarray(orbit.node_values)] * CYCLES)
    p = tracer.parameters(0.0)
    if tracer.scale is None:
        tracer.scale, tracer.offset = steady.scaling(nodes2)
    w, p_nlp = steady.scaled(nodes2, p, mesh2, tracer.scale, tracer.offset)
    sol = MeshSolution(w=w, p_nlp=p_nlp, y_nodes=nodes2.ravel(), residual=orbit.max_residual, converged=True,
                       status=orbit.status, iterations=0)
    doubled = periodic.periodic_orbit(tracer.model, steady, p, mesh2, sol, 0, 0.0, outputs=False)
    return Point(w=w, u=0.0, mesh=mesh2, orbit=doubled, colloc=steady.colloc)


def kernel_vector(tracer: Tracer, point: Point) -> tuple[np.ndarray, float]:
    """The unit kernel vector of G_w at ``point`` (the doubled orbit at a period doubling), by
    inverse iteration with a sparse LU, as a direction (t_w, t_u = 0) of ``tracer``'s branch
    system, normalized in the arclength metric."""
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
