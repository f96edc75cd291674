"""Tests of the mesh data structure (fdem_core.mesh) and of fragment labelling.

References are written independently of the module: edges are counted with a Python dictionary,
geometry is compared element by element, fragments are found by a breadth-first search.
"""

from collections import defaultdict, deque

import numpy as np
import pytest

from fdem_core import (
    Material,
    Simulation,
    combine_meshes,
    element_edges,
    insert_cohesive_elements,
    make_mesh,
    mesh_disc,
    mesh_rectangle,
)
from fdem_core.bulk import bulk_geometry

UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def edge_uses(element_nodes, element_body):
    """{(body, lo, hi): [(element, local edge), ...]} built with plain Python loops."""
    uses = defaultdict(list)
    for e, quad in enumerate(np.asarray(element_nodes).tolist()):
        for k in range(4):
            a, b = quad[k], quad[(k + 1) % 4]
            uses[(int(element_body[e]), min(a, b), max(a, b))].append((e, k))
    return uses


def three_body_mesh():
    """A rectangle, a disc and a second rectangle touching the first (no shared nodes)."""
    rect_nodes, rect_quads = mesh_rectangle(0.01, 0.005, 4, 2)
    disc_nodes, disc_quads = mesh_disc(0.008, 0.002)
    disc_nodes = disc_nodes + np.array([0.02, 0.0])
    # Same coordinates along x = 0.01 as the first rectangle's right side: coincident but
    # separate nodes, so no CIE may join the two bodies.
    right_nodes, right_quads = mesh_rectangle(0.005, 0.005, 2, 2, origin=(0.01, 0.0))
    return combine_meshes([(rect_nodes, rect_quads), (disc_nodes, disc_quads),
                           (right_nodes, right_quads)])


def bfs_fragments(n_elements, links):
    """Components of elements joined by ``links`` (pairs), numbered in first-element order."""
    neighbours = defaultdict(list)
    for a, b in links:
        neighbours[a].append(b)
        neighbours[b].append(a)
    label = -np.ones(n_elements, dtype=np.int64)
    current = 0
    for start in range(n_elements):
        if label[start] >= 0:
            continue
        label[start] = current
        queue = deque([start])
        while queue:
            e = queue.popleft()
            for f in neighbours[e]:
                if label[f] < 0:
                    label[f] = current
                    queue.append(f)
        current += 1
    return label


# --------------------------------------------------------------------------------------------
# make_mesh and combine_meshes
# --------------------------------------------------------------------------------------------


def test_make_mesh_accepts_valid_input():
    nodes, quads = mesh_rectangle(2.0, 1.0, 2, 1)
    mesh = make_mesh(nodes, quads)
    assert mesh.n_nodes == 6 and mesh.n_elements == 2 and mesh.n_bodies == 1
    assert mesh.n_cie == 0 and not mesh.is_breakable
    assert mesh.element_nodes.dtype == np.int64 and mesh.reference_position.dtype == np.float64
    np.testing.assert_array_equal(mesh.node_origin, np.arange(6))
    np.testing.assert_array_equal(mesh.element_body, [0, 0])
    np.testing.assert_array_equal(mesh.node_body(), np.zeros(6))


@pytest.mark.parametrize("nodes, quads, body, match", [
    (np.zeros((4, 3)), [[0, 1, 2, 3]], None, "reference_position"),
    (np.zeros(8), [[0, 1, 2, 3]], None, "reference_position"),
    (UNIT_SQUARE, [[0, 1, 2]], None, "element_nodes"),
    (UNIT_SQUARE, [0, 1, 2, 3], None, "element_nodes"),
    (UNIT_SQUARE, [[0, 1, 2, 4]], None, "node index"),
    (UNIT_SQUARE, [[-1, 1, 2, 3]], None, "node index"),
    (np.where(np.eye(4, 2) > 0, np.nan, UNIT_SQUARE), [[0, 1, 2, 3]], None, "NaN"),
    (UNIT_SQUARE, [[0, 1, 2, 3]], [0, 0], "element_body"),
    (UNIT_SQUARE, [[0, 1, 2, 3]], [1], "element_body"),
    (UNIT_SQUARE, [[0, 1, 2, 3]], [-1], "element_body"),
])
def test_make_mesh_rejects_bad_input(nodes, quads, body, match):
    with pytest.raises(ValueError, match=match):
        make_mesh(nodes, quads, body)


def test_make_mesh_rejects_missing_body_id():
    nodes, quads = mesh_rectangle(3.0, 1.0, 3, 1)
    with pytest.raises(ValueError, match="element_body"):
        make_mesh(nodes, quads, [0, 2, 2])
    make_mesh(nodes, quads, [0, 1, 1])  # contiguous ids are fine


def test_clockwise_element_is_named():
    nodes, quads = mesh_rectangle(3.0, 1.0, 3, 1)
    quads = quads.copy()
    quads[1] = quads[1, ::-1]  # element 1 clockwise
    with pytest.raises(ValueError, match=r"element 1\b"):
        make_mesh(nodes, quads)
    quads = quads.copy()
    quads[1] = quads[1, ::-1]
    quads[2] = quads[2, [0, 2, 1, 3]]  # element 2 self-intersecting ("bow tie")
    with pytest.raises(ValueError, match=r"element 2\b"):
        make_mesh(nodes, quads)


def test_combine_meshes_offsets_and_bodies():
    a_nodes, a_quads = mesh_rectangle(1.0, 1.0, 2, 2)
    b_nodes, b_quads = mesh_rectangle(1.0, 2.0, 1, 2, origin=(3.0, 0.0))
    c_nodes, c_quads = mesh_disc(1.0, 0.3)
    mesh = combine_meshes([(a_nodes, a_quads), (b_nodes, b_quads), (c_nodes, c_quads)])
    n_a, n_b = len(a_nodes), len(b_nodes)
    assert mesh.n_nodes == n_a + n_b + len(c_nodes)
    assert mesh.n_elements == len(a_quads) + len(b_quads) + len(c_quads)
    assert mesh.n_bodies == 3
    np.testing.assert_array_equal(
        mesh.element_body,
        np.repeat([0, 1, 2], [len(a_quads), len(b_quads), len(c_quads)]))
    np.testing.assert_array_equal(mesh.reference_position[n_a:n_a + n_b], b_nodes)
    np.testing.assert_array_equal(mesh.element_nodes[len(a_quads):len(a_quads) + len(b_quads)],
                                  b_quads + n_a)
    np.testing.assert_array_equal(mesh.element_nodes[-len(c_quads):], c_quads + n_a + n_b)
    expected_node_body = np.repeat([0, 1, 2], [n_a, n_b, len(c_nodes)])
    np.testing.assert_array_equal(mesh.node_body(), expected_node_body)
    with pytest.raises(ValueError, match="parts"):
        combine_meshes([])
    bad = b_quads[:, ::-1]
    with pytest.raises(ValueError, match="element 4"):  # first element of part b, reversed
        combine_meshes([(a_nodes, a_quads), (b_nodes, bad)])


def test_element_edges_order():
    quads = np.array([[4, 7, 9, 2]])
    np.testing.assert_array_equal(element_edges(quads), [[4, 7], [7, 9], [9, 2], [2, 4]])


# --------------------------------------------------------------------------------------------
# insert_cohesive_elements
# --------------------------------------------------------------------------------------------


def test_structured_rectangle_cie_count():
    nx, ny = 5, 3
    nodes, quads = mesh_rectangle(1.0, 0.6, nx, ny)
    breakable = insert_cohesive_elements(make_mesh(nodes, quads))
    assert breakable.n_cie == (nx - 1) * ny + nx * (ny - 1)
    assert breakable.n_nodes == 4 * nx * ny


def test_insert_cohesive_elements_topology_and_geometry():
    mesh = three_body_mesh()
    breakable = insert_cohesive_elements(mesh)
    m = mesh.n_elements
    ref = mesh.reference_position
    pos = breakable.reference_position

    # Internal edges by an independent count: edges used twice within one body.
    uses = edge_uses(mesh.element_nodes, mesh.element_body)
    assert all(len(v) <= 2 for v in uses.values())
    internal = {key: v for key, v in uses.items() if len(v) == 2}
    assert breakable.n_cie == len(internal)
    assert breakable.n_cie > 0

    # Each internal edge carries exactly one CIE, joining the two elements that share it.
    origin = breakable.node_origin
    cn = breakable.cie_nodes
    seen = defaultdict(int)
    for c in range(breakable.n_cie):
        a0, a1, b1, b0 = cn[c]
        body = int(breakable.element_body[breakable.cie_elements[c, 0]])
        key = (body, min(origin[a0], origin[a1]), max(origin[a0], origin[a1]))
        assert key in internal
        seen[key] += 1
        assert set(breakable.cie_elements[c].tolist()) == {e for e, _ in internal[key]}
    assert all(count == 1 for count in seen.values()) and len(seen) == len(internal)

    # No CIE between different bodies (bodies 0 and 2 have coincident boundary nodes).
    np.testing.assert_array_equal(breakable.element_body[breakable.cie_elements[:, 0]],
                                  breakable.element_body[breakable.cie_elements[:, 1]])
    coincident = np.isclose(ref[:, 0], 0.01) & (mesh.node_body() >= 0)
    assert len(np.unique(mesh.node_body()[coincident])) == 2  # the test set-up is what we think

    # Geometry unchanged: each element's corners at the same coordinates, same areas.
    np.testing.assert_array_equal(breakable.element_body, mesh.element_body)
    for e in range(m):
        np.testing.assert_allclose(pos[breakable.element_nodes[e]], ref[mesh.element_nodes[e]],
                                   rtol=0, atol=1e-12)
    _, area_old, _ = bulk_geometry(ref, mesh.element_nodes)
    _, area_new, _ = bulk_geometry(pos, breakable.element_nodes)
    np.testing.assert_allclose(area_new, area_old, rtol=1e-12, atol=0)

    # Each element has its own nodes; node_origin maps back to the unbreakable node.
    counts = np.bincount(breakable.element_nodes.ravel(), minlength=breakable.n_nodes)
    np.testing.assert_array_equal(counts, np.ones(4 * m))
    np.testing.assert_array_equal(origin[breakable.element_nodes], mesh.element_nodes)
    np.testing.assert_array_equal(pos, ref[origin])

    # Twins: b0 is the twin of a0 and b1 of a1, and they belong to elements A and B.
    a0, a1, b1, b0 = cn.T
    np.testing.assert_array_equal(origin[b0], origin[a0])
    np.testing.assert_array_equal(origin[b1], origin[a1])
    assert np.all(a0 != b0) and np.all(a1 != b1)
    elem_of_node = np.repeat(np.arange(m), 4)
    np.testing.assert_array_equal(elem_of_node[a0], breakable.cie_elements[:, 0])
    np.testing.assert_array_equal(elem_of_node[a1], breakable.cie_elements[:, 0])
    np.testing.assert_array_equal(elem_of_node[b0], breakable.cie_elements[:, 1])
    np.testing.assert_array_equal(elem_of_node[b1], breakable.cie_elements[:, 1])

    # Faces: edge A runs a0 -> a1 and edge B runs b1 -> b0 (counter-clockwise in each element),
    # so the two faces run opposite ways in space.
    edges = element_edges(breakable.element_nodes)
    np.testing.assert_array_equal(breakable.cie_edges // 4, breakable.cie_elements)
    np.testing.assert_array_equal(edges[breakable.cie_edges[:, 0]], np.stack([a0, a1], 1))
    np.testing.assert_array_equal(edges[breakable.cie_edges[:, 1]], np.stack([b1, b0], 1))
    dir_a = pos[a1] - pos[a0]
    dir_b = pos[b0] - pos[b1]
    np.testing.assert_allclose(dir_a + dir_b, 0.0, atol=1e-15)
    assert np.all(np.linalg.norm(dir_a, axis=1) > 0)
    # Element A lies to the left of a0 -> a1 (counter-clockwise), element B to the right.
    centroid = pos[breakable.element_nodes].mean(axis=1)
    to_a = centroid[breakable.cie_elements[:, 0]] - pos[a0]
    to_b = centroid[breakable.cie_elements[:, 1]] - pos[a0]
    cross_a = dir_a[:, 0] * to_a[:, 1] - dir_a[:, 1] * to_a[:, 0]
    cross_b = dir_a[:, 0] * to_b[:, 1] - dir_a[:, 1] * to_b[:, 0]
    assert np.all(cross_a > 0) and np.all(cross_b < 0)

    # CIE body and twin mapping survive; the original mesh is untouched.
    np.testing.assert_array_equal(breakable.cie_body, breakable.element_body[a0 // 4])
    assert mesh.n_cie == 0 and mesh.n_nodes == len(ref)


def test_cies_are_numbered_in_node_order():
    """Side A is the lower-numbered element and the CIEs follow side A's edge ids, so the CIE
    kernel and the per-node gather sweep memory forwards (the order is part of the speed)."""
    breakable = insert_cohesive_elements(three_body_mesh())
    elements = breakable.cie_elements
    assert np.all(elements[:, 0] < elements[:, 1])
    assert np.all(np.diff(breakable.cie_edges[:, 0]) > 0)
    # The first corner of each CIE is side A's edge start: nodes ascend with the CIE number.
    assert np.all(np.diff(breakable.cie_nodes[:, 0]) > 0)


def test_insert_refuses_breakable_and_bad_meshes():
    nodes, quads = mesh_rectangle(1.0, 1.0, 2, 2)
    breakable = insert_cohesive_elements(make_mesh(nodes, quads))
    with pytest.raises(ValueError, match="already has cohesive"):
        insert_cohesive_elements(breakable)
    # Three elements on one edge (0-1): two above it, one below.
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [1, -1], [0, -1], [1, 2], [0, 2]], float)
    nonmanifold = make_mesh(pts, [[0, 1, 2, 3], [1, 0, 5, 4], [0, 1, 6, 7]])
    with pytest.raises(ValueError, match="more than two"):
        insert_cohesive_elements(nonmanifold)
    # Two overlapping elements that run their shared edge the same way.
    same_way = make_mesh(pts, [[0, 1, 2, 3], [0, 1, 6, 7]])
    with pytest.raises(ValueError, match="same way"):
        insert_cohesive_elements(same_way)


# --------------------------------------------------------------------------------------------
# Simulation.fragment_id
# --------------------------------------------------------------------------------------------


def test_fragment_id_unbreakable_one_per_body():
    mesh = three_body_mesh()
    sim = Simulation(mesh, Material())
    np.testing.assert_array_equal(sim.fragment_id(), mesh.element_body)
    # Bodies numbered out of element order: ids follow the first element of each fragment.
    sq_nodes, sq_quad = mesh_rectangle(1.0, 1.0, 1, 1)  # body 1 (element 0)
    pair_nodes, pair_quads = mesh_rectangle(2.0, 1.0, 2, 1, origin=(3.0, 0.0))  # body 0
    third_nodes, third_quad = mesh_rectangle(1.0, 1.0, 1, 1, origin=(0.0, 3.0))  # body 2
    shuffled = make_mesh(
        np.vstack([sq_nodes, pair_nodes, third_nodes]),
        np.vstack([sq_quad, pair_quads[:1] + 4, third_quad + 10, pair_quads[1:] + 4]),
        [1, 0, 2, 0])
    sim = Simulation(shuffled, Material())
    np.testing.assert_array_equal(sim.fragment_id(), [0, 1, 2, 1])


def test_fragment_id_breakable_split_by_a_line():
    nx, ny = 6, 3
    width, height = 0.006, 0.003
    nodes, quads = mesh_rectangle(width, height, nx, ny)
    disc_nodes, disc_quads = mesh_disc(0.004, 0.0015)
    mesh = insert_cohesive_elements(
        combine_meshes([(nodes, quads), (disc_nodes + [0.01, 0.0], disc_quads)]))
    sim = Simulation(mesh, Material())
    body = mesh.element_body
    np.testing.assert_array_equal(sim.fragment_id(), body)

    pos = mesh.reference_position
    cn = mesh.cie_nodes
    x_cut = 4 * width / nx
    on_line = (np.isclose(pos[cn[:, 0], 0], x_cut) & np.isclose(pos[cn[:, 1], 0], x_cut)
               & (mesh.cie_body == 0))
    assert on_line.sum() == ny

    # A cut that stops one element short of the far side leaves the block in one piece.
    partial = np.flatnonzero(on_line)[:-1]
    sim.cie_state.cie_failure_step[partial] = 0
    np.testing.assert_array_equal(sim.fragment_id(), body)

    sim.cie_state.cie_failure_step[on_line] = 0
    fragments = sim.fragment_id()
    centroid_x = pos[mesh.element_nodes].mean(axis=1)[:, 0]
    left = (body == 0) & (centroid_x < x_cut)
    right = (body == 0) & (centroid_x > x_cut)
    assert len(np.unique(fragments)) == 3
    assert np.all(fragments[left] == 0) and np.all(fragments[right] == 1)
    assert np.all(fragments[body == 1] == 2)

    # Against a breadth-first search over the intact CIEs, with random extra failures.
    rng = np.random.default_rng(7)
    sim.cie_state.cie_failure_step[rng.random(mesh.n_cie) < 0.4] = 5
    intact = sim.cie_state.cie_failure_step < 0
    expected = bfs_fragments(mesh.n_elements, mesh.cie_elements[intact].tolist())
    np.testing.assert_array_equal(sim.fragment_id(), expected)
