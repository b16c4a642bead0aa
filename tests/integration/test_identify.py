"""Misfire identification (docs/identification.md) judged as an estimator, on seeded synthetic traces.

The traces come from the steady state through the crank-wheel sensor model (60-2 wheel, tooth
errors, white noise, `enginedyn.sensors`). Over 50 traces of one case, the spread of every
estimate (each level and beta0) is compared with the Cramér–Rao bound from the Fisher
information at the truth, the 95 % intervals are checked to contain the truth, and the bias is
measured. The bias uses antithetic pairs (each trace's tooth and noise draws also negated): the
estimate's first-order response to the noise cancels in the pair mean, which leaves the
estimator's own bias, measured well enough to compare with 0.25 of the spread (the plain mean
of 50 traces has a sampling error of 0.14 of the spread already).

Truth levels (0.3, 0.1, 0.5, 0.2) lie inside (0, 1), several standard deviations from the
bounds, so that the constraint does not clip the estimates.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from enginedyn import build_model, load_config, steady_state
from enginedyn.io.traces import validate_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers import periodic
from enginedyn.solvers.identify import cramer_rao_bound, identify_misfire

ROOT = Path(__file__).resolve().parents[2]
RIGID_IDLE = ROOT / "configs" / "four_cylinder_rigid_idle.yaml"
FLEXIBLE_IDLE = ROOT / "configs" / "four_cylinder_flexible_idle.yaml"
RIGID_IN_GEAR = ROOT / "configs" / "four_cylinder_rigid.yaml"
TRUTH = (0.3, 0.1, 0.5, 0.2)
TOOTH_DEG = 0.05
NOISE = 1e-3
SEEDS = range(50)


def _case(path, truth=TRUTH):
    """(config as given, model at the truth, its steady orbit, collocation, true beta0)."""
    config = load_config(path)
    model = build_model(config.with_overrides({f"operating_point.misfire.{j + 1}": v for j, v in enumerate(truth)}))
    orbit = steady_state(model)
    return config, model, orbit, periodic.steady_solver(model).colloc, model.derived()["load_constant"]


def _monte_carlo(path, *, noise=NOISE, cycles=4, seeds=SEEDS, antithetic=False, truth=TRUTH, tooth_deg=TOOTH_DEG):
    config, model, orbit, colloc, beta0 = _case(path, truth)
    estimates, covered, pairs = [], [], []
    previous = None  # each fit starts from the one before (same trace layout)
    for seed in seeds:
        columns = synthetic_trace(orbit, cycles=cycles, noise_rel=noise, tooth_error_deg=tooth_deg, seed=seed)
        runs = [columns]
        if antithetic:
            tooth, white = columns["draws"]
            runs.append(synthetic_trace(orbit, cycles=cycles, noise_rel=noise, tooth_error_deg=tooth_deg,
                                        draws=(-tooth, -white)))
        results = []
        for run in runs:
            previous = identify_misfire(config, validate_trace(run), tooth_error_deg=tooth_deg, guess=previous)
            results.append(previous)
        assert all(r.converged for r in results)
        values = [np.append(r.misfire, r.load_torque) for r in results]
        estimates.append(values[0])
        intervals = [*results[0].misfire_ci95, results[0].load_torque_ci95]
        covered.append([lo <= t <= hi for (lo, hi), t in zip(intervals, (*truth, beta0))])
        if antithetic:
            pairs.append(0.5 * (values[0] + values[1]))
    trace = validate_trace(runs[0])
    bound = cramer_rao_bound(config, trace, truth, beta0, noise_std=noise * orbit.mean_speed, tooth_error_deg=tooth_deg)
    return {
        "estimates": np.array(estimates),
        "covered": np.array(covered),
        "pairs": np.array(pairs) if pairs else None,
        "bound": np.sqrt(np.diag(bound)),
        "truth": np.append(truth, beta0),
    }


@pytest.fixture(scope="module")
def rigid_idle():
    return _monte_carlo(RIGID_IDLE, antithetic=True)


@pytest.fixture(scope="module")
def flexible_idle():
    return _monte_carlo(FLEXIBLE_IDLE, antithetic=True)


@pytest.mark.parametrize("case", ["rigid_idle", "flexible_idle"])
def test_estimator_is_efficient_unbiased_and_honest(case, request):
    mc = request.getfixturevalue(case)
    spread = mc["estimates"].std(axis=0, ddof=1)
    ratio = spread / mc["bound"]
    assert np.all(ratio < 1.25) and np.all(ratio > 0.75), ratio  # within 1.25x of the Cramer-Rao bound
    bias = mc["pairs"].mean(axis=0) - mc["truth"]
    assert np.all(np.abs(bias) < 0.25 * spread), bias / spread
    coverage = mc["covered"].mean(axis=0)
    assert np.all(coverage >= 0.9), coverage
    assert np.all(mc["bound"][:4] < 0.05)  # the idle engine tells the levels apart (95 % intervals ~ 0.15 wide)


def test_spread_follows_the_bound_in_noise_and_cycles(rigid_idle):
    """0.01 % noise instead of 0.1 %: with an ideal encoder ten times tighter; with the 0.05 deg
    tooth errors, which then dominate, only as much tighter as the bound. 16 cycles instead of 4:
    the bound halves (1/sqrt(cycles)) and the spread follows it."""
    ideal = {noise: _monte_carlo(RIGID_IDLE, noise=noise, seeds=range(12), tooth_deg=0.0) for noise in (1e-3, 1e-4)}
    ratio = ideal[1e-4]["estimates"].std(axis=0, ddof=1) / ideal[1e-3]["estimates"].std(axis=0, ddof=1)
    assert np.allclose(ratio, 0.1, rtol=0.02), ratio
    assert np.allclose(ideal[1e-4]["bound"] / ideal[1e-3]["bound"], 0.1, rtol=1e-6)
    quiet = _monte_carlo(RIGID_IDLE, noise=1e-4, seeds=range(20))
    spread_ratio = quiet["estimates"].std(axis=0, ddof=1) / rigid_idle["estimates"][:20].std(axis=0, ddof=1)
    bound_ratio = quiet["bound"] / rigid_idle["bound"]
    assert np.all(bound_ratio > 0.5)  # the tooth errors, not the noise, set the bound here
    assert np.allclose(spread_ratio, bound_ratio, rtol=0.1), (spread_ratio, bound_ratio)
    long = _monte_carlo(RIGID_IDLE, cycles=16, seeds=range(20), tooth_deg=0.0)
    short_bound = _monte_carlo(RIGID_IDLE, seeds=range(1), tooth_deg=0.0)["bound"]
    assert np.allclose(long["bound"] / short_bound, 0.5, rtol=0.02)
    assert np.all(long["estimates"].std(axis=0, ddof=1) / long["bound"] < 1.4)


def test_in_gear_the_intervals_are_honest_and_say_so():
    """Coupled to the vehicle the ripple is ~40x smaller: the intervals widen, still contain the
    truth, and the result says the levels cannot be told apart."""
    config, model, orbit, colloc, beta0 = _case(RIGID_IN_GEAR)
    hits, warned = [], []
    result = None
    for seed in range(20):
        columns = synthetic_trace(orbit, cycles=4, noise_rel=NOISE, tooth_error_deg=TOOTH_DEG, seed=seed)
        result = identify_misfire(config, validate_trace(columns), tooth_error_deg=TOOTH_DEG, guess=result)
        hits.append([lo <= t <= hi for (lo, hi), t in zip([*result.misfire_ci95, result.load_torque_ci95], (*TRUTH, beta0))])
        warned.append(not result.distinguishable and any("cannot tell" in w for w in result.warnings))
    assert np.mean(hits, axis=0).min() >= 0.9
    assert all(warned)


def test_rigid_mean_speed_depends_on_the_total_misfire_only_yet_levels_are_identified():
    """The paper's observation (Fig. 11): redistributing the same total misfire leaves the rigid
    engine's mean speed unchanged (to 4e-6 at idle: the energy balance holds exactly for the
    angle average of the speed-dependent load, which differs from the time average by the
    ripple's variance); the waveform still identifies the distribution."""
    other = (0.5, 0.3, 0.1, 0.2)  # the same total 1.1, not a rotation of the firing sequence
    config, model_a, orbit_a, colloc, beta0 = _case(RIGID_IDLE)
    _, model_b, orbit_b, colloc_b, _ = _case(RIGID_IDLE, other)
    assert orbit_b.mean_speed == pytest.approx(orbit_a.mean_speed, rel=1e-5)
    assert abs(orbit_b.speed_min - orbit_a.speed_min) > 0.1  # but not the waveform
    columns = synthetic_trace(orbit_b, cycles=4, noise_rel=NOISE, tooth_error_deg=TOOTH_DEG, seed=7)
    result = identify_misfire(config, validate_trace(columns), tooth_error_deg=TOOTH_DEG)
    for (lo, hi), t in zip(result.misfire_ci95, other):
        assert lo <= t <= hi
    assert np.argmax(result.misfire) == 0 and np.argmin(result.misfire) == 2


def test_one_cycle_trace_estimates_the_noise_from_the_residuals():
    config, model, orbit, colloc, beta0 = _case(RIGID_IDLE)
    columns = synthetic_trace(orbit, cycles=1, noise_rel=NOISE, tooth_error_deg=0.0, seed=3)
    result = identify_misfire(config, validate_trace(columns), tooth_error_deg=0.0)
    assert result.noise_std == pytest.approx(NOISE * orbit.mean_speed, rel=0.2)
    assert result.converged and math.isfinite(result.load_torque)
