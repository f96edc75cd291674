"""The biaxial test protocol on a small dense packing: outputs, physics checks, resume, bad input.

The packing (tests/data/biaxial_sample.nc, made by tests/data/make_biaxial_sample.py) is 25
polydisperse discs compacted at 200 kPa; it is consolidated to 1 MPa and sheared at I = 5e-4 to
1.2 % axial strain. The tiny disc lattices of ``disc_packing`` serve the cheap checks.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import fdem_core as fc
from fdem_core.assembly_io import AssemblyData, pair_assemblies, read_assembly, write_assembly
from fdem_core.biaxial import run_biaxial
from fdem_core.checkpoint import checkpoint_path
from fdem_core.compaction import solid_area, void_ratio
from fdem_core.config import ConfigError, load_config
from fdem_core.run_file import RECORD_VARIABLES

ROOT = Path(__file__).resolve().parents[1]
SIGMA3 = 1.0e6
SAMPLE = ROOT / "tests" / "data" / "biaxial_sample.nc"
# I = 2.5e-4: slow enough that stick-slip events of this 25-grain sample hardly differ between
# the twins (at 5e-4 the windowed q of breakable and unbreakable differed by up to 8.7 % before
# any CIE failed, 4.0 % at 2.5e-4).
CONFIG = {
    "biaxial": {"final_axial_strain": 0.012, "inertial_number": 2.5e-4,
                "snapshot_axial_strains": [0.0, 0.006, 0.012]},
    "solver": {"record_every": 500, "checkpoint_every": 0},
    "analysis": {"residual_window": 0.005, "dilatancy_window": 0.005},
}
DESIGN_RECORDS = (
    "time axial_strain volumetric_strain sigma_1 sigma_3 deviatoric_stress mean_stress "
    "mobilized_friction_angle void_ratio coordination_number broken_cie broken_cie_tensile "
    "broken_cie_shear n_fragments external_work strain_energy cohesive_energy contact_energy "
    "fracture_energy friction_energy damping_energy kinetic_energy energy_balance_error").split()


def disc_packing(n=5, d0=0.01, seed=3):
    rng = np.random.default_rng(seed)
    pitch = 1.03 * d0
    parts, polygons, diameters = [], [], []
    for j in range(n):
        for i in range(n):
            d = d0 * rng.uniform(0.8, 0.97)
            centre = (np.array([(i + 0.5 + 0.5 * (j % 2)) * pitch, (j * 0.866 + 0.5) * pitch])
                      + rng.uniform(-0.04, 0.04, 2) * d0)
            nodes, quads = fc.mesh_disc(d, d / 4, seed=int(rng.integers(1 << 30)))
            parts.append((nodes + centre, quads))
            polygons.append(fc.regular_polygon(d, 12) + centre)
            diameters.append(d)
    mesh = fc.combine_meshes(parts)
    box = [0.0, 0.0, (n + 0.5) * pitch, ((n - 1) * 0.866 + 1) * pitch]
    e = void_ratio(box[2] * box[3], solid_area(mesh.reference_position, mesh.element_nodes))
    return AssemblyData(mesh=mesh, box=box, void_ratio=e, particle_diameter=np.array(diameters),
                        polygons=polygons, kind="compacted", seed=seed)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("biaxial")
    breakable, unbreakable = pair_assemblies(read_assembly(SAMPLE))
    config = load_config(overrides=CONFIG)
    out = {}
    for kind, data in (("breakable", breakable), ("unbreakable", unbreakable)):
        write_assembly(folder / f"{kind}.nc", data, command="test")
        run_biaxial(folder / f"{kind}.nc", SIGMA3, config, folder / f"run_{kind}.nc",
                    command="test", printer=None)
        out[kind] = xr.open_dataset(folder / f"run_{kind}.nc")
    out["folder"] = folder
    out["config"] = config
    yield out
    for kind in ("breakable", "unbreakable"):
        out[kind].close()


@pytest.mark.parametrize("kind", ["breakable", "unbreakable"])
def test_run_file_has_every_variable_with_units(runs, kind):
    ds = runs[kind]
    for name in DESIGN_RECORDS:
        assert ds[name].dims == ("record",), name
        assert ds[name].attrs["units"] == RECORD_VARIABLES[name][0], name
        assert ds[name].attrs["long_name"], name
    for name in ("node_reference_position", "element_nodes", "element_particle",
                 "particle_diameter", "node_position", "element_stress", "fragment_id",
                 "contact_count", "contact_body_a", "contact_normal_force"):
        assert name in ds, name
    if kind == "breakable":
        assert "cie_nodes" in ds and "cie_damage" in ds
    assert ds.contact_count.attrs["sample_dimension"] == "contact"
    assert int(ds.contact_count.sum()) == ds.sizes["contact"]
    # scheduled snapshots plus the peak one
    assert list(ds.snapshot_axial_strain.values[ds.snapshot_is_peak.values == 0]) == \
        pytest.approx([0.0, 0.006, 0.012], abs=1e-6)
    assert int(ds.snapshot_is_peak.sum()) == 1
    assert ds.attrs["Conventions"].startswith("CF-") and "configuration" in ds.attrs
    assert ds.attrs["confining_pressure"] == SIGMA3
    assert ds.axial_strain.values[0] == 0.0
    assert ds.axial_strain.values[-1] == pytest.approx(0.012, abs=1e-4)


@pytest.mark.parametrize("kind", ["breakable", "unbreakable"])
def test_energy_balance_and_confining_pressure(runs, kind):
    ds = runs[kind]
    work = float(np.max(np.abs(ds.external_work)))
    assert float(np.max(np.abs(ds.energy_balance_error))) < 0.02 * work
    # sigma_3 held within 2 % over the shear
    assert float(np.max(np.abs(ds.sigma_3 / SIGMA3 - 1.0))) < 0.02


@pytest.mark.parametrize("kind", ["breakable", "unbreakable"])
def test_kinetic_energy_is_small_against_stored_energy(runs, kind):
    ds = runs[kind]
    stored = ds.strain_energy + ds.cohesive_energy + ds.contact_energy
    assert float(np.mean(ds.kinetic_energy[1:] / stored[1:])) < 0.01


def test_breakable_follows_unbreakable_until_the_first_cie_fails(runs):
    """Same geometry, so the same q until grains break (the CIE compliance is a few per cent).

    The curves are compared as means over windows of 0.05 % axial strain: single records
    differ more, as stick-slip events in a 25-particle sample do not fall on the same step.
    """
    b, u = runs["breakable"], runs["unbreakable"]
    assert int(u.broken_cie[-1]) == 0
    intact = b.broken_cie.values == 0
    end = float(b.axial_strain.values[intact].max())
    centres = np.arange(0.001, end - 0.00025, 0.0005)
    assert len(centres) >= 10, "too short a stretch before the first failure to compare"

    def window_means(ds):
        strain, q = ds.axial_strain.values, ds.deviatoric_stress.values
        return np.array([q[np.abs(strain - c) <= 0.00025].mean() for c in centres])

    q_b, q_u = window_means(b), window_means(u)
    assert np.max(np.abs(q_b - q_u) / q_u) < 0.08


def test_fracture_energy_is_the_sum_over_cies(runs):
    b = runs["breakable"]
    ledger = float(b.fracture_energy[-1])
    per_cie = b.cie_fracture_energy.values[-1]
    assert ledger > 0 and np.count_nonzero(per_cie) > 0, "the test needs softening CIEs"
    assert per_cie.sum() == pytest.approx(ledger, rel=0.01)
    # the end snapshot is the last record's state
    assert int(b.snapshot_step[-1]) == int(b.step[-1])
    assert int(np.sum(b.cie_damage.values[-1] >= 1.0)) == int(b.broken_cie[-1])
    # the initiation mode of each failed CIE adds up to the records' split by mode
    failed = b.cie_damage.values[-1] >= 1.0
    mode = b.cie_failure_mode.values[-1]
    assert np.all(mode[failed] > 0)
    assert int(np.sum(mode[failed] == 1)) == int(b.broken_cie_tensile[-1])
    assert int(np.sum(mode[failed] == 2)) == int(b.broken_cie_shear[-1])


def test_bad_input_fails_clearly_and_writes_nothing(tmp_path, runs):
    config = runs["config"]
    folder = runs["folder"]
    not_assembly = tmp_path / "not.nc"
    xr.Dataset({"x": ("a", [1.0])}).to_netcdf(not_assembly)
    cases = [
        ((not_assembly, SIGMA3, config), ValueError, "not an assembly"),
        ((folder / "breakable.nc", -1e5, config), ValueError, "--confining-pressure"),
        ((folder / "breakable.nc", 1e5, config), ConfigError, "assembly.seating_pressure"),
    ]
    for args, error, message in cases:
        out = tmp_path / "out.nc"
        with pytest.raises(error, match=message):
            run_biaxial(*args, out, printer=None)
        assert not out.exists() and not checkpoint_path(out).exists()
    with pytest.raises(Exception, match="final_axial_strain"):
        load_config(overrides={"biaxial": {"final_axial_strain": 0.9}})


def test_killed_run_resumes_bit_identical(tmp_path):
    _, unbreakable = pair_assemblies(read_assembly(SAMPLE))
    write_assembly(tmp_path / "assembly.nc", unbreakable, command="test")
    config = {**CONFIG, "biaxial": {**CONFIG["biaxial"], "final_axial_strain": 0.01,
                                    "inertial_number": 1e-3,
                                    "snapshot_axial_strains": [0.0, 0.01]},
              "solver": {"record_every": 200, "checkpoint_every": 2000}}
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(config))
    command = [sys.executable, "-m", "fdem_core", "biaxial", "--config", "run.yaml",
               "--assembly", "assembly.nc", "--confining-pressure", str(SIGMA3)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(command + ["--out", "whole.nc"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    whole = xr.open_dataset(tmp_path / "whole.nc")
    steps = whole.step.values
    consolidation = int(whole.attrs["consolidation_steps"])
    # kill the second run once a checkpoint about half-way through shear exists
    half = consolidation + (steps[-1] - consolidation) // 2
    process = subprocess.Popen(command + ["--out", "killed.nc"], cwd=tmp_path, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    checkpoint = checkpoint_path(tmp_path / "killed.nc")
    deadline = time.time() + 600
    import pickle
    while time.time() < deadline and process.poll() is None:
        if checkpoint.exists():
            try:
                state = pickle.loads(checkpoint.read_bytes())["state"]["test"]
            except Exception:  # caught mid-rename: look again
                state = None
            if state is not None and state.sim.step >= half:
                break
        time.sleep(0.05)
    assert process.poll() is None, "the run finished before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert checkpoint.exists() and not (tmp_path / "killed.nc").exists()
    again = subprocess.run(command + ["--out", "killed.nc"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert "resuming" in again.stdout
    assert not checkpoint.exists()
    resumed = xr.open_dataset(tmp_path / "killed.nc")
    for name in RECORD_VARIABLES:
        if name in whole:
            assert np.array_equal(whole[name].values, resumed[name].values), name
    for name in ("node_position", "element_stress", "fragment_id", "contact_normal_force"):
        assert np.array_equal(whole[name].values, resumed[name].values), name
    whole.close()
    resumed.close()


def test_lateral_force_average_is_the_mean_of_the_wall_force(tmp_path):
    """The momentum-balance mean of a pressure wall's force equals the step-by-step mean."""
    from fdem_core.biaxial import LEFT, RIGHT, _new_test

    _, unbreakable = pair_assemblies(disc_packing(n=3, seed=11))
    test = _new_test(unbreakable, SIGMA3, load_config(overrides=CONFIG))
    test.consolidate(2_000_000)
    assert test.phase == "shear"
    sim = test.sim
    for _ in range(300):  # let the shear get going (targets stay fixed: no control step)
        sim.run(1)
    test.last_record_step = sim.step
    test.last_record_speed = [test._wall_speed(LEFT), test._wall_speed(RIGHT)]
    forces = []
    for _ in range(250):
        sim.run(1)
        forces.append([sim.wall_normal_force(LEFT), sim.wall_normal_force(RIGHT)])
    mean = np.mean(forces, axis=0)
    spread = np.ptp(forces, axis=0)
    assert np.all(spread > 1e-3 * np.abs(mean)), "the wall force must vary for a real check"
    assert test.lateral_force_average() == pytest.approx(mean, rel=1e-9)


def test_sigma_1_is_the_interval_mean_of_the_platen_impulse():
    """The platens' impulse (Simulation.wall_impulse) changes by the trapezoidal sum of their
    per-step forces; a record's sigma_1 is the mean of both over the interval and the width."""
    from fdem_core.biaxial import BOTTOM, TOP, _new_test

    _, unbreakable = pair_assemblies(disc_packing(n=3, seed=11))
    test = _new_test(unbreakable, SIGMA3, load_config(overrides=CONFIG))
    test.consolidate(2_000_000)
    assert test.phase == "shear"
    sim = test.sim
    for _ in range(300):
        sim.run(1)
    # step by step: the impulse change is the trapezoid of the wall forces of every step
    start = sim.wall_impulse
    start_step = sim.step
    test.last_record_step = sim.step
    test.last_record_platen_impulse = test._platen_impulse()
    previous = np.array([sim.wall_force(w) for w in range(4)])
    summed = np.zeros((4, 2))
    normal_forces = []
    for _ in range(250):
        sim.run(1)
        now = np.array([sim.wall_force(w) for w in range(4)])
        summed += 0.5 * (now + previous) * sim.dt
        previous = now
        normal_forces.append([sim.wall_normal_force(BOTTOM), sim.wall_normal_force(TOP)])
    normal_forces = np.array(normal_forces)
    assert np.all(np.ptp(normal_forces, axis=0) > 1e-3 * np.abs(normal_forces.mean(axis=0)))
    change = sim.wall_impulse - start
    for w in (BOTTOM, TOP):
        assert change[w] == pytest.approx(summed[w], rel=1e-12, abs=1e-12 * np.abs(
            summed[w]).max())
    # the mean compressive force is the impulse change over the interval
    interval = (sim.step - start_step) * sim.dt
    expected = [float(-summed[w] @ sim.wall_normal[w]) / interval for w in (BOTTOM, TOP)]
    assert test.platen_force_average() == pytest.approx(expected, rel=1e-12)
    # ... and a record's sigma_1 is their mean over the width
    box = test.box()
    test._record()
    assert test.records["sigma_1"][-1] == pytest.approx(
        0.5 * sum(expected) / (box[2] - box[0]), rel=1e-12)
    # through the protocol's own records: each sigma_1 is the impulse change since the
    # previous record over the time and the width
    before, step = sim.wall_impulse, sim.step
    checked = 0
    while checked < 2:
        if not test.advance()["record"]:
            continue
        change = sim.wall_impulse - before
        force = [float(-change[w] @ sim.wall_normal[w]) for w in (BOTTOM, TOP)]
        box = test.box()
        mean = 0.5 * sum(force) / ((sim.step - step) * sim.dt)
        assert test.records["sigma_1"][-1] == pytest.approx(mean / (box[2] - box[0]),
                                                            rel=1e-12)
        before, step = sim.wall_impulse, sim.step
        checked += 1


def _ramp_test(ramp_blocks, platen_speed=0.37, dt=1.3e-7, height0=0.031):
    """A BiaxialTest holding only what the platen's ramp depends on."""
    from types import SimpleNamespace

    from fdem_core.biaxial import BiaxialTest

    return BiaxialTest(sim=SimpleNamespace(dt=dt), assembly=None, confining_pressure=1.0,
                       final_axial_strain=0.01, strain_rate=platen_speed / height0,
                       snapshot_strains=[], record_every=500, checkpoint_every=0, gain=0.0,
                       speed_cap=0.0, height0=height0, platen_speed=platen_speed,
                       ramp_blocks=ramp_blocks)


def test_platen_speed_ramps_linearly_and_its_displacement_inverts():
    from fdem_core.biaxial import _CONTROL_EVERY as C

    test = _ramp_test(ramp_blocks=7)
    v, dt, h0 = test.platen_speed, test.sim.dt, test.height0
    speeds = np.array([test.platen_speed_at(k) for k in range(12 * C)])
    # constant within each block of C steps, rising by v / n per block, full from block n on
    blocks = speeds.reshape(12, C)
    assert np.all(blocks == blocks[:, :1])
    np.testing.assert_allclose(blocks[:7, 0], v * (np.arange(7) + 0.5) / 7, rtol=1e-15)
    assert np.all(blocks[7:] == v)
    assert speeds[0] < 0.1 * v
    # the displacement is the sum of the steps' moves (the platen moves v_k dt in step k)
    moved = np.concatenate([[0.0], np.cumsum(speeds * dt)])
    closed = np.array([test.platen_displacement(k) for k in range(12 * C + 1)])
    np.testing.assert_allclose(closed, moved, rtol=1e-12, atol=1e-12 * moved[-1])
    # the ramp closes v dt n C / 2: half the full-speed motion over its duration
    assert test.platen_displacement(7 * C) == pytest.approx(0.5 * v * dt * 7 * C, rel=1e-14)
    # shear_step_of_strain inverts it: every step, and the nearest step to any strain
    for k in range(0, 12 * C, 7):
        assert test.shear_step_of_strain(test.platen_displacement(k) / h0) == k
    rng = np.random.default_rng(2)
    for strain in rng.uniform(0.0, moved[-1] / h0, 200):
        k = test.shear_step_of_strain(strain)
        error = abs(test.platen_displacement(k) - strain * h0)
        assert error <= 0.5 * test.platen_speed_at(max(k - 1, 0)) * dt * (1 + 1e-9) + 1e-18
    # no ramp: the full speed from the first step, exactly as without a ramp
    flat = _ramp_test(ramp_blocks=0)
    for k in (0, 1, 99, 100, 12345):
        assert flat.platen_speed_at(k) == v
        assert flat.platen_displacement(k) == k * v * dt
    for strain in (0.0, 1e-4, 0.006, 0.012, 0.15):
        assert flat.shear_step_of_strain(strain) == int(round(strain * h0 / (v * dt)))


@pytest.mark.parametrize("kind", ["breakable", "unbreakable"])
def test_shear_follows_the_ramp_to_the_final_strain(runs, kind):
    """The records' axial strain, measured from the platens, is the ramped displacement of
    the step; the final strain and the snapshots are reached; the quasi-static check is in
    the file."""
    from fdem_core.biaxial import _CONTROL_EVERY as C

    ds = runs[kind]
    ramp = ds.attrs["ramp_axial_strain"]
    assert ramp == runs["config"]["biaxial"]["ramp_axial_strain"] > 0
    v, dt, h0 = ds.attrs["platen_speed"], ds.attrs["time_step"], ds.attrs["initial_height"]
    n = int(round(2 * ramp * h0 / (v * dt * C)))
    assert n >= 2, "the ramp must span several control blocks for the check to mean much"
    k = ds.step.values - ds.attrs["consolidation_steps"]
    block, r = np.divmod(k, C)
    expected = np.where(k >= n * C, (k - 0.5 * n * C) * v * dt,
                        v * dt * (0.5 * C * block ** 2 + r * (block + 0.5)) / n) / h0
    np.testing.assert_allclose(ds.axial_strain.values, expected, rtol=1e-8, atol=1e-10)
    # in the ramp the platen lags the full-speed motion
    early = (k > 0) & (k < n * C)
    assert early.any() and np.all(ds.axial_strain.values[early] < (k * v * dt / h0)[early])
    assert ds.axial_strain.values[-1] == pytest.approx(0.012, abs=0.5 * v * dt / h0 + 1e-12)
    assert ds.attrs["quasi_static"] in (0, 1)
    assert np.isfinite(ds.attrs["median_kinetic_energy_ratio"])
    assert np.isfinite(ds.attrs["median_unbalanced_force_ratio"])


def test_quasi_static_flag_of_slow_and_fast_records():
    from fdem_core.biaxial import quasi_static

    rng = np.random.default_rng(5)
    strain = np.linspace(0.0, 0.05, 101)

    def records(kinetic, unbalanced):
        return {"axial_strain": strain,
                "kinetic_energy_ratio": kinetic * rng.uniform(0.5, 1.5, strain.size),
                "unbalanced_force_ratio": unbalanced * rng.uniform(0.5, 1.5, strain.size)}

    slow = quasi_static(records(0.05, 2e-3), 0.002, 1.0, 0.01)
    assert slow["quasi_static"] == 1
    assert slow["median_kinetic_energy_ratio"] == pytest.approx(0.05, rel=0.2)
    # fast in either sense fails it
    assert quasi_static(records(5.0, 2e-3), 0.002, 1.0, 0.01)["quasi_static"] == 0
    assert quasi_static(records(0.05, 0.1), 0.002, 1.0, 0.01)["quasi_static"] == 0
    # the records of the ramp (and the first one) do not count: a start-up shock alone passes
    shocked = records(0.05, 2e-3)
    shocked["kinetic_energy_ratio"][strain < 0.02] = 50.0
    shocked["unbalanced_force_ratio"][0] = 1.0
    assert quasi_static(shocked, 0.0, 1.0, 0.01)["quasi_static"] == 1  # 40 of 100: median ok
    assert quasi_static(shocked, 0.02, 1.0, 0.01)["median_kinetic_energy_ratio"] < 0.1
    # a single spike does not decide it (medians)
    spiked = records(0.05, 2e-3)
    spiked["unbalanced_force_ratio"][50] = 10.0
    assert quasi_static(spiked, 0.002, 1.0, 0.01)["quasi_static"] == 1
    # no record past the ramp: not checked, so not quasi-static
    none = quasi_static(records(0.05, 2e-3), 0.06, 1.0, 0.01)
    assert none["quasi_static"] == 0 and np.isnan(none["median_kinetic_energy_ratio"])
    with pytest.raises(ValueError, match="kinetic_ratio_limit"):
        quasi_static(records(0.05, 2e-3), 0.002, 0.0, 0.01)
    with pytest.raises(ValueError, match="unbalanced_ratio_limit"):
        quasi_static(records(0.05, 2e-3), 0.002, 1.0, -1.0)


def test_a_ramp_as_long_as_the_shear_is_refused(tmp_path):
    _, unbreakable = pair_assemblies(read_assembly(SAMPLE))
    write_assembly(tmp_path / "assembly.nc", unbreakable, command="test")
    config = load_config(overrides={**CONFIG, "biaxial": {**CONFIG["biaxial"],
                                                          "ramp_axial_strain": 0.012}})
    out = tmp_path / "out.nc"
    with pytest.raises(ConfigError, match="biaxial.ramp_axial_strain"):
        run_biaxial(tmp_path / "assembly.nc", SIGMA3, config, out, printer=None)
    assert not out.exists() and not checkpoint_path(out).exists()


@pytest.mark.parametrize("pressure", [1e6, 4e6])
def test_consolidation_ledger_closes(pressure):
    """Servo walls and local damping bring the breakable sample to sigma_3: every joule of the
    walls' work is stored or booked as dissipated. The contact dashpots and the local damping
    are booked at the mean of the velocities before and after each step, like every force of
    the scheme; booked with the velocity before alone, the error was 1.4e-3 of the work here
    (and 30 % in a consolidation of 16 breakable Voronoi grains)."""
    from fdem_core.biaxial import _new_test

    config = load_config(overrides={"cohesive.tensile_strength": 5e7,
                                    "cohesive.cohesion": 1.5e8})
    breakable = pair_assemblies(read_assembly(SAMPLE))[0]
    test = _new_test(breakable, pressure, config)
    test.consolidate(2_000_000)
    ledger = test.sim.energy()
    assert ledger["damping_energy"] > 0.1 * ledger["external_work"]
    assert abs(ledger["energy_balance_error"]) < 1e-5 * ledger["external_work"]


# ------------------------------------------------------------------------------------------
# Flexible lateral boundary (biaxial.lateral: flexible, fdem_core.membrane)
# ------------------------------------------------------------------------------------------

FLEXIBLE = {**CONFIG, "biaxial": {**CONFIG["biaxial"], "lateral": "flexible"}}


@pytest.fixture(scope="module")
def flexible_run(tmp_path_factory):
    """The unbreakable sample inside the membrane, as the rigid runs above (same strain and
    rate; the breakable twin costs four times as many steps at its CIE-limited time step)."""
    folder = tmp_path_factory.mktemp("flexible")
    _, unbreakable = pair_assemblies(read_assembly(SAMPLE))
    write_assembly(folder / "unbreakable.nc", unbreakable, command="test")
    run_biaxial(folder / "unbreakable.nc", SIGMA3, load_config(overrides=FLEXIBLE),
                folder / "run.nc", command="test", printer=None)
    ds = xr.open_dataset(folder / "run.nc")
    yield ds, unbreakable
    ds.close()


def test_flexible_run_file_has_every_variable_of_the_particles(flexible_run):
    ds, assembly = flexible_run
    assert ds.attrs["lateral_boundary"] == "flexible"
    assert ds.attrs["membrane_youngs_modulus"] > 0 and ds.attrs["membrane_thickness"] > 0
    for name in DESIGN_RECORDS + ["membrane_axial_force", "membrane_strain_energy"]:
        assert ds[name].dims == ("record",), name
        assert ds[name].attrs["units"] == RECORD_VARIABLES[name][0], name
        assert ds[name].attrs["long_name"], name
    # the snapshots hold the particles only; band contacts are boundary contacts
    mesh = assembly.mesh
    assert ds.node_position.shape[1:] == (mesh.n_nodes, 2)
    assert ds.element_stress.shape[1:] == (mesh.n_elements, 3)
    assert ds.fragment_id.shape[1] == mesh.n_elements
    body_a, body_b = ds.contact_body_a.values, ds.contact_body_b.values
    n_particles = assembly.n_particles
    assert np.all((body_a >= 0) & (body_a < n_particles))
    assert np.all(body_b < n_particles)
    assert {-3, -4} <= set(body_b.tolist()), "particles touch both bands"
    assert set(body_b[body_b < 0].tolist()) <= {-1, -2, -3, -4}  # platens and bands
    # the membrane's strain energy is part of the ledger's bulk strain energy
    assert np.all(ds.membrane_strain_energy.values > 0)
    assert np.all(ds.membrane_strain_energy.values < ds.strain_energy.values)


def test_flexible_sigma3_energy_balance_and_kinetic_energy(flexible_run):
    """sigma_3 is the mean horizontal force of the particles on the bands over the height:
    within 2 % of the applied pressure; the ledger (with the pressure's work on the bands and
    their strain energy) balances within 2 %; the kinetic energy is small."""
    ds, _ = flexible_run
    assert float(np.max(np.abs(ds.sigma_3 / SIGMA3 - 1.0))) < 0.02
    work = float(np.max(np.abs(ds.external_work)))
    assert float(np.max(np.abs(ds.energy_balance_error))) < 0.02 * work
    stored = ds.strain_energy + ds.cohesive_energy + ds.contact_energy
    assert float(np.mean(ds.kinetic_energy[1:] / stored[1:])) < 0.01
    # the sample was sheared: q rose well above zero
    assert float(ds.deviatoric_stress.max()) > 0.2 * SIGMA3


def test_flexible_membrane_carries_a_small_share_of_the_axial_load(flexible_run):
    """The membrane's own axial force (tension, from being pressed into the voids between the
    boundary grains) is at most 5 % of the platen load at the end of the test (issue 4)."""
    ds, _ = flexible_run
    width = ds.attrs["initial_area"] / ds.attrs["initial_height"]
    share = np.abs(ds.membrane_axial_force.values) / (ds.sigma_1.values * width)
    assert share[-1] < 0.05
    assert np.all(share < 0.1)


def test_flexible_void_ratio_and_strains_use_the_enclosed_area(flexible_run):
    """e = (A - A_solid) / A_solid with A the area the membrane encloses and A_solid the
    particles' area; volumetric strain (A0 - A) / A0 from the same A; coordination number and
    fragments from the particles alone."""
    ds, assembly = flexible_run
    mesh = assembly.mesh
    last = int(np.argmax(ds.snapshot_step.values))
    record = int(np.flatnonzero(ds.step.values == int(ds.snapshot_step[last]))[0])
    solid = solid_area(ds.node_position.values[last], mesh.element_nodes)
    area = (1.0 + float(ds.void_ratio[record])) * solid
    assert area == pytest.approx(ds.attrs["initial_area"]
                                 * (1.0 - float(ds.volumetric_strain[record])), rel=1e-9)
    assert float(ds.volumetric_strain[0]) == 0.0
    # particle-particle contacts of the last snapshot
    start = int(ds.contact_count.values[:last].sum())
    count = int(ds.contact_count[last])
    a = ds.contact_body_a.values[start:start + count]
    b = ds.contact_body_b.values[start:start + count]
    pairs = {tuple(sorted(p)) for p, keep in zip(zip(a, b), (b >= 0) & (a != b)) if keep}
    assert float(ds.coordination_number[record]) == pytest.approx(
        2 * len(pairs) / assembly.n_particles)
    fragments = len(np.unique(ds.fragment_id.values[last]))
    assert int(ds.n_fragments[record]) == fragments >= assembly.n_particles


def test_flexible_lateral_force_average_and_resume_from_a_pickle(tmp_path):
    """The momentum-balance mean of the bands' force equals the step-by-step mean; a pickled
    test (what a checkpoint holds) continues bit for bit as the original."""
    import pickle

    from fdem_core.biaxial import _new_test

    _, unbreakable = pair_assemblies(disc_packing(n=3, seed=11))
    test = _new_test(unbreakable, SIGMA3, load_config(overrides=FLEXIBLE))
    test.consolidate(2_000_000)
    assert test.phase == "shear" and test.flexible
    sim = test.sim
    for _ in range(300):  # let the shear get going (the pressure stays: no update)
        sim.run(1)
    test.last_record_step = sim.step
    test.last_record_momentum = test._band_momentum()
    test.last_record_impulse = test.membrane.impulse_until(sim)
    forces = []
    for _ in range(250):
        sim.run(1)
        forces.append(test.membrane_lateral_force())
    mean = np.mean(forces, axis=0)
    assert np.all(np.ptp(forces, axis=0) > 1e-3 * np.abs(mean)), "forces must vary"
    assert test.membrane_lateral_force_average() == pytest.approx(mean, rel=1e-9)
    # resume: the copy and the original run the same events
    copy = pickle.loads(pickle.dumps(test))
    for _ in range(4):
        test.advance()
        copy.advance()
    for name, values in test.records.items():
        assert np.array_equal(values, copy.records[name]), name
    assert np.array_equal(test.sim.position, copy.sim.position)


@pytest.mark.slow
def test_weak_grains_break_with_every_failed_cie_between_gi_and_gii(tmp_path):
    """Weak grains (T = 1.5 MPa, c = 4.5 MPa) sheared at 1 MPa to 0.6 %: CIEs fail mid-shear.

    The failed CIEs initiate in tension and in shear and many change their mode mix while they
    soften (split grains whose halves then slide); each must still have dissipated between
    GI L and GII L (issue 4). Before the energy-norm damage driver seven of 22 failed CIEs
    dissipated about GI L / 2 and one 1.85 times its Gc L, and the balance error was 2.06 %
    of the external work (0.65 % after). About 35 s.
    """
    config = load_config(overrides={
        "cohesive": {"tensile_strength": 1.5e6, "cohesion": 4.5e6},
        "biaxial": {"final_axial_strain": 0.006, "inertial_number": 5e-4,
                    "snapshot_axial_strains": [0.0, 0.006]},
        "solver": {"record_every": 500, "checkpoint_every": 0},
        "analysis": {"residual_window": 0.003, "dilatancy_window": 0.003}})
    breakable, _ = pair_assemblies(read_assembly(SAMPLE))
    write_assembly(tmp_path / "weak.nc", breakable, command="test")
    run_biaxial(tmp_path / "weak.nc", SIGMA3, config, tmp_path / "run.nc", command="test",
                printer=None)
    with xr.open_dataset(tmp_path / "run.nc") as ds:
        ds.load()
    work = float(np.max(np.abs(ds.external_work)))
    assert work > 0
    assert float(np.max(np.abs(ds.energy_balance_error))) < 0.02 * work
    # the ledger's fracture energy is the sum over the CIEs of the last snapshot (= last record)
    assert int(ds.snapshot_step[-1]) == int(ds.step[-1])
    per_cie = ds.cie_fracture_energy.values[-1]
    ledger = float(ds.fracture_energy[-1])
    assert ledger > 0
    assert per_cie.sum() == pytest.approx(ledger, rel=0.01)
    failed = ds.cie_damage.values[-1] >= 1.0
    assert failed.sum() == int(ds.broken_cie[-1]) >= 3, "the test needs failed CIEs"
    assert int(ds.broken_cie_tensile[-1]) > 0 and int(ds.broken_cie_shear[-1]) > 0
    reference = ds.node_reference_position.values
    nodes = ds.cie_nodes.values
    length = np.linalg.norm(reference[nodes[:, 1]] - reference[nodes[:, 0]], axis=1)
    g1 = config["cohesive"]["fracture_energy_mode_1"]
    g2 = config["cohesive"]["fracture_energy_mode_2"]
    per_length = per_cie[failed] / length[failed]
    assert np.all(per_length >= g1 * (1 - 1e-9)) and np.all(per_length <= g2 * (1 + 1e-9))
    # CIEs that softened without failing dissipated less than the most a failed one may
    assert np.all(per_cie[~failed] < g2 * length[~failed])


def test_a_run_that_blows_up_names_the_first_non_finite_node_and_its_particle():
    from fdem_core.biaxial import RunHealthError, _run_phases

    nodes, quads = fc.mesh_disc(0.01, 0.01 / 4)
    mesh = fc.combine_meshes([(nodes, quads), (nodes + [0.03, 0.0], quads)])
    sim = fc.Simulation(mesh)
    bad = len(nodes) + 5  # a node of the second particle

    class BlowsUp:
        phase = "shear"

        def __init__(self):
            self.sim = sim

        def advance(self):
            sim.position[bad + 3, 1] = np.inf
            sim.position[bad, 0] = np.nan
            raise fc.SimulationError("non-finite positions")

    with pytest.raises(RunHealthError, match=rf"first non-finite node {bad} of particle 1;"):
        _run_phases(BlowsUp(), "run", "unused.ckpt", "label", lambda *a, **k: None,
                    time.perf_counter(), 0, 0)


def test_a_run_that_is_not_quasi_static_says_so(tmp_path):
    """With a limit no run can meet, the run file says quasi_static = 0 with the medians,
    and a warning line is printed; the medians are those of the file's records."""
    from fdem_core.biaxial import quasi_static

    _, unbreakable = pair_assemblies(disc_packing(n=3, seed=11))
    write_assembly(tmp_path / "assembly.nc", unbreakable, command="test")
    config = load_config(overrides={
        **CONFIG, "biaxial": {"final_axial_strain": 0.003, "inertial_number": 1e-3,
                              "ramp_axial_strain": 0.001,
                              "snapshot_axial_strains": [0.0, 0.003],
                              "quasi_static_unbalanced_ratio": 1e-300},
        "solver": {"record_every": 200, "checkpoint_every": 0},
        "analysis": {"residual_window": 0.002, "dilatancy_window": 0.002}})
    lines = []
    summary = run_biaxial(tmp_path / "assembly.nc", SIGMA3, config, tmp_path / "run.nc",
                          command="test", printer=lines.append)
    assert summary["quasi_static"] == 0
    warning = [line for line in lines if line.startswith("WARNING")]
    assert len(warning) == 1 and "not quasi-static" in warning[0]
    with xr.open_dataset(tmp_path / "run.nc") as ds:
        assert ds.attrs["quasi_static"] == 0
        expected = quasi_static({name: ds[name].values for name in
                                 ("axial_strain", "kinetic_energy_ratio",
                                  "unbalanced_force_ratio")}, 0.001, 1.0, 1e-300)
        assert ds.attrs["median_unbalanced_force_ratio"] == pytest.approx(
            expected["median_unbalanced_force_ratio"])
        assert ds.attrs["median_unbalanced_force_ratio"] > 0
    assert summary["median_kinetic_energy_ratio"] == pytest.approx(
        expected["median_kinetic_energy_ratio"])
