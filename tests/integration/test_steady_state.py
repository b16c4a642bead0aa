"""Periodic steady state (docs/steady_state.md) checked against independent computations.

The collocation solver works in the load angle with IPOPT; every check here recomputes a number
another way: time marching with CVODES, a single-shooting Newton in the time domain (written
here, on ``model.rhs`` only), the monodromy matrix of the time-domain flow, the energy balance
of one cycle, mesh refinement, closed forms of docs/model.md sections 2 and 4, and the command line.
"""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.interpolate import CubicHermiteSpline

from enginedyn import (
    ConvergenceError,
    NoSteadyState,
    build_model,
    energy_balance_speed,
    load_config,
    simulate,
    steady_state,
)
from enginedyn.solvers.periodic import steady_solver
from tests.configs import raw_config

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = {
    "rigid": ROOT / "configs" / "four_cylinder_rigid.yaml",
    "flexible": ROOT / "configs" / "four_cylinder_flexible.yaml",
    "2dof": ROOT / "configs" / "single_cylinder_2dof.yaml",
    "bench": ROOT / "configs" / "single_cylinder_bench_generator.yaml",
}
CYCLE = 4 * math.pi
P_EFF = "operating_point.mean_effective_pressure"


# ---------------------------------------------------------------------------------------------
# shared models and orbits (the solver itself is cached per structure and mesh)


@lru_cache(maxsize=None)
def _model(name: str):
    return build_model(load_config(CONFIGS[name]))


@lru_cache(maxsize=None)
def _orbit(name: str):
    """Steady state of a bundled config with the solver's defaults."""
    return steady_state(_model(name))


def _get(model, key: str) -> float:
    return float(model.p0[model.parameter_index(key)])


def _orbit_start(model, orbit) -> np.ndarray:
    """Full state x = [angles; speeds] at load angle 0 from ``orbit_y[0]``."""
    y0 = np.asarray(orbit.orbit_y[0], dtype=float)
    assert orbit.orbit_s[0] == 0.0
    if model.kind == "rigid":
        return np.array([0.0, y0[0]])
    n = model.cylinders
    return np.concatenate([y0[:n], [0.0], y0[n:]])


# ---------------------------------------------------------------------------------------------
# independent single shooting in the time domain


def _cycle_map(model, tol: float = 1e-12, method: str = "adams"):
    """(u0, T) -> (u(1), d u(1)/d[u0, T]): the flow over one period in deviation variables.

    CVODES, Adams (fast, for the Newton iteration) or BDF (more accurate sensitivities).

    Time is scaled, ``t = T tau``, and the state is written as deviations from uniform rotation
    at 4 pi / T: ``angles = 4 pi tau + u_q``, ``speeds = 4 pi / T + u_v``. The periodicity
    conditions "angles + 4 pi, speeds unchanged after T" become ``u(1) = u(0)``, and CVODES
    controls the error of the small deviations, not of the 4 pi turn and the 700 rad/s (the
    slowest multiplier is 0.9992, so the shooting system amplifies integration errors by ~1200).
    The variational equations are integrated alongside the state, so the monodromy matrix is
    error-controlled as well. Only ``model.rhs`` and ``model.p0`` are used.
    """
    nq, nx = model.nq, model.nx
    tau, period = ca.SX.sym("tau"), ca.SX.sym("T")
    u = ca.SX.sym("u", nx)
    x = ca.vertcat(u[:nq] + CYCLE * tau, u[nq:] + CYCLE / period)
    accel = model.rhs(x, ca.DM(model.p0))[nq:]
    g = ca.vertcat(period * u[nq:], period * accel)
    sens = ca.SX.sym("S", nx, nx + 1)
    d_sens = ca.mtimes(ca.jacobian(g, u), sens) + ca.horzcat(ca.SX(nx, nx), ca.jacobian(g, period))
    dae = {"t": tau, "x": ca.vertcat(u, ca.vec(sens)), "p": period, "ode": ca.vertcat(g, ca.vec(d_sens))}
    opts = {"reltol": tol, "abstol": tol, "max_num_steps": 10**6}
    if method == "adams":
        opts.update(linear_multistep_method="adams", nonlinear_solver_iteration="functional")
    flow = ca.integrator("cycle_map", "cvodes", dae, 0.0, 1.0, opts)
    seed = np.hstack([np.eye(nx), np.zeros((nx, 1))]).ravel(order="F")

    def evaluate(u0, T):
        end = np.asarray(flow(x0=np.concatenate([u0, seed]), p=T)["xf"]).ravel()
        return end[:nx], end[nx:].reshape((nx, nx + 1), order="F")

    return evaluate


def static_twists(model, omega: float) -> np.ndarray:
    """theta_j - psi of the uniformly rotating, loaded shaft (each spring carries the torque
    of the throws on its free side), from docs/model.md section 5."""
    n = model.cylinders
    p_eff = _get(model, P_EFF)
    v_d = model.derived()["swept_volume"]
    c_d = _get(model, "engine.cylinder_damping")
    torque = np.array([p_eff * (1 - _get(model, f"operating_point.misfire.{j + 1}")) * v_d / CYCLE - c_d * omega
                       for j in range(n)])
    carried = np.cumsum(torque)  # through the section right of throw j
    z = np.empty(n)
    z[-1] = carried[-1] / _get(model, "crankshaft.output_stiffness")
    for j in range(n - 2, -1, -1):
        z[j] = z[j + 1] + carried[j] / _get(model, "crankshaft.throw_stiffness")
    return z


@lru_cache(maxsize=None)
def _shooting(name: str):
    """Newton on (u(0) without the load angle, T) from uniform rotation at the Eq.-19 speed.

    Phase fixed by psi(0) = 0 (theta(0) = 0 for the rigid model). Returns a dict with the mean
    speed 4 pi / T, the initial state, the monodromy matrix and the Newton history.
    """
    model = _model(name)
    nq, nx = model.nq, model.nx
    phi = _cycle_map(model)
    omega = energy_balance_speed(model)
    period = CYCLE / omega
    u = np.zeros(nx)
    if model.kind == "flexible":
        u[:model.cylinders] = static_twists(model, omega)
    free = [i for i in range(nx) if i != nq - 1]
    history, converged = [], False
    for _ in range(12):
        u_end, jac = phi(u, period)
        residual = u_end - u
        a = np.column_stack([(jac[:, :nx] - np.eye(nx))[:, free], jac[:, nx]])
        step = np.linalg.solve(a, -residual)
        u[free] += step[:-1]
        period += step[-1]
        history.append((float(np.max(np.abs(residual))), float(np.max(np.abs(step[:-1]))), float(step[-1] / period)))
        if np.max(np.abs(step[:-1])) < 1e-7 and abs(step[-1]) < 1e-10 * period:
            converged = True
            break
    # the monodromy matrix at the solution, by BDF: with Adams the eigenvalue pair (1, 0.9992)
    # of the rigid engine is only good to ~2e-6
    u_end, jac = _cycle_map(model, method="bdf")(u, period)
    x0 = np.concatenate([u[:nq], u[nq:] + CYCLE / period])
    return {"mean_speed": CYCLE / period, "period": period, "x0": x0, "monodromy": jac[:, :nx],
            "history": history, "converged": converged, "residual": float(np.max(np.abs(u_end - u)))}


# ---------------------------------------------------------------------------------------------
# 1. agreement with time marching and with time-domain shooting


@pytest.mark.parametrize("name", ["rigid", "2dof"])
def test_time_march_from_the_orbit_returns_after_one_period(name):
    model, orbit = _model(name), _orbit(name)
    x0 = _orbit_start(model, orbit)
    n = 400
    result = simulate(model, orbit.period, x0=x0, dt=orbit.period / n, rtol=1e-12, atol=1e-12, progress=False)
    assert result.t.size == n + 1
    assert result.t[-1] == pytest.approx(orbit.period, rel=1e-14)
    end = np.array([result.states[k][-1] for k in model.state_names])
    change = end - x0
    change[:model.nq] -= CYCLE
    assert np.max(np.abs(change[:model.nq])) < 1e-7  # rad
    assert np.max(np.abs(change[model.nq:] / x0[model.nq:])) < 1e-6

    # the waveform's time column: t(4 pi) is the period, and d t = d psi / omega_L
    wf = orbit.waveforms
    assert wf["time_s"][-1] == pytest.approx(orbit.period, rel=1e-13)
    assert np.all(np.diff(wf["time_s"]) > 0)
    # the speed history of the march equals the orbit's waveform at the same times
    # (cubic Hermite in time, with the model's acceleration as the slope)
    accel = wf["acceleration"] if model.kind == "rigid" else wf["acceleration_load"]
    speed = CubicHermiteSpline(wf["time_s"], wf["speed"], accel)(result.t)
    assert np.max(np.abs(result.outputs["speed"] / speed - 1)) < 1e-6
    if model.kind == "flexible":
        # the throw oscillates at the shaft's natural frequency (~10 periods per cycle, 6.5
        # intervals per period on the default mesh): measured 4.2e-6, 1.3e-7 at 128 intervals
        throw = CubicHermiteSpline(wf["time_s"], wf["speed_1"], wf["acceleration_1"])(result.t)
        assert np.max(np.abs(result.outputs["speed_1"] / throw - 1)) < 1e-5
    # it is a real fluctuation that is being matched
    assert np.ptp(result.outputs["speed"]) > 1e-4 * orbit.mean_speed


@pytest.mark.parametrize("name", ["rigid", "flexible", "2dof"])
def test_mean_speed_agrees_with_time_domain_shooting(name):
    shot, orbit = _shooting(name), _orbit(name)
    assert shot["converged"], shot["history"]
    assert shot["history"][-1][0] < 1e-8  # residual of the cycle map at the last Newton step
    assert shot["residual"] < 1e-7  # ... and by BDF at the solution
    assert shot["mean_speed"] == pytest.approx(orbit.mean_speed, rel=1e-7)
    assert shot["period"] == pytest.approx(orbit.period, rel=1e-7)
    # the load speed at psi = 0
    assert shot["x0"][-1] == pytest.approx(orbit.orbit_y[0, -1], rel=1e-7)
    # the Newton iteration really moved: it started from uniform rotation at the Eq.-19 speed
    assert abs(energy_balance_speed(_model(name)) / orbit.mean_speed - 1) > 1e-9


# ---------------------------------------------------------------------------------------------
# 2. Floquet multipliers from the time-domain monodromy matrix


@pytest.mark.parametrize("name", ["rigid", "flexible", "2dof"])
def test_floquet_multipliers_match_time_domain_monodromy(name):
    shot, orbit = _shooting(name), _orbit(name)
    eig = np.linalg.eigvals(shot["monodromy"])
    trivial = int(np.argmin(np.abs(eig - 1)))
    assert abs(eig[trivial] - 1) < 1e-6
    rest = np.delete(eig, trivial)
    rest = rest[np.argsort(-np.abs(rest))]
    mult = np.asarray(orbit.floquet_multipliers)
    assert mult.size == rest.size == _model(name).nx - 1
    assert np.all(np.diff(np.abs(mult)) <= 1e-12), "largest modulus first"
    top = min(3, mult.size)
    np.testing.assert_allclose(np.abs(mult[:top]), np.abs(rest[:top]), rtol=1e-5)
    for m in mult[:top]:  # the complex values too (conjugate pairs in either order)
        assert np.min(np.abs(rest - m)) < 1e-5
    assert orbit.stable == bool(np.all(np.abs(rest) < 1))


# ---------------------------------------------------------------------------------------------
# 3. energy balance of one cycle


def _power_terms(model, orbit) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Input power sum_j M_D,j omega_j and the loss powers, on the waveform samples."""
    wf = orbit.waveforms
    n = model.cylinders
    c_d = _get(model, "engine.cylinder_damping")
    c = _get(model, "load.damping")
    if model.kind == "rigid":
        w = wf["speed"]
        return wf["driving_torque"] * w, {"load": wf["resisting_torque"] * w, "c + N c_d": (c + n * c_d) * w**2}
    d = model.derived()
    throws = [wf[f"speed_{j + 1}"] for j in range(n)]
    w_l = wf["speed_load"]
    losses = {
        "load": wf["resisting_torque"] * w_l,
        "c_L": c * w_l**2,
        "c_d": c_d * sum(w**2 for w in throws),
        "c0": d["output_damping"] * (throws[-1] - w_l) ** 2,
    }
    if n > 1:
        losses["c1"] = d["throw_damping"] * sum((throws[j] - throws[j + 1]) ** 2 for j in range(n - 1))
    return sum(wf[f"driving_torque_{j + 1}"] * throws[j] for j in range(n)), losses


def _cycle_integral_in_load_angle(orbit, values: np.ndarray) -> float:
    """Integral of ``values`` dt over the cycle as composite Simpson in the load angle on each
    mesh interval (8 samples per interval, the kinks on the interval ends)."""
    s = np.radians(orbit.waveforms["crank_angle_deg"])
    f = values / orbit.waveforms["speed"]  # dt = ds / omega_L
    # the flexible mesh starts a few mrad off 0: its boundaries modulo 4 pi, plus 0 and 4 pi
    cuts = np.unique(np.concatenate([np.mod(orbit.mesh[:-1], 4 * np.pi), [0.0, 4 * np.pi]]))
    total = 0.0
    for a, b in zip(cuts[:-1], cuts[1:]):
        inside = (s >= a - 1e-12) & (s <= b + 1e-12)
        if inside.sum() >= 2:
            total += simpson(f[inside], x=s[inside])
    return total


@pytest.mark.parametrize("name", ["rigid", "flexible", "2dof", "bench"])
def test_cycle_energy_balance(name):
    model, orbit = _model(name), _orbit(name)
    wf = orbit.waveforms
    s = np.radians(wf["crank_angle_deg"])
    assert s[0] == 0.0 and s[-1] == pytest.approx(4 * np.pi, abs=1e-12) and np.all(np.diff(s) > 0)
    # every mesh boundary (modulo 4 pi) is a sample: the kinks sit on interval ends
    assert np.all(np.min(np.abs(np.mod(orbit.mesh, 4 * np.pi)[:, None] - s[None, :]), axis=1) < 1e-12)
    p_in, losses = _power_terms(model, orbit)
    t = wf["time_s"]

    # trapezoid on time_s: O(h^2), measured 1.7e-4 .. 2.0e-4 of the input energy on the default mesh
    e_in = np.trapezoid(p_in, t)
    e_out = sum(np.trapezoid(v, t) for v in losses.values())
    assert abs(e_in - e_out) < 4e-4 * e_in

    # Simpson in the load angle (smooth inside each interval): the balance to 1e-6
    s_in = _cycle_integral_in_load_angle(orbit, p_in)
    s_out = {k: _cycle_integral_in_load_angle(orbit, v) for k, v in losses.items()}
    assert abs(s_in - sum(s_out.values())) < 1e-6 * s_in
    # the work of the gas per cycle is p_eff V_d per firing cylinder (docs/model.md section 2)
    firing = sum(1 - _get(model, f"operating_point.misfire.{j + 1}") for j in range(model.cylinders))
    assert s_in == pytest.approx(_get(model, P_EFF) * model.derived()["swept_volume"] * firing, rel=1e-6)
    # every loss term matters at this tolerance (leaving one out would break the balance)
    assert min(s_out.values()) > 3e-5 * s_in
    # the cycle time by the same quadrature
    assert _cycle_integral_in_load_angle(orbit, np.ones_like(t)) == pytest.approx(orbit.period, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# 4. mesh convergence


def test_rigid_mesh_convergence_is_high_order():
    model = _model("rigid")
    reference = steady_state(model, intervals=256, degree=4).mean_speed
    errors = [abs(steady_state(model, intervals=k, degree=4).mean_speed / reference - 1) for k in (16, 32, 64, 128)]
    # measured: 7.6e-5, 1.6e-7, 1.4e-9, 3.8e-12 (ratios 470, 117, 370)
    for coarse, fine in zip(errors[:-1], errors[1:]):
        assert fine < coarse / 30 or fine < 2e-11, errors
    assert errors[-1] < 2e-11, errors
    assert errors[0] > 1e-6, errors  # the coarse meshes are really coarse
    assert reference == pytest.approx(_shooting("rigid")["mean_speed"], rel=1e-10)


def test_flexible_default_mesh_against_fine_mesh():
    model = _model("flexible")
    fine = steady_state(model, intervals=256)
    assert fine.converged and fine.max_residual < 1e-10
    default = _orbit("flexible")
    assert default.mean_speed == pytest.approx(fine.mean_speed, rel=1e-7)  # measured 1.2e-8
    shot = _shooting("flexible")
    assert fine.mean_speed == pytest.approx(shot["mean_speed"], rel=1e-9)  # measured 5e-12
    # on the fine mesh every multiplier matches the time domain (on the default mesh only the
    # largest 3 do: the 4th is 8e-5 off, the weakest ones of the stiff throw modes 1e-2 .. 1e-1)
    eig = np.linalg.eigvals(shot["monodromy"])
    rest = np.delete(eig, np.argmin(np.abs(eig - 1)))
    np.testing.assert_allclose(np.abs(fine.floquet_multipliers), np.sort(np.abs(rest))[::-1], rtol=1e-5)


@pytest.mark.parametrize("intervals", [128, 256])
def test_fine_meshes_converge_at_the_default_tolerance(intervals):
    # up to f883244 the default tolerance (1e-13) lay below the rounding floor of fine meshes:
    # the 2-DOF failed at 128 intervals (Infeasible_Problem_Detected, mean speed 2.5e-6 off)
    orbit = steady_state(_model("2dof"), intervals=intervals)
    assert orbit.converged and orbit.max_residual <= 100 * steady_solver(_model("2dof"), intervals).residual_floor
    assert orbit.mean_speed == pytest.approx(_shooting("2dof")["mean_speed"], rel=1e-10)  # measured 9e-13


def test_resonant_orbit_is_reached_by_the_fallback():
    """The 2-DOF config at p_eff = 6 bar, deep in its torsional resonance (twist 0.067 rad): the
    three cold starts stall; the rigid model of the engine, its shaft then softened from 1000
    times the stiffness to the target's, reaches the orbit. A march of 30 cycles (CVODES) from
    the orbit's state at 0 deg returns to it: the same speed and twist, 30 periods later."""
    model = _model("2dof")
    orbit = steady_state(model, parameters={P_EFF: 6e5})
    assert orbit.converged and orbit.route.startswith("rigid model, then continuation in stiffness")
    assert orbit.stable and orbit.twist_max > 0.05 and orbit.self_check["passed"]
    assert orbit.parameters[P_EFF] == 6e5
    x0 = _orbit_start(model, orbit)
    cycles, per_cycle = 30, 400
    march = simulate(model, cycles * orbit.period, x0=x0, parameters={P_EFF: 6e5}, dt=orbit.period / per_cycle,
                     rtol=1e-11, atol=1e-11, progress=False)
    end = {name: march.states[name][cycles * per_cycle] for name in model.state_names}
    assert end["psi"] == pytest.approx(cycles * CYCLE, rel=2e-8)  # the period to the mesh accuracy (measured 4e-9)
    assert end["omega_L"] == pytest.approx(x0[-1], rel=1e-7)
    # the twist ends 7.3e-8 off (2.7e-6 of twist_max) in a march at rtol 1e-12: the orbit's
    # discretization error; at the march's rtol 1e-11 a 1e-14 change of the start moves it by 1e-8
    assert end["theta_1"] - end["psi"] == pytest.approx(x0[0], abs=4e-6 * orbit.twist_max)


def _peak(values: np.ndarray) -> float:
    """Largest value of a smooth periodic sampled signal: the parabola through the largest
    sample and its neighbours."""
    v = values[:-1]  # the last sample repeats the first
    k = int(np.argmax(v))
    a, b, c = v[k - 1], v[k], v[(k + 1) % v.size]
    return float(b - (c - a) ** 2 / (8 * (a - 2 * b + c)))


def test_reported_extremes_are_those_of_the_orbit():
    model, orbit, shot = _model("2dof"), _orbit("2dof"), _shooting("2dof")
    n = 4000  # ~400 samples per period of the shaft oscillation
    march = simulate(model, shot["period"], x0=shot["x0"], dt=shot["period"] / n, rtol=1e-12, atol=1e-12,
                     progress=False)
    twist = march.outputs["twist_1_load"]
    twist_max = max(_peak(twist), _peak(-twist))
    speed = march.outputs["speed"]
    irregularity = (_peak(speed) + _peak(-speed)) / shot["mean_speed"]
    assert orbit.twist_max == pytest.approx(twist_max, rel=1e-5)
    assert orbit.cyclic_irregularity == pytest.approx(irregularity, rel=1e-5)


# ---------------------------------------------------------------------------------------------
# 5. energy-balance guess and the absence of a steady state


def _vehicle_load(config_path: Path) -> tuple[float, float, float]:
    """(beta0, gamma0, delta0) from the vehicle entries, docs/model.md section 4 (g = 9.81)."""
    v = load_config(config_path).load.vehicle
    ratio = v.gear_ratio * v.final_drive
    beta0 = v.wheel_radius / ratio * v.mass * 9.81 * (v.rolling_resistance + v.grade)
    delta0 = 0.5 * v.air_density * v.frontal_area * v.drag_coefficient * (v.wheel_radius / ratio) ** 3
    return beta0, v.driveline_damping, delta0


def _swept_volume(config_path: Path) -> float:
    e = load_config(config_path).engine
    return 2 * e.crank_radius * math.pi * e.bore**2 / 4


def test_energy_balance_speed_closed_form():
    # rigid, vehicle load: quadratic root
    beta0, gamma0, delta0 = _vehicle_load(CONFIGS["rigid"])
    assert beta0 == pytest.approx(9.223, abs=5e-4)
    config = load_config(CONFIGS["rigid"])
    drive = 4 * config.operating_point.mean_effective_pressure * _swept_volume(CONFIGS["rigid"]) / CYCLE
    b = gamma0 + config.load.damping + 4 * config.engine.cylinder_damping
    root = (-b + math.sqrt(b * b + 4 * delta0 * (drive - beta0))) / (2 * delta0)
    assert energy_balance_speed(_model("rigid")) == pytest.approx(root, rel=1e-12)
    assert energy_balance_speed(_model("flexible")) == pytest.approx(root, rel=1e-12)
    # the periodic orbit's mean speed is close to it (fluctuations shift it by ~1e-8)
    assert _orbit("rigid").mean_speed == pytest.approx(root, rel=1e-6)
    # 2-DOF, explicit resisting torque without a quadratic term: linear root
    config = load_config(CONFIGS["2dof"])
    load = config.load.resisting_torque
    assert load.quadratic == 0.0
    drive = config.operating_point.mean_effective_pressure * _swept_volume(CONFIGS["2dof"]) / CYCLE
    linear = load.linear + config.load.damping + config.engine.cylinder_damping
    assert energy_balance_speed(_model("2dof")) == pytest.approx((drive - load.constant) / linear, rel=1e-12)


def test_bench_generator_runs_at_generator_speed():
    """The single-cylinder bench engine: 198 cm^3 from bore and stroke, its rated p_eff against the
    generator's constant + viscous torque balances at 3000-3600 rpm (the linear root of Eq. 19)."""
    config = load_config(CONFIGS["bench"])
    v_d = _swept_volume(CONFIGS["bench"])
    assert v_d == pytest.approx(math.pi / 4 * 0.0677**2 * 0.055, rel=1e-12)
    load = config.load.resisting_torque
    drive = config.operating_point.mean_effective_pressure * v_d / CYCLE
    root = (drive - load.constant) / (load.linear + config.load.damping + config.engine.cylinder_damping)
    assert energy_balance_speed(_model("bench")) == pytest.approx(root, rel=1e-12)
    orbit = _orbit("bench")
    assert orbit.converged and orbit.stable
    assert 3000 < orbit.mean_speed * 30 / math.pi < 3600
    # one cylinder and a light flywheel: a ripple of a few per cent, which moves the mean speed
    # off the balance of uniform rotation by ~1e-4 (measured -5.0e-5)
    assert 0.01 < orbit.cyclic_irregularity < 0.05
    assert 1e-6 < abs(orbit.mean_speed / root - 1) < 2e-4


def test_no_steady_state_below_the_minimum_mean_effective_pressure():
    beta0, _, _ = _vehicle_load(CONFIGS["rigid"])
    model = build_model(load_config(CONFIGS["rigid"], {P_EFF: "0.2 bar"}))
    v_d = model.derived()["swept_volume"]
    assert v_d == pytest.approx(_swept_volume(CONFIGS["rigid"]), rel=1e-14)
    p_min = CYCLE * beta0 / (v_d * 4)
    with pytest.raises(NoSteadyState) as info:
        steady_state(model)
    assert isinstance(info.value, ConvergenceError)
    assert info.value.minimum_p_eff == pytest.approx(p_min, rel=1e-9)
    assert p_min == pytest.approx(0.72054e5, rel=1e-4)
    # one misfiring cylinder: three cylinders must carry the load
    with pytest.raises(NoSteadyState) as info:
        steady_state(model, parameters={"operating_point.misfire.2": 1.0})
    assert info.value.minimum_p_eff == pytest.approx(CYCLE * beta0 / (v_d * 3), rel=1e-9)


def test_cli_no_steady_state_exits_3(tmp_path):
    out = tmp_path / "none.json"
    proc = _run(["steady", str(CONFIGS["rigid"]), "--set", "operating_point.mean_effective_pressure=0.2 bar",
                 "--json", str(out)], tmp_path)
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    p_min = CYCLE * _vehicle_load(CONFIGS["rigid"])[0] / (_swept_volume(CONFIGS["rigid"]) * 4)
    assert "p_eff" in proc.stderr
    quoted = [float(x) for x in re.findall(r"([0-9.eE+-]+) Pa", proc.stderr)]
    assert quoted and quoted[0] == pytest.approx(p_min, rel=1e-5), proc.stderr
    result = json.loads(out.read_text())
    assert result["converged"] is False
    assert result["minimum_mean_effective_pressure"] == pytest.approx(p_min, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# 6. parameters without a rebuild, warm starts, misfire


@pytest.mark.parametrize("name, p_eff", [("rigid", 6e5), ("flexible", 5e5)])
def test_parameters_without_rebuild_equal_a_new_config(name, p_eff):
    model = _model(name)
    swapped = steady_state(model, parameters={P_EFF: p_eff})
    rebuilt = steady_state(load_config(CONFIGS[name], {P_EFF: p_eff}))
    assert swapped.mean_speed == pytest.approx(rebuilt.mean_speed, rel=1e-9)
    np.testing.assert_allclose(swapped.waveforms["speed"], rebuilt.waveforms["speed"], rtol=1e-9)
    assert swapped.twist_max == pytest.approx(rebuilt.twist_max, rel=1e-6, abs=1e-12)
    assert swapped.mean_speed < 0.9 * _orbit(name).mean_speed  # the new p_eff was used ...
    assert _get(model, P_EFF) == 8e5  # ... and the model was left alone
    assert steady_state(model).mean_speed == pytest.approx(_orbit(name).mean_speed, rel=1e-12)


@pytest.mark.parametrize("name", ["rigid", "flexible"])
def test_warm_start_reproduces_the_cold_result(name):
    model, cold = _model(name), _orbit(name)
    previous = steady_state(model, parameters={P_EFF: 7.5e5})
    assert abs(previous.mean_speed / cold.mean_speed - 1) > 1e-2
    warm = steady_state(model, guess=previous)
    assert warm.converged
    assert warm.mean_speed == pytest.approx(cold.mean_speed, rel=1e-8)
    assert warm.speed_max == pytest.approx(cold.speed_max, rel=1e-8)
    assert warm.twist_max == pytest.approx(cold.twist_max, rel=1e-6, abs=1e-12)


def test_misfire_position_and_level_rigid():
    model, healthy = _model("rigid"), _orbit("rigid")
    first = steady_state(model, parameters={"operating_point.misfire.1": 1.0})
    third = steady_state(model, parameters={"operating_point.misfire.3": 1.0})
    # the same mean torque: the same mean speed ...
    assert first.mean_speed == pytest.approx(third.mean_speed, rel=1e-7)
    # ... and that of the healthy engine at 3/4 p_eff, up to the (tiny) fluctuation terms
    assert first.mean_speed == pytest.approx(steady_state(model, parameters={P_EFF: 6e5}).mean_speed, rel=1e-7)
    # but cylinder 3 fires 180 deg after cylinder 1: the waveform is shifted, not equal
    s1, s3 = first.waveforms["speed"][:-1], third.waveforms["speed"][:-1]
    assert np.max(np.abs(s1 - s3)) > 1e-4 * first.mean_speed
    quarter = s1.size // 4  # uniform rigid mesh: 180 deg = a quarter of the samples
    np.testing.assert_allclose(np.roll(s1, quarter), s3, rtol=1e-11)
    assert first.cyclic_irregularity > healthy.cyclic_irregularity
    # the mean speed falls as the misfire level rises
    speeds = [steady_state(model, parameters={"operating_point.misfire.2": level}).mean_speed
              for level in (0.0, 0.25, 0.5, 0.75, 1.0)]
    assert speeds[0] == pytest.approx(healthy.mean_speed, rel=1e-12)
    assert np.all(np.diff(speeds) < -0.01 * healthy.mean_speed), speeds
    assert speeds[-1] == pytest.approx(first.mean_speed, rel=1e-7)


# ---------------------------------------------------------------------------------------------
# 7. command line


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "enginedyn", *argv], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def test_cli_steady_json_waveforms_plot_and_warm_start(tmp_path):
    out, plot = tmp_path / "steady.json", tmp_path / "speed.png"
    proc = _run(["steady", str(CONFIGS["rigid"]), "--json", str(out), "--plot", str(plot)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    result = json.loads(out.read_text())
    keys = ("converged", "mean_speed", "period", "speed_min", "speed_max", "cyclic_irregularity", "twist_max",
            "stable", "floquet_multipliers")
    assert set(keys) <= set(result)
    assert result["converged"] is True and result["stable"] is True
    assert result["mean_speed"] * result["period"] == pytest.approx(CYCLE, rel=1e-13)
    assert result["speed_min"] < result["mean_speed"] < result["speed_max"]
    assert result["cyclic_irregularity"] == pytest.approx(
        (result["speed_max"] - result["speed_min"]) / result["mean_speed"], rel=1e-12)
    assert result["twist_max"] == 0.0
    mult = result["floquet_multipliers"]
    assert isinstance(mult, list) and len(mult) == 1
    assert all(isinstance(m, list) and len(m) == 2 for m in mult)
    assert complex(*mult[0]) == pytest.approx(complex(_orbit("rigid").floquet_multipliers[0]), abs=1e-12)
    assert result["mean_speed"] == pytest.approx(_orbit("rigid").mean_speed, rel=1e-12)
    # the printed summary is the same result
    printed = json.loads(proc.stdout)
    assert {k: printed[k] for k in keys} == {k: result[k] for k in keys}

    # waveforms beside the JSON
    csv_path, npz_path = tmp_path / "steady_waveforms.csv", tmp_path / "steady.npz"
    assert csv_path.is_file() and npz_path.is_file()
    with csv_path.open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert {"crank_angle_deg", "time_s", "speed", "driving_torque", "resisting_torque"} <= set(header)
    table = np.array(rows[1:], dtype=float)
    angle = table[:, header.index("crank_angle_deg")]
    assert angle[0] == 0.0 and angle[-1] == pytest.approx(720.0, rel=1e-12)
    np.testing.assert_allclose(table[:, header.index("speed")], _orbit("rigid").waveforms["speed"], rtol=1e-9)
    assert table[-1, header.index("time_s")] == pytest.approx(result["period"], rel=1e-9)
    with np.load(npz_path) as z:
        np.testing.assert_array_equal(z["waveform/speed"], _orbit("rigid").waveforms["speed"])

    # the plot
    data = plot.read_bytes()
    assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"

    # warm start from the written result
    again = tmp_path / "again.json"
    proc = _run(["steady", str(CONFIGS["rigid"]), "--from", str(out), "--json", str(again)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    warm = json.loads(again.read_text())
    assert warm["converged"] is True
    assert warm["mean_speed"] == pytest.approx(result["mean_speed"], rel=1e-8)


def test_cold_start_near_the_flexible_resonance_matches_a_warm_start():
    """Four-cylinder at 6 bar (twist 3x the design point): cold start vs warm steps from 8 bar."""
    model = _model("flexible")
    cold = steady_state(model, parameters={P_EFF: 6e5})
    warm = steady_state(model)
    for p_eff in (7e5, 6.5e5, 6e5):
        warm = steady_state(model, parameters={P_EFF: p_eff}, guess=warm)
    assert cold.converged and warm.converged
    assert cold.mean_speed == pytest.approx(warm.mean_speed, rel=1e-9)
    assert cold.twist_max > 2.5 * _orbit("flexible").twist_max


@pytest.mark.parametrize("name", ["four_cylinder_rigid.yaml", "four_cylinder_flexible.yaml"])
def test_long_time_march_from_rest_reaches_the_steady_state(name):
    """With a light load (flywheel 0.1 kg m^2, time constant ~0.8 s) a 20 s march from rest has
    settled: its last 720 deg have the collocation mean speed to 1e-6 (measured 2.6e-8 rigid,
    5.6e-7 flexible, the latter limited by CVODES at rtol 1e-11)."""
    raw = raw_config(name)
    raw["load"] = {"flywheel_inertia": 0.1, "damping": 0.02,
                   "resisting_torque": {"constant": 9.2, "linear": 0.05, "quadratic": 7.36e-5}}
    raw["operating_point"]["mean_effective_pressure"] = 4e5
    model = build_model(load_config(raw))
    orbit = steady_state(model)
    march = simulate(model, 20.0, dt=1e-4, rtol=1e-11, atol=1e-11, progress=False)
    assert not march.summary()["stalled"]
    assert march.mean_speed == pytest.approx(orbit.mean_speed, rel=1e-6)
