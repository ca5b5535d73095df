"""Beam inertia in element axes: consistent mass vs shape-function integration, lumped mass totals."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax.elements import beam

SECTION = cj.BeamSection(E=2.1e11, G=8.0e10, A=3.0e-4, Iy=2.0e-8, Iz=4.5e-8, J=3.0e-8, density=7800.0)
REF = beam.BeamReference(length=jnp.asarray(0.7), q_offset=jnp.tile(jnp.asarray([1.0, 0, 0, 0]), (2, 1)))


def shape_function_mass(L, rho, A, Iy, Iz, n_gauss=6):
    """Independent reference: integrate N^T rho A N (+ rotary inertia and torsion) with Gauss points."""
    return shape_function_mass_of(L, rho * A, rho * (Iy + Iz), rho * Iy, rho * Iz, n_gauss)


def shape_function_mass_of(L, mA, Ix, Iy, Iz, n_gauss=6):
    """:func:`shape_function_mass` from the mass per length ``mA`` and rotary inertias per length."""
    xi, w = np.polynomial.legendre.leggauss(n_gauss)
    M = np.zeros((12, 12))
    for s, wi in zip(0.5 * (xi + 1.0), w):
        dx = 0.5 * L * wi
        lin = np.array([1 - s, s])
        H = np.array([1 - 3 * s**2 + 2 * s**3, L * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, L * (-(s**2) + s**3)])
        dH = np.array([-6 * s + 6 * s**2, L * (1 - 4 * s + 3 * s**2), 6 * s - 6 * s**2, L * (-2 * s + 3 * s**2)]) / L
        Nu = np.zeros(12)
        Nu[[0, 6]] = lin
        Nt = np.zeros(12)
        Nt[[3, 9]] = lin
        Nv = np.zeros(12)
        Nv[[1, 5, 7, 11]] = H  # theta_z = v'
        Nw = np.zeros(12)
        Nw[[2, 4, 8, 10]] = H * np.array([1, -1, 1, -1])  # theta_y = -w'
        dNv = np.zeros(12)
        dNv[[1, 5, 7, 11]] = dH
        dNw = np.zeros(12)
        dNw[[2, 4, 8, 10]] = dH * np.array([1, -1, 1, -1])
        M += dx * (mA * (np.outer(Nu, Nu) + np.outer(Nv, Nv) + np.outer(Nw, Nw)) + Ix * np.outer(Nt, Nt)
                   + Iz * np.outer(dNv, dNv) + Iy * np.outer(dNw, dNw))
    return M


def test_consistent_mass_matches_shape_function_integration():
    s = SECTION
    M = np.asarray(beam.consistent_mass(REF, s))
    expected = shape_function_mass(0.7, float(s.density), float(s.A), float(s.Iy), float(s.Iz))
    np.testing.assert_allclose(M, expected, atol=1e-12 * np.max(np.abs(expected)))
    assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0)


def test_rigid_motion_kinetic_energy():
    """A rigid translation carries the element mass; a rigid spin about the axis its polar inertia."""
    s, L = SECTION, 0.7
    m = float(s.density * s.A) * L
    translation = np.tile([1.0, 0, 0, 0, 0, 0], 2)
    for M in (np.asarray(beam.consistent_mass(REF, s)), np.diag(np.asarray(beam.lumped_mass(REF, s)))):
        np.testing.assert_allclose(translation @ M @ translation, m, rtol=1e-12)
        spin = np.tile([0, 0, 0, 1.0, 0, 0], 2)
        np.testing.assert_allclose(spin @ M @ spin, float(s.density * (s.Iy + s.Iz)) * L, rtol=1e-12)


def test_consistent_weight_is_mass_times_rigid_translation():
    """At an unstrained, rotated state the consistent weight (gradient of the element's gravity potential) is
    ``B^T M B g`` for the rigid translation ``g`` (the consistent mass in floating-frame axes); away from it, it
    is still the gradient of the potential (central differences)."""
    from corojax import dynamics as dyn

    rng = np.random.default_rng(3)
    d = np.array([0.6, -0.3, 0.74])
    d /= np.linalg.norm(d)
    x0 = jnp.asarray(np.stack([[0.1, 0.2, -0.4], [0.1, 0.2, -0.4] + 0.7 * d]))
    q0 = jnp.asarray([[0.9, 0.1, -0.3, 0.2], [0.5, 0.5, 0.5, -0.5]])
    q0 = q0 / jnp.linalg.norm(q0, axis=1, keepdims=True)
    ref = beam.beam_reference(x0[0], x0[1], q0[0], q0[1], jnp.asarray([0.0, 0.3, 1.0]))
    g = jnp.asarray([0.4, -1.0, -9.81])
    f = np.asarray(beam.gravity_force(x0, q0, ref, SECTION, g))
    M = dyn._element_mass_matrix(beam.velocity_blocks(x0, q0, ref), beam.consistent_mass(ref, SECTION))
    expected = np.asarray(M) @ np.concatenate([g, np.zeros(3), g, np.zeros(3)])
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    m = float(SECTION.density * SECTION.A) * 0.7
    np.testing.assert_allclose(f[:3] + f[6:9], m * np.asarray(g), rtol=1e-12)
    assert np.abs(f[3:6]).max() > 1e-3 * m  # end moments are present

    du = jnp.asarray(rng.normal(size=12) * np.array([0.05] * 3 + [0.2] * 3 + [0.05] * 3 + [0.2] * 3))
    x, q = beam.apply_increment(x0, q0, du)
    f = np.asarray(beam.gravity_force(x, q, ref, SECTION, g))
    V = lambda e: float(beam.gravity_potential(*beam.apply_increment(x, q, e), ref, SECTION, g))  # noqa: E731
    h = 1e-6
    fd = np.array([-(V(h * e) - V(-h * e)) / (2 * h) for e in jnp.eye(12)])
    np.testing.assert_allclose(f, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())


def test_closed_form_weight_equals_gradient_of_the_potential():
    """The closed-form consistent weight equals ``-jax.grad`` of the gravity potential at strained, rotated states
    (up to 30 % strain), to round-off."""
    import jax

    rng = np.random.default_rng(4)
    g = jnp.asarray([0.4, -1.0, -9.81])
    worst = 0.0
    for strain in (0.0, 1e-2, 0.3):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        x0 = jnp.asarray(np.stack([rng.normal(size=3), np.zeros(3)]))
        x0 = x0.at[1].set(x0[0] + 0.7 * jnp.asarray(d))
        q0 = jnp.asarray(rng.normal(size=(2, 4)))
        q0 = q0 / jnp.linalg.norm(q0, axis=1, keepdims=True)
        ref = beam.beam_reference(x0[0], x0[1], q0[0], q0[1], jnp.asarray(np.cross(d, rng.normal(size=3))))
        x, q = beam.apply_increment(x0, q0, jnp.asarray(rng.normal(size=12) * strain))
        f = beam.gravity_force(x, q, ref, SECTION, g)
        ad = -jax.grad(lambda du: beam.gravity_potential(*beam.apply_increment(x, q, du), ref, SECTION, g))(jnp.zeros(12))
        moments = np.abs(np.asarray(ad)[[3, 4, 5, 9, 10, 11]]).max()
        assert moments > 0.0
        worst = max(worst, float(jnp.max(jnp.abs(f - ad))) / moments)
    assert worst < 1e-12, worst


# ---------------------------------------------------------------------------------------------------------------
# inertia constants given apart from the geometry (BeamSection.rho_A, rho_Ix, rho_Iy, rho_Iz)

INERTIA = dict(rho_A=2.5, rho_Ix=0.3, rho_Iy=0.1, rho_Iz=0.2)  # far from density times the geometry


def test_given_inertia_constants_replace_density_times_geometry():
    """The consistent mass integrates the given constants (independent Gauss reference), the lumped masses and
    the weight carry them, the stiffness does not see them, and giving the derived values changes nothing."""
    L = 0.7
    given = SECTION.with_inertia(**INERTIA)
    M = np.asarray(beam.consistent_mass(REF, given))
    expected = shape_function_mass_of(L, INERTIA["rho_A"], INERTIA["rho_Ix"], INERTIA["rho_Iy"], INERTIA["rho_Iz"])
    np.testing.assert_allclose(M, expected, atol=1e-12 * np.max(np.abs(expected)))
    lumped = np.asarray(beam.lumped_mass(REF, given))
    np.testing.assert_allclose(lumped[:6], 0.5 * L * np.array([2.5, 2.5, 2.5, 0.3, 0.1, 0.2]), rtol=1e-14)
    m_half, J = beam.lumped_node_inertia(REF, given)
    np.testing.assert_allclose(float(m_half), 0.5 * L * 2.5, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(J[0]), 0.5 * L * np.diag([0.3, 0.1, 0.2]), rtol=1e-14)
    x = jnp.asarray([[0.0, 0.0, 0.0], [L, 0.0, 0.0]])
    q = jnp.tile(jnp.asarray([1.0, 0.0, 0.0, 0.0]), (2, 1))
    g = jnp.asarray([0.0, 0.0, -9.81])
    weight = np.asarray(beam.gravity_force(x, q, REF, given, g))
    np.testing.assert_allclose(weight[[2, 8]], -9.81 * 2.5 * L / 2, rtol=1e-13)  # consistent nodal forces
    np.testing.assert_allclose(np.asarray(beam.local_stiffness(REF, given)), np.asarray(beam.local_stiffness(REF, SECTION)))
    derived = SECTION.with_inertia(rho_A=SECTION.density * SECTION.A, rho_Ix=SECTION.density * (SECTION.Iy + SECTION.Iz),
                                   rho_Iy=SECTION.density * SECTION.Iy, rho_Iz=SECTION.density * SECTION.Iz)
    np.testing.assert_allclose(np.asarray(beam.consistent_mass(REF, derived)), np.asarray(beam.consistent_mass(REF, SECTION)),
                               rtol=1e-14)
    assert np.isnan(float(SECTION.rho_A)) and float(SECTION.mass_per_length) == float(SECTION.density * SECTION.A)


def _cantilever(section, n=12, length=2.0):
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [length, 0.0, 0.0], n=n, section=section)
    sc.fix(ids[0], "all")
    return sc


def test_cantilever_frequencies_follow_the_given_inertia():
    """A massless-by-density cantilever whose inertia is all in ``rho_*``: first bending frequency of an
    Euler-Bernoulli beam (no rotary inertia) ``1.8751^2 sqrt(EI / (rho_A L^4))`` and first torsion frequency
    ``pi / 2 sqrt(GJ / (rho_Ix L^2))`` (closed forms); and the mass model reads them through ``Scene.build``."""
    E, G, A, I, J, L = 1e6, 4e5, 1.0, 1e-3, 2e-3, 2.0
    section = cj.BeamSection(E=E, G=G, A=A, Iy=I, Iz=I, J=J, density=0.0).with_inertia(
        rho_A=1.5, rho_Ix=0.02, rho_Iy=0.0, rho_Iz=0.0)
    model = _cantilever(section, length=L).build()
    omega = np.sort(np.asarray(cj.modes(model, k=6).omega))
    bending = 1.875104**2 * np.sqrt(E * I / (1.5 * L**4))
    torsion = 0.5 * np.pi * np.sqrt(G * J / (0.02 * L**2))
    print(f"\nomega {omega}, closed forms: bending {bending:.5f} (twice), torsion {torsion:.5f}")
    np.testing.assert_allclose(omega[:2], bending, rtol=1e-4)  # the two bending planes
    assert np.min(np.abs(omega - torsion)) / torsion < 3e-3  # linear torsion elements converge from above
    with pytest.raises(ValueError, match=r"section constant rho_A = -1.0 must be finite and >= 0 \(or NaN"):
        _cantilever(section.with_inertia(rho_A=-1.0)).build()


def test_weight_and_its_gradient_follow_rho_A():
    """The weight of ``rho_A`` (density 0) equals that of the same mass per length given by density: the same
    tip deflection under self-weight, within 1 % of ``w L^4 / (8 EI)`` (statics lumps the weight onto the nodes);
    its derivative in ``rho_A`` equals central differences."""
    stiffness = dict(E=2e7, G=8e6, A=1e-2, Iy=1e-5, Iz=1e-5, J=2e-5)
    tips, models = [], []
    for section in (cj.BeamSection(**stiffness, density=0.0).with_inertia(rho_A=3.0),
                    cj.BeamSection(**stiffness, density=3.0 / 1e-2)):
        sc = _cantilever(section, n=6, length=1.0)
        sc.add_gravity((0.0, 0.0, -9.81))
        models.append(sc.build())
        tips.append(float(cj.solve_static(models[-1], steps=1).x[-1, 2]))
    np.testing.assert_allclose(tips[0], tips[1], rtol=1e-12)
    np.testing.assert_allclose(tips[0], -9.81 * 3.0 * 1.0**4 / (8 * 2e7 * 1e-5), rtol=1e-2)
    model = models[0]

    def tip_of(rho_A):
        m = eqx.tree_at(lambda m: m.beams.section.rho_A, model, jnp.full_like(model.beams.section.rho_A, rho_A))
        return cj.solve_static(m, steps=1).x[-1, 2]

    grad = float(jax.grad(tip_of)(3.0))
    h = 1e-4
    fd = (float(tip_of(3.0 + h)) - float(tip_of(3.0 - h))) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-6)
