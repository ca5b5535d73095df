"""Prescribed support motion in statics: ``Scene.fix(node, dofs, displacement=..., rotation=...)``, scaled by the
load factor, against closed forms (an end rotation that rolls a beam into an arc, the settlement of a clamped end,
a uniaxial patch test of solids driven by a displacement), rigid support motion (no force anywhere), derivatives
against central differences, vmap, and refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import meshes
from corojax import rotations as rot

SEC = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.1, height=0.1)
EI = float(SEC.E * SEC.Iy)


def _cantilever(n, L=1.0):
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [L, 0.0, 0.0], n=n, section=SEC, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    return sc, ids


@pytest.mark.parametrize("theta", [np.pi / 2, np.pi])
def test_prescribed_end_rotation_rolls_a_beam_into_an_arc(theta):
    """Root clamped, tip turned by ``theta`` about -y with its translations free: the beam bends into a circular
    arc of radius L / theta (tip at L / theta (sin theta, 0, 1 - cos theta), within the mesh's O(h^2) error), held
    by a constant moment E I theta / L (exact: the reaction at the tip and minus that at the root), no force; the
    tip frame is exp(theta (0, -1, 0)) exactly."""
    L, n = 1.0, 16
    sc, ids = _cantilever(n, L)
    sc.fix(ids[-1], "rx ry rz", rotation=(0.0, -theta, 0.0))
    model = sc.build()
    res = cj.solve_static(model, steps=4)
    tip = L / theta * np.array([np.sin(theta), 0.0, 1.0 - np.cos(theta)])
    assert np.abs(np.asarray(res.x[-1]) - tip).max() < 2e-3 * L
    np.testing.assert_allclose(res.q[-1], rot.quat_exp(jnp.array([0.0, -theta, 0.0])), atol=1e-14)
    R = np.asarray(cj.reactions(model, res.x, res.q))
    M = EI * theta / L
    np.testing.assert_allclose(R[-1], [0, 0, 0, 0, -M, 0], atol=1e-9 * M)
    np.testing.assert_allclose(R[0], [0, 0, 0, 0, M, 0], atol=1e-9 * M)
    # the section forces: the same moment all along the beam
    sf = cj.section_forces(model, res.x, res.q).local
    np.testing.assert_allclose(np.hypot(sf[:, :, 4], sf[:, :, 5]), M, rtol=1e-9)
    np.testing.assert_allclose(sf[:, :, :4], 0.0, atol=1e-9 * M)


@pytest.mark.parametrize("kinematics", ["corotational", "linear"])
def test_settlement_of_a_clamped_end(kinematics):
    """Both ends clamped, one settles by d (1e-6 L): end shears 12 E I d / L^3 and end moments 6 E I d / L^2 (the
    Hermite beam is exact here), the midspan node at d / 2; the reactions balance."""
    L, d = 1.0, 1e-6
    sc, ids = _cantilever(2, L)
    sc.fix(ids[-1], displacement=(0.0, 0.0, d))
    model = sc.build(kinematics=kinematics)
    res = cj.solve_static(model, steps=1)
    R = np.asarray(cj.reactions(model, res.x, res.q))
    V, M = 12 * EI * d / L**3, 6 * EI * d / L**2
    np.testing.assert_allclose(R[-1, 2], V, rtol=1e-6)
    np.testing.assert_allclose(R[0, 2], -V, rtol=1e-6)
    np.testing.assert_allclose(R[-1, 4], M, rtol=1e-6)
    np.testing.assert_allclose(R[0, 4], M, rtol=1e-6)
    np.testing.assert_allclose(res.x[1, 2], d / 2, rtol=1e-6)
    np.testing.assert_allclose(res.x[-1], [L, 0.0, d], atol=1e-15)
    # equilibrium of the whole beam: the forces sum to zero, and so do the moments about the root
    lever = np.cross(np.asarray(res.x), R[:, :3]).sum(axis=0)
    np.testing.assert_allclose(R[:, :3].sum(axis=0), 0.0, atol=1e-9 * V)
    np.testing.assert_allclose(lever + R[:, 3:].sum(axis=0), 0.0, atol=1e-9 * M)


def test_rigid_support_motion_moves_the_structure_without_forces():
    """The root clamp of a free cantilever bent into an L (two lines) is moved by a translation d and a large
    rotation (2 rad about a skew axis): every node follows rigidly, x = d + R X, q = R q0, with no reaction."""
    d = np.array([0.3, -0.2, 0.5])
    a = 2.0 * np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    sc = cj.Scene()
    ids = sc.add_beam_polyline([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]], section=SEC)
    sc.fix(ids[0], displacement=d, rotation=a)
    model = sc.build()
    res = cj.solve_static(model, steps=4)
    R = np.asarray(rot.quat_to_matrix(rot.quat_exp(jnp.asarray(a))))
    np.testing.assert_allclose(res.x, d + np.asarray(model.x0) @ R.T, atol=1e-12)
    q_rigid = jax.vmap(lambda q0: rot.quat_mul(rot.quat_exp(jnp.asarray(a)), q0))(model.q0)
    np.testing.assert_allclose(np.abs(jnp.sum(res.q * q_rigid, axis=1)), 1.0, atol=1e-12)
    assert float(jnp.abs(cj.reactions(model, res.x, res.q)).max()) < 1e-12 * float(SEC.E * SEC.A)


@pytest.mark.parametrize("kinematics", ["corotational", "linear"])
def test_uniaxial_patch_test_of_solids_driven_by_a_displacement(kinematics):
    """A Hexa8 block (2 x 2 x 2 cells, distorted interior node) on rollers at x = 0, its face x = L pulled by a
    prescribed displacement delta: uniform strain delta / L, lateral contraction -nu delta / L, and the reactions of
    the pulled face sum to E A delta / L (exact for the patch test); the roller face holds the opposite."""
    L, W, E, nu, delta = 2.0, 1.0, 1e3, 0.25, 1e-6
    mesh = meshes.box(L, W, W, 2, 2, 2)
    pts = mesh.points.copy()
    centre = np.flatnonzero(np.all(np.isclose(pts, [L / 2, W / 2, W / 2]), axis=1))
    pts[centre] += [0.07, -0.05, 0.04]  # the patch test holds on distorted meshes
    mesh.points = pts
    sc = cj.Scene()
    ids = sc.add_mesh(mesh, material=cj.Material(E=E, nu=nu))
    X = pts[ids >= 0]
    ids = ids[ids >= 0]
    left, right = ids[np.isclose(X[:, 0], 0.0)], ids[np.isclose(X[:, 0], L)]
    for node in left:
        sc.fix(int(node), "x")
    for node in right:
        sc.fix(int(node), "x", displacement=(delta, 0.0, 0.0))
    origin = int(ids[np.all(np.isclose(X, 0.0), axis=1)][0])
    sc.fix(origin, "y z")
    sc.fix(int(ids[np.all(np.isclose(X, [0.0, W, 0.0]), axis=1)][0]), "z")
    sc.fix(int(ids[np.all(np.isclose(X, [0.0, 0.0, W]), axis=1)][0]), "y")
    model = sc.build(kinematics=kinematics)
    res = cj.solve_static(model, steps=1)
    u = np.asarray(res.x - model.x0)
    eps = delta / L
    x0 = np.asarray(model.x0)
    np.testing.assert_allclose(u[:, 0], eps * x0[:, 0], atol=1e-9 * delta)
    np.testing.assert_allclose(u[:, 1:], -nu * eps * x0[:, 1:], atol=1e-9 * delta)
    R = np.asarray(cj.reactions(model, res.x, res.q))
    F = E * W * W * eps
    np.testing.assert_allclose(R[right, 0].sum(), F, rtol=1e-7)
    np.testing.assert_allclose(R[left, 0].sum(), -F, rtol=1e-7)


@pytest.mark.slow  # CI time (2026-12-25: 54-92 s); the three-stage settlement grad of test_preload.py stays
def test_derivatives_and_vmap_through_a_prescribed_motion():
    """``jax.grad`` with respect to a traced settlement and a traced support rotation (one clamp moved by both)
    matches central differences (implicit differentiation follows the supports); a ``jit(vmap)`` of the solve
    gives the single solve's value."""

    def response(p):
        d, theta = p[0], p[1]
        sc, ids = _cantilever(4)
        sc.fix(ids[-1], displacement=jnp.stack([0.0 * d, 0.0 * d, d]), rotation=jnp.stack([0.0 * d, -theta, 0.0 * d]))
        model = sc.build()
        res = cj.solve_static(model, steps=2, throw=False)
        return res.x[2, 2] + res.x[2, 0] + 1e-3 * cj.reactions(model, res.x, res.q)[0, 4]

    p = jnp.array([0.05, 0.8])
    value, g = jax.jit(jax.value_and_grad(response))(p)
    h = 1e-5
    # one vmapped solve gives the central differences and the single solve's value again
    points = jnp.stack([p, p + h * jnp.eye(2)[0], p - h * jnp.eye(2)[0], p + h * jnp.eye(2)[1], p - h * jnp.eye(2)[1]])
    batched = np.asarray(jax.jit(jax.vmap(response))(points))
    np.testing.assert_allclose(batched[0], float(value), rtol=1e-12)
    fd = [(batched[1] - batched[2]) / (2 * h), (batched[3] - batched[4]) / (2 * h)]
    np.testing.assert_allclose(np.asarray(g), fd, rtol=1e-6)
    assert np.all(np.abs(np.asarray(g)) > 1e-3)  # both derivatives are live


def test_support_motion_refusals():
    sc, ids = _cantilever(2)
    sc.fix(ids[-1], "z", displacement=(0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"moves x, which is not fixed"):
        sc.build()
    sc, ids = _cantilever(2)
    sc.fix(ids[-1], "ry", rotation=(0.0, 0.1, 0.0))
    with pytest.raises(ValueError, match=r"needs all of rx ry rz fixed \(rx rz free\)"):
        sc.build()
    sc, ids = _cantilever(2)
    sc.fix(ids[-1], "z", displacement=(0.0, 0.0, 0.1))
    with pytest.raises(ValueError, match="already has a prescribed displacement"):
        sc.fix(ids[-1], "rx ry rz", rotation=(0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"must have shape \(3,\)"):
        sc.fix(ids[1], "z", displacement=(0.0, 0.1))
    with pytest.raises(ValueError, match="must be finite"):
        sc.fix(ids[1], "z", displacement=(0.0, 0.0, np.nan))
    model = sc.build()
    for call in (lambda: cj.arc_length(model, ds=0.1, max_steps=2), lambda: cj.simulate(model, t_end=0.1, dt=0.01),
                 lambda: cj.linear_buckling(model, 1)):
        with pytest.raises(ValueError, match=r"prescribed support displacements or rotations .* on node 2"):
            call()
    solid = cj.Scene()
    p = solid.add_point([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="a rotation, but node 0 is a point node"):
        solid.fix(p, rotation=(0.1, 0.0, 0.0))
    # a traced non-finite settlement: the solve reports an invalid model instead of NaN
    def status(d):
        sc, ids = _cantilever(2)
        sc.fix(ids[-1], displacement=jnp.stack([0.0, 0.0, d]))
        return cj.solve_static(sc.build(), steps=1, throw=False).status == cj.RESULTS.invalid_model

    assert bool(jax.jit(status)(jnp.nan))
    assert not bool(jax.jit(status)(0.01))
