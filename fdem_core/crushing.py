"""Single-particle crushing test: one breakable particle between two rigid platens (DESIGN §1).

The protocol of ``python -m fdem_core crush`` (configuration section ``crushing``):

1. The particle (:func:`crushing_particle`): a disc, a regular polygon or one particle of an
   assembly file, meshed in quads at ``crushing.elements_per_diameter`` with a cohesive
   interface element (CIE) on every internal edge.
2. The test (:func:`run_crushing`): the particle stands on a fixed bottom platen; the top platen
   moves down at the constant speed ``v = I sqrt(T / rho)`` (``I`` =
   ``crushing.inertial_number``, ``T`` = ``cohesive.tensile_strength``, ``rho`` =
   ``material.density``) until the platen gap has closed by ``crushing.final_displacement``.
   Both platens carry the particle friction ``contact.friction`` (a frictionless platen would
   let the particle squirt out sideways).
3. The output (:func:`crushing_dataset`): one CF run file (:mod:`fdem_core.run_file`) with the
   time series on ``record`` (``platen_displacement``, ``platen_force``, the breakage counts and
   the whole energy ledger), snapshots at the start, at the peak platen force and at the end,
   and the peak force and crushing strength as global attributes.

Units are SI, forces and energies per metre of thickness (plane strain, unit thickness). The
platen force is compressive positive.

Crushing strength
-----------------
``crushing_strength = peak_force / diameter`` (Pa): the peak platen force per unit thickness
(N/m) over the particle diameter (m), the usual 2D counterpart of the 3D characteristic stress
``F / d^2`` of single-particle crushing tests. For a disc split in the Brazilian mode the
tensile stress at the centre is ``2 F / (pi d)``, i.e. ``0.64 x`` this value. The diameter is
``crushing.diameter`` for a disc and a polygon (the polygon's circumscribed circle) and the
particle's equivalent diameter for ``assembly_particle``.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from .assembly_io import AssemblyData
from .config import ConfigError
from .mesh import Mesh, insert_cohesive_elements, make_mesh
from .meshing import mesh_disc, mesh_polygon, polygon_area, regular_polygon
from .parameters import parameters_from_config
from .run_file import (ENERGY_TERMS, Snapshot, breakage_and_energy, run_dataset,
                       stored_energy, take_snapshot)
from .threads import configured_threads
from .simulation import Simulation

__all__ = ["SHAPES", "CrushingParticle", "CrushingResult", "crushing_particle", "run_crushing",
           "crushing_dataset", "ENERGY_TERMS", "ENERGY_WARNING_RATIO"]

SHAPES = ("disc", "polygon", "assembly_particle")

# Above this |energy balance error| / external work the summary warns.
ENERGY_WARNING_RATIO = 0.05
_RECORD_NAMES = ("step", "time", "platen_displacement", "platen_force", "broken_cie",
                 "broken_cie_tensile", "broken_cie_shear", "n_fragments") + ENERGY_TERMS + (
                    "kinetic_energy_ratio",)


@dataclass
class CrushingParticle:
    """The particle of a crushing test, meshed and ready to load.

    Attributes
    ----------
    shape : str
        ``'disc'``, ``'polygon'`` or ``'assembly_particle'``.
    diameter : float
        Diameter used for the crushing strength and the mesh density, m: ``crushing.diameter``
        for a disc or polygon, the particle's equivalent diameter for an assembly particle.
    outline : ndarray of float64, shape (k, 2)
        Counter-clockwise outline (the polygon that was meshed), m.
    mesh : Mesh
        The breakable mesh: quads (body 0) and a CIE on every internal edge.
    particle : int or None
        Index of the particle in its assembly (``assembly_particle`` only).
    source : AssemblyData or None
        The assembly it was taken from (``assembly_particle`` only).
    """

    shape: str
    diameter: float
    outline: np.ndarray
    mesh: Mesh
    particle: int | None = None
    source: AssemblyData | None = None

    @property
    def height(self) -> float:
        """Initial platen gap H0: the particle's extent along y, m."""
        y = self.mesh.reference_position[:, 1]
        return float(y.max() - y.min())


@dataclass
class CrushingResult:
    """What a crushing test produced.

    Attributes
    ----------
    particle : CrushingParticle
    records : dict of str to ndarray
        Time series, each of shape (n_records,), named as in
        :data:`fdem_core.run_file.RECORD_VARIABLES`: ``step``, ``time`` (s),
        ``platen_displacement`` (m, closing of the platen gap), ``platen_force`` (N/m,
        compressive positive, on the moving top platen), ``broken_cie``,
        ``broken_cie_tensile``, ``broken_cie_shear``, ``n_fragments``, the energy ledger
        (:data:`ENERGY_TERMS`, J/m) and ``kinetic_energy_ratio`` (kinetic over stored elastic
        energy; NaN while the stored energy is below 1e-9 of the particle's elastic energy at
        a uniform stress T, as at step 0).
    snapshots : list of Snapshot
        At the start, at the peak platen force (``is_peak``) and at the end, in step order
        (one snapshot where two of them fall on the same step). Their ``axial_strain`` is the
        platen displacement over :attr:`CrushingParticle.diameter`.
    box : ndarray of float64, shape (4,)
        The platen box at the start: ``x_min, y_min, x_max, y_max`` of the particle, m.
    platen_speed : float
        Speed of the top platen, m/s.
    time_step : float
        s.
    peak_force : float
        Largest recorded platen force, N/m.
    displacement_at_peak : float
        Platen displacement of that record, m.
    crushing_strength : float
        ``peak_force / diameter``, Pa (see the module docstring).
    energy : dict
        The final energy ledger (:meth:`fdem_core.simulation.Simulation.energy`), J/m.
    steps : int
    seconds : float
        Wall-clock time of the run, s.
    simulation : Simulation
        The model in its final state (per-CIE damage and dissipation, positions, ...).
    """

    particle: CrushingParticle
    records: dict
    snapshots: list
    box: np.ndarray
    platen_speed: float
    time_step: float
    peak_force: float
    displacement_at_peak: float
    crushing_strength: float
    energy: dict
    steps: int
    seconds: float
    simulation: Simulation

    @property
    def broken_cie(self) -> int:
        """Failed CIEs at the end."""
        return int(self.records["broken_cie"][-1])

    @property
    def broken_cie_tensile(self) -> int:
        """Failed CIEs at the end whose failure was tension-initiated."""
        return int(self.records["broken_cie_tensile"][-1])

    @property
    def broken_cie_shear(self) -> int:
        """Failed CIEs at the end whose failure was shear-initiated."""
        return int(self.records["broken_cie_shear"][-1])

    @property
    def n_fragments(self) -> int:
        """Fragments at the end (elements joined by intact CIEs)."""
        return int(self.records["n_fragments"][-1])

    @property
    def energy_balance_error_ratio(self) -> float:
        """Largest ``|energy_balance_error|`` over the records relative to the largest external
        work (NaN while no work was done)."""
        work = float(np.max(self.records["external_work"]))
        error = float(np.max(np.abs(self.records["energy_balance_error"])))
        return error / work if work > 0 else math.nan

    def summary(self) -> str:
        """A few lines for the terminal: peak, strength, breakage, fragments, ledger, and a
        warning when the energy balance error exceeded :data:`ENERGY_WARNING_RATIO` of the
        external work (a run that went unstable or lost energy in its bookkeeping)."""
        p = self.particle
        n_cie = p.mesh.n_cie
        lines = [
            f"peak platen force {self.peak_force / 1e3:.4g} kN/m at "
            f"{self.displacement_at_peak * 1e3:.4g} mm; crushing strength F/d = "
            f"{self.crushing_strength / 1e6:.4g} MPa (d = {p.diameter * 1e3:.4g} mm)",
            f"{self.broken_cie} of {n_cie} CIEs failed ({self.broken_cie_tensile} tension-, "
            f"{self.broken_cie_shear} shear-initiated), {self.n_fragments} fragments",
            "energy ledger (J/m): " + ", ".join(
                f"{name} {self.energy[name]:.4g}" for name in ENERGY_TERMS),
            f"{self.steps} steps in {self.seconds:.1f} s",
        ]
        ratio = self.energy_balance_error_ratio
        if ratio > ENERGY_WARNING_RATIO:
            lines.append(f"warning: the energy balance error reached {100 * ratio:.3g} % of the "
                         "external work: do not trust this run's numbers (the record "
                         "energy_balance_error of the run file shows when it happened)")
        return "\n".join(lines)


def _config_error(key: str, message: str) -> ConfigError:
    return ConfigError(f"{key}: {message}", [(key, message)])


def _breakable_mesh(outline: np.ndarray, element_size: float, what: str) -> Mesh:
    try:
        nodes, quads = mesh_polygon(outline, element_size)
    except ValueError as exc:
        raise ValueError(f"{what} cannot be meshed: {exc}") from exc
    return insert_cohesive_elements(make_mesh(nodes, quads))


def _nearest_to_box_centre(assembly: AssemblyData) -> int:
    box = assembly.box
    centre = np.array([0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])])
    centroids = np.array([_centroid(outline) for outline in assembly.polygons])
    return int(np.argmin(np.linalg.norm(centroids - centre, axis=1)))


def _centroid(outline: np.ndarray) -> np.ndarray:
    """Area centroid of a polygon, m."""
    x, y = outline[:, 0], outline[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    return np.array([np.sum((x + xn) * cross), np.sum((y + yn) * cross)]) / (6.0 * area)


def crushing_particle(config: dict, assembly: AssemblyData | None = None,
                      particle: int | None = None) -> CrushingParticle:
    """Build and mesh the particle of ``config['crushing']``.

    Parameters
    ----------
    config : dict
        A complete, validated configuration (:func:`fdem_core.config.load_config`).
    assembly : AssemblyData, optional
        Required for ``crushing.shape = assembly_particle`` (the ``--assembly`` file), refused
        otherwise.
    particle : int, optional
        Index of the particle to take from `assembly` (``--particle``); default the particle
        whose outline centroid is nearest the centre of the assembly's box.

    Returns
    -------
    CrushingParticle
        ``disc``: :func:`fdem_core.meshing.mesh_disc` of ``crushing.diameter``; ``polygon``:
        the regular polygon of ``crushing.n_sides`` sides inscribed in a circle of
        ``crushing.diameter`` (first corner on the +x axis), meshed with
        :func:`fdem_core.meshing.mesh_polygon`; ``assembly_particle``: the particle's outline
        (``AssemblyData.polygons``) in the assembly's coordinates, meshed with ``mesh_polygon``
        at the particle's equivalent diameter over ``crushing.elements_per_diameter``. The quad
        edge length is ``diameter / crushing.elements_per_diameter`` in every case.

    Raises
    ------
    ConfigError
        Naming ``crushing.shape`` for an assembly particle without an assembly (or an assembly
        given for another shape), and ``crushing.final_displacement`` when it is not below the
        particle's diameter and initial height (the platen gap).
    ValueError
        For a `particle` index out of range, or an outline that cannot be meshed.
    """
    crushing = config["crushing"]
    shape = crushing["shape"]
    if shape not in SHAPES:
        raise _config_error("crushing.shape", f"{shape!r} is not one of {', '.join(SHAPES)}")
    epd = crushing["elements_per_diameter"]
    index = None
    if shape == "assembly_particle":
        if assembly is None:
            raise _config_error("crushing.shape", "assembly_particle needs an assembly file "
                                "to take the particle from (--assembly FILE)")
        if not isinstance(assembly, AssemblyData):
            raise TypeError(f"assembly must be an AssemblyData, got {type(assembly).__name__}")
        n = assembly.n_particles
        if particle is None:
            index = _nearest_to_box_centre(assembly)
        else:
            if isinstance(particle, bool) or not isinstance(particle, (int, np.integer)):
                raise TypeError(f"particle (--particle) must be an integer, got {particle!r}")
            index = int(particle)
            if not 0 <= index < n:
                raise ValueError(f"particle (--particle) = {index} is out of range: the "
                                 f"assembly has {n} particles, 0..{n - 1}")
        diameter = float(assembly.particle_diameter[index])
        outline = np.asarray(assembly.polygons[index], dtype=np.float64).copy()
        mesh = _breakable_mesh(outline, diameter / epd, f"particle {index} of the assembly")
    else:
        if assembly is not None:
            raise _config_error("crushing.shape", f"an assembly (--assembly) is only used with "
                                f"shape assembly_particle, but the shape is {shape!r}")
        if particle is not None:
            raise _config_error("crushing.shape", f"a particle index (--particle) is only "
                                f"used with shape assembly_particle, but the shape is {shape!r}")
        diameter = float(crushing["diameter"])
        if shape == "disc":
            nodes, quads = mesh_disc(diameter, diameter / epd)
            # mesh_disc's polygon: its corners are the boundary nodes on the circumcircle.
            radius = np.hypot(nodes[:, 0], nodes[:, 1])
            outline = nodes[np.isclose(radius, 0.5 * diameter, rtol=1e-9, atol=0.0)]
            outline = outline[np.argsort(np.arctan2(outline[:, 1], outline[:, 0]))]
            mesh = insert_cohesive_elements(make_mesh(nodes, quads))
        else:
            outline = regular_polygon(diameter, crushing["n_sides"])
            mesh = _breakable_mesh(outline, diameter / epd,
                                   f"the {crushing['n_sides']}-sided polygon")
    result = CrushingParticle(shape=shape, diameter=diameter, outline=outline, mesh=mesh,
                              particle=index, source=assembly if index is not None else None)
    final = crushing["final_displacement"]
    limit = min(diameter, result.height)
    if not final < limit:
        what = ("the particle's diameter" if diameter <= result.height
                else "the particle's initial height (the platen gap H0)")
        raise _config_error(
            "crushing.final_displacement",
            f"{final:g} m is not allowed: it must be below {what}, {limit:.6g} m")
    return result


def run_crushing(config: dict, particle: CrushingParticle, printer=None,
                 progress_every: float = 10.0, n_records: int | None = None) -> CrushingResult:
    """Crush ``particle`` between two rigid platens (the protocol of the module docstring).

    Parameters
    ----------
    config : dict
        A complete, validated configuration; sections ``material``, ``cohesive``, ``contact``,
        ``crushing`` and ``solver`` are used.
    particle : CrushingParticle
        From :func:`crushing_particle`.
    printer : callable, optional
        Receives a header line, progress lines (platen displacement reached, force, breakage,
        steps/s, time left) at most every `progress_every` seconds of wall-clock time, and the
        summary. None: silent.
    progress_every : float
        s.
    n_records : int, optional
        Record about this many times over the run instead of every ``solver.record_every``
        steps (the demo's coarse time series).

    Returns
    -------
    CrushingResult
        Records every ``solver.record_every`` steps and at steps 0 and the last; snapshots at
        the start, at the record of the largest platen force and at the end.
    """
    material, cohesive, contact, solver = parameters_from_config(config)
    crushing = config["crushing"]
    with configured_threads(config):
        return _run(config, crushing, particle, material, cohesive, contact, solver, printer,
                    progress_every, n_records)


def _run(config, crushing, particle, material, cohesive, contact, solver, printer,
         progress_every, n_records):
    mesh = particle.mesh
    diameter = particle.diameter
    sim = Simulation(mesh, material, cohesive, contact, solver)
    ref = mesh.reference_position
    box = np.array([ref[:, 0].min(), ref[:, 1].min(), ref[:, 0].max(), ref[:, 1].max()])
    speed = crushing["inertial_number"] * math.sqrt(cohesive.tensile_strength
                                                    / material.density)
    top = sim.add_wall((0.0, box[3]), (0.0, -1.0), velocity=(0.0, -speed),
                       friction=contact.friction)
    bottom = sim.add_wall((0.0, box[1]), (0.0, 1.0), friction=contact.friction)
    final = crushing["final_displacement"]
    total_steps = max(1, int(math.ceil(final / (speed * sim.dt))))
    if n_records is not None:
        record_every = max(1, int(math.ceil(total_steps / n_records)))
    else:
        record_every = int(config["solver"]["record_every"])
    gap0 = box[3] - box[1]
    if printer is not None:
        printer(f"{particle.shape} d = {diameter * 1e3:.4g} mm: {mesh.n_elements} quads, "
                f"{mesh.n_cie} CIEs, dt = {sim.dt:.3e} s, platen speed {speed:.4g} m/s, "
                f"{total_steps} steps to {final * 1e3:.4g} mm")

    # Below this stored energy (J/m; 1e-9 of the particle's elastic energy at a uniform stress
    # T) the kinetic energy ratio is a ratio of round-off values and is recorded as NaN.
    particle_area = float(np.sum(sim.element_area))
    stored_floor = 1e-9 * 0.5 * cohesive.tensile_strength**2 / material.youngs_modulus \
        * particle_area
    records = {name: [] for name in _RECORD_NAMES}
    snapshots: list[Snapshot] = []
    peak = {"force": -math.inf, "displacement": 0.0, "snapshot": None}

    def displacement() -> float:
        return float(gap0 - (sim.wall_point[top, 1] - sim.wall_point[bottom, 1]))

    def record():
        u = displacement()
        force = sim.wall_normal_force(top)
        values, ledger = breakage_and_energy(sim)
        stored = stored_energy(ledger)
        values.update({
            "step": sim.step, "time": sim.time, "platen_displacement": u,
            "platen_force": force,
            "kinetic_energy_ratio": (ledger["kinetic_energy"] / stored if stored > stored_floor
                                     else math.nan),
        })
        for name in _RECORD_NAMES:
            records[name].append(values[name])
        if force > peak["force"]:
            peak.update(force=force, displacement=u,
                        snapshot=take_snapshot(sim, u / diameter, is_peak=True))

    # Progress rates count from the first record on: the first call also compiles (or loads) the
    # kernels.
    clock = {"start": time.perf_counter(), "step": 0}
    last_print = [clock["start"]]

    def progress(_sim=None):
        now = time.perf_counter()
        if printer is None or now - last_print[0] < progress_every:
            return
        last_print[0] = now
        rate = (sim.step - clock["step"]) / max(now - clock["start"], 1e-9)
        left = (total_steps - sim.step) / max(rate, 1e-9)
        printer(f"  u = {displacement() * 1e3:.4g} of {final * 1e3:.4g} mm "
                f"({100.0 * sim.step / total_steps:3.0f} %), F = "
                f"{sim.wall_normal_force(top) / 1e3:.4g} kN/m, broken CIEs "
                f"{int(sim.cie_failed.sum())}, {rate:,.0f} steps/s, about {left:.0f} s left")

    sim.run(0)  # evaluates the start (forces, energies) without a step
    record()
    snapshots.append(take_snapshot(sim, 0.0))
    clock["start"] = start = last_print[0] = time.perf_counter()
    while sim.step < total_steps:
        sim.run(min(record_every, total_steps - sim.step), progress=progress,
                progress_every=progress_every)
        record()
        progress()
    seconds = time.perf_counter() - start
    end = take_snapshot(sim, displacement() / diameter)
    for snapshot in (peak["snapshot"], end):
        if snapshot.step == snapshots[-1].step:
            # the same instant twice: keep one snapshot, marked as the peak if it is one
            snapshots[-1].is_peak = snapshots[-1].is_peak or snapshot.is_peak
        else:
            snapshots.append(snapshot)

    arrays = {name: np.asarray(values) for name, values in records.items()}
    result = CrushingResult(
        particle=particle, records=arrays, snapshots=snapshots, box=box, platen_speed=speed,
        time_step=sim.dt, peak_force=float(peak["force"]),
        displacement_at_peak=float(peak["displacement"]),
        crushing_strength=float(peak["force"] / diameter), energy=sim.energy(),
        steps=sim.step, seconds=seconds, simulation=sim)
    if printer is not None:
        printer(result.summary())
    return result


def crushing_dataset(result: CrushingResult, config: dict,
                     command: Sequence[str] | str | None = None) -> xr.Dataset:
    """The CF run file of a crushing test (write it with :func:`fdem_core.run_file.write_run`).

    The particle is stored as a one-particle ``breakable`` assembly in the platen box at the
    start (``box``); its ``initial_void_ratio`` is that of the particle in this box,
    ``(box area - particle area) / particle area``, a geometric figure only (a single particle
    has no packing). Snapshot coordinate ``snapshot_axial_strain`` is the platen displacement
    over the particle diameter. Global attributes, besides the CF and provenance ones and the
    full ``configuration``: ``shape``, ``diameter`` (m), ``peak_force`` (N/m),
    ``displacement_at_peak`` (m), ``crushing_strength`` (Pa, peak force over diameter per unit
    thickness), ``platen_speed`` (m/s), ``time_step`` (s) and, for an assembly particle,
    ``particle`` (its index in the assembly).

    Parameters
    ----------
    result : CrushingResult
    config : dict
        The full run configuration.
    command : sequence of str or str, optional
        For ``history`` (default ``sys.argv``).

    Returns
    -------
    xarray.Dataset
    """
    p = result.particle
    source = p.source
    particle_area = abs(polygon_area(p.outline))
    box = result.box
    box_area = float((box[2] - box[0]) * (box[3] - box[1]))
    assembly = AssemblyData(
        mesh=p.mesh, box=box.copy(), void_ratio=max(box_area - particle_area, 0.0)
        / particle_area, particle_diameter=np.array([p.diameter]),
        polygons=[p.outline.copy()], kind="breakable",
        seed=source.seed if source is not None else 0,
        replicate=source.replicate if source is not None else 0, config=copy.deepcopy(config))
    attrs = {
        "shape": p.shape,
        "diameter": float(p.diameter),
        "peak_force": float(result.peak_force),
        "displacement_at_peak": float(result.displacement_at_peak),
        "crushing_strength": float(result.crushing_strength),
        "platen_speed": float(result.platen_speed),
        "time_step": float(result.time_step),
        "comment": "single-particle crushing test between rigid platens, plane strain, per "
                   "metre of thickness; diameter in m, peak_force in N/m, displacement_at_peak "
                   "in m, crushing_strength = peak_force / diameter in Pa, platen_speed in m/s, "
                   "time_step in s; snapshot_axial_strain = platen displacement / diameter",
    }
    if p.particle is not None:
        attrs["particle"] = np.int64(p.particle)
    ds = run_dataset(assembly, result.records, result.snapshots, config,
                     title=f"single-particle crushing test ({p.shape}, d = "
                           f"{p.diameter * 1e3:.4g} mm)",
                     command=command, attrs=attrs)
    ds["initial_void_ratio"].attrs["long_name"] = (
        "void ratio of the particle in the platen box at the start, (box area - particle "
        "area) / particle area")
    ds["snapshot_axial_strain"].attrs["long_name"] = (
        "platen displacement over the particle diameter at the snapshot")
    ds["snapshot_is_peak"].attrs["long_name"] = (
        "1 for the snapshot taken at the peak platen force, else 0")
    return ds
