"""Checks shared by tests/test_tetra.py and tests/test_hexa.py (co-rotated solids).

Every check takes an element class and runs its element functions through a few jitted, vmapped kernels padded
to fixed batch sizes, so that each element type compiles each kernel once per test session.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import corojax as cj

MATERIAL = cj.SolidMaterial(E=2.0e11, nu=0.3, density=7800.0)
GRAVITY = np.array([0.3, -1.2, -9.81])
STATE_BATCH = 16  # the tangent kernel runs on this many states at a time
FORCE_BATCH = 128  # the force kernel: finite differences (2 * 3n <= 120) and patches (<= 128 elements)


def relative(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


def rotation_matrix(rotvec):
    """Rodrigues, NumPy: independent of corojax.rotations."""
    rotvec = np.asarray(rotvec, dtype=float)
    t = np.linalg.norm(rotvec)
    if t == 0.0:
        return np.eye(3)
    k = rotvec / t
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def random_rotation(rng):
    axis = rng.normal(size=3)
    return rotation_matrix(axis / np.linalg.norm(axis) * rng.uniform(0.0, 2.0 * np.pi))


def rigid_rotations(rng):
    """Random rotations and rotations about an arbitrary axis by pi and beyond (up to 3 pi)."""
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    out = [random_rotation(rng) for _ in range(4)]
    out += [rotation_matrix(a * n) for a in (np.pi - 1e-7, np.pi, 1.5 * np.pi, 2 * np.pi - 1e-3, 3.0 * np.pi)]
    out += [rotation_matrix(np.pi * np.array([0.0, 0.0, 1.0])), rotation_matrix(-0.5 * np.pi * np.array([1.0, 0, 0]))]
    return out


def random_element(cls, rng, size=1.0, curved=True):
    """Rest positions of a distorted element of typical length ``size``, randomly placed and oriented.

    Corners: the natural-coordinate corners mapped by a random well-conditioned affine map, each moved by up to
    8 % of ``size``; quadratic elements: mid-edge nodes at the edge midpoints, moved by 2 % (``curved``).
    """
    natural = np.asarray(cls.nodes_natural)
    hexa = natural.min() < 0
    A = size * (np.eye(3) + 0.25 * rng.normal(size=(3, 3)))
    if np.linalg.det(A) < 0:
        A[:, 0] *= -1.0
    if hexa:
        A = 0.5 * A
    X = natural @ A.T
    n_corner = 8 if hexa else 4
    X[:n_corner] += 0.08 * size * rng.uniform(-1, 1, size=(n_corner, 3))
    if cls.n_nodes > n_corner:
        edges = _edges(cls)
        X[n_corner:] = np.stack([0.5 * (X[i] + X[j]) for i, j in edges])
        if curved:
            X[n_corner:] += 0.02 * size * rng.uniform(-1, 1, size=(cls.n_nodes - n_corner, 3))
    return X @ random_rotation(rng).T + rng.normal(size=3)


def _edges(cls):
    if cls.n_nodes == 10:
        from corojax.elements.tetra import TETRA10_EDGES

        return TETRA10_EDGES
    from corojax.elements.hexa import HEXA20_EDGES

    return HEXA20_EDGES


def strained(X0, rng, amplitude, size=1.0):
    """A random deformation of relative size ``amplitude`` (strains, and a small rotation, of that order)."""
    return X0 + amplitude * size * rng.normal(size=X0.shape)


def moved(x, Q, t):
    return x @ np.asarray(Q).T + np.asarray(t)[None, :]


# ----------------------------------------------------------------------------------------------------------------
# independent textbook pieces


def voigt_D(E, nu):
    c = E / ((1 + nu) * (1 - 2 * nu))
    D = np.zeros((6, 6))
    D[:3, :3] = c * nu
    D[np.arange(3), np.arange(3)] = c * (1 - nu)
    D[np.arange(3, 6), np.arange(3, 6)] = E / (2 * (1 + nu))
    return D


def voigt_B(grad):
    """6x3 strain-displacement block of one node, order [xx, yy, zz, xy, yz, xz], engineering shears."""
    gx, gy, gz = grad
    return np.array([[gx, 0, 0], [0, gy, 0], [0, 0, gz], [gy, gx, 0], [0, gz, gy], [gz, 0, gx]])


def solve_linear(K, fixed_nodes, loads):
    n = K.shape[0] // 3
    fixed = (3 * np.asarray(fixed_nodes)[:, None] + np.arange(3)).reshape(-1)
    free = np.setdiff1d(np.arange(3 * n), fixed)
    f = np.zeros(3 * n)
    for node, force in loads.items():
        f[3 * node : 3 * node + 3] = force
    u = np.zeros(3 * n)
    u[free] = np.linalg.solve(K[np.ix_(free, free)], f[free])
    return u.reshape(n, 3)


# ----------------------------------------------------------------------------------------------------------------
# compiled kernels, one set per element class


def _pad(a, size):
    a = np.asarray(a)
    if len(a) > size:
        raise ValueError(f"batch of {len(a)} > {size}")
    return np.concatenate([a, np.repeat(a[-1:], size - len(a), axis=0)]) if len(a) < size else a


@functools.cache
def kernels(cls):
    elem = cls()

    def state(x, X0, mat):
        return dict(
            f=elem.internal_force(x, X0, mat),
            energy=elem.strain_energy(x, X0, mat),
            grad=elem.energy_gradient(x, X0, mat),
            R=elem.rotation(x, X0),
            u=elem.local_displacement(x, X0),
            Kw=elem.warped_tangent(x, X0, mat),
            Kc=elem.consistent_tangent(x, X0, mat),
            Ka=elem.autodiff_tangent(x, X0, mat),
            strain_stress=elem.strain_stress(x, X0, mat),
        )

    def rest(X0, mat):
        return dict(
            K=elem.stiffness(X0, mat),
            M=elem.consistent_mass(X0, mat),
            m=elem.lumped_mass(X0, mat),
            V=elem.volume(X0),
            g=elem.gravity_load(X0, mat, jnp.asarray(GRAVITY)),
            g_lumped=elem.gravity_load(X0, mat, jnp.asarray(GRAVITY), lumped=True),
        )

    return (
        jax.jit(jax.vmap(state, in_axes=(0, 0, None))),
        jax.jit(jax.vmap(elem.internal_force, in_axes=(0, 0, None))),
        jax.jit(jax.vmap(rest, in_axes=(0, None))),
    )


def run_states(cls, x, X0, mat=MATERIAL):
    """All per-state quantities for a batch of states ``x`` (b, n, 3) of rest shapes ``X0`` (b, n, 3) or (n, 3)."""
    x = np.asarray(x)
    X0 = np.broadcast_to(np.asarray(X0), x.shape)
    out = []
    for start in range(0, len(x), STATE_BATCH):
        xs, X0s = x[start : start + STATE_BATCH], X0[start : start + STATE_BATCH]
        res = kernels(cls)[0](jnp.asarray(_pad(xs, STATE_BATCH)), jnp.asarray(_pad(X0s, STATE_BATCH)), mat)
        out.append(jax.tree.map(lambda v: np.asarray(v)[: len(xs)], res))
    return jax.tree.map(lambda *v: np.concatenate(v), *out)


def run_forces(cls, x, X0, mat=MATERIAL):
    x = np.asarray(x)
    X0 = np.broadcast_to(np.asarray(X0), x.shape)
    f = kernels(cls)[1](jnp.asarray(_pad(x, FORCE_BATCH)), jnp.asarray(_pad(X0, FORCE_BATCH)), mat)
    return np.asarray(f)[: len(x)]


def run_rest(cls, X0, mat=MATERIAL):
    X0 = np.asarray(X0)
    single = X0.ndim == 2
    X0 = X0[None] if single else X0
    res = kernels(cls)[2](jnp.asarray(_pad(X0, FORCE_BATCH)), mat)
    res = jax.tree.map(lambda v: np.asarray(v)[: len(X0)], res)
    return jax.tree.map(lambda v: v[0], res) if single else res


def force_scale(size=1.0, mat=MATERIAL):
    return float(mat.E) * size**2


# ----------------------------------------------------------------------------------------------------------------
# shape functions and rules


def check_shape_functions(cls):
    elem = cls()
    natural = np.asarray(cls.nodes_natural)
    rng = np.random.default_rng(0)
    if natural.min() < 0:
        pts = rng.uniform(-1, 1, size=(6, 3))
        ref_volume = 8.0
    else:
        pts = rng.dirichlet(np.ones(4), size=6)[:, 1:]
        ref_volume = 1.0 / 6.0
    N = jax.jit(jax.vmap(elem.shape_functions))
    dN = jax.jit(jax.vmap(elem.shape_derivatives))
    jac = jax.jit(jax.vmap(jax.jacfwd(elem.shape_functions)))
    np.testing.assert_allclose(N(jnp.asarray(natural)), np.eye(cls.n_nodes), atol=1e-14)  # Kronecker property
    np.testing.assert_allclose(np.sum(N(jnp.asarray(pts)), axis=1), 1.0, atol=1e-14)  # partition of unity
    np.testing.assert_allclose(dN(jnp.asarray(pts)), jac(jnp.asarray(pts)), atol=1e-13)
    np.testing.assert_allclose(np.sum(dN(jnp.asarray(pts)), axis=1), 0.0, atol=1e-13)
    # linear completeness: sum_a X_a N_a(xi) reproduces any affine map of the natural coordinates
    A = rng.normal(size=(3, 3))
    np.testing.assert_allclose(N(jnp.asarray(pts)) @ (natural @ A.T), pts @ A.T, atol=1e-13)
    # the tables are the functions at the rule's points, and the weights integrate 1
    for rule in (cls.stiffness_rule, cls.mass_rule):
        np.testing.assert_allclose(rule.N, N(jnp.asarray(rule.points)), atol=1e-14)
        np.testing.assert_allclose(rule.dN, dN(jnp.asarray(rule.points)), atol=1e-14)
        np.testing.assert_allclose(rule.weights.sum(), ref_volume, rtol=1e-14)
        assert np.all(rule.weights > 0)
    np.testing.assert_allclose(cls.centroid_rule.points[0], cls.centroid_natural)


# ----------------------------------------------------------------------------------------------------------------
# objectivity


def check_rigid_motion_zero_force(cls, seed=0):
    rng = np.random.default_rng(seed)
    worst_f, worst_e = 0.0, 0.0
    for size in (1.0, 1e-3):
        X0 = random_element(cls, rng, size)
        xs = [X0] + [moved(X0, Q, 10.0 * size * rng.normal(size=3)) for Q in rigid_rotations(rng)]
        res = run_states(cls, np.stack(xs), X0)
        assert np.all(np.isfinite(res["f"])) and np.all(np.isfinite(res["Ka"]))
        worst_f = max(worst_f, float(np.max(np.abs(res["f"]))) / force_scale(size))
        worst_e = max(worst_e, float(np.max(np.abs(res["energy"]))) / (force_scale(size) * size))
    print(f"\n{cls.__name__} rigid motions: max |f| / (E h^2) = {worst_f:.1e}, max |energy| / (E h^3) = {worst_e:.1e}")
    assert worst_f < 1e-10
    assert worst_e < 1e-20


def check_strained_rigid_rotation(cls, seed=1):
    rng = np.random.default_rng(seed)
    X0 = random_element(cls, rng)
    xs = strained(X0, rng, 1e-2)
    rotations = rigid_rotations(rng)
    states = [xs] + [moved(xs, Q, 5.0 * rng.normal(size=3)) for Q in rotations]
    res = run_states(cls, np.stack(states), X0)
    f0, e0 = res["f"][0].reshape(-1, 3), res["energy"][0]
    assert e0 > 0.0
    worst_f, worst_e = 0.0, 0.0
    for k, Q in enumerate(rotations, start=1):
        expected = f0 @ Q.T
        worst_f = max(worst_f, float(np.max(np.abs(res["f"][k].reshape(-1, 3) - expected)) / np.max(np.abs(f0))))
        worst_e = max(worst_e, abs(float(res["energy"][k] - e0)) / float(e0))
        np.testing.assert_allclose(res["R"][k], Q @ res["R"][0], atol=1e-12)
        np.testing.assert_allclose(res["u"][k], res["u"][0], atol=1e-12 * np.max(np.abs(res["u"][0])))
    print(f"\n{cls.__name__} strained + rigid rotation: max force error {worst_f:.1e} (rel.), energy {worst_e:.1e} (rel.)")
    assert worst_f < 1e-10
    assert worst_e < 1e-10


# ----------------------------------------------------------------------------------------------------------------
# rest stiffness


def check_stiffness_spectrum(cls, seed=2):
    rng = np.random.default_rng(seed)
    X0 = random_element(cls, rng)
    K = run_rest(cls, X0)["K"]
    np.testing.assert_allclose(K, K.T, atol=1e-14 * np.max(np.abs(K)))
    ev = np.linalg.eigvalsh(K)
    zero = np.abs(ev) < 1e-10 * ev[-1]
    print(f"\n{cls.__name__} K0 eigenvalues / max: 6 smallest |.| <= {np.max(np.abs(ev[:6])) / ev[-1]:.1e}, next {ev[6] / ev[-1]:.2e}")
    assert int(np.sum(zero)) == 6
    assert np.all(ev[6:] > 1e-6 * ev[-1])
    # the six zero modes are the rigid motions of the rest shape
    Xc = X0 - X0.mean(axis=0)
    modes = [np.tile(e, len(X0)) for e in np.eye(3)] + [np.cross(e, Xc).reshape(-1) for e in np.eye(3)]
    for m in modes:
        assert np.linalg.norm(K @ m) < 1e-12 * ev[-1] * np.linalg.norm(m)


# ----------------------------------------------------------------------------------------------------------------
# tangents and energy


def check_tangents_at_rest(cls, seed=3):
    """At any unstrained state (rest, or rigidly moved) the warped, consistent and autodiff tangents agree."""
    rng = np.random.default_rng(seed)
    X0 = random_element(cls, rng)
    rotations = rigid_rotations(rng)
    res = run_states(cls, np.stack([X0] + [moved(X0, Q, rng.normal(size=3)) for Q in rotations]), X0)
    K0 = run_rest(cls, X0)["K"]
    worst = 0.0
    for k in range(len(res["Ka"])):
        ka = res["Ka"][k]
        worst = max(worst, relative(res["Kw"][k], ka), relative(res["Kc"][k], ka))
        if k == 0:
            np.testing.assert_allclose(ka, K0, atol=1e-12 * np.max(np.abs(K0)))
        else:
            T = np.kron(np.eye(cls.n_nodes), rotations[k - 1])
            np.testing.assert_allclose(ka, T @ K0 @ T.T, atol=1e-10 * np.max(np.abs(K0)))
    print(f"\n{cls.__name__} unstrained states: max rel. |K_hand - K_autodiff| = {worst:.1e}")
    assert worst < 1e-10


def tangent_differences(cls, amplitudes=(1e-1, 1e-2, 1e-3, 1e-4), n_samples=4, seed=4):
    """Median relative ``|K - K_autodiff| / |K_autodiff|`` of the warped and consistent tangents per amplitude."""
    rng = np.random.default_rng(seed)
    X0s, xs = [], []
    for _ in range(n_samples):
        X0 = random_element(cls, rng)
        direction = rng.normal(size=X0.shape)
        Q, t = random_rotation(rng), rng.normal(size=3)
        for a in amplitudes:
            X0s.append(X0)
            xs.append(moved(X0 + a * direction, Q, t))
    res = run_states(cls, np.stack(xs), np.stack(X0s))
    out = {"warped": [], "consistent": []}
    for i, _ in enumerate(amplitudes):
        idx = [s * len(amplitudes) + i for s in range(n_samples)]
        out["warped"].append(float(np.median([relative(res["Kw"][k], res["Ka"][k]) for k in idx])))
        out["consistent"].append(float(np.max([relative(res["Kc"][k], res["Ka"][k]) for k in idx])))
    return out


def check_tangent_differences(cls):
    amplitudes = (1e-1, 1e-2, 1e-3, 1e-4)
    d = tangent_differences(cls, amplitudes)
    print(f"\n{cls.__name__} relative |K - K_autodiff| / |K_autodiff| at rotated + strained states (strain amplitude):")
    print("  warped (median)    ", " ".join(f"{a:.0e}: {v:.2e}" for a, v in zip(amplitudes, d["warped"])))
    print("  consistent (max)   ", " ".join(f"{a:.0e}: {v:.2e}" for a, v in zip(amplitudes, d["consistent"])))
    slope = np.polyfit(np.log10(amplitudes), np.log10(d["warped"]), 1)[0]
    print(f"  log-log slope of the warped difference: {slope:.2f}")
    assert 0.8 < slope < 1.2  # O(strain): the omitted dR/dx term
    assert max(d["consistent"]) < 1e-12


def check_autodiff_vs_finite_differences(cls, seed=5):
    rng = np.random.default_rng(seed)
    X0 = random_element(cls, rng)
    x = moved(strained(X0, rng, 0.05), random_rotation(rng), rng.normal(size=3))
    h = 1e-6
    n = 3 * cls.n_nodes
    plus = [x + h * np.eye(n)[k].reshape(-1, 3) for k in range(n)]
    minus = [x - h * np.eye(n)[k].reshape(-1, 3) for k in range(n)]
    f = run_forces(cls, np.stack(plus + minus), X0)
    fd = ((f[:n] - f[n:]) / (2 * h)).T
    Ka = run_states(cls, x[None], X0)["Ka"][0]
    err = relative(Ka, fd)
    print(f"\n{cls.__name__} autodiff tangent vs central differences (h = 1e-6): rel. {err:.1e}")
    assert err < 1e-7


def check_force_vs_energy_gradient(cls, exact, seed=6):
    """``f == grad E`` at unstrained states; at strained ones exactly for Tetra4 (``exact``), else O(strain)."""
    rng = np.random.default_rng(seed)
    X0 = random_element(cls, rng)
    direction = rng.normal(size=X0.shape)
    Q, t = random_rotation(rng), rng.normal(size=3)
    amplitudes = (1e-2, 1e-3, 1e-4)
    states = [moved(X0, Q, t)] + [moved(X0 + a * direction, Q, t) for a in amplitudes]
    res = run_states(cls, np.stack(states), X0)
    assert np.max(np.abs(res["grad"][0])) < 1e-10 * force_scale()
    rel = [relative(res["f"][k], res["grad"][k]) for k in range(1, len(states))]
    print(f"\n{cls.__name__} relative |f - grad E| / |grad E|:", " ".join(f"{a:.0e}: {r:.2e}" for a, r in zip(amplitudes, rel)))
    if exact:
        assert max(rel) < 1e-12
        # then the consistent tangent is the Hessian of the energy: symmetric
        for k in range(1, len(states)):
            np.testing.assert_allclose(res["Kc"][k], res["Kc"][k].T, atol=1e-10 * np.max(np.abs(res["Kc"][k])))
    else:
        assert all(b < a for a, b in zip(rel, rel[1:]))
        assert rel[-1] < 1e-2


def check_parameter_gradients(cls, seed=10):
    """``jax.grad`` of the energy and of the force with respect to rest coordinates and material (design use)."""
    rng = np.random.default_rng(seed)
    elem = cls()
    X0 = random_element(cls, rng)
    x = moved(strained(X0, rng, 0.02), random_rotation(rng), rng.normal(size=3))

    def energy_of(X0, E, nu):
        return elem.strain_energy(jnp.asarray(x), X0, cj.SolidMaterial(E=E, nu=nu))

    gX, gE, gnu = jax.jit(jax.grad(energy_of, argnums=(0, 1, 2)))(jnp.asarray(X0), MATERIAL.E, MATERIAL.nu)
    e = float(run_states(cls, x[None], X0)["energy"][0])
    np.testing.assert_allclose(gE, e / float(MATERIAL.E), rtol=1e-12)  # the energy is linear in E
    h = 1e-7
    n = 3 * cls.n_nodes
    plus = [X0 + h * np.eye(n)[k].reshape(-1, 3) for k in range(n)]
    minus = [X0 - h * np.eye(n)[k].reshape(-1, 3) for k in range(n)]
    en = run_states(cls, np.broadcast_to(x, (2 * n,) + x.shape), np.stack(plus + minus))["energy"]
    fd = ((en[:n] - en[n:]) / (2 * h)).reshape(-1, 3)
    err = relative(gX, fd)
    dnu = 1e-6
    mats = [cj.SolidMaterial(E=MATERIAL.E, nu=MATERIAL.nu + s_) for s_ in (dnu, -dnu)]
    e_nu = [float(run_states(cls, x[None], X0, m)["energy"][0]) for m in mats]
    np.testing.assert_allclose(gnu, (e_nu[0] - e_nu[1]) / (2 * dnu), rtol=1e-6)
    print(f"\n{cls.__name__} grad of the energy w.r.t. rest coordinates vs central differences: rel. {err:.1e}")
    assert err < 1e-6


# ----------------------------------------------------------------------------------------------------------------
# mass and gravity


def check_mass(cls, seed=7, X0=None):
    rng = np.random.default_rng(seed)
    X0 = random_element(cls, rng) if X0 is None else X0
    r = run_rest(cls, X0)
    rho, V = float(MATERIAL.density), float(r["V"])
    n = cls.n_nodes
    for d in range(3):
        e = np.zeros(3 * n)
        e[d::3] = 1.0
        np.testing.assert_allclose(e @ r["M"] @ e, rho * V, rtol=1e-13)  # rigid translation
        np.testing.assert_allclose(r["m"][d::3].sum(), rho * V, rtol=1e-13)
    np.testing.assert_allclose(r["M"], r["M"].T, atol=1e-15 * np.max(r["M"]))
    assert np.all(np.linalg.eigvalsh(r["M"]) > 0.0)
    assert np.all(r["m"] > 0.0)
    np.testing.assert_array_equal(r["m"][0::3], r["m"][1::3])
    for key in ("g", "g_lumped"):
        np.testing.assert_allclose(r[key].reshape(-1, 3).sum(axis=0), rho * V * GRAVITY, rtol=1e-13)
    np.testing.assert_allclose(r["g_lumped"].reshape(-1, 3), r["m"][0::3, None] * GRAVITY[None, :], rtol=1e-14)
    return r


# ----------------------------------------------------------------------------------------------------------------
# patches: a block of several elements, assembled by hand


def boundary_tractions(X, conn, faces, n_face_corners, face_weights):
    """``T_a = int_boundary N_a n dA`` (n_nodes, 3) and the interior node ids.

    Exact for flat triangles (any shape) and parallelograms.

    ``faces``: local node lists of the element faces (corners first, ``n_face_corners`` of them);
    ``face_weights``: ``int N_a dA / A`` of a face's nodes in the same order. Boundary faces are the faces that
    belong to one element only; their normals point away from the element.
    """
    def key(e, face):
        return tuple(sorted(e[list(face[:n_face_corners])]))

    counts = {}
    for e in conn:
        for face in faces:
            counts[key(e, face)] = counts.get(key(e, face), 0) + 1
    T = np.zeros((len(X), 3))
    on_boundary = np.zeros(len(X), bool)
    for e in conn:
        centre = X[e].mean(axis=0)
        for face in faces:
            if counts[key(e, face)] != 1:
                continue
            on_boundary[e[list(face)]] = True
            P = X[e[list(face[:n_face_corners])]]
            if n_face_corners == 3:
                normal2 = np.cross(P[1] - P[0], P[2] - P[0])
            else:
                normal2 = np.cross(P[2] - P[0], P[3] - P[1])
            area = 0.5 * np.linalg.norm(normal2)
            normal = normal2 / np.linalg.norm(normal2)
            if normal @ (P.mean(axis=0) - centre) < 0:
                normal = -normal
            np.add.at(T, e[list(face)], area * np.asarray(face_weights)[:, None] * normal[None, :])
    return T, np.flatnonzero(~on_boundary)


def assemble(vectors, conn, n_nodes):
    out = np.zeros((n_nodes, 3))
    np.add.at(out, conn, np.asarray(vectors).reshape(len(conn), -1, 3))
    return out


def assemble_matrix(mats, conn, n_nodes):
    dofs = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), -1)
    K = np.zeros((3 * n_nodes, 3 * n_nodes))
    np.add.at(K, (dofs[:, :, None], dofs[:, None, :]), np.asarray(mats))
    return K


def constant_stress(eps, mat=MATERIAL):
    lam, mu = float(mat.lame_lambda), float(mat.lame_mu)
    return lam * np.trace(eps) * np.eye(3) + 2.0 * mu * eps


def check_patch(cls, X, conn, interior, T):
    """Patch test on a block (nodes ``X``, connectivity ``conn``, interior node ids, boundary tractions ``T``).

    1. Linear: ``K0 u`` for ``u = eps X + c``: zero at interior nodes, ``sigma T_a`` at boundary nodes; with the
       boundary displacements prescribed, solving for the interior reproduces the linear field exactly.
    2. Co-rotated: ``x = Q (I + eps) X + c`` with a finite rotation and a finite symmetric stretch (5 %): the
       assembled internal force is ``Q sigma T_a``, zero inside; every element reports ``R = Q`` and the
       strain ``Q eps Q^T``.
    """
    rng = np.random.default_rng(8)
    n = len(X)
    a = rng.normal(size=(3, 3))
    eps_small = 1e-4 * (a + a.T)
    c = rng.normal(size=3)
    K = assemble_matrix(run_rest(cls, X[conn])["K"], conn, n)
    u = X @ eps_small.T + c[None, :]
    f = (K @ u.reshape(-1)).reshape(n, 3)
    expected = T @ constant_stress(eps_small).T
    scale = np.max(np.abs(expected))
    interior_residual = np.max(np.abs(f[interior])) / scale
    boundary_error = np.max(np.abs(f - expected)) / scale
    assert interior_residual < 1e-10 and boundary_error < 1e-10
    # displacement-driven patch test
    free = (3 * np.asarray(interior)[:, None] + np.arange(3)).reshape(-1)
    fixed = np.setdiff1d(np.arange(3 * n), free)
    u_free = np.linalg.solve(K[np.ix_(free, free)], -K[np.ix_(free, fixed)] @ u.reshape(-1)[fixed])
    patch_error = np.max(np.abs(u_free - u.reshape(-1)[free])) / np.max(np.abs(u - c[None, :]))
    assert patch_error < 1e-9
    # homogeneous finite deformation with a large rotation
    eps = 0.05 * (a + a.T) / np.max(np.abs(np.linalg.eigvalsh(a + a.T)))
    Q = rotation_matrix(np.array([1.0, -2.0, 2.5]))  # |angle| = 3.4 rad
    x = X @ (Q @ (np.eye(3) + eps)).T + c[None, :]
    f_el = run_forces(cls, x[conn], X[conn])
    f = assemble(f_el, conn, n)
    expected = T @ (Q @ constant_stress(eps)).T
    scale = np.max(np.abs(expected))
    cr_interior = np.max(np.abs(f[interior])) / scale
    cr_boundary = np.max(np.abs(f - expected)) / scale
    res = run_states(cls, x[conn], X[conn])
    np.testing.assert_allclose(res["R"], np.broadcast_to(Q, res["R"].shape), atol=1e-12)
    np.testing.assert_allclose(res["strain_stress"][0], np.broadcast_to(Q @ eps @ Q.T, res["R"].shape), atol=1e-12)
    np.testing.assert_allclose(
        res["strain_stress"][1] / scale, np.broadcast_to(Q @ constant_stress(eps) @ Q.T / scale, res["R"].shape), atol=1e-12
    )
    print(
        f"\n{cls.__name__} patch ({len(conn)} elements, {len(interior)} interior nodes), residuals relative to the traction"
        f" resultants: linear interior {interior_residual:.1e}, boundary {boundary_error:.1e}, interior displacement"
        f" {patch_error:.1e}; co-rotated (3.4 rad, 5 % stretch) interior {cr_interior:.1e}, boundary {cr_boundary:.1e}"
    )
    assert cr_interior < 1e-10 and cr_boundary < 1e-10


# ----------------------------------------------------------------------------------------------------------------
# batching and dtypes


def check_batch(cls, dtype, n=1000, seed=9):
    rng = np.random.default_rng(seed)
    X0 = np.stack([random_element(cls, rng) for _ in range(n)])
    elem = cls()
    mat = jax.tree.map(lambda v: jnp.full((n,), v, dtype), MATERIAL)

    @eqx.debug.assert_max_traces(max_traces=1)
    def kernel(x, X0, mat):
        f = jax.vmap(elem.internal_force)(x, X0, mat)
        Kw = jax.vmap(elem.warped_tangent)(x, X0, mat)
        Ka = jax.vmap(elem.autodiff_tangent)(x, X0, mat)
        M = jax.vmap(elem.lumped_mass)(X0, mat)
        return f, Kw, Ka, M

    kernel = jax.jit(kernel)
    X0j = jnp.asarray(X0, dtype)
    for shift in (0.0, 1e-3):
        f, Kw, Ka, M = kernel(X0j + jnp.asarray(shift, dtype), X0j, mat)
        for v in (f, Kw, Ka, M):
            assert v.dtype == dtype
            assert bool(jnp.all(jnp.isfinite(v)))
        assert f.shape == (n, 3 * cls.n_nodes) and Ka.shape == (n, 3 * cls.n_nodes, 3 * cls.n_nodes)
    # only the shift: zero force to the precision of the dtype
    eps = float(jnp.finfo(dtype).eps)
    assert float(jnp.max(jnp.abs(f))) < 1e3 * eps * force_scale()
    assert float(jnp.max(jnp.abs(Kw - Ka))) < 1e2 * eps * float(jnp.max(jnp.abs(Ka)))
