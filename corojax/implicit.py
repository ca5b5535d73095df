"""Implicit differentiation of static equilibria: exact first derivatives without differentiating Newton.

An equilibrium ``(x*, q*)`` solves ``r(x*, q*; theta) = 0`` on the free dofs, where ``theta`` is every float leaf of
the :class:`~corojax.model.Model` (section constants, reference geometry, supports, loads). Near ``(x*, q*)`` write
the state in the increment coordinates of ``design.md``,

    x = xb(theta) + dx,    q = qb(theta) exp(dphi)          (dphi in node axes, only on free dofs)

with the base state ``(xb, qb)`` equal to ``(x*, q*)`` at the solved ``theta``, except that supported dofs follow
the model: fixed translations are ``x* + (s(theta) - s*)`` with ``s = x0 + lam d`` (``d`` a prescribed support
displacement, zero by default); nodes with a fixed rotation dof carry ``S(theta) S*^-1 q*`` with ``S = q0`` or, for a
prescribed support rotation ``a``, ``exp(lam a) q0`` (a support that turns turns the node with it; a hinge keeps
its free angle). For a preloaded model (:func:`corojax.with_preload`) the preload's state takes the place of
``x0, q0`` there (the supports start where the stage before left them). The implicit function theorem gives the
derivative of the increment ``u = (dx, dphi)`` at
``u = 0``,

    du/dtheta = -K^-1 dr/dtheta,     K = dr/du   (the EXACT tangent: ExactTangent + load stiffness),

whatever tangent Newton used, and the state derivative follows from the chain rule through ``xb, qb`` and the
increment map. :func:`equilibrium` wraps this as a ``jax.custom_jvp`` whose primal is the identity on ``(x*, q*)``:
the values are bit-identical to the solve and cost nothing extra when nothing is differentiated. Its tangent rule
is linear in the parameter tangents (a JVP of the residual, one ``lax.custom_linear_solve`` with ``K`` through the
model's linear solver, a JVP of the state map), so JAX transposes it for reverse mode: ``jax.grad``/``jacrev`` cost
one residual VJP plus one transposed solve with ``K`` (and one assembly of ``K``); ``jax.jvp``/``jacfwd`` one
solve per tangent. ``vmap`` and ``jit`` compose with both.

Limits: first derivatives only (``K`` enters as a constant, so second derivatives miss its variation); the load
factor ``lam`` is held fixed (it is not a function of ``theta``); the derivative is that of the equilibrium that
was found, valid where ``K`` is regular (it is NaN at a singular tangent: limit points, bifurcations); it is
meaningful only for states that converged (``result.status``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, Float

from . import assembly
from . import rotations as rot
from .linalg import AbstractLinearSolver
from .model import Model
from .tangents import ExactTangent

__all__ = ["equilibrium"]


def _base_state(model: Model, x_star, q_star, model_star: Model, lam):
    """State with the supported dofs following the supports of ``model`` at load factor ``lam`` (equal to
    ``(x*, q*)`` when ``model`` is the solved ``model_star``): fixed translations shift with ``x0`` and the prescribed
    support displacements, nodes with a fixed rotation dof are turned by ``s s*^-1`` with ``s`` the support frame
    (``q0``, or ``exp(lam rotation) q0`` for a prescribed rotation; module docstring)."""
    fixed = model.dofs.eliminated
    # supports sit at the reference state (or a preload's state: where the stage before left them), moved by the
    # prescribed motion
    xs, qs = assembly.support_state(model, *assembly.start_state(model), lam)
    xs_star, qs_star = assembly.support_state(model_star, *assembly.start_state(model_star), lam)
    x = x_star + jnp.asarray(fixed[:, :3], model.dtype) * (xs - xs_star)
    turned = np.nonzero(fixed[:, 3:].any(axis=1))[0]
    q = q_star
    if turned.size:
        turn = jax.vmap(lambda a, b: rot.quat_mul(a, rot.quat_conj(b)))(qs[turned], qs_star[turned])
        q = q.at[turned].set(jax.vmap(rot.quat_mul)(turn, q_star[turned]))
    return x, q


@jax.custom_jvp
def equilibrium(
    model: Model,
    x: Float[Array, "nodes 3"],
    q: Float[Array, "nodes 4"],
    load_factor: Float[Array, ""],
    linear_solver: AbstractLinearSolver,
) -> tuple[Float[Array, "nodes 3"], Float[Array, "nodes 4"]]:
    """``(x, q)`` unchanged, differentiable in ``model`` by the implicit function theorem (module docstring).

    **Arguments:**
    - ``model``: the model whose float leaves carry the derivatives.
    - ``x`` ``(n_nodes, 3)``, ``q`` ``(n_nodes, 4)``: an equilibrium of ``model`` at ``load_factor`` (computed
      without derivatives, e.g. by Newton on ``jax.lax.stop_gradient(model)``); their own tangents are ignored.
    - ``load_factor``: scalar load factor of that equilibrium (held fixed).
    - ``linear_solver``: solves the tangent system (its ``init`` state is made here).

    **Returns:** ``(x, q)``, the same values.
    """
    return x, q


def jvp_live(fun, primals: tuple, tangents: tuple):
    """``jax.jvp(fun, primals, tangents)`` for tangents that may hold :class:`~jax.custom_derivatives.SymbolicZero`
    leaves (the tangent rules of ``custom_jvp(..., symbolic_zeros=True)``): only the other leaves are
    differentiated; the rest enter ``fun`` as constants. Returns ``(fun(*primals), tangent of the output)`` (zeros
    when every tangent is symbolic).

    Why: a rule given dense zeros differentiates along every leaf of its inputs (all section constants, the
    reference geometry, the supports...), and an un-jitted ``jax.grad``, whose forward part JAX compiles apart
    with those zeros as known values, compiles every one of those products: a 6-element cantilever's
    ``jax.grad`` of ``solve_static`` took 31-35 s (that forward part 51,000 operations, against 14,800 for the
    whole ``jit(grad)`` program), 19-21 s with this."""
    is_zero = lambda t: isinstance(t, SymbolicZero)  # noqa: E731
    leaves, treedef = jax.tree.flatten(primals)
    dleaves = jax.tree.flatten(tangents, is_leaf=is_zero)[0]
    if len(dleaves) != len(leaves):
        raise ValueError(f"jvp_live: {len(leaves)} primal leaves but {len(dleaves)} tangent leaves")
    live = [i for i, t in enumerate(dleaves) if not is_zero(t)]

    def call(values):
        full = list(leaves)
        for i, v in zip(live, values):
            full[i] = v
        return fun(*jax.tree.unflatten(treedef, full))

    values = [leaves[i] for i in live]
    if not live:
        out = call(values)
        return out, jax.tree.map(jnp.zeros_like, out)
    return jax.jvp(call, (values,), ([dleaves[i] for i in live],))


def _equilibrium_jvp(primals, tangents):
    """Tangent rule of :func:`equilibrium` (``symbolic_zeros=True``): only the model leaves whose tangent is not a
    symbolic zero are differentiated (:func:`jvp_live`)."""
    model, x_star, q_star, lam, linear_solver = primals
    dmodel = tangents[0]
    du0 = jnp.zeros((model.dofs.n_free,), model.dtype)

    def state(m, du):
        xb, qb = _base_state(m, x_star, q_star, model, lam)
        return assembly.apply_increment(m, xb, qb, du)

    def residual(m):
        return assembly.residual(m, *state(m, du0), lam)

    _, dr = jvp_live(residual, (model,), (dmodel,))
    K = assembly.tangent_values(model, x_star, q_star, lam, ExactTangent())
    solver_state = linear_solver.init(model.dofs.pattern())
    du = -linear_solver.solve(solver_state, K, dr)
    _, (dx, dq) = jvp_live(state, (model, du0), (dmodel, du))
    return (x_star, q_star), (dx, dq)


equilibrium.defjvp(_equilibrium_jvp, symbolic_zeros=True)
