"""Per-run metrics on synthetic curves whose answers are known (analysis/metrics.py)."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis.metrics import (dilatancy_angle, max_dilatancy_angle, peak, replicate_statistics,
                              residual_mean, run_metrics, secant_modulus_50)

STRAIN = np.linspace(0.0, 0.15, 1501)
PEAK_STRAIN, PEAK_Q = 0.03, 2.0e6


def hump(strain):
    """q = q_p (e/e_p) exp(1 - e/e_p): peak q_p exactly at e_p."""
    return PEAK_Q * (strain / PEAK_STRAIN) * np.exp(1.0 - strain / PEAK_STRAIN)


def test_peak_of_a_known_hump():
    q_peak, strain_at_peak = peak(STRAIN, hump(STRAIN))
    assert q_peak == pytest.approx(PEAK_Q, rel=1e-6)
    assert strain_at_peak == pytest.approx(PEAK_STRAIN, abs=1e-4)


def test_secant_modulus_matches_the_half_peak_crossing():
    q = hump(STRAIN)
    # first root of (e/e_p) exp(1 - e/e_p) = 1/2 below e_p, by bisection on the exact curve
    low, high = 0.0, PEAK_STRAIN
    for _ in range(100):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if hump(middle) < 0.5 * PEAK_Q else (low, middle)
    expected = 0.5 * PEAK_Q / low
    assert secant_modulus_50(STRAIN, q) == pytest.approx(expected, rel=1e-3)


def test_dilatancy_angle_of_a_known_slope():
    # contraction then dilation at a constant slope d(eps_v)/d(eps_a) = -0.5
    volumetric = np.where(STRAIN < 0.02, 0.2 * STRAIN, 0.004 - 0.5 * (STRAIN - 0.02))
    expected = math.degrees(math.asin(0.5 / 2.5))
    assert dilatancy_angle(-0.5) == pytest.approx(expected)
    assert max_dilatancy_angle(STRAIN, volumetric, 0.01) == pytest.approx(expected, rel=1e-9)
    # contraction has a negative angle; no shearing (lateral contraction as fast as axial) none
    assert dilatancy_angle(0.2) < 0
    assert math.isnan(dilatancy_angle(2.0)) and math.isnan(dilatancy_angle(5.0))


def test_residual_mean_over_the_last_window():
    friction = np.where(STRAIN > 0.1, 30.0, 45.0)
    assert residual_mean(STRAIN, friction, 0.02) == pytest.approx(30.0)
    linear = 10.0 + 100.0 * STRAIN  # mean over [0.13, 0.15] is the value at 0.14
    assert residual_mean(STRAIN, linear, 0.02) == pytest.approx(24.0, rel=1e-9)


def test_run_metrics_has_every_metric():
    q = hump(STRAIN)
    sigma_3 = 1e6
    friction = np.degrees(np.arcsin(q / (q + 2 * sigma_3)))
    records = {"axial_strain": STRAIN, "deviatoric_stress": q,
               "mobilized_friction_angle": friction, "volumetric_strain": -0.1 * STRAIN,
               "void_ratio": np.linspace(0.2, 0.25, STRAIN.size)}
    metrics = run_metrics(records, residual_window=0.02, dilatancy_window=0.01)
    assert metrics["peak_friction_angle"] == pytest.approx(
        math.degrees(math.asin(PEAK_Q / (PEAK_Q + 2 * sigma_3))), rel=1e-6)
    assert metrics["final_void_ratio"] == pytest.approx(0.25)
    assert metrics["max_dilatancy_angle"] == pytest.approx(dilatancy_angle(-0.1))
    assert metrics["residual_friction_angle"] < metrics["peak_friction_angle"]


def test_bad_series_are_refused():
    with pytest.raises(ValueError, match="axial_strain must not decrease"):
        peak(STRAIN[::-1], hump(STRAIN))
    with pytest.raises(ValueError, match="deviatoric_stress"):
        peak(STRAIN, hump(STRAIN)[:-1])
    with pytest.raises(ValueError, match="window"):
        residual_mean(STRAIN, STRAIN, 0.0)


def test_replicate_statistics_mean_and_sample_spread():
    table = pd.DataFrame({
        "assembly": ["breakable"] * 3 + ["unbreakable"] + ["breakable"],
        "confining_pressure": [5e5, 5e5, 5e5, 5e5, 1e6],
        "replicate": [0, 1, 2, 0, 0],
        "peak_friction_angle": [40.0, 42.0, 44.0, 50.0, 38.0],
        "final_void_ratio": [0.2, 0.3, np.nan, 0.25, 0.22],
        "run_file": ["a", "b", "c", "d", "e"],
    })
    stats = replicate_statistics(table)
    assert list(stats.columns) == ["assembly", "confining_pressure", "n_replicates",
                                   "peak_friction_angle_mean", "peak_friction_angle_std",
                                   "final_void_ratio_mean", "final_void_ratio_std"]
    assert len(stats) == 3  # one row per assembly x pressure, sorted
    first = stats.iloc[0]
    assert (first.assembly, first.confining_pressure, first.n_replicates) == ("breakable",
                                                                               5e5, 3)
    # 40, 42, 44: mean 42, sample standard deviation sqrt((4 + 0 + 4) / 2) = 2
    assert first.peak_friction_angle_mean == pytest.approx(42.0)
    assert first.peak_friction_angle_std == pytest.approx(2.0)
    # the NaN replicate is left out: 0.2, 0.3 -> mean 0.25, std sqrt(2 x 0.05^2) = 0.0707107
    assert first.final_void_ratio_mean == pytest.approx(0.25)
    assert first.final_void_ratio_std == pytest.approx(0.05 * math.sqrt(2))
    # one replicate: the mean is its value, the spread undefined
    single = stats[(stats.assembly == "unbreakable")].iloc[0]
    assert single.peak_friction_angle_mean == 50.0 and math.isnan(single.peak_friction_angle_std)
    assert stats.iloc[1].confining_pressure == 1e6 and stats.iloc[1].assembly == "breakable"
    with pytest.raises(ValueError, match="replicate"):
        replicate_statistics(table.drop(columns="replicate"))
    with pytest.raises(ValueError, match="no column"):
        replicate_statistics(table, ["dilatancy"])
