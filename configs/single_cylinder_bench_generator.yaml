# A small single-cylinder four-stroke air-cooled engine (196 cm^3, OHV, the size of the common
# 5.5 hp industrial engines) on a test bench, driving a generator. The geometry is the engine's
# data sheet; every mass, inertia and friction number below is an estimate for an engine of this
# size, to be fitted to measurements (identify --fit KEY, docs/identification.md).
name: single cylinder bench engine, 196 cm3, generator load
model: rigid
inertia: exact
engine:
  firing_order: [1]
  bore: "67.7 mm"
  crank_radius: "27.5 mm"     # stroke 55 mm
  rod_length: "84.2 mm"
  compression_ratio: 8.5
  polytropic_index: 1.3
  ambient_pressure: "1 bar"
  piston_mass: 0.22           # estimate: piston, pin and rings of a 68 mm cast piston, 0.2-0.25 kg
  rod_mass: 0.11              # estimate: die-cast aluminium rod, 0.1-0.13 kg
  rod_cg_from_crankpin: 0.026 # estimate: about 0.3 of the rod length from the big end
  rod_inertia_cg: 1.2e-4      # estimate: below the two-point value m l_G (l - l_G) = 1.7e-4 kg m^2
  crank_inertia: 1.0e-3       # estimate: crankshaft with counterweights, 0.8-1.5e-3 kg m^2
  valvetrain_inertia: 1.0e-4  # estimate: camshaft and gear reduced to the crank (half speed)
  cylinder_damping: 0.0055    # estimate: piston, ring and bearing friction as viscous, ~1.3 bar FMEP at 3500 rpm
load:
  flywheel_inertia: 0.040     # estimate: magneto flywheel ~0.012 plus the generator rotor ~0.028 kg m^2 (0.02-0.05)
  damping: 0.001              # estimate: generator bearings and cooling fan, N m s/rad
  resisting_torque:           # generator: electrical torque rising with speed
    constant: 4.2             # N m, estimate
    linear: 0.010             # N m s/rad, estimate
operating_point:
  mean_effective_pressure: "6.5 bar"   # rated continuous output, ~3.5 kW indicated at 3500 rpm
