"""The assembly stages from the command line, as a user (and later Snakemake) runs them.

assemble -> compact -> pair -> figures on a tiny generated assembly, in a fresh folder.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from fdem_core.assembly_io import read_assembly
from fdem_core.compaction import solid_area, void_ratio

ROOT = Path(__file__).resolve().parents[1]
# Nine equal grains cut from their cells in place (the ``cell`` orientation): a tiny specimen
# that compacts to a target void ratio in seconds; the commands are what is tested here.
TINY = {"assembly": {"width": 0.045, "height": 0.045, "gradation": None, "n_particles": 9,
                     "orientation": "cell", "elements_per_diameter": 4,
                     "target_void_ratio": 0.2, "replicates": 2}}


def run(*args, cwd):
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    folder = tmp_path_factory.mktemp("stages")
    (folder / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    steps = [
        ("fdem_core", "assemble", "--config", "tiny.yaml", "--out", "loose.nc"),
        ("fdem_core", "compact", "--config", "tiny.yaml", "--assembly", "loose.nc",
         "--out", "compacted.nc"),
        ("fdem_core", "pair", "--config", "tiny.yaml", "--assembly", "compacted.nc",
         "--out", "breakable.nc", "--out-unbreakable", "unbreakable.nc"),
        ("analysis", "assembly-figures", "--assembly", "unbreakable.nc", "--breakable",
         "breakable.nc", "--out", "figures"),
    ]
    for step in steps:
        done = run(*step, cwd=folder)
        assert done.returncode == 0, (step, done.stdout, done.stderr)
    return folder


def test_compacted_void_ratio_is_on_the_target(stages):
    compacted = read_assembly(stages / "compacted.nc")
    assert compacted.kind == "compacted"
    assert abs(compacted.void_ratio - TINY["assembly"]["target_void_ratio"]) <= 0.005
    # the stored void ratio is that of the stored geometry in the stored box
    b = compacted.box
    solid = solid_area(compacted.mesh.reference_position, compacted.mesh.element_nodes)
    assert compacted.void_ratio == pytest.approx(void_ratio((b[2] - b[0]) * (b[3] - b[1]),
                                                            solid), rel=1e-9)
    loose = read_assembly(stages / "loose.nc")
    assert loose.void_ratio > compacted.void_ratio + 0.02


def test_paired_files_share_the_compacted_geometry(stages):
    compacted = read_assembly(stages / "compacted.nc")
    breakable = read_assembly(stages / "breakable.nc")
    unbreakable = read_assembly(stages / "unbreakable.nc")
    assert (breakable.kind, unbreakable.kind) == ("breakable", "unbreakable")
    assert breakable.mesh.n_cie > 0 and unbreakable.mesh.n_cie == 0
    assert np.array_equal(unbreakable.mesh.reference_position,
                          compacted.mesh.reference_position)
    corners_b = breakable.mesh.reference_position[breakable.mesh.element_nodes]
    corners_u = unbreakable.mesh.reference_position[unbreakable.mesh.element_nodes]
    assert np.max(np.abs(corners_b - corners_u)) <= 1e-12
    assert breakable.void_ratio == unbreakable.void_ratio == compacted.void_ratio


def test_figures_are_written(stages):
    for name in ("assembly_mesh", "cie_insertion"):
        for suffix in (".png", ".svg"):
            path = stages / "figures" / f"{name}{suffix}"
            assert path.stat().st_size > 1000, path


def test_replicates_are_independent_assemblies(stages):
    done = run("fdem_core", "assemble", "--config", "tiny.yaml", "--replicate", "1", "--out",
               "loose_r1.nc", cwd=stages)
    assert done.returncode == 0, done.stderr
    first, second = read_assembly(stages / "loose.nc"), read_assembly(stages / "loose_r1.nc")
    assert (first.seed, second.seed) == (1, 2)
    assert (first.replicate, second.replicate) == (0, 1)
    assert (first.mesh.n_nodes != second.mesh.n_nodes
            or not np.array_equal(first.mesh.reference_position,
                                  second.mesh.reference_position))


@pytest.mark.parametrize("args, message", [
    (("assemble", "--config", "tiny.yaml", "--replicate", "2", "--out", "x.nc"),
     "replicate must be in 0..assembly.replicates-1 = 1"),
    (("assemble", "--config", "tiny.yaml"), "--out"),
    (("assemble", "--config", "negative_target.yaml", "--out", "x.nc"),
     "assembly.target_void_ratio"),
    (("compact", "--config", "loose_target.yaml", "--assembly", "loose.nc", "--out", "x.nc"),
     "allowed is 0 < assembly.target_void_ratio < 0.2"),
    (("compact", "--config", "tiny.yaml", "--assembly", "breakable.nc", "--out", "x.nc"),
     "needs a loose assembly"),
    (("pair", "--config", "tiny.yaml", "--assembly", "loose.nc", "--out", "x.nc",
      "--out-unbreakable", "y.nc"), "needs a compacted assembly"),
])
def test_bad_stage_input_fails_clearly_and_writes_nothing(stages, args, message):
    for name, target in (("negative_target.yaml", -0.1), ("loose_target.yaml", 0.5)):
        config = {"assembly": {**TINY["assembly"], "target_void_ratio": target}}
        (stages / name).write_text(yaml.safe_dump(config))
    done = run("fdem_core", *args, cwd=stages)
    assert done.returncode != 0
    assert message in done.stderr
    assert not (stages / "x.nc").exists() and not (stages / "y.nc").exists()
