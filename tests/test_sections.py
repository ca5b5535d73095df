"""Beam sections: closed forms, St-Venant torsion of rectangles, differentiability."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax.sections import rectangle_torsion_constant


def test_rectangle_constants():
    s = cj.BeamSection.rectangle(E=2.0e11, nu=0.3, width=0.02, height=0.05, density=7800.0)
    np.testing.assert_allclose(s.A, 0.02 * 0.05)
    np.testing.assert_allclose(s.Iz, 0.02 * 0.05**3 / 12)  # deflection along "up" (height)
    np.testing.assert_allclose(s.Iy, 0.05 * 0.02**3 / 12)
    np.testing.assert_allclose(s.G, 2.0e11 / 2.6)
    assert s.density.dtype == jnp.float64


@pytest.mark.parametrize(
    "ratio, k",
    # Timoshenko & Goodier table: J = k a b^3 for a/b = ratio (3-4 significant digits)
    [(1.0, 0.1406), (1.5, 0.196), (2.0, 0.229), (3.0, 0.263), (5.0, 0.291), (10.0, 0.312)],
)
def test_rectangle_torsion_matches_st_venant_table(ratio, k):
    b = 0.3
    J = float(rectangle_torsion_constant(ratio * b, b))
    np.testing.assert_allclose(J / (ratio * b * b**3), k, rtol=2e-3)


def test_rectangle_torsion_is_not_polar_moment_and_limits():
    a = 1.0
    J = float(rectangle_torsion_constant(a, a))
    assert abs(J - a**4 / 6) > 0.1 * J  # the polar moment is 0.1667 a^4, the torsion constant 0.1406 a^4
    np.testing.assert_allclose(J, 0.140577 * a**4, rtol=1e-5)
    # thin strip: J -> a b^3 / 3 (1 - 0.630 b / a)
    np.testing.assert_allclose(float(rectangle_torsion_constant(100.0, 1.0)), 100.0 / 3 * (1 - 0.630247 / 100), rtol=1e-5)
    # symmetric in its arguments
    np.testing.assert_allclose(float(rectangle_torsion_constant(2.0, 0.5)), float(rectangle_torsion_constant(0.5, 2.0)))


def test_circle_and_tube():
    c = cj.BeamSection.circle(E=1.0, nu=0.25, radius=0.1)
    np.testing.assert_allclose(c.Iy, np.pi * 0.1**4 / 4)
    np.testing.assert_allclose(c.J, np.pi * 0.1**4 / 2)
    t = cj.BeamSection.tube(E=1.0, nu=0.25, outer_radius=0.1, thickness=0.1)
    for name in ("A", "Iy", "Iz", "J"):
        np.testing.assert_allclose(getattr(t, name), getattr(c, name))
    t2 = cj.BeamSection.tube(E=1.0, nu=0.25, outer_radius=0.1, thickness=0.01)
    np.testing.assert_allclose(t2.J, np.pi * (0.1**4 - 0.09**4) / 2)


def test_sections_are_differentiable_and_jittable():
    def torsion_stiffness(width):
        s = cj.BeamSection.rectangle(E=1.0e7, nu=0.0, width=width, height=1.0)
        return s.G * s.J

    g = jax.grad(torsion_stiffness)(0.5)
    h = 1e-6
    fd = (torsion_stiffness(0.5 + h) - torsion_stiffness(0.5 - h)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-7)
    np.testing.assert_allclose(jax.jit(torsion_stiffness)(0.5), torsion_stiffness(0.5), rtol=1e-14)
    widths = jnp.linspace(0.1, 2.0, 7)
    np.testing.assert_allclose(jax.vmap(torsion_stiffness)(widths), [torsion_stiffness(w) for w in widths], rtol=1e-12)


def test_per_element_section_maps_under_vmap_with_its_defaults():
    """Per-element arrays of the stiffness constants: the omitted density and the unset ``rho_*`` take their shape,
    so the section maps under ``vmap``; a given scalar inertia does too."""
    n = 3
    sec = cj.BeamSection(E=jnp.full(n, 1e7), G=jnp.full(n, 4e6), A=jnp.linspace(1.0, 2.0, n), Iy=jnp.full(n, 0.1),
                         Iz=jnp.full(n, 0.2), J=jnp.full(n, 0.3))
    assert all(getattr(sec, k).shape == (n,) for k in ("density", "rho_A", "rho_Ix", "rho_Iy", "rho_Iz"))
    given = sec.with_inertia(rho_A=2.0)
    np.testing.assert_allclose(jax.vmap(lambda s: s.mass_per_length)(given), [2.0] * n)
    np.testing.assert_allclose(jax.vmap(lambda s: s.rotary_inertia[0])(sec.with_inertia(rho_Ix=0.5)), [0.5] * n)
    assert cj.BeamSection(E=1.0, G=1.0, A=1.0, Iy=1.0, Iz=1.0, J=1.0).rho_A.shape == ()


def test_solid_material_constants_and_voigt_matrix():
    m = cj.SolidMaterial(E=2.0e11, nu=0.3, density=7800.0)
    np.testing.assert_allclose(m.lame_mu, 2.0e11 / 2.6)
    np.testing.assert_allclose(m.lame_lambda, 2.0e11 * 0.3 / (1.3 * 0.4))
    D = m.voigt_stiffness()
    c = 2.0e11 / (1.3 * 0.4)
    np.testing.assert_allclose(D[0, 0], c * 0.7)
    np.testing.assert_allclose(D[0, 1], c * 0.3)
    np.testing.assert_allclose(D[3, 3], m.G)
    np.testing.assert_allclose(D[:3, 3:], 0.0)
    # uniaxial stress: the compliance D^-1 gives eps_xx = 1/E and eps_yy = -nu/E
    C = np.linalg.inv(np.asarray(D))
    np.testing.assert_allclose(C[0, 0], 1.0 / 2.0e11, rtol=1e-12)
    np.testing.assert_allclose(C[1, 0], -0.3 / 2.0e11, rtol=1e-12)
    assert m.density.dtype == jnp.float64 and cj.SolidMaterial(E=1.0, nu=0.0).density == 0.0
    # differentiable in its constants, and batchable
    g = jax.grad(lambda nu: cj.SolidMaterial(E=1.0, nu=nu).lame_lambda)(0.25)
    np.testing.assert_allclose(g, (1.0 + 2.0 * 0.25**2) / ((1.25 * 0.5) ** 2), rtol=1e-12)
    Ds = jax.vmap(lambda E: cj.SolidMaterial(E=E, nu=0.3).voigt_stiffness())(jnp.linspace(1.0, 2.0, 4))
    assert Ds.shape == (4, 6, 6)
