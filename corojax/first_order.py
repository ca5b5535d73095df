"""The dynamics of :mod:`corojax.dynamics` as a first-order ODE, solved by any diffrax solver (:class:`Diffrax`).

**State** ``y = (x, q, v, w, work)`` of all nodes: positions ``x`` (n, 3, world), quaternions ``q`` (n, 4, node to
world, scalar first), velocities ``v`` (n, 3, world), angular velocities ``w`` (n, 3, node axes) and ``work`` (2,):
the work done by the applied loads and the work dissipated by damping (J), carried as ODE states so that the
energy bookkeeping is exact to the ODE tolerance. The equations::

    x' = v,    q' = q (0, w) / 2,    work' = ((f_ext(t) - f_ext,0) . (v, w),  f_damp . (v, w))
    M(x, q) [v'; w'] = f_ext(t) - f_int(x, q) - f_damp(x, q, v, w) - F_inertia(x, q, v, w, a=0, alpha=0)

with the mass matrix ``M`` (:func:`corojax.dynamics.mass_matrix_values`) and the velocity terms of the Lagrange
inertia forces (Coriolis, centrifugal, gyroscopic: ``_Physics.inertia`` at zero accelerations), on the free dofs;
fixed dofs keep zero rates. ``f_ext,0`` is the weight alone: gravity enters the energy as a potential, the
applied loads (scaled by ``load(t)``) through their work, as in :class:`~corojax.HHT`.

**Quaternion norm.** The forces, the mass matrix and the energies are evaluated with ``q / |q|``. The exact flow of
``q' = q (0, w) / 2`` keeps ``|q|`` constant (``d|q|^2/dt = q . (q (0, w)) = 0``), and so does the ODE with the
forces of ``q / |q|``, so the norm only drifts by the solver's truncation error and the drift never feeds back into
the physics. The saved ``Trajectory.q`` is the raw state (not renormalized) so that the drift stays visible.
Measured ``max | |q| - 1 |`` on the flexible pendulum (4 elements, 1 s, Tsit5, ``atol = 1e-3 rtol``): 5e-7 at
``rtol = 1e-4``, 8e-9 at 1e-6, 4e-11 at 1e-8; 1.6e-11 over 5 s at ``rtol = 1e-9`` (``tests/test_diffrax.py``,
``benchmarks/dynamics_accuracy.py``). Normalize with ``q / |q|`` if exact unit quaternions are needed.

**Mass solve.** Without an element mass term (:class:`~corojax.LumpedMass`, or point masses only) the mass matrix
is block diagonal per node and constant in node axes: its 6 x 6 blocks are inverted once per run and every
right-hand side costs a batched 6 x 6 product. Otherwise (:class:`~corojax.ConsistentMass`) it is assembled at the
current configuration on the model's sparsity pattern and solved with ``simulate``'s ``linear_solver``
(:class:`~corojax.Dense` or :class:`~corojax.SparseDirect`, differentiable).

**Cost** (diffrax 0.7.2; see ``benchmarks/dynamics_accuracy.py``): explicit solvers (Tsit5, Dopri8) are cheap per
step but their step is bounded by the highest frequency of the mesh (axial and rotary-inertia modes of short
elements), so they pay for stiffness in the number of steps; implicit solvers (Kvaerno5, ImplicitEuler) build a
dense Jacobian of the whole right-hand side by forward-mode AD and LU-factor it at every step (the default of their
root finder), fine for small models only. :class:`~corojax.HHT` with the sparse effective tangent is the
workhorse; this path is a reference and a second opinion.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import assembly
from . import rotations as rot
from .dynamics import (
    AbstractIntegrator,
    Trajectory,
    _applied,
    _energies,
    _external,
    _free_mask,
    _internal,
    _Physics,
    mass_matrix_values,
)
from .model import Model
from .statics import RESULTS

__all__ = ["Diffrax", "ode_rates"]


class _State(eqx.Module):
    """ODE state of all nodes (see the module docstring); ``work = (W_ext, W_damp)``."""

    x: Float[Array, "nodes 3"]
    q: Float[Array, "nodes 4"]
    v: Float[Array, "nodes 3"]
    w: Float[Array, "nodes 3"]
    work: Float[Array, "2"]


def _block_mass_inverse(model: Model, physics: _Physics, mask: Float[Array, "nodes 6"]) -> Float[Array, "nodes 6 6"]:
    """Inverse of the per-node mass blocks ``diag(m I, J)`` restricted to the free dofs (zero rows and columns at
    fixed dofs), for mass models without an element term. Constant in node axes, so computed once."""
    m, J = physics.mass.node_inertia(model)
    eye3 = jnp.eye(3, dtype=model.dtype)
    Mn = jax.vmap(lambda mi, Ji: jax.scipy.linalg.block_diag(mi * eye3, Ji))(m, J)
    # fixed dofs: unit diagonal and zero coupling, so the block stays regular; the mask zeroes them after the solve
    P = jax.vmap(jnp.diag)(mask)
    A = P @ Mn @ P + jax.vmap(jnp.diag)(1.0 - mask)
    return P @ jnp.linalg.inv(A) @ P


def ode_rates(
    model: Model, physics: _Physics, load, linear_solver, solver_state=None, block_inverse=None
):
    """The accelerations and powers of the first-order form, as a function ``rates(t, x, q, v, w)``.

    ``q`` must be unit (the caller normalizes). ``rates`` returns ``a`` (n, 3, world), ``alpha`` (n, 3, node
    axes), both zero at fixed dofs, and the powers ``(P_ext, P_damp)`` (2,) (W) of the applied loads and of
    damping. ``block_inverse`` (n, 6, 6) selects the block-diagonal mass path (:func:`_block_mass_inverse`);
    otherwise the mass matrix is solved with ``linear_solver`` (state ``solver_state``, made here if ``None``).
    """
    d = model.dofs
    free = d.free.array
    if block_inverse is None and solver_state is None:
        solver_state = linear_solver.init(d.pattern())

    def rates(t, x, q, v, w):
        s = load(t)
        zero = jnp.zeros_like(x)
        fe = _external(model, physics, x, q, s)
        rhs = fe - _internal(model, x, q) - physics.inertia(model, x, q, v, w, zero, zero)
        fd = physics.damping_force(model, x, q, v, w)
        if fd is not None:
            rhs = rhs - fd
        if block_inverse is None:
            values = mass_matrix_values(model, physics.mass, x, q)
            acc = assembly.expand_free(model, linear_solver.solve(solver_state, values, rhs.reshape(-1)[free]))
        else:
            acc = jnp.einsum("nij,nj->ni", block_inverse, rhs)
        vel = jnp.concatenate([v, w], axis=1)
        # the weight is a potential (energies["gravity"]): only the applied loads do bookkept work
        p_ext = jnp.sum(_applied(model, q, s) * vel)
        p_damp = jnp.zeros((), x.dtype) if fd is None else jnp.sum(fd * vel)
        return acc[:, :3], acc[:, 3:], jnp.stack([p_ext, p_damp])

    return rates


def _unit(q: Float[Array, "nodes 4"]) -> Float[Array, "nodes 4"]:
    return q / jnp.linalg.norm(q, axis=1, keepdims=True)


def _map_result(result) -> RESULTS:
    """diffrax's outcome as a corojax status."""
    ok = result == diffrax.RESULTS.successful
    max_steps = result == diffrax.RESULTS.max_steps_reached
    return RESULTS.where(
        ok, RESULTS.successful, RESULTS.where(max_steps, RESULTS.max_steps_reached, RESULTS.integration_failed)
    )


class Diffrax(AbstractIntegrator):
    """Integrate the first-order form (module docstring) with a diffrax solver.

    **Arguments:**
    - ``solver``: any ``diffrax`` ODE solver, e.g. ``diffrax.Tsit5()``, ``diffrax.Dopri8()``,
      ``diffrax.Kvaerno5()``, ``diffrax.ImplicitEuler()``.
    - ``stepsize_controller``: default ``diffrax.PIDController(rtol=1e-6, atol=1e-9)`` for adaptive solvers,
      ``diffrax.ConstantStepSize()`` otherwise. Tolerances apply to every component of the state (m, 1, m/s,
      rad/s, J): choose ``atol`` for the smallest of those scales. A fixed-step implicit solver needs a root finder
      with explicit tolerances, e.g. ``Kvaerno5(root_finder=diffrax.VeryChord(rtol=1e-8, atol=1e-10))``.
    - ``dt0``: initial (or constant) step in s; default ``None``: the ``dt`` given to :func:`~corojax.simulate`.
    - ``max_steps``: most solver steps over the whole run (default 100,000); beyond, ``status`` is
      ``RESULTS.max_steps_reached``. With ``RecursiveCheckpointAdjoint`` it also sizes the checkpointing.
    - ``adjoint``: how to differentiate (default ``diffrax.RecursiveCheckpointAdjoint()``: discretize then
      differentiate, checked against finite differences in the tests). ``BacksolveAdjoint`` is not checked.
    - ``progress_meter``: passed to ``diffeqsolve`` (default ``diffrax.NoProgressMeter()``).

    The :class:`~corojax.Trajectory` holds the states at ``t_k = k save_every dt`` (interpolated by the solver's
    dense output, so the saved times do not constrain the steps); ``a``, ``alpha`` are the accelerations of the
    saved states; ``iterations`` the solver steps accepted since the previous row; ``cutbacks`` the rejected steps,
    all counted in the last row reached (diffrax reports only their total, so ``cutbacks.sum()`` is exact and the
    rows are not); ``converged`` whether the row was reached. ``q`` is the raw ODE
    state, unit up to the integration error (module docstring).
    """

    solver: diffrax.AbstractSolver
    stepsize_controller: diffrax.AbstractStepSizeController
    dt0: float | None
    max_steps: int
    adjoint: diffrax.AbstractAdjoint
    progress_meter: diffrax.AbstractProgressMeter

    def __init__(
        self,
        solver: diffrax.AbstractSolver,
        stepsize_controller: diffrax.AbstractStepSizeController | None = None,
        dt0: float | None = None,
        max_steps: int = 100_000,
        adjoint: diffrax.AbstractAdjoint | None = None,
        progress_meter: diffrax.AbstractProgressMeter | None = None,
    ):
        if not isinstance(solver, diffrax.AbstractSolver):
            raise ValueError(f"solver must be a diffrax solver such as diffrax.Tsit5(), got {solver!r}")
        if stepsize_controller is None:
            adaptive = isinstance(solver, diffrax.AbstractAdaptiveSolver)
            stepsize_controller = (
                diffrax.PIDController(rtol=1e-6, atol=1e-9) if adaptive else diffrax.ConstantStepSize()
            )
        if not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        if dt0 is not None and not dt0 > 0:
            raise ValueError(f"dt0 must be positive or None, got {dt0!r}")
        self.solver = solver
        self.stepsize_controller = stepsize_controller
        self.dt0 = None if dt0 is None else float(dt0)
        self.max_steps = max_steps
        self.adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
        self.progress_meter = diffrax.NoProgressMeter() if progress_meter is None else progress_meter

    def _run(self, model, physics, load, dt, n_save, save_every, linear_solver):
        return _diffrax_run(self, model, physics, load, dt, n_save, save_every, linear_solver)


def _diffrax_run(
    integ: Diffrax, model: Model, physics: _Physics, load, dt, n_save: int, save_every, linear_solver
) -> Trajectory:
    dtype = model.dtype
    dt = jnp.asarray(dt, dtype)
    mask = _free_mask(model)
    block = None if physics.needs_mass_matrix(model) else _block_mass_inverse(model, physics, mask)
    rates = ode_rates(model, physics, load, linear_solver, block_inverse=block)

    def vector_field(t, y: _State, args) -> _State:
        qn = _unit(y.q)
        a, al, power = rates(t, y.x, qn, y.v, y.w)
        w4 = jnp.concatenate([jnp.zeros_like(y.w[:, :1]), y.w * mask[:, 3:]], axis=1)
        dq = 0.5 * jax.vmap(rot.quat_mul)(y.q, w4)
        return _State(x=y.v * mask[:, :3], q=dq, v=a, w=al, work=power)

    x_start, q_start = assembly.start_state(model)
    y0 = _State(
        x=x_start,
        q=q_start,
        v=model.v0 * mask[:, :3],
        w=model.w0 * mask[:, 3:],
        work=jnp.zeros((2,), dtype),
    )
    ts = jnp.arange(n_save + 1, dtype=dtype) * (jnp.asarray(save_every).astype(dtype) * dt)
    t0, t1 = ts[0], ts[-1]
    saveat = diffrax.SaveAt(
        subs=[
            diffrax.SubSaveAt(ts=ts),
            # only the end time of every accepted step: the steps per row and how far a failed solve got
            diffrax.SubSaveAt(steps=True, fn=lambda t, y, args: t),
        ]
    )
    dt0 = dt if integ.dt0 is None else jnp.asarray(integ.dt0, dtype)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        integ.solver,
        t0,
        t1,
        dt0,
        y0,
        saveat=saveat,
        stepsize_controller=integ.stepsize_controller,
        adjoint=integ.adjoint,
        max_steps=integ.max_steps,
        throw=False,
        progress_meter=integ.progress_meter,
    )
    ys, step_t = sol.ys[0], sol.ys[1]
    status = _map_result(sol.result)

    # unfilled step slots are +inf (sorted last): steps ending in (t_{k-1}, t_k] belong to row k
    step_t = jax.lax.stop_gradient(step_t)
    done = jnp.searchsorted(step_t, ts, side="right")
    iterations = jnp.concatenate([jnp.zeros((1,), done.dtype), jnp.diff(done)])
    t_reached = jnp.max(jnp.where(jnp.isfinite(step_t), step_t, t0))
    ok = status == RESULTS.successful
    converged = ok | (ts <= t_reached)
    # after a failure diffrax leaves +inf in the unreached rows: repeat the last row reached instead
    last = jnp.maximum(jnp.sum(converged) - 1, 0)
    rows = jnp.minimum(jnp.arange(n_save + 1), last)
    ys = jax.tree.map(lambda arr: arr[rows], ys)

    def row(t, y: _State):
        qn = _unit(y.q)
        a, al, _ = rates(t, y.x, qn, y.v, y.w)
        parts = _energies(model, physics, y.x, qn, y.v, y.w, (y.work[0], y.work[1]))
        return a, al, parts

    a, al, parts = jax.vmap(row)(ts, ys)
    return Trajectory(
        t=ts,
        x=ys.x,
        q=ys.q,
        v=ys.v,
        w=ys.w,
        a=a,
        alpha=al,
        energy=sum(parts.values()),
        energies=parts,
        converged=converged,
        iterations=iterations,
        cutbacks=jnp.zeros((n_save + 1,), iterations.dtype).at[last].set(
            jnp.asarray(sol.stats["num_rejected_steps"]).astype(iterations.dtype)
        ),
        status=status,
    )
