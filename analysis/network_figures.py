"""Figures of the force network: contact-force networks with force chains, chain statistics and
fabric anisotropies against axial strain, breakable against unbreakable (issue 7).

Everything is drawn from the per-run files (:mod:`analysis.force_network` does the analysis);
figures use matplotlib's object-oriented API through :mod:`analysis.plotting`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

import matplotlib
import numpy as np
import xarray as xr
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import Colormap, ListedColormap, Normalize
from matplotlib.figure import Figure

from .force_network import SnapshotNetwork, network_statistics, snapshot_network
from .plotting import FigureFile, axis_label, new_figure, save_figure

__all__ = ["ASSEMBLY_COLOURS", "end_snapshot", "force_colormap", "force_network_figure",
           "parse_run_id", "peak_snapshot", "plot_force_network", "write_network_figures"]

ASSEMBLIES = ("breakable", "unbreakable")
ASSEMBLY_COLOURS = {"breakable": "#d95f02", "unbreakable": "#1b9e77"}
FORCE_COLORMAP = "Blues"  # sequential: more force, darker line
# The lightest third of "Blues" is near white: weak forces start at a visible blue instead.
FORCE_COLOUR_RANGE = (0.35, 1.0)
MIN_LINE_WIDTH = 0.5  # points: weak contacts stay visible (forces span orders of magnitude)
CHAIN_COLOUR = "#e31a1c"
MESH_EDGE_COLOUR = "0.75"
MESH_FACE_COLOUR = "0.96"
MAX_LINE_WIDTH = 4.0  # points, for the largest force of a figure
CHAIN_VARIABLES = ("n_force_chains", "fraction_in_chains", "mean_chain_length")
FABRIC_VARIABLES = ("contact_anisotropy", "normal_force_anisotropy",
                    "tangential_force_anisotropy", "fabric_direction")
# Short axis labels (the long names are in the captions); units come from the variables.
SHORT_LABELS = {
    "n_force_chains": "number of force chains",
    "fraction_in_chains": "fraction of particles in chains",
    "mean_chain_length": "mean chain length",
    "chain_failure_share": "CIE failures in chain particles",
    "contact_anisotropy": "contact anisotropy a_c",
    "normal_force_anisotropy": "normal-force anisotropy a_n",
    "tangential_force_anisotropy": "tangential-force anisotropy a_t",
    "fabric_direction": "fabric direction",
    "snapshot_axial_strain": "axial strain",
}

_RUN_ID = re.compile(r"^(?P<assembly>[^/]+)/sigma3_kPa~(?P<kpa>[^/]+)/replicate~(?P<rep>\d+)$")


def parse_run_id(run_id: str) -> tuple[str, float, int]:
    """``"breakable/sigma3_kPa~500/replicate~0"`` -> ``("breakable", 500.0, 0)`` (kPa)."""
    match = _RUN_ID.match(run_id)
    if match is None:
        raise ValueError(f"run id {run_id!r} is not 'assembly/sigma3_kPa~KPA/replicate~R'")
    return match["assembly"], float(match["kpa"]), int(match["rep"])


def peak_snapshot(run: xr.Dataset) -> int:
    """Position of the snapshot taken at the peak (``snapshot_is_peak``); where none is flagged,
    the snapshot with the largest deviatoric stress of the records interpolated to it."""
    flags = np.flatnonzero(np.asarray(run["snapshot_is_peak"].values) == 1) \
        if "snapshot_is_peak" in run else np.zeros(0, np.int64)
    if len(flags):
        return int(flags[0])
    strain = run["snapshot_axial_strain"].values
    q = np.interp(strain, run["axial_strain"].values, run["deviatoric_stress"].values)
    return int(np.argmax(q))


def end_snapshot(run: xr.Dataset) -> int:
    """Position of the last snapshot taken (largest ``snapshot_step``; else the last one)."""
    if "snapshot_step" in run:
        return int(np.argmax(run["snapshot_step"].values))
    return run.sizes["snapshot"] - 1


def force_colormap(name: str = FORCE_COLORMAP) -> Colormap:
    """The force colormap without its near-white end (:data:`FORCE_COLOUR_RANGE`)."""
    base = matplotlib.colormaps[name]
    low, high = FORCE_COLOUR_RANGE
    return ListedColormap(base(np.linspace(low, high, 256)), name=f"{name}_visible")


def _force_norm(networks) -> Normalize:
    largest = max((float(n.pairs.normal_force.max()) for n in networks if len(n.pairs)),
                  default=1.0)
    return Normalize(vmin=0.0, vmax=largest if largest > 0 else 1.0)


def plot_force_network(ax, run: xr.Dataset, network: SnapshotNetwork, norm: Normalize,
                       cmap=FORCE_COLORMAP, max_line_width: float = MAX_LINE_WIDTH) -> None:
    """Draw one snapshot's particle mesh, force lines and force chains on ``ax``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    run : xarray.Dataset
        The run file (for the mesh and current node positions).
    network : SnapshotNetwork
        Of the same run (:func:`analysis.force_network.snapshot_network`).
    norm : matplotlib.colors.Normalize
        Normal-force scale (N/m) shared by every panel of a figure: line colour and width.
    cmap : str
        Name of a matplotlib colormap (its lightest part is cut, :func:`force_colormap`).
    max_line_width : float
        Line width (points) at ``norm.vmax``.

    Notes
    -----
    Collections carry gids: ``"mesh"`` (elements, faint), ``"forces"`` (one line per particle
    pair between centroids; its ``norm`` is ``norm``), ``"chains"`` (links within force
    chains, red, over the force lines).
    """
    position = run["node_position"].values[network.snapshot]
    mesh = PolyCollection(position[run["element_nodes"].values], facecolors=MESH_FACE_COLOUR,
                          edgecolors=MESH_EDGE_COLOUR, linewidths=0.2, zorder=1)
    mesh.set_gid("mesh")
    ax.add_collection(mesh)
    pairs = network.pairs
    segments = np.stack([network.centroid[pairs.particle_a], network.centroid[pairs.particle_b]],
                        axis=1) if len(pairs) else np.zeros((0, 2, 2))
    width = max_line_width * np.clip(pairs.normal_force / norm.vmax, 0.0, 1.0)
    forces = LineCollection(segments, cmap=force_colormap(cmap), norm=norm,
                            linewidths=np.maximum(width, MIN_LINE_WIDTH), capstyle="round",
                            zorder=2)
    forces.set_array(pairs.normal_force)
    forces.set_gid("forces")
    ax.add_collection(forces)
    # Chain links over their force lines, as wide (so the force still reads) but red.
    chains = LineCollection(segments[network.links], colors=CHAIN_COLOUR,
                            linewidths=np.maximum(width[network.links], 2 * MIN_LINE_WIDTH),
                            capstyle="round", zorder=3)
    chains.set_gid("chains")
    ax.add_collection(chains)
    in_chain = network.chain >= 0
    ax.plot(*network.centroid[in_chain].T, "o", color=CHAIN_COLOUR, markersize=2.0, zorder=4,
            linestyle="none")
    ax.set_aspect("equal")
    ax.autoscale_view()
    units = run["node_position"].attrs.get("units", "m")
    ax.set_xlabel(f"x ({units})")
    ax.set_ylabel(f"y ({units})")


def _runs_by_key(runs: Mapping[str, xr.Dataset]) -> dict[tuple[str, float, int], xr.Dataset]:
    out = {}
    for run_id, run in runs.items():
        key = parse_run_id(run_id)
        if key[0] in ASSEMBLIES and run.sizes.get("snapshot", 0) > 0:
            out[key] = run
    return out


def force_network_figure(runs_at: Mapping[str, xr.Dataset], kpa: float,
                         angle: float) -> tuple[Figure, str, str]:
    """Contact-force networks of one confining pressure: assemblies side by side (columns),
    at the peak and at the end (rows), on one force scale.

    Parameters
    ----------
    runs_at : mapping of str to xarray.Dataset
        Assembly kind (``"breakable"``, ``"unbreakable"``) -> run file.
    kpa : float
        Confining pressure (kPa), for the title, stem and caption.
    angle : float
        Force-chain angle (degrees).

    Returns
    -------
    figure : matplotlib.figure.Figure
        One axes per panel, each drawn by :func:`plot_force_network` with the same
        :class:`~matplotlib.colors.Normalize` (0 to the largest pair normal force of all
        panels).
    stem, caption : str
    """
    kinds = [kind for kind in ASSEMBLIES if kind in runs_at]
    moments = (("peak", peak_snapshot), ("end", end_snapshot))
    networks = {(kind, moment): snapshot_network(runs_at[kind], pick(runs_at[kind]), angle)
                for kind in kinds for moment, pick in moments}
    norm = _force_norm(networks.values())
    figure, axes = new_figure(figsize=(4.2 * len(kinds) + 1.2, 8.0), nrows=2, ncols=len(kinds),
                              squeeze=False, sharex=True, sharey=True)
    for column, kind in enumerate(kinds):
        for row, (moment, _) in enumerate(moments):
            network = networks[(kind, moment)]
            ax = axes[row, column]
            plot_force_network(ax, runs_at[kind], network, norm)
            ax.set_title(f"{kind}, {moment} (axial strain {network.axial_strain:.4f})",
                         fontsize="medium")
    force_units = next(iter(runs_at.values()))["contact_normal_force"].attrs.get("units",
                                                                                 "N m-1")
    colourbar = figure.colorbar(ScalarMappable(norm=norm, cmap=force_colormap()), ax=axes,
                                shrink=0.6)
    colourbar.set_label(f"normal force of a particle pair ({force_units})")
    figure.suptitle(f"Contact-force network, sigma_3 = {kpa:g} kPa")
    stem = f"force_network_sigma3_{kpa:g}kPa"
    caption = (f"Contact-force networks at sigma_3 = {kpa:g} kPa (replicate 0): "
               f"{' and '.join(kinds)} assembly (columns) at the peak deviatoric stress (top) "
               "and at the end of the test (bottom). Lines join the centroids of particles in "
               "contact (wall and platen contacts are not drawn), their width (at least "
               f"{MIN_LINE_WIDTH:g} pt) and colour proportional to the pair's resultant normal "
               f"force on one scale for all panels (0 to {norm.vmax:.3g} {force_units}); red "
               f"lines and dots mark force chains (Peters et al. 2005: major principal stress "
               f"above the mean, branch vectors within {angle:g} degrees of both particles' "
               "major principal directions, at least three particles); grey: the element "
               "mesh in its current configuration.")
    return figure, stem, caption


def _series_figure(stats, names, stem, title, caption, out_dir,
                   with_failure_share=False) -> FigureFile:
    """Rows: variables; columns: confining pressures; one line per assembly (and replicate)."""
    pressures = sorted({kpa for (_, kpa, _) in stats})
    rows = list(names) + (["chain_failure_share"] if with_failure_share else [])
    figure, axes = new_figure(figsize=(3.6 * len(pressures) + 0.8, 2.3 * len(rows) + 0.6),
                              nrows=len(rows), ncols=len(pressures), squeeze=False,
                              sharex="col")
    for column, kpa in enumerate(pressures):
        for (kind, at_kpa, replicate), ds in sorted(stats.items()):
            if at_kpa != kpa:
                continue
            strain = ds["snapshot_axial_strain"].values
            style = {"color": ASSEMBLY_COLOURS[kind], "marker": "o", "markersize": 3,
                     "alpha": 1.0 if replicate == 0 else 0.4,
                     "label": kind if replicate == 0 else None}
            for row, name in enumerate(rows):
                ax = axes[row, column]
                if name in ds:
                    ax.plot(strain, ds[name].values, **style)
                if name == "chain_failure_share" and "previous_chain_cie_fraction" in ds:
                    ax.plot(strain, ds["previous_chain_cie_fraction"].values, color=style[
                        "color"], linestyle="--", alpha=style["alpha"],
                            label="by chance (CIEs in chains)" if replicate == 0 else None)
        axes[0, column].set_title(f"sigma_3 = {kpa:g} kPa", fontsize="medium")
        some = next(ds for (_, at_kpa, _), ds in stats.items() if at_kpa == kpa)
        axes[-1, column].set_xlabel(axis_label(some["snapshot_axial_strain"],
                                               SHORT_LABELS["snapshot_axial_strain"]))
    for row, name in enumerate(rows):
        source = next((ds for ds in stats.values() if name in ds), None)
        if source is not None:
            axes[row, 0].set_ylabel(axis_label(source[name], SHORT_LABELS.get(name)),
                                    fontsize="small")
        for ax in axes[row]:
            ax.grid(True, linewidth=0.3)
    handles, labels = [], []
    for ax in axes.ravel():
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    if handles:
        figure.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    figure.suptitle(title)
    return save_figure(figure, out_dir, stem, caption)


def write_network_figures(combined: xr.Dataset | None, runs: Mapping[str, xr.Dataset], out_dir,
                          config: Mapping) -> list[FigureFile]:
    """Write the force-network figures of a set of biaxial runs.

    Parameters
    ----------
    combined : xarray.Dataset or None
        The combined dataset (not needed: everything here comes from the run files).
    runs : mapping of str to xarray.Dataset
        Run id ``"assembly/sigma3_kPa~500/replicate~0"`` -> opened run file.
    out_dir : path
        Figures folder.
    config : mapping
        Full configuration (``analysis.force_chain_angle``).

    Returns
    -------
    list of FigureFile
        ``force_network_sigma3_<kPa>kPa`` for each confining pressure (replicate 0, both
        assemblies at the peak and at the end), then ``force_chain_statistics`` and
        ``fabric_anisotropy`` against axial strain; empty when no run has snapshots.
    """
    del combined  # the run files hold the snapshots; kept for the common writer interface
    angle = float(config["analysis"]["force_chain_angle"])
    by_key = _runs_by_key(runs)
    if not by_key:
        return []
    written = []
    for kpa in sorted({kpa for (_, kpa, _) in by_key}):
        runs_at = {kind: run for (kind, at_kpa, replicate), run in by_key.items()
                   if at_kpa == kpa and replicate == 0}
        if runs_at:
            figure, stem, caption = force_network_figure(runs_at, kpa, angle)
            written.append(save_figure(figure, out_dir, stem, caption))
    stats = {key: network_statistics(run, config) for key, run in by_key.items()}
    breakable = any("chain_failure_share" in ds for ds in stats.values())
    written.append(_series_figure(
        stats, CHAIN_VARIABLES, "force_chain_statistics", "Force chains",
        "Force chains (Peters et al. 2005, alpha = "
        f"{angle:g} degrees) at each snapshot against axial strain, breakable against "
        "unbreakable assembly, one column per confining pressure: number of chains, fraction "
        "of the particles in chains, mean chain length (particles)"
        + ("; bottom: share of the CIEs failed since the previous snapshot that lay in chain "
           "particles (markers), against the share of intact CIEs in chain particles, what "
           "failures would give by chance (dashed)" if breakable else "")
        + ". Faint lines (if any): replicates other than 0.", out_dir,
        with_failure_share=breakable))
    written.append(_series_figure(
        stats, FABRIC_VARIABLES, "fabric_anisotropy", "Fabric and force anisotropy",
        "Second-order anisotropies of the particle contact network (Rothenburg & Bathurst "
        "1989, one contact per particle pair) at each snapshot against axial strain, "
        "breakable against unbreakable assembly, one column per confining pressure: contact "
        "normals a_c, normal forces a_n, tangential forces a_t, and the major direction of "
        "the contact fabric (degrees from x; 90 = the axial direction). Faint lines: "
        "replicates other than 0 (if any).", out_dir))
    return written
