"""Support reactions and beam section forces (``cj.reactions``, ``cj.section_forces``): global equilibrium at large
deflection, the closed-form moment of a simply supported beam (both kinematics), the element end forces against
the internal force, rigid motion and self-equilibrium, derivatives against central differences, vmap, solids,
and the refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError

import corojax as cj
from corojax.elements import beam as beam_element
from corojax import scenes

SEC = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.1)
TIP_FORCE = np.array([0.0, 300.0, -500.0])
TIP_MOMENT = np.array([20.0, 0.0, 0.0])


def _cantilever(height=0.1, force=TIP_FORCE):
    sec = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=height)
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], n=10, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=force, moment=TIP_MOMENT)
    return sc.build()


def test_section_forces_and_reactions_balance_the_loads_at_large_deflection():
    """A cantilever under a skew dead tip force and a torque, deflected by 0.65 of its length: at every section the
    force equals the tip force and the moment equals the torque plus the tip force's moment about the section's
    node, in the deformed configuration; the clamp's reaction balances the loads; no other node has one."""
    model = _cantilever()
    res = cj.solve_static(model, steps=10)
    x = np.asarray(res.x)
    assert np.linalg.norm(x[-1] - [1.0, 0.0, 0.0]) > 0.6  # far from linear
    world = np.asarray(cj.section_forces(model, res.x, res.q).world())
    for k in range(10):
        for end, node in ((0, k), (1, k + 1)):
            np.testing.assert_allclose(world[k, end, :3], TIP_FORCE, atol=1e-7)
            np.testing.assert_allclose(world[k, end, 3:], np.cross(x[-1] - x[node], TIP_FORCE) + TIP_MOMENT, atol=1e-7)
    R = np.asarray(cj.reactions(model, res.x, res.q, res.load_factor))
    np.testing.assert_allclose(R[0, :3], -TIP_FORCE, atol=1e-7)
    np.testing.assert_allclose(R[0, 3:], -(np.cross(x[-1] - x[0], TIP_FORCE) + TIP_MOMENT), atol=1e-7)
    assert np.all(R[1:] == 0.0)
    # a state of the path, at load factor 0.6: the reactions of its loads, not of the full ones
    R_mid = np.asarray(cj.reactions(model, res.path.x[5], res.path.q[5], res.path.load_factor[5]))
    np.testing.assert_allclose(R_mid[0, :3], -0.6 * TIP_FORCE, atol=1e-7)


@pytest.mark.parametrize("kinematics", ["corotational", "linear"])
def test_simply_supported_beam_midspan_moment_is_PL_over_4(kinematics):
    """A simply supported beam (pin at A, roller at B) under a small central load P: reactions P/2 at the supports,
    none in moment; the bending moment at midspan P L / 4 (sagging: -P L / 4 about world y for a load along -z),
    falling linearly to zero at the supports; no axial force or torque; the element axes along the beam."""
    L, P, n = 2.0, 10.0, 10
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [L, 0.0, 0.0], n=n, section=SEC, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0], "x y z rx")
    sc.fix(ids[-1], "y z")
    sc.add_load(ids[n // 2], force=(0.0, 0.0, -P))
    model = sc.build(kinematics=kinematics)
    res = cj.solve_static(model, steps=1)
    R = np.asarray(cj.reactions(model, res.x, res.q))
    np.testing.assert_allclose(R[ids[0]], [0.0, 0.0, P / 2, 0.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(R[ids[-1]], [0.0, 0.0, P / 2, 0.0, 0.0, 0.0], atol=1e-6)
    sf = cj.section_forces(model, res.x, res.q)
    world = np.asarray(sf.world())
    s = np.linspace(0.0, L, n + 1)
    moment_y = -P / 2 * np.minimum(s, L - s)  # -(P/2) s before the load, symmetric after it
    np.testing.assert_allclose(world[:, 0, 4], moment_y[:-1], atol=1e-3 * P * L)
    np.testing.assert_allclose(world[:, 1, 4], moment_y[1:], atol=1e-3 * P * L)
    shear = np.where(np.arange(n) < n // 2, -P / 2, P / 2)  # the forces beyond the section: load and R_B, or R_B
    np.testing.assert_allclose(world[:, :, 2], np.stack([shear, shear], axis=1), atol=1e-3 * P)
    local = np.asarray(sf.local)
    # no torque; no axial force in the linear beam; in the co-rotational one the reactions P/2 along z have a
    # component along the deflected axis, P/2 sin(slope), slope < P L^2 / (16 EI) = 0.03 at the supports
    slope = P * L**2 / (16.0 * SEC.E * SEC.Iy)
    assert np.abs(local[..., 3]).max() < 1e-9 * P * L
    assert np.abs(local[..., 0]).max() < (1e-9 * P if kinematics == "linear" else 1.1 * slope * P / 2)
    # e1 along the chord: the rest axis (linear), within the slope of the deflected beam (co-rotational)
    e1 = np.asarray(sf.axes)[:, :, 0]
    tol = 1e-12 if kinematics == "linear" else 1.1 * slope
    np.testing.assert_allclose(e1, np.tile([1.0, 0.0, 0.0], (n, 1)), atol=tol)


def test_end_forces_map_to_the_internal_force_vanish_under_rigid_motion_and_balance():
    """Element level: ``R_alpha p`` is the internal force; ``p`` is in equilibrium (``F_A + F_B = 0``,
    ``M_A + M_B + L e1 x F_B = 0`` in floating axes) at a strained state; a rigid motion (a large rotation and a
    translation) of the rest state gives no end forces."""
    model = _cantilever()
    res = cj.solve_static(model, steps=10)
    conn = model.beams.nodes.array
    k = 3
    ref, sec = jax.tree.map(lambda a: a[k], (model.beams.reference, model.beams.section))
    x, q = res.x[conn[k]], res.q[conn[k]]
    p, R_F = beam_element.end_forces(x, q, ref, sec)
    p, R_F = np.asarray(p), np.asarray(R_F)
    assert np.abs(p).max() > 10.0
    f = np.asarray(beam_element.internal_force(x, q, ref, sec))
    R_n = np.asarray(jax.vmap(cj.rotations.quat_to_matrix)(q))
    mapped = np.concatenate([R_F @ p[0:3], R_n[0].T @ R_F @ p[3:6], R_F @ p[6:9], R_n[1].T @ R_F @ p[9:12]])
    np.testing.assert_allclose(mapped, f, atol=1e-9 * np.abs(f).max())
    L = np.linalg.norm(np.asarray(x[1] - x[0]))
    np.testing.assert_allclose(p[0:3] + p[6:9], 0.0, atol=1e-9 * np.abs(p).max())
    np.testing.assert_allclose(p[3:6] + p[9:12] + np.cross([L, 0.0, 0.0], p[6:9]), 0.0, atol=1e-9 * np.abs(p).max())
    # rigid motion of the rest state: 2.5 rad about a skew axis, then a translation
    turn = cj.rotations.quat_exp(jnp.asarray([1.0, -2.0, 1.5]) * 2.5 / np.sqrt(7.25))
    x0, q0 = model.x0[conn[k]], model.q0[conn[k]]
    x_rigid = jax.vmap(lambda v: cj.rotations.quat_rotate(turn, v))(x0) + jnp.asarray([[0.3, -1.0, 2.0]])
    q_rigid = jax.vmap(lambda qi: cj.rotations.quat_mul(turn, qi))(q0)
    p_rigid, _ = beam_element.end_forces(x_rigid, q_rigid, ref, sec)
    assert float(jnp.abs(p_rigid).max()) < 1e-9 * np.abs(p).max()


def test_root_moment_derivative_matches_central_differences_and_vmaps():
    """``jax.grad`` of the clamp's bending moment (large deflection, so it depends on the stiffness) with respect
    to the section height, through solve_static and section_forces, equals central differences; one ``jit(vmap)``
    over heights and tip-force scales gives those differences and the reactions of each item."""

    def clamp(h, scale):
        model = _cantilever(height=h, force=scale * TIP_FORCE)
        res = cj.solve_static(model, steps=10)
        moment = jnp.linalg.norm(cj.section_forces(model, res.x, res.q).local[0, 0, 3:])
        return moment, cj.reactions(model, res.x, res.q)[0, :3]

    h, dh = 0.1, 1e-5
    g = float(jax.jit(jax.grad(lambda h: clamp(h, 1.0)[0]))(h))
    scales = jnp.asarray([1.0, 1.0, 0.5])
    moments, R = jax.jit(jax.vmap(clamp))(jnp.asarray([h + dh, h - dh, h]), scales)
    fd = (float(moments[0]) - float(moments[1])) / (2.0 * dh)
    print(f"\nd|M_root|/dh = {g:.6f} (central differences {fd:.6f})")
    assert abs(g) > 1.0
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    # statically determinate: the clamp holds the tip force whatever the height
    np.testing.assert_allclose(np.asarray(R), -np.outer(scales, TIP_FORCE), atol=1e-7)


def test_reactions_of_a_solid_block_balance_its_load_and_weight():
    """Solids (point nodes, 3 dofs): a clamped hexahedral block with a tip traction and its weight; the reactions
    of the clamped face sum to minus the loads and the weight; point nodes carry no reaction moments."""
    sc, _, _ = scenes.solid_cantilever(1, force=(0.0, 0.0, -2.0e-2), axial=4)
    sc.add_gravity((0.0, 0.0, -9.81e-3))
    model = sc.build()
    res = cj.solve_static(model, steps=2)
    R = np.asarray(cj.reactions(model, res.x, res.q))
    weight = np.asarray(cj.assembly.weight(model)).sum(axis=0)
    np.testing.assert_allclose(R[:, :3].sum(axis=0), -(np.array([0.0, 0.0, -2.0e-2]) + weight), atol=1e-10)
    assert np.all(R[:, 3:] == 0.0)
    with pytest.raises(ValueError, match="no beams"):
        cj.section_forces(model, res.x, res.q)


def test_refusals():
    model = _cantilever()
    with pytest.raises(ValueError, match=r"x must have shape \(11, 3\) for this model's 11 nodes, got \(5, 3\)"):
        cj.reactions(model, model.x0[:5], model.q0[:5])
    # (under the test suite's jaxtyping checks a state that contradicts the annotations is a TypeCheckError)
    with pytest.raises((ValueError, TypeCheckError), match="q"):
        cj.section_forces(model, model.x0, model.x0)
    with pytest.raises((ValueError, TypeCheckError), match="[Mm]odel"):
        cj.reactions("model", model.x0, model.q0)
    # the rest state: no forces anywhere
    assert float(jnp.abs(cj.section_forces(model, model.x0, model.q0).local).max()) == 0.0


def test_line_load_on_a_simply_supported_beam():
    """``Scene.add_line_load``: a simply supported beam (20 elements) under a uniform load w: reactions w L / 2,
    bending moment w L^2 / 8 at midspan (exact at the nodes for lumped loads), midspan deflection within 0.3 % of
    5 w L^4 / (384 E I) (linear kinematics); the deflection is linear in w (``jax.grad`` through a traced load);
    nodes not joined by a beam are refused."""
    L, w, n = 2.0, 50.0, 20

    def build(load):
        sc = cj.Scene()
        ids = sc.add_beam_line([0.0, 0.0, 0.0], [L, 0.0, 0.0], n=n, section=SEC, up=(0.0, 0.0, 1.0))
        sc.fix(ids[0], "x y z rx")
        sc.fix(ids[-1], "y z")
        sc.add_line_load(ids, force_per_length=jnp.stack([0.0 * load, 0.0 * load, -load]))
        return sc.build(kinematics="linear"), ids

    model, ids = build(w)
    res = cj.solve_static(model, steps=1)
    R = np.asarray(cj.reactions(model, res.x, res.q))
    np.testing.assert_allclose(R[ids[0], :3], [0.0, 0.0, w * L / 2], atol=1e-9)
    np.testing.assert_allclose(R[ids[-1], :3], [0.0, 0.0, w * L / 2], atol=1e-9)
    world = np.asarray(cj.section_forces(model, res.x, res.q).world())
    np.testing.assert_allclose(world[n // 2 - 1, 1, 4], -w * L**2 / 8, rtol=1e-9)
    deflection = -float(res.x[ids[n // 2], 2])
    exact = 5.0 * w * L**4 / (384.0 * float(SEC.E * SEC.Iy))
    print(f"\nmidspan deflection {deflection:.6e}, 5 w L^4 / 384 EI = {exact:.6e}")
    np.testing.assert_allclose(deflection, exact, rtol=3e-3)

    def midspan(load):
        m, _ = build(load)
        return -cj.solve_static(m, steps=1).x[ids[n // 2], 2]

    np.testing.assert_allclose(float(jax.jit(jax.grad(midspan))(w)), deflection / w, rtol=1e-9)

    sc = cj.Scene()
    a = sc.add_beam_line([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], n=2, section=SEC)
    with pytest.raises(ValueError, match="not joined by a beam"):
        sc.add_line_load([a[0], a[2]], (0.0, 0.0, -1.0))
    with pytest.raises(ValueError, match="two or more nodes"):
        sc.add_line_load([a[0]], (0.0, 0.0, -1.0))
