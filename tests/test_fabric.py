"""Fabric and gradation diagnostics (fdem_core.fabric) and what they say about the generator.

Analytic cases first (squares whose facing edges and face contacts are known), then the
generator: grains of the ``random`` orientation mode face their neighbours like the same grains
turned independently (a Kolmogorov-Smirnov test), while the ``cell`` mode's jigsaw does not.
"""

import math

import numpy as np
import pytest
from scipy.stats import ks_2samp

from fdem_core.config import load_config
from fdem_core.fabric import (
    face_contact_fraction,
    fabric_summary,
    facing_edge_angles,
    neighbour_pairs,
    size_indices,
    turned_independently,
)
from fdem_core.generation import generate_particles

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def turned(polygon, degrees, about=None):
    centre = polygon.mean(axis=0) if about is None else np.asarray(about)
    a = math.radians(degrees)
    rotation = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return centre + (polygon - centre) @ rotation.T


def test_size_indices_read_the_area_passing_curve():
    # Three grains 1, 2, 3 mm: area shares 1/14, 4/14, 9/14 at 1, 2, 3 mm.
    indices = size_indices([0.003, 0.001, 0.002])
    # the curve through (1, 0), (1, 1/14), (2, 5/14), (3, 1)
    assert indices["d10"] == pytest.approx(0.001 + (0.1 - 1 / 14) / (4 / 14) * 0.001)
    assert indices["d50"] == pytest.approx(0.002 + (0.5 - 5 / 14) / (9 / 14) * 0.001)
    assert indices["d90"] == pytest.approx(0.002 + (0.9 - 5 / 14) / (9 / 14) * 0.001)
    assert indices["size_spread"] == pytest.approx(3.0)
    assert indices["n_particles"] == 3
    with pytest.raises(ValueError, match="diameters"):
        size_indices([0.001, -0.002])


@pytest.mark.parametrize("angle", [0.0, 12.0, 30.0, 45.0])
def test_facing_edge_angle_of_two_squares(angle):
    right = turned(SQUARE + [1.5, 0.0], angle)
    angles = facing_edge_angles([SQUARE, right], [(0, 1)])
    # the square's edge x = 1 faces the turned square's edge turned by `angle` (a square's
    # edges repeat every 90 degrees, so the angle folds into [0, 45])
    assert angles[0] == pytest.approx(min(angle, 90.0 - angle), abs=1e-9)


def test_face_contact_fraction_of_squares():
    touching = [SQUARE, SQUARE + [1.0, 0.0]]
    # one face of each of two squares in contact: 2 of 8 units of perimeter
    assert face_contact_fraction(touching) == pytest.approx(0.25, abs=0.01)
    half = [SQUARE, SQUARE + [1.0, 0.5]]
    assert face_contact_fraction(half) == pytest.approx(0.125, abs=0.01)
    apart = [SQUARE, SQUARE + [1.2, 0.0]]
    assert face_contact_fraction(apart) == 0.0
    # a corner on a face is a point contact, not a face contact
    corner = [SQUARE, turned(SQUARE, 45.0) + [1.0 + math.sqrt(0.5) - 0.5, 0.0]]
    assert face_contact_fraction(corner) < 0.01
    with pytest.raises(ValueError, match="angle_tolerance"):
        face_contact_fraction(touching, angle_tolerance=0.0)


def test_neighbour_pairs_keep_near_grains_only():
    far = SQUARE + [5.0, 0.0]
    near = SQUARE + [1.3, 0.0]
    pairs = neighbour_pairs([SQUARE, near, far])
    # a gap of 0.3 is within half the side (1.13 equivalent diameter); 3.7 is not
    assert pairs.tolist() == [[0, 1]]


def _assembly(orientation, seed):
    config = load_config(overrides={"assembly.orientation": orientation,
                                    "assembly.width": 0.12, "assembly.height": 0.12})
    return generate_particles(config, seed=seed)


def test_random_orientations_face_neighbours_like_independent_turns():
    """Facing-edge angles of the loose random-orientation assembly against the same grains
    turned again at random (the null hypothesis of independent orientations), for two seeds;
    the in-cell jigsaw of the same seeds fails the same test by far."""
    for seed in (3, 4):
        for orientation, independent in (("random", True), ("cell", False)):
            particles = _assembly(orientation, seed)
            pairs = neighbour_pairs(particles.polygons)
            assert len(pairs) >= particles.n_particles  # a real neighbourhood
            angles = facing_edge_angles(particles.polygons, pairs)
            reference = facing_edge_angles(
                turned_independently(particles.polygons, np.random.default_rng(100 + seed)),
                pairs)
            p_value = ks_2samp(angles, reference).pvalue
            if independent:
                assert p_value > 0.01, (seed, p_value)
            else:
                assert p_value < 1e-6, (seed, p_value)
                assert np.median(angles) < 10.0  # the jigsaw's parallel faces


def test_fabric_summary_has_every_field():
    particles = _assembly("random", 5)
    summary = fabric_summary(particles.polygons, particles.diameters)
    assert summary["gradation_n_particles"] == particles.n_particles
    assert summary["n_neighbour_pairs"] == int(summary["facing_edge_angle_histogram"].sum())
    assert len(summary["facing_edge_angle_bins"]) == len(summary["facing_edge_angle_histogram"]) + 1
    assert 0.0 <= summary["face_contact_fraction"] <= 1.0
    assert 0.0 < summary["facing_edge_angle_median"] < 90.0
