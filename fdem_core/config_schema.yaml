# JSON Schema (draft 2020-12), written in YAML, for the configuration of every fdem_core command.
#
# One vocabulary for the workflow and every command. SI units, no unit suffixes.
# Every key carries a `description` (meaning, unit, allowed range), a `type`, its limits and a
# `default`. The numeric defaults are the project's own: the seed paper's parameter
# tables did not survive, so each value was chosen empirically, as the paper itself did.
# `additionalProperties: false` at every level, so a misspelt key is refused instead of ignored.
# Cross-field rules that JSON Schema cannot express (e.g. T < c / tan(phi)) are checked in
# fdem_core/config.py after validation; they are listed in the descriptions too.
$schema: https://json-schema.org/draft/2020-12/schema
title: fdem-lab run configuration
description: >-
  Configuration of a 2D combined finite-discrete element (FDEM) run: material, cohesive interface
  elements, contact, assembly generation, biaxial and single-particle crushing protocols, solver
  and analysis. Any subset of keys may be given; the rest take these defaults.
type: object
additionalProperties: false
required: [material, cohesive, contact, assembly, biaxial, crushing, solver, analysis]
properties:

  material:
    description: Bulk (intact grain) material, isotropic linear elastic, plane strain.
    type: object
    additionalProperties: false
    required: [density, youngs_modulus, poisson_ratio]
    properties:
      density:
        description: >-
          Mass density of the grain material rho. Unit: kg/m^3. Range: > 0. Project default 2650
          (granite/limestone), chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 2650.0
      youngs_modulus:
        description: >-
          Young's modulus E of the grain material. Unit: Pa. Range: > 0. Project default 1e10
          (10 GPa, softer than real rock at 30-70 GPa, a documented FDEM compromise for run time:
          the stable time step scales with 1/sqrt(E)), chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 1.0e+10
      poisson_ratio:
        description: >-
          Poisson's ratio nu of the grain material (plane strain). Unit: 1. Range: -1 < nu < 0.5.
          Project default 0.2 (rock), chosen empirically.
        type: number
        exclusiveMinimum: -1
        exclusiveMaximum: 0.5
        default: 0.2

  cohesive:
    description: >-
      Zero-thickness 4-node cohesive interface elements (CIEs) inserted on every internal edge of
      a breakable particle: penalty elasticity, Mohr-Coulomb initiation with a tension cut-off,
      linear softening. Cross-field rule: tensile_strength < cohesion / tan(friction_angle).
    type: object
    additionalProperties: false
    required: [tensile_strength, cohesion, friction_angle, fracture_energy_mode_1,
               fracture_energy_mode_2, penalty_factor, mixed_mode, release_fraction]
    properties:
      tensile_strength:
        description: >-
          Tensile strength T of an intact CIE (normal traction at initiation in pure opening).
          Unit: Pa. Range: > 0 and below cohesion / tan(friction_angle) (the tension cut-off must
          lie inside the Mohr-Coulomb envelope). Project default 5e6 (crushing strength of cm-size
          rock grains is a few MPa to tens of MPa), chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 5.0e+6
      cohesion:
        description: >-
          Cohesion c of the Mohr-Coulomb initiation criterion |ts| >= c - tn tan(phi_c) (tension
          positive). Unit: Pa. Range: > 0. Project default 1.5e7 (about 3 x tensile strength),
          chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 1.5e+7
      friction_angle:
        description: >-
          Internal friction angle phi_c of the Mohr-Coulomb initiation criterion. Unit: degree.
          Range: 0 <= phi_c < 90. Project default 30 (intact rock), chosen empirically.
        type: number
        minimum: 0
        exclusiveMaximum: 90
        default: 30.0
      fracture_energy_mode_1:
        description: >-
          Mode I (opening) fracture energy GI: energy dissipated per unit crack area when a CIE
          fails in pure opening. Unit: J/m^2. Range: > 0. Project default 20, chosen
          empirically.
        type: number
        exclusiveMinimum: 0
        default: 20.0
      fracture_energy_mode_2:
        description: >-
          Mode II (sliding) fracture energy GII: energy dissipated per unit crack area when a CIE
          fails in pure shear. Unit: J/m^2. Range: > 0. Project default 100 (GII several times
          GI), chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 100.0
      penalty_factor:
        description: >-
          Penalty factor beta of the CIE elastic stiffness: kn0 = beta E / h, ks0 = beta G / h
          with h the local element size. Larger beta means less artificial compliance but a
          smaller stable time step (dt ~ h / (c_d sqrt(1 + 1.27 beta))). Unit: 1. Range: > 0.
          Project default 20 (artificial compliance about 5 % of an element), chosen
          empirically.
        type: number
        exclusiveMinimum: 0
        default: 20.0
      mixed_mode:
        description: Mixed-mode fracture energy Gc(B) as a function of the mode ratio B.
        type: object
        additionalProperties: false
        required: [law, exponent]
        properties:
          law:
            description: >-
              Mixed-mode law. `bk`: Benzeggagh-Kenane, Gc = GI + (GII - GI) B^eta. `power`: power
              law, (GI_part / GI)^eta + (GII_part / GII)^eta = 1. Allowed: bk | power. Project
              default bk.
            type: string
            enum: [bk, power]
            default: bk
          exponent:
            description: >-
              Exponent eta of the mixed-mode law (Benzeggagh-Kenane eta, or the power-law
              exponent). Unit: 1. Range: > 0. Project default 2.0 (within the 1-2.5 range
              usually fitted for Benzeggagh-Kenane), chosen empirically.
            type: number
            exclusiveMinimum: 0
            default: 2.0
      release_fraction:
        description: >-
          The faces of a failed CIE (damage D = 1) stay matched, keeping the penalty stiffness
          kn0 in compression and Coulomb friction, until their relative sliding or opening
          exceeds this fraction of the CIE length; beyond that they become ordinary contact
          surfaces. Unit: 1 (fraction of the CIE length). Range: 0 < value <= 1. Project
          default 0.5, chosen empirically.
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.5

  contact:
    description: >-
      Node-to-segment penalty contact between all surfaces (particle boundaries, rigid walls, the
      membrane, faces of failed CIEs). Penalties per unit contact length, kn = alpha_n E / h and
      kt = alpha_t E / h, so results do not depend on how finely a surface is meshed.
    type: object
    additionalProperties: false
    required: [normal_penalty_factor, tangential_penalty_factor, friction, wall_friction,
               damping_ratio]
    properties:
      normal_penalty_factor:
        description: >-
          Normal penalty factor alpha_n: normal contact stiffness per unit contact length
          kn = alpha_n E / h (Pa/m), h the local element size. Unit: 1. Range: > 0. Project
          default 2 (penetration stays far below an element size at the default stresses; a
          stiffer penalty only costs time step), chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 2.0
      tangential_penalty_factor:
        description: >-
          Tangential penalty factor alpha_t: tangential spring stiffness per unit contact length
          kt = alpha_t E / h (Pa/m). Unit: 1. Range: > 0. Project default 1, chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 1.0
      friction:
        description: >-
          Coulomb friction coefficient mu between particles and fragments (also the friction of
          the matched faces of failed CIEs). Unit: 1. Range: >= 0. Project default 0.5 (rock on
          rock), chosen empirically.
        type: number
        minimum: 0
        default: 0.5
      wall_friction:
        description: >-
          Coulomb friction coefficient between particles and the rigid walls or platens during
          the tests. Unit: 1. Range: >= 0. Project default 0.0 (lubricated platens), chosen
          empirically.
        type: number
        minimum: 0
        default: 0.0
      damping_ratio:
        description: >-
          Viscous dashpot on the contact normal, as a fraction of the critical damping of the
          contact spring. Acts on the normal approach rate only. Unit: 1. Range: 0 <= value <= 1.
          Project default 0.2, chosen empirically.
        type: number
        minimum: 0
        maximum: 1
        default: 0.2

  assembly:
    description: >-
      Generation of the loose assembly (grains cut from a power tessellation of a rectangular
      box, turned at random and scaled into their cells), its quad meshing, compaction by four
      servo-controlled rigid walls to a load-bearing packing and unloading to a seating
      pressure. Cross-field rules: seating_pressure <= 0.01 x the
      lowest biaxial confining pressure, and seating_pressure < compaction_pressure.
    type: object
    additionalProperties: false
    required: [width, height, n_particles, orientation, gradation, lloyd_iterations,
               elements_per_diameter, seed, replicates, target_void_ratio, compaction_pressure, compaction_friction, seating_pressure]
    properties:
      width:
        description: >-
          Width of the rectangular generation box (before compaction). Unit: m. Range: > 0.
          Project default 0.1, chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 0.1
      height:
        description: >-
          Height of the rectangular generation box (before compaction). Unit: m. Range: > 0.
          Project default 0.1, chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 0.1
      n_particles:
        description: >-
          Number of grains. Without a gradation: that many equal grains fill the box. With a
          gradation the number of grains follows from the box area and the gradation (the box
          area times the loose solid fraction, over the mean grain area of the gradation's number
          distribution); a value given beside a gradation is a consistency check: it must agree
          with that number within 5 %, else the request is refused before anything runs, naming
          both (use a box that holds the count: the error message gives its size). Unit: 1.
          Range: integer >= 1, or null. Project default null (the count follows from the box and
          the gradation).
        type: [integer, "null"]
        minimum: 1
        default: null
      orientation:
        description: >-
          How the grains are cut from the power (Voronoi) tessellation of the box. `random`:
          every grain is its cell turned by an independent uniform random angle and scaled to
          the largest size that fits its cell (at most its target size), so neighbours do not
          face each other with parallel edges; the loose cloud has a solid fraction of 0.40
          (void ratio 1.5) and is compacted into a granular packing. `cell`: the cell shrunk in
          place and turned by at most 20 degrees, which keeps the tessellation's parallel facing
          edges and compacts into a jointed block mass (a jigsaw); kept only as a reference for
          the fabric diagnostics, not for tests of granular behaviour. Allowed: random | cell.
          Project default random.
        type: string
        enum: [random, cell]
        default: random
      gradation:
        description: >-
          Particle size distribution (equivalent diameters, by mass passing) of the generated
          grains; the number of grains follows from it and the box. null means no gradation:
          `n_particles` equal grains. Cross-field rules: d_min < d_max; for `table`, `sizes`
          and `passing` are required, of equal length (>= 2), sizes strictly increasing within
          [d_min, d_max], passing non-decreasing and ending at 1. The assembly files record the
          achieved d10, d50, d90, size spread and number of grains beside the requested d10,
          d50, d90. Project default a Fuller curve (exponent 0.5) from 5 to 12.5 mm
          (d_max / d_min = 2.5): graded rockfill scaled down, about 90 grains in the default box.
        type: [object, "null"]
        default: {d_min: 0.005, d_max: 0.0125, curve: fuller, exponent: 0.5, sizes: null,
                  passing: null}
        additionalProperties: false
        required: [d_min, d_max, curve, exponent, sizes, passing]
        properties:
          d_min:
            description: >-
              Smallest equivalent particle diameter. Unit: m. Range: > 0, < d_max. Project
              default 0.005.
            type: number
            exclusiveMinimum: 0
            default: 0.005
          d_max:
            description: >-
              Largest equivalent particle diameter. Unit: m. Range: > d_min. Project default
              0.0125.
            type: number
            exclusiveMinimum: 0
            default: 0.0125
          curve:
            description: >-
              Shape of the cumulative mass fraction passing P(d) between d_min and d_max.
              `uniform`: P linear in d. `fuller`: Fuller curve truncated at d_min,
              P = (d^n - d_min^n) / (d_max^n - d_min^n) with n = `exponent`. `table`: piecewise
              linear through the points (`sizes`, `passing`). Allowed: uniform | fuller | table.
              Project default fuller.
            type: string
            enum: [uniform, fuller, table]
            default: fuller
          exponent:
            description: >-
              Fuller exponent n (used by `curve: fuller` only). Unit: 1. Range: > 0. Project
              default 0.5 (Fuller-Thompson maximum density curve).
            type: number
            exclusiveMinimum: 0
            default: 0.5
          sizes:
            description: >-
              Sieve sizes of the tabulated curve (used by `curve: table` only), strictly
              increasing, within [d_min, d_max]. Unit: m. Range: each > 0; null when unused.
            type: [array, "null"]
            items:
              type: number
              exclusiveMinimum: 0
            default: null
          passing:
            description: >-
              Cumulative mass fraction passing each of `sizes` (used by `curve: table` only),
              non-decreasing, last value 1. Unit: 1. Range: each in [0, 1]; null when unused.
            type: [array, "null"]
            items:
              type: number
              minimum: 0
              maximum: 1
            default: null
      lloyd_iterations:
        description: >-
          Lloyd relaxation sweeps of the Voronoi seed points before the cells are shrunk (each
          moves every seed to its cell's centroid, making the cells rounder and more even in
          size; with a gradation it narrows the size spread). Unit: 1. Range: integer >= 0.
          Project default 0 (cells as the graded seeds give them).
        type: integer
        minimum: 0
        default: 0
      elements_per_diameter:
        description: >-
          Mesh density of the assembly particles: particle equivalent diameter over the target
          quad edge length. Unit: 1. Range: integer >= 2. Project default 6 (coarse, for speed;
          realistic breakage patterns want >= 8, the paper-scale configuration 10-12), chosen
          empirically.
        type: integer
        minimum: 2
        default: 6
      seed:
        description: >-
          Seed of the random generator for the assembly geometry; replicate r uses seed + r.
          Unit: 1. Range: integer >= 0. Project default 1.
        type: integer
        minimum: 0
        default: 1
      replicates:
        description: >-
          Number of independent assemblies (different seeds) per confining pressure and
          assembly kind. Unit: 1. Range: integer >= 1. Project default 1.
        type: integer
        minimum: 1
        default: 1
      target_void_ratio:
        description: >-
          Optional void ratio e = (A - A_solid) / A_solid (A the area inside the walls) at which
          compaction stops. null (the default) compacts the assembly until it is at rest under
          the compaction pressure (every wall within 2 % of it, kinetic energy below 1e-4 of the
          stored elastic energy), which always gives a load-bearing packing, then unloads it to
          the seating pressure. With a value the walls stop at that void ratio, the particles
          are brought to rest and walls carrying more than the seating pressure back off; if the
          assembly comes to rest under the compaction pressure above the target, the
          inter-particle friction is lowered step by step (the usual DEM technique) until it
          gets there. A target looser than the packing jams at the compaction friction gives a
          packing that does not carry the seating pressure: the compacted file records
          `load_bearing` = 0 and the command says so. Unit: 1. Range: > 0 and below the loose
          assembly's void ratio, or null. Project default null.
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      compaction_pressure:
        description: >-
          Largest wall pressure applied by the servo-controlled walls during compaction. Unit: Pa.
          Range: > 0 and > seating_pressure. Project default 2e5, chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 2.0e+5
      compaction_friction:
        description: >-
          Particle-particle friction coefficient used during compaction only (low, to reach a
          dense packing). Unit: 1. Range: >= 0. Project default 0.1, chosen empirically.
        type: number
        minimum: 0
        default: 0.1
      seating_pressure:
        description: >-
          Pressure to which the compacted assembly is unloaded before its geometry becomes the
          stress-free reference configuration (so no large contact overlaps are carried into
          it). Unit: Pa. Range: > 0 and <= 0.01 x the lowest biaxial confining pressure.
          Project default 5e3, chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 5.0e+3

  biaxial:
    description: >-
      Biaxial (plane strain) test of the breakable and the unbreakable assembly: isotropic
      consolidation to each confining pressure, then strain-controlled axial compression between
      rigid platens while the confining pressure is held on the lateral boundary.
    type: object
    additionalProperties: false
    required: [confining_pressures, final_axial_strain, inertial_number, lateral,
               snapshot_axial_strains, ramp_axial_strain, quasi_static_kinetic_ratio,
               quasi_static_unbalanced_ratio]
    properties:
      confining_pressures:
        description: >-
          Grid of confining pressures sigma_3, one biaxial test per value and assembly kind.
          Unit: Pa. Range: at least one value, each > 0, no duplicates. Project default
          [5e5, 1e6, 2e6] (default run: from little to heavy breakage; 0.25-4 MPa for the paper
          configuration), chosen empirically.
        type: array
        minItems: 1
        uniqueItems: true
        items:
          type: number
          exclusiveMinimum: 0
        default: [5.0e+5, 1.0e+6, 2.0e+6]
      final_axial_strain:
        description: >-
          Axial strain (H0 - H) / H0 at which shearing stops. Unit: 1. Range: 0 < value <= 0.5
          (beyond half the height the sample is a thin layer between the platens, no longer a
          biaxial test). Project default 0.15 (past peak, into the residual state), chosen
          empirically.
        type: number
        exclusiveMinimum: 0
        maximum: 0.5
        default: 0.15
      inertial_number:
        description: >-
          Inertial number I = (axial strain rate) d50 sqrt(rho / sigma_3), which sets the platen
          speed; quasi-static for I << 1. Unit: 1. Range: 0 < I <= 0.1. Project default 5e-3
          (default run, a speed compromise; 1e-3 for the paper configuration), chosen
          empirically.
        type: number
        exclusiveMinimum: 0
        maximum: 0.1
        default: 5.0e-3
      lateral:
        description: >-
          Lateral confinement. `rigid`: servo-controlled rigid walls, sigma_3 = wall force / H.
          `flexible`: a membrane (chain of nodes loaded by sigma_3 normal to each segment, in
          contact with the particles). Allowed: rigid | flexible. Project default rigid.
        type: string
        enum: [rigid, flexible]
        default: rigid
      snapshot_axial_strains:
        description: >-
          Axial strains at which full snapshots (node positions, element stresses, CIE damage,
          fragments, contact network) are stored. Unit: 1. Range: strictly increasing, each in
          [0, final_axial_strain]. Project default [0, 0.02, 0.05, 0.1, 0.15].
        type: array
        uniqueItems: true
        items:
          type: number
          minimum: 0
          exclusiveMaximum: 1
        default: [0.0, 0.02, 0.05, 0.1, 0.15]
      ramp_axial_strain:
        description: >-
          Axial strain over which the top platen's speed ramps up linearly from 0 to the full
          speed of `inertial_number` at the start of shear (the speed is stepped every 100
          steps), so that the platen does not strike the consolidated sample with a velocity
          jump and send a stress wave through it. The ramp lasts 2 x ramp_axial_strain / (axial
          strain rate) and the platen lags the full-speed motion by ramp_axial_strain x H0
          after it; snapshots and the final strain are still reached exactly. 0 moves at the
          full speed from the first step. Unit: 1 (axial strain). Range: 0 <= value <
          final_axial_strain. Project default 0.002: 6e-4 s at the default rate and 1 MPa,
          about a dozen elastic wave transits of the default 0.1 m sample (sqrt(E / rho) =
          1.9 km/s), and well before the peak (2-4 % axial strain).
        type: number
        minimum: 0
        exclusiveMaximum: 0.5
        default: 0.002
      quasi_static_kinetic_ratio:
        description: >-
          Quasi-static criterion, kinetic part: a run is flagged quasi-static (run file
          attribute and summary variable `quasi_static`) only if the median of its records'
          kinetic_energy_ratio (kinetic over stored elastic energy) past the platen's ramp is
          below this value. Unit: 1. Range: > 0. Project default 1: even a perfectly
          quasi-static shear moves the grains with the platens' affine field (v = strain rate
          x height above the bottom), whose kinetic energy per unit area, (1 - n) rho (strain
          rate x H)^2 / 6, is of order (1 - n) (E / sigma_3) I^2 (H / d50)^2 / 6 of the
          stored energy (about sigma^2 / E per unit area, growing with sigma_1^2 as q rises):
          at the defaults (E / sigma_3 = 0.5-2e4, I = 5e-3, H / d50 = 7) 0.5-2 at the start
          of shear and a few tenths past the peak, so a median below 1 is what the imposed
          motion allows and a median above it says that inertia, not the skeleton's
          stiffness, holds the energy (a shock, rattling, a collapsing sample). The affine
          share scales with I^2: lower the limit for slower runs.
        type: number
        exclusiveMinimum: 0
        default: 1.0
      quasi_static_unbalanced_ratio:
        description: >-
          Quasi-static criterion, force part: a run is flagged quasi-static only if the median
          of its records' unbalanced_force_ratio (mean out-of-balance nodal force over mean
          contact normal force) past the platen's ramp is below this value. Unit: 1. Range:
          > 0. Project default 0.01, the usual static-equilibrium bound of DEM biaxial and
          triaxial tests (out-of-balance forces within 1 % of the contact forces).
        type: number
        exclusiveMinimum: 0
        default: 0.01

  crushing:
    description: >-
      Single-particle crushing test: one particle between two rigid platens, the top platen
      moving at constant speed. Used to calibrate the cohesive parameters. Cross-field rule:
      final_displacement < diameter.
    type: object
    additionalProperties: false
    required: [shape, diameter, n_sides, elements_per_diameter, final_displacement,
               inertial_number]
    properties:
      shape:
        description: >-
          Particle shape. `disc`: a circular disc; `polygon`: a regular polygon with `n_sides`
          sides inscribed in a circle of `diameter`; `assembly_particle`: a particle taken from a
          generated assembly (see `assembly`). Allowed: disc | polygon | assembly_particle.
          Project default disc.
        type: string
        enum: [disc, polygon, assembly_particle]
        default: disc
      diameter:
        description: >-
          Particle (equivalent) diameter d. Unit: m. Range: > 0. Project default 0.015 (middle of
          the 10-20 mm default size range), chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 0.015
      n_sides:
        description: >-
          Number of sides of the regular polygon (used by `shape: polygon` only). Unit: 1.
          Range: integer >= 3. Project default 8.
        type: integer
        minimum: 3
        default: 8
      elements_per_diameter:
        description: >-
          Mesh density of the particle: diameter over the target quad edge length. Unit: 1.
          Range: integer >= 2. Project default 8 (the least that gives realistic breakage
          patterns), chosen empirically.
        type: integer
        minimum: 2
        default: 8
      final_displacement:
        description: >-
          Platen displacement (closing of the platen gap) at which the test stops. Unit: m.
          Range: > 0 and < diameter. Project default 0.0015 (10 % of the default diameter),
          chosen empirically.
        type: number
        exclusiveMinimum: 0
        default: 0.0015
      inertial_number:
        description: >-
          Inertial number I = (strain rate) d sqrt(rho / T), strain rate = platen speed / d,
          with the tensile strength T as stress scale; it sets the platen speed. Unit: 1. Range: 0 < I <= 0.1. Project
          default 5e-3, chosen empirically.
        type: number
        exclusiveMinimum: 0
        maximum: 0.1
        default: 5.0e-3

  solver:
    description: Explicit central-difference time integration with lumped masses.
    type: object
    additionalProperties: false
    required: [safety_factor, hourglass_coefficient, damping, record_every, checkpoint_every,
               threads]
    properties:
      safety_factor:
        description: >-
          Time step as a fraction of the smallest stable step (bulk element, cohesive penalty and
          contact penalty limits). Unit: 1. Range: 0 < value <= 1. Project default 0.8, chosen
          empirically.
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.8
      hourglass_coefficient:
        description: >-
          Hourglass stabilisation coefficient of the one-point-integrated quad, as a fraction of
          the stiffness that the hourglass modes would have in a fully integrated element.
          Unit: 1. Range: 0 <= value <= 1. Project default 0.667 (2/3), chosen empirically.
        type: number
        minimum: 0
        maximum: 1
        default: 0.667
      damping:
        description: >-
          Numerical damping. Every damping term's dissipation goes into the energy ledger, and
          the kind used is stated in the outputs.
        type: object
        additionalProperties: false
        required: [kind, coefficient]
        properties:
          kind:
            description: >-
              `stiffness`: stiffness-proportional damping in bulk elements and CIEs, acting on
              deformation rates only, so rigid motion of grains is not resisted. `local`:
              Cundall-type local non-viscous damping of nodal forces. `none`: no numerical
              damping (the contact dashpot, contact.damping_ratio, still acts). Allowed:
              stiffness | local | none. Project default stiffness.
            type: string
            enum: [stiffness, local, none]
            default: stiffness
          coefficient:
            description: >-
              For `stiffness`: fraction of critical damping at the highest element frequency.
              For `local`: Cundall's alpha. Ignored for `none`. Unit: 1. Range: 0 <= value <= 1
              for `stiffness`, 0 <= alpha < 1 for `local`. Project default 0.05, chosen
              empirically.
            type: number
            minimum: 0
            maximum: 1
            default: 0.05
      record_every:
        description: >-
          Interval between time-series records. Unit: time steps. Range: integer >= 1. Project
          default 200.
        type: integer
        minimum: 1
        default: 200
      checkpoint_every:
        description: >-
          Interval between restart checkpoints; 0 disables checkpoints. Unit: time steps.
          Range: integer >= 0. Project default 20000.
        type: integer
        minimum: 0
        default: 20000
      threads:
        description: >-
          Number of Numba threads for the time-step driver; null keeps Numba's default
          (NUMBA_NUM_THREADS, else all cores). Results are bit-identical whatever the count.
          Unit: 1. Range: integer >= 1, or null. Project default null.
        type: [integer, "null"]
        minimum: 1
        default: null

  analysis:
    description: Post-processing of the run files (metrics, force chains, breakage).
    type: object
    additionalProperties: false
    required: [force_chain_angle, sieves, residual_window, dilatancy_window, axial_strain_step,
               peak_window, residual_dilatancy_tolerance]
    properties:
      force_chain_angle:
        description: >-
          Force chains (Peters et al. 2005): largest angle between a particle's major principal
          stress direction and the branch vector to a neighbour in the chain. Unit: degree.
          Range: 0 < value <= 90. Project default 45.
        type: number
        exclusiveMinimum: 0
        maximum: 90
        default: 45.0
      sieves:
        description: >-
          Sieve sizes for the particle size distribution and the breakage indices (Hardin's Br,
          Marsal's Bg), strictly increasing. Unit: m. Range: at least 2 values, each > 0.
          Project default a series from 1 mm to 25 mm, finer in the 10-20 mm range of the
          default particles.
        type: array
        minItems: 2
        uniqueItems: true
        items:
          type: number
          exclusiveMinimum: 0
        default: [0.001, 0.002, 0.004, 0.005, 0.0063, 0.008, 0.01, 0.0112, 0.0125, 0.014,
                  0.016, 0.018, 0.02, 0.0224, 0.025]
      residual_window:
        description: >-
          Window of axial strain at the end of the test over which the residual friction angle
          is averaged. Unit: 1 (axial strain). Range: 0 < value <= biaxial.final_axial_strain.
          Project default 0.02. The residual friction angle is reported only where the sample
          deforms at constant volume over this window (see residual_dilatancy_tolerance).
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.02
      dilatancy_window:
        description: >-
          Window of axial strain over which the dilatancy angle is evaluated as a slope,
          sin(psi) = -d(eps_v) / (2 d(eps_a) - d(eps_v)). Unit: 1 (axial strain). Range:
          0 < value <= biaxial.final_axial_strain. Project default 0.01.
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.01
      axial_strain_step:
        description: >-
          Spacing of the common axial-strain grid onto which `combine` interpolates every run
          (results/biaxial.nc). Unit: 1 (axial strain). Range: 0 < value <=
          biaxial.final_axial_strain. Project default 0.0005 (301 points to 15 %).
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.0005
      peak_window:
        description: >-
          Window of axial strain of the moving mean whose largest value is the peak deviatoric
          stress and the peak friction angle (trapezoidal in axial strain, windows starting or
          ending at a record; the axial strain at the peak is the middle of the best window),
          so that a single record caught in a stick-slip spike does not set the peak. Averaging
          a smooth peak of curvature q'' lowers it by about q'' x window^2 / 24. 0 takes the
          largest single record. Unit: 1 (axial strain). Range: 0 <= value < 1. Project
          default 0.0025: wide enough to span several records and stick-slip events, small
          against the 2-4 % axial strain to the peak of the default runs (a bias of about
          3e-4 q_peak for a peak as curved as q_p (e / e_p) exp(1 - e / e_p) at e_p = 3 %).
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.0025
      residual_dilatancy_tolerance:
        description: >-
          The residual friction angle is reported only where the residual state is reached:
          where the dilatancy angle of the least-squares slope of volumetric against axial
          strain over the residual_window is within plus or minus this value; otherwise it is
          NaN and the summary variable residual_reached is 0. Unit: degree. Range: > 0 and
          <= 90. Project default 3 (a volumetric slope of about 0.1: deformation at nearly
          constant volume, the critical state's signature, within the scatter of a small
          sample's volume change over a short window).
        type: number
        exclusiveMinimum: 0
        maximum: 90
        default: 3.0
