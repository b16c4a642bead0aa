"""Accuracy of the per-cycle misfire fit (``identify --per-cycle``) on synthetic transient traces.

    python scripts/identify_cycles_accuracy.py [--repeats 4] [--cycles 6] [--engine idle bench]
        [--scenario cut runup step steady] [--noise-rel 1e-3] [--tooth-error-deg 0.05] [--free inertia offset]
        [--step-load-model step|constant]

Per engine (the 4-cylinder rigid idle engine, the single-cylinder bench engine) and scenario
(``cut``: an ignition cut of every cylinder from cycle 2, the engine coasting down; ``runup``: a
slow run-up from 75 % of the steady speed with 2 % random complete misfires; ``step``: the load
torque 20 % up after two cycles; ``steady``, selected only, from the steady speed with neither: the
false alarms of the step's test), one ``simulate`` history of ``--cycles`` cycles and
``--repeats`` traces of it as ``trace --duration`` makes them (``transient_trace``: tooth errors
and relative speed noise, seeds 1..R). The true engine has a flywheel 10 % heavier than its
config and a wheel whose TDC offset is 3 deg (its trace angles 3 deg more than the crank angle,
as decoding with the config's 0 deg gives them). Two fits of every trace:

- ``known``: the true inertia, the true angles; the levels and the load torque fitted;
- ``fitted``: the config's inertia, the shifted angles, ``--fit load.flywheel_inertia --fit
  sensor.tdc_offset_deg`` (both from the config's values; ``--free offset`` frees the offset only,
  with the true inertia).

The ``step`` and ``steady`` scenarios are fitted with ``--step-load-model`` (default ``step``: the load step's
time and torque fitted, printed with their truth). The Cramér–Rao bound of each is the fit's own
covariance on the noise-free trace of the same
history (no tooth errors, the noise level given, the fitted keys started at their truth, the
intervals linearised: ``profile=False``); with the step model, that of the step started at its
truth (``load_step_start``), its change and time unknowns too.
Printed per scenario and fit, over the converged fits: misfires found / missed / false; the RMS of
(estimate - truth) / bound over every level (1 for an efficient estimator, target <= 1.25); the
coverage of the 95 % intervals (target >= 0.9); per fitted parameter its truth, the mean
estimate, the spread of the estimates, the mean 95 % half-width and the coverage.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np

import enginedyn
from enginedyn.io.traces import validate_trace
from enginedyn.physics.cycle import CYCLE
from enginedyn.sensors import transient_trace
from enginedyn.solvers.identify import Z95
from enginedyn.solvers.transient_fit import identify_cycles

ENGINES = {"idle": "configs/four_cylinder_rigid_idle.yaml", "bench": "configs/single_cylinder_bench_generator.yaml"}
INERTIA, OFFSET, LOAD = "load.flywheel_inertia", "sensor.tdc_offset_deg", "load_torque"
STEP_TIME, STEP_TORQUE = "step time_s", "step torque"  # a fitted load step's (load_step)
INERTIA_FACTOR = 1.1  # the true flywheel against the config's
TRUE_OFFSET = 3.0  # [deg]
MISFIRE_RATE = 0.02  # of the firings in the run-up


def scenario(name: str, cylinders: int, cycles: int, steady_speed: float, load: float, rng) -> dict:
    """The simulation's options and the true levels (cycles + 1, cylinders) of a scenario."""
    levels = np.zeros((cycles + 1, cylinders))
    if name == "cut":
        levels[2:] = 1.0
        return {"initial_speed": steady_speed, "misfire_schedule": {"2:": [1.0] * cylinders}, "levels": levels}
    if name == "runup":
        count = max(1, round(MISFIRE_RATE * (cycles - 1) * cylinders))  # among the complete cycles 1..cycles - 1
        picks = rng.choice((cycles - 1) * cylinders, size=count, replace=False)
        levels[1 + picks // cylinders, picks % cylinders] = 1.0
        schedule = {int(c): [float(v) for v in levels[c]] for c in np.flatnonzero(levels.any(axis=1))}
        return {"initial_speed": 0.75 * steady_speed, "misfire_schedule": schedule, "levels": levels}
    if name == "step":
        return {"initial_speed": steady_speed, "load_step": (2 * CYCLE / steady_speed, 1.2 * load), "levels": levels}
    if name == "steady":
        return {"initial_speed": steady_speed, "levels": levels}
    raise ValueError(name)


def history_and_truth(config, name: str, cycles: int, rng):
    """The true model, its history over ``cycles`` cycles (less if it stalls) and the true levels."""
    nominal = enginedyn.build_model(config)
    inertia = INERTIA_FACTOR * nominal.value(INERTIA)
    model = enginedyn.build_model(config.with_overrides({INERTIA: inertia}))
    steady = enginedyn.steady_state(model)
    load = model.derived(model.p0)["load_constant"]
    spec = scenario(name, model.cylinders, cycles, steady.mean_speed, load, rng)
    levels = spec.pop("levels")
    duration = (cycles + 1) * CYCLE / min(spec["initial_speed"], steady.mean_speed) * 1.5
    history = enginedyn.simulate(model, duration, dt=1e-4, progress=False, **spec)
    return nominal, model, inertia, history, levels, load


def trace_of(history, cycles: int, noise_rel: float, tooth_error_deg: float, seed: int, shift: float = 0.0):
    """``transient_trace`` of the history's first ``cycles`` cycles and 360 deg (a trace that ends within
    the first strokes of a cycle is hard for the fit: docs/identification.md), angles + ``shift`` [deg]."""
    columns = transient_trace(history, noise_rel=noise_rel, tooth_error_deg=tooth_error_deg, seed=seed)
    keep = columns["crank_angle_deg"] <= 720.0 * cycles + 200.0
    return validate_trace({"crank_angle_deg": columns["crank_angle_deg"][keep] + shift,
                           "speed_rad_s": columns["speed_rad_s"][keep], "time_s": columns["time_s"][keep]}, "synthetic")


def half_widths(result) -> np.ndarray:
    return np.array([np.diff(c["misfire_ci95"], axis=1).ravel() / 2 for c in result.cycles])


def summary(name: str, fits: list, bound, truth: np.ndarray, params: dict) -> list[str]:
    """Table rows of one fit variant over the repeats (the converged fits)."""
    fits = [r for r in fits if r.converged]
    if not fits:
        return [f"| {name} | no fit converged | | | | | |"]
    rows = [c["index"] for c in fits[0].cycles]
    sigma = half_widths(bound) / Z95
    true_set = {(int(c), j + 1) for c in rows for j in np.flatnonzero(truth[c] == 1.0)}
    found = missed = false = 0
    z, inside = [], []
    for r in fits:
        got = set(r.misfires())
        found, missed, false = found + len(got & true_set), missed + len(true_set - got), false + len(got - true_set)
        m = r.levels()
        z.append((m - truth[rows]) / sigma)
        ci = np.array([c["misfire_ci95"] for c in r.cycles])
        inside.append((ci[..., 0] <= truth[rows]) & (truth[rows] <= ci[..., 1]))
    z, inside = np.array(z), np.array(inside)
    out = [f"| {name} | {found} / {missed} / {false} | {np.sqrt(np.mean(z ** 2)):.3f} | {np.mean(sigma):.4f} | "
           f"{inside.mean():.3f} | " + "; ".join(_parameter(key, truth_value, fits) for key, truth_value in params.items())
           + f" | {np.mean([r.iterations for r in fits]):.0f} |"]
    return out


def _parameter(key: str, truth: float, fits: list) -> str:
    if key == LOAD:
        values = np.array([r.load_torque for r in fits])
        ci = np.array([r.load_torque_ci95 for r in fits])
    elif key in (STEP_TIME, STEP_TORQUE):
        if any(r.load_step is None for r in fits):
            return f"{key}: no step found in {sum(r.load_step is None for r in fits)} fit(s)"
        entries = [r.load_step[key.split()[1]] for r in fits]
        values = np.array([e["value"] for e in entries])
        ci = np.array([e["ci95"] for e in entries])
    else:  # a key reported undetermined (null) claims no interval: counted apart
        entries = [r.fitted[key] for r in fits if r.fitted[key]["value"] is not None]
        null = len(fits) - len(entries)
        if not entries:
            return f"{key.split('.')[-1]} undetermined in all {null} fits"
        values = np.array([e["value"] for e in entries])
        ci = np.array([e["ci95"] for e in entries])
        if null:
            key = f"{key} ({null} of {len(fits)} undetermined)"
    cover = np.mean((ci[:, 0] <= truth) & (truth <= ci[:, 1]))
    spread = np.std(values, ddof=1) if values.size > 1 else math.nan
    return (f"{key.split('.')[-1]} {truth:.4g}: {np.mean(values):.4g} (spread {spread:.2g}, "
            f"half-width {np.mean(np.diff(ci, axis=1)) / 2:.2g}, coverage {cover:.2f})")


def run(engine: str, name: str, args) -> list[str]:
    config = enginedyn.load_config(ENGINES[engine])
    t0 = time.perf_counter()
    nominal, model, inertia, history, truth, load = history_and_truth(config, name, args.cycles, np.random.default_rng(7))
    sigma = args.noise_rel * float(np.mean(trace_of(history, args.cycles, 0.0, 0.0, 0).speed_rad_s))
    load_model = args.step_load_model if name in ("step", "steady") else "constant"
    options = {"tooth_error_deg": args.tooth_error_deg, "on_failure": "ignore", "load_model": load_model}
    loads, bound_options = {LOAD: load}, dict(options)
    if load_model == "step" and name == "step":
        step = scenario(name, model.cylinders, args.cycles, enginedyn.steady_state(model).mean_speed, load, None)["load_step"]
        loads.update({STEP_TIME: step[0], STEP_TORQUE: step[1]})
        bound_options["load_step_start"] = step  # the step model's bound: its change and time unknowns too
    free = {"inertia": INERTIA, "offset": OFFSET}
    keys = [free[k] for k in args.free]
    truths = {INERTIA: inertia, OFFSET: TRUE_OFFSET}
    engine_of_fit = nominal if INERTIA in keys else model
    clean = trace_of(history, args.cycles, 0.0, 0.0, 0)
    bounds = {"known": identify_cycles(model, clean, noise_std=sigma, profile=False, **bound_options),
              "fitted": identify_cycles(engine_of_fit, dataclasses.replace(clean, crank_angle_deg=clean.crank_angle_deg + TRUE_OFFSET),
                                        fit=[f"{k}={truths[k]}" for k in keys], noise_std=sigma, profile=False,
                                        **bound_options)}
    fits = {"known": [], "fitted": []}
    for seed in range(1, args.repeats + 1):
        noisy = trace_of(history, args.cycles, args.noise_rel, args.tooth_error_deg, seed)
        fits["known"].append(identify_cycles(model, noisy, **options))
        shifted = dataclasses.replace(noisy, crank_angle_deg=noisy.crank_angle_deg + TRUE_OFFSET)
        fits["fitted"].append(identify_cycles(engine_of_fit, shifted, fit=keys, **options))
        for kind in fits:
            r = fits[kind][-1]
            stepped = r.load_step and f", a step at {r.load_step['time_s']['value']:.4g} s by {r.load_step['change']['value']:.4g} N m"
            print(f"  {engine}/{name} seed {seed} {kind}: {r.status}, {r.iterations} iterations, {r.solve_time:.1f} s, "
                  f"{len(r.misfires())} misfires called{stepped or ''}",
                  *(f"\n    {w}" for w in r.warnings if "determine " in w), file=sys.stderr, flush=True)
    misfires = int(sum(truth[c["index"]].sum() for c in fits["known"][0].cycles))
    lines = [f"\n{engine} / {name}: {len(fits['known'][0].cycles)} complete cycles, {misfires} complete misfires, "
             f"speed {np.min(clean.speed_rad_s):.0f}-{np.max(clean.speed_rad_s):.0f} rad/s, {args.repeats} traces "
             f"({time.perf_counter() - t0:.0f} s)",
             "", "| fit | found / missed / false | RMS error / bound | bound (mean) | coverage | parameters | iterations |",
             "|---|---|---:|---:|---:|---|---:|"]
    converged = {k: sum(r.converged for r in v) for k, v in fits.items()}
    lines += summary("known", fits["known"], bounds["known"], truth, loads)
    lines += summary("fitted", fits["fitted"], bounds["fitted"], truth, {**loads, **{k: truths[k] for k in keys}})
    lines.append(f"\nconverged: known {converged['known']}/{args.repeats}, fitted {converged['fitted']}/{args.repeats}; "
                 f"bound fits converged: {bounds['known'].converged}, {bounds['fitted'].converged}")
    if load_model == "step":  # the steps found, and what the noise level resolves of the true one
        lines.append("load steps found: " + ", ".join(
            f"{kind} {sum(r.load_step is not None for r in v)}/{args.repeats}" for kind, v in fits.items()))
    if "load_step_start" in bound_options:
        lines.append("bound fits' step change [N m]: " + "; ".join(
            f"{kind} {b.load_step['change']['value']:.4g} (95 % interval {b.load_step['change']['ci95'][0]:.4g} to "
            f"{b.load_step['change']['ci95'][1]:.4g})" for kind, b in bounds.items() if b.load_step is not None))
    return lines


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=4, help="noisy traces per scenario (default 4)")
    parser.add_argument("--cycles", type=int, default=6, help="cycles simulated per scenario (default 6)")
    parser.add_argument("--engine", nargs="+", choices=sorted(ENGINES), default=["idle", "bench"])
    parser.add_argument("--scenario", nargs="+", choices=["cut", "runup", "step", "steady"], default=["cut", "runup", "step"])
    parser.add_argument("--noise-rel", type=float, default=1e-3, help="relative speed noise (default 1e-3)")
    parser.add_argument("--tooth-error-deg", type=float, default=0.05, help="tooth errors [deg] (default 0.05)")
    parser.add_argument("--free", nargs="+", choices=["inertia", "offset"], default=["inertia", "offset"],
                        help="what the fitted variant fits besides the levels and the load torque (default both)")
    parser.add_argument("--step-load-model", choices=["step", "constant"], default="step",
                        help="the load model of the step and steady scenarios' fits (default step)")
    args = parser.parse_args(argv)
    for engine in args.engine:
        for name in args.scenario:
            print("\n".join(run(engine, name, args)), flush=True)


if __name__ == "__main__":
    main()
