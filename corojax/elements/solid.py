"""Co-rotated isoparametric solids: the machinery shared by :mod:`.tetra` and :mod:`.hexa`.

Pure functions of ONE element with point nodes (3 translational dofs each); batching lives in
:mod:`corojax.assembly`. Every element family is a final ``equinox.Module`` without fields (``Tetra4()``,
``Hexa20()``, ...) whose class holds constant NumPy tables (shape functions and their natural derivatives at the
Gauss points); its methods take the rest positions ``X0`` ``(n, 3)``, the current positions ``x`` ``(n, 3)`` and a
:class:`~corojax.sections.Material`. Element vectors are node-major, ``(x_0, y_0, z_0, x_1, ...)`` (3n,),
in global axes.

**Rest stiffness** ``K0 = sum_g w_g |det J_g| B_g^T D B_g`` (textbook; none of Chrono's Tetra10 1/4 factor or
Hexa accumulation bugs, ``shared/reference/chrono-brief.md`` pitfalls 8-9). It is evaluated in the equivalent
isotropic index form ``K_ai,bj = int lambda N_a,i N_b,j + mu N_a,j N_b,i + mu delta_ij grad N_a . grad N_b``;
the tests compare it with ``B^T D B`` built independently. ``|det J|`` makes either handedness of the node
numbering acceptable (Chrono's demo tetrahedron is left-handed); ``det J`` must not change sign in the element.

**Co-rotation** (stiffness warping, Muller and Gross 2004). ``R`` is the rotation of the polar decomposition of
the deformation gradient at the element centroid, ``F = sum_a x_a (grad_X N_a)^T`` (:func:`polar_rotation`;
constant for Tetra4). Chrono uses the 4 corners for Tetra10 and a face-centroid Gram-Schmidt frame for hexahedra.
With node centroids ``xbar``, ``Xbar``, the local displacement is
``u_a = R^T (x_a - xbar) - (X0_a - Xbar)`` and the internal force is

    ``f = (I_n (x) R) K0 u``,

with the sign of :mod:`corojax.assembly`'s residual ``r = f_int - lam f_ext`` (``f = K0 (x - X0)`` to first
order at rest; Chrono's generalized force is ``-f``). The nonlinear residual is the assembled ``f(x)`` minus the
loads; its exact Jacobian is the consistent tangent below.

Subtracting the centroids is exact (``K0`` annihilates uniform translations) and avoids round-off when the
element is far from the origin; ``f`` is exactly objective: ``x -> Q x + t`` gives ``f -> (I (x) Q) f``, ``u`` and
the energy ``0.5 u^T K0 u`` unchanged, and zero force for any rigid motion of the rest shape.

**Force vs energy.** ``grad E = f - A^T m`` with ``A = dw/dx`` the spin of ``R`` and ``m = sum_a y_a x g_a``
the moment of the local nodal forces ``g = K0 u`` about the local node positions ``y_a = R^T (x_a - xbar)``.
For a homogeneous deformation ``m`` vanishes when ``R`` is the polar rotation and the material isotropic (strain
and stress commute), so for Tetra4 ``f`` IS the gradient of the energy (and its consistent tangent is
symmetric); for the other elements ``m`` is of second order in the strain, through the non-homogeneous
(bending, hourglass) modes. The tests report the difference.

**Tangents** (derivatives of ``f`` with respect to ``x``):

- :meth:`~AbstractSolid.warped_tangent`: ``(I (x) R) K0 (I (x) R)^T`` (Chrono's; symmetric; omits ``dR/dx``,
  so it is not consistent: its error is O(strain)).
- :meth:`~AbstractSolid.consistent_tangent`: the exact hand-derived tangent, ``K_w + (I (x) R) (K0 S_y - S_g)
  A`` with ``S_y``, ``S_g`` the stacked ``skew(y_a)``, ``skew(g_a)`` and ``A = dw/dx`` the spin of the polar
  rotation, ``A_b = M^{-1} skew(grad N_b) R^T``, ``M = tr(U) I - U``, ``U = R^T F``.
- :meth:`~AbstractSolid.autodiff_tangent`: ``jax.jacfwd`` of :meth:`~AbstractSolid.internal_force`.

**Mass** ``M_ab = int rho N_a N_b`` with a rule exact for straight-edged elements (3n, 3n) ``= kron(M_ab, I3)``.
Lumping: row sums for the linear elements, HRZ (diagonal of the consistent mass scaled to the total mass) for
the quadratic ones, whose row sums are negative at the corners (Tetra10 ``-rho V / 20``, Hexa20 ``-rho V / 8`` on
a parallelepiped). Chrono lumps ``rho V / n`` on every node. Gravity: the consistent ``int rho N_a g`` (the same
negative corner shares: correct for a consistent load, and what the consistent mass needs for a uniform free
fall) or, with ``lumped=True``, ``m_a g`` with the lumped masses (for lumped-mass dynamics).
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import rotations as rot
from ..sections import Material

__all__ = [
    "AbstractSolid",
    "QuadratureRule",
    "polar_rotation",
    "gauss_legendre_hexahedron",
    "collapsed_gauss_tetrahedron",
]

Matrix3 = Float[Array, "3 3"]
Nodes = Float[Array, "n 3"]
NodeVector = Float[Array, "3*n"]
NodeMatrix = Float[Array, "3*n 3*n"]
Scalar = Float[Array, ""]


# ----------------------------------------------------------------------------------------------------------------
# polar decomposition


def _det3(A: Float[Array, "*b 3 3"]) -> Float[Array, "*b"]:
    return (
        A[..., 0, 0] * (A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1])
        - A[..., 0, 1] * (A[..., 1, 0] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 0])
        + A[..., 0, 2] * (A[..., 1, 0] * A[..., 2, 1] - A[..., 1, 1] * A[..., 2, 0])
    )


def _inv3(A: Float[Array, "*b 3 3"]) -> Float[Array, "*b 3 3"]:
    """Closed-form inverse (adjugate / det) of 3x3 matrices: cheaper than LAPACK under vmap."""
    c0 = jnp.cross(A[..., 1, :], A[..., 2, :])
    c1 = jnp.cross(A[..., 2, :], A[..., 0, :])
    c2 = jnp.cross(A[..., 0, :], A[..., 1, :])
    adj = jnp.stack([c0, c1, c2], axis=-1)  # columns: A^{-1} = adj / det, adj[:, k] = row cross products
    return adj / _det3(A)[..., None, None]


@jax.custom_jvp
def polar_rotation(F: Matrix3) -> Matrix3:
    """Rotation ``R`` (det +1) of the polar decomposition ``F = R U``, robust for inverted elements.

    Value: ``R = W diag(1, 1, s) V^T`` from the SVD ``F = W Sigma V^T`` (singular values descending), with
    ``s = sign det F``. For ``det F > 0`` it is the polar factor (``U`` symmetric positive definite). For an
    inverted element (``det F < 0``) it is the rotation closest to ``F`` ("rotation-variant SVD", Irving et al.
    2004): the direction of the smallest stretch is flipped, ``U = R^T F`` is symmetric with one negative
    eigenvalue, and ``R`` is continuous as ``det F`` crosses 0. Chrono instead negates the orthogonal factor
    (``A = -Q``), a half turn away from the physical rotation for a slightly inverted element.

    Derivative: a custom JVP, exact wherever ``R`` is differentiable (SVD derivatives would be NaN at the
    repeated singular values of ``F = I``). With ``dR = R skew(w)``, ``F = R U`` gives
    ``R^T dF - dF^T R = skew(w) U + U skew(w) = skew((tr U I - U) w)``, so
    ``w = (tr U I - U)^{-1} axial(R^T dF - dF^T R)``. ``tr U I - U`` has eigenvalues ``u_i + u_j`` (i != j):
    positive unless two stretches vanish together (an element collapsed to a line) or, for an inverted element,
    the two smallest stretches are equal (the flipped direction is then ambiguous: a genuine branch point). Adding
    ``eps (1 + sum |U_ij|)`` to the diagonal (a relative change of ~1e-16 elsewhere) keeps the derivative finite
    (and huge) there, down to ``F = 0``.
    """
    return _polar_value(F)


def _polar_value(F):
    w, _, vt = jnp.linalg.svd(F)
    s = jnp.where(_det3(F) < 0.0, -jnp.ones((), F.dtype), jnp.ones((), F.dtype))
    flip = jnp.stack([jnp.ones((), F.dtype), jnp.ones((), F.dtype), s])
    return (w * flip[None, :]) @ vt


def _regularization(U):
    """``eps (1 + sum |U_ij|)``: relative for ordinary stretches, absolute (F is dimensionless) when F -> 0."""
    return jnp.finfo(U.dtype).eps * (1.0 + jnp.sum(jnp.abs(U)))


def _polar_spin(R, F, dF):
    """Spin ``w`` with ``dR = R skew(w)`` for a change ``dF`` of ``F = R U``."""
    U = R.T @ F
    U = 0.5 * (U + U.T)
    eye = jnp.eye(3, dtype=F.dtype)
    M = jnp.trace(U) * eye - U
    delta = _regularization(U)
    rhs = rot.axial(R.T @ dF - dF.T @ R)
    return _inv3(M + delta * eye) @ rhs


@polar_rotation.defjvp
def _polar_rotation_jvp(primals, tangents):
    (F,), (dF,) = primals, tangents
    R = polar_rotation(F)
    return R, R @ rot.skew(_polar_spin(R, F, dF))


# ----------------------------------------------------------------------------------------------------------------
# quadrature


@dataclasses.dataclass(frozen=True, eq=False)
class QuadratureRule:
    """A quadrature rule in natural coordinates with the shape-function tables of one element (NumPy constants).

    **Fields:** ``points`` ``(g, 3)``, ``weights`` ``(g,)``, ``N`` ``(g, n)`` shape functions and ``dN``
    ``(g, n, 3)`` their natural derivatives at the points.
    """

    points: np.ndarray
    weights: np.ndarray
    N: np.ndarray
    dN: np.ndarray

    @classmethod
    def build(cls, points, weights, shape: Callable, dshape: Callable) -> "QuadratureRule":
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        N = np.stack([shape(p, np) for p in points])
        dN = np.stack([dshape(p, np) for p in points])
        return cls(points, np.asarray(weights, dtype=np.float64), N, dN)


def gauss_legendre_hexahedron(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Tensor Gauss-Legendre rule on ``[-1, 1]^3`` with ``n`` points per direction (exact to degree 2n-1 in each)."""
    t, w = np.polynomial.legendre.leggauss(n)
    pts = np.stack(np.meshgrid(t, t, t, indexing="ij"), axis=-1).reshape(-1, 3)
    wts = np.einsum("i,j,k->ijk", w, w, w).reshape(-1)
    return pts, wts


def collapsed_gauss_tetrahedron(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Collapsed (Duffy) Gauss-Legendre rule on the unit tetrahedron ``xi, eta, zeta >= 0, xi + eta + zeta <= 1``.

    ``xi = a``, ``eta = (1 - a) b``, ``zeta = (1 - a)(1 - b) c`` with ``n`` Legendre points per direction on
    ``[0, 1]`` and Jacobian ``(1 - a)^2 (1 - b)``; positive weights, exact for polynomials of total degree
    ``2n - 3``. Weights sum to 1/6.
    """
    t, w = np.polynomial.legendre.leggauss(n)
    t, w = 0.5 * (t + 1.0), 0.5 * w
    a, b, c = np.meshgrid(t, t, t, indexing="ij")
    wa, wb, wc = np.meshgrid(w, w, w, indexing="ij")
    pts = np.stack([a, (1 - a) * b, (1 - a) * (1 - b) * c], axis=-1).reshape(-1, 3)
    wts = (wa * wb * wc * (1 - a) ** 2 * (1 - b)).reshape(-1)
    return pts, wts


# ----------------------------------------------------------------------------------------------------------------
# the element


def _cast(table: np.ndarray, like: Array) -> Array:
    return jnp.asarray(table, dtype=like.dtype)


class AbstractSolid(eqx.Module):
    """A co-rotated isoparametric solid element type (a class without fields; its tables are class constants).

    Subclasses (final): :class:`~corojax.elements.tetra.Tetra4`, :class:`~corojax.elements.tetra.Tetra10`,
    :class:`~corojax.elements.hexa.Hexa8`, :class:`~corojax.elements.hexa.Hexa20`. Arguments of the methods:

    - ``x``: current node positions ``(n, 3)``, global axes [length].
    - ``X0``: rest node positions ``(n, 3)``, global axes [length].
    - ``material``: a :class:`~corojax.sections.Material` with scalar fields.

    All methods are pure ``jax.numpy`` functions of one element (jit-, vmap- and autodiff-safe, differentiable
    with respect to ``x``, ``X0`` and the material) and keep the dtype of the positions; the material must have
    the same dtype.
    """

    n_nodes: eqx.AbstractClassVar[int]
    nodes_natural: eqx.AbstractClassVar[np.ndarray]  # (n, 3) natural coordinates of the nodes
    centroid_natural: eqx.AbstractClassVar[np.ndarray]  # (3,) where F (hence R) is evaluated
    stiffness_rule: eqx.AbstractClassVar[QuadratureRule]
    mass_rule: eqx.AbstractClassVar[QuadratureRule]
    centroid_rule: eqx.AbstractClassVar[QuadratureRule]  # one point, weight 0: the tables at the centroid
    lumping: eqx.AbstractClassVar[str]  # "row_sum" or "hrz"

    @abc.abstractmethod
    def shape_functions(self, xi: Float[Array, "3"]) -> Float[Array, " n"]:
        """Shape functions ``N_a(xi)`` at natural coordinates ``xi`` (n,)."""

    @abc.abstractmethod
    def shape_derivatives(self, xi: Float[Array, "3"]) -> Float[Array, "n 3"]:
        """Natural derivatives ``dN_a / dxi_j`` at ``xi`` (n, 3)."""

    # ------------------------------------------------------------------------------------------------------------
    # rest geometry

    def _check(self, *positions):
        for p in positions:
            if p.shape != (self.n_nodes, 3):
                raise ValueError(f"{type(self).__name__} expects positions of shape ({self.n_nodes}, 3), got {p.shape}")

    def _gradients(self, X0: Nodes, rule: QuadratureRule) -> tuple[Float[Array, "g n 3"], Float[Array, " g"]]:
        """Spatial gradients ``dN_a / dX`` at the rule's points (g, n, 3) and ``w_g |det J_g|`` (g,)."""
        dN = _cast(rule.dN, X0)
        J = jnp.einsum("ai,gaj->gij", X0, dN)  # J_ij = dX_i / dxi_j
        grads = jnp.einsum("gaj,gji->gai", dN, _inv3(J))
        return grads, _cast(rule.weights, X0) * jnp.abs(_det3(J))

    def volume(self, X0: Nodes) -> Scalar:
        """Rest volume ``int dV`` (exact for straight-edged elements) [length^3]."""
        self._check(X0)
        return jnp.sum(self._gradients(X0, self.mass_rule)[1])

    def stiffness(self, X0: Nodes, material: Material) -> NodeMatrix:
        """Rest (linear) stiffness ``K0 = sum_g w_g |det J_g| B_g^T D B_g`` (3n, 3n) [force/length]."""
        self._check(X0)
        grads, wdet = self._gradients(X0, self.stiffness_rule)
        GG = jnp.einsum("g,gai,gbj->aibj", wdet, grads, grads)  # int N_a,i N_b,j
        lap = jnp.einsum("aibi->ab", GG)
        eye = jnp.eye(3, dtype=X0.dtype)
        K = material.lame_lambda * GG + material.lame_mu * (
            jnp.transpose(GG, (0, 3, 2, 1)) + jnp.einsum("ab,ij->aibj", lap, eye)
        )
        n = self.n_nodes
        return K.reshape(3 * n, 3 * n)

    # ------------------------------------------------------------------------------------------------------------
    # co-rotation

    def deformation_gradient(self, x: Nodes, X0: Nodes) -> Matrix3:
        """Deformation gradient ``F = dx/dX`` at the element centroid (3, 3) (the identity at rest)."""
        self._check(x, X0)
        grads, _ = self._gradients(X0, self.centroid_rule)
        return x.T @ grads[0]

    def rotation(self, x: Nodes, X0: Nodes) -> Matrix3:
        """Co-rotated frame ``R`` (3, 3), local to global: :func:`polar_rotation` of the centroid ``F``."""
        return polar_rotation(self.deformation_gradient(x, X0))

    def _corotate(self, x, X0):
        self._check(x, X0)
        grads_c, _ = self._gradients(X0, self.centroid_rule)
        F = x.T @ grads_c[0]
        R = polar_rotation(F)
        y = (x - jnp.mean(x, axis=0, keepdims=True)) @ R  # rows R^T (x_a - xbar)
        u = y - (X0 - jnp.mean(X0, axis=0, keepdims=True))
        return R, F, grads_c[0], y, u

    def local_displacement(self, x: Nodes, X0: Nodes) -> Nodes:
        """Local displacements ``u_a = R^T (x_a - xbar) - (X0_a - Xbar)`` (n, 3), co-rotated axes [length]."""
        return self._corotate(x, X0)[4]

    def _local_stress(self, u, X0, material):
        """Strains and stresses (g, 3, 3) of the local displacement field at the stiffness Gauss points."""
        grads, wdet = self._gradients(X0, self.stiffness_rule)
        H = jnp.einsum("ai,gaj->gij", u, grads)
        eps = 0.5 * (H + jnp.swapaxes(H, 1, 2))
        eye = jnp.eye(3, dtype=u.dtype)
        tr = jnp.trace(eps, axis1=1, axis2=2)
        sigma = material.lame_lambda * tr[:, None, None] * eye[None] + 2.0 * material.lame_mu * eps
        return grads, wdet, eps, sigma

    def _local_force(self, u, X0, material):
        """``K0 u`` without forming ``K0``: ``g_a = sum_g w |det J| sigma_g grad N_a`` (n, 3)."""
        grads, wdet, _, sigma = self._local_stress(u, X0, material)
        return jnp.einsum("g,gij,gaj->ai", wdet, sigma, grads)

    def internal_force(self, x: Nodes, X0: Nodes, material: Material) -> NodeVector:
        """Co-rotated internal force ``f = (I (x) R) K0 u`` (3n,), global axes [force].

        Equilibrium is ``f(x) = f_ext``; ``f = K0 (x - X0)`` to first order at rest.
        """
        R, _, _, _, u = self._corotate(x, X0)
        g = self._local_force(u, X0, material)
        return (g @ R.T).reshape(-1)

    def strain_energy(self, x: Nodes, X0: Nodes, material: Material) -> Scalar:
        """Strain energy ``0.5 u^T K0 u`` of the local displacements [force * length]."""
        u = self._corotate(x, X0)[4]
        _, wdet, eps, sigma = self._local_stress(u, X0, material)
        return 0.5 * jnp.einsum("g,gij,gij->", wdet, sigma, eps)

    def energy_gradient(self, x: Nodes, X0: Nodes, material: Material) -> NodeVector:
        """``jax.grad`` of :meth:`strain_energy` with respect to ``x`` (3n,)."""
        return jax.grad(self.strain_energy)(x, X0, material).reshape(-1)

    def strain_stress(self, x: Nodes, X0: Nodes, material: Material) -> tuple[Matrix3, Matrix3]:
        """Small strain and stress of the co-rotated displacement at the centroid, rotated to global axes.

        **Returns:** ``(R eps R^T, R sigma R^T)``, each (3, 3) (tensor shears, not engineering) [-], [force/length^2].
        """
        R, _, grads_c, _, u = self._corotate(x, X0)
        H = u.T @ grads_c
        eps = 0.5 * (H + H.T)
        sigma = material.lame_lambda * jnp.trace(eps) * jnp.eye(3, dtype=x.dtype) + 2.0 * material.lame_mu * eps
        return R @ eps @ R.T, R @ sigma @ R.T

    # ------------------------------------------------------------------------------------------------------------
    # linear (non-corotated) kinematics: ``Scene.build(kinematics="linear")``

    def linear_internal_force(self, x: Nodes, X0: Nodes, material: Material) -> NodeVector:
        """Internal force of linear elasticity, ``f = K0 (x - X0)`` (3n,), global axes [force]: no rotation
        extraction. Its tangent is the constant :meth:`stiffness`; a rigid rotation by ``a`` is not force-free
        (order ``a^2``)."""
        self._check(x, X0)
        return self._local_force(x - X0, X0, material).reshape(-1)

    def linear_strain_energy(self, x: Nodes, X0: Nodes, material: Material) -> Scalar:
        """Strain energy of linear elasticity ``0.5 (x - X0)^T K0 (x - X0)`` [force * length]."""
        self._check(x, X0)
        _, wdet, eps, sigma = self._local_stress(x - X0, X0, material)
        return 0.5 * jnp.einsum("g,gij,gij->", wdet, sigma, eps)

    # ------------------------------------------------------------------------------------------------------------
    # tangents

    def _warp(self, R, K4):
        return jnp.einsum("ip,apbq,jq->aibj", R, K4, R)

    def warped_tangent(self, x: Nodes, X0: Nodes, material: Material) -> NodeMatrix:
        """Stiffness-warping tangent ``(I (x) R) K0 (I (x) R)^T`` (3n, 3n), as Chrono; omits ``dR/dx``."""
        n = self.n_nodes
        R = self.rotation(x, X0)
        K4 = self.stiffness(X0, material).reshape(n, 3, n, 3)
        return self._warp(R, K4).reshape(3 * n, 3 * n)

    def consistent_tangent(self, x: Nodes, X0: Nodes, material: Material) -> NodeMatrix:
        """Exact tangent ``df/dx`` (3n, 3n): the warped tangent plus the terms of the rotation's spin.

        ``K = K_w + (I (x) R) (K0 S_y - S_g) A`` with ``S_y = [skew(y_a)]``, ``S_g = [skew(g_a)]`` (3n, 3),
        ``g = K0 u``, and ``A`` (3, 3n) the spin of :func:`polar_rotation`, ``A_b = M^{-1} skew(grad N_b) R^T``,
        ``M = tr(U) I - U``. Not symmetric in general (symmetric for Tetra4, whose force is an energy gradient).
        """
        n = self.n_nodes
        R, F, grad_c, y, u = self._corotate(x, X0)
        K4 = self.stiffness(X0, material).reshape(n, 3, n, 3)
        g = jnp.einsum("apbq,bq->ap", K4, u)
        skew = jax.vmap(rot.skew)
        C = jnp.einsum("apbq,bqr->apr", K4, skew(y)) - skew(g)  # (n, 3, 3)
        U = R.T @ F
        U = 0.5 * (U + U.T)
        eye = jnp.eye(3, dtype=x.dtype)
        Minv = _inv3(jnp.trace(U) * eye - U + _regularization(U) * eye)
        A = jnp.einsum("rs,bst,jt->rbj", Minv, skew(grad_c), R)  # (3, n, 3)
        K = self._warp(R, K4) + jnp.einsum("ip,apr,rbj->aibj", R, C, A)
        return K.reshape(3 * n, 3 * n)

    def stiffness_damping_force(self, x: Nodes, v: Nodes, X0: Nodes, material: Material) -> NodeVector:
        """Stiffness-proportional damping per unit coefficient, ``(du/dx)^T K0 (du/dx) v`` (3n,) [force / time]:
        ``K0`` acting on the rate of the local displacements ``u`` (:meth:`local_displacement`), so rigid motions
        are not damped and the dissipated power ``c_K u'^T K0 u'`` is never negative. ``v`` (n, 3) global axes."""
        u_of = lambda xx: self.local_displacement(xx, X0).reshape(-1)  # noqa: E731
        u_dot = jax.jvp(u_of, (x,), (v,))[1]
        return jax.vjp(u_of, x)[1](self.stiffness(X0, material) @ u_dot)[0].reshape(-1)

    def autodiff_tangent(self, x: Nodes, X0: Nodes, material: Material) -> NodeMatrix:
        """``jax.jacfwd`` of :meth:`internal_force` with respect to ``x`` (3n, 3n)."""
        n = self.n_nodes
        return jax.jacfwd(self.internal_force)(x, X0, material).reshape(3 * n, 3 * n)

    # ------------------------------------------------------------------------------------------------------------
    # inertia and gravity

    def _scalar_mass(self, X0):
        """Unit-density consistent mass ``int N_a N_b dV`` (n, n) and ``int N_a dV`` (n,)."""
        _, wdet = self._gradients(X0, self.mass_rule)
        N = _cast(self.mass_rule.N, X0)
        return jnp.einsum("g,ga,gb->ab", wdet, N, N), wdet @ N

    def consistent_mass(self, X0: Nodes, material: Material) -> NodeMatrix:
        """Consistent mass ``kron(int rho N_a N_b dV, I3)`` (3n, 3n), same dof order as the stiffness [mass]."""
        self._check(X0)
        m, _ = self._scalar_mass(X0)
        n = self.n_nodes
        M = material.density * jnp.einsum("ab,ij->aibj", m, jnp.eye(3, dtype=X0.dtype))
        return M.reshape(3 * n, 3 * n)

    def _lumped_scalar(self, X0):
        m, _ = self._scalar_mass(X0)
        if self.lumping == "row_sum":
            return jnp.sum(m, axis=1)
        d = jnp.diagonal(m)
        return d * (jnp.sum(m) / jnp.sum(d))  # HRZ

    def lumped_mass(self, X0: Nodes, material: Material) -> NodeVector:
        """Diagonal lumped mass (3n,): row sums (linear elements) or HRZ (quadratic), all positive [mass]."""
        self._check(X0)
        return jnp.repeat(material.density * self._lumped_scalar(X0), 3)

    def gravity_load(
        self, X0: Nodes, material: Material, g: Float[ArrayLike, "3"], lumped: bool = False
    ) -> NodeVector:
        """Nodal loads of the body force ``rho g`` (3n,) [force].

        ``lumped=False``: consistent ``int rho N_a g dV`` (corners of Tetra10 / Hexa20 get negative shares);
        ``lumped=True``: ``m_a g`` with :meth:`lumped_mass` (all shares along ``g``).
        """
        self._check(X0)
        g = jnp.asarray(g, dtype=X0.dtype)
        w = self._lumped_scalar(X0) if lumped else self._scalar_mass(X0)[1]
        return (material.density * w[:, None] * g[None, :]).reshape(-1)
