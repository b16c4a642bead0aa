"""Results: save -> load restores an equal result; to_dict is JSON; to_pandas is the table."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import enginedyn
from enginedyn.analysis.frequency_response import ResponseCurve
from enginedyn.batch import BatchReport
from enginedyn.io.files import to_jsonable
from enginedyn.io.traces import validate_trace
from enginedyn.results import Branch, MisfireEstimate, PeriodicOrbit, Sensitivities, SimulationResult, SpecialPoint
from tests.configs import raw_config


def _same_json(a, b):
    """Equal as JSON values (non-finite floats become null on both sides)."""
    assert to_jsonable(a) == to_jsonable(b)


def _is_json(data):
    json.dumps(data, allow_nan=False)


# ---------------------------------------------------------------------------------------------
# SimulationResult


def _history():
    t = np.linspace(0.0, 0.1, 51)
    theta = 300.0 * t + 0.01 * np.sin(40.0 * t)
    omega = 300.0 + 0.4 * np.cos(40.0 * t)
    info = {"t": 0.1, "duration": 0.1, "mean_speed": 300.0001, "final_speed": float(omega[-1]), "stalled": False,
            "status": "ok", "message": "", "samples": 51, "config": "test", "model": "rigid"}
    return SimulationResult(t=t, states={"theta": theta, "omega": omega},
                            outputs={"speed": omega.copy(), "inertia": 0.1 + 0.01 * np.cos(2 * theta)}, info=info)


def _same_history(a, b):
    assert a.summary() == b.summary() and a.reference == b.reference
    np.testing.assert_array_equal(a.t, b.t)
    assert list(a.states) == list(b.states) and list(a.outputs) == list(b.outputs)
    for name in a.states:
        np.testing.assert_array_equal(a.states[name], b.states[name])
    for name in a.outputs:
        np.testing.assert_array_equal(a.outputs[name], b.outputs[name])


def test_simulation_result_round_trip(tmp_path):
    result = _history()
    path = result.save(tmp_path / "out")
    assert path == tmp_path / "out" / "summary.json"
    assert {p.name for p in (tmp_path / "out").iterdir()} == {"summary.json", "histories.csv", "histories.npz"}
    _same_history(result, SimulationResult.load(path))
    _same_history(result, SimulationResult.load(tmp_path / "out"))  # the directory
    other = result.save(tmp_path / "h", json_path=tmp_path / "result.json")
    assert other == tmp_path / "result.json"
    _same_history(result, SimulationResult.load(other))


def test_simulation_result_histories_beside_the_json_after_a_move(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = _history()
    result.save("out")  # records the relative paths out/histories.*
    (tmp_path / "out").rename(tmp_path / "moved")
    _same_history(result, SimulationResult.load(tmp_path / "moved" / "summary.json"))


def test_simulation_result_summary_is_a_copy_and_to_dict_is_json():
    result = _history()
    summary = result.summary()
    summary["t"] = -1.0
    assert result.summary()["t"] == 0.1 and result.mean_speed == 300.0001
    data = result.to_dict()
    _is_json(data)
    assert data["states"]["omega"] == result.states["omega"].tolist() and data["reference"] == "theta"
    table = result.to_pandas()
    assert table.index.name == "time_s" and {"crank_angle_deg", "theta", "omega", "speed", "inertia"} <= set(table)


def test_simulation_result_load_rejects_other_json(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"t": 1.0, "histories": {"csv": "histories.csv", "npz": "histories.npz"}}))
    with pytest.raises(ValueError, match="no states"):
        SimulationResult.load(path)


# ---------------------------------------------------------------------------------------------
# PeriodicOrbit


def _orbit(converged=True, model="rigid"):
    angle = np.linspace(0.0, 720.0, 9)
    nan = float("nan")
    waveforms = {"crank_angle_deg": angle, "time_s": angle / 720.0 * 0.02, "speed": 628.0 + np.sin(np.radians(angle))}
    if model == "flexible":
        waveforms["twist_1_load"] = 1e-3 * np.cos(np.radians(angle))
    return PeriodicOrbit(
        converged=converged, mean_speed=628.3 if converged else nan, period=0.02 if converged else nan,
        speed_min=627.0, speed_max=629.0, cyclic_irregularity=0.003, twist_max=0.0, stable=True,
        floquet_multipliers=np.array([0.5 + 0.25j, 0.5 - 0.25j, -0.1]), status="Solve_Succeeded", iterations=7,
        max_residual=3e-12 if converged else nan, solve_time=0.25, intervals=64, degree=4, model=model,
        config_name="test", parameters={"operating_point.mean_effective_pressure": 8e5, "load.damping": 0.0},
        waveforms=waveforms, orbit_state_names=["omega"], orbit_s=np.linspace(0, 4 * math.pi, 5),
        orbit_y=np.arange(5.0).reshape(5, 1), mesh=np.linspace(0, 4 * math.pi, 3), node_values=np.ones((2, 5, 1)),
    )


@pytest.mark.parametrize("converged", [True, False])
def test_periodic_orbit_round_trip(tmp_path, converged):
    orbit = _orbit(converged)
    path = orbit.save(tmp_path / "steady.json")
    assert path == tmp_path / "steady.json"
    assert (tmp_path / "steady_waveforms.csv").is_file() and (tmp_path / "steady.npz").is_file()
    loaded = PeriodicOrbit.load(path)
    _same_json(orbit.summary(), loaded.summary())
    np.testing.assert_array_equal(loaded.floquet_multipliers, orbit.floquet_multipliers)
    for name in ("orbit_s", "orbit_y", "mesh", "node_values"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(orbit, name))
    assert loaded.orbit_state_names == orbit.orbit_state_names and list(loaded.waveforms) == list(orbit.waveforms)
    for name, values in orbit.waveforms.items():
        np.testing.assert_array_equal(loaded.waveforms[name], values)


def test_periodic_orbit_to_dict_and_pandas():
    orbit = _orbit()
    data = orbit.to_dict()
    _is_json(data)
    assert data["floquet_multipliers"][0] == [0.5, 0.25] and data["node_values"] == orbit.node_values.tolist()
    assert orbit.to_pandas().index.name == "crank_angle_deg"


# ---------------------------------------------------------------------------------------------
# Branch


def _branch():
    branch = Branch(parameter="operating_point.mean_effective_pressure", start=1e5, stop=1e6, config_name="test",
                    model="rigid", wall_time=1.5, end="reached stop")
    for value in (1e5, 2e5, 3e5):
        branch.add_point(_orbit(), value, {"sensitivity": {"mean_speed": {"load.damping": -value * 1e-6}}})
    branch.special_points.append(SpecialPoint(type="fold", value=2.5e5, mean_speed=500.0, note="test"))
    return branch


def test_branch_round_trip(tmp_path):
    branch = _branch()
    path = branch.save(tmp_path / "b.json", tmp_path / "b.csv")
    assert path == tmp_path / "b.json" and (tmp_path / "b.csv").is_file()
    loaded = Branch.load(path)
    _same_json(branch.summary(), loaded.summary())
    assert loaded.special_points == branch.special_points and loaded.wall_time == branch.wall_time
    assert branch.save(tmp_path / "only.json") == tmp_path / "only.json"


def test_branch_to_dict_and_pandas():
    branch = _branch()
    _is_json(branch.to_dict())
    table = branch.to_pandas()
    assert len(table) == 3 and table["value"].tolist() == [1e5, 2e5, 3e5]
    assert table["d_mean_speed/d_load.damping"].tolist() == pytest.approx([-0.1, -0.2, -0.3])


# ---------------------------------------------------------------------------------------------
# Sensitivities


def _sensitivities():
    return Sensitivities(
        values={"mean_speed": 500.0, "speed_min": 0.0},
        derivatives={"mean_speed": {"a.b": 2.0, "c.d": -0.5}, "speed_min": {"a.b": 1.0, "c.d": 0.0}},
        left_derivatives={"speed_min": {"c.d": 0.25}},
        parameters={"a.b": 10.0, "c.d": 4.0},
        config_name="test", model="rigid", steady_time=0.5, derivative_time=0.125,
    )


def test_sensitivities_round_trip(tmp_path):
    result = _sensitivities()
    path = result.save(tmp_path / "s.json")
    assert path == tmp_path / "s.json"
    assert list(json.loads(path.read_text())) == ["mean_speed", "speed_min"]  # one entry per output
    loaded = Sensitivities.load(path)
    assert loaded == result
    assert loaded.summary() == result.summary()


def test_sensitivities_to_dict_and_pandas():
    result = _sensitivities()
    data = result.to_dict()
    _is_json(data)
    assert data["elasticities"]["mean_speed"] == {"a.b": 10.0 / 500.0 * 2.0, "c.d": 4.0 / 500.0 * -0.5}
    assert data["elasticities"]["speed_min"] == {"a.b": None, "c.d": None}
    table = result.to_pandas()
    assert table.index.names == ["output", "parameter"] and len(table) == 4
    assert table.loc[("speed_min", "c.d"), "left_derivative"] == 0.25
    assert np.isnan(table.loc[("mean_speed", "a.b"), "left_derivative"])
    assert np.isnan(table.loc[("speed_min", "a.b"), "elasticity"])


# ---------------------------------------------------------------------------------------------
# MisfireEstimate


def _estimate():
    angle = np.linspace(6.0, 720.0, 120)
    return MisfireEstimate(
        misfire=[0.3, 0.0], misfire_ci95=[[0.25, 0.35], [0.0, 0.05]], load_torque=12.5, load_torque_ci95=[12.0, 13.0],
        covariance=[[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 0.01]], residual_rms=0.02, noise_std=0.03,
        converged=True, status="Solve_Succeeded", iterations=9, distinguishable=True, warnings=["a warning"],
        cycles=4.0, rows=464, config_name="test", source="trace.csv", fit_angle_deg=angle,
        fit_measured=400.0 + np.sin(np.radians(angle)), fit_predicted=400.0 + 0.9 * np.sin(np.radians(angle)),
        fit_model=400.0 + 0.8 * np.sin(np.radians(angle)), solve_time=0.75,
    )


def test_misfire_estimate_round_trip(tmp_path):
    result = _estimate()
    path = result.save(tmp_path / "id.json")
    assert path == tmp_path / "id.json" and (tmp_path / "id.npz").is_file()
    loaded = MisfireEstimate.load(path)
    assert loaded.summary() == result.summary()
    for name in ("fit_angle_deg", "fit_measured", "fit_predicted", "fit_model"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))


def test_misfire_estimate_to_dict_and_pandas():
    result = _estimate()
    data = result.to_dict()
    _is_json(data)
    assert data["fit"]["measured"] == result.fit_measured.tolist()
    table = result.to_pandas()
    assert table.index.name == "angle_deg" and list(table) == ["measured", "predicted", "model"]


# ---------------------------------------------------------------------------------------------
# ModalResult (a real one: cheap)


def test_modal_result_round_trip(tmp_path):
    result = enginedyn.modes(enginedyn.load_config(raw_config("four_cylinder_flexible.yaml")))
    path = result.save(tmp_path / "modes.json")
    assert path == tmp_path / "modes.json"
    loaded = enginedyn.ModalResult.load(path)
    assert loaded.summary() == result.summary()
    for name in ("natural_frequencies_hz", "mode_shapes", "inertias", "stiffnesses", "campbell_orders"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))
    assert loaded.coordinates == result.coordinates and loaded.campbell == result.campbell
    _is_json(result.to_dict())
    table = result.to_pandas()
    assert table.index.tolist() == [1, 2, 3, 4] and list(table) == ["frequency_hz", *result.coordinates]
    np.testing.assert_array_equal(table.to_numpy()[:, 1:], result.mode_shapes)


# ---------------------------------------------------------------------------------------------
# Trace, BatchReport, ResponseCurve


def test_trace_round_trip(tmp_path):
    angle = np.arange(0.0, 1440.0, 6.0) + 0.123456789
    trace = validate_trace({"crank_angle_deg": angle, "speed_rad_s": 400.0 + np.sin(np.radians(angle)),
                            "time_s": np.radians(angle) / 400.0}, "synthetic")
    path = trace.save(tmp_path / "t.csv")
    assert path == tmp_path / "t.csv"
    loaded = enginedyn.Trace.load(path)
    for name, values in trace.columns().items():  # CSV: 10 significant digits
        np.testing.assert_allclose(loaded.columns()[name], values, rtol=1e-9)
    summary, expected = loaded.summary(), trace.summary()
    assert (summary["rows"], summary["has_time"], summary["source"]) == (expected["rows"], True, str(path))
    assert summary["cycles"] == pytest.approx(expected["cycles"], rel=1e-9)
    assert summary["crank_angle_deg"] == pytest.approx(expected["crank_angle_deg"], rel=1e-9)
    _is_json(trace.to_dict())
    assert trace.to_pandas().index.name == "crank_angle_deg"


def test_batch_report_round_trip(tmp_path):
    table = tmp_path / "summary.csv"
    table.write_text("trace,status\nt1.csv,ok\nt2.csv,bad input\n")
    report = BatchReport(total=2, fitted=2, skipped=0, bad_input=1, failed=0, summary_csv=table)
    path = report.save(tmp_path / "report.json")
    assert path == tmp_path / "report.json"
    assert BatchReport.load(path) == report
    assert report.to_dict() == report.summary() == {"traces": 2, "fitted": 2, "kept_from_earlier_run": 0,
                                                     "bad_input": 1, "failed": 0, "summary": str(table)}
    assert report.to_pandas()["status"].tolist() == ["ok", "bad input"]


def test_response_curve_round_trip(tmp_path):
    curve = ResponseCurve(number=4, sigma=np.array([-1.0, 0.0, 1.0]), p_eff=np.array([5e5, 6e5, 7e5]),
                          mean_speed=np.array([300.0, 310.0, 320.0]), twist_amplitude=np.array([0.01, 0.05, 0.02]),
                          stable=np.array([True, False, True]), segment=np.array([0.0, 0.0, 1.0]))
    path = curve.save(tmp_path / "curve.json")
    assert path == tmp_path / "curve.json"
    loaded = ResponseCurve.load(path)
    assert loaded.summary() == curve.summary() and loaded.summary()["peak"]["sigma"] == 0.0
    for name in ("sigma", "p_eff", "mean_speed", "twist_amplitude", "stable", "segment"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(curve, name))
    _is_json(curve.to_dict())
    assert curve.to_pandas()["stable"].tolist() == [True, False, True]


def test_every_save_returns_the_path_written(tmp_path):
    """save() returns a Path, never a dict or None."""
    for name, result in (("h", _history()), ("o.json", _orbit()), ("b.json", _branch()), ("s.json", _sensitivities()),
                         ("m.json", _estimate())):
        path = result.save(tmp_path / name)
        assert isinstance(path, Path) and path.is_file()
