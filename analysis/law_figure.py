"""The traction-separation law as the core computes it (DESIGN §6, issue 7).

One integration point of a cohesive interface element is driven through a prescribed separation
path by :func:`fdem_core.cohesive.traction_separation_path`, the public entry point to the same
``@njit`` kernel (``_traction_separation``) that every CIE of a simulation calls at each of its two
integration points. Two load cases, with the configured cohesive parameters:

* pure mode I: opening past the peak, unloading to zero separation, reloading and on to failure;
* mode II under compression: a constant normal compression ``sigma_n`` (the largest configured
  confining pressure) held while the slip goes past the peak, back to zero, and on to failure
  and beyond, into Coulomb friction.

The analytic bilinear envelope is overlaid dashed: elastic to the strength (``T`` in mode I,
``c + sigma_n tan(phi)`` in mode II under compression) at ``strength / k0``, then linear softening
to the final separation (``2 GI / T`` in mode I, ``2 GII / (c + sigma_n tan(phi))`` in slip),
followed in compression by the friction plateau ``mu sigma_n``.

The penalty stiffnesses ``kn0 = beta E / h``, ``ks0 = beta G / h`` need an element size ``h``: the
median CIE size ``sqrt((A_a + A_b) / 2)`` of the first breakable run (as the simulation computes
it), or, without one, the configured particle size over ``assembly.elements_per_diameter``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import xarray as xr

from fdem_core.cohesive import CohesiveLaw, penalty_stiffness, traction_separation_path
from fdem_core.generation import requested_sizes
from fdem_core.parameters import parameters_from_config

from .plotting import FigureFile, new_figure, save_figure

__all__ = ["LawCurve", "cohesive_element_size", "law_curves", "write_law_figures"]

# Steps per unit of the final separation: the kinks (onset, failure, turning points) are path
# points, so the piecewise-linear curve is exact at every step size; this only sets smoothness.
STEPS_PER_FINAL_SEPARATION = 400
STRESS_SCALE, STRESS_UNITS = 1e-6, "MPa"
SEPARATION_SCALE, SEPARATION_UNITS = 1e6, "µm"


@dataclass(frozen=True)
class LawCurve:
    """One load case of the law, as computed by the core, and its analytic envelope.

    Attributes
    ----------
    name : str
        ``"mode_1"`` or ``"mode_2_compression"``.
    separation : (k,) ndarray
        The driven separation component (m): ``dn`` in mode I, ``ds`` in mode II.
    traction : (k,) ndarray
        The conjugate traction computed by the core (Pa): ``tn`` or ``ts``.
    damage : (k,) ndarray
        Damage of the point after each step (1).
    fracture_energy : (k,) ndarray
        Cumulative fracture dissipation (J/m^2).
    envelope_separation, envelope_traction : (j,) ndarray
        Vertices of the analytic monotone envelope (m, Pa), starting at the origin.
    strength : float
        Peak traction of the envelope (Pa).
    toughness : float
        Fracture energy of the load case (J/m^2): ``GI`` or ``GII``.
    normal_stress : float
        Normal compression held during the case (Pa, compression positive; 0 in mode I).
    """

    name: str
    separation: np.ndarray
    traction: np.ndarray
    damage: np.ndarray
    fracture_energy: np.ndarray
    envelope_separation: np.ndarray
    envelope_traction: np.ndarray
    strength: float
    toughness: float
    normal_stress: float


def _element_areas(position: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Shoelace areas of quads, shape (m,) m^2."""
    x, y = position[quads, 0], position[quads, 1]
    return 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1))


def cohesive_element_size(runs: Mapping[str, xr.Dataset], config: Mapping) -> float:
    """Element size ``h`` (m) for the penalty stiffnesses of the figure.

    The median over the CIEs of the first breakable run of ``sqrt((A_a + A_b) / 2)``, ``A_a`` and
    ``A_b`` the reference areas of the two elements a CIE joins (what
    :class:`fdem_core.simulation.Simulation` uses); without a breakable run, the equivalent
    diameter of the requested gradation's d50 (or, without one, of the box area shared by
    ``assembly.n_particles`` particles; else ``crushing.diameter``) over
    ``assembly.elements_per_diameter``.
    """
    for ds in runs.values():
        if "cie_elements" in ds.variables and ds.sizes.get("cie", 0) > 0:
            area = _element_areas(ds["node_reference_position"].values,
                                  ds["element_nodes"].values)
            pair = ds["cie_elements"].values
            return float(np.median(np.sqrt(0.5 * (area[pair[:, 0]] + area[pair[:, 1]]))))
    assembly = config.get("assembly", {})
    if assembly.get("gradation") is not None:
        diameter = float(requested_sizes(assembly, (0.5,))[0])
    elif assembly.get("n_particles"):
        diameter = math.sqrt(4.0 * assembly["width"] * assembly["height"]
                             / (math.pi * assembly["n_particles"]))
    else:
        diameter = config["crushing"]["diameter"]
    return float(diameter / assembly.get("elements_per_diameter", 6))


def _law(config: Mapping) -> tuple[CohesiveLaw, float, float]:
    """The configured law with ``mu`` of the contact section (as the simulation passes it)."""
    material, cohesive, contact, _ = parameters_from_config(dict(config))
    law = CohesiveLaw(
        tensile_strength=cohesive.tensile_strength, cohesion=cohesive.cohesion,
        friction_angle_deg=cohesive.friction_angle,
        fracture_energy_1=cohesive.fracture_energy_mode_1,
        fracture_energy_2=cohesive.fracture_energy_mode_2,
        mixed_law=cohesive.mixed_mode_law, mixed_exponent=cohesive.mixed_mode_exponent,
        friction=contact.friction)
    return law, material, cohesive.penalty_factor


def _piecewise_path(vertices, step: float) -> np.ndarray:
    """Separations from 0 through `vertices` (each one a path point), at most `step` apart."""
    points = [np.zeros(1)]
    start = 0.0
    for end in vertices:
        n = max(1, int(math.ceil(abs(end - start) / step)))
        points.append(np.linspace(start, end, n + 1)[1:])
        start = end
    return np.concatenate(points)


def law_curves(config: Mapping, element_size: float) -> list[LawCurve]:
    """Drive one CIE integration point through the two load cases of the figure.

    Parameters
    ----------
    config : mapping
        Full validated configuration (sections ``material``, ``cohesive``, ``contact`` and
        ``biaxial.confining_pressures``).
    element_size : float
        ``h`` (m) in ``kn0 = beta E / h``, > 0.

    Returns
    -------
    list of LawCurve
        Pure mode I, then mode II under the largest configured confining pressure.
    """
    if not element_size > 0.0:
        raise ValueError(f"element_size must be > 0, got {element_size}")
    law, material, beta = _law(config)
    kn0, ks0 = penalty_stiffness(material.youngs_modulus, material.poisson_ratio,
                                 element_size, beta)
    curves = []

    # Mode I: onset at T / kn0, failure at 2 GI / T; unload from 40 % of the way to failure.
    strength, toughness = law.tensile_strength, law.fracture_energy_1
    onset, final = strength / kn0, 2.0 * toughness / strength
    turn = onset + 0.4 * (final - onset)
    dn = _piecewise_path([onset, turn, 0.0, turn, final, 1.15 * final],
                         final / STEPS_PER_FINAL_SEPARATION)
    traction, damage, fracture = traction_separation_path(
        np.column_stack([dn, np.zeros_like(dn)]), kn0, ks0, law)
    curves.append(LawCurve("mode_1", dn, traction[:, 0], damage, fracture,
                           np.array([0.0, onset, final, 1.15 * final]),
                           np.array([0.0, strength, 0.0, 0.0]), strength, toughness, 0.0))

    # Mode II under compression sigma_n: peak c + sigma_n tan(phi) at onset; in slip the
    # energy-norm final separation is 2 GII / peak; beyond it a Coulomb plateau mu sigma_n.
    sigma_n = float(max(config["biaxial"]["confining_pressures"]))
    strength, toughness = law.cohesion + sigma_n * law.tan_friction_angle, law.fracture_energy_2
    onset, final = strength / ks0, 2.0 * toughness / strength
    turn = onset + 0.4 * (final - onset)
    ds = _piecewise_path([onset, turn, 0.0, turn, final, 1.3 * final],
                         final / STEPS_PER_FINAL_SEPARATION)
    # The point starts unloaded: the first step applies the compression, without slip.
    path = np.column_stack([np.full_like(ds, -sigma_n / kn0), ds])
    traction, damage, fracture = traction_separation_path(path, kn0, ks0, law)
    residual = law.friction * sigma_n
    curves.append(LawCurve("mode_2_compression", ds, traction[:, 1], damage, fracture,
                           np.array([0.0, onset, final, 1.3 * final]),
                           np.array([0.0, strength, residual, residual]), strength, toughness,
                           sigma_n))
    return curves


def _plot(ax, curve: LawCurve, xlabel: str, ylabel: str, title: str):
    # The envelope is drawn on top: where the core follows it, the dashes show on the curve.
    ax.plot(curve.separation * SEPARATION_SCALE, curve.traction * STRESS_SCALE, color="C0",
            linewidth=2.4, label="fdem_core (load, unload, reload, fail)", gid="computed",
            zorder=2)
    ax.plot(curve.envelope_separation * SEPARATION_SCALE,
            curve.envelope_traction * STRESS_SCALE, linestyle="--", color="k", linewidth=1.0,
            label="analytic bilinear envelope", gid="envelope", zorder=3)
    ax.axhline(0.0, color="k", linewidth=0.5)
    ax.set_xlabel(f"{xlabel} ({SEPARATION_UNITS})")
    ax.set_ylabel(f"{ylabel} ({STRESS_UNITS})")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize="small")


def write_law_figures(combined: xr.Dataset | None, runs: Mapping[str, xr.Dataset], out_dir,
                      config: Mapping) -> list[FigureFile]:
    """Draw the traction-separation law of one CIE (``traction_separation.png/.svg``).

    Parameters
    ----------
    combined : xarray.Dataset or None
        Not used (the figure is of the law, not of a run); part of the writer interface.
    runs : mapping of str to xarray.Dataset
        Run datasets; the first breakable one sets the element size (see
        :func:`cohesive_element_size`).
    out_dir : path-like
        Figures folder.
    config : mapping
        Full validated configuration.

    Returns
    -------
    list of FigureFile
        One figure with two panels (mode I; mode II under compression).
    """
    element_size = cohesive_element_size(runs, config)
    mode_1, mode_2 = law_curves(config, element_size)
    figure, (left, right) = new_figure(figsize=(10.0, 4.2), ncols=2)
    _plot(left, mode_1, "normal separation δn", "normal traction tn",
          f"mode I (T = {mode_1.strength * STRESS_SCALE:g} MPa, "
          f"GI = {mode_1.toughness:g} J/m²)")
    _plot(right, mode_2, "shear separation δs", "shear traction ts",
          f"mode II under σn = {mode_2.normal_stress * STRESS_SCALE:g} MPa "
          f"(GII = {mode_2.toughness:g} J/m²)")
    caption = (
        "Traction-separation law of one cohesive interface element as fdem_core computes it "
        f"(element size h = {element_size * 1e3:.3g} mm, configured cohesive parameters): loaded "
        "past the peak, unloaded to zero separation, reloaded along the damaged secant and on to "
        "failure. Left: pure mode I. Right: slip under a constant normal compression equal to "
        "the largest confining pressure, where the softening ends on Coulomb friction. Dashed: "
        "the analytic bilinear envelope; its area is the fracture energy.")
    return [save_figure(figure, out_dir, "traction_separation", caption)]
