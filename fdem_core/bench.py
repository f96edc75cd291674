"""Throughput benchmark of the time-step driver (issue 5): bulk element-steps per second.

Three cases, each on a square packing of equal discs (about ``n_quads`` quads in all):

``unbreakable``
    The discs as they are (nodes shared inside each disc), apart from each other and drifting
    apart under an initial velocity field ``v = L (x - c)`` (expansion plus shear), so every quad
    deforms while no contact forms: the cost of the bulk elements (plus the Verlet check).
``breakable``
    The same mesh with a CIE on every internal edge (:func:`insert_cohesive_elements`), the
    same velocity field, no contact: bulk plus CIEs. This is also the mesh given to Akantu.
``biaxial``
    The breakable discs packed touching and pressed into each other by a small overlap (0.2 %
    of the diameter), between rigid platens (the top one moving down) and two lateral walls
    held at the confining pressure: contact, CIE softening and failure, the contact-surface
    refreshes they trigger and the broad phase are all active while the steps are timed.

All three cases use the default stiffness-proportional damping of bulk elements and CIEs.
Akantu runs its model undamped, so the Akantu comparison times our breakable model without
damping (both undamped: the ratio the target is judged on) and, in the same turns, with the
default damping (:func:`akantu_comparison`).

Each case is built once, run for a few warm-up steps, copied, and the copies stepped for the
same number of steps on each thread count: the runs do the same work, and the benchmark checks
that they end bit-identical. Compilation (or loading the compiled kernels from Numba's cache,
see :mod:`fdem_core._numba_cache`) is timed apart, on a tiny model, before any case.
"""

from __future__ import annotations

import copy
import json
import math
import os
import platform
import subprocess
import sys
import time

import numpy as np

from .mesh import combine_meshes, insert_cohesive_elements
from .meshing import mesh_disc
from .parameters import CohesiveParameters, Material, SolverParameters
from .simulation import Simulation

__all__ = ["CASES", "DEFAULT_SIZES", "benchmark_breakable_packing", "build_case", "cpu_model",
           "disc_packing", "machine", "model_bytes", "run_benchmark", "scaling_comparison",
           "time_case", "write_report"]

CASES = ("unbreakable", "breakable", "biaxial")
#: About 1e3, 1e4 and 1e5 quads (the packings round to a square number of discs).
DEFAULT_SIZES = (1_000, 10_000, 100_000)
#: Bulk element-steps timed per case and thread count: a few seconds at about 1e6 per second.
DEFAULT_ELEMENT_STEPS = 4_000_000
#: Shortest timed run (s, on the fewest threads): a cheap case gets more steps than
#: ``element_steps`` gives, since the speed of a shared machine changes over seconds (runs of
#: 0.4 s were seen 40 % apart).
DEFAULT_MIN_SECONDS = 2.0
#: Fewest steps per chunk (a ``run()`` call) of a timed run: the biaxial protocol calls the
#: driver every 100 steps, and each call costs more than its steps (the Python call, the last
#: step, which records every stress and energy); in chunks of a dozen steps, as a 1e5-quad run
#: of a few seconds would have, that cost weighs more than in any real run.
DEFAULT_MIN_CHUNK_STEPS = 50

# Initial velocity gradient of the contact-free cases (1/s): expansion (so the discs drift
# apart) plus shear; strains stay elastic and far below the CIE strength over the timed steps.
_VELOCITY_GRADIENT = np.array([[0.5, 0.25], [0.15, 0.5]])
_BIAXIAL_OVERLAP = 0.002  # disc overlap / diameter in the biaxial case
_CONFINING_PRESSURE = 1e6  # Pa
_PLATEN_SPEED = 0.5  # m/s
_BIAXIAL_WARMUP = 200  # steps: past the first failures, into sustained contact and fracture
_FREE_WARMUP = 10
#: Busy wait (s) before each timed turn of the Akantu comparison, in the process that runs it
#: (bench_akantu.spin): in a probe, after waiting for Akantu's turn, the first ~50 ms of our
#: steps ran 1.4-1.6x slower, and 0.1 s of busy waiting first removed that. Over whole
#: comparisons the difference was within the run-to-run noise (ratio at 1200 quads 12.90
#: without, 13.08 with, medians of 3 runs by turns); kept so that no turn starts cold.
_TURN_SPIN_SECONDS = 0.1


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo, or the platform's processor string."""
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _load() -> str:
    try:
        return ", ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "unknown"


def machine() -> dict:
    """The machine and the software that ran the benchmark."""
    import numba

    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        affinity = os.cpu_count()
    return {
        "cpu_model": cpu_model(), "logical_cpus": os.cpu_count(), "usable_cpus": affinity,
        "numba_threads": numba.config.NUMBA_NUM_THREADS,
        "threading_layer": numba.config.THREADING_LAYER,
        "python": platform.python_version(), "numpy": np.__version__,
        "numba": numba.__version__, "platform": platform.platform(),
        "numba_cache_dir": numba.config.CACHE_DIR, "load_average": _load(),
        # Settings that change parallel speed a lot on a loaded machine (see the report).
        "environment": {name: os.environ.get(name, "") for name in (
            "NUMBA_NUM_THREADS", "NUMBA_THREADING_LAYER", "OMP_WAIT_POLICY", "GOMP_SPINCOUNT",
            "OMP_NUM_THREADS")},
    }


def disc_packing(n_quads: int, diameter: float = 0.015, elements_per_diameter: int = 10,
                 gap: float = 0.02):
    """A square packing of equal discs with about ``n_quads`` quads in all.

    Parameters
    ----------
    n_quads : int
        Wanted number of quads; the packing has a square number of discs, so the count is
        rounded.
    diameter : float
        Disc diameter (m).
    elements_per_diameter : int
        Diameter over the target quad size.
    gap : float
        Gap between neighbouring discs over the diameter; negative for overlapping discs.

    Returns
    -------
    mesh : Mesh
        The unbreakable packing, one body per disc.
    width, height : float
        Size of the packing's bounding box (m); its lower-left corner is at (0, 0).
    """
    nodes, quads = mesh_disc(diameter, diameter / elements_per_diameter)
    per_row = max(1, int(round(np.sqrt(max(n_quads, 1) / len(quads)))))
    pitch = diameter * (1.0 + gap)
    parts = []
    for row in range(per_row):
        for col in range(per_row):
            centre = np.array([(col + 0.5) * pitch, (row + 0.5) * pitch])
            parts.append((nodes + centre, quads))
    return combine_meshes(parts), per_row * pitch, per_row * pitch


def build_case(case: str, n_quads: int, damping_kind: str = "stiffness"):
    """The model of one benchmark case, before its first step.

    Parameters
    ----------
    case : str
        One of :data:`CASES`.
    n_quads : int
        Approximate number of quads.
    damping_kind : {'stiffness', 'local', 'none'}
        Numerical damping of the model (:class:`SolverParameters`; default coefficient).

    Returns
    -------
    sim : Simulation
    extra : dict
        ``mesh`` (the unbreakable mesh), ``centre`` and ``velocity_gradient`` of the initial
        velocity field (contact-free cases), ``setup_seconds``.
    """
    if case not in CASES:
        raise ValueError(f"case must be one of {CASES}, got {case!r}")
    start = time.perf_counter()
    material = Material()
    solver = SolverParameters(damping_kind=damping_kind)
    extra = {}
    if case in ("unbreakable", "breakable"):
        mesh, width, height = disc_packing(n_quads)
        model_mesh = mesh if case == "unbreakable" else insert_cohesive_elements(mesh)
        sim = Simulation(model_mesh, material, solver=solver)
        centre = np.array([0.5 * width, 0.5 * height])
        sim.velocity[:] = (sim.position - centre) @ _VELOCITY_GRADIENT.T
        extra.update(mesh=mesh, centre=centre, velocity_gradient=_VELOCITY_GRADIENT.copy())
    else:
        mesh, _, _ = disc_packing(n_quads, gap=-_BIAXIAL_OVERLAP)
        breakable = insert_cohesive_elements(mesh)
        sim = Simulation(breakable, material, solver=solver)
        low = breakable.reference_position.min(axis=0)
        high = breakable.reference_position.max(axis=0)
        sim.add_wall((0.0, low[1]), (0.0, 1.0))
        sim.add_wall((0.0, high[1]), (0.0, -1.0), velocity=(0.0, -_PLATEN_SPEED))
        height = high[1] - low[1]
        # Lateral walls pushed by sigma_3 times the height; a light wall (a twentieth of the
        # sample's mass) follows the sample closely.
        wall_mass = 0.05 * float(sim.mass.sum())
        for point, normal in (((low[0], 0.0), (1.0, 0.0)), ((high[0], 0.0), (-1.0, 0.0))):
            wall = sim.add_wall(point, normal)
            sim.set_wall_pressure(wall, _CONFINING_PRESSURE * height, mass=wall_mass,
                                  max_speed=5.0)
        extra["mesh"] = mesh
    extra["setup_seconds"] = time.perf_counter() - start
    return sim, extra


def model_bytes(sim) -> int:
    """Bytes held by the NumPy arrays of a model (state, mesh, CIE state, contact lists)."""
    seen = set()
    total = 0
    for holder in (sim, sim.mesh, sim.cie_state):
        for value in vars(holder).values():
            if isinstance(value, np.ndarray) and id(value) not in seen:
                seen.add(id(value))
                total += value.nbytes
    return total


class _RefreshCounter:
    """Counts and times the contact-surface refreshes of a model (Python work between driver
    calls, after a CIE failure or release)."""

    def __init__(self, sim):
        self.calls = 0
        self.seconds = 0.0
        self.cpu_seconds = 0.0
        original = sim._refresh_contact_surfaces

        def counted():
            start = time.perf_counter()
            cpu = time.process_time()
            original()
            self.seconds += time.perf_counter() - start
            self.cpu_seconds += time.process_time() - cpu
            self.calls += 1

        sim._refresh_contact_surfaces = counted


def _spread(values) -> str:
    """``median m (min a, max b)`` of a list of ratios."""
    return (f"median {float(np.median(values)):.2f} (min {min(values):.2f}, "
            f"max {max(values):.2f})")


def _chunk_sizes(steps: int, chunks: int) -> list[int]:
    """``steps`` split into at most ``chunks`` near-equal chunks of at least 2 steps (a chunk
    also pays a ``run()`` call), in which the runs compared take turns."""
    n_chunks = max(1, min(chunks, steps // 2))
    bounds = np.linspace(0, steps, n_chunks + 1).astype(int)
    return [int(b - a) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _timed_run(sim, n_steps: int) -> tuple[float, float]:
    """Run ``n_steps`` steps of ``sim``; their (wall, CPU) seconds."""
    start = time.perf_counter()
    cpu = time.process_time()
    sim.run(n_steps)
    return time.perf_counter() - start, time.process_time() - cpu


def _steps_for(n_quads: int, element_steps: float, min_steps: int = 10) -> int:
    return max(min_steps, int(round(element_steps / max(n_quads, 1))))


def time_case(case: str, n_quads: int, threads=(1, 2), element_steps=DEFAULT_ELEMENT_STEPS,
              steps: int | None = None, chunks: int = 5, min_seconds: float = 0.0,
              min_chunk_steps: int = 0) -> dict:
    """Time one case on each thread count; the runs start from one state and do the same work.

    Parameters
    ----------
    case : str
        One of :data:`CASES`.
    n_quads : int
        Approximate number of bulk quads.
    threads : sequence of int
        Numba thread counts to time (capped at ``NUMBA_NUM_THREADS``).
    element_steps : float
        Bulk element-steps per timed run: ``steps = element_steps / n_quads`` (at least 10).
    steps : int, optional
        Timed steps, overriding ``element_steps``.
    chunks : int
        The timed steps are run in this many chunks, the thread counts taking turns chunk by
        chunk (same background load for each count on a shared machine).
    min_seconds : float
        Unless ``steps`` is given, the timed steps are raised so that a run on the fewest
        threads takes about this long (s), from the time of a probe after the warm-up (its
        steps are warm-up too, ``probe_steps``); 0 keeps ``element_steps``.
    min_chunk_steps : int
        Unless ``steps`` is given, the timed steps are raised to at least this many per chunk
        (:data:`DEFAULT_MIN_CHUNK_STEPS`); 0 keeps them.

    Returns
    -------
    dict
        ``case, n_quads, n_cie, n_nodes, steps, warmup, setup_seconds, bytes,
        bytes_per_element, runs`` (one dict per thread count: ``threads, threads_used,
        seconds, element_steps_per_second`` (all steps), ``best_chunk_element_steps_per_second``
        (the least disturbed chunk), ``cpu_seconds, element_steps_per_cpu_second, chunks,
        broken_cie_during, cies_damaging`` (CIEs whose damage grew), ``contacts, refreshes,
        refresh_seconds``) and ``bit_identical`` (final positions of all runs equal).
    """
    import numba

    sim, extra = build_case(case, n_quads)
    warmup = _BIAXIAL_WARMUP if case == "biaxial" else _FREE_WARMUP
    sim.run(warmup)
    saved = numba.get_num_threads()
    counts = [max(1, min(int(count), numba.config.NUMBA_NUM_THREADS)) for count in threads]
    probe_steps = 0
    if steps is not None:
        steps = int(steps)
    else:
        steps = _steps_for(sim.mesh.n_elements, element_steps)
        if min_seconds > 0.0:
            probe_steps = max(2, steps // 10)
            numba.set_num_threads(min(counts))
            try:
                start = time.perf_counter()
                sim.run(probe_steps)
                per_step = (time.perf_counter() - start) / probe_steps
            finally:
                numba.set_num_threads(saved)
            steps = max(steps, int(math.ceil(min_seconds / max(per_step, 1e-9))))
        steps = max(steps, int(min_chunk_steps) * chunks)
    sims = [copy.deepcopy(sim) for _ in counts]
    counters = [_RefreshCounter(run_sim) for run_sim in sims]
    broken_before = int(sim.cie_failed.sum())
    damage_before = sim.cie_damage.copy()
    # The steps are run in chunks, the thread counts taking turns, so that every count sees
    # the same background load of a shared machine; the best chunk is the least disturbed.
    chunk_seconds = [[] for _ in counts]
    try:
        for n in _chunk_sizes(steps, chunks):
            for j, (count, run_sim) in enumerate(zip(counts, sims, strict=True)):
                numba.set_num_threads(count)
                chunk_seconds[j].append((n, *_timed_run(run_sim, n)))
    finally:
        numba.set_num_threads(saved)
    runs = []
    for count, run_sim, counter, timed in zip(counts, sims, counters, chunk_seconds,
                                              strict=True):
        # The driver uses at most one thread per Simulation.items_per_thread elements + CIEs.
        work = run_sim.mesh.n_elements + run_sim.mesh.n_cie
        seconds = sum(t for _, t, _ in timed)
        cpu_seconds = sum(c for _, _, c in timed)
        best = max(n / t for n, t, _ in timed)
        runs.append({
            "threads": count, "threads_used": max(1, min(count, work // run_sim.items_per_thread)),
            "seconds": seconds, "cpu_seconds": cpu_seconds,
            "element_steps_per_second": run_sim.mesh.n_elements * steps / seconds,
            "best_chunk_element_steps_per_second": run_sim.mesh.n_elements * best,
            # Per second of CPU time of the process (all its threads): on a loaded machine,
            # the 1-thread figure is what an idle core would give.
            "element_steps_per_cpu_second": run_sim.mesh.n_elements * steps / max(
                cpu_seconds, 1e-12),
            "cies_damaging": int(np.count_nonzero(run_sim.cie_damage > damage_before)),
            "chunks": len(timed),
            "broken_cie_during": int(run_sim.cie_failed.sum()) - broken_before,
            "contacts": len(run_sim.contacts()["node"]),
            "refreshes": counter.calls, "refresh_seconds": counter.seconds,
        })
    finals = [run_sim.position for run_sim in sims]
    nbytes = model_bytes(sim)
    result = {
        "case": case, "n_quads": sim.mesh.n_elements, "n_cie": sim.mesh.n_cie,
        "n_nodes": sim.mesh.n_nodes, "steps": steps, "warmup": warmup,
        "probe_steps": probe_steps, "dt": sim.dt,
        "setup_seconds": extra["setup_seconds"], "bytes": nbytes,
        "bytes_per_element": nbytes / sim.mesh.n_elements, "runs": runs,
        "bit_identical": all(np.array_equal(finals[0], f) for f in finals[1:]),
        "broken_cie_at_start": int(sim.cie_failed.sum()),
    }
    return result


#: Seconds of each chunk of the size comparison (:func:`scaling_comparison`).
SCALING_CHUNK_SECONDS = 0.5
#: Turns of each size in the size comparison.
SCALING_ROUNDS = 6


def scaling_comparison(case: str, small: int, large: int, threads=(1, 2),
                       chunk_seconds: float = SCALING_CHUNK_SECONDS,
                       rounds: int = SCALING_ROUNDS, min_chunk_steps: int = 0) -> dict:
    """Throughput of one case at two sizes, the sizes taking turns: is the cost per step linear?

    Timed minutes apart (as the throughput table is, size after size), two sizes see different
    loads of a shared machine, whose speed changes by tens of per cent over minutes, and their
    ratio says more about the load than about the code. Here both models are built and warmed
    up as in :func:`time_case`, then for each thread count they run by turns, ``rounds``
    chunks each (the smaller first in every other round), under the same load. A chunk is
    about ``chunk_seconds`` long at either size (its steps are set from a probe), so what each
    ``run()`` call costs besides its steps (its last, recording step, the Python call) weighs
    the same at both sizes.

    Parameters
    ----------
    case : str
        One of :data:`CASES`.
    small, large : int
        Approximate numbers of quads of the two models.
    threads : sequence of int
        Numba thread counts (capped at ``NUMBA_NUM_THREADS``).
    chunk_seconds : float
        Wall seconds per chunk (at least 2 steps).
    rounds : int
        Chunks of each size per thread count.
    min_chunk_steps : int
        The chunks are made longer where the larger model's would have fewer steps than this
        (:data:`DEFAULT_MIN_CHUNK_STEPS`), at both sizes alike.

    Returns
    -------
    dict
        ``case``, ``n_quads`` (small, large), ``by_threads``: per thread count ``threads``,
        ``steps_per_chunk`` and ``element_steps_per_second`` (small, large; over all their
        chunks), ``ratio`` (large over small) and ``pair_ratios`` (the same per round).
    """
    import numba

    if rounds < 1 or chunk_seconds <= 0.0:
        raise ValueError(f"rounds must be >= 1 and chunk_seconds > 0, got {rounds} and "
                         f"{chunk_seconds}")
    sims = []
    for size in (small, large):
        sim, _ = build_case(case, size)
        sim.run(_BIAXIAL_WARMUP if case == "biaxial" else _FREE_WARMUP)
        sims.append(sim)
    saved = numba.get_num_threads()
    out = {"case": case, "n_quads": [sim.mesh.n_elements for sim in sims],
           "chunk_seconds": chunk_seconds, "min_chunk_steps": int(min_chunk_steps),
           "rounds": rounds, "by_threads": []}
    try:
        for count in threads:
            count = max(1, min(int(count), numba.config.NUMBA_NUM_THREADS))
            numba.set_num_threads(count)
            runs = [copy.deepcopy(sim) for sim in sims]
            per_step = []
            for run_sim in runs:
                # a probe of at least a tenth of a chunk and 20 ms (shorter, a small model's
                # time per step is mostly noise; its steps are warm-up too)
                probe = 3
                wall, _ = _timed_run(run_sim, probe)
                while wall < max(0.1 * chunk_seconds, 0.02) and probe < 100_000:
                    probe *= 4
                    wall, _ = _timed_run(run_sim, probe)
                per_step.append(max(wall, 1e-9) / probe)
            seconds_per_chunk = max(chunk_seconds, int(min_chunk_steps) * per_step[1])
            steps = [max(2, int(round(seconds_per_chunk / t))) for t in per_step]
            seconds = [[], []]
            for r in range(rounds):
                for j in ((0, 1) if r % 2 == 0 else (1, 0)):
                    seconds[j].append(_timed_run(runs[j], steps[j])[0])
            rates = [sim.mesh.n_elements * n * rounds / sum(t)
                     for sim, n, t in zip(runs, steps, seconds, strict=True)]
            pair_ratios = [(sims[1].mesh.n_elements * steps[1] / t_large)
                           / (sims[0].mesh.n_elements * steps[0] / t_small)
                           for t_small, t_large in zip(*seconds, strict=True)]
            out["by_threads"].append({"threads": count, "steps_per_chunk": steps,
                                      "element_steps_per_second": rates,
                                      "ratio": rates[1] / rates[0],
                                      "pair_ratios": pair_ratios})
    finally:
        numba.set_num_threads(saved)
    return out


def _cache_files(folder: str) -> int:
    # Numba keeps one sub-folder per source folder under its cache directory.
    return sum(name.endswith(".nbi") for _, _, names in os.walk(folder) for name in names)


def compile_time() -> dict:
    """Time the first driver call in this process (compilation, or loading from the cache),
    and the same in a fresh process (which finds the cache this process left).

    Returns
    -------
    dict
        ``first_call_seconds`` (this process), ``cache_files_before``, ``cache_files_after``,
        ``fresh_process_first_call_seconds``, ``cache_dir``.
    """
    import numba

    folder = numba.config.CACHE_DIR
    before = _cache_files(folder)
    sim, _ = build_case("biaxial", 50)
    start = time.perf_counter()
    sim.run(1)
    first = time.perf_counter() - start
    after = _cache_files(folder)
    code = ("import time; from fdem_core.bench import build_case; sim, _ = build_case("
            "'biaxial', 50); t = time.perf_counter(); sim.run(1); "
            "print(time.perf_counter() - t)")
    package_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [package_root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=600)
    try:
        fresh = float(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        fresh = float("nan")
    return {"first_call_seconds": first, "cache_files_before": before,
            "cache_files_after": after, "fresh_process_first_call_seconds": fresh,
            "cache_dir": folder}


def akantu_comparison(n_quads: int, steps: int | None = None,
                      element_steps=DEFAULT_ELEMENT_STEPS, warmup: int = _FREE_WARMUP,
                      chunks: int = 8) -> dict:
    """Akantu and us on the same breakable mesh, same steps, one thread each, taking turns.

    Akantu's model is undamped (elastic bulk, bilinear cohesive law), so ours is timed
    undamped too (``ours``, the ratio the target is judged on), and, in the
    same turns, with our default stiffness-proportional damping of bulk and CIEs
    (``ours_damped``, the ``breakable`` case of the throughput table), which adds work
    Akantu does not do. All models start from the same initial velocity field and run
    ``warmup`` untimed steps; the timed steps are then run in ``chunks`` chunks, the three
    models by turns (ours before Akantu in every other chunk, after it in the others), so that
    on a shared machine, whose speed changes over seconds, all are timed under the same load.
    Each turn is timed after :data:`_TURN_SPIN_SECONDS` of busy waiting in the process that
    runs it (:func:`fdem_core.bench_akantu.spin`). Akantu steps with the time step of the
    undamped model.

    Parameters
    ----------
    n_quads : int
        Approximate number of quads.
    steps : int, optional
        Timed steps of each code (default ``element_steps / n_quads``, at least 10); the
        benchmark passes the steps of its ``breakable`` case at this size.
    warmup : int
        Untimed steps of each code before the timed ones.
    chunks : int
        Turns of each code.

    Returns
    -------
    dict
        ``available`` (False, with ``reason``, when Akantu cannot be imported); otherwise
        ``ours``, ``ours_damped`` and ``akantu`` figures (each with its
        ``element_steps_per_second`` and ``element_steps_per_cpu_second`` over all its timed
        steps), ``ratio`` and ``ratio_cpu`` (ours undamped / Akantu), ``chunk_ratios`` (the
        same per chunk: each pair of turns), ``ratio_damped``, ``ratio_damped_cpu`` and
        ``chunk_ratios_damped`` (the same for ours with damping), the counts of quads and
        cohesive elements of each code and their quadrature points, ``same_mesh``.
    """
    import numba

    from . import bench_akantu
    from .cohesive import penalty_stiffness

    version = bench_akantu.akantu_available()
    if version is None:
        return {"available": False, "reason": "akantu is not installed (pip install "
                "'fdem-lab[bench]' or pip install akantu)"}
    sim, extra = build_case("breakable", n_quads, damping_kind="none")
    damped, _ = build_case("breakable", n_quads)
    steps = _steps_for(sim.mesh.n_elements, element_steps) if steps is None else int(steps)
    material = sim.material
    cohesive = CohesiveParameters()
    mesh = extra["mesh"]
    # Our penalty kn0 = beta E / h varies with the local size h; Akantu's bilinear law has one
    # elastic stiffness sigma_c / delta_0: give it our mean kn0.
    kn0 = float(np.mean(sim.kn0)) if sim.mesh.n_cie else float(penalty_stiffness(
        material.youngs_modulus, material.poisson_ratio, 1.5e-3, cohesive.penalty_factor)[0])
    delta_0 = cohesive.tensile_strength / kn0
    saved = numba.get_num_threads()
    times = {"ours": [], "akantu": [], "ours_damped": []}
    try:
        numba.set_num_threads(1)
        sim.run(warmup)
        damped.run(warmup)
        with bench_akantu.AkantuSession(mesh.reference_position, mesh.element_nodes,
                                        extra["velocity_gradient"], extra["centre"], sim.dt,
                                        warmup, material, cohesive, delta_0) as session:

            def ours_turn(model, n):
                bench_akantu.spin(_TURN_SPIN_SECONDS)
                return _timed_run(model, n)

            turns = {"ours": lambda n: ours_turn(sim, n),
                     "akantu": lambda n: session.step(n, _TURN_SPIN_SECONDS),
                     "ours_damped": lambda n: ours_turn(damped, n)}
            for k, n in enumerate(_chunk_sizes(steps, chunks)):
                for name in (("ours", "akantu", "ours_damped") if k % 2 == 0 else
                             ("ours_damped", "akantu", "ours")):
                    times[name].append((n, *turns[name](n)))
            aka = session.finish()
    finally:
        numba.set_num_threads(saved)
    n_q = sim.mesh.n_elements

    def figures(model_times, n_quads):
        seconds = sum(t for _, t, _ in model_times)
        cpu_seconds = sum(c for _, _, c in model_times)
        return {"seconds": seconds, "cpu_seconds": cpu_seconds,
                "element_steps_per_second": n_quads * steps / seconds,
                "element_steps_per_cpu_second": n_quads * steps / max(cpu_seconds, 1e-12)}

    ours = figures(times["ours"], n_q)
    ours.update(n_quads=n_q, n_cohesive=sim.mesh.n_cie, n_nodes=sim.mesh.n_nodes,
                quad_integration_points=1, cohesive_integration_points=2, damping="none",
                dt=sim.dt)
    ours_damped = figures(times["ours_damped"], n_q)
    ours_damped.update(damping="stiffness-proportional, bulk and CIEs, "
                       f"{damped.solver.damping_coefficient:g} of critical at the highest "
                       "frequency", dt=damped.dt)
    aka.update(figures(times["akantu"], aka["n_quads"]))

    def pair_ratios(name):
        # each pair of turns: the same steps, so the ratio of the throughputs in it
        return [(n_q / t_ours) / (aka["n_quads"] / t_aka)
                for (_, t_ours, _), (_, t_aka, _)
                in zip(times[name], times["akantu"], strict=True)]

    return {
        "available": True, "version": version, "n_quads": n_q, "steps": steps, "dt": sim.dt,
        "warmup": warmup, "ours": ours, "ours_damped": ours_damped, "akantu": aka,
        "ratio": ours["element_steps_per_second"] / aka["element_steps_per_second"],
        "ratio_cpu": ours["element_steps_per_cpu_second"] / aka["element_steps_per_cpu_second"],
        "chunk_ratios": pair_ratios("ours"),
        "ratio_damped": (ours_damped["element_steps_per_second"]
                         / aka["element_steps_per_second"]),
        "ratio_damped_cpu": (ours_damped["element_steps_per_cpu_second"]
                             / aka["element_steps_per_cpu_second"]),
        "chunk_ratios_damped": pair_ratios("ours_damped"),
        "same_mesh": (aka["n_quads"] == n_q and aka["n_cohesive"] == sim.mesh.n_cie
                      and aka["n_nodes"] == sim.mesh.n_nodes),
    }


def profile_biaxial(n_quads: int, threads=(1, 2), steps: int = 100, chunk: int = 10) -> dict:
    """Where the time of the full breakable biaxial step goes.

    The biaxial case is built and warmed up as in :func:`time_case`, then stepped ``steps``
    times in chunks of ``chunk`` steps with the contact-surface refreshes counted and timed and
    the Verlet rebuilds counted; after each chunk every phase is timed on its own in the state
    reached (:func:`fdem_core.bench_phases.phase_times`). The step and the phases are the
    medians over the chunks: measured by turns, they see the same load of a shared machine,
    so that the rest (step minus phases) is not the difference of measurements made minutes
    apart.

    Returns
    -------
    dict
        Per thread count, for each clock (``wall``; ``cpu``: CPU time of all the process's
        threads, not inflated by other work on the machine): ``step_seconds`` (measured, per
        step), ``phases`` (seconds per step: bulk, cohesive, gather, contact_narrow,
        contact_bookkeeping, contact_dashpot,
        integration, contact_broad amortised over the measured rebuild interval, refresh) and
        ``rest`` (measured minus the phases); plus ``rebuilds``, ``refreshes``, ``pairs``,
        ``chunks``.
    """
    import numba

    from .bench_phases import phase_times

    sim, _ = build_case("biaxial", n_quads)
    sim.run(_BIAXIAL_WARMUP)
    saved = numba.get_num_threads()
    out = {"n_quads": sim.mesh.n_elements, "n_cie": sim.mesh.n_cie, "steps": steps,
           "chunk": chunk, "by_threads": []}
    names = ("bulk", "cohesive", "gather", "contact_narrow", "contact_bookkeeping",
             "contact_dashpot", "integration")
    for count in threads:
        count = max(1, min(int(count), numba.config.NUMBA_NUM_THREADS))
        run_sim = copy.deepcopy(sim)
        counter = _RefreshCounter(run_sim)
        # The phases run on the threads the driver itself would use on this model.
        work = run_sim.mesh.n_elements + run_sim.mesh.n_cie
        numba.set_num_threads(max(1, min(count, work // run_sim.items_per_thread)))
        step_rounds, phase_rounds = [], []
        try:
            rebuilds = 0
            last = run_sim._build_position.copy()
            for _ in range(max(1, steps // chunk)):
                wall, cpu = _timed_run(run_sim, chunk)
                step_rounds.append((wall / chunk, cpu / chunk))
                # A rebuild refreshes the build positions; at most one per chunk is seen.
                if (run_sim._build_position.shape != last.shape
                        or not np.array_equal(run_sim._build_position, last)):
                    rebuilds += 1
                    last = run_sim._build_position.copy()
                phase_rounds.append(phase_times(run_sim, repeats=4))
        finally:
            numba.set_num_threads(saved)
        done = chunk * len(step_rounds)
        refresh_cpu = counter.cpu_seconds
        broad = tuple(float(np.median([r["contact_broad"][k] for r in phase_rounds]))
                      for k in range(2))
        entry = {"threads": count, "rebuilds": rebuilds, "refreshes": counter.calls,
                 "chunks": len(step_rounds), "broad_seconds_per_call": broad[0],
                 "pairs": phase_rounds[-1]["pairs"]}
        for k, clock in enumerate(("wall", "cpu")):
            step_seconds = float(np.median([r[k] for r in step_rounds]))
            per_step = {name: float(np.median([r[name][k] for r in phase_rounds]))
                        for name in names}
            per_step["contact_broad"] = broad[k] * rebuilds / done
            per_step["refresh"] = (counter.seconds if clock == "wall" else refresh_cpu) / done
            entry[clock] = {"step_seconds": step_seconds, "phases": per_step,
                            "rest": step_seconds - sum(per_step.values())}
        entry["element_steps_per_second"] = run_sim.mesh.n_elements / entry["wall"][
            "step_seconds"]
        out["by_threads"].append(entry)
    return out


def run_benchmark(sizes=DEFAULT_SIZES, cases=CASES, threads=(1, 2),
                  element_steps=DEFAULT_ELEMENT_STEPS, akantu: bool = True,
                  profile: bool = True, printer=print, min_seconds: float = 0.0,
                  min_chunk_steps: int = 0) -> dict:
    """Run the whole benchmark and print each figure as it is measured.

    Returns
    -------
    dict
        ``machine``, ``compile``, ``cases`` (list of :func:`time_case` results), ``akantu``
        (list of :func:`akantu_comparison` results, or one entry saying why it was skipped),
        ``profile`` (:func:`profile_biaxial` at the largest size, or None) and ``targets``.
    """
    info = machine()
    env = ", ".join(f"{k}={v}" for k, v in info["environment"].items() if v) or "none set"
    printer(f"machine: {info['cpu_model']}, {info['logical_cpus']} logical CPUs "
            f"({info['usable_cpus']} usable), Numba {info['numba']} with "
            f"{info['numba_threads']} threads ({info['threading_layer']} layer), "
            f"Python {info['python']}; load average {_load()}; environment: {env}")
    comp = compile_time()
    import numba

    # Known only once a parallel region has run (the compile-time step above).
    try:
        info["threading_layer"] = numba.threading_layer()
    except ValueError:  # pragma: no cover - no parallel region ran
        pass
    printer(f"compilation: first driver call {comp['first_call_seconds']:.2f} s in this process "
            f"(cache files before/after: {comp['cache_files_before']}/"
            f"{comp['cache_files_after']}), {comp['fresh_process_first_call_seconds']:.2f} s in "
            f"a fresh process (cache in {comp['cache_dir']}); not counted in any step time")
    results = {"machine": info, "compile": comp, "cases": [], "akantu": [], "profile": None,
               "settings": {"sizes": list(sizes), "cases": list(cases),
                            "threads": list(threads), "element_steps": element_steps,
                            "min_seconds": min_seconds,
                            "min_chunk_steps": int(min_chunk_steps)}}
    for case in cases:
        for size in sizes:
            res = time_case(case, size, threads=threads, element_steps=element_steps,
                            min_seconds=min_seconds, min_chunk_steps=min_chunk_steps)
            results["cases"].append(res)
            for run in res["runs"]:
                printer(f"{case:11s} {res['n_quads']:7d} quads {res['n_cie']:7d} CIEs "
                        f"{run['threads']} thread(s) (used {run['threads_used']}): "
                        f"{run['element_steps_per_second']:.3e} bulk element-steps/s "
                        f"(best chunk {run['best_chunk_element_steps_per_second']:.3e}, per "
                        f"CPU-second {run['element_steps_per_cpu_second']:.3e}; "
                        f"{res['steps']} steps in {run['seconds']:.2f} s; "
                        f"{run['contacts']} contacts, {run['cies_damaging']} CIEs damaging, "
                        f"{run['broken_cie_during']} failed, "
                        f"{run['refreshes']} surface refreshes)")
            printer(f"{case:11s} {res['n_quads']:7d} quads: memory "
                    f"{res['bytes_per_element']:.0f} bytes per bulk element "
                    f"({res['bytes'] / 2**20:.1f} MiB), set-up {res['setup_seconds']:.1f} s, "
                    f"runs bit-identical across thread counts: {res['bit_identical']}")
    results["scaling"] = []
    ordered = sorted(sizes)
    if len(ordered) >= 2 and ordered[-1] >= 5 * ordered[-2]:
        for case in cases:
            res = scaling_comparison(case, ordered[-2], ordered[-1], threads=threads,
                                     min_chunk_steps=min_chunk_steps)
            results["scaling"].append(res)
            for entry in res["by_threads"]:
                small_rate, large_rate = entry["element_steps_per_second"]
                printer(f"scaling {case}: {res['n_quads'][0]} and {res['n_quads'][1]} quads "
                        f"taking turns, {entry['threads']} thread(s), {res['rounds']} chunks "
                        f"of the same length ({entry['steps_per_chunk'][0]}"
                        f" and {entry['steps_per_chunk'][1]} steps): {small_rate:.3e} and "
                        f"{large_rate:.3e} bulk element-steps/s, change "
                        f"{entry['ratio'] - 1.0:+.0%} (per round {_spread(entry['pair_ratios'])})")
    if akantu:
        from .bench_akantu import akantu_available

        if akantu_available() is None:
            entry = {"available": False, "reason": "akantu is not installed (optional 'bench' "
                     "extra: pip install 'fdem-lab[bench]')"}
            results["akantu"].append(entry)
            printer(f"Akantu: skipped, {entry['reason']}")
        else:
            by_size = {r["n_quads"]: r for r in results["cases"] if r["case"] == "breakable"}
            for size in sizes:
                # the steps of the breakable case at this size, so the runs are as long
                breakable = by_size.get(build_size(size))
                comp_res = akantu_comparison(size, steps=None if breakable is None else (
                    breakable["steps"]), element_steps=element_steps)
                results["akantu"].append(comp_res)
                a = comp_res["akantu"]
                o = comp_res["ours"]
                d = comp_res["ours_damped"]
                printer(f"Akantu {comp_res['version']} vs fdem_core, breakable mesh without "
                        f"contact, {comp_res['n_quads']} quads, {comp_res['steps']} steps, "
                        f"1 thread each, taking turns in {len(comp_res['chunk_ratios'])} "
                        f"chunks, both undamped: Akantu {a['element_steps_per_second']:.3e}, "
                        f"ours {o['element_steps_per_second']:.3e} bulk element-steps/s, "
                        f"ratio {comp_res['ratio']:.2f} (per CPU-second: Akantu "
                        f"{a['element_steps_per_cpu_second']:.3e}, ours "
                        f"{o['element_steps_per_cpu_second']:.3e}, ratio "
                        f"{comp_res['ratio_cpu']:.2f}; per pair of turns "
                        f"{_spread(comp_res['chunk_ratios'])}); ours with its default "
                        f"damping, in the same turns: {d['element_steps_per_second']:.3e}, "
                        f"ratio {comp_res['ratio_damped']:.2f} (per pair of turns "
                        f"{_spread(comp_res['chunk_ratios_damped'])}); quadrature: Akantu "
                        f"{a['quad_integration_points']} points per quad and "
                        f"{a['cohesive_integration_points']} per cohesive element "
                        f"({a['n_cohesive']}), ours {o['quad_integration_points']} point per "
                        f"quad + hourglass control and {o['cohesive_integration_points']} "
                        f"nodal (Newton-Cotes) points per CIE ({o['n_cohesive']}); same mesh: "
                        f"{comp_res['same_mesh']}")
    else:
        results["akantu"].append({"available": False, "reason": "not requested (--no-akantu)"})
    if profile and "biaxial" in cases:
        # in chunks as long as the timed runs' (each chunk is one driver call)
        chunk = max(10, int(min_chunk_steps))
        prof = profile_biaxial(max(sizes), threads=threads, steps=max(100, 4 * chunk),
                               chunk=chunk)
        results["profile"] = prof
        for entry in prof["by_threads"]:
            for clock in ("wall", "cpu"):
                e = entry[clock]
                parts = ", ".join(f"{name} {1e3 * value:.2f} ms"
                                  for name, value in e["phases"].items())
                printer(f"profile, biaxial {prof['n_quads']} quads, {entry['threads']} "
                        f"thread(s), {clock} time: {1e3 * e['step_seconds']:.2f} ms per step = "
                        f"{parts}, rest {1e3 * e['rest']:.2f} ms ({entry['rebuilds']} pair-list "
                        f"rebuilds, {entry['refreshes']} surface refreshes in {prof['steps']} "
                        "steps)")
    results["targets"] = evaluate_targets(results)
    for target in results["targets"]:
        printer(f"target: {target['target']}: {target['measured']} -> {target['status']}")
    return results


def build_size(n_quads: int) -> int:
    """The number of quads the disc packing of about ``n_quads`` quads really has."""
    nodes, quads = mesh_disc(0.015, 0.0015)
    per_row = max(1, int(round(np.sqrt(max(n_quads, 1) / len(quads)))))
    return per_row * per_row * len(quads)


def _run(results, case, n_quads, threads):
    for res in results["cases"]:
        if res["case"] == case and res["n_quads"] == n_quads:
            for run in res["runs"]:
                if run["threads"] == threads:
                    return run
    return None


def _rate(results, case, n_quads, threads, key="element_steps_per_second"):
    run = _run(results, case, n_quads, threads)
    return None if run is None else run[key]


def evaluate_targets(results) -> list[dict]:
    """Each target of issue 5 with the measured figure and met / not met / not measured."""
    targets = []
    sizes = sorted({r["n_quads"] for r in results["cases"]})
    largest = sizes[-1] if sizes else None

    def add(text, measured, met):
        status = "not measured" if met is None else ("met" if met else "not met")
        targets.append({"target": text, "measured": measured, "status": status})

    comps = [c for c in results["akantu"] if c.get("available")]
    if comps:
        worst = min(comps, key=lambda c: c["ratio"])
        add(">= 10x Akantu's throughput, breakable mesh without contact, 1 thread each "
            "(judged with the same damping: both undamped)",
            "ratio " + ", ".join(f"{c['ratio']:.2f} at {c['n_quads']} quads" for c in comps)
            + " (per CPU-second: " + ", ".join(f"{c['ratio_cpu']:.2f}" for c in comps)
            + "; median of the pairs of turns: "
            + ", ".join(f"{float(np.median(c['chunk_ratios'])):.2f}" for c in comps)
            + "); ours with its default stiffness-proportional damping, in the same turns: "
            + ", ".join(f"{c['ratio_damped']:.2f}" for c in comps)
            + f" (>= 10 at {sum(c['ratio_damped'] >= 10.0 for c in comps)} of {len(comps)} "
            "sizes)",
            worst["ratio"] >= 10.0)
    else:
        reason = results["akantu"][0]["reason"] if results["akantu"] else "not run"
        add(">= 10x Akantu's throughput, breakable mesh without contact, 1 thread each",
            f"Akantu skipped: {reason}", None)
    rate = _rate(results, "biaxial", largest, 2) if largest else None
    add(">= 5e6 bulk element-steps/s, full breakable biaxial step, 2 threads (stretch 1e7)",
        "not measured" if rate is None else f"{rate:.3e} at {largest} quads "
        f"({rate / 5e6:.0%} of the target)", None if rate is None else rate >= 5e6)
    # Linear cost: the two largest sizes when they are about 1e4 and 1e5 quads, judged on the
    # runs in which the sizes took turns (scaling_comparison); the throughput table's runs,
    # minutes apart, are shown beside them.
    scaling = results.get("scaling") or []
    if scaling:
        small, big = scaling[0]["n_quads"]
        parts = []
        ok = True
        for entry in scaling:
            for run in entry["by_threads"]:
                change = run["ratio"] - 1.0
                ok = ok and abs(change) <= 0.25
                parts.append(f"{entry['case']} {run['threads']}T {change:+.0%}")
        apart = []
        for case in results["settings"]["cases"]:
            for count in results["settings"]["threads"]:
                a = _rate(results, case, big, count)
                b = _rate(results, case, small, count)
                if a is not None and b is not None:
                    apart.append(f"{case} {count}T {a / b - 1.0:+.0%}")
        add(f"throughput at {big} quads within 25 % of that at {small} quads",
            "sizes taking turns: " + ", ".join(parts)
            + (" (timed apart, in the throughput table: " + ", ".join(apart) + ")"
               if apart else ""), ok)
    else:
        add("throughput at 1e5 quads within 25 % of that at 1e4 quads",
            "needs two sizes about 10x apart", None)
    if largest is not None and 1 in results["settings"]["threads"] and \
            2 in results["settings"]["threads"]:
        parts = []
        speedups = {}
        for case in results["settings"]["cases"]:
            a = _rate(results, case, largest, 2)
            b = _rate(results, case, largest, 1)
            if a and b:
                speedups[case] = a / b
                parts.append(f"{case} {a / b:.2f}x")
        key = "biaxial" if "biaxial" in speedups else next(iter(speedups), None)
        cores = ""
        if key is not None:
            run = _run(results, key, largest, 2)
            # CPU time over wall time: how many cores the 2-thread run really had on average.
            cores = (f"; the 2-thread {key} run had {run['cpu_seconds'] / run['seconds']:.2f} "
                     "cores on average (CPU time / wall time)")
        add(f"2 threads >= 1.7x faster than 1 thread on the largest case ({largest} quads; "
            f"judged on {key})", ", ".join(parts) + cores,
            None if key is None else speedups[key] >= 1.7)
    comp = results["compile"]
    cached = comp["cache_files_after"] > 0 and (
        comp["fresh_process_first_call_seconds"] < max(comp["first_call_seconds"], 1e-9)
        or comp["cache_files_before"] > 0)
    add("compilation reported apart from the step time, and cached",
        f"first call {comp['first_call_seconds']:.2f} s, fresh process "
        f"{comp['fresh_process_first_call_seconds']:.2f} s, {comp['cache_files_after']} "
        f"cache index files", cached)
    return targets


def write_report(path: str, results: dict, command: str) -> None:
    """Write ``results`` as the Markdown report of issue 5 (to a temporary name, then renamed).
    """
    from .files import write_text_atomically

    m = results["machine"]
    lines = ["# Benchmark (issue 5)", "",
             f"Generated by `{command}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
             "Do not edit by hand: rerun the command.", "",
             "## Machine", "",
             f"- CPU: {m['cpu_model']}, {m['logical_cpus']} logical CPUs ({m['usable_cpus']} "
             "usable)",
             f"- Numba {m['numba']}, {m['numba_threads']} threads, threading layer "
             f"{m['threading_layer']}; Python {m['python']}, NumPy {m['numpy']}",
             f"- {m['platform']}",
             "- Environment: " + (", ".join(f"`{k}={v}`" for k, v in m["environment"].items()
                                           if v) or "no threading variables set"),
             f"- Load average when the benchmark started (1, 5, 15 min): {m['load_average']}",
             "- The machine is shared: timings are noisy; compare ratios measured in one run "
             "(thread speed-up, size scaling, Akantu ratio), not absolute figures across runs. "
             "With Numba's OpenMP layer on a machine with more runnable processes than cores, "
             "the default (spinning) OpenMP wait policy makes each of the driver's parallel "
             "regions wait for a descheduled thread, and 2 threads run many times slower than "
             "1; `OMP_WAIT_POLICY=PASSIVE` avoids that, at the price of a thread wake-up "
             "for every parallel region (about 50 us on 2 threads on an AMD EPYC VM, against "
             "about 1 us spinning), which slows the 2-thread runs of mid-size models on an idle "
             "machine (the environment above says which applied here).",
             "", "## Targets", "", "| target | measured | status |", "|---|---|---|"]
    for t in results["targets"]:
        lines.append(f"| {t['target']} | {t['measured']} | **{t['status']}** |")
    c = results["compile"]
    lines += ["", "## Compilation", "",
              f"First driver call in the benchmark process: {c['first_call_seconds']:.2f} s "
              f"(cache index files before/after: {c['cache_files_before']}/"
              f"{c['cache_files_after']}); in a fresh process: "
              f"{c['fresh_process_first_call_seconds']:.2f} s. Cache folder "
              f"`{c['cache_dir']}` (keyed by a hash of the package sources). No step time "
              "below includes compilation.", "",
              "## Throughput (bulk element-steps per second)", "",
              "| case | quads | CIEs | steps | threads (used) | element-steps/s | best chunk | "
              "per CPU-s | s | contacts | CIEs damaging | CIEs failed | refreshes | "
              "bytes/element | bit-identical |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for res in results["cases"]:
        for run in res["runs"]:
            lines.append(
                f"| {res['case']} | {res['n_quads']} | {res['n_cie']} | {res['steps']} | "
                f"{run['threads']} ({run['threads_used']}) | "
                f"{run['element_steps_per_second']:.3e} | "
                f"{run['best_chunk_element_steps_per_second']:.3e} | "
                f"{run['element_steps_per_cpu_second']:.3e} | {run['seconds']:.2f} | "
                f"{run['contacts']} | {run['cies_damaging']} | {run['broken_cie_during']} | "
                f"{run['refreshes']} | "
                f"{res['bytes_per_element']:.0f} | {res['bit_identical']} |")
    min_seconds = results["settings"].get("min_seconds", 0.0)
    fewest = min(results["settings"]["threads"])
    if min_seconds > 0.0:
        raised = (f"raised where a run on {fewest} thread(s) (the fewest) would take less "
                  f"than {min_seconds:g} s (timed on a probe after the warm-up)")
    else:
        raised = "not raised for short runs (--min-seconds 0)"
    min_chunk = results["settings"].get("min_chunk_steps", 0)
    if min_chunk:
        raised += (f", and to at least {min_chunk} steps per chunk (a `run()` call; the biaxial "
                   "protocol calls the driver every 100 steps, and a call costs more than its "
                   "steps: the Python call, and its last step, which records every stress and "
                   "energy)")
    lines += ["", f"steps: {results['settings']['element_steps']:.3g} element-steps / quads, "
              f"{raised}. "
              "element-steps/s: bulk quads x steps / wall time over all timed steps (the "
              "figure the targets are judged on); best chunk: the same over the fastest of the "
              "chunks in which the thread counts took turns, the least disturbed by other "
              "work on the machine; per CPU-s: over the CPU time of the process (all threads), "
              "which other work on the machine does not inflate: with 1 thread, what an idle "
              "core gives.", "",
              "Memory per bulk element: bytes of all NumPy arrays of the model (nodes, "
              "elements, CIE state, contact surfaces and pair lists) over the number of quads.",
              "The driver uses at most one thread per "
              "`Simulation.items_per_thread` (3000) elements + CIEs, hence `used` < `threads` "
              "on small models.", "",
              "## Size scaling, the sizes taking turns", ""]
    scaling = results.get("scaling") or []
    if not scaling:
        lines.append("Not measured: it needs two sizes about 10x apart.")
    else:
        lines += ["| case | threads | quads | steps per chunk | element-steps/s | change | "
                  "per round (large / small) |", "|---|---|---|---|---|---|---|"]
        for entry in scaling:
            for run in entry["by_threads"]:
                lines.append(
                    f"| {entry['case']} | {run['threads']} | {entry['n_quads'][0]} / "
                    f"{entry['n_quads'][1]} | {run['steps_per_chunk'][0]} / "
                    f"{run['steps_per_chunk'][1]} | "
                    f"{run['element_steps_per_second'][0]:.3e} / "
                    f"{run['element_steps_per_second'][1]:.3e} | {run['ratio'] - 1.0:+.0%} | "
                    f"{_spread(run['pair_ratios'])} |")
        first = scaling[0]
        lines += ["", f"Both models of a case are built and warmed up as above, then run by "
                  f"turns, {first['rounds']} chunks each per thread count (the smaller first "
                  "in every other round), each chunk about "
                  f"{first['chunk_seconds']:g} s long at either size (longer where the larger "
                  f"model would take fewer than {first.get('min_chunk_steps', 0)} steps in it): "
                  "both sizes see the same "
                  "load of the shared machine, and each driver call's own cost (its last, "
                  "recording step; the Python call) weighs the same in both. The throughput "
                  "table above times the sizes minutes apart, in runs of different lengths; "
                  "its size ratios are shown beside the target for comparison."]
    lines += ["", "## Akantu, same mesh, same steps, one thread each", ""]
    comps = [x for x in results["akantu"] if x.get("available")]
    if not comps:
        reason = results["akantu"][0]["reason"] if results["akantu"] else "not run"
        lines.append(f"Skipped: {reason}.")
    else:
        lines += ["| quads | cohesive (ours / Akantu) | nodes (ours / Akantu) | steps | "
                  "Akantu element-steps/s | ours, undamped | ratio ours/Akantu | ratio per "
                  "CPU-s | ratio per pair of turns | ours, damped | ratio damped | "
                  "ratio damped per pair of turns | Akantu set-up s |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for x in comps:
            a, o, d = x["akantu"], x["ours"], x["ours_damped"]
            lines.append(f"| {x['n_quads']} | {o['n_cohesive']} / {a['n_cohesive']} | "
                         f"{o['n_nodes']} / {a['n_nodes']} | {x['steps']} | "
                         f"{a['element_steps_per_second']:.3e} | "
                         f"{o['element_steps_per_second']:.3e} | **{x['ratio']:.2f}** | "
                         f"{x['ratio_cpu']:.2f} | {_spread(x['chunk_ratios'])} | "
                         f"{d['element_steps_per_second']:.3e} | {x['ratio_damped']:.2f} | "
                         f"{_spread(x['chunk_ratios_damped'])} | {a['setup_seconds']:.1f} |")
        a = comps[0]["akantu"]
        lines += ["", f"Akantu {comps[0]['version']}: `SolidMechanicsModelCohesive`, intrinsic "
                  "`cohesive_bilinear` elements inserted by Akantu on every internal facet of "
                  "the unbreakable mesh (read from a Gmsh file), `_explicit_lumped_mass`, "
                  f"`{a['quad_integration_points']}` Gauss points per quad "
                  f"(`_quadrangle_4`), {a['cohesive_integration_points']} per cohesive "
                  "element (`_cohesive_2d_4`), run in a child process with "
                  "`OMP_NUM_THREADS=1`. After the same warm-up (" + str(comps[0]["warmup"])
                  + " steps) the codes take turns, a chunk of steps each ("
                  + str(len(comps[0]["chunk_ratios"])) + " chunks; ours before Akantu in every "
                  "other one, after it in the others), so that all are timed under the same "
                  "load of the shared machine; a ratio is that of the throughputs over all the "
                  "chunks, and the spread of the ratios of the pairs of turns shows how much "
                  "the load changed within the run. Each turn is timed after "
                  f"{_TURN_SPIN_SECONDS:g} s of busy waiting in the process that runs it: "
                  "in a probe, after waiting for Akantu's turn, the first ~50 ms of our "
                  "turn ran 1.4-1.6x slower, and the wait removed that (over whole comparisons "
                  "the difference was within the run-to-run noise). Akantu's model has no "
                  "damping, so ours is "
                  "timed undamped too (`damping.kind: none`: its kernels "
                  "then skip the damping terms and the velocities they read; the ratio the "
                  "target is judged on, in bold), and, in the same turns, with its default "
                  "stiffness-proportional damping of bulk elements and CIEs (the `breakable` "
                  "case of the throughput table: work Akantu does not do). Akantu steps with "
                  "the time step of our undamped model. Ours: one point per quad (centroid) "
                  "with Flanagan-Belytschko hourglass control, total-Lagrangian St "
                  "Venant-Kirchhoff; CIEs integrated at their 2 node pairs (Newton-Cotes); the "
                  "Verlet check of the contact search runs every step.", "",
                  "Comparable: the mesh (same quads, a cohesive element on every internal edge, "
                  "the same node count after duplication), explicit central differences with a "
                  "lumped mass, the time step (ours, given to Akantu), the number of steps, the "
                  "initial velocity field, one thread. Not comparable: the element technology "
                  "(Akantu's 4-point full integration, small-strain linear elasticity, versus "
                  "our 1-point large-rotation element with hourglass control), the cohesive law "
                  "(Akantu's bilinear intrinsic law with the same strength, GI and initial "
                  "stiffness, versus our Mohr-Coulomb/BK law with friction and release "
                  "bookkeeping), energy bookkeeping (ours computes the full energy ledger "
                  "every step, Akantu computes no energies unless asked), and "
                  "Akantu's per-step Python call overhead (one `solveStep()` per step, a few "
                  "microseconds)."]
    prof = results.get("profile")
    lines += ["", "## Profile of the full breakable biaxial step", ""]
    if not prof:
        lines.append("Not run.")
    else:
        lines += [f"{prof['n_quads']} quads, {prof['n_cie']} CIEs, {prof['steps']} steps after "
                  f"the warm-up, in chunks of {prof['chunk']} steps. After each "
                  "chunk each phase is timed on its own (same kernels and loops as the "
                  "driver, `fdem_core/bench_phases.py`) in the state reached; the step and the "
                  "phases are the medians over the chunks (measured by turns, under the same "
                  "load of the machine). The broad phase "
                  "is amortised over the rebuilds seen, the contact-surface refreshes (Python, "
                  "after CIE failures) are timed during the run. `rest` = measured step minus "
                  "the phases: what the phase loops leave out (the Verlet check and the "
                  "contact nodes' share of the velocity update, which the driver runs inside "
                  "its node loops, the supports and servo walls, external work, the health "
                  "checks, the Python call of the driver and its last, recording step, once "
                  "per chunk) and what the medians of the separate measurements leave. "
                  "`contact_bookkeeping` is the contact step around its kernels (clearing the "
                  "contact nodes' forces, their dissipation sums and pair-history copies, the "
                  "serial scatter of the pair forces, the wall forces per node and the serial "
                  "wall totals); `contact_dashpot` the dashpot works over the second "
                  "half-step. On this shared machine read the CPU rows for the split.", "",
                  "| threads | clock | measured ms/step | " + " | ".join(
                      prof["by_threads"][0]["wall"]["phases"]) + " | rest | element-steps/s |",
                  "|---|---|---|" + "---|" * (len(prof["by_threads"][0]["wall"]["phases"]) + 2)]
        for entry in prof["by_threads"]:
            for clock in ("wall", "cpu"):
                e = entry[clock]
                lines.append(
                    f"| {entry['threads']} | {clock} | {1e3 * e['step_seconds']:.2f} | "
                    + " | ".join(f"{1e3 * v:.2f} ({v / e['step_seconds']:.0%})"
                                 for v in e["phases"].values())
                    + f" | {1e3 * e['rest']:.2f} ({e['rest'] / e['step_seconds']:.0%}) | "
                    + f"{prof['n_quads'] / e['step_seconds']:.3e} |")
        lines += ["", ", ".join(f"{e['threads']} thread(s): {e['rebuilds']} pair-list "
                                f"rebuilds ({1e3 * e['broad_seconds_per_call']:.1f} ms each, "
                                f"{e['pairs']} pairs), {e['refreshes']} surface refreshes"
                                for e in prof["by_threads"]) + "."]
        one = next((e for e in prof["by_threads"] if e["threads"] == 1), prof["by_threads"][0])
        split = sorted(one["cpu"]["phases"].items(), key=lambda item: -item[1])
        budget = prof["n_quads"] / 5e6
        lines += ["", "Where the time goes (1 thread, CPU time): " + ", ".join(
                      f"{name} {v / one['cpu']['step_seconds']:.0%}" for name, v in split[:4])
                  + f". The 5e6 target on 2 threads allows {1e3 * budget:.2f} ms per step at "
                  f"this size; the measured 2-thread step takes "
                  + ", ".join(f"{1e3 * e['wall']['step_seconds']:.2f} ms wall "
                              f"({e['wall']['step_seconds'] / budget:.1f}x the budget)"
                              for e in prof["by_threads"] if e["threads"] == 2)
                  + f"; the cohesive phase alone takes {1e3 * one['cpu']['phases']['cohesive']:.2f}"
                  f" ms of CPU per step on 1 thread "
                  f"({1e9 * one['cpu']['phases']['cohesive'] / max(prof['n_cie'], 1):.0f} ns per "
                  f"CIE, against {1e9 * one['cpu']['phases']['bulk'] / prof['n_quads']:.0f} ns "
                  "per quad in the bulk phase)."]
    lines += ["", "## Raw figures", "", "```json", json.dumps(results, indent=1, default=str),
              "```", ""]
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    write_text_atomically(path, "\n".join(lines))


def benchmark_breakable_packing(n_quads: int = 10_000, steps: int = 2000, warmup: int = 1000,
                                squeeze_speed: float = 0.5):
    """Time the full breakable step (bulk + CIEs + contact) on a squeezed disc packing.

    Kept for the earlier figures (1.60e6 / 3.03e6 on 1 / 2 threads); :func:`time_case` with
    ``"biaxial"`` is the issue-5 case.

    Returns
    -------
    dict
        ``n_quads, n_cie, n_nodes, steps, seconds, element_steps_per_second, compile_seconds,
        contacts, threads, broken_cie``.
    """
    import numba

    mesh, _, _ = disc_packing(n_quads, gap=0.0)
    breakable = insert_cohesive_elements(mesh)
    sim = Simulation(breakable, Material())
    low = breakable.reference_position.min(axis=0)
    high = breakable.reference_position.max(axis=0)
    sim.add_wall((0.0, low[1]), (0.0, 1.0))
    sim.add_wall((0.0, high[1]), (0.0, -1.0), velocity=(0.0, -squeeze_speed))
    sim.add_wall((low[0], 0.0), (1.0, 0.0))
    sim.add_wall((high[0], 0.0), (-1.0, 0.0))
    start = time.perf_counter()
    sim.run(1)
    compile_seconds = time.perf_counter() - start
    sim.run(warmup)
    start = time.perf_counter()
    sim.run(steps)
    seconds = time.perf_counter() - start
    return {
        "n_quads": breakable.n_elements, "n_cie": breakable.n_cie,
        "n_nodes": breakable.n_nodes, "steps": steps, "seconds": seconds,
        "element_steps_per_second": breakable.n_elements * steps / seconds,
        "compile_seconds": compile_seconds, "contacts": len(sim.contacts()["node"]),
        "threads": numba.get_num_threads(),
        "broken_cie": int(sim.cie_failed.sum()),
    }


def main(sizes=DEFAULT_SIZES, cases=CASES, threads=(1, 2), element_steps=DEFAULT_ELEMENT_STEPS,
         akantu=True, profile=True, report=None, command="python -m fdem_core bench",
         min_seconds=DEFAULT_MIN_SECONDS, min_chunk_steps=DEFAULT_MIN_CHUNK_STEPS) -> dict:
    """Run the benchmark, print it, and write the report if asked; returns the figures."""
    results = run_benchmark(sizes=sizes, cases=cases, threads=threads,
                            element_steps=element_steps, akantu=akantu, profile=profile,
                            min_seconds=min_seconds, min_chunk_steps=min_chunk_steps)
    if report:
        write_report(report, results, command)
        print(f"wrote {report}")
    return results
