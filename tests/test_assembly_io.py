"""Tests of assembly files (fdem_core.assembly_io), pairing and provenance.

Round trips compare raw bytes, so "identical" means bit for bit. Internal edges are counted with a
plain Python dictionary, independently of fdem_core.mesh.
"""

import re
from collections import Counter
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from fdem_core import combine_meshes, insert_cohesive_elements, mesh_disc, regular_polygon
from fdem_core import provenance
from fdem_core.assembly_io import (AssemblyData, assembly_dataset, pair_assemblies, read_assembly,
                                   write_assembly)
from fdem_core.config import load_config

MESH_FIELDS = ("reference_position", "element_nodes", "element_body", "cie_nodes",
               "cie_elements", "cie_edges", "node_origin")
# Centres (m) and diameters (m) of a small assembly of discs that do not touch.
CENTRES = np.array([[0.012, 0.011], [0.037, 0.013], [0.013, 0.036], [0.036, 0.038]])
DIAMETERS = np.array([0.020, 0.018, 0.017, 0.021])


def make_compacted(seed=3):
    parts, polygons = [], []
    for index, (centre, diameter) in enumerate(zip(CENTRES, DIAMETERS)):
        nodes, quads = mesh_disc(diameter, 0.006, seed=index)
        parts.append((nodes + centre, quads))
        polygons.append(regular_polygon(diameter, 8) + centre)
    mesh = combine_meshes(parts)
    config = load_config(overrides={"assembly.seed": seed, "biaxial.confining_pressures": [5e5]})
    return AssemblyData(
        mesh=mesh, box=[0.0, 0.0, 0.05, 0.05], void_ratio=0.4123456789, particle_diameter=DIAMETERS,
        polygons=polygons, kind="compacted", seed=seed, replicate=2, config=config,
        attrs={"quality_min_angle": 31.5, "generator": "test discs"},
    )


@pytest.fixture(scope="module")
def compacted():
    return make_compacted()


@pytest.fixture(scope="module")
def pair(compacted):
    return pair_assemblies(compacted)


def same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def internal_edges(mesh):
    """Edges shared by two elements of the same body, as a set of (body, lo, hi)."""
    uses = Counter()
    for element, quad in enumerate(mesh.element_nodes.tolist()):
        body = int(mesh.element_body[element])
        for k in range(4):
            a, b = quad[k], quad[(k + 1) % 4]
            uses[(body, min(a, b), max(a, b))] += 1
    assert max(uses.values()) <= 2
    return {edge for edge, count in uses.items() if count == 2}


# --------------------------------------------------------------------------------------------
# Round trip and layout
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["breakable", "unbreakable", "compacted"])
def test_round_trip_is_bit_identical(tmp_path, compacted, pair, which):
    data = {"breakable": pair[0], "unbreakable": pair[1], "compacted": compacted}[which]
    path = write_assembly(tmp_path / f"{which}.nc", data, data.config, command=["prog", "x"])
    back = read_assembly(path)
    for name in MESH_FIELDS:
        assert same_bits(getattr(back.mesh, name), getattr(data.mesh, name)), name
    assert back.mesh.n_cie == data.mesh.n_cie
    assert (back.mesh.n_cie > 0) == (which == "breakable")
    assert same_bits(back.box, data.box)
    assert same_bits(back.particle_diameter, data.particle_diameter)
    assert back.void_ratio == data.void_ratio
    assert len(back.polygons) == len(data.polygons)
    for got, expected in zip(back.polygons, data.polygons):
        assert same_bits(got, expected)
    assert (back.kind, back.seed, back.replicate) == (which, 3, 2)
    assert back.config == data.config
    assert back.attrs["quality_min_angle"] == 31.5
    assert back.attrs["generator"] == "test discs"


def test_layout_units_long_names_and_global_attributes(tmp_path, pair):
    breakable = pair[0]
    config = breakable.config
    path = write_assembly(tmp_path / "b.nc", breakable, config,
                          command=["python", "-m", "fdem_core", "pair", "--out", "b.nc"])
    with xr.open_dataset(path) as ds:
        expected_dims = {
            "node_reference_position": ("node", "xy"), "element_nodes": ("element", "corner"),
            "element_particle": ("element",), "node_origin": ("node",),
            "cie_nodes": ("cie", "corner"), "cie_particle": ("cie",),
            "cie_elements": ("cie", "face"), "cie_edges": ("cie", "face"),
            "particle_diameter": ("particle",), "particle_area": ("particle",),
            "particle_vertex_count": ("particle",), "particle_vertex_x": ("vertex",),
            "particle_vertex_y": ("vertex",), "box": ("box_side",), "void_ratio": (),
        }
        assert {name: ds[name].dims for name in ds.data_vars} == expected_dims
        for name in ds.data_vars:
            assert ds[name].attrs.get("units"), name
            assert ds[name].attrs.get("long_name"), name
        for name in ds.coords:
            assert ds[name].attrs.get("long_name"), name
        assert ds["node_reference_position"].units == "m"
        assert ds["particle_area"].units == "m2"
        assert ds["void_ratio"].units == "1"
        assert list(ds["xy"].values) == ["x", "y"]
        assert list(ds["corner"].values) == [0, 1, 2, 3]
        assert list(ds["box_side"].values) == ["x_min", "y_min", "x_max", "y_max"]
        assert ds["particle_vertex_count"].attrs["sample_dimension"] == "vertex"
        assert int(ds["particle_vertex_count"].sum()) == ds.sizes["vertex"]
        np.testing.assert_array_equal(ds["cie_particle"].values, breakable.mesh.cie_body)

        attrs = ds.attrs
        assert attrs["Conventions"] == "CF-1.10"
        assert attrs["title"]
        assert re.fullmatch(r"fdem-lab 0\.1\.0 \(git ([0-9a-f]{4,}(-dirty)?|unknown)\)",
                            attrs["source"])
        assert attrs["software_version"] == attrs["source"]
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ python -m fdem_core pair --out b.nc",
                            attrs["history"])
        assert attrs["assembly_kind"] == "breakable"
        assert int(attrs["seed"]) == 3 and int(attrs["replicate"]) == 2
        assert "institution" not in attrs
        # The configuration attribute is YAML that load_config reads back unchanged.
        yaml_file = tmp_path / "config.yaml"
        yaml_file.write_text(attrs["configuration"])
        assert load_config(yaml_file) == config

    with netCDF4.Dataset(path) as nc:
        for name in ("node_reference_position", "element_nodes", "cie_nodes"):
            filters = nc[name].filters()
            assert filters["zlib"] and filters["shuffle"], name
        for name in ("element_nodes", "element_particle", "node_origin", "cie_nodes",
                     "particle_vertex_count"):
            assert nc[name].dtype == np.int64, name


def test_particle_area_is_the_mesh_area(tmp_path, compacted):
    ds = assembly_dataset(compacted)
    mesh = compacted.mesh
    expected = np.zeros(mesh.n_bodies)
    for quad, body in zip(mesh.element_nodes, mesh.element_body):
        x, y = mesh.reference_position[quad].T
        expected[body] += 0.5 * sum(x[k] * y[(k + 1) % 4] - x[(k + 1) % 4] * y[k]
                                    for k in range(4))
    np.testing.assert_allclose(ds["particle_area"].values, expected, rtol=1e-13)
    # The discs are regular polygons: their areas are known (to the mesher's round-off).
    for diameter, area in zip(DIAMETERS, ds["particle_area"].values):
        assert area < np.pi * diameter**2 / 4
        assert area > 0.8 * np.pi * diameter**2 / 4


def test_history_is_kept_when_a_file_is_rewritten(tmp_path, compacted):
    first = write_assembly(tmp_path / "c.nc", compacted, command="first command")
    back = read_assembly(first)
    second = read_assembly(write_assembly(tmp_path / "d.nc", back, command="second command"))
    lines = second.attrs["history"].splitlines()
    assert len(lines) == 2
    assert lines[0].endswith(" second command") and lines[1].endswith(" first command")


def test_write_goes_through_a_temporary_file(tmp_path, compacted, monkeypatch):
    write_assembly(tmp_path / "ok.nc", compacted)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.nc"]

    def broken(self, *args, **kwargs):
        Path(args[0]).write_bytes(b"half a file")
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    with pytest.raises(OSError, match="disk full"):
        write_assembly(tmp_path / "killed.nc", compacted)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.nc"]


# --------------------------------------------------------------------------------------------
# Pairing
# --------------------------------------------------------------------------------------------


def test_pair_is_geometrically_identical(compacted, pair):
    breakable, unbreakable = pair
    assert (breakable.kind, unbreakable.kind) == ("breakable", "unbreakable")
    shapes_b = breakable.mesh.reference_position[breakable.mesh.element_nodes]
    shapes_u = unbreakable.mesh.reference_position[unbreakable.mesh.element_nodes]
    assert shapes_b.shape == shapes_u.shape
    assert np.max(np.abs(shapes_b - shapes_u)) <= 1e-12
    np.testing.assert_array_equal(breakable.mesh.element_body, unbreakable.mesh.element_body)
    np.testing.assert_allclose(breakable.particle_area, unbreakable.particle_area, rtol=0,
                               atol=1e-18)
    assert breakable.void_ratio == unbreakable.void_ratio == compacted.void_ratio
    for twin in pair:
        assert same_bits(twin.box, compacted.box)
        assert same_bits(twin.particle_diameter, compacted.particle_diameter)
        assert all(same_bits(a, b) for a, b in zip(twin.polygons, compacted.polygons))
        assert (twin.seed, twin.replicate, twin.config) == (3, 2, compacted.config)
    # The unbreakable copy is the compacted mesh as it is, in arrays of its own.
    for name in MESH_FIELDS:
        assert same_bits(getattr(unbreakable.mesh, name), getattr(compacted.mesh, name))
        assert not np.shares_memory(getattr(unbreakable.mesh, name), getattr(compacted.mesh, name))
    assert unbreakable.mesh.n_cie == 0


def test_breakable_has_one_cie_per_internal_edge(compacted, pair):
    breakable = pair[0]
    mesh = breakable.mesh
    internal = internal_edges(compacted.mesh)
    assert len(internal) > 0
    assert mesh.n_cie == len(internal)
    # Every CIE sits on a distinct internal edge of the unbreakable mesh, in its own particle.
    origin = mesh.node_origin[mesh.cie_nodes]  # (n_cie, 4): a0 a1 b1 b0
    keys = {(int(body), int(min(a0, a1)), int(max(a0, a1)))
            for body, (a0, a1, _, _) in zip(mesh.cie_body, origin)}
    assert keys == internal
    np.testing.assert_array_equal(origin[:, 0], origin[:, 3])
    np.testing.assert_array_equal(origin[:, 1], origin[:, 2])
    # Zero thickness at the start: the twin faces coincide exactly.
    position = mesh.reference_position[mesh.cie_nodes]
    assert np.array_equal(position[:, 0], position[:, 3])
    assert np.array_equal(position[:, 1], position[:, 2])
    # Every element has its own nodes.
    assert len(np.unique(mesh.element_nodes)) == 4 * mesh.n_elements


def test_pair_refuses_a_breakable_assembly(pair):
    with pytest.raises(ValueError, match="already breakable"):
        pair_assemblies(pair[0])


# --------------------------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------------------------


def test_read_refuses_a_netcdf_that_is_not_an_assembly(tmp_path):
    path = tmp_path / "random.nc"
    xr.Dataset({"temperature": ("t", np.random.default_rng(0).random(5))}).to_netcdf(path)
    with pytest.raises(ValueError) as info:
        read_assembly(path)
    message = str(info.value)
    assert str(path) in message
    assert "not an assembly file" in message
    assert "node_reference_position" in message and "element_nodes" in message
    assert "assembly_kind" in message


def test_read_refuses_a_text_file_and_a_missing_file(tmp_path):
    text = tmp_path / "notes.nc"
    text.write_text("this is not netCDF\n")
    with pytest.raises(ValueError, match=re.escape(str(text)) + ".*not a netCDF file"):
        read_assembly(text)
    missing = tmp_path / "missing.nc"
    with pytest.raises(FileNotFoundError, match=re.escape(str(missing))):
        read_assembly(missing)


def test_read_names_the_missing_or_malformed_variable(tmp_path, pair):
    ds = assembly_dataset(pair[0])
    without = tmp_path / "without_area.nc"
    ds.drop_vars("particle_area").to_netcdf(without)
    with pytest.raises(ValueError, match=re.escape(str(without)) + ".*missing variable "
                       "particle_area"):
        read_assembly(without)
    # A breakable file must carry its CIEs.
    no_cie = tmp_path / "no_cie.nc"
    ds.drop_vars(["cie_nodes", "cie_edges"]).to_netcdf(no_cie)
    with pytest.raises(ValueError, match="missing variables cie_nodes, cie_edges"):
        read_assembly(no_cie)
    swapped = tmp_path / "swapped.nc"
    bad = ds.copy()
    bad["element_nodes"] = bad["element_nodes"].transpose()
    bad.to_netcdf(swapped)
    with pytest.raises(ValueError, match="'element_nodes' has dimensions"):
        read_assembly(swapped)
    out_of_range = tmp_path / "out_of_range.nc"
    bad = ds.copy()
    bad["element_nodes"] = bad["element_nodes"] + ds.sizes["node"]
    bad.to_netcdf(out_of_range)
    with pytest.raises(ValueError, match=re.escape(str(out_of_range)) + ".*element_nodes"):
        read_assembly(out_of_range)


def test_assembly_data_checks_its_fields(compacted):
    fields = dict(mesh=compacted.mesh, box=compacted.box, void_ratio=0.3,
                  particle_diameter=compacted.particle_diameter, polygons=compacted.polygons,
                  kind="compacted", seed=1)
    AssemblyData(**fields)
    with pytest.raises(ValueError, match="particle_diameter"):
        AssemblyData(**{**fields, "particle_diameter": compacted.particle_diameter[:-1]})
    with pytest.raises(ValueError, match="polygons"):
        AssemblyData(**{**fields, "polygons": compacted.polygons[:-1]})
    with pytest.raises(ValueError, match="kind"):
        AssemblyData(**{**fields, "kind": "dense"})
    with pytest.raises(ValueError, match="box"):
        AssemblyData(**{**fields, "box": [0.0, 0.0, -1.0, 1.0]})
    with pytest.raises(ValueError, match="cohesive"):
        AssemblyData(**{**fields, "mesh": insert_cohesive_elements(compacted.mesh)})
    with pytest.raises(TypeError, match="seed"):
        AssemblyData(**{**fields, "seed": 1.5})


# --------------------------------------------------------------------------------------------
# Provenance
# --------------------------------------------------------------------------------------------


def test_software_version_and_history_line(monkeypatch):
    assert re.fullmatch(r"fdem-lab 0\.1\.0 \(git ([0-9a-f]{4,}(-dirty)?|unknown)\)",
                        provenance.software_version())
    monkeypatch.setattr(provenance, "_git", lambda *args: None)
    assert provenance.software_version() == "fdem-lab 0.1.0 (git unknown)"
    answers = {"rev-parse": "abc1234", "status": " M fdem_core/mesh.py"}
    monkeypatch.setattr(provenance, "_git", lambda *args: answers[args[0]])
    assert provenance.software_version() == "fdem-lab 0.1.0 (git abc1234-dirty)"
    answers["status"] = ""
    assert provenance.software_version() == "fdem-lab 0.1.0 (git abc1234)"

    line = provenance.history_line(["/x/fdem_core/__main__.py", "pair", "--out", "a b.nc"])
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ python -m fdem_core pair --out 'a b.nc'",
                        line)


def test_cf_global_attributes_without_configuration():
    attrs = provenance.cf_global_attributes("a title", None, command="cmd")
    assert set(attrs) == {"Conventions", "title", "source", "history", "software_version"}
    with pytest.raises(ValueError, match="title"):
        provenance.cf_global_attributes("", None)
