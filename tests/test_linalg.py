"""Linear solvers: pattern assembly, agreement with numpy, AD (reverse and forward), vmap, jit, singular input."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from corojax import linalg as la

# ----------------------------------------------------------------------------------------------------------------
# Test matrices: a chain of 3D beam elements (6 dofs per node, 12x12 element blocks), as in a beam tangent
# ----------------------------------------------------------------------------------------------------------------


def _beam_local(L=1.0, E=1.0, G=0.4, A=1e-2, Iy=1e-5, Iz=2e-5, J=1.5e-5):
    K = np.zeros((12, 12))
    K[np.ix_([0, 6], [0, 6])] += E * A / L * np.array([[1, -1], [-1, 1]])
    K[np.ix_([3, 9], [3, 9])] += G * J / L * np.array([[1, -1], [-1, 1]])
    for EI, iv, ir, s in ((E * Iz, 1, 5, 1.0), (E * Iy, 2, 4, -1.0)):
        idx = [iv, ir, iv + 6, ir + 6]
        K[np.ix_(idx, idx)] += EI / L**3 * np.array(
            [[12, 6 * L * s, -12, 6 * L * s], [6 * L * s, 4 * L * L, -6 * L * s, 2 * L * L],
             [-12, -6 * L * s, 12, -6 * L * s], [6 * L * s, 2 * L * L, -6 * L * s, 4 * L * L]]
        )
    return K


def _rotation(rng):
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def beam_chain(n, nonsym=False, shift=1e-3, rotate=True, seed=0):
    """Repeated COO entries of an n-dof chain of beams (element e joins nodes e and e + 1), plus shift * I."""
    rng = np.random.default_rng(seed)
    Kl = _beam_local()
    rows, cols, vals = [], [], []
    for e in range(n // 6 - 1):
        T = np.kron(np.eye(4), _rotation(rng) if rotate else np.eye(3))
        Ke = T.T @ Kl @ T
        if nonsym:
            Ke = Ke + 0.05 * np.abs(Ke).max() * rng.standard_normal((12, 12))
        d = np.arange(6 * e, 6 * e + 12)
        r, c = np.meshgrid(d, d, indexing="ij")
        rows.append(r.ravel())
        cols.append(c.ravel())
        vals.append(Ke.ravel())
    d = np.arange(n)
    rows.append(d)
    cols.append(d)
    vals.append(np.full(n, shift * Kl.diagonal().mean()))
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def assemble(n, **kw):
    """Pattern, assembled values (jax) and the dense matrix (numpy) of a beam chain."""
    r, c, v = beam_chain(n, **kw)
    pattern, slots = la.SparsityPattern.from_entries(r, c, n)
    values = jax.ops.segment_sum(jnp.asarray(v), jnp.asarray(slots), pattern.nnz)
    dense = np.zeros((n, n))
    np.add.at(dense, (r, c), v)
    return pattern, values, dense


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max() / np.abs(b).max())


SOLVERS = {"Dense": la.Dense(), "SparseDirect": la.SparseDirect(), "AutoSolver": la.AutoSolver()}
solver_ids = list(SOLVERS)


@pytest.fixture(scope="module", params=[(12, False), (12, True), (600, False), (600, True)],
                ids=["12-spd", "12-nonsym", "600-spd", "600-nonsym"])
def system(request):
    n, nonsym = request.param
    pattern, values, dense = assemble(n, nonsym=nonsym)
    rng = np.random.default_rng(42)
    return pattern, values, dense, jnp.asarray(rng.standard_normal(n)), jnp.asarray(rng.standard_normal(n))


# ----------------------------------------------------------------------------------------------------------------
# Sparsity pattern
# ----------------------------------------------------------------------------------------------------------------


def test_from_entries_assembles_the_dense_scatter_add():
    rng = np.random.default_rng(0)
    n = 9
    rows = rng.integers(0, n, 200)  # many repeated (row, col) pairs
    cols = rng.integers(0, n, 200)
    vals = rng.standard_normal(200)
    pattern, slots = la.SparsityPattern.from_entries(rows, cols, n)
    assert slots.shape == rows.shape and np.issubdtype(slots.dtype, np.integer)
    pairs = np.stack([np.asarray(pattern.rows), np.asarray(pattern.cols)], axis=1)
    assert len({tuple(p) for p in pairs}) == pattern.nnz  # unique
    assert np.all(np.diff(np.asarray(pattern.cols) * n + np.asarray(pattern.rows)) > 0)  # CSC order
    assert {(i, i) for i in range(n)} <= {tuple(p) for p in pairs}  # diagonal always present
    values = jax.ops.segment_sum(jnp.asarray(vals), jnp.asarray(slots), pattern.nnz)
    expected = np.zeros((n, n))
    np.add.at(expected, (rows, cols), vals)
    np.testing.assert_allclose(np.asarray(la.to_dense(pattern, values)), expected, rtol=1e-14, atol=1e-14)
    x = rng.standard_normal(n)
    np.testing.assert_allclose(np.asarray(la.matvec(pattern, values, jnp.asarray(x))), expected @ x, rtol=1e-13)


def test_from_entries_rejects_bad_indices():
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        la.SparsityPattern.from_entries(np.array([0, 3]), np.array([0, 1]), 3)
    with pytest.raises(ValueError, match="1-D"):
        la.SparsityPattern.from_entries(np.array([0, 1]), np.array([0]), 3)
    with pytest.raises(TypeError, match="integer"):
        la.SparsityPattern.from_entries(np.array([0.0]), np.array([0.0]), 3)


# ----------------------------------------------------------------------------------------------------------------
# Agreement with numpy
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", solver_ids)
def test_solve_and_transpose_match_numpy(system, name):
    pattern, values, dense, b, _ = system
    S = SOLVERS[name]
    state = S.init(pattern)
    x = jax.jit(S.solve)(state, values, b)
    xt = jax.jit(S.solve_transpose)(state, values, b)
    assert x.shape == b.shape and x.dtype == jnp.float64
    assert rel(x, np.linalg.solve(dense, b)) < 1e-10
    assert rel(xt, np.linalg.solve(dense.T, b)) < 1e-10
    if not np.allclose(dense, dense.T):  # the transposed solve is a different one
        assert rel(xt, x) > 1e-3


def test_sparse_and_dense_agree(system):
    pattern, values, _, b, _ = system
    xs = la.SparseDirect().solve(la.SparseDirect().init(pattern), values, b)
    xd = la.Dense().solve(la.Dense().init(pattern), values, b)
    assert rel(xs, xd) < 1e-10
    ts = la.SparseDirect().solve_transpose(la.SparseDirect().init(pattern), values, b)
    td = la.Dense().solve_transpose(la.Dense().init(pattern), values, b)
    assert rel(ts, td) < 1e-10


def test_auto_solver_picks_by_size():
    small, *_ = assemble(12)
    big, *_ = assemble(600)
    auto = la.AutoSolver(threshold=100)
    assert isinstance(auto.init(small), la.SparsityPattern)  # Dense's state
    assert not isinstance(auto.init(big), la.SparsityPattern)  # SparseDirect's state
    assert isinstance(la.default_solver(), la.AutoSolver)


def test_refinement_keeps_the_accuracy_of_an_ill_conditioned_cantilever():
    # clamped slender cantilever (100 elements, r = 1 cm steel, cond ~ 2.5e9), transverse tip load
    ne, radius = 100, 1e-2
    area, inertia = np.pi * radius**2, np.pi * radius**4 / 4
    Kl = _beam_local(L=1.0 / ne, E=2e11, G=8e10, A=area, Iy=inertia, Iz=inertia, J=2 * inertia)
    d = 6 * np.arange(ne)[:, None] + np.arange(12)[None, :]
    r = np.repeat(d, 12, axis=1).ravel()
    c = np.tile(d, (1, 12)).ravel()
    v = np.tile(Kl.ravel(), ne)
    keep = (r >= 6) & (c >= 6)  # eliminate the clamped node
    n = 6 * ne
    pattern, slots = la.SparsityPattern.from_entries(r[keep] - 6, c[keep] - 6, n)
    values = jax.ops.segment_sum(jnp.asarray(v[keep]), jnp.asarray(slots), pattern.nnz)
    b = jnp.zeros(n).at[-4].set(1.0)
    dense = np.asarray(la.to_dense(pattern, values))
    x_ref = np.linalg.solve(dense, np.asarray(b))
    for _ in range(3):  # iterative refinement of the reference
        x_ref = x_ref + np.linalg.solve(dense, np.asarray(b) - dense @ x_ref)
    err = {refine: rel(la.SparseDirect(refine=refine).solve(la.SparseDirect().init(pattern), values, b), x_ref)
           for refine in (True, False)}
    err_dense = rel(la.Dense().solve(pattern, values, b), x_ref)
    assert err[True] < 1e-8
    assert err[True] < 5 * err_dense + 1e-12  # as accurate as LAPACK's dense LU
    assert err[False] > 3 * err[True]  # the (unrefined) diagonal shift is what costs accuracy


# ----------------------------------------------------------------------------------------------------------------
# Differentiation
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("transpose", [False, True], ids=["solve", "transpose"])
@pytest.mark.parametrize("name", solver_ids)
def test_grad_matches_finite_differences_and_dense_autodiff(system, name, transpose):
    pattern, values, dense, b, w = system
    S = SOLVERS[name]
    state = S.init(pattern)
    method = "solve_transpose" if transpose else "solve"

    def loss(solver, st, v, bb):
        return jnp.dot(w, getattr(solver, method)(st, v, bb))

    gv, gb = jax.jit(jax.grad(lambda v, bb: loss(S, state, v, bb), argnums=(0, 1)))(values, b)
    # closed form: x = A^-1 b, dL/db = A^-T w, dL/dA_ij = -lam_i x_j
    A = dense.T if transpose else dense
    x = np.linalg.solve(A, np.asarray(b))
    lam = np.linalg.solve(A.T, np.asarray(w))
    r, c = np.asarray(pattern.rows), np.asarray(pattern.cols)
    gv_exact = -(lam[c] * x[r]) if transpose else -(lam[r] * x[c])
    assert rel(gb, lam) < 1e-9
    assert rel(gv, gv_exact) < 1e-9
    # the dense solver's autodiff gradient
    gvd, gbd = jax.grad(lambda v, bb: loss(la.Dense(), pattern, v, bb), argnums=(0, 1))(values, b)
    assert rel(gv, gvd) < 1e-9 and rel(gb, gbd) < 1e-9
    # central finite differences along random directions
    rng = np.random.default_rng(7)
    dv = jnp.asarray(rng.standard_normal(pattern.nnz)) * jnp.abs(values)
    db = jnp.asarray(rng.standard_normal(pattern.n))
    eps = 1e-7  # relative perturbation of every entry; truncation error ~ (eps cond)^2, here <= 3e-6
    fd = (loss(S, state, values + eps * dv, b + eps * db) - loss(S, state, values - eps * dv, b - eps * db)) / (2 * eps)
    ad = jnp.dot(gv, dv) + jnp.dot(gb, db)
    np.testing.assert_allclose(float(ad), float(fd), rtol=1e-5)


@pytest.mark.parametrize("name", solver_ids)
def test_forward_mode_matches(system, name):
    pattern, values, dense, b, w = system
    S = SOLVERS[name]
    state = S.init(pattern)
    rng = np.random.default_rng(8)
    dv = jnp.asarray(rng.standard_normal(pattern.nnz)) * jnp.abs(values)
    db = jnp.asarray(rng.standard_normal(pattern.n))
    x, dx = jax.jit(lambda v, bb, tv, tb: jax.jvp(lambda v_, b_: S.solve(state, v_, b_), (v, bb), (tv, tb)))(
        values, b, dv, db)
    dA = np.asarray(la.to_dense(pattern, dv))
    x_np = np.linalg.solve(dense, np.asarray(b))
    assert rel(x, x_np) < 1e-10
    assert rel(dx, np.linalg.solve(dense, np.asarray(db) - dA @ x_np)) < 1e-9
    _, dxt = jax.jvp(lambda v_, b_: S.solve_transpose(state, v_, b_), (values, b), (dv, db))
    xt = np.linalg.solve(dense.T, np.asarray(b))
    assert rel(dxt, np.linalg.solve(dense.T, np.asarray(db) - dA.T @ xt)) < 1e-9
    # jacfwd and jacrev agree
    if pattern.n == 12:
        jf = jax.jacfwd(lambda bb: S.solve(state, values, bb))(b)
        jr = jax.jacrev(lambda bb: S.solve(state, values, bb))(b)
        assert rel(jf, np.linalg.inv(dense)) < 1e-10 and rel(jr, jf) < 1e-12


# ----------------------------------------------------------------------------------------------------------------
# vmap and jit
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", solver_ids)
def test_vmap_matches_a_python_loop(system, name):
    pattern, values, _, b, w = system
    S = SOLVERS[name]
    state = S.init(pattern)
    V = jnp.stack([values * (1.0 + 0.1 * k) + 0.01 * k * jnp.abs(values) for k in range(4)])
    B = jnp.stack([b * (k + 1.0) + w * k for k in range(4)])
    loop_v = np.stack([S.solve(state, V[k], b) for k in range(4)])
    loop_b = np.stack([S.solve(state, values, B[k]) for k in range(4)])
    loop_vb = np.stack([S.solve(state, V[k], B[k]) for k in range(4)])
    assert rel(loop_v[1], loop_v[0]) > 1e-3  # the batch members really differ
    assert rel(jax.jit(jax.vmap(S.solve, (None, 0, None)))(state, V, b), loop_v) < 1e-12
    assert rel(jax.jit(jax.vmap(S.solve, (None, None, 0)))(state, values, B), loop_b) < 1e-12
    assert rel(jax.jit(jax.vmap(S.solve, (None, 0, 0)))(state, V, B), loop_vb) < 1e-12
    loop_t = np.stack([S.solve_transpose(state, V[k], B[k]) for k in range(4)])
    assert rel(jax.vmap(S.solve_transpose, (None, 0, 0))(state, V, B), loop_t) < 1e-12
    # vmap of grad equals the loop of grads
    g = jax.grad(lambda v: jnp.dot(w, S.solve(state, v, b)))
    assert rel(jax.vmap(g)(V), np.stack([g(V[k]) for k in range(4)])) < 1e-12


@pytest.mark.parametrize("name", solver_ids)
def test_jit_traces_once_for_new_values(name):
    pattern, values, dense = assemble(600, nonsym=True)
    b = jnp.asarray(np.random.default_rng(0).standard_normal(600))
    S = SOLVERS[name]

    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def f(st, v, bb):
        return S.solve(st, v, bb), jax.grad(lambda v_: S.solve(st, v_, bb).sum())(v)

    state = S.init(pattern)
    x1, _ = f(state, values, b)
    x2, _ = f(state, 2.0 * values, b)
    assert rel(x1, np.linalg.solve(dense, b)) < 1e-10
    assert rel(x2, 0.5 * x1) < 1e-12
    x3, _ = f(S.init(pattern), 3.0 * values, b)  # a fresh state of the same pattern: no retrace either
    assert rel(x3, x1 / 3.0) < 1e-12


@pytest.mark.parametrize("name", solver_ids)
def test_init_inside_jit_with_a_traced_pattern(name):
    pattern, values, dense = assemble(606, nonsym=True, seed=3)  # a pattern not analysed before
    b = jnp.asarray(np.random.default_rng(0).standard_normal(606))
    S = SOLVERS[name]
    x = jax.jit(lambda p, v, bb: S.solve(S.init(p), v, bb))(pattern, values, b)
    assert rel(x, np.linalg.solve(dense, b)) < 1e-10


def test_inside_a_while_loop_under_vmap_and_checkpointed_scan():
    pattern, values, dense = assemble(600, nonsym=True)
    b = jnp.asarray(np.random.default_rng(0).standard_normal(600))
    S = la.SparseDirect()
    state = S.init(pattern)

    def newton(v):  # three iterations of x += A^-1 (b - A x)
        def body(c):
            x, i = c
            return x + S.solve(state, v, b - la.matvec(pattern, v, x)), i + 1

        return jax.lax.while_loop(lambda c: c[1] < 3, body, (jnp.zeros_like(b), 0))[0]

    V = jnp.stack([values, 2.0 * values])
    xs = jax.jit(jax.vmap(newton))(V)
    x_np = np.linalg.solve(dense, b)
    assert rel(xs[0], x_np) < 1e-10 and rel(xs[1], 0.5 * x_np) < 1e-10

    def loss(v):  # reverse mode through a scan with jax.checkpoint (as the dynamics integrator does)
        def step(x, _):
            x = jax.checkpoint(lambda x: S.solve(state, v, b + 1e-3 * x))(x)
            return x, x[0]

        return jax.lax.scan(step, jnp.zeros_like(b), None, length=3)[1].sum()

    def loss_dense(v):
        def step(x, _):
            x = la.Dense().solve(pattern, v, b + 1e-3 * x)
            return x, x[0]

        return jax.lax.scan(step, jnp.zeros_like(b), None, length=3)[1].sum()

    assert rel(jax.jit(jax.grad(loss))(values), jax.grad(loss_dense)(values)) < 1e-9


# ----------------------------------------------------------------------------------------------------------------
# Singular matrices
# ----------------------------------------------------------------------------------------------------------------


def _singular_cases():
    pattern, values, _ = assemble(60)
    zero_rc = jnp.where((pattern.rows == 5) | (pattern.cols == 5), 0.0, values)  # a dof without stiffness
    free_rot = assemble(60, shift=0.0)  # free-free chain: six rigid-body modes, rounding-level pivots
    free_axis = assemble(60, shift=0.0, rotate=False)  # axis-aligned free-free chain: exactly zero pivots
    return {
        "zero row and column": (pattern, zero_rc),
        "free-free rotated chain": free_rot[:2],
        "free-free axis-aligned chain": free_axis[:2],
        "all zero": (pattern, jnp.zeros_like(values)),
        "NaN entry": (pattern, values.at[3].set(jnp.nan)),
    }


@pytest.mark.parametrize("case", list(_singular_cases()))
@pytest.mark.parametrize("name", ["Dense", "SparseDirect"])
def test_singular_matrix_gives_non_finite_solution(name, case):
    pattern, values = _singular_cases()[case]
    S = SOLVERS[name]
    state = S.init(pattern)
    b = jnp.ones(pattern.n)
    x = jax.jit(S.solve)(state, values, b)
    assert not bool(jnp.all(jnp.isfinite(x)))
    assert not bool(jnp.all(jnp.isfinite(S.solve_transpose(state, values, b))))
    g = jax.grad(lambda v: S.solve(state, v, b).sum())(values)
    assert not bool(jnp.all(jnp.isfinite(g)))
    # without the residual check the sparse solver returns finite garbage (it does not raise either)
    if name == "SparseDirect" and case not in ("NaN entry",):
        raw = la.SparseDirect(singular_rtol=None).solve(state, values, b)
        assert bool(jnp.all(jnp.isfinite(raw)))
        assert float(jnp.max(jnp.abs(la.matvec(pattern, values, raw) - b))) > 1e-3


@pytest.mark.parametrize("name", ["Dense", "SparseDirect"])
def test_one_singular_member_of_a_batch_is_flagged_alone(name):
    pattern, values, dense = assemble(60)
    S = SOLVERS[name]
    state = S.init(pattern)
    V = jnp.stack([values, jnp.where((pattern.rows == 5) | (pattern.cols == 5), 0.0, values), 2.0 * values])
    x = jax.jit(jax.vmap(S.solve, (None, 0, None)))(state, V, jnp.ones(60))
    finite = np.asarray(jnp.all(jnp.isfinite(x), axis=1))
    np.testing.assert_array_equal(finite, [True, False, True])
    assert rel(x[2], 0.5 * np.linalg.solve(dense, np.ones(60))) < 1e-10


def test_consistent_singular_system_may_return_a_solution():
    # documented behaviour: b in the range of a singular A passes the residual check with a valid x
    pattern, values, _ = assemble(60)
    zero_rc = jnp.where((pattern.rows == 5) | (pattern.cols == 5), 0.0, values)
    b = jnp.ones(60).at[5].set(0.0)
    x = la.SparseDirect().solve(la.SparseDirect().init(pattern), zero_rc, b)
    assert bool(jnp.all(jnp.isfinite(x)))
    assert float(jnp.max(jnp.abs(la.matvec(pattern, zero_rc, x) - b))) < 1e-9


# ----------------------------------------------------------------------------------------------------------------
# dtypes and input checks
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", solver_ids)
def test_float32_is_supported_and_preserved(name):
    pattern, values, dense = assemble(600 if name != "Dense" else 60, nonsym=True)
    S = SOLVERS[name]
    state = S.init(pattern)
    b = jnp.ones(pattern.n)
    x32 = jax.jit(S.solve)(state, values.astype(jnp.float32), b.astype(jnp.float32))
    assert x32.dtype == jnp.float32
    x64 = np.linalg.solve(dense.astype(np.float32).astype(np.float64), np.ones(pattern.n))
    assert rel(x32, x64) < (1e-3 if name == "Dense" else 1e-6)  # SparseDirect solves in float64 inside
    g = jax.grad(lambda v: S.solve(state, v, b.astype(jnp.float32)).sum())(values.astype(jnp.float32))
    assert g.dtype == jnp.float32


@pytest.mark.parametrize("name", solver_ids)
def test_bad_inputs_raise_clear_errors(name):
    pattern, values, _ = assemble(60)
    S = SOLVERS[name]
    state = S.init(pattern)
    b = jnp.ones(60)
    with pytest.raises(TypeError, match="same dtype"):
        S.solve(state, values.astype(jnp.float32), b)
    with pytest.raises(TypeError, match="float32"):
        S.solve(state, values.astype(jnp.float16), b.astype(jnp.float16))
    with pytest.raises(ValueError, match="shape"):
        S.solve(state, values[:-1], b)
    with pytest.raises(ValueError, match="shape"):
        S.solve(state, values, b[:-1])


def test_wrong_state_raises():
    pattern, values, _ = assemble(60)
    with pytest.raises(TypeError, match="init"):
        la.SparseDirect().solve(pattern, values, jnp.ones(60))
    with pytest.raises(TypeError, match="init"):
        la.Dense().solve(la.SparseDirect().init(pattern), values, jnp.ones(60))


def test_for_newton_variants():
    """Newton corrections use SparseDirect without refinement; Dense and custom settings are kept."""
    sparse = la.SparseDirect(singular_rtol=1e-4)
    assert sparse.for_newton() == la.SparseDirect(singular_rtol=1e-4, refine=False)
    dense = la.Dense()
    assert dense.for_newton() is dense
    auto = la.AutoSolver(threshold=50).for_newton()
    assert auto.threshold == 50 and auto.sparse.refine is False and auto.dense == la.Dense()


# ----------------------------------------------------------------------------------------------------------------
# Reuse of KLU's pivot order (klu_refactor) and concurrent solves
# ----------------------------------------------------------------------------------------------------------------


def test_a_pivot_order_that_no_longer_fits_is_replaced():
    # the first matrix is diagonally dominant (no pivoting); the second one needs the off-diagonal pivots (its
    # diagonal is tiny): refactoring it with the first pivot order would lose every digit
    n = 40
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pattern, slots = la.SparsityPattern.from_entries(i.ravel(), j.ravel(), n)
    rng = np.random.default_rng(5)
    a1 = 10.0 * np.eye(n) + rng.uniform(-0.1, 0.1, (n, n))
    a2 = np.fliplr(10.0 * np.eye(n)) + rng.uniform(-0.1, 0.1, (n, n))
    np.fill_diagonal(a2, 1e-12)
    to_values = lambda a: jax.ops.segment_sum(jnp.asarray(a.ravel()), jnp.asarray(slots), pattern.nnz)  # noqa: E731
    b = jnp.asarray(rng.standard_normal(n))
    S = la.SparseDirect(refine=False)
    state = S.init(pattern)
    solve = jax.jit(S.solve)
    for a in (a1, a2, a1, a2):
        assert rel(solve(state, to_values(a), b), np.linalg.solve(a, np.asarray(b))) < 1e-10


def test_concurrent_solves_of_one_pattern_do_not_interfere():
    import threading  # noqa: PLC0415

    pattern, values, dense = assemble(600, nonsym=True)
    b = jnp.asarray(np.random.default_rng(1).standard_normal(600))
    S = la.SparseDirect()
    state = S.init(pattern)
    solve = jax.jit(S.solve)
    x_ref = np.linalg.solve(dense, np.asarray(b))
    results = {}

    def work(k):
        results[k] = [solve(state, (k + 1.0) * values, b) for _ in range(6)]

    threads = [threading.Thread(target=work, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k, xs in results.items():
        for x in xs:
            assert rel(x, x_ref / (k + 1.0)) < 1e-10
