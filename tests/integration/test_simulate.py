"""Transient simulation: conservation laws of the free slider-crank, cycle mean speed."""

import math
import warnings

import numpy as np
import pytest

import enginedyn
from enginedyn import build_model, load_config, simulate
from enginedyn.solvers.simulate import last_cycle_mean_speed
from tests.configs import raw_config


def _free_single_cylinder():
    """One undamped, unloaded throw whose gas torque is negligible (bore 1 micron)."""
    raw = raw_config("four_cylinder_rigid.yaml")
    raw["engine"].update(firing_order=[1], bore=1e-6, valvetrain_inertia=0.0, cylinder_damping=0.0)
    raw["load"] = {"flywheel_inertia": 0.0, "damping": 0.0}
    raw["operating_point"] = {"mean_effective_pressure": 0.0}
    return build_model(load_config(raw))


def test_free_slider_crank_conserves_kinetic_energy_and_revolution_time():
    model = _free_single_cylinder()
    w0, a0 = 150.0, 0.4
    result = simulate(model, 0.35, initial_speed=w0, initial_angle=a0, dt=1e-4, progress=False)
    inertia = result.outputs["inertia"]
    energy = 0.5 * inertia * result.states["omega"] ** 2
    e0 = energy[0]
    assert np.max(np.abs(energy / e0 - 1)) < 2e-7
    assert np.ptp(result.states["omega"]) > 0.1 * w0  # the speed really fluctuates
    # revolution time = integral of sqrt(I_E / 2E) over the angle; mean speed over 720 deg
    x, w = np.polynomial.legendre.leggauss(64)
    period = 0.0
    for k in range(8):  # 720 deg in quarter turns; I_E is smooth
        theta = k * math.pi / 2 + (x + 1) * math.pi / 4
        i_e = model.evaluate_outputs(np.vstack([theta, np.ones_like(theta)]))["inertia"]
        period += np.sum(w * np.sqrt(i_e / (2 * e0))) * math.pi / 4
    assert result.mean_speed == pytest.approx(4 * math.pi / period, rel=3e-8)


def test_mean_speed_of_last_cycle_from_hermite_interpolation():
    omega, amp = 300.0, 0.05
    t = np.arange(0, 0.2, 3e-4)
    angle = omega * t + amp * np.sin(2 * omega * t)
    speed = omega + 2 * omega * amp * np.cos(2 * omega * t)
    t_end = t[-1]
    # exact start of the last 4 pi: solve omega s + amp sin(2 omega s) = angle_end - 4 pi
    target = angle[-1] - 4 * math.pi
    s = target / omega
    for _ in range(50):
        s -= (omega * s + amp * np.sin(2 * omega * s) - target) / (omega + 2 * omega * amp * np.cos(2 * omega * s))
    exact = 4 * math.pi / (t_end - s)
    assert last_cycle_mean_speed(t, angle, speed) == pytest.approx(exact, rel=2e-8)
    assert last_cycle_mean_speed(t[:20], angle[:20], speed[:20]) is None


def test_loaded_engine_accelerates_towards_energy_balance_speed():
    config = load_config(raw_config("four_cylinder_rigid.yaml"))
    model = build_model(config)
    d = model.derived()
    mean_drive = 4 * 8e5 * d["swept_volume"] / (4 * math.pi)
    damping = 0.02 + 4 * 0.005 + d["load_linear"]
    # energy balance (Eq. 19 analogue): mean drive = beta0 + (c + N c_d + gamma0) w + delta0 w^2
    a, b, c = d["load_quadratic"], damping, d["load_constant"] - mean_drive
    w_balance = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    start = 0.98 * w_balance
    result = simulate(model, 1.0, initial_speed=start, progress=False)
    assert start < result.mean_speed < w_balance
    assert not result.summary()["stalled"]


def test_stall_is_reported_when_the_load_wins():
    raw = raw_config("four_cylinder_rigid.yaml")
    raw["operating_point"]["mean_effective_pressure"] = 0.2e5
    raw["load"]["vehicle"]["grade"] = 0.3
    result = simulate(load_config(raw), 2.0, initial_speed=50.0, progress=False)
    assert result.summary()["stalled"]
    assert result.t[-1] < 2.0


def test_parameters_replace_entries_without_a_rebuild():
    config = load_config(raw_config("four_cylinder_rigid.yaml"))
    key = "operating_point.mean_effective_pressure"
    changed = simulate(build_model(config), 0.1, initial_speed=300.0, parameters={key: 6e5}, progress=False)
    rebuilt = simulate(config.with_overrides({key: 6e5}), 0.1, initial_speed=300.0, progress=False)
    for name in ("omega", "theta"):
        np.testing.assert_array_equal(changed.states[name], rebuilt.states[name])
    np.testing.assert_array_equal(changed.outputs["driving_torque"], rebuilt.outputs["driving_torque"])
    assert changed.summary() == rebuilt.summary()
    with pytest.raises(enginedyn.ModelError, match="engine.bor"):
        simulate(config, 0.1, parameters={"engine.bor": 0.08}, progress=False)


def test_failure_policy():
    """CVODES fails at once on a NaN damping (the config would reject it; ``parameters`` do not)."""
    model = build_model(load_config(raw_config("four_cylinder_rigid.yaml")))
    bad = {"load.damping": float("nan")}
    with pytest.raises(enginedyn.ConvergenceError, match="CVODES failed") as info:
        simulate(model, 0.1, initial_speed=300.0, parameters=bad, progress=False)
    assert info.value.result.summary()["status"] == "failed"
    with pytest.warns(enginedyn.ConvergenceWarning, match="CVODES failed"):
        result = simulate(model, 0.1, initial_speed=300.0, parameters=bad, progress=False, on_failure="warn")
    assert result.summary()["status"] == "failed" and result.t.size == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = simulate(model, 0.1, initial_speed=300.0, parameters=bad, progress=False, on_failure="ignore")
    assert result.summary()["status"] == "failed"
    with pytest.raises(ValueError, match="on_failure"):
        simulate(model, 0.1, on_failure="skip")
