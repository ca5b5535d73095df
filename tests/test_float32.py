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


@pytest.mark.xfail(strict=True, reason=(
    "measured 2026-12-14: where float32 breaks down. A 10 m cantilever of 400 elements (condition number of its "
    "float64 tangent 1.05e11) reports success after 1 iteration with the tip at 0.24 % of PL^3/3EI: the Newton "
    "correction from the float32 tangent is nearly zero and the round-off clause of the convergence test accepts "
    "it (200 elements, condition number 6.6e9: 7e-5 from the closed form). Open defect of issue 8: such a solve "
    "must fail with a status."))
def test_float32_ill_conditioned_chain_is_either_right_or_flagged():
    model = scenes.cantilever_tip_load(n=400).build(dtype=jnp.float32)
    res = cj.solve_static(model, steps=1, tangent=cj.CRFTangent(), throw=False)
    EI = 1e7 / 12.0
    exact = 1e-4 * 3.0 * EI / 10.0**2 * 10.0**3 / (3.0 * EI)
    tip = float(model.x0[-1, 2] - res.x[-1, 2])
    assert (not bool(res.success)) or abs(tip / exact - 1.0) < 1e-2
