"""Cohesive interface element (CIE) between two bulk quads.

A CIE is a zero-thickness 4-node element ``(a0, a1, b1, b0)`` glued on an internal edge of a
particle: face A is the edge ``a0 -> a1`` of element A (counter-clockwise in A), face B the twin
edge of element B (``b0`` coincident with ``a0``, ``b1`` with ``a1`` in the reference state).
The local frame comes from the *current* mid-line, so a rigid rotation produces no opening, and
the element is integrated at its two node pairs (Newton-Cotes/Lobatto), each with weight
``L0 / 2``.

The law at an integration point (tension positive) is

* elastic with penalties ``kn0``, ``ks0`` (Pa/m) until a Mohr-Coulomb criterion with a tension
  cut-off is met: ``tn >= T`` (tension-initiated) or ``|ts| >= c - tn tan(phi)``
  (shear-initiated);
* linear softening in the effective separation ``dm = sqrt(<dn>^2 + (ks0 / kn0) ds^2)`` (the
  energy norm, see the notes) with a mixed-mode toughness (Benzeggagh-Kenane or power law)
  frozen at initiation;
* no normal damage in compression, where the shear traction turns smoothly into Coulomb friction
  ``mu (-tn)`` as the damage ``D`` goes from 0 to 1.

Layout follows the project conventions: the arithmetic lives in private ``@njit(cache=True)``
kernels (``_traction_separation`` for one point, ``_cie_forces`` for a block of CIEs, the latter
called on blocks inside the time-step driver's ``prange`` loop and writing only to the slots of
its block); the public wrappers check their arguments and pack results.

Units are SI; forces are per metre of thickness (N/m), energies J/m (per CIE) or J/m^2 (per unit
interface length at one point). Internal forces follow the project convention
``f_int = dU/dx`` (the solver uses ``a = (f_ext - f_int) / m``).

Notes
-----
The effective separation is the *energy norm* of the separation, ``kn0 dm^2 = kn0 <dn>^2 +
ks0 ds^2`` (twice the undamaged energy of the damageable parts), not the Euclidean norm
``sqrt(<dn>^2 + ds^2)`` of DESIGN §3; the two coincide when ``ks0 = kn0``. The dissipation of a
damage law ``psi = (1 - D) e / 2`` is ``int Y dD`` with ``Y = e / 2``. With the Euclidean norm
and ``ks0 = kn0 / 2.4`` (``nu = 0.2``) it is path dependent: a point that initiates in tension
(``Gc = GI``) and then softens by sliding (a split grain whose halves slide under the confining
stress) dissipates ``(ks0 / kn0) GI``, 0.42 GI, and one that initiates in mixed mode and then
opens dissipates up to ``kn0 / ks0`` times its ``Gc`` (the weak-grain biaxial test of issue 4
had CIEs at 0.47 and 1.85 Gc L). With the energy norm ``Y = kn0 dm^2 / 2`` is a function of
``dm`` alone (damage is driven by its own conjugate force, as in Simo & Ju's energy-based
isotropic damage), so a point driven to failure dissipates exactly ``1/2 kn0 dm0 dmf = Gc`` on
every path: opened fast, jumped past ``dmf`` in one step, unloaded, closed, slid. On any
proportional path (pure mode I, pure mode II, fixed mixity) ``dm`` is a fixed multiple of the
Euclidean norm and ``D`` depends on ``dm / dm0`` and ``dmf / dm0 = 2 Gc / (teff0 dm0)`` only,
so the traction-separation curves are the same as with the Euclidean norm; the peak tractions
(``T``, ``c``) and the final separations (``2 GI / T`` in opening, ``2 GII / c`` in slip) are
unchanged. ``dm0``, ``teff0 = kn0 dm0`` and ``dmf`` are stored in this norm.

Four numerical choices go beyond the plain formulas:

* The onset of damage is located *inside* the step where the criterion is first met (bisection
  on the segment from the previous separation), and ``dm0``, ``teff0`` and the mode ratio are
  frozen there. Freezing them at the end of the step would let the peak traction overshoot the
  strength by one step's stiffness increment (about 5 % in mode I for 2000 steps to ``dmf``).
* The fracture dissipation ``dG = 0.5 (kn0 <dn>^2 + ks0 ds^2) dD = 0.5 kn0 dm^2 dD`` is
  integrated exactly over the step from the old to the new ``dm_max`` (``D`` grows only while
  ``dm = dm_max``), so it sums to exactly ``Gc`` on any path, whatever the step size. A brittle
  point (``dmf <= dm0``) dissipates the elastic energy it holds at the step where it fails.
* When a failed CIE is released, the energy it held and the work of that step are booked as
  friction dissipation, so that the CIE's ledger (stored + fracture + friction) still equals the
  work done on it by its nodal forces.
* A fully damaged point of a CIE whose other point still holds is released on its own, with the
  same bookkeeping, once it moves beyond the release distance: the CIE is then a hinge about its
  other point, and a hinge swung far open has a mid-line frame that no longer tells opening from
  compression (at half a turn the faces are collinear and the "compression" reads mm). From
  then on the faces meet by contact, and a failed CIE with a released point is released whole.

In compression the shear traction is capped by
``(1 - f) max(c - tn tan(phi), 0) + f mu (-tn)`` with ``f = (dm_max - dm0) / (dmf - dm0)`` the
fraction of the softening branch travelled (DESIGN §3 writes the cap with ``D``; with the secant
damage the cap would bind as soon as softening starts and the interface would do less work than
``GII``). So a softening interface under compression peaks at ``c + sigma_n tan(phi)``, descends
linearly to Coulomb friction, dissipates ``GII`` in fracture plus non-negative friction work, and is
a Coulomb spring at ``D = 1`` with no jump in stiffness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "MIXED_LAW_CODES",
    "CohesiveLaw",
    "CohesiveState",
    "TractionSeparationPath",
    "cohesive_forces",
    "penalty_stiffness",
    "traction_separation_path",
]

#: Integer code of each mixed-mode toughness law, as passed to the kernels.
MIXED_LAW_CODES = {"bk": 0, "power": 1}

# Bisection steps that locate the onset of damage inside one step; 2**-60 is below the
# resolution of a float64 fraction, so the onset point is exact to round-off.
_ONSET_BISECTION_STEPS = 60


# ---------------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _mixed_mode_toughness(mode_ratio, fracture_energy_1, fracture_energy_2, mixed_law,
                          mixed_exponent):
    """Critical energy release rate Gc (J/m^2) for the shear mode ratio ``B`` in [0, 1]."""
    if mixed_law == 0:
        # Benzeggagh-Kenane
        return fracture_energy_1 + (fracture_energy_2 - fracture_energy_1) * (
            mode_ratio ** mixed_exponent)
    # power law: ((1 - B) / GI)^eta + (B / GII)^eta = 1 / Gc^eta
    s = ((1.0 - mode_ratio) / fracture_energy_1) ** mixed_exponent + (
        mode_ratio / fracture_energy_2) ** mixed_exponent
    return s ** (-1.0 / mixed_exponent)


@njit(cache=True)
def _initiation_excess(delta_n, delta_s, kn0, ks0, tensile_strength, cohesion,
                       tan_friction_angle):
    """Excess (Pa) of the elastic tractions over the initiation surface, and the mode.

    Returns ``(excess, is_tension)``; the criterion is met when ``excess >= 0``. The excess is a
    convex function of the separation, so along a straight segment it crosses zero once.
    """
    tn = kn0 * delta_n
    ts = ks0 * delta_s
    tension_excess = tn - tensile_strength
    shear_excess = abs(ts) - (cohesion - tn * tan_friction_angle)
    # the tension cut-off takes precedence, as in the specification of the mode
    is_tension = tension_excess >= 0.0
    return max(tension_excess, shear_excess), is_tension


@njit(cache=True)
def _stored_energy(delta_n, delta_s, damage, slip, kn0, ks0):
    """Elastic energy per unit interface length (J/m^2) at one integration point."""
    normal = 0.5 * kn0 * delta_n * delta_n
    if delta_n > 0.0:
        normal *= 1.0 - damage
    elastic_slip = delta_s - slip
    return (normal + 0.5 * (1.0 - damage) * ks0 * delta_s * delta_s
            + 0.5 * damage * ks0 * elastic_slip * elastic_slip)


@njit(cache=True)
def _effective_separation(delta_n_pos, delta_s, kn0, ks0):
    """Energy-norm effective separation ``dm = sqrt(<dn>^2 + (ks0 / kn0) ds^2)`` (m).

    ``kn0 dm^2 = kn0 <dn>^2 + ks0 ds^2`` is twice the undamaged energy of the damageable parts,
    so damage driven by ``dm`` is driven by its own conjugate force ``Y = kn0 dm^2 / 2`` and the
    fracture dissipation ``int Y dD`` to failure is ``Gc`` on every path. With ``ks0 = kn0`` it
    is the Euclidean norm. ``delta_n_pos`` is the opening ``<dn>`` (m), >= 0.
    """
    return math.sqrt(delta_n_pos * delta_n_pos + ks0 / kn0 * delta_s * delta_s)


@njit(cache=True)
def _softening_fraction(initiated, dm0, dmf, dm_max):
    """Fraction of the linear-softening branch travelled, (dm_max - dm0) / (dmf - dm0) in [0, 1]."""
    if initiated == 0:
        return 0.0
    if dmf <= dm0 or dm_max >= dmf:
        return 1.0
    return max(0.0, (dm_max - dm0) / (dmf - dm0))


@njit(cache=True)
def _traction_separation(delta_n, delta_s, delta_n_old, delta_s_old, traction_n_old,
                         traction_s_old, kn0, ks0, tensile_strength, cohesion,
                         tan_friction_angle, fracture_energy_1, fracture_energy_2, mixed_law,
                         mixed_exponent, friction, initiated, damage, dm0, teff0, dmf, dm_max,
                         slip):
    """Advance the cohesive law at one integration point by one step.

    Parameters
    ----------
    delta_n, delta_s : float
        Current normal (opening positive) and shear separation (m).
    delta_n_old, delta_s_old, traction_n_old, traction_s_old : float
        Separation (m) and traction (Pa) of the previous step, for the work increment and to
        locate the onset of damage inside the step.
    kn0, ks0 : float
        Normal and shear penalty stiffness (Pa/m).
    tensile_strength, cohesion, tan_friction_angle : float
        ``T`` (Pa), ``c`` (Pa) and ``tan(phi)`` of the initiation criterion.
    fracture_energy_1, fracture_energy_2 : float
        ``GI`` and ``GII`` (J/m^2).
    mixed_law : int
        0 Benzeggagh-Kenane, 1 power law; ``mixed_exponent`` is its exponent ``eta``.
    friction : float
        Coulomb coefficient ``mu`` of the damaged interface in compression.
    initiated, damage, dm0, teff0, dmf, dm_max, slip : state before the step
        Initiation flag (0/1), damage ``D``, effective separation at onset ``dm0`` (m), effective
        traction at onset ``teff0`` (Pa), final effective separation ``dmf`` (m), largest
        effective separation reached ``dm_max`` (m), friction slip ``s_p`` (m).

    Returns
    -------
    tuple
        ``(tn, ts, initiated, new_mode, damage, dm0, teff0, dmf, dm_max, slip, psi, dG, dF)``:
        tractions (Pa), the updated state, ``new_mode`` (0 no initiation in this step,
        1 tension-, 2 shear-initiated in this step), the stored energy ``psi`` and the fracture
        and friction dissipation increments ``dG``, ``dF`` (all J/m^2).
    """
    damage_old = damage
    psi_old = _stored_energy(delta_n_old, delta_s_old, damage, slip, kn0, ks0)
    new_mode = 0

    if initiated == 0:
        excess, _ = _initiation_excess(delta_n, delta_s, kn0, ks0, tensile_strength, cohesion,
                                       tan_friction_angle)
        if excess >= 0.0:
            # Freeze the onset where the criterion is actually met on the segment from the
            # previous separation, not at the end of the step: otherwise the peak traction would
            # overshoot the strength by up to one step's stiffness increment.
            excess_old, _ = _initiation_excess(delta_n_old, delta_s_old, kn0, ks0,
                                               tensile_strength, cohesion, tan_friction_angle)
            fraction = 1.0
            if excess_old < 0.0:
                lo = 0.0
                hi = 1.0
                for _ in range(_ONSET_BISECTION_STEPS):
                    mid = 0.5 * (lo + hi)
                    excess_mid, _ = _initiation_excess(
                        delta_n_old + mid * (delta_n - delta_n_old),
                        delta_s_old + mid * (delta_s - delta_s_old),
                        kn0, ks0, tensile_strength, cohesion, tan_friction_angle)
                    if excess_mid >= 0.0:
                        hi = mid
                    else:
                        lo = mid
                fraction = hi
            onset_n = delta_n_old + fraction * (delta_n - delta_n_old)
            onset_s = delta_s_old + fraction * (delta_s - delta_s_old)
            _, is_tension = _initiation_excess(onset_n, onset_s, kn0, ks0, tensile_strength,
                                               cohesion, tan_friction_angle)
            new_mode = 1 if is_tension else 2
            onset_n_pos = max(onset_n, 0.0)
            # twice the elastic energy of the damageable parts at onset, = teff0 * dm0
            onset_work = kn0 * onset_n_pos * onset_n_pos + ks0 * onset_s * onset_s
            # energy-norm effective separation, dm^2 = onset_work / kn0 (see _effective_separation)
            dm0 = math.sqrt(onset_work / kn0)
            teff0 = onset_work / dm0
            mode_ratio = ks0 * onset_s * onset_s / onset_work
            toughness = _mixed_mode_toughness(mode_ratio, fracture_energy_1, fracture_energy_2,
                                              mixed_law, mixed_exponent)
            dmf = 2.0 * toughness / teff0
            dm_max = dm0
            initiated = 1

    delta_n_pos = max(delta_n, 0.0)
    dm_max_old = dm_max
    dm = _effective_separation(delta_n_pos, delta_s, kn0, ks0)
    if initiated == 1:
        if dm > dm_max:
            dm_max = dm
        if damage < 1.0:
            # dmf <= dm0 (brittle) lands here at once, since dm_max >= dm0
            if dm_max >= dmf:
                damage_new = 1.0
            elif dm_max > dm0:
                damage_new = dmf * (dm_max - dm0) / (dm_max * (dmf - dm0))
            else:
                damage_new = 0.0
            if damage_new > damage:
                damage = min(damage_new, 1.0)

    intact = 1.0 - damage
    # no normal damage in compression
    tn = intact * kn0 * delta_n if delta_n > 0.0 else kn0 * delta_n

    if delta_n >= 0.0:
        ts = intact * ks0 * delta_s
        slip = delta_s
    else:
        trial = intact * ks0 * delta_s + damage * ks0 * (delta_s - slip)
        # The cap blends strength into friction by the *softening fraction* (how far along the
        # linear-softening branch the point is), not by the secant damage D: with D the cap
        # would bind as soon as softening starts and cut the cohesive work below GII. With the
        # fraction the cohesive part of the cap is exactly the linear-softening envelope under
        # constant compression, so the peak is c - tn tan(phi), the descent to mu (-tn) is
        # linear and the interface dissipates GII plus the friction work.
        softened = _softening_fraction(initiated, dm0, dmf, dm_max)
        cap = ((1.0 - softened) * max(cohesion - tn * tan_friction_angle, 0.0)
               + softened * friction * (-tn))
        if abs(trial) > cap and damage > 0.0:
            ts = cap if trial > 0.0 else -cap
            slip = delta_s - (ts - intact * ks0 * delta_s) / (damage * ks0)
        else:
            ts = trial

    psi = _stored_energy(delta_n, delta_s, damage, slip, kn0, ks0)
    fracture_increment = 0.0
    if damage > damage_old:
        if dmf <= dm0:
            # brittle: the energy held at this moment is released at once,
            # 0.5 e dD with e = kn0 <dn>^2 + ks0 ds^2 twice the undamaged energy
            energy_density = kn0 * delta_n_pos * delta_n_pos + ks0 * delta_s * delta_s
            fracture_increment = 0.5 * energy_density * (damage - damage_old)
        else:
            # dG = 0.5 e dD, and D grows only while dm = dm_max, where e = kn0 dm^2 exactly
            # (energy norm): along linear softening 0.5 e dD = 0.5 kn0 dmf dm0 / (dmf - dm0) ddm.
            # Integrated over the step from the old to the new dm_max this is exact whatever
            # the path inside the step, and the sum to failure is 0.5 kn0 dm0 dmf = Gc.
            x_old = max(min(dm_max_old, dmf), dm0)
            x_new = min(dm_max, dmf)
            if x_new > x_old:
                fracture_increment = 0.5 * kn0 * dmf * dm0 / (dmf - dm0) * (x_new - x_old)
    work_increment = (0.5 * (traction_n_old + tn) * (delta_n - delta_n_old)
                      + 0.5 * (traction_s_old + ts) * (delta_s - delta_s_old))
    friction_increment = work_increment - (psi - psi_old) - fracture_increment
    return (tn, ts, initiated, new_mode, damage, dm0, teff0, dmf, dm_max, slip, psi,
            fracture_increment, friction_increment)


@njit(cache=True)
def _changes_surfaces(c, step, cie_failure_step, cie_released, point_released):
    """1 if CIE ``c`` changes the contact surfaces after step ``step``, else 0: it failed in
    this step, or is released (1: not yet handed to contact, whole or at one point)."""
    if (cie_failure_step[c] == step or cie_released[c] == 1
            or point_released[c, 0] == 1 or point_released[c, 1] == 1):
        return 1
    return 0


@njit(cache=True)
def _cie_row(c, offset, cie_weight, kn0, ks0, kinematics):
    """What both force passes of :func:`_cie_forces` read of CIE ``c`` first: its weight (m),
    stiffnesses (Pa/m), row ``c - offset`` of the block's kinematics table and its tangent."""
    row = c - offset
    return cie_weight[c], kn0[c], ks0[c], row, kinematics[row, 0], kinematics[row, 1]


@njit(cache=True)
def _pair_differences_in_frame(kinematics, row, column, tx, ty):
    """Normal and tangential components ``(n0, s0, n1, s1)`` of the differences across both
    node pairs stored in ``kinematics[row, column:column + 4]`` (x0, y0, x1, y1), in the frame
    of tangent ``(tx, ty)`` and normal ``(ty, -tx)``."""
    x0 = kinematics[row, column]
    y0 = kinematics[row, column + 1]
    x1 = kinematics[row, column + 2]
    y1 = kinematics[row, column + 3]
    nx = ty
    ny = -tx
    return (x0 * nx + y0 * ny, x0 * tx + y0 * ty, x1 * nx + y1 * ny, x1 * tx + y1 * ty)


@njit(cache=True)
def _cie_forces(first, last, step, position, velocity, cie_nodes, cie_weight, kn0, ks0,
                tensile_strength, cohesion, tan_friction_angle, fracture_energy_1,
                fracture_energy_2, mixed_law, mixed_exponent, friction, damping_beta,
                release_fraction,
                point_initiated, point_damage, point_dm0, point_teff0, point_dmf, point_dm_max,
                point_slip, point_traction, point_separation, point_released,
                cie_failure_step, cie_failure_mode, cie_released,
                cie_fracture_energy, cie_friction_energy, cie_elastic_energy, cie_damping_power,
                cie_damping_energy, dt, cie_pair_force, record):
    """Internal nodal forces and state update of CIEs ``first`` to ``last - 1`` for one step.

    Writes only slots ``first:last`` of every state/output array, so the driver can run blocks
    of CIEs in a ``prange`` loop with bit-identical results whatever the thread count. The loop
    over the CIEs lives inside the kernel because a call with this many array arguments costs
    more than the CIE itself (each call copies the array structures and adjusts their reference
    counts).

    Parameters
    ----------
    first, last : int
        The CIEs ``first <= c < last`` are updated.
    step : int
        Time-step index (stored as the failure step).
    position, velocity : (n_node, 2) float64
        Current nodal positions (m) and velocities (m/s).
    cie_nodes : (n_cie, 4) int64
        ``(a0, a1, b1, b0)`` node indices.
    cie_weight : (n_cie,) float64
        Integration weight ``L0 / 2`` (m).
    kn0, ks0 : (n_cie,) float64
        Penalty stiffnesses (Pa/m).
    tensile_strength, cohesion, tan_friction_angle, fracture_energy_1, fracture_energy_2,
    mixed_law, mixed_exponent, friction : scalars
        Law parameters, see :func:`_traction_separation`.
    damping_beta : float
        Stiffness-proportional damping coefficient (s); with 0 no CIE reads the velocities
        (the general path takes the separation rates as 0): the same values, 1.3x as fast.
    release_fraction : float
        A failed CIE is released once ``|ds|`` or ``dn`` exceeds this fraction of ``L0``.
    point_* , cie_* : state arrays
        See :class:`CohesiveState`; updated in place.
    cie_damping_energy : (n_cie,) float64
        Damping energy (J/m), to which each CIE's damping power times ``dt`` (s) is added.
    cie_pair_force : (n_cie, 2, 2) float64
        Output: internal force (N/m) on face B's node of each node pair, ``(b0, b1)``; face
        A's node, ``a0`` or ``a1``, carries its negative (see :class:`CohesiveState`).
    record : bool
        Write the tractions, the stored energy and the damping power of the CIEs whose points
        are both intact and below the initiation surface (most CIEs, most steps). Their traction
        is ``k delta`` of the stored separation, which this kernel reads in place of a traction
        it did not store; the time-step driver records only in the last step of a call, the
        only one whose tractions, energies and powers anyone reads.

    Returns
    -------
    int
        How many of these CIEs change the contact surfaces (:func:`_changes_surfaces`): they
        failed or were released, whole or at a point, in this step (or were released before
        and not yet handed to contact). Counted here, where their state is in cache; the
        intact CIEs, which cannot, are not even looked at.
    """
    n_changed = 0
    # Unsigned CIE and node indices: Numba wraps a negative signed index around (an index
    # below zero counts from the end), which costs a test and an add on each of the thirty-odd
    # array accesses of a CIE (the array's length reloaded from the stack: this kernel takes too
    # many arrays to keep them in registers); an unsigned index has none. 1.07-1.14x on the
    # kernel, the same values.
    #
    # Three passes over the block, each CIE's work the same as in one (the same values, bit for
    # bit): (1) the kinematics: the mid-line frame, and the differences of position and of
    # velocity across each node pair, read from the node arrays; (2) the forces of the
    # released CIEs and of those the fast path below takes (most CIEs, most steps), listing the
    # others; (3) the general path for those. The frame ends in a square root and a division in
    # series, tens of cycles of latency that every later operation of the CIE waits for, as it
    # waits for the loads of its nodes; in one long loop body the processor cannot look far
    # enough ahead to overlap them with the next CIEs, in a short loop of their own it can. (A
    # function for the frame, even an inlined one, lost the gain.) 1.2x on the kernel, 1.08x
    # (frames only) and 1.02x more (the differences too) on the breakable step, 1 thread, 1200
    # quads.
    offset = np.uint64(first)
    # per CIE: tx, ty, then (x_b - x_a, y_b - y_a) of the pairs (a0, b0) and (a1, b1), then the
    # same of the velocities
    kinematics = np.empty((max(last - first, 0), 10))
    damped = damping_beta != 0.0
    for c in range(np.uint64(first), np.uint64(last)):
        if cie_released[c] != 0:
            continue
        a0 = np.uint64(cie_nodes[c, 0])
        a1 = np.uint64(cie_nodes[c, 1])
        b1 = np.uint64(cie_nodes[c, 2])
        b0 = np.uint64(cie_nodes[c, 3])
        # unit tangent of the current mid-line, from the mid-point of (a0, b0) to that of
        # (a1, b1); the normal is (ty, -tx)
        mx = 0.5 * (position[a1, 0] + position[b1, 0]) - 0.5 * (position[a0, 0] + position[b0, 0])
        my = 0.5 * (position[a1, 1] + position[b1, 1]) - 0.5 * (position[a0, 1] + position[b0, 1])
        length = math.sqrt(mx * mx + my * my)
        if length == 0.0:
            # a collapsed mid-line has no direction; face A is the next best guess
            mx = position[a1, 0] - position[a0, 0]
            my = position[a1, 1] - position[a0, 1]
            length = math.sqrt(mx * mx + my * my)
            if length == 0.0:
                mx = 1.0
                my = 0.0
                length = 1.0
        row = c - offset
        kinematics[row, 0] = mx / length
        kinematics[row, 1] = my / length
        kinematics[row, 2] = position[b0, 0] - position[a0, 0]
        kinematics[row, 3] = position[b0, 1] - position[a0, 1]
        kinematics[row, 4] = position[b1, 0] - position[a1, 0]
        kinematics[row, 5] = position[b1, 1] - position[a1, 1]
        if damped:
            kinematics[row, 6] = velocity[b0, 0] - velocity[a0, 0]
            kinematics[row, 7] = velocity[b0, 1] - velocity[a0, 1]
            kinematics[row, 8] = velocity[b1, 0] - velocity[a1, 0]
            kinematics[row, 9] = velocity[b1, 1] - velocity[a1, 1]
        else:
            # (read by the general pass, times a zero damping coefficient)
            kinematics[row, 6] = 0.0
            kinematics[row, 7] = 0.0
            kinematics[row, 8] = 0.0
            kinematics[row, 9] = 0.0
    general = np.empty(max(last - first, 0), dtype=np.uint64)
    n_general = 0
    for c in range(np.uint64(first), np.uint64(last)):
        if cie_released[c] != 0:
            # the faces now interact by contact only
            for k in range(2):
                cie_pair_force[c, k, 0] = 0.0
                cie_pair_force[c, k, 1] = 0.0
            cie_elastic_energy[c] = 0.0
            cie_damping_power[c] = 0.0
            n_changed += _changes_surfaces(c, step, cie_failure_step, cie_released,
                                           point_released)
            continue

        weight, k_n, k_s, row, tx, ty = _cie_row(c, offset, cie_weight, kn0, ks0, kinematics)
        nx = ty
        ny = -tx

        # Both points intact and below the initiation surface (most CIEs, most steps): the law
        # is linear and nothing is dissipated, so only the separations, slips, forces and (if
        # damped) damping energy are written (and, when recording, the tractions, the stored
        # energy and the damping power), in one pass without the per-point bookkeeping below
        # (the same values as the general path, bit for bit). No such CIE changes the contact
        # surfaces.
        if (point_initiated[c, 0] == 0 and point_initiated[c, 1] == 0
                and point_released[c, 0] == 0 and point_released[c, 1] == 0):
            dn0, ds0, dn1, ds1 = _pair_differences_in_frame(kinematics, row, 2, tx, ty)
            if (_initiation_excess(dn0, ds0, k_n, k_s, tensile_strength, cohesion,
                                   tan_friction_angle)[0] < 0.0
                    and _initiation_excess(dn1, ds1, k_n, k_s, tensile_strength, cohesion,
                                           tan_friction_angle)[0] < 0.0):
                tn0 = k_n * dn0
                ts0 = k_s * ds0
                tn1 = k_n * dn1
                ts1 = k_s * ds1
                if record:
                    point_traction[c, 0, 0] = tn0
                    point_traction[c, 0, 1] = ts0
                    point_traction[c, 1, 0] = tn1
                    point_traction[c, 1, 1] = ts1
                    cie_elastic_energy[c] = weight * (
                        _stored_energy(dn0, ds0, 0.0, 0.0, k_n, k_s)
                        + _stored_energy(dn1, ds1, 0.0, 0.0, k_n, k_s))
                point_separation[c, 0, 0] = dn0
                point_separation[c, 0, 1] = ds0
                point_separation[c, 1, 0] = dn1
                point_separation[c, 1, 1] = ds1
                if dn0 >= 0.0:
                    point_slip[c, 0] = ds0
                if dn1 >= 0.0:
                    point_slip[c, 1] = ds1
                if damped:
                    rn0, rs0, rn1, rs1 = _pair_differences_in_frame(kinematics, row, 6, tx, ty)
                    dampn0 = damping_beta * k_n * rn0
                    damps0 = damping_beta * k_s * rs0
                    dampn1 = damping_beta * k_n * rn1
                    damps1 = damping_beta * k_s * rs1
                    damping_power = (weight * (dampn0 * rn0 + damps0 * rs0)
                                     + weight * (dampn1 * rn1 + damps1 * rs1))
                    cie_damping_energy[c] += damping_power * dt
                    tn0 += dampn0
                    ts0 += damps0
                    tn1 += dampn1
                    ts1 += damps1
                else:
                    damping_power = 0.0
                if record:
                    cie_damping_power[c] = damping_power
                fx0 = weight * (tn0 * nx + ts0 * tx)
                fy0 = weight * (tn0 * ny + ts0 * ty)
                fx1 = weight * (tn1 * nx + ts1 * tx)
                fy1 = weight * (tn1 * ny + ts1 * ty)
                cie_pair_force[c, 0, 0] = fx0
                cie_pair_force[c, 0, 1] = fy0
                cie_pair_force[c, 1, 0] = fx1
                cie_pair_force[c, 1, 1] = fy1
                continue

        general[n_general] = c
        n_general += 1

    for g in range(n_general):
        c = general[g]
        weight, k_n, k_s, row, tx, ty = _cie_row(c, offset, cie_weight, kn0, ks0, kinematics)
        nx = ty
        ny = -tx
        reference_length = 2.0 * weight

        # Per point k (two scalars each, not an array per CIE): stored energy
        # before and after the step, work at the old traction, fracture and friction increments,
        # whether it is far (beyond the release distance), and its nodal force.
        psi_old_0 = 0.0
        psi_old_1 = 0.0
        psi_0 = 0.0
        psi_1 = 0.0
        work_old_0 = 0.0
        work_old_1 = 0.0
        fracture_0 = 0.0
        fracture_1 = 0.0
        friction_0 = 0.0
        friction_1 = 0.0
        far_0 = False
        far_1 = False
        damping_power = 0.0
        force_x0 = 0.0
        force_y0 = 0.0
        force_x1 = 0.0
        force_y1 = 0.0
        any_point_released = point_released[c, 0] != 0 or point_released[c, 1] != 0
        for k in range(2):
            dx = kinematics[row, 2 + 2 * k]
            dy = kinematics[row, 3 + 2 * k]
            delta_n = dx * nx + dy * ny
            delta_s = dx * tx + dy * ty
            if point_released[c, k] != 0:
                # a released point gives no force: its faces interact by contact only
                point_separation[c, k, 0] = delta_n
                point_separation[c, k, 1] = delta_s
                continue
            vx = kinematics[row, 6 + 2 * k]
            vy = kinematics[row, 7 + 2 * k]
            rate_n = vx * nx + vy * ny
            rate_s = vx * tx + vy * ty

            delta_n_old = point_separation[c, k, 0]
            delta_s_old = point_separation[c, k, 1]
            if point_initiated[c, k] == 0:
                # intact: k delta, as stored in a recorded step (see ``record``)
                traction_n_old = k_n * delta_n_old
                traction_s_old = k_s * delta_s_old
            else:
                traction_n_old = point_traction[c, k, 0]
                traction_s_old = point_traction[c, k, 1]
            if (point_initiated[c, k] == 0 and _initiation_excess(
                    delta_n, delta_s, k_n, k_s, tensile_strength, cohesion,
                    tan_friction_angle)[0] < 0.0):
                # Intact and below the initiation surface (most points, most steps): the law is
                # linear, so the trapezoidal work is the change of stored energy and nothing is
                # dissipated. The same tractions and state as _traction_separation gives, with
                # its damage variables neither read nor written (memory is most of the cost).
                damage = 0.0
                tn = k_n * delta_n
                ts = k_s * delta_s
                if delta_n >= 0.0:
                    point_slip[c, k] = delta_s
                psi_old = _stored_energy(delta_n_old, delta_s_old, 0.0, 0.0, k_n, k_s)
                psi = _stored_energy(delta_n, delta_s, 0.0, 0.0, k_n, k_s)
                fracture_increment = 0.0
                friction_increment = 0.0
            else:
                psi_old = _stored_energy(delta_n_old, delta_s_old, point_damage[c, k],
                                         point_slip[c, k], k_n, k_s)
                (tn, ts, initiated, new_mode, damage, dm0, teff0, dmf, dm_max, slip, psi,
                 fracture_increment, friction_increment) = _traction_separation(
                    delta_n, delta_s, delta_n_old, delta_s_old, traction_n_old,
                    traction_s_old, k_n, k_s, tensile_strength, cohesion, tan_friction_angle,
                    fracture_energy_1, fracture_energy_2, mixed_law, mixed_exponent, friction,
                    point_initiated[c, k], point_damage[c, k], point_dm0[c, k],
                    point_teff0[c, k], point_dmf[c, k], point_dm_max[c, k], point_slip[c, k])
                point_initiated[c, k] = initiated
                point_damage[c, k] = damage
                point_dm0[c, k] = dm0
                point_teff0[c, k] = teff0
                point_dmf[c, k] = dmf
                point_dm_max[c, k] = dm_max
                point_slip[c, k] = slip
                if new_mode != 0 and cie_failure_mode[c] == 0:
                    cie_failure_mode[c] = new_mode
            point_traction[c, k, 0] = tn
            point_traction[c, k, 1] = ts
            point_separation[c, k, 0] = delta_n
            point_separation[c, k, 1] = delta_s

            # stiffness-proportional damping on the separation rates only
            if delta_n > 0.0:
                damping_n = damping_beta * (1.0 - damage) * k_n * rate_n
            else:
                damping_n = damping_beta * k_n * rate_n
            damping_s = damping_beta * (1.0 - damage) * k_s * rate_s
            damping_power += weight * (damping_n * rate_n + damping_s * rate_s)

            work_old = 0.5 * (traction_n_old * (delta_n - delta_n_old)
                              + traction_s_old * (delta_s - delta_s_old))
            far = (abs(delta_s) > release_fraction * reference_length
                   or delta_n > release_fraction * reference_length)
            fx = weight * ((tn + damping_n) * nx + (ts + damping_s) * tx)
            fy = weight * ((tn + damping_n) * ny + (ts + damping_s) * ty)
            if k == 0:
                psi_old_0 = psi_old
                psi_0 = psi
                work_old_0 = work_old
                fracture_0 = fracture_increment
                friction_0 = friction_increment
                far_0 = far
                force_x0 = fx
                force_y0 = fy
            else:
                psi_old_1 = psi_old
                psi_1 = psi
                work_old_1 = work_old
                fracture_1 = fracture_increment
                friction_1 = friction_increment
                far_1 = far
                force_x1 = fx
                force_y1 = fy

        if cie_failure_step[c] < 0 and point_damage[c, 0] >= 1.0 and point_damage[c, 1] >= 1.0:
            cie_failure_step[c] = step
        # (only where something was dissipated: an untouched slot costs no memory traffic)
        if fracture_0 + fracture_1 != 0.0:
            cie_fracture_energy[c] += weight * (fracture_0 + fracture_1)

        if cie_failure_step[c] >= 0 and (far_0 or far_1 or any_point_released):
            # Released in this step: it applies no force, so the work done on it in this step is the
            # trapezoid with a zero end traction, and everything it held (the stored energy of the
            # previous step plus that work, less this step's fracture increment) is dissipated.
            # A failed CIE with a point released earlier no longer has matching faces.
            cie_released[c] = 1
            cie_friction_energy[c] += weight * ((work_old_0 + work_old_1) + (psi_old_0 + psi_old_1)
                                                - (fracture_0 + fracture_1))
            cie_elastic_energy[c] = 0.0
            cie_damping_power[c] = 0.0
            for k in range(2):
                cie_pair_force[c, k, 0] = 0.0
                cie_pair_force[c, k, 1] = 0.0
            for k in range(2):
                point_traction[c, k, 0] = 0.0
                point_traction[c, k, 1] = 0.0
            n_changed += _changes_surfaces(c, step, cie_failure_step, cie_released,
                                           point_released)
            continue

        # A fully damaged point whose faces have moved apart by the release distance while the other
        # point still holds (a hinge) is released on its own, with the same bookkeeping as a whole
        # CIE: far from its partner the mid-line frame no longer says which side is which (a hinge
        # swung open by half a turn reads as mm of compression), so from now on its faces meet by
        # contact, which measures penetration on the faces themselves.
        if far_0 and point_damage[c, 0] >= 1.0 and point_released[c, 0] == 0:
            point_released[c, 0] = 1
            friction_0 = work_old_0 + psi_old_0 - fracture_0
            psi_0 = 0.0
            force_x0 = 0.0
            force_y0 = 0.0
            point_traction[c, 0, 0] = 0.0
            point_traction[c, 0, 1] = 0.0
        if far_1 and point_damage[c, 1] >= 1.0 and point_released[c, 1] == 0:
            point_released[c, 1] = 1
            friction_1 = work_old_1 + psi_old_1 - fracture_1
            psi_1 = 0.0
            force_x1 = 0.0
            force_y1 = 0.0
            point_traction[c, 1, 0] = 0.0
            point_traction[c, 1, 1] = 0.0

        if friction_0 + friction_1 != 0.0:
            cie_friction_energy[c] += weight * (friction_0 + friction_1)
        cie_elastic_energy[c] = weight * (psi_0 + psi_1)
        cie_damping_power[c] = damping_power
        cie_damping_energy[c] += damping_power * dt
        # f_int = dpsi/dx: +F on face B, -F on face A (only +F is stored)
        cie_pair_force[c, 0, 0] = force_x0
        cie_pair_force[c, 0, 1] = force_y0
        cie_pair_force[c, 1, 0] = force_x1
        cie_pair_force[c, 1, 1] = force_y1
        n_changed += _changes_surfaces(c, step, cie_failure_step, cie_released, point_released)
    return n_changed


@njit(cache=True)
def _cohesive_forces_serial(step, position, velocity, cie_nodes, cie_weight, kn0, ks0,
                            tensile_strength, cohesion, tan_friction_angle, fracture_energy_1,
                            fracture_energy_2, mixed_law, mixed_exponent, friction,
                            damping_beta, release_fraction,
                            point_initiated, point_damage, point_dm0, point_teff0, point_dmf,
                            point_dm_max, point_slip, point_traction, point_separation,
                            point_released, cie_failure_step, cie_failure_mode, cie_released,
                            cie_fracture_energy, cie_friction_energy, cie_elastic_energy,
                            cie_damping_power, cie_pair_force):
    """All CIEs in one call of :func:`_cie_forces` (for tests and small runs)."""
    _cie_forces(0, cie_nodes.shape[0], step, position, velocity, cie_nodes, cie_weight, kn0,
                ks0, tensile_strength, cohesion, tan_friction_angle, fracture_energy_1,
                fracture_energy_2, mixed_law, mixed_exponent, friction, damping_beta,
                release_fraction,
                point_initiated, point_damage, point_dm0, point_teff0, point_dmf,
                point_dm_max, point_slip, point_traction, point_separation,
                point_released, cie_failure_step, cie_failure_mode, cie_released,
                cie_fracture_energy, cie_friction_energy, cie_elastic_energy,
                cie_damping_power, np.zeros(cie_nodes.shape[0]), 0.0, cie_pair_force, True)


@njit(cache=True)
def _traction_separation_path(delta_path, kn0, ks0, tensile_strength, cohesion,
                              tan_friction_angle, fracture_energy_1, fracture_energy_2,
                              mixed_law, mixed_exponent, friction,
                              traction, damage, fracture_energy, friction_energy,
                              elastic_energy, slip):
    """Drive one point from the undeformed state through ``delta_path``; fill the outputs.

    Returns ``(initiation_mode, initiation_index)`` (0 and -1 if it never initiates).
    """
    initiated = 0
    point_damage = 0.0
    dm0 = 0.0
    teff0 = 0.0
    dmf = 0.0
    dm_max = 0.0
    point_slip = 0.0
    delta_n_old = 0.0
    delta_s_old = 0.0
    traction_n_old = 0.0
    traction_s_old = 0.0
    fracture_sum = 0.0
    friction_sum = 0.0
    initiation_mode = 0
    initiation_index = -1
    for i in range(delta_path.shape[0]):
        delta_n = delta_path[i, 0]
        delta_s = delta_path[i, 1]
        (tn, ts, initiated, new_mode, point_damage, dm0, teff0, dmf, dm_max, point_slip, psi,
         fracture_increment, friction_increment) = _traction_separation(
            delta_n, delta_s, delta_n_old, delta_s_old, traction_n_old, traction_s_old,
            kn0, ks0, tensile_strength, cohesion, tan_friction_angle, fracture_energy_1,
            fracture_energy_2, mixed_law, mixed_exponent, friction,
            initiated, point_damage, dm0, teff0, dmf, dm_max, point_slip)
        if new_mode != 0:
            initiation_mode = new_mode
            initiation_index = i
        fracture_sum += fracture_increment
        friction_sum += friction_increment
        traction[i, 0] = tn
        traction[i, 1] = ts
        damage[i] = point_damage
        fracture_energy[i] = fracture_sum
        friction_energy[i] = friction_sum
        elastic_energy[i] = psi
        slip[i] = point_slip
        delta_n_old = delta_n
        delta_s_old = delta_s
        traction_n_old = tn
        traction_s_old = ts
    return initiation_mode, initiation_index


# ---------------------------------------------------------------------------------------------
# Public wrappers
# ---------------------------------------------------------------------------------------------


def _real(value, name):
    """``value`` as a finite float, or TypeError/ValueError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


@dataclass(frozen=True)
class CohesiveLaw:
    """Parameters of the cohesive law, validated on construction.

    Attributes
    ----------
    tensile_strength : float
        ``T`` (Pa), > 0 and below ``cohesion / tan(friction_angle)``.
    cohesion : float
        ``c`` (Pa), > 0.
    friction_angle_deg : float
        Friction angle of the initiation criterion (degrees), in [0, 90).
    fracture_energy_1, fracture_energy_2 : float
        Mode I and mode II fracture energies ``GI``, ``GII`` (J/m^2), > 0.
    mixed_law : {'bk', 'power'}
        Mixed-mode toughness law: Benzeggagh-Kenane ``Gc = GI + (GII - GI) B^eta`` or power law
        ``Gc = [((1 - B) / GI)^eta + (B / GII)^eta]^(-1/eta)``, ``B`` the shear mode ratio.
    mixed_exponent : float
        ``eta`` (1), > 0.
    friction : float
        Coulomb coefficient ``mu`` (1) of a damaged or failed interface in compression, >= 0.
    damping_beta : float
        Stiffness-proportional damping coefficient (s), >= 0.
    release_fraction : float
        A failed CIE is released (its faces become contact surfaces) once ``|ds|`` or ``dn`` at
        either point exceeds this fraction of its reference length (1), > 0.

    Raises
    ------
    TypeError, ValueError
        With a message naming the configuration key (``cohesive.tensile_strength``, ...).
    """

    tensile_strength: float
    cohesion: float
    friction_angle_deg: float
    fracture_energy_1: float
    fracture_energy_2: float
    mixed_law: str = "bk"
    mixed_exponent: float = 2.0
    friction: float = 0.5
    damping_beta: float = 0.0
    release_fraction: float = 0.5

    def __post_init__(self):
        checks = (
            ("tensile_strength", "cohesive.tensile_strength", "> 0"),
            ("cohesion", "cohesive.cohesion", "> 0"),
            ("friction_angle_deg", "cohesive.friction_angle", "[0, 90)"),
            ("fracture_energy_1", "cohesive.fracture_energy_mode_1", "> 0"),
            ("fracture_energy_2", "cohesive.fracture_energy_mode_2", "> 0"),
            ("mixed_exponent", "cohesive.mixed_mode.exponent", "> 0"),
            ("friction", "friction", ">= 0"),
            ("damping_beta", "damping_beta", ">= 0"),
            ("release_fraction", "cohesive.release_fraction", "> 0"),
        )
        for attribute, key, allowed in checks:
            value = _real(getattr(self, attribute), key)
            ok = {"> 0": value > 0.0, ">= 0": value >= 0.0,
                  "[0, 90)": 0.0 <= value < 90.0}[allowed]
            if not ok:
                raise ValueError(f"{key} must be {allowed}, got {value}")
            object.__setattr__(self, attribute, value)
        if self.mixed_law not in MIXED_LAW_CODES:
            raise ValueError(
                f"cohesive.mixed_mode.law must be one of {sorted(MIXED_LAW_CODES)}, "
                f"got {self.mixed_law!r}")
        limit = self.tensile_strength_limit
        if self.tensile_strength >= limit:
            raise ValueError(
                f"cohesive.tensile_strength = {self.tensile_strength} Pa must be below "
                f"cohesive.cohesion / tan(cohesive.friction_angle) = {limit} Pa (otherwise the "
                "Mohr-Coulomb line reaches zero shear strength before the tension cut-off)")

    @property
    def tan_friction_angle(self) -> float:
        """``tan(phi)`` of the initiation criterion (1)."""
        return math.tan(math.radians(self.friction_angle_deg))

    @property
    def tensile_strength_limit(self) -> float:
        """``c / tan(phi)`` (Pa), the bound that ``tensile_strength`` must stay below."""
        tan_phi = self.tan_friction_angle
        return math.inf if tan_phi == 0.0 else self.cohesion / tan_phi

    @property
    def mixed_law_code(self) -> int:
        """Integer code of ``mixed_law`` for the kernels (0 'bk', 1 'power')."""
        return MIXED_LAW_CODES[self.mixed_law]

    def toughness(self, mode_ratio):
        """Mixed-mode toughness ``Gc`` (J/m^2) for the shear mode ratio ``B`` in [0, 1]."""
        mode_ratio = _real(mode_ratio, "mode_ratio")
        if not 0.0 <= mode_ratio <= 1.0:
            raise ValueError(f"mode_ratio must be in [0, 1], got {mode_ratio}")
        return float(_mixed_mode_toughness(mode_ratio, self.fracture_energy_1,
                                           self.fracture_energy_2, self.mixed_law_code,
                                           self.mixed_exponent))

    def kernel_arguments(self):
        """Scalars in the order ``_cie_forces`` takes them after ``ks0``."""
        return (self.tensile_strength, self.cohesion, self.tan_friction_angle,
                self.fracture_energy_1, self.fracture_energy_2, self.mixed_law_code,
                self.mixed_exponent, self.friction, self.damping_beta, self.release_fraction)


_POINT_FLOAT_FIELDS = ("point_damage", "point_dm0", "point_teff0", "point_dmf", "point_dm_max",
                       "point_slip")


@dataclass
class CohesiveState:
    """State of ``n_cie`` cohesive interface elements (struct of arrays).

    Each CIE has two integration points ``k = 0`` (node pair a0/b0) and ``k = 1`` (a1/b1).

    Attributes
    ----------
    point_initiated : (n_cie, 2) int8
        1 once the initiation criterion has been met at the point.
    point_damage : (n_cie, 2) float64
        Damage ``D`` in [0, 1] (1), never decreasing.
    point_dm0 : (n_cie, 2) float64
        Effective separation at onset ``dm0`` (m), in the energy norm
        ``sqrt(<dn>^2 + (ks0 / kn0) ds^2)``.
    point_teff0 : (n_cie, 2) float64
        Work-conjugate effective traction at onset ``teff0 = kn0 dm0`` (Pa).
    point_dmf : (n_cie, 2) float64
        Effective separation at complete failure ``dmf = 2 Gc / teff0`` (m).
    point_dm_max : (n_cie, 2) float64
        Largest effective separation reached since onset (m).
    point_slip : (n_cie, 2) float64
        Friction slip ``s_p`` of the damaged part (m).
    point_traction : (n_cie, 2, 2) float64
        Last step's tractions ``(tn, ts)`` (Pa), without damping.
    point_separation : (n_cie, 2, 2) float64
        Last step's separations ``(dn, ds)`` (m), local frame.
    point_released : (n_cie, 2) int8
        Non-zero once the point, fully damaged, has moved beyond the release distance from its
        partner while the CIE had not failed (a hinge about its other point); it then gives no
        force and its faces are contact surfaces. 1 in the step it happens, 2 once the contact
        surfaces have been refreshed (as ``cie_released``).
    cie_failure_step : (n_cie,) int64
        Step at which both points reached ``D = 1``; -1 while not failed.
    cie_failure_mode : (n_cie,) int8
        0 not initiated yet, 1 tension-initiated, 2 shear-initiated (from the first point to
        initiate).
    cie_released : (n_cie,) int8
        1 once failed and its faces no longer match; it then gives no force (contact only).
    cie_fracture_energy : (n_cie,) float64
        Cumulative fracture dissipation (J/m).
    cie_friction_energy : (n_cie,) float64
        Cumulative friction dissipation (J/m), including the energy held when released.
    cie_elastic_energy : (n_cie,) float64
        Current stored elastic energy (J/m).
    cie_damping_power : (n_cie,) float64
        Current damping power (W/m), >= 0.
    cie_pair_force : (n_cie, 2, 2) float64
        Internal nodal force (N/m) of the last step on face B's node of each node pair,
        ``(b0, b1)``; face A's node carries its negative (the forces of a CIE sum to zero pair
        by pair). Half the corner forces, half the memory traffic: the time-step driver's
        gather adds or subtracts them. :meth:`corner_force` gives all four corners.
    """

    point_initiated: np.ndarray
    point_damage: np.ndarray
    point_dm0: np.ndarray
    point_teff0: np.ndarray
    point_dmf: np.ndarray
    point_dm_max: np.ndarray
    point_slip: np.ndarray
    point_traction: np.ndarray
    point_separation: np.ndarray
    point_released: np.ndarray
    cie_failure_step: np.ndarray
    cie_failure_mode: np.ndarray
    cie_released: np.ndarray
    cie_fracture_energy: np.ndarray
    cie_friction_energy: np.ndarray
    cie_elastic_energy: np.ndarray
    cie_damping_power: np.ndarray
    cie_pair_force: np.ndarray

    @classmethod
    def empty(cls, n_cie):
        """Intact, unloaded state for ``n_cie`` CIEs."""
        if isinstance(n_cie, (bool, np.bool_)) or not isinstance(n_cie, (int, np.integer)):
            raise TypeError(f"n_cie must be an integer, got {type(n_cie).__name__}")
        if n_cie < 0:
            raise ValueError(f"n_cie must be >= 0, got {n_cie}")
        n = int(n_cie)
        return cls(
            point_initiated=np.zeros((n, 2), dtype=np.int8),
            point_damage=np.zeros((n, 2)),
            point_dm0=np.zeros((n, 2)),
            point_teff0=np.zeros((n, 2)),
            point_dmf=np.zeros((n, 2)),
            point_dm_max=np.zeros((n, 2)),
            point_slip=np.zeros((n, 2)),
            point_traction=np.zeros((n, 2, 2)),
            point_separation=np.zeros((n, 2, 2)),
            point_released=np.zeros((n, 2), dtype=np.int8),
            cie_failure_step=np.full(n, -1, dtype=np.int64),
            cie_failure_mode=np.zeros(n, dtype=np.int8),
            cie_released=np.zeros(n, dtype=np.int8),
            cie_fracture_energy=np.zeros(n),
            cie_friction_energy=np.zeros(n),
            cie_elastic_energy=np.zeros(n),
            cie_damping_power=np.zeros(n),
            cie_pair_force=np.zeros((n, 2, 2)),
        )

    @property
    def n_cie(self) -> int:
        """Number of CIEs."""
        return self.point_damage.shape[0]

    @property
    def cie_damage(self) -> np.ndarray:
        """Reported damage of each CIE, the mean of its two points (n_cie,) (1)."""
        return self.point_damage.mean(axis=1)

    @property
    def cie_failed(self) -> np.ndarray:
        """True for CIEs whose two points are fully damaged (n_cie,) bool."""
        return self.cie_failure_step >= 0

    def corner_force(self) -> np.ndarray:
        """Internal nodal force (N/m) of the last step on each corner, in the order of
        ``cie_nodes`` ``(a0, a1, b1, b0)``, shape (n_cie, 4, 2)."""
        face_b = self.cie_pair_force
        return np.stack([-face_b[:, 0], -face_b[:, 1], face_b[:, 1], face_b[:, 0]], axis=1)

    def validate(self, n_cie=None):
        """Check every field's dtype and shape; raise TypeError/ValueError naming it."""
        n = self.n_cie if n_cie is None else n_cie
        expected = {name: (np.float64, (n, 2)) for name in _POINT_FLOAT_FIELDS}
        expected.update({
            "point_initiated": (np.int8, (n, 2)),
            "point_traction": (np.float64, (n, 2, 2)),
            "point_separation": (np.float64, (n, 2, 2)),
            "point_released": (np.int8, (n, 2)),
            "cie_failure_step": (np.int64, (n,)),
            "cie_failure_mode": (np.int8, (n,)),
            "cie_released": (np.int8, (n,)),
            "cie_fracture_energy": (np.float64, (n,)),
            "cie_friction_energy": (np.float64, (n,)),
            "cie_elastic_energy": (np.float64, (n,)),
            "cie_damping_power": (np.float64, (n,)),
            "cie_pair_force": (np.float64, (n, 2, 2)),
        })
        for name, (dtype, shape) in expected.items():
            array = getattr(self, name)
            if not isinstance(array, np.ndarray) or array.dtype != dtype:
                raise TypeError(f"state.{name} must be a {np.dtype(dtype).name} array")
            if array.shape != shape:
                raise ValueError(f"state.{name} must have shape {shape}, got {array.shape}")
            if not array.flags.c_contiguous:
                raise ValueError(f"state.{name} must be C-contiguous")

    def copy(self):
        """Deep copy."""
        return CohesiveState(**{name: getattr(self, name).copy()
                                for name in self.__dataclass_fields__})


def penalty_stiffness(youngs_modulus, poisson_ratio, element_size, penalty_factor):
    """Penalty stiffnesses of a CIE, ``kn0 = beta E / h`` and ``ks0 = beta G / h``.

    Parameters
    ----------
    youngs_modulus : float
        ``E`` (Pa), > 0.
    poisson_ratio : float
        ``nu`` (1), in (-1, 0.5).
    element_size : float or array_like
        Local element size ``h`` (m), > 0; an array gives per-CIE stiffnesses.
    penalty_factor : float
        ``beta`` (1), > 0.

    Returns
    -------
    kn0, ks0 : float or ndarray
        Normal and shear penalties (Pa/m), shaped like ``element_size``; ``G = E / (2 (1 + nu))``.
    """
    youngs_modulus = _real(youngs_modulus, "youngs_modulus")
    poisson_ratio = _real(poisson_ratio, "poisson_ratio")
    penalty_factor = _real(penalty_factor, "penalty_factor")
    if youngs_modulus <= 0.0:
        raise ValueError(f"youngs_modulus must be > 0, got {youngs_modulus}")
    if not -1.0 < poisson_ratio < 0.5:
        raise ValueError(f"poisson_ratio must be in (-1, 0.5), got {poisson_ratio}")
    if penalty_factor <= 0.0:
        raise ValueError(f"penalty_factor must be > 0, got {penalty_factor}")
    size = np.asarray(element_size, dtype=np.float64)
    if not np.all(np.isfinite(size)) or np.any(size <= 0.0):
        raise ValueError("element_size must be finite and > 0")
    shear_modulus = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    kn0 = penalty_factor * youngs_modulus / size
    ks0 = penalty_factor * shear_modulus / size
    if size.ndim == 0:
        return float(kn0), float(ks0)
    return kn0, ks0


def _per_cie(value, n_cie, name):
    """A positive penalty given as a scalar or an (n_cie,) array, as a float64 array."""
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be real, got dtype {array.dtype}")
    if array.ndim == 0:
        array = np.full(n_cie, float(array))
    elif array.shape != (n_cie,):
        raise ValueError(f"{name} must be a scalar or have shape ({n_cie},), got {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.all(np.isfinite(array)) or np.any(array <= 0.0):
        raise ValueError(f"{name} must be finite and > 0")
    return array


def cohesive_forces(position, velocity, cie_nodes, cie_weight, kn0, ks0, params, state, step):
    """Advance every CIE by one step (serial loop) and return its internal nodal forces.

    Parameters
    ----------
    position, velocity : (n_node, 2) array_like
        Current nodal positions (m) and velocities (m/s).
    cie_nodes : (n_cie, 4) integer array_like
        ``(a0, a1, b1, b0)`` node indices of each CIE.
    cie_weight : (n_cie,) array_like
        Integration weight ``L0 / 2`` (m), > 0.
    kn0, ks0 : float or (n_cie,) array_like
        Penalty stiffnesses (Pa/m), > 0.
    params : CohesiveLaw
        Law parameters.
    state : CohesiveState
        Updated in place.
    step : int
        Step index, recorded as the failure step, >= 0.

    Returns
    -------
    (n_cie, 4, 2) ndarray
        Internal force (N/m) on each corner in the order of ``cie_nodes`` (a copy of
        ``state.corner_force()``). Their sum over a CIE is zero.
    """
    if not isinstance(params, CohesiveLaw):
        raise TypeError(f"params must be a CohesiveLaw, got {type(params).__name__}")
    if not isinstance(state, CohesiveState):
        raise TypeError(f"state must be a CohesiveState, got {type(state).__name__}")
    if isinstance(step, (bool, np.bool_)) or not isinstance(step, (int, np.integer)):
        raise TypeError(f"step must be an integer, got {type(step).__name__}")
    if step < 0:
        raise ValueError(f"step must be >= 0, got {step}")
    position = np.asarray(position)
    velocity = np.asarray(velocity)
    for name, array in (("position", position), ("velocity", velocity)):
        if array.dtype.kind not in "iuf":
            raise TypeError(f"{name} must be real, got dtype {array.dtype}")
        if array.ndim != 2 or array.shape[1] != 2:
            raise ValueError(f"{name} must have shape (n_node, 2), got {array.shape}")
    if velocity.shape != position.shape:
        raise ValueError(f"velocity must have the shape of position {position.shape}, "
                         f"got {velocity.shape}")
    position = np.ascontiguousarray(position, dtype=np.float64)
    velocity = np.ascontiguousarray(velocity, dtype=np.float64)
    cie_nodes = np.asarray(cie_nodes)
    if cie_nodes.dtype.kind not in "iu":
        raise TypeError(f"cie_nodes must be an integer array, got dtype {cie_nodes.dtype}")
    if cie_nodes.ndim != 2 or cie_nodes.shape[1] != 4:
        raise ValueError(f"cie_nodes must have shape (n_cie, 4), got {cie_nodes.shape}")
    n_cie = cie_nodes.shape[0]
    if n_cie and (cie_nodes.min() < 0 or cie_nodes.max() >= position.shape[0]):
        raise ValueError(f"cie_nodes must index nodes in [0, {position.shape[0]})")
    cie_nodes = np.ascontiguousarray(cie_nodes, dtype=np.int64)
    cie_weight = np.asarray(cie_weight)
    if cie_weight.dtype.kind not in "iuf":
        raise TypeError(f"cie_weight must be real, got dtype {cie_weight.dtype}")
    if cie_weight.shape != (n_cie,):
        raise ValueError(f"cie_weight must have shape ({n_cie},), got {cie_weight.shape}")
    cie_weight = np.ascontiguousarray(cie_weight, dtype=np.float64)
    if not np.all(np.isfinite(cie_weight)) or np.any(cie_weight <= 0.0):
        raise ValueError("cie_weight must be finite and > 0")
    kn0 = _per_cie(kn0, n_cie, "kn0")
    ks0 = _per_cie(ks0, n_cie, "ks0")
    state.validate(n_cie)

    _cohesive_forces_serial(
        np.int64(step), position, velocity, cie_nodes, cie_weight, kn0, ks0,
        *params.kernel_arguments(),
        state.point_initiated, state.point_damage, state.point_dm0, state.point_teff0,
        state.point_dmf, state.point_dm_max, state.point_slip, state.point_traction,
        state.point_separation, state.point_released, state.cie_failure_step,
        state.cie_failure_mode, state.cie_released, state.cie_fracture_energy,
        state.cie_friction_energy, state.cie_elastic_energy, state.cie_damping_power,
        state.cie_pair_force)
    return state.corner_force()


class TractionSeparationPath(NamedTuple):
    """Response of one integration point along a prescribed separation path.

    Attributes
    ----------
    traction : (k, 2) ndarray
        ``(tn, ts)`` (Pa).
    damage : (k,) ndarray
        Damage ``D`` (1).
    fracture_energy : (k,) ndarray
        Cumulative fracture dissipation per unit interface length (J/m^2).
    friction_energy : (k,) ndarray
        Cumulative friction dissipation per unit interface length (J/m^2).
    elastic_energy : (k,) ndarray
        Stored energy per unit interface length (J/m^2).
    slip : (k,) ndarray
        Friction slip ``s_p`` (m).
    initiation_mode : int
        0 never initiated, 1 tension-, 2 shear-initiated.
    initiation_index : int
        Path index of the step in which it initiated (-1 if never).
    """

    traction: np.ndarray
    damage: np.ndarray
    fracture_energy: np.ndarray
    friction_energy: np.ndarray
    elastic_energy: np.ndarray
    slip: np.ndarray
    initiation_mode: int
    initiation_index: int


def traction_separation_path(delta_path, kn0, ks0, law, full_output=False):
    """Drive one integration point through a prescribed separation path.

    The point starts intact and unloaded at zero separation; row ``i`` of ``delta_path`` is the
    separation after step ``i``.

    Parameters
    ----------
    delta_path : (k, 2) array_like
        Normal (opening positive) and shear separation ``(dn, ds)`` (m) of each step.
    kn0, ks0 : float
        Penalty stiffnesses (Pa/m), > 0.
    law : CohesiveLaw
        Law parameters (``damping_beta`` and ``release_fraction`` play no part here).
    full_output : bool, optional
        If True return a :class:`TractionSeparationPath` with the energies, slip and
        initiation mode as well.

    Returns
    -------
    traction : (k, 2) ndarray
        ``(tn, ts)`` (Pa).
    damage : (k,) ndarray
        Damage (1).
    fracture_energy : (k,) ndarray
        Cumulative fracture dissipation per unit interface length (J/m^2).
    """
    if not isinstance(law, CohesiveLaw):
        raise TypeError(f"law must be a CohesiveLaw, got {type(law).__name__}")
    path = np.asarray(delta_path)
    if path.dtype.kind not in "iuf":
        raise TypeError(f"delta_path must be real, got dtype {path.dtype}")
    if path.ndim != 2 or path.shape[1] != 2:
        raise ValueError(f"delta_path must have shape (k, 2), got {path.shape}")
    path = np.ascontiguousarray(path, dtype=np.float64)
    if not np.all(np.isfinite(path)):
        raise ValueError("delta_path must be finite")
    kn0 = _real(kn0, "kn0")
    ks0 = _real(ks0, "ks0")
    if kn0 <= 0.0 or ks0 <= 0.0:
        raise ValueError(f"kn0 and ks0 must be > 0, got {kn0}, {ks0}")
    n = path.shape[0]
    traction = np.zeros((n, 2))
    damage = np.zeros(n)
    fracture_energy = np.zeros(n)
    friction_energy = np.zeros(n)
    elastic_energy = np.zeros(n)
    slip = np.zeros(n)
    mode, index = _traction_separation_path(
        path, kn0, ks0, *law.kernel_arguments()[:8], traction, damage, fracture_energy,
        friction_energy, elastic_energy, slip)
    if full_output:
        return TractionSeparationPath(traction, damage, fracture_energy, friction_energy,
                                      elastic_energy, slip, int(mode), int(index))
    return traction, damage, fracture_energy
