"""The single-particle crushing test (fdem_core.crushing, ``python -m fdem_core crush``).

Coarse discs of d = 15 mm (8 elements per diameter, 45 quads, 79 CIEs), loaded to 0.15 mm of
platen travel: every run below passes its peak and splits, in about a second each.
"""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from fdem_core.assembly_io import read_assembly, write_assembly
from fdem_core.assembly_pipeline import assemble
from fdem_core.cli import main
from fdem_core.config import load_config
from fdem_core.crushing import crushing_dataset, crushing_particle, run_crushing
from fdem_core.demo import crush_disc
from fdem_core.meshing import regular_polygon
from fdem_core.run_file import RECORD_VARIABLES

ROOT = Path(__file__).resolve().parents[1]

# The records a crushing run file must hold (issue 4).
RECORDS = ("step", "time", "platen_displacement", "platen_force", "broken_cie",
           "broken_cie_tensile", "broken_cie_shear", "n_fragments", "external_work",
           "strain_energy", "cohesive_energy", "contact_energy", "fracture_energy",
           "friction_energy", "damping_energy", "kinetic_energy", "energy_balance_error",
           "kinetic_energy_ratio")

DISC = {"crushing": {"shape": "disc", "diameter": 0.015, "elements_per_diameter": 8,
                     "final_displacement": 1.5e-4}}
STRENGTHS = (2.5e6, 5e6, 10e6)
TINY_ASSEMBLY = {"assembly": {"width": 0.045, "height": 0.045, "gradation": None,
                              "n_particles": 9, "elements_per_diameter": 4}}


def _disc_config(tensile_strength):
    # The cohesion moves with T in the project's ratio c = 3 T (DESIGN §9): with c held at
    # 15 MPa the peak of these coarse discs is set by shear failure under the platens (c and
    # phi), not by T, and barely moves with T.
    return load_config(overrides={**DISC, "cohesive": {"tensile_strength": tensile_strength,
                                                       "cohesion": 3.0 * tensile_strength}})


@pytest.fixture(scope="module")
def strength_series():
    """Three discs of rising CIE strength: {T: (config, CrushingResult)}."""
    out = {}
    for strength in STRENGTHS:
        config = _disc_config(strength)
        out[strength] = (config, run_crushing(config, crushing_particle(config)))
    return out


@pytest.fixture(scope="module")
def disc_run(tmp_path_factory):
    """The T = 5 MPa disc through the command line, as a user runs it: (file, stdout)."""
    folder = tmp_path_factory.mktemp("crush")
    (folder / "disc.yaml").write_text(yaml.safe_dump(
        {**DISC, "cohesive": {"tensile_strength": 5e6, "cohesion": 1.5e7}}))
    # this checkout's package, whatever is installed
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    done = subprocess.run([sys.executable, "-m", "fdem_core", "crush", "--config", "disc.yaml",
                           "--out", "disc.nc"], cwd=folder, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, (done.stdout, done.stderr)
    with xr.open_dataset(folder / "disc.nc") as ds:
        ds.load()
    assert sorted(p.name for p in folder.iterdir()) == ["disc.nc", "disc.yaml"]  # no temporary
    return ds, done.stdout


def test_run_file_has_every_record_with_units_and_long_name(disc_run):
    ds, _ = disc_run
    config = load_config(overrides=DISC)
    for name in RECORDS:
        assert ds[name].dims == ("record",), name
        units, long_name = RECORD_VARIABLES[name]
        assert ds[name].attrs["units"] == units and ds[name].attrs["long_name"] == long_name
    step = ds.step.values
    every = config["solver"]["record_every"]
    final = config["crushing"]["final_displacement"]
    speed, dt = ds.attrs["platen_speed"], ds.attrs["time_step"]
    assert speed == pytest.approx(config["crushing"]["inertial_number"]
                                  * math.sqrt(5e6 / config["material"]["density"]), rel=1e-12)
    # step 0, every record_every steps, and the last step (where the platen has closed the
    # gap by final_displacement)
    assert step[0] == 0 and np.all(np.diff(step)[:-1] == every) and 0 < step[-1] - step[-2] <= every
    assert step[-1] == math.ceil(final / (speed * dt))
    assert np.allclose(ds.time.values, step * dt, rtol=1e-12, atol=0)
    u = ds.platen_displacement.values
    assert np.allclose(u, speed * ds.time.values, rtol=1e-9, atol=1e-15)
    assert final <= u[-1] < final + speed * dt * (1 + 1e-9)
    assert ds.platen_force.values[0] == 0.0 and np.all(ds.platen_force.values >= 0)
    broken = ds.broken_cie.values
    assert np.array_equal(broken, ds.broken_cie_tensile.values + ds.broken_cie_shear.values)
    assert broken[0] == 0 and broken[-1] > 0 and np.all(np.diff(broken) >= 0)
    assert ds.n_fragments.values[0] == 1 and np.all(np.diff(ds.n_fragments.values) >= 0)
    assert np.all(np.diff(ds.fracture_energy.values) >= 0)
    ratio = ds.kinetic_energy_ratio.values
    stored = ds.strain_energy + ds.cohesive_energy + ds.contact_energy
    assert np.isnan(ratio[0])  # nothing stored, nothing moving at step 0: round-off only
    assert np.all(np.isfinite(ratio[1:]))
    assert np.allclose(ratio[1:], (ds.kinetic_energy / stored).values[1:], rtol=1e-12)


def test_snapshots_at_the_start_the_peak_and_the_end(disc_run):
    ds, _ = disc_run
    step = ds.step.values
    force = ds.platen_force.values
    peak = int(np.argmax(force))
    assert 0 < peak < len(step) - 1
    assert ds.snapshot_step.values.tolist() == [0, step[peak], step[-1]]
    assert ds.snapshot_is_peak.values.tolist() == [0, 1, 0]
    u = ds.platen_displacement.values[[0, peak, -1]]
    assert np.allclose(ds.snapshot_axial_strain.values, u / ds.attrs["diameter"], rtol=1e-12)
    assert "diameter" in ds.snapshot_axial_strain.attrs["long_name"]
    assert np.array_equal(ds.node_position.values[0], ds.node_reference_position.values)
    assert np.all(np.abs(ds.element_stress.values[0]) < 1.0)  # Pa: round-off, no load yet
    assert ds.element_stress.values[1].max() > 1e6
    # the peak snapshot's contacts with the moving (top, wall 0) platen carry the platen force
    counts = ds.contact_count.values
    assert ds.contact_count.attrs["sample_dimension"] == "contact"
    assert counts.sum() == ds.sizes["contact"] and counts[1] > 0
    first = counts[0]
    at_peak = slice(first, first + counts[1])
    on_top = ds.contact_body_b.values[at_peak] == -1
    assert on_top.any() and (ds.contact_body_b.values[at_peak] == -2).any()
    assert ds.contact_normal_force.values[at_peak][on_top].sum() == pytest.approx(force[peak],
                                                                                   rel=1e-9)
    # the end snapshot's breakage is the last record's
    assert np.sum(ds.cie_damage.values[-1] == 1.0) == ds.broken_cie.values[-1]
    assert ds.fragment_id.values[-1].max() + 1 == ds.n_fragments.values[-1]


def test_run_file_attributes(disc_run):
    ds, stdout = disc_run
    for key in ("Conventions", "title", "source", "history", "software_version"):
        assert isinstance(ds.attrs[key], str) and ds.attrs[key]
    assert ds.attrs["Conventions"].startswith("CF-")
    assert "crush" in ds.attrs["history"] and "crushing" in ds.attrs["title"]
    stored = yaml.safe_load(ds.attrs["configuration"])
    assert stored == load_config(overrides={**DISC, "cohesive": {"tensile_strength": 5e6,
                                                                  "cohesion": 1.5e7}})
    assert ds.attrs["shape"] == "disc" and ds.attrs["diameter"] == 0.015
    assert ds.attrs["peak_force"] == ds.platen_force.values.max()
    assert ds.attrs["crushing_strength"] == pytest.approx(ds.attrs["peak_force"] / 0.015,
                                                          rel=1e-12)
    assert ds.attrs["assembly_kind"] == "breakable"
    assert ds.particle_diameter.values.tolist() == [0.015]
    ref = ds.node_reference_position.values
    assert ds.box.values.tolist() == [ref[:, 0].min(), ref[:, 1].min(), ref[:, 0].max(),
                                      ref[:, 1].max()]
    assert ds.sizes["cie"] == 79 and ds.sizes["element"] == 45
    for name, variable in ds.variables.items():
        if variable.dtype.kind in "fiu":
            assert "units" in variable.attrs and "long_name" in variable.attrs, name
    for text in ("peak platen force", "crushing strength", "tension-", "shear-initiated",
                 "fragments", "energy ledger", "fracture_energy", "wrote disc.nc"):
        assert text in stdout


def test_the_file_is_the_run_bit_for_bit(disc_run, strength_series):
    """The command line run and the same run in this process give the same numbers."""
    ds, _ = disc_run
    _, result = strength_series[5e6]
    for name in RECORDS:
        assert np.array_equal(ds[name].values, result.records[name], equal_nan=True), name


def test_peak_force_rises_with_the_cie_strength(strength_series):
    peaks = [strength_series[t][1].peak_force for t in STRENGTHS]
    assert peaks[0] < peaks[1] < peaks[2]
    for strength in STRENGTHS:
        config, result = strength_series[strength]
        force = result.records["platen_force"]
        # the run passed its peak: the force has dropped well below it since
        assert result.displacement_at_peak < config["crushing"]["final_displacement"]
        assert force[-1] < 0.5 * result.peak_force
        assert result.n_fragments > 1
        assert result.crushing_strength == result.peak_force / 0.015


def _cie_lengths(sim):
    ref = sim.mesh.reference_position
    nodes = sim.mesh.cie_nodes
    return np.linalg.norm(ref[nodes[:, 1]] - ref[nodes[:, 0]], axis=1)


def test_fracture_energy_and_energy_balance(disc_run, strength_series):
    ds, _ = disc_run
    config, result = strength_series[5e6]
    sim = result.simulation
    dissipated = sim.cie_dissipated_energy
    recorded = float(ds.fracture_energy.values[-1])
    assert recorded > 0
    assert recorded == pytest.approx(dissipated.sum(), rel=0.01)
    failed = sim.cie_failed
    assert failed.sum() == ds.broken_cie.values[-1]
    g1 = config["cohesive"]["fracture_energy_mode_1"]
    g2 = config["cohesive"]["fracture_energy_mode_2"]
    length = _cie_lengths(sim)[failed]
    # Each integration point froze Gc(B) in [GI, GII] at initiation (Benzeggagh-Kenane).
    st = sim.cie_state
    frozen = 0.5 * st.point_teff0[failed] * st.point_dmf[failed]
    assert np.all(frozen >= g1 * (1 - 1e-9)) and np.all(frozen <= g2 * (1 + 1e-9))
    # A point dissipates 1/2 int e dD with damage driven by the energy norm of the separation,
    # e = kn0 dm^2: exactly its frozen Gc(B0) even though the mode mix changes while it softens
    # (it does, in a crushed disc), so a failed CIE dissipated (Gc_0 + Gc_1) L / 2.
    per_cie = dissipated[failed]
    np.testing.assert_allclose(per_cie, 0.5 * length * frozen.sum(axis=1), rtol=1e-9)
    assert np.all(dissipated[~failed] < g2 * _cie_lengths(sim)[~failed])
    work = ds.external_work.values
    assert work.max() > 0
    assert np.max(np.abs(ds.energy_balance_error.values)) < 0.02 * work.max()


def test_crushed_to_fragments_the_ledger_balances():
    """The default disc at 10 elements per diameter crushed through 1.5 mm, to many fragments.

    Its CIEs fail one point at a time (hinges), its fragments tumble and meet again at the
    vertices they shared, and CIEs fail under the platens: the three ways energy used to be
    created (peak 3889 kN/m, an energy balance error of 7000 times the external work). The
    error must stay within 2 % of the external work (1.4 % measured, from many small impacts of
    flying fragments against each other).
    """
    config = load_config(overrides={"crushing": {"elements_per_diameter": 10}})
    result = run_crushing(config, crushing_particle(config))
    work = result.records["external_work"]
    error = result.records["energy_balance_error"]
    assert result.records["broken_cie"][-1] > 20 and result.records["n_fragments"][-1] > 3
    assert work.max() > 0
    assert np.max(np.abs(error)) < 0.02 * work.max()


@pytest.mark.parametrize("strength", STRENGTHS)
def test_each_failed_cie_dissipated_between_gi_and_gii_times_its_length(strength_series,
                                                                         strength):
    config, result = strength_series[strength]
    sim = result.simulation
    failed = sim.cie_failed
    assert failed.sum() > 0
    per_length = sim.cie_dissipated_energy[failed] / _cie_lengths(sim)[failed]
    assert np.all(per_length >= config["cohesive"]["fracture_energy_mode_1"] * (1 - 1e-9))
    assert np.all(per_length <= config["cohesive"]["fracture_energy_mode_2"] * (1 + 1e-9))


def test_polygon_particle_runs_and_reports_progress():
    config = load_config(overrides={"crushing": {"shape": "polygon", "n_sides": 6,
                                                 "diameter": 0.012, "elements_per_diameter": 6,
                                                 "final_displacement": 1e-4}})
    particle = crushing_particle(config)
    assert np.array_equal(particle.outline, regular_polygon(0.012, 6))
    # first corner on +x: flat top and bottom, platen gap d sin(60 deg)
    assert particle.height == pytest.approx(0.012 * math.sqrt(3) / 2, rel=1e-12)
    lines = []
    result = run_crushing(config, particle, printer=lines.append, progress_every=0.0)
    progress = [line for line in lines if "steps/s" in line]
    assert len(progress) >= len(result.records["step"]) - 1
    assert all("s left" in line and "of 0.1 mm" in line for line in progress)
    assert result.peak_force > 0 and result.broken_cie > 0
    assert result.records["platen_displacement"][-1] >= 1e-4
    ds = crushing_dataset(result, config, command=["test"])
    assert ds.attrs["shape"] == "polygon" and ds.sizes["vertex"] == 6
    quiet = []
    run_crushing(config, crushing_particle(config), printer=quiet.append, progress_every=1e9)
    assert not any("steps/s" in line for line in quiet)


@pytest.fixture(scope="module")
def tiny_assembly(tmp_path_factory):
    folder = tmp_path_factory.mktemp("assembly")
    path = folder / "loose.nc"
    write_assembly(path, assemble(load_config(overrides=TINY_ASSEMBLY)), command=["test"])
    return path


def _crush_cli(folder, config, *options):
    (folder / "c.yaml").write_text(yaml.safe_dump(config))
    return main(["crush", "--config", str(folder / "c.yaml"), "--out", str(folder / "c.nc"),
                 *options])


def test_assembly_particle_nearest_the_box_centre_and_by_index(tiny_assembly, tmp_path):
    assembly = read_assembly(tiny_assembly)
    mesh = assembly.mesh
    # each particle's area centroid from its mesh (quads split into two triangles)
    corners = mesh.reference_position[mesh.element_nodes]
    moment, area = np.zeros((mesh.n_bodies, 2)), np.zeros(mesh.n_bodies)
    for a, b, c in ((0, 1, 2), (0, 2, 3)):
        p, q, r = corners[:, a], corners[:, b], corners[:, c]
        triangle = 0.5 * ((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1])
                          - (r[:, 0] - p[:, 0]) * (q[:, 1] - p[:, 1]))
        np.add.at(area, mesh.element_body, triangle)
        np.add.at(moment, mesh.element_body, triangle[:, None] * (p + q + r) / 3.0)
    centre_of = moment / area[:, None]
    box = assembly.box
    nearest = int(np.argmin(np.hypot(centre_of[:, 0] - 0.5 * (box[0] + box[2]),
                                     centre_of[:, 1] - 0.5 * (box[1] + box[3]))))
    config = {"crushing": {"shape": "assembly_particle", "elements_per_diameter": 6,
                           "final_displacement": 1e-4}}
    for options, index in (((), nearest), (("--particle", "2"), 2)):
        assert _crush_cli(tmp_path, config, "--assembly", str(tiny_assembly), *options) == 0
        with xr.open_dataset(tmp_path / "c.nc") as ds:
            assert ds.attrs["shape"] == "assembly_particle" and ds.attrs["particle"] == index
            diameter = assembly.particle_diameter[index]
            assert ds.attrs["diameter"] == diameter
            assert ds.particle_diameter.values.tolist() == [diameter]
            outline = np.stack([ds.particle_vertex_x.values, ds.particle_vertex_y.values], 1)
            assert np.array_equal(outline, assembly.polygons[index])
            assert ds.platen_force.values.max() > 0
            assert ds.sizes["cie"] > 0


def _no_output(folder):
    return [p.name for p in folder.iterdir() if p.suffix != ".yaml"] == []


@pytest.mark.parametrize("crushing, options, expected", [
    ({"final_displacement": 0.015}, (), "crushing.final_displacement"),
    # a hexagon stands 0.866 d tall between the platens
    ({"shape": "polygon", "n_sides": 6, "final_displacement": 0.014}, (),
     "crushing.final_displacement"),
    ({"shape": "assembly_particle"}, (), "--assembly"),
    ({"shape": "disc"}, ("--assembly", "ASSEMBLY"), "crushing.shape"),
    ({"shape": "disc"}, ("--particle", "0"), "crushing.shape"),
    ({"shape": "assembly_particle"}, ("--assembly", "ASSEMBLY", "--particle", "9"),
     "--particle"),
    ({"shape": "assembly_particle"}, ("--assembly", "ASSEMBLY", "--particle", "-1"),
     "--particle"),
    # the assembly's particles are 15.2 mm across
    ({"shape": "assembly_particle", "diameter": 0.05, "final_displacement": 0.016},
     ("--assembly", "ASSEMBLY"), "crushing.final_displacement"),
    ({"shape": "assembly_particle"}, ("--assembly", "NOT_AN_ASSEMBLY"), "not an assembly"),
    ({"shape": "assembly_particle"}, ("--assembly", "missing.nc"), "no such assembly file"),
    ({"diameter": -0.01}, (), "crushing.diameter"),
    ({"inertial_number": 0.0}, (), "crushing.inertial_number"),
    ({"elements_per_diameter": 1}, (), "crushing.elements_per_diameter"),
])
def test_bad_input_fails_clearly_and_writes_nothing(crushing, options, expected, tiny_assembly,
                                                   disc_run, tmp_path, capsys):
    run_file = tmp_path / "run.nc"
    disc_run[0].to_netcdf(run_file)  # a netCDF file, but a run file and not an assembly
    options = [{"ASSEMBLY": str(tiny_assembly), "NOT_AN_ASSEMBLY": str(run_file)}.get(o, o)
               for o in options]
    run_file_size = run_file.stat().st_size
    out = tmp_path / "out"
    out.mkdir()
    assert _crush_cli(out, {"crushing": crushing}, *options) == 2
    error = capsys.readouterr().err
    assert error.startswith("error: ") and expected in error
    assert _no_output(out)
    assert run_file.stat().st_size == run_file_size


def test_out_is_required(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["crush"])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_demo_is_the_crushing_protocol_on_a_disc():
    config = load_config(overrides={"crushing": {"shape": "polygon", "elements_per_diameter": 6,
                                                 "final_displacement": 1e-4}})
    lines = []
    demo = crush_disc(config, n_records=20, printer=lines.append)
    disc = load_config(overrides={"crushing": {"elements_per_diameter": 6,
                                               "final_displacement": 1e-4}})
    result = run_crushing(disc, crushing_particle(disc), n_records=20)
    assert lines[0].startswith("disc")  # the demo always crushes a disc
    assert 20 <= len(demo["platen_force"]) <= 22
    assert np.array_equal(demo["platen_force"], result.records["platen_force"])
    assert demo["peak_force"] == result.peak_force == demo["platen_force"].max()
    assert demo["n_fragments"] == result.n_fragments
    assert demo["broken_tensile"] + demo["broken_shear"] == result.broken_cie
    assert any("peak platen force" in line for line in lines)
