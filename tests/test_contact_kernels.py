"""Narrow-phase contact kernels against slow, plain NumPy versions on random input."""

import numpy as np
import pytest

from fdem_core.contact import (PAIR_SEGMENT_COLUMNS, WALL_HOLDS, WALL_IDLE,
                               _dashpot_mid_step_works, _fill_pair_segments, _segment_contacts,
                               _wall_contacts)

KN, KT = 2e10, 1e10  # alpha E (Pa)
MU, ZETA, DT = 0.4, 0.2, 1e-7


def _segment_kernel(first, last, dt, position, velocity, mass, contact_nodes, node_tributary,
                    node_size, node_body, node_seg_ptr, node_seg, pair_start, pair_seg, seg_nodes,
                    seg_element, element_nodes, seg_body, seg_size, seg_fan_ptr, seg_fan, *rest):
    """``_segment_contacts`` on node- and segment-indexed input, laid out as the model lays it
    out for the kernel (rows per contact node, per pair: ``Simulation._refresh_contact_surfaces``
    and :func:`fdem_core.contact._fill_pair_segments`; the driver's move copies the contact
    nodes' positions and velocities into their rows). The segments' end nodes that are not in
    ``contact_nodes`` get rows after them, without pairs, as in a model, where they are contact
    nodes too."""
    ends = np.concatenate([seg_nodes[pair_seg].ravel(), seg_nodes[node_seg].ravel()])
    extra = np.setdiff1d(np.unique(ends), contact_nodes)
    rows = np.concatenate([contact_nodes, extra]).astype(np.int64)
    contact_index = np.full(len(position), -1, dtype=np.int64)
    contact_index[rows] = np.arange(len(rows))
    pair_start = np.concatenate([pair_start, np.full(len(extra), pair_start[-1])])
    node_seg_ptr = np.concatenate([node_seg_ptr, np.full(len(extra), node_seg_ptr[-1])])
    count = len(pair_seg)
    pair_node = np.repeat(np.arange(len(rows)), np.diff(pair_start))
    pair_segment = np.full((count, PAIR_SEGMENT_COLUMNS), -99, dtype=np.int64)
    pair_seg_size = np.full(count, np.nan)
    _fill_pair_segments(count, pair_node, pair_seg, node_body[rows], contact_index, seg_nodes,
                        seg_element, seg_body, seg_size, pair_segment, pair_seg_size)
    _segment_contacts(first, last, dt, position, position[rows], velocity[rows], mass[rows],
                      node_tributary[rows], node_size[rows], node_seg_ptr,
                      contact_index[seg_nodes[node_seg]], pair_start, pair_seg, pair_segment,
                      pair_seg_size, element_nodes, seg_fan_ptr, seg_fan, *rest)


def _reference_force(gap, gap_rate, slide_rate, ft_old, length, h, mass, mu, half):
    scale = 0.5 if half else 1.0
    kn = scale * KN / h * length
    kt = scale * KT / h * length
    fn_el = -kn * gap
    fn_d = -2 * ZETA * np.sqrt(kn * mass) * gap_rate if gap < 0 else 0.0
    if fn_el + fn_d < 0:
        fn_d = -fn_el
    fn = fn_el + fn_d
    ft = ft_old - kt * slide_rate * DT
    if abs(ft) > mu * fn:
        ft = np.sign(ft) * mu * fn
    energy = 0.5 * kn * gap ** 2 + 0.5 * ft ** 2 / kt
    friction = -0.5 * (ft_old + ft) * slide_rate * DT - 0.5 * (ft ** 2 - ft_old ** 2) / kt
    return fn, ft, energy, friction, -fn_d * gap_rate * DT


def test_wall_contact_matches_reference():
    rng = np.random.default_rng(3)
    n, n_walls = 30, 3
    position = rng.uniform(-1e-4, 1e-4, (n, 2))
    velocity = rng.normal(0, 0.1, (n, 2))
    mass = rng.uniform(1e-4, 1e-3, n)
    tributary = rng.uniform(5e-4, 2e-3, n)
    size = rng.uniform(1e-3, 2e-3, n)
    contact_nodes = np.arange(n, dtype=np.int64)
    angle = rng.uniform(0, 2 * np.pi, n_walls)
    normal = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    point = rng.uniform(-2e-5, 2e-5, (n_walls, 2))
    wall_velocity = rng.normal(0, 0.1, (n_walls, 2))
    friction = np.array([0.0, 0.3, 0.8])
    # history: the tangential force and the length an ongoing contact started with (0: none
    # held, the tributary length applies)
    ft_old = rng.normal(0, 5.0, (n, n_walls))
    held = np.where(rng.random((n, n_walls)) < 0.5, rng.uniform(5e-4, 2e-3, (n, n_walls)), 0.0)
    history = np.stack([ft_old, held], axis=2)
    history_new = np.zeros((n, n_walls, 2))
    force = np.zeros((n, n_walls, 2))
    energy = np.zeros((n, n_walls))
    dissipation = np.zeros((n, n_walls, 2))
    state = np.ones(n, dtype=np.int8)  # every node computed
    _wall_contacts(0, n, DT, position, velocity, mass, contact_nodes, tributary, size, position,
                   np.inf, point, normal, wall_velocity, friction, KN, KT, ZETA, history,
                   history_new, force, energy, dissipation, np.zeros((n, n_walls)), state)
    ft_new = history_new[:, :, 0]
    length = history_new[:, :, 1]
    touching = 0
    for i in range(n):
        for w in range(n_walls):
            nrm = normal[w]
            tan = np.array([-nrm[1], nrm[0]])
            gap = (position[i] - point[w]) @ nrm
            used = held[i, w] if held[i, w] > 0 else tributary[i]
            kt = KT / size[i] * used
            if gap >= 0:
                assert length[i, w] == 0.0
                assert np.all(force[i, w] == 0) and energy[i, w] == 0
                assert np.isclose(dissipation[i, w, 0], 0.5 * ft_old[i, w] ** 2 / kt)
                continue
            touching += 1
            assert length[i, w] == used
            rel = velocity[i] - wall_velocity[w]
            fn, ft, e, fr, dmp = _reference_force(gap, rel @ nrm, rel @ tan, ft_old[i, w],
                                                  used, size[i], mass[i], friction[w],
                                                  half=False)
            np.testing.assert_allclose(force[i, w], fn * nrm + ft * tan, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(ft_new[i, w], ft, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(energy[i, w], e, rtol=1e-12)
            np.testing.assert_allclose(dissipation[i, w], [fr, dmp], rtol=1e-9, atol=1e-18)
    assert 10 < touching < n * n_walls
    assert 0 < np.sum((held > 0) & (length > 0)) < touching  # both kinds of length were used


def test_wall_contact_state_skips_only_nodes_with_nothing_to_compute():
    """Nodes that hold nothing and penetrate no wall are skipped: every result is the same,
    bit for bit, as when every node is computed in every step (and the driver's copy of the
    history skips the idle nodes too); also when the nodes far from every wall where the pair
    list was built (farther than the Verlet margin, having moved less than half of it since)
    are skipped without their current position."""
    rng = np.random.default_rng(8)
    n, n_walls, steps = 40, 2, 60
    normal = np.array([[0.0, 1.0], [1.0, 0.0]])
    point = np.zeros((n_walls, 2))
    # nodes swinging in and out of contact with the walls (y = 0, x = 0), some far off
    start = rng.uniform(-2e-5, 4e-4, (n, 2))
    phase = rng.uniform(0, 2 * np.pi, (n, 2))
    drift = 6e-5 * np.sin(0.4 * np.arange(steps)[:, None, None] + phase)
    velocity = rng.normal(0, 0.1, (n, 2))
    mass = rng.uniform(1e-4, 1e-3, n)
    tributary = rng.uniform(5e-4, 2e-3, n)
    size = rng.uniform(1e-3, 2e-3, n)
    friction = np.array([0.3, 0.6])
    contact_nodes = np.arange(n, dtype=np.int64)
    # the build positions: where the nodes swing about, within half the margin
    margin = 2.0 * np.sqrt(2.0) * 6e-5
    far_at_build = np.all(start @ normal.T - np.sum(point * normal, axis=1) >= margin, axis=1)
    assert 5 < np.count_nonzero(far_at_build) < n - 5
    runs = {}
    for variant in ("every node", "with states", "with build positions"):
        old = np.zeros((n, n_walls, 2))
        new = np.zeros((n, n_walls, 2))
        outputs = (np.zeros((n, n_walls, 2)), np.zeros((n, n_walls)), np.zeros((n, n_walls, 2)),
                   np.zeros((n, n_walls)))
        state = np.ones(n, dtype=np.int8)
        records, idle = [], 0
        for k in range(steps):
            if variant == "every node":
                state[:] = 1
            x = start + drift[k]
            build, limit = (start, margin) if variant == "with build positions" else (x, np.inf)
            _wall_contacts(0, n, DT, x, velocity, mass, contact_nodes, tributary, size, build,
                           limit, point, normal, np.zeros((n_walls, 2)), friction, KN, KT, ZETA,
                           old, new, *outputs, state)
            idle += int(np.count_nonzero(state == 0))
            records.append([a.copy() for a in (new, *outputs)])
            # the driver copies the history of the nodes not idle (before states: every node)
            moved = state != 0 if variant != "every node" else slice(None)
            old[moved] = new[moved]
        runs[variant] = (records, idle)
    (every, _), (carried, idle) = runs["every node"], runs["with states"]
    assert runs["with build positions"][1] == idle
    touching = sum(int(np.count_nonzero(r[0][:, :, 1] > 0)) for r in every)
    released = sum(int(np.count_nonzero((r[0][:, :, 1] == 0) & (r[3][:, :, 0] > 0)))
                   for r in every)
    assert touching > 50 and released > 5 and idle > steps * n // 2  # all three happen
    for a, b, c in zip(every, carried, runs["with build positions"][0], strict=True):
        for x, y, z in zip(a, b, c, strict=True):
            np.testing.assert_array_equal(x, y)
            np.testing.assert_array_equal(x, z)


def test_segment_contact_matches_reference():
    """One slave node against the four edges of a master quad it has entered."""
    rng = np.random.default_rng(11)
    checked = 0
    switched_by_depth = 0  # trials where the depth bound overrules facing alone
    offset_moved = 0  # trials where the contact starts (or goes on) from an offset
    full_depth = 0  # trials where the penalty acts on the whole depth
    for trial in range(200):
        # master quad (nodes 0..3, CCW) and one slave node (4) of another body
        corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * 1e-3
        corners += rng.uniform(-1e-4, 1e-4, corners.shape)
        slave = rng.uniform([0.05e-3, -0.05e-3], [0.95e-3, 0.2e-3])
        position = np.vstack([corners, slave])
        velocity = rng.normal(0, 0.05, (5, 2))
        mass = rng.uniform(1e-4, 1e-3, 5)
        element_nodes = np.array([[0, 1, 2, 3], [4, 4, 4, 4]], dtype=np.int64)
        seg_nodes = np.array([[0, 1], [1, 2], [2, 3], [3, 0]], dtype=np.int64)
        seg_element = np.zeros(4, dtype=np.int64)
        seg_body = np.zeros(4, dtype=np.int64)
        seg_size = np.full(4, 1e-3)
        node_body = np.array([0, 0, 0, 0, 1], dtype=np.int64)
        tributary = np.full(5, 1e-3)
        size = np.full(5, 1e-3)
        contact_nodes = np.array([4], dtype=np.int64)
        pair_start = np.array([0, 4], dtype=np.int64)
        # the slave's own surface: two edges to neighbours 5 and 6 give its outward normal
        direction = rng.uniform(0, 2 * np.pi)
        outward = np.array([np.cos(direction), np.sin(direction)])
        along = np.array([-outward[1], outward[0]])
        position = np.vstack([position, slave - 1e-3 * along, slave + 1e-3 * along])
        velocity = np.vstack([velocity, np.zeros((2, 2))])
        mass = np.append(mass, [1e-3, 1e-3])
        node_body = np.append(node_body, [1, 1])
        tributary = np.append(tributary, [1e-3, 1e-3])
        size = np.append(size, [1e-3, 1e-3])
        seg_nodes = np.vstack([seg_nodes, [[5, 4], [4, 6]]])  # counter-clockwise: outward
        seg_element = np.append(seg_element, [1, 1])
        seg_body = np.append(seg_body, [1, 1])
        seg_size = np.append(seg_size, [1e-3, 1e-3])
        node_seg_ptr = np.array([0, 2], dtype=np.int64)
        node_seg = np.array([4, 5], dtype=np.int64)
        pair_seg = np.arange(4, dtype=np.int64)
        ft_old = np.zeros(4)
        ft_old[rng.integers(4)] = rng.normal(0, 2.0)  # history of the group, on any pair
        # the group's contact length, held on one pair when a contact is ongoing
        held = np.zeros(4)
        held_offset = np.zeros(4)
        if trial % 2:
            on = rng.integers(4)
            held[on] = rng.uniform(5e-4, 2e-3)
            # an initial-penetration offset held with it in a third of those trials
            held_offset[on] = rng.uniform(0.0, 1.5e-4) if trial % 3 == 0 else 0.0
        history = np.stack([ft_old, held, held_offset], axis=1)
        history_new = np.full((4, 3), np.nan)
        force = np.zeros((4, 2))
        xi = np.zeros(4)
        gap = np.zeros(4)
        state = np.zeros(4, dtype=np.int8)
        energy = np.zeros(4)
        dissipation = np.zeros((4, 2))
        _segment_kernel(0, 1, DT, position, velocity, mass, contact_nodes, tributary, size,
                         node_body, node_seg_ptr, node_seg, pair_start, pair_seg, seg_nodes,
                         seg_element,
                         element_nodes, seg_body, seg_size, np.zeros(7, dtype=np.int64),
                         np.zeros(0, dtype=np.int64), KN, KT, MU, ZETA, history,
                         history_new, force, xi, gap, state, energy, dissipation, np.zeros(4))
        length = history_new[:, 1]
        # reference: inside the quad? then the least deeply penetrated edge carries the contact
        gaps, xis, tangents = [], [], []
        for a, b in seg_nodes[:4]:
            t = (position[b] - position[a]) / np.linalg.norm(position[b] - position[a])
            r = slave - position[a]
            gaps.append(r @ np.array([t[1], -t[0]]))
            xis.append(r @ t / np.linalg.norm(position[b] - position[a]))
            tangents.append(t)
        gaps = np.array(gaps)
        inside = np.all(gaps <= 0)
        # inside the quad, every edge within half its size is in contact, whatever the
        # projection (a node near an obtuse corner projects just beyond an edge's end)
        eligible = inside & (gaps > -0.5e-3)
        used = held.sum() if held.sum() > 0 else 1e-3
        if not eligible.any():
            assert not state.any() and np.all(force == 0) and np.all(length == 0)
            continue
        # the entered face most squarely opposed to the slave's outward normal (ties:
        # shallowest), of those no deeper than the contact so far (the depth behind the face
        # that holds the contact length; 0 for a new contact) plus one step's motion and a
        # slack of 1e-3 of the element size; if there is none, of all entered faces
        facing = np.array([np.array([t[1], -t[0]]) @ outward for t in tangents])
        held_depth = max(0.0, -gaps[int(np.argmax(held))]) if held.sum() > 0 else 0.0
        motion = []
        for k, (a, b) in enumerate(seg_nodes[:4]):
            rel = velocity[4] - ((1 - xis[k]) * velocity[a] + xis[k] * velocity[b])
            motion.append(DT * abs(rel @ np.array([tangents[k][1], -tangents[k][0]])))
        allowed = eligible & (-gaps <= held_depth + np.array(motion) + 1e-3 * 1e-3)
        pool = allowed if allowed.any() else eligible
        order = sorted(np.flatnonzero(pool), key=lambda k: (round(facing[k], 9), -gaps[k]))
        chosen = int(order[0])
        # the penalty acts beyond the offset: held (shrunk to the depth if the node backed
        # out), or moved so that the depth goes on from the held one where it jumped by more
        # than one step's motion and the slack (a new contact found deep inside, a face deeper
        # than the held one)
        depth = -gaps[chosen]
        offset = min(held_offset.sum(), depth)
        held_effective = max(0.0, held_depth - held_offset.sum())
        if depth - offset > held_effective + motion[chosen] + 1e-3 * 1e-3:
            offset = depth - held_effective
            offset_moved += 1
        switched_by_depth += int(allowed.any() and order[0] != sorted(
            np.flatnonzero(eligible), key=lambda k: (round(facing[k], 9), -gaps[k]))[0])
        assert state.tolist() == [int(k == chosen) for k in range(4)]
        assert length.tolist() == [used if k == chosen else 0.0 for k in range(4)]
        a, b = seg_nodes[chosen]
        t = tangents[chosen]
        n = np.array([t[1], -t[0]])
        s = xis[chosen]
        rel = velocity[4] - ((1 - s) * velocity[a] + s * velocity[b])
        s_mass = min(1.0, max(0.0, s))  # the dashpot's mass: the share of the nearer end
        master_mass = (1 - s_mass) * mass[a] + s_mass * mass[b]
        m_eff = mass[4] * master_mass / (mass[4] + master_mass)
        fn, ft, e, fr, dmp = _reference_force(offset - depth, rel @ n, rel @ t, ft_old.sum(),
                                              used, 1e-3, m_eff, MU, half=True)
        full_depth += int(offset == 0.0)
        np.testing.assert_allclose(force[chosen], fn * n + ft * t, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(energy[chosen], e, rtol=1e-10)
        np.testing.assert_allclose(dissipation[chosen], [fr, dmp], rtol=1e-8, atol=1e-15)
        np.testing.assert_allclose(history_new[chosen, 0], ft, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(history_new[chosen, 2], offset, rtol=1e-12, atol=1e-18)
        assert np.all(history_new[np.arange(4) != chosen] == 0.0)
        checked += 1
    assert checked > 30
    assert switched_by_depth > 0
    assert 0 < offset_moved < checked and full_depth > 10  # both kinds of contact were met


def _one_node_in_a_square(slave, velocity_slave, outward, held_on=None, held_length=1e-3):
    """Run the segment kernel for one slave node against a fixed unit-mm square master.

    Returns (state, energy) per master face: 0 bottom, 1 right, 2 top, 3 left."""
    h = 1e-3
    along = np.array([-outward[1], outward[0]])
    position = np.vstack([np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * h, slave,
                          slave - h * along, slave + h * along])
    velocity = np.zeros((7, 2))
    velocity[4] = velocity_slave
    mass = np.full(7, 1e-3)
    element_nodes = np.array([[0, 1, 2, 3], [4, 4, 4, 4]], dtype=np.int64)
    seg_nodes = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [5, 4], [4, 6]], dtype=np.int64)
    seg_element = np.array([0, 0, 0, 0, 1, 1], dtype=np.int64)
    seg_body = np.array([0, 0, 0, 0, 1, 1], dtype=np.int64)
    seg_size = np.full(6, h)
    node_body = np.array([0, 0, 0, 0, 1, 1, 1], dtype=np.int64)
    tributary = np.full(7, h)
    size = np.full(7, h)
    history = np.zeros((4, 3))
    if held_on is not None:
        history[held_on, 1] = held_length
    out = dict(new=np.zeros((4, 3)), force=np.zeros((4, 2)), xi=np.zeros(4), gap=np.zeros(4),
               state=np.zeros(4, dtype=np.int8), energy=np.zeros(4),
               dissipation=np.zeros((4, 2)))
    _segment_kernel(0, 1, DT, position, velocity, mass, np.array([4], dtype=np.int64),
                      tributary, size, node_body, np.array([0, 2], dtype=np.int64),
                     np.array([4, 5], dtype=np.int64), np.array([0, 4], dtype=np.int64),
                     np.arange(4, dtype=np.int64), seg_nodes, seg_element, element_nodes,
                     seg_body, seg_size, np.zeros(7, dtype=np.int64), np.zeros(0, dtype=np.int64),
                     KN, KT, 0.0, 0.0, history, out["new"], out["force"],
                     out["xi"], out["gap"], out["state"], out["energy"], out["dissipation"],
                     np.zeros(4))
    return out["state"], out["energy"]


def test_a_node_found_deep_inside_starts_from_an_offset():
    """A node found 0.1 mm inside a face with no contact so far (it went in where no face was a
    contact surface yet: beside a failed CIE, whose faces open to contact only when it is
    released) starts its contact at that depth as its zero: no energy from nothing (before:
    kn g^2 / 2 = 100 J/m here; 589 J/m in one step of a breakable biaxial test at 2 MPa). The
    penalty then acts on the penetration beyond the offset, and the offset shrinks as the node
    backs out, so that later the contact is an ordinary one."""
    h = 1e-3
    kn = 0.5 * KN / h * 1e-3
    deep = np.array([0.5 * h, h - 1e-4])  # 0.1 mm below the top face, facing it
    state, energy, new = _square_history(deep, history_row=None)
    assert state.tolist() == [0, 0, 1, 0] and energy.sum() == 0.0
    assert new[2, 2] == pytest.approx(1e-4, rel=1e-12)
    # pushed 1 um further in: the penalty acts on that 1 um
    deeper = deep - [0.0, 1e-6]
    state, energy, new = _square_history(deeper, history_row=(2, new[2]))
    assert energy.sum() == pytest.approx(0.5 * kn * 1e-6 ** 2, rel=1e-6)
    assert new[2, 2] == pytest.approx(1e-4, rel=1e-12)
    # backed out to 0.05 mm: no force, and the offset is the depth now
    out = deep + [0.0, 0.5e-4]
    state, energy, new = _square_history(out, history_row=(2, new[2]))
    assert state.tolist() == [0, 0, 1, 0] and energy.sum() == 0.0
    assert new[2, 2] == pytest.approx(0.5e-4, rel=1e-9)
    # a shallow new contact (within one step's motion and the slack) has no offset
    shallow = np.array([0.5 * h, h - 0.5e-6])
    state, energy, new = _square_history(shallow, history_row=None)
    assert new[2, 2] == 0.0
    assert energy.sum() == pytest.approx(0.5 * kn * 0.5e-6 ** 2, rel=1e-6)


def _square_kernel(position, history, out, friction=0.0, damping=0.0):
    """Segment kernel for slave node 4 (its surface: segments 4 and 5, to nodes 5 and 6)
    against the four faces of the unit-mm square of nodes 0-3, at rest; fills ``out``."""
    h = 1e-3
    _segment_kernel(0, 1, DT, position, np.zeros((7, 2)), np.full(7, 1e-3),
                     np.array([4], dtype=np.int64), np.full(7, h), np.full(7, h),
                     np.array([0, 0, 0, 0, 1, 1, 1], dtype=np.int64),
                     np.array([0, 2], dtype=np.int64), np.array([4, 5], dtype=np.int64),
                     np.array([0, 4], dtype=np.int64), np.arange(4, dtype=np.int64),
                     np.array([[0, 1], [1, 2], [2, 3], [3, 0], [5, 4], [4, 6]], dtype=np.int64),
                     np.array([0, 0, 0, 0, 1, 1], dtype=np.int64),
                     np.array([[0, 1, 2, 3], [4, 4, 4, 4]], dtype=np.int64),
                     np.array([0, 0, 0, 0, 1, 1], dtype=np.int64), np.full(6, h),
                     np.zeros(7, dtype=np.int64), np.zeros(0, dtype=np.int64), KN, KT,
                     friction, damping, history, out["new"], out["force"], out["xi"],
                     out["gap"], out["state"], out["energy"], out["dissipation"],
                     out["dashpot"])


def _square_history(slave, history_row):
    """The square of :func:`_one_node_in_a_square` with a full history row (pair, values) for
    the pair that held the contact; returns (state, energy, new history)."""
    h = 1e-3
    outward = np.array([0.0, -1.0])
    along = np.array([-outward[1], outward[0]])
    position = np.vstack([np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * h, slave,
                          slave - h * along, slave + h * along])
    history = np.zeros((4, 3))
    if history_row is not None:
        history[history_row[0]] = history_row[1]
    out = dict(new=np.zeros((4, 3)), force=np.zeros((4, 2)), xi=np.zeros(4), gap=np.zeros(4),
               state=np.zeros(4, dtype=np.int8), energy=np.zeros(4),
               dissipation=np.zeros((4, 2)), dashpot=np.zeros(4))
    _square_kernel(position, history, out)
    return out["state"], out["energy"], out["new"]


def test_a_node_near_but_outside_a_surface_writes_zeros_or_releases_its_history():
    """A candidate node outside the master (most candidates, most steps) gets zero forces,
    energies and history over whatever the outputs held; a tangential force it still held is
    released as friction dissipation, ``ft^2 / (2 kt)``, on its group's first pair."""
    h = 1e-3
    kt = 0.5 * KT / h * 1e-3
    outside = np.array([0.5 * h, h + 2e-5])  # 20 um above the top face, facing it
    for history_row, released in ((None, 0.0), ((2, [0.0, 1e-3, 0.0]), 0.0),
                                  ((2, [3.0, 1e-3, 0.0]), 0.5 * 3.0 ** 2 / kt)):
        history = np.zeros((4, 3))
        if history_row is not None:
            history[history_row[0]] = history_row[1]
        out = dict(new=np.full((4, 3), np.nan), force=np.full((4, 2), np.nan),
                   xi=np.zeros(4), gap=np.zeros(4), state=np.full(4, 7, dtype=np.int8),
                   energy=np.full(4, np.nan), dissipation=np.full((4, 2), np.nan),
                   dashpot=np.full(4, np.nan))
        _square_kernel(np.vstack([np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * h,
                                  outside, outside - [h, 0.0], outside + [h, 0.0]]),
                       history, out, friction=MU, damping=ZETA)
        assert out["gap"][2] == pytest.approx(2e-5, rel=1e-9)  # the geometry was computed
        assert out["state"].tolist() == [0, 0, 0, 0]
        for name in ("new", "force", "energy", "dashpot"):
            np.testing.assert_array_equal(out[name], 0.0)
        np.testing.assert_array_equal(out["dissipation"][:, 1], 0.0)
        # the group (body 0) starts at pair 0: the release is booked there
        assert out["dissipation"][0, 0] == pytest.approx(released, rel=1e-12)
        np.testing.assert_array_equal(out["dissipation"][1:, 0], 0.0)


def test_a_node_entering_beside_a_corner_takes_the_face_it_crossed():
    """A slave node whose own surface faces the master's top face slides in through the right
    face, 0.15 mm below the top face's line (as a node of one Voronoi grain slides under the
    corner of another that already presses into its face). The contact must start at the face
    it crossed, at zero depth: taking the top face, which faces it best, would start the
    contact 0.15 mm deep and create kn g^2 / 2 = 112 J/m from nothing (measured in a
    consolidation before the fix: +130 J/m in one step)."""
    h = 1e-3
    speed = 0.05  # m/s, leftwards: one step covers 5e-9 m
    slave = np.array([h - 0.5 * speed * DT, 0.85 * h])  # crossed the right face this step
    state, energy = _one_node_in_a_square(slave, [-speed, 0.0], outward=np.array([0.0, -1.0]))
    kn = 0.5 * KN / h * 1e-3
    assert state.tolist() == [0, 1, 0, 0]
    assert energy.sum() == pytest.approx(0.5 * kn * (0.5 * speed * DT) ** 2, rel=1e-6)
    # deeper in through the right face, the ongoing contact stays on it
    deeper = np.array([h - 2e-6, 0.85 * h])
    state, energy = _one_node_in_a_square(deeper, [-speed, 0.0],
                                          outward=np.array([0.0, -1.0]), held_on=1)
    assert state.tolist() == [0, 1, 0, 0]
    assert energy.sum() == pytest.approx(0.5 * kn * 2e-6 ** 2, rel=1e-9)
    # found deep inside with no history (no face was crossed): facing alone decides
    state, _ = _one_node_in_a_square(deeper, [0.0, 0.0], outward=np.array([0.0, -1.0]))
    assert state.tolist() == [0, 0, 1, 0]


def test_a_node_entering_at_a_corner_takes_the_face_it_faces():
    """Entering at a corner through both faces at once (both within a step's motion), the
    face opposed to the node's outward normal carries the contact, not the side face."""
    h = 1e-3
    speed = 0.05
    slave = np.array([h - 1e-9, h - 0.5 * speed * DT])  # just inside the top-right corner
    state, _ = _one_node_in_a_square(slave, [0.0, -speed], outward=np.array([0.0, -1.0]))
    assert state.tolist() == [0, 0, 1, 0]


def test_dashpot_work_is_completed_at_the_mean_velocity():
    """After the velocity update the dashpot of each active pair and wall contact is booked
    with the mean of the relative normal velocities before and after the step:
    ``-f dt (r_old + r_new) / 2`` in all, of which the contact kernel booked ``-f dt r_old``."""
    rng = np.random.default_rng(5)
    position = np.array([[0.0, 0.0], [1e-3, 0.0], [0.4e-3, -1e-7]])  # segment 0-1, slave 2
    before = rng.normal(0, 0.1, (3, 2))
    after = rng.normal(0, 0.1, (3, 2))
    # the pair's segment: ends 0 and 1 (contact-node rows 1 and 2), element 0, master body 1
    pair_segment = np.array([[0, 1, 0, 1, 1, 2]], dtype=np.int64)
    xi, force = 0.4, 3.7
    normal = np.array([0.0, -1.0])  # (ty, -tx) of a segment along +x
    wall_normal = np.array([[0.0, 1.0]])
    wall_before, wall_after = np.array([[0.0, 0.02]]), np.array([[0.0, -0.03]])
    dissipation = np.full((1, 2), 0.25)
    wall_dissipation = np.full((3, 1, 2), 0.5)  # one row per contact node
    node_dissipation = np.full((3, 2), 0.125)  # contact-node rows
    # contact nodes: the slave (worked on here), then the segment's ends; v[n-1/2] of each in
    # contact-node order
    contact_nodes = np.array([2, 0, 1], dtype=np.int64)
    _dashpot_mid_step_works(
        0, 1, DT, position, after, before[contact_nodes], contact_nodes,
        np.array([0, 1, 1, 1], dtype=np.int64), pair_segment, np.array([xi]),
        np.array([1], dtype=np.int8), np.array([force]), dissipation,
        wall_normal, wall_after, wall_before * DT, np.array([[2 * force], [0.0], [0.0]]),
        wall_dissipation,
        np.array([WALL_HOLDS, WALL_IDLE, WALL_IDLE], dtype=np.int8), node_dissipation)
    added = node_dissipation[0, 1] - 0.125  # the slave's row

    def rate(v):
        return (v[2] - ((1 - xi) * v[0] + xi * v[1])) @ normal

    pair_part = -force * DT * 0.5 * (rate(after) - rate(before))
    wall_part = -2 * force * DT * 0.5 * ((after[2] - wall_after[0]) @ wall_normal[0]
                                         - (before[2] - wall_before[0]) @ wall_normal[0])
    assert dissipation[0, 1] == pytest.approx(0.25 + pair_part, rel=1e-12)
    assert wall_dissipation[0, 0, 1] == pytest.approx(0.5 + wall_part, rel=1e-12)
    assert added == pytest.approx(pair_part + wall_part, rel=1e-12)
    assert dissipation[0, 0] == 0.25 and wall_dissipation[0, 0, 0] == 0.5  # friction untouched
    # only the slave node's damping column is added to
    assert node_dissipation[0, 0] == 0.125
    np.testing.assert_array_equal(node_dissipation[1:], 0.125)



def _node_under_a_joint(master, elements, slave, fans, held_on=None):
    """Run the segment kernel for one slave node (a node of body 1, outward normal -y)
    against the two top faces of a master body 0 that meet at the joint (0, 0): face 0 from
    node 1 to node 0 (element 0), face 1 from node 2 to node 1 (element 1).

    ``held_on``: the pair that carried the contact in the previous step (contact length h, no
    offset), as for a node that went in over several steps; None for a node found there.
    Returns the kernel's per-pair state, xi, energy and force."""
    h = 1e-3
    outward = np.array([0.0, -1.0])
    along = np.array([-outward[1], outward[0]])
    position = np.vstack([master * h, slave, slave - h * along, slave + h * along])
    k = len(master)
    n = len(position)
    element_nodes = np.array(elements + [[k, k, k, k]], dtype=np.int64)
    seg_nodes = np.array([[1, 0], [2, 1], [k + 1, k], [k, k + 2]], dtype=np.int64)
    slave_element = len(elements)
    seg_element = np.array([0, 1, slave_element, slave_element], dtype=np.int64)
    seg_body = np.array([0, 0, 1, 1], dtype=np.int64)
    node_body = np.array([0] * k + [1, 1, 1], dtype=np.int64)
    fan_ptr = np.array([0, len(fans[0]), len(fans[0]) + len(fans[1])] + [
        len(fans[0]) + len(fans[1])] * 2, dtype=np.int64)
    fan = np.array(fans[0] + fans[1], dtype=np.int64)
    history = np.zeros((2, 3))
    if held_on is not None:
        history[held_on, 1] = h
    out = dict(new=np.zeros((2, 3)), force=np.zeros((2, 2)), xi=np.zeros(2), gap=np.zeros(2),
               state=np.zeros(2, dtype=np.int8), energy=np.zeros(2),
               dissipation=np.zeros((2, 2)))
    _segment_kernel(0, 1, DT, position, np.zeros((n, 2)), np.full(n, 1e-3),
                     np.array([k], dtype=np.int64), np.full(n, h), np.full(n, h), node_body,
                     np.array([0, 2], dtype=np.int64), np.array([2, 3], dtype=np.int64),
                     np.array([0, 2], dtype=np.int64), np.arange(2, dtype=np.int64), seg_nodes,
                     seg_element, element_nodes, seg_body, np.full(4, h), fan_ptr, fan, KN, KT,
                     0.0, 0.0, history, out["new"], out["force"], out["xi"],
                     out["gap"], out["state"], out["energy"], out["dissipation"], np.zeros(2))
    return out


def test_a_node_in_the_wedge_beyond_a_face_end_is_in_contact():
    """A master body of two quads whose common interior edge meets the flat top surface at a
    slant: beneath the joint, a wedge of the left quad lies beyond the end of its own top face
    (it projects onto the right quad's face, but is not inside that quad). A slave node there
    is inside the master and must be pushed out by the face of the quad it is in, with the
    energy of its depth, ``kn g^2 / 2``. Before the fix it projected onto no face of the quad
    it was in and felt nothing: in a biaxial test at sigma_3 = 2 MPa a node went 7.5e-5 m deep
    unresisted and, the step its projection crossed back onto its face, met the full force
    (+31 J/m from nothing, then lost again)."""
    h = 1e-3
    # left quad [3, 4, 1, 0] and right quad [4, 5, 2, 1], counter-clockwise; the interior
    # edge runs from the joint (0, 0) down to (0.4 h, -h)
    master = np.array([[-1, 0], [0, 0], [1, 0], [-1, -1], [0.4, -1], [1, -1]], float)
    depth = 0.05 * h
    slave = np.array([0.01 * h, -depth])  # the edge is at x = 0.02 h there: inside the left quad
    out = _node_under_a_joint(master, [[3, 4, 1, 0], [4, 5, 2, 1]], slave, ([], []), held_on=0)
    kn = 0.5 * KN / h * h  # half penalty (two-pass) per unit length, times the tributary h
    assert out["state"].tolist() == [1, 0]
    assert out["xi"][0] == pytest.approx(-0.01)  # just beyond the face's end
    assert out["energy"][0] == pytest.approx(0.5 * kn * depth ** 2, rel=1e-9)
    np.testing.assert_allclose(out["force"][0], [0.0, kn * depth], rtol=1e-9, atol=1e-12 * kn)


def test_a_node_in_the_middle_element_of_a_vertex_fan_is_in_contact():
    """Three quads of the master share the surface vertex (0, 0); the middle one touches the
    surface only there. A slave node inside it, under the right quad's face (xi = 0.98) but not
    inside the right quad, is inside the master and must be pushed out by that face. Before the
    fix it felt nothing until it came under a face of the quad it was in: in a biaxial test at
    sigma_3 = 2 MPa a node went 1.7e-4 m deep and created 190 J/m in one step."""
    h = 1e-3
    master = np.array([[-1, 0], [0, 0], [1, 0], [-1, -1], [-0.3, -0.5], [0, -1], [0.3, -0.5],
                       [1, -1]], float)
    left, right, middle = [3, 4, 1, 0], [6, 7, 2, 1], [1, 4, 5, 6]
    depth = 0.1 * h
    slave = np.array([0.02 * h, -depth])  # the middle quad spans x in [-0.06 h, 0.06 h] there
    out = _node_under_a_joint(master, [left, right, middle], slave, ([2], [2]), held_on=1)
    kn = 0.5 * KN / h * h
    assert out["state"].tolist() == [0, 1]
    assert out["xi"][1] == pytest.approx(0.98)
    assert out["energy"][1] == pytest.approx(0.5 * kn * depth ** 2, rel=1e-9)
    np.testing.assert_allclose(out["force"][1], [0.0, kn * depth], rtol=1e-9, atol=1e-12 * kn)
    # the same node under the face of a body without the fan (no element there) is outside
    out = _node_under_a_joint(master, [left, right, middle], slave, ([], []))
    assert out["state"].tolist() == [0, 0]



def test_segment_fans_hold_the_elements_without_a_surface_face():
    """The fan of the kernel test above, from a mesh: the surface vertex (0, 0) is shared by
    three quads, the middle one interior (two quads below it close the body). Both top faces
    get the middle quad; the side quads, which have faces on the surface, are in no fan."""
    from fdem_core.mesh import make_mesh
    from fdem_core.simulation import _segment_fans
    nodes = np.array([[-1, 0], [0, 0], [1, 0], [-1, -1], [-0.3, -0.5], [0, -1], [0.3, -0.5],
                      [1, -1], [0, -2]], float) * 1e-3
    quads = np.array([[3, 4, 1, 0], [6, 7, 2, 1], [1, 4, 5, 6], [3, 8, 5, 4], [8, 7, 6, 5]],
                     dtype=np.int64)
    mesh = make_mesh(nodes, quads)
    seg_nodes = np.array([[1, 0], [2, 1], [0, 3], [3, 8]], dtype=np.int64)
    ptr, fan = _segment_fans(mesh, seg_nodes, np.array([0, 1, 0, 3], dtype=np.int64))
    assert [fan[ptr[s]:ptr[s + 1]].tolist() for s in range(4)] == [[2], [2], [], []]
