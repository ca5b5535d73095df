"""Co-rotated Hexa8 / Hexa20: objectivity, patch tests, independently integrated stiffness and mass, tangents,
energy, Chrono's demo values, batching."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError

import _solid_checks as checks
import corojax as cj
from corojax.elements.hexa import HEXA20_EDGES, Hexa8, Hexa20

ELEMENTS = [Hexa8, Hexa20]
ids = [c.__name__ for c in ELEMENTS]


# ----------------------------------------------------------------------------------------------------------------
# generic checks (tests/_solid_checks.py)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_shape_functions_and_rules(cls):
    checks.check_shape_functions(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_rigid_motion_gives_zero_force_and_energy(cls):
    checks.check_rigid_motion_zero_force(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_rigid_rotation_of_strained_element_rotates_force_and_keeps_energy(cls):
    checks.check_strained_rigid_rotation(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_stiffness_has_exactly_six_rigid_modes(cls):
    checks.check_stiffness_spectrum(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_hand_tangents_equal_autodiff_at_unstrained_states(cls):
    checks.check_tangents_at_rest(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_hand_vs_autodiff_tangent_as_a_function_of_strain(cls):
    checks.check_tangent_differences(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_autodiff_tangent_matches_finite_differences(cls):
    checks.check_autodiff_vs_finite_differences(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_force_vs_energy_gradient(cls):
    checks.check_force_vs_energy_gradient(cls, exact=False)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_gradients_with_respect_to_rest_shape_and_material(cls):
    checks.check_parameter_gradients(cls)


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_mass_and_gravity(cls):
    checks.check_mass(cls)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_jit_vmap_over_1000_elements_keeps_dtype(cls, dtype):
    checks.check_batch(cls, dtype)


# ----------------------------------------------------------------------------------------------------------------
# independent references, written here from the VTK node tables


VTK_HEXAHEDRON = np.array(
    [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float
)
# VTK_QUADRATIC_HEXAHEDRON mid-edge nodes 8-19, natural coordinates as the VTK documentation lists them
VTK_QUADRATIC_HEXAHEDRON_MIDS = np.array(
    [
        [0, -1, -1], [1, 0, -1], [0, 1, -1], [-1, 0, -1],
        [0, -1, 1], [1, 0, 1], [0, 1, 1], [-1, 0, 1],
        [-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0],
    ],
    dtype=float,
)  # fmt: skip


def reference_shapes_hexa8(xi):
    """Tensor product of 1D linear functions ``(1 + s x) / 2``."""
    return jnp.stack([jnp.prod((1.0 + jnp.asarray(c) * xi) / 2.0) for c in VTK_HEXAHEDRON])


def reference_shapes_hexa20(xi):
    """Serendipity functions: corners as the trilinear function times ``(c . xi - 2)``, edges as products."""
    corners = [jnp.prod(1.0 + jnp.asarray(c) * xi) / 8.0 * (jnp.dot(jnp.asarray(c), xi) - 2.0) for c in VTK_HEXAHEDRON]
    mids = []
    for c in VTK_QUADRATIC_HEXAHEDRON_MIDS:
        factors = [(1.0 - xi[k] ** 2) if c[k] == 0 else (1.0 + c[k] * xi[k]) / 2.0 for k in range(3)]
        mids.append(factors[0] * factors[1] * factors[2])
    return jnp.stack(corners + mids)


def reference_stiffness_and_mass(shapes, X, E, nu, rho, n_gauss):
    """``int B^T D B`` and ``int rho N N^T`` with derivatives by ``jax.jacfwd`` of ``shapes`` and a Gauss rule."""
    t, w = np.polynomial.legendre.leggauss(n_gauss)
    dshapes = jax.jit(jax.jacfwd(shapes))
    shapes = jax.jit(shapes)
    n = len(X)
    K, M = np.zeros((3 * n, 3 * n)), np.zeros((n, n))
    D = checks.voigt_D(E, nu)
    for (a, wa), (b, wb), (c, wc) in itertools.product(zip(t, w), repeat=3):
        xi = jnp.asarray([a, b, c])
        dN = np.asarray(dshapes(xi))
        J = X.T @ dN
        grads = dN @ np.linalg.inv(J)
        B = np.hstack([checks.voigt_B(g) for g in grads])
        dV = wa * wb * wc * abs(np.linalg.det(J))
        K += dV * B.T @ D @ B
        N = np.asarray(shapes(xi))
        M += dV * rho * np.outer(N, N)
    return K, M


def box(cls, a, b, c):
    natural = np.asarray(cls.nodes_natural)
    return (natural + 1.0) / 2.0 * np.array([a, b, c])[None, :]


def test_node_order_is_vtk():
    np.testing.assert_array_equal(Hexa8.nodes_natural, VTK_HEXAHEDRON)
    np.testing.assert_array_equal(Hexa20.nodes_natural[8:], VTK_QUADRATIC_HEXAHEDRON_MIDS)
    for m, (i, j) in enumerate(HEXA20_EDGES, start=8):
        np.testing.assert_array_equal(Hexa20.nodes_natural[m], 0.5 * (VTK_HEXAHEDRON[i] + VTK_HEXAHEDRON[j]))


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_stiffness_and_mass_match_independent_integration(cls):
    """A box (exact with either rule) and, for Hexa8, a distorted element with the same 2x2x2 rule."""
    mat = checks.MATERIAL
    E, nu, rho = float(mat.E), float(mat.nu), float(mat.density)
    shapes = reference_shapes_hexa8 if cls is Hexa8 else reference_shapes_hexa20
    geometries = [(box(cls, 0.3, 0.5, 0.7), 4)]  # a different (higher) rule: both exact on a box
    if cls is Hexa8:
        geometries.append((checks.random_element(Hexa8, np.random.default_rng(20)), 2))  # same rule, other code
    for X, n_gauss in geometries:
        K_ref, M_ref = reference_stiffness_and_mass(shapes, X, E, nu, rho, n_gauss)
        r = checks.run_rest(cls, X)
        np.testing.assert_allclose(r["K"], K_ref, atol=1e-12 * np.max(np.abs(K_ref)))
        if n_gauss == 4:
            np.testing.assert_allclose(r["M"], np.kron(M_ref, np.eye(3)), atol=1e-13 * np.max(M_ref))
            np.testing.assert_allclose(r["V"], 0.3 * 0.5 * 0.7, rtol=1e-14)


def test_box_mass_closed_forms():
    rng = np.random.default_rng(21)
    rho = float(checks.MATERIAL.density)
    dims = rng.uniform(0.5, 2.0, size=3)
    V = float(np.prod(dims))
    r8 = checks.run_rest(Hexa8, box(Hexa8, *dims))
    # 1D linear mass h/6 [2 1; 1 2] in each direction: rho V / 216 * prod(2 if same coordinate else 1)
    same = (VTK_HEXAHEDRON[:, None, :] == VTK_HEXAHEDRON[None, :, :]).astype(float)
    M_ref = rho * V / 216.0 * np.prod(1.0 + same, axis=2)
    np.testing.assert_allclose(r8["M"], np.kron(M_ref, np.eye(3)), rtol=1e-13)
    np.testing.assert_allclose(r8["m"], rho * V / 8.0, rtol=1e-13)
    r20 = checks.run_rest(Hexa20, box(Hexa20, *dims))
    M20 = r20["M"][0::3, 0::3]
    rows = M20.sum(axis=1)
    print(f"\nHexa20 box: row sums / (rho V) corner {rows[0] / (rho * V):.6f}, edge {rows[8] / (rho * V):.6f};"
          f" HRZ corner {r20['m'][0] / (rho * V):.6f}, edge {r20['m'][24] / (rho * V):.6f}")
    np.testing.assert_allclose(rows[:8], -rho * V / 8.0, rtol=1e-12)  # why Hexa20 is not row-sum lumped
    np.testing.assert_allclose(rows[8:], rho * V / 6.0, rtol=1e-12)
    np.testing.assert_allclose(r20["m"][:24], 7.0 * rho * V / 248.0, rtol=1e-12)  # HRZ
    np.testing.assert_allclose(r20["m"][24:], 2.0 * rho * V / 31.0, rtol=1e-12)


# ----------------------------------------------------------------------------------------------------------------
# patch test: a distorted 2 x 2 x 2 block


def hexa_patch(quadratic):
    h = 0.5
    index = {}
    X = []
    for ijk in itertools.product(range(3), repeat=3):
        index[ijk] = len(X)
        X.append(h * np.array(ijk, dtype=float))
    X = np.array(X)
    X[index[(1, 1, 1)]] += [0.11, -0.08, 0.09]  # the interior node: 8 distorted (non-parallelepiped) hexahedra
    L = np.array([[1.0, 0.25, -0.1], [0.1, 0.9, 0.2], [-0.15, 0.1, 1.1]])
    X = X @ L.T  # boundary faces stay parallelograms
    offsets = ((VTK_HEXAHEDRON + 1) / 2).astype(int)
    conn = np.array([[index[tuple(np.array(o) + d)] for d in offsets] for o in itertools.product(range(2), repeat=3)])
    faces = [(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    weights = [0.25] * 4
    if quadratic:
        edge_node, mids, new_conn = {}, [], []
        for e in conn:
            row = list(e)
            for i, j in HEXA20_EDGES:
                key = tuple(sorted((e[i], e[j])))
                if key not in edge_node:
                    edge_node[key] = len(X) + len(mids)
                    mids.append(0.5 * (X[key[0]] + X[key[1]]))
                row.append(edge_node[key])
            new_conn.append(row)
        X = np.concatenate([X, np.array(mids)])
        conn = np.array(new_conn)
        local_edge = {frozenset(ed): 8 + m for m, ed in enumerate(HEXA20_EDGES)}
        faces = [f + tuple(local_edge[frozenset((f[k], f[(k + 1) % 4]))] for k in range(4)) for f in faces]
        weights = [-1.0 / 12.0] * 4 + [1.0 / 3.0] * 4  # 8-node parallelogram face
    T, interior = checks.boundary_tractions(X, conn, faces, 4, weights)
    return X, conn, interior, T


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_patch_of_distorted_hexahedra(cls):
    X, conn, interior, T = hexa_patch(quadratic=cls is Hexa20)
    np.testing.assert_array_equal(interior[:1], [13])
    assert len(interior) == (1 if cls is Hexa8 else 1 + 6)  # the centre (+ mid-nodes of its 6 edges)
    checks.check_patch(cls, X, conn, interior, T)


# ----------------------------------------------------------------------------------------------------------------
# Chrono's demo_FEA_basic (linear statics), brief section 4.4


def test_chrono_demo_hexa8():
    sx, sy, sz = 0.01, 0.10, 0.01
    X = np.array(
        [[0, 0, 0], [0, 0, sz], [sx, 0, sz], [sx, 0, 0], [0, sy, 0], [0, sy, sz], [sx, sy, sz], [sx, sy, 0]], dtype=float
    )  # the demo's order: right-handed in (z, x, y)
    mat = cj.SolidMaterial(E=207e6, nu=0.3)
    K = checks.run_rest(Hexa8, X, mat)["K"]
    u = checks.solve_linear(K, [0, 1, 2, 3], {k: [0.0, -1000.0, 0.0] for k in range(4, 8)})
    print(f"\nChrono demo Hexa8: top u_y = {u[4:, 1]}, lateral u_x = {u[4:, 0]}, u_z = {u[4:, 2]}"
          " (brief: u_y = -1.778249e-2, lateral +-3.9991e-4)")
    np.testing.assert_allclose(u[4:, 1], -1.778249e-2, rtol=1e-6)
    np.testing.assert_allclose(np.abs(u[4:, [0, 2]]), 3.9991e-4, rtol=1e-4)
    # Poisson expansion: top nodes move away from the block's axis
    centre = X[4:, [0, 2]] - np.array([sx, sz]) / 2
    assert np.all(np.sign(u[4:, [0, 2]]) == np.sign(centre))


def test_wrong_shapes_are_rejected():
    mat = cj.SolidMaterial(E=1.0, nu=0.3)
    with pytest.raises((TypeCheckError, ValueError)):
        Hexa20().stiffness(jnp.zeros((8, 3)), mat)
    with pytest.raises(TypeCheckError):
        Hexa8().internal_force(jnp.zeros((8, 3)), jnp.zeros((8, 2)), mat)
