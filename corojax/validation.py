"""Checks of a scene's input, called by :meth:`corojax.Scene.build` and the solvers.

Every ``check_*`` function takes plain data (NumPy arrays, Python values) and returns ``None`` or raises a
``ValueError`` that names the offending item and the fix. Values that are traced (a scene built under ``jit``)
cannot be checked in Python: the solvers test them inside the compiled program with :func:`invalid_values` and
report ``RESULTS.invalid_model`` instead.
"""

from __future__ import annotations

import hashlib

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool

from .sections import INERTIA_FIELDS

__all__ = [
    "check_beam_geometry",
    "check_duplicate_beams",
    "check_coincident_nodes",
    "check_section_constant",
    "check_precision",
    "check_mechanism",
    "unconstrained_motions",
    "invalid_values",
    "concrete",
]

# a beam shorter than this fraction of the model size is "nearly zero length"
RELATIVE_LENGTH_TOL = 1e-8
# two nodes closer than this fraction of the model size are "at the same position"
RELATIVE_COINCIDENT_TOL = 1e-10
# sine of the angle between ``up`` and the beam axis below which they count as parallel
PARALLEL_SINE_TOL = 1e-6


def concrete(value):
    """NumPy value of ``value``, or None when it is traced (checked later, inside compiled code)."""
    try:
        return np.asarray(value)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def model_size(x) -> float:
    """Diagonal of the bounding box of the points ``x`` (k, 3), at least the smallest positive float."""
    return max(float(np.linalg.norm(np.max(x, axis=0) - np.min(x, axis=0))), np.finfo(np.float64).tiny)


def _node_list(nodes) -> str:
    nodes = np.unique(np.asarray(nodes))
    if nodes.size > 1 and nodes[-1] - nodes[0] + 1 == nodes.size:
        return f"nodes {nodes[0]}..{nodes[-1]}"
    if nodes.size == 1:
        return f"node {nodes[0]}"
    shown = ", ".join(str(int(n)) for n in nodes[:8])
    return f"nodes {shown}" + (f", ... ({nodes.size} nodes)" if nodes.size > 8 else "")


def check_beam_geometry(conn: np.ndarray, x: np.ndarray, up: np.ndarray | None) -> None:
    """Beams ``conn`` (e, 2) on node positions ``x`` (n, 3) with up vectors ``up`` (e, 3) (None: traced).

    Raises for a beam shorter than ``RELATIVE_LENGTH_TOL`` times the model size and for an up vector that is
    zero or parallel to its beam axis (sine of the angle below ``PARALLEL_SINE_TOL``)."""
    chords = x[conn[:, 1]] - x[conn[:, 0]]
    lengths = np.linalg.norm(chords, axis=1)
    size = model_size(x)
    short = np.nonzero(lengths <= RELATIVE_LENGTH_TOL * size)[0]
    if short.size:
        e = int(short[0])
        raise ValueError(
            f"beam {e} (nodes {conn[e, 0]} -> {conn[e, 1]}) has zero or nearly zero length {lengths[e]:.3g} "
            f"(model size {size:.3g}); merge its nodes or remove the beam"
        )
    if up is None:
        return
    up_norm = np.linalg.norm(up, axis=1)
    sine = np.linalg.norm(np.cross(chords / lengths[:, None], up), axis=1) / np.where(up_norm > 0, up_norm, 1.0)
    bad = np.nonzero((up_norm == 0) | (sine < PARALLEL_SINE_TOL))[0]
    if bad.size:
        e = int(bad[0])
        raise ValueError(
            f"beam {e} (nodes {conn[e, 0]} -> {conn[e, 1]}): its up vector {up[e]} is parallel to the beam axis (or"
            " zero); choose an up vector that is not along the beam"
        )


def check_duplicate_beams(conn: np.ndarray) -> None:
    """Raise when two beams join the same pair of nodes (double the section constants instead)."""
    pairs = np.sort(conn, axis=1)
    _, first, counts = np.unique(pairs, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        k = int(np.argmax(counts > 1))
        i, j = pairs[first[k]]
        dup = np.nonzero((pairs[:, 0] == i) & (pairs[:, 1] == j))[0]
        raise ValueError(
            f"beams {int(dup[0])} and {int(dup[1])} both join nodes {i} and {j}: remove one (for a stiffer member,"
            " scale its section constants)"
        )


def check_coincident_nodes(x: np.ndarray, used: np.ndarray) -> None:
    """Raise when two distinct nodes among ``used`` (ids) sit at the same position (within
    ``RELATIVE_COINCIDENT_TOL`` times the model size): they are not joined, which is almost always a forgotten
    reuse of a node id (``add_beam_line(ids[-1], ...)`` rather than its coordinates)."""
    used = np.unique(used)
    if used.size < 2:
        return
    tol = RELATIVE_COINCIDENT_TOL * model_size(x[used])
    keys = np.round(x[used] / tol)
    order = np.lexsort(keys.T[::-1])
    same = np.all(keys[order[1:]] == keys[order[:-1]], axis=1)
    if np.any(same):
        k = int(np.argmax(same))
        a, b = sorted((int(used[order[k]]), int(used[order[k + 1]])))
        raise ValueError(
            f"nodes {a} and {b} are at the same position {x[a]} but are different nodes, so they are not joined: "
            f"reuse node {a} (pass its id instead of its coordinates)"
        )


# section constants that may be zero (statics, massless members); NaN leaves those of INERTIA_FIELDS unset
_SECTION_NON_NEGATIVE = ("density", *INERTIA_FIELDS)


def check_section_constant(name: str, value: np.ndarray, where: str) -> None:
    """``value`` of section constant ``name`` must be finite and > 0 (``density`` and the ``rho_*`` inertia
    constants >= 0: zero is allowed for statics and for massless members; a ``rho_*`` may be NaN: unset)."""
    if name in INERTIA_FIELDS and np.isnan(value):
        return
    bad = not np.isfinite(value) or (value < 0 if name in _SECTION_NON_NEGATIVE else value <= 0)
    if bad:
        need = "finite and >= 0" if name in _SECTION_NON_NEGATIVE else "finite and > 0"
        unset = " (or NaN: from density)" if name in INERTIA_FIELDS else ""
        raise ValueError(f"{where}: section constant {name} = {value} must be {need}{unset}")


def check_precision(inputs, dtype) -> None:
    """``inputs``: ``(what, array dtype)`` pairs of the values the user gave (Python numbers come as float64).

    A float input of lower precision than the model ``dtype`` (float32 values in a float64 model) means the
    scene mixes precisions: its values were rounded before the model was built. Raise and say how to fix it.
    Higher-precision inputs in a lower-precision model are the requested conversion and pass."""
    dtype = np.dtype(dtype)
    for what, d in inputs:
        d = np.dtype(d)
        if np.issubdtype(d, np.floating) and np.finfo(d).eps > np.finfo(dtype).eps:
            raise ValueError(
                f"{what} is {d} but the model is built in {dtype}: the scene mixes {d} and {dtype} inputs. "
                f"Build with Scene.build(dtype=jnp.{d}) or give {dtype} values"
            )


# ----------------------------------------------------------------------------------------------------------------
# mechanisms


def _components(n_nodes: int, conn_groups) -> np.ndarray:
    """Connected-component label of each node (min node id of its component) over the element groups."""
    labels = np.arange(n_nodes)
    edges = [np.stack([c[:, 0].repeat(c.shape[1] - 1), c[:, 1:].reshape(-1)], axis=1) for c in conn_groups]
    edges = np.concatenate(edges) if edges else np.zeros((0, 2), np.int64)
    while True:
        low = np.minimum(labels[edges[:, 0]], labels[edges[:, 1]])
        new = labels.copy()
        np.minimum.at(new, edges[:, 0], low)
        np.minimum.at(new, edges[:, 1], low)
        new = new[new]  # pointer jumping
        if np.array_equal(new, labels):
            return labels
        labels = new


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis (broadcast): ``np.cross`` costs ~20 us a call on these small arrays."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _rotate_to_node(q: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``R(q_i)^T a`` for unit quaternions ``q`` (n, 4) (scalar first) and a world vector ``a`` (3,): (n, 3)."""
    w, v = q[:, :1], q[:, 1:]
    # R^T a = rotation by the conjugate quaternion (w, -v)
    t = 2.0 * _cross(-v, a[None, :])
    return a[None, :] + w * t + _cross(-v, t)


def _axis_name(a: np.ndarray) -> str:
    a = a / np.linalg.norm(a)
    k = int(np.argmax(np.abs(a)))
    if abs(abs(a[k]) - 1.0) < 1e-6:
        return "xyz"[k]
    return "(" + ", ".join(f"{c:.3g}" for c in a) + ")"


def _describe(basis: np.ndarray, center: np.ndarray, scale: float) -> list[str]:
    """Names of the rigid motions spanned by ``basis`` (6, k): rows ``(t (3), a (3))``, ``dx = t + a x (x - c)``
    with ``a`` measured in radians per ``scale``."""
    k = basis.shape[1]
    if k == 6:
        return ["every rigid-body motion (no supports)"]
    U, s, Vt = np.linalg.svd(basis[3:], full_matrices=True)
    rotated = basis @ Vt.T
    names = []
    n_rot = int(np.sum(s > 1e-8))
    trans = rotated[:3, n_rot:]
    if trans.shape[1]:
        tq, _ = np.linalg.qr(trans)
        names += [f"translation along {_axis_name(tq[:, i])}" for i in range(tq.shape[1])]
    for i in range(n_rot):
        t, a = rotated[:3, i], rotated[3:, i] / scale
        point = center + np.cross(a, t) / np.dot(a, a)  # the point of the axis nearest the centre
        point = np.where(np.abs(point) < 1e-9 * scale, 0.0, point)
        names.append(f"rotation about {_axis_name(a)} through ({', '.join(f'{c:.4g}' for c in point)})")
    return names


def unconstrained_motions(
    x: np.ndarray, q: np.ndarray, conn_groups, fixed: np.ndarray, rotational: np.ndarray | None = None
) -> list[str]:
    """Rigid-body motions of each connected part that the supports leave free.

    **Arguments:** ``x`` (n, 3) and ``q`` (n, 4) reference positions and node quaternions; ``conn_groups`` a
    list of ``(e, k)`` node-id arrays (one per element group); ``fixed`` (n, 6) the fixed dofs (world
    translations, node-frame rotation increments); ``rotational`` (n,) whether a node carries rotation dofs
    (default: all do).

    **Returns:** one message per part that can move, e.g. ``"rotation about x through (0, 0, 0) of nodes
    0..4 is unconstrained"``. A connected assembly of beams and solids has exactly these six zero-energy modes at rest, so an
    empty list means the reference tangent is not singular by lack of supports.
    """
    n = x.shape[0]
    rotational = np.ones(n, bool) if rotational is None else np.asarray(rotational, bool)
    labels = _components(n, conn_groups)
    used = np.zeros(n, bool)
    for c in conn_groups:
        used[c.reshape(-1)] = True
    messages = []
    for label in np.unique(labels[used]):
        nodes = np.nonzero((labels == label) & used)[0]
        xc = x[nodes]
        center = xc.mean(axis=0)
        scale = max(model_size(xc), np.finfo(np.float64).tiny)
        rows = []
        for k in range(3):
            e = np.eye(3)[k]
            # translation mode t = e_k
            mode_t = np.concatenate([np.broadcast_to(e, (nodes.size, 3)), np.zeros((nodes.size, 3))], axis=1)
            # rotation mode about e_k through the centre, one radian per ``scale``: dx = e x (x - c) / scale
            mode_r = np.concatenate([_cross(e[None, :], xc - center) / scale, _rotate_to_node(q[nodes], e) / scale], axis=1)
            rows.append((mode_t, mode_r))
        modes = np.stack([m for m, _ in rows] + [m for _, m in rows], axis=-1)  # (k nodes, 6 dofs, 6 modes)
        mask = fixed[nodes].copy()
        mask[:, 3:] &= rotational[nodes, None]
        B = modes[mask]  # (fixed dofs, 6)
        if B.shape[0] == 0:
            null = np.eye(6)
        else:
            _, s, Vt = np.linalg.svd(B, full_matrices=True)
            rank = int(np.sum(s > 1e-9 * max(s[0], 1.0)))
            null = Vt[rank:].T
        if null.shape[1]:
            motions = _describe(null, center, scale)
            verb = "is" if len(motions) == 1 else "are"
            messages.append(f"{', '.join(motions)} of {_node_list(nodes)} {verb} unconstrained")
    return messages


# digest of check_mechanism's inputs -> its messages, oldest first (repeated solves of one model skip the check)
_MECHANISM_CACHE: dict[bytes, list[str]] = {}
_MECHANISM_CACHE_SIZE = 64


def _digest(arrays) -> bytes:
    """A 16-byte digest of the dtypes, shapes and contents of ``arrays`` (NumPy, in order)."""
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape};".encode())
        h.update(a.data)
    return h.digest()


def check_mechanism(model) -> None:
    """Raise when the supports of ``model`` leave a rigid-body motion free (singular static tangent).

    Skipped when the reference positions are traced; the solve then reports ``RESULTS.singular_tangent``. The
    answer is kept per content of the inputs (positions, quaternions, connectivity, fixed dofs): about 0.7 ms of
    NumPy for a model of 8 beams, paid once rather than on every solve of the same model."""
    x, q = concrete(model.x0), concrete(model.q0)
    if x is None or q is None:
        return
    fixed = np.ones(6 * model.n_nodes, bool)
    fixed[model.dofs.free.array] = False
    groups = [model.beams.nodes.array] if model.beams is not None else []
    groups += [g.nodes.array for g in model.solids]
    if model.ties is not None:
        groups.append(model.ties.nodes.array)
    rotational = None if model.dofs.point is None else ~model.dofs.point.array
    key = _digest([x, q, fixed, np.ones(0, bool) if rotational is None else rotational, *groups])
    free = _MECHANISM_CACHE.pop(key, None)
    if free is None:
        free = unconstrained_motions(x.astype(np.float64), q.astype(np.float64), groups, fixed.reshape(-1, 6),
                                     rotational)
    _MECHANISM_CACHE[key] = free  # most recent last
    while len(_MECHANISM_CACHE) > _MECHANISM_CACHE_SIZE:
        del _MECHANISM_CACHE[next(iter(_MECHANISM_CACHE))]
    if free:
        raise ValueError(
            "the structure is a mechanism for a static solve: "
            + "; ".join(free)
            + ". Fix more dofs (Scene.fix) or connect the parts; for free motion use cj.simulate"
        )


# ----------------------------------------------------------------------------------------------------------------
# traced values


def invalid_values(model, dynamics: bool = False) -> Bool[Array, ""]:
    """True when the model holds values that ``Scene.build`` would have refused (for values that were traced):
    non-finite coordinates, quaternions or loads, non-unit quaternions, non-positive section constants or
    a negative density or ``rho_*`` inertia constant (NaN: unset), a zero beam length, solid materials out of
    range, non-positive tie stiffnesses; with ``dynamics``, also non-finite initial velocities and negative or
    non-finite point masses. Evaluated inside compiled code."""
    leaves = [model.x0, model.q0, model.force, model.moment, model.gravity]
    if model.followers is not None:
        leaves += [model.followers.force, model.followers.moment]
    if model.supports is not None:
        leaves += [model.supports.displacement, model.supports.rotation]
    if model.preload is not None:
        pre = model.preload
        leaves += [pre.force, pre.moment, pre.x, pre.q]
        if pre.followers is not None:
            leaves += [pre.followers.force, pre.followers.moment]
    bad = jnp.zeros((), bool)
    for leaf in leaves:
        bad = bad | ~jnp.all(jnp.isfinite(leaf))
    eps = jnp.finfo(model.q0.dtype).eps
    bad = bad | jnp.any(jnp.abs(jnp.linalg.norm(model.q0, axis=1) - 1.0) > 1e3 * eps)
    if dynamics:
        for leaf in (model.v0, model.w0, model.point_inertia):
            bad = bad | ~jnp.all(jnp.isfinite(leaf))
        bad = bad | ~jnp.all(jnp.isfinite(model.point_mass) & (model.point_mass >= 0))
    if model.beams is not None:
        sec = model.beams.section
        for name in ("E", "G", "A", "Iy", "Iz", "J"):
            v = getattr(sec, name)
            bad = bad | ~jnp.all(jnp.isfinite(v) & (v > 0))
        bad = bad | ~jnp.all(jnp.isfinite(sec.density) & (sec.density >= 0))
        for name in INERTIA_FIELDS:
            v = getattr(sec, name)
            bad = bad | ~jnp.all(jnp.isnan(v) | (jnp.isfinite(v) & (v >= 0)))
        bad = bad | ~jnp.all(model.beams.reference.length > 0)
    for g in model.solids:
        m = g.material
        bad = bad | ~jnp.all(jnp.isfinite(m.E) & (m.E > 0))
        bad = bad | ~jnp.all(jnp.isfinite(m.nu) & (m.nu > -1.0) & (m.nu < 0.5))
        bad = bad | ~jnp.all(jnp.isfinite(m.density) & (m.density >= 0))
    if model.ties is not None:
        bad = bad | ~jnp.all(jnp.isfinite(model.ties.stiffness) & (model.ties.stiffness > 0))
        bad = bad | ~jnp.all(jnp.isfinite(model.ties.offset))
    return bad


def refuse_support_motion(model, where: str, instead: str) -> None:
    """``ValueError`` when ``model`` has a prescribed support motion (``Scene.fix(..., displacement=, rotation=)``),
    which only :func:`corojax.solve_static` applies: ``where`` names the refusing function, ``instead`` the way out."""
    if model.supports is not None:
        nodes = ", ".join(str(int(n)) for n in model.supports.nodes.array[:5])
        raise ValueError(
            f"{where}: the model has prescribed support displacements or rotations (Scene.fix(..., displacement=, "
            f"rotation=) on node {nodes}{', ...' if model.supports.nodes.array.size > 5 else ''}), which only "
            f"solve_static applies; {instead}"
        )

