"""Dynamics: inertia and damping of CR beams, the HHT-alpha integrator on the rotation manifold, modes.

**State.** Every node carries ``x`` (world), a unit quaternion ``q`` (node to world), the velocity ``v`` (world)
and the angular velocity ``w`` (node axes), and their rates ``a`` (world) and ``alpha = dw/dt`` (node axes), as in
``shared/design.md``. Generalized forces are world forces and node-axis moments, conjugate to the increments
``(dx, dphi)`` with ``q <- q exp(dphi)``.

**Inertia** comes from a kinetic energy ``T(x, q, v, w)`` by Lagrange's equations (Euler-Poincare form for the
body-axis angular velocities)::

    F_inertia = d/dt (dT/d(v, w)) - dT/d(x, phi) + (0, w x dT/dw)

so the Coriolis, centrifugal and gyroscopic terms are exactly those of ``T`` and ``(v, w) . F_inertia = dT/dt``
holds identically (the power balance; tested). Two mass strategies:

- :class:`LumpedMass`: each node gets half of every attached element, ``rho A L / 2`` and the section's rotary
  inertia ``rho (Iy + Iz) L / 2, rho Iy L / 2, rho Iz L / 2`` about the element axes (no artificial factors),
  constant in node axes: each node is a rigid body, ``m a`` and ``J alpha + w x J w``. Cheapest.
- :class:`ConsistentMass` (default): ``T = 0.5 u^T M u`` per element with the consistent Rayleigh-beam mass ``M``
  of :func:`corojax.elements.beam.consistent_mass` and the velocities in floating-frame axes
  (:func:`corojax.elements.beam.kinetic_energy`). More accurate frequencies for the same mesh.

Point masses and rotary inertias from ``Scene.add_mass`` are added as rigid nodal bodies under either strategy.
Solids (point nodes, translations only) have a constant mass matrix in world axes: consistent
(``int rho N_a N_b dV``, :meth:`AbstractMass.solid_mass`) under :class:`ConsistentMass`, lumped onto the nodes
under :class:`LumpedMass`; their stiffness damping acts on the rates of the co-rotated local displacements.

**Damping** (:class:`RayleighDamping`, off by default): ``c_M M v`` plus ``c_K`` times the stiffness acting on the
rates of the local deformations, ``f = c_K (dd/du)^T K_local (dd/du) du/dt`` (``d`` the element's local
deformations): objective, so rigid motions are not damped, unlike ``c_K K_t v`` with the geometric stiffness.

**HHT-alpha** (:class:`HHT`): Hilber-Hughes-Taylor with ``gamma = 1/2 - alpha``, ``beta = (1 - alpha)^2 / 4``,
solving at every step::

    F_inertia(n+1) + (1 + alpha) g(n+1) - alpha g(n) = 0,    g = f_int + f_damp - f_ext(t)

with the Newmark relations per node, translations in world axes and rotations in node axes (the convected form
of Simo and Wong)::

    x_{n+1} = x_n + h v_n + h^2 ((1/2 - beta) a_n + beta a_{n+1})
    q_{n+1} = q_n exp(Theta),   Theta = h w_n + h^2 ((1/2 - beta) alpha_n + beta alpha_{n+1})
    v_{n+1} = v_n + h ((1 - gamma) a_n + gamma a_{n+1})      (w likewise, node axes)

Newton iterates on the state ``(x_{n+1}, q_{n+1})`` with increments ``(dx, dphi)``; ``Theta`` is recovered exactly
as ``log(q_n^* q_{n+1})`` (no sequence of exponentials, unlike Chrono) and the effective tangent is exact: the
stiffness part from the tangent strategy, the inertia and damping parts by ``jax.jacfwd`` through the Newmark
relations. The predictor assumes constant acceleration. On Newton failure the step is halved (down to
``dt / 2^max_cutbacks``), then grows back by doubling after each success; output times stay on the ``dt`` grid.
The moments of step ``n`` in the ``-alpha g(n)`` term are carried into the node frames of step ``n + 1``.

**Derivatives.** With ``HHT(adjoint=CheckpointAdjoint())`` (fixed steps, checkpointed scans) every step is
differentiated implicitly (:mod:`corojax.adjoint`): Newton runs on ``stop_gradient``-ed inputs and the step's
solution carries ``du = -K^-1 dR/dtheta`` with the exact effective tangent (``ExactTangent``), so trajectories are
differentiable, in forward and reverse mode, with respect to the Model's float leaves (a Scene built from traced
values), the initial state, Rayleigh coefficients and ``alpha``. Rayleigh coefficients given as Python numbers are static (a zero drops its
term from the compiled program); JAX arrays are traced and keep their terms.

**Midpoint** (:class:`Midpoint`): a variational midpoint rule on the rotation manifold that evaluates the
kinetic energy and all forces at one configuration per step, the midpoint, so that it conserves linear and
angular momentum exactly (to the Newton tolerance) with either mass model; HHT with ``alpha = 0`` (the trapezoidal
rule, forces at both ends of the step) conserves linear momentum but angular momentum only to O(h^2). Measured on
a free tumbling beam (4 elements, 1 s, ``tests/test_dynamics_midpoint.py``): angular momentum drift 2e-14
(lumped) and 2e-14 (consistent) at dt = 5 ms, against 1.6e-4 for HHT alpha = 0; order 2.006 on the soft pendulum.

**Gravity comes from the mass model.** :meth:`AbstractMass.gravity_force`: :class:`LumpedMass` puts ``m g`` on its
nodal masses; :class:`ConsistentMass` gives each beam the gradient of its potential ``-rho A g . int x(s) ds`` with
the element's own interpolation (:func:`corojax.elements.beam.gravity_potential`), which at an unstrained state is
``M g`` for the rigid translation ``g``: nodal forces ``rho A L g / 2`` and end moments ``+-rho A L^2 / 12 (e1 x
g)``, so a free beam released from rest falls uniformly with ``a = g`` under either mass model (tested), and the
energy bookkeeping uses the same potential. (Statics keeps the lumped nodal weights, as Chrono does.) Until this was
in place the consistent mass was driven by lumped weights, which are not ``M g``: a free 4-element beam started
with ``a_z`` = -73 m/s^2 at its ends, and the spurious high-frequency content made HHT alpha = 0 on
``flexible_pendulum(n=4)`` plateau at 2.2e-4 L against Tsit5 for dt = 1 and 0.5 ms. Measured now (1 s, max tip
error over 50 rows against Tsit5 at rtol 1e-11, ``benchmarks/dynamics_accuracy.py``): 2.7e-4, 1.0e-4, 2.1e-5,
5.7e-6 L at dt = 2, 1, 0.5, 0.25 ms (order 2.06 between 1 and 0.25 ms).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from . import assembly, progress, validation
from . import rotations as rot
from .adjoint import CheckpointAdjoint, implicit_step, march_fixed
from .compilation import relieve_memory_maps
from .elements import beam as beam_element
from .elements import tie as tie_element
from .linalg import AbstractLinearSolver, _cholesky_inverse, default_solver, to_dense
from .model import Model
from .progress import AbstractProgressMeter, NoProgressMeter
from .statics import RESULTS, SolverError, _converged, _increment_norm, _Outcome
from .tangents import AbstractTangent, ExactTangent

__all__ = [
    "AbstractMass",
    "LumpedMass",
    "ConsistentMass",
    "RayleighDamping",
    "AbstractIntegrator",
    "HHT",
    "Midpoint",
    "TimeTable",
    "PrescribedMotion",
    "Trajectory",
    "simulate",
    "dynamic_reactions",
    "Modes",
    "modes",
    "inertia_force",
    "kinetic_energy",
    "momentum",
    "mass_matrix_values",
]

Positions = Float[Array, "nodes 3"]
Quaternions = Float[Array, "nodes 4"]


# ----------------------------------------------------------------------------------------------------------------
# mass and damping strategies


class AbstractMass(eqx.Module):
    """How inertia is modelled: rigid nodal bodies (``node_inertia``) and, when ``has_element_term``, a per-beam
    kinetic energy ``0.5 u^T M u`` with ``u = B(x, q) (v_A, w_A, v_B, w_B)``, ``B`` block diagonal
    (``element_blocks``, (4, 3, 3)) and ``M`` constant (``element_mass``, (12, 12)). Solids have a constant mass
    matrix in world axes (translations only, so rotation-invariant): ``solid_mass`` per element (3n, 3n), or, when
    ``solids_lumped``, diagonal nodal masses included in ``node_inertia``."""

    has_element_term: eqx.AbstractClassVar[bool]
    solids_lumped: ClassVar[bool] = False

    @abc.abstractmethod
    def node_inertia(self, model: Model) -> tuple[Float[Array, " nodes"], Float[Array, "nodes 3 3"]]:
        """Nodal masses ``(n,)`` and rotary inertias in node axes ``(n, 3, 3)`` (point masses included)."""

    def element_blocks(self, x, q, ref) -> Float[Array, "4 3 3"]:
        raise NotImplementedError

    def solid_mass(self, element, X0, material) -> Float[Array, "m m"]:
        """Mass matrix of one solid element (3n, 3n) (world axes; default: consistent, ``int rho N_a N_b dV``)."""
        return element.consistent_mass(X0, material)

    def element_mass(self, ref, section) -> Float[Array, "12 12"]:
        raise NotImplementedError

    def element_inertia(self, x, q, v, w, a, alpha, ref, section) -> Float[Array, "12"]:
        """Inertia forces of one element's kinetic energy (12,), by Lagrange's equations (generic form: first
        derivatives of ``element_blocks`` by automatic differentiation)."""
        blocks_of = lambda xx, qq: self.element_blocks(xx, qq, ref)  # noqa: E731
        return _element_inertia(blocks_of, self.element_mass(ref, section), x, q, v, w, a, alpha).reshape(-1)

    def nodal_weight(self, model: Model) -> Float[Array, "nodes 3"]:
        """The constant part of the weight, ``(n, 3)`` world forces: ``m g`` on the nodal masses of
        :meth:`node_inertia` and, for solids with an element mass, its ``M g``, the consistent body-force loads
        ``int rho N_a g dV`` (lumped solids are in the nodal masses)."""
        m, _ = self.node_inertia(model)
        f = m[:, None] * model.gravity[None, :]
        return f if self.solids_lumped else f + assembly.solid_weight(model)

    def gravity_force(self, model: Model, x, q) -> Float[Array, "nodes 6"]:
        """The weight from this mass model, ``(n, 6)`` (world forces, node-axis moments): :meth:`nodal_weight`
        and, with an element term, each beam's consistent weight (:func:`corojax.elements.beam.gravity_force`,
        ``M g`` for a rigid translation ``g``)."""
        f = self.nodal_weight(model)
        f = jnp.concatenate([f, jnp.zeros_like(f)], axis=1)
        if self.has_element_term and model.beams is not None:
            xe, qe = _beam_state(model, x, q)
            fe = jax.vmap(beam_element.gravity_force, in_axes=(0, 0, 0, 0, None))(
                xe, qe, model.beams.reference, model.beams.section, model.gravity
            )
            f = f + _scatter_elements(model, fe)
        return f

    def gravity_potential(self, model: Model, x, q) -> Float[Array, ""]:
        """Potential of :meth:`gravity_force` (J, up to a constant)."""
        V = -jnp.sum(self.nodal_weight(model) * x)
        if self.has_element_term and model.beams is not None:
            xe, qe = _beam_state(model, x, q)
            Ve = jax.vmap(beam_element.gravity_potential, in_axes=(0, 0, 0, 0, None))(
                xe, qe, model.beams.reference, model.beams.section, model.gravity
            )
            V = V + jnp.sum(Ve)
        return V


def _point_inertia(model: Model):
    return model.point_mass, model.point_inertia


class LumpedMass(AbstractMass):
    """Half of each beam at each end node, as a rigid body constant in node axes (see module docstring); solids
    lumped onto their nodes (row sums for Tetra4 / Hexa8, HRZ for Tetra10 / Hexa20: all positive)."""

    has_element_term: ClassVar[bool] = False
    solids_lumped: ClassVar[bool] = True

    def node_inertia(self, model):
        m, J = _point_inertia(model)
        if model.beams is not None:
            conn = model.beams.nodes.array
            half, J_e = jax.vmap(beam_element.lumped_node_inertia)(model.beams.reference, model.beams.section)
            m = m.at[conn[:, 0]].add(half).at[conn[:, 1]].add(half)
            J = J.at[conn[:, 0]].add(J_e[:, 0]).at[conn[:, 1]].add(J_e[:, 1])
        for g in model.solids:
            conn = g.nodes.array
            ms = jax.vmap(g.element.lumped_mass)(model.x0[conn], g.material)  # (e, 3n), equal per node's 3 dofs
            m = m.at[conn].add(ms.reshape(g.count, -1, 3)[:, :, 0])
        return m, J


class ConsistentMass(AbstractMass):
    """Consistent Rayleigh-beam mass in the floating frame, inertia forces by Lagrange's equations (default);
    consistent solid masses ``int rho N_a N_b dV``."""

    has_element_term: ClassVar[bool] = True

    def node_inertia(self, model):
        return _point_inertia(model)

    def element_blocks(self, x, q, ref):
        return beam_element.velocity_blocks(x, q, ref)

    def element_mass(self, ref, section):
        return beam_element.consistent_mass(ref, section)

    def element_inertia(self, x, q, v, w, a, alpha, ref, section):
        # closed form: the same forces as the generic form at a fraction of its compile cost
        return beam_element.consistent_inertia_force(x, q, v, w, a, alpha, ref, section)


class RayleighDamping(eqx.Module):
    """Rayleigh damping ``c_M M + c_K K`` (``mass`` in 1/s, ``stiffness`` in s); stiffness part on the local
    deformation rates (objective). Both default to 0. A Python number is static (a zero compiles no term); a JAX
    array (e.g. a traced value under ``jax.grad``/``vmap``) is traced and its term is always compiled."""

    mass: float | Array = 0.0
    stiffness: float | Array = 0.0


def _may_be_nonzero(c) -> bool:
    """False only for a concrete zero: a traced damping coefficient (``jax.grad``/``vmap`` over it) keeps its term."""
    try:
        return bool(c != 0.0)
    except jax.errors.ConcretizationTypeError:
        return True


def _apply(x, q, du):
    """``x + dx``, ``q exp(dphi)`` for ``du`` of shape ``(k, 6)``."""
    return x + du[:, :3], jax.vmap(lambda qi, p: rot.quat_mul(qi, rot.quat_exp(p)))(q, du[:, 3:])


def inertia_force(kinetic: Callable, x, q, v, w, a, alpha):
    """Inertia forces of a kinetic energy ``kinetic(x, q, v, w)`` by Lagrange's equations, ``(k, 6)``.

    ``d/dt (dT/du') - dT/du + (0, w x dT/dw)``, with ``u`` the increments ``(dx, dphi)`` of the ``k`` nodes and the
    configuration moving as ``x + t v``, ``q exp(t w)``. Returns world forces and node-axis moments.
    """
    vel = jnp.concatenate([v, w], axis=1)
    acc = jnp.concatenate([a, alpha], axis=1)
    zero = jnp.zeros_like(vel)

    def T(du, vv):
        xx, qq = _apply(x, q, du)
        return kinetic(xx, qq, vv[:, :3], vv[:, 3:])

    def p_of(du, vv):
        return jax.grad(T, argnums=1)(du, vv)

    p, dp_config = jax.jvp(lambda du: p_of(du, vel), (zero,), (vel,))
    dp_acc = jax.jvp(lambda vv: p_of(zero, vv), (vel,), (acc,))[1]
    dT_du = jax.grad(T, argnums=0)(zero, vel)
    gyro = jnp.cross(w, p[:, 3:])
    return dp_acc + dp_config - dT_du + jnp.concatenate([jnp.zeros_like(gyro), gyro], axis=1)


def _to_local(blocks, r):
    """``B r`` for block-diagonal ``B`` (4, 3, 3) and nodal rates ``r`` (2, 6) -> (12,)."""
    return jnp.einsum("kij,kj->ki", blocks, r.reshape(4, 3)).reshape(12)


def _from_local(blocks, y):
    """``B^T y`` (12,) -> (2, 6)."""
    return jnp.einsum("kji,kj->ki", blocks, y.reshape(4, 3)).reshape(2, 6)


def _element_inertia(blocks_of, M, x, q, v, w, a, alpha):
    """Inertia forces (2, 6) of ``T = 0.5 (B v)^T M (B v)``, ``B = blocks_of(x, q)``, by Lagrange's equations in
    first-order derivatives of ``B`` only:

    ``B^T M (B a + dB/dt v) + (dB/dt)^T M B v - (d(B v)/du)^T M B v + (0, w x (B^T M B v)_w)``,
    with ``dB/dt`` the derivative along the motion (``x + t v``, ``q exp(t w)``). Equal to :func:`inertia_force`
    of the same energy (tested), at a fraction of the compile and run cost.
    """
    vel = jnp.concatenate([v, w], axis=1)
    acc = jnp.concatenate([a, alpha], axis=1)
    zero = jnp.zeros_like(vel)

    def blocks_at(du):
        return blocks_of(*_apply(x, q, du))

    def u_at(du):
        return _to_local(blocks_at(du), vel)

    (u, du_dt), u_vjp = jax.jvp(u_at, (zero,), (vel,)), jax.vjp(u_at, zero)[1]
    Mu = M @ u
    p, dp_frame = jax.jvp(lambda du: _from_local(blocks_at(du), Mu), (zero,), (vel,))
    blocks = blocks_at(zero)
    f = _from_local(blocks, M @ (_to_local(blocks, acc) + du_dt)) + dp_frame - u_vjp(Mu)[0]
    gyro = jnp.cross(w, p[:, 3:])
    return f + jnp.concatenate([jnp.zeros_like(gyro), gyro], axis=1)


def _element_mass_matrix(blocks, M):
    """``B^T M B`` (12, 12) for block-diagonal ``B``."""
    B = jax.scipy.linalg.block_diag(*[blocks[k] for k in range(4)])
    return B.T @ M @ B


def _node_kinetic(m, J, v, w):
    return 0.5 * m * jnp.dot(v, v) + 0.5 * w @ J @ w


def _node_inertia_force(m, J, w, a, alpha):
    """Rigid nodal body: ``(m a, J alpha + w x J w)`` (6,)."""
    Jw = J @ w
    return jnp.concatenate([m * a, J @ alpha + jnp.cross(w, Jw)])


def _beam_state(model, *arrays):
    conn = model.beams.nodes.array
    return tuple(arr[conn] for arr in arrays)


def _scatter_elements(model, fe):
    f = jnp.zeros(model.dofs.n_dofs, fe.dtype)
    return f.at[model.dofs.beam_dofs.array.reshape(-1)].add(fe.reshape(-1)).reshape(model.n_nodes, 6)


def _solid_rows(group, arr):
    """Per-node ``(n_nodes, 3)`` values gathered per element of a solid group, ``(e, 3n)``."""
    return arr[group.nodes.array].reshape(group.count, -1)


def _scatter_solid(model, group, fs):
    """Element vectors ``(e, 3n)`` of a solid group onto the translations of ``(n_nodes, 6)``."""
    f = jnp.zeros((model.n_nodes, 6), fs.dtype)
    return f.at[group.nodes.array, :3].add(fs.reshape(group.count, -1, 3))


class PrescribedMotion(eqx.Module):
    """Prescribed motion of fully fixed nodes: ``motion(t) -> (x (k, 3) world positions, q (k, 4) unit
    quaternions)`` for the ``k`` nodes in ``nodes`` (a JAX-traceable function of the time ``t``, e.g. a hub
    rotating with a given angle history). Velocities and accelerations are its exact time derivatives (forward
    mode); the reactions at these nodes (:func:`dynamic_reactions`) do work, which the energy bookkeeping does not
    include. At ``t = 0`` the motion should give the reference state (the simulation starts from ``motion(0)``)."""

    nodes: tuple = eqx.field(static=True)
    motion: Callable = eqx.field(static=True)

    def state(self, t):
        """``(x, q, v, w, a, alpha)`` of the prescribed nodes at ``t`` (``w``, ``alpha`` in node axes)."""

        def rates(t):
            (x, q), (xd, qd) = jax.jvp(self.motion, (t,), (jnp.ones_like(t),))
            # q' = q (0, w) / 2 for unit q, so w = 2 vec(q^* q') in node axes
            w = 2.0 * jax.vmap(lambda qi, qdi: rot.quat_mul(rot.quat_conj(qi), qdi)[1:])(q, qd)
            return (x, q), (xd, w)

        ((x, q), (v, w)), (_, (a, al)) = jax.jvp(rates, (t,), (jnp.ones_like(t),))
        return x, q, v, w, a, al


class _Physics(eqx.Module):
    """Inertia, damping and energies of a model under a mass strategy (all nodes, full dofs ``(n, 6)``)."""

    mass: AbstractMass
    damping: RayleighDamping | None
    motion: PrescribedMotion | None = None
    progress_meter: AbstractProgressMeter = NoProgressMeter()  # saved rows done (HHT, Midpoint)

    def _has_elements(self, model) -> bool:
        return self.mass.has_element_term and model.beams is not None

    def needs_mass_matrix(self, model) -> bool:
        """Whether the mass matrix couples nodes (beam element terms or consistent solid masses)."""
        return self._has_elements(model) or (bool(model.solids) and not self.mass.solids_lumped)

    def solid_masses(self, model) -> tuple:
        """Element masses ``(e, 3n, 3n)`` of each solid group (in ``model.solids`` order), or ``None`` per group
        when the mass model lumps solids into the nodes."""
        if self.mass.solids_lumped:
            return (None,) * len(model.solids)
        return tuple(
            jax.vmap(lambda X0, mat, el=g.element: self.mass.solid_mass(el, X0, mat))(model.x0[g.nodes.array], g.material)
            for g in model.solids
        )

    def element_inertia_one(self, x, q, v, w, a, al, ref, sec):
        """Inertia forces of one element (12,)."""
        return self.mass.element_inertia(x, q, v, w, a, al, ref, sec)

    def element_momentum_one(self, x, q, v, w, ref, sec):
        """``dT/d(v, w)`` of one element (12,)."""
        blocks = self.mass.element_blocks(x, q, ref)
        u = _to_local(blocks, jnp.concatenate([v, w], axis=1))
        return _from_local(blocks, self.mass.element_mass(ref, sec) @ u).reshape(-1)

    def inertia(self, model, x, q, v, w, a, alpha) -> Float[Array, "nodes 6"]:
        m, J = self.mass.node_inertia(model)
        f = jax.vmap(_node_inertia_force)(m, J, w, a, alpha)
        if self._has_elements(model):
            args = _beam_state(model, x, q, v, w, a, alpha)
            fe = jax.vmap(self.element_inertia_one)(*args, model.beams.reference, model.beams.section)
            f = f + _scatter_elements(model, fe)
        for g, Me in zip(model.solids, self.solid_masses(model)):
            if Me is not None:
                f = f + _scatter_solid(model, g, jnp.einsum("eij,ej->ei", Me, _solid_rows(g, a)))
        return f

    def momenta(self, model, x, q, v, w) -> Float[Array, "nodes 6"]:
        """``dT/d(v, w)`` per node (world linear momentum, node-axis angular momentum)."""
        m, J = self.mass.node_inertia(model)
        p = jnp.concatenate([m[:, None] * v, jnp.einsum("nij,nj->ni", J, w)], axis=1)
        if self._has_elements(model):
            args = _beam_state(model, x, q, v, w)
            pe = jax.vmap(self.element_momentum_one)(*args, model.beams.reference, model.beams.section)
            p = p + _scatter_elements(model, pe)
        for g, Me in zip(model.solids, self.solid_masses(model)):
            if Me is not None:
                p = p + _scatter_solid(model, g, jnp.einsum("eij,ej->ei", Me, _solid_rows(g, v)))
        return p

    def kinetic_energy(self, model, x, q, v, w) -> Float[Array, ""]:
        # T = 0.5 (v, w) . dT/d(v, w) for an energy quadratic in the rates
        p = self.momenta(model, x, q, v, w)
        return 0.5 * jnp.sum(p * jnp.concatenate([v, w], axis=1))

    def damping_force(self, model, x, q, v, w) -> Float[Array, "nodes 6"] | None:
        if self.damping is None or not (
            _may_be_nonzero(self.damping.mass) or _may_be_nonzero(self.damping.stiffness)
        ):
            return None  # no damping term in the program (also for coefficients known to be zero)
        f = jnp.zeros((model.n_nodes, 6), x.dtype)
        if _may_be_nonzero(self.damping.mass):
            f = f + self.damping.mass * self.momenta(model, x, q, v, w)
        if _may_be_nonzero(self.damping.stiffness):
            if model.beams is not None:
                xe, qe, ve, we = _beam_state(model, x, q, v, w)
                fe = jax.vmap(
                    lambda *a: assembly.beam_damping_one(model, *a), in_axes=(0, 0, 0, 0, 0, 0, 0, None)
                )(xe, qe, ve, we, assembly.beam_rest(model), model.beams.reference, model.beams.section,
                  self.damping.stiffness)
                f = f + _scatter_elements(model, fe)
            for g in model.solids:
                conn = g.nodes.array
                fs = jax.vmap(lambda *a, el=g.element: assembly.solid_damping_one(model, el, *a))(
                    x[conn], v[conn], model.x0[conn], g.material
                )
                f = f + _scatter_solid(model, g, self.damping.stiffness * fs)
        return f


def _strain_energy(model, x, q):
    U = jnp.zeros((), x.dtype)
    if model.beams is not None:
        xe, qe = _beam_state(model, x, q)
        U = U + jnp.sum(jax.vmap(lambda *a: assembly.beam_energy_one(model, *a))(
            xe, qe, assembly.beam_rest(model), model.beams.reference, model.beams.section
        ))
    for g in model.solids:
        conn = g.nodes.array
        U = U + jnp.sum(jax.vmap(lambda *a, el=g.element: assembly.solid_energy_one(model, el, *a))(
            x[conn], model.x0[conn], g.material
        ))
    return U + assembly.tie_energy(model, x, q)


def kinetic_energy(model: Model, x, q, v, w, mass: AbstractMass | None = None) -> Float[Array, ""]:
    """Total kinetic energy (J) of a state; ``mass`` defaults to :class:`ConsistentMass`."""
    return _Physics(ConsistentMass() if mass is None else mass, None).kinetic_energy(model, x, q, v, w)


def momentum(model: Model, x, q, v, w, mass: AbstractMass | None = None):
    """Linear momentum ``(3,)`` (world) and angular momentum about the world origin ``(3,)`` of a state:
    ``sum p_i`` and ``sum x_i x p_i + R_i h_i`` with ``(p_i, h_i) = dT/d(v_i, w_i)``."""
    p = _Physics(ConsistentMass() if mass is None else mass, None).momenta(model, x, q, v, w)
    h_world = jax.vmap(rot.quat_rotate)(q, p[:, 3:])
    return jnp.sum(p[:, :3], axis=0), jnp.sum(jnp.cross(x, p[:, :3]) + h_world, axis=0)


# ----------------------------------------------------------------------------------------------------------------
# time functions


class TimeTable(eqx.Module):
    """Piecewise-linear load factor from a table: ``TimeTable(times (k,), values (k,))``, constant outside."""

    times: Float[Array, " k"]
    values: Float[Array, " k"]

    def __init__(self, times, values):
        t = np.asarray(times, dtype=float) if not isinstance(times, jax.Array) else times
        v = values if isinstance(values, jax.Array) else np.asarray(values, dtype=float)
        if jnp.shape(t) != jnp.shape(v) or jnp.ndim(t) != 1 or jnp.shape(t)[0] < 1:
            raise ValueError(f"TimeTable: times and values must be 1-D of equal length, got {jnp.shape(t)}, {jnp.shape(v)}")
        if isinstance(t, np.ndarray) and np.any(np.diff(t) <= 0):
            raise ValueError("TimeTable: times must be strictly increasing")
        self.times = jnp.asarray(t)
        self.values = jnp.asarray(v)

    def __call__(self, t):
        return jnp.interp(t, self.times.astype(jnp.result_type(t)), self.values.astype(jnp.result_type(t)))


def _constant_one(t):
    return jnp.ones_like(t)


# ----------------------------------------------------------------------------------------------------------------
# results


class Trajectory(_Outcome):
    """Result of :func:`simulate`, at the saved times (``T`` rows, the initial state first).

    **Fields:** ``t`` ``(T,)``; ``x`` ``(T, n_nodes, 3)``, ``q`` ``(T, n_nodes, 4)``, ``v`` ``(T, n_nodes, 3)``
    (world), ``w`` ``(T, n_nodes, 3)`` (node axes), ``a``, ``alpha`` likewise; ``energy`` ``(T,)`` the total
    energy, ``energies`` a dict of its parts ``kinetic``, ``strain``, ``gravity`` (potential), ``external``
    (minus the work done by the applied loads), ``damping`` (work dissipated); ``converged`` ``(T,)`` whether the
    row was reached; ``iterations`` ``(T,)`` Newton iterations spent since the previous row; ``cutbacks``
    ``(T,)`` step halvings; ``status``. After a failure the rows repeat the last state reached.
    """

    t: Float[Array, " T"]
    x: Float[Array, "T nodes 3"]
    q: Float[Array, "T nodes 4"]
    v: Float[Array, "T nodes 3"]
    w: Float[Array, "T nodes 3"]
    a: Float[Array, "T nodes 3"]
    alpha: Float[Array, "T nodes 3"]
    energy: Float[Array, " T"]
    energies: dict
    converged: Bool[Array, " T"]
    iterations: Int[Array, " T"]
    cutbacks: Int[Array, " T"]
    status: RESULTS


# ----------------------------------------------------------------------------------------------------------------
# integrators


class AbstractIntegrator(eqx.Module):
    """Interface of the time integrators passed to :func:`simulate` (``integrator=...``)."""

    @abc.abstractmethod
    def _run(self, model, physics, load, dt, n_save: int, save_every, linear_solver) -> Trajectory:
        """Integrate ``n_save * save_every`` steps of ``dt`` (``dt``, ``save_every`` may be traced; ``n_save``
        is static: the number of saved rows after the initial one)."""
        raise NotImplementedError


class _NodeData(eqx.Module):
    """Per-node state at the start of a step (full arrays)."""

    x: Array
    q: Array
    v: Array
    w: Array
    a: Array
    alpha: Array


def _free_mask(model: Model) -> Array:
    mask = np.zeros(model.dofs.n_dofs)
    mask[model.dofs.free.array] = 1.0
    return jnp.asarray(mask.reshape(model.n_nodes, 6), model.dtype)


def _newmark(start: _NodeData, x, q, h, beta, gamma, mask, override=None):
    """Velocities and accelerations at ``(x, q)`` from the Newmark relations (translations world, rotations node
    axes); fixed dofs are held at zero rate, prescribed nodes take ``override = (selected (k, 1), v, w, a, alpha)``."""
    dx = x - start.x
    theta = _relative_rotation(start.q, q)
    c = 1.0 / (beta * h * h)
    a = (dx - h * start.v - h * h * (0.5 - beta) * start.a) * c * mask[:, :3]
    al = (theta - h * start.w - h * h * (0.5 - beta) * start.alpha) * c * mask[:, 3:]
    v = start.v + h * ((1.0 - gamma) * start.a + gamma * a)
    w = start.w + h * ((1.0 - gamma) * start.alpha + gamma * al)
    if override is not None:
        sel, *given = override
        v, w, a, al = (jnp.where(sel, g, r) for g, r in zip(given, (v, w, a, al)))
    return v, w, a, al


def _transport_moments(g, q_from, q_to):
    """Re-express the node-axis moments of ``g`` (n, 6) from the frames ``q_from`` in the frames ``q_to``,
    ``R_to^T R_from m`` (forces are world vectors and stay)."""
    m = jax.vmap(lambda a, b, mi: rot.quat_rotate(rot.quat_mul(rot.quat_conj(b), a), mi))(q_from, q_to, g[:, 3:])
    return jnp.concatenate([g[:, :3], m], axis=1)


def _applied(model, q, s):
    """Applied loads at load factor ``s`` without the weight, ``(n, 6)`` (world forces, node-axis moments)."""
    return assembly.external_force(model, q, s, jnp.zeros_like(s)).reshape(model.n_nodes, 6)


def _external(model, physics, x, q, s):
    """Applied loads at load factor ``s`` plus the weight of the mass model, ``(n, 6)``."""
    return _applied(model, q, s) + physics.mass.gravity_force(model, x, q)


def _internal(model, x, q):
    if model.beams is None and not model.solids and model.ties is None:
        return jnp.zeros((model.n_nodes, 6), x.dtype)
    return assembly.internal_force(model, x, q).reshape(model.n_nodes, 6)


class HHT(AbstractIntegrator):
    """Hilber-Hughes-Taylor alpha method on the rotation manifold (see the module docstring).

    **Arguments:**
    - ``alpha`` in ``[-1/3, 0]`` (default ``-0.1``): ``0`` is the trapezoidal rule (no numerical damping, second
      order); negative values damp high frequencies, still second order. A Python float is compiled in; pass a
      JAX array (``jnp.asarray(-0.05)``) to run several values with one compiled program or to vmap over it.
    - ``tangent``: stiffness tangent strategy (default :class:`~corojax.ExactTangent`, the exact derivative).
    - ``tol``, ``increment_tol``: Newton converges when ``|r| <= tol * scale`` (``scale`` the largest of the
      inertia, internal and external force norms of the iterate) or the increment is at round-off, AND the
      scaled increment is ``<= increment_tol`` (translations over the model length, rotations in radians). A
      float32 model uses at least ``1e3 eps`` and ``1e2 eps`` (its round-off floor).
    - ``max_iterations``: Newton iterations per attempt; ``max_cutbacks``: the step may be halved down to ``dt / 2^max_cutbacks``.
    - ``adjoint``: ``None`` (default): adaptive steps with cut-backs, as before (forward mode differentiates
      through the Newton iterations); :class:`~corojax.CheckpointAdjoint`: fixed steps of ``dt`` (no cut-backs) in
      checkpointed scans, each step differentiated implicitly (:mod:`corojax.adjoint`, never through Newton), in
      forward and reverse mode (``jax.jvp``/``jacfwd``/``jax.grad``) with memory bounded by the saved rows.
    """

    alpha: float | Array = -0.1
    tangent: AbstractTangent = ExactTangent()
    tol: float = 1e-10
    increment_tol: float = 1e-8
    max_iterations: int = 12
    max_cutbacks: int = 8
    adjoint: CheckpointAdjoint | None = None

    def __check_init__(self):
        if self.adjoint is not None and not isinstance(self.adjoint, CheckpointAdjoint):
            raise ValueError(f"HHT adjoint must be cj.CheckpointAdjoint(...) or None, got {self.adjoint!r}")
        if isinstance(self.alpha, jax.core.Tracer):
            return
        if not (-1.0 / 3.0 - 1e-12 <= float(self.alpha) <= 0.0):
            raise ValueError(f"HHT alpha must lie in [-1/3, 0], got {self.alpha}")

    @property
    def gamma(self):
        return 0.5 - self.alpha

    @property
    def beta(self):
        return (1.0 - self.alpha) ** 2 / 4.0

    def _run(self, model, physics, load, dt, n_save, save_every, linear_solver):
        return _hht_run(self, model, physics, load, dt, n_save, save_every, linear_solver)



def _newton_correction(model, solver, solver_state, x, q, r, dn, it, values, done, bad):
    """One Newton correction of a time step, ``du = -K^-1 r`` with ``K = values()``, skipped (under ``lax.cond``)
    once ``done`` or when the residual is not finite (``bad``). Returns ``x, q, |du|, iterations, status``."""

    def correct(_):
        du = solver.solve(solver_state, values(), -r)
        singular = ~jnp.all(jnp.isfinite(du))
        du = jnp.where(singular, jnp.zeros_like(du), du)
        xn, qn = assembly.apply_increment(model, x, q, du)
        return xn, qn, _increment_norm(model, du), singular

    def keep(_):
        return x, q, dn, jnp.asarray(False)

    xn, qn, dn, singular = jax.lax.cond(done | bad, keep, correct, None)
    status = RESULTS.where(bad, RESULTS.nonfinite_residual, RESULTS.successful)
    status = RESULTS.where(singular, RESULTS.singular_tangent, status)
    return xn, qn, dn, it + jnp.where(done | bad, 0, 1), status

def _hht_run(hht: HHT, model: Model, physics: _Physics, load, dt, n_save: int, save_every, linear_solver):
    dtype = model.dtype
    alpha, beta, gamma = hht.alpha, hht.beta, hht.gamma
    # float32 cannot reach the float64 defaults: never ask for less than its round-off (float64: unchanged)
    eps = float(jnp.finfo(dtype).eps)
    tol, increment_tol = max(hht.tol, 1e3 * eps), max(hht.increment_tol, 1e2 * eps)
    mask = _free_mask(model)
    free = model.dofs.free.array
    solver_state = linear_solver.init(model.dofs.pattern())
    newton_solver = linear_solver.for_newton()  # Newton corrects a step's solve error: no refined solves
    d = model.dofs
    nnz = d.pattern_rows.array.shape[0]
    dt = jnp.asarray(dt, dtype)
    motion = physics.motion
    if motion is not None:
        moved = np.asarray(motion.nodes, dtype=np.int64)
        selected = np.zeros((model.n_nodes, 1), dtype=bool)
        selected[moved] = True
        selected = jnp.asarray(selected)

    def prescribed(t):
        """Full ``(n, .)`` arrays of the prescribed states at ``t`` (zero elsewhere), or None."""
        if motion is None:
            return None
        parts = motion.state(jnp.asarray(t, dtype))
        zeros = (jnp.zeros((model.n_nodes, 3), dtype), jnp.zeros((model.n_nodes, 4), dtype))
        full = [jnp.zeros_like(zeros[1] if k == 1 else zeros[0]).at[moved].set(p) for k, p in enumerate(parts)]
        return full

    def override_at(t):
        p = prescribed(t)
        return None if p is None else (selected, p[2], p[3], p[4], p[5])

    def place(x, q, t):
        """Put the prescribed nodes at their positions at ``t``."""
        p = prescribed(t)
        if p is None:
            return x, q
        return jnp.where(selected, p[0], x), jnp.where(selected, p[1], q)

    def g_of(x, q, v, w, t):
        """``f_int + f_damp - f_ext(t)`` (n, 6) and the norms of f_int and f_ext."""
        fi = _internal(model, x, q)
        fe = _external(model, physics, x, q, load(t))
        fd = physics.damping_force(model, x, q, v, w)
        g = fi - fe if fd is None else fi + fd - fe
        return g, jnp.maximum(jnp.linalg.norm(fi), jnp.linalg.norm(fe))

    def residual(start, g_start, x, q, h, t1):
        v, w, a, al = _newmark(start, x, q, h, beta, gamma, mask, override_at(t1))
        f_in = physics.inertia(model, x, q, v, w, a, al)
        g1, scale = g_of(x, q, v, w, t1)
        # the moments of step n live in the node frames of step n: carry them into the current frames before
        # combining (adding vectors of different frames costs the alpha-weighted term an O(h) error)
        r = f_in + (1.0 + alpha) * g1 - alpha * _transport_moments(g_start, start.q, q)
        scale = jnp.maximum(scale, jnp.linalg.norm(f_in))
        return r.reshape(-1)[free], scale, g1, (v, w, a, al)

    def dynamic_tangent(start, g_start, x, q, h, t1):
        """Values on the pattern of the inertia and damping parts of the effective tangent (exact, jacfwd)."""
        values = jnp.zeros((nnz,), dtype)

        ov = override_at(t1)

        def node_part(du, x0, q0, v0, w0, a0, al0, xi, qi, mi, Ji, mk, ovi, gi):
            s = _NodeData(x0[None], q0[None], v0[None], w0[None], a0[None], al0[None])
            xx, qq = _apply(xi[None], qi[None], du[None])
            ovi = None if ovi is None else jax.tree.map(lambda arr: arr[None], ovi)
            v, w, a, al = _newmark(s, xx, qq, h, beta, gamma, mk[None], ovi)
            f = _node_inertia_force(mi, Ji, w[0], a[0], al[0])
            f = f - alpha * _transport_moments(gi[None], q0[None], qq)[0]
            if physics.damping is not None and _may_be_nonzero(physics.damping.mass):
                f = f + (1.0 + alpha) * physics.damping.mass * jnp.concatenate([mi * v[0], Ji @ w[0]])
            return f

        m, J = physics.mass.node_inertia(model)
        zero6 = jnp.zeros((6,), dtype)
        Kn = jax.vmap(lambda *args: jax.jacfwd(node_part)(zero6, *args))(
            start.x, start.q, start.v, start.w, start.a, start.alpha, x, q, m, J, mask, ov, g_start
        )
        values = values.at[d.node_slots.array].add(Kn.reshape(-1)[d.node_entries.array])

        has_elem = model.beams is not None and (
            physics.mass.has_element_term
            or (
                physics.damping is not None
                and (_may_be_nonzero(physics.damping.stiffness) or _may_be_nonzero(physics.damping.mass))
            )
        )
        if has_elem:
            conn = model.beams.nodes.array
            se = jax.tree.map(lambda arr: arr[conn], start)
            xe, qe, me = x[conn], q[conn], mask[conn]
            ove = None if ov is None else jax.tree.map(lambda arr: arr[conn], ov)

            def elem_part(du, s, xi, qi, mk, ovk, rest, ref, sec):
                xx, qq = _apply(xi, qi, du.reshape(2, 6))
                v, w, a, al = _newmark(s, xx, qq, h, beta, gamma, mk, ovk)
                f = jnp.zeros((12,), dtype)
                if physics.mass.has_element_term:
                    # the consistent weight depends on the configuration: its load stiffness, HHT-weighted
                    f = f - (1.0 + alpha) * beam_element.gravity_force(xx, qq, ref, sec, model.gravity)
                    f = f + physics.element_inertia_one(xx, qq, v, w, a, al, ref, sec)
                    if physics.damping is not None and _may_be_nonzero(physics.damping.mass):
                        f = f + (1.0 + alpha) * physics.damping.mass * physics.element_momentum_one(xx, qq, v, w, ref, sec)
                if physics.damping is not None and _may_be_nonzero(physics.damping.stiffness):
                    f = f + (1.0 + alpha) * assembly.beam_damping_one(
                        model, xx, qq, v, w, rest, ref, sec, physics.damping.stiffness
                    )
                return f

            zero12 = jnp.zeros((12,), dtype)
            Ke = jax.vmap(lambda *args: jax.jacfwd(elem_part)(zero12, *args))(
                se, xe, qe, me, ove, assembly.beam_rest(model), model.beams.reference, model.beams.section
            )
            values = values + assembly.beam_block_values(model, Ke)
        return values + solid_dynamic_values(start, x, q, h, ov)

    c_M_solid = physics.damping is not None and _may_be_nonzero(physics.damping.mass)
    c_K_solid = physics.damping is not None and _may_be_nonzero(physics.damping.stiffness)

    def solid_dynamic_values(start, x, q, h, ov):
        """The solids' element parts (consistent mass, its damping, stiffness damping) on the pattern: jacfwd of
        their forces through the Newmark relations (lumped solid masses are in the nodal part)."""
        values = jnp.zeros((nnz,), dtype)
        for g, Me, entries, slots in zip(model.solids, physics.solid_masses(model), d.solid_entries, d.solid_slots):
            if Me is None and not c_K_solid:
                continue
            conn = g.nodes.array
            n = conn.shape[1]

            def solid_part(du, s, xi, qi, mk, ovk, X0, mat, Mk, el=g.element, n=n):
                xx = xi + du.reshape(n, 3)
                v, _, a, _ = _newmark(s, xx, qi, h, beta, gamma, mk, ovk)
                f = jnp.zeros((3 * n,), dtype)
                if Mk is not None:
                    f = f + Mk @ a.reshape(-1)
                    if c_M_solid:
                        f = f + (1.0 + alpha) * physics.damping.mass * (Mk @ v.reshape(-1))
                if c_K_solid:
                    f = f + (1.0 + alpha) * physics.damping.stiffness * assembly.solid_damping_one(model, el, xx, v, X0, mat)
                return f

            args = (jax.tree.map(lambda arr: arr[conn], start), x[conn], q[conn], mask[conn],
                    None if ov is None else jax.tree.map(lambda arr: arr[conn], ov), model.x0[conn], g.material, Me)
            zero = jnp.zeros((3 * n,), dtype)
            Ks = jax.vmap(lambda *a: jax.jacfwd(solid_part)(zero, *a))(*args)
            values = values + jax.ops.segment_sum(Ks.reshape(-1)[entries.array], jnp.asarray(slots.array),
                                                  num_segments=nnz)
        return values

    def effective_tangent(start, g_start, x, q, h, t1, tangent):
        """Values of ``dr/du``: ``(1 + alpha)`` times the stiffness tangent of ``tangent`` plus the inertia and damping
        parts (:func:`dynamic_tangent`)."""
        return (1.0 + alpha) * assembly.tangent_values(model, x, q, load(t1), tangent) + dynamic_tangent(
            start, g_start, x, q, h, t1
        )

    def newton(start: _NodeData, g_start, h, t1):
        """Newton on the HHT residual; the residual is evaluated once per iteration, at the top of the loop body
        (one copy of the force kernels in the compiled program), and the correction is skipped once converged."""
        # constant-acceleration predictor
        du0 = jnp.concatenate([h * start.v + 0.5 * h * h * start.a, h * start.w + 0.5 * h * h * start.alpha], axis=1)
        x, q = place(*_apply(start.x, start.q, du0 * mask), t1)
        zero3 = jnp.zeros_like(start.v)

        def cond(c):
            *_, it, done, status = c
            return (~done) & (status == RESULTS.successful) & (it <= hht.max_iterations)

        def body(c):
            x, q, dn, _, _, it, _, _ = c
            r, scale, g1, rates = residual(start, g_start, x, q, h, t1)
            rnorm = jnp.linalg.norm(r)
            bad = ~jnp.isfinite(rnorm)
            done = (it > 0) & _converged(rnorm, dn, scale, tol, increment_tol) & ~bad

            def values():
                return effective_tangent(start, g_start, x, q, h, t1, hht.tangent)

            xn, qn, dn, it, status = _newton_correction(model, newton_solver, solver_state, x, q, r, dn, it, values, done, bad)
            return xn, qn, dn, g1, rates, it, done, status

        g_dummy = jnp.zeros_like(g_start)
        init = (x, q, jnp.asarray(jnp.inf, dtype), g_dummy, (zero3, zero3, zero3, zero3), jnp.asarray(0),
                jnp.asarray(False), RESULTS.successful)
        x, q, _, g1, rates, it, done, status = jax.lax.while_loop(cond, body, init)
        status = RESULTS.where(done | (status != RESULTS.successful), status, RESULTS.newton_failed)
        v, w, a, al = rates
        return _NodeData(x, q, v, w, a, al), g1, it, status

    def step(start: _NodeData, g_start, h, t1):
        """:func:`newton` with exact derivatives by the implicit function theorem (:func:`implicit_step`)."""

        def solve():
            new, g1, it, status = newton(start, g_start, h, t1)
            return (new, g1), (it, status)

        def post(solution, du):
            x, q = assembly.apply_increment(model, solution[0].x, solution[0].q, du)
            r, _, g1, rates = residual(start, g_start, x, q, h, t1)
            return r, (_NodeData(x, q, *rates), g1)

        def exact_tangent(solution):
            return effective_tangent(start, g_start, solution[0].x, solution[0].q, h, t1, ExactTangent())

        (new, g1), (it, status) = implicit_step(solve, post, exact_tangent, linear_solver, d.pattern(), d.n_free)
        return new, g1, it, status

    def applied_work(state, s_factor, du6):
        """Work of the applied loads (gravity excluded: it has a potential) at ``state`` over ``du6`` (n, 6)."""
        return jnp.sum(_applied(model, state.q, s_factor) * du6)

    def _bookkeeping(book, s0, s1, h, t0, t1):
        """Accumulate the work of the applied loads and of damping over a step: the mean of the forces at both ends
        over the step's increment (the scheme's own balance for alpha = 0; a trapezoidal rule on the powers
        instead misses the work of the under-resolved high modes: it overstated the damping work by 6 % on a
        Hexa8 cantilever at dt = 4 ms)."""
        dx = s1.x - s0.x
        theta = _relative_rotation(s0.q, s1.q)
        du = jnp.concatenate([dx, theta], axis=1)
        w_ext = 0.5 * (applied_work(s0, load(t0), du) + applied_work(s1, load(t1), du))
        w_damp = jnp.zeros((), dtype)
        f0 = physics.damping_force(model, s0.x, s0.q, s0.v, s0.w)
        if f0 is not None:
            f1 = physics.damping_force(model, s1.x, s1.q, s1.v, s1.w)
            w_damp = 0.5 * jnp.sum((f0 + f1) * du)
        return (book[0] + w_ext, book[1] + w_damp)

    t0 = jnp.zeros((), dtype)
    x0, q0 = place(*assembly.start_state(model), t0)
    v0, w0 = model.v0 * mask[:, :3], model.w0 * mask[:, 3:]
    p0 = prescribed(t0)
    if p0 is not None:
        v0, w0 = jnp.where(selected, p0[2], v0), jnp.where(selected, p0[3], w0)
    a0, al0 = initial_acceleration(
        model, physics, load, x0, q0, v0, w0, t0, linear_solver, solver_state,
        given=None if p0 is None else (p0[4], p0[5]),
    )
    start = _NodeData(x0, q0, v0, w0, a0, al0)
    g0, _ = g_of(x0, q0, v0, w0, t0)
    if hht.adjoint is None:
        # default: adaptive cut-backs (a while_loop, forward mode only, through the Newton iterations); the fixed-step
        # march cannot cut back, so implicit step derivatives stay opt-in
        outs = _march(newton, _bookkeeping, start, g0, dt, n_save, save_every, hht.max_cutbacks,
                      physics.progress_meter)
    else:
        outs = march_fixed(step, _bookkeeping, start, g0, dt, n_save, save_every, hht.adjoint.levels,
                           physics.progress_meter)
    return _trajectory(model, physics, start, outs)


def _march(newton, bookkeeping, start: _NodeData, aux0, dt, n_save: int, save_every, max_cutbacks: int,
           meter: AbstractProgressMeter = NoProgressMeter()):
    """Steps of ``dt`` with cut-backs, ``save_every`` per saved row (``fori_loop``), ``n_save`` rows (``scan``).

    ``newton(state, aux, h, t1) -> (state, aux, iterations, status)`` takes one step of ``h`` to ``t1`` (``aux``: what
    the integrator carries besides the state, e.g. HHT's forces of step n); ``bookkeeping(book, s0, s1, h, t0, t1)``
    accumulates ``(W_ext, W_damp)`` over an accepted step. On failure the step is halved (down to ``dt /
    2^max_cutbacks``: a failure there ends the run), then grows back by doubling after each success; output times
    stay on the ``dt`` grid.
    ``meter`` is told the fraction of the horizon done after each saved row.
    Returns the stacked rows ``(states, books, t, reached, iterations, cutbacks, statuses)``.
    """
    dtype = start.x.dtype
    horizon = n_save * save_every * dt
    smallest = dt * 0.5**max_cutbacks * (1.0 - 1e-9)

    def advance(carry, _):
        """Advance by ``dt`` with sub-steps (halving on failure, doubling back after success)."""
        state, g_n, book, t, h, alive, k = carry
        t_target = (k + 1).astype(dtype) * dt

        def cond(c):
            _, _, _, t, _, ok, *_ = c
            return ok & (t < t_target - 1e-9 * dt)

        def body(c):
            state, g_n, book, t, h, ok, iters, ncut, _ = c
            h_try = jnp.minimum(h, t_target - t)
            h_try = jnp.where(t_target - t - h_try <= 1e-6 * dt, t_target - t, h_try)
            new, g1, it, status = newton(state, g_n, h_try, t + h_try)
            good = status == RESULTS.successful
            book_new = bookkeeping(book, state, new, h_try, t, t + h_try)
            keep = lambda a, b: jax.tree.map(lambda u, w_: jnp.where(good, u, w_), a, b)  # noqa: E731
            state = keep(new, state)
            g_n = keep(g1, g_n)
            book = keep(book_new, book)
            t = jnp.where(good, t + h_try, t)
            h = jnp.where(good, jnp.minimum(2.0 * h, dt), 0.5 * h)
            ncut = ncut + jnp.where(good, 0, 1)
            ok = good | (h >= smallest)  # steps of at least dt / 2^max_cutbacks
            return state, g_n, book, t, h, ok, iters + it, ncut, status

        init = (state, g_n, book, t, h, alive, jnp.asarray(0), jnp.asarray(0), RESULTS.successful)
        state, g_n, book, t, h, ok, iters, ncut, status = jax.lax.while_loop(cond, body, init)
        reached = ok & (t >= t_target - 1e-9 * dt)
        status = RESULTS.where(reached, RESULTS.successful, RESULTS.where(status == RESULTS.newton_failed, RESULTS.step_failed, status))
        t = jnp.where(reached, t_target, t)
        return (state, g_n, book, t, h, reached, k + 1), (state, book, t, reached, iters, ncut, status)

    def save_block(carry, _):
        def one(_, c):
            carry, all_ok, iters, ncut, status = c
            carry, (_, _, _, reached, it, nc, st) = advance(carry, None)
            status = RESULTS.where((status == RESULTS.successful) & ~reached, st, status)
            return carry, all_ok & reached, iters + it, ncut + nc, status

        zero = jnp.asarray(0)
        init = (carry, jnp.asarray(True), zero, zero, RESULTS.successful)
        carry, all_ok, iters, ncut, status = jax.lax.fori_loop(0, save_every, one, init)
        state, _, book, t, *_ = carry
        progress.report(meter, jnp.where(all_ok, t / horizon, 1.0))
        return carry, (state, book, t, all_ok, iters, ncut, status)

    t0 = jnp.zeros((), dtype)
    book0 = (jnp.zeros((), dtype), jnp.zeros((), dtype))
    carry0 = (start, aux0, book0, t0, dt, jnp.asarray(True), jnp.asarray(0))
    _, outs = jax.lax.scan(save_block, carry0, None, length=n_save)
    return outs


def _trajectory(model: Model, physics: _Physics, start: _NodeData, outs) -> Trajectory:
    """The :class:`Trajectory` of the initial state and the rows of :func:`_march`."""
    states, books, ts, reached, iters, ncut, statuses = outs
    dtype = start.x.dtype
    book0 = (jnp.zeros((), dtype), jnp.zeros((), dtype))

    def prepend(first, rest):
        return jnp.concatenate([first[None], rest])

    states = jax.tree.map(prepend, start, states)
    books = jax.tree.map(prepend, book0, books)
    ts = prepend(jnp.zeros((), dtype), ts)
    first_fail = jnp.argmin(reached)
    status = RESULTS.where(jnp.all(reached), RESULTS.successful, jax.tree.map(lambda s: s[first_fail], statuses))
    parts = jax.vmap(lambda s, b: _energies(model, physics, s.x, s.q, s.v, s.w, b))(states, books)
    return Trajectory(
        t=ts,
        x=states.x,
        q=states.q,
        v=states.v,
        w=states.w,
        a=states.a,
        alpha=states.alpha,
        energy=sum(parts.values()),
        energies=parts,
        converged=prepend(jnp.asarray(True), reached),
        iterations=prepend(jnp.asarray(0, iters.dtype), iters),
        cutbacks=prepend(jnp.asarray(0, ncut.dtype), ncut),
        status=status,
    )


class Midpoint(AbstractIntegrator):
    """Implicit midpoint rule on the rotation manifold in momentum form, a variational integrator that conserves
    linear and angular momentum exactly (to the Newton tolerance) for any mass model.

    Discrete Lagrangian of a step ``h`` from ``(x_n, q_n)`` to ``(x_{n+1}, q_{n+1})``, evaluated at ONE
    configuration, the midpoint::

        x_m = (x_n + x_{n+1}) / 2,   q_m = q_n exp(Theta / 2),   Theta = log(q_n^* q_{n+1}),
        v_m = (x_{n+1} - x_n) / h,   w_m = Theta / h    (node axes; Theta is the same in the frames n, m, n+1)
        L_d = h T(x_m, q_m, v_m, w_m),   forcing  h f(t_m, x_m, q_m) . du_m,   f = f_ext - f_int

    Newton solves the discrete Euler-Lagrange equations ``p_n + D_n L_d + h J_n^T f = 0`` for ``(x_{n+1}, q_{n+1})``
    (``D_n``: derivative with respect to the increments ``(dx, dphi)`` of the state of step n, ``J_n``: the
    derivative of the midpoint increments ``du_m`` with respect to them), then ``p_{n+1} = D_{n+1} L_d + h J_{n+1}^T f``
    and the rates from the mass matrix, ``M(x_{n+1}, q_{n+1}) (v, w)_{n+1} = p_{n+1}``, so that the momenta of the
    saved states are the discrete momenta. ``L_d`` and the midpoint map are invariant under rigid motions and CR
    internal forces are objective (``sum f = 0``, ``sum x x f + R m = 0`` at any one configuration), so the
    discrete Noether theorem gives exact conservation of linear and angular momentum of a free body (HHT, with
    end-point forces, conserves angular momentum only to O(h^2)). With :class:`LumpedMass` this is the midpoint
    rule ``m (v_{n+1} - v_n) = h f_m``, ``x_{n+1} - x_n = h (v_n + v_{n+1}) / 2`` for translations.

    Second order, symmetric, no numerical damping; the energy is not conserved exactly: its error is O(h^2)
    (range 2.0e-4 E0 at dt = 5 ms and 4.7e-5 E0 at 2.5 ms over 1 s of a tumbling beam; long runs not studied). An
    energy-momentum method would need a discrete gradient of the strain energy. The Newton tangent is exact
    (``jax.jacrev`` per element, ``jax.jacfwd`` per node). Supports loads scaled in time (evaluated at ``t_m``) and
    fixed dofs; not Rayleigh damping or prescribed motion (use :class:`HHT`).

    **Arguments:**
    - ``tol``, ``increment_tol``: Newton converges when ``|r| <= tol * scale`` (``scale`` the largest momentum or
      impulse norm of the step) or the increment is at round-off, AND the scaled increment is ``<= increment_tol``.
      Momenta are conserved to about ``tol`` per step.
    - ``max_iterations``: Newton iterations per attempt; ``max_cutbacks``: the step may be halved down to ``dt / 2^max_cutbacks``.
    """

    tol: float = 1e-12
    increment_tol: float = 1e-10
    max_iterations: int = 12
    max_cutbacks: int = 8

    def _run(self, model, physics, load, dt, n_save, save_every, linear_solver):
        return _midpoint_run(self, model, physics, load, dt, n_save, save_every, linear_solver)


def _relative_rotation(q0, q1):
    """``log(q0^* q1)`` per node, ``(k, 3)``."""
    return jax.vmap(lambda a, b: rot.quat_log(rot.quat_mul(rot.quat_conj(a), b)))(q0, q1)


def _midpoint_state(x0, q0, x1, q1, h):
    """Midpoint configuration and rates of a step, ``(x_m, q_m, v_m, w_m)`` for ``k`` nodes."""
    theta = _relative_rotation(q0, q1)
    q_m = jax.vmap(lambda a, t: rot.quat_mul(a, rot.quat_exp(0.5 * t)))(q0, theta)
    return 0.5 * (x0 + x1), q_m, (x1 - x0) / h, theta / h


def _midpoint_rows(kinetic, force, x0, q0, x1, q1, h):
    """Discrete Euler-Lagrange rows of ``k`` nodes: ``(D_n, D_{n+1})`` of ``h kinetic(mid)`` plus the virtual work
    ``h force(x_m, q_m) . du_m`` (``force`` (k, 6): world forces, node-axis moments at ``q_m``), each ``(k, 6)``,
    and the impulse ``h force`` (for the convergence scale)."""
    zero = jnp.zeros((x0.shape[0], 6), x0.dtype)

    def mid(e0, e1):
        return _midpoint_state(*_apply(x0, q0, e0), *_apply(x1, q1, e1), h)

    x_m, q_m, _, _ = mid(zero, zero)

    def increments_and_action(e0, e1):
        xe, qe, ve, we = mid(e0, e1)
        return jnp.concatenate([xe - x_m, _relative_rotation(q_m, qe)], axis=1), h * kinetic(xe, qe, ve, we)

    impulse = h * force(x_m, q_m)
    vjp = jax.vjp(increments_and_action, zero, zero)[1]
    rows_n, rows_n1 = vjp((impulse, jnp.ones((), x0.dtype)))
    return rows_n, rows_n1, impulse


def _midpoint_run(mp: Midpoint, model: Model, physics: _Physics, load, dt, n_save: int, save_every, linear_solver):
    dtype = model.dtype
    mask = _free_mask(model)
    free = model.dofs.free.array
    d = model.dofs
    nnz = d.pattern_rows.array.shape[0]
    solver_state = linear_solver.init(d.pattern())
    newton_solver = linear_solver.for_newton()
    dt = jnp.asarray(dt, dtype)
    m_node, J_node = physics.mass.node_inertia(model)
    # the nodal part of the mass model's weight; with an element term, the beams' consistent weight is an element
    # force evaluated at the midpoint like the internal forces
    weight = physics.mass.nodal_weight(model)
    elements = model.beams is not None
    if elements:
        conn = model.beams.nodes.array
        ref, sec = model.beams.reference, model.beams.section
        rest_e = assembly.beam_rest(model)

    follow = model.followers is not None
    if follow:  # follower loads per node (node axes), zero elsewhere; only scenes that have them trace these terms
        fl = model.followers
        follower_force = jnp.zeros_like(model.force).at[fl.nodes.array].set(fl.force)
        follower_moment = jnp.zeros_like(model.moment).at[fl.nodes.array].set(fl.moment)
    else:
        follower_force = follower_moment = jnp.zeros_like(model.force)

    def node_rows(x0, q0, x1, q1, m, J, F, Mw, Ff, Mf, s, h):
        """One node: its rigid-body inertia and the applied loads (world force ``F``, world moment ``Mw`` at load
        factor ``s``, weight included in ``F``; follower force ``Ff`` and moment ``Mf`` in node axes)."""
        kinetic = lambda xm, qm, vm, wm: _node_kinetic(m, J, vm[0], wm[0])  # noqa: E731

        def force(xm, qm):
            f = F
            moment = rot.quat_rotate(rot.quat_conj(qm[0]), s * Mw)
            if follow:
                f = f + s * rot.quat_rotate(qm[0], Ff)
                moment = moment + s * Mf
            return jnp.concatenate([f, moment])[None]

        return tuple(r[0] for r in _midpoint_rows(kinetic, force, x0[None], q0[None], x1[None], q1[None], h))

    def element_rows(x0, q0, x1, q1, r, sc, rest, h):
        """One beam: internal forces and, for mass models with an element term, its kinetic energy."""
        if physics.mass.has_element_term:
            M = physics.mass.element_mass(r, sc)

            def kinetic(xm, qm, vm, wm):
                u = _to_local(physics.mass.element_blocks(xm, qm, r), jnp.concatenate([vm, wm], axis=1))
                return 0.5 * u @ M @ u

            def force(xm, qm):
                f = beam_element.gravity_force(xm, qm, r, sc, model.gravity) - assembly.beam_force_one(
                    model, xm, qm, rest, r, sc
                )
                return f.reshape(2, 6)
        else:
            kinetic = lambda *_: jnp.zeros((), dtype)  # noqa: E731
            force = lambda xm, qm: -assembly.beam_force_one(model, xm, qm, rest, r, sc).reshape(2, 6)  # noqa: E731
        return _midpoint_rows(kinetic, force, x0, q0, x1, q1, h)

    solid_M = physics.solid_masses(model)

    def solid_rows(x0, x1, Mk, X0, mat, el, h):
        """One solid element: its rows ``(3n,)`` for steps n and n+1 and its impulse (constant mass, so
        ``-/+ M v_m``, plus ``h / 2`` times the forces at the midpoint; lumped masses are in the node rows)."""
        mv = jnp.zeros((x0.size,), dtype) if Mk is None else Mk @ ((x1 - x0).reshape(-1) / h)
        impulse = -h * assembly.solid_force_one(model, el, 0.5 * (x0 + x1), X0, mat)
        return -mv + 0.5 * impulse, mv + 0.5 * impulse, impulse

    def solid_args(g, Mk, start, x):
        conn = g.nodes.array
        return start.x[conn], x[conn], Mk, model.x0[conn], g.material

    ties = model.ties
    tie_dofs9 = np.r_[0:6, 6:9]  # the 9 used of the link's (2 nodes, 6) increments

    def tie_rows(x0, q0, x1, q1, d, k, h):
        """One tie link (massless): rows ``(2, 6)`` of its two nodes for steps n and n+1 and the impulse, the
        link's force at the midpoint."""

        def force(xm, qm):
            f = -tie_element.internal_force(xm[0], qm[0], xm[1], d, k)
            return jnp.stack([f[:6], jnp.concatenate([f[6:], jnp.zeros((3,), dtype)])])

        return _midpoint_rows(lambda *_: jnp.zeros((), dtype), force, x0, q0, x1, q1, h)

    def tie_args(start, x, q):
        tn = ties.nodes.array
        return start.x[tn], start.q[tn], x[tn], q[tn], ties.offset, ties.stiffness

    def node_args(start, x, q, t_m):
        s = load(t_m)
        return (start.x, start.q, x, q, m_node, J_node, s * model.force + weight, model.moment, follower_force,
                follower_moment, s)

    def all_rows(start, x, q, h, t_m):
        """Assembled ``(n, 6)`` rows for step n, step n+1 and the forcing norm."""
        args = node_args(start, x, q, t_m)
        r0, r1, wf = jax.vmap(node_rows, in_axes=(0,) * 10 + (None, None))(*args, h)
        scale = jnp.linalg.norm(wf)
        if elements:
            e0, e1, ef = jax.vmap(element_rows, in_axes=(0,) * 7 + (None,))(
                start.x[conn], start.q[conn], x[conn], q[conn], ref, sec, rest_e, h
            )
            r0, r1 = r0 + _scatter_elements(model, e0), r1 + _scatter_elements(model, e1)
            scale = jnp.maximum(scale, jnp.linalg.norm(ef))
        for g, Mk in zip(model.solids, solid_M):
            s0, s1, sf = jax.vmap(lambda *a, el=g.element: solid_rows(*a, el, h))(*solid_args(g, Mk, start, x))
            r0, r1 = r0 + _scatter_solid(model, g, s0), r1 + _scatter_solid(model, g, s1)
            scale = jnp.maximum(scale, jnp.linalg.norm(sf))
        if ties is not None:
            t0, t1, tf = jax.vmap(lambda *a: tie_rows(*a, h))(*tie_args(start, x, q))
            tn = ties.nodes.array
            r0, r1 = r0.at[tn].add(t0), r1.at[tn].add(t1)
            scale = jnp.maximum(scale, jnp.linalg.norm(tf))
        return r0, r1, scale

    def tangent(start, x, q, h, t_m):
        """Exact ``d rows_n / d(x_{n+1}, q_{n+1})`` on the pattern (jacfwd per node, jacrev per element)."""
        args = node_args(start, x, q, t_m)

        def node_jac(x0, q0, x1, q1, *rest):
            def f(du):
                xx, qq = _apply(x1[None], q1[None], du[None])
                return node_rows(x0, q0, xx[0], qq[0], *rest, h)[0]

            return jax.jacfwd(f)(jnp.zeros((6,), dtype))

        Kn = jax.vmap(node_jac, in_axes=(0,) * 10 + (None,))(*args)
        values = jnp.zeros((nnz,), dtype).at[d.node_slots.array].add(Kn.reshape(-1)[d.node_entries.array])
        if elements:

            def elem_jac(x0, q0, x1, q1, r, sc, rest):
                # jacrev, not jacfwd: with jacfwd XLA:CPU fused the scalar-form beam frame into the fusions of the
                # (12 directions x 12 rows) outputs and recomputed it per entry: 40 ms per step on a 4-element
                # free beam (lumped mass), 4.9 ms with jacrev (2026-12-22)
                f = lambda du: element_rows(x0, q0, *_apply(x1, q1, du.reshape(2, 6)), r, sc, rest, h)[0].reshape(-1)  # noqa: E731
                return jax.jacrev(f)(jnp.zeros((12,), dtype))

            Ke = jax.vmap(elem_jac)(start.x[conn], start.q[conn], x[conn], q[conn], ref, sec, rest_e)
            values = values + jax.ops.segment_sum(
                Ke.reshape(-1)[d.beam_entries.array], jnp.asarray(d.beam_slots.array), num_segments=nnz
            )
        for g, Mk, entries, slots in zip(model.solids, solid_M, d.solid_entries, d.solid_slots):

            def solid_jac(x0, x1, *rest, el=g.element):
                return jax.jacfwd(lambda y: solid_rows(x0, y, *rest, el, h)[0].reshape(-1))(x1).reshape(x1.size, -1)

            Ks = jax.vmap(solid_jac)(*solid_args(g, Mk, start, x))
            values = values + jax.ops.segment_sum(
                Ks.reshape(-1)[entries.array], jnp.asarray(slots.array), num_segments=nnz
            )
        if ties is not None:

            def tie_jac(x0, q0, x1, q1, dd, kk):
                def f(du):
                    return tie_rows(x0, q0, *_apply(x1, q1, du.reshape(2, 6)), dd, kk, h)[0].reshape(-1)[tie_dofs9]

                return jax.jacfwd(f)(jnp.zeros((12,), dtype))[:, tie_dofs9]

            Kt = jax.vmap(tie_jac)(*tie_args(start, x, q))
            values = values + jax.ops.segment_sum(
                Kt.reshape(-1)[d.tie_entries.array], jnp.asarray(d.tie_slots.array), num_segments=nnz
            )
        return values

    def rates_from_momenta(x, q, p):
        """``(v, w)`` from ``M(x, q) (v, w) = p`` on the free dofs (zero at fixed dofs)."""
        values = mass_matrix_values(model, physics.mass, x, q)
        vel = assembly.expand_free(model, linear_solver.solve(solver_state, values, p.reshape(-1)[free]))
        return vel[:, :3], vel[:, 3:]

    def newton(start: _NodeData, p_n, h, t1):
        t_m = t1 - 0.5 * h
        du0 = jnp.concatenate([h * start.v, h * start.w], axis=1)  # constant-velocity predictor
        x, q = _apply(start.x, start.q, du0 * mask)

        def cond(c):
            *_, it, done, status = c
            return (~done) & (status == RESULTS.successful) & (it <= mp.max_iterations)

        def body(c):
            x, q, dn, _, it, _, _ = c
            r0, r1, scale = all_rows(start, x, q, h, t_m)
            r = (r0 + p_n).reshape(-1)[free]
            rnorm = jnp.linalg.norm(r)
            scale = jnp.maximum(scale, jnp.maximum(jnp.linalg.norm(p_n), jnp.linalg.norm(r1)))
            bad = ~jnp.isfinite(rnorm)
            done = (it > 0) & _converged(rnorm, dn, scale, mp.tol, mp.increment_tol) & ~bad

            xn, qn, dn, it, status = _newton_correction(
                model, newton_solver, solver_state, x, q, r, dn, it, lambda: tangent(start, x, q, h, t_m), done, bad
            )
            return xn, qn, dn, r1, it, done, status

        init = (x, q, jnp.asarray(jnp.inf, dtype), jnp.zeros_like(p_n), jnp.asarray(0), jnp.asarray(False),
                RESULTS.successful)
        x, q, _, p1, it, done, status = jax.lax.while_loop(cond, body, init)
        status = RESULTS.where(done | (status != RESULTS.successful), status, RESULTS.newton_failed)
        p1 = p1 * mask
        v, w = rates_from_momenta(x, q, p1)
        return _NodeData(x, q, v, w, jnp.zeros_like(v), jnp.zeros_like(w)), p1, it, status

    def bookkeeping(book, s0, s1, h, t0, t1):
        """Work of the applied loads (weight excluded) at the midpoint over the step's increments."""
        x_m, q_m, v_m, w_m = _midpoint_state(s0.x, s0.q, s1.x, s1.q, h)
        fe = _applied(model, q_m, load(0.5 * (t0 + t1)))
        return (book[0] + h * jnp.sum(fe * jnp.concatenate([v_m, w_m], axis=1)), book[1])

    x0, q0 = model.x0, model.q0
    v0, w0 = model.v0 * mask[:, :3], model.w0 * mask[:, 3:]
    # accelerations are not part of the scheme: computed for the saved rows at the end
    start = _NodeData(x0, q0, v0, w0, jnp.zeros_like(v0), jnp.zeros_like(w0))
    p0 = physics.momenta(model, x0, q0, v0, w0) * mask
    states, books, ts, reached, iters, ncut, statuses = _march(
        newton, bookkeeping, start, p0, dt, n_save, save_every, mp.max_cutbacks, physics.progress_meter
    )

    def accelerations(row):
        return initial_acceleration(model, physics, load, *row, linear_solver, solver_state)

    traj = _trajectory(model, physics, start, (states, books, ts, reached, iters, ncut, statuses))
    a, al = jax.lax.map(accelerations, (traj.x, traj.q, traj.v, traj.w, traj.t))
    return eqx.tree_at(lambda tr: (tr.a, tr.alpha), traj, (a, al))


def _energies(model: Model, physics: _Physics, x, q, v, w, book) -> dict:
    """Energy parts of a state: kinetic, strain, gravity potential of the mass model (zero at the reference
    state), external (minus the work of the applied loads, ``book[0]``), damping (dissipated work, ``book[1]``)."""
    gravity = physics.mass.gravity_potential(model, x, q) - physics.mass.gravity_potential(model, model.x0, model.q0)
    return {
        "kinetic": physics.kinetic_energy(model, x, q, v, w),
        "strain": _strain_energy(model, x, q),
        "gravity": gravity,
        "external": -book[0],
        "damping": book[1],
    }


def initial_acceleration(model, physics, load, x, q, v, w, t, linear_solver, solver_state=None, given=None):
    """Accelerations consistent with the initial state: ``M [a, alpha] = f_ext - f_int - f_damp - F_inertia(a=0)``
    on the free dofs; fixed dofs get zero, or ``given = (a, alpha)`` (full arrays, prescribed nodes)."""
    d = model.dofs
    if solver_state is None:
        solver_state = linear_solver.init(d.pattern())
    zero = jnp.zeros_like(x)
    g = _internal(model, x, q) - _external(model, physics, x, q, load(t))
    fd = physics.damping_force(model, x, q, v, w)
    if fd is not None:
        g = g + fd
    a_fixed, al_fixed = (zero, zero) if given is None else given
    quad = physics.inertia(model, x, q, v, w, a_fixed, al_fixed)  # velocity terms and prescribed accelerations
    rhs = -(g + quad).reshape(-1)[d.free.array]
    values = mass_matrix_values(model, physics.mass, x, q)
    acc = linear_solver.solve(solver_state, values, rhs)
    acc = assembly.expand_free(model, acc)
    return acc[:, :3] + a_fixed, acc[:, 3:] + al_fixed


def _physics_arguments(mass, damping, load):
    """``simulate``'s ``mass``, ``damping`` and ``load`` checked, with their defaults."""
    mass = ConsistentMass() if mass is None else mass
    if not isinstance(mass, AbstractMass):
        raise ValueError(f"mass must be cj.ConsistentMass() or cj.LumpedMass(), got {mass!r}")
    if damping is not None and not isinstance(damping, RayleighDamping):
        raise ValueError(f"damping must be cj.RayleighDamping(...) or None, got {damping!r}")
    load = _constant_one if load is None else load
    if not callable(load):
        raise ValueError(f"load must be a callable of time or a cj.TimeTable, got {load!r}")
    return mass, damping, load


@eqx.filter_jit
def _dynamic_reactions(model: Model, physics: _Physics, load, traj: Trajectory):
    from .postprocess import fixed_dofs  # noqa: PLC0415

    fixed = fixed_dofs(model)

    def row(x, q, v, w, a, alpha, t):
        out_of_balance = physics.inertia(model, x, q, v, w, a, alpha) + _internal(model, x, q)
        out_of_balance = out_of_balance - _external(model, physics, x, q, load(t))
        fd = physics.damping_force(model, x, q, v, w)
        if fd is not None:
            out_of_balance = out_of_balance + fd
        r = jnp.where(fixed, out_of_balance, jnp.zeros_like(out_of_balance))
        return jnp.concatenate([r[:, :3], jax.vmap(rot.quat_rotate)(q, r[:, 3:])], axis=1)

    return jax.vmap(row)(traj.x, traj.q, traj.v, traj.w, traj.a, traj.alpha, traj.t)


def dynamic_reactions(
    model: Model, traj: Trajectory, *, mass=None, damping=None, load=None
) -> Float[Array, "T nodes 6"]:
    """Support reactions along a trajectory, ``(T, n_nodes, 6)``: at each saved row, the force (N) and moment (N m)
    that the supports exert on each node, in world axes; zero at the free dofs.

    D'Alembert's balance of the fixed dofs at the row's state, velocities and accelerations: ``R = F_inertia +
    f_int + f_damp - f_ext(t)``, with the inertia forces of the mass model (those of the free nodes' motion that
    the consistent mass couples into the supports, and the support nodes' own masses where a
    :class:`PrescribedMotion` drives them), the damping and the loads (scaled by ``load(t)``, the weight in
    full). Pass the ``mass``, ``damping`` and ``load`` that :func:`simulate` was given (defaults the same). The
    saved accelerations of :class:`HHT` (``alpha != 0``) balance the alpha-weighted forces of the scheme, so there
    the reactions carry the scheme's O(alpha dt) departure from the instantaneous balance. A row that was not
    reached repeats the last reached one.
    """
    if not isinstance(model, Model):
        raise ValueError(f"dynamic_reactions expects a Model from Scene.build(), got {type(model).__name__}")
    if not isinstance(traj, Trajectory):
        raise ValueError(f"dynamic_reactions expects the Trajectory of simulate(model, ...), got {type(traj).__name__}")
    n = model.n_nodes
    if traj.x.ndim != 3 or traj.x.shape[1:] != (n, 3):
        raise ValueError(
            f"dynamic_reactions: the trajectory holds states of shape {traj.x.shape[1:]}, not ({n}, 3) for this "
            f"model's {n} nodes (a batched trajectory: use jax.vmap)"
        )
    mass, damping, load = _physics_arguments(mass, damping, load)
    return _dynamic_reactions(model, _Physics(mass, damping), load, traj)


def _simulate(model, integrator, physics, load, dt, n_save, save_every, linear_solver):
    traj = integrator._run(model, physics, load, dt, n_save, save_every, linear_solver)
    # traced values Scene.build() could not check: the status says so and no row claims convergence
    invalid = validation.invalid_values(model, dynamics=True)
    return eqx.tree_at(
        lambda tr: (tr.status, tr.converged),
        traj,
        (RESULTS.where(invalid, RESULTS.invalid_model, traj.status), traj.converged & ~invalid),
    )


_simulate_jit = eqx.filter_jit(_simulate)


def simulate(
    model: Model,
    t_end: float,
    dt: float,
    *,
    integrator=None,
    mass=None,
    damping=None,
    load=None,
    motion=None,
    save_every: int = 1,
    linear_solver: AbstractLinearSolver | None = None,
    progress_meter: AbstractProgressMeter = NoProgressMeter(),
    throw: bool = True,
) -> Trajectory:
    """Transient dynamics from the model's initial state (``Scene.set_velocity``; accelerations consistent).

    A preloaded model (:func:`corojax.with_preload`, :class:`HHT` and :class:`Diffrax`) starts from the preload's
    static equilibrium (with the model's initial velocities), the preload applied in full at all times beside the
    loads scaled by ``load(t)``: e.g. a structure sagging under its weight, then excited. The preload holds the
    weight of its static stage (``Scene.add_gravity`` there, lumped at the nodes as in statics), so build the
    dynamic stage without gravity; released with no load of its own, it stays at the preload's equilibrium.

    **Arguments:**
    - ``t_end``, ``dt``: end time and output step (s); ``t_end / dt`` must be a whole number of steps.
    - ``integrator``: :class:`HHT` (default ``HHT(alpha=-0.1)``), :class:`Midpoint` (momentum-conserving) or
      :class:`Diffrax`.
    - ``mass``: :class:`ConsistentMass` (default) or :class:`LumpedMass`.
    - ``damping``: :class:`RayleighDamping` or ``None`` (default, undamped).
    - ``load``: load factor of the applied loads as a function of time (a JAX-traceable callable or a
      :class:`TimeTable`); default 1 at all times. Gravity is never scaled.
    - ``motion``: a :class:`PrescribedMotion` of fully fixed nodes (HHT only), or ``None``.
    - ``save_every``: keep every ``k``-th step (default every step); the number of steps must be a multiple.
    - ``linear_solver``: as in :func:`corojax.solve_static`.
    - ``progress_meter``: :class:`~corojax.TextProgressMeter` or :class:`~corojax.TqdmProgressMeter` to show the
      saved rows done (HHT and Midpoint; one host call per row); for :class:`Diffrax` pass diffrax's own meter
      to ``cj.Diffrax(..., progress_meter=...)``.
    - ``throw``: raise :class:`corojax.SolverError` (carrying the trajectory) if a step fails.

    **Returns:** a :class:`Trajectory`.
    """
    if not isinstance(model, Model):
        raise ValueError(f"simulate expects a Model from Scene.build(), got {type(model).__name__}")
    validation.refuse_support_motion(model, "simulate", "move supports in time with simulate(..., motion="
                                     "cj.PrescribedMotion(...)), or build the scene without them")
    t_end, dt = float(t_end), float(dt)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be positive and finite, got {t_end}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive and finite, got {dt}")
    n_steps = int(round(t_end / dt))
    if n_steps < 1 or abs(n_steps * dt - t_end) > 1e-9 * t_end:
        raise ValueError(f"t_end / dt must be a whole number of steps, got {t_end} / {dt} = {t_end / dt}")
    if not isinstance(save_every, int) or save_every < 1 or n_steps % save_every:
        raise ValueError(f"save_every must be a positive divisor of the {n_steps} steps, got {save_every!r}")
    integrator = HHT() if integrator is None else integrator
    if not isinstance(integrator, AbstractIntegrator):
        raise ValueError(f"integrator must be cj.HHT(...), cj.Midpoint() or cj.Diffrax(...), got {integrator!r}")
    if isinstance(integrator, Midpoint) and damping is not None:
        raise ValueError("damping is not supported by the Midpoint integrator (use cj.HHT)")
    if isinstance(integrator, Midpoint) and model.preload is not None:
        raise ValueError("a preload (cj.with_preload) is not supported by the Midpoint integrator (use cj.HHT or "
                         "cj.Diffrax)")
    mass, damping, load = _physics_arguments(mass, damping, load)
    if motion is not None:
        if not isinstance(motion, PrescribedMotion):
            raise ValueError(f"motion must be a cj.PrescribedMotion, got {motion!r}")
        if not isinstance(integrator, HHT):
            raise ValueError("prescribed motion is supported by the HHT integrator only")
        g2f = model.dofs.global_to_free.array.reshape(model.n_nodes, 6)
        for node in motion.nodes:
            if not (isinstance(node, (int, np.integer)) and 0 <= node < model.n_nodes):
                raise ValueError(f"PrescribedMotion: unknown node id {node!r}")
            if np.any(g2f[node] >= 0):
                raise ValueError(f"PrescribedMotion: node {node} must have all six dofs fixed (Scene.fix(node))")
    progress.check(progress_meter)
    if progress_meter.enabled and not isinstance(integrator, (HHT, Midpoint)):
        raise ValueError("progress_meter applies to HHT and Midpoint; give diffrax's meter to cj.Diffrax(progress_meter=...)")
    linear_solver = default_solver() if linear_solver is None else linear_solver
    if isinstance(integrator, HHT):
        # alpha as an array leaf: HHT runs with other alphas reuse the compiled program
        integrator = eqx.tree_at(lambda h: h.alpha, integrator, jnp.asarray(integrator.alpha, model.dtype))
    # dt and the steps per saved row are traced: another dt or t_end with the same number of rows reuses the
    # compiled program
    relieve_memory_maps()
    with progress.running(progress_meter, "simulate"):
        traj = _simulate_jit(
            model,
            integrator,
            _Physics(mass, damping, motion, progress_meter),
            load,
            jnp.asarray(dt, model.dtype),
            n_steps // save_every,
            # the adjoint's scans need a static number of steps per row
            save_every if isinstance(integrator, HHT) and integrator.adjoint is not None else jnp.asarray(save_every),
            linear_solver,
        )
    if throw:
        status = traj.status
        if status.is_traced():
            traj = status.error_if(traj, status != RESULTS.successful)
        elif not bool(status == RESULTS.successful):
            last = int(np.argmin(np.asarray(traj.converged))) - 1
            raise SolverError(f"{RESULTS[status]} (reached t = {float(traj.t[max(last, 0)]):.6g})", traj)
    return traj


# ----------------------------------------------------------------------------------------------------------------
# modes


class Modes(eqx.Module):
    """Free-vibration modes at the reference state: ``omega`` ``(k,)`` (rad/s), ``frequency`` ``(k,)`` (Hz),
    ``shapes`` ``(k, n_nodes, 6)`` (mass-normalized, zero at fixed dofs)."""

    omega: Float[Array, " k"]
    frequency: Float[Array, " k"]
    shapes: Float[Array, "k nodes 6"]


def _dense_free(model, values):
    return to_dense(model.dofs.pattern(), values)


def mass_matrix_values(model: Model, mass: AbstractMass, x=None, q=None) -> Float[Array, " nnz"]:
    """Mass matrix on the tangent's sparsity pattern at a state (default: the reference state)."""
    x = model.x0 if x is None else x
    q = model.q0 if q is None else q
    d = model.dofs
    nnz = d.pattern_rows.array.shape[0]
    m, J = mass.node_inertia(model)
    Mn = jax.vmap(lambda mi, Ji: jax.scipy.linalg.block_diag(mi * jnp.eye(3, dtype=x.dtype), Ji))(m, J)
    values = jnp.zeros((nnz,), x.dtype).at[d.node_slots.array].add(Mn.reshape(-1)[d.node_entries.array])
    if mass.has_element_term and model.beams is not None:
        xe, qe = _beam_state(model, x, q)
        ref, sec = model.beams.reference, model.beams.section
        Ke = jax.vmap(lambda x, q, r, s: _element_mass_matrix(mass.element_blocks(x, q, r), mass.element_mass(r, s)))(
            xe, qe, ref, sec
        )
        values = values + assembly.beam_block_values(model, Ke)
    for Me, entries, slots in zip(_Physics(mass, None).solid_masses(model), d.solid_entries, d.solid_slots):
        if Me is not None:
            values = values + jax.ops.segment_sum(
                Me.reshape(-1)[entries.array], jnp.asarray(slots.array), num_segments=nnz
            )
    return values


@eqx.filter_jit
def _modes(model, k, mass, tangent):
    x, q = assembly.start_state(model)  # the reference state, or a preload's equilibrium
    K = _dense_free(model, assembly.tangent_values(model, x, q, jnp.zeros((), model.dtype), tangent))
    M = _dense_free(model, mass_matrix_values(model, mass, x, q))
    K = 0.5 * (K + K.T)
    # M = L L^T: K phi = omega^2 M phi  <=>  (L^-1 K L^-T) y = omega^2 y, phi = L^-T y; L^-1 with a product-only
    # derivative, so that derivatives under vmap add no LAPACK calls beside these (linalg._cholesky_inverse)
    inv = _cholesky_inverse(0.5 * (M + M.T))
    A = inv @ K @ inv.T
    A = 0.5 * (A + A.T)
    lam, Y = jnp.linalg.eigh(A)
    lam, Y = lam[:k], Y[:, :k]
    phi = inv.T @ Y  # M-orthonormal
    omega = jnp.sqrt(jnp.maximum(lam, 0.0))
    shapes = jax.vmap(lambda p: assembly.expand_free(model, p))(phi.T)
    return Modes(omega=omega, frequency=omega / (2.0 * jnp.pi), shapes=shapes)


def modes(model: Model, k: int = 6, *, mass: AbstractMass | None = None, tangent: AbstractTangent | None = None) -> Modes:
    """Lowest ``k`` natural frequencies and mode shapes at the reference state (undeformed, unloaded):
    generalized eigenproblem ``K phi = omega^2 M phi`` on the free dofs, dense (a model of up to a few
    thousand dofs). Differentiable with respect to the model's float leaves (distinct eigenvalues).

    A preloaded model (:func:`corojax.with_preload`) vibrates about the preload's equilibrium: ``K`` is the tangent
    there (the preload's geometric and load stiffness included: a tensioned beam stiffens) and ``M`` the mass
    matrix at that state; the model's own loads do not enter. A preload with follower loads is refused (its
    stiffness is not symmetric)."""
    if not isinstance(model, Model):
        raise ValueError(f"modes expects a Model from Scene.build(), got {type(model).__name__}")
    if model.preload is not None and model.preload.followers is not None:
        raise ValueError("modes: the model's preload has follower loads, whose stiffness is not symmetric (flutter: "
                         "look at the eigenvalues of M^-1 K at the loaded state instead)")
    n_free = model.dofs.n_free
    if not isinstance(k, int) or not 1 <= k <= n_free:
        raise ValueError(f"k must be an integer in [1, {n_free}] (free dofs), got {k!r}")
    mass = ConsistentMass() if mass is None else mass
    tangent = ExactTangent() if tangent is None else tangent
    relieve_memory_maps()
    return _modes(model, k, mass, tangent)
