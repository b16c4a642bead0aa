"""Rigid crankshaft (Eqs. 3, 6): one coordinate theta for crank, flywheel and load."""

from __future__ import annotations

import casadi as ca

from .terms import Equations, Terms


def equations(t: Terms, p_vec: ca.SX):
    """Mass diagonal M(q), generalized force f(q, v) and outputs for M v_dot = f.

    [I_V + sum_j I_E(theta - psi_j) + I_L] theta'' + 1/2 sum_j I_E'(theta - psi_j) theta'^2
        + (c + N c_d) theta' = sum_j M_D,j(theta) - M_R(theta')
    """
    n = t.structure.cylinders
    theta = ca.SX.sym("theta")
    omega = ca.SX.sym("omega")
    psi = [phi % (2 * ca.pi) for phi in t.structure.firing_angles]
    inertia = t.p["engine.valvetrain_inertia"] + t.load_inertia
    d_inertia = 0
    for j in range(n):
        i_e, di_e = t.inertia(theta - psi[j], p_vec)
        inertia += i_e
        d_inertia += di_e
    damping = t.p["load.damping"] + n * t.p["engine.cylinder_damping"]
    m_d = [t.driving_torque(j, theta) for j in range(n)]
    m_r = t.resisting_torque(omega)
    force = sum(m_d) - m_r - 0.5 * d_inertia * omega**2 - damping * omega
    accel = force / inertia
    outputs = {
        "speed": omega,
        "acceleration": accel,
        "driving_torque": sum(m_d),
        **{f"driving_torque_{j + 1}": m_d[j] for j in range(n)},
        "resisting_torque": m_r,
        "inertia": inertia,
    }
    return Equations(
        coordinate_names=["theta"], velocity_names=["omega"], internal=ca.vertcat(theta), absolute=ca.vertcat(theta),
        internal_of_absolute=ca.vertcat(theta), v=ca.vertcat(omega), mass=ca.vertcat(inertia),
        force=ca.vertcat(force), outputs=outputs, derived={},
    )
