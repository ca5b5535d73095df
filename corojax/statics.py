"""Nonlinear statics: Newton-Raphson under load control with line search and automatic cut-back.

Everything runs in one compiled program (``lax.scan`` over load steps, ``lax.while_loop`` over sub-steps and
Newton iterations), so a second call with other values of the same shapes does not recompile, and a batch of
models can be ``vmap``-ped. Failures come back as a status (``RESULTS``) in the result; ``throw=True`` raises
:class:`SolverError`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from . import assembly
from .linalg import AbstractLinearSolver, default_solver
from .model import Model
from .tangents import AbstractTangent, AutodiffTangent

__all__ = ["RESULTS", "SolverError", "StaticPath", "StaticResult", "solve_static"]


class RESULTS(eqx.Enumeration):
    """Outcome of a solve (a scalar pytree; ``RESULTS[result.status]`` is the message)."""

    successful = ""
    newton_failed = (
        "Newton-Raphson did not converge, even after cutting the load increment back the maximum number of times. "
        "Try more load steps, a larger max_iterations, or arc_length if the load passes a limit point."
    )
    singular_tangent = (
        "The tangent stiffness is singular (the linear solve gave non-finite values): the structure may be a "
        "mechanism (check the supports) or at a bifurcation/limit point (try arc_length)."
    )
    nonfinite_residual = "The residual became non-finite (NaN or inf): check the input values."


class SolverError(RuntimeError):
    """Raised by solvers with ``throw=True``; ``.result`` holds everything computed up to the failure."""

    def __init__(self, message: str, result):
        super().__init__(message)
        self.result = result


class StaticPath(eqx.Module):
    """Converged states at the requested load levels ``k / steps`` (NaN-free; unreached steps repeat the last
    converged state and have ``converged = False``)."""

    load_factor: Float[Array, " steps"]
    x: Float[Array, "steps nodes 3"]
    q: Float[Array, "steps nodes 4"]


class StaticResult(eqx.Module):
    """Result of :func:`solve_static`.

    **Fields:**
    - ``x`` ``(n_nodes, 3)``, ``q`` ``(n_nodes, 4)``: last converged state.
    - ``load_factor``: its load factor (1.0 when successful).
    - ``converged`` ``(steps,)``: whether each requested load level was reached.
    - ``iterations`` ``(steps,)``: Newton iterations spent on each level (all sub-steps together).
    - ``cutbacks`` ``(steps,)``: load-increment halvings on each level.
    - ``residual_norms`` ``(steps, max_iterations + 1)``: ``|r|`` before each Newton iteration of the last
      sub-step of each level, then after the last one (NaN-padded).
    - ``status``: a ``RESULTS`` item; ``message`` gives its text.
    - ``path``: :class:`StaticPath` of the converged levels.
    """

    x: Float[Array, "nodes 3"]
    q: Float[Array, "nodes 4"]
    load_factor: Float[Array, ""]
    converged: Bool[Array, " steps"]
    iterations: Int[Array, " steps"]
    cutbacks: Int[Array, " steps"]
    residual_norms: Float[Array, "steps iters"]
    status: RESULTS
    path: StaticPath

    @property
    def message(self) -> str:
        return RESULTS[self.status]

    @property
    def success(self):
        return self.status == RESULTS.successful


def _increment_norm(model: Model, du: Array) -> Array:
    """Scaled max-norm of a free-dof increment: translations over the model length, rotations in radians."""
    per_node = assembly.expand_free(model, du)
    trans = jnp.max(jnp.abs(per_node[:, :3])) / model.length_scale
    rots = jnp.max(jnp.abs(per_node[:, 3:]))
    return jnp.maximum(trans, rots)


class _Newton(eqx.Module):
    """One Newton-Raphson solve at a fixed load factor (compiled ``while_loop``)."""

    tangent: AbstractTangent
    linear_solver: AbstractLinearSolver
    tol: float
    increment_tol: float
    max_iterations: int
    line_search_steps: int

    def __call__(self, model, solver_state, force_scale, x, q, lam):
        dtype = x.dtype
        r0 = assembly.residual(model, x, q, lam)
        n_hist = self.max_iterations + 1
        hist0 = jnp.full((n_hist,), jnp.nan, dtype).at[0].set(jnp.linalg.norm(r0))
        init = (x, q, r0, jnp.asarray(jnp.inf, dtype), jnp.asarray(0), jnp.asarray(False), RESULTS.successful, hist0)

        roundoff = 100.0 * jnp.finfo(dtype).eps

        def converged(rn, dn):
            # a residual below tol, or an increment at the round-off level (the residual of stiff members under
            # small loads cannot go below eps * stiffness * coordinates, whatever the iteration does)
            return ((rn <= self.tol * force_scale) | (dn <= roundoff)) & (dn <= self.increment_tol)

        def cond(carry):
            _, _, r, dn, it, done, status, _ = carry
            return (~done) & (status == RESULTS.successful) & (it < self.max_iterations)

        def body(carry):
            x, q, r, _, it, _, _, hist = carry
            values = assembly.tangent_values(model, x, q, lam, self.tangent)
            du = self.linear_solver.solve(solver_state, values, -r)
            singular = ~jnp.all(jnp.isfinite(du))
            du = jnp.where(singular, jnp.zeros_like(du), du)

            def trial(alpha):
                xt, qt = assembly.apply_increment(model, x, q, alpha * du)
                rt = assembly.residual(model, xt, qt, lam)
                return xt, qt, rt, jnp.linalg.norm(rt)

            one = jnp.asarray(1.0, dtype)
            xt, qt, rt, rnt = trial(one)
            alpha = one
            if self.line_search_steps > 0:
                # Crisfield's line search on the energy slope s(alpha) = du . r(alpha): s(0) = -du.K du < 0. Keep
                # the full step unless the slope changed sign and grew past |s(0)| / 2; then regula falsi on s.
                s0 = jnp.dot(du, r)
                s1 = jnp.dot(du, rt)
                need = jnp.isfinite(s1) & (s0 < 0.0) & (s1 > 0.5 * jnp.abs(s0))

                def ls_cond(c):
                    k, need, *_ = c
                    return need & (k < self.line_search_steps)

                def ls_body(c):
                    k, _, lo, s_lo, hi, s_hi, _ = c
                    a = jnp.clip(lo - s_lo * (hi - lo) / (s_hi - s_lo), lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
                    cand = trial(a)
                    s = jnp.dot(du, cand[2])
                    up = s > 0.0
                    lo, s_lo = jnp.where(up, lo, a), jnp.where(up, s_lo, s)
                    hi, s_hi = jnp.where(up, a, hi), jnp.where(up, s, s_hi)
                    need = jnp.isfinite(s) & (jnp.abs(s) > 0.5 * jnp.abs(s0))
                    return k + 1, need, lo, s_lo, hi, s_hi, (a, *cand)

                zero = jnp.zeros_like(one)
                init_ls = (jnp.asarray(0), need, zero, s0, one, s1, (one, xt, qt, rt, rnt))
                *_, best = jax.lax.while_loop(ls_cond, ls_body, init_ls)
                alpha, xt, qt, rt, rnt = best
            dn = _increment_norm(model, alpha * du)
            status = RESULTS.where(singular, RESULTS.singular_tangent, RESULTS.successful)
            status = RESULTS.where(~singular & ~jnp.isfinite(rnt), RESULTS.nonfinite_residual, status)
            it = it + 1
            hist = hist.at[it].set(rnt)
            keep = status == RESULTS.successful
            x = jnp.where(keep, xt, x)
            q = jnp.where(keep, qt, q)
            r = jnp.where(keep, rt, r)
            return x, q, r, dn, it, converged(rnt, dn) & keep, status, hist

        x, q, r, dn, it, done, status, hist = jax.lax.while_loop(cond, body, init)
        status = RESULTS.where(done | (status != RESULTS.successful), status, RESULTS.newton_failed)
        return x, q, it, status, hist


def _solve_static(
    model: Model,
    steps: int,
    tangent: AbstractTangent,
    linear_solver: AbstractLinearSolver,
    tol: float,
    increment_tol: float,
    max_iterations: int,
    max_cutbacks: int,
    line_search_steps: int,
) -> StaticResult:
    dtype = model.x0.dtype
    newton = _Newton(tangent, linear_solver, tol, increment_tol, max_iterations, line_search_steps)
    solver_state = linear_solver.init(model.dofs.pattern())
    f_ref = assembly.external_force(model, model.q0, jnp.asarray(1.0, dtype))[model.dofs.free.array]
    f_norm = jnp.linalg.norm(f_ref)
    force_scale = jnp.where(f_norm > 0.0, f_norm, jnp.ones_like(f_norm))
    nominal = 1.0 / steps

    def level(carry, target):
        x, q, lam, dlam, ok = carry

        def sub_cond(c):
            _, _, lam, _, _, ok, *_ = c
            return ok & (lam < target)

        def sub_body(c):
            x, q, lam, dlam, ncut, ok, iters, _, hist = c
            # land exactly on the target (no sliver sub-step from round-off)
            lam_try = jnp.where(target - lam <= dlam * (1.0 + 1e-6), target, lam + dlam)
            xn, qn, it, status, hist = newton(model, solver_state, force_scale, x, q, lam_try)
            good = status == RESULTS.successful
            x = jnp.where(good, xn, x)
            q = jnp.where(good, qn, q)
            lam = jnp.where(good, lam_try, lam)
            dlam = jnp.where(good, jnp.minimum(2.0 * dlam, nominal), 0.5 * dlam)
            ncut = ncut + jnp.where(good, 0, 1)
            ok = good | (ncut <= max_cutbacks)
            return x, q, lam, dlam, ncut, ok, iters + it, status, hist

        hist0 = jnp.full((max_iterations + 1,), jnp.nan, dtype)
        init = (x, q, lam, dlam, jnp.asarray(0), ok, jnp.asarray(0), RESULTS.successful, hist0)
        x, q, lam, dlam, ncut, ok, iters, status, hist = jax.lax.while_loop(sub_cond, sub_body, init)
        reached = ok & (lam >= target)
        status = RESULTS.where(reached | ~ok, status, RESULTS.successful)
        return (x, q, lam, dlam, ok), (reached, iters, ncut, hist, status, lam, x, q)

    targets = jnp.arange(1, steps + 1, dtype=dtype) / steps
    init = (model.x0, model.q0, jnp.asarray(0.0, dtype), jnp.asarray(nominal, dtype), jnp.asarray(True))
    (x, q, lam, _, ok), out = jax.lax.scan(level, init, targets)
    reached, iters, ncut, hist, statuses, lams, xs, qs = out
    # the status of the first level that failed (successful if none did)
    first_fail = jnp.argmin(reached)
    status = RESULTS.where(jnp.all(reached), RESULTS.successful, jax.tree.map(lambda s: s[first_fail], statuses))
    return StaticResult(
        x=x,
        q=q,
        load_factor=lam,
        converged=reached,
        iterations=iters,
        cutbacks=ncut,
        residual_norms=hist,
        status=status,
        path=StaticPath(load_factor=lams, x=xs, q=qs),
    )


_solve_static_jit = eqx.filter_jit(_solve_static)


def solve_static(
    model: Model,
    steps: int = 10,
    *,
    tangent: AbstractTangent = AutodiffTangent(),
    linear_solver: AbstractLinearSolver | None = None,
    tol: float = 1e-8,
    increment_tol: float = 1e-6,
    max_iterations: int = 25,
    max_cutbacks: int = 10,
    line_search_steps: int = 0,
    throw: bool = True,
) -> StaticResult:
    """Nonlinear static equilibrium under dead loads scaled by a load factor from 0 to 1.

    **Arguments:**
    - ``model``: a built :class:`~corojax.model.Model`.
    - ``steps``: number of equal load levels ``k / steps``; each is reached by Newton-Raphson, cutting the
      increment in half on failure (at most ``max_cutbacks`` times per level) and growing it back after success.
    - ``tangent``: :class:`~corojax.AutodiffTangent` (default: exact, quadratic convergence),
      :class:`~corojax.CRFTangent` or :class:`~corojax.SymmetricCRFTangent`.
    - ``linear_solver``: default :func:`corojax.linalg.default_solver` (dense for small, sparse direct above).
    - ``tol``: converged when ``|r| <= tol * |f_ref|`` (2-norm over free dofs, reference load at factor 1; 1
      if there is no load) AND the last increment ``<= increment_tol`` (max-norm, translations divided by the
      model's length scale, rotations in radians). An increment below ``100 eps`` also counts as converged: the
      residual has then reached its round-off floor.
    - ``max_iterations``: Newton iterations per attempt.
    - ``line_search_steps``: at most this many regula-falsi steps of Crisfield's energy line search (on
      ``s(alpha) = du . r(x + alpha du)``, used when the full step overshoots by ``s(1) > |s(0)| / 2``). Off (0)
      by default: with the exact tangent the full Newton step converges faster on CR beams, whose first
      iteration of a large load step typically overshoots in the axial dofs and then converges quadratically
      (measured: end-moment roll-up 8 vs 12 iterations per step, 45-degree bend 6 vs 9-23).
    - ``throw``: raise :class:`SolverError` (carrying the result) when the solve fails; with ``False`` the
      failure is only reported in ``status`` (use this under ``vmap``).

    **Returns:** a :class:`StaticResult`.
    """
    if not isinstance(model, Model):
        raise ValueError(f"solve_static expects a Model from Scene.build(), got {type(model).__name__}")
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if not isinstance(tangent, AbstractTangent):
        raise ValueError(f"tangent must be a corojax tangent strategy (e.g. cj.AutodiffTangent()), got {tangent!r}")
    if linear_solver is None:
        linear_solver = default_solver()
    result = _solve_static_jit(
        model,
        steps,
        tangent,
        linear_solver,
        float(tol),
        float(increment_tol),
        int(max_iterations),
        int(max_cutbacks),
        int(line_search_steps),
    )
    if throw:
        result = _raise_if_failed(result)
    return result


def _raise_if_failed(result):
    status = result.status
    if status.is_traced():
        return status.error_if(result, status != RESULTS.successful)
    if not bool(status == RESULTS.successful):
        raise SolverError(f"{RESULTS[status]} (reached load factor {float(result.load_factor):.6g})", result)
    return result
