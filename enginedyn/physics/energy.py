"""The cycle energy balance (Eq. 19): mean driving torque against the mean resisting torque.

Over one steady cycle the work of the gas torques equals what the dampers and the load take.
At uniform rotation ``omega`` the mean resisting torque is
``constant + linear omega + quadratic omega |omega|`` with ``constant = beta0``, ``linear =
gamma0 + c + N c_d`` (load, load damper, throw dampers) and ``quadratic = delta0``; the mean
driving torque is ``sum_j p_eff (1 - m_j) V_d / (4 pi)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cycle import CYCLE


@dataclass(frozen=True)
class EnergyBalance:
    """Mean torques of one engine at uniform rotation [N m, N m s/rad, N m s^2/rad^2]."""

    p_eff: float  # mean effective pressure [Pa] (or a CasADi symbol)
    swept_volume: float  # V_d [m^3]
    misfire: np.ndarray  # level m_j of every cylinder
    constant: float  # beta0 [N m]
    linear: float  # gamma0 + c + N c_d [N m s/rad]
    quadratic: float  # delta0 [N m s^2/rad^2]

    @property
    def cylinder_drive(self) -> np.ndarray:
        """Mean driving torque of every cylinder, ``p_eff (1 - m_j) V_d / (4 pi)`` [N m]."""
        return self.p_eff * (1.0 - np.asarray(self.misfire, dtype=float)) * self.swept_volume / CYCLE

    @property
    def firing(self) -> float:
        """The number of firing cylinders, ``sum_j (1 - m_j)``."""
        return float(np.sum(1.0 - np.asarray(self.misfire, dtype=float)))

    @property
    def drive(self):
        """Mean driving torque of the engine [N m] (a CasADi expression for a symbolic ``p_eff``)."""
        return self.p_eff * self.swept_volume * self.firing / CYCLE

    def resisting(self, omega):
        """Mean resisting torque at uniform rotation ``omega`` [rad/s] [N m] (``omega`` may be symbolic)."""
        return self.constant + self.linear * omega + self.quadratic * omega * abs(omega)

    @property
    def minimum_p_eff(self) -> float:
        """The p_eff [Pa] at which the mean drive just equals the constant load torque."""
        return CYCLE * self.constant / (self.swept_volume * self.firing) if self.firing > 0 else math.inf

    def speed(self) -> float | None:
        """The positive speed [rad/s] at which drive and resistance balance; None if there is none
        (the drive does not exceed the constant load torque, or nothing absorbs power)."""
        a, b, c = self.quadratic, self.linear, self.constant - self.drive
        if c >= 0 or (a == 0 and b == 0):
            return None
        return float(-c / b if a == 0 else (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a))

    def balancing_constant(self, omega: float) -> float:
        """The constant load torque beta0 [N m] with which the balance holds at ``omega`` [rad/s]."""
        return self.drive - self.linear * omega - self.quadratic * omega * abs(omega)


@dataclass(frozen=True)
class CycleWork:
    """The energy balance of one periodic cycle [J]: kinetic and spring energy return to their start,
    so the indicated work equals the work taken by the load plus the energy the dampers dissipate.

    At uniform rotation it reduces to Eq. 19 times 4 pi (:class:`EnergyBalance`); on an orbit
    the fluctuation adds to the damper and load terms.
    """

    indicated: float  # integral of the gas torques over their throw angles, p_eff V_d sum_j (1 - m_j) exactly
    load: float  # integral of M_R over the load angle
    dissipated: float  # integral of the damper powers over time

    @property
    def closure(self) -> float:
        """``(indicated - load - dissipated) / |indicated|``: zero on an exact periodic orbit."""
        return (self.indicated - self.load - self.dissipated) / abs(self.indicated) if self.indicated else math.nan
