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

**Local deformations** ``d = (u_A, theta_A, u_B, theta_B)`` in F axes: ``u_i = R_F^T (x_i - x_F) - u0_i`` (only the
axial components are non-zero, ``-+(L - L0)/2``), ``theta_i = log(q_F^* q_i q_offset[i])`` (rotation vectors).

**Internal force** (eq. 7): ``f = R_alpha P^T H^T (K_local d)`` with ``P = I - S G`` (eqs. 4, 5, current length L),
``H = blockdiag(I, Lambda(theta_A), I, Lambda(theta_B))`` (eq. 3) and
``R_alpha = blockdiag(R_F, R_A^T R_F, R_F, R_B^T R_F)`` (eq. 6). ``P^T`` makes the nodal forces exactly
self-equilibrated (zero resultant force and moment) at any state.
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
    "symmetric_crf_tangent",
    "autodiff_tangent",
    "energy_gradient",
    "consistent_mass",
    "lumped_mass",
    "velocity_blocks",
    "kinetic_energy",
    "lumped_node_inertia",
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
    """

    length: Float[Array, ""]
    q_offset: Float[Array, "2 4"]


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
) -> BeamReference:
    """Rest data of an element from rest node positions, rest node quaternions and the ``up`` vector."""
    q_e0 = rot.matrix_to_quat(rest_frame(x_a, x_b, up))
    q_offset = jnp.stack([rot.quat_mul(rot.quat_conj(q_a0), q_e0), rot.quat_mul(rot.quat_conj(q_b0), q_e0)])
    return BeamReference(length=jnp.linalg.norm(x_b - x_a), q_offset=q_offset)


def apply_increment(x: Positions, q: Quaternions, du: Vector12) -> tuple[Positions, Quaternions]:
    """State update of design.md: ``x + dx`` and ``q * exp(dphi)`` (dphi in the node frame)."""
    du = du.reshape(2, 6)
    x_new = x + du[:, :3]
    q_new = jax.vmap(lambda qi, phi: rot.quat_mul(qi, rot.quat_exp(phi)))(q, du[:, 3:])
    return x_new, q_new


def _unit(v: Float[Array, "3"]) -> Float[Array, "3"]:
    n2 = jnp.dot(v, v)
    n2_safe = jnp.where(n2 > 0.0, n2, jnp.ones_like(n2))
    return v / jnp.sqrt(n2_safe)


def floating_frame(x: Positions, q: Quaternions, ref: BeamReference):
    """Floating frame of the current configuration.

    **Returns:** ``(R_F, x_F, L, q_carried)``: the frame ``(3, 3)`` (columns e1, e2, e3, F to global), its origin
    (chord midpoint), the current chord length, and the element rest frames carried by the nodes ``(2, 4)``.
    """
    chord = x[1] - x[0]
    length = jnp.linalg.norm(chord)
    e1 = chord / length
    q_carried = jax.vmap(rot.quat_mul)(q, ref.q_offset)
    e_y = jnp.zeros_like(chord).at[1].set(1.0)
    y_nodes = jax.vmap(rot.quat_rotate, in_axes=(0, None))(q_carried, e_y)
    ybar = y_nodes[0] + y_nodes[1]
    e3 = _unit(jnp.cross(e1, ybar))
    e2 = jnp.cross(e3, e1)
    frame = jnp.stack([e1, e2, e3], axis=1)
    return frame, 0.5 * (x[0] + x[1]), length, q_carried


def local_deformation(x: Positions, q: Quaternions, ref: BeamReference) -> Vector12:
    """Local deformations ``d = (u_A, theta_A, u_B, theta_B)`` in floating-frame axes (12,)."""
    frame, origin, _, q_carried = floating_frame(x, q, ref)
    return _local_deformation(x, frame, origin, q_carried, ref)


def _local_deformation(x, frame, origin, q_carried, ref):
    half = 0.5 * ref.length
    zero = jnp.zeros_like(half)
    u_rest = jnp.stack([jnp.stack([-half, zero, zero]), jnp.stack([half, zero, zero])])
    u = (x - origin[None, :]) @ frame - u_rest
    q_frame_conj = rot.quat_conj(rot.matrix_to_quat(frame))
    theta = jax.vmap(lambda qc: rot.quat_log(rot.quat_mul(q_frame_conj, qc)))(q_carried)
    return jnp.concatenate([u[0], theta[0], u[1], theta[1]])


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


# Spin-fitter G of eq. (5) = _G_HALF + _G_INV_L / L (3 x 12), in floating-frame axes.
_G_HALF = np.zeros((3, 12))
_G_HALF[0, 3] = _G_HALF[0, 9] = 0.5
_G_INV_L = np.zeros((3, 12))
_G_INV_L[1, 2], _G_INV_L[1, 8] = 1.0, -1.0
_G_INV_L[2, 1], _G_INV_L[2, 7] = -1.0, 1.0


class _CRQuantities(eqx.Module):
    frame: Float[Array, "3 3"]
    node_rotations: Float[Array, "2 3 3"]
    theta: Float[Array, "2 3"]
    f_local: Vector12  # K_local d
    K_local: Matrix12
    P: Matrix12
    G: Float[Array, "3 12"]
    H: Matrix12
    R_alpha: Matrix12


def _blockdiag(blocks):
    n = len(blocks)
    rows = []
    for i, b in enumerate(blocks):
        z = jnp.zeros_like(b)
        rows.append(jnp.concatenate([b if j == i else z for j in range(n)], axis=1))
    return jnp.concatenate(rows, axis=0)


def _cr_quantities(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> _CRQuantities:
    frame, origin, length, q_carried = floating_frame(x, q, ref)
    d = _local_deformation(x, frame, origin, q_carried, ref)
    K_local = local_stiffness(ref, section)
    dtype = frame.dtype
    G = jnp.asarray(_G_HALF, dtype) + jnp.asarray(_G_INV_L, dtype) / length
    eye3 = jnp.eye(3, dtype=dtype)
    half = 0.5 * length
    zero = jnp.zeros_like(half)
    x_a = jnp.stack([-half, zero, zero])
    S = jnp.concatenate([-rot.skew(x_a), eye3, rot.skew(x_a), eye3], axis=0)  # x_B = -x_A
    P = jnp.eye(12, dtype=dtype) - S @ G
    theta = d.reshape(2, 6)[:, 3:]
    lam = jax.vmap(rot.Lambda)(theta)
    H = _blockdiag([eye3, lam[0], eye3, lam[1]])
    node_rotations = jax.vmap(rot.quat_to_matrix)(q)
    R_alpha = _blockdiag([frame, node_rotations[0].T @ frame, frame, node_rotations[1].T @ frame])
    return _CRQuantities(frame, node_rotations, theta, K_local @ d, K_local, P, G, H, R_alpha)


def internal_force(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Vector12:
    """Internal force of eq. (7), ``R_alpha P^T H^T K_local d`` (12,): global forces, node-frame moments."""
    c = _cr_quantities(x, q, ref, section)
    return c.R_alpha @ (c.P.T @ (c.H.T @ c.f_local))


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


def _stack_skews(v: Vector12, mask: tuple[bool, bool, bool, bool]) -> Float[Array, "12 3"]:
    parts = v.reshape(4, 3)
    return jnp.concatenate([rot.skew(p) if keep else jnp.zeros((3, 3), v.dtype) for p, keep in zip(parts, mask)])


def crf_tangent(
    x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection, geometric_H: bool = False
) -> Matrix12:
    """Hand-derived CRF tangent of eq. (9) in the dofs ``(dx, dphi node frame)`` (12, 12).

    ``K = R_alpha (K_GM - K_GR - K_GP [+ K_GH] + K_GN) R_alpha^T`` with ``K_GM = P^T H^T K_local H P``,
    ``K_GR = F_nm G``, ``K_GP = G^T F_n^T P``, ``K_GH = P^T L_H P`` (only when ``geometric_H``). ``K_GN =
    blockdiag(0, skew(m_A), 0, skew(m_B))`` is not in the white paper: it is the derivative of ``R_i^T`` in
    ``R_alpha``, which appears because moments are expressed in the (moving) node frames, as in Chrono.
    ``(n_A, m_A, n_B, m_B) = P^T H^T K_local d``.
    """
    c = _cr_quantities(x, q, ref, section)
    h = c.H.T @ c.f_local
    p = c.P.T @ h
    K_GM = c.P.T @ c.H.T @ c.K_local @ c.H @ c.P
    F_nm = _stack_skews(p, (True, True, True, True))
    F_n = _stack_skews(p, (True, False, True, False))
    bracket = K_GM - F_nm @ c.G - c.G.T @ F_n.T @ c.P
    m = p.reshape(4, 3)
    z3 = jnp.zeros((3, 3), p.dtype)
    bracket = bracket + _blockdiag([z3, rot.skew(m[1]), z3, rot.skew(m[3])])
    if geometric_H:
        m_local = c.f_local.reshape(4, 3)
        L_H = _blockdiag(
            [z3, _dLambdaT_m(c.theta[0], m_local[1]) @ c.H[3:6, 3:6], z3, _dLambdaT_m(c.theta[1], m_local[3]) @ c.H[9:12, 9:12]]
        )
        bracket = bracket + c.P.T @ L_H @ c.P
    return c.R_alpha @ bracket @ c.R_alpha.T


def symmetric_crf_tangent(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Matrix12:
    """Symmetrized CRF tangent (white paper, after eq. 9), made exactly symmetric.

    ``K = R_alpha (K_GM - F_sy G - G^T F_sy^T P) R_alpha^T`` with ``F_sy = (F_nm + F_n) / 2``; the bracket is then
    replaced by its symmetric part (the paper's form is symmetric only up to O(force * strain) terms), so a
    symmetric linear solver may be used.
    """
    c = _cr_quantities(x, q, ref, section)
    p = c.P.T @ (c.H.T @ c.f_local)
    K_GM = c.P.T @ c.H.T @ c.K_local @ c.H @ c.P
    F_sy = 0.5 * (_stack_skews(p, (True, True, True, True)) + _stack_skews(p, (True, False, True, False)))
    bracket = K_GM - F_sy @ c.G - c.G.T @ F_sy.T @ c.P
    bracket = 0.5 * (bracket + bracket.T)
    return c.R_alpha @ bracket @ c.R_alpha.T


def autodiff_tangent(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Matrix12:
    """``jax.jacfwd`` of :func:`internal_force` with respect to the increments ``(dx, dphi)`` at zero (12, 12)."""

    def force(du):
        return internal_force(*apply_increment(x, q, du), ref, section)

    return jax.jacfwd(force)(jnp.zeros(12, dtype=x.dtype))


def energy_gradient(x: Positions, q: Quaternions, ref: BeamReference, section: BeamSection) -> Vector12:
    """``jax.grad`` of :func:`strain_energy` with respect to the increments at zero (12,).

    Equal to the eq. (7) force at unstrained states; elsewhere they differ because eq. (5)'s ``G`` is the exact
    spin of the floating frame only to first order.
    """

    def energy(du):
        return strain_energy(*apply_increment(x, q, du), ref, section)

    return jax.grad(energy)(jnp.zeros(12, dtype=x.dtype))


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
    factors.
    """
    L = ref.length
    rho = section.density
    mA = rho * section.A
    dtype = jnp.result_type(L, mA)

    def c(b):
        return jnp.asarray(b, dtype)

    M = mA * L / 6.0 * c(_M_AXIAL) + rho * (section.Iy + section.Iz) * L / 6.0 * c(_M_TORSION)
    for trans, rotary, inertia in ((_MY_T, _MY_R, section.Iz), (_MZ_T, _MZ_R, section.Iy)):
        M = M + mA * L / 420.0 * (c(trans[0]) + L * c(trans[1]) + L**2 * c(trans[2]))
        M = M + rho * inertia / (30.0 * L) * (c(rotary[0]) + L * c(rotary[1]) + L**2 * c(rotary[2]))
    return M


def lumped_mass(ref: BeamReference, section: BeamSection) -> Float[Array, "12"]:
    """Diagonal lumped mass in element axes (12,): half the element at each node.

    Translations ``rho A L / 2``; rotations ``rho (Iy + Iz) L / 2`` about the axis, ``rho Iy L / 2`` about y and
    ``rho Iz L / 2`` about z (the section's own rotary inertia; Chrono's artificial 1/500 factor is not used).
    """
    half = 0.5 * section.density * ref.length
    node = jnp.stack(
        [half * section.A] * 3 + [half * (section.Iy + section.Iz), half * section.Iy, half * section.Iz]
    )
    return jnp.concatenate([node, node])


def velocity_blocks(x: Positions, q: Quaternions, ref: BeamReference) -> Float[Array, "4 3 3"]:
    """Rotations taking the nodal rates ``(v_A, w_A, v_B, w_B)`` (world velocities, node-axis angular
    velocities) to floating-frame axes: ``(R_F^T, R_F^T R_A, R_F^T, R_F^T R_B)`` (4, 3, 3)."""
    frame = floating_frame(x, q, ref)[0]
    node_rotations = jax.vmap(rot.quat_to_matrix)(q)
    to_local = jnp.einsum("ji,njk->nik", frame, node_rotations)  # R_F^T R_i
    return jnp.stack([frame.T, to_local[0], frame.T, to_local[1]])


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
    half = 0.5 * section.density * ref.length
    diag = jnp.stack([half * (section.Iy + section.Iz), half * section.Iy, half * section.Iz])
    offsets = jax.vmap(rot.quat_to_matrix)(ref.q_offset)  # element rest axes in node axes
    inertia = jnp.einsum("nij,j,nkj->nik", offsets, diag, offsets)
    return half * section.A, inertia
