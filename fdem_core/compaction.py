"""Isotropic compaction of a loose assembly between four servo-controlled rigid walls.

The protocol of DESIGN §1 step 3 and §4:

Cundall's local damping (coefficient 0.7) acts throughout, so the particles' rigid motion is
damped and the assembly packs quasi-statically; the tests that follow use their own damping.

1. *Densify*: each wall is servo-controlled towards ``compaction_pressure`` times its current
   length, at low inter-particle friction, its speed capped so that the compaction stays
   quasi-static and slows down as the void ratio approaches the target.
2. *Hold*: when the target void ratio is reached (or, without a target, when the walls carry the
   compaction pressure), the walls stop and the assembly relaxes until its kinetic energy is a
   small fraction of the stored elastic energy. At a target the particle velocities are first set
   to zero: a low-friction packing may still flow at the target density, and a particle drifting
   without contact is not slowed by local damping.
3. *Unload* to the seating pressure and relax; that geometry becomes the stress-free reference
   configuration of the paired assemblies, so no large contact overlaps are carried into it. Under
   a pressure the walls are servo-controlled to the seating pressure; at a target they only back
   off (a wall carrying more than the seating pressure moves out, the others stay), so the void
   ratio stays on the target, and a packing that carries less than the seating pressure there
   keeps the little load it has (reported, not hidden).

Works on an unbreakable :class:`~fdem_core.mesh.Mesh`; CIEs are inserted afterwards.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .mesh import Mesh
from .parameters import ContactParameters, Material, SolverParameters
from .simulation import Simulation

__all__ = ["CompactionResult", "add_box_walls", "compact_assembly", "void_ratio", "solid_area",
           "walls_box"]

# Cundall's local damping coefficient during compaction (a common choice for preparation).
_PREPARATION_DAMPING = 0.7
# Densification stops within this much of the target void ratio.
_VOID_RATIO_TOLERANCE = 1e-3
# The walls slow down (to a tenth of the quasi-static speed) over this last stretch of void ratio.
_SLOW_DOWN_VOID_RATIO = 0.01
# Wall order of a box of four walls: bottom, top, left, right (normals point into the sample).
BOTTOM, TOP, LEFT, RIGHT = 0, 1, 2, 3
_NORMALS = ((0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0))


@dataclass
class CompactionResult:
    """Outcome of :func:`compact_assembly`.

    Attributes
    ----------
    mesh : Mesh
        The compacted geometry as a new stress-free reference (same connectivity).
    box : ndarray, shape (4,)
        ``(x_min, y_min, x_max, y_max)`` of the walls at the end (m).
    void_ratio : float
        Final void ratio (area based).
    pressure : float
        Mean wall pressure at the end (Pa).
    history : dict of ndarray
        ``step``, ``time`` (s), ``void_ratio``, ``pressure`` (Pa), ``kinetic_ratio`` over the run.
    steps : int
    seconds : float
        Wall-clock time.
    """

    mesh: Mesh
    box: np.ndarray
    void_ratio: float
    pressure: float
    history: dict = field(default_factory=dict)
    steps: int = 0
    seconds: float = 0.0


def solid_area(position: np.ndarray, element_nodes: np.ndarray) -> float:
    """Total current area of the bulk elements (m^2), shoelace formula."""
    x = position[element_nodes, 0]
    y = position[element_nodes, 1]
    return float(0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y))


def void_ratio(box_area: float, solid: float) -> float:
    """e = (A - A_solid) / A_solid (DESIGN §2)."""
    return (box_area - solid) / solid


def add_box_walls(sim: Simulation, box, friction: float) -> None:
    """Add the four rigid walls of ``box`` = ``(x_min, y_min, x_max, y_max)`` (m) to ``sim``.

    They get indices BOTTOM, TOP, LEFT, RIGHT (the first four walls of ``sim``), normals into
    the box, and Coulomb coefficient ``friction``.
    """
    points = ((0.0, box[1]), (0.0, box[3]), (box[0], 0.0), (box[2], 0.0))
    for point, normal in zip(points, _NORMALS):
        sim.add_wall(point, normal, friction=friction)


def walls_box(sim: Simulation) -> np.ndarray:
    """``(x_min, y_min, x_max, y_max)`` (m) of the walls added by :func:`add_box_walls`."""
    p = sim.wall_point
    return np.array([p[LEFT, 0], p[BOTTOM, 1], p[RIGHT, 0], p[TOP, 1]])


def compact_assembly(mesh: Mesh, box, material: Material, contact: ContactParameters,
                     solver: SolverParameters, compaction_pressure: float,
                     target_void_ratio: float | None, seating_pressure: float,
                     mean_diameter: float, max_steps: int = 5_000_000, printer=None
                     ) -> CompactionResult:
    """Compact ``mesh`` inside the rigid box and return the new stress-free reference.

    Parameters
    ----------
    mesh : Mesh
        Unbreakable loose assembly, every node inside ``box``.
    box : (4,) array_like
        Initial walls ``(x_min, y_min, x_max, y_max)`` (m).
    material, contact, solver
        Parameters; ``contact.friction`` should be the low compaction friction.
    compaction_pressure : float
        Wall pressure to compact under (Pa).
    target_void_ratio : float or None
        Stop densifying at this void ratio; ``None`` compacts to equilibrium under the pressure.
    seating_pressure : float
        Pressure the assembly is unloaded to before it becomes the reference (Pa).
    mean_diameter : float
        Mean particle size (m), for the quasi-static speed limit.
    max_steps : int
        Give up (``RuntimeError``) beyond this many steps.
    printer : callable, optional
        Receives progress lines.

    Raises
    ------
    ValueError
        For bad arguments (message names the argument).
    RuntimeError
        When the target void ratio cannot be reached under the compaction pressure, or the run
        exceeds ``max_steps``.
    """
    box = np.asarray(box, dtype=np.float64).reshape(4)
    if not (box[2] > box[0] and box[3] > box[1]):
        raise ValueError(f"box must be (x_min, y_min, x_max, y_max) with max > min, got {box}")
    if compaction_pressure <= 0:
        raise ValueError(f"compaction_pressure must be > 0, got {compaction_pressure}")
    if not 0 < seating_pressure < compaction_pressure:
        raise ValueError("seating_pressure must be in (0, compaction_pressure), got "
                         f"{seating_pressure}")
    inside = ((mesh.reference_position[:, 0] > box[0]) & (mesh.reference_position[:, 0] < box[2])
              & (mesh.reference_position[:, 1] > box[1])
              & (mesh.reference_position[:, 1] < box[3]))
    if not inside.all():
        raise ValueError("every node of the assembly must lie inside the box")
    start = time.perf_counter()
    # Preparation, not measurement: Cundall's local damping takes the kinetic energy out of the
    # particles' rigid motion too, so the loose assembly packs instead of rattling like a gas.
    solver = replace(solver, damping_kind="local", damping_coefficient=_PREPARATION_DAMPING)
    sim = Simulation(mesh, material, contact=contact, solver=solver)
    add_box_walls(sim, box, friction=0.0)
    solid = solid_area(sim.position, mesh.element_nodes)
    e0 = void_ratio((box[2] - box[0]) * (box[3] - box[1]), solid)
    if target_void_ratio is not None and not 0 < target_void_ratio < e0:
        raise ValueError(f"target_void_ratio must be in (0, {e0:.4f}) (the loose assembly's "
                         f"void ratio), got {target_void_ratio}")

    # Quasi-static wall speed: inertial number I = v/L * d * sqrt(rho / p) <= 1e-3 at the final
    # pressure (a few particle diameters of travel per ~1000 wave transits).
    width = box[2] - box[0]
    speed_limit = 1e-3 * width / mean_diameter * math.sqrt(compaction_pressure / material.density)
    # Stiffness of the sample seen by a wall ~ E (per unit length, order of magnitude); the servo
    # gain keeps gain * k * dt small and rings neither against the contact dashpots.
    gain = 0.01 / (material.youngs_modulus * sim.dt)
    chunk = 200
    # Elastic energy of the solid under the seating pressure (J/m): the smallest stored energy
    # against which the kinetic energy is judged.
    stored_floor = 0.5 * seating_pressure**2 / material.youngs_modulus * solid
    last_print = [time.perf_counter()]

    def progress(stage, e, pressure):
        if printer is not None and time.perf_counter() - last_print[0] > 10.0:
            last_print[0] = time.perf_counter()
            printer(f"  compaction ({stage}): e = {e:.4f}, p = {pressure:.4g} Pa, step {sim.step}, "
                    f"{sim.step / (last_print[0] - start):.0f} steps/s")
    history = {"step": [], "time": [], "void_ratio": [], "pressure": [], "kinetic_ratio": []}

    def measure():
        b = walls_box(sim)
        lengths = np.array([b[2] - b[0], b[2] - b[0], b[3] - b[1], b[3] - b[1]])
        forces = np.array([sim.wall_normal_force(w) for w in range(4)])
        pressure = float(np.mean(forces / lengths))
        e = void_ratio((b[2] - b[0]) * (b[3] - b[1]), solid_area(sim.position, mesh.element_nodes))
        ledger = sim.energy()
        # The floor keeps "at rest" meaningful for a packing that carries almost no load.
        stored = max(ledger["strain_energy"] + ledger["contact_energy"], stored_floor)
        kinetic_ratio = ledger["kinetic_energy"] / stored
        for key, value in zip(history, (sim.step, sim.time, e, pressure, kinetic_ratio)):
            history[key].append(value)
        return b, lengths, pressure, e, kinetic_ratio

    def servo(pressure_target, speed_cap):
        b = walls_box(sim)
        lengths = np.array([b[2] - b[0], b[2] - b[0], b[3] - b[1], b[3] - b[1]])
        for w in range(4):
            sim.set_wall_servo(w, pressure_target * lengths[w], gain, speed_cap)

    def relax(limit):
        for _ in range(limit // chunk):
            sim.run(chunk)
            _, _, pressure, e, kinetic_ratio = measure()
            if kinetic_ratio < 1e-4:
                return
            progress("hold", e, pressure)
        raise RuntimeError("the assembly did not come to rest within the step limit")

    # 1. Densify.
    while True:
        b, lengths, pressure, e, kinetic_ratio = measure()
        if target_void_ratio is not None and e <= target_void_ratio + _VOID_RATIO_TOLERANCE:
            # At a low friction the assembly may still flow (carry almost no load) at the
            # target density; it is then held there, not squeezed to a denser jammed state.
            break
        at_pressure = abs(pressure / compaction_pressure - 1.0) < 0.02 and kinetic_ratio < 1e-3
        if at_pressure:
            if target_void_ratio is None:
                break
            # Jammed above the target: lower the inter-particle friction, the usual way of
            # reaching a prescribed density in DEM, down to frictionless before giving up.
            friction = sim.contact.friction
            if friction == 0.0:
                raise RuntimeError(
                    f"assembly.target_void_ratio = {target_void_ratio} cannot be reached: the "
                    f"assembly is at rest at e = {e:.4f} under assembly.compaction_pressure = "
                    f"{compaction_pressure:g} Pa even without friction (lower the target or "
                    "raise the pressure)")
            friction = 0.0 if friction < 0.01 else 0.5 * friction
            sim.contact = replace(sim.contact, friction=friction)
            if printer is not None:
                printer(f"  compaction: jammed at e = {e:.4f} > target {target_void_ratio}; "
                        f"friction lowered to {friction:.3g}")
        cap = speed_limit
        if target_void_ratio is not None:
            # slow down over the last stretch of void ratio so the walls stop on the target
            cap *= min(1.0, max(0.1, (e - target_void_ratio) / _SLOW_DOWN_VOID_RATIO))
        servo(compaction_pressure, cap)
        sim.run(chunk)
        if sim.step > max_steps:
            raise RuntimeError(f"compaction did not finish within {max_steps} steps (e = {e:.4f})")
        progress("densify", e, pressure)
    # 2. Hold: stop the walls and let the assembly come to rest.
    for w in range(4):
        sim.set_wall_velocity(w, (0.0, 0.0))
    if target_void_ratio is not None:
        # A packing that still flows at the target density has particles drifting without
        # contact, which local damping cannot stop (it acts on the out-of-balance force); as is
        # usual at the end of a DEM preparation, their velocities are set to zero and what load
        # the packing carries settles from rest.
        sim.velocity[...] = 0.0
        sim.velocity_previous[...] = 0.0
    relax(max_steps)
    # 3. Unload to the seating pressure and come to rest there.
    if target_void_ratio is None:
        servo(seating_pressure, speed_limit)
        for _ in range(max_steps // chunk):
            sim.run(chunk)
            b, lengths, pressure, e, kinetic_ratio = measure()
            if abs(pressure / seating_pressure - 1.0) < 0.05 and kinetic_ratio < 1e-3:
                break
            progress("unload", e, pressure)
            servo(seating_pressure, speed_limit)
    else:
        # Unload outwards only: a wall that carries more than the seating pressure backs off, a
        # wall that carries less stays put, so the void ratio stays on the target (a packing
        # that flows at the target density keeps the little load it has).
        for _ in range(max_steps // chunk):
            b, lengths, pressure, e, kinetic_ratio = measure()
            loaded = [sim.wall_normal_force(w) > 1.05 * seating_pressure * lengths[w]
                      for w in range(4)]
            if not any(loaded) and kinetic_ratio < 1e-3:
                break
            progress("unload", e, pressure)
            for w in range(4):
                if loaded[w]:
                    sim.set_wall_servo(w, seating_pressure * lengths[w], gain, speed_limit)
                else:
                    sim.set_wall_velocity(w, (0.0, 0.0))
            sim.run(chunk)
    b, lengths, pressure, e, _ = measure()
    if target_void_ratio is not None and pressure < seating_pressure and printer is not None:
        printer(f"  compaction: at the target void ratio the packing carries {pressure:.3g} Pa, "
                f"less than the seating pressure {seating_pressure:g} Pa: it is looser than it "
                "jams at this friction (consolidation before a test densifies it; a higher "
                "compaction friction gives a load-bearing packing at this void ratio)")
    reference = Mesh(sim.position.copy(), mesh.element_nodes.copy(), mesh.element_body.copy())
    return CompactionResult(mesh=reference, box=b, void_ratio=e, pressure=pressure,
                            history={k: np.asarray(v) for k, v in history.items()},
                            steps=sim.step, seconds=time.perf_counter() - start)
