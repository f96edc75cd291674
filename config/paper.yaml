# Paper-scale configuration: for a workstation or, better, a SLURM cluster
# (config/profiles/slurm). Every key not given takes the package default (config.schema.yaml).
#
#   .venv/bin/snakemake --workflow-profile config/profiles/slurm --configfile config/paper.yaml
#
# Size: a 0.3 m x 0.3 m box of grains from 8 to 30 mm (Fuller curve), turned at random: 220
# grains (seed 1) at 10 elements per diameter, 18,417 quads. (The size a converged answer needs
# is for the sample-size study of reports/validity.md to say; this box is not yet chosen by it.)
# Expected run time, from the explicit cost estimate (steps ~ 5.4 eps (d/h) sqrt(E/sigma_3)
# / (I s) for the breakable runs) at the core's measured 3e6 bulk element-steps/s on 2 threads:
# about 1e7 steps and 30 hours per breakable test at sigma_3 = 1 MPa (60 h at 0.25 MPa, 15 h at
# 4 MPa; the unbreakable twins take about a third of that). 5 pressures x 3 replicates x 2
# assemblies = 30 biaxial jobs, some 600 core-hours in all. A job stopped by the cluster's time
# limit keeps its checkpoint (solver.checkpoint_every) and resumes on the next workflow run.
assembly:
  width: 0.3
  height: 0.3
  gradation:
    d_min: 0.008
    d_max: 0.03
    curve: fuller
    exponent: 0.5
  elements_per_diameter: 10
  replicates: 3
  # at most 1 % of the lowest confining pressure
  seating_pressure: 2.5e+3
biaxial:
  confining_pressures: [2.5e+5, 5.0e+5, 1.0e+6, 2.0e+6, 4.0e+6]
  inertial_number: 1.0e-3
solver:
  threads: 4
  checkpoint_every: 200000
analysis:
  sieves: [0.001, 0.002, 0.004, 0.005, 0.0063, 0.008, 0.01, 0.0125, 0.016, 0.02, 0.025,
           0.0315, 0.04]
