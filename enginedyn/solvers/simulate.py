"""Transient simulation with CasADi's CVODES integrator."""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import InputError, apply_failure_policy, check_failure_policy
from ..models import EngineModel
from ..models.base import model_and_parameters
from ..results import SimulationResult

DEFAULT_INITIAL_ANGLE = math.radians(30.0)  # after cylinder 1's firing TDC: the gas torque turns the engine
DEFAULT_DT = 2e-4  # output sample interval [s]
_SAMPLES_PER_CALL = 500


@lru_cache(maxsize=32)
def cvodes_integrator(functions, dt: float, samples: int, rtol: float, atol: float) -> ca.Function:
    """CVODES over ``samples`` output steps of ``dt``; built once per model structure and grid."""
    dae = {"x": functions.x, "p": functions.p, "ode": functions.rhs(functions.x, functions.p)}
    grid = [dt * (k + 1) for k in range(samples)]
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 10_000_000}
    return ca.integrator("transient", "cvodes", dae, 0.0, grid, opts)


def initial_state(model: EngineModel, speed: float = 0.0, angle: float = DEFAULT_INITIAL_ANGLE) -> np.ndarray:
    """All angles at ``angle`` [rad] (no twist), all speeds at ``speed`` [rad/s]."""
    return np.concatenate([np.full(model.nq, float(angle)), np.full(model.nq, float(speed))])


@single_threaded
def simulate(
    config: Config | EngineModel,
    duration: float,
    *,
    initial_speed: float = 0.0,
    initial_angle: float = DEFAULT_INITIAL_ANGLE,
    x0: np.ndarray | None = None,
    parameters: dict[str, float] | None = None,
    dt: float = DEFAULT_DT,
    rtol: float = 1e-10,
    atol: float = 1e-8,
    progress: bool | None = None,
    on_failure: str = "raise",
) -> SimulationResult:
    """March the equations of motion in time.

    Parameters
    ----------
    config
        Validated config or a built model.
    duration
        Simulated time [s].
    initial_speed, initial_angle
        Start with every coordinate at this speed [rad/s] and angle [rad] (default: from rest,
        30 deg after cylinder 1's firing TDC). Ignored when ``x0`` (full state) is given.
    x0
        Full initial state, ordered as the model's ``state_names`` (angles [rad], then speeds [rad/s]).
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (SI; no rebuild).
    dt
        Output sample interval [s]; the integrator chooses its own steps (``rtol``, ``atol``).
    rtol, atol
        Relative and absolute tolerances of CVODES (absolute in rad and rad/s).
    progress
        Show a progress bar (default: only on a terminal).
    on_failure : {"raise", "warn", "ignore"}
        When CVODES fails or the state becomes non-finite: raise :class:`ConvergenceError` (with
        ``.result``, the history up to there), warn with :class:`ConvergenceWarning`, or return
        that history silently (its summary has ``status: failed`` and the ``message``).

    Returns
    -------
    SimulationResult
        Histories and a summary with ``t``, ``mean_speed`` (last 720 deg of the load/flywheel),
        ``stalled`` and ``status``. A stall ends the run early; it is no failure.
    """
    check_failure_policy(on_failure)
    model, p = model_and_parameters(config, parameters)
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration: expected a positive number of seconds, got {duration!r}")
    if not (math.isfinite(dt) and 0 < dt <= duration):
        raise InputError(f"dt: expected a sample interval in (0, duration], got {dt!r}")
    x = initial_state(model, initial_speed, initial_angle) if x0 is None else np.asarray(x0, dtype=float).copy()
    if x.shape != (model.nx,) or not np.all(np.isfinite(x)):
        raise InputError(f"x0: expected {model.nx} finite values ({', '.join(model.state_names)})")

    from tqdm import tqdm

    steps = max(1, int(round(duration / dt)))
    samples = [x]
    times = [0.0]
    reference = model.nq - 1  # load/flywheel coordinate (theta for the rigid model)
    status, message, stalled = "ok", "", False
    bar = tqdm(total=steps, desc="simulate", unit="step", disable=(None if progress is None else not progress), leave=False)
    done = 0
    try:
        while done < steps:
            n = min(_SAMPLES_PER_CALL, steps - done)
            integrator = cvodes_integrator(model.functions, float(dt), n, rtol, atol)
            try:
                xs = np.asarray(integrator(x0=x, p=p)["xf"])
            except RuntimeError as exc:
                status, message = "failed", f"CVODES failed after t = {times[-1]:.6g} s: {str(exc).splitlines()[-1]}"
                break
            t0 = times[-1]
            samples.extend(xs.T)
            times.extend(dt * (done + k + 1) for k in range(n))
            x = xs[:, -1]
            done += n
            bar.update(n)
            if not np.all(np.isfinite(x)):
                status, message = "failed", f"state became non-finite near t = {times[-1]:.6g} s"
                break
            if np.any(xs[model.nq + reference] < 0.0) and t0 > 0.0:
                stalled = True
                message = f"the engine stalled (load speed < 0) before t = {times[-1]:.6g} s"
                break
    finally:
        bar.close()

    t = np.asarray(times)
    xs = np.asarray(samples).T
    states = {name: xs[i] for i, name in enumerate(model.state_names)}
    outputs = model.evaluate_outputs(xs, p)
    ref_angle = xs[reference]
    ref_speed = xs[model.nq + reference]
    summary = {
        "t": float(t[-1]),
        "duration": float(duration),
        "mean_speed": last_cycle_mean_speed(t, ref_angle, ref_speed),
        "final_speed": float(ref_speed[-1]),
        "stalled": stalled,
        "status": status,
        "message": message,
        "samples": int(t.size),
        "config": model.config.name,
        "model": model.kind,
    }
    result = SimulationResult(t=t, states=states, outputs=outputs, info=summary, reference=model.coordinate_names[reference])
    if status == "failed":
        return apply_failure_policy(result, on_failure, message)
    return result


def last_cycle_mean_speed(t: np.ndarray, angle: np.ndarray, speed: np.ndarray) -> float | None:
    """4 pi / (time of the last 720 deg of ``angle``) [rad/s]; ``None`` if less than one cycle ran.

    The start of the last cycle is found by cubic Hermite interpolation of the angle, whose
    derivative (the speed) is known at every sample.
    """
    target = angle[-1] - 4 * math.pi
    below = np.nonzero(angle <= target)[0]
    if below.size == 0:
        return None
    k = min(int(below[-1]), len(t) - 2)
    if np.any(np.diff(angle[k:]) <= 0):
        return None
    h = t[k + 1] - t[k]
    a0, a1, v0, v1 = angle[k], angle[k + 1], speed[k] * h, speed[k + 1] * h
    # Hermite cubic in s in [0, 1]; solve for s by Newton from the linear estimate
    s = (target - a0) / (a1 - a0) if a1 != a0 else 0.0
    for _ in range(30):
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        value = h00 * a0 + h10 * v0 + h01 * a1 + h11 * v1 - target
        slope = (6 * s**2 - 6 * s) * a0 + (3 * s**2 - 4 * s + 1) * v0 + (-6 * s**2 + 6 * s) * a1 + (3 * s**2 - 2 * s) * v1
        if slope == 0:
            break
        step = value / slope
        s -= step
        if abs(step) < 1e-15:
            break
    t_start = t[k] + s * h
    return float(4 * math.pi / (t[-1] - t_start))
