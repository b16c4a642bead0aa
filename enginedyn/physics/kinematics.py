"""Slider-crank kinematics and the equivalent inertia of one throw (Sec. 2; docs/model.md section 1).

``alpha`` is the crank angle of the cylinder [rad], 0 at its top dead centre. Functions accept
CasADi SX/MX expressions or floats.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import casadi as ca
import numpy as np


class SliderCrank(NamedTuple):
    """Geometry and masses of one throw [SI]."""

    r: object  # crank radius [m]
    l: object  # rod length [m]
    m_p: object  # piston mass [kg]
    m_r: object  # rod mass [kg]
    l_G: object  # rod centre of gravity from the crank pin [m]
    I_G: object  # centroidal rod inertia [kg m^2]
    I_c: object  # crank inertia [kg m^2]


def slider_crank_of(engine: Callable[[str], object]) -> SliderCrank:
    """The :class:`SliderCrank` of an engine whose config key ``engine.KEY`` reads ``engine(KEY)``
    (numbers or CasADi symbols)."""
    return SliderCrank(r=engine("crank_radius"), l=engine("rod_length"), m_p=engine("piston_mass"), m_r=engine("rod_mass"),
                       l_G=engine("rod_cg_from_crankpin"), I_G=engine("rod_inertia_cg"), I_c=engine("crank_inertia"))


def rod_rate_ratio(alpha, lam):
    """Lambda(alpha) = lambda cos(alpha) / sqrt(1 - lambda^2 sin^2 alpha), so phi_dot = Lambda alpha_dot."""
    return lam * ca.cos(alpha) / ca.sqrt(1 - (lam * ca.sin(alpha)) ** 2)


def piston_position(alpha, r, l):
    """x_p = r cos(alpha) + l sqrt(1 - lambda^2 sin^2 alpha), piston pin from the crank axis [m]."""
    lam = r / l
    return r * ca.cos(alpha) + l * ca.sqrt(1 - (lam * ca.sin(alpha)) ** 2)


def piston_velocity_ratio(alpha, r, l):
    """dx_p/dalpha = -r sin(alpha) (1 + Lambda(alpha)) [m/rad]."""
    return -r * ca.sin(alpha) * (1 + rod_rate_ratio(alpha, r / l))


def rod_lumped_masses(g: SliderCrank):
    """(m1, m2, I2): rod mass at the crank pin, at the piston pin, and the residual inertia (may be < 0)."""
    m2 = g.l_G / g.l * g.m_r
    m1 = g.m_r - m2
    I2 = g.I_G - m1 * g.l_G**2 - m2 * (g.l - g.l_G) ** 2
    return m1, m2, I2


def equivalent_inertia(alpha, g: SliderCrank):
    """I_E(alpha) = I_c + m1 r^2 + I2 Lambda^2 + (m2 + m_p) r^2 sin^2(alpha) (1 + Lambda)^2 [kg m^2]."""
    m1, m2, I2 = rod_lumped_masses(g)
    big_lambda = rod_rate_ratio(alpha, g.r / g.l)
    return g.I_c + m1 * g.r**2 + I2 * big_lambda**2 + (m2 + g.m_p) * g.r**2 * ca.sin(alpha) ** 2 * (1 + big_lambda) ** 2


def equivalent_inertia_with_derivative(alpha, g: SliderCrank):
    """(I_E, dI_E/dalpha) with the derivative by algorithmic differentiation; ``alpha`` symbolic."""
    i_e = equivalent_inertia(alpha, g)
    return i_e, ca.jacobian(i_e, alpha)


def mean_inertia(g: SliderCrank):
    """I0 = I_c + m1 r^2 + (m2 + m_p) r^2 / 2 (Sec. 4) [kg m^2]."""
    m1, m2, _ = rod_lumped_masses(g)
    return g.I_c + m1 * g.r**2 + 0.5 * (m2 + g.m_p) * g.r**2


def inertia_variation(g: SliderCrank):
    """epsilon = (m2 + m_p) r^2 / (2 I0), so I_E ~ I0 (1 - epsilon cos 2 alpha) (Sec. 4)."""
    _, m2, _ = rod_lumped_masses(g)
    return (m2 + g.m_p) * g.r**2 / (2 * mean_inertia(g))


def sampled_inertia(engine, alpha: np.ndarray) -> np.ndarray:
    """I_E(alpha) [kg m^2] of one throw at the angles ``alpha`` [rad]; ``engine`` is a config's
    ``engine`` section or a model's ``section("engine")``."""
    throw = slider_crank_of(lambda key: getattr(engine, key))
    angle = ca.SX.sym("alpha")
    i_e = ca.Function("I_E", [angle], [equivalent_inertia(angle, throw)])
    return np.asarray(i_e(np.asarray(alpha, dtype=float))).ravel()
