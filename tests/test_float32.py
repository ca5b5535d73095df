"""float32 end to end (Scene.build(dtype=jnp.float32)): statics on canonical scenes and a short HHT run, compared
with float64. Tolerances default to the dtype's round-off (statics.default_tolerances)."""

import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import scenes


@pytest.mark.parametrize(
    "name, make, steps, bound",
    [
        ("end moment, 1 turn", lambda: scenes.cantilever_end_moment(10, turns=1.0), 8, 1e-5),
        ("45-degree bend", lambda: scenes.bend_45(8), 4, 1e-5),
    ],
)
def test_float32_statics_matches_float64(name, make, steps, bound):
    r64 = cj.solve_static(make().build(), steps=steps)
    m32 = make().build(dtype=jnp.float32)
    r32 = cj.solve_static(m32, steps=steps)
    assert r32.x.dtype == jnp.float32 and r32.q.dtype == jnp.float32
    L = float(m32.length_scale)
    err = float(np.max(np.abs(np.asarray(r32.x, np.float64) - np.asarray(r64.x)))) / L
    print(f"\nfloat32 {name}: max node position error vs float64 {err:.1e} L, iterations "
          f"{np.asarray(r32.iterations).tolist()} (float64 {np.asarray(r64.iterations).tolist()})")
    assert err < bound


def test_float32_hht_short_run_matches_float64():
    make = lambda: scenes.cantilever_free_vibration(4)  # noqa: E731
    kw = dict(t_end=2e-3, dt=2.5e-4, integrator=cj.HHT(alpha=-0.1), mass=cj.LumpedMass())
    t64 = cj.simulate(make().build(), **kw)
    t32 = cj.simulate(make().build(dtype=jnp.float32), **kw)
    assert t32.x.dtype == jnp.float32
    amplitude = float(np.max(np.abs(np.asarray(t64.x[:, -1, 1]))))
    err = float(np.max(np.abs(np.asarray(t32.x[:, -1, 1], np.float64) - np.asarray(t64.x[:, -1, 1])))) / amplitude
    print(f"\nfloat32 HHT, 8 steps: tip deflection error vs float64 {err:.1e} of the amplitude {amplitude:.2e}")
    assert err < 1e-2
