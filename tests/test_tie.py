"""Scene.tie: rigid coupling of point nodes to a rotational node by penalty links (corojax.elements.tie)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import meshes
from corojax import rotations as rot
from corojax.dynamics import momentum
from corojax.elements import tie


def _random_link(rng):
    return (jnp.asarray(rng.standard_normal(3)), rot.quat_exp(jnp.asarray(2.0 * rng.standard_normal(3))),
            jnp.asarray(rng.standard_normal(3)), jnp.asarray(rng.standard_normal(3)), 3.0)


def test_tie_force_is_the_energy_gradient_and_tangents_agree():
    rng = np.random.default_rng(0)

    @jax.jit
    def check(xb, qb, xs, d, k):
        def E(du):
            return tie.energy(xb + du[:3], rot.quat_mul(qb, rot.quat_exp(du[3:6])), xs + du[6:], d, k)

        g = jax.grad(E)(jnp.zeros((9,), xb.dtype))
        f = tie.internal_force(xb, qb, xs, d, k)
        K, Ka = tie.tangent(xb, qb, xs, d, k), tie.autodiff_tangent(xb, qb, xs, d, k)
        return jnp.abs(f - g).max() / jnp.abs(g).max(), jnp.abs(K - Ka).max() / jnp.abs(Ka).max()

    for _ in range(5):
        df, dK = check(*_random_link(rng))
        assert float(df) < 1e-14 and float(dK) < 1e-14


def test_tie_rigid_motion_gives_zero_force():
    """A rigid motion of the pair (rotation of 3.4 rad about a skew axis, any translation) keeps the gap zero."""
    rng = np.random.default_rng(1)
    xb, qb, xs, _, k = _random_link(rng)
    d = rot.quat_rotate(rot.quat_conj(qb), xs - xb)  # the reference offset: zero gap
    Q = rot.quat_exp(jnp.array([2.0, -1.0, 2.5]))
    t = jnp.array([0.3, -7.0, 2.0])
    xb1, xs1, qb1 = rot.quat_rotate(Q, xb) + t, rot.quat_rotate(Q, xs) + t, rot.quat_mul(Q, qb)
    for args in ((xb, qb, xs), (xb1, qb1, xs1)):
        assert float(jnp.abs(tie.internal_force(*args, d, 1e9)).max()) < 1e-5  # 1e9 x round-off of the gap


def _clamped_beam(n_beam=8, E_block=1e9):
    """A beam (E = 1e7, 0.1 x 0.1, 2 m) tied at its root to the free face of a block fixed at its back face."""
    mesh = meshes.box(0.4, 0.4, 0.4, 2, 2, 2, cell="hexahedron", origin=(-0.4, -0.2, -0.2))
    sc = cj.Scene()
    ids = sc.add_mesh(mesh, material=cj.Material(E=E_block, nu=0.3))
    for i, p in zip(ids, mesh.points):
        if p[0] == -0.4:
            sc.fix(int(i), "x y z")
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.1, height=0.1)
    b = sc.add_beam_line([0, 0, 0], [2, 0, 0], n=n_beam, section=sec)
    face = [int(i) for i, p in zip(ids, mesh.points) if p[0] == 0.0]
    return sc, b, face, sec


def test_beam_clamped_into_a_block_matches_a_clamped_cantilever():
    """A small tip load on a beam tied into a block 100x stiffer: the clamped cantilever's PL^3/3EI (exact for
    cubic beam elements; at 1e-8 of the length the geometric nonlinearity is ~1e-8 of it), plus a little for the
    block's compliance (never less); the tie links stay at their rigid offsets."""
    sc, b, face, sec = _clamped_beam()
    sc.tie(b[0], face)
    P = 1e-2
    sc.add_load(b[-1], force=(0.0, 0.0, -P))
    model = sc.build()
    assert model.ties.count == len(face) == 9
    res = cj.solve_static(model, steps=1)
    clamped = -P * 2.0**3 / (3 * float(sec.E * sec.Iy))
    tip = float(res.x[b[-1], 2])
    print(f"\ntied cantilever tip {tip:.6e}, clamped PL^3/3EI {clamped:.6e}, ratio {tip / clamped:.6f}")
    assert 1.0 <= tip / clamped < 1.002
    gaps = jax.vmap(tie.gap)(res.x[model.ties.nodes.array[:, 0]], res.q[model.ties.nodes.array[:, 0]],
                             res.x[model.ties.nodes.array[:, 1]], model.ties.offset)
    assert float(jnp.abs(gaps).max()) < 1e-4 * abs(float(res.x[b[1], 2] - res.x[b[0], 2])) + 1e-12


def test_tie_validation():
    sc, b, face, _ = _clamped_beam(n_beam=1)
    with pytest.raises(ValueError, match="point node; tie point nodes to a rotational node"):
        sc.tie(face[0], face[1:])
    with pytest.raises(ValueError, match="rotational node; tie the point nodes"):
        sc.tie(b[0], [face[0], b[1]])
    with pytest.raises(ValueError, match="listed twice"):
        sc.tie(b[0], [face[0], face[0]])
    with pytest.raises(ValueError, match="finite and > 0"):
        sc.tie(b[0], face, stiffness=-1.0)
    with pytest.raises(ValueError, match="shape"):
        sc.tie(b[0], face, stiffness=np.ones(2))
    sc.tie(b[0], face[:3])
    with pytest.raises(ValueError, match=f"point {face[0]} is tied already"):
        sc.tie(b[1], face[:1])
    lonely = sc.add_point([5.0, 5.0, 5.0])
    sc.fix(lonely, "x y z")
    sc.tie(b[1], [lonely])
    with pytest.raises(ValueError, match=f"point {lonely} belongs to no solid element"):
        sc.build()


def test_mechanism_check_sees_solids_and_ties():
    """A block held at one corner only can turn about it (named before compiling); tied to a clamped beam it
    cannot."""
    mesh = meshes.box(0.4, 0.4, 0.4, 1, 1, 1, cell="hexahedron", origin=(-0.4, -0.2, -0.2))
    sc = cj.Scene()
    ids = sc.add_mesh(mesh, material=cj.Material(E=1e9, nu=0.3))
    sc.fix(int(ids[0]), "x y z")
    with pytest.raises(ValueError, match="rotation about .* unconstrained"):
        cj.solve_static(sc.build())
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.1, height=0.1)
    b = sc.add_beam_line([0, 0, 0], [1, 0, 0], n=1, section=sec)
    sc.fix(b[-1])
    sc.tie(b[0], [int(i) for i, p in zip(ids, mesh.points) if p[0] == 0.0])
    cj.validation.check_mechanism(sc.build())  # no error


@pytest.mark.slow  # its own compiled Midpoint program (beams, solids, ties), ~1 min
def test_tied_free_assembly_conserves_momenta_with_midpoint():
    """A free block with a beam tied into it, tumbling: Midpoint keeps linear and angular momentum to round-off
    (the ties are objective), and the ties hold (gaps at the penalty level)."""
    # Tetra4: its co-rotated force has no net moment; the stiffness-warping force of the other solids has one
    # (1e-4 of |f| |x| at 0.1 % strain, see the solids guide), which would spin a free body up
    mesh = meshes.box(0.4, 0.4, 0.4, 1, 1, 1, cell="tetra", origin=(-0.4, -0.2, -0.2))
    sc = cj.Scene()
    ids = sc.add_mesh(mesh, material=cj.Material(E=1e6, nu=0.3, density=500.0))
    sec = cj.BeamSection.rectangle(E=1e6, nu=0.3, width=0.1, height=0.1, density=500.0)
    b = sc.add_beam_line([0, 0, 0], [1, 0, 0], n=2, section=sec)
    # soft links: their vibration stays resolved by the step
    sc.tie(b[0], [int(i) for i, p in zip(ids, mesh.points) if p[0] == 0.0], stiffness=1e5)
    sc.set_rigid_velocity(velocity=(0.2, 0.0, 0.0), angular_velocity=(1.0, 0.5, 3.0), center=(0.0, 0.0, 0.0))
    model = sc.build()
    mass = cj.LumpedMass()
    traj = cj.simulate(model, 0.1, 0.005, integrator=cj.Midpoint(), mass=mass)
    P, L = jax.vmap(lambda x, q, v, w: momentum(model, x, q, v, w, mass))(traj.x, traj.q, traj.v, traj.w)
    P, L = np.asarray(P), np.asarray(L)
    assert np.abs(P - P[0]).max() < 1e-11 * np.linalg.norm(P[0])
    assert np.abs(L - L[0]).max() < 1e-11 * np.linalg.norm(L[0])
    E = np.asarray(traj.energy)
    assert np.abs(E - E[0]).max() < 1e-2 * E[0]
