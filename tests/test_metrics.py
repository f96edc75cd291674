"""Per-run metrics on synthetic curves whose answers are known (analysis/metrics.py)."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis.metrics import (METRIC_UNITS, dilatancy_angle, max_dilatancy_angle, peak,
                              replicate_statistics, residual_dilatancy_angle, residual_mean,
                              run_metrics, secant_modulus_50, windowed_mean_max)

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
    metrics = run_metrics(records, residual_window=0.02, dilatancy_window=0.01,
                          peak_window=0.0, residual_dilatancy_tolerance=3.0)
    assert set(metrics) == set(METRIC_UNITS)
    assert metrics["peak_friction_angle"] == pytest.approx(
        math.degrees(math.asin(PEAK_Q / (PEAK_Q + 2 * sigma_3))), rel=1e-6)
    assert metrics["final_void_ratio"] == pytest.approx(0.25)
    assert metrics["max_dilatancy_angle"] == pytest.approx(dilatancy_angle(-0.1))
    assert metrics["residual_friction_angle"] < metrics["peak_friction_angle"]
    # eps_v = -0.1 eps_a: psi = 2.7 degree over the residual window, within 3 degree
    assert metrics["residual_dilatancy_angle"] == pytest.approx(dilatancy_angle(-0.1))
    assert metrics["residual_reached"] == 1


def _brute_window_mean(strain, values, start, window):
    """Mean over [start, start + window] of the series linear between records: the
    trapezoid on the records inside plus both ends, exact for a piecewise-linear series."""
    inside = (strain > start) & (strain < start + window)
    x = np.concatenate([[start], strain[inside], [start + window]])
    return np.trapezoid(np.interp(x, strain, values), x) / window


def test_windowed_mean_max_equals_a_brute_force_search():
    rng = np.random.default_rng(7)
    strain = np.cumsum(rng.uniform(0.0, 2e-4, 400))
    strain[50] = strain[49]  # a repeated strain (two records at one step) is allowed
    values = np.sin(strain / 0.01) + rng.normal(0.0, 0.3, strain.size)
    window = 0.0025
    best, at = windowed_mean_max(strain, values, window)
    starts = np.concatenate([strain[strain + window <= strain[-1]],
                             strain[strain - window >= strain[0]] - window])
    means = [_brute_window_mean(strain, values, s, window) for s in starts]
    assert best == pytest.approx(max(means), rel=1e-12)
    assert at == pytest.approx(starts[int(np.argmax(means))] + 0.5 * window, rel=1e-12)
    # a linear series: the best window is the last one, its mean the value at its middle
    best, at = windowed_mean_max(strain, 3.0 + 100.0 * strain, window)
    assert at == pytest.approx(strain[-1] - 0.5 * window, rel=1e-12)
    assert best == pytest.approx(3.0 + 100.0 * at, rel=1e-12)
    # a series shorter than the window is averaged whole
    assert windowed_mean_max([0.0, 0.001], [1.0, 3.0], 0.01) == pytest.approx((2.0, 0.0005))


def test_a_single_record_spike_does_not_set_the_windowed_peak():
    q = hump(STRAIN)
    spike = np.searchsorted(STRAIN, 0.06)
    q[spike] = 1.5 * PEAK_Q  # one record caught in a stick-slip event
    assert peak(STRAIN, q)[0] == pytest.approx(1.5 * PEAK_Q)  # the single largest record
    q_peak, strain_at_peak = peak(STRAIN, q, window=0.0025)
    assert q_peak < 1.001 * PEAK_Q
    assert strain_at_peak == pytest.approx(PEAK_STRAIN, abs=2e-4)
    # the friction angle's peak is windowed the same way
    sigma_3 = 1e6
    friction = np.degrees(np.arcsin(q / (q + 2 * sigma_3)))
    records = {"axial_strain": STRAIN, "deviatoric_stress": q,
               "mobilized_friction_angle": friction, "volumetric_strain": np.zeros_like(q),
               "void_ratio": np.full(q.size, 0.2)}
    metrics = run_metrics(records, 0.02, 0.01, peak_window=0.0025,
                          residual_dilatancy_tolerance=3.0)
    true_peak = math.degrees(math.asin(PEAK_Q / (PEAK_Q + 2 * sigma_3)))
    assert metrics["peak_friction_angle"] == pytest.approx(true_peak, rel=1e-3)
    assert metrics["peak_deviatoric_stress"] == pytest.approx(q_peak)


def test_windowed_peak_of_a_smooth_curve_is_its_max_less_the_averaging_bias():
    """A mean over w of a peak of curvature q'' = -q_p / e_p^2 is lower by about
    q_p (w / e_p)^2 / 24 (the second-order term of its Taylor series)."""
    for window in (0.0025, 0.01):
        q_peak, strain_at_peak = peak(STRAIN, hump(STRAIN), window)
        bias = PEAK_Q * (window / PEAK_STRAIN) ** 2 / 24
        assert q_peak < PEAK_Q
        assert q_peak == pytest.approx(PEAK_Q - bias, rel=0.1 * bias / PEAK_Q)
        assert strain_at_peak == pytest.approx(PEAK_STRAIN, abs=0.05 * window + 1e-4)


def test_peak_window_must_be_a_strain_at_least_zero():
    for bad in (-0.001, math.nan, math.inf, "0.01", None):
        with pytest.raises(ValueError, match="window"):
            peak(STRAIN, hump(STRAIN), bad)
    records = {"axial_strain": STRAIN, "deviatoric_stress": hump(STRAIN),
               "mobilized_friction_angle": np.full(STRAIN.size, 30.0),
               "volumetric_strain": np.zeros(STRAIN.size), "void_ratio": np.zeros(STRAIN.size)}
    with pytest.raises(ValueError, match="peak_window"):
        run_metrics(records, 0.02, 0.01, peak_window=-0.01, residual_dilatancy_tolerance=3.0)
    for bad in (0.0, -3.0, 91.0, math.nan):
        with pytest.raises(ValueError, match="residual_dilatancy_tolerance"):
            run_metrics(records, 0.02, 0.01, peak_window=0.0025,
                        residual_dilatancy_tolerance=bad)


def test_residual_friction_angle_only_where_the_volume_is_steady():
    friction = np.where(STRAIN > 0.1, 30.0, 45.0)
    q = 1e6 * np.ones_like(STRAIN)
    base = {"axial_strain": STRAIN, "deviatoric_stress": q,
            "mobilized_friction_angle": friction, "void_ratio": np.full(STRAIN.size, 0.2)}

    def metrics(volumetric):
        return run_metrics({**base, "volumetric_strain": volumetric}, 0.02, 0.01,
                           peak_window=0.0025, residual_dilatancy_tolerance=3.0)

    # dilating to the end at d(eps_v)/d(eps_a) = -0.3 (psi = 8.6 degree): not steady
    still_dilating = metrics(-0.3 * STRAIN)
    assert still_dilating["residual_dilatancy_angle"] == pytest.approx(dilatancy_angle(-0.3))
    assert math.isnan(still_dilating["residual_friction_angle"])
    assert still_dilating["residual_reached"] == 0
    # dilating until 0.1, then at constant volume: steady over the last 0.02
    steady = metrics(-0.3 * np.minimum(STRAIN, 0.1))
    assert steady["residual_dilatancy_angle"] == pytest.approx(0.0, abs=1e-9)
    assert steady["residual_friction_angle"] == pytest.approx(30.0)
    assert steady["residual_reached"] == 1
    # the tolerance decides: a 2.7 degree slope passes 3 degree, fails 2 degree
    slope = -0.1 * STRAIN
    assert metrics(slope)["residual_reached"] == 1
    assert run_metrics({**base, "volumetric_strain": slope}, 0.02, 0.01, peak_window=0.0025,
                       residual_dilatancy_tolerance=2.0)["residual_reached"] == 0
    # fewer than three records in the window: no slope, so not reached
    assert math.isnan(residual_dilatancy_angle([0.0, 0.05, 0.1], [0.0, 0.0, 0.0], 0.06))
    assert not math.isnan(residual_dilatancy_angle([0.0, 0.05, 0.1], [0.0, 0.0, 0.0], 0.1))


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
