"""Synthetic speed traces of a steady orbit or a simulated transient as a crank-wheel sensor gives them (wheels: :mod:`.wheel`).

A wheel ``"60-2"`` on the flywheel has 60 tooth positions 6 deg apart with the last two missing:
58 edges per revolution at ``k * 6 deg`` (k = 0..57, edge 0 at cylinder 1's firing TDC) and a
gap of 18 deg. The sensor timestamps every edge; the speed reported at an edge is the mean speed
since the previous edge, nominal angle step over time step. A real wheel's edges sit a little
off their nominal angles (tooth errors ``e_k``, the same every revolution); the sensor does not
know them, so they distort the speed by ``-v (e_end - e_start) / step``.

A trace (the columns of docs/identification.md) has one row per edge: the edge's nominal angle
``crank_angle_deg`` (cumulative; of the flywheel, or of throw 1 with the wheel on the crank),
``speed_rad_s`` = mean speed since the previous row's edge, and ``time_s`` = the edge's timestamp.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..physics.cycle import CYCLE_DEG
from .wheel import CrankWheel

DEFAULT_TOOTH_ERROR_DEG = 0.05  # standard deviation of a production wheel's edge positions [deg]
DEFAULT_NOISE_REL = 1e-3  # relative white noise of a tooth-period speed measurement


def synthetic_trace(orbit, *, cycles: int = 4, wheel: CrankWheel = CrankWheel(),
                    noise_rel: float = DEFAULT_NOISE_REL, tooth_error_deg: float = DEFAULT_TOOTH_ERROR_DEG, seed: int | None = None,
                    draws: tuple[np.ndarray, np.ndarray] | None = None, location: str = "flywheel") -> dict:
    """A measured speed trace of a steady orbit as a crank-wheel sensor gives it.

    Edges over ``cycles`` engine cycles, each off its nominal angle by a tooth error drawn once
    per wheel (normal, standard deviation ``tooth_error_deg``, the same every revolution);
    speeds from the exact edge times (time 0 at the edge at 0 deg), then multiplied by ``1 + noise_rel * n`` with white
    normal ``n``. ``draws`` = (standard normal tooth draws (teeth,), noise draws (rows,)) replaces
    the random ones (e.g. their negatives: antithetic samples). ``location``: where the wheel
    sits, ``"flywheel"`` (the load angle) or ``"crank"`` (throw 1 of a flexible crankshaft: the
    passages of its angle theta_1 = psi + z_1; a rigid orbit has one angle). Returns the trace
    columns (docs/identification.md), the tooth errors [rad] and the draws.
    """
    if cycles < 1:
        raise InputError(f"cycles: need at least 1, got {cycles}")
    if noise_rel < 0 or tooth_error_deg < 0:
        raise InputError(f"noise_rel and tooth_error_deg must not be negative, got {noise_rel} and {tooth_error_deg}")
    revolutions = 2 * cycles
    rows = wheel.teeth * revolutions + 1
    if draws is None:
        rng = np.random.default_rng(seed)
        draws = (rng.standard_normal(wheel.teeth), rng.standard_normal(rows))
    tooth_draws, noise_draws = (np.asarray(d, dtype=float) for d in draws)
    if tooth_draws.shape != (wheel.teeth,) or noise_draws.shape != (rows,):
        raise InputError(f"draws: need {wheel.teeth} tooth and {rows} noise values")
    tooth_errors = math.radians(tooth_error_deg) * tooth_draws
    # rows at every edge from 0 (its speed is that of the gap before it) to the last before 720 N,
    # and the edge at 720 N: exactly N cycles of tooth intervals after the first row
    last = wheel.edges(1)[-1] - 2 * math.pi  # the edge before 0
    nominal = np.concatenate([[last], wheel.edges(revolutions), [2 * math.pi * revolutions]])
    # the steady state and the edges repeat every cycle: the time steps of one cycle, tiled
    one = np.concatenate([[last], wheel.edges(2)]) + np.concatenate([[tooth_errors[-1]], np.tile(tooth_errors, 2)])
    from ..solvers.orbit import passage_times

    steps = np.diff(passage_times(orbit, one, location))  # the gap before 0, then every step of the cycle
    steps = np.concatenate([np.tile(steps, cycles), steps[:1]])
    times = np.concatenate([[0.0], np.cumsum(steps)])
    speed = np.diff(nominal) / steps
    speed = speed * (1.0 + noise_rel * noise_draws)
    return {
        "crank_angle_deg": np.degrees(nominal[1:]),
        "speed_rad_s": speed,
        "time_s": times[1:] - times[1],
        "tooth_errors": tooth_errors,
        "draws": (tooth_draws, noise_draws),
    }


def transient_trace(history, *, wheel: CrankWheel = CrankWheel(), noise_rel: float = DEFAULT_NOISE_REL,
                    tooth_error_deg: float = DEFAULT_TOOTH_ERROR_DEG, seed: int | None = None,
                    location: str = "flywheel") -> dict:
    """A measured speed trace of a simulated transient (:func:`enginedyn.simulate`) as a crank-wheel sensor gives it.

    The edges of the wheel (tooth 0 at cylinder 1's firing TDC, tooth errors drawn once per
    wheel as in :func:`synthetic_trace`) wherever the history turns forward: from its first
    sample of positive speed to the last one before the speed reaches 0 (a stall ends the
    trace there). Edge times by cubic Hermite interpolation of the sampled angle in time (the
    speed its derivative); a row per edge after the first, ``speed_rad_s`` the nominal step over
    the time step since the previous edge, times ``1 + noise_rel * n``; ``time_s`` the
    simulation's time. ``location`` ``crank`` reads throw 1 of a flexible engine. Returns the
    trace columns, ``tooth_errors`` [rad], ``draws`` and ``stalled``.
    """
    from .synthetic import hermite, forward_history, tooth_crank_angles

    if noise_rel < 0 or tooth_error_deg < 0:
        raise InputError(f"noise_rel and tooth_error_deg must not be negative, got {noise_rel} and {tooth_error_deg}")
    deg, t, w, stopped = forward_history(history, location=location)
    rng = np.random.default_rng(seed)
    tooth_draws = rng.standard_normal(wheel.teeth)
    nominal, index = tooth_crank_angles(wheel, deg[0] - 360.0, deg[-1] + 360.0)
    actual = nominal + tooth_error_deg * tooth_draws[index]
    inside = (actual >= deg[0]) & (actual <= deg[-1])
    nominal, actual = nominal[inside], actual[inside]
    if nominal.size < 3 or nominal[-1] - nominal[0] < CYCLE_DEG:
        raise InputError(f"history: the engine turns forward over {deg[-1] - deg[0]:.1f} deg only; a trace needs "
                         "at least one full 720 deg cycle")
    times = hermite(deg, t, 1.0 / w, actual)
    noise_draws = rng.standard_normal(nominal.size - 1)
    measured = np.radians(np.diff(nominal)) / np.diff(times) * (1.0 + noise_rel * noise_draws)
    return {
        "crank_angle_deg": nominal[1:],
        "speed_rad_s": measured,
        "time_s": times[1:],
        "tooth_errors": math.radians(tooth_error_deg) * tooth_draws,
        "draws": (tooth_draws, noise_draws),
        "stalled": stopped or bool(history.info.get("stalled", False)),
    }
