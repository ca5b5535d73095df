"""Co-rotated Tetra4 / Tetra10: objectivity, patch tests, closed-form stiffness and mass, tangents, energy,
polar decomposition, Chrono's demo values, batching."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from jaxtyping import TypeCheckError

import _solid_checks as checks
import corojax as cj
from corojax.elements import solid
from corojax.elements.tetra import TETRA10_EDGES, Tetra4, Tetra10

ELEMENTS = [Tetra4, Tetra10]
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
    checks.check_force_vs_energy_gradient(cls, exact=cls is Tetra4)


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
# independent references: barycentric calculus on straight-edged tetrahedra


def barycentric_gradients(X):
    """``grad L_i`` (4, 3) and volume of the tetrahedron with corners ``X`` (4, 3) (Chrono's ``mM`` matrix)."""
    P = np.hstack([np.ones((4, 1)), X[:4]])
    inv = np.linalg.inv(P)  # L_i(x) = [1, x] . inv[:, i]
    return inv[1:, :].T, abs(np.linalg.det(P)) / 6.0


def tetra4_reference_stiffness(X, E, nu):
    grads, V = barycentric_gradients(X)
    B = np.hstack([checks.voigt_B(g) for g in grads])
    return V * B.T @ checks.voigt_D(E, nu) @ B


def tetra10_gradient_coefficients(X):
    """``grad N_a = sum_k L_k v[a, k]`` (10, 4, 3) on a straight-edged Tetra10 with corners ``X[:4]``."""
    dL, V = barycentric_gradients(X)
    v = np.zeros((10, 4, 3))
    for i in range(4):
        for k in range(4):
            v[i, k] = (4.0 * (i == k) - 1.0) * dL[i]
    for m, (i, j) in enumerate(TETRA10_EDGES, start=4):
        v[m, j] += 4.0 * dL[i]
        v[m, i] += 4.0 * dL[j]
    return v, V


def tetra10_reference_stiffness(X, E, nu):
    """Exact ``int B^T D B``: ``int L_k L_l dV = V (1 + delta_kl) / 20``."""
    v, V = tetra10_gradient_coefficients(X)
    D = checks.voigt_D(E, nu)
    LL = V * (np.ones((4, 4)) + np.eye(4)) / 20.0
    K = np.zeros((30, 30))
    for a, b in itertools.product(range(10), range(10)):
        blk = np.zeros((3, 3))
        for k, l in itertools.product(range(4), range(4)):
            blk += LL[k, l] * checks.voigt_B(v[a, k]).T @ D @ checks.voigt_B(v[b, l])
        K[3 * a : 3 * a + 3, 3 * b : 3 * b + 3] = blk
    return K


def barycentric_integral(alpha, V):
    """``int L_0^a0 L_1^a1 L_2^a2 L_3^a3 dV = 6 V prod(a_i!) / (sum a + 3)!``."""
    return 6.0 * V * math.prod(math.factorial(a) for a in alpha) / math.factorial(sum(alpha) + 3)


def tetra10_shape_polynomials():
    """Shape functions as {exponents of (L0..L3): coefficient}."""
    polys = []
    for i in range(4):
        e2, e1 = [0] * 4, [0] * 4
        e2[i], e1[i] = 2, 1
        polys.append({tuple(e2): 2.0, tuple(e1): -1.0})
    for i, j in TETRA10_EDGES:
        e = [0] * 4
        e[i] = e[j] = 1
        polys.append({tuple(e): 4.0})
    return polys


def tetra10_reference_mass(V, rho):
    polys = tetra10_shape_polynomials()
    M = np.zeros((10, 10))
    for a, b in itertools.product(range(10), range(10)):
        for (ea, ca), (eb, cb) in itertools.product(polys[a].items(), polys[b].items()):
            M[a, b] += ca * cb * barycentric_integral(tuple(p + q for p, q in zip(ea, eb)), V)
    return rho * M


def straight_tetra10(corners):
    return np.concatenate([corners, [0.5 * (corners[i] + corners[j]) for i, j in TETRA10_EDGES]])


def test_tetra4_stiffness_matches_closed_form():
    rng = np.random.default_rng(10)
    mat = checks.MATERIAL
    elements = [checks.random_element(Tetra4, rng) for _ in range(3)]
    elements.append(np.array([[0.0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0]]))  # Chrono's demo: left-handed
    for X in elements:
        K = checks.run_rest(Tetra4, X)["K"]
        K_ref = tetra4_reference_stiffness(X, float(mat.E), float(mat.nu))
        np.testing.assert_allclose(K, K_ref, atol=1e-12 * np.max(np.abs(K_ref)))
    np.testing.assert_allclose(mat.voigt_stiffness(), checks.voigt_D(float(mat.E), float(mat.nu)), rtol=1e-15)


def test_tetra10_stiffness_matches_exact_integration():
    """Straight edges: the 4-point rule is exact; K is the textbook one (not Chrono's quarter of it)."""
    rng = np.random.default_rng(11)
    mat = checks.MATERIAL
    for _ in range(3):
        X = checks.random_element(Tetra10, rng, curved=False)
        K = checks.run_rest(Tetra10, X)["K"]
        K_ref = tetra10_reference_stiffness(X, float(mat.E), float(mat.nu))
        np.testing.assert_allclose(K, K_ref, atol=1e-12 * np.max(np.abs(K_ref)))


def test_tetra_consistent_and_lumped_mass_closed_forms():
    rng = np.random.default_rng(12)
    rho = float(checks.MATERIAL.density)
    X4 = checks.random_element(Tetra4, rng)
    r4 = checks.run_rest(Tetra4, X4)
    V = barycentric_gradients(X4)[1]
    np.testing.assert_allclose(r4["V"], V, rtol=1e-14)
    np.testing.assert_allclose(r4["M"], np.kron(rho * V / 20.0 * (np.ones((4, 4)) + np.eye(4)), np.eye(3)), rtol=1e-13)
    np.testing.assert_allclose(r4["m"], rho * V / 4.0, rtol=1e-13)
    X10 = checks.random_element(Tetra10, rng, curved=False)
    r10 = checks.run_rest(Tetra10, X10)
    V = barycentric_gradients(X10)[1]
    M_ref = tetra10_reference_mass(V, rho)
    np.testing.assert_allclose(r10["M"], np.kron(M_ref, np.eye(3)), atol=1e-13 * np.max(M_ref))
    # textbook pattern rho V / 420 * [6 corner diag, 1 corner-corner, 32 mid diag, ...]
    np.testing.assert_allclose(M_ref[0, 0] * 420 / (rho * V), 6.0)
    np.testing.assert_allclose(M_ref[4, 4] * 420 / (rho * V), 32.0)
    # row sums are negative at the corners (-rho V / 20): HRZ gives rho V / 36 and 4 rho V / 27
    np.testing.assert_allclose(M_ref.sum(axis=1)[:4], -rho * V / 20.0)
    np.testing.assert_allclose(r10["m"][0:12:3], rho * V / 36.0, rtol=1e-13)
    np.testing.assert_allclose(r10["m"][12::3], 4.0 * rho * V / 27.0, rtol=1e-13)
    # consistent gravity: corners -rho V g / 20, mid-edge nodes rho V g / 5
    g = r10["g"].reshape(10, 3)
    np.testing.assert_allclose(g[:4], np.broadcast_to(-rho * V / 20.0 * checks.GRAVITY, (4, 3)), rtol=1e-12)
    np.testing.assert_allclose(g[4:], np.broadcast_to(rho * V / 5.0 * checks.GRAVITY, (6, 3)), rtol=1e-12)
    # curved Tetra10: the mass rule is exact only for straight edges, yet total mass and positivity hold
    checks.check_mass(Tetra10, X0=checks.random_element(Tetra10, rng, curved=True))


# ----------------------------------------------------------------------------------------------------------------
# patch test: a distorted cube of 48 tetrahedra (2 x 2 x 2 sub-cubes, 6 each)


def tetra_patch(quadratic):
    h = 0.5
    index = {}
    X = []
    for ijk in itertools.product(range(3), repeat=3):
        index[ijk] = len(X)
        X.append(h * np.array(ijk, dtype=float))
    X = np.array(X)
    rng = np.random.default_rng(13)
    for ijk, a in index.items():
        on_face = [d for d in range(3) if ijk[d] in (0, 2)]
        move = 0.06 * rng.uniform(-1, 1, size=3)
        move[on_face] = 0.0  # boundary nodes move within their faces (and edge nodes along their edges)
        X[a] += move
    L = np.array([[1.0, 0.2, -0.1], [0.1, 0.9, 0.15], [-0.05, 0.1, 1.1]])
    X = X @ L.T  # an affine map keeps faces flat: general (non-right-angled) tetrahedra
    conn = []
    for o in itertools.product(range(2), repeat=3):
        for perm in itertools.permutations(range(3)):
            v = [np.array(o)]
            for d in perm:
                v.append(v[-1] + np.eye(3, dtype=int)[d])
            conn.append([index[tuple(p)] for p in v])
    conn = np.array(conn)
    faces = [(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)]
    weights = [1.0 / 3.0] * 3
    if quadratic:
        edge_node = {}
        mids = []
        new_conn = []
        for e in conn:
            row = list(e)
            for i, j in TETRA10_EDGES:
                key = tuple(sorted((e[i], e[j])))
                if key not in edge_node:
                    edge_node[key] = len(X) + len(mids)
                    mids.append(0.5 * (X[key[0]] + X[key[1]]))
                row.append(edge_node[key])
            new_conn.append(row)
        X = np.concatenate([X, np.array(mids)])
        conn = np.array(new_conn)
        local_edge = {frozenset(ed): 4 + m for m, ed in enumerate(TETRA10_EDGES)}
        faces = [f + tuple(local_edge[frozenset(p)] for p in itertools.combinations(f, 2)) for f in faces]
        weights = [0.0] * 3 + [1.0 / 3.0] * 3
    T, interior = checks.boundary_tractions(X, conn, faces, 3, weights)
    return X, conn, interior, T


@pytest.mark.parametrize("cls", ELEMENTS, ids=ids)
def test_patch_of_distorted_tetrahedra(cls):
    X, conn, interior, T = tetra_patch(quadratic=cls is Tetra10)
    # the centre node (13), and for Tetra10 the mid-nodes of the 26 edges inside the cube
    np.testing.assert_array_equal(interior[:1], [13])
    assert len(interior) == (1 if cls is Tetra4 else 1 + 26)
    checks.check_patch(cls, X, conn, interior, T)


# ----------------------------------------------------------------------------------------------------------------
# Chrono's demo_FEA_basic (linear statics), brief section 4.4


def test_chrono_demo_tetra4():
    X = np.array([[0.0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0]])
    mat = cj.SolidMaterial(E=0.01e9, nu=0.3)
    K = checks.run_rest(Tetra4, X, mat)["K"]
    u = checks.solve_linear(K, [0, 1, 3], {2: [0.0, 1e4, 0.0]})
    print(f"\nChrono demo Tetra4: u3 = {u[2]} (brief: (0, 4.45714e-3, 0))")
    np.testing.assert_allclose(u[2], [0.0, 4.45714e-3, 0.0], atol=1e-8)


def test_chrono_demo_tetra10():
    """Textbook K (verified against exact barycentric integration); Chrono's K (a quarter of it) gives 4x u."""
    corners = np.array([[0.0, 0, 0], [1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]])
    X = straight_tetra10(corners)
    mat = cj.SolidMaterial(E=207e9, nu=0.3)
    K = checks.run_rest(Tetra10, X, mat)["K"]
    loads = {2: [0.0, -1000.0, 0.0]}
    u = checks.solve_linear(K, [0, 1, 3], loads)
    u_ref = checks.solve_linear(tetra10_reference_stiffness(X, 207e9, 0.3), [0, 1, 3], loads)
    u_chrono = checks.solve_linear(0.25 * K, [0, 1, 3], loads)
    print(f"\nChrono demo Tetra10: u3 = {u[2]} (independent: {u_ref[2]}; brief: (-1.3969, -1.6555, -1.3969)e-4;"
          f" with Chrono's K/4: {u_chrono[2]})")
    np.testing.assert_allclose(u, u_ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(u_ref)))
    np.testing.assert_allclose(u[2], [-1.3969e-4, -1.6555e-4, -1.3969e-4], rtol=1e-4)


# ----------------------------------------------------------------------------------------------------------------
# the polar decomposition


polar = jax.jit(jax.vmap(solid.polar_rotation))
polar_jac = jax.jit(jax.vmap(jax.jacfwd(solid.polar_rotation)))


def random_rotations(rng, k):
    return np.stack([checks.random_rotation(rng) for _ in range(k)])


def test_polar_rotation_values():
    rng = np.random.default_rng(14)
    F = np.stack([np.eye(3) + 0.4 * rng.normal(size=(3, 3)) for _ in range(6)])
    F[np.linalg.det(F) < 0] *= -1.0
    R = np.asarray(polar(jnp.asarray(F)))
    for Fi, Ri in zip(F, R):
        R_ref, U_ref = scipy.linalg.polar(Fi)
        np.testing.assert_allclose(Ri, R_ref, atol=1e-13)
        U = Ri.T @ Fi
        np.testing.assert_allclose(U, U.T, atol=1e-13)
        assert np.all(np.linalg.eigvalsh(0.5 * (U + U.T)) > 0)
    # inverted F = W diag(3, 2, -0.5) V^T: the smallest stretch is flipped, R = W V^T (Chrono: -Q, a half turn off)
    W, V = random_rotations(rng, 2), random_rotations(rng, 2)
    F_inv = np.stack([w @ np.diag([3.0, 2.0, -0.5]) @ v.T for w, v in zip(W, V)])
    R_inv = np.asarray(polar(jnp.asarray(F_inv)))
    np.testing.assert_allclose(R_inv, W @ np.swapaxes(V, 1, 2), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(R_inv), 1.0, atol=1e-13)
    # continuous as det F crosses zero
    F_cross = np.stack([W[0] @ np.diag([2.0, 1.0, t]) @ V[0].T for t in (1e-6, -1e-6)])
    R_cross = np.asarray(polar(jnp.asarray(F_cross)))
    np.testing.assert_allclose(R_cross[0], R_cross[1], atol=1e-12)


def test_polar_rotation_derivatives_finite_and_exact():
    rng = np.random.default_rng(15)
    W, V = random_rotations(rng, 3), random_rotations(rng, 3)
    F = np.stack(
        [
            np.eye(3) + 0.3 * rng.normal(size=(3, 3)),  # generic
            W[0] @ np.diag([3.0, 2.0, -0.5]) @ V[0].T,  # inverted
            W[1] @ np.diag([1.5, 1.5, 1.5]) @ V[1].T,  # repeated singular values (the SVD's JVP is NaN here)
        ]
    )
    J = np.asarray(polar_jac(jnp.asarray(F)))
    h = 1e-6
    steps = h * np.eye(9).reshape(9, 3, 3)
    for Fi, Ji in zip(F, J):
        Rp = np.asarray(polar(jnp.asarray(Fi[None] + steps)))
        Rm = np.asarray(polar(jnp.asarray(Fi[None] - steps)))
        fd = np.moveaxis((Rp - Rm) / (2 * h), 0, -1).reshape(3, 3, 3, 3)
        np.testing.assert_allclose(Ji, fd, atol=1e-7)
    # at F = I: dR = skew part of dF
    J_I = np.asarray(polar_jac(jnp.asarray(np.eye(3)[None])))[0]
    expected = 0.5 * (np.einsum("ik,jl->ijkl", np.eye(3), np.eye(3)) - np.einsum("jk,il->ijkl", np.eye(3), np.eye(3)))
    np.testing.assert_allclose(J_I, expected, atol=1e-14)
    # degenerate: a reflection with equal stretches (branch point), rank 2 (a flat element), zero: finite
    F_deg = np.stack([np.diag([1.0, 1.0, -1.0]), np.diag([2.0, 1.0, 0.0]), np.zeros((3, 3))])
    R_deg = np.asarray(polar(jnp.asarray(F_deg)))
    J_deg = np.asarray(polar_jac(jnp.asarray(F_deg)))
    assert np.all(np.isfinite(R_deg)) and np.all(np.isfinite(J_deg))
    np.testing.assert_allclose(np.linalg.det(R_deg), 1.0, atol=1e-13)
    np.testing.assert_allclose(R_deg[1], np.eye(3), atol=1e-14)
    # second derivatives exist (the JVP rule is itself differentiable)
    H = jax.jit(jax.hessian(lambda f: jnp.sum(solid.polar_rotation(f) * jnp.asarray(W[2]))))(jnp.asarray(F[0]))
    assert bool(jnp.all(jnp.isfinite(H)))


def test_inverted_and_flat_tetra4():
    """An element pushed through itself keeps a finite restoring force; a flat one stays finite."""
    X0 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    inverted = X0.copy()
    inverted[3, 2] = -0.2
    flat = X0.copy()
    flat[3, 2] = 0.0
    res = checks.run_states(Tetra4, np.stack([inverted, flat]), X0)
    for key in ("f", "Kc", "Ka", "Kw", "R"):
        assert np.all(np.isfinite(res[key])), key
    np.testing.assert_allclose(res["R"][0], np.eye(3), atol=1e-12)  # the smallest stretch flipped, no half turn
    assert res["f"][0] @ (inverted - X0).reshape(-1) > 0.0  # resists the inversion
    assert res["f"][0].reshape(4, 3)[3, 2] < 0.0


def test_wrong_shapes_are_rejected():
    mat = cj.SolidMaterial(E=1.0, nu=0.3)
    with pytest.raises((TypeCheckError, ValueError)):
        Tetra10().internal_force(jnp.zeros((4, 3)), jnp.zeros((4, 3)), mat)
    with pytest.raises(TypeCheckError):
        Tetra4().internal_force(jnp.zeros((4, 3)), jnp.zeros((5, 3)), mat)
