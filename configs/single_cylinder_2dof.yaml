# The paper's two-degree-of-freedom model (Eqs. 4, 5): one throw coupled to its load by the
# output shaft k0. Geometry of one cylinder of the in-line four; a flywheel and an explicit
# resisting torque in place of the vehicle.
name: single cylinder, flexible output shaft (2-DOF model)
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
  crank_inertia: 3.0e-3
  valvetrain_inertia: 1.0e-3
  cylinder_damping: 0.005
crankshaft:
  output_stiffness: "0.01 MN*m/rad"
  output_damping_ratio: 0.01
load:
  flywheel_inertia: 0.25
  damping: 0.01
  resisting_torque:
    constant: 2.0        # N m
    linear: 0.02         # N m s/rad
    quadratic: 0.0
operating_point:
  mean_effective_pressure: "4 bar"
