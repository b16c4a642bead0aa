# Sommerfeld test case: one cylinder driving its load through a soft coupling.
# Shaft natural frequency sqrt(k0 (I_L + I0)/(I_L I0)) ~ 318 rad/s: the engine orders 0.5, 1
# and 2 pass through it inside the speed range, and near each resonance p_eff is not monotonic
# in the mean speed, so the branch in p_eff folds (several steady states at one p_eff).
name: single cylinder, soft coupling to the load (Sommerfeld)
model: flexible
inertia: exact
engine:
  firing_order: [1]
  bore: "80 mm"
  crank_radius: "40 mm"
  rod_length: "130 mm"
  compression_ratio: 10.0
  polytropic_index: 1.3
  piston_mass: 0.40
  rod_mass: 0.50
  rod_cg_from_crankpin: 0.04333
  rod_inertia_cg: 1.7e-3
  crank_inertia: 3.0e-3
  valvetrain_inertia: 1.0e-3
  cylinder_damping: 0.0
crankshaft:
  output_stiffness: 500.0        # k0, N m/rad
  output_damping_ratio: 0.01     # zeta0
load:
  flywheel_inertia: 0.0
  damping: 0.0
  resisting_torque:
    constant: 2.0                # N m
    linear: 0.02                 # N m s/rad
    inertia: 0.5                 # I_L, kg m^2
operating_point:
  mean_effective_pressure: "6 bar"   # three stable steady states here: 321, 618 and 856 rad/s
