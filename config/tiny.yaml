# Tiny configuration for the tests: the whole workflow in a few minutes on 2 cores.
# About 15 graded grains (8-16 mm, Fuller) turned at random in a 60 mm box at 4 elements per
# diameter, compacted to a load-bearing packing; two confining pressures, 2 % axial strain.
# Grains are made weaker than the default (T = 3 MPa, c = 9 MPa) so that the breakable runs
# break CIEs within that strain; the pressures stay below T. Not for science: far too few
# particles for a representative volume.
assembly:
  width: 0.06
  height: 0.06
  gradation: {d_min: 0.008, d_max: 0.016, curve: fuller, exponent: 0.5}
  elements_per_diameter: 4
  replicates: 1
cohesive:
  tensile_strength: 3.0e+6
  cohesion: 9.0e+6
biaxial:
  confining_pressures: [5.0e+5, 1.0e+6]
  final_axial_strain: 0.02
  inertial_number: 5.0e-3
  snapshot_axial_strains: [0.0, 0.01, 0.02]
solver:
  checkpoint_every: 2000
analysis:
  residual_window: 0.005
  dilatancy_window: 0.005
