"""Tangent strategies: how the solvers obtain element stiffness matrices.

Passed to the solvers as ``tangent=...``, like diffrax passes solvers. The Newton equilibrium does not depend on
the choice (the residual is always the element force of eq. 7); only the convergence rate does. Gradients by
implicit differentiation always use the exact (autodiff) derivative of the residual.

Every strategy has a beam path (``beam``) and a solid path (``solid``, any element of
:mod:`corojax.elements.tetra` / :mod:`corojax.elements.hexa`): the CRF strategies use Chrono's stiffness-warping
tangent ``R K0 R^T`` for solids (symmetric, omits ``dR/dx``), :class:`AutodiffTangent` the exact ``jax.jacfwd``
of the solid's co-rotated force (equal to the hand-derived
:meth:`~corojax.elements.solid.AbstractSolid.consistent_tangent` to round-off: ``tests/_solid_checks.py`` per
element, ``tests/test_solid_scene.py`` on a twisted block).
"""

from __future__ import annotations

import abc

import equinox as eqx
from jaxtyping import Array, Float

from .elements import beam
from .elements.solid import AbstractSolid
from .sections import BeamSection, Material

__all__ = ["AbstractTangent", "CRFTangent", "SymmetricCRFTangent", "AutodiffTangent"]


class AbstractTangent(eqx.Module):
    """Interface: ``beam(x (2,3), q (2,4), ref, section) -> (12, 12)`` element tangent in ``(dx, dphi)``;
    ``solid(element, x (n,3), X0 (n,3), material) -> (3n, 3n)`` solid element tangent in ``dx``."""

    symmetric: eqx.AbstractVar[bool]

    @abc.abstractmethod
    def beam(
        self, x: Float[Array, "2 3"], q: Float[Array, "2 4"], ref: beam.BeamReference, section: BeamSection
    ) -> Float[Array, "12 12"]:
        raise NotImplementedError

    @abc.abstractmethod
    def solid(
        self, element: AbstractSolid, x: Float[Array, "n 3"], X0: Float[Array, "n 3"], material: Material
    ) -> Float[Array, "3*n 3*n"]:
        raise NotImplementedError

    def beam_force_and_tangent(
        self, x: Float[Array, "2 3"], q: Float[Array, "2 4"], ref: beam.BeamReference, section: BeamSection
    ) -> tuple[Float[Array, "12"], Float[Array, "12 12"]]:
        """Element internal force (12,) and tangent (12, 12) together (Newton needs both at every state). This
        default calls :func:`~corojax.elements.beam.internal_force` and :meth:`beam`; the built-in tangents
        share the force's work."""
        return beam.internal_force(x, q, ref, section), self.beam(x, q, ref, section)


class CRFTangent(AbstractTangent):
    """Hand-derived consistent CRF tangent of eq. (9), ``K_GM - K_GR - K_GP`` (+ ``K_GH`` if ``geometric_H``).

    Non-symmetric. ``geometric_H=False`` by default, as in the white paper (its effect is small: measured in
    ``tests/test_beam.py``).
    """

    geometric_H: bool = eqx.field(static=True, default=False)
    symmetric: bool = eqx.field(static=True, default=False, init=False)

    def beam(self, x, q, ref, section):
        return beam.crf_tangent(x, q, ref, section, geometric_H=self.geometric_H)

    def solid(self, element, x, X0, material):
        """Stiffness warping ``R K0 R^T`` (Chrono's)."""
        return element.warped_tangent(x, X0, material)

    def beam_force_and_tangent(self, x, q, ref, section):
        return beam.crf_force_and_tangent(x, q, ref, section, geometric_H=self.geometric_H)


class SymmetricCRFTangent(AbstractTangent):
    """Symmetrized CRF tangent (white paper, after eq. 9): exactly symmetric, slightly inexact."""

    symmetric: bool = eqx.field(static=True, default=True, init=False)

    def beam(self, x, q, ref, section):
        return beam.symmetric_crf_tangent(x, q, ref, section)

    def solid(self, element, x, X0, material):
        """Stiffness warping ``R K0 R^T`` (Chrono's; symmetric)."""
        return element.warped_tangent(x, X0, material)

    def beam_force_and_tangent(self, x, q, ref, section):
        return beam.symmetric_crf_force_and_tangent(x, q, ref, section)


class AutodiffTangent(AbstractTangent):
    """``jax.jacfwd`` of the element force: the exact derivative of the residual (quadratic Newton)."""

    symmetric: bool = eqx.field(static=True, default=False, init=False)

    def beam(self, x, q, ref, section):
        return beam.autodiff_tangent(x, q, ref, section)

    def solid(self, element, x, X0, material):
        """``jax.jacfwd`` of the co-rotated force (includes ``dR/dx``)."""
        return element.autodiff_tangent(x, X0, material)

    def beam_force_and_tangent(self, x, q, ref, section):
        return beam.autodiff_force_and_tangent(x, q, ref, section)
