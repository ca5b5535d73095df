"""The element's structured force and tangents (3x3 blocks, rank-6 K_local, outer products) against the white
paper's dense 12x12 formulas (``tests/dense_beam.py``), on random strained and rigidly moved elements."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dense_beam
from corojax.elements import beam
from test_beam import SECTION, increment, random_element, rigid_motion, random_quat, strain_increment

FAST = {
    "local_deformation": jax.jit(beam.local_deformation),
    "internal_force": jax.jit(beam.internal_force),
    "crf_tangent": jax.jit(beam.crf_tangent, static_argnames="geometric_H"),
    "symmetric_crf_tangent": jax.jit(beam.symmetric_crf_tangent),
}
DENSE = {
    "local_deformation": jax.jit(dense_beam.local_deformation),
    "internal_force": jax.jit(dense_beam.internal_force),
    "crf_tangent": jax.jit(dense_beam.crf_tangent, static_argnames="geometric_H"),
    "symmetric_crf_tangent": jax.jit(dense_beam.symmetric_crf_tangent),
}


def states(seed, n=6):
    """Random elements, strained at amplitudes 0 to 0.3 and rigidly moved."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        x, q, ref = random_element(rng)
        amplitude = (0.0, 1e-3, 0.1, 0.3)[k % 4]
        xs, qs = increment(x, q, strain_increment(rng, amplitude, float(ref.length)))
        xs, qs = rigid_motion(xs, qs, random_quat(rng), jnp.asarray(rng.normal(size=3)))
        out.append((xs, qs, ref))
    return out


def test_local_stiffness_is_rank_six_modes():
    _, _, ref = random_element(np.random.default_rng(0))
    W, c = beam._modes(ref, SECTION)
    np.testing.assert_allclose(W.T @ (c[:, None] * W), beam.local_stiffness(ref, SECTION), rtol=1e-13, atol=1e-6)


def test_local_deformation_matches_dense():
    for x, q, ref in states(1):
        np.testing.assert_allclose(FAST["local_deformation"](x, q, ref), DENSE["local_deformation"](x, q, ref),
                                   rtol=0, atol=1e-13)


@pytest.mark.parametrize("name,kwargs", [("internal_force", {}), ("crf_tangent", {}),
                                         ("crf_tangent", {"geometric_H": True}), ("symmetric_crf_tangent", {})])
def test_structured_matches_dense(name, kwargs):
    scale = float(SECTION.E * SECTION.A)
    for x, q, ref in states(2):
        fast = FAST[name](x, q, ref, SECTION, **kwargs)
        dense = DENSE[name](x, q, ref, SECTION, **kwargs)
        # rounding level relative to the largest entry: a strained force is a difference of stiffness terms (1e3
        # eps measured at 30% strain); an unstrained element's force is rounding noise of E A
        tol = 1e-11 * max(float(jnp.max(jnp.abs(dense))), 1e-3 * scale)
        np.testing.assert_allclose(fast, dense, rtol=0, atol=tol)


def test_symmetric_tangent_is_exactly_symmetric():
    for x, q, ref in states(3):
        K = FAST["symmetric_crf_tangent"](x, q, ref, SECTION)
        assert bool(jnp.all(K == K.T))


@pytest.mark.parametrize("name", ["internal_force", "crf_tangent", "symmetric_crf_tangent"])
def test_float32_in_float32_out(name):
    x, q, ref = states(4, n=3)[2]
    args32 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), (x, q, ref, SECTION))
    out = getattr(beam, name)(*args32)
    assert out.dtype == jnp.float32
    ref64 = DENSE[name](x, q, ref, SECTION)
    assert float(jnp.max(jnp.abs(out.astype(jnp.float64) - ref64))) < 1e-3 * float(jnp.max(jnp.abs(ref64)))
