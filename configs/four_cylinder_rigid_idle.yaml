name: four-cylinder, rigid crankshaft, idling (no vehicle)
model: rigid                 # rigid | flexible
inertia: exact               # exact | constant
engine:
  firing_order: [1, 3, 4, 2] # or firing_angles_deg: [0, 540, 180, 360]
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
  crank_inertia: 3.0e-3      # per throw
  valvetrain_inertia: 1.0e-3
  cylinder_damping: 0.005    # c_d per throw, N m s/rad
load:
  flywheel_inertia: 0.10
  damping: 0.02              # c (rigid) or c_L (flexible)
  resisting_torque:          # idling, clutch open: accessories and friction only
    constant: 6.0            # N m
operating_point:
  mean_effective_pressure: "1 bar"
  misfire: [0, 0, 0, 0]
