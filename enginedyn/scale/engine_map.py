"""Engine maps: steady states over a grid of operating points and design parameters (docs/scale.md).

The grid's last axis varies fastest. Every row along it (the other keys fixed) is one chunk of
work. The row is marched: each value solved as :func:`enginedyn.steady_state` solves it from a
warm start, from its neighbour (the rigid engine's first value from uniform rotation at the
energy-balance speed, the flexible engine's cold), the self-checks of the row's states made
together at its end. Where the march may have jumped between coexisting states (a failed point, a
change of stability, a jump in the speed's slope), or always with ``follow="always"``, the row is
continued instead (:func:`enginedyn.continuation` with ``parameters=`` for the other keys): the
branch is followed through its folds, and every crossing of a grid value by the branch is a
steady state of the table. Each crossing is solved exactly at the grid value, warm-started from
the previous crossing along the branch (its speeds shifted to the branch's speed there), so the
table holds converged states to the solver's tolerance: one row per point and per coexisting
state, in the order the branch meets them (``state`` 0, 1, ...). A re-solve that lands on another
of the coexisting states is kept as the branch's values interpolated (``status =
"interpolated"``); a value the branch does not reach is solved from its neighbour; a point with
no steady state is recorded with its error (``status = "failed"``).

A list of points (no grid) is run in chunks of points, each warm-started from the previous one.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import InputError
from ..io.files import atomic_write, batch_lock, reading, to_jsonable, write_json
from .executor import Executor, check_scheduler, config_text, worker_model
from .grid import grid_points, parse_grid, read_points

#: The outputs a map can hold, with their units.
OUTPUTS = {
    "mean_speed": "rad/s", "mean_speed_rpm": "rpm", "period": "s", "speed_min": "rad/s", "speed_max": "rad/s",
    "cyclic_irregularity": "1 (speed ripple (max - min) / mean)", "twist_max": "rad", "stable": "bool",
    "max_multiplier": "1 (largest |Floquet multiplier|)", "floquet_margin": "1 (1 - largest |multiplier|)",
    "misfire_sensitivity": "rad/s (d mean_speed / d misfire level of cylinder 1)",
}
DEFAULT_OUTPUTS = ("mean_speed", "cyclic_irregularity", "twist_max", "stable", "floquet_margin")
#: A derivative column ``d(OUTPUT)/d(KEY)``: d OUTPUT / d KEY of the steady state (docs/sensitivity.md).
DERIVATIVE = re.compile(r"^d\((\w+)\)/d\(([\w.]+)\)$")
ALIASES = {"misfire_sensitivity": "d(mean_speed)/d(operating_point.misfire.1)"}
#: Points per chunk of a point list.
POINTS_PER_CHUNK = 16
STATUSES = ("ok", "interpolated", "failed")
FOLLOW = ("auto", "always", "never")


# ------------------------------------------------------------------------------------------
# The result


@dataclass
class EngineMap:
    """Steady states over a grid or a list of points: a tidy table.

    Attributes
    ----------
    table
        ``pandas.DataFrame``, one row per point and per coexisting steady state: ``point``
        (index of the point), ``row`` (its chunk), one column per key (named by the key, SI),
        ``state`` (0, 1, ... along the branch), ``states`` (how many at the point), ``status``
        (ok, interpolated, failed), ``message``, one column per output, ``solve_time_s``.
    keys
        The grid keys (dotted config keys), slowest first.
    outputs
        The output columns (:data:`OUTPUTS`).
    axes
        ``{key: values}`` of a grid; empty for a list of points.
    special_points
        Folds (and stalls) met by the rows' continuations: ``{row, type, key, value, mean_speed, note}``.
    config_name
        The config's ``name``.
    wall_time
        Wall-clock time of the run [s].
    kept
        Points read from an earlier run's parts (``resume``).
    """

    table: Any
    keys: list[str]
    outputs: list[str]
    axes: dict[str, list[float]] = field(default_factory=dict)
    special_points: list[dict] = field(default_factory=list)
    config_name: str = ""
    wall_time: float = float("nan")
    kept: int = 0

    def summary(self) -> dict[str, Any]:
        """Counts and timing: points, states, status counts, solves per second."""
        table = self.table
        points = int(table["point"].nunique()) if len(table) else 0
        status = {s: int((table["status"] == s).sum()) for s in STATUSES}
        failed_points = int(table.loc[table["status"] == "failed", "point"].nunique()) if len(table) else 0
        computed = points - self.kept
        return {
            "config": self.config_name, "keys": self.keys,
            "shape": [len(v) for v in self.axes.values()] if self.axes else [points],
            "outputs": self.outputs, "points": points, "states": int(len(table)),
            "points_with_several_states": int((table.groupby("point")["states"].first() > 1).sum()) if len(table) else 0,
            **status, "failed_points": failed_points, "kept_from_earlier_run": self.kept,
            "special_points": len(self.special_points), "wall_time_s": self.wall_time,
            "points_per_s": computed / self.wall_time if self.wall_time and computed > 0 else None,
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready full content: the summary, the axes, the special points and the table's rows."""
        return to_jsonable({**self.summary(), "axes": self.axes, "special_points_list": self.special_points,
                            "rows": self.table.to_dict(orient="records")})

    def to_pandas(self):
        """The table as a ``pandas.DataFrame`` (a copy)."""
        return self.table.copy()

    def save(self, path: str | Path) -> Path:
        """Write the table (Parquet, or CSV for a ``.csv`` path) and ``<stem>.json`` beside it (atomically).

        Parameters
        ----------
        path : str or Path
            The table file; its suffix selects the format.

        Returns
        -------
        Path
            The JSON written (summary, axes, special points).
        """
        path = Path(path)
        write_table(path, self.table)
        meta = {**self.summary(), "axes": self.axes, "special_points_list": self.special_points, "table": str(path)}
        return write_json(path.with_suffix(".json"), meta)

    @classmethod
    def load(cls, path: str | Path) -> "EngineMap":
        """Read a map written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The table file or its JSON.

        Returns
        -------
        EngineMap
        """
        path = Path(path)
        meta_path = path.with_suffix(".json")
        with reading(path, "engine map"):
            meta = json.loads(meta_path.read_text())
            table_path = Path(meta["table"]) if path.suffix == ".json" else path
            if not table_path.exists():
                table_path = meta_path.with_name(Path(meta["table"]).name)
            return cls(table=read_table(table_path), keys=list(meta["keys"]), outputs=list(meta["outputs"]),
                       axes={k: list(v) for k, v in meta.get("axes", {}).items()},
                       special_points=list(meta.get("special_points_list", [])), config_name=meta.get("config", ""),
                       wall_time=float(meta["wall_time_s"]) if meta.get("wall_time_s") is not None else float("nan"),
                       kept=int(meta.get("kept_from_earlier_run", 0)))


def write_table(path: Path, table) -> Path:
    """The table as Parquet, or as CSV for a ``.csv`` path (atomically)."""
    if path.suffix.lower() == ".csv":
        return atomic_write(path, lambda fh: fh.write(table.to_csv(index=False, float_format="%.12g").encode()))
    return atomic_write(path, lambda fh: table.to_parquet(fh, index=False))


def read_table(path: Path):
    """A table written by :func:`write_table`."""
    import pandas as pd

    if path.suffix.lower() == ".csv":
        return pd.read_csv(path, keep_default_na=False, na_values=[""])
    return pd.read_parquet(path)


# ------------------------------------------------------------------------------------------
# The work of one chunk (runs on a worker)


def _outputs_of(model, orbit, outputs: Sequence[str], point: dict[str, float]) -> dict[str, Any]:
    mult = np.abs(np.asarray(orbit.floquet_multipliers, dtype=complex))
    largest = float(np.max(mult)) if mult.size and np.all(np.isfinite(mult)) else float("nan")
    values = {"mean_speed": orbit.mean_speed, "mean_speed_rpm": orbit.mean_speed_rpm, "period": orbit.period,
              "speed_min": orbit.speed_min, "speed_max": orbit.speed_max,
              "cyclic_irregularity": orbit.cyclic_irregularity, "twist_max": orbit.twist_max,
              "stable": bool(orbit.stable), "max_multiplier": largest, "floquet_margin": 1.0 - largest}
    row = {name: values[name] for name in outputs if name in values}
    wanted = {name: derivative(name) for name in outputs if derivative(name)}
    if wanted:
        from ..solvers.sensitivity import sensitivity

        sens = sensitivity(model, orbit=orbit, outputs=sorted({o for o, _ in wanted.values()}),
                           keys=sorted({k for _, k in wanted.values()}), parameters=point, on_failure="ignore")
        for name, (output, key) in wanted.items():
            row[name] = float(sens.derivatives.get(output, {}).get(key, float("nan")))
    return row


def derivative(name: str) -> tuple[str, str] | None:
    """(output, key) of a derivative column (``d(OUTPUT)/d(KEY)`` or an alias of one), else None."""
    match = DERIVATIVE.match(ALIASES.get(name, name))
    return (match[1], match[2]) if match else None


def _failed(message: str) -> dict[str, Any]:
    return {"status": "failed", "message": message}


@dataclass(frozen=True)
class _State:
    """The scalars of a steady state and its polynomials (a warm start): what a map keeps of an
    orbit solved by :func:`_warm_solve` (no waveforms)."""

    mean_speed: float
    period: float
    speed_min: float
    speed_max: float
    twist_max: float
    floquet_multipliers: np.ndarray
    mesh: np.ndarray
    node_values: np.ndarray
    degree: int
    orbit_state_names: list
    iterations: int

    @property
    def mean_speed_rpm(self) -> float:
        return self.mean_speed * 30 / math.pi

    @property
    def cyclic_irregularity(self) -> float:
        return (self.speed_max - self.speed_min) / self.mean_speed

    @property
    def stable(self) -> bool:
        mult = np.abs(self.floquet_multipliers)
        return bool(np.all(np.isfinite(mult)) and np.all(mult < 1.0))


NEWTON_MAX_ITER = 8  # a warm solve that needs more goes to IPOPT, as steady_state solves it


def _newton_step(colloc, system) -> np.ndarray:
    """Newton's step ``J^-1 g`` at the evaluation ``system``: by sparse LU for one orbit state (the
    rigid engine's 320 unknowns), by the condensation of :mod:`enginedyn.solvers.condensation`
    for several (the flexible engine's 9 states: the LU's cyclic fill-in makes it 4x slower)."""
    from ..solvers.condensation import Condensation

    if colloc.ny == 1:
        return colloc.solve_jacobian(system, system.g)
    return Condensation(system.j_res, system.j_end, colloc.ny).border().solve(system.g)


def _newton(solver, p: np.ndarray, nodes: np.ndarray, mesh: np.ndarray):
    """Newton's method on the steady collocation system from the node values ``nodes`` (K, d + 1,
    ny) on ``mesh`` [rad]: a warm start close to the solution converges in a few steps, at a
    fraction of an IPOPT call. Every iterate's residual and interval Jacobians come from one
    mapped call (:meth:`~enginedyn.solvers.collocation.PeriodicCollocation.evaluate_system`),
    the converged one's also give the period and the Floquet blocks. Converged like
    :func:`enginedyn.solvers.periodic.solve_on_mesh`: max |residual| within 100 times the
    solver's rounding floor, finite, the load angle advancing. None otherwise (also for a
    singular Jacobian)."""
    from ..solvers.periodic import MeshSolution

    colloc = solver.colloc
    scale, offset = solver.scaling(nodes)
    w, p_nlp = solver.scaled(nodes, p, mesh, scale, offset)
    residual = last = math.inf
    try:
        for iteration in range(NEWTON_MAX_ITER + 1):
            system = colloc.evaluate_system(w, p, scale, offset, mesh)
            new = float(np.max(np.abs(system.g)))
            if not math.isfinite(new) or (iteration > 1 and new > 0.5 * residual and new > 100 * solver.residual_floor):
                return None  # diverging or stalled above the tolerance
            residual = new
            if residual <= solver.residual_floor or iteration == NEWTON_MAX_ITER or \
                    (iteration > 0 and residual <= 100 * solver.residual_floor and new > 0.1 * last):
                break
            last = residual
            w = w - _newton_step(colloc, system)
    except (np.linalg.LinAlgError, RuntimeError):  # a singular Jacobian (CSparse fails its factorization)
        return None
    y_nodes = solver.node_values(w, p_nlp)
    if residual > 100 * solver.residual_floor or not np.all(np.isfinite(w)) or not np.all(y_nodes[:, -1] > 0):
        return None
    return MeshSolution(w=w, p_nlp=p_nlp, y_nodes=y_nodes.ravel(), residual=residual, converged=True,
                        status="Newton", iterations=iteration, period=system.period, blocks=(system.j_res, system.j_end))


@dataclass(frozen=True, eq=False)
class _Solved:
    """A steady state as Newton's method (or IPOPT) left it on its mesh, not yet checked: the
    warm start of the next point of a march, and what :func:`_checked` finishes."""

    p: np.ndarray
    mesh: np.ndarray
    node_values: np.ndarray  # (K, d + 1, ny)
    degree: int
    solution: Any  # the MeshSolution of the last pass
    iterations: int


def _warm_newton(model, point: dict[str, float], guess) -> _Solved | None:
    """The steady state at ``point`` from the polynomials of ``guess`` as
    :func:`enginedyn.steady_state` solves it from a warm start (same collocation system, mesh
    passes and convergence test: :func:`enginedyn.solvers.periodic.solve_on_mesh`), without its
    waveforms and before its self-check (:func:`_checked`). None if not converged."""
    from ..solvers import periodic
    from ..solvers.orbit import Profile, resampled

    solver = periodic.steady_solver(model)
    colloc = solver.colloc
    nodes = getattr(guess, "node_values", None)
    if guess.mesh is None or nodes is None or guess.degree != colloc.degree or np.shape(nodes)[-1] != colloc.ny:
        return None
    p = model.parameters(point)
    nodes, on = np.asarray(nodes, dtype=float), np.asarray(guess.mesh, dtype=float)
    profile = Profile.collocated(colloc.scheme, nodes, on)
    mesh = solver.kink_mesh.mesh(profile.twists)
    passes = periodic.MESH_PASSES if model.kind == "flexible" else 1
    iterations = 0
    for n_pass in range(1, passes + 1):
        # the guess's node values as they are when its mesh is this one (the rigid engine's always is)
        start = resampled(colloc.scheme, nodes, on, mesh).reshape(colloc.intervals, colloc.degree + 1, colloc.ny)
        sol = _newton(solver, p, start, mesh) or periodic.solve_on_mesh(solver, p, profile, mesh)[0]
        iterations += sol.iterations
        if not sol.converged:
            return None
        new_mesh = solver.moved_mesh(sol.y_nodes, mesh) if passes > 1 else None
        if new_mesh is None or n_pass == passes:
            break
        nodes, on = sol.y_nodes, mesh  # the next pass starts from this solution (IPOPT's fallback from its profile)
        profile = Profile.collocated(colloc.scheme, sol.y_nodes, mesh)
        mesh = new_mesh
    return _Solved(p=p, mesh=mesh, node_values=colloc.node_values(sol.y_nodes), degree=colloc.degree, solution=sol,
                   iterations=iterations)


def _interval_jacobians(solver, sol) -> tuple[np.ndarray, np.ndarray]:
    """(J_res, J_end) of the collocation system at the MeshSolution ``sol`` (one evaluation)."""
    from ..solvers import periodic

    system = periodic.evaluate_system(solver, sol.w, sol.p_nlp)
    return system.j_res, system.j_end


def _multipliers(solver, solutions: list) -> list[np.ndarray]:
    """The Floquet multipliers of each MeshSolution, largest modulus first: the transfer matrices of
    its condensed Jacobian where the solve left one, else of its last evaluation's interval
    Jacobians (evaluated here after IPOPT), those of all in one condensation; NaN for a point whose
    blocks are singular or not finite."""
    from ..solvers import condensation

    ny = solver.colloc.ny
    blocks = [None if sol.condensed is not None else sol.blocks if sol.blocks is not None else
              _interval_jacobians(solver, sol) for sol in solutions]
    try:
        given = [b for b in blocks if b is not None]
        transfers = iter(condensation.Condensation(np.hstack([b[0] for b in given]), np.hstack([b[1] for b in given]),
                                                   ny).transfer.reshape(len(given), -1, ny, ny) if given else ())
        return list(condensation.multipliers(np.array([sol.condensed.transfer if b is None else next(transfers)
                                                       for sol, b in zip(solutions, blocks)])))
    except np.linalg.LinAlgError:  # one point's blocks: each point alone
        if len(solutions) == 1:
            return [np.array([np.nan])]
        return [m for sol in solutions for m in _multipliers(solver, [sol])]


def _checked(model, solved: list[_Solved]) -> list[_State | None]:
    """The self-checks (:mod:`enginedyn.solvers.selfcheck`), speed extremes and Floquet
    multipliers of the states ``solved`` (of one model and solver), all evaluated together
    (:func:`~enginedyn.solvers.selfcheck.check_stack`): each state's scalars, or None where its
    check fails."""
    from ..solvers import periodic, selfcheck

    if not solved:
        return []
    solver = periodic.steady_solver(model)
    colloc = solver.colloc
    values = np.array([s.node_values for s in solved])
    checks = selfcheck.check_stack(model, solver, np.array([s.mesh for s in solved]), values, colloc.degree,
                                   np.array([s.p for s in solved]))
    extremes = periodic.stack_speed_and_twist_extremes(model, colloc.scheme, values)
    multipliers = _multipliers(solver, [s.solution for s in solved])
    names = list(periodic.orbit_state_names(model))
    states = []
    for s, check, (speed_min, speed_max, twist), mult in zip(solved, checks, extremes, multipliers):
        if not check.passed:  # steady_state solves it again and reports the check's reason
            states.append(None)
            continue
        sol = s.solution
        period = sol.period if sol.period is not None else float(solver.period(sol.w, sol.p_nlp))
        states.append(_State(mean_speed=colloc.period / period, period=period, speed_min=float(speed_min),
                             speed_max=float(speed_max), twist_max=float(twist), floquet_multipliers=mult, mesh=s.mesh,
                             node_values=s.node_values, degree=s.degree, orbit_state_names=names,
                             iterations=s.iterations))
    return states


def _warm_solve(model, point: dict[str, float], guess) -> _State | None:
    """The steady state at ``point`` from the polynomials of ``guess`` (:func:`_warm_newton`),
    checked (:func:`_checked`): the scalars of a map only. None if not converged or it fails its
    self-check."""
    solved = _warm_newton(model, point, guess)
    return _checked(model, [solved])[0] if solved is not None else None


def _cold_solve(model, point: dict[str, float], guess=None):
    """:func:`enginedyn.steady_state` at ``point`` from ``guess`` and then cold (from ``guess``
    None: cold only): (orbit or None, message)."""
    from ..solvers.periodic import failure_message, steady_state

    message = ""
    for start in ([guess, None] if guess is not None else [None]):
        try:
            orbit = steady_state(model, parameters=point, guess=start, on_failure="ignore")
        except Exception as exc:  # noqa: BLE001 - NoSteadyState, a bad value: recorded with the point
            message = f"{exc.__class__.__name__}: {exc}"
            continue
        if orbit.converged:
            return orbit, ""
        message = failure_message(orbit)
    return None, message


def _solve(model, point: dict[str, float], guess, outputs: Sequence[str] = ()):
    """The steady state at ``point`` from ``guess`` (then cold if that fails): (state or None, message)."""
    if guess is not None and not any(derivative(name) for name in outputs):  # the adjoint needs a full solve
        state = _warm_solve(model, point, guess)
        if state is not None:
            return state, ""
        guess = None
    return _cold_solve(model, point, guess)


def _shifted(orbit, target: dict):
    """A warm start: ``orbit``'s polynomials with every speed moved by the difference of the mean
    speeds and the twists scaled by the ratio of the largest twists (the branch's ``target``
    scalars), towards a neighbouring state on the branch."""
    from ..solvers.orbit import WarmStart

    nodes = np.array(orbit.node_values, dtype=float, copy=True)
    speeds = np.array([not name.startswith("theta") for name in orbit.orbit_state_names])
    nodes[..., speeds] += target["mean_speed"] - orbit.mean_speed
    if orbit.twist_max > 0 and target.get("twist_max", 0) > 0:
        nodes[..., ~speeds] *= target["twist_max"] / orbit.twist_max
    return WarmStart(mesh=np.asarray(orbit.mesh), node_values=nodes, degree=orbit.degree)


def _crossings(branch_points: list[dict], values: np.ndarray) -> list[tuple[int, float, dict]]:
    """Where the branch meets each grid value: ``(value index, position along the branch, the
    branch's scalars there, interpolated)``, in branch order."""
    found: list[tuple[int, float, dict]] = []
    v = np.array([p["value"] for p in branch_points])
    span = max(float(np.ptp(values)), 1e-300)
    for i in range(len(v) - 1):
        a, b = v[i], v[i + 1]
        lo, hi = min(a, b) - 1e-9 * span, max(a, b) + 1e-9 * span
        for j, x in enumerate(values):
            if not lo <= x <= hi:
                continue
            t = 0.0 if b == a else min(max((x - a) / (b - a), 0.0), 1.0)
            s = i + t
            if any(jj == j and abs(ss - s) < 1e-9 for jj, ss, _ in found):
                continue  # the shared end of two segments
            pa, pb = branch_points[i], branch_points[i + 1]
            scalars = {k: (1 - t) * float(pa[k]) + t * float(pb[k])
                       for k in ("mean_speed", "speed_min", "speed_max", "cyclic_irregularity", "twist_max", "max_multiplier")}
            scalars["stable"] = bool(pa["stable"] if t < 0.5 else pb["stable"])
            found.append((j, s, scalars))
    if len(v) == 1:  # a branch of its start point only
        for j, x in enumerate(values):
            if abs(x - v[0]) <= 1e-9 * span:
                found.append((j, 0.0, {k: branch_points[0][k] for k in branch_points[0]}))
    return sorted(found, key=lambda c: c[1])


def _interpolated_row(scalars: dict, outputs: Sequence[str], message: str) -> dict[str, Any]:
    largest = scalars["max_multiplier"]
    values = {"mean_speed": scalars["mean_speed"], "mean_speed_rpm": scalars["mean_speed"] * 30 / math.pi,
              "period": 4 * math.pi / scalars["mean_speed"], "speed_min": scalars["speed_min"],
              "speed_max": scalars["speed_max"], "cyclic_irregularity": scalars["cyclic_irregularity"],
              "twist_max": scalars["twist_max"], "stable": scalars["stable"], "max_multiplier": largest,
              "floquet_margin": 1.0 - largest}
    return {"status": "interpolated", "message": message, **{name: values.get(name, float("nan")) for name in outputs}}


def _extrapolated(a, b, ratio: float):
    """A warm start by the secant of two neighbouring states a, b on one mesh: ``b + ratio (b - a)``
    in the node values (b itself when their meshes differ)."""
    from ..solvers.orbit import WarmStart

    if a.mesh is None or b.mesh is None or np.shape(a.node_values) != np.shape(b.node_values) \
            or not np.allclose(a.mesh, b.mesh, rtol=0, atol=1e-12):
        return b
    nodes = np.asarray(b.node_values) + ratio * (np.asarray(b.node_values) - np.asarray(a.node_values))
    return WarmStart(mesh=np.asarray(b.mesh), node_values=nodes, degree=b.degree)


def _balance_speed(model, point: dict[str, float]) -> float | None:
    """The energy-balance speed (Eq. 19) at ``point`` [rad/s] of the rigid engine (None for the
    flexible one, or where there is no rotating state)."""
    from ..solvers.periodic import NoSteadyState, balance_speed

    if model.kind != "rigid":
        return None
    try:
        return balance_speed(model, model.parameters(point))
    except NoSteadyState:
        return None


def _uniform_start(model, speed: float | None):
    """The rigid engine's cold start as a warm start: uniform rotation at the energy-balance speed
    ``speed`` [rad/s] (Eq. 19) on the solver's mesh, from which Newton's method of
    :func:`_warm_newton` reaches the steady state in two steps where the speed ripple is a
    fraction of a percent (docs/scale.md). None for the flexible engine (its cold starts, tried
    in turn by :func:`enginedyn.steady_state`, also set the scaling of the twists) and where there
    is no rotating state (``speed`` None)."""
    from ..solvers.orbit import WarmStart
    from ..solvers.periodic import steady_solver

    if speed is None or model.kind != "rigid":
        return None
    solver = steady_solver(model)
    colloc = solver.colloc  # the rigid engine's one orbit state is the speed
    return WarmStart(mesh=solver.kink_mesh.mesh(None), node_values=np.full((colloc.intervals, colloc.degree + 1, 1), speed),
                     degree=colloc.degree)


def _guess(recent: list, ratio: float | None, target: float | None):
    """The warm start at a point from ``recent``, the last converged states before it ``[(state,
    energy-balance speed)]``, nearest last: with ``ratio`` the secant through the last two,
    ``b + ratio (b - a)`` (:func:`_extrapolated`), else the last state; ``target`` is the point's
    energy-balance speed (:func:`_balance_speed`).

    The rigid engine's mean speed follows the energy-balance speed closely (Eq. 19; one steady
    state per point), so its start's speeds are moved by what the predictor misses of the
    balance speed at the point: the balance's curvature along a row, and from a single state
    the whole step of the balance (Newton's method then needs one step at most points of a
    row instead of two or three). The flexible engine's states can be held away from the
    balance by a resonance (the Sommerfeld capture), and a start moved toward it would leave the
    state the row follows: its node values are extrapolated as they are. (The rigid engine's one
    orbit state is the speed.)
    """
    from ..solvers.orbit import WarmStart

    if not recent:
        return None
    last, speed = recent[-1]
    guess, expected = last, speed
    if ratio is not None and len(recent) > 1:
        guess = _extrapolated(recent[-2][0], last, ratio)
        if guess is not last:
            before = recent[-2][1]
            expected = None if speed is None or before is None else speed + ratio * (speed - before)
    if target is None or expected is None:
        return guess
    return WarmStart(mesh=np.asarray(guess.mesh), node_values=np.asarray(guess.node_values) + (target - expected),
                     degree=guess.degree)


def _march(model, fixed: dict, key: str, values: np.ndarray, outputs) -> list[tuple[Any, dict]]:
    """Every value of a row solved in order, each warm-started from the last solved ones (:func:`_marched`)."""
    return _marched(model, [{**fixed, key: float(x)} for x in values], np.asarray(values, dtype=float), outputs)


def _marched(model, points: list[dict], positions: np.ndarray | None, outputs) -> list[tuple[Any, dict]]:
    """The ``points`` solved in order, each warm-started from the last solved ones (:func:`_guess`;
    the secant through the last two where they are the two points before and ``positions``, the
    points' values of the fast key, are given), by Newton's method (:func:`_warm_newton`). The
    states Newton's method found are checked together at the end (:func:`_checked`); the first
    that fails is solved again by :func:`enginedyn.steady_state`, and the march goes on from it.
    A point Newton's method does not solve is solved by :func:`enginedyn.steady_state` at once.
    Derivative outputs need full steady solves: each point by :func:`_solve`. Returns (state or
    None, table entry) per point."""
    full = any(derivative(name) for name in outputs)
    marched: list = [None] * len(points)
    history: list[tuple[int, Any, float | None]] = []  # (index, state, energy-balance speed) of the solved points
    start = 0
    while start < len(points):
        pending = []  # (index, Newton's state, seconds) awaiting their checks
        for j in range(start, len(points)):
            t0 = time.perf_counter()
            balance = _balance_speed(model, points[j])
            recent = [(state, speed) for _, state, speed in history[-2:]]
            secant = positions is not None and [i for i, _, _ in history[-2:]] == [j - 2, j - 1]
            ratio = (positions[j] - positions[j - 1]) / (positions[j - 1] - positions[j - 2]) if secant else None
            guess = _guess(recent, ratio, balance) if recent else None if full else _uniform_start(model, balance)
            solved = _warm_newton(model, points[j], guess) if guess is not None and not full else None
            if solved is not None:
                pending.append((j, solved, time.perf_counter() - t0))
                history.append((j, solved, balance))
                continue
            orbit, message = _solve(model, points[j], guess, outputs) if full else _cold_solve(model, points[j])
            marched[j] = _entry(model, points[j], orbit, message, outputs, time.perf_counter() - t0)
            if orbit is not None:
                history.append((j, orbit, balance))
        t0 = time.perf_counter()
        states = _checked(model, [solved for _, solved, _ in pending])
        share = (time.perf_counter() - t0) / max(len(pending), 1)
        start = len(points)
        for (j, _, seconds), state in zip(pending, states):
            if state is None:  # failed its check: solved again cold, and the march resumed after it
                t0 = time.perf_counter()
                history = [h for h in history if h[0] < j]
                orbit, message = _cold_solve(model, points[j])
                marched[j] = _entry(model, points[j], orbit, message, outputs, seconds + share + time.perf_counter() - t0)
                if orbit is not None:
                    history.append((j, orbit, _balance_speed(model, points[j])))
                start = j + 1
                break
            marched[j] = _entry(model, points[j], state, "", outputs, seconds + share)
    return marched


def _entry(model, point: dict, orbit, message: str, outputs, seconds: float) -> tuple[Any, dict]:
    """(orbit, its table entry) of a point solved in ``seconds`` (a failed one's entry for orbit None)."""
    if orbit is None:
        entry = {**_failed(message), **{name: float("nan") for name in outputs}}
    else:
        entry = {"status": "ok", "message": "", **_outputs_of(model, orbit, outputs, point)}
    entry["solve_time_s"] = seconds
    return orbit, entry


def _irregular(marched: list[tuple[Any, dict]], values: np.ndarray) -> bool:
    """Whether a marched row may have jumped between coexisting states: a failed point, a change
    of stability, or a slope of the mean speed that changes by more than half from one interval
    to the next with an extrapolation error above 0.1 % of the speed."""
    orbits = [orbit for orbit, _ in marched]
    if any(orbit is None for orbit in orbits):
        return True
    if len({bool(orbit.stable) for orbit in orbits}) > 1:
        return True
    speed = np.array([orbit.mean_speed for orbit in orbits])
    for j in range(2, len(values)):
        d1 = (speed[j - 1] - speed[j - 2]) / (values[j - 1] - values[j - 2])
        d2 = (speed[j] - speed[j - 1]) / (values[j] - values[j - 1])
        miss = abs(speed[j] - speed[j - 1] - d1 * (values[j] - values[j - 1]))
        if abs(d2 - d1) > 0.5 * max(abs(d1), abs(d2)) and miss > 1e-3 * abs(speed[j]):
            return True
    return False


def _crossing(model, fixed, key, values, crossings, k, guess, outputs) -> tuple[Any, dict]:
    """The steady state of crossing ``k`` from ``guess``: (orbit, table entry), or (None, the
    branch's values interpolated) when the solve fails or lands on another coexisting state."""
    j, _, scalars = crossings[k]
    point = {**fixed, key: float(values[j])}
    orbit, message = _solve(model, point, guess, outputs)
    targets = [s["mean_speed"] for jj, _, s in crossings if jj == j]
    if orbit is not None and len(targets) > 1:
        nearest = min(targets, key=lambda m: abs(m - orbit.mean_speed))
        if nearest != scalars["mean_speed"]:
            orbit, message = None, (f"the re-solve found the state of mean speed {orbit.mean_speed:.6g} rad/s, "
                                    f"another of the coexisting ones; values interpolated on the branch")
    if orbit is None:
        return None, _interpolated_row(scalars, outputs, message or "not converged; values interpolated on the branch")
    return orbit, {"status": "ok", "message": "", **_outputs_of(model, orbit, outputs, point)}


def _row_states(model, payload: dict) -> tuple[list[list[dict]], list[dict]]:
    """The steady states at every value of a row: one list of table entries per value, and the
    row's special points.

    ``follow``: ``"always"`` continues the row; ``"auto"`` marches along it (each value warm-started
    from the previous) and continues it only where the march may have jumped between coexisting
    states (:func:`_irregular`); ``"never"`` only marches.
    """
    from ..solvers.continuation import continuation

    key, values = payload["fast_key"], np.asarray(payload["fast_values"], dtype=float)
    fixed, outputs, follow = dict(payload["fixed"]), payload["outputs"], payload.get("follow", "auto")
    first, marched = None, None
    if follow != "always" or len(values) == 1:
        marched = _march(model, fixed, key, values, outputs)
        if follow == "never" or len(values) == 1 or not _irregular(marched, values):
            return [[entry] for _, entry in marched], []
        first = marched[0][0]
    states: list[list[dict]] = [[] for _ in values]
    special: list[dict] = []
    crossings: list = []
    end = ""
    try:
        branch = continuation(model, key, float(values[0]), float(values[-1]), parameters=fixed, guess=first,
                              max_points=payload.get("max_points", 200), locate=False, progress=False,
                              on_failure="ignore")
        checked = [p for p in branch.points if p["converged"]]  # the last point may fail its self-check
        crossings, end = _crossings(checked, values), branch.end
        special = [{"row": payload["row"], "type": sp.type, "key": key, "value": sp.value,
                    "mean_speed": sp.mean_speed, "note": sp.note} for sp in branch.special_points]
    except Exception as exc:  # noqa: BLE001 - no branch: every value is solved from its neighbour
        end = f"{exc.__class__.__name__}: {exc}"
    solved: dict[int, list[tuple[float, Any]]] = {}
    found: dict[int, Any] = {}  # crossing number -> its orbit
    entries: dict[int, dict] = {}
    previous = None
    for k, (j, _, scalars) in enumerate(crossings):
        t0 = time.perf_counter()
        guess = _shifted(previous, scalars) if previous is not None else first
        orbit, entry = _crossing(model, fixed, key, values, crossings, k, guess, outputs)
        if orbit is not None:
            previous = found[k] = orbit
        entry["solve_time_s"] = time.perf_counter() - t0
        entries[k] = entry
    for k, (j, s_k, scalars) in enumerate(crossings):  # a second try from the nearest state found beyond
        if k in found:
            continue
        t0 = time.perf_counter()
        for other in sorted(found, key=lambda m: abs(crossings[m][1] - s_k))[:2]:
            orbit, entry = _crossing(model, fixed, key, values, crossings, k, _shifted(found[other], scalars), outputs)
            if orbit is not None:
                found[k] = orbit
                entry["solve_time_s"] = entries[k]["solve_time_s"] + time.perf_counter() - t0
                entries[k] = entry
                break
    for k, (j, _, _) in enumerate(crossings):
        states[j].append(entries[k])
        if k in found:
            solved.setdefault(j, []).append((found[k].mean_speed, found[k]))
    # values the branch did not reach (it stalled, or no branch): solved from the nearest neighbour
    for j in range(len(values)):
        if states[j]:
            continue
        if marched is not None:  # the march solved it from its neighbour already
            states[j].append(marched[j][1])
            continue
        t0 = time.perf_counter()
        point = {**fixed, key: float(values[j])}
        near = sorted(solved, key=lambda jj: abs(jj - j))
        guess = solved[near[0]][0][1] if near else None
        orbit, message = _solve(model, point, guess, outputs)
        if orbit is None:
            note = f"{message}" + (f" (the branch along {key}: {end})" if end else "")
            entry = {**_failed(note), **{name: float("nan") for name in outputs}}
        else:
            entry = {"status": "ok", "message": "", **_outputs_of(model, orbit, outputs, point)}
            solved.setdefault(j, []).append((orbit.mean_speed, orbit))
        entry["solve_time_s"] = time.perf_counter() - t0
        states[j].append(entry)
    return states, special


def _points_states(model, payload: dict) -> list[list[dict]]:
    """A chunk of listed points, each warm-started from the previous solved one (:func:`_marched`)."""
    keys, base = payload["keys"], dict(payload["fixed"])
    points = [{**base, **dict(zip(keys, map(float, values)))} for values in payload["values"]]
    return [[entry] for _, entry in _marched(model, points, None, payload["outputs"])]


def run_chunk(payload: dict) -> dict:
    """One chunk of a map, on a worker: its table rows and special points (plain values).

    Parameters
    ----------
    payload : dict
        ``config`` (JSON text), ``kind`` (``"row"`` or ``"points"``), the points and outputs.

    Returns
    -------
    dict
        ``{"name", "rows", "special_points", "wall_time_s"}``.
    """
    t0 = time.perf_counter()
    model = worker_model(payload["config"])
    if payload["kind"] == "row":
        states, special = _row_states(model, payload)
    else:
        states, special = _points_states(model, payload), []
    rows = []
    for index, point_values, entries in zip(payload["points"], payload["point_values"], states):
        for k, entry in enumerate(entries):
            rows.append({"point": index, "row": payload["row"], **dict(zip(payload["keys"], point_values)),
                         "state": k, "states": len(entries), **entry})
    return to_jsonable({"name": payload["name"], "rows": rows, "special_points": special,
                        "wall_time_s": time.perf_counter() - t0})


# ------------------------------------------------------------------------------------------
# The map (runs on the client)


def _chunks(text: str, keys: list[str], points: np.ndarray, axes: dict | None, outputs: list[str],
            fixed: dict[str, float], follow: bool, chunk_size: int) -> list[tuple[str, dict]]:
    chunks = []
    if axes is not None:  # one chunk per row along the last axis
        n_fast = len(axes[keys[-1]])
        for r in range(len(points) // n_fast):
            index = list(range(r * n_fast, (r + 1) * n_fast))
            row_fixed = {**fixed, **{k: float(points[index[0], i]) for i, k in enumerate(keys[:-1])}}
            name = f"row_{r:04d}"
            chunks.append((name, {"config": text, "kind": "row", "name": name, "row": r, "keys": keys,
                                  "points": index, "point_values": points[index].tolist(), "fixed": row_fixed,
                                  "fast_key": keys[-1], "fast_values": points[index, -1].tolist(),
                                  "outputs": outputs, "follow": follow}))
    else:
        for r, start in enumerate(range(0, len(points), chunk_size)):
            index = list(range(start, min(start + chunk_size, len(points))))
            name = f"points_{r:04d}"
            chunks.append((name, {"config": text, "kind": "points", "name": name, "row": r, "keys": keys,
                                  "points": index, "point_values": points[index].tolist(), "fixed": dict(fixed),
                                  "values": points[index].tolist(), "outputs": outputs}))
    return chunks


def _manifest(text: str, keys, points: np.ndarray, outputs, fixed, follow: bool) -> dict:
    digest = hashlib.sha256(json.dumps([text, keys, points.tolist(), outputs, fixed, follow]).encode()).hexdigest()
    return {"map": digest, "keys": keys, "points": int(len(points)), "outputs": outputs}


def parts_directory(out: str | Path) -> Path:
    """The directory of a map's per-chunk parts: ``<out>.parts`` beside the table."""
    out = Path(out)
    return out.with_name(out.name + ".parts")


@single_threaded
def engine_map(
    config: Config,
    grid: Sequence[str] | Mapping[str, Sequence[float]] | None = None,
    *,
    points: str | Path | Mapping[str, Sequence[float]] | None = None,
    outputs: Sequence[str] | str | None = None,
    parameters: dict[str, float] | None = None,
    out: str | Path | None = None,
    scheduler: str = "none",
    jobs: int = 1,
    resume: bool = False,
    follow: str = "auto",
    progress: bool | None = None,
) -> EngineMap:
    """Steady states over a product grid (or a list of points), on any execution backend.

    Parameters
    ----------
    config : Config or EngineModel
        The engine (a model's config is used: workers build their own models).
    grid : sequence of str, or mapping
        Axes ``"KEY=START:STOP:N"`` (units allowed) or ``{key: values [SI]}``; the last varies
        fastest and its rows are continued.
    points : str, Path or mapping, optional
        Instead of a grid: a CSV file whose header names the keys, or ``{key: values}`` of equal
        length (one point per index); chunks of points are warm-started point to point.
    outputs : sequence of str or str, optional
        Columns of the table (:data:`OUTPUTS`; comma-separated or a list); default
        mean_speed, cyclic_irregularity, twist_max, stable, floquet_margin.
    parameters : dict, optional
        ``{dotted key: value}`` [SI] for every point (the grid keys vary on top of them).
    out : str or Path, optional
        The table to write (Parquet, or CSV for ``.csv``); parts are written per chunk as they
        finish into ``<out>.parts/``. Default: nothing written.
    scheduler : str
        ``"none"`` (in-process), ``"local"`` (a Dask LocalCluster of ``jobs`` processes) or a Dask
        scheduler address.
    jobs : int
        Worker processes of the local cluster.
    resume : bool
        Keep the chunks an interrupted run of the same map left in ``<out>.parts/``.
    follow : {"auto", "always", "never"}
        Rows along the fastest axis: ``"always"`` continued (every coexisting state on the branch,
        folds); ``"auto"`` marched, each point warm-started from its neighbour, and continued
        where the march fails, changes stability or its speed jumps; ``"never"`` marched only.
    progress : bool, optional
        Show a progress bar over the points (default: only on a terminal).

    Returns
    -------
    EngineMap
        The table: one row per point and coexisting state, with a status and message each.
    """
    from ..models import EngineModel

    t0 = time.perf_counter()
    if isinstance(config, EngineModel):
        config = config.config
    if not isinstance(config, Config):
        raise InputError(f"config: expected a Config (enginedyn.load_config), got {type(config).__name__}")
    scheduler = check_scheduler(scheduler, jobs)
    if (grid is None) == (points is None):
        raise InputError("grid: give either grid axes or points, not both or neither")
    outputs = _select_outputs(outputs, config)
    if follow not in FOLLOW:
        raise InputError(f"follow: expected one of {', '.join(FOLLOW)}, got {follow!r}")
    if resume and out is None:
        raise InputError("resume: needs out, the table whose parts an earlier run left")
    fixed = {k: float(v) for k, v in (parameters or {}).items()}
    from ..models import parameter_table

    unknown = [k for k in fixed if k not in parameter_table(config)]
    if unknown:
        raise InputError(f"parameters: not numeric parameters of this config: {', '.join(unknown)}")
    if grid is not None:
        axes = parse_grid(config, grid)
        keys, values = list(axes), grid_points(axes)
    else:
        axes = None
        if isinstance(points, Mapping):
            axes_like = parse_grid(config, points)
            lengths = {len(v) for v in axes_like.values()}
            if len(lengths) != 1:
                raise InputError("points: every key needs the same number of values")
            keys, values = list(axes_like), np.column_stack(list(axes_like.values()))
        else:
            keys, values = read_points(config, points)
    text = config_text(config)
    chunks = _chunks(text, keys, values, axes, outputs, fixed, follow, POINTS_PER_CHUNK)
    parts = parts_directory(out) if out is not None else None
    with batch_lock(parts) if parts is not None else contextlib.nullcontext():  # one run at a time writes there
        results: dict[str, dict] = {}
        kept = 0
        if parts is not None:
            manifest = _manifest(text, keys, values, outputs, fixed, follow)
            kept_results = _prepare_parts(parts, manifest, resume, {name for name, _ in chunks})
            results.update(kept_results)
            kept = sum(len(set(r["point"] for r in res["rows"])) for res in kept_results.values())
        todo = [(name, payload) for name, payload in chunks if name not in results]
        payloads = dict(todo)

        def on_result(name: str, result: dict) -> None:
            results[name] = result
            if parts is not None:
                write_json(parts / f"{name}.json", result)

        def on_error(name: str, exc: BaseException) -> None:
            payload = payloads[name]
            message = f"{exc.__class__.__name__}: {exc}"
            rows = [{"point": i, "row": payload["row"], **dict(zip(keys, v)), "state": 0, "states": 1,
                     **_failed(message), **{o: None for o in outputs}, "solve_time_s": None}
                    for i, v in zip(payload["points"], payload["point_values"])]
            results[name] = {"name": name, "rows": rows, "special_points": [], "wall_time_s": None}
            # not written as a part: a resumed run tries the chunk again

        with Executor(scheduler, jobs) as executor:
            executor.run(run_chunk, todo, on_result, on_error, weights=[len(p["points"]) for _, p in todo],
                         progress=progress, desc="map", unit="pt")
        result = _assemble(results, chunks, keys, outputs, axes, config.name, time.perf_counter() - t0, kept)
        if out is not None:
            result.save(out)
        return result


def _select_outputs(outputs, config: Config) -> list[str]:
    """The validated columns: names of :data:`OUTPUTS` and derivative columns ``d(OUTPUT)/d(KEY)``
    (OUTPUT one of the sensitivity outputs, KEY a numeric parameter of ``config``)."""
    from ..models import parameter_table
    from ..solvers.sensitivity import OUTPUTS as DIFFERENTIABLE, select

    if outputs is None:
        return list(DEFAULT_OUTPUTS)
    names = [n.strip() for n in outputs.split(",") if n.strip()] if isinstance(outputs, str) else list(outputs)
    plain = [n for n in names if derivative(n) is None]
    if plain or not names:
        select(plain, list(OUTPUTS), "outputs")
    keys = parameter_table(config)
    for name in names:
        if derivative(name) is not None:
            output, key = derivative(name)
            select([output], list(DIFFERENTIABLE), "outputs")
            if key not in keys:
                raise InputError(f"outputs: {name!r}: {key!r} is not a numeric parameter of this config")
    return list(dict.fromkeys(names))


def _prepare_parts(parts: Path, manifest: dict, resume: bool, names: set[str]) -> dict[str, dict]:
    """The finished chunks of an earlier run of the same map (``resume``); else an empty parts directory."""
    parts.mkdir(parents=True, exist_ok=True)
    manifest_path = parts / "manifest.json"
    kept: dict[str, dict] = {}
    if resume and manifest_path.exists():
        try:
            earlier = json.loads(manifest_path.read_text())
        except ValueError:
            earlier = {}
        if earlier.get("map") != manifest["map"]:
            raise InputError(f"resume: {parts} holds the parts of another map (other config, grid or outputs); "
                             f"run without resume to start again")
        for path in sorted(parts.glob("*.json")):
            if path.stem in names:
                try:
                    kept[path.stem] = json.loads(path.read_text())
                except ValueError:
                    pass  # unreadable: computed again
    else:
        for path in parts.glob("*.json"):
            path.unlink()
    write_json(manifest_path, manifest)
    return kept


def _assemble(results: dict[str, dict], chunks, keys, outputs, axes, name: str, wall: float, kept: int) -> EngineMap:
    import pandas as pd

    rows, special = [], []
    for chunk_name, _ in chunks:
        res = results.get(chunk_name)
        if res is not None:
            rows += res["rows"]
            special += res.get("special_points", [])
    columns = ["point", "row", *keys, "state", "states", "status", "message", *outputs, "solve_time_s"]
    table = pd.DataFrame(rows, columns=columns)
    for column in [*keys, *[o for o in outputs if o != "stable"], "solve_time_s"]:
        table[column] = pd.to_numeric(table[column], errors="coerce").astype(float)
    if "stable" in outputs:
        table["stable"] = table["stable"].astype("boolean")
    table["message"] = table["message"].fillna("").astype(str)
    table = table.sort_values(["point", "state"], kind="stable").reset_index(drop=True)
    return EngineMap(table=table, keys=list(keys), outputs=list(outputs),
                     axes={k: [float(x) for x in v] for k, v in (axes or {}).items()}, special_points=special,
                     config_name=name, wall_time=wall, kept=kept)
