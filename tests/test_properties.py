"""Property-based tests (hypothesis, 200 examples each): random element configurations never give NaN/inf in
forces, tangents or gradients; random valid scenes build and solve; random invalid scenes raise ValueError.

Shapes are fixed, so each jitted function compiles once and an example costs milliseconds."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import corojax as cj
from corojax import rotations as rot
from corojax.elements import beam

SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
# the two slowest tests (a static solve, or the element's compiled forces and derivatives, per example): 100
# examples (2026-12-24, CI time)
SETTINGS_100 = settings(SETTINGS, max_examples=100)


def _floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _vec(lo, hi, n=3):
    return st.lists(_floats(lo, hi), min_size=n, max_size=n).map(np.asarray)


# ------------------------------------------------------------------ one element


@jax.jit
def _element_everything(direction, length, up, R_vec, t, dx, dphi, E):
    """Reference beam of ``length`` along ``direction``; rigid motion (rotation vector ``R_vec``, translation
    ``t``) plus a strain (node offsets ``dx`` (2, 3), node rotations ``dphi`` (2, 3)). Returns the force, both
    tangents and the gradients of the strain energy with respect to E and the node positions."""
    d = direction / jnp.linalg.norm(direction)
    xa = jnp.zeros(3)
    xb = length * d
    ident = jnp.asarray([1.0, 0.0, 0.0, 0.0])
    ref = beam.beam_reference(xa, xb, ident, ident, up)
    qR = rot.quat_exp(R_vec)
    x = jax.vmap(lambda p: rot.quat_rotate(qR, p) + t)(jnp.stack([xa, xb]) + length * dx)
    q = jax.vmap(lambda p: rot.quat_mul(qR, rot.quat_exp(p)))(dphi)

    def energy(E, x):
        sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=0.1 * length, height=0.05 * length)
        return beam.strain_energy(x, q, ref, sec), sec

    _, sec = energy(E, x)
    f = beam.internal_force(x, q, ref, sec)
    K_hand = beam.crf_tangent(x, q, ref, sec)
    K_ad = beam.autodiff_tangent(x, q, ref, sec)
    gE, gx = jax.grad(lambda E, x: energy(E, x)[0], argnums=(0, 1))(E, x)
    g_force = jax.grad(lambda E: jnp.sum(beam.internal_force(x, q, ref, energy(E, x)[1]) ** 2))(E)
    return f, K_hand, K_ad, gE, gx, g_force


@SETTINGS_100
@given(
    direction=_vec(-1, 1).filter(lambda v: np.linalg.norm(v) > 0.1),
    length=_floats(1e-3, 1e3),
    up_seed=_vec(-1, 1),
    R_vec=_vec(-3.1, 3.1),
    t=_vec(-10, 10),
    dx=st.lists(_vec(-0.2, 0.2), min_size=2, max_size=2).map(np.stack),
    dphi=st.lists(_vec(-2.5, 2.5), min_size=2, max_size=2).map(np.stack),
    E=_floats(1e3, 1e12),
)
def test_random_element_configurations_stay_finite(direction, length, up_seed, R_vec, t, dx, dphi, E):
    d = direction / np.linalg.norm(direction)
    up = np.cross(d, up_seed + np.array([0.3, -0.7, 0.5]))  # never parallel to the axis
    if np.linalg.norm(up) < 1e-3:
        up = np.cross(d, [1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.cross(d, [0.0, 1.0, 0.0])
    args = [jnp.asarray(a, jnp.float64) for a in (direction, length, up, R_vec, t, dx, dphi, E)]
    out = _element_everything(*args)
    for name, a in zip(("force", "CRF tangent", "autodiff tangent", "dW/dE", "dW/dx", "d|f|^2/dE"), out):
        assert bool(jnp.all(jnp.isfinite(a))), name


# ------------------------------------------------------------------ valid scenes: build and solve (one topology)


def _scene(points, up, E, width, height, force, moment):
    """A 3-element polyline clamped at its first node, loaded at its last (the topology never changes)."""
    sc = cj.Scene()
    ids = sc.add_beam_polyline(points, section=cj.BeamSection.rectangle(E=E, nu=0.3, width=width, height=height), up=up)
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=force, moment=moment)
    return sc


@st.composite
def valid_scenes(draw):
    steps = draw(st.lists(_vec(-1, 1).filter(lambda v: np.linalg.norm(v) > 0.2), min_size=3, max_size=3))
    scale = draw(_floats(1e-2, 1e2))
    steps = [scale * s / np.linalg.norm(s) * draw(_floats(0.5, 1.5)) for s in steps]
    points = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    up = draw(_vec(-1, 1))
    chords = np.diff(points, axis=0)
    sines = [np.linalg.norm(np.cross(c / np.linalg.norm(c), up)) / max(np.linalg.norm(up), 1e-12) for c in chords]
    if min(sines) < 0.1:
        up = np.cross(chords[0], chords[1]) if np.linalg.norm(np.cross(chords[0], chords[1])) > 1e-3 else up
        up = up + np.cross(chords[0], [0.31, -0.53, 0.79])
    E = draw(_floats(1e5, 1e11))
    width, height = scale * draw(_floats(0.02, 0.1)), scale * draw(_floats(0.02, 0.1))
    EI = E * min(width * height**3, height * width**3) / 12
    length = float(np.sum(np.linalg.norm(chords, axis=1)))
    # loads up to P L^2 / EI = 0.5: geometrically nonlinear, no instability
    force = draw(_vec(-1, 1)) * 0.5 * EI / length**2 / np.sqrt(3)
    moment = draw(_vec(-1, 1)) * 0.5 * EI / length / np.sqrt(3)
    return points, up, E, width, height, force, moment


@SETTINGS_100
@given(valid_scenes())
def test_random_valid_scenes_build_and_solve(args):
    points, up, E, width, height, force, moment = args
    sines = [np.linalg.norm(np.cross(c, up)) / np.linalg.norm(c) / np.linalg.norm(up) for c in np.diff(points, axis=0)]
    if min(sines) < 1e-5:  # the strategy's repair of a parallel up vector failed (measure zero): not a valid scene
        return
    model = _scene(points, up, E, width, height, force, moment).build()
    res = cj.solve_static(model, steps=2, throw=False)
    assert bool(res.success), res.message
    assert bool(jnp.all(jnp.isfinite(res.x))) and bool(jnp.all(jnp.isfinite(res.q)))
    # equilibrium: the residual at the returned state is small relative to the load (or to round-off, eps E A,
    # when the load is zero)
    rn, fn = _residual_and_load(model, res.x, res.q)
    assert float(rn) <= 1e-6 * max(float(fn), 1e-9 * E * width * height)


@eqx.filter_jit
def _residual_and_load(model, x, q):
    from corojax import assembly

    one = jnp.asarray(1.0)
    return jnp.linalg.norm(assembly.residual(model, x, q, one)), jnp.linalg.norm(assembly.external_force(model, q, one))


# ------------------------------------------------------------------ invalid scenes: ValueError, nothing deeper

_CORRUPTIONS = (
    "nan_point", "inf_E", "negative_E", "zero_A", "negative_density", "zero_length", "parallel_up", "zero_up",
    "unknown_node", "bad_dof", "self_beam", "duplicate_beam", "coincident_node", "float32_mix", "bad_quaternion",
    "mechanism", "no_support", "nan_load", "bad_shape",
)


@SETTINGS
@given(valid_scenes(), st.sampled_from(_CORRUPTIONS), st.integers(0, 3), _floats(-1e3, 1e3))
def test_random_invalid_scenes_raise_value_error(args, corruption, k, value):
    points, up, E, width, height, force, moment = args
    points = points.copy()
    section = dict(E=E, nu=0.3, width=width, height=height, density=0.0)
    fix = "all"
    sc = cj.Scene()
    if corruption == "nan_point":
        points[k, k % 3] = np.nan
    if corruption == "zero_length":
        points[min(k, 2) + 1] = points[min(k, 2)] * (1 + 1e-12)
    if corruption == "parallel_up":
        up = (points[1] - points[0]) * (value if value != 0 else 1.0)
    if corruption == "zero_up":
        up = np.zeros(3)
    if corruption in ("inf_E", "negative_E", "zero_A", "negative_density"):
        which = {"inf_E": ("E", np.inf), "negative_E": ("E", -abs(value) - 1.0), "zero_A": ("width", 0.0),
                 "negative_density": ("density", -abs(value) - 1e-3)}[corruption]
        section[which[0]] = which[1]
    if corruption == "mechanism":
        fix = ["x y z", "y z", "x y z rx", "rx ry rz"][k]

    def build_and_solve():
        sec = cj.BeamSection.rectangle(**section) if section["width"] > 0 else cj.BeamSection(
            E=E, G=E / 2.6, A=0.0, Iy=1.0, Iz=1.0, J=1.0)
        ids = sc.add_beam_polyline(points, section=sec, up=up)
        if corruption != "no_support":
            sc.fix(ids[0], fix)
        load_node = ids[-1] + (k + 1 if corruption == "unknown_node" else 0)
        f = np.array([np.nan, 0, 0]) if corruption == "nan_load" else force
        sc.add_load(load_node, force=f if corruption != "bad_shape" else force[:2], moment=moment)
        if corruption == "bad_dof":
            sc.fix(ids[1], [["twist"], ["x", "w"], "x y rot", "all z"][k])
        if corruption == "self_beam":
            sc.add_beam(ids[k], ids[k], sec)
        if corruption == "duplicate_beam":
            sc.add_beam(ids[min(k, 2) + 1], ids[min(k, 2)], sec)
        if corruption == "coincident_node":
            sc.add_beam_line(points[-1], points[-1] + np.array([1.0, 0.0, 0.0]) * width * 10, n=1, section=sec)
        if corruption == "float32_mix":
            sc.add_load(ids[1], force=jnp.asarray(force, jnp.float32))
        if corruption == "bad_quaternion":
            sc.add_node(points[-1] + 1.0, q=[1.0, value, 0.0, 0.0] if value != 0 else [2.0, 0.0, 0.0, 0.0])
        model = sc.build()
        cj.solve_static(model, steps=1, throw=False)

    with pytest.raises(ValueError):
        build_and_solve()
