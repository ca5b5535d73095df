"""Exact gradients of trajectory functionals through HHT (corojax/adjoint.py): reverse and forward mode through the
checkpointed fixed-step march (implicit step derivatives), both against central finite differences.

Two compiled programs serve every check: ``jit(vmap(value_and_grad))`` of the misfit (reverse mode, evaluated on
the parameters and their central-difference neighbours in one batch) and ``jit(jacfwd)`` of (misfit, final
energy) (forward mode). Fixed steps and a tight Newton tolerance make the discrete trajectory a smooth function of
the parameters, so central differences resolve its derivative. Newton runs with the hand CRF tangent (cheaper to
compile than the default); the implicit step derivatives use the exact tangent whichever Newton used."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError

import corojax as cj

# theta = (E (Pa), initial angle below the horizontal (rad), initial angular velocity about y (rad/s),
#          Rayleigh c_M (1/s))
THETA = np.array([5.0e6, 0.3, 0.4, 0.5])
NP = THETA.size
STEPS_FD = 1e-4 * THETA  # central-difference steps
T_END, DT, SAVE_EVERY = 0.08, 0.008, 2
TOL = dict(tol=1e-14, increment_tol=1e-12)


def pendulum(E, angle, omega) -> cj.Model:
    """A flexible pendulum of 2 elements (1 m, radius 2 cm) hinged about y, released at ``angle`` spinning at
    ``omega`` about y; every float is a traced parameter."""
    sc = cj.scenes.flexible_pendulum(n=2, E=E, angle=angle)
    sc.set_rigid_velocity(angular_velocity=jnp.stack([jnp.zeros_like(omega), omega, jnp.zeros_like(omega)]))
    return sc.build()


MEASURED = np.array([[0.95, 0.0, -0.3]]) + np.linspace(0.0, 0.1, int(round(T_END / DT / SAVE_EVERY)) + 1)[:, None]


def trajectory(theta, adjoint):
    hht = cj.HHT(alpha=-0.1, adjoint=adjoint, tangent=cj.CRFTangent(), **TOL)
    model = pendulum(theta[0], theta[1], theta[2])
    damping = cj.RayleighDamping(mass=theta[3])
    return cj.simulate(model, T_END, DT, integrator=hht, save_every=SAVE_EVERY, mass=cj.LumpedMass(), damping=damping)


def misfit_and_energy(theta, adjoint):
    """Mean squared distance of the tip path to ``MEASURED`` and the total energy at the final time."""
    traj = trajectory(theta, adjoint)
    return jnp.mean(jnp.sum((traj.x[:, -1] - MEASURED) ** 2, axis=-1)), traj.energy[-1]


@pytest.fixture(scope="module")
def reverse():
    """Reverse mode (checkpointed fixed steps) at THETA and its central-difference neighbours, one batch."""
    points = [THETA] + [THETA + s * STEPS_FD[i] * np.eye(NP)[i] for i in range(NP) for s in (1.0, -1.0)]
    adjoint = cj.CheckpointAdjoint(levels=1)
    fun = jax.jit(jax.vmap(jax.value_and_grad(lambda t: misfit_and_energy(t, adjoint), has_aux=True)))
    (values, energies), grads = fun(jnp.asarray(np.stack(points)))
    values, energies = np.asarray(values), np.asarray(energies)
    fd = (values[1::2] - values[2::2]) / (2.0 * STEPS_FD)
    fd_energy = (energies[1::2] - energies[2::2]) / (2.0 * STEPS_FD)
    return np.asarray(grads), fd, fd_energy


@pytest.fixture(scope="module")
def forward():
    """Forward mode (checkpointed fixed steps): Jacobian of (misfit, final energy), (2, NP)."""
    adjoint = cj.CheckpointAdjoint(levels=1)
    jac = jax.jit(jax.jacfwd(lambda t: jnp.stack(misfit_and_energy(t, adjoint))))(jnp.asarray(THETA))
    return np.asarray(jac)


def test_reverse_matches_central_differences(reverse):
    grads, fd, _ = reverse
    assert np.all(np.abs(fd) > 0)
    np.testing.assert_allclose(grads[0], fd, rtol=1e-6)


@pytest.mark.slow
def test_forward_matches_central_differences(forward, reverse):
    _, fd, fd_energy = reverse
    np.testing.assert_allclose(forward[0], fd, rtol=1e-6)
    np.testing.assert_allclose(forward[1], fd_energy, rtol=1e-6, atol=1e-9 * np.abs(fd_energy).max())


@pytest.mark.slow
def test_forward_equals_reverse(forward, reverse):
    """jacfwd (unbatched) equals the reverse-mode gradient of the vmapped march."""
    grads, _, _ = reverse
    np.testing.assert_allclose(grads[0], forward[0], rtol=1e-9)


def test_vmapped_reverse_gradients_are_per_item(reverse):
    """Every item of the vmapped value_and_grad is the gradient at its own point: neighbours differ from the centre
    by O(step)."""
    grads, _, _ = reverse
    assert np.all(np.abs(grads[1:] - grads[0]) < 1e-2 * np.abs(grads[0]))
    assert not np.allclose(grads[1], grads[0], rtol=1e-12, atol=0.0)


def test_newton_failure_is_a_status():
    """A fixed-step march whose Newton cannot converge reports step_failed and holds the last state (no NaN)."""
    model = pendulum(jnp.asarray(5e6), jnp.asarray(0.3), jnp.asarray(0.0))
    hht = cj.HHT(adjoint=cj.CheckpointAdjoint(levels=1), max_iterations=1, **TOL)
    traj = cj.simulate(model, 0.02, 0.01, integrator=hht, throw=False, mass=cj.LumpedMass())
    assert traj.status == cj.RESULTS.step_failed
    assert not bool(np.any(np.asarray(traj.converged[1:])))
    assert np.all(np.isfinite(np.asarray(traj.x)))
    np.testing.assert_array_equal(np.asarray(traj.x[-1]), np.asarray(traj.x[0]))
    with pytest.raises(cj.SolverError):
        cj.simulate(model, 0.02, 0.01, integrator=hht, mass=cj.LumpedMass())
    with pytest.raises(ValueError, match="levels"):
        cj.CheckpointAdjoint(levels=-1)
    with pytest.raises((ValueError, TypeCheckError), match="adjoint"):
        cj.HHT(adjoint="checkpoint")


@pytest.mark.slow
def test_stiffness_damping_gradient_matches_central_differences():
    """Gradient with respect to the stiffness-proportional Rayleigh coefficient c_K (and E): reverse and forward
    mode vs central differences (slow: two programs of ~2 min compile each on 2 cores)."""
    adjoint = cj.CheckpointAdjoint(levels=1)

    def misfit(theta):
        hht = cj.HHT(alpha=-0.1, adjoint=adjoint, **TOL)
        traj = cj.simulate(pendulum(theta[0], 0.3, 0.4), T_END, DT, integrator=hht, save_every=SAVE_EVERY,
                           mass=cj.LumpedMass(), damping=cj.RayleighDamping(mass=0.5, stiffness=theta[1]))
        return jnp.mean(jnp.sum((traj.x[:, -1] - MEASURED) ** 2, axis=-1))

    theta = jnp.asarray([5.0e6, 2e-3])
    rev = np.asarray(jax.jit(jax.grad(misfit))(theta))
    fwd = np.asarray(jax.jit(jax.jacfwd(misfit))(theta))
    value = jax.jit(misfit)
    h = 1e-4 * np.asarray(theta)
    fd = np.array([(float(value(theta + h[i] * jnp.eye(2)[i])) - float(value(theta - h[i] * jnp.eye(2)[i]))) / (2 * h[i])
                   for i in range(2)])
    assert np.all(np.abs(fd) > 0)
    np.testing.assert_allclose(rev, fd, rtol=1e-6)
    np.testing.assert_allclose(fwd, rev, rtol=1e-9)
