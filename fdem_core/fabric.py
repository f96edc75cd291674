"""Fabric and gradation of a polygon assembly: what makes it a granular packing, not a jigsaw.

Plain NumPy/SciPy, run once per assembly (loose and compacted), so a specimen file says what
it is made of:

* **Gradation indices** (:func:`size_indices`): d10, d50, d90 read off the mass (in 2D: area)
  passing curve of the grains' equivalent diameters, the spread ``d_max / d_min`` and the
  uniformity ``d60 / d10``.
* **Facing-edge angles** (:func:`facing_edge_angles`): for a pair of neighbouring grains, the
  edge of each that the branch line between their centroids crosses, and the angle between the
  two edges' lines, folded into [0, 90] degrees. A tessellation shrunk in place gives angles
  near 0 (its neighbours share a cell wall); grains turned independently give a broad spread,
  the same as the same grains turned again at random (:func:`turned_independently`).
* **Face-contact fraction** (:func:`face_contact_fraction`): the share of the grains' perimeter
  that lies within a small gap of a near-parallel edge of another grain. Rockfill grains touch
  at corners and along short stretches; a re-assembled jigsaw touches along whole faces.
* **Neighbours** (:func:`neighbour_pairs`): pairs of grains whose outlines come within a gap.

Lengths in m, angles in degrees.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

__all__ = [
    "FACE_ANGLE_TOLERANCE",
    "FACE_GAP_FRACTION",
    "NEIGHBOUR_GAP_FRACTION",
    "face_contact_fraction",
    "facing_edge_angles",
    "fabric_summary",
    "neighbour_pairs",
    "size_indices",
    "turned_independently",
]

#: Delaunay neighbours count as neighbours when their outlines come closer than this fraction of
#: the smaller grain's diameter (a loose cloud's gaps are a fraction of a grain; the edges across
#: the box boundary or a large void are longer).
NEIGHBOUR_GAP_FRACTION = 0.5
#: A stretch of outline is in face contact when another grain's edge lies within this fraction
#: of the median grain diameter (a contact overlap at these pressures is far below it) ...
FACE_GAP_FRACTION = 0.02
#: ... and that edge's line is within this angle (degrees) of the stretch's own.
FACE_ANGLE_TOLERANCE = 10.0
# Points sampled per median grain diameter along every edge for the face-contact fraction.
_SAMPLES_PER_DIAMETER = 40
# Bins of the facing-edge angle histogram recorded in assembly files (degrees).
HISTOGRAM_BINS = np.linspace(0.0, 90.0, 10)


def _polygons(polygons):
    out = []
    for index, polygon in enumerate(polygons):
        array = np.asarray(polygon, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != 2 or len(array) < 3:
            raise ValueError(f"polygons[{index}] must have shape (k >= 3, 2), got {array.shape}")
        out.append(array)
    if not out:
        raise ValueError("polygons is empty")
    return out


def _area_centroid(polygon):
    x, y = polygon[:, 0] - polygon[0, 0], polygon[:, 1] - polygon[0, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * float(np.sum(cross))
    if area == 0.0:
        return 0.0, polygon.mean(axis=0)
    return area, polygon[0] + np.array([float(np.sum((x + xn) * cross)),
                                        float(np.sum((y + yn) * cross))]) / (6.0 * area)


def size_indices(diameters) -> dict:
    """Gradation indices of a set of grains by mass (area) passing.

    Parameters
    ----------
    diameters : array_like, shape (n,)
        Equivalent grain diameters, m.

    Returns
    -------
    dict
        ``d10``, ``d50``, ``d60``, ``d90`` (m): the sizes below which 10, 50, 60, 90 % of the
        grain area lies (the passing curve through ``(d_k, P_k)`` of the sorted grains,
        ``P_k`` the area fraction of grains up to ``d_k``, linear between them);
        ``d_min``, ``d_max`` (m); ``size_spread`` = d_max / d_min; ``uniformity`` =
        d60 / d10 (1); ``n_particles``.
    """
    d = np.sort(np.asarray(diameters, dtype=np.float64).ravel())
    if d.size == 0 or not np.all(np.isfinite(d) & (d > 0.0)):
        raise ValueError("diameters must be a non-empty array of finite sizes > 0")
    passing = np.cumsum(d**2) / float(np.sum(d**2))
    # The curve starts at (d_min, 0): the smallest grain's own area lies between d_min and d_min.
    sizes = np.concatenate(([d[0]], d))
    fractions = np.concatenate(([0.0], passing))
    out = {f"d{p}": float(np.interp(p / 100.0, fractions, sizes)) for p in (10, 50, 60, 90)}
    out.update(d_min=float(d[0]), d_max=float(d[-1]), size_spread=float(d[-1] / d[0]),
               uniformity=out["d60"] / out["d10"], n_particles=int(d.size))
    return out


def _distance_point_segments(points, a, b):
    """Distance of every point (n, 2) to every segment a-b (m, 2): shape (n, m)."""
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(rel * ab[None, :, :], axis=2) / length2[None, :], 0.0, 1.0)
    nearest = a[None, :, :] + t[..., None] * ab[None, :, :]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2)


def _outline_distance(p, q):
    """Smallest distance between two convex outlines (0 where they overlap)."""
    d = min(_distance_point_segments(p, q, np.roll(q, -1, axis=0)).min(),
            _distance_point_segments(q, p, np.roll(p, -1, axis=0)).min())
    # A corner of one inside the other: overlapping (contact penetration).
    for inner, outer in ((p, q), (q, p)):
        edges = np.roll(outer, -1, axis=0) - outer
        rel = inner[:, None, :] - outer[None, :, :]
        cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
        if np.any(np.all(cross >= 0.0, axis=1)):
            return 0.0
    return float(d)


def neighbour_pairs(polygons, gap_fraction: float = NEIGHBOUR_GAP_FRACTION) -> np.ndarray:
    """Pairs of neighbouring grains: Delaunay neighbours whose outlines come close.

    Two grains are neighbours when their centroids share an edge of the Delaunay triangulation
    (natural neighbours: every grain gets its ring, in a loose cloud as in a dense packing) and
    the gap between their outlines is at most ``gap_fraction`` times the smaller grain's
    equivalent diameter (which drops the long edges across the box boundary and large voids).

    Parameters
    ----------
    polygons : sequence of ndarray, shape (k_i, 2)
        Convex grain outlines, m.
    gap_fraction : float
        Largest gap over the smaller grain's equivalent diameter (>= 0).

    Returns
    -------
    ndarray of int64, shape (n_pairs, 2)
        ``(a, b)`` with ``a < b``, sorted.
    """
    polygons = _polygons(polygons)
    if not gap_fraction >= 0.0:
        raise ValueError(f"gap_fraction must be >= 0, got {gap_fraction}")
    centroids, diameters = [], []
    for polygon in polygons:
        area, centroid = _area_centroid(polygon)
        centroids.append(centroid)
        diameters.append(math.sqrt(4.0 * abs(area) / math.pi))
    centroids, diameters = np.asarray(centroids), np.asarray(diameters)
    try:
        simplices = Delaunay(centroids).simplices
    except (QhullError, ValueError):
        # fewer than three grains, or all centroids on a line: every pair is a candidate
        n = len(polygons)
        candidates = {(a, b) for a in range(n) for b in range(a + 1, n)}
    else:
        candidates = set()
        for i, j in ((0, 1), (1, 2), (2, 0)):
            for a, b in zip(simplices[:, i], simplices[:, j]):
                candidates.add((int(min(a, b)), int(max(a, b))))
    pairs = [(a, b) for a, b in sorted(candidates)
             if _outline_distance(polygons[a], polygons[b])
             <= gap_fraction * min(diameters[a], diameters[b])]
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def _counter_clockwise(polygon):
    """The outline counter-clockwise, without repeated corners."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    polygon = polygon[np.hypot(edges[:, 0], edges[:, 1]) > 0.0]
    return polygon if _area_centroid(polygon)[0] >= 0.0 else polygon[::-1]


def _crossed_edge_direction(polygon, centroid, towards):
    """Unit direction of the edge of ``polygon`` (counter-clockwise, no repeated corners) that
    the ray from its centroid towards ``towards`` crosses."""
    direction = towards - centroid
    rel = polygon - centroid
    # Angular position of every corner about the centroid, relative to the ray.
    angles = np.mod(np.arctan2(rel[:, 1], rel[:, 0]) - math.atan2(direction[1], direction[0]),
                    2.0 * math.pi)
    k = len(polygon)
    for i in range(k):
        j = (i + 1) % k
        start, end = angles[i], angles[j]
        # Counter-clockwise outline: the ray (angle 0) lies on the edge whose start is just
        # below 2 pi (or at 0) and whose end is past 0.
        if start >= end:
            edge = polygon[j] - polygon[i]
            return edge / np.linalg.norm(edge)
    edge = polygon[1] - polygon[0]
    return edge / np.linalg.norm(edge)


def facing_edge_angles(polygons, pairs) -> np.ndarray:
    """Angle (degrees, in [0, 90]) between the facing edges of each pair of grains.

    The facing edge of grain ``a`` towards ``b`` is the edge that the segment from ``a``'s
    centroid to ``b``'s crosses (and vice versa); the angle is that between the two edges'
    lines. Defined whether or not the grains overlap, so the same pairs can be compared before
    and after a change of orientation (:func:`turned_independently`).

    Parameters
    ----------
    polygons : sequence of ndarray, shape (k_i, 2)
        Convex outlines, m (either orientation; repeated corners are dropped).
    pairs : array_like of int, shape (n_pairs, 2)

    Returns
    -------
    ndarray of float64, shape (n_pairs,)
    """
    polygons = [_counter_clockwise(polygon) for polygon in _polygons(polygons)]
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if pairs.size and (pairs.min() < 0 or pairs.max() >= len(polygons)):
        raise ValueError(f"pairs must index 0..{len(polygons) - 1}")
    centroids = [_area_centroid(polygon)[1] for polygon in polygons]
    out = np.empty(len(pairs))
    for n, (a, b) in enumerate(pairs):
        ta = _crossed_edge_direction(polygons[a], centroids[a], centroids[b])
        tb = _crossed_edge_direction(polygons[b], centroids[b], centroids[a])
        cosine = min(1.0, abs(float(ta @ tb)))
        out[n] = math.degrees(math.acos(cosine))
    return out


def turned_independently(polygons, rng) -> list:
    """The same grains, each turned about its centroid by an independent uniform angle.

    The reference distribution for :func:`facing_edge_angles`: grains whose orientations are
    independent of their neighbours' give facing-edge angles distributed like these.
    """
    out = []
    for polygon in _polygons(polygons):
        _, centroid = _area_centroid(polygon)
        angle = rng.uniform(0.0, 2.0 * math.pi)
        c, s = math.cos(angle), math.sin(angle)
        out.append(centroid + (polygon - centroid) @ np.array([[c, s], [-s, c]]))
    return out


def face_contact_fraction(polygons, gap: float | None = None,
                          angle_tolerance: float = FACE_ANGLE_TOLERANCE) -> float:
    """Share of the grains' total perimeter that is in face-to-face contact, 1.

    A point of an outline is in face contact where an edge of another grain lies within
    ``gap`` of it, facing it: that edge's line is within ``angle_tolerance`` of the point's own
    edge and runs the opposite way (outlines counter-clockwise).
    Points are sampled evenly along every edge.

    Parameters
    ----------
    polygons : sequence of ndarray, shape (k_i, 2)
        Convex outlines, m.
    gap : float, optional
        Largest gap (m); default ``FACE_GAP_FRACTION`` times the median grain diameter.
    angle_tolerance : float
        Degrees, in (0, 90).
    """
    polygons = _polygons(polygons)
    if not 0.0 < angle_tolerance < 90.0:
        raise ValueError(f"angle_tolerance must be in (0, 90) degrees, got {angle_tolerance}")
    diameters = np.array([math.sqrt(4.0 * abs(_area_centroid(p)[0]) / math.pi)
                          for p in polygons])
    median = float(np.median(diameters))
    if gap is None:
        gap = FACE_GAP_FRACTION * median
    if not gap > 0.0:
        raise ValueError(f"gap must be > 0, got {gap}")
    spacing = median / _SAMPLES_PER_DIAMETER
    cos_tolerance = math.cos(math.radians(angle_tolerance))
    starts = np.concatenate(polygons)
    ends = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
    owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(polygons)])
    directions = ends - starts
    lengths = np.linalg.norm(directions, axis=1)
    directions = directions / np.maximum(lengths, 1e-300)[:, None]
    midpoints = 0.5 * (starts + ends)
    tree = cKDTree(midpoints)
    reach = 0.5 * float(lengths.max()) + gap
    total = float(lengths.sum())
    touching = 0.0
    for e in range(len(starts)):
        n = max(1, int(math.ceil(lengths[e] / spacing)))
        t = (np.arange(n) + 0.5) / n
        points = starts[e] + t[:, None] * (ends[e] - starts[e])
        near = np.array(tree.query_ball_point(midpoints[e], reach + 0.5 * lengths[e]),
                        dtype=np.int64)
        # Facing edges of two counter-clockwise outlines run in opposite directions (a
        # collinear edge of a neighbour on the same side runs the same way: no contact).
        near = near[(owner[near] != owner[e])
                    & (directions[near] @ directions[e] <= -cos_tolerance)]
        if near.size == 0:
            continue
        distance = _distance_point_segments(points, starts[near], ends[near]).min(axis=1)
        touching += lengths[e] * float(np.mean(distance <= gap))
    return touching / total


def fabric_summary(polygons, diameters, rng=None) -> dict:
    """The fabric and gradation attributes an assembly file records.

    Returns
    -------
    dict
        :func:`size_indices` (prefixed ``gradation_``), ``n_neighbour_pairs``,
        ``facing_edge_angle_median`` (degrees), ``facing_edge_angle_below_10`` (fraction of
        pairs with facing edges within 10 degrees of parallel), ``facing_edge_angle_histogram``
        (counts in the bins ``facing_edge_angle_bins``, degrees), ``face_contact_fraction``.
    """
    indices = size_indices(diameters)
    pairs = neighbour_pairs(polygons)
    angles = facing_edge_angles(polygons, pairs)
    counts, _ = np.histogram(angles, bins=HISTOGRAM_BINS)
    out = {f"gradation_{key}": value for key, value in indices.items()}
    out.update(
        n_neighbour_pairs=int(len(pairs)),
        facing_edge_angle_median=float(np.median(angles)) if len(angles) else math.nan,
        facing_edge_angle_below_10=float(np.mean(angles < 10.0)) if len(angles) else math.nan,
        facing_edge_angle_histogram=counts.astype(np.int64),
        facing_edge_angle_bins=HISTOGRAM_BINS.copy(),
        face_contact_fraction=face_contact_fraction(polygons),
    )
    return out
