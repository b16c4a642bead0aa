# Fig. 4 of the paper (Sec. 5.1): the 2-DOF model (Eqs. 4, 5) with eps = 0.05. The paper does not
# print its parameter values; these are ours, chosen so that the Sec. 4 analysis applies (small
# twist) and documented in docs/linear_analysis.md. Dimensionless groups (Sec. 4):
#   eps = (m2 + m_p) r^2 / (2 I0) = 0.0500     (crank_inertia sets I0 = 9.0665e-3 kg m^2)
#   J_L = I_L / I0 = 10                         (flywheel_inertia)
#   omega0 = sqrt(k0 (I_L + I0)/(I_L I0)) = 1000 rad/s  (output_stiffness)
#   zeta0 = c0 / (2 sqrt(k0 I0)) = 0.05, no absolute damping (c_d = c_L = 0), I_V = 0
#   light load: M_R = 1 N m + 0.002 N m s * w (3 N m at omega0, p_eff = 0.94 bar by Eq. 19)
name: "Fig. 4: 2-DOF model, eps = 0.05"
model: flexible
inertia: exact
engine:
  firing_order: [1]
  bore: "80 mm"
  crank_radius: "40 mm"
  rod_length: "130 mm"
  compression_ratio: 10.0
  polytropic_index: 1.3
  ambient_pressure: "1 bar"
  piston_mass: 0.40
  rod_mass: 0.50
  rod_cg_from_crankpin: 0.04333
  rod_inertia_cg: 1.7e-3
  crank_inertia: 8.0797846e-3
  valvetrain_inertia: 0.0
  cylinder_damping: 0.0
crankshaft:
  output_stiffness: 8242.2378
  output_damping_ratio: 0.05
load:
  flywheel_inertia: 0.090664615
  damping: 0.0
  resisting_torque:
    constant: 1.0
    linear: 0.002
    quadratic: 0.0
operating_point:
  mean_effective_pressure: "1 bar"
