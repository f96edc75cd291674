"""Figures of the biaxial results (issue 7): strength, breakage, cracks, gradings, energy.

Every figure is drawn from the datasets passed in, never from files found on disk: the combined
dataset (:mod:`analysis.combine`, dimensions ``assembly``, ``confining_pressure``,
``replicate``, ``axial_strain``) and the opened per-run files (:mod:`fdem_core.run_file`).
Axis labels come from the variables' ``long_name`` and ``units``
(:func:`analysis.plotting.axis_label`); derived quantities get a long name and units here.

:func:`write_result_figures` writes every stem of :data:`RESULT_FIGURE_STEMS`, in that order,
whatever the data: a figure whose runs are absent (say, no breakable run) is still written,
with a note in the panel and the caption, so a workflow can declare the outputs in advance.

Colours: breakable red, unbreakable blue in every figure; failure modes tension orange,
shear purple, total black.
"""

from __future__ import annotations

import contextlib
import textwrap
import warnings
from collections.abc import Mapping

import numpy as np
import xarray as xr
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter

from fdem_core.assembly_io import element_areas

from .breakage import (EINAV_FRACTAL_EXPONENT, broken_cie_fractions, equivalent_diameter,
                       fragment_sizes, sample_area, ultimate_passing, work_per_unit_area)
from .combine import ASSEMBLIES, run_key
from .plotting import FigureFile, axis_label, new_figure, save_figure

__all__ = ["ASSEMBLY_COLOURS", "ENERGY_STACK", "MODE_COLOURS", "RESULT_FIGURE_STEMS",
           "crack_segments", "failed_cie", "plot_breakage_strain", "plot_breakage_work",
           "plot_crack_maps", "plot_energy_budget", "plot_final_breakage",
           "plot_friction_angles", "plot_size_distributions", "plot_stress_strain",
           "shear_work_density", "write_result_figures"]

ASSEMBLY_COLOURS = {"breakable": "#d62728", "unbreakable": "#1f77b4"}
MODE_COLOURS = {"tensile": "#ff7f0e", "shear": "#9467bd", "total": "black"}
MODE_STYLES = {"tensile": "--", "shear": ":", "total": "-"}
# Stored terms first (they return), then the dissipated ones and the kinetic energy: the
# stack's top plus the balance error is the initial energy plus the external work.
ENERGY_STACK = ("strain_energy", "cohesive_energy", "contact_energy", "fracture_energy",
                "friction_energy", "damping_energy", "kinetic_energy")
# A failed CIE has both integration points at D = 1, so its (mean) damage is 1 up to round-off.
FAILED_DAMAGE = 1.0 - 1e-9
# Sequential and pale at low damage, so the red failed CIEs stand out against the damaged ones.
CIE_DAMAGE_COLORMAP = "Blues"
LABEL_WIDTH = 42  # characters per axis-label line
# Above this many elements the faint mesh is rasterised inside the SVG (file size).
RASTERISE_ABOVE = 20000

RESULT_FIGURE_STEMS = ("stress_strain", "friction_angles", "breakage_axial_strain",
                       "final_breakage", "breakage_work", "crack_maps", "size_distributions",
                       "energy_budget")

_NO_DATA = dict(ha="center", va="center", fontsize=9, color="0.4")


# ----------------------------------------------------------------------------- helpers
def _label(variable: xr.DataArray, symbol: str | None = None) -> str:
    """:func:`axis_label`, wrapped: the run files' long names fill more than one panel."""
    return textwrap.fill(axis_label(variable, symbol), LABEL_WIDTH)


def _derived(values, long_name: str, units: str) -> xr.DataArray:
    """A derived quantity as a DataArray with CF attributes, so axis_label can name it."""
    return xr.DataArray(np.asarray(values, dtype=float),
                        attrs={"long_name": long_name, "units": units})


def _kpa(pressure_pa) -> str:
    return f"{float(pressure_pa) / 1e3:g} kPa"


def _pressure_kpa(combined: xr.Dataset) -> xr.DataArray:
    """The confining pressures in kPa, labelled from the coordinate's long name."""
    coord = combined["confining_pressure"]
    return _derived(coord.values / 1e3, coord.attrs.get("long_name", "confining pressure"),
                    "kPa")


def _index_runs(runs: Mapping[str, xr.Dataset]) -> dict[tuple[str, float, int], tuple]:
    """(assembly, pressure Pa, replicate) -> (run id, dataset), sorted by key."""
    indexed = {}
    for run_id, ds in runs.items():
        key = run_key(ds, run_id)
        if key in indexed:
            raise ValueError(f"runs {indexed[key][0]!r} and {run_id!r} are both assembly "
                             f"{key[0]}, sigma_3 {_kpa(key[1])}, replicate {key[2]}")
        indexed[key] = (run_id, ds)
    return dict(sorted(indexed.items(), key=lambda item: (ASSEMBLIES.index(item[0][0]),
                                                          item[0][1], item[0][2])))


def _breakable(indexed) -> dict:
    return {key: value for key, value in indexed.items() if key[0] == "breakable"}


def _pressures(indexed) -> list[float]:
    return sorted({key[1] for key in indexed})


def _last_snapshot(ds: xr.Dataset):
    if "snapshot_step" not in ds or ds.sizes.get("snapshot", 0) == 0:
        return None
    return int(np.argmax(ds["snapshot_step"].values))


def _run_list(ids) -> str:
    ids = list(ids)
    return ", ".join(ids) if ids else "none"


def _no_data(ax, text: str):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, **_NO_DATA)
    ax.set_xticks([])
    ax.set_yticks([])


def _replicate_band(ax, x, da: xr.DataArray, colour: str, label: str):
    """Replicate mean as a line; the min-max band across replicates when there are several."""
    with _quiet():
        mean = da.mean("replicate").values
        ax.plot(x, mean, color=colour, label=label)
        if da.sizes.get("replicate", 1) > 1:
            ax.fill_between(x, da.min("replicate").values, da.max("replicate").values,
                            color=colour, alpha=0.2, linewidth=0)


@contextlib.contextmanager
def _quiet():
    """Silence numpy's all-NaN warnings (a missing run is NaN on purpose)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


# ----------------------------------------------------------------------------- 1. q, eps_v
def plot_stress_strain(combined: xr.Dataset | None):
    """q and eps_v against eps_a, breakable against unbreakable, one column per sigma_3.

    Returns
    -------
    (matplotlib.figure.Figure, str)
        The figure (row 0 q, row 1 eps_v; one line per assembly in every panel: the replicate
        mean, with the min-max band when there are several replicates) and its caption.
    """
    if combined is None:
        figure, ax = new_figure()
        _no_data(ax, "no combined dataset")
        return figure, "Stress-strain curves: no combined dataset was given."
    pressures = combined["confining_pressure"].values
    n = len(pressures)
    figure, axes = new_figure(figsize=(3.6 * n, 6.0), nrows=2, ncols=n, sharex=True,
                              squeeze=False)
    strain = combined["axial_strain"]
    for column, pressure in enumerate(pressures):
        for row, name in enumerate(("deviatoric_stress", "volumetric_strain")):
            ax = axes[row, column]
            for kind in ASSEMBLIES:
                if kind not in combined["assembly"].values:
                    continue
                da = combined[name].sel(assembly=kind, confining_pressure=pressure)
                _replicate_band(ax, strain.values, da, ASSEMBLY_COLOURS[kind], kind)
            ax.set_ylabel(_label(combined[name]))
            if row == 0:
                ax.set_title(f"sigma_3 = {_kpa(pressure)}")
            else:
                ax.set_xlabel(_label(strain))
        axes[0, 0].legend(fontsize=8)
    n_rep = combined.sizes.get("replicate", 1)
    caption = (f"Deviatoric stress q (top) and volumetric strain eps_v (bottom, compression "
               f"positive) against axial strain, breakable (red) and unbreakable (blue) "
               f"assemblies, one column per confining pressure "
               f"({', '.join(_kpa(p) for p in pressures)}); "
               + (f"mean of {n_rep} replicates with the min-max band."
                  if n_rep > 1 else "one replicate."))
    return figure, caption


# ----------------------------------------------------------------------------- 2. friction
def plot_friction_angles(combined: xr.Dataset | None):
    """Peak and residual mobilised friction angle against sigma_3, both assemblies.

    Returns
    -------
    (Figure, str)
        One axes, four series (peak solid with circles, residual dashed with squares, per
        assembly): replicate means, error bars from the replicates' minimum to maximum.
    """
    figure, ax = new_figure()
    if combined is None:
        _no_data(ax, "no combined dataset")
        return figure, "Friction angles: no combined dataset was given."
    x = _pressure_kpa(combined)
    for kind in ASSEMBLIES:
        if kind not in combined["assembly"].values:
            continue
        for name, style, marker in (("peak_friction_angle", "-", "o"),
                                    ("residual_friction_angle", "--", "s")):
            da = combined[name].sel(assembly=kind)
            with _quiet():
                mean = da.mean("replicate").values
                spread = np.vstack([mean - da.min("replicate").values,
                                    da.max("replicate").values - mean])
            ax.errorbar(x.values, mean, yerr=spread, color=ASSEMBLY_COLOURS[kind],
                        linestyle=style, marker=marker, capsize=3,
                        label=f"{kind}, {name.split('_')[0]}")
    ax.set_xlabel(_label(x))
    ax.set_ylabel(_label(combined["peak_friction_angle"], "mobilised friction angle"))
    ax.legend(fontsize=8)
    caption = ("Peak (solid, circles; largest moving mean over analysis.peak_window of axial "
               "strain) and residual (dashed, squares; mean over analysis.residual_window at "
               "the end of the test, left out of the means where the run had not reached a "
               "steady volume there: residual_reached 0) mobilised friction angle "
               "against confining pressure, breakable (red) and unbreakable (blue) "
               "assemblies; replicate means, bars from the smallest to the largest replicate.")
    return figure, caption


# ----------------------------------------------------------------------------- 3. breakage
def _mode_fractions(ds: xr.Dataset) -> dict[str, np.ndarray]:
    return broken_cie_fractions(ds["broken_cie_tensile"].values, ds["broken_cie_shear"].values,
                                ds.sizes["cie"], ds["broken_cie"].values)


def _has_cies(ds: xr.Dataset) -> bool:
    return ds.sizes.get("cie", 0) > 0 and "broken_cie_tensile" in ds


def plot_breakage_strain(runs: Mapping[str, xr.Dataset]):
    """Failed-CIE fraction against axial strain by initiation mode, one panel per sigma_3.

    Returns
    -------
    (Figure, str)
        Three lines (tensile dashed, shear dotted, total solid) per breakable run with CIEs.
    """
    indexed = {key: value for key, value in _breakable(_index_runs(runs)).items()
               if _has_cies(value[1])}
    pressures = _pressures(indexed)
    n = max(1, len(pressures))
    figure, axes = new_figure(figsize=(3.6 * n, 3.6), ncols=n, sharey=True, squeeze=False)
    axes = axes[0]
    if not indexed:
        _no_data(axes[0], "no breakable run")
        return figure, "Breakage against axial strain: no breakable run with CIEs was given."
    fraction = _derived([], "failed CIEs over all CIEs", "1")
    for column, pressure in enumerate(pressures):
        ax = axes[column]
        for (_, p, replicate), (_, ds) in indexed.items():
            if p != pressure:
                continue
            fractions = _mode_fractions(ds)
            for mode in ("tensile", "shear", "total"):
                ax.plot(ds["axial_strain"].values, fractions[mode], color=MODE_COLOURS[mode],
                        linestyle=MODE_STYLES[mode],
                        label=f"{mode}" + (f", replicate {replicate}" if replicate else ""))
            ax.set_xlabel(_label(ds["axial_strain"]))
        ax.set_title(f"sigma_3 = {_kpa(pressure)}")
    axes[0].set_ylabel(_label(fraction))
    axes[0].legend(fontsize=8)
    caption = ("Failed cohesive interface elements over all CIEs against axial strain, by the "
               "mode that initiated their failure (tension dashed, shear dotted, total solid; "
               "records broken_cie_tensile, broken_cie_shear, broken_cie), breakable runs "
               f"{_run_list(v[0] for v in indexed.values())}.")
    return figure, caption


_FINAL_MODES = {"tensile": "final_tensile_broken_cie_fraction",
                "shear": "final_shear_broken_cie_fraction",
                "total": "final_broken_cie_fraction"}
_INDICES = {"relative_breakage": ("Hardin Br", "o"), "marsal_breakage": ("Marsal Bg", "s"),
            "einav_breakage": ("Einav Br*", "^")}


def _readable(combined, name) -> bool:
    return (name in combined and "breakable" in combined["assembly"].values
            and bool(np.isfinite(combined[name].sel(assembly="breakable")).any()))


def plot_final_breakage(combined: xr.Dataset | None):
    """Final breakage against sigma_3, breakable assembly: failed-CIE fraction by mode (left)
    and the grading indices Br, Bg, Br* (right) where the combined dataset has them.

    Returns
    -------
    (Figure, str)
        Replicate means with min-max bars.
    """
    figure, axes = new_figure(figsize=(8.0, 3.6), ncols=2)
    if combined is None or "breakable" not in combined["assembly"].values:
        _no_data(axes[0], "no breakable run")
        _no_data(axes[1], "no breakable run")
        return figure, "Final breakage: no breakable run in the combined dataset."
    x = _pressure_kpa(combined)
    drawn = []
    for ax, series in ((axes[0], {mode: (name, mode, MODE_COLOURS[mode], "o")
                                  for mode, name in _FINAL_MODES.items()}),
                       (axes[1], {name: (name, label, None, marker)
                                  for name, (label, marker) in _INDICES.items()})):
        for name, label, colour, marker in series.values():
            if not _readable(combined, name):
                continue
            da = combined[name].sel(assembly="breakable")
            with _quiet():
                mean = da.mean("replicate").values
                spread = np.vstack([mean - da.min("replicate").values,
                                    da.max("replicate").values - mean])
            ax.errorbar(x.values, mean, yerr=spread, color=colour, marker=marker, capsize=3,
                        label=label)
            drawn.append(label)
        ax.set_xlabel(_label(x))
        if ax.lines:
            ax.legend(fontsize=8)
        else:
            _no_data(ax, "not in the combined dataset")
    axes[0].set_ylabel(_label(_derived([], "failed CIEs over all CIEs at the end", "1")))
    axes[1].set_ylabel(_label(_derived([], "breakage index", "1")))
    caption = ("Breakage at the end of the test against confining pressure, breakable "
               "assembly (replicate means, min-max bars): failed-CIE fraction by initiation "
               "mode (left) and the grading indices (right; Hardin's Br, Marsal's Bg, Einav's "
               f"Br* with a fractal ultimate grading of exponent {EINAV_FRACTAL_EXPONENT}). "
               f"Drawn: {', '.join(drawn) if drawn else 'nothing readable'}.")
    return figure, caption


# ----------------------------------------------------------------------------- 4. work
def _solid_area_at_start(ds: xr.Dataset) -> float:
    """Element area (m²) at the start of shear: the snapshot at axial strain 0 if there is
    one, else the reference mesh (differs by the elastic strain, ~ sigma / E)."""
    positions = ds["node_reference_position"].values
    if "snapshot_axial_strain" in ds.coords and ds.sizes.get("snapshot", 0):
        first = int(np.argmin(ds["snapshot_axial_strain"].values))
        if ds["snapshot_axial_strain"].values[first] == 0.0:
            positions = ds["node_position"].values[first]
    return float(element_areas(positions, ds["element_nodes"].values).sum())


def shear_work_density(ds: xr.Dataset) -> np.ndarray:
    """External work done since the start of shear per unit sample area (J/m³), per record.

    The area is the sample's at the start of shear, ``A_solid (1 + e0)``
    (:func:`analysis.breakage.sample_area`). The work of consolidation (the first record's
    external work, in the tiny run more than half of the total and mostly taken by the
    damping of the compaction) is subtracted: it would shift every curve by an amount
    unrelated to the shearing that breaks the grains.
    """
    area = sample_area(_solid_area_at_start(ds), float(ds["void_ratio"].values[0]))
    work = ds["external_work"].values.astype(float)
    return work_per_unit_area(work - work[0], area)


def plot_breakage_work(runs: Mapping[str, xr.Dataset]):
    """Failed-CIE fraction against the input work per unit area, one line per breakable run.

    Returns
    -------
    (Figure, str)
        One line per breakable run with CIEs, coloured by sigma_3.
    """
    figure, ax = new_figure()
    indexed = {key: value for key, value in _breakable(_index_runs(runs)).items()
               if _has_cies(value[1])}
    if not indexed:
        _no_data(ax, "no breakable run")
        return figure, "Breakage against input work: no breakable run with CIEs was given."
    pressures = _pressures(indexed)
    colours = {p: f"C{i % 10}" for i, p in enumerate(pressures)}
    for (_, pressure, replicate), (_, ds) in indexed.items():
        label = f"sigma_3 = {_kpa(pressure)}" + (f", replicate {replicate}" if replicate else "")
        ax.plot(shear_work_density(ds), _mode_fractions(ds)["total"], color=colours[pressure],
                label=label)
    ax.set_xlabel(_label(_derived([], "external work since the start of shear per unit "
                                          "sample area", "J m-3")))
    ax.set_ylabel(_label(_derived([], "failed CIEs over all CIEs", "1")))
    ax.legend(fontsize=8)
    caption = ("Failed-CIE fraction against the external work done since the start of shear "
               "per unit sample area (J/m per m² of the sample at the start of shear, "
               "A_solid (1 + e0); consolidation work left out), breakable runs "
               f"{_run_list(v[0] for v in indexed.values())}.")
    return figure, caption


# ----------------------------------------------------------------------------- 5. cracks
def failed_cie(damage) -> np.ndarray:
    """Whether each CIE has failed, from its snapshot damage (mean of its two points)."""
    return np.asarray(damage, dtype=float) >= FAILED_DAMAGE


def crack_segments(ds: xr.Dataset, snapshot: int) -> tuple[np.ndarray, np.ndarray]:
    """Face-a segment of every CIE at a snapshot and the CIE damage there.

    Returns
    -------
    segments : ndarray, shape (n_cie, 2, 2)
        m; nodes a0 and a1 of ``cie_nodes`` at ``node_position[snapshot]``.
    damage : ndarray, shape (n_cie,)
        ``cie_damage[snapshot]`` (1).
    """
    position = ds["node_position"].values[snapshot]
    nodes = ds["cie_nodes"].values
    return position[nodes[:, :2]], ds["cie_damage"].values[snapshot].astype(float)


def _failed_colours(ds: xr.Dataset, snapshot: int, failed: np.ndarray):
    """Colour of each failed CIE: by initiation mode where the run file stores the mode per
    CIE (``cie_failure_mode``, 1 tension / 2 shear), else the breakable red.

    Returns
    -------
    (colours, by_mode) : (list, bool)
    """
    if "cie_failure_mode" not in ds:
        return [ASSEMBLY_COLOURS["breakable"]] * int(failed.sum()), False
    mode = np.asarray(ds["cie_failure_mode"].values[snapshot])[failed]
    by_code = {1: MODE_COLOURS["tensile"], 2: MODE_COLOURS["shear"]}
    return [by_code.get(int(m), ASSEMBLY_COLOURS["breakable"]) for m in mode], True


def _draw_crack_map(ax, ds: xr.Dataset):
    """Faint deformed mesh of the last snapshot, damaged CIEs by damage, failed CIEs coloured
    (by mode where stored). Returns (damage collection or None, failed count, by mode)."""
    last = _last_snapshot(ds)
    if last is None or "cie_damage" not in ds:
        _no_data(ax, "no snapshot with CIE damage")
        return None, 0, False
    position = ds["node_position"].values[last]
    quads = position[ds["element_nodes"].values]
    mesh = PolyCollection(quads, facecolors="0.93", edgecolors="0.75", linewidths=0.2,
                          rasterized=len(quads) > RASTERISE_ABOVE)
    mesh.set_gid("mesh")
    ax.add_collection(mesh)
    segments, damage = crack_segments(ds, last)
    failed = failed_cie(damage)
    partial = (damage > 0) & ~failed
    damaged = LineCollection(segments[partial], cmap=CIE_DAMAGE_COLORMAP, linewidths=0.8)
    damaged.set_array(damage[partial])
    damaged.set_clim(0.0, 1.0)
    damaged.set_gid("damaged_cie")
    ax.add_collection(damaged)
    colours, by_mode = _failed_colours(ds, last, failed)
    cracks = LineCollection(segments[failed], colors=colours, linewidths=1.6)
    cracks.set_gid("failed_cie")
    ax.add_collection(cracks)
    ax.set_aspect("equal")
    ax.autoscale_view()
    units = ds["node_position"].attrs.get("units", "m")
    ax.set_xlabel(f"x ({units})")
    ax.set_ylabel(f"y ({units})")
    return damaged, int(failed.sum()), by_mode


def plot_crack_maps(runs: Mapping[str, xr.Dataset]):
    """Crack map at the end of every breakable run: one panel per (replicate, sigma_3).

    Failed CIEs (damage 1) are coloured by the mode that initiated them (run files store
    ``cie_failure_mode`` per snapshot: tension orange, shear purple, with a legend); run files
    written before that variable existed get them in red. Partly damaged CIEs are coloured by
    damage.

    Returns
    -------
    (Figure, str)
        Collections per panel with gids ``mesh``, ``damaged_cie`` and ``failed_cie`` (one
        segment per failed CIE).
    """
    indexed = _breakable(_index_runs(runs))
    pressures = _pressures(indexed)
    replicates = sorted({key[2] for key in indexed})
    n_col, n_row = max(1, len(pressures)), max(1, len(replicates))
    figure, axes = new_figure(figsize=(3.8 * n_col + 0.8, 3.6 * n_row), nrows=n_row,
                              ncols=n_col, squeeze=False)
    if not indexed:
        _no_data(axes[0, 0], "no breakable run")
        return figure, "Crack maps: no breakable run was given."
    mappable, modes = None, []
    for (_, pressure, replicate), (_, ds) in indexed.items():
        ax = axes[replicates.index(replicate), pressures.index(pressure)]
        drawn, n_failed, by_mode = _draw_crack_map(ax, ds)
        mappable = drawn if drawn is not None else mappable
        modes.append(by_mode)
        ax.set_title(f"sigma_3 = {_kpa(pressure)}, replicate {replicate}: "
                     f"{n_failed} failed", fontsize=9)
    for ax in axes.flat:
        if not ax.has_data() and not ax.texts:
            ax.set_axis_off()
    if mappable is not None:
        figure.colorbar(mappable, ax=axes, shrink=0.8,
                        label=_label(ds["cie_damage"], "CIE damage"))
    if all(modes):
        handles = [Line2D([], [], color=MODE_COLOURS[mode], linewidth=1.6, label=label)
                   for mode, label in (("tensile", "failed in tension"),
                                       ("shear", "failed in shear"))]
        axes.flat[0].legend(handles=handles, fontsize=7, loc="upper left")
        failed_text = ("failed cohesive interface elements (damage 1) coloured by the mode "
                       "that initiated their failure (tension orange, shear purple)")
    else:
        failed_text = ("failed cohesive interface elements (damage 1) in red (the run files "
                       "do not store each CIE's failure mode, so the cracks are not split by "
                       "mode here; the counts by mode are in the breakage figures)")
    caption = ("Crack maps at the last snapshot of each breakable run "
               f"({_run_list(v[0] for v in indexed.values())}): deformed mesh in grey, "
               f"{failed_text}; partly damaged CIEs coloured by damage (blue scale).")
    return figure, caption


# ----------------------------------------------------------------------------- 6. gradings
def _gradings(ds: xr.Dataset):
    """(diameter, area) of the particles before and of the fragments at the last snapshot."""
    area = element_areas(ds["node_reference_position"].values, ds["element_nodes"].values)
    particle_area = np.bincount(ds["element_particle"].values, weights=area)
    before = (equivalent_diameter(particle_area), particle_area)
    last = _last_snapshot(ds)
    after = None if last is None else fragment_sizes(area, ds["fragment_id"].values[last])
    return before, after, float(equivalent_diameter(area.mean()))


def _passing_steps(diameter, area):
    order = np.argsort(diameter)
    percent = 100.0 * np.cumsum(area[order]) / area.sum()
    return np.concatenate([[diameter[order][0]], diameter[order]]), np.concatenate([[0.0],
                                                                                    percent])


def plot_size_distributions(runs: Mapping[str, xr.Dataset]):
    """Percent passing (by area) against equivalent diameter, before and after, per sigma_3.

    Returns
    -------
    (Figure, str)
        Per breakable run two step curves (before dashed, after solid), and Einav's fractal
        ultimate grading dotted grey in every panel.
    """
    indexed = _breakable(_index_runs(runs))
    pressures = _pressures(indexed)
    n = max(1, len(pressures))
    figure, axes = new_figure(figsize=(3.8 * n, 3.6), ncols=n, sharey=True, squeeze=False)
    axes = axes[0]
    if not indexed:
        _no_data(axes[0], "no breakable run")
        return figure, "Particle size distributions: no breakable run was given."
    size = _derived([], "equivalent diameter sqrt(4 A / pi)", "mm")
    to_mm = 1e3
    for (_, pressure, replicate), (_, ds) in indexed.items():
        ax = axes[pressures.index(pressure)]
        before, after, finest = _gradings(ds)
        suffix = f", replicate {replicate}" if replicate else ""
        d_before, passing_before = _passing_steps(*before)
        ax.step(to_mm * d_before, passing_before, where="post", color="0.3", linestyle="--",
                label="before" + suffix)
        if after is not None:
            d_after, passing_after = _passing_steps(*after)
            ax.step(to_mm * d_after, passing_after, where="post",
                    color=ASSEMBLY_COLOURS["breakable"], label="after" + suffix)
        if replicate == min(k[2] for k in indexed if k[1] == pressure):
            largest = float(before[0].max())
            d = np.geomspace(finest, largest, 50)
            ax.plot(to_mm * d, 100.0 * ultimate_passing(d, largest), color="0.6",
                    linestyle=":", label=f"fractal, a = {EINAV_FRACTAL_EXPONENT}")
        ax.set_xscale("log")
        # Plain numbers: within a decade the default labels of minor ticks overlap.
        ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        ax.set_title(f"sigma_3 = {_kpa(pressure)}")
        ax.set_xlabel(_label(size))
    axes[0].set_ylabel(_label(_derived([], "percent passing by area", "%")))
    axes[0].legend(fontsize=8)
    caption = ("Particle size distributions of the breakable runs "
               f"({_run_list(v[0] for v in indexed.values())}): percent of the solid area in "
               "particles (before, dashed) and fragments at the last snapshot (after, solid) "
               "not larger than an equivalent diameter; dotted, Einav's fractal ultimate "
               f"grading (d/d_M)^{EINAV_FRACTAL_EXPONENT} from the element size up.")
    return figure, caption


# ----------------------------------------------------------------------------- 7. energy
def plot_energy_budget(runs: Mapping[str, xr.Dataset]):
    """Energy ledger against axial strain for every run: one panel per (assembly, replicate)
    row and sigma_3 column.

    Returns
    -------
    (Figure, str)
        Per panel the terms of :data:`ENERGY_STACK` stacked, the external work as a black
        line and the energy balance error as a red line.
    """
    indexed = _index_runs(runs)
    pressures = _pressures(indexed)
    rows = sorted({(key[0], key[2]) for key in indexed},
                  key=lambda row: (ASSEMBLIES.index(row[0]), row[1]))
    n_col, n_row = max(1, len(pressures)), max(1, len(rows))
    figure, axes = new_figure(figsize=(3.8 * n_col, 3.2 * n_row), nrows=n_row, ncols=n_col,
                              sharex=True, squeeze=False)
    if not indexed:
        _no_data(axes[0, 0], "no run")
        return figure, "Energy budget: no run was given."
    for (kind, pressure, replicate), (_, ds) in indexed.items():
        ax = axes[rows.index((kind, replicate)), pressures.index(pressure)]
        strain = ds["axial_strain"].values
        terms = [name for name in ENERGY_STACK if name in ds]
        ax.stackplot(strain, *[ds[name].values for name in terms],
                     labels=[name.replace("_", " ") for name in terms], alpha=0.8)
        ax.plot(strain, ds["external_work"].values, color="black", label="external work")
        ax.plot(strain, ds["energy_balance_error"].values, color="red",
                label="energy balance error")
        ax.set_title(f"{kind}, sigma_3 = {_kpa(pressure)}, replicate {replicate}", fontsize=9)
        ax.set_ylabel(_label(ds["external_work"], "energy per unit thickness"))
        if rows.index((kind, replicate)) == n_row - 1:
            ax.set_xlabel(_label(ds["axial_strain"]))
    for ax in axes.flat:
        if not ax.has_data():
            ax.set_axis_off()
    first = next(ax for ax in axes.flat if ax.has_data())
    first.legend(fontsize=6, loc="upper left")
    caption = ("Energy budget of every run "
               f"({_run_list(v[0] for v in indexed.values())}) against axial strain: stored "
               "(strain, cohesive, contact), dissipated (fracture, friction, damping) and "
               "kinetic energy stacked, the external work (black; from the start of the run, "
               "consolidation included) and the energy balance error (red), all per metre of "
               "thickness. The stack plus the error is the external work plus the energy at "
               "the start of the run.")
    return figure, caption


# ----------------------------------------------------------------------------- writer
def write_result_figures(combined: xr.Dataset | None, runs: Mapping[str, xr.Dataset], out_dir,
                         config: Mapping, dpi: int = 200) -> list[FigureFile]:
    """Draw and write every result figure (PNG + SVG) in the order of :data:`RESULT_FIGURE_STEMS`.

    Parameters
    ----------
    combined : xarray.Dataset or None
        The combined dataset (``results/biaxial.nc``); None draws its figures with a note.
    runs : mapping of str to xarray.Dataset
        Run id (``"breakable/sigma3_kPa~500/replicate~0"``) to the opened run file.
    out_dir : path
        Folder of the figures (created if needed).
    config : mapping
        The full validated configuration (kept for the interface all figure writers share:
        every parameter the figures need is in the datasets).
    dpi : int, optional
        PNG resolution.

    Returns
    -------
    list of FigureFile
        One per stem of :data:`RESULT_FIGURE_STEMS`, in that order.
    """
    del config  # the datasets carry their configuration
    drawers = {
        "stress_strain": lambda: plot_stress_strain(combined),
        "friction_angles": lambda: plot_friction_angles(combined),
        "breakage_axial_strain": lambda: plot_breakage_strain(runs),
        "final_breakage": lambda: plot_final_breakage(combined),
        "breakage_work": lambda: plot_breakage_work(runs),
        "crack_maps": lambda: plot_crack_maps(runs),
        "size_distributions": lambda: plot_size_distributions(runs),
        "energy_budget": lambda: plot_energy_budget(runs),
    }
    written = []
    for stem in RESULT_FIGURE_STEMS:
        figure, caption = drawers[stem]()
        written.append(save_figure(figure, out_dir, stem, caption, dpi=dpi))
    return written
