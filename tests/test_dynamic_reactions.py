"""``cj.dynamic_reactions(model, traj)``: support reactions along a trajectory, checked against the balance of linear
momentum of the whole structure, ``dP/dt = sum R + W``, in the trapezoidal rule's discrete form (HHT with
``alpha = 0``: ``P_{n+1} - P_n = dt (F_n + F_{n+1}) / 2`` exactly for a constant mass matrix), a closed form at
release, and refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError

import corojax as cj
from corojax import assembly


def _momenta(model, traj, mass, nodes=None):
    """``(T, 3)`` linear momentum of ``nodes`` (all by default) at every row."""
    def one(x, q, v, w):
        p = cj.dynamics._Physics(mass, None).momenta(model, x, q, v, w)
        return jnp.sum(p[:, :3] if nodes is None else p[nodes, :3], axis=0)

    return np.asarray(jax.jit(jax.vmap(one))(traj.x, traj.q, traj.v, traj.w))


def _trapezoid_gap(P, F, dt):
    """Largest ``|(P_{n+1} - P_n) / dt - (F_n + F_{n+1}) / 2|`` over the steps."""
    return float(np.abs(np.diff(P, axis=0) / dt - 0.5 * (F[1:] + F[:-1])).max())


@pytest.mark.parametrize(
    "mass",
    [cj.LumpedMass(), pytest.param(cj.ConsistentMass(), marks=pytest.mark.slow)],  # CI time: a ~40 s compile
    ids=["lumped", "consistent"],
)
def test_hinge_reaction_balances_the_momentum_of_a_swinging_rod(mass):
    """A soft rod swings down from the horizontal about its hinge: the hinge reaction and the weight change the
    rod's momentum by the trapezoidal rule exactly (lumped mass: constant, 1e-9 of the weight; consistent mass: to
    the configuration dependence of its mass matrix, O(dt^2)); the hinge holds no moment about x or z (a planar
    swing). At release (at rest, undeformed) a lumped hinge carries only its own node's weight."""
    model = cj.scenes.flexible_pendulum(n=4).build()
    dt = 0.002
    traj = cj.simulate(model, 0.2, dt, integrator=cj.HHT(alpha=0.0), mass=mass)
    R = np.asarray(cj.dynamic_reactions(model, traj, mass=mass))
    assert R.shape == (101, model.n_nodes, 6)
    np.testing.assert_array_equal(R[:, 1:], 0.0)  # free nodes
    m_node = np.asarray(assembly.node_mass(model))
    W = m_node.sum() * np.asarray(model.gravity)
    F = R[:, :, :3].sum(axis=1) + W
    P = _momenta(model, traj, mass)
    mg = float(np.linalg.norm(W))
    assert np.abs(P[-1]).max() > 0.1 * mg * 0.2  # the rod has gathered momentum
    tolerance = 1e-9 if isinstance(mass, cj.LumpedMass) else 2e-3
    assert _trapezoid_gap(P, F, dt) < tolerance * mg
    assert np.abs(R[:, 0, 3:]).max() < 1e-9 * mg * 1.0  # no moment about x or z (rod length 1 m); y is free
    if isinstance(mass, cj.LumpedMass):
        np.testing.assert_allclose(R[0, 0, :3], -m_node[0] * np.asarray(model.gravity), rtol=1e-12)


def test_driven_base_reaction_includes_the_base_mass():
    """A cantilever whose clamped base is shaken sideways by a prescribed motion: the base reaction drives the beam
    and the base node's own mass; the free nodes' momentum changes by the trapezoidal rule of the reaction, the
    weight and minus the base node's inertia ``m_0 a_0`` (1e-9 of the peak reaction)."""
    sec = cj.BeamSection.rectangle(E=1e6, nu=0.3, width=0.05, height=0.05, density=1000.0)
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], n=4, section=sec, up=(1.0, 0.0, 0.0))
    sc.fix(ids[0])
    sc.add_gravity((0.0, 0.0, -9.81))
    model = sc.build()
    amplitude, omega = 0.02, 12.0

    def shake(t):
        x = jnp.stack([jnp.zeros_like(t), amplitude * jnp.sin(omega * t), jnp.zeros_like(t)])[None]
        return x, jnp.array([[1.0, 0.0, 0.0, 0.0]], dtype=x.dtype) + 0.0 * t

    mass, dt = cj.LumpedMass(), 0.002
    traj = cj.simulate(model, 0.3, dt, integrator=cj.HHT(alpha=0.0), mass=mass,
                       motion=cj.PrescribedMotion(nodes=(0,), motion=shake))
    R = np.asarray(cj.dynamic_reactions(model, traj, mass=mass))
    m_node = np.asarray(assembly.node_mass(model))
    W = m_node.sum() * np.asarray(model.gravity)  # the whole weight (the base node's too)
    G = R[:, 0, :3] + W - m_node[0] * np.asarray(traj.a[:, 0])
    P_free = _momenta(model, traj, mass, nodes=np.arange(1, model.n_nodes))
    peak = float(np.abs(R[:, 0, :3]).max())
    assert float(np.abs(R[:, 0, 1]).max()) > 0.2 * m_node.sum() * amplitude * omega**2  # the base pushes sideways
    assert _trapezoid_gap(P_free, G, dt) < 1e-9 * peak


def test_refusals():
    model = cj.scenes.flexible_pendulum(n=2).build()
    with pytest.raises((ValueError, TypeCheckError), match="Trajectory"):
        cj.dynamic_reactions(model, None)
    traj = cj.simulate(model, 0.01, 0.005, integrator=cj.HHT(alpha=0.0), mass=cj.LumpedMass())
    batched = jax.tree.map(lambda a: jnp.stack([a, a]), traj)
    with pytest.raises(ValueError, match="batched"):
        cj.dynamic_reactions(model, batched)
    with pytest.raises(ValueError, match="mass"):
        cj.dynamic_reactions(model, traj, mass="lumped")
    with pytest.raises(ValueError, match="load"):
        cj.dynamic_reactions(model, traj, load=2.0)
