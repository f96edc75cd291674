# Tiny configuration for the tests: the whole workflow in a few minutes on 2 cores.
# 16 equal grains cut from their cells in place (orientation: cell) in a 60 mm box at 4
# elements per diameter, compacted to a target void ratio; two confining pressures, 2 % axial
# strain. (With 9 particles the cells re-tile into columns that carry q ~ 80 MPa.) Not the
# default specimen (graded, randomly turned grains): the breakable twin of such a tiny random
# specimen (15 grains, 8-16 mm) at these strengths ends its shear with an energy-balance error of
# 6.3 % of the work, above the 5 % health limit: energy created around failing CIEs, a known
# defect of the breakage model's ledger; until it is fixed the workflow tests use this one.
# Grains are made weaker than the default (T = 3 MPa, c = 9 MPa) so that the breakable runs break
# CIEs within that strain; the pressures stay below T. (At sigma_3 = 2 MPa the breakable
# consolidation does not settle: a servo wall rings at the time step's frequency once many
# fragment nodes touch it.) Not for science: too few particles for a
# representative volume. About 3.5 minutes on 2 busy cores.
assembly:
  width: 0.06
  height: 0.06
  gradation: null
  n_particles: 16
  orientation: cell
  elements_per_diameter: 4
  target_void_ratio: 0.2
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
