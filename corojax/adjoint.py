"""Exact derivatives of time steps: the implicit step rule and the checkpointed fixed-step march of HHT.

**Implicit step.** An implicit time step solves ``R(u_{n+1}; u_n, theta) = 0`` for the new configuration by
Newton; ``theta`` is every float the residual closes over (the Model's leaves, damping coefficients, ``alpha``,
the state of step n, ``dt``). :func:`implicit_step` runs Newton on ``jax.lax.stop_gradient``-ed inputs (it is never
differentiated) and returns its solution through a ``jax.custom_jvp`` whose primal is the identity (no cost when
nothing is differentiated) and whose tangent is the implicit function theorem in the increment coordinates
``(dx, dphi)`` of ``design.md``::

    du = -K^-1 dR/dtheta,     K = dR/du   (the EXACT effective tangent: autodiff stiffness + inertia + damping)

solved through the model's linear solver (``lax.custom_linear_solve``), then pushed through the map from the
increment to everything the step returns (positions, quaternions, rates, forces). The rule is linear in the
tangents, so JAX transposes it for reverse mode; derivatives are exact whichever stiffness tangent Newton used.

**Checkpointed march** (:class:`CheckpointAdjoint`, ``HHT(adjoint=...)``): ``lax.while_loop`` is not
reverse-differentiable, so the adaptive cut-back march cannot be transposed. With an adjoint the steps are fixed
(``dt``, no cut-backs) and run in ``lax.scan`` of static length: one scan over the saved rows, and the steps
between two rows in ``levels`` nested scans whose bodies are ``jax.checkpoint``-ed, in the spirit of diffrax's
``RecursiveCheckpointAdjoint``. Reverse mode then stores the state at every row and, while it runs back through
one row block, about ``levels * s^(1/levels)`` states and one step's linearization (``s`` steps per row), at the
cost of ``levels`` extra forward passes; memory does not grow with the number of steps beyond the saved rows.
A Newton failure stops the march (later rows repeat the last state) and is reported by the status.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp

from . import progress
from .implicit import jvp_live
from .linalg import AbstractLinearSolver, SparsityPattern
from .progress import AbstractProgressMeter, NoProgressMeter
from .statics import RESULTS

__all__ = ["CheckpointAdjoint", "implicit_step", "nested_scan", "march_fixed"]


class CheckpointAdjoint(eqx.Module):
    """Reverse-mode differentiable HHT (``cj.HHT(adjoint=cj.CheckpointAdjoint(levels=2))``): fixed steps of
    ``dt`` (no cut-backs) in ``lax.scan`` with ``jax.checkpoint`` (module docstring).

    **Arguments:**
    - ``levels`` (default 2): nesting depth of the checkpoints between two saved rows. ``0``: no checkpoints
      (every step's linearization is stored: memory grows with the number of steps, no recomputation); ``1``: each
      row block is recomputed once in the backward pass (memory ~ steps per row); ``k``: ``k`` nested levels,
      memory ~ ``k (steps per row)^(1/k)`` states, ``k`` recomputations.
    """

    levels: int = eqx.field(default=2, static=True)

    def __check_init__(self):
        if not (isinstance(self.levels, int) and self.levels >= 0):
            raise ValueError(f"CheckpointAdjoint levels must be a non-negative integer, got {self.levels!r}")


class _StepRule(eqx.Module):
    """What the tangent rule of :func:`implicit_step` needs besides the arrays (static)."""

    post: Callable = eqx.field(static=True)
    tangent: Callable = eqx.field(static=True)
    linear_solver: AbstractLinearSolver
    pattern: SparsityPattern
    n_free: int = eqx.field(static=True)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _identity(rule: _StepRule, solution, post_consts, tangent_consts):
    return solution


def _identity_jvp(rule, primals, tangents):
    """Tangent rule (``symbolic_zeros=True``): only the constants with a tangent are differentiated
    (:func:`corojax.implicit.jvp_live`)."""
    solution, post_consts, tangent_consts = primals
    _, dpost, _ = tangents
    du0 = jnp.zeros((rule.n_free,), jax.tree.leaves(solution)[0].dtype)
    _, dr = jvp_live(lambda c: rule.post(du0, *c)[0], (post_consts,), (dpost,))
    K = rule.tangent(*tangent_consts)
    du = -rule.linear_solver.solve(rule.linear_solver.init(rule.pattern), K, dr)
    _, dsolution = jvp_live(lambda c, u: rule.post(u, *c)[1], (post_consts, du0), (dpost, du))
    return solution, dsolution


_identity.defjvp(_identity_jvp, symbolic_zeros=True)


def implicit_step(
    newton: Callable,
    post: Callable,
    tangent: Callable,
    linear_solver: AbstractLinearSolver,
    pattern: SparsityPattern,
    n_free: int,
):
    """One implicit step with exact derivatives by the implicit function theorem (module docstring).

    **Arguments** (closures over the step's inputs and the model; their floats carry the derivatives):
    - ``newton() -> (solution, extra)``: the Newton solve; run on ``stop_gradient``-ed inputs. ``solution`` is a
      pytree of float arrays (e.g. ``x, q`` and the rates), ``extra`` anything else (iterations, status).
    - ``post(solution, du) -> (r, solution)``: the free-dof residual ``(n_free,)`` and the solution at the
      configuration moved from Newton's by the free-dof increment ``du`` ``(n_free,)``; equal to Newton's at
      ``du = 0``.
    - ``tangent(solution) -> K``: the exact ``dr/du`` at ``du = 0``, values ``(nnz,)`` on ``pattern``.
    - ``linear_solver``, ``pattern``, ``n_free``: the solver of the tangent system and its sparsity pattern.

    **Returns:** ``(solution, extra)``, the values of ``newton``.
    """
    newton_c, newton_consts = jax.closure_convert(newton)
    solution, extra = newton_c(*jax.lax.stop_gradient(newton_consts))
    solution = jax.lax.stop_gradient(solution)
    du0 = jnp.zeros((n_free,), jax.tree.leaves(solution)[0].dtype)
    post_c, post_consts = jax.closure_convert(lambda du: post(solution, du), du0)
    tangent_c, tangent_consts = jax.closure_convert(lambda: tangent(solution))
    rule = _StepRule(post_c, tangent_c, linear_solver, pattern, n_free)
    return _identity(rule, solution, post_consts, tangent_consts), extra


def nested_scan(step: Callable, carry, n: int, levels: int):
    """``n`` applications of ``step(carry) -> carry`` (``n`` static) in ``levels`` nested ``lax.scan``\\ s whose
    bodies are ``jax.checkpoint``-ed (``levels <= 1``: one plain scan). Reverse mode stores about
    ``levels n^(1/levels)`` carries and recomputes the steps ``levels - 1`` times."""
    if n == 0:
        return carry
    if levels <= 1 or n == 1:
        return jax.lax.scan(lambda c, _: (step(c), None), carry, None, length=n)[0]
    m = math.ceil(n ** ((levels - 1) / levels))  # steps per chunk at this level
    k, rest = divmod(n, m)
    chunk = jax.checkpoint(lambda c: nested_scan(step, c, m, levels - 1), prevent_cse=False)
    carry = jax.lax.scan(lambda c, _: (chunk(c), None), carry, None, length=k)[0]
    if rest:
        carry = jax.checkpoint(lambda c: nested_scan(step, c, rest, levels - 1))(carry)
    return carry


def march_fixed(newton, bookkeeping, start, aux0, dt, n_save: int, save_every: int, levels: int,
                meter: AbstractProgressMeter = NoProgressMeter()):
    """Fixed steps of ``dt`` (no cut-backs), ``save_every`` per saved row, ``n_save`` rows, checkpointed for
    reverse mode with ``levels`` (:class:`CheckpointAdjoint`); same ``newton``/``bookkeeping`` interface and rows
    as :func:`corojax.dynamics._march`. After a failed step the state is held (later rows repeat it, not reached);
    the row of the failure carries its status (a Newton failure reads ``step_failed``). ``meter`` is told the
    fraction of the horizon done after each saved row."""
    dtype = start.x.dtype
    horizon = n_save * save_every * dt

    def step(c):
        state, aux, book, t, k, alive, iters, status = c
        t0, t1 = k.astype(dtype) * dt, (k + 1).astype(dtype) * dt
        new, aux1, it, st = newton(state, aux, dt, t1)
        good = alive & (st == RESULTS.successful)
        book1 = bookkeeping(book, state, new, dt, t0, t1)
        keep = lambda a, b: jax.tree.map(lambda u, w: jnp.where(good, u, w), a, b)  # noqa: E731
        failed = RESULTS.where(st == RESULTS.newton_failed, RESULTS.step_failed, st)
        status = RESULTS.where(alive & ~good, failed, status)
        return (keep(new, state), keep(aux1, aux), keep(book1, book), jnp.where(good, t1, t), k + 1, good,
                iters + jnp.where(alive, it, 0), status)

    def block(c):
        return nested_scan(step, c, save_every, levels)

    if levels > 0:
        block = jax.checkpoint(block, prevent_cse=False)

    def row(carry, _):
        state, aux, book, t, k, alive = carry
        zero = jnp.asarray(0)
        state, aux, book, t, k, ok, iters, status = block((state, aux, book, t, k, alive, zero, RESULTS.successful))
        progress.report(meter, jnp.where(ok, t / horizon, 1.0))
        return (state, aux, book, t, k, ok), (state, book, t, ok, iters, zero, status)

    book0 = (jnp.zeros((), dtype), jnp.zeros((), dtype))
    carry0 = (start, aux0, book0, jnp.zeros((), dtype), jnp.asarray(0), jnp.asarray(True))
    _, outs = jax.lax.scan(row, carry0, None, length=n_save)
    return outs
