"""Tests of the assembly figures (analysis.assembly_figures) and ``python -m analysis``."""

import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from matplotlib.collections import PolyCollection

from analysis.assembly_figures import (central_particle, plot_assembly, plot_cie_insertion,
                                       write_assembly_figures)
from analysis.cli import main
from fdem_core import combine_meshes, mesh_disc, regular_polygon
from fdem_core.assembly_io import AssemblyData, pair_assemblies, write_assembly

ROOT = Path(__file__).resolve().parents[1]
# A 3 x 2 arrangement of discs in a 0.09 m x 0.06 m box. The box centre (0.045, 0.03) lies
# between the rows; particle 1 (middle of the bottom row, 0.0135 m away) is nearer than
# particle 4 (0.016 m away).
CENTRES = np.array([[0.015, 0.016], [0.045, 0.0165], [0.075, 0.015],
                    [0.015, 0.045], [0.045, 0.046], [0.075, 0.045]])
DIAMETER = 0.024


def make_assembly():
    parts, polygons = [], []
    for index, centre in enumerate(CENTRES):
        nodes, quads = mesh_disc(DIAMETER, 0.006, seed=index)
        parts.append((nodes + centre, quads))
        polygons.append(regular_polygon(DIAMETER, 10) + centre)
    return AssemblyData(
        mesh=combine_meshes(parts), box=[0.0, 0.0, 0.09, 0.06], void_ratio=0.55,
        particle_diameter=np.full(len(CENTRES), DIAMETER), polygons=polygons, kind="compacted",
        seed=7)


@pytest.fixture(scope="module")
def assemblies(tmp_path_factory):
    folder = tmp_path_factory.mktemp("assemblies")
    breakable, unbreakable = pair_assemblies(make_assembly())
    paths = {"breakable": folder / "breakable.nc", "unbreakable": folder / "unbreakable.nc"}
    write_assembly(paths["breakable"], breakable, command="test")
    write_assembly(paths["unbreakable"], unbreakable, command="test")
    return {"breakable": breakable, "unbreakable": unbreakable, "paths": paths}


def collection(ax, gid):
    found = [c for c in ax.collections if c.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def internal_edge_count(mesh, particle):
    uses = Counter()
    for element in np.flatnonzero(mesh.element_body == particle):
        quad = mesh.element_nodes[element].tolist()
        for k in range(4):
            a, b = quad[k], quad[(k + 1) % 4]
            uses[(min(a, b), max(a, b))] += 1
    return sum(1 for count in uses.values() if count == 2)


def test_plot_assembly_draws_one_patch_per_element(assemblies):
    for kind in ("unbreakable", "breakable"):
        data = assemblies[kind]
        ax = plot_assembly(data)
        elements = collection(ax, "elements")
        assert isinstance(elements, PolyCollection)
        assert len(elements.get_paths()) == data.mesh.n_elements
        colours = elements.get_facecolors()
        assert len(colours) == data.mesh.n_elements
        # Colours follow the particles: one colour per particle here, different between them.
        body = data.mesh.element_body
        for particle in range(data.n_particles):
            assert len(np.unique(colours[body == particle], axis=0)) == 1
        assert len(np.unique(colours, axis=0)) == data.n_particles
        # The first path of the collection is element 0 as stored.
        np.testing.assert_allclose(elements.get_paths()[0].vertices[:4],
                                   data.mesh.reference_position[data.mesh.element_nodes[0]])
        box = [p for p in ax.patches if p.get_gid() == "box"][0]
        assert (box.get_x(), box.get_y(), box.get_width(), box.get_height()) == pytest.approx(
            (0.0, 0.0, 0.09, 0.06))
        assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
        assert ax.get_aspect() == 1.0
        # Outlines: each disc boundary once, and the same for both twins.
        outlines = collection(ax, "particle_outlines")
        n_boundary = 4 * data.mesh.n_elements - 2 * (
            sum(internal_edge_count(assemblies["unbreakable"].mesh, p)
                for p in range(data.n_particles)))
        assert len(outlines.get_segments()) == n_boundary


def test_plot_assembly_takes_labels_from_the_dataset(assemblies):
    with xr.open_dataset(assemblies["paths"]["unbreakable"]) as ds:
        ds = ds.load()
    ds["node_reference_position"].attrs["units"] = "metre"
    ax = plot_assembly(ds)
    assert ax.get_xlabel() == "x (metre)" and ax.get_ylabel() == "y (metre)"
    ax = plot_assembly(assemblies["paths"]["unbreakable"])
    assert ax.get_xlabel() == "x (m)"


def test_cie_figure_draws_one_quad_per_cie_of_the_particle(assemblies):
    breakable = assemblies["breakable"]
    mesh = breakable.mesh
    assert central_particle(breakable) == 1  # nearest (0.045, 0.03), see CENTRES
    for particle in (None, 4):
        ax = plot_cie_insertion(breakable, particle=particle, explode=0.2)
        chosen = 1 if particle is None else particle
        expected_cie = internal_edge_count(assemblies["unbreakable"].mesh, chosen)
        assert expected_cie > 0
        cies = collection(ax, "cies")
        assert isinstance(cies, PolyCollection)
        assert len(cies.get_paths()) == expected_cie == int(np.sum(mesh.cie_body == chosen))
        elements = collection(ax, "elements")
        assert len(elements.get_paths()) == int(np.sum(mesh.element_body == chosen))
        # Exploded: every CIE quad has opened to a strip of positive width.
        for path in cies.get_paths():
            a0, a1, b1, b0 = path.vertices[:4]
            assert np.linalg.norm(a0 - b0) > 0.0 and np.linalg.norm(a1 - b1) > 0.0
    # Not exploded: the CIEs have zero thickness (faces coincide).
    ax = plot_cie_insertion(breakable, particle=1, explode=0.0)
    for path in collection(ax, "cies").get_paths():
        a0, a1, b1, b0 = path.vertices[:4]
        np.testing.assert_array_equal(a0, b0)
        np.testing.assert_array_equal(a1, b1)


def test_cie_figure_refuses_bad_input(assemblies):
    with pytest.raises(ValueError, match="breakable"):
        plot_cie_insertion(assemblies["unbreakable"])
    with pytest.raises(ValueError, match="explode"):
        plot_cie_insertion(assemblies["breakable"], explode=1.0)
    with pytest.raises(ValueError, match="particle"):
        plot_cie_insertion(assemblies["breakable"], particle=6)


@pytest.mark.parametrize("with_breakable", [False, True])
def test_write_assembly_figures_makes_png_and_svg(tmp_path, assemblies, with_breakable):
    paths = assemblies["paths"]
    written = write_assembly_figures(
        paths["unbreakable"], tmp_path / "figures",
        breakable_path=paths["breakable"] if with_breakable else None, dpi=80)
    names = [p.name for p in written]
    assert names == ["assembly_mesh.png", "assembly_mesh.svg", "cie_insertion.png",
                     "cie_insertion.svg"]
    for path in written:
        content = path.read_bytes()
        assert len(content) > 1000
        if path.suffix == ".png":
            assert content.startswith(b"\x89PNG")
        else:
            assert b"<svg" in content[:2000]
    # Nothing else (no temporary files) is left in the folder.
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(names)


def test_command_line(tmp_path, assemblies):
    out = tmp_path / "cli"
    assert main(["assembly-figures", "--assembly", str(assemblies["paths"]["breakable"]),
                 "--out", str(out), "--dpi", "60"]) == 0
    assert (out / "assembly_mesh.png").stat().st_size > 0
    assert (out / "cie_insertion.svg").stat().st_size > 0
    missing = tmp_path / "missing.nc"
    assert main(["assembly-figures", "--assembly", str(missing), "--out", str(out)]) == 1
    listing = subprocess.run([sys.executable, "-m", "analysis", "--help"], cwd=ROOT,
                             capture_output=True, text=True, check=True)
    assert "assembly-figures" in listing.stdout
