"""Measured traces: the crank-wheel sensor model, bad traces (exit 2 with the reason), MDF4, the
`trace` and `identify` commands, and a resumable parallel batch."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from enginedyn import InputError, build_model, load_config, steady_state
from enginedyn.io.traces import read_trace, write_trace
from enginedyn.sensors import CrankWheel, synthetic_trace
from enginedyn.solvers import periodic
from tests.cli_helpers import one_line, run_cli

ROOT = Path(__file__).resolve().parents[2]
IDLE = ROOT / "configs" / "four_cylinder_rigid_idle.yaml"
MISFIRE = "operating_point.misfire=[0.3, 0.1, 0.5, 0.2]"


@pytest.fixture(scope="module")
def idle_orbit():
    model = build_model(load_config(IDLE))
    return steady_state(model), periodic.steady_solver(model).colloc


def _clean_trace(tmp_path, **changes) -> Path:
    """A valid 2-cycle trace of an ideal 6 deg encoder, with columns replaced or removed."""
    angle = np.arange(0, 1440.0 + 1e-9, 6.0)
    speed = 100 + np.sin(np.radians(2 * angle))
    time = np.concatenate([[0.0], np.cumsum(np.radians(6.0) / speed[1:])])
    cols = {"crank_angle_deg": angle, "speed_rad_s": speed, "time_s": time}
    for key, value in changes.items():
        if value is None:
            cols.pop(key)
        else:
            cols[key] = value
    path = tmp_path / "trace.csv"
    write_trace(path, cols)
    return path


def test_sensor_model_keeps_time_and_angle_exact(idle_orbit):
    """Whatever the tooth errors, every revolution's time is the orbit's: the mean speed of the
    trace (total nominal angle over total time) equals the steady mean speed to rounding; with
    an ideal wheel each tooth speed is the mean over its 6 deg of the orbit's speed."""
    orbit, colloc = idle_orbit
    wheel = CrankWheel.parse("60-2")
    assert (wheel.teeth, math.degrees(wheel.pitch)) == (58, 6.0)
    trace = synthetic_trace(orbit, cycles=3, noise_rel=0.0, tooth_error_deg=0.1, seed=1)
    assert trace["speed_rad_s"].size == 3 * 116 + 1
    total = math.radians(trace["crank_angle_deg"][-1]) / trace["time_s"][-1]
    assert total == pytest.approx(orbit.mean_speed, rel=1e-12)
    ideal = synthetic_trace(orbit, cycles=1, noise_rel=0.0, tooth_error_deg=0.0)
    # the step 6 -> 12 deg: time by the trapezoidal rule on 2001 points of the orbit's polynomials
    angle = np.radians(np.linspace(6.0, 12.0, 2001))
    speed = colloc.interpolate(np.asarray(orbit.node_values).ravel(), np.asarray(orbit.mesh), angle)[:, -1]
    dt = np.trapezoid(1.0 / speed, angle)
    assert ideal["speed_rad_s"][2] == pytest.approx(math.radians(6.0) / dt, rel=1e-9)


@pytest.mark.parametrize("changes, expect", [
    ({"speed_rad_s": np.where(np.arange(241) == 17, np.nan, 100.0)}, "NaN or infinite at row 18"),
    ({"crank_angle_deg": np.delete(np.arange(0, 1440.0 + 1e-9, 6.0), range(50, 60)),
      "speed_rad_s": np.full(231, 100.0), "time_s": None}, "gap in the trace"),
    ({"crank_angle_deg": np.where(np.arange(241) == 30, 150.0, np.arange(0, 1440.0 + 1e-9, 6.0))},
     "crank_angle_deg decreases at row 31"),
    ({"crank_angle_deg": np.arange(0, 600.0, 6.0), "speed_rad_s": np.full(100, 100.0), "time_s": None},
     "at least one full 720 deg cycle"),
    ({"speed_rad_s": None}, "missing column(s) speed_rad_s"),
    ({"speed_rad_s": np.full(241, 100.0 * 30 / math.pi)}, "looks like rpm"),
    ({"speed_rad_s": np.full(241, 3000.0), "time_s": None}, "looks like rpm"),
    ({"speed_rad_s": np.full(241, -5.0), "time_s": None}, "must turn forward"),
])
def test_bad_traces_are_rejected_with_the_reason(tmp_path, changes, expect):
    path = _clean_trace(tmp_path, **changes)
    with pytest.raises(InputError) as info:
        read_trace(path)
    assert expect in str(info.value)


def test_bad_trace_on_the_command_line_exits_2(tmp_path):
    path = _clean_trace(tmp_path, speed_rad_s=np.where(np.arange(241) == 17, np.nan, 100.0))
    proc = run_cli(["identify", str(IDLE), str(path)])
    assert proc.returncode == 2
    one_line(proc.stderr, "speed_rad_s is NaN or infinite at row 18")


def test_modulo_720_angle_is_unwrapped(tmp_path):
    angle = np.mod(np.arange(0, 1440.0 + 1e-9, 6.0), 720.0)
    angle[-1] = 720.0  # the last edge closes the second cycle
    trace = read_trace(_clean_trace(tmp_path, crank_angle_deg=angle))
    assert trace.crank_angle_deg[-1] == pytest.approx(1440.0) and trace.cycles == pytest.approx(2.0)


def test_text_in_a_number_column_names_the_line(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("crank_angle_deg,speed_rad_s\n0,100\n6,abc\n")
    proc = run_cli(["identify", str(IDLE), str(path)])
    assert proc.returncode == 2
    one_line(proc.stderr, "line 3, column speed_rad_s: not a number")


def test_mdf4_trace_reads_like_csv(tmp_path, idle_orbit):
    pytest.importorskip("asammdf")
    orbit, colloc = idle_orbit
    cols = synthetic_trace(orbit, cycles=2, noise_rel=1e-3, tooth_error_deg=0.0, seed=4)
    columns = {k: cols[k] for k in ("crank_angle_deg", "speed_rad_s", "time_s")}
    a, b = read_trace(write_trace(tmp_path / "t.csv", columns)), read_trace(write_trace(tmp_path / "t.mf4", columns))
    assert np.allclose(a.speed_rad_s, b.speed_rad_s, rtol=1e-9) and np.allclose(a.time_s, b.time_s, atol=1e-12)
    bad = tmp_path / "bad.mf4"
    bad.write_bytes(b"not an MDF file")
    proc = run_cli(["identify", str(IDLE), str(bad)])
    assert proc.returncode == 2
    one_line(proc.stderr, "not a readable MDF file")


def test_trace_then_identify_from_the_command_line(tmp_path):
    trace, out, plot = tmp_path / "t.csv", tmp_path / "id.json", tmp_path / "id.png"
    proc = run_cli(["trace", str(IDLE), "--set", MISFIRE, "--out", str(trace), "--seed", "5"])
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.reader(trace.open()))
    assert rows[0] == ["crank_angle_deg", "speed_rad_s", "time_s"] and len(rows) == 1 + 4 * 116 + 1
    proc = run_cli(["identify", str(IDLE), str(trace), "--json", str(out), "--plot", str(plot)])
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert set(result) >= {"misfire", "misfire_ci95", "load_torque", "residual_rms", "converged"}
    for (lo, hi), truth in zip(result["misfire_ci95"], (0.3, 0.1, 0.5, 0.2)):
        assert lo <= truth <= hi
    assert result["converged"] and plot.stat().st_size > 10_000


def test_batch_runs_in_parallel_and_resumes(tmp_path):
    traces = tmp_path / "traces"
    traces.mkdir()
    for seed in range(3):
        proc = run_cli(["trace", str(IDLE), "--set", MISFIRE, "--out", str(traces / f"t{seed}.csv"), "--seed", str(seed)])
        assert proc.returncode == 0, proc.stderr
    (traces / "broken.csv").write_text("crank_angle_deg,speed_rad_s\n0,1\n")
    proc = run_cli(["identify", str(IDLE), str(traces), "--jobs", "2", "--no-progress"])
    assert proc.returncode == 2  # one bad trace; the others are fitted
    report = json.loads(proc.stdout)
    assert (report["traces"], report["fitted"], report["bad_input"]) == (4, 4, 1)
    summary = list(csv.DictReader(open(report["summary"])))
    assert [r["trace"] for r in summary] == ["broken.csv", "t0.csv", "t1.csv", "t2.csv"]
    assert summary[0]["status"] == "bad input" and all(r["status"] == "ok" for r in summary[1:])
    first = json.loads((traces / "identified" / "t1.json").read_text())["misfire"]
    (traces / "identified" / "t2.json").unlink()  # as if interrupted before t2 finished
    proc = run_cli(["identify", str(IDLE), str(traces), "--resume", "--no-progress"])
    report = json.loads(proc.stdout)
    assert (report["fitted"], report["kept_from_earlier_run"]) == (2, 2)  # t2 and the broken one again
    assert json.loads((traces / "identified" / "t1.json").read_text())["misfire"] == first
    assert (traces / "identified" / "t2.json").exists()


def test_trace_of_another_operating_point_is_flagged(tmp_path):
    """A trace of the engine at 8 bar fitted with p_eff = 0.5 bar in the config: the fit can only
    balance the mean speed with a negative load torque, and says so."""
    trace = tmp_path / "t.csv"
    rigid = ROOT / "configs" / "four_cylinder_rigid.yaml"
    assert run_cli(["trace", str(rigid), "--out", str(trace), "--seed", "1"]).returncode == 0
    proc = run_cli(["identify", str(rigid), str(trace), "--set", "operating_point.mean_effective_pressure=0.5 bar"])
    assert proc.returncode == 0
    assert json.loads(proc.stdout)["load_torque"] < 0
    assert "load torque is negative" in proc.stderr
