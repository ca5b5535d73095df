"""Banded (band LU without pivoting): agreement with Dense on random banded matrices and a real tangent, refusal of
non-banded patterns, zero pivots flagged as NaN, jit / vmap / grad / jvp composition (as tests/test_linalg.py
does for Dense and SparseDirect)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import linalg as la

from test_linalg import assemble, rel


def random_banded(n, lower, upper, seed=0, density=0.7, dominant=True):
    """Pattern, values and dense matrix of a random matrix with entries only in the band (``lower``, ``upper``
    reached: the outermost diagonals hold at least one entry)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    mask = (j - i >= -lower) & (j - i <= upper) & (rng.random((n, n)) < density)
    mask[lower, 0] = mask[0, upper] = True
    a = np.where(mask, rng.standard_normal((n, n)), 0.0)
    if dominant:
        a[np.diag_indices(n)] += np.sign(a.diagonal() + 1e-300) * (0.5 * np.abs(a).sum(axis=1) + 1.0)
    r, c = np.nonzero(mask | np.eye(n, dtype=bool))
    pattern, slots = la.SparsityPattern.from_entries(r, c, n)
    values = jax.ops.segment_sum(jnp.asarray(a[r, c]), jnp.asarray(slots), pattern.nnz)
    return pattern, values, a


BANDS = [(40, 3, 5), (40, 5, 0), (40, 0, 7), (40, 0, 0), (48, 11, 11), (7, 1, 2), (300, 11, 11)]


@pytest.mark.parametrize("n,lower,upper", BANDS)
def test_random_banded_matches_dense(n, lower, upper):
    pattern, values, a = random_banded(n, lower, upper, seed=n + lower)
    S = la.Banded()
    state = S.init(pattern)
    assert (state.lower, state.upper) == (lower, upper)
    b = jnp.asarray(np.random.default_rng(1).standard_normal(n))
    x = jax.jit(S.solve)(state, values, b)
    xt = jax.jit(S.solve_transpose)(state, values, b)
    assert rel(x, la.Dense().solve(pattern, values, b)) < 1e-12
    assert rel(xt, la.Dense().solve_transpose(pattern, values, b)) < 1e-12
    assert rel(x, np.linalg.solve(a, np.asarray(b))) < 1e-12
    if (n, lower, upper) == (48, 11, 11):  # the batch-last vmap rule (custom_vmap) against per-item solves
        V = jnp.stack([values * (1.0 + 0.1 * k) for k in range(3)])
        B = jnp.stack([b * (k + 1.0) for k in range(3)])
        xv = jax.jit(jax.vmap(S.solve, (None, 0, 0)))(state, V, B)
        for k in range(3):
            assert rel(xv[k], jax.jit(S.solve)(state, V[k], B[k])) < 1e-12


@pytest.mark.parametrize("nonsym", [False, True], ids=["spd", "nonsym"])
def test_beam_chain_matches_dense_and_numpy(nonsym):
    pattern, values, dense = assemble(600, nonsym=nonsym)
    state = la.Banded().init(pattern)
    assert (state.lower, state.upper) == (11, 11)
    b = jnp.asarray(np.random.default_rng(2).standard_normal(600))
    x = la.Banded().solve(state, values, b)
    assert rel(x, np.linalg.solve(dense, np.asarray(b))) < 1e-10
    assert rel(x, la.Dense().solve(pattern, values, b)) < 1e-10
    assert rel(la.Banded().solve_transpose(state, values, b), np.linalg.solve(dense.T, np.asarray(b))) < 1e-10


@pytest.mark.slow
def test_real_tangent_of_bend_45_matches_dense():
    model = cj.scenes.bend_45(n=8, load=600.0).build()
    res = cj.solve_static(model, steps=2, tangent=cj.CRFTangent())
    r, values = cj.assembly.residual_and_tangent(model, res.x, res.q, jnp.asarray(0.5), cj.CRFTangent())
    pattern = model.dofs.pattern()
    b = r + 1.0
    A = np.asarray(la.to_dense(pattern, values))
    # cond(A) ~ 1e6: two LUs (pivoted or not) may differ by ~eps cond = 2e-10; measured 4e-12. Both have backward
    # errors at rounding level, which is what the comparison can ask for
    for method in ("solve", "solve_transpose"):
        M = A.T if method == "solve_transpose" else A
        x = getattr(la.Banded(), method)(la.Banded().init(pattern), values, b)
        xd = getattr(la.Dense(), method)(pattern, values, b)
        assert rel(x, xd) < 1e-10
        backward = lambda y: np.abs(M @ np.asarray(y) - np.asarray(b)).max() / (np.abs(M).max() * np.abs(y).max())  # noqa: E731,B023
        assert backward(x) < 1e-15 and backward(x) < 10 * backward(xd) + 1e-16


@pytest.mark.slow
def test_solve_static_with_banded_matches_dense():
    model = cj.scenes.bend_45(n=8, load=600.0).build()
    res_d = cj.solve_static(model, steps=4, tangent=cj.CRFTangent(), linear_solver=la.Dense())
    res_b = cj.solve_static(model, steps=4, tangent=cj.CRFTangent(), linear_solver=la.Banded())
    assert bool(res_b.success)
    np.testing.assert_array_equal(np.asarray(res_b.iterations), np.asarray(res_d.iterations))
    assert rel(res_b.x, res_d.x) < 1e-12
    # gradients by implicit differentiation use the same solver (transposed solve)
    g = {name: jax.grad(lambda m, S=S: cj.solve_static(m, steps=4, tangent=cj.CRFTangent(), linear_solver=S).x[-1, 2])(model)
         for name, S in (("dense", la.Dense()), ("banded", la.Banded()))}
    assert rel(g["banded"].beams.section.E, g["dense"].beams.section.E) < 1e-10


def test_non_banded_patterns_are_refused():
    with pytest.raises(ValueError, match="not banded"):
        la.Banded().init(assemble(12)[0])  # one beam element: a full 12 x 12 block
    pattern, _, _ = random_banded(20, 10, 2)
    with pytest.raises(ValueError, match="not banded.*lower bandwidth 10"):
        la.Banded().init(pattern)
    n = 30  # a chain closed into a ring: corner entries
    r = np.concatenate([np.arange(n), np.arange(n), (np.arange(n) + 1) % n])
    c = np.concatenate([np.arange(n), (np.arange(n) + 1) % n, np.arange(n)])
    with pytest.raises(ValueError, match="not banded"):
        la.Banded().init(la.SparsityPattern.from_entries(r, c, n)[0])
    with pytest.raises(ValueError, match="concrete"):
        jax.jit(lambda p: la.Banded().init(p).lower)(assemble(60)[0])


def test_state_of_another_pattern_is_refused():
    narrow, _, _ = random_banded(40, 1, 1)
    wide, values_wide, _ = random_banded(40, 3, 3)
    state = la.Banded().init(narrow)
    with pytest.raises(ValueError, match="outside the band"):
        la.Banded().solve(eqx.tree_at(lambda s: s.pattern, state, wide), values_wide, jnp.ones(40))


@pytest.mark.slow
def test_traced_pattern_inside_jit():
    pattern, values, a = random_banded(40, 3, 5)
    state = la.Banded().init(pattern)
    b = jnp.ones(40)
    x = jax.jit(lambda st, v, bb: la.Banded().solve(st, v, bb))(state, values, b)  # pattern leaves traced
    assert rel(x, np.linalg.solve(a, np.ones(40))) < 1e-12
    g = jax.jit(jax.grad(lambda st, v: la.Banded().solve_transpose(st, v, b).sum(), argnums=1))(state, values)
    gd = jax.grad(lambda v: la.Dense().solve_transpose(pattern, v, b).sum())(values)
    assert rel(g, gd) < 1e-10


@pytest.mark.parametrize("transpose", [False, True], ids=["solve", "transpose"])
def test_grad_and_jvp_match_dense(transpose):
    pattern, values, _ = random_banded(60, 4, 6, seed=3)
    state = la.Banded().init(pattern)
    rng = np.random.default_rng(4)
    b, w = jnp.asarray(rng.standard_normal(60)), jnp.asarray(rng.standard_normal(60))
    method = "solve_transpose" if transpose else "solve"

    def loss(S, st, v, bb):
        return jnp.dot(w, getattr(S, method)(st, v, bb))

    gv, gb = jax.jit(jax.grad(lambda v, bb: loss(la.Banded(), state, v, bb), argnums=(0, 1)))(values, b)
    gvd, gbd = jax.grad(lambda v, bb: loss(la.Dense(), pattern, v, bb), argnums=(0, 1))(values, b)
    assert rel(gv, gvd) < 1e-12 and rel(gb, gbd) < 1e-12
    dv = jnp.asarray(rng.standard_normal(pattern.nnz)) * jnp.abs(values)
    db = jnp.asarray(rng.standard_normal(60))
    _, dx = jax.jvp(lambda v, bb: getattr(la.Banded(), method)(state, v, bb), (values, b), (dv, db))
    _, dxd = jax.jvp(lambda v, bb: getattr(la.Dense(), method)(pattern, v, bb), (values, b), (dv, db))
    assert rel(dx, dxd) < 1e-12
    jf = jax.jacfwd(lambda bb: la.Banded().solve(state, values, bb))(b)
    jr = jax.jacrev(lambda bb: la.Banded().solve(state, values, bb))(b)
    assert rel(jf, np.linalg.inv(np.asarray(la.to_dense(pattern, values)))) < 1e-12 and rel(jr, jf) < 1e-12


@pytest.mark.slow
def test_vmap_matches_a_python_loop():
    pattern, values, _ = random_banded(48, 11, 11, seed=5)
    S = la.Banded()
    state = S.init(pattern)
    rng = np.random.default_rng(6)
    V = jnp.stack([values * (1.0 + 0.1 * k) + 0.01 * k * jnp.abs(values) for k in range(4)])
    B = jnp.asarray(rng.standard_normal((4, 48)))
    b, w = B[0], B[1]
    loop = lambda f, *a: np.stack([f(*(x[k] for x in a)) for k in range(4)])  # noqa: E731
    assert rel(jax.jit(jax.vmap(S.solve, (None, 0, None)))(state, V, b), loop(lambda v: S.solve(state, v, b), V)) < 1e-12
    assert rel(jax.jit(jax.vmap(S.solve, (None, None, 0)))(state, values, B),
               loop(lambda bb: S.solve(state, values, bb), B)) < 1e-12
    assert rel(jax.vmap(S.solve, (None, 0, 0))(state, V, B), loop(lambda v, bb: S.solve(state, v, bb), V, B)) < 1e-12
    assert rel(jax.vmap(S.solve_transpose, (None, 0, 0))(state, V, B),
               loop(lambda v, bb: S.solve_transpose(state, v, bb), V, B)) < 1e-12
    # vmap of vmap, vmap of grad vs grad of vmap
    xvv = jax.vmap(jax.vmap(S.solve, (None, 0, None)), (None, None, 0))(state, V, B)
    assert rel(xvv[2, 1], S.solve(state, V[1], B[2])) < 1e-12
    g = jax.grad(lambda v: jnp.dot(w, S.solve(state, v, b)))
    assert rel(jax.vmap(g)(V), loop(g, V)) < 1e-12
    gv = jax.grad(lambda V: jnp.sum(jax.vmap(lambda v: jnp.dot(w, S.solve(state, v, b)))(V)))(V)
    assert rel(gv, jax.vmap(g)(V)) < 1e-12


@pytest.mark.slow
def test_jit_traces_once_and_works_in_a_checkpointed_scan():
    pattern, values, _ = random_banded(60, 5, 5, seed=7)
    b = jnp.ones(60)
    S = la.Banded()

    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def f(st, v):
        return S.solve(st, v, b)

    x1 = f(S.init(pattern), values)
    assert rel(f(S.init(pattern), 2.0 * values), 0.5 * x1) < 1e-12

    def loss(solver, st, v):
        def step(x, _):
            x = jax.checkpoint(lambda x: solver.solve(st, v, b + 1e-3 * x))(x)
            return x, x[0]

        return jax.lax.scan(step, jnp.zeros_like(b), None, length=3)[1].sum()

    assert rel(jax.jit(jax.grad(lambda v: loss(S, S.init(pattern), v)))(values),
               jax.grad(lambda v: loss(la.Dense(), pattern, v))(values)) < 1e-10


@pytest.mark.slow  # CI time (2026-12-22): a clean CI run took 34 min; Dense's singular test stays
def test_zero_pivots_and_singular_matrices_give_nan():
    pattern, values, _ = assemble(60)
    S = la.Banded()
    state = S.init(pattern)
    b = jnp.ones(60)
    # one compiled program per direction for the five same-shape cases (eager calls compiled each one: ~55 s)
    solve, solve_transpose = eqx.filter_jit(S.solve), eqx.filter_jit(S.solve_transpose)
    cases = {
        "zero row and column": jnp.where((pattern.rows == 5) | (pattern.cols == 5), 0.0, values),
        "all zero": jnp.zeros_like(values),
        "NaN entry": values.at[3].set(jnp.nan),
        "free-free axis-aligned chain": assemble(60, shift=0.0, rotate=False)[1],
        "free-free rotated chain": assemble(60, shift=0.0)[1],
    }
    for name, v in cases.items():
        assert not bool(jnp.all(jnp.isfinite(solve(state, v, b)))), name
        assert not bool(jnp.all(jnp.isfinite(solve_transpose(state, v, b)))), name
    # a regular matrix that needs row exchanges (zero first pivot): no pivoting, so NaN, never garbage
    n = 40
    a = 4.0 * np.eye(n) + np.eye(n, k=1) + np.eye(n, k=-1)
    a[0, 0] = 0.0
    r, c = np.nonzero(a)
    tri, slots = la.SparsityPattern.from_entries(r, c, n)
    to_values = lambda m: jax.ops.segment_sum(jnp.asarray(m[r, c]), jnp.asarray(slots), tri.nnz)  # noqa: E731
    st = la.Banded().init(tri)
    assert abs(np.linalg.det(a)) > 1.0
    assert not bool(jnp.all(jnp.isfinite(la.Banded().solve(st, to_values(a), jnp.ones(n)))))
    # a tiny pivot with large growth: the residual check flags it; unchecked the result is non-finite or far off
    a[0, 0] = 1e-17
    assert not bool(jnp.all(jnp.isfinite(la.Banded().solve(st, to_values(a), jnp.ones(n)))))
    raw = np.asarray(la.Banded(singular_rtol=None).solve(st, to_values(a), jnp.ones(n)))
    assert not np.all(np.isfinite(raw)) or rel(raw, np.linalg.solve(a, np.ones(n))) > 1e-3
    # under vmap only the singular member is NaN
    V = jnp.stack([values, cases["zero row and column"], 2.0 * values])
    x = jax.vmap(S.solve, (None, 0, None))(state, V, b)
    np.testing.assert_array_equal(np.asarray(jnp.all(jnp.isfinite(x), axis=1)), [True, False, True])


def test_float32_and_bad_inputs():
    pattern, values, dense = assemble(60, nonsym=True)
    S = la.Banded()
    state = S.init(pattern)
    x32 = S.solve(state, values.astype(jnp.float32), jnp.ones(60, jnp.float32))
    assert x32.dtype == jnp.float32
    assert rel(x32, np.linalg.solve(dense, np.ones(60))) < 1e-3
    with pytest.raises(TypeError, match="same dtype"):
        S.solve(state, values.astype(jnp.float32), jnp.ones(60))
    with pytest.raises(ValueError, match="shape"):
        S.solve(state, values[:-1], jnp.ones(60))
    with pytest.raises(TypeError, match="init"):
        S.solve(pattern, values, jnp.ones(60))
    assert S.for_newton() is S
