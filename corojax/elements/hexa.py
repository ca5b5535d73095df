"""Co-rotated hexahedra: Hexa8 (trilinear) and Hexa20 (quadratic serendipity).

The formulation (stiffness warping by the polar rotation of the centroid deformation gradient, tangents, mass)
is described in :mod:`.solid`; this module holds the shape functions, node orders and quadrature rules.

**Natural coordinates** ``xi = (xi, eta, zeta)`` in ``[-1, 1]^3``.

**Node order** (VTK ``VTK_HEXAHEDRON`` / ``VTK_QUADRATIC_HEXAHEDRON``, meshio ``hexahedron`` / ``hexahedron20``;
the corners are also Chrono's natural order): corners 0 ``(-,-,-)``, 1 ``(+,-,-)``, 2 ``(+,+,-)``, 3 ``(-,+,-)``,
4-7 the same at ``zeta = +1``; Hexa20 mid-edge nodes 8-19 on the edges ``(0,1), (1,2), (2,3), (3,0)`` (bottom),
``(4,5), (5,6), (6,7), (7,4)`` (top), ``(0,4), (1,5), (2,6), (3,7)`` (vertical). One table
(:data:`HEXA20_EDGES`) defines the order for the shape functions, hence for the stiffness, the mass and the
gravity loads alike (Chrono's Hexa20 stiffness and loads disagree on the vertical edges, brief pitfall 10).
Shape functions, with ``c_a`` the node's natural coordinates and ``p_i = 1 + c_ai xi_i``: Hexa8
``N_a = p_0 p_1 p_2 / 8``; Hexa20 corners ``N_a = p_0 p_1 p_2 (c_a . xi - 2) / 8``, mid-edge nodes (``c_am = 0``)
``N_a = (1 - xi_m^2) prod_{i != m} p_i / 4``.

**Rules.** Stiffness: Hexa8 2x2x2 Gauss, Hexa20 3x3x3 (both full integration: exactly 6 zero-energy modes;
exact for parallelepipeds, and they integrate ``det J B`` exactly on any straight-edged element, hence pass the
patch test on distorted meshes). Mass and gravity: Hexa8 3x3x3, Hexa20 4x4x4 (exact on any trilinear
geometry). Rotation: ``F`` at the centre ``xi = 0``, where hourglass modes do not contribute. Lumped mass:
row sums for Hexa8 (``rho V / 8`` per node of a parallelepiped), HRZ for Hexa20 (row sums give negative
corners, ``-rho V / 8`` and ``rho V / 6`` per mid-edge node on a parallelepiped; HRZ gives ``7 rho V / 248 =
0.028226 rho V`` per corner and ``2 rho V / 31 = 0.064516 rho V`` per mid-edge node).

**Departures from Chrono** (``shared/reference/chrono-brief.md`` section 2, pitfalls 9-11): the rotation is the
polar rotation of ``F`` instead of a face-centroid Gram-Schmidt frame; the stiffness is assembled once per call
(no accumulation); one node order for everything; consistent or HRZ-lumped mass instead of ``rho V / n``.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .solid import AbstractSolid, QuadratureRule, gauss_legendre_hexahedron

__all__ = ["Hexa8", "Hexa20", "HEXA20_EDGES"]

_CORNERS = np.array(
    [[-1.0, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]]
)

HEXA20_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7))
"""Corner pairs of the Hexa20 mid-edge nodes 8-19 (VTK order)."""

_HEXA20_NODES = np.concatenate([_CORNERS, [0.5 * (_CORNERS[i] + _CORNERS[j]) for i, j in HEXA20_EDGES]])


def _hex8_shape(xi, xp):
    return xp.stack([(1 + c[0] * xi[0]) * (1 + c[1] * xi[1]) * (1 + c[2] * xi[2]) / 8.0 for c in _CORNERS.tolist()])


def _hex8_dshape(xi, xp):
    rows = []
    for c in _CORNERS.tolist():
        p = [1 + c[i] * xi[i] for i in range(3)]
        rows.append(xp.stack([c[0] * p[1] * p[2], c[1] * p[0] * p[2], c[2] * p[0] * p[1]]) / 8.0)
    return xp.stack(rows)


def _hex20_shape(xi, xp):
    out = []
    for c in _HEXA20_NODES.tolist():
        p = [1 + c[i] * xi[i] for i in range(3)]
        if 0.0 not in c:
            out.append(p[0] * p[1] * p[2] * (c[0] * xi[0] + c[1] * xi[1] + c[2] * xi[2] - 2.0) / 8.0)
        else:
            m = c.index(0.0)
            i, j = [k for k in range(3) if k != m]
            out.append((1 - xi[m] ** 2) * p[i] * p[j] / 4.0)
    return xp.stack(out)


def _hex20_dshape(xi, xp):
    rows = []
    for c in _HEXA20_NODES.tolist():
        p = [1 + c[i] * xi[i] for i in range(3)]
        if 0.0 not in c:
            s = c[0] * xi[0] + c[1] * xi[1] + c[2] * xi[2] - 2.0
            d = [c[k] * p[(k + 1) % 3] * p[(k + 2) % 3] * (s + p[k]) / 8.0 for k in range(3)]
        else:
            m = c.index(0.0)
            d = []
            for k in range(3):
                if k == m:
                    i, j = [q for q in range(3) if q != m]
                    d.append(-0.5 * xi[m] * p[i] * p[j])
                else:
                    (o,) = [q for q in range(3) if q not in (m, k)]
                    d.append((1 - xi[m] ** 2) * c[k] * p[o] / 4.0)
        rows.append(xp.stack(d))
    return xp.stack(rows)


_CENTRE = np.zeros(3)


class Hexa8(AbstractSolid):
    """Trilinear co-rotated hexahedron (8 nodes, 24 dofs); see the module docstring for node order and rules."""

    n_nodes: ClassVar[int] = 8
    nodes_natural: ClassVar[np.ndarray] = _CORNERS
    centroid_natural: ClassVar[np.ndarray] = _CENTRE
    stiffness_rule: ClassVar[QuadratureRule] = QuadratureRule.build(*gauss_legendre_hexahedron(2), _hex8_shape, _hex8_dshape)
    mass_rule: ClassVar[QuadratureRule] = QuadratureRule.build(*gauss_legendre_hexahedron(3), _hex8_shape, _hex8_dshape)
    centroid_rule: ClassVar[QuadratureRule] = QuadratureRule.build(_CENTRE, [0.0], _hex8_shape, _hex8_dshape)
    lumping: ClassVar[str] = "row_sum"

    def shape_functions(self, xi: Float[Array, "3"]) -> Float[Array, "8"]:
        """Trilinear shape functions (8,)."""
        return _hex8_shape(xi, jnp)

    def shape_derivatives(self, xi: Float[Array, "3"]) -> Float[Array, "8 3"]:
        """``dN_a / dxi_j`` (8, 3)."""
        return _hex8_dshape(xi, jnp)


class Hexa20(AbstractSolid):
    """Serendipity co-rotated hexahedron (20 nodes, 60 dofs); see the module docstring for node order and rules."""

    n_nodes: ClassVar[int] = 20
    nodes_natural: ClassVar[np.ndarray] = _HEXA20_NODES
    centroid_natural: ClassVar[np.ndarray] = _CENTRE
    stiffness_rule: ClassVar[QuadratureRule] = QuadratureRule.build(*gauss_legendre_hexahedron(3), _hex20_shape, _hex20_dshape)
    mass_rule: ClassVar[QuadratureRule] = QuadratureRule.build(*gauss_legendre_hexahedron(4), _hex20_shape, _hex20_dshape)
    centroid_rule: ClassVar[QuadratureRule] = QuadratureRule.build(_CENTRE, [0.0], _hex20_shape, _hex20_dshape)
    lumping: ClassVar[str] = "hrz"

    def shape_functions(self, xi: Float[Array, "3"]) -> Float[Array, "20"]:
        """Serendipity shape functions (20,)."""
        return _hex20_shape(xi, jnp)

    def shape_derivatives(self, xi: Float[Array, "3"]) -> Float[Array, "20 3"]:
        """``dN_a / dxi_j`` (20, 3)."""
        return _hex20_dshape(xi, jnp)
