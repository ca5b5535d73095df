"""Progress meters: the compiled load loop reports its levels to the host; results are unchanged; a disabled meter
compiles no callback."""

import functools

import jax
import numpy as np
import pytest

import corojax as cj
from corojax import statics


@pytest.fixture(scope="module")
def model():
    return cj.scenes.cantilever_tip_load(2).build()


def test_text_meter_reports_every_level_and_changes_nothing(model, capsys):
    plain = cj.solve_static(model, steps=4)
    shown = cj.solve_static(model, steps=4, progress_meter=cj.TextProgressMeter(minimum_increase=0.0))
    err = capsys.readouterr().err
    percents = [float(p.split(":")[-1].strip(" %")) for p in err.strip().split("\r") if p]
    assert percents == [25.0, 50.0, 75.0, 100.0]
    assert err.endswith("\n")
    np.testing.assert_array_equal(np.asarray(shown.x), np.asarray(plain.x))


def test_meter_under_vmap_shows_the_least_advanced_item(model, capsys):
    import equinox as eqx

    def tip(scale):
        m = eqx.tree_at(lambda mm: mm.force, model, model.force * scale)
        return cj.solve_static(m, steps=2, throw=False, progress_meter=cj.TextProgressMeter(minimum_increase=0.0)).x[-1]

    out = jax.vmap(tip)(jax.numpy.asarray([0.5, 1.0]))
    assert out.shape == (2, 3)
    err = capsys.readouterr().err
    assert "100.0%" in err


def test_disabled_meter_compiles_no_callback(model):
    def jaxpr(meter):
        fn = functools.partial(statics._solve_static, steps=2, tangent=cj.CRFTangent(), linear_solver=cj.Dense(),
                               tol=1e-8, increment_tol=1e-6, max_iterations=5, max_cutbacks=1, line_search_steps=0,
                               progress_meter=meter, second_order=False)
        return str(jax.make_jaxpr(fn)(model))

    assert "callback" not in jaxpr(cj.NoProgressMeter())
    assert "callback" in jaxpr(cj.TextProgressMeter())


def test_bad_meter_is_refused(model):
    # ValueError from solve_static; under the test suite's jaxtyping hook the annotation check fires first
    with pytest.raises((ValueError, TypeError), match="progress_meter"):
        cj.solve_static(model, progress_meter="tqdm")


def test_simulate_meter_is_checked():
    import diffrax

    pendulum = cj.scenes.flexible_pendulum(n=2).build()
    with pytest.raises((ValueError, TypeError), match="progress_meter"):
        cj.simulate(pendulum, 0.1, 0.01, progress_meter="text")
    with pytest.raises(ValueError, match="diffrax's meter"):
        cj.simulate(pendulum, 0.1, 0.01, integrator=cj.Diffrax(diffrax.Tsit5()), progress_meter=cj.TextProgressMeter())
