"""What every figure of the analysis package shares: axis labels from the data, file output.

Figures are built with matplotlib's object-oriented API (:class:`matplotlib.figure.Figure`,
rendered by the Agg/SVG backends), so nothing here needs a display or pyplot's global state.
A figure command returns :class:`FigureFile` records; the report and ``snakemake --report``
take their captions from there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import xarray as xr
from matplotlib.figure import Figure

from fdem_core.files import write_atomically

__all__ = ["FIGURE_FORMATS", "FigureFile", "axis_label", "new_figure", "save_figure",
           "save_figure_file"]

FIGURE_FORMATS = ("png", "svg")  # a raster for the report, a vector for papers


@dataclass(frozen=True)
class FigureFile:
    """One rendered figure.

    Attributes
    ----------
    stem : str
        File name without extension, unique within the figures folder (e.g. ``"q_axial_strain"``).
    caption : str
        One or two sentences saying what is drawn, for the report and ``snakemake --report``.
    paths : tuple of pathlib.Path
        The written files, one per format, PNG first.
    """

    stem: str
    caption: str
    paths: tuple[Path, ...] = field(default_factory=tuple)


def axis_label(variable: xr.DataArray, symbol: str | None = None) -> str:
    """``"long name (units)"`` of a variable, e.g. ``"deviatoric stress q = ... (Pa)"``.

    Parameters
    ----------
    variable : xarray.DataArray
        Variable with CF ``long_name`` and ``units`` attributes (its name is the fallback).
    symbol : str, optional
        Text used instead of the long name (the units are still the variable's).
    """
    name = symbol or variable.attrs.get("long_name", variable.name)
    units = variable.attrs.get("units")
    return f"{name} ({units})" if units not in (None, "") else str(name)


def new_figure(figsize=(6.0, 4.5), **subplots) -> tuple[Figure, object]:
    """A constrained-layout figure and its axes (``subplots`` passed to ``Figure.subplots``)."""
    figure = Figure(figsize=figsize, layout="constrained")
    return figure, figure.subplots(**subplots)


def save_figure_file(figure: Figure, path: Path, dpi: int) -> Path:
    """Save through a temporary file renamed when complete; SVGs without a date, reproducible."""
    file_format = path.suffix.lstrip(".").lower()
    metadata = {"Date": None} if file_format == "svg" else None

    def save(temporary):
        with matplotlib.rc_context({"svg.hashsalt": "fdem-lab"}):
            figure.savefig(temporary, format=file_format, dpi=dpi, metadata=metadata)

    return write_atomically(path, save)


def save_figure(figure: Figure, out_dir, stem: str, caption: str = "",
                formats=FIGURE_FORMATS, dpi: int = 200) -> FigureFile:
    """Write `figure` as ``out_dir/stem.<format>`` for each format (folder created if needed).

    Returns
    -------
    FigureFile
        The stem, the caption and the written paths in the order of `formats`.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = tuple(save_figure_file(figure, out_dir / f"{stem}.{fmt}", dpi) for fmt in formats)
    return FigureFile(stem=stem, caption=caption, paths=paths)
