"""Nonlinear statics through the public API: closed forms, published benchmarks, compile-once, failures."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import scenes, statics

TANGENTS = [cj.AutodiffTangent(), cj.CRFTangent(), cj.SymmetricCRFTangent()]


def test_cantilever_tip_load_matches_linear_closed_form():
    """``scenes.cantilever_tip_load(n)`` with 1, 4 and 16 elements: tip deflection P L^3 / 3EI (exact at the nodes
    for Hermite elements). The three cantilevers stand side by side in one scene (one compiled solve), each with
    the scene function's geometry, section and load."""
    L = 10.0
    sec = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=1.0, height=1.0)
    P = 1e-4 * 3.0 * float(sec.E * sec.Iz) / L**2
    sc, tips = cj.Scene(), []
    for k, n in enumerate((1, 4, 16)):
        single = scenes.cantilever_tip_load(n, length=L).build()
        np.testing.assert_allclose(np.asarray(single.force[-1]), [0.0, 0.0, -P], rtol=1e-12)
        offset = np.array([0.0, 3.0 * k, 0.0])
        ids = sc.add_beam_line(offset, offset + [L, 0.0, 0.0], n=n, section=sec, up=(0.0, 0.0, 1.0))
        np.testing.assert_allclose(np.asarray(single.x0), np.linspace([0.0, 0.0, 0.0], [L, 0.0, 0.0], n + 1))
        sc.fix(ids[0])
        sc.add_load(ids[-1], force=(0.0, 0.0, -P))
        tips.append(ids[-1])
    model = sc.build()
    res = cj.solve_static(model, steps=1)
    expected = P * L**3 / (3.0 * float(sec.E * sec.Iz))
    for tip in tips:
        np.testing.assert_allclose(float(model.x0[tip, 2] - res.x[tip, 2]), expected, rtol=1e-6)


def relative_residuals(res, level):
    h = np.asarray(res.residual_norms[level])
    return h[np.isfinite(h)]


@pytest.mark.parametrize("tangent", TANGENTS, ids=lambda t: type(t).__name__)
def test_cantilever_end_moment_closed_form(tangent):
    """Roll-up under an end moment of 2 turns in 16 load steps (1/8 turn each): the converged level k is the
    closed-form solution for k/8 turns; checked at 0.25, 0.5, 0.75, 1 and 2 turns (one compiled solve per
    tangent; each level is the solve a scene of k/8 turns in k steps makes)."""
    n, L = 10, 1.0
    model = scenes.cantilever_end_moment(n, turns=2.0, length=L).build()
    res = cj.solve_static(model, steps=16, tangent=tangent, max_iterations=40)
    assert bool(res.success)
    print(f"\n{type(tangent).__name__}: Newton iterations per load step {np.asarray(res.iterations).tolist()}")
    for turns in (0.25, 0.5, 0.75, 1.0, 2.0):
        level = int(8 * turns) - 1
        x = np.asarray(res.path.x[level])
        np.testing.assert_allclose(x, scenes.cantilever_end_moment_solution(n, turns, L), atol=1e-8 * L)
        # the continuous circle, within the chord error of the polygon
        R = L / (2 * np.pi * turns)
        phi = 2 * np.pi * turns
        circle_tip = np.array([R * np.sin(phi), 0.0, R * (1 - np.cos(phi))])
        assert np.linalg.norm(x[-1] - circle_tip) < 0.02 * L
        if isinstance(tangent, cj.AutodiffTangent):
            seq = relative_residuals(res, level) / np.linalg.norm(np.asarray(model.moment))
            print(f"  turns={turns}: relative residuals of the level", " ".join(f"{v:.1e}" for v in seq))
            # quadratic convergence: e_{k+1} <= C e_k^2 once e_k < 1e-2 (the last value sits at the round-off floor)
            pairs = [(a, b) for a, b in zip(seq[:-2], seq[1:-1]) if a < 1e-2]
            assert pairs, seq
            assert all(b <= 10.0 * a**2 for a, b in pairs), seq


@pytest.mark.parametrize("n", [8, 16])
def test_bend_45_matches_published_tip_coordinates(n):
    model = scenes.bend_45(n, load=600.0).build()
    res = cj.solve_static(model, steps=4)  # levels 150, 300, 450, 600
    tip = model.n_nodes - 1
    for level, load in ((1, 300.0), (2, 450.0), (3, 600.0)):
        got = np.asarray(res.path.x[level, tip])
        ref = np.asarray(scenes.BEND_45_REFERENCE[load])
        err = np.linalg.norm(got - ref) / np.linalg.norm(ref)
        print(f"\nbend_45 n={n} P={load}: tip {np.round(got, 3)} vs Simo & Vu-Quoc {ref}: {100 * err:.2f}%")
        assert err < 0.01


def test_second_solve_with_new_values_does_not_recompile(monkeypatch):
    counted = eqx.filter_jit(eqx.debug.assert_max_traces(statics._solve_static, max_traces=1))
    monkeypatch.setattr(statics, "_solve_static_jit", counted)
    tips = []
    for load, E in ((1.0, 1e7), (2.0, 3e7)):
        sec = cj.BeamSection.rectangle(E=E, nu=0.3, width=1.0, height=1.0)
        sc = cj.Scene()
        ids = sc.add_beam_line([0, 0, 0], [10.0, 0, 0], n=4, section=sec)
        sc.fix(ids[0])
        sc.add_load(ids[-1], force=(0.0, 0.0, -load))
        tips.append(float(cj.solve_static(sc.build(), steps=2).x[-1, 2]))
    assert tips[0] != tips[1]


def test_jit_of_build_and_solve_compiles_once():
    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def tip_deflection(load, width):
        sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=width, height=1.0)
        sc = cj.Scene()
        ids = sc.add_beam_line([0, 0, 0], [10.0, 0, 0], n=4, section=sec)
        sc.fix(ids[0])
        sc.add_load(ids[-1], force=jnp.stack([0.0, load, 0.0]))
        return cj.solve_static(sc.build(), steps=1, throw=False).x[-1, 1]

    a = tip_deflection(1.0, 1.0)
    b = tip_deflection(2.0, 0.5)
    # linear regime: deflection along y ~ P / Iy, Iy ~ width^3
    np.testing.assert_allclose(float(b) / float(a), 2.0 * 8.0, rtol=1e-3)


@pytest.mark.slow
def test_vmap_over_section_constants_matches_loop():
    def tip(E):
        sc = scenes.cantilever_tip_load(2, section=cj.BeamSection.rectangle(E=E, nu=0.3, width=1.0, height=1.0), load=10.0)
        return cj.solve_static(sc.build(), steps=1, throw=False).x[-1, 2]

    Es = jnp.asarray([1e6, 1e7, 1e8])
    np.testing.assert_allclose(jax.vmap(tip)(Es), [float(tip(E)) for E in Es], rtol=1e-12)


def test_failure_is_reported_and_raised_with_state():
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=1.0, height=1.0)
    sc = cj.Scene()
    ids = sc.add_beam_line([0, 0, 0], [10.0, 0, 0], n=2, section=sec)
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, 0.0, -1.0e4))
    model = sc.build()
    # one Newton iteration per attempt cannot converge (a mechanism is refused before the solve: test_validation)
    res = cj.solve_static(model, steps=2, throw=False, max_iterations=1, max_cutbacks=2)
    assert not bool(res.success)
    # increments 1/2, 1/4 and 1/8 (the smallest: 1 / (steps 2^max_cutbacks)) tried on level 1, level 2 never
    np.testing.assert_array_equal(res.cutbacks, [3, 0])
    np.testing.assert_array_equal(res.substeps, [0, 0])  # no increment converged
    np.testing.assert_array_equal(res.converged, [False, False])
    assert res.message
    assert bool(jnp.all(jnp.isfinite(res.x))) and bool(jnp.all(jnp.isfinite(res.q)))
    with pytest.raises(cj.SolverError) as info:
        cj.solve_static(model, steps=2, max_iterations=1, max_cutbacks=2)
    assert bool(jnp.all(jnp.isfinite(info.value.result.x)))


def _line(sc, sec, **kw):
    return sc.add_beam_line([0, 0, 0], [1.0, 0, 0], n=2, section=sec, **kw)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda sc, sec: sc.add_beam(0, 7, sec), "unknown node id 7"),
        (lambda sc, sec: sc.fix(0, "x w"), "unknown dof name 'w'"),
        (lambda sc, sec: sc.add_load(9, force=(1, 0, 0)), "unknown node id 9"),
        (lambda sc, sec: sc.add_node([0.0, np.nan, 0.0]), "must be finite"),
        (lambda sc, sec: sc.add_node([0.0, 0.0, 0.0], q=[1.0, 0.1, 0.0, 0.0]), "unit quaternion"),
    ],
)
def test_bad_input_at_the_call(make, match):
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=1.0, height=1.0)
    sc = cj.Scene()
    _line(sc, sec)
    with pytest.raises(ValueError, match=match):
        make(sc, sec)


def test_bad_input_at_build():
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=1.0, height=1.0)
    sc = cj.Scene()
    a = sc.add_node([0, 0, 0])
    b = sc.add_node([0, 0, 0])
    sc.add_beam(a, b, sec)
    with pytest.raises(ValueError, match="beam 0 .* zero or nearly zero length"):
        sc.build()
    sc = cj.Scene()
    sc.add_beam_line([0, 0, 0], [0, 0, 1.0], n=2, section=sec, up=(0, 0, 1))
    with pytest.raises(ValueError, match="up vector .* parallel"):
        sc.build()
    sc = cj.Scene()
    _line(sc, cj.BeamSection.rectangle(E=-1.0, nu=0.3, width=1.0, height=1.0))
    with pytest.raises(ValueError, match="section constant E"):
        sc.build()
    sc = cj.Scene()
    _line(sc, sec)
    sc.add_node([5.0, 0, 0])
    with pytest.raises(ValueError, match="node 3 is not connected"):
        sc.build()


def test_euler_column_arc_length_reaches_critical_load():
    """Load factor 1 is pi^2 EI / 4L^2; the path plateaus there (read at a lateral tip deflection of 0.1 L)."""
    L = 1.0
    model = scenes.euler_column(10, length=L, imperfection=1e-3).build()
    path = cj.arc_length(model, ds=0.02 * L, max_steps=12)
    lam = np.asarray(path.load_factor)
    tip_x = np.asarray(path.x[:, -1, 0])
    assert bool(np.all(np.asarray(path.converged)))
    k = int(np.argmax(tip_x > 0.1 * L))
    assert k > 0
    lam_at = lam[k - 1] + (lam[k] - lam[k - 1]) * (0.1 * L - tip_x[k - 1]) / (tip_x[k] - tip_x[k - 1])
    print(f"\neuler_column: load factor at tip deflection 0.1 L = {lam_at:.5f} (1 = pi^2 EI / 4 L^2)")
    np.testing.assert_allclose(lam_at, 1.0, rtol=1e-2)
    # Southwell: on the pre-buckling branch delta / lam is linear in delta with slope 1 / lam_cr
    pre = tip_x < 0.06 * L
    slope = np.polyfit(tip_x[pre], tip_x[pre] / lam[pre], 1)[0]
    print(f"  Southwell estimate of the critical load factor: {1.0 / slope:.5f}")
    np.testing.assert_allclose(1.0 / slope, 1.0, rtol=1e-2)


@pytest.fixture(scope="module")
def toggle_path():
    """The toggle frame (10 elements) and its plain arc-length path, 14 steps of ds = 0.05."""
    model = scenes.toggle_frame(10).build()
    return model, cj.arc_length(model, ds=0.05, max_steps=14)


def _check_toggle_path(model, path) -> int:
    """Assert that an arc-length path of the toggle frame passes its limit point, that every path point is an
    equilibrium and that its ascending branch equals load control; returns the index of the limit point."""
    from corojax import assembly

    lam = np.asarray(path.load_factor)
    assert bool(np.all(np.asarray(path.converged)))
    falls = np.nonzero(np.diff(lam) < 0)[0]
    assert falls.size, lam
    k_max = int(falls[0])  # the limit point: the first local maximum of the load factor
    assert k_max > 0 and lam[-1] > lam[k_max]  # the load rises, falls (snap-through), then rises again
    f_ref = float(jnp.linalg.norm(assembly.external_force(model, model.q0, 1.0)))
    # one compiled, vmapped residual for all path points (op-by-op dispatch of the kernels takes minutes)
    norms = jax.jit(jax.vmap(lambda x, q, s: jnp.linalg.norm(assembly.residual(model, x, q, s))))(
        path.x, path.q, path.load_factor
    )
    assert np.all(np.asarray(norms) <= 1e-7 * f_ref), np.asarray(norms)
    k = k_max - 1  # on the ascending branch: the load-controlled equilibrium
    res = cj.solve_static(scenes.toggle_frame(10, load=100.0 * float(lam[k])).build(), steps=4)
    np.testing.assert_allclose(np.asarray(res.x), np.asarray(path.x[k]), atol=1e-8)
    return k_max


def test_toggle_frame_arc_length_passes_limit_point(toggle_path):
    model, path = toggle_path
    k_max = _check_toggle_path(model, path)
    apex = 5  # node ids run along the left half: 0 (support) .. 5 (apex)
    z = np.asarray(path.x[:, apex, 2])
    print(f"\ntoggle frame: limit load {100.0 * float(path.load_factor[k_max]):.2f} at apex deflection "
          f"{float(model.x0[apex, 2]) - z[k_max]:.3f}")
    # the apex keeps moving down through the snap-through
    assert np.all(np.diff(z) < 0)
    assert z[-1] < 0.0 < float(model.x0[apex, 2])


def test_toggle_frame_displacement_control_follows_the_arc_length_path(toggle_path):
    """Displacement control through the limit point: the toggle's apex pushed down by a prescribed displacement
    (``Scene.fix(apex, "z", displacement=...)``, no load) to each apex deflection of the arc-length path; the force
    holding it there (its reaction) is the path's load ``100 lam``, before and after the limit point (one vmapped
    solve over the deflections)."""
    model, path = toggle_path
    apex = 5
    deflection = float(model.x0[apex, 2]) - path.x[:, apex, 2]

    def pushed(w):
        sc = scenes.toggle_frame(10, load=0.0)
        sc.fix(apex, "z", displacement=jnp.stack([0.0 * w, 0.0 * w, -w]))
        m = sc.build()
        res = cj.solve_static(m, steps=8, throw=False)
        return -cj.reactions(m, res.x, res.q)[apex, 2], res.success

    force, ok = jax.jit(jax.vmap(pushed))(deflection)
    assert bool(jnp.all(ok))
    load = 100.0 * np.asarray(path.load_factor)
    print(f"\ntoggle frame, displacement control: largest |force - load| {np.abs(np.asarray(force) - load).max():.2e} "
          f"(loads up to {load.max():.1f})")
    np.testing.assert_allclose(np.asarray(force), load, rtol=1e-6, atol=1e-6 * load.max())
    k_max = int(np.nonzero(np.diff(load) < 0)[0][0])
    assert np.asarray(force)[k_max + 1] < np.asarray(force)[k_max]  # the force to hold it falls past the limit


@pytest.mark.slow  # CI time (2026-12-22): a clean CI run took 34 min; the solve_static correction stays
def test_toggle_frame_arc_length_with_the_second_order_correction(toggle_path):
    """arc_length(second_order=True): the same equilibrium path in fewer corrector iterations (measured 33 against 40
    in 14 steps, which then reach further along the path: ds grows with fewer iterations)."""
    model, plain = toggle_path
    path = cj.arc_length(model, ds=0.05, max_steps=14, second_order=True)
    iterations, plain_iterations = int(np.sum(path.iterations)), int(np.sum(plain.iterations))
    print(f"\ntoggle frame, 14 arc-length steps: corrector iterations {iterations} (plain {plain_iterations}), "
          f"last load factor {float(path.load_factor[-1]):.3f} (plain {float(plain.load_factor[-1]):.3f})")
    assert iterations < plain_iterations
    _check_toggle_path(model, path)  # it passes the limit point too, on the equilibrium path


def _lee_frame_path(n: int, ds: float, steps: int):
    """Lee's frame with ``n`` elements per member, its arc-length path, the load node's (u, v) displacements
    ``(steps, 2)`` and the limit load: the parabola through the three path points around the first fall of the load
    factor, in the path's arc coordinate (the sum of the steps' ``arc_length``: their translational increments)."""
    model = scenes.lee_frame(n).build()
    path = cj.arc_length(model, ds=ds, max_steps=steps)
    lam = np.asarray(path.load_factor)
    node = int(np.flatnonzero(np.asarray(model.force)[:, 1])[0])
    uv = np.asarray(path.x)[:, node, :2] - np.asarray(model.x0)[node, :2]
    k, peak = _first_limit_point(path)
    return model, path, uv, k, peak


def _first_limit_point(path):
    """``(k, peak)``: the index of the path's discrete maximum before the load factor first falls, and the peak of
    the parabola through the three path points around it, in the path's arc coordinate (the sum of the steps'
    ``arc_length``: their translational increments)."""
    lam = np.asarray(path.load_factor)
    s = np.cumsum(np.asarray(path.arc_length))
    k = int(np.flatnonzero(np.diff(lam) < 0)[0])
    c = np.polyfit(s[k - 1:k + 2], lam[k - 1:k + 2], 2)
    return k, float(c[2] - c[1] ** 2 / (4.0 * c[0]))


def _path_residual_norms(model, path):
    """``|r|`` at every path point (vmapped residual)."""
    from corojax import assembly

    return np.asarray(jax.jit(jax.vmap(lambda x, q, s: jnp.linalg.norm(assembly.residual(model, x, q, s))))(
        path.x, path.q, path.load_factor
    ))


def test_lee_frame_limit_point_and_snap_back():
    """Lee's frame (10 elements per member) by arc length: the limit load within 1 % of the published P L^2 / EI =
    18.55 (the rest is the mesh: the slow test below converges it), then the snap-back (the load point moves back
    up while the load still falls), the load through zero to a second limit point, every path point an equilibrium,
    and the frame in its plane."""
    from corojax import assembly

    model, path, uv, k, peak = _lee_frame_path(10, ds=2.0, steps=45)
    lam = np.asarray(path.load_factor)
    assert bool(np.all(np.asarray(path.converged)))
    print(f"\nLee's frame, 10 elements per member: limit load {peak:.4f} at (u, v) = {np.round(uv[k], 2).tolist()}, "
          f"second limit point {lam.min():.4f}")
    np.testing.assert_allclose(peak, scenes.LEE_FRAME_LIMIT_LOAD, rtol=1e-2)
    low = int(np.argmin(lam))
    assert lam[low] < 0.0 and low < lam.size - 1 and lam[-1] > lam[low]  # a second limit point, passed
    assert np.all(np.diff(lam[k + 1:low + 1]) < 0)  # between the two limit points the load falls all along
    v = uv[k:low + 1, 1]
    assert v[0] < 0.0 and np.any(np.diff(v) > 0) and np.any(np.diff(v) < 0)  # v turns back, then down again
    assert float(np.abs(np.asarray(path.x[:, :, 2])).max()) < 1e-9
    f_ref = float(jnp.linalg.norm(assembly.external_force(model, model.q0, 1.0)))
    norms = _path_residual_norms(model, path)
    assert np.all(norms <= 1e-7 * f_ref * max(1.0, float(np.abs(lam).max()))), norms


@pytest.mark.slow  # three more compiled paths (CI time)
def test_lee_frame_limit_load_converges_to_the_published_value():
    """Limit load with 10, 20, 40 elements per member: the error falls about 4x per halving (measured 18.659,
    18.582, 18.563) and the Richardson extrapolation lands within 0.1 % of 18.55."""
    peaks = [_lee_frame_path(n, ds=2.0, steps=steps)[-1] for n, steps in ((10, 30), (20, 35), (40, 40))]
    _assert_second_order_convergence_to(peaks, scenes.LEE_FRAME_LIMIT_LOAD, "Lee's frame")


def _assert_second_order_convergence_to(peaks, published: float, what: str):
    """Limit loads on meshes halved twice: they fall monotonically, the error ratio is about 4 and the Richardson
    extrapolation lands within 0.1 % of the published value."""
    ratio = (peaks[0] - peaks[1]) / (peaks[1] - peaks[2])
    extrapolated = peaks[2] + (peaks[2] - peaks[1]) / 3.0
    print(f"\n{what} limit loads {np.round(peaks, 4).tolist()}, error ratio {ratio:.2f}, extrapolated "
          f"{extrapolated:.4f}")
    assert peaks[0] > peaks[1] > peaks[2] and 3.0 < ratio < 5.0
    np.testing.assert_allclose(extrapolated, published, rtol=1e-3)


def _deep_arch_path(n: int, steps: int):
    """DaDeppo and Schmidt's deep arch with ``n`` elements: its arc-length path (``ds = 10``), the crown's (u, v)
    displacements over ``R`` ``(steps, 2)``, and :func:`_first_limit_point`."""
    model = scenes.deep_arch(n).build()
    path = cj.arc_length(model, ds=10.0, max_steps=steps)
    crown = n // 2
    uv = (np.asarray(path.x)[:, crown, :2] - np.asarray(model.x0)[crown, :2]) / 100.0
    return model, path, uv, *_first_limit_point(path)


def test_deep_arch_limit_load_and_asymmetric_snap_through():
    """The deep hinged-clamped arch (40 elements) by arc length: the limit load within 1 % of DaDeppo and Schmidt's
    P R^2 / EI = 8.97 (measured 9.009; the mesh convergence is the slow test below) in the asymmetric mode (the crown
    far down and toward the hinge), the load falling after it, every path point an equilibrium, the arch in its
    plane."""
    from corojax import assembly

    for bad in (7, 0):
        with pytest.raises(ValueError, match="even number of elements"):
            scenes.deep_arch(bad)
    with pytest.raises(ValueError, match="opening"):
        scenes.deep_arch(4, opening=360.0)
    model, path, uv, k, peak = _deep_arch_path(40, steps=24)
    lam = np.asarray(path.load_factor)
    assert bool(np.all(np.asarray(path.converged)))
    print(f"\ndeep arch, 40 elements: limit load {peak:.4f}, crown (u, v) / R {np.round(uv[k], 4).tolist()} there")
    np.testing.assert_allclose(peak, scenes.DEEP_ARCH_LIMIT_LOAD, rtol=1e-2)
    # DaDeppo and Schmidt's curves peak with the crown about 1.19 R down and 0.61 R toward the hinge (read off a plot)
    assert -1.3 < uv[k, 1] < -1.0 and -0.7 < uv[k, 0] < -0.5, uv[k]
    assert lam.size - k >= 4 and np.all(np.diff(lam[k + 1:]) < 0)  # past the limit point the load falls
    assert float(np.abs(np.asarray(path.x[:, :, 2])).max()) < 1e-9
    f_ref = float(jnp.linalg.norm(assembly.external_force(model, model.q0, 1.0)))
    norms = _path_residual_norms(model, path)
    assert np.all(norms <= 1e-7 * f_ref * float(np.abs(lam).max())), norms


@pytest.mark.slow  # two more compiled paths (CI time)
def test_deep_arch_limit_load_converges_to_the_published_value():
    """Limit load with 20, 40, 80 elements: the error falls about 4x per halving (measured 9.121, 9.009, 8.980) and
    the Richardson extrapolation lands within 0.1 % of 8.97."""
    peaks = [_deep_arch_path(n, steps=steps)[-1] for n, steps in ((20, 21), (40, 22), (80, 25))]
    _assert_second_order_convergence_to(peaks, scenes.DEEP_ARCH_LIMIT_LOAD, "deep arch")


def test_sparse_and_dense_solvers_give_the_same_equilibrium():
    model = scenes.bend_45(8, load=600.0).build()
    dense = cj.solve_static(model, steps=3, linear_solver=cj.Dense())
    sparse = cj.solve_static(model, steps=3, linear_solver=cj.SparseDirect())
    np.testing.assert_allclose(np.asarray(sparse.x), np.asarray(dense.x), rtol=0, atol=1e-10 * 100.0)
    np.testing.assert_allclose(np.asarray(sparse.q), np.asarray(dense.q), rtol=0, atol=1e-10)
    assert np.asarray(sparse.iterations).tolist() == np.asarray(dense.iterations).tolist()


def test_line_search_option_reaches_the_same_equilibrium():
    model = scenes.bend_45(8, load=600.0).build()
    plain = cj.solve_static(model, steps=4)
    searched = cj.solve_static(model, steps=4, line_search_steps=4)
    np.testing.assert_allclose(np.asarray(searched.x), np.asarray(plain.x), atol=1e-8)
    np.testing.assert_array_equal(plain.substeps, [1, 1, 1, 1])  # no cut-back: one increment per level
    print(f"\nbend_45 iterations per step: full Newton {np.asarray(plain.iterations).tolist()}, "
          f"with the energy line search {np.asarray(searched.iterations).tolist()}")


@pytest.mark.parametrize(
    "make, cutbacks, substeps",
    [
        # P = 450 in one load step: the full increment fails, the half succeeds, and the second half (not grown
        # back directly after the cut-back) succeeds: 1 cut-back, 2 sub-steps (a second failure would be a cut-back)
        (lambda: scenes.bend_45(8, load=450.0), 1, 2),
        # one full turn of end moment on 10 elements: 1 and 1/2 fail, 1/4 converges; the next try stays at 1/4
        # (directly after a failure), the one after grows to 1/2, which fails again, and two more quarters land on
        # the level: 4 increments, 3 failed attempts (growing after every success retried the half twice: 4 failures)
        pytest.param(lambda: scenes.cantilever_end_moment(10, turns=1.0), 3, 4, marks=pytest.mark.slow),  # CI time
    ],
    ids=["bend_45", "end_moment_one_turn"],
)
def test_cut_back_counts_and_no_growth_directly_after_a_failure(make, cutbacks, substeps):
    model = make().build()
    res = cj.solve_static(model, steps=1)
    assert bool(res.success)
    np.testing.assert_array_equal(res.cutbacks, [cutbacks])
    np.testing.assert_array_equal(res.substeps, [substeps])
    # the increments that converged were equal: the same ones, asked for as equal steps, reach the same state
    equal = cj.solve_static(model, steps=substeps, max_cutbacks=0)
    np.testing.assert_allclose(np.asarray(res.x), np.asarray(equal.x), atol=1e-8)
    np.testing.assert_array_equal(equal.substeps, [1] * substeps)


@pytest.mark.slow  # CI time (2026-12-22): a clean CI run took 34 min; the end-to-end second-order test stays
def test_second_order_correction_term_and_its_safeguard():
    """The second derivative of the residual along an update (central differences of its forward-mode derivative)
    against central second differences of the residual itself, at a bent state of the 45-degree bend along a random
    update; and
    ``_Newton._second_order`` adds Chebyshev's term for a small update and drops it (returns the Newton step
    unchanged) where the term exceeds half the step (the full first step of P = 600 from the straight state)."""
    model = scenes.bend_45(8, load=600.0).build()
    curvature_of = eqx.filter_jit(statics._residual_curvature)
    residual_of = eqx.filter_jit(cj.assembly.residual)
    bent = cj.solve_static(model, steps=4)  # (the program of test_line_search_option_reaches_the_same_equilibrium)
    lam = jnp.asarray(0.5)
    du = 0.05 * jax.random.normal(jax.random.PRNGKey(3), (model.dofs.n_free,), model.dtype)

    def r(t):
        x, q = cj.assembly.apply_increment(model, bent.x, bent.q, t * du)
        return np.asarray(residual_of(model, x, q, lam))

    curvature = np.asarray(curvature_of(model, bent.x, bent.q, lam, du))
    h = 1e-3
    fd = (r(h) - 2.0 * r(0.0) + r(-h)) / h**2
    scale = np.max(np.abs(curvature))
    assert scale > 0.0
    np.testing.assert_allclose(curvature, fd, rtol=0, atol=1e-5 * scale)

    solver = cj.Dense()
    state = solver.init(model.dofs.pattern())
    lam = jnp.asarray(1.0)
    x0, q0 = model.x0, model.q0
    r0, values = eqx.filter_jit(cj.assembly.residual_and_tangent)(model, x0, q0, lam, cj.AutodiffTangent())
    newton = statics._Newton(cj.AutodiffTangent(), solver, 1e-8, 1e-6, 25, 0, True)
    second_order = eqx.filter_jit(newton._second_order)
    solve = eqx.filter_jit(solver.solve)
    step = solve(state, values, -r0)
    for du, kept in [(1e-3 * step, True), (step, False)]:
        d2 = solve(state, values, -0.5 * curvature_of(model, x0, q0, lam, du))
        ratio = float(statics._increment_norm(model, d2) / statics._increment_norm(model, du))
        assert (ratio <= statics._SECOND_ORDER_LIMIT) == kept, ratio
        out = np.asarray(second_order(model, state, values, x0, q0, lam, du))
        if kept:
            assert ratio > 1e-6  # the term is there (it scales with the step: 1e-3 of the full step's ratio)
            np.testing.assert_allclose(out, np.asarray(du + d2), rtol=1e-12, atol=0)
        else:
            np.testing.assert_array_equal(out, np.asarray(du))


def test_second_order_correction_cuts_the_load_steps_and_reaches_the_same_equilibrium():
    """``second_order=True``: the quarter-circle end moment on 100 elements in 2 equal load steps (plain Newton
    fails there: it needs 11, measured with benchmarks/compare_opensees.py), exact at the nodes; solved as a batch
    (vmap) of two sections whose moments roll them into the same circle."""
    n = 100
    sections = [cj.BeamSection.rectangle(E=E, nu=0.0, width=0.1, height=0.1) for E in (1.0e7, 3.0e7)]
    models = [scenes.cantilever_end_moment(n, turns=0.25, section=sec).build() for sec in sections]
    plain = cj.solve_static(models[0], steps=2, max_cutbacks=0, throw=False)
    assert not bool(plain.success)
    corrected = cj.batch.solve_static(cj.batch.stack(models), steps=2, max_cutbacks=0, second_order=True)
    exact = scenes.cantilever_end_moment_solution(n, 0.25)
    for k in range(2):
        item = cj.batch.item(corrected, k)
        assert bool(item.success)
        np.testing.assert_allclose(np.asarray(item.x), exact, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(item.substeps, [1, 1])
    print(f"\nend moment, 100 elements, 2 steps: iterations per step {np.asarray(corrected.iterations).tolist()}")


def test_self_weight_cantilever_and_point_mass():
    """Gravity on the beams (half of each element at each end node) and on point masses, scaled by the load
    factor: tip deflection q L^4 / 8EI + W L^3 / 3EI in the linear regime (the lumped weights converge as h^2)."""
    sec = cj.BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.02, height=0.01, density=7800.0)
    sc = cj.Scene()
    ids = sc.add_beam_line([0, 0, 0], [1.0, 0, 0], n=16, section=sec, up=(0, 1, 0))
    sc.fix(ids[0])
    sc.add_mass(ids[-1], 0.5)
    sc.add_gravity((0.0, -9.81, 0.0))
    model = sc.build()
    res = cj.solve_static(model, steps=1)
    EI = float(sec.E * sec.Iz)
    q = float(sec.density * sec.A) * 9.81
    exact = -(q / (8 * EI) + 0.5 * 9.81 / (3 * EI))
    tip = float(res.x[-1, 1])
    print(f"\nself weight + tip mass: tip {tip:.6e} vs beam theory {exact:.6e}")
    assert abs(tip / exact - 1) < 2e-3
    with pytest.raises(ValueError, match="mass at node"):
        sc.add_mass(ids[-1], -1.0)
    with pytest.raises(ValueError, match="symmetric"):
        sc.add_mass(ids[-1], 1.0, inertia=[[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
