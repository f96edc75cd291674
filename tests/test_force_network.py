"""Tests of the force-network analysis (analysis.force_network) on hand-built run datasets.

The synthetic runs are grids of square "particles" of one element each, touching their
neighbours; every particle pair in contact is written as two node-to-face contacts (unequal
shares of the pair's force, with the slave and master chosen either way round), so the particle
level quantities also exercise the aggregation of contacts into pairs.
"""

import math

import numpy as np
import pytest
import xarray as xr

from analysis.force_network import (NETWORK_VARIABLES, SnapshotContacts, chain_links,
                                    element_areas_and_centroids, fabric_anisotropy,
                                    force_chains, network_statistics, particle_pairs,
                                    particle_stress, principal_stresses, snapshot_contacts,
                                    snapshot_network, strong_network)
from fdem_core.config import load_config

SIDE = 0.01  # m, edge of a square particle
HEAVY = 5.0e6  # Pa, major principal stress of a heavily loaded particle
LIGHT = 0.5e6  # Pa


def stress_components(major, minor, angle_deg):
    """(xx, yy, xy) of the tensor with principal values major, minor and the major axis at
    angle_deg from x."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    rotation = np.array([[c, -s], [s, c]])
    tensor = rotation @ np.diag([major, minor]) @ rotation.T
    return tensor[0, 0], tensor[1, 1], tensor[0, 1]


def squares(centres, side=SIDE):
    """Node positions and counter-clockwise quads of one square element per centre."""
    centres = np.asarray(centres, dtype=float)
    offsets = 0.5 * side * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    nodes = (centres[:, None, :] + offsets[None]).reshape(-1, 2)
    quads = np.arange(4 * len(centres)).reshape(-1, 4)
    return nodes, quads


def contact_rows(centres, pairs):
    """Node-to-face contacts of the given particle pairs (p, q, normal force, tangential force):
    two per pair, with 30 % and 70 % of the force, the first with q as master."""
    rows = []
    for p, q, fn, ft in pairs:
        for share, slave, master in ((0.3, p, q), (0.7, q, p)):
            branch = np.asarray(centres[slave], float) - np.asarray(centres[master], float)
            n = branch / np.linalg.norm(branch)
            point = 0.5 * (np.asarray(centres[slave]) + np.asarray(centres[master]))
            # ft is the tangential force along t = n turned +90 deg in the frame from p to q;
            # the contact's own frame points from master to slave (see particle_pairs).
            rows.append((slave, master, point[0], point[1], n[0], n[1], share * fn, share * ft))
    return rows


def make_run(centres, stresses, pairs, extra_contacts=(), cie_particle=None, cie_damage=None,
             node_positions=None, strains=None):
    """A run-file-like dataset.

    Parameters
    ----------
    centres : (n, 2) square centres, m.
    stresses : list over snapshots of (n, 3) element stresses (Pa) - or one (n, 3) array.
    pairs : list over snapshots of lists of (p, q, fn, ft) - or one list.
    extra_contacts : raw contact rows added to every snapshot.
    cie_particle, cie_damage : breakable runs, (n_cie,) and (n_snapshot, n_cie).
    """
    centres = np.asarray(centres, dtype=float)
    stresses = np.asarray(stresses, dtype=float)
    if stresses.ndim == 2:
        stresses = stresses[None]
        pairs = [pairs]
    n_snapshot = len(stresses)
    nodes, quads = squares(centres)
    rows = [contact_rows(centres, snapshot_pairs) + list(extra_contacts)
            for snapshot_pairs in pairs]
    flat = [row for snapshot_rows in rows for row in snapshot_rows]
    columns = np.array(flat, dtype=float).reshape(-1, 8)
    if node_positions is None:
        node_positions = np.repeat(nodes[None], n_snapshot, axis=0)
    strains = np.linspace(0.0, 0.01 * (n_snapshot - 1), n_snapshot) if strains is None else strains
    data = {
        "element_nodes": (("element", "corner"), quads),
        "element_particle": (("element",), np.arange(len(centres))),
        "particle_diameter": (("particle",), np.full(len(centres), SIDE)),
        "node_position": (("snapshot", "node", "xy"), node_positions),
        "element_stress": (("snapshot", "element", "component"), stresses),
        "snapshot_is_peak": (("snapshot",), np.zeros(n_snapshot, dtype=np.int64)),
        "contact_count": (("snapshot",), np.array([len(r) for r in rows], dtype=np.int64),
                          {"sample_dimension": "contact"}),
    }
    for k, name in enumerate(("body_a", "body_b", "x", "y", "nx", "ny", "normal_force",
                              "tangential_force")):
        values = columns[:, k].astype(np.int64) if name.startswith("body") else columns[:, k]
        data[f"contact_{name}"] = (("contact",), values)
    if cie_particle is not None:
        data["cie_particle"] = (("cie",), np.asarray(cie_particle, dtype=np.int64))
        data["cie_damage"] = (("snapshot", "cie"), np.asarray(cie_damage, dtype=float))
    return xr.Dataset(data, coords={"snapshot_axial_strain": (
        "snapshot", strains, {"units": "1", "long_name": "axial strain of the snapshot"})})


def grid(n_cols, n_rows):
    """Centres of an n_cols x n_rows grid of touching squares (row-major, from bottom left) and
    the index of (column, row)."""
    centres = [(SIDE * (i + 0.5), SIDE * (j + 0.5)) for j in range(n_rows) for i in range(n_cols)]
    return np.array(centres), (lambda i, j: j * n_cols + i)


def grid_pairs(n_cols, n_rows, index, force=lambda p, q: 100.0):
    pairs = []
    for j in range(n_rows):
        for i in range(n_cols):
            if i + 1 < n_cols:
                pairs.append((index(i, j), index(i + 1, j), force(index(i, j), index(i + 1, j)),
                              0.0))
            if j + 1 < n_rows:
                pairs.append((index(i, j), index(i, j + 1), force(index(i, j), index(i, j + 1)),
                              0.0))
    return pairs


def light_stresses(n, seed=0):
    """Lightly loaded particles: major stress below LIGHT, any direction."""
    rng = np.random.default_rng(seed)
    return np.array([stress_components(LIGHT * rng.uniform(0.5, 1.0),
                                       LIGHT * rng.uniform(0.0, 0.4), rng.uniform(0, 180))
                     for _ in range(n)])


CONFIG = load_config()


# --------------------------------------------------------------------------- contacts
def test_snapshot_contacts_slices_the_ragged_array():
    centres, index = grid(3, 1)
    pairs = [[(0, 1, 10.0, 1.0)], [], [(0, 1, 20.0, 0.0), (1, 2, 30.0, -3.0)]]
    stresses = np.zeros((3, 3, 3))
    run = make_run(centres, stresses, pairs)
    assert run["contact_count"].values.tolist() == [2, 0, 4]
    assert len(snapshot_contacts(run, 1)) == 0
    last = snapshot_contacts(run, 2)
    assert isinstance(last, SnapshotContacts)
    np.testing.assert_allclose(last.normal_force, [6.0, 14.0, 9.0, 21.0])
    assert last.body_a.tolist() == [0, 1, 1, 2] and last.body_b.tolist() == [1, 0, 2, 1]
    np.testing.assert_allclose(snapshot_contacts(run, -1).tangential_force,
                               last.tangential_force)
    with pytest.raises(ValueError, match="snapshot"):
        snapshot_contacts(run, 3)


def test_particle_pairs_aggregate_contacts_and_drop_walls_self_and_unloaded():
    n_particle = 3
    contacts = SnapshotContacts(
        # (slave 0, master 1) and (slave 1, master 0) on one face; a self contact of
        # fragments of particle 2; a wall; a membrane body (3 = n_particle); an unloaded pair.
        body_a=np.array([0, 1, 2, 0, 1, 2]), body_b=np.array([1, 0, 2, -2, 3, 0]),
        x=np.zeros(6), y=np.zeros(6),
        nx=np.array([-1.0, 1.0, 0.0, 1.0, 1.0, 0.0]), ny=np.array([0.0, 0.0, 1.0, 0.0, 0.0, 1.0]),
        normal_force=np.array([3.0, 5.0, 7.0, 9.0, 11.0, 0.0]),
        tangential_force=np.array([1.0, 2.0, 0.5, 0.5, 0.5, 0.0]))
    pairs = particle_pairs(contacts, n_particle)
    assert len(pairs) == 1
    assert (pairs.particle_a[0], pairs.particle_b[0]) == (0, 1)
    np.testing.assert_allclose(pairs.normal[0], [1.0, 0.0])  # from particle 0 towards 1
    assert pairs.normal_force[0] == pytest.approx(8.0)
    # Force on 1 from the first contact: -(3 n_10 + 1 t_10) = 3 n_01 + 1 t_01; the second is
    # 5 n_01 + 2 t_01 directly.
    assert pairs.tangential_force[0] == pytest.approx(3.0)
    assert pairs.n_contacts[0] == 2


def test_pair_normal_is_the_direction_of_the_resultant_normal_force():
    contacts = SnapshotContacts(
        body_a=np.array([1, 1]), body_b=np.array([0, 0]), x=np.zeros(2), y=np.zeros(2),
        nx=np.array([1.0, 0.0]), ny=np.array([0.0, 1.0]), normal_force=np.array([3.0, 4.0]),
        tangential_force=np.zeros(2))
    pairs = particle_pairs(contacts, 2)
    np.testing.assert_allclose(pairs.normal[0], [0.6, 0.8])
    # Resultant (3, 4): all of it normal, magnitude 5.
    assert pairs.normal_force[0] == pytest.approx(5.0)
    assert pairs.tangential_force[0] == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- particle stress
def test_element_area_and_centroid_of_a_quad():
    nodes = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 3.0]])  # a right trapezoid
    area, centroid = element_areas_and_centroids(nodes, np.array([[0, 1, 2, 3]]))
    assert area[0] == pytest.approx(4.0)
    # Rectangle 2 x 1 (centroid (1, 0.5), area 2) plus triangle (0,1),(2,1),(0,3) (area 2,
    # centroid (2/3, 5/3)).
    np.testing.assert_allclose(centroid[0], [(1.0 * 2 + 2 / 3 * 2) / 4, (0.5 * 2 + 5 / 3 * 2) / 4])


def test_particle_stress_of_a_uniformly_stressed_particle_equals_the_element_stress():
    # Particle 0: four distorted quads around an interior node; particle 1: one square.
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [1.3, 0.8], [2.0, 1.0],
                      [0.0, 2.0], [1.0, 2.0], [2.0, 2.0],
                      [3.0, 0.0], [4.0, 0.0], [4.0, 1.0], [3.0, 1.0]]) * 0.01
    quads = np.array([[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8, 7], [9, 10, 11, 12]])
    uniform = stress_components(3.0e6, 1.0e6, 30.0)
    stress_1 = stress_components(2.0e6, -0.5e6, 100.0)
    element_stress = np.array([uniform] * 4 + [stress_1])
    stress, centroid, area = particle_stress(nodes, quads, [0, 0, 0, 0, 1], element_stress, 2)
    expected = np.array([[uniform[0], uniform[2]], [uniform[2], uniform[1]]])
    np.testing.assert_allclose(stress[0], expected, rtol=1e-12)
    np.testing.assert_allclose(area, [4e-4, 1e-4], rtol=1e-12)
    np.testing.assert_allclose(centroid[0], [0.01, 0.01], rtol=1e-12)  # the square's centre
    major, minor, direction = principal_stresses(stress)
    np.testing.assert_allclose([major[0], minor[0]], [3.0e6, 1.0e6], rtol=1e-12)
    assert abs(direction[0] @ [math.cos(math.radians(30)), math.sin(math.radians(30))]) == (
        pytest.approx(1.0))
    np.testing.assert_allclose([major[1], minor[1]], [2.0e6, -0.5e6], rtol=1e-12)


def test_particle_stress_is_area_weighted_with_current_areas():
    # Two elements of one particle, areas 1 and 3 (cm^2) after stretching the second.
    nodes = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [4, 0], [4, 1]], dtype=float) * 0.01
    quads = np.array([[0, 1, 2, 3], [1, 4, 5, 2]])
    element_stress = np.array([[4.0e6, 0.0, 1.0e6], [0.0, 8.0e6, -1.0e6]])
    stress, centroid, _ = particle_stress(nodes, quads, [0, 0], element_stress, 1)
    np.testing.assert_allclose(stress[0], [[1.0e6, -0.5e6], [-0.5e6, 6.0e6]], rtol=1e-12)
    np.testing.assert_allclose(centroid[0], [(0.5 * 1 + 2.5 * 3) / 4 * 0.01, 0.005])


# --------------------------------------------------------------------------- force chains
def line_of_five_run(direction_deg=90.0):
    """3 x 5 grid; the middle column is heavily loaded with its major axis at direction_deg."""
    centres, index = grid(3, 5)
    stresses = light_stresses(15)
    heavy = [index(1, j) for j in range(5)]
    for k, p in enumerate(heavy):
        stresses[p] = stress_components(HEAVY * (1.0 + 0.05 * k), 0.2 * HEAVY, direction_deg)
    return make_run(centres, stresses, grid_pairs(3, 5, index)), heavy


def test_line_of_five_aligned_heavy_particles_is_one_chain_of_five():
    run, heavy = line_of_five_run()
    network = snapshot_network(run, 0, 45.0)
    assert sorted(np.flatnonzero(network.chain == 0).tolist()) == sorted(heavy)
    assert np.sum(network.chain >= 0) == 5 and network.chain.max() == 0
    assert np.count_nonzero(network.links) == 4  # the four vertical links of the column
    stats = network_statistics(run, CONFIG)
    assert stats["n_force_chains"].item() == 1
    assert stats["mean_chain_length"].item() == 5
    assert stats["max_chain_length"].item() == 5
    assert stats["fraction_in_chains"].item() == pytest.approx(5 / 15)


def test_heavy_line_loaded_across_its_length_is_no_chain():
    run, _ = line_of_five_run(direction_deg=0.0)  # major axis horizontal, line vertical
    assert np.all(snapshot_network(run, 0, 45.0).chain == -1)


def test_scattered_heavy_particles_are_no_chain():
    # 5 x 5 checkerboard: heavy particles touch only light ones (diagonals do not touch).
    centres, index = grid(5, 5)
    stresses = light_stresses(25, seed=1)
    heavy = [index(i, j) for j in range(5) for i in range(5) if (i + j) % 2 == 0]
    for p in heavy:
        stresses[p] = stress_components(HEAVY, 0.1 * HEAVY, 90.0)
    run = make_run(centres, stresses, grid_pairs(5, 5, index))
    network = snapshot_network(run, 0, 45.0)
    assert np.all(network.chain == -1)
    assert not network.links.any()
    stats = network_statistics(run, CONFIG)
    assert stats["n_force_chains"].item() == 0 and stats["fraction_in_chains"].item() == 0
    assert stats["max_chain_length"].item() == 0 and math.isnan(stats["mean_chain_length"].item())


@pytest.mark.parametrize("alpha", [45.0, 30.0])
def test_an_angle_just_inside_or_outside_alpha_flips_the_links(alpha):
    # A column of three heavy particles (the middle one tilted) and four light ones beside.
    centres, index = grid(2, 3)
    centres = np.vstack([centres, [[5 * SIDE, 0.5 * SIDE]]])
    column = [index(0, 0), index(0, 1), index(0, 2)]
    pairs = grid_pairs(2, 3, index)
    for tilt, linked in ((alpha - 0.5, True), (alpha + 0.5, False)):
        stresses = light_stresses(7, seed=2)
        for p in column:
            stresses[p] = stress_components(HEAVY, 0.1 * HEAVY, 90.0)
        stresses[column[1]] = stress_components(HEAVY, 0.1 * HEAVY, 90.0 + tilt)
        run = make_run(centres, stresses, pairs)
        config = load_config(overrides={"analysis.force_chain_angle": alpha})
        chain = snapshot_network(run, 0, alpha).chain
        expected = np.full(7, -1)
        if linked:
            expected[column] = 0
        assert chain.tolist() == expected.tolist(), tilt
        assert network_statistics(run, config)["n_force_chains"].item() == int(linked)


def test_candidates_are_above_the_mean_major_stress():
    centroid = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [5.0, 0.0]])
    direction = np.tile([0.0, 1.0], (4, 1))
    a, b = np.array([0, 1]), np.array([1, 2])
    # Major stresses 3, 3, 3, 1 (mean 2.5): the first three are candidates. 3, 3, 1, 4 (mean
    # 2.75): particle 2 is not, so only 0-1 is a link, and a chain of two is no chain.
    links, candidate = chain_links(centroid, [3.0, 3.0, 3.0, 1.0], direction, a, b, 45.0)
    assert candidate.tolist() == [True, True, True, False] and links.all()
    links, candidate = chain_links(centroid, [3.0, 3.0, 1.0, 4.0], direction, a, b, 45.0)
    assert candidate.tolist() == [True, True, False, True]
    assert links.tolist() == [True, False]
    assert force_chains(centroid, [3.0, 3.0, 1.0, 4.0], direction, a, b, 45.0).tolist() == (
        [-1, -1, -1, -1])
    # BOTH particles' directions must hold the branch vector: particle 2 turned 60 deg from
    # the column breaks the link 1-2 whichever side of the pair it is on.
    tilted = direction.copy()
    tilted[2] = unit(150.0)
    for first, second in ((a, b), (b, a)):
        links, _ = chain_links(centroid, [3.0, 3.0, 3.0, 1.0], tilted, first, second, 45.0)
        assert links.tolist() == [True, False]


# --------------------------------------------------------------------------- strong network
def test_strong_network_of_a_hand_made_force_list():
    strong, fraction, share = strong_network([1.0, 1.0, 1.0, 1.0, 6.0])
    assert strong.tolist() == [False, False, False, False, True]
    assert fraction == pytest.approx(0.2) and share == pytest.approx(0.6)
    strong, fraction, share = strong_network([2.0, 4.0, 6.0, 8.0])  # mean 5
    assert fraction == pytest.approx(0.5) and share == pytest.approx(14 / 20)
    assert all(math.isnan(v) for v in strong_network([])[1:])


def test_strong_network_is_taken_over_particle_pairs():
    # Four pairs of 1 N/m and one of 6 N/m, each split over two contacts (30 / 70 %): per
    # contact, 0.7 x 1 would not be above the contact mean; per pair the answer is 1/5, 0.6.
    centres, index = grid(5, 2)
    forces = {(index(i, 0), index(i, 1)): 1.0 for i in range(4)}
    forces[(index(4, 0), index(4, 1))] = 6.0
    run = make_run(centres, np.zeros((10, 3)), [(p, q, f, 0.0) for (p, q), f in forces.items()])
    stats = network_statistics(run, CONFIG)
    assert stats["n_particle_contacts"].item() == 5
    assert stats["strong_contact_fraction"].item() == pytest.approx(0.2)
    assert stats["strong_force_share"].item() == pytest.approx(0.6)


# --------------------------------------------------------------------------- fabric
def unit(angle_deg):
    angle = np.radians(np.asarray(angle_deg, dtype=float))
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def test_fabric_of_normals_all_along_x_and_of_an_isotropic_set():
    along_x = fabric_anisotropy(unit(np.zeros(6)), np.ones(6), np.zeros(6))
    assert along_x.contact_anisotropy == pytest.approx(2.0)
    assert along_x.fabric_direction == pytest.approx(0.0, abs=1e-9)
    # a_c >= 1: the second-order density is negative somewhere; force anisotropies undefined.
    assert math.isnan(along_x.normal_force_anisotropy)
    isotropic = fabric_anisotropy(unit(np.arange(12) * 15.0), np.ones(12), np.zeros(12))
    assert isotropic.contact_anisotropy == pytest.approx(0.0, abs=1e-12)
    assert isotropic.normal_force_anisotropy == pytest.approx(0.0, abs=1e-12)
    assert isotropic.mean_normal_force == pytest.approx(1.0)
    vertical = fabric_anisotropy(unit([90.0, 90.0, 90.0, 0.0]), np.ones(4), np.zeros(4))
    # phi = diag(1/4, 3/4): a_c = 2 (3/4 - 1/4) = 1 (not < 1: forces undefined).
    assert vertical.contact_anisotropy == pytest.approx(1.0)
    assert vertical.fabric_direction == pytest.approx(90.0)


def test_force_anisotropies_of_a_hand_made_set_with_isotropic_fabric():
    theta = np.arange(8) * 22.5  # evenly over the half circle (normals are axes)
    f0, a_n, theta_n, a_t, theta_t = 100.0, 0.4, 30.0, 0.25, 60.0
    fn = f0 * (1 + a_n * np.cos(2 * np.radians(theta - theta_n)))
    ft = -f0 * a_t * np.sin(2 * np.radians(theta - theta_t))
    normal = unit(theta)
    result = fabric_anisotropy(normal, fn, ft)
    assert result.contact_anisotropy == pytest.approx(0.0, abs=1e-12)
    assert result.mean_normal_force == pytest.approx(f0)
    assert result.normal_force_anisotropy == pytest.approx(a_n)
    assert result.normal_force_direction == pytest.approx(theta_n)
    assert result.tangential_force_anisotropy == pytest.approx(a_t)
    assert result.tangential_force_direction == pytest.approx(theta_t)
    # Which way a normal points does not matter (t turns with it, f_t keeps its sign).
    flipped = normal * np.where(np.arange(8) % 2, -1.0, 1.0)[:, None]
    again = fabric_anisotropy(flipped, fn, ft)
    assert again.normal_force_anisotropy == pytest.approx(a_n)
    assert again.tangential_force_anisotropy == pytest.approx(a_t)
    assert again.tangential_force_direction == pytest.approx(theta_t)


def test_force_anisotropies_are_separated_from_an_anisotropic_fabric():
    # Directions 0, 45, 90, 135 deg with 3, 2, 1, 2 contacts: E ~ 1 + 0.5 cos 2 theta, a_c = 0.5.
    theta = np.repeat([0.0, 45.0, 90.0, 135.0], [3, 2, 1, 2])
    f0, a_n = 50.0, 0.3
    fn = f0 * (1 + a_n * np.cos(2 * np.radians(theta - 90.0)))
    result = fabric_anisotropy(unit(theta), fn, np.zeros_like(fn))
    assert result.contact_anisotropy == pytest.approx(0.5)
    assert result.fabric_direction == pytest.approx(0.0, abs=1e-9)
    assert result.mean_normal_force == pytest.approx(f0)
    assert result.normal_force_anisotropy == pytest.approx(a_n)
    assert result.normal_force_direction == pytest.approx(90.0)
    assert result.tangential_force_anisotropy == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- statistics
def test_network_statistics_variables_and_chain_failure_share():
    run_one, heavy = line_of_five_run()
    centres, index = grid(3, 5)
    stresses = np.stack([run_one["element_stress"].values[0]] * 3)
    pairs = [grid_pairs(3, 5, index)] * 3
    # Eight CIEs: two in each of three chain particles, two in one light particle.
    light = index(0, 0)
    cie_particle = [heavy[0], heavy[0], heavy[2], heavy[2], heavy[4], heavy[4], light, light]
    damage = np.zeros((3, 8))
    damage[1, [0, 2, 4, 6]] = 1.0  # three of the four new failures lie in chain particles
    damage[1, 1] = 0.99  # damaged, not failed
    damage[2] = damage[1]  # nothing new
    run = make_run(centres, stresses, pairs, cie_particle=cie_particle, cie_damage=damage)
    stats = network_statistics(run, CONFIG)
    assert stats.sizes["snapshot"] == 3
    np.testing.assert_allclose(stats["snapshot_axial_strain"], [0.0, 0.01, 0.02])
    for name, variable in stats.data_vars.items():
        assert variable.attrs["units"] == NETWORK_VARIABLES[name][0], name
        assert variable.attrs["long_name"], name
    share = stats["chain_failure_share"].values
    assert math.isnan(share[0]) and share[1] == pytest.approx(0.75) and math.isnan(share[2])
    np.testing.assert_allclose(stats["previous_fraction_in_chains"].values[1:], [1 / 3, 1 / 3])
    assert stats["previous_chain_cie_fraction"].values[1] == pytest.approx(6 / 8)
    assert stats["previous_chain_cie_fraction"].values[2] == pytest.approx(3 / 4)
    # An unbreakable run has no failure statistics.
    assert "chain_failure_share" not in network_statistics(run_one, CONFIG)


def test_fabric_statistics_through_the_pipeline():
    # Particle 0 with eight neighbours at 22.5 deg steps over the half circle (normals are
    # axes, so this samples all directions evenly); a_n = 0.4 about the vertical.
    angles = np.arange(8) * 22.5
    centres = np.vstack([[0.0, 0.0], 0.03 * unit(angles)])
    fn = 100.0 * (1 + 0.4 * np.cos(2 * np.radians(angles - 90.0)))
    pairs = [(0, k + 1, fn[k], 0.0) for k in range(8)]
    run = make_run(centres, np.zeros((9, 3)), pairs)
    stats = network_statistics(run, CONFIG)
    assert stats["contact_anisotropy"].item() == pytest.approx(0.0, abs=1e-12)
    assert stats["normal_force_anisotropy"].item() == pytest.approx(0.4)
    assert stats["tangential_force_anisotropy"].item() == pytest.approx(0.0, abs=1e-12)
