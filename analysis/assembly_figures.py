"""Figures of the assemblies: the meshed assembly (paper's Fig. 1) and CIE insertion (Fig. 2).

Drawn from assembly files (:mod:`fdem_core.assembly_io`) with matplotlib's object-oriented API
(:class:`matplotlib.figure.Figure`, rendered by the Agg/SVG backends), so nothing here needs or
touches a display or pyplot's global state.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import numpy as np
import xarray as xr
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from fdem_core.assembly_io import (AssemblyData, assembly_from_dataset, pair_assemblies,
                                   particle_areas, read_assembly)

from .plotting import save_figure_file

__all__ = ["central_particle", "exploded_particle", "particle_colours", "plot_assembly",
           "plot_cie_insertion", "write_assembly_figures"]

PARTICLE_COLORMAP = "tab20"  # qualitative: neighbouring ids get clearly different colours
ELEMENT_EDGE_COLOUR = "0.25"
# The CIE figure uses fixed colours so the interfaces contrast whatever the particle's colour.
EXPLODED_ELEMENT_COLOUR = "#c6dbef"
CIE_FACE_COLOUR = "#d62728"
CIE_EDGE_COLOUR = "#7f0000"
# Above this many quads the element patches are rasterised inside vector files, which would
# otherwise grow to tens of megabytes; the PNG is unaffected.
RASTERISE_ABOVE = 20000


def _axis_labels(ds: xr.Dataset) -> tuple[str, str]:
    """``"x (m)"``, ``"y (m)"`` from the dataset's ``xy`` coordinate and position units."""
    units = ds["node_reference_position"].attrs.get("units", "m")
    names = [str(name) for name in ds["xy"].values] if "xy" in ds.coords else ["x", "y"]
    return f"{names[0]} ({units})", f"{names[1]} ({units})"


def _as_assembly(source) -> tuple[AssemblyData, tuple[str, str]]:
    """AssemblyData and axis labels from an AssemblyData, an xarray Dataset or a file path."""
    if isinstance(source, AssemblyData):
        return source, ("x (m)", "y (m)")
    if isinstance(source, xr.Dataset):
        return assembly_from_dataset(source), _axis_labels(source)
    if isinstance(source, (str, os.PathLike)):
        data = read_assembly(source)  # validates first, with a message naming the file
        with xr.open_dataset(source, engine="netcdf4", cache=False) as ds:
            labels = _axis_labels(ds)
        return data, labels
    raise TypeError(f"data must be an AssemblyData, an xarray.Dataset or a path, "
                    f"got {type(source).__name__}")


def _new_axes(ax, figsize):
    if ax is None:
        figure = Figure(figsize=figsize, layout="constrained")
        ax = figure.add_subplot()
    return ax


def particle_colours(particle: np.ndarray) -> np.ndarray:
    """RGBA colour of each id, cycling through a qualitative colormap, shape (n, 4)."""
    cmap = matplotlib.colormaps[PARTICLE_COLORMAP]
    return cmap(np.asarray(particle, dtype=np.int64) % cmap.N)


def _outline_segments(mesh, elements: np.ndarray) -> np.ndarray:
    """Boundary edges of the particles that `elements` belong to, shape (n_edges, 2, 2) m.

    An edge is on a particle's boundary when no other element of that particle has it; nodes
    are compared through ``node_origin`` so twins of a breakable mesh count as one node.
    """
    quads = mesh.element_nodes[elements]
    start, end = quads, np.roll(quads, -1, axis=1)
    origin_start, origin_end = mesh.node_origin[start].ravel(), mesh.node_origin[end].ravel()
    body = np.repeat(mesh.element_body[elements], 4)
    keys = np.stack([body, np.minimum(origin_start, origin_end),
                     np.maximum(origin_start, origin_end)], axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    boundary = counts[inverse.ravel()] == 1
    position = mesh.reference_position
    return np.stack([position[start.ravel()[boundary]], position[end.ravel()[boundary]]], axis=1)


def plot_assembly(data, ax=None):
    """Draw an assembly with its quad mesh, particles coloured by id, and its box (Fig. 1).

    Parameters
    ----------
    data : AssemblyData, xarray.Dataset or path
        The assembly (axis labels use the units stored in a dataset or file).
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new figure sized to the box.

    Returns
    -------
    matplotlib.axes.Axes
        With a PolyCollection of one patch per element (gid ``"elements"``), a LineCollection of
        particle outlines (gid ``"particle_outlines"``) and the box (gid ``"box"``).
    """
    assembly, (xlabel, ylabel) = _as_assembly(data)
    mesh = assembly.mesh
    x_min, y_min, x_max, y_max = assembly.box
    width, height = x_max - x_min, y_max - y_min
    ax = _new_axes(ax, (7.0, float(np.clip(7.0 * height / width, 2.5, 10.0)) + 0.6))

    # Element edges thin enough that a large mesh still shows its particles.
    edge_width = float(np.clip(12.0 / np.sqrt(mesh.n_elements), 0.05, 0.4))
    elements = PolyCollection(
        mesh.reference_position[mesh.element_nodes], facecolors=particle_colours(
            mesh.element_body), edgecolors=ELEMENT_EDGE_COLOUR, linewidths=edge_width)
    elements.set_gid("elements")
    elements.set_rasterized(mesh.n_elements > RASTERISE_ABOVE)
    ax.add_collection(elements)
    outlines = LineCollection(_outline_segments(mesh, np.arange(mesh.n_elements)), colors="k",
                              linewidths=2.5 * edge_width)
    outlines.set_gid("particle_outlines")
    ax.add_collection(outlines)
    box = Rectangle((x_min, y_min), width, height, fill=False, edgecolor="k", linewidth=1.2)
    box.set_gid("box")
    ax.add_patch(box)

    margin = 0.03 * max(width, height)
    ax.set_xlim(x_min - margin, x_max + margin)
    ax.set_ylim(y_min - margin, y_max + margin)
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(f"{assembly.kind} assembly: {assembly.n_particles} particles, "
                 f"{mesh.n_elements} elements, e = {assembly.void_ratio:.3f}")
    return ax


def central_particle(data: AssemblyData) -> int:
    """Id of the particle whose area centroid lies nearest the centre of the box."""
    mesh = data.mesh
    corners = mesh.reference_position[mesh.element_nodes]
    x, y = corners[..., 0], corners[..., 1]
    cross = x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y
    # Polygon centroid: sum over edges of (p_i + p_{i+1}) * cross_i / (6 A), per element,
    # then area-weighted per particle.
    moment_x = np.sum((x + np.roll(x, -1, axis=1)) * cross, axis=1) / 6.0
    moment_y = np.sum((y + np.roll(y, -1, axis=1)) * cross, axis=1) / 6.0
    area = particle_areas(mesh)
    centroid = np.stack([np.bincount(mesh.element_body, moment_x, mesh.n_bodies),
                         np.bincount(mesh.element_body, moment_y, mesh.n_bodies)], axis=1)
    centroid /= area[:, None]
    centre = 0.5 * (data.box[:2] + data.box[2:])
    return int(np.argmin(np.sum((centroid - centre) ** 2, axis=1)))


def exploded_particle(data: AssemblyData, particle: int, explode: float):
    """Element and CIE quads of one particle with every element shrunk about its centroid.

    Parameters
    ----------
    data : AssemblyData
        A breakable assembly.
    particle : int
        Particle id.
    explode : float
        Fraction (0 <= explode < 1) by which each element shrinks towards its centroid.

    Returns
    -------
    element_quads : ndarray, shape (n_particle_elements, 4, 2)
        Shrunk element corners, m.
    cie_quads : ndarray, shape (n_particle_cie, 4, 2)
        CIE corners ``(a0, a1, b1, b0)`` at the shrunk node positions, m: the thin quadrilateral
        between the faces of its two elements.
    """
    mesh = data.mesh
    elements = np.flatnonzero(mesh.element_body == particle)
    corners = mesh.reference_position[mesh.element_nodes[elements]]
    centroid = corners.mean(axis=1, keepdims=True)
    shrunk = centroid + (1.0 - explode) * (corners - centroid)
    # In a breakable mesh every node belongs to exactly one element, so the shrunk position of
    # an element's corner is the node's own.
    position = mesh.reference_position.copy()
    position[mesh.element_nodes[elements].ravel()] = shrunk.reshape(-1, 2)
    cies = np.flatnonzero(mesh.cie_body == particle)
    return shrunk, position[mesh.cie_nodes[cies]]


def plot_cie_insertion(breakable_data, particle=None, explode=0.15, ax=None):
    """Draw one particle of a breakable assembly exploded, so its CIEs show (Fig. 2).

    Every element is shrunk about its centroid by `explode`; each CIE then appears as a thin
    filled quadrilateral between the two element faces it joins.

    Parameters
    ----------
    breakable_data : AssemblyData, xarray.Dataset or path
        A breakable assembly.
    particle : int, optional
        Particle id; default the particle nearest the centre of the box.
    explode : float, optional
        Shrink fraction of each element, 0 <= explode < 1 (default 0.15).
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.axes.Axes
        With PolyCollections of the particle's elements (gid ``"elements"``, one patch each) and
        of its CIEs (gid ``"cies"``, one quad each).
    """
    assembly, (xlabel, ylabel) = _as_assembly(breakable_data)
    if not assembly.is_breakable:
        raise ValueError(f"breakable_data is a {assembly.kind!r} assembly without CIEs; pass the "
                         "breakable twin (fdem_core.assembly_io.pair_assemblies)")
    explode = float(explode)
    if not 0.0 <= explode < 1.0:
        raise ValueError(f"explode must be in [0, 1), got {explode}")
    if particle is None:
        particle = central_particle(assembly)
    if not 0 <= int(particle) < assembly.n_particles:
        raise ValueError(f"particle must be in 0..{assembly.n_particles - 1}, got {particle}")
    particle = int(particle)

    element_quads, cie_quads = exploded_particle(assembly, particle, explode)
    ax = _new_axes(ax, (6.0, 6.0))
    elements = PolyCollection(element_quads, facecolors=EXPLODED_ELEMENT_COLOUR,
                              edgecolors=ELEMENT_EDGE_COLOUR, linewidths=0.6)
    elements.set_gid("elements")
    ax.add_collection(elements)
    cies = PolyCollection(cie_quads, facecolors=CIE_FACE_COLOUR, edgecolors=CIE_EDGE_COLOUR,
                          linewidths=0.4)
    cies.set_gid("cies")
    ax.add_collection(cies)
    nodes = element_quads.reshape(-1, 2)
    ax.plot(nodes[:, 0], nodes[:, 1], linestyle="none", marker="o", markersize=1.8, color="k",
            gid="nodes")

    low, high = nodes.min(axis=0), nodes.max(axis=0)
    margin = 0.06 * float(np.max(high - low))
    ax.set_xlim(low[0] - margin, high[0] + margin)
    ax.set_ylim(low[1] - margin, high[1] + margin)
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(f"particle {particle}: {len(element_quads)} elements, {len(cie_quads)} "
                 f"cohesive elements (exploded {explode:.0%})")
    return ax


def write_assembly_figures(assembly_path, out_dir, breakable_path=None,
                           formats=("png", "svg"), dpi=200) -> list[Path]:
    """Render the assembly figure and the CIE-insertion figure as files.

    Parameters
    ----------
    assembly_path : str or path-like
        Assembly file drawn in ``assembly_mesh.*`` (any kind).
    out_dir : str or path-like
        Output folder (created if needed).
    breakable_path : str or path-like, optional
        Breakable assembly for ``cie_insertion.*``. Default: `assembly_path` itself if it is
        breakable, otherwise its breakable twin built on the fly (same geometry).
    formats : sequence of str, optional
        File formats matplotlib knows (default PNG and SVG).
    dpi : int, optional
        Resolution of raster output.

    Returns
    -------
    list of pathlib.Path
        ``assembly_mesh.<fmt>`` then ``cie_insertion.<fmt>`` for each format.
    """
    assembly_path = Path(assembly_path)
    out_dir = Path(out_dir)
    assembly_figure = plot_assembly(assembly_path).figure
    if breakable_path is not None:
        breakable_source = Path(breakable_path)
    else:
        assembly = read_assembly(assembly_path)
        breakable_source = assembly if assembly.is_breakable else pair_assemblies(assembly)[0]
    cie_figure = plot_cie_insertion(breakable_source).figure

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, figure in (("assembly_mesh", assembly_figure), ("cie_insertion", cie_figure)):
        for file_format in formats:
            written.append(save_figure_file(figure, out_dir / f"{name}.{file_format}", dpi))
    return written
