"""The motions of multiple scales with (26) at one p_eff (paper Fig. 5) and the linearized model in time.

Fig. 4 config at 1.4 bar: (26) has five constant solutions, 458.70 (stable), 574.41, 912.94
(stable), 1133.43 and 1392.17 rad/s (stable); the linearized model with the speed equation (26)
settles at 471.98, 915.22 and 1405.98 rad/s.
"""

import dataclasses
import math

import numpy as np
import pytest

import enginedyn
from enginedyn.analysis.linear_transient import (eq14_initial_state, eq14_rhs, initial_state, simulate_eq14,
                                                 simulate_linearized, steady_response)
from enginedyn.analysis.multiple_scales import constant_solutions_at, slow_flow, zero_order_solution
from enginedyn.models import build_model
from enginedyn.models.linearized import linearize
from enginedyn.physics import kinematics
from enginedyn.results import SimulationResult
from tests.configs import raw_config

P_EFF = 1.4e5


@pytest.fixture(scope="module")
def model():
    return linearize(enginedyn.load_config(raw_config("fig4_two_dof_eps005.yaml")))


@pytest.fixture(scope="module")
def solutions(model):
    return constant_solutions_at(model, P_EFF, np.arange(-14.0, 20.0001, 0.1))


def test_five_constant_solutions_at_one_p_eff(model, solutions):
    speeds = [q.mean_speed for q in solutions]
    np.testing.assert_allclose(speeds, [458.70, 574.41, 912.94, 1133.43, 1392.17], atol=0.01)
    assert [q.stable for q in solutions] == [True, False, True, False, True]  # Sommerfeld: unstable between
    for q in solutions:
        assert q.p_eff == pytest.approx(P_EFF, rel=1e-10)
        # a fixed point of the slow flow (21)-(22) whose vibration power meets (26)
        np.testing.assert_allclose(slow_flow(model, q.mean_speed, P_EFF).rates(q.a, q.gamma), 0.0, atol=1e-9)
        assert model.p_eff_with_vibration(q.mean_speed, q.a**2) == pytest.approx(P_EFF, rel=1e-9)


def test_zero_order_solution_twist_and_its_derivative(model, solutions):
    q = solutions[2]
    w, r = q.mean_speed, model.ratio
    t = np.linspace(0.0, 4 * math.pi / w, 2001)
    x, dx = zero_order_solution(model, q, t)
    forced = model.inertia_response(w)
    expected = (model.static_twist(w) + (1 + r) * q.a * np.cos(w * t - q.gamma)
                + ((forced[0] - forced[1]) * np.exp(2j * w * t)).imag)
    np.testing.assert_allclose(x[0] - x[1], expected, atol=1e-14)
    np.testing.assert_allclose(np.gradient(x, t, axis=1)[:, 1:-1], dx[:, 1:-1], rtol=0, atol=1e-4 * np.abs(dx).max())


def _first_cycle_deviation(model, point) -> float:
    """RMS of the first cycle's twist minus the periodic twist (fixed speed), over the latter's std."""
    history = simulate_linearized(model, P_EFF, 0.2, initial_state(model, point), fixed_speed=True)
    angle, twist = history.states["theta0"], history.outputs["twist"]
    grid = np.linspace(0.0, 4 * math.pi, 400, endpoint=False)
    last = np.interp(grid + 4 * math.pi * (np.floor(angle[-1] / (4 * math.pi)) - 1), angle, twist)
    return float(np.sqrt(np.mean((np.interp(grid, angle, twist) - last) ** 2)) / np.std(last))


@pytest.mark.parametrize("k", [2, 4])
def test_multiple_scales_initial_conditions_start_on_the_periodic_motion(model, solutions, k):
    # motions 912.94 and 1392.17 rad/s, where the order-1 twist dominates: from the zero-order
    # solution the first cycle is within 15 % (O(eps) and the gas orders it leaves out), a phase
    # 45 deg off starts a transient three times as large
    point = solutions[k]
    assert _first_cycle_deviation(model, point) < 0.15
    assert _first_cycle_deviation(model, dataclasses.replace(point, gamma=point.gamma + math.pi / 4)) > 0.4


def test_speed_equation_settles_where_steady_response_balances(model, solutions):
    q = solutions[2]
    steady = steady_response(model, P_EFF, q)
    assert steady.mean_speed == pytest.approx(915.22, abs=0.01)
    # order-1 twist: the slow flow's at that speed, to first order in eps (2 %)
    a, _ = slow_flow(model, steady.mean_speed, P_EFF).constant_solution()
    assert steady.order_amplitude("twist", 1) == pytest.approx((1 + model.ratio) * a, rel=0.02)
    # the free speed equation holds the balanced speed, and moves towards it from the (26) speed
    start = initial_state(model, q)
    start[1] = steady.mean_speed
    held = simulate_linearized(model, P_EFF, 0.3, start)
    assert held.mean_speed == pytest.approx(steady.mean_speed, abs=0.02)
    moving = simulate_linearized(model, P_EFF, 0.3, initial_state(model, q))
    assert q.mean_speed + 0.1 < moving.mean_speed < steady.mean_speed


def test_steady_response_failure_policy(model, solutions):
    q = solutions[2]
    with pytest.raises(enginedyn.ConvergenceError, match="did not converge") as info:
        steady_response(model, P_EFF, q, max_iterations=0)
    assert isinstance(info.value.result, SimulationResult)
    with pytest.warns(enginedyn.ConvergenceWarning, match="did not converge"):
        assert isinstance(steady_response(model, P_EFF, q, max_iterations=0, on_failure="warn"), SimulationResult)
    with pytest.raises(ValueError, match="on_failure"):
        steady_response(model, P_EFF, q, on_failure="quiet")


def test_history_order_amplitude_and_cycle_mean():
    # y = 0.2 + 0.03 cos(a - 0.4) + 0.01 sin(2 a), a(t) = 100 t + 0.1 sin(300 t), 3.2 cycles
    t = np.linspace(0.0, 3.2 * 4 * math.pi / 100, 20001)
    a = 100 * t + 0.1 * np.sin(300 * t)
    y = 0.2 + 0.03 * np.cos(a - 0.4) + 0.01 * np.sin(2 * a)
    history = SimulationResult(t=t, states={"theta0": a}, outputs={"y": y}, reference="theta0")
    assert history.order_amplitude("y", 1, cycles=3) == pytest.approx(0.03, rel=1e-5)
    assert history.order_amplitude("y", 2, cycles=3) == pytest.approx(0.01, rel=1e-5)
    assert history.cycle_mean("y", cycles=3) == pytest.approx(0.2, rel=1e-7)
    with pytest.raises(ValueError, match="less than 4 engine cycles"):
        history.order_amplitude("y", 1, cycles=4)


# --- Eq. (14) as printed ------------------------------------------------------------------------

def _long_rod_config():
    """The Fig. 4 system with a massless rod 10^4 cranks long: I_E = I0 - E cos 2 alpha to O(1e-4),
    and absolute dampers, so that Eq. (14)'s terms and the ones it drops are all exercised (an
    idealisation beyond the config's 100 m limit on lengths, lifted for it)."""
    from unittest import mock

    from enginedyn import config as config_module

    raw = raw_config("fig4_two_dof_eps005.yaml")
    raw["engine"].update(rod_length="400 m", rod_mass=0.0, rod_inertia_cg=0.0, rod_cg_from_crankpin=0.0,
                         piston_mass=0.9, cylinder_damping=0.01)
    raw["load"]["damping"] = 0.02
    raw["operating_point"]["mean_effective_pressure"] = "1.4 bar"  # = P_EFF
    with mock.patch.dict(config_module.MAX_MAGNITUDE, {"m": 1e3}):
        return enginedyn.load_config(raw)


def _nonlinear_residual(model, p, engine, state, accel):
    """Residual ``M(q) q'' - F(q, q')`` of Eqs. (4), (5) from the model's accelerations, with the
    throw's mass ``I_E(theta)`` of the kinematics; ``state = (theta, psi, omega, omega_L)``."""
    a = model.evaluate_rhs(state, p)[2:]
    mass = np.array([kinematics.sampled_inertia(engine, state[:1])[0], model.derived(p)["load_inertia"]])
    return mass * (np.asarray(accel) - a)


def test_eq14_is_the_first_order_expansion_of_the_nonlinear_equations():
    # Eq. (14)'s residual (J1 - E cos 2 theta0) x'' - f(x, x') against the central-difference
    # expansion of Eqs. (4), (5) about theta = psi = Omega t, at 8 angles and 5 unit directions:
    # they agree once the terms Eq. (14) drops are added (gas stiffness M_D' x1, c_d x1',
    # (c_L + M_R') x2'), to 1e-3 of the size of each parametric term (the rod's 1e-4 remains)
    config = _long_rod_config()
    model, linear = build_model(config), linearize(config)
    p, engine, omega = model.parameters(), model.section("engine"), 950.0
    rhs, e = eq14_rhs(linear), linear.epsilon * linear.I0
    mass14 = lambda th: np.array([linear.J1 - e * math.cos(2 * th), linear.J2])  # noqa: E731
    h = 1e-5
    for theta0 in np.linspace(0.0, 2 * math.pi, 8, endpoint=False):
        rigid = np.array([theta0, theta0, omega, omega])
        r_nl0 = _nonlinear_residual(model, p, engine, rigid, [0.0, 0.0])
        r14_0 = -mass14(theta0) * np.asarray(rhs([theta0, 0, 0, 0, 0], [P_EFF, omega])).ravel()[3:]
        np.testing.assert_allclose(r_nl0, r14_0, rtol=0, atol=1e-3 * e * omega**2)  # the f0 terms
        outputs = lambda x: model.evaluate_outputs(x, p)  # noqa: E731
        for k, scale in enumerate([e * omega**2, e * omega**2, e * omega, e * omega, e]):
            d = np.zeros(5)  # (x1, x2, x1', x2', x1'') along one direction
            d[k] = 1.0
            x_plus, x_minus = rigid + h * np.array([d[0], d[1], d[2], d[3]]), rigid - h * np.array([d[0], d[1], d[2], d[3]])
            r_nl = (_nonlinear_residual(model, p, engine, x_plus, [h * d[4], 0.0])
                    - _nonlinear_residual(model, p, engine, x_minus, [-h * d[4], 0.0])) / (2 * h)
            dropped = np.array([
                -(outputs(x_plus)["driving_torque"] - outputs(x_minus)["driving_torque"]) / (2 * h)
                + linear.c_d * d[2],
                (outputs(x_plus)["resisting_torque"] - outputs(x_minus)["resisting_torque"]) / (2 * h)
                + linear.c_L * d[3]])
            f = np.asarray(rhs([theta0, *d[:4]], [P_EFF, omega])).ravel()[3:]
            r14 = mass14(theta0) * (np.array([d[4], 0.0]) - (f - np.asarray(rhs([theta0, 0, 0, 0, 0], [P_EFF, omega])).ravel()[3:]))
            np.testing.assert_allclose(r_nl - dropped, r14, rtol=0, atol=1e-3 * scale, err_msg=f"{theta0=}, {k=}")


def test_eq14_odd_inertia_orders_are_the_papers_lambda_term(model):
    # the paper's -omega^2 lambda (3 sin 3 theta0 - sin theta0)/2 of f_11: I_E's cos alpha and
    # cos 3 alpha coefficients are +-eps lambda I0 to first order in lambda = r/l = 0.31 (5 %) ...
    scale = model.epsilon * model.I0 * model.cylinder.r / model.cylinder.l
    assert model.I1 == pytest.approx(scale, rel=0.05)
    assert model.I3 == pytest.approx(-scale, rel=0.05)
    # ... and Eq. (14)'s torque on the rigid rotation has the orders 1 and 3 of the exact inertia
    # torque -1/2 I_E'(theta0) Omega^2 of Eqs. (4), (5) (its sin 3 theta0 part: 196 N m at 950 rad/s)
    config = enginedyn.load_config(raw_config("fig4_two_dof_eps005.yaml"))
    nonlinear, p, omega = build_model(config), None, 950.0
    angles = np.linspace(0.0, 4 * math.pi, 256, endpoint=False)
    rhs = eq14_rhs(model)
    e = model.epsilon * model.I0
    f14, f_nl = [], []
    for th in angles:
        state = np.array([th, th, omega, omega])
        mass = kinematics.sampled_inertia(nonlinear.section("engine"), [th])[0]
        f_nl.append(mass * nonlinear.evaluate_rhs(state, p)[2])
        f14.append((model.J1 - e * math.cos(2 * th)) * float(rhs([th, 0, 0, 0, 0], [1e5, omega])[3]))
    order = lambda f, n: abs(2 * np.mean(np.asarray(f) * np.exp(-1j * n * angles)))  # noqa: E731
    assert order(f_nl, 3) > 20.0
    for n in (1, 3):
        assert order(np.subtract(f14, f_nl), n) < 1e-9 * order(f_nl, 3), n


def test_eq14_at_the_speed_of_26(model, solutions):
    # Eq. (14) at the speed of (26) near omega ~ 1: a steady response whose mean speed stays at
    # (26)'s and whose order-1 twist is the slow flow's to O(eps) (5 %); below omega ~ 1/2 it grows
    q = solutions[2]
    run = simulate_eq14(model, P_EFF, q.mean_speed, 0.3, eq14_initial_state(model, q))
    assert run.mean_speed == pytest.approx(q.mean_speed, abs=0.5)
    assert run.order_amplitude("twist", 1) == pytest.approx(q.twist_amplitude, rel=0.05)
    low = [simulate_eq14(model, P_EFF, solutions[0].mean_speed, t, eq14_initial_state(model, solutions[0]))
           for t in (0.1, 0.3)]
    assert low[1].order_amplitude("twist", 2) > 3 * low[0].order_amplitude("twist", 2)
    with pytest.raises(enginedyn.InputError, match="omega must be > 0"):
        simulate_eq14(model, P_EFF, 0.0, 0.1, eq14_initial_state(model, q))
    with pytest.raises(enginedyn.InputError, match="x0 must be 5 finite values"):
        simulate_eq14(model, P_EFF, q.mean_speed, 0.1, np.zeros(4))
