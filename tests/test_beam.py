"""CR Euler-Bernoulli beam element: objectivity, patch test, tangents, energy, batching, an end-to-end solve."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import rotations as rot
from corojax.elements import beam

# jitted element functions: eager op-by-op dispatch is slow and not what users run
force = jax.jit(beam.internal_force)
energy = jax.jit(beam.strain_energy)
increment = jax.jit(beam.apply_increment)
crf = jax.jit(beam.crf_tangent, static_argnames="geometric_H")
crf_sym = jax.jit(beam.symmetric_crf_tangent)
autodiff = jax.jit(beam.autodiff_tangent)
exact = jax.jit(beam.exact_force_and_tangent)
energy_grad = jax.jit(beam.energy_gradient)

SECTION = cj.BeamSection(E=2.1e11, G=8.0e10, A=3.0e-4, Iy=2.0e-8, Iz=4.5e-8, J=3.0e-8, density=7800.0)


def random_quat(rng):
    v = rng.normal(size=4)
    return jnp.asarray(v / np.linalg.norm(v))


def random_element(rng, length=None):
    """Rest positions, rest node quaternions (not aligned with the element) and reference data."""
    x_a = jnp.asarray(rng.normal(size=3))
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    L = rng.uniform(0.3, 2.0) if length is None else length
    x_b = x_a + L * jnp.asarray(direction)
    q0 = jnp.stack([random_quat(rng), random_quat(rng)])
    up = jnp.asarray(np.cross(direction, rng.normal(size=3)))
    ref = beam.beam_reference(x_a, x_b, q0[0], q0[1], up)
    return jnp.stack([x_a, x_b]), q0, ref


def rigid_motion(x, q, rotation_quat, translation):
    """Apply the rigid motion ``x -> R x + t``, ``q -> q_R q`` to the two nodes."""
    x_new = jax.vmap(lambda xi: rot.quat_rotate(rotation_quat, xi))(x) + translation[None, :]
    q_new = jax.vmap(lambda qi: rot.quat_mul(rotation_quat, qi))(q)
    return x_new, q_new


def strain_increment(rng, amplitude, length):
    """A random deformational increment: relative displacements ~ amplitude*L, rotations ~ amplitude."""
    du = rng.normal(size=12)
    du[[0, 1, 2, 6, 7, 8]] *= amplitude * length
    du[[3, 4, 5, 9, 10, 11]] *= amplitude
    return jnp.asarray(du)


def force_scale(section):
    return float(section.E * section.A)


def rigid_rotations(rng, x):
    """Rigid rotations: random, beyond pi (double cover), and half turns about the element's own axis."""
    axis = np.array(x[1] - x[0])
    axis /= np.linalg.norm(axis)
    out = [random_quat(rng) for _ in range(4)]
    out += [rot.quat_exp(t * jnp.asarray(axis)) for t in (np.pi, -np.pi)]
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    out += [rot.quat_exp(jnp.asarray(a * n)) for a in (np.pi - 1e-7, np.pi, 1.5 * np.pi, 2 * np.pi - 1e-3)]
    return out


# ----------------------------------------------------------------------------------------------------------------
# objectivity


def test_rigid_motion_gives_zero_force_and_energy():
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, q, ref = random_element(rng)
        assert float(jnp.max(jnp.abs(force(x, q, ref, SECTION)))) < 1e-10 * force_scale(SECTION)
        for qr in rigid_rotations(rng, x):
            xm, qm = rigid_motion(x, q, qr, jnp.asarray(rng.normal(size=3)) * 10.0)
            f = force(xm, qm, ref, SECTION)
            assert jnp.all(jnp.isfinite(f))
            assert float(jnp.max(jnp.abs(f))) < 1e-10 * force_scale(SECTION)
            assert abs(float(energy(xm, qm, ref, SECTION))) < 1e-20 * force_scale(SECTION)


def test_rigid_motion_of_strained_element_rotates_force_and_keeps_energy():
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, q, ref = random_element(rng)
        xs, qs = increment(x, q, strain_increment(rng, 1e-2, float(ref.length)))
        f = force(xs, qs, ref, SECTION)
        e = energy(xs, qs, ref, SECTION)
        assert float(e) > 0.0
        for qr in rigid_rotations(rng, x):
            xm, qm = rigid_motion(xs, qs, qr, jnp.asarray(rng.normal(size=3)))
            fm = force(xm, qm, ref, SECTION).reshape(4, 3)
            R = rot.quat_to_matrix(qr)
            # forces are global (rotate with the motion), moments are in node frames (invariant)
            expected = jnp.stack([R @ f[0:3], f[3:6], R @ f[6:9], f[9:12]])
            scale = float(jnp.max(jnp.abs(f)))
            np.testing.assert_allclose(fm, expected, atol=1e-9 * scale)
            np.testing.assert_allclose(float(energy(xm, qm, ref, SECTION)), float(e), rtol=1e-9)


def _chrono_frame(x, q, ref):
    """Chrono's floating frame (numpy): e1 along the chord, hint y_A + y_B (the carried y axes), Gram-Schmidt."""
    x, q = np.asarray(x), jnp.asarray(q)
    e1 = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
    ybar = sum(np.asarray(rot.quat_to_matrix(rot.quat_mul(q[n], ref.q_offset[n])))[:, 1] for n in range(2))
    e3 = np.cross(e1, ybar)
    e3 /= np.linalg.norm(e3)
    return np.stack([e1, np.cross(e3, e1), e3], axis=1), ybar


def _bent(x, q, ref, angle, twist=0.0):
    """The element with its nodes turned by -+angle about its rest e3 axis (bending that rolls it up in its
    e1-e2 plane, as an end moment does) and by -+twist / 2 about its axis: positions kept, so the chord stays put."""
    E0 = np.asarray(beam.rest_frame(x[0], x[1], jnp.asarray(rot.quat_to_matrix(rot.quat_mul(q[0], ref.q_offset[0])))[:, 1]))
    turn = [rot.quat_mul(rot.quat_exp(jnp.asarray(s * (angle * E0[:, 2] + 0.5 * twist * E0[:, 0]))), q[n])
            for n, s in ((0, -1.0), (1, 1.0))]
    return x, jnp.stack(turn)


def _transported(ref):
    return beam.BeamReference(ref.length, ref.q_offset, frame_hint="transported_y")


@pytest.mark.parametrize("frame_hint", ["average_y", "transported_y"])
def test_frame_is_chronos_on_ordinary_states(frame_hint):
    """Wherever ybar . yt >= 1 (ordinary states, strains up to 0.3 rad) both torsion hints give Chrono's frame (the
    sum of the carried y axes), and so the same forces."""
    rng = np.random.default_rng(11)
    frame = jax.jit(lambda x, q, ref: beam.floating_frame(x, q, ref)[0])
    force = jax.jit(beam.internal_force)
    for amplitude in (1e-3, 1e-1, 0.3):
        for _ in range(4):
            x, q, ref = random_element(rng)
            xs, qs = increment(x, q, strain_increment(rng, amplitude, float(ref.length)))
            expected, _ = _chrono_frame(xs, qs, ref)
            hinted = ref if frame_hint == "average_y" else _transported(ref)
            np.testing.assert_allclose(np.asarray(frame(xs, qs, hinted)), expected, atol=1e-14)
            f0 = np.asarray(force(xs, qs, ref, SECTION))
            np.testing.assert_allclose(np.asarray(force(xs, qs, hinted, SECTION)), f0, atol=1e-12 * np.max(np.abs(f0)))


def test_transported_hint_stays_defined_past_a_half_circle():
    """Bent about its z axis beyond 90 degrees per node, Chrono's hint turns against the frame (it vanishes at
    90 degrees and the frame would flip there); the transported hint's frame turns continuously, its local rotations
    stay the bending ones, and it moves with rigid rotations."""
    rng = np.random.default_rng(12)
    frame = jax.jit(lambda x, q, ref: beam.floating_frame(x, q, ref)[0])
    deformation = jax.jit(beam.local_deformation)
    x, q, ref = random_element(rng)
    ref = _transported(ref)
    angles = np.linspace(0.0, 0.95 * np.pi, 96)
    frames, chrono_e2_dot = [], []
    for a in angles:
        xb, qb = _bent(x, q, ref, a, twist=0.2)
        frames.append(np.asarray(frame(xb, qb, ref)))
        chrono_e2_dot.append(float(_chrono_frame(xb, qb, ref)[1] @ frames[-1][:, 1]))
        d = np.asarray(deformation(xb, qb, ref))
        np.testing.assert_allclose(d[[5, 11]], [-a, a], atol=1e-9)  # the bending angles about e3, exactly
        np.testing.assert_allclose(d[9] - d[3], 0.2, atol=1e-9)  # the twist, split across the element
    assert min(chrono_e2_dot) < -1.0  # Chrono's hint pointed against the frame for the larger angles
    steps = [np.max(np.abs(b - a)) for a, b in zip(frames[:-1], frames[1:])]
    assert max(steps) < 3.0 * (angles[1] - angles[0])  # no jump anywhere along the roll-up
    xb, qb = _bent(x, q, ref, 0.9 * np.pi, twist=0.3)
    d = np.asarray(deformation(xb, qb, ref))
    for qr in rigid_rotations(rng, x):
        xm, qm = rigid_motion(xb, qb, qr, jnp.asarray(rng.normal(size=3)))
        np.testing.assert_allclose(np.asarray(deformation(xm, qm, ref)), d, atol=1e-9)
        np.testing.assert_allclose(np.asarray(frame(xm, qm, ref)),
                                   np.asarray(rot.quat_to_matrix(qr)) @ np.asarray(frame(xb, qb, ref)), atol=1e-12)
    # past the blend the autodiff tangent (through the blended hint) is still the derivative of the force
    K = autodiff(xb, qb, ref, SECTION)
    h = 1e-6
    cols = [(force(*increment(xb, qb, e), ref, SECTION) - force(*increment(xb, qb, -e), ref, SECTION)) / (2 * h)
            for e in h * jnp.eye(12)]
    assert relative(K, jnp.stack(cols, axis=1)) < 1e-7


def test_internal_force_is_self_equilibrated():
    """P^T makes the nodal forces a null resultant (force and moment about the origin) in any state."""
    rng = np.random.default_rng(2)
    for _ in range(5):
        x, q, ref = random_element(rng)
        xs, qs = increment(x, q, strain_increment(rng, 5e-2, float(ref.length)))
        f = force(xs, qs, ref, SECTION).reshape(4, 3)
        R = jax.vmap(rot.quat_to_matrix)(qs)
        moments_global = jnp.stack([R[0] @ f[1], R[1] @ f[3]])
        resultant = f[0] + f[2]
        moment = jnp.cross(xs[0], f[0]) + jnp.cross(xs[1], f[2]) + moments_global[0] + moments_global[1]
        scale = float(jnp.max(jnp.abs(f)))
        assert float(jnp.max(jnp.abs(resultant))) < 1e-12 * scale
        assert float(jnp.max(jnp.abs(moment))) < 1e-11 * scale * (1.0 + float(jnp.max(jnp.abs(xs))))


# ----------------------------------------------------------------------------------------------------------------
# small deformations: the classical linear stiffness


def hermite_stiffness(L, EA, GJ, EIy, EIz, n_gauss=4):
    """Independent reference: the linear 12x12 beam stiffness integrated from the shape functions (Gauss)."""
    xi, w = np.polynomial.legendre.leggauss(n_gauss)
    s = 0.5 * (xi + 1.0)
    K = np.zeros((12, 12))
    for si, wi in zip(s, w):
        jac = 0.5 * L
        # second derivatives d2/dx2 of the Hermite functions (v1, t1, v2, t2) for v with t = dv/dx
        d2 = np.array([(-6 + 12 * si), L * (-4 + 6 * si), (6 - 12 * si), L * (-2 + 6 * si)]) / L**2
        d1_lin = np.array([-1.0, 1.0]) / L
        Bax = np.zeros(12)
        Bax[[0, 6]] = d1_lin
        Btor = np.zeros(12)
        Btor[[3, 9]] = d1_lin
        Bv = np.zeros(12)  # curvature v'' with theta_z = v'
        Bv[[1, 5, 7, 11]] = d2
        Bw = np.zeros(12)  # curvature w'' with theta_y = -w'
        Bw[[2, 4, 8, 10]] = d2 * np.array([1.0, -1.0, 1.0, -1.0])
        K += wi * jac * (EA * np.outer(Bax, Bax) + GJ * np.outer(Btor, Btor) + EIz * np.outer(Bv, Bv) + EIy * np.outer(Bw, Bw))
    return K


def test_local_stiffness_matches_shape_function_integration():
    ref = beam.BeamReference(length=jnp.asarray(1.7), q_offset=jnp.tile(jnp.asarray([1.0, 0, 0, 0]), (2, 1)))
    K = beam.local_stiffness(ref, SECTION)
    s = SECTION
    K_ref = hermite_stiffness(1.7, float(s.E * s.A), float(s.G * s.J), float(s.E * s.Iy), float(s.E * s.Iz))
    np.testing.assert_allclose(K, K_ref, atol=1e-10 * np.max(np.abs(K_ref)))
    assert np.allclose(K, K.T)


@pytest.mark.parametrize("tangent", [cj.CRFTangent(), cj.CRFTangent(geometric_H=True), cj.SymmetricCRFTangent(), cj.AutodiffTangent()])
def test_tangent_at_rest_is_linear_stiffness_rotated(tangent):
    rng = np.random.default_rng(3)
    for _ in range(3):
        x, q, ref = random_element(rng)
        s = SECTION
        K_loc = hermite_stiffness(float(ref.length), float(s.E * s.A), float(s.G * s.J), float(s.E * s.Iy), float(s.E * s.Iz))
        R_e0 = beam.rest_frame(x[0], x[1], rot.quat_rotate(rot.quat_mul(q[0], ref.q_offset[0]), jnp.asarray([0.0, 1, 0])))
        R_nodes = jax.vmap(rot.quat_to_matrix)(q)
        T = np.zeros((12, 12))
        T[0:3, 0:3] = R_e0
        T[3:6, 3:6] = R_nodes[0].T @ R_e0
        T[6:9, 6:9] = R_e0
        T[9:12, 9:12] = R_nodes[1].T @ R_e0
        expected = T @ K_loc @ T.T
        K = tangent.beam(x, q, ref, SECTION)
        np.testing.assert_allclose(K, expected, atol=1e-10 * np.max(np.abs(expected)))


# ----------------------------------------------------------------------------------------------------------------
# hand tangent vs autodiff tangent vs finite differences


def relative(a, b):
    return float(jnp.linalg.norm(a - b) / jnp.linalg.norm(b))


def test_autodiff_tangent_matches_finite_differences():
    rng = np.random.default_rng(4)
    x, q, ref = random_element(rng)
    xs, qs = increment(x, q, strain_increment(rng, 0.1, float(ref.length)))
    K = autodiff(xs, qs, ref, SECTION)
    h = 1e-6
    cols = []
    for k in range(12):
        e = jnp.zeros(12).at[k].set(h)
        fp = force(*increment(xs, qs, e), ref, SECTION)
        fm = force(*increment(xs, qs, -e), ref, SECTION)
        cols.append((fp - fm) / (2 * h))
    assert relative(K, jnp.stack(cols, axis=1)) < 1e-7


def test_hand_tangents_equal_autodiff_at_rigidly_rotated_unstrained_states():
    rng = np.random.default_rng(5)
    x, q, ref = random_element(rng)
    for qr in rigid_rotations(rng, x):
        xm, qm = rigid_motion(x, q, qr, jnp.asarray(rng.normal(size=3)))
        K_ad = autodiff(xm, qm, ref, SECTION)
        for K in (
            crf(xm, qm, ref, SECTION),
            crf(xm, qm, ref, SECTION, geometric_H=True),
            crf_sym(xm, qm, ref, SECTION),
        ):
            assert relative(K, K_ad) < 1e-8


def test_exact_tangent_equals_autodiff_and_its_force_is_eq7():
    """The hand-assembled exact tangent equals jax.jacfwd of the force at rigidly rotated, strained (local rotations
    up to 1.2 rad) and rolled-up states (the transported torsion hint past its blend), and its force is eq. (7)."""
    rng = np.random.default_rng(21)
    states = []
    x, q, ref = random_element(rng)
    states += [(*rigid_motion(x, q, qr, jnp.asarray(rng.normal(size=3))), ref) for qr in rigid_rotations(rng, x)]
    for amplitude in (1e-3, 0.1, 0.4):
        for _ in range(4):
            x, q, ref = random_element(rng)
            states.append((*increment(x, q, strain_increment(rng, amplitude, float(ref.length))), ref))
    x, q, ref = random_element(rng)
    hinted = _transported(ref)
    for angle in (0.6 * np.pi, 0.9 * np.pi):
        states.append((*_bent(x, q, hinted, angle, twist=0.3), hinted))
    worst = 0.0
    for xs, qs, r in states:
        f, K = exact(xs, qs, r, SECTION)
        f_ref = force(xs, qs, r, SECTION)
        np.testing.assert_allclose(np.asarray(f), np.asarray(f_ref), atol=1e-12 * float(jnp.max(jnp.abs(f_ref))) + 1e-9)
        worst = max(worst, relative(K, autodiff(xs, qs, r, SECTION)))
    assert worst < 1e-12, worst


def test_exact_tangent_newton_matches_autodiff_newton():
    """Same matrix, same Newton: the 45-degree bend with ExactTangent takes the autodiff solve's iterations to the
    same equilibrium."""
    model = cj.scenes.bend_45(8).build()
    a = cj.solve_static(model, steps=4, tangent=cj.AutodiffTangent())
    b = cj.solve_static(model, steps=4, tangent=cj.ExactTangent())
    assert np.asarray(b.iterations).tolist() == np.asarray(a.iterations).tolist()
    np.testing.assert_allclose(np.asarray(b.x), np.asarray(a.x), atol=1e-10)


def tangent_differences(amplitudes, n_samples=8, seed=6):
    """Median relative difference hand vs autodiff, per strain amplitude, for each hand variant."""
    rng = np.random.default_rng(seed)
    samples = [random_element(rng) for _ in range(n_samples)]
    directions = [rng.normal(size=12) for _ in range(n_samples)]
    out = {"crf": [], "crf_KGH": [], "symmetric": []}
    for a in amplitudes:
        d = {k: [] for k in out}
        for (x, q, ref), dirn in zip(samples, directions):
            L = float(ref.length)
            du = np.array(dirn)
            du[[0, 1, 2, 6, 7, 8]] *= a * L
            du[[3, 4, 5, 9, 10, 11]] *= a
            xs, qs = increment(x, q, jnp.asarray(du))
            K_ad = autodiff(xs, qs, ref, SECTION)
            d["crf"].append(relative(crf(xs, qs, ref, SECTION), K_ad))
            d["crf_KGH"].append(relative(crf(xs, qs, ref, SECTION, geometric_H=True), K_ad))
            d["symmetric"].append(relative(crf_sym(xs, qs, ref, SECTION), K_ad))
        for k in out:
            out[k].append(float(np.median(d[k])))
    return out


def test_hand_vs_autodiff_difference_shrinks_with_strain():
    amplitudes = [1e-1, 1e-2, 1e-3, 1e-4]
    diffs = tangent_differences(amplitudes)
    print("\nrelative |K_hand - K_autodiff| / |K_autodiff| (median of 8 random elements)")
    for k, v in diffs.items():
        print(f"  {k:10s}", " ".join(f"{a:.0e}: {d:.2e}" for a, d in zip(amplitudes, v)))
    for k, v in diffs.items():
        assert all(b < a for a, b in zip(v, v[1:])), (k, v)
        assert v[-1] < 1e-3, (k, v)
    # K_GH brings the hand tangent closer to the exact one
    assert diffs["crf_KGH"][0] <= diffs["crf"][0]


def test_force_vs_energy_gradient():
    """eq. (7) equals grad(energy) at unstrained states; the difference is reported for strained ones."""
    rng = np.random.default_rng(7)
    x, q, ref = random_element(rng)
    qr = random_quat(rng)
    xm, qm = rigid_motion(x, q, qr, jnp.zeros(3))
    assert float(jnp.max(jnp.abs(energy_grad(xm, qm, ref, SECTION)))) < 1e-10 * force_scale(SECTION)
    rel = []
    amplitudes = [1e-1, 1e-2, 1e-3]
    for a in amplitudes:
        xs, qs = increment(x, q, strain_increment(np.random.default_rng(8), a, float(ref.length)))
        f = force(xs, qs, ref, SECTION)
        g = energy_grad(xs, qs, ref, SECTION)
        rel.append(relative(f, g))
    print("\nrelative |f_eq7 - grad energy| / |grad energy|:", " ".join(f"{a:.0e}: {r:.2e}" for a, r in zip(amplitudes, rel)))
    assert all(b < a for a, b in zip(rel, rel[1:]))
    assert rel[-1] < 1e-2


# ----------------------------------------------------------------------------------------------------------------
# batching


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_jit_vmap_over_10000_elements_without_retracing(dtype):
    n = 10_000
    rng = np.random.default_rng(9)
    x_a = rng.normal(size=(n, 3))
    x_b = x_a + rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 2, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    up = rng.normal(size=(n, 3))
    refs = jax.vmap(beam.beam_reference)(*(jnp.asarray(a, dtype) for a in (x_a, x_b, q[:, 0], q[:, 1], up)))
    section = jax.tree.map(lambda v: jnp.full((n,), v, dtype), SECTION)
    x = jnp.asarray(np.stack([x_a, x_b], axis=1), dtype)
    qd = jnp.asarray(q, dtype)

    @eqx.debug.assert_max_traces(max_traces=1)
    def kernel(x, q, refs, section):
        f = jax.vmap(beam.internal_force)(x, q, refs, section)
        K = jax.vmap(beam.crf_tangent)(x, q, refs, section)
        return f, K

    kernel = jax.jit(kernel)
    for shift in (0.0, 1e-3, 2e-3):
        f, K = kernel(x + shift, qd, refs, section)
        assert f.dtype == dtype and K.dtype == dtype
        assert f.shape == (n, 12) and K.shape == (n, 12, 12)
        assert bool(jnp.all(jnp.isfinite(f))) and bool(jnp.all(jnp.isfinite(K)))
    # unstrained (only the shift): zero force up to the precision of the dtype
    eps = float(jnp.finfo(dtype).eps)
    scale = float(SECTION.E * SECTION.A)
    assert float(jnp.max(jnp.abs(f))) < 1e3 * eps * scale


# ----------------------------------------------------------------------------------------------------------------
# end to end: a small dense Newton solve of a cantilever rolled up into a full circle


def solve_cantilever_end_moment(n_el, moment_fraction, tangent, steps=8, length=1.0):
    """Straight cantilever along x, root fixed, world moment about -y at the tip (bends toward +z).

    Dense assembly in the test on purpose: the scene/assembly machinery is tested on its own.
    """
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.0, width=0.1, height=0.1)
    EI = float(sec.E * sec.Iz)
    M = moment_fraction * 2.0 * np.pi * EI / length
    n_nodes = n_el + 1
    X = jnp.stack([jnp.linspace(0.0, length, n_nodes), jnp.zeros(n_nodes), jnp.zeros(n_nodes)], axis=1)
    Q = jnp.tile(jnp.asarray([1.0, 0.0, 0.0, 0.0]), (n_nodes, 1))
    conn = np.stack([np.arange(n_el), np.arange(1, n_nodes)], axis=1)
    up = jnp.asarray([0.0, 0.0, 1.0])
    refs = jax.vmap(beam.beam_reference, in_axes=(0, 0, 0, 0, None))(X[conn[:, 0]], X[conn[:, 1]], Q[conn[:, 0]], Q[conn[:, 1]], up)
    secs = jax.tree.map(lambda v: jnp.full((n_el,), v), sec)
    moment_world = jnp.asarray([0.0, -M, 0.0])
    dofs = (6 * conn[:, :, None] + np.arange(6)).reshape(n_el, 12)
    free = np.arange(6, 6 * n_nodes)

    @jax.jit
    def residual_and_tangent(x, q, lam):
        f = jax.vmap(beam.internal_force)(x[conn], q[conn], refs, secs)
        K = jax.vmap(tangent.beam)(x[conn], q[conn], refs, secs)
        r = jnp.zeros(6 * n_nodes).at[dofs].add(f)
        Kg = jnp.zeros((6 * n_nodes, 6 * n_nodes)).at[dofs[:, :, None], dofs[:, None, :]].add(K)
        m_node = rot.quat_rotate(rot.quat_conj(q[-1]), lam * moment_world)  # dead world moment in node axes
        r = r.at[6 * n_el + 3 : 6 * n_el + 6].add(-m_node)
        Kg = Kg.at[6 * n_el + 3 : 6 * n_el + 6, 6 * n_el + 3 : 6 * n_el + 6].add(-rot.skew(m_node))
        return r, Kg

    update = jax.jit(lambda x, q, du: (x + du[:, :3], jax.vmap(lambda qi, p: rot.quat_mul(qi, rot.quat_exp(p)))(q, du[:, 3:])))
    solve = jax.jit(lambda K, r: jnp.zeros(6 * n_nodes).at[free].set(-jnp.linalg.solve(K[np.ix_(free, free)], r[free])).reshape(n_nodes, 6))
    x, q = X, Q
    history = []
    for lam in np.linspace(0, 1, steps + 1)[1:]:
        norms = []
        for _ in range(30):
            r, Kg = residual_and_tangent(x, q, lam)
            norms.append(float(jnp.linalg.norm(r[free])))
            if norms[-1] < 1e-10 * abs(M) / length:
                break
            du = solve(Kg, r)
            x, q = update(x, q, du)
        else:
            raise AssertionError(f"no convergence at lambda={lam}: {norms}")
        history.append(norms)
    return x, q, history


@pytest.mark.parametrize(
    "tangent",
    # the autodiff variant equals the default ExactTangent to round-off (tests above); slow since 2026-12-24 (CI time)
    [pytest.param(cj.AutodiffTangent(), marks=pytest.mark.slow), cj.CRFTangent(), cj.SymmetricCRFTangent()],
    ids=type,
)
def test_cantilever_rolls_up_into_full_circle(tangent):
    n_el, L = 10, 1.0
    x, q, history = solve_cantilever_end_moment(n_el, 1.0, tangent, steps=8, length=L)
    assert float(jnp.linalg.norm(x[-1] - x[0])) < 1e-6 * L
    # tip rotation is 2 pi about -y: the quaternion, tracked continuously, is -1 (not +1)
    np.testing.assert_allclose(q[-1], [-1.0, 0.0, 0.0, 0.0], atol=1e-8)
    # every node lies on the chord polygon: node k turned by 2 pi k / n
    for k in range(n_el + 1):
        expected = rot.quat_exp(jnp.asarray([0.0, -2.0 * np.pi * k / n_el, 0.0]))
        np.testing.assert_allclose(q[k], expected, atol=1e-8)
    if isinstance(tangent, cj.AutodiffTangent):
        print("\nresidual norms per Newton iteration, autodiff tangent:", [f"{v:.1e}" for v in history[-1]])


def test_cantilever_half_circle_matches_chord_polygon():
    n_el, L = 10, 1.0
    x, q, _ = solve_cantilever_end_moment(n_el, 0.5, cj.AutodiffTangent(), steps=4, length=L)
    alpha = 0.5 * np.pi / n_el  # half the rotation of one element
    angles = (2 * np.arange(n_el) + 1) * alpha  # chord j turned by (2j+1) alpha about -y
    seg = L / n_el * np.stack([np.cos(angles), np.zeros(n_el), np.sin(angles)], axis=1)
    expected = np.concatenate([np.zeros((1, 3)), np.cumsum(seg, axis=0)])
    np.testing.assert_allclose(x, expected, atol=1e-8 * L)
