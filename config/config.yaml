# Default configuration of `make run` (DESIGN §9): paired breakable/unbreakable assemblies sheared
# at three confining pressures, sized so that the whole workflow (generate -> compact -> pair ->
# 6 biaxial runs -> combine) finishes in about 20 minutes on a 2-core machine, every run within
# its health checks, and still shows the breakable/unbreakable difference. Every key not given
# here takes the package default documented in config.schema.yaml (meaning, unit, range, why).
# Not paper scale (config/paper.yaml is): one replicate of a small assembly, coarse meshes.
# Measured (2026-12-15, the project's shared 2-core machine): `make run` from a fresh clone,
# creating the environment, in 13.2 min (the workflow itself 12.3 min) while the test suite ran
# beside it; an earlier run of the six biaxial jobs with more work beside them took 32.6 min,
# the jobs getting 15-70 % of a core (benchmarks/*.tsv, mean_load), 960 CPU-seconds in all. Peak q at 0.5 / 1 / 2 MPa: breakable 6.1 / 10.1 / 12.4 MPa (104 / 440 / 487 CIEs
# broken), unbreakable 6.7 / 27.6 / 37.7 MPa; energy-balance error below 1.3 % of the work.
assembly:
  # 24 Voronoi grains (about 20 mm) in the default 0.1 m box instead of the package default 40:
  # the cost of a run grows with the number of elements, and the 40-grain assembly at 6
  # elements per diameter needed about 7 min per unbreakable run alone (lead's measurement,
  # 1287 quads). Fewer grains make a less representative volume; enough to see the trend.
  n_particles: 24
  # 5 elements per diameter instead of 6: a coarser mesh has fewer elements and a larger
  # stable time step (dt ~ h), so the shear needs 5/6 of the steps at about half the cost
  # per step; fracture paths follow a coarser grid of CIEs.
  elements_per_diameter: 5
biaxial:
  # DESIGN §9's pressures at its inertial number (the package default I = 5e-3).
  confining_pressures: [5.0e+5, 1.0e+6, 2.0e+6]
  inertial_number: 5.0e-3
  # 10 % axial strain instead of DESIGN's 15 %: peak q comes at 2-4 % in these assemblies, and
  # the last third of the shear costs a third of the steps; 10 % still leaves the residual
  # window (analysis.residual_window, 2 %) well past the peak.
  final_axial_strain: 0.10
  snapshot_axial_strains: [0.0, 0.02, 0.05, 0.1]
