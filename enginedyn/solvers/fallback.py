"""Fallbacks of a steady solve whose cold start fails (docs/reliability.md).

Each route solves a nearby problem that converges from a cold start and follows it to the
target by warm-started solves along a homotopy ``p(lambda)``, ``lambda`` from 0 to 1 with step
halving:

* ``rigid`` (flexible model, tried first): the rigid model of the same engine, its speed
  profile with the static twist as the start of the flexible engine with its shaft a thousand
  times stiffer, softened geometrically to the target's stiffness;
* ``p_eff``: half the target's mean effective pressure (a smaller drive: weaker vibration),
  raised to the target;
* ``damping``: every damper ten times stronger, weakened geometrically to the target's;
* ``p_eff`` from a quarter of the target's.

When no route reaches the target, a bounded march (CVODES) from the best iterate tells what the
engine does: it ``settles`` on a periodic motion (which is then solved for), ``diverges``,
``stalls`` (the speed reaches 0; the energy balance gives the minimum p_eff) or stays
``aperiodic`` (no settling within the march; the Floquet multipliers of the nearest orbit found
are reported).

The whole fallback is held to ``solver.fallback_time_limit`` seconds (default
:data:`TIME_LIMIT`), checked before every solve and after every part of the march: when it is
reached the routes left are not tried and the march ends where it is.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..physics.cycle import CYCLE
from .orbit import WarmStart

P_EFF = "operating_point.mean_effective_pressure"
P_EFF_STARTS = (0.5, 0.25)  # of the target's p_eff
DAMPING_FACTOR = 10.0
STIFFNESS_FACTOR = 1e3
MAX_SOLVES = 12  # warm-started solves per route
STEP_ITERATIONS = 25  # IPOPT iterations of a warm-started step
MIN_STEP = 1.0 / 16  # of the homotopy parameter: a route that needs smaller steps meets a fold
MARCH_CYCLES = 150  # the bounded march from the best iterate
MARCH_PART = 25  # cycles marched between two looks at the clock (and at whether the march has settled)
TIME_LIMIT = 60.0  # [s] of the whole fallback, unless solver.fallback_time_limit says otherwise
SETTLED = 1e-5  # relative change of the cycle duration over the last cycles of a settled march


@dataclass(frozen=True)
class Route:
    """A homotopy from a start problem (``lambda = 0``) to the target (``lambda = 1``)."""

    name: str
    start: dict[str, float]  # parameters of the start problem
    target: dict[str, float]  # the same keys at the target
    geometric: bool  # interpolate log(value) (factors), else the value
    guess: object = None  # warm start of the start problem (None: its cold start)

    def parameters(self, lam: float) -> dict[str, float]:
        if lam >= 1.0:
            return dict(self.target)
        out = {}
        for key, a in self.start.items():
            b = self.target[key]
            out[key] = a * (b / a) ** lam if self.geometric and a > 0 and b > 0 else a + lam * (b - a)
        return out


def routes(model, p: np.ndarray) -> list[Route]:
    """The homotopies tried, in order (see the module docstring): a flexible engine from its rigid
    model first (the vibration, which the cold start misses, then grows from zero)."""
    value = lambda key: float(p[model.parameter_index(key)])  # noqa: E731
    names = model.parameter_names
    p_eff = value(P_EFF)
    lower = [Route(f"continuation in p_eff from {f * p_eff:.4g} Pa", {P_EFF: f * p_eff}, {P_EFF: p_eff}, False)
             for f in P_EFF_STARTS]
    out = [lower[0]]
    dampers = [k for k in names if ("damping" in k and not k.startswith("load.vehicle")) and value(k) > 0]
    if dampers:
        out.append(Route(f"continuation in damping from {DAMPING_FACTOR:g} times every damper",
                         {k: DAMPING_FACTOR * value(k) for k in dampers}, {k: value(k) for k in dampers}, True))
    out += lower[1:]
    if model.kind == "flexible":
        springs = [k for k in names if k.endswith("_stiffness")]
        stiff = {k: STIFFNESS_FACTOR * value(k) for k in springs}
        out.insert(0, Route(f"rigid model, then continuation in stiffness from {STIFFNESS_FACTOR:g} times",
                            stiff, {k: value(k) for k in springs}, True, guess=lambda: _rigid_guess(model, p, stiff)))
    return out


def _rigid_guess(model, p: np.ndarray, stiff: dict[str, float]) -> WarmStart | None:
    """The steady state of the rigid model of the engine, with the static twists of the stiffened
    shaft, as a warm start of the flexible one (None when the rigid model has none)."""
    from ..models import build_model
    from .periodic import balance_speed, static_twists, steady_state_on_mesh

    rigid = build_model(model.config.with_overrides({"model": "rigid"}))
    shared = {k: float(p[model.parameter_index(k)]) for k in rigid.parameter_names if k in model.parameter_names}
    orbit = steady_state_on_mesh(rigid, guess=None, parameters=shared, intervals=None, degree=None, tolerance=None,
                                 follow_kinks=True, fallback=False)
    if not orbit.converged:
        return None
    p_stiff = model.parameters({**dict(zip(model.parameter_names, p)), **stiff})
    twists = static_twists(model, p_stiff, balance_speed(model, p_stiff))
    speed = np.asarray(orbit.node_values)[:, :, :1]
    n = model.cylinders
    values = np.concatenate([np.broadcast_to(twists, speed.shape[:2] + (n,)), np.repeat(speed, n + 1, axis=2)], axis=2)
    return WarmStart(mesh=np.asarray(orbit.mesh), node_values=values, degree=int(orbit.degree))


def follow(route: Route, base: dict[str, float], solve, deadline: float = float("inf")):
    """The target's orbit reached along ``route`` (None if the route fails within
    :data:`MAX_SOLVES` solves, or the clock (:func:`time.perf_counter`) reaches ``deadline``
    before it does).

    ``solve(parameters, guess)`` is a steady solve without fallback at the parameters ``base``
    updated with ``parameters``.
    """
    if time.perf_counter() >= deadline:
        return None
    guess = route.guess() if callable(route.guess) else route.guess
    orbit = solve({**base, **route.start}, guess)
    solves = 1
    if not orbit.converged:
        return None
    lam, step = 0.0, 0.25
    while lam < 1.0 and solves < MAX_SOLVES and time.perf_counter() < deadline:
        trial = min(1.0, lam + step)
        new = solve({**base, **route.parameters(trial)}, orbit)
        solves += 1
        if new.converged:
            orbit, lam, step = new, trial, min(0.5, 1.5 * step)
        else:
            step /= 2
            if step < MIN_STEP:
                return None
    return orbit if lam >= 1.0 else None


def march(model, p: np.ndarray, best, deadline: float = float("inf")) -> tuple[str, str, object | None]:
    """``(outcome, sentence, history)`` of a bounded march from the best iterate ``best`` (an
    unconverged PeriodicOrbit): ``settles``, ``diverges``, ``stalls``, ``aperiodic`` or, when the
    clock reaches ``deadline`` first, ``unfinished``. The march goes in parts of
    :data:`MARCH_PART` cycles, each from the end of the last (``history``: the last part), and
    ends early once it has settled."""
    from .periodic import NoSteadyState, balance_speed
    from .simulate import simulate

    try:
        omega = balance_speed(model, p)
    except NoSteadyState as exc:
        return "stalls", str(exc), None
    y0 = np.asarray(best.node_values)[0, 0] if best.node_values is not None else None
    if y0 is None or not np.all(np.isfinite(y0)) or y0[-1] <= 0:
        y0 = None
    n = model.cylinders
    if model.kind == "rigid":
        x0 = np.array([0.0, y0[0] if y0 is not None else omega])
    else:
        start = y0 if y0 is not None else np.concatenate([np.zeros(n), np.full(n + 1, omega)])
        x0 = np.concatenate([start[:n], [0.0], start[n:]])
    period, bound = CYCLE / x0[-1], 10 * max(omega, x0[-1])  # a speed above the bound diverges
    engine = replace(model, p0=p)
    minimum = model.energy_balance(p).minimum_p_eff
    marched, history = 0, None
    while marched < MARCH_CYCLES:
        if time.perf_counter() >= deadline:
            return "unfinished", (f"the march from the best iterate was stopped by the time limit after {marched} "
                                  f"cycles"), history
        history = simulate(engine, MARCH_PART * period, x0=x0, dt=period / 200, progress=False, on_failure="ignore")
        marched += MARCH_PART
        if history.info.get("stalled"):
            return "stalls", (f"a march from the best iterate stalls (the engine stops within {marched} cycles; "
                              f"a rotating steady state needs p_eff > {minimum:.6g} Pa)"), history
        speed = np.asarray(history.states[model.state_names[-1]])
        if history.info.get("status") == "failed" or not np.all(np.isfinite(speed)) or speed.max() > bound:
            return "diverges", f"a march from the best iterate diverges ({history.info.get('message') or 'speed unbounded'})", history
        periods = np.diff(_cycle_times(model, history))
        if periods.size >= 4 and np.max(np.abs(np.diff(periods[-4:]))) < SETTLED * periods[-1]:
            return "settles", f"a march of {marched} cycles from the best iterate settles on a periodic motion", history
        x0 = np.array([history.states[name][-1] for name in model.state_names])
        period = periods[-1] if periods.size else period
    mult = np.asarray(best.floquet_multipliers, dtype=complex)
    shown = ", ".join(f"{abs(m):.4g}" for m in mult[:4]) if mult.size and np.all(np.isfinite(mult)) else "unknown"
    return "aperiodic", (f"a march of {MARCH_CYCLES} cycles from the best iterate stays aperiodic (quasi-periodic or "
                         f"chaotic); the nearest orbit found has Floquet multipliers of modulus {shown}"), history


def _cycle_times(model, history) -> np.ndarray:
    """The times [s] at which the load angle passes a multiple of 720 deg (linear interpolation)."""
    psi = np.asarray(history.states[model.coordinate_names[-1]])
    t = np.asarray(history.t)
    i = np.flatnonzero(np.diff(np.floor(psi / CYCLE)) > 0)
    target = CYCLE * np.floor(psi[i + 1] / CYCLE)
    return t[i] + (target - psi[i]) / (psi[i + 1] - psi[i]) * (t[i + 1] - t[i])
