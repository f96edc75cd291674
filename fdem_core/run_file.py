"""Run files: one CF netCDF per test run (DESIGN §5), written once the run is complete.

A run file holds

* the mesh and particle variables of the assembly the run started from (as in an assembly
  file, :mod:`fdem_core.assembly_io`; the assembly's scalar void ratio is renamed
  ``initial_void_ratio`` because ``void_ratio`` is a time series here),
* time series on dimension ``record`` (:data:`RECORD_VARIABLES` names every one the package
  writes, with units and long name),
* snapshots on dimension ``snapshot`` (coordinate ``snapshot_axial_strain``): node positions,
  element stresses, CIE damage, fragment ids and the contact network as a CF contiguous ragged
  array (``contact_count`` with ``sample_dimension = "contact"``).

Signs follow the soil-mechanics convention of the outputs: compressive stresses and contact
normal forces are positive.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from .assembly_io import AssemblyData, assembly_dataset
from .files import write_atomically

__all__ = ["ENERGY_TERMS", "RECORD_VARIABLES", "SNAPSHOT_VARIABLES", "Snapshot",
           "breakage_and_energy", "stored_energy", "take_snapshot", "run_dataset", "write_run"]

J_PER_M = "J m-1"

# name -> (units, long_name) of every time series a run file may hold (dimension ``record``).
RECORD_VARIABLES = {
    "step": ("1", "time step number"),
    "time": ("s", "simulated time"),
    "axial_strain": ("1", "axial strain (H0 - H) / H0 from the start of shear"),
    "volumetric_strain": ("1", "volumetric (area) strain (A0 - A) / A0, compression positive"),
    "sigma_1": ("Pa", "major principal stress, platen force over mean width"),
    "sigma_3": ("Pa", "minor principal stress on the lateral boundary"),
    "deviatoric_stress": ("Pa", "deviatoric stress q = sigma_1 - sigma_3"),
    "mean_stress": ("Pa", "mean stress p = (sigma_1 + sigma_3) / 2"),
    "mobilized_friction_angle": ("degree",
                                 "mobilized friction angle asin(q / (sigma_1 + sigma_3))"),
    "void_ratio": ("1", "void ratio (A - A_solid) / A_solid"),
    "coordination_number": ("1", "mean number of contacts per particle, 2 N_c / N_p"),
    "broken_cie": ("1", "number of failed cohesive interface elements"),
    "broken_cie_tensile": ("1", "failed cohesive interface elements, tension-initiated"),
    "broken_cie_shear": ("1", "failed cohesive interface elements, shear-initiated"),
    "n_fragments": ("1", "number of fragments (elements joined by intact interfaces)"),
    "external_work": (J_PER_M, "work of the boundaries and applied loads"),
    "strain_energy": (J_PER_M, "elastic strain energy of the bulk elements"),
    "cohesive_energy": (J_PER_M, "elastic energy of the cohesive interface elements"),
    "contact_energy": (J_PER_M, "elastic energy of the contact penalty springs"),
    "fracture_energy": (J_PER_M, "energy dissipated by cohesive fracture"),
    "friction_energy": (J_PER_M, "energy dissipated by friction"),
    "damping_energy": (J_PER_M, "energy dissipated by numerical and contact damping"),
    "kinetic_energy": (J_PER_M, "kinetic energy"),
    "energy_balance_error": (J_PER_M,
                             "initial energy + external work - (stored + dissipated + kinetic)"),
    "kinetic_energy_ratio": ("1", "kinetic energy over stored elastic energy (quasi-static "
                                  "indicator)"),
    "unbalanced_force_ratio": ("1", "mean out-of-balance nodal force over mean contact normal "
                                    "force (quasi-static indicator)"),
    "membrane_axial_force": ("N m-1", "compressive axial force the membrane carries into the "
                                      "platens (mean of both), included in sigma_1"),
    "membrane_strain_energy": (J_PER_M, "elastic strain energy of the membrane, included in "
                                        "strain_energy"),
    "platen_displacement": ("m", "closing of the platen gap"),
    "platen_force": ("N m-1", "compressive normal force on the moving platen"),
}

# name -> (dimensions, units, long_name) of the snapshot variables.
SNAPSHOT_VARIABLES = {
    "snapshot_step": (("snapshot",), "1", "time step of the snapshot"),
    "snapshot_is_peak": (("snapshot",), "1",
                         "1 for the snapshot taken at the peak deviatoric stress, else 0"),
    "node_position": (("snapshot", "node", "xy"), "m", "current node position"),
    "element_stress": (("snapshot", "element", "component"), "Pa",
                       "Cauchy stress of each element, compression positive"),
    "cie_damage": (("snapshot", "cie"), "1", "damage of each cohesive interface element"),
    "cie_fracture_energy": (("snapshot", "cie"), "J m-1",
                            "fracture energy dissipated by each cohesive interface element"),
    "cie_failure_mode": (("snapshot", "cie"), "1",
                         "damage initiation mode of each cohesive interface element: 0 not "
                         "initiated, 1 tension, 2 shear"),
    "fragment_id": (("snapshot", "element"), "1", "fragment of each element (zero-based)"),
    "contact_count": (("snapshot",), "1", "number of contacts in the snapshot"),
    "contact_body_a": (("contact",), "1", "particle of the contact's slave node"),
    "contact_body_b": (("contact",), "1",
                       "particle of the contact's master face, or -1 - wall for a wall"),
    "contact_x": (("contact",), "m", "x of the contact point"),
    "contact_y": (("contact",), "m", "y of the contact point"),
    "contact_nx": (("contact",), "1", "x of the unit contact normal, master towards slave"),
    "contact_ny": (("contact",), "1", "y of the unit contact normal, master towards slave"),
    "contact_normal_force": (("contact",), "N m-1", "contact normal force, compression "
                                                    "positive"),
    "contact_tangential_force": (("contact",), "N m-1", "contact tangential force"),
}

# The energy ledger on ``record`` (J/m), in the order of RECORD_VARIABLES.
ENERGY_TERMS = ("external_work", "strain_energy", "cohesive_energy", "contact_energy",
                "fracture_energy", "friction_energy", "damping_energy", "kinetic_energy",
                "energy_balance_error")


def stored_energy(ledger: Mapping) -> float:
    """Stored elastic energy (J/m) of a ledger: bulk strain + cohesive + contact energy."""
    return ledger["strain_energy"] + ledger["cohesive_energy"] + ledger["contact_energy"]


def breakage_and_energy(sim) -> tuple[dict, dict]:
    """The record values every protocol shares, and the ledger they came from.

    Returns
    -------
    values : dict
        ``broken_cie``, ``broken_cie_tensile``, ``broken_cie_shear``, ``n_fragments`` and the
        :data:`ENERGY_TERMS` of ``sim`` (a :class:`~fdem_core.simulation.Simulation`) now.
    ledger : dict
        :meth:`~fdem_core.simulation.Simulation.energy`.
    """
    ledger = sim.energy()
    modes = sim.cie_failure_mode[sim.cie_failed]
    values = {"broken_cie": int(len(modes)), "broken_cie_tensile": int(np.sum(modes == 1)),
              "broken_cie_shear": int(np.sum(modes == 2)),
              "n_fragments": int(sim.fragment_id().max() + 1)}
    values.update({name: ledger[name] for name in ENERGY_TERMS})
    return values, ledger


_CONTACT_FIELDS = {"contact_body_a": "body_a", "contact_body_b": "body_b", "contact_x": "x",
                   "contact_y": "y", "contact_nx": "nx", "contact_ny": "ny",
                   "contact_normal_force": "normal_force",
                   "contact_tangential_force": "tangential_force"}
_INTEGER_NAMES = {"step", "broken_cie", "broken_cie_tensile", "broken_cie_shear", "n_fragments",
                  "snapshot_step", "snapshot_is_peak", "fragment_id", "contact_count",
                  "contact_body_a", "contact_body_b", "cie_failure_mode"}


@dataclass
class Snapshot:
    """The full state of a run at one instant, as stored in the run file.

    Attributes
    ----------
    axial_strain : float
        Axial strain (or, for a crushing test, the platen displacement over the diameter).
    step : int
    is_peak : bool
        Taken at the peak deviatoric stress.
    node_position : ndarray, shape (n_nodes, 2)
        m.
    element_stress : ndarray, shape (n_elements, 3)
        ``xx, yy, xy``, Pa, compression positive.
    cie_damage : ndarray, shape (n_cie,)
    cie_fracture_energy : ndarray, shape (n_cie,)
        J/m; their sum is the ledger's ``fracture_energy``.
    cie_failure_mode : ndarray of int8, shape (n_cie,)
        How damage initiated in each CIE: 0 not yet, 1 tension, 2 shear (a failed CIE's mode
        is the one the ``broken_cie_tensile`` / ``broken_cie_shear`` records count).
    fragment_id : ndarray of int64, shape (n_elements,)
    contacts : dict of ndarray
        As :meth:`fdem_core.simulation.Simulation.contacts`.
    """

    axial_strain: float
    step: int
    is_peak: bool
    node_position: np.ndarray
    element_stress: np.ndarray
    cie_damage: np.ndarray
    cie_fracture_energy: np.ndarray
    fragment_id: np.ndarray
    contacts: dict
    cie_failure_mode: np.ndarray | None = None


def take_snapshot(sim, axial_strain: float, is_peak: bool = False) -> Snapshot:
    """Copy the state of ``sim`` (a :class:`~fdem_core.simulation.Simulation`) into a snapshot."""
    return Snapshot(axial_strain=float(axial_strain), step=int(sim.step), is_peak=bool(is_peak),
                    node_position=sim.position.copy(),
                    # The solver's stress is tension positive; the outputs are compression
                    # positive.
                    element_stress=-sim.element_stress.copy(),
                    cie_damage=sim.cie_damage.copy(),
                    cie_fracture_energy=sim.cie_dissipated_energy,
                    fragment_id=sim.fragment_id(),
                    contacts={key: np.asarray(value).copy()
                              for key, value in sim.contacts().items()},
                    cie_failure_mode=sim.cie_failure_mode.copy())


def _variable(dims, values, units, long_name, integer):
    array = np.asarray(values, dtype=np.int64 if integer else np.float64)
    encoding = {"_FillValue": None}
    if array.ndim and array.size:
        # Lossless: a resumed run must compare bit for bit with an uninterrupted one.
        encoding.update(zlib=True, shuffle=True, complevel=4)
    return xr.Variable(dims, array, attrs={"units": units, "long_name": long_name},
                       encoding=encoding)


def _record_variables(records: Mapping[str, Sequence]) -> dict:
    lengths = {name: len(values) for name, values in records.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"records of unequal length: {lengths}")
    out = {}
    for name, values in records.items():
        if name not in RECORD_VARIABLES:
            raise KeyError(f"unknown record variable {name!r} (see RECORD_VARIABLES)")
        units, long_name = RECORD_VARIABLES[name]
        out[name] = _variable(("record",), values, units, long_name, name in _INTEGER_NAMES)
    return out


def _snapshot_variables(snapshots: Sequence[Snapshot], breakable: bool) -> dict:
    if not snapshots:
        return {}
    stacked = {
        "snapshot_step": [s.step for s in snapshots],
        "snapshot_is_peak": [int(s.is_peak) for s in snapshots],
        "node_position": np.stack([s.node_position for s in snapshots]),
        "element_stress": np.stack([s.element_stress for s in snapshots]),
        "fragment_id": np.stack([s.fragment_id for s in snapshots]),
        "contact_count": [len(s.contacts["x"]) for s in snapshots],
    }
    if breakable:
        stacked["cie_damage"] = np.stack([s.cie_damage for s in snapshots])
        stacked["cie_fracture_energy"] = np.stack([s.cie_fracture_energy for s in snapshots])
        if all(s.cie_failure_mode is not None for s in snapshots):
            stacked["cie_failure_mode"] = np.stack([s.cie_failure_mode for s in snapshots])
    for name, field in _CONTACT_FIELDS.items():
        stacked[name] = np.concatenate([np.asarray(s.contacts[field]) for s in snapshots])
    out = {}
    for name, values in stacked.items():
        dims, units, long_name = SNAPSHOT_VARIABLES[name]
        out[name] = _variable(dims, values, units, long_name, name in _INTEGER_NAMES)
    out["contact_count"].attrs["sample_dimension"] = "contact"
    return out


def run_dataset(assembly: AssemblyData, records: Mapping[str, Sequence],
                snapshots: Sequence[Snapshot], config: Mapping | None, title: str,
                command: Sequence[str] | str | None = None,
                attrs: Mapping | None = None) -> xr.Dataset:
    """The CF dataset of a run file.

    Parameters
    ----------
    assembly : AssemblyData
        What the run started from (mesh, particles); its ``attrs`` are not copied.
    records : mapping of str to sequence
        Time series, each named in :data:`RECORD_VARIABLES`, all of one length.
    snapshots : sequence of Snapshot
        In the order they were taken.
    config : mapping or None
        Full run configuration (``configuration`` attribute).
    title : str
    command : sequence of str or str, optional
        For ``history`` (default ``sys.argv``).
    attrs : mapping, optional
        Further global attributes (numbers or strings).
    """
    source = AssemblyData(mesh=assembly.mesh, box=assembly.box,
                          void_ratio=assembly.void_ratio,
                          particle_diameter=assembly.particle_diameter,
                          polygons=assembly.polygons, kind=assembly.kind, seed=assembly.seed,
                          replicate=assembly.replicate, config=assembly.config,
                          attrs={"title": title})
    ds = assembly_dataset(source, config, command=command)
    ds = ds.rename({"void_ratio": "initial_void_ratio"})
    ds["initial_void_ratio"].attrs["long_name"] = "void ratio of the assembly the run started from"
    ds = ds.assign(_record_variables(records))
    ds = ds.assign(_snapshot_variables(snapshots, assembly.is_breakable))
    if snapshots:
        ds = ds.assign_coords(
            snapshot_axial_strain=("snapshot", np.array([s.axial_strain for s in snapshots]),
                                   {"units": "1", "long_name": "axial strain of the snapshot"}),
            component=("component", np.array(["xx", "yy", "xy"], dtype=object),
                       {"long_name": "stress component"}))
    ds.attrs["assembly_kind"] = assembly.kind
    for key, value in (attrs or {}).items():
        ds.attrs[key] = value
    return ds


def write_run(path: str | os.PathLike, dataset: xr.Dataset) -> Path:
    """Write a run file (netCDF-4) to a temporary name and rename it when complete."""
    return write_atomically(path, lambda temporary: dataset.to_netcdf(
        temporary, mode="w", format="NETCDF4", engine="netcdf4"))
