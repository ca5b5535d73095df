"""Linear (non-corotated) kinematics, ``Scene.build(kinematics="linear")``: the cheap end of the speed-accuracy
trade. Element math against closed forms, the CR element and ``jax.jacfwd``; statics, dynamics, gradients."""

from unittest import mock

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import assembly, meshes
from corojax import rotations as rot
from corojax.elements import beam, solid
from corojax.elements.hexa import Hexa8
from corojax.elements.tetra import Tetra4

SEC = cj.BeamSection(E=2.0e7, G=8.0e6, A=0.03, Iy=2.0e-4, Iz=3.5e-4, J=1.5e-4, density=0.0)


def _random_element(rng):
    """Rest nodes ``(x0 (2, 3), q0 (2, 4))`` of a randomly oriented element (node frames unrelated to it)."""
    x0 = jnp.asarray(rng.standard_normal((2, 3)))
    q0 = jnp.stack([rot.quat_exp(jnp.asarray(2.0 * rng.standard_normal(3))) for _ in range(2)])
    ref = beam.beam_reference(x0[0], x0[1], q0[0], q0[1], jnp.asarray(rng.standard_normal(3)))
    return x0, q0, ref


def _raise(*args, **kwargs):
    raise AssertionError("a co-rotational kernel was traced with linear kinematics")


# ---------------------------------------------------------------------------------------------------------------
# element


@jax.jit
def _element_checks(x0, q0, ref, du):
    """At rest: the CR hand tangent (equal to CR autodiff: tests/test_beam.py) and the linear ones; at the state ``du`` away from rest: the hand
    linear tangent and jacfwd."""
    K_lin = beam.linear_stiffness(q0, ref, SEC)
    K_crf = beam.crf_tangent(x0, q0, ref, SEC)
    f_rest, K_rest = beam.linear_force_and_tangent(x0, q0, x0, q0, ref, SEC)
    x, q = beam.apply_increment(x0, q0, du)
    f, K_exact = beam.linear_force_and_tangent(x, q, x0, q0, ref, SEC, exact=True)
    _, K_const = beam.linear_force_and_tangent(x, q, x0, q0, ref, SEC, exact=False)
    f_ad, K_jac = beam.linear_autodiff_force_and_tangent(x, q, x0, q0, ref, SEC)
    # the translational forces are the gradient of the linear energy with respect to the positions
    dU = jax.grad(lambda xx: beam.linear_strain_energy(xx, q, x0, q0, ref, SEC))(x)
    return K_lin, K_crf, f_rest, K_rest, f, K_exact, K_const, f_ad, K_jac, dU


def test_linear_and_cr_tangents_coincide_at_rest_and_hand_tangent_is_jacfwd():
    rng = np.random.default_rng(0)
    for _ in range(3):
        x0, q0, ref = _random_element(rng)
        du = jnp.asarray(0.3 * rng.standard_normal(12))  # rotations of ~0.5 rad
        K_lin, K_crf, f_rest, K_rest, f, K_exact, K_const, f_ad, K_jac, dU = _element_checks(x0, q0, ref, du)
        scale = float(jnp.abs(K_lin).max())
        np.testing.assert_allclose(K_crf, K_lin, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(K_rest, K_lin, rtol=0, atol=1e-14 * scale)
        np.testing.assert_allclose(K_lin, K_lin.T, rtol=0, atol=1e-14 * scale)
        assert float(jnp.abs(f_rest).max()) < 1e-14 * scale  # log(q0^* q0): round-off
        # away from rest: hand-derived exact tangent == jacfwd; the constant one is not (rotations ~0.5 rad)
        np.testing.assert_allclose(K_exact, K_jac, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(K_const, K_lin, rtol=0, atol=1e-14 * scale)
        assert float(jnp.abs(K_exact - K_const).max()) > 1e-2 * scale
        np.testing.assert_allclose(f, f_ad, rtol=0, atol=1e-12 * float(jnp.abs(f).max()))
        np.testing.assert_allclose(dU.reshape(-1), jnp.concatenate([f[:3], f[6:9]]), rtol=0,
                                   atol=1e-12 * float(jnp.abs(f).max()))


def test_rigid_translation_is_force_free_rigid_rotation_is_second_order():
    """``u = (R - I) X`` is ``theta x X`` to first order: a rigid rotation by ``a`` makes a force O(a^2)."""
    rng = np.random.default_rng(1)
    x0, q0, ref = _random_element(rng)
    force = jax.jit(lambda x, q: beam.linear_internal_force(x, q, x0, q0, ref, SEC))
    t = jnp.asarray([0.7, -2.0, 1.3])
    assert float(jnp.abs(force(x0 + t[None, :], q0)).max()) < 1e-9 * float(jnp.abs(beam.linear_stiffness(q0, ref, SEC)).max())
    axis = jnp.asarray([0.3, -0.8, 0.5]) / jnp.linalg.norm(jnp.asarray([0.3, -0.8, 0.5]))
    centre = jnp.asarray([0.2, 0.1, -0.4])
    sizes = []
    for a in (1e-2, 5e-3):
        Q = rot.quat_exp(a * axis)
        x = jax.vmap(lambda p: rot.quat_rotate(Q, p - centre) + centre)(x0)
        q = jax.vmap(lambda qi: rot.quat_mul(Q, qi))(q0)
        sizes.append(float(jnp.linalg.norm(force(x, q))))
    assert sizes[0] > 0.0
    np.testing.assert_allclose(sizes[0] / sizes[1], 4.0, rtol=1e-2)  # halving a quarters it: O(a^2)


def test_bad_kinematics_raises():
    sc = cj.scenes.cantilever_tip_load(n=2)
    with pytest.raises(ValueError, match="'corotational', 'linear'"):
        sc.build(kinematics="corotated")


# ---------------------------------------------------------------------------------------------------------------
# statics


@eqx.filter_jit
def _tip(model, scale, tangent):
    m = eqx.tree_at(lambda m: m.force, model, scale * model.force)
    res = cj.solve_static(m, steps=1, tangent=tangent, tol=1e-13, increment_tol=1e-11, throw=False)
    return res.x[-1, 2], res.success, res.iterations.sum()


def test_cantilever_linear_is_closed_form_and_cr_differs_at_second_order():
    """Tip load on a clamped cantilever: the linear model gives ``P L^3 / (3 E I)`` at any load (cubic Hermite
    elements are exact for end loads); the CR solve differs by a relative O(P^2)."""
    sc = cj.scenes.cantilever_tip_load(n=4)  # length 10, delta = 1e-4 L at scale 1
    lin, cr = sc.build(kinematics="linear"), sc.build()
    assert (lin.kinematics, cr.kinematics) == ("linear", "corotational")
    sec = lin.beams.section
    w1 = float(lin.force[-1, 2]) * 10.0**3 / (3.0 * float(sec.E[0] * sec.Iy[0]))
    # compile only what is used: the linear program traces no co-rotational kernel
    with mock.patch.object(beam, "_frame", _raise), mock.patch.object(beam, "_matrix_form_force", _raise), \
            mock.patch.object(solid, "polar_rotation", _raise):
        out = _tip(lin, jnp.asarray(1.0), cj.CRFTangent())
    for scale in (1.0, 100.0, 2000.0):  # up to delta = 0.2 L (tip rotation 0.3 rad)
        w, ok, iterations = _tip(lin, jnp.asarray(scale), cj.CRFTangent())
        assert bool(ok)
        assert int(iterations) == 2  # from rest, one Newton step solves the linear problem (and one checks it)
        np.testing.assert_allclose(float(w), scale * w1, rtol=1e-10)
    assert float(out[0]) == pytest.approx(w1, rel=1e-10)
    rel = []
    for scale in (30.0, 60.0):
        w_lin = float(_tip(lin, jnp.asarray(scale), cj.CRFTangent())[0])
        w_cr = float(_tip(cr, jnp.asarray(scale), cj.CRFTangent())[0])
        rel.append(abs(w_cr - w_lin) / abs(w_lin))
    assert 1e-7 < rel[0] < 1e-4
    np.testing.assert_allclose(rel[1] / rel[0], 4.0, rtol=2e-2)  # doubling P quadruples the relative difference


def test_gradient_and_vmap_of_linear_tip_deflection_wrt_E():
    """``vmap(grad)`` of the linear tip deflection with respect to E (implicit differentiation of the equilibrium)
    against the closed form ``d/dE (P L^3 / 3 E I) = -P L^3 / (3 E^2 I)``."""
    L, P, b = 2.0, 50.0, 0.1

    def build(E):
        sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=b, height=b)
        return cj.scenes.cantilever_tip_load(n=2, length=L, load=P, section=sec).build(kinematics="linear")

    def tip(E):
        return cj.solve_static(build(E), steps=1, throw=False).x[-1, 2]

    E = jnp.asarray([1.0e8, 3.0e8])
    I = b**4 / 12.0
    w, g = jax.jit(jax.vmap(jax.value_and_grad(tip)))(E)
    np.testing.assert_allclose(w, -P * L**3 / (3.0 * E * I), rtol=1e-10)
    np.testing.assert_allclose(g, P * L**3 / (3.0 * E**2 * I), rtol=1e-8)
    # a batched model (cj.batch) keeps the static kinematics; cj.batch.solve_static is vmap of the same solve
    assert jax.vmap(build)(E).kinematics == "linear"


# ---------------------------------------------------------------------------------------------------------------
# dynamics


def _tip_history(kinematics, amplitude, periods=1.0, rows=40):
    """Tip deflection (rows + 1,) of a 4-element cantilever released in its first bending mode (lumped mass, HHT
    alpha = 0, 40 steps per closed-form period) and the closed-form period."""
    omega = cj.scenes.CANTILEVER_BETA_L[0] ** 2 * np.sqrt(2.1e11 * 0.02 * 0.01**3 / 12.0 / (7800.0 * 2e-4))
    dt = 2.0 * np.pi / omega / rows
    model = cj.scenes.cantilever_free_vibration(n=4, amplitude=amplitude).build(kinematics=kinematics)
    traj = cj.simulate(model, periods * rows * dt, dt, mass=cj.LumpedMass())
    assert bool(traj.success)
    return np.asarray(traj.t), np.asarray(traj.x[:, -1, 1]), model


def test_small_free_vibration_linear():
    """``simulate`` with a linear model: the first bending mode swings with the given amplitude at the period of
    the model's own first mode (``cj.modes``, the same for both kinematics), within HHT's period error."""
    amp = 1e-4
    t, y, model = _tip_history("linear", amp, periods=2.0)
    assert 0.9 * amp < np.abs(y).max() < 1.1 * amp
    omega = float(cj.modes(model, 1, mass=cj.LumpedMass()).omega[0])
    k = np.nonzero(np.sign(y[1:]) != np.sign(y[:-1]))[0]  # sine-like start: a zero crossing every half period
    crossings = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])  # linear interpolation
    period = 2.0 * float(np.mean(np.diff(crossings)))
    # the trapezoidal rule lengthens the period by (omega dt)^2 / 12 = 0.2 %
    np.testing.assert_allclose(period, 2.0 * np.pi / omega, rtol=5e-3)


@pytest.mark.slow
def test_small_free_vibration_linear_matches_cr():
    """Linear and CR trajectories agree to a small fraction of the amplitude at 1e-4 L; their difference grows faster
    than the amplitude (the geometric terms). Two HHT programs (~45 s of compile on 2 loaded cores)."""
    diffs = []
    for amp in (1e-4, 1e-2):
        tips = {kin: _tip_history(kin, amp)[1] for kin in ("linear", "corotational")}
        diffs.append(np.abs(tips["linear"] - tips["corotational"]).max() / amp)
    assert diffs[0] < 1e-5
    assert diffs[1] > 100.0 * diffs[0]


# ---------------------------------------------------------------------------------------------------------------
# solids


def test_linear_solid_patch_and_tangent():
    """A homogeneous strain ``u = H X`` on a 2 x 2 x 2 Hexa8 box: zero force on the interior node, face resultant
    = stress x area, equal to the co-rotated force for a symmetric ``H`` (polar rotation I); the jacfwd tangent is
    K0; a rigid rotation of a Tetra4 by ``a`` gives a force O(a^2)."""
    mat = cj.Material(E=2.0e5, nu=0.3)
    mesh = meshes.box(1.0, 1.0, 1.0, 2, 2, 2, cell="hexahedron")
    sc = cj.Scene()
    sc.add_mesh(mesh, material=mat)
    sc.fix(0, "x y z")
    lin, cr = sc.build(kinematics="linear"), sc.build()
    H = jnp.asarray([[1e-3, 2e-4, -1e-4], [2e-4, -5e-4, 3e-4], [-1e-4, 3e-4, 4e-4]])
    X = lin.x0
    x = X + X @ H.T
    force = jax.jit(assembly.internal_force)
    with mock.patch.object(solid, "polar_rotation", _raise):
        f = np.asarray(force(lin, x, lin.q0).reshape(-1, 6)[:, :3])
    f_cr = np.asarray(force(cr, x, cr.q0).reshape(-1, 6)[:, :3])
    lam, mu = float(mat.lame_lambda), float(mat.lame_mu)
    sigma = lam * float(jnp.trace(H)) * np.eye(3) + 2.0 * mu * np.asarray(H)
    P = np.asarray(X)
    centre = np.all(np.abs(P - 0.5) < 1e-12, axis=1)
    assert np.abs(f[centre]).max() < 1e-12 * np.abs(f).max()
    face = np.abs(P[:, 0] - 1.0) < 1e-12
    np.testing.assert_allclose(f[face].sum(axis=0), sigma[:, 0] * 1.0, rtol=1e-12, atol=1e-12 * np.abs(sigma).max())
    np.testing.assert_allclose(f, f_cr, rtol=0, atol=1e-11 * np.abs(f).max())
    X8 = jnp.asarray(meshes.box(1.0, 1.0, 1.0, 1, 1, 1, cell="hexahedron").points) @ (jnp.eye(3) + 0.2 * H / 1e-3).T
    K0, Kj = jax.jit(lambda X8: (Hexa8().stiffness(X8, mat),
                                 cj.AutodiffTangent().linear_solid(Hexa8(), X8 + 0.1, X8, mat)))(X8)
    np.testing.assert_allclose(Kj, K0, rtol=0, atol=1e-12 * float(jnp.abs(K0).max()))
    # Tetra4: a small rigid rotation
    X4 = jnp.asarray([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    rotated = jax.jit(lambda a: Tetra4().linear_internal_force(X4 @ rot.rotvec_to_matrix(a * jnp.asarray([1.0, -1.0, 0.5])).T,
                                                                 X4, mat))
    sizes = [float(jnp.linalg.norm(rotated(jnp.asarray(a)))) for a in (1e-2, 5e-3)]
    np.testing.assert_allclose(sizes[0] / sizes[1], 4.0, rtol=1e-2)
