"""A wheel on throw 1 of a flexible crankshaft (``location="crank"``): its edge times against a
time march, identification from them, and a rigid engine on which crank and flywheel are one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from enginedyn import build_model, identify_misfire, load_config, simulate, steady_state
from enginedyn.io.traces import validate_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers import periodic
from enginedyn.solvers.collocation import GaussLegendre, interpolate_nodes
from enginedyn.solvers.identify import TraceData, _identify_nlp, parameter_map

ROOT = Path(__file__).resolve().parents[2]
FLEXIBLE_IDLE = ROOT / "configs" / "four_cylinder_flexible_idle.yaml"
RIGID_IDLE = ROOT / "configs" / "four_cylinder_rigid_idle.yaml"
LEVELS = [0.3, 0.1, 0.5, 0.2]
COLUMNS = ("crank_angle_deg", "speed_rad_s", "time_s")


def _hermite_crossings(t, angle, speed, targets):
    """Times at which the cubic Hermite interpolant of (t, angle, speed) passes ``targets`` (Newton)."""
    i = np.searchsorted(angle, targets) - 1
    h = t[i + 1] - t[i]
    ya, yb, da, db = angle[i], angle[i + 1], speed[i] * h, speed[i + 1] * h
    s = (targets - ya) / (yb - ya)
    for _ in range(30):
        s2, s3 = s * s, s * s * s
        f = (2 * s3 - 3 * s2 + 1) * ya + (s3 - 2 * s2 + s) * da + (-2 * s3 + 3 * s2) * yb + (s3 - s2) * db - targets
        df = (6 * s2 - 6 * s) * ya + (3 * s2 - 4 * s + 1) * da + (6 * s - 6 * s2) * yb + (3 * s2 - 2 * s) * db
        s = s - f / df
    return t[i] + s * h


def test_crank_edge_times_are_those_of_a_time_march():
    """The engine with the largest twist (cylinder 1 misfiring, |z_1| up to 0.05 rad): the edge
    times of throw 1 from its steady orbit (128 intervals, degree 5) are those of CVODES started
    on the orbit (rtol 1e-12, theta_1 sampled every 10 us, Hermite-interpolated) to 1e-9 of the
    period (measured 3.5e-10); the flywheel's edge times are 1e-4 s off them."""
    model = build_model(load_config(ROOT / "configs" / "four_cylinder_flexible_misfire_cylinder1.yaml"))
    orbit = steady_state(model, intervals=128, degree=5)
    cols = synthetic_trace(orbit, cycles=1, noise_rel=0.0, tooth_error_deg=0.0, location="crank")
    flywheel = synthetic_trace(orbit, cycles=1, noise_rel=0.0, tooth_error_deg=0.0)
    n = model.cylinders
    y0 = interpolate_nodes(GaussLegendre(orbit.degree), np.asarray(orbit.node_values), orbit.mesh, np.zeros(1))[0]
    x0 = np.concatenate([y0[:n], [0.0], y0[n:]])  # psi = 0: theta_1 = z_1(0) < 0, before the edge at 0 deg
    assert y0[0] < -0.02
    history = simulate(model, 1.05 * orbit.period, x0=x0, dt=1e-5, rtol=1e-12, atol=1e-12, progress=False)
    crossings = _hermite_crossings(history.t, history.states["theta_1"], history.states["omega_1"],
                                   np.radians(cols["crank_angle_deg"]))
    march = crossings - crossings[0]
    assert np.abs(cols["time_s"] - march).max() < 1e-9 * orbit.period
    assert np.abs(flywheel["time_s"] - march).max() > 5e-5


@pytest.fixture(scope="module")
def flexible():
    model = build_model(load_config(FLEXIBLE_IDLE, {"operating_point.misfire": LEVELS}))
    return model, steady_state(model)


def test_the_fit_predicts_the_generators_crank_speeds(flexible):
    """The NLP's throw-1 passages (window of mesh pieces, Newton in CasADi) at the true orbit give
    the mean speeds of the generator's (Newton on the whole polynomial, numpy) to 1e-13."""
    model, orbit = flexible
    cols = synthetic_trace(orbit, cycles=1, noise_rel=0.0, tooth_error_deg=0.0, location="crank")
    data = TraceData.from_trace(validate_trace({k: cols[k] for k in COLUMNS}))
    solver = periodic.steady_solver(model)
    pmap = parameter_map(model, model.parameters())
    theta = np.append(LEVELS, model.derived()["load_constant"])
    scale, offset = solver.scaling(orbit.node_values)
    mesh = np.asarray(orbit.mesh)
    w, _ = solver.scaled(orbit.node_values, pmap.parameters(theta), mesh, scale, offset)
    nlp = _identify_nlp(solver, model.parameters().size, 5, data, mesh, False, True)
    q = nlp.parameters(data, 1.0, 0.0, pmap, scale, offset, mesh)
    predicted = np.asarray(nlp.residuals(np.concatenate([w, theta / pmap.scale]), q)[1]).ravel()
    assert np.abs(predicted / data.mean - 1).max() < 1e-13
    flywheel = synthetic_trace(orbit, cycles=1, noise_rel=0.0, tooth_error_deg=0.0)["speed_rad_s"]
    assert np.abs(flywheel / cols["speed_rad_s"] - 1).max() > 1e-3  # throw 1 and the flywheel differ


def test_crank_trace_is_identified_as_crank_and_fits_worse_as_flywheel(flexible):
    """Two cycles of throw 1 (noise 2e-4, tooth errors 0.05 deg): fitted with location crank every
    level lies in its 95 % interval; fitted as a flywheel trace the residual RMS is 4x larger
    (measured 0.0139 and 0.0571 rad/s) and the levels are off."""
    _, orbit = flexible
    cols = synthetic_trace(orbit, cycles=2, noise_rel=2e-4, tooth_error_deg=0.05, seed=3, location="crank")
    trace = validate_trace({k: cols[k] for k in COLUMNS})
    config = load_config(FLEXIBLE_IDLE, {"sensor.location": "crank"})
    crank = identify_misfire(config, trace)  # the location from the config
    flywheel = identify_misfire(config, trace, location="flywheel")
    assert crank.converged and crank.location == "crank" and flywheel.location == "flywheel"
    for level, (low, high) in zip(LEVELS, crank.misfire_ci95):
        assert low <= level <= high
    assert np.abs(np.array(crank.misfire) - LEVELS).max() < 0.07
    assert flywheel.residual_rms > 3 * crank.residual_rms
    assert np.abs(np.array(flywheel.misfire) - LEVELS).max() > 0.15


def test_a_rigid_engine_has_one_angle():
    """Rigid: the crank trace is the flywheel trace, and its fits at either location are identical."""
    model = build_model(load_config(RIGID_IDLE, {"operating_point.misfire": LEVELS}))
    orbit = steady_state(model)
    crank = synthetic_trace(orbit, cycles=2, seed=5, location="crank")
    flywheel = synthetic_trace(orbit, cycles=2, seed=5)
    for key in COLUMNS:
        np.testing.assert_array_equal(crank[key], flywheel[key])
    trace = validate_trace({k: crank[k] for k in COLUMNS})
    fits = [identify_misfire(load_config(RIGID_IDLE), trace, location=where) for where in ("crank", "flywheel")]
    assert fits[0].misfire == fits[1].misfire and fits[0].residual_rms == fits[1].residual_rms
    assert fits[0].misfire_ci95 == fits[1].misfire_ci95 and fits[0].load_torque == fits[1].load_torque
