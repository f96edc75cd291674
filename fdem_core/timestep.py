"""Stable time step of the explicit central-difference scheme.

The highest frequency of the lumped system is bounded by the sum of three bounds, one per
stiffness source (the largest eigenvalue of a sum of symmetric matrices is at most the sum of
their largest eigenvalues):

- bulk: the largest eigenvalue of each element's stiffness over its lumped mass (Irons' element
  eigenvalue inequality), computed from the element matrices at the reference configuration;
- CIEs: Gershgorin's row-sum bound of the penalty springs between twin nodes;
- contact: the same bound for the penalty springs of a contact node.

``dt = safety * (2 / omega_max) * (sqrt(1 + xi^2) - xi)``, the last factor for stiffness-
proportional damping of ratio ``xi`` at ``omega_max``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bulk_frequency_bound", "stable_time_step"]


def _element_stiffness(shape_gradient, element_area, hourglass_vector, lame_lambda,
                       shear_modulus, hourglass_coefficient):
    """Small-strain stiffness of one-point quads with hourglass control, shape (m, 8, 8)."""
    m = shape_gradient.shape[0]
    strain = np.zeros((m, 3, 8))
    strain[:, 0, 0::2] = shape_gradient[:, :, 0]
    strain[:, 1, 1::2] = shape_gradient[:, :, 1]
    strain[:, 2, 0::2] = shape_gradient[:, :, 1]
    strain[:, 2, 1::2] = shape_gradient[:, :, 0]
    lam, mu = lame_lambda, shear_modulus
    elastic = np.array([[lam + 2 * mu, lam, 0.0], [lam, lam + 2 * mu, 0.0], [0.0, 0.0, mu]])
    stiffness = element_area[:, None, None] * np.einsum("eki,kl,elj->eij", strain, elastic, strain)
    k_hg = (hourglass_coefficient * (lam + 3 * mu) / 24.0 * element_area
            * np.sum(shape_gradient ** 2, axis=(1, 2)))
    gamma = np.zeros((m, 2, 8))
    gamma[:, 0, 0::2] = hourglass_vector
    gamma[:, 1, 1::2] = hourglass_vector
    stiffness += k_hg[:, None, None] * np.einsum("eki,ekj->eij", gamma, gamma)
    return stiffness


def bulk_frequency_bound(shape_gradient, element_area, hourglass_vector, density, lame_lambda,
                         shear_modulus, hourglass_coefficient, chunk=20000):
    """Largest squared angular frequency (rad^2/s^2) over all elements, each with its own mass.

    Parameters
    ----------
    shape_gradient : ndarray, shape (m, 4, 2)
    element_area : ndarray, shape (m,)
    hourglass_vector : ndarray, shape (m, 4)
    density, lame_lambda, shear_modulus, hourglass_coefficient : float
    """
    omega2 = 0.0
    for start in range(0, shape_gradient.shape[0], chunk):
        sl = slice(start, start + chunk)
        stiffness = _element_stiffness(shape_gradient[sl], element_area[sl],
                                       hourglass_vector[sl], lame_lambda, shear_modulus,
                                       hourglass_coefficient)
        nodal_mass = density * element_area[sl] / 4.0
        scaled = stiffness / nodal_mass[:, None, None]
        omega2 = max(omega2, float(np.linalg.eigvalsh(scaled)[:, -1].max()))
    return omega2


def spring_frequency_bound(node_a, node_b, stiffness, mass):
    """Gershgorin bound of omega^2 for springs between node pairs.

    Parameters
    ----------
    node_a, node_b : ndarray of int, shape (k,)
    stiffness : ndarray, shape (k,)
        Spring stiffness (N/m per m of thickness).
    mass : ndarray, shape (n_nodes,)
    """
    if len(stiffness) == 0:
        return 0.0
    row = np.zeros(len(mass))
    coupling = stiffness / np.sqrt(mass[node_a] * mass[node_b])
    np.add.at(row, node_a, stiffness / mass[node_a] + coupling)
    np.add.at(row, node_b, stiffness / mass[node_b] + coupling)
    return float(row.max())


def stable_time_step(omega2_bulk, omega2_cohesive, omega2_contact, safety_factor,
                     damping_ratio=0.0):
    """Stable step (s) from the three frequency bounds (rad^2/s^2).

    Raises
    ------
    ValueError
        If the bounds are not positive and finite.
    """
    omega2 = omega2_bulk + omega2_cohesive + omega2_contact
    if not (np.isfinite(omega2) and omega2 > 0):
        raise ValueError(f"frequency bound must be positive and finite, got {omega2}")
    omega = np.sqrt(omega2)
    return float(safety_factor * 2.0 / omega
                 * (np.sqrt(1.0 + damping_ratio ** 2) - damping_ratio))
