"""The NumPy reference of ``benchmarks/element_throughput.py`` (``benchmarks/_beam_numpy.py``) computes corojax's beam
force: the benchmark's comparison is only meaningful while it does."""


import jax
import jax.numpy as jnp
import numpy as np

import _benchmarks
import corojax as cj
from corojax.elements import beam

_PATH = _benchmarks.BENCHMARKS / "_beam_numpy.py"


def _load():
    return _benchmarks.load("_beam_numpy")


def test_numpy_reference_force_matches_corojax():
    bn = _load()
    # 25 elements with the benchmark's local rotations (0.03 rad), 25 with large ones (0.5 rad: the closed-form
    # branches of the log map and of zeta)
    parts = [bn.random_elements(25, seed=7, local_rotation=r) for r in (0.03, 0.5)]
    x, q, q_offset, L0 = (np.concatenate(a) for a in zip(*parts))
    n = x.shape[0]
    sec = cj.BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.05, height=0.1)
    values = {k: float(getattr(sec, k)) for k in ("E", "G", "A", "Iy", "Iz", "J", "density")}
    # one BeamReference per element, batched (its annotations are those of one element)
    ref = jax.vmap(lambda length, offset: beam.BeamReference(length=length, q_offset=offset))(
        jnp.asarray(L0), jnp.asarray(q_offset))
    secs = cj.BeamSection(**{k: jnp.full((n,), v) for k, v in values.items()})
    f_jax = np.asarray(jax.jit(jax.vmap(beam.internal_force))(jnp.asarray(x), jnp.asarray(q), ref, secs))
    f_np = bn.internal_force(x, q, q_offset, L0, values, chunk=16)  # several chunks and a partial one
    rel = np.max(np.abs(f_np - f_jax), axis=1) / np.max(np.abs(f_jax), axis=1)
    assert rel.max() < 1e-10
    # the force of the tangent routine is the same force
    f_np2, K_np = bn.crf_force_and_tangent(x[:5], q[:5], q_offset[:5], L0[:5], values)
    np.testing.assert_array_equal(f_np2, f_np[:5])
    assert K_np.shape == (5, 12, 12)
