"""VTK export of run snapshots: what meshio reads back is what the run file holds."""

import meshio
import numpy as np
import pytest
import xarray as xr

from analysis.cli import main
from analysis.vtk_export import read_pvd, write_run_vtk

# Two unit-square elements side by side with their own nodes, joined by one CIE on x = 1 mm:
# face a = edge 1 -> 2 of element 0, face b = edge 7 -> 4 of element 1 (a0 = 1, a1 = 2, b1 = 7,
# b0 = 4).
REFERENCE = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [1, 0], [2, 0], [2, 1], [1, 1]]) * 1e-3
ELEMENTS = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
CIES = np.array([[1, 2, 7, 4]])
STRAINS = np.array([0.0, 0.01, 0.02, 0.02])
STEPS = np.array([0, 100, 200, 200])  # the last snapshot (the peak) repeats the state of step 200


def run_file(path, breakable=True, pressure=5e5):
    rng = np.random.default_rng(7)
    n_snap = STRAINS.size
    position = REFERENCE + rng.normal(0.0, 1e-6, (n_snap, *REFERENCE.shape))
    position[3] = position[2]
    data = {
        "node_reference_position": (("node", "xy"), REFERENCE),
        "element_nodes": (("element", "corner"), ELEMENTS),
        "element_particle": (("element",), np.array([0, 0]) if breakable else np.array([0, 1])),
        "axial_strain": (("record",), np.linspace(0.0, 0.02, 5)),
        "snapshot_step": (("snapshot",), STEPS),
        "node_position": (("snapshot", "node", "xy"), position),
        "element_stress": (("snapshot", "element", "component"),
                           rng.normal(1e6, 1e5, (n_snap, 2, 3))),
        "fragment_id": (("snapshot", "element"), np.array([[0, 0], [0, 0], [0, 1], [0, 1]])),
    }
    if breakable:
        data.update({
            "cie_nodes": (("cie", "corner"), CIES),
            "cie_particle": (("cie",), np.array([0])),
            "cie_damage": (("snapshot", "cie"), np.array([[0.0], [0.3], [1.0], [1.0]])),
            "cie_fracture_energy": (("snapshot", "cie"), np.array([[0.0], [1e-3], [2e-2],
                                                                   [2e-2]])),
        })
    ds = xr.Dataset(data, coords={"snapshot_axial_strain": ("snapshot", STRAINS)},
                    attrs={"assembly_kind": "breakable" if breakable else "unbreakable",
                           "confining_pressure": pressure, "replicate": 0})
    ds.to_netcdf(path, engine="netcdf4")
    return ds


def test_breakable_snapshots_read_back(tmp_path):
    ds = run_file(tmp_path / "replicate~0.nc")
    written = write_run_vtk(tmp_path / "replicate~0.nc", tmp_path / "vtk")
    stem = "breakable_sigma3_kPa~500_replicate~0"
    names = [path.name for path in written]
    assert names == [f"{stem}_{kind}_{k}.vtu" for k in range(4) for kind in ("elements", "cies")] \
        + [f"{stem}_elements.pvd", f"{stem}_cies.pvd"]
    for k in range(4):
        elements = meshio.read(tmp_path / "vtk" / f"{stem}_elements_{k}.vtu")
        np.testing.assert_array_equal(elements.points[:, :2], ds.node_position.values[k])
        np.testing.assert_array_equal(elements.points[:, 2], 0.0)
        assert [block.type for block in elements.cells] == ["quad"]
        np.testing.assert_array_equal(elements.cells[0].data, ELEMENTS)
        np.testing.assert_array_equal(elements.cell_data["element_stress"][0],
                                      ds.element_stress.values[k])
        np.testing.assert_array_equal(elements.cell_data["particle_id"][0], [0, 0])
        np.testing.assert_array_equal(elements.cell_data["fragment_id"][0],
                                      ds.fragment_id.values[k])
        cies = meshio.read(tmp_path / "vtk" / f"{stem}_cies_{k}.vtu")
        np.testing.assert_array_equal(cies.points[:, :2], ds.node_position.values[k])
        assert [block.type for block in cies.cells] == ["line"]
        np.testing.assert_array_equal(cies.cells[0].data, [[1, 2]])  # face a: a0 -> a1
        np.testing.assert_array_equal(cies.cell_data["cie_damage"][0], ds.cie_damage.values[k])
        np.testing.assert_array_equal(cies.cell_data["cie_fracture_energy"][0],
                                      ds.cie_fracture_energy.values[k])
    # the time series lists each state once, at its axial strain, in snapshot order
    for kind in ("elements", "cies"):
        series = read_pvd(tmp_path / "vtk" / f"{stem}_{kind}.pvd")
        assert [t for t, _ in series] == [0.0, 0.01, 0.02]
        assert [p.name for _, p in series] == [f"{stem}_{kind}_{k}.vtu" for k in range(3)]
        assert all(p.exists() for _, p in series)


def test_unbreakable_run_has_no_cie_files_and_cli(tmp_path, capsys):
    run_file(tmp_path / "run.nc", breakable=False, pressure=1e6)
    assert main(["vtk", str(tmp_path / "run.nc"), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out.split()
    stem = "unbreakable_sigma3_kPa~1000_replicate~0"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        [f"{stem}_elements_{k}.vtu" for k in range(4)] + [f"{stem}_elements.pvd"])
    assert len(printed) == 5
    elements = meshio.read(tmp_path / "out" / f"{stem}_elements_2.vtu")
    np.testing.assert_array_equal(elements.cell_data["particle_id"][0], [0, 1])


def test_files_without_snapshots_are_refused(tmp_path, capsys):
    ds = run_file(tmp_path / "run.nc")
    ds.drop_vars("fragment_id").to_netcdf(tmp_path / "no_fragments.nc", engine="netcdf4")
    with pytest.raises(ValueError, match="fragment_id"):
        write_run_vtk(tmp_path / "no_fragments.nc", tmp_path / "out")
    assert main(["vtk", str(tmp_path / "no_fragments.nc"), "--out", str(tmp_path / "o")]) == 1
    assert "fragment_id" in capsys.readouterr().err
