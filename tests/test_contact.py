"""Tests of penalty contact (fdem_core.contact through fdem_core.Simulation) against theory.

- Broad phase: the cell-grid candidate search equals a brute-force all-pairs search.
- A block on a rigid wall: penetration from the penalty per unit length, the wall reaction,
  the elastic tangential spring, the Coulomb threshold (Newton's law for a sliding block) and the
  friction work.
- A block on a block (two-pass node-to-segment, half the penalty per pass).
- Energy and momentum of undamped impacts (a disc on a wall, two discs head-on).

Units SI, per metre of thickness. The contact penalty per unit length is kn = alpha_n E / h and
kt = alpha_t E / h, h the slave node's size (mean of sqrt(area) of its elements); a node's contact
length is its tributary length, half of each adjacent boundary segment.
"""

import math

import numpy as np
import pytest

from fdem_core import (
    ContactParameters,
    Material,
    Simulation,
    SolverParameters,
    combine_meshes,
    element_edges,
    insert_cohesive_elements,
    make_mesh,
    mesh_disc,
    mesh_rectangle,
)
from fdem_core.contact import build_candidate_pairs

E = 1.0e10  # Pa
DENSITY = 2650.0  # kg/m^3
ALPHA_N, ALPHA_T = 2.0, 1.0  # ContactParameters defaults
DAMPED = SolverParameters(damping_kind="stiffness", damping_coefficient=0.5)
UNDAMPED = SolverParameters(damping_kind="none", damping_coefficient=0.0)


# --------------------------------------------------------------------------------------------
# Broad phase
# --------------------------------------------------------------------------------------------


def rotated(nodes, angle, shift):
    c, s = math.cos(angle), math.sin(angle)
    centre = nodes.mean(axis=0)
    return (nodes - centre) @ np.array([[c, s], [-s, c]]) + shift


def random_scene(rng, breakable):
    """A few overlapping rectangles and discs, randomly placed, rotated and jiggled."""
    parts = []
    for k in range(5):
        if k % 2:
            nodes, quads = mesh_disc(rng.uniform(0.6, 1.0), 0.2, seed=k)
        else:
            nodes, quads = mesh_rectangle(rng.uniform(0.5, 1.2), rng.uniform(0.3, 0.8),
                                          int(rng.integers(2, 6)), int(rng.integers(1, 4)))
        parts.append((rotated(nodes, rng.uniform(0, 2 * np.pi), rng.uniform(0, 1.0, 2)), quads))
    mesh = combine_meshes(parts)
    if breakable:
        mesh = insert_cohesive_elements(mesh)
    position = mesh.reference_position + rng.normal(scale=0.01, size=mesh.reference_position.shape)
    seg_nodes = element_edges(mesh.element_nodes)
    seg_element = np.repeat(np.arange(mesh.n_elements), 4)
    # Boundary edges: used once within their body (edges compared through node origins).
    origin = mesh.node_origin
    key = np.stack([mesh.element_body[seg_element], np.minimum(*origin[seg_nodes].T),
                    np.maximum(*origin[seg_nodes].T)], axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    active = counts[inverse.ravel()] == 1
    edge_cie = np.full(len(seg_nodes), -1, dtype=np.int64)
    cie_released = np.zeros(mesh.n_cie, dtype=np.int8)
    if breakable:
        edge_cie[mesh.cie_edges.ravel()] = np.repeat(np.arange(mesh.n_cie), 2)
        failed = rng.random(mesh.n_cie) < 0.3
        active[mesh.cie_edges[failed].ravel()] = True
        cie_released[failed] = rng.integers(0, 3, failed.sum())  # 0 matched, 1/2 released
    active_segments = np.flatnonzero(active).astype(np.int64)
    contact_nodes = np.unique(seg_nodes[active_segments]).astype(np.int64)
    node_element = np.zeros(mesh.n_nodes, dtype=np.int64)
    node_element[mesh.element_nodes[::-1].ravel()] = np.repeat(
        np.arange(mesh.n_elements)[::-1], 4)
    return dict(mesh=mesh, position=position, seg_nodes=seg_nodes, seg_element=seg_element,
                active_segments=active_segments, contact_nodes=contact_nodes,
                node_element=node_element, edge_cie=edge_cie, cie_released=cie_released)


def brute_force_pairs(scene, margin, cie_aware):
    """All (contact node index, segment) pairs by a double loop over nodes and segments."""
    mesh = scene["mesh"]
    x = scene["position"]
    origin = mesh.node_origin
    pairs = []
    for i, node in enumerate(scene["contact_nodes"]):
        for s in scene["active_segments"]:
            a, b = scene["seg_nodes"][s]
            element = scene["seg_element"][s]
            if node in mesh.element_nodes[element]:
                continue
            if origin[node] in (origin[a], origin[b]):
                c = scene["edge_cie"][s]
                released_neighbour = (cie_aware and c >= 0 and scene["cie_released"][c] != 0
                                      and scene["node_element"][node] in mesh.cie_elements[c])
                if not released_neighbour:
                    continue
            edge = x[b] - x[a]
            t = np.clip(np.dot(x[node] - x[a], edge) / np.dot(edge, edge), 0.0, 1.0)
            if np.linalg.norm(x[node] - (x[a] + t * edge)) <= margin:
                pairs.append((i, s))
    pairs.sort()
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


@pytest.mark.parametrize("seed, breakable, cie_aware", [
    (0, False, False), (1, False, False), (2, True, False), (3, True, True), (4, True, True),
])
def test_broad_phase_equals_brute_force(seed, breakable, cie_aware):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, breakable)
    margin = rng.uniform(0.02, 0.15)
    expected = brute_force_pairs(scene, margin, cie_aware)
    assert len(expected) > 20  # bodies overlap: plenty of pairs, including between bodies
    extra = {}
    if cie_aware:
        extra = dict(node_element=scene["node_element"], edge_cie=scene["edge_cie"],
                     cie_elements=scene["mesh"].cie_elements,
                     cie_released=scene["cie_released"])
    args = (scene["position"], scene["contact_nodes"], scene["seg_nodes"], scene["seg_element"],
            scene["active_segments"], scene["mesh"].element_nodes, scene["mesh"].node_origin,
            margin)
    for capacity in (1024, 1, len(expected) - 1, len(expected)):
        pair_node, pair_seg = build_candidate_pairs(*args, capacity=capacity, **extra)
        np.testing.assert_array_equal(np.stack([pair_node, pair_seg], axis=1), expected)


def test_broad_phase_rejects_bad_margin():
    nodes, quads = mesh_rectangle(1.0, 1.0, 1, 1)
    seg = element_edges(quads)
    with pytest.raises(ValueError, match="margin"):
        build_candidate_pairs(nodes, np.arange(4), seg, np.zeros(4, np.int64), np.arange(4),
                              quads, np.arange(4), 0.0)


# --------------------------------------------------------------------------------------------
# A block on a rigid wall: penetration, reaction, tangential spring, Coulomb threshold
# --------------------------------------------------------------------------------------------

BLOCK_W, BLOCK_H, BLOCK_NX, BLOCK_NY = 0.01, 0.005, 8, 4
BLOCK_LOAD = 1.0e5  # N/m (10 MPa)
WALL_MU = 0.4


def edge_load(nodes, width, h):
    """Nodal weights of a uniform line load over a row of equally spaced nodes (sum 1)."""
    weight = np.full(len(nodes), h / width)
    weight[[0, -1]] *= 0.5
    return weight


@pytest.fixture(scope="module")
def block_on_wall():
    """Settle a block under N, then push it tangentially through the Coulomb limit.

    Poisson's ratio 0, so the normal load alone creates no lateral strain (and no tangential
    contact force); the tangential load is a body force (proportional to nodal mass).
    """
    nodes, quads = mesh_rectangle(BLOCK_W, BLOCK_H, BLOCK_NX, BLOCK_NY)
    sim = Simulation(make_mesh(nodes, quads),
                     Material(density=DENSITY, youngs_modulus=E, poisson_ratio=0.0),
                     contact=ContactParameters(damping_ratio=0.5), solver=DAMPED)
    wall = sim.add_wall((0.0, 0.0), (0.0, 1.0), friction=WALL_MU)
    top = np.flatnonzero(np.isclose(nodes[:, 1], BLOCK_H))
    bottom = np.flatnonzero(np.isclose(nodes[:, 1], 0.0))
    top, bottom = top[np.argsort(nodes[top, 0])], bottom[np.argsort(nodes[bottom, 0])]
    h = BLOCK_W / BLOCK_NX
    N = BLOCK_LOAD
    sim.applied_force[top, 1] = -N * edge_load(top, BLOCK_W, h)
    out = dict(sim=sim, h=h, bottom=bottom, wall=wall)

    sim.run(5000)
    out["kinetic_settled"] = sim.energy()["kinetic_energy"]
    out["penetration"] = -sim.position[bottom, 1]
    out["reaction"] = sim.wall_normal_force(wall)
    out["tributary"] = sim.node_tributary[bottom].copy()
    out["node_size"] = sim.node_size[bottom].copy()

    mass_share = sim.mass / sim.mass.sum()
    x0 = sim.position[bottom, 0].copy()

    def ramp(t_from, t_to, steps, chunk=20):
        n = steps // chunk
        for k in range(n):
            sim.applied_force[:, 0] = (t_from + (t_to - t_from) * (k + 1) / n) * mass_share
            sim.run(chunk)

    # Well below the limit: elastic tangential springs only.
    t_half = 0.5 * WALL_MU * N
    ramp(0.0, t_half, 4000)
    sim.run(4000)
    out["t_half"] = t_half
    out["slip_half"] = sim.position[bottom, 0] - x0
    out["friction_half"] = sim.energy()["friction_energy"]

    # Just below the limit: sticks (after some micro-slip at the edges).
    t_below = 0.985 * WALL_MU * N
    ramp(t_half, t_below, 4000)
    sim.run(2000)
    out["t_below"] = t_below
    out["slip_below_a"] = (sim.position[bottom, 0] - x0).mean()
    sim.run(4000)
    out["slip_below_b"] = (sim.position[bottom, 0] - x0).mean()

    # Just above the limit: slides, accelerating at (T - mu N) / M.
    t_above = 1.015 * WALL_MU * N
    sim.applied_force[:, 0] = t_above * mass_share
    mass = sim.mass.sum()
    sim.run(2000)
    t1, v1 = sim.time, (sim.mass * sim.velocity[:, 0]).sum() / mass
    f1, x1 = sim.energy()["friction_energy"], sim.position[bottom, 0].mean()
    sim.run(4000)
    t2, v2 = sim.time, (sim.mass * sim.velocity[:, 0]).sum() / mass
    f2, x2 = sim.energy()["friction_energy"], sim.position[bottom, 0].mean()
    out.update(t_above=t_above, mass=mass, acceleration=(v2 - v1) / (t2 - t1),
               accel_friction_work=f2 - f1, accel_slip=x2 - x1,
               wall_tangential=sim.wall_force(wall)[0])

    # Driven at constant speed: the top row's x-velocity is prescribed.
    sim.applied_force[:, 0] = 0.0
    sim.fix_nodes(top, "x", velocity=(0.5, 0.0))
    sim.run(3000)
    e1, x1 = sim.energy(), sim.position[bottom, 0].mean()
    sim.run(6000)
    e2, x2 = sim.energy(), sim.position[bottom, 0].mean()
    out.update(steady_friction_work=e2["friction_energy"] - e1["friction_energy"],
               steady_external_work=e2["external_work"] - e1["external_work"],
               steady_slip=x2 - x1, steady_balance_error=e2["energy_balance_error"],
               steady_friction_total=e2["friction_energy"])
    return out


def test_block_on_wall_penetration_and_reaction(block_on_wall):
    r = block_on_wall
    h, N = r["h"], BLOCK_LOAD
    np.testing.assert_allclose(r["node_size"], h, rtol=1e-12)
    kn = ALPHA_N * E / h  # Pa/m: per unit contact length
    assert r["kinetic_settled"] < 1e-9 * N * N / (kn * BLOCK_W)
    # Equilibrium: the wall carries the load.
    assert r["reaction"] == pytest.approx(N, rel=0.01)
    # Away from the block's corners the pressure is N / W and the penetration p / kn.
    middle = r["penetration"][BLOCK_NX // 2 - 1:BLOCK_NX // 2 + 2]
    np.testing.assert_allclose(middle, N / (kn * BLOCK_W), rtol=0.02)
    # Over the whole face: sum_i kn l_i g_i = N with l_i the tributary lengths. A corner
    # node's tributary includes half of the (vertical) side edge, so the lengths add up to
    # W + h, not W: the corners are over-stiff by h / W (12.5 % here).
    np.testing.assert_allclose(r["tributary"][1:-1], h, rtol=1e-12)
    np.testing.assert_allclose(r["tributary"][[0, -1]], 0.5 * h + 0.5 * BLOCK_H / BLOCK_NY,
                               rtol=1e-12)
    contact_length = r["tributary"].sum()
    assert contact_length == pytest.approx(BLOCK_W + h, rel=1e-12)
    weighted = np.sum(r["tributary"] * r["penetration"]) / contact_length
    assert weighted == pytest.approx(N / (kn * contact_length), rel=0.01)


def test_block_on_wall_elastic_tangential_spring(block_on_wall):
    r = block_on_wall
    h = r["h"]
    kt = ALPHA_T * E / h
    slip = r["slip_half"]
    # Static equilibrium: sum_i kt l_i u_i = T, no slip and no friction dissipation.
    weighted = np.sum(r["tributary"] * slip) / r["tributary"].sum()
    assert weighted == pytest.approx(r["t_half"] / (kt * r["tributary"].sum()), rel=0.01)
    assert abs(r["friction_half"]) < 1e-9 * r["t_half"] * slip.mean()


def test_block_on_wall_coulomb_threshold(block_on_wall):
    r = block_on_wall
    N = BLOCK_LOAD
    kt = ALPHA_T * E / r["h"]
    elastic_below = r["t_below"] / (kt * r["tributary"].sum())
    # Below mu N: it sticks. The top-heavy moment lets the unloaded edge slip a little (a few
    # times the elastic displacement), but the block does not move on.
    assert r["slip_below_a"] < 10 * elastic_below
    assert abs(r["slip_below_b"] - r["slip_below_a"]) < 1e-2 * elastic_below
    # Above mu N: it slides, with M a = T - mu N; so the friction force is mu N (to 1e-3 here,
    # i.e. the onset lies within 1.5 % of mu N).
    friction_force = r["t_above"] - r["mass"] * r["acceleration"]
    assert friction_force == pytest.approx(WALL_MU * N, rel=1e-3)
    assert r["mass"] * r["acceleration"] == pytest.approx(r["t_above"] - WALL_MU * N, rel=0.05)
    assert r["wall_tangential"] == pytest.approx(WALL_MU * N, rel=1e-3)  # dragged along +x
    # The friction work while accelerating is mu N times the slip.
    assert r["accel_slip"] > 0.1 * r["h"]  # it really slid
    assert r["accel_friction_work"] == pytest.approx(WALL_MU * N * r["accel_slip"], rel=0.02)


def test_block_on_wall_friction_work_at_constant_speed(block_on_wall):
    r = block_on_wall
    N = BLOCK_LOAD
    assert r["steady_slip"] == pytest.approx(0.5 * 6000 * r["sim"].dt, rel=0.02)
    assert r["steady_friction_work"] == pytest.approx(WALL_MU * N * r["steady_slip"], rel=0.02)
    # The driven top row does that work, and the ledger balances.
    assert r["steady_external_work"] == pytest.approx(r["steady_friction_work"], rel=0.02)
    assert abs(r["steady_balance_error"]) < 0.01 * r["steady_friction_total"]


# --------------------------------------------------------------------------------------------
# A block on a block: two-pass node-to-segment, half the penalty in each pass
# --------------------------------------------------------------------------------------------


def stacked_blocks(h, friction, coincident_corners=False):
    """A block pressed on a lower block whose bottom is held.

    By default the upper block is one element narrower and sits half an element in from each
    end, so no node of either block faces a corner of the other (and the lower block is hardly
    wider than the upper one, so the contact pressure is nearly uniform). With
    ``coincident_corners`` the upper block is narrower by four elements and its corners sit on
    nodes of the lower block.
    """
    lower_w, lower_h, upper_h = 0.01, 0.004, 0.002
    n_lower = int(round(lower_w / h))
    if coincident_corners:
        n_upper, x0 = n_lower - 4, 2 * h
    else:
        n_upper, x0 = n_lower - 1, 0.5 * h
    upper_w = n_upper * h
    lower = mesh_rectangle(lower_w, lower_h, n_lower, int(round(lower_h / h)))
    upper = mesh_rectangle(upper_w, upper_h, n_upper, int(round(upper_h / h)),
                           origin=(x0, lower_h))
    mesh = combine_meshes([lower, upper])
    sim = Simulation(mesh, Material(density=DENSITY, youngs_modulus=E, poisson_ratio=0.0),
                     contact=ContactParameters(damping_ratio=0.5, friction=friction),
                     solver=DAMPED)
    x = mesh.reference_position
    n_low = len(lower[0])
    is_lower = np.arange(mesh.n_nodes) < n_low

    def row(mask):
        nodes = np.flatnonzero(mask)
        return nodes[np.argsort(x[nodes, 0])]

    sim.fix_nodes(row(is_lower & np.isclose(x[:, 1], 0.0)), "xy")
    top = row(~is_lower & np.isclose(x[:, 1], lower_h + upper_h))
    return sim, dict(upper_width=upper_w, top=top,
                     upper_bottom=row(~is_lower & np.isclose(x[:, 1], lower_h)),
                     lower_top=row(is_lower & np.isclose(x[:, 1], lower_h)))


def overlap_at(sim, slave_row, master_row):
    """Overlap of two facing surfaces at the slave nodes (master surface interpolated in x)."""
    xs = sim.position[slave_row]
    xm = sim.position[master_row]
    return np.abs(np.interp(xs[:, 0], xm[:, 0], xm[:, 1]) - xs[:, 1])


def test_block_on_block_penetration():
    h = 0.001
    N = 5.0e4
    sim, rows = stacked_blocks(h, friction=0.5)
    top = rows["top"]
    sim.applied_force[top, 1] = -N * edge_load(top, rows["upper_width"], h)
    sim.run(20000)
    energy = sim.energy()
    assert energy["kinetic_energy"] < 1e-6 * energy["external_work"]
    contacts = sim.contacts()
    between = contacts["body_b"] >= 0
    # Both passes act: nodes of either body are slaves.
    assert set(contacts["body_a"][between].tolist()) == {0, 1}
    assert contacts["normal_force"][between].sum() == pytest.approx(N, rel=0.01)
    # Two passes at kn / 2 each: a flat face sees kn per unit length, overlap = p / kn.
    kn = ALPHA_N * E / h
    expected = N / rows["upper_width"] / kn
    upper = overlap_at(sim, rows["upper_bottom"], rows["lower_top"])
    lower = overlap_at(sim, rows["lower_top"][1:-1], rows["upper_bottom"])
    third = len(upper) // 3
    np.testing.assert_allclose(upper[third:-third], expected, rtol=0.05)
    third = len(lower) // 3
    np.testing.assert_allclose(lower[third:-third], expected, rtol=0.05)
    assert abs(energy["energy_balance_error"]) < 1e-3 * energy["external_work"]


def test_block_on_block_coincident_corners_settle():
    """A node facing a corner of the other body (the lower block's node under the upper block's
    corner) must not chatter between the corner's faces and pump energy: the face it enters that
    faces its own outward normal carries the contact. What remains is the one-time loss of
    node-to-segment contact at a segment's end while the load comes on (about 2 % of the work
    here, on a mesh of 10 elements across): it must not grow once the stack has settled."""
    h = 0.001
    N = 2.0e4
    sim, rows = stacked_blocks(h, friction=0.0, coincident_corners=True)
    top = rows["top"]
    sim.applied_force[top, 1] = -N * edge_load(top, rows["upper_width"], h)
    sim.run(10000)
    settled_error = sim.energy()["energy_balance_error"]
    sim.run(10000)
    energy = sim.energy()
    assert energy["kinetic_energy"] < 1e-6 * energy["external_work"]
    assert abs(energy["energy_balance_error"]) < 0.03 * energy["external_work"]
    assert abs(energy["energy_balance_error"] - settled_error) < 1e-3 * energy["external_work"]
    contacts = sim.contacts()
    between = contacts["body_b"] >= 0
    # frictionless and symmetric: no net sideways force between the blocks
    sideways = np.sum(contacts["normal_force"][between] * contacts["nx"][between])
    assert abs(sideways) < 1e-3 * N


def shrink_pair_arrays(sim):
    """Cut the pair arrays down to the current pair count, so the next larger list must grow."""
    count = int(sim._pair_count[0])
    kept = {name: getattr(sim, name)[:count].copy()
            for name in ("_pair_node", "_pair_seg", "_pair_segment", "_pair_seg_size",
                         "_pair_ft_old")}
    sim._pairs_capacity = 0
    sim._allocate_pairs(max(count, 1))
    for name, values in kept.items():
        getattr(sim, name)[:count] = values
    return max(count, 1)


def sliding_block_runs():
    """A block slides on a block with friction (tangential history in every contact), dragged
    by its prescribed top row; in the second copy the pair arrays start exactly full, so the
    driver has to grow them and redo the interrupted step."""
    h = 0.001
    N = 2.0e4
    runs = []
    for shrink in (False, True):
        sim, rows = stacked_blocks(h, friction=0.3)
        top = rows["top"]
        sim.applied_force[top, 1] = -N * edge_load(top, rows["upper_width"], h)
        sim.run(3000)
        sim.fix_nodes(top, "x", velocity=(2.0, 0.0))
        sim.run(200)
        capacity = shrink_pair_arrays(sim) if shrink else sim._pairs_capacity
        sim.run(3000)
        runs.append((sim, capacity))
    (full, _), (grown, small) = runs
    assert grown._pairs_capacity > small  # the growth path ran
    return full, grown


@pytest.fixture(scope="module")
def growth_runs():
    return sliding_block_runs()


def test_pair_array_growth_mid_run_keeps_the_motion(growth_runs):
    """Growing the pair arrays mid-run changes neither the step count nor the motion."""
    full, grown = growth_runs
    assert grown.step == full.step
    np.testing.assert_array_equal(grown.position, full.position)
    np.testing.assert_array_equal(grown.velocity, full.velocity)
    e_full, e_grown = full.energy(), grown.energy()
    assert e_full["friction_energy"] > 0
    for name in ("strain_energy", "contact_energy", "friction_energy", "damping_energy",
                 "kinetic_energy"):
        assert e_grown[name] == pytest.approx(e_full[name], rel=1e-12, abs=1e-15), name


def test_pair_and_contact_node_rows_match_the_current_pair_list(growth_runs):
    """The rows the narrow-phase kernels read instead of looking up segments and nodes (copied
    at every build of the pair list: by the driver in these runs, whose pair list was rebuilt
    and, in the second, grown mid-run) hold the data of each pair's segment and node."""
    for sim in growth_runs:
        count = int(sim._pair_count[0])
        assert count > 0
        seg = sim._pair_seg[:count]
        node = sim._contact_nodes[sim._pair_node[:count]]
        rows = sim._pair_segment[:count]
        np.testing.assert_array_equal(rows[:, :2], sim.seg_nodes[seg])
        np.testing.assert_array_equal(rows[:, 2], sim.seg_element[seg])
        other_body = sim.seg_body[seg] != sim.node_body[node]
        np.testing.assert_array_equal(
            rows[:, 3], np.where(other_body, sim.seg_body[seg], -1 - sim.seg_element[seg]))
        np.testing.assert_array_equal(sim._pair_seg_size[:count], sim.seg_size[seg])
        # the contact-node rows of the segment's ends (the kernels read their positions there)
        np.testing.assert_array_equal(sim._contact_nodes[rows[:, 4:6]], rows[:, :2])
        nodes = sim._contact_nodes
        np.testing.assert_array_equal(sim._contact_tributary, sim.node_tributary[nodes])
        np.testing.assert_array_equal(sim._contact_size, sim.node_size[nodes])
        np.testing.assert_array_equal(sim._contact_body, sim.node_body[nodes])
        for i in range(len(nodes)):
            ends = nodes[sim._node_seg_end_rows[sim._node_seg_ptr[i]:sim._node_seg_ptr[i + 1]]]
            assert len(ends) > 0 and np.all(np.any(ends == nodes[i], axis=1))


def test_steps_without_pairs_or_walls_skip_the_contact_kernels_and_change_nothing():
    """A block pressed on another, then thrown off it until no candidate pair is left: with no
    wall either, the driver skips the contact kernels. The run is bit for bit the one with a
    wall far away (which keeps them running), and no contact force is left (fails when the
    driver skips the kernels while pairs remain)."""
    h = 0.001
    runs = []
    for far_wall in (False, True):
        sim, rows = stacked_blocks(h, friction=0.3)
        if far_wall:
            sim.add_wall((-1.0, 0.0), (1.0, 0.0))
        top = rows["top"]
        sim.applied_force[top, 1] = -2.0e4 * edge_load(top, rows["upper_width"], h)
        sim.run(1500)
        pressed = np.abs(sim.contact_force).max()
        assert pressed > 0
        sim.applied_force[:] = 0.0
        upper = np.unique(np.concatenate([top, rows["upper_bottom"]]))
        upper = np.flatnonzero(sim.node_body == sim.node_body[upper[0]])
        sim.velocity[upper, 1] += 20.0
        sim.run(1500)
        runs.append(sim)
    free, walled = runs
    assert free._pair_count[0] == 0 and len(free.wall_point) == 0  # the skipping path ran
    np.testing.assert_array_equal(free.contact_force, 0.0)
    np.testing.assert_array_equal(free.position, walled.position)
    np.testing.assert_array_equal(free.velocity, walled.velocity)
    e_free, e_walled = free.energy(), walled.energy()
    for name in ("strain_energy", "contact_energy", "friction_energy", "damping_energy",
                 "kinetic_energy", "external_work"):
        assert e_free[name] == e_walled[name], name


def test_pair_array_growth_mid_run_keeps_the_ledger(growth_runs):
    """The redone step's external work (here: the driven top row) is counted once, not lost."""
    full, grown = growth_runs
    e_full, e_grown = full.energy(), grown.energy()
    assert e_grown["external_work"] == pytest.approx(e_full["external_work"], rel=1e-12)
    assert e_grown["energy_balance_error"] == pytest.approx(e_full["energy_balance_error"],
                                                            rel=1e-9, abs=1e-12)


# --------------------------------------------------------------------------------------------
# Undamped impacts: energy and momentum
# --------------------------------------------------------------------------------------------

DISC_D, DISC_H, IMPACT_V = 0.01, 0.002, 2.0


def test_disc_bouncing_on_wall_conserves_energy():
    nodes, quads = mesh_disc(DISC_D, DISC_H)
    sim = Simulation(make_mesh(nodes, quads), Material(density=DENSITY, youngs_modulus=E),
                     contact=ContactParameters(damping_ratio=0.0), solver=UNDAMPED)
    h = float(sim.node_size.min())
    wall = sim.add_wall((0.0, nodes[:, 1].min() - 0.05 * h), (0.0, 1.0), friction=0.3)
    sim.velocity[:, 1] = -IMPACT_V
    kinetic0 = 0.5 * sim.mass.sum() * IMPACT_V ** 2
    worst = 0.0
    for _ in range(40):
        sim.run(100)
        worst = max(worst, abs(sim.energy()["energy_balance_error"]))
    energy = sim.energy()
    assert energy["initial_energy"] == pytest.approx(kinetic0, rel=1e-3)
    assert sim.wall_normal_force(wall) == 0.0 and len(sim.contacts()["node"]) == 0
    rebound = (sim.mass * sim.velocity[:, 1]).sum() / sim.mass.sum()
    assert 0.5 * IMPACT_V < rebound < IMPACT_V  # bounced (some energy left in vibrations)
    assert worst < 0.01 * kinetic0


def test_discs_colliding_head_on_conserve_energy_and_momentum():
    nodes, quads = mesh_disc(DISC_D, DISC_H)
    gap = 0.001
    mesh = combine_meshes([(nodes - [0.5 * (DISC_D + gap), 0.0], quads),
                           (nodes + [0.5 * (DISC_D + gap), 0.0], quads)])
    sim = Simulation(mesh, Material(density=DENSITY, youngs_modulus=E),
                     contact=ContactParameters(damping_ratio=0.0, friction=0.5),
                     solver=UNDAMPED)
    first = np.arange(mesh.n_nodes) < len(nodes)
    sim.velocity[first, 0] = IMPACT_V
    sim.velocity[~first, 0] = -IMPACT_V
    mass = sim.mass.sum()
    kinetic0 = 0.5 * mass * IMPACT_V ** 2
    momentum_scale = mass * IMPACT_V
    worst = 0.0
    for _ in range(40):
        sim.run(100)
        worst = max(worst, abs(sim.energy()["energy_balance_error"]))
        momentum = (sim.mass[:, None] * sim.velocity).sum(axis=0)
        assert np.all(np.abs(momentum) < 1e-12 * momentum_scale)
    assert len(sim.contacts()["node"]) == 0  # separated again
    v_first = (sim.mass[first] * sim.velocity[first, 0]).sum() / sim.mass[first].sum()
    assert -IMPACT_V < v_first < -0.5 * IMPACT_V  # rebounded
    assert worst < 0.01 * kinetic0
