"""The diffrax path (``cj.Diffrax``): agreement with HHT, energy, gradients, quaternion norm, supports, status.

Each ``simulate`` compiles for 20-100 s on the 2-core test machine, so the tests share compiled programs: one
model shape (the flexible pendulum with 4 elements), one integrator object per solver and 100 saved rows per run
(``dt`` and ``save_every`` are traced, so other horizons with 100 rows reuse the program).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import dynamics as dyn
from corojax import first_order as fo

N_ELEMENTS = 4
LENGTH = 1.0
ROWS = 100
TSIT5 = cj.Diffrax(diffrax.Tsit5(), diffrax.PIDController(rtol=1e-9, atol=1e-12))


def _pendulum(**kwargs) -> cj.Model:
    return cj.scenes.flexible_pendulum(n=N_ELEMENTS, length=LENGTH, **kwargs).build()


@pytest.fixture(scope="module")
def model():
    return _pendulum()


@pytest.fixture(scope="module")
def tsit5_swing(model):
    """1 s of swing with Tsit5 at rtol 1e-9, 100 rows."""
    return cj.simulate(model, 1.0, 1.0 / ROWS, integrator=TSIT5)


@pytest.fixture(scope="module")
def tsit5_long(model):
    """5 s (about three swings of the rigid-rod period 1.64 s) with the same compiled program."""
    return cj.simulate(model, 5.0, 5.0 / ROWS, integrator=TSIT5)


def _weight_scale(model):
    """``m g L / 2``, the size of the energies exchanged in a swing (J)."""
    return float(jnp.sum(cj.assembly.node_mass(model)) * jnp.linalg.norm(model.gravity) * LENGTH / 2)


def _random_state(model):
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    mask = dyn._free_mask(model)
    x = model.x0 + 0.05 * jax.random.normal(keys[0], model.x0.shape)
    phi = 0.3 * jax.random.normal(keys[1], (model.n_nodes, 3))
    q = jax.vmap(lambda qi, p: cj.rotations.quat_mul(qi, cj.rotations.quat_exp(p)))(model.q0, phi)
    v = jax.random.normal(keys[2], x.shape) * mask[:, :3]
    w = jax.random.normal(keys[3], x.shape) * mask[:, 3:]
    return x, q, v, w, mask


@pytest.mark.parametrize(
    "mass",
    [pytest.param(cj.ConsistentMass(), marks=pytest.mark.slow), cj.LumpedMass()],  # consistent: 2 compiles, ~2 min
    ids=["consistent", "lumped"],
)
def test_rates_match_initial_acceleration(model, mass):
    """The ODE accelerations (sparse/dense mass solve, or the block-diagonal path for lumped mass) equal the
    consistent accelerations of ``dynamics.initial_acceleration`` at a perturbed, moving, damped state."""
    x, q, v, w, mask = _random_state(model)
    physics = dyn._Physics(mass, cj.RayleighDamping(mass=0.1, stiffness=0.01))
    block = None if physics._has_elements(model) else fo._block_mass_inverse(model, physics, mask)
    assert (block is None) == isinstance(mass, cj.ConsistentMass)
    solver = cj.linalg.default_solver()
    rates = fo.ode_rates(model, physics, dyn._constant_one, solver, block_inverse=block)
    a, al, power = jax.jit(rates)(jnp.zeros(()), x, q, v, w)
    # jitted: op-by-op dispatch of the inertia kernels takes about a minute on the test machine
    reference = eqx.filter_jit(dyn.initial_acceleration)
    a_ref, al_ref = reference(model, physics, dyn._constant_one, x, q, v, w, jnp.zeros(()), solver)
    np.testing.assert_allclose(a, a_ref, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(a_ref))))
    np.testing.assert_allclose(al, al_ref, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(al_ref))))
    fd = physics.damping_force(model, x, q, v, w)
    np.testing.assert_allclose(power[1], jnp.sum(fd * jnp.concatenate([v, w], axis=1)), rtol=1e-12)
    assert float(power[1]) > 0.0  # damping dissipates


@pytest.mark.slow
def test_hht_and_tsit5_agree_on_the_pendulum(model, tsit5_swing):
    """HHT alpha = 0 with a small step and Tsit5 at rtol 1e-9 give the same tip trajectory to 1e-4 L."""
    hht = cj.simulate(model, 1.0, 5e-4, integrator=cj.HHT(alpha=0.0), save_every=20)
    np.testing.assert_allclose(hht.t, tsit5_swing.t, atol=1e-12)
    err = float(jnp.max(jnp.linalg.norm(hht.x[:, -1] - tsit5_swing.x[:, -1], axis=-1)))
    print(f"max tip distance HHT(0, dt=5e-4) - Tsit5(rtol 1e-9) over 1 s: {err:.3e} m")
    assert err < 1e-4 * LENGTH
    assert bool(tsit5_swing.success)
    # the tip has really swung: it fell by more than half the length
    assert float(tsit5_swing.x[-1, -1, 2]) < -0.5 * LENGTH or float(jnp.min(tsit5_swing.x[:, -1, 2])) < -0.5 * LENGTH


def test_tsit5_energy_drift(model, tsit5_long):
    """Undamped pendulum over three swings: total energy constant to 1e-7 of m g L / 2."""
    e = np.asarray(tsit5_long.energy)
    drift = float(np.max(np.abs(e - e[0]))) / _weight_scale(model)
    print(f"Tsit5 rtol 1e-9 energy drift over 5 s: {drift:.3e} of m g L / 2; "
          f"{int(tsit5_long.iterations.sum())} steps")
    assert drift < 1e-7
    # the energy exchange is real: kinetic energy reaches a good fraction of m g L / 2
    assert float(jnp.max(tsit5_long.energies["kinetic"])) > 0.5 * _weight_scale(model)


def test_quaternion_norm_and_supports(model, tsit5_long):
    """Raw ODE quaternions stay unit to 1e-9; the hinge (x y z rx rz of node 0) does not move."""
    drift = float(jnp.max(jnp.abs(jnp.linalg.norm(tsit5_long.q, axis=-1) - 1.0)))
    print(f"max | |q| - 1 | over 5 s with Tsit5 rtol 1e-9: {drift:.3e}")
    assert drift < 1e-9
    np.testing.assert_array_equal(tsit5_long.x[:, 0], jnp.broadcast_to(model.x0[0], tsit5_long.x[:, 0].shape))
    np.testing.assert_array_equal(tsit5_long.v[:, 0], 0.0)
    np.testing.assert_array_equal(tsit5_long.w[:, 0, 0], 0.0)
    np.testing.assert_array_equal(tsit5_long.w[:, 0, 2], 0.0)
    np.testing.assert_array_equal(tsit5_long.a[:, 0], 0.0)
    # the hinge turns about y only: the node's y axis stays the world y axis
    y_axis = jax.vmap(lambda q: cj.rotations.quat_rotate(q / jnp.linalg.norm(q), jnp.array([0.0, 1.0, 0.0])))(
        tsit5_long.q[:, 0]
    )
    np.testing.assert_allclose(y_axis, jnp.broadcast_to(jnp.array([0.0, 1.0, 0.0]), y_axis.shape), atol=1e-9)
    # bookkeeping of the output
    assert tsit5_long.x.shape == (ROWS + 1, model.n_nodes, 3)
    assert bool(jnp.all(tsit5_long.converged))
    assert int(tsit5_long.iterations[0]) == 0 and bool(jnp.all(tsit5_long.iterations[1:] > 0))


@pytest.mark.slow  # reverse-mode compile of the adaptive Tsit5 loop, ~4 min; see also benchmarks/trajectory_gradients.py
def test_gradient_matches_finite_differences():
    """d(tip x at 0.5 s)/dE through Tsit5 and RecursiveCheckpointAdjoint vs central differences (rel. 2e-4).

    The response is strongly nonlinear in E (central differences with a 1% step are 3% off), so the step is 3e-4 E:
    truncation about 3e-5, adaptive-step noise about 3e-6 relative."""
    base = _pendulum()

    def tip(E):
        m = eqx.tree_at(lambda mm: mm.beams.section.E, base, E * jnp.ones_like(base.beams.section.E))
        return cj.simulate(m, 0.5, 0.5 / ROWS, integrator=TSIT5, throw=False).x[-1, -1, 0]

    E0 = 5.0e6
    grad = float(jax.grad(tip)(jnp.asarray(E0)))
    h = 3e-4 * E0
    fd = float((tip(jnp.asarray(E0 + h)) - tip(jnp.asarray(E0 - h))) / (2 * h))
    print(f"d tip_x / dE: grad {grad:.6e}, central FD {fd:.6e}, relative difference {abs(grad - fd) / abs(fd):.2e}")
    assert abs(fd) > 0
    assert abs(grad - fd) <= 2e-4 * abs(fd)


FAILING_ROWS = 10
LUMPED_TSIT5 = cj.Diffrax(diffrax.Tsit5(), diffrax.PIDController(rtol=1e-8, atol=1e-11), max_steps=4000)


def _loaded_pendulum():
    """The pendulum with a tip force and moment ramped in by a time table (applied-load work) and Rayleigh
    damping (dissipated work), lumped mass (the block-diagonal mass path)."""
    sc = cj.scenes.flexible_pendulum(n=N_ELEMENTS, length=LENGTH)
    sc.add_load(N_ELEMENTS, force=(0.0, 0.0, -3.0), moment=(0.0, 0.5, 0.0))
    load = cj.TimeTable(np.array([0.0, 0.1]), np.array([0.0, 1.0]))  # lists warn in TimeTable (jnp.shape)
    return sc.build(), load, cj.RayleighDamping(mass=0.5, stiffness=1e-4)


def test_work_bookkeeping_and_failure_status():
    """Energy balance with applied-load and damping work carried as ODE states (lumped mass, block-diagonal
    path); then the same compiled program over a horizon beyond ``max_steps``: status, rows, throw."""
    model, load, damping = _loaded_pendulum()
    kwargs = dict(integrator=LUMPED_TSIT5, mass=cj.LumpedMass(), damping=damping, load=load)
    tr = cj.simulate(model, 0.2, 0.2 / FAILING_ROWS, **kwargs)
    assert bool(tr.success)
    parts = {k: np.asarray(v) for k, v in tr.energies.items()}
    assert parts["damping"][-1] > 1e-3 * _weight_scale(model)  # damping dissipated work
    assert abs(parts["external"][-1]) > 1e-3 * _weight_scale(model)  # the loads did work
    e = np.asarray(tr.energy)
    balance = float(np.max(np.abs(e - e[0]))) / _weight_scale(model)
    print(f"energy balance with load and damping work (Tsit5 rtol 1e-8): {balance:.2e} of m g L / 2")
    assert balance < 1e-7

    with pytest.raises(cj.SolverError, match="maximum number of steps") as info:
        cj.simulate(model, 20.0, 20.0 / FAILING_ROWS, **kwargs)
    bad = info.value.result
    assert bad.status == cj.RESULTS.max_steps_reached
    reached = np.asarray(bad.converged)
    assert reached[0] and not reached[-1]
    k = int(np.argmin(reached))  # first row not reached
    assert np.all(reached[:k]) and not np.any(reached[k:])
    assert bool(jnp.all(jnp.isfinite(bad.x)))
    np.testing.assert_array_equal(bad.x[k:], jnp.broadcast_to(bad.x[k - 1], bad.x[k:].shape))
    assert int(bad.iterations.sum()) <= LUMPED_TSIT5.max_steps
