"""Beam inertia in element axes: consistent mass vs shape-function integration, lumped mass totals."""

import jax.numpy as jnp
import numpy as np

import corojax as cj
from corojax.elements import beam

SECTION = cj.BeamSection(E=2.1e11, G=8.0e10, A=3.0e-4, Iy=2.0e-8, Iz=4.5e-8, J=3.0e-8, density=7800.0)
REF = beam.BeamReference(length=jnp.asarray(0.7), q_offset=jnp.tile(jnp.asarray([1.0, 0, 0, 0]), (2, 1)))


def shape_function_mass(L, rho, A, Iy, Iz, n_gauss=6):
    """Independent reference: integrate N^T rho A N (+ rotary inertia and torsion) with Gauss points."""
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
        M += dx * rho * (A * (np.outer(Nu, Nu) + np.outer(Nv, Nv) + np.outer(Nw, Nw)) + (Iy + Iz) * np.outer(Nt, Nt)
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
