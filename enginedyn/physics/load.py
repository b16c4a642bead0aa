"""Resisting torque and the vehicle reduced to the crankshaft (Eqs. 9–13; docs/model.md section 4)."""

from __future__ import annotations

from typing import NamedTuple


class Vehicle(NamedTuple):
    """Vehicle data [SI]."""

    mass: object
    wheel_radius: object
    gear_ratio: object
    final_drive: object
    rolling_resistance: object
    grade: object
    drag_coefficient: object
    frontal_area: object
    air_density: object
    gravity: object
    driveline_damping: object
    transmission_inertia: object
    driveshaft_inertia: object
    wheel_inertia: object


class LoadCoefficients(NamedTuple):
    """M_R = beta0 + gamma0 w + delta0 w|w| [N m, N m s, N m s^2] and the added inertia [kg m^2]."""

    beta0: object
    gamma0: object
    delta0: object
    inertia: object


def vehicle_load(v: Vehicle) -> LoadCoefficients:
    """beta0 = (r_w/n) m g (mu_r + grade), gamma0 = c_m, delta0 = rho A c_D (r_w/n)^3 / 2,
    inertia = I_t + I_d/n_t^2 + I_w/n^2 + m r_w^2/n^2 with n = n_t n_f (Eq. 13)."""
    n = v.gear_ratio * v.final_drive
    reduction = v.wheel_radius / n
    beta0 = reduction * v.mass * v.gravity * (v.rolling_resistance + v.grade)
    delta0 = 0.5 * v.air_density * v.frontal_area * v.drag_coefficient * reduction**3
    inertia = (
        v.transmission_inertia
        + v.driveshaft_inertia / v.gear_ratio**2
        + v.wheel_inertia / n**2
        + v.mass * v.wheel_radius**2 / n**2
    )
    return LoadCoefficients(beta0, v.driveline_damping, delta0, inertia)


def resisting_torque(omega, load: LoadCoefficients):
    """M_R(w) = beta0 + gamma0 w + delta0 w |w| [N m] (Eq. 9)."""
    return load.beta0 + load.gamma0 * omega + load.delta0 * omega * abs(omega)
