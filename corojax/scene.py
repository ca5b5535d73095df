"""The mutable scene builder a user calls; :meth:`Scene.build` freezes it into a :class:`~corojax.model.Model`.

Scenes are differentiable programs: every float a method takes (coordinates, section constants, loads) may be a
JAX array, including a traced value, so a function that builds a scene and solves it can be ``jax.grad``-ed,
``vmap``-ped and ``jit``-ted. Topology (node ids, connectivity, dof names) is plain Python and static. Values are
validated when they are concrete; traced values are checked inside compiled code (result status).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from . import rotations as rot
from . import validation
from .elements import beam as beam_element
from .elements.hexa import Hexa8, Hexa20
from .elements.solid import AbstractSolid
from .elements.tetra import Tetra4, Tetra10
from .model import (
    DOF_NAMES, KINEMATICS, BeamGroup, DofMap, FollowerLoads, Model, SolidGroup, StaticArray, SupportMotion, TieGroup,
)
from .sections import INERTIA_FIELDS, BeamSection, Material

__all__ = ["Scene"]

_SECTION_FIELDS = ("E", "G", "A", "Iy", "Iz", "J", "density", *INERTIA_FIELDS)
_MATERIAL_FIELDS = ("E", "nu", "density")
SOLID_TYPES: tuple[type[AbstractSolid], ...] = (Tetra4, Tetra10, Hexa8, Hexa20)
"""Solid element types, in the order of ``Model.solids``."""


def _concrete(value):
    """NumPy value of ``value``, or None when it is traced (checked later, inside compiled code)."""
    try:
        return np.asarray(value)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def _floats(value, shape: tuple, what: str):
    """``value`` as a float array of ``shape``: NumPy float64 when concrete (cheap to combine), else a JAX array."""
    c = _concrete(value)
    if c is not None:
        if not np.issubdtype(c.dtype, np.number) or np.iscomplexobj(c):
            raise ValueError(f"{what} must be real numbers, got {c!r}")
        v = c.astype(c.dtype if np.issubdtype(c.dtype, np.floating) else np.float64)
    else:
        v = jnp.asarray(value)
        if not jnp.issubdtype(v.dtype, jnp.floating):
            v = v.astype(jnp.result_type(float))
    if v.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {v.shape}")
    if c is not None and not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be finite, got {v}")
    return v


def _vector(value, size: int, what: str):
    return _floats(value, (size,), what)


def _stack_blocks(blocks: list, dtype) -> Array:
    """Concatenate row blocks (NumPy or JAX) into one JAX array of ``dtype`` with as few operations as possible."""
    if all(isinstance(b, np.ndarray) for b in blocks):
        return jnp.asarray(np.concatenate(blocks), dtype)
    parts, pending = [], []
    for b in blocks:
        if isinstance(b, np.ndarray):
            pending.append(b)
            continue
        if pending:
            parts.append(jnp.asarray(np.concatenate(pending), dtype))
            pending = []
        parts.append(jnp.asarray(b, dtype))
    if pending:
        parts.append(jnp.asarray(np.concatenate(pending), dtype))
    return jnp.concatenate(parts)


_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _sum_nodal_loads(loads, nodes: np.ndarray, dtype):
    """``(force, moment)``, each ``(len(nodes), 3)``: the ``(node, force, moment)`` entries of ``loads`` summed per
    row of ``nodes`` (every entry's node must be among them), in NumPy for concrete values and with one ``.at[].add``
    per traced entry."""
    row = np.full(int(nodes.max()) + 1, -1, dtype=np.int64)
    row[nodes] = np.arange(nodes.size)
    force_np = np.zeros((nodes.size, 3))
    moment_np = np.zeros((nodes.size, 3))
    traced = []
    for node, f, m in loads:
        if isinstance(f, np.ndarray) and isinstance(m, np.ndarray):
            force_np[row[node]] += f
            moment_np[row[node]] += m
        else:
            traced.append((row[node], f, m))
    force = jnp.asarray(force_np, dtype)
    moment = jnp.asarray(moment_np, dtype)
    for k, f, m in traced:
        force = force.at[k].add(jnp.asarray(f, dtype))
        moment = moment.at[k].add(jnp.asarray(m, dtype))
    return force, moment


class Scene:
    """Builder of a structure: nodes, beams, solids, supports and loads.

    Rotational nodes (``add_node``: position and orientation, 6 dofs) carry beams; point nodes (``add_point``:
    position only, 3 dofs ``x y z``) carry solids. ``res.x`` of a solve holds every node's position; ``res.q``
    is the identity quaternion for point nodes.

    ```python
    sc = cj.Scene()
    ids = sc.add_beam_line([0, 0, 0], [1, 0, 0], n=8, section=sec, up=(0, 0, 1))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0, 0, -1.0))
    model = sc.build()
    ```
    Nodes and beams are stored in blocks (one per call), so building large scenes costs a few array operations,
    not one per node.
    """

    def __init__(self):
        self._x_blocks: list = []  # (k, 3) blocks of node positions
        self._q_blocks: list = []  # (k, 4) blocks of node quaternions
        self._node_block: list[tuple[int, int]] = []  # node id -> (block, row)
        self._block_point: list[bool] = []  # per block: point nodes (3 dofs) or rotational nodes
        self._solid_blocks: dict[type, list[tuple[np.ndarray, Material]]] = {t: [] for t in SOLID_TYPES}
        self._beam_blocks: list[tuple[np.ndarray, BeamSection, object]] = []  # (conn (k, 2), section, up (3,))
        self._n_beams = 0
        self._fixed: dict[int, set[int]] = {}
        # node -> (displacement (3,) or None, rotation (3,) or None): Scene.fix(..., displacement=, rotation=)
        self._support_motion: dict[int, tuple[object, object]] = {}
        self._loads: list[tuple[int, object, object]] = []
        self._followers: list[tuple[int, object, object]] = []  # (node, force, moment): world axes at rest
        self._gravity: list = []
        self._masses: list[tuple[int, object, object]] = []  # (node, mass, inertia (3, 3) node axes)
        self._velocities: dict[int, tuple[object, object]] = {}  # node -> (v world, w node axes)
        self._ties: list[tuple[int, np.ndarray, object]] = []  # (rotational node, point nodes (k,), stiffness)
        self.analysis: dict | None = None  # the [analysis] table of a scene file (Scene.from_toml)

    # ------------------------------------------------------------------ nodes
    @property
    def n_nodes(self) -> int:
        return len(self._node_block)

    @property
    def n_beams(self) -> int:
        return self._n_beams

    def n_solids(self, element: type[AbstractSolid] | None = None) -> int:
        """Number of solid elements of type ``element`` (e.g. ``cj.elements.tetra.Tetra4``), or of all types."""
        types = SOLID_TYPES if element is None else (element,)
        return sum(c.shape[0] for t in types for c, _ in self._solid_blocks[t])

    def is_point(self, node: int) -> bool:
        """Whether ``node`` is a point node (3 dofs, from ``add_point``) rather than a rotational node."""
        node = self._node_id(node, "is_point")
        return self._block_point[self._node_block[node][0]]

    def _add_node_block(self, x, q=None, point: bool = False) -> list[int]:
        k = x.shape[0]
        first = self.n_nodes
        b = len(self._x_blocks)
        self._x_blocks.append(x)
        self._q_blocks.append(np.tile(_IDENTITY, (k, 1)) if q is None else q)
        self._block_point.append(point)
        self._node_block.extend((b, r) for r in range(k))
        return list(range(first, first + k))

    def _position(self, node: int):
        b, r = self._node_block[node]
        return self._x_blocks[b][r]

    def add_node(self, x, q=None) -> int:
        """Add a rotational node at ``x`` (3,) with orientation ``q`` (4, unit, node frame to world; default
        identity). Returns its id."""
        xv = _vector(x, 3, f"position of node {self.n_nodes}")
        qv = None
        if q is not None:
            qv = _vector(q, 4, f"quaternion of node {self.n_nodes}")
            c = _concrete(qv)
            if c is not None and abs(float(np.linalg.norm(c)) - 1.0) > 1e-8:
                raise ValueError(
                    f"quaternion of node {self.n_nodes} must be a unit quaternion (|q| = {np.linalg.norm(c):.6g});"
                    " normalise it"
                )
            qv = qv[None, :]
        return self._add_node_block(xv[None, :], qv)[0]

    def add_point(self, x) -> int:
        """Add a point node (3 translational dofs, for solids) at ``x`` (3,). Returns its id."""
        xv = _vector(x, 3, f"position of node {self.n_nodes}")
        return self._add_node_block(xv[None, :], point=True)[0]

    def add_points(self, points) -> list[int]:
        """Add point nodes at ``points`` (k, 3) in one block; returns their ``k`` consecutive ids."""
        c = _concrete(points)
        shape = np.shape(c) if c is not None else jnp.shape(points)
        if len(shape) != 2 or shape[1] != 3 or shape[0] < 1:
            raise ValueError(f"add_points: points must have shape (k >= 1, 3), got {shape}")
        return self._add_node_block(_floats(points, tuple(shape), "add_points points"), point=True)

    def _node_id(self, node, what: str) -> int:
        if isinstance(node, (bool, np.bool_)) or not isinstance(node, (int, np.integer)):
            raise ValueError(f"{what}: node ids are integers returned by add_node or add_point, got {node!r}")
        node = int(node)
        if not 0 <= node < self.n_nodes:
            raise ValueError(f"{what}: unknown node id {node} (the scene has {self.n_nodes} nodes)")
        return node

    @staticmethod
    def _is_id(p) -> bool:
        return isinstance(p, (int, np.integer)) and not isinstance(p, (bool, np.bool_))

    # ------------------------------------------------------------------ beams
    def _add_beam_block(self, conn: np.ndarray, section: BeamSection, up, what: str) -> None:
        if not isinstance(section, BeamSection):
            raise ValueError(f"{what}: section must be a corojax.BeamSection, got {type(section).__name__}")
        same = conn[:, 0] == conn[:, 1]
        if np.any(same):
            e = self._n_beams + int(np.argmax(same))
            raise ValueError(f"beam {e} connects node {conn[same][0, 0]} to itself")
        self._require_kind(conn, point=False, what=f"beam {self._n_beams}")
        self._beam_blocks.append((conn, section, _vector(up, 3, f"up vector of {what}")))
        self._n_beams += conn.shape[0]

    def add_beam(self, i: int, j: int, section: BeamSection, up=(0.0, 0.0, 1.0)) -> int:
        """Add a CR Euler-Bernoulli beam between nodes ``i`` and ``j``; local y points toward ``up`` (3,).

        Returns the element id."""
        e = self.n_beams
        i = self._node_id(i, f"beam {e}")
        j = self._node_id(j, f"beam {e}")
        self._add_beam_block(np.array([[i, j]]), section, up, f"beam {e}")
        return e

    def add_beam_line(self, p0, p1, n: int = 1, *, section: BeamSection, up=(0.0, 0.0, 1.0)) -> list[int]:
        """``n`` equal beams on the segment ``p0 -> p1``; ``p0``/``p1`` are coordinates or existing node ids.

        Returns the ``n + 1`` node ids along the line (numbered in order)."""
        if not isinstance(n, (int, np.integer)) or isinstance(n, (bool, np.bool_)) or n < 1:
            raise ValueError(f"add_beam_line: n must be a positive integer, got {n!r}")
        a = self._node_id(p0, "add_beam_line start") if self._is_id(p0) else self.add_node(p0)
        b = self._node_id(p1, "add_beam_line end") if self._is_id(p1) else None
        xa = self._position(a)
        xb = self._position(b) if b is not None else _vector(p1, 3, "add_beam_line end point")
        ids = [a]
        if n > 1:
            t = (np.arange(1, n) / n)[:, None]
            inner = xa[None, :] + t * (xb - xa)[None, :]
            ids += self._add_node_block(inner)
        ids.append(self.add_node(xb) if b is None else b)
        self._add_beam_block(np.stack([ids[:-1], ids[1:]], axis=1), section, up, "add_beam_line")
        return ids

    def add_beam_polyline(self, points, *, section: BeamSection, up=(0.0, 0.0, 1.0)) -> list[int]:
        """One beam per segment of the polyline ``points`` (k, 3); returns the ``k`` node ids (arcs etc.)."""
        c = _concrete(points)
        shape = np.shape(c) if c is not None else jnp.shape(points)
        if len(shape) != 2 or shape[1] != 3 or shape[0] < 2:
            raise ValueError(f"add_beam_polyline: points must have shape (k >= 2, 3), got {shape}")
        pts = _floats(points, tuple(shape), "add_beam_polyline points")
        ids = self._add_node_block(pts)
        self._add_beam_block(np.stack([ids[:-1], ids[1:]], axis=1), section, up, "add_beam_polyline")
        return ids

    def add_mesh(self, mesh, *, material: Material) -> np.ndarray:
        """Add the volume cells of a ``meshio.Mesh`` as solids: ``tetra`` (Tetra4), ``tetra10``, ``hexahedron``
        (Hexa8) and ``hexahedron20`` (Hexa20); meshio uses the VTK node orders. Vertex, line and surface cells (the
        boundary entities of a gmsh file) are skipped; other volume cells raise a ValueError.

        Only the points that volume cells use become point nodes. **Returns:** ``(len(mesh.points),)`` int array:
        the node id of each mesh point, ``-1`` for unused points."""
        volume = {"tetra": Tetra4, "tetra10": Tetra10, "hexahedron": Hexa8, "hexahedron20": Hexa20}
        skipped = {"vertex", "line", "line3", "triangle", "triangle6", "quad", "quad8", "quad9"}
        points = np.asarray(mesh.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] not in (2, 3):
            raise ValueError(f"add_mesh: mesh points must have shape (k, 3), got {points.shape}")
        if points.shape[1] == 2:
            raise ValueError("add_mesh: the mesh is two-dimensional (points (k, 2)); solids need 3-D points")
        blocks = []
        for block in mesh.cells:
            if block.type in volume:
                blocks.append((volume[block.type], np.asarray(block.data, dtype=np.int64)))
            elif block.type not in skipped:
                raise ValueError(f"add_mesh: unsupported cell type {block.type!r}; supported volume cells: {list(volume)}")
        if not blocks:
            raise ValueError("add_mesh: the mesh has no tetra, tetra10, hexahedron or hexahedron20 cells")
        used = np.zeros(len(points), dtype=bool)
        for _, data in blocks:
            used[data.ravel()] = True
        ids = -np.ones(len(points), dtype=np.int64)
        ids[used] = self.add_points(points[used])
        for element, data in blocks:
            self.add_solids(element, ids[data], material=material)
        return ids

    # ------------------------------------------------------------------ supports and loads
    def fix(self, node: int, dofs: str | Sequence[str] = "all", *, displacement=None, rotation=None) -> None:
        """Fix dofs of ``node``: ``"all"`` or names among ``x y z rx ry rz`` (a string or a list).

        Rotational dofs are increments in the node frame (= world axes at rest for default node frames).

        A support may also move, in statics (:func:`corojax.solve_static`), scaled by the load factor ``lam`` like
        the loads: ``displacement`` (3,) in world axes moves the node's fixed translation dofs to ``x0 + lam
        displacement`` (its components along dofs left free must be 0); ``rotation`` (3,), a rotation vector in
        world axes [rad], turns the node's frame to ``exp(lam rotation) q0`` and needs all of ``rx ry rz`` fixed.
        Both are given once per node (in one call; other calls may fix more dofs of it). The reactions
        (:func:`corojax.reactions`) are the forces that hold the support where it was put.
        """
        node = self._node_id(node, "fix")
        names = dofs.split() if isinstance(dofs, str) else list(dofs)
        point = self.is_point(node)
        if names == ["all"]:
            names = list(DOF_NAMES[:3] if point else DOF_NAMES)
        for name in names:
            if name not in DOF_NAMES:
                raise ValueError(f"fix(node {node}): unknown dof name {name!r}; use 'all' or any of {' '.join(DOF_NAMES)}")
            if point and name in DOF_NAMES[3:]:
                raise ValueError(f"fix(node {node}): {name!r} is a rotation, but node {node} is a point node (dofs x y z)")
        if displacement is not None or rotation is not None:
            if node in self._support_motion:
                raise ValueError(f"fix(node {node}): node {node} already has a prescribed displacement or rotation; "
                                 "give both in one call")
            if rotation is not None and point:
                raise ValueError(f"fix(node {node}): a rotation, but node {node} is a point node (dofs x y z)")
            d = None if displacement is None else _vector(displacement, 3, f"support displacement of node {node}")
            r = None if rotation is None else _vector(rotation, 3, f"support rotation of node {node}")
            self._support_motion[node] = (d, r)
        self._fixed.setdefault(node, set()).update(DOF_NAMES.index(n) for n in names)

    def add_load(self, node: int, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)) -> None:
        """Dead nodal force and moment (world axes), scaled by the load factor. Point nodes take forces only."""
        node = self._node_id(node, "add_load")
        if self.is_point(node):
            self._no_rotation(moment, node, "add_load: a moment")
        self._loads.append(
            (node, _vector(force, 3, f"force on node {node}"), _vector(moment, 3, f"moment on node {node}"))
        )

    def add_line_load(self, nodes: Sequence[int], force_per_length=(0.0, 0.0, 0.0)) -> None:
        """Dead uniform distributed force (3,) in N per metre of rest length, world axes, scaled by the load factor,
        on the beams joining consecutive nodes of ``nodes`` (e.g. the ids returned by ``add_beam_line`` or
        ``add_beam_polyline``).

        Lumped: each beam's resultant ``w L0`` goes half to each of its two nodes, as dead nodal forces (what a
        scene file then stores). Its resultant and its moment about any point are those of the uniform load, and so
        are the bending moments at the nodes of a statically determinate structure; the fixed-end moments
        ``w L0^2 / 12`` of a consistent load are left out, so within each beam the deflection is that of the nodal
        loads (refine the mesh where that matters)."""
        ids = [self._node_id(n, "add_line_load") for n in nodes]
        if len(ids) < 2:
            raise ValueError(f"add_line_load needs the ids of two or more nodes along beams, got {len(ids)}")
        joined = set()
        for conn, _, _ in self._beam_blocks:
            joined.update(map(tuple, conn.tolist()))
        w = _vector(force_per_length, 3, "add_line_load force_per_length")
        for a, b in zip(ids[:-1], ids[1:]):
            if (a, b) not in joined and (b, a) not in joined:
                raise ValueError(f"add_line_load: nodes {a} and {b} are not joined by a beam (give the nodes of a "
                                 "beam line in order)")
            xa, xb = self._position(a), self._position(b)
            if isinstance(xa, np.ndarray) and isinstance(xb, np.ndarray) and isinstance(w, np.ndarray):
                half = 0.5 * float(np.linalg.norm(xb - xa)) * w
            else:
                half = 0.5 * jnp.linalg.norm(jnp.asarray(xb) - jnp.asarray(xa)) * jnp.asarray(w)
            zero = np.zeros(3)
            self._loads.append((a, half, zero))
            self._loads.append((b, half, zero))

    def add_follower_load(self, node: int, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)) -> None:
        """Follower nodal force and moment, scaled by the load factor, that turn with the node (a pressure, a
        thrust, a torque motor): given in world axes at rest, they are carried by the node's rotation from rest, so
        at a state where the node has turned by ``R(q) R(q0)^T`` the world force is ``R(q) R(q0)^T force`` and the
        moment is constant in the node's axes. Rotational nodes only (a point node has no axes).

        Follower loads do no work along a potential: the tangent gains the non-symmetric load stiffness
        ``lam R(q) [f_n]x`` (translational rows, rotational columns of the node; ``f_n`` the force in node axes),
        so use a non-symmetric linear solver (the default ones are). Only scenes with follower loads compile them.
        """
        node = self._node_id(node, "add_follower_load")
        if self.is_point(node):
            raise ValueError(f"add_follower_load on node {node}, a point node (3 translational dofs): a follower load "
                             "turns with the node's axes; use a rotational node (or add_load for a dead force)")
        self._followers.append(
            (node, _vector(force, 3, f"follower force on node {node}"),
             _vector(moment, 3, f"follower moment on node {node}"))
        )

    def add_gravity(self, g=(0.0, 0.0, -9.81)) -> None:
        """Gravity acceleration (3,) in world axes, acting on the beams (half of each element's weight at each end
        node) and on the point masses. Statics scale the weight by the load factor; dynamics apply it in full at
        every time (it is not scaled by a time function)."""
        self._gravity.append(_vector(g, 3, "gravity"))

    def add_mass(self, node: int, mass, inertia=None) -> None:
        """Point mass (kg) at ``node`` with an optional rotary inertia in node axes: ``(3,)`` principal moments or a
        symmetric ``(3, 3)`` tensor (kg m^2). Adds to the beams' own mass in dynamics and to the weight."""
        node = self._node_id(node, "add_mass")
        if inertia is not None and self.is_point(node):
            self._no_rotation(inertia, node, "add_mass: a rotary inertia")
        m = _floats(mass, (), f"mass at node {node}")
        mc = _concrete(m)
        if mc is not None and mc < 0:
            raise ValueError(f"mass at node {node} must be >= 0, got {mc}")
        if inertia is None:
            J = np.zeros((3, 3))
        else:
            shape = np.shape(inertia) if _concrete(inertia) is not None else jnp.shape(inertia)
            if tuple(shape) == (3,):
                v = _vector(inertia, 3, f"inertia at node {node}")
                J = np.diag(v) if isinstance(v, np.ndarray) else jnp.diag(v)
            else:
                J = _floats(inertia, (3, 3), f"inertia at node {node}")
            Jc = _concrete(J)
            if Jc is not None:
                if not np.allclose(Jc, Jc.T, rtol=1e-12, atol=1e-300):
                    raise ValueError(f"inertia at node {node} must be symmetric, got {Jc}")
                if np.min(np.linalg.eigvalsh(0.5 * (Jc + Jc.T))) < -1e-12 * max(np.abs(Jc).max(), 1e-300):
                    raise ValueError(f"inertia at node {node} must be positive semi-definite, got {Jc}")
        self._masses.append((node, m, J))

    def set_velocity(self, node: int, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> None:
        """Initial velocity of ``node`` for dynamics: ``v`` (3,) in world axes, angular velocity ``w`` (3,) in the
        node's own axes (world axes for default node frames at rest). Replaces an earlier call for the node."""
        node = self._node_id(node, "set_velocity")
        if self.is_point(node):
            self._no_rotation(w, node, "set_velocity: an angular velocity")
        self._velocities[node] = (_vector(v, 3, f"velocity of node {node}"), _vector(w, 3, f"angular velocity of node {node}"))

    def set_rigid_velocity(self, velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0), center=(0.0, 0.0, 0.0)) -> None:
        """Initial velocity of a rigid motion for every node present now: ``v_i = velocity + omega x (x_i - center)``
        and ``w_i = R_i^T omega`` (``omega`` in world axes)."""
        vel = _vector(velocity, 3, "velocity")
        omega = _vector(angular_velocity, 3, "angular velocity")
        c = _vector(center, 3, "center")
        X = _stack_blocks(self._x_blocks, jnp.float64)
        Q = _stack_blocks(self._q_blocks, jnp.float64)
        from . import rotations as rot

        v_all = jnp.asarray(vel)[None, :] + jnp.cross(jnp.asarray(omega)[None, :], X - jnp.asarray(c)[None, :])
        w_all = jax.vmap(lambda q: rot.quat_rotate(rot.quat_conj(q), jnp.asarray(omega, Q.dtype)))(Q)
        concrete = all(_concrete(a) is not None for a in (vel, omega, c)) and _concrete(X) is not None
        for i in range(self.n_nodes):
            vi, wi = (np.asarray(v_all[i]), np.asarray(w_all[i])) if concrete else (v_all[i], w_all[i])
            if self._block_point[self._node_block[i][0]]:
                wi = np.zeros(3)  # point nodes have no rotation
            self._velocities[i] = (vi, wi)

    # ------------------------------------------------------------------ scene files
    @classmethod
    def from_toml(cls, path) -> Scene:
        """Read a scene file (format: :mod:`corojax.scene_file`); its ``[analysis]`` table is kept in
        ``scene.analysis`` (a dict; ``{"type": "static"}`` when the file has none)."""
        from . import scene_file  # noqa: PLC0415

        scene, analysis = scene_file.read(path)
        scene.analysis = analysis
        return scene

    def to_toml(self, path, analysis: dict | None = None) -> None:
        """Write the scene's exact state to a TOML scene file (atomically), with ``analysis`` (default: the table
        read by :meth:`from_toml`, if any); ``Scene.from_toml(path)`` builds the same Model."""
        from . import scene_file  # noqa: PLC0415

        scene_file.write(self, path, self.analysis if analysis is None else analysis)

    def _no_rotation(self, value, node: int, what: str) -> None:
        c = _concrete(value)
        if c is None or np.any(c != 0):
            raise ValueError(f"{what} on node {node}, a point node (3 translational dofs): use a rotational node")

    def _require_kind(self, conn: np.ndarray, point: bool, what: str) -> None:
        kinds = np.array(self._block_point)[np.array([self._node_block[i][0] for i in conn.ravel()], dtype=np.int64)]
        bad = kinds != point
        if np.any(bad):
            node = int(conn.ravel()[np.argmax(bad)])
            need, got = ("point", "rotational") if point else ("rotational", "point")
            raise ValueError(f"{what}: node {node} is a {got} node; {what.split()[0]} elements need {need} nodes"
                             f" (add_{'point' if point else 'node'})")

    # ------------------------------------------------------------------ solids
    def add_solids(self, element: type[AbstractSolid], nodes, *, material: Material) -> list[int]:
        """Add solid elements of type ``element`` (``Tetra4``, ``Tetra10``, ``Hexa8`` or ``Hexa20`` of
        :mod:`corojax.elements`) on point nodes ``nodes`` (k, n) in VTK node order, all of one ``material``
        (scalar constants, or arrays of shape ``(k,)``: one value per element). Returns their ids within the type."""
        if element not in SOLID_TYPES:
            raise ValueError(f"add_solids: element must be one of {[t.__name__ for t in SOLID_TYPES]}, got {element!r}")
        name, n = element.__name__, element.n_nodes
        first = self.n_solids(element)
        conn = np.asarray(nodes)
        if conn.ndim == 1:
            conn = conn[None, :]
        if conn.ndim != 2 or conn.shape[1] != n or conn.shape[0] < 1 or not np.issubdtype(conn.dtype, np.integer):
            raise ValueError(f"{name} element {first}: nodes must be {n} integer node ids per element, got {np.asarray(nodes)!r}")
        conn = conn.astype(np.int64)
        bad = (conn < 0) | (conn >= self.n_nodes)
        if np.any(bad):
            e, a = np.argwhere(bad)[0]
            raise ValueError(f"{name} element {first + e}: unknown node id {conn[e, a]} (the scene has {self.n_nodes} nodes)")
        srt = np.sort(conn, axis=1)
        rep_ = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
        if np.any(rep_):
            e = int(np.argmax(rep_))
            raise ValueError(f"{name} element {first + e} (nodes {conn[e].tolist()}) uses a node twice")
        self._require_kind(conn, point=True, what=f"{name} element {first}")
        if not isinstance(material, Material):
            raise ValueError(f"{name} element {first}: material must be a corojax.Material, got {type(material).__name__}")
        for field in _MATERIAL_FIELDS:
            shape = jnp.shape(getattr(material, field))
            if shape not in ((), (conn.shape[0],)):
                raise ValueError(f"{name} element {first}: material constant {field} must be a scalar or have shape"
                                 f" ({conn.shape[0]},), got {shape}")
        self._solid_blocks[element].append((conn, material))
        return list(range(first, first + conn.shape[0]))

    def add_tetra4(self, nodes, *, material: Material) -> int:
        """Linear co-rotated tetrahedron on 4 point nodes (VTK_TETRA order: any corner order; both handednesses
        are accepted). Returns its id among the Tetra4 elements."""
        return self.add_solids(Tetra4, nodes, material=material)[0]

    def add_tetra10(self, nodes, *, material: Material) -> int:
        """Quadratic tetrahedron on 10 point nodes, VTK_QUADRATIC_TETRA order: corners 0-3, then the mid-edge
        nodes of the edges (0,1), (1,2), (0,2), (0,3), (1,3), (2,3). Returns its id among the Tetra10 elements."""
        return self.add_solids(Tetra10, nodes, material=material)[0]

    def add_hexa8(self, nodes, *, material: Material) -> int:
        """Trilinear hexahedron on 8 point nodes, VTK_HEXAHEDRON order: bottom face 0-3 counter-clockwise seen
        from the top (natural (-,-,-), (+,-,-), (+,+,-), (-,+,-)), then the top face 4-7 above them. Returns its id
        among the Hexa8 elements."""
        return self.add_solids(Hexa8, nodes, material=material)[0]

    def add_hexa20(self, nodes, *, material: Material) -> int:
        """Serendipity hexahedron on 20 point nodes, VTK_QUADRATIC_HEXAHEDRON order: corners 0-7 as Hexa8, then
        the mid-edge nodes of (0,1), (1,2), (2,3), (3,0), (4,5), (5,6), (6,7), (7,4), (0,4), (1,5), (2,6), (3,7).
        Returns its id among the Hexa20 elements."""
        return self.add_solids(Hexa20, nodes, material=material)[0]

    # ------------------------------------------------------------------ ties
    def tie(self, node: int, points, *, stiffness=None) -> None:
        """Tie point nodes rigidly to a rotational node, e.g. clamp a beam's end node into a solid's face: each
        point keeps its reference offset in the node's axes, ``x_s = x_b + R_b d`` (rigid coupling), by a stiff
        co-rotated spring per point (a penalty: :mod:`corojax.elements.tie`).

        **Arguments:** ``node`` (a rotational node, e.g. a beam node); ``points`` (k,) point-node ids of solid
        elements (at least one; three not on a line fix the node's rotation); ``stiffness`` per link [force /
        length]: default ``1e4 max(E V^(1/3))`` over the solid elements at each point, which makes the tie rigid to
        about 1e-4 (a larger value buys little and costs round-off, most in float32).
        """
        node = self._node_id(node, "tie")
        if self.is_point(node):
            raise ValueError(f"tie: node {node} is a point node; tie point nodes to a rotational node (add_node)")
        pts = np.asarray(points)
        if pts.ndim == 0:
            pts = pts[None]
        if pts.ndim != 1 or pts.size == 0 or not np.issubdtype(pts.dtype, np.integer):
            raise ValueError(f"tie: points must be a non-empty list of point-node ids, got {points!r}")
        pts = np.array([self._node_id(int(p), "tie") for p in pts], dtype=np.int64)
        if np.unique(pts).size != pts.size:
            raise ValueError(f"tie: a point is listed twice in {pts.tolist()}")
        for p in pts:
            if not self.is_point(int(p)):
                raise ValueError(f"tie: node {int(p)} is a rotational node; tie the point nodes of solids (add_point)")
        tied = {int(p) for _, ps, _ in self._ties for p in ps}
        twice = sorted(tied.intersection(pts.tolist()))
        if twice:
            raise ValueError(f"tie: point {twice[0]} is tied already (a point can follow one node only)")
        if stiffness is not None:
            c = _concrete(stiffness)
            shape = np.shape(c) if c is not None else jnp.shape(stiffness)
            if shape not in ((), (pts.size,)):
                raise ValueError(f"tie: stiffness must be a scalar or have shape ({pts.size},), got {shape}")
            if c is not None and not np.all(np.isfinite(c) & (np.asarray(c) > 0)):
                raise ValueError(f"tie: stiffness must be finite and > 0, got {c!r}")
        self._ties.append((node, pts, stiffness))

    def _build_ties(self, X, Q, solids: tuple[SolidGroup, ...], dtype) -> TieGroup | None:
        if not self._ties:
            return None
        from . import rotations as rot

        scale = jnp.zeros((self.n_nodes,), dtype)  # max E V^(1/3) of the solid elements at each node
        in_solid = np.zeros(self.n_nodes, dtype=bool)
        for g in solids:
            conn = g.nodes.array
            in_solid[conn.ravel()] = True
            V = jax.vmap(g.element.volume)(X[conn])
            es = g.material.E * jnp.cbrt(V)
            scale = scale.at[conn.ravel()].max(jnp.repeat(es, conn.shape[1]))
        pairs, stiff = [], []
        for node, pts, k in self._ties:
            missing = pts[~in_solid[pts]]
            if missing.size:
                raise ValueError(f"tie: point {int(missing[0])} belongs to no solid element")
            pairs.append(np.stack([np.full(pts.size, node), pts], axis=1))
            stiff.append(1e4 * scale[pts] if k is None else jnp.broadcast_to(jnp.asarray(k, dtype), (pts.size,)))
        nodes = np.concatenate(pairs)
        offset = jax.vmap(lambda qb, d: rot.quat_rotate(rot.quat_conj(qb), d))(Q[nodes[:, 0]], X[nodes[:, 1]] - X[nodes[:, 0]])
        return TieGroup(nodes=StaticArray(nodes), offset=offset, stiffness=jnp.concatenate(stiff).astype(dtype))

    # ------------------------------------------------------------------ build
    def build(self, dtype=None, kinematics: str = "corotational", frame_hint: str = "average_y") -> Model:
        """Validate and freeze the scene into a :class:`~corojax.model.Model` (float64 unless ``dtype``).

        ``kinematics``: ``"corotational"`` (default; large rotations) or ``"linear"``: linear (non-corotated)
        elements, exact for small rotations and cheaper per evaluation, not objective (a rigid rotation by ``a``
        creates forces of order ``a^2``); see ``docs/guide/statics.md``.

        ``frame_hint``: the torsion hint of the beams' floating frames. ``"average_y"`` (default): Chrono's sum of
        the two nodes' carried y axes, which vanishes where an element's end nodes turn pi apart about an axis normal
        to y (an element bent into a half circle; the solve fails there). ``"transported_y"``: the same frame
        wherever that sum is healthy, blended with the y axes carried onto the chord before it vanishes, so one
        element bends past a half turn (measured: 0.99 of a full turn); it costs more per evaluation, most with the
        consistent mass in dynamics (see ``docs/guide/statics.md``).
        """
        if kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {', '.join(map(repr, KINEMATICS))}, got {kinematics!r}")
        if frame_hint not in beam_element.FRAME_HINTS:
            raise ValueError(
                f"frame_hint must be one of {', '.join(map(repr, beam_element.FRAME_HINTS))}, got {frame_hint!r}"
            )
        dtype = jnp.dtype(jnp.float64 if dtype is None else dtype)
        if not jnp.issubdtype(dtype, jnp.floating):
            raise ValueError(f"dtype must be a floating type, got {dtype}")
        if self.n_nodes == 0:
            raise ValueError("the scene has no nodes")
        if self.n_beams == 0 and self.n_solids() == 0:
            raise ValueError("the scene has no elements")
        validation.check_precision(self._input_dtypes(), dtype)
        n_nodes = self.n_nodes
        X = _stack_blocks(self._x_blocks, dtype)
        Q = _stack_blocks(self._q_blocks, dtype)
        Xc = _concrete(X)

        beams = self._build_beams(X, Q, Xc, dtype, frame_hint) if self.n_beams else None
        solids = self._build_solids(Xc, dtype)
        ties = self._build_ties(X, Q, solids, dtype)
        dofs = self._build_dofs(beams, solids, ties)

        force, moment = _sum_nodal_loads(self._loads, np.arange(n_nodes), dtype)
        gravity = sum((jnp.asarray(v, dtype) for v in self._gravity), jnp.zeros(3, dtype))
        point_mass, point_inertia = self._build_masses(n_nodes, dtype)
        v0, w0 = self._build_velocities(n_nodes, dtype)

        if Xc is not None:
            length_scale = jnp.asarray(float(np.linalg.norm(Xc.max(axis=0) - Xc.min(axis=0))), dtype)
        else:
            length_scale = jnp.linalg.norm(jnp.max(X, axis=0) - jnp.min(X, axis=0))
        if beams is not None:
            length_scale = jnp.maximum(length_scale, jnp.max(beams.reference.length))
        return Model(
            x0=X,
            q0=Q,
            beams=beams,
            force=force,
            moment=moment,
            gravity=gravity,
            point_mass=point_mass,
            point_inertia=point_inertia,
            v0=v0,
            w0=w0,
            dofs=dofs,
            length_scale=length_scale,
            solids=solids,
            ties=ties,
            kinematics=kinematics,
            followers=self._build_followers(Q, dtype),
            supports=self._build_support_motion(dtype),
        )

    def _input_dtypes(self):
        """``(what, dtype)`` of every float value the user gave (for :func:`validation.check_precision`)."""
        first = np.cumsum([0] + [len(b) for b in self._x_blocks])
        yield from ((f"position of node {k}", jnp.result_type(b)) for k, b in zip(first, self._x_blocks))
        yield from ((f"quaternion of node {k}", jnp.result_type(b)) for k, b in zip(first, self._q_blocks))
        e0 = 0
        for conn, sec, up in self._beam_blocks:
            yield f"up vector of beam {e0}", jnp.result_type(up)
            yield from ((f"section constant {n} of beam {e0}", jnp.result_type(getattr(sec, n))) for n in _SECTION_FIELDS)
            e0 += conn.shape[0]
        for node, f, m in self._loads:
            yield from ((f"force on node {node}", jnp.result_type(f)), (f"moment on node {node}", jnp.result_type(m)))
        for node, f, m in self._followers:
            yield from ((f"follower force on node {node}", jnp.result_type(f)),
                        (f"follower moment on node {node}", jnp.result_type(m)))
        yield from (("gravity", jnp.result_type(g)) for g in self._gravity)
        for node, m, J in self._masses:
            yield from ((f"mass at node {node}", jnp.result_type(m)), (f"inertia at node {node}", jnp.result_type(J)))
        for node, (d, r) in self._support_motion.items():
            yield from ((f"support {what} of node {node}", jnp.result_type(v))
                        for what, v in (("displacement", d), ("rotation", r)) if v is not None)
        for node, (v, w) in self._velocities.items():
            yield from ((f"velocity of node {node}", jnp.result_type(v)), (f"angular velocity of node {node}", jnp.result_type(w)))

    def _build_support_motion(self, dtype) -> SupportMotion | None:
        """The prescribed support displacements and rotations (``fix(..., displacement=, rotation=)``); None without.
        Refuses a nonzero (concrete) displacement along a free dof and a rotation of a node whose rotations are not
        all fixed."""
        if not self._support_motion:
            return None
        nodes = np.array(sorted(self._support_motion), dtype=np.int64)
        zero = np.zeros(3)
        disp, rots, turned = [], [], []
        for node in nodes:
            d, r = self._support_motion[int(node)]
            fixed = self._fixed[int(node)]
            if d is not None:
                c = _concrete(d)
                free = [DOF_NAMES[k] for k in range(3) if k not in fixed and (c is None or c[k] != 0.0)]
                if c is not None and free:
                    raise ValueError(
                        f"node {node}: the support displacement {tuple(float(v) for v in c)} moves {' '.join(free)}, "
                        f"which is not fixed: fix it too, or give that component as 0"
                    )
            if r is not None and not {3, 4, 5} <= fixed:
                missing = " ".join(DOF_NAMES[k] for k in (3, 4, 5) if k not in fixed)
                raise ValueError(f"node {node}: a support rotation needs all of rx ry rz fixed ({missing} free)")
            disp.append(zero if d is None else d)
            rots.append(zero if r is None else r)
            turned.append(r is not None)

        def stack(vs):
            return _stack_blocks([v[None] if isinstance(v, np.ndarray) else jnp.reshape(v, (1, 3)) for v in vs], dtype)

        return SupportMotion(nodes=StaticArray(nodes), displacement=stack(disp), rotation=stack(rots),
                             turned=StaticArray(np.array(turned, dtype=bool)))

    def _build_masses(self, n_nodes: int, dtype):
        mass = jnp.zeros((n_nodes,), dtype)
        inertia = jnp.zeros((n_nodes, 3, 3), dtype)
        for node, m, J in self._masses:
            mass = mass.at[node].add(jnp.asarray(m, dtype))
            inertia = inertia.at[node].add(jnp.asarray(J, dtype))
        return mass, inertia

    def _build_velocities(self, n_nodes: int, dtype):
        v = np.zeros((n_nodes, 3))
        w = np.zeros((n_nodes, 3))
        traced = []
        for node, (vi, wi) in self._velocities.items():
            if isinstance(vi, np.ndarray) and isinstance(wi, np.ndarray):
                v[node], w[node] = vi, wi
            else:
                traced.append((node, vi, wi))
        v, w = jnp.asarray(v, dtype), jnp.asarray(w, dtype)
        for node, vi, wi in traced:
            v = v.at[node].set(jnp.asarray(vi, dtype))
            w = w.at[node].set(jnp.asarray(wi, dtype))
        return v, w

    def _build_followers(self, Q, dtype) -> FollowerLoads | None:
        """The follower loads summed per node and taken into the nodes' rest axes, ``R(q0)^T f``; None without."""
        if not self._followers:
            return None
        nodes = np.unique([node for node, _, _ in self._followers])
        force, moment = _sum_nodal_loads(self._followers, nodes, dtype)
        to_node = jax.vmap(lambda qi, v: rot.quat_rotate(rot.quat_conj(qi), v))
        q_rest = Q[nodes]
        return FollowerLoads(nodes=StaticArray(nodes.astype(np.int64)), force=to_node(q_rest, force),
                             moment=to_node(q_rest, moment))

    def _build_beams(self, X, Q, Xc, dtype, frame_hint: str) -> BeamGroup:
        conn = np.concatenate([c for c, _, _ in self._beam_blocks]).astype(np.int64)
        counts = [c.shape[0] for c, _, _ in self._beam_blocks]
        ups = _stack_blocks([np.broadcast_to(u, (k, 3)) if isinstance(u, np.ndarray) else jnp.broadcast_to(u, (k, 3))
                             for k, (_, _, u) in zip(counts, self._beam_blocks)], dtype)
        upc = _concrete(ups)
        if Xc is not None:
            validation.check_beam_geometry(conn, Xc, upc)
            validation.check_coincident_nodes(Xc, conn.reshape(-1))
        validation.check_duplicate_beams(conn)
        section_fields = {}
        first = np.cumsum([0] + counts[:-1])
        for name in _SECTION_FIELDS:
            blocks = []
            for (k, (_, sec, _)), e0 in zip(zip(counts, self._beam_blocks), first):
                v = getattr(sec, name)
                if jnp.shape(v) != ():
                    raise ValueError(f"beam {e0}: section constant {name} must be a scalar, got shape {jnp.shape(v)}")
                c = _concrete(v)
                if c is not None:
                    validation.check_section_constant(name, c, f"beam {e0}")
                    blocks.append(np.full((k,), float(c)))
                else:
                    blocks.append(jnp.broadcast_to(v, (k,)))
            section_fields[name] = _stack_blocks(blocks, dtype)
        section = BeamSection(**section_fields)
        reference = _beam_references(X[conn[:, 0]], X[conn[:, 1]], Q[conn[:, 0]], Q[conn[:, 1]], ups, frame_hint)
        return BeamGroup(nodes=StaticArray(conn), reference=reference, section=section)

    def _build_solids(self, Xc, dtype) -> tuple[SolidGroup, ...]:
        """One :class:`SolidGroup` per element type used; materials and (concrete) shapes validated."""
        groups = []
        for element in SOLID_TYPES:
            blocks = self._solid_blocks[element]
            if not blocks:
                continue
            name = element.__name__
            conn = np.concatenate([c for c, _ in blocks])
            fields, e0 = {n: [] for n in _MATERIAL_FIELDS}, 0
            for c, mat in blocks:
                k = c.shape[0]
                values = {n: getattr(mat, n) for n in _MATERIAL_FIELDS}
                concrete = {n: _concrete(v) for n, v in values.items()}
                _check_material(name, e0, concrete)
                for n, v in values.items():
                    c_v = concrete[n]
                    fields[n].append(np.broadcast_to(c_v, (k,)).astype(np.float64) if c_v is not None else jnp.broadcast_to(v, (k,)))
                e0 += k
            material = Material(**{n: _stack_blocks(b, dtype) for n, b in fields.items()})
            if Xc is not None:
                _check_solid_shapes(element(), Xc[conn], conn)
            groups.append(SolidGroup(element=element(), nodes=StaticArray(conn), material=material))
        return tuple(groups)

    def _build_dofs(self, beams: BeamGroup | None, solids: tuple[SolidGroup, ...] = (), ties: TieGroup | None = None) -> DofMap:
        n_nodes = self.n_nodes
        fixed = np.zeros((n_nodes, 6), dtype=bool)
        for node, ks in self._fixed.items():
            fixed[node, sorted(ks)] = True
        point = np.repeat(np.array(self._block_point, dtype=bool), [b.shape[0] for b in self._x_blocks])
        fixed[point, 3:] = True  # point nodes: rotation slots always eliminated
        connected = np.zeros(n_nodes, dtype=bool)
        if beams is not None:
            connected[beams.nodes.array.ravel()] = True
        for g in solids:
            connected[g.nodes.array.ravel()] = True
        if ties is not None:
            connected[ties.nodes.array.ravel()] = True
        for node in np.nonzero(~connected & ~fixed.all(axis=1))[0]:
            raise ValueError(f"node {node} is not connected to any element and not fixed: fix it or connect it")
        fixed = fixed.ravel()
        free = np.nonzero(~fixed)[0]
        if free.size == 0:
            raise ValueError("every dof is fixed: nothing to solve")
        g2f = -np.ones(6 * n_nodes, dtype=np.int64)
        g2f[free] = np.arange(free.size)

        conn = beams.nodes.array if beams is not None else np.zeros((0, 2), dtype=np.int64)
        beam_dofs = (6 * conn[:, :, None] + np.arange(6)[None, None, :]).reshape(-1, 12)
        all_nodes = np.arange(n_nodes, dtype=np.int64)[:, None]
        # element groups as (element nodes (k, m), node of each element dof (d,), its component 0..5 (d,)):
        # beams (12 dofs); the rotation-rotation block of every node (stiffness of dead world moments expressed in
        # node frames); the full 6x6 block of every node (inertia of point masses / lumped mass); solids (3 per
        # node); tie links (6 dofs of the first node, 3 of the second)
        groups = [
            (conn, np.repeat([0, 1], 6), np.tile(np.arange(6), 2)),
            (all_nodes, np.zeros(3, np.int64), np.arange(3, 6)),
            (all_nodes, np.zeros(6, np.int64), np.arange(6)),
        ]
        for g in solids:
            m = g.nodes.array.shape[1]
            groups.append((g.nodes.array, np.repeat(np.arange(m), 3), np.tile(np.arange(3), m)))
        if ties is not None:
            groups.append((ties.nodes.array, np.repeat([0, 1], [6, 3]), np.concatenate([np.arange(6), np.arange(3)])))
        pattern_rows, pattern_cols, tables = _node_block_pattern(g2f, n_nodes, groups)
        # each group's entries (flat ids into its (k, d, d) element matrices, free rows and columns only) and slots
        entries, slots = [], []
        for table in tables:
            flat = table.reshape(-1)
            e = np.flatnonzero(flat >= 0)
            entries.append(e)
            slots.append(flat[e].astype(np.int32))
        tie_dofs = None
        if ties is not None:
            tn = ties.nodes.array
            tie_dofs = np.concatenate([6 * tn[:, :1] + np.arange(6), 6 * tn[:, 1:] + np.arange(3)], axis=1)  # (k, 9)
        solid_dofs = [(6 * g.nodes.array[:, :, None] + np.arange(3)).reshape(g.count, -1) for g in solids]
        k_solid = slice(3, 3 + len(solids))
        return DofMap(
            n_nodes=n_nodes,
            free=StaticArray(free),
            global_to_free=StaticArray(g2f),
            beam_dofs=StaticArray(beam_dofs),
            beam_entries=StaticArray(entries[0]),
            beam_slots=StaticArray(slots[0]),
            node_rot_entries=StaticArray(entries[1]),
            node_rot_slots=StaticArray(slots[1]),
            node_entries=StaticArray(entries[2]),
            node_slots=StaticArray(slots[2]),
            pattern_rows=StaticArray(pattern_rows),
            pattern_cols=StaticArray(pattern_cols),
            point=StaticArray(point),
            solid_dofs=tuple(StaticArray(d) for d in solid_dofs),
            solid_entries=tuple(StaticArray(e) for e in entries[k_solid]),
            solid_slots=tuple(StaticArray(e) for e in slots[k_solid]),
            tie_dofs=None if ties is None else StaticArray(tie_dofs),
            tie_entries=None if ties is None else StaticArray(entries[-1]),
            tie_slots=None if ties is None else StaticArray(slots[-1]),
        )


# one compiled program per element count (eager, the vmapped reference compiled ~60 small programs: 2.9 s of
# Scene.build for 100,000 beams); under an outer jit or vmap it is traced inline
@functools.partial(jax.jit, static_argnames="frame_hint")
def _beam_references(x_a, x_b, q_a0, q_b0, ups, frame_hint: str):
    return jax.vmap(functools.partial(beam_element.beam_reference, frame_hint=frame_hint))(x_a, x_b, q_a0, q_b0, ups)


def _node_block_pattern(g2f: np.ndarray, n_nodes: int, groups: list) -> tuple[np.ndarray, np.ndarray, list]:
    """The free-dof sparsity pattern of element groups, built per node pair (NumPy, static topology).

    ``g2f`` ``(6 n_nodes,)``: free index of each global dof or -1. ``groups``: ``(nodes (k, m), node_of (d,),
    comp (d,))`` per element group: element dof ``a`` is component ``comp[a]`` (0..5) of element node
    ``node_of[a]``. Returns the pattern ``rows, cols`` ``(nnz,)`` (int32; unique, CSC order: by column, then row,
    the diagonal of every free dof included: the pattern :meth:`SparsityPattern.from_entries` makes of the same
    entries) and per group its slot table ``(k, d, d)``: the pattern slot of every element-matrix entry, -1 where
    its row or column is fixed.

    Why per node pair: a model's entries repeat every node pair's 6 x 6 block many times (19 million entries for
    100,000 beams); sorting the few node pairs (``J n_nodes + I``) and numbering each pair's block in CSC order
    gives the same pattern and slots without sorting the entries (``Scene.build`` of a 100,000-element cantilever:
    from_entries' unique alone took 2.7 s).
    """
    N = int(n_nodes)
    free = g2f.reshape(N, 6) >= 0
    # every group's node pairs (row node I, column node J) with the (comp_row, comp_col) pairs they carry
    keys, bits = [], []
    for nodes, node_of, comp in groups:
        nodes = np.asarray(nodes, np.int64)
        m = nodes.shape[1]
        for i in range(m):
            for j in range(m):
                sel = (node_of[:, None] == i) & (node_of[None, :] == j)
                if not sel.any():
                    continue
                block = np.zeros((6, 6), bool)
                a, b = np.nonzero(sel)
                block[comp[a], comp[b]] = True
                keys.append(nodes[:, j] * N + nodes[:, i])
                bits.append((block.reshape(-1).astype(np.int64) << np.arange(36)).sum())
    pair_keys, inverse = np.unique(np.concatenate(keys), return_inverse=True)
    pair_bits = np.zeros(pair_keys.size, np.int64)
    start = 0
    for k, b in zip(keys, bits):
        hit = np.zeros(pair_keys.size, bool)
        hit[inverse[start : start + k.size]] = True
        pair_bits |= np.where(hit, b, 0)
        start += k.size
    I, J = pair_keys % N, pair_keys // N
    M = ((pair_bits[:, None] >> np.arange(36)) & 1).astype(bool).reshape(-1, 6, 6)  # (P, row comp, col comp)
    M &= free[I][:, :, None] & free[J][:, None, :]
    # slot = start of the column (J, b) + rows of the pairs (I' < I, J) in that column + rank of a in this pair
    cnt = M.sum(axis=1)  # (P, 6): rows each pair adds to each of its columns
    before = np.concatenate([np.zeros((1, 6), np.int64), np.cumsum(cnt, axis=0)])  # (P + 1, 6), exclusive
    first = np.searchsorted(J, np.arange(N), side="left")  # pairs of column node J: first[J] .. last[J] - 1
    last = np.searchsorted(J, np.arange(N), side="right")
    col_count = (before[last] - before[first]).reshape(-1)  # (6 N,): entries in each global column
    col_start = (np.cumsum(col_count) - col_count).reshape(N, 6)
    within = before[:-1] - before[first[J]]  # (P, 6)
    rank = np.cumsum(M, axis=1) - M
    S = np.where(M, col_start[J][:, None, :] + within[:, None, :] + rank, -1)  # (P, 6, 6)
    nnz = int(col_count.sum())
    if nnz >= 2**31:
        raise ValueError(f"{nnz} stored entries: KLU indexes with int32, at most 2**31 - 1")
    slot = S[M]  # every stored entry once, pair by pair (a permutation of 0 .. nnz - 1)
    rows, cols = np.empty(nnz, np.int32), np.empty(nnz, np.int32)
    rows[slot] = np.broadcast_to(g2f[6 * I[:, None] + np.arange(6)][:, :, None], M.shape)[M]
    cols[slot] = np.broadcast_to(g2f[6 * J[:, None] + np.arange(6)][:, None, :], M.shape)[M]
    S_flat = S.reshape(-1)
    tables = []
    for nodes, node_of, comp in groups:
        nodes = np.asarray(nodes, np.int64)
        k, m = nodes.shape
        pe = np.searchsorted(pair_keys, nodes[:, None, :] * N + nodes[:, :, None]).reshape(k, m * m)  # (row, col)
        pair_of = (node_of[:, None] * m + node_of[None, :]).reshape(-1)  # (d d,): node pair of each entry
        within_pair = (comp[:, None] * 6 + comp[None, :]).reshape(-1)
        index = np.take(pe, pair_of, axis=1) * 36 + within_pair  # (k, d d) into S_flat
        tables.append(S_flat[index].reshape(k, node_of.size, node_of.size))
    return rows, cols, tables


def _check_material(name: str, e0: int, concrete: dict) -> None:
    """ValueError naming the first element of a block whose (concrete) material constants are out of range."""
    checks = {
        "E": (lambda v: v > 0, "finite and > 0"),
        "nu": (lambda v: (v > -1.0) & (v < 0.5), "in (-1, 0.5) (0.5 is incompressible: not representable)"),
        "density": (lambda v: v >= 0, "finite and >= 0"),
    }
    for field, (ok, need) in checks.items():
        c = concrete[field]
        if c is None:
            continue
        good = np.broadcast_to(np.isfinite(c) & ok(c), np.shape(c))
        if not np.all(good):
            k = int(np.argmin(good.reshape(-1))) if np.ndim(c) else 0
            value = np.reshape(c, -1)[k]
            raise ValueError(f"{name} element {e0 + k}: material constant {field} = {value} must be {need}")


def _check_solid_shapes(element: AbstractSolid, Xe: np.ndarray, conn: np.ndarray) -> None:
    """ValueError naming the first degenerate (|det J| ~ 0) or inverted (det J changes sign) element.

    ``det J`` is evaluated at the stiffness quadrature points and at the nodes; one sign throughout the element
    (either: the elements use ``|det J|``, so both node handednesses work) and ``|det J|`` above ``1e-10 d^3``
    (``d`` the element's largest node distance from its centroid, relative to the natural element's) are required.
    """
    name = type(element).__name__
    with jax.ensure_compile_time_eval():
        dN_nodes = np.asarray(jax.vmap(element.shape_derivatives)(jnp.asarray(element.nodes_natural)))
    dN = np.concatenate([element.stiffness_rule.dN, dN_nodes])  # (p, n, 3)
    J = np.einsum("eai,paj->epij", Xe, dN)
    det = np.linalg.det(J)  # (e, p)
    nat = element.nodes_natural
    d_nat = np.max(np.linalg.norm(nat - nat.mean(axis=0), axis=1))
    d = np.max(np.linalg.norm(Xe - Xe.mean(axis=1, keepdims=True), axis=2), axis=1) / d_nat  # (e,)
    tiny = np.min(np.abs(det), axis=1) <= 1e-10 * d**3
    mixed = (np.min(det, axis=1) < 0) & (np.max(det, axis=1) > 0)
    for e in np.nonzero(tiny | mixed)[0]:
        what = "inverted or tangled (det J changes sign inside it)" if mixed[e] else "degenerate (det J nearly zero)"
        raise ValueError(
            f"{name} element {e} (nodes {conn[e].tolist()}) is {what}: det J from {det[e].min():.3g} to"
            f" {det[e].max():.3g}; check the node order (VTK) and the coordinates"
        )
