"""Co-rotated tetrahedra: Tetra4 (linear) and Tetra10 (quadratic).

The formulation (stiffness warping by the polar rotation of the centroid deformation gradient, tangents, mass)
is described in :mod:`.solid`; this module holds the shape functions, node orders and quadrature rules.

**Natural coordinates** ``xi = (xi, eta, zeta)`` on the unit tetrahedron ``xi, eta, zeta >= 0``,
``xi + eta + zeta <= 1``; barycentric coordinates ``L = (1 - xi - eta - zeta, xi, eta, zeta)``.

**Node order** (VTK ``VTK_TETRA`` / ``VTK_QUADRATIC_TETRA``, meshio ``tetra`` / ``tetra10``, and Chrono's
``ChElementTetraCorot_10``): corners 0-3 at ``L_0 .. L_3 = 1``; Tetra10 mid-edge nodes 4-9 on the edges
``(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)``. Shape functions: ``N_i = L_i`` (Tetra4); ``N_i = L_i (2 L_i - 1)``
at the corners and ``N_ij = 4 L_i L_j`` at the mid-edge nodes (Tetra10).

**Rules.** Tetra4: stiffness by one point (exact: constant strain), mass by the 4-point rule (degree 2: exact).
Tetra10: stiffness by the 4-point rule ``(0.58541020, 0.13819660)`` (degree 2: exact for straight edges, where
``B`` is linear), mass and gravity by a 64-point collapsed Gauss rule of degree 5 (exact for straight edges,
where ``N_a N_b`` is of degree 4). Tetra10 rotation: ``F`` at the centroid of the quadratic field (Chrono uses the
four corners only, i.e. the linear tetrahedron); the two agree for straight-edged elements under homogeneous
deformations. Lumped mass: ``rho V / 4`` per node (Tetra4); HRZ for Tetra10, ``rho V / 36`` per corner and
``4 rho V / 27`` per mid-edge node for straight edges (row sums would give ``-rho V / 20`` and ``rho V / 5``;
Chrono puts ``rho V / 10`` on every node).

**Departures from Chrono** (``shared/reference/chrono-brief.md`` section 2, pitfalls 8 and 11): the Tetra10 stiffness is
the textbook one (Chrono's is a quarter of it), the rotation of an inverted element flips its smallest stretch
instead of negating the orthogonal factor, the mass is consistent or HRZ-lumped, gravity is consistent (or lumped
on request) instead of a one-point rule.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .solid import AbstractSolid, QuadratureRule, collapsed_gauss_tetrahedron

__all__ = ["Tetra4", "Tetra10", "TETRA10_EDGES"]

TETRA10_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))
"""Corner pairs of the Tetra10 mid-edge nodes 4-9."""

# d L_i / d xi_j (4, 3)
_DL = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def _bary(xi, xp):
    return xp.stack([1.0 - xi[0] - xi[1] - xi[2], xi[0], xi[1], xi[2]])


def _tet4_shape(xi, xp):
    return _bary(xi, xp)


def _tet4_dshape(xi, xp):
    return xp.asarray(_DL, dtype=xi.dtype)


def _tet10_shape(xi, xp):
    L = _bary(xi, xp)
    corners = [L[i] * (2.0 * L[i] - 1.0) for i in range(4)]
    mids = [4.0 * L[i] * L[j] for i, j in TETRA10_EDGES]
    return xp.stack(corners + mids)


def _tet10_dshape(xi, xp):
    L = _bary(xi, xp)
    dL = xp.asarray(_DL, dtype=xi.dtype)
    corners = [(4.0 * L[i] - 1.0) * dL[i] for i in range(4)]
    mids = [4.0 * (L[j] * dL[i] + L[i] * dL[j]) for i, j in TETRA10_EDGES]
    return xp.stack(corners + mids)


_A, _B = (5.0 + 3.0 * np.sqrt(5.0)) / 20.0, (5.0 - np.sqrt(5.0)) / 20.0  # 0.5854101966, 0.1381966011
_FOUR_POINT = (
    np.array([[_B, _B, _B], [_A, _B, _B], [_B, _A, _B], [_B, _B, _A]]),
    np.full(4, 1.0 / 24.0),
)
_CENTROID = np.full(3, 0.25)


class Tetra4(AbstractSolid):
    """Linear co-rotated tetrahedron (4 nodes, 12 dofs); see the module docstring for node order and rules."""

    n_nodes: ClassVar[int] = 4
    nodes_natural: ClassVar[np.ndarray] = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    centroid_natural: ClassVar[np.ndarray] = _CENTROID
    stiffness_rule: ClassVar[QuadratureRule] = QuadratureRule.build(_CENTROID, [1.0 / 6.0], _tet4_shape, _tet4_dshape)
    mass_rule: ClassVar[QuadratureRule] = QuadratureRule.build(*_FOUR_POINT, _tet4_shape, _tet4_dshape)
    centroid_rule: ClassVar[QuadratureRule] = QuadratureRule.build(_CENTROID, [0.0], _tet4_shape, _tet4_dshape)
    lumping: ClassVar[str] = "row_sum"

    def shape_functions(self, xi: Float[Array, "3"]) -> Float[Array, "4"]:
        """``N = L`` (4,)."""
        return _tet4_shape(xi, jnp)

    def shape_derivatives(self, xi: Float[Array, "3"]) -> Float[Array, "4 3"]:
        """``dN_a / dxi_j`` (4, 3), constant."""
        return _tet4_dshape(xi, jnp)


class Tetra10(AbstractSolid):
    """Quadratic co-rotated tetrahedron (10 nodes, 30 dofs); see the module docstring for node order and rules."""

    n_nodes: ClassVar[int] = 10
    nodes_natural: ClassVar[np.ndarray] = np.concatenate(
        [Tetra4.nodes_natural, [0.5 * (Tetra4.nodes_natural[i] + Tetra4.nodes_natural[j]) for i, j in TETRA10_EDGES]]
    )
    centroid_natural: ClassVar[np.ndarray] = _CENTROID
    stiffness_rule: ClassVar[QuadratureRule] = QuadratureRule.build(*_FOUR_POINT, _tet10_shape, _tet10_dshape)
    mass_rule: ClassVar[QuadratureRule] = QuadratureRule.build(*collapsed_gauss_tetrahedron(4), _tet10_shape, _tet10_dshape)
    centroid_rule: ClassVar[QuadratureRule] = QuadratureRule.build(_CENTROID, [0.0], _tet10_shape, _tet10_dshape)
    lumping: ClassVar[str] = "hrz"

    def shape_functions(self, xi: Float[Array, "3"]) -> Float[Array, "10"]:
        """Quadratic shape functions (10,): corners ``L_i (2 L_i - 1)``, mid-edge nodes ``4 L_i L_j``."""
        return _tet10_shape(xi, jnp)

    def shape_derivatives(self, xi: Float[Array, "3"]) -> Float[Array, "10 3"]:
        """``dN_a / dxi_j`` (10, 3)."""
        return _tet10_dshape(xi, jnp)
