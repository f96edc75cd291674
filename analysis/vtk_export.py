"""Snapshots of a run file as VTK files for ParaView (issue 7): ``python -m analysis vtk``.

For each snapshot ``k`` of a run file the export writes, through meshio, with ``<name>`` the run
id with ``_`` for ``/`` (``breakable_sigma3_kPa~500_replicate~0``; the file's stem for a file
without the biaxial run attributes), so the exports of several runs can share a folder:

* ``<name>_elements_<k>.vtu``: the bulk quads (``VTK_QUAD``) at ``node_position`` with cell data
  ``element_stress`` (3 components ``xx, yy, xy``, Pa, compression positive, as in the run
  file), ``particle_id`` (``element_particle``) and ``fragment_id``;
* for a breakable run, ``<name>_cies_<k>.vtu``: every cohesive interface element as a line cell
  (``VTK_LINE``) along its face a (nodes ``a0 -> a1``) on the same points, with cell data
  ``cie_damage`` (1) and ``cie_fracture_energy`` (J/m) where the run file has it, and
  ``particle_id``. Lines rather than the CIEs' zero-area quads: a zero-area cell renders as
  nothing in ParaView, while a line shows with any line width, and a Threshold on
  ``cie_damage`` then draws the cracks. (Face a alone: the CIE's two faces coincide until it
  opens, and a crack opening shows in the element file as the gap between the quads.)

plus the time series ``<name>_elements.pvd`` and ``<name>_cies.pvd`` (ParaView's collection
format, a few lines of XML) listing the snapshots with the snapshot's axial strain as their
``timestep``. A snapshot taken at the same step as an earlier one (the peak snapshot, when the
peak is the last record) repeats that state: its ``.vtu`` is written but the time series lists the
state once. (meshio 5 does not write VTK field data, so the axial strain of a snapshot is in the
collection only.)
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import xarray as xr

from fdem_core.files import write_atomically, write_text_atomically

from .combine import run_key

__all__ = ["read_pvd", "write_pvd", "write_run_vtk"]

_REQUIRED = ("node_position", "element_nodes", "element_particle", "element_stress",
             "fragment_id")


def write_pvd(path, entries) -> Path:
    """Write a ParaView collection file.

    Parameters
    ----------
    path : path-like
        The ``.pvd`` file.
    entries : sequence of (float, str)
        ``(timestep, file)`` pairs, `file` relative to the ``.pvd``'s folder.
    """
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for timestep, file in entries:
        lines.append(f'    <DataSet timestep="{float(timestep)!r}" group="" part="0" '
                     f"file={quoteattr(str(file))}/>")
    lines += ["  </Collection>", "</VTKFile>", ""]
    return write_text_atomically(path, "\n".join(lines))


def read_pvd(path) -> list[tuple[float, Path]]:
    """``(timestep, absolute file path)`` of each data set of a ``.pvd`` collection."""
    from xml.etree import ElementTree

    path = Path(path)
    root = ElementTree.parse(path).getroot()
    return [(float(item.get("timestep")), path.parent / item.get("file"))
            for item in root.iter("DataSet")]


def _write_mesh(path: Path, mesh) -> Path:
    # meshio picks the format from the suffix, which the temporary name must keep.
    def write(temporary):
        meshio_path = Path(str(temporary) + ".vtu")
        mesh.write(meshio_path, file_format="vtu", binary=True, compression="zlib")
        os.replace(meshio_path, temporary)

    return write_atomically(path, write)


def write_run_vtk(run_path, out_dir) -> list[Path]:
    """Export every snapshot of a run file as ``.vtu`` files and ``.pvd`` time series.

    Parameters
    ----------
    run_path : path-like
        Biaxial (or any) run file with snapshot variables (DESIGN §5).
    out_dir : path-like
        Output folder (created if needed).

    Returns
    -------
    list of pathlib.Path
        The ``.vtu`` files (elements, then CIEs, per snapshot) and the ``.pvd`` files.

    Raises
    ------
    ValueError
        If the file has no snapshots or lacks a snapshot or mesh variable (named).
    """
    import meshio

    run_path = Path(run_path)
    out_dir = Path(out_dir)
    with xr.open_dataset(run_path, engine="netcdf4") as ds:
        try:
            kind, pressure, replicate = run_key(ds, str(run_path))
            stem = f"{kind}_sigma3_kPa~{pressure / 1e3:g}_replicate~{replicate}"
        except ValueError:
            stem = run_path.stem
        missing = [name for name in _REQUIRED if name not in ds.variables]
        if missing:
            raise ValueError(f"{run_path}: not a run file with snapshots: missing "
                             f"{', '.join(missing)}")
        n_snapshots = ds.sizes.get("snapshot", 0)
        if n_snapshots == 0:
            raise ValueError(f"{run_path}: the run file holds no snapshot")
        element_nodes = ds["element_nodes"].values.astype(np.int64)
        element_particle = ds["element_particle"].values.astype(np.int64)
        position = ds["node_position"].values
        stress = ds["element_stress"].values
        fragment = ds["fragment_id"].values.astype(np.int64)
        strain = (ds["snapshot_axial_strain"].values if "snapshot_axial_strain" in ds.variables
                  else np.arange(n_snapshots, dtype=float))
        steps = (ds["snapshot_step"].values if "snapshot_step" in ds.variables
                 else np.arange(n_snapshots))
        has_cies = "cie_nodes" in ds.variables and ds.sizes.get("cie", 0) > 0 \
            and "cie_damage" in ds.variables
        if has_cies:
            cie_nodes = ds["cie_nodes"].values.astype(np.int64)
            cie_particle = ds["cie_particle"].values.astype(np.int64)
            cie_damage = ds["cie_damage"].values
            cie_energy = (ds["cie_fracture_energy"].values
                          if "cie_fracture_energy" in ds.variables else None)

    written, element_series, cie_series, seen_steps = [], [], [], set()
    for k in range(n_snapshots):
        points = np.column_stack([position[k], np.zeros(position.shape[1])])  # VTK is 3D
        elements = meshio.Mesh(
            points, [("quad", element_nodes)],
            cell_data={"element_stress": [stress[k]], "particle_id": [element_particle],
                       "fragment_id": [fragment[k]]})
        name = f"{stem}_elements_{k}.vtu"
        written.append(_write_mesh(out_dir / name, elements))
        new_state = int(steps[k]) not in seen_steps
        seen_steps.add(int(steps[k]))
        if new_state:
            element_series.append((strain[k], name))
        if has_cies:
            cell_data = {"cie_damage": [cie_damage[k]], "particle_id": [cie_particle]}
            if cie_energy is not None:
                cell_data["cie_fracture_energy"] = [cie_energy[k]]
            cies = meshio.Mesh(points, [("line", cie_nodes[:, :2])], cell_data=cell_data)
            name = f"{stem}_cies_{k}.vtu"
            written.append(_write_mesh(out_dir / name, cies))
            if new_state:
                cie_series.append((strain[k], name))
    written.append(write_pvd(out_dir / f"{stem}_elements.pvd", element_series))
    if has_cies:
        written.append(write_pvd(out_dir / f"{stem}_cies.pvd", cie_series))
    return written
