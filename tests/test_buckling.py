"""Linear (eigenvalue) buckling, ``cj.linear_buckling``: Euler's column loads and mode, Michell's lateral-torsional
buckling, derivatives against central differences and the closed form, vmap, and the refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError

import corojax as cj
from corojax import scenes


def _column(E, P, n=20):
    """A clamped-free column of ``n`` elements (1 m along z, 2 cm square, E in Pa) under an axial dead force P (N)."""
    sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=0.02, height=0.02)
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], n=n, section=sec, up=(1.0, 0.0, 0.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, 0.0, -P))
    return sc.build()


def test_euler_column_loads_mode_and_derivative():
    """A perfect cantilever column of square section (20 elements) under a fixed force, built from a traced E;
    ``jax.jit(jax.vmap(...))`` of ``linear_buckling`` and its forward-mode derivative with respect to E, at E and
    its central-difference neighbours in one batch:

    - the critical load factors pair up (bending about x and y) at Euler's loads ``(2j - 1)^2 pi^2 EI / 4L^2`` for
      j = 1, 2, 3 (measured 1.00067, 9.054, 25.42 of the first: a displacement-based mesh is too stiff);
    - the first mode is the quarter cosine wave ``1 - cos(pi z / 2L)``, without an axial part; ``KG`` is symmetric;
    - the derivative equals central differences and the closed form ``lam / E`` (lam is proportional to E);
    - a fourth item without load never buckles: ``inf``."""
    P = 1.0e3
    E0, h = 2.1e11, 2.1e7
    euler = np.pi**2 * E0 * 0.02**4 / 12.0 / 4.0 / P  # the first Euler load factor

    def buckle(E, force):
        return cj.linear_buckling(_column(E, force), k=6)

    # one jvp gives both the result and its derivative: one chain of LAPACK calls per item (two independent copies
    # of the eigenproblem in one vmapped program could meet jaxlib's LAPACK deadlock, see corojax.batch)
    b, db = jax.jit(jax.vmap(lambda E, force: jax.jvp(lambda e: buckle(e, force), (E,), (jnp.ones_like(E),))))(
        jnp.asarray([E0, E0 + h, E0 - h, E0]), jnp.asarray([P, P, P, 0.0])
    )
    values, slopes = b.load_factor[:, 0], db.load_factor[:, 0]
    assert bool(b.success[3]) and np.all(np.isinf(np.asarray(b.load_factor[3])))
    b, values, slopes = jax.tree.map(lambda a: a[:3], (b, values, slopes))
    lam = np.asarray(b.load_factor[0]) / euler
    print(f"\nEuler column, 20 elements: critical loads / Euler's {lam.round(5).tolist()}")
    assert bool(np.all(b.success)) and float(np.max(b.asymmetry)) < 1e-12
    np.testing.assert_allclose(lam[0], lam[1], rtol=1e-9)
    np.testing.assert_allclose(lam[2], lam[3], rtol=1e-9)
    np.testing.assert_allclose(lam[[0, 2, 4]], [1.0, 9.0, 25.0], rtol=2e-2)
    assert np.all(lam[[0, 2, 4]] > [1.0, 9.0, 25.0]) and lam[0] < 1.001
    shape = np.asarray(b.shapes[0, 0])
    z = np.linspace(0.0, 1.0, 21)
    lateral = shape[:, :2][:, np.argmax(np.abs(shape[-1, :2]))]
    np.testing.assert_allclose(lateral / lateral[-1], 1.0 - np.cos(np.pi * z / 2.0), atol=2e-3)
    assert np.abs(shape[:, 2]).max() < 1e-9  # no axial part

    values, slopes = np.asarray(values), np.asarray(slopes)
    fd = (values[1] - values[2]) / (2.0 * h)
    print(f"lowest load factor {values[0]:.6f}, d/dE {slopes[0]:.6e} (central differences {fd:.6e})")
    np.testing.assert_allclose(slopes[0], fd, rtol=1e-7)
    np.testing.assert_allclose(slopes, values / (E0 + np.array([0.0, h, -h])), rtol=1e-9)


@pytest.mark.slow  # a program of its own (CI time); the nonlinear test of the same scene stays (test_beam_benchmarks.py)
def test_lateral_buckling_mode_and_load():
    """Michell's narrow cantilever (``scenes.lateral_buckling(16)``): the lowest critical load within 0.5 % of
    P L^2 / sqrt(E Iy G J) = 4.0126 (measured 4.02241; the tangent at the loaded equilibrium turns singular at
    4.02260, tests/test_beam_benchmarks.py: the pre-buckling deflection in the stiff plane, neglected here, is 1e4x
    stiffer), its mode sideways (y) and twisted, nothing in the stiff plane (z)."""
    b = cj.linear_buckling(scenes.lateral_buckling(16).build(), k=2)
    lam = np.asarray(b.load_factor)
    print(f"\nlateral buckling, 16 elements: critical load factors {lam.round(5).tolist()}")
    np.testing.assert_allclose(lam[0], scenes.LATERAL_BUCKLING_LOAD, rtol=5e-3)
    np.testing.assert_allclose(lam[0], 4.0226, rtol=2e-4)
    tip = np.asarray(b.shapes[0, -1])
    assert abs(tip[1]) > 0.1 and abs(tip[3]) > 0.1  # sideways, twisted
    assert np.abs(np.asarray(b.shapes[0])[:, [0, 2]]).max() < 1e-9


@pytest.mark.slow  # a reverse-mode program through the eigensolver and the tangent's derivative (~2 min compile)
def test_critical_load_gradient_reverse_mode():
    """``jax.grad`` of the lowest critical load factor with respect to E equals the closed form ``lam / E``."""
    P, E0 = 1.0e3, 2.1e11
    value, grad = jax.jit(jax.value_and_grad(lambda E: cj.linear_buckling(_column(E, P, n=8), k=1).load_factor[0]))(
        jnp.asarray(E0))
    np.testing.assert_allclose(float(grad), float(value) / E0, rtol=1e-9)


def test_refusals_and_a_mechanism():
    """Follower loads and a bad ``k`` raise; a structure that is not held against rigid motion comes back with
    ``success = False`` and NaN, not an exception."""
    sc = cj.Scene()
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.1, height=0.1)
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], n=2, section=sec, up=(0, 0, 1))
    sc.fix(ids[0])
    sc.add_follower_load(ids[-1], force=(-1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="follower"):
        cj.linear_buckling(sc.build())
    model = scenes.cantilever_tip_load(2).build()
    for k in (0, 100):
        with pytest.raises(ValueError, match="k must be"):
            cj.linear_buckling(model, k=k)
    with pytest.raises((ValueError, TypeCheckError), match="k"):
        cj.linear_buckling(model, k=1.5)
    with pytest.raises((ValueError, TypeCheckError), match="Model"):
        cj.linear_buckling(sc)

    free = cj.Scene()
    ids = free.add_beam_line([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], n=2, section=sec, up=(0, 0, 1))
    free.fix(ids[0], "x y z")  # a pin: the beam can spin about it
    free.add_load(ids[-1], force=(-1.0, 0.0, 0.0))
    b = cj.linear_buckling(free.build(), k=2)
    assert not bool(b.success) and np.all(np.isnan(np.asarray(b.load_factor)))



def test_cholesky_inverse_derivatives_match_lapack_autodiff():
    """The product-only derivative of ``L^-1`` (``K = L L^T``) equals JAX's own derivative of ``cholesky`` and
    ``solve_triangular``, forward and reverse, at a random symmetric positive definite matrix."""
    from corojax.linalg import _cholesky_inverse

    rng = np.random.default_rng(3)
    B = rng.normal(size=(7, 7))
    K = jnp.asarray(B @ B.T + 7.0 * np.eye(7))
    dK = jnp.asarray(rng.normal(size=(7, 7)))
    dK = 0.5 * (dK + dK.T)
    W = jnp.asarray(rng.normal(size=(7, 7)))

    def reference(K):
        L = jnp.linalg.cholesky(K)
        return jax.scipy.linalg.solve_triangular(L, jnp.eye(7, dtype=K.dtype), lower=True)

    value, tangent = jax.jvp(_cholesky_inverse, (K,), (dK,))
    value_ref, tangent_ref = jax.jvp(reference, (K,), (dK,))
    np.testing.assert_allclose(value, value_ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(tangent, tangent_ref, rtol=0, atol=1e-13 * float(jnp.max(jnp.abs(tangent_ref))))
    # reverse mode along symmetric directions (the only ones K takes): <grad, dK> equal
    grad = jax.grad(lambda K: jnp.sum(W * _cholesky_inverse(K)))(K)
    grad_ref = jax.grad(lambda K: jnp.sum(W * reference(K)))(K)
    np.testing.assert_allclose(jnp.sum(grad * dK), jnp.sum(grad_ref * dK), rtol=1e-12)
    assert bool(jnp.all(jnp.isnan(_cholesky_inverse(-K))))  # not positive definite: NaN (success = False upstream)
