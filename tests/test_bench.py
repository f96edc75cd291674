"""The benchmark command (issue 5) runs and prints every field; structure only, no timings.

Performance is measured by ``python -m fdem_core bench``, never by a test: these tests run the
quick configuration (smallest size, few steps) and check that each figure the issue asks for is
printed, reported and sane (positive, counted, consistent), not how large it is.
"""

import copy
import importlib.util
import re
import time

import pytest

from fdem_core.bench import (CASES, benchmark_breakable_packing, build_case, build_size,
                             run_benchmark, scaling_comparison, write_report)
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
        # the step and the phases were measured by turns, chunk after chunk
        assert entry["chunks"] == results["profile"]["steps"] // results["profile"]["chunk"] > 1
        for clock in ("wall", "cpu"):
            prof = entry[clock]
            assert set(prof["phases"]) == {"bulk", "cohesive", "gather", "contact_narrow",
                                           "contact_bookkeeping", "contact_dashpot",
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
    assert len(comp["chunk_ratios"]) > 1 and all(r > 0 for r in comp["chunk_ratios"])
    # ours with its default damping, timed in the same turns
    assert comp["ratio_damped"] > 0
    assert len(comp["chunk_ratios_damped"]) == len(comp["chunk_ratios"])
    assert any(line.startswith("Akantu ") and "ratio" in line and "taking turns" in line
               and "both undamped" in line and "default damping" in line for line in lines)


def test_the_akantu_comparison_takes_turns_and_counts_each_codes_elements(monkeypatch):
    """With a stand-in for the Akantu child (this runs without Akantu): the codes warm up,
    then run the same chunks by turns, ours (undamped, as Akantu, and with damping) before
    Akantu in every other chunk and after it in the others, and Akantu's throughput counts
    Akantu's elements."""
    import fdem_core.bench_akantu as bench_akantu
    from fdem_core.bench import akantu_comparison
    from fdem_core.simulation import Simulation

    calls = []
    spins = []
    akantu_dt = []

    class StandIn:
        def __init__(self, position, element_nodes, velocity_gradient, centre, dt, warmup,
                     material, cohesive, delta_0):
            calls.append(("akantu warm-up", warmup))
            akantu_dt.append(dt)
            self.n_quads = 2 * len(element_nodes)  # not our count: the figures must use it
            self.steps = 0

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            pass

        def step(self, n, spin_seconds=0.0):
            calls.append(("akantu", n))
            spins.append(("akantu", spin_seconds))
            self.steps += n
            return 0.01 * n, 0.01 * n  # 10 ms per step

        def finish(self):
            return {"n_quads": self.n_quads, "n_cohesive": 0, "n_nodes": 0,
                    "steps": self.steps, "quad_integration_points": 4,
                    "cohesive_integration_points": 2, "setup_seconds": 0.0, "finite": True,
                    "max_displacement": 1.0}

    original_run = Simulation.run

    def run(self, n_steps, *args, **kwargs):
        calls.append(("ours" if self.damping_beta == 0.0 else "ours damped", n_steps))
        return original_run(self, n_steps, *args, **kwargs)

    monkeypatch.setattr(bench_akantu, "AkantuSession", StandIn)
    monkeypatch.setattr(bench_akantu, "akantu_available", lambda: "stand-in")
    def spin(seconds):
        spins.append(("ours", seconds))
        time.sleep(0.05)  # long against the timed steps of this tiny model

    monkeypatch.setattr(bench_akantu, "spin", spin)
    monkeypatch.setattr(Simulation, "run", run)
    comp = akantu_comparison(50, steps=11, warmup=3, chunks=4)
    assert calls[:3] == [("ours", 3), ("ours damped", 3), ("akantu warm-up", 3)]
    turns = calls[3:]
    assert len(turns) == 12 and sum(n for _, n in turns) == 3 * 11
    for k in range(4):
        chunk = turns[3 * k:3 * k + 3]
        assert len({n for _, n in chunk}) == 1  # the same chunk for all
        assert [name for name, _ in chunk] == (["ours", "akantu", "ours damped"] if k % 2 == 0
                                               else ["ours damped", "akantu", "ours"])
    assert comp["akantu"]["steps"] == comp["steps"] == 11
    n_akantu = 2 * comp["n_quads"]
    assert comp["akantu"]["element_steps_per_second"] == pytest.approx(n_akantu / 0.01)
    for suffix, key in (("", "ours"), ("_damped", "ours_damped")):
        assert comp["ratio" + suffix] == pytest.approx(comp[key]["element_steps_per_second"]
                                                       / (n_akantu / 0.01))
        assert len(comp["chunk_ratios" + suffix]) == 4
    assert comp["ours"]["damping"] == "none" and comp["ours_damped"]["dt"] < comp["dt"]
    # every timed turn starts after a busy wait in the process that runs it
    assert len(spins) == len(turns)
    assert [who for who, _ in spins] == [
        "akantu" if name == "akantu" else "ours" for name, _ in turns]
    assert all(seconds > 0 for _, seconds in spins)
    # ... and is not timed: each of our models had 4 turns, each after a 0.05 s wait
    for key in ("ours", "ours_damped"):
        assert comp[key]["seconds"] < 4 * 0.05
    # Akantu steps with the time step of our undamped model
    assert akantu_dt == [comp["dt"]] == [comp["ours"]["dt"]]
    assert not comp["same_mesh"]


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
        # the busy wait before the steps is not timed
        start = time.perf_counter()
        seconds, _ = session.step(2, 0.3)
        assert time.perf_counter() - start >= 0.3 > seconds
        final = session.finish()
    assert final["steps"] == 5 and final["finite"] and final["max_displacement"] > 0
    assert final["n_quads"] == mesh.n_elements
    # a child that stops says why, and a stopped child is ended and cleaned up
    with AkantuSession(*args) as session:
        with pytest.raises(RuntimeError, match="(?s)it stopped.*unknown command"):
            session._command("jump 3")
        with pytest.raises(RuntimeError, match="it stopped"):
            session.step(1)


def test_spin_keeps_the_cpu_busy():
    from fdem_core.bench_akantu import spin

    start, cpu = time.perf_counter(), time.process_time()
    spin(0.05)
    wall = time.perf_counter() - start
    assert wall >= 0.05
    assert time.process_time() - cpu > 0.2 * wall  # busy, not asleep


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
    longer["settings"]["min_chunk_steps"] = 50
    write_report(str(path), longer, "python -m fdem_core bench")
    text = path.read_text()
    assert "raised where a run on 1 thread(s) (the fewest) would take less than 2 s" in text
    assert "and to at least 50 steps per chunk" in text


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


def test_min_chunk_steps_lengthens_the_chunks_of_a_short_run():
    from fdem_core.bench import time_case

    plain = time_case("unbreakable", QUICK_SIZE, threads=(1,), element_steps=1e4)
    assert plain["steps"] < 5 * 20
    longer = time_case("unbreakable", QUICK_SIZE, threads=(1,), element_steps=1e4,
                       min_chunk_steps=20)
    assert longer["steps"] == 5 * 20 and longer["runs"][0]["chunks"] == 5
    # a run with chunks long enough already is left as it is
    same = time_case("unbreakable", QUICK_SIZE, threads=(1,), element_steps=1e4,
                     min_chunk_steps=2)
    assert same["steps"] == plain["steps"]


@pytest.mark.parametrize("option", ["--min-seconds", "--min-chunk-steps"])
def test_cli_refuses_a_negative_minimum(capsys, option):
    assert cli_main(["bench", "--quick", "--cases", "unbreakable", "--threads", "1",
                     "--no-akantu", "--no-profile", option, "-1"]) != 0
    assert option in capsys.readouterr().err


def test_the_sizes_take_turns_in_chunks_of_about_the_same_length():
    res = scaling_comparison("biaxial", QUICK_SIZE // 4, QUICK_SIZE, threads=(1, 2),
                             chunk_seconds=0.05, rounds=3)
    assert res["case"] == "biaxial" and res["n_quads"][1] > 2 * res["n_quads"][0]
    assert [run["threads"] for run in res["by_threads"]] == [1, 2]
    for run in res["by_threads"]:
        small_steps, large_steps = run["steps_per_chunk"]
        assert small_steps > large_steps >= 2  # a smaller model takes more steps per chunk
        assert all(rate > 0 for rate in run["element_steps_per_second"])
        assert len(run["pair_ratios"]) == 3
        small_rate, large_rate = run["element_steps_per_second"]
        assert run["ratio"] == pytest.approx(large_rate / small_rate)
    with pytest.raises(ValueError, match="rounds must be >= 1"):
        scaling_comparison("unbreakable", 100, 400, rounds=0)
    # chunks long enough for the larger model to take at least min_chunk_steps
    res = scaling_comparison("unbreakable", QUICK_SIZE // 4, QUICK_SIZE, threads=(1,),
                             chunk_seconds=1e-4, rounds=2, min_chunk_steps=30)
    small_steps, large_steps = res["by_threads"][0]["steps_per_chunk"]
    assert large_steps >= 29 and small_steps > large_steps


def test_the_scaling_target_is_judged_on_the_sizes_taking_turns(tmp_path):
    results = run_benchmark(sizes=(QUICK_SIZE // 5, QUICK_SIZE), cases=("unbreakable",),
                            threads=(1,), element_steps=2e4, akantu=False, profile=False,
                            printer=lambda line: None)
    (entry,) = results["scaling"]
    (run,) = entry["by_threads"]
    target = next(t for t in results["targets"] if "within 25 %" in t["target"])
    assert target["measured"].startswith(f"sizes taking turns: unbreakable 1T "
                                         f"{run['ratio'] - 1.0:+.0%}")
    assert "timed apart" in target["measured"]
    assert target["status"] == ("met" if abs(run["ratio"] - 1.0) <= 0.25 else "not met")
    path = tmp_path / "benchmark.md"
    write_report(str(path), results, "python -m fdem_core bench")
    text = path.read_text()
    assert "## Size scaling, the sizes taking turns" in text
    assert f"| unbreakable | 1 | {entry['n_quads'][0]} / {entry['n_quads'][1]} |" in text
