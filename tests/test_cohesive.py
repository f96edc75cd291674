"""Tests of the cohesive interface element against theory and a NumPy reference."""

import math

import numba
import numpy as np
import pytest
from numba import njit, prange

from fdem_core.cohesive import (
    CohesiveLaw,
    CohesiveState,
    _cie_forces,
    cohesive_forces,
    penalty_stiffness,
    traction_separation_path,
)

E, NU, H, BETA = 1e10, 0.2, 2e-3, 20.0
T, C, PHI, GI, GII = 5e6, 15e6, 30.0, 20.0, 100.0
MU = 0.5
TAN_PHI = math.tan(math.radians(PHI))
KN0 = BETA * E / H
KS0 = BETA * E / (2.0 * (1.0 + NU)) / H


def make_law(**overrides):
    values = dict(tensile_strength=T, cohesion=C, friction_angle_deg=PHI, fracture_energy_1=GI,
                  fracture_energy_2=GII, mixed_law="bk", mixed_exponent=2.0, friction=MU)
    values.update(overrides)
    return CohesiveLaw(**values)


def ramp(start, end, n_steps):
    """``n_steps`` points from just after ``start`` to ``end`` (start excluded)."""
    return np.linspace(start, end, n_steps + 1)[1:]


def path_from(dn, ds):
    """(k, 2) separation path from a normal and a shear history (either may be a scalar)."""
    return np.column_stack(np.broadcast_arrays(np.asarray(dn, float), np.asarray(ds, float)))


def test_penalty_stiffness():
    kn0, ks0 = penalty_stiffness(E, NU, H, BETA)
    assert kn0 == pytest.approx(1e14, rel=1e-14)
    assert ks0 == pytest.approx(20 * 1e10 / 2.4 / 2e-3, rel=1e-14)
    kn, ks = penalty_stiffness(E, NU, np.array([1e-3, 4e-3]), BETA)
    np.testing.assert_allclose(kn, [2e14, 5e13], rtol=1e-14)
    np.testing.assert_allclose(ks / kn, 1 / 2.4, rtol=1e-14)
    with pytest.raises(ValueError, match="poisson_ratio"):
        penalty_stiffness(E, 0.5, H, BETA)


def test_pure_mode_one():
    dmf = 2 * GI / T
    dn = ramp(0.0, 1.1 * dmf, 2000)
    result = traction_separation_path(path_from(dn, 0.0), KN0, KS0, make_law(), full_output=True)
    tn = result.traction[:, 0]
    assert tn.max() == pytest.approx(T, rel=1e-2)
    assert tn.max() <= T * (1 + 1e-12)  # the onset is located inside the step: no overshoot
    assert result.fracture_energy[-1] == pytest.approx(GI, rel=2e-2)
    assert result.fracture_energy[-1] == pytest.approx(GI, rel=1e-9)  # exact integration
    assert result.initiation_mode == 1
    assert result.damage[-1] == 1.0 and tn[-1] == 0.0
    np.testing.assert_array_equal(result.traction[:, 1], 0.0)
    # no Coulomb part in tension: only the trapezoid error of the work is left over
    assert abs(result.friction_energy[-1]) < 1e-4 * GI
    # the softening branch is the straight line from (dm0, T) to (dmf, 0)
    soft = (dn > T / KN0) & (dn < dmf)
    np.testing.assert_allclose(tn[soft], T * (dmf - dn[soft]) / (dmf - T / KN0), rtol=1e-9)


def test_pure_mode_two():
    dmf = 2 * GII / C
    ds = ramp(0.0, -1.1 * dmf, 2000)  # negative slip: the law is symmetric in ds
    result = traction_separation_path(path_from(0.0, ds), KN0, KS0, make_law(), full_output=True)
    ts = result.traction[:, 1]
    assert np.abs(ts).max() == pytest.approx(C, rel=1e-2)
    assert result.fracture_energy[-1] == pytest.approx(GII, rel=2e-2)
    assert result.initiation_mode == 2
    assert result.damage[-1] == 1.0 and ts[-1] == 0.0
    np.testing.assert_array_equal(result.traction[:, 0], 0.0)


@pytest.mark.parametrize("mixed_law, exponent", [("bk", 2.0), ("bk", 1.45), ("power", 2.0),
                                                 ("power", 1.0)])
def test_proportional_mixed_mode(mixed_law, exponent):
    ratio = math.sqrt(KN0 / KS0)  # ks0 ds^2 = kn0 dn^2, so B = 1/2
    b = 0.5
    if mixed_law == "bk":
        toughness = GI + (GII - GI) * b ** exponent
    else:
        toughness = (((1 - b) / GI) ** exponent + (b / GII) ** exponent) ** (-1 / exponent)
    law = make_law(mixed_law=mixed_law, mixed_exponent=exponent)
    dn = ramp(0.0, 1.2 * toughness / (T / 2), 2000)  # beyond dmf = 2 Gc / teff0 >= 2 Gc / (2 T)
    result = traction_separation_path(path_from(dn, ratio * dn), KN0, KS0, law, full_output=True)
    assert result.damage[-1] == 1.0
    assert result.initiation_mode == 1  # kn0 dn reaches T long before the shear criterion
    assert result.fracture_energy[-1] == pytest.approx(toughness, rel=2e-2)


@pytest.mark.parametrize("axis", [0, 1])
def test_unload_reload_follows_secant(axis):
    strength, stiffness, toughness = (T, KN0, GI) if axis == 0 else (C, KS0, GII)
    dm0, dmf = strength / stiffness, 2 * toughness / strength
    peak = 0.3 * dmf
    if axis == 0:
        segments = [ramp(0, peak, 400), ramp(peak, 0.0, 200), ramp(0.0, -2 * dm0, 200),
                    ramp(-2 * dm0, 0.5 * peak, 100), ramp(0.5 * peak, 1.1 * dmf, 800)]
    else:  # reverse the slip to -0.8 peak: |ds| stays below dm_max
        segments = [ramp(0, peak, 400), ramp(peak, 0.0, 200), ramp(0.0, -0.8 * peak, 200),
                    ramp(-0.8 * peak, 0.5 * peak, 100), ramp(0.5 * peak, 1.1 * dmf, 800)]
    delta = np.concatenate(segments)
    path = np.zeros((delta.size, 2))
    path[:, axis] = delta
    traction, damage, fracture = traction_separation_path(path, KN0, KS0, make_law())
    t = traction[:, axis]
    assert np.all(np.diff(damage) >= 0.0)
    i_peak = 399
    damage_peak = dmf * (peak - dm0) / (peak * (dmf - dm0))
    assert damage[i_peak] == pytest.approx(damage_peak, rel=1e-9)
    back = slice(i_peak + 1, i_peak + 200 + 200 + 100 + 1)  # unload, reverse, reload to 0.5 peak
    d_back, t_back = delta[back], t[back]
    np.testing.assert_array_equal(damage[back], damage[i_peak])
    opening = d_back > 0 if axis == 0 else d_back != 0
    np.testing.assert_allclose(t_back[opening] / d_back[opening], (1 - damage_peak) * stiffness,
                               rtol=1e-12)
    assert t[i_peak + 200] == 0.0 and delta[i_peak + 200] == 0.0
    if axis == 0:  # no normal damage in compression
        closed = d_back < 0
        np.testing.assert_allclose(t_back[closed], stiffness * d_back[closed], rtol=1e-12)
    # fracture energy waits on the unloading branch, then the total is still the toughness
    np.testing.assert_array_equal(fracture[back], fracture[i_peak])
    assert fracture[-1] == pytest.approx(toughness, rel=1e-9)


def test_shear_under_compression_turns_frictional():
    sigma_n = 5e6
    tau_peak = C + sigma_n * TAN_PHI
    dmf = 2 * GII / tau_peak
    ds = ramp(0.0, 1.5 * dmf, 3000)
    dn = -sigma_n / KN0
    result = traction_separation_path(path_from(dn, ds), KN0, KS0, make_law(), full_output=True)
    tn, ts = result.traction[:, 0], result.traction[:, 1]
    np.testing.assert_allclose(tn, -sigma_n, rtol=1e-12)
    i_peak = int(np.argmax(ts))
    assert ts[i_peak] == pytest.approx(tau_peak, rel=2e-2)
    assert result.initiation_mode == 2
    step_stiffness = KS0 * (ds[1] - ds[0])
    descent = np.diff(ts[i_peak:])
    assert np.all(descent <= 1e-9 * tau_peak)  # monotonic descent
    assert np.abs(descent).max() <= step_stiffness * (1 + 1e-9)  # never drops faster than elastic
    assert np.abs(descent).max() <= 0.02 * tau_peak
    failed = result.damage >= 1.0
    assert failed.sum() > 500  # it keeps sliding long after failure
    np.testing.assert_allclose(ts[failed], MU * sigma_n, rtol=1e-12)
    # while softening the traction lies on (1 - f) (c + sigma tan phi) + f mu sigma, with f the
    # fraction of the softening branch travelled (linear in the slip)
    soft = (result.damage > 0) & ~failed
    fraction = (ds[soft] - tau_peak / KS0) / (dmf - tau_peak / KS0)
    expected = (1 - fraction) * tau_peak + fraction * MU * sigma_n
    np.testing.assert_allclose(ts[soft], expected, rtol=1e-9, atol=1e-9 * tau_peak)
    # the interface dissipates GII in fracture, and the friction work is never negative
    assert result.fracture_energy[-1] == pytest.approx(GII, rel=1e-6)
    # (the onset step alone carries a trapezoidal-rule error of about 1e-6 GII: a kink inside it)
    assert np.all(np.diff(result.friction_energy) >= -1e-5 * GII)
    slide_after_failure = ds[-1] - ds[np.flatnonzero(failed)[0]]
    assert result.friction_energy[-1] >= MU * sigma_n * slide_after_failure * (1 - 1e-6)


def test_brittle_point_fails_at_once():
    law = make_law(fracture_energy_1=1e-3)  # dmf = 2 GI / T = 4e-10 m < dm0 = 5e-8 m
    dm0 = T / KN0
    dn = ramp(0.0, 2 * dm0, 200)
    result = traction_separation_path(path_from(dn, 0.0), KN0, KS0, law, full_output=True)
    k = result.initiation_index
    assert result.initiation_mode == 1 and k > 0
    assert result.damage[k - 1] == 0.0 and result.damage[k] == 1.0
    assert np.all(result.traction[k:, 0] == 0.0)
    elastic_at_failure = 0.5 * KN0 * dn[k] ** 2
    assert result.fracture_energy[-1] == pytest.approx(elastic_at_failure, rel=1e-12)
    assert result.fracture_energy[-1] == pytest.approx(0.5 * T ** 2 / KN0, rel=0.03)


def test_configuration_check_refuses_weak_mohr_coulomb_line():
    limit = C / TAN_PHI
    for strength in (limit, 1.01 * limit, 40e6):
        with pytest.raises(ValueError, match=r"cohesive\.tensile_strength"):
            make_law(tensile_strength=strength)
    assert make_law(tensile_strength=0.99 * limit).tensile_strength == 0.99 * limit
    with pytest.raises(ValueError, match=r"cohesive\.friction_angle"):
        make_law(friction_angle_deg=90.0)
    with pytest.raises(ValueError, match=r"cohesive\.fracture_energy_mode_1"):
        make_law(fracture_energy_1=0.0)
    with pytest.raises(ValueError, match=r"cohesive\.mixed_mode\.law"):
        make_law(mixed_law="linear")
    with pytest.raises(TypeError, match=r"cohesive\.cohesion"):
        make_law(cohesion="15e6")


# --------------------------------------------------------------------------------------------
# Whole elements
# --------------------------------------------------------------------------------------------


def single_cie(length=2e-3):
    """One CIE on the x axis; face A is a0=(0,0) -> a1=(L,0), n = (0, -1) points into B."""
    position = np.array([[0.0, 0.0], [length, 0.0], [length, 0.0], [0.0, 0.0]])
    return position, np.array([[0, 1, 2, 3]]), np.array([length / 2])


def rotation(angle):
    return np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])


def test_rigid_rotation_gives_no_opening_and_no_force():
    reference, nodes, weight = single_cie()
    law = make_law(damping_beta=1e-6)
    pivot = np.array([-1e-3, 2e-3])
    omega = 50.0  # rad/s
    closed, opened = CohesiveState.empty(1), CohesiveState.empty(1)
    # the opened copy carries a fixed elastic separation, local (dn, ds) = (0.4 dm0, 0.2 c/ks0)
    local = np.array([0.4 * T / KN0, 0.2 * C / KS0])
    offset = local[0] * np.array([0.0, -1.0]) + local[1] * np.array([1.0, 0.0])
    reference_open = reference.copy()
    reference_open[2:] += offset
    force_open_0 = None
    for i, angle in enumerate(np.linspace(0.0, math.pi / 2, 19)):
        rot = rotation(angle)
        x = pivot + (reference - pivot) @ rot.T
        v = omega * (x - pivot) @ np.array([[0.0, 1.0], [-1.0, 0.0]])  # omega x r
        f = cohesive_forces(x, v, nodes, weight, KN0, KS0, law, closed, i)
        np.testing.assert_array_equal(f, 0.0)
        np.testing.assert_array_equal(closed.point_separation, 0.0)
        x_open = pivot + (reference_open - pivot) @ rot.T
        f_open = cohesive_forces(x_open, np.zeros_like(x_open), nodes, weight, KN0, KS0, law,
                                 opened, i)
        np.testing.assert_allclose(opened.point_separation[0], [local, local], rtol=1e-9)
        if force_open_0 is None:
            force_open_0 = f_open[0]
            assert np.abs(force_open_0).max() > 0
        np.testing.assert_allclose(f_open[0], force_open_0 @ rot.T, rtol=0,
                                   atol=1e-9 * np.abs(force_open_0).max())
    assert opened.cie_fracture_energy[0] == 0.0
    assert abs(opened.cie_friction_energy[0]) < 1e-9 * opened.cie_elastic_energy[0]
    np.testing.assert_array_equal(opened.point_damage, 0.0)


def random_elastic_mesh(rng, n_cie):
    """Independent CIEs with random orientation, size and small elastic separations."""
    angle = rng.uniform(0, 2 * math.pi, n_cie)
    length = rng.uniform(1e-3, 3e-3, n_cie)
    a0 = rng.uniform(0, 0.1, (n_cie, 2))
    a1 = a0 + length[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    a1 += rng.uniform(-0.05, 0.05, (n_cie, 2)) * length[:, None]  # faces not quite straight
    scale = 0.3 * T / KN0
    b0 = a0 + rng.uniform(-scale, scale, (n_cie, 2))
    b1 = a1 + rng.uniform(-scale, scale, (n_cie, 2))
    position = np.concatenate([a0, a1, b1, b0])
    nodes = np.arange(4 * n_cie).reshape(4, n_cie).T.copy()
    velocity = rng.normal(0.0, 1.0, position.shape)
    size = rng.uniform(1e-3, 3e-3, n_cie)
    kn0, ks0 = penalty_stiffness(E, NU, size, BETA)
    return position, velocity, nodes, length / 2, kn0, ks0


def reference_elastic(position, velocity, nodes, weight, kn0, ks0, damping_beta):
    """Slow NumPy version of the elastic branch: forces, stored energy, damping power."""
    n_cie = nodes.shape[0]
    forces = np.zeros((n_cie, 4, 2))
    elastic = np.zeros(n_cie)
    power = np.zeros(n_cie)
    for c in range(n_cie):
        a0, a1, b1, b0 = nodes[c]
        mid0 = (position[a0] + position[b0]) / 2
        mid1 = (position[a1] + position[b1]) / 2
        t = (mid1 - mid0) / np.linalg.norm(mid1 - mid0)
        n = np.array([t[1], -t[0]])
        for a, b, corner_a, corner_b in ((a0, b0, 0, 3), (a1, b1, 1, 2)):
            d = position[b] - position[a]
            v = velocity[b] - velocity[a]
            tn, ts = kn0[c] * (d @ n), ks0[c] * (d @ t)
            damping_n = damping_beta * kn0[c] * (v @ n)
            damping_s = damping_beta * ks0[c] * (v @ t)
            f = weight[c] * ((tn + damping_n) * n + (ts + damping_s) * t)
            forces[c, corner_b] += f
            forces[c, corner_a] -= f
            elastic[c] += weight[c] * 0.5 * (tn * (d @ n) + ts * (d @ t))
            power[c] += weight[c] * (damping_n * (v @ n) + damping_s * (v @ t))
    return forces, elastic, power


def test_elastic_branch_equals_numpy_reference():
    rng = np.random.default_rng(7)
    position, velocity, nodes, weight, kn0, ks0 = random_elastic_mesh(rng, 40)
    law = make_law(damping_beta=1e-7)
    state = CohesiveState.empty(40)
    forces = cohesive_forces(position, velocity, nodes, weight, kn0, ks0, law, state, 0)
    ref_forces, ref_elastic, ref_power = reference_elastic(position, velocity, nodes, weight,
                                                           kn0, ks0, law.damping_beta)
    np.testing.assert_allclose(forces, ref_forces, rtol=1e-10, atol=1e-10 * np.abs(forces).max())
    np.testing.assert_allclose(state.cie_elastic_energy, ref_elastic, rtol=1e-10)
    np.testing.assert_allclose(state.cie_damping_power, ref_power, rtol=1e-10)
    assert np.all(state.cie_damping_power >= 0)
    np.testing.assert_array_equal(state.cie_fracture_energy, 0.0)
    assert np.all(np.abs(state.cie_friction_energy) <= 1e-10 * state.cie_elastic_energy)
    np.testing.assert_array_equal(state.point_initiated, 0)
    np.testing.assert_allclose(forces.sum(axis=1), 0.0, atol=1e-12 * np.abs(forces).max())


def test_intact_fast_paths_equal_the_general_law_bit_for_bit():
    """The kernel's shortcuts for intact points equal the full law on the same separations.

    A point marked initiated at an onset it cannot reach (dm0 = dmf / 2, far beyond its
    separation) has no damage, so the full law (``_traction_separation``) must give what the
    shortcuts give an intact point: the whole-CIE path when both points are intact, the
    per-point path when only one is. The only difference allowed is the round-off of the
    trapezoidal work, which the full law books as friction and the shortcuts do not book.
    """
    rng = np.random.default_rng(11)
    n = 60
    position, velocity, nodes, weight, kn0, ks0 = random_elastic_mesh(rng, n)
    law = make_law(damping_beta=1e-7)
    previous = CohesiveState.empty(n)
    cohesive_forces(position, velocity, nodes, weight, kn0, ks0, law, previous, 0)
    moved = position + rng.uniform(-0.05, 0.05, position.shape) * T / KN0
    unreachable = 1e6 * T / KN0

    def advanced(marked):
        """Second step from ``previous`` with the points ``marked`` (n, 2) set as initiated."""
        state = previous.copy()
        state.point_initiated[marked] = 1
        state.point_dmf[marked] = 2.0 * unreachable
        state.point_dm0[marked] = unreachable
        state.point_dm_max[marked] = unreachable
        state.point_teff0[marked] = KN0 * unreachable
        forces = cohesive_forces(moved, velocity, nodes, weight, kn0, ks0, law, state, 1)
        return forces, state

    none = np.zeros((n, 2), dtype=bool)
    one = none.copy()
    one[: n // 2, 0] = True  # half the CIEs: point 0 on the full law, point 1 on the shortcut
    forces_fast, fast = advanced(none)
    forces_one, mixed = advanced(one)
    forces_full, full = advanced(np.ones((n, 2), dtype=bool))
    for forces, state in ((forces_one, mixed), (forces_full, full)):
        np.testing.assert_array_equal(forces, forces_fast)
        for name in ("point_traction", "point_separation", "point_slip", "point_damage",
                     "cie_elastic_energy", "cie_damping_power", "cie_fracture_energy"):
            np.testing.assert_array_equal(getattr(state, name), getattr(fast, name), name)
        assert np.all(np.abs(state.cie_friction_energy) <= 1e-12 * fast.cie_elastic_energy)
    np.testing.assert_array_equal(fast.cie_friction_energy, 0.0)
    assert np.all(fast.point_initiated == 0)
    # the separations were not trivial: some points open, some closed, all below initiation
    assert (fast.point_separation[:, :, 0] > 0).any() and (fast.point_separation[:, :, 0] < 0).any()


def test_forces_are_the_gradient_of_the_stored_energy():
    """f_int = dU/dx (up to the neglected rotation of the frame, second order here)."""
    rng = np.random.default_rng(3)
    position, _, nodes, weight, kn0, ks0 = random_elastic_mesh(rng, 3)
    zero = np.zeros_like(position)
    law = make_law()
    forces = cohesive_forces(position, zero, nodes, weight, kn0, ks0, law,
                             CohesiveState.empty(3), 0)
    nodal = np.zeros_like(position)
    np.add.at(nodal, nodes.ravel(), forces.reshape(-1, 2))
    eps = 1e-12
    gradient = np.zeros_like(position)
    for node in range(position.shape[0]):
        for axis in range(2):
            energy = []
            for sign in (1, -1):
                x = position.copy()
                x[node, axis] += sign * eps
                state = CohesiveState.empty(3)
                cohesive_forces(x, zero, nodes, weight, kn0, ks0, law, state, 0)
                energy.append(state.cie_elastic_energy.sum())
            gradient[node, axis] = (energy[0] - energy[1]) / (2 * eps)
    np.testing.assert_allclose(nodal, gradient, rtol=0, atol=1e-3 * np.abs(nodal).max())


def drive(reference, position_path, nodes, weight, law):
    """Impose node positions step by step from the unloaded reference configuration.

    Returns the CIE forces of every step, the cumulative work done on the CIE by whoever moves
    the nodes (trapezoid rule on the nodal internal forces) and the final state.
    """
    state = CohesiveState.empty(nodes.shape[0])
    zero = np.zeros_like(position_path[0])
    work = np.zeros(len(position_path))
    forces = np.zeros((len(position_path), nodes.shape[0], 4, 2))
    force_old = np.zeros_like(zero)
    for i, x in enumerate(position_path):
        f = cohesive_forces(x, zero, nodes, weight, KN0, KS0, law, state, i)
        nodal = np.zeros_like(zero)
        np.add.at(nodal, nodes.ravel(), f.reshape(-1, 2))
        x_old = position_path[i - 1] if i else reference
        work[i] = (work[i - 1] if i else 0.0) + np.sum(0.5 * (force_old + nodal) * (x - x_old))
        force_old = nodal
        forces[i] = f
    return forces, work, state


def test_cie_mode_one_failure_release_and_energy_ledger():
    length = 2e-3
    reference, nodes, weight = single_cie(length)
    law = make_law(release_fraction=0.5)
    dmf = 2 * GI / T
    # 1.23 dmf: no step lands on dmf itself, so the failure step is unambiguous
    opening = np.concatenate([ramp(0.0, 1.23 * dmf, 600), ramp(1.23 * dmf, 0.6 * length, 60)])
    path = np.repeat(reference[None], opening.size, axis=0)
    path[:, 2:, 1] -= opening[:, None]  # face B moves away along n = (0, -1)
    forces, work, state = drive(reference, path, nodes, weight, law)
    assert state.cie_failure_mode[0] == 1
    assert state.cie_failure_step[0] == np.argmax(opening >= dmf)
    assert state.cie_fracture_energy[0] == pytest.approx(GI * length, rel=1e-9)
    i_release = np.argmax(opening > 0.5 * length)
    assert state.cie_released[0] == 1
    np.testing.assert_array_equal(forces[i_release:], 0.0)
    assert np.abs(forces[:i_release]).max() > 0
    assert state.cie_damage[0] == 1.0
    ledger = (state.cie_elastic_energy + state.cie_fracture_energy + state.cie_friction_energy)[0]
    assert ledger == pytest.approx(work[-1], rel=1e-9)
    # peak nodal force: strength times the integration weight, on each node pair
    assert -forces[:, 0, 3, 1].min() == pytest.approx(T * length / 2, rel=1e-2)


def test_cie_sliding_under_compression_dissipates_coulomb_work():
    length = 2e-3
    reference, nodes, weight = single_cie(length)
    law = make_law()
    sigma_n = 2e6
    closing = sigma_n / KN0
    dmf = 2 * GII / (C + sigma_n * TAN_PHI)
    slide = np.concatenate([np.zeros(20), ramp(0.0, 1.5 * dmf, 2000),
                            ramp(1.5 * dmf, 0.55 * length, 200)])
    normal = np.concatenate([ramp(0.0, closing, 20), np.full(slide.size - 20, closing)])
    path = np.repeat(reference[None], slide.size, axis=0)
    path[:, 2:, 0] += slide[:, None]
    path[:, 2:, 1] += normal[:, None]  # face B pushed into A: dn < 0
    forces, work, state = drive(reference, path, nodes, weight, law)
    assert state.cie_failure_mode[0] == 2
    assert state.cie_released[0] == 1
    i_fail = state.cie_failure_step[0]
    i_release = int(np.argmax(slide > 0.5 * length))
    assert 0 < i_fail < i_release
    # failed and still matched: Coulomb spring, kn0 in compression, mu sigma_n L0 in shear
    shear_force = forces[i_fail:i_release, 0, 2:, 0].sum(axis=1)
    np.testing.assert_allclose(shear_force, MU * sigma_n * length, rtol=1e-9)
    normal_force = forces[i_fail:i_release, 0, 2:, 1].sum(axis=1)
    np.testing.assert_allclose(normal_force, sigma_n * length, rtol=1e-9)
    np.testing.assert_array_equal(forces[i_release:], 0.0)
    ledger = (state.cie_elastic_energy + state.cie_fracture_energy + state.cie_friction_energy)[0]
    assert ledger == pytest.approx(work[-1], rel=1e-9)
    assert state.cie_fracture_energy[0] == pytest.approx(GII * length, rel=1e-9)


@njit(parallel=True)
def _parallel_cohesive_forces(step, position, velocity, nodes, weight, kn0, ks0, p0, p1, p2,
                              p3, p4, p5, p6, p7, p8, p9, s, damping_energy, dt):
    # blocks of 5 CIEs (not a divisor of the CIE count: a short last block); returns the
    # CIEs that change the contact surfaces, as the driver counts them
    n_cie = nodes.shape[0]
    changed = 0
    for b in prange((n_cie + 4) // 5):
        changed += _cie_forces(5 * b, min(5 * b + 5, n_cie), step, position, velocity, nodes,
                               weight, kn0, ks0, p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, s[0],
                               s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10],
                               s[11], s[12], s[13], s[14], s[15], s[16], damping_energy, dt,
                               s[17], True)
    return changed


def state_arrays(state):
    return tuple(getattr(state, name) for name in state.__dataclass_fields__)


def test_kernel_in_prange_loop_matches_serial_bit_for_bit():
    rng = np.random.default_rng(11)
    n_cie = 64
    position, velocity, nodes, weight, kn0, ks0 = random_elastic_mesh(rng, n_cie)
    law = make_law(damping_beta=1e-7)
    thread_counts = sorted({1, numba.config.NUMBA_NUM_THREADS})
    serial = CohesiveState.empty(n_cie)
    parallel = {n: CohesiveState.empty(n_cie) for n in thread_counts}
    energy = {n: np.zeros(n_cie) for n in thread_counts}
    serial_energy = np.zeros(n_cie)
    dt = 1e-7
    counted = 0
    b_nodes = nodes[:, 2:].ravel()
    direction = rng.standard_normal((b_nodes.size, 2))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    try:
        for step in range(40):
            # move face B further each step along a fixed random direction per node, so that
            # points initiate in both modes, soften and fail
            x = position.copy()
            x[b_nodes] += 1e-8 * step ** 2 * direction
            cohesive_forces(x, velocity, nodes, weight, kn0, ks0, law, serial, step)
            serial_energy += serial.cie_damping_power * dt
            # the CIEs that fail or are released in this step (or were released, whole or at
            # a point, and not yet handed to contact: they stay 1 in this test)
            expected = np.count_nonzero((serial.cie_failure_step == step)
                                        | (serial.cie_released == 1)
                                        | np.any(serial.point_released == 1, axis=1))
            for n_threads, state in parallel.items():
                numba.set_num_threads(n_threads)
                changed = _parallel_cohesive_forces(step, x, velocity, nodes, weight, kn0, ks0,
                                                    *law.kernel_arguments(), state_arrays(state),
                                                    energy[n_threads], dt)
                assert changed == expected, (step, n_threads)
            counted += expected
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert {1, 2} <= set(serial.cie_failure_mode.tolist())
    assert np.any(serial.cie_failure_step >= 0)
    assert np.any((serial.point_damage > 0) & (serial.point_damage < 1))
    assert counted > 0  # CIEs failed (no release here: the faces do not separate that far)
    for n_threads, state in parallel.items():
        for name in serial.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(state, name), getattr(serial, name),
                                          err_msg=name)
        # the damping power of each step, integrated in the kernel (the driver's damping energy)
        assert np.any(energy[n_threads] > 0)
        np.testing.assert_array_equal(energy[n_threads], serial_energy)



@njit
def _cohesive_forces_in_blocks(block, step, position, velocity, nodes, weight, kn0, ks0, p0,
                               p1, p2, p3, p4, p5, p6, p7, p8, p9, s, damping_energy, dt):
    # serial calls of the kernel on consecutive blocks of ``block`` CIEs
    n_cie = nodes.shape[0]
    changed = 0
    for first in range(0, n_cie, block):
        changed += _cie_forces(first, min(first + block, n_cie), step, position, velocity, nodes,
                               weight, kn0, ks0, p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, s[0],
                               s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10],
                               s[11], s[12], s[13], s[14], s[15], s[16], damping_energy, dt,
                               s[17], True)
    return changed


def test_block_of_mixed_cies_equals_one_call_per_cie():
    """The kernel works a block in passes (frames; released and fast-path CIEs; the general
    path for the rest): a block holding all kinds at once gives the bits and the count of
    changed CIEs of one call per CIE."""
    rng = np.random.default_rng(5)
    n_cie = 48
    position, velocity, nodes, weight, kn0, ks0 = random_elastic_mesh(rng, n_cie)
    law = make_law(damping_beta=1e-7)
    states = {block: CohesiveState.empty(n_cie) for block in (1, n_cie)}
    energies = {block: np.zeros(n_cie) for block in states}
    b_nodes = nodes[:, 2:].ravel()
    direction = rng.standard_normal((b_nodes.size, 2))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    for state in states.values():
        state.cie_released[::7] = 2  # handed to contact before these steps
    kinds = set()
    for step in range(30):
        x = position.copy()
        # half the CIEs stay below initiation (fast path), the others are driven to failure
        x[b_nodes] += 1e-8 * step ** 2 * direction * (np.arange(b_nodes.size) % 2)[:, None]
        changed = {block: _cohesive_forces_in_blocks(block, step, x, velocity, nodes, weight,
                                                     kn0, ks0, *law.kernel_arguments(),
                                                     state_arrays(state), energies[block], 1e-7)
                   for block, state in states.items()}
        assert changed[1] == changed[n_cie], step
        st = states[n_cie]
        intact = (st.point_initiated == 0).all(axis=1) & (st.cie_released == 0)
        kinds |= {("released", bool((st.cie_released != 0).any())),
                  ("intact", bool(intact.any())),
                  ("initiated", bool((st.point_initiated == 1).any()))}
    assert {("released", True), ("intact", True), ("initiated", True)} <= kinds
    assert np.any(states[n_cie].point_damage > 0)
    for name in states[1].__dataclass_fields__:
        np.testing.assert_array_equal(getattr(states[n_cie], name), getattr(states[1], name),
                                      err_msg=name)
    np.testing.assert_array_equal(energies[n_cie], energies[1])


def test_undamped_kernel_ignores_velocity():
    """Without damping the kernel does not read the velocities (NaN velocities give finite
    results) and takes the separation rates as 0: the state of the damped kernel at rest, bit
    for bit, through initiation, softening and failure, with no damping power or energy."""
    rng = np.random.default_rng(7)
    n_cie = 48
    position, velocity, nodes, weight, kn0, ks0 = random_elastic_mesh(rng, n_cie)
    b_nodes = nodes[:, 2:].ravel()
    direction = rng.standard_normal((b_nodes.size, 2))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    runs = {"undamped": (make_law(), np.full_like(velocity, np.nan)),
            "at rest": (make_law(damping_beta=1e-7), np.zeros_like(velocity))}
    states = {name: CohesiveState.empty(n_cie) for name in runs}
    energies = {name: np.zeros(n_cie) for name in runs}
    for step in range(60):
        x = position.copy()
        # half the CIEs stay below initiation (fast path), the others are driven to failure
        x[b_nodes] += 1e-8 * step ** 2 * direction * np.repeat(np.arange(n_cie) % 2, 2)[:, None]
        for name, (law, v) in runs.items():
            _cohesive_forces_in_blocks(16, step, x, v, nodes, weight, kn0, ks0,
                                       *law.kernel_arguments(), state_arrays(states[name]),
                                       energies[name], 1e-7)
    undamped = states["undamped"]
    assert np.any(undamped.cie_failure_step >= 0)
    assert np.any((undamped.point_initiated == 0).all(axis=1))
    assert np.abs(undamped.cie_pair_force).max() > 0 and np.isfinite(undamped.cie_pair_force).all()
    for name in undamped.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(undamped, name), getattr(states["at rest"], name),
                                      err_msg=name)
    np.testing.assert_array_equal(undamped.cie_damping_power, 0.0)
    np.testing.assert_array_equal(energies["undamped"], 0.0)
    # with damping, the same velocities do change the forces
    damped = CohesiveState.empty(n_cie)
    cohesive_forces(position, velocity, nodes, weight, kn0, ks0, make_law(damping_beta=1e-7),
                    damped, 0)
    undamped_now = CohesiveState.empty(n_cie)
    cohesive_forces(position, velocity, nodes, weight, kn0, ks0, make_law(), undamped_now, 0)
    assert np.all(damped.cie_damping_power > 0)
    assert not np.array_equal(damped.cie_pair_force, undamped_now.cie_pair_force)


def test_wrappers_check_arguments():
    reference, nodes, weight = single_cie()
    law, state = make_law(), CohesiveState.empty(1)
    with pytest.raises(ValueError, match="position"):
        cohesive_forces(reference[:, :1], reference, nodes, weight, KN0, KS0, law, state, 0)
    with pytest.raises(ValueError, match="cie_nodes"):
        cohesive_forces(reference, reference, nodes + 4, weight, KN0, KS0, law, state, 0)
    with pytest.raises(TypeError, match="cie_nodes"):
        cohesive_forces(reference, reference, nodes * 1.0, weight, KN0, KS0, law, state, 0)
    with pytest.raises(ValueError, match="kn0"):
        cohesive_forces(reference, reference, nodes, weight, -1.0, KS0, law, state, 0)
    with pytest.raises(ValueError, match=r"state\.point_damage"):
        cohesive_forces(reference, reference, nodes, weight, KN0, KS0, law,
                        CohesiveState.empty(2), 0)
    with pytest.raises(ValueError, match="delta_path"):
        traction_separation_path(np.zeros((3, 3)), KN0, KS0, law)


# --------------------------------------------------------------------------------------------
# Dissipation to failure: Gc L whatever the path (issue 4: each failed CIE between GI L, GII L)
# --------------------------------------------------------------------------------------------


def frozen_toughness(state):
    """Gc = teff0 dmf / 2 (J/m^2) frozen at each point's onset, (n_cie, 2)."""
    return 0.5 * state.point_teff0 * state.point_dmf


def _opening_paths(length):
    """Face B displacements (k, 2, 2) of the two node pairs, in the frame n = (0, -1), t = (1, 0).

    Cases of a CIE opened dynamically (pure mode I, frozen Gc = GI) and of a CIE whose mode
    mix changes while it softens, as in the weak-grain biaxial test of issue 4.
    """
    n, t = np.array([0.0, -1.0]), np.array([1.0, 0.0])
    dm0, dmf = T / KN0, 2 * GI / T

    def both(normal, shear=0.0):
        d = np.multiply.outer(np.asarray(normal, float), n) + np.multiply.outer(
            np.broadcast_to(np.asarray(shear, float), np.shape(normal)), t)
        return np.stack([d, d], axis=1)

    tension_then_slide = np.concatenate([
        both(ramp(0.0, 1.05 * dm0, 50)),
        both(ramp(1.05 * dm0, -dm0, 10)),
        both(np.full(400, -dm0), ramp(0.0, 3 * dmf, 400))])
    fast_point = np.linspace(0.0, 4 * dmf, 40)[1:]
    one_fast = np.stack([np.multiply.outer(0.1 * fast_point, n),
                         np.multiply.outer(fast_point, n)], axis=1)
    one_fast = np.concatenate([one_fast, one_fast[-1:] + np.multiply.outer(
        [0.0, 1.1 * dmf, 1.1 * dmf], np.array([n, 0 * n]))], axis=0)
    # initiate in mixed mode (B = 1/2), then open in pure mode I
    mix = math.sqrt(KN0 / KS0)
    onset = 0.25 * T / KN0 * np.array([1.0, mix])
    mixed_then_open = np.concatenate([
        both(ramp(0.0, onset[0], 40), ramp(0.0, onset[1], 40)),
        both(ramp(onset[0], 4 * dmf, 400), np.full(400, onset[1]))])
    return {
        # damage from 0 to 1 within three steps
        "fast": both([0.5 * dm0, 0.99 * dm0, 0.5 * dmf, 1.5 * dmf]),
        # from just below the onset past the final separation in a single step
        "jump": both([0.99 * dm0, 3 * dmf]),
        # one point opening ten times faster than the other (the mid-line rotates)
        "one point fast": one_fast,
        # tension-initiated, then closed and slid to failure under compression
        "tension then slide": tension_then_slide,
        # mixed-mode onset, then opened in pure tension
        "mixed then open": mixed_then_open,
    }


@pytest.mark.parametrize("case", ["fast", "jump", "one point fast", "tension then slide",
                                  "mixed then open"])
def test_cie_driven_to_failure_dissipates_its_frozen_toughness(case):
    """A CIE opened fast or along a changing mode mix dissipates Gc(B0) L in fracture.

    ``Gc`` is frozen at each point's onset; with damage driven by the energy norm of the
    separation the dissipation ``int 1/2 e dD`` is ``Gc`` on any path, so the CIE's fracture
    energy is ``(Gc_0 + Gc_1) L / 2``, within ``[GI L, GII L]``.
    """
    length = 2e-3
    reference, nodes, weight = single_cie(length)
    displacement = _opening_paths(length)[case]
    path = np.repeat(reference[None], len(displacement), axis=0)
    path[:, 3] += displacement[:, 0]  # b0
    path[:, 2] += displacement[:, 1]  # b1
    forces, work, state = drive(reference, path, nodes, weight, make_law())
    assert state.cie_failure_step[0] >= 0, "the path must fail the CIE"
    np.testing.assert_array_equal(state.point_damage, 1.0)
    toughness = frozen_toughness(state)[0]
    assert np.all(toughness >= GI * (1 - 1e-9)) and np.all(toughness <= GII * (1 + 1e-9))
    expected = weight[0] * toughness.sum()
    assert state.cie_fracture_energy[0] == pytest.approx(expected, rel=1e-9)
    assert GI * length * (1 - 1e-9) <= state.cie_fracture_energy[0] <= GII * length * (1 + 1e-9)
    # the CIE's ledger is still the work done on it (to the second-order error of a mid-line
    # frame that turns within a step, when one point runs ahead: 7e-8 here)
    ledger = (state.cie_elastic_energy + state.cie_fracture_energy + state.cie_friction_energy)[0]
    assert ledger == pytest.approx(work[-1], rel=1e-6)


def _onset_toughness(path, law):
    """Gc (J/m^2) of the mode ratio where ``path`` first meets the initiation criterion.

    An independent NumPy reference: the first step whose end meets the Mohr-Coulomb criterion
    with tension cut-off, the crossing located by bisection on that step's segment.
    """
    def excess(d):
        tn, ts = KN0 * d[0], KS0 * d[1]
        return max(tn - T, abs(ts) - (C - tn * TAN_PHI))

    previous = np.zeros(2)
    for d in path:
        if excess(d) >= 0:
            lo, hi = 0.0, 1.0
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if excess(previous + mid * (d - previous)) >= 0 else (mid, hi)
            onset = previous + hi * (d - previous)
            opening = max(onset[0], 0.0)
            mode_ratio = KS0 * onset[1] ** 2 / (KN0 * opening ** 2 + KS0 * onset[1] ** 2)
            return law.toughness(mode_ratio)
        previous = d
    raise AssertionError("the path never initiates")


def test_fracture_energy_is_path_independent_on_random_paths():
    """Random non-proportional separation paths, with unloading and compression, to failure.

    Each point must dissipate in fracture exactly the toughness Gc(B0) of the mode ratio at its
    onset, however the path mixes opening, closing and slip afterwards.
    """
    rng = np.random.default_rng(5)
    law = make_law()
    dmf_largest = 2 * GII / C
    checked = 0
    for _ in range(40):
        steps = rng.normal(0.0, 1.0, (300, 2)) * np.array([0.04, 0.06]) * dmf_largest
        steps[:, 0] += 0.01 * dmf_largest  # drift towards opening, so most paths fail
        path = np.cumsum(steps, axis=0)
        result = traction_separation_path(path, KN0, KS0, law, full_output=True)
        if result.damage[-1] < 1.0:
            continue
        checked += 1
        toughness = _onset_toughness(path, law)
        assert GI <= toughness <= GII
        assert result.fracture_energy[-1] == pytest.approx(toughness, rel=1e-9)
    assert checked >= 20, "the test needs paths that fail"


def test_proportional_path_softens_as_with_the_euclidean_norm():
    """On a proportional path the energy norm is a fixed multiple of the Euclidean norm, so the
    damage, and the tractions, are those of DESIGN §3's law in sqrt(<dn>^2 + ds^2)."""
    law = make_law()
    direction = np.array([1.0, 0.7])  # opening with shear, tension-initiated (kn0 dn hits T)
    scale = ramp(0.0, 2e-5, 3000)
    path = np.outer(scale, direction)
    result = traction_separation_path(path, KN0, KS0, law, full_output=True)
    # reference: onset where kn0 dn = T (the tension cut-off comes first on this path)
    onset = direction * (T / KN0 / direction[0])
    assert abs(KS0 * onset[1]) < C - T * TAN_PHI
    euclid = np.linalg.norm(path, axis=1)
    dm0 = np.linalg.norm(onset)
    work0 = KN0 * onset[0] ** 2 + KS0 * onset[1] ** 2
    toughness = law.toughness(KS0 * onset[1] ** 2 / work0)
    dmf = 2 * toughness / (work0 / dm0)
    damage = np.clip(dmf * (euclid - dm0) / (euclid * (dmf - dm0)), 0.0, 1.0)
    assert 0.5 < damage[-1] <= 1.0 and (damage == 1.0).sum() > 100
    np.testing.assert_allclose(result.damage, damage, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.traction, (1 - damage)[:, None] * np.array([KN0, KS0])
                               * path, rtol=1e-9, atol=1e-9 * T)
    assert result.fracture_energy[-1] == pytest.approx(toughness, rel=1e-9)
