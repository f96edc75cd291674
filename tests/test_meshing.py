"""Tests of fdem_core.meshing: all-quad meshes of convex particles and their quality measures.

The mesh checks use slow, obviously correct reference code written here (edge counting, corner
angles by arccos, distances to the polygon edges), not the module's own helpers.
"""

import math
from collections import Counter

import numpy as np
import pytest

from fdem_core import meshing
from fdem_core.meshing import (
    mesh_disc,
    mesh_polygon,
    mesh_rectangle,
    polygon_area,
    quad_quality,
    quality_summary,
    regular_polygon,
)

# Quality targets for well-shaped particles (every corner angle in this range, scaled Jacobian
# above the floor). sin(25 deg) = 0.42, so the angle bound is the stricter one.
MIN_ANGLE = 25.0
MAX_ANGLE = 155.0
MIN_SCALED_JACOBIAN = 0.4


# ------------------------------------------------------------------------------------------------
# Reference helpers
# ------------------------------------------------------------------------------------------------
def reference_area(points):
    """Shoelace area by an explicit loop, coordinates taken about the first point."""
    x0, y0 = points[0]
    total = 0.0
    for i in range(len(points)):
        xa, ya = points[i][0] - x0, points[i][1] - y0
        xb, yb = points[(i + 1) % len(points)][0] - x0, points[(i + 1) % len(points)][1] - y0
        total += xa * yb - xb * ya
    return 0.5 * total


def reference_corners(quad_points):
    """Corner angles (deg, reflex > 180) and sines of one quad, by arccos, corner by corner."""
    angles, sines = [], []
    for i in range(4):
        p = quad_points[i]
        a = quad_points[(i + 1) % 4] - p
        b = quad_points[(i - 1) % 4] - p
        la, lb = math.hypot(*a), math.hypot(*b)
        cross = a[0] * b[1] - a[1] * b[0]
        cosine = max(-1.0, min(1.0, float(a @ b) / (la * lb)))
        angle = math.degrees(math.acos(cosine))
        angles.append(angle if cross >= 0.0 else 360.0 - angle)
        sines.append(cross / (la * lb))
    return angles, sines


def distance_to_boundary(point, vertices):
    """Distance from a point to the closest edge segment of a polygon."""
    best = math.inf
    for i in range(len(vertices)):
        a = vertices[i]
        b = vertices[(i + 1) % len(vertices)]
        ab = b - a
        t = min(1.0, max(0.0, float((point - a) @ ab) / float(ab @ ab)))
        best = min(best, math.hypot(*(point - (a + t * ab))))
    return best


def edge_counts(quads):
    """How many quads use each undirected edge."""
    counts = Counter()
    for quad in quads:
        for i in range(4):
            a, b = int(quad[i]), int(quad[(i + 1) % 4])
            counts[(min(a, b), max(a, b))] += 1
    return counts


def random_convex_polygon(rng):
    """Voronoi-like cell: 5-9 corners on a circle, radii 0.7..1.0, diameter 10-20 mm.

    The polar angles are jittered about even spacing; draws that are not strictly convex are
    rejected. The cell is placed anywhere in a 0.2 m box, as in an assembly.
    """
    while True:
        n_corners = int(rng.integers(5, 10))
        diameter = float(rng.uniform(0.010, 0.020))
        phase = rng.uniform(0.0, 2.0 * np.pi)
        steps = np.arange(n_corners) + rng.uniform(-0.35, 0.35, n_corners)
        angles = phase + 2.0 * np.pi * steps / n_corners
        radii = 0.5 * diameter * rng.uniform(0.7, 1.0, n_corners)
        centre = rng.uniform(0.0, 0.2, 2)
        vertices = centre + np.column_stack((radii * np.cos(angles), radii * np.sin(angles)))
        edges = np.roll(vertices, -1, axis=0) - vertices
        previous = np.roll(edges, 1, axis=0)
        cross = previous[:, 0] * edges[:, 1] - previous[:, 1] * edges[:, 0]
        if np.all(cross > 0.0):
            return vertices, diameter


def check_valid_mesh(nodes, quads, vertices, element_size):
    """Assert that (nodes, quads) is a conforming all-quad mesh of the convex polygon.

    Returns the worst corner angles and scaled Jacobian: (min angle, max angle, min sine).
    """
    assert nodes.dtype == np.float64 and nodes.ndim == 2 and nodes.shape[1] == 2
    assert quads.dtype == np.int64 and quads.ndim == 2 and quads.shape[1] == 4
    assert np.all(np.isfinite(nodes))
    n_nodes = nodes.shape[0]
    # Every node is used, every quad has four distinct nodes.
    assert np.array_equal(np.unique(quads), np.arange(n_nodes))
    assert all(len(set(quad.tolist())) == 4 for quad in quads)

    scale = float(np.max(np.ptp(vertices, axis=0)))
    centre = vertices.mean(axis=0)
    # No two nodes at the same place (a duplicated node would hide a crack in the mesh).
    gaps = np.hypot(*(nodes[:, None, :] - nodes[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() > 1e-3 * element_size

    # Conforming: interior edges in exactly two quads, boundary edges in one, and the boundary
    # edges form one closed loop (Euler characteristic of a disc: V - E + F = 1).
    counts = edge_counts(quads)
    assert set(counts.values()) <= {1, 2}
    assert n_nodes - len(counts) + quads.shape[0] == 1
    boundary_edges = [edge for edge, count in counts.items() if count == 1]
    degree = Counter(node for edge in boundary_edges for node in edge)
    assert set(degree.values()) == {2}

    # Boundary nodes on the polygon, every polygon corner a node, boundary length = perimeter.
    boundary_nodes = sorted(degree)
    for node in boundary_nodes:
        assert distance_to_boundary(nodes[node], vertices) <= 1e-12 * scale
    for corner in vertices:
        assert np.min(np.hypot(*(nodes - corner).T)) <= 1e-12 * scale
    perimeter = sum(
        math.hypot(*(vertices[(i + 1) % len(vertices)] - vertices[i])) for i in range(len(vertices))
    )
    boundary_length = sum(math.hypot(*(nodes[a] - nodes[b])) for a, b in boundary_edges)
    assert boundary_length == pytest.approx(perimeter, rel=1e-12)
    # Interior nodes strictly inside.
    interior = np.setdiff1d(np.arange(n_nodes), boundary_nodes)
    for node in interior:
        assert distance_to_boundary(nodes[node], vertices) > 1e-6 * element_size

    # Areas: every quad positive, their sum equals the polygon area.
    local = nodes - centre
    quad_areas = np.array([reference_area(local[quad]) for quad in quads])
    assert np.all(quad_areas > 0.0)
    assert quad_areas.sum() == pytest.approx(reference_area(vertices - centre), rel=1e-12)

    # Corner angles (counter-clockwise and convex: every sine positive).
    worst_min, worst_max, worst_sine = 180.0, 0.0, 1.0
    for quad in quads:
        angles, sines = reference_corners(nodes[quad])
        assert min(sines) > 0.0
        worst_min = min(worst_min, min(angles))
        worst_max = max(worst_max, max(angles))
        worst_sine = min(worst_sine, min(sines))
    return worst_min, worst_max, worst_sine


# ------------------------------------------------------------------------------------------------
# Geometry helpers
# ------------------------------------------------------------------------------------------------
def test_polygon_area_matches_reference_and_sign():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert polygon_area(square) == 2.0
    assert polygon_area(square[::-1]) == -2.0
    rng = np.random.default_rng(3)
    for _ in range(20):
        vertices, _ = random_convex_polygon(rng)
        expected = reference_area(vertices)
        assert polygon_area(vertices) == pytest.approx(expected, rel=1e-13)
        assert polygon_area(vertices + 100.0) == pytest.approx(expected, rel=1e-9)


def test_regular_polygon_geometry():
    diameter = 0.012
    for n_sides in (3, 4, 7, 24):
        vertices = regular_polygon(diameter, n_sides, rotation=0.3)
        assert vertices.shape == (n_sides, 2) and vertices.dtype == np.float64
        np.testing.assert_allclose(np.hypot(*vertices.T), 0.5 * diameter, rtol=1e-14)
        np.testing.assert_allclose(np.arctan2(vertices[0, 1], vertices[0, 0]), 0.3)
        expected = 0.5 * n_sides * (0.5 * diameter) ** 2 * math.sin(2.0 * math.pi / n_sides)
        assert polygon_area(vertices) == pytest.approx(expected, rel=1e-13)
        np.testing.assert_allclose(vertices.mean(axis=0), 0.0, atol=1e-17)
    with pytest.raises(ValueError, match="n_sides"):
        regular_polygon(diameter, 2)
    with pytest.raises(ValueError, match="diameter"):
        regular_polygon(-1.0, 5)


# ------------------------------------------------------------------------------------------------
# Quality measures
# ------------------------------------------------------------------------------------------------
def test_quad_quality_known_shapes():
    nodes = np.array(
        [
            [0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0],  # unit square
            [2.0, 0.0], [6.0, 0.0], [6.0, 2.0], [2.0, 2.0],  # 4 x 2 rectangle
            [0.0, 3.0], [1.0, 3.0], [1.5, 3.0 + math.sqrt(0.75)], [0.5, 3.0 + math.sqrt(0.75)],
        ]
    )
    quads = np.array([[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]])
    quality = quad_quality(nodes, quads)
    np.testing.assert_allclose(quality["min_angle"], [90.0, 90.0, 60.0])
    np.testing.assert_allclose(quality["max_angle"], [90.0, 90.0, 120.0])
    np.testing.assert_allclose(quality["aspect_ratio"], [1.0, 2.0, 1.0])
    np.testing.assert_allclose(quality["scaled_jacobian"], [1.0, 1.0, math.sqrt(0.75)])
    # Clockwise (inverted) element: negative scaled Jacobian, reflex angles.
    inverted = quad_quality(nodes, quads[:1, ::-1])
    assert inverted["scaled_jacobian"][0] == pytest.approx(-1.0)
    assert inverted["max_angle"][0] == pytest.approx(270.0)


def test_quad_quality_matches_reference_on_random_quads():
    rng = np.random.default_rng(11)
    n_quads = 200
    # Random quads: corners at sorted polar angles (mostly convex), some with one corner pulled
    # towards the centre past the diagonal (non-convex).
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, (n_quads, 4)), axis=1)
    radii = rng.uniform(0.3, 1.0, (n_quads, 4))
    radii[::5, 0] *= 0.05
    points = np.stack((radii * np.cos(angles), radii * np.sin(angles)), axis=-1)
    nodes = points.reshape(-1, 2) * 0.01 + 0.05
    quads = np.arange(4 * n_quads, dtype=np.int64).reshape(n_quads, 4)
    quality = quad_quality(nodes, quads)
    for k in range(n_quads):
        corners = nodes[quads[k]]
        angles_ref, sines_ref = reference_corners(corners)
        lengths = [math.hypot(*(corners[(i + 1) % 4] - corners[i])) for i in range(4)]
        assert quality["min_angle"][k] == pytest.approx(min(angles_ref), abs=1e-9)
        assert quality["max_angle"][k] == pytest.approx(max(angles_ref), abs=1e-9)
        assert quality["scaled_jacobian"][k] == pytest.approx(min(sines_ref), abs=1e-12)
        assert quality["aspect_ratio"][k] == pytest.approx(max(lengths) / min(lengths), rel=1e-12)
    assert np.any(quality["scaled_jacobian"] < 0.0)  # the non-convex ones were detected

    summary = quality_summary(nodes, quads)
    assert summary["n_elements"] == n_quads
    for name, values in quality.items():
        assert summary[f"{name}_min"] == values.min()
        assert summary[f"{name}_max"] == values.max()


def test_quad_quality_rejects_bad_input():
    nodes = np.zeros((4, 2))
    with pytest.raises(ValueError, match="quads"):
        quad_quality(nodes, np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="quads"):
        quad_quality(nodes, np.array([[0, 1, 2, 4]]))
    with pytest.raises(TypeError, match="quads"):
        quad_quality(nodes, np.array([[0.0, 1.0, 2.0, 3.0]]))
    with pytest.raises(ValueError, match="nodes"):
        quad_quality(np.zeros((4, 3)), np.array([[0, 1, 2, 3]]))


# ------------------------------------------------------------------------------------------------
# Structured rectangle
# ------------------------------------------------------------------------------------------------
def test_mesh_rectangle_structure():
    nodes, quads = mesh_rectangle(0.03, 0.02, 3, 4, origin=(0.1, -0.01))
    assert nodes.shape == (20, 2) and quads.shape == (12, 4)
    assert nodes.dtype == np.float64 and quads.dtype == np.int64
    np.testing.assert_allclose(nodes.min(axis=0), [0.1, -0.01])
    np.testing.assert_allclose(nodes.max(axis=0), [0.13, 0.01])
    quality = quad_quality(nodes, quads)
    np.testing.assert_allclose(quality["scaled_jacobian"], 1.0)
    np.testing.assert_allclose(quality["aspect_ratio"], 0.01 / 0.005)
    areas = [reference_area(nodes[quad]) for quad in quads]
    np.testing.assert_allclose(areas, 0.01 * 0.005, rtol=1e-12)  # positive: counter-clockwise
    # Node i + j (nx + 1) sits at column i, row j; element i + j nx starts at its lower left.
    np.testing.assert_allclose(nodes[1 + 2 * 4], [0.11, 0.0], atol=1e-15)
    np.testing.assert_array_equal(quads[1 + 2 * 3], [9, 10, 14, 13])
    counts = edge_counts(quads)
    assert sum(1 for c in counts.values() if c == 1) == 2 * (3 + 4)
    with pytest.raises(ValueError, match="nx"):
        mesh_rectangle(1.0, 1.0, 0, 2)
    with pytest.raises(ValueError, match="height"):
        mesh_rectangle(1.0, 0.0, 2, 2)


# ------------------------------------------------------------------------------------------------
# mesh_polygon: input checking
# ------------------------------------------------------------------------------------------------
SQUARE = np.array([[0.0, 0.0], [0.01, 0.0], [0.01, 0.01], [0.0, 0.01]])
DART = np.array([[0.0, 0.0], [0.01, 0.0], [0.003, 0.003], [0.0, 0.01]])
REPEATED = np.array([[0.0, 0.0], [0.01, 0.0], [0.01, 0.0], [0.0, 0.01]])


@pytest.mark.parametrize(
    ("vertices", "element_size", "message"),
    [
        (SQUARE[:2], 0.002, "vertices must have at least 3"),
        (SQUARE[::-1], 0.002, "vertices must be ordered counter-clockwise"),
        (DART, 0.002, "vertices must form a convex"),
        (REPEATED, 0.002, "vertices must not contain repeated"),
        (regular_polygon(0.01, 5)[[0, 2, 4, 1, 3]], 0.002, "vertices must form a simple convex"),
        (np.array([[0, 0], [0.01, np.nan], [0.0, 0.01]]), 0.002, "vertices must be finite"),
        (np.zeros((4, 3)), 0.002, r"vertices must have shape \(n, 2\)"),
        (SQUARE, 0.0, "element_size must be a finite number > 0"),
        (SQUARE, -0.001, "element_size must be a finite number > 0"),
        (SQUARE, math.inf, "element_size must be a finite number > 0"),
    ],
)
def test_mesh_polygon_rejects_bad_input(vertices, element_size, message):
    with pytest.raises(ValueError, match=message):
        mesh_polygon(vertices, element_size)


def test_mesh_polygon_rejects_bad_options():
    with pytest.raises(ValueError, match="smoothing_iterations"):
        mesh_polygon(SQUARE, 0.002, smoothing_iterations=-1)
    with pytest.raises(TypeError, match="seed"):
        mesh_polygon(SQUARE, 0.002, seed=1.5)
    with pytest.raises(TypeError, match="element_size"):
        mesh_polygon(SQUARE, "0.002")


def test_mesh_polygon_reports_an_inverted_element(monkeypatch):
    # Make the smoother throw one interior node far outside: the final check must name an element.
    def wreck(nodes, quads, movable, threshold):
        nodes = nodes.copy()
        nodes[np.flatnonzero(movable)[0]] += 1.0
        return nodes

    monkeypatch.setattr(meshing, "_optimise_nodes", wreck)
    with pytest.raises(ValueError, match=r"element \d+ has a non-positive corner Jacobian"):
        mesh_polygon(SQUARE, 0.002)


# ------------------------------------------------------------------------------------------------
# mesh_polygon: meshes
# ------------------------------------------------------------------------------------------------
def test_mesh_polygon_is_deterministic():
    vertices, diameter = random_convex_polygon(np.random.default_rng(5))
    first = mesh_polygon(vertices, diameter / 10, seed=7)
    second = mesh_polygon(vertices.copy(), diameter / 10, seed=7)
    assert first[0].tobytes() == second[0].tobytes()
    assert first[1].tobytes() == second[1].tobytes()
    # The seed moves the interior lattice, so another seed gives another (still valid) mesh.
    other = mesh_polygon(vertices, diameter / 10, seed=8)
    assert other[0].shape != first[0].shape or not np.array_equal(other[0], first[0])
    check_valid_mesh(*other, vertices, diameter / 10)


def test_mesh_polygon_quality_over_random_particles():
    """Property loop: 50 random Voronoi-like cells, 6 and 10 elements per diameter."""
    rng = np.random.default_rng(2024)
    worst_min, worst_max, worst_sine = 180.0, 0.0, 1.0
    for _ in range(50):
        vertices, diameter = random_convex_polygon(rng)
        for per_diameter in (6, 10):
            element_size = diameter / per_diameter
            nodes, quads = mesh_polygon(vertices, element_size)
            low, high, sine = check_valid_mesh(nodes, quads, vertices, element_size)
            worst_min, worst_max = min(worst_min, low), max(worst_max, high)
            worst_sine = min(worst_sine, sine)
            # Resolution: elements across the particle within a factor 1.5 of the request.
            quad_size = math.sqrt(reference_area(vertices - vertices[0]) / quads.shape[0])
            assert 1.0 / 1.5 < element_size / quad_size < 1.5
            edges = nodes[np.roll(quads, -1, axis=1)] - nodes[quads]
            mean_edge = float(np.mean(np.hypot(edges[..., 0], edges[..., 1])))
            assert 1.0 / 1.5 < mean_edge / element_size < 1.5
    assert worst_min >= MIN_ANGLE
    assert worst_max <= MAX_ANGLE
    assert worst_sine >= MIN_SCALED_JACOBIAN


@pytest.mark.parametrize(
    "vertices",
    [
        regular_polygon(0.01, 3),
        np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]]),
        SQUARE,
        np.array([[0.0, 0.0], [0.02, 0.0], [0.02, 0.005], [0.0, 0.005]]),
        np.array([[0.0, 0.0], [0.01, 0.0], [0.01, 0.0005], [0.005, 0.008], [0.0, 0.006]]),
        np.array([[0.0, 0.0], [0.005, 0.0], [0.01, 0.0], [0.01, 0.01], [0.0, 0.01]]),  # 180 deg
    ],
    ids=["equilateral", "right-triangle", "square", "rectangle-4-1", "short-edge", "straight"],
)
@pytest.mark.parametrize("per_diameter", [3, 6, 12])
def test_mesh_polygon_special_shapes(vertices, per_diameter):
    element_size = math.sqrt(4.0 * polygon_area(vertices) / math.pi) / per_diameter
    nodes, quads = mesh_polygon(vertices, element_size)
    low, high, sine = check_valid_mesh(nodes, quads, vertices, element_size)
    assert low >= MIN_ANGLE and high <= MAX_ANGLE and sine >= MIN_SCALED_JACOBIAN


def test_mesh_polygon_element_larger_than_particle():
    vertices = regular_polygon(0.01, 5, rotation=0.2)
    nodes, quads = mesh_polygon(vertices, 0.1)
    low, high, _ = check_valid_mesh(nodes, quads, vertices, 0.1)
    assert quads.shape[0] >= 3
    assert low >= MIN_ANGLE and high <= MAX_ANGLE


def test_smoothing_never_lowers_the_worst_element_below_its_floor():
    # The guarded Laplacian keeps each element at least min(its quality, 0.5) and the optimiser
    # only moves a node when the worst element around it improves.
    rng = np.random.default_rng(99)
    improved = 0
    for _ in range(10):
        vertices, diameter = random_convex_polygon(rng)
        raw_nodes, raw_quads = mesh_polygon(vertices, diameter / 8, smoothing_iterations=0)
        nodes, quads = mesh_polygon(vertices, diameter / 8)
        np.testing.assert_array_equal(quads, raw_quads)  # smoothing moves nodes only
        boundary = [n for edge, c in edge_counts(quads).items() if c == 1 for n in edge]
        np.testing.assert_array_equal(nodes[boundary], raw_nodes[boundary])
        before = quality_summary(raw_nodes, raw_quads)["scaled_jacobian_min"]
        after = quality_summary(nodes, quads)["scaled_jacobian_min"]
        assert after >= min(before, 0.5)
        improved += after > before
    assert improved >= 5


# ------------------------------------------------------------------------------------------------
# mesh_disc
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("per_diameter", [4, 6, 10, 16])
def test_mesh_disc(per_diameter):
    diameter = 0.015
    element_size = diameter / per_diameter
    nodes, quads = mesh_disc(diameter, element_size)
    counts = edge_counts(quads)
    boundary_edges = [edge for edge, c in counts.items() if c == 1]
    n_sides = len(boundary_edges)  # default: every side is one boundary quad edge
    assert n_sides % 2 == 0 and n_sides >= 6
    vertices = regular_polygon(diameter, n_sides)
    low, high, sine = check_valid_mesh(nodes, quads, vertices, element_size)
    assert low >= MIN_ANGLE and high <= MAX_ANGLE and sine >= MIN_SCALED_JACOBIAN
    lengths = [math.hypot(*(nodes[a] - nodes[b])) for a, b in boundary_edges]
    side = diameter * math.sin(math.pi / n_sides)
    np.testing.assert_allclose(lengths, side, rtol=1e-12)
    assert 0.75 * element_size < side <= 0.5 * meshing.TRIANGLE_SPACING_FACTOR * element_size
    quad_size = math.sqrt(polygon_area(vertices) / quads.shape[0])
    assert 1.0 / 1.5 < element_size / quad_size < 1.5


def test_mesh_disc_with_given_sides():
    nodes, quads = mesh_disc(0.01, 0.001, n_sides=7)
    vertices = regular_polygon(0.01, 7)
    check_valid_mesh(nodes, quads, vertices, 0.001)
    with pytest.raises(ValueError, match="n_sides"):
        mesh_disc(0.01, 0.001, n_sides=2)
    with pytest.raises(ValueError, match="element_size"):
        mesh_disc(0.01, 0.0)
