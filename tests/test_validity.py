"""Validity studies: study specs, statistics and verdicts, the section-wise report, end to end."""

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.cli import main
from analysis.validity import (STUDY_NAMES, convergence_verdict, level_statistics,
                               membrane_share, reference_grains, replace_sections, run_config,
                               run_study, size_overrides, study_runs, study_spec, write_plan,
                               write_report_sections)
from fdem_core.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "config" / "config.yaml"
TINY = ROOT / "config" / "tiny.yaml"


# ------------------------------------------------------------------------------------------------
# Study specifications
# ------------------------------------------------------------------------------------------------


def test_default_ladders():
    expected = {"size": (50, 100, 200, 400), "rate": (4e-3, 1e-3, 2.5e-4), "mesh": (4, 6, 8),
                "boundary": ("rigid", "flexible")}
    for name in STUDY_NAMES:
        spec = study_spec(name)
        assert spec.levels == expected[name]
        assert spec.replicates == 3 and spec.confining_pressure == 1e6
    assert study_spec("rate").kinds == ("unbreakable", "breakable")
    assert study_spec("mesh").kinds == ("unbreakable",)


def test_size_scales_the_box_of_equal_grains():
    equal = {"assembly.gradation": None, "assembly.n_particles": 24}
    base = load_config(BASE, overrides=equal)  # 24 equal grains in a 0.1 m box
    overrides = size_overrides(base, 96)
    assert overrides["assembly.width"] == pytest.approx(0.2)
    assert overrides["assembly.height"] == pytest.approx(0.2)
    assert overrides["assembly.n_particles"] == 96
    assert reference_grains(load_config(BASE, overrides={**equal, **overrides})) == 96


def test_size_scales_the_box_at_a_fixed_gradation():
    graded = {"assembly.gradation": {"d_min": 0.008, "d_max": 0.016}}
    base = load_config(BASE, overrides=graded)
    n_base = reference_grains(base)
    for grains in (50, 200):
        overrides = size_overrides(base, grains)
        assert "assembly.n_particles" not in overrides  # the gradation sets the count
        scaled = load_config(BASE, overrides={**graded, **overrides})
        # the box scales with the square root of the count (to the rounding of N_base)
        assert scaled["assembly"]["width"] == pytest.approx(0.1 * math.sqrt(grains / n_base),
                                                            rel=0.5 / n_base)
        assert reference_grains(scaled) == pytest.approx(grains, abs=1)


def test_runs_carry_valid_merged_overrides():
    spec = study_spec("rate", base_config=str(TINY), replicates=2,
                      overrides={"biaxial.final_axial_strain": 0.004,
                                 "biaxial.snapshot_axial_strains": [0.0],
                                 "analysis.residual_window": 0.002,
                                 "analysis.dilatancy_window": 0.002})
    runs = study_runs(spec)
    assert len(runs) == 3 * 2 * 2  # levels x kinds x replicates
    assert len({run.run_id for run in runs}) == len(runs)
    # The loading does not change the specimen: one per replicate for the whole ladder.
    assert {run.specimen for run in runs} == {"r0", "r1"}
    for run in runs:
        config = run_config(spec, run)
        assert config["biaxial"]["inertial_number"] == run.level
        assert config["biaxial"]["confining_pressures"] == [1e6]
        assert config["biaxial"]["final_axial_strain"] == 0.004  # the user's override
        assert config["assembly"]["n_particles"] == 16  # the base file's
        assert config["assembly"]["replicates"] == 2
    mesh = study_runs(study_spec("mesh", replicates=1))
    assert [run_config(study_spec("mesh", replicates=1), run)["assembly"]
            ["elements_per_diameter"] for run in mesh] == [4, 6, 8]
    assert len({run.specimen for run in mesh}) == 3  # a mesh is a new specimen
    boundary = study_spec("boundary", replicates=1)
    assert [run_config(boundary, run)["biaxial"]["lateral"] for run in study_runs(boundary)] \
        == ["rigid", "flexible"]


def test_invalid_override_is_refused_before_anything_runs(tmp_path):
    spec = study_spec("rate", overrides={"biaxial.final_axial_strain": 0.004})
    with pytest.raises(ConfigError, match="analysis.residual_window"):
        write_plan(spec, tmp_path)
    assert not (tmp_path / "rate" / "plan.json").exists()


def test_study_file_and_flags(tmp_path):
    study_file = tmp_path / "validity.yaml"
    study_file.write_text(
        "base_config: config/tiny.yaml\nreplicates: 2\nconfining_pressure: 5e5\n"
        "overrides: {biaxial.final_axial_strain: 0.05}\n"
        "studies:\n  rate: {levels: [2e-3, 1e-3], replicates: 4}\n  mesh: {kinds: [breakable]}\n")
    rate = study_spec("rate", study_file=study_file)
    assert rate.levels == (2e-3, 1e-3) and rate.replicates == 4  # the study's own keys win
    # relative to the study file's folder
    assert rate.confining_pressure == 5e5 and rate.base_config == str(tmp_path / "config"
                                                                        / "tiny.yaml")
    assert rate.overrides == {"biaxial.final_axial_strain": 0.05}
    mesh = study_spec("mesh", study_file=study_file, replicates=1, levels=[5, 7])
    assert mesh.replicates == 1 and mesh.levels == (5, 7) and mesh.kinds == ("breakable",)
    study_file.write_text("studies:\n  speed: {levels: [1]}\n")
    with pytest.raises(ValueError, match="studies.speed"):
        study_spec("rate", study_file=study_file)


@pytest.mark.parametrize("name, settings, word", [
    ("shape", {}, "study"),
    ("mesh", {"levels": [4, 6.5]}, "levels"),
    ("boundary", {"levels": ["rigid", "soft"]}, "levels"),
    ("rate", {"levels": [1e-3, 1e-3]}, "levels"),
    ("rate", {"kinds": ["crushable"]}, "kinds"),
    ("size", {"replicates": 0}, "replicates"),
    ("size", {"confining_pressure": -1.0}, "confining_pressure"),
])
def test_bad_settings_name_the_argument(name, settings, word):
    with pytest.raises(ValueError, match=word):
        study_spec(name, **settings)


# ------------------------------------------------------------------------------------------------
# Statistics and verdicts
# ------------------------------------------------------------------------------------------------


def _table(levels_and_values):
    """Runs with the same values for the three angles, per level."""
    rows = []
    for level, values in levels_and_values.items():
        for replicate, value in enumerate(values):
            rows.append({"kind": "unbreakable", "level": level, "replicate": replicate,
                         "peak_friction_angle": value, "residual_friction_angle": value - 5,
                         "max_dilatancy_angle": value - 20})
    return pd.DataFrame(rows)


def test_level_statistics():
    stats = level_statistics(_table({50: [30.0, 32.0, 34.0], 100: [31.0, np.nan]}))
    first = stats.iloc[0]
    assert first["level"] == 50 and first["n_replicates"] == 3
    assert first["peak_friction_angle_mean"] == pytest.approx(32.0)
    assert first["peak_friction_angle_std"] == pytest.approx(2.0)
    assert first["peak_friction_angle_sem"] == pytest.approx(2.0 / math.sqrt(3))
    second = stats.iloc[1]  # the NaN run is left out: one value, no spread
    assert second["peak_friction_angle_mean"] == 31.0
    assert math.isnan(second["peak_friction_angle_std"])


def test_verdict_converges():
    stats = level_statistics(_table({50: [25.0, 27.0, 29.0], 100: [28.0, 29.0, 30.0],
                                     200: [30.0, 30.5, 31.0], 400: [30.6, 30.9, 31.2]}))
    verdict = convergence_verdict(stats, "peak_friction_angle", "largest")
    assert verdict["levels"] == (200, 400)
    assert verdict["difference"] == pytest.approx(0.4)
    assert verdict["tolerance"] == 2.0  # the 2 deg floor: 2 SE_diff is smaller here
    assert verdict["verdict"] == "converged"


def test_verdict_does_not_converge():
    stats = level_statistics(_table({200: [25.0, 25.5, 26.0], 400: [30.0, 30.5, 31.0]}))
    verdict = convergence_verdict(stats, "peak_friction_angle", "largest")
    assert verdict["difference"] == pytest.approx(5.0)
    assert verdict["verdict"] == "not converged"
    # Equal means but a standard error above 1 deg: not converged either.
    noisy = level_statistics(_table({200: [25.0, 30.0, 35.0], 400: [26.0, 30.0, 34.0]}))
    verdict = convergence_verdict(noisy, "peak_friction_angle", "largest")
    assert verdict["difference"] < verdict["tolerance"]
    assert verdict["max_sem"] > 1.0 and verdict["verdict"] == "not converged"


def test_verdict_with_too_few_replicates_and_rate_ordering():
    stats = level_statistics(_table({4e-3: [30.0, 31.0], 1e-3: [30.2], 2.5e-4: [30.4]}))
    verdict = convergence_verdict(stats, "peak_friction_angle", "smallest")
    assert verdict["levels"] == (1e-3, 2.5e-4)  # the two lowest rates, lowest last
    assert verdict["verdict"] == "too few replicates"
    assert convergence_verdict(stats.iloc[:1], "peak_friction_angle",
                               "smallest")["verdict"] == "too few levels"


def test_membrane_share():
    strain = np.array([0.0, 0.01, 0.02])
    volumetric = np.array([0.0, 0.0, -0.01])
    sigma_1 = np.array([1e6, 2e6, 4e6])
    width = 0.1 * (1 - volumetric) / (1 - strain)  # A0 = 0.01 m^2, H0 = 0.1 m
    force = -np.array([9e9, 0.02, 0.04]) * sigma_1 * width  # the first record is left out
    share = membrane_share(strain, force, sigma_1, volumetric, 0.1, 0.01)
    assert share == pytest.approx(0.03)
    with pytest.raises(ValueError, match="sigma_1"):
        membrane_share(strain, force, sigma_1[:2], volumetric, 0.1, 0.01)


def test_unknown_run_and_empty_workdir(tmp_path, capsys):
    spec = study_spec("mesh", replicates=1)
    with pytest.raises(ValueError, match="epd4_unbreakable_r0"):  # the allowed ids are listed
        run_study(spec, tmp_path, run_ids=["epd5_unbreakable_r0"])
    out = tmp_path / "validity.md"
    assert main(["validity", "report", "--workdir", str(tmp_path / "none"), "--out",
                 str(out)]) == 1
    assert not out.exists()


# ------------------------------------------------------------------------------------------------
# The section-preserving Markdown writer
# ------------------------------------------------------------------------------------------------

DOCUMENT = """# Validity

Intro.

## Sample size

old size table

## Breakable mesh

Written by another command.

```
## not a heading (in a code block)
```

### its subsection

kept.
"""


def test_replace_sections_keeps_the_others():
    new = replace_sections(DOCUMENT, {"Sample size": "new size table",
                                      "Loading rate": "rate table"})
    assert "old size table" not in new and "new size table" in new
    other = DOCUMENT[DOCUMENT.index("## Breakable mesh"):]
    assert other in new  # verbatim, code block and subsection included
    # In place, the new section appended, the fenced line no heading of its own.
    assert new.index("## Sample size") < new.index("## Breakable mesh") \
        < new.index("## not a heading") < new.index("## Loading rate")
    assert new.rstrip().endswith("## Loading rate\n\nrate table")
    assert new.startswith("# Validity\n\nIntro.\n\n## Sample size\n\nnew size table\n")
    assert replace_sections(new, {"Sample size": "new size table"}) == new  # idempotent


def test_write_report_sections_is_atomic_and_preserving(tmp_path):
    path = tmp_path / "validity.md"
    path.write_text(DOCUMENT)
    write_report_sections(path, {"Mesh (unbreakable)": "mesh table"})
    text = path.read_text()
    assert "Written by another command." in text and "old size table" in text
    assert text.rstrip().endswith("mesh table")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["validity.md", "validity.md.lock"]
    fresh = tmp_path / "new" / "report.md"
    write_report_sections(fresh, {"Sample size": "x"}, preamble="# Title\n\n")
    assert fresh.read_text() == "# Title\n\n## Sample size\n\nx\n"


def test_snakemake_validity_targets(tmp_path):
    """The targets schedule one job per specimen and per run; the report runs last."""
    study = tmp_path / "study.yaml"
    study.write_text(f"base_config: {TINY}\nreplicates: 2\nstudies:\n"
                     "  rate: {levels: [4e-3, 1e-3]}\n  mesh: {levels: [3, 4]}\n")
    done = subprocess.run(
        [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "--directory",
         str(tmp_path), "-n", "--cores", "2", "validity_rate", "validity_mesh", "--config",
         f"validity_file={study}"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    output = done.stdout + done.stderr
    table = output[output.index("Job stats:"):]
    counts = {m.group(1): int(m.group(2))
              for m in re.finditer(r"^(\w+)\s+(\d+)$", table, flags=re.MULTILINE)}
    # rate: one specimen per replicate for both rates and kinds; mesh: one per level and replicate
    assert counts == {"validity_specimen": 2 + 4, "validity_run": 2 * 2 * 2 + 2 * 2,
                      "validity_rate": 1, "validity_mesh": 1, "total": 20}
    assert "results/validity/rate/runs/I0.001_breakable_r1.nc" in output


# ------------------------------------------------------------------------------------------------
# End to end: one tiny study through `run` and `report`
# ------------------------------------------------------------------------------------------------

TINY_FLAGS = ["--config", str(TINY), "--set", "biaxial.final_axial_strain=0.004",
              "--set", "biaxial.snapshot_axial_strains=[0.0]",
              "--set", "analysis.residual_window=0.002", "--set", "analysis.dilatancy_window=0.002"]


def _cells(markdown: str, first: str) -> list[list[str]]:
    """Rows of the Markdown table whose header starts with ``| first``."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| {first}"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


@pytest.mark.slow
def test_rate_study_end_to_end(tmp_path, capsys):
    workdir, out = tmp_path / "validity", tmp_path / "reports" / "validity.md"
    out.parent.mkdir()
    out.write_text("# Validity\n\n## Breakable mesh\n\nkept as it is\n")
    arguments = ["validity", "run", "--study", "rate", "--levels", "5e-3", "2.5e-3",
                 "--replicates", "2", "--kinds", "unbreakable", "--sigma3", "5e5",
                 "--workdir", str(workdir), *TINY_FLAGS]
    assert main(arguments) == 0
    runs = sorted(p.name for p in (workdir / "rate" / "runs").glob("*.nc"))
    assert runs == ["I0.0025_unbreakable_r0.nc", "I0.0025_unbreakable_r1.nc",
                    "I0.005_unbreakable_r0.nc", "I0.005_unbreakable_r1.nc"]
    # Two specimens (replicates) serve both rates.
    assert sorted(p.name for p in (workdir / "rate" / "specimens").iterdir()) == ["r0", "r1"]
    capsys.readouterr()
    assert main(arguments) == 0  # resumes: nothing left to run
    assert "0 run(s) done, 4 skipped" in capsys.readouterr().out

    assert main(["validity", "report", "--workdir", str(workdir), "--out", str(out)]) == 0
    text = out.read_text()
    assert "## Breakable mesh\n\nkept as it is" in text
    assert text.count("## Loading rate") == 1 and "## Sample size" not in text
    rows = _cells(text, "inertial number")
    assert [row[:3] for row in rows] == [["0.005", "unbreakable", "2"],
                                         ["0.0025", "unbreakable", "2"]]
    for row in rows:
        assert len(row[3:]) == 9
        # phi_peak and psi_max: finite; the residual only where the dilatancy over its window
        # is steady (within analysis.residual_dilatancy_tolerance), else "–" (not reached,
        # as in runs of 0.4 % axial strain)
        values = [float(cell) for cell in row[3:6] + row[9:12]]
        assert all(math.isfinite(value) for value in values)
        peak = values[0]
        assert 10 < peak < 60  # degrees, physically sane
        assert values[1] >= 0 and values[2] == pytest.approx(values[1] / math.sqrt(2), abs=0.01)
        residual = row[6]
        assert residual == "–" or 0 < float(residual) <= peak
    verdicts = _cells(text, "assembly | quantity")
    assert [row[1] for row in verdicts] == ["φ_peak", "φ_res", "ψ_max"]
    assert all(row[2] == "0.005 vs 0.0025" for row in verdicts)
    for row in verdicts:
        allowed = ("converged", "not converged") + (
            ("too few replicates",) if row[1] == "φ_res" else ())
        assert row[-1] in allowed, row
    figure = out.parent / "validity" / "rate.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "](validity/rate.png)" in text

    # A run file made with other settings is kept, with a warning that names the key.
    assert main([*arguments, "--set", "solver.record_every=100", "--run",
                 "I0.005_unbreakable_r0"]) == 0
    assert "other settings (solver.record_every)" in capsys.readouterr().out
