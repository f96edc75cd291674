"""Particle size distributions and breakage indices of a 2D assembly (DESIGN §5–§6).

A 2D "particle" or fragment is sized by its **equivalent diameter** ``sqrt(4 A / pi)`` (the
diameter of the disc of the same area), and a size distribution weighs each by its **area**
(the 2D counterpart of sieving by mass at uniform density). Fragments are the connected sets of
elements joined by intact CIEs (``fragment_id`` of a run file's snapshot).

Indices (our 2D, area-based adaptations; each is a fraction, 1 = complete):

* Hardin's relative breakage (Hardin 1985): ``Br = Bt / Bp`` on the passing curve plotted
  against ``log10(d)``. ``Bp`` is the area between the initial curve and 100 % passing, from the
  finest possible size up to the largest initial size; ``Bt`` the area between the initial and
  the current curve over the same range. Hardin's 0.074 mm cut-off becomes the **element size**
  (equivalent diameter of the mean element area): no fragment can be finer than one element.
* Marsal's breakage (Marsal 1967): ``Bg`` = the sum over sieve intervals of the positive
  decreases of the retained fraction (the sieves from ``analysis.sieves``; sizes below the
  finest sieve fall in the pan, above the coarsest on the top sieve).
* Einav's relative breakage (Einav 2007): ``Br* = Bt / Bp*`` as Hardin's, over the same range
  (element size to largest initial size, log10 d) but with the *ultimate* grading fractal
  instead of everything at the finest size: ``F_u(d) = (d / d_M)^a`` with ``d_M`` the largest
  initial size and ``a = EINAV_FRACTAL_EXPONENT = 0.5``. In 3D, ``F_u = (d/d_M)^(3 - D)`` by
  mass with fractal dimension ``D ~ 2.5`` (Einav's choice, after Sammis et al. 1987 and
  McDowell et al. 1996). A planar section of a 3D fractal of dimension ``D`` is a fractal of
  dimension ``D - 1`` and area fractions in the plane equal volume fractions in space
  (Delesse's principle), so the 2D area-based grading is ``(d/d_M)^(2 - (D - 1))``: the same
  exponent 0.5. ``Br*`` can exceed 1 if the grading becomes finer than the fractal one.

Work per unit area (breakage against input work): the run files record the external work per
unit thickness (J/m); divided by the sample area at the start of shear (m²) it is J/m³, the
input energy per unit volume. That area is ``A0 = A_solid (1 + e0)`` (DESIGN §2: void ratio
``e = (A - A_solid) / A_solid``) with ``e0`` the first record's void ratio and ``A_solid`` the
element area of the first snapshot (the start of shear), see :func:`sample_area`. The
breakage figure (:func:`analysis.result_figures.shear_work_density`) takes the work done since
the start of shear: the consolidation work before it is mostly taken by the damping of the
compaction and would shift every curve by an amount unrelated to the shearing.

Curves are step functions of the discrete fragment sizes, so both indices are computed exactly
(no sampling of the curve).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["EINAV_FRACTAL_EXPONENT", "broken_cie_fractions", "einav_relative_breakage",
           "equivalent_diameter", "fragment_sizes", "hardin_relative_breakage",
           "marsal_breakage", "passing_fraction", "retained_fractions", "sample_area",
           "ultimate_passing", "work_per_unit_area"]

# Exponent a of the ultimate (fractal) grading F_u = (d / d_M)^a of Einav's Br*, 2D by area:
# 2 - (D_3 - 1) with the 3D fractal dimension D_3 = 2.5 (module docstring).
EINAV_FRACTAL_EXPONENT = 0.5


def equivalent_diameter(area):
    """Diameter (m) of the disc of the given area (m²); arrays elementwise."""
    return np.sqrt(4.0 * np.asarray(area, dtype=float) / math.pi)


def fragment_sizes(element_area, fragment_id) -> tuple[np.ndarray, np.ndarray]:
    """Equivalent diameter and area of every fragment.

    Parameters
    ----------
    element_area : array of float, shape (n_element,)
        m².
    fragment_id : array of int, shape (n_element,)
        Fragment of each element (any non-negative labels).

    Returns
    -------
    diameter, area : ndarray, shape (n_fragment,)
        m and m², one entry per label present, in label order.
    """
    element_area = np.asarray(element_area, dtype=float)
    fragment_id = np.asarray(fragment_id)
    if element_area.shape != fragment_id.shape or element_area.ndim != 1:
        raise ValueError(f"element_area {element_area.shape} and fragment_id "
                         f"{fragment_id.shape} must be 1-D of one length")
    labels, index = np.unique(fragment_id, return_inverse=True)
    area = np.bincount(index, weights=element_area, minlength=labels.size)
    return equivalent_diameter(area), area


def _weights(diameter, area):
    diameter = np.asarray(diameter, dtype=float)
    area = np.asarray(area, dtype=float)
    if diameter.shape != area.shape or diameter.ndim != 1 or diameter.size == 0:
        raise ValueError("diameter and area must be non-empty 1-D arrays of one length")
    if np.any(area < 0) or not area.sum() > 0 or np.any(diameter <= 0):
        raise ValueError("areas must be >= 0 with a positive sum, diameters > 0")
    return diameter, area / area.sum()


def passing_fraction(diameter, area, sizes) -> np.ndarray:
    """Area fraction of the fragments not larger than each of ``sizes`` (the passing curve)."""
    diameter, weight = _weights(diameter, area)
    order = np.argsort(diameter)
    cumulative = np.concatenate([[0.0], np.cumsum(weight[order])])
    return cumulative[np.searchsorted(diameter[order], np.asarray(sizes, float), side="right")]


def _integral_of_passing(diameter, weight, low, high):
    """Exact integral of the passing curve over log10(d) in [log10 low, log10 high]."""
    log_d = np.clip(np.log10(diameter), math.log10(low), math.log10(high))
    return float(np.sum(weight * (math.log10(high) - log_d)))


def _range(d0, finest: float) -> float:
    largest = float(d0.max())
    if not 0 < finest < largest:
        raise ValueError(f"finest = {finest} m must lie between 0 and the largest initial "
                         f"size {largest} m")
    return largest


def hardin_relative_breakage(before, after, finest: float) -> float:
    """Hardin's relative breakage Br (2D, area-based; see the module docstring).

    Parameters
    ----------
    before, after : tuple of (diameter, area) arrays
        Sizes (m) and areas (m²) of the particles before and of the fragments after.
    finest : float
        Smallest possible fragment size (m), the element size.

    Returns
    -------
    float
        Br in [0, 1] (0: no breakage; 1: everything at the finest size).
    """
    d0, w0 = _weights(*before)
    d1, w1 = _weights(*after)
    largest = _range(d0, finest)
    span = math.log10(largest) - math.log10(finest)
    potential = span - _integral_of_passing(d0, w0, finest, largest)
    total = (_integral_of_passing(d1, w1, finest, largest)
             - _integral_of_passing(d0, w0, finest, largest))
    return total / potential


def retained_fractions(diameter, area, sieves) -> np.ndarray:
    """Area fraction retained on each sieve, pan first: shape (len(sieves) + 1,).

    Entry 0 is the pan (finer than the finest sieve); entry k >= 1 holds sizes in
    ``[sieves[k-1], sieves[k])``, the last entry everything from the coarsest sieve up.
    """
    diameter, weight = _weights(diameter, area)
    sieves = np.asarray(sieves, dtype=float)
    if sieves.ndim != 1 or sieves.size < 1 or np.any(np.diff(sieves) <= 0):
        raise ValueError("sieves must be a strictly increasing 1-D list of sizes")
    bins = np.searchsorted(sieves, diameter, side="right")
    return np.bincount(bins, weights=weight, minlength=sieves.size + 1)


def marsal_breakage(before, after, sieves) -> float:
    """Marsal's breakage Bg (a fraction): sum of the positive decreases of the retained
    fraction over the sieve intervals of ``sieves`` (m). ``before``/``after`` as in
    :func:`hardin_relative_breakage`."""
    retained_before = retained_fractions(*before, sieves)
    retained_after = retained_fractions(*after, sieves)
    return float(np.sum(np.clip(retained_before - retained_after, 0.0, None)))


def ultimate_passing(sizes, largest: float, exponent: float = EINAV_FRACTAL_EXPONENT):
    """Einav's ultimate (fractal) passing curve ``min(1, (d / largest)^exponent)`` at ``sizes``
    (m); ``largest`` in m, ``exponent`` the 2D area-based one (module docstring)."""
    if not largest > 0 or not exponent > 0:
        raise ValueError(f"largest = {largest} m and exponent = {exponent} must be > 0")
    ratio = np.asarray(sizes, dtype=float) / largest
    return np.minimum(1.0, ratio ** exponent)


def einav_relative_breakage(before, after, finest: float,
                            exponent: float = EINAV_FRACTAL_EXPONENT) -> float:
    """Einav's relative breakage Br* (2D, area-based; see the module docstring).

    ``Br* = integral(F - F0) / integral(F_u - F0)`` over ``log10(d)`` from ``finest`` to the
    largest initial size ``d_M``, with the fractal ultimate grading ``F_u = (d/d_M)^exponent``
    whose integral is ``(1 - (finest/d_M)^exponent) / (exponent ln 10)``.

    Parameters
    ----------
    before, after : tuple of (diameter, area) arrays
        Sizes (m) and areas (m²) of the particles before and of the fragments after.
    finest : float
        Smallest possible fragment size (m), the element size (as for Hardin's Br).
    exponent : float, optional
        Exponent of the ultimate grading (default :data:`EINAV_FRACTAL_EXPONENT`).

    Returns
    -------
    float
        Br* (0: no breakage; 1: the fractal grading reached).
    """
    d0, w0 = _weights(*before)
    d1, w1 = _weights(*after)
    largest = _range(d0, finest)
    if not exponent > 0:
        raise ValueError(f"exponent = {exponent} must be > 0")
    initial = _integral_of_passing(d0, w0, finest, largest)
    ultimate = (1.0 - (finest / largest) ** exponent) / (exponent * math.log(10.0))
    potential = ultimate - initial
    if not potential > 0:
        raise ValueError("the initial grading is already at least as fine as the fractal "
                         "ultimate one: Br* is undefined")
    return (_integral_of_passing(d1, w1, finest, largest) - initial) / potential


def broken_cie_fractions(broken_tensile, broken_shear, n_cie: int,
                         broken_total=None) -> dict[str, np.ndarray]:
    """Failed-CIE fractions by initiation mode, over the number of CIEs.

    Parameters
    ----------
    broken_tensile, broken_shear : array of int, shape (n_record,)
        Failed CIEs initiated in tension and in shear (run records ``broken_cie_tensile``,
        ``broken_cie_shear``).
    n_cie : int
        Number of CIEs of the sample (> 0).
    broken_total : array of int, shape (n_record,), optional
        All failed CIEs (record ``broken_cie``); default the sum of both modes.

    Returns
    -------
    dict with keys ``"tensile"``, ``"shear"``, ``"total"`` of ndarray, shape (n_record,)
        Fractions (1).
    """
    tensile = np.asarray(broken_tensile, dtype=float)
    shear = np.asarray(broken_shear, dtype=float)
    if tensile.shape != shear.shape or tensile.ndim != 1:
        raise ValueError(f"broken_tensile {tensile.shape} and broken_shear {shear.shape} "
                         f"must be 1-D of one length")
    total = tensile + shear if broken_total is None else np.asarray(broken_total, dtype=float)
    if total.shape != tensile.shape:
        raise ValueError(f"broken_total {total.shape} must match broken_tensile "
                         f"{tensile.shape}")
    if not int(n_cie) > 0:
        raise ValueError(f"n_cie = {n_cie} must be > 0 (an unbreakable sample has no CIEs)")
    return {"tensile": tensile / n_cie, "shear": shear / n_cie, "total": total / n_cie}


def sample_area(solid_area: float, void_ratio: float) -> float:
    """Sample area ``A = A_solid (1 + e)`` (m²) from the solid area (m²) and the void ratio (1),
    the definition ``e = (A - A_solid) / A_solid`` inverted (DESIGN §2)."""
    if not solid_area > 0 or not void_ratio >= 0:
        raise ValueError(f"solid_area = {solid_area} m² must be > 0 and void_ratio = "
                         f"{void_ratio} >= 0")
    return float(solid_area) * (1.0 + float(void_ratio))


def work_per_unit_area(external_work, area: float) -> np.ndarray:
    """Input work per unit sample area (J/m³): external work per unit thickness (J/m) over the
    sample area (m²); both per metre out of plane, so the ratio is an energy per volume."""
    if not area > 0:
        raise ValueError(f"area = {area} m² must be > 0")
    return np.asarray(external_work, dtype=float) / float(area)
