"""``identify --fit KEY``: config parameters estimated with the misfire levels (docs/identification.md).

Traces of the idling engine with a light flywheel (0.03 kg m^2, so that the inertia shows in the
ripple), made from the steady state at a true inertia 10 % above the config's and at the
config's own; each is fitted with the inertia free. The truth must lie in the 95 % intervals,
whose width must agree with the Cramér–Rao bound at the truth; p_eff fitted together with every
level is reported undetermined (the gas torque depends on p_eff (1 - m_j) only).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from enginedyn import build_model, load_config, steady_state
from enginedyn.cli import main
from enginedyn.io.traces import validate_trace, write_trace
from enginedyn.results import MisfireEstimate
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers.identify import Z95, cramer_rao_bound, identify_misfire
from tests.cli_helpers import one_line

ROOT = Path(__file__).resolve().parents[2]
IDLE = ROOT / "configs" / "four_cylinder_rigid_idle.yaml"
LIGHT = {"load.flywheel_inertia": 0.03}
TRUTH = (0.3, 0.1, 0.5, 0.2)
INERTIA = "load.flywheel_inertia"


def _trace(inertia: float, seed: int):
    config = load_config(IDLE, LIGHT | {INERTIA: inertia} | {f"operating_point.misfire.{j + 1}": v for j, v in enumerate(TRUTH)})
    orbit = steady_state(build_model(config))
    return validate_trace(synthetic_trace(orbit, cycles=4, seed=seed)), orbit


@pytest.fixture(scope="module")
def config():
    return load_config(IDLE, LIGHT)


@pytest.fixture(scope="module")
def off_by_ten_percent(config):
    trace, orbit = _trace(0.033, seed=5)
    return trace, orbit, identify_misfire(config, trace, fit=[INERTIA])


def test_inertia_ten_percent_off_is_recovered(config, off_by_ten_percent, tmp_path):
    trace, orbit, result = off_by_ten_percent
    assert result.converged
    entry = result.fitted[INERTIA]
    lo, hi = entry["ci95"]
    assert lo < 0.033 < hi and lo < entry["value"] < hi
    for (a, b), truth in zip(result.misfire_ci95, TRUTH):
        assert a < truth < b
    # the interval is the Cramér-Rao bound at the truth, give or take the move from truth to estimate
    bound = cramer_rao_bound(config, trace, TRUTH, 6.0, noise_std=1e-3 * orbit.mean_speed, fit={INERTIA: 0.033})
    assert (hi - lo) / 2 == pytest.approx(Z95 * np.sqrt(bound[-1, -1]), rel=0.2)
    # the inertia costs the levels: the uniform level and the inertia both scale the ripple
    alone = cramer_rao_bound(config, trace, TRUTH, 6.0, noise_std=1e-3 * orbit.mean_speed)
    assert np.all(np.diag(bound)[:4] > 25 * np.diag(alone)[:4])
    assert result.summary()["fitted"] == result.fitted
    assert MisfireEstimate.load(result.save(tmp_path / "fit.json")).fitted == result.fitted


def test_config_value_is_covered(config):
    """Traces at the config's own inertia, 8 seeds: the intervals hold it (95 %: at most one of 8
    may miss), the estimates scatter about it as their intervals say, without bias."""
    previous, estimates, half = None, [], []
    for seed in range(8):
        trace, _ = _trace(0.03, seed)
        previous = identify_misfire(config, trace, fit=[INERTIA], guess=previous)
        entry = previous.fitted[INERTIA]
        estimates.append(entry["value"])
        half.append((entry["ci95"][1] - entry["ci95"][0]) / 2)
    estimates, std = np.array(estimates), np.mean(half) / Z95
    assert np.sum(np.abs(estimates - 0.03) < Z95 * std) >= 7
    assert 0.4 * std < np.std(estimates) < 1.6 * std  # measured: 0.0010 against 0.0012
    assert abs(np.mean(estimates) - 0.03) < 3 * std / np.sqrt(8)


def test_p_eff_with_every_level_is_undetermined(config):
    """p_eff fitted with all four levels: only p_eff (1 - m_j) reaches the speed, so the information
    matrix is singular: p_eff has no value, the levels no interval, and a warning names them."""
    trace, orbit = _trace(0.03, seed=7)
    key = "operating_point.mean_effective_pressure"
    bound = cramer_rao_bound(config, trace, TRUTH, 6.0, noise_std=1e-3 * orbit.mean_speed, fit={key: 1e5})
    assert np.all(np.isinf(np.diag(bound)[[0, 1, 2, 3, 5]])) and np.isfinite(bound[4, 4])
    result = identify_misfire(config, trace, fit=[key])
    assert result.fitted[key] == {"value": None, "ci95": None}
    assert result.misfire_ci95 == [[0.0, 1.0]] * 4 and not result.distinguishable
    assert any("cannot determine" in w and key in w for w in result.warnings)


@pytest.mark.parametrize("fit, words", [
    ("load.flywheel_inertias", ["--fit", "load.flywheel_inertias", "not a numeric parameter"]),
    ("engine.firing_order", ["--fit", "engine.firing_order", "not a numeric parameter"]),
    ("operating_point.misfire.2", ["--fit", "misfire.2", "always fitted"]),
    ("load.resisting_torque.constant", ["--fit", "constant", "always fitted"]),
    ("load.flywheel_inertia=-0.1", ["--fit", "load.flywheel_inertia", "greater than or equal to 0"]),
])
def test_bad_fit_key_is_exit_2(tmp_path, capsys, fit, words):
    config = load_config(IDLE)
    orbit = steady_state(build_model(config))
    columns = synthetic_trace(orbit, cycles=1, seed=0)
    path = write_trace(tmp_path / "t.csv", {k: columns[k] for k in ("crank_angle_deg", "speed_rad_s", "time_s")})
    assert main(["identify", str(IDLE), str(path), "--fit", fit]) == 2
    one_line(capsys.readouterr().err, *words)
