"""Discretization error of a steady state: the estimate against the error measured on a much
finer mesh, and the interval count an error tolerance selects."""

import json
from pathlib import Path

import pytest

import enginedyn
from enginedyn.errors import ConfigError
from enginedyn.solvers.mesh_error import error_of_coarse, orbit_difference
from tests.cli_helpers import one_line, run_cli

CONFIG = str(Path(__file__).resolve().parents[2] / "configs" / "four_cylinder_rigid.yaml")


@pytest.fixture(scope="module")
def model():
    return enginedyn.build_model(enginedyn.load_config(CONFIG))


@pytest.fixture(scope="module")
def reference(model):
    return enginedyn.steady_state(model, intervals=256)


@pytest.mark.parametrize("intervals", [8, 16, 32])
def test_estimate_is_the_error_measured_on_a_fine_mesh(model, reference, intervals):
    orbit = enginedyn.steady_state(model, intervals=intervals, estimate_error=True)
    true = orbit_difference(orbit, reference)
    assert orbit.intervals == intervals
    assert 0.8 * true < orbit.discretization_error < 1.25 * true


def test_error_factor_follows_the_order_of_the_scheme():
    # degree d converges as h^(d+1): the coarse error is the difference times 2^(d+1)/(2^(d+1)-1)
    assert error_of_coarse(1.0, 4) == pytest.approx(32 / 31)
    assert error_of_coarse(1.0, 1) == pytest.approx(4 / 3)


def test_tolerance_selects_the_fewest_intervals_that_meet_it(model, reference):
    tol = 1e-6
    orbit = enginedyn.steady_state(model, error_tolerance=tol)
    assert orbit.converged and orbit.discretization_error <= tol
    assert orbit_difference(orbit, reference) <= tol
    half = enginedyn.steady_state(model, intervals=orbit.intervals // 2)
    assert orbit_difference(half, reference) > tol
    assert orbit.mean_speed == pytest.approx(reference.mean_speed, rel=tol)


def test_plain_solve_reports_no_estimate(model):
    assert enginedyn.steady_state(model, intervals=16).discretization_error is None


def test_cli_error_tolerance(tmp_path):
    out = tmp_path / "s.json"
    result = run_cli(["steady", CONFIG, "--set", "solver.intervals=16", "--error-tolerance", "1e-4", "--json", str(out)])
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    # 16 intervals err by 8e-5 (test above), 8 by 2e-3
    assert data["intervals"] == 16 and data["discretization_error"] <= 1e-4
    bad = run_cli(["steady", CONFIG, "--error-tolerance", "-1"])
    assert bad.returncode == 2
    one_line(bad.stderr, "error tolerance")


def test_config_key_error_tolerance_is_validated():
    with pytest.raises(ConfigError, match="error_tolerance"):
        enginedyn.load_config(CONFIG).with_overrides({"solver.error_tolerance": 2.0})
