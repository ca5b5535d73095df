"""Quaternion and SO(3) algebra: skew/axial, exp/log maps, the white paper's Lambda(theta).

Conventions:

- Quaternions are scalar-first ``(w, x, y, z)`` with the Hamilton product. A unit quaternion ``q`` represents
  the rotation matrix ``R(q)`` with ``R(q) v = q ⊗ (0, v) ⊗ q*``. A node quaternion maps the node frame to the
  global frame.
- A rotation vector ``theta`` is axis * angle: ``|theta|`` is the angle, ``R = expm(skew(theta))``.
- ``skew(a) @ b == cross(a, b)``; ``axial`` inverts ``skew`` on the skew-symmetric part.

Every function acts on ONE quaternion / vector / matrix (no batch dimensions: use ``jax.vmap``), is a pure
``jax.numpy`` function (jit-, vmap- and autodiff-safe), and keeps the input dtype (float32 or float64).

Functions of the angle ``t = |theta|`` are written as functions of ``x = theta·theta`` (smooth at 0) and
switch to a Taylor series below a threshold with the double-``where`` trick: the unused branch is evaluated at
a safe argument, so values and first and second derivatives (``grad``, ``jacfwd``, ``hessian``) are finite and
exact at ``theta = 0`` and near it. Thresholds and series orders (first omitted term, and its second
derivative, below ~1e-17 relative at the threshold):

======================================  ==========================  ============
function of x = t^2                     series used for             terms
======================================  ==========================  ============
cos(t/2), sin(t/2)/t  (quat_exp)        t < 0.1  (x < 1e-2)         through x^6
sin(t)/t, (1-cos t)/t^2 (Rodrigues)     t < 0.1  (x < 1e-2)         through x^6
(t - sin t)/t^3  (Lambda_inv)           t < 2    (x < 4)            through x^12
zeta, dzeta_dt2  (Lambda)               t < 2    (x < 4)            through x^23
atan(r)/r, r^2 = |v|^2/w^2 (quat_log)   r < 0.1  (angle < 0.1993)   through r^22
======================================  ==========================  ============

The functions whose exact form cancels in value (``(t - sin t)/t^3``, ``zeta``, ``dzeta_dt2``) use the wider
threshold ``t < 2`` so that their closed forms are only evaluated where the cancellation is mild.
"""

import math
from fractions import Fraction

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

__all__ = [
    "Lambda",
    "Lambda_inv",
    "axial",
    "dzeta_dt2",
    "matrix_to_quat",
    "matrix_to_rotvec",
    "quat_conj",
    "quat_exp",
    "quat_from_axis_angle",
    "quat_log",
    "quat_mul",
    "quat_normalize",
    "quat_rotate",
    "quat_to_matrix",
    "rotvec_to_matrix",
    "skew",
    "zeta",
]


# ----------------------------------------------------------------------------------------------------------
# Series coefficients (exact rationals, rounded once to Python floats so they never promote float32 inputs)
# ----------------------------------------------------------------------------------------------------------


def _bernoulli(n: int) -> list[Fraction]:
    """Bernoulli numbers B_0..B_n (B_1 = -1/2), exact."""
    b = [Fraction(1)]
    for m in range(1, n + 1):
        b.append(-sum(math.comb(m + 1, k) * b[k] for k in range(m)) / (m + 1))
    return b


def _floats(fracs) -> tuple[float, ...]:
    return tuple(float(c) for c in fracs)


_X0_SMALL = 1e-2  # t < 0.1 for the functions without cancellation
_X0_WIDE = 4.0  # t < 2 for the functions whose closed form cancels
_Y0_LOG = 1e-2  # tan^2(angle/2) < 1e-2 in quat_log

_N_EXP = 7
# cos(t/2) = sum (-1)^k x^k / (4^k (2k)!)
_C_COS_HALF = _floats(Fraction((-1) ** k, 4**k * math.factorial(2 * k)) for k in range(_N_EXP))
# sin(t/2)/t = sum (-1)^k x^k / (2 4^k (2k+1)!)
_C_SIN_HALF = _floats(Fraction((-1) ** k, 2 * 4**k * math.factorial(2 * k + 1)) for k in range(_N_EXP))
# sin(t)/t = sum (-1)^k x^k / (2k+1)!
_C_SINC = _floats(Fraction((-1) ** k, math.factorial(2 * k + 1)) for k in range(_N_EXP))
# (1 - cos t)/t^2 = sum (-1)^k x^k / (2k+2)!
_C_VERS = _floats(Fraction((-1) ** k, math.factorial(2 * k + 2)) for k in range(_N_EXP))
# (t - sin t)/t^3 = sum (-1)^k x^k / (2k+3)!
_C_TSIN = _floats(Fraction((-1) ** k, math.factorial(2 * k + 3)) for k in range(13))
# atan(r)/r = sum (-1)^k y^k / (2k+1), y = r^2
_C_ATAN = _floats(Fraction((-1) ** k, 2 * k + 1) for k in range(12))
# zeta = (1 - (t/2) cot(t/2))/t^2 = sum_k (-1)^k B_{2k+2} / (2k+2)! x^k  (1/12, 1/720, 1/30240, ...)
_N_ZETA = 24
_B = _bernoulli(2 * _N_ZETA + 2)
_ZETA_FRAC = [(-1) ** k * _B[2 * k + 2] / math.factorial(2 * k + 2) for k in range(_N_ZETA + 1)]
_C_ZETA = _floats(_ZETA_FRAC[:_N_ZETA])
_C_DZETA = _floats((k + 1) * _ZETA_FRAC[k + 1] for k in range(_N_ZETA))
del _B, _ZETA_FRAC


def _horner(x, coeffs):
    acc = coeffs[-1] * x + coeffs[-2]
    for c in coeffs[-3::-1]:
        acc = acc * x + c
    return acc


def _branch(x, x0, coeffs, exact):
    """``series(x)`` for ``x < x0``, else ``exact(x)``; each branch sees a safe argument (double where)."""
    small = x < x0
    x_series = jnp.where(small, x, 0.0)
    x_exact = jnp.where(small, x0, x)
    return jnp.where(small, _horner(x_series, coeffs), exact(x_exact))


def _cos_half(x):
    return _branch(x, _X0_SMALL, _C_COS_HALF, lambda x: jnp.cos(0.5 * jnp.sqrt(x)))


def _sin_half_over_t(x):
    def exact(x):
        t = jnp.sqrt(x)
        return jnp.sin(0.5 * t) / t

    return _branch(x, _X0_SMALL, _C_SIN_HALF, exact)


def _sinc(x):
    def exact(x):
        t = jnp.sqrt(x)
        return jnp.sin(t) / t

    return _branch(x, _X0_SMALL, _C_SINC, exact)


def _versine_over_x(x):
    def exact(x):
        s = jnp.sin(0.5 * jnp.sqrt(x))
        return 2.0 * s * s / x  # = (1 - cos t)/t^2 without cancellation

    return _branch(x, _X0_SMALL, _C_VERS, exact)


def _t_minus_sin_over_t3(x):
    def exact(x):
        t = jnp.sqrt(x)
        return (t - jnp.sin(t)) / (x * t)

    return _branch(x, _X0_WIDE, _C_TSIN, exact)


# ----------------------------------------------------------------------------------------------------------
# Skew / axial
# ----------------------------------------------------------------------------------------------------------


def skew(v: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Skew-symmetric matrix of ``v`` (3,): ``skew(a) @ b == cross(a, b)``. Returns (3, 3)."""
    z = jnp.zeros_like(v[0])
    return jnp.stack(
        [
            jnp.stack([z, -v[2], v[1]]),
            jnp.stack([v[2], z, -v[0]]),
            jnp.stack([-v[1], v[0], z]),
        ]
    )


def axial(M: Float[Array, "3 3"]) -> Float[Array, "3"]:
    """Axial vector of the skew part of ``M`` (3, 3): ``0.5 (M21 - M12, M02 - M20, M10 - M01)``. Returns (3,)."""
    return 0.5 * jnp.stack([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])


# ----------------------------------------------------------------------------------------------------------
# Quaternion algebra
# ----------------------------------------------------------------------------------------------------------


def quat_mul(p: Float[Array, "4"], q: Float[Array, "4"]) -> Float[Array, "4"]:
    """Hamilton product ``p ⊗ q`` of scalar-first quaternions (4,); ``R(p ⊗ q) = R(p) R(q)``."""
    pw, pv = p[0], p[1:]
    qw, qv = q[0], q[1:]
    w = pw * qw - pv @ qv
    v = pw * qv + qw * pv + jnp.cross(pv, qv)
    return jnp.concatenate([w[None], v])


def quat_conj(q: Float[Array, "4"]) -> Float[Array, "4"]:
    """Conjugate ``(w, -x, -y, -z)`` of ``q`` (4,); the inverse rotation for a unit ``q``."""
    return jnp.concatenate([q[:1], -q[1:]])


def quat_normalize(q: Float[Array, "4"]) -> Float[Array, "4"]:
    """``q / |q|`` for a nonzero ``q`` (4,)."""
    return q / jnp.sqrt(q @ q)


def quat_rotate(q: Float[Array, "4"], v: Float[Array, "3"]) -> Float[Array, "3"]:
    """``R(q) v`` for a unit quaternion ``q`` (4,) and a vector ``v`` (3,). Returns (3,).

    Uses ``v + 2 w (u × v) + 2 u × (u × v)`` with ``q = (w, u)``.
    """
    w, u = q[0], q[1:]
    uv = jnp.cross(u, v)
    return v + 2.0 * (w * uv + jnp.cross(u, uv))


def quat_to_matrix(q: Float[Array, "4"]) -> Float[Array, "3 3"]:
    """Rotation matrix ``R(q)`` (3, 3) of a unit quaternion ``q`` (4,)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return jnp.stack(
        [
            jnp.stack([1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)]),
            jnp.stack([2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)]),
            jnp.stack([2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)]),
        ]
    )


def matrix_to_quat(R: Float[Array, "3 3"]) -> Float[Array, "4"]:
    """Unit quaternion (4,) of a rotation matrix ``R`` (3, 3), with ``w >= 0`` (Shepperd's method).

    The branch is the largest of ``(trace, R00, R11, R22)`` (i.e. the largest quaternion component, whose
    square is then >= 1/4). The three other candidates are evaluated at a safe argument, so the gradient is
    finite for every rotation, 180-degree rotations and the identity included.
    """
    R00, R11, R22 = R[0, 0], R[1, 1], R[2, 2]
    tr = R00 + R11 + R22
    i = jnp.argmax(jnp.stack([tr, R00, R11, R22]))
    args = jnp.stack([1.0 + tr, 1.0 + 2.0 * R00 - tr, 1.0 + 2.0 * R11 - tr, 1.0 + 2.0 * R22 - tr])
    args = jnp.where(jnp.arange(4, dtype=i.dtype) == i, args, 1.0)
    r = jnp.sqrt(jnp.maximum(args, float(jnp.finfo(R.dtype).tiny)))  # r_k = 2 |q_k| on the chosen branch
    d0, d1, d2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]  # 4 w (x, y, z)
    s01, s02, s12 = R[0, 1] + R[1, 0], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1]  # 4 (xy, xz, yz)
    r0, r1, r2, r3 = 2.0 * r[0], 2.0 * r[1], 2.0 * r[2], 2.0 * r[3]  # 4 |q_k|
    candidates = jnp.stack(
        [
            jnp.stack([0.5 * r[0], d0 / r0, d1 / r0, d2 / r0]),
            jnp.stack([d0 / r1, 0.5 * r[1], s01 / r1, s02 / r1]),
            jnp.stack([d1 / r2, s01 / r2, 0.5 * r[2], s12 / r2]),
            jnp.stack([d2 / r3, s02 / r3, s12 / r3, 0.5 * r[3]]),
        ]
    )
    q = candidates[i]
    return jnp.where(q[0] < 0.0, -q, q)


def quat_from_axis_angle(axis: Float[Array, "3"], angle: Float[ArrayLike, ""]) -> Float[Array, "4"]:
    """Unit quaternion (4,) of a rotation by ``angle`` (scalar, radians) about ``axis`` (3,, normalised here)."""
    n = axis / jnp.sqrt(axis @ axis)
    h = 0.5 * jnp.asarray(angle)
    return jnp.concatenate([jnp.cos(h)[None], jnp.sin(h) * n])


# ----------------------------------------------------------------------------------------------------------
# Exponential / logarithm maps
# ----------------------------------------------------------------------------------------------------------


def quat_exp(theta: Float[Array, "3"]) -> Float[Array, "4"]:
    """Unit quaternion (4,) of the rotation vector ``theta`` (3,): ``(cos(t/2), sin(t/2)/t theta)``, ``t = |theta|``."""
    x = theta @ theta
    return jnp.concatenate([_cos_half(x)[None], _sin_half_over_t(x) * theta])


def quat_log(q: Float[Array, "4"]) -> Float[Array, "3"]:
    """Rotation vector (3,) of the quaternion ``q`` (4,), the shortest one: ``|theta| <= pi``.

    ``q`` and ``-q`` give the same result (``q`` is flipped to ``w >= 0``), and only the direction of ``q``
    matters: ``theta = 2 atan2(|v|, w) v / |v|``, so a non-unit ``q`` (e.g. inside ``jacfwd`` in ambient
    coordinates) is handled consistently. For ``|v| < 0.1 w`` the series of ``2 atan(r)/(r w)`` in
    ``r^2 = |v|^2 / w^2`` is used.
    """
    q = jnp.where(q[0] < 0.0, -q, q)
    w, v = q[0], q[1:]
    vv = v @ v
    small = vv < _Y0_LOG * (w * w)
    w_series = jnp.where(small, w, 1.0)
    y = jnp.where(small, vv / (w_series * w_series), 0.0)
    f_series = (2.0 / w_series) * _horner(y, _C_ATAN)
    s = jnp.sqrt(jnp.where(small, 1.0, vv))
    f_exact = 2.0 * jnp.arctan2(s, w) / s
    return jnp.where(small, f_series, f_exact) * v


def rotvec_to_matrix(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rotation matrix (3, 3) of the rotation vector ``theta`` (3,) (Rodrigues).

    ``I + (sin t / t) Θ + ((1 - cos t)/t²) Θ²`` with ``Θ = skew(theta)``, ``t = |theta|``.
    """
    x = theta @ theta
    T = skew(theta)
    return jnp.eye(3, dtype=theta.dtype) + _sinc(x) * T + _versine_over_x(x) * (T @ T)


def matrix_to_rotvec(R: Float[Array, "3 3"]) -> Float[Array, "3"]:
    """Rotation vector (3,) of the rotation matrix ``R`` (3, 3), with ``|theta| <= pi``."""
    return quat_log(matrix_to_quat(R))


# ----------------------------------------------------------------------------------------------------------
# Lambda(theta) and zeta
# ----------------------------------------------------------------------------------------------------------


def zeta(t2: Float[ArrayLike, ""]) -> Float[Array, ""]:
    """``ζ = (1 - (t/2) cot(t/2)) / t²`` as a function of ``t2 = t²`` (scalar), for ``0 <= t < 2π``.

    Series ``1/12 + t²/720 + t⁴/30240 + ...`` (Bernoulli numbers) for ``t < 2``.
    """
    t2 = jnp.asarray(t2)

    def exact(x):
        h = 0.5 * jnp.sqrt(x)
        return (1.0 - h * jnp.cos(h) / jnp.sin(h)) / x

    return _branch(t2, _X0_WIDE, _C_ZETA, exact)


def dzeta_dt2(t2: Float[ArrayLike, ""]) -> Float[Array, ""]:
    """``dζ/d(t²)`` as a function of ``t2 = t²`` (scalar), for ``0 <= t < 2π``.

    Closed form ``(h cot h + h²/sin²h - 2) / (2 t⁴)`` with ``h = t/2``; series ``1/720 + 2 t²/30240 + ...``
    for ``t < 2``.
    """
    t2 = jnp.asarray(t2)

    def exact(x):
        h = 0.5 * jnp.sqrt(x)
        sh = jnp.sin(h)
        return (h * jnp.cos(h) / sh + h * h / (sh * sh) - 2.0) / (2.0 * x * x)

    return _branch(t2, _X0_WIDE, _C_DZETA, exact)


def Lambda(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """The white paper's ``Λ(θ) = I - ½ Θ + ζ Θ²`` (3, 3) for a rotation vector ``theta`` (3,), ``|θ| < 2π``.

    The derivative of the rotation vector with respect to a LEFT (spatial) spin: if
    ``R(θ') = expm(skew(δω)) R(θ)`` then ``θ' - θ ≈ Λ(θ) δω``. It is the inverse of the left Jacobian
    ``Lambda_inv(θ)``, and ``Λ(0) = I``.
    """
    T = skew(theta)
    return jnp.eye(3, dtype=theta.dtype) - 0.5 * T + zeta(theta @ theta) * (T @ T)


def Lambda_inv(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """The left Jacobian of SO(3) (3, 3), ``Λ(θ)⁻¹ = I + ((1 - cos t)/t²) Θ + ((t - sin t)/t³) Θ²``.

    ``expm(skew(θ + δθ)) ≈ expm(skew(Lambda_inv(θ) δθ)) expm(skew(θ))`` for ``theta`` (3,), ``t = |θ|``.
    """
    x = theta @ theta
    T = skew(theta)
    return jnp.eye(3, dtype=theta.dtype) + _versine_over_x(x) * T + _t_minus_sin_over_t3(x) * (T @ T)
