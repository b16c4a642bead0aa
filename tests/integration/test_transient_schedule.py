"""Transients with per-cycle misfire levels, a load step, a parameter ramp and a stall
(docs/usage.md section 4).

Checked against independent numbers: a plain simulation (cycles before the scheduled misfire),
the energy balance of one cycle (kinetic energy change = indicated work - losses, the indicated
work p_eff V_d per firing cylinder, docs/model.md section 2), the periodic steady state at the new
load (collocation), the closed-form lag of a linear first-order system behind a ramp, and the
steady trace from the collocation polynomials.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from enginedyn import build_model, load_config, simulate, steady_state
from enginedyn.cli import main
from enginedyn.io.traces import read_trace
from enginedyn.sensors import synthetic_trace, transient_trace
from enginedyn.solvers.periodic import energy_balance_speed
from enginedyn.solvers.schedule import MisfireSchedule
from tests.cli_helpers import one_line

ROOT = Path(__file__).resolve().parents[2]
IDLE = ROOT / "configs" / "four_cylinder_rigid_idle.yaml"
BENCH = ROOT / "configs" / "single_cylinder_bench_generator.yaml"
CYCLE = 4 * math.pi


@pytest.fixture(scope="module")
def idle():
    return build_model(load_config(IDLE))


@pytest.fixture(scope="module")
def plain_and_misfire(idle):
    """0.3 s from 170 rad/s (cycles 0 to 4), plain and with cylinder 1 misfiring completely in cycle 2;
    tight tolerances and 5e-5 s samples for the energy balance (with the defaults it closes to 5e-6)."""
    tight = {"initial_speed": 170.0, "dt": 5e-5, "rtol": 1e-12, "atol": 1e-10, "progress": False}
    plain = simulate(idle, 0.3, **tight)
    misfire = simulate(idle, 0.3, misfire_schedule={2: [1.0, None, None, None]}, **tight)
    return plain, misfire


def test_cycles_before_the_misfire_are_the_plain_run(plain_and_misfire):
    plain, misfire = plain_and_misfire
    before = plain.states["theta"] < 2 * CYCLE
    assert 2400 < before.sum() < plain.t.size - 1200
    np.testing.assert_allclose(misfire.states["omega"][before], plain.states["omega"][before], rtol=1e-12)
    assert misfire.states["omega"][-1] < plain.states["omega"][-1] - 1.0
    # the output torques follow the schedule: cylinder 1 is motored in cycle 2 (its net work 0,
    # a healthy one's p_eff V_d = 40.2 J; trapezoids in the angle, good to ~1e-3)
    for run, work in ((misfire, 0.0), (plain, 40.21)):
        in_2 = (run.states["theta"] >= 2 * CYCLE) & (run.states["theta"] < 3 * CYCLE)
        integral = np.trapezoid(run.outputs["driving_torque_1"][in_2], run.states["theta"][in_2])
        assert integral == pytest.approx(work, abs=0.1)
    assert misfire.summary()["misfire_schedule"] == [{"cycles": "2", "misfire": [1.0, None, None, None]}]


def _state_at(result, model, angle):
    """(omega, d omega / d theta) at crank angle ``angle`` by cubic Hermite extrapolation in the angle."""
    theta, omega = result.states["theta"], result.states["omega"]
    # the cubic of the sample interval before the one holding the angle, extrapolated: the angle
    # is a dead centre, where the acceleration has a kink that no cubic across it follows
    k = int(np.searchsorted(theta, angle)) - 2
    slope = result.outputs["acceleration"] / omega  # d omega / d theta
    h = theta[k + 1] - theta[k]
    s = (angle - theta[k]) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    w = h00 * omega[k] + h10 * h * slope[k] + h01 * omega[k + 1] + h11 * h * slope[k + 1]
    accel = model.evaluate_rhs([angle, w])[1]
    return w, accel / w


def _losses(result, model, a, b):
    """Work of the load and the dampers over crank angles [a, b]: the integral of
    g = M_R(omega) + (c + N c_d) omega in the angle, trapezoids with the end correction
    h^2/12 (g'_i - g'_i+1) (fourth order), g' from d omega / d theta."""
    d = model.derived()
    c = model.value("load.damping") + model.cylinders * model.value("engine.cylinder_damping")

    def g(w, dw):
        torque = d["load_constant"] + (d["load_linear"] + c) * w + d["load_quadratic"] * w * abs(w)
        return torque, (d["load_linear"] + c + 2 * d["load_quadratic"] * abs(w)) * dw

    theta = result.states["theta"]
    inside = (theta > a) & (theta < b)
    w_a, dw_a = _state_at(result, model, a)
    w_b, dw_b = _state_at(result, model, b)
    omega = np.concatenate([[w_a], result.states["omega"][inside], [w_b]])
    dw = np.concatenate([[dw_a], (result.outputs["acceleration"] / result.states["omega"])[inside], [dw_b]])
    x = np.concatenate([[a], theta[inside], [b]])
    f, df = g(omega, dw)
    h = np.diff(x)
    return float(np.sum(h / 2 * (f[:-1] + f[1:]) + h**2 / 12 * (df[:-1] - df[1:]))), (w_a, w_b)


def _kinetic(model, angle, w):
    return 0.5 * float(model.functions.mass([angle, w], model.p0)) * w * w


@pytest.mark.parametrize("cycle, firing", [(1, 4), (2, 3), (3, 4)])
def test_cycle_energy_balance_shows_the_missing_work(idle, plain_and_misfire, cycle, firing):
    """Over cycle k: kinetic energy change + losses = indicated work = p_eff V_d per firing
    cylinder, to 1e-6 of it; cylinder 1's work is missing in cycle 2 only."""
    _, misfire = plain_and_misfire
    a, b = cycle * CYCLE, (cycle + 1) * CYCLE
    losses, (w_a, w_b) = _losses(misfire, idle, a, b)
    work = _kinetic(idle, b, w_b) - _kinetic(idle, a, w_a) + losses
    per_cylinder = idle.value("operating_point.mean_effective_pressure") * idle.derived()["swept_volume"]
    assert work == pytest.approx(firing * per_cylinder, rel=1e-6)  # measured: -1.7e-8, 5.9e-9, 8.8e-9


def test_load_step_settles_at_the_steady_state_of_the_new_load():
    """A light flywheel and strong damping (Floquet multiplier 0.70 per cycle): 1.9 s after the
    step from 6 to 20 N m the last cycle's mean speed is the new steady state's."""
    model = build_model(load_config(IDLE, {"load.flywheel_inertia": 0.02, "load.damping": 0.3,
                                           "operating_point.mean_effective_pressure": "8 bar"}))
    before = steady_state(model)
    after = steady_state(model, parameters={"load.resisting_torque.constant": 20.0})
    assert after.mean_speed < before.mean_speed - 30
    result = simulate(model, 2.0, initial_speed=before.mean_speed, load_step=(0.10005, 20.0), progress=False)
    assert result.mean_speed == pytest.approx(after.mean_speed, rel=1e-7)
    torque = result.outputs["resisting_torque"]
    np.testing.assert_array_equal(torque[result.t < 0.10005], 6.0)
    np.testing.assert_array_equal(torque[result.t > 0.10005], 20.0)
    assert result.summary()["load_step"] == {"time_s": 0.10005, "torque_n_m": 20.0}


P_EFF = "operating_point.mean_effective_pressure"


def test_slow_ramp_trails_the_energy_balance_by_the_time_constant(capsys):
    """Constant inertia I and linear losses c omega: averaged over a cycle, I omega' = A p_eff(t) -
    beta0 - c omega (A p_eff the mean gas torque of Eq. 19), so under p_eff = p0 + k t the mean
    speed settles on the steady speed of the pressure I/c earlier, omega_ss(p_eff(t - I/c)), a lag
    of A k I/c^2 = 9.2 rad/s behind the steady branch (collocation; linear in p_eff, as Eq. 19);
    the CLI's --ramp gives the same run."""
    overrides = {"inertia": "constant", "load.flywheel_inertia": 0.02, "load.damping": 0.3}
    model = build_model(load_config(IDLE, overrides))
    d = model.derived()
    c = model.value("load.damping") + model.cylinders * model.value("engine.cylinder_damping") + d["load_linear"]
    tau = float(model.functions.mass([0.0, 250.0], model.p0)) / c  # 0.115 s
    start = energy_balance_speed(model, parameters={P_EFF: 6e5})
    result = simulate(model, 1.0, initial_speed=start, ramp=(P_EFF, 6e5, 8e5, 1.0), progress=False)
    theta, t = result.states["theta"], result.t
    starts = np.interp(np.arange(CYCLE, theta[-1], CYCLE), theta, t)  # when each cycle starts
    middle, speed = 0.5 * (starts[1:] + starts[:-1]), CYCLE / np.diff(starts)
    settled = middle > 0.7  # the start's offset decays as exp(-t / tau): below 0.003 of it here
    ends = np.array([6.5e5, 7.8e5])
    branch = np.array([steady_state(model, parameters={P_EFF: p}).mean_speed for p in ends])
    lag = tau * 2e5 * (branch[1] - branch[0]) / (ends[1] - ends[0])
    assert lag == pytest.approx(9.2, abs=0.1)
    lagged = np.interp(6e5 + 2e5 * (middle[settled] - tau), ends, branch)
    np.testing.assert_allclose(speed[settled], lagged, atol=0.01 * lag)  # measured: up to 0.03 rad/s
    assert result.summary()["ramp"] == [{"key": P_EFF, "start": 6e5, "stop": 8e5, "duration_s": 1.0}]
    # the CLI: the same ramp with units, and the ramped entry reaches the outputs
    argv = ["simulate", str(IDLE), *[a for key, v in overrides.items() for a in ("--set", f"{key}={v}")],
            "--duration", "0.2", "--initial-speed", str(start), "--no-progress", "--ramp", f"{P_EFF}=6 bar:8 bar:1 s"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ramp"] == [{"key": P_EFF, "start": 6e5, "stop": 8e5, "duration_s": 1.0}]
    end = np.interp(0.2, t, theta)  # the CLI's last cycle, on the API's run
    assert summary["mean_speed"] == pytest.approx(CYCLE / (0.2 - np.interp(end - CYCLE, theta, t)), rel=1e-6)


def test_ignition_cut_coasts_down_to_a_stall(tmp_path):
    """All levels 1 from cycle 3 on: the bench engine coasts down; the run ends at the first
    sample turning backwards, marked stalled, and its trace ends before it."""
    model = build_model(load_config(BENCH))
    result = simulate(model, 4.0, initial_speed=366.0, misfire_schedule={"3:": [1.0]}, progress=False)
    info = result.summary()
    assert info["stalled"] and info["status"] == "ok" and result.t[-1] < 4.0
    omega = result.states["omega"]
    assert omega[-1] < 0 and np.all(omega[result.t > 0.0][:-1] > 0)
    assert "stalled" in info["message"] and "the history ends there" in info["message"]
    # without combustion the indicated work of a cycle is 0 (compression and expansion cancel):
    # the kinetic energy falls by the losses (to 2e-5 with the default tolerances and samples)
    theta = result.states["theta"]
    assert theta[-1] > 11 * CYCLE
    losses, (w_a, w_b) = _losses(result, model, 10 * CYCLE, 11 * CYCLE)
    drop = _kinetic(model, 10 * CYCLE, w_a) - _kinetic(model, 11 * CYCLE, w_b)
    assert drop == pytest.approx(losses, rel=1e-4)
    trace = transient_trace(result, noise_rel=0.0, tooth_error_deg=0.0)
    assert trace["stalled"] and np.all(trace["speed_rad_s"] > 0)
    assert trace["crank_angle_deg"][-1] <= math.degrees(theta[-1])


def test_transient_trace_of_the_steady_orbit_is_the_steady_trace():
    """Marched from the steady state's own start, the transient trace equals the steady trace
    from the collocation polynomials (CVODES + Hermite vs Gauss quadrature of 1/omega)."""
    model = build_model(load_config(BENCH))
    orbit = steady_state(model)
    x0 = [0.0, orbit.waveforms["speed"][0]]
    history = simulate(model, 3.05 * orbit.period, x0=x0, dt=1e-4, progress=False)
    transient = transient_trace(history, noise_rel=0.0, tooth_error_deg=0.0)
    steady = synthetic_trace(orbit, cycles=3, noise_rel=0.0, tooth_error_deg=0.0)
    common, i, j = np.intersect1d(np.round(transient["crank_angle_deg"], 9), np.round(steady["crank_angle_deg"], 9),
                                  return_indices=True)
    assert common.size == steady["crank_angle_deg"].size - 1  # all but the steady trace's anchor row at 0
    # measured 1.7e-7: the Hermite interpolation of the 1e-4 s samples (5e-5 s: 0.9e-7)
    np.testing.assert_allclose(transient["speed_rad_s"][i], steady["speed_rad_s"][j], rtol=5e-7)


def test_schedule_file_and_cli(tmp_path, capsys):
    schedule = tmp_path / "schedule.csv"
    schedule.write_text("# cylinder 1 misfires in cycle 1, half of it in cycles 3 to 4\ncycle,1\n1,1\n3:4,0.5\n")
    parsed = MisfireSchedule.read(schedule, 1)
    assert parsed.levels(np.arange(6)[:, None], [0.1])[:, 0].tolist() == [0.1, 1.0, 0.1, 0.5, 0.5, 0.1]
    out = tmp_path / "trace.csv"
    code = main(["trace", str(BENCH), "--duration", "0.3", "--initial-speed", "360", "--misfire-schedule", str(schedule),
                 "--load-step", "0.2 s:5 N*m", "--out", str(out), "--seed", "1"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["load_step"] == {"time_s": 0.2, "torque_n_m": 5.0} and not summary["stalled"]
    trace = read_trace(out)
    assert trace.crank_angle_deg[-1] - trace.crank_angle_deg[0] > 720 * 2


@pytest.mark.parametrize("text, words", [
    ("cycle,1\n1,1\n0:2,0.5\n", ["--misfire-schedule", "overlap"]),
    ("cycles,1\n1,1\n", ["--misfire-schedule", "header"]),
    ("cycle,2\n1,1\n", ["--misfire-schedule", "column '2'"]),
    ("cycle,1\n1,1.5\n", ["--misfire-schedule", "outside [0, 1]"]),
    ("cycle,1\nfirst,1\n", ["--misfire-schedule", "line 2", "expected K, A:B or A:"]),
    ("cycle,1\n1,x\n", ["--misfire-schedule", "line 2", "not a number"]),
])
def test_bad_schedule_is_exit_2(tmp_path, capsys, text, words):
    schedule = tmp_path / "s.csv"
    schedule.write_text(text)
    assert main(["simulate", str(BENCH), "--duration", "0.01", "--no-progress", "--misfire-schedule", str(schedule)]) == 2
    one_line(capsys.readouterr().err, *words)


@pytest.mark.parametrize("argv, words", [
    (["simulate", str(BENCH), "--duration", "0.01", "--load-step", "0.5"], ["--load-step", "TIME:TORQUE"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--load-step", "0.5:8"], ["--load-step", "inside the run"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--load-step", "soon:8"], ["--load-step", "'soon:8'"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--misfire-schedule", "missing.csv"], ["--misfire-schedule", "missing.csv"]),
    (["trace", str(BENCH), "--out", "t.csv", "--load-step", "0.1:8"], ["--duration"]),
    (["trace", str(BENCH), "--out", "t.csv", "--ramp", f"{P_EFF}=5e5:6e5:1"], ["--ramp", "--duration"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--ramp", f"{P_EFF}=5e5:6e5"], ["--ramp", "KEY=START:STOP:DURATION"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--ramp", "engine.pistons=1:2:1"], ["--ramp engine.pistons", "not a numeric"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--ramp", f"{P_EFF}=5 barr:6e5:1"], ["--ramp '5 barr'"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--ramp", f"{P_EFF}=5e5:6e5:0"], ["--ramp", "duration must be positive"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--ramp", f"{P_EFF}=5e5:6e5:1", "--ramp", f"{P_EFF}=5e5:7e5:1"],
     ["--ramp", "more than one ramp"]),
    (["simulate", str(BENCH), "--duration", "0.01", "--load-step", "0.005:5", "--ramp", "load.resisting_torque.constant=4:5:1"],
     ["--ramp load.resisting_torque.constant", "load step"]),
    (["trace", str(BENCH), "--out", "t.csv", "--duration", "0.1", "--cycles", "3"], ["--cycles"]),
])
def test_bad_transient_flags_are_exit_2(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    one_line(capsys.readouterr().err, *words)


def test_flexible_schedule_switches_at_the_throws_own_firing():
    """Flexible idle engine, cylinder 3 (firing at 180 deg) misfiring in cycle 1: the run is the
    plain one until throw 3 reaches 720 + 180 deg; over its firing window of cycle 1 its gas
    torque does no net work, over that of cycle 2 a healthy p_eff V_d."""
    model = build_model(load_config(ROOT / "configs" / "four_cylinder_flexible_idle.yaml"))
    plain = simulate(model, 0.3, initial_speed=170.0, progress=False)
    run = simulate(model, 0.3, initial_speed=170.0, misfire_schedule={1: [None, None, 1.0, None]}, progress=False)
    phi = math.pi
    before = run.states["theta_3"] < CYCLE + phi
    np.testing.assert_allclose(run.states["omega_L"][before], plain.states["omega_L"][before], rtol=1e-12)
    assert run.states["omega_L"][-1] < plain.states["omega_L"][-1] - 0.5
    per_cylinder = model.value("operating_point.mean_effective_pressure") * model.derived()["swept_volume"]
    for cycle, work in ((1, 0.0), (2, per_cylinder)):
        window = (run.states["theta_3"] >= cycle * CYCLE + phi) & (run.states["theta_3"] < (cycle + 1) * CYCLE + phi)
        assert run.states["theta_3"][-1] > (cycle + 1) * CYCLE + phi
        integral = np.trapezoid(run.outputs["driving_torque_3"][window], run.states["theta_3"][window])
        assert integral == pytest.approx(work, abs=0.01 * per_cylinder)


def test_raw_recording_of_a_stall_ends_there(tmp_path, capsys):
    schedule = tmp_path / "cut.csv"
    schedule.write_text("cycle,1\n0:,1\n")
    out = tmp_path / "edges.csv"
    assert main(["trace", str(BENCH), "--raw", "edges", "--duration", "1", "--initial-speed", "150",
                 "--misfire-schedule", str(schedule), "--out", str(out)]) == 0
    one_line(capsys.readouterr().err, "warning", "stalled", "the recording ends at")
    assert out.stat().st_size > 0
