"""The assembly stages of the experiment (DESIGN §1 steps 1–4): assemble, compact, pair.

Each stage takes and returns :class:`~fdem_core.assembly_io.AssemblyData`, so it can run alone
from files (``python -m fdem_core assemble|compact|pair``) or in a workflow.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .assembly_io import AssemblyData, pair_assemblies
from .compaction import compact_assembly
from .config import ConfigError
from .fabric import fabric_summary
from .generation import generate_particles, loose_void_ratio, mesh_particles, requested_sizes
from .parameters import parameters_from_config

__all__ = ["assemble", "compact", "pair"]


def assemble(config: dict, replicate: int = 0, printer=None) -> AssemblyData:
    """Generate and mesh the loose assembly of replicate ``replicate`` (seed + replicate).

    Returns
    -------
    AssemblyData
        Kind ``'loose'``, in the generation box, with a per-particle mesh quality report in
        ``attrs`` (worst angles and scaled Jacobian over the assembly).
    """
    assembly = config["assembly"]
    if replicate < 0 or replicate >= assembly["replicates"]:
        raise ValueError(f"replicate must be in 0..assembly.replicates-1 = "
                         f"{assembly['replicates'] - 1}, got {replicate}")
    seed = assembly["seed"] + replicate
    particles = generate_particles(config, seed=seed,
                                   lloyd_iterations=assembly["lloyd_iterations"])
    mesh, quality = mesh_particles(particles, assembly["elements_per_diameter"])
    attrs = {
        "quality_min_angle": min(q["min_angle_min"] for q in quality),
        "quality_max_angle": max(q["max_angle_max"] for q in quality),
        "quality_max_aspect_ratio": max(q["aspect_ratio_max"] for q in quality),
        "quality_min_scaled_jacobian": min(q["scaled_jacobian_min"] for q in quality),
    }
    attrs.update(fabric_summary(particles.polygons, particles.diameters))
    if assembly["gradation"] is not None:
        for name, size in zip(("d10", "d50", "d90"),
                              requested_sizes(assembly, (0.1, 0.5, 0.9))):
            attrs[f"gradation_requested_{name}"] = float(size)
    if printer is not None:
        printer(f"assembled replicate {replicate} (seed {seed}): {len(particles.polygons)} "
                f"particles, {mesh.n_elements} quads, loose void ratio "
                f"{loose_void_ratio(particles):.4f}; worst angles "
                f"{attrs['quality_min_angle']:.1f}-{attrs['quality_max_angle']:.1f} deg, "
                f"worst scaled Jacobian {attrs['quality_min_scaled_jacobian']:.3f}; d10 / d50 / "
                f"d90 = {1e3 * attrs['gradation_d10']:.2f} / {1e3 * attrs['gradation_d50']:.2f} / "
                f"{1e3 * attrs['gradation_d90']:.2f} mm, facing-edge angle median "
                f"{attrs['facing_edge_angle_median']:.1f} deg")
    return AssemblyData(mesh=mesh, box=np.asarray(particles.box, dtype=float),
                        void_ratio=loose_void_ratio(particles),
                        particle_diameter=np.asarray(particles.diameters, dtype=float),
                        polygons=[np.asarray(p, dtype=float) for p in particles.polygons],
                        kind="loose", seed=seed, replicate=replicate, config=config,
                        attrs=attrs)


def compact(loose: AssemblyData, config: dict, printer=None) -> AssemblyData:
    """Compact a loose assembly (``assembly`` section) and return it as the new reference.

    The inter-particle friction during compaction is ``assembly.compaction_friction``; the walls
    are frictionless.
    """
    if loose.kind != "loose":
        raise ValueError(f"compact needs a loose assembly, got a {loose.kind!r} one")
    assembly = config["assembly"]
    target = assembly["target_void_ratio"]
    if target is not None and not target < loose.void_ratio:
        key = "assembly.target_void_ratio"
        raise ConfigError(f"{key} = {target} is not below the loose assembly's void ratio "
                          f"{loose.void_ratio:.4f}: allowed is 0 < {key} < {loose.void_ratio:.4f}",
                          [(key, f"must be in (0, {loose.void_ratio:.4f})")])
    material, _, contact, solver = parameters_from_config(config)
    contact = replace(contact, friction=assembly["compaction_friction"])
    result = compact_assembly(
        loose.mesh, loose.box, material, contact, solver,
        compaction_pressure=assembly["compaction_pressure"],
        target_void_ratio=target,
        seating_pressure=assembly["seating_pressure"],
        mean_diameter=float(np.mean(loose.particle_diameter)), printer=printer)
    if printer is not None:
        printer(f"compacted: void ratio {result.void_ratio:.4f} at {result.pressure:.4g} Pa "
                f"after {result.steps} steps ({result.seconds:.1f} s); coordination number "
                f"{result.coordination_number:.2f}, rattlers {100 * result.rattler_fraction:.0f} "
                f"%, {'load-bearing' if result.load_bearing else 'NOT load-bearing'}")
    # Polygon corners are mesh nodes: the outlines follow their nodes into the compacted state.
    polygons = _moved_outlines(loose.polygons, loose.mesh, result.mesh.reference_position)
    attrs = {key: value for key, value in loose.attrs.items()
             if not key.startswith(("facing_edge", "face_contact", "n_neighbour"))}
    attrs.update({"compaction_steps": int(result.steps),
                  "compaction_pressure_final": float(result.pressure),
                  "compaction_wall_pressures": np.asarray(result.wall_pressures, dtype=float),
                  "load_bearing": int(result.load_bearing),
                  "coordination_number": float(result.coordination_number),
                  "rattler_fraction": float(result.rattler_fraction),
                  "loose_void_ratio": float(loose.void_ratio)})
    # The fabric of the prepared specimen (facing edges and face contacts of the packed grains).
    attrs.update({key: value for key, value in fabric_summary(
        polygons, loose.particle_diameter).items() if not key.startswith("gradation_")})
    return AssemblyData(mesh=result.mesh, box=result.box, void_ratio=result.void_ratio,
                        particle_diameter=loose.particle_diameter, polygons=polygons,
                        kind="compacted", seed=loose.seed, replicate=loose.replicate,
                        config=config, attrs=attrs)


def pair(compacted: AssemblyData):
    """The breakable and unbreakable twins of a compacted assembly (same geometry)."""
    if compacted.kind != "compacted":
        raise ValueError(f"pair needs a compacted assembly, got a {compacted.kind!r} one")
    return pair_assemblies(compacted)


def _moved_outlines(polygons, mesh, new_position):
    """Outlines whose corners sit on the nodes they started on, at ``new_position``."""
    node_body = mesh.node_body()
    moved = []
    for body, outline in enumerate(polygons):
        nodes = np.flatnonzero(node_body == body)
        start = mesh.reference_position[nodes]
        nearest = np.argmin(np.linalg.norm(start[None, :, :] - outline[:, None, :], axis=2),
                            axis=1)
        moved.append(new_position[nodes[nearest]].copy())
    return moved
