"""Decoded traces in identification: the trace --raw / decode round trip on the command line,
phase-unknown traces (both phases fitted), instantaneous speed samples, the trace metadata."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from enginedyn import build_model, identify_misfire, load_config, steady_state
from enginedyn.io.traces import read_trace, validate_trace, write_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.sensors.decode import decode
from enginedyn.solvers import periodic
from tests.cli_helpers import run_cli

ROOT = Path(__file__).resolve().parents[2]
IDLE = ROOT / "configs" / "four_cylinder_rigid_idle.yaml"
LEVELS = [0.3, 0.1, 0.5, 0.2]
UNEVEN = {"engine.firing_order": None, "engine.firing_angles_deg": [0, 180, 270, 540]}


def test_raw_round_trip_on_the_command_line(tmp_path):
    """trace --raw edges (1 us timer, tooth errors, cam at 90 deg) decoded: the edge times of the
    trace of the same seed (synthetic_trace) to the timer tick, the same angles; identify's 95 %
    intervals hold the levels."""
    res = run_cli(["trace", str(IDLE), "--set", f"operating_point.misfire={LEVELS}", "--cycles", "2", "--seed", "3",
                   "--tooth-error-deg", "0.05", "--raw", "edges", "--cam-deg", "90", "--out", str(tmp_path / "raw.csv")])
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["columns"] == ["Time [s]", "Channel 0", "Channel 1"]
    orbit = steady_state(load_config(IDLE, {"operating_point.misfire": LEVELS}))
    truth = synthetic_trace(orbit, cycles=2, tooth_error_deg=0.05, seed=3)
    decoded = decode(tmp_path / "raw.csv", "60-2", cam_channel=3, cam_deg=90.0).trace
    assert decoded.phase_known
    np.testing.assert_allclose(decoded.crank_angle_deg, truth["crank_angle_deg"], atol=1e-9)
    t = decoded.time_s - decoded.time_s[0]
    assert np.abs(t - truth["time_s"]).max() <= 1.0e-6 + 1e-12
    estimate = identify_misfire(load_config(IDLE), decoded, tooth_error_deg=0.05)
    for level, (low, high) in zip(LEVELS, estimate.misfire_ci95):
        assert low <= level <= high
    assert np.abs(np.array(estimate.misfire) - LEVELS).max() < 0.1


@pytest.fixture(scope="module")
def uneven():
    model = build_model(load_config(IDLE, {**UNEVEN, "operating_point.misfire": LEVELS}))
    return model, steady_state(model)


def test_unknown_phase_fits_both_and_keeps_the_better(uneven):
    """An engine whose firing is not symmetric under 360 deg: the wrong phase fits 10x worse."""
    model, orbit = uneven
    cols = {k: v for k, v in synthetic_trace(orbit, cycles=3, noise_rel=1e-3, seed=3).items()
            if k in ("crank_angle_deg", "speed_rad_s", "time_s")}
    cols["crank_angle_deg"] = cols["crank_angle_deg"] + 360.0  # the decoder took the wrong revolution
    trace = validate_trace(cols, phase_known=False)
    result = identify_misfire(load_config(IDLE, UNEVEN), trace)
    assert np.abs(np.array(result.misfire) - LEVELS).max() < 0.03
    note = result.warnings[-1]
    assert note.startswith("phase unknown") and "second revolution" in note
    ratio = float(note.split("ratio ")[1].split(";")[0])
    assert ratio > 10


def test_unknown_phase_of_an_even_four_says_which_cylinders_may_swap():
    model = build_model(load_config(IDLE, {"operating_point.misfire": LEVELS}))
    cols = {k: v for k, v in synthetic_trace(steady_state(model), cycles=2, noise_rel=1e-3, seed=4).items()
            if k in ("crank_angle_deg", "speed_rad_s", "time_s")}
    result = identify_misfire(load_config(IDLE), validate_trace(cols, phase_known=False))
    assert "fit nearly alike" in result.warnings[-1] and "1 and 4, 2 and 3" in result.warnings[-1]


def test_instantaneous_speeds_are_fitted_as_such(tmp_path):
    """Samples of the orbit's speed at the edges: fitted as instantaneous the levels come back;
    read as means since the previous row they do not (residuals 5x larger)."""
    model = build_model(load_config(IDLE, {"operating_point.misfire": LEVELS}))
    orbit = steady_state(model)
    colloc = periodic.steady_solver(model).colloc
    angle = np.arange(0.0, 3 * 720.0 + 1e-9, 6.0)
    speed = colloc.interpolate(np.asarray(orbit.node_values).ravel(), np.asarray(orbit.mesh), np.radians(angle))[:, -1]
    speed = speed * (1 + 1e-3 * np.random.default_rng(1).standard_normal(speed.size))
    path = tmp_path / "encoder.csv"
    write_trace(path, {"crank_angle_deg": angle, "speed_rad_s": speed}, speed_kind="instantaneous")
    trace = read_trace(path)
    assert trace.speed_kind == "instantaneous" and path.read_text().startswith("# speed_kind: instantaneous\n")
    fit = identify_misfire(load_config(IDLE), trace)
    assert np.abs(np.array(fit.misfire) - LEVELS).max() < 0.02
    as_mean = identify_misfire(load_config(IDLE), read_trace(path, speed_kind="mean"), tooth_error_deg=0.0)  # an encoder
    assert as_mean.residual_rms > 3 * fit.residual_rms


def test_trace_metadata_round_trips(tmp_path):
    angle = np.arange(0.0, 1440.0 + 1e-9, 6.0)
    speed = np.full(angle.size, 100.0)
    time = np.radians(angle) / 100.0
    cols = {"crank_angle_deg": angle, "speed_rad_s": speed, "time_s": time}
    for name in ("a.csv", "a.mf4"):
        write_trace(tmp_path / name, cols, phase_known=False, speed_kind="instantaneous")
        trace = read_trace(tmp_path / name)
        assert (trace.phase_known, trace.speed_kind) == (False, "instantaneous")
        write_trace(tmp_path / name, cols)
        trace = read_trace(tmp_path / name)
        assert (trace.phase_known, trace.speed_kind) == (True, "mean")
    column = tmp_path / "col.csv"
    column.write_text("crank_angle_deg,speed_rad_s,speed_kind\n" + "".join(f"{a},100,instantaneous\n" for a in angle))
    assert read_trace(column).speed_kind == "instantaneous"


def test_raw_transient_hall_and_sensor_section(tmp_path, capsys):
    """trace --raw hall of a coast-down (simulate) with the wheel from the config's sensor section,
    decoded with --config: the wheel and TDC offset come from the config; a flag overrides them."""
    from enginedyn.cli import main

    config = tmp_path / "idle.yaml"
    config.write_text(IDLE.read_text() + "sensor:\n  wheel: 36-1\n  tdc_offset_deg: 30\n  tooth_error_deg: 0\n")
    raw = tmp_path / "hall.csv"
    assert main(["trace", str(config), "--set", "operating_point.mean_effective_pressure=0", "--raw", "hall",
                 "--duration", "0.3", "--initial-speed", "300",
                 "--sample-rate", "40000", "--out", str(raw), "--seed", "1"]) == 0
    made = json.loads(capsys.readouterr().out)
    assert (made["wheel"], made["tdc_offset_deg"], made["columns"]) == ("36-1", 30.0, ["time_s", "crank_V"])
    assert main(["decode", str(raw), "--config", str(config), "--out", str(tmp_path / "d.csv")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["wheel"] == "36-1" and out["speed_max_rad_s"] > 1.15 * out["speed_min_rad_s"]
    trace = read_trace(tmp_path / "d.csv")
    assert trace.crank_angle_deg[0] % 360.0 == pytest.approx(330.0)  # tooth 0 sits 30 deg before TDC
    assert main(["decode", str(raw), "--config", str(config), "--wheel", "60-2", "--out", str(tmp_path / "e.csv")]) == 2
    assert "fits no wheel 60-2" in capsys.readouterr().err
    assert not (tmp_path / "e.csv").exists()


def test_sensor_numbers_are_parameters():
    from enginedyn import parameter_table

    table = parameter_table(load_config(IDLE, {"sensor.tdc_offset_deg": "0.5 rad"}))
    assert table["sensor.tdc_offset_deg"] == pytest.approx(28.64788976) and table["sensor.tooth_error_deg"] == 0.05
    assert not any(k.startswith("sensor.") for k in parameter_table(load_config(IDLE)))


def test_crank_location_on_the_command_line(tmp_path, capsys):
    """A flexible engine with ``sensor: {location: crank}``: trace -> identify, and trace --raw
    analog -> decode -> identify. The decoded edge times are throw 1's (synthetic_trace with
    location crank), to the jitter of the 10 mV noise on the VR signal at 82 rad/s (rms 1.6 us),
    not the flywheel's (rms 12 us off); every fitted level lies in its 95 % interval, and the
    JSON says where the wheel sat."""
    from enginedyn.cli import main

    config = tmp_path / "crank.yaml"
    flexible = (ROOT / "configs" / "four_cylinder_flexible_idle.yaml").read_text()
    config.write_text(flexible + "sensor:\n  location: crank\n")
    made = ["--set", f"operating_point.misfire={LEVELS}", "--cycles", "2", "--seed", "3"]

    def identified(trace):
        assert main(["identify", str(config), str(trace)]) == 0
        result = json.loads(capsys.readouterr().out)
        assert result["location"] == "crank"
        for level, (low, high) in zip(LEVELS, result["misfire_ci95"]):
            assert low <= level <= high

    assert main(["trace", str(config), *made, "--noise-rel", "2e-4", "--out", str(tmp_path / "t.csv")]) == 0
    capsys.readouterr()
    identified(tmp_path / "t.csv")
    assert main(["trace", str(config), *made, "--raw", "analog", "--cam-deg", "90", "--out", str(tmp_path / "raw.csv")]) == 0
    assert main(["decode", str(tmp_path / "raw.csv"), "--wheel", "60-2", "--cam-channel", "3", "--cam-deg", "90",
                 "--out", str(tmp_path / "d.csv")]) == 0
    capsys.readouterr()
    decoded = read_trace(tmp_path / "d.csv")
    orbit = steady_state(load_config(config, {"operating_point.misfire": LEVELS}))
    times = {where: synthetic_trace(orbit, cycles=2, seed=3, location=where)["time_s"] for where in ("crank", "flywheel")}
    t = decoded.time_s - decoded.time_s[0]
    rms = {where: np.sqrt(np.mean((t - times[where]) ** 2)) for where in times}
    assert rms["crank"] < 2.5e-6 and rms["flywheel"] > 1e-5  # measured 1.6 and 12 us
    identified(tmp_path / "d.csv")
