"""analysis.combine on synthetic run files: the common grid, runs that end a hair short of the
final strain or stop early, the summary table, and files that are not runs."""

import numpy as np
import pytest
import xarray as xr

from analysis.combine import combine_runs
from fdem_core.config import load_config

CONFIG = load_config(overrides={"biaxial.final_axial_strain": 0.02,
                                "biaxial.snapshot_axial_strains": [0.0, 0.02],
                                "analysis.axial_strain_step": 0.005,
                                "analysis.residual_window": 0.005,
                                "analysis.dilatancy_window": 0.005})


def run_file(path, kind, pressure, last_strain, n_cie=4, quasi_static=None):
    """Two unit-square grains of one quad each; q rises linearly with axial strain.

    ``quasi_static``: (flag, median kinetic ratio, median unbalanced ratio) for the file's
    attributes, as run_biaxial writes them; None leaves them out (an older run file).
    """
    strain = np.linspace(0.0, last_strain, 41)
    q = 1e8 * strain
    records = {"axial_strain": strain, "deviatoric_stress": q, "sigma_3": np.full(41, pressure),
               "mobilized_friction_angle": np.degrees(np.arcsin(q / (q + 2 * pressure))),
               "volumetric_strain": -0.1 * strain, "void_ratio": 0.2 + strain,
               "broken_cie": np.round(strain * 100)}
    ds = xr.Dataset({name: ("record", values, {"units": "1", "long_name": name})
                     for name, values in records.items()})
    # two grains of two unit quads each; at the end grain 0 has split into its two quads
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    ds["node_reference_position"] = (("node", "xy"), np.vstack(
        [corners + (2.5 * k, 0) for k in range(4)]) * 1e-3)
    ds["element_nodes"] = (("element", "corner"), np.arange(16).reshape(4, 4))
    ds["element_particle"] = ("element", np.array([0, 0, 1, 1]))
    ds["snapshot_step"] = ("snapshot", np.array([0, 100]))
    ds["fragment_id"] = (("snapshot", "element"), np.array([[0, 0, 1, 1], [0, 2, 1, 1]]))
    if n_cie:
        ds["cie_particle"] = ("cie", np.zeros(n_cie, dtype=int))
    ds.attrs.update(assembly_kind=kind, confining_pressure=pressure, replicate=0)
    if quasi_static is not None:
        ds.attrs.update(dict(zip(("quasi_static", "median_kinetic_energy_ratio",
                                  "median_unbalanced_force_ratio"), quasi_static)))
    ds.to_netcdf(path)
    return path


def test_runs_on_one_grid_with_their_summaries(tmp_path):
    paths = [run_file(tmp_path / "b1.nc", "breakable", 1e6, 0.02 * (1 - 1e-6)),
             run_file(tmp_path / "u1.nc", "unbreakable", 1e6, 0.02, n_cie=0),
             run_file(tmp_path / "b2.nc", "breakable", 2e6, 0.012)]  # stopped early
    ds, table = combine_runs(paths, CONFIG)
    np.testing.assert_allclose(ds.axial_strain, [0, 0.005, 0.01, 0.015, 0.02])
    q = ds.deviatoric_stress.sel(replicate=0)
    # a run that ends a hair short of the final strain covers the whole grid
    np.testing.assert_allclose(q.sel(assembly="breakable", confining_pressure=1e6),
                               1e8 * ds.axial_strain, rtol=1e-5)
    # one that stopped early is NaN past its end; the missing (unbreakable, 2 MPa) run is NaN
    early = q.sel(assembly="breakable", confining_pressure=2e6).values
    assert np.isfinite(early[:3]).all() and np.isnan(early[3:]).all()
    assert np.isnan(q.sel(assembly="unbreakable", confining_pressure=2e6)).all()
    assert ds.run_file.sel(assembly="unbreakable", confining_pressure=2e6).item() == ""
    # summaries come from each run's own records: the peak of q = 1e8 eps_a, ending at 0.012,
    # is its mean over the last analysis.peak_window
    peak = ds.peak_deviatoric_stress.sel(replicate=0)
    window = CONFIG["analysis"]["peak_window"]
    assert window > 0
    assert peak.sel(assembly="breakable", confining_pressure=2e6) == pytest.approx(
        1e8 * (0.012 - 0.5 * window))
    assert ds.final_broken_cie_fraction.sel(assembly="unbreakable", confining_pressure=1e6) == 0
    assert len(table) == 3 and set(table.assembly) == {"breakable", "unbreakable"}
    # one of the two equal grains (half the area) went from size d to d / sqrt(2), the finest
    # size (one quad): Bp = log10(sqrt 2), Bt = 0.5 x log10(sqrt 2) -> Br = 0.5
    assert ds.relative_breakage.sel(assembly="breakable", confining_pressure=1e6,
                                    replicate=0) == pytest.approx(0.5)


def test_two_runs_of_one_cell_and_foreign_files_are_refused(tmp_path):
    first = run_file(tmp_path / "a.nc", "breakable", 1e6, 0.02)
    second = run_file(tmp_path / "b.nc", "breakable", 1e6, 0.02)
    with pytest.raises(ValueError, match="a second run"):
        combine_runs([first, second], CONFIG)
    xr.Dataset({"x": ("record", [1.0])}).to_netcdf(tmp_path / "other.nc")
    with pytest.raises(ValueError, match="not a biaxial run file"):
        combine_runs([tmp_path / "other.nc"], CONFIG)
    with pytest.raises(ValueError, match="no run files"):
        combine_runs([], CONFIG)


def test_the_quasi_static_check_of_each_run_is_carried_into_dataset_and_table(tmp_path):
    paths = [run_file(tmp_path / "slow.nc", "breakable", 1e6, 0.02,
                      quasi_static=(1, 0.05, 2e-3)),
             run_file(tmp_path / "fast.nc", "unbreakable", 1e6, 0.02, n_cie=0,
                      quasi_static=(0, 3.0, 4e-2)),
             run_file(tmp_path / "old.nc", "breakable", 2e6, 0.02)]  # written without it
    ds, table = combine_runs(paths, CONFIG)
    flag = ds.quasi_static.sel(replicate=0)
    assert flag.sel(assembly="breakable", confining_pressure=1e6) == 1
    assert flag.sel(assembly="unbreakable", confining_pressure=1e6) == 0
    assert np.isnan(flag.sel(assembly="breakable", confining_pressure=2e6))
    assert ds.median_kinetic_energy_ratio.sel(assembly="unbreakable", confining_pressure=1e6,
                                              replicate=0) == pytest.approx(3.0)
    assert ds.quasi_static.attrs["units"] == "1" and ds.quasi_static.attrs["long_name"]
    rows = table.set_index("run_file")
    assert rows.loc[str(paths[0]), "quasi_static"] == 1
    assert rows.loc[str(paths[1]), "quasi_static"] == 0
    assert rows.loc[str(paths[1]), "median_unbalanced_force_ratio"] == pytest.approx(4e-2)
    assert np.isnan(rows.loc[str(paths[2]), "quasi_static"])
    # users filter on it
    assert list(table[table.quasi_static == 1].run_file) == [str(paths[0])]
    # the residual state of q = 1e8 eps_a with eps_v = -0.1 eps_a (psi = 2.7 degree) is reached
    assert (table.residual_reached == 1).all()
