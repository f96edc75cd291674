"""A demonstration of the core: one breakable disc crushed between two rigid platens.

This is what ``make run`` shows until the biaxial workflow lands: a real run of the solver
(bulk quads, CIEs on every internal edge, platen contact, fracture) with the parameters of the
``crushing`` section of the configuration, reported as platen force against displacement, the
breakage and the energy ledger.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .mesh import insert_cohesive_elements, make_mesh
from .meshing import mesh_disc
from .parameters import parameters_from_config
from .simulation import Simulation

__all__ = ["crush_disc"]


def crush_disc(config: dict, n_records: int = 50, printer=print) -> dict:
    """Crush one breakable disc between rigid platens and report what happened.

    The top platen moves down at ``v = I sqrt(T / rho)`` (the inertial number ``I`` of
    ``crushing.inertial_number`` with the CIE tensile strength ``T`` as stress scale) until
    ``crushing.final_displacement``; the bottom platen is fixed. Platens carry the particle
    friction ``contact.friction`` so the disc cannot roll out.

    Parameters
    ----------
    config : dict
        A complete configuration (``fdem_core.config.load_config``).
    n_records : int
        Number of records over the run.
    printer : callable
        Where progress lines go.

    Returns
    -------
    dict
        ``platen_displacement`` (m), ``platen_force`` (N/m), ``broken_cie`` arrays over records,
        ``peak_force`` (N/m), ``crushing_strength`` (Pa, peak force over the diameter),
        ``n_fragments``, ``energy`` (the final ledger, J/m), ``steps`` and ``seconds``.
    """
    material, cohesive, contact, solver = parameters_from_config(config)
    crushing = config["crushing"]
    diameter = crushing["diameter"]
    nodes, quads = mesh_disc(diameter, diameter / crushing["elements_per_diameter"])
    mesh = insert_cohesive_elements(make_mesh(nodes, quads))
    sim = Simulation(mesh, material, cohesive, contact, solver)
    y = mesh.reference_position[:, 1]
    speed = crushing["inertial_number"] * math.sqrt(cohesive.tensile_strength / material.density)
    top = sim.add_wall((0.0, y.max()), (0.0, -1.0), velocity=(0.0, -speed),
                       friction=contact.friction)
    sim.add_wall((0.0, y.min()), (0.0, 1.0), friction=contact.friction)
    total_steps = int(math.ceil(crushing["final_displacement"] / speed / sim.dt))
    printer(f"disc D = {diameter * 1e3:.1f} mm: {mesh.n_elements} quads, {mesh.n_cie} CIEs, "
            f"dt = {sim.dt:.3e} s, platen speed {speed:.3f} m/s, {total_steps} steps")
    record_steps = np.linspace(0, total_steps, n_records + 1).astype(int)
    displacement, force, broken = [], [], []
    start = time.perf_counter()
    for target in record_steps:
        sim.run(target - sim.step)
        displacement.append(speed * sim.time)
        force.append(sim.wall_normal_force(top))
        broken.append(int(sim.cie_failed.sum()))
        if len(force) % max(1, n_records // 10) == 0:
            elapsed = time.perf_counter() - start
            printer(f"  u = {displacement[-1] * 1e3:6.3f} mm  F = {force[-1] / 1e3:9.2f} kN/m  "
                    f"broken CIEs {broken[-1]:4d}  ({100 * sim.step / total_steps:3.0f} %, "
                    f"{sim.step / max(elapsed, 1e-9):,.0f} steps/s)")
    seconds = time.perf_counter() - start
    force = np.array(force)
    energy = sim.energy()
    failed = sim.cie_failed
    modes = sim.cie_failure_mode[failed]
    result = {
        "platen_displacement": np.array(displacement), "platen_force": force,
        "broken_cie": np.array(broken), "peak_force": float(force.max()),
        "crushing_strength": float(force.max() / diameter),
        "n_fragments": int(sim.fragment_id().max() + 1), "energy": energy,
        "steps": sim.step, "seconds": seconds,
        "broken_tensile": int(np.sum(modes == 1)), "broken_shear": int(np.sum(modes == 2)),
    }
    printer(f"peak platen force {result['peak_force'] / 1e3:.2f} kN/m, crushing strength "
            f"F/D = {result['crushing_strength'] / 1e6:.2f} MPa; {int(failed.sum())} of "
            f"{mesh.n_cie} CIEs failed ({result['broken_tensile']} tension-, "
            f"{result['broken_shear']} shear-initiated), {result['n_fragments']} fragments")
    printer("energy ledger (J/m): " + ", ".join(
        f"{name} {value:.4g}" for name, value in energy.items()))
    printer(f"{sim.step} steps in {seconds:.1f} s")
    return result
