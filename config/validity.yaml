# Validity studies of the biaxial test (python -m analysis validity --help; Snakefile targets
# validity_size, validity_rate, validity_mesh, validity_boundary and validity). Every run starts
# from base_config (a path relative to this file's folder), then `overrides` (configuration
# keys, dotted or nested), then the study's own setting. Keys given here at the top level apply
# to every study; a study's own keys win; command-line flags win over both.
base_config: config.yaml
overrides: {}
# Replicate assemblies per ladder level (seeds assembly.seed + r) and sigma_3 of every run (Pa).
replicates: 3
confining_pressure: 1.0e+6
studies:
  # Grain counts N: the box sides scale as sqrt(N / N_base) at the base gradation (with equal
  # grains, assembly.n_particles = N as well).
  size:
    levels: [50, 100, 200, 400]
    kinds: [unbreakable]
  # Inertial numbers I; the verdict compares the two lowest.
  rate:
    levels: [4.0e-3, 1.0e-3, 2.5e-4]
    kinds: [unbreakable, breakable]
  # Elements per particle diameter; the verdict compares the two finest.
  mesh:
    levels: [4, 6, 8]
    kinds: [unbreakable]
  # Rigid lateral walls against the membrane; the membrane's share of the axial force is
  # compared against membrane_share_limit.
  boundary:
    levels: [rigid, flexible]
    kinds: [unbreakable]
    membrane_share_limit: 0.05
