"""Nonlinear statics: Newton-Raphson under load control with line search and automatic cut-back.

Everything runs in one compiled program (``lax.scan`` over load steps, ``lax.while_loop`` over sub-steps and
Newton iterations), so a second call with other values of the same shapes does not recompile, and a batch of
models can be ``vmap``-ped. Failures come back as a status (``RESULTS``) in the result; ``throw=True`` raises
:class:`SolverError`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from . import assembly, progress, validation
from .compilation import relieve_memory_maps
from .implicit import equilibrium
from .linalg import AbstractLinearSolver, default_solver
from .model import Model
from .progress import AbstractProgressMeter, NoProgressMeter
from .tangents import AbstractTangent, ExactTangent

__all__ = ["RESULTS", "SolverError", "StaticPath", "StaticResult", "solve_static", "ArcLengthPath", "arc_length"]


class RESULTS(eqx.Enumeration):
    """Outcome of a solve (a scalar pytree; ``RESULTS[result.status]`` is the message)."""

    successful = ""
    newton_failed = (
        "Newton-Raphson did not converge, even with the load increment cut back to its smallest (max_cutbacks). "
        "Try more load steps, a larger max_iterations, second_order=True (solve_static: fine meshes under large "
        "rotations), or arc_length if the load passes a limit point."
    )
    singular_tangent = (
        "The tangent stiffness is singular (the linear solve gave non-finite values): the structure may be a "
        "mechanism (check the supports) or at a bifurcation/limit point (try arc_length), or too ill-conditioned "
        "for the working precision (e.g. tens of thousands of short elements in one bent chain)."
    )
    nonfinite_residual = "The residual became non-finite (NaN or inf): check the input values."
    invalid_model = (
        "The model holds invalid values (non-finite coordinates, loads, velocities or section or material "
        "constants, a non-positive section constant, E or tie stiffness, nu outside (-1, 0.5), a negative density "
        "or mass, or a non-unit quaternion). They were traced (the scene was built "
        "under jit/vmap/grad), so Scene.build() could not refuse them: check the values passed to the Scene."
    )
    step_failed = (
        "A time step did not converge, even halved down to its smallest (dt / 2^max_cutbacks). Try a "
        "smaller dt, numerical damping (HHT alpha < 0), or more Newton iterations (max_iterations)."
    )
    max_steps_reached = (
        "The ODE solver reached its maximum number of steps before the end time. Increase max_steps of "
        "cj.Diffrax, loosen the tolerances, or use cj.HHT for stiff structures."
    )
    integration_failed = (
        "The ODE solver failed (step size underflow, non-finite values, or the implicit stages did not "
        "converge). Check the input values, tighten the root finder, or use cj.HHT."
    )
    precision_insufficient = (
        "The working precision cannot resolve this model: at a state the Newton iterations accepted, one Newton "
        "correction computed in float64 was larger than increment_tol (the model's tangent is too ill-conditioned "
        "for float32, e.g. hundreds of short elements in one chain). Build the scene in float64."
    )


class SolverError(RuntimeError):
    """Raised by solvers with ``throw=True``; ``.result`` holds everything computed up to the failure."""

    def __init__(self, message: str, result):
        super().__init__(message)
        self.result = result


class _Outcome(eqx.Module):
    """Results carrying a ``status``: ``message`` is its text, ``success`` whether it is ``successful``."""

    status: eqx.AbstractVar[RESULTS]

    @property
    def message(self) -> str:
        return RESULTS[self.status]

    @property
    def success(self):
        return self.status == RESULTS.successful


def _force_scale(model: Model) -> Array:
    """Norm of the reference load on the free dofs (at load factor 1), or 1 when there is no load. With a
    prescribed support motion, the larger of it and the norm of ``dr/dlam`` at rest (the free-dof forces of the
    support motion at load factor 1, by its linear response, and of the loads)."""
    one = jnp.asarray(1.0, model.dtype)
    f_ref = assembly.external_force(model, model.q0, one)[model.dofs.free.array]
    f_norm = jnp.linalg.norm(f_ref)
    if model.supports is not None:
        def residual_at(lam):
            return assembly.residual(model, *assembly.support_state(model, *assembly.start_state(model), lam), lam)

        _, dr = jax.jvp(residual_at, (jnp.zeros_like(one),), (one,))
        f_norm = jnp.maximum(f_norm, jnp.linalg.norm(dr))
    return jnp.where(f_norm > 0.0, f_norm, jnp.ones_like(f_norm))


class StaticPath(eqx.Module):
    """Converged states at the requested load levels ``k / steps`` (NaN-free; unreached steps repeat the last
    converged state and have ``converged = False``)."""

    load_factor: Float[Array, " steps"]
    x: Float[Array, "steps nodes 3"]
    q: Float[Array, "steps nodes 4"]


class StaticResult(_Outcome):
    """Result of :func:`solve_static`.

    **Fields:**
    - ``x`` ``(n_nodes, 3)``, ``q`` ``(n_nodes, 4)``: last converged state.
    - ``load_factor``: its load factor (1.0 when successful).
    - ``converged`` ``(steps,)``: whether each requested load level was reached.
    - ``iterations`` ``(steps,)``: Newton iterations spent on each level (all sub-steps together).
    - ``cutbacks`` ``(steps,)``: load-increment halvings on each level (all of them; ``max_cutbacks`` limits
      the depth below the nominal increment, not this count).
    - ``substeps`` ``(steps,)``: converged load increments on each level (1 where no attempt failed; the load
      steps a solve really took are ``substeps.sum()``). ``None`` in results saved before it existed.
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
    substeps: Int[Array, " steps"] | None = None


def _converged(rn, dn, force_scale, tol: float, increment_tol: float):
    """Residual below ``tol * force_scale``, or increment at the round-off level (the residual of stiff members
    under small loads cannot go below eps * stiffness * coordinates), AND increment below ``increment_tol``."""
    roundoff = 100.0 * jnp.finfo(jnp.result_type(rn)).eps
    return ((rn <= tol * force_scale) | (dn <= roundoff)) & (dn <= increment_tol)


def _in_float64(tree):
    """``tree`` (a model, a state) with its floating-point leaves cast to float64 (the same, already rounded values)."""
    return jax.tree.map(lambda a: a.astype(jnp.float64) if eqx.is_inexact_array(a) else a, tree)


def _precision_check_model(model: Model) -> Model | None:
    """The float64 copy of a model below float64 that its solves confirm their levels with; None for float64."""
    return _in_float64(model) if jnp.finfo(model.dtype).eps > jnp.finfo(jnp.float64).eps else None


def _state_in_float64(x, q):
    """A state of a below-float64 solve in float64, its quaternions renormalized at float64 round-off."""
    x, q = _in_float64((x, q))
    return x, q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def default_tolerances(dtype, tol: float | None = None, increment_tol: float | None = None) -> tuple[float, float]:
    """Newton tolerances for a model of ``dtype``, the given ones where not None: ``tol = max(1e-8, 1e3 eps)``,
    ``increment_tol = max(1e-6, 1e2 eps)`` (float64: 1e-8 and 1e-6; float32: 1.2e-4 and 1.2e-5, which its
    round-off can reach)."""
    eps = float(jnp.finfo(dtype).eps)
    tol = max(1e-8, 1e3 * eps) if tol is None else float(tol)
    increment_tol = max(1e-6, 1e2 * eps) if increment_tol is None else float(increment_tol)
    return tol, increment_tol


def _increment_norm(model: Model, du: Array) -> Array:
    """Scaled max-norm of a free-dof increment: translations over the model length, rotations in radians."""
    per_node = assembly.expand_free(model, du)
    trans = jnp.max(jnp.abs(per_node[:, :3])) / model.length_scale
    rots = jnp.max(jnp.abs(per_node[:, 3:]))
    return jnp.maximum(trans, rots)


# Chebyshev's correction is used only while it is at most this fraction of the Newton step it corrects (scaled
# max-norms): a larger one means the Taylor series of the update is not converging there
_SECOND_ORDER_LIMIT = 0.5


def _residual_along(model: Model, x, q, lam, du: Float[Array, " free"], dlam=None):
    """``t -> r(x, q (+) t du, lam + t dlam)``: the free-dof residual after the update ``t du`` (as
    :func:`corojax.assembly.apply_increment` applies it) and the load factor ``lam + t dlam`` (``dlam`` None: 0)."""

    def along(t):
        xt, qt = assembly.apply_increment(model, x, q, t * du)
        return assembly.residual(model, xt, qt, lam if dlam is None else lam + t * dlam)

    return along


def _residual_curvature(model: Model, x, q, lam, du: Float[Array, " free"], dlam=None) -> Float[Array, " free"]:
    """Second derivative ``d^2/dt^2 r(x, q (+) t du, lam + t dlam)`` at ``t = 0`` of the free-dof residual along the
    update ``t du`` (applied as in :func:`corojax.assembly.apply_increment`: positions added, rotations composed in
    the node frames) and the load factor ``lam + t dlam`` (``dlam`` None: fixed): central differences at ``t = +-h``,
    ``h = eps^(1/3)``, of the exact first derivative (forward mode; one copy of it in the program, looped over the
    two points), relative error ~1e-10 in float64. Forward over forward autodiff is exact, but alone it compiled in
    9.2 s against 4.3 s for this on the 45-degree bend (the two points as two separate calls: 7.4 s)."""
    one = jnp.ones((), du.dtype)
    h = float(jnp.finfo(du.dtype).eps) ** (1.0 / 3.0)
    along = _residual_along(model, x, q, lam, du, dlam)

    def slope(t):
        return jax.jvp(along, (t,), (one,))[1]

    up, down = jax.lax.map(slope, jnp.asarray([h, -h], du.dtype))
    return (up - down) / (2.0 * h)


class _Newton(eqx.Module):
    """One Newton-Raphson solve at a fixed load factor (compiled ``while_loop``).

    Each pass evaluates the residual and the tangent at the current state from one pass of the element kernels
    (:func:`corojax.assembly.residual_and_tangent`: one copy of them in the compiled program, and no separate
    residual evaluation per iteration), tests convergence, and otherwise solves for and applies the correction
    (skipped by a ``lax.cond`` once converged). An attempt with ``k`` iterations makes ``k + 1`` passes.
    """

    tangent: AbstractTangent
    linear_solver: AbstractLinearSolver
    tol: float
    increment_tol: float
    max_iterations: int
    line_search_steps: int
    second_order: bool

    def __call__(self, model, solver_state, force_scale, x, q, lam):
        dtype = x.dtype
        # the prescribed support motion at this load factor (the free dofs start where the last level left them)
        x, q = assembly.support_state(model, x, q, lam)
        hist0 = jnp.full((self.max_iterations + 1,), jnp.nan, dtype)
        init = (x, q, jnp.asarray(jnp.inf, dtype), jnp.asarray(0), jnp.asarray(False), RESULTS.successful, hist0)

        def cond(carry):
            _, _, _, _, done, status, _ = carry
            return (~done) & (status == RESULTS.successful)

        def body(carry):
            x, q, dn, it, _, _, hist = carry
            r, values = assembly.residual_and_tangent(model, x, q, lam, self.tangent)
            rn = jnp.linalg.norm(r)
            hist = hist.at[it].set(rn)
            status = RESULTS.where(jnp.isfinite(rn), RESULTS.successful, RESULTS.nonfinite_residual)
            # give up early on an attempt that is going nowhere: still above the starting residual after
            # max(8, max_iterations // 3) iterations (a converging attempt is far below it by then); the caller
            # then cuts the load increment back
            diverging = (it >= max(8, self.max_iterations // 3)) & (rn >= hist[0])
            status = RESULTS.where((status == RESULTS.successful) & diverging, RESULTS.newton_failed, status)
            done = (it > 0) & _converged(rn, dn, force_scale, self.tol, self.increment_tol)
            done = done & (status == RESULTS.successful)
            exhausted = ~done & (it >= self.max_iterations)
            status = RESULTS.where((status == RESULTS.successful) & exhausted, RESULTS.newton_failed, status)
            step = ~done & (status == RESULTS.successful)

            def correction(_):
                du = self.linear_solver.solve(solver_state, values, -r)
                singular = ~jnp.all(jnp.isfinite(du))
                du = jnp.where(singular, jnp.zeros_like(du), du)
                if self.second_order:
                    du = self._second_order(model, solver_state, values, x, q, lam, du)
                return self._line_search(model, x, q, lam, r, du), singular

            def no_correction(_):
                return jnp.zeros_like(r), jnp.asarray(False)

            du, singular = jax.lax.cond(step, correction, no_correction, None)
            status = RESULTS.where(singular, RESULTS.singular_tangent, status)
            x, q = assembly.apply_increment(model, x, q, du)
            dn = jnp.where(step, _increment_norm(model, du), dn)
            return x, q, dn, it + jnp.where(step, 1, 0), done, status, hist

        x, q, _, it, done, status, hist = jax.lax.while_loop(cond, body, init)
        status = RESULTS.where(done | (status != RESULTS.successful), status, RESULTS.newton_failed)
        return x, q, it, status, hist

    def _second_order(self, model, solver_state, values, x, q, lam, du):
        """``du + d2``, Chebyshev's correction ``K d2 = -r''(du, du) / 2`` (:func:`_residual_curvature`, the same
        tangent and solver), or ``du`` alone where ``d2`` is not finite or larger than ``_SECOND_ORDER_LIMIT``
        times ``du``."""
        d2 = self.linear_solver.solve(solver_state, values, -0.5 * _residual_curvature(model, x, q, lam, du))
        # (False where d2 holds a NaN or an inf: its norm is then NaN or inf)
        small = _increment_norm(model, d2) <= _SECOND_ORDER_LIMIT * _increment_norm(model, du)
        return du + jnp.where(small, d2, jnp.zeros_like(d2))

    def _line_search(self, model, x, q, lam, r, du):
        """The increment to apply: ``du``, or ``alpha du`` from Crisfield's line search when it is switched on."""
        if self.line_search_steps == 0:
            return du
        one = jnp.asarray(1.0, du.dtype)
        trial = _residual_along(model, x, q, lam, du)

        # Crisfield's line search on the energy slope s(alpha) = du . r(alpha): s(0) = -du.K du < 0. Keep the full
        # step unless the slope changed sign and grew past |s(0)| / 2; then regula falsi on s.
        s0 = jnp.dot(du, r)
        s1 = jnp.dot(du, trial(one))
        need = jnp.isfinite(s1) & (s0 < 0.0) & (s1 > 0.5 * jnp.abs(s0))

        def ls_cond(c):
            k, need, *_ = c
            return need & (k < self.line_search_steps)

        def ls_body(c):
            k, _, lo, s_lo, hi, s_hi, _ = c
            a = jnp.clip(lo - s_lo * (hi - lo) / (s_hi - s_lo), lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
            s = jnp.dot(du, trial(a))
            up = s > 0.0
            lo, s_lo = jnp.where(up, lo, a), jnp.where(up, s_lo, s)
            hi, s_hi = jnp.where(up, a, hi), jnp.where(up, s, s_hi)
            need = jnp.isfinite(s) & (jnp.abs(s) > 0.5 * jnp.abs(s0))
            return k + 1, need, lo, s_lo, hi, s_hi, a

        zero = jnp.zeros_like(one)
        *_, alpha = jax.lax.while_loop(ls_cond, ls_body, (jnp.asarray(0), need, zero, s0, one, s1, one))
        return alpha * du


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
    progress_meter: AbstractProgressMeter,
    second_order: bool,
) -> StaticResult:
    dtype = model.x0.dtype
    # Newton runs without derivatives; the result is made differentiable at the end (implicit function theorem)
    model_in = model
    model = jax.lax.stop_gradient(model)
    # Newton corrections need no refined solves: the residual decides convergence (``for_newton``)
    newton = _Newton(
        tangent, linear_solver.for_newton(), tol, increment_tol, max_iterations, line_search_steps, second_order
    )
    solver_state = linear_solver.init(model.dofs.pattern())
    force_scale = _force_scale(model)
    nominal = 1.0 / steps
    smallest = nominal * 0.5**max_cutbacks * (1.0 - 1e-9)

    model64 = _precision_check_model(model)

    def float64_correction(x, q, lam):
        """Scaled size of one float64 Newton correction at the state ``x, q`` (of ``dtype``)."""
        x64, q64 = _state_in_float64(x, q)
        r, values = assembly.residual_and_tangent(model64, x64, q64, lam.astype(jnp.float64), tangent)
        du = newton.linear_solver.solve(solver_state, values, -r)
        return jnp.where(jnp.all(jnp.isfinite(du)), _increment_norm(model64, du), jnp.inf)

    def level(carry, target):
        x, q, lam, dlam, ok = carry

        def sub_cond(c):
            _, _, lam, _, _, _, ok, *_ = c
            return ok & (lam < target)

        def sub_body(c):
            x, q, lam, dlam, ncut, nsub, ok, iters, _, hist, settled = c
            # land exactly on the target (no sliver sub-step from round-off)
            lam_try = jnp.where(target - lam <= dlam * (1.0 + 1e-6), target, lam + dlam)
            xn, qn, it, status, hist = newton(model, solver_state, force_scale, x, q, lam_try)
            good = status == RESULTS.successful
            x = jnp.where(good, xn, x)
            q = jnp.where(good, qn, q)
            lam = jnp.where(good, lam_try, lam)
            # no growth directly after a cut-back: the size that just failed would likely fail again (measured on
            # the end-moment roll-up of 100 elements in one level: 184 instead of 240 iterations, 11 instead of 18
            # failed attempts, the same 16 increments)
            grow = good & settled
            dlam = jnp.where(grow, jnp.minimum(2.0 * dlam, nominal), jnp.where(good, dlam, 0.5 * dlam))
            settled = good
            ncut = ncut + jnp.where(good, 0, 1)
            nsub = nsub + jnp.where(good, 1, 0)
            # the increment is a power-of-two fraction of the nominal one; it may not fall below 2^-max_cutbacks of it
            ok = good | (dlam >= smallest)
            return x, q, lam, dlam, ncut, nsub, ok, iters + it, status, hist, settled

        hist0 = jnp.full((max_iterations + 1,), jnp.nan, dtype)
        zero = jnp.asarray(0)
        init = (x, q, lam, dlam, zero, zero, ok, zero, RESULTS.successful, hist0, jnp.asarray(True))
        x_start, q_start, lam_start = x, q, lam
        x, q, lam, dlam, ncut, nsub, ok, iters, status, hist, _ = jax.lax.while_loop(sub_cond, sub_body, init)
        reached = ok & (lam >= target)
        if model64 is not None:
            # a level reached below float64 is checked by one Newton correction in float64: its residual test alone
            # cannot tell an ill-conditioned tangent's useless corrections from convergence (the round-off clause
            # of _converged accepts tiny increments), the size of the exact correction can
            dn64 = jax.lax.cond(reached, float64_correction, lambda *_: jnp.zeros((), jnp.float64), x, q, lam)
            short = reached & ~(dn64 <= increment_tol)  # (NaN or inf: short as well)
            x, q, lam = jnp.where(short, x_start, x), jnp.where(short, q_start, q), jnp.where(short, lam_start, lam)
            ok, reached = ok & ~short, reached & ~short
            nsub = jnp.where(short, 0, nsub)
            status = RESULTS.where(short, RESULTS.precision_insufficient, status)
        status = RESULTS.where(reached | ~ok, status, RESULTS.successful)
        progress.report(progress_meter, jnp.where(ok, target, 1.0))
        return (x, q, lam, dlam, ok), (reached, iters, ncut, nsub, hist, status, lam, x, q)

    targets = jnp.arange(1, steps + 1, dtype=dtype) / steps
    invalid = validation.invalid_values(model)  # traced values Scene.build() could not check: no level is tried
    x_start, q_start = assembly.start_state(model)  # a preloaded model starts from its preload's equilibrium
    init = (x_start, q_start, jnp.asarray(0.0, dtype), jnp.asarray(nominal, dtype), ~invalid)
    (x, q, lam, _, ok), out = jax.lax.scan(level, init, targets)
    reached, iters, ncut, nsub, hist, statuses, lams, xs, qs = out
    # the status of the first level that failed (successful if none did)
    first_fail = jnp.argmin(reached)
    status = RESULTS.where(jnp.all(reached), RESULTS.successful, jax.tree.map(lambda s: s[first_fail], statuses))
    status = RESULTS.where(invalid, RESULTS.invalid_model, status)
    x, q = equilibrium(model_in, x, q, lam, linear_solver)
    xs, qs = _path_equilibria(model_in, xs, qs, lams, linear_solver)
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
        substeps=nsub,
    )


def _path_equilibria(model: Model, xs, qs, load_factors, linear_solver):
    """:func:`~corojax.implicit.equilibrium` of every row of a path (each at its own, fixed load factor)."""
    return jax.vmap(equilibrium, in_axes=(None, 0, 0, 0, None))(model, xs, qs, load_factors, linear_solver)


_solve_static_jit = eqx.filter_jit(_solve_static)


def solve_static(
    model: Model,
    steps: int = 10,
    *,
    tangent: AbstractTangent = ExactTangent(),
    linear_solver: AbstractLinearSolver | None = None,
    tol: float | None = None,
    increment_tol: float | None = None,
    max_iterations: int = 25,
    max_cutbacks: int = 10,
    line_search_steps: int = 0,
    progress_meter: AbstractProgressMeter = NoProgressMeter(),
    throw: bool = True,
    second_order: bool = False,
) -> StaticResult:
    """Nonlinear static equilibrium under dead loads scaled by a load factor from 0 to 1.

    **Arguments:**
    - ``model``: a built :class:`~corojax.model.Model`.
    - ``steps``: number of equal load levels ``k / steps``; each is reached by Newton-Raphson, cutting the
      increment in half on failure and doubling it back (up to ``1 / steps``) after a success that did not
      directly follow a failure (the increment that just failed is not retried at once); the solve fails when
      an increment of ``1 / (steps 2^max_cutbacks)``, the smallest allowed, fails (``max_cutbacks`` halvings below
      the nominal increment; the number of halvings on the way is not limited).
    - ``tangent``: :class:`~corojax.ExactTangent` (default: the exact derivative, quadratic convergence),
      :class:`~corojax.AutodiffTangent` (the same matrix by ``jax.jacfwd``), :class:`~corojax.CRFTangent` or
      :class:`~corojax.SymmetricCRFTangent`.
    - ``linear_solver``: default :func:`corojax.linalg.default_solver` (dense for small, sparse direct above).
      The Newton steps use its ``for_newton()`` variant (for :class:`~corojax.linalg.SparseDirect`: without
      iterative refinement, half the cost; the residual test still decides convergence).
    - ``tol``: converged when ``|r| <= tol * |f_ref|`` (2-norm over free dofs, reference load at factor 1; 1
      if there is no load) AND the last increment ``<= increment_tol`` (max-norm, translations divided by the
      model's length scale, rotations in radians). An increment below ``100 eps`` also counts as converged: the
      residual has then reached its round-off floor. Defaults (``None``): :func:`default_tolerances` of the
      model's dtype (float64: ``tol = 1e-8``, ``increment_tol = 1e-6``; float32: ``1.2e-4`` and ``1.2e-5``).
      Below float64, each level reached is confirmed by one Newton correction computed in float64 (a float64
      copy of the model and kernels); a correction above ``increment_tol`` fails the solve with
      ``precision_insufficient`` (the tangent is too ill-conditioned for the working precision).
    - ``max_iterations``: Newton iterations per attempt.
    - ``line_search_steps``: at most this many regula-falsi steps of Crisfield's energy line search (on
      ``s(alpha) = du . r(x + alpha du)``, used when the full step overshoots by ``s(1) > |s(0)| / 2``). Off (0)
      by default: with the exact tangent the full Newton step converges faster on CR beams, whose first
      iteration of a large load step typically overshoots in the axial dofs and then converges quadratically
      (measured: end-moment roll-up 8 vs 12 iterations per step; 45-degree bend in 4 steps 6 per step vs
      153, 67, 44, 12 with the line search, ``tests/test_statics.py``). It is there for problems where full steps
      diverge, and it can cut the load steps needed or multiply them: measured 2026-12-14 with
      ``benchmarks/compare_opensees.py`` (``max_cutbacks=0``, 25 iterations per step, 8 line-search steps; the
      fewest equal load steps that converge, with / without it): quarter-circle end moment of 10 elements 2 / 1,
      100 elements 3 / 11, 1000 elements 22 / 8; 45-degree bend at P = 300, 450, 600: 16 / 1, 24 / 2, 32 / 2.
      Its shortened steps keep the residual above the starting one for many iterations, so the early divergence
      test (still above it after ``max(8, max_iterations // 3)`` iterations) ends such attempts: the bend at
      P = 300 in one step fails after 8 iterations with it, and converges in 34 with ``max_iterations=200``
      (10 without it).
    - ``progress_meter``: :class:`~corojax.TextProgressMeter` or :class:`~corojax.TqdmProgressMeter` to show the
      load levels done (one host call per level); default :class:`~corojax.NoProgressMeter`.
    - ``throw``: raise :class:`SolverError` (carrying the result) when the solve fails; with ``False`` the
      failure is only reported in ``status`` (use this under ``vmap``).
    - ``second_order``: add Chebyshev's correction to every Newton step ``du``: ``K d2 = -r''(du, du) / 2``, the
      second derivative of the residual along the update ``t du`` (central differences of its exact forward-mode
      derivative at ``t = +-eps^(1/3)``), solved with the same tangent; ``d2`` is used only where it is at most half
      of ``du`` (scaled max-norms). The plain Newton step moves positions along straight lines while it turns the
      rotations exactly; on fine meshes this tilts each short element's chord against its end rotations and the
      first iteration of a large load step lands far from equilibrium (the quarter-circle end moment of 1,000
      elements: residual 16 -> 2.4e6 in 8 steps; 1.25e6 with the correction, then 7e2, where plain Newton stays
      above 1e3 for 4 more iterations). Measured 2026-12-15 (``max_cutbacks=0``, 25 iterations per step): that
      problem in 2 equal steps (10 iterations each) instead of 8 (11 each; OpenSees needs 8 too), 100 elements in
      2 instead of 11; the 45-degree bend in the same 1 to 2 steps with fewer iterations (P = 600, 2 steps: 7 + 6
      instead of 10 + 7). Cost: two residual derivatives and one more solve per iteration (at 1,000 elements
      0.076 s per iteration instead of 0.051 s) and a larger program (the bend's ``solve_static`` compiles in 9.7 s
      instead of 4.8 s). Off by default. The equilibrium found is the same (the convergence test is unchanged).

    A model whose supports leave a rigid-body motion free raises ``ValueError`` naming it before anything is
    compiled (:func:`corojax.validation.check_mechanism`; skipped when the positions are traced, then the solve
    reports ``singular_tangent``). Traced values that ``Scene.build`` could not check give ``invalid_model``.

    **Returns:** a :class:`StaticResult`.

    **Derivatives.** ``res.x``, ``res.q`` and every row of ``res.path.x``, ``res.path.q`` are differentiable
    (``jax.grad``, ``jacrev``, ``jvp``, ``jacfwd``, under ``vmap`` and ``jit``) with respect to every float leaf of
    ``model``, by implicit differentiation at the converged equilibrium (:mod:`corojax.implicit`): Newton itself
    runs on ``jax.lax.stop_gradient(model)`` and is never differentiated; a reverse-mode gradient costs one assembly
    of the exact tangent (:class:`~corojax.ExactTangent`) and one transposed solve with ``linear_solver``, whatever
    ``tangent`` Newton used. The values are identical to an undifferentiated solve. Reach parameters either by
    building the Scene from traced values inside the differentiated function (section constants, e.g.
    ``BeamSection.rectangle(E=E, width=w, ...)``, node coordinates, loads, support positions), or through the leaves
    of a built Model (``eqx.tree_at``): ``beams.section.{E, G, A, Iy, Iz, J, density}`` ``(e,)``, ``force``,
    ``moment`` ``(n, 3)``, ``gravity`` ``(3,)``, ``point_mass``, ``beams.reference.{length, q_offset}`` (rest
    geometry), ``x0`` / ``q0`` at supported dofs (a prescribed support displacement / rotation; at free dofs they
    are only Newton's starting point and have zero derivative). ``load_factor``, ``path.load_factor`` and the
    counters are not differentiated. Derivatives are first order, of the equilibrium that was found at its (fixed)
    load factor, NaN where its tangent is singular, and meaningful only where ``converged``.
    """
    if not isinstance(model, Model):
        raise ValueError(f"solve_static expects a Model from Scene.build(), got {type(model).__name__}")
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if not isinstance(tangent, AbstractTangent):
        raise ValueError(f"tangent must be a corojax tangent strategy (e.g. cj.ExactTangent()), got {tangent!r}")
    validation.check_mechanism(model)
    if linear_solver is None:
        linear_solver = default_solver()
    progress.check(progress_meter)
    relieve_memory_maps()
    with progress.running(progress_meter, "solve_static load levels"):
        result = _solve_static_jit(
            model,
            steps,
            tangent,
            linear_solver,
            *default_tolerances(model.dtype, tol, increment_tol),
            int(max_iterations),
            int(max_cutbacks),
            int(line_search_steps),
            progress_meter,
            bool(second_order),
        )
    if throw:
        result = _raise_if_failed(result)
    return result


def _raise_if_failed(result):
    status = result.status
    if status.is_traced():
        return status.error_if(result, status != RESULTS.successful)
    if not bool(status == RESULTS.successful):
        lam = result.load_factor if isinstance(result, StaticResult) else result.load_factor[result.n_steps - 1]
        raise SolverError(f"{RESULTS[status]} (reached load factor {float(lam):.6g})", result)
    return result


def with_preload(model: Model, base: Model, result: StaticResult) -> Model:
    """``model`` preloaded by a solved stage: the loads of ``base`` at ``result.load_factor`` held constant, and
    ``result``'s equilibrium as the state a static solve starts from (a staged analysis).

    :func:`solve_static` of the returned model solves ``f_int = f_pre + lam f_ext`` for ``lam`` from 0 to 1, where
    ``f_ext`` are ``model``'s loads (forces, moments, follower loads, weight, prescribed support motion: all
    scaled by ``lam``) and ``f_pre`` is ``base``'s loads at ``result.load_factor`` (its forces, moments, follower
    loads and weight, plus ``base``'s own preload: stages chain). Typical uses: the self-weight first, then a live
    load, a settlement (``Scene.fix(..., displacement=...)`` in ``model``) or a load that the dead load must not
    follow. The reactions (:func:`corojax.reactions`) and residuals of the preloaded model count the preload. The
    final state's derivatives reach ``base``'s loads (they enter the residual); to ``solve_static`` and
    ``arc_length`` the starting state is where Newton starts (a derivative passes through its supported dofs only),
    while ``linear_buckling``, ``modes`` and ``simulate`` differentiate through it (and through ``result``).

    **Arguments:**
    - ``model``: the next stage, built from the same scene topology as ``base`` (same nodes and supported dofs);
      its loads are the ones ``solve_static`` scales.
    - ``base``: the model that ``result`` solved. A prescribed support motion of ``base`` is not repeated: the
      supports stay where ``result`` has them, and ``model``'s own support motion is measured from there.
    - ``result``: ``solve_static(base, ...)``, converged; the preload is taken at its ``load_factor`` (1 for a
      solve that reached the end).

    **Returns:** a :class:`~corojax.Model` equal to ``model`` with ``preload`` set (:class:`~corojax.model.Preload`).
    :func:`arc_length` follows the path of ``model``'s loads from the preload's equilibrium;
    :func:`corojax.linear_buckling` and :func:`corojax.modes` linearize about it; :func:`corojax.simulate` (HHT,
    diffrax) starts there, the preload applied in full at all times. Under ``jax.vmap``, map this function over
    batched models and results.
    """
    from .model import FollowerLoads, Preload  # noqa: PLC0415

    for name, value in (("model", model), ("base", base)):
        if not isinstance(value, Model):
            raise ValueError(f"with_preload: {name} must be a Model from Scene.build(), got {type(value).__name__}")
    if not isinstance(result, StaticResult):
        raise ValueError(f"with_preload: result must be the StaticResult of solve_static(base), got "
                         f"{type(result).__name__}")
    n = model.n_nodes
    if base.n_nodes != n or base.dofs.n_free != model.dofs.n_free or not np.array_equal(
        base.dofs.free.array, model.dofs.free.array
    ):
        raise ValueError(
            f"with_preload: model and base differ in topology (nodes {n} and {base.n_nodes}, free dofs "
            f"{model.dofs.n_free} and {base.dofs.n_free}); build both from the same scene, with the same supports"
        )
    if jnp.shape(result.x) != (n, 3) or jnp.shape(result.q) != (n, 4):
        raise ValueError(
            f"with_preload: result holds states of shape {jnp.shape(result.x)}, {jnp.shape(result.q)}, not ({n}, 3), "
            f"({n}, 4) (a batched result: use jax.vmap(with_preload) over the batch)"
        )
    if model.preload is not None:
        raise ValueError(
            "with_preload: model already carries a preload; preload the stage before it instead (stages chain "
            "through base: with_preload(next_model, preloaded_model, its_result))"
        )
    if model.dtype != base.dtype or result.x.dtype != model.dtype:
        raise ValueError(f"with_preload: model, base and result differ in dtype ({model.dtype}, {base.dtype}, "
                         f"{result.x.dtype})")
    status = result.status
    if not status.is_traced() and not bool(status == RESULTS.successful):
        raise ValueError(
            f"with_preload: the solve of base did not converge ({RESULTS[status]} at load factor "
            f"{float(result.load_factor):.6g}); preload with a converged result"
        )
    lam = jax.lax.stop_gradient(result.load_factor).astype(model.dtype)
    force = lam * (base.force + assembly.weight(base))
    moment = lam * base.moment
    followers = None
    if base.followers is not None:
        followers = FollowerLoads(nodes=base.followers.nodes, force=lam * base.followers.force,
                                  moment=lam * base.followers.moment)
    if base.preload is not None:
        force, moment = force + base.preload.force, moment + base.preload.moment
        followers = _merged_followers(followers, base.preload.followers)
    preload = Preload(force=force, moment=moment, followers=followers, x=result.x, q=result.q)
    return eqx.tree_at(lambda m: m.preload, model, preload, is_leaf=lambda v: v is None)


def _merged_followers(a, b):
    """One :class:`~corojax.model.FollowerLoads` holding both (either may be None), each node once."""
    from .model import FollowerLoads, StaticArray  # noqa: PLC0415

    if a is None or b is None:
        return b if a is None else a
    nodes = np.concatenate([a.nodes.array, b.nodes.array])
    unique, where = np.unique(nodes, return_inverse=True)

    def summed(u, v):
        return jnp.zeros((unique.size, 3), u.dtype).at[where].add(jnp.concatenate([u, v]))

    return FollowerLoads(nodes=StaticArray(unique), force=summed(a.force, b.force),
                         moment=summed(a.moment, b.moment))


# ----------------------------------------------------------------------------------------------------------------
# arc-length continuation


class ArcLengthPath(_Outcome):
    """Equilibrium path of :func:`arc_length` (``max_steps`` rows; rows past ``n_steps`` repeat the last state).

    **Fields:** ``load_factor`` ``(steps,)``, ``x`` ``(steps, n_nodes, 3)``, ``q`` ``(steps, n_nodes, 4)``,
    ``converged`` ``(steps,)``, ``iterations`` ``(steps,)`` (corrector iterations, all attempts),
    ``arc_length`` ``(steps,)`` (the ``ds`` each step used), ``n_steps`` (converged steps), ``status``.
    """

    load_factor: Float[Array, " steps"]
    x: Float[Array, "steps nodes 3"]
    q: Float[Array, "steps nodes 4"]
    converged: Bool[Array, " steps"]
    iterations: Int[Array, " steps"]
    arc_length: Float[Array, " steps"]
    n_steps: Int[Array, ""]
    status: RESULTS


def _translation_mask(model: Model) -> Array:
    """``(n_free,)`` 1.0 on free translational dofs, 0.0 on rotations."""
    is_translation = (model.dofs.free.array % 6) < 3
    return jnp.asarray(np.asarray(is_translation, dtype=float), model.dtype)


def _arc_length(
    model: Model,
    ds: Float[Array, ""],
    max_steps: int,
    tangent: AbstractTangent,
    linear_solver: AbstractLinearSolver,
    tol: float,
    increment_tol: float,
    max_iterations: int,
    target_iterations: int,
    ds_min_factor: float,
    ds_max_factor: float,
    psi: float,
    max_load_factor: float | None,
    second_order: bool,
) -> ArcLengthPath:
    dtype = model.x0.dtype
    model_in = model
    model = jax.lax.stop_gradient(model)
    state = linear_solver.init(model.dofs.pattern())
    mask = _translation_mask(model)
    free = model.dofs.free.array
    force_scale = _force_scale(model)
    ds = jax.lax.stop_gradient(jnp.asarray(ds, dtype))  # the path parameter is not differentiated
    ds_min, ds_max = ds * ds_min_factor, ds * ds_max_factor

    def solve_two(x, q, lam, r, model=model):
        values = assembly.tangent_values(model, x, q, lam, tangent)
        f_ref = assembly.load_direction(model, q)[free]
        both = jax.vmap(lambda b: linear_solver.solve(state, values, b))(jnp.stack([-r, f_ref]))
        return both[0], both[1], values

    def translations(x):
        return jnp.concatenate([x, jnp.zeros_like(x)], axis=1).reshape(-1)[free] * mask.astype(x.dtype)

    def size(du, dlam, model=model):
        return jnp.maximum(_increment_norm(model, du), jnp.abs(dlam))

    def corrector(x, q, lam, r, base, lam0, ds_k, model=model, correct=False):
        """Newton correction ``(du, dlam)`` of equilibrium + the spherical constraint (Crisfield); with ``correct``
        (``second_order``) plus Chebyshev's correction of the bordered system (see :meth:`_Newton._second_order`):
        ``d2 = a2 + dlam2 b`` with ``K a2 = -r''(du, dlam) / 2`` along the update and ``dlam2`` from the constraint's
        second-order term ``|du_T|^2 + psi^2 dlam^2``, used where at most ``_SECOND_ORDER_LIMIT`` of the step."""
        a, b, values = solve_two(x, q, lam, r, model)
        dx = translations(x) - base
        dl = lam - lam0
        g = jnp.dot(dx, dx) + psi**2 * dl**2 - ds_k**2
        denominator = 2.0 * jnp.dot(dx, b) + 2.0 * psi**2 * dl
        dlam = -(g + 2.0 * jnp.dot(dx, a)) / denominator
        du = a + dlam * b
        if not correct:
            return du, dlam
        curvature = _residual_curvature(model, x, q, lam, du, dlam)
        a2 = linear_solver.solve(state, values, -0.5 * curvature)
        du_t = du * mask.astype(du.dtype)
        dlam2 = -(jnp.dot(du_t, du_t) + psi**2 * dlam**2 + 2.0 * jnp.dot(dx, a2)) / denominator
        d2 = a2 + dlam2 * b
        # (False where d2 or dlam2 holds a NaN or an inf: the size is then NaN or inf)
        small = size(d2, dlam2, model) <= _SECOND_ORDER_LIMIT * size(du, dlam, model)
        return du + jnp.where(small, d2, jnp.zeros_like(d2)), dlam + jnp.where(small, dlam2, jnp.zeros_like(dlam2))

    model64 = _precision_check_model(model)

    def float64_correction(x, q, lam, x0, lam0, ds_k):
        """Scaled size of one float64 corrector step at the accepted state (see _solve_static)."""
        x, q = _state_in_float64(x, q)
        lam, x0, lam0, ds_k = _in_float64((lam, x0, lam0, ds_k))
        r = assembly.residual(model64, x, q, lam)
        du, dlam = corrector(x, q, lam, r, translations(x0), lam0, ds_k, model64)
        dn = size(du, dlam, model64)
        return jnp.where(jnp.all(jnp.isfinite(du)) & jnp.isfinite(dlam), dn, jnp.inf)

    def attempt(x0, q0, lam0, t_prev, ds_k):
        """Predictor along the tangent (sign from t_prev), then Newton on the residual + spherical constraint."""
        r0 = assembly.residual(model, x0, q0, lam0)
        _, u_f, _ = solve_two(x0, q0, lam0, r0)
        u_fT = u_f * mask
        sign = jnp.where(jnp.dot(u_fT, t_prev[:-1]) + psi**2 * t_prev[-1] >= 0.0, 1.0, -1.0)
        dlam = sign * ds_k / jnp.sqrt(jnp.dot(u_fT, u_fT) + psi**2)
        x, q = assembly.apply_increment(model, x0, q0, dlam * u_f)
        lam = lam0 + dlam
        base = translations(x0)

        def cond(c):
            *_, it, done, bad = c
            return (~done) & (~bad) & (it < max_iterations)

        def body(c):
            x, q, lam, r, it, _, _ = c
            du, dlam = corrector(x, q, lam, r, base, lam0, ds_k, correct=second_order)
            bad = ~(jnp.all(jnp.isfinite(du)) & jnp.isfinite(dlam))
            du = jnp.where(bad, jnp.zeros_like(du), du)
            dlam = jnp.where(bad, 0.0, dlam)
            x, q = assembly.apply_increment(model, x, q, du)
            lam = lam + dlam
            r = assembly.residual(model, x, q, lam)
            rn = jnp.linalg.norm(r)
            dn = size(du, dlam)
            done = _converged(rn, dn, force_scale, tol, increment_tol)
            bad = bad | ~jnp.isfinite(rn)
            return x, q, lam, r, it + 1, done, bad

        r = assembly.residual(model, x, q, lam)
        x, q, lam, _, it, done, bad = jax.lax.while_loop(
            cond, body, (x, q, lam, r, jnp.asarray(0), jnp.asarray(False), jnp.asarray(False))
        )
        dx = translations(x) - base
        return x, q, lam, it, done & ~bad, jnp.concatenate([dx, jnp.stack([lam - lam0])]), bad

    n_t = int(mask.shape[0]) + 1

    def step(carry, _):
        x, q, lam, t_prev, ds_k, alive, n_ok = carry

        def a_cond(c):
            *_, ok, alive, _ = c
            return alive & ~ok

        def a_body(c):
            x_c, q_c, lam_c, t_c, ds_c, iters, _, _, _ = c
            xn, qn, lamn, it, ok, t_new, bad = attempt(x, q, lam, t_prev, ds_c)
            ds_next = jnp.where(ok, ds_c, 0.5 * ds_c)
            alive = ok | (ds_next >= ds_min)
            status = RESULTS.where(ok, RESULTS.successful, RESULTS.where(bad, RESULTS.singular_tangent, RESULTS.newton_failed))
            keep = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
            return keep(xn, x_c), keep(qn, q_c), keep(lamn, lam_c), keep(t_new, t_c), ds_next, iters + it, ok, alive, status

        init = (x, q, lam, t_prev, ds_k, jnp.asarray(0), jnp.asarray(False), alive, RESULTS.successful)
        xn, qn, lamn, tn, ds_used, iters, ok, _, status = jax.lax.while_loop(a_cond, a_body, init)
        ok = ok & alive
        if model64 is not None:
            dn64 = jax.lax.cond(ok, float64_correction, lambda *_: jnp.zeros((), jnp.float64), xn, qn, lamn, x, lam,
                                ds_used)
            short = ok & ~(dn64 <= increment_tol)
            xn, qn, lamn = jnp.where(short, x, xn), jnp.where(short, q, qn), jnp.where(short, lam, lamn)
            tn = jnp.where(short, t_prev, tn)
            ok = ok & ~short
            status = RESULTS.where(short, RESULTS.precision_insufficient, status)
        # adapt ds to the iteration count, within bounds
        factor = jnp.clip(jnp.sqrt(target_iterations / jnp.maximum(iters, 1).astype(dtype)), 0.5, 2.0)
        ds_new = jnp.where(ok, jnp.clip(ds_used * factor, ds_min, ds_max), ds_used)
        stop = ok & (jnp.abs(lamn) >= max_load_factor) if max_load_factor is not None else jnp.asarray(False)
        alive_next = ok & ~stop
        failed = alive & ~ok
        carry = (xn, qn, lamn, tn, ds_new, alive_next, n_ok + jnp.where(ok, 1, 0))
        return carry, (lamn, xn, qn, ok, iters, ds_used, status, failed)

    t0 = jnp.zeros((n_t,), dtype).at[-1].set(1.0)  # first predictor: load increasing
    x_start, q_start = assembly.start_state(model)
    init = (x_start, q_start, jnp.asarray(0.0, dtype), t0, ds, jnp.asarray(True), jnp.asarray(0))
    carry, out = jax.lax.scan(step, init, None, length=max_steps)
    lams, xs, qs, oks, iters, dss, statuses, failed = out
    first_fail = jnp.argmax(failed)
    status = RESULTS.where(jnp.any(failed), jax.tree.map(lambda s: s[first_fail], statuses), RESULTS.successful)
    xs, qs = _path_equilibria(model_in, xs, qs, lams, linear_solver)
    return ArcLengthPath(
        load_factor=lams, x=xs, q=qs, converged=oks, iterations=iters, arc_length=dss, n_steps=carry[6], status=status
    )


_arc_length_jit = eqx.filter_jit(_arc_length)


def arc_length(
    model: Model,
    ds,
    max_steps: int = 50,
    *,
    tangent: AbstractTangent = ExactTangent(),
    linear_solver: AbstractLinearSolver | None = None,
    tol: float | None = None,
    increment_tol: float | None = None,
    max_iterations: int = 25,
    target_iterations: int = 5,
    ds_min_factor: float = 1.0 / 1024.0,
    ds_max_factor: float = 8.0,
    psi: float = 0.0,
    max_load_factor: float | None = None,
    throw: bool = True,
    second_order: bool = False,
) -> ArcLengthPath:
    """Path following by arc-length continuation (Riks/Crisfield): passes limit points and snap-backs.

    Unknowns are the state and the load factor ``lam`` of the dead loads. Each step solves the equilibrium
    together with the spherical constraint ``|dx|^2 + psi^2 dlam^2 = ds^2``, where ``dx`` collects the free
    translational dofs' displacement over the step (model length units; rotations do not enter) and the load
    factor is weighted by ``psi`` (default 0: cylindrical arc length, ``ds`` is a pure displacement length).
    Each corrector iteration is Newton on the residual and the linearized constraint (two solves with one
    tangent). The predictor is the tangent ``K^-1 f_ref``, its sign chosen so that it continues the previous
    step's direction ``(dx, dlam)`` (positive dot product), not from the sign of the previous load increment,
    so the path turns around limit points instead of going back. On failure ``ds`` is halved (down to
    ``ds * ds_min_factor``); after success it is scaled by ``sqrt(target_iterations / iterations)`` within
    ``[0.5, 2]`` and bounded by ``ds * ds_max_factor``. A preloaded model (:func:`with_preload`) starts from the
    preload's equilibrium at ``lam = 0``, the preload held constant: ``lam`` scales ``model``'s own loads.

    **Arguments:** ``model``; ``ds`` (initial arc-length increment, model length units); ``max_steps``;
    ``tangent``, ``linear_solver``, ``tol``, ``increment_tol``, ``max_iterations`` as in :func:`solve_static`
    (the increment norm includes ``|dlam|``; below float64 each accepted step is confirmed by one float64
    corrector step, as in :func:`solve_static`); ``max_load_factor`` (stop once ``|lam|`` reaches it); ``throw``;
    ``second_order`` (default False): Chebyshev's second-order correction of every corrector step, as in
    :func:`solve_static` (on the bordered system: the residual's second derivative along the step, load factor
    included, and the constraint's), used where it is at most half the step; the path is the same.

    **Returns:** an :class:`ArcLengthPath`.

    **Derivatives.** Every row of ``path.x``, ``path.q`` is differentiable with respect to the model's float
    leaves at its own, fixed load factor (the equilibrium through that row's ``load_factor``, by implicit
    differentiation as in :func:`solve_static`); ``load_factor`` and ``ds`` are not differentiated (derivatives
    at fixed arc length, which chain every step to the previous one, are not provided). The derivative grows
    without bound toward a limit point, where the tangent is singular (NaN there).
    """
    if not isinstance(model, Model):
        raise ValueError(f"arc_length expects a Model from Scene.build(), got {type(model).__name__}")
    validation.refuse_support_motion(
        model, "arc_length", "arc-length continuation scales the loads only: use solve_static (displacement control)"
    )
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    if not isinstance(tangent, AbstractTangent):
        raise ValueError(f"tangent must be a corojax tangent strategy (e.g. cj.ExactTangent()), got {tangent!r}")
    ds_c = jnp.asarray(ds)
    try:
        ok = bool(ds_c > 0) and bool(jnp.isfinite(ds_c))
    except jax.errors.ConcretizationTypeError:
        ok = True
    if not ok:
        raise ValueError(f"ds must be a positive finite arc length, got {ds}")
    validation.check_mechanism(model)
    if linear_solver is None:
        linear_solver = default_solver()
    relieve_memory_maps()
    path = _arc_length_jit(
        model,
        ds_c.astype(model.dtype),
        max_steps,
        tangent,
        linear_solver,
        *default_tolerances(model.dtype, tol, increment_tol),
        int(max_iterations),
        int(target_iterations),
        float(ds_min_factor),
        float(ds_max_factor),
        float(psi),
        None if max_load_factor is None else float(max_load_factor),
        bool(second_order),
    )
    if throw:
        path = _raise_if_failed(path)
    return path
