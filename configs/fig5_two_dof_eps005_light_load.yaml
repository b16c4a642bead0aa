# Fig. 5 at the paper's rho_hat = 0.05: the Fig. 4 system (configs/fig4_two_dof_eps005.yaml, the
# same engine, shaft and flywheel) with a lighter load, chosen so that rho_hat = 0.05 turns it and
# three stable motions coexist there (docs/validation.md, Fig. 5). rho_hat = 2 M_D/(eps^2 I0 omega0^2)
# = 0.2824 per bar (docs/linear_analysis.md section 10), so rho_hat = 0.05 is p_eff = 0.177 bar, a mean
# driving torque of 0.566 N m: less than Fig. 4's constant 1 N m alone. Here M_R = 0.00136 N m s * w,
# no constant part: the rigid-rotation speed at 0.177 bar is 416 rad/s, and the vibration of the
# superharmonic resonances of orders 3.5 and 4 (286-312 and 251-262 rad/s) takes the rest, with a
# fold pair each around 0.177 bar.
name: "Fig. 5 at rho_hat = 0.05: 2-DOF model, eps = 0.05, light load"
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
    constant: 0.0
    linear: 0.00136
    quadratic: 0.0
operating_point:
  mean_effective_pressure: "0.177 bar"
