"""Dynamics and vibration from a preload (``cj.with_preload``): ``simulate`` starts at the preload's equilibrium
with the preload in full, ``modes`` vibrate about it (a tensioned beam stiffens as the closed form says)."""

import diffrax
import jax.numpy as jnp
import numpy as np

import corojax as cj
from test_preload import _cantilever


def test_dynamics_from_a_preload():
    """A cantilever settled under its weight (the static stage), then simulated from that equilibrium with no
    gravity of its own: with no load it stays at rest (HHT and diffrax's Tsit5, 1e-9 of its length; the weight is
    the preload's, held in full); under a tip force stepped on at t = 0 it swings about the equilibrium of both,
    and with ``alpha = 0`` its total energy (the preload's work included) stays within 1e-3 of the work done."""
    base = _cantilever(gravity=True)
    r_weight = cj.solve_static(base, steps=2)
    assert float(jnp.abs(r_weight.x - base.x0).max()) > 1e-3  # it sags
    at_rest = cj.with_preload(_cantilever(), base, r_weight)
    traj = cj.simulate(at_rest, 0.05, 0.005, integrator=cj.HHT(alpha=0.0), mass=cj.LumpedMass())
    np.testing.assert_allclose(traj.x, jnp.broadcast_to(r_weight.x, traj.x.shape), atol=1e-9)
    assert float(jnp.abs(traj.v).max()) < 1e-7
    traj = cj.simulate(at_rest, 0.05, 0.005, integrator=cj.Diffrax(diffrax.Tsit5()), mass=cj.LumpedMass())
    np.testing.assert_allclose(traj.x, jnp.broadcast_to(r_weight.x, traj.x.shape), atol=1e-9)
    kicked = cj.with_preload(_cantilever(live=50.0), base, r_weight)
    traj = cj.simulate(kicked, 0.05, 0.005, integrator=cj.HHT(alpha=0.0), mass=cj.LumpedMass())
    assert bool(traj.success)
    assert float(jnp.abs(traj.x[-1] - r_weight.x).max()) > 1e-3  # it moves
    work = float(jnp.abs(traj.energies["external"]).max())
    assert float(jnp.abs(traj.energy - traj.energy[0]).max()) < 1e-3 * work


def test_modes_of_a_tensioned_beam():
    """A simply supported beam (16 elements, a 2:1 section) preloaded by an axial tension T equal to its weak
    Euler load: each bending mode ``n`` stiffens by ``sqrt(1 + T L^2 / (n^2 pi^2 E I))`` in its plane (the first
    two of each plane; the mesh's O(h^2) error of the tension's stiffness: measured 1.5e-3 with 12 elements and
    5.9e-4 with 24 on the first), and the unstressed frequencies are those of the closed form (6.4e-4 off on the
    fourth, about the shift (n pi r / L)^2 / 2 = 6.6e-4 that the mass matrix's rotary inertia predicts)."""
    L, n = 1.0, 16
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.02, height=0.01, density=1000.0)
    EI_weak, EI_strong = sorted([float(sec.E * sec.Iy), float(sec.E * sec.Iz)])
    T = np.pi**2 * EI_weak / L**2

    def beam(tension):
        sc = cj.Scene()
        ids = sc.add_beam_line([0.0, 0.0, 0.0], [L, 0.0, 0.0], n=n, section=sec, up=(0.0, 0.0, 1.0))
        sc.fix(ids[0], "x y z rx")
        sc.fix(ids[-1], "y z")
        sc.add_load(ids[-1], force=(tension, 0.0, 0.0))
        return sc.build()

    plain, pulled = beam(0.0), beam(T)
    alone = np.asarray(cj.modes(plain, k=4).omega)
    tensioned = np.asarray(cj.modes(cj.with_preload(plain, pulled, cj.solve_static(pulled, steps=1)), k=4).omega)
    rho_A = 1000.0 * 0.02 * 0.01
    # modes: weak 1, strong 1, weak 2, strong 2 (omega ~ n^2 sqrt(E I))
    orders, stiffness = np.array([1, 1, 2, 2]), np.array([EI_weak, EI_strong, EI_weak, EI_strong])
    np.testing.assert_allclose(alone, (orders * np.pi / L) ** 2 * np.sqrt(stiffness / rho_A), rtol=1e-3)
    np.testing.assert_allclose(tensioned / alone, np.sqrt(1.0 + T * L**2 / (orders**2 * np.pi**2 * stiffness)),
                               rtol=2e-3)

