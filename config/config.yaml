# Default configuration of `make run`: paired breakable/unbreakable assemblies sheared at three
# confining pressures. Every key not given here takes the package default documented in
# config.schema.yaml (meaning, unit, range, why); each choice made here says why. Not paper
# scale (config/paper.yaml is): one replicate of a small specimen, coarse meshes.
#
# Specimen: the package default gradation (Fuller curve, 5-12.5 mm, d_max / d_min = 2.5) in
# the default 0.1 m box: about 87 grains turned at random, compacted at the default compaction
# friction (0.1) to rest under 200 kPa, so the specimen is dense and load-bearing, then unloaded
# to the seating pressure. Measured (seed 1, the project's shared 2-core machine, 2026-12-25):
# 2406 quads, loose void ratio 1.51, compacted void ratio 0.26 in 3.3 M steps (14 min beside
# other work), coordination number 3.0, 5 % rattlers.
# The specimen size and the inertial number are still to be chosen from the validity studies
# (python -m analysis validity; reports/validity.md): until those have run, the friction
# angles of this default are those of a small specimen of unknown size bias.
assembly:
  # 5 elements per diameter instead of 6: a coarser mesh has fewer elements and a larger
  # stable time step (dt ~ h), so the shear needs 5/6 of the steps at about half the cost
  # per step; fracture paths follow a coarser grid of CIEs.
  elements_per_diameter: 5
biaxial:
  confining_pressures: [5.0e+5, 1.0e+6, 2.0e+6]
  inertial_number: 5.0e-3
  # 10 % axial strain instead of 15 %: the last third of the shear costs a third of the steps;
  # 10 % still leaves the residual window (analysis.residual_window, 2 %) well past the peak.
  final_axial_strain: 0.10
  snapshot_axial_strains: [0.0, 0.02, 0.05, 0.1]
