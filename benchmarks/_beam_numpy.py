"""Plain NumPy, vectorized over elements, of corojax's co-rotational beam force (eq. 7) and CRF tangent (eq. 9).

A reference for ``benchmarks/element_throughput.py``: the same formulas as :mod:`corojax.elements.beam`, written
from its docstrings with NumPy only (no JAX, no corojax import), so that the JAX kernels can be timed against an
ordinary vectorized implementation and their values checked against an independent one.

Layout: structure of arrays. A batch of ``n`` 3-vectors is a ``(3, n)`` array, 3x3 matrices ``(3, 3, n)``, a batch of
``k`` row vectors of 12 entries ``(k, 12, n)``: every elementwise operation then runs on contiguous ``(n,)`` rows.
Inputs and outputs use corojax's layout (``x (n, 2, 3)``, ``q (n, 2, 4)``, forces ``(n, 12)``, tangents
``(n, 12, 12)``); the conversions are part of the timed work. Work is done in chunks of ``chunk`` elements (the
(k, 12, n) intermediates of the tangent stay in cache-sized pieces and the memory bounded).

Formulas (as ``corojax/elements/beam.py``):

- carried rest frames ``c_i = q_i (x) q_offset_i``; floating frame ``e1 = chord / L``, ``ybar = R(c_A) e_y +
  R(c_B) e_y``, ``e3 = unit(e1 x ybar)``, ``e2 = e3 x e1``, ``R_F = [e1 e2 e3]``;
- local rotations ``theta_i = log(R_F^T R(c_i))`` (rotation vectors; here from the matrix's quaternion on the trace
  branch, ``2 atan2(|v|, w) v / |v|``); local displacements ``u_A = (-(L - L0) / 2, 0, 0)``, ``u_B = -u_A``;
- ``f_l = K_local d`` with the classical 12x12 Euler-Bernoulli stiffness at the rest length ``L0`` (written out
  entry by entry: axial, torsion, two Hermite bending planes);
- ``H^T``: ``Lambda(theta_i)^T`` on the rotational blocks, ``Lambda = I - Theta / 2 + zeta Theta^2``;
- ``P^T = I - G^T S^T`` (eqs. 4-5 at the current length ``L``);
- ``R_alpha = blockdiag(R_F, R_A^T R_F, R_F, R_B^T R_F)`` (``R_i = R(q_i)``, node frames: moments in node axes);
- force ``f = R_alpha P^T H^T f_l``;
- CRF tangent ``R_alpha (P^T H^T K_l H P - F_nm G - G^T F_n^T P + K_GN) R_alpha^T`` as a sum of outer products of
  12-vectors (``K_l = W^T diag(c) W`` of rank 6, so ``K_GM = sum_k c_k u_k u_k^T``), ``K_GN`` adding
  ``skew`` of the node-frame moments on the rotational diagonal blocks (without the optional ``K_GH``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["random_elements", "internal_force", "crf_force_and_tangent", "crf_tangent"]


# ---- random configurations ---------------------------------------------------------------------------------------


def _qmul(p, q):
    """Hamilton product of quaternion arrays ``(..., 4)``, scalar first."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def _qconj(q):
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _qexp(theta):
    t = np.linalg.norm(theta, axis=-1, keepdims=True)
    s = np.where(t > 0.0, np.sin(0.5 * t) / np.where(t > 0.0, t, 1.0), 0.5)
    return np.concatenate([np.cos(0.5 * t), s * theta], axis=-1)


def _qrotate(q, v):
    w, u = q[..., :1], q[..., 1:]
    uv = np.cross(u, v)
    return v + 2.0 * (w * uv + np.cross(u, uv))


def _random_quats(rng, shape):
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_elements(n: int, seed: int = 0, strain: float = 0.03, local_rotation: float = 0.03, length: float = 1.0):
    """``n`` random deformed configurations of one beam of rest length ``length`` (NumPy, float64).

    Rest: the element frame is the identity (beam along x, up = y) and each node has a random rest orientation
    ``q_i0`` (node frames need not coincide with the element frame), so ``q_offset_i = q_i0^*``. Deformed: a random
    rigid rotation (uniform on SO(3)) and translation of the element, an axial strain uniform in ``+-strain`` and
    local end rotations (rotation vectors about the rotated element axes) with normal components of standard
    deviation ``local_rotation``.

    **Returns:** ``x (n, 2, 3)``, ``q (n, 2, 4)``, ``q_offset (n, 2, 4)``, ``L0 (n,)``.
    """
    rng = np.random.default_rng(seed)
    q0 = _random_quats(rng, (n, 2))
    q_offset = _qconj(q0)
    rigid = _random_quats(rng, (n,))
    stretched = length * (1.0 + rng.uniform(-strain, strain, n))
    centre = rng.normal(size=(n, 3))
    e1 = _qrotate(rigid, np.array([1.0, 0.0, 0.0]))
    x = np.stack([centre - 0.5 * stretched[:, None] * e1, centre + 0.5 * stretched[:, None] * e1], axis=1)
    theta = rng.normal(scale=local_rotation, size=(n, 2, 3))
    carried = _qmul(rigid[:, None, :], _qexp(theta))  # element frame carried by each node
    q = _qmul(carried, q0)  # node quaternion: carried = q (x) q_offset
    return x, q, q_offset, np.full(n, float(length))


# ---- kernel (structure of arrays) ----------------------------------------------------------------------------


def _cross(u, v):
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])


def _quat_matrix(w, x, y, z):
    """``R(q)`` as ``(3, 3, n)``."""
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    return np.array([[1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
                     [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
                     [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)]])


def _mtm(A, B):
    """``A^T B`` for ``(3, 3, n)`` stacks."""
    return np.array([[A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j] for j in range(3)] for i in range(3)])


def _zeta(t2):
    """``zeta = (1 - (t/2) cot(t/2)) / t^2``; its series ``1/12 + t^2/720 + t^4/30240 + t^6/1209600`` below t = 0.1."""
    small = t2 < 1e-2
    safe = np.where(small, 1.0, t2)
    h = 0.5 * np.sqrt(safe)
    exact = (1.0 - h / np.tan(h)) / safe
    series = 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 / 1209600.0))
    return np.where(small, series, exact)


def _lambda(theta):
    """``Lambda(theta) = I - Theta / 2 + zeta Theta^2`` as ``(3, 3, n)``, ``theta (3, n)``."""
    t0, t1, t2 = theta
    tt = t0 * t0 + t1 * t1 + t2 * t2
    z = _zeta(tt)
    # Theta^2 = theta theta^T - |theta|^2 I
    sq = [[t0 * t0 - tt, t0 * t1, t0 * t2], [t1 * t0, t1 * t1 - tt, t1 * t2], [t2 * t0, t2 * t1, t2 * t2 - tt]]
    skew = [[0.0, -t2, t1], [t2, 0.0, -t0], [-t1, t0, 0.0]]
    return np.array([[(1.0 if i == j else 0.0) - 0.5 * skew[i][j] + z * sq[i][j] for j in range(3)]
                     for i in range(3)])


def _log_rel(frame, carried):
    """``log(R_F^T R(c))`` (3, n) from the quaternion of ``M = R_F^T R(c)`` on the trace branch."""
    M = _mtm(frame, carried)
    w = 1.0 + M[0, 0] + M[1, 1] + M[2, 2]  # 4 cos^2(angle / 2) >= 0 below pi
    v = np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    s = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    positive = s > 0.0
    s_safe = np.where(positive, s, 1.0)
    factor = np.where(positive, 2.0 * np.arctan2(s, w) / s_safe, 2.0 / w)
    return factor * v


class _Kin:
    """Floating-frame data of a chunk: frame, lengths, local rotations, ``R_i^T R_F``, ``Lambda_i``, stiffness."""

    def __init__(self, x, q, q_offset, L0, E, G, A, Iy, Iz, J):
        xa = x[:, 0, :].T
        xb = x[:, 1, :].T
        qa = q[:, 0, :].T
        qb = q[:, 1, :].T
        oa = q_offset[:, 0, :].T
        ob = q_offset[:, 1, :].T
        chord = xb - xa
        L = np.sqrt(chord[0] * chord[0] + chord[1] * chord[1] + chord[2] * chord[2])
        e1 = chord / L
        ca = _qmul(qa.T, oa.T).T
        cb = _qmul(qb.T, ob.T).T
        Rca, Rcb = _quat_matrix(*ca), _quat_matrix(*cb)
        ybar = Rca[:, 1] + Rcb[:, 1]
        e3 = _cross(e1, ybar)
        e3 = e3 / np.sqrt(e3[0] * e3[0] + e3[1] * e3[1] + e3[2] * e3[2])
        e2 = _cross(e3, e1)
        self.frame = np.stack([e1, e2, e3], axis=1)  # (3, 3, n), columns e1 e2 e3
        self.L = L
        self.L0 = L0
        self.theta_a = _log_rel(self.frame, Rca)
        self.theta_b = _log_rel(self.frame, Rcb)
        self.lam_a = _lambda(self.theta_a)
        self.lam_b = _lambda(self.theta_b)
        self.rot_a = _mtm(_quat_matrix(*qa), self.frame)  # R_A^T R_F
        self.rot_b = _mtm(_quat_matrix(*qb), self.frame)
        self.EA, self.GJ, self.EIy, self.EIz = E * A, G * J, E * Iy, E * Iz

    def local_force(self):
        """``K_local d`` (12, n), entry by entry."""
        L0, ta, tb = self.L0, self.theta_a, self.theta_b
        axial = self.EA * (self.L - L0) / L0
        torsion = self.GJ / L0 * (ta[0] - tb[0])
        sz = ta[2] + tb[2]  # bending with deflection along y (E Iz, rotations about z)
        sy = ta[1] + tb[1]  # deflection along z (E Iy, rotations about y)
        kz, ky = self.EIz / L0, self.EIy / L0
        return np.array([-axial, 6.0 * kz / L0 * sz, -6.0 * ky / L0 * sy,
                         torsion, ky * (4.0 * ta[1] + 2.0 * tb[1]), kz * (4.0 * ta[2] + 2.0 * tb[2]),
                         axial, -6.0 * kz / L0 * sz, 6.0 * ky / L0 * sy,
                         -torsion, ky * (2.0 * ta[1] + 4.0 * tb[1]), kz * (2.0 * ta[2] + 4.0 * tb[2])])

    # row operators on (k, 12, n) stacks of 12-vectors

    @staticmethod
    def _apply(R, v, transpose=False):
        """``R v`` (or ``R^T v``) for ``R (3, 3, n)``, ``v (k, 3, n)``."""
        if transpose:
            return np.stack([R[0, i] * v[:, 0] + R[1, i] * v[:, 1] + R[2, i] * v[:, 2] for i in range(3)], axis=1)
        return np.stack([R[i, 0] * v[:, 0] + R[i, 1] * v[:, 1] + R[i, 2] * v[:, 2] for i in range(3)], axis=1)

    def h_transpose(self, y):
        return np.concatenate([y[:, 0:3], self._apply(self.lam_a, y[:, 3:6], True), y[:, 6:9],
                               self._apply(self.lam_b, y[:, 9:12], True)], axis=1)

    def p_transpose(self, y):
        """``P^T y = y - G^T (S^T y)``: ``S^T y = x_A x (a - c) + b + d`` with ``x_A = (-L/2, 0, 0)``;
        ``G^T s`` is ``+-(0, -s2, s1) / L`` on the translations and ``(s0 / 2, 0, 0)`` on the rotations."""
        L = self.L
        s0 = y[:, 3] + y[:, 9]
        s1 = 0.5 * L * (y[:, 2] - y[:, 8]) + y[:, 4] + y[:, 10]
        s2 = -0.5 * L * (y[:, 1] - y[:, 7]) + y[:, 5] + y[:, 11]
        out = y.copy()
        out[:, 1] += s2 / L
        out[:, 2] -= s1 / L
        out[:, 3] -= 0.5 * s0
        out[:, 7] -= s2 / L
        out[:, 8] += s1 / L
        out[:, 9] -= 0.5 * s0
        return out

    def rotate(self, y):
        """``R_alpha y``: F to global on the translations, F to node axes on the rotations."""
        F = self.frame
        return np.concatenate([self._apply(F, y[:, 0:3]), self._apply(self.rot_a, y[:, 3:6]),
                               self._apply(F, y[:, 6:9]), self._apply(self.rot_b, y[:, 9:12])], axis=1)

    def g_rows(self):
        """``G`` of eq. (5) at the current length, ``(3, 12, n)``."""
        n = self.L.shape[0]
        g = np.zeros((3, 12, n))
        g[0, 3] = g[0, 9] = 0.5
        g[1, 2], g[1, 8] = 1.0 / self.L, -1.0 / self.L
        g[2, 1], g[2, 7] = -1.0 / self.L, 1.0 / self.L
        return g

    def modes(self):
        """``W (6, 12, n)`` and ``c (6, n)`` with ``K_local = W^T diag(c) W``: axial, torsion, and per bending plane
        the symmetric mode (``3 EI / L0``) and the antisymmetric one (``EI / L0``) of the end rotations relative
        to the chord."""
        L0 = self.L0
        n = L0.shape[0]
        W = np.zeros((6, 12, n))
        W[0, 0], W[0, 6] = -1.0, 1.0
        W[1, 3], W[1, 9] = -1.0, 1.0
        W[2, 5], W[2, 11], W[2, 1], W[2, 7] = 1.0, 1.0, 2.0 / L0, -2.0 / L0
        W[3, 5], W[3, 11] = 1.0, -1.0
        W[4, 4], W[4, 10], W[4, 2], W[4, 8] = 1.0, 1.0, -2.0 / L0, 2.0 / L0
        W[5, 4], W[5, 10] = 1.0, -1.0
        c = np.array([self.EA, self.GJ, 3.0 * self.EIz, self.EIz, 3.0 * self.EIy, self.EIy]) / L0
        return W, c


def _skew_rows(p, rotational: bool):
    """Rows of ``F^T`` (3, 12, n) for ``F = [skew(p_1); skew(p_2); skew(p_3); skew(p_4)]`` (12 x 3); with
    ``rotational=False`` the rotational blocks of F are zero (``F_n``)."""
    n = p.shape[-1]
    out = np.zeros((3, 12, n))
    for blk in range(4):
        if not rotational and blk in (1, 3):
            continue
        v = p[3 * blk:3 * blk + 3]
        # row i of skew(v)^T = column i of skew(v) = v x e_i
        o = 3 * blk
        out[0, o + 1], out[0, o + 2] = v[2], -v[1]
        out[1, o + 0], out[1, o + 2] = -v[2], v[0]
        out[2, o + 0], out[2, o + 1] = v[1], -v[0]
    return out


def _section(section, n):
    return tuple(np.broadcast_to(np.asarray(section[k], dtype=float), (n,)) for k in ("E", "G", "A", "Iy", "Iz", "J"))


def _chunks(n, chunk):
    for start in range(0, n, chunk):
        yield slice(start, min(start + chunk, n))


def internal_force(x, q, q_offset, L0, section: dict, chunk: int = 16384):
    """Eq. (7) force ``(n, 12)``: global forces, node-frame moments (as ``corojax.elements.beam.internal_force``).

    ``section``: a mapping with ``E, G, A, Iy, Iz, J`` (scalars or ``(n,)``)."""
    n = x.shape[0]
    sec = _section(section, n)
    out = np.empty((n, 12))
    for s in _chunks(n, chunk):
        k = _Kin(x[s], q[s], q_offset[s], L0[s], *(a[s] for a in sec))
        p = k.p_transpose(k.h_transpose(k.local_force()[None]))
        out[s] = k.rotate(p)[0].T
    return out


def crf_force_and_tangent(x, q, q_offset, L0, section: dict, chunk: int = 16384):
    """Eq. (7) force ``(n, 12)`` and the CRF tangent of eq. (9) ``(n, 12, 12)`` (as
    ``corojax.elements.beam.crf_force_and_tangent`` with ``geometric_H=False``), in the dofs ``(dx, dphi)``.

    ``K = sum_k c_k u_k u_k^T - sum_i (a_i g_i^T + g_i b_i^T) + blockdiag(0, skew(m_A), 0, skew(m_B))`` with
    ``u_k = R_alpha P^T H^T W^T e_k``, ``g_i = R_alpha G^T e_i``, ``a_i = R_alpha F_nm e_i``, ``b_i = R_alpha P^T F_n e_i``,
    ``(n_A, m_A, n_B, m_B) = P^T H^T K_local d`` and ``m_A``, ``m_B`` of the last term the node-frame moments of
    the force."""
    n = x.shape[0]
    sec = _section(section, n)
    f_out = np.empty((n, 12))
    K_out = np.empty((n, 12, 12))
    for s in _chunks(n, chunk):
        k = _Kin(x[s], q[s], q_offset[s], L0[s], *(a[s] for a in sec))
        p = k.p_transpose(k.h_transpose(k.local_force()[None]))[0]
        f = k.rotate(p[None])[0]
        W, c = k.modes()
        U = k.rotate(k.p_transpose(k.h_transpose(W)))  # (6, 12, m)
        g = k.rotate(k.g_rows())
        a = k.rotate(_skew_rows(p, True))
        b = k.rotate(k.p_transpose(_skew_rows(p, False)))
        left = np.concatenate([c[:, None] * U, -a, -g])  # (12, 12, m)
        right = np.concatenate([U, g, b])
        # sum_r left_r right_r^T, element index first (einsum: 2x faster here than a stacked np.matmul; NOT with
        # out=K_out[s], which takes a path over 10x slower in NumPy 2.4)
        K = np.einsum("rim,rjm->mij", left, right)
        for o, m in ((3, f[3:6]), (9, f[9:12])):  # + skew of the node-frame moments
            K[:, o + 0, o + 1] -= m[2]
            K[:, o + 0, o + 2] += m[1]
            K[:, o + 1, o + 0] += m[2]
            K[:, o + 1, o + 2] -= m[0]
            K[:, o + 2, o + 0] -= m[1]
            K[:, o + 2, o + 1] += m[0]
        f_out[s] = f.T
        K_out[s] = K
    return f_out, K_out


def crf_tangent(x, q, q_offset, L0, section: dict, chunk: int = 16384):
    """The CRF tangent ``(n, 12, 12)`` alone (the second output of :func:`crf_force_and_tangent`)."""
    return crf_force_and_tangent(x, q, q_offset, L0, section, chunk)[1]
