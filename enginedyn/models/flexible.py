"""Torsionally flexible crankshaft (Eqs. 4, 5, 7): throws theta_1..theta_N and load psi.

Throw j: [I_E(theta_j - psi_j) + delta_j1 I_V] theta_j'' + 1/2 I_E'(.) theta_j'^2 + c_d theta_j'
    + sum_neighbours [c1 (theta_j' - theta_i') + k1 (theta_j - theta_i)]
    + delta_jN [c0 (theta_N' - psi') + k0 (theta_N - psi)] = M_D,j(theta_j)
Load: I_L psi'' + c0 (psi' - theta_N') + c_L psi' + k0 (psi - theta_N) = -M_R(psi')
"""

from __future__ import annotations

import casadi as ca

from .terms import Equations, Terms


def _coupling(t: Terms, kind: str, stiffness_key: str, reference_key: str = ""):
    """(stiffness, damping) of a shaft section; a damping ratio gives c = 2 zeta sqrt(k_ref I0) with
    the mean throw inertia I0 and k_ref the stiffness ``reference_key`` (default: the section's own)."""
    k = t.p[f"crankshaft.{stiffness_key}"]
    value = t.p[f"crankshaft.{kind}"]
    k_ref = t.p[f"crankshaft.{reference_key or stiffness_key}"]
    c = 2 * value * ca.sqrt(k_ref * t.I0) if kind.endswith("_ratio") else value
    return k, c


def equations(t: Terms, p_vec: ca.SX):
    """Equations of motion, as in :func:`rigid.equations`.

    They are written in the relative angles ``z_j = theta_j - psi`` and the load angle, so that
    the spring forces use differences of small numbers (exact to rounding even after many
    revolutions); :class:`Equations` maps them to the absolute angles.
    """
    s = t.structure
    n = s.cylinders
    z = ca.SX.sym("z", n)
    omega = ca.SX.sym("omega", n)
    psi_l = ca.SX.sym("psi")
    omega_l = ca.SX.sym("omega_L")
    theta = psi_l + z
    k0, c0 = _coupling(t, s.output_damping, "output_stiffness")
    k1, c1 = _coupling(t, s.throw_damping, "throw_stiffness", s.throw_damping_reference) if n > 1 else (0, 0)
    c_d = t.p["engine.cylinder_damping"]

    masses, forces, m_d = [], [], []
    for j in range(n):
        crank_offset = s.firing_angles[j] % (2 * ca.pi)
        i_e, di_e = t.inertia(theta[j] - crank_offset, p_vec)
        m_j = i_e + (t.p["engine.valvetrain_inertia"] if j == 0 else 0)
        torque = t.driving_torque(j, theta[j])
        m_d.append(torque)
        f_j = torque - 0.5 * di_e * omega[j] ** 2 - c_d * omega[j]
        for i in (j - 1, j + 1):
            if 0 <= i < n:
                f_j -= c1 * (omega[j] - omega[i]) + k1 * (z[j] - z[i])
        if j == n - 1:
            f_j -= c0 * (omega[j] - omega_l) + k0 * z[j]
        masses.append(m_j)
        forces.append(f_j)
    m_r = t.resisting_torque(omega_l)
    f_l = -c0 * (omega_l - omega[n - 1]) - t.p["load.damping"] * omega_l - -k0 * z[n - 1] - m_r
    masses.append(t.load_inertia)
    forces.append(f_l)
    mass = ca.vertcat(*masses)
    force = ca.vertcat(*forces)
    accel = force / mass

    outputs = {"speed": omega_l}
    for j in range(n):
        outputs[f"speed_{j + 1}"] = omega[j]
    outputs["speed_load"] = omega_l
    for j in range(n - 1):
        outputs[f"twist_{j + 1}_{j + 2}"] = z[j] - z[j + 1]
    outputs[f"twist_{n}_load"] = z[n - 1]
    for j in range(n):
        outputs[f"acceleration_{j + 1}"] = accel[j]
    outputs["acceleration_load"] = accel[n]
    outputs["driving_torque"] = sum(m_d)
    for j in range(n):
        outputs[f"driving_torque_{j + 1}"] = m_d[j]
    outputs["resisting_torque"] = m_r
    q_names = [f"theta_{j + 1}" for j in range(n)] + ["psi"]
    v_names = [f"omega_{j + 1}" for j in range(n)] + ["omega_L"]
    derived = {"output_damping": c0, "throw_damping": c1}
    theta_abs = ca.SX.sym("theta", n)
    return Equations(
        coordinate_names=q_names, velocity_names=v_names,
        internal=ca.vertcat(z, psi_l), absolute=ca.vertcat(theta_abs, psi_l),
        internal_of_absolute=ca.vertcat(theta_abs - psi_l, psi_l),
        v=ca.vertcat(omega, omega_l), mass=mass, force=force, outputs=outputs, derived=derived,
    )
