"""Natural frequencies of torsional chains: a textbook example, the two-mass closed form, scipy."""

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import enginedyn
from enginedyn.analysis.modes import (campbell_crossings, chain_modes, damped_chain_modes, engine_chain,
                                      mean_throw_inertia, modal_damping)
from enginedyn.physics import kinematics
from tests.configs import raw_config

# Friswell, Penny, Garvey & Lees, Dynamics of Rotating Machines (2010), Example 9.7.1
FRISWELL_J = [3.5e-3, 3.5e-3, 3.5e-3, 0.15, 0.05]
FRISWELL_K = [12e3, 12e3, 14e3, 10e3]
FRISWELL_HZ = [81.21, 141.21, 378.95, 536.36]


def test_textbook_chain_friswell_9_7_1():
    omega, shapes = chain_modes(FRISWELL_J, FRISWELL_K)
    assert omega[0] == 0.0
    np.testing.assert_allclose(omega[1:] / (2 * math.pi), FRISWELL_HZ, atol=0.006)
    np.testing.assert_allclose(shapes.T @ np.diag(FRISWELL_J) @ shapes, np.eye(5), atol=1e-12)


def test_chain_matches_scipy_generalized_eigenproblem():
    rng = np.random.default_rng(5)
    j = rng.uniform(1e-3, 1.0, 7)
    k = rng.uniform(1e3, 1e6, 6)
    big_k = np.diag(np.r_[k, 0] + np.r_[0, k]) - np.diag(k, 1) - np.diag(k, -1)
    reference = np.sqrt(np.clip(scipy.linalg.eigh(big_k, np.diag(j), eigvals_only=True), 0, None))
    omega, shapes = chain_modes(j, k)
    np.testing.assert_allclose(omega[1:], reference[1:], rtol=1e-10)
    np.testing.assert_allclose(big_k @ shapes, np.diag(j) @ shapes * omega**2, atol=1e-6 * k.max())


@pytest.mark.parametrize("j, k, message", [([1.0], [], "two inertias"), ([1.0, 2.0], [1.0, 1.0], "stiffnesses"),
                                           ([1.0, -2.0], [1.0], "inertias"), ([1.0, 2.0], [0.0], "stiffnesses")])
def test_chain_rejects_bad_input(j, k, message):
    with pytest.raises(ValueError, match=message):
        chain_modes(j, k)


def _two_dof(inertia="constant"):
    raw = raw_config("single_cylinder_2dof.yaml")
    raw["inertia"] = inertia
    return enginedyn.load_config(raw)


def test_two_dof_closed_form():
    config = _two_dof()
    derived = enginedyn.build_model(config).derived()
    i0 = derived["mean_inertia"] + config.engine.valvetrain_inertia
    i_l = derived["load_inertia"]
    k0 = config.crankshaft.output_stiffness
    result = enginedyn.modes(config)
    expected = math.sqrt(k0 * (i_l + i0) / (i_l * i0)) / (2 * math.pi)
    assert result.natural_frequencies_hz.shape == (1,)
    assert result.natural_frequencies_hz[0] == pytest.approx(expected, rel=1e-12)
    # the throw swings against the load: amplitudes in the ratio -I0/I_L
    shape = result.mode_shapes[0]
    assert shape[0] == 1.0
    assert shape[1] == pytest.approx(-i0 / i_l, rel=1e-10)


def test_exact_inertia_uses_the_cycle_mean_of_I_E():
    config = _two_dof("exact")
    e = config.engine
    throw = kinematics.SliderCrank(r=e.crank_radius, l=e.rod_length, m_p=e.piston_mass, m_r=e.rod_mass,
                                   l_G=e.rod_cg_from_crankpin, I_G=e.rod_inertia_cg, I_c=e.crank_inertia)
    mean, _ = scipy.integrate.quad(lambda a: float(kinematics.equivalent_inertia(a, throw)), 0, 2 * math.pi,
                                   epsabs=1e-14)
    mean /= 2 * math.pi
    assert mean_throw_inertia(config) == pytest.approx(mean, rel=1e-12)
    # ... which is not the Sec. 4 I0 (the rod's residual inertia I2 <Lambda^2> and lambda^2 terms)
    assert abs(mean / kinematics.mean_inertia(throw) - 1) > 5e-4


def test_four_cylinder_chain_layout():
    config = enginedyn.load_config(raw_config("four_cylinder_flexible.yaml"))
    inertias, stiffnesses, names = engine_chain(config)
    i0 = mean_throw_inertia(config)
    np.testing.assert_allclose(inertias[:4], [i0 + 1e-3, i0, i0, i0], rtol=1e-14)
    assert inertias[4] == pytest.approx(4.346795932839488, rel=1e-12)  # I_L of the bundled vehicle (docs/model.md section 4)
    np.testing.assert_allclose(stiffnesses, [3e5, 3e5, 3e5, 1e5])
    assert names == ("theta_1", "theta_2", "theta_3", "theta_4", "psi")


def test_rigid_config_has_no_chain():
    config = enginedyn.load_config(raw_config("four_cylinder_rigid.yaml"))
    with pytest.raises(enginedyn.ModelError, match="no flexible chain"):
        enginedyn.modes(config)


def test_campbell_crossings():
    rows = campbell_crossings([100.0, 250.0])
    assert len(rows) == 2 * 24
    orders = sorted({r["order"] for r in rows})
    assert orders[0] == 0.5 and orders[-1] == 12.0 and len(orders) == 24
    # order 2 crosses 100 Hz at 50 rev/s = 3000 rpm
    row = next(r for r in rows if r["mode"] == 1 and r["order"] == 2.0)
    assert row["speed_rpm"] == pytest.approx(3000.0, rel=1e-14)
    assert row["speed_rad_s"] == pytest.approx(100 * math.pi, rel=1e-14)
    assert [r["speed_rad_s"] for r in rows] == sorted(r["speed_rad_s"] for r in rows)


def test_modes_take_a_model_and_parameters():
    config = enginedyn.load_config(raw_config("four_cylinder_flexible.yaml"))
    model = enginedyn.build_model(config)
    assert enginedyn.modes(model).summary() == enginedyn.modes(config).summary()
    changes = {"crankshaft.output_stiffness": 2e5, "engine.crank_inertia": 0.02, "load.flywheel_inertia": 0.3}
    changed = enginedyn.modes(model, parameters=changes)
    assert changed.summary() == enginedyn.modes(config.with_overrides(changes)).summary()
    assert changed.natural_frequencies_hz[0] != enginedyn.modes(model).natural_frequencies_hz[0]
    assert mean_throw_inertia(model, {"engine.crank_inertia": 0.02}) == mean_throw_inertia(
        config.with_overrides({"engine.crank_inertia": 0.02}))
    with pytest.raises(enginedyn.ModelError, match="engine.bor"):
        enginedyn.modes(model, parameters={"engine.bor": 0.08})


def test_two_dof_chain_from_a_model():
    inertias, stiffnesses, names = engine_chain(enginedyn.build_model(_two_dof()))
    assert inertias.shape == (2,) and stiffnesses.tolist() == [_two_dof().crankshaft.output_stiffness]
    assert names == ("theta_1", "psi")


def test_damped_two_masses_closed_form():
    # one damper in parallel with the spring: the elastic mode solves mu s^2 + c s + k = 0 exactly
    j, k, c = [0.02, 3.0], 5e4, 4.0
    mu = j[0] * j[1] / (j[0] + j[1])
    omega, zeta = damped_chain_modes(j, [k], [c])
    assert omega == pytest.approx([math.sqrt(k / mu)], rel=1e-12)
    assert zeta == pytest.approx([c / (2 * math.sqrt(k * mu))], rel=1e-12)


def test_stiffness_proportional_damping_gives_zeta_alpha_omega_over_two():
    # C = alpha K (Rayleigh): undamped frequencies of chain_modes, zeta_m = alpha omega_m / 2
    rng = np.random.default_rng(3)
    j, k = rng.uniform(1e-3, 1.0, 6), rng.uniform(1e4, 1e6, 5)
    alpha = 2e-6
    undamped, _ = chain_modes(j, k)
    omega, zeta = damped_chain_modes(j, k, alpha * k)
    np.testing.assert_allclose(omega, undamped[1:], rtol=1e-9)
    np.testing.assert_allclose(zeta, alpha * undamped[1:] / 2, rtol=1e-9)


def test_engine_modal_damping_of_the_two_dof_model():
    # only c0 = 2 zeta0 sqrt(k0 I0) left: the closed form of the two masses on the engine's chain
    config = _two_dof()
    quiet = {"engine.cylinder_damping": 0.0, "load.damping": 0.0, "load.resisting_torque.linear": 0.0}
    model = enginedyn.build_model(config)
    (j, k, _), i0 = engine_chain(model, quiet), model.derived()["mean_inertia"]
    mu = j[0] * j[1] / (j[0] + j[1])
    c0 = 2 * config.crankshaft.output_damping_ratio * math.sqrt(k[0] * i0)
    hz, zeta = modal_damping(model, quiet)
    assert hz == pytest.approx([math.sqrt(k[0] / mu) / (2 * math.pi)], rel=1e-12)
    assert zeta == pytest.approx([c0 / (2 * math.sqrt(k[0] * mu))], rel=1e-12)
    # the absolute dampers add damping
    assert modal_damping(model)[1][0] > zeta[0]


def test_damped_chain_rejects_bad_dampers():
    with pytest.raises(ValueError, match="dampers"):
        damped_chain_modes([1.0, 2.0], [1.0], [-1.0])
    with pytest.raises(ValueError, match="absolute"):
        damped_chain_modes([1.0, 2.0], [1.0], [0.0], [0.0])
