"""float32 end to end (Scene.build(dtype=jnp.float32)): statics on canonical scenes and a short HHT run, compared
with float64. Tolerances default to the dtype's round-off (statics.default_tolerances)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import scenes


@pytest.mark.parametrize(
    "name, make, steps, bound",
    [
        pytest.param("end moment, 1 turn", lambda: scenes.cantilever_end_moment(10, turns=1.0), 8, 1e-5,
                     marks=pytest.mark.slow),  # CI time (2026-12-22)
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


@pytest.mark.slow  # CI time (2026-12-15: 67-73 s in a clean CI run of 28 min); see tests/conftest.py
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


def test_float32_ill_conditioned_chain_is_flagged_and_tiny_loads_still_converge():
    """Where float32 breaks down (measured 2026-12-14): a 10 m cantilever of 400 elements (condition number of its
    float64 tangent 1.05e11) used to report success after 1 iteration with the tip at 0.24 % of PL^3/3EI (the
    float32 corrections are nearly zero and the round-off clause of the convergence test accepted them). Each
    level reached below float64 is now checked by one float64 Newton correction: this solve fails with
    ``precision_insufficient`` and keeps the last good state (the reference). The same model under a load 1e-8
    times smaller, which float32 cannot even represent as a displacement, still converges (its exact correction is
    below increment_tol). 200 elements (condition number 6.6e9) converge to 7e-5 of the tip (measured)."""
    model = scenes.cantilever_tip_load(n=400).build(dtype=jnp.float32)
    res = cj.solve_static(model, steps=1, tangent=cj.CRFTangent(), throw=False)
    assert not bool(res.success)
    assert res.status == cj.RESULTS.precision_insufficient
    assert "float64" in res.message
    assert float(res.load_factor) == 0.0 and not bool(res.converged[0])
    np.testing.assert_array_equal(np.asarray(res.x), np.asarray(model.x0))
    assert np.all(np.isfinite(np.asarray(res.x)))
    with pytest.raises(cj.SolverError, match="working precision"):
        cj.solve_static(model, steps=1, tangent=cj.CRFTangent())
    tiny = eqx.tree_at(lambda m: m.force, model, model.force * 1e-8)
    res_tiny = cj.solve_static(tiny, steps=1, tangent=cj.CRFTangent(), throw=False)
    assert bool(res_tiny.success), res_tiny.message
    assert np.all(np.isfinite(np.asarray(res_tiny.x)))


@pytest.mark.slow  # CI time (2026-12-22): a clean CI run took 34 min; the statics float64 check stays
def test_float32_arc_length_rejects_a_state_that_float64_does_not_confirm(monkeypatch):
    """The same float64 check guards each arc-length step. The 400-element chain does not reach it (its float32
    corrector fails to converge, an honest newton_failed), so the check is made to disagree: its float64 copy of
    the model carries twice the load, so no float32 step is the float64 equilibrium. The first step is refused with
    precision_insufficient, the path stops there and keeps the reference state; the unpatched solve takes its
    steps."""
    from corojax import statics  # noqa: PLC0415

    model = scenes.cantilever_tip_load(n=3).build(dtype=jnp.float32)
    good = cj.arc_length(model, 1e-3, max_steps=2, tangent=cj.CRFTangent(), throw=False)
    assert bool(good.success) and int(good.n_steps) == 2
    real = statics._precision_check_model
    monkeypatch.setattr(statics, "_precision_check_model",
                        lambda m: eqx.tree_at(lambda m: m.force, real(m), 2.0 * real(m).force))
    jax.clear_caches()  # trace again with the patched check
    try:
        bad = cj.arc_length(model, 1e-3, max_steps=2, tangent=cj.CRFTangent(), throw=False)
    finally:
        jax.clear_caches()  # no later test may find the patched program
    assert bad.status == cj.RESULTS.precision_insufficient and int(bad.n_steps) == 0
    np.testing.assert_array_equal(np.asarray(bad.x[-1]), np.asarray(model.x0))
    np.testing.assert_array_equal(np.asarray(bad.load_factor), 0.0)
