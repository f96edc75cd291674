"""Regenerate ``biaxial_sample.nc``: the small compacted packing the biaxial tests shear.

25 discs inscribed in the cells of a seeded Voronoi assembly (0.05 m box), meshed at four
elements per diameter, compacted between servo walls at 200 kPa with friction 0.1 and unloaded
to 5 kPa (fdem_core.compaction). Discs, not the Voronoi polygons: a handful of polygons re-tile
into a near gap-free block that carries load as columns, not as a granular packing. Takes about
two minutes; run from the repository root::

    python tests/data/make_biaxial_sample.py
"""

from pathlib import Path

import numpy as np

import fdem_core as fc
from fdem_core.assembly_io import AssemblyData, write_assembly
from fdem_core.compaction import compact_assembly
from fdem_core.config import load_config
from fdem_core.generation import generate_particles

SEED = 2


def inscribed_radius(polygon):
    """Radius of the largest circle about the centroid inside a convex polygon (m)."""
    centre = polygon.mean(axis=0)
    edges = np.roll(polygon, -1, axis=0) - polygon
    to_centre = centre - polygon
    distance = np.abs(edges[:, 0] * to_centre[:, 1] - edges[:, 1] * to_centre[:, 0])
    return float(np.min(distance / np.linalg.norm(edges, axis=1)))


def main(out=Path(__file__).with_name("biaxial_sample.nc")):
    config = load_config(overrides={"assembly": {"width": 0.05, "height": 0.05,
                                                 "n_particles": 25}})
    cells = generate_particles(config, seed=SEED)
    rng = np.random.default_rng(0)
    parts, outlines, diameters = [], [], []
    for polygon in cells.polygons:
        centre = polygon.mean(axis=0)
        d = 2 * inscribed_radius(polygon) * 0.98
        nodes, quads = fc.mesh_disc(d, d / 4, seed=int(rng.integers(1 << 30)))
        parts.append((nodes + centre, quads))
        outlines.append(fc.regular_polygon(d, 12) + centre)
        diameters.append(d)
    mesh = fc.combine_meshes(parts)
    result = compact_assembly(mesh, cells.box, fc.Material(), fc.ContactParameters(friction=0.1),
                              fc.SolverParameters(), compaction_pressure=2e5,
                              target_void_ratio=None, seating_pressure=5e3,
                              mean_diameter=float(np.mean(diameters)))
    moved = [result.mesh.reference_position[np.argmin(np.linalg.norm(
        mesh.reference_position[:, None, :] - o[None, :, :], axis=2), axis=0)] for o in outlines]
    write_assembly(out, AssemblyData(
        mesh=result.mesh, box=result.box, void_ratio=result.void_ratio,
        particle_diameter=np.array(diameters), polygons=moved, kind="compacted", seed=SEED),
        command="python tests/data/make_biaxial_sample.py")
    print(f"wrote {out}: e = {result.void_ratio:.4f}, {mesh.n_elements} quads")


if __name__ == "__main__":
    main()
