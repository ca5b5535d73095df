"""Tests of corojax.rotations: round trips, algebra, Lambda, and derivatives at and near the series thresholds."""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

import math  # noqa: E402
from fractions import Fraction  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from corojax import rotations as rot  # noqa: E402

PI = math.pi
T_SMALL = 0.1  # series threshold in |theta| of quat_exp / rotvec_to_matrix
T_WIDE = 2.0  # series threshold in |theta| of zeta, dzeta_dt2, (t - sin t)/t^3
PHI_LOG = 2.0 * math.atan(0.1)  # series threshold (rotation angle) of quat_log

SPECIAL_ANGLES = [0.0, 1e-12, 1e-8, 1e-4, 0.0999, 0.1, 0.1001, PHI_LOG * (1 - 1e-9), PHI_LOG * (1 + 1e-9), 1.0,
                  1.999, 2.001, 3.0, PI - 1e-6]


def _axes(rng, n):
    a = rng.normal(size=(n, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def _rotvecs(seed=0, n=200, lo=0.0, hi=PI, special=SPECIAL_ANGLES):
    rng = np.random.default_rng(seed)
    angles = np.concatenate([np.asarray(special, dtype=float), rng.uniform(lo, hi, n)])
    return jnp.asarray(_axes(rng, angles.size) * angles[:, None])


def _unit_quats(seed=0, n=200):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return jnp.asarray(q / np.linalg.norm(q, axis=1, keepdims=True))


def _half_turns(seed=0, n=20):
    """Quaternions of 180-degree rotations: about x, y, z, about diagonals (ties in Shepperd) and random axes."""
    rng = np.random.default_rng(seed)
    axes = np.concatenate([np.eye(3), np.array([[1.0, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1], [1, -1, 0]]),
                           rng.normal(size=(n, 3))])
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    return jnp.asarray(np.concatenate([np.zeros((axes.shape[0], 1)), axes], axis=1))


def _fd_jac(f, x, h):
    """Central finite-difference Jacobian of f at the vector x: shape f(x).shape + x.shape (traceable)."""
    E = h * jnp.eye(x.shape[0], dtype=x.dtype)
    plus, minus = jax.vmap(f)(x[None, :] + E), jax.vmap(f)(x[None, :] - E)  # (n, *out)
    return jnp.moveaxis((plus - minus) / (2.0 * h), 0, -1)


def _assert_close(a, b, atol, rtol=0.0):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=atol, rtol=rtol)


def _max_err(a, b):
    return float(jnp.max(jnp.abs(jnp.asarray(a) - jnp.asarray(b))))


def _skews():
    return jnp.stack([rot.skew(e) for e in jnp.eye(3)])


# ----------------------------------------------------------------------------------------------------------
# Round trips
# ----------------------------------------------------------------------------------------------------------


def test_exp_log_roundtrip_rotvec():
    theta = _rotvecs()
    back = jax.vmap(lambda t: rot.quat_log(rot.quat_exp(t)))(theta)
    assert _max_err(back, theta) < 1e-14
    # exactly zero stays exactly zero
    assert jnp.array_equal(rot.quat_log(rot.quat_exp(jnp.zeros(3))), jnp.zeros(3))
    # the matrix route too
    back_m = jax.vmap(lambda t: rot.matrix_to_rotvec(rot.rotvec_to_matrix(t)))(theta[:-1])  # last: pi - 1e-6
    assert _max_err(back_m, theta[:-1]) < 1e-12


def test_exp_log_roundtrip_quat():
    q = jnp.concatenate([_unit_quats(), jax.vmap(rot.quat_exp)(_rotvecs(seed=3))])
    back = jax.vmap(lambda p: rot.quat_exp(rot.quat_log(p)))(q)
    sign = jnp.where(jnp.sum(q * back, axis=1, keepdims=True) < 0.0, -1.0, 1.0)
    assert _max_err(sign * back, q) < 1e-14
    assert jnp.all(back[:, 0] >= 0.0)


def test_log_sign_and_scale_invariance():
    q = _unit_quats(seed=1)
    a = jax.vmap(rot.quat_log)(q)
    assert _max_err(jax.vmap(rot.quat_log)(-q), a) < 1e-15
    assert _max_err(jax.vmap(rot.quat_log)(3.7 * q), a) < 1e-14  # only the direction of q matters
    assert _max_err(jax.vmap(rot.quat_log)(0.2 * q), a) < 1e-14
    q_small = jax.vmap(rot.quat_exp)(_rotvecs(seed=2, n=0))
    _assert_close(jax.vmap(rot.quat_log)(1.3 * q_small), jax.vmap(rot.quat_log)(q_small), atol=1e-15)


def test_log_returns_shortest_rotation():
    theta = _rotvecs(seed=4, lo=PI + 1e-6, hi=2 * PI - 1e-6, special=[PI + 1e-6, 4.0, 2 * PI - 1e-3])
    log = jax.vmap(lambda t: rot.quat_log(rot.quat_exp(t)))(theta)
    assert jnp.all(jnp.linalg.norm(log, axis=1) <= PI + 1e-14)
    _assert_close(jax.vmap(rot.rotvec_to_matrix)(log), jax.vmap(rot.rotvec_to_matrix)(theta), atol=1e-14)
    # the equivalent shorter rotation vector: (|theta| - 2 pi) * axis
    t = jnp.linalg.norm(theta, axis=1, keepdims=True)
    _assert_close(log, theta * (1.0 - 2 * PI / t), atol=1e-12)


@settings(deadline=None, max_examples=200)
@given(st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3), st.floats(0.0, PI - 1e-3))
def test_exp_log_roundtrip_hypothesis(axis, angle):
    a = np.asarray(axis)
    if np.linalg.norm(a) < 1e-3:
        a = np.array([0.0, 0.0, 1.0])
    theta = jnp.asarray(angle * a / np.linalg.norm(a))
    assert _max_err(_jit_log_exp(theta), theta) < 1e-14
    q = rot.quat_from_axis_angle(jnp.asarray(a), jnp.asarray(angle))
    assert _max_err(_jit_exp(theta), q) < 1e-15


_jit_log_exp = jax.jit(lambda t: rot.quat_log(rot.quat_exp(t)))
_jit_exp = jax.jit(rot.quat_exp)


# ----------------------------------------------------------------------------------------------------------
# Matrices and quaternion algebra
# ----------------------------------------------------------------------------------------------------------


def test_quat_to_matrix_matches_rodrigues_and_is_rotation():
    theta = _rotvecs(seed=5)
    R_q = jax.vmap(lambda t: rot.quat_to_matrix(rot.quat_exp(t)))(theta)
    R_r = jax.vmap(rot.rotvec_to_matrix)(theta)
    assert _max_err(R_q, R_r) < 1e-15 * 10
    for R in (R_q, R_r):
        assert _max_err(jnp.einsum("nji,njk->nik", R, R), jnp.broadcast_to(jnp.eye(3), R.shape)) < 1e-14
        _assert_close(jnp.linalg.det(R), jnp.ones(R.shape[0]), atol=1e-14)
    # closed form for a rotation about z
    c, s = math.cos(0.7), math.sin(0.7)
    _assert_close(rot.rotvec_to_matrix(jnp.array([0.0, 0.0, 0.7])), jnp.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]),
                  atol=4e-16)


def test_matrix_to_quat_roundtrip():
    q = jnp.concatenate([_unit_quats(seed=6), _half_turns(), jnp.array([[1.0, 0, 0, 0]]),
                         jax.vmap(rot.quat_exp)(_rotvecs(seed=7, n=50))])
    back = jax.vmap(lambda p: rot.matrix_to_quat(rot.quat_to_matrix(p)))(q)
    assert jnp.all(back[:, 0] >= 0.0)
    _assert_close(jnp.linalg.norm(back, axis=1), jnp.ones(q.shape[0]), atol=1e-15)
    sign = jnp.where(jnp.sum(q * back, axis=1, keepdims=True) < 0.0, -1.0, 1.0)
    assert _max_err(sign * back, q) < 1e-15 * 4
    # the matrix round trip on the rotation itself
    _assert_close(jax.vmap(rot.quat_to_matrix)(back), jax.vmap(rot.quat_to_matrix)(q), atol=1e-15)


def test_quat_algebra():
    p, q, r = _unit_quats(seed=8, n=50), _unit_quats(seed=9, n=50), _unit_quats(seed=10, n=50)
    mul = jax.vmap(rot.quat_mul)
    _assert_close(mul(mul(p, q), r), mul(p, mul(q, r)), atol=1e-15)
    e = jnp.broadcast_to(jnp.array([1.0, 0, 0, 0]), p.shape)
    _assert_close(mul(p, jax.vmap(rot.quat_conj)(p)), e, atol=1e-15)
    _assert_close(jax.vmap(rot.quat_conj)(mul(p, q)), mul(jax.vmap(rot.quat_conj)(q), jax.vmap(rot.quat_conj)(p)),
                  atol=4e-16)
    R = jax.vmap(rot.quat_to_matrix)
    _assert_close(R(mul(p, q)), R(p) @ R(q), atol=1e-15)
    # Hamilton convention: i j = k
    i, j = jnp.array([0.0, 1, 0, 0]), jnp.array([0.0, 0, 1, 0])
    assert jnp.array_equal(rot.quat_mul(i, j), jnp.array([0.0, 0, 0, 1]))
    # quat_rotate == R(q) v == q (0, v) q*
    v = jnp.asarray(np.random.default_rng(11).normal(size=(50, 3)))
    rv = jax.vmap(rot.quat_rotate)(p, v)
    _assert_close(rv, jnp.einsum("nij,nj->ni", R(p), v), atol=1e-15)
    pure = jnp.concatenate([jnp.zeros((50, 1)), v], axis=1)
    _assert_close(rv, mul(mul(p, pure), jax.vmap(rot.quat_conj)(p))[:, 1:], atol=1e-15)
    # normalisation and axis-angle
    _assert_close(jax.vmap(rot.quat_normalize)(3.0 * p), p, atol=4e-16)
    axis = jnp.array([0.0, 0.0, 2.0])
    _assert_close(rot.quat_from_axis_angle(axis, jnp.asarray(0.8)), rot.quat_exp(jnp.array([0.0, 0.0, 0.8])),
                  atol=4e-16)
    _assert_close(rot.quat_from_axis_angle(axis, 0.8), rot.quat_exp(jnp.array([0.0, 0.0, 0.8])), atol=4e-16)


def test_skew_axial():
    rng = np.random.default_rng(12)
    a, b = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))
    _assert_close(rot.skew(a) @ b, jnp.cross(a, b), atol=1e-15)
    _assert_close(rot.skew(a), -rot.skew(a).T, atol=0.0)
    _assert_close(rot.axial(rot.skew(a)), a, atol=0.0)
    M = jnp.asarray(rng.normal(size=(3, 3)))
    _assert_close(rot.axial(M), rot.axial(0.5 * (M - M.T)), atol=1e-15)
    _assert_close(rot.axial(M), 0.5 * jnp.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]]), atol=0.0)


# ----------------------------------------------------------------------------------------------------------
# Lambda, Lambda_inv, zeta
# ----------------------------------------------------------------------------------------------------------


def _spin_update(theta):
    """delta_omega -> rotation vector of expm(skew(delta_omega)) R(theta) (shortest log)."""
    R = rot.rotvec_to_matrix(theta)
    return lambda dw: rot.matrix_to_rotvec(rot.rotvec_to_matrix(dw) @ R)


def _spin_update_unwrapped(theta):
    """As _spin_update, continued past pi: for |theta| in (pi, 2 pi) the shortest log is unwrapped by 2 pi."""
    f = _spin_update(theta)

    def g(dw):
        s = f(dw)
        return s * (1.0 - 2 * PI / jnp.sqrt(s @ s))

    return g


def test_lambda_is_derivative_wrt_left_spin():
    theta = _rotvecs(seed=13, n=40, hi=PI - 1e-3, special=[0.0, 1e-9, 0.05, 0.0999, 0.1001, 1.999, 2.001, 3.1])
    zero = jnp.zeros(3)

    @jax.jit
    @jax.vmap
    def go(t):
        return rot.Lambda(t), jax.jacfwd(_spin_update(t))(zero), _fd_jac(_spin_update(t), zero, 1e-6)

    lam, J, J_fd = go(theta)
    _assert_close(lam, J, atol=1e-12)
    assert _max_err(lam, J_fd) < 1e-8
    assert jnp.array_equal(rot.Lambda(zero), jnp.eye(3))


def test_lambda_beyond_pi():
    theta = _rotvecs(seed=14, n=40, lo=PI + 1e-3, hi=2 * PI - 1e-2, special=[3.2, 4.0, 6.0])
    zero = jnp.zeros(3)

    @jax.jit
    @jax.vmap
    def go(t):
        return rot.Lambda(t), jnp.linalg.inv(rot.Lambda_inv(t)), jax.jacfwd(_spin_update_unwrapped(t))(zero)

    lam, lam_inv_inv, J = go(theta)
    _assert_close(lam, lam_inv_inv, atol=1e-10, rtol=1e-12)
    _assert_close(lam, J, atol=1e-10, rtol=1e-12)


def test_lambda_times_lambda_inv_is_identity():
    theta = _rotvecs(seed=15, n=100, hi=2 * PI - 1e-2)
    prod = jax.vmap(lambda t: rot.Lambda(t) @ rot.Lambda_inv(t))(theta)
    assert _max_err(prod, jnp.broadcast_to(jnp.eye(3), prod.shape)) < 1e-13


def test_lambda_inv_is_left_jacobian():
    """expm(skew(theta + d)) ~ expm(skew(Lambda_inv(theta) d)) expm(skew(theta)), also for |theta| > pi."""
    theta = _rotvecs(seed=16, n=30, hi=2 * PI - 1e-2, special=[0.0, 1e-9, 0.0999, 0.1001, 1.999, 2.001, 4.0])

    @jax.jit
    @jax.vmap
    def go(t):
        Rt = rot.rotvec_to_matrix(t)
        return rot.Lambda_inv(t), jax.jacfwd(lambda d: rot.matrix_to_rotvec(rot.rotvec_to_matrix(t + d) @ Rt.T))(
            jnp.zeros(3))

    lam_inv, J = go(theta)
    _assert_close(lam_inv, J, atol=1e-12)


def _zeta_series_exact(x, n=80):
    """zeta(x) and dzeta/dx from the exact rational series (reference, for 0 <= x <= ~20)."""
    b = rot._bernoulli(2 * n + 2)
    c = [(-1) ** k * b[2 * k + 2] / math.factorial(2 * k + 2) for k in range(n + 1)]
    X = Fraction(x)
    return float(sum(ck * X**k for k, ck in enumerate(c))), float(sum((k + 1) * c[k + 1] * X**k for k in range(n)))


def test_zeta_values():
    assert float(rot.zeta(jnp.asarray(0.0))) == 1.0 / 12.0
    assert float(rot.dzeta_dt2(jnp.asarray(0.0))) == 1.0 / 720.0
    for x in [1e-12, 1e-4, 0.5, 3.999999, 4.0, 4.000001, 9.0, 16.0]:
        z_ref, dz_ref = _zeta_series_exact(x)
        _assert_close(rot.zeta(jnp.asarray(x)), z_ref, atol=0.0, rtol=2e-16 * 4)
        _assert_close(rot.dzeta_dt2(jnp.asarray(x)), dz_ref, atol=0.0, rtol=2e-14)
    # exact branch against the white paper's formula
    for t in [2.5, 4.0, 6.0]:
        _assert_close(rot.zeta(jnp.asarray(t * t)), (1.0 - 0.5 * t / math.tan(0.5 * t)) / t**2, atol=0, rtol=1e-14)
    # the series coefficients stated in the docs
    for k, c in enumerate([1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160]):
        assert rot._C_ZETA[k] == pytest.approx(c, rel=1e-15)


def test_dzeta_dt2_is_grad_of_zeta():
    x = jnp.concatenate([jnp.array([0.0, 1e-10, 3.9999, 4.0, 4.0001]), jnp.linspace(0.0, 35.0, 301)])
    g = jax.vmap(jax.grad(rot.zeta))(x)
    dz = jax.vmap(rot.dzeta_dt2)(x)
    _assert_close(dz, g, atol=0.0, rtol=1e-10)


# ----------------------------------------------------------------------------------------------------------
# Derivatives at zero (exact) and across the series thresholds
# ----------------------------------------------------------------------------------------------------------


def _check_derivatives(F, xs, h1=1e-6, h2=1e-4, tol1=1e-9, tol2=1e-7, reverse=True):
    """At each row of xs: jacfwd and jacfwd(jacfwd) of F, and (if reverse) jax.grad / jax.hessian of a random
    scalarisation of F, finite and equal to central finite differences (of F, and of jacfwd(F)).

    Returns the batched (J, H) and the worst FD errors (e1, e2).
    """
    xs = jnp.atleast_2d(jnp.asarray(xs))
    w = jnp.asarray(np.random.default_rng(0).normal(size=jax.eval_shape(F, xs[0]).shape))

    def scalar(y):
        return jnp.sum(w * F(y))

    @jax.jit
    @jax.vmap
    def go(x):
        J, H = jax.jacfwd(F)(x), jax.jacfwd(jax.jacfwd(F))(x)
        rev = (jax.grad(scalar)(x), jax.hessian(scalar)(x)) if reverse else ()
        return J, H, _fd_jac(F, x, h1), _fd_jac(jax.jacfwd(F), x, h2), rev

    J, H, J_fd, H_fd, rev = go(xs)
    for a in (J, H, *rev):
        assert jnp.all(jnp.isfinite(a))
    e1, e2 = _max_err(J, J_fd), _max_err(H, H_fd)
    assert e1 < tol1, e1
    assert e2 < tol2, e2
    if reverse:  # reverse mode (grad, hessian) agrees with forward mode
        axes = (list(range(1, w.ndim + 1)), list(range(w.ndim)))
        _assert_close(rev[0], jnp.tensordot(J, w, axes=axes), atol=1e-14)
        _assert_close(rev[1], jnp.tensordot(H, w, axes=axes), atol=1e-13)
    return J, H, (e1, e2)


def _at_zero_and_tiny(dim=3):
    """theta = 0 exactly, then |theta| = 1e-12, 1e-8, 1e-4 along a random axis (all in the series branch)."""
    n = jnp.asarray(_axes(np.random.default_rng(18), 1)[0])
    xs = jnp.array([0.0, 1e-12, 1e-8, 1e-4])[:, None] * n[None, :]
    return xs if dim == 3 else jnp.concatenate([jnp.ones((4, 1)), xs], axis=1)


def test_quat_exp_derivatives_at_zero():
    J, H, _ = _check_derivatives(rot.quat_exp, _at_zero_and_tiny())
    J, H = J[0], H[0]
    assert jnp.array_equal(J, jnp.concatenate([jnp.zeros((1, 3)), 0.5 * jnp.eye(3)]))
    _assert_close(H[0], -0.25 * jnp.eye(3), atol=4e-16)  # w = cos(t/2) = 1 - t^2/8 + ...
    _assert_close(H[1:], jnp.zeros((3, 3, 3)), atol=4e-16)  # odd in theta


def test_quat_log_derivatives_at_zero():
    J, H, _ = _check_derivatives(lambda d: rot.quat_log(rot.quat_exp(d)), _at_zero_and_tiny())
    J, H = J[0], H[0]
    _assert_close(J, jnp.eye(3), atol=1e-15)
    _assert_close(H, jnp.zeros((3, 3, 3)), atol=1e-15)
    # with respect to the quaternion itself at identity: theta ~ (2/w) v (1 - |v|^2/(3 w^2))
    J, H, _ = _check_derivatives(rot.quat_log, _at_zero_and_tiny(dim=4))
    J, H = J[0], H[0]
    _assert_close(J, jnp.concatenate([jnp.zeros((3, 1)), 2.0 * jnp.eye(3)], axis=1), atol=1e-15)
    H_ref = np.zeros((3, 4, 4))
    for i in range(3):
        H_ref[i, 0, 1 + i] = H_ref[i, 1 + i, 0] = -2.0
    _assert_close(H, H_ref, atol=1e-14)


def test_rotvec_to_matrix_derivatives_at_zero():
    J, H, _ = _check_derivatives(rot.rotvec_to_matrix, _at_zero_and_tiny())
    J, H = J[0], H[0]
    S = _skews()
    _assert_close(jnp.moveaxis(J, -1, 0), S, atol=4e-16)  # dR/dtheta_k = skew(e_k)
    H_ref = 0.5 * (jnp.einsum("kab,lbc->ackl", S, S) + jnp.einsum("lab,kbc->ackl", S, S))
    _assert_close(H, H_ref, atol=1e-15)
    _assert_close(jnp.einsum("aakl->kl", H), -2.0 * jnp.eye(3), atol=1e-15)  # trace = 1 + 2 cos t
    assert jnp.array_equal(jnp.einsum("aak->k", J), jnp.zeros(3))


def test_lambda_derivatives_at_zero():
    S = _skews()
    sym = jnp.einsum("kab,lbc->ackl", S, S) + jnp.einsum("lab,kbc->ackl", S, S)
    J, H, _ = _check_derivatives(rot.Lambda, _at_zero_and_tiny())
    J, H = J[0], H[0]
    _assert_close(jnp.moveaxis(J, -1, 0), -0.5 * S, atol=4e-16)
    _assert_close(H, sym / 12.0, atol=1e-15)
    J, H, _ = _check_derivatives(rot.Lambda_inv, _at_zero_and_tiny())
    J, H = J[0], H[0]
    _assert_close(jnp.moveaxis(J, -1, 0), 0.5 * S, atol=4e-16)
    _assert_close(H, sym / 6.0, atol=1e-15)


def test_zeta_derivatives_at_zero():
    zero = jnp.asarray(0.0)
    for f, d1, d2 in [(rot.zeta, 1 / 720, 2 / 30240), (rot.dzeta_dt2, 2 / 30240, 6 / 1209600)]:
        g, h, h_fwd = jax.jit(lambda z: (jax.grad(f)(z), jax.hessian(f)(z), jax.jacfwd(jax.jacfwd(f))(z)))(zero)
        assert float(g) == pytest.approx(d1, rel=1e-15)
        assert float(h) == pytest.approx(d2, rel=1e-14)
        assert float(h_fwd) == pytest.approx(d2, rel=1e-14)
    # as functions of theta: zeta(theta.theta) = 1/12 + |theta|^2/720 + ...
    _, H, _ = _check_derivatives(lambda t: rot.zeta(t @ t), _at_zero_and_tiny())
    H = H[0]
    _assert_close(H, (2.0 / 720.0) * jnp.eye(3), atol=1e-17)


_THRESHOLD_CASES = [
    ("quat_exp", rot.quat_exp, T_SMALL),
    ("rotvec_to_matrix", rot.rotvec_to_matrix, T_SMALL),
    ("Lambda_inv@0.1", rot.Lambda_inv, T_SMALL),
    ("Lambda_inv@2", rot.Lambda_inv, T_WIDE),
    ("Lambda", rot.Lambda, T_WIDE),
    ("zeta", lambda t: rot.zeta(t @ t), T_WIDE),
    ("dzeta_dt2", lambda t: rot.dzeta_dt2(t @ t), T_WIDE),
    ("quat_log", lambda t: rot.quat_log(jnp.concatenate([jnp.ones(1), t])), 0.1),  # |v|/w = 0.1 exactly
    # compositions: forward mode only (reverse mode of the parts is checked above), to keep compile times down
    ("log_exp", lambda t: rot.quat_log(rot.quat_exp(t)), PHI_LOG),
    ("matrix_to_rotvec", lambda t: rot.matrix_to_rotvec(rot.rotvec_to_matrix(t)), PHI_LOG),
]
_FORWARD_ONLY = ("log_exp", "matrix_to_rotvec")


@pytest.mark.parametrize("name,F,t0", _THRESHOLD_CASES, ids=[c[0] for c in _THRESHOLD_CASES])
def test_derivatives_across_threshold(name, F, t0):
    n = jnp.asarray(_axes(np.random.default_rng(17), 1)[0])
    sides = jnp.array([1.0 - 1e-6, 1.0 + 1e-6, 1.0 - 1e-3, 1.0 + 1e-3, 0.5, 2.0])
    xs = t0 * sides[:, None] * n[None, :]
    # the FD stencils of the first two points straddle the threshold
    J, H, _ = _check_derivatives(F, xs, h1=1e-6, h2=1e-5, tol1=1e-9, tol2=1e-8, reverse=name not in _FORWARD_ONLY)
    # the branches agree to first order across t0: J(x1) - J(x0) = (H(x0) + H(x1))/2 (x1 - x0) + O(|x1 - x0|^3)
    _assert_close(J[1] - J[0], 0.5 * (H[0] + H[1]) @ (xs[1] - xs[0]), atol=1e-12)
    _assert_close(H[1], H[0], atol=1e-5 * t0)


# ----------------------------------------------------------------------------------------------------------
# matrix_to_quat gradients
# ----------------------------------------------------------------------------------------------------------


def test_matrix_to_quat_gradient_finite_and_correct():
    qs = jnp.concatenate([_half_turns(), jnp.array([[1.0, 0, 0, 0]]), _unit_quats(seed=19, n=10)])
    a = jnp.asarray(np.random.default_rng(20).normal(size=(qs.shape[0], 3)))

    @jax.jit
    @jax.vmap
    def go(q, a):
        R = rot.quat_to_matrix(q)
        J = jax.jacfwd(rot.matrix_to_quat)(R)
        G = jax.grad(lambda M: jnp.sum(rot.matrix_to_quat(M) * jnp.arange(1.0, 5.0)))(R)
        G_log = jax.grad(lambda M: jnp.sum(rot.matrix_to_rotvec(M)))(R)
        # along a rotation: d/de matrix_to_quat(expm(e skew(a)) R) = 0.5 (0, a) (x) q0
        q0 = rot.matrix_to_quat(R)
        d = jax.jacfwd(lambda e: rot.matrix_to_quat(rot.rotvec_to_matrix(e * a) @ R))(jnp.zeros((), R.dtype))
        return J, G, G_log, d, 0.5 * rot.quat_mul(jnp.concatenate([jnp.zeros(1), a]), q0)

    J, G, G_log, d, d_ref = go(qs, a)
    assert jnp.all(jnp.isfinite(J)) and jnp.all(jnp.isfinite(G)) and jnp.all(jnp.isfinite(G_log))
    _assert_close(d, d_ref, atol=1e-14)


# ----------------------------------------------------------------------------------------------------------
# jit / vmap / dtypes
# ----------------------------------------------------------------------------------------------------------


def _batch_inputs(dtype, n=1000):
    rng = np.random.default_rng(21)
    theta = _axes(rng, n) * rng.uniform(0.0, PI, (n, 1))
    theta[:10] = 0.0
    theta[10:20] *= 1e-3
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[:10] = [1.0, 0, 0, 0]
    v = rng.normal(size=(n, 3))
    M = rng.normal(size=(n, 3, 3))
    R = np.stack([np.asarray(rot.quat_to_matrix(jnp.asarray(qi))) for qi in q[:50]] * (n // 50))
    t2 = np.concatenate([np.zeros(10), rng.uniform(0.0, 30.0, n - 10)])
    angle = rng.uniform(-4.0, 4.0, n)
    return {k: jnp.asarray(a, dtype=dtype) for k, a in dict(theta=theta, q=q, p=q[::-1], v=v, M=M, R=R, t2=t2,
                                                            angle=angle).items()}


_BATCH_CASES = [
    ("skew", rot.skew, ("v",)),
    ("axial", rot.axial, ("M",)),
    ("quat_mul", rot.quat_mul, ("p", "q")),
    ("quat_conj", rot.quat_conj, ("q",)),
    ("quat_rotate", rot.quat_rotate, ("q", "v")),
    ("quat_normalize", rot.quat_normalize, ("p",)),
    ("quat_to_matrix", rot.quat_to_matrix, ("q",)),
    ("matrix_to_quat", rot.matrix_to_quat, ("R",)),
    ("quat_exp", rot.quat_exp, ("theta",)),
    ("quat_log", rot.quat_log, ("q",)),
    ("rotvec_to_matrix", rot.rotvec_to_matrix, ("theta",)),
    ("matrix_to_rotvec", rot.matrix_to_rotvec, ("R",)),
    ("Lambda", rot.Lambda, ("theta",)),
    ("Lambda_inv", rot.Lambda_inv, ("theta",)),
    ("zeta", rot.zeta, ("t2",)),
    ("dzeta_dt2", rot.dzeta_dt2, ("t2",)),
    ("quat_from_axis_angle", rot.quat_from_axis_angle, ("v", "angle")),
    ("grad_quat_exp", jax.jacfwd(rot.quat_exp), ("theta",)),
    ("hessian_Lambda", jax.jacfwd(jax.jacrev(rot.Lambda)), ("theta",)),
    ("grad_matrix_to_quat", jax.jacrev(rot.matrix_to_quat), ("R",)),
]


@pytest.mark.parametrize("name,f,keys", _BATCH_CASES, ids=[c[0] for c in _BATCH_CASES])
def test_jit_vmap_dtype(name, f, keys):
    out = {}
    for dtype in (jnp.float32, jnp.float64):
        inputs = _batch_inputs(dtype)
        y = jax.jit(jax.vmap(f))(*(inputs[k] for k in keys))
        assert y.dtype == dtype
        assert y.shape[0] == 1000
        assert jnp.all(jnp.isfinite(y))
        out[dtype] = y
    scale = 1.0 + float(jnp.max(jnp.abs(out[jnp.float64])))
    assert _max_err(out[jnp.float32].astype(jnp.float64), out[jnp.float64]) < 1e-4 * scale
