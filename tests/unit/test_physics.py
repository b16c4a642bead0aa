"""Closed forms and published values of the slider-crank, the ideal cycle and the load."""

import math

import casadi as ca
import numpy as np
import pytest

from enginedyn import build_model, load_config
from enginedyn.physics import cycle, kinematics, layout, load

from tests.configs import raw_config

GEOMETRY = kinematics.SliderCrank(r=0.04, l=0.13, m_p=0.40, m_r=0.50, l_G=0.04333, I_G=1.7e-3, I_c=3.0e-3)
CYLINDER = cycle.Cylinder(B=0.08, r=0.04, l=0.13, r_c=10.0, k=1.3, p_a=1.0e5)

_a = ca.SX.sym("alpha")
_p = ca.SX.sym("p_eff")
_ie, _die = kinematics.equivalent_inertia_with_derivative(_a, GEOMETRY)
inertia = ca.Function("I_E", [_a], [_ie, _die])
torque = ca.Function("M_D", [_a, _p], [cycle.driving_torque(_a, _p, CYLINDER)])


def _values(fn, *args):
    return np.asarray(fn(*args)).ravel()


@pytest.mark.parametrize("lam", [0.1, 0.2, 0.3])
def test_mean_square_piston_velocity_ratio_matches_series(lam):
    a = ca.SX.sym("a")
    f = ca.Function("f", [a], [-kinematics.piston_velocity_ratio(a, 1.0, 1.0 / lam)])
    alpha = np.linspace(0, 2 * np.pi, 4096, endpoint=False)  # trapezoid: spectral for periodic f
    mean_square = np.mean(_values(f, alpha) ** 2)
    series = 0.5 + lam**2 / 8 + lam**4 / 16 + 5 * lam**6 / 128
    # the next term of the series is (7/256) lambda^8
    assert abs(mean_square - series - 7 / 256 * lam**8) < 0.1 * 7 / 256 * lam**8
    assert abs(mean_square - (0.5 + lam**2 / 8)) > lam**4 / 20  # the two-term form is not enough


def test_equivalent_inertia_is_even_and_derivative_is_exact():
    alpha = np.random.default_rng(1).uniform(-10, 10, 50)
    ie, die = (np.asarray(v).ravel() for v in inertia(alpha))
    ie_neg, die_neg = (np.asarray(v).ravel() for v in inertia(-alpha))
    np.testing.assert_allclose(ie, ie_neg, rtol=1e-14)
    np.testing.assert_allclose(die, -die_neg, rtol=1e-12, atol=1e-16)
    h = 1e-6
    fd = (_values(inertia, alpha + h)[: len(alpha)] - _values(inertia, alpha - h)[: len(alpha)]) / (2 * h)
    np.testing.assert_allclose(die, fd, rtol=1e-6, atol=1e-10)


def test_equivalent_inertia_closed_form_at_dead_centres():
    m1, m2, i2 = (float(v) for v in kinematics.rod_lumped_masses(GEOMETRY))
    lam = 0.04 / 0.13
    ie0 = float(inertia(0.0)[0])
    assert ie0 == pytest.approx(3.0e-3 + m1 * 0.04**2 + i2 * lam**2, rel=1e-14)
    assert float(inertia(math.pi / 2)[0]) == pytest.approx(3.0e-3 + m1 * 0.04**2 + (m2 + 0.40) * 0.04**2, rel=1e-14)


def test_inline_four_inertia_cancels_odd_orders_and_has_second_order_2_m_rec_r2():
    theta = np.linspace(0, 2 * np.pi, 1024, endpoint=False)
    psi = layout.crank_positions(layout.firing_angles([1, 3, 4, 2]))
    np.testing.assert_allclose(psi, [0, np.pi, np.pi, 0], atol=1e-15)
    total = sum(_values(inertia, theta - s)[: theta.size] for s in psi)
    coeffs = np.fft.rfft(total) / theta.size
    amplitudes = 2 * np.abs(coeffs)
    assert np.max(amplitudes[1:12:2]) < 1e-12 * amplitudes[0]
    _, m2, _ = (float(v) for v in kinematics.rod_lumped_masses(GEOMETRY))
    m_rec = m2 + GEOMETRY.m_p
    assert amplitudes[2] == pytest.approx(2 * m_rec * 0.04**2, rel=0.03)
    # single throw: I_E ~ I0 (1 - eps cos 2 alpha)
    one = np.fft.rfft(_values(inertia, theta)[: theta.size]) / theta.size
    i0 = float(kinematics.mean_inertia(GEOMETRY))
    eps = float(kinematics.inertia_variation(GEOMETRY))
    assert one[0].real == pytest.approx(i0, rel=0.01)
    assert -2 * one[2].real == pytest.approx(i0 * eps, rel=0.03)


def _cycle_mean(fn, p_eff, nodes=200):
    """Mean over [0, 4 pi) by Gauss-Legendre on each stroke (smooth between dead centres)."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    for k in range(4):
        beta = k * np.pi + (x + 1) * np.pi / 2
        total += np.sum(w * _values(fn, beta, p_eff)) * np.pi / 2
    return total / (4 * np.pi)


@pytest.mark.parametrize("p_eff", [0.0, 2e5, 8e5, 1.2e6])
def test_mean_driving_torque_is_p_eff_vd_over_4pi(p_eff):
    vd = float(cycle.swept_volume(CYLINDER))
    mean = _cycle_mean(torque, p_eff)
    if p_eff == 0:
        assert abs(mean) < 1e-10 * 32.0
    else:
        assert mean == pytest.approx(p_eff * vd / (4 * np.pi), rel=1e-10)


def test_mean_torque_per_cylinder_at_10_bar_is_32_nm():
    assert _cycle_mean(torque, 1e6) == pytest.approx(32.00, abs=0.005)


def test_peak_pressure_matches_fig3():
    assert float(cycle.peak_pressure(10e5, CYLINDER)) / 1e5 == pytest.approx(74.08, abs=0.01)
    assert float(cycle.peak_pressure(5e5, CYLINDER)) / 1e5 == pytest.approx(47.0, abs=0.1)
    beta = ca.SX.sym("b")
    p = ca.Function("p", [beta], [cycle.cylinder_pressure(beta, 10e5, CYLINDER)])
    assert float(p(0.0)) == pytest.approx(float(cycle.peak_pressure(10e5, CYLINDER)), rel=1e-14)
    assert float(p(1.5 * np.pi)) == 1.0e5 and float(p(2.5 * np.pi)) == 1.0e5
    assert float(p(4 * np.pi - 1e-12)) == pytest.approx(1e5 * 10**1.3, rel=1e-9)  # end of compression


def test_cycle_angle_wraps_any_sign():
    t = ca.SX.sym("t")
    f = ca.Function("b", [t], [cycle.cycle_angle(t, 3 * np.pi)])
    for theta in (-20.0, -0.1, 0.0, 5.0, 40.0):
        beta = float(f(theta))
        assert 0 <= beta < 4 * np.pi
        assert beta == pytest.approx((theta - 3 * np.pi) % (4 * np.pi), abs=1e-12)


def test_firing_order_of_inline_four_gives_eq6_phases():
    phi = layout.firing_angles([1, 3, 4, 2])
    np.testing.assert_allclose(phi, [0, 3 * np.pi, np.pi, 2 * np.pi])
    np.testing.assert_allclose(layout.firing_angles(firing_angles_deg=[0, 540, 180, 360]), phi)


def _order_amplitudes(total, samples):
    """Amplitude of engine orders 0.5, 1, 1.5, ... of a signal sampled over 4 pi."""
    c = np.fft.rfft(total) / samples
    return 2 * np.abs(c)  # index k is order k/2


def _gas_torque(misfire, samples=4096, p_eff=1e6):
    theta = np.linspace(0, 4 * np.pi, samples, endpoint=False)
    phi = layout.firing_angles([1, 3, 4, 2])
    return sum(_values(torque, np.mod(theta - f, 4 * np.pi), p_eff * (1 - m)) for f, m in zip(phi, misfire))


def test_healthy_four_has_only_even_orders_and_misfire_adds_half_orders_linearly():
    n = 4096
    healthy = _order_amplitudes(_gas_torque([0, 0, 0, 0]), n)
    scale = healthy[4]
    assert scale > 10
    not_multiple_of_2 = [k for k in range(1, 40) if k % 4]
    assert np.max(healthy[not_multiple_of_2]) < 1e-10 * scale
    amps = {m: _order_amplitudes(_gas_torque([0, 0, m, 0]), n) for m in (0.25, 0.5, 1.0)}
    for k in (1, 2, 3):  # orders 0.5, 1, 1.5
        assert amps[1.0][k] > 1.0
        assert amps[0.25][k] == pytest.approx(0.25 * amps[1.0][k], rel=1e-9)
        assert amps[0.5][k] == pytest.approx(0.5 * amps[1.0][k], rel=1e-9)
    theta = np.linspace(0, 4 * np.pi, n, endpoint=False)
    one_cylinder = _order_amplitudes(_values(torque, theta, 1e6), n)
    assert one_cylinder[0] / 2 == pytest.approx(32.00, abs=0.01)  # mean, from the samples
    assert one_cylinder[1] == pytest.approx(67.0, abs=0.05)  # order 0.5 of one cylinder at 10 bar


def test_vehicle_load_of_spec_example():
    model = build_model(load_config(raw_config("four_cylinder_rigid.yaml")))
    d = model.derived()
    assert d["load_constant"] == pytest.approx(9.223, abs=5e-4)
    assert d["load_quadratic"] == pytest.approx(7.358e-5, rel=1e-4)
    assert d["load_inertia"] == pytest.approx(4.347, abs=5e-4)
    assert d["load_linear"] == 0.05
    assert load.resisting_torque(100.0, load.LoadCoefficients(1.0, 0.1, 0.01, 0)) == pytest.approx(1 + 10 + 100)
    assert load.resisting_torque(-100.0, load.LoadCoefficients(1.0, 0.1, 0.01, 0)) == pytest.approx(1 - 10 - 100)


def test_throw_damping_ratio_referred_to_k0_is_the_papers_sec4_normalisation():
    """With throw_damping_ratio_reference: output_stiffness, c1 = 2 zeta1 sqrt(k0 I0): the same
    equations as the absolute c1 of that value; the default refers zeta1 to k1."""
    def rhs(crankshaft):
        raw = raw_config("four_cylinder_flexible.yaml")
        raw["crankshaft"].update(crankshaft)
        raw["crankshaft"] = {k: v for k, v in raw["crankshaft"].items() if v is not None}
        model = build_model(load_config(raw))
        x = np.random.default_rng(3).normal(size=model.nx) * 0.1 + np.r_[np.zeros(5), np.full(5, 600.0)]
        return model.evaluate_rhs(x), model.derived()["mean_inertia"]

    cs = load_config(raw_config("four_cylinder_flexible.yaml")).crankshaft
    zeta1, k0, k1 = cs.throw_damping_ratio, cs.output_stiffness, cs.throw_stiffness
    paper, i0 = rhs({"throw_damping_ratio_reference": "output_stiffness"})
    own, _ = rhs({})
    for k, got in ((k0, paper), (k1, own)):
        absolute, _ = rhs({"throw_damping_ratio": None, "throw_damping": 2 * zeta1 * math.sqrt(k * i0)})
        np.testing.assert_allclose(got, absolute, rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(paper - own)) > 1.0  # k0 != k1: the two choices differ
