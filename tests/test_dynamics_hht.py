"""HHT integration over long runs: pendulum energy, order of accuracy, damping, load ramps, prescribed motion.

Split from tests/test_dynamics.py so that the two long files run on different test workers.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import rotations as rot

from test_dynamics import _free_beam  # noqa: F401  (shared scene helper)


@pytest.fixture(scope="module")
def cantilever():
    return cj.scenes.cantilever_free_vibration(n=10, mode=1).build(), None


# ---------------------------------------------------------------------------------------------------------------
# pendulum: energy and order


def _period_crossings(traj):
    tip = np.asarray(traj.x[:, -1, 0])
    t = np.asarray(traj.t)
    idx = np.nonzero(np.diff(np.sign(tip)) != 0)[0]
    return t[idx]


@pytest.mark.parametrize("alpha", [0.0, -0.1])
def test_pendulum_energy(alpha):
    model = cj.scenes.flexible_pendulum(n=4).build()
    # alpha as an array: a traced leaf, so both alphas run one compiled program
    traj = cj.simulate(model, 12.0, 0.005, integrator=cj.HHT(alpha=jnp.asarray(alpha)), save_every=4)
    E = np.asarray(traj.energy)
    scale = np.abs(np.asarray(traj.energies["gravity"])).max()
    crossings = _period_crossings(traj)
    swings = (len(crossings)) / 2.0
    drift = np.abs(E - E[0]).max() / scale
    growth = (np.maximum.accumulate(E) - E[0]).max() / scale
    print(f"\npendulum alpha={alpha}: {swings} periods in 12 s, max |E - E0| / max|V_g| = {drift:.2e}, "
          f"max growth {growth:.2e}, final {(E[-1] - E[0]) / scale:.2e}, Newton iterations per step "
          f"{float(traj.iterations.sum()) / 2400:.2f}")
    assert swings >= 5
    if alpha == 0.0:
        assert drift < 5e-3
    else:
        # numerical dissipation: the energy never rises above its initial value (step to step it may wobble by
        # the O(h^2) error of the bookkeeping; printed)
        print(f"  largest step-to-step rise {np.diff(E).max() / scale:.2e}")
        assert np.all(E <= E[0] + 1e-9 * scale)
        assert E[-1] < E[0]


@pytest.mark.slow
def test_hht_order_two():
    """Tip error of a soft pendulum at t = 0.2 s against a run with 16x smaller steps: log-log slope ~2 over four
    step sizes, for alpha = 0 and -0.1 (lumped mass; see the module docstring of corojax.dynamics for the
    consistent mass, whose error does not yet decrease cleanly on this problem)."""
    model = cj.scenes.flexible_pendulum(n=4, E=5e5).build()
    t_end = 0.2
    dts = np.array([0.005, 0.0025, 0.00125, 0.000625])
    slopes = {}
    for alpha in (0.0, -0.1):
        hht = cj.HHT(alpha=jnp.asarray(alpha))
        # one saved row after the initial state and alpha as an array: every dt and alpha run one compiled program
        run = lambda dt: cj.simulate(model, t_end, dt, integrator=hht, mass=cj.LumpedMass(),  # noqa: E731
                                     save_every=int(round(t_end / dt)))
        ref = run(dts[-1] / 16)
        errors = [float(jnp.linalg.norm(run(dt).x[-1, -1] - ref.x[-1, -1])) for dt in dts]
        slopes[alpha] = np.polyfit(np.log(dts), np.log(errors), 1)[0]
        print(f"\nHHT alpha={alpha} tip errors {np.array(errors)} at dt {dts}: order {slopes[alpha]:.3f}")
    for slope in slopes.values():
        assert 1.8 < slope < 2.3


def test_rayleigh_damping_ratio_and_energy_balance(cantilever):
    """Stiffness-proportional damping gives the modal damping ratio zeta = c_K omega / 2 (log decrement of the
    first mode); kinetic + strain + dissipated work stays constant."""
    model, _ = cantilever
    lumped = cj.LumpedMass()  # the damping law does not depend on the mass model; lumped compiles fastest
    omega = float(cj.modes(model, 1, mass=lumped).omega[0])
    zeta = 0.02
    damping = cj.RayleighDamping(stiffness=2 * zeta / omega)
    period = 2 * np.pi / omega
    dt = period / 100.0
    traj = cj.simulate(model, 200 * dt, dt, integrator=cj.HHT(alpha=0.0), mass=lumped, damping=damping)
    y = np.asarray(traj.x[:, -1, 1])
    t = np.asarray(traj.t)
    peaks = [i for i in range(1, len(y) - 1) if y[i] > y[i - 1] and y[i] >= y[i + 1] and y[i] > 0]
    decrement = np.log(y[peaks[0]] / y[peaks[1]])
    zeta_measured = decrement / np.sqrt(4 * np.pi**2 + decrement**2)
    E = np.asarray(traj.energy)
    lost = float(traj.energies["damping"][-1])
    print(f"\nzeta target {zeta}, measured {zeta_measured:.5f} (peaks at {t[peaks[:2]]}); dissipated "
          f"{lost / E[0]:.3f} of E0, energy balance error {np.abs(E - E[0]).max() / E[0]:.2e}")
    assert abs(zeta_measured / zeta - 1) < 0.03
    assert lost > 0.3 * E[0]
    assert np.abs(E - E[0]).max() < 2e-3 * E[0]


@pytest.mark.slow  # its own compiled program (damped free beam), ~2 min
def test_stiffness_damping_leaves_rigid_spin_alone():
    """A stiff beam turning by 1 rad: the damping acts on local deformation rates, so the rotation is not damped
    (a damping force c_K K0 v with the rest stiffness would be, once the beam has turned)."""
    model = _free_beam(2, spin=(0.0, 0.0, 2.0), E=1e11)
    traj = cj.simulate(model, 0.5, 0.005, integrator=cj.HHT(alpha=0.0), mass=cj.LumpedMass(),
                       damping=cj.RayleighDamping(stiffness=1e-2), save_every=10)
    lost = float(traj.energies["damping"][-1])
    E0 = float(traj.energy[0])
    print(f"\nrigid spin with stiffness damping: dissipated {lost / E0:.2e} of E0")
    assert lost < 1e-5 * E0  # measured 2.2e-6: the centrifugal stretching of the elastic beam is damped


@pytest.mark.slow  # its own compiled program, 800 steps
def test_slow_load_ramp_reaches_static_solution():
    """A tip load ramped (TimeTable) over many periods and held: the response settles on the static solution."""
    sc = cj.scenes.cantilever_tip_load(n=4, length=1.0, section=cj.BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.02, height=0.01, density=7800.0), load=50.0)
    model = sc.build()
    static = cj.solve_static(model, steps=1)
    omega = float(cj.modes(model, 1, mass=cj.LumpedMass()).omega[0])
    period = 2 * np.pi / omega
    ramp = cj.TimeTable([0.0, 20 * period, 40 * period], [0.0, 1.0, 1.0])
    traj = cj.simulate(model, 40 * period, period / 20, integrator=cj.HHT(alpha=-0.1), mass=cj.LumpedMass(),
                       load=ramp, save_every=20)
    tip = float(traj.x[-1, -1, 2] - model.x0[-1, 2])
    tip_static = float(static.x[-1, 2] - model.x0[-1, 2])
    print(f"\nramped load: dynamic tip {tip:.6e}, static {tip_static:.6e}")
    assert abs(tip / tip_static - 1) < 1e-2


@pytest.mark.slow  # its own compiled program (prescribed motion), ~1 min
def test_prescribed_hub_spin_up_stretches_the_beam():
    """A beam clamped to a hub spun up smoothly about z (PrescribedMotion) follows the hub and, at constant speed,
    stretches by the centrifugal load: elongation rho omega^2 L^3 / (3 E) (small-strain bar)."""
    E, rho, L = 1.0e9, 1000.0, 1.0  # first bending frequency ~50 rad/s, well above the hub speed
    sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=0.05, height=0.05, density=rho)
    sc = cj.Scene()
    ids = sc.add_beam_line([0, 0, 0], [L, 0, 0], n=8, section=sec, up=(0, 0, 1))
    sc.fix(ids[0])
    model = sc.build()
    omega, t_up = 6.0, 1.0

    def angle(t):
        # smooth spin-up (Simo & Vu-Quoc's profile) to omega at t_up, then constant speed
        up = omega / t_up * (t**2 / 2 + (t_up / (2 * jnp.pi)) ** 2 * (jnp.cos(2 * jnp.pi * t / t_up) - 1))
        return jnp.where(t < t_up, up, omega * (t - t_up / 2))

    def hub(t):
        q = rot.quat_exp(jnp.stack([jnp.zeros_like(t), jnp.zeros_like(t), angle(t)]))
        return jnp.zeros((1, 3), t.dtype), q[None]

    motion = cj.PrescribedMotion(nodes=(ids[0],), motion=hub)
    # lumped mass (8 elements: the lumped centrifugal load elongates the bar 0.8 % more than the continuum)
    traj = cj.simulate(model, 2.0, 0.002, integrator=cj.HHT(alpha=-0.1), mass=cj.LumpedMass(), motion=motion,
                       save_every=10)
    tip = np.asarray(traj.x[:, -1])
    t = np.asarray(traj.t)
    late = t > 1.5
    r = np.linalg.norm(tip[late, :2], axis=1)
    stretch = r.mean() - L
    exact = rho * omega**2 * L**3 / (3 * E)
    tip_angle = np.unwrap(np.arctan2(tip[:, 1], tip[:, 0]))
    lag = np.abs(tip_angle[late] - np.asarray(angle(jnp.asarray(t[late])))).max()
    print(f"\nspin-up: elongation {stretch:.4e} vs rho w^2 L^3 / 3E = {exact:.4e}; tip angle lag {lag:.2e} rad")
    assert abs(stretch / exact - 1) < 0.05
    assert lag < 2e-2
    assert np.allclose(np.asarray(traj.x[:, 0]), 0.0)


# ---------------------------------------------------------------------------------------------------------------
# Simo and Vu-Quoc's right-angle cantilever: a classical benchmark whose inertia is given apart from the geometry


def test_right_angle_cantilever_converges_in_dt_and_keeps_its_energy():
    """HHT alpha = 0 over t in [0, 15] at dt = 0.05 and 0.025 (one compiled program): the out-of-plane elbow and
    tip displacements agree to 1 % of their range at the saved times, and after the load pulse (t >= 2) the total
    energy stays within 1e-3 of the work the pulse did (measured: a drift ~4x smaller at the smaller step)."""
    model = cj.scenes.right_angle_cantilever(n=10).build()
    elbow, tip = 10, 20  # node ids: the first member's nodes are 0..10, the second's 10..20 (simulate raises on failure)
    runs = {}
    for dt in (0.05, 0.025):
        runs[dt] = cj.simulate(model, 15.0, dt, integrator=cj.HHT(alpha=jnp.asarray(0.0)),
                               load=cj.scenes.right_angle_cantilever_load, save_every=int(round(0.25 / dt)))
    z = {dt: np.asarray(r.x[:, [elbow, tip], 2]) for dt, r in runs.items()}
    span = np.ptp(z[0.025], axis=0)
    worst = np.abs(z[0.05] - z[0.025]).max(axis=0) / span
    t = np.asarray(runs[0.025].t)
    drifts = {}
    for dt, r in runs.items():
        E = np.asarray(r.energy)
        after = t >= 2.0
        work = -float(np.asarray(r.energies["external"])[after][0])
        drifts[dt] = np.abs(E[after] - E[after][0]).max() / work
    print(f"\nright-angle cantilever: elbow z in [{z[0.025][:, 0].min():.3f}, {z[0.025][:, 0].max():.3f}], tip z in "
          f"[{z[0.025][:, 1].min():.3f}, {z[0.025][:, 1].max():.3f}] (t <= 15); dt 0.05 vs 0.025: {worst} of the "
          f"ranges; energy drift after the pulse / its work: {drifts}")
    assert np.all(worst < 1e-2)
    assert drifts[0.025] < 1e-3 and drifts[0.025] < drifts[0.05]
