# The soft-coupling Sommerfeld case with half its shaft damping (zeta0 = 0.005): period doubling.
# Near a mean speed of four times the shaft frequency (4 x 318 rad/s, p_eff ~ 8.5 bar) the gas
# torque's stiffness dM_D/dtheta, periodic over the 720 deg cycle, pumps the shaft mode at a
# quarter of the engine speed (principal parametric resonance of the cycle's first harmonic):
# a Floquet multiplier passes -1 at 8.483 bar and comes back at 8.700 bar, and in between the
# orbit is unstable to a motion that repeats every two cycles (`enginedyn sweep ... --start
# '8 bar' --stop '9.5 bar'` reports both period doublings). With the base config's zeta0 = 0.01
# the unstable range is narrower: 8.511-8.689 bar.
name: single cylinder, soft coupling, zeta0 = 0.005 (period doubling)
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
  output_damping_ratio: 0.005    # zeta0
load:
  flywheel_inertia: 0.0
  damping: 0.0
  resisting_torque:
    constant: 2.0                # N m
    linear: 0.02                 # N m s/rad
    inertia: 0.5                 # I_L, kg m^2
operating_point:
  mean_effective_pressure: "6 bar"   # three stable steady states here: 321, 618 and 856 rad/s
