"""The slow flow (paper Eqs. 21-26) against its own algebra and against the linearized ODE (Eq. 14)."""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
import scipy.integrate

import enginedyn
from enginedyn.analysis.multiple_scales import SlowFlow, frequency_response, slow_flow
from enginedyn.models.linearized import linearize
from enginedyn.physics import cycle
from tests.configs import raw_config

FIG4 = "fig4_two_dof_eps005.yaml"


@pytest.fixture(scope="module")
def model():
    return linearize(enginedyn.load_config(raw_config(FIG4)))


def test_fig4_config_has_the_papers_dimensionless_groups(model):
    groups = model.dimensionless()
    assert groups["epsilon"] == pytest.approx(0.05, abs=1e-6)
    assert groups["J_L"] == pytest.approx(10.0, rel=1e-6)
    assert groups["zeta0"] == pytest.approx(0.05, rel=1e-12)
    assert groups["omega0"] == pytest.approx(1000.0, rel=1e-6)


@pytest.mark.parametrize("sigma", [-3.0, -0.1, 0.05, 2.0])
def test_constant_solution_is_a_fixed_point_and_a_root_of_the_quartic(sigma):
    flow = SlowFlow(q1=-0.1, q2=-0.22, q3=0.03, q4=0.09, sigma=sigma)
    a, gamma = flow.constant_solution()
    np.testing.assert_allclose(flow.rates(a, gamma), 0.0, atol=1e-13)
    quartic = np.polynomial.Polynomial(flow.quartic())
    scale = np.max(np.abs(quartic.coef)) * max(1.0, a**8)
    assert abs(quartic(a * a)) < 1e-10 * scale
    # the other real positive roots of the quartic are extraneous (squaring in Eq. 24)
    others = [s.real for s in quartic.roots() if abs(s.imag) < 1e-9 and s.real > 0 and abs(s.real - a * a) > 1e-6]
    for s in others:
        residual = min(np.hypot(*flow.rates(math.sqrt(s), g)) for g in np.linspace(-math.pi, math.pi, 20001))
        assert residual > 1e-4


@pytest.mark.parametrize("sigma", [-0.5, 0.1, 0.15, 1.0])
def test_stability_is_the_parametric_tongue(sigma):
    # linear slow flow: eigenvalues q1 +- sqrt(q2^2 - sigma^2), independent of the forcing
    flow = SlowFlow(q1=-0.1, q2=-0.22, q3=0.03, q4=0.09, sigma=sigma)
    eig = np.sort_complex(flow.eigenvalues(*flow.constant_solution()))
    root = np.sqrt(complex(flow.q2**2 - sigma**2))
    np.testing.assert_allclose(eig, np.sort_complex(np.array([flow.q1 - root, flow.q1 + root])), atol=1e-12)
    assert (max(eig.real) < 0) == (abs(sigma) > math.sqrt(flow.q2**2 - flow.q1**2))


def test_jacobian_matches_finite_differences():
    flow = SlowFlow(q1=-0.3, q2=-0.2, q3=0.05, q4=0.08, sigma=0.4)
    a, g, h = 0.3, 0.7, 1e-6
    f = lambda a_, g_: np.array(flow.rates(a_, g_))  # noqa: E731
    numeric = np.column_stack([(f(a + h, g) - f(a - h, g)) / (2 * h), (f(a, g + h) - f(a, g - h)) / (2 * h)])
    np.testing.assert_allclose(flow.jacobian(a, g), numeric, rtol=1e-7, atol=1e-9)


def test_mean_speed_conditions(model):
    omega = 1000.0
    # (19): p_eff V_d / (4 pi) = beta0 + gamma0 w  (no absolute damping in this config)
    assert model.p_eff_rigid(omega) == pytest.approx((1.0 + 0.002 * omega) * 4 * math.pi / model.swept_volume, rel=1e-12)
    # (26) adds the dampers' power over w; for the shaft mode alone <q'^2> = (1 + r)^2 w^2 a^2 / 2
    # (c0) and <x2'^2> = r^2 w^2 a^2 / 2 (the load's gamma0 = 0.002)
    a2 = 0.01
    extra = model.p_eff_with_vibration(omega, a2) - model.p_eff_with_vibration(omega, 0.0)
    r = model.ratio
    expected = (model.c0 * (1 + r) ** 2 + 0.002 * r**2) * omega * a2 / 2 * 4 * math.pi / model.swept_volume
    assert extra == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("omega", [500.0, 1000.0])
def test_modal_damping_and_vibration_power_of_the_shaft_mode(model, omega):
    # phi^T C phi for phi = (1, -r), with a quadratic load added so that the delta0 terms count
    loaded = dataclasses.replace(model, delta0=1e-6, c_d=0.01, c_L=0.02)
    phi = np.array([1.0, -loaded.ratio])
    assert loaded.modal_damping(omega) == pytest.approx(phi @ loaded.damping_matrix(omega) @ phi, rel=1e-14)
    # the mean power of u = a cos(omega t) along phi: 1/2 omega^2 a^2 times the power coefficient
    a2 = 0.01
    shaft_power = loaded.oscillation_power(omega, a2) - loaded.oscillation_power(omega, 0.0)
    assert shaft_power == pytest.approx(0.5 * omega**2 * a2 * loaded.vibration_damping(omega), rel=1e-12)
    load = loaded.c_L + loaded.gamma0 + 3 * loaded.delta0 * omega
    expected = (loaded.c0 * (1 + loaded.ratio) ** 2 + loaded.c_d + load * loaded.ratio**2) * omega**2 * a2 / 2
    assert shaft_power == pytest.approx(expected, rel=1e-12)


def _linearized_ode_twist(model, config, omega, p_eff, periods=30):
    """Order-1 twist amplitude of the linearized ODE (Eq. 14) marched to its periodic state (scipy)."""
    e = config.engine
    cyl = cycle.Cylinder(B=e.bore, r=e.crank_radius, l=e.rod_length, r_c=e.compression_ratio,
                         k=e.polytropic_index, p_a=e.ambient_pressure)
    b = ca.SX.sym("b")
    grid = np.linspace(0, 4 * math.pi, 16385)
    table = np.asarray(ca.Function("m", [b], [cycle.driving_torque(b, p_eff, cyl)])(grid)).ravel()
    big_e = model.epsilon * model.I0
    c = model.damping_matrix(omega)
    m_r = model.beta0 + model.gamma0 * omega + model.delta0 * omega**2

    def rhs(t, y):
        x1, x2, v1, v2 = y
        th = omega * t
        f1 = (np.interp(th % (4 * math.pi), grid, table) - model.c_d * omega - big_e * omega**2 * math.sin(2 * th)
              + 0.5 * model.I1 * omega**2 * math.sin(th)
              - big_e * (2 * omega * math.sin(2 * th) * v1 + 2 * omega**2 * math.cos(2 * th) * x1)
              - c[0, 0] * v1 - c[0, 1] * v2 - model.k0 * (x1 - x2))
        f2 = -m_r - model.c_L * omega - c[1, 0] * v1 - c[1, 1] * v2 - model.k0 * (x2 - x1)
        return [v1, v2, f1 / (model.J1 - big_e * math.cos(2 * th)), f2 / model.J2]

    period = 4 * math.pi / omega
    sol = scipy.integrate.solve_ivp(rhs, (0, periods * period), [0, 0, 0, 0], method="DOP853", rtol=1e-9, atol=1e-12,
                                    dense_output=True)
    t = np.linspace((periods - 1) * period, periods * period, 4097)
    x = sol.sol(t)
    q = x[0] - x[1]
    return abs(2 / period * scipy.integrate.trapezoid(q * np.exp(-1j * omega * t), t))


@pytest.mark.parametrize("sigma", [-2.0, 0.0, 1.0])
def test_slow_flow_matches_the_linearized_ode(model, sigma):
    config = enginedyn.load_config(raw_config(FIG4))
    omega = model.omega0 * (1 + model.epsilon * sigma)
    p_eff = model.p_eff_rigid(omega)
    flow = slow_flow(model, omega, p_eff)
    a, _ = flow.constant_solution()
    reference = _linearized_ode_twist(model, config, omega, p_eff)
    # first-order multiple scales: error O(eps) = 5 % at most
    assert (1 + model.ratio) * a == pytest.approx(reference, rel=0.02)


def test_frequency_response_26_has_a_fold_in_p_eff_19_has_none(model):
    sigmas = np.linspace(-1.0, 1.0, 401)
    p19 = np.array([p.p_eff for p in frequency_response(model, sigmas, "19")])
    assert np.all(np.diff(p19) > 0)  # (19): the mean speed rises with p_eff, no Sommerfeld effect
    low = [p for p in frequency_response(model, sigmas, "26") if p.twist_amplitude < 0.5]
    p26 = np.array([p.p_eff for p in low])
    k = int(np.argmax(p26))
    assert 0 < k < len(low) - 1  # an interior maximum of p_eff: a fold
    assert low[k - 5].stable and not low[k + 5].stable  # stable below the fold, unstable above


@pytest.mark.parametrize("name, lo, hi, band", [(FIG4, -1.0, 1.0, 0.03), ("fig6_two_dof_eps024.yaml", -2.05, 0.5, 0.08)])
def test_26_is_stable_where_p_eff_rises_with_the_speed(name, lo, hi, band):
    # with the mean-speed equation the stability changes at the folds of p_eff (Sommerfeld effect),
    # up to the O(eps) speed dependence of q1..q4 left out of the Jacobian
    model = linearize(enginedyn.load_config(raw_config(name)))
    points = [p for p in frequency_response(model, np.linspace(lo, hi, 501), "26") if p.twist_amplitude < 0.5]
    sigma = np.array([p.sigma for p in points])
    rising = np.diff([p.p_eff for p in points]) > 0
    stable = np.array([p.stable for p in points])[:-1]
    folds = sigma[1:-1][rising[1:] != rising[:-1]]
    assert len(folds) >= 1 and np.count_nonzero(~rising) > 10 and np.count_nonzero(rising) > 10
    mismatch = sigma[:-1][stable != rising]
    assert all(np.min(np.abs(folds - s)) < band for s in mismatch)


def test_linearize_takes_a_model_and_parameters(model):
    config = enginedyn.load_config(raw_config(FIG4))
    built = enginedyn.build_model(config)
    assert linearize(built) == model
    changes = {"crankshaft.output_stiffness": 2.5e5, "engine.crank_inertia": 0.02, "load.damping": 0.3}
    assert linearize(built, parameters=changes) == linearize(config.with_overrides(changes))
    with pytest.raises(enginedyn.ModelError, match="engine.bor"):
        linearize(config, parameters={"engine.bor": 0.08})
