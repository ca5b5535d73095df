"""Staged static analysis: ``cj.with_preload(model, base, result)`` holds ``base``'s loads constant and starts the
next solve from ``result``'s equilibrium. Checked against one-stage solves of the summed loads (conservative loads:
the same equilibrium), against superposition under linear kinematics (a settlement after the self-weight),
derivatives against central differences, vmap, arc-length continuation and linear buckling from a preload, and
refusals."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError

import corojax as cj
from corojax import assembly, scenes

SEC = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.1, height=0.1, density=2000.0)
N = 6


def _cantilever(dead=0.0, follower=0.0, live=0.0, gravity=False):
    """Clamped 1 m cantilever along x: ``dead`` tip force along -z and dead moment about x, ``follower`` tip
    follower force along y (its weight with ``gravity``), ``live`` tip force along y and dead moment about z."""
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], n=N, section=SEC, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    if gravity:
        sc.add_gravity((0.0, 0.0, -9.81))
    sc.add_load(ids[-1], force=(0.0, 0.0, -dead), moment=(0.2 * dead, 0.0, 0.0))
    sc.add_follower_load(ids[-1], force=(0.0, follower, 0.0))
    sc.add_load(ids[-1], force=(0.0, live, 0.0), moment=(0.0, 0.0, 0.1 * live))
    return sc.build()


def test_stages_reach_the_equilibrium_of_the_summed_loads():
    """Self-weight, a dead force and moment and a follower force first, then a live force and moment on top, then a
    third stage: each stage ends where one solve of all loads so far ends (1e-12: the loads are conservative and
    the deflections moderate, one equilibrium), with the reactions of the summed loads; a stage without loads
    stays where it started; the tangent of the preloaded model (the preload's dead moment and follower force
    give it load stiffness) is the exact derivative of its residual."""
    dead, follower, live = 400.0, 150.0, 300.0
    base = _cantilever(dead, follower, gravity=True)
    r1 = cj.solve_static(base, steps=4)
    stage2 = cj.with_preload(_cantilever(live=live), base, r1)
    r2 = cj.solve_static(stage2, steps=4)
    once = _cantilever(dead, follower, live, gravity=True)
    r_once = cj.solve_static(once, steps=4)
    assert float(jnp.abs(r2.x[-1] - r1.x[-1]).max()) > 0.1  # the live load moves the tip by a lot
    np.testing.assert_allclose(r2.x, r_once.x, atol=1e-12)
    np.testing.assert_allclose(r2.q, r_once.q, atol=1e-12)
    # the exact tangent of the preloaded model at its equilibrium against jacfwd of its residual
    pattern = stage2.dofs.pattern()

    @jax.jit
    def tangents(model, x, q):  # the exact tangent, jacfwd of the residual, the tangent without the preload
        lam = jnp.asarray(1.0)
        K_values = assembly.tangent_values(model, x, q, lam, cj.ExactTangent())
        J = jax.jacfwd(lambda du: assembly.residual(model, *assembly.apply_increment(model, x, q, du), lam))(
            jnp.zeros(pattern.n))
        bare = eqx.tree_at(lambda m: m.preload, model, None)
        return K_values, J, assembly.tangent_values(bare, x, q, lam, cj.ExactTangent())

    K_values, J, K_bare = tangents(stage2, r2.x, r2.q)
    K = jnp.zeros((pattern.n, pattern.n)).at[pattern.rows, pattern.cols].add(K_values)
    assert float(jnp.abs(J - K).max()) < 1e-9 * float(jnp.abs(J).max())
    assert float(jnp.abs(K_bare - K_values).max()) > 10.0  # (without the preload's load stiffness they differ)
    R2, R_once = cj.reactions(stage2, r2.x, r2.q), cj.reactions(once, r_once.x, r_once.q)
    np.testing.assert_allclose(R2, R_once, atol=1e-9 * float(jnp.abs(R_once).max()))
    # stages chain: a third stage preloaded by the second (its own preload included) takes the live load off again
    r3 = cj.solve_static(cj.with_preload(_cantilever(live=-live), stage2, r2), steps=4)
    np.testing.assert_allclose(r3.x, r1.x, atol=1e-12)
    # a stage with no load of its own stays at its start (one iteration, the residual already converged)
    r_rest = cj.solve_static(cj.with_preload(_cantilever(), base, r1), steps=4)
    np.testing.assert_allclose(r_rest.x, r1.x, atol=1e-13)
    assert int(r_rest.iterations.max()) <= 1


def _two_spans(settlement=None, gravity=False):
    """Two 1 m spans along x on a pin and two rollers (z), the middle roller settled by ``settlement``."""
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], n=2 * N, section=SEC, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0], "x y z rx")
    sc.fix(ids[N], "y z", displacement=None if settlement is None else (0.0, 0.0, -settlement))
    sc.fix(ids[-1], "y z")
    if gravity:
        sc.add_gravity((0.0, 0.0, -9.81))
    return sc.build(kinematics="linear"), ids


def test_settlement_after_self_weight_superposes_under_linear_kinematics():
    """A two-span beam under its weight, then its middle support settles by d: under linear kinematics the staged
    displacements and reactions are the sums of those of the weight alone and of the settlement alone (to
    round-off); the settlement alone pulls the middle support by 6 E I d / L^3 (a point load at midspan of 2 L)."""
    d = 1e-3
    weight, ids = _two_spans(gravity=True)
    r_weight = cj.solve_static(weight, steps=1)
    settled, _ = _two_spans(settlement=d)
    r_settled = cj.solve_static(settled, steps=1)
    staged = cj.with_preload(settled, weight, r_weight)
    r = cj.solve_static(staged, steps=1)
    x0 = weight.x0
    np.testing.assert_allclose(r.x - x0, (r_weight.x - x0) + (r_settled.x - x0), atol=1e-12)
    assert float(jnp.abs(r.x[ids[N], 2] - r_weight.x[ids[N], 2] + d)) < 1e-14
    R = np.asarray(cj.reactions(staged, r.x, r.q))
    R_sum = np.asarray(cj.reactions(weight, r_weight.x, r_weight.q) + cj.reactions(settled, r_settled.x, r_settled.q))
    np.testing.assert_allclose(R, R_sum, atol=1e-9 * np.abs(R_sum).max())
    EI = float(SEC.E * SEC.Iy)
    R_weight = np.asarray(cj.reactions(weight, r_weight.x, r_weight.q))
    np.testing.assert_allclose(R[ids[N], 2] - R_weight[ids[N], 2], -6 * EI * d, rtol=1e-8)


def _staged_tip(dead, live=300.0):
    base = _cantilever(dead)
    r1 = cj.solve_static(base, steps=4, throw=False)
    r2 = cj.solve_static(cj.with_preload(_cantilever(live=live), base, r1), steps=4, throw=False)
    return r2.x[-1]


@pytest.mark.slow  # CI time: two compiled programs of their own (the three-stage test's grad stays)
def test_derivative_through_the_stages_matches_central_differences():
    """``jit(grad)`` of the staged tip deflection with respect to the preload's magnitude (through ``base``'s
    loads, the first solve and ``with_preload``) against central differences from one vmapped solve; under
    ``jit(vmap)`` the staged solves equal the one-by-one ones."""
    dead, h = 400.0, 1e-3
    g = float(jax.jit(jax.grad(lambda P: _staged_tip(P)[2]))(dead))
    tips = np.asarray(jax.jit(jax.vmap(_staged_tip))(jnp.array([dead - h, dead + h, dead])))
    fd = (tips[1] - tips[0]) / (2 * h)
    assert abs(fd[2]) > 1e-4
    np.testing.assert_allclose(g, fd[2], rtol=1e-6)
    np.testing.assert_allclose(tips[2], _staged_tip(dead), atol=1e-13)


def test_refusals():
    base = _cantilever(400.0)
    r1 = cj.solve_static(base, steps=4)
    live = _cantilever(live=100.0)
    with pytest.raises(ValueError, match="topology"):
        cj.with_preload(_two_spans()[0], base, r1)
    failed = eqx.tree_at(lambda r: r.status, r1, cj.RESULTS.newton_failed)
    with pytest.raises(ValueError, match="did not converge"):
        cj.with_preload(live, base, failed)
    with pytest.raises((ValueError, TypeCheckError), match="result"):
        cj.with_preload(live, base, (r1.x, r1.q))
    batched = jax.tree.map(lambda a: jnp.stack([a, a]), r1)
    with pytest.raises(ValueError, match="batched"):
        cj.with_preload(live, base, batched)
    staged = cj.with_preload(live, base, r1)
    with pytest.raises(ValueError, match="already carries a preload"):
        cj.with_preload(staged, base, r1)
    for call in (lambda: cj.linear_buckling(staged, k=1), lambda: cj.modes(staged, k=1),  # (a follower preload)
                 lambda: cj.simulate(staged, t_end=0.01, dt=0.01, integrator=cj.Midpoint())):
        with pytest.raises(ValueError, match="preload"):
            call()
    # non-finite preload values (traced ones Scene.build could not check) make the solve report invalid_model
    assert not bool(cj.validation.invalid_values(staged))
    for field in (lambda m: m.preload.force, lambda m: m.preload.x):
        bad = eqx.tree_at(field, staged, field(staged).at[-1, 2].set(jnp.nan))
        assert bool(cj.validation.invalid_values(bad))


def test_arc_length_from_a_preload_follows_the_path_of_the_summed_loads():
    """Williams' toggle frame preloaded at 0.2 of its reference load (below the limit point, 0.347), then followed
    by arc length in the same load: every point of the path is an equilibrium of the unstaged frame at load factor
    ``0.2 + lam`` (1e-7 of the load), the path starts at the preload (``lam`` near 0) and passes the limit point
    at the unstaged frame's limit load, then snaps through."""
    plain = scenes.toggle_frame(10, load=100.0).build()
    base = scenes.toggle_frame(10, load=20.0).build()
    staged = cj.with_preload(plain, base, cj.solve_static(base, steps=2))
    path = cj.arc_length(staged, ds=0.05, max_steps=10)
    assert bool(path.success) and int(path.n_steps) == 10
    lam = np.asarray(path.load_factor)
    norms = jax.jit(jax.vmap(lambda x, q, s: jnp.linalg.norm(assembly.residual(plain, x, q, s + 0.2))))(
        path.x, path.q, path.load_factor
    )
    f_ref = float(jnp.linalg.norm(assembly.load_direction(plain, plain.q0)))
    assert np.all(np.asarray(norms) <= 1e-7 * f_ref), np.asarray(norms)
    assert 0.0 < lam[0] < 0.1
    falls = np.flatnonzero(np.diff(lam) < 0.0)
    assert falls.size, lam
    k_max = int(falls[0])  # the limit point: the first local maximum of the load factor
    assert k_max > 0 and lam[-1] > lam[k_max]  # the load rises, falls (snap-through), then rises again
    # the plain path's largest sample before its snap-through is 0.3468 (tests/test_statics.py, 14 steps of 0.05);
    # this path samples it at 0.3492
    assert 0.3468 <= 0.2 + lam[k_max] < 0.352


_COLUMN_SECTION = cj.BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.02, height=0.03)


def _preloaded_critical(c):
    """Critical factors and modes (2) of a 6-element column's axial load on top of ``c`` times that load."""
    column = scenes.euler_column(6, imperfection=0.0, section=_COLUMN_SECTION).build()
    dead = eqx.tree_at(lambda m: m.force, column, c * column.force)
    b = cj.linear_buckling(cj.with_preload(column, dead, cj.solve_static(dead, steps=2, throw=False)), k=2)
    return b.load_factor, b.shapes


def test_linear_buckling_about_a_preload():
    """A column (6 elements, two distinct bending stiffnesses) under 0.4 of its axial load as a preload, the same
    load on top: its critical load factors are those of the column alone minus 0.4, to the column's axial
    shortening under the preload (measured 4e-5 and 1.2e-4), the buckling modes the same; central differences in
    the preload's magnitude give -1 to the same order (one vmapped program)."""
    alone = cj.linear_buckling(scenes.euler_column(6, imperfection=0.0, section=_COLUMN_SECTION).build(), k=2)
    h = 1e-4
    lam, shapes = jax.jit(jax.vmap(_preloaded_critical))(jnp.array([0.4, 0.4 - h, 0.4 + h]))
    assert float(alone.load_factor[1] / alone.load_factor[0]) > 2.0  # distinct modes
    np.testing.assert_allclose(lam[0], alone.load_factor - 0.4, atol=2e-4)
    np.testing.assert_allclose(shapes[0], alone.shapes, atol=1e-6)
    np.testing.assert_allclose((lam[2] - lam[1]) / (2 * h), -1.0, atol=5e-4)


@pytest.mark.slow  # CI time: a ~65 s compile of the jvp through the first solve and the eigenproblem
def test_linear_buckling_about_a_preload_derivative():
    """The forward-mode derivative of the preloaded column's critical factors with respect to the preload's
    magnitude (through the preload's state: the first solve's implicit derivative, then the tangent and the
    eigenproblem) matches central differences (measured: -1.0000172 and -1.0002170, both ways)."""

    def with_derivative(c):
        (lam, _), (dlam, _) = jax.jvp(_preloaded_critical, (c,), (jnp.ones_like(c),))
        return lam, dlam

    h = 1e-4
    lam, dlam = jax.jit(jax.vmap(with_derivative))(jnp.array([0.4, 0.4 - h, 0.4 + h]))
    np.testing.assert_allclose(dlam[0], (lam[2] - lam[1]) / (2 * h), rtol=1e-6)

def test_three_stages_weight_settlement_live_load_superpose_under_linear_kinematics():
    """Weight, then a settlement of the middle support, then a live point load at midspan of the first span, as
    three chained stages (the settled stage is the base of the third): under linear kinematics the final
    displacements and reactions are the sums of the three stages alone (to round-off), the settled support stays
    settled in the third stage; ``jax.grad`` of the final midspan deflection with respect to the settlement (a
    value of the second stage, reaching the third through its state) matches central differences."""
    d, P = 1e-3, 5.0
    weight, ids = _two_spans(gravity=True)
    r_weight = cj.solve_static(weight, steps=1)

    def loaded():
        sc = cj.Scene()
        sc_ids = sc.add_beam_line([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], n=2 * N, section=SEC, up=(0.0, 0.0, 1.0))
        sc.fix(sc_ids[0], "x y z rx")
        sc.fix(sc_ids[N], "y z")
        sc.fix(sc_ids[-1], "y z")
        sc.add_load(sc_ids[N // 2], force=(0.0, 0.0, -P))
        return sc.build(kinematics="linear")

    def final(settlement):
        settled = _two_spans(settlement=settlement)[0]
        stage2 = cj.with_preload(settled, weight, r_weight)
        r2 = cj.solve_static(stage2, steps=1, throw=False)
        stage3 = cj.with_preload(loaded(), stage2, r2)
        r3 = cj.solve_static(stage3, steps=1, throw=False)
        return r3.x, cj.reactions(stage3, r3.x, r3.q)

    x3, R3 = final(d)
    alone = [(weight, r_weight)]
    for m in (_two_spans(settlement=d)[0], loaded()):
        alone.append((m, cj.solve_static(m, steps=1)))
    x0 = weight.x0
    np.testing.assert_allclose(x3 - x0, sum(r.x - x0 for _, r in alone), atol=1e-12)
    R_sum = sum(cj.reactions(m, r.x, r.q) for m, r in alone)
    np.testing.assert_allclose(R3, R_sum, atol=1e-9 * float(jnp.abs(R_sum).max()))
    np.testing.assert_allclose(x3[ids[N], 2], -d, atol=1e-15)
    mid = N // 2
    g = float(jax.jit(jax.grad(lambda s: final(s)[0][mid, 2]))(d))
    h = 1e-5
    xs = jax.jit(jax.vmap(lambda s: final(s)[0][mid, 2]))(jnp.array([d - h, d + h]))
    np.testing.assert_allclose(g, float(xs[1] - xs[0]) / (2 * h), rtol=1e-6)
    assert abs(g) > 0.1  # the settlement pulls the span down
