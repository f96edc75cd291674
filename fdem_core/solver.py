"""The explicit time-step driver: one compiled loop over steps, no Python inside.

Central-difference integration with lumped masses. One step ``n`` of :func:`_advance`:

1. move the walls and the nodes: ``x_n = x_{n-1} + dt v_{n-1/2}`` (skipped on the very first
   evaluation of a run, which computes the forces at the initial configuration), and copy the
   contact nodes' ``x_n`` and ``v_{n-1/2}`` into their rows of the contact-node tables;
2. refresh the Verlet contact list when a contact node moved more than half the margin
   (checked by each block of nodes as it moves them, :func:`contact_block_ranges`);
3. internal forces at ``x_n``: bulk quads (each with its own Lamé constants, so bodies can have
   their own material) and CIEs, each into its own slot, then gathered per node in a fixed
   order (no scatter-add in parallel loops: bit-identical for any thread count); each block
   of elements is followed by its CIEs (:func:`cie_block_ranges`), whose nodes are then still
   in cache, and each part of a few blocks by the gather of the nodes it alone touches, whose
   corner forces are then still in cache (:func:`gather_parts`);
4. contact forces (node-to-segment and node-to-wall), scattered serially in pair order into
   contact-node rows;
5. external work of walls, applied loads and supports (trapezoidal rule);
6. ``v_{n+1/2} = v_{n-1/2} + dt (f_ext + f_contact - f_int) / m``; supports and servo walls.

The loops that take the time (the node moves of 1, the element parts of 3, the contact-node
blocks of 4, the velocity update of 6 without local damping) give each thread an equal share
and let a thread that is done take the items left at the end of another's share
(:mod:`fdem_core.scheduling`): on a shared machine one core is often slowed for a while, and
a loop lasts as long as its slowest thread. The other parallel loops are dealt out statically:
the boundary gather, the wall forces per node and the dashpot works (a few percent of a step),
and the velocity update with local damping (a loop of its own, per node, with a branch per dof).

After a call the arrays hold ``x_n``, ``v_{n+1/2}`` and ``v_{n-1/2}`` (``velocity_previous``), and
every stored energy is evaluated at ``x_n``; :func:`_ledger` turns them into the energy ledger.
The element stresses, the stored energies of the elements, the tractions and energies of
the intact CIEs, the damping powers of elements and intact CIEs and the previous velocity of
the nodes (but the supported ones, and the contact nodes in a step with a contact) are written
only in the last step of a call (``record`` of the kernels): the other steps do not need them
(the kernels integrate the damping energies themselves). A call the driver returns from early
(pair list full, surfaces changed) is continued by
:meth:`fdem_core.simulation.Simulation._advance`, whose last call records; after
``STATUS_NOT_FINITE`` they are those of an earlier step.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .bulk import _quad_forces
from .cohesive import _cie_forces
from .contact import (WALL_IDLE, _build_candidates, _dashpot_mid_step_works,
                      _fill_pair_segments, _segment_contacts, _wall_contacts)
from .scheduling import COUNTER_STRIDE, reset_shares, take_item

STATUS_DONE = 0
STATUS_GROW_PAIRS = 1
STATUS_SURFACES_CHANGED = 2
STATUS_NOT_FINITE = 3

#: Items (elements, CIEs, contact nodes) per block of the driver's parallel loops. The kernels
#: loop over a block themselves: a call per item, with tens of array arguments whose structures
#: are copied and reference-counted at every call, cost more than the item's arithmetic.
BLOCK = 256
#: Node blocks per work item of the node loops (the move, the velocity update), each drawn
#: with an atomic add (:mod:`fdem_core.scheduling`): one block is little work for a draw
#: (1024 nodes per item, about 1 us of moving them).
NODE_ITEM_BLOCKS = 4

# Ledger slots (J/m), see DESIGN §3 "Energy ledger".
LEDGER_NAMES = ("external_work", "strain_energy", "cohesive_energy", "contact_energy",
                "fracture_energy", "friction_energy", "damping_energy", "kinetic_energy",
                "initial_energy", "energy_balance_error")


@njit(cache=True)
def _transfer_history(old_node, old_seg, old_ft, n_old, new_node, new_seg, new_ft, n_new):
    """Carry the pair history (tangential force, contact length, initial-penetration offset;
    shape (n, 3)) from the old pair list to the new one (both sorted by key); pairs not in the
    old list start from 0."""
    j = 0
    for p in range(n_new):
        for col in range(new_ft.shape[1]):
            new_ft[p, col] = 0.0
        while j < n_old and (old_node[j] < new_node[p] or
                             (old_node[j] == new_node[p] and old_seg[j] < new_seg[p])):
            j += 1
        if j < n_old and old_node[j] == new_node[p] and old_seg[j] == new_seg[p]:
            for col in range(new_ft.shape[1]):
                new_ft[p, col] = old_ft[j, col]


@njit(cache=True)
def _supports_and_loads(fixed, applied_force):
    """The nodes with a support in either direction, in order, and whether any applied force
    is non-zero: the driver's inputs derived from ``fixed`` (n, 2) and ``applied_force``
    (n, 2) N/m at every call (one compiled pass: NumPy's temporaries and axis reductions took
    milliseconds per call on 4e5 nodes)."""
    n = fixed.shape[0]
    count = 0
    has_applied = False
    for i in range(n):
        if fixed[i, 0] != 0 or fixed[i, 1] != 0:
            count += 1
        if applied_force[i, 0] != 0.0 or applied_force[i, 1] != 0.0:
            has_applied = True
    nodes = np.empty(count, dtype=np.int64)
    j = 0
    for i in range(n):
        if fixed[i, 0] != 0 or fixed[i, 1] != 0:
            nodes[j] = i
            j += 1
    return nodes, has_applied


@njit(cache=True)
def _first_non_finite(position):
    """Index of the first node with a non-finite coordinate, or -1."""
    for i in range(position.shape[0]):
        if not (np.isfinite(position[i, 0]) and np.isfinite(position[i, 1])):
            return i
    return -1


def cie_block_ranges(cie_face_a_element, n_elements, block=BLOCK):
    """One contiguous range of CIEs per block of elements of the driver's loop.

    The driver computes the CIEs ``start[b]:start[b + 1]`` right after the elements of block
    ``b`` (``b * block`` to ``(b + 1) * block - 1``), so that the node positions and velocities
    the elements have just read serve the CIEs from cache. With the CIEs numbered by the
    element of face A (as :func:`fdem_core.mesh.insert_cohesive_elements` numbers them), a
    block's range holds the CIEs whose face A is in the block; otherwise (a mesh numbered by
    hand, an assembly saved before that order) the ranges split the CIEs evenly. The results
    are the same either way: each CIE writes only its own slots.

    Parameters
    ----------
    cie_face_a_element : (n_cie,) int array
        Element of face A of each CIE (``Mesh.cie_elements[:, 0]``).
    n_elements : int
        Number of bulk elements.
    block : int
        Elements per block (the driver's :data:`BLOCK`).

    Returns
    -------
    (n_blocks + 1,) int64
        ``start``, with ``start[0] = 0`` and ``start[-1] = n_cie``.
    """
    face_a = np.asarray(cie_face_a_element, dtype=np.int64)
    n_blocks = -(-int(n_elements) // block)
    if n_blocks == 0:
        if len(face_a):
            raise ValueError("CIEs without elements")
        return np.zeros(1, dtype=np.int64)
    if np.all(face_a[1:] >= face_a[:-1]):
        start = np.searchsorted(face_a, np.arange(n_blocks + 1, dtype=np.int64) * block)
    else:
        start = np.rint(np.linspace(0, len(face_a), n_blocks + 1))
    start = start.astype(np.int64)
    start[-1] = len(face_a)
    return start


def contact_block_ranges(contact_nodes, n_nodes, block=BLOCK):
    """The contact nodes of each block of ``block`` nodes, as contact-node index ranges.

    The driver's node loops run by blocks of nodes (the moves, the velocity update); with these
    ranges each block also does the work of its own contact nodes (the Verlet check, keeping
    their previous velocities), on node rows it has just read, instead of a separate pass that
    reads the contact nodes' rows again, scattered over the node arrays.

    Parameters
    ----------
    contact_nodes : (n_contact,) int64
        The contact nodes, strictly increasing.
    n_nodes : int
        Number of nodes.
    block : int
        Nodes per block (the driver's :data:`BLOCK`).

    Returns
    -------
    (n_node_blocks + 1,) int64
        ``start``: the contact nodes of node block ``b`` are
        ``contact_nodes[start[b]:start[b + 1]]``.
    """
    contact_nodes = np.asarray(contact_nodes, dtype=np.int64)
    if np.any(np.diff(contact_nodes) <= 0):
        raise ValueError("contact_nodes must be strictly increasing")
    if len(contact_nodes) and not 0 <= contact_nodes[0] <= contact_nodes[-1] < n_nodes:
        raise ValueError(f"contact_nodes must lie in 0..{n_nodes - 1}")
    n_blocks = -(-int(n_nodes) // block)
    bounds = np.minimum(np.arange(n_blocks + 1, dtype=np.int64) * block, n_nodes)
    return np.searchsorted(contact_nodes, bounds).astype(np.int64)


#: Most element blocks in a part of the driver's element loop (see :func:`gather_parts`): the
#: corner forces of a part's elements and CIEs (64 B per element and per CIE) stay in the
#: core's cache until the part gathers them into its nodes.
PART_BLOCKS = 4


def gather_parts(node_elem_ptr, node_elem_entry, node_cie_ptr, node_cie_entry, cie_block_start,
                 n_elements, threads=1, part_blocks=PART_BLOCKS, block=BLOCK):
    """Split the driver's element loop into parts that gather their own nodes.

    Each iteration of the driver's parallel element loop is a *part*: a few consecutive blocks
    of elements, each followed by its CIEs, then the gather of the part's *interior* nodes, the
    nodes whose elements and CIEs all lie in the part. Their corner forces were written by the
    part a moment before and are read from the core's cache; gathered in a separate pass over
    all nodes, they come from main memory in a large model (the element forces alone are 6 MB
    at 1e5 quads). The other nodes, *boundary* nodes, are gathered once every part is done.
    Each node is gathered once, in the order of its incidence, so the internal forces are those
    of a single pass over the nodes, bit for bit, whatever the parts or the thread count.

    Parameters
    ----------
    node_elem_ptr, node_elem_entry, node_cie_ptr, node_cie_entry : int64 arrays
        CSR maps node -> ``4 * item + corner`` of the elements and the CIEs.
    cie_block_start : (n_blocks + 1,) int64
        The CIE range of each element block (:func:`cie_block_ranges`).
    n_elements : int
        Number of bulk elements.
    threads : int
        The part count is made a multiple of this (the most threads the driver may use), so
        that the threads' shares of the loop (:mod:`fdem_core.scheduling`, one share per
        thread) hold the same number of parts, which differ by one block at most, when the
        driver runs on this many threads (on fewer, the shares differ by a part at most, and a
        thread done early takes parts of the others').
    part_blocks : int
        Most blocks per part.
    block : int
        Elements per block (the driver's :data:`BLOCK`).

    Returns
    -------
    part_block_start : (n_parts + 1,) int64
        Part ``p`` holds the element blocks ``part_block_start[p]`` to
        ``part_block_start[p + 1] - 1``.
    part_run_ptr : (n_parts + 2,) int64
        The node runs of part ``p`` are ``node_runs[part_run_ptr[p]:part_run_ptr[p + 1]]``; the
        last range (``p = n_parts``) holds the boundary nodes.
    node_runs : (n_runs, 2) int64
        ``(first, stop)``: the nodes ``first <= i < stop``, in increasing order. Every node is
        in exactly one run.
    """
    n_nodes = len(node_elem_ptr) - 1
    n_blocks = -(-int(n_elements) // block)
    if n_blocks == 0:
        n_parts = 0
    else:
        threads = max(1, int(threads))
        n_parts = -(-n_blocks // max(1, int(part_blocks)))
        n_parts = min(n_blocks, -(-n_parts // threads) * threads)
    part_block_start = np.rint(np.linspace(0, n_blocks, n_parts + 1)).astype(np.int64)
    block_part = np.repeat(np.arange(n_parts, dtype=np.int64), np.diff(part_block_start))
    cie_block = np.repeat(np.arange(n_blocks, dtype=np.int64), np.diff(cie_block_start))
    # The part of every incidence entry, then the lowest and highest part of each node.
    lowest = np.full(n_nodes, n_parts, dtype=np.int64)
    highest = np.full(n_nodes, -1, dtype=np.int64)
    for ptr, entry_part in ((node_elem_ptr, block_part[(node_elem_entry // 4) // block]),
                            (node_cie_ptr, block_part[cie_block[node_cie_entry // 4]])):
        count = np.diff(ptr)
        used = count > 0
        if used.any():
            # (the rows are contiguous, so reducing from each used row's start to the next one's
            # reduces that row alone)
            starts = ptr[:-1][used]
            lowest[used] = np.minimum(lowest[used], np.minimum.reduceat(entry_part, starts))
            highest[used] = np.maximum(highest[used], np.maximum.reduceat(entry_part, starts))
    # A node without any entry (its internal force is zero) is gathered with the boundary.
    label = np.where(lowest == highest, lowest, n_parts)
    nodes = np.argsort(label, kind="stable")  # by part, then node index
    if n_nodes:
        node_label = label[nodes]
        new_run = np.ones(n_nodes, dtype=bool)
        new_run[1:] = (np.diff(nodes) != 1) | (np.diff(node_label) != 0)
        first = nodes[new_run]
        run_label = node_label[new_run]
        stop = np.append(nodes[np.flatnonzero(new_run)[1:] - 1], nodes[-1]) + 1
        node_runs = np.stack([first, stop], axis=1).astype(np.int64)
    else:
        node_runs = np.zeros((0, 2), dtype=np.int64)
        run_label = np.zeros(0, dtype=np.int64)
    part_run_ptr = np.zeros(n_parts + 2, dtype=np.int64)
    np.cumsum(np.bincount(run_label, minlength=n_parts + 1), out=part_run_ptr[1:])
    return part_block_start, part_run_ptr, node_runs


@njit(cache=True, inline="always")
def _gathered_forces(first, last, node_elem_ptr, node_elem_entry, node_elem_four, node_cie_ptr,
                     node_cie_entry, own_corner, node_cie_pair, element_corners, cie_pair_forces,
                     internal_force):
    """Internal force (N/m) on nodes ``first <= i < last``: their elements' and CIEs' corner
    forces, gathered in a fixed order (no scatter-add, so the sum is the same whatever the
    thread count). An element entry is ``4 * element + corner``; a CIE entry is a *signed pair
    slot* ``4 * cie + 2 * pair + sign`` (:func:`fdem_core.simulation._cie_pair_slots`): the
    node's force is ``cie_pair_force[cie, pair]``, subtracted where ``sign`` is 1 (face A).
    ``f - F`` is ``f + (-F)`` in IEEE arithmetic: the sum of the corner forces, bit for bit.

    ``element_corners``, ``cie_pair_forces``, ``internal_force``, ``node_cie_pair`` and
    ``node_elem_four`` are the flat (C-order) views of ``element_force`` (n_element, 4, 2),
    ``cie_pair_force`` (n_cie, 2, 2), the internal force (n_node, 2) and the (n_node, 2) and
    (n_node, 4) tables below, made once by the caller (a reshape is a call into Numba's
    runtime: made per block, the views cost 1.5 % of a step).

    ``own_corner``: node ``i`` is corner ``i % 4`` of element ``i // 4`` and of no other, and
    the corner of at most two CIEs (a breakable mesh from
    :func:`fdem_core.mesh.insert_cohesive_elements`). Its element entry is then ``i``, and its
    CIE slots are ``node_cie_pair[i]`` (int32, in the incidence's order, -1 where unused): both
    are read and an unused one left out by a select, not a branch, so the gather neither reads
    the incidence's pointers nor stalls on a count that changes from node to node (a quarter of
    the nodes of a disc mesh have one CIE, the others two). The same sum as the general
    gather, bit for bit, at half its cost.

    Otherwise (nodes shared by elements) a node's first four element entries are read from
    ``node_elem_four`` (n_node, 4), in the incidence's order with 0 in the unused slots, and
    left out by selects as above; only a node of more than four elements reads the others from
    the incidence. The same sum as a loop over the incidence (1.25-1.35x as fast, on a disc
    mesh whose nodes have two to seven elements).

    Inlined into the caller's parallel loop (breakable gather 1.16x, 1 thread, 43200 nodes; see
    :func:`_undamped_velocity_update`).
    """
    # Flat views, with the block's nodes indexed from 0: with literal row lengths and indices
    # the compiler knows are not negative, an address is a shift and an add (1.3x as fast as
    # two-dimensional indexing of these arrays).
    block_force = internal_force[2 * first:2 * last]
    if own_corner:
        own = element_corners[2 * first:2 * last]
        pair = node_cie_pair[2 * first:2 * last]
        for j in range(last - first):
            slot_0 = np.int64(pair[2 * j])
            slot_1 = np.int64(pair[2 * j + 1])
            # (an unused slot, -1, reads the first pair force, then left out)
            entry_0 = 2 * (max(slot_0, 0) >> 1)
            entry_1 = 2 * (max(slot_1, 0) >> 1)
            x0 = cie_pair_forces[entry_0]
            y0 = cie_pair_forces[entry_0 + 1]
            x1 = cie_pair_forces[entry_1]
            y1 = cie_pair_forces[entry_1 + 1]
            # (0.0 + f, as the general gather starts: the same sign of a zero)
            fx = 0.0 + own[2 * j]
            fy = 0.0 + own[2 * j + 1]
            face_a_0 = (slot_0 & 1) == 1
            face_a_1 = (slot_1 & 1) == 1
            sum_x = fx - x0 if face_a_0 else fx + x0
            sum_y = fy - y0 if face_a_0 else fy + y0
            fx = sum_x if slot_0 >= 0 else fx
            fy = sum_y if slot_0 >= 0 else fy
            sum_x = fx - x1 if face_a_1 else fx + x1
            sum_y = fy - y1 if face_a_1 else fy + y1
            fx = sum_x if slot_1 >= 0 else fx
            fy = sum_y if slot_1 >= 0 else fy
            block_force[2 * j] = fx
            block_force[2 * j + 1] = fy
        return
    block_cie_ptr = node_cie_ptr[first:last + 1]
    block_elem_ptr = node_elem_ptr[first:last + 1]
    four = node_elem_four[4 * first:4 * last]
    for j in range(last - first):
        n = block_elem_ptr[j + 1] - block_elem_ptr[j]
        entry_0 = 2 * four[4 * j]
        entry_1 = 2 * four[4 * j + 1]
        entry_2 = 2 * four[4 * j + 2]
        entry_3 = 2 * four[4 * j + 3]
        x0 = element_corners[entry_0]
        y0 = element_corners[entry_0 + 1]
        x1 = element_corners[entry_1]
        y1 = element_corners[entry_1 + 1]
        x2 = element_corners[entry_2]
        y2 = element_corners[entry_2 + 1]
        x3 = element_corners[entry_3]
        y3 = element_corners[entry_3 + 1]
        fx = 0.0 + x0 if n >= 1 else 0.0
        fy = 0.0 + y0 if n >= 1 else 0.0
        fx = fx + x1 if n >= 2 else fx
        fy = fy + y1 if n >= 2 else fy
        fx = fx + x2 if n >= 3 else fx
        fy = fy + y2 if n >= 3 else fy
        fx = fx + x3 if n >= 4 else fx
        fy = fy + y3 if n >= 4 else fy
        for q in range(block_elem_ptr[j] + 4, block_elem_ptr[j + 1]):
            entry = 2 * node_elem_entry[q]
            fx += element_corners[entry]
            fy += element_corners[entry + 1]
        for q in range(block_cie_ptr[j], block_cie_ptr[j + 1]):
            slot = node_cie_entry[q]
            entry = 2 * (slot >> 1)
            if slot & 1:
                fx -= cie_pair_forces[entry]
                fy -= cie_pair_forces[entry + 1]
            else:
                fx += cie_pair_forces[entry]
                fy += cie_pair_forces[entry + 1]
        block_force[2 * j] = fx
        block_force[2 * j + 1] = fy


@njit(cache=True, inline="always")
def _undamped_velocity_update(first, last, dt, velocity, velocity_previous, mass, applied_force,
                              has_applied_force, internal_force, record):
    """``v += dt (f_ext + 0.0 - f_int) / m`` for nodes ``first <= i < last``, without local
    damping, every dof as if free and without contact (the driver then redoes the contact
    nodes, :func:`_contact_velocity_update`, and sets the supported dofs); with ``record``,
    ``v_{n-1/2}`` is kept first. (The ``0.0`` is the contact force of a node without contact:
    written out, it keeps the sign of a zero sum as in the contact nodes' formula.)

    ``velocity``, ``velocity_previous``, ``applied_force`` and ``internal_force`` are flat
    (C-order) views of the (n_node, 2) arrays, made once by the caller (see
    :func:`_gathered_forces`); ``mass`` is (n_node,). On the block's views, indexed from 0 and
    without a branch per dof, the compiler turns the loop into vector code, divisions included
    (each lane is an IEEE division: the same bits as one at a time), 4x as fast as the loop
    with the supports' and the damping's tests in it. Only where it is inlined into the
    caller's parallel loop, though: called as a function of its own, the same loop ran 3x
    slower (1 thread, 43200 nodes: 2.9 against 0.9-1.0 ns per node).
    """
    v = velocity[2 * first:2 * last]
    m = mass[first:last]
    internal = internal_force[2 * first:2 * last]
    if record:
        previous = velocity_previous[2 * first:2 * last]
        for j in range(2 * (last - first)):
            previous[j] = v[j]
    if has_applied_force:
        applied = applied_force[2 * first:2 * last]
        for j in range(last - first):
            m_j = m[j]
            v[2 * j] = v[2 * j] + dt * ((applied[2 * j] + 0.0) - internal[2 * j]) / m_j
            v[2 * j + 1] = v[2 * j + 1] + dt * ((applied[2 * j + 1] + 0.0)
                                                - internal[2 * j + 1]) / m_j
    else:
        for j in range(last - first):
            m_j = m[j]
            v[2 * j] = v[2 * j] + dt * (0.0 - internal[2 * j]) / m_j
            v[2 * j + 1] = v[2 * j + 1] + dt * (0.0 - internal[2 * j + 1]) / m_j


@njit(cache=True, inline="always")
def _contact_velocity_update(first, last, dt, contact_nodes, contact_velocity_previous,
                             contact_force, velocity, contact_mass, applied_force,
                             has_applied_force, internal_force):
    """The velocity update of contact nodes ``first <= j < last`` (rows of the contact-node
    tables), after :func:`_undamped_velocity_update` has updated them as if without contact:
    ``v = v_{n-1/2} + dt (f_ext + f_contact - f_int) / m`` from their ``v_{n-1/2}`` (copied by
    the driver's move) and masses in contact-node rows, the formula every node had when the
    contact forces were a (n_node, 2) array. Kept in contact-node rows, the contact forces are
    1 / 6 of that array and written in sequence; in it, the contact step touched a cache line
    for each contact node, scattered over the whole mesh."""
    for j in range(first, last):
        node = contact_nodes[j]
        m = contact_mass[j]
        for d in range(2):
            if has_applied_force:
                force = applied_force[node, d] + contact_force[j, d] - internal_force[node, d]
            else:
                force = contact_force[j, d] - internal_force[node, d]
            velocity[node, d] = contact_velocity_previous[j, d] + dt * force / m


@njit(cache=True, inline="always")
def _node_contact_force(contact_index, contact_force, node, d):
    """Contact force (N/m) on ``node`` in direction ``d``, read from its contact-node row;
    zero for a node off the contact list (``contact_index`` -1)."""
    row = contact_index[node]
    return contact_force[row, d] if row >= 0 else 0.0


@njit(cache=True, inline="always")
def _clear_contact_forces(first, last, contact_force):
    """Zero the contact force (N/m) of contact nodes ``first <= i < last`` (rows of the
    (n_contact, 2) table): the only nodes a contact acts on (slaves, ends of active segments,
    wall contacts)."""
    for i in range(first, last):
        contact_force[i, 0] = 0.0
        contact_force[i, 1] = 0.0


@njit(cache=True, inline="always")
def _contact_node_bookkeeping(first, last, pair_start, pair_dissipation, pair_ft_old,
                              pair_ft_new, wall_node_state, wall_node_dissipation,
                              contact_dissipation):
    """After the contact kernels, for contact nodes ``first <= i < last``: add this step's
    dissipation of their pairs and walls to their rows of ``contact_dissipation`` (n_contact,
    2) (J/m; kept in node rows, each node's was a cache line scattered over the mesh), and
    make their pairs' new history the one the next step reads (each pair is one node's, so
    this runs in parallel over node blocks once the kernels are done with it)."""
    n_walls = wall_node_dissipation.shape[1]
    for i in range(first, last):
        for p in range(pair_start[i], pair_start[i + 1]):
            contact_dissipation[i, 0] += pair_dissipation[p, 0]
            contact_dissipation[i, 1] += pair_dissipation[p, 1]
            for col in range(pair_ft_old.shape[1]):
                pair_ft_old[p, col] = pair_ft_new[p, col]
        if wall_node_state[i] == WALL_IDLE:
            continue  # its wall results are all zero (most nodes)
        for w in range(n_walls):
            contact_dissipation[i, 0] += wall_node_dissipation[i, w, 0]
            contact_dissipation[i, 1] += wall_node_dissipation[i, w, 1]


@njit(cache=True)
def _scatter_pair_forces(count, pair_node, pair_segment, pair_xi, pair_state, pair_force,
                         contact_force):
    """Add the force (N/m) of every active pair ``p < count`` to its slave node, and its
    reaction to the segment's end nodes, ``(1 - xi)`` and ``xi`` of it: serially, in pair
    order (a node may be the slave of some pairs and the master of others). ``contact_force``
    is (n_contact, 2), in contact-node rows: the slave's is ``pair_node``, the segment ends'
    are columns 4 and 5 of ``pair_segment`` (the ends of an active segment are contact nodes)."""
    for p in range(count):
        if pair_state[p] == 1:
            row = pair_node[p]
            a = pair_segment[p, 4]
            b = pair_segment[p, 5]
            xi = pair_xi[p]
            for d in range(2):
                f = pair_force[p, d]
                contact_force[row, d] += f
                contact_force[a, d] -= (1.0 - xi) * f
                contact_force[b, d] -= xi * f


@njit(cache=True, inline="always")
def _add_wall_forces(first, last, wall_node_state, wall_ft_old, wall_ft_new, wall_node_force,
                     contact_force):
    """Add the wall forces (N/m) of contact nodes ``first <= i < last`` to their contact force,
    in wall order, and make their new wall history the one the next step reads. Contact nodes
    are distinct, so this runs in parallel over node blocks."""
    n_walls = wall_node_force.shape[1]
    for i in range(first, last):
        if wall_node_state[i] == WALL_IDLE:
            continue  # history and forces zero, old and new
        for w in range(n_walls):
            wall_ft_old[i, w, 0] = wall_ft_new[i, w, 0]
            wall_ft_old[i, w, 1] = wall_ft_new[i, w, 1]
            for d in range(2):
                contact_force[i, d] += wall_node_force[i, w, d]


@njit(cache=True)
def _wall_totals(wall_node_state, wall_node_force, wall_force):
    """Subtract every contact node's wall forces from ``wall_force`` (N/m; the force on the
    wall), serially, in node order."""
    for i in range(wall_node_state.shape[0]):
        if wall_node_state[i] == WALL_IDLE:
            continue
        for w in range(wall_force.shape[0]):
            for d in range(2):
                wall_force[w, d] -= wall_node_force[i, w, d]


@njit(parallel=True, cache=True)
def _wall_forces_on_nodes(contact_nodes, wall_node_state, wall_ft_old, wall_ft_new,
                          wall_node_force, contact_force, wall_force):
    """The wall step after the contact kernels: every contact node's wall forces added to its
    contact force (:func:`_add_wall_forces`, in parallel over blocks of contact nodes), then
    subtracted from ``wall_force`` (:func:`_wall_totals`, serial)."""
    n_contact = contact_nodes.shape[0]
    for b in prange((n_contact + BLOCK - 1) // BLOCK):
        _add_wall_forces(b * BLOCK, min(b * BLOCK + BLOCK, n_contact), wall_node_state,
                         wall_ft_old, wall_ft_new, wall_node_force, contact_force)
    _wall_totals(wall_node_state, wall_node_force, wall_force)


@njit(parallel=True, cache=True)
def _dashpot_works(dt, position, velocity, contact_velocity_previous, contact_nodes, pair_start,
                   pair_segment, pair_xi, pair_state, pair_dashpot_force, pair_dissipation,
                   wall_normal, wall_velocity, wall_displacement_step, wall_node_dashpot_force,
                   wall_node_dissipation, wall_node_state, contact_dissipation):
    """The dashpot works of every contact over the second half-step
    (:func:`fdem_core.contact._dashpot_mid_step_works`), in parallel over blocks of contact
    nodes, once the new velocities are known."""
    n_contact = contact_nodes.shape[0]
    for b in prange((n_contact + BLOCK - 1) // BLOCK):
        first = b * BLOCK
        last = min(first + BLOCK, n_contact)
        _dashpot_mid_step_works(first, last, dt, position, velocity,
                                contact_velocity_previous, contact_nodes,
                                pair_start, pair_segment, pair_xi, pair_state,
                                pair_dashpot_force, pair_dissipation, wall_normal,
                                wall_velocity, wall_displacement_step, wall_node_dashpot_force,
                                wall_node_dissipation, wall_node_state,
                                contact_dissipation)


@njit(parallel=True, cache=True)
def _advance(n_steps, step_start, dt, skip_first_move, force_rebuild, first_is_new,
             n_workers, position, velocity, velocity_previous, mass, fixed, prescribed_velocity,
             fixed_nodes, applied_force, has_applied_force, reaction_previous,
             node_elem_ptr, node_elem_entry, node_elem_four, node_cie_ptr, node_cie_entry,
             own_corner, node_cie_pair, internal_force, contact_force,
             element_nodes, shape_gradient, element_area, hourglass_vector,
             element_lame_lambda, element_shear_modulus, hourglass_stiffness,
             bulk_damping_beta,
             element_force, element_stress, element_strain_energy, element_damping_power,
             element_damping_energy,
             cie_nodes, cie_weight, kn0, ks0, tensile_strength, cohesion, tan_friction_angle,
             fracture_energy_1, fracture_energy_2, mixed_law, mixed_exponent, cie_friction,
             cie_damping_beta, release_fraction,
             point_initiated, point_damage, point_dm0, point_teff0, point_dmf, point_dm_max,
             point_slip, point_traction, point_separation, point_released,
             cie_failure_step, cie_failure_mode, cie_released,
             cie_fracture_energy, cie_friction_energy, cie_elastic_energy, cie_damping_power,
             cie_damping_energy, cie_pair_force, cie_block_start,
             part_block_start, part_run_ptr, node_runs,
             contact_nodes, contact_block_start, contact_tributary, contact_size,
             contact_body, contact_velocity_previous, contact_index, contact_position,
             contact_mass, node_origin,
             node_element, node_seg_ptr, node_seg_ends,
             edge_cie, cie_elements,
             seg_nodes, seg_element, seg_body, seg_size, seg_fan_ptr, seg_fan,
             active_segments,
             normal_penalty, tangential_penalty, friction, contact_damping, verlet_margin,
             pair_node, pair_seg, pair_segment, pair_seg_size, pair_start, pair_count,
             pair_ft_old, pair_ft_new,
             pair_force, pair_xi, pair_gap, pair_state, pair_energy, pair_dissipation,
             pair_dashpot_force, build_position, contact_dissipation,
             wall_point, wall_normal, wall_velocity, wall_displacement_step, wall_mode,
             wall_target_force, wall_gain, wall_max_speed, wall_friction,
             wall_force, wall_force_previous, wall_ft_old, wall_ft_new, wall_node_force,
             wall_node_energy, wall_node_dissipation, wall_node_dashpot_force,
             wall_node_state, wall_work, wall_impulse,
             local_damping, node_local_damping_energy, work_accumulator):
    """Advance the model by up to ``n_steps`` steps; see the module docstring.

    ``n_workers`` is the number of shares of the loops scheduled by :mod:`fdem_core.scheduling`
    (``numba.get_num_threads()`` of the caller; it changes only the speed).

    Returns
    -------
    status : int
        ``STATUS_DONE``, ``STATUS_GROW_PAIRS`` (the pair arrays are too small: grow them and call
        again with ``skip_first_move=True`` and ``force_rebuild=True``),
        ``STATUS_SURFACES_CHANGED`` (a CIE failed or was released: refresh the contact surfaces
        and call again) or ``STATUS_NOT_FINITE``.
        ``first_is_new`` says whether the first iteration is a new step, whose external work
        counts: true except for the evaluation of the current configuration (start of a run,
        ``Simulation.evaluate``); a step redone after growing the pair arrays is new although
        its move was already done (``skip_first_move``).
    steps_done : int
        Completed steps (forces and velocity update done).
    needed : int
        The pair count needed when growing.
    """
    n_nodes = position.shape[0]
    n_elements = element_nodes.shape[0]
    n_contact = contact_nodes.shape[0]
    n_walls = wall_point.shape[0]
    n_parts = part_block_start.shape[0] - 1
    # The node-block kernels' flat views, made once per call (see _gathered_forces).
    flat_velocity = velocity.reshape(-1)
    flat_velocity_previous = velocity_previous.reshape(-1)
    flat_applied_force = applied_force.reshape(-1)
    flat_internal_force = internal_force.reshape(-1)
    element_corners = element_force.reshape(-1)
    cie_pair_forces = cie_pair_force.reshape(-1)
    flat_node_cie_pair = node_cie_pair.reshape(-1)
    flat_node_elem_four = node_elem_four.reshape(-1)
    n_node_blocks = (n_nodes + BLOCK - 1) // BLOCK
    n_node_items = (n_node_blocks + NODE_ITEM_BLOCKS - 1) // NODE_ITEM_BLOCKS
    n_workers = max(1, n_workers)  # (none would skip every scheduled loop)
    # The share counters of the loops scheduled by fdem_core.scheduling: element parts (0),
    # contact-node blocks (1), node items of the move (2) and of the velocity update (3).
    schedule = np.zeros(4 * n_workers * COUNTER_STRIDE, dtype=np.int64)
    # Whether the previous step may have left contact forces to clear (unknown at the start).
    had_contact = True
    for k in range(n_steps):
        step = step_start + k
        # 1. Move walls and nodes, and 2. is the Verlet list still valid? One pass by node
        # blocks: each block moves its nodes, then checks its contact nodes, whose positions it
        # has just written (contact_block_ranges).
        move = not (k == 0 and skip_first_move)
        if move:
            for w in range(n_walls):
                for d in range(2):
                    wall_displacement_step[w, d] = dt * wall_velocity[w, d]
                    wall_point[w, d] += wall_displacement_step[w, d]
        rebuild = force_rebuild and k == 0
        check = not rebuild and n_contact > 0
        # Each block also copies its contact nodes' x_n and v_{n-1/2} into their rows of
        # contact_position and contact_velocity_previous, which is all the node-to-segment
        # kernel reads of them (and the dashpot works and the velocity update, of v_{n-1/2}):
        # the contact nodes lie all over the node arrays, and at 1e5 quads each of the kernel's
        # reads of them missed the cache.
        if move or n_contact > 0:
            # An integer count (a reduction Numba parallelises, exact whatever the threads).
            moved = 0
            limit2 = 0.25 * verlet_margin * verlet_margin
            reset_shares(schedule, 2, n_workers)
            for worker in prange(n_workers):
                worker_moved = 0
                visit = 0
                while True:
                    item, visit = take_item(schedule, 2, worker, visit, n_workers, n_node_items)
                    if item < 0:
                        break
                    for b in range(item * NODE_ITEM_BLOCKS,
                                   min(item * NODE_ITEM_BLOCKS + NODE_ITEM_BLOCKS,
                                       n_node_blocks)):
                        if move:
                            for i in range(b * BLOCK, min(b * BLOCK + BLOCK, n_nodes)):
                                position[i, 0] += dt * velocity[i, 0]
                                position[i, 1] += dt * velocity[i, 1]
                        for j in range(contact_block_start[b], contact_block_start[b + 1]):
                            node = contact_nodes[j]
                            x = position[node, 0]
                            y = position[node, 1]
                            contact_position[j, 0] = x
                            contact_position[j, 1] = y
                            contact_velocity_previous[j, 0] = velocity[node, 0]
                            contact_velocity_previous[j, 1] = velocity[node, 1]
                            if check:
                                dx = x - build_position[j, 0]
                                dy = y - build_position[j, 1]
                                if dx * dx + dy * dy > limit2:
                                    worker_moved += 1
                moved += worker_moved
            rebuild = rebuild or moved > 0
        if rebuild and n_contact > 0:
            # A blown-up state would send the cell binning out of bounds: stop here instead.
            for i in range(n_contact):
                node = contact_nodes[i]
                if not (np.isfinite(position[node, 0]) and np.isfinite(position[node, 1])):
                    return STATUS_NOT_FINITE, k, 0
            capacity = pair_node.shape[0]
            new_node = np.empty(capacity, dtype=np.int64)
            new_seg = np.empty(capacity, dtype=np.int64)
            count = _build_candidates(position, contact_nodes, seg_nodes, seg_element,
                                      active_segments, element_nodes, node_origin,
                                      node_element, edge_cie, cie_elements, cie_released,
                                      verlet_margin, new_node, new_seg)
            if count > capacity:
                return STATUS_GROW_PAIRS, k, count
            n_old = max(pair_count[0], 0)
            _transfer_history(pair_node, pair_seg, pair_ft_old, n_old,
                              new_node, new_seg, pair_ft_new, count)
            for p in range(count):
                pair_node[p] = new_node[p]
                pair_seg[p] = new_seg[p]
                for col in range(pair_ft_old.shape[1]):
                    pair_ft_old[p, col] = pair_ft_new[p, col]
            pair_count[0] = count
            _fill_pair_segments(count, pair_node, pair_seg, contact_body, contact_index,
                                seg_nodes, seg_element, seg_body, seg_size, pair_segment,
                                pair_seg_size)
            for i in range(n_contact + 1):
                pair_start[i] = 0
            for p in range(count):
                pair_start[pair_node[p] + 1] += 1
            for i in range(n_contact):
                pair_start[i + 1] += pair_start[i]
            for i in range(n_contact):
                build_position[i, 0] = position[contact_nodes[i], 0]
                build_position[i, 1] = position[contact_nodes[i], 1]
        # 3. Internal forces: per part (gather_parts), its element blocks, each followed by
        # its CIEs, then the gather of the part's interior nodes while their corner forces
        # are in cache; then the boundary nodes. Each thread does its share of the parts, then
        # helps with the others' (fdem_core.scheduling).
        n_changed = 0
        record = k == n_steps - 1
        reset_shares(schedule, 0, n_workers)
        for worker in prange(n_workers):
            # (counts the CIEs that failed or were released in this step: they change the
            # contact surfaces)
            changed = 0
            visit = 0
            while True:
                part, visit = take_item(schedule, 0, worker, visit, n_workers, n_parts)
                if part < 0:
                    break
                for b in range(part_block_start[part], part_block_start[part + 1]):
                    first = b * BLOCK
                    last = min(first + BLOCK, n_elements)
                    _quad_forces(first, last, position, velocity, element_nodes,
                                 shape_gradient, element_area, hourglass_vector,
                                 element_lame_lambda, element_shear_modulus,
                                 hourglass_stiffness, bulk_damping_beta, element_force,
                                 element_stress, element_strain_energy, element_damping_power,
                                 element_damping_energy, dt, record)
                    changed += _cie_forces(
                        cie_block_start[b], cie_block_start[b + 1], step, position, velocity,
                        cie_nodes, cie_weight, kn0, ks0, tensile_strength, cohesion,
                        tan_friction_angle, fracture_energy_1, fracture_energy_2, mixed_law,
                        mixed_exponent, cie_friction, cie_damping_beta, release_fraction,
                        point_initiated, point_damage, point_dm0, point_teff0, point_dmf,
                        point_dm_max, point_slip, point_traction, point_separation,
                        point_released, cie_failure_step, cie_failure_mode, cie_released,
                        cie_fracture_energy, cie_friction_energy, cie_elastic_energy,
                        cie_damping_power, cie_damping_energy, dt, cie_pair_force, record)
                for r in range(part_run_ptr[part], part_run_ptr[part + 1]):
                    _gathered_forces(node_runs[r, 0], node_runs[r, 1], node_elem_ptr,
                                     node_elem_entry, flat_node_elem_four, node_cie_ptr,
                                     node_cie_entry, own_corner, flat_node_cie_pair,
                                     element_corners, cie_pair_forces, flat_internal_force)
            n_changed += changed
        # The boundary nodes (about 1 % of the nodes, in runs of one or two; in parallel even
        # so: their corner forces come from other cores' parts, a cache miss each, and a
        # serial pass cost 1.08x on the step at 1e5 quads on 2 threads).
        for r in prange(part_run_ptr[n_parts], part_run_ptr[n_parts + 1]):
            _gathered_forces(node_runs[r, 0], node_runs[r, 1], node_elem_ptr, node_elem_entry,
                             flat_node_elem_four, node_cie_ptr, node_cie_entry, own_corner,
                             flat_node_cie_pair, element_corners, cie_pair_forces,
                             flat_internal_force)
        # 4. Contact forces. Every contact force acts on a contact node (slaves, the ends of
        # active segments, wall contacts), so they are kept in contact-node rows, (n_contact, 2)
        # (a node off the list has none: the velocity update takes it as 0.0).
        # Without a candidate pair or a wall (a mesh without contact) the kernels have nothing
        # to compute, and only the forces of an earlier step are cleared, if it had any.
        any_contact = pair_count[0] > 0 or n_walls > 0
        # (a count computed apart: with the condition inside prange(), Numba runs it serially)
        n_contact_blocks = (n_contact + BLOCK - 1) // BLOCK if any_contact or had_contact else 0
        # (scheduled as the parts above; without a block to do, no thread is started)
        contact_workers = n_workers if n_contact_blocks > 0 else 0
        reset_shares(schedule, 1, n_workers)
        for worker in prange(contact_workers):
            visit = 0
            while True:
                b, visit = take_item(schedule, 1, worker, visit, n_workers, n_contact_blocks)
                if b < 0:
                    break
                first = b * BLOCK
                last = min(first + BLOCK, n_contact)
                _clear_contact_forces(first, last, contact_force)
                if not any_contact:
                    continue
                _segment_contacts(first, last, dt, position, contact_position,
                                  contact_velocity_previous, contact_mass, contact_tributary,
                                  contact_size, node_seg_ptr, node_seg_ends, pair_start,
                                  pair_seg, pair_segment, pair_seg_size, element_nodes,
                                  seg_fan_ptr, seg_fan, normal_penalty, tangential_penalty,
                                  friction, contact_damping, pair_ft_old, pair_ft_new,
                                  pair_force, pair_xi, pair_gap, pair_state, pair_energy,
                                  pair_dissipation, pair_dashpot_force)
                _wall_contacts(first, last, dt, position, velocity, mass, contact_nodes,
                               contact_tributary, contact_size, build_position, verlet_margin,
                               wall_point, wall_normal, wall_velocity, wall_friction,
                               normal_penalty, tangential_penalty, contact_damping,
                               wall_ft_old, wall_ft_new, wall_node_force, wall_node_energy,
                               wall_node_dissipation, wall_node_dashpot_force, wall_node_state)
                _contact_node_bookkeeping(first, last, pair_start, pair_dissipation,
                                          pair_ft_old, pair_ft_new, wall_node_state,
                                          wall_node_dissipation, contact_dissipation)
        _scatter_pair_forces(max(pair_count[0], 0), pair_node, pair_segment, pair_xi,
                             pair_state, pair_force, contact_force)
        for w in range(n_walls):
            wall_force_previous[w, 0] = wall_force[w, 0]
            wall_force_previous[w, 1] = wall_force[w, 1]
            wall_force[w, 0] = 0.0
            wall_force[w, 1] = 0.0
        # Contact nodes are distinct, so each iteration owns its node's contact force; the
        # additions per node keep their order (pairs above, then walls in order). (Without
        # walls there is nothing to add, nor any wall state to look at.) The wall totals are
        # sums over the nodes: serial, in node order.
        if n_walls > 0:
            _wall_forces_on_nodes(contact_nodes, wall_node_state, wall_ft_old, wall_ft_new,
                                  wall_node_force, contact_force, wall_force)
        had_contact = any_contact
        # 5. External work (trapezoidal in time): walls push with -wall_force.
        if k > 0 or first_is_new:
            for w in range(n_walls):
                dw = 0.0
                for d in range(2):
                    dw -= 0.5 * (wall_force[w, d] + wall_force_previous[w, d]) \
                        * wall_displacement_step[w, d]
                wall_work[w] += dw
                # The impulse (N s/m) the particles exert on each wall, on the same trapezoid:
                # its change over an interval over the interval is the exact mean wall force.
                for d in range(2):
                    wall_impulse[w, d] += 0.5 * (wall_force[w, d] + wall_force_previous[w, d]) \
                        * dt
            if has_applied_force:
                dw = 0.0
                for i in range(n_nodes):
                    dw += dt * (applied_force[i, 0] * velocity[i, 0]
                                + applied_force[i, 1] * velocity[i, 1])
                work_accumulator[0] += dw
        # 6. Velocity update, supports, local damping. v_{n-1/2} is kept for every node only
        # in the last step of a call, where all of it is read (the kinetic energy at x_n, the
        # unbalanced force of the biaxial protocol; a run's last driver call records). In the
        # other steps only the supports (reactions) read it, and the other nodes' 16 bytes per
        # step are not written. The dashpot works (if there is a contact) read the contact
        # nodes' from the compact table the move fills in every step.
        if not record:
            for j in range(fixed_nodes.shape[0]):
                node = fixed_nodes[j]
                velocity_previous[node, 0] = velocity[node, 0]
                velocity_previous[node, 1] = velocity[node, 1]
        if local_damping > 0.0:
            for i in prange(n_nodes):
                for d in range(2):
                    # (the applied loads are read only if there are any: 16 bytes per node;
                    # the same force, but for the sign of an exact zero)
                    contact = _node_contact_force(contact_index, contact_force, i, d)
                    if has_applied_force:
                        force = applied_force[i, d] + contact - internal_force[i, d]
                    else:
                        force = contact - internal_force[i, d]
                    v_old = velocity[i, d]
                    if record:
                        velocity_previous[i, d] = v_old
                    if fixed[i, d]:
                        velocity[i, d] = prescribed_velocity[i, d]
                        continue
                    damp = 0.0
                    if v_old != 0.0:
                        damp = local_damping * abs(force)
                        if v_old > 0.0:
                            damp = -damp
                        force += damp
                    velocity[i, d] = v_old + dt * force / mass[i]
                    if damp != 0.0:
                        # Its work at the mean of the velocities before and after the step, as
                        # for every force of the scheme (see contact._dashpot_mid_step_works);
                        # with v_old alone, a spinning damped disc booked 6-20 % too much.
                        node_local_damping_energy[i] += -damp * dt * 0.5 * (v_old
                                                                           + velocity[i, d])
        else:
            # Without local damping every free dof gets the same update, and the supported
            # ones are set to their prescribed speed below.
            reset_shares(schedule, 3, n_workers)
            for worker in prange(n_workers):
                visit = 0
                while True:
                    item, visit = take_item(schedule, 3, worker, visit, n_workers, n_node_items)
                    if item < 0:
                        break
                    for b in range(item * NODE_ITEM_BLOCKS,
                                   min(item * NODE_ITEM_BLOCKS + NODE_ITEM_BLOCKS,
                                       n_node_blocks)):
                        first = b * BLOCK
                        last = min(first + BLOCK, n_nodes)
                        _undamped_velocity_update(first, last, dt, flat_velocity,
                                                  flat_velocity_previous, mass,
                                                  flat_applied_force, has_applied_force,
                                                  flat_internal_force, record)
                        if any_contact:
                            _contact_velocity_update(
                                contact_block_start[b], contact_block_start[b + 1], dt,
                                contact_nodes, contact_velocity_previous, contact_force,
                                velocity, contact_mass, applied_force, has_applied_force,
                                internal_force)
        for j in range(fixed_nodes.shape[0]):
            i = fixed_nodes[j]
            for d in range(2):
                if fixed[i, d]:
                    velocity[i, d] = prescribed_velocity[i, d]
                    contact = _node_contact_force(contact_index, contact_force, i, d)
                    force = applied_force[i, d] + contact - internal_force[i, d]
                    reaction = mass[i] * (velocity[i, d] - velocity_previous[i, d]) / dt - force
                    if k > 0 or first_is_new:
                        work_accumulator[1] += 0.5 * (reaction + reaction_previous[i, d]) \
                            * dt * velocity_previous[i, d]
                    reaction_previous[i, d] = reaction
        # Servo walls: normal speed proportional to the error in the normal force they carry.
        for w in range(n_walls):
            if wall_mode[w] == 1:
                carried = -(wall_force[w, 0] * wall_normal[w, 0]
                            + wall_force[w, 1] * wall_normal[w, 1])
                speed = wall_gain[w] * (wall_target_force[w] - carried)
                speed = min(wall_max_speed[w], max(-wall_max_speed[w], speed))
                wall_velocity[w, 0] = speed * wall_normal[w, 0]
                wall_velocity[w, 1] = speed * wall_normal[w, 1]
            elif wall_mode[w] == 2:
                # A rigid wall of mass 1 / wall_gain pushed by the target force: its normal
                # speed integrates the force imbalance (symplectic Euler, like the nodes).
                carried = -(wall_force[w, 0] * wall_normal[w, 0]
                            + wall_force[w, 1] * wall_normal[w, 1])
                speed = (wall_velocity[w, 0] * wall_normal[w, 0]
                         + wall_velocity[w, 1] * wall_normal[w, 1])
                speed += dt * wall_gain[w] * (wall_target_force[w] - carried)
                speed = min(wall_max_speed[w], max(-wall_max_speed[w], speed))
                wall_velocity[w, 0] = speed * wall_normal[w, 0]
                wall_velocity[w, 1] = speed * wall_normal[w, 1]
        # Contact dashpots: their work with the velocity after the step too (leapfrog).
        if any_contact:
            _dashpot_works(dt, position, velocity, contact_velocity_previous,
                           contact_nodes, pair_start,
                           pair_segment, pair_xi, pair_state, pair_dashpot_force,
                           pair_dissipation, wall_normal, wall_velocity, wall_displacement_step,
                           wall_node_dashpot_force, wall_node_dissipation, wall_node_state,
                           contact_dissipation)
        # Health and topology.
        finite = True
        for w in range(n_walls):
            if not (np.isfinite(wall_force[w, 0]) and np.isfinite(wall_force[w, 1])):
                finite = False
        if not finite:
            return STATUS_NOT_FINITE, k + 1, 0
        if n_changed > 0:
            return STATUS_SURFACES_CHANGED, k + 1, 0
    return STATUS_DONE, n_steps, 0
