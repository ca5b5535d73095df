"""Numerical extremes that are legal input: many turns, local rotations near pi, slenderness, unit scales, stiffness
jumps, tiny loads, extreme time steps. Each test is named for its extreme and prints the measured outcome.

Most statics cases share one topology (a 4-element cantilever), so they reuse one compiled program. 100,000
elements: `test_one_hundred_thousand_elements` (slow: ~3 min here) and benchmarks/statics_scaling.py."""

import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import scenes


def _cantilever(E=1e7, L=1.0, h=0.1, P=None, n=4, Es=None):
    """Clamped at x = 0, tip force -P along z; square section h x h (EIy = E h^4 / 12 bends along z)."""
    sc = cj.Scene()
    nodes = [sc.add_node([L * k / n, 0.0, 0.0]) for k in range(n + 1)]
    for k in range(n):
        Ek = E if Es is None else Es[k]
        sc.add_beam(nodes[k], nodes[k + 1], cj.BeamSection.rectangle(E=Ek, nu=0.3, width=h, height=h))
    sc.fix(nodes[0])
    sc.add_load(nodes[-1], force=(0.0, 0.0, -P))
    return sc.build()


def _tip_deflection(model):
    res = cj.solve_static(model, steps=1)
    assert bool(jnp.all(jnp.isfinite(res.x)))
    return float(model.x0[-1, 2] - res.x[-1, 2]), res


def test_end_moment_five_full_turns():
    """25 elements (0.4 pi per element at 5 turns; with 10 elements each would subtend pi and the polygon folds
    onto a diameter: measured singular tangent at load factor 0.9992)."""
    turns, n = 5.0, 25
    model = scenes.cantilever_end_moment(n, turns=turns).build()
    res = cj.solve_static(model, steps=40, max_iterations=40)
    err = np.max(np.abs(np.asarray(res.x) - scenes.cantilever_end_moment_solution(n, turns, 1.0)))
    print(f"\n5 turns, 40 steps: max node error {err:.2e} L, iterations per step max {int(np.max(res.iterations))}")
    assert err < 1e-8
    # the end node frame has turned 5 times: its quaternion is back to +-identity
    assert abs(abs(float(res.q[-1, 0])) - 1.0) < 1e-8


@pytest.mark.parametrize(
    "turns, up, frame_hint",
    [
        (0.45, (0.0, 0.0, 1.0), "average_y"),
        (0.99, (0.0, 1.0, 0.0), "average_y"),
        pytest.param(0.95, (0.0, 0.0, 1.0), "average_y", marks=pytest.mark.xfail(
            strict=True, raises=cj.SolverError,
            reason="measured: Newton fails at load factor 0.526, where the end nodes are exactly pi apart: the "
                   "floating frame's torsion hint, the sum of the two nodes' y axes (as in Chrono), vanishes when "
                   "they turn pi apart about an axis normal to y (here the elements' z); the same roll-up about "
                   "their y axis reaches 0.99 turns (the case above), and so does frame_hint='transported_y'")),
        (0.99, (0.0, 0.0, 1.0), "transported_y"),
    ],
)
def test_element_local_rotations_near_pi(turns, up, frame_hint):
    """One element rolled into a fraction ``turns`` of a circle: its end nodes turn by 2 pi turns relative to each
    other, each end by pi turns from the chord (0.99 turns: 0.99 pi, rolled about the elements' y axis; about its z
    axis only with the transported torsion hint)."""
    model = scenes.cantilever_end_moment(1, turns=turns, up=up).build(frame_hint=frame_hint)
    res = cj.solve_static(model, steps=8, max_iterations=40)
    err = np.max(np.abs(np.asarray(res.x) - scenes.cantilever_end_moment_solution(1, turns, 1.0)))
    print(f"\n1 element, up {up}, {frame_hint}, {2 * turns:g} pi between its end nodes: node error {err:.2e} L, "
          f"iterations {np.asarray(res.iterations).tolist()}")
    assert err < 1e-8


def test_bad_frame_hint_raises():
    with pytest.raises(ValueError, match="frame_hint must be one of 'average_y', 'transported_y'"):
        scenes.cantilever_tip_load(n=2).build(frame_hint="chord")


@pytest.mark.parametrize("slenderness", [1.0, 1e2, 1e3, 1e5])
def test_slenderness_L_over_h(slenderness):
    """Linear tip load on L/h from 1 to 1e5: cubic Hermite beams are exact at the nodes (Euler-Bernoulli)."""
    L, E = 1.0, 1e7
    h = L / slenderness
    EI = E * h**4 / 12
    P = 1e-5 * 3 * EI / L**2  # tip deflection 1e-5 L: the geometric nonlinearity is 1e-10 relative
    u, res = _tip_deflection(_cantilever(E=E, L=L, h=h, P=P))
    rel = abs(u / (P * L**3 / (3 * EI)) - 1)
    print(f"\nL/h = {slenderness:.0e}: tip deflection relative error {rel:.1e}, iterations {int(res.iterations[0])}")
    assert rel < 1e-6


def test_scale_invariance_E_1e_minus3_to_1e12_lengths_1e_minus6_to_1e4():
    """The nondimensional answer u/L at P L^2 / EI = 1 (large deflection) is the same for every unit system."""
    answers = {}
    for E in (1e-3, 1.0, 1e12):
        for L in (1e-6, 1.0, 1e4):
            h = 0.05 * L
            P = 1.0 * E * h**4 / 12 / L**2
            u, res = _tip_deflection(_cantilever(E=E, L=L, h=h, P=P))
            answers[(E, L)] = u / L
    values = np.array(list(answers.values()))
    spread = float(np.max(values) / np.min(values) - 1)
    print(f"\nu/L = {values[0]:.12f} at P L^2/EI = 1 for E in 1e-3..1e12, L in 1e-6..1e4: spread {spread:.1e}")
    assert 0.25 < values[0] < 0.35  # large deflection, below the linear 1/3
    assert spread < 1e-9


def test_stiffness_ratio_1e8_between_neighbouring_elements():
    """Alternating E and 1e8 E: the linear tip deflection is P sum_k int (L - s)^2 / EI_k ds (exact at nodes)."""
    L, h, n = 1.0, 0.1, 4
    Es = [1e4, 1e12, 1e4, 1e12]
    I = h**4 / 12
    P = 1e-6 * 3 * Es[0] * I / L**2
    u, res = _tip_deflection(_cantilever(L=L, h=h, P=P, Es=Es))
    edges = np.linspace(0.0, L, n + 1)
    exact = sum(P * ((L - a) ** 3 - (L - b) ** 3) / 3 / (Ek * I) for a, b, Ek in zip(edges[:-1], edges[1:], Es))
    rel = abs(u / exact - 1)
    print(f"\nstiffness ratio 1e8: tip deflection relative error {rel:.1e}, iterations {int(res.iterations[0])}")
    assert rel < 1e-6


@pytest.mark.parametrize("P", [1e-12, 1e-20])
def test_tiny_loads_converge_without_spurious_failure(P):
    """|f| = 1e-12 on a stiff cantilever: the relative residual test decides, not an absolute floor."""
    E, L, h = 2e11, 1.0, 0.1
    EI = E * h**4 / 12
    u, res = _tip_deflection(_cantilever(E=E, L=L, h=h, P=P))
    rel = abs(u / (P * L**3 / (3 * EI)) - 1)
    print(f"\nload {P:.0e}: success {bool(res.success)}, tip deflection relative error {rel:.1e}")
    assert rel < 1e-6


def test_one_element_cantilever():
    u, res = _tip_deflection(_cantilever(E=1e7, L=2.0, h=0.2, P=1e-2, n=1))
    EI = 1e7 * 0.2**4 / 12
    np.testing.assert_allclose(u, 1e-2 * 8.0 / (3 * EI), rtol=1e-6)


@pytest.mark.slow
def test_one_hundred_thousand_elements():
    """10,000 clamped 10-element cantilevers side by side (100,000 elements, 600,000 free dofs, sparse direct
    solver), each with a tip load in the linear range: every tip equals a lone cantilever's to round-off and
    P L^3 / 3EI to the geometric nonlinearity. (One chain of 100,000 elements in bending is beyond float64: the
    condition number of `scenes.cantilever_tip_load(n)`'s tangent grows as n^4, measured 6.6e9 at 200 and 1.05e11
    at 400 elements; 2026-12-14: 10,000 elements end with the singular-tangent status, 100,000 with the singular
    check off with Newton's failure status, never success.)"""
    sec = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.05, height=0.05)
    EI = float(sec.E * sec.Iz)
    P = 1e-3 * 3.0 * EI  # tip deflection 1e-3 of the length

    def comb(teeth):
        sc, tips = cj.Scene(), []
        for k in range(teeth):
            ids = sc.add_beam_line([0.0, 0.2 * k, 0.0], [1.0, 0.2 * k, 0.0], n=10, section=sec)
            sc.fix(ids[0])
            sc.add_load(ids[-1], force=(0.0, 0.0, -P))
            tips.append(ids[-1])
        return sc.build(), np.array(tips)

    model, tips = comb(10_000)
    assert model.beams.nodes.array.shape[0] == 100_000
    res = cj.solve_static(model, steps=1, tangent=cj.CRFTangent())
    u = -np.asarray(res.x[tips, 2])
    lone = -float(cj.solve_static(comb(1)[0], steps=1, tangent=cj.CRFTangent()).x[-1, 2])
    print(f"\n100,000 elements: {int(res.iterations[0])} iterations, tip spread {np.ptp(u) / u.mean():.1e}, "
          f"vs one cantilever {abs(u.mean() / lone - 1):.1e}, vs PL^3/3EI {abs(u.mean() / (P / (3 * EI)) - 1):.1e}")
    np.testing.assert_allclose(u, lone, rtol=1e-10)
    np.testing.assert_allclose(u.mean(), P / (3 * EI), rtol=1e-5)


# ------------------------------------------------------------------ HHT time steps


def _vibrating_cantilever():
    """A cantilever released from a static tip deflection of 1e-3 L (4 elements, lumped mass)."""
    return scenes.cantilever_free_vibration(4).build()


@pytest.mark.parametrize("periods_per_step", [1e-6, 5.0])
def test_hht_very_small_and_very_large_time_steps(periods_per_step):
    """alpha = -0.3: a step of 5 fundamental periods (far beyond every mode) stays bounded and damps; a step of
    1e-6 periods converges (no spurious failure from absolute tolerances) and conserves energy."""
    model = _vibrating_cantilever()
    sec = model.beams.section
    omega = scenes.CANTILEVER_BETA_L[0] ** 2 * np.sqrt(float(sec.E[0] * sec.Iz[0] / (sec.density[0] * sec.A[0])))
    period = 2 * np.pi / omega
    dt = periods_per_step * period
    traj = cj.simulate(model, t_end=10 * dt, dt=dt, integrator=cj.HHT(alpha=-0.3), mass=cj.LumpedMass())
    e = np.asarray(traj.energy)
    drift = float(np.max(np.abs(e - e[0])) / abs(e[0]))
    print(f"\nHHT alpha -0.3, dt = {periods_per_step:g} periods: energy {e[0]:.3e} -> {e[-1]:.3e} "
          f"(max relative change {drift:.1e}), iterations per step {np.asarray(traj.iterations[1:]).tolist()}")
    assert bool(traj.success) and np.all(np.isfinite(e))
    assert np.all(e <= e[0] * (1 + 1e-9))  # never gains energy
    if periods_per_step < 1:
        assert drift < 1e-6
    else:
        assert e[-1] < 0.5 * e[0]  # high-frequency (here: everything) numerically damped, no blow-up
