"""Physics of the whole solver (``Simulation`` driving ``fdem_core.solver``), against theory.

Each test drives complete models through the public :class:`fdem_core.Simulation` API and
compares a measured number with a closed-form result: the dilatational wave speed of a laterally
constrained bar (with and without CIEs), stress-free rigid rotation, conservation of the
leapfrog energy, the damping ratio of stiffness-proportional damping, the series compliance of
intact CIEs, bit-identical results for any thread count, the stable time step against the
eigenvalues of the assembled stiffness, and the lumped mass.

Material: the project defaults (E = 10 GPa, nu = 0.2, rho = 2650 kg/m^3), so
c_d = sqrt((lambda + 2 mu) / rho) = 2047.7 m/s in plane strain.
"""

import hashlib
import os
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from fdem_core import (
    CohesiveParameters,
    Material,
    Simulation,
    SimulationError,
    SolverParameters,
    insert_cohesive_elements,
    make_mesh,
    mesh_disc,
    mesh_rectangle,
)

MATERIAL = Material()
E = MATERIAL.youngs_modulus
NU = MATERIAL.poisson_ratio
RHO = MATERIAL.density
REPO_ROOT = Path(__file__).resolve().parents[1]


@lru_cache(maxsize=None)
def _disc(diameter, element_size, n_sides=None):
    nodes, quads = mesh_disc(diameter, element_size, n_sides=n_sides)
    return nodes, quads


def disc_mesh(breakable, diameter=0.01, element_size=0.001, n_sides=None):
    """Quad mesh of a disc centred at the origin; with a CIE on every internal edge if breakable."""
    nodes, quads = _disc(diameter, element_size, n_sides)
    mesh = make_mesh(nodes, quads)
    return insert_cohesive_elements(mesh) if breakable else mesh


def rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def leapfrog_energy(sim):
    """The exact invariant of central differences for a linear undamped system (J/m).

    ``1/2 v_{n-1/2} M v_{n+1/2} + U(x_n)``: the mid-step kinetic energy of the ledger differs from
    it by ``dt^2/8 a M a``, an O((omega dt)^2) oscillation that does not drift.
    """
    kinetic = 0.5 * float(np.sum(sim.mass[:, None] * sim.velocity_previous * sim.velocity))
    stored = float(sim.element_strain_energy.sum() + sim.cie_state.cie_elastic_energy.sum())
    return kinetic + stored


# ------------------------------------------------------------------------------------------
# 1. P-wave speed in a laterally constrained bar
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("breakable", [False, True], ids=["unbreakable", "breakable"])
def test_p_wave_speed_in_constrained_bar(breakable):
    """A velocity step at one end of a bar with u_y = 0 everywhere travels at c_d.

    Plane strain with no lateral strain is the 1D constrained-modulus problem, so the front (its
    half-amplitude point) moves at c = sqrt(M / rho), M = lambda + 2 mu. With CIEs on every edge,
    the interfaces across the bar add a series compliance 1 / (kn0 dx) per element length:
    1 / M_eff = 1 / M + 1 / (kn0 dx), kn0 = beta E / h with h = sqrt(dx dy).
    """
    length, height, nx, ny = 0.2, 0.005, 200, 3
    dx, dy = length / nx, height / ny
    nodes, quads = mesh_rectangle(length, height, nx, ny)
    mesh = make_mesh(nodes, quads)
    modulus = MATERIAL.p_wave_modulus
    beta = 20.0
    if breakable:
        mesh = insert_cohesive_elements(mesh)
        kn0 = beta * E / np.sqrt(dx * dy)
        modulus = 1.0 / (1.0 / modulus + 1.0 / (kn0 * dx))
    sim = Simulation(mesh, MATERIAL, CohesiveParameters(penalty_factor=beta),
                     solver=SolverParameters(damping_kind="none"))
    if breakable:
        np.testing.assert_allclose(sim.kn0, kn0, rtol=1e-12)
    expected = np.sqrt(modulus / RHO)

    x = mesh.reference_position[:, 0]
    v0 = 1e-3  # m/s: strain v0 / c ~ 5e-7, linear
    sim.fix_nodes(np.arange(mesh.n_nodes), "y")
    sim.fix_nodes(np.flatnonzero(np.isclose(x, 0.0, atol=1e-9)), "x", velocity=(v0, 0.0))
    stations = (0.05, 0.15)
    station_nodes = [np.flatnonzero(np.isclose(x, s, atol=1e-9)) for s in stations]
    assert all(len(n) >= ny + 1 for n in station_nodes)

    n_steps = int(1.15 * stations[1] / expected / sim.dt) + 20
    times = np.empty(n_steps)
    speeds = np.empty((n_steps, 2))
    for k in range(n_steps):
        sim.run(1)
        times[k] = (sim.step + 0.5) * sim.dt  # sim.velocity is v_{n+1/2}
        speeds[k] = [sim.velocity[n, 0].mean() for n in station_nodes]

    arrival = []
    for j in range(2):
        v = speeds[:, j]
        i = int(np.flatnonzero(v >= 0.5 * v0)[0])
        assert i > 0, "the front reached the station before the first step"
        arrival.append(times[i - 1] + (0.5 * v0 - v[i - 1]) / (v[i] - v[i - 1])
                       * (times[i] - times[i - 1]))
    measured = (stations[1] - stations[0]) / (arrival[1] - arrival[0])
    # measured: 2041.0 m/s vs 2047.7 (unbreakable, -0.3 %)
    assert measured == pytest.approx(expected, rel=0.02)
    if breakable:
        # the interfaces' compliance is visible: 2.7 % slower than the intact bulk
        assert measured < 0.985 * MATERIAL.p_wave_speed


# ------------------------------------------------------------------------------------------
# 2. Rigid rotation
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("breakable", [False, True], ids=["unbreakable", "breakable"])
def test_rigid_rotation_is_stress_free(breakable):
    """x = R(theta) X gives no stress, no CIE separation and no damage, at once or in steps."""
    mesh = disc_mesh(breakable)
    reference = mesh.reference_position.copy()
    element_size = 0.001

    def check(sim):
        assert np.abs(sim.element_stress).max() < 1e-10 * E
        assert sim.element_strain_energy.sum() < 1e-20
        if breakable:
            st = sim.cie_state
            assert np.abs(st.point_separation).max() <= 1e-12 * element_size
            assert np.abs(st.cie_pair_force).max() < 1e-10 * E * element_size
            assert not st.point_initiated.any()
            assert np.all(st.point_damage == 0.0)

    sim = Simulation(mesh, MATERIAL)
    sim.position[:] = reference @ rotation(np.pi / 2).T
    force = sim.evaluate()
    check(sim)
    assert np.abs(force).max() < 1e-10 * E * element_size

    sim = Simulation(mesh, MATERIAL)
    for k in range(1, 1001):
        sim.position[:] = reference @ rotation(0.5 * np.pi * k / 1000).T
        sim.evaluate()
        check(sim)
    assert sim.step == 0 and np.all(sim.velocity == 0.0)


def test_cie_opening_is_objective():
    """A CIE's local separation and the bulk stress invariants do not change under rotation.

    Every element of a breakable disc is shrunk about its own centroid by 1e-6, which opens
    every CIE (twin nodes no longer coincide) and compresses every element; rotating that
    configuration rigidly by up to 90 degrees in 1000 increments must leave the local (normal,
    shear) separations and the stress invariants unchanged and damage nothing.
    """
    mesh = disc_mesh(True)
    quads = mesh.element_nodes
    reference = mesh.reference_position
    centroid = reference[quads].mean(axis=1)
    shrunk = reference.copy()
    shrink = 1e-6
    for corner in range(4):
        nodes = quads[:, corner]
        shrunk[nodes] = centroid + (1.0 - shrink) * (reference[nodes] - centroid)

    sim = Simulation(mesh, MATERIAL)
    sim.position[:] = shrunk
    sim.evaluate()
    separation0 = sim.cie_state.point_separation.copy()
    stress0 = sim.element_stress.copy()
    assert separation0[:, :, 0].min() > 0.1 * shrink * 1e-3  # every point opens
    trace0 = stress0[:, 0] + stress0[:, 1]
    det0 = stress0[:, 0] * stress0[:, 1] - stress0[:, 2] ** 2
    # round-off: coordinates of 5 mm carry ~1e-18 m, strains ~1e-15 (stress ~1e-15 E)
    length_tol, stress_tol = 1e-14 * 0.01, 1e-13 * E
    sigma_scale = np.abs(stress0).max()
    for k in range(1, 1001):
        sim.position[:] = shrunk @ rotation(0.5 * np.pi * k / 1000).T
        sim.evaluate()
        stress = sim.element_stress
        np.testing.assert_allclose(sim.cie_state.point_separation, separation0, rtol=0,
                                   atol=length_tol)
        np.testing.assert_allclose(stress[:, 0] + stress[:, 1], trace0, rtol=0,
                                   atol=stress_tol)
        np.testing.assert_allclose(stress[:, 0] * stress[:, 1] - stress[:, 2] ** 2, det0,
                                   rtol=0, atol=2.0 * sigma_scale * stress_tol)
    # the 90-degree rotation swaps xx and yy
    np.testing.assert_allclose(stress[:, [1, 0, 2]] * [1, 1, -1], stress0, rtol=0,
                               atol=stress_tol)
    assert sigma_scale > 1e-7 * E  # ... while the elements carry 1e-6 E
    assert not sim.cie_state.point_initiated.any()


# ------------------------------------------------------------------------------------------
# 3. Energy: undamped vibration, stiffness damping, rigid motion
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("breakable,safety", [(False, 0.3), (True, 0.8)],
                         ids=["unbreakable", "breakable"])
def test_undamped_vibration_conserves_energy(breakable, safety):
    """A free disc with v = eps X (breathing) and no damping conserves energy over 5000 steps.

    The leapfrog invariant is conserved to round-off; the ledger (mid-step kinetic energy)
    oscillates by about (omega_1 dt)^2 / 4 around it without drift (0.36 % for the unbreakable
    disc at the default safety factor 0.8, hence 0.3 here; 0.05 % with CIEs, whose penalty
    makes dt three times smaller).
    """
    mesh = disc_mesh(breakable)
    sim = Simulation(mesh, MATERIAL, solver=SolverParameters(damping_kind="none",
                                                             safety_factor=safety))
    sim.velocity[:] = 2.0 * mesh.reference_position  # 0.01 m/s at the rim
    sim.run(0)
    initial = sim.energy()
    kinetic0 = initial["kinetic_energy"]
    invariant0 = leapfrog_energy(sim)
    errors, invariants, stored = [], [], []
    for _ in range(50):
        sim.run(100)
        ledger = sim.energy()
        errors.append(ledger["energy_balance_error"])
        invariants.append(leapfrog_energy(sim))
        stored.append(ledger["strain_energy"] + ledger["cohesive_energy"])
    assert max(stored) > 0.3 * kinetic0  # it did vibrate
    assert ledger["damping_energy"] == 0.0
    assert np.max(np.abs(errors)) < 1e-3 * kinetic0
    assert np.max(np.abs(np.array(invariants) / invariant0 - 1.0)) < 1e-6


def test_stiffness_damping_ratio_and_ledger():
    """Stiffness-proportional damping: zeta = beta_d omega / 2 (breathing mode); the ledger.

    The radial momentum sum m v.X of the breathing disc decays as exp(-zeta omega t); the
    measured zeta (log-decrement of the peaks) must match beta_d omega / 2 with omega from the
    measured period. Kinetic plus strain energy falls, damping_energy grows, balance < 1 %.
    """
    mesh = disc_mesh(False)
    sim = Simulation(mesh, MATERIAL, solver=SolverParameters(damping_kind="stiffness"))
    reference = mesh.reference_position
    sim.velocity[:] = 2.0 * reference
    sim.run(0)
    energy0 = sim.energy()["initial_energy"]
    n_steps = 6000
    radial = np.empty(n_steps)
    damping, mechanical, balance = [], [], []
    for k in range(n_steps):
        sim.run(1)
        radial[k] = np.sum(sim.mass[:, None] * sim.velocity * reference)
        if k % 200 == 199:
            ledger = sim.energy()
            damping.append(ledger["damping_energy"])
            mechanical.append(ledger["kinetic_energy"] + ledger["strain_energy"])
            balance.append(ledger["energy_balance_error"])
    sign = np.sign(radial)
    cross = np.flatnonzero(sign[1:] != sign[:-1])
    cross_time = cross + radial[cross] / (radial[cross] - radial[cross + 1])
    omega = np.pi / (np.diff(cross_time).mean() * sim.dt)
    peaks = np.array([np.abs(radial[a:b]).max() for a, b in zip(cross[:-1], cross[1:])])
    late = np.arange(len(peaks) // 4, len(peaks))  # after the higher modes have died out
    slope = np.polyfit(late, np.log(peaks[late]), 1)[0]  # per half period, pi / omega
    zeta = -slope / np.pi
    expected = 0.5 * sim.damping_beta * omega
    # measured: zeta = 3.584e-3 vs 3.587e-3 (omega = 8.22e5 rad/s)
    assert zeta == pytest.approx(expected, rel=0.02)
    assert np.all(np.diff(damping) >= 0.0)
    assert mechanical[-1] < 0.5 * energy0
    assert damping[-1] > 0.4 * energy0
    assert np.max(np.abs(balance)) < 1e-2 * energy0


@pytest.mark.parametrize("breakable", [False, True], ids=["unbreakable", "breakable"])
def test_rigid_motion_is_not_damped(breakable):
    """Translation plus spin of a free disc: stiffness damping dissipates nothing.

    Damping acts on the Green strain rate and the CIE separation rates, which vanish in rigid
    motion; only the tiny centrifugal stretch (rho omega^2 r^2 / E ~ 1e-11) is elastic.
    """
    mesh = disc_mesh(breakable)
    sim = Simulation(mesh, MATERIAL, solver=SolverParameters(damping_kind="stiffness",
                                                             damping_coefficient=0.2))
    x, y = mesh.reference_position.T
    spin = 2.0  # rad/s
    sim.velocity[:, 0] = 0.01 - spin * y
    sim.velocity[:, 1] = -0.005 + spin * x
    momentum0 = (sim.mass[:, None] * sim.velocity).sum(axis=0)
    sim.run(5000)
    ledger = sim.energy()
    assert sim.time * spin > 1e-4  # it did turn
    assert ledger["damping_energy"] < 1e-8 * ledger["kinetic_energy"]
    assert abs(ledger["energy_balance_error"]) < 1e-8 * ledger["kinetic_energy"]
    momentum = (sim.mass[:, None] * sim.velocity).sum(axis=0)
    np.testing.assert_allclose(momentum, momentum0, rtol=0, atol=1e-12 * np.abs(momentum0).max())
    if breakable:
        assert np.all(sim.cie_state.point_damage == 0.0)


@pytest.mark.parametrize("breakable", [False, True])
def test_local_damping_books_what_it_takes(breakable):
    """Cundall's local damping stops a spinning, ringing free disc; the ledger books as
    dissipated exactly the energy the disc loses. (Booked with the velocity before each step
    alone, the damping energy exceeded the disc's energy by 6 % unbreakable, 21 % breakable.)"""
    mesh = disc_mesh(breakable, diameter=0.015, element_size=0.0025)
    sim = Simulation(mesh, MATERIAL, CohesiveParameters(tensile_strength=5e7, cohesion=1.5e8),
                     solver=SolverParameters(damping_kind="local", damping_coefficient=0.7))
    x, y = mesh.reference_position.T
    rng = np.random.default_rng(0)
    sim.velocity[:, 0] = -400.0 * y + rng.normal(0, 0.5, len(x))
    sim.velocity[:, 1] = 400.0 * x + rng.normal(0, 0.5, len(x))
    sim.run(20000)
    ledger = sim.energy()
    assert ledger["kinetic_energy"] < 1e-9 * ledger["initial_energy"]  # it has stopped
    assert ledger["damping_energy"] == pytest.approx(ledger["initial_energy"], rel=1e-4)
    assert abs(ledger["energy_balance_error"]) < 1e-4 * ledger["initial_energy"]


# ------------------------------------------------------------------------------------------
# 4. Compliance of intact CIEs
# ------------------------------------------------------------------------------------------


def _block_stiffness(breakable, beta, size=0.01, n=4, stress=1e5, n_steps=20000):
    """Stiffness (N/m per m) of a square block on a roller base under a uniform top traction."""
    nodes, quads = mesh_rectangle(size, size, n, n)
    mesh = make_mesh(nodes, quads)
    if breakable:
        mesh = insert_cohesive_elements(mesh)
    strong = CohesiveParameters(tensile_strength=1e12, cohesion=1e13, penalty_factor=beta)
    # Cundall's local damping reaches the static state fast and leaves it unchanged.
    sim = Simulation(mesh, MATERIAL, strong,
                     solver=SolverParameters(damping_kind="local", damping_coefficient=0.8))
    reference = mesh.reference_position
    bottom = np.flatnonzero(np.isclose(reference[:, 1], 0.0, atol=1e-12))
    sim.fix_nodes(bottom, "y")
    sim.fix_nodes(bottom[:1], "x")  # free lateral (Poisson) expansion: uniaxial stress
    top_elements = np.flatnonzero(np.isclose(reference[mesh.element_nodes[:, 2], 1], size,
                                             atol=1e-12))
    for e in top_elements:
        for corner in (2, 3):  # consistent nodal loads of a uniform traction
            sim.applied_force[mesh.element_nodes[e, corner], 1] -= 0.5 * stress * size / n
    load = -sim.applied_force[:, 1]
    total = load.sum()

    def face_displacement():  # work-conjugate mean displacement of the loaded face
        return -float(load @ (sim.position[:, 1] - reference[:, 1])) / total

    sim.run(n_steps - 500)
    before = face_displacement()
    sim.run(500)
    after = face_displacement()
    assert abs(after - before) < 1e-6 * abs(after), "not static yet"
    if breakable:
        assert not sim.cie_state.point_initiated.any()
    return total / after


def test_intact_cie_compliance_scales_as_inverse_penalty():
    """K_u / K_b - 1 = (n - 1) h / (H (1 - nu^2)) / beta: n - 1 interfaces in series.

    Under uniaxial stress sigma (roller base, free sides) every element is uniformly strained,
    the vertical CIEs carry nothing, and each of the n - 1 horizontal rows of CIEs opens by
    sigma / kn0 = sigma h / (beta E). With the plane-strain bulk compliance H (1 - nu^2) / E this
    gives the ratio above exactly (to geometric non-linearity, strain 1e-5).
    """
    size, n = 0.01, 4
    stiffness_u = _block_stiffness(False, 20.0, size, n)
    assert stiffness_u == pytest.approx(E / (1.0 - NU ** 2), rel=1e-4)
    h = size / n
    expected = (n - 1) * h / (size * (1.0 - NU ** 2))
    scaled = {}
    for beta in (20.0, 80.0):
        stiffness_b = _block_stiffness(True, beta, size, n)
        scaled[beta] = beta * (stiffness_u / stiffness_b - 1.0)
    # measured: 0.781239 (beta 20) and 0.781237 (beta 80) vs 0.78125
    assert scaled[20.0] == pytest.approx(scaled[80.0], rel=0.05)
    assert scaled[20.0] == pytest.approx(expected, rel=1e-3)
    assert scaled[80.0] == pytest.approx(expected, rel=1e-3)


# ------------------------------------------------------------------------------------------
# 5. Time step
# ------------------------------------------------------------------------------------------


def _assembled_omega_max(sim):
    """Largest angular frequency (rad/s) of the linearised free model: K by central differences."""
    reference = sim.position.copy()
    n = len(reference)
    perturbation = 1e-9  # m, strain 1e-6
    stiffness = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        sim.position[:] = reference
        sim.position[j // 2, j % 2] += perturbation
        plus = sim.evaluate().ravel()
        sim.position[:] = reference
        sim.position[j // 2, j % 2] -= perturbation
        minus = sim.evaluate().ravel()
        stiffness[:, j] = -(plus - minus) / (2 * perturbation)
    sim.position[:] = reference
    sim.evaluate()
    assert np.abs(stiffness - stiffness.T).max() < 1e-6 * np.abs(stiffness).max()
    mass = np.repeat(sim.mass, 2)
    scaled = 0.5 * (stiffness + stiffness.T) / np.sqrt(np.outer(mass, mass))
    return float(np.sqrt(np.linalg.eigvalsh(scaled).max()))


@pytest.mark.parametrize("breakable", [False, True], ids=["unbreakable", "breakable"])
def test_time_step_is_stable_and_meaningful(breakable):
    """dt (safety 1) lies below 2 / omega_max of the assembled system, but not far below; runs
    at dt stay bounded and runs at 3 dt blow up.

    Measured dt * omega_max / 2: 0.42 unbreakable (the contact-penalty bound counts, though no
    contact is active), 0.87 breakable (the CIE penalty governs).
    """
    mesh = disc_mesh(breakable, diameter=0.006)
    params = SolverParameters(damping_kind="none", safety_factor=1.0)
    sim = Simulation(mesh, MATERIAL, solver=params)
    critical = 2.0 / _assembled_omega_max(sim)
    assert 0.3 * critical < sim.dt <= critical

    rng = np.random.default_rng(1)
    velocity = rng.normal(0.0, 1e-3, (mesh.n_nodes, 2))  # excites every mode

    sim = Simulation(mesh, MATERIAL, solver=params)
    sim.velocity[:] = velocity
    sim.run(0)
    energy0 = leapfrog_energy(sim)
    for _ in range(10):
        sim.run(300)
        assert abs(leapfrog_energy(sim) / energy0 - 1.0) < 1e-6
    assert np.abs(sim.velocity).max() < 20 * np.abs(velocity).max()

    # Beyond the critical step of the assembled system the run blows up: just beyond it (1.2x,
    # which shows the assembled omega_max is the real limit) and at 3x the automatic step.
    for dt in (1.2 * critical, 3.0 * sim.dt):
        sim = Simulation(mesh, MATERIAL, solver=params)
        sim.velocity[:] = velocity
        sim.dt = dt
        try:
            sim.run(300)
            growth = sim.energy()["kinetic_energy"] / energy0
        except SimulationError as error:  # the driver stops a non-finite state
            assert "non-finite" in str(error)
            growth = np.inf
        assert not growth < 1e6  # grew a million-fold, or became non-finite


# ------------------------------------------------------------------------------------------
# 6. Mass
# ------------------------------------------------------------------------------------------


def test_lumped_mass_equals_density_times_area():
    """Total lumped mass is rho A for a disc polygon (both meshes) and the nodal split is exact."""
    n_sides, diameter = 24, 0.01
    area = 0.5 * n_sides * (0.5 * diameter) ** 2 * np.sin(2.0 * np.pi / n_sides)
    for breakable in (False, True):
        sim = Simulation(disc_mesh(breakable, diameter, 0.001, n_sides), MATERIAL)
        assert sim.mass.sum() == pytest.approx(RHO * area, rel=1e-12)
    # structured rectangle: corner, edge and interior nodes carry 1/4, 1/2 and 1 cell mass
    nodes, quads = mesh_rectangle(0.02, 0.01, 4, 2)
    sim = Simulation(make_mesh(nodes, quads), MATERIAL)
    cell = RHO * 0.005 * 0.005
    expected = np.full((3, 5), cell)
    expected[[0, -1], :] *= 0.5
    expected[:, [0, -1]] *= 0.5
    np.testing.assert_allclose(sim.mass, expected.ravel(), rtol=1e-12)
    assert sim.mass.sum() == pytest.approx(RHO * 0.02 * 0.01, rel=1e-12)


# ------------------------------------------------------------------------------------------
# 7. Determinism
# ------------------------------------------------------------------------------------------

_CRUSH_SCRIPT = """
import hashlib
import os
import numba
import numpy as np
import fdem_core.simulation
from fdem_core import (CohesiveParameters, ContactParameters, Material, Simulation,
                       insert_cohesive_elements, make_mesh, mesh_disc)

if os.environ.get("FDEM_TEST_WORKERS"):
    # more shares of the scheduled loops than threads: whole shares are taken by other workers
    workers = int(os.environ["FDEM_TEST_WORKERS"])
    fdem_core.simulation._scheduling_workers = lambda: workers

def crush():
    nodes, quads = mesh_disc(0.01, 0.001)
    mesh = insert_cohesive_elements(make_mesh(nodes, quads))
    sim = Simulation(mesh, Material(), CohesiveParameters(tensile_strength=2e6, cohesion=6e6),
                     ContactParameters(friction=0.5, wall_friction=0.3))
    sim.items_per_thread = 1  # use every thread, however small the model
    y = mesh.reference_position[:, 1]
    sim.add_wall((0.0, y.min()), (0.0, 1.0))
    sim.add_wall((0.0, y.max()), (0.0, -1.0), velocity=(0.0, -0.5))
    sim.run(1500)
    contacts = len(sim.contacts()["node"])
    sim.run(2500)
    digest = hashlib.sha256()
    st = sim.cie_state
    for array in (sim.position, sim.velocity, sim.velocity_previous, sim.element_stress,
                  st.point_damage, st.point_separation, st.cie_fracture_energy,
                  sim._wall_force, np.array(list(sim.energy().values()))):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest(), contacts, int((st.point_damage > 0).any(axis=1).sum()), \\
        int(sim.cie_failed.sum()), int((st.cie_released > 0).sum())

first, second = crush(), crush()
print(numba.get_num_threads(), first[0], second[0], *first[1:])
"""


@pytest.mark.slow
def test_results_are_bit_identical_for_any_thread_count():
    """A crushing run (contact, damage, failures, released CIEs) gives the same bits with 1 and
    2 Numba threads, and twice in a row; and with more shares of the scheduled loops than
    threads (fdem_core.scheduling), so that workers do other workers' whole shares, back to
    front (3 shares on 1 thread: the one thread does them all)."""
    results = {}
    for threads, workers in ((1, None), (2, None), (1, 3), (2, 5)):
        env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
        env.pop("FDEM_TEST_WORKERS", None)
        if workers is not None:
            env["FDEM_TEST_WORKERS"] = str(workers)
        env["PYTHONPATH"] = os.pathsep.join(
            [str(REPO_ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
        out = subprocess.run([sys.executable, "-c", _CRUSH_SCRIPT], env=env, cwd=REPO_ROOT,
                             capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr
        fields = out.stdout.split()
        got_threads, first, second = int(fields[0]), fields[1], fields[2]
        contacts, damaged, failed, released = map(int, fields[3:7])
        assert got_threads == threads
        assert first == second  # the same run twice
        assert contacts > 0 and damaged > 10 and failed > 0 and released > 0
        results[threads, workers] = first
    assert len(set(results.values())) == 1, results
    assert hashlib.sha256(b"").hexdigest() not in results.values()
