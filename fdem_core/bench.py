"""Throughput benchmark of the time-step driver: bulk element-steps per second.

A square packing of breakable discs (CIEs on every internal edge) inside four rigid walls is
squeezed by the top wall so that contact, CIE softening and the broad phase are all active while
the steps are timed. Compilation is measured apart from stepping.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from .mesh import combine_meshes, insert_cohesive_elements
from .meshing import mesh_disc
from .parameters import Material
from .simulation import Simulation

__all__ = ["disc_packing", "benchmark_breakable_packing", "cpu_model"]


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


def disc_packing(n_quads: int, diameter: float = 0.015, elements_per_diameter: int = 10,
                 gap: float = 0.02):
    """A square packing of equal discs with about ``n_quads`` quads in all.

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


def benchmark_breakable_packing(n_quads: int = 10_000, steps: int = 2000, warmup: int = 1000,
                                squeeze_speed: float = 0.5):
    """Time the full breakable step (bulk + CIEs + contact) on a squeezed disc packing.

    Parameters
    ----------
    n_quads : int
        Approximate number of bulk quads.
    steps : int
        Timed steps.
    warmup : int
        Steps run first (includes compilation), not timed.
    squeeze_speed : float
        Speed of the top wall (m/s).

    Returns
    -------
    dict
        ``n_quads, n_cie, n_nodes, steps, seconds, element_steps_per_second, compile_seconds,
        contacts, threads``.
    """
    import numba

    # Touching discs inside walls on their bounding box, so that contact is active from the start.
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


def main(n_quads: int = 10_000, steps: int = 2000) -> list[dict]:
    """Print the benchmark figures (one line per run) and return them."""
    import numba

    print(f"machine: {cpu_model()}, {os.cpu_count()} logical CPUs, "
          f"numba {numba.__version__}, default threads {numba.get_num_threads()}")
    results = []
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        numba.set_num_threads(threads)
        result = benchmark_breakable_packing(n_quads=n_quads, steps=steps)
        results.append(result)
        print(f"breakable disc packing, contact active: {result['n_quads']} quads, "
              f"{result['n_cie']} CIEs, {result['contacts']} contacts, {threads} thread(s): "
              f"{result['element_steps_per_second']:.3e} bulk element-steps/s "
              f"({result['steps']} steps in {result['seconds']:.2f} s; first step incl. "
              f"compilation {result['compile_seconds']:.1f} s)")
    return results
