"""Loose assemblies of convex polygons from a power (Laguerre) tessellation of a box.

The first two steps of the experiment (generate, mesh). Everything here runs once, before any
time stepping, so the module is plain NumPy/SciPy (no Numba). From the ``assembly`` section of
a run configuration:

1. **Target sizes** (:func:`target_diameters`). A gradation is a sieve curve: ``P(d)`` is the
   *mass* (in 2D: area) fraction of particles with an equivalent diameter below ``d``. Since the
   area of a particle grows as ``d^2``, the *number* density of diameters is
   ``n(d) ~ P'(d) / d^2``. Sizes are drawn from ``n(d)`` by inverse-transform sampling with one
   draw per equal-probability stratum (stratified sampling: the sieve curve of a few hundred
   particles is then reproduced far better than by independent draws). Enough particles are
   drawn for their total area to be the loose solid fraction of the box area
   (:func:`loose_solid_fraction`: 0.40 for randomly turned grains, ``SHRINK_FACTOR^2`` for cells
   shrunk in place), so the number of grains follows from the box and the gradation. Without a
   gradation, ``n_particles`` equal sizes.
2. **Seed points** by random sequential addition, largest first: a disc of radius
   ``SEED_RADIUS_FACTOR * d / 2`` per particle, inside the box, overlapping no other disc (they
   cover ``(SEED_RADIUS_FACTOR * SHRINK_FACTOR)^2 ~ 40 %`` of the box, well below the ~55 %
   jamming limit of random sequential addition).
3. **Power diagram** of the disc centres, clipped to the box: cell ``i`` is the box clipped by
   the half-planes ``2 (p_j - p_i) . x <= |p_j|^2 - |p_i|^2 - w_j + w_i`` of every point ``j``
   that can cut it. The weights start at ``w = r^2`` (disjoint discs: each disc lies inside its
   own cell, so no cell is empty). At that loose disc coverage the cells are far from
   proportional to the discs (large particles get cells too small: d90 came out 20 % low on a
   Fuller curve), so the weights are then fitted by a damped Newton iteration until every cell
   has the area its particle needs, ``pi d^2 / (4 f^2)`` with ``f`` the expected particle over
   cell diameter (``SHRINK_FACTOR``, or ``sqrt(RANDOM_SOLID_FRACTION)`` refitted per grain), to
   1 %. Optional Lloyd sweeps move every point to its cell centroid and refit the weights
   (rounder cells). Then any
   cell more elongated than ``MAX_ELONGATION`` (a small cell squeezed into a strip between large
   ones; about 1 to 2 % of the cells of a 4:1 gradation, up to 8 to 16 times as long as wide,
   which the quad mesher cannot mesh well) is rounded out by local Lloyd steps: its point and
   its neighbours' move to their cell centroids and the weights are refitted.
4. **Clean-up** of every cell before shrinking: edges that would become shorter than
   ``MERGE_FRACTION * h`` (``h = d / elements_per_diameter``) are collapsed into their midpoint,
   corners above ``STRAIGHT_ANGLE`` are dropped and corners sharper than ``SHARP_ANGLE`` are cut
   off (a short chamfer of about ``h``), since the quad mesher cannot make good elements at a
   very sharp corner or along a tiny edge. Each operation replaces the polygon by the convex hull
   of points on its boundary, so the result stays convex and inside the cell.
5. **Place** the grain in its cell. ``assembly.orientation: random`` (the default): the
   cleaned cell is turned about its centroid by an angle drawn uniformly in [0, 2 pi) for each
   grain, before any geometry is known (so its orientation is independent of its
   neighbours'), and placed at the largest scale that fits the cell (a linear programme in the
   translation and the scale, :func:`_largest_turned_fit`), capped at the target diameter and
   at ``MAX_CELL_FRACTION`` of that largest fit, so a gap always opens. A turned cell fits
   itself only at about 0.6 to 0.75 of its size, so the target sizes fill
   ``RANDOM_SOLID_FRACTION`` (0.40) of the box; grains still short of their target have their
   cell areas raised and the cells are refitted (up to ``_FIT_ITERATIONS`` times). The loose
   cloud (void ratio about 1.5) is compacted into a packing by :mod:`fdem_core.compaction`.
   ``orientation: cell``: the cell is shrunk about its centroid to the particle (equivalent
   diameter the target ``d`` where the cell is large enough, else ``MAX_CELL_FRACTION`` times
   the cell's) and turned by at most ``MAX_TURN``; neighbours then keep the tessellation's
   parallel facing edges, and compaction slots them back into a jointed block mass (a
   jigsaw): kept only as the reference of :mod:`fdem_core.fabric`'s diagnostics.

Cleaning before shrinking (rather than after) keeps the equivalent diameter exactly at its
target where the cell allows it; merging on the cell uses the threshold
``MERGE_FRACTION * h`` divided by the shrink factor, so the particle's edges end up at least
``MERGE_FRACTION * h`` long.

:func:`mesh_particles` meshes every particle with :func:`fdem_core.meshing.mesh_polygon` and
checks every quad against bounds (angles in [25, 155] degrees, scaled Jacobian >= 0.4, edges
>= 0.2 h); where the mesh at ``h`` breaks one, a fixed list of nearby and finer sizes is tried
(about 6 % of particles at 6 elements per diameter), and a particle none of them meshes well is
reported by index: no bad element is ever passed on silently.

The same configuration and seed give the same assembly bit for bit (one ``numpy`` generator,
consumed in a fixed order; cells computed in a fixed order).

Lengths in m, areas in m^2, angles in degrees where public.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve
from scipy.optimize import linprog
from scipy.spatial import cKDTree

from .config import ConfigError
from .mesh import combine_meshes
from .meshing import mesh_polygon, quality_summary

__all__ = [
    "MAX_CELL_FRACTION",
    "MAX_ELONGATION",
    "ORIENTATIONS",
    "RANDOM_SOLID_FRACTION",
    "MERGE_FRACTION",
    "SEED_RADIUS_FACTOR",
    "SHARP_ANGLE",
    "SHRINK_FACTOR",
    "STRAIGHT_ANGLE",
    "ParticleSet",
    "assembly_quality",
    "box_for_particle_count",
    "expected_particle_count",
    "generate_particles",
    "loose_solid_fraction",
    "loose_void_ratio",
    "mass_passing",
    "requested_sizes",
    "mesh_particles",
    "target_diameters",
]

#: Nominal linear shrink factor from a cell to its particle in the ``cell`` orientation mode.
#: The target sizes fill ``SHRINK_FACTOR^2`` of the box: solid fraction 0.81, loose void ratio
#: 1/0.81 - 1 = 0.235.
SHRINK_FACTOR = 0.9
#: Solid fraction of the loose assembly in the ``random`` orientation mode (void ratio 1.5).
#: A power cell turned by a random angle fits inside itself only when scaled down to about 0.6
#: to 0.75 of its size (less for elongated cells); at a solid fraction of 0.40 (particle over
#: cell diameter 0.63) nearly every grain reaches its target size after the cell areas are
#: refitted, and the cloud is as loose as a random sequential addition of polygons.
RANDOM_SOLID_FRACTION = 0.40
#: Orientation modes of the generated grains (``assembly.orientation``).
ORIENTATIONS = ("random", "cell")
#: Seed disc radius over half the target diameter. Small enough that random sequential addition
#: succeeds easily (disc coverage 0.4 of the box), large enough to keep the points of large
#: particles well apart, so that the fitted power cells come out compact.
SEED_RADIUS_FACTOR = 0.7
#: Largest particle equivalent diameter over its cell's equivalent diameter.
MAX_CELL_FRACTION = 0.95
#: Particle edges shorter than this fraction of the target element size are merged. The quads
#: along a short edge get edges of a fraction of it; over 100 assemblies of 4:1 gradations at 6
#: elements per diameter, 0.75 rather than 0.5 raised the worst quad angle from 25.0 to 26.1
#: degrees and left no particle that mesh_particles could not mesh (one with 0.5).
MERGE_FRACTION = 0.75
#: Cells more elongated than this (diameter over smallest width) are rounded out by local Lloyd
#: steps; a square is 1.41, a 4:1 rectangle 4.1.
MAX_ELONGATION = 4.0
#: Corners with an interior angle above this (degrees) are dropped as nearly straight.
STRAIGHT_ANGLE = 175.0
#: Corners sharper than this (degrees) are chamfered: the mesher keeps a sharp corner inside one
#: quad, and quads must keep every angle >= 25 degrees.
SHARP_ANGLE = 50.0

# Mesh quality bounds checked by mesh_particles (defaults of its keyword arguments).
_MIN_ANGLE = 25.0
_MAX_ANGLE = 155.0
_MIN_SCALED_JACOBIAN = 0.4
_MIN_EDGE_FRACTION = 0.2
# Element sizes (over the target h) mesh_particles tries, in order, before it reports a particle
# as unmeshable within the quality bounds: first sizes near h (another boundary division), then
# finer ones, which the rare thin particle (a small cell squeezed between large ones, a few
# elements wide) needs.
_MESH_SIZE_FACTORS = (1.0, 0.95, 1.05, 0.9, 1.1, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6)
# Upper bound on the particle count of one assembly: a finer gradation is refused early, before
# the cost (seconds per thousand cells here, and far more in the solver) explodes.
_MAX_PARTICLES = 50_000
# Random sequential addition: candidate positions tried per disc before giving up.
_RSA_ATTEMPTS = 20_000
# Nearest neighbours clipped first; the rest follow from a ball query once the cell is small.
_FIRST_NEIGHBOURS = 12
# Points of the grid on which the number distribution of a smooth curve is tabulated.
_CURVE_GRID = 4097
# Damped Newton fit of the cell areas: relative tolerance and iteration cap.
_AREA_TOLERANCE = 0.01
_NEWTON_ITERATIONS = 30
# Sweeps of local Lloyd steps around thin cells.
_REPAIR_SWEEPS = 8
# Random orientation: refits of the cell areas until every grain reaches its target diameter
# within _FIT_TOLERANCE (relative); a grain still short after the last refit keeps the largest
# size that fits its cell (the achieved gradation is recorded by the assembly command).
_FIT_ITERATIONS = 10
_FIT_TOLERANCE = 0.005
# A grain given with a gradation may differ from the count the box and gradation give by this
# fraction (rounding, and a user's rough count) before the request is refused as inconsistent.
_COUNT_TOLERANCE = 0.05
# Chamfer length at a sharp corner, in target element sizes along the new edge.
_CHAMFER_EDGE = 1.0


# ------------------------------------------------------------------------------------------------
# Data
# ------------------------------------------------------------------------------------------------
@dataclass
class ParticleSet:
    """A loose assembly of convex polygons in a rectangular box.

    Attributes
    ----------
    polygons : list of ndarray of float64, shape (k_i, 2)
        Corners of particle ``i``, counter-clockwise, convex, m.
    diameters : ndarray of float64, shape (n_particles,)
        Equivalent diameter ``sqrt(4 A / pi)`` of every polygon, m.
    target_diameters : ndarray of float64, shape (n_particles,)
        Diameter drawn from the gradation for each particle (ascending), m.
    box : tuple of float
        ``(x_min, y_min, x_max, y_max)`` of the generation box, m.
    seed : int
        Seed of the random generator that produced the assembly.
    """

    polygons: list
    diameters: np.ndarray
    target_diameters: np.ndarray
    box: tuple
    seed: int

    @property
    def n_particles(self) -> int:
        return len(self.polygons)

    @property
    def areas(self) -> np.ndarray:
        """Area of every polygon, shape (n_particles,), m^2."""
        return np.array([_area_centroid(polygon)[0] for polygon in self.polygons])


# ------------------------------------------------------------------------------------------------
# Checking the configuration
# ------------------------------------------------------------------------------------------------
# Largest random turn of a particle inside its cell (rad), see _turn_within.
MAX_TURN = math.radians(20.0)


def _fail(key, message):
    raise ConfigError(f"{key}: {message}", [(key, message)])


def _positive(section, name, prefix):
    key = f"{prefix}.{name}"
    if name not in section:
        _fail(key, "missing; allowed: a number > 0")
    value = section[name]
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        _fail(key, f"{value!r} is not allowed; allowed: a finite number > 0")
    if value <= 0.0:
        _fail(key, f"{value!r} is not allowed; allowed: a number > 0")
    return float(value)


def _integer(section, name, prefix, minimum):
    key = f"{prefix}.{name}"
    value = section.get(name)
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        _fail(key, f"{value!r} is not allowed; allowed: an integer >= {minimum}")
    return int(value)


def _assembly_section(config):
    if not hasattr(config, "get"):
        raise TypeError(f"config must be a mapping, got {type(config).__name__}")
    section = config.get("assembly", config)
    if not hasattr(section, "get"):
        raise TypeError("config['assembly'] must be a mapping")
    return section


def _box_size(assembly):
    return _positive(assembly, "width", "assembly"), _positive(assembly, "height", "assembly")


def _mass_curve(gradation):
    """Knots ``(sizes, passing)`` of the sieve curve, piecewise linear between them.

    Validates the gradation (every message names the key and the allowed range). Smooth curves
    are tabulated on a fine geometric grid; a table is used as given, with ``(d_min, 0)`` put in
    front unless it starts there.
    """
    prefix = "assembly.gradation"
    if not hasattr(gradation, "get"):
        _fail(prefix, f"{gradation!r} is not allowed; allowed: a mapping or null")
    d_min = _positive(gradation, "d_min", prefix)
    d_max = _positive(gradation, "d_max", prefix)
    if d_min >= d_max:
        _fail(f"{prefix}.d_min", f"{d_min:g} m is not allowed; allowed: 0 < d_min < "
              f"{prefix}.d_max ({d_max:g} m)")
    curve = gradation.get("curve", "uniform")
    if curve == "uniform":
        sizes = np.array([d_min, d_max])
        return sizes, np.array([0.0, 1.0])
    if curve == "fuller":
        exponent = _positive(gradation, "exponent", prefix)
        sizes = np.geomspace(d_min, d_max, _CURVE_GRID)
        sizes[0], sizes[-1] = d_min, d_max
        passing = (sizes**exponent - d_min**exponent) / (d_max**exponent - d_min**exponent)
        passing[0], passing[-1] = 0.0, 1.0
        return sizes, passing
    if curve != "table":
        _fail(f"{prefix}.curve", f"{curve!r} is not allowed; allowed: uniform, fuller, table")
    sizes, passing = gradation.get("sizes"), gradation.get("passing")
    if sizes is None or len(sizes) < 2:
        _fail(f"{prefix}.sizes", "curve 'table' needs a list of at least 2 sizes (m)")
    if passing is None or len(passing) != len(sizes):
        _fail(f"{prefix}.passing",
              f"curve 'table' needs one passing fraction per entry of {prefix}.sizes")
    sizes = np.array(sizes, dtype=np.float64)
    passing = np.array(passing, dtype=np.float64)
    for i, (size, fraction) in enumerate(zip(sizes, passing)):
        if not (math.isfinite(size) and d_min <= size <= d_max):
            _fail(f"{prefix}.sizes[{i}]", f"{size:g} m is not allowed; allowed: within "
                  f"[{prefix}.d_min, {prefix}.d_max] = [{d_min:g}, {d_max:g}] m")
        if not (math.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            _fail(f"{prefix}.passing[{i}]", f"{fraction:g} is not allowed; allowed: 0..1")
        if i and size <= sizes[i - 1]:
            _fail(f"{prefix}.sizes[{i}]", f"{size:g} m is not allowed; sizes must be "
                  "strictly increasing")
        if i and fraction < passing[i - 1]:
            _fail(f"{prefix}.passing[{i}]", f"{fraction:g} is not allowed; passing must be "
                  "non-decreasing")
    if passing[-1] != 1.0:
        _fail(f"{prefix}.passing[{len(passing) - 1}]",
              f"{passing[-1]:g} is not allowed; the last passing fraction must be 1")
    if sizes[0] > d_min or passing[0] > 0.0:
        # Mass below the first sieve lies between d_min and it (a point mass at d_min when the
        # first sieve is d_min itself).
        sizes = np.concatenate(([d_min], sizes))
        passing = np.concatenate(([0.0], passing))
    return sizes, passing


def _number_table(sizes, passing):
    """Cumulative *number* distribution at the knots of a piecewise-linear mass curve.

    On a knot interval ``[a, b]`` the mass density is a constant ``c = dP / (b - a)``; the
    number density is ``c / x^2`` (area ~ d^2), which integrates to ``dP / (a b)``. A point mass
    (``a == b``, a jump of the curve at a repeated size) counts ``dP / a^2``.

    Returns ``(cumulative, total)``: the unnormalised number below every knot and the total, so
    that the mean particle area of the distribution is ``pi / (4 total)`` (per unit mass).
    """
    steps = np.diff(passing) / (sizes[:-1] * sizes[1:])
    cumulative = np.concatenate(([0.0], np.cumsum(steps)))
    return cumulative, float(cumulative[-1])


def _inverse_number(u, sizes, cumulative):
    """Sizes at number fractions ``u`` in [0, 1) (inverse of the number distribution)."""
    target = u * cumulative[-1]
    k = np.searchsorted(cumulative, target, side="right") - 1
    k = np.clip(k, 0, len(sizes) - 2)
    # Zero-mass intervals have zero width in `cumulative`; searchsorted(side="right") skips them.
    a, b = sizes[k], sizes[k + 1]
    width = cumulative[k + 1] - cumulative[k]
    fraction = np.where(width > 0.0, (target - cumulative[k]) / np.where(width > 0, width, 1.0),
                        0.0)
    fraction = np.clip(fraction, 0.0, 1.0)
    # Within [a, b] the number below x grows as (1/a - 1/x): invert that exactly.
    return 1.0 / (1.0 / a - fraction * (1.0 / a - 1.0 / b))


def _orientation(assembly):
    orientation = assembly.get("orientation", "random")
    if orientation not in ORIENTATIONS:
        _fail("assembly.orientation", f"{orientation!r} is not allowed; allowed: "
              f"{', '.join(ORIENTATIONS)}")
    return orientation


def loose_solid_fraction(assembly_config) -> float:
    """Solid fraction of the loose assembly that the target sizes fill, 1.

    ``RANDOM_SOLID_FRACTION`` for randomly turned grains, ``SHRINK_FACTOR^2`` for cells shrunk in
    place (``assembly.orientation``).
    """
    assembly = _assembly_section(assembly_config)
    if _orientation(assembly) == "random":
        return RANDOM_SOLID_FRACTION
    return SHRINK_FACTOR**2


def _graded_count(assembly, gradation, width, height):
    """Expected grain count of a gradation in the box (unrounded) and the number table."""
    sizes, passing = _mass_curve(gradation)
    cumulative, total = _number_table(sizes, passing)
    mean_area = math.pi / (4.0 * total)
    return loose_solid_fraction(assembly) * width * height / mean_area, sizes, cumulative


def expected_particle_count(assembly_config) -> int:
    """Number of grains the generator makes for an ``assembly`` section, without making them.

    With a gradation: the box area times the loose solid fraction over the mean grain area of
    the gradation's number distribution (rounded); without one: ``n_particles``.

    Raises
    ------
    ConfigError (a ValueError)
        As :func:`target_diameters`, whose checks it runs.
    """
    return len(target_diameters(assembly_config, np.random.default_rng(0)))


def requested_sizes(assembly_config, fractions) -> np.ndarray:
    """Sizes (m) below which the requested gradation puts each mass fraction.

    The inverse of the sieve curve ``P(d)`` of ``assembly.gradation`` (piecewise linear between
    its knots), e.g. ``fractions = (0.1, 0.5, 0.9)`` for the requested d10, d50, d90, which the
    assembly command records beside the achieved ones.

    Raises
    ------
    ConfigError (a ValueError)
        Without a gradation, or for an invalid one.
    """
    assembly = _assembly_section(assembly_config)
    gradation = assembly.get("gradation")
    if gradation is None:
        _fail("assembly.gradation", "null: equal grains have no sieve curve to invert")
    sizes, passing = _mass_curve(gradation)
    fractions = np.asarray(fractions, dtype=np.float64)
    if not np.all((fractions >= 0.0) & (fractions <= 1.0)):
        raise ValueError("fractions must lie in [0, 1]")
    # (np.interp on the non-decreasing passing fractions: a flat stretch, no mass between two
    # sieves, is stepped over to the size where the curve rises again)
    return np.interp(fractions, passing, sizes)


def box_for_particle_count(assembly_config, n_particles: int) -> tuple[float, float]:
    """Box ``(width, height)`` (m) whose area holds ``n_particles`` grains of the gradation.

    The aspect ratio of ``assembly.width`` / ``assembly.height`` is kept; the box is scaled so
    that :func:`expected_particle_count` is ``n_particles`` (to rounding). This is how a study of
    specimen size sets its ladder of grain counts at a fixed gradation.

    Raises
    ------
    ConfigError (a ValueError)
        Without a gradation (the count then is ``n_particles`` itself), or for ``n_particles`` < 1.
    """
    assembly = _assembly_section(assembly_config)
    gradation = assembly.get("gradation")
    if gradation is None:
        _fail("assembly.gradation", "null: a box follows from a grain count only for a "
              "gradation")
    if isinstance(n_particles, bool) or not isinstance(n_particles, Integral) or n_particles < 1:
        _fail("n_particles", f"{n_particles!r} is not allowed; allowed: an integer >= 1")
    width, height = _box_size(assembly)
    expected, _, _ = _graded_count(assembly, gradation, width, height)
    scale = math.sqrt(n_particles / expected)
    return width * scale, height * scale


def target_diameters(assembly_config, rng):
    """Target equivalent diameters of the particles of one assembly.

    Parameters
    ----------
    assembly_config : mapping
        The ``assembly`` section of a run configuration: ``width``, ``height`` (m), and either a
        ``gradation`` (``d_min``, ``d_max`` in m; ``curve``: ``uniform`` (mass passing linear in
        d), ``fuller`` (``P = (d^n - d_min^n) / (d_max^n - d_min^n)``, n = ``exponent``) or
        ``table`` (piecewise linear through ``sizes``, ``passing``)) or, when ``gradation`` is
        null, ``n_particles`` equal grains. With a gradation the number of grains follows from
        the box and the gradation; an ``n_particles`` given beside it must agree with that
        number within 5 % (a consistency check of the request, see
        :func:`box_for_particle_count`), else the request is refused.
    rng : numpy.random.Generator
        Source of the stratified draws (not used without a gradation).

    Returns
    -------
    ndarray of float64, shape (n_particles,)
        Equivalent diameters, ascending, m. With a gradation their mass (area) passing curve
        follows ``P(d)``; their total area is the box area times
        :func:`loose_solid_fraction`.

    Raises
    ------
    ConfigError (a ValueError)
        For a non-positive or inconsistent size, a malformed table, ``n_particles < 1``, neither
        a gradation nor ``n_particles``, an ``n_particles`` that disagrees with the box and the
        gradation, a particle that cannot fit the box or a gradation that needs more than
        50,000 particles. The message names the keys and the allowed range.
    """
    assembly = _assembly_section(assembly_config)
    width, height = _box_size(assembly)
    solid_area = loose_solid_fraction(assembly) * width * height
    side = min(width, height)
    largest_allowed = side / SEED_RADIUS_FACTOR
    gradation = assembly.get("gradation")
    if gradation is None:
        if assembly.get("n_particles") is None:
            _fail("assembly.n_particles", "null is not allowed without assembly.gradation: give "
                  "a gradation (the grain count then follows from the box) or a number of "
                  "equal grains")
        n_particles = _integer(assembly, "n_particles", "assembly", 1)
        if n_particles > _MAX_PARTICLES:
            _fail("assembly.n_particles", f"{n_particles} is not allowed; allowed: at most "
                  f"{_MAX_PARTICLES}")
        diameter = math.sqrt(4.0 * solid_area / (math.pi * n_particles))
        if diameter > largest_allowed:
            fewest = math.ceil(4.0 * solid_area / (math.pi * largest_allowed**2))
            _fail("assembly.n_particles",
                  f"{n_particles} is not allowed for a {width:g} m x {height:g} m box: the "
                  f"particles would be {diameter:g} m across, more than min(assembly.width, "
                  f"assembly.height) / {SEED_RADIUS_FACTOR:g} = {largest_allowed:g} m; "
                  f"allowed: n_particles >= {fewest}")
        return np.full(n_particles, diameter)

    expected, sizes, cumulative = _graded_count(assembly, gradation, width, height)
    d_max = float(gradation["d_max"])
    if d_max > largest_allowed:
        _fail("assembly.gradation.d_max",
              f"{d_max:g} m is not allowed: the largest particle must fit the "
              f"{width:g} m x {height:g} m box; allowed: d_max <= min(assembly.width, "
              f"assembly.height) / {SEED_RADIUS_FACTOR:g} = {largest_allowed:g} m")
    if expected > _MAX_PARTICLES:
        _fail("assembly.gradation.d_min",
              f"the gradation needs about {expected:.0f} particles to fill the box; allowed: at "
              f"most {_MAX_PARTICLES} (raise d_min or use a smaller box)")
    n_particles = max(1, int(round(expected)))
    requested = assembly.get("n_particles")
    if requested is not None:
        count = _integer(assembly, "n_particles", "assembly", 1)
        if abs(count - expected) > max(1.0, _COUNT_TOLERANCE * expected):
            scale = math.sqrt(count / expected)
            _fail("assembly.n_particles",
                  f"{count} is inconsistent with assembly.gradation and the {width:g} m x "
                  f"{height:g} m box (assembly.width, assembly.height), which hold "
                  f"{n_particles} grains; allowed: n_particles null (the count follows from "
                  f"the box), about {n_particles}, or a box of {width * scale:.4g} m x "
                  f"{height * scale:.4g} m for {count} grains")
    u = (np.arange(n_particles) + rng.random(n_particles)) / n_particles
    return np.sort(_inverse_number(u, sizes, cumulative))


# ------------------------------------------------------------------------------------------------
# Polygon helpers (small convex polygons, counter-clockwise)
# ------------------------------------------------------------------------------------------------
def _area_centroid(polygon):
    """Area (m^2) and centroid of a polygon, computed about its first corner."""
    origin = polygon[0]
    local = polygon - origin
    x, y = local[:, 0], local[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * float(np.sum(cross))
    if area == 0.0:
        return 0.0, polygon.mean(axis=0)
    cx = float(np.sum((x + xn) * cross)) / (6.0 * area)
    cy = float(np.sum((y + yn) * cross)) / (6.0 * area)
    return area, origin + np.array([cx, cy])


def _clip(polygon, labels, normal, offset, label):
    """Part of a convex polygon where ``normal . x <= offset``.

    ``labels[k]`` names the constraint that made edge ``k`` (corner ``k`` to ``k + 1``); edges
    along the new line get ``label``. Returns ``(polygon, labels)``, or ``(None, None)`` when
    nothing is left.
    """
    values = polygon @ normal - offset
    outside = values > 0.0
    if not outside.any():
        return polygon, labels
    if outside.all():
        return None, None
    kept, kept_labels = [], []
    n = len(polygon)
    for k in range(n):
        m = (k + 1) % n
        if not outside[k]:
            kept.append(polygon[k])
            kept_labels.append(labels[k])
        if outside[k] != outside[m]:
            t = values[k] / (values[k] - values[m])
            kept.append(polygon[k] + t * (polygon[m] - polygon[k]))
            # Leaving: the edge from the crossing point runs along the new line; re-entering:
            # it runs along the rest of edge k.
            kept_labels.append(label if outside[m] else labels[k])
    if len(kept) < 3:
        return None, None
    return np.array(kept), kept_labels


def _interior_angles(polygon):
    """Interior angle at every corner of a convex counter-clockwise polygon, degrees."""
    to_prev = np.roll(polygon, 1, axis=0) - polygon
    to_next = np.roll(polygon, -1, axis=0) - polygon
    cross = to_next[:, 0] * to_prev[:, 1] - to_next[:, 1] * to_prev[:, 0]
    dot = np.sum(to_next * to_prev, axis=1)
    return np.degrees(np.arctan2(np.abs(cross), dot))


def _edge_lengths(polygon):
    edges = np.roll(polygon, -1, axis=0) - polygon
    return np.hypot(edges[:, 0], edges[:, 1])


def _clean_polygon(polygon, min_edge, chamfer_edge):
    """Merge short edges, drop straight corners and chamfer sharp ones (see module docstring).

    Every operation keeps only points of the polygon's boundary, in order, so the result is
    convex and inside the input. Stops when nothing changes (or after a bounded number of
    operations, leaving any remaining defect to the mesh quality check).
    """
    for _ in range(8 * len(polygon) + 16):
        n = len(polygon)
        if n <= 3:
            # A triangle cannot lose a corner; only its sharp corners can still be cut.
            lengths = _edge_lengths(polygon)
        else:
            lengths = _edge_lengths(polygon)
            shortest = int(np.argmin(lengths))
            if lengths[shortest] < min_edge:
                nxt = (shortest + 1) % n
                midpoint = 0.5 * (polygon[shortest] + polygon[nxt])
                polygon = np.delete(polygon, nxt, axis=0)
                polygon[shortest if nxt != 0 else shortest - 1] = midpoint
                continue
            angles = _interior_angles(polygon)
            straightest = int(np.argmax(angles))
            if angles[straightest] > STRAIGHT_ANGLE:
                polygon = np.delete(polygon, straightest, axis=0)
                continue
        angles = _interior_angles(polygon)
        sharpest = int(np.argmin(angles))
        if angles[sharpest] >= SHARP_ANGLE:
            break
        previous = polygon[sharpest - 1]
        apex = polygon[sharpest]
        following = polygon[(sharpest + 1) % n]
        half = math.radians(angles[sharpest]) / 2.0
        # Cut back along both edges so the new edge is about chamfer_edge long, but never past
        # the middle of an adjacent edge.
        cut = min(chamfer_edge / (2.0 * math.sin(half)),
                  0.5 * lengths[sharpest - 1], 0.5 * lengths[sharpest])
        to_prev = (previous - apex) / lengths[sharpest - 1]
        to_next = (following - apex) / lengths[sharpest]
        polygon = np.concatenate(
            (polygon[:sharpest], [apex + cut * to_prev, apex + cut * to_next],
             polygon[sharpest + 1:])
        )
    return polygon


# ------------------------------------------------------------------------------------------------
# Seed points, power diagram, relaxation
# ------------------------------------------------------------------------------------------------
def _place_discs(radii, width, height, rng, key):
    """Random sequential addition of discs (given order) inside the box; centres (n, 2)."""
    n = len(radii)
    centres = np.empty((n, 2))
    cell = 2.0 * float(np.max(radii))
    n_x = max(1, int(width // cell))
    n_y = max(1, int(height // cell))
    grid = {}
    for i, radius in enumerate(radii):
        span_x, span_y = width - 2.0 * radius, height - 2.0 * radius
        for _ in range(_RSA_ATTEMPTS):
            x = radius + span_x * rng.random()
            y = radius + span_y * rng.random()
            gx = min(int(x / width * n_x), n_x - 1)
            gy = min(int(y / height * n_y), n_y - 1)
            free = True
            for cx in range(max(gx - 1, 0), min(gx + 2, n_x)):
                for cy in range(max(gy - 1, 0), min(gy + 2, n_y)):
                    for j in grid.get((cx, cy), ()):
                        reach = radius + radii[j]
                        dx, dy = x - centres[j, 0], y - centres[j, 1]
                        if dx * dx + dy * dy < reach * reach:
                            free = False
                            break
                    if not free:
                        break
                if not free:
                    break
            if free:
                centres[i] = (x, y)
                grid.setdefault((gx, gy), []).append(i)
                break
        else:
            _fail(key, f"cannot place particle {i} of {n} (seed disc diameter {2 * radius:g} m) "
                  f"in the {width:g} m x {height:g} m box after {_RSA_ATTEMPTS} attempts; "
                  "allowed: a gradation (or particle count) that leaves room, i.e. a larger box "
                  "or smaller particles")
    return centres


def _power_cells(points, weights, box):
    """Power (Laguerre) cells of weighted points, clipped to the box.

    Cell ``i`` is computed in coordinates relative to its own point (less cancellation), where
    the half-plane of point ``j`` reads ``2 (p_j - p_i) . y <= |p_j - p_i|^2 - w_j + w_i``. It is
    first clipped by its nearest neighbours; then every point that can still cut it is within
    ``R + sqrt(R^2 + w_max - w_i)`` of ``p_i`` (``R`` the distance to the farthest corner of the
    cell so far), and those are clipped by too.

    Returns
    -------
    cells : list of (ndarray, shape (k, 2)) or None
        Corners, counter-clockwise, m; None for an empty cell.
    labels : list of list of int or None
        For every edge (corner ``k`` to ``k + 1``) the neighbour whose half-plane made it, or -1
        for the box.
    """
    n = len(points)
    x_min, y_min, x_max, y_max = box
    box_polygon = np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]])
    tree = cKDTree(points)
    w_max = float(np.max(weights))
    n_first = min(n, _FIRST_NEIGHBOURS + 1)
    _, first = tree.query(points, k=n_first)
    first = np.asarray(first).reshape(n, n_first)
    cells, labels = [], []
    for i in range(n):
        local, local_labels = box_polygon - points[i], [-1, -1, -1, -1]
        used = {i}

        def clip_by(j, polygon, polygon_labels):
            delta = points[j] - points[i]
            offset = float(delta @ delta) - weights[j] + weights[i]
            return _clip(polygon, polygon_labels, 2.0 * delta, offset, j)

        for j in first[i]:
            j = int(j)
            if j not in used:
                used.add(j)
                local, local_labels = clip_by(j, local, local_labels)
                if local is None:
                    break
        if local is not None and n > n_first:
            reach = float(np.max(np.hypot(local[:, 0], local[:, 1])))
            radius = reach + math.sqrt(reach**2 + w_max - weights[i])
            for j in sorted(tree.query_ball_point(points[i], radius)):
                if j not in used:
                    used.add(j)
                    local, local_labels = clip_by(j, local, local_labels)
                    if local is None:
                        break
        cells.append(None if local is None else local + points[i])
        labels.append(local_labels)
    return cells, labels


def _cell_areas(cells):
    return np.array([0.0 if cell is None else _area_centroid(cell)[0] for cell in cells])


def _area_jacobian(points, cells, labels):
    """Sparse derivative of the cell areas with respect to the weights.

    Moving weight ``w_i`` up by ``dw`` shifts the edge shared with ``j`` by ``dw / (2 d_ij)``
    towards ``j``, so ``dA_i/dw_i = sum_j L_ij / (2 d_ij)`` and ``dA_i/dw_j = -L_ij / (2 d_ij)``
    (``L_ij`` the length of the shared edge): a weighted graph Laplacian.
    """
    rows, cols, values = [], [], []
    for i, (cell, cell_labels) in enumerate(zip(cells, labels)):
        lengths = _edge_lengths(cell)
        for length, j in zip(lengths, cell_labels):
            if j < 0 or length == 0.0:
                continue
            coupling = length / (2.0 * math.hypot(*(points[j] - points[i])))
            rows += [i, i]
            cols += [i, j]
            values += [coupling, -coupling]
    n = len(cells)
    return sparse.csr_matrix((values, (rows, cols)), shape=(n, n))


def _fit_weights(points, weights, target_areas, box):
    """Adjust the weights so that every power cell has its target area (damped Newton).

    This is the semi-discrete optimal-transport problem of a capacity-constrained power
    diagram; the damped Newton iteration of Kitagawa, Merigot and Thibert (2019) converges from
    any weights that leave no cell empty. The first point's weight is not changed (the areas do
    not change when all weights shift together). Returns ``(weights, cells, labels)`` (see
    :func:`_power_cells`); stops at ``_AREA_TOLERANCE`` relative area error, after
    ``_NEWTON_ITERATIONS`` steps or when no damped step is acceptable, keeping the last
    accepted weights.
    """
    cells, labels = _power_cells(points, weights, box)
    if any(cell is None for cell in cells):
        # Zero weights give the Voronoi diagram of distinct points: no cell is empty.
        weights = np.zeros_like(weights)
        cells, labels = _power_cells(points, weights, box)
    areas = _cell_areas(cells)
    if len(points) == 1:
        return weights, cells, labels
    for _ in range(_NEWTON_ITERATIONS):
        error = target_areas - areas
        if np.max(np.abs(error) / target_areas) <= _AREA_TOLERANCE:
            break
        jacobian = _area_jacobian(points, cells, labels)[1:, 1:].tocsc()
        step = np.zeros_like(weights)
        step[1:] = spsolve(jacobian, error[1:])
        # Damping: accept a step only if the smallest cell keeps at least half of the smallest
        # (relative) size so far, which keeps every cell non-empty.
        floor = 0.5 * min(float(np.min(areas / target_areas)), 0.5)
        fraction = 1.0
        for _ in range(30):
            trial = weights + fraction * step
            trial_cells, trial_labels = _power_cells(points, trial, box)
            trial_areas = _cell_areas(trial_cells)
            if np.min(trial_areas / target_areas) >= floor:
                break
            fraction *= 0.5
        else:
            break
        weights, cells, labels, areas = trial, trial_cells, trial_labels, trial_areas
    return weights, cells, labels


def _elongation(polygon):
    """Diameter (largest corner-to-corner distance) over the smallest width of a convex polygon.

    The smallest width of a convex polygon is attained across one of its edges, so the edge
    normals are the only directions to try. 1.15 for a regular hexagon, 1.41 for a square.
    """
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.column_stack((edges[:, 1], -edges[:, 0])) / np.hypot(edges[:, 0],
                                                                      edges[:, 1])[:, None]
    projections = polygon @ normals.T
    width = float(np.min(projections.max(axis=0) - projections.min(axis=0)))
    spans = polygon[:, None, :] - polygon[None, :, :]
    return float(np.max(np.hypot(spans[..., 0], spans[..., 1]))) / width


def _repair_thin_cells(points, weights, cells, labels, target_areas, box):
    """Local Lloyd steps around cells more elongated than ``MAX_ELONGATION``.

    A thin cell is a small particle squeezed between large ones (often against the box), its
    point off-centre. Moving the points of the thin cell *and of its neighbours* to their cell
    centroids, then refitting the weights, rounds it out; other points are left where they are,
    so the arrangement stays random. At most ``_REPAIR_SWEEPS`` sweeps; a cell still thin after
    that is left to the mesh quality check.
    """
    points = points.copy()
    for _ in range(_REPAIR_SWEEPS):
        thin = [i for i, cell in enumerate(cells) if _elongation(cell) > MAX_ELONGATION]
        if not thin:
            break
        group = set(thin)
        for i in thin:
            group.update(j for j in labels[i] if j >= 0)
        for i in sorted(group):
            points[i] = _area_centroid(cells[i])[1]
        weights, cells, labels = _fit_weights(points, weights, target_areas, box)
    return points, weights, cells


# ------------------------------------------------------------------------------------------------
# Public API
# ------------------------------------------------------------------------------------------------
def generate_particles(config, seed=None, *, lloyd_iterations=0):
    """Generate a loose assembly of convex polygons (see the module docstring for the method).

    Parameters
    ----------
    config : mapping
        A run configuration (its ``assembly`` section is used) or the ``assembly`` section
        itself: ``width``, ``height``, ``gradation`` or ``n_particles``, ``elements_per_diameter``
        (sets the short-edge threshold) and ``seed``.
    seed : int, optional
        Seed of the random generator (>= 0); default ``assembly.seed``. Replicate ``r`` of a
        study uses ``assembly.seed + r``.
    lloyd_iterations : int, optional
        Lloyd relaxation sweeps (>= 0, default 0): every point moves to the centroid of its
        cell and the weights are fitted again. Rounder, more regular cells (fewer thin
        particles squeezed between large ones, which matters for wide gradations) at the cost
        of some randomness of the arrangement; each sweep costs about as much as the first
        tessellation.

    Returns
    -------
    ParticleSet
        Polygons ordered by ascending target diameter, in the box ``(0, 0, width, height)``.

    Raises
    ------
    ConfigError (a ValueError)
        For an invalid or unfittable gradation, particle count, box or element density; the
        message names the key and the allowed range.
    """
    assembly = _assembly_section(config)
    if seed is None:
        seed = assembly.get("seed", 0)
        seed_key = "assembly.seed"
    else:
        seed_key = "seed"
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        _fail(seed_key, f"{seed!r} is not allowed; allowed: an integer >= 0")
    seed = int(seed)
    if isinstance(lloyd_iterations, bool) or not isinstance(lloyd_iterations, Integral) \
            or lloyd_iterations < 0:
        raise ValueError(f"lloyd_iterations must be an integer >= 0, got {lloyd_iterations!r}")
    per_diameter = _integer(assembly, "elements_per_diameter", "assembly", 2)
    width, height = _box_size(assembly)
    key = "assembly.gradation" if assembly.get("gradation") is not None else "assembly.n_particles"

    orientation = _orientation(assembly)
    rng = np.random.default_rng(seed)
    targets = target_diameters(assembly, rng)
    radii = 0.5 * SEED_RADIUS_FACTOR * targets
    # Largest first: the big discs are placed while there is room for them.
    order = np.argsort(-targets, kind="stable")
    centres = np.empty((len(targets), 2))
    if orientation == "random":
        # The seed discs cover SEED_RADIUS_FACTOR^2 times the (smaller) solid fraction: scaled up
        # to the cells' share so that large particles' points stay well apart.
        radii = radii / math.sqrt(RANDOM_SOLID_FRACTION) * SHRINK_FACTOR
    centres[order] = _place_discs(radii[order], width, height, rng, key)
    box = (0.0, 0.0, width, height)
    if orientation == "cell":
        polygons = _in_cell_particles(centres, radii, targets, box, per_diameter,
                                      lloyd_iterations, rng)
    else:
        polygons = _random_particles(centres, radii, targets, box, per_diameter,
                                     lloyd_iterations, rng)
    diameters = np.array([math.sqrt(4.0 * _area_centroid(p)[0] / math.pi) for p in polygons])
    return ParticleSet(polygons=polygons, diameters=diameters, target_diameters=targets,
                       box=box, seed=seed)


def _cells(centres, weights, target_areas, box, lloyd_iterations):
    """Fitted power cells, Lloyd sweeps and thin-cell repair (module docstring, step 3)."""
    weights, cells, labels = _fit_weights(centres, weights, target_areas, box)
    for _ in range(int(lloyd_iterations)):
        centres = np.array([_area_centroid(cell)[1] for cell in cells])
        weights, cells, labels = _fit_weights(centres, weights, target_areas, box)
    centres, weights, cells = _repair_thin_cells(centres, weights, cells, labels, target_areas,
                                                 box)
    return centres, weights, cells


def _clean_cell(cell, target, per_diameter):
    """The cell cleaned for a particle of diameter about ``target`` (module docstring, step 4)."""
    cell_area, _ = _area_centroid(cell)
    cell_diameter = math.sqrt(4.0 * cell_area / math.pi)
    factor = min(target / cell_diameter, MAX_CELL_FRACTION)
    element_size = factor * cell_diameter / per_diameter
    # Thresholds on the cell are the particle's divided by the shrink factor.
    return _clean_polygon(cell, MERGE_FRACTION * element_size / factor,
                          _CHAMFER_EDGE * element_size / factor)


def _in_cell_particles(centres, radii, targets, box, per_diameter, lloyd_iterations, rng):
    """Cells shrunk about their centroids and turned by at most ``MAX_TURN`` (a jigsaw).

    The ``cell`` orientation mode: neighbours keep the parallel facing edges of the
    tessellation. Kept as the reference against which the fabric of the ``random`` mode is
    checked; not for tests of granular behaviour.
    """
    width, height = box[2] - box[0], box[3] - box[1]
    # Each cell gets the area its particle needs at the nominal shrink factor; the stratified
    # draw fills the box to within round-off of that, the rescaling makes the sum exact.
    target_areas = 0.25 * math.pi * (targets / SHRINK_FACTOR) ** 2
    target_areas *= width * height / float(np.sum(target_areas))
    # The disjoint seed discs (w = r^2) give every cell its disc, a valid start for the fit.
    _, _, cells = _cells(centres, radii**2, target_areas, box, lloyd_iterations)
    polygons = []
    for cell, target in zip(cells, targets):
        cleaned = _clean_cell(cell, target, per_diameter)
        area, centroid = _area_centroid(cleaned)
        factor = min(target / math.sqrt(4.0 * area / math.pi), MAX_CELL_FRACTION)
        particle = centroid + factor * (cleaned - centroid)
        polygons.append(_turn_within(particle, centroid, cell,
                                     rng.uniform(-1.0, 1.0) * MAX_TURN))
    return polygons


def _largest_turned_fit(polygon, cell, angle):
    """Largest copy of ``polygon`` turned by ``angle`` (rad) that fits the convex ``cell``.

    The copy is ``t + s R(angle) (polygon - c)`` with ``c`` the polygon's centroid; it lies in
    the cell iff every corner lies on the inner side of every cell edge, which is linear in the
    translation ``t`` and the scale ``s``: the largest ``s`` is one small linear programme,
    solved in coordinates relative to the cell's centroid over its diameter (unit normals), so
    that its tolerances do not depend on the grain size.

    Returns
    -------
    (scale, translation, relative) : (float, ndarray (2,), ndarray (k, 2))
        ``s``, ``t`` and the turned corners relative to the centroid, ``R (polygon - c)``; every
        scale in ``[0, s]`` at that translation fits too (``t`` is inside the cell). Should the
        programme fail (a degenerate cell), the polygon unturned at its own place and size
        (``polygon`` lies inside ``cell``, as a cleaned cell does).
    """
    _, centroid = _area_centroid(polygon)
    c, s = math.cos(angle), math.sin(angle)
    relative = (polygon - centroid) @ np.array([[c, s], [-s, c]])
    cell_area, cell_centre = _area_centroid(cell)
    length = math.sqrt(4.0 * abs(cell_area) / math.pi)
    unturned = (1.0, centroid, polygon - centroid)
    if not length > 0.0:
        return unturned
    edges = np.roll(cell, -1, axis=0) - cell
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    keep = lengths > 1e-12 * length
    normals = np.column_stack((edges[keep, 1], -edges[keep, 0])) / lengths[keep, None]
    bounds = np.sum(normals * (cell[keep] - cell_centre), axis=1) / length
    k = len(relative)
    lhs = np.column_stack((np.repeat(normals, k, axis=0),
                           (normals @ (relative / length).T).reshape(-1)))
    result = linprog(np.array([0.0, 0.0, -1.0]), A_ub=lhs, b_ub=np.repeat(bounds, k),
                     bounds=[(None, None), (None, None), (0.0, None)], method="highs")
    if not (result.success and result.x[2] > 0.0):
        return unturned
    return float(result.x[2]), cell_centre + length * result.x[:2], relative


def _random_particles(centres, radii, targets, box, per_diameter, lloyd_iterations, rng):
    """Grains turned by independent uniform angles, each scaled to fit its own cell.

    The ``random`` orientation mode. Every grain gets an angle in [0, 2 pi) drawn before any
    geometry is known, so its orientation is independent of its neighbours'; its cell (cleaned)
    is turned by that angle and placed at the largest scale that fits the cell, capped at the
    target diameter and at ``MAX_CELL_FRACTION`` of that largest fit (a gap always opens). A
    grain whose cell is too small for its target when turned has its cell area raised and all
    cells are refitted (up to ``_FIT_ITERATIONS`` times), so the gradation is kept.
    """
    width, height = box[2] - box[0], box[3] - box[1]
    angles = rng.uniform(0.0, 2.0 * math.pi, len(targets))
    fit = np.full(len(targets), math.sqrt(RANDOM_SOLID_FRACTION))
    weights = radii**2
    points = centres
    for iteration in range(_FIT_ITERATIONS):
        target_areas = 0.25 * math.pi * (targets / fit) ** 2
        target_areas *= width * height / float(np.sum(target_areas))
        points, weights, cells = _cells(points, weights, target_areas, box,
                                        lloyd_iterations if iteration == 0 else 0)
        polygons, achieved = [], np.empty(len(targets))
        for i, (cell, target) in enumerate(zip(cells, targets)):
            cleaned = _clean_cell(cell, target, per_diameter)
            largest, translation, relative = _largest_turned_fit(cleaned, cell, angles[i])
            diameter = math.sqrt(4.0 * _area_centroid(cleaned)[0] / math.pi)
            scale = min(target / diameter, MAX_CELL_FRACTION * largest)
            polygons.append(translation + scale * relative)
            achieved[i] = scale * diameter
        short = achieved < (1.0 - _FIT_TOLERANCE) * targets
        if not short.any():
            break
        # (bounded: one refit should not hand a short grain most of its neighbours' room)
        fit[short] *= np.maximum(achieved[short] / targets[short], 0.5)
    return polygons


def _turn_within(polygon, centre, cell, angle):
    """``polygon`` turned about ``centre`` by ``angle`` (rad), halving the turn until it lies
    inside the convex ``cell``.

    Shrunk cells keep the orientation of their tessellation and would fit back together into an
    almost gap-free tiling under compaction; a random turn of each particle breaks that.
    """
    edges = np.roll(cell, -1, axis=0) - cell
    for _ in range(8):
        c, s = math.cos(angle), math.sin(angle)
        turned = centre + (polygon - centre) @ np.array([[c, s], [-s, c]])
        relative = turned[:, None, :] - cell[None, :, :]
        cross = edges[None, :, 0] * relative[..., 1] - edges[None, :, 1] * relative[..., 0]
        if np.all(cross >= 0.0):
            return turned
        angle *= 0.5
    return polygon


def loose_void_ratio(particles):
    """Void ratio of the loose assembly in its generation box.

    Parameters
    ----------
    particles : ParticleSet

    Returns
    -------
    float
        ``(box area - solid area) / solid area``, 1.
    """
    x_min, y_min, x_max, y_max = particles.box
    solid = float(np.sum(particles.areas))
    return ((x_max - x_min) * (y_max - y_min) - solid) / solid


def mass_passing(diameters, sizes):
    """Sieve curve of a set of particles: area (mass) fraction with a diameter <= each size.

    Parameters
    ----------
    diameters : array_like, shape (n,)
        Equivalent particle diameters, m.
    sizes : array_like, shape (m,)
        Sieve sizes, m.

    Returns
    -------
    ndarray of float64, shape (m,)
        Fraction of the total particle area (mass, at uniform density and thickness) in
        particles whose diameter is at most each size, 1.
    """
    diameters = np.sort(np.asarray(diameters, dtype=np.float64))
    if diameters.ndim != 1 or diameters.size == 0:
        raise ValueError("diameters must be a non-empty 1-D array")
    cumulative = np.cumsum(diameters**2)
    below = np.searchsorted(diameters, np.asarray(sizes, dtype=np.float64), side="right")
    return np.where(below > 0, cumulative[np.maximum(below - 1, 0)], 0.0) / cumulative[-1]


def mesh_particles(particles, elements_per_diameter, *, min_angle=_MIN_ANGLE,
                   max_angle=_MAX_ANGLE, min_scaled_jacobian=_MIN_SCALED_JACOBIAN,
                   min_edge_fraction=_MIN_EDGE_FRACTION):
    """All-quad mesh of every particle, one body per particle.

    Parameters
    ----------
    particles : ParticleSet
    elements_per_diameter : int or float
        Particle equivalent diameter over the target quad edge length (> 0); particle ``i`` is
        meshed with ``h = diameters[i] / elements_per_diameter`` or, where that mesh breaks a
        quality bound, with the first of a fixed list of nearby and then finer sizes (down to
        ``0.6 h``) whose mesh does not.
    min_angle, max_angle : float, optional
        Bounds on every quad corner angle, degrees (defaults 25 and 155).
    min_scaled_jacobian : float, optional
        Lower bound on every quad's scaled Jacobian (default 0.4).
    min_edge_fraction : float, optional
        Lower bound on every quad edge over the particle's target ``h`` (default 0.2). Angles
        alone miss a quad with one collapsed edge (a triangle in disguise, whose corner angles
        can all look fine), and one such element would cut the stable time step of the whole
        assembly.

    Returns
    -------
    mesh : Mesh
        Unbreakable mesh; body ``i`` is particle ``i``.
    quality : list of dict
        :func:`fdem_core.meshing.quality_summary` of every particle's mesh (``min_angle_min``,
        ``max_angle_max``, ``aspect_ratio_max``, ``scaled_jacobian_min``, ``n_elements``, ...)
        plus ``element_size``, the target size the mesh was made with, and ``shortest_edge``,
        the shortest quad edge (both m).

    Raises
    ------
    ValueError
        Naming the particle index, when a particle cannot be meshed or its mesh breaks a bound.
    """
    if isinstance(elements_per_diameter, bool) or not isinstance(elements_per_diameter, Real) \
            or not elements_per_diameter > 0:
        raise ValueError(f"elements_per_diameter must be a number > 0, "
                         f"got {elements_per_diameter!r}")
    parts, quality = [], []
    for i, (polygon, diameter) in enumerate(zip(particles.polygons, particles.diameters)):
        element_size = float(diameter) / float(elements_per_diameter)
        best = None
        # The mesher is deterministic; where its mesh of a polygon at h has one poor quad, a
        # slightly different or finer h usually has none, so a fixed list of sizes is tried
        # before the particle is given up (the size used is reported in its quality dict).
        for factor in _MESH_SIZE_FACTORS:
            try:
                nodes, quads = mesh_polygon(polygon, factor * element_size, seed=i)
            except ValueError as exc:
                failure = str(exc)
                continue
            summary = quality_summary(nodes, quads)
            corners = nodes[quads]
            edges = np.roll(corners, -1, axis=1) - corners
            summary["shortest_edge"] = float(np.min(np.hypot(edges[..., 0], edges[..., 1])))
            problems = []
            if summary["min_angle_min"] < min_angle:
                problems.append(f"min angle {summary['min_angle_min']:.2f} deg < {min_angle:g}")
            if summary["max_angle_max"] > max_angle:
                problems.append(f"max angle {summary['max_angle_max']:.2f} deg > {max_angle:g}")
            if summary["scaled_jacobian_min"] < min_scaled_jacobian:
                problems.append(f"scaled Jacobian {summary['scaled_jacobian_min']:.3f} < "
                                f"{min_scaled_jacobian:g}")
            if summary["shortest_edge"] < min_edge_fraction * element_size:
                problems.append(f"shortest edge {summary['shortest_edge'] / element_size:.3g} h "
                                f"< {min_edge_fraction:g} h")
            if not problems:
                summary["element_size"] = factor * element_size
                best = (nodes, quads, summary)
                break
            failure = "; ".join(problems)
        if best is None:
            raise ValueError(
                f"particle {i} cannot be meshed within the quality bounds at "
                f"{elements_per_diameter:g} elements per diameter (h = {element_size:.4g} m, "
                f"element sizes {min(_MESH_SIZE_FACTORS):g}-{max(_MESH_SIZE_FACTORS):g} h tried): "
                f"{failure}"
            )
        parts.append(best[:2])
        quality.append(best[2])
    return combine_meshes(parts), quality


def assembly_quality(quality):
    """Quality report of a whole assembly from the per-particle reports of mesh_particles.

    Parameters
    ----------
    quality : list of dict
        Second return value of :func:`mesh_particles`.

    Returns
    -------
    dict
        ``n_particles``, ``n_elements``; ``min_angle`` and ``max_angle`` (degrees), the smallest
        and largest quad corner angle; ``aspect_ratio_max``; ``scaled_jacobian_min``;
        ``shortest_edge`` (m); and ``worst_particle``, the particle with the smallest scaled
        Jacobian.
    """
    if not quality:
        raise ValueError("quality is empty: mesh at least one particle")
    jacobians = [report["scaled_jacobian_min"] for report in quality]
    return {
        "n_particles": len(quality),
        "n_elements": int(sum(report["n_elements"] for report in quality)),
        "min_angle": min(report["min_angle_min"] for report in quality),
        "max_angle": max(report["max_angle_max"] for report in quality),
        "aspect_ratio_max": max(report["aspect_ratio_max"] for report in quality),
        "scaled_jacobian_min": min(jacobians),
        "shortest_edge": min(report["shortest_edge"] for report in quality),
        "worst_particle": int(np.argmin(jacobians)),
    }
