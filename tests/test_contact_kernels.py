"""Narrow-phase contact kernels against slow, plain NumPy versions on random input."""

import numpy as np

from fdem_core.contact import _segment_contact, _wall_contact

KN, KT = 2e10, 1e10  # alpha E (Pa)
MU, ZETA, DT = 0.4, 0.2, 1e-7


def _reference_force(gap, gap_rate, slide_rate, ft_old, length, h, mass, mu, half):
    scale = 0.5 if half else 1.0
    kn = scale * KN / h * length
    kt = scale * KT / h * length
    fn_el = -kn * gap
    fn_d = -2 * ZETA * np.sqrt(kn * mass) * gap_rate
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
    for i in range(n):
        _wall_contact(i, DT, position, velocity, mass, contact_nodes, tributary, size, point,
                      normal, wall_velocity, friction, KN, KT, ZETA, history, history_new,
                      force, energy, dissipation)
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


def test_segment_contact_matches_reference():
    """One slave node against the four edges of a master quad it has entered."""
    rng = np.random.default_rng(11)
    checked = 0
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
        if trial % 2:
            held[rng.integers(4)] = rng.uniform(5e-4, 2e-3)
        history = np.stack([ft_old, held], axis=1)
        history_new = np.full((4, 2), np.nan)
        force = np.zeros((4, 2))
        xi = np.zeros(4)
        gap = np.zeros(4)
        state = np.zeros(4, dtype=np.int8)
        energy = np.zeros(4)
        dissipation = np.zeros((4, 2))
        _segment_contact(0, DT, position, velocity, mass, contact_nodes, tributary, size,
                         node_body, node_seg_ptr, node_seg, pair_start, pair_seg, seg_nodes,
                         seg_element,
                         element_nodes, seg_body, seg_size, KN, KT, MU, ZETA, history,
                         history_new, force, xi, gap, state, energy, dissipation)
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
        eligible = inside & (gaps > -0.5e-3) & (np.array(xis) >= 0) & (np.array(xis) <= 1)
        used = held.sum() if held.sum() > 0 else 1e-3
        if not eligible.any():
            assert not state.any() and np.all(force == 0) and np.all(length == 0)
            continue
        # the entered face most squarely opposed to the slave's outward normal (ties: shallowest)
        facing = np.array([np.array([t[1], -t[0]]) @ outward for t in tangents])
        order = sorted(np.flatnonzero(eligible), key=lambda k: (round(facing[k], 9), -gaps[k]))
        chosen = int(order[0])
        assert state.tolist() == [int(k == chosen) for k in range(4)]
        assert length.tolist() == [used if k == chosen else 0.0 for k in range(4)]
        a, b = seg_nodes[chosen]
        t = tangents[chosen]
        n = np.array([t[1], -t[0]])
        s = xis[chosen]
        rel = velocity[4] - ((1 - s) * velocity[a] + s * velocity[b])
        master_mass = (1 - s) * mass[a] + s * mass[b]
        m_eff = mass[4] * master_mass / (mass[4] + master_mass)
        fn, ft, e, fr, dmp = _reference_force(gaps[chosen], rel @ n, rel @ t, ft_old.sum(),
                                              used, 1e-3, m_eff, MU, half=True)
        np.testing.assert_allclose(force[chosen], fn * n + ft * t, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(energy[chosen], e, rtol=1e-10)
        np.testing.assert_allclose(dissipation[chosen], [fr, dmp], rtol=1e-8, atol=1e-15)
        np.testing.assert_allclose(history_new[chosen, 0], ft, rtol=1e-10, atol=1e-12)
        assert np.all(history_new[np.arange(4) != chosen] == 0.0)
        checked += 1
    assert checked > 30
