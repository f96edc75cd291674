"""The model and its state: :class:`Simulation`, the public entry point of the core.

A :class:`Simulation` owns every array of the model (struct of arrays, SI units) and drives the
compiled step loop of :mod:`fdem_core.solver`. Typical use::

    sim = Simulation(mesh, Material(), CohesiveParameters(), ContactParameters())
    top = sim.add_wall(point=(0, 0.01), normal=(0, -1), velocity=(0, -0.05))
    sim.run(10_000)
    sim.energy()["fracture_energy"], sim.wall_force(top)

Internal sign convention: tension positive (Cauchy stresses of :attr:`element_stress`); the
soil-mechanics flip happens in the output layer.
"""

from __future__ import annotations

import time

import numba
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import solver as _solver
from .bulk import _hourglass_stiffness, bulk_geometry, lumped_mass
from .cohesive import CohesiveState, penalty_stiffness
from .contact import (PAIR_HISTORY_COLUMNS, PAIR_SEGMENT_COLUMNS, _fill_pair_segments,
                      build_candidate_pairs, segment_tributary_lengths)
from .mesh import Mesh, element_edges
from .parameters import CohesiveParameters, ContactParameters, Material, SolverParameters
from .timestep import bulk_frequency_bound, spring_frequency_bound, stable_time_step

__all__ = ["Simulation", "SimulationError", "stable_servo_gain"]

_MIXED_LAW_CODE = {"bk": 0, "power": 1}
# Contact results of the last evaluated step, carried over a refresh of the contact surfaces.
_PAIR_RESULTS = ("_pair_state", "_pair_force", "_pair_xi", "_pair_gap", "_pair_energy",
                 "_pair_dissipation", "_pair_dashpot_force")
_WALL_RESULTS = ("_wall_node_force", "_wall_node_energy", "_wall_node_dissipation",
                 "_wall_node_dashpot_force")
# Below this many elements + CIEs per thread, an extra thread costs more than it saves.
_ITEMS_PER_THREAD = 3000


#: Largest loop gain 2 g c + g k dt of a servo wall through its contacts (stable_servo_gain).
SERVO_LOOP_BOUND = 1.2


def stable_servo_gain(gain: float, stiffness: float, dashpot: float, dt: float) -> float:
    """The servo gain (m/s per N/m), reduced where needed so that the wall does not ring.

    A proportional servo moves its wall at ``v = g e`` with ``e`` the force error, and the
    force it carries responds to the wall's motion through its contacts: by ``c dv`` at once
    (their dashpots, summed coefficient ``c``) and by ``k v dt`` per step (their springs,
    summed stiffness ``k``). With the particles held, the error then follows
    ``e[n+1] = (1 - a - b) e[n] + a e[n-1]``, ``a = g c`` and ``b = g k dt``, whose roots
    ``lambda^2 - (1 - a - b) lambda - a = 0`` reach -1 when ``2a + b = 2``: the wall then
    alternates between two speeds every step for ever (seen on a 24-grain breakable sample with
    25 fragment nodes on a wall: 2a + b = 1.96, wall error stuck at 10-42 %). The nodes' own
    motion lowers the limit: a servo on a block of 8 x 4 quads held its target to 1e-3 up to
    2a + b = 1.2 and rang by its target and more from 1.3 on. The gain is capped at
    ``2a + b <= SERVO_LOOP_BOUND`` (1.2), which leaves the servo as it was wherever it was stable
    (the 25-grain breakable test sample reaches 1.1 in consolidation).

    Parameters
    ----------
    gain : float
        The gain asked for (m/s per N/m).
    stiffness, dashpot : float
        Summed normal stiffness (N/m per m) and dashpot coefficient (N s/m per m) of the wall's
        contacts (:meth:`Simulation.wall_contact_coefficients`).
    dt : float
        Time step (s).
    """
    loop = 2.0 * dashpot + stiffness * dt
    if loop <= 0.0:
        return gain
    return min(gain, SERVO_LOOP_BOUND / loop)


class SimulationError(RuntimeError):
    """The run cannot go on (non-finite state, ...); the message names step and quantity."""


def _scheduling_workers() -> int:
    """Shares of the driver's scheduled loops (:mod:`fdem_core.scheduling`): one per thread
    of the current Numba setting. (Any count gives the same results; the tests run more
    shares than threads, so that whole shares are taken by other workers.)"""
    return numba.get_num_threads()


def _check_body_material(body_material, n_bodies: int) -> dict:
    """Validate ``body_material`` (body id -> Material) and return it as a plain dict."""
    if body_material is None:
        return {}
    if not isinstance(body_material, dict):
        raise TypeError("body_material must be a dict of body id -> Material, got "
                        f"{type(body_material).__name__}")
    checked = {}
    for body, own in body_material.items():
        if isinstance(body, (bool, np.bool_)) or not isinstance(body, (int, np.integer)):
            raise TypeError(f"body_material keys must be body ids (int), got {body!r}")
        if not 0 <= body < n_bodies:
            raise ValueError(f"body_material: body {body} is not in the mesh's bodies "
                             f"0..{n_bodies - 1}")
        if not isinstance(own, Material):
            raise TypeError(f"body_material[{body}] must be a fdem_core.Material, got "
                            f"{type(own).__name__}")
        checked[int(body)] = own
    return checked


def _incidence(items_nodes: np.ndarray, n_nodes: int):
    """CSR map node -> (item * 4 + corner) entries, ordered by item then corner."""
    flat = items_nodes.ravel()
    order = np.argsort(flat, kind="stable")
    counts = np.bincount(flat, minlength=n_nodes)
    ptr = np.zeros(n_nodes + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    return ptr, order.astype(np.int64)


def _first_entries(ptr: np.ndarray, entry: np.ndarray, width: int, fill: int = 0,
                   dtype=np.int64) -> np.ndarray:
    """The first ``width`` entries of each node of the CSR map of :func:`_incidence`, in their
    order, as a (n_nodes, width) table of ``dtype`` with ``fill`` in the unused slots."""
    count = np.diff(ptr)
    table = np.full((len(count), width), fill, dtype=dtype)
    slot = np.arange(len(entry)) - np.repeat(ptr[:-1], count)
    kept = slot < width
    table[np.repeat(np.arange(len(count)), count)[kept], slot[kept]] = entry[kept]
    return table


def _cie_pair_slots(entry: np.ndarray) -> np.ndarray:
    """CIE corner entries ``4 * cie + corner`` as signed pair slots ``4 * cie + 2 * pair +
    sign``, the driver's CIE entries.

    A CIE stores one force per node pair (:class:`fdem_core.cohesive.CohesiveState`): pair 0
    is ``(a0, b0)`` (corners 0 and 3), pair 1 ``(a1, b1)`` (corners 1 and 2), and face A's
    corners (0 and 1, sign 1) carry its negative. ``slot // 4`` is still the CIE.
    """
    corner = entry % 4
    pair = (corner == 1) | (corner == 2)
    face_a = corner < 2
    return (entry - corner + 2 * pair + face_a).astype(np.int64)


def _two_slot_incidence(ptr: np.ndarray, entry: np.ndarray):
    """The CSR map of :func:`_incidence` as two slots per node, where no node has more entries.

    Returns (n_nodes, 2) int32: each node's entries in their CSR order, -1 in an unused slot;
    empty, with ``n_nodes = 0``, if a node has more than two entries or an entry does not fit
    in an int32. (Four bytes a slot: the breakable gather reads the table every step.)
    """
    count = np.diff(ptr)
    if len(count) and (count.max() > 2 or entry.max(initial=0) > np.iinfo(np.int32).max):
        return np.zeros((0, 2), dtype=np.int32)
    return _first_entries(ptr, entry, 2, fill=-1, dtype=np.int32)


def _segment_fans(mesh: Mesh, seg_nodes: np.ndarray, seg_element: np.ndarray):
    """CSR map segment -> the elements of its body that touch the surface only at its end nodes.

    Where a surface vertex is shared by three or more elements, those in the middle have no
    face on the surface: a node that penetrated into one of them is inside the master body but
    inside the element of no face, and the contact kernel accepts a face at that vertex when
    the node is inside one of these elements (:func:`fdem_core.contact._segment_contacts`).
    Elements with a face on the surface are left out: a node in one of them is in contact with
    that face, and the face next to it must not take it over (its line lies at another depth:
    two discs colliding head on then gained 5 % of their kinetic energy). Twins (same
    ``node_origin``) count as one vertex and one edge, so a breakable mesh has the fans of its
    unbreakable twin.
    """
    origin = mesh.node_origin.astype(np.int64)
    element_origin = origin[mesh.element_nodes]
    ptr, entry = _incidence(element_origin, int(origin.max()) + 1 if len(origin) else 0)
    body = mesh.element_body
    # surface elements: those with an edge (by origin) that no other element shares
    lo = np.minimum(element_origin, np.roll(element_origin, -1, axis=1)).ravel()
    hi = np.maximum(element_origin, np.roll(element_origin, -1, axis=1)).ravel()
    _, inverse, counts = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True,
                                   return_counts=True)
    surface = (counts[inverse.ravel()] == 1).reshape(-1, 4).any(axis=1)
    counts = np.zeros(len(seg_nodes) + 1, dtype=np.int64)
    fans = []
    for s, (a, b) in enumerate(seg_nodes):
        own = seg_element[s]
        found = set()
        for o in (origin[a], origin[b]):
            for e in entry[ptr[o]:ptr[o + 1]] // 4:
                if not surface[e] and body[e] == body[own]:
                    found.add(int(e))
        fan = sorted(found)
        fans.extend(fan)
        counts[s + 1] = len(fan)
    return np.cumsum(counts), np.asarray(fans, dtype=np.int64)


class Simulation:
    """A 2D FDEM model: bodies meshed in quads, optional CIEs, contact, rigid walls.

    Parameters
    ----------
    mesh : Mesh
        Bodies (and CIEs, for a breakable mesh) in their stress-free reference configuration.
    material : Material, optional
    cohesive : CohesiveParameters, optional
        Used when ``mesh`` has CIEs.
    contact : ContactParameters, optional
    solver : SolverParameters, optional
    body_material : dict of int to Material, optional
        Own material of some bodies (e.g. a membrane, :mod:`fdem_core.membrane`): their elements
        use its density, Young's modulus and Poisson ratio for mass, bulk stiffness, hourglass
        control, CIE penalties and the stable time step. Every other body uses ``material``.
        Contact penalties always use ``material`` (the particles' modulus, ``kn = alpha_n E /
        h`` with ``h`` the slave node's element size), whichever bodies touch: a soft body then
        lets no particle into it, and its density decides whether its contacts cost time step.
    """

    def __init__(self, mesh: Mesh, material: Material | None = None,
                 cohesive: CohesiveParameters | None = None,
                 contact: ContactParameters | None = None,
                 solver: SolverParameters | None = None,
                 body_material: dict | None = None):
        if not isinstance(mesh, Mesh):
            raise TypeError(f"mesh must be a fdem_core.Mesh, got {type(mesh).__name__}")
        self.mesh = mesh
        self.material = material or Material()
        self.cohesive = cohesive or CohesiveParameters()
        self.contact = contact or ContactParameters()
        self.solver = solver or SolverParameters()
        n = mesh.n_nodes
        m = mesh.n_elements
        mat = self.material
        self.body_material = _check_body_material(body_material, mesh.n_bodies)
        # Materials in use: 0 is ``material``, then each distinct body material.
        self._materials = [mat]
        body_index = np.zeros(mesh.n_bodies, dtype=np.int64)
        for body, own in sorted(self.body_material.items()):
            if own not in self._materials:
                self._materials.append(own)
            body_index[body] = self._materials.index(own)
        self.element_material = body_index[mesh.element_body]
        self.element_density = np.array([x.density for x in self._materials])[
            self.element_material]
        self.element_lame_lambda = np.array([x.lame_lambda for x in self._materials])[
            self.element_material]
        self.element_shear_modulus = np.array([x.shear_modulus for x in self._materials])[
            self.element_material]

        # Nodes.
        self.position = mesh.reference_position.copy()
        self.velocity = np.zeros((n, 2))
        self.velocity_previous = np.zeros((n, 2))
        self.fixed = np.zeros((n, 2), dtype=np.int8)
        self.prescribed_velocity = np.zeros((n, 2))
        self.applied_force = np.zeros((n, 2))
        self._reaction_previous = np.zeros((n, 2))
        self._internal_force = np.zeros((n, 2))

        # Bulk elements.
        self.shape_gradient, self.element_area, self.hourglass_vector = bulk_geometry(
            mesh.reference_position, mesh.element_nodes)
        self.mass = lumped_mass(mesh.element_nodes, self.element_area, self.element_density, n)
        if np.any(self.mass <= 0):
            raise ValueError("every node must belong to an element (a node has no mass)")
        self.element_force = np.zeros((m, 4, 2))
        self.element_stress = np.zeros((m, 3))
        self.element_strain_energy = np.zeros(m)
        self._element_damping_power = np.zeros(m)
        self._element_damping_energy = np.zeros(m)
        self._node_elem_ptr, self._node_elem_entry = _incidence(mesh.element_nodes, n)
        self._hourglass_stiffness = np.zeros(m)
        self._hourglass_stiffness_for = None  # made at the first driver call
        element_size = np.sqrt(self.element_area)
        incident_size = np.bincount(mesh.element_nodes.ravel(), np.repeat(element_size, 4), n)
        self.node_size = incident_size / np.bincount(mesh.element_nodes.ravel(), minlength=n)

        # Cohesive interface elements.
        c = mesh.n_cie
        ref = mesh.reference_position
        cn = mesh.cie_nodes
        # (the CIE kernel indexes nodes unsigned: an index outside the nodes must not reach it)
        if c and (cn.dtype.kind not in "iu" or cn.ndim != 2 or cn.shape[1] != 4
                  or cn.min() < 0 or cn.max() >= n):
            raise ValueError(f"mesh.cie_nodes must be integer node indices in [0, {n}) of shape "
                             f"(n_cie, 4), got {cn.dtype} of shape {cn.shape}")
        self.cie_weight = 0.5 * np.linalg.norm(ref[cn[:, 1]] - ref[cn[:, 0]], axis=1)
        cie_size = np.sqrt(0.5 * self.element_area[mesh.cie_elements].sum(axis=1)) if c else \
            np.zeros(0)
        self.kn0 = np.zeros(c)
        self.ks0 = np.zeros(c)
        cie_material = self.element_material[mesh.cie_elements[:, 0]]
        for k, own in enumerate(self._materials):
            chosen = cie_material == k
            if chosen.any():
                kn0, ks0 = penalty_stiffness(own.youngs_modulus, own.poisson_ratio,
                                             cie_size[chosen], self.cohesive.penalty_factor)
                self.kn0[chosen] = kn0
                self.ks0[chosen] = ks0
        self.cie_state = CohesiveState.empty(c)
        self._cie_damping_energy = np.zeros(c)
        self._node_cie_ptr, corner_entry = _incidence(cn, n)
        self._node_cie_entry = _cie_pair_slots(corner_entry)
        # Every node its own element's corner and the corner of at most two CIEs (breakable
        # meshes): the gather reads no element incidence, and the CIE entries from two slots.
        # (It reads both slots of every node, so there must be a CIE force to read: a mesh of
        # one-quad grains without CIEs takes the general gather.)
        self._node_cie_pair = _two_slot_incidence(self._node_cie_ptr, self._node_cie_entry)
        self._own_corner = bool(n == 4 * m and c > 0
                                and np.array_equal(mesh.element_nodes.ravel(), np.arange(n))
                                and len(self._node_cie_pair) == n)
        # Otherwise (nodes shared by elements) the gather reads each node's first four element
        # entries from a table too, and only the entries beyond from the incidence.
        self._node_elem_four = (np.zeros((0, 4), dtype=np.int64) if self._own_corner else
                                _first_entries(self._node_elem_ptr, self._node_elem_entry, 4))
        self._cie_block_start = _solver.cie_block_ranges(mesh.cie_elements[:, 0], m)
        # The parts of the driver's element loop, each gathering the nodes it alone touches;
        # as many parts for each thread the driver may use.
        self._part_block_start, self._part_run_ptr, self._node_runs = _solver.gather_parts(
            self._node_elem_ptr, self._node_elem_entry, self._node_cie_ptr,
            self._node_cie_entry, self._cie_block_start, m,
            threads=numba.config.NUMBA_NUM_THREADS)

        # Contact surfaces: every element edge is a potential segment.
        self.seg_nodes = element_edges(mesh.element_nodes)
        self.seg_element = np.repeat(np.arange(m, dtype=np.int64), 4)
        self.seg_body = mesh.element_body[self.seg_element]
        self.seg_size = element_size[self.seg_element]
        self._seg_fan_ptr, self._seg_fan = _segment_fans(mesh, self.seg_nodes, self.seg_element)
        self.node_body = mesh.node_body()
        self.seg_active = self._initial_active_segments()
        # For the contact exclusions: the (first) element of each node and the CIE of each edge.
        self._node_element = np.zeros(n, dtype=np.int64)
        self._node_element[mesh.element_nodes[::-1].ravel()] = np.repeat(
            np.arange(m - 1, -1, -1, dtype=np.int64), 4)
        self._edge_cie = np.full(4 * m, -1, dtype=np.int64)
        self._edge_cie[mesh.cie_edges.ravel()] = np.repeat(np.arange(c, dtype=np.int64), 2)
        # Friction and dashpot energy (J/m) dissipated at each node, in the driver's
        # contact-node rows (_contact_dissipation, made by the refresh) while the node is on
        # the contact list; a node taken off it keeps its sum here.
        self._off_list_contact_dissipation = np.zeros((n, 2))
        self._node_local_damping_energy = np.zeros(n)
        self._pairs_capacity = 0
        # Room in the contact pair arrays, grown when the driver reports overflow.
        self.min_pairs_capacity = 1024
        self._pair_count = np.array([-1], dtype=np.int64)
        self._contact_nodes = np.zeros(0, dtype=np.int64)
        self._contact_block_start = _solver.contact_block_ranges(self._contact_nodes, n)

        # Walls (half-planes), grown by add_wall.
        self.wall_point = np.zeros((0, 2))
        self.wall_normal = np.zeros((0, 2))
        self.wall_velocity = np.zeros((0, 2))
        self._wall_displacement_step = np.zeros((0, 2))
        self.wall_mode = np.zeros(0, dtype=np.int64)
        self.wall_target_force = np.zeros(0)
        self.wall_gain = np.zeros(0)
        self.wall_max_speed = np.zeros(0)
        self.wall_friction = np.zeros(0)
        self._wall_force = np.zeros((0, 2))
        self._wall_force_previous = np.zeros((0, 2))
        self._wall_work = np.zeros(0)
        # Impulse (N s/m) of the particles on each wall since the start, shape (n_walls, 2).
        self._wall_impulse = np.zeros((0, 2))
        self._work_accumulator = np.zeros(2)  # [applied loads, supports]

        # No contact node yet: the refresh makes the contact-node tables.
        self._contact_force = np.zeros((0, 2))
        self._contact_dissipation = np.zeros((0, 2))
        self._refresh_contact_surfaces()

        # Time step and damping.
        sp = self.solver
        omega2_bulk = 0.0
        for k, own in enumerate(self._materials):
            chosen = self.element_material == k
            if chosen.all():
                chosen = slice(None)  # one material: no copies of the element arrays
            elif not chosen.any():
                continue
            omega2_bulk = max(omega2_bulk, bulk_frequency_bound(
                self.shape_gradient[chosen], self.element_area[chosen],
                self.hourglass_vector[chosen], own.density, own.lame_lambda,
                own.shear_modulus, sp.hourglass_coefficient))
        pairs_a = np.concatenate([cn[:, 0], cn[:, 1]])
        pairs_b = np.concatenate([cn[:, 3], cn[:, 2]])
        springs = np.concatenate([self.kn0, self.kn0]) * np.concatenate(
            [self.cie_weight, self.cie_weight])
        omega2_cie = spring_frequency_bound(pairs_a, pairs_b, springs, self.mass)
        self.omega_max = float(np.sqrt(omega2_bulk + omega2_cie + self._contact_frequency2()))
        xi = sp.damping_coefficient if sp.damping_kind == "stiffness" else 0.0
        self.damping_beta = 2.0 * xi / self.omega_max
        self.local_damping = sp.damping_coefficient if sp.damping_kind == "local" else 0.0
        self.dt = stable_time_step(omega2_bulk, omega2_cie, self._contact_frequency2(),
                                   sp.safety_factor, xi)
        # Threads used: at most one per this many elements + CIEs (set 1 to use them all).
        self.items_per_thread = _ITEMS_PER_THREAD
        self.step = 0
        self._started = False
        self._initial_energy = 0.0
        self.wall_clock = 0.0

    # ------------------------------------------------------------------ set-up
    def _initial_active_segments(self) -> np.ndarray:
        """Body-boundary edges: not shared with another element, and not a CIE face."""
        edges = self.seg_nodes
        origin = self.mesh.node_origin
        lo = np.minimum(origin[edges[:, 0]], origin[edges[:, 1]])
        hi = np.maximum(origin[edges[:, 0]], origin[edges[:, 1]])
        key = np.stack([self.seg_body, lo, hi], axis=1)
        _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        return (counts[inverse.ravel()] == 1).astype(np.int8)

    def _contact_frequency2(self) -> float:
        k = (self.contact.normal_penalty_factor * self.material.youngs_modulus
             / self.node_size * self.node_tributary)
        nodes = np.flatnonzero(self.node_tributary > 0)
        return spring_frequency_bound(nodes, nodes, k[nodes], self.mass)

    def _refresh_contact_surfaces(self):
        """Recompute contact nodes, tributary lengths and the pair list; keep friction history.

        The contact results of the last evaluated step (per pair and per wall contact: state,
        force, stored energy, ...) are carried over to the pairs and nodes that remain, so
        :meth:`energy` and :meth:`contacts` read the same state before and after a refresh
        (the driver overwrites these arrays in the next step before it reads them).
        """
        n = self.mesh.n_nodes
        old_nodes = self._contact_nodes
        old_count = max(int(self._pair_count[0]), 0)
        old_keys = old_ft = None
        old_results = {}
        if old_count:
            old_keys = (old_nodes[self._pair_node[:old_count]] * len(self.seg_nodes)
                        + self._pair_seg[:old_count])
            old_ft = self._pair_ft_old[:old_count].copy()
            old_results = {name: getattr(self, name)[:old_count].copy()
                           for name in _PAIR_RESULTS}
        old_wall_ft = None
        old_wall_results = {}
        if len(old_nodes) and hasattr(self, "_wall_ft_old"):
            # Indexed by the old contact-node numbering; mapped to the new one below.
            old_wall_ft = self._wall_ft_old.copy()
            old_wall_results = {name: getattr(self, name).copy() for name in _WALL_RESULTS}

        self._node_glue = self._glue_groups()
        self.active_segments = np.flatnonzero(self.seg_active).astype(np.int64)
        self.node_tributary = segment_tributary_lengths(self.mesh.reference_position,
                                                        self.seg_nodes, self.seg_active, n)
        self._contact_nodes = np.flatnonzero(self.node_tributary > 0).astype(np.int64)
        self._contact_block_start = _solver.contact_block_ranges(self._contact_nodes, n)
        k = len(self._contact_nodes)
        # Each new contact node's row in the old contact-node tables (-1: new on the list),
        # from which the per-node results below are carried over (vectorised: a Python loop
        # over the contact nodes cost most of a refresh).
        old_row = np.full(n, -1, dtype=np.int64)
        old_row[old_nodes] = np.arange(len(old_nodes))
        source = old_row[self._contact_nodes]
        stays = source >= 0
        # The contact force (N/m) of each contact node, in contact-node rows (no other node
        # gets any); a node that stays on the list keeps its force, one taken off loses it.
        # The dissipation summed at each node moves to its new row, or off the list.
        old_force = self._contact_force
        self._contact_force = np.zeros((k, 2))
        self._contact_force[stays] = old_force[source[stays]]
        off_list = self._off_list_contact_dissipation
        off_list[old_nodes] = self._contact_dissipation
        self._contact_dissipation = off_list[self._contact_nodes]
        off_list[self._contact_nodes] = 0.0
        # What the contact kernels read of each contact node, in contact-node order (read in
        # that order, these rows stream; looked up by node id, each would be a cache miss).
        self._contact_tributary = self.node_tributary[self._contact_nodes]
        self._contact_size = self.node_size[self._contact_nodes]
        self._contact_body = self.node_body[self._contact_nodes].astype(np.int64)
        # End nodes of the active segments of each contact node (CSR), for its outward normal.
        index = np.full(n, -1, dtype=np.int64)
        index[self._contact_nodes] = np.arange(k)
        # Each node's contact-node row (-1: none); the rows in which the driver's move copies
        # the contact nodes' x_n and v_{n-1/2} for the contact kernels (scratch: written in
        # every step before they are read), and their masses.
        self._contact_index = index
        self._contact_position = np.zeros((k, 2))
        self._contact_velocity_previous = np.zeros((k, 2))
        self._contact_mass = self.mass[self._contact_nodes]
        ends = self.seg_nodes[self.active_segments]
        owner = index[ends.ravel()]
        order = np.argsort(owner, kind="stable")
        # (as contact-node rows, where the kernel reads their positions)
        self._node_seg_end_rows = index[np.repeat(ends, 2, axis=0)[order]]
        self._node_seg_ptr = np.zeros(k + 1, dtype=np.int64)
        np.cumsum(np.bincount(owner, minlength=k), out=self._node_seg_ptr[1:])
        self._verlet_margin = self.solver.verlet_margin * float(self.node_size.min())
        pair_node, pair_seg = build_candidate_pairs(
            self.position, self._contact_nodes, self.seg_nodes, self.seg_element,
            self.active_segments, self.mesh.element_nodes, self._node_glue,
            self._verlet_margin, node_element=self._node_element, edge_cie=self._edge_cie,
            cie_elements=self.mesh.cie_elements, cie_released=self.cie_state.cie_released)
        count = len(pair_node)
        self._allocate_pairs(max(4 * count, self.min_pairs_capacity, self._pairs_capacity))
        self._pair_node[:count] = pair_node
        self._pair_seg[:count] = pair_seg
        self._pair_count[0] = count
        _fill_pair_segments(count, self._pair_node, self._pair_seg, self._contact_body,
                            self._contact_index, self.seg_nodes, self.seg_element,
                            self.seg_body, self.seg_size, self._pair_segment,
                            self._pair_seg_size)
        if old_count:
            new_keys = self._contact_nodes[pair_node] * len(self.seg_nodes) + pair_seg
            where = np.searchsorted(old_keys, new_keys)
            where = np.minimum(where, old_count - 1)
            match = old_keys[where] == new_keys
            self._pair_ft_old[:count] = np.where(match[:, None], old_ft[where], 0.0)
            for name, values in old_results.items():
                kept = values[where]
                kept[~match] = 0
                getattr(self, name)[:count] = kept
        self._pair_start = np.zeros(k + 1, dtype=np.int64)
        np.cumsum(np.bincount(pair_node, minlength=k), out=self._pair_start[1:])
        self._build_position = self.position[self._contact_nodes].copy()
        n_walls = len(self.wall_point)
        # Wall contact history of each contact node and wall: the tangential force (N/m) and
        # the contact length of an ongoing contact (m, 0: none; see contact._contact_length).
        self._wall_ft_old = np.zeros((k, n_walls, 2))
        self._wall_ft_new = np.zeros((k, n_walls, 2))
        self._wall_node_force = np.zeros((k, n_walls, 2))
        self._wall_node_energy = np.zeros((k, n_walls))
        self._wall_node_dissipation = np.zeros((k, n_walls, 2))
        self._wall_node_dashpot_force = np.zeros((k, n_walls))
        # every node's wall contacts are computed in the next step (see contact._wall_contacts)
        self._wall_node_state = np.ones(k, dtype=np.int8)
        if old_wall_ft is not None and old_wall_ft.shape[1] == n_walls:
            # each new contact node takes the rows of its old contact-node index
            self._wall_ft_old[stays] = old_wall_ft[source[stays]]
            for name, values in old_wall_results.items():
                getattr(self, name)[stays] = values[source[stays]]

    def _glue_groups(self) -> np.ndarray:
        """Group of every node: nodes held together by CIE points that still act share one.

        Two twin nodes are linked while the CIE point between them acts (not released, whole
        or at that point); a group is a connected set of links, so the twins of a vertex stay in
        one group while the elements around it hold together, and split as the CIEs between them
        let go. The contact search excludes a node from the segments whose end nodes are in its
        group (:func:`fdem_core.contact._build_candidates`, which compares these ids where it
        used to compare node origins): a twin glued to the end of a segment sits on it, but a
        node of a fragment that has come apart, although a twin by origin of the segment's
        end, must not pass through it. Without CIEs the groups are the node origins.

        Returns
        -------
        ndarray of int64, shape (n_nodes,)
        """
        mesh = self.mesh
        if mesh.n_cie == 0:
            return mesh.node_origin.astype(np.int64)
        st = self.cie_state
        held = (st.cie_released == 0)[:, None] & (st.point_released == 0)
        cn = mesh.cie_nodes
        a = np.concatenate([cn[held[:, 0], 0], cn[held[:, 1], 1]])
        b = np.concatenate([cn[held[:, 0], 3], cn[held[:, 1], 2]])
        n = mesh.n_nodes
        graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
        _, labels = connected_components(graph, directed=False)
        return labels.astype(np.int64)

    def _allocate_pairs(self, capacity: int):
        capacity = max(int(capacity), 1)
        old = self._pairs_capacity
        if capacity <= old:
            return
        keep = max(int(self._pair_count[0]), 0) if old else 0
        def grow(name, shape, dtype):
            new = np.zeros(shape, dtype=dtype)
            if keep:
                new[:keep] = getattr(self, name)[:keep]
            setattr(self, name, new)
        grow("_pair_node", capacity, np.int64)
        grow("_pair_seg", capacity, np.int64)
        # the pair's segment, as the kernels read it (contact._fill_pair_segments)
        grow("_pair_segment", (capacity, PAIR_SEGMENT_COLUMNS), np.int64)
        grow("_pair_seg_size", capacity, np.float64)
        # history of each pair: tangential force (N/m), contact length of an ongoing contact (m),
        # initial-penetration offset (m)
        grow("_pair_ft_old", (capacity, PAIR_HISTORY_COLUMNS), np.float64)
        self._pair_ft_new = np.zeros((capacity, PAIR_HISTORY_COLUMNS))
        self._pair_force = np.zeros((capacity, 2))
        self._pair_xi = np.zeros(capacity)
        self._pair_gap = np.zeros(capacity)
        self._pair_state = np.zeros(capacity, dtype=np.int8)
        self._pair_energy = np.zeros(capacity)
        self._pair_dissipation = np.zeros((capacity, 2))
        self._pair_dashpot_force = np.zeros(capacity)
        self._pairs_capacity = capacity

    def add_wall(self, point, normal, velocity=(0.0, 0.0), friction=None) -> int:
        """Add a rigid wall: the half-plane on the far side of the line through ``point``.

        Parameters
        ----------
        point : (2,) array_like
            A point of the wall line (m).
        normal : (2,) array_like
            Normal pointing into the sample (normalised here).
        velocity : (2,) array_like
            Prescribed wall velocity (m/s).
        friction : float, optional
            Coulomb coefficient against this wall (default ``contact.wall_friction``).

        Returns
        -------
        int
            The wall's index.
        """
        point = np.asarray(point, dtype=np.float64).reshape(2)
        normal = np.asarray(normal, dtype=np.float64).reshape(2)
        norm = np.linalg.norm(normal)
        if not np.isfinite(norm) or norm == 0:
            raise ValueError(f"normal must be a non-zero vector, got {normal}")
        friction = self.contact.wall_friction if friction is None else float(friction)
        if friction < 0:
            raise ValueError(f"friction must be >= 0, got {friction}")
        self.wall_point = np.vstack([self.wall_point, point])
        self.wall_normal = np.vstack([self.wall_normal, normal / norm])
        self.wall_velocity = np.vstack([self.wall_velocity, np.asarray(velocity, float)])
        self._wall_displacement_step = np.vstack([self._wall_displacement_step, np.zeros(2)])
        self.wall_mode = np.append(self.wall_mode, 0)
        self.wall_target_force = np.append(self.wall_target_force, 0.0)
        self.wall_gain = np.append(self.wall_gain, 0.0)
        self.wall_max_speed = np.append(self.wall_max_speed, 0.0)
        self.wall_friction = np.append(self.wall_friction, friction)
        self._wall_force = np.vstack([self._wall_force, np.zeros(2)])
        self._wall_force_previous = np.vstack([self._wall_force_previous, np.zeros(2)])
        self._wall_work = np.append(self._wall_work, 0.0)
        self._wall_impulse = np.vstack([self._wall_impulse, np.zeros(2)])
        k = len(self._contact_nodes)
        self._wall_ft_old = np.concatenate([self._wall_ft_old, np.zeros((k, 1, 2))], axis=1)
        self._wall_ft_new = np.zeros_like(self._wall_ft_old)
        self._wall_node_force = np.zeros((k, len(self.wall_point), 2))
        self._wall_node_energy = np.zeros((k, len(self.wall_point)))
        self._wall_node_dissipation = np.zeros((k, len(self.wall_point), 2))
        self._wall_node_dashpot_force = np.zeros((k, len(self.wall_point)))
        self._wall_node_state = np.ones(k, dtype=np.int8)
        return len(self.wall_point) - 1

    def set_wall_velocity(self, wall: int, velocity):
        """Prescribe the velocity (m/s) of ``wall`` (turns a servo wall back to prescribed)."""
        self.wall_mode[wall] = 0
        self.wall_velocity[wall] = np.asarray(velocity, dtype=np.float64).reshape(2)

    def set_wall_servo(self, wall: int, target_force: float, gain: float, max_speed: float,
                       limit_gain: bool = True):
        """Servo-control ``wall``: normal speed = gain * (target - carried normal force).

        Parameters
        ----------
        target_force : float
            Normal force the wall should carry (N/m), compressive positive. A negative value
            is allowed: the wall then backs off at ``gain * |target_force|`` even when it carries
            nothing, which is how an integral (feed-forward) term is added to this proportional
            law (see :mod:`fdem_core.biaxial`).
        gain : float
            m/s per N/m; stable when ``gain * k_sample * dt`` is well below 1 and ``gain * c``
            well below 1, with ``c`` the summed contact dashpot coefficient of the wall's
            contacts (a stiff servo otherwise rings against the dashpot every other step).
        max_speed : float
            Bound on the servo speed (m/s).
        limit_gain : bool
            Cap the gain for the contacts the wall holds now (:func:`stable_servo_gain`), so
            that it cannot ring. The cap holds for these contacts: a protocol that keeps a
            servo on while the contacts change sets it again at each control step (the
            compaction and the biaxial test do). ``False`` uses ``gain`` as it is.
        """
        if not np.isfinite(target_force) or gain < 0 or max_speed < 0:
            raise ValueError("target_force must be finite, gain and max_speed >= 0")
        if limit_gain:
            gain = stable_servo_gain(gain, *self.wall_contact_coefficients(wall), self.dt)
        self.wall_mode[wall] = 1
        self.wall_target_force[wall] = target_force
        self.wall_gain[wall] = gain
        self.wall_max_speed[wall] = max_speed

    def set_wall_pressure(self, wall: int, target_force: float, mass: float, max_speed: float):
        """Load ``wall`` by a constant normal force: a rigid wall of ``mass`` pushed by it.

        The wall's normal speed follows ``mass * dv/dt = target_force - carried`` (carried = the
        normal force the particles exert on it), so on average the wall carries exactly the
        target force, however fast the sample deforms: the boundary of a pressure-controlled
        test. Its inertia shows as fluctuations of the carried force about the target.

        Parameters
        ----------
        target_force : float
            Normal force pushing the wall into the sample (N/m), >= 0.
        mass : float
            Wall mass (kg/m), > 0.
        max_speed : float
            Bound on the wall's normal speed (m/s), a safeguard.
        """
        if not (np.isfinite(target_force) and target_force >= 0 and mass > 0
                and max_speed >= 0):
            raise ValueError("target_force must be >= 0, mass > 0 and max_speed >= 0")
        normal = self.wall_normal[wall]
        speed = float(self.wall_velocity[wall] @ normal)
        self.wall_velocity[wall] = speed * normal
        self.wall_mode[wall] = 2
        self.wall_target_force[wall] = target_force
        self.wall_gain[wall] = 1.0 / mass
        self.wall_max_speed[wall] = max_speed

    def wall_force(self, wall: int) -> np.ndarray:
        """Force (N/m) the particles exert on ``wall`` at the current step, shape (2,)."""
        return self._wall_force[wall].copy()

    @property
    def support_reaction(self) -> np.ndarray:
        """Force (N/m) the supports exert on each node at the current step, shape (n_nodes, 2).

        Non-zero only in the directions fixed by :meth:`fix_nodes`; evaluated in every step of
        :meth:`run` (not by :meth:`evaluate`).
        """
        return np.where(self.fixed != 0, self._reaction_previous, 0.0)

    def wall_contact_coefficients(self, wall: int) -> tuple[float, float]:
        """Summed normal stiffness (N/m per m) and dashpot coefficient (N s/m per m) of the
        contacts ``wall`` held in the last step, as the contact kernel computes them
        (``kn = normal penalty / h * contact length``, ``c = 2 zeta sqrt(kn m)`` per node).

        A servo-controlled wall moving by ``dv`` changes the force it carries by ``c dv`` at
        once and by ``kn dv dt`` per step; these sums set the servo's stability bound
        (:func:`stable_servo_gain`).
        """
        length = self._wall_ft_new[:, wall, 1]
        touching = np.flatnonzero(length > 0.0)
        nodes = self._contact_nodes[touching]
        stiffness = (self.contact.normal_penalty_factor * self.material.youngs_modulus
                     / self.node_size[nodes] * length[touching])
        dashpot = 2.0 * self.contact.damping_ratio * np.sqrt(stiffness * self.mass[nodes])
        return float(stiffness.sum()), float(dashpot.sum())

    @property
    def wall_impulse(self) -> np.ndarray:
        """Impulse (N s/m) the particles have exerted on each wall since the start, shape
        (n_walls, 2); a new array.

        The time integral of :meth:`wall_force`, accumulated in every step of :meth:`run` on
        the trapezoid of the forces at the start and the end of the step (as the walls' work
        is): its change between two steps, over the time between them, is the exact mean
        force the wall carried in that interval, without sampling it every step.
        """
        return self._wall_impulse.copy()

    def wall_normal_force(self, wall: int) -> float:
        """Compressive normal force (N/m) carried by ``wall``."""
        return float(-self._wall_force[wall] @ self.wall_normal[wall])

    def fix_nodes(self, nodes, directions="xy", velocity=(0.0, 0.0)):
        """Prescribe the velocity (m/s) of ``nodes`` in the given directions ('x', 'y', 'xy')."""
        nodes = np.asarray(nodes, dtype=np.int64)
        for d, axis in enumerate("xy"):
            if axis in directions:
                self.fixed[nodes, d] = 1
                self.prescribed_velocity[nodes, d] = velocity[d]
                self.velocity[nodes, d] = velocity[d]

    # ------------------------------------------------------------------ running
    def run(self, n_steps: int, progress=None, progress_every: float = 10.0):
        """Advance ``n_steps`` time steps.

        Parameters
        ----------
        n_steps : int
        progress : callable(sim), optional
            Called about every ``progress_every`` seconds of wall-clock time.
        """
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        if not self._started:
            self._advance(1, skip_first_move=True)
            self._started = True
            ledger = self._ledger_raw()
            self._initial_energy = sum(ledger[name] for name in (
                "strain_energy", "cohesive_energy", "contact_energy", "kinetic_energy"))
        remaining = int(n_steps)
        last = time.perf_counter()
        while remaining > 0:
            chunk = remaining if progress is None else min(remaining, 2000)
            self._advance(chunk, skip_first_move=False)
            remaining -= chunk
            if progress is not None and time.perf_counter() - last > progress_every:
                progress(self)
                last = time.perf_counter()
        return self

    def run_until(self, condition, max_steps: int, check_every: int = 100) -> bool:
        """Run until ``condition(sim)`` is true, checking every ``check_every`` steps.

        Returns
        -------
        bool
            Whether the condition was met within ``max_steps``.
        """
        done = 0
        while done < max_steps:
            chunk = min(check_every, max_steps - done)
            self.run(chunk)
            done += chunk
            if condition(self):
                return True
        return False

    def evaluate(self) -> np.ndarray:
        """Evaluate forces, stresses, energies and CIE state at the current positions; no step.

        Nothing moves and no time passes: the driver evaluates once with a zero time step, so the
        velocities, the step count and the work and damping accumulators stay as they were, while
        :attr:`element_stress`, the stored energies, the contact forces and the CIE state are
        computed at the current :attr:`position` (and :attr:`velocity`, for the damping terms).
        The CIE history follows the positions, so a CIE can initiate or damage here. Use it to
        probe the response to positions set by hand (a prescribed rigid rotation, a
        finite-difference stiffness); :meth:`run` later starts from the same state.

        Returns
        -------
        ndarray, shape (n_nodes, 2)
            Out-of-balance nodal force ``f_ext + f_contact - f_int`` (N/m).
        """
        saved = self.velocity.copy(), self.velocity_previous.copy(), self.fixed
        dt = self.dt
        # A zero step updates no velocity and accumulates no work or dissipation; without
        # supports the driver computes no reaction (which would divide by dt).
        self.dt = 0.0
        self.fixed = np.zeros_like(saved[2])
        try:
            self._advance(1, skip_first_move=True)
        finally:
            self.dt = dt
            self.velocity[...], self.velocity_previous[...] = saved[0], saved[1]
            self.fixed = saved[2]
        return self.applied_force + self.contact_force - self._internal_force

    def _advance(self, n_steps, skip_first_move):
        # Small models run faster on one thread (a parallel region costs microseconds per step);
        # the results are bit-identical whatever the thread count.
        threads = numba.get_num_threads()
        work = self.mesh.n_elements + self.mesh.n_cie
        numba.set_num_threads(max(1, min(threads, work // self.items_per_thread)))
        try:
            self._advance_threads(n_steps, skip_first_move)
        finally:
            numba.set_num_threads(threads)

    def _element_hourglass_stiffness(self):
        """Per-element hourglass stiffness (Pa) for the element kernel, made again only
        when the solver's hourglass coefficient is not the one it was made for. The reference
        geometry and the element Lamé constants it is made of are fixed at construction, as
        the nodal masses and the time step made of them are."""
        coefficient = self.solver.hourglass_coefficient
        if self._hourglass_stiffness_for != coefficient:
            self._hourglass_stiffness = np.empty(self.mesh.n_elements)
            _hourglass_stiffness(self.shape_gradient, self.element_area,
                                 self.element_lame_lambda, self.element_shear_modulus,
                                 coefficient, self._hourglass_stiffness)
            self._hourglass_stiffness_for = coefficient
        return self._hourglass_stiffness

    def _check_node_arrays(self):
        """The node arrays a user may replace must stay what the driver reads them as: C-order
        float64 (n_node, 2) (its kernels read them through flat views, which do not copy)."""
        n = len(self.mass)
        for name in ("position", "velocity", "velocity_previous", "applied_force",
                     "prescribed_velocity"):
            value = getattr(self, name)
            if not (isinstance(value, np.ndarray) and value.dtype == np.float64
                    and value.shape == (n, 2) and value.flags.c_contiguous):
                raise ValueError(f"Simulation.{name} must be a C-contiguous float64 array of "
                                 f"shape ({n}, 2); assign into it (sim.{name}[:] = ...) "
                                 "rather than replacing it")

    def _advance_threads(self, n_steps, skip_first_move):
        start = time.perf_counter()
        st = self.cie_state
        law = self.cohesive
        tan_phi = float(np.tan(np.radians(law.friction_angle)))
        E = self.material.youngs_modulus
        self._check_node_arrays()
        fixed_nodes, has_applied = _solver._supports_and_loads(self.fixed, self.applied_force)
        # The first iteration is a new step, unless it is the evaluation of the current
        # configuration (the start of a run, or :meth:`evaluate`).
        first_is_new = not skip_first_move
        force_rebuild = False
        while n_steps > 0:
            status, done, needed = _solver._advance(
                n_steps, self.step + (1 if first_is_new else 0), self.dt, skip_first_move,
                force_rebuild, first_is_new, _scheduling_workers(),
                self.position, self.velocity, self.velocity_previous, self.mass, self.fixed,
                self.prescribed_velocity, fixed_nodes, self.applied_force, has_applied,
                self._reaction_previous, self._node_elem_ptr, self._node_elem_entry,
                self._node_elem_four, self._node_cie_ptr, self._node_cie_entry,
                self._own_corner,
                self._node_cie_pair, self._internal_force,
                self._contact_force,
                self.mesh.element_nodes, self.shape_gradient, self.element_area,
                self.hourglass_vector, self.element_lame_lambda, self.element_shear_modulus,
                self._element_hourglass_stiffness(), self.damping_beta,
                self.element_force, self.element_stress, self.element_strain_energy,
                self._element_damping_power, self._element_damping_energy,
                self.mesh.cie_nodes, self.cie_weight, self.kn0, self.ks0,
                law.tensile_strength, law.cohesion, tan_phi, law.fracture_energy_mode_1,
                law.fracture_energy_mode_2, _MIXED_LAW_CODE[law.mixed_mode_law],
                law.mixed_mode_exponent, self.contact.friction, self.damping_beta,
                law.release_fraction,
                st.point_initiated, st.point_damage, st.point_dm0, st.point_teff0,
                st.point_dmf, st.point_dm_max, st.point_slip, st.point_traction,
                st.point_separation, st.point_released, st.cie_failure_step,
                st.cie_failure_mode,
                st.cie_released, st.cie_fracture_energy, st.cie_friction_energy,
                st.cie_elastic_energy, st.cie_damping_power, self._cie_damping_energy,
                st.cie_pair_force, self._cie_block_start,
                self._part_block_start, self._part_run_ptr, self._node_runs,
                self._contact_nodes, self._contact_block_start, self._contact_tributary,
                self._contact_size, self._contact_body, self._contact_velocity_previous,
                self._contact_index, self._contact_position, self._contact_mass,
                self._node_glue, self._node_element,
                self._node_seg_ptr, self._node_seg_end_rows,
                self._edge_cie,
                self.mesh.cie_elements, self.seg_nodes, self.seg_element, self.seg_body,
                self.seg_size, self._seg_fan_ptr, self._seg_fan, self.active_segments,
                self.contact.normal_penalty_factor * E,
                self.contact.tangential_penalty_factor * E,
                self.contact.friction, self.contact.damping_ratio, self._verlet_margin,
                self._pair_node, self._pair_seg, self._pair_segment, self._pair_seg_size,
                self._pair_start, self._pair_count,
                self._pair_ft_old, self._pair_ft_new, self._pair_force, self._pair_xi,
                self._pair_gap, self._pair_state, self._pair_energy, self._pair_dissipation,
                self._pair_dashpot_force, self._build_position, self._contact_dissipation,
                self.wall_point, self.wall_normal, self.wall_velocity,
                self._wall_displacement_step, self.wall_mode, self.wall_target_force,
                self.wall_gain, self.wall_max_speed, self.wall_friction, self._wall_force,
                self._wall_force_previous, self._wall_ft_old, self._wall_ft_new,
                self._wall_node_force, self._wall_node_energy, self._wall_node_dissipation,
                self._wall_node_dashpot_force, self._wall_node_state, self._wall_work,
                self._wall_impulse, self.local_damping,
                self._node_local_damping_energy,
                self._work_accumulator)
            self.step += done if first_is_new else max(done - 1, 0)
            n_steps -= done
            force_rebuild = False
            if status == _solver.STATUS_GROW_PAIRS:
                # The interrupted step has moved its nodes already: redo it without moving,
                # rebuilding the pair list into the larger arrays.
                self._allocate_pairs(2 * int(needed))
                first_is_new = first_is_new or done > 0
                skip_first_move = True
                force_rebuild = True
                continue
            first_is_new = True
            if status == _solver.STATUS_SURFACES_CHANGED:
                # Faces of failed CIEs, and of CIEs with a released point, are contact
                # surfaces; 2 marks a release already seen.
                opened = self.cie_failed | st.point_released.any(axis=1)
                self.seg_active[self.mesh.cie_edges[opened].ravel()] = 1
                st.cie_released[st.cie_released == 1] = 2
                st.point_released[st.point_released == 1] = 2
                self._refresh_contact_surfaces()
                skip_first_move = False
                continue
            if status == _solver.STATUS_NOT_FINITE:
                raise SimulationError(f"non-finite positions or wall forces at step {self.step}: "
                                      "the run became unstable (time step, penalties or loading "
                                      "rate)")
            skip_first_move = False
        bad = _solver._first_non_finite(self.position)
        if bad >= 0:
            raise SimulationError(f"non-finite position of node {bad} at step {self.step}")
        self.wall_clock += time.perf_counter() - start

    # ------------------------------------------------------------------ readout
    @property
    def contact_force(self) -> np.ndarray:
        """Contact force (N/m) on each node at the last evaluated step, shape (n_nodes, 2):
        body-body and wall contacts; zero on nodes off the contact surfaces. A new array."""
        force = np.zeros((self.mesh.n_nodes, 2))
        force[self._contact_nodes] = self._contact_force
        return force

    @property
    def time(self) -> float:
        """Simulated time (s) of the current configuration ``x_n``."""
        return self.step * self.dt

    @property
    def cie_damage(self) -> np.ndarray:
        """Damage of each CIE (mean of its two integration points), shape (n_cie,)."""
        return self.cie_state.point_damage.mean(axis=1)

    @property
    def cie_failed(self) -> np.ndarray:
        """Whether each CIE has failed (both points at D = 1), shape (n_cie,) bool."""
        return self.cie_state.cie_failure_step >= 0

    @property
    def cie_failure_mode(self) -> np.ndarray:
        """0 intact / 1 tension-initiated / 2 shear-initiated, shape (n_cie,) int8."""
        return self.cie_state.cie_failure_mode

    @property
    def cie_dissipated_energy(self) -> np.ndarray:
        """Fracture energy dissipated by each CIE (J/m), shape (n_cie,)."""
        return self.cie_state.cie_fracture_energy.copy()

    def fragment_id(self) -> np.ndarray:
        """Fragment of each element: elements joined by intact CIEs (or shared nodes) share an id.

        Returns
        -------
        ndarray of int64, shape (n_elements,)
            Ids numbered 0.. in order of first element.
        """
        m = self.mesh.n_elements
        if self.mesh.n_cie:
            intact = ~self.cie_failed
            pairs = self.mesh.cie_elements[intact]
        else:
            pairs = np.zeros((0, 2), dtype=np.int64)
        # Elements that share a node (unbreakable meshes) are linked through the node's first
        # element.
        flat = self.mesh.element_nodes.ravel()
        first_user = np.full(self.mesh.n_nodes, -1, dtype=np.int64)
        _, first_index = np.unique(flat, return_index=True)
        first_user[flat[first_index]] = first_index // 4
        links = np.vstack([pairs, np.stack([first_user[flat], np.arange(len(flat)) // 4], axis=1)])
        graph = coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(m, m))
        _, labels = connected_components(graph, directed=False)
        _, first = np.unique(labels, return_index=True)
        rank = np.empty(len(first), dtype=np.int64)
        rank[np.argsort(np.argsort(first))] = np.arange(len(first))
        return rank[labels]

    def contacts(self) -> dict:
        """Active contacts at the current step (body-body pairs and wall contacts).

        Returns
        -------
        dict of ndarray, each shape (n_contacts,)
            ``node`` (slave node), ``body_a`` (slave body), ``body_b`` (master body, or
            ``-1 - wall`` for a wall), ``x``, ``y`` (contact point, m), ``nx``, ``ny`` (unit
            normal from the master towards the slave), ``normal_force``, ``tangential_force``
            (N/m; normal compressive positive).
        """
        count = max(int(self._pair_count[0]), 0)
        active = np.flatnonzero(self._pair_state[:count] == 1)
        nodes = self._contact_nodes[self._pair_node[active]]
        segs = self._pair_seg[active]
        a, b = self.seg_nodes[segs, 0], self.seg_nodes[segs, 1]
        tangent = self.position[b] - self.position[a]
        tangent /= np.linalg.norm(tangent, axis=1)[:, None]
        normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
        force = self._pair_force[active]
        out = {
            "node": nodes, "body_a": self.node_body[nodes], "body_b": self.seg_body[segs],
            "x": self.position[nodes, 0], "y": self.position[nodes, 1],
            "nx": normal[:, 0], "ny": normal[:, 1],
            "normal_force": np.einsum("ij,ij->i", force, normal),
            "tangential_force": np.einsum("ij,ij->i", force, tangent),
        }
        wall_i, wall_w = np.nonzero(self._wall_node_energy > 0)
        if len(wall_i):
            wn = self._contact_nodes[wall_i]
            wf = self._wall_node_force[wall_i, wall_w]
            normal = self.wall_normal[wall_w]
            tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
            extra = {
                "node": wn, "body_a": self.node_body[wn], "body_b": -1 - wall_w,
                "x": self.position[wn, 0], "y": self.position[wn, 1],
                "nx": normal[:, 0], "ny": normal[:, 1],
                "normal_force": np.einsum("ij,ij->i", wf, normal),
                "tangential_force": np.einsum("ij,ij->i", wf, tangent),
            }
            out = {key: np.concatenate([out[key], extra[key]]) for key in out}
        return out

    def _node_contact_dissipation(self) -> np.ndarray:
        """Friction and dashpot energy (J/m) dissipated by the contacts of each node so far,
        shape (n_nodes, 2): the contact-node rows, and what nodes taken off the list kept."""
        dissipation = self._off_list_contact_dissipation.copy()
        dissipation[self._contact_nodes] = self._contact_dissipation
        return dissipation

    def _ledger_raw(self) -> dict:
        count = max(int(self._pair_count[0]), 0)
        st = self.cie_state
        node_contact_dissipation = self._node_contact_dissipation()
        v_mid = 0.5 * (self.velocity + self.velocity_previous)
        kinetic = 0.5 * float(np.sum(self.mass[:, None] * v_mid * v_mid))
        contact = (float(np.sum(self._pair_energy[:count] * (self._pair_state[:count] == 1)))
                   + float(self._wall_node_energy.sum()))
        return {
            "external_work": float(self._wall_work.sum() + self._work_accumulator.sum()),
            "strain_energy": float(self.element_strain_energy.sum()),
            "cohesive_energy": float(st.cie_elastic_energy.sum()),
            "contact_energy": contact,
            "fracture_energy": float(st.cie_fracture_energy.sum()),
            "friction_energy": float(st.cie_friction_energy.sum()
                                     + node_contact_dissipation[:, 0].sum()),
            "damping_energy": float(self._element_damping_energy.sum()
                                    + self._cie_damping_energy.sum()
                                    + node_contact_dissipation[:, 1].sum()
                                    + self._node_local_damping_energy.sum()),
            "kinetic_energy": kinetic,
        }

    def energy(self) -> dict:
        """The energy ledger at the current step (J/m), DESIGN §3.

        Returns
        -------
        dict
            ``external_work, strain_energy, cohesive_energy, contact_energy, fracture_energy,
            friction_energy, damping_energy, kinetic_energy, initial_energy,
            energy_balance_error`` where the balance error is
            ``initial + external - (stored + dissipated + kinetic)``.
        """
        ledger = self._ledger_raw()
        ledger["initial_energy"] = self._initial_energy
        accounted = sum(ledger[name] for name in (
            "strain_energy", "cohesive_energy", "contact_energy", "fracture_energy",
            "friction_energy", "damping_energy", "kinetic_energy"))
        ledger["energy_balance_error"] = (self._initial_energy + ledger["external_work"]
                                          - accounted)
        return ledger
