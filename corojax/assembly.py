"""Assembly: element functions lifted over each group with ``vmap`` and scattered into global arrays.

The state is ``x`` (n_nodes, 3) world positions and ``q`` (n_nodes, 4) node quaternions. The residual and the
tangent live on the free dofs (supports are eliminated); the tangent is returned as the value array of the
sparsity pattern fixed at build time (``model.dofs.pattern()``).

Residual: ``r = f_int(x, q) - lam * f_ext(q)`` where ``f_ext`` holds the dead world forces and the dead world
moments expressed in the current node frames, ``R_i^T m_i``. Its tangent includes the load stiffness of those
moments, ``d(-lam R_i^T m_i)/d(dphi_i) = -lam skew(R_i^T m_i)``.

Solid groups (:class:`~corojax.model.SolidGroup`, one per element type) act on point nodes only: their forces
and tangents fill the translational dofs; the rest positions are ``model.x0[nodes]``.

``model.kinematics`` (static) picks the element kernels: ``"corotational"`` the CR ones, ``"linear"`` the linear
(non-corotated) ones of :func:`corojax.elements.beam.linear_internal_force` and
:meth:`~corojax.elements.solid.AbstractSolid.linear_internal_force`, and the tangent strategies'
``linear_beam_force_and_tangent`` / ``linear_solid``. Only the chosen kernels are traced. The ``*_one`` functions
below are that choice for one element, for the integrators' own element loops.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import rotations as rot
from .elements import beam as beam_element
from .elements import tie as tie_element
from .model import Model
from .tangents import AbstractTangent

__all__ = [
    "beam_rest",
    "beam_force_one",
    "beam_energy_one",
    "beam_damping_one",
    "solid_force_one",
    "solid_energy_one",
    "solid_damping_one",
    "beam_forces",
    "solid_forces",
    "tie_forces",
    "tie_energy",
    "internal_force",
    "external_force",
    "load_direction",
    "start_state",
    "node_mass",
    "weight",
    "solid_weight",
    "residual",
    "tangent_values",
    "residual_and_tangent",
    "beam_block_values",
    "apply_increment",
    "expand_free",
]

Positions = Float[Array, "nodes 3"]
Quaternions = Float[Array, "nodes 4"]


def _beam_state(model: Model, x: Positions, q: Quaternions):
    conn = model.beams.nodes.array
    return x[conn], q[conn]


def _linear(model: Model) -> bool:
    return model.kinematics == "linear"


def beam_rest(model: Model) -> tuple[Float[Array, "e 2 3"], Float[Array, "e 2 4"]]:
    """Rest positions and rest quaternions of every beam's two nodes, ``((e, 2, 3), (e, 2, 4))`` (what the linear
    kernels need besides the state; unused, and dropped by XLA, with co-rotational kinematics)."""
    conn = model.beams.nodes.array
    return model.x0[conn], model.q0[conn]


def beam_force_one(model: Model, x, q, rest, ref, section) -> Float[Array, "12"]:
    """Internal force (12,) of ONE beam with the model's kinematics: ``x`` (2, 3), ``q`` (2, 4), ``rest`` one row of
    :func:`beam_rest`, ``ref`` and ``section`` that element's."""
    if _linear(model):
        return beam_element.linear_internal_force(x, q, *rest, ref, section)
    return beam_element.internal_force(x, q, ref, section)


def beam_energy_one(model: Model, x, q, rest, ref, section) -> Float[Array, ""]:
    """Strain energy of ONE beam with the model's kinematics (arguments of :func:`beam_force_one`)."""
    if _linear(model):
        return beam_element.linear_strain_energy(x, q, *rest, ref, section)
    return beam_element.strain_energy(x, q, ref, section)


def beam_damping_one(model: Model, x, q, v, w, rest, ref, section, c_K) -> Float[Array, "12"]:
    """Stiffness-proportional damping force (12,) of ONE beam with the model's kinematics, ``v``, ``w`` (2, 3)
    world velocities and node-axis angular velocities."""
    if _linear(model):
        return beam_element.linear_stiffness_damping_force(v, w, rest[1], ref, section, c_K)
    return beam_element.stiffness_damping_force(x, q, v, w, ref, section, c_K)


def solid_force_one(model: Model, element, x, X0, material) -> Float[Array, " m"]:
    """Internal force (3n,) of ONE solid element with the model's kinematics."""
    if _linear(model):
        return element.linear_internal_force(x, X0, material)
    return element.internal_force(x, X0, material)


def solid_energy_one(model: Model, element, x, X0, material) -> Float[Array, ""]:
    """Strain energy of ONE solid element with the model's kinematics."""
    if _linear(model):
        return element.linear_strain_energy(x, X0, material)
    return element.strain_energy(x, X0, material)


def solid_damping_one(model: Model, element, x, v, X0, material) -> Float[Array, " m"]:
    """Stiffness-proportional damping per unit coefficient (3n,) of ONE solid element with the model's
    kinematics: ``K0 v`` (linear) or the co-rotated :meth:`~corojax.elements.solid.AbstractSolid.stiffness_damping_force`."""
    if _linear(model):
        return element.stiffness(X0, material) @ v.reshape(-1)
    return element.stiffness_damping_force(x, v, X0, material)


def beam_forces(model: Model, x: Positions, q: Quaternions) -> Float[Array, "e 12"]:
    """Element internal forces of every beam (eq. 7, or the linear force), ``(e, 12)``."""
    xe, qe = _beam_state(model, x, q)
    return jax.vmap(lambda *a: beam_force_one(model, *a))(
        xe, qe, beam_rest(model), model.beams.reference, model.beams.section
    )


def _solid_state(model: Model, group, x: Positions):
    conn = group.nodes.array
    return x[conn], model.x0[conn]


def solid_forces(model: Model, x: Positions) -> tuple[Array, ...]:
    """Internal forces of every solid group (co-rotated, or ``K0 (x - X0)`` with linear kinematics), one
    ``(e, 3n)`` array per group (world axes)."""
    return tuple(
        jax.vmap(lambda *a, el=g.element: solid_force_one(model, el, *a))(*_solid_state(model, g, x), g.material)
        for g in model.solids
    )


def _tie_state(model: Model, x: Positions, q: Quaternions):
    t = model.ties
    b, s = t.nodes.array[:, 0], t.nodes.array[:, 1]
    return x[b], q[b], x[s], t.offset, t.stiffness


def tie_forces(model: Model, x: Positions, q: Quaternions) -> Float[Array, "k 9"] | None:
    """Forces of the tie links ``(k, 9)`` on ``(dx_b, dphi_b, dx_s)`` (:mod:`corojax.elements.tie`), or None."""
    if model.ties is None:
        return None
    return jax.vmap(tie_element.internal_force)(*_tie_state(model, x, q))


def tie_energy(model: Model, x: Positions, q: Quaternions) -> Float[Array, ""]:
    """Penalty energy stored in the tie links (zero without ties)."""
    if model.ties is None:
        return jnp.zeros((), x.dtype)
    return jnp.sum(jax.vmap(tie_element.energy)(*_tie_state(model, x, q)))


def internal_force(model: Model, x: Positions, q: Quaternions) -> Float[Array, " dofs"]:
    """Assembled internal force on all ``6 n_nodes`` dofs (world forces, node-frame moments)."""
    fe = beam_forces(model, x, q) if model.beams is not None else None
    return _assemble_forces(model, fe, solid_forces(model, x), tie_forces(model, x, q))


def _assemble_forces(model: Model, fe, fs: tuple, ft=None) -> Float[Array, " dofs"]:
    """Beam forces ``fe`` ``(e, 12)`` (or None), solid group forces ``fs`` and tie forces ``ft`` ``(k, 9)`` (or
    None) summed onto all dofs (:func:`slot_sum`)."""
    n = model.dofs.n_dofs
    f = None
    if fe is not None:
        f = slot_sum(fe.reshape(-1), model.dofs.beam_dofs.array.reshape(-1), n)
    for dofs, fg in zip(model.dofs.solid_dofs, fs):
        fg = slot_sum(fg.reshape(-1), dofs.array.reshape(-1), n)
        f = fg if f is None else f + fg
    if ft is not None:
        ft = slot_sum(ft.reshape(-1), model.dofs.tie_dofs.array.reshape(-1), n)
        f = ft if f is None else f + ft
    return jnp.zeros(n, model.x0.dtype) if f is None else f


def slot_sum(entries: Float[Array, " m"], slots: np.ndarray, n_slots: int) -> Float[Array, " n_slots"]:
    """``zeros(n_slots).at[slots].add(entries)`` for a static (NumPy) index array ``slots`` ``(m,)``, written as
    gathers: slot ``s`` gets ``e_1 + e_2 + ...``, its entries in increasing order (the sequence a scatter-add
    performs, so the result is the same to the bit). Entries whose slot is ``>= n_slots`` are dropped.

    Why not the scatter: under ``vmap`` (a batch of models) XLA:CPU makes the batch the minor axis of the
    scatter's updates, so every element matrix is first written out transposed, with strided reads (``jax.profiler``
    trace of a batch of 1000 ``bend_45`` models, 8 elements, CRF tangent, 36 Newton passes: that copy took 3.2 s of
    the program's 9.1 s); the gathers read each item's entries in place. Unbatched it is faster too (one model, CPU
    time, 2 cores shared): 1e5 beam elements, tangent values 120 -> 60 ms, forces 4.3 -> 2.3 ms. Slots are grouped
    by their number of entries ``c``: one ``(slots_c, c)`` table of gathers each, then one gather puts the groups
    in slot order: ``m + n_slots`` gathers in all.
    """
    slots = np.asarray(slots).reshape(-1)
    keep = np.flatnonzero(slots < n_slots)
    s = slots[keep]
    order = np.argsort(s, kind="stable")
    idx, s = keep[order], s[order]  # entry ids sorted by slot, in increasing entry order within each slot
    counts = np.bincount(s, minlength=n_slots)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    parts, where = [], np.empty(n_slots, np.int64)
    offset = 0
    for c in np.unique(counts):
        members = np.flatnonzero(counts == c)
        where[members] = offset + np.arange(members.size)
        offset += members.size
        if c == 0:
            parts.append(jnp.zeros((members.size,), entries.dtype))
            continue
        table = idx[start[members][:, None] + np.arange(c)[None, :]]  # (members, c)
        part = entries[table[:, 0]]
        for j in range(1, int(c)):
            part = part + entries[table[:, j]]
        parts.append(part)
    if len(parts) == 1:
        out = parts[0]
        return out if np.array_equal(where, np.arange(n_slots)) else out[where]
    return jnp.concatenate(parts)[where]


def node_mass(model: Model) -> Float[Array, " nodes"]:
    """Translational mass at each node: half of every attached beam (``rho A L0 / 2``) plus point masses."""
    m = model.point_mass
    if model.beams is not None:
        sec = model.beams.section
        half = 0.5 * sec.mass_per_length * model.beams.reference.length
        conn = model.beams.nodes.array
        m = m.at[conn[:, 0]].add(half).at[conn[:, 1]].add(half)
    return m


def weight(model: Model) -> Float[Array, "nodes 3"]:
    """Nodal weights in world axes (zero without gravity), ``(n_nodes, 3)``: ``node_mass * gravity`` plus the
    consistent body-force loads ``int rho N_a g dV`` of the solids."""
    return node_mass(model)[:, None] * model.gravity[None, :] + solid_weight(model)


def solid_weight(model: Model) -> Float[Array, "nodes 3"]:
    """The solids' consistent body-force loads ``int rho N_a g dV`` in world axes, ``(n_nodes, 3)`` (zero
    elsewhere)."""
    w = jnp.zeros_like(model.x0)
    for g in model.solids:
        X0 = model.x0[g.nodes.array]
        load = jax.vmap(g.element.gravity_load, in_axes=(0, 0, None))(X0, g.material, model.gravity)
        w = w.at[g.nodes.array].add(load.reshape(g.count, -1, 3))
    return w


def external_force(model: Model, q: Quaternions, load_factor, gravity_factor=None) -> Float[Array, " dofs"]:
    """Applied loads on all dofs: dead world forces, dead world moments rotated into node frames and the follower
    loads (``model.followers``: ``R(q) f_n`` world forces, node-axis moments), scaled by ``load_factor``, plus the
    weight scaled by ``gravity_factor`` (default: the load factor, as in statics), plus the preload
    (``model.preload``, held constant: not scaled)."""
    gravity_factor = load_factor if gravity_factor is None else gravity_factor
    force = load_factor * model.force + gravity_factor * weight(model)
    loads = _nodal_loads(q, force, load_factor * model.moment, model.followers, load_factor)
    if model.preload is not None:
        pre = model.preload
        loads = loads + _nodal_loads(q, pre.force, pre.moment, pre.followers, 1.0)
    return loads.reshape(-1)


def start_state(model: Model) -> tuple[Positions, Quaternions]:
    """The state an analysis starts from: the preload's equilibrium for a preloaded model
    (:func:`corojax.with_preload`), else the reference state ``(x0, q0)``."""
    return (model.x0, model.q0) if model.preload is None else (model.preload.x, model.preload.q)


def load_direction(model: Model, q: Quaternions) -> Float[Array, " dofs"]:
    """``d f_ext / d lam`` on all dofs at the node frames ``q``: the loads that the load factor scales (the external
    force at load factor 1 without the preload, which is held constant)."""
    one = jnp.ones((), q.dtype)
    f = external_force(model, q, one)
    if model.preload is not None:
        f = f - external_force(model, q, jnp.zeros_like(one))
    return f


def _nodal_loads(q: Quaternions, force, moment, followers, follower_factor) -> Float[Array, "nodes 6"]:
    """``(n_nodes, 6)`` loads from world forces, world moments (rotated into node axes at ``q``) and follower loads
    scaled by ``follower_factor``."""
    m_node = jax.vmap(lambda qi, mi: rot.quat_rotate(rot.quat_conj(qi), mi))(q, moment)
    loads = jnp.concatenate([force, m_node], axis=1)
    if followers is not None:
        nodes = followers.nodes.array
        f_world = jax.vmap(rot.quat_rotate)(q[nodes], followers.force)
        loads = loads.at[nodes].add(follower_factor * jnp.concatenate([f_world, followers.moment], axis=1))
    return loads


def residual(model: Model, x: Positions, q: Quaternions, load_factor) -> Float[Array, " free"]:
    """Out-of-balance force on the free dofs, ``f_int - lam f_ext``."""
    r = internal_force(model, x, q) - external_force(model, q, load_factor)
    return r[model.dofs.free.array]


def tangent_values(
    model: Model, x: Positions, q: Quaternions, load_factor, tangent: AbstractTangent
) -> Float[Array, " nnz"]:
    """Values of the free-dof tangent ``d r / d(dx, dphi)`` on ``model.dofs.pattern()``."""
    Ke = None
    if model.beams is not None:
        xe, qe = _beam_state(model, x, q)
        if _linear(model):
            Ke = jax.vmap(tangent.linear_beam_force_and_tangent)(
                xe, qe, *beam_rest(model), model.beams.reference, model.beams.section
            )[1]
        else:
            Ke = jax.vmap(tangent.beam)(xe, qe, model.beams.reference, model.beams.section)
    return _tangent_values(model, x, q, load_factor, Ke, tangent)


def residual_and_tangent(
    model: Model, x: Positions, q: Quaternions, load_factor, tangent: AbstractTangent
) -> tuple[Float[Array, " free"], Float[Array, " nnz"]]:
    """:func:`residual` and :func:`tangent_values` from one pass of the beam kernels
    (``tangent.beam_force_and_tangent``): one copy of them in a compiled Newton loop."""
    fe = Ke = None
    if model.beams is not None:
        xe, qe = _beam_state(model, x, q)
        if _linear(model):
            fe, Ke = jax.vmap(tangent.linear_beam_force_and_tangent)(
                xe, qe, *beam_rest(model), model.beams.reference, model.beams.section
            )
        else:
            fe, Ke = jax.vmap(tangent.beam_force_and_tangent)(xe, qe, model.beams.reference, model.beams.section)
    r = _assemble_forces(model, fe, solid_forces(model, x), tie_forces(model, x, q)) - external_force(model, q, load_factor)
    return r[model.dofs.free.array], _tangent_values(model, x, q, load_factor, Ke, tangent)


def _tangent_values(model: Model, x, q, load_factor, Ke, tangent: AbstractTangent) -> Float[Array, " nnz"]:
    """Beam element matrices ``Ke`` ``(e, 12, 12)`` (or None), the solid groups' tangents and the load stiffness
    of the dead moments and the follower loads (the preload's included), on the free-dof pattern."""
    d = model.dofs
    nnz = d.pattern_rows.array.shape[0]
    values = beam_block_values(model, Ke) if Ke is not None else jnp.zeros((nnz,), x.dtype)
    for g, entries, slots in zip(model.solids, d.solid_entries, d.solid_slots):
        solid_tangent = tangent.linear_solid if _linear(model) else tangent.solid
        Ks = jax.vmap(lambda xe, X0e, mat: solid_tangent(g.element, xe, X0e, mat))(*_solid_state(model, g, x), g.material)
        values = values + slot_sum(Ks.reshape(-1), _slot_map(Ks.size, entries.array, slots.array, nnz), nnz)
    if model.ties is not None:  # the exact closed-form tangent whatever the strategy (a 9 x 9 per link)
        Kt = jax.vmap(tie_element.tangent)(*_tie_state(model, x, q))
        values = values + slot_sum(Kt.reshape(-1), _slot_map(Kt.size, d.tie_entries.array, d.tie_slots.array, nnz), nnz)
    values = values + _load_stiffness(model, q, load_factor * model.moment, model.followers, load_factor)
    if model.preload is not None:
        pre = model.preload
        values = values + _load_stiffness(model, q, pre.moment, pre.followers, 1.0)
    return values


def _load_stiffness(model: Model, q, moment, followers, follower_factor) -> Float[Array, " nnz"]:
    """Load stiffness on the free-dof pattern: of the dead world moments ``moment`` ``(n_nodes, 3)`` and of the
    follower loads scaled by ``follower_factor``."""
    d = model.dofs
    nnz = d.pattern_rows.array.shape[0]
    m_node = jax.vmap(lambda qi, mi: rot.quat_rotate(rot.quat_conj(qi), mi))(q, moment)
    K_load = -jax.vmap(rot.skew)(m_node)  # (n_nodes, 3, 3)
    load_map = _slot_map(K_load.size, d.node_rot_entries.array, d.node_rot_slots.array, nnz)
    values = slot_sum(K_load.reshape(-1), load_map, nnz)
    if followers is not None:
        # -d(lam R f_n)/d(dphi) = lam R [f_n]x (R exp(dphi) f_n = R f_n - R [f_n]x dphi): translational rows, rotational
        # columns of each loaded node; its follower moment is constant in node axes (no stiffness)
        R = jax.vmap(rot.quat_to_matrix)(q[followers.nodes.array])
        K_follow = follower_factor * jnp.einsum("kij,kjl->kil", R, jax.vmap(rot.skew)(followers.force))  # (k, 3, 3)
        values = values + slot_sum(K_follow.reshape(-1), _follower_slot_map(d, followers.nodes.array, nnz), nnz)
    return values


def _follower_slot_map(dofs, nodes: np.ndarray, nnz: int) -> np.ndarray:
    """``(9 k,)`` slot of each entry ``(a, b)`` of the (translation a, rotation b) block of every follower-loaded node
    (row-major per node); ``nnz`` (dropped) where the row or the column is fixed. NumPy at trace time."""
    node_map = _slot_map(36 * dofs.n_nodes, dofs.node_entries.array, dofs.node_slots.array, nnz)  # (node, 6, 6) blocks
    want = 36 * np.asarray(nodes)[:, None, None] + 6 * np.arange(3)[None, :, None] + 3 + np.arange(3)[None, None, :]
    return node_map[want.reshape(-1)]


def _slot_map(size: int, entries: np.ndarray, slots: np.ndarray, nnz: int) -> np.ndarray:
    """``(size,)`` slot of each flat entry; ``nnz`` (dropped) for entries not listed in ``entries``."""
    slot_map = np.full(size, nnz, dtype=np.int64)
    slot_map[np.asarray(entries)] = np.asarray(slots)
    return slot_map


def _beam_slot_map(dofs) -> np.ndarray:
    """``(144 e,)`` slot in the sparsity pattern of every entry of every element matrix; ``nnz`` (out of range,
    dropped) where its row or column is fixed. NumPy at trace time (static topology)."""
    nnz = dofs.pattern_rows.array.shape[0]
    return _slot_map(dofs.beam_dofs.array.shape[0] * 144, dofs.beam_entries.array, dofs.beam_slots.array, nnz)


def beam_block_values(model: Model, Ke: Float[Array, "e 12 12"]) -> Float[Array, " nnz"]:
    """Element matrices ``(e, 12, 12)`` (element dofs) assembled on the free-dof pattern, ``(nnz,)``: the sum of
    all ``144 e`` entries per slot (:func:`slot_sum`), those on fixed dofs dropped."""
    nnz = model.dofs.pattern_rows.array.shape[0]
    return slot_sum(Ke.reshape(-1), _beam_slot_map(model.dofs), nnz)


def expand_free(model: Model, du_free: Float[Array, " free"]) -> Float[Array, "nodes 6"]:
    """Free-dof vector to per-node ``(dx, dphi)`` with zeros at fixed dofs, ``(n_nodes, 6)`` (a gather: no
    scatter under ``vmap``)."""
    g2f = np.asarray(model.dofs.global_to_free.array)
    padded = jnp.concatenate([du_free, jnp.zeros((1,), du_free.dtype)])
    du = padded[np.where(g2f >= 0, g2f, du_free.shape[0])]
    return du.reshape(model.n_nodes, 6)


def apply_increment(model: Model, x: Positions, q: Quaternions, du_free: Float[Array, " free"]):
    """State update ``x + dx``, ``q * exp(dphi)`` (dphi in node frames) from a free-dof increment."""
    du = expand_free(model, du_free)
    q_new = jax.vmap(lambda qi, phi: rot.quat_mul(qi, rot.quat_exp(phi)))(q, du[:, 3:])
    return x + du[:, :3], q_new


def support_state(model: Model, x: Positions, q: Quaternions, load_factor) -> tuple[Positions, Quaternions]:
    """``(x, q)`` with the prescribed support motion of ``model.supports`` put in at ``load_factor``: the fixed
    translation dofs of those nodes at ``x0 + lam displacement``, the turned nodes' frames at
    ``exp(lam rotation) q0`` (world axes); everything else unchanged. ``(x, q)`` as given when there is none. For a
    preloaded model the motion is measured from the preload's state (:func:`start_state`) instead of ``x0, q0``
    (where the preloading stage left the supports)."""
    sm = model.supports
    if sm is None:
        return x, q
    x_ref, q_ref = start_state(model)
    nodes = sm.nodes.array
    fixed = model.dofs.eliminated[nodes, :3]
    lam = jnp.asarray(load_factor, x.dtype)
    x = x.at[nodes].set(jnp.where(fixed, x_ref[nodes] + lam * sm.displacement, x[nodes]))
    turned = np.flatnonzero(sm.turned.array)
    if turned.size:
        q_turned = jax.vmap(lambda r, q0: rot.quat_mul(rot.quat_exp(lam * r), q0))(
            sm.rotation[turned], q_ref[nodes[turned]]
        )
        q = q.at[nodes[turned]].set(q_turned)
    return x, q
