"""Tests of the loose-assembly generator (fdem_core.generation).

References are written independently of the module: polygon overlap by the separating-axis
theorem, areas by an explicit shoelace loop, sieve curves by reading the sorted diameters, quad
angles by arccos, and the requested gradation's d10/d50/d90 from the curve formulas themselves.

Gradations are compared as sieve curves: d_x is the smallest particle diameter at which the
*area* (mass, at uniform density and thickness) fraction passing reaches x.
"""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fdem_core.config import ConfigError, load_config
from fdem_core.generation import (
    RANDOM_SOLID_FRACTION,
    SHRINK_FACTOR,
    ParticleSet,
    assembly_quality,
    box_for_particle_count,
    expected_particle_count,
    generate_particles,
    loose_solid_fraction,
    loose_void_ratio,
    mass_passing,
    mesh_particles,
    requested_sizes,
    target_diameters,
)

MIN_ANGLE = 25.0
MAX_ANGLE = 155.0
MIN_SCALED_JACOBIAN = 0.4
MIN_EDGE_FRACTION = 0.2

UNIFORM = {"curve": "uniform", "d_min": 0.01, "d_max": 0.02}
FULLER = {"curve": "fuller", "d_min": 0.005, "d_max": 0.02, "exponent": 0.5}
TABLE = {
    "curve": "table", "d_min": 0.006, "d_max": 0.02,
    "sizes": [0.006, 0.01, 0.014, 0.02], "passing": [0.0, 0.2, 0.6, 1.0],
}


def requested_dx(gradation, x):
    """d_x of the requested curve, from its definition (schema: assembly.gradation.curve)."""
    d_min, d_max = gradation["d_min"], gradation["d_max"]
    if gradation["curve"] == "uniform":
        return d_min + x * (d_max - d_min)
    if gradation["curve"] == "fuller":
        n = gradation["exponent"]
        return (d_min**n + x * (d_max**n - d_min**n)) ** (1.0 / n)
    return float(np.interp(x, gradation["passing"], gradation["sizes"]))


def sieve_dx(diameters, x):
    """Smallest diameter at which the area fraction passing reaches x (explicit loop)."""
    ordered = sorted(float(d) for d in diameters)
    total = sum(d * d for d in ordered)
    passing = 0.0
    for d in ordered:
        passing += d * d
        if passing >= x * total - 1e-15 * total:
            return d
    return ordered[-1]


def shoelace(points):
    x0, y0 = points[0]
    total = 0.0
    for i in range(len(points)):
        xa, ya = points[i][0] - x0, points[i][1] - y0
        xb, yb = points[(i + 1) % len(points)][0] - x0, points[(i + 1) % len(points)][1] - y0
        total += xa * yb - xb * ya
    return 0.5 * total


def separation(a, b):
    """Largest gap between two convex polygons along the edge normals of either (SAT).

    Positive: separated by at least that distance along some axis; <= 0: they overlap (for
    convex polygons the edge normals are the only candidate separating axes).
    """
    best = -math.inf
    for polygon in (a, b):
        for i in range(len(polygon)):
            edge = polygon[(i + 1) % len(polygon)] - polygon[i]
            axis = np.array([edge[1], -edge[0]]) / math.hypot(*edge)
            pa, pb = a @ axis, b @ axis
            best = max(best, pb.min() - pa.max(), pa.min() - pb.max())
    return best


def config(gradation=None, size=0.1, **assembly):
    """A validated configuration; equal grains (no gradation) are 40 unless told otherwise."""
    overrides = {"assembly.gradation": gradation, "assembly.width": size,
                 "assembly.height": size}
    if gradation is None:
        overrides["assembly.n_particles"] = 40
    overrides.update({f"assembly.{key}": value for key, value in assembly.items()})
    return load_config(overrides=overrides)


def corner_angles(points):
    """Corner angles of one quad by arccos, degrees; reflex corners count as > 180."""
    angles, sines = [], []
    for k in range(4):
        to_next = points[(k + 1) % 4] - points[k]
        to_prev = points[k - 1] - points[k]
        cross = to_next[0] * to_prev[1] - to_next[1] * to_prev[0]
        norm = math.hypot(*to_next) * math.hypot(*to_prev)
        angle = math.degrees(math.acos(max(-1.0, min(1.0, float(to_next @ to_prev) / norm))))
        angles.append(angle if cross >= 0.0 else 360.0 - angle)
        sines.append(cross / norm)
    return angles, sines


# ------------------------------------------------------------------------------------------------
# Geometry of the loose assembly
# ------------------------------------------------------------------------------------------------
def test_separation_reference_detects_overlap():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert separation(square, square + [1.5, 0.2]) == pytest.approx(0.5)
    assert separation(square, square + [0.9, 0.9]) < 0.0
    diamond = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]) * 0.5 + [1.6, 1.6]
    # Bounding boxes overlap, polygons do not: only the diamond's own normal separates them.
    assert separation(square, diamond) > 0.0


@pytest.mark.parametrize(
    "gradation, seed, lloyd, orientation",
    [(None, 0, 0, "random"), (None, 1, 2, "random"), (UNIFORM, 2, 0, "random"),
     (FULLER, 3, 0, "random"), (TABLE, 4, 1, "random"), (FULLER, 3, 0, "cell")],
    ids=["equal", "equal-lloyd", "uniform", "fuller", "table-lloyd", "fuller-cell"],
)
def test_polygons_convex_disjoint_and_inside_the_box(gradation, seed, lloyd, orientation):
    size = 0.12 if orientation == "cell" else 0.17
    particles = generate_particles(config(gradation, size=size, orientation=orientation),
                                   seed=seed, lloyd_iterations=lloyd)
    x_min, y_min, x_max, y_max = particles.box
    assert (x_min, y_min, x_max, y_max) == (0.0, 0.0, size, size)
    centres, radii = [], []
    for polygon, diameter in zip(particles.polygons, particles.diameters):
        assert polygon.dtype == np.float64 and polygon.ndim == 2 and polygon.shape[1] == 2
        edges = np.roll(polygon, -1, axis=0) - polygon
        turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(
            edges, -1, axis=0)[:, 0]
        assert np.all(turns > 0.0)  # strictly convex, counter-clockwise
        area = shoelace(polygon)
        assert math.sqrt(4.0 * area / math.pi) == pytest.approx(diameter, rel=1e-12)
        # Strictly inside the box, with a gap (cells are shrunk about their centroids).
        assert polygon[:, 0].min() > x_min and polygon[:, 0].max() < x_max
        assert polygon[:, 1].min() > y_min and polygon[:, 1].max() < y_max
        # No thin strips (a small cell squeezed between large ones): length over width, the
        # width found by brute force over 1800 directions.
        directions = np.linspace(0.0, np.pi, 1800, endpoint=False)
        projections = polygon @ np.array([np.cos(directions), np.sin(directions)])
        width = np.min(projections.max(axis=0) - projections.min(axis=0))
        length = max(math.dist(p, q) for p in polygon for q in polygon)
        assert length / width <= 4.2
        centre = polygon.mean(axis=0)
        centres.append(centre)
        radii.append(np.max(np.hypot(*(polygon - centre).T)))
    # Every pair whose circumscribed circles come within half a diameter (a loose cloud's gaps)
    # is a neighbouring pair to test.
    tree = cKDTree(np.array(centres))
    pairs = tree.query_pairs(3.0 * max(radii))
    tested, smallest = 0, math.inf
    for i, j in pairs:
        if math.dist(centres[i], centres[j]) <= 1.5 * (radii[i] + radii[j]):
            gap = separation(particles.polygons[i], particles.polygons[j])
            smallest = min(smallest, gap / min(particles.diameters[i], particles.diameters[j]))
            tested += 1
    assert tested >= particles.n_particles  # a real neighbourhood, not an empty loop
    assert smallest > 1e-3  # disjoint, with an open gap


@pytest.mark.parametrize("orientation, solid_fraction",
                         [("random", RANDOM_SOLID_FRACTION), ("cell", SHRINK_FACTOR**2)])
def test_void_ratio_of_the_loose_assembly(orientation, solid_fraction):
    particles = generate_particles(config(UNIFORM, size=0.2, orientation=orientation), seed=5)
    solid = sum(shoelace(polygon) for polygon in particles.polygons)
    box_area = 0.2 * 0.2
    assert loose_void_ratio(particles) == pytest.approx((box_area - solid) / solid, rel=1e-12)
    # The target sizes fill the mode's solid fraction of the box; every grain reaches its
    # target but for a few that keep the largest size their cell allows.
    assert loose_void_ratio(particles) == pytest.approx(1.0 / solid_fraction - 1.0, abs=0.03)
    assert loose_solid_fraction(config(UNIFORM, orientation=orientation)) == solid_fraction


# ------------------------------------------------------------------------------------------------
# Gradation
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "gradation, orientation",
    [(UNIFORM, "random"), (FULLER, "random"), (TABLE, "random"), (FULLER, "cell")],
    ids=["uniform", "fuller", "table", "fuller-cell"])
def test_d10_d50_d90_follow_the_requested_gradation(gradation, orientation):
    size = 0.25 if orientation == "cell" else 0.35
    particles = generate_particles(config(gradation, size=size, orientation=orientation),
                                   seed=11)
    assert 300 <= particles.n_particles <= 800  # a few hundred particles
    requested = requested_sizes({"gradation": gradation, "width": size, "height": size},
                                (0.1, 0.5, 0.9))
    np.testing.assert_allclose(requested, [requested_dx(gradation, x) for x in (0.1, 0.5, 0.9)],
                               rtol=1e-3)
    for x in (0.1, 0.5, 0.9):
        wanted = requested_dx(gradation, x)
        drawn = sieve_dx(particles.target_diameters, x)
        made = sieve_dx(particles.diameters, x)
        assert drawn == pytest.approx(wanted, rel=0.02), x  # the sampler itself
        assert made == pytest.approx(wanted, rel=0.10), x  # the polygons (issue requirement)
    assert particles.diameters.min() >= 0.9 * gradation["d_min"]
    assert particles.diameters.max() <= gradation["d_max"] * (1.0 + 1e-12)


def test_target_diameters_without_gradation_fill_the_box():
    cfg = config(None, size=0.1, n_particles=25)
    diameters = target_diameters(cfg["assembly"], np.random.default_rng(0))
    assert diameters.shape == (25,)
    assert np.all(diameters == diameters[0])
    solid = 25 * math.pi / 4.0 * diameters[0] ** 2
    assert solid == pytest.approx(loose_solid_fraction(cfg) * 0.01, rel=1e-12)


def test_mass_passing_matches_a_loop():
    rng = np.random.default_rng(4)
    diameters = rng.uniform(0.005, 0.02, 57)
    sizes = np.array([0.001, 0.007, 0.01, 0.015, 0.03])
    total = sum(d * d for d in diameters)
    expected = [sum(d * d for d in diameters if d <= size) / total for size in sizes]
    np.testing.assert_allclose(mass_passing(diameters, sizes), expected, rtol=1e-12)


# ------------------------------------------------------------------------------------------------
# Reproducibility
# ------------------------------------------------------------------------------------------------
def test_same_seed_same_assembly_bit_for_bit_and_different_seed_differs():
    cfg = config(TABLE, size=0.1)
    first = generate_particles(cfg, seed=7)
    again = generate_particles(cfg, seed=7)
    other = generate_particles(cfg, seed=8)
    assert first.seed == 7 and other.seed == 8
    assert len(first.polygons) == len(again.polygons)
    assert all(np.array_equal(a, b) for a, b in zip(first.polygons, again.polygons))
    assert np.array_equal(first.diameters, again.diameters)
    assert np.array_equal(first.target_diameters, again.target_diameters)
    mesh_a, _ = mesh_particles(first, 6)
    mesh_b, _ = mesh_particles(again, 6)
    assert np.array_equal(mesh_a.reference_position, mesh_b.reference_position)
    assert np.array_equal(mesh_a.element_nodes, mesh_b.element_nodes)
    differs = len(first.polygons) != len(other.polygons) or any(
        a.shape != b.shape or not np.array_equal(a, b)
        for a, b in zip(first.polygons, other.polygons)
    )
    assert differs
    # The configured seed is used when none is given.
    default = generate_particles(config(TABLE, size=0.1, seed=7))
    assert all(np.array_equal(a, b) for a, b in zip(first.polygons, default.polygons))


# ------------------------------------------------------------------------------------------------
# Meshing (property-style over many seeds)
# ------------------------------------------------------------------------------------------------
def _check_mesh(particles, per_diameter):
    mesh, quality = mesh_particles(particles, per_diameter)
    assert mesh.n_bodies == particles.n_particles and len(quality) == particles.n_particles
    worst_min, worst_max, worst_sine, worst_edge = 180.0, 0.0, 1.0, math.inf
    for body, polygon in enumerate(particles.polygons):
        quads = mesh.element_nodes[mesh.element_body == body]
        assert quads.shape[0] == quality[body]["n_elements"] >= 3
        nodes = mesh.reference_position
        area = sum(shoelace(nodes[quad]) for quad in quads)
        assert area == pytest.approx(shoelace(polygon), rel=1e-9)
        element_size = particles.diameters[body] / per_diameter
        for quad in quads:
            angles, sines = corner_angles(nodes[quad])
            worst_min = min(worst_min, min(angles))
            worst_max = max(worst_max, max(angles))
            worst_sine = min(worst_sine, min(sines))
            for k in range(4):
                edge = math.dist(nodes[quad[k]], nodes[quad[(k + 1) % 4]])
                worst_edge = min(worst_edge, edge / element_size)
        assert quality[body]["min_angle_min"] >= MIN_ANGLE
    report = assembly_quality(quality)
    assert report["n_elements"] == mesh.n_elements
    assert report["min_angle"] == pytest.approx(worst_min, abs=1e-9)
    assert report["max_angle"] == pytest.approx(worst_max, abs=1e-9)
    assert report["scaled_jacobian_min"] == pytest.approx(worst_sine, abs=1e-12)
    return worst_min, worst_max, worst_sine, worst_edge


def test_quad_quality_over_many_assemblies():
    """20 assemblies of 30-70 particles at 6 elements per diameter, 3 at 10."""
    worst = [180.0, 0.0, 1.0, math.inf]
    cases = [(config(None, size=0.1), seed, 6) for seed in range(12)]
    # (graded boxes hold about 40 grains at the loose solid fraction of random orientations)
    cases += [(config(UNIFORM, size=0.128), seed, 6) for seed in range(12, 17)]
    # A wide gradation (4:1): small cells squeezed between large ones are the hard case.
    cases += [(config(FULLER, size=0.085), seed, 6) for seed in range(17, 20)]
    cases += [(config(None, size=0.1), 20, 10), (config(UNIFORM, size=0.128), 21, 10),
              (config(TABLE, size=0.1), 22, 10)]
    for cfg, seed, per_diameter in cases:
        particles = generate_particles(cfg, seed=seed)
        assert 30 <= particles.n_particles <= 70
        low, high, sine, edge = _check_mesh(particles, per_diameter)
        worst = [min(worst[0], low), max(worst[1], high), min(worst[2], sine),
                 min(worst[3], edge)]
    assert worst[0] >= MIN_ANGLE
    assert worst[1] <= MAX_ANGLE
    assert worst[2] >= MIN_SCALED_JACOBIAN
    # No collapsed edge (a degenerate quad can have harmless-looking angles): every quad edge
    # at least MIN_EDGE_FRACTION of the particle's target element size.
    assert worst[3] >= MIN_EDGE_FRACTION


def test_mesh_particles_names_a_particle_it_cannot_mesh():
    square = np.array([[0.0, 0.0], [0.01, 0.0], [0.01, 0.01], [0.0, 0.01]])
    # A 10 degree sliver: its tip stays in one quad, far below the 25 degree bound.
    sliver = np.array([[0.02, 0.0], [0.05, 0.0], [0.02, 0.03 * math.tan(math.radians(10.0))]])
    polygons = [square, sliver]
    diameters = np.array([math.sqrt(4.0 * shoelace(p) / math.pi) for p in polygons])
    particles = ParticleSet(polygons=polygons, diameters=diameters,
                            target_diameters=diameters.copy(), box=(0.0, 0.0, 0.06, 0.02),
                            seed=0)
    with pytest.raises(ValueError, match=r"particle 1 .*min angle"):
        mesh_particles(particles, 6)
    with pytest.raises(ValueError, match="elements_per_diameter"):
        mesh_particles(particles, 0)


# ------------------------------------------------------------------------------------------------
# Bad input fails early, naming the key and the allowed range
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "assembly, key, allowed",
    [
        ({"gradation": {**UNIFORM, "d_min": 0.0}}, "assembly.gradation.d_min", "> 0"),
        ({"gradation": {**UNIFORM, "d_min": -0.01}}, "assembly.gradation.d_min", "> 0"),
        ({"gradation": {**UNIFORM, "d_max": 0.0}}, "assembly.gradation.d_max", "> 0"),
        ({"gradation": {**UNIFORM, "d_min": 0.02}}, "assembly.gradation.d_min", "< "),
        ({"gradation": {**UNIFORM, "d_max": 0.2}}, "assembly.gradation.d_max", "d_max <="),
        ({"gradation": {**UNIFORM, "d_min": 2e-6}}, "assembly.gradation.d_min", "at most"),
        ({"gradation": {**FULLER, "exponent": 0.0}}, "assembly.gradation.exponent", "> 0"),
        ({"gradation": {**TABLE, "sizes": [0.006, 0.014, 0.01, 0.02]}},
         "assembly.gradation.sizes[2]", "increasing"),
        ({"gradation": {**TABLE, "passing": [0.0, 0.2, 0.6, 0.9]}},
         "assembly.gradation.passing[3]", "must be 1"),
        ({"gradation": {**TABLE, "sizes": [0.006, 0.01, 0.014, 0.03]}},
         "assembly.gradation.sizes[3]", "within"),
        ({"gradation": None, "n_particles": 0}, "assembly.n_particles", ">= 1"),
        ({"gradation": None, "n_particles": None}, "assembly.n_particles",
         "without assembly.gradation"),
        ({"gradation": UNIFORM, "n_particles": 100}, "assembly.n_particles", "inconsistent"),
        ({"orientation": "aligned"}, "assembly.orientation", "random, cell"),
        ({"gradation": None, "n_particles": 1, "height": 0.002}, "assembly.n_particles",
         "n_particles >= "),
        ({"width": 0.0}, "assembly.width", "> 0"),
        ({"height": -1.0}, "assembly.height", "> 0"),
        ({"elements_per_diameter": 1}, "assembly.elements_per_diameter", ">= 2"),
        ({"seed": -1}, "assembly.seed", ">= 0"),
    ],
)
def test_bad_input_fails_early_naming_the_key(assembly, key, allowed):
    section = {**load_config()["assembly"], **assembly}
    with pytest.raises(ConfigError) as info:
        generate_particles({"assembly": section})
    assert info.value.key == key
    assert key in str(info.value) and allowed in str(info.value)


def test_unplaceable_gradation_names_the_gradation(monkeypatch):
    import fdem_core.generation as generation

    # Random sequential addition with one try per disc cannot place a few hundred discs.
    monkeypatch.setattr(generation, "_RSA_ATTEMPTS", 1)
    with pytest.raises(ConfigError, match=r"assembly.gradation: cannot place particle") as info:
        generate_particles(config(UNIFORM, size=0.25), seed=0)
    assert info.value.key == "assembly.gradation"


# ------------------------------------------------------------------------------------------------
# The number of grains follows from the box and the gradation
# ------------------------------------------------------------------------------------------------
def test_grain_count_follows_the_box_and_a_given_count_must_agree():
    cfg = config(UNIFORM, size=0.1)
    count = expected_particle_count(cfg["assembly"])
    assert count == generate_particles(cfg, seed=2).n_particles
    # the same count stated beside the gradation is accepted, a count off by far is refused
    # by the configuration check itself, naming both keys, before anything is generated
    assert load_config(overrides={"assembly.gradation": UNIFORM, "assembly.n_particles": count})
    with pytest.raises(ConfigError) as info:
        load_config(overrides={"assembly.gradation": UNIFORM, "assembly.n_particles": 3 * count})
    assert info.value.key == "assembly.n_particles"
    assert "assembly.gradation" in str(info.value) and "assembly.width" in str(info.value)
    # the box for a count holds that count (the size study's ladder)
    width, height = box_for_particle_count(cfg["assembly"], 3 * count)
    assert width == pytest.approx(0.1 * math.sqrt(3.0), rel=0.05) and width == height
    bigger = config(UNIFORM, size=width)
    assert abs(expected_particle_count(bigger["assembly"]) - 3 * count) <= 1
    with pytest.raises(ConfigError, match="assembly.gradation"):
        box_for_particle_count(config(None)["assembly"], 10)


def test_default_configuration_is_graded():
    assembly = load_config()["assembly"]
    assert assembly["gradation"] is not None and assembly["n_particles"] is None
    assert assembly["gradation"]["d_max"] / assembly["gradation"]["d_min"] >= 2.0
    assert assembly["orientation"] == "random" and assembly["target_void_ratio"] is None


def test_largest_turned_fit_of_a_square_in_itself():
    from fdem_core.generation import _largest_turned_fit

    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) * 1e-3
    for angle, expected in ((0.0, 1.0), (math.pi / 4, 1.0 / math.sqrt(2.0)),
                            (math.pi / 2, 1.0), (math.radians(30.0),
                                                 1.0 / (math.cos(math.radians(30.0))
                                                        + math.sin(math.radians(30.0))))):
        scale, translation, relative = _largest_turned_fit(square, square, angle)
        assert scale == pytest.approx(expected, rel=1e-6), angle
        np.testing.assert_allclose(translation, [0.5e-3, 0.5e-3], atol=1e-9)
        assert np.linalg.norm(relative, axis=1) == pytest.approx(math.sqrt(0.5) * 1e-3)
    # a degenerate cell: the polygon stays where it is, unturned and unscaled
    scale, translation, relative = _largest_turned_fit(square, square[[0, 1, 1, 0]], 0.3)
    assert scale == 1.0
    np.testing.assert_allclose(translation + relative, square, atol=1e-15)


def test_requested_sizes_step_over_a_flat_stretch_of_a_table():
    table = {"curve": "table", "d_min": 0.005, "d_max": 0.0125,
             "sizes": [0.005, 0.008, 0.0125], "passing": [0.0, 0.0, 1.0]}
    (d10,) = requested_sizes({"gradation": table, "width": 0.1, "height": 0.1}, (0.1,))
    assert d10 == pytest.approx(0.008 + 0.1 * 0.0045)
