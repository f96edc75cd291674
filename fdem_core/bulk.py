"""Four-node quadrilateral bulk element: plane strain, large rotations.

Formulation
-----------
Total-Lagrangian St Venant--Kirchhoff material (isotropic, Lamé constants ``lambda`` and ``mu``),
plane strain with unit thickness, one-point (centroid) integration and a rotation-invariant
hourglass stiffness, lumped mass. All quantities refer to the reference configuration ``X``
(stress-free node positions); ``x`` is the current configuration.

With the centroid shape-function gradient ``B[a, J] = dN_a/dX_J`` (the uniform-gradient formula,
which in 2D equals both the one-point-quadrature gradient and the mean gradient):

* deformation gradient ``F_iJ = sum_a x_ai B_aJ``, Green strain ``E = (F^T F - I) / 2``;
* second Piola--Kirchhoff stress ``S = lambda tr(E) I + 2 mu E``;
* stiffness-proportional damping ``S_d = beta (lambda tr(Edot) I + 2 mu Edot)``, with
  ``Edot = (Fdot^T F + F^T Fdot) / 2``, so that rigid motion is not resisted;
* internal nodal force ``f_ai = A0 sum_J [F (S + S_d)]_iJ B_aJ`` (N/m);
* hourglass control: ``q_i = sum_a gamma_a x_ai`` with the Flanagan--Belytschko vector ``gamma``
  (orthogonal to constant and linear fields), energy ``k_hg |q|^2 / 2`` and force
  ``k_hg (q_i + beta qdot_i) gamma_a``, where
  ``k_hg = c_hg (lambda + 3 mu) / 24 * A0 * sum_{a,I} B_aI^2``. With ``c_hg = 1`` this is the
  hourglass-mode energy of the fully integrated bilinear square.

The returned force is the internal (resisting) force ``f_int = dU/dx`` plus damping; the solver
computes ``a = (f_ext - f_int) / m``. Tension is positive.

The element kernel :func:`_quad_forces` is a plain ``@njit`` function that the time-step driver
calls on blocks of elements inside its ``prange`` loop; it writes only its elements' slots of its
outputs.
"""

import numpy as np
from numba import njit

__all__ = [
    "DEFAULT_HOURGLASS_COEFFICIENT",
    "assemble_nodal",
    "bulk_geometry",
    "lame_parameters",
    "lumped_mass",
    "quad_internal_forces",
]

#: Default hourglass coefficient ``c_hg`` (dimensionless). Our own choice: 1 reproduces the
#: fully integrated (shear-locking) bilinear element in the hourglass mode of a square; 2/3 is
#: close to the non-locking bending energy at nu = 0.2.
DEFAULT_HOURGLASS_COEFFICIENT = 2.0 / 3.0

# --------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def _quad_geometry(reference_position, element_nodes, shape_gradient, element_area,
                   hourglass_vector, corner_jacobian):
    """Fill the reference geometry of every element (serial; runs once)."""
    n_elements = element_nodes.shape[0]
    rel_x = np.empty(4)
    rel_y = np.empty(4)
    for e in range(n_elements):
        # Coordinates relative to the first corner: the formulas below are translation
        # invariant, and this avoids cancellation when the mesh lies far from the origin.
        n0 = element_nodes[e, 0]
        for a in range(4):
            node = element_nodes[e, a]
            rel_x[a] = reference_position[node, 0] - reference_position[n0, 0]
            rel_y[a] = reference_position[node, 1] - reference_position[n0, 1]

        twice_area = 0.0
        for a in range(4):
            b = (a + 1) % 4
            twice_area += rel_x[a] * rel_y[b] - rel_x[b] * rel_y[a]
        area = 0.5 * twice_area
        element_area[e] = area

        for a in range(4):
            nxt = (a + 1) % 4
            prv = (a + 3) % 4
            # det(dX/d(xi, eta)) of the bilinear map at corner a: a quarter of the cross
            # product of the two edges leaving that corner (next edge, then previous edge).
            ex_n = rel_x[nxt] - rel_x[a]
            ey_n = rel_y[nxt] - rel_y[a]
            ex_p = rel_x[prv] - rel_x[a]
            ey_p = rel_y[prv] - rel_y[a]
            corner_jacobian[e, a] = 0.25 * (ex_n * ey_p - ey_n * ex_p)
            if area != 0.0:
                shape_gradient[e, a, 0] = (rel_y[nxt] - rel_y[prv]) / twice_area
                shape_gradient[e, a, 1] = (rel_x[prv] - rel_x[nxt]) / twice_area
            else:
                shape_gradient[e, a, 0] = 0.0
                shape_gradient[e, a, 1] = 0.0

        # h . X_I with the alternating base vector h = (1, -1, 1, -1).
        h_dot_x = rel_x[0] - rel_x[1] + rel_x[2] - rel_x[3]
        h_dot_y = rel_y[0] - rel_y[1] + rel_y[2] - rel_y[3]
        for a in range(4):
            h_a = 1.0 if a % 2 == 0 else -1.0
            hourglass_vector[e, a] = h_a - (h_dot_x * shape_gradient[e, a, 0]
                                            + h_dot_y * shape_gradient[e, a, 1])


@njit(cache=True)
def _relative_to_corner_0(flat, n0, n1, n2, n3):
    """Vectors (x, y) from corner 0 to corners 1, 2, 3 in the flat array ``flat`` of nodal
    vectors, whose x components are at offsets ``n0`` to ``n3``."""
    x0 = flat[n0]
    y0 = flat[n0 + 1]
    return (flat[n1] - x0, flat[n1 + 1] - y0, flat[n2] - x0, flat[n2 + 1] - y0,
            flat[n3] - x0, flat[n3 + 1] - y0)


@njit(cache=True)
def _corner_sum(x1, y1, x2, y2, x3, y3, c1, d1, c2, d2, c3, d3):
    """``sum_a (x_a c_a, x_a d_a, y_a c_a, y_a d_a)`` over corners 1-3, added in corner order:
    with ``(c, d)`` the shape gradient it is F (or Fdot) row by row; with ``c = d`` the
    hourglass vector, its first and third entries are the hourglass mode ``(q_x, q_y)``."""
    return (x1 * c1 + x2 * c2 + x3 * c3, x1 * d1 + x2 * d2 + x3 * d3,
            y1 * c1 + y2 * c2 + y3 * c3, y1 * d1 + y2 * d2 + y3 * d3)


@njit(cache=True)
def _hourglass_stiffness(shape_gradient, element_area, lame_lambda, shear_modulus,
                         hourglass_coefficient, out):
    """Hourglass stiffness of each element, ``k_hg = c_hg (lambda + 3 mu) / 24 A0 sum_a |B_a|^2``
    (Pa: the force per unit length, N/m, per metre of hourglass mode), into ``out``
    (n_elements,).

    ``shape_gradient`` (n_elements, 4, 2) 1/m and ``element_area`` (n_elements,) m^2 are the
    reference geometry, ``lame_lambda`` and ``shear_modulus`` (n_elements,) Pa, and
    ``hourglass_coefficient`` the dimensionless c_hg. Compiled, so that the arithmetic is the
    one the element kernel did in every step (the sum grouped per corner, as a loop over the
    corners adds it).
    """
    for e in range(shape_gradient.shape[0]):
        grad_sq = ((shape_gradient[e, 0, 0] * shape_gradient[e, 0, 0]
                    + shape_gradient[e, 0, 1] * shape_gradient[e, 0, 1])
                   + (shape_gradient[e, 1, 0] * shape_gradient[e, 1, 0]
                      + shape_gradient[e, 1, 1] * shape_gradient[e, 1, 1])
                   + (shape_gradient[e, 2, 0] * shape_gradient[e, 2, 0]
                      + shape_gradient[e, 2, 1] * shape_gradient[e, 2, 1])
                   + (shape_gradient[e, 3, 0] * shape_gradient[e, 3, 0]
                      + shape_gradient[e, 3, 1] * shape_gradient[e, 3, 1]))
        out[e] = (hourglass_coefficient * (lame_lambda[e] + 3.0 * shear_modulus[e]) / 24.0
                  * element_area[e] * grad_sq)


@njit(cache=True, inline="always")
def _quad_element(i, first, damped, record, damping_beta, dt, nodes, flat_position, flat_velocity,
                  gradient, hourglass, force, block_lambda, block_mu, block_area,
                  block_hourglass_stiffness, block_damping_energy, element_stress,
                  element_strain_energy, element_damping_power):
    """Element ``first + i`` of :func:`_quad_forces`.

    ``i`` is its row in the block's flat views made by :func:`_quad_forces` (``nodes``,
    ``gradient``, ``hourglass``, ``force`` and the ``block_*`` arrays: the block's rows of the
    kernel's arguments, flattened, same units); ``flat_position`` and ``flat_velocity`` are the
    whole (n_node * 2,) arrays; ``element_stress``, ``element_strain_energy`` and
    ``element_damping_power`` are indexed by ``first + i``. ``damped`` (a constant where it is
    inlined, so the element has no branch on it): read the velocities and compute the damping
    stress, power and energy; otherwise the power is 0 and the damping energy is left alone.
    """
    e = first + i
    element_lambda = block_lambda[i]
    element_mu = block_mu[i]
    area = block_area[i]
    # offsets of the corners' x in the flat position and velocity arrays
    n0 = 2 * nodes[4 * i]
    n1 = 2 * nodes[4 * i + 1]
    n2 = 2 * nodes[4 * i + 2]
    n3 = 2 * nodes[4 * i + 3]
    b00 = gradient[8 * i]
    b01 = gradient[8 * i + 1]
    b10 = gradient[8 * i + 2]
    b11 = gradient[8 * i + 3]
    b20 = gradient[8 * i + 4]
    b21 = gradient[8 * i + 5]
    b30 = gradient[8 * i + 6]
    b31 = gradient[8 * i + 7]
    g0 = hourglass[4 * i]
    g1 = hourglass[4 * i + 1]
    g2 = hourglass[4 * i + 2]
    g3 = hourglass[4 * i + 3]

    # Positions and velocities relative to corner 0. Since sum_a B_a = 0 and
    # sum_a gamma_a = 0, F = sum_a x_a B_a is the sum over corners 1-3 of these, without the
    # cancellation of large absolute coordinates (corner 0 adds exactly nothing).
    dx1, dy1, dx2, dy2, dx3, dy3 = _relative_to_corner_0(flat_position, n0, n1, n2, n3)
    # deformation gradient F, hourglass modes q
    f00, f01, f10, f11 = _corner_sum(dx1, dy1, dx2, dy2, dx3, dy3,
                                     b10, b11, b20, b21, b30, b31)
    q0, _, q1, _ = _corner_sum(dx1, dy1, dx2, dy2, dx3, dy3, g1, g1, g2, g2, g3, g3)
    two_mu = 2.0 * element_mu
    k_hg = block_hourglass_stiffness[i]
    if damped:
        dvx1, dvy1, dvx2, dvy2, dvx3, dvy3 = _relative_to_corner_0(flat_velocity, n0, n1,
                                                                   n2, n3)
        # their rates Fdot, qdot
        fd00, fd01, fd10, fd11 = _corner_sum(dvx1, dvy1, dvx2, dvy2, dvx3, dvy3,
                                             b10, b11, b20, b21, b30, b31)
        qd0, _, qd1, _ = _corner_sum(dvx1, dvy1, dvx2, dvy2, dvx3, dvy3,
                                     g1, g1, g2, g2, g3, g3)
        # Green strain rate Edot = sym(F^T Fdot), the damping stress S_d and its P = F S_d
        ed00 = f00 * fd00 + f10 * fd10
        ed11 = f01 * fd01 + f11 * fd11
        ed01 = 0.5 * (f00 * fd01 + f10 * fd11 + fd00 * f01 + fd10 * f11)
        trace_ed = ed00 + ed11
        sd00 = damping_beta * (element_lambda * trace_ed + two_mu * ed00)
        sd11 = damping_beta * (element_lambda * trace_ed + two_mu * ed11)
        sd01 = damping_beta * (two_mu * ed01)
        pd00 = f00 * sd00 + f01 * sd01
        pd01 = f00 * sd01 + f01 * sd11
        pd10 = f10 * sd00 + f11 * sd01
        pd11 = f10 * sd01 + f11 * sd11
        hg0 = k_hg * (q0 + damping_beta * qd0)
        hg1 = k_hg * (q1 + damping_beta * qd1)
        # sum_a f_damp_a . v_a, in closed form: A0 S_d : Edot + beta k_hg |qdot|^2. The
        # closed form is non-negative by construction for a positive-definite elasticity
        # tensor.
        damping_power = (area * (sd00 * ed00 + sd11 * ed11 + 2.0 * sd01 * ed01)
                         + damping_beta * k_hg * (qd0 * qd0 + qd1 * qd1))
    else:
        pd00 = pd01 = pd10 = pd11 = 0.0
        hg0 = k_hg * q0
        hg1 = k_hg * q1
        damping_power = 0.0

    # Green strain (symmetric; E_zz = 0 in plane strain).
    e00 = 0.5 * (f00 * f00 + f10 * f10 - 1.0)
    e11 = 0.5 * (f01 * f01 + f11 * f11 - 1.0)
    e01 = 0.5 * (f00 * f01 + f10 * f11)
    trace_e = e00 + e11
    s00 = element_lambda * trace_e + two_mu * e00
    s11 = element_lambda * trace_e + two_mu * e11
    s01 = two_mu * e01
    # First Piola-Kirchhoff stress of the elastic part, P = F S, and of both
    p00 = f00 * s00 + f01 * s01
    p01 = f00 * s01 + f01 * s11
    p10 = f10 * s00 + f11 * s01
    p11 = f10 * s01 + f11 * s11
    pt00 = p00 + pd00
    pt01 = p01 + pd01
    pt10 = p10 + pd10
    pt11 = p11 + pd11
    force[8 * i] = area * (pt00 * b00 + pt01 * b01) + hg0 * g0
    force[8 * i + 1] = area * (pt10 * b00 + pt11 * b01) + hg1 * g0
    force[8 * i + 2] = area * (pt00 * b10 + pt01 * b11) + hg0 * g1
    force[8 * i + 3] = area * (pt10 * b10 + pt11 * b11) + hg1 * g1
    force[8 * i + 4] = area * (pt00 * b20 + pt01 * b21) + hg0 * g2
    force[8 * i + 5] = area * (pt10 * b20 + pt11 * b21) + hg1 * g2
    force[8 * i + 6] = area * (pt00 * b30 + pt01 * b31) + hg0 * g3
    force[8 * i + 7] = area * (pt10 * b30 + pt11 * b31) + hg1 * g3

    if record:
        # Cauchy stress of the elastic part, sigma = P F^T / det F.
        inv_det = 1.0 / (f00 * f11 - f01 * f10)
        element_stress[e, 0] = (p00 * f00 + p01 * f01) * inv_det
        element_stress[e, 1] = (p10 * f10 + p11 * f11) * inv_det
        element_stress[e, 2] = (p00 * f10 + p01 * f11) * inv_det
        element_strain_energy[e] = (
            0.5 * area * (s00 * e00 + s11 * e11 + 2.0 * s01 * e01)
            + 0.5 * k_hg * (q0 * q0 + q1 * q1))

    if damped:
        block_damping_energy[i] += damping_power * dt
    if record:
        element_damping_power[e] = damping_power


@njit(cache=True)
def _quad_forces(first, last, position, velocity, element_nodes, shape_gradient, element_area,
                 hourglass_vector, lame_lambda, shear_modulus, hourglass_stiffness,
                 damping_beta, element_force, element_stress, element_strain_energy,
                 element_damping_power, element_damping_energy, dt, record):
    """Internal force, Cauchy stress, strain energy and damping power of elements ``first`` to
    ``last - 1``.

    Writes ``element_force[e]`` (4, 2) N/m of those elements, adds the damping power times
    ``dt`` (s) to ``element_damping_energy[e]`` (J/m) and, when ``record``, writes
    ``element_stress[e]`` (xx, yy, xy) Pa, ``element_strain_energy[e]`` J/m and
    ``element_damping_power[e]`` W/m, and nothing else; ``lame_lambda`` and ``shear_modulus``
    are per element (n_elements,) Pa, and so is ``hourglass_stiffness``
    (:func:`_hourglass_stiffness`, Pa; constant in time, so made once rather than in every
    step: 1.08-1.10x on this kernel). The time-step driver records only in the last step of a
    call, the only one whose stresses, energies and powers anyone reads, and so writes 40 bytes
    less per element in every other step (and skips the Cauchy stress).
    Without damping (``damping_beta == 0``: damping kind 'local' or 'none') the velocities are
    not read, the damping energy is left as it is and the damping power is 0; the forces are
    those of the damped formulas at rest (1.5x as fast as them).
    Plain (not parallel) so that the driver can call it on blocks of elements inside its
    ``prange`` loop (one call per block: a call costs more than an element).
    """
    # Flat views of the block, indexed from 0: with literal row lengths, and element indices the
    # compiler knows are not negative, an address is a shift and an add (not a multiply by a
    # row length reloaded from the array, and a wraparound test). The corners are written out,
    # so each element's gradients and hourglass vector are loaded once. The same arithmetic in
    # the same order as loops over the corners of two-dimensional arrays (the same values; an
    # exact zero may come out as -0.0 where the loop's 0.0 start gave +0.0), in about 0.85 of
    # the time.
    n_block = last - first
    nodes = element_nodes[first:last].reshape(-1)
    flat_position = position.reshape(-1)
    flat_velocity = velocity.reshape(-1)
    gradient = shape_gradient[first:last].reshape(-1)
    hourglass = hourglass_vector[first:last].reshape(-1)
    force = element_force[first:last].reshape(-1)
    block_lambda = lame_lambda[first:last]
    block_mu = shear_modulus[first:last]
    block_area = element_area[first:last]
    block_hourglass_stiffness = hourglass_stiffness[first:last]
    block_damping_energy = element_damping_energy[first:last]
    # Two loops, one per value of ``damped``: the element inlined with a constant flag has no
    # branch in it. (A test of the flag inside one loop cost the damped elements 1.07-1.14x:
    # the compiler did not split the loop by it.)
    if damping_beta != 0.0:
        for i in range(n_block):
            _quad_element(i, first, True, record, damping_beta, dt, nodes, flat_position,
                          flat_velocity, gradient, hourglass, force, block_lambda, block_mu,
                          block_area, block_hourglass_stiffness, block_damping_energy,
                          element_stress, element_strain_energy, element_damping_power)
    else:
        for i in range(n_block):
            _quad_element(i, first, False, record, damping_beta, dt, nodes, flat_position,
                          flat_velocity, gradient, hourglass, force, block_lambda, block_mu,
                          block_area, block_hourglass_stiffness, block_damping_energy,
                          element_stress, element_strain_energy, element_damping_power)


@njit(cache=True)
def _quad_forces_serial(position, velocity, element_nodes, shape_gradient, element_area,
                        hourglass_vector, lame_lambda, shear_modulus, hourglass_coefficient,
                        damping_beta, element_force, element_stress, element_strain_energy,
                        element_damping_power):
    """:func:`_quad_forces` over all elements, with one material (scalar Lamé constants)."""
    n_elements = element_nodes.shape[0]
    lame_lambda = np.full(n_elements, lame_lambda)
    shear_modulus = np.full(n_elements, shear_modulus)
    hourglass_stiffness = np.empty(n_elements)
    _hourglass_stiffness(shape_gradient, element_area, lame_lambda, shear_modulus,
                         hourglass_coefficient, hourglass_stiffness)
    _quad_forces(0, n_elements, position, velocity, element_nodes, shape_gradient, element_area,
                 hourglass_vector, lame_lambda, shear_modulus, hourglass_stiffness, damping_beta,
                 element_force, element_stress, element_strain_energy, element_damping_power,
                 np.zeros(n_elements), 0.0, True)


@njit(cache=True)
def _lumped_mass(element_nodes, element_area, density, nodal_mass):
    """Add a quarter of each element's mass to each of its corners, in element order.

    ``density`` holds one value per element."""
    for e in range(element_nodes.shape[0]):
        quarter = 0.25 * density[e] * element_area[e]
        for a in range(4):
            nodal_mass[element_nodes[e, a]] += quarter


@njit(cache=True)
def _assemble_nodal(element_nodes, element_force, nodal_force):
    """Sum element corner forces into nodes, in element order (serial)."""
    for e in range(element_nodes.shape[0]):
        for a in range(4):
            node = element_nodes[e, a]
            nodal_force[node, 0] += element_force[e, a, 0]
            nodal_force[node, 1] += element_force[e, a, 1]


# --------------------------------------------------------------------------------------------
# Argument checks
# --------------------------------------------------------------------------------------------


def _real_array(name, value, shape):
    """Return ``value`` as a C-contiguous float64 array of ``shape`` (None = any length)."""
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise TypeError(f"{name} must hold real numbers, got dtype {array.dtype}")
    if array.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(array.shape, shape, strict=True)
    ):
        wanted = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {wanted}, got {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return array


def _element_nodes(value, n_nodes):
    """Return connectivity as C-contiguous int64 (m, 4), every index in [0, n_nodes)."""
    array = np.asarray(value)
    if array.dtype.kind not in "iu":
        raise TypeError(f"element_nodes must hold integers, got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != 4:
        raise ValueError(f"element_nodes must have shape (*, 4), got {array.shape}")
    if array.size and (array.min() < 0 or array.max() >= n_nodes):
        raise ValueError(
            f"element_nodes must index nodes 0..{n_nodes - 1}, got values in "
            f"[{array.min()}, {array.max()}]"
        )
    return np.ascontiguousarray(array, dtype=np.int64)


def _real_scalar(name, value):
    """Return ``value`` as a finite Python float."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def _node_count(value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"n_nodes must be an integer, got {type(value).__name__}")
    if value < 0:
        raise ValueError(f"n_nodes must be >= 0, got {value}")
    return int(value)


def _positive_area(element_area, n_elements):
    area = _real_array("element_area", element_area, (n_elements,))
    if np.any(area <= 0.0):
        bad = int(np.flatnonzero(area <= 0.0)[0])
        raise ValueError(f"element_area must be > 0, element {bad} has {area[bad]}")
    return area


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def lame_parameters(youngs_modulus, poisson_ratio):
    """Lamé constants of isotropic linear elasticity, as used in plane strain.

    Parameters
    ----------
    youngs_modulus : float
        Young's modulus E (Pa), > 0.
    poisson_ratio : float
        Poisson's ratio nu (1), in the open interval (-1, 0.5).

    Returns
    -------
    lame_lambda : float
        First Lamé constant ``E nu / ((1 + nu)(1 - 2 nu))`` (Pa).
    shear_modulus : float
        Shear modulus ``mu = E / (2 (1 + nu))`` (Pa).
    """
    youngs_modulus = _real_scalar("youngs_modulus", youngs_modulus)
    poisson_ratio = _real_scalar("poisson_ratio", poisson_ratio)
    if youngs_modulus <= 0.0:
        raise ValueError(f"youngs_modulus must be > 0, got {youngs_modulus}")
    if not -1.0 < poisson_ratio < 0.5:
        raise ValueError(f"poisson_ratio must lie in (-1, 0.5), got {poisson_ratio}")
    lame_lambda = (youngs_modulus * poisson_ratio
                   / ((1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio)))
    shear_modulus = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return lame_lambda, shear_modulus


def bulk_geometry(reference_position, element_nodes):
    """Reference geometry of 4-node quadrilaterals, with a mesh-quality check.

    Parameters
    ----------
    reference_position : array_like, shape (n, 2)
        Node positions X in the stress-free reference configuration (m).
    element_nodes : array_like of int, shape (m, 4)
        Corner node indices of each element, counter-clockwise.

    Returns
    -------
    shape_gradient : ndarray, shape (m, 4, 2)
        ``B[e, a, I] = dN_a/dX_I`` at the centroid (1/m), uniform-gradient formula
        ``B_a = (Y_{a+1} - Y_{a-1}, X_{a-1} - X_{a+1}) / (2 A0)``.
    element_area : ndarray, shape (m,)
        Reference area A0 (m^2 per metre of thickness, i.e. m^2), shoelace formula.
    hourglass_vector : ndarray, shape (m, 4)
        ``gamma[e, a] = h_a - sum_I (h . X_I) B[e, a, I]`` with ``h = (1, -1, 1, -1)`` (1);
        orthogonal to constant and linear nodal fields.

    Raises
    ------
    ValueError
        On wrong shapes, out-of-range node indices, non-finite positions, or an element whose
        bilinear-map Jacobian is not positive at every corner (clockwise, non-convex or
        degenerate); the message names the first such element and its corner Jacobians.
    TypeError
        On non-numeric positions or non-integer connectivity.
    """
    reference_position = _real_array("reference_position", reference_position, (None, 2))
    element_nodes = _element_nodes(element_nodes, reference_position.shape[0])
    n_elements = element_nodes.shape[0]
    shape_gradient = np.empty((n_elements, 4, 2))
    element_area = np.empty(n_elements)
    hourglass_vector = np.empty((n_elements, 4))
    corner_jacobian = np.empty((n_elements, 4))
    _quad_geometry(reference_position, element_nodes, shape_gradient, element_area,
                   hourglass_vector, corner_jacobian)
    bad = np.flatnonzero(~np.all(corner_jacobian > 0.0, axis=1) | ~(element_area > 0.0))
    if bad.size:
        e = int(bad[0])
        jac = ", ".join(f"{j:.6g}" for j in corner_jacobian[e])
        raise ValueError(
            f"element_nodes: element {e} (nodes {element_nodes[e].tolist()}) is inverted, "
            f"non-convex or degenerate: corner Jacobians ({jac}) m^2 must all be > 0 "
            f"(corners must be counter-clockwise); {bad.size} bad element(s) in total"
        )
    return shape_gradient, element_area, hourglass_vector


def lumped_mass(element_nodes, element_area, density, n_nodes):
    """Lumped nodal masses: a quarter of each element's mass at each corner.

    Parameters
    ----------
    element_nodes : array_like of int, shape (m, 4)
        Corner node indices of each element.
    element_area : array_like, shape (m,)
        Reference element areas A0 (m^2), > 0.
    density : float or array_like, shape (m,)
        Mass density rho (kg/m^3), > 0: one for all elements, or one per element.
    n_nodes : int
        Number of nodes n.

    Returns
    -------
    nodal_mass : ndarray, shape (n,)
        Mass per metre of thickness (kg/m); ``rho A0 / 4`` from every incident element, summed
        in element order.
    """
    n_nodes = _node_count(n_nodes)
    element_nodes = _element_nodes(element_nodes, n_nodes)
    element_area = _positive_area(element_area, element_nodes.shape[0])
    m = element_nodes.shape[0]
    if np.ndim(density) == 0:
        density = _real_scalar("density", density)
        if density <= 0.0:
            raise ValueError(f"density must be > 0, got {density}")
        density = np.full(m, density)
    else:
        density = _real_array("density", density, (m,))
        if np.any(density <= 0.0):
            bad = int(np.flatnonzero(density <= 0.0)[0])
            raise ValueError(f"density must be > 0, element {bad} has {density[bad]}")
    nodal_mass = np.zeros(n_nodes)
    _lumped_mass(element_nodes, element_area, density, nodal_mass)
    return nodal_mass


def quad_internal_forces(position, velocity, element_nodes, shape_gradient, element_area,
                         hourglass_vector, lame_lambda, shear_modulus,
                         hourglass_coefficient=DEFAULT_HOURGLASS_COEFFICIENT, damping_beta=0.0):
    """Internal forces of all bulk elements (serial; for tests and users).

    The time-step driver calls the per-element kernel directly; this wrapper checks its
    arguments, loops over the elements in order and returns new arrays.

    Parameters
    ----------
    position : array_like, shape (n, 2)
        Current node positions x (m).
    velocity : array_like, shape (n, 2)
        Current node velocities v (m/s).
    element_nodes : array_like of int, shape (m, 4)
        Corner node indices, counter-clockwise.
    shape_gradient : array_like, shape (m, 4, 2)
        Reference shape-function gradients from :func:`bulk_geometry` (1/m).
    element_area : array_like, shape (m,)
        Reference areas from :func:`bulk_geometry` (m^2), > 0.
    hourglass_vector : array_like, shape (m, 4)
        Hourglass vectors from :func:`bulk_geometry` (1).
    lame_lambda : float
        First Lamé constant (Pa); with ``shear_modulus`` it must give a positive-definite
        plane-strain elasticity tensor (``mu > 0``, ``lambda + mu > 0``).
    shear_modulus : float
        Shear modulus mu (Pa), > 0.
    hourglass_coefficient : float, optional
        Dimensionless hourglass coefficient c_hg >= 0 (default 2/3).
    damping_beta : float, optional
        Stiffness-proportional damping time beta (s), >= 0 (default 0).

    Returns
    -------
    element_force : ndarray, shape (m, 4, 2)
        Internal (resisting) force at each corner, elastic plus damping (N/m).
    element_stress : ndarray, shape (m, 3)
        Cauchy stress (xx, yy, xy) at the centroid, elastic part only, tension positive (Pa).
    element_strain_energy : ndarray, shape (m,)
        Elastic strain energy including the hourglass energy (J/m).
    element_damping_power : ndarray, shape (m,)
        Power dissipated by the damping forces, ``sum_a f_damp_a . v_a`` >= 0 (W/m).
    """
    position = _real_array("position", position, (None, 2))
    n_nodes = position.shape[0]
    velocity = _real_array("velocity", velocity, (n_nodes, 2))
    element_nodes = _element_nodes(element_nodes, n_nodes)
    n_elements = element_nodes.shape[0]
    shape_gradient = _real_array("shape_gradient", shape_gradient, (n_elements, 4, 2))
    element_area = _positive_area(element_area, n_elements)
    hourglass_vector = _real_array("hourglass_vector", hourglass_vector, (n_elements, 4))
    lame_lambda = _real_scalar("lame_lambda", lame_lambda)
    shear_modulus = _real_scalar("shear_modulus", shear_modulus)
    if shear_modulus <= 0.0:
        raise ValueError(f"shear_modulus must be > 0, got {shear_modulus}")
    if lame_lambda + shear_modulus <= 0.0:
        raise ValueError(
            f"lame_lambda must exceed -shear_modulus (plane-strain bulk modulus > 0), "
            f"got {lame_lambda}"
        )
    hourglass_coefficient = _real_scalar("hourglass_coefficient", hourglass_coefficient)
    if hourglass_coefficient < 0.0:
        raise ValueError(f"hourglass_coefficient must be >= 0, got {hourglass_coefficient}")
    damping_beta = _real_scalar("damping_beta", damping_beta)
    if damping_beta < 0.0:
        raise ValueError(f"damping_beta must be >= 0, got {damping_beta}")

    element_force = np.empty((n_elements, 4, 2))
    element_stress = np.empty((n_elements, 3))
    element_strain_energy = np.empty(n_elements)
    element_damping_power = np.empty(n_elements)
    _quad_forces_serial(position, velocity, element_nodes, shape_gradient, element_area,
                        hourglass_vector, lame_lambda, shear_modulus, hourglass_coefficient,
                        damping_beta, element_force, element_stress, element_strain_energy,
                        element_damping_power)
    return element_force, element_stress, element_strain_energy, element_damping_power


def assemble_nodal(element_nodes, element_force, n_nodes):
    """Sum element corner forces into nodal forces (serial, in element order).

    Parameters
    ----------
    element_nodes : array_like of int, shape (m, 4)
        Corner node indices.
    element_force : array_like, shape (m, 4, 2)
        Force at each element corner (N/m).
    n_nodes : int
        Number of nodes n.

    Returns
    -------
    nodal_force : ndarray, shape (n, 2)
        Assembled nodal force (N/m).
    """
    n_nodes = _node_count(n_nodes)
    element_nodes = _element_nodes(element_nodes, n_nodes)
    element_force = _real_array("element_force", element_force, (element_nodes.shape[0], 4, 2))
    nodal_force = np.zeros((n_nodes, 2))
    _assemble_nodal(element_nodes, element_force, nodal_force)
    return nodal_force
