"""Follower loads (``Scene.add_follower_load``): forces and moments that turn with their nodes.

References: ``jax.jacfwd`` of the residual (the load stiffness), the elastica of a cantilever under a transverse
follower tip force (an initial value problem integrated here with RK4), the closed-form roll-up of a cantilever
under an end moment (a planar follower moment equals the dead one), and the dead load at rest.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import BeamSection, Scene, assembly, scenes
from test_beam_benchmarks import _angles_from_the_tip, _simpson  # noqa: E402  (the elastica shared with the dead load)


def _cantilever(n: int, section: BeamSection, length: float = 1.0) -> tuple[Scene, list[int]]:
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [length, 0.0, 0.0], n=n, section=section, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    return sc, ids


def _dense(model, values) -> np.ndarray:
    return np.asarray(cj.linalg.to_dense(model.dofs.pattern(), jnp.asarray(values)))


def test_follower_load_stiffness_matches_jacfwd_of_the_residual():
    """At a bent, twisted state (follower forces on two nodes, a follower moment, a dead load besides) the assembled
    tangent equals ``jax.jacfwd`` of the residual to round-off; the follower part is a sizeable, non-symmetric
    share of it."""
    sec = BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.1)
    sc, ids = _cantilever(4, sec)
    sc.add_follower_load(ids[-1], force=(30.0, -50.0, -200.0), moment=(5.0, -20.0, 7.0))
    sc.add_follower_load(ids[2], force=(10.0, 40.0, 0.0))
    sc.add_follower_load(ids[2], force=(0.0, 0.0, 5.0))  # summed with the one above
    sc.add_load(ids[3], force=(0.0, 20.0, 0.0), moment=(3.0, 0.0, 0.0))
    # linear beam kinematics: the loads are the same as with co-rotated beams, and jacfwd of the linear beams
    # compiles in a fraction of the time (the CR beam tangents are checked against jacfwd in test_beam.py)
    model = sc.build(kinematics="linear")
    assert model.followers.nodes.array.tolist() == [2, 4]
    # a bent and twisted state: rotations of up to ~0.5 rad per node, displacements of ~0.1 L
    du = jax.random.uniform(jax.random.PRNGKey(0), (model.dofs.n_free,), minval=-1.0, maxval=1.0)
    du = du * jnp.tile(jnp.asarray([0.1, 0.1, 0.1, 0.5, 0.5, 0.5]), model.dofs.n_free // 6)
    x, q = assembly.apply_increment(model, model.x0, model.q0, du)
    lam = jnp.asarray(0.7)

    def residual(du):
        return assembly.residual(model, *assembly.apply_increment(model, x, q, du), lam)

    def external(du):
        xx, qq = assembly.apply_increment(model, x, q, du)
        return assembly.external_force(model, qq, lam)[model.dofs.free.array]

    @jax.jit
    def matrices():
        zero = jnp.zeros((model.dofs.n_free,))
        values = assembly.tangent_values(model, x, q, lam, cj.ExactTangent())
        return jax.jacfwd(residual)(zero), values, jax.jacfwd(external)(zero)

    J, values, J_ext = (np.asarray(a) for a in matrices())
    K = _dense(model, values)
    atol = 1e-12 * np.abs(J).max()
    np.testing.assert_allclose(K, J, rtol=0, atol=atol)
    assert np.abs(J_ext).max() > 1e6 * atol  # the load stiffness is far above the comparison's tolerance
    assert np.abs(J_ext - J_ext.T).max() > 0.5 * np.abs(J_ext).max()  # follower loads are not conservative


def _follower_elastica(k: float, steps: int = 20000) -> tuple[float, float, float]:
    """Inextensible cantilever (length 1) under a tip force ``P`` that stays normal to the tip, ``k = P L^2 / EI``:
    ``(x_tip, w_tip, theta_tip)`` (w along the force's rest direction, theta the tip rotation).

    With theta(s) the tangent angle and ``phi = theta - theta_tip``, the moment balance is ``phi'' = -k cos(phi)``
    with ``phi(1) = phi'(1) = 0`` (no moment at the tip): an initial value problem from the tip, integrated by RK4
    toward the root (:func:`test_beam_benchmarks._angles_from_the_tip`), where ``phi(0) = -theta_tip``; then
    ``(x, w) = int (cos theta, sin theta) ds`` (Simpson)."""
    phi = _angles_from_the_tip(k, 0.0, steps)
    theta_tip = -phi[0]
    theta = phi + theta_tip
    return _simpson(np.cos(theta)), _simpson(np.sin(theta)), float(theta_tip)


def test_cantilever_under_a_follower_tip_force_converges_to_the_elastica():
    """P L^2 / EI = 3 normal to the tip (it turns by 80 degrees): the tip position converges at second order in the
    mesh (measured error 1.6e-3 and 4.1e-4 of L with 10 and 20 elements) to the elastica, and the tip rotation to its
    angle. A large axial stiffness (A x 1000) makes the beam inextensible as the elastica is."""
    rect = BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.1)
    sec = BeamSection(E=rect.E, G=rect.G, A=1e3 * rect.A, Iy=rect.Iy, Iz=rect.Iz, J=rect.J)
    k = 3.0
    P = k * float(sec.E * sec.Iz)
    x_ref, w_ref, theta_ref = _follower_elastica(k)
    errors = []
    for n in (10, 20):
        sc, ids = _cantilever(n, sec)
        sc.add_follower_load(ids[-1], force=(0.0, 0.0, -P))
        res = cj.solve_static(sc.build(), steps=6)
        assert bool(res.success)
        tip = np.asarray(res.x)[-1]
        q_tip = np.asarray(res.q)[-1]
        angle = 2.0 * np.arctan2(np.linalg.norm(q_tip[1:]), q_tip[0])
        print(f"\nfollower tip force, {n} elements: tip {tip.round(6).tolist()}, rotation {angle:.6f}; elastica "
              f"({x_ref:.6f}, 0, {-w_ref:.6f}), {theta_ref:.6f}")
        errors.append(np.hypot(tip[0] - x_ref, -tip[2] - w_ref))
        assert abs(tip[1]) < 1e-12
        np.testing.assert_allclose(angle, theta_ref, atol=2e-3)
        np.testing.assert_allclose(q_tip[2] / np.linalg.norm(q_tip[1:]), 1.0, atol=1e-12)  # about +y (x to -z)
    assert errors[1] < 6e-4 and 3.0 < errors[0] / errors[1] < 5.0, errors


def test_planar_follower_end_moment_rolls_up_like_the_dead_one():
    """A moment about the bending axis turns with the node about that same axis: the follower end moment gives the
    closed-form roll-up of ``scenes.cantilever_end_moment`` (half a turn, 10 elements) at the nodes."""
    dead = scenes.cantilever_end_moment(10, turns=0.5)
    (node, _, moment), = dead._loads
    sc = scenes.cantilever_end_moment(10, turns=0.5)
    sc._loads.clear()
    sc.add_follower_load(node, moment=moment)
    res = cj.solve_static(sc.build(), steps=3)
    assert bool(res.success)
    np.testing.assert_allclose(np.asarray(res.x), scenes.cantilever_end_moment_solution(10, 0.5), atol=1e-9)


def test_follower_loads_at_rest_are_the_dead_loads_and_round_trip_through_scene_files(tmp_path):
    """At the rest state a follower load is the same nodal load as the dead one, also for a node whose rest frame is
    turned; scenes with follower loads keep them through ``to_toml`` / ``from_toml``; bad input is refused."""
    sec = BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.1)
    f, m = (1.0, -2.0, 3.0), (0.5, 0.25, -1.0)

    def scene(follower: bool) -> Scene:
        sc = Scene()
        half = np.sqrt(0.5)
        a = sc.add_node([0.0, 0.0, 0.0])
        b = sc.add_node([1.0, 0.0, 0.0], q=(half, 0.0, 0.0, half))  # turned 90 degrees about z
        sc.add_beam(a, b, section=sec, up=(0.0, 0.0, 1.0))
        sc.fix(a)
        (sc.add_follower_load if follower else sc.add_load)(b, force=f, moment=m)
        return sc

    models = [scene(follower).build() for follower in (True, False)]
    assert models[1].followers is None
    loads = [np.asarray(assembly.external_force(mo, mo.q0, 1.0)) for mo in models]
    np.testing.assert_allclose(loads[0], loads[1], atol=1e-15)
    path = tmp_path / "follower.toml"
    scene(True).to_toml(path)
    assert "[[follower_loads]]" in path.read_text()
    again = Scene.from_toml(path).build()
    np.testing.assert_allclose(np.asarray(again.followers.force), np.asarray(models[0].followers.force), atol=1e-15)
    np.testing.assert_allclose(np.asarray(again.followers.moment), np.asarray(models[0].followers.moment), atol=1e-15)

    sc = Scene()
    p = sc.add_point([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="point node"):
        sc.add_follower_load(p, force=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="follower force on node 1 must be finite"):
        scene(False).add_follower_load(1, force=(np.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="follower moment on node 1 must have shape"):
        scene(False).add_follower_load(1, moment=(1.0, 0.0))


def _swinging_cantilever():
    """3 beams, length 1, density 1000 (first period ~0.6 s), a follower tip force P L^2 / EI = 3 applied at t = 0."""
    sec = BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.1, density=1000.0)
    sc, ids = _cantilever(3, sec)
    sc.add_follower_load(ids[-1], force=(0.0, 0.0, -3.0 * float(sec.E * sec.Iz)))
    return sc.build()


def test_follower_load_work_balances_the_energy_in_hht():
    """HHT (alpha = 0, lumped mass) over half a period of the motion the suddenly applied follower force starts:
    kinetic plus strain energy equals the work the turning force did (bookkept from the same loads) to 1e-3 of that
    work at dt = 5 ms, and the imbalance falls 4x when dt halves (measured 4.3e-4 and 1.1e-4 of the work, 415): the dynamics see
    the follower load as the bookkeeping does."""
    model = _swinging_cantilever()
    drift = []
    for dt in (0.005, 0.0025):
        tr = cj.simulate(model, 0.3, dt, integrator=cj.HHT(alpha=0.0), mass=cj.LumpedMass(), save_every=round(0.005 / dt))
        energy = np.asarray(tr.energy)
        work = -float(np.asarray(tr.energies["external"]).min())
        drift.append(np.abs(energy - energy[0]).max() / work)
        assert work > 100.0  # the force did work: the tip swung down and turned
    print(f"\nfollower load, HHT energy imbalance / work: {np.round(drift, 6).tolist()}")
    assert drift[0] < 1e-3 and 3.0 < drift[0] / drift[1] < 5.0, drift


@pytest.mark.slow  # the Midpoint program of this scene compiles in ~45 s (CI time)
def test_midpoint_follows_the_follower_load_like_hht():
    """The Midpoint integrator (its own node rows) on the same motion: tip within 1e-3 of HHT's at dt = 5 ms (the HHT
    tip moves 1.7e-3 when its step halves; measured 4.2e-4 between the two) and its energy balance as tight."""
    model = _swinging_cantilever()
    tips, drift = [], []
    for integrator in (cj.HHT(alpha=0.0), cj.Midpoint()):
        tr = cj.simulate(model, 0.3, 0.005, integrator=integrator, mass=cj.LumpedMass())
        tips.append(np.asarray(tr.x)[:, -1])
        energy = np.asarray(tr.energy)
        drift.append(np.abs(energy - energy[0]).max() / -float(np.asarray(tr.energies["external"]).min()))
    assert np.abs(tips[0] - tips[1]).max() < 1e-3
    assert drift[1] < 1e-3, drift


@pytest.mark.slow  # a jit(grad) of a solve of its own (CI time)
def test_gradient_with_respect_to_a_follower_force_matches_central_differences():
    """d(tip z)/dP of the follower-tip-force cantilever (10 elements, P L^2 / EI = 3) by the implicit derivatives
    against central differences (measured 3e-7 apart)."""
    sec = BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.1)

    def tip_z(P):
        sc, ids = _cantilever(10, sec)
        sc.add_follower_load(ids[-1], force=(0.0, 0.0, -P))
        return cj.solve_static(sc.build(), steps=6).x[-1, 2]

    P0 = 3.0 * float(sec.E * sec.Iz)
    grad = float(jax.jit(jax.grad(tip_z))(P0))
    f = jax.jit(tip_z)
    h = 1e-3 * P0
    central = float((f(P0 + h) - f(P0 - h)) / (2.0 * h))
    np.testing.assert_allclose(grad, central, rtol=1e-5)


def _beck_flutter_load(n: int, bisections: int = 14) -> tuple[float, np.ndarray, np.ndarray]:
    """``scenes.beck_column(n)``: the load factor ``P L^2 / EI`` where ``M^-1 K`` at the loaded equilibrium (consistent
    mass, ExactTangent with the follower load stiffness) first has a complex pair, bisected in [15, 25]; and the
    eigenvalues (omega^2, sorted by size) at 0 and at 10."""
    import equinox as eqx
    from corojax.dynamics import mass_matrix_values

    model = scenes.beck_column(n).build()

    @jax.jit
    def matrices(factor):
        m = eqx.tree_at(lambda m: m.followers.force, model, factor * model.followers.force)
        res = cj.solve_static(m, steps=1, throw=False)
        K = assembly.tangent_values(m, res.x, res.q, jnp.asarray(1.0), cj.ExactTangent())
        return K, mass_matrix_values(m, cj.ConsistentMass(), res.x, res.q), res.success

    def omega2(factor):
        K, M, ok = matrices(jnp.asarray(factor))
        assert bool(ok)
        w = np.linalg.eigvals(np.linalg.solve(_dense(model, M), _dense(model, K)))
        return w[np.argsort(np.abs(w))]

    def flutters(factor):
        w = omega2(factor)
        return bool(np.any(np.abs(w.imag) > 1e-6 * np.abs(w)))

    lo, hi = 15.0, 25.0
    assert not flutters(lo) and flutters(hi)
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if flutters(mid) else (mid, hi)
    return 0.5 * (lo + hi), omega2(0.0), omega2(10.0)


def test_beck_column_flutters_at_the_published_load():
    """Beck's column (20 elements): no static buckling past Euler's pi^2 / 4 (at P L^2 / EI = 10 every omega^2 is
    real and positive, the lowest risen from its unloaded value), and flutter, the first two bending frequencies
    merging into a complex pair, within 1 % of Beck's 20.05 (measured 20.135; the mesh convergence is the slow test
    below)."""
    load, unloaded, loaded = _beck_flutter_load(20)
    print(f"\nBeck's column, 20 elements: flutter at P L^2 / EI = {load:.4f}")
    np.testing.assert_allclose(load, scenes.BECK_FLUTTER_LOAD, rtol=1e-2)
    assert np.all(np.abs(loaded.imag) == 0.0) and np.all(loaded.real > 0.0)
    assert loaded.real[0] > 1.5 * unloaded.real[0]


@pytest.mark.slow  # two more compiled programs (CI time)
def test_beck_column_flutter_load_converges_to_the_published_value():
    """Flutter load with 10, 20, 40 elements: the error falls about 4x per halving (measured 20.386, 20.135, 20.072)
    and the Richardson extrapolation lands within 0.1 % of 20.05 (20.051)."""
    loads = [_beck_flutter_load(n, bisections=16)[0] for n in (10, 20, 40)]
    ratio = (loads[0] - loads[1]) / (loads[1] - loads[2])
    extrapolated = loads[2] + (loads[2] - loads[1]) / 3.0
    print(f"\nBeck's column flutter loads {np.round(loads, 4).tolist()}, ratio {ratio:.2f}, extrapolated {extrapolated:.4f}")
    assert loads[0] > loads[1] > loads[2] and 3.0 < ratio < 5.0
    np.testing.assert_allclose(extrapolated, scenes.BECK_FLUTTER_LOAD, rtol=1e-3)
