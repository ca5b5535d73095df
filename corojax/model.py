"""The frozen Model: a pytree of arrays built by :meth:`corojax.Scene.build`.

Float data (reference geometry, section constants, loads) are array leaves, so ``jax.grad``/``vmap`` with respect
to them just works. Topology (connectivity, dof maps, sparsity pattern) is static: plain NumPy held in
:class:`StaticArray`, hashed by content, so two models of the same topology share one compiled program.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .elements.beam import BeamReference
from .elements.solid import AbstractSolid
from .linalg import SparsityPattern
from .sections import BeamSection, Material

__all__ = [
    "StaticArray", "BeamGroup", "SolidGroup", "TieGroup", "FollowerLoads", "SupportMotion", "DofMap", "Model",
    "DOF_NAMES", "KINEMATICS",
]

DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")
KINEMATICS = ("corotational", "linear")  # Scene.build(kinematics=...)


class StaticArray:
    """A read-only NumPy array usable as a static (hashable) pytree field; equality by content."""

    __slots__ = ("array", "_hash")

    def __init__(self, array):
        a = np.array(array)
        a.setflags(write=False)
        self.array = a
        self._hash = hash((a.shape, a.dtype.str, a.tobytes()))

    def __hash__(self):
        return self._hash

    def __eq__(self, other):
        return (
            isinstance(other, StaticArray)
            and self._hash == other._hash
            and self.array.shape == other.array.shape
            and bool(np.array_equal(self.array, other.array))
        )

    def __repr__(self):
        return f"StaticArray(shape={self.array.shape}, dtype={self.array.dtype})"


class BeamGroup(eqx.Module):
    """All CR beam elements of a model.

    **Fields:**
    - ``nodes``: static ``(e, 2)`` node ids of each element.
    - ``reference``: :class:`~corojax.elements.beam.BeamReference` with leaves of leading size ``e``.
    - ``section``: :class:`~corojax.BeamSection` with one value per element (arrays of shape ``(e,)``).
    """

    nodes: StaticArray = eqx.field(static=True)
    reference: BeamReference
    section: BeamSection

    @property
    def count(self) -> int:
        return self.nodes.array.shape[0]


class SolidGroup(eqx.Module):
    """All co-rotated solid elements of one type (e.g. every Tetra10 of a model).

    **Fields:**
    - ``element``: the element type, e.g. :class:`~corojax.elements.tetra.Tetra10` ``()`` (a Module without fields).
    - ``nodes``: static ``(e, n)`` point-node ids of each element, in the element's (VTK) node order.
    - ``material``: :class:`~corojax.Material` with one value per element (arrays of shape ``(e,)``).

    Rest positions are ``model.x0[nodes]``, so gradients with respect to the coordinates flow through ``x0``.
    """

    element: AbstractSolid
    nodes: StaticArray = eqx.field(static=True)
    material: Material

    @property
    def count(self) -> int:
        return self.nodes.array.shape[0]

    @property
    def name(self) -> str:
        return type(self.element).__name__


class TieGroup(eqx.Module):
    """Rigid ties of point nodes to rotational nodes (``Scene.tie``): penalty links of
    :mod:`corojax.elements.tie`, one per tied point.

    **Fields:**
    - ``nodes``: static ``(k, 2)`` node ids ``(rotational node, point node)`` of each link.
    - ``offset``: ``(k, 3)`` reference offset of the point in the rotational node's axes [length].
    - ``stiffness``: ``(k,)`` penalty stiffness of each link [force / length].
    """

    nodes: StaticArray = eqx.field(static=True)
    offset: Float[Array, "k 3"]
    stiffness: Float[Array, " k"]

    @property
    def count(self) -> int:
        return self.nodes.array.shape[0]


class FollowerLoads(eqx.Module):
    """Follower nodal loads (``Scene.add_follower_load``): forces and moments that turn with their nodes.

    **Fields:**
    - ``nodes``: static ``(k,)`` ids of the loaded (rotational) nodes, each once.
    - ``force``: ``(k, 3)`` force in node axes at load factor 1; in world axes ``R(q) force`` at a state ``q``.
    - ``moment``: ``(k, 3)`` moment in node axes at load factor 1 (constant there).
    """

    nodes: StaticArray = eqx.field(static=True)
    force: Float[Array, "k 3"]
    moment: Float[Array, "k 3"]


class SupportMotion(eqx.Module):
    """Prescribed motion of supported dofs in statics (``Scene.fix(node, dofs, displacement=..., rotation=...)``),
    scaled by the load factor ``lam`` like the loads: at ``lam`` the fixed translation dofs of node ``nodes[i]`` sit
    at ``x0 + lam displacement[i]`` and, where ``turned[i]`` (all three rotation dofs fixed), its frame is
    ``exp(lam rotation[i]) q0`` (a rotation about world axes; :func:`corojax.assembly.support_state`).

    **Fields:**
    - ``nodes``: static ``(k,)`` ids of the nodes with a prescribed motion, each once, increasing.
    - ``displacement``: ``(k, 3)`` displacement in world axes at load factor 1 [length]; its components along free
      dofs are not used (``Scene.build`` refuses nonzero ones).
    - ``rotation``: ``(k, 3)`` rotation vector in world axes at load factor 1 [rad] (zero rows where not ``turned``).
    - ``turned``: static ``(k,)`` bool, the nodes whose rotation is prescribed.
    """

    nodes: StaticArray = eqx.field(static=True)
    displacement: Float[Array, "k 3"]
    rotation: Float[Array, "k 3"]
    turned: StaticArray = eqx.field(static=True)


class Preload(eqx.Module):
    """Loads held constant and the equilibrium state they are in (:func:`corojax.with_preload`: a staged analysis,
    e.g. the dead load first and a live load or a support settlement on top). :func:`corojax.solve_static` of a
    preloaded model solves ``f_int = f_pre + lam f_ext``, ``lam`` from 0 to 1, starting from ``(x, q)``, and its
    reactions and residuals count the preload; ``arc_length``, ``linear_buckling``, ``modes`` and ``simulate``
    start from ``(x, q)`` too (:func:`corojax.assembly.start_state`).

    **Fields:**
    - ``force``: ``(n_nodes, 3)`` dead forces in world axes, the weight of the preloading stage included [force].
    - ``moment``: ``(n_nodes, 3)`` dead moments in world axes (node axes at a state ``q``: ``R(q)^T moment``).
    - ``followers``: :class:`FollowerLoads` or ``None``: follower loads at their full preload value.
    - ``x``: ``(n_nodes, 3)``, ``q``: ``(n_nodes, 4)``: the preloading stage's equilibrium. For ``solve_static`` and
      ``arc_length`` Newton's starting point, and the place the supports start from (derivatives pass through its
      supported dofs only); ``linear_buckling``, ``modes`` and ``simulate`` linearize about it or start from it, and
      their derivatives pass through it.
    """

    force: Float[Array, "nodes 3"]
    moment: Float[Array, "nodes 3"]
    followers: FollowerLoads | None
    x: Float[Array, "nodes 3"]
    q: Float[Array, "nodes 4"]


class DofMap(eqx.Module):
    """Static numbering of the degrees of freedom.

    Node ``i`` owns global dofs ``6 i .. 6 i + 5`` ordered ``(x, y, z, rx, ry, rz)``: translations in world axes,
    rotation increments in the node frame. ``free`` lists the global dofs that are not fixed, in increasing
    order; the linear systems are assembled on free dofs only (fixed dofs are eliminated).

    A point node (``Scene.add_point``, solids) has 3 dofs: its three rotation slots exist in the global numbering
    (so every per-node array keeps the shape ``(n_nodes, 6)``) but are always eliminated, never free; its
    quaternion stays the identity. ``point`` flags those nodes.
    """

    n_nodes: int = eqx.field(static=True)
    free: StaticArray = eqx.field(static=True)  # (n_free,) global dof ids
    global_to_free: StaticArray = eqx.field(static=True)  # (6 n_nodes,) free index or -1
    beam_dofs: StaticArray = eqx.field(static=True)  # (e, 12) global dofs of each beam
    beam_entries: StaticArray = eqx.field(static=True)  # flat ids (e*144 + a*12 + b) of free-free entries
    beam_slots: StaticArray = eqx.field(static=True)  # their slot in the sparse pattern
    node_rot_entries: StaticArray = eqx.field(static=True)  # flat ids (node*9 + a*3 + b) of free rot-rot entries
    node_rot_slots: StaticArray = eqx.field(static=True)
    node_entries: StaticArray = eqx.field(static=True)  # flat ids (node*36 + a*6 + b) of free-free node-block entries
    node_slots: StaticArray = eqx.field(static=True)
    pattern_rows: StaticArray = eqx.field(static=True)  # (nnz,) unique COO pattern on free dofs
    pattern_cols: StaticArray = eqx.field(static=True)
    point: StaticArray | None = eqx.field(static=True, default=None)  # (n_nodes,) bool: point node (3 dofs)
    solid_dofs: tuple[StaticArray, ...] = eqx.field(static=True, default=())  # per solid group: (e, 3n) global dofs
    solid_entries: tuple[StaticArray, ...] = eqx.field(static=True, default=())  # flat ids of free-free entries
    solid_slots: tuple[StaticArray, ...] = eqx.field(static=True, default=())  # their slots in the pattern
    tie_dofs: StaticArray | None = eqx.field(static=True, default=None)  # (k, 9) global dofs of each tie link
    tie_entries: StaticArray | None = eqx.field(static=True, default=None)  # flat ids (k*81 + a*9 + b), free-free
    tie_slots: StaticArray | None = eqx.field(static=True, default=None)  # their slots in the pattern

    def pattern(self) -> SparsityPattern:
        """The sparsity pattern of the free-dof tangent (index arrays as JAX arrays, concrete even under ``jit``:
        a solver's ``init`` then does its symbolic work at trace time, not on every call)."""
        with jax.ensure_compile_time_eval():
            return SparsityPattern(
                rows=jnp.asarray(self.pattern_rows.array), cols=jnp.asarray(self.pattern_cols.array), n=self.n_free
            )

    @property
    def n_dofs(self) -> int:
        return 6 * self.n_nodes

    @property
    def eliminated(self) -> np.ndarray:
        """``(n_nodes, 6)`` bool, NumPy: the eliminated dof slots (fixed dofs, and the rotation slots of point
        nodes)."""
        return np.asarray(self.global_to_free.array).reshape(self.n_nodes, 6) < 0

    @property
    def n_free(self) -> int:
        return int(self.free.array.shape[0])


class Model(eqx.Module):
    """A frozen scene: reference state, element groups, supports and reference loads.

    **Fields:**
    - ``x0``: ``(n_nodes, 3)`` reference positions (world).
    - ``q0``: ``(n_nodes, 4)`` reference node quaternions (node frame to world, scalar first).
    - ``beams``: :class:`BeamGroup` or ``None`` when the scene has no beams.
    - ``solids``: one :class:`SolidGroup` per solid element type the scene uses (empty tuple without solids), in
      the order Tetra4, Tetra10, Hexa8, Hexa20.
    - ``force``: ``(n_nodes, 3)`` dead nodal forces in world axes at load factor 1 (gravity not included).
    - ``moment``: ``(n_nodes, 3)`` dead nodal moments in world axes at load factor 1.
    - ``gravity``: ``(3,)`` gravity acceleration in world axes (zero without ``add_gravity``); the weight of the
      beams (half of each element to each end node), of the point masses and the consistent body-force load of
      the solids, :func:`corojax.assembly.weight`.
    - ``point_mass``: ``(n_nodes,)`` point masses added by ``Scene.add_mass``.
    - ``point_inertia``: ``(n_nodes, 3, 3)`` their rotary inertia tensors in node axes.
    - ``v0``: ``(n_nodes, 3)`` initial velocities (world axes), ``w0``: ``(n_nodes, 3)`` initial angular
      velocities (node axes), from ``Scene.set_velocity`` (zero by default).
    - ``ties``: :class:`TieGroup` or ``None`` (``Scene.tie``: point nodes tied rigidly to rotational nodes).
    - ``followers``: :class:`FollowerLoads` or ``None`` (``Scene.add_follower_load``: loads that turn with their
      nodes, scaled by the load factor like ``force`` and ``moment``; ``None``: nothing of them is compiled).
    - ``dofs``: :class:`DofMap` (static numbering, eliminated supports, sparsity pattern).
    - ``supports``: :class:`SupportMotion` or ``None``: prescribed displacements and rotations of supported dofs,
      applied by :func:`corojax.solve_static` (``None``: supports stay at rest and nothing of them is compiled).
    - ``preload``: :class:`Preload` or ``None``: loads held constant and the state a static solve starts from
      (:func:`corojax.with_preload`; ``None``: loads start from zero at the reference state, nothing of it is
      compiled).
    - ``length_scale``: characteristic length (diagonal of the bounding box), used by tolerances.
    - ``kinematics``: static, ``"corotational"`` (default) or ``"linear"`` (``Scene.build(kinematics=...)``): the
      internal forces, their tangents, the stiffness damping and the strain energy of the beams and solids. Linear:
      ``K_global delta`` of :func:`corojax.elements.beam.linear_internal_force` and ``K0 (x - X0)``, exact for
      small rotations; the mass models and the weight are the same for both.
    """

    x0: Float[Array, "nodes 3"]
    q0: Float[Array, "nodes 4"]
    beams: BeamGroup | None
    force: Float[Array, "nodes 3"]
    moment: Float[Array, "nodes 3"]
    gravity: Float[Array, "3"]
    point_mass: Float[Array, " nodes"]
    point_inertia: Float[Array, "nodes 3 3"]
    v0: Float[Array, "nodes 3"]
    w0: Float[Array, "nodes 3"]
    dofs: DofMap
    length_scale: Float[Array, ""]
    solids: tuple[SolidGroup, ...] = ()
    ties: TieGroup | None = None
    kinematics: str = eqx.field(static=True, default="corotational")
    followers: FollowerLoads | None = None
    supports: SupportMotion | None = None
    preload: Preload | None = None

    @property
    def n_nodes(self) -> int:
        return self.dofs.n_nodes

    @property
    def dtype(self):
        return self.x0.dtype
