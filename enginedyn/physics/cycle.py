"""Ideal four-stroke cycle and the gas (driving) torque of one cylinder (Sec. 3, Eq. 8; docs/model.md section 2).

``beta`` is the cycle angle of the cylinder in [0, 4 pi) [rad], 0 at its firing TDC.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import casadi as ca

from .kinematics import piston_position, piston_velocity_ratio

CYCLE = 4 * math.pi  # one engine cycle, two revolutions [rad]
CYCLE_DEG = 720.0  # the same [deg]


class Cylinder(NamedTuple):
    """Bore, crank and thermodynamic data of one cylinder [SI]."""

    B: object  # bore [m]
    r: object  # crank radius [m]
    l: object  # rod length [m]
    r_c: object  # compression ratio [-]
    k: object  # polytropic index [-]
    p_a: object  # ambient pressure [Pa]


def cylinder_of(engine: Callable[[str], object]) -> Cylinder:
    """The :class:`Cylinder` of an engine whose config key ``engine.KEY`` reads ``engine(KEY)``
    (numbers or CasADi symbols)."""
    return Cylinder(B=engine("bore"), r=engine("crank_radius"), l=engine("rod_length"), r_c=engine("compression_ratio"),
                    k=engine("polytropic_index"), p_a=engine("ambient_pressure"))


def piston_area(c: Cylinder):
    """A = pi B^2 / 4 [m^2]."""
    return math.pi * c.B**2 / 4


def swept_volume(c: Cylinder):
    """V_d = 2 r A [m^3]."""
    return 2 * c.r * piston_area(c)


def clearance_volume(c: Cylinder):
    """V_c = V_d / (r_c - 1) [m^3]."""
    return swept_volume(c) / (c.r_c - 1)


def cylinder_volume(beta, c: Cylinder):
    """V = V_c + (r + l - x_p) A [m^3]."""
    return clearance_volume(c) + (c.r + c.l - piston_position(beta, c.r, c.l)) * piston_area(c)


def peak_pressure(p_eff, c: Cylinder):
    """p3 = p_a r_c^k + p_eff (r_c - 1)(k - 1) / (1 - r_c^(1-k)): net work p_eff V_d per cycle [Pa]."""
    return c.p_a * c.r_c**c.k + p_eff * (c.r_c - 1) * (c.k - 1) / (1 - c.r_c ** (1 - c.k))


def cycle_angle(theta, firing_angle):
    """beta = (theta - phi) mod 4 pi, in [0, 4 pi) for any sign of the argument [rad]."""
    shifted = theta - firing_angle
    return shifted - CYCLE * ca.floor(shifted / CYCLE)


def cylinder_pressure(beta, p_eff, c: Cylinder):
    """Pressure of the ideal cycle (Eq. 8): expansion, exhaust, intake, compression [Pa]."""
    volume = cylinder_volume(beta, c)
    v_c = clearance_volume(c)
    expansion = peak_pressure(p_eff, c) * (v_c / volume) ** c.k
    compression = c.p_a * ((v_c + swept_volume(c)) / volume) ** c.k
    return ca.if_else(
        beta < math.pi,
        expansion,
        ca.if_else(beta < 3 * math.pi, c.p_a, compression),
    )


def driving_torque(beta, p_eff, c: Cylinder):
    """M_D = -(p - p_a) A dx_p/dbeta [N m]; continuous, with kinks at every TDC and BDC."""
    force = (cylinder_pressure(beta, p_eff, c) - c.p_a) * piston_area(c)
    return -force * piston_velocity_ratio(beta, c.r, c.l)
