"""Compaction between four servo walls: densify under pressure, unload to seating, new reference."""

import numpy as np
import pytest

import fdem_core as fc
from fdem_core.compaction import compact_assembly, solid_area, void_ratio

D = 0.01
# A tiny specimen of the default kind: about 15 graded grains (8-16 mm) turned at random.
TINY_RANDOM = {"assembly.width": 0.06, "assembly.height": 0.06, "assembly.elements_per_diameter": 4,
               "assembly.gradation": {"d_min": 0.008, "d_max": 0.016, "curve": "fuller",
                                      "exponent": 0.5}}


def _discs(gap=0.02):
    nodes, quads = fc.mesh_disc(D, D / 5)
    pitch = D * (1 + gap)
    parts = [(nodes + [(i + 0.5) * pitch, (j + 0.5) * pitch], quads)
             for i in range(3) for j in range(3)]
    return fc.combine_meshes(parts), (0.0, 0.0, 3 * pitch, 3 * pitch)


def test_compaction_to_pressure_then_seating():
    mesh, box = _discs()
    e0 = void_ratio((box[2] - box[0]) * (box[3] - box[1]),
                    solid_area(mesh.reference_position, mesh.element_nodes))
    result = compact_assembly(mesh, box, fc.Material(), fc.ContactParameters(friction=0.1),
                              fc.SolverParameters(), compaction_pressure=2e5,
                              target_void_ratio=None, seating_pressure=2e3, mean_diameter=D)
    # unloaded to the seating pressure, at rest
    assert result.pressure == pytest.approx(2e3, rel=0.05)
    # denser than the loose packing, and at the touching density of the lattice of these
    # polygonal discs (pitch: the disc's width along each axis), which it cannot pass by more
    # than the elastic squeeze
    assert result.void_ratio < e0
    disc = mesh.reference_position[mesh.element_nodes[mesh.element_body == 0]].reshape(-1, 2)
    width, height = np.ptp(disc, axis=0)
    touching = width * height / (solid_area(mesh.reference_position, mesh.element_nodes) / 9) - 1
    assert result.void_ratio == pytest.approx(touching, abs=0.003)
    # the compressed state reached the compaction pressure on the way
    assert np.max(result.history["pressure"]) > 0.9 * 2e5
    # the compacted geometry is the new reference: same connectivity, moved nodes, in the box
    assert np.array_equal(result.mesh.element_nodes, mesh.element_nodes)
    assert not np.allclose(result.mesh.reference_position, mesh.reference_position)
    x, y = result.mesh.reference_position.T
    b = result.box
    assert x.min() > b[0] - 1e-6 and x.max() < b[2] + 1e-6
    assert y.min() > b[1] - 1e-6 and y.max() < b[3] + 1e-6


def test_compaction_refuses_bad_input():
    mesh, box = _discs()
    args = dict(material=fc.Material(), contact=fc.ContactParameters(),
                solver=fc.SolverParameters(), mean_diameter=D)
    with pytest.raises(ValueError, match="target_void_ratio"):
        compact_assembly(mesh, box, compaction_pressure=2e5, target_void_ratio=5.0,
                         seating_pressure=2e3, **args)
    with pytest.raises(ValueError, match="target_void_ratio"):
        compact_assembly(mesh, box, compaction_pressure=2e5, target_void_ratio=-0.1,
                         seating_pressure=2e3, **args)
    with pytest.raises(ValueError, match="seating_pressure"):
        compact_assembly(mesh, box, compaction_pressure=2e5, target_void_ratio=None,
                         seating_pressure=3e5, **args)
    with pytest.raises(ValueError, match="inside the box"):
        compact_assembly(mesh, (0.0, 0.0, 0.01, 0.01), compaction_pressure=2e5,
                         target_void_ratio=None, seating_pressure=2e3, **args)


def test_compaction_to_a_target_void_ratio_stops_on_it():
    # The touching square lattice has e = 4/pi - 1 = 0.273; a target above it is reached while
    # the discs still flow, so the walls must stop on it rather than squeeze to the lattice.
    mesh, box = _discs(gap=0.03)
    e0 = void_ratio((box[2] - box[0]) * (box[3] - box[1]),
                    solid_area(mesh.reference_position, mesh.element_nodes))
    target = 0.30
    assert e0 > target + 0.02
    result = compact_assembly(mesh, box, fc.Material(), fc.ContactParameters(friction=0.1),
                              fc.SolverParameters(), compaction_pressure=2e5,
                              target_void_ratio=target, seating_pressure=2e3, mean_diameter=D)
    assert abs(result.void_ratio - target) <= 0.005
    # the packing is unloaded (never compressed further) and at rest
    assert result.pressure <= 1.05 * 2e3
    assert result.history["kinetic_ratio"][-1] < 1e-3
    # the void ratio is measured on the returned reference geometry and box
    b = result.box
    area = (b[2] - b[0]) * (b[3] - b[1])
    solid = solid_area(result.mesh.reference_position, result.mesh.element_nodes)
    assert result.void_ratio == pytest.approx(void_ratio(area, solid), rel=1e-12)


def test_loose_random_cloud_compacts_to_a_load_bearing_packing():
    """A loose cloud of randomly turned grains (void ratio 1.5) is closed, compacted to rest
    under the compaction pressure and unloaded: every wall carries the seating pressure, the
    grains form a contact network, and the fabric and gradation are recorded; its grains touch
    face to face along less than half the perimeter share of the jigsaw of the same seed."""
    from fdem_core.assembly_pipeline import assemble, compact
    from fdem_core.config import load_config

    config = load_config(overrides=TINY_RANDOM)
    loose = assemble(config, 0)
    assert loose.void_ratio > 1.3
    assert loose.attrs["gradation_n_particles"] == loose.n_particles
    compacted = compact(loose, config)
    attrs = compacted.attrs
    seating = config["assembly"]["seating_pressure"]
    assert attrs["load_bearing"] == 1
    assert np.all(attrs["compaction_wall_pressures"] >= 0.5 * seating)
    assert compacted.void_ratio < 0.5 * loose.void_ratio
    # a contact network (grain-grain contacts only: in a box of 15 grains many rest on walls)
    assert attrs["coordination_number"] >= 2.0
    for key in ("face_contact_fraction", "facing_edge_angle_median", "rattler_fraction",
                "gradation_d50", "gradation_requested_d50"):
        assert np.isfinite(attrs[key]), key
    # The same seed cut as a jigsaw (cells shrunk in place) packs its grains face to face.
    jigsaw_config = load_config(overrides={**TINY_RANDOM, "assembly.orientation": "cell"})
    jigsaw = compact(assemble(jigsaw_config, 0), jigsaw_config)
    assert jigsaw.attrs["load_bearing"] == 1
    assert attrs["face_contact_fraction"] < 0.5 * jigsaw.attrs["face_contact_fraction"]
    assert attrs["facing_edge_angle_median"] > 2.0 * jigsaw.attrs["facing_edge_angle_median"]


def test_a_target_looser_than_the_jammed_packing_is_not_load_bearing():
    # the square lattice of discs still flows at e = 0.30 (it jams at 0.273): it is held there
    # and carries less than the seating pressure, which the result says
    mesh, box = _discs(gap=0.03)
    result = compact_assembly(mesh, box, fc.Material(), fc.ContactParameters(friction=0.1),
                              fc.SolverParameters(), compaction_pressure=2e5,
                              target_void_ratio=0.30, seating_pressure=2e3, mean_diameter=D)
    assert not result.load_bearing
    assert np.min(result.wall_pressures) < 0.5 * 2e3
