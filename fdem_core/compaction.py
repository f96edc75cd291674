"""Isotropic compaction of a loose assembly between four servo-controlled rigid walls.

The preparation of a specimen (the third step of the experiment: generate, mesh, compact,
pair), from a loose cloud of grains (void ratio about 1.5 for randomly turned grains) to a
dense, load-bearing packing:

Cundall's local damping (coefficient 0.7) acts throughout, so the particles' rigid motion is
damped and the assembly packs; the tests that follow use their own damping.

0. *Close the loose cloud*: the walls move in at a prescribed speed (inertial number
   ``_COMPACTION_INERTIAL_NUMBER`` at the compaction pressure) and every grain that touches nothing
   is set moving with the walls' affine velocity field at the start of each chunk of steps, so
   the gaps close everywhere at once (as in a periodic cell) instead of the walls sweeping the
   grains into piles, until the grains' coordination number reaches ``_LOOSE_COORDINATION``
   (a contact network has formed).
1. *Densify*: each wall is servo-controlled towards ``compaction_pressure`` times its current
   length, at the compaction friction, its speed capped at the same inertial number, until the
   assembly is **at rest under the pressure**:
   every wall within 2 % of it (wall pressures are exact means over each chunk of steps, from
   the walls' impulse) and the kinetic energy below 1e-4 of the stored elastic energy. Such a
   packing is load-bearing by construction.
2. With a target void ratio instead: the walls stop at the target, the particle velocities
   are set to zero and the assembly relaxes; a packing that jams above the target has its
   friction lowered step by step (the usual DEM technique); one that still flows at the target
   carries less than the seating pressure and is reported as not load-bearing.
3. *Unload* to the seating pressure and relax; that geometry becomes the stress-free reference
   configuration of the paired assemblies, so no large contact overlaps are carried into it.
   Under a pressure the walls are servo-controlled to the seating pressure (every wall within
   5 % of it at rest, or within 50 % after a bounded settling time: a low-friction packing
   creeps at a few kPa); at a target they only back off (a wall carrying more than the
   seating pressure moves out, the others stay), so the void ratio stays on the target.

The result records the wall pressures, whether every wall carries the seating pressure
(``load_bearing``), the coordination number and the share of rattlers.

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
# Wall speed: inertial number of the box strain rate at the compaction pressure, in the loose
# stage (prescribed) and as the cap of the servo-controlled walls after it (which their gain
# bounds further). The packing is judged at rest under the pressure at the end (below), whatever
# the rate that brought it there.
_COMPACTION_INERTIAL_NUMBER = 5e-3
# A loose cloud (coordination number of its grain-grain contacts below _LOOSE_COORDINATION,
# well below the 3 to 4 of a jammed 2D packing: no contact network yet, only grains that meet)
# is closed with its free grains carried by the walls' affine velocity field (see
# compact_assembly). (Wall pressure is no measure of this: grains reaching the walls are
# picked up one by one and load them with up to ten times the compaction pressure, over a
# chunk of steps, while the cloud inside is still loose. As a safeguard for a specimen of too
# few grains to form a network, the loose stage also ends once the walls' mean pressure over a
# chunk exceeds _LOOSE_PRESSURE_LIMIT times the compaction pressure in _LOOSE_LOADED_CHECKS
# checks in a row.)
_LOOSE_COORDINATION = 1.5
_LOOSE_PRESSURE_LIMIT = 20.0
_LOOSE_LOADED_CHECKS = 3
# At rest: the kinetic energy of the grains in the contact network (rattlers left out) below this
# fraction of the stored elastic energy and every wall within _WALL_TOLERANCE of its target.
_REST_KINETIC_RATIO = 1e-4
_WALL_TOLERANCE = 0.02
# Unloaded: every wall within _SEATING_TOLERANCE of the seating pressure and the kinetic energy
# below _SEATING_KINETIC_RATIO of the stored energy. A low-friction packing at a few kPa creeps
# under the servo, its walls settling near the seating pressure rather than onto it: once every
# wall is within _SEATING_BAND of it at rest, the unloading goes on for at most
# _SEATING_SETTLE_CHUNKS chunks of steps towards the tolerance and then stops there (what
# matters is that the walls carry the seating pressure, without the overlaps of the compaction
# pressure). A packing is load-bearing when every wall carries at least
# (1 - _SEATING_BAND) of the seating pressure.
_SEATING_TOLERANCE = 0.05
_SEATING_BAND = 0.5
_SEATING_SETTLE_CHUNKS = 500
_SEATING_KINETIC_RATIO = 1e-3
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
    wall_pressures : ndarray, shape (4,)
        Pressure (Pa) each wall carries at the end (bottom, top, left, right).
    load_bearing : bool
        Whether every wall carries at least half the seating pressure at the end.
    coordination_number : float
        ``2 N_c / N`` of the grain-grain contacts at the end.
    rattler_fraction : float
        Share of the grains with fewer than two contacts (grains or walls) at the end.
    """

    mesh: Mesh
    box: np.ndarray
    void_ratio: float
    pressure: float
    history: dict = field(default_factory=dict)
    steps: int = 0
    seconds: float = 0.0
    wall_pressures: np.ndarray = field(default_factory=lambda: np.zeros(4))
    load_bearing: bool = False
    coordination_number: float = 0.0
    rattler_fraction: float = 0.0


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

    # The box's strain rate from the inertial number at the compaction pressure,
    # I = rate * d * sqrt(rho / p); each wall moves at half the rate times the side it closes
    # (the servo cap: that of the shorter side).
    strain_rate = (_COMPACTION_INERTIAL_NUMBER / mean_diameter
                   * math.sqrt(compaction_pressure / material.density))
    speed_limit = 0.5 * strain_rate * min(box[2] - box[0], box[3] - box[1])
    # Stiffness of the sample seen by a wall ~ E (per unit length, order of magnitude); the servo
    # gain keeps gain * k * dt small and rings neither against the contact dashpots.
    gain = 0.01 / (material.youngs_modulus * sim.dt)
    chunk = 100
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

    last = {"step": sim.step, "impulse": sim.wall_impulse}
    node_body = mesh.node_body()

    def measure():
        """Box, wall lengths, mean pressure, void ratio, kinetic ratio and wall pressures.

        The wall pressures are the exact means since the previous measurement, from the walls'
        impulse (a grain meeting a wall loads it for a few steps only).
        """
        b = walls_box(sim)
        lengths = np.array([b[2] - b[0], b[2] - b[0], b[3] - b[1], b[3] - b[1]])
        impulse = sim.wall_impulse
        interval = (sim.step - last["step"]) * sim.dt
        if interval > 0:
            change = impulse[:4] - last["impulse"][:4]
            forces = -np.einsum("ij,ij->i", change, sim.wall_normal[:4]) / interval
        elif "forces" in last:  # measured again with no step between: the last means
            forces = last["forces"]
        else:
            forces = np.array([sim.wall_normal_force(w) for w in range(4)])
        last["step"], last["impulse"], last["forces"] = sim.step, impulse, forces
        wall_pressures = forces / lengths
        pressure = float(np.mean(wall_pressures))
        e = void_ratio((b[2] - b[0]) * (b[3] - b[1]), solid_area(sim.position, mesh.element_nodes))
        ledger = sim.energy()
        # The floor keeps "at rest" meaningful for a packing that carries almost no load.
        stored = max(ledger["strain_energy"] + ledger["contact_energy"], stored_floor)
        kinetic_ratio = _kinetic_energy_of_the_network(sim, node_body, mesh.n_bodies) / stored
        for key, value in zip(history, (sim.step, sim.time, e, pressure, kinetic_ratio)):
            history[key].append(value)
        return b, lengths, pressure, e, kinetic_ratio, wall_pressures

    def servo(pressure_target, speed_cap):
        b = walls_box(sim)
        lengths = np.array([b[2] - b[0], b[2] - b[0], b[3] - b[1], b[3] - b[1]])
        for w in range(4):
            sim.set_wall_servo(w, pressure_target * lengths[w], gain, speed_cap)

    def relax(limit):
        for _ in range(limit // chunk):
            sim.run(chunk)
            _, _, pressure, e, kinetic_ratio, _ = measure()
            if kinetic_ratio < _REST_KINETIC_RATIO:
                return
            progress("hold", e, pressure)
        raise RuntimeError("the assembly did not come to rest within the step limit")

    # 0. The loose cloud is closed homogeneously: while it is loose the walls move at a
    # prescribed speed and every chunk of steps starts with each grain that touches nothing
    # moving as a rigid body at the walls' affine velocity field (the velocity of its centroid
    # under the box's strain rate), as the grains of a periodic cell move with its strain. The
    # gaps so close at the same rate everywhere, instead of the walls sweeping grains at rest
    # into a pile (with Cundall's damping a loose cloud pushed from its sides is a very viscous
    # one); grains in contact, with grains or walls, move as their contacts push them. Once
    # the grains' coordination number reaches _LOOSE_COORDINATION a contact network has
    # formed, and the servo-controlled walls compact it on.
    grain_nodes = [np.flatnonzero(node_body == body) for body in range(mesh.n_bodies)]

    def carry_with_walls(b):
        centre = 0.5 * np.array([b[0] + b[2], b[1] + b[3]])
        rate = -strain_rate  # the box closes at the same rate along x and y
        touching = np.zeros(mesh.n_bodies, dtype=bool)
        contacts = sim.contacts()
        touching[contacts["body_a"]] = True
        touching[contacts["body_b"][contacts["body_b"] >= 0]] = True
        for body in np.flatnonzero(~touching):
            nodes = grain_nodes[body]
            velocity = rate * (sim.position[nodes].mean(axis=0) - centre)
            sim.velocity[nodes] = velocity
            sim.velocity_previous[nodes] = velocity

    loose, loaded_checks = True, 0
    # 1. Densify, until at rest under the compaction pressure (or at the target void ratio).
    while True:
        b, lengths, pressure, e, kinetic_ratio, wall_pressures = measure()
        if target_void_ratio is not None and e <= target_void_ratio + _VOID_RATIO_TOLERANCE:
            # At a low friction the assembly may still flow (carry almost no load) at the
            # target density; it is then held there, not squeezed to a denser jammed state.
            break
        wall_error = float(np.max(np.abs(wall_pressures / compaction_pressure - 1.0)))
        at_rest = wall_error < _WALL_TOLERANCE and kinetic_ratio < _REST_KINETIC_RATIO
        if at_rest and target_void_ratio is None:
            break
        if at_rest:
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
        if loose:
            # (once a contact network has formed it stays)
            coordination = _coordination(sim, mesh.n_bodies)[0]
            loaded_checks = loaded_checks + 1 if pressure >= _LOOSE_PRESSURE_LIMIT \
                * compaction_pressure else 0
            loose = coordination < _LOOSE_COORDINATION and loaded_checks < _LOOSE_LOADED_CHECKS
            if not loose and printer is not None:
                printer(f"  compaction: contact network formed at e = {e:.4f} (coordination "
                        f"number {coordination:.2f}, wall pressure {pressure:.3g} Pa) after "
                        f"{sim.step} steps")
        if loose:
            for w in range(4):
                side = lengths[w + 2 if w < 2 else w - 2]  # the side the wall closes
                sim.set_wall_velocity(w, 0.5 * strain_rate * side * np.asarray(_NORMALS[w]))
            carry_with_walls(b)
        else:
            cap = speed_limit
            if target_void_ratio is not None:
                # slow down over the last stretch of void ratio so the walls stop on the target
                cap *= min(1.0, max(0.1, (e - target_void_ratio) / _SLOW_DOWN_VOID_RATIO))
            servo(compaction_pressure, cap)
        sim.run(chunk)
        if sim.step > max_steps:
            raise RuntimeError(f"compaction did not finish within {max_steps} steps (e = {e:.4f}, "
                               f"mean wall pressure {pressure:.4g} Pa, largest wall error "
                               f"{100 * wall_error:.1f} %, kinetic energy "
                               f"{kinetic_ratio:.3g} of the stored energy)")
        progress("densify", e, pressure)
    if target_void_ratio is not None:
        # 2. Hold at the target: stop the walls and let the assembly come to rest. A packing
        # that still flows at the target density has particles drifting without contact,
        # which local damping cannot stop (it acts on the out-of-balance force); as is usual at
        # the end of a DEM preparation, their velocities are set to zero and what load the
        # packing carries settles from rest.
        for w in range(4):
            sim.set_wall_velocity(w, (0.0, 0.0))
        sim.velocity[...] = 0.0
        sim.velocity_previous[...] = 0.0
        relax(max_steps)
    # 3. Unload to the seating pressure and come to rest there.
    if target_void_ratio is None:
        servo(seating_pressure, speed_limit)
        settling, wall_error = 0, math.inf
        for _ in range(max_steps // chunk):
            sim.run(chunk)
            b, lengths, pressure, e, kinetic_ratio, wall_pressures = measure()
            wall_error = float(np.max(np.abs(wall_pressures / seating_pressure - 1.0)))
            at_rest = kinetic_ratio < _SEATING_KINETIC_RATIO
            if at_rest and wall_error < _SEATING_TOLERANCE:
                break
            settling += 1 if settling or (at_rest and wall_error < _SEATING_BAND) else 0
            if settling > _SEATING_SETTLE_CHUNKS and at_rest and wall_error < _SEATING_BAND:
                break
            progress("unload", e, pressure)
            servo(seating_pressure, speed_limit)
        else:
            raise RuntimeError(f"unloading to assembly.seating_pressure = {seating_pressure:g} "
                               f"Pa did not settle within {max_steps} steps (largest wall error "
                               f"{100 * wall_error:.1f} %)")
    else:
        # Unload outwards only: a wall that carries more than the seating pressure backs off, a
        # wall that carries less stays put, so the void ratio stays on the target (a packing
        # that flows at the target density keeps the little load it has).
        for _ in range(max_steps // chunk):
            b, lengths, pressure, e, kinetic_ratio, _ = measure()
            loaded = [sim.wall_normal_force(w) > 1.05 * seating_pressure * lengths[w]
                      for w in range(4)]
            if not any(loaded) and kinetic_ratio < _SEATING_KINETIC_RATIO:
                break
            progress("unload", e, pressure)
            for w in range(4):
                if loaded[w]:
                    sim.set_wall_servo(w, seating_pressure * lengths[w], gain, speed_limit)
                else:
                    sim.set_wall_velocity(w, (0.0, 0.0))
            sim.run(chunk)
    b, lengths, pressure, e, _, wall_pressures = measure()
    load_bearing = bool(np.min(wall_pressures) >= (1.0 - _SEATING_BAND) * seating_pressure)
    if not load_bearing and printer is not None:
        printer(f"  compaction: the packing is not load-bearing: its walls carry "
                f"{np.min(wall_pressures):.3g}-{np.max(wall_pressures):.3g} Pa, less than the "
                f"seating pressure {seating_pressure:g} Pa, at e = {e:.4f} (a target void ratio "
                "looser than the packing jams at this friction; compaction to the pressure, "
                "target_void_ratio null, always ends load-bearing)")
    coordination, rattlers = _coordination(sim, mesh.n_bodies)
    reference = Mesh(sim.position.copy(), mesh.element_nodes.copy(), mesh.element_body.copy())
    return CompactionResult(mesh=reference, box=b, void_ratio=e, pressure=pressure,
                            history={k: np.asarray(v) for k, v in history.items()},
                            steps=sim.step, seconds=time.perf_counter() - start,
                            wall_pressures=wall_pressures, load_bearing=load_bearing,
                            coordination_number=coordination, rattler_fraction=rattlers)


def _kinetic_energy_of_the_network(sim: Simulation, node_body: np.ndarray,
                                   n_particles: int) -> float:
    """Kinetic energy (J/m) of the grains with at least two contacts (grains or walls).

    A rattler (fewer than two contacts) carries no load, and local damping, which acts on the
    out-of-balance force, cannot stop one bouncing in its cage: its kinetic energy says nothing
    about whether the packing is at rest, and would keep a few-grain specimen from ever being
    so. (The velocities at the mid-step, as the ledger's kinetic energy.)
    """
    _, count = _contact_counts(sim, n_particles)
    loaded = (count >= 2)[node_body]
    v_mid = 0.5 * (sim.velocity[loaded] + sim.velocity_previous[loaded])
    return 0.5 * float(np.sum(sim.mass[loaded, None] * v_mid * v_mid))


def _coordination(sim: Simulation, n_particles: int) -> tuple[float, float]:
    """Coordination number ``2 N_c / N`` of grain-grain contacts and the share of rattlers.

    ``N_c`` counts the distinct pairs of grains in contact (a pair touching at several nodes
    counts once); a rattler is a grain with fewer than two grain or wall contacts, which
    carries no load.
    """
    pairs, count = _contact_counts(sim, n_particles)
    return 2.0 * len(pairs) / n_particles, float(np.mean(count < 2))


def _contact_counts(sim: Simulation, n_particles: int) -> tuple[np.ndarray, np.ndarray]:
    """Distinct grain-grain contact pairs (n_pairs, 2) and contacts per grain (grains and walls,
    a pair touching at several nodes once), shape (n_particles,)."""
    contacts = sim.contacts()
    a, b = contacts["body_a"], contacts["body_b"]
    grains = (b >= 0) & (a != b)
    pairs = np.unique(np.sort(np.stack([a[grains], b[grains]], axis=1), axis=1), axis=0)
    walls = np.unique(np.stack([a[b < 0], b[b < 0]], axis=1), axis=0)
    count = np.bincount(pairs.ravel(), minlength=n_particles) + np.bincount(
        walls[:, 0], minlength=n_particles)
    return pairs, count
