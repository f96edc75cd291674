"""Combine biaxial run files into one queryable dataset (DESIGN §5): ``results/biaxial.nc``.

Every run's shear-phase time series is interpolated linearly onto one ``axial_strain`` grid
(0 to ``biaxial.final_axial_strain`` in steps of ``analysis.axial_strain_step``; NaN beyond the
end of a run that stopped early) and the runs are stacked along ``assembly`` (breakable,
unbreakable), ``confining_pressure`` (Pa) and ``replicate``. Per-run summary variables
(:data:`SUMMARY_VARIABLES`) are computed from each run's own records and last snapshot, not from
the interpolated curves. The same summary, one row per run, goes to ``results/summary.csv``.
Contact networks and other snapshot data stay in the per-run files (``run_file`` names them).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from fdem_core.assembly_io import element_areas
from fdem_core.files import write_atomically, write_text_atomically
from fdem_core.provenance import cf_global_attributes
from fdem_core.run_file import RECORD_VARIABLES

from .breakage import (einav_relative_breakage, equivalent_diameter, fragment_sizes,
                       hardin_relative_breakage, marsal_breakage)
from .metrics import METRIC_UNITS, run_metrics

__all__ = ["ASSEMBLIES", "SUMMARY_VARIABLES", "combine_runs", "run_key", "run_summary",
           "write_combined"]

ASSEMBLIES = ("breakable", "unbreakable")

# name -> (units, long_name) of the per-run summary variables.
SUMMARY_VARIABLES = {
    **METRIC_UNITS,
    "final_broken_cie_fraction": ("1", "failed CIEs over all CIEs at the end of the test"),
    "final_tensile_broken_cie_fraction": ("1", "tension-initiated failed CIEs over all CIEs at "
                                               "the end of the test"),
    "final_shear_broken_cie_fraction": ("1", "shear-initiated failed CIEs over all CIEs at the "
                                             "end of the test"),
    "relative_breakage": ("1", "Hardin's relative breakage Br (2D, area-based)"),
    "marsal_breakage": ("1", "Marsal's breakage Bg (fraction, area-based)"),
    "einav_breakage": ("1", "Einav's relative breakage Br* (2D, area-based, fractal ultimate "
                            "grading)"),
    "quasi_static": ("1", "1 where the run met the quasi-static criterion of the biaxial test "
                          "(biaxial.quasi_static_kinetic_ratio, "
                          "biaxial.quasi_static_unbalanced_ratio), 0 where not; NaN for a run "
                          "file written without the check"),
    "median_kinetic_energy_ratio": ("1", "median kinetic over stored elastic energy of the "
                                         "records past the platen's ramp"),
    "median_unbalanced_force_ratio": ("1", "median unbalanced-force ratio of the records past "
                                           "the platen's ramp"),
}

# Summary variables copied from the run file's global attributes (written by run_biaxial).
_RUN_ATTRIBUTES = ("quasi_static", "median_kinetic_energy_ratio",
                   "median_unbalanced_force_ratio")

# Records that are not interpolated onto the grid: the grid itself and the step counter.
_NOT_INTERPOLATED = ("axial_strain", "step")


def _attribute(ds: xr.Dataset, name: str, source: str):
    if name not in ds.attrs:
        raise ValueError(f"{source}: not a biaxial run file (no global attribute {name!r})")
    return ds.attrs[name]


def run_key(ds: xr.Dataset, source: str = "run file") -> tuple[str, float, int]:
    """(assembly kind, confining pressure in Pa, replicate) of a run file."""
    kind = str(_attribute(ds, "assembly_kind", source))
    if kind not in ASSEMBLIES:
        raise ValueError(f"{source}: assembly_kind {kind!r} is not one of {ASSEMBLIES}")
    pressure = float(_attribute(ds, "confining_pressure", source))
    replicate = int(_attribute(ds, "replicate", source))
    if "axial_strain" not in ds:
        raise ValueError(f"{source}: no axial_strain records")
    return kind, pressure, replicate


def _last_snapshot(ds: xr.Dataset):
    if "snapshot_step" not in ds or ds.sizes.get("snapshot", 0) == 0:
        return None
    return int(np.argmax(ds["snapshot_step"].values))


def run_summary(ds: xr.Dataset, config: Mapping) -> dict:
    """Summary variables (:data:`SUMMARY_VARIABLES`) of one run file's dataset."""
    analysis = config["analysis"]
    records = {name: ds[name].values for name in
               ("axial_strain", "deviatoric_stress", "mobilized_friction_angle",
                "volumetric_strain", "void_ratio")}
    summary = run_metrics(records, analysis["residual_window"], analysis["dilatancy_window"],
                          peak_window=analysis["peak_window"],
                          residual_dilatancy_tolerance=analysis["residual_dilatancy_tolerance"])
    for name in _RUN_ATTRIBUTES:
        # Older run files lack the quasi-static check: NaN says "not checked", not "failed".
        value = ds.attrs.get(name)
        summary[name] = float("nan") if value is None else (
            int(value) if name == "quasi_static" else float(value))
    n_cie = ds.sizes.get("cie", 0)
    summary["final_broken_cie_fraction"] = (float(ds["broken_cie"].values[-1]) / n_cie
                                            if n_cie else 0.0)
    for mode in ("tensile", "shear"):
        # Older run files may lack the per-mode counts: NaN says "not recorded", not "none".
        name = f"broken_cie_{mode}"
        summary[f"final_{mode}_broken_cie_fraction"] = (
            float("nan") if name not in ds else
            float(ds[name].values[-1]) / n_cie if n_cie else 0.0)
    area = element_areas(ds["node_reference_position"].values, ds["element_nodes"].values)
    particle = ds["element_particle"].values
    before = (equivalent_diameter(np.bincount(particle, weights=area)),
              np.bincount(particle, weights=area))
    last = _last_snapshot(ds)
    if last is None:
        summary["relative_breakage"] = summary["marsal_breakage"] = float("nan")
        summary["einav_breakage"] = float("nan")
    else:
        after = fragment_sizes(area, ds["fragment_id"].values[last])
        finest = float(equivalent_diameter(area.mean()))
        summary["relative_breakage"] = hardin_relative_breakage(before, after, finest)
        summary["marsal_breakage"] = marsal_breakage(before, after, analysis["sieves"])
        try:
            summary["einav_breakage"] = einav_relative_breakage(before, after, finest)
        except ValueError:
            # A sample graded finer than the fractal ultimate grading has no potential
            # breakage in Einav's sense: the index is undefined (NaN), like other metrics
            # a run cannot define, rather than the end of the whole combine.
            summary["einav_breakage"] = float("nan")
    return summary


def _grid(config: Mapping) -> np.ndarray:
    final = float(config["biaxial"]["final_axial_strain"])
    step = float(config["analysis"]["axial_strain_step"])
    n = int(np.floor(final / step + 1e-9))
    grid = step * np.arange(n + 1)
    return grid if np.isclose(grid[-1], final, rtol=0, atol=1e-12) else np.append(grid, final)


def _interpolated(ds: xr.Dataset, grid: np.ndarray) -> dict[str, np.ndarray]:
    """Record variables on the grid: linear in axial strain, NaN outside the run's records
    except within half a grid step past its last record (a finished run ends on a step
    count, a hair short of the final strain), where the last value holds."""
    strain = ds["axial_strain"].values
    half_step = 0.5 * float(np.min(np.diff(grid))) if grid.size > 1 else 0.0
    at_end = (grid > strain[-1]) & (grid <= strain[-1] + half_step)
    out = {}
    for name in RECORD_VARIABLES:
        if name in ds and name not in _NOT_INTERPOLATED:
            values = ds[name].values.astype(float)
            out[name] = np.interp(grid, strain, values, left=np.nan, right=np.nan)
            out[name][at_end] = values[-1]
    return out


def combine_runs(paths: Sequence[str | os.PathLike], config: Mapping,
                 command: Sequence[str] | str | None = None) -> tuple[xr.Dataset, pd.DataFrame]:
    """The combined dataset and the summary table of the given run files.

    Parameters
    ----------
    paths : sequence of path
        Biaxial run files (``python -m fdem_core biaxial --out``); one per (assembly,
        confining pressure, replicate).
    config : mapping
        The workflow's configuration (``biaxial`` and ``analysis`` sections are used).
    command : sequence of str or str, optional
        For the ``history`` attribute.

    Returns
    -------
    (xarray.Dataset, pandas.DataFrame)
        Dimensions ``assembly``, ``confining_pressure``, ``replicate``, ``axial_strain``; the
        table has one row per run.
    """
    if not paths:
        raise ValueError("no run files to combine")
    grid = _grid(config)
    runs = {}
    rows = []
    for path in paths:
        with xr.open_dataset(path) as ds:
            key = run_key(ds, str(path))
            if key in runs:
                raise ValueError(f"{path}: a second run for assembly {key[0]}, confining "
                                 f"pressure {key[1]:g} Pa, replicate {key[2]} "
                                 f"(first: {runs[key]['path']})")
            curves = _interpolated(ds, grid)
            summary = run_summary(ds, config)
        runs[key] = {"path": str(path), "curves": curves, "summary": summary}
        rows.append({"assembly": key[0], "confining_pressure": key[1], "replicate": key[2],
                     **summary, "run_file": str(path)})

    kinds = [kind for kind in ASSEMBLIES if any(k[0] == kind for k in runs)]
    pressures = sorted({k[1] for k in runs})
    replicates = sorted({k[2] for k in runs})
    shape = (len(kinds), len(pressures), len(replicates))
    names = sorted({name for run in runs.values() for name in run["curves"]},
                   key=list(RECORD_VARIABLES).index)
    curves = {name: np.full(shape + (grid.size,), np.nan) for name in names}
    summaries = {name: np.full(shape, np.nan) for name in SUMMARY_VARIABLES}
    run_file = np.full(shape, "", dtype=object)
    for (kind, pressure, replicate), run in runs.items():
        at = (kinds.index(kind), pressures.index(pressure), replicates.index(replicate))
        for name, values in run["curves"].items():
            curves[name][at] = values
        for name in SUMMARY_VARIABLES:
            summaries[name][at] = run["summary"][name]
        run_file[at] = run["path"]

    run_dims = ("assembly", "confining_pressure", "replicate")
    data_vars = {}
    for name, values in curves.items():
        units, long_name = RECORD_VARIABLES[name]
        data_vars[name] = xr.Variable(run_dims + ("axial_strain",), values,
                                      {"units": units, "long_name": long_name})
    for name, values in summaries.items():
        units, long_name = SUMMARY_VARIABLES[name]
        data_vars[name] = xr.Variable(run_dims, values, {"units": units, "long_name": long_name})
    data_vars["run_file"] = xr.Variable(run_dims, run_file,
                                        {"long_name": "per-run file (snapshots, contacts); "
                                                      "empty where the run is missing"})
    coords = {
        "assembly": ("assembly", np.array(kinds, dtype=object),
                     {"long_name": "assembly kind (paired geometry, with or without CIEs)"}),
        "confining_pressure": ("confining_pressure", np.array(pressures),
                               {"units": "Pa", "long_name": "confining pressure sigma_3"}),
        "replicate": ("replicate", np.array(replicates, dtype=np.int64),
                      {"units": "1", "long_name": "replicate (assembly seed = seed + replicate)"}),
        "axial_strain": ("axial_strain", grid,
                         {"units": "1", "long_name": RECORD_VARIABLES["axial_strain"][1]}),
    }
    dataset = xr.Dataset(data_vars, coords=coords,
                         attrs=cf_global_attributes("biaxial tests of breakable and unbreakable "
                                                    "assemblies, combined", config, command))
    table = pd.DataFrame(rows).sort_values(["assembly", "confining_pressure", "replicate"])
    return dataset, table.reset_index(drop=True)


def write_combined(dataset: xr.Dataset, table: pd.DataFrame, out: str | os.PathLike,
                   summary: str | os.PathLike | None = None) -> list[Path]:
    """Write the combined dataset (netCDF-4) and, if given, the summary CSV; both atomically."""
    written = [write_atomically(out, lambda temporary: dataset.to_netcdf(
        temporary, mode="w", format="NETCDF4", engine="netcdf4"))]
    if summary is not None:
        written.append(write_text_atomically(summary, table.to_csv(index=False)))
    return written
