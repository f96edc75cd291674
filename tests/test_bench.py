"""The benchmark command (issue 5) runs and prints every field; structure only, no timings.

Performance is measured by ``python -m fdem_core bench``, never by a test: these tests run the
quick configuration (smallest size, few steps) and check that each figure the issue asks for is
printed, reported and sane (positive, counted, consistent), not how large it is.
"""

import copy
import importlib.util
import re

import pytest

from fdem_core.bench import (CASES, benchmark_breakable_packing, build_case, build_size,
                             run_benchmark, write_report)
from fdem_core.cli import main as cli_main

HAS_AKANTU = importlib.util.find_spec("akantu") is not None
QUICK_SIZE = 400


@pytest.fixture(scope="module")
def quick():
    lines = []
    results = run_benchmark(sizes=(QUICK_SIZE,), element_steps=3e4, akantu=True,
                            profile=True, printer=lines.append)
    return results, lines


def test_benchmark_has_cies_and_active_contacts():
    result = benchmark_breakable_packing(n_quads=400, steps=20, warmup=50)
    assert result["n_cie"] > result["n_quads"]  # a CIE on every internal edge
    assert result["contacts"] > 0
    assert result["element_steps_per_second"] > 0


def test_cases_are_what_they_say():
    unbreakable, _ = build_case("unbreakable", QUICK_SIZE)
    breakable, extra = build_case("breakable", QUICK_SIZE)
    biaxial, _ = build_case("biaxial", QUICK_SIZE)
    assert unbreakable.mesh.n_cie == 0 and len(unbreakable.wall_point) == 0
    assert breakable.mesh.n_cie > breakable.mesh.n_elements and len(breakable.wall_point) == 0
    # the breakable mesh is the unbreakable one with its nodes duplicated per element
    assert breakable.mesh.n_elements == extra["mesh"].n_elements == unbreakable.mesh.n_elements
    assert breakable.mesh.n_nodes == 4 * breakable.mesh.n_elements
    assert len(biaxial.wall_point) == 4 and list(biaxial.wall_mode) == [0, 0, 2, 2]
    assert build_size(QUICK_SIZE) == breakable.mesh.n_elements
    with pytest.raises(ValueError, match="case must be one of"):
        build_case("oedometer", QUICK_SIZE)


def test_quick_benchmark_prints_every_field(quick):
    results, lines = quick
    text = "\n".join(lines)
    assert re.search(r"^machine: .+, \d+ logical CPUs .*Numba .* with \d+ threads", text, re.M)
    assert re.search(r"^compilation: first driver call [\d.]+ s .* fresh process", text, re.M)
    for case in CASES:
        for threads in (1, 2):
            assert re.search(rf"^{case} +\d+ quads +\d+ CIEs {threads} thread\(s\) \(used \d\): "
                             r"[\d.]+e[+-]\d+ bulk element-steps/s \(best chunk "
                             r"[\d.]+e[+-]\d+, per CPU-second [\d.]+e[+-]\d+; \d+ steps",
                             text, re.M), \
                (case, threads)
        assert re.search(rf"^{case} +\d+ quads: memory \d+ bytes per bulk element", text, re.M)
    assert re.search(r"^profile, biaxial \d+ quads, 1 thread\(s\), cpu time: [\d.]+ ms per "
                     r"step = bulk", text, re.M)
    targets = [line for line in lines if line.startswith("target: ")]
    assert len(targets) == 5
    assert all(re.search(r"-> (met|not met|not measured)$", line) for line in targets)


def test_quick_benchmark_figures_are_consistent(quick):
    results, _ = quick
    assert {r["case"] for r in results["cases"]} == set(CASES)
    for res in results["cases"]:
        assert res["steps"] >= 10 and res["bytes_per_element"] > 0
        # every thread count did the same work from the same state: bit-identical results
        assert res["bit_identical"], res["case"]
        assert [run["threads"] for run in res["runs"]] == [1, 2]
        for run in res["runs"]:
            assert run["element_steps_per_second"] > 0 and run["seconds"] > 0
        if res["case"] == "unbreakable":
            assert res["n_cie"] == 0
        else:
            assert res["n_cie"] > res["n_quads"]
        if res["case"] == "biaxial":
            assert all(run["contacts"] > 0 for run in res["runs"])
        else:
            assert all(run["contacts"] == 0 for run in res["runs"])
    # CIEs cost memory: the breakable model holds more per bulk element
    per = {r["case"]: r["bytes_per_element"] for r in results["cases"]}
    assert per["breakable"] > per["unbreakable"]
    for entry in results["profile"]["by_threads"]:
        for clock in ("wall", "cpu"):
            prof = entry[clock]
            assert set(prof["phases"]) == {"bulk", "cohesive", "gather", "contact_narrow",
                                           "integration", "contact_broad", "refresh"}
            assert all(value >= 0 for value in prof["phases"].values())
            assert prof["step_seconds"] > 0
    assert results["compile"]["cache_files_after"] > 0  # the kernels are cached for users


@pytest.mark.skipif(not HAS_AKANTU, reason="akantu (optional 'bench' extra) is not installed")
def test_akantu_runs_the_same_mesh(quick):
    results, lines = quick
    comp = results["akantu"][0]
    assert comp["available"]
    # Akantu inserted a cohesive element on exactly the edges where we have CIEs
    assert comp["same_mesh"]
    assert comp["akantu"]["n_cohesive"] == comp["ours"]["n_cohesive"]
    assert comp["akantu"]["quad_integration_points"] == 4
    assert comp["akantu"]["steps"] == comp["steps"]
    assert comp["akantu"]["finite"] and comp["akantu"]["max_displacement"] > 0
    assert comp["ratio"] > 0 and comp["ratio_cpu"] > 0
    # the codes took turns, each timing its own steps: the ratio is that of the total times of
    # equal steps, so it lies within the ratios of the pairs of turns
    ratios = comp["chunk_ratios"]
    assert len(ratios) > 1 and all(r > 0 for r in ratios)
    assert comp["ratio"] == pytest.approx(comp["akantu"]["seconds"] / comp["ours"]["seconds"])
    assert min(ratios) <= comp["ratio"] * (1 + 1e-12) and comp["ratio"] <= max(ratios) * (
        1 + 1e-12)
    assert any(line.startswith("Akantu ") and "ratio" in line and "taking turns" in line
               for line in lines)


@pytest.mark.skipif(not HAS_AKANTU, reason="akantu (optional 'bench' extra) is not installed")
def test_akantu_session_steps_on_request_and_reports_a_failure():
    from fdem_core.bench_akantu import AkantuSession
    from fdem_core.parameters import CohesiveParameters, Material

    sim, extra = build_case("breakable", 50)
    mesh = extra["mesh"]
    cohesive = CohesiveParameters()
    args = (mesh.reference_position, mesh.element_nodes, extra["velocity_gradient"],
            extra["centre"], sim.dt, 2, Material(), cohesive,
            cohesive.tensile_strength / float(sim.kn0.mean()))
    with AkantuSession(*args) as session:
        seconds, cpu_seconds = session.step(3)
        assert seconds > 0 and cpu_seconds >= 0
        session.step(2)
        final = session.finish()
    assert final["steps"] == 5 and final["finite"] and final["max_displacement"] > 0
    assert final["n_quads"] == mesh.n_elements
    # a child that stops says why
    with AkantuSession(*args) as session:
        with pytest.raises(RuntimeError, match="unknown command"):
            session._command("jump 3")


@pytest.mark.skipif(HAS_AKANTU, reason="akantu is installed: the comparison runs instead")
def test_akantu_skipped_when_absent(quick):
    results, lines = quick
    assert not results["akantu"][0]["available"]
    assert any(line.startswith("Akantu: skipped") for line in lines)


def test_report_has_machine_figures_and_targets(quick, tmp_path):
    results, _ = quick
    path = tmp_path / "reports" / "benchmark.md"
    write_report(str(path), results, "python -m fdem_core bench --quick")
    text = path.read_text()
    for heading in ("## Machine", "## Targets", "## Compilation", "## Throughput",
                    "## Akantu", "## Profile", "## Raw figures"):
        assert heading in text
    assert results["machine"]["cpu_model"] in text
    for target in results["targets"]:
        assert f"**{target['status']}**" in text
    # with a minimum run length, the report names it and the thread count it was timed on
    longer = copy.deepcopy(results)
    longer["settings"]["min_seconds"] = 2.0
    longer["settings"]["threads"] = [2, 1]
    write_report(str(path), longer, "python -m fdem_core bench")
    assert "raised where a run on 1 thread(s) (the fewest) would take less than 2 s" in \
        path.read_text()


def test_cli_quick_writes_report(tmp_path, capsys):
    report = tmp_path / "benchmark.md"
    assert cli_main(["bench", "--quick", "--cases", "unbreakable", "--threads", "1",
                     "--no-akantu", "--no-profile", "--report", str(report),
                     "--element-steps", "2e4"]) == 0
    out = capsys.readouterr().out
    assert "unbreakable" in out and "bulk element-steps/s" in out
    text = report.read_text()
    assert "Akantu" in text
    # --quick keeps the minimum run length off, and the report says so
    assert "not raised for short runs (--min-seconds 0)" in text and "less than 0 s" not in text


def test_min_seconds_lengthens_only_the_runs_that_would_be_too_short():
    from fdem_core.bench import time_case

    plain = time_case("unbreakable", QUICK_SIZE, threads=(1,), element_steps=1e4)
    assert plain["probe_steps"] == 0
    assert plain["steps"] == round(1e4 / plain["n_quads"])
    assert plain["runs"][0]["seconds"] < 0.2  # a run too short to time on a shared machine
    longer = time_case("unbreakable", QUICK_SIZE, threads=(1,), element_steps=1e4,
                       min_seconds=0.5)
    assert longer["probe_steps"] > 0
    assert longer["steps"] > 5 * plain["steps"]
    # about min_seconds (the probe's speed is the run's, give or take the machine's noise)
    assert longer["runs"][0]["seconds"] > 0.1
    # a run already longer than min_seconds is left as element_steps sets it
    same = time_case("unbreakable", QUICK_SIZE, threads=(1,), element_steps=1e4,
                     min_seconds=1e-6)
    assert same["steps"] == plain["steps"] and same["probe_steps"] > 0


def test_cli_refuses_a_negative_min_seconds(capsys):
    assert cli_main(["bench", "--quick", "--cases", "unbreakable", "--threads", "1",
                     "--no-akantu", "--no-profile", "--min-seconds", "-1"]) != 0
    assert "--min-seconds" in capsys.readouterr().err
