"""Energy is not created when CIEs fail: the three mechanisms found in breakable runs.

Each test is a two- to four-element set-up that reproduces one mechanism seen in a breakable
biaxial run (energy balance error -504 J/m, 1058 % of the external work) or in single-disc
crushing (an error of 7000 times the external work):

1. Fragments of one particle that meet again at a vertex they shared. The contact search
   excluded a node from every segment ending at a twin of it (same origin vertex), so once
   the fragments had come apart a node could pass through the other fragment's faces unseen,
   until it came within the Verlet margin of another face with 0.24 mm of overlap.
2. A hinge: a CIE with one point fully damaged and the other intact. Swung open by more than
   half a turn, its mid-line frame flips and the open point reads about 2 L0 of compression,
   held by the undamaged normal penalty kn0 (110 kJ/m in one step in the crushing run).
3. The tributary length of a contact node grows when a CIE next to it fails (its face becomes
   a contact surface), which scaled the stiffness, and so the stored energy, of a platen contact
   in progress with no work done.
"""

import numpy as np
import pytest

from fdem_core import (
    CohesiveParameters,
    ContactParameters,
    Simulation,
    SolverParameters,
    insert_cohesive_elements,
    make_mesh,
    mesh_rectangle,
)

H = 1e-3  # element size, m


def breakable(width, height, nx, ny, origin=(0.0, 0.0)):
    return insert_cohesive_elements(make_mesh(*mesh_rectangle(width, height, nx, ny, origin)))


def element_near(sim, point):
    """Index of the element whose centroid is nearest ``point``."""
    centroid = sim.mesh.reference_position[sim.mesh.element_nodes].mean(axis=1)
    return int(np.argmin(np.linalg.norm(centroid - np.asarray(point), axis=1)))


def corner_at(sim, element, point):
    """The node of ``element`` at the reference position ``point``."""
    nodes = sim.mesh.element_nodes[element]
    distance = np.linalg.norm(sim.mesh.reference_position[nodes] - np.asarray(point), axis=1)
    return int(nodes[np.argmin(distance)])


def test_fragments_meeting_at_their_former_vertex_are_in_contact():
    """A node of a fragment that entered another fragment at their common vertex is pushed out.

    Four quads around the origin, all CIEs released (the quads moved apart diagonally). The
    lower-left quad is then moved back, in small steps, until its corner (a twin, by origin, of
    the upper-right quad's corner) is 20 um inside the upper-right quad; nothing else overlaps.
    The contact must see it: a force on that node pointing out of the upper-right quad, and
    stored contact energy 0.5 kn l g^2 for that one node.
    """
    mesh = breakable(2 * H, 2 * H, 2, 2, origin=(-H, -H))
    sim = Simulation(mesh, cohesive=CohesiveParameters(),
                     contact=ContactParameters(damping_ratio=0.0),
                     solver=SolverParameters(damping_kind="none"))
    elements = {key: element_near(sim, (sx * H / 2, sy * H / 2))
                for key, (sx, sy) in {"ll": (-1, -1), "lr": (1, -1), "ur": (1, 1),
                                      "ul": (-1, 1)}.items()}
    spread = 0.6 * H  # > release_fraction * L0 along both axes: every CIE fails and is released
    for key, element in elements.items():
        direction = {"ll": (-1, -1), "lr": (1, -1), "ur": (1, 1), "ul": (-1, 1)}[key]
        nodes = mesh.element_nodes[element]
        sim.position[nodes] = mesh.reference_position[nodes] + spread * np.array(direction)
    sim.evaluate()
    assert np.all(sim.cie_state.cie_released > 0)

    # Lower-left quad back, its upper-right corner 20 um inside the upper-right quad, near that
    # quad's lower-left corner (its twin by origin) but clear of the other two quads.
    depth = 20e-6
    ll = mesh.element_nodes[elements["ll"]]
    corner = corner_at(sim, elements["ll"], (0.0, 0.0))
    # It goes in as in a run, a little per step (0.5 um, within the 1e-3 h a contact may deepen
    # by beyond its motion): found there at once it would start from an offset at that depth
    # (tests/test_contact_kernels.py::test_a_node_found_deep_inside_starts_from_an_offset).
    for reached in np.linspace(-depth, depth, 81):
        target = np.array([spread, spread]) + reached
        shift = target - mesh.reference_position[corner]
        sim.position[ll] = mesh.reference_position[ll] + shift
        force = sim.evaluate()

    ur_bottom_left = sim.position[corner_at(sim, elements["ur"], (0.0, 0.0))]
    assert np.allclose(sim.position[corner] - ur_bottom_left, depth)
    kn = sim.contact.normal_penalty_factor * sim.material.youngs_modulus / sim.node_size[corner]
    # pushed out of the upper-right quad, down by its bottom face and to the left by its left
    # face, each with (kn / 2) l depth in one pass (l = H, the node's tributary length)
    push = 0.5 * kn * H * depth
    assert force[corner, 0] < -0.5 * push and force[corner, 1] < -0.5 * push
    ledger = sim.energy()
    # two-pass penalty (half per pass) on each of the two faces the node is 20 um behind; the
    # node's tributary length is H (two faces of H / 2), so 2 * 0.5 * (kn / 2) * H * depth^2
    expected = 0.5 * kn * H * depth**2
    assert ledger["contact_energy"] == pytest.approx(expected, rel=0.05)


def test_hinge_swung_past_half_a_turn_conserves_energy():
    """A quad swinging about the intact point of a half-failed CIE, past half a turn, undamped.

    Quad A is held; quad B swings counter-clockwise about their common top corner (the intact
    integration point, a hinge), the bottom point being fully damaged. B's far edge lands on
    A's top edge after half a turn and B bounces back. Nothing is damped, so the ledger must
    balance to the leapfrog's own fluctuation (the kinetic energy is read at mid-step
    velocities), 0.4 % of the initial kinetic energy here once the impact has set both quads
    ringing; with the mid-line frame flipped at half a turn the open point read 2 mm of
    compression and the error was 1e8 times the initial kinetic energy.
    """
    mesh = breakable(2 * H, H, 2, 1, origin=(-H, 0.0))
    sim = Simulation(mesh, cohesive=CohesiveParameters(),
                     contact=ContactParameters(damping_ratio=0.0),
                     solver=SolverParameters(damping_kind="none"))
    a = element_near(sim, (-H / 2, H / 2))
    b = element_near(sim, (H / 2, H / 2))
    sim.fix_nodes(mesh.element_nodes[a])
    st = sim.cie_state
    hinge_point = 1 if np.allclose(mesh.reference_position[mesh.cie_nodes[0, 1]], (0.0, H)) else 0
    bottom_point = 1 - hinge_point
    # the bottom point fully damaged (as if opened past dmf earlier), the hinge point intact
    law = sim.cohesive
    dm0 = law.tensile_strength / sim.kn0[0]
    st.point_initiated[0, bottom_point] = 1
    st.point_damage[0, bottom_point] = 1.0
    st.point_dm0[0, bottom_point] = dm0
    st.point_teff0[0, bottom_point] = law.tensile_strength
    st.point_dmf[0, bottom_point] = 2.0 * law.fracture_energy_mode_1 / law.tensile_strength
    st.point_dm_max[0, bottom_point] = st.point_dmf[0, bottom_point]
    omega = 1500.0  # rad/s: a tip speed of 2 m/s
    hinge = np.array([0.0, H])
    nodes = mesh.element_nodes[b]
    arm = mesh.reference_position[nodes] - hinge
    sim.velocity[nodes] = omega * np.stack([-arm[:, 1], arm[:, 0]], axis=1)
    kinetic0 = 0.5 * float(np.sum(sim.mass[nodes, None] * sim.velocity[nodes] ** 2))

    swing = int(1.3 * np.pi / omega / sim.dt)  # past half a turn, onto A and back
    largest_cohesive = 0.0
    for _ in range(20):
        sim.run(swing // 20)
        largest_cohesive = max(largest_cohesive, sim.energy()["cohesive_energy"])
    ledger = sim.energy()
    assert abs(ledger["energy_balance_error"]) < 1e-2 * kinetic0
    # only the hinge point stores energy (3 % of kinetic0 at the impact)
    assert largest_cohesive < 0.1 * kinetic0
    far_corner = corner_at(sim, b, (H, 0.0))
    # B went past half a turn: its far bottom corner came over to A's side, above A
    assert sim.position[far_corner, 1] > H
    # the open point let go once beyond the release distance; the hinge still holds
    assert st.point_released[0, bottom_point] > 0 and st.point_released[0, hinge_point] == 0
    assert st.point_damage[0, hinge_point] < 1.0


def test_cie_failing_next_to_a_platen_contact_creates_no_energy():
    """Two quads pressed on a rigid platen and pulled apart: the CIE between them fails.

    Its faces become contact surfaces, so the tributary length of the two face nodes that rest
    on the platen doubles (H / 2 to H). The platen contacts in progress keep the length they
    started with, so the failure adds no stored energy: the ledger balances against the work
    of the applied loads.
    """
    mesh = breakable(2 * H, H, 2, 1, origin=(-H, 0.0))
    cohesive = CohesiveParameters(tensile_strength=1e6, cohesion=3e6,
                                  fracture_energy_mode_1=1.0, fracture_energy_mode_2=5.0)
    sim = Simulation(mesh, cohesive=cohesive, contact=ContactParameters(damping_ratio=0.5),
                     solver=SolverParameters(damping_kind="stiffness",
                                         damping_coefficient=0.2))
    sim.add_wall((0.0, 0.0), (0.0, 1.0))
    ref = mesh.reference_position
    top = np.flatnonzero(np.isclose(ref[:, 1], H))
    left = np.flatnonzero(np.isclose(ref[:, 0], -H))
    right = np.flatnonzero(np.isclose(ref[:, 0], H))
    press = 2e3  # N/m per top node, 8 kN/m in all: about 8 MPa under the platen
    pull = 0.8 * cohesive.tensile_strength * H  # N/m on each side: the CIE fails in tension
    sim.applied_force[top, 1] = -press
    sim.applied_force[left, 0] = -pull / len(left)
    sim.applied_force[right, 0] = pull / len(right)

    face_bottom = [int(n) for n in mesh.cie_nodes[0] if np.isclose(ref[n, 1], 0.0)]
    tributary0 = sim.node_tributary[face_bottom].copy()
    errors = []
    while not sim.cie_failed[0]:
        assert sim.step < 5000, "the CIE did not fail"
        sim.run(10)
        errors.append(sim.energy()["energy_balance_error"])
    for _ in range(20):
        sim.run(10)
        errors.append(sim.energy()["energy_balance_error"])
    np.testing.assert_allclose(sim.node_tributary[face_bottom], 2 * tributary0)
    # the face nodes were on the platen when the CIE failed, and still are
    index = np.searchsorted(sim._contact_nodes, face_bottom)
    assert np.all(sim._wall_node_energy[index, 0] > 0)
    ledger = sim.energy()
    # 1.7e-4 of the external work with the contact lengths held; 3.6e-2 when the two platen
    # contacts took the doubled length at once (their stored energy doubled)
    assert max(abs(e) for e in errors) < 1e-3 * ledger["external_work"]
