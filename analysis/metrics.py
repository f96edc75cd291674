"""Per-run metrics of a biaxial test, computed from its time series (DESIGN §2, §5).

Every function takes plain arrays on the records of the shear phase (axial strain increasing
from 0) and returns a number, so it can be checked on synthetic curves whose answer is known.
Signs follow the outputs: compression positive, so a dilating sample has a *decreasing*
volumetric strain.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["METRIC_UNITS", "REPLICATE_KEYS", "dilatancy_angle", "max_dilatancy_angle", "peak",
           "replicate_statistics", "residual_dilatancy_angle", "residual_mean", "run_metrics",
           "secant_modulus_50", "windowed_mean_max"]


def _series(values, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"{name}: expected a non-empty 1-D series, got shape {array.shape}")
    return array


def _strain_and(axial_strain, values, name: str) -> tuple[np.ndarray, np.ndarray]:
    strain = _series(axial_strain, "axial_strain")
    series = _series(values, name)
    if series.shape != strain.shape:
        raise ValueError(f"{name}: {series.size} values for {strain.size} axial strains")
    if np.any(np.diff(strain) < 0):
        raise ValueError("axial_strain must not decrease (records of the shear phase)")
    return strain, series


def _check_window(window, name: str, allow_zero: bool = False) -> float:
    if not isinstance(window, (int, float, np.floating, np.integer)) or isinstance(window, bool):
        raise ValueError(f"{name} must be an axial strain (a number), got {window!r}")
    if not (math.isfinite(window) and (window >= 0 if allow_zero else window > 0)):
        raise ValueError(f"{name} must be a finite axial strain {'>=' if allow_zero else '>'} 0,"
                         f" got {window}")
    return float(window)


def _cumulative(strain: np.ndarray, series: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Trapezoidal integral of the piecewise-linear ``series`` from ``strain[0]`` to ``at``."""
    total = np.concatenate([[0.0], np.cumsum(0.5 * (series[1:] + series[:-1]) * np.diff(strain))])
    i = np.clip(np.searchsorted(strain, at, side="right") - 1, 0, strain.size - 1)
    value_at = np.interp(at, strain, series)
    return total[i] + 0.5 * (series[i] + value_at) * (at - strain[i])


def windowed_mean_max(axial_strain, values, window: float) -> tuple[float, float]:
    """Largest moving mean of ``values`` over ``window`` of axial strain, and its middle.

    Each mean is the trapezoidal integral of the series (linear between records) over
    ``[e, e + window]`` divided by ``window``, as in :func:`residual_mean`; the windows tried
    are those inside the records that start or end at a record (the mean of a series linear
    between records is largest at such a window but within a fraction of the record spacing).
    A series spanning less than the window is averaged whole. Records with a NaN value are
    left out. ``window = 0`` is the largest single record and its strain.

    Returns
    -------
    (largest_mean, axial_strain) : tuple of float
        The units of ``values``, and the axial strain at the middle of that window (the
        first such window if several tie).
    """
    window = _check_window(window, "window", allow_zero=True)
    strain, series = _strain_and(axial_strain, values, "values")
    keep = ~np.isnan(series)
    if not keep.any():
        raise ValueError("values: every value is NaN")
    strain, series = strain[keep], series[keep]
    if window == 0:
        index = int(np.argmax(series))
        return float(series[index]), float(strain[index])
    if strain[-1] - strain[0] <= window:
        if strain[-1] == strain[0]:
            return float(np.mean(series)), float(strain[0])
        mean = _cumulative(strain, series, np.array([strain[-1]]))[0] / (strain[-1] - strain[0])
        return float(mean), float(0.5 * (strain[0] + strain[-1]))
    starts = np.concatenate([strain[strain + window <= strain[-1]],
                             strain[strain - window >= strain[0]] - window])
    starts = np.unique(starts)
    means = (_cumulative(strain, series, starts + window)
             - _cumulative(strain, series, starts)) / window
    best = int(np.argmax(means))
    return float(means[best]), float(starts[best] + 0.5 * window)


def peak(axial_strain, deviatoric_stress, window: float = 0.0) -> tuple[float, float]:
    """The peak deviatoric stress: the largest moving mean over ``window`` of axial strain.

    Parameters
    ----------
    axial_strain, deviatoric_stress : array_like, shape (n_record,)
        Records of the shear phase (1, Pa).
    window : float
        Axial-strain window of the moving mean (``analysis.peak_window``), >= 0; 0 takes the
        largest single record. See :func:`windowed_mean_max`.

    Returns
    -------
    (q_peak, axial_strain_at_peak) : tuple of float
        Pa and 1 (the middle of the window of the peak; with ``window = 0`` the strain where
        the largest record is first reached).
    """
    strain, q = _strain_and(axial_strain, deviatoric_stress, "deviatoric_stress")
    return windowed_mean_max(strain, q, window)


def residual_mean(axial_strain, values, window: float) -> float:
    """Mean of ``values`` over the last ``window`` of axial strain (the residual state).

    The mean is the trapezoidal integral in axial strain from ``axial_strain[-1] - window``
    (the series interpolated there) to the end, over the window, so unevenly spaced records
    count by the strain they span. A series shorter than the window is averaged whole.
    """
    if not window > 0:
        raise ValueError(f"window must be > 0, got {window}")
    strain, series = _strain_and(axial_strain, values, "values")
    start = max(strain[0], strain[-1] - window)
    if strain[-1] == start:
        return float(np.mean(series[strain == start]))
    inside = strain > start
    x = np.concatenate([[start], strain[inside]])
    y = np.concatenate([[np.interp(start, strain, series)], series[inside]])
    return float(np.trapezoid(y, x) / (x[-1] - x[0]))


def residual_dilatancy_angle(axial_strain, volumetric_strain, window: float) -> float:
    """Dilatancy angle (degree) over the last ``window`` of axial strain (the residual window).

    The least-squares slope of the volumetric against the axial strain of the records in
    ``[axial_strain[-1] - window, axial_strain[-1]]``, through :func:`dilatancy_angle`; 0 for a
    sample deforming at constant volume. NaN when the window holds fewer than three records
    at two or more strains (no slope to tell).
    """
    window = _check_window(window, "window")
    strain, volumetric = _strain_and(axial_strain, volumetric_strain, "volumetric_strain")
    inside = strain >= strain[-1] - window
    if np.count_nonzero(inside) < 3 or strain[inside][0] == strain[-1]:
        return math.nan
    slope = np.polyfit(strain[inside], volumetric[inside], 1)[0]
    return dilatancy_angle(float(slope))


def dilatancy_angle(slope: float) -> float:
    """Dilatancy angle (degree) of a volumetric-strain slope ``d(eps_v)/d(eps_a)``.

    DESIGN §2, plane strain with compression positive:
    ``sin(psi) = -d(eps_v) / (2 d(eps_a) - d(eps_v))``; psi > 0 for a dilating sample. The
    denominator is the shear strain increment ``d(eps_1) - d(eps_3)``; where it is not
    positive (a slope >= 2: the sample contracts laterally as fast as axially, as in a
    collapse) the deformation is no shearing and the angle is NaN.
    """
    if not slope < 2.0:
        return math.nan
    return math.degrees(math.asin(max(-1.0, -slope / (2.0 - slope))))


def max_dilatancy_angle(axial_strain, volumetric_strain, window: float) -> float:
    """Largest dilatancy angle (degree) of the eps_v-eps_a curve over windows of axial strain.

    The slope ``d(eps_v)/d(eps_a)`` is the least-squares line through the records of every
    window ``[eps_a_i, eps_a_i + window]`` that holds at least three records; the angle of each
    slope follows :func:`dilatancy_angle`. NaN when no window holds three records.
    """
    if not window > 0:
        raise ValueError(f"window must be > 0, got {window}")
    strain, volumetric = _strain_and(axial_strain, volumetric_strain, "volumetric_strain")
    best = math.nan
    ends = np.searchsorted(strain, strain + window, side="right")
    for start, end in enumerate(ends):
        if end - start < 3 or strain[end - 1] == strain[start]:
            continue
        slope = np.polyfit(strain[start:end], volumetric[start:end], 1)[0]
        angle = dilatancy_angle(float(slope))
        if math.isfinite(angle) and not angle <= best:
            best = angle
    return best


def secant_modulus_50(axial_strain, deviatoric_stress, peak_window: float = 0.0) -> float:
    """Secant modulus E50 (Pa): half the peak deviatoric stress over the axial strain there.

    The peak is :func:`peak` with ``window = peak_window`` (0: the largest single record).

    The strain at ``q_peak / 2`` is interpolated linearly between the records around its first
    crossing before the peak; the deviatoric stress at the start of shear is taken as its
    origin, so ``E50 = (q_peak/2 - q_0) / eps_50`` with ``q_0`` the first record's q
    (about 0 after isotropic consolidation). NaN if q never rises above its start.
    """
    strain, q = _strain_and(axial_strain, deviatoric_stress, "deviatoric_stress")
    q_peak, _ = peak(strain, q, peak_window)
    target = 0.5 * q_peak
    if not q_peak > q[0] or not target > q[0]:
        return math.nan
    above = int(np.argmax(q >= target))
    if above == 0:
        return math.nan
    q_a, q_b = q[above - 1], q[above]
    e_a, e_b = strain[above - 1], strain[above]
    strain_50 = e_a + (target - q_a) * (e_b - e_a) / (q_b - q_a)
    return float((target - q[0]) / (strain_50 - strain[0]))


# name -> (units, long_name) of every metric run_metrics returns.
METRIC_UNITS = {
    "peak_deviatoric_stress": ("Pa", "peak deviatoric stress (largest moving mean over "
                                     "analysis.peak_window of axial strain)"),
    "axial_strain_at_peak": ("1", "axial strain at the peak deviatoric stress (middle of its "
                                  "window)"),
    "peak_friction_angle": ("degree", "peak mobilised friction angle (largest moving mean over "
                                      "analysis.peak_window of axial strain)"),
    "residual_friction_angle": ("degree", "residual mobilised friction angle (mean over "
                                          "analysis.residual_window at the end; NaN where "
                                          "residual_reached is 0)"),
    "residual_dilatancy_angle": ("degree", "dilatancy angle over analysis.residual_window at "
                                           "the end"),
    "residual_reached": ("1", "1 where the residual state is reached (residual_dilatancy_angle "
                              "within analysis.residual_dilatancy_tolerance), else 0"),
    "max_dilatancy_angle": ("degree", "largest dilatancy angle over analysis.dilatancy_window"),
    "secant_modulus_50": ("Pa", "secant modulus E50 at half the peak deviatoric stress"),
    "final_void_ratio": ("1", "void ratio at the end of the test"),
}

# Columns of a summary table that identify a run (analysis.combine); the rest are per-run values.
REPLICATE_KEYS = ("assembly", "confining_pressure", "replicate")


def run_metrics(records, residual_window: float, dilatancy_window: float, *,
                peak_window: float, residual_dilatancy_tolerance: float) -> dict:
    """Summary metrics of one biaxial run from its shear-phase time series.

    Parameters
    ----------
    records : mapping of str to array, shape (n_record,)
        ``axial_strain``, ``deviatoric_stress``, ``mobilized_friction_angle`` (degree),
        ``volumetric_strain`` and ``void_ratio`` as in a run file.
    residual_window, dilatancy_window, peak_window : float
        Axial-strain windows (``analysis`` section of the configuration); ``peak_window`` of
        the moving means whose largest values are the peak deviatoric stress and friction
        angle (:func:`peak`, >= 0).
    residual_dilatancy_tolerance : float
        Largest absolute dilatancy angle (degree, > 0) over the residual window at which the
        residual state counts as reached; the residual friction angle is NaN elsewhere.

    Returns
    -------
    dict of str to float
        Every key of :data:`METRIC_UNITS` (``residual_reached`` an int, 0 or 1).
    """
    peak_window = _check_window(peak_window, "peak_window", allow_zero=True)
    if not (isinstance(residual_dilatancy_tolerance, (int, float))
            and 0 < residual_dilatancy_tolerance <= 90):
        raise ValueError(f"residual_dilatancy_tolerance must be an angle in (0, 90] degree, got "
                         f"{residual_dilatancy_tolerance!r}")
    strain = records["axial_strain"]
    q_peak, strain_at_peak = peak(strain, records["deviatoric_stress"], peak_window)
    friction = _series(records["mobilized_friction_angle"], "mobilized_friction_angle")
    friction_peak, _ = windowed_mean_max(strain, friction, peak_window)
    residual_psi = residual_dilatancy_angle(strain, records["volumetric_strain"],
                                            residual_window)
    reached = bool(abs(residual_psi) <= residual_dilatancy_tolerance)  # (NaN: not reached)
    return dict(
        peak_deviatoric_stress=q_peak,
        axial_strain_at_peak=strain_at_peak,
        peak_friction_angle=friction_peak,
        residual_friction_angle=(residual_mean(strain, friction, residual_window) if reached
                                 else math.nan),
        residual_dilatancy_angle=residual_psi,
        residual_reached=int(reached),
        max_dilatancy_angle=max_dilatancy_angle(strain, records["volumetric_strain"],
                                                dilatancy_window),
        secant_modulus_50=secant_modulus_50(strain, records["deviatoric_stress"], peak_window),
        final_void_ratio=float(_series(records["void_ratio"], "void_ratio")[-1]),
    )


def replicate_statistics(table: pd.DataFrame, variables=None) -> pd.DataFrame:
    """Mean and spread over the replicates of every summary variable, per assembly and pressure.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run with columns ``assembly``, ``confining_pressure`` (Pa), ``replicate``
        and the summary variables (``results/summary.csv``, :func:`analysis.combine.combine_runs`).
    variables : sequence of str, optional
        Columns to summarise; default every numeric column that is not a key.

    Returns
    -------
    pandas.DataFrame
        One row per (assembly, confining_pressure), sorted, with ``n_replicates`` and for each
        variable ``<name>_mean`` and ``<name>_std`` (sample standard deviation, ddof = 1: NaN for
        a single replicate). NaN values (a metric a run could not define) are left out of both.
    """
    missing = [key for key in REPLICATE_KEYS if key not in table.columns]
    if missing:
        raise ValueError(f"table: no column(s) {missing} (expected one row per run)")
    if variables is None:
        variables = [name for name in table.columns if name not in REPLICATE_KEYS
                     and pd.api.types.is_numeric_dtype(table[name])]
    else:
        variables = list(variables)
        unknown = [name for name in variables if name not in table.columns]
        if unknown:
            raise ValueError(f"table: no column(s) {unknown}")
    groups = table.groupby(["assembly", "confining_pressure"], sort=True)
    out = groups["replicate"].count().rename("n_replicates").to_frame()
    for name in variables:
        values = groups[name]
        out[f"{name}_mean"] = values.mean()
        out[f"{name}_std"] = values.std(ddof=1)
    return out.reset_index()
