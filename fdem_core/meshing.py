"""All-quadrilateral meshes of convex particles.

Every particle of an assembly is meshed once, before any time stepping, so this module is plain
NumPy/SciPy (no Numba). The route (DESIGN.md section 1, step 2), with ``h`` the target quad edge
length and ``s = TRIANGLE_SPACING_FACTOR * h`` the spacing of an auxiliary triangulation:

1. the polygon boundary is cut into equal segments of at most ``s/2`` per edge; these are the
   boundary edges of the final mesh. Boundary nodes alternate between vertices of the auxiliary
   triangulation and nodes that stand in for the midpoints of its boundary edges. Sharp polygon
   corners are always triangulation vertices; blunt ones may be "midpoints", which lets a short
   polygon edge share a triangle edge with its neighbour instead of producing a sliver triangle;
2. interior points are placed on a jittered triangular lattice of spacing ``s``, keeping a band of
   about ``s/2`` free along the boundary;
3. the points are triangulated (Delaunay: the polygon is convex, so the hull of the boundary
   points is the triangulated domain). A triangle with two boundary edges at a blunt boundary
   point is flipped or bisected away, since it would give one quad with an angle near 180 degrees;
4. every triangle is split into three quads through its centroid and the midpoints of its edges
   (midpoints shared by two triangles are created once; on the boundary the stand-in nodes of
   step 1 are used), so a triangle of edge ``s`` gives quads of edge ``s/2`` and ``s/(2 sqrt 3)``;
5. the interior nodes are smoothed: guarded Laplacian sweeps, then a local optimisation that
   raises the smallest scaled Jacobian around the worst nodes. Boundary nodes never move, so the
   mesh covers the polygon exactly.

Element quality is bounded by the polygon itself: a corner sharper than the smallest acceptable
angle stays in one quad, and edges much shorter than ``h`` force small elements. The assembly
generator merges tiny edges for this reason.

All lengths are in metres, areas in m^2, angles returned by the quality functions in degrees.
Node coordinates are ``float64`` arrays of shape ``(n_nodes, 2)``; connectivities are ``int64``
arrays of shape ``(n_elements, 4)`` listing the corners counter-clockwise.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np
from scipy.spatial import Delaunay

__all__ = [
    "TRIANGLE_SPACING_FACTOR",
    "mesh_disc",
    "mesh_polygon",
    "mesh_rectangle",
    "polygon_area",
    "quad_quality",
    "quality_summary",
    "regular_polygon",
]

#: Spacing of the auxiliary triangulation over the target quad edge length ``h``. Splitting a
#: triangle of edge ``s`` gives quads with two edges ``s/2`` (vertex to midpoint) and two edges
#: ``s/(2 sqrt 3)`` (midpoint to centroid). With 2.5 the boundary quad edges are at most ``1.25 h``
#: and the mean quad edge comes out close to ``h`` after smoothing (0.75 h to 1.25 h over random
#: particles of 6 to 10 elements per diameter), so ``h`` reads as "elements per diameter".
TRIANGLE_SPACING_FACTOR = 2.5

# Interior lattice points closer than this fraction of the triangulation spacing to the boundary
# are dropped, so no sliver triangle forms between the boundary and the first lattice row.
_BOUNDARY_CLEARANCE = 0.55
# Amplitude of the lattice jitter (fraction of the spacing). It only breaks the co-circular ties of
# a perfect lattice, which would make the Delaunay diagonals depend on round-off.
_LATTICE_JITTER = 0.1
# The nodes of quads whose scaled Jacobian is below this value are handed to the local optimiser
# after the Laplacian sweeps (0.6 ~ all corner angles within [37, 143] degrees).
_OPTIMISE_BELOW = 0.6
# Polygon corners sharper than this (rad) are always vertices of the auxiliary triangulation;
# blunter ones may stand in for a boundary edge midpoint, whose two quads share the corner angle.
_ODD_CORNER_MIN_ANGLE = math.radians(120.0)
# A triangle with two boundary edges meeting at a boundary angle above this (rad) is removed.
_EAR_MAX_ANGLE = math.radians(120.0)


# ------------------------------------------------------------------------------------------------
# Argument checking
# ------------------------------------------------------------------------------------------------
def _as_positive_float(value, name):
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _as_int(value, name, minimum):
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def _as_points(array, name, min_rows=0):
    points = np.asarray(array)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2), got {points.shape}")
    if not (np.issubdtype(points.dtype, np.floating) or np.issubdtype(points.dtype, np.integer)):
        raise TypeError(f"{name} must hold real numbers, got dtype {points.dtype}")
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.shape[0] < min_rows:
        raise ValueError(f"{name} must have at least {min_rows} rows, got {points.shape[0]}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{name} must be finite")
    return points


def _as_quads(nodes, quads):
    nodes = _as_points(nodes, "nodes")
    quads_arr = np.asarray(quads)
    if quads_arr.ndim != 2 or quads_arr.shape[1] != 4:
        raise ValueError(f"quads must have shape (m, 4), got {quads_arr.shape}")
    if not np.issubdtype(quads_arr.dtype, np.integer):
        raise TypeError(f"quads must hold integers, got dtype {quads_arr.dtype}")
    quads_arr = np.ascontiguousarray(quads_arr, dtype=np.int64)
    if quads_arr.size and (quads_arr.min() < 0 or quads_arr.max() >= nodes.shape[0]):
        raise ValueError(f"quads must index rows of nodes (0..{nodes.shape[0] - 1})")
    return nodes, quads_arr


def _check_convex_ccw(vertices):
    """Raise ValueError unless ``vertices`` is a simple, convex, counter-clockwise polygon."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    scale = float(np.max(lengths))
    if scale == 0.0 or np.any(lengths <= 1e-12 * scale):
        raise ValueError("vertices must not contain repeated consecutive points")
    area = polygon_area(vertices)
    if area <= 0.0:
        raise ValueError(
            f"vertices must be ordered counter-clockwise (signed area {area:.6g} m^2 <= 0)"
        )
    previous = np.roll(edges, 1, axis=0)
    cross = previous[:, 0] * edges[:, 1] - previous[:, 1] * edges[:, 0]
    dot = np.sum(previous * edges, axis=1)
    # A tolerance lets exactly collinear vertices (180 degree corners) through.
    tol = 1e-12 * scale * scale
    if np.any(cross < -tol):
        corner = int(np.argmin(cross))
        raise ValueError(f"vertices must form a convex polygon (reflex corner at vertex {corner})")
    # All left turns is not enough: a star polygon turns left everywhere but winds twice.
    turning = float(np.sum(np.arctan2(cross, dot)))
    if abs(turning - 2.0 * np.pi) > 1e-6:
        raise ValueError(
            "vertices must form a simple convex polygon (the boundary winds more than once)"
        )
    return lengths


# ------------------------------------------------------------------------------------------------
# Geometry helpers
# ------------------------------------------------------------------------------------------------
def polygon_area(vertices):
    """Signed area of a polygon by the shoelace formula.

    Parameters
    ----------
    vertices : array_like, shape (k, 2)
        Polygon corners in order, m.

    Returns
    -------
    float
        Area, m^2; positive when the corners run counter-clockwise.
    """
    vertices = _as_points(vertices, "vertices")
    x = vertices[:, 0]
    y = vertices[:, 1]
    # Coordinates relative to the first corner: same value, less cancellation far from the origin.
    x = x - x[0]
    y = y - y[0]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def regular_polygon(diameter, n_sides, rotation=0.0):
    """Corners of a regular polygon centred at the origin.

    Parameters
    ----------
    diameter : float
        Diameter of the circumscribed circle, m.
    n_sides : int
        Number of sides (>= 3).
    rotation : float, optional
        Polar angle of the first corner, rad.

    Returns
    -------
    ndarray of float64, shape (n_sides, 2)
        Corners, counter-clockwise, m.
    """
    diameter = _as_positive_float(diameter, "diameter")
    n_sides = _as_int(n_sides, "n_sides", 3)
    if isinstance(rotation, bool) or not isinstance(rotation, Real) or not math.isfinite(rotation):
        raise ValueError(f"rotation must be a finite real number, got {rotation!r}")
    angles = float(rotation) + 2.0 * np.pi * np.arange(n_sides) / n_sides
    radius = 0.5 * diameter
    return np.column_stack((radius * np.cos(angles), radius * np.sin(angles)))


def _corner_geometry(points):
    """Corner cross products and adjacent edge lengths of quads given by corner coordinates.

    ``points`` has shape (..., 4, 2). Returns ``(cross, len_next, len_prev)``, each (..., 4):
    ``cross[..., i]`` is the Jacobian (twice the corner triangle area) at corner ``i``.
    """
    to_next = np.roll(points, -1, axis=-2) - points
    to_prev = np.roll(points, 1, axis=-2) - points
    cross = to_next[..., 0] * to_prev[..., 1] - to_next[..., 1] * to_prev[..., 0]
    len_next = np.hypot(to_next[..., 0], to_next[..., 1])
    len_prev = np.hypot(to_prev[..., 0], to_prev[..., 1])
    return cross, len_next, len_prev


def _min_scaled_jacobian(points):
    """Smallest corner scaled Jacobian of each quad; ``points`` has shape (..., 4, 2)."""
    cross, len_next, len_prev = _corner_geometry(points)
    denom = len_next * len_prev
    # A collapsed edge gives a degenerate element: report it as the worst possible value.
    scaled = np.where(denom > 0.0, cross / np.where(denom > 0.0, denom, 1.0), -1.0)
    return scaled.min(axis=-1)


# ------------------------------------------------------------------------------------------------
# Quality measures
# ------------------------------------------------------------------------------------------------
def quad_quality(nodes, quads):
    """Shape measures of every quadrilateral.

    Parameters
    ----------
    nodes : array_like, shape (n_nodes, 2)
        Node coordinates, m.
    quads : array_like of int, shape (n_elements, 4)
        Corner node indices, counter-clockwise.

    Returns
    -------
    dict of str to ndarray of float64, shape (n_elements,)
        ``min_angle``, ``max_angle``
            Smallest and largest interior corner angle, degrees (in (0, 360)); a corner whose
            Jacobian is negative (reflex or inverted) counts as more than 180 degrees.
        ``aspect_ratio``
            Longest over shortest edge, 1 for a square (inf for a collapsed edge).
        ``scaled_jacobian``
            Minimum over the corners of the corner Jacobian divided by the product of the two
            adjacent edge lengths, i.e. the smallest ``sin`` of the corner angles (signed): 1 for a
            rectangle, <= 0 for an inverted or degenerate element.
    """
    nodes, quads = _as_quads(nodes, quads)
    points = nodes[quads]
    to_next = np.roll(points, -1, axis=1) - points
    to_prev = np.roll(points, 1, axis=1) - points
    cross = to_next[..., 0] * to_prev[..., 1] - to_next[..., 1] * to_prev[..., 0]
    dot = np.sum(to_next * to_prev, axis=-1)
    # Angle from the next edge to the previous edge, counter-clockwise, in [0, 360).
    angles = np.degrees(np.mod(np.arctan2(cross, dot), 2.0 * np.pi))
    edge_lengths = np.hypot(to_next[..., 0], to_next[..., 1])
    shortest = edge_lengths.min(axis=1)
    longest = edge_lengths.max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect = np.where(shortest > 0.0, longest / np.where(shortest > 0, shortest, 1.0), np.inf)
    return {
        "min_angle": angles.min(axis=1),
        "max_angle": angles.max(axis=1),
        "aspect_ratio": aspect,
        "scaled_jacobian": _min_scaled_jacobian(points),
    }


def quality_summary(nodes, quads):
    """Extremes of :func:`quad_quality` over a mesh.

    Parameters
    ----------
    nodes : array_like, shape (n_nodes, 2)
        Node coordinates, m.
    quads : array_like of int, shape (n_elements, 4)
        Corner node indices, counter-clockwise.

    Returns
    -------
    dict of str to float
        ``<measure>_min`` and ``<measure>_max`` for each measure of :func:`quad_quality`
        (``min_angle``, ``max_angle``, ``aspect_ratio``, ``scaled_jacobian``), plus ``n_elements``.
        The figures that bound a mesh's quality are ``min_angle_min``, ``max_angle_max``,
        ``aspect_ratio_max`` and ``scaled_jacobian_min``.
    """
    quality = quad_quality(nodes, quads)
    if quality["min_angle"].size == 0:
        raise ValueError("quads must contain at least one element")
    summary = {}
    for name, values in quality.items():
        summary[f"{name}_min"] = float(values.min())
        summary[f"{name}_max"] = float(values.max())
    summary["n_elements"] = int(quality["min_angle"].size)
    return summary


# ------------------------------------------------------------------------------------------------
# Structured meshes
# ------------------------------------------------------------------------------------------------
def mesh_rectangle(width, height, nx, ny, origin=(0.0, 0.0)):
    """Structured mesh of a rectangle into ``nx * ny`` equal rectangles.

    Parameters
    ----------
    width, height : float
        Side lengths along x and y, m.
    nx, ny : int
        Number of elements along x and y (>= 1).
    origin : (float, float), optional
        Lower-left corner, m.

    Returns
    -------
    nodes : ndarray of float64, shape ((nx + 1) * (ny + 1), 2)
        Node coordinates, m; node ``i + j * (nx + 1)`` sits at column ``i``, row ``j``.
    quads : ndarray of int64, shape (nx * ny, 4)
        Corners counter-clockwise from the lower-left one; element ``i + j * nx``.
    """
    width = _as_positive_float(width, "width")
    height = _as_positive_float(height, "height")
    nx = _as_int(nx, "nx", 1)
    ny = _as_int(ny, "ny", 1)
    origin_arr = np.asarray(origin, dtype=np.float64)
    if origin_arr.shape != (2,) or not np.all(np.isfinite(origin_arr)):
        raise ValueError(f"origin must be two finite numbers, got {origin!r}")
    x = origin_arr[0] + width * np.arange(nx + 1) / nx
    y = origin_arr[1] + height * np.arange(ny + 1) / ny
    grid_x, grid_y = np.meshgrid(x, y)
    nodes = np.column_stack((grid_x.ravel(), grid_y.ravel()))
    column, row = np.meshgrid(np.arange(nx, dtype=np.int64), np.arange(ny, dtype=np.int64))
    lower_left = (column + row * (nx + 1)).ravel()
    quads = np.column_stack(
        (lower_left, lower_left + 1, lower_left + nx + 2, lower_left + nx + 1)
    ).astype(np.int64)
    return nodes, quads


# ------------------------------------------------------------------------------------------------
# Unstructured meshes of convex polygons
# ------------------------------------------------------------------------------------------------
def _corner_angles(vertices):
    """Interior angle at every corner of a counter-clockwise convex polygon, rad."""
    to_prev = np.roll(vertices, 1, axis=0) - vertices
    to_next = np.roll(vertices, -1, axis=0) - vertices
    cross = to_next[:, 0] * to_prev[:, 1] - to_next[:, 1] * to_prev[:, 0]
    # |cross|: a straight corner may have a cross product of -0 or -1e-20, which is still 180 deg.
    return np.arctan2(np.abs(cross), np.sum(to_next * to_prev, axis=1))


def _boundary_nodes(vertices, lengths, segment):
    """Boundary nodes of the quad mesh: the corners plus equal divisions of every edge.

    Every edge of length ``L`` is cut into at least ``ceil(L / segment)`` equal parts. The nodes
    alternate between vertices of the auxiliary triangulation (even positions) and the nodes that
    will take the place of the midpoints of its boundary edges (odd positions). A corner sharper
    than ``_ODD_CORNER_MIN_ANGLE`` must be a triangulation vertex (a midpoint node has just two
    quads, which share its angle), so an edge gets one extra part where that is needed to bring
    the next corner to an even position. The numbering starts at the sharpest corner.

    Returns ``(nodes, corner_position)``: (2 n, 2) coordinates counter-clockwise, and the
    position of every polygon corner in that list.
    """
    n_corners = vertices.shape[0]
    angles = _corner_angles(vertices)
    first = int(np.argmin(angles))
    must_be_even = angles < _ODD_CORNER_MIN_ANGLE
    pieces = []
    corner_position = np.empty(n_corners, dtype=np.int64)
    count = 0
    for step in range(n_corners):
        i = (first + step) % n_corners
        j = (i + 1) % n_corners
        corner_position[i] = count
        n_parts = max(1, int(math.ceil(lengths[i] / segment - 1e-9)))
        # The walk closes on the first corner, which is even by construction.
        if (count + n_parts) % 2 == 1 and (must_be_even[j] or j == first):
            n_parts += 1
        t = np.arange(n_parts, dtype=np.float64)[:, None] / n_parts
        pieces.append(vertices[i] + t * (vertices[j] - vertices[i]))
        count += n_parts
    return np.concatenate(pieces, axis=0), corner_position


def _interior_lattice(hull, spacing, rng):
    """Jittered triangular lattice points at least ``_BOUNDARY_CLEARANCE * spacing`` inside.

    ``hull`` is the convex polygon (counter-clockwise) the points must keep away from.
    """
    edges = np.roll(hull, -1, axis=0) - hull
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    inward = np.column_stack((-edges[:, 1], edges[:, 0])) / lengths[:, None]
    centre = hull.mean(axis=0)
    reach = float(np.max(np.hypot(*(hull - centre).T))) + spacing
    row_step = spacing * math.sqrt(3.0) / 2.0
    n_rows = int(math.ceil(reach / row_step))
    n_cols = int(math.ceil(reach / spacing)) + 1
    rows = np.arange(-n_rows, n_rows + 1)
    cols = np.arange(-n_cols, n_cols + 1)
    col_grid, row_grid = np.meshgrid(cols, rows)
    x = centre[0] + spacing * (col_grid + 0.5 * (row_grid % 2))
    y = centre[1] + row_step * row_grid
    lattice = np.column_stack((x.ravel(), y.ravel()))
    # The jitter is drawn for the whole grid before filtering, so the random stream consumed does
    # not depend on which points survive.
    lattice += rng.uniform(-_LATTICE_JITTER, _LATTICE_JITTER, size=lattice.shape) * spacing
    # Distance to the boundary of a convex polygon = smallest distance to its edge lines.
    offsets = lattice[:, None, :] - hull[None, :, :]
    distance = np.min(np.einsum("pkj,kj->pk", offsets, inward), axis=1)
    return lattice[distance >= _BOUNDARY_CLEARANCE * spacing]


def _triangulate(points, n_hull, spacing):
    """Delaunay triangles of ``points``, counter-clockwise.

    The first ``n_hull`` points are the corners of the convex hull, in counter-clockwise order;
    the triangulation must use every point and cover the hull exactly.
    """
    triangulation = Delaunay(points)
    if triangulation.coplanar.size:
        raise ValueError("vertices: the triangulation dropped some points (degenerate polygon)")
    triangles = triangulation.simplices.astype(np.int64)
    corners = points[triangles]
    twice_area = (corners[:, 1, 0] - corners[:, 0, 0]) * (corners[:, 2, 1] - corners[:, 0, 1]) - (
        corners[:, 1, 1] - corners[:, 0, 1]
    ) * (corners[:, 2, 0] - corners[:, 0, 0])
    clockwise = twice_area < 0.0
    triangles[clockwise] = triangles[clockwise][:, [0, 2, 1]]
    # Round-off can leave a zero-area triangle on three collinear hull points; drop it.
    keep = np.abs(twice_area) > 1e-9 * spacing * spacing
    triangles = triangles[keep]
    covered = 0.5 * float(np.sum(np.abs(twice_area[keep])))
    hull_area = polygon_area(points[:n_hull])
    if abs(covered - hull_area) > 1e-9 * hull_area:
        raise ValueError(
            "vertices: the triangulation does not cover the polygon (degenerate polygon)"
        )
    return triangles


def _remove_blunt_ears(points, triangles, n_hull, hull_midpoints):
    """Remove the triangles with two hull edges that meet at a blunt boundary angle.

    Such an "ear" at hull point ``A`` would give a single quad at ``A``, whose angle is the
    boundary angle there (between the boundary nodes on either side of ``A``), up to 180 degrees.
    The ear's third edge is flipped when the triangle beyond it has an interior third vertex;
    otherwise (thin parts of the polygon, where there is no interior point nearby) that edge is
    bisected by a new interior point. Either way ``A`` ends up in two triangles, so in two quads
    that share its angle. No step creates a new ear, so the loop ends.

    Returns the new ``(points, triangles)``; added points are appended at the end.
    """
    points = points.copy()
    triangles = triangles.copy()
    previous_mid = np.roll(hull_midpoints, 1, axis=0)
    to_next = hull_midpoints - points[:n_hull]
    to_prev = previous_mid - points[:n_hull]
    cross = to_next[:, 0] * to_prev[:, 1] - to_next[:, 1] * to_prev[:, 0]
    boundary_angle = np.arctan2(np.abs(cross), np.sum(to_next * to_prev, axis=1))
    blunt = boundary_angle > _EAR_MAX_ANGLE

    def blunt_ear():
        # Triangle t = (apex, after, before) counter-clockwise, with hull edges on both sides
        # of the apex: apex -> after and before -> apex.
        for t in range(triangles.shape[0]):
            for k in range(3):
                apex, after, before = (int(triangles[t, (k + m) % 3]) for m in range(3))
                if (
                    apex < n_hull
                    and blunt[apex]
                    and after == (apex + 1) % n_hull
                    and before == (apex - 1) % n_hull
                ):
                    return t, apex, after, before
        return None

    for _ in range(n_hull):
        ear = blunt_ear()
        if ear is None:
            break
        t, apex, after, before = ear
        # The neighbour across the edge (after, before) holds it as (before, after).
        holds = (triangles == before) & (np.roll(triangles, -1, axis=1) == after)
        neighbour = np.flatnonzero(holds.any(axis=1))
        if neighbour.size == 0:  # the polygon is a single triangle: nothing to flip
            break
        u = int(neighbour[0])
        far = int(triangles[u, (int(np.flatnonzero(holds[u])[0]) + 2) % 3])
        flipped = ((apex, after, far), (apex, far, before))
        if far >= n_hull and min(_twice_area(points, tri) for tri in flipped) > 0.0:
            triangles[t] = flipped[0]
            triangles[u] = flipped[1]
            continue
        # Flipping towards another hull point would only move the ear along the boundary.
        middle = points.shape[0]
        points = np.concatenate((points, 0.5 * (points[[before]] + points[[after]])), axis=0)
        triangles[t] = (apex, after, middle)
        triangles[u] = (before, middle, far)
        added = np.array([(apex, middle, before), (middle, after, far)], dtype=np.int64)
        triangles = np.concatenate((triangles, added), axis=0)
    return points, triangles


def _twice_area(points, triangle):
    a, b, c = (points[i] for i in triangle)
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _split_triangles(points, triangles, n_hull, hull_midpoints):
    """Split each triangle into three quads through its centroid and edge midpoints.

    The midpoint of the hull edge from hull point ``i`` to ``i + 1`` is replaced by
    ``hull_midpoints[i]`` (a node on the polygon boundary).

    Returns ``(nodes, quads, boundary)``: node coordinates ``[points, midpoints, centroids]``,
    counter-clockwise quads, and a boolean mask of the nodes on the mesh boundary.
    """
    n_points = points.shape[0]
    n_triangles = triangles.shape[0]
    # Edge k of triangle t runs from corner k to corner k+1.
    edge_ends = np.stack((triangles, np.roll(triangles, -1, axis=1)), axis=-1).reshape(-1, 2)
    keys = np.sort(edge_ends, axis=1)
    unique_edges, edge_of, edge_count = np.unique(
        keys, axis=0, return_inverse=True, return_counts=True
    )
    edge_of = edge_of.reshape(n_triangles, 3)
    midpoints = 0.5 * (points[unique_edges[:, 0]] + points[unique_edges[:, 1]])

    on_hull = edge_count == 1
    low = unique_edges[on_hull, 0]
    high = unique_edges[on_hull, 1]
    # A hull edge joins consecutive hull points: (i, i + 1), or (0, n_hull - 1) for the last one.
    start = np.where(high - low == 1, low, high)
    consecutive = (high < n_hull) & ((high - low == 1) | ((low == 0) & (high == n_hull - 1)))
    if not np.all(consecutive) or np.count_nonzero(on_hull) != n_hull:
        raise ValueError(
            "vertices: the triangulation boundary is not the polygon (degenerate polygon)"
        )
    midpoints[on_hull] = hull_midpoints[start]

    centroids = points[triangles].mean(axis=1)
    nodes = np.concatenate((points, midpoints, centroids), axis=0)
    mid_index = n_points + edge_of  # (t, 3): midpoint of edge k of triangle t
    centroid_index = n_points + unique_edges.shape[0] + np.arange(n_triangles, dtype=np.int64)
    quads = np.empty((n_triangles, 3, 4), dtype=np.int64)
    for k in range(3):
        quads[:, k, 0] = triangles[:, k]
        quads[:, k, 1] = mid_index[:, k]
        quads[:, k, 2] = centroid_index
        quads[:, k, 3] = mid_index[:, (k + 2) % 3]
    quads = quads.reshape(-1, 4)

    boundary = np.zeros(nodes.shape[0], dtype=bool)
    boundary[:n_hull] = True
    boundary[n_points + np.flatnonzero(on_hull)] = True
    return nodes, quads, boundary


def _node_neighbours(quads, n_nodes):
    """Unique mesh edges as a (n_edges, 2) array and the number of edges at each node."""
    pairs = np.stack((quads, np.roll(quads, -1, axis=1)), axis=-1).reshape(-1, 2)
    edges = np.unique(np.sort(pairs, axis=1), axis=0)
    degree = np.bincount(edges.ravel(), minlength=n_nodes)
    return edges, degree


def _laplacian_sweeps(nodes, quads, movable, iterations):
    """Guarded Jacobi Laplacian smoothing of the ``movable`` nodes.

    Each sweep moves every movable node to the mean of its edge neighbours, then undoes the moves
    around any element whose smallest scaled Jacobian would fall below both its current value and
    a floor of 0.5: plain Laplacian smoothing may invert or flatten elements near the boundary, and
    the guard keeps it from doing so.
    """
    edges, degree = _node_neighbours(quads, nodes.shape[0])
    safe_degree = np.maximum(degree, 1)[:, None]
    positions = nodes.copy()
    for _ in range(iterations):
        total = np.zeros_like(positions)
        # np.add.at accumulates in index order: the result does not depend on anything else.
        np.add.at(total, edges[:, 0], positions[edges[:, 1]])
        np.add.at(total, edges[:, 1], positions[edges[:, 0]])
        target = np.where(movable[:, None], total / safe_degree, positions)
        current_quality = _min_scaled_jacobian(positions[quads])
        floor = np.minimum(current_quality, 0.5)
        moved = movable.copy()
        while True:
            trial = np.where(moved[:, None], target, positions)
            trial_quality = _min_scaled_jacobian(trial[quads])
            worse = trial_quality < floor
            worse &= moved[quads].any(axis=1)
            if not worse.any():
                break
            moved[quads[worse].ravel()] = False
        positions = trial
    return positions


def _corner_sine(apex, towards_next, towards_prev):
    """Scaled Jacobian ``cross(next - apex, prev - apex) / (|next - apex| |prev - apex|)``."""
    a = towards_next - apex
    b = towards_prev - apex
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    denom = np.hypot(a[..., 0], a[..., 1]) * np.hypot(b[..., 0], b[..., 1])
    return np.where(denom > 0.0, cross / np.where(denom > 0.0, denom, 1.0), -1.0)


def _optimise_nodes(nodes, quads, movable, threshold, sweeps=3, max_steps=20):
    """Raise the worst scaled Jacobian around poorly shaped interior nodes.

    A compass search per node maximises the smallest scaled Jacobian of its incident quads (the
    smallest corner sine, so it pushes every angle away from both 0 and 180 degrees). It runs node
    by node in index order (deterministic) on the movable nodes of the elements whose scaled
    Jacobian is below ``threshold``; a node only moves when the patch minimum strictly improves,
    so no element is ever made worse than the worst one around it.
    """
    positions = nodes.copy()
    # For every (element, corner) slot, the element's corners seen from that corner:
    # next, opposite and previous node, counter-clockwise.
    order = np.argsort(quads.ravel(), kind="stable")
    slot_node = quads.ravel()[order]
    slot_element = order // 4
    slot_corner = order % 4
    first_slot = np.searchsorted(slot_node, np.arange(positions.shape[0] + 1))
    directions = np.array(
        [[math.cos(a), math.sin(a)] for a in np.arange(8) * (np.pi / 4.0)], dtype=np.float64
    )
    for _ in range(sweeps):
        quality = _min_scaled_jacobian(positions[quads])
        poor = np.unique(quads[quality < threshold].ravel())
        poor = poor[movable[poor]]
        if poor.size == 0:
            break
        for node in poor:
            slots = slice(first_slot[node], first_slot[node + 1])
            elements = slot_element[slots]
            corner = slot_corner[slots]
            ring = quads[elements[:, None], (corner[:, None] + np.arange(1, 4)) % 4]
            nxt = positions[ring[:, 0]]
            opp = positions[ring[:, 1]]
            prv = positions[ring[:, 2]]
            # The corner opposite the node does not depend on where the node goes.
            fixed = _corner_sine(opp, prv, nxt).min()

            def patch_quality(x):
                x = x[..., None, :]
                at_node = _corner_sine(x, nxt, prv)
                at_next = _corner_sine(nxt, opp, x)
                at_prev = _corner_sine(prv, x, opp)
                worst = np.minimum(np.minimum(at_node, at_next), at_prev).min(axis=-1)
                return np.minimum(worst, fixed)

            here = positions[node].copy()
            best = float(patch_quality(here))
            reach = np.hypot(*(np.concatenate((nxt, prv)) - here).T)
            step = 0.25 * float(reach.mean())
            smallest_step = 1e-2 * step
            for _ in range(max_steps):
                candidates = here + step * directions
                values = patch_quality(candidates)
                pick = int(np.argmax(values))
                if values[pick] > best:
                    best = float(values[pick])
                    here = candidates[pick]
                else:
                    step *= 0.5
                    if step < smallest_step:
                        break
            positions[node] = here
    return positions


def mesh_polygon(vertices, element_size, smoothing_iterations=20, seed=0):
    """All-quad mesh of a convex polygon.

    Parameters
    ----------
    vertices : array_like, shape (k, 2)
        Corners of a convex polygon, counter-clockwise, k >= 3, m.
    element_size : float
        Target quad edge length ``h``, m. The auxiliary triangulation has spacing
        ``s = TRIANGLE_SPACING_FACTOR * h``; each polygon edge of length ``L`` is cut into
        ``ceil(L / (s/2))`` equal boundary quad edges (one more where a sharp corner needs it).
        The mean quad edge length is close to ``h``.
    smoothing_iterations : int, optional
        Number of guarded Laplacian sweeps over the interior nodes (0 disables smoothing and the
        optimisation pass).
    seed : int, optional
        Seed of the jitter of the interior lattice. The same inputs give the same mesh bit for bit.

    Returns
    -------
    nodes : ndarray of float64, shape (n_nodes, 2)
        Node coordinates, m. The polygon corners are nodes; every boundary node lies on the
        polygon boundary, so the mesh area equals the polygon area to round-off.
    quads : ndarray of int64, shape (n_elements, 4)
        Corner node indices, counter-clockwise, every corner Jacobian positive.

    Raises
    ------
    ValueError
        If ``vertices`` has fewer than 3 corners, is clockwise, not convex or degenerate, if
        ``element_size`` is not positive, or if an element ends up with a non-positive corner
        Jacobian.
    """
    vertices = _as_points(vertices, "vertices")
    if vertices.shape[0] < 3:
        raise ValueError(f"vertices must have at least 3 corners, got {vertices.shape[0]}")
    element_size = _as_positive_float(element_size, "element_size")
    smoothing_iterations = _as_int(smoothing_iterations, "smoothing_iterations", 0)
    seed = _as_int(seed, "seed", 0)
    lengths = _check_convex_ccw(vertices)

    spacing = TRIANGLE_SPACING_FACTOR * element_size
    # At least six boundary nodes, so the triangulation has at least three hull points.
    segment = min(0.5 * spacing, float(np.sum(lengths)) / 6.0)
    boundary_nodes, _ = _boundary_nodes(vertices, lengths, segment)
    hull = boundary_nodes[0::2]
    rng = np.random.default_rng(seed)
    interior_points = _interior_lattice(hull, spacing, rng)
    points = np.concatenate((hull, interior_points), axis=0)
    triangles = _triangulate(points, hull.shape[0], spacing)
    stand_ins = boundary_nodes[1::2]
    points, triangles = _remove_blunt_ears(points, triangles, hull.shape[0], stand_ins)
    nodes, quads, boundary = _split_triangles(points, triangles, hull.shape[0], stand_ins)

    if smoothing_iterations > 0:
        movable = ~boundary
        nodes = _laplacian_sweeps(nodes, quads, movable, smoothing_iterations)
        nodes = _optimise_nodes(nodes, quads, movable, _OPTIMISE_BELOW)

    cross, _, _ = _corner_geometry(nodes[quads])
    bad = np.flatnonzero(np.any(cross <= 0.0, axis=1))
    if bad.size:
        raise ValueError(
            f"mesh_polygon: element {int(bad[0])} has a non-positive corner Jacobian "
            f"({bad.size} such elements); vertices or element_size give a degenerate mesh"
        )
    return nodes, quads


def mesh_disc(diameter, element_size, n_sides=None, smoothing_iterations=20, seed=0):
    """All-quad mesh of a disc approximated by a regular polygon.

    Parameters
    ----------
    diameter : float
        Diameter of the disc (circumscribed circle of the polygon), m.
    element_size : float
        Target quad edge length, m (see :func:`mesh_polygon`).
    n_sides : int, optional
        Number of polygon sides (>= 3). By default the even number next above
        ``pi * diameter / (0.5 * TRIANGLE_SPACING_FACTOR * element_size)`` (at least 6): every
        side is then one boundary quad edge, as long as the boundary edges of
        :func:`mesh_polygon`.
    smoothing_iterations, seed : int, optional
        Passed to :func:`mesh_polygon`.

    Returns
    -------
    nodes : ndarray of float64, shape (n_nodes, 2)
        Node coordinates, m, disc centred at the origin.
    quads : ndarray of int64, shape (n_elements, 4)
        Corner node indices, counter-clockwise.
    """
    diameter = _as_positive_float(diameter, "diameter")
    element_size = _as_positive_float(element_size, "element_size")
    if n_sides is None:
        # Sides as long as the boundary quad edges of mesh_polygon, so every side is one quad
        # edge; an even count lets the corners alternate between triangulation vertices and
        # midpoint nodes without an extra division.
        segment = 0.5 * TRIANGLE_SPACING_FACTOR * element_size
        n_sides = max(6, int(math.ceil(math.pi * diameter / segment)))
        n_sides += n_sides % 2
    else:
        n_sides = _as_int(n_sides, "n_sides", 3)
    vertices = regular_polygon(diameter, n_sides)
    return mesh_polygon(
        vertices, element_size, smoothing_iterations=smoothing_iterations, seed=seed
    )
