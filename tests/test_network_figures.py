"""Tests of the force-network figures (analysis.network_figures) on synthetic run pairs."""

import math

import numpy as np
import pytest
import xarray as xr

from analysis.network_figures import (MAX_LINE_WIDTH, end_snapshot, force_network_figure,
                                      parse_run_id, peak_snapshot, write_network_figures)
from fdem_core.config import load_config

SIDE = 0.01  # m
N_COLS, N_ROWS = 3, 5
# Pair normal force (N/m) of every grid contact, scaled per (assembly, snapshot) below.
BASE_FORCE = 100.0
SCALE = {("breakable", 0): 1.0, ("breakable", 1): 2.0, ("breakable", 2): 1.5,
         ("unbreakable", 0): 1.0, ("unbreakable", 1): 3.0, ("unbreakable", 2): 2.5}
CHAIN_FORCE = 2.0  # the chain column carries this multiple of BASE_FORCE


def index(i, j):
    return j * N_COLS + i


def grid_pairs():
    pairs = []
    for j in range(N_ROWS):
        for i in range(N_COLS):
            if i + 1 < N_COLS:
                pairs.append((index(i, j), index(i + 1, j), BASE_FORCE))
            if j + 1 < N_ROWS:
                column = CHAIN_FORCE if i == 1 else 1.0
                pairs.append((index(i, j), index(i, j + 1), column * BASE_FORCE))
    return pairs


def synthetic_run(kind, kpa, peak=1):
    """A 3 x 5 grid of one-element square particles whose middle column is a force chain (its
    particles heavily loaded along y), three snapshots, the peak flagged at `peak`."""
    centres = np.array([(SIDE * (i + 0.5), SIDE * (j + 0.5)) for j in range(N_ROWS)
                        for i in range(N_COLS)])
    offsets = 0.5 * SIDE * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    nodes = (centres[:, None, :] + offsets[None]).reshape(-1, 2)
    n = len(centres)
    stress = np.tile([0.2e6, 0.4e6, 0.0], (n, 1))
    stress[[index(1, j) for j in range(N_ROWS)]] = [1.0e6, 5.0e6, 0.0]
    rows, counts = [], []
    for k in range(3):
        scale = SCALE[(kind, k)]
        for p, q, force in grid_pairs():
            normal = (centres[p] - centres[q]) / SIDE  # master q towards slave p
            rows.append((p, q, *(0.5 * (centres[p] + centres[q])), *normal, scale * force, 0.0))
        counts.append(len(grid_pairs()))
    contacts = np.array(rows)
    data = {
        "element_nodes": (("element", "corner"), np.arange(4 * n).reshape(-1, 4)),
        "element_particle": (("element",), np.arange(n)),
        "particle_diameter": (("particle",), np.full(n, SIDE)),
        "node_position": (("snapshot", "node", "xy"), np.repeat(nodes[None], 3, axis=0),
                          {"units": "m"}),
        "element_stress": (("snapshot", "element", "component"), np.repeat(stress[None], 3, 0)),
        "snapshot_step": (("snapshot",), np.array([0, 100, 200])),
        "snapshot_is_peak": (("snapshot",), (np.arange(3) == peak).astype(np.int64)),
        "contact_count": (("snapshot",), np.array(counts), {"sample_dimension": "contact"}),
        "axial_strain": (("record",), np.linspace(0.0, 0.02, 5), {"units": "1"}),
        "deviatoric_stress": (("record",), np.array([0.0, 1.0, 2.0, 1.5, 1.2]) * 1e6),
    }
    for column, name in enumerate(("body_a", "body_b", "x", "y", "nx", "ny", "normal_force",
                                   "tangential_force")):
        values = contacts[:, column]
        data[f"contact_{name}"] = (("contact",), values.astype(np.int64)
                                   if name.startswith("body") else values,
                                   {"units": "N m-1"} if "force" in name else {})
    if kind == "breakable":
        data["cie_particle"] = (("cie",), np.array([index(1, 2), index(0, 0)]))
        data["cie_damage"] = (("snapshot", "cie"), np.array([[0, 0], [1.0, 0], [1.0, 1.0]]))
    return xr.Dataset(data, coords={"snapshot_axial_strain": (
        "snapshot", np.array([0.0, 0.01, 0.02]),
        {"units": "1", "long_name": "axial strain of the snapshot"})},
        attrs={"assembly_kind": kind, "confining_pressure": kpa * 1e3, "replicate": 0})


@pytest.fixture(scope="module")
def runs():
    return {f"{kind}/sigma3_kPa~{kpa}/replicate~0": synthetic_run(kind, kpa)
            for kind in ("breakable", "unbreakable") for kpa in (500, 1000)}


def forces_of(ax):
    found = [c for c in ax.collections if c.get_gid() == "forces"]
    assert len(found) == 1
    return found[0]


def chains_of(ax):
    return next(c for c in ax.collections if c.get_gid() == "chains")


def test_parse_run_id_and_snapshot_choice():
    assert parse_run_id("breakable/sigma3_kPa~500/replicate~0") == ("breakable", 500.0, 0)
    assert parse_run_id("unbreakable/sigma3_kPa~1000/replicate~2") == ("unbreakable", 1000.0, 2)
    with pytest.raises(ValueError, match="run id"):
        parse_run_id("breakable/500/0")
    run = synthetic_run("breakable", 500, peak=1)
    assert peak_snapshot(run) == 1 and end_snapshot(run) == 2
    # Without a flagged peak: the snapshot where the records' q is largest (strain 0.01).
    unflagged = run.assign(snapshot_is_peak=("snapshot", np.zeros(3, dtype=np.int64)))
    assert peak_snapshot(unflagged) == 1
    shifted = unflagged.assign(deviatoric_stress=("record", [0.0, 1.0, 1.5, 1.8, 3.0]))
    assert peak_snapshot(shifted) == 2


def test_force_network_panels_share_one_force_scale(runs):
    runs_at = {kind: runs[f"{kind}/sigma3_kPa~500/replicate~0"]
               for kind in ("breakable", "unbreakable")}
    figure, stem, caption = force_network_figure(runs_at, 500.0, 45.0)
    assert stem == "force_network_sigma3_500kPa"
    panels = [ax for ax in figure.axes if any(c.get_gid() == "forces" for c in ax.collections)]
    assert len(panels) == 4  # (breakable, unbreakable) x (peak, end)
    largest = BASE_FORCE * CHAIN_FORCE * max(SCALE.values())  # unbreakable at the peak
    for ax in panels:
        forces = forces_of(ax)
        assert forces.norm.vmin == 0.0
        assert forces.norm.vmax == pytest.approx(largest)
        # Widths on the same scale: MAX_LINE_WIDTH at the largest force of the figure.
        widths = np.asarray(forces.get_linewidths())
        values = np.asarray(forces.get_array())
        strong = values > 0.2 * largest
        np.testing.assert_allclose(widths[strong], MAX_LINE_WIDTH * values[strong] / largest)
        # The middle column is one chain of five: four links.
        assert len(chains_of(ax).get_segments()) == 4
    titles = sorted(ax.get_title() for ax in panels)
    assert titles == ["breakable, end (axial strain 0.0200)",
                      "breakable, peak (axial strain 0.0100)",
                      "unbreakable, end (axial strain 0.0200)",
                      "unbreakable, peak (axial strain 0.0100)"]
    assert f"{largest:.3g}" in caption and "45 degrees" in caption
    # The colour bar spans the same range.
    colourbar = [ax for ax in figure.axes if ax not in panels]
    assert len(colourbar) == 1
    assert colourbar[0].get_ylim() == pytest.approx((0.0, largest))


def test_write_network_figures_writes_every_figure_with_captions(runs, tmp_path):
    config = load_config()
    written = write_network_figures(None, runs, tmp_path / "figures", config)
    assert [f.stem for f in written] == ["force_network_sigma3_500kPa",
                                         "force_network_sigma3_1000kPa",
                                         "force_chain_statistics", "fabric_anisotropy"]
    for figure in written:
        assert figure.caption.strip()
        assert [path.suffix for path in figure.paths] == [".png", ".svg"]
        for path in figure.paths:
            assert path.is_file() and path.stat().st_size > 1000
    # Breakable runs add the chain share of CIE failures to the chain statistics.
    assert "CIEs failed" in written[2].caption
    assert write_network_figures(None, {}, tmp_path / "none", config) == []


def test_chain_statistics_figure_draws_both_assemblies_per_pressure(runs, tmp_path,
                                                                     monkeypatch):
    import analysis.network_figures as module

    drawn = {}

    def capture(figure, out_dir, stem, caption=""):
        drawn[stem] = figure
        return module.FigureFile(stem=stem, caption=caption)

    monkeypatch.setattr(module, "save_figure", capture)
    write_network_figures(None, runs, tmp_path, load_config())
    chains = drawn["force_chain_statistics"]
    axes = [ax for ax in chains.axes if ax.lines]
    assert len(axes) == 4 * 2  # (three chain variables + failure share) x two pressures
    first = axes[0]  # number of chains at 500 kPa: one chain at every snapshot, both runs
    assert len(first.lines) == 2
    for line in first.lines:
        np.testing.assert_allclose(line.get_ydata(), [1, 1, 1])
        np.testing.assert_allclose(line.get_xdata(), [0.0, 0.01, 0.02])
    assert first.get_ylabel() == "number of force chains (1)"
    failure = [ax for ax in chains.axes if ax.get_ylabel().startswith("CIE failures")][0]
    share = failure.lines[0].get_ydata()
    # Snapshot 1: the one new failure is in a chain particle; snapshot 2: the new one is not.
    assert math.isnan(share[0]) and share[1] == 1.0 and share[2] == 0.0
