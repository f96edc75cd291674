"""The registry of figure writers and the command that runs them all (issue 7).

Every writer has one signature::

    write_<x>_figures(combined: xr.Dataset | None, runs: Mapping[str, xr.Dataset], out_dir,
                      config: Mapping) -> list[FigureFile]

``runs`` maps a run id ``"breakable/sigma3_kPa~500/replicate~0"`` (the Snakefile's file layout,
see :func:`run_id`) to the opened run dataset, in the order breakable before unbreakable, then
by confining pressure and replicate. :data:`FIGURE_WRITERS` lists the writers in the order their
figures appear in the report; adding one is one line.

:func:`write_all_figures` opens the files, calls every writer and writes ``manifest.json`` next
to the figures: a JSON list of ``{"stem", "caption", "paths"}``, the paths relative to the
manifest's folder, which is what :mod:`analysis.report` reads. For ``snakemake --report`` each
figure's caption is also written as reStructuredText to ``captions/<stem>.rst`` in the same folder
(the Snakefile's caption template includes it).
"""

from __future__ import annotations

import json
import os
import string
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import xarray as xr

from fdem_core.assembly_io import assembly_from_dataset, pair_assemblies
from fdem_core.files import write_text_atomically

from .assembly_figures import plot_assembly, plot_cie_insertion
from .combine import run_key
from .law_figure import write_law_figures
from .network_figures import write_network_figures
from .result_figures import write_result_figures
from .plotting import FigureFile, save_figure

__all__ = ["FIGURE_WRITERS", "MANIFEST_NAME", "read_manifest", "rst_escape", "run_id",
           "write_all_figures", "write_assembly_run_figures", "write_manifest"]

MANIFEST_NAME = "manifest.json"
CAPTION_FOLDER = "captions"


def run_id(ds: xr.Dataset, source: str = "run file") -> str:
    """``"<assembly>/sigma3_kPa~<kPa>/replicate~<n>"`` of a run dataset, from its attributes.

    The pressure is written in kPa with as few digits as it needs (``f"{p / 1e3:g}"``), as the
    Snakefile names the run files.
    """
    kind, pressure, replicate = run_key(ds, source)
    return f"{kind}/sigma3_kPa~{pressure / 1e3:g}/replicate~{replicate}"


def _assembly_view(run: xr.Dataset) -> xr.Dataset:
    """A run dataset seen as the assembly file it started from (its mesh variables are the
    assembly's; the run file names the assembly's void ratio ``initial_void_ratio``)."""
    if "initial_void_ratio" in run.variables:
        # A run's void_ratio is its record time series: drop it before the rename.
        run = run.drop_vars([name for name in ("void_ratio",) if name in run.variables])
        run = run.rename({"initial_void_ratio": "void_ratio"})
    return run


def write_assembly_run_figures(combined: xr.Dataset | None, runs: Mapping[str, xr.Dataset],
                               out_dir, config: Mapping) -> list[FigureFile]:
    """The assembly with its mesh (Fig. 1) and CIE insertion on one particle (Fig. 2).

    Drawn from the run files, which hold the mesh of the assembly each run started from, so the
    figures need nothing beyond the runs: the first breakable run in `runs` order (lowest
    confining pressure, replicate 0), else the first run, its breakable twin built on the fly for
    the CIE figure (same geometry, :func:`fdem_core.assembly_io.pair_assemblies`).

    Returns
    -------
    list of FigureFile
        ``assembly_mesh`` and ``cie_insertion``; none when `runs` is empty.
    """
    if not runs:
        return []
    breakable = [key for key, ds in runs.items() if ds.attrs.get("assembly_kind") == "breakable"]
    key = breakable[0] if breakable else next(iter(runs))
    assembly = _assembly_view(runs[key])
    mesh_axes = plot_assembly(assembly)
    if breakable:
        cie_axes = plot_cie_insertion(assembly)
    else:
        cie_axes = plot_cie_insertion(pair_assemblies(assembly_from_dataset(assembly))[0])
    where = f"replicate {runs[key].attrs.get('replicate', 0)}"
    return [
        save_figure(mesh_axes.figure, out_dir, "assembly_mesh",
                    f"The compacted assembly ({where}) that the biaxial runs start from, with "
                    "its quadrilateral mesh; particles coloured by id, outlines in black."),
        save_figure(cie_axes.figure, out_dir, "cie_insertion",
                    "Cohesive interface elements on one particle of the breakable assembly: "
                    "every element shrunk about its centroid so that the zero-thickness CIEs "
                    "on its internal edges show as thin red quadrilaterals."),
    ]


#: Figure writers in report order; each takes (combined, runs, out_dir, config).
FIGURE_WRITERS: list[Callable[..., list[FigureFile]]] = [
    write_assembly_run_figures,
    write_law_figures,
    write_result_figures,
    write_network_figures,
]


def rst_escape(text: str) -> str:
    """`text` as literal reStructuredText: every ASCII punctuation mark backslash-escaped.

    In reStructuredText a backslash before any non-whitespace character yields that character,
    so nothing in a caption (``*``, backticks, ``|``, ``_``, a leading ``-``) turns into markup.
    """
    return "".join("\\" + char if char in string.punctuation else char
                   for char in " ".join(str(text).split()))


def write_manifest(figures: Sequence[FigureFile], out_dir) -> Path:
    """Write ``manifest.json`` (and ``captions/<stem>.rst``) for `figures` in `out_dir`.

    Raises
    ------
    ValueError
        If two figures share a stem (one would overwrite the other's files), or a stem is not
        a plain file name.
    """
    out_dir = Path(out_dir)
    stems = [figure.stem for figure in figures]
    bad = [stem for stem in stems if not stem or stem != Path(stem).name or stem in (".", "..")]
    if bad:
        raise ValueError(f"figure stems must be plain file names, got {bad}")
    repeated = sorted({stem for stem in stems if stems.count(stem) > 1})
    if repeated:
        raise ValueError(f"figure stems must be unique, repeated: {', '.join(repeated)}")
    entries = []
    for figure in figures:
        paths = [Path(os.path.relpath(Path(path).resolve(), out_dir.resolve())).as_posix()
                 for path in figure.paths]
        entries.append({"stem": figure.stem, "caption": figure.caption, "paths": paths})
        write_text_atomically(out_dir / CAPTION_FOLDER / f"{figure.stem}.rst",
                              rst_escape(figure.caption) + "\n")
    return write_text_atomically(out_dir / MANIFEST_NAME, json.dumps(entries, indent=2) + "\n")


def read_manifest(path) -> list[FigureFile]:
    """The figures listed in a manifest, their paths made absolute (relative to its folder)."""
    path = Path(path)
    try:
        entries = json.loads(path.read_text("utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not a JSON figure manifest: {exc}") from exc
    if not isinstance(entries, list):
        raise ValueError(f"{path}: a figure manifest is a JSON list, got {type(entries).__name__}")
    figures = []
    for number, entry in enumerate(entries):
        if not isinstance(entry, dict) or not {"stem", "caption", "paths"} <= set(entry):
            raise ValueError(f"{path}: entry {number} needs the keys stem, caption and paths")
        figures.append(FigureFile(stem=str(entry["stem"]), caption=str(entry["caption"]),
                                  paths=tuple(path.parent / p for p in entry["paths"])))
    return figures


def write_all_figures(combined_path, run_paths: Sequence, out_dir, config_path=None,
                      writers: Sequence[Callable] | None = None) -> list[FigureFile]:
    """Run every figure writer on the given files and write the manifest.

    Parameters
    ----------
    combined_path : path-like or None
        Combined dataset (``results/biaxial.nc``); None: writers get ``combined=None``.
    run_paths : sequence of path-like
        Biaxial run files.
    out_dir : path-like
        Figures folder (created if needed).
    config_path : path-like, optional
        YAML configuration (``results/config.yaml``); default: the package defaults.
    writers : sequence of callables, optional
        Default :data:`FIGURE_WRITERS`.

    Returns
    -------
    list of FigureFile
        Every figure, in writer order (the manifest's order).
    """
    from fdem_core.config import load_config

    config = load_config(config_path)
    opened = []
    try:
        combined = None
        if combined_path is not None:
            combined = xr.open_dataset(combined_path, engine="netcdf4")
            opened.append(combined)
        keyed = []
        for path in run_paths:
            ds = xr.open_dataset(path, engine="netcdf4")
            opened.append(ds)
            kind, pressure, replicate = run_key(ds, str(path))
            keyed.append(((kind, pressure, replicate), run_id(ds, str(path)), ds, path))
        keyed.sort(key=lambda item: item[0])
        runs: dict[str, xr.Dataset] = {}
        for _, key, ds, path in keyed:
            if key in runs:
                raise ValueError(f"{path}: a second run file of run {key}")
            runs[key] = ds
        figures = []
        for writer in FIGURE_WRITERS if writers is None else writers:
            figures.extend(writer(combined, runs, out_dir, config))
    finally:
        for ds in opened:
            ds.close()
    write_manifest(figures, out_dir)
    return figures
