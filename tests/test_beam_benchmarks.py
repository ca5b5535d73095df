"""Classical beam benchmarks against references computed here: the elastica of a cantilever under a dead tip force
(Mattiasson 1981), lateral-torsional buckling of a narrow cantilever (Michell and Prandtl 1899,
``scenes.lateral_buckling``) against the twist equation, and the helix an oblique end moment rolls an isotropic
cantilever into, against its closed form."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import assembly, rotations, scenes


def _michell_load(steps: int = 2000) -> float:
    """The first ``lambda`` with ``phi(1) = 0`` for ``phi'' + lambda^2 s^2 phi = 0``, ``phi(0) = 1``, ``phi'(0) = 0``
    (the twist of the cantilever, ``s`` from the tip, ``lambda = P L^2 / sqrt(E Iy G J)``): RK4 shooting."""

    def twist_at_clamp(lam):
        h = 1.0 / steps
        y = np.array([1.0, 0.0])

        def rhs(s, y):
            return np.array([y[1], -(lam * s) ** 2 * y[0]])

        for i in range(steps):
            s = i * h
            k1 = rhs(s, y)
            k2 = rhs(s + h / 2, y + h / 2 * k1)
            k3 = rhs(s + h / 2, y + h / 2 * k2)
            k4 = rhs(s + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y[0]

    return _root(twist_at_clamp, 3.0, 5.0, 1e-12)


def _root(f, lo: float, hi: float, tol: float) -> float:
    """A sign change of ``f`` in ``[lo, hi]`` (``f(lo) > 0 > f(hi)``) by regula falsi with the Illinois rule."""
    f_lo, f_hi = f(lo), f(hi)
    assert f_lo > 0 > f_hi
    side = 0
    for _ in range(60):
        mid = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        f_mid = f(mid)
        if f_mid < 0:
            hi, f_hi = mid, f_mid
            f_lo = 0.5 * f_lo if side == -1 else f_lo
            side = -1
        else:
            lo, f_lo = mid, f_mid
            f_hi = 0.5 * f_hi if side == 1 else f_hi
            side = 1
        if hi - lo < tol or f_mid == 0:
            break
    return mid


def _critical_load(n: int):
    """``scenes.lateral_buckling(n)``: the load factor where the lowest eigenvalue of the symmetric part of the
    free-dof tangent (ExactTangent) at the equilibrium turns negative (:func:`_root` in [3.5, 4.5], to 1e-7); the
    model and a function of the load factor returning (eigenvalues, eigenvectors, displacements)."""
    model = scenes.lateral_buckling(n).build()

    @jax.jit
    def state(factor):
        m = eqx.tree_at(lambda m: m.force, model, factor * model.force)
        res = cj.solve_static(m, steps=1, throw=False)
        K = assembly.tangent_values(m, res.x, res.q, jnp.asarray(1.0), cj.ExactTangent())
        return K, res.x - model.x0, res.success

    def spectrum(factor):
        K, u, ok = state(jnp.asarray(float(factor)))  # one weak float type: one compile
        assert bool(ok)
        K = np.asarray(cj.linalg.to_dense(model.dofs.pattern(), K))
        assert np.abs(K - K.T).max() < 1e-9 * np.abs(K).max()  # conservative load, at equilibrium
        w, v = np.linalg.eigh(0.5 * (K + K.T))
        return w, v, np.asarray(u)

    return _root(lambda factor: spectrum(factor)[0][0], 3.5, 4.5, 1e-7), model, spectrum


def _world_mode(model, vector) -> tuple[np.ndarray, np.ndarray]:
    """A free-dof vector as per-node world translations and world rotations ``(nodes, 3)`` each."""
    full = np.zeros(6 * model.n_nodes)
    full[model.dofs.free.array] = vector
    full = full.reshape(-1, 6)
    R = np.asarray(jax.vmap(rotations.quat_to_matrix)(model.q0))
    return full[:, :3], np.einsum("nij,nj->ni", R, full[:, 3:])


def test_michell_reference_is_the_published_value():
    np.testing.assert_allclose(_michell_load(), scenes.LATERAL_BUCKLING_LOAD, atol=5e-5)


def test_narrow_cantilever_buckles_sideways_at_michells_load():
    """16 elements: the critical load within 0.5 % of the twist equation's (measured 4.0226 against 4.0126); below it
    the cantilever bends only in its stiff plane and the tangent is positive definite; the mode that turns
    singular deflects sideways (y) and twists about the axis, with nothing in the stiff plane."""
    reference = _michell_load()
    load, model, spectrum = _critical_load(16)
    print(f"\nlateral buckling, 16 elements: P L^2 / sqrt(E Iy G J) = {load:.5f} (Michell {reference:.5f})")
    np.testing.assert_allclose(load, reference, rtol=5e-3)
    assert load > reference  # a displacement-based mesh is too stiff

    w, _, u = spectrum(0.9 * load)
    assert w[0] > 0
    assert np.abs(u[:, 2]).max() > 1e-5  # the tip goes down ...
    assert np.abs(u[:, 1]).max() < 1e-12  # ... in the stiff plane only

    _, v, _ = spectrum(load + 1e-6)
    moves, turns = _world_mode(model, v[:, 0])
    sideways = np.abs(moves[:, 1]).max() / np.abs(moves).max()
    print(f"mode at the tip: moves {moves[-1].round(4).tolist()}, turns {turns[-1].round(4).tolist()}")
    assert sideways > 1 - 1e-9 and np.abs(moves[:, [0, 2]]).max() < 1e-9 * np.abs(moves).max()
    assert np.abs(turns[:, 1]).max() < 1e-9 * np.abs(turns).max()  # no turn in the stiff plane (about y)
    assert np.abs(turns[-1, 0]) > 0.3 * np.abs(turns).max()  # the tip twists about the axis x
    with pytest.raises(ValueError, match="at least 1 element"):
        scenes.lateral_buckling(0)


@pytest.mark.slow  # two more compiled meshes (CI time)
def test_lateral_buckling_converges_to_michells_load():
    """4, 8, 16 elements (measured 4.1665, 4.0513, 4.0226): second-order convergence, extrapolated within 0.1 %."""
    from test_statics import _assert_second_order_convergence_to

    loads = [_critical_load(n)[0] for n in (4, 8, 16)]
    _assert_second_order_convergence_to(loads, _michell_load(), "lateral buckling")


def _helix(a: np.ndarray, theta: float, s: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre line ``(k, 3)`` and rotations ``(k, 3, 3)`` (of the rest frames) at arc lengths ``s`` of a cantilever
    along x turned uniformly about the unit axis ``a``, ``theta`` over ``length``: ``R(s) = exp(phi [a]x)``,
    ``phi = theta s / L``, ``x(s) = int_0^s R e_x``."""
    phi = theta * s / length
    e1 = np.array([1.0, 0.0, 0.0])
    x = (length / theta) * (np.sin(phi)[:, None] * e1 + (1 - np.cos(phi))[:, None] * np.cross(a, e1)
                            + (phi - np.sin(phi))[:, None] * a[0] * a)
    A = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    R = np.eye(3) + np.sin(phi)[:, None, None] * A + (1 - np.cos(phi))[:, None, None] * (A @ A)
    return x, R


def test_oblique_end_moment_rolls_an_isotropic_cantilever_into_a_helix():
    """A cantilever whose section resists bending and torsion alike (a circle with nu = 0: GJ = EI) under a dead end
    moment ``M`` oblique to it (half torsion, half bending) turns at the constant rate ``M / EI`` about ``M``'s axis:
    its centre line is a helix (closed form in :func:`_helix`), here 3 rad about (1, 0, 1). Two cantilevers of 10 and
    20 elements in one scene: the node rotations are those of the helix (measured 1.4e-15 rad off with a tight Newton
    tolerance: every element turns uniformly, as in the planar roll-up), the node positions converge to it at
    second order (measured errors 1.76e-3 / 4.4e-4 L)."""
    L, theta = 1.0, 3.0
    sec = cj.BeamSection.circle(E=1e7, nu=0.0, radius=0.01)
    EI = float(sec.E * sec.Iz)
    np.testing.assert_allclose(float(sec.G * sec.J), EI, rtol=1e-12)
    a = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    sc = cj.Scene()
    lines = []
    for k, n in enumerate((10, 20)):
        ids = sc.add_beam_line([0.0, 5.0 * k, 0.0], [L, 5.0 * k, 0.0], n=n, section=sec, up=(0, 0, 1))
        sc.fix(ids[0])
        sc.add_load(ids[-1], moment=tuple(EI / L * theta * a))
        lines.append((np.asarray(ids), n, np.array([0.0, 5.0 * k, 0.0])))
    model = sc.build()
    res = cj.solve_static(model, steps=8, tol=1e-12, increment_tol=1e-10)
    R_nodes = np.asarray(jax.vmap(rotations.quat_to_matrix)(res.q))
    R_rest = np.asarray(jax.vmap(rotations.quat_to_matrix)(model.q0))
    errors = []
    for ids, n, origin in lines:
        x, R = _helix(a, theta, np.linspace(0.0, L, n + 1), L)
        position = np.abs(np.asarray(res.x)[ids] - origin - x).max() / L
        turned = np.einsum("kij,kjl->kil", R, R_rest[ids])  # the exact node frames
        mismatch = np.einsum("kji,kjl->kil", turned, R_nodes[ids])
        skew = 0.5 * (mismatch - np.swapaxes(mismatch, 1, 2))  # sin(angle) [axis]x, exact for small angles
        angle = np.abs(skew).max()
        errors.append((position, angle))
    (p10, a10), (p20, a20) = errors
    print(f"\nhelix: position errors {p10:.3e} / {p20:.3e} L, rotation errors {a10:.3e} / {a20:.3e} rad "
          f"(10 / 20 elements), iterations {np.asarray(res.iterations).tolist()}")
    assert p20 < 1e-3 and 3.5 < p10 / p20 < 4.5
    assert max(a10, a20) < 1e-12


# Mattiasson (1981), the elastica of a cantilever under a dead tip force by elliptic integrals: k = P L^2 / EI ->
# (u, w) / L, the tip's shortening and deflection (the tip rotation for k <= 5)
MATTIASSON = {1.0: (0.05643, 0.30172, 0.46135), 2.0: (0.16064, 0.49346, 0.78175), 5.0: (0.38763, 0.71379, 1.21537),
              10.0: (0.55500, 0.81061, None)}


def _angles_from_the_tip(k: float, theta_tip: float, steps: int) -> np.ndarray:
    """``theta(s)`` at ``s = 0, 1/steps, ..., 1`` ``(steps + 1,)`` for ``theta'' = -k cos(theta)`` (a cantilever of
    length 1 under a tip force of fixed direction, ``k = P L^2 / EI``) from ``theta(1) = theta_tip``, ``theta'(1) = 0``
    (no moment at the tip): RK4 from the tip toward the root (also tests/test_follower_loads.py)."""
    h = 1.0 / steps

    def rate(y):
        return np.array([y[1], -k * np.cos(y[0])])

    y, out = np.array([theta_tip, 0.0]), [theta_tip]
    for _ in range(steps):
        k1 = rate(y)
        k2 = rate(y - 0.5 * h * k1)
        k3 = rate(y - 0.5 * h * k2)
        k4 = rate(y - h * k3)
        y = y - h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out.append(y[0])
    return np.asarray(out[::-1])


def _simpson(values: np.ndarray) -> float:
    """Simpson's rule over [0, 1] of samples at an even number of equal steps."""
    w = np.ones(values.size)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return float(w @ values) / (3.0 * (values.size - 1))


def _dead_load_elastica(k: float, steps: int = 2000) -> tuple[float, float, float]:
    """Inextensible cantilever (length 1) under a dead tip force, ``k = P L^2 / EI``: the tip's shortening ``u``,
    deflection ``w`` and rotation ``theta``. The tangent angle obeys ``theta'' = -k cos(theta)`` with ``theta(0) = 0``
    and ``theta'(1) = 0``: :func:`_angles_from_the_tip` for a guessed ``theta(1)``, shot until ``theta(0) = 0``
    (:func:`_root`); then ``(1 - u, w) = int (cos theta, sin theta) ds``."""
    theta_tip = _root(lambda t: -_angles_from_the_tip(k, t, steps)[0], 1e-3, 0.5 * np.pi, 1e-13)  # theta(0) grows
    theta = _angles_from_the_tip(k, theta_tip, steps)
    return 1.0 - _simpson(np.cos(theta)), _simpson(np.sin(theta)), float(theta_tip)


def test_cantilever_under_a_dead_tip_force_converges_to_the_elastica():
    """The classical large-deflection cantilever: a dead tip force ramped to P L^2 / EI = 10 in 10 load steps. At
    P L^2 / EI = 1, 2, 5, 10 the tip's shortening, deflection and rotation converge at second order to the elastica
    (computed here, and equal to Mattiasson's tabulated values to their 5 digits). Two cantilevers of 10 and 20
    elements in one scene; the beam is made inextensible as the elastica (A x 1000)."""
    rect = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.1)
    sec = cj.BeamSection(E=rect.E, G=rect.G, A=1e3 * rect.A, Iy=rect.Iy, Iz=rect.Iz, J=rect.J)
    EI = float(sec.E * sec.Iz)
    sc, tips = cj.Scene(), []
    for j, n in enumerate((10, 20)):
        ids = sc.add_beam_line([0.0, 2.0 * j, 0.0], [1.0, 2.0 * j, 0.0], n=n, section=sec, up=(0, 0, 1))
        sc.fix(ids[0])
        sc.add_load(ids[-1], force=(0.0, 0.0, -10.0 * EI))
        tips.append(ids[-1])
    model = sc.build()
    res = cj.solve_static(model, steps=10)
    x0 = np.asarray(model.x0)
    for k, published in MATTIASSON.items():
        reference = np.asarray(_dead_load_elastica(k))
        np.testing.assert_allclose(reference[:2], published[:2], atol=6e-6)
        if published[2] is not None:
            np.testing.assert_allclose(reference[2], published[2], atol=6e-6)
        level = int(round(k)) - 1
        errors = []
        for tip in tips:
            u = x0[tip] - np.asarray(res.path.x[level, tip])
            R = np.asarray(rotations.quat_to_matrix(res.path.q[level, tip]))
            theta = np.arctan2(-R[2, 0], R[0, 0])  # the tip's axis turned down from x
            assert abs(u[1]) < 1e-12  # in its plane
            errors.append(np.abs(np.array([u[0], u[2], theta]) - reference).max())
        print(f"\ndead tip force P L^2 / EI = {k:g}: elastica (u, w, theta) {reference.round(5).tolist()}, errors "
              f"{errors[0]:.2e} / {errors[1]:.2e} (10 / 20 elements)")
        assert errors[1] < 2e-3 and 3.5 < errors[0] / errors[1] < 4.5
