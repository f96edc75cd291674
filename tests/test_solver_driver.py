"""The driver's interruptions (growing the pair list, CIE failures) leave the run unchanged."""

import copy

import numpy as np
import pytest

import fdem_core as fc
from fdem_core.bulk import assemble_nodal
from fdem_core.simulation import _first_entries
from fdem_core.solver import BLOCK, cie_block_ranges, contact_block_ranges, gather_parts


def _approaching_discs(offset: float = 0.0102):
    """Two unbreakable discs (diameter 0.01 m), the second ``offset`` m to the right and 2 mm
    up, moving towards each other at 2 m/s each; not yet run."""
    nodes, quads = fc.mesh_disc(0.01, 0.01 / 8)
    mesh = fc.combine_meshes([(nodes, quads), (nodes + [offset, 0.002], quads)])
    sim = fc.Simulation(mesh)
    right = mesh.node_body() == 1
    sim.velocity[~right, 0] = 2.0
    sim.velocity[right, 0] = -2.0
    return sim


def _colliding_discs(min_pairs_capacity: int):
    sim = _approaching_discs()
    sim.min_pairs_capacity = min_pairs_capacity
    sim._pairs_capacity = 0
    sim._pair_count[0] = 0
    sim._allocate_pairs(min_pairs_capacity)
    sim.run(4000)
    return sim


def test_growing_the_pair_list_mid_run_changes_nothing():
    reference = _colliding_discs(min_pairs_capacity=1024)
    grown = _colliding_discs(min_pairs_capacity=1)
    # No CIE ever fails here, so only the driver's overflow report can have grown the arrays.
    assert grown._pairs_capacity > 1
    right = reference.mesh.node_body() == 1
    assert reference.velocity[~right, 0].mean() < -1.0  # the discs collided and bounced back
    assert reference.velocity[right, 0].mean() > 1.0
    assert grown.step == reference.step == 4000
    assert np.array_equal(grown.position, reference.position)
    assert np.array_equal(grown.velocity, reference.velocity)


def test_a_contact_that_ends_inside_a_call_leaves_no_force_behind():
    """The driver clears the contact forces only after a step that had a contact: the discs
    touch and part inside one call, and end with no candidate pair and no contact force, as a
    run of many calls (each clearing them at its start) does, bit for bit."""
    one_call = _approaching_discs()
    one_call.run(4000)
    many_calls = _approaching_discs()
    for _ in range(40):
        many_calls.run(100)
    assert one_call._pair_count[0] == 0  # parted beyond the Verlet margin
    assert np.abs(one_call._node_contact_dissipation()).max() > 0  # they did touch
    np.testing.assert_array_equal(one_call.contact_force, 0.0)
    np.testing.assert_array_equal(one_call.position, many_calls.position)
    np.testing.assert_array_equal(one_call.velocity, many_calls.velocity)


def test_each_node_block_takes_its_own_contact_nodes():
    nodes = np.array([3, 5, 255, 256, 700, 1023, 1024])
    start = contact_block_ranges(nodes, 1100)
    np.testing.assert_array_equal(start, [0, 3, 4, 5, 6, 7])
    for b in range(len(start) - 1):
        assert np.all(nodes[start[b]:start[b + 1]] // BLOCK == b)
    np.testing.assert_array_equal(contact_block_ranges(np.zeros(0, dtype=np.int64), 0), [0])
    with pytest.raises(ValueError, match="strictly increasing"):
        contact_block_ranges(np.array([4, 3]), 10)
    with pytest.raises(ValueError, match="must lie in"):
        contact_block_ranges(np.array([4, 10]), 10)


def _crushed_disc(steps=6000, then=0, chunk=1):
    """A breakable disc crushed between platens: ``steps`` in one run() call, then ``then``
    more in calls of ``chunk`` steps."""
    nodes, quads = fc.mesh_disc(0.015, 0.015 / 8)
    mesh = fc.insert_cohesive_elements(fc.make_mesh(nodes, quads))
    sim = fc.Simulation(mesh)
    y = mesh.reference_position[:, 1]
    sim.add_wall((0.0, y.max()), (0.0, -1.0), velocity=(0.0, -0.5), friction=0.5)
    sim.add_wall((0.0, y.min()), (0.0, 1.0), friction=0.5)
    sim.run(steps)
    for _ in range(then // chunk):
        sim.run(chunk)
    return sim


def test_failure_steps_lie_within_the_run_and_time_counts_steps():
    sim = _crushed_disc()
    assert sim.step == 6000 and sim.time == sim.step * sim.dt
    failed_steps = sim.cie_state.cie_failure_step[sim.cie_failed]
    assert failed_steps.size > 0
    assert np.all((failed_steps >= 1) & (failed_steps <= sim.step))
    # faces of failed CIEs are contact surfaces
    assert np.all(sim.seg_active[sim.mesh.cie_edges[sim.cie_failed].ravel()] == 1)


def test_ledger_and_contacts_read_the_same_across_a_contact_surface_refresh():
    """A CIE failure at the last step of a run() call rebuilds the contact surfaces after that
    step; the energy ledger and the contact list must still describe that step (the wall
    contacts of the platens are not forgotten until the next step)."""
    nodes, quads = fc.mesh_disc(0.015, 0.015 / 8)
    mesh = fc.insert_cohesive_elements(fc.make_mesh(nodes, quads))
    sim = fc.Simulation(mesh)
    y = mesh.reference_position[:, 1]
    top = sim.add_wall((0.0, y.max()), (0.0, -1.0), velocity=(0.0, -0.5), friction=0.5)
    sim.add_wall((0.0, y.min()), (0.0, 1.0), friction=0.5)
    sim.run(1000)
    previous = sim.energy()
    failures = 0
    while failures < 3 and sim.step < 8000:
        broken = int(sim.cie_failed.sum())
        sim.run(1)  # every step ends a run() call
        ledger = sim.energy()
        if int(sim.cie_failed.sum()) > broken:
            failures += 1
            # the platens still press on the disc: their contacts and energy are there
            assert sim.wall_normal_force(top) > 0
            assert ledger["contact_energy"] > 0.5 * previous["contact_energy"] > 0
            walls = sim.contacts()["body_b"] < 0
            assert walls.sum() >= 2
            assert abs(ledger["energy_balance_error"]) < 0.02 * ledger["external_work"]
        previous = ledger
    assert failures == 3


def _assert_contact_forces_are_this_steps(sim):
    off_surface = sim.node_tributary <= 0
    assert off_surface.sum() > 0
    np.testing.assert_array_equal(sim.contact_force[off_surface], 0.0)
    # pair forces act and react, walls take minus what they give: a stale entry breaks it
    total = sim.contact_force.sum(axis=0)
    walls = sim._wall_force.sum(axis=0) if len(sim._wall_force) else np.zeros(2)
    scale = np.abs(sim.contact_force).max()
    assert scale > 0
    np.testing.assert_allclose(total, -walls, rtol=0, atol=1e-9 * scale)


def test_contact_forces_act_on_contact_nodes_and_balance():
    """Each step's contact forces are the step's own: the driver clears only the contact
    nodes' entries, the only ones a contact writes. Two discs pressed together, and a crushed
    disc on its platens after CIE failures (contact surfaces refreshed)."""
    discs = _approaching_discs()
    discs.run(1100)  # mid-collision (they touch from about step 1000 to 1200)
    assert len(discs.contacts()["body_b"]) > 0
    _assert_contact_forces_are_this_steps(discs)
    nodes, quads = fc.mesh_disc(0.015, 0.015 / 8)
    crushed = fc.Simulation(fc.insert_cohesive_elements(fc.make_mesh(nodes, quads)))
    y = crushed.mesh.reference_position[:, 1]
    crushed.add_wall((0.0, y.max()), (0.0, -1.0), velocity=(0.0, -0.5), friction=0.5)
    crushed.add_wall((0.0, y.min()), (0.0, 1.0), friction=0.5)
    crushed.run(1000)
    while not crushed.cie_failed.any() and crushed.step < 8000:
        crushed.run(20)
    crushed.run(20)  # on the platens, after the refresh of the contact surfaces
    assert crushed.cie_failed.any() and (crushed.contacts()["body_b"] < 0).sum() >= 2
    _assert_contact_forces_are_this_steps(crushed)
    # The driver keeps the forces in contact-node rows: a refresh that adds contact nodes (the
    # faces of more CIEs) renumbers the rows, and every node keeps its force.
    before, nodes_before = crushed.contact_force, crushed._contact_nodes.copy()
    crushed.seg_active[crushed.mesh.cie_edges[:40].ravel()] = 1
    crushed._refresh_contact_surfaces()
    assert len(crushed._contact_nodes) > len(nodes_before)
    assert not np.array_equal(np.searchsorted(crushed._contact_nodes, nodes_before),
                              np.arange(len(nodes_before)))  # rows did move
    np.testing.assert_array_equal(crushed.contact_force, before)
    # So are the dissipations summed per node; a node taken off the list keeps its sum.
    dissipated = crushed._node_contact_dissipation()
    assert (dissipated[:, 0] > 0).any() and (dissipated[:, 1] > 0).any()
    crushed.seg_active[:] = 0
    crushed._refresh_contact_surfaces()
    assert len(crushed._contact_nodes) == 0
    np.testing.assert_array_equal(crushed._node_contact_dissipation(), dissipated)


def _breakable_discs(n_discs: int):
    nodes, quads = fc.mesh_disc(0.02, 0.02 / 16)
    parts = [(nodes + [0.025 * k, 0.0], quads) for k in range(n_discs)]
    return fc.insert_cohesive_elements(fc.combine_meshes(parts))


def test_each_element_block_takes_the_cies_whose_face_a_it_holds():
    mesh = _breakable_discs(4)
    face_a = mesh.cie_elements[:, 0]
    start = cie_block_ranges(face_a, mesh.n_elements)
    n_blocks = -(-mesh.n_elements // BLOCK)
    assert n_blocks >= 3 and len(start) == n_blocks + 1
    assert start[0] == 0 and start[-1] == mesh.n_cie and np.all(np.diff(start) >= 0)
    for b in range(n_blocks):
        assert np.all(face_a[start[b]:start[b + 1]] // BLOCK == b)
    # CIEs in no particular order: the ranges still cover every CIE once, evenly
    shuffled = np.random.default_rng(3).permutation(face_a)
    start = cie_block_ranges(shuffled, mesh.n_elements)
    assert start[0] == 0 and start[-1] == mesh.n_cie
    assert np.diff(start).max() - np.diff(start).min() <= 1


def _parts_of(sim, threads, part_blocks):
    return gather_parts(sim._node_elem_ptr, sim._node_elem_entry, sim._node_cie_ptr,
                        sim._node_cie_entry, sim._cie_block_start, sim.mesh.n_elements,
                        threads=threads, part_blocks=part_blocks)


def _unbreakable_discs(n_discs: int):
    nodes, quads = fc.mesh_disc(0.02, 0.02 / 16)
    return fc.combine_meshes([(nodes + [0.025 * k, 0.0], quads) for k in range(n_discs)])


@pytest.mark.parametrize("breakable", [True, False])
@pytest.mark.parametrize(("threads", "part_blocks"), [(1, 1), (2, 1), (3, 2), (1, 4), (4, 100)])
def test_the_parts_gather_every_node_once_and_only_the_nodes_they_alone_touch(
        breakable, threads, part_blocks):
    mesh = _breakable_discs(8) if breakable else _unbreakable_discs(8)
    sim = fc.Simulation(mesh)
    part_block_start, part_run_ptr, runs = _parts_of(sim, threads, part_blocks)
    n_blocks = -(-mesh.n_elements // BLOCK)
    n_parts = len(part_block_start) - 1
    assert n_blocks >= 6
    # the parts cover the blocks in order, as evenly as they can, as many for each thread
    assert part_block_start[0] == 0 and part_block_start[-1] == n_blocks
    sizes = np.diff(part_block_start)
    assert sizes.min() >= 1 and sizes.max() <= part_blocks and sizes.max() - sizes.min() <= 1
    assert n_parts % threads == 0 or n_parts == n_blocks
    # every node in exactly one run of consecutive nodes
    assert len(part_run_ptr) == n_parts + 2 and part_run_ptr[-1] == len(runs)
    assert np.all(runs[:, 1] > runs[:, 0])
    covered = np.concatenate([np.arange(a, b) for a, b in runs])
    np.testing.assert_array_equal(np.sort(covered), np.arange(mesh.n_nodes))
    # a part's nodes have all their element and CIE entries in the part's blocks; every
    # boundary node has entries in two parts
    block_of_cie = np.repeat(np.arange(n_blocks), np.diff(sim._cie_block_start))
    boundary = 0
    for part in range(n_parts + 1):
        for a, b in runs[part_run_ptr[part]:part_run_ptr[part + 1]]:
            for i in range(a, b):
                elems = sim._node_elem_entry[sim._node_elem_ptr[i]:sim._node_elem_ptr[i + 1]] // 4
                cies = sim._node_cie_entry[sim._node_cie_ptr[i]:sim._node_cie_ptr[i + 1]] // 4
                blocks = np.concatenate([elems // BLOCK, block_of_cie[cies]])
                in_part = ((blocks >= part_block_start[min(part, n_parts - 1)])
                           & (blocks < part_block_start[min(part, n_parts - 1) + 1]))
                if part < n_parts:
                    assert len(blocks) and in_part.all()
                else:
                    boundary += 1
                    owners = np.searchsorted(part_block_start, blocks, side="right")
                    assert len(np.unique(owners)) > 1
    if n_parts > 1:
        assert 0 < boundary < mesh.n_nodes
    else:
        assert boundary == 0


def test_the_parts_of_an_empty_mesh_and_of_one_part():
    start, ptr, runs = gather_parts(np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64),
                                    np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64),
                                    np.zeros(1, dtype=np.int64), 0, threads=2)
    np.testing.assert_array_equal(start, [0])
    np.testing.assert_array_equal(ptr, [0, 0])
    assert runs.shape == (0, 2)
    # one quad and a node no element holds: the node is gathered with the boundary
    start, ptr, runs = gather_parts(np.array([0, 1, 2, 3, 4, 4]), np.array([0, 1, 2, 3]),
                                    np.zeros(6, dtype=np.int64), np.zeros(0, dtype=np.int64),
                                    np.array([0, 0]), 1, threads=2)
    np.testing.assert_array_equal(start, [0, 1])
    np.testing.assert_array_equal(ptr, [0, 1, 2])
    np.testing.assert_array_equal(runs, [[0, 4], [4, 5]])


@pytest.mark.parametrize("part_blocks", [1, 2, 1000])
def test_the_gather_by_parts_sums_as_the_serial_assembly(part_blocks):
    """Shared nodes inside parts and on their boundaries: each is summed once, in element
    order, bit for bit, however the loop is cut into parts."""
    sim = fc.Simulation(_unbreakable_discs(8))
    sim._part_block_start, sim._part_run_ptr, sim._node_runs = _parts_of(sim, 1, part_blocks)
    assert (len(sim._part_block_start) - 1 > 1) == (part_blocks < 1000)
    _assert_the_gather_sums_as_the_serial_assembly(sim, seed=21, steps=40)


def test_a_breakable_run_is_the_same_whatever_the_parts():
    mesh = _breakable_discs(8)
    runs = []
    for part_blocks in (1, 3, 1000):
        sim = fc.Simulation(mesh)
        assert sim._own_corner
        sim._part_block_start, sim._part_run_ptr, sim._node_runs = _parts_of(sim, 1,
                                                                             part_blocks)
        sim.velocity[:] = 0.05 * np.random.default_rng(4).standard_normal(sim.velocity.shape)
        sim.run(200)
        runs.append(sim)
    assert np.abs(runs[0]._internal_force).max() > 0.0
    for other in runs[1:]:
        np.testing.assert_array_equal(runs[0].position, other.position)
        np.testing.assert_array_equal(runs[0]._internal_force, other._internal_force)


def test_the_cie_order_does_not_change_what_each_cie_sees():
    """The driver runs each element block's CIE range after its elements; with the CIEs in a
    shuffled order (ranges no longer follow the blocks) every CIE is still evaluated, once,
    as in the model numbered by insert_cohesive_elements."""
    mesh = _breakable_discs(4)
    order = np.random.default_rng(5).permutation(mesh.n_cie)
    shuffled = fc.Mesh(mesh.reference_position, mesh.element_nodes, mesh.element_body,
                       cie_nodes=mesh.cie_nodes[order], cie_elements=mesh.cie_elements[order],
                       cie_edges=mesh.cie_edges[order], node_origin=mesh.node_origin)
    results = []
    for model in (mesh, shuffled):
        sim = fc.Simulation(model)
        rng = np.random.default_rng(7)
        sim.position[:] = model.reference_position + 1e-7 * rng.standard_normal(
            model.reference_position.shape)
        sim.evaluate()
        results.append(sim.cie_state)
    original, permuted = results
    assert np.all(np.abs(original.point_separation).sum(axis=(1, 2)) > 0.0)
    np.testing.assert_array_equal(permuted.point_separation, original.point_separation[order])
    np.testing.assert_array_equal(permuted.cie_elastic_energy, original.cie_elastic_energy[order])


def test_stresses_and_stored_energies_read_the_same_after_one_call_or_many():
    """The driver writes stresses, stored energies and intact CIE tractions in the last step of
    a call only, and the previous velocity of every node only then (in the other steps, only
    that of the contact nodes and the supports, which the step reads); a run in one call
    (interrupted inside by CIE failures, which refresh the contact surfaces) must end in the
    state of the same run in calls of one step each, which record every step."""
    one_call = _crushed_disc(2500, then=500, chunk=500)
    step_by_step = _crushed_disc(1, then=2999, chunk=1)
    assert one_call.cie_failed.sum() > 0 and one_call.step == step_by_step.step == 3000
    assert np.all(one_call.cie_state.cie_failure_step[one_call.cie_failed] > 0)
    assert np.any(one_call.cie_state.cie_failure_step > 2500)  # failures inside the one call
    assert np.abs(one_call.element_stress).max() > 0.0
    for name in ("position", "velocity", "velocity_previous", "element_stress",
                 "element_strain_energy"):
        np.testing.assert_array_equal(getattr(one_call, name), getattr(step_by_step, name),
                                      err_msg=name)
    for name in one_call.cie_state.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(one_call.cie_state, name),
                                      getattr(step_by_step.cie_state, name), err_msg=name)
    assert one_call.energy() == step_by_step.energy()
    # and after a call of many steps the previous velocity is that before its last step
    ahead = copy.deepcopy(one_call)
    ahead.run(49)
    one_call.run(50)
    np.testing.assert_array_equal(one_call.velocity_previous, ahead.velocity)


def _pulled_block(chunk):
    """A block fixed at its base and pulled at its top and at an anchor inside it (a supported
    node that is not a contact node), whose speeds change between two runs of 200 steps; the
    second run in calls of ``chunk`` steps."""
    nodes, quads = fc.mesh_rectangle(0.01, 0.01, 4, 4)
    mesh = fc.make_mesh(nodes, quads)
    sim = fc.Simulation(mesh)
    x, y = mesh.reference_position.T
    sim.fix_nodes(np.flatnonzero(np.isclose(y, 0.0)), "xy")
    top = np.flatnonzero(np.isclose(y, 0.01))
    anchor = np.flatnonzero(np.isclose(x, 0.005) & np.isclose(y, 0.005))
    assert anchor.size == 1 and anchor[0] not in sim._contact_nodes
    sim.fix_nodes(top, "y", velocity=(0.0, 0.1))
    sim.fix_nodes(anchor, "y", velocity=(0.0, 0.05))
    sim.run(200)
    sim.fix_nodes(top, "y", velocity=(0.0, 0.3))
    sim.fix_nodes(anchor, "y", velocity=(0.0, 0.15))
    for _ in range(200 // chunk):
        sim.run(chunk)
    return sim


def test_supports_react_the_same_to_a_change_of_speed_in_one_call_or_many():
    """A support's reaction reads its velocity before the step, which the driver keeps for the
    supported nodes in every step (for the other nodes in the last step of a call only):
    :meth:`Simulation.fix_nodes` changing the speed between calls must not show as an impulse
    in a call of many steps that a call of one step does not see."""
    one_call = _pulled_block(200)
    step_by_step = _pulled_block(1)
    assert np.abs(one_call.support_reaction).max() > 0.0
    np.testing.assert_array_equal(one_call.support_reaction, step_by_step.support_reaction)
    np.testing.assert_array_equal(one_call.velocity_previous, step_by_step.velocity_previous)
    assert one_call.energy() == step_by_step.energy()


def test_the_gather_of_a_breakable_mesh_reads_no_element_incidence_and_sums_the_same():
    """In a breakable mesh every node is the corner of one element only (node 4 e + k) and of
    one or two CIEs, and the driver gathers the element forces without reading the incidence,
    and the CIE forces from two slots per node; the run must be the one of the general gather,
    bit for bit."""
    mesh = _breakable_discs(2)
    runs = []
    for own_corner in (True, False):
        sim = fc.Simulation(mesh)
        assert sim._own_corner  # detected
        sim._own_corner = own_corner
        if not own_corner:  # the general gather's table, which a breakable model does not keep
            sim._node_elem_four = _first_entries(sim._node_elem_ptr, sim._node_elem_entry, 4)
        rng = np.random.default_rng(13)
        sim.velocity[:] = 0.05 * rng.standard_normal(sim.velocity.shape)
        sim.run(300)
        runs.append(sim)
    assert np.abs(runs[0].position - mesh.reference_position).max() > 1e-8
    assert np.abs(runs[0]._internal_force).max() > 0.0
    np.testing.assert_array_equal(runs[0].position, runs[1].position)
    np.testing.assert_array_equal(runs[0]._internal_force, runs[1]._internal_force)
    nodes, quads = fc.mesh_disc(0.02, 0.02 / 16)
    assert not fc.Simulation(fc.make_mesh(nodes, quads))._own_corner  # shared nodes


def _assert_the_gather_sums_as_the_serial_assembly(sim, seed, steps):
    """Kick ``sim`` at random, run it, and compare the driver's internal forces (a mesh
    without CIEs) with the serial assembly of its element forces, in element order."""
    sim.velocity[:] = 0.05 * np.random.default_rng(seed).standard_normal(sim.velocity.shape)
    sim.run(steps)
    assert np.abs(sim._internal_force).max() > 0.0
    np.testing.assert_array_equal(
        sim._internal_force, assemble_nodal(sim.mesh.element_nodes, sim.element_force,
                                            sim.mesh.n_nodes))


def test_the_gather_of_shared_nodes_sums_in_element_order_beyond_four_elements_too():
    """Where elements share nodes, the driver reads each node's first four element entries from
    a table (the unused ones left out by a select) and the others from the incidence; the sum
    must be the serial assembly's, in element order, bit for bit, at nodes of two to seven
    elements alike."""
    nodes, quads = fc.mesh_disc(0.02, 0.02 / 16)
    sim = fc.Simulation(fc.make_mesh(nodes, quads))
    counts = np.diff(sim._node_elem_ptr)
    assert counts.min() <= 2 and counts.max() > 4  # both the selects and the rest are used
    _assert_the_gather_sums_as_the_serial_assembly(sim, seed=5, steps=40)
    four = _first_entries(np.array([0, 0, 2, 7]), np.arange(7) + 10, 4)
    np.testing.assert_array_equal(four, [[0, 0, 0, 0], [10, 11, 0, 0], [12, 13, 14, 15]])


def test_one_quad_grains_without_cies_take_the_general_gather():
    """Nodes that are their own element's corners but no CIE's: the breakable gather would read
    CIE forces that do not exist, so the general gather sums them (as the serial assembly)."""
    quad = np.array([[0.0, 0.0], [1e-3, 0.0], [1e-3, 1e-3], [0.0, 1e-3]])
    corners = np.array([[0, 1, 2, 3]])
    sim = fc.Simulation(fc.combine_meshes([(quad, corners), (quad + [3e-3, 0.0], corners)]))
    assert sim.mesh.n_cie == 0 and not sim._own_corner
    _assert_the_gather_sums_as_the_serial_assembly(sim, seed=8, steps=20)


def test_contact_that_starts_inside_a_call_reads_the_same_previous_velocities():
    """Without walls and before the discs come near, a step has no contact and the driver
    keeps no previous velocity of the contact nodes; in the step whose pair list first holds a
    pair it keeps them again, for the dashpot works. A run in one call must be the run in calls
    of one step (each of which keeps every node's previous velocity), bit for bit."""
    runs = []
    for chunk in (2600, 1):
        sim = _approaching_discs(offset=0.0106)
        sim.run(1)
        assert sim._pair_count[0] == 0  # no contact at first
        for _ in range(2600 // chunk):
            sim.run(chunk)
        runs.append(sim)
    one_call, step_by_step = runs
    energy = one_call.energy()
    right = one_call.mesh.node_body() == 1
    assert one_call.velocity[~right, 0].mean() < -1.0  # the discs met and bounced back
    assert energy["damping_energy"] > 1e-3  # the contact dashpots worked
    np.testing.assert_array_equal(one_call.position, step_by_step.position)
    np.testing.assert_array_equal(one_call.velocity, step_by_step.velocity)
    assert energy == step_by_step.energy()


def test_the_two_slot_incidence_keeps_each_nodes_entries_in_order_or_is_empty():
    """The breakable gather reads a node's CIE entries from two int32 slots: the CSR entries in
    their order, -1 in an unused slot; a node with three entries (or an entry beyond int32)
    leaves the general gather in charge."""
    from fdem_core.simulation import _two_slot_incidence

    ptr = np.array([0, 0, 1, 3, 5])
    entry = np.array([7, 9, 4, 12, 2])
    pair = _two_slot_incidence(ptr, entry)
    assert pair.dtype == np.int32
    np.testing.assert_array_equal(pair, [[-1, -1], [7, -1], [9, 4], [12, 2]])
    pair = _two_slot_incidence(np.array([0, 1, 4]), np.array([3, 5, 6, 8]))
    assert pair.shape == (0, 2)
    assert _two_slot_incidence(np.array([0, 1]), np.array([2 ** 31])).shape == (0, 2)
    mesh = _breakable_discs(1)
    sim = fc.Simulation(mesh)
    counts = np.diff(sim._node_cie_ptr)
    assert sim._own_corner and set(counts) == {1, 2}  # both kinds of node, as in a disc
    assert sim._node_cie_pair.shape == (mesh.n_nodes, 2)


def test_cie_entries_name_the_pair_force_and_its_sign():
    """A CIE stores the force on face B of each node pair; the driver's CIE entries say which
    pair and whether the corner is on face A (subtracted): corners (a0, a1, b1, b0) are pairs
    0, 1, 1, 0 with face A signs 1, 1, 0, 0, and ``slot // 4`` stays the CIE."""
    from fdem_core.simulation import _cie_pair_slots

    entry = np.array([0, 1, 2, 3, 4 * 7, 4 * 7 + 1, 4 * 7 + 2, 4 * 7 + 3])
    slot = _cie_pair_slots(entry)
    np.testing.assert_array_equal(slot // 4, entry // 4)
    np.testing.assert_array_equal((slot // 2) % 2, [0, 1, 1, 0] * 2)  # pair
    np.testing.assert_array_equal(slot % 2, [1, 1, 0, 0] * 2)  # face A


def test_the_breakable_gather_sums_element_and_cie_corner_forces_in_incidence_order():
    """The internal force of a breakable model (both gathers) must be the serial assembly, bit
    for bit: each node's element corner force, then the corner forces of its CIEs
    (``CohesiveState.corner_force``, face A the negative of face B) in CIE order. A sign or a
    pair read wrong from the pair forces fails it."""
    mesh = _breakable_discs(2)
    for own_corner in (True, False):
        sim = fc.Simulation(mesh)
        sim._own_corner = own_corner
        if not own_corner:
            sim._node_elem_four = _first_entries(sim._node_elem_ptr, sim._node_elem_entry, 4)
        rng = np.random.default_rng(21)
        sim.velocity[:] = 0.05 * rng.standard_normal(sim.velocity.shape)
        sim.run(120)
        corner = sim.cie_state.corner_force()
        assert np.abs(corner).max() > 0.0
        expected = assemble_nodal(mesh.element_nodes, sim.element_force, mesh.n_nodes)
        np.add.at(expected, mesh.cie_nodes.ravel(), corner.reshape(-1, 2))
        np.testing.assert_array_equal(sim._internal_force, expected)


def test_a_replaced_node_array_the_driver_cannot_read_in_place_is_refused():
    """The driver reads the node arrays through flat views, which do not copy: an array put in
    place of one that is not C-ordered float64 (n_node, 2) is refused with a message, before
    any step, instead of failing inside the compiled loop or being read wrong."""
    sim = fc.Simulation(_breakable_discs(1))
    n = len(sim.mass)
    for name, value in (("applied_force", np.asfortranarray(np.zeros((n, 2)))),
                        ("velocity", np.zeros((n, 2), dtype=np.float32)),
                        ("position", np.zeros((n, 3))[:, :2])):
        sim = fc.Simulation(_breakable_discs(1))
        setattr(sim, name, value)
        with pytest.raises(ValueError, match=f"Simulation.{name} must be a C-contiguous"):
            sim.run(1)
        assert sim.step == 0
    sim = fc.Simulation(_breakable_discs(1))
    sim.applied_force = np.zeros((n, 2))  # a fresh C-ordered array is fine
    sim.applied_force[0, 0] = 1e-3
    sim.run(2)
    assert sim.step == 2 and sim.velocity[0, 0] > 0.0


def test_the_hourglass_stiffness_follows_a_solver_put_in_place_between_runs():
    """The element kernel reads a per-element hourglass stiffness made from the solver's
    coefficient; after a run made it, a solver put in place with another coefficient is the
    one the next steps use."""
    import dataclasses

    from fdem_core.bulk import _hourglass_stiffness

    mesh = _breakable_discs(1)
    base = fc.Simulation(mesh)
    base.velocity[:] = 0.05 * np.random.default_rng(3).standard_normal((mesh.n_nodes, 2))
    base.run(20)
    switched = copy.deepcopy(base)
    switched.solver = dataclasses.replace(base.solver, hourglass_coefficient=1.5)
    assert base.solver.hourglass_coefficient != 1.5
    base.run(30)
    switched.run(30)
    assert not np.array_equal(base.position, switched.position)
    expected = np.empty(mesh.n_elements)
    _hourglass_stiffness(switched.shape_gradient, switched.element_area,
                         switched.element_lame_lambda, switched.element_shear_modulus, 1.5,
                         expected)
    np.testing.assert_array_equal(switched._hourglass_stiffness, expected)


def test_a_cie_node_index_outside_the_nodes_is_refused_before_the_kernel_reads_it():
    """The CIE kernel indexes nodes unsigned (no wraparound): a mesh whose CIE corners are not
    node indices is refused by Simulation, with a message."""
    import dataclasses

    mesh = _breakable_discs(1)
    for bad in (-1, mesh.n_nodes):
        corners = mesh.cie_nodes.copy()
        corners[3, 2] = bad
        with pytest.raises(ValueError, match="mesh.cie_nodes must be integer node indices"):
            fc.Simulation(dataclasses.replace(mesh, cie_nodes=corners))
    fc.Simulation(mesh)  # the mesh itself is fine


def test_the_call_inputs_are_the_supported_nodes_and_whether_a_load_is_applied():
    from fdem_core.solver import _supports_and_loads

    rng = np.random.default_rng(3)
    fixed = (rng.random((500, 2)) < 0.05).astype(np.int8)
    applied = np.zeros((500, 2))
    nodes, has_applied = _supports_and_loads(fixed, applied)
    assert np.array_equal(nodes, np.flatnonzero(fixed.any(axis=1)))
    assert nodes.dtype == np.int64 and not has_applied
    for value in (1e-300, -2.0, np.nan):
        applied[417, 1] = value
        assert _supports_and_loads(fixed, applied)[1]
    assert len(_supports_and_loads(np.zeros((3, 2), np.int8), np.zeros((3, 2)))[0]) == 0


def test_a_non_finite_position_stops_the_run_naming_the_first_such_node():
    from fdem_core.solver import _first_non_finite

    position = np.zeros((6, 2))
    assert _first_non_finite(position) == -1
    position[4, 1] = np.inf
    position[5, 0] = np.nan
    assert _first_non_finite(position) == 4
    # a free disc (no walls, no contact) that is handed a non-finite velocity
    nodes, quads = fc.mesh_disc(0.01, 0.01 / 4)
    sim = fc.Simulation(fc.make_mesh(nodes, quads))
    sim.run(2)
    sim.velocity[7, 0] = np.nan
    # (one step: its neighbours' positions are still finite)
    with pytest.raises(fc.SimulationError, match="non-finite position of node 7 "):
        sim.run(1)
