"""The traction-separation figure: the core's law against its analytic envelope."""

import math

import numpy as np
import pytest
import xarray as xr

from analysis.law_figure import cohesive_element_size, law_curves, write_law_figures
from fdem_core.config import load_config

T, C, PHI, GI, GII, MU = 4e6, 12e6, 30.0, 25.0, 80.0, 0.4
SIGMA = 2e6
H = 3e-3


@pytest.fixture(scope="module")
def config():
    return load_config(overrides={
        "cohesive.tensile_strength": T, "cohesive.cohesion": C, "cohesive.friction_angle": PHI,
        "cohesive.fracture_energy_mode_1": GI, "cohesive.fracture_energy_mode_2": GII,
        "contact.friction": MU, "biaxial.confining_pressures": [5e5, SIGMA]})


@pytest.fixture(scope="module")
def curves(config):
    return law_curves(config, H)


def envelope_at(curve, separation):
    return np.interp(separation, curve.envelope_separation, curve.envelope_traction)


def test_mode_one_peak_area_and_envelope(curves):
    mode_1 = curves[0]
    assert mode_1.name == "mode_1" and mode_1.normal_stress == 0.0
    assert mode_1.traction.max() == pytest.approx(T, rel=1e-9)
    # the analytic monotone envelope encloses GI: 1/2 T (2 GI / T)
    assert np.trapezoid(mode_1.envelope_traction, mode_1.envelope_separation) == pytest.approx(
        GI, rel=1e-12)
    # the core's curve: the cyclic path ends failed at zero traction, the unload-reload loop
    # stores and returns energy, so the work along the whole curve is GI as well
    work = np.trapezoid(mode_1.traction, mode_1.separation)
    assert work == pytest.approx(GI, rel=1e-9)
    assert mode_1.fracture_energy[-1] == pytest.approx(GI, rel=1e-9)
    assert mode_1.damage[-1] == 1.0 and mode_1.traction[-1] == 0.0
    # loading, and the part beyond the turning point after reloading, lie on the envelope
    turn = int(np.argmax(np.diff(mode_1.separation) < 0))
    bottom = turn + int(np.argmin(mode_1.separation[turn:]))
    first_return = bottom + int(np.argmax(mode_1.separation[bottom:] >= mode_1.separation[turn]))
    on_envelope = np.r_[0:turn + 1, first_return:mode_1.separation.size]
    np.testing.assert_allclose(mode_1.traction[on_envelope],
                               envelope_at(mode_1, mode_1.separation[on_envelope]),
                               rtol=1e-9, atol=1e-9 * T)
    # unloading goes along the damaged secant to the origin, not along the envelope
    back = slice(turn + 1, first_return)
    secant = mode_1.traction[turn] / mode_1.separation[turn]
    np.testing.assert_allclose(mode_1.traction[back], secant * mode_1.separation[back],
                               rtol=1e-9, atol=1e-9 * T)
    assert first_return - turn > 100 and np.min(mode_1.separation[back]) == 0.0
    assert np.all(mode_1.traction[back] < envelope_at(mode_1, mode_1.separation[back])
                  + 1e-9 * T)


def test_mode_two_under_compression_peak_and_friction(curves):
    mode_2 = curves[1]
    peak = C + SIGMA * math.tan(math.radians(PHI))
    assert mode_2.name == "mode_2_compression" and mode_2.normal_stress == SIGMA
    assert mode_2.traction.max() == pytest.approx(peak, rel=1e-9)
    assert mode_2.fracture_energy[-1] == pytest.approx(GII, rel=1e-9)
    assert mode_2.damage[-1] == 1.0
    final = 2 * GII / peak
    after_failure = mode_2.separation > final * (1 + 1e-9)
    assert after_failure.sum() > 10
    np.testing.assert_allclose(mode_2.traction[after_failure], MU * SIGMA, rtol=1e-9)
    # the monotone loading up to the turning point follows the envelope
    turn = int(np.argmax(np.diff(mode_2.separation) < 0))
    np.testing.assert_allclose(mode_2.traction[:turn + 1],
                               envelope_at(mode_2, mode_2.separation[:turn + 1]),
                               rtol=1e-9, atol=1e-9 * peak)
    # the envelope's linear softening, extended from its peak to zero traction, ends at
    # 2 GII / peak: its triangle is GII
    assert mode_2.envelope_separation[2] == pytest.approx(final, rel=1e-12)
    assert 0.5 * mode_2.envelope_traction[1] * mode_2.envelope_separation[2] == \
        pytest.approx(GII, rel=1e-12)


def test_parameters_come_from_the_configuration(config):
    weaker = load_config(overrides={"cohesive.tensile_strength": 2e6})
    assert law_curves(weaker, H)[0].traction.max() == pytest.approx(2e6, rel=1e-9)
    # a finer element is stiffer: the onset separation T / kn0 scales with h
    coarse, fine = law_curves(config, H)[0], law_curves(config, H / 4)[0]
    onset = [c.separation[np.argmax(c.traction)] for c in (coarse, fine)]
    assert onset[1] == pytest.approx(onset[0] / 4, rel=1e-9)
    with pytest.raises(ValueError, match="element_size"):
        law_curves(config, 0.0)


def test_element_size_from_a_breakable_run_or_the_configuration(config):
    # two elements (1 x 1 mm and 2 x 1 mm) joined by one CIE: h = sqrt((1 + 2) / 2) mm
    position = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [1, 0], [3, 0], [3, 1], [1, 1]]) * 1e-3
    run = xr.Dataset({
        "node_reference_position": (("node", "xy"), position),
        "element_nodes": (("element", "corner"), np.array([[0, 1, 2, 3], [4, 5, 6, 7]])),
        "cie_elements": (("cie", "face"), np.array([[0, 1]])),
    })
    assert cohesive_element_size({"a": run}, config) == pytest.approx(math.sqrt(1.5) * 1e-3,
                                                                       rel=1e-12)
    # without a run: the requested d50 of the gradation (a Fuller curve, P = (d^n - a^n) /
    # (b^n - a^n)) over the elements per diameter
    assembly = config["assembly"]
    n, a, b = (assembly["gradation"][key] for key in ("exponent", "d_min", "d_max"))
    d50 = (a**n + 0.5 * (b**n - a**n)) ** (1.0 / n)
    assert cohesive_element_size({}, config) == pytest.approx(
        d50 / assembly["elements_per_diameter"], rel=1e-3)
    # equal grains: the equivalent diameter of the box area shared by n_particles of them
    equal = {**config, "assembly": {**assembly, "gradation": None, "n_particles": 25}}
    expected = math.sqrt(4 * assembly["width"] * assembly["height"]
                         / (math.pi * 25)) / assembly["elements_per_diameter"]
    assert cohesive_element_size({}, equal) == pytest.approx(expected, rel=1e-12)


def test_writer_draws_both_panels(tmp_path, config):
    (figure,) = write_law_figures(None, {}, tmp_path, config)
    assert figure.stem == "traction_separation"
    assert [p.name for p in figure.paths] == ["traction_separation.png",
                                              "traction_separation.svg"]
    assert all(p.stat().st_size > 1000 for p in figure.paths)
    assert "mode I" in figure.caption and "envelope" in figure.caption
    svg = figure.paths[1].read_text()
    assert svg.count('id="computed"') == 2 and svg.count('id="envelope"') == 2
