"""Penalty contact: Verlet-list broad phase on a cell grid, node-to-segment and node-to-wall pairs.

Surfaces are element edges flagged *active*: the outer boundary of every body from the start,
and both faces of a CIE once it has failed or one of its points has been released (so that
fragments touch every surface but their own matched partner face, which the failed CIE itself
still holds in compression and friction until it is released). Every contact node is
tested against every nearby active segment (two-pass node-to-segment: each surface is slave and
master in turn, each pass at half the penalty so that two flat faces in contact see the full
stiffness per unit length), and against every rigid wall (one pass, full penalty).

Normal: linear penalty per unit contact length, kn = alpha_n E / h (Pa/m), times the slave node's
tributary length (the one it had when the contact started, for as long as the contact lasts),
plus a dashpot at a fraction of critical; no tension. Tangential: an elastic
spring kt = alpha_t E / h with a Coulomb limit mu fn, its force carried from step to step.
Energies: stored 0.5 kn l g^2 + 0.5 ft^2/(kt l); friction dissipation is the energy removed
when ft is capped, or lost when a contact ends.

Kernels only; the solver owns the arrays (see :mod:`fdem_core.solver`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["PAIR_HISTORY_COLUMNS", "segment_tributary_lengths", "build_candidate_pairs"]

# How much deeper than the contact so far (plus one step's motion) a face may be and still take
# over the contact, as a fraction of its element's size. Penetrations under working loads are
# about sigma h / (alpha_n E), some 1e-4 h at the defaults, so this admits any face at such a
# depth (the corner faces a node is inside at once), and bounds the energy a switch can create
# to about kn (1e-3 h)^2 / 2. A constant, so Numba freezes it into the kernels.
_DEPTH_SLACK = 1e-3

# Columns of a pair's history (``pair_ft_old`` / ``pair_ft_new``): tangential force (N/m),
# contact length of an ongoing contact (m), initial-penetration offset (m).
PAIR_HISTORY_COLUMNS = 3

# States of a contact node's wall contacts (``wall_node_state``, see _wall_contacts).
WALL_IDLE = 0
WALL_HOLDS = 1
WALL_RELEASED = 2


@njit(cache=True)
def _point_segment_distance(px, py, ax, ay, bx, by):
    ex = bx - ax
    ey = by - ay
    length2 = ex * ex + ey * ey
    s = 0.0
    if length2 > 0.0:
        s = ((px - ax) * ex + (py - ay) * ey) / length2
        s = min(1.0, max(0.0, s))
    dx = px - (ax + s * ex)
    dy = py - (ay + s * ey)
    return np.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _build_candidates(position, contact_nodes, seg_nodes, seg_element, active_segments,
                      element_nodes, node_origin, node_element, edge_cie, cie_elements,
                      cie_released, margin, pair_node, pair_seg):
    """Find (contact node, active segment) pairs closer than ``margin``; linear time.

    Excluded pairs: a node of the segment's own element, and a node that shares its
    ``node_origin`` id with one of the segment's end nodes -- unless the segment is a face of a
    *released* CIE next to the node's element, whose faces interact by contact only. The
    simulation passes as ``node_origin`` the *glue group* of each node (twins held together by
    CIE points that still act, :meth:`fdem_core.Simulation._glue_groups`), not the mesh's node
    origin: a twin glued to a segment's end sits on it, but once the CIEs between them have
    let go, a node of one fragment must not pass unseen through the faces of another fragment
    that ends at their former common vertex.

    Nodes are binned into a uniform cell grid whose cell is at least the longest active
    segment; each segment visits the cells its margin-expanded bounding box covers.
    Returns the number of pairs found; pairs beyond the capacity of ``pair_node`` are counted but
    not stored (the caller grows the arrays and calls again). Stored pairs are sorted by
    (contact node index, segment) so that the result does not depend on the visit order.
    """
    n_contact = contact_nodes.shape[0]
    n_active = active_segments.shape[0]
    capacity = pair_node.shape[0]
    if n_contact == 0 or n_active == 0:
        return 0
    xmin = np.inf
    ymin = np.inf
    xmax = -np.inf
    ymax = -np.inf
    for i in range(n_contact):
        x = position[contact_nodes[i], 0]
        y = position[contact_nodes[i], 1]
        xmin = min(xmin, x)
        xmax = max(xmax, x)
        ymin = min(ymin, y)
        ymax = max(ymax, y)
    longest = 0.0
    for j in range(n_active):
        s = active_segments[j]
        a = seg_nodes[s, 0]
        b = seg_nodes[s, 1]
        dx = position[b, 0] - position[a, 0]
        dy = position[b, 1] - position[a, 1]
        longest = max(longest, np.sqrt(dx * dx + dy * dy))
    cell = max(longest, 2.0 * margin)
    # Keep the grid at most a few cells per node even if something flew far away.
    span = max(xmax - xmin, ymax - ymin)
    cell = max(cell, span / (2.0 * np.sqrt(n_contact) + 1.0))
    nx = int((xmax - xmin) / cell) + 1
    ny = int((ymax - ymin) / cell) + 1
    n_cells = nx * ny
    cell_count = np.zeros(n_cells + 1, dtype=np.int64)
    node_cell = np.empty(n_contact, dtype=np.int64)
    for i in range(n_contact):
        cx = int((position[contact_nodes[i], 0] - xmin) / cell)
        cy = int((position[contact_nodes[i], 1] - ymin) / cell)
        node_cell[i] = cy * nx + cx
        cell_count[node_cell[i] + 1] += 1
    for k in range(n_cells):
        cell_count[k + 1] += cell_count[k]
    cell_fill = cell_count[:-1].copy()
    cell_items = np.empty(n_contact, dtype=np.int64)
    for i in range(n_contact):
        cell_items[cell_fill[node_cell[i]]] = i
        cell_fill[node_cell[i]] += 1

    count = 0
    for j in range(n_active):
        s = active_segments[j]
        a = seg_nodes[s, 0]
        b = seg_nodes[s, 1]
        ax = position[a, 0]
        ay = position[a, 1]
        bx = position[b, 0]
        by = position[b, 1]
        cx0 = max(0, int((min(ax, bx) - margin - xmin) / cell))
        cx1 = min(nx - 1, int((max(ax, bx) + margin - xmin) / cell))
        cy0 = max(0, int((min(ay, by) - margin - ymin) / cell))
        cy1 = min(ny - 1, int((max(ay, by) + margin - ymin) / cell))
        e = seg_element[s]
        origin_a = node_origin[a]
        origin_b = node_origin[b]
        for cy in range(cy0, cy1 + 1):
            for cx in range(cx0, cx1 + 1):
                k = cy * nx + cx
                for q in range(cell_count[k], cell_count[k + 1]):
                    i = cell_items[q]
                    node = contact_nodes[i]
                    origin = node_origin[node]
                    if origin == origin_a or origin == origin_b:
                        c = edge_cie[s]
                        if c < 0 or cie_released[c] == 0:
                            continue
                        if (cie_elements[c, 0] != node_element[node]
                                and cie_elements[c, 1] != node_element[node]):
                            continue
                    own = False
                    for corner in range(4):
                        if element_nodes[e, corner] == node:
                            own = True
                    if own:
                        continue
                    px = position[node, 0]
                    py = position[node, 1]
                    if _point_segment_distance(px, py, ax, ay, bx, by) > margin:
                        continue
                    if count < capacity:
                        pair_node[count] = i
                        pair_seg[count] = s
                    count += 1
    if count <= capacity:
        key = pair_node[:count] * seg_nodes.shape[0] + pair_seg[:count]
        order = np.argsort(key)
        sorted_node = pair_node[:count][order]
        sorted_seg = pair_seg[:count][order]
        pair_node[:count] = sorted_node
        pair_seg[:count] = sorted_seg
    return count


def build_candidate_pairs(position, contact_nodes, seg_nodes, seg_element, active_segments,
                          element_nodes, node_origin, margin, capacity=1024, node_element=None,
                          edge_cie=None, cie_elements=None, cie_released=None):
    """Candidate (contact node index, segment) pairs within ``margin`` (m), growing as needed.

    ``node_element`` (element of each node), ``edge_cie`` (CIE whose face each segment is, or
    -1), ``cie_elements`` and ``cie_released`` describe the CIEs; without them no CIE is
    released. See :func:`_build_candidates` for the exclusions.

    Returns
    -------
    pair_node, pair_seg : ndarray of int64, shape (n_pairs,)
        Index into ``contact_nodes`` and segment id of each pair, sorted.
    """
    if margin <= 0:
        raise ValueError(f"margin must be positive, got {margin}")
    if node_element is None:
        node_element = np.zeros(len(position), dtype=np.int64)
        edge_cie = np.full(len(seg_nodes), -1, dtype=np.int64)
        cie_elements = np.zeros((0, 2), dtype=np.int64)
        cie_released = np.zeros(0, dtype=np.int8)
    while True:
        pair_node = np.empty(capacity, np.int64)
        pair_seg = np.empty(capacity, np.int64)
        count = _build_candidates(position, contact_nodes, seg_nodes, seg_element,
                                  active_segments, element_nodes, node_origin, node_element,
                                  edge_cie, cie_elements, cie_released, margin, pair_node,
                                  pair_seg)
        if count <= capacity:
            return pair_node[:count].copy(), pair_seg[:count].copy()
        capacity = 2 * count


def segment_tributary_lengths(reference_position, seg_nodes, seg_active, n_nodes):
    """Tributary contact length of every node: half the reference length of each active segment.

    Returns
    -------
    ndarray, shape (n_nodes,)
        Length (m); zero for nodes on no active segment.
    """
    active = np.flatnonzero(seg_active)
    a = seg_nodes[active, 0]
    b = seg_nodes[active, 1]
    half = 0.5 * np.linalg.norm(reference_position[b] - reference_position[a], axis=1)
    tributary = np.zeros(n_nodes)
    np.add.at(tributary, a, half)
    np.add.at(tributary, b, half)
    return tributary


# Columns of a pair's segment data (``pair_segment``, see _fill_pair_segments).
PAIR_SEGMENT_COLUMNS = 6


@njit(cache=True)
def _fill_pair_segments(count, pair_node, pair_seg, contact_body, contact_index, seg_nodes,
                        seg_element, seg_body, seg_size, pair_segment, pair_seg_size):
    """Copy what the contact kernels read of each pair's segment into per-pair rows.

    The kernels run through the pairs in order, so rows indexed by the pair are read as one
    stream; indexed by the segment they cost a cache miss each (pairs reach segments all over
    the model). Written whenever the pair list is built.

    Parameters
    ----------
    count : int
        Pairs ``0 <= p < count`` are filled.
    pair_node, pair_seg : (capacity,) int64
        Contact-node index and segment of each pair.
    contact_body : (n_contact,) int64
        Body of each contact node.
    contact_index : (n_node,) int64
        Each node's contact-node row (-1: none; the ends of a candidate segment are contact
        nodes).
    pair_segment : (capacity, 6) int64
        Output: the segment's end nodes ``a, b``, its element, the selection group of the
        pair (:func:`_master_group`: the master body, or ``-1 - element`` for a master in the
        slave's own body), and the contact-node rows of ``a`` and ``b``.
    pair_seg_size : (capacity,) float64
        Output: the segment's element size (m).
    """
    for p in range(count):
        s = pair_seg[p]
        pair_segment[p, 0] = seg_nodes[s, 0]
        pair_segment[p, 1] = seg_nodes[s, 1]
        pair_segment[p, 2] = seg_element[s]
        pair_segment[p, 3] = _master_group(s, contact_body[pair_node[p]], seg_body, seg_element)
        pair_segment[p, 4] = contact_index[seg_nodes[s, 0]]
        pair_segment[p, 5] = contact_index[seg_nodes[s, 1]]
        pair_seg_size[p] = seg_size[s]


@njit(cache=True)
def _friction_dissipation(ft_old, ft_new, slide, kt):
    """Energy (J/m) dissipated by the tangential spring over one step of relative slide.

    Work of the tangential force on the slide (trapezoidal, the force opposes the slide) less the
    change of the energy stored in the spring; zero to round-off while the spring is elastic,
    ``mu fn |slide|`` while sliding at the Coulomb limit.
    """
    work = -0.5 * (ft_old + ft_new) * slide
    return work - 0.5 * (ft_new * ft_new - ft_old * ft_old) / kt


@njit(cache=True)
def _contact_length(held, tributary):
    """Contact length (m) that sets a contact's penalties: the one it started with, if ongoing.

    A node's tributary length grows when the faces of a CIE next to it become contact surfaces.
    Applied at once to a contact in progress, the new length would scale its stiffness, and so
    its stored energy ``0.5 kn g^2 + 0.5 ft^2 / kt``, with no work done (a platen contact gained
    70 % of its energy in one step that way). So a contact keeps the length it started with
    (``held`` > 0) until it ends, when its stored energy is zero or booked as dissipated, and the
    next contact of the node starts with the current tributary length.
    """
    if held > 0.0:
        return held
    return tributary


@njit(cache=True)
def _inside_element(x, y, element, element_nodes, position):
    """Whether point (x, y) lies inside (or on) the counter-clockwise quad ``element``."""
    for k in range(4):
        a = element_nodes[element, k]
        b = element_nodes[element, (k + 1) % 4]
        ex = position[b, 0] - position[a, 0]
        ey = position[b, 1] - position[a, 1]
        if (x - position[a, 0]) * ey - (y - position[a, 1]) * ex > 0.0:
            return False
    return True


@njit(cache=True)
def _master_group(s, slave_body, seg_body, seg_element):
    """Selection group of segment ``s`` for a slave of ``slave_body``: the master body, or for
    contacts inside one body (fragments) the master element (as ``-1 - element``)."""
    if seg_body[s] != slave_body:
        return seg_body[s]
    return -1 - seg_element[s]


@njit(cache=True)
def _facing(p, contact_position, pair_segment, normal_x, normal_y):
    """Cosine between the outward normal of pair ``p``'s segment and the slave's normal
    (``contact_position``: the contact nodes', in their rows)."""
    a = pair_segment[p, 4]
    b = pair_segment[p, 5]
    ex = contact_position[b, 0] - contact_position[a, 0]
    ey = contact_position[b, 1] - contact_position[a, 1]
    length = np.sqrt(ex * ex + ey * ey)
    return (ey * normal_x - ex * normal_y) / length


@njit(cache=True)
def _contact_face(start, stop, group, held_depth, dt, contact_position, contact_velocity, row,
                  normal_x, normal_y, pair_segment, pair_seg_size, pair_gap, pair_xi, pair_state):
    """Candidate pair (in ``[start, stop)``, of selection ``group``) that carries the contact.

    Of the faces the node is inside, the one facing the node's own outward normal most squarely
    is chosen (ties: the least deep): at a corner of the master a node is inside two faces at
    once, and depth alone would pick a side face it barely entered and flip between faces from
    step to step. But only faces no deeper than the contact's depth so far (``held_depth``,
    the current depth behind the face that carried it last step; 0 for a new contact) plus
    what the node's motion relative to the face covers in one step may be chosen: taking a
    deeper face (beside a convex corner of the master, a node can be behind the line of a face
    it never crossed) would jump the penetration, and create the energy ``kn g^2 / 2`` from
    nothing. If no face qualifies (a node found deep inside, e.g. where a face just became a
    contact surface), facing alone decides. Returns -1 if the node is inside no face. Positions and
    velocities are the contact nodes', in their rows (the slave's is ``row``).
    """
    allowed = -1
    allowed_facing = 2.0
    any_face = -1
    any_facing = 2.0
    for q in range(start, stop):
        if pair_state[q] != 1:
            continue
        if pair_segment[q, 3] != group:
            continue
        facing = _facing(q, contact_position, pair_segment, normal_x, normal_y)
        if (any_face < 0 or facing < any_facing - 1e-9
                or (facing <= any_facing + 1e-9 and pair_gap[q] > pair_gap[any_face])):
            any_face = q
            any_facing = facing
        a = pair_segment[q, 4]
        b = pair_segment[q, 5]
        xi = pair_xi[q]
        ex = contact_position[b, 0] - contact_position[a, 0]
        ey = contact_position[b, 1] - contact_position[a, 1]
        length = np.sqrt(ex * ex + ey * ey)
        vrx = contact_velocity[row, 0] - ((1.0 - xi) * contact_velocity[a, 0]
                                          + xi * contact_velocity[b, 0])
        vry = contact_velocity[row, 1] - ((1.0 - xi) * contact_velocity[a, 1]
                                          + xi * contact_velocity[b, 1])
        slack = dt * abs(vrx * ey - vry * ex) / length + _DEPTH_SLACK * pair_seg_size[q]
        if -pair_gap[q] > held_depth + slack:
            continue
        if (allowed < 0 or facing < allowed_facing - 1e-9
                or (facing <= allowed_facing + 1e-9 and pair_gap[q] > pair_gap[allowed])):
            allowed = q
            allowed_facing = facing
    if allowed < 0:
        return any_face
    return allowed


@njit(cache=True)
def _node_normal(i, contact_position, node_seg_ptr, node_seg_ends):
    """Outward normal of contact node ``i``: sum of its active segments' outward normals.

    ``node_seg_ends[node_seg_ptr[i]:node_seg_ptr[i + 1]]``: the end nodes of those segments, as
    contact-node rows of ``contact_position``.
    """
    sx = 0.0
    sy = 0.0
    for q in range(node_seg_ptr[i], node_seg_ptr[i + 1]):
        a = node_seg_ends[q, 0]
        b = node_seg_ends[q, 1]
        # (ey, -ex) is the outward normal times the length: longer faces weigh more
        sx += contact_position[b, 1] - contact_position[a, 1]
        sy -= contact_position[b, 0] - contact_position[a, 0]
    norm = np.sqrt(sx * sx + sy * sy)
    if norm == 0.0:
        return 0.0, 0.0
    return sx / norm, sy / norm


@njit(cache=True)
def _segment_contacts(first, last, dt, position, contact_position, contact_velocity,
                      contact_mass, contact_tributary, contact_size, node_seg_ptr, node_seg_ends,
                      pair_start,
                      pair_seg, pair_segment, pair_seg_size, element_nodes, seg_fan_ptr, seg_fan,
                      normal_penalty, tangential_penalty, friction, damping_ratio,
                      pair_ft_old, pair_ft_new, pair_force, pair_xi, pair_gap, pair_state,
                      pair_energy, pair_dissipation, pair_dashpot_force):
    """Node-to-segment contact forces of contact nodes ``first <= i < last`` against their
    candidate segments.

    One call per block of contact nodes: a call per node, with this many array arguments, costs
    more than a node without candidates (most of them, most steps).

    Per candidate pair ``p`` writes: ``pair_state[p]`` (1 active, 0 not), ``pair_force[p]``
    (force on the slave node, N/m; the master nodes get ``-(1-xi)`` and ``-xi`` of it),
    ``pair_xi``, ``pair_gap``, the new contact history ``pair_ft_new`` (column 0 the tangential
    force, N/m, along the master tangent; 1 the contact length, m; 2 the initial-penetration
    offset, m, see below), ``pair_energy`` (stored, J/m) and ``pair_dissipation`` (friction and
    dashpot energy dissipated this step, J/m, split as [friction, damping] in columns 0 and 1;
    the damping is completed by :func:`_dashpot_mid_step_works` once the new velocities are
    known) and
    ``pair_dashpot_force`` (normal dashpot force, N/m).
    Only one segment per (slave node, master body) is active; for contacts inside one body
    (fragments) the selection is per master element, by :func:`_contact_face`.
    ``seg_fan_ptr``, ``seg_fan``: CSR map segment -> the other elements of its body at its end
    nodes (:func:`fdem_core.simulation._segment_fans`). What the kernel reads of a node or a
    segment comes in rows of the contact node (``contact_position``, ``contact_velocity``,
    ``contact_mass``: its x_n, v_{n-1/2} and mass, copied by the driver's move;
    ``contact_tributary``, ``contact_size``: its tributary length and element size, m;
    ``node_seg_ends``, as rows) and of the pair (``pair_segment``, with the rows of the
    segment's ends, and ``pair_seg_size``, :func:`_fill_pair_segments`), which it reads in
    order: looked up by node or segment id, each costs a cache miss (the contact nodes lie all
    over the node arrays; at 1e5 quads, a miss to main memory). Only the inside tests read
    ``position`` (n_node, 2), at the master element's nodes.

    A contact found deeper than its depth so far plus what one step's motion covers (a node that
    went in where no face was a contact surface yet, e.g. beside a failed CIE whose faces open to
    contact only when it is released) starts at that depth as its zero: the penalty acts on the
    penetration beyond an offset, so the contact neither kicks the node out with the energy
    ``kn g^2 / 2`` it never stored, nor lets it in further. The offset only shrinks afterwards,
    with the depth, so the contact is an ordinary one once the node has backed out.
    """
    # Pass 0, over every candidate pair of the block first: the projection of the slave node on
    # the segment's line. Its square root and divisions, and the loads of the segment's nodes
    # (a cache miss each in a large model), overlap across pairs in this short loop; in the
    # long per-node loop below they held up every later operation of the node.
    for i in range(first, last):
        for p in range(pair_start[i], pair_start[i + 1]):
            a = pair_segment[p, 4]
            b = pair_segment[p, 5]
            ex = contact_position[b, 0] - contact_position[a, 0]
            ey = contact_position[b, 1] - contact_position[a, 1]
            length = np.sqrt(ex * ex + ey * ey)
            tx = ex / length
            ty = ey / length
            rx = contact_position[i, 0] - contact_position[a, 0]
            ry = contact_position[i, 1] - contact_position[a, 1]
            pair_xi[p] = (rx * tx + ry * ty) / length
            pair_gap[p] = rx * ty - ry * tx  # normal (ty, -tx): outward of the master element
    for i in range(first, last):
        start = pair_start[i]
        stop = pair_start[i + 1]
        if start == stop:
            continue  # no candidate segment: nothing to write (most contact nodes, most steps)
        xs = contact_position[i, 0]
        ys = contact_position[i, 1]
        # Pass 1: which candidates the node penetrates.
        any_penetrating = False
        any_history = False
        for p in range(start, stop):
            # In contact with the face when inside the master body there (and not deeper than
            # half the element's size): behind the face's line is not enough, since near a corner a
            # node outside the master element can lie behind the extension of an edge. Inside the
            # face's own element, whatever the projection xi: where an interior edge meets the
            # surface at a slant, a wedge of the element lies beyond the end of its face. Or, with
            # xi on the face, inside another element of the master body at the face's end nodes:
            # where three elements share a surface vertex, the middle one has no face. In either
            # place a node went in unresisted (7.5e-5 m and 1.7e-4 m at sigma_3 = 2 MPa) and met
            # the full force when it came under a face, creating kn g^2 / 2 = 31 J/m and 190 J/m
            # from nothing. (Not inside one body: fragments have their faces in every element.)
            penetrating = pair_gap[p] < 0.0 and pair_gap[p] > -0.5 * pair_seg_size[p]
            if penetrating:
                penetrating = _inside_element(xs, ys, pair_segment[p, 2], element_nodes,
                                              position)
                # (a group >= 0 is a master body other than the slave's)
                if (not penetrating and pair_segment[p, 3] >= 0 and pair_xi[p] >= 0.0
                        and pair_xi[p] <= 1.0):
                    s = pair_seg[p]
                    for q in range(seg_fan_ptr[s], seg_fan_ptr[s + 1]):
                        if _inside_element(xs, ys, seg_fan[q], element_nodes, position):
                            penetrating = True
                            break
            pair_state[p] = 1 if penetrating else 0
            any_penetrating = any_penetrating or penetrating
            any_history = any_history or pair_ft_old[p, 0] != 0.0
        # Pass 2: one active pair per group; tangential history moves with the group.
        for p in range(start, stop):
            pair_ft_new[p, 0] = 0.0
            pair_ft_new[p, 1] = 0.0
            pair_ft_new[p, 2] = 0.0
            pair_force[p, 0] = 0.0
            pair_force[p, 1] = 0.0
            pair_energy[p] = 0.0
            pair_dissipation[p, 0] = 0.0
            pair_dissipation[p, 1] = 0.0
            pair_dashpot_force[p] = 0.0
        if not (any_penetrating or any_history):
            # Near a surface but in contact with none, and no tangential force to release:
            # every result is the zero just written (most candidate nodes, most steps).
            continue
        normal_x = 0.0
        normal_y = 0.0
        if any_penetrating:
            normal_x, normal_y = _node_normal(i, contact_position, node_seg_ptr, node_seg_ends)
        for p in range(start, stop):
            group = pair_segment[p, 3]
            # Is p the representative of its group (first in order)?
            representative = True
            for q in range(start, p):
                if pair_segment[q, 3] == group:
                    representative = False
                    break
            if not representative:
                continue
            ft_history = 0.0
            length_history = 0.0
            held_depth = 0.0
            held_offset = 0.0
            for q in range(p, stop):
                if pair_segment[q, 3] != group:
                    continue
                ft_history += pair_ft_old[q, 0]
                length_history += pair_ft_old[q, 1]
                # the pair that carried the contact last step holds the contact length
                if pair_ft_old[q, 1] > 0.0:
                    held_depth = max(0.0, -pair_gap[q])
                    held_offset = pair_ft_old[q, 2]
            chosen = _contact_face(p, stop, group, held_depth, dt, contact_position,
                                   contact_velocity, i, normal_x, normal_y, pair_segment,
                                   pair_seg_size, pair_gap, pair_xi, pair_state)
            for q in range(p, stop):
                if pair_segment[q, 3] == group and q != chosen:
                    pair_state[q] = 0
            # The slave's element size sets the penalty, so a pair keeps its stiffness when the
            # active segment changes. Two-pass: each pass carries half the penalty per unit length.
            length = _contact_length(length_history, contact_tributary[i])
            kn = 0.5 * normal_penalty / contact_size[i] * length
            kt = 0.5 * tangential_penalty / contact_size[i] * length
            if chosen < 0:
                # Contact lost: the stored tangential energy is gone with it.
                if ft_history != 0.0:
                    pair_dissipation[p, 0] += 0.5 * ft_history * ft_history / kt
                continue
            a = pair_segment[chosen, 4]
            b = pair_segment[chosen, 5]
            xi = pair_xi[chosen]
            ex = contact_position[b, 0] - contact_position[a, 0]
            ey = contact_position[b, 1] - contact_position[a, 1]
            seg_len = np.sqrt(ex * ex + ey * ey)
            tx = ex / seg_len
            ty = ey / seg_len
            nx = ty
            ny = -tx
            vrx = contact_velocity[i, 0] - ((1.0 - xi) * contact_velocity[a, 0]
                                            + xi * contact_velocity[b, 0])
            vry = contact_velocity[i, 1] - ((1.0 - xi) * contact_velocity[a, 1]
                                            + xi * contact_velocity[b, 1])
            gap_rate = vrx * nx + vry * ny
            slide_rate = vrx * tx + vry * ty
            # (xi may lie a little outside [0, 1], see pass 1: the forces use it as it is, the
            # exact derivative of the gap; the dashpot's mass the share of the nearer end)
            xi_mass = min(1.0, max(0.0, xi))
            master_mass = (1.0 - xi_mass) * contact_mass[a] + xi_mass * contact_mass[b]
            effective_mass = contact_mass[i] * master_mass / (contact_mass[i] + master_mass)
            # Penetration the penalty acts on: the depth beyond the offset (see the docstring). It
            # may grow by what one step's motion covers (+ the face-switch slack); a deeper start
            # moves the offset so that the contact goes on from the depth it had.
            depth = -pair_gap[chosen]
            offset = min(held_offset, depth)
            held_effective = max(0.0, held_depth - held_offset)
            slack = dt * abs(gap_rate) + _DEPTH_SLACK * pair_seg_size[chosen]
            if depth - offset > held_effective + slack:
                offset = depth - held_effective
            gap = offset - depth  # <= 0
            fn_elastic = -kn * gap
            fn_damping = 0.0
            if gap < 0.0:
                fn_damping = -2.0 * damping_ratio * np.sqrt(kn * effective_mass) * gap_rate
                if fn_elastic + fn_damping < 0.0:
                    fn_damping = -fn_elastic  # no tension
            fn = fn_elastic + fn_damping
            ft_trial = ft_history - kt * slide_rate * dt
            limit = friction * fn
            ft = ft_trial
            if abs(ft_trial) > limit:
                ft = limit if ft_trial > 0.0 else -limit
            pair_dissipation[chosen, 0] += _friction_dissipation(ft_history, ft, slide_rate * dt,
                                                                 kt)
            pair_dissipation[chosen, 1] += -fn_damping * gap_rate * dt
            pair_dashpot_force[chosen] = fn_damping
            pair_ft_new[chosen, 0] = ft
            pair_ft_new[chosen, 1] = length
            pair_ft_new[chosen, 2] = offset
            pair_force[chosen, 0] = fn * nx + ft * tx
            pair_force[chosen, 1] = fn * ny + ft * ty
            pair_energy[chosen] = 0.5 * kn * gap * gap + 0.5 * ft * ft / kt


@njit(cache=True)
def _closer_to_a_wall(x, y, wall_point, wall_normal, distance):
    """Whether the gap ``(x - p) . n`` (m; negative behind the wall) of point (x, y) to some
    wall is below ``distance`` (m)."""
    for w in range(wall_point.shape[0]):
        if ((x - wall_point[w, 0]) * wall_normal[w, 0]
                + (y - wall_point[w, 1]) * wall_normal[w, 1]) < distance:
            return True
    return False


@njit(cache=True)
def _wall_contacts(first, last, dt, position, velocity, mass, contact_nodes, contact_tributary,
                   contact_size, build_position, verlet_margin, wall_point, wall_normal,
                   wall_velocity, wall_friction, normal_penalty, tangential_penalty,
                   damping_ratio, wall_ft_old, wall_ft_new, wall_node_force, wall_node_energy,
                   wall_node_dissipation, wall_node_dashpot_force, wall_node_state):
    """Contact of contact nodes ``first <= i < last`` with every rigid wall (a half-plane).

    A wall is the line through ``wall_point[w]`` with unit normal ``wall_normal[w]`` pointing
    into the sample; a node with negative gap ``(x - p) . n`` penetrates it. Writes, per wall,
    the force on the node (N/m), the stored energy (J/m) and the dissipation [friction, damping]
    (J/m) of this step; ``wall_ft_new[i, w]`` is the new history: the tangential force along
    ``t = (-n_y, n_x)`` (N/m) and the contact length of an ongoing contact (m, 0 when there is
    none, :func:`_contact_length`), read from ``wall_ft_old`` in the next step.

    ``wall_node_state[i]`` (int8) lets most nodes skip all that: ``WALL_IDLE`` (0), nothing
    held (every output, ``wall_ft_new`` and ``wall_ft_old`` of the node are zero), is left as
    it is unless the node penetrates a wall; a node computed in this step is ``WALL_HOLDS`` (1)
    when it has a non-zero output or history, else ``WALL_RELEASED`` (2), which the driver
    still copies to ``wall_ft_old`` and which is idle from the next step on. Any node may be
    set to 1 (a refresh does): it is then computed. Skipping leaves every result as it was.

    ``build_position`` (n_contact, 2): each contact node's position when the pair list was
    built, from which it has moved by at most half of ``verlet_margin`` (m; the driver's
    Verlet check rebuilds otherwise). A node not holding a wall contact whose build position
    is farther than ``verlet_margin`` from every wall penetrates none, which is decided from
    that compact array without reading its current position (a cache miss for most nodes).
    """
    for i in range(first, last):
        node = contact_nodes[i]
        if wall_node_state[i] != WALL_HOLDS and not (
                _closer_to_a_wall(build_position[i, 0], build_position[i, 1], wall_point,
                                  wall_normal, verlet_margin)
                and _closer_to_a_wall(position[node, 0], position[node, 1], wall_point,
                                      wall_normal, 0.0)):
            wall_node_state[i] = WALL_IDLE
            continue
        holds = False
        h = contact_size[i]
        normal_per_length = normal_penalty / h
        tangential_per_length = tangential_penalty / h
        for w in range(wall_point.shape[0]):
            nx = wall_normal[w, 0]
            ny = wall_normal[w, 1]
            tx = -ny
            ty = nx
            gap = ((position[node, 0] - wall_point[w, 0]) * nx
                   + (position[node, 1] - wall_point[w, 1]) * ny)
            wall_node_force[i, w, 0] = 0.0
            wall_node_force[i, w, 1] = 0.0
            wall_node_energy[i, w] = 0.0
            wall_node_dissipation[i, w, 0] = 0.0
            wall_node_dissipation[i, w, 1] = 0.0
            wall_node_dashpot_force[i, w] = 0.0
            wall_ft_new[i, w, 0] = 0.0
            wall_ft_new[i, w, 1] = 0.0
            ft_history = wall_ft_old[i, w, 0]
            length = _contact_length(wall_ft_old[i, w, 1], contact_tributary[i])
            if gap >= 0.0:
                if ft_history != 0.0:
                    kt = tangential_per_length * length
                    wall_node_dissipation[i, w, 0] = 0.5 * ft_history * ft_history / kt
                    holds = True
                continue
            holds = True
            wall_ft_new[i, w, 1] = length
            kn = normal_per_length * length
            kt = tangential_per_length * length
            vrx = velocity[node, 0] - wall_velocity[w, 0]
            vry = velocity[node, 1] - wall_velocity[w, 1]
            gap_rate = vrx * nx + vry * ny
            slide_rate = vrx * tx + vry * ty
            fn_elastic = -kn * gap
            fn_damping = -2.0 * damping_ratio * np.sqrt(kn * mass[node]) * gap_rate
            if fn_elastic + fn_damping < 0.0:
                fn_damping = -fn_elastic
            fn = fn_elastic + fn_damping
            ft_trial = ft_history - kt * slide_rate * dt
            limit = wall_friction[w] * fn
            ft = ft_trial
            if abs(ft_trial) > limit:
                ft = limit if ft_trial > 0.0 else -limit
            wall_node_dissipation[i, w, 0] = _friction_dissipation(ft_history, ft,
                                                                   slide_rate * dt, kt)
            wall_node_dissipation[i, w, 1] = -fn_damping * gap_rate * dt
            wall_node_dashpot_force[i, w] = fn_damping
            wall_ft_new[i, w, 0] = ft
            wall_node_force[i, w, 0] = fn * nx + ft * tx
            wall_node_force[i, w, 1] = fn * ny + ft * ty
            wall_node_energy[i, w] = 0.5 * kn * gap * gap + 0.5 * ft * ft / kt
        wall_node_state[i] = WALL_HOLDS if holds else WALL_RELEASED


@njit(cache=True)
def _dashpot_mid_step_works(first, last, dt, position, velocity, contact_velocity_previous,
                           contact_nodes, pair_start, pair_segment, pair_xi, pair_state,
                           pair_dashpot_force, pair_dissipation, wall_normal, wall_velocity,
                           wall_displacement_step, wall_node_dashpot_force,
                           wall_node_dissipation, wall_node_state, contact_dissipation):
    """Complete the dashpot dissipation of the contacts of contact nodes ``first`` to
    ``last - 1`` for this step (J/m).

    A force ``f`` applied at step n of the central-difference scheme does the work
    ``f dt (v[n-1/2] + v[n+1/2]) / 2``: it acts on the motion before and after it, and this is
    exactly what it takes from the ledger's kinetic energy. The contact kernels book a dashpot
    with the relative velocity it was computed from, ``v[n-1/2]``, alone; once the new
    velocities are known, this adds the other half-step, ``-f dt (r_new - r_old) / 2`` with
    ``r`` the normal relative velocity. The difference matters where contacts ring at the
    time step's frequency and the velocity reverses within a step: booked with ``v[n-1/2]``
    alone, a consolidation of 16 breakable grains overstated the dashpot dissipation by 30 J/m
    against 140 J/m of work. Writes ``pair_dissipation[:, 1]`` and ``wall_node_dissipation[i,
    :, 1]`` for the contact nodes ``first <= i < last`` and adds each node's sum to
    ``contact_dissipation[i, 1]`` (its row of the (n_contact, 2) table). Nodes whose
    ``wall_node_state`` is ``WALL_IDLE`` have no wall dashpot forces to complete. A zero step
    (``dt = 0``, ``Simulation.evaluate``) does no work and changes nothing.

    ``contact_velocity_previous`` (n_contact, 2) holds ``v[n-1/2]`` (m/s) of the contact nodes
    in contact-node order (copied by the driver's move); the rows of a segment's ends are
    columns 4 and 5 of ``pair_segment`` (the ends of active segments are contact nodes).
    """
    if dt == 0.0:
        # (and the wall's velocity over the step, displacement / dt, is undefined)
        return
    for i in range(first, last):
        node = contact_nodes[i]
        added = 0.0
        for p in range(pair_start[i], pair_start[i + 1]):
            force = pair_dashpot_force[p]
            if pair_state[p] != 1 or force == 0.0:
                continue
            a = pair_segment[p, 0]
            b = pair_segment[p, 1]
            xi = pair_xi[p]
            ex = position[b, 0] - position[a, 0]
            ey = position[b, 1] - position[a, 1]
            length = np.sqrt(ex * ex + ey * ey)
            nx = ey / length
            ny = -ex / length
            change = 0.0
            row_a = pair_segment[p, 4]
            row_b = pair_segment[p, 5]
            for d in range(2):
                dv = (velocity[node, d] - contact_velocity_previous[i, d]
                      - (1.0 - xi) * (velocity[a, d] - contact_velocity_previous[row_a, d])
                      - xi * (velocity[b, d] - contact_velocity_previous[row_b, d]))
                change += dv * (nx if d == 0 else ny)
            work = -force * dt * 0.5 * change
            pair_dissipation[p, 1] += work
            added += work
        for w in range(wall_normal.shape[0] if wall_node_state[i] != WALL_IDLE else 0):
            force = wall_node_dashpot_force[i, w]
            if force == 0.0:
                continue
            change = 0.0
            for d in range(2):
                wall_change = wall_velocity[w, d] - wall_displacement_step[w, d] / dt
                change += (velocity[node, d] - contact_velocity_previous[i, d]
                           - wall_change) * wall_normal[w, d]
            work = -force * dt * 0.5 * change
            wall_node_dissipation[i, w, 1] += work
            added += work
        if added != 0.0:  # (most contact nodes have no dashpot at work)
            contact_dissipation[i, 1] += added

