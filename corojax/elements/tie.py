"""Rigid tie of a point node to a rotational node by a stiff co-rotated spring (a penalty link).

A link joins a rotational node ``b`` (position ``x_b``, frame ``R_b``) and a point node ``s`` (position ``x_s``).
At the reference the point sits at ``x_s = x_b + R_b d`` with ``d`` the offset in ``b``'s node axes; the link
measures the gap of the current point from where the rigid body of node ``b`` would carry it::

    e = x_s - x_b - R_b d,     energy = k / 2 |e|^2

Rigid motions of the pair leave ``e = 0`` (objective: zero force at any rotation); a set of links from one
beam node to the nodes of a solid face clamps the beam into the solid (``Scene.tie``). ``k`` [force / length] is
a penalty: the tie is rigid to a relative error of about ``(stiffness of the solid at the face) / k``.

Generalized forces are conjugate to the increments ``(dx_b, dphi_b, dx_s)`` with ``R_b <- R_b exp(dphi_b)``
(world forces, node-axis moment at ``b``), the convention of the beams. Arguments of the functions:

- ``xb`` (3,), ``qb`` (4,): the rotational node's position (world) and unit quaternion (node to world).
- ``xs`` (3,): the point node's position (world).
- ``offset`` (3,): ``d``, in ``b``'s node axes [length]; ``stiffness``: ``k`` (scalar).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import rotations as rot

__all__ = ["gap", "energy", "internal_force", "tangent", "autodiff_tangent"]

Vector3 = Float[Array, "3"]


def gap(xb: Vector3, qb: Float[Array, "4"], xs: Vector3, offset: Vector3) -> Vector3:
    """``e = x_s - x_b - R_b d`` (3,), world axes [length]."""
    return xs - xb - rot.quat_rotate(qb, offset)


def energy(xb, qb, xs, offset, stiffness) -> Float[Array, ""]:
    """``k / 2 |e|^2`` [force * length]."""
    e = gap(xb, qb, xs, offset)
    return 0.5 * stiffness * jnp.dot(e, e)


def internal_force(xb, qb, xs, offset, stiffness) -> Float[Array, "9"]:
    """Gradient of :func:`energy` with respect to ``(dx_b, dphi_b, dx_s)`` (9,), in closed form:
    ``(-k e, k (R_b^T e) x d, k e)``."""
    e = gap(xb, qb, xs, offset)
    f = stiffness * e
    m = jnp.cross(rot.quat_rotate(rot.quat_conj(qb), f), offset)
    return jnp.concatenate([-f, m, f])


def tangent(xb, qb, xs, offset, stiffness) -> Float[Array, "9 9"]:
    """Exact ``d f / d(dx_b, dphi_b, dx_s)`` (9, 9), in closed form (not symmetric away from ``e = 0``: the
    node-frame moment turns with the frame).

    With ``G = d e / d(dx_b, dphi_b, dx_s) = [-I, R_b skew(d), I]`` and ``g = R_b^T e``:
    ``K = k G^T G`` plus, in the moment rows and ``dphi_b`` columns, the turn of the frame at fixed ``e``
    (``d(R_b^T e) = -dphi x g``): ``-k skew(d) skew(g)``.
    """
    R = rot.quat_to_matrix(qb)
    eye = jnp.eye(3, dtype=xb.dtype)
    Sd = rot.skew(offset)
    G = jnp.concatenate([-eye, R @ Sd, eye], axis=1)  # (3, 9)
    g = R.T @ gap(xb, qb, xs, offset)
    K = stiffness * G.T @ G
    # moment rows: m = k g x d = -k skew(d) g; d g = R^T de - dphi x g = R^T de + skew(g) dphi
    K = K.at[3:6, 3:6].add(-stiffness * Sd @ rot.skew(g))
    return K


def autodiff_tangent(xb, qb, xs, offset, stiffness) -> Float[Array, "9 9"]:
    """``jax.jacfwd`` of :func:`internal_force` over the increments (9, 9) (the reference for :func:`tangent`)."""

    def f(du):
        qq = rot.quat_mul(qb, rot.quat_exp(du[3:6]))
        return internal_force(xb + du[:3], qq, xs + du[6:], offset, stiffness)

    return jax.jacfwd(f)(jnp.zeros((9,), xb.dtype))
