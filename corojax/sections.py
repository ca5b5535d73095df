"""Beam cross sections: elastic and inertial constants of a prismatic Euler-Bernoulli beam.

Section axes are the element's local axes: x along the beam, y the "up" direction given when the beam is
created, z = x cross y. ``Iy`` is the second moment of area about local y (it resists bending in the local
x-z plane, i.e. deflection along z), ``Iz`` about local z (deflection along y, i.e. along "up").
Units are whatever consistent system the user chooses (e.g. N, m, kg).

:class:`Material` holds the isotropic linear elastic constants of the co-rotated solid elements
(:mod:`corojax.elements.tetra`, :mod:`corojax.elements.hexa`); ``SolidMaterial`` is the same class (its first name).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

__all__ = ["BeamSection", "Material", "SolidMaterial", "rectangle_torsion_constant", "INERTIA_FIELDS"]

INERTIA_FIELDS = ("rho_A", "rho_Ix", "rho_Iy", "rho_Iz")
"""The :class:`BeamSection` inertia constants that NaN leaves unset (then taken from ``density`` and the geometry)."""

Scalar = Float[Array, ""]


def _as_float(v: ArrayLike) -> Array:
    v = jnp.asarray(v)
    if not jnp.issubdtype(v.dtype, jnp.floating):
        v = v.astype(jnp.result_type(float))
    return v


def _given_or(value: Array, default: Array) -> Array:
    """``value`` where it is not NaN, else ``default`` (an unset inertia constant)."""
    return jnp.where(jnp.isnan(value), default, value)


def rectangle_torsion_constant(a: ArrayLike, b: ArrayLike, terms: int = 50) -> Array:
    """St-Venant torsion constant of a solid a x b rectangle (not the polar moment).

    Exact series (Timoshenko & Goodier): with ``a >= b``,
    ``J = a b^3 / 3 * [1 - 192/pi^5 * (b/a) * sum_{n odd} tanh(n pi a / (2 b)) / n^5]``.
    For a square, ``J = 0.140577 a^4`` (the polar moment would be ``a^4/6``). Differentiable in a and b.
    """
    a = _as_float(a)
    b = _as_float(b)
    long = jnp.maximum(a, b)
    short = jnp.minimum(a, b)
    n = jnp.arange(1, 2 * terms, 2, dtype=long.dtype)
    ratio = long / short
    s = jnp.sum(jnp.tanh(n * (jnp.pi / 2.0) * ratio) / n**5)
    return long * short**3 / 3.0 * (1.0 - 192.0 / jnp.pi**5 / ratio * s)


class BeamSection(eqx.Module):
    """Constants of a beam section (all scalars, or arrays of one value per element).

    **Fields:**
    - ``E``: Young's modulus [force/length^2].
    - ``G``: shear modulus [force/length^2].
    - ``A``: area [length^2].
    - ``Iy``, ``Iz``: second moments of area about local y and z [length^4].
    - ``J``: St-Venant torsion constant [length^4].
    - ``density``: mass density [mass/length^3] (0 is allowed for statics).
    - ``rho_A``: mass per length [mass/length]; NaN (default): ``density A``.
    - ``rho_Ix``, ``rho_Iy``, ``rho_Iz``: mass moments of inertia per length about local x, y, z
      [mass length]; NaN (default): ``density (Iy + Iz)``, ``density Iy``, ``density Iz``.

    The four ``rho_*`` constants decouple the inertia from the stiffness geometry (a beam whose section carries
    non-structural mass, or the classical dynamic benchmarks such as Simo and Vu-Quoc's, which give ``EA``, ``EI``
    and ``rho A``, ``rho I`` independently; Chrono's ``ChBeamSectionEulerAdvancedGeneric`` / ``Rayleigh``
    sections); set them with :meth:`with_inertia`. The mass, the weight and the kinetic energy read them through
    :attr:`mass_per_length` and :attr:`rotary_inertia`. Given values must be finite and >= 0.
    """

    E: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    G: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    A: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    Iy: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    Iz: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    J: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    # defaults in __init__
    density: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    rho_A: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    rho_Ix: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    rho_Iy: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    rho_Iz: Float[Array, "*batch"] = eqx.field(converter=_as_float)

    def __init__(self, E, G, A, Iy, Iz, J, density=0.0, rho_A=math.nan, rho_Ix=math.nan, rho_Iy=math.nan,
                 rho_Iz=math.nan):
        self.E, self.G, self.A, self.Iy, self.Iz, self.J = E, G, A, Iy, Iz, J
        # per-element arrays of the stiffness constants: a scalar density or rho_* (e.g. a default) takes their
        # shape, so that the section maps under vmap like its stiffness
        shape = jnp.broadcast_shapes(*(np.shape(v) for v in (E, G, A, Iy, Iz, J)))

        def like(v):
            return jnp.broadcast_to(_as_float(v), shape) if shape and np.ndim(v) == 0 else v

        self.density = like(density)
        self.rho_A, self.rho_Ix, self.rho_Iy, self.rho_Iz = (like(v) for v in (rho_A, rho_Ix, rho_Iy, rho_Iz))

    @property
    def mass_per_length(self) -> Float[Array, "*batch"]:
        """``rho_A`` where given, else ``density A`` [mass/length]."""
        return _given_or(self.rho_A, self.density * self.A)

    @property
    def rotary_inertia(self) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"], Float[Array, "*batch"]]:
        """Mass moments of inertia per length about local x, y, z [mass length]: ``rho_Ix``, ``rho_Iy``, ``rho_Iz``
        where given, else ``density (Iy + Iz)``, ``density Iy``, ``density Iz``."""
        rho = self.density
        return (
            _given_or(self.rho_Ix, rho * (self.Iy + self.Iz)),
            _given_or(self.rho_Iy, rho * self.Iy),
            _given_or(self.rho_Iz, rho * self.Iz),
        )

    def with_inertia(self, rho_A=math.nan, rho_Ix=math.nan, rho_Iy=math.nan, rho_Iz=math.nan) -> "BeamSection":
        """This section with the given mass per length and rotary inertias per length (NaN, the default of each:
        from ``density`` and the geometry); the stiffness is unchanged."""
        return dataclasses.replace(self, rho_A=rho_A, rho_Ix=rho_Ix, rho_Iy=rho_Iy, rho_Iz=rho_Iz)

    @property
    def EA(self):
        return self.E * self.A

    @property
    def GJ(self):
        return self.G * self.J

    @property
    def EIy(self):
        return self.E * self.Iy

    @property
    def EIz(self):
        return self.E * self.Iz

    @classmethod
    def rectangle(cls, E, nu, width, height, density=0.0) -> "BeamSection":
        """Solid rectangle: ``height`` along local y ("up"), ``width`` along local z.

        ``A = w h``, ``Iz = w h^3/12`` (bending with deflection along up), ``Iy = h w^3/12``,
        ``G = E / (2 (1 + nu))``, ``J`` the St-Venant constant of :func:`rectangle_torsion_constant`.
        """
        E, nu, w, h, rho = map(_as_float, (E, nu, width, height, density))
        return cls(
            E=E,
            G=E / (2.0 * (1.0 + nu)),
            A=w * h,
            Iy=h * w**3 / 12.0,
            Iz=w * h**3 / 12.0,
            J=rectangle_torsion_constant(w, h),
            density=rho,
        )

    @classmethod
    def circle(cls, E, nu, radius, density=0.0) -> "BeamSection":
        """Solid circle: ``A = pi r^2``, ``Iy = Iz = pi r^4 / 4``, ``J = pi r^4 / 2`` (exact for a circle)."""
        E, nu, r, rho = map(_as_float, (E, nu, radius, density))
        inertia = jnp.pi * r**4 / 4.0
        return cls(
            E=E, G=E / (2.0 * (1.0 + nu)), A=jnp.pi * r**2, Iy=inertia, Iz=inertia, J=2.0 * inertia, density=rho
        )

    @classmethod
    def tube(cls, E, nu, outer_radius, thickness, density=0.0) -> "BeamSection":
        """Circular tube of outer radius ``outer_radius`` and wall ``thickness`` (0 < thickness <= outer_radius).

        ``A = pi (ro^2 - ri^2)``, ``Iy = Iz = pi (ro^4 - ri^4) / 4``, ``J = pi (ro^4 - ri^4) / 2`` (exact for a
        closed circular tube).
        """
        E, nu, ro, t, rho = map(_as_float, (E, nu, outer_radius, thickness, density))
        ri = ro - t
        inertia = jnp.pi * (ro**4 - ri**4) / 4.0
        return cls(
            E=E,
            G=E / (2.0 * (1.0 + nu)),
            A=jnp.pi * (ro**2 - ri**2),
            Iy=inertia,
            Iz=inertia,
            J=2.0 * inertia,
            density=rho,
        )


class Material(eqx.Module):
    """Isotropic linear elastic material of a solid element (scalars, or arrays of one value per element).

    Small strain in the co-rotated frame: ``sigma = lambda tr(eps) I + 2 mu eps``. Voigt order of
    :meth:`voigt_stiffness` is ``[xx, yy, zz, xy, yz, xz]`` with engineering shears (as Chrono).

    **Fields:**
    - ``E``: Young's modulus [force/length^2].
    - ``nu``: Poisson's ratio, ``-1 < nu < 1/2`` (checked by ``Scene.build`` when concrete; values may be traced).
    - ``density``: mass density [mass/length^3] (0 is allowed for statics).
    """

    E: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    nu: Float[Array, "*batch"] = eqx.field(converter=_as_float)
    density: Float[Array, "*batch"] = eqx.field(converter=_as_float, default=0.0)

    @property
    def lame_lambda(self) -> Float[Array, "*batch"]:
        """First Lame constant ``E nu / ((1 + nu) (1 - 2 nu))``."""
        return self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))

    @property
    def lame_mu(self) -> Float[Array, "*batch"]:
        """Shear modulus ``G = E / (2 (1 + nu))``."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def G(self) -> Float[Array, "*batch"]:
        """Shear modulus (alias of :attr:`lame_mu`)."""
        return self.lame_mu

    def voigt_stiffness(self) -> Float[Array, "6 6"]:
        """6x6 elasticity matrix ``D`` (scalar material), order ``[xx, yy, zz, xy, yz, xz]``, engineering shears."""
        lam, mu = self.lame_lambda, self.lame_mu
        normal = lam * jnp.ones((3, 3), dtype=lam.dtype) + 2.0 * mu * jnp.eye(3, dtype=lam.dtype)
        zeros = jnp.zeros((3, 3), dtype=lam.dtype)
        shear = mu * jnp.eye(3, dtype=lam.dtype)
        return jnp.block([[normal, zeros], [zeros, shear]])


SolidMaterial = Material
"""Former name of :class:`Material` (kept: the element kernels and their tests use it)."""
