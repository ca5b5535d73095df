"""The momentum-conserving midpoint integrator (cj.Midpoint): momenta of a free tumbling beam, energy, order,
unit quaternions. (Midpoint runs in the same compiled step loop as HHT, whose vmap is tested in test_batch.py.)

The free-beam tests share one compiled program (free beam, 4 elements, lumped mass, 20 saved rows; ``dt`` and the
steps per row are traced).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj

from test_dynamics import _free_beam, _momentum_drift

ROWS = 20
SPIN = (3.0, 0.0, 4.0)


def _run(model, t_end, dt, mass):
    return cj.simulate(model, t_end, dt, integrator=cj.Midpoint(), mass=mass, save_every=int(round(t_end / ROWS / dt)))


@pytest.fixture(scope="module")
def tumbling():
    return _free_beam(4, spin=SPIN)


def test_midpoint_conserves_momenta_of_a_free_beam(tumbling):
    """A free beam tumbling (and deforming) for 0.5 s: linear and angular momentum constant to 1e-8 relative (HHT
    alpha = 0 drifts by 1.6e-4 in angular momentum over 1 s at dt = 5 ms, tests/test_dynamics.py); the energy
    oscillates by O(h^2) without drift; quaternions stay unit."""
    mass = cj.LumpedMass()
    drift, energy = {}, {}
    for dt in (0.005, 0.0025):
        traj = _run(tumbling, 0.5, dt, mass)
        assert bool(jnp.all(traj.converged))
        drift[dt] = _momentum_drift(tumbling, traj, mass)
        E = np.asarray(traj.energy)
        energy[dt] = (E.max() - E.min()) / E[0]
        qn = np.abs(np.linalg.norm(np.asarray(traj.q), axis=-1) - 1.0).max()
        assert qn < 1e-12
    ratio = energy[0.005] / energy[0.0025]
    print(f"\nMidpoint, lumped, free tumbling beam: (linear, angular) momentum drift {drift}; energy range / E0 "
          f"{energy} (ratio {ratio:.2f} for h/2)")
    for p, l_ in drift.values():
        assert p < 1e-8 and l_ < 1e-8
    # second-order energy error, no drift: halving the step divides the range by about 4
    assert energy[0.005] < 1e-3
    assert 3.0 < ratio < 5.0


def test_midpoint_order_two(tumbling):
    """Trajectory error of the free beam at t = 0.2 s (all nodes) against 8x smaller steps: log-log slope ~2
    (the reference's own error is 1/64 of the finest run's)."""
    mass = cj.LumpedMass()
    t_end = 0.2
    dts = np.array([0.0025, 0.00125, 0.000625])
    ref = _run(tumbling, t_end, dts[-1] / 8, mass)
    errors = [float(jnp.max(jnp.abs(_run(tumbling, t_end, dt, mass).x[-1] - ref.x[-1]))) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    print(f"\nMidpoint errors {np.array(errors)} at dt {dts}: order {slope:.3f}")
    assert 1.8 < slope < 2.3


def test_midpoint_rejects_damping_and_prescribed_motion(tumbling):
    with pytest.raises(ValueError, match="damping"):
        cj.simulate(tumbling, 0.1, 0.01, integrator=cj.Midpoint(), damping=cj.RayleighDamping(mass=1.0))
    pinned = cj.scenes.flexible_pendulum(n=2).build()
    motion = cj.PrescribedMotion(nodes=(0,), motion=lambda t: None)
    with pytest.raises(ValueError):
        cj.simulate(pinned, 0.1, 0.01, integrator=cj.Midpoint(), motion=motion)
