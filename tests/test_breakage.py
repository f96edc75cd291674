"""Size distributions and breakage indices on distributions with known answers."""

import math

import numpy as np
import pytest

from analysis.breakage import (EINAV_FRACTAL_EXPONENT, broken_cie_fractions,
                               einav_relative_breakage, equivalent_diameter, fragment_sizes,
                               hardin_relative_breakage, marsal_breakage, passing_fraction,
                               retained_fractions, sample_area, ultimate_passing,
                               work_per_unit_area)

D = 0.016  # m, every particle before breakage


def disc_area(d):
    return math.pi * d * d / 4


def test_equivalent_diameter_of_fragments():
    # three elements: two form fragment 7 (area 2a), one fragment 3 (area a)
    a = disc_area(0.01)
    diameter, area = fragment_sizes([a, a, a], [7, 3, 7])
    assert area == pytest.approx([a, 2 * a])
    assert diameter == pytest.approx([0.01, 0.01 * math.sqrt(2)])
    assert equivalent_diameter(disc_area(0.02)) == pytest.approx(0.02)


def test_hardin_of_half_the_area_one_decade_finer():
    # before: all area at size D. after: half the area in fragments of D/10.
    # Passing curve on log10(d) from the finest size D/100 to D: Bp = 2 decades of
    # (1 - F0) = 1; Bt = 0.5 x 1 decade. Br = 0.25.
    before = (np.full(4, D), np.full(4, disc_area(D)))
    small = D / 10
    n_small = int(round(2 * disc_area(D) / disc_area(small)))  # two particles' area
    after = (np.concatenate([np.full(2, D), np.full(n_small, small)]),
             np.concatenate([np.full(2, disc_area(D)), np.full(n_small, disc_area(small))]))
    assert hardin_relative_breakage(before, after, finest=D / 100) == pytest.approx(0.25)
    assert hardin_relative_breakage(before, before, finest=D / 100) == pytest.approx(0.0)
    # everything at the finest size is complete breakage
    finest = (np.full(3, D / 100), np.ones(3))
    assert hardin_relative_breakage(before, finest, finest=D / 100) == pytest.approx(1.0)


def test_marsal_of_half_the_area_moved_down_one_sieve():
    sieves = [D / 20, D / 2, 2 * D]
    before = (np.full(4, D), np.ones(4))
    after = (np.array([D, D, D / 10, D / 10]), np.ones(4))
    assert retained_fractions(*before, sieves) == pytest.approx([0, 0, 1, 0])
    assert retained_fractions(*after, sieves) == pytest.approx([0, 0.5, 0.5, 0])
    assert marsal_breakage(before, after, sieves) == pytest.approx(0.5)
    assert passing_fraction(*after, [D / 10, D / 2, D]) == pytest.approx([0.5, 0.5, 1.0])


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="finest"):
        hardin_relative_breakage((np.full(2, D), np.ones(2)), (np.full(2, D), np.ones(2)),
                                 finest=2 * D)
    with pytest.raises(ValueError, match="sieves"):
        retained_fractions(np.full(2, D), np.ones(2), [0.02, 0.01])
    with pytest.raises(ValueError, match="one length"):
        fragment_sizes([1.0, 2.0], [0])


def test_one_grading_with_known_hardin_marsal_and_einav_indices():
    # before: every particle at size D. after: half the area in fragments of D/10.
    # Finest size D/100, so the range is 2 decades of log10(d); sieves D/20, D/2, 2D.
    #   Hardin:  Bp = 2 x (1 - F0) = 2, Bt = 0.5 x 1 decade = 0.5          -> Br  = 0.25
    #   Marsal:  retained on [D/2, 2D) falls from 1 to 0.5                   -> Bg  = 0.5
    #   Einav:   integral of F_u = (d/D)^0.5 over log10 d in [D/100, D]
    #            = (1 - 0.01^0.5) / (0.5 ln 10) = 0.9 / 1.151293 = 0.781729;
    #            F0 = 0 below D, so Bp* = 0.781729 and Br* = 0.5 / 0.781729 = 0.639608
    before = (np.full(4, D), np.full(4, disc_area(D)))
    small = D / 10
    n_small = int(round(2 * disc_area(D) / disc_area(small)))
    after = (np.concatenate([np.full(2, D), np.full(n_small, small)]),
             np.concatenate([np.full(2, disc_area(D)), np.full(n_small, disc_area(small))]))
    assert hardin_relative_breakage(before, after, finest=D / 100) == pytest.approx(0.25)
    assert marsal_breakage(before, after, [D / 20, D / 2, 2 * D]) == pytest.approx(0.5)
    assert einav_relative_breakage(before, after, finest=D / 100) == pytest.approx(
        0.639608, abs=2e-6)
    assert EINAV_FRACTAL_EXPONENT == 0.5
    assert einav_relative_breakage(before, before, finest=D / 100) == pytest.approx(0.0)


def test_einav_of_the_fractal_grading_itself_is_one():
    # A fine discrete sampling of F_u = (d/D)^a on [finest, D]: the area F_u(finest) at the
    # finest size, then the increments of F_u at log-spaced sizes (each bin's upper edge).
    finest, a = D / 100, 0.7
    edges = np.geomspace(finest, D, 4001)
    passing = ultimate_passing(edges, D, exponent=a)
    sizes = np.concatenate([[finest], edges[1:]])
    areas = np.concatenate([[passing[0]], np.diff(passing)])
    before = (np.full(3, D), np.ones(3))
    # the upper-edge sampling lies below the curve by half a bin on average: 1e-3 suffices
    assert einav_relative_breakage(before, (sizes, areas), finest, exponent=a) == pytest.approx(
        1.0, abs=1e-3)
    assert passing[-1] == pytest.approx(1.0) and passing[0] == pytest.approx(0.01 ** a)


def test_broken_fractions_by_mode_and_work_per_unit_area():
    fractions = broken_cie_fractions([0, 2, 6], [0, 1, 2], 20)
    assert fractions["tensile"] == pytest.approx([0, 0.1, 0.3])
    assert fractions["shear"] == pytest.approx([0, 0.05, 0.1])
    assert fractions["total"] == pytest.approx([0, 0.15, 0.4])
    # a recorded total wins over the sum of the modes
    assert broken_cie_fractions([1], [1], 4, broken_total=[3])["total"] == pytest.approx([0.75])
    # A = A_solid (1 + e): 0.04 m² of grains at e = 0.25 is a 0.05 m² sample; 10 J/m over it
    area = sample_area(0.04, 0.25)
    assert area == pytest.approx(0.05)
    assert work_per_unit_area([0.0, 10.0], area) == pytest.approx([0.0, 200.0])
    with pytest.raises(ValueError, match="n_cie"):
        broken_cie_fractions([0], [0], 0)
    with pytest.raises(ValueError, match="one length"):
        broken_cie_fractions([0, 1], [0], 4)
    with pytest.raises(ValueError, match="area"):
        work_per_unit_area([1.0], 0.0)


def test_einav_refuses_a_grading_already_finer_than_fractal():
    finest = (np.full(3, D / 100), np.ones(3))
    with pytest.raises(ValueError, match="as fine as the fractal"):
        einav_relative_breakage((np.concatenate([[D], np.full(3, D / 100)]), np.ones(4)),
                                finest, finest=D / 100)
