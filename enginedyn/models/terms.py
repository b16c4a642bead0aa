"""Symbolic building blocks shared by the models: geometry, inertia, gas and load torques."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..physics import cycle, kinematics, load
from .parameters import RESISTING_TORQUE_KEYS, VEHICLE_KEYS, Structure


@dataclass(frozen=True)
class Equations:
    """Equations of motion ``M(q) v_dot = f(q, v)`` of a model in its internal coordinates.

    ``internal`` are the SX symbols the expressions use (e.g. relative angles);
    ``internal_of_absolute`` expresses them in the ``absolute`` angle symbols.
    """

    coordinate_names: list
    velocity_names: list
    internal: ca.SX
    absolute: ca.SX
    internal_of_absolute: ca.SX
    v: ca.SX
    mass: ca.SX
    force: ca.SX
    outputs: dict
    derived: dict


@dataclass(frozen=True)
class Terms:
    """Physics of one engine structure, expressed in the SX parameter symbols ``p``."""

    structure: Structure
    p: dict  # dotted key -> SX symbol
    throw: kinematics.SliderCrank
    cylinder: cycle.Cylinder
    load: load.LoadCoefficients
    load_inertia: ca.SX  # I_L [kg m^2]
    inertia_fn: ca.Function  # (alpha, p) -> (I_E, I_E') of one throw

    @property
    def I0(self):
        return kinematics.mean_inertia(self.throw)

    def inertia(self, alpha, p_vec):
        """(I_E(alpha), I_E'(alpha)) of one throw; constant inertia gives (I0, 0)."""
        i_e, di_e = self.inertia_fn(alpha, p_vec)
        return i_e, di_e

    def driving_torque(self, j: int, theta_j):
        """M_D of cylinder j (0-based) at throw angle ``theta_j`` with its misfire level [N m]."""
        phi = self.structure.firing_angles[j]
        p_eff = self.p["operating_point.mean_effective_pressure"] * (1 - self.p[f"operating_point.misfire.{j + 1}"])
        return cycle.driving_torque(cycle.cycle_angle(theta_j, phi), p_eff, self.cylinder)

    def resisting_torque(self, omega):
        return load.resisting_torque(omega, self.load)

    def derived(self) -> dict:
        """Named derived quantities (SX in p) reported by ``EngineModel.derived``."""
        return {
            "mean_inertia": self.I0,
            "inertia_variation": kinematics.inertia_variation(self.throw),
            "swept_volume": cycle.swept_volume(self.cylinder),
            "peak_pressure": cycle.peak_pressure(self.p["operating_point.mean_effective_pressure"], self.cylinder),
            "load_constant": self.load.beta0,
            "load_linear": self.load.gamma0,
            "load_quadratic": self.load.delta0,
            "load_inertia": self.load_inertia,
        }


def build_terms(structure: Structure, p: dict, p_vec: ca.SX) -> Terms:
    """Physics objects of ``structure`` in the symbols ``p`` (``p_vec`` is their vertcat)."""
    e = lambda k: p[f"engine.{k}"]  # noqa: E731
    throw = kinematics.slider_crank_of(e)
    cyl = cycle.cylinder_of(e)
    if structure.load == "vehicle":
        coeffs = load.vehicle_load(load.Vehicle(*(p[f"load.vehicle.{k}"] for k in VEHICLE_KEYS)))
    elif structure.load == "resisting_torque":
        coeffs = load.LoadCoefficients(*(p[f"load.resisting_torque.{k}"] for k in RESISTING_TORQUE_KEYS))
    else:
        coeffs = load.LoadCoefficients(0, 0, 0, 0)
    load_inertia = p["load.flywheel_inertia"] + coeffs.inertia

    alpha = ca.SX.sym("alpha")
    if structure.inertia == "exact":
        i_e, di_e = kinematics.equivalent_inertia_with_derivative(alpha, throw)
    else:
        i_e, di_e = kinematics.mean_inertia(throw), ca.SX(0)
    inertia_fn = ca.Function("I_E", [alpha, p_vec], [i_e, di_e], ["alpha", "p"], ["I_E", "dI_E"])
    return Terms(structure, p, throw, cyl, coeffs, load_inertia, inertia_fn)
