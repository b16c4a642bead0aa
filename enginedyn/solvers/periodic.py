"""Periodic steady state as a collocation boundary-value problem solved by IPOPT (docs/steady_state.md).

Independent variable: the load/flywheel angle ``s = psi`` (``theta`` for the rigid model) over
one engine cycle ``[0, 4 pi]``. In it the period is fixed, the phase is fixed (``psi(0) = 0``),
the kinks of ``M_D`` at every dead centre sit on mesh boundaries, and the time ``t(s)`` is a
quadrature ``dt/ds = 1/omega_L``, so the period ``T = t(4 pi)`` and the mean speed
``4 pi / T`` come out of the solution. The mesh parameters follow the
kinks of the flexible engine, which the twist moves off the nominal angles. The orbit states are
``y = [theta_j - psi (j = 1..N), omega_1..omega_N, omega_L]`` (flexible) or ``y = [omega]`` (rigid).

The cycle map in ``s`` has no trivial multiplier: its Floquet multipliers are the nontrivial
ones of the autonomous system. They come from the collocation Jacobian by condensation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import ConfigError, ConvergenceError, InputError, apply_failure_policy, check_failure_policy
from ..models import EngineModel, build_model
from ..physics.cycle import CYCLE
from ..results import PeriodicOrbit, SimulationResult
from . import condensation
from . import orbit as orbits
from .collocation import PeriodicCollocation, SystemEvaluation
from .layout import VectorLayout
from .mesh import KinkMesh
from .mesh_error import meeting_tolerance, resolved_tolerance, with_estimate
from .orbit import Profile, WarmStart

DEFAULT_DEGREE = 4
DEFAULT_TOLERANCE = 1e-13
DEFAULT_INTERVALS = 64
DEFAULT_MAX_ITERATIONS = 200
ROUGH_MAX_ITERATIONS = 80  # a cold start that needs more tries the next start (see steady_state)
MESH_PASSES = 4  # flexible: re-solves with the mesh moved onto the kinks of the new solution
MESH_TOLERANCE = 1e-5  # [rad] kink-to-boundary distance that ends the passes (error ~ distance^2)
SAMPLES_PER_INTERVAL = 8
CHORD_STEPS = 4  # a Jacobian is refreshed when its chord steps' rate needs more to reach the target
NEWTON_MAX_STEPS = 12  # condensed Newton steps on a mesh before IPOPT takes over (at most solver.max_iterations)


class NoSteadyState(ConvergenceError):
    """No rotating steady state exists (the load exceeds the mean driving torque).

    ``minimum_p_eff`` [Pa] is the mean effective pressure the energy balance needs (Eq. 19).
    """

    def __init__(self, message: str, minimum_p_eff: float | None = None):
        super().__init__(message, None)
        self.minimum_p_eff = minimum_p_eff


# ------------------------------------------------------------------------------------------
# The orbit ODE in the angle domain


def orbit_state_names(model: EngineModel) -> list[str]:
    if model.kind == "rigid":
        return ["omega"]
    n = model.cylinders
    return [f"theta_{j + 1}-psi" for j in range(n)] + [f"omega_{j + 1}" for j in range(n)] + ["omega_L"]


def orbit_ode(model: EngineModel) -> ca.Function:
    """(s, y_ref, y_dev, p) -> (dy/ds, dt/ds) at ``y = y_ref + y_dev``, with the load angle ``s``.

    The speed differences ``omega_j - omega_L`` that drive the twists are formed from the
    deviations (``y_ref`` holds one reference speed), not from the full speeds, so they keep
    their precision (rounding in ``omega_j - omega_L`` would set an error floor on the orbit).
    """
    ny = len(orbit_state_names(model))
    s = ca.SX.sym("s")
    y_ref = ca.SX.sym("y_ref", ny)
    y_dev = ca.SX.sym("y_dev", ny)
    p = ca.SX.sym("p", len(model.parameter_names))
    y = y_ref + y_dev
    if model.kind == "rigid":
        omega_l = y[0]
        dy = model.functions.internal_accelerations(ca.vertcat(s, y), p) / omega_l
    else:
        n = model.cylinders
        omega_l = y[-1]
        accel = model.functions.internal_accelerations(ca.vertcat(y[:n], s, y[n:]), p)
        relative_speed = (y_ref[n:2 * n] - y_ref[-1]) + (y_dev[n:2 * n] - y_dev[-1])
        dy = ca.vertcat(relative_speed / omega_l, accel / omega_l)
    return ca.Function("orbit_ode", [s, y_ref, y_dev, p], [dy, 1 / omega_l], ["s", "y_ref", "y_dev", "p"], ["dy", "dt"])


# ------------------------------------------------------------------------------------------
# The NLP, built once per structure and mesh size


@dataclass(frozen=True, eq=False)
class SteadySolver:
    """Compiled transcription and IPOPT solver for one model structure and mesh size.

    NLP parameters ``p_nlp`` as ``layout`` packs them: the model parameters, the scaling of
    the unknowns (``y = offset + scale * w``) and the mesh boundaries, which follow the kinks.
    ``cache`` holds what other solvers build on this one (branch systems, identification NLPs).
    The IPOPT solvers are built on first use (a branch that changes its mesh size needs only
    the collocation functions of most sizes).
    """

    colloc: PeriodicCollocation
    kink_mesh: KinkMesh
    layout: VectorLayout
    nlp: dict  # the IPOPT problem {"x", "p", "f", "g"} of ``solver`` and ``rough``
    options: dict  # IPOPT options of ``solver``; ``rough`` overrides ``rough_options``
    rough_options: dict
    period: ca.Function  # (w, p_nlp) -> T
    speed_mask: np.ndarray  # True for speed entries of y
    residual_floor: float  # converged means max |residual| <= 100 residual_floor
    max_iterations: int  # of IPOPT, and at most as many Newton steps
    build_time: float
    cache: dict = field(default_factory=dict, repr=False)

    @cached_property
    def solver(self) -> ca.Function:
        """The steady NLP (square: zero objective and Hessian) for IPOPT."""
        return ca.nlpsol("steady", "ipopt", self.nlp, self.options)

    @cached_property
    def rough(self) -> ca.Function:
        """The same NLP with a 1000x looser tolerance: the first pass from a cold start."""
        return ca.nlpsol("steady_rough", "ipopt", self.nlp, {**self.options, **self.rough_options})

    def scaling(self, nodes: np.ndarray, min_twist_scale: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
        """``(scale, offset)`` of the unknowns ``w = (y - offset) / scale`` for node values ``nodes``.

        One reference speed as offset, the speed as its scale, and for the twists their largest
        value, at least ``min_twist_scale`` [rad] (IPOPT's line search weighs the residuals by
        the scale: too small a twist scale slows it).
        """
        nodes = np.asarray(nodes, dtype=float).reshape(-1, self.colloc.ny)
        offset = nodes.mean(axis=0)
        offset[self.speed_mask] = offset[self.speed_mask].mean()  # one reference speed
        scale = np.where(self.speed_mask, np.maximum(np.abs(offset), 1.0),
                         np.maximum(np.abs(nodes).max(axis=0), min_twist_scale))
        return scale, offset

    def scaled(self, nodes: np.ndarray, p: np.ndarray, mesh: np.ndarray, scale: np.ndarray | None = None,
               offset: np.ndarray | None = None, min_twist_scale: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
        """``(w, p_nlp)`` of the steady NLP for node values ``nodes`` (K, d + 1, ny) on ``mesh``,
        in the given scaling (default: :meth:`scaling` of ``nodes``)."""
        if scale is None:
            scale, offset = self.scaling(nodes, min_twist_scale)
        w = ((np.asarray(nodes, dtype=float).reshape(-1, self.colloc.ny) - offset) / scale).ravel()
        return w, self.layout.pack(p, scale, offset, mesh)

    def node_values(self, w: np.ndarray, p_nlp: np.ndarray) -> np.ndarray:
        """Node values ``offset + scale * w``, shape (K (d + 1), ny)."""
        nlp = self.layout.unpack(p_nlp)
        return nlp.offset + np.asarray(w).reshape(-1, self.colloc.ny) * nlp.scale

    def moved_mesh(self, y_nodes: np.ndarray, mesh: np.ndarray, tolerance: float = MESH_TOLERANCE) -> np.ndarray | None:
        """The mesh through the kinks of the solution ``y_nodes`` on ``mesh``; None when every kink
        lies within ``tolerance`` [rad] of its boundary already (the passes have settled)."""
        profile = Profile.collocated(self.colloc.scheme, y_nodes, mesh)
        new_mesh = self.kink_mesh.mesh(profile.twists)
        return None if float(np.max(np.abs(new_mesh - mesh))) < tolerance else new_mesh


@dataclass(frozen=True, eq=False)
class MeshSolution:
    """One solve of the steady (or branch) system on a fixed mesh, in scaled unknowns.

    ``period`` [s] and ``blocks`` (the per-interval Jacobians for the Floquet multipliers) or
    ``condensed`` (the condensed Jacobian, whose transfer matrices give them) are given when the
    solver has them at ``w`` already (the branch corrector's last evaluation). ``iterations``
    counts every step: ``newton_steps`` condensed Newton steps and IPOPT's iterations, which took
    ``ipopt_time`` [s].
    """

    w: np.ndarray
    p_nlp: np.ndarray
    y_nodes: np.ndarray  # (K (d + 1) ny,) node values offset + scale * w
    residual: float  # max |collocation residual|
    converged: bool
    status: str
    iterations: int
    period: float | None = None
    blocks: tuple[np.ndarray, np.ndarray] | None = None
    condensed: condensation.Condensation | None = None
    newton_steps: int = 0
    ipopt_time: float = 0.0


@dataclass(frozen=True, eq=False)
class Chord:
    """The condensed collocation Jacobian of one evaluation and the scaling ``scale`` (ny,) it
    was made in: Newton steps with it in another scaling (the residual rows and the unknowns of
    state i both scale as 1 / scale_i, so the step in the new scaling is the old one rescaled)
    and on a slightly moved mesh (a chord step, converging linearly). The factorization is made
    on the first step (a solve that ends on this Jacobian needs only its transfer matrices)."""

    condensation: condensation.Condensation
    scale: np.ndarray

    @classmethod
    def of(cls, system: SystemEvaluation, ny: int, scale: np.ndarray, kinematic: np.ndarray | None = None) -> "Chord":
        """The condensed Jacobian of the evaluation ``system``, made in the scaling ``scale``
        (``kinematic``: see :class:`~.condensation.Condensation`)."""
        return cls(condensation.Condensation(system.j_res, system.j_end, ny, kinematic=kinematic),
                   np.asarray(scale, dtype=float))

    @cached_property
    def factors(self) -> condensation.BorderedSolve:
        return self.condensation.border()

    def step(self, g: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """The Newton step ``J^-1 g`` for the residual ``g`` in the scaling ``scale``."""
        ratio = np.tile(np.asarray(scale, dtype=float) / self.scale, g.size // self.scale.size)
        return self.factors.solve(g * ratio) / ratio


@dataclass(frozen=True, eq=False)
class _OrbitOde:
    """The orbit ODE of one model structure (built once)."""

    ode: ca.Function
    state_names: tuple[str, ...]


class _StructureView:
    """The structure-only part of an EngineModel (what the orbit ODE depends on)."""

    def __init__(self, functions):
        self.functions = functions
        self.kind = functions.structure.model
        self.cylinders = functions.structure.cylinders
        self.parameter_names = functions.parameter_names


@lru_cache(maxsize=32)
def compiled_orbit_ode(model_functions) -> _OrbitOde:
    view = _StructureView(model_functions)
    return _OrbitOde(orbit_ode(view), tuple(orbit_state_names(view)))


def clear_caches() -> None:
    """Forget the compiled orbit ODEs and steady solvers (benchmarks measure their build)."""
    compiled_orbit_ode.cache_clear()
    _build_solver.cache_clear()


@lru_cache(maxsize=32)
def _build_solver(model_functions, intervals: int, degree: int, tol: float, max_iter: int, cycles: int = 1
                  ) -> SteadySolver:
    t0 = time.perf_counter()
    structure = model_functions.structure
    orbit = compiled_orbit_ode(model_functions)
    kink_mesh = KinkMesh(structure.firing_angles, intervals, structure.model == "flexible", cycles)
    colloc = PeriodicCollocation(ode=orbit.ode, intervals=kink_mesh.total, degree=degree, period=kink_mesh.length)
    # rounding in the residuals grows with the interval count per cycle and the degree (|C| / h_nom):
    # IPOPT aims at ``tol`` but accepts, and we call converged, a residual above that floor
    floor = tol * max(1.0, colloc.intervals / cycles / 64) * max(1.0, degree / 4) ** 2
    layout = colloc.layout(len(model_functions.parameter_names))
    fns = colloc.nlp_functions(layout.fields[0][1])
    w = ca.MX.sym("w", colloc.n_unknowns)
    p_nlp = ca.MX.sym("p_nlp", layout.size)
    # a square system: the objective is zero, and so is the Hessian of the Lagrangian at the solution
    zero_hessian = ca.Function(
        "hess_lag", [w, p_nlp, ca.MX.sym("lam_f"), ca.MX.sym("lam_g", colloc.n_unknowns)],
        [ca.MX(colloc.n_unknowns, colloc.n_unknowns)], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"],
    )
    opts = {
        "print_time": False,
        "jac_g": fns["jac_g"],
        "hess_lag": zero_hessian,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.constr_viol_tol": tol,
        "ipopt.acceptable_tol": 10 * floor,
        "ipopt.acceptable_iter": 2,
        "ipopt.max_iter": max_iter,
        "ipopt.mu_init": 1e-8,
        "ipopt.bound_relax_factor": 0.0,
        "ipopt.nlp_scaling_method": "none",
        "ipopt.mumps_pivot_order": 0,  # AMD: about twice as fast as the default on the cyclic band
        "ipopt.mumps_scaling": 0,
    }
    nlp = {"x": w, "p": p_nlp, "f": 0, "g": fns["g"](w, p_nlp)}
    rough_tol = 1e3 * floor
    rough = {"ipopt.tol": rough_tol, "ipopt.constr_viol_tol": rough_tol, "ipopt.acceptable_tol": 10 * rough_tol,
             "ipopt.max_iter": min(max_iter, ROUGH_MAX_ITERATIONS)}
    return SteadySolver(
        colloc=colloc,
        kink_mesh=kink_mesh,
        layout=layout,
        nlp=nlp,
        options=opts,
        rough_options=rough,
        period=fns["period"],
        speed_mask=np.array([not name.startswith("theta") for name in orbit.state_names]),
        residual_floor=floor,
        max_iterations=max_iter,
        build_time=time.perf_counter() - t0,
    )


@lru_cache(maxsize=32)
def _segment_count(firing_angles: tuple[float, ...]) -> int:
    """The nominal kink-to-kink segments of a cycle (computed once per engine: a map asks per point)."""
    return KinkMesh(firing_angles, 1, False).nominal.size


def steady_solver(model: EngineModel, intervals: int | None = None, degree: int | None = None,
                  tolerance: float | None = None, max_iterations: int | None = None, cycles: int = 1) -> SteadySolver:
    """The cached solver for this model's structure and mesh size (built on first use); each
    setting defaults to the config's ``solver:`` section, else 64 intervals (per cycle), degree
    4, 1e-13, 200 iterations. ``cycles``: the orbit's period in engine cycles (2: period-2 orbits
    over 1440 deg)."""
    cfg = model.config.solver
    intervals = intervals if intervals is not None else (cfg.intervals or DEFAULT_INTERVALS)
    degree = degree if degree is not None else (cfg.degree or DEFAULT_DEGREE)
    tol = tolerance if tolerance is not None else (cfg.tolerance or DEFAULT_TOLERANCE)
    max_iter = max_iterations if max_iterations is not None else (cfg.max_iterations or DEFAULT_MAX_ITERATIONS)
    segments = _segment_count(model.functions.structure.firing_angles)
    if intervals < segments:
        raise ConfigError(f"solver.intervals: {intervals} intervals cannot resolve the {segments} "
                          f"kink-to-kink segments of this engine; use at least {segments}")
    return _build_solver(model.functions, int(intervals), int(degree), float(tol), int(max_iter), int(cycles))


# ------------------------------------------------------------------------------------------
# Guesses


def energy_balance_speed(config: Config | EngineModel, *, parameters: dict[str, float] | None = None) -> float:
    """Mean speed [rad/s] at which the mean driving torque equals the mean resisting torque (Eq. 19).

    sum_j p_eff (1 - m_j) V_d / (4 pi) = beta0 + (gamma0 + c + N c_d) w + delta0 w^2.

    Parameters
    ----------
    config
        Validated config or built model.
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector.

    Raises
    ------
    NoSteadyState
        When no positive root exists, with the minimum p_eff.
    """
    model = config if isinstance(config, EngineModel) else build_model(config)
    return balance_speed(model, model.parameters(parameters))


def balance_speed(model: EngineModel, p: np.ndarray) -> float:
    balance = model.energy_balance(p)
    omega = balance.speed()
    if omega is not None:
        return omega
    if balance.constant - balance.drive >= 0:
        p_min = balance.minimum_p_eff
        raise NoSteadyState(
            f"no rotating steady state: the mean driving torque {balance.drive:.4g} N m does not exceed the constant "
            f"load torque {balance.constant:.4g} N m; the energy balance needs p_eff > {p_min:.6g} Pa "
            f"({p_min / 1e5:.4g} bar)",
            minimum_p_eff=p_min,
        )
    raise NoSteadyState("no finite steady speed: the load absorbs no power (no damping, no speed-dependent load)")


def static_twists(model: EngineModel, p: np.ndarray, omega: float) -> np.ndarray:
    """theta_j - psi of the loaded, uniformly rotating shaft (mean torques through the springs)."""
    n = model.cylinders
    k0 = model.value("crankshaft.output_stiffness", p)
    k1 = model.value("crankshaft.throw_stiffness", p) if n > 1 else 0.0
    forces = model.energy_balance(p).cylinder_drive - model.value("engine.cylinder_damping", p) * omega
    stiffness = np.zeros((n, n))
    for j in range(n - 1):
        stiffness[j, j] += k1
        stiffness[j + 1, j + 1] += k1
        stiffness[j, j + 1] -= k1
        stiffness[j + 1, j] -= k1
    stiffness[n - 1, n - 1] += k0
    return np.linalg.solve(stiffness, forces)


def _constant_guess(model: EngineModel, p: np.ndarray) -> np.ndarray:
    """Orbit state of uniform rotation at the energy-balance speed with the static twist."""
    return uniform_rotation(model, p, balance_speed(model, p))


def uniform_rotation(model: EngineModel, p: np.ndarray, omega: float) -> np.ndarray:
    """Orbit state of uniform rotation at ``omega`` [rad/s] with the static twist there."""
    if model.kind == "rigid":
        return np.array([omega])
    return np.concatenate([static_twists(model, p, omega), np.full(model.cylinders + 1, omega)])


def _transient_profile(model: EngineModel, p: np.ndarray, start: np.ndarray, cycles: int = 30) -> Profile:
    """The last cycle of a short simulation from uniform rotation, as a function of the load angle."""
    from .simulate import simulate

    n = model.cylinders
    period = CYCLE / start[-1]
    x0 = np.concatenate([start[:n], [0.0], start[n:]])
    history = simulate(replace(model, p0=p), cycles * period, x0=x0, dt=period / 400, progress=False)
    return _history_profile(model, history)


def _history_profile(model: EngineModel, history: SimulationResult) -> Profile:
    """The last 720 deg of the load angle of a simulation as an orbit profile (a warm start)."""
    ref = model.coordinate_names[-1]
    psi = np.asarray(history.states[ref])
    last = psi >= psi[-1] - CYCLE
    if psi[-1] - psi[0] < CYCLE or np.any(np.diff(psi[last]) <= 0):
        raise InputError("guess: the simulation must cover at least one 720 deg cycle of steady forward rotation")
    if model.kind == "rigid":
        y = np.column_stack([history.states["omega"][last]])
    else:
        n = model.cylinders
        y = np.column_stack([history.states[f"theta_{j + 1}"][last] - psi[last] for j in range(n)]
                            + [history.states[name][last] for name in model.state_names[n + 1:]])
    s = np.mod(psi[last], CYCLE)
    order = np.argsort(s)
    return Profile.sampled(s[order], y[order])


def _cold_starts(model: EngineModel, solver: SteadySolver, p: np.ndarray) -> list:
    """Starts tried in turn without a guess: uniform rotation at the energy-balance speed with a
    generous twist scale (the steady twist is several times the static one), the same with the
    static twist as scale, and (flexible) a few simulated cycles in which the vibration has built up."""
    start = _constant_guess(model, p)
    static = float(np.max(np.abs(start[~solver.speed_mask]), initial=0.0))
    starts = [lambda: (Profile.constant(start), max(1e-4, 10 * static))]
    if model.kind == "flexible":
        starts.append(lambda: (Profile.constant(start), max(1e-4, static)))
        starts.append(lambda: (_transient_profile(model, p, start), 1e-4))
    return starts


def _warm_profile(guess: PeriodicOrbit | WarmStart, solver: SteadySolver) -> Profile:
    """Warm start from a previous orbit: its polynomials if the scheme matches, else its samples."""
    nodes = getattr(guess, "node_values", None)
    if guess.mesh is not None and nodes is not None and guess.degree == solver.colloc.degree \
            and np.asarray(nodes).shape[-1] == solver.colloc.ny:
        return Profile.collocated(solver.colloc.scheme, np.asarray(nodes), np.asarray(guess.mesh))
    return Profile.sampled(np.asarray(guess.orbit_s), np.asarray(guess.orbit_y))


# ------------------------------------------------------------------------------------------
# Solve


@single_threaded
def steady_state(
    config: Config | EngineModel,
    *,
    guess: PeriodicOrbit | SimulationResult | WarmStart | None = None,
    parameters: dict[str, float] | None = None,
    intervals: int | None = None,
    degree: int | None = None,
    tolerance: float | None = None,
    follow_kinks: bool = True,
    fallback: bool = True,
    error_tolerance: float | None = None,
    estimate_error: bool = False,
    cycles: int = 1,
    on_failure: str = "raise",
) -> PeriodicOrbit:
    """Periodic steady state over one engine cycle (720 deg), or over ``cycles`` of them.

    Parameters
    ----------
    config
        Validated config or built model.
    guess
        A previous :class:`PeriodicOrbit` (or its :class:`~enginedyn.solvers.orbit.WarmStart`)
        to warm-start from (any mesh), or a :class:`SimulationResult` whose last 720 deg are
        taken; default: the energy-balance speed (Eq. 19) with no fluctuation and the static
        twist (then fallbacks).
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (no rebuild).
    intervals, degree, tolerance
        Mesh and tolerance (default: the config's ``solver:`` section, else 64 intervals,
        degree 4, 1e-13).
    follow_kinks
        Flexible model: move the mesh onto the kinks of the solution (re-solves, default). With
        ``False`` the boundaries stay on the nominal dead centres (for convergence studies).
    fallback
        When the cold start fails: reach the steady state by continuation from a nearby problem
        (lower p_eff, more damping, the rigid model; :mod:`.fallback`), the route taken in
        ``route``; when none does, a bounded march from the best iterate says why (in ``status``);
        all within the config's ``solver.fallback_time_limit`` [s] (default 60; when it is
        reached, ``route`` is ``none: time limit``). No effect with a ``guess``.
    error_tolerance
        Largest relative discretization error (:mod:`.mesh_error`: the difference to the orbit on
        twice the intervals): the interval count is halved while the estimate holds or doubled
        until it does (default: the config's ``solver.error_tolerance``, else no control).
    estimate_error
        Estimate the discretization error on the given mesh (one warm re-solve on twice the
        intervals) without changing the mesh; implied by an error tolerance.
    cycles
        The orbit's period in engine cycles (2: a period-2 orbit over 1440 deg, from a
        ``guess`` over as many cycles; the mean speed and period are over all of them).
    on_failure
        When IPOPT does not converge: ``"raise"`` :class:`ConvergenceError` (with ``.result``),
        ``"warn"`` (a :class:`ConvergenceWarning`) or ``"ignore"``, then return the orbit marked
        ``converged=False``.

    Returns
    -------
    PeriodicOrbit
        Mean speed [rad/s], period [s], speed extremes, twist, Floquet multipliers, waveforms.
    """
    check_failure_policy(on_failure)
    model = config if isinstance(config, EngineModel) else build_model(config)
    error_tolerance = resolved_tolerance(error_tolerance, model.config.solver.error_tolerance)
    settings = dict(parameters=parameters, degree=degree, tolerance=tolerance, follow_kinks=follow_kinks, cycles=cycles)
    orbit = steady_state_on_mesh(model, guess=guess, intervals=intervals, fallback=fallback, **settings)
    if orbit.converged and (error_tolerance is not None or estimate_error):
        first = intervals if intervals is not None else (model.config.solver.intervals or DEFAULT_INTERVALS)

        def solve(n: int, start: PeriodicOrbit | None) -> PeriodicOrbit:
            if start is None:
                return orbit
            return steady_state_on_mesh(model, guess=start, intervals=n, fallback=False, **settings)

        if error_tolerance is not None:
            orbit = meeting_tolerance(solve, first, error_tolerance)
        else:
            fine = solve(2 * first, orbit)
            orbit = with_estimate(orbit, fine) if fine.converged else orbit
    if not orbit.converged:
        return apply_failure_policy(orbit, on_failure, failure_message(orbit))
    return orbit


def steady_state_on_mesh(model: EngineModel, *, guess, parameters, intervals, degree, tolerance, follow_kinks,
                         fallback, cycles: int = 1) -> PeriodicOrbit:
    """The steady state on one mesh size: :func:`steady_state` without the error control and
    without the failure policy (an orbit that failed comes back with ``converged`` False)."""
    p = model.parameters(parameters)
    if cycles != 1 and (guess is None or isinstance(guess, SimulationResult)):
        raise InputError(f"cycles {cycles!r}: an orbit over several cycles needs a guess over as many (an orbit)")
    solver = steady_solver(model, intervals, degree, tolerance, cycles=cycles)
    t0 = time.perf_counter()
    # a cold start's first pass is rough for IPOPT (a poor scaling of the guess cannot stall it
    # at the rounding floor); a solution is final only when converged tightly in a scaling near
    # its own (Newton rescales at its refreshes, else the next pass does)
    if isinstance(guess, SimulationResult):
        starts = [lambda: (_history_profile(model, guess), 1e-4)]
    elif guess is not None:
        starts = [lambda: (_warm_profile(guess, solver), 1e-4)]
    else:
        starts = _cold_starts(model, solver, p)
    profile, min_twist_scale = starts[0]()
    passes = MESH_PASSES if model.kind == "flexible" and follow_kinks else 1
    rough = guess is None
    mesh = solver.kink_mesh.mesh(profile.twists if follow_kinks else None)
    solves, chord = [], None  # the solves on every mesh, and the condensed Jacobian the next one starts with
    n_pass = 0
    follow = follow_kinks and model.kind == "flexible"
    while True:
        # a cold start's first pass moves the mesh from the guess's kinks within its Newton steps;
        # later passes (and warm starts) move it between solves, from converged solutions, which
        # leaves the kinks far closer to their boundaries than the tolerance
        sol, chord = solve_on_mesh(solver, p, profile, mesh, rough=rough, min_twist_scale=min_twist_scale, chord=chord,
                                   follow_kinks=follow and rough)
        solves.append(sol)
        for start in starts[1:] if rough and not sol.converged else ():
            profile, min_twist_scale = start()
            mesh = solver.kink_mesh.mesh(profile.twists if follow_kinks else None)
            sol, chord = solve_on_mesh(solver, p, profile, mesh, rough=True, min_twist_scale=min_twist_scale,
                                       follow_kinks=follow)
            solves.append(sol)
            if sol.converged:
                break
        if not sol.converged:
            break
        mesh = solver.layout.unpack(sol.p_nlp).mesh  # Newton moves it with the kinks
        profile = Profile.collocated(solver.colloc.scheme, sol.y_nodes, mesh)
        new_mesh = solver.moved_mesh(sol.y_nodes, mesh) if follow_kinks else None
        n_pass += 1
        # a kink a distance d off its boundary costs a relative error ~ 8 d^2 in the mean speed
        settled = passes == 1 or new_mesh is None or n_pass >= passes
        if settled and (well_scaled(solver, sol) or n_pass > passes):
            break
        # the next pass starts from this solution resampled on the moved mesh, in its own scaling
        mesh, rough, min_twist_scale = (mesh if new_mesh is None else new_mesh), False, 1e-4
    orbit = periodic_orbit(model, solver, p, mesh, sol, sum(s.iterations for s in solves), time.perf_counter() - t0)
    newton_steps = sum(s.newton_steps for s in solves)
    orbit = replace(orbit, newton_steps=newton_steps, ipopt_iterations=orbit.iterations - newton_steps,
                    ipopt_time=sum(s.ipopt_time for s in solves))
    route = "cold start" if guess is None else "warm start"
    orbit = checked(model, solver, replace(orbit, route=route))
    if not orbit.converged and guess is None and fallback:
        orbit = _fall_back(model, p, orbit, dict(intervals=intervals, degree=degree, tolerance=tolerance,
                                                 follow_kinks=follow_kinks), t0)
    return orbit


def checked(model: EngineModel, solver: SteadySolver, orbit: PeriodicOrbit) -> PeriodicOrbit:
    """``orbit`` with its self-check (:mod:`.selfcheck`) when it converged; one that fails it is
    marked not converged, the reason in its status."""
    if not orbit.converged:
        return orbit
    from .selfcheck import check_orbit

    check = check_orbit(model, solver, orbit)
    if check.passed:
        return replace(orbit, self_check=check.summary())
    return replace(orbit, converged=False, status=f"self-check failed: {check.reason}", self_check=check.summary())


def failure_message(orbit: PeriodicOrbit) -> str:
    """Why a steady solve failed, one line."""
    if orbit.status.startswith("self-check failed"):
        return f"steady state not confirmed: {orbit.status}"
    ipopt, _, diagnosis = orbit.status.partition("; ")  # the fallback's diagnosis follows IPOPT's status
    return (f"steady state not found: IPOPT {ipopt} after {orbit.ipopt_iterations} iterations "
            f"(from {orbit.newton_steps} condensed Newton steps) "
            f"(max residual {orbit.max_residual:.3g}){'; ' + diagnosis if diagnosis else ''}")


def _fall_back(model: EngineModel, p: np.ndarray, best: PeriodicOrbit, settings: dict, t0: float) -> PeriodicOrbit:
    """The routes of :mod:`.fallback` after a failed cold start: the first orbit one reaches, with
    the route in ``route``; else ``best`` with what a march from it does in ``status``; all
    within ``solver.fallback_time_limit`` seconds (else ``best``, the route ``none: time limit``)."""
    from . import fallback

    limit = model.config.solver.fallback_time_limit or fallback.TIME_LIMIT
    deadline = time.perf_counter() + limit
    base = dict(zip(model.parameter_names, p.tolist()))
    # the steps are warm starts: a few iterations each, or a smaller step
    stepping = replace(model, config=model.config.with_overrides({"solver.max_iterations": fallback.STEP_ITERATIONS}))

    def solve(parameters, guess):
        return steady_state_on_mesh(model if guess is None else stepping, guess=guess, parameters=parameters,
                                    fallback=False, **settings)

    tried = []
    for route in fallback.routes(model, p):
        if time.perf_counter() >= deadline:
            break
        tried.append(route.name)
        orbit = fallback.follow(route, base, solve, deadline)
        if orbit is not None:
            return replace(orbit, route=route.name, solve_time=time.perf_counter() - t0)
    sentence = "no march"
    if time.perf_counter() < deadline:
        outcome, sentence, history = fallback.march(model, p, best, deadline)
        if outcome == "settles":
            orbit = solve(base, history)
            if orbit.converged:
                return replace(orbit, route="march (CVODES) from the best iterate, then collocation",
                               solve_time=time.perf_counter() - t0)
        if outcome != "unfinished":
            return replace(best, route=f"none: the march {outcome}", solve_time=time.perf_counter() - t0,
                           status=f"{best.status}; no fallback route converged; {sentence}")
    routes = f"{len(tried)} route{'s' * (len(tried) != 1)} tried without success" + (f" ({'; '.join(tried)})" if tried else "")
    return replace(best, route="none: time limit", solve_time=time.perf_counter() - t0,
                   status=f"{best.status}; the fallback stopped at its time limit of {limit:g} s "
                          f"(solver.fallback_time_limit): {routes}; {sentence}")


def start_on_mesh(solver: SteadySolver, p: np.ndarray, profile: Profile, mesh: np.ndarray,
                  min_twist_scale: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """``(w0, p_nlp)``: the profile at the nodes of ``mesh``, scaled by :meth:`SteadySolver.scaling`."""
    colloc = solver.colloc
    nodes = profile.at(colloc.nodes(mesh).ravel()).reshape(colloc.intervals, colloc.degree + 1, colloc.ny)
    return solver.scaled(nodes, p, mesh, min_twist_scale=min_twist_scale)


def _solution(solver: SteadySolver, w: np.ndarray, p_nlp: np.ndarray, residual: float, converged: bool,
              **fields) -> MeshSolution:
    """A :class:`MeshSolution` at ``w``; converged only if also finite and rotating (the load
    angle must advance: it is the independent variable)."""
    y_nodes = solver.node_values(w, p_nlp)
    converged = converged and bool(np.all(np.isfinite(w))) and bool(np.all(y_nodes[:, -1] > 0))
    return MeshSolution(w=w, p_nlp=p_nlp, y_nodes=y_nodes.ravel(), residual=residual, converged=converged, **fields)


def near_scaling(solver: SteadySolver, y_nodes: np.ndarray, p_nlp: np.ndarray) -> bool:
    """Whether the scaling ``p_nlp`` packs is near the one of the node values ``y_nodes``
    (:meth:`SteadySolver.scaling`): every scale within a factor 2 (residuals measured in either
    are within a factor 2), the offsets within 5 % of the scale (the deviations, from which the
    twist rates are formed, stay small)."""
    nlp = solver.layout.unpack(p_nlp)
    scale, offset = solver.scaling(y_nodes)
    return bool(np.all(np.abs(np.log(scale / nlp.scale)) <= math.log(2.0))
                and np.all(np.abs(offset - nlp.offset) <= 5e-2 * nlp.scale))


def refitted(solver: SteadySolver, w: np.ndarray, p_nlp: np.ndarray, follow_kinks: bool
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(w, p_nlp)`` of the iterate ``w`` on the mesh through its kinks (with ``follow_kinks``,
    when a kink lies more than :data:`MESH_TOLERANCE` off its boundary: the polynomials
    resampled there) and in the scaling of its own node values (:meth:`SteadySolver.scaling`),
    unless the mesh stays and the scaling is near (:func:`near_scaling`)."""
    nlp = solver.layout.unpack(p_nlp)
    y = solver.node_values(w, p_nlp)
    new_mesh = solver.moved_mesh(y.ravel(), nlp.mesh) if follow_kinks else None
    if new_mesh is not None:
        return start_on_mesh(solver, nlp.p, Profile.collocated(solver.colloc.scheme, y, nlp.mesh), new_mesh)
    return (w, p_nlp) if near_scaling(solver, y, p_nlp) else solver.scaled(y, nlp.p, nlp.mesh)


def newton_on_mesh(solver: SteadySolver, w: np.ndarray, p_nlp: np.ndarray, chord: Chord | None = None,
                   follow_kinks: bool = False) -> tuple[MeshSolution, Chord | None, float]:
    """Newton's method on the steady collocation system from ``w`` (scaled, on the mesh, as
    ``p_nlp`` packs it), with the condensed Jacobian (:mod:`.condensation`).

    ``chord``: a condensed Jacobian from a nearby solve (the previous mesh, another scaling) to
    start with. A Jacobian is kept while the residual falls at least tenfold per step (chord
    steps evaluate the residual alone) and refreshed otherwise; a refresh first rescales the
    iterate from its own node values and, with ``follow_kinks``, moves it onto the mesh through
    its kinks (:func:`refitted`: a cold start's scaling and mesh come from the guess). A chord
    step that the rate of the one before puts at the target is evaluated with its Jacobian,
    so that a solve ending there has the condensed Jacobian and the period of its solution.
    The first step with a fresh Jacobian may raise max |residual| up to tenfold, every later one
    must halve it, else the steps end (no globalization: IPOPT has it, and the solve stays near
    its start). Converged: max |residual| <= 100 times the solver's rounding floor, as IPOPT's
    solutions; the steps go on below that while each gains tenfold, down to 1/100 of the floor
    (rounding stops them earlier). At most :data:`NEWTON_MAX_STEPS` steps (and the solver's
    ``max_iterations``). Returns the solution (the last iterate, on the mesh and in the scaling
    of its ``p_nlp``; with the condensed Jacobian and the period when its last evaluation was
    there), the last Jacobian made and max |residual| at the start.
    """
    colloc, floor = solver.colloc, solver.residual_floor
    max_steps = min(NEWTON_MAX_STEPS, solver.max_iterations)
    steps, status, start, first, rate = 0, "Newton: too many steps", math.inf, True, None
    target = 1e-2 * floor
    nlp = solver.layout.unpack(p_nlp)

    def evaluate(w, fresh: bool):
        """(residual, the collocation system when ``fresh``) at ``w``."""
        args = (w, nlp.p, nlp.scale, nlp.offset, nlp.mesh)
        if not fresh:
            return colloc.evaluate_residual(*args), None
        system = colloc.evaluate_system(*args)
        return system.g, system

    try:
        g, system = evaluate(w, chord is None)
        made = system  # the evaluation the chord was made at
        if system is not None:
            chord = Chord.of(system, colloc.ny, nlp.scale, colloc.kinematic_states)
        residual = start = float(np.max(np.abs(g)))
        while steps < max_steps and np.isfinite(residual) and residual > target:
            trial = w - chord.step(g, nlp.scale)
            g_trial, trial_system = evaluate(trial, system is None and rate is not None and rate * residual <= target)
            new = float(np.max(np.abs(g_trial)))
            steps += 1
            if trial_system is not None and target < new <= floor:
                w, g, residual, system = trial, g_trial, new, trial_system
                break  # a step predicted to reach the target that ends within the floor: rounding
            if residual <= 100 * floor and not new < 0.1 * residual:
                # converged: at the rounding floor, or the chord steps slow down there; an iterate
                # with its Jacobian is kept unless the step halves its residual
                if new < (0.5 if system is not None and trial_system is None else 1.0) * residual:
                    w, g, residual, system = trial, g_trial, new, trial_system
                break
            # the first full step may overshoot tenfold, later ones must halve the residual
            if not new < (10 if system is not None and first else 0.5) * residual:
                if system is not None:
                    status = "Newton diverged" if new > residual else "Newton: stalled"
                    break
            else:
                chord_step, gain = system is None, new / residual
                first = first and chord_step
                # the rate predicted for the next (chord) step: a chord step's own, a fresh
                # Jacobian's (whose error follows the iterate's) 100 times its step's
                rate = gain if chord_step else 100 * gain
                w, g, residual, system = trial, g_trial, new, trial_system
                if system is not None:
                    chord, made = Chord.of(system, colloc.ny, nlp.scale, colloc.kinematic_states), system
                # a step gaining less than tenfold, or chord steps at a rate that needs more than
                # CHORD_STEPS further ones to the target, end the Jacobian (before convergence)
                slow = gain > 0.1 or (chord_step and gain > 0 and math.log(target / new) < CHORD_STEPS * math.log(gain))
                if system is not None or not slow or residual <= 100 * floor:
                    continue
            w, p_nlp = refitted(solver, w, p_nlp, follow_kinks)
            nlp = solver.layout.unpack(p_nlp)
            g, system = evaluate(w, True)
            chord, made = Chord.of(system, colloc.ny, nlp.scale, colloc.kinematic_states), system
            residual, rate = float(np.max(np.abs(g))), None
    except np.linalg.LinAlgError:
        residual, status = math.inf, "Newton: singular Jacobian"
    converged = residual <= 100 * floor
    extra = {}
    if system is not None:
        if made is not system:
            chord = Chord.of(system, colloc.ny, nlp.scale, colloc.kinematic_states)
        extra = {"condensed": chord.condensation, "period": system.period}
    return _solution(solver, w, p_nlp, residual, converged, status="Newton converged" if converged else status,
                     iterations=steps, newton_steps=steps, **extra), chord, start


def ipopt_on_mesh(solver: SteadySolver, w0: np.ndarray, p_nlp: np.ndarray, rough: bool = False) -> MeshSolution:
    """One IPOPT solve of the steady NLP from ``w0`` (``rough``: the loose tolerance)."""
    nlpsol = solver.rough if rough else solver.solver
    t0 = time.perf_counter()
    sol = nlpsol(x0=w0, p=p_nlp, lbg=0, ubg=0)
    elapsed = time.perf_counter() - t0
    stats = nlpsol.stats()
    residual = float(np.max(np.abs(np.asarray(sol["g"]))))
    converged = bool(stats["success"]) and residual <= (1e5 if rough else 100) * solver.residual_floor
    return _solution(solver, np.asarray(sol["x"]).ravel(), p_nlp, residual, converged,
                     status=str(stats["return_status"]), iterations=int(stats["iter_count"]), ipopt_time=elapsed)


def solve_on_mesh(solver: SteadySolver, p: np.ndarray, profile: Profile, mesh: np.ndarray, rough: bool = False,
                  min_twist_scale: float = 1e-4, chord: Chord | None = None, follow_kinks: bool = False
                  ) -> tuple[MeshSolution, Chord | None]:
    """The steady state from the profile as guess on ``mesh`` (unknowns scaled by
    :meth:`SteadySolver.scaling`): condensed Newton steps (:func:`newton_on_mesh`, from
    ``chord`` if given; with ``follow_kinks`` they move the mesh with the kinks), then IPOPT if
    they do not converge (``rough``: to the loose tolerance), from Newton's last iterate if
    that is 100 times closer than the guess, else from the guess.
    Returns the solution (on the mesh its ``p_nlp`` packs), its iterations both Newton's and
    IPOPT's, and Newton's last condensed Jacobian for the next mesh (None after IPOPT)."""
    w0, p_nlp = start_on_mesh(solver, p, profile, mesh, min_twist_scale)
    newton, chord, start = newton_on_mesh(solver, w0, p_nlp, chord, follow_kinks)
    if newton.converged:
        return newton, chord
    w, p_start = (newton.w, newton.p_nlp) if newton.residual <= 1e-2 * start else (w0, p_nlp)
    sol = ipopt_on_mesh(solver, w, p_start, rough)
    return replace(sol, iterations=sol.iterations + newton.newton_steps, newton_steps=newton.newton_steps), None


def well_scaled(solver: SteadySolver, sol: MeshSolution) -> bool:
    """Whether ``sol`` is converged to the tight tolerance in a scaling near the one of its own
    node values (:func:`near_scaling`; the cold start's scaling comes from the guess)."""
    return sol.residual <= 100 * solver.residual_floor and near_scaling(solver, sol.y_nodes, sol.p_nlp)


def evaluate_system(solver: SteadySolver, w: np.ndarray, p_nlp: np.ndarray) -> SystemEvaluation:
    """The collocation system at ``w`` (residual, per-interval Jacobians, period quadrature)."""
    nlp = solver.layout.unpack(p_nlp)
    return solver.colloc.evaluate_system(w, nlp.p, nlp.scale, nlp.offset, nlp.mesh)


def floquet_multipliers(solver: SteadySolver, w: np.ndarray, p_nlp: np.ndarray, blocks=None) -> np.ndarray:
    """Multipliers of the cycle map, largest modulus first (condensed collocation Jacobian);
    ``blocks`` = (J_res, J_end) at ``w`` when the caller has them already."""
    if blocks is None:
        system = evaluate_system(solver, w, p_nlp)
        blocks = system.j_res, system.j_end
    return solver.colloc.monodromy_multipliers(*(np.asarray(m) for m in blocks))


def periodic_orbit(model: EngineModel, solver: SteadySolver, p: np.ndarray, mesh: np.ndarray, sol: MeshSolution,
                   iterations: int, solve_time: float, outputs: bool = True) -> PeriodicOrbit:
    """The :class:`PeriodicOrbit` of a solution on ``mesh`` at the parameters ``p``.

    With ``outputs=False`` (branch points) the waveforms hold only the load speed and, flexible,
    the output twist, not every model output (torques, accelerations). The period and the
    Floquet blocks come from ``sol`` where it has them, else they are evaluated here.
    """
    colloc = solver.colloc
    w, p_nlp, y_nodes = sol.w, sol.p_nlp, sol.y_nodes
    if sol.condensed is None and sol.blocks is None:  # one evaluation: the Floquet blocks and the period
        system = evaluate_system(solver, w, p_nlp)
        sol = replace(sol, blocks=(system.j_res, system.j_end), period=system.period if sol.period is None else sol.period)
    period = sol.period if sol.period is not None else float(solver.period(w, p_nlp))
    values = colloc.node_values(y_nodes)
    s, y = colloc.evaluate(y_nodes, mesh, SAMPLES_PER_INTERVAL)
    times = orbits.cumulative_time(colloc.scheme, values[:, :, -1], mesh, SAMPLES_PER_INTERVAL)
    if mesh[0] != 0.0:  # the flexible mesh starts at a kink a little off 0: report from 0 to 720 deg
        s, y, times = _from_zero(colloc, y_nodes, mesh, s, y, times, period)
    if outputs:
        signals = model.evaluate_outputs(full_states(model, s, y), p)
    else:
        signals = {"speed": y[:, -1]}
        if model.kind == "flexible":
            signals[f"twist_{model.cylinders}_load"] = y[:, model.cylinders - 1]
    speed_min, speed_max, twist_max = speed_and_twist_extremes(model, colloc.scheme, values)
    mean_speed = colloc.period / period
    try:
        multipliers = condensation.multipliers(sol.condensed.transfer) if sol.condensed is not None else \
            floquet_multipliers(solver, w, p_nlp, sol.blocks)
    except np.linalg.LinAlgError:
        multipliers = np.array([np.nan])
    stable = bool(np.all(np.abs(multipliers) < 1.0)) if np.all(np.isfinite(multipliers)) else False
    waveforms = {"crank_angle_deg": np.degrees(s), "time_s": times, **signals}
    return PeriodicOrbit(
        converged=sol.converged,
        mean_speed=mean_speed,
        period=period,
        speed_min=speed_min,
        speed_max=speed_max,
        cyclic_irregularity=(speed_max - speed_min) / mean_speed,
        twist_max=twist_max,
        stable=stable,
        floquet_multipliers=multipliers,
        status=sol.status,
        iterations=iterations,
        max_residual=sol.residual,
        solve_time=solve_time,
        intervals=colloc.intervals,
        degree=colloc.degree,
        model=model.kind,
        config_name=model.config.name,
        parameters=dict(zip(model.parameter_names, p.tolist())),
        waveforms=waveforms,
        orbit_state_names=list(orbit_state_names(model)),
        orbit_s=s,
        orbit_y=y,
        mesh=mesh,
        node_values=values,
    )


def speed_and_twist_extremes(model: EngineModel, scheme, values: np.ndarray) -> tuple[float, float, float]:
    """``(speed_min, speed_max, twist_max)`` of an orbit with node values ``values`` (K, d + 1, ny):
    the load speed's extremes [rad/s] and ``max |theta_N - psi|`` [rad] (0 for the rigid model);
    NaN for node values that are not all finite (a diverged solve)."""
    speed_min, speed_max, twist_max = stack_speed_and_twist_extremes(model, scheme, np.asarray(values)[None])[0]
    return float(speed_min), float(speed_max), float(twist_max)


def stack_speed_and_twist_extremes(model: EngineModel, scheme, values: np.ndarray) -> np.ndarray:
    """:func:`speed_and_twist_extremes` of P orbits at once (``values`` (P, K, d + 1, ny)): (P, 3)."""
    values = np.asarray(values, dtype=float)
    out = np.full((values.shape[0], 3), math.nan)
    finite = np.all(np.isfinite(values), axis=(1, 2, 3))
    if not finite.any():
        return out
    values = values[finite]
    if model.kind == "flexible":
        found = orbits.stack_extremes(scheme, values[..., -1], values[..., model.cylinders - 1])
        out[finite] = np.column_stack([found[:, 0, 0], found[:, 0, 1], np.max(np.abs(found[:, 1]), axis=1)])
    else:
        out[finite] = np.column_stack([orbits.stack_extremes(scheme, values[..., -1])[:, 0], np.zeros(len(values))])
    return out


def _from_zero(colloc, y_nodes, mesh, s, y, times, period):
    """Samples over [s0, s0 + L] (s0 a few mrad off 0, L the orbit's span: 4 pi per cycle) as
    samples over [0, L]: the samples taken modulo L and sorted, with the orbit evaluated at
    exactly 0 and L."""
    span = colloc.period
    t_zero = float(np.interp(0.0, s, times)) if s[0] < 0.0 else float(np.interp(span, s, times)) - period
    wrapped = np.mod(s[:-1], span)
    order = np.argsort(wrapped)
    s_new = np.concatenate([[0.0], wrapped[order], [span]])
    y0 = colloc.interpolate(y_nodes, mesh, np.array([0.0]))
    y_new = np.vstack([y0, y[:-1][order], y0])
    t_new = np.concatenate([[0.0], np.mod(times[:-1][order] - t_zero, period), [period]])
    keep = np.concatenate([[True], np.diff(s_new) > 1e-12])  # drop a sample that falls on 0 again
    return s_new[keep], y_new[keep], t_new[keep]


def full_states(model: EngineModel, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    if model.kind == "rigid":
        return np.vstack([s, y[:, 0]])
    n = model.cylinders
    return np.vstack([s[None, :] + y[:, :n].T, s[None, :], y[:, n:].T])
