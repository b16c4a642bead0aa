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
from enginedyn.analysis.linear_transient import initial_state, simulate_linearized, steady_response
from enginedyn.analysis.multiple_scales import constant_solutions_at, slow_flow, zero_order_solution
from enginedyn.models.linearized import linearize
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
