# Fig. 6's inertia variation with Fig. 4's shaft: the 2-DOF model (Eqs. 4, 5) with eps = 0.24 and
# the dimensionless shaft of Fig. 4 (zeta0 = 0.05, omega0 = 1000 rad/s), so that against Fig. 4 only
# eps changes (docs/linear_analysis.md section 8). Dimensionless groups (Sec. 4):
#   eps = (m2 + m_p) r^2 / (2 I0) = 0.2400     (crank_inertia sets I0 = 1.8888e-3 kg m^2)
#   J_L = I_L / I0 = 10                         (flywheel_inertia)
#   omega0 = sqrt(k0 (I_L + I0)/(I_L I0)) = 1000 rad/s  (output_stiffness)
#   zeta0 = c0 / (2 sqrt(k0 I0)) = 0.05, no absolute damping (c_d = c_L = 0), I_V = 0
#   light load as for Fig. 4: M_R = 1 N m + 0.002 N m s * w
name: "Fig. 6 with the shaft of Fig. 4: 2-DOF model, eps = 0.24"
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
  crank_inertia: 9.0216923e-4
  valvetrain_inertia: 0.0
  cylinder_damping: 0.0
crankshaft:
  output_stiffness: 1717.1329
  output_damping_ratio: 0.05
load:
  flywheel_inertia: 0.018888462
  damping: 0.0
  resisting_torque:
    constant: 1.0
    linear: 0.002
    quadratic: 0.0
operating_point:
  mean_effective_pressure: "1 bar"
