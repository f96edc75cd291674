"""The Snakemake workflow: the DAG of the default configuration, bad configurations refused
before any job runs, and the tiny configuration end to end in a temporary folder (combined
dataset, summary table, rerun does nothing)."""

import html
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import yaml

from fdem_core.run_file import RECORD_VARIABLES

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile")]
TINY = ROOT / "config" / "tiny.yaml"
DESIGN_SERIES = ("time axial_strain volumetric_strain sigma_1 sigma_3 deviatoric_stress "
                 "mean_stress mobilized_friction_angle void_ratio coordination_number broken_cie "
                 "broken_cie_tensile broken_cie_shear n_fragments external_work strain_energy "
                 "cohesive_energy contact_energy fracture_energy friction_energy damping_energy "
                 "kinetic_energy energy_balance_error").split()
SUMMARY = ("peak_deviatoric_stress axial_strain_at_peak peak_friction_angle "
           "residual_friction_angle residual_reached quasi_static max_dilatancy_angle "
           "final_broken_cie_fraction relative_breakage marsal_breakage").split()


def snakemake(folder, *args, timeout=1200):
    return subprocess.run([*SNAKEMAKE, "--directory", str(folder), *args], capture_output=True,
                          text=True, timeout=timeout)


def job_counts(output):
    """Job stats table of a (dry) run: rule -> count."""
    table = output[output.index("Job stats:"):]
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"^(\w+)\s+(\d+)$", table, flags=re.MULTILINE)
            if m.group(1) != "total"}


def test_dry_run_of_the_default_configuration(tmp_path):
    done = snakemake(tmp_path, "-n", "--cores", "2")
    assert done.returncode == 0, done.stderr
    default = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    pressures = default["biaxial"]["confining_pressures"]
    assert len(pressures) >= 3
    counts = job_counts(done.stdout + done.stderr)
    assert counts == {"assemble": 1, "compact": 1, "pair": 1, "biaxial": 2 * len(pressures),
                      "combine": 1, "figures": 1, "report": 1, "vtk": 1,
                      "all": 1}
    # the rule's wildcards carry the pressure in kPa, the command gets it in Pa
    done = snakemake(tmp_path, "-n", "-p", "--cores", "2", "--forcerun", "biaxial")
    assert "sigma3_kPa~500/" in done.stdout
    assert "--confining-pressure 500000.0" in done.stdout


@pytest.mark.parametrize("override, key, allowed", [
    ("biaxial={'confining_pressurs': [1e6]}", "biaxial.confining_pressurs", "unknown key"),
    ("biaxial={'final_axial_strain': 'much'}", "biaxial.final_axial_strain", "number"),
    ("biaxial={'inertial_number': 5.0}", "biaxial.inertial_number", "<= 0.1"),
    ("biaxial={'confining_pressures': []}", "biaxial.confining_pressures", "at least 1"),
])
def test_bad_configuration_fails_before_any_job(tmp_path, override, key, allowed):
    done = snakemake(tmp_path, "--cores", "1", "--config", override)
    assert done.returncode != 0
    message = done.stdout + done.stderr
    assert key in message and allowed in message, message
    assert not (tmp_path / "results").exists()
    assert not (tmp_path / "logs").exists()


@pytest.fixture(scope="module")
def tiny_workflow(tmp_path_factory):
    """A folder with a finished run of the tiny configuration. FDEM_WORKFLOW_DIR names one the
    caller ran (.ci/slurm/workflow.sh: through SLURM); otherwise it is run here, locally."""
    given = os.environ.get("FDEM_WORKFLOW_DIR")
    if given:
        return Path(given)
    folder = tmp_path_factory.mktemp("tiny")
    done = snakemake(folder, "--cores", "2", "--configfile", str(TINY))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return folder


@pytest.mark.slow
def test_tiny_workflow_dataset(tiny_workflow):
    config = yaml.safe_load(TINY.read_text())
    with xr.open_dataset(tiny_workflow / "results" / "biaxial.nc") as ds:
        assert ds.assembly.values.tolist() == ["breakable", "unbreakable"]
        np.testing.assert_allclose(ds.confining_pressure, config["biaxial"]["confining_pressures"])
        assert ds.confining_pressure.attrs["units"] == "Pa"
        assert ds.replicate.values.tolist() == [0]
        assert ds.axial_strain.values[0] == 0.0
        assert ds.axial_strain.values[-1] == pytest.approx(config["biaxial"]["final_axial_strain"])
        assert ds.axial_strain.attrs["units"] == "1"
        for name in DESIGN_SERIES:
            if name == "axial_strain":
                continue  # the common grid: the coordinate checked above
            assert ds[name].dims == ("assembly", "confining_pressure", "replicate",
                                     "axial_strain"), name
            assert ds[name].attrs["units"] == RECORD_VARIABLES[name][0], name
            assert ds[name].attrs["long_name"], name
        for name in SUMMARY:
            assert ds[name].dims == ("assembly", "confining_pressure", "replicate"), name
            assert "units" in ds[name].attrs and ds[name].attrs["long_name"], name
        for key in ("Conventions", "title", "source", "history", "configuration"):
            assert ds.attrs[key], key
        # selection by label, as the README shows
        pressure = config["biaxial"]["confining_pressures"][-1]
        run = ds.deviatoric_stress.sel(assembly="breakable", confining_pressure=pressure)
        assert np.isfinite(run).all()
        # physics: the confining pressure is held, and the breakable grains break, the
        # unbreakable ones cannot
        # (on average over the shear within 2 %; single records of this 16-grain sample at
        # I = 5e-3 rattle by up to 15 %)
        for p in config["biaxial"]["confining_pressures"]:
            sigma_3 = ds.sigma_3.sel(confining_pressure=p).values[..., 1:]
            np.testing.assert_allclose(np.nanmean(sigma_3, axis=-1), p, rtol=0.02)
            np.testing.assert_allclose(sigma_3, p, rtol=0.25)
        broken = ds.broken_cie.isel(axial_strain=-1)
        assert (broken.sel(assembly="breakable") > 0).all()
        assert (broken.sel(assembly="unbreakable") == 0).all()
        assert (ds.final_broken_cie_fraction.sel(assembly="unbreakable") == 0).all()
        assert (ds.peak_deviatoric_stress > 0).all()
        work = np.abs(ds.external_work).max("axial_strain")
        error = np.abs(ds.energy_balance_error).max("axial_strain")
        assert (error < 0.05 * work).all()


@pytest.mark.slow
def test_tiny_workflow_summary_table(tiny_workflow):
    table = pd.read_csv(tiny_workflow / "results" / "summary.csv")
    assert len(table) == 2 * len(yaml.safe_load(TINY.read_text())["biaxial"]
                                 ["confining_pressures"])
    assert {"assembly", "confining_pressure", "replicate", "run_file", *SUMMARY} <= set(table)
    with xr.open_dataset(tiny_workflow / "results" / "biaxial.nc") as ds:
        for row in table.itertuples():
            value = ds.peak_deviatoric_stress.sel(assembly=row.assembly,
                                                  confining_pressure=row.confining_pressure,
                                                  replicate=row.replicate)
            assert float(value) == pytest.approx(row.peak_deviatoric_stress)
            assert (tiny_workflow / row.run_file).exists()


@pytest.mark.slow
def test_rerun_after_success_does_nothing(tiny_workflow):
    done = snakemake(tiny_workflow, "-n", "--cores", "2", "--configfile", str(TINY))
    assert done.returncode == 0
    assert "Nothing to be done" in done.stdout + done.stderr


@pytest.mark.slow
def test_readme_query_runs_on_the_results(tiny_workflow, monkeypatch, capsys):
    """The README's xarray example works on a workflow's results/biaxial.nc as written."""
    import matplotlib

    matplotlib.use("Agg")
    readme = (ROOT / "README.md").read_text()
    query = re.findall(r"```python\n(.*?)```", readme, flags=re.DOTALL)[0]
    assert 'xr.open_dataset("results/biaxial.nc")' in query
    monkeypatch.chdir(tiny_workflow)
    exec(compile(query, "README.md", "exec"), {})
    assert "breakable" in capsys.readouterr().out


@pytest.mark.slow
def test_tiny_workflow_report_embeds_and_links_every_figure(tiny_workflow):
    """reports/report.html opens as HTML, embeds every figure of the manifest as the PNG's own
    bytes and links each from its contents; nothing is loaded from elsewhere."""
    import base64
    import json
    from html.parser import HTMLParser

    import matplotlib.image

    figures_dir = tiny_workflow / "results" / "figures"
    manifest = json.loads((figures_dir / "manifest.json").read_text())
    stems = [entry["stem"] for entry in manifest]
    assert {"assembly_mesh", "cie_insertion", "traction_separation"} <= set(stems)
    assert len(set(stems)) == len(stems)

    class Parsed(HTMLParser):
        def __init__(self):
            super().__init__()
            self.ids, self.links, self.images, self.external = set(), [], [], []

        def handle_starttag(self, tag, attrs):
            attrs = dict(attrs)
            self.ids.add(attrs.get("id"))
            if tag == "a":
                self.links.append(attrs["href"])
            if tag == "img":
                self.images.append(attrs["src"])
            for key in ("src", "href"):
                if key in attrs and not attrs[key].startswith(("#", "data:")):
                    self.external.append(attrs[key])

    html_text = (tiny_workflow / "reports" / "report.html").read_text()
    assert html_text.startswith("<!DOCTYPE html>") and html_text.rstrip().endswith("</html>")
    parsed = Parsed()
    parsed.feed(html_text)
    parsed.close()
    assert parsed.external == []
    assert len(parsed.images) == len(manifest)
    for entry, source in zip(manifest, parsed.images):
        png = figures_dir / entry["paths"][0]
        assert png.suffix == ".png" and (figures_dir / entry["paths"][1]).suffix == ".svg"
        assert source == "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode()
        height, width = matplotlib.image.imread(png).shape[:2]
        assert height > 200 and width > 200
        anchor = "fig-" + re.sub(r"[^A-Za-z0-9_-]", "-", entry["stem"])
        assert anchor in parsed.ids and f"#{anchor}" in parsed.links
    assert all(link[1:] in parsed.ids for link in parsed.links if link.startswith("#"))
    # the summary table has a row per run, and the configuration shown is the run's
    table = pd.read_csv(tiny_workflow / "results" / "summary.csv")
    for row in table.itertuples():
        assert f"<td>{row.run_file}</td>" in html_text
    assert "tensile_strength: 3000000.0" in html_text
    assert "fdem-lab" in html_text


@pytest.mark.slow
def test_snakemake_report_of_the_tiny_workflow(tiny_workflow, tmp_path):
    """`snakemake --report` registers every PNG of the figures folder with its own caption."""
    import json

    out = tmp_path / "snakemake_report.html"
    done = snakemake(tiny_workflow, "--configfile", str(TINY), "--report", str(out))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    text = out.read_text()
    manifest = json.loads((tiny_workflow / "results" / "figures" / "manifest.json").read_text())
    for entry in manifest:
        assert f'"labels": {{"figure": "{entry["stem"]}"}}' in text
        # the caption as HTML, inside the report's JavaScript data (non-ASCII as \uXXXX)
        shown = json.dumps(html.escape(entry["caption"].split(":")[0], quote=False))[1:-1]
        assert shown in text, shown


@pytest.mark.slow
def test_tiny_workflow_exports_every_snapshot_to_vtk(tiny_workflow):
    import meshio

    folder = tiny_workflow / "results" / "vtk"
    for run in sorted((tiny_workflow / "results" / "runs").glob("*/*/*.nc")):
        with xr.open_dataset(run) as ds:
            n_snapshot, n_element = ds.sizes["snapshot"], ds.sizes["element"]
            breakable = "cie" in ds.dims
        stem = "_".join(run.relative_to(tiny_workflow / "results" / "runs").with_suffix("").parts)
        elements = sorted(folder.glob(f"{stem}_elements_*.vtu"))
        assert len(elements) == n_snapshot, (stem, sorted(p.name for p in folder.iterdir()))
        assert (folder / f"{stem}_elements.pvd").exists()
        mesh = meshio.read(elements[-1])
        assert sum(len(block.data) for block in mesh.cells) == n_element
        assert "element_stress" in mesh.cell_data
        assert (folder / f"{stem}_cies.pvd").exists() == breakable


@pytest.mark.slow
@pytest.mark.parametrize("assembly", ["breakable", "unbreakable"])
def test_tiny_particle_stresses_add_up_to_the_sample_stress(tiny_workflow, assembly):
    """With voids stress-free, sum_p A_p sigma_p / A equals the boundary stress in statics: at
    the consolidated start of shear to 1 %. In shear the 16-grain sample slips and rattles
    (sigma_3 records swing by 15 %, and the wall forces of an instant are not the grains'
    stresses then: measured 22-28 % apart in sigma_3 at some snapshots), so there only the
    major stress is compared, to 15 % (measured within 8 %)."""
    from analysis.force_network import network_statistics, particle_stress
    from fdem_core.config import load_config

    runs = tiny_workflow / "results" / "runs"
    with xr.open_dataset(runs / f"{assembly}/sigma3_kPa~500/replicate~0.nc") as run:
        run = run.load()
    steps = run["step"].values
    for k in range(run.sizes["snapshot"]):
        stress, _, area = particle_stress(
            run["node_position"].values[k], run["element_nodes"].values,
            run["element_particle"].values, run["element_stress"].values[k],
            run.sizes["particle"])
        j = int(np.argmin(np.abs(steps - run["snapshot_step"].values[k])))  # nearest record
        sample_area = run.attrs["initial_area"] * (1.0 - run["volumetric_strain"].values[j])
        mean = np.einsum("p,pij->ij", area, stress) / sample_area
        if k == 0:
            assert steps[j] == run["snapshot_step"].values[k]
            assert mean[1, 1] == pytest.approx(run["sigma_1"].values[j], rel=0.01)
            assert mean[0, 0] == pytest.approx(run["sigma_3"].values[j], rel=0.01)
        else:
            assert mean[1, 1] == pytest.approx(run["sigma_1"].values[j], rel=0.15)
    stats = network_statistics(run, load_config(TINY))
    assert stats.sizes["snapshot"] == run.sizes["snapshot"]
    chains = stats["n_force_chains"].values
    lengths = np.where(chains > 0, stats["mean_chain_length"].values * chains, 0.0)
    np.testing.assert_allclose(lengths, stats["fraction_in_chains"].values
                               * run.sizes["particle"])
    assert np.all((stats["max_chain_length"].values >= 3) | (chains == 0))
    assert np.all((stats["fabric_direction"] >= 0) & (stats["fabric_direction"] < 180))


def _descendants(pid: int) -> list[int]:
    """PIDs of every process below ``pid`` (children, grandchildren, ...), from /proc."""
    parent = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parent[int(entry.name)] = int(fields[1])
    found, frontier = [], [pid]
    while frontier:
        below = [child for child, up in parent.items() if up in frontier]
        found.extend(below)
        frontier = below
    return found


def _command_line(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return []


@pytest.mark.slow
def test_killed_biaxial_job_resumes_on_the_next_run(tiny_workflow):
    """Kill one biaxial job's process (SIGKILL, as an out-of-memory kill would) once it has
    written a checkpoint; the next run of the workflow redoes the job, which resumes from the
    checkpoint and ends with the records of the uninterrupted run. Only processes started by
    this test's own snakemake are killed (other workflows on the machine use the same relative
    file names)."""
    run_file = "results/runs/breakable/sigma3_kPa~1000/replicate~0.nc"
    target = tiny_workflow / run_file
    with xr.open_dataset(target) as ds:
        before = ds.deviatoric_stress.values.copy()
    # The state of a first run killed in that job: the run file and everything downstream of
    # it not there yet. (A run file deleted from a finished workflow is not remade: Snakemake
    # skips a missing intermediate file whose consumers are up to date, snakemake issue #1978.)
    downstream = ["results/biaxial.nc", "results/summary.csv", "reports/report.html"]
    for name in [run_file, *downstream]:
        (tiny_workflow / name).unlink()
    for folder in ("figures", "vtk"):
        shutil.rmtree(tiny_workflow / "results" / folder)
    checkpoint = Path(str(target) + ".checkpoint")
    runner = subprocess.Popen([*SNAKEMAKE, "--directory", str(tiny_workflow), "--cores", "1",
                               run_file, "--configfile", str(TINY)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 900
    while not checkpoint.exists() and runner.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert checkpoint.exists(), "the biaxial job wrote no checkpoint"
    jobs = [pid for pid in _descendants(runner.pid)
            if "fdem_core" in _command_line(pid) and "biaxial" in _command_line(pid)]
    assert jobs, "no biaxial process under this test's snakemake"
    for pid in jobs:
        os.kill(pid, signal.SIGKILL)
    output = runner.communicate(timeout=300)[0]
    assert runner.returncode != 0, output[-3000:]
    assert not target.exists() and checkpoint.exists()

    done = snakemake(tiny_workflow, "--cores", "2", "--configfile", str(TINY))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    log = (tiny_workflow / "logs/biaxial/breakable/sigma3_kPa~1000/replicate~0.log").read_text()
    assert "resuming from" in log, log[-2000:]
    with xr.open_dataset(target) as ds:
        np.testing.assert_array_equal(ds.deviatoric_stress.values, before)
    assert not checkpoint.exists()
    assert all((tiny_workflow / name).exists() for name in downstream)
    assert (tiny_workflow / "results" / "vtk").is_dir()
