"""Dense reference forms of the beam element's force and tangents (the white paper's formulas, literally).

The element (``corojax.elements.beam``) evaluates eqs. (3)-(9) in structured form (rank-6 ``K_local``, 3x3 blocks,
``P = I - S G`` as a rank-3 update, sums of outer products); ``tests/test_beam_structured.py`` compares it with
these dense 12x12 products. The local rotations are taken here through ``matrix_to_quat`` of the frame, as in
the white paper's ``log(q_F^* q_i)``.
"""

import jax
import jax.numpy as jnp
import numpy as np

from corojax import rotations as rot
from corojax.elements import beam

_G_HALF = np.zeros((3, 12))
_G_HALF[0, 3] = _G_HALF[0, 9] = 0.5
_G_INV_L = np.zeros((3, 12))
_G_INV_L[1, 2], _G_INV_L[1, 8] = 1.0, -1.0
_G_INV_L[2, 1], _G_INV_L[2, 7] = -1.0, 1.0


def blockdiag(blocks):
    n = len(blocks)
    rows = []
    for i, b in enumerate(blocks):
        z = jnp.zeros_like(b)
        rows.append(jnp.concatenate([b if j == i else z for j in range(n)], axis=1))
    return jnp.concatenate(rows, axis=0)


def local_deformation(x, q, ref):
    """``d = (u_A, theta_A, u_B, theta_B)`` with ``u = R_F^T (x - x_F) - u0`` and ``theta = log(q_F^* q_i)``."""
    frame, origin, _, q_carried = beam.floating_frame(x, q, ref)
    half = 0.5 * ref.length
    zero = jnp.zeros_like(half)
    u_rest = jnp.stack([jnp.stack([-half, zero, zero]), jnp.stack([half, zero, zero])])
    u = (x - origin[None, :]) @ frame - u_rest
    q_frame_conj = rot.quat_conj(rot.matrix_to_quat(frame))
    theta = jax.vmap(lambda qc: rot.quat_log(rot.quat_mul(q_frame_conj, qc)))(q_carried)
    return jnp.concatenate([u[0], theta[0], u[1], theta[1]])


def cr_quantities(x, q, ref, section):
    frame, _, length, _ = beam.floating_frame(x, q, ref)
    d = local_deformation(x, q, ref)
    K_local = beam.local_stiffness(ref, section)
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
    H = blockdiag([eye3, lam[0], eye3, lam[1]])
    node_rotations = jax.vmap(rot.quat_to_matrix)(q)
    R_alpha = blockdiag([frame, node_rotations[0].T @ frame, frame, node_rotations[1].T @ frame])
    return dict(theta=theta, f_local=K_local @ d, K_local=K_local, P=P, G=G, H=H, R_alpha=R_alpha)


def internal_force(x, q, ref, section):
    """Eq. (7): ``R_alpha P^T H^T K_local d``."""
    c = cr_quantities(x, q, ref, section)
    return c["R_alpha"] @ (c["P"].T @ (c["H"].T @ c["f_local"]))


def stack_skews(v, mask):
    parts = v.reshape(4, 3)
    return jnp.concatenate([rot.skew(p) if keep else jnp.zeros((3, 3), v.dtype) for p, keep in zip(parts, mask)])


def crf_tangent(x, q, ref, section, geometric_H=False):
    """Eq. (9) plus ``K_GN``: ``R_alpha (K_GM - F_nm G - G^T F_n^T P [+ P^T L_H P] + K_GN) R_alpha^T``."""
    c = cr_quantities(x, q, ref, section)
    P, G, H, R_alpha = c["P"], c["G"], c["H"], c["R_alpha"]
    p = P.T @ (H.T @ c["f_local"])
    K_GM = P.T @ H.T @ c["K_local"] @ H @ P
    F_nm = stack_skews(p, (True, True, True, True))
    F_n = stack_skews(p, (True, False, True, False))
    bracket = K_GM - F_nm @ G - G.T @ F_n.T @ P
    m = p.reshape(4, 3)
    z3 = jnp.zeros((3, 3), p.dtype)
    bracket = bracket + blockdiag([z3, rot.skew(m[1]), z3, rot.skew(m[3])])
    if geometric_H:
        m_local = c["f_local"].reshape(4, 3)
        theta = c["theta"]
        L_H = blockdiag([z3, beam._dLambdaT_m(theta[0], m_local[1]) @ H[3:6, 3:6], z3,
                         beam._dLambdaT_m(theta[1], m_local[3]) @ H[9:12, 9:12]])
        bracket = bracket + P.T @ L_H @ P
    return R_alpha @ bracket @ R_alpha.T


def symmetric_crf_tangent(x, q, ref, section):
    """``R_alpha sym(K_GM - F_sy G - G^T F_sy^T P) R_alpha^T``, ``F_sy = (F_nm + F_n) / 2``."""
    c = cr_quantities(x, q, ref, section)
    P, G, H, R_alpha = c["P"], c["G"], c["H"], c["R_alpha"]
    p = P.T @ (H.T @ c["f_local"])
    K_GM = P.T @ H.T @ c["K_local"] @ H @ P
    F_sy = 0.5 * (stack_skews(p, (True, True, True, True)) + stack_skews(p, (True, False, True, False)))
    bracket = K_GM - F_sy @ G - G.T @ F_sy.T @ P
    bracket = 0.5 * (bracket + bracket.T)
    return R_alpha @ bracket @ R_alpha.T
