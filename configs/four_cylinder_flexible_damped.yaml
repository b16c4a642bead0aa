name: four-cylinder, flexible crankshaft damped as a real one (zeta0 = zeta1 = 0.05)
model: flexible
inertia: exact
engine:
  firing_order: [1, 3, 4, 2]
  bore: 0.080
  crank_radius: 0.040
  rod_length: 0.130
  compression_ratio: 10.0
  polytropic_index: 1.3
  ambient_pressure: 1.0e5
  piston_mass: 0.40
  rod_mass: 0.50
  rod_cg_from_crankpin: 0.04333
  rod_inertia_cg: 1.7e-3
  crank_inertia: 3.0e-3
  valvetrain_inertia: 1.0e-3
  cylinder_damping: 0.005
crankshaft:
  throw_stiffness: 3.0e5       # k1, N m/rad
  throw_damping_ratio: 0.05    # zeta1: first torsional mode damped 1.9 % (docs/validation.md, Fig. 9)
  output_stiffness: 1.0e5      # k0, N m/rad
  output_damping_ratio: 0.05   # zeta0
load:
  flywheel_inertia: 0.10
  damping: 0.02
  vehicle:
    mass: 1275
    wheel_radius: 0.30
    gear_ratio: 1.29
    final_drive: 4.1
    rolling_resistance: 0.013
    grade: 0.0
    drag_coefficient: 0.32
    frontal_area: 2.1
    air_density: 1.2
    driveline_damping: 0.05
    transmission_inertia: 0.01
    driveshaft_inertia: 0.01
    wheel_inertia: 3.6
operating_point:
  mean_effective_pressure: 8.0e5
  misfire: [0, 0, 0, 0]
