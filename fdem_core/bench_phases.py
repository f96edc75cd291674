"""Phase timer of the time step, for the benchmark's profile (not used by the solver).

The driver (:func:`fdem_core.solver._advance`) runs every phase of a step inside one compiled
loop, where no clock can be read. To see where a step's time goes, each phase is run here on its
own, with the arrays of a :class:`~fdem_core.simulation.Simulation` in a given state, by a loop
that is the driver's loop for that phase (same kernels, same ``prange`` and scheduling,
:mod:`fdem_core.scheduling`), repeated and timed from Python:

* ``bulk``: internal forces of the quads (:func:`fdem_core.bulk._quad_forces`);
* ``cohesive``: CIE forces (:func:`fdem_core.cohesive._cie_forces`, on a copy of the CIE state,
  so repeating it changes nothing the caller sees);
* ``gather``: the per-node sum of element and CIE corner forces.

  The driver runs these three in one loop over parts of the mesh: each block's CIEs right
  after its elements (their nodes are then in cache), each part's gather right after its
  blocks (their corner forces are then in cache; :func:`fdem_core.solver.gather_parts`). So
  they are timed as the driver runs them, with the loop run three ways (elements only, with
  the CIEs, with the CIEs and the gather): ``cohesive`` and ``gather`` are what each adds;
* ``contact_narrow``: node-to-segment and node-to-wall forces of the current pair list;
* ``contact_broad``: one rebuild of the Verlet pair list (cell grid);
* ``contact_bookkeeping``: what the contact step does around those kernels: clearing the
  contact nodes' forces, their dissipation sums and pair-history copies (in the driver, in the
  scheduled loop of the kernels; timed here in a plain ``prange`` over the contact blocks),
  the (serial) scatter of the pair forces, the wall forces per node and the (serial) wall
  totals;
* ``contact_dashpot``: the dashpot works of the contacts over the second half-step;
* ``integration``: the node moves and the velocity update (without local damping, as in the
  benchmark's cases; with it the driver runs a slower loop with a branch per dof).

The kernels run as in most of the driver's steps: without recording the stresses and stored
energies, which the driver writes in the last step of a call only.

The sum of the per-step phases is compared by the benchmark with the measured step time; the
difference is the serial rest of the driver (contact scatter, wall sums, Verlet check, health
checks) and the Python work between driver calls (contact-surface refreshes after CIE failures).
"""

from __future__ import annotations

import copy
import math
import time

import numba
import numpy as np
from numba import njit, prange

from .bulk import _quad_forces
from .cohesive import _cie_forces
from .contact import _build_candidates, _segment_contacts, _wall_contacts
from .scheduling import COUNTER_STRIDE, reset_shares, take_item
from .solver import (BLOCK, NODE_ITEM_BLOCKS, _clear_contact_forces, _contact_node_bookkeeping,
                     _contact_velocity_update, _dashpot_works, _gathered_forces,
                     _scatter_pair_forces, _undamped_velocity_update,
                     _wall_forces_on_nodes)

__all__ = ["phase_times"]


@njit(parallel=True, cache=True)
def _element_loop_phase(repeats, n_workers, with_cie, with_gather, step, position, velocity,
                        element_nodes, shape_gradient, element_area, hourglass_vector,
                        lame_lambda, shear_modulus, hourglass_stiffness, element_force,
                        element_stress, element_strain_energy, element_damping_power,
                        element_damping_energy, dt, cie_block_start, part_block_start,
                        part_run_ptr, node_runs, cie_nodes, cie_weight, kn0, ks0,
                        tensile_strength, cohesion, tan_phi, g1, g2, mixed_law,
                        mixed_exponent, friction, beta, release_fraction,
                        point_initiated, point_damage, point_dm0, point_teff0, point_dmf,
                        point_dm_max, point_slip, point_traction, point_separation,
                        point_released, cie_failure_step, cie_failure_mode, cie_released,
                        cie_fracture_energy, cie_friction_energy, cie_elastic_energy,
                        cie_damping_power, cie_damping_energy, cie_pair_force, node_elem_ptr,
                        node_elem_entry, node_elem_four, node_cie_ptr, node_cie_entry,
                        own_corner, node_cie_pair, element_corners, cie_pair_forces,
                        internal_force):
    # The driver's element loop (step 3 of _advance), part by part: the elements of each
    # block, then (with_cie) its CIEs, then (with_gather) the gather of the part's nodes and
    # of the boundary nodes. The tables and force arrays are flat views, as the driver passes.
    n_elements = element_nodes.shape[0]
    n_parts = part_block_start.shape[0] - 1
    schedule = np.zeros(n_workers * COUNTER_STRIDE, dtype=np.int64)
    for _ in range(repeats):
        reset_shares(schedule, 0, n_workers)
        for worker in prange(n_workers):
            visit = 0
            while True:
                part, visit = take_item(schedule, 0, worker, visit, n_workers, n_parts)
                if part < 0:
                    break
                for b in range(part_block_start[part], part_block_start[part + 1]):
                    first = b * BLOCK
                    last = min(first + BLOCK, n_elements)
                    _quad_forces(first, last, position, velocity, element_nodes,
                                 shape_gradient, element_area, hourglass_vector, lame_lambda,
                                 shear_modulus, hourglass_stiffness, beta, element_force,
                                 element_stress, element_strain_energy, element_damping_power,
                                 element_damping_energy, dt, False)
                    if with_cie:
                        _cie_forces(cie_block_start[b], cie_block_start[b + 1], step,
                                    position, velocity, cie_nodes, cie_weight, kn0, ks0,
                                    tensile_strength, cohesion, tan_phi, g1, g2, mixed_law,
                                    mixed_exponent, friction, beta, release_fraction,
                                    point_initiated, point_damage, point_dm0, point_teff0,
                                    point_dmf, point_dm_max, point_slip, point_traction,
                                    point_separation, point_released, cie_failure_step,
                                    cie_failure_mode, cie_released, cie_fracture_energy,
                                    cie_friction_energy, cie_elastic_energy,
                                    cie_damping_power, cie_damping_energy, dt, cie_pair_force,
                                    False)
                if with_gather:
                    for r in range(part_run_ptr[part], part_run_ptr[part + 1]):
                        _gathered_forces(node_runs[r, 0], node_runs[r, 1], node_elem_ptr,
                                         node_elem_entry, node_elem_four, node_cie_ptr,
                                         node_cie_entry, own_corner, node_cie_pair,
                                         element_corners, cie_pair_forces, internal_force)
        if with_gather:
            for r in prange(part_run_ptr[n_parts], part_run_ptr[n_parts + 1]):
                _gathered_forces(node_runs[r, 0], node_runs[r, 1], node_elem_ptr,
                                 node_elem_entry, node_elem_four, node_cie_ptr, node_cie_entry,
                                 own_corner, node_cie_pair, element_corners, cie_pair_forces,
                                 internal_force)


@njit(parallel=True, cache=True)
def _narrow_phase(repeats, n_workers, dt, position, velocity, mass, contact_nodes, contact_position,
                  contact_velocity, contact_mass, contact_tributary,
                  contact_size, node_seg_ptr, node_seg_ends, pair_start, pair_seg, pair_segment,
                  pair_seg_size, element_nodes, seg_fan_ptr, seg_fan, normal_penalty,
                  tangential_penalty, friction, contact_damping, pair_ft_old, pair_ft_new,
                  pair_force, pair_xi, pair_gap, pair_state, pair_energy, pair_dissipation,
                  pair_dashpot_force, build_position, verlet_margin, wall_point, wall_normal,
                  wall_velocity, wall_friction,
                  wall_ft_old, wall_ft_new, wall_node_force, wall_node_energy,
                  wall_node_dissipation, wall_node_dashpot_force, wall_node_state):
    n_contact = contact_nodes.shape[0]
    n_blocks = (n_contact + BLOCK - 1) // BLOCK
    schedule = np.zeros(n_workers * COUNTER_STRIDE, dtype=np.int64)
    for _ in range(repeats):
        reset_shares(schedule, 0, n_workers)
        for worker in prange(n_workers):
            visit = 0
            while True:
                b, visit = take_item(schedule, 0, worker, visit, n_workers, n_blocks)
                if b < 0:
                    break
                first = b * BLOCK
                last = min(first + BLOCK, n_contact)
                _segment_contacts(first, last, dt, position, contact_position,
                                  contact_velocity, contact_mass, contact_tributary,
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


@njit(parallel=True, cache=True)
def _contact_bookkeeping_phase(repeats, contact_nodes, contact_force, pair_start, pair_count,
                               pair_node, pair_segment, pair_xi, pair_state, pair_force,
                               pair_dissipation, pair_ft_old, pair_ft_new,
                               contact_dissipation, wall_node_state, wall_node_force,
                               wall_node_dissipation, wall_ft_old, wall_ft_new, wall_force):
    # What the driver's contact step does around the kernels (step 4 of _advance): clear the
    # contact nodes' forces, sum each node's dissipation and copy its pairs' new history (in
    # the kernels' parallel loop), scatter the pair forces (serial), add the wall forces per
    # node (parallel) and sum the wall totals (serial); on scratch copies.
    n_contact = contact_nodes.shape[0]
    for _ in range(repeats):
        for b in prange((n_contact + BLOCK - 1) // BLOCK):
            first = b * BLOCK
            last = min(first + BLOCK, n_contact)
            _clear_contact_forces(first, last, contact_force)
            _contact_node_bookkeeping(first, last, pair_start, pair_dissipation, pair_ft_old,
                                      pair_ft_new, wall_node_state, wall_node_dissipation,
                                      contact_dissipation)
        _scatter_pair_forces(pair_count, pair_node, pair_segment, pair_xi, pair_state,
                             pair_force, contact_force)
        if wall_force.shape[0] > 0:
            _wall_forces_on_nodes(contact_nodes, wall_node_state, wall_ft_old, wall_ft_new,
                                  wall_node_force, contact_force, wall_force)


def _dashpot_phase(repeats, *args):
    # The driver's dashpot works (end of step 6 of _advance), on scratch copies of the
    # dissipations, ``repeats`` times.
    for _ in range(repeats):
        _dashpot_works(*args)


@njit(parallel=True, cache=True)
def _integration_phase(repeats, n_workers, dt, position, velocity, mass, contact_nodes,
                       contact_block_start, contact_position, contact_velocity_previous,
                       contact_mass, contact_force, internal_force):
    # The driver's two node loops (move, with the copy of the contact nodes' position and
    # velocity; velocity update without local damping: every node as if without contact, then
    # the contact nodes, from their copied velocities), on scratch copies, as in a step with
    # contact that does not record (the Verlet check is left out).
    n_nodes = position.shape[0]
    n_blocks = (n_nodes + BLOCK - 1) // BLOCK
    n_items = (n_blocks + NODE_ITEM_BLOCKS - 1) // NODE_ITEM_BLOCKS
    flat_velocity = velocity.reshape(-1)
    flat_internal_force = internal_force.reshape(-1)
    schedule = np.zeros(2 * n_workers * COUNTER_STRIDE, dtype=np.int64)
    for _ in range(repeats):
        reset_shares(schedule, 0, n_workers)
        for worker in prange(n_workers):
            visit = 0
            while True:
                item, visit = take_item(schedule, 0, worker, visit, n_workers, n_items)
                if item < 0:
                    break
                for b in range(item * NODE_ITEM_BLOCKS,
                               min(item * NODE_ITEM_BLOCKS + NODE_ITEM_BLOCKS, n_blocks)):
                    for i in range(b * BLOCK, min(b * BLOCK + BLOCK, n_nodes)):
                        position[i, 0] += dt * velocity[i, 0]
                        position[i, 1] += dt * velocity[i, 1]
                    for j in range(contact_block_start[b], contact_block_start[b + 1]):
                        node = contact_nodes[j]
                        for d in range(2):
                            contact_position[j, d] = position[node, d]
                            contact_velocity_previous[j, d] = velocity[node, d]
        reset_shares(schedule, 1, n_workers)
        for worker in prange(n_workers):
            visit = 0
            while True:
                item, visit = take_item(schedule, 1, worker, visit, n_workers, n_items)
                if item < 0:
                    break
                for b in range(item * NODE_ITEM_BLOCKS,
                               min(item * NODE_ITEM_BLOCKS + NODE_ITEM_BLOCKS, n_blocks)):
                    first = b * BLOCK
                    last = min(first + BLOCK, n_nodes)
                    _undamped_velocity_update(first, last, dt, flat_velocity, flat_velocity,
                                              mass, flat_velocity, False, flat_internal_force,
                                              False)
                    _contact_velocity_update(contact_block_start[b], contact_block_start[b + 1],
                                             dt, contact_nodes, contact_velocity_previous,
                                             contact_force, velocity, contact_mass, velocity,
                                             False, internal_force)


#: Shortest timed interval (s). The CPU time of a thread other than the caller is brought up
#: to date by the kernel at its scheduler ticks (a few ms apart), so over a shorter interval the
#: process's CPU time misses most of a second thread's work (2-thread phases read as if one
#: thread had run them).
MIN_TIMED_SECONDS = 0.05


def _broad_phase(repeats, *args):
    # One rebuild of the pair list (serial, as in the driver), ``repeats`` times.
    for _ in range(repeats):
        _build_candidates(*args)


def _timed(function, repeats, *args):
    """(wall, CPU) seconds per call, over at least ``repeats`` calls and
    :data:`MIN_TIMED_SECONDS`; CPU time is not inflated by other work on the machine."""
    start = time.perf_counter()
    function(1, *args)  # compile or load, and warm the caches
    once = time.perf_counter() - start
    if once < MIN_TIMED_SECONDS / max(repeats, 1):
        repeats = int(math.ceil(MIN_TIMED_SECONDS / max(once, 1e-9)))
    start = time.perf_counter()
    cpu = time.process_time()
    function(repeats, *args)
    return ((time.perf_counter() - start) / repeats, (time.process_time() - cpu) / repeats)


def phase_times(sim, repeats: int = 20) -> dict:
    """Seconds per call of each phase of the time step, in the current state of ``sim``.

    Parameters
    ----------
    sim : Simulation
        A model that has run at least one step (so that its pair list exists). It is not
        changed: the phases that write state work on copies.
    repeats : int
        Calls timed per phase (after one untimed call); more where they would take less than
        :data:`MIN_TIMED_SECONDS`.

    Returns
    -------
    dict
        ``bulk, cohesive, gather, contact_narrow, contact_broad, contact_bookkeeping,
        contact_dashpot, integration``: (wall, CPU)
        seconds per call on the current Numba thread count (CPU time of all the process's
        threads); ``cohesive`` and ``gather`` are what each adds to the driver's element
        loop (the least disturbed of 4 alternating rounds of each variant);
        ``pairs``: candidate pairs of the rebuild.
    """
    from .simulation import _MIXED_LAW_CODE

    law = sim.cohesive
    tan_phi = float(np.tan(np.radians(law.friction_angle)))
    E = sim.material.youngs_modulus
    out = {}
    workers = numba.get_num_threads()  # as the driver is called with
    scratch_force = np.zeros_like(sim.element_force)
    st = copy.deepcopy(sim.cie_state)
    loop_args = (
        sim.step, sim.position, sim.velocity,
        sim.mesh.element_nodes, sim.shape_gradient, sim.element_area, sim.hourglass_vector,
        sim.element_lame_lambda, sim.element_shear_modulus, sim._element_hourglass_stiffness(),
        scratch_force, sim.element_stress.copy(), sim.element_strain_energy.copy(),
        sim._element_damping_power.copy(), sim._element_damping_energy.copy(), sim.dt,
        sim._cie_block_start, sim._part_block_start, sim._part_run_ptr, sim._node_runs,
        sim.mesh.cie_nodes, sim.cie_weight, sim.kn0, sim.ks0, law.tensile_strength,
        law.cohesion, tan_phi, law.fracture_energy_mode_1, law.fracture_energy_mode_2,
        _MIXED_LAW_CODE[law.mixed_mode_law], law.mixed_mode_exponent, sim.contact.friction,
        sim.damping_beta, law.release_fraction, st.point_initiated, st.point_damage,
        st.point_dm0, st.point_teff0, st.point_dmf, st.point_dm_max, st.point_slip,
        st.point_traction, st.point_separation, st.point_released, st.cie_failure_step,
        st.cie_failure_mode, st.cie_released, st.cie_fracture_energy, st.cie_friction_energy,
        st.cie_elastic_energy, st.cie_damping_power, sim._cie_damping_energy.copy(),
        st.cie_pair_force, sim._node_elem_ptr, sim._node_elem_entry,
        sim._node_elem_four.reshape(-1), sim._node_cie_ptr, sim._node_cie_entry,
        sim._own_corner, sim._node_cie_pair.reshape(-1), scratch_force.reshape(-1),
        st.cie_pair_force.reshape(-1), np.zeros(sim._internal_force.size))
    # The CIEs' and the gather's shares are differences of timings of the driver's element
    # loop with and without them: the three variants take turns, and the least disturbed round
    # of each is used, so that other work on the machine does not land in one of them.
    rounds = 4
    variants = {"bulk": (False, False), "with_cie": (True, False), "full": (True, True)}
    runs = {name: [] for name in variants}
    for _ in range(rounds):
        for name, flags in variants.items():
            runs[name].append(_timed(_element_loop_phase, max(1, repeats // rounds), workers,
                                     *flags, *loop_args))
    best = {name: tuple(min(run[k] for run in runs[name]) for k in range(2)) for name in runs}
    out["bulk"] = best["bulk"]
    # what the CIEs, then the gather of the parts and of the boundary nodes, add to the loop
    out["cohesive"] = tuple(best["with_cie"][k] - best["bulk"][k] for k in range(2))
    out["gather"] = tuple(best["full"][k] - best["with_cie"][k] for k in range(2))
    capacity = sim._pair_node.shape[0]
    out["contact_narrow"] = _timed(
        _narrow_phase, repeats, workers, sim.dt, sim.position, sim.velocity, sim.mass,
        sim._contact_nodes, sim.position[sim._contact_nodes], sim.velocity[sim._contact_nodes],
        sim._contact_mass, sim._contact_tributary, sim._contact_size, sim._node_seg_ptr,
        sim._node_seg_end_rows, sim._pair_start, sim._pair_seg, sim._pair_segment,
        sim._pair_seg_size, sim.mesh.element_nodes, sim._seg_fan_ptr, sim._seg_fan,
        sim.contact.normal_penalty_factor * E,
        sim.contact.tangential_penalty_factor * E,
        sim.contact.friction, sim.contact.damping_ratio, sim._pair_ft_old.copy(),
        np.zeros_like(sim._pair_ft_old), np.zeros((capacity, 2)), np.zeros(capacity),
        np.zeros(capacity), np.zeros(capacity, dtype=np.int8), np.zeros(capacity),
        np.zeros((capacity, 2)), np.zeros(capacity), sim._build_position, sim._verlet_margin,
        sim.wall_point, sim.wall_normal,
        sim.wall_velocity, sim.wall_friction, sim._wall_ft_old.copy(),
        np.zeros_like(sim._wall_ft_new), np.zeros_like(sim._wall_node_force),
        np.zeros_like(sim._wall_node_energy), np.zeros_like(sim._wall_node_dissipation),
        np.zeros_like(sim._wall_node_dashpot_force), sim._wall_node_state.copy())

    new_node = np.empty(capacity, dtype=np.int64)
    new_seg = np.empty(capacity, dtype=np.int64)
    args = (sim.position, sim._contact_nodes, sim.seg_nodes, sim.seg_element,
            sim.active_segments, sim.mesh.element_nodes, sim._node_glue, sim._node_element,
            sim._edge_cie, sim.mesh.cie_elements, sim.cie_state.cie_released,
            sim._verlet_margin, new_node, new_seg)
    out["pairs"] = int(_build_candidates(*args))
    out["contact_broad"] = _timed(_broad_phase, repeats, *args)
    out["contact_bookkeeping"] = _timed(
        _contact_bookkeeping_phase, repeats, sim._contact_nodes, sim._contact_force.copy(),
        sim._pair_start, max(int(sim._pair_count[0]), 0), sim._pair_node, sim._pair_segment,
        sim._pair_xi, sim._pair_state, sim._pair_force, sim._pair_dissipation,
        sim._pair_ft_old.copy(), sim._pair_ft_new, sim._contact_dissipation.copy(),
        sim._wall_node_state, sim._wall_node_force, sim._wall_node_dissipation,
        sim._wall_ft_old.copy(), sim._wall_ft_new, np.zeros_like(sim._wall_force))
    out["contact_dashpot"] = _timed(
        _dashpot_phase, repeats, sim.dt, sim.position, sim.velocity,
        sim._contact_velocity_previous, sim._contact_nodes, sim._pair_start,
        sim._pair_segment, sim._pair_xi, sim._pair_state,
        sim._pair_dashpot_force, sim._pair_dissipation.copy(), sim.wall_normal,
        sim.wall_velocity, sim._wall_displacement_step, sim._wall_node_dashpot_force,
        sim._wall_node_dissipation.copy(), sim._wall_node_state,
        sim._contact_dissipation.copy())
    out["integration"] = _timed(_integration_phase, repeats, workers, 0.0, sim.position.copy(),
                                sim.velocity.copy(), sim.mass, sim._contact_nodes,
                                sim._contact_block_start, sim._contact_position.copy(),
                                sim._contact_velocity_previous.copy(), sim._contact_mass,
                                sim._contact_force, sim._internal_force)
    return out
