"""Quantities recovered from a state: support reactions and beam section forces.

Both are plain functions of ``(model, x, q)``: pass a solution (``res.x``, ``res.q`` of :func:`~corojax.solve_static`,
a row of a trajectory), and ``jax.grad``, ``jax.vmap`` and ``jax.jit`` go through them (through the solution too:
its derivatives come from the implicit function theorem).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import assembly
from . import rotations as rot
from .elements import beam as beam_element
from .model import Model

__all__ = ["SectionForces", "fixed_dofs", "reactions", "section_forces"]


def _check_state(fn: str, model: Model, x, q) -> None:
    if not isinstance(model, Model):
        raise ValueError(f"{fn} expects a Model from Scene.build(), got {type(model).__name__}")
    n = model.n_nodes
    for name, a, width in (("x", x, 3), ("q", q, 4)):
        shape = getattr(a, "shape", None)
        if shape != (n, width):
            raise ValueError(f"{fn}: {name} must have shape ({n}, {width}) for this model's {n} nodes, got {shape}")


def fixed_dofs(model: Model) -> np.ndarray:
    """``(n_nodes, 6)`` bool, NumPy: the dofs held by supports (a point node's rotation slots are not dofs: False)."""
    fixed = model.dofs.eliminated
    if model.dofs.point is not None:
        fixed[np.asarray(model.dofs.point.array), 3:] = False
    return fixed


def reactions(
    model: Model, x: Float[Array, "nodes 3"], q: Float[Array, "nodes 4"], load_factor=1.0
) -> Float[Array, "nodes 6"]:
    """Support reactions of a static equilibrium, ``(n_nodes, 6)``: the force (N) and moment (N m) that the supports
    exert on each node, both in world axes; zero at the free dofs.

    The reaction is the out-of-balance force ``f_int - lam f_ext`` on the fixed dofs (node-axis moments turned into
    world axes with the node's rotation), with the loads of :func:`~corojax.solve_static` (dead and follower loads
    and the weight, all scaled by ``load_factor``; pass ``res.load_factor`` when a solve stopped short of 1). At an
    equilibrium the reactions and the loads are in balance: ``sum R_force + sum F = 0``. Static: inertia and damping
    forces of a dynamic state are not included (:func:`corojax.dynamic_reactions` includes them).
    """
    _check_state("reactions", model, x, q)
    lam = jnp.asarray(load_factor, model.dtype)
    out_of_balance = assembly.internal_force(model, x, q) - assembly.external_force(model, q, lam)
    out_of_balance = out_of_balance.reshape(model.n_nodes, 6)
    r = jnp.where(fixed_dofs(model), out_of_balance, jnp.zeros_like(out_of_balance))
    moment_world = jax.vmap(rot.quat_rotate)(q, r[:, 3:])
    return jnp.concatenate([r[:, :3], moment_world], axis=1)


class SectionForces(eqx.Module):
    """Section forces at the two ends of every beam (result of :func:`section_forces`).

    **Fields:**
    - ``local`` ``(n_beams, 2, 6)``: ``(N, V2, V3, T, M2, M3)`` at end A (index 0, the beam's first node) and end B
      (index 1), in the element's axes: axial force (positive in tension), shear forces along ``e2``, ``e3``,
      torque and bending moments about ``e2``, ``e3`` (N, N m). The usual sign convention: the force and moment that
      the part of the beam beyond the section (towards B) exerts on the part before it; at end A that is minus
      what node A exerts on the element, at end B what node B exerts.
    - ``axes`` ``(n_beams, 3, 3)``: the element axes, columns ``e1`` (along the chord, A to B), ``e2``, ``e3``, in
      world axes: the floating frame (co-rotational kinematics) or the rest frame (linear kinematics).

    The forces are those of the element's stiffness alone: a beam's share of distributed loads (its consistent
    weight) is not added, so along a beam the forces are constant and the moments vary linearly between the ends.
    """

    local: Float[Array, "beams 2 6"]
    axes: Float[Array, "beams 3 3"]

    def world(self) -> Float[Array, "beams 2 6"]:
        """The same forces and moments in world axes, ``(n_beams, 2, 6)``."""
        forces = jnp.einsum("eij,esj->esi", self.axes, self.local[..., :3])
        moments = jnp.einsum("eij,esj->esi", self.axes, self.local[..., 3:])
        return jnp.concatenate([forces, moments], axis=-1)


def section_forces(model: Model, x: Float[Array, "nodes 3"], q: Float[Array, "nodes 4"]) -> SectionForces:
    """Section forces ``(N, V2, V3, T, M2, M3)`` at both ends of every beam of the state ``x``, ``q``, in the element
    axes (:class:`SectionForces`; the co-rotational end forces ``P^T H^T K_local d`` of the white paper's eq. 7, or
    the linear element's ``K_local T0 delta`` under ``kinematics="linear"``).

    ``ValueError`` when the model has no beams or the state's shapes do not match it.
    """
    _check_state("section_forces", model, x, q)
    if model.beams is None:
        raise ValueError("section_forces: this model has no beams")
    xe, qe = assembly._beam_state(model, x, q)
    ref, sec = model.beams.reference, model.beams.section
    if model.kinematics == "linear":
        p, axes = jax.vmap(beam_element.linear_end_forces)(xe, qe, *assembly.beam_rest(model), ref, sec)
    else:
        p, axes = jax.vmap(beam_element.end_forces)(xe, qe, ref, sec)
    return SectionForces(local=jnp.stack([-p[:, :6], p[:, 6:]], axis=1), axes=axes)
