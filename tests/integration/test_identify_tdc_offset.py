"""``--fit sensor.tdc_offset_deg``: the wheel's TDC offset fitted with the levels (docs/identification.md).

A wheel whose cylinder-1 firing TDC lies 3 deg after the reference edge, decoded with the
config's 0 deg, gives a trace whose angles are the true crank angles plus 3 deg. Fitted with the
offset free from 0, the interval must hold 3 deg and the levels must be those of the trace with
the true angles (the offset known), steady and cycle by cycle.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import enginedyn
from enginedyn.errors import InputError
from enginedyn.io.traces import validate_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers.identify import identify_misfire
from enginedyn.solvers.transient_fit import identify_cycles
from tests.cli_helpers import one_line, run_main
from tests.configs import CONFIGS
from tests.transient_traces import edge_trace, transient_history

IDLE = CONFIGS / "four_cylinder_rigid_idle.yaml"
KEY = "sensor.tdc_offset_deg"
OFFSET = 3.0  # [deg] the wheel's true TDC offset; the config says 0


def _shifted(trace, deg: float):
    return dataclasses.replace(trace, crank_angle_deg=trace.crank_angle_deg + deg)


@pytest.fixture(scope="module")
def model():
    return enginedyn.build_model(enginedyn.load_config(IDLE))


def test_steady_fit_recovers_the_offset(model):
    truth = (0.3, 0.1, 0.5, 0.2)
    orbit = enginedyn.steady_state(model, parameters={f"operating_point.misfire.{j + 1}": m for j, m in enumerate(truth)})
    trace = validate_trace(synthetic_trace(orbit, cycles=4, seed=5))
    known = identify_misfire(model, trace)
    fitted = identify_misfire(model, _shifted(trace, OFFSET), fit=[KEY])
    lo, hi = fitted.fitted[KEY]["ci95"]
    assert fitted.converged and lo < OFFSET < hi and hi - lo < 1.0
    # the offset costs the levels little: the same estimates and intervals as with it known
    half = np.diff(known.misfire_ci95, axis=1).ravel() / 2
    assert np.max(np.abs(np.subtract(fitted.misfire, known.misfire)) / half) < 0.1
    assert np.diff(fitted.misfire_ci95, axis=1).ravel() / 2 == pytest.approx(half, rel=0.05)


def test_per_cycle_fit_recovers_the_offset(model):
    truth = np.zeros((4, 4))
    truth[2, 2] = 1.0  # cylinder 3 misfires in cycle 2; cycles 1 and 2 complete
    history = transient_history(model, truth, start_deg=100.0, end_deg=3 * 720.0 + 300.0, speed=170.0)
    trace = edge_trace(history, noise_rel=1e-3, seed=5)
    known = identify_cycles(model, trace, tooth_error_deg=0.0)
    fitted = identify_cycles(model, _shifted(trace, OFFSET), tooth_error_deg=0.0, fit=[KEY])
    lo, hi = fitted.fitted[KEY]["ci95"]
    assert fitted.converged and lo < OFFSET < hi and hi - lo < 1.0
    assert fitted.misfires() == known.misfires() == [(2, 3)]
    half = np.array([np.diff(c["misfire_ci95"], axis=1).ravel() / 2 for c in known.cycles])
    assert np.max(np.abs(fitted.levels() - known.levels()) / half) < 0.2
    assert np.array([np.diff(c["misfire_ci95"], axis=1).ravel() / 2 for c in fitted.cycles]) == pytest.approx(half, rel=0.05)


def test_bad_offset_keys(model, tmp_path):
    trace = validate_trace({"crank_angle_deg": np.arange(0.0, 1500.0, 6.0), "speed_rad_s": np.full(250, 170.0)})
    with pytest.raises(InputError, match=f"fit: {KEY}=north: expected a number or a quantity"):
        identify_cycles(model, trace, fit=[f"{KEY}=north"])
    with pytest.raises(InputError, match=f"fit: {KEY}: given twice"):
        identify_misfire(model, trace, fit=[KEY, f"{KEY}=2"])
    with_sensor = enginedyn.load_config(IDLE, {"sensor.tdc_offset_deg": "0.5 deg"})
    with pytest.raises(InputError, match="sensor.tooth_error_deg: a number of the sensor"):
        identify_misfire(with_sensor, trace, fit=["sensor.tooth_error_deg"])
    path = trace.save(tmp_path / "t.csv")
    code, _, err = run_main(["identify", str(IDLE), str(path), "--per-cycle", "--fit", f"{KEY}=5 kg"])
    assert code == 2
    one_line(err, f"{KEY}=5 kg", "cannot be converted to degree")
