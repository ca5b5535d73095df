"""Co-rotational Euler-Bernoulli beam element (Recuero & Negrut white paper, section 2 and 3.1).

Pure functions of ONE two-node element; batching lives in :mod:`corojax.assembly`.

**Conventions** (see ``shared/design.md``):

- A node carries its position ``x`` (3, global) and a unit quaternion ``q`` (4, scalar first, node frame to
  global). Increments are ``x <- x + dx`` (global) and ``q <- q * exp(dphi)`` with ``dphi`` a rotation vector in
  the node frame. Element vectors of 12 entries are ordered ``(dx_A, dphi_A, dx_B, dphi_B)``; generalized forces
  conjugate to them are forces in global axes and moments in the node frame.
- Every element stores the rotation of its rest frame ``E0`` seen from each node's rest frame,
  ``q_offset[i] = q_i0^* (x) q_E0``, so ``q_i (x) q_offset[i]`` is "the element rest frame carried along by node i".
  At rest both are ``q_E0``; node frames need not coincide with element frames (polylines share nodes).

**Floating frame F.** Origin at the chord midpoint, ``e1`` along the chord ``x_B - x_A``. The reference vector is
the vector average of the local y axes carried by the two nodes, ``ybar = y_A + y_B`` with
``y_i = R(q_i q_offset[i]) e_y``; then Gram-Schmidt: ``e3 = normalize(e1 x ybar)``, ``e2 = e3 x e1``. This frame is
objective (it commutes with any rigid rotation, half turns about the element axis included, because a rigid motion
rotates ``y_A`` and ``y_B`` alike), it splits a relative twist equally between the nodes, and its first variation at
an unstrained state is exactly the spin-fitter matrix ``G`` of eq. (5): twist ``= (w_Ax + w_Bx) / 2`` and chord
rotation ``= (dx_B - dx_A) / L`` transversally. It is undefined only when ``ybar`` is parallel to the chord
(a relative twist of pi between the two nodes or a 90-degree local bending rotation: far outside small strain).
That is Chrono's frame (``BeamReference.frame_hint = "average_y"``, the default); ``"transported_y"`` keeps it
wherever ``ybar`` is healthy and blends in the y axes carried onto the chord before ``ybar`` vanishes
(:func:`_torsion_hint`), so an element may bend past the 90-degree local rotation.

**Local deformations** ``d = (u_A, theta_A, u_B, theta_B)`` in F axes: ``u_i = R_F^T (x_i - x_F) - u0_i`` (only the
axial components are non-zero, ``-+(L - L0)/2``), ``theta_i = log(q_F^* q_i q_offset[i])`` (rotation vectors).

**Internal force** (eq. 7): ``f = R_alpha P^T H^T (K_local d)`` with ``P = I - S G`` (eqs. 4, 5, current length L),
``H = blockdiag(I, Lambda(theta_A), I, Lambda(theta_B))`` (eq. 3) and
``R_alpha = blockdiag(R_F, R_A^T R_F, R_F, R_B^T R_F)`` (eq. 6). ``P^T`` makes the nodal forces exactly
self-equilibrated (zero resultant force and moment) at any state.

**Linear kinematics** (``Scene.build(kinematics="linear")``, :func:`linear_internal_force`): no floating frame;
``f = K_global delta`` with ``delta = (x_A - x_A0, theta_A, x_B - x_B0, theta_B)``, ``theta_i = log(q_i0^* q_i)``
in the node's rest axes, and the constant ``K_global = T0^T K_local T0`` (the CR tangent at rest). Exact for small
rotations, not objective: a rigid rotation by ``a`` creates forces of order ``a^2``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import rotations as rot
from ..sections import BeamSection

__all__ = [
    "BeamReference",
    "beam_reference",
    "apply_increment",
    "floating_frame",
    "local_deformation",
    "local_stiffness",
    "internal_force",
    "strain_energy",
    "crf_tangent",
    "crf_force_and_tangent",
    "symmetric_crf_tangent",
    "symmetric_crf_force_and_tangent",
    "autodiff_tangent",
    "autodiff_force_and_tangent",
    "energy_gradient",
    "rest_rotations",
    "linear_stiffness",
    "linear_internal_force",
    "linear_strain_energy",
    "linear_force_and_tangent",
    "linear_autodiff_force_and_tangent",
    "linear_stiffness_damping_force",
    "consistent_mass",
    "lumped_mass",
    "velocity_blocks",
    "frame_spin_jacobian",
    "local_deformation_jacobian",
    "stiffness_damping_force",
    "consistent_inertia_force",
    "kinetic_energy",
    "lumped_node_inertia",
    "gravity_potential",
    "gravity_force",
]

Positions = Float[Array, "2 3"]
Quaternions = Float[Array, "2 4"]
Vector12 = Float[Array, "12"]
Matrix12 = Float[Array, "12 12"]


class BeamReference(eqx.Module):
    """Rest data of one beam element (leaves gain a leading axis when batched).

    **Fields:**
    - ``length``: rest length ``L0`` (scalar).
    - ``q_offset``: ``(2, 4)`` element rest frame in each node's rest frame, ``q_i0^* q_E0``.
    - ``frame_hint``: static, the torsion hint of the floating frame (``Scene.build(frame_hint=...)``):
      ``"average_y"`` (default; Chrono's sum of the carried y axes) or ``"transported_y"`` (blended with the y axes
      carried onto the chord where Chrono's vanishes; see :func:`_torsion_hint`).
    """

    length: Float[Array, ""]
    q_offset: Float[Array, "2 4"]
    frame_hint: str = eqx.field(static=True, default="average_y")


FRAME_HINTS = ("average_y", "transported_y")  # BeamReference.frame_hint


def rest_frame(x_a: Float[Array, "3"], x_b: Float[Array, "3"], up: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rest frame ``[e1 e2 e3]`` of a beam: e1 along the chord, e2 toward ``up`` (Gram-Schmidt), e3 = e1 x e2."""
    e1 = x_b - x_a
    e1 = e1 / jnp.linalg.norm(e1)
    e3 = jnp.cross(e1, up)
    e3 = e3 / jnp.linalg.norm(e3)
    e2 = jnp.cross(e3, e1)
    return jnp.stack([e1, e2, e3], axis=1)


def beam_reference(
    x_a: Float[Array, "3"],
    x_b: Float[Array, "3"],
    q_a0: Float[Array, "4"],
    q_b0: Float[Array, "4"],
    up: Float[Array, "3"],
    frame_hint: str = "average_y",
) -> BeamReference:
    """Rest data of an element from rest node positions, rest node quaternions and the ``up`` vector."""
    q_e0 = rot.matrix_to_quat(rest_frame(x_a, x_b, up))
    q_offset = jnp.stack([rot.quat_mul(rot.quat_conj(q_a0), q_e0), rot.quat_mul(rot.quat_conj(q_b0), q_e0)])
    return BeamReference(length=jnp.linalg.norm(x_b - x_a), q_offset=q_offset, frame_hint=frame_hint)


def apply_increment(x: Positions, q: Quaternions, du: Vector12) -> tuple[Positions, Quaternions]:
    """State update of design.md: ``x + dx`` and ``q * exp(dphi)`` (dphi in the node frame)."""
    du = du.reshape(2, 6)
    x_new = x + du[:, :3]
    q_new = jax.vmap(lambda qi, phi: rot.quat_mul(qi, rot.quat_exp(phi)))(q, du[:, 3:])
    return x_new, q_new


# ---- scalar-form floating frame --------------------------------------------------------------------------------
# Batched over 1e5 elements with vmap, arrays whose minor axis has 3 or 4 entries (vectors, quaternions, 3x3
# blocks) make XLA:CPU emit unvectorized loops with index arithmetic per entry; its batched dots and size-3
# reductions are slower still. The frame is therefore computed on tuples of scalars, each one a contiguous
# (n_elements,) array once batched (measured 3x faster than the array form): 3-vectors are 3-tuples, 3x3 matrices
# tuples of rows. Python 0.0 / 1.0 entries are skipped at trace time. (The whole kernel is not written this way:
# XLA then duplicates the shared scalar subexpressions into every output's fusion, 12 copies for the force, and
# the tangent took 22 s to compile; jax.lax.optimization_barrier does not stop it, XLA:CPU removes barriers
# before fusion.)


def _is_const(a, value: float) -> bool:
    return isinstance(a, (int, float)) and a == value


def _mul(a, b):
    if _is_const(a, 0.0) or _is_const(b, 0.0):
        return 0.0
    if _is_const(a, 1.0):
        return b
    if _is_const(b, 1.0):
        return a
    return a * b


def _sum(*terms):
    terms = [t for t in terms if not _is_const(t, 0.0)]
    if not terms:
        return 0.0
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def _neg(a):
    return 0.0 if _is_const(a, 0.0) else -a


def _add(u, v):
    return tuple(_sum(a, b) for a, b in zip(u, v))


def _scale(s, u):
    return tuple(_mul(s, a) for a in u)


def _dot(u, v):
    return _sum(*(_mul(a, b) for a, b in zip(u, v)))


def _cross(u, v):
    return (
        _sum(_mul(u[1], v[2]), _neg(_mul(u[2], v[1]))),
        _sum(_mul(u[2], v[0]), _neg(_mul(u[0], v[2]))),
        _sum(_mul(u[0], v[1]), _neg(_mul(u[1], v[0]))),
    )


def _mtm(A, B):
    """``A^T B`` (rows)."""
    return tuple(tuple(_sum(*(_mul(A[k][i], B[k][j]) for k in range(3))) for j in range(3)) for i in range(3))


def _quat_mul(p, q):
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def _quat_matrix(q):
    """Rows of ``R(q)`` for a unit quaternion (as :func:`corojax.rotations.quat_to_matrix`)."""
    w, x, y, z = q
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    return (
        (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)),
        (2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)),
        (2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)),
    )


def _unit3(v):
    n2 = _dot(v, v)
    n2_safe = jnp.where(n2 > 0.0, n2, jnp.ones_like(n2))
    inv = 1.0 / jnp.sqrt(n2_safe)
    return _scale(inv, v)


class _Frame(eqx.Module):
    """Scalar-form floating frame: rows of ``R_F`` (columns e1, e2, e3), chord length, carried quaternions."""

    rows: tuple
    length: Float[Array, ""]
    carried: tuple  # two 4-tuples


# The torsion hint blends in the transported y axes where ybar . yt (4 at rest) falls below this (see _torsion_hint)
_HINT_BLEND = 1.0


def _transported_y(e1, x_n, y_n):
    """``y_n`` carried by the smallest rotation that takes ``x_n`` onto ``e1`` (3-tuples): ``y_n - (x_n + e1)
    (e1 . y_n) / (1 + x_n . e1)``, normal to ``e1``. Undefined only where ``x_n = -e1`` (a local bending rotation of
    pi, which the local rotations cannot represent anyway); the guard there only keeps NaN out."""
    b = 1.0 + _dot(x_n, e1)
    c = _dot(e1, y_n) / jnp.where(b > 0.0, b, jnp.ones_like(b))
    return tuple(y_n[i] - (x_n[i] + e1[i]) * c for i in range(3))


def _torsion_hint(e1, carried) -> tuple:
    """Reference vector of the frame's Gram-Schmidt (3-tuple): ``h = ybar + w yt``.

    ``ybar = y_A + y_B``, the carried y axes (Chrono's hint), vanishes when the two nodes turn pi apart about an axis
    normal to y, e.g. an element bent into a half circle, and beyond that points the wrong way (the frame flips).
    ``yt = y'_A + y'_B`` sums the y axes carried onto the chord by the smallest rotations (:func:`_transported_y`):
    it keeps pointing along the frame's y axis through any bending. ``w = max(0, 1 - ybar . yt / _HINT_BLEND)^2`` is
    zero wherever ``ybar . yt >= _HINT_BLEND`` (4 at rest; below 1 only past a local bending rotation of about 75
    degrees per node, or a relative twist of 120 degrees), so the frame there is exactly Chrono's; it is C1 and grows
    without bound as ``ybar`` turns against ``yt``. In pure bending or pure twist ``ybar`` and ``yt`` are parallel
    and the blend changes only the length of ``h``. A relative twist of pi between the nodes (``ybar = yt = 0``)
    remains undefined: no frame can split it equally."""
    mats = [_quat_matrix(c) for c in carried]
    ys = [tuple(m[i][1] for i in range(3)) for m in mats]
    xs = [tuple(m[i][0] for i in range(3)) for m in mats]
    ybar = _add(*ys)
    yt = _add(*(_transported_y(e1, x_n, y_n) for x_n, y_n in zip(xs, ys)))
    t = jnp.maximum(1.0 - _dot(ybar, yt) / _HINT_BLEND, 0.0)
    return _add(ybar, _scale(t * t, yt))


def _frame(x: Positions, q: Quaternions, ref: BeamReference) -> _Frame:
    chord = tuple(x[1, i] - x[0, i] for i in range(3))
    length = jnp.sqrt(_dot(chord, chord))
    e1 = _scale(1.0 / length, chord)
    carried = tuple(_quat_mul(tuple(q[n, i] for i in range(4)), tuple(ref.q_offset[n, i] for i in range(4)))
                    for n in range(2))
    if ref.frame_hint == "transported_y":
        hint = _torsion_hint(e1, carried)
    else:  # Chrono's: the y axes of the carried rest frames, R(q) e_y (second columns), summed
        hint = _add(*(tuple(_quat_matrix(c)[i][1] for i in range(3)) for c in carried))
    e3 = _unit3(_cross(e1, hint))
    e2 = _cross(e3, e1)
    return _Frame(rows=tuple((e1[i], e2[i], e3[i]) for i in range(3)), length=length, carried=carried)


def floating_frame(x: Positions, q: Quaternions, ref: BeamReference):
    """Floating frame of the current configuration.

    **Returns:** ``(R_F, x_F, L, q_carried)``: the frame ``(3, 3)`` (columns e1, e2, e3, F to global), its origin
    (chord midpoint), the current chord length, and the element rest frames carried by the nodes ``(2, 4)``.
    """
    f = _frame(x, q, ref)
    R_F = jnp.stack([jnp.stack(row) for row in f.rows])
    q_carried = jnp.stack([jnp.stack(c) for c in f.carried])
    return R_F, 0.5 * (x[0] + x[1]), f.length, q_carried


def _local_rotation(frame_rows, q_carried) -> tuple:
    """``theta = log(R_F^T R(q_carried))`` (3-tuple, F axes).

    The quaternion of ``M = R_F^T R(q)`` is taken on the trace branch, unnormalized: ``(1 + tr M, M21 - M12,
    M02 - M20, M10 - M01) = 4 w (w, x, y, z)``, and ``quat_log`` only needs its direction. This is exact for every
    angle below pi (``1 + tr M = 4 cos^2(angle / 2)``) and avoids the frame's quaternion (Shepperd's branch
    selection); a beam's local rotations stay far below pi wherever its frame is defined.
    """
    M = _mtm(frame_rows, _quat_matrix(q_carried))
    q_rel = jnp.stack([1.0 + M[0][0] + M[1][1] + M[2][2], M[2][1] - M[1][2], M[0][2] - M[2][0], M[1][0] - M[0][1]])
    theta = rot.quat_log(q_rel)
    return (theta[0], theta[1], theta[2])


def _local_deformation(f: _Frame, ref: BeamReference) -> tuple:
    """``(axial elongation L - L0, theta_A, theta_B)``: the local deformations not identically zero.

    ``u_i = R_F^T (x_i - x_F) - u0_i``: e1 is the chord direction and e2, e3 are orthogonal to it, so the
    transverse components vanish identically and the axial ones are ``-+(L - L0) / 2``.
    """
    return f.length - ref.length, _local_rotation(f.rows, f.carried[0]), _local_rotation(f.rows, f.carried[1])


def local_deformation(x: Positions, q: Quaternions, ref: BeamReference) -> Vector12:
    """Local deformations ``d = (u_A, theta_A, u_B, theta_B)`` in floating-frame axes (12,)."""
    elongation, theta_a, theta_b = _local_deformation(_frame(x, q, ref), ref)
    half = 0.5 * elongation
    zero = jnp.zeros_like(half)
    return jnp.stack([-half, zero, zero, *theta_a, half, zero, zero, *theta_b])


def _basis(entries: dict) -> np.ndarray:
    b = np.zeros((12, 12))
    for (i, j), v in entries.items():
        b[i, j] = v
        b[j, i] = v
    return b


def _bending_basis(v, t, v2, t2, sign):
    """Hermite bending stiffness on dofs (v, t, v2, t2) split as ``EI/L^3 B3 + EI/L^2 B2 + EI/L B1``."""
    b3 = _basis({(v, v): 12.0, (v2, v2): 12.0, (v, v2): -12.0})
    b2 = _basis({(v, t): 6.0 * sign, (v, t2): 6.0 * sign, (t, v2): -6.0 * sign, (v2, t2): -6.0 * sign})
    b1 = _basis({(t, t): 4.0, (t2, t2): 4.0, (t, t2): 2.0})
    return b3, b2, b1


# Constant basis of the local stiffness: K = sum_k c_k B_k (cheaper under vmap/jacfwd than scattered sets).
_K_BASIS = np.stack(
    [
        _basis({(0, 0): 1.0, (6, 6): 1.0, (0, 6): -1.0}),  # EA / L
        _basis({(3, 3): 1.0, (9, 9): 1.0, (3, 9): -1.0}),  # GJ / L
        *_bending_basis(1, 5, 7, 11, +1.0),  # EIz / L^3, / L^2, / L   (deflection v along local y)
        *_bending_basis(2, 4, 8, 10, -1.0),  # EIy / L^3, / L^2, / L   (deflection w along local z)
    ]
)


def local_stiffness(ref: BeamReference, section: BeamSection) -> Matrix12:
    """Classical linear 12x12 Euler-Bernoulli stiffness in element axes (rest length ``L0``).

    Dof order per node ``(u_x, u_y, u_z, theta_x, theta_y, theta_z)``: axial ``EA/L``, torsion ``GJ/L``, bending
    with deflection along y uses ``E Iz``, along z uses ``E Iy`` (eq. 10 plus the axial and shear terms).
    """
    L = ref.length
    EIz = section.E * section.Iz
    EIy = section.E * section.Iy
    coeffs = jnp.stack(
        [
            section.E * section.A / L,
            section.G * section.J / L,
            EIz / L**3,
            EIz / L**2,
            EIz / L,
            EIy / L**3,
            EIy / L**2,
            EIy / L,
        ]
    )
    return jnp.tensordot(coeffs, jnp.asarray(_K_BASIS, dtype=coeffs.dtype), axes=1)


def strain_energy(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Float[Array, ""]:
    """Element strain energy ``0.5 d^T K_local d``."""
    d = local_deformation(x, q, ref)
    return 0.5 * d @ local_stiffness(ref, section) @ d


# ---- structured forms of eqs. (3)-(9) ---------------------------------------------------------------------
# The white paper writes the force and the tangent with dense 12x12 matrices; their structure makes most of that
# work zero: K_local has rank 6, R_alpha and H are block diagonal, P = I - S G is a rank-3 update with a sparse G.
# Below, a 12-vector is handled as four 3-blocks, P^T, H^T and R_alpha act on the rows of a (k, 12) array, and
# the 12x12 tangent is a sum of a few outer products of 12-vectors. Batched over 1e5 elements every 12x12
# intermediate would be a 115 MB array. tests/test_beam_structured.py compares them with the dense formulas.

# K_local = W^T diag(c) W (rank 6, rest length L0): axial, torsion, and per bending plane the symmetric and
# antisymmetric end-rotation modes (EI/L0 [[4, 2], [2, 4]] = 3 EI/L0 s s^T + EI/L0 a a^T on the end rotations
# relative to the chord, phi_i = theta_i + sign (v_A - v_B) / L0). W = _W_UNIT + _W_INV_L0 / L0.
_W_UNIT = np.zeros((6, 12))
_W_INV_L0 = np.zeros((6, 12))
_W_UNIT[0, [0, 6]] = -1.0, 1.0  # EA / L0:      u_B - u_A
_W_UNIT[1, [3, 9]] = -1.0, 1.0  # GJ / L0:      twist
_W_UNIT[2, [5, 11]] = 1.0, 1.0  # 3 EIz / L0:   theta_zA + theta_zB + 2 (v_A - v_B) / L0
_W_INV_L0[2, [1, 7]] = 2.0, -2.0
_W_UNIT[3, [5, 11]] = 1.0, -1.0  # EIz / L0:    theta_zA - theta_zB
_W_UNIT[4, [4, 10]] = 1.0, 1.0  # 3 EIy / L0:   theta_yA + theta_yB - 2 (w_A - w_B) / L0
_W_INV_L0[4, [2, 8]] = -2.0, 2.0
_W_UNIT[5, [4, 10]] = 1.0, -1.0  # EIy / L0:    theta_yA - theta_yB


def _modes(ref: BeamReference, section: BeamSection):
    """``(W (6, 12), c (6,))`` with ``K_local = W^T diag(c) W`` (:func:`local_stiffness`)."""
    L0 = ref.length
    dtype = L0.dtype
    W = jnp.asarray(_W_UNIT, dtype) + jnp.asarray(_W_INV_L0, dtype) / L0
    EIz = section.E * section.Iz
    EIy = section.E * section.Iy
    c = jnp.stack([section.E * section.A, section.G * section.J, 3.0 * EIz, EIz, 3.0 * EIy, EIy]) / L0
    return W, c


# Spin-fitter G of eq. (5) = _G_HALF + _G_INV_L / L (3 x 12), in floating-frame axes.
_G_HALF = np.zeros((3, 12))
_G_HALF[0, 3] = _G_HALF[0, 9] = 0.5
_G_INV_L = np.zeros((3, 12))
_G_INV_L[1, 2], _G_INV_L[1, 8] = 1.0, -1.0
_G_INV_L[2, 1], _G_INV_L[2, 7] = -1.0, 1.0


def _apply(R: Float[Array, "3 3"], v: Float[Array, "k 3"]) -> Float[Array, "k 3"]:
    """``R v`` for each row ``v``, written out: under ``vmap`` XLA's batched dot and its reductions over axes of
    size 3 are several times slower than these elementwise products."""
    return jnp.stack([R[i, 0] * v[:, 0] + R[i, 1] * v[:, 1] + R[i, 2] * v[:, 2] for i in range(3)], axis=-1)


def _blocks(y: Float[Array, "k 12"]):
    return y[:, 0:3], y[:, 3:6], y[:, 6:9], y[:, 9:12]


class _Kinematics(eqx.Module):
    """Floating-frame data of one element: frame, length, local deformations, ``R_i^T R_F``, ``Lambda(theta_i)``."""

    frame: Float[Array, "3 3"]
    length: Float[Array, ""]
    d: Vector12
    rot_a: Float[Array, "3 3"]  # R_A^T R_F
    rot_b: Float[Array, "3 3"]  # R_B^T R_F
    lam_a: Float[Array, "3 3"]  # Lambda(theta_A)
    lam_b: Float[Array, "3 3"]

    def p_transpose(self, y: Float[Array, "k 12"]) -> Float[Array, "k 12"]:
        """``P^T y = y - G^T (S^T y)`` for each row (eqs. 4-5, current length ``L``), without forming ``P``."""
        a, b, c, d = _blocks(y)
        L = self.length
        # s = S^T y = x_A x (a - c) + b + d with x_A = (-L/2, 0, 0)
        s0 = b[:, 0] + d[:, 0]
        s1 = 0.5 * L * (a[:, 2] - c[:, 2]) + b[:, 1] + d[:, 1]
        s2 = -0.5 * L * (a[:, 1] - c[:, 1]) + b[:, 2] + d[:, 2]
        # G^T s: translational blocks +-(0, -s2, s1) / L, rotational blocks (s0 / 2, 0, 0)
        zero = jnp.zeros_like(s0)
        g_t = jnp.stack([zero, -s2 / L, s1 / L], axis=-1)
        g_r = jnp.stack([0.5 * s0, zero, zero], axis=-1)
        return jnp.concatenate([a - g_t, b - g_r, c + g_t, d - g_r], axis=-1)

    def h_transpose(self, y: Float[Array, "k 12"]) -> Float[Array, "k 12"]:
        """``H^T y`` for each row (eq. 3): ``Lambda^T`` on the rotational blocks."""
        a, b, c, d = _blocks(y)
        return jnp.concatenate([a, _apply(self.lam_a.T, b), c, _apply(self.lam_b.T, d)], axis=-1)

    def rotate(self, y: Float[Array, "k 12"]) -> Float[Array, "k 12"]:
        """``R_alpha y`` for each row (eq. 6): F to global axes for the forces, F to node axes for the moments."""
        a, b, c, d = _blocks(y)
        F = self.frame
        return jnp.concatenate([_apply(F, a), _apply(self.rot_a, b), _apply(F, c), _apply(self.rot_b, d)], axis=-1)

    def g(self) -> Float[Array, "3 12"]:
        """``G`` of eq. (5) at the current length."""
        dtype = self.length.dtype
        return jnp.asarray(_G_HALF, dtype) + jnp.asarray(_G_INV_L, dtype) / self.length


def _kinematics(x: Positions, q: Quaternions, ref: BeamReference) -> _Kinematics:
    f = _frame(x, q, ref)
    elongation, theta_a, theta_b = _local_deformation(f, ref)
    half = 0.5 * elongation
    zero = jnp.zeros_like(half)
    d = jnp.stack([-half, zero, zero, *theta_a, half, zero, zero, *theta_b])
    node_a = _quat_matrix(tuple(q[0, i] for i in range(4)))
    node_b = _quat_matrix(tuple(q[1, i] for i in range(4)))
    lam = jax.vmap(rot.Lambda)(jnp.stack([jnp.stack(theta_a), jnp.stack(theta_b)]))
    return _Kinematics(frame=_matrix(f.rows), length=f.length, d=d, rot_a=_matrix(_mtm(node_a, f.rows)),
                       rot_b=_matrix(_mtm(node_b, f.rows)), lam_a=lam[0], lam_b=lam[1])


def _matrix(rows) -> Float[Array, "3 3"]:
    return jnp.stack([jnp.stack(row) for row in rows])


def _force_terms(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection):
    """Kinematics, modes ``W``, ``c``, local force ``f_l = K_local d`` (12,) and ``p = P^T H^T f_l`` (12,)."""
    k = _kinematics(x, q, ref)
    W, c = _modes(ref, section)
    # K_local d = W^T (c * W d), with W's constant parts as matrices: under vmap these are plain GEMMs
    dtype = k.d.dtype
    w_unit, w_inv = jnp.asarray(_W_UNIT, dtype), jnp.asarray(_W_INV_L0, dtype)
    strain = w_unit @ k.d + (w_inv @ k.d) / ref.length
    stress = c * strain
    f_local = stress @ w_unit + (stress @ w_inv) / ref.length
    p = k.p_transpose(k.h_transpose(f_local[None, :]))[0]
    return k, W, c, f_local, p


def internal_force(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Vector12:
    """Internal force of eq. (7), ``R_alpha P^T H^T K_local d`` (12,): global forces, node-frame moments."""
    k, _, _, _, p = _force_terms(x, q, ref, section)
    return k.rotate(p[None, :])[0]


def end_forces(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection
) -> tuple[Vector12, Float[Array, "3 3"]]:
    """Element end forces ``p = P^T H^T K_local d`` (12,) and the floating frame ``R_F`` (3, 3, columns e1 e2 e3).

    ``p = (F_A, M_A, F_B, M_B)``: the forces and moments (N, N m) that the two nodes exert on the element, in
    floating-frame axes; :func:`internal_force` is ``R_alpha p``. They are in equilibrium in the current
    configuration (``F_A + F_B = 0``, ``M_A + M_B + L e1 x F_B = 0``); zero under any rigid motion.
    """
    k, _, _, _, p = _force_terms(x, q, ref, section)
    return p, k.frame


def _dLambdaT_m(theta: Float[Array, "3"], m: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Closed-form ``d(Lambda(theta)^T m) / d theta`` (3, 3).

    ``Lambda^T m = m + 0.5 theta x m + zeta (theta (theta.m) - (theta.theta) m)`` with ``zeta = zeta(theta.theta)``.
    """
    t2 = jnp.dot(theta, theta)
    z = rot.zeta(t2)
    dz = rot.dzeta_dt2(t2)
    tm = jnp.dot(theta, m)
    w = theta * tm - t2 * m
    eye3 = jnp.eye(3, dtype=theta.dtype)
    return -0.5 * rot.skew(m) + 2.0 * dz * jnp.outer(w, theta) + z * (jnp.outer(theta, m) + tm * eye3 - 2.0 * jnp.outer(m, theta))


def _skew_rows(p: Vector12, mask: tuple[bool, bool, bool, bool]) -> Float[Array, "3 12"]:
    """Rows of ``F^T`` for ``F = [skew(p_1); ...; skew(p_4)]`` (12, 3), blocks left out where ``mask`` is False."""
    parts = p.reshape(4, 3)
    return jnp.concatenate([rot.skew(v).T if keep else jnp.zeros((3, 3), p.dtype) for v, keep in zip(parts, mask)],
                           axis=1)


def _outer_sum(left: Float[Array, "k 12"], right: Float[Array, "k 12"]) -> Matrix12:
    """``sum_j left_j right_j^T`` (12, 12), unrolled over j: one fused elementwise loop under ``vmap``."""
    out = left[0][:, None] * right[0][None, :]
    for j in range(1, left.shape[0]):
        out = out + left[j][:, None] * right[j][None, :]
    return out


def _blockdiag(blocks):
    n = len(blocks)
    rows = []
    for i, b in enumerate(blocks):
        z = jnp.zeros_like(b)
        rows.append(jnp.concatenate([b if j == i else z for j in range(n)], axis=1))
    return jnp.concatenate(rows, axis=0)


def crf_tangent(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection, geometric_H: bool = False
) -> Matrix12:
    """Hand-derived CRF tangent of eq. (9) (12, 12): the second output of :func:`crf_force_and_tangent`."""
    return crf_force_and_tangent(x, q, ref, section, geometric_H)[1]


def crf_force_and_tangent(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection, geometric_H: bool = False
) -> tuple[Vector12, Matrix12]:
    """Internal force of eq. (7) (12,) and the hand-derived CRF tangent of eq. (9) in the dofs ``(dx, dphi node frame)`` (12, 12).

    ``K = R_alpha (K_GM - K_GR - K_GP [+ K_GH] + K_GN) R_alpha^T`` with ``K_GM = P^T H^T K_local H P``,
    ``K_GR = F_nm G``, ``K_GP = G^T F_n^T P``, ``K_GH = P^T L_H P`` (only when ``geometric_H``). ``K_GN =
    blockdiag(0, skew(m_A), 0, skew(m_B))`` is not in the white paper: it is the derivative of ``R_i^T`` in
    ``R_alpha``, which appears because moments are expressed in the (moving) node frames, as in Chrono.
    ``(n_A, m_A, n_B, m_B) = P^T H^T K_local d``.

    Evaluated as a sum of outer products: with ``u_k = R_alpha P^T H^T w_k`` (``K_local = W^T diag(c) W``),
    ``g_i = R_alpha G^T e_i``, ``a_i = R_alpha F_nm e_i`` and ``b_i = R_alpha P^T F_n e_i``,
    ``K = sum_k c_k u_k u_k^T - sum_i (a_i g_i^T + g_i b_i^T) + blockdiag(0, skew(f_mA), 0, skew(f_mB))``, the last
    being ``R_alpha K_GN R_alpha^T`` with ``f_m`` the node-frame moments of the force.
    """
    k, W, c, f_local, p = _force_terms(x, q, ref, section)
    U = k.rotate(k.p_transpose(k.h_transpose(W)))  # (6, 12)
    g = k.rotate(k.g())  # (3, 12)
    a = k.rotate(_skew_rows(p, (True, True, True, True)))
    b = k.rotate(k.p_transpose(_skew_rows(p, (True, False, True, False))))
    left = [c[:, None] * U, -a, -g]
    right = [U, g, b]
    if geometric_H:
        # K_GH = R_alpha P^T L_H P R_alpha^T = sum_j Y_j X_j Y_j^T over the nodes, Y_j = R_alpha P^T E_j (E_j
        # selects node j's rotational block), X_j = d(Lambda_j^T m_j)/d theta_j Lambda_j
        m_local = f_local.reshape(4, 3)
        eye = jnp.eye(3, dtype=p.dtype)
        zero = jnp.zeros((3, 3), p.dtype)
        for j, theta, lam in ((1, k.d[3:6], k.lam_a), (3, k.d[9:12], k.lam_b)):
            Y = k.rotate(k.p_transpose(jnp.concatenate([eye if i == j else zero for i in range(4)], axis=1)))
            X = _dLambdaT_m(theta, m_local[j]) @ lam
            left.append(X.T @ Y)
            right.append(Y)
    K = _outer_sum(jnp.concatenate(left), jnp.concatenate(right))
    f = k.rotate(p[None, :])[0]
    z3 = jnp.zeros((3, 3), p.dtype)
    return f, K + _blockdiag([z3, rot.skew(f[3:6]), z3, rot.skew(f[9:12])])


def exact_force_and_tangent(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection
) -> tuple[Vector12, Matrix12]:
    """Internal force of eq. (7) (12,) and its exact derivative in the increments ``(dx, dphi node frame)`` (12, 12),
    by the chain rule through the floating-frame quantities: the same matrix as :func:`autodiff_tangent` (to
    round-off) at a fraction of its cost.

    ``f = R_alpha p`` with ``p = P^T H^T K_local d`` a function of ``l = (L, theta_A, theta_B)`` only (7 scalars:
    ``P`` depends on the current length, ``H`` on the local rotations). So ``delta f = R_alpha (dp/dl)(dl/du) delta
    u`` plus the rotation of ``R_alpha``: ``delta(R_F v) = -R_F [v]x Gamma delta u`` (``Gamma`` =
    :func:`frame_spin_jacobian`) on every block, and ``+[f_m]x dphi_n`` on the moments (node axes). ``dp/dl`` in
    closed form: ``P^T H^T K_local`` on the axial and rotational columns, ``d(Lambda^T m)/d theta``
    (:func:`_dLambdaT_m`) on the moment blocks, and the current length in ``P``'s spin fitter; ``dl/du``:
    ``delta L = e1 . (dx_B - dx_A)``, ``delta theta_n = Lambda(theta_n) (R_F^T R_n dphi_n - Gamma delta u)``.
    Evaluated as :func:`crf_force_and_tangent`, a sum of 10 outer products of 12-vectors plus the node-moment blocks
    (written with matrix products, XLA:CPU recomputed the shared work for every entry: 7-9 us per element).
    """
    k, W, c, f_local, p = _force_terms(x, q, ref, section)
    dtype = p.dtype
    L = k.length
    # dp/dl, one row per direction (L, theta_A, theta_B): d(H^T f_l)/dl rows, then P^T, plus the length in P^T
    # rows of K_local = W^T diag(c) W: its axial combination (u_B - u_A) / 2 and the six rotation rows, as sums
    # over the 6 modes (elementwise under vmap)
    coef = c[:, None] * jnp.concatenate([0.5 * (W[:, 6:7] - W[:, 0:1]), W[:, 3:6], W[:, 9:12]], axis=1)  # (6, 7)
    cols = sum(coef[m][:, None] * W[m][None, :] for m in range(6))  # (7, 12)
    zero3 = jnp.zeros((3, 3), dtype)
    zero_row = jnp.zeros((1, 3), dtype)
    zero73 = jnp.zeros((7, 3), dtype)
    z = jnp.zeros((3,), dtype)
    # d(Lambda_n^T m_n)/d theta_n at fixed m_n, on the moment blocks of H^T f_l
    extra_a = jnp.concatenate([zero_row, _dLambdaT_m(k.d[3:6], f_local[3:6]).T, zero3])
    extra_b = jnp.concatenate([zero_row, zero3, _dLambdaT_m(k.d[9:12], f_local[9:12]).T])
    dp_rows = k.p_transpose(k.h_transpose(cols) + jnp.concatenate([zero73, extra_a, zero73, extra_b], axis=1))
    h = k.h_transpose(f_local[None, :])[0]
    # P^T y = y - G^T S^T y with G^T's translational part (0, -s2, s1) / L: its derivative in L
    dg = jnp.stack([jnp.zeros_like(L), (h[5] + h[11]) / L**2, -(h[4] + h[10]) / L**2])
    dp_rows = dp_rows + jnp.concatenate([jnp.concatenate([-dg, z, dg, z])[None], jnp.zeros((6, 12), dtype)])
    # dl/du rows (7, 12)
    gamma = frame_spin_jacobian(x, q, ref)  # (3, 12)
    e1 = k.frame[:, 0]
    dlength = jnp.concatenate([-e1, z, e1, z])

    def dtheta(lam, to_node, n):
        # Lambda (R_F^T R_n E_n - Gamma): rows of the spin part, written out (3 x 3 times 3 x 12)
        spin = jnp.concatenate([zero3, to_node.T, zero3, zero3] if n == 0 else [zero3, zero3, zero3, to_node.T],
                               axis=1) - gamma
        return jnp.stack([lam[i, 0] * spin[0] + lam[i, 1] * spin[1] + lam[i, 2] * spin[2] for i in range(3)])

    dl_du = jnp.concatenate([dlength[None], dtheta(k.lam_a, k.rot_a, 0), dtheta(k.lam_b, k.rot_b, 1)])
    U = k.rotate(dp_rows)  # (7, 12): R_alpha dp/dl_j
    a = k.rotate(_skew_rows(p, (True, True, True, True)))  # (3, 12): R_alpha [p]x e_r
    K = _outer_sum(jnp.concatenate([U, -a]), jnp.concatenate([dl_du, gamma]))
    f = k.rotate(p[None, :])[0]
    return f, K + _blockdiag([zero3, rot.skew(f[3:6]), zero3, rot.skew(f[9:12])])


def symmetric_crf_tangent(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Matrix12:
    """Symmetrized CRF tangent (12, 12): the second output of :func:`symmetric_crf_force_and_tangent`."""
    return symmetric_crf_force_and_tangent(x, q, ref, section)[1]


def symmetric_crf_force_and_tangent(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection
) -> tuple[Vector12, Matrix12]:
    """Internal force of eq. (7) (12,) and the symmetrized CRF tangent (white paper, after eq. 9), made exactly symmetric.

    ``K = R_alpha (K_GM - F_sy G - G^T F_sy^T P) R_alpha^T`` with ``F_sy = (F_nm + F_n) / 2``; the bracket is then
    replaced by its symmetric part (the paper's form is symmetric only up to O(force * strain) terms), so a
    symmetric linear solver may be used. Evaluated as :func:`crf_tangent`:
    ``K = sum_k c_k u_k u_k^T - sym(sum_i (a_i + b_i) g_i^T)`` with ``a_i``, ``b_i`` built on ``F_sy``.
    """
    k, W, c, _, p = _force_terms(x, q, ref, section)
    U = k.rotate(k.p_transpose(k.h_transpose(W)))
    g = k.rotate(k.g())
    F_sy_rows = _skew_rows(p * jnp.repeat(jnp.asarray([1.0, 0.5, 1.0, 0.5], p.dtype), 3), (True, True, True, True))
    s = k.rotate(F_sy_rows) + k.rotate(k.p_transpose(F_sy_rows))  # a_i + b_i
    K = _outer_sum(jnp.concatenate([c[:, None] * U, -s]), jnp.concatenate([U, g]))
    # exactly symmetric: the material part already is; the symmetric part of the rest is taken here
    return k.rotate(p[None, :])[0], 0.5 * (K + K.T)


def autodiff_tangent(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Matrix12:
    """``jax.jacfwd`` of :func:`internal_force` with respect to the increments ``(dx, dphi)`` at zero (12, 12)."""
    return autodiff_force_and_tangent(x, q, ref, section)[1]


def _matrix_form_force(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Vector12:
    """:func:`internal_force` written with 3-vectors and dense 12x12 products (the white paper's form).

    The same function (to rounding) and 3x slower to evaluate than the structured form, but ``jax.jacfwd`` of
    it is 2x faster and compiles in half the time: vmapped over 1e5 elements 6.4 s vs 12.8 s per evaluation,
    5.5 s vs 10.5 s to compile (``jax.jit(jax.vmap(...))`` on the bent comb of ``benchmarks/statics_scaling.py``,
    2 cores, 2026-12-13): the hundreds of scalar intermediates of the structured form each become an ``(e, 12)``
    array under it."""
    chord = x[1] - x[0]
    length = jnp.linalg.norm(chord)
    e1 = chord / length
    q_carried = jax.vmap(rot.quat_mul)(q, ref.q_offset)
    if ref.frame_hint == "transported_y":
        hint = jnp.stack(_torsion_hint(tuple(e1[i] for i in range(3)),
                                       tuple(tuple(q_carried[n, i] for i in range(4)) for n in range(2))))
    else:
        e_y = jnp.zeros_like(chord).at[1].set(1.0)
        y_nodes = jax.vmap(rot.quat_rotate, in_axes=(0, None))(q_carried, e_y)
        hint = y_nodes[0] + y_nodes[1]
    e3 = jnp.cross(e1, hint)
    n2 = jnp.dot(e3, e3)
    e3 = e3 / jnp.sqrt(jnp.where(n2 > 0.0, n2, jnp.ones_like(n2)))
    frame = jnp.stack([e1, jnp.cross(e3, e1), e3], axis=1)
    q_frame_conj = rot.quat_conj(rot.matrix_to_quat(frame))
    theta = jax.vmap(lambda qc: rot.quat_log(rot.quat_mul(q_frame_conj, qc)))(q_carried)
    half = 0.5 * (length - ref.length)
    zero = jnp.zeros_like(half)
    d = jnp.concatenate([jnp.stack([-half, zero, zero]), theta[0], jnp.stack([half, zero, zero]), theta[1]])
    dtype = frame.dtype
    G = jnp.asarray(_G_HALF, dtype) + jnp.asarray(_G_INV_L, dtype) / length
    eye3 = jnp.eye(3, dtype=dtype)
    x_a = jnp.stack([-0.5 * length, jnp.zeros_like(length), jnp.zeros_like(length)])
    S = jnp.concatenate([-rot.skew(x_a), eye3, rot.skew(x_a), eye3], axis=0)  # x_B = -x_A
    P = jnp.eye(12, dtype=dtype) - S @ G
    lam = jax.vmap(rot.Lambda)(theta)
    H = _blockdiag([eye3, lam[0], eye3, lam[1]])
    node_rotations = jax.vmap(rot.quat_to_matrix)(q)
    R_alpha = _blockdiag([frame, node_rotations[0].T @ frame, frame, node_rotations[1].T @ frame])
    return R_alpha @ (P.T @ (H.T @ (local_stiffness(ref, section) @ d)))


def autodiff_force_and_tangent(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection
) -> tuple[Vector12, Matrix12]:
    """Internal force (12,) and its ``jax.jacfwd`` in the increments ``(dx, dphi)`` at zero (12, 12), the force
    computed once (as the primal of the forward-mode derivative), both through :func:`_matrix_form_force`."""

    def force(du):
        f = _matrix_form_force(*apply_increment(x, q, du), ref, section)
        return f, f

    K, f = jax.jacfwd(force, has_aux=True)(jnp.zeros(12, dtype=x.dtype))
    return f, K


def energy_gradient(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Vector12:
    """``jax.grad`` of :func:`strain_energy` with respect to the increments at zero (12,).

    Equal to the eq. (7) force at unstrained states; elsewhere they differ because eq. (5)'s ``G`` is the exact
    spin of the floating frame only to first order.
    """

    def energy(du):
        return strain_energy(*apply_increment(x, q, du), ref, section)

    return jax.grad(energy)(jnp.zeros(12, dtype=x.dtype))


# ----------------------------------------------------------------------------------------------------------------
# linear (non-corotated) kinematics: ``Scene.build(kinematics="linear")``


def rest_rotations(q: Quaternions, q0: Quaternions) -> Float[Array, "2 3"]:
    """Rotation vectors of the nodes from their rest orientations, ``theta_i = log(q_i0^* q_i)`` (2, 3), in the
    node's REST axes (so ``q_i = q_i0 exp(theta_i)``, the convention of :func:`apply_increment`), the shortest
    ones (``|theta_i| <= pi``) [rad]."""
    return jax.vmap(lambda qi, qi0: rot.quat_log(rot.quat_mul(rot.quat_conj(qi0), qi)))(q, q0)


def _linear_modes(q0: Quaternions, ref: BeamReference, section: BeamSection):
    """``(U (6, 12), c (6,))`` with ``K_global = U^T diag(c) U``: ``U = W T0``, ``W``, ``c`` of :func:`_modes` and
    ``T0 = blockdiag(R_E0^T, R_offA^T, R_E0^T, R_offB^T)`` taking ``(dx_A, theta_A, dx_B, theta_B)`` (world
    translations, rotations in the node rest axes) to element rest axes; ``R_E0 = R(q_A0 q_offA)``,
    ``R_offi = R(q_offset[i])``."""
    W, c = _modes(ref, section)
    off = jax.vmap(rot.quat_to_matrix)(ref.q_offset)
    R_e0 = rot.quat_to_matrix(rot.quat_mul(q0[0], ref.q_offset[0]))
    # (W T0)[:, block k] = W[:, block k] R_k^T
    blocks = jnp.stack([R_e0, off[0], R_e0, off[1]])
    U = jnp.einsum("rkj,kij->rki", W.reshape(6, 4, 3), blocks).reshape(6, 12)
    return U, c


def linear_stiffness(q0: Quaternions, ref: BeamReference, section: BeamSection) -> Matrix12:
    """Constant stiffness of the linear element, ``K_global = T0^T K_local T0`` (12, 12), in the dofs of the CR
    element ``(dx_A, dphi_A, dx_B, dphi_B)`` (world translations, node-frame rotations) at the rest state, where it
    equals the CR tangent. ``q0`` (2, 4) rest node quaternions; ``K_local`` = :func:`local_stiffness`, ``T0`` the
    rest rotations of :func:`_linear_modes`."""
    U, c = _linear_modes(q0, ref, section)
    return U.T @ (c[:, None] * U)


def _linear_displacement(x: Positions, q: Quaternions, x0: Positions, q0: Quaternions) -> Vector12:
    """``delta = (x_A - x_A0, theta_A, x_B - x_B0, theta_B)`` (12,) with ``theta_i`` of :func:`rest_rotations`."""
    theta = rest_rotations(q, q0)
    u = x - x0
    return jnp.concatenate([u[0], theta[0], u[1], theta[1]])


def linear_internal_force(
    x: Positions, q: Quaternions, x0: Positions, q0: Quaternions, ref: BeamReference, section: BeamSection
) -> Vector12:
    """Internal force of the linear (small-rotation) element, ``K_global delta`` (12,): world forces and moments
    in the node rest axes, element dof order.

    ``delta`` = (displacements from the rest positions ``x0`` (2, 3), rotation vectors from the rest quaternions
    ``q0`` (2, 4), :func:`rest_rotations`); ``K_global`` = :func:`linear_stiffness`. Exact Euler-Bernoulli theory
    for small rotations; a rigid rotation by an angle ``a`` is not force-free (the chord rotates by ``sin a``, the
    nodes by ``a``): its force is of order ``a^2``. Equal to the CR :func:`internal_force` to first order at rest.
    """
    U, c = _linear_modes(q0, ref, section)
    return (c * (U @ _linear_displacement(x, q, x0, q0))) @ U


def linear_end_forces(
    x: Positions, q: Quaternions, x0: Positions, q0: Quaternions, ref: BeamReference, section: BeamSection
) -> tuple[Vector12, Float[Array, "3 3"]]:
    """End forces of the linear element ``K_local T0 delta`` (12,) in the element's rest axes, and those axes
    ``R_E0`` (3, 3, columns e1 e2 e3): the small-rotation counterpart of :func:`end_forces` (``T0``, ``delta`` of
    :func:`_linear_modes` and :func:`_linear_displacement`)."""
    U, c = _linear_modes(q0, ref, section)
    W, _ = _modes(ref, section)
    f_local = (c * (U @ _linear_displacement(x, q, x0, q0))) @ W
    return f_local, rot.quat_to_matrix(rot.quat_mul(q0[0], ref.q_offset[0]))


def linear_strain_energy(
    x: Positions, q: Quaternions, x0: Positions, q0: Quaternions, ref: BeamReference, section: BeamSection
) -> Float[Array, ""]:
    """Strain energy of the linear element, ``0.5 delta^T K_global delta`` (scalar)."""
    U, c = _linear_modes(q0, ref, section)
    strain = U @ _linear_displacement(x, q, x0, q0)
    return 0.5 * jnp.sum(c * strain * strain)


def linear_force_and_tangent(
    x: Positions,
    q: Quaternions,
    x0: Positions,
    q0: Quaternions,
    ref: BeamReference,
    section: BeamSection,
    exact: bool = True,
) -> tuple[Vector12, Matrix12]:
    """Force of :func:`linear_internal_force` (12,) and its tangent in ``(dx, dphi)`` (12, 12).

    ``exact=True``: ``d f / d(dx, dphi) = K_global B`` with ``B = blockdiag(I, Lambda(theta_A)^T, I,
    Lambda(theta_B)^T)``, the derivative of the rotation vectors with respect to node-frame (right) increments,
    ``log(exp(theta) exp(dphi)) = theta + Lambda(theta)^T dphi + O(dphi^2)`` (:func:`corojax.rotations.Lambda`):
    non-symmetric away from rest, equal to ``jax.jacfwd`` of the force. ``exact=False``: the constant symmetric
    ``K_global`` (:func:`linear_stiffness`; a modified Newton whose contraction rate is of order ``|theta| / 2``).
    Both are ``K_global`` at rest.
    """
    U, c = _linear_modes(q0, ref, section)
    delta = _linear_displacement(x, q, x0, q0)
    f = (c * (U @ delta)) @ U
    if exact:
        lam = jax.vmap(rot.Lambda)(jnp.stack([delta[3:6], delta[9:12]]))  # the rotation vectors theta_A, theta_B
        blocks = U.reshape(6, 4, 3)
        right = jnp.stack([blocks[:, 0], blocks[:, 1] @ lam[0].T, blocks[:, 2], blocks[:, 3] @ lam[1].T], axis=1)
        return f, U.T @ (c[:, None] * right.reshape(6, 12))
    return f, U.T @ (c[:, None] * U)


def linear_autodiff_force_and_tangent(
    x: Positions, q: Quaternions, x0: Positions, q0: Quaternions, ref: BeamReference, section: BeamSection
) -> tuple[Vector12, Matrix12]:
    """Force of :func:`linear_internal_force` (12,) and its ``jax.jacfwd`` in the increments ``(dx, dphi)`` at zero
    (12, 12)."""

    def force(du):
        f = linear_internal_force(*apply_increment(x, q, du), x0, q0, ref, section)
        return f, f

    K, f = jax.jacfwd(force, has_aux=True)(jnp.zeros(12, dtype=x.dtype))
    return f, K


def linear_stiffness_damping_force(
    v: Float[Array, "2 3"], w: Float[Array, "2 3"], q0: Quaternions, ref: BeamReference, section: BeamSection, c_K
) -> Vector12:
    """Stiffness-proportional Rayleigh damping of the linear element, ``c_K K_global r`` (12,) with
    ``r = (v_A, w_A, v_B, w_B)`` (world velocities, node-axis angular velocities): the linear counterpart of
    :func:`stiffness_damping_force` (equal to it at rest; dissipated power ``c_K r^T K_global r >= 0``)."""
    U, c = _linear_modes(q0, ref, section)
    rates = jnp.concatenate([v[0], w[0], v[1], w[1]])
    return c_K * ((c * (U @ rates)) @ U)


# ----------------------------------------------------------------------------------------------------------------
# inertia (element axes; the dynamics issue maps them to node frames)


def _hermite_mass_basis(v, t, v2, t2, sign):
    """``rho A L / 420`` Hermite translational mass and ``rho I / (30 L)`` rotary-inertia patterns on (v, t, v2, t2)."""
    s = sign
    trans = {(v, v): (156.0, 0), (v2, v2): (156.0, 0), (v, v2): (54.0, 0), (v, t): (22.0 * s, 1), (v, t2): (-13.0 * s, 1),
             (t, v2): (13.0 * s, 1), (v2, t2): (-22.0 * s, 1), (t, t): (4.0, 2), (t2, t2): (4.0, 2), (t, t2): (-3.0, 2)}
    rot_ = {(v, v): (36.0, 0), (v2, v2): (36.0, 0), (v, v2): (-36.0, 0), (v, t): (3.0 * s, 1), (v, t2): (3.0 * s, 1),
            (t, v2): (-3.0 * s, 1), (v2, t2): (-3.0 * s, 1), (t, t): (4.0, 2), (t2, t2): (4.0, 2), (t, t2): (-1.0, 2)}

    def split(entries):
        # returns the parts multiplying L^0, L^1, L^2
        return [_basis({k: val for k, (val, p) in entries.items() if p == power}) for power in range(3)]

    return split(trans), split(rot_)


_MY_T, _MY_R = _hermite_mass_basis(1, 5, 7, 11, +1.0)  # deflection v along local y, rotation theta_z
_MZ_T, _MZ_R = _hermite_mass_basis(2, 4, 8, 10, -1.0)  # deflection w along local z, rotation theta_y
_M_AXIAL = _basis({(0, 0): 2.0, (6, 6): 2.0, (0, 6): 1.0})
_M_TORSION = _basis({(3, 3): 2.0, (9, 9): 2.0, (3, 9): 1.0})


def consistent_mass(ref: BeamReference, section: BeamSection) -> Matrix12:
    """Consistent 12x12 mass in element axes (rest length ``L``), same dof order as :func:`local_stiffness`.

    Axial and torsion: linear shape functions (``rho A L / 6 [2 1; 1 2]``, ``rho (Iy + Iz) L / 6 [2 1; 1 2]``);
    bending: cubic Hermite translational mass ``rho A L / 420 [...]`` plus the section's rotary inertia
    ``rho I / (30 L) [...]`` (Rayleigh beam: ``I = Iz`` for deflection along y, ``Iy`` along z). No artificial
    factors. ``rho A`` and ``rho (Iy + Iz)``, ``rho Iy``, ``rho Iz`` are the section's
    :attr:`~corojax.BeamSection.mass_per_length` and :attr:`~corojax.BeamSection.rotary_inertia` (given apart from
    the geometry, or density times it).
    """
    L = ref.length
    mA = section.mass_per_length
    Ix, Iy, Iz = section.rotary_inertia
    dtype = jnp.result_type(L, mA)

    def c(b):
        return jnp.asarray(b, dtype)

    M = mA * L / 6.0 * c(_M_AXIAL) + Ix * L / 6.0 * c(_M_TORSION)
    for trans, rotary, inertia in ((_MY_T, _MY_R, Iz), (_MZ_T, _MZ_R, Iy)):
        M = M + mA * L / 420.0 * (c(trans[0]) + L * c(trans[1]) + L**2 * c(trans[2]))
        M = M + inertia / (30.0 * L) * (c(rotary[0]) + L * c(rotary[1]) + L**2 * c(rotary[2]))
    return M


def lumped_mass(ref: BeamReference, section: BeamSection) -> Float[Array, "12"]:
    """Diagonal lumped mass in element axes (12,): half the element at each node.

    Translations ``rho A L / 2``; rotations ``rho (Iy + Iz) L / 2`` about the axis, ``rho Iy L / 2`` about y and
    ``rho Iz L / 2`` about z (the section's own rotary inertia; Chrono's artificial 1/500 factor is not used);
    ``rho A`` and ``rho I`` as in :func:`consistent_mass`.
    """
    half = 0.5 * ref.length
    Ix, Iy, Iz = section.rotary_inertia
    node = jnp.stack([half * section.mass_per_length] * 3 + [half * Ix, half * Iy, half * Iz])
    return jnp.concatenate([node, node])


def velocity_blocks(x: Positions, q: Quaternions, ref: BeamReference) -> Float[Array, "4 3 3"]:
    """Rotations taking the nodal rates ``(v_A, w_A, v_B, w_B)`` (world velocities, node-axis angular
    velocities) to floating-frame axes: ``(R_F^T, R_F^T R_A, R_F^T, R_F^T R_B)`` (4, 3, 3)."""
    frame = floating_frame(x, q, ref)[0]
    node_rotations = jax.vmap(rot.quat_to_matrix)(q)
    to_local = jnp.einsum("ji,njk->nik", frame, node_rotations)  # R_F^T R_i
    return jnp.stack([frame.T, to_local[0], frame.T, to_local[1]])


def frame_spin_jacobian(x: Positions, q: Quaternions, ref: BeamReference) -> Float[Array, "3 12"]:
    """``Gamma`` (3, 12): the spin of the floating frame, ``delta theta_F = Gamma delta u`` (F axes,
    ``delta R_F = R_F [delta theta_F]x``), for increments ``delta u = (dx_A, dphi_A, dx_B, dphi_B)``; exact for the
    frame of :func:`floating_frame` at any state (at an unstrained state it is ``G`` of eq. (5)).

    With the chord ``c = x_B - x_A`` (length ``L``) and ``ybar = sum_n R_n y'_n`` (``y'_n`` the element's rest y axis
    in node n's axes): bending spins ``(-e3, e2) . delta c / L`` about ``e2``, ``e3``; twist
    ``(delta ybar . e3 - (ybar . e1)(e3 . delta c) / L) / (ybar . e2)`` with ``delta ybar . e3 =
    sum_n dphi_n . (y'_n x R_n^T e3)``.
    """
    if ref.frame_hint == "transported_y":
        return _frame_spin_jacobian_transported(x, q, ref)
    f = _frame(x, q, ref)
    R_F = _matrix(f.rows)
    e1, e2, e3 = R_F[:, 0], R_F[:, 1], R_F[:, 2]
    L = f.length
    R_n = jax.vmap(rot.quat_to_matrix)(q)
    y_n = jax.vmap(rot.quat_to_matrix)(ref.q_offset)[:, :, 1]  # rest y axis of the element in node axes
    ybar = jnp.einsum("nij,nj->i", R_n, y_n)
    ye1, ye2 = ybar @ e1, ybar @ e2
    twist_x = (ye1 / (L * ye2)) * e3
    twist_phi = jnp.cross(y_n, jnp.einsum("nji,j->ni", R_n, e3)) / ye2  # (2, 3)
    zero = jnp.zeros_like(e1)
    row0 = jnp.concatenate([twist_x, twist_phi[0], -twist_x, twist_phi[1]])
    row1 = jnp.concatenate([e3 / L, zero, -e3 / L, zero])
    row2 = jnp.concatenate([-e2 / L, zero, e2 / L, zero])
    return jnp.stack([row0, row1, row2])


def _frame_spin_jacobian_transported(x: Positions, q: Quaternions, ref: BeamReference) -> Float[Array, "3 12"]:
    """:func:`frame_spin_jacobian` (3, 12) for ``frame_hint="transported_y"``, exact for its frame at any state.

    With the chord ``c = x_B - x_A`` (length ``L``) and the torsion hint ``h`` (:func:`_torsion_hint`): bending spins
    ``(-e3, e2) . delta c / L`` about ``e2``, ``e3``; twist ``(e3 . delta h - (h . e1)(e3 . delta c) / L) / (h . e2)``.
    ``e3 . delta h`` in closed form, with the node spins ``omega_n = R_n dphi_n`` (world axes) and
    ``delta e1 = (I - e1 e1^T) delta c / L``: ``delta y_n = omega_n x y_n``, and for the blended part the
    derivatives of the transported axes and of the weight (where it is zero, Chrono's hint ``ybar`` alone:
    ``e3 . delta ybar = sum_n dphi_n . (y'_n x R_n^T e3)``, ``y'_n`` the element's rest y axis in node axes).
    """
    f = _frame(x, q, ref)
    R_F = _matrix(f.rows)
    e1, e2, e3 = R_F[:, 0], R_F[:, 1], R_F[:, 2]
    L = f.length
    R_n = jax.vmap(rot.quat_to_matrix)(q)
    C = jax.vmap(rot.quat_to_matrix)(jnp.stack([jnp.stack(c) for c in f.carried]))  # carried element frames
    x_n, y_n = C[:, :, 0], C[:, :, 1]  # (2, 3) world axes
    ybar = y_n[0] + y_n[1]
    b = 1.0 + x_n @ e1
    b = jnp.where(b > 0.0, b, jnp.ones_like(b))
    c = (y_n @ e1) / b  # (2,)
    yt = jnp.sum(y_n - (x_n + e1[None, :]) * c[:, None], axis=0)
    t = jnp.maximum(1.0 - ybar @ yt / _HINT_BLEND, 0.0)
    w = t * t
    h = ybar + w * yt
    p1 = jnp.eye(3, dtype=x.dtype) - jnp.outer(e1, e1)
    # delta c_n = (dc_c[n] . delta c + dc_w[n] . omega_n)
    dc_c = (y_n @ p1 - c[:, None] * (x_n @ p1)) / (L * b[:, None])
    dc_w = (jnp.cross(y_n, e1[None, :]) - c[:, None] * jnp.cross(x_n, e1[None, :])) / b[:, None]

    def of_ybar(g):
        """``g . delta ybar`` as (coefficient of delta c (3,), of omega_n (2, 3))."""
        return jnp.zeros_like(g), jnp.cross(y_n, g[None, :])

    def of_yt(g):
        """``g . delta yt``, likewise."""
        gx = (x_n + e1[None, :]) @ g  # (2,)
        coef_w = jnp.cross(y_n, g[None, :]) - c[:, None] * jnp.cross(x_n, g[None, :]) - gx[:, None] * dc_w
        coef_c = -jnp.sum(c) * (p1 @ g) / L - gx @ dc_c
        return coef_c, coef_w

    ybar_c, ybar_w = of_ybar(e3)
    yt_c, yt_w = of_yt(e3)
    d_ybar_c, d_ybar_w = of_ybar(yt)
    d_yt_c, d_yt_w = of_yt(ybar)
    dw = -2.0 * t / _HINT_BLEND  # delta w = dw * delta(ybar . yt)
    scale = dw * (e3 @ yt)
    coef_c = ybar_c + w * yt_c + scale * (d_ybar_c + d_yt_c)
    coef_w = ybar_w + w * yt_w + scale * (d_ybar_w + d_yt_w)
    he1, he2 = h @ e1, h @ e2
    twist_c = (coef_c - (he1 / L) * e3) / he2  # coefficient of delta c = dx_B - dx_A
    twist_phi = jnp.einsum("nji,nj->ni", R_n, coef_w) / he2  # omega_n = R_n dphi_n
    zero = jnp.zeros_like(e1)
    row0 = jnp.concatenate([-twist_c, twist_phi[0], twist_c, twist_phi[1]])
    row1 = jnp.concatenate([e3 / L, zero, -e3 / L, zero])
    row2 = jnp.concatenate([-e2 / L, zero, e2 / L, zero])
    return jnp.stack([row0, row1, row2])


def local_deformation_jacobian(x: Positions, q: Quaternions, ref: BeamReference) -> Matrix12:
    """Exact ``d d / d u`` (12, 12) of :func:`local_deformation` for increments ``u = (dx_A, dphi_A, dx_B, dphi_B)``,
    in closed form: the elongation moves with ``e1 . (dx_B - dx_A)``; a local rotation with the left spin
    ``ds_n = R_F^T R_n dphi_n - Gamma u`` as ``dtheta_n = Lambda(theta_n) ds_n`` (``Gamma`` =
    :func:`frame_spin_jacobian`); the transverse local displacements are identically zero."""
    f = _frame(x, q, ref)
    _, theta_a, theta_b = _local_deformation(f, ref)
    R_F = _matrix(f.rows)
    lam = jax.vmap(rot.Lambda)(jnp.stack([jnp.stack(theta_a), jnp.stack(theta_b)]))
    R_n = jax.vmap(rot.quat_to_matrix)(q)
    gamma = frame_spin_jacobian(x, q, ref)
    e1 = R_F[:, 0]
    zero3 = jnp.zeros((3, 3), x.dtype)
    spin = []
    for n in range(2):
        node = R_F.T @ R_n[n]  # F axes from node axes
        blocks = [zero3, node if n == 0 else zero3, zero3, node if n == 1 else zero3]
        spin.append(lam[n] @ (jnp.concatenate(blocks, axis=1) - gamma))
    axial = 0.5 * jnp.concatenate([e1, jnp.zeros(3, x.dtype), -e1, jnp.zeros(3, x.dtype)])  # -(L - L0) / 2
    zero2 = jnp.zeros((2, 12), x.dtype)
    return jnp.concatenate([axial[None], zero2, spin[0], -axial[None], zero2, spin[1]], axis=0)


def stiffness_damping_force(
    x: Positions,
    q: Quaternions,
    v: Float[Array, "2 3"],
    w: Float[Array, "2 3"],
    ref: BeamReference,
    section: BeamSection,
    c_K,
) -> Vector12:
    """Stiffness-proportional Rayleigh damping of one element, ``c_K B^T K_local B r`` (12,) with
    ``B`` = :func:`local_deformation_jacobian` and ``r = (v_A, w_A, v_B, w_B)`` (world velocities, node-axis angular
    velocities): the local deformation rates damped by the local stiffness (no force under rigid motion)."""
    B = local_deformation_jacobian(x, q, ref)
    rates = jnp.concatenate([v[0], w[0], v[1], w[1]])
    return c_K * (B.T @ (local_stiffness(ref, section) @ (B @ rates)))


def consistent_inertia_force(
    x: Positions,
    q: Quaternions,
    v: Float[Array, "2 3"],
    w: Float[Array, "2 3"],
    a: Float[Array, "2 3"],
    alpha: Float[Array, "2 3"],
    ref: BeamReference,
    section: BeamSection,
) -> Vector12:
    """Inertia forces of :func:`kinetic_energy` by Lagrange's equations, in closed form (12,): world forces and
    node-axis moments, element dof order. ``v``, ``a`` world velocities and accelerations, ``w``, ``alpha`` node-axis
    angular velocities and accelerations of the two nodes.

    With ``u = B r`` (``B`` = :func:`velocity_blocks`, ``r = (v_A, w_A, v_B, w_B)``), ``y = M u``, the frame spin
    ``omega = Gamma r`` (:func:`frame_spin_jacobian`) and ``dB/dt r = u x omega`` blockwise:
    ``f_k = B_k^T (z_k + omega x y_k) - [k rotational] w_n x (B_k^T y_k) - (Gamma^T sum_k y_k x u_k)_k`` with
    ``z = M (B (a, alpha) + u x omega)``. Only first derivatives of the frame (``Gamma``) appear, no automatic
    differentiation: a fraction of the compile cost of the generic form (``corojax.dynamics._element_inertia``,
    equal to it to round-off, tested).
    """
    B = velocity_blocks(x, q, ref)
    rates = jnp.stack([v[0], w[0], v[1], w[1]])
    acc = jnp.stack([a[0], alpha[0], a[1], alpha[1]])
    M = consistent_mass(ref, section)
    gamma = frame_spin_jacobian(x, q, ref)
    u = jnp.einsum("kij,kj->ki", B, rates)
    omega = gamma @ rates.reshape(12)
    u_dot = jnp.cross(u, omega[None, :])
    y = (M @ u.reshape(12)).reshape(4, 3)
    z = (M @ (jnp.einsum("kij,kj->ki", B, acc) + u_dot).reshape(12)).reshape(4, 3)
    f = jnp.einsum("kji,kj->ki", B, z + jnp.cross(omega[None, :], y))
    p = jnp.einsum("kji,kj->ki", B, y)
    spin = jnp.cross(jnp.stack([w[0], w[0], w[1], w[1]]), p) * jnp.asarray([0.0, 1.0, 0.0, 1.0], u.dtype)[:, None]
    return (f - spin).reshape(12) - gamma.T @ jnp.sum(jnp.cross(y, u), axis=0)


def kinetic_energy(
    x: Positions,
    q: Quaternions,
    v: Float[Array, "2 3"],
    w: Float[Array, "2 3"],
    ref: BeamReference,
    section: BeamSection,
) -> Float[Array, ""]:
    """Kinetic energy of the consistent mass in the floating frame, ``0.5 u^T M u`` (scalar, J).

    ``u = (R_F^T v_A, R_F^T R_A w_A, R_F^T v_B, R_F^T R_B w_B)`` (:func:`velocity_blocks`) are the nodal velocities
    (``v`` world axes) and angular velocities (``w`` node axes) in floating-frame axes, and ``M`` is
    :func:`consistent_mass`. The cubic Hermite interpolation reproduces a rigid velocity field exactly, so a
    rigidly moving element has its exact kinetic energy; the energy depends on the configuration through ``R_F``
    and ``R_i``, and the inertia forces derived from it by Lagrange's equations carry the matching Coriolis and
    centrifugal terms.
    """
    blocks = velocity_blocks(x, q, ref)
    rates = jnp.stack([v[0], w[0], v[1], w[1]])
    u = jnp.einsum("kij,kj->ki", blocks, rates).reshape(12)
    return 0.5 * u @ consistent_mass(ref, section) @ u


def lumped_node_inertia(ref: BeamReference, section: BeamSection) -> tuple[Float[Array, ""], Float[Array, "2 3 3"]]:
    """Half of the element lumped at each end node: translational mass ``rho A L / 2`` (scalar, the same for both
    nodes) and the rotary inertia of :func:`lumped_mass` rotated into each node's axes, ``(2, 3, 3)``.

    The element axes are taken at rest (``q_offset``): the node inertia is then constant in node axes, so each
    node moves as a rigid body (``J dw/dt + w x J w``); the change of the element axes relative to the node by
    the small local rotations is neglected.
    """
    half = 0.5 * ref.length
    diag = half * jnp.stack(section.rotary_inertia)
    offsets = jax.vmap(rot.quat_to_matrix)(ref.q_offset)  # element rest axes in node axes
    inertia = jnp.einsum("nij,j,nkj->nik", offsets, diag, offsets)
    return half * section.mass_per_length, inertia


def gravity_potential(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection, gravity: Float[Array, "3"]
) -> Float[Array, ""]:
    """Potential of the element's weight, ``-rho A g . int_0^L0 x(s) ds`` (J), with the interpolation of
    :func:`consistent_mass`: positions linear in ``s`` along the chord, plus the cubic Hermite deflection of the
    local rotations in the floating frame, whose integrals are ``L0^2 / 12 (theta_Az - theta_Bz)`` along ``e2`` and
    ``-L0^2 / 12 (theta_Ay - theta_By)`` along ``e3``. ``gravity`` (3,) in world axes (m/s^2).

    Its gradient at an unstrained state is ``M g`` for a rigid translation ``g`` (consistent nodal forces
    ``rho A L0 g / 2`` and end moments ``+-rho A L0^2 / 12 (e1 x g)``), so a consistent-mass element falls with
    acceleration ``g``; away from it the force stays conservative (energy bookkeeping exact)."""
    f = _frame(x, q, ref)
    _, theta_a, theta_b = _local_deformation(f, ref)
    c = ref.length**2 / 12.0
    deflection = (c * (theta_a[2] - theta_b[2]), -c * (theta_a[1] - theta_b[1]))  # along e2, e3
    R_F = jnp.stack([jnp.stack(row) for row in f.rows])
    integral = 0.5 * ref.length * (x[0] + x[1]) + R_F[:, 1] * deflection[0] + R_F[:, 2] * deflection[1]
    return -section.mass_per_length * jnp.dot(gravity, integral)


def gravity_force(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection, gravity: Float[Array, "3"]
) -> Vector12:
    """Consistent weight of the element, ``-d V / d(dx, dphi)`` of :func:`gravity_potential` (12,): world forces
    and node-axis moments, element dof order.

    Closed form (exact; equal to ``-jax.grad`` of the potential to round-off, tested, at a fraction of its compile
    cost): ``V = -rho A g . (L0 / 2 (x_A + x_B) + c (e2 dz - e3 dy))``, ``c = L0^2 / 12``, ``dz``, ``dy`` the
    differences of the local rotations. A local rotation moves with the left spin
    ``ds_n = R_F^T R_n dphi_n - dtheta_F`` as ``dtheta_n = Lambda(theta_n) ds_n``, the frame vectors with
    ``dtheta_F = Gamma du`` (:func:`frame_spin_jacobian`)."""
    f = _frame(x, q, ref)
    _, theta_a, theta_b = _local_deformation(f, ref)
    R_F = _matrix(f.rows)
    theta = jnp.stack([jnp.stack(theta_a), jnp.stack(theta_b)])
    lam = jax.vmap(rot.Lambda)(theta)
    R_n = jax.vmap(rot.quat_to_matrix)(q)
    gamma = frame_spin_jacobian(x, q, ref)
    mA = section.mass_per_length
    c = ref.length**2 / 12.0
    g = R_F.T @ gravity  # F axes
    zero = jnp.zeros_like(g[0])
    sigma = mA * c * jnp.stack([zero, g[2], -g[1]])  # dV / dtheta_A; dV / dtheta_B = -sigma
    spin = jnp.einsum("nji,nj->ni", lam, jnp.stack([sigma, -sigma]))  # dV / ds_n
    dz, dy = theta[0, 2] - theta[1, 2], theta[0, 1] - theta[1, 1]
    # g . d e2 = dtheta_F . (e2 x g), g . d e3 = dtheta_F . (e3 x g) in F axes
    frame = -mA * c * (dz * jnp.stack([g[2], zero, -g[0]]) - dy * jnp.stack([-g[1], g[0], zero]))
    dV = gamma.T @ (frame - spin[0] - spin[1])
    moments = jnp.einsum("nji,jk,nk->ni", R_n, R_F, spin)  # (R_F^T R_n)^T dV / ds_n
    weight = 0.5 * ref.length * mA * gravity
    return jnp.concatenate([weight, -moments[0], weight, -moments[1]]) - dV
