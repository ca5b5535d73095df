"""Linear (eigenvalue) buckling: critical load factors and buckling modes of a model's loads.

Classical linearized buckling, as in most structural FE codes: the tangent along the linear pre-buckling path
``u(lam) = lam u1`` (``K0 u1 = f``, ``K0`` the tangent at rest, ``f`` the loads at load factor 1) is
``K(lam) = K0 + lam KG + O(lam^2)`` with ``KG = dK/dlam`` at rest (the initial-stress stiffness, and the load
stiffness of dead moments), taken exactly by forward-mode differentiation of the tangent along that path. The
critical load factors solve ``(K0 + lam KG) phi = 0``. The pre-buckling deflection is neglected: where it matters
(shallow arches, snap-through) follow the nonlinear path instead (:func:`corojax.arc_length`), or look at the
tangent at its equilibria.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from . import assembly, validation
from .compilation import relieve_memory_maps
from .linalg import _cholesky_inverse, to_dense
from .model import Model
from .tangents import AbstractTangent, ExactTangent

__all__ = ["Buckling", "linear_buckling"]


class Buckling(eqx.Module):
    """Result of :func:`linear_buckling`.

    **Fields:**
    - ``load_factor`` ``(k,)``: the ``k`` lowest positive critical load factors, ascending (``inf`` where fewer
      than ``k`` exist: the loads, however scaled up, do not buckle those modes; loads reversed in sign may).
    - ``shapes`` ``(k, n_nodes, 6)``: their buckling modes (translations in world axes, rotations in node axes;
      largest entry 1 in absolute value, zero at fixed dofs).
    - ``asymmetry``: ``|KG - KG^T| / |KG|`` (max norms). The loads of a conservative problem give a symmetric
      ``KG``; the symmetric parts are used, so a large value (dead moments off their axes) says the result is an
      approximation.
    - ``success``: ``False`` when the tangent at rest is not positive definite (a mechanism: the structure is not
      held against rigid motion) or the eigenproblem failed; the other fields are then NaN.
    """

    load_factor: Float[Array, " k"]
    shapes: Float[Array, "k nodes 6"]
    asymmetry: Float[Array, ""]
    success: Bool[Array, ""]


@eqx.filter_jit
def _linear_buckling(model: Model, k: int, tangent: AbstractTangent) -> Buckling:
    pattern = model.dofs.pattern()
    zero = jnp.zeros((), model.dtype)
    # about the rest state, or a preload's equilibrium (with_preload: the preload held, its state differentiable)
    x_start, q_start = assembly.start_state(model)
    f = assembly.load_direction(model, q_start)[model.dofs.free.array]

    def tangent_at(du, lam):
        x, q = assembly.apply_increment(model, x_start, q_start, du)
        return to_dense(pattern, assembly.tangent_values(model, x, q, lam, tangent))

    # one evaluation of the tangent at rest and its linearization in (du, lam): K0 first (it fixes the direction
    # u1 = K0^-1 f), then KG = dK along (u1, 1)
    K0, dK = jax.linearize(tangent_at, jnp.zeros_like(f), zero)
    inv = _cholesky_inverse(0.5 * (K0 + K0.T))  # L^-1, K0 = L L^T
    u1 = inv.T @ (inv @ f)
    KG = dK(u1, jnp.ones_like(zero))
    scale = jnp.max(jnp.abs(KG))
    asymmetry = jnp.max(jnp.abs(KG - KG.T)) / jnp.where(scale > 0, scale, 1.0)
    KG = 0.5 * (KG + KG.T)
    # K0 = L L^T: (K0 + lam KG) phi = 0  <=>  (L^-1 (-KG) L^-T) y = y / lam,  phi = L^-T y
    A = -(inv @ KG @ inv.T)
    mu, Y = jnp.linalg.eigh(0.5 * (A + A.T))  # ascending: the largest mu is the lowest positive lam
    mu, Y = mu[::-1][:k], Y[:, ::-1][:, :k]
    tiny = 1e3 * jnp.finfo(model.dtype).eps * jnp.max(jnp.abs(mu))
    load_factor = jnp.where(mu > tiny, 1.0 / jnp.where(mu > tiny, mu, 1.0), jnp.inf)
    phi = inv.T @ Y
    index = jnp.argmax(jnp.abs(phi), axis=0)
    phi = phi / jnp.take_along_axis(phi, index[None, :], axis=0)
    shapes = jax.vmap(lambda p: assembly.expand_free(model, p))(phi.T)
    success = jnp.all(jnp.isfinite(inv)) & jnp.all(jnp.isfinite(mu)) & jnp.all(jnp.isfinite(phi))
    nan = jnp.asarray(jnp.nan, model.dtype)
    return Buckling(
        load_factor=jnp.where(success, load_factor, nan),
        shapes=jnp.where(success, shapes, nan),
        asymmetry=asymmetry,
        success=success,
    )


def linear_buckling(model: Model, k: int = 4, *, tangent: AbstractTangent | None = None) -> Buckling:
    """The ``k`` lowest critical load factors of ``model``'s loads and their buckling modes, by linearized
    (eigenvalue) buckling about the reference state: ``(K0 + lam KG) phi = 0`` (see the module docstring).
    For a preloaded model (:func:`corojax.with_preload`) ``K0`` is the tangent at the preload's equilibrium (the
    preload held, its geometric and load stiffness included) and ``lam`` scales ``model``'s own loads on top: the
    critical live load of a structure under its dead load; derivatives then also reach the preload's state.

    - ``k``: how many (at most the number of free dofs).
    - ``tangent``: the tangent strategy of ``K0`` and ``KG`` (default :class:`~corojax.ExactTangent`).

    Dense (models of up to a few thousand dofs), jit-compiled, differentiable with respect to the model's float
    leaves (distinct critical loads: e.g. ``jax.grad`` of the lowest one for a design). The loads are those of
    ``Scene.add_load`` and ``add_gravity``, scaled together by the load factor; follower loads are refused (their
    stability is lost by flutter, not by a singular tangent: see ``scenes.beck_column``). Returns a
    :class:`Buckling`; a structure not held against rigid motion gives ``success = False``, not an error.

    Under ``vmap``, take the result and its derivative from one ``jax.jvp`` (or ``jax.value_and_grad``) rather than
    a ``linear_buckling`` beside the derivative of another: two independent eigensolvers side by side in one
    vmapped program can meet jaxlib 0.10.2's LAPACK deadlock (see :mod:`corojax.batch`); its own derivatives never
    do.
    """
    if not isinstance(model, Model):
        raise ValueError(f"linear_buckling expects a Model from Scene.build(), got {type(model).__name__}")
    validation.refuse_support_motion(model, "linear_buckling", "its linear path is that of the dead loads only")
    n_free = model.dofs.n_free
    if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= n_free:
        raise ValueError(f"k must be an integer in [1, {n_free}] (free dofs), got {k!r}")
    if model.followers is not None or (model.preload is not None and model.preload.followers is not None):
        raise ValueError(
            "linear_buckling takes dead loads only: this model has follower loads (or its preload has), whose "
            "stability is lost by flutter (look at the eigenvalues of M^-1 K at the loaded state instead)"
        )
    tangent = ExactTangent() if tangent is None else tangent
    if not isinstance(tangent, AbstractTangent):
        raise ValueError(f"tangent must be a tangent strategy such as cj.ExactTangent(), got {tangent!r}")
    relieve_memory_maps()
    return _linear_buckling(model, k, tangent)
