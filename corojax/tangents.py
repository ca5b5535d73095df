"""Tangent strategies: how the solvers obtain element stiffness matrices.

Passed to the solvers as ``tangent=...``, like diffrax passes solvers (default :class:`ExactTangent`). The Newton
equilibrium does not depend on the choice (the residual is always the element force of eq. 7); only the
convergence rate does. Gradients by implicit differentiation always use the exact derivative of the
residual.

Every strategy has a beam path (``beam``) and a solid path (``solid``, any element of
:mod:`corojax.elements.tetra` / :mod:`corojax.elements.hexa`): the CRF strategies use Chrono's stiffness-warping
tangent ``R K0 R^T`` for solids (symmetric, omits ``dR/dx``), :class:`AutodiffTangent` the exact ``jax.jacfwd``
of the solid's co-rotated force (equal to the hand-derived
:meth:`~corojax.elements.solid.AbstractSolid.consistent_tangent` to round-off: ``tests/_solid_checks.py`` per
element, ``tests/test_solid_scene.py`` on a twisted block).

With linear kinematics (``Scene.build(kinematics="linear")``) the solvers call ``linear_beam_force_and_tangent``
and ``linear_solid`` instead: :class:`CRFTangent` gives the exact hand-derived tangent of the linear beam force,
:class:`SymmetricCRFTangent` (and the default of :class:`AbstractTangent`) its constant symmetric rest stiffness,
:class:`AutodiffTangent` ``jax.jacfwd``; for solids the tangent is the constant ``K0`` (autodiff: ``jacfwd``).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
from jaxtyping import Array, Float

from .elements import beam
from .elements.solid import AbstractSolid
from .sections import BeamSection, Material

__all__ = ["AbstractTangent", "CRFTangent", "SymmetricCRFTangent", "AutodiffTangent", "ExactTangent", "BY_NAME"]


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

    def linear_beam_force_and_tangent(
        self,
        x: Float[Array, "2 3"],
        q: Float[Array, "2 4"],
        x0: Float[Array, "2 3"],
        q0: Float[Array, "2 4"],
        ref: beam.BeamReference,
        section: BeamSection,
    ) -> tuple[Float[Array, "12"], Float[Array, "12 12"]]:
        """Linear kinematics (``Scene.build(kinematics="linear")``): the force of
        :func:`~corojax.elements.beam.linear_internal_force` (12,) and a tangent (12, 12). This default: the constant
        symmetric ``K_global`` (:func:`~corojax.elements.beam.linear_stiffness`); ``x0``, ``q0`` the rest nodes."""
        return beam.linear_force_and_tangent(x, q, x0, q0, ref, section, exact=False)

    def linear_solid(
        self, element: AbstractSolid, x: Float[Array, "n 3"], X0: Float[Array, "n 3"], material: Material
    ) -> Float[Array, "3*n 3*n"]:
        """Linear kinematics: tangent of ``K0 (x - X0)``, the constant rest stiffness ``K0`` (3n, 3n)."""
        return element.stiffness(X0, material)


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

    def linear_beam_force_and_tangent(self, x, q, x0, q0, ref, section):
        """Linear kinematics: the exact hand-derived tangent ``K_global B`` (``exact=True`` of
        :func:`~corojax.elements.beam.linear_force_and_tangent`; non-symmetric away from rest)."""
        return beam.linear_force_and_tangent(x, q, x0, q0, ref, section, exact=True)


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

    def linear_beam_force_and_tangent(self, x, q, x0, q0, ref, section):
        """Linear kinematics: ``jax.jacfwd`` of the linear force."""
        return beam.linear_autodiff_force_and_tangent(x, q, x0, q0, ref, section)

    def linear_solid(self, element, x, X0, material):
        """Linear kinematics: ``jax.jacfwd`` of ``K0 (x - X0)`` (equal to ``K0`` to round-off)."""
        n = element.n_nodes
        return jax.jacfwd(element.linear_internal_force)(x, X0, material).reshape(3 * n, 3 * n)


class ExactTangent(AutodiffTangent):
    """The exact derivative of the beam force, as :class:`AutodiffTangent`, assembled by hand
    (:func:`~corojax.elements.beam.exact_force_and_tangent`: the chain rule through the floating frame's spin
    ``Gamma`` and the local rotations). The same matrix to round-off and so the same Newton iterates, at a fraction
    of the per-element cost (measured: 4.4 against 66 us per element and evaluation of force and tangent, 10,000
    strained elements; ``benchmarks/tangent_cost.py``). Solids and linear kinematics as :class:`AutodiffTangent`.
    The default tangent of :func:`~corojax.solve_static`, :func:`~corojax.arc_length`, :class:`~corojax.HHT`
    and :func:`~corojax.modes`."""

    def beam(self, x, q, ref, section):
        return beam.exact_force_and_tangent(x, q, ref, section)[1]

    def beam_force_and_tangent(self, x, q, ref, section):
        return beam.exact_force_and_tangent(x, q, ref, section)


BY_NAME: dict[str, AbstractTangent] = {
    "exact": ExactTangent(),
    "autodiff": AutodiffTangent(),
    "crf": CRFTangent(),
    "symmetric": SymmetricCRFTangent(),
}
"""The built-in strategies by the names of ``corojax run --tangent`` and a scene file's ``[analysis] tangent``."""
