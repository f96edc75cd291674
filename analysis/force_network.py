"""Force network of a biaxial run: particle stresses, force chains, strong network and fabric.

Everything is computed from one run file's snapshots (:mod:`fdem_core.run_file`):
``node_position``, ``element_stress``, ``element_nodes``, ``element_particle``, ``cie_damage``,
``cie_particle`` and the contact network (a CF contiguous ragged array counted by
``contact_count``).

Conventions and choices
-----------------------
* **Signs**: stresses and contact normal forces are **compression positive**, as stored in the
  run files (the solver's tension-positive stress is negated when a snapshot is taken). The
  *major* principal stress is the largest, i.e. most compressive, eigenvalue.
* **Particles** are the original grains (``element_particle``). In a breakable run the fragments
  of a crushed grain remain one particle here: its stress is the area-weighted mean over all its
  elements and its centroid that of all of them. This keeps the particle set (and so every
  fraction below) comparable between a breakable run and its unbreakable twin, and between the
  snapshots of one run. Contacts between fragments of one grain (``body_a == body_b``) are
  internal to the particle and are left out of the particle network.
* **Particle pairs**: contacts are node-to-face, so a pair of particles touching along a face has
  several contacts. Every particle-level quantity (force chains, strong network, fabric) uses
  one contact per particle pair: its force is the resultant of the pair's contact forces, its
  normal the direction of the resultant normal force (:func:`particle_pairs`). Pairs whose
  resultant normal force is not positive carry no load and are dropped. Wall, platen and
  membrane contacts (``body_b < 0`` or a body id past the last particle) are not particle pairs.
* **Failure** of a CIE: its ``cie_damage`` (mean of its two integration points) equals 1, which
  is when fdem_core marks it failed (both points at D = 1, ``cie_failure_step >= 0``).

References
----------
Peters, Muthuswamy, Wibowo & Tordesillas (2005), Characterization of force chains in granular
material, Phys. Rev. E 72, 041307. Radjai, Wolf, Jean & Moreau (1998), Bimodal character of
stress transmission in granular packings, Phys. Rev. Lett. 80, 61. Rothenburg & Bathurst (1989),
Analytical study of induced anisotropy in idealized granular materials, Geotechnique 39, 601.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["NETWORK_VARIABLES", "FabricAnisotropy", "ParticlePairs", "SnapshotContacts",
           "SnapshotNetwork", "chain_links", "chains_from_links", "element_areas_and_centroids",
           "fabric_anisotropy", "failed_cies", "force_chains", "network_statistics",
           "particle_pairs", "particle_stress", "principal_stresses", "snapshot_contacts",
           "snapshot_network", "strong_network"]

MIN_CHAIN_LENGTH = 3  # Peters et al. (2005): a chain has at least three particles

# name -> (units, long_name) of the variables of network_statistics.
NETWORK_VARIABLES = {
    "n_force_chains": ("1", "number of force chains"),
    "mean_chain_length": ("1", "mean number of particles per force chain"),
    "max_chain_length": ("1", "number of particles of the longest force chain"),
    "fraction_in_chains": ("1", "fraction of the particles in force chains"),
    "strong_contact_fraction": ("1", "fraction of the particle contacts in the strong network "
                                     "(normal force above the mean)"),
    "strong_force_share": ("1", "share of the total normal force carried by the strong "
                                "network"),
    "contact_anisotropy": ("1", "contact-normal anisotropy a_c"),
    "normal_force_anisotropy": ("1", "normal-force anisotropy a_n"),
    "tangential_force_anisotropy": ("1", "tangential-force anisotropy a_t"),
    "fabric_direction": ("degree", "major principal direction of the contact fabric, from the "
                                   "x axis"),
    "n_particle_contacts": ("1", "number of load-carrying particle pairs in contact"),
    "chain_failure_share": ("1", "share of the CIEs failed since the previous snapshot whose "
                                 "particle was in a force chain at the previous snapshot"),
    "previous_fraction_in_chains": ("1", "fraction of the particles in force chains at the "
                                         "previous snapshot"),
    "previous_chain_cie_fraction": ("1", "fraction of the CIEs intact at the previous snapshot "
                                         "that lay in force-chain particles"),
}

_CONTACT_FIELDS = ("body_a", "body_b", "x", "y", "nx", "ny", "normal_force", "tangential_force")


# --------------------------------------------------------------------------- contacts
@dataclass(frozen=True)
class SnapshotContacts:
    """The contacts of one snapshot (one slice of the run file's ragged contact arrays).

    Attributes
    ----------
    body_a : ndarray of int64, shape (n_contact,)
        Particle of the contact's slave node.
    body_b : ndarray of int64, shape (n_contact,)
        Particle of the master face, or ``-1 - wall`` for a wall.
    x, y : ndarray of float64, shape (n_contact,)
        Contact point, m.
    nx, ny : ndarray of float64, shape (n_contact,)
        Unit contact normal from the master (``body_b``) towards the slave (``body_a``).
    normal_force : ndarray of float64, shape (n_contact,)
        N/m, compression positive.
    tangential_force : ndarray of float64, shape (n_contact,)
        N/m, along the tangent ``(-ny, nx)`` (the normal turned +90 degrees), on the slave.
    """

    body_a: np.ndarray
    body_b: np.ndarray
    x: np.ndarray
    y: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray

    def __len__(self) -> int:
        return len(self.body_a)


def _check_snapshot(run: xr.Dataset, snapshot: int) -> int:
    n = run.sizes.get("snapshot", 0)
    if not isinstance(snapshot, (int, np.integer)) or isinstance(snapshot, bool):
        raise TypeError(f"snapshot must be an integer index, got {type(snapshot).__name__}")
    if not -n <= snapshot < n:
        raise ValueError(f"snapshot = {snapshot} is outside the run's {n} snapshots")
    return int(snapshot) % n


def snapshot_contacts(run: xr.Dataset, snapshot: int) -> SnapshotContacts:
    """The contacts of snapshot number ``snapshot`` of a run file's dataset.

    Parameters
    ----------
    run : xarray.Dataset
        Run file (``contact_count`` on ``snapshot`` with ``sample_dimension = "contact"`` and the
        ``contact_*`` variables on ``contact``).
    snapshot : int
        Position along ``snapshot`` (negative counts from the end).

    Returns
    -------
    SnapshotContacts
    """
    snapshot = _check_snapshot(run, snapshot)
    count = np.asarray(run["contact_count"].values, dtype=np.int64)
    total = run.sizes.get("contact", 0)
    if count.sum() != total:
        raise ValueError(f"contact_count sums to {count.sum()} but the contact dimension has "
                         f"{total} entries")
    start = int(count[:snapshot].sum())
    part = slice(start, start + int(count[snapshot]))
    values = {}
    for field in _CONTACT_FIELDS:
        data = np.asarray(run[f"contact_{field}"].values[part])
        values[field] = data.astype(np.int64 if field.startswith("body") else np.float64)
    return SnapshotContacts(**values)


# --------------------------------------------------------------------------- particles
def element_areas_and_centroids(node_position, element_nodes) -> tuple[np.ndarray, np.ndarray]:
    """Area and centroid of each quad (as a polygon), from current node positions.

    Parameters
    ----------
    node_position : array of float, shape (n_node, 2)
        m.
    element_nodes : array of int, shape (n_element, 4)
        Corners, counter-clockwise.

    Returns
    -------
    area : ndarray, shape (n_element,)
        m² (shoelace; positive for counter-clockwise corners).
    centroid : ndarray, shape (n_element, 2)
        m, the polygon's area centroid.
    """
    corners = np.asarray(node_position, dtype=float)[np.asarray(element_nodes)]
    x, y = corners[..., 0], corners[..., 1]
    x1, y1 = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * y1 - x1 * y
    area = 0.5 * cross.sum(axis=1)
    centroid = np.stack([((x + x1) * cross).sum(axis=1), ((y + y1) * cross).sum(axis=1)],
                        axis=1) / (6.0 * area[:, None])
    return area, centroid


def particle_stress(node_position, element_nodes, element_particle, element_stress,
                    n_particle: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stress tensor, centroid and area of every particle (area-weighted over its elements).

    Parameters
    ----------
    node_position : array of float, shape (n_node, 2)
        Current node positions, m.
    element_nodes : array of int, shape (n_element, 4)
    element_particle : array of int, shape (n_element,)
        Particle (original grain) of each element, ``0 .. n_particle - 1``.
    element_stress : array of float, shape (n_element, 3)
        ``xx, yy, xy`` Cauchy stress of each element, Pa (compression positive).
    n_particle : int

    Returns
    -------
    stress : ndarray, shape (n_particle, 2, 2)
        ``sum_e A_e sigma_e / sum_e A_e`` over the particle's elements, Pa, with the current
        element areas ``A_e`` (the volume average of the stress field for uniform element
        stress).
    centroid : ndarray, shape (n_particle, 2)
        Area centroid of the particle's elements, m.
    area : ndarray, shape (n_particle,)
        Current area, m².
    """
    element_particle = np.asarray(element_particle, dtype=np.int64)
    element_stress = np.asarray(element_stress, dtype=float)
    if element_stress.shape != (len(element_particle), 3):
        raise ValueError(f"element_stress has shape {element_stress.shape}, expected "
                         f"({len(element_particle)}, 3)")
    if element_particle.size and (element_particle.min() < 0
                                  or element_particle.max() >= n_particle):
        raise ValueError(f"element_particle must lie in 0..{n_particle - 1}")
    element_area, element_centroid = element_areas_and_centroids(node_position, element_nodes)

    def total(values):
        return np.bincount(element_particle, weights=element_area * values, minlength=n_particle)

    area = np.bincount(element_particle, weights=element_area, minlength=n_particle)
    with np.errstate(invalid="ignore", divide="ignore"):
        xx, yy, xy = (total(element_stress[:, k]) / area for k in range(3))
        centroid = np.stack([total(element_centroid[:, 0]), total(element_centroid[:, 1])],
                            axis=1) / area[:, None]
    stress = np.stack([np.stack([xx, xy], axis=1), np.stack([xy, yy], axis=1)], axis=1)
    return stress, centroid, area


def principal_stresses(stress) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Principal values and the major principal direction of 2x2 symmetric tensors.

    Parameters
    ----------
    stress : array of float, shape (n, 2, 2)
        Pa, compression positive.

    Returns
    -------
    major, minor : ndarray, shape (n,)
        Largest (most compressive) and smallest eigenvalue, Pa.
    direction : ndarray, shape (n, 2)
        Unit eigenvector of ``major`` (an axis: its sign is arbitrary).
    """
    values, vectors = np.linalg.eigh(np.asarray(stress, dtype=float))
    return values[:, 1], values[:, 0], vectors[:, :, 1]


# --------------------------------------------------------------------------- pairs
@dataclass(frozen=True)
class ParticlePairs:
    """One aggregated contact per pair of touching particles.

    Attributes
    ----------
    particle_a, particle_b : ndarray of int64, shape (n_pair,)
        The two particles, ``particle_a < particle_b``.
    normal : ndarray, shape (n_pair, 2)
        Unit normal of the pair, from ``particle_a`` towards ``particle_b``.
    normal_force, tangential_force : ndarray, shape (n_pair,)
        Components of the resultant force ``particle_a`` exerts on ``particle_b`` along the
        normal (N/m, compression positive) and along the tangent (the normal turned +90°).
    n_contacts : ndarray of int64, shape (n_pair,)
        Node-to-face contacts aggregated into the pair.
    """

    particle_a: np.ndarray
    particle_b: np.ndarray
    normal: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray
    n_contacts: np.ndarray

    def __len__(self) -> int:
        return len(self.particle_a)


def particle_pairs(contacts: SnapshotContacts, n_particle: int) -> ParticlePairs:
    """Aggregate the node-to-face contacts of a snapshot into particle pairs.

    Each contact between particles p < q is turned so its normal ``n`` points from p to q
    (with the tangent ``t`` = ``n`` turned +90°); the force on q is then
    ``f_n n + f_t t`` with the contact's own ``f_n`` and ``f_t``. The pair's force ``F`` is
    the sum over its contacts, its normal ``n_pq`` the direction of ``sum f_n n``, and its
    normal and tangential forces are ``F . n_pq`` and ``F . t_pq``; for contacts along one
    straight face these are simply the sums of the contacts' forces.

    Parameters
    ----------
    contacts : SnapshotContacts
    n_particle : int
        Number of particles; bodies ``>= n_particle`` (a membrane) and ``< 0`` (walls) are
        boundaries, not particles.

    Returns
    -------
    ParticlePairs
        Pairs with a positive normal force only, sorted by (particle_a, particle_b).
    """
    a, b = contacts.body_a, contacts.body_b
    keep = (a >= 0) & (b >= 0) & (a < n_particle) & (b < n_particle) & (a != b)
    a, b = a[keep], b[keep]
    low, high = np.minimum(a, b), np.maximum(a, b)
    # The normal points from the master (b) to the slave (a): from low to high when b is low.
    sign = np.where(b == low, 1.0, -1.0)
    normal = sign[:, None] * np.stack([contacts.nx[keep], contacts.ny[keep]], axis=1)
    tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
    fn, ft = contacts.normal_force[keep], contacts.tangential_force[keep]
    force = fn[:, None] * normal + ft[:, None] * tangent
    keys, index = np.unique(low * n_particle + high, return_inverse=True)
    index = index.ravel()

    def total(values):
        return np.bincount(index, weights=values, minlength=len(keys))

    resultant = np.stack([total(force[:, 0]), total(force[:, 1])], axis=1)
    normal_sum = np.stack([total(fn * normal[:, 0]), total(fn * normal[:, 1])], axis=1)
    length = np.linalg.norm(normal_sum, axis=1)
    # Where the normal forces cancel (none carried) fall back on the mean normal; such pairs
    # are dropped below anyway.
    fallback = np.stack([total(normal[:, 0]), total(normal[:, 1])], axis=1)
    use = np.where(length[:, None] > 0, normal_sum, fallback)
    pair_normal = use / np.maximum(np.linalg.norm(use, axis=1), np.finfo(float).tiny)[:, None]
    pair_tangent = np.stack([-pair_normal[:, 1], pair_normal[:, 0]], axis=1)
    normal_force = np.einsum("ij,ij->i", resultant, pair_normal)
    tangential_force = np.einsum("ij,ij->i", resultant, pair_tangent)
    loaded = normal_force > 0
    return ParticlePairs(particle_a=(keys // n_particle)[loaded],
                         particle_b=(keys % n_particle)[loaded], normal=pair_normal[loaded],
                         normal_force=normal_force[loaded],
                         tangential_force=tangential_force[loaded],
                         n_contacts=np.bincount(index, minlength=len(keys))[loaded])


# --------------------------------------------------------------------------- chains
def chain_links(centroid, major_stress, major_direction, particle_a, particle_b,
                angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Which particle pairs are force-chain links (Peters et al. 2005).

    A particle is a chain *candidate* when its major principal stress exceeds the mean major
    principal stress of all particles. Two candidates in contact are *linked* when the branch
    vector between their centroids lies within ``angle`` of the major principal direction of
    both, as an axis (angle to the nearer of ``+d`` and ``-d``; ``<= angle`` counts as within).

    Parameters
    ----------
    centroid : array, shape (n_particle, 2)
        m.
    major_stress : array, shape (n_particle,)
        Pa, compression positive.
    major_direction : array, shape (n_particle, 2)
        Unit vectors (sign arbitrary).
    particle_a, particle_b : array of int, shape (n_pair,)
        Particles in contact.
    angle : float
        Degrees, ``0 < angle <= 90``.

    Returns
    -------
    links : ndarray of bool, shape (n_pair,)
    candidate : ndarray of bool, shape (n_particle,)
    """
    if not 0 < angle <= 90:
        raise ValueError(f"force_chain_angle = {angle} degrees must lie in (0, 90]")
    major_stress = np.asarray(major_stress, dtype=float)
    finite = np.isfinite(major_stress)
    candidate = np.zeros(major_stress.shape, dtype=bool)
    if finite.any():
        candidate[finite] = major_stress[finite] > major_stress[finite].mean()
    particle_a = np.asarray(particle_a, dtype=np.int64)
    particle_b = np.asarray(particle_b, dtype=np.int64)
    branch = np.asarray(centroid)[particle_b] - np.asarray(centroid)[particle_a]
    length = np.linalg.norm(branch, axis=1)
    direction = np.asarray(major_direction, dtype=float)
    cos_a = np.abs(np.einsum("ij,ij->i", branch, direction[particle_a]))
    cos_b = np.abs(np.einsum("ij,ij->i", branch, direction[particle_b]))
    # cos(angle) with a hair of slack, so an angle of exactly `angle` counts as within it.
    limit = (math.cos(math.radians(angle)) - 1e-12) * length
    links = (candidate[particle_a] & candidate[particle_b] & (length > 0)
             & (cos_a >= limit) & (cos_b >= limit))
    return links, candidate


def force_chains(centroid, major_stress, major_direction, particle_a, particle_b,
                 angle: float, min_length: int = MIN_CHAIN_LENGTH) -> np.ndarray:
    """Force chain of every particle (Peters et al. 2005 criterion, connected components).

    Links are those of :func:`chain_links`. A chain is a **connected component** of the graph
    of links with at least ``min_length`` particles; we take whole components rather than
    growing straight chains particle by particle as Peters et al. do, so a chain may branch
    where a chain particle has more than two aligned candidate neighbours (the link criterion
    already confines a particle's links to a cone of ``angle`` about one axis).

    Parameters
    ----------
    centroid, major_stress, major_direction, particle_a, particle_b, angle
        As :func:`chain_links`.
    min_length : int
        Fewest particles of a chain (default 3).

    Returns
    -------
    ndarray of int64, shape (n_particle,)
        Chain id (0, 1, ... in order of each chain's lowest particle index), -1 outside chains.
    """
    links, _ = chain_links(centroid, major_stress, major_direction, particle_a, particle_b,
                           angle)
    return chains_from_links(len(major_stress), np.asarray(particle_a)[links],
                             np.asarray(particle_b)[links], min_length)


def chains_from_links(n_particle: int, particle_a, particle_b,
                      min_length: int = MIN_CHAIN_LENGTH) -> np.ndarray:
    """Chain id of every particle: connected components of the links with >= ``min_length``
    particles, numbered 0, 1, ... by lowest particle index; -1 outside chains.

    Parameters
    ----------
    n_particle : int
    particle_a, particle_b : array of int, shape (n_link,)
        The linked particles.
    min_length : int
    """
    a = np.asarray(particle_a, dtype=np.int64)
    b = np.asarray(particle_b, dtype=np.int64)
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n_particle, n_particle))
    _, label = connected_components(graph, directed=False)
    size = np.bincount(label, minlength=n_particle)
    in_chain = size[label] >= min_length
    chain = np.full(n_particle, -1, dtype=np.int64)
    if in_chain.any():
        # np.unique sorts the labels, and connected_components numbers them by lowest member.
        _, renumbered = np.unique(label[in_chain], return_inverse=True)
        chain[in_chain] = renumbered.ravel()
    return chain


# --------------------------------------------------------------------------- strong network
def strong_network(normal_force) -> tuple[np.ndarray, float, float]:
    """Strong network after Radjai et al. (1998): contacts with normal force above the mean.

    Parameters
    ----------
    normal_force : array, shape (n_pair,)
        N/m, one value per particle pair (:func:`particle_pairs`).

    Returns
    -------
    strong : ndarray of bool, shape (n_pair,)
    fraction : float
        Strong contacts over all contacts (NaN when there are none).
    share : float
        Sum of the strong normal forces over the sum of all normal forces (NaN when none).
    """
    force = np.asarray(normal_force, dtype=float)
    if force.size == 0:
        return np.zeros(0, dtype=bool), math.nan, math.nan
    strong = force > force.mean()
    total = force.sum()
    share = float(force[strong].sum() / total) if total > 0 else math.nan
    return strong, float(strong.mean()), share


# --------------------------------------------------------------------------- fabric
@dataclass(frozen=True)
class FabricAnisotropy:
    """Second-order anisotropies of the contact network (Rothenburg & Bathurst 1989, 2D).

    Attributes
    ----------
    contact_anisotropy : float
        a_c (1).
    normal_force_anisotropy, tangential_force_anisotropy : float
        a_n, a_t (1); NaN where a_c >= 1 (see :func:`fabric_anisotropy`).
    fabric_direction : float
        theta_c, major principal direction of the fabric tensor, degrees in [0, 180).
    normal_force_direction, tangential_force_direction : float
        theta_n, theta_t, degrees in [0, 180).
    mean_normal_force : float
        f_0, N/m.
    """

    contact_anisotropy: float
    normal_force_anisotropy: float
    tangential_force_anisotropy: float
    fabric_direction: float
    normal_force_direction: float
    tangential_force_direction: float
    mean_normal_force: float


def _deviator_and_direction(tensor: np.ndarray) -> tuple[float, float]:
    """Difference of the eigenvalues and the major direction (degrees, [0, 180))."""
    values, vectors = np.linalg.eigh(tensor)
    major = vectors[:, 1]
    direction = math.degrees(math.atan2(major[1], major[0])) % 180.0
    if math.isclose(direction, 180.0):
        direction = 0.0
    return float(values[1] - values[0]), direction


def fabric_anisotropy(normal, normal_force, tangential_force) -> FabricAnisotropy:
    """Contact-normal and contact-force anisotropies of a set of contacts.

    The 2D second-order forms of Rothenburg & Bathurst (1989) for the density of contact
    normals ``E``, the mean normal force ``f_n`` and the mean tangential force ``f_t`` in the
    direction ``theta``::

        E(theta)   = [1 + a_c cos 2(theta - theta_c)] / (2 pi)
        f_n(theta) = f_0 [1 + a_n cos 2(theta - theta_n)]
        f_t(theta) = -f_0 a_t sin 2(theta - theta_t)

    are fitted through tensors (the discrete equivalent of their Fourier fit). With ``n`` the
    unit normal and ``t`` the tangent (``n`` turned +90°) of each of the N contacts:

    * fabric ``phi = <n n>`` (trace 1), ``a_c = 2 (phi_1 - phi_2)``, ``theta_c`` the major
      direction of ``phi`` (all normals along x: ``a_c = 2``; isotropic: 0);
    * each contact is weighted by ``1 / (2 pi E(theta))`` = ``1 / (1 + 4 n . dev(phi) . n)``
      so the force tensors average over directions, not over contacts:
      ``chi_n = <f_n n n / w>``, ``chi_t = <f_t sym(t n) / w>``;
    * ``f_0 = tr chi_n``, ``a_n = 2 (chi_n1 - chi_n2) / f_0``,
      ``a_t = 2 (chi_t1 - chi_t2) / f_0`` with their major directions ``theta_n``,
      ``theta_t``.

    For the three forms above these recover a_c, a_n, a_t and the directions exactly when the
    contact directions sample the circle evenly; a_n and a_t are magnitudes (>= 0).

    Parameters
    ----------
    normal : array, shape (n_contact, 2)
        Unit contact normals (the sign does not matter).
    normal_force, tangential_force : array, shape (n_contact,)
        N/m; the tangential force along ``t`` (its sign flips with ``n`` together with ``t``,
        so the result does not depend on which way ``n`` points).

    Returns
    -------
    FabricAnisotropy
        All NaN without contacts. The weights are positive only while ``a_c < 1`` (where E is
        a density); for ``a_c >= 1`` a_n, a_t and their directions are NaN.
    """
    normal = np.asarray(normal, dtype=float).reshape(-1, 2)
    fn = np.asarray(normal_force, dtype=float)
    ft = np.asarray(tangential_force, dtype=float)
    if not len(normal) == len(fn) == len(ft):
        raise ValueError("normal, normal_force and tangential_force must have one length")
    nan = math.nan
    if len(normal) == 0:
        return FabricAnisotropy(nan, nan, nan, nan, nan, nan, nan)
    nn = normal[:, :, None] * normal[:, None, :]
    phi = nn.mean(axis=0)
    difference, fabric_direction = _deviator_and_direction(phi)
    contact_anisotropy = 2.0 * difference / float(np.trace(phi))
    if not contact_anisotropy < 1.0:
        return FabricAnisotropy(contact_anisotropy, nan, nan, fabric_direction, nan, nan, nan)
    deviator = phi - 0.5 * np.trace(phi) * np.eye(2)
    weight = 1.0 + 4.0 * np.einsum("ci,ij,cj->c", normal, deviator, normal)
    tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
    tn = tangent[:, :, None] * normal[:, None, :]
    sym_tn = 0.5 * (tn + np.transpose(tn, (0, 2, 1)))
    chi_n = np.mean((fn / weight)[:, None, None] * nn, axis=0)
    chi_t = np.mean((ft / weight)[:, None, None] * sym_tn, axis=0)
    f0 = float(np.trace(chi_n))
    dn, theta_n = _deviator_and_direction(chi_n)
    dt, theta_t = _deviator_and_direction(chi_t)
    return FabricAnisotropy(contact_anisotropy=contact_anisotropy,
                            normal_force_anisotropy=2.0 * dn / f0,
                            tangential_force_anisotropy=2.0 * dt / f0,
                            fabric_direction=fabric_direction, normal_force_direction=theta_n,
                            tangential_force_direction=theta_t, mean_normal_force=f0)


# --------------------------------------------------------------------------- one snapshot
@dataclass(frozen=True)
class SnapshotNetwork:
    """The force network of one snapshot.

    Attributes
    ----------
    snapshot : int
        Position along ``snapshot``.
    axial_strain : float
    centroid : ndarray, shape (n_particle, 2)
        m.
    stress : ndarray, shape (n_particle, 2, 2)
        Particle stress, Pa, compression positive.
    major_stress, minor_stress : ndarray, shape (n_particle,)
        Pa.
    major_direction : ndarray, shape (n_particle, 2)
    chain : ndarray of int64, shape (n_particle,)
        Force chain id, -1 outside chains.
    pairs : ParticlePairs
    links : ndarray of bool, shape (n_pair,)
        Chain links (both particles in one chain of at least three).
    strong : ndarray of bool, shape (n_pair,)
    strong_contact_fraction, strong_force_share : float
    fabric : FabricAnisotropy
    """

    snapshot: int
    axial_strain: float
    centroid: np.ndarray
    stress: np.ndarray
    major_stress: np.ndarray
    minor_stress: np.ndarray
    major_direction: np.ndarray
    chain: np.ndarray
    pairs: ParticlePairs
    links: np.ndarray
    strong: np.ndarray
    strong_contact_fraction: float
    strong_force_share: float
    fabric: FabricAnisotropy


def _n_particle(run: xr.Dataset) -> int:
    if "particle" in run.sizes:
        return int(run.sizes["particle"])
    return int(np.max(run["element_particle"].values)) + 1


def snapshot_network(run: xr.Dataset, snapshot: int, force_chain_angle: float) -> SnapshotNetwork:
    """Particle stresses, force chains, strong network and fabric of one snapshot.

    Parameters
    ----------
    run : xarray.Dataset
        Run file (see the module docstring for the variables used).
    snapshot : int
        Position along ``snapshot``.
    force_chain_angle : float
        Degrees (``analysis.force_chain_angle``).

    Returns
    -------
    SnapshotNetwork
    """
    snapshot = _check_snapshot(run, snapshot)
    n_particle = _n_particle(run)
    stress, centroid, _ = particle_stress(
        run["node_position"].values[snapshot], run["element_nodes"].values,
        run["element_particle"].values, run["element_stress"].values[snapshot], n_particle)
    major, minor, direction = principal_stresses(stress)
    pairs = particle_pairs(snapshot_contacts(run, snapshot), n_particle)
    links, _ = chain_links(centroid, major, direction, pairs.particle_a, pairs.particle_b,
                           force_chain_angle)
    chain = chains_from_links(n_particle, pairs.particle_a[links], pairs.particle_b[links])
    # Links of components shorter than a chain are not drawn as chain links.
    links &= chain[pairs.particle_a] >= 0
    strong, fraction, share = strong_network(pairs.normal_force)
    fabric = fabric_anisotropy(pairs.normal, pairs.normal_force, pairs.tangential_force)
    strain = (float(run["snapshot_axial_strain"].values[snapshot])
              if "snapshot_axial_strain" in run.coords or "snapshot_axial_strain" in run
              else math.nan)
    return SnapshotNetwork(snapshot=snapshot, axial_strain=strain, centroid=centroid,
                           stress=stress, major_stress=major, minor_stress=minor,
                           major_direction=direction, chain=chain, pairs=pairs, links=links,
                           strong=strong, strong_contact_fraction=fraction,
                           strong_force_share=share, fabric=fabric)


def failed_cies(run: xr.Dataset, snapshot: int) -> np.ndarray:
    """Whether each CIE has failed at a snapshot (``cie_damage == 1``), shape (n_cie,) bool."""
    snapshot = _check_snapshot(run, snapshot)
    return np.asarray(run["cie_damage"].values[snapshot]) >= 1.0


# --------------------------------------------------------------------------- statistics
def _chain_lengths(chain: np.ndarray) -> np.ndarray:
    return np.bincount(chain[chain >= 0]) if np.any(chain >= 0) else np.zeros(0, np.int64)


def network_statistics(run: xr.Dataset, config: Mapping) -> xr.Dataset:
    """Force-network statistics of every snapshot of a run.

    Parameters
    ----------
    run : xarray.Dataset
        Run file with snapshots.
    config : mapping
        Full configuration; ``config["analysis"]["force_chain_angle"]`` (degrees) is used.

    Returns
    -------
    xarray.Dataset
        On dimension ``snapshot`` (coordinate ``snapshot_axial_strain``), the variables of
        :data:`NETWORK_VARIABLES` with their units and long names: chain counts and lengths
        (particles; a snapshot without chains has max length 0 and mean length NaN), the
        fraction of particles in chains, the strong network, the anisotropies and the fabric
        direction.
        Breakable runs (a ``cie`` dimension) also have ``chain_failure_share`` (NaN at the
        first snapshot and where no CIE failed since the previous one),
        ``previous_fraction_in_chains`` and ``previous_chain_cie_fraction`` (the shares a
        failure would fall in chain particles by chance, by particle and by CIE count).
    """
    angle = float(config["analysis"]["force_chain_angle"])
    n_snapshot = run.sizes.get("snapshot", 0)
    n_particle = _n_particle(run)
    columns = {name: np.full(n_snapshot, np.nan) for name in NETWORK_VARIABLES}
    breakable = run.sizes.get("cie", 0) > 0 and "cie_damage" in run
    if breakable:
        cie_particle = np.asarray(run["cie_particle"].values, dtype=np.int64)
    previous_chain = previous_failed = None
    for k in range(n_snapshot):
        network = snapshot_network(run, k, angle)
        lengths = _chain_lengths(network.chain)
        columns["n_force_chains"][k] = len(lengths)
        columns["mean_chain_length"][k] = lengths.mean() if len(lengths) else math.nan
        columns["max_chain_length"][k] = lengths.max() if len(lengths) else 0.0
        columns["fraction_in_chains"][k] = np.mean(network.chain >= 0)
        columns["strong_contact_fraction"][k] = network.strong_contact_fraction
        columns["strong_force_share"][k] = network.strong_force_share
        columns["contact_anisotropy"][k] = network.fabric.contact_anisotropy
        columns["normal_force_anisotropy"][k] = network.fabric.normal_force_anisotropy
        columns["tangential_force_anisotropy"][k] = network.fabric.tangential_force_anisotropy
        columns["fabric_direction"][k] = network.fabric.fabric_direction
        columns["n_particle_contacts"][k] = len(network.pairs)
        if breakable:
            failed = failed_cies(run, k)
            if previous_chain is not None:
                in_chain = previous_chain[cie_particle] >= 0
                new = failed & ~previous_failed
                if new.any():
                    columns["chain_failure_share"][k] = np.mean(in_chain[new])
                columns["previous_fraction_in_chains"][k] = np.mean(previous_chain >= 0)
                intact = ~previous_failed
                if intact.any():
                    columns["previous_chain_cie_fraction"][k] = np.mean(in_chain[intact])
            previous_chain, previous_failed = network.chain, failed
    breakable_only = ("chain_failure_share", "previous_fraction_in_chains",
                      "previous_chain_cie_fraction")
    data_vars = {}
    for name, values in columns.items():
        if name in breakable_only and not breakable:
            continue
        units, long_name = NETWORK_VARIABLES[name]
        data_vars[name] = xr.Variable(("snapshot",), values,
                                      {"units": units, "long_name": long_name})
    coords = {}
    if "snapshot_axial_strain" in run.variables:
        strain = run["snapshot_axial_strain"]
        coords["snapshot_axial_strain"] = ("snapshot", strain.values, dict(strain.attrs))
    attrs = {"force_chain_angle": angle, "n_particle": n_particle,
             "particle_definition": "original grains (element_particle); fragments of a grain "
                                    "stay one particle"}
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)
