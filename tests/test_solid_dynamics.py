"""Solids in dynamics: mass models (consistent and lumped), weight = M g, modes against beam theory, momentum
conservation of the midpoint rule, stiffness damping on the local deformation rates, energy balance of HHT and
diffrax with Rayleigh damping."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax.dynamics import momentum
from corojax import meshes
from corojax.elements.hexa import Hexa8, Hexa20
from corojax.elements.tetra import Tetra4, Tetra10


def _blocks_scene():
    """A Tetra10 block and a Hexa20 block side by side, unsupported (two solid groups in one model)."""
    sc = cj.Scene()
    mat = cj.Material(E=1e5, nu=0.3, density=100.0)
    sc.add_mesh(meshes.box(1.0, 0.4, 0.3, 2, 1, 1, cell="tetra10"), material=mat)
    sc.add_mesh(meshes.box(1.0, 0.4, 0.3, 1, 1, 1, cell="hexahedron20", origin=(0.0, 1.0, 0.0)), material=mat)
    sc.add_gravity((0.0, 0.0, -9.81))
    return sc


@pytest.mark.slow
def test_free_solids_fall_with_g():
    """The weight of each mass model is its M g (consistent: the body-force loads, negative at the corners of
    Tetra10 / Hexa20; lumped: m_a g), so unsupported solids released from rest fall with a = g at every node."""
    model = _blocks_scene().build()
    traj = cj.simulate(model, 0.01, 0.005)  # consistent mass, HHT
    a = np.asarray(traj.a)
    assert np.abs(a[..., 2] + 9.81).max() < 1e-9 and np.abs(a[..., :2]).max() < 1e-9
    dz = np.asarray(traj.x[-1] - traj.x[0])
    np.testing.assert_allclose(dz[:, 2], -0.5 * 9.81 * 0.01**2, rtol=1e-9)
    # the gravity potential and the kinetic energy trade exactly
    E = np.asarray(traj.energy)
    assert np.abs(E - E[0]).max() < 1e-9 * float(traj.energies["kinetic"][-1])
    zero = jnp.zeros_like(model.x0)
    for mass in (cj.LumpedMass(), cj.ConsistentMass()):
        physics = cj.dynamics._Physics(mass, None)
        accel = jax.jit(lambda m: cj.dynamics.initial_acceleration(
            m, physics, lambda t: 1.0, m.x0, m.q0, zero, zero, 0.0, cj.linalg.Dense()))
        a, alpha = accel(model)
        np.testing.assert_allclose(np.asarray(a), np.broadcast_to([0.0, 0.0, -9.81], a.shape), atol=1e-9)
        assert float(jnp.abs(alpha).max()) == 0.0  # point nodes: no rotation


@pytest.mark.parametrize("cell, element", [("hexahedron20", Hexa20), ("tetra10", Tetra10)])
def test_solid_cantilever_modes_match_beam_theory(cell, element):
    """10:1:1 block clamped at x = 0 (nu = 0): the first two bending frequencies (y and z) just below
    Euler-Bernoulli's, as Timoshenko's shear flexibility predicts; lumped below consistent."""
    E, rho, L, h = 1e6, 1000.0, 1.0, 0.1
    mesh = meshes.box(L, h, h, 10, 1, 1, cell=cell)
    sc = cj.Scene()
    ids = sc.add_mesh(mesh, material=cj.Material(E=E, nu=0.0, density=rho))
    for i in np.flatnonzero(mesh.points[:, 0] == 0.0):
        sc.fix(int(ids[i]), "x y z")
    model = sc.build()
    f_eb = 1.8751040687**2 / (2 * np.pi) * np.sqrt(E * h**4 / 12 / (rho * h * h * L**4))
    consistent = np.asarray(cj.modes(model, 2).frequency) / f_eb
    lumped = np.asarray(cj.modes(model, 2, mass=cj.LumpedMass()).frequency) / f_eb
    print(f"\n{element.__name__}: f1 / f_EB consistent {consistent}, lumped {lumped}")
    assert np.all((consistent > 0.985) & (consistent < 1.0))  # measured 0.9944 (Hexa20), 0.9944-0.9950 (Tetra10)
    assert np.all((lumped > 0.98) & (lumped < consistent))


def test_midpoint_conserves_momenta_of_a_tumbling_block():
    """A free Tetra4 block spinning about all three axes and stretching: cj.Midpoint keeps linear and angular
    momentum to round-off (Tetra4's co-rotated force has no net moment; the stiffness-warping force of Tetra10,
    Hexa8 and Hexa20 has one, measured by test_warping_force_net_moment)."""
    mesh = meshes.box(1.0, 0.3, 0.2, 2, 1, 1, cell="tetra")
    sc = cj.Scene()
    ids = sc.add_mesh(mesh, material=cj.Material(E=2e4, nu=0.3, density=100.0))
    omega, c = np.array([1.0, 2.0, 5.0]), np.array([0.5, 0.15, 0.1])
    for i, p in zip(ids, mesh.points):
        sc.set_velocity(int(i), v=np.array([0.3, 0.0, 0.1]) + np.cross(omega, p - c) + [0.5 * (p[0] - 0.5), 0, 0])
    model = sc.build()
    for mass in (cj.ConsistentMass(),):  # the lumped masses take the nodes' path, tested with beams
        traj = cj.simulate(model, 0.1, 0.005, integrator=cj.Midpoint(), mass=mass)
        P, L = jax.vmap(lambda x, q, v, w: momentum(model, x, q, v, w, mass))(traj.x, traj.q, traj.v, traj.w)
        P, L = np.asarray(P), np.asarray(L)
        assert np.abs(P - P[0]).max() < 1e-12 * np.linalg.norm(P[0])  # measured 6e-14
        assert np.abs(L - L[0]).max() < 1e-12 * np.linalg.norm(L[0])  # measured 2e-14
        assert float(np.max(traj.energies["strain"])) > 1e-3 * float(traj.energy[0])  # it does deform


@pytest.mark.parametrize("element", [Tetra4, Tetra10, Hexa8, Hexa20], ids=lambda e: e.__name__)
def test_solid_stiffness_damping_is_objective_and_dissipative(element):
    """``stiffness_damping_force(x, v)``: zero for any rigid velocity field at a rotated, strained state;
    its power equals ``u'^T K0 u'`` with ``u'`` the rate of the local displacements by central differences."""
    el = element()
    rng = np.random.default_rng(3)
    X0 = jnp.asarray(el.nodes_natural + 0.05 * rng.standard_normal(el.nodes_natural.shape))
    mat = cj.Material(E=1.0e3, nu=0.3)
    R = np.asarray(cj.rotations.quat_to_matrix(cj.rotations.quat_exp(jnp.array([2.0, -1.0, 2.5]))))  # 3.4 rad
    x = jnp.asarray((np.asarray(X0) + 0.05 * rng.standard_normal(X0.shape)) @ R.T + [1.0, 2.0, 3.0])
    w = np.array([0.3, -2.0, 1.0])
    v_rigid = jnp.asarray([0.1, 0.2, -0.3] + np.cross(w, np.asarray(x) - [1.0, 0.0, 0.0]))
    v = jnp.asarray(rng.standard_normal(X0.shape))
    f_rigid, f = jax.jit(jax.vmap(el.stiffness_damping_force, in_axes=(None, 0, None, None)))(
        x, jnp.stack([v_rigid, v]), X0, mat)
    assert float(jnp.abs(f_rigid).max()) < 1e-11 * float(mat.E)
    eps = 1e-6
    u_dot = (el.local_displacement(x + eps * v, X0) - el.local_displacement(x - eps * v, X0)).reshape(-1) / (2 * eps)
    power = float(jnp.sum(f * v.reshape(-1)))
    expected = float(u_dot @ el.stiffness(X0, mat) @ u_dot)
    assert expected > 0 and abs(power - expected) < 1e-7 * expected


@pytest.mark.slow  # CI time (2026-12-22): a clean CI run took 34 min; damped energy balance: the beam HHT test
def test_damped_solid_cantilever_energy_balance_hht_and_diffrax():
    """Hexa8 cantilever given a bending velocity, Rayleigh damping (c_M and c_K): HHT alpha = 0 and Tsit5 agree,
    and kinetic + strain + dissipated work stays at its initial value for both."""
    mesh = meshes.box(1.0, 0.2, 0.2, 4, 1, 1, cell="hexahedron")
    sc = cj.Scene()
    ids = sc.add_mesh(mesh, material=cj.Material(E=1e5, nu=0.3, density=100.0))
    for i, p in zip(ids, mesh.points):
        if p[0] == 0.0:
            sc.fix(int(i), "x y z")
        else:
            sc.set_velocity(int(i), v=(0.0, 0.0, 0.5 * p[0] ** 2))
    model = sc.build()
    damping = cj.RayleighDamping(mass=0.5, stiffness=2e-3)
    hht = cj.simulate(model, 0.4, 0.004, integrator=cj.HHT(alpha=0.0), damping=damping)
    tsit = cj.simulate(model, 0.4, 0.004, damping=damping, integrator=cj.Diffrax(
        diffrax.Tsit5(), stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-10)))
    for traj in (hht, tsit):
        E = np.asarray(traj.energy)
        assert np.abs(E - E[0]).max() < 1e-4 * E[0]  # measured 4.4e-6 (HHT), 3.6e-6 (Tsit5)
        assert float(traj.energies["damping"][-1]) > 0.2 * E[0]
    tip = int(np.argmax(np.linalg.norm(mesh.points - [1.0, 0.2, 0.2], axis=1) == 0))
    assert abs(float(hht.x[-1, tip, 2] - tsit.x[-1, tip, 2])) < 1e-4  # measured 2e-6 (HHT's O(h^2))


@pytest.mark.parametrize("element", [Tetra4, Tetra10, Hexa8, Hexa20], ids=lambda e: e.__name__)
def test_warping_force_net_moment(element):
    """Known limit of the stiffness-warping force ``R K0 u`` (Muller and Gross; Chrono's): its moment about the
    origin, ``sum x_a x f_a``, vanishes for Tetra4 only (one Gauss point, force = energy gradient); for the other
    elements it is first order in the strain, so a free strained body gains angular momentum. The energy
    gradient ``d/dx (u^T K0 u / 2)`` has none. This test records both facts."""
    el = element()
    rng = np.random.default_rng(0)
    X0 = jnp.asarray(el.nodes_natural)
    mat = cj.Material(E=1e3, nu=0.3)
    x = X0 + 1e-2 * jnp.asarray(rng.standard_normal(X0.shape))

    @jax.jit
    def moments(x):
        f = el.internal_force(x, X0, mat).reshape(-1, 3)
        g = el.energy_gradient(x, X0, mat).reshape(-1, 3)
        rel = lambda h: jnp.linalg.norm(jnp.sum(jnp.cross(x, h), axis=0)) / (jnp.linalg.norm(h) * jnp.linalg.norm(x))  # noqa: E731
        return rel(f), rel(g)

    warped, gradient = (float(v) for v in moments(x))
    assert gradient < 1e-14
    if element is Tetra4:
        assert warped < 1e-14
    else:
        assert 1e-5 < warped < 1e-2  # measured 1.3e-4 (Hexa8) to 2.7e-3 (Tetra10) at 1 % strain
