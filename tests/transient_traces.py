"""Transient test traces: ``simulate`` segments chained cycle by cycle, each with its own misfire levels."""

import math

import numpy as np

from enginedyn.io.traces import validate_trace
from enginedyn.physics.cycle import CYCLE
from enginedyn.results import SimulationResult
from enginedyn.sensors import CrankWheel
from enginedyn.sensors.synthetic import Motion
from enginedyn.solvers.simulate import simulate

STEP = 1e-4  # [s] largest output step of a segment (cubic Hermite between the samples)
RTOL, ATOL = 1e-12, 1e-11  # CVODES tolerances: the truth of the noise-free tests


def _to_angle(model, x0, target: float, parameters: dict):
    """The CVODES history from ``x0`` until the reference angle reaches ``target`` [rad]: once past it,
    then again from ``x0`` for exactly the time at which the first run crosses it (cubic Hermite)."""
    ref = model.nq - 1
    guess = 1.2 * (target - x0[ref]) / x0[model.nq + ref]
    run = simulate(model, guess, x0=x0, parameters=parameters, dt=guess / math.ceil(guess / STEP), rtol=RTOL, atol=ATOL, progress=False)
    a, v = run.states[model.coordinate_names[ref]], run.states[model.state_names[model.nq + ref]]
    i = int(np.searchsorted(a, target)) - 1
    h = run.t[i + 1] - run.t[i]
    s = (target - a[i]) / (a[i + 1] - a[i])
    for _ in range(20):  # Newton on the Hermite cubic of the angle
        value = ((2 * s**3 - 3 * s**2 + 1) * a[i] + (s**3 - 2 * s**2 + s) * h * v[i]
                 + (-2 * s**3 + 3 * s**2) * a[i + 1] + (s**3 - s**2) * h * v[i + 1]) - target
        slope = ((6 * s**2 - 6 * s) * a[i] + (3 * s**2 - 4 * s + 1) * h * v[i]
                 + (-6 * s**2 + 6 * s) * a[i + 1] + (3 * s**2 - 2 * s) * h * v[i + 1])
        s -= value / slope
    duration = run.t[i] + s * h
    return simulate(model, duration, x0=x0, parameters=parameters, dt=duration / math.ceil(duration / STEP), rtol=RTOL,
                    atol=ATOL, progress=False)


def transient_history(model, levels, *, start_deg: float, end_deg: float, speed: float, parameters=None) -> SimulationResult:
    """A history from ``start_deg`` (every coordinate there, turning at ``speed`` [rad/s]) to
    ``end_deg`` [crank deg], the misfire levels ``levels[c]`` (one per cylinder) in the cycle
    from 720 c deg (the first row: the cycle holding ``start_deg``)."""
    first = math.floor(start_deg / 720.0)
    x = np.concatenate([np.full(model.nq, math.radians(start_deg)), np.full(model.nq, speed)])
    t, states, offset = [], {name: [] for name in model.state_names}, 0.0
    for c, cycle_levels in enumerate(levels, start=first):
        target = min(CYCLE * (c + 1), math.radians(end_deg))
        values = dict(parameters or {})
        values.update({f"operating_point.misfire.{j + 1}": float(m) for j, m in enumerate(cycle_levels)})
        run = _to_angle(model, x, target, values)
        skip = 1 if t else 0
        t.append(run.t[skip:] + offset)
        for name in model.state_names:
            states[name].append(run.states[name][skip:])
        offset += run.t[-1]
        x = np.array([run.states[name][-1] for name in model.state_names])
        if target >= math.radians(end_deg) - 1e-12:
            break
    return SimulationResult(t=np.concatenate(t), states={k: np.concatenate(v) for k, v in states.items()}, outputs={},
                            reference=model.coordinate_names[-1])


def edge_trace(history: SimulationResult, *, noise_rel: float = 0.0, seed: int = 0, wheel: CrankWheel = CrankWheel()):
    """The trace of a 60-2 wheel (no tooth errors) on the flywheel of ``history``: every edge in its
    span, the mean speed since the previous edge times ``1 + noise_rel n``."""
    deg = np.degrees(history.states[history.reference])
    pitch = 360.0 / wheel.positions
    revs = np.arange(math.floor(deg[0] / 360.0), math.ceil(deg[-1] / 360.0) + 1)
    edges = (np.degrees(wheel.edges(1))[None, :] + 360.0 * revs[:, None]).ravel()
    edges = edges[(edges >= deg[0] + 1e-9) & (edges <= deg[-1] - 1e-9)]
    motion = Motion.history(history, extra_deg=edges)
    times = motion.time_at(edges)
    speed = np.radians(np.diff(edges)) / np.diff(times)
    speed = np.concatenate([[np.radians(pitch) / (times[1] - times[0])], speed])
    speed = speed * (1.0 + noise_rel * np.random.default_rng(seed).standard_normal(speed.size))
    return validate_trace({"crank_angle_deg": edges, "speed_rad_s": speed, "time_s": times - times[0]}, "transient")
