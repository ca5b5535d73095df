"""Dynamics: inertia forces, modes, HHT (frequencies, energy, order, momentum, large rotations), damping, loads.

Every ``simulate`` call compiles once per (model shape, integrator, mass, number of saved rows); ``dt`` and the
steps per row are traced, so the tests reuse compiled programs where they can. Measured numbers are printed
(``pytest -s``).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import dynamics as dyn
from corojax import rotations as rot
from corojax.elements import beam
from corojax.linalg import to_dense

SECTION = cj.BeamSection(E=2.1e11, G=8.0e10, A=3.0e-4, Iy=2.0e-8, Iz=4.5e-8, J=3.0e-8, density=7800.0)


def random_quat(rng):
    v = rng.normal(size=4)
    return jnp.asarray(v / np.linalg.norm(v))


def random_dynamic_state(rng, strain=1e-2):
    """A rest element with node frames not aligned with it, moved to a strained, rotated configuration, with
    random rates."""
    x_a = rng.normal(size=3)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    L = rng.uniform(0.5, 2.0)
    x0 = jnp.asarray(np.stack([x_a, x_a + L * d]))
    q0 = jnp.stack([random_quat(rng), random_quat(rng)])
    ref = beam.beam_reference(x0[0], x0[1], q0[0], q0[1], jnp.asarray(np.cross(d, rng.normal(size=3))))
    du = rng.normal(size=(2, 6)) * np.array([strain * L] * 3 + [strain] * 3)
    x, q = dyn._apply(x0, q0, jnp.asarray(du))
    R = random_quat(rng)
    x = jax.vmap(lambda xi: rot.quat_rotate(R, xi))(x)
    q = jax.vmap(lambda qi: rot.quat_mul(R, qi))(q)
    v, w, a, al = (jnp.asarray(rng.normal(size=(2, 3))) for _ in range(4))
    return x, q, v, w, a, al, ref


@jax.jit
def _inertia_pair(x, q, v, w, a, al, ref):
    fast = dyn._element_inertia(lambda xx, qq: beam.velocity_blocks(xx, qq, ref), beam.consistent_mass(ref, SECTION), x, q, v, w, a, al)
    closed = beam.consistent_inertia_force(x, q, v, w, a, al, ref, SECTION)
    kin = lambda xx, qq, vv, ww: beam.kinetic_energy(xx, qq, vv, ww, ref, SECTION)  # noqa: E731
    slow = dyn.inertia_force(kin, x, q, v, w, a, al)

    # dT/dt along the motion (x + t v, q exp(t w), rates + t acc), to check the power balance (v, w) . F = dT/dt
    def T_along(s):
        xx, qq = dyn._apply(x, q, s * jnp.concatenate([v, w], axis=1))
        return kin(xx, qq, v + s * a, w + s * al)

    dT_dt = jax.jvp(T_along, (jnp.zeros(()),), (jnp.ones(()),))[1]
    return fast, closed, slow, dT_dt


def test_element_inertia_matches_lagrange_and_power_balance():
    """The generic structured form (AD of the blocks) and the closed form used by ConsistentMass both equal
    Lagrange's equations by AD of the kinetic energy, at strained states of 1 % and 30 %."""
    rng = np.random.default_rng(0)
    worst, worst_closed, worst_power = 0.0, 0.0, 0.0
    for strain in (1e-2, 1e-2, 1e-2, 0.3, 0.3, 0.3):
        x, q, v, w, a, al, ref = random_dynamic_state(rng, strain)
        fast, closed, slow, dT_dt = _inertia_pair(x, q, v, w, a, al, ref)
        scale = float(jnp.max(jnp.abs(slow)))
        worst = max(worst, float(jnp.max(jnp.abs(fast - slow))) / scale)
        worst_closed = max(worst_closed, float(jnp.max(jnp.abs(closed - slow.reshape(12)))) / scale)
        power = float(jnp.sum(closed.reshape(2, 6) * jnp.concatenate([v, w], axis=1)))
        worst_power = max(worst_power, abs(power - float(dT_dt)) / scale)
    print(f"\nconsistent inertia vs Lagrange (grad/jvp of T): structured {worst:.2e}, closed form {worst_closed:.2e}; "
          f"power balance {worst_power:.2e}")
    assert worst < 1e-11
    assert worst_closed < 1e-11
    assert worst_power < 1e-11


def _transported(ref):
    """``ref`` with the transported torsion hint."""
    return beam.BeamReference(ref.length, ref.q_offset, frame_hint="transported_y")


def _rolled_states(rng):
    """Unstrained states turned by -+angle per node about the frame's e3 (a roll-up: 0.6, 0.8, 0.9 pi, where the
    transported torsion hint blends in the transported y axes) with a twist of 0.3, and its frame hint."""
    for angle in (0.6 * np.pi, 0.8 * np.pi, 0.9 * np.pi):
        x, q, *_, ref = random_dynamic_state(rng, 0.0)
        R = beam.floating_frame(x, q, ref)[0]
        spin = [-(angle * R[:, 2] + 0.15 * R[:, 0]), angle * R[:, 2] + 0.15 * R[:, 0]]
        q = jnp.stack([rot.quat_mul(rot.quat_exp(spin[n]), q[n]) for n in range(2)])
        yield x, q, _transported(ref)


def test_frame_spin_jacobian_matches_autodiff():
    """Gamma (delta theta_F = Gamma delta u) equals the spin R_F^T dR_F of the frame by jacfwd: strained states with
    either torsion hint, and rolled-up ones past Chrono's hint (where the frame's e2 points against the sum of the
    carried y axes) with the transported one."""
    rng = np.random.default_rng(5)
    worst = 0.0
    states = []
    for strain in (0.0, 1e-2, 0.3):
        x, q, *_, ref = random_dynamic_state(rng, strain)
        states += [(x, q, ref), (x, q, _transported(ref))]
    rolled = list(_rolled_states(rng))
    for x, q, ref in rolled:
        carried_y = jax.vmap(rot.quat_to_matrix)(jax.vmap(rot.quat_mul)(q, ref.q_offset))[:, :, 1]
        assert float(jnp.sum(carried_y, axis=0) @ beam.floating_frame(x, q, ref)[0][:, 1]) < 0.0
    for x, q, ref in states + rolled:

        def frame_of(du):
            return beam.floating_frame(*dyn._apply(x, q, du.reshape(2, 6)), ref)[0]

        R = frame_of(jnp.zeros(12))
        spin = jnp.einsum("ji,jkl->ikl", R, jax.jacfwd(frame_of)(jnp.zeros(12)))  # skew(delta theta_F) per dof
        expected = jnp.stack([spin[2, 1], spin[0, 2], spin[1, 0]])
        np.testing.assert_allclose(np.asarray(spin + jnp.swapaxes(spin, 0, 1)), 0.0, atol=1e-12)
        worst = max(worst, float(jnp.max(jnp.abs(beam.frame_spin_jacobian(x, q, ref) - expected))))
    assert worst < 1e-12, worst


def test_rigid_motion_kinetic_energy_is_exact():
    """Hermite interpolation reproduces a rigid velocity field: T equals the rigid-body value."""
    rng = np.random.default_rng(1)
    x, q, _, _, _, _, ref = random_dynamic_state(rng, strain=0.0)
    frame = beam.floating_frame(x, q, ref)[0]
    L = float(ref.length)
    rho, A = float(SECTION.density), float(SECTION.A)
    I_local = np.diag([rho * (float(SECTION.Iy) + float(SECTION.Iz)) * L,
                       rho * A * L**3 / 12 + rho * float(SECTION.Iy) * L,
                       rho * A * L**3 / 12 + rho * float(SECTION.Iz) * L])
    # local y/z inertia: the element's y axis carries Iz-bending deflection (along y) -> rotary inertia rho Iz
    # about z, rho Iy about y
    I_world = np.asarray(frame) @ I_local @ np.asarray(frame).T
    omega = rng.normal(size=3)
    v_c = rng.normal(size=3)
    center = np.asarray(0.5 * (x[0] + x[1]))
    v = jnp.asarray(np.stack([v_c + np.cross(omega, np.asarray(xi) - center) for xi in x]))
    w = jax.vmap(lambda qi: rot.quat_rotate(rot.quat_conj(qi), jnp.asarray(omega)))(q)
    T = float(beam.kinetic_energy(x, q, v, w, ref, SECTION))
    exact = 0.5 * rho * A * L * v_c @ v_c + 0.5 * omega @ I_world @ omega
    print(f"\nrigid kinetic energy {T:.12g} vs exact {exact:.12g}")
    assert abs(T - exact) <= 1e-12 * exact


def test_lumped_node_inertia_matches_lumped_mass():
    rng = np.random.default_rng(2)
    x, q, _, _, _, _, ref = random_dynamic_state(rng, strain=0.0)
    m, J = beam.lumped_node_inertia(ref, SECTION)
    diag = beam.lumped_mass(ref, SECTION)
    assert np.isclose(float(m), float(diag[0]), rtol=1e-14)
    # the node inertias are the element-axis diagonal rotated into node axes: same eigenvalues
    for k in range(2):
        assert np.allclose(np.sort(np.linalg.eigvalsh(np.asarray(J[k]))), np.sort(np.asarray(diag[3:6])), rtol=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# modes and the time response


def _bending_y_modes(md, count=3):
    shapes = np.asarray(md.shapes)
    picks = []
    for i in range(shapes.shape[0]):
        s = np.abs(shapes[i])
        if s[:, 1].max() > 10 * max(s[:, 0].max(), s[:, 2].max(), 1e-300):
            picks.append(i)
    return picks[:count]


@pytest.fixture(scope="module")
def cantilever():
    sc = cj.scenes.cantilever_free_vibration(n=20, mode=1)
    model = sc.build()
    sec = cj.BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.02, height=0.01, density=7800.0)
    omega_exact = np.array(cj.scenes.CANTILEVER_BETA_L[:3]) ** 2 * np.sqrt(float(sec.E * sec.Iz) / float(sec.density * sec.A))
    return model, omega_exact


def test_cantilever_frequencies_consistent_and_lumped(cantilever):
    model, omega_exact = cantilever
    errors = {}
    for mass in (cj.ConsistentMass(), cj.LumpedMass()):
        md = cj.modes(model, 10, mass=mass)
        picks = _bending_y_modes(md)
        errors[type(mass).__name__] = np.asarray(md.omega)[picks] / omega_exact - 1.0
    print(f"\n20-element cantilever, first three bending frequencies vs Euler-Bernoulli closed form: "
          f"consistent {errors['ConsistentMass']}, lumped {errors['LumpedMass']}")
    assert np.all(np.abs(errors["ConsistentMass"]) < 5e-3)
    # lumped mass converges from below, more slowly (measured -0.12 %, -0.41 %, -0.68 %)
    assert np.all(errors["LumpedMass"] < 0.0) and np.all(np.abs(errors["LumpedMass"]) < 1e-2)


@pytest.mark.slow  # ~150 s (a 20-element consistent-mass HHT program); CI time, see tests/conftest.py
def test_time_response_matches_modes(cantilever):
    """Released with the velocity of closed-form mode k, the discrete modal coordinate oscillates at omega_k."""
    model, _ = cantilever
    md = cj.modes(model, 10)
    picks = _bending_y_modes(md)
    M = np.asarray(to_dense(model.dofs.pattern(), dyn.mass_matrix_values(model, cj.ConsistentMass())))
    free = model.dofs.free.array
    hht = cj.HHT(alpha=0.0)
    measured = []
    for k, idx in enumerate(picks, start=1):
        sc = cj.scenes.cantilever_free_vibration(n=20, mode=k)
        m_k = sc.build()
        omega = float(md.omega[idx])
        period = 2 * np.pi / omega
        dt = period / 100.0
        traj = cj.simulate(m_k, 200 * dt, dt, integrator=hht)  # 200 rows: one compiled program for all k
        dx = np.asarray(traj.x - m_k.x0[None])
        theta = np.asarray(jax.vmap(jax.vmap(lambda a, b: rot.quat_log(rot.quat_mul(rot.quat_conj(a), b))), in_axes=(None, 0))(m_k.q0, traj.q))
        u = np.concatenate([dx, theta], axis=2).reshape(dx.shape[0], -1)[:, free]
        eta = u @ M @ np.asarray(md.shapes[idx]).reshape(-1)[free]
        t = np.asarray(traj.t)
        s = np.sign(eta[1:])
        cross = np.nonzero(s[:-1] != s[1:])[0] + 1
        tc = t[cross] - eta[cross] * (t[cross + 1] - t[cross]) / (eta[cross + 1] - eta[cross])
        omega_measured = np.pi / np.mean(np.diff(tc))
        measured.append(omega_measured / omega - 1.0)
    print(f"\nmodal coordinate frequency (HHT alpha=0, 100 steps per period) vs modes(): {np.array(measured)}")
    # trapezoidal rule period elongation (omega h)^2 / 12 = 3.3e-4 at 100 steps per period
    assert np.all(np.abs(measured) < 1e-3)


def test_point_mass_frequency():
    """A light cantilever with a tip mass: omega = sqrt(3 EI / (m L^3))."""
    sec = cj.BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.02, height=0.01, density=1e-3)
    sc = cj.Scene()
    ids = sc.add_beam_line([0, 0, 0], [1.0, 0, 0], n=4, section=sec, up=(0, 1, 0))
    sc.fix(ids[0])
    sc.add_mass(ids[-1], 2.0)
    md = cj.modes(sc.build(), 2, mass=cj.LumpedMass())
    exact = np.sqrt(3 * float(sec.E * sec.Iz) / 2.0)
    picks = _bending_y_modes(md, 1)
    err = float(md.omega[picks[0]]) / exact - 1
    print(f"\ntip-mass cantilever frequency error {err:.2e}")
    assert abs(err) < 1e-4


def test_modes_derivatives_under_vmap_and_grad():
    """``cj.modes`` is differentiable: every frequency is proportional to sqrt(E) at fixed density, so
    d omega / dE = omega / (2 E); forward mode under ``jax.jit(jax.vmap(...))`` (its LAPACK calls stay one after the
    other: see corojax.batch) and reverse mode agree with it and with central differences."""
    E0, h = 2.1e11, 2.1e7

    def build(E):
        sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=0.02, height=0.01)
        sc = cj.Scene()
        ids = sc.add_beam_line([0, 0, 0], [1.0, 0, 0], n=6, section=sec, up=(0, 1, 0))
        sc.fix(ids[0])
        return sc.build()

    def lowest(E):
        return cj.modes(build(E), 3).omega[0]

    values, slopes = jax.jit(jax.vmap(lambda E: jax.jvp(lowest, (E,), (jnp.ones_like(E),))))(
        jnp.asarray([E0, E0 + h, E0 - h])
    )
    values, slopes = np.asarray(values), np.asarray(slopes)
    np.testing.assert_allclose(slopes, values / (2.0 * (E0 + np.array([0.0, h, -h]))), rtol=1e-9)
    np.testing.assert_allclose(slopes[0], (values[1] - values[2]) / (2.0 * h), rtol=1e-7)
    grad = jax.jit(jax.grad(lowest))(jnp.asarray(E0))
    np.testing.assert_allclose(float(grad), values[0] / (2.0 * E0), rtol=1e-9)


# ---------------------------------------------------------------------------------------------------------------
# free-floating beams: momentum, large rotations


def _free_beam(n, spin, center=(0.5, 0.0, 0.0), E=1e6):
    sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=0.05, height=0.03, density=1000.0)
    sc = cj.Scene()
    sc.add_beam_line([0, 0, 0], [1, 0, 0], n=n, section=sec, up=(0, 0, 1))
    sc.set_rigid_velocity(velocity=(0.1, 0.2, 0.0), angular_velocity=spin, center=center)
    return sc.build()


def _momentum_drift(model, traj, mass):
    P, L = jax.vmap(lambda x, q, v, w: dyn.momentum(model, x, q, v, w, mass))(traj.x, traj.q, traj.v, traj.w)
    P, L = np.asarray(P), np.asarray(L)
    return (np.abs(P - P[0]).max() / np.linalg.norm(P[0]), np.abs(L - L[0]).max() / np.linalg.norm(L[0]))


def test_free_beam_momentum():
    """Lumped mass, HHT alpha=0: linear momentum is exact (self-equilibrated internal forces, constant mass);
    angular momentum of a tumbling, deforming beam is conserved to O(h^2) (the trapezoidal rule is not the
    midpoint rule); a spin about the beam's own axis is conserved exactly."""
    mass = cj.LumpedMass()
    hht = cj.HHT(alpha=0.0)
    tumbling = _free_beam(4, spin=(3.0, 0.0, 4.0))
    drifts = {}
    for dt in (0.005, 0.0025):
        traj = cj.simulate(tumbling, 1.0, dt, integrator=hht, mass=mass, save_every=int(round(0.05 / dt)))
        drifts[dt] = _momentum_drift(tumbling, traj, mass)
    axial = _free_beam(4, spin=(7.0, 0.0, 0.0))
    traj = cj.simulate(axial, 1.0, 0.005, integrator=hht, mass=mass, save_every=10)
    p_axial, l_axial = _momentum_drift(axial, traj, mass)
    ratio = drifts[0.005][1] / drifts[0.0025][1]
    print(f"\nfree tumbling beam: (linear, angular) momentum drift {drifts}; angular ratio for h/2 {ratio:.2f}; "
          f"own-axis spin {p_axial:.1e}, {l_axial:.1e}")
    for p, _ in drifts.values():
        assert p < 1e-10
    assert 3.0 < ratio < 5.0
    assert p_axial < 1e-10 and l_axial < 1e-10


@pytest.mark.slow
def test_large_rotations_many_turns_stay_stable():
    """Spun about its axis (16 rad/s) and transversally (5 rad/s) for 10,000 steps: ~40 transverse and ~130 axial
    turns; quaternions stay unit to 1e-12 and the energy stays bounded."""
    model = _free_beam(2, spin=(16.0, 0.0, 5.0))
    traj = cj.simulate(model, 50.0, 0.005, integrator=cj.HHT(alpha=0.0), mass=cj.LumpedMass(), save_every=100)
    qn = np.abs(np.linalg.norm(np.asarray(traj.q), axis=-1) - 1.0).max()
    E = np.asarray(traj.energy)
    print(f"\n10,000 steps: max | |q| - 1 | = {qn:.1e}, energy range / E0 = {(E.max() - E.min()) / E[0]:.2e}, "
          f"iterations per step {float(traj.iterations.sum()) / 10000:.2f}")
    assert bool(jnp.all(traj.converged))
    assert qn < 1e-12
    assert (E.max() - E.min()) / E[0] < 1e-2


# ---------------------------------------------------------------------------------------------------------------
# damping, loads, initial state


@pytest.mark.parametrize(
    "mass",
    [pytest.param(cj.ConsistentMass(), marks=pytest.mark.slow), cj.LumpedMass()],  # consistent weight: Lagrange test
    ids=["consistent", "lumped"],
)
def test_free_beam_under_gravity_starts_in_free_fall(mass):
    """A free, unstrained beam (inclined, node frames not aligned with it, a point mass) released from rest falls
    with a = g at every node and no angular acceleration: the weight comes from the mass model (for the consistent
    mass, ``M g`` with end moments), so gravity excites no deformation. Also through a short HHT run."""
    sec = cj.BeamSection.rectangle(E=1e6, nu=0.3, width=0.05, height=0.03, density=1000.0)
    sc = cj.Scene()
    ids = sc.add_beam_line([0.1, -0.2, 0.3], [0.9, 0.4, -0.1], n=4, section=sec, up=(0.3, 0.0, 1.0))
    sc.add_mass(ids[2], 0.3, inertia=(1e-3, 2e-3, 3e-3))
    g = np.array([0.0, 0.0, -9.81])
    sc.add_gravity(tuple(g))
    model = sc.build()
    phys = dyn._Physics(mass, None)
    # jitted: op-by-op dispatch of the inertia kernels is slow
    a, al = eqx.filter_jit(dyn.initial_acceleration)(model, phys, dyn._constant_one, model.x0, model.q0, model.v0,
                                                     model.w0, jnp.zeros(()), cj.Dense())
    np.testing.assert_allclose(np.asarray(a), np.broadcast_to(g, a.shape), atol=1e-10)
    np.testing.assert_allclose(np.asarray(al), 0.0, atol=1e-9)
    if isinstance(mass, cj.LumpedMass):
        return  # the lumped weight was always m g; the HHT run below checks the consistent one
    traj = cj.simulate(model, 0.02, 0.005, integrator=cj.HHT(alpha=0.0), mass=mass)
    t = np.asarray(traj.t)[:, None, None]
    np.testing.assert_allclose(np.asarray(traj.x), np.asarray(model.x0)[None] + 0.5 * t**2 * g, atol=1e-10)
    E = np.asarray(traj.energy)
    assert np.abs(E - E[0]).max() < 1e-9 * np.abs(np.asarray(traj.energies["gravity"])).max()


def test_simulate_rejects_bad_arguments():
    model = cj.scenes.flexible_pendulum(n=2).build()
    with pytest.raises(ValueError, match="whole number"):
        cj.simulate(model, 1.0, 0.3)
    with pytest.raises(ValueError, match="save_every"):
        cj.simulate(model, 1.0, 0.1, save_every=3)
    with pytest.raises(ValueError, match="alpha"):
        cj.HHT(alpha=0.5)
    with pytest.raises(ValueError, match="mass"):
        cj.simulate(model, 1.0, 0.1, mass="lumped")
    with pytest.raises(ValueError, match="all six dofs"):
        cj.simulate(model, 1.0, 0.1, motion=cj.PrescribedMotion(nodes=(0,), motion=lambda t: None))


def test_stiffness_damping_closed_form_matches_autodiff():
    """The closed-form local deformation Jacobian equals jacfwd of the local deformations, and the stiffness
    damping force ``c_K B^T K B r`` equals its AD form (jvp for ``B r``, vjp for ``B^T``), strained states."""
    rng = np.random.default_rng(6)
    for strain in (0.0, 1e-2, 0.3):
        x, q, v, w, _, _, ref = random_dynamic_state(rng, strain)

        def d_of(du):
            return beam.local_deformation(*dyn._apply(x, q, du.reshape(2, 6)), ref)

        zero = jnp.zeros(12)
        B = beam.local_deformation_jacobian(x, q, ref)
        np.testing.assert_allclose(np.asarray(B), np.asarray(jax.jacfwd(d_of)(zero)), rtol=0, atol=1e-13)
        rates = jnp.concatenate([v, w], axis=1).reshape(12)
        K = beam.local_stiffness(ref, SECTION)
        expected = 0.01 * jax.vjp(d_of, zero)[1](K @ jax.jvp(d_of, (zero,), (rates,))[1])[0]
        f = beam.stiffness_damping_force(x, q, v, w, ref, SECTION, 0.01)
        np.testing.assert_allclose(np.asarray(f), np.asarray(expected), rtol=0, atol=1e-12 * float(jnp.abs(expected).max()))
