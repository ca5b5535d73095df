"""Exact gradients of static equilibria (implicit differentiation, ``corojax.implicit``) against central finite
differences, in both ways a user reaches for (a function that builds the Scene from traced values; a float leaf of
a built Model), in reverse and forward mode, under ``vmap`` and ``jit``.

Compilation dominates the cost (a Newton program takes 10-50 s to compile on the 2-core test machine), so each
scene is compiled as few times as possible: the finite differences of the 45-degree bend run through the same
compiled program that returns the forward- and reverse-mode Jacobians, and Newton uses the hand CRF tangent,
which compiles faster (the adjoint always uses the exact tangent, ``ExactTangent``).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj

# converge to the round-off floor so that central differences resolve 1e-6 relative: with h = 1e-4 (relative) the
# truncation error is ~1e-8 and the solution noise ~1e-14 / 1e-4 = 1e-10
TIGHT = dict(tol=1e-12, increment_tol=1e-12)

# ------------------------------------------------------------------------------------------------------------------
# the 45-degree bend (Bathe-Bolourchi) at P = 600, built from traced parameters

N_BEND = 8
ELEMENT = 3  # whose width is a parameter
NODE = 4  # whose y coordinate is a parameter
THETA0 = np.array([1.0e7, 1.0, 100.0 * np.sin(np.pi / 4 * NODE / N_BEND), 600.0])  # E, width, y, P
STEPS = np.array([1e-4, 1e-4, 1e-4, 1e-4]) * THETA0  # central-difference steps


def bend_45_scene(theta) -> cj.Scene:
    """:func:`corojax.scenes.bend_45` (8 elements) with ``theta = (E, width of element 3, y of node 4, P)``."""
    E, width, y, load = theta[0], theta[1], theta[2], theta[3]
    phi = np.linspace(0.0, np.pi / 4.0, N_BEND + 1)
    points = jnp.asarray(np.stack([100.0 * (1.0 - np.cos(phi)), 100.0 * np.sin(phi), np.zeros_like(phi)], axis=1))
    points = points.at[NODE, 1].set(y)
    sc = cj.Scene()
    ids = [sc.add_node(p) for p in points]
    for e in range(N_BEND):
        w = width if e == ELEMENT else 1.0
        sc.add_beam(ids[e], ids[e + 1], section=cj.BeamSection.rectangle(E=E, nu=0.0, width=w, height=1.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, 0.0, load))
    return sc


def bend_45_tip(theta):
    """Tip displacement (3,) of the bend at ``theta`` (Newton with the cheaper-to-compile hand CRF tangent)."""
    model = bend_45_scene(theta).build()
    res = cj.solve_static(model, steps=4, tangent=cj.CRFTangent(), throw=False, **TIGHT)
    return res.x[-1] - model.x0[-1]


TRACES = []


@jax.jit
def bend_45_both_modes(theta):
    """Tip displacement, its Jacobian by forward mode (JVPs) and by reverse mode (the transposed linearization,
    which is what ``jax.grad``/``jacrev`` do) from one linearization: one Newton solve in the compiled program."""
    TRACES.append(1)
    tip, jvp = jax.linearize(bend_45_tip, theta)
    vjp = jax.linear_transpose(jvp, theta)
    fwd = jax.vmap(jvp, out_axes=1)(jnp.eye(theta.shape[0], dtype=theta.dtype))
    rev = jax.vmap(lambda ct: vjp(ct)[0])(jnp.eye(3, dtype=theta.dtype))
    return tip, rev, fwd


@pytest.fixture(scope="module")
def bend_sweep():
    """theta0, then theta0 +/- h_i e_i for each parameter, through one compiled program."""
    eye = np.diag(STEPS)
    thetas = np.concatenate([THETA0[None], THETA0 + eye, THETA0 - eye])
    out = [bend_45_both_modes(jnp.asarray(t)) for t in thetas]
    tips, rev, fwd = (np.stack([np.asarray(o[i]) for o in out]) for i in range(3))
    return thetas, tips, rev, fwd


def test_bend_45_gradients_match_central_differences(bend_sweep):
    """d(tip displacement)/d(E, width of one element, y of one node, load) in reverse mode vs central
    differences; the sweep of 9 parameter sets compiled once."""
    thetas, tips, rev, _ = bend_sweep
    assert len(TRACES) == 1
    tip0 = np.array([100 * (1 - np.cos(np.pi / 4)), 100 * np.sin(np.pi / 4), 0])
    published = np.array(cj.scenes.BEND_45_REFERENCE[600.0]) - tip0
    np.testing.assert_allclose(tips[0], published, atol=0.6)  # it is the benchmark, in its nonlinear regime
    k = len(THETA0)
    fd = (tips[1 : 1 + k] - tips[1 + k :]).T / (2.0 * STEPS)  # (3, k)
    for i, name in enumerate(["E", "width", "y", "P"]):
        err = np.abs(rev[0][:, i] - fd[:, i]).max() / np.abs(fd[:, i]).max()
        print(f"d tip / d {name}: reverse {rev[0][:, i]}, FD {fd[:, i]}, relative error {err:.1e}")
        assert err < 1e-6, name
        assert np.abs(fd[:, i]).max() > 0.0


def test_forward_mode_equals_reverse_mode(bend_sweep):
    """Forward (K solves) and reverse (K^T solves) Jacobians agree to the rounding of the solves."""
    _, _, rev, fwd = bend_sweep
    err = np.abs(fwd - rev).max() / np.abs(rev).max()
    print(f"max |forward - reverse| / max |reverse| = {err:.1e}")
    assert err < 1e-9


@pytest.mark.slow  # CI time (2026-12-22): a clean CI run took 34 min; vmap of grad: tests/test_gradients_dynamics.py
def test_vmap_of_grad_equals_grad_of_each_item(bend_sweep):
    """``vmap(value_and_grad)`` over three parameter sets equals the unbatched results item by item (the primal is
    Newton's result, untouched by the differentiation: equal across the two programs to rounding)."""
    thetas, tips, rev, _ = bend_sweep
    items = [0, 1, 5]
    batched = jax.jit(jax.vmap(jax.value_and_grad(lambda t: bend_45_tip(t)[2])))
    values, grads = batched(jnp.asarray(thetas[items]))
    for b, i in enumerate(items):
        np.testing.assert_allclose(float(values[b]), tips[i][2], rtol=1e-12)
        np.testing.assert_allclose(grads[b], rev[i][2], rtol=1e-8, atol=1e-12 * np.abs(rev[i][2]).max())


# ------------------------------------------------------------------------------------------------------------------
# a small 3D frame: compliance w.r.t. every element width and a Model leaf, with the hand CRF tangent in Newton


def frame_model(widths) -> cj.Model:
    """A table frame: four clamped columns (height 3) and four top beams on a 4 x 3 rectangle, a large lateral and
    vertical load at one top corner (nonlinear regime). ``widths`` ``(8,)``, one per element."""
    base = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [4.0, 3.0, 0.0], [0.0, 3.0, 0.0]])
    sc = cj.Scene()
    bottom = [sc.add_node(p) for p in base]
    top = [sc.add_node(p + np.array([0.0, 0.0, 3.0])) for p in base]
    members = [(bottom[i], top[i], (1.0, 0.0, 0.0)) for i in range(4)]
    members += [(top[i], top[(i + 1) % 4], (0.0, 0.0, 1.0)) for i in range(4)]
    for e, (i, j, up) in enumerate(members):
        sec = cj.BeamSection.rectangle(E=2.0e8, nu=0.3, width=widths[e], height=0.1)
        sc.add_beam(i, j, section=sec, up=up)
    for b in bottom:
        sc.fix(b)
    sc.add_load(top[2], force=(2.0e3, 1.0e3, -3.0e3))
    return sc.build()


FRAME_WIDTHS = np.array([0.10, 0.12, 0.14, 0.16, 0.10, 0.11, 0.12, 0.13])


def frame_compliance(widths, force=None):
    """``f . u`` of the loads at equilibrium (J), Newton with the hand CRF tangent. ``force`` ``(nodes, 3)``,
    if given, replaces the leaf ``model.force`` of the built model (the other way to reach a parameter)."""
    model = frame_model(widths)
    if force is not None:
        model = eqx.tree_at(lambda m: m.force, model, force)
    res = cj.solve_static(model, steps=2, tangent=cj.CRFTangent(), throw=False, **TIGHT)
    return jnp.sum(model.force * (res.x - model.x0))


@pytest.mark.slow
def test_frame_compliance_gradients_with_crf_newton():
    """Reverse mode w.r.t. every element width (traced Scene inputs) and w.r.t. the leaf ``model.force`` of the
    built model vs central differences. Newton uses the approximate CRF tangent; the adjoint the exact one."""
    widths = jnp.asarray(FRAME_WIDTHS)
    force = frame_model(widths).force
    value_and_grad = jax.jit(jax.value_and_grad(frame_compliance, argnums=(0, 1)))
    c0, (g, g_force) = value_and_grad(widths, force)
    print(f"frame compliance {float(c0):.6g} J, d/d widths {np.asarray(g)}")

    def central(dw, df, h):
        cp = value_and_grad(widths + dw, force + df)[0]
        cm = value_and_grad(widths - dw, force - df)[0]
        return float(cp - cm) / (2.0 * h)

    for e in (0, 2, 5):
        h = 1e-4 * FRAME_WIDTHS[e]
        fd = central(jnp.zeros(8).at[e].set(h), jnp.zeros_like(force), h)
        err = abs(float(g[e]) - fd) / abs(fd)
        print(f"  width {e}: reverse {float(g[e]):.10e}, FD {fd:.10e}, relative error {err:.1e}")
        assert err < 1e-6
    assert bool(jnp.all(g < 0.0))  # wider members, stiffer frame, smaller compliance
    node, axis = 6, 2  # the loaded corner, vertical force
    h = 1e-4 * abs(float(force[node, axis]))
    fd = central(jnp.zeros(8), jnp.zeros_like(force).at[node, axis].set(h), h)
    err = abs(float(g_force[node, axis]) - fd) / abs(fd)
    print(f"  model.force[{node}, {axis}]: reverse {float(g_force[node, axis]):.10e}, FD {fd:.10e}, error {err:.1e}")
    assert err < 1e-6
    assert float(jnp.abs(g_force[:4]).max()) == 0.0  # loads on the clamped feet do nothing


# ------------------------------------------------------------------------------------------------------------------
# support positions and arc-length rows


def _cantilever(theta, load):
    """Cantilever (1 m, 4 elements, clamped at ``(0, s, 0)``) for ``theta = (E, s)``, tip load ``load`` along y."""
    E, s = theta[0], theta[1]
    sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=0.1, height=0.1)
    sc = cj.Scene()
    zero = jnp.zeros_like(s)
    ids = sc.add_beam_line(jnp.stack([zero, s, zero]), jnp.stack([zero + 1.0, s, zero]), n=4, section=sec,
                           up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, load, 0.0))
    return sc


@pytest.mark.slow  # jacfwd + jacrev of arc_length under jit: ~120 s on the loaded 2-core machine (CI time)
def test_support_position_and_arc_length_row_gradients():
    """Arc-length rows are differentiated at their own, fixed load factor, with respect to E and to the position of
    the clamped support (which carries the whole beam along): jacfwd and jacrev of the tip of a path row equal
    central differences of solve_static at that row's load factor, and d tip / d s = e_y."""
    P = 1500.0  # EI = 83.3 N m^2: the path's second row (lam ~0.25, P L^2 / EI ~4.4) deflects the tip ~0.7 L
    theta0 = jnp.asarray([1.0e7, 0.2])

    def row_tip(theta):
        path = cj.arc_length(_cantilever(theta, P).build(), ds=0.5, max_steps=2, tangent=cj.CRFTangent(), **TIGHT)
        return path.x[-1, -1], path.load_factor[-1]

    @jax.jit
    def both(theta):
        (tip, lam), jvp = jax.linearize(row_tip, theta)
        fwd = jax.vmap(lambda t: jvp(t)[0], out_axes=1)(jnp.eye(2))
        rev = jax.jacrev(lambda t: row_tip(t)[0])(theta)
        return tip, lam, fwd, rev

    tip, lam, fwd, rev = both(theta0)
    lam = float(lam)
    print(f"\nrow: lam = {lam:.4f}, tip = {np.asarray(tip).tolist()}")
    assert 0.1 < lam < 1.0 and float(tip[1]) - 0.2 > 0.5  # a large-deflection row
    np.testing.assert_allclose(np.asarray(fwd), np.asarray(rev), rtol=1e-9, atol=1e-12)

    @jax.jit
    def static_tip(theta):
        res = cj.solve_static(_cantilever(theta, lam * P).build(), steps=4, tangent=cj.CRFTangent(), throw=False,
                              **TIGHT)
        return res.x[-1]

    np.testing.assert_allclose(np.asarray(static_tip(theta0)), np.asarray(tip), rtol=1e-9, atol=1e-10)
    steps = np.asarray([1e-4 * 1.0e7, 1e-4])
    fd = np.stack([(np.asarray(static_tip(theta0 + h * e)) - np.asarray(static_tip(theta0 - h * e))) / (2 * h)
                   for h, e in zip(steps, np.eye(2))], axis=1)
    print(f"\narc-length row lam = {lam:.4f}: d tip / d(E, s) = {np.asarray(fwd).tolist()}, FD {fd.tolist()}")
    np.testing.assert_allclose(np.asarray(fwd), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    np.testing.assert_allclose(np.asarray(fwd)[:, 1], [0.0, 1.0, 0.0], atol=1e-9)  # the support carries the beam


def test_jvp_live_differentiates_only_the_leaves_with_a_tangent():
    """``implicit.jvp_live`` (the tangent rules' JVP over symbolic zeros) equals ``jax.jvp`` with dense zeros where
    the tangents are symbolic, and gives zeros when all are."""
    from jax.custom_derivatives import SymbolicZero

    from corojax.implicit import jvp_live

    def fun(a, b):
        return jnp.sin(a["u"]) * b[0] + a["v"] ** 2, jnp.cos(b[1]).sum()

    a = {"u": jnp.linspace(0.1, 0.9, 4), "v": jnp.arange(4.0)}
    b = (jnp.asarray(1.5), jnp.asarray([0.3, 0.7]))
    da = {"u": jnp.asarray([1.0, -2.0, 0.5, 3.0]), "v": jnp.zeros(4)}
    db = (jnp.asarray(0.0), jnp.asarray([0.25, -1.0]))

    def symbolic(x):
        return SymbolicZero(jax.typeof(x).to_tangent_aval())

    sparse_a = {"u": da["u"], "v": symbolic(a["v"])}
    sparse_b = (symbolic(b[0]), db[1])
    out, dout = jvp_live(fun, (a, b), (sparse_a, sparse_b))
    ref, dref = jax.jvp(fun, (a, b), (da, db))
    for got, want in zip(jax.tree.leaves((out, dout)), jax.tree.leaves((ref, dref))):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-15, atol=0)
    out, dout = jvp_live(fun, (a, b), (jax.tree.map(symbolic, a), jax.tree.map(symbolic, b)))
    assert all(float(jnp.abs(t).max()) == 0.0 for t in jax.tree.leaves(dout))
    np.testing.assert_allclose(np.asarray(out[0]), np.asarray(ref[0]), rtol=1e-15)
    with pytest.raises(ValueError, match="tangent leaves"):
        jvp_live(fun, (a, b), (sparse_a,))
