"""Transient simulation with CasADi's CVODES integrator, optionally with per-cycle misfire levels,
a load step and parameter ramps (:mod:`.schedule`)."""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import InputError, apply_failure_policy, check_failure_policy
from ..models import EngineModel
from ..models.base import ModelFunctions, model_and_parameters
from ..physics.cycle import CYCLE
from ..results import SimulationResult
from .fit_keys import constant_load_entry
from .schedule import LoadStep, MisfireSchedule, ParameterRamp, cylinder_cycles

DEFAULT_INITIAL_ANGLE = math.radians(30.0)  # after cylinder 1's firing TDC: the gas torque turns the engine
DEFAULT_DT = 2e-4  # output sample interval [s]
_SAMPLES_PER_CALL = 500


@lru_cache(maxsize=32)
def cvodes_integrator(functions, dt: float, samples: int, rtol: float, atol: float,
                      schedule: MisfireSchedule | None = None, ramps: tuple[ParameterRamp, ...] = ()) -> ca.Function:
    """CVODES over ``samples`` output steps of ``dt``; built once per model structure, grid, schedule
    and ramps. With ``ramps`` its parameter is the parameter vector followed by the start time [s]
    of the call (the ramps run on the time of the whole simulation)."""
    p = functions.p if schedule is None else scheduled_parameters(functions, schedule)
    dae = {"x": functions.x, "p": functions.p}
    if ramps:
        t, t_start = ca.SX.sym("t"), ca.SX.sym("t_start")
        p = ramped_parameters(functions, p, ramps, t + t_start)
        dae.update(t=t, p=ca.vertcat(functions.p, t_start))
    dae["ode"] = functions.rhs(functions.x, p)
    grid = [dt * (k + 1) for k in range(samples)]
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 10_000_000}
    return ca.integrator("transient", "cvodes", dae, 0.0, grid, opts)


def _throw_index(functions: ModelFunctions, j: int) -> int:
    """The state index of the angle that drives cylinder ``j`` (0-based): its throw, or the crank (rigid)."""
    names = functions.coordinate_names
    return names.index(f"theta_{j + 1}") if f"theta_{j + 1}" in names else names.index("theta")


def scheduled_parameters(functions: ModelFunctions, schedule: MisfireSchedule) -> ca.SX:
    """The parameter vector with every misfire level replaced by the schedule's level of the cycle
    of the cylinder's current firing, ``floor((theta_j - phi_j) / 4 pi)`` (SX in x and p)."""
    x, p = functions.x, functions.p
    entries = [p[i] for i in range(p.size1())]
    for j, phi in enumerate(functions.structure.firing_angles):
        i = functions.parameter_names.index(f"operating_point.misfire.{j + 1}")
        cycle = ca.floor((x[_throw_index(functions, j)] - phi) / CYCLE)
        entries[i] = schedule.symbolic_level(j, cycle, p[i])
    return ca.vertcat(*entries)


def ramped_parameters(functions: ModelFunctions, p: ca.SX, ramps: Sequence[ParameterRamp], t) -> ca.SX:
    """The parameter vector ``p`` (SX) with the entry of every ramp replaced by its value at the
    (symbolic) time ``t`` [s]."""
    entries = [p[i] for i in range(p.size1())]
    for ramp in ramps:
        entries[functions.parameter_names.index(ramp.key)] = ramp.symbolic_value(t)
    return ca.vertcat(*entries)


def _ramps_of(model: EngineModel, ramp) -> tuple[ParameterRamp, ...]:
    """The ramps of ``simulate(ramp=...)`` checked against the model: known keys, at most one per key."""
    if ramp is None:
        return ()
    items = [ramp] if isinstance(ramp, ParameterRamp) or (isinstance(ramp, tuple) and ramp and isinstance(ramp[0], str)) \
        else list(ramp)
    ramps = []
    for item in items:
        if isinstance(item, ParameterRamp):
            ramps.append(item)
            continue
        try:
            key, start, stop, duration = item
            ramps.append(ParameterRamp(str(key), float(start), float(stop), float(duration)))
        except (TypeError, ValueError):
            raise InputError(f"ramp: expected (key, start, stop, duration [s]) or a ParameterRamp, got {item!r}") from None
    keys = [r.key for r in ramps]
    for key in keys:
        if key not in model.parameter_names:
            raise InputError(f"ramp {key}: not a numeric parameter of this model (`enginedyn validate` lists the keys)")
        if keys.count(key) > 1:
            raise InputError(f"ramp {key}: more than one ramp of this key")
    return tuple(ramps)


def _schedule_of(model: EngineModel, schedule) -> MisfireSchedule | None:
    if schedule is None or isinstance(schedule, MisfireSchedule):
        result = schedule
    elif isinstance(schedule, (str, Path)):
        result = MisfireSchedule.read(schedule, model.cylinders)
    elif isinstance(schedule, Mapping):
        result = MisfireSchedule.from_mapping(model.cylinders, schedule)
    else:
        raise InputError(f"misfire_schedule: expected a file, a mapping or a MisfireSchedule, got {type(schedule).__name__}")
    if result is not None and result.cylinders != model.cylinders:
        raise InputError(f"misfire_schedule: made for {result.cylinders} cylinders, the engine has {model.cylinders}")
    return result if result is not None and result.rows else None


def _sample_parameters(model: EngineModel, xs: np.ndarray, p: np.ndarray, schedule: MisfireSchedule | None) -> np.ndarray:
    """The parameter vector of every sample (columns): the scheduled levels at each sample's angles."""
    ps = np.repeat(np.reshape(p, (-1, 1)), xs.shape[1], axis=1)
    if schedule is not None:
        f = model.functions
        angles = np.stack([xs[_throw_index(f, j)] for j in range(model.cylinders)], axis=-1)
        index = [model.parameter_index(f"operating_point.misfire.{j + 1}") for j in range(model.cylinders)]
        ps[index] = schedule.levels(cylinder_cycles(angles, f.structure.firing_angles), p[index]).T
    return ps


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
    misfire_schedule: MisfireSchedule | str | Path | Mapping[int | str, Sequence[float | None]] | None = None,
    load_step: LoadStep | tuple[float, float] | None = None,
    ramp: ParameterRamp | tuple[str, float, float, float] | Sequence | None = None,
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
    misfire_schedule
        Misfire levels per engine cycle (cycle k: crank angles [720 k, 720 (k + 1)) deg from
        cylinder 1's firing TDC; cylinder j's firing at 720 k + phi_j takes its level of cycle
        k): a schedule CSV (docs/usage.md section 4), ``{cycle or "A:B" or "A:": levels}`` (one
        per cylinder, None keeps the config's) or a :class:`MisfireSchedule`. Unlisted cycles
        keep the config's levels.
    load_step
        ``(time [s], torque [N m])``: from ``time`` on the constant load torque beta0 is
        ``torque`` (``load.resisting_torque.constant``, or for a vehicle the grade that gives it).
    ramp
        ``(key, start, stop, duration)`` or a :class:`ParameterRamp`, or a list of them (one per
        key): the parameter entry ``key`` (dotted, SI) goes linearly from ``start`` to ``stop``
        over the first ``duration`` [s] of the run, then stays at ``stop`` (docs/usage.md
        section 4). Not on an entry that the load step or the misfire schedule sets.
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
        ``stalled`` and ``status`` (and ``ramp``, the ramps' key, start, stop and duration). A stall ends the run early, at the first sample whose
        load speed is negative (the history ends there); it is no failure.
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
    schedule = _schedule_of(model, misfire_schedule)
    ramps = _ramps_of(model, ramp)
    if schedule is not None and any(r.key.startswith("operating_point.misfire.") for r in ramps):
        raise InputError("ramp: a misfire level is ramped and scheduled at once; give one of the two")
    steps = max(1, int(round(duration / dt)))
    p_after, step_sample = p, None
    if load_step is not None:
        try:
            load_step = LoadStep(*(float(v) for v in load_step)) if not isinstance(load_step, LoadStep) else load_step
        except (TypeError, ValueError):
            raise InputError(f"load_step: expected (time [s], torque [N m]), got {load_step!r}") from None
        if not (math.isfinite(load_step.torque) and 0 < load_step.time < steps * dt):
            raise InputError(f"load_step: the time must lie inside the run (0, {steps * dt:g}) s and the torque be finite, "
                             f"got {load_step.time:g} s, {load_step.torque:g} N m")
        try:
            key, offset, per_beta0 = constant_load_entry(model, p)
        except InputError as exc:
            raise InputError(f"load_step: {exc}") from None
        if any(r.key == key for r in ramps):
            raise InputError(f"ramp {key}: the load step sets this entry too; give one of the two")
        p_after = p.copy()
        p_after[model.parameter_index(key)] = offset + per_beta0 * load_step.torque
        step_sample = int(math.floor(load_step.time / dt + 1e-9))  # the samples at or before the step

    from tqdm import tqdm

    samples = [x]
    times = [0.0]
    sample_p = [0]  # per sample: 0 before the load step, 1 after
    reference = model.nq - 1  # load/flywheel coordinate (theta for the rigid model)
    status, message, stalled = "ok", "", False
    bar = tqdm(total=steps, desc="simulate", unit="step", disable=(None if progress is None else not progress), leave=False)
    done, p_now, stepped = 0, p, False

    def advance(x_start, h, n, p_run, t_start):
        if ramps:
            p_run = np.append(p_run, t_start)
        integrator = cvodes_integrator(model.functions, float(h), n, rtol, atol, schedule, ramps)
        return np.asarray(integrator(x0=x_start, p=p_run)["xf"])

    try:
        while done < steps:
            t0 = times[-1]
            try:
                if step_sample is not None and done == step_sample:
                    # the sample interval holding the step: the old load up to it, the new one after
                    h1 = load_step.time - dt * done
                    x_step = advance(x, h1, 1, p_now, t0)[:, -1] if h1 > 1e-12 * dt else x
                    p_now, step_sample, stepped = p_after, None, True
                    xs, n = advance(x_step, dt * (done + 1) - load_step.time, 1, p_now, load_step.time), 1
                else:
                    n = min(_SAMPLES_PER_CALL, steps - done, (step_sample - done) if step_sample is not None else steps)
                    xs = advance(x, dt, n, p_now, t0)
            except RuntimeError as exc:
                status, message = "failed", f"CVODES failed after t = {t0:.6g} s: {str(exc).splitlines()[-1]}"
                break
            backwards = np.flatnonzero(xs[model.nq + reference] < 0.0) if t0 > 0.0 else np.array([], int)
            if backwards.size:  # a stall: the history ends at the first sample turning backwards
                xs, n = xs[:, :backwards[0] + 1], int(backwards[0]) + 1
            samples.extend(xs.T)
            times.extend(dt * (done + k + 1) for k in range(n))
            sample_p.extend([int(stepped)] * n)
            x = xs[:, -1]
            done += n
            bar.update(n)
            if not np.all(np.isfinite(x)):
                status, message = "failed", f"state became non-finite near t = {times[-1]:.6g} s"
                break
            if backwards.size:
                stalled = True
                cycle = int(math.floor(x[reference] / CYCLE))
                message = (f"the engine stalled: the load speed fell below 0 at t = {times[-1]:.6g} s, in cycle {cycle}; "
                           "the history ends there")
                break
    finally:
        bar.close()

    t = np.asarray(times)
    xs = np.asarray(samples).T
    states = {name: xs[i] for i, name in enumerate(model.state_names)}
    ps = _sample_parameters(model, xs, p, schedule)
    if load_step is not None:
        after = np.asarray(sample_p, dtype=bool)
        ps[:, after] = _sample_parameters(model, xs[:, after], p_after, schedule)
    for r in ramps:
        ps[model.parameter_index(r.key)] = r.value(t)
    outputs = model.evaluate_outputs(xs, ps)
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
    if schedule is not None:
        summary["misfire_schedule"] = schedule.summary()
    if load_step is not None:
        summary["load_step"] = {"time_s": load_step.time, "torque_n_m": load_step.torque}
    if ramps:
        summary["ramp"] = [r.summary() for r in ramps]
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
