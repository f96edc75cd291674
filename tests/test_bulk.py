"""Tests of the 4-node quad bulk element (fdem_core.bulk).

The reference implementation below is deliberately slow and written from the formulas, with the
geometry taken from the isoparametric map (not the uniform-gradient formula of the module).
"""

import numpy as np
import pytest
from numba import njit, prange

from fdem_core.bulk import (
    _hourglass_stiffness,
    _quad_forces,
    assemble_nodal,
    bulk_geometry,
    lame_parameters,
    lumped_mass,
    quad_internal_forces,
)

YOUNGS_MODULUS = 1.0e10  # Pa
POISSON_RATIO = 0.2
DENSITY = 2650.0  # kg/m^3
LAME_LAMBDA, SHEAR_MODULUS = lame_parameters(YOUNGS_MODULUS, POISSON_RATIO)
HOURGLASS_BASE = np.array([1.0, -1.0, 1.0, -1.0])


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def structured_mesh(n_cells, size, origin=(0.0, 0.0), jitter=0.0, rng=None):
    """Square mesh of n_cells x n_cells quads; interior nodes moved by up to jitter * h."""
    h = size / n_cells
    grid = np.linspace(0.0, size, n_cells + 1)
    gx, gy = np.meshgrid(grid, grid, indexing="xy")
    position = np.column_stack([gx.ravel(), gy.ravel()]) + np.asarray(origin)
    if jitter:
        i, j = np.meshgrid(np.arange(n_cells + 1), np.arange(n_cells + 1), indexing="xy")
        interior = ((i > 0) & (i < n_cells) & (j > 0) & (j < n_cells)).ravel()
        position[interior] += rng.uniform(-jitter * h, jitter * h, (interior.sum(), 2))
    elements = []
    for row in range(n_cells):
        for col in range(n_cells):
            n0 = row * (n_cells + 1) + col
            elements.append([n0, n0 + 1, n0 + n_cells + 2, n0 + n_cells + 1])
    return position, np.array(elements, dtype=np.int64), h


def rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def reference_geometry(X):
    """B, A0, gamma of one element from the isoparametric map at its centre."""
    dn_dxi = 0.25 * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # (a, k)
    jacobian = X.T @ dn_dxi  # dX_I / dxi_k
    B = dn_dxi @ np.linalg.inv(jacobian)  # dN_a/dX_I
    area = 4.0 * np.linalg.det(jacobian)  # exact for a bilinear map
    gamma = HOURGLASS_BASE - B @ (X.T @ HOURGLASS_BASE)
    return B, area, gamma


def svk_pk2(F, lam, mu):
    E = 0.5 * (F.T @ F - np.eye(2))
    return lam * np.trace(E) * np.eye(2) + 2.0 * mu * E, E


def reference_element(X, x, v, lam, mu, c_hg, beta):
    """Slow NumPy force, Cauchy stress, energy and damping power of one element."""
    B, area, gamma = reference_geometry(X)
    F = x.T @ B  # F_iJ = sum_a x_ai B_aJ
    F_dot = v.T @ B
    S, E = svk_pk2(F, lam, mu)
    E_dot = 0.5 * (F_dot.T @ F + F.T @ F_dot)
    S_damp = beta * (lam * np.trace(E_dot) * np.eye(2) + 2.0 * mu * E_dot)
    k_hg = c_hg * (lam + 3.0 * mu) / 24.0 * area * np.sum(B**2)
    q = gamma @ x
    q_dot = gamma @ v
    f_elastic = area * B @ (F @ S).T + k_hg * np.outer(gamma, q)
    f_damp = area * B @ (F @ S_damp).T + k_hg * beta * np.outer(gamma, q_dot)
    cauchy = F @ S @ F.T / np.linalg.det(F)
    energy = 0.5 * area * np.sum(S * E) + 0.5 * k_hg * q @ q
    power = np.sum(f_damp * v)
    return f_elastic + f_damp, np.array([cauchy[0, 0], cauchy[1, 1], cauchy[0, 1]]), energy, power


def forces(position, velocity, elements, geometry, c_hg=2.0 / 3.0, beta=0.0):
    return quad_internal_forces(position, velocity, elements, *geometry, LAME_LAMBDA,
                                SHEAR_MODULUS, hourglass_coefficient=c_hg, damping_beta=beta)


# --------------------------------------------------------------------------------------------
# Geometry, material constants, mass
# --------------------------------------------------------------------------------------------


def test_geometry_matches_isoparametric_map_and_is_orthogonal():
    rng = np.random.default_rng(1)
    X, elements, h = structured_mesh(5, 1.0e-2, origin=(0.3, -0.2), jitter=0.25, rng=rng)
    B, area, gamma = bulk_geometry(X, elements)
    for e, conn in enumerate(elements):
        B_ref, area_ref, gamma_ref = reference_geometry(X[conn])
        np.testing.assert_allclose(B[e], B_ref, rtol=0, atol=1e-9 / h)
        np.testing.assert_allclose(area[e], area_ref, rtol=1e-11)
        np.testing.assert_allclose(gamma[e], gamma_ref, rtol=0, atol=1e-9)
        # Consistency: sum_a B_a = 0, sum_a X_aI B_aJ = delta_IJ; gamma kills affine fields.
        np.testing.assert_allclose(B[e].sum(axis=0), 0.0, atol=1e-10 / h)
        np.testing.assert_allclose(X[conn].T @ B[e], np.eye(2), atol=1e-10)
        assert abs(gamma[e].sum()) < 1e-12
        np.testing.assert_allclose(gamma[e] @ X[conn], 0.0, atol=1e-14)
    np.testing.assert_allclose(area.sum(), 1.0e-4, rtol=1e-12)


def test_lame_parameters():
    lam, mu = lame_parameters(1.0e10, 0.2)
    assert lam == pytest.approx(1.0e10 * 0.2 / (1.2 * 0.6), rel=1e-15)
    assert mu == pytest.approx(1.0e10 / 2.4, rel=1e-15)
    # Plane-strain P-wave modulus.
    assert lam + 2 * mu == pytest.approx(1.0e10 * 0.8 / (1.2 * 0.6), rel=1e-14)
    for e_mod, nu in [(0.0, 0.2), (-1.0, 0.2), (1e10, 0.5), (1e10, -1.0), (1e10, 0.7)]:
        with pytest.raises(ValueError, match=r"youngs_modulus|poisson_ratio"):
            lame_parameters(e_mod, nu)


def test_lumped_mass():
    rng = np.random.default_rng(2)
    X, elements, _ = structured_mesh(4, 8.0e-3, jitter=0.2, rng=rng)
    _, area, _ = bulk_geometry(X, elements)
    mass = lumped_mass(elements, area, DENSITY, len(X))
    assert mass.sum() == pytest.approx(DENSITY * 8.0e-3**2, rel=1e-12)
    expected = np.zeros(len(X))
    for conn, a in zip(elements, area, strict=True):
        expected[conn] += DENSITY * a / 4
    np.testing.assert_allclose(mass, expected, rtol=1e-14)
    assert mass[0] == pytest.approx(DENSITY * area[0] / 4, rel=1e-14)  # a corner of the box
    with pytest.raises(ValueError, match="density"):
        lumped_mass(elements, area, -1.0, len(X))


def test_assemble_nodal_matches_add_at():
    rng = np.random.default_rng(3)
    X, elements, _ = structured_mesh(3, 1.0, jitter=0.1, rng=rng)
    element_force = rng.normal(size=(len(elements), 4, 2))
    expected = np.zeros((len(X), 2))
    np.add.at(expected, elements, element_force)
    np.testing.assert_allclose(assemble_nodal(elements, element_force, len(X)), expected,
                               rtol=1e-14, atol=1e-14)


# --------------------------------------------------------------------------------------------
# 1. Reference equality
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [10, 11, 12])
def test_kernel_equals_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    X, elements, h = structured_mesh(4, 6.0e-3, origin=rng.uniform(-0.05, 0.05, 2),
                                     jitter=0.2, rng=rng)
    geometry = bulk_geometry(X, elements)
    # Large rotation, finite strain and per-node noise (which excites the hourglass modes).
    A = rotation(rng.uniform(-np.pi, np.pi)) @ (np.eye(2) + rng.uniform(-0.1, 0.1, (2, 2)))
    x = X @ A.T + rng.uniform(-0.05, 0.05, 2) + rng.uniform(-0.05 * h, 0.05 * h, X.shape)
    v = rng.normal(0.0, 1.0, X.shape)
    c_hg, beta = rng.uniform(0.3, 1.5), 1.0e-6
    force, stress, energy, power = forces(x, v, elements, geometry, c_hg, beta)
    ref = [reference_element(X[c], x[c], v[c], LAME_LAMBDA, SHEAR_MODULUS, c_hg, beta)
           for c in elements]
    ref_force = np.array([r[0] for r in ref])
    ref_stress = np.array([r[1] for r in ref])
    ref_energy = np.array([r[2] for r in ref])
    ref_power = np.array([r[3] for r in ref])
    scale = np.abs(ref_force).max()
    assert scale > 1e3  # the case is not trivial
    np.testing.assert_allclose(force, ref_force, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(stress, ref_stress, rtol=0, atol=1e-10 * np.abs(ref_stress).max())
    np.testing.assert_allclose(energy, ref_energy, rtol=1e-9)
    np.testing.assert_allclose(power, ref_power, rtol=1e-9)
    assert np.all(power > 0.0)


def test_kernel_in_prange_driver_is_bit_identical_to_serial():
    """The per-element kernel runs inside a parallel loop and gives the same bits."""

    @njit(parallel=True)
    def parallel_driver(position, velocity, elements, B, area, gamma, lam, mu, k_hg, beta,
                        force, stress, energy, power, damping_energy, dt):
        # blocks of 5 elements (not a divisor of the element count: a short last block)
        n_blocks = (elements.shape[0] + 4) // 5
        for b in prange(n_blocks):
            _quad_forces(5 * b, min(5 * b + 5, elements.shape[0]), position, velocity, elements,
                         B, area, gamma, lam, mu, k_hg, beta, force, stress, energy, power,
                         damping_energy, dt, True)

    rng = np.random.default_rng(20)
    X, elements, h = structured_mesh(6, 1.0e-2, jitter=0.2, rng=rng)
    geometry = bulk_geometry(X, elements)
    x = X + rng.uniform(-0.05 * h, 0.05 * h, X.shape)
    v = rng.normal(size=X.shape)
    serial = forces(x, v, elements, geometry, 0.7, 1e-6)
    m = len(elements)
    parallel = (np.empty((m, 4, 2)), np.empty((m, 3)), np.empty(m), np.empty(m))
    assert m % 5 != 0
    damping_energy = np.full(m, 0.5)
    dt = 1e-7
    lam = np.full(m, LAME_LAMBDA)
    mu = np.full(m, SHEAR_MODULUS)
    k_hg = np.empty(m)
    _hourglass_stiffness(geometry[0], geometry[1], lam, mu, 0.7, k_hg)
    parallel_driver(x, v, elements, *geometry, lam, mu, k_hg, 1e-6, *parallel, damping_energy, dt)
    for a, b in zip(serial, parallel, strict=True):
        assert np.array_equal(a, b)
    # the damping power times the step, added to the driver's damping energy in the kernel
    assert np.array_equal(damping_energy, 0.5 + serial[3] * dt)


def test_undamped_kernel_ignores_velocity_and_books_no_damping():
    """Without damping the kernel does not read the velocities (NaN velocities give finite
    results): the same forces, stresses and energies as the damped kernel at rest, bit for bit,
    no damping power, and the damping energy left as it was (and, with damping, the velocities
    do change the forces)."""
    rng = np.random.default_rng(21)
    X, elements, h = structured_mesh(5, 1.0e-2, jitter=0.2, rng=rng)
    geometry = bulk_geometry(X, elements)
    A = rotation(0.7) @ (np.eye(2) + rng.uniform(-0.05, 0.05, (2, 2)))
    x = X @ A.T + rng.uniform(-0.05 * h, 0.05 * h, X.shape)
    v = rng.normal(size=X.shape)
    m = len(elements)
    lam = np.full(m, LAME_LAMBDA)
    mu = np.full(m, SHEAR_MODULUS)
    k_hg = np.empty(m)
    _hourglass_stiffness(geometry[0], geometry[1], lam, mu, 0.7, k_hg)

    def kernel(velocity, beta):
        out = (np.empty((m, 4, 2)), np.empty((m, 3)), np.empty(m), np.full(m, np.nan))
        damping_energy = np.full(m, 0.5)
        _quad_forces(0, m, x, velocity, elements, *geometry, lam, mu, k_hg, beta, *out,
                     damping_energy, 1e-7, True)
        return out, damping_energy

    (force, stress, energy, power), damping_energy = kernel(np.full_like(v, np.nan), 0.0)
    (force_rest, stress_rest, energy_rest, _), _ = kernel(np.zeros_like(v), 1e-6)
    (force_damped, _, _, power_damped), _ = kernel(v, 1e-6)
    assert np.abs(force).max() > 1e3  # deformed: not a trivial case
    np.testing.assert_array_equal(force, force_rest)
    np.testing.assert_array_equal(stress, stress_rest)
    np.testing.assert_array_equal(energy, energy_rest)
    np.testing.assert_array_equal(power, 0.0)
    np.testing.assert_array_equal(damping_energy, 0.5)
    assert np.all(power_damped > 0.0) and not np.array_equal(force_damped, force)
    # and the undamped elements equal the reference of the formulas with beta = 0
    ref = np.array([reference_element(X[c], x[c], v[c], LAME_LAMBDA, SHEAR_MODULUS, 0.7, 0.0)[0]
                    for c in elements])
    np.testing.assert_allclose(force, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


# --------------------------------------------------------------------------------------------
# 2. Patch test
# --------------------------------------------------------------------------------------------


def test_patch_test_affine_deformation():
    rng = np.random.default_rng(30)
    X, elements, h = structured_mesh(4, 1.0e-2, origin=(0.02, 0.01), jitter=0.2, rng=rng)
    geometry = bulk_geometry(X, elements)
    A = np.eye(2) + np.array([[0.012, -0.007], [0.004, -0.009]])  # non-symmetric
    x = X @ A.T + np.array([1.0e-3, -2.0e-3])
    v = X @ np.array([[0.3, -0.1], [0.2, 0.5]]).T  # affine velocity: damping is patch-exact too
    force, stress, energy, _ = forces(x, v, elements, geometry, c_hg=1.0, beta=1e-6)
    nodal = assemble_nodal(elements, force, len(X))
    interior = np.all((X > X.min(axis=0) + 0.5 * h) & (X < X.max(axis=0) - 0.5 * h), axis=1)
    assert interior.sum() == 9
    typical = np.abs(force).max()
    assert np.abs(nodal[interior]).max() < 1e-10 * typical

    S, E = svk_pk2(A, LAME_LAMBDA, SHEAR_MODULUS)
    cauchy = A @ S @ A.T / np.linalg.det(A)
    exact = np.array([cauchy[0, 0], cauchy[1, 1], cauchy[0, 1]])
    assert np.abs(stress - exact).max() < 1e-10 * np.abs(exact).max()
    # No hourglass energy: the energy is exactly that of the homogeneous strain.
    np.testing.assert_allclose(energy, 0.5 * np.sum(S * E) * geometry[1], rtol=1e-10)


# --------------------------------------------------------------------------------------------
# 3. Rigid rotation
# --------------------------------------------------------------------------------------------


def test_rigid_rotation_gives_no_stress_force_or_energy():
    rng = np.random.default_rng(40)
    X, elements, h = structured_mesh(4, 1.0e-2, origin=(0.05, 0.03), jitter=0.2, rng=rng)
    geometry = bulk_geometry(X, elements)
    zero_velocity = np.zeros_like(X)
    centre = X.mean(axis=0)

    def check(x):
        force, stress, energy, _ = forces(x, zero_velocity, elements, geometry, c_hg=1.0)
        assert np.abs(stress).max() < 1e-10 * YOUNGS_MODULUS
        assert np.abs(force).max() < 1e-10 * YOUNGS_MODULUS * h
        # Elastic energy of a 1e-10 strain would be ~ E * h^2 * 1e-20.
        assert np.abs(energy).max() < 1e-20 * YOUNGS_MODULUS * h**2

    quarter_turn = rotation(np.pi / 2)
    check((X - centre) @ quarter_turn.T + centre)

    step = rotation(np.pi / 2 / 1000)
    x = X.copy()
    for _ in range(1000):
        x = (x - centre) @ step.T + centre
        check(x)
    np.testing.assert_allclose(x, (X - centre) @ quarter_turn.T + centre, rtol=0, atol=1e-13)


def test_rigid_motion_velocity_dissipates_nothing():
    rng = np.random.default_rng(41)
    X, elements, _ = structured_mesh(4, 1.0e-2, jitter=0.2, rng=rng)
    geometry = bulk_geometry(X, elements)
    x = (X - X.mean(axis=0)) @ rotation(0.8).T + np.array([0.1, 0.2])
    omega, beta = 10.0, 1.0e-6  # rad/s, s
    spin = np.array([[0.0, -omega], [omega, 0.0]])
    v = (x - x.mean(axis=0)) @ spin.T + np.array([0.5, -0.3])
    _, _, _, power = forces(x, v, elements, geometry, c_hg=1.0, beta=beta)
    # The same velocity magnitude as a pure shear rate would dissipate about this much:
    shear_rate = np.array([[0.0, omega], [omega, 0.0]])
    v_shear = (x - x.mean(axis=0)) @ shear_rate.T
    _, _, _, power_shear = forces(x, v_shear, elements, geometry, c_hg=1.0, beta=beta)
    assert power_shear.min() > 0.0
    assert np.abs(power).max() < 1e-20 * power_shear.min()


# --------------------------------------------------------------------------------------------
# 4. Energy consistency
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [50, 51])
def test_internal_force_is_energy_gradient(seed):
    rng = np.random.default_rng(seed)
    h = 4.0e-3
    X = np.array([[0.0, 0.0], [h, 0.0], [h, h], [0.0, h]]) + rng.uniform(-0.15 * h, 0.15 * h,
                                                                         (4, 2))
    X += np.array([0.12, 0.07])
    elements = np.array([[0, 1, 2, 3]], dtype=np.int64)
    geometry = bulk_geometry(X, elements)
    # 30 degree rotation of a finitely strained element with an hourglass component.
    x = (X @ (np.eye(2) + rng.uniform(-0.08, 0.08, (2, 2))).T
         + 0.05 * h * np.outer(HOURGLASS_BASE, rng.normal(size=2))) @ rotation(np.pi / 6).T
    zero_velocity = np.zeros_like(X)

    def energy(pos):
        return forces(pos, zero_velocity, elements, geometry, c_hg=1.0)[2][0]

    force = forces(x, zero_velocity, elements, geometry, c_hg=1.0)[0][0]
    step = 1.0e-6 * h
    gradient = np.zeros((4, 2))
    for a in range(4):
        for i in range(2):
            plus, minus = x.copy(), x.copy()
            plus[a, i] += step
            minus[a, i] -= step
            gradient[a, i] = (energy(plus) - energy(minus)) / (2 * step)
    assert np.abs(gradient - force).max() < 1e-6 * np.abs(force).max()


# --------------------------------------------------------------------------------------------
# 5. Hourglass mode
# --------------------------------------------------------------------------------------------


def bilinear_hourglass_energy(side, delta, lam, mu):
    """Small-strain energy of u_x = delta xi eta on a square, 2x2 Gauss (exact here)."""
    elasticity = np.array([[lam + 2 * mu, lam, 0.0], [lam, lam + 2 * mu, 0.0], [0.0, 0.0, mu]])
    gauss = np.array([-1.0, 1.0]) / np.sqrt(3.0)
    energy = 0.0
    for xi in gauss:
        for eta in gauss:
            # u_x = delta xi eta with X = side/2 xi: du_x/dX = 2 delta eta / side, etc.
            strain = np.array([2 * delta * eta / side, 0.0, 2 * delta * xi / side])
            energy += 0.5 * strain @ elasticity @ strain * (side / 2) ** 2
    return energy


@pytest.mark.parametrize("c_hg", [1.0, 2.0 / 3.0])
def test_hourglass_mode_energy(c_hg):
    side, delta = 5.0e-3, 1.0e-5
    square = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]]) + 0.2
    expected = c_hg * (2.0 / 3.0) * delta**2 * (LAME_LAMBDA + 3 * SHEAR_MODULUS)
    if c_hg == 1.0:
        assert bilinear_hourglass_energy(side, delta, LAME_LAMBDA, SHEAR_MODULUS) == \
            pytest.approx(expected, rel=1e-12)
    zero_velocity = np.zeros((4, 2))
    for start in range(4):  # the element may start at any corner
        conn = np.roll(np.arange(4), -start)[None, :]
        geometry = bulk_geometry(square, conn)
        for direction in ([1.0, 0.0], [0.0, 1.0]):
            displacement = delta * np.outer(HOURGLASS_BASE, direction)
            x = square + displacement
            force, stress, energy, _ = forces(x, zero_velocity, conn, geometry, c_hg)
            assert energy[0] == pytest.approx(expected, rel=1e-9)
            # The energy is quadratic in the mode amplitude, so f . u = 2 U.
            assert np.sum(force[0] * displacement[conn[0]]) == pytest.approx(2 * expected,
                                                                             rel=1e-9)
            assert np.abs(stress).max() < 1e-6  # Pa: the centroid does not see the mode
            # ... and it is the same after a rigid rotation of the deformed square.
            x_rot = (x - 0.2) @ rotation(0.7).T + 0.2
            energy_rot = forces(x_rot, zero_velocity, conn, geometry, c_hg)[2][0]
            assert energy_rot == pytest.approx(expected, rel=1e-9)


# --------------------------------------------------------------------------------------------
# 6. Argument and mesh checks
# --------------------------------------------------------------------------------------------


def test_geometry_rejects_clockwise_and_nonconvex_elements():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, 1.0],
                  [0.3, 0.3]]) * 1e-3
    good = [0, 1, 4, 3]
    clockwise = [1, 2, 5, 4][::-1]
    with pytest.raises(ValueError, match=r"element 1 .*corner Jacobians"):
        bulk_geometry(X, np.array([good, clockwise]))
    arrowhead = [0, 1, 6, 3]  # re-entrant corner at node 6
    with pytest.raises(ValueError, match=r"element 2 "):
        bulk_geometry(X, np.array([good, [1, 2, 5, 4], arrowhead]))
    # A valid mesh passes.
    bulk_geometry(X, np.array([good, [1, 2, 5, 4]]))


def test_argument_checks_name_the_argument():
    X, elements, _ = structured_mesh(2, 1.0e-2)
    geometry = bulk_geometry(X, elements)
    with pytest.raises(ValueError, match="element_nodes"):
        bulk_geometry(X, elements + 5)
    with pytest.raises(TypeError, match="element_nodes"):
        bulk_geometry(X, elements.astype(float))
    with pytest.raises(ValueError, match="reference_position"):
        bulk_geometry(X[:, :1], elements)
    with pytest.raises(ValueError, match="velocity"):
        forces(X, np.zeros((3, 2)), elements, geometry)
    with pytest.raises(ValueError, match="shape_gradient"):
        forces(X, np.zeros_like(X), elements, (geometry[0][:1], *geometry[1:]))
    with pytest.raises(ValueError, match="damping_beta"):
        forces(X, np.zeros_like(X), elements, geometry, beta=-1.0)
    with pytest.raises(ValueError, match="position"):
        forces(np.full_like(X, np.nan), np.zeros_like(X), elements, geometry)
