"""The mutable scene builder a user calls; :meth:`Scene.build` freezes it into a :class:`~corojax.model.Model`.

Scenes are differentiable programs: every float a method takes (coordinates, section constants, loads) may be a
JAX array, including a traced value, so a function that builds a scene and solves it can be ``jax.grad``-ed,
``vmap``-ped and ``jit``-ted. Topology (node ids, connectivity, dof names) is plain Python and static. Values are
validated when they are concrete; traced values are checked inside compiled code (result status).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from . import validation
from .elements import beam as beam_element
from .linalg import SparsityPattern
from .model import DOF_NAMES, BeamGroup, DofMap, Model, StaticArray
from .sections import BeamSection

__all__ = ["Scene"]

_SECTION_FIELDS = ("E", "G", "A", "Iy", "Iz", "J", "density")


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


class Scene:
    """Builder of a structure: nodes, beams, supports and loads.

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
        self._beam_blocks: list[tuple[np.ndarray, BeamSection, object]] = []  # (conn (k, 2), section, up (3,))
        self._n_beams = 0
        self._fixed: dict[int, set[int]] = {}
        self._loads: list[tuple[int, object, object]] = []
        self._gravity: list = []
        self._masses: list[tuple[int, object, object]] = []  # (node, mass, inertia (3, 3) node axes)
        self._velocities: dict[int, tuple[object, object]] = {}  # node -> (v world, w node axes)
        self.analysis: dict | None = None  # the [analysis] table of a scene file (Scene.from_toml)

    # ------------------------------------------------------------------ nodes
    @property
    def n_nodes(self) -> int:
        return len(self._node_block)

    @property
    def n_beams(self) -> int:
        return self._n_beams

    def _add_node_block(self, x, q=None) -> list[int]:
        k = x.shape[0]
        first = self.n_nodes
        b = len(self._x_blocks)
        self._x_blocks.append(x)
        self._q_blocks.append(np.tile(_IDENTITY, (k, 1)) if q is None else q)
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

    def _node_id(self, node, what: str) -> int:
        if isinstance(node, (bool, np.bool_)) or not isinstance(node, (int, np.integer)):
            raise ValueError(f"{what}: node ids are integers returned by add_node, got {node!r}")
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

    # ------------------------------------------------------------------ supports and loads
    def fix(self, node: int, dofs: str | Sequence[str] = "all") -> None:
        """Fix dofs of ``node``: ``"all"`` or names among ``x y z rx ry rz`` (a string or a list).

        Rotational dofs are increments in the node frame (= world axes at rest for default node frames)."""
        node = self._node_id(node, "fix")
        names = dofs.split() if isinstance(dofs, str) else list(dofs)
        if names == ["all"]:
            names = list(DOF_NAMES)
        for name in names:
            if name not in DOF_NAMES:
                raise ValueError(f"fix(node {node}): unknown dof name {name!r}; use 'all' or any of {' '.join(DOF_NAMES)}")
        self._fixed.setdefault(node, set()).update(DOF_NAMES.index(n) for n in names)

    def add_load(self, node: int, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)) -> None:
        """Dead nodal force and moment (world axes), scaled by the load factor."""
        node = self._node_id(node, "add_load")
        self._loads.append(
            (node, _vector(force, 3, f"force on node {node}"), _vector(moment, 3, f"moment on node {node}"))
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

    # ------------------------------------------------------------------ build
    def build(self, dtype=None) -> Model:
        """Validate and freeze the scene into a :class:`~corojax.model.Model` (float64 unless ``dtype``)."""
        dtype = jnp.dtype(jnp.float64 if dtype is None else dtype)
        if not jnp.issubdtype(dtype, jnp.floating):
            raise ValueError(f"dtype must be a floating type, got {dtype}")
        if self.n_nodes == 0:
            raise ValueError("the scene has no nodes")
        if self.n_beams == 0:
            raise ValueError("the scene has no elements")
        validation.check_precision(self._input_dtypes(), dtype)
        n_nodes = self.n_nodes
        X = _stack_blocks(self._x_blocks, dtype)
        Q = _stack_blocks(self._q_blocks, dtype)
        Xc = _concrete(X)

        beams = self._build_beams(X, Q, Xc, dtype)
        dofs = self._build_dofs(beams)

        force, moment = self._build_loads(n_nodes, dtype)
        gravity = sum((jnp.asarray(v, dtype) for v in self._gravity), jnp.zeros(3, dtype))
        point_mass, point_inertia = self._build_masses(n_nodes, dtype)
        v0, w0 = self._build_velocities(n_nodes, dtype)

        if Xc is not None:
            length_scale = jnp.asarray(float(np.linalg.norm(Xc.max(axis=0) - Xc.min(axis=0))), dtype)
        else:
            length_scale = jnp.linalg.norm(jnp.max(X, axis=0) - jnp.min(X, axis=0))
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
        yield from (("gravity", jnp.result_type(g)) for g in self._gravity)
        for node, m, J in self._masses:
            yield from ((f"mass at node {node}", jnp.result_type(m)), (f"inertia at node {node}", jnp.result_type(J)))
        for node, (v, w) in self._velocities.items():
            yield from ((f"velocity of node {node}", jnp.result_type(v)), (f"angular velocity of node {node}", jnp.result_type(w)))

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

    def _build_loads(self, n_nodes: int, dtype):
        force_np = np.zeros((n_nodes, 3))
        moment_np = np.zeros((n_nodes, 3))
        traced = []
        for node, f, m in self._loads:
            if isinstance(f, np.ndarray) and isinstance(m, np.ndarray):
                force_np[node] += f
                moment_np[node] += m
            else:
                traced.append((node, f, m))
        force = jnp.asarray(force_np, dtype)
        moment = jnp.asarray(moment_np, dtype)
        for node, f, m in traced:
            force = force.at[node].add(jnp.asarray(f, dtype))
            moment = moment.at[node].add(jnp.asarray(m, dtype))
        return force, moment

    def _build_beams(self, X, Q, Xc, dtype) -> BeamGroup:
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
        reference = jax.vmap(beam_element.beam_reference)(X[conn[:, 0]], X[conn[:, 1]], Q[conn[:, 0]], Q[conn[:, 1]], ups)
        return BeamGroup(nodes=StaticArray(conn), reference=reference, section=section)

    def _build_dofs(self, beams: BeamGroup) -> DofMap:
        n_nodes = self.n_nodes
        fixed = np.zeros((n_nodes, 6), dtype=bool)
        for node, ks in self._fixed.items():
            fixed[node, sorted(ks)] = True
        connected = np.zeros(n_nodes, dtype=bool)
        connected[beams.nodes.array.ravel()] = True
        for node in np.nonzero(~connected & ~fixed.all(axis=1))[0]:
            raise ValueError(f"node {node} is not connected to any element and not fixed: fix it or connect it")
        fixed = fixed.ravel()
        free = np.nonzero(~fixed)[0]
        if free.size == 0:
            raise ValueError("every dof is fixed: nothing to solve")
        g2f = -np.ones(6 * n_nodes, dtype=np.int64)
        g2f[free] = np.arange(free.size)

        conn = beams.nodes.array
        beam_dofs = (6 * conn[:, :, None] + np.arange(6)[None, None, :]).reshape(-1, 12)
        fr = g2f[beam_dofs]  # (e, 12)
        e_idx, a_idx, b_idx = np.nonzero((fr[:, :, None] >= 0) & (fr[:, None, :] >= 0))
        entries = e_idx * 144 + a_idx * 12 + b_idx
        # rotation-rotation blocks of every node (stiffness of dead world moments expressed in node frames)
        node_rot = g2f.reshape(n_nodes, 6)[:, 3:]
        n_idx, c_idx, d_idx = np.nonzero((node_rot[:, :, None] >= 0) & (node_rot[:, None, :] >= 0))
        # full 6x6 blocks of every node (inertia of point masses / lumped mass): inside the beam blocks already
        node_all = g2f.reshape(n_nodes, 6)
        m_idx, g_idx, h_idx = np.nonzero((node_all[:, :, None] >= 0) & (node_all[:, None, :] >= 0))
        rows = np.concatenate([fr[e_idx, a_idx], node_rot[n_idx, c_idx], node_all[m_idx, g_idx]])
        cols = np.concatenate([fr[e_idx, b_idx], node_rot[n_idx, d_idx], node_all[m_idx, h_idx]])
        with jax.ensure_compile_time_eval():  # topology is static, even when build() runs under jit
            pattern, slots = SparsityPattern.from_entries(rows, cols, int(free.size))
            pattern_rows, pattern_cols = np.asarray(pattern.rows), np.asarray(pattern.cols)
        slots = np.asarray(slots)
        return DofMap(
            n_nodes=n_nodes,
            free=StaticArray(free),
            global_to_free=StaticArray(g2f),
            beam_dofs=StaticArray(beam_dofs),
            beam_entries=StaticArray(entries),
            beam_slots=StaticArray(slots[: entries.size]),
            node_rot_entries=StaticArray(n_idx * 9 + c_idx * 3 + d_idx),
            node_rot_slots=StaticArray(slots[entries.size : entries.size + n_idx.size]),
            node_entries=StaticArray(m_idx * 36 + g_idx * 6 + h_idx),
            node_slots=StaticArray(slots[entries.size + n_idx.size :]),
            pattern_rows=StaticArray(pattern_rows),
            pattern_cols=StaticArray(pattern_cols),
        )

