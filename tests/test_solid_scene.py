"""Solids through the Scene API: point nodes, validation, patch tests by solve_static, Chrono's Tetra4 demo,
Newton on a twisted block, a cantilever against beam theory, a large rotation, VTK output."""

import jax
import jax.numpy as jnp
import meshio
import numpy as np
import pytest

import _solid_checks as checks
import corojax as cj
from corojax import meshes
from corojax.elements.hexa import Hexa8, Hexa20
from corojax.elements.tetra import Tetra4, Tetra10
from test_hexa import hexa_patch
from test_tetra import tetra_patch

ELEMENTS = [Tetra4, Tetra10, Hexa8, Hexa20]
CELLS = {Tetra4: "tetra", Tetra10: "tetra10", Hexa8: "hexahedron", Hexa20: "hexahedron20"}
ids = [c.__name__ for c in ELEMENTS]
MAT = cj.Material(E=1.0e3, nu=0.3)


# ----------------------------------------------------------------------------------------------------------------
# building


def test_point_nodes_supports_loads_and_validation():
    sc = cj.Scene()
    X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    p = sc.add_points(X)
    assert sc.is_point(p[0]) and sc.n_solids() == 0
    with pytest.raises(ValueError, match="rotation"):
        sc.fix(p[0], "x rx")
    with pytest.raises(ValueError, match="moment"):
        sc.add_load(p[1], moment=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="point nodes"):
        sc.add_tetra4([p[0], p[1], p[2], sc.add_node([2.0, 0, 0])], material=MAT)
    with pytest.raises(ValueError, match="twice"):
        sc.add_tetra4([p[0], p[1], p[2], p[2]], material=MAT)
    with pytest.raises(ValueError, match="rotational nodes"):
        sc.add_beam(p[0], p[1], section=cj.BeamSection.rectangle(E=1.0, nu=0.3, width=0.1, height=0.1))
    assert sc.add_tetra4(p, material=MAT) == 0
    sc.fix(p[0], "all")  # x y z on a point node
    sc.fix(p[1], "y z")
    sc.fix(p[2], "z")
    sc.fix(4)  # the rotational node added above, not connected
    model = sc.build()
    assert model.beams is None and [g.name for g in model.solids] == ["Tetra4"]
    assert model.dofs.n_free == 12 - 6  # 3 dofs per point node, rotation slots never free
    assert bool(np.all(model.dofs.point.array[:4])) and not model.dofs.point.array[4]

    def scene(X=X, **material):
        s = cj.Scene()
        s.add_tetra4(s.add_points(X), material=cj.Material(**{"E": 1.0, "nu": 0.3, **material}))
        s.fix(0)
        return s

    for bad, match in ((dict(nu=0.5), "nu = 0.5"), (dict(nu=-1.2), "nu"), (dict(E=0.0), "E = 0.0"), (dict(density=-1.0), "density")):
        with pytest.raises(ValueError, match=f"Tetra4 element 0: material constant {match}"):
            scene(**bad).build()
    flat = X.copy()
    flat[3] = [0.3, 0.3, 0.0]
    with pytest.raises(ValueError, match="Tetra4 element 0 .* degenerate"):
        scene(flat).build()
    # a hexahedron with two top corners swapped is tangled: det J changes sign inside it
    m = meshes.box(1.0, 1.0, 1.0, 1, 1, 1)
    cells = m.cells[0].data.copy()
    cells[0, [4, 5]] = cells[0, [5, 4]]
    s = cj.Scene()
    with pytest.raises(ValueError, match="Hexa8 element 0 .* inverted"):
        s.add_mesh(meshio.Mesh(m.points, [("hexahedron", cells)]), material=MAT)
        s.build()
    # a Tetra10 element with the corners in the other handedness is fine (|det J|)
    s = cj.Scene()
    mesh = meshes.box(1.0, 1.0, 1.0, 1, 1, 1, cell="tetra10")
    c = mesh.cells[0].data.copy()
    c[0] = c[0][[0, 2, 1, 3, 6, 5, 4, 7, 9, 8]]
    s.add_mesh(meshio.Mesh(mesh.points, [("tetra10", c)]), material=MAT)
    s.fix(0)
    s.build()


def _entry_rows_cols(dofs, entries, element_dofs):
    """Free (row, col) of each listed entry (flat ids into the (k, d, d) element matrices of ``element_dofs``)."""
    d = element_dofs.shape[1]
    e, ab = np.divmod(np.asarray(entries), d * d)
    a, b = np.divmod(ab, d)
    g2f = np.asarray(dofs.global_to_free.array)
    return g2f[element_dofs[e, a]], g2f[element_dofs[e, b]]


def test_dof_pattern_and_slots_match_the_entry_by_entry_pattern():
    """Scene.build numbers the tangent pattern per node pair; the same entries put through
    SparsityPattern.from_entries (one sorted unique over every entry) give the same pattern and the same slots, on a
    scene with beams, two solid types, tie links, point nodes and partly fixed rotational nodes."""
    sc = cj.scenes.solid_cantilever(2, cell="tetra10")[0]
    sec = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.1, height=0.1)
    b = sc.add_beam_line([0, 3, 0], [2, 3, 1], n=5, section=sec)
    sc.fix(b[0], "x y rz")
    sc.fix(b[2], "ry")
    sc.fix(sc.add_point([5.0, 5.0, 5.0]))
    mesh = meshes.box(0.4, 0.4, 0.4, 1, 1, 1, cell="hexahedron", origin=(-0.4, 2.8, -0.2))
    block = sc.add_mesh(mesh, material=MAT)
    sc.tie(b[0], [int(i) for i, p in zip(block, mesh.points) if p[0] == 0.0])
    model = sc.build()
    d = model.dofs
    n = np.asarray(d.global_to_free.array).reshape(-1, 6)
    node_rot = (6 * np.arange(d.n_nodes)[:, None] + np.arange(3, 6)).astype(np.int64)
    node_all = (6 * np.arange(d.n_nodes)[:, None] + np.arange(6)).astype(np.int64)
    groups = [(d.beam_entries, d.beam_slots, np.asarray(d.beam_dofs.array)),
              (d.node_rot_entries, d.node_rot_slots, node_rot), (d.node_entries, d.node_slots, node_all),
              *zip(d.solid_entries, d.solid_slots, [np.asarray(x.array) for x in d.solid_dofs]),
              (d.tie_entries, d.tie_slots, np.asarray(d.tie_dofs.array))]
    assert len(d.solid_entries) == 2 and model.ties.count == 4 and n.shape[0] == d.n_nodes
    rows, cols, slots = [], [], []
    for entries, group_slots, element_dofs in groups:
        r, c = _entry_rows_cols(d, entries.array, element_dofs)
        assert (r >= 0).all() and (c >= 0).all()  # only free-free entries are listed
        # every free-free entry is listed
        free = np.asarray(d.global_to_free.array)[element_dofs] >= 0
        assert len(entries.array) == int((free[:, :, None] & free[:, None, :]).sum())
        rows.append(r)
        cols.append(c)
        slots.append(np.asarray(group_slots.array))
    pattern, reference_slots = cj.linalg.SparsityPattern.from_entries(np.concatenate(rows), np.concatenate(cols), d.n_free)
    np.testing.assert_array_equal(d.pattern_rows.array, np.asarray(pattern.rows))
    np.testing.assert_array_equal(d.pattern_cols.array, np.asarray(pattern.cols))
    np.testing.assert_array_equal(np.concatenate(slots), reference_slots)
    assert d.pattern_rows.array.dtype == np.int32 and np.concatenate(slots).dtype == np.int32


def test_material_is_differentiable_through_scene():
    """d(tip displacement)/dE through Scene -> solve_static (traced E) vs central finite differences."""
    X = np.array([[0.0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0]])

    def tip(E):
        sc = cj.Scene()
        p = sc.add_points(X)
        sc.add_tetra4(p, material=cj.Material(E=E, nu=0.3))
        for i in (0, 1, 3):
            sc.fix(p[i])
        sc.add_load(p[2], force=(0.0, 1.0e-2, 0.0))
        m = sc.build()
        return jnp.linalg.solve(_dense_tangent(m, m.x0), -cj.assembly.residual(m, m.x0, m.q0, 1.0))[1]

    E = 10.0
    value, g = jax.jit(jax.value_and_grad(tip))(E)
    h = 1e-4
    tips = jax.jit(jax.vmap(tip))(jnp.array([E + h, E - h]))
    fd = (tips[0] - tips[1]) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-7)
    np.testing.assert_allclose(g, -value / E, rtol=1e-10)  # u ~ 1/E in the linear solve


def _dense_tangent(model, x, tangent=cj.AutodiffTangent()):
    p = model.dofs.pattern()
    values = cj.assembly.tangent_values(model, x, model.q0, 1.0, tangent)
    return jnp.zeros((p.n, p.n), x.dtype).at[p.rows, p.cols].add(values)


# ----------------------------------------------------------------------------------------------------------------
# patch tests and Chrono's demo through solve_static (linear limit)


def test_patch_on_distorted_meshes_through_solve_static():
    """One scene, one distorted patch per element type side by side (one compile): consistent tractions of a
    constant stress on each patch's boundary, 3-2-1 supports; each solution is the constant strain plus a rigid
    motion (strain 1e-8: the linear limit of the CR solve)."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3))
    eps = 1e-8 * (a + a.T)
    mat = checks.MATERIAL
    sigma = checks.constant_stress(eps, mat)
    sc = cj.Scene()
    patches = []
    for k, cls in enumerate(ELEMENTS):
        X, conn, _, T = (tetra_patch if cls in (Tetra4, Tetra10) else hexa_patch)(quadratic=cls in (Tetra10, Hexa20))
        X = X + [3.0 * k, 0.0, 0.0]
        p = np.asarray(sc.add_points(X))
        sc.add_solids(cls, p[conn], material=mat)
        for i in np.flatnonzero(np.abs(T).sum(axis=1) > 0):
            sc.add_load(int(p[i]), force=sigma @ T[i])
        A, B, C = int(np.argmin(X.sum(axis=1))), int(np.argmax(X[:, 0] - X[:, 1] - X[:, 2])), int(np.argmax(X[:, 1] - X[:, 0] - X[:, 2]))
        sc.fix(int(p[A]), "x y z")
        sc.fix(int(p[B]), "y z")
        sc.fix(int(p[C]), "z")
        patches.append((cls, X, p, len(conn)))
    res = cj.solve_static(sc.build(), steps=1, tol=1e-12)
    print()
    for cls, X, p, n_elements in patches:
        u = np.asarray(res.x)[p] - X
        basis = np.concatenate([X, np.ones((len(X), 1))], axis=1)
        coef, *_ = np.linalg.lstsq(basis, u, rcond=None)
        G = coef[:3].T  # u = G X + c
        fit = np.max(np.abs(basis @ coef - u)) / np.max(np.abs(u))
        strain = np.max(np.abs(0.5 * (G + G.T) - eps)) / np.max(np.abs(eps))
        print(f"{cls.__name__} patch via solve_static ({n_elements} elements): field misfit {fit:.1e}, strain error {strain:.1e}")
        assert fit < 1e-6 and strain < 1e-6


def test_chrono_demo_tetra4_through_scene():
    """demo_FEA_basic: unit Tetra4, E = 0.01e9, nu = 0.3, force 1e4 along y on node 2, nodes 0, 1, 3 fixed:
    u = (0, 4.45714e-3, 0) in the linear limit (load scaled by 1e-6 and the answer back)."""
    sc = cj.Scene()
    p = sc.add_points(np.array([[0.0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0]]))
    sc.add_tetra4(p, material=cj.Material(E=0.01e9, nu=0.3))
    for i in (0, 1, 3):
        sc.fix(p[i])
    scale = 1e-6
    sc.add_load(p[2], force=(0.0, 1.0e4 * scale, 0.0))
    res = cj.solve_static(sc.build(), steps=1, tol=1e-12)
    assert res.x.shape == (4, 3)
    np.testing.assert_array_equal(np.asarray(res.q), np.tile([1.0, 0, 0, 0], (4, 1)))  # point nodes
    u = (np.asarray(res.x[2]) - [0.0, 1.0, 0.0]) / scale
    print(f"\nChrono demo Tetra4 through the Scene: u = {u}")
    np.testing.assert_allclose(u, [0.0, 4.45714e-3, 0.0], atol=1e-8)


# ----------------------------------------------------------------------------------------------------------------
# Newton on a twisted block


def twisted_block(torque=8.0, cells=(2, 2, 6), length=4.0):
    """Hexa8 block 1 x 1 x ``length`` along z, clamped at z = 0, dead tangential forces of a ``torque`` about the
    axis on the top face (consistent face weights); twist about 26 degrees at the default torque."""
    m = meshes.box(1.0, 1.0, length, *cells, origin=(-0.5, -0.5, 0.0))
    sc = cj.Scene()
    p = sc.add_mesh(m, material=MAT)
    for i in np.flatnonzero(np.isclose(m.points[:, 2], 0.0)):
        sc.fix(int(p[i]))
    w = meshes.face_weights(m, np.isclose(m.points[:, 2], length))
    r = m.points[:, :2]
    polar = np.sum(w * np.sum(r**2, axis=1))
    for i in np.flatnonzero(w):
        sc.add_load(int(p[i]), force=torque * w[i] * np.array([-r[i, 1], r[i, 0], 0.0]) / polar)
    return m, p, sc.build()


def test_newton_with_exact_tangent_converges_quadratically_on_twisted_block():
    m, p, model = twisted_block()
    res = cj.solve_static(model, steps=1, tol=1e-13, max_iterations=30)
    hist = np.asarray(res.residual_norms[0])
    hist = hist[np.isfinite(hist)]
    corner = np.flatnonzero(np.isclose(m.points[:, 2], 4.0) & np.isclose(m.points[:, 0], 0.5) & np.isclose(m.points[:, 1], 0.5))[0]
    x = np.asarray(res.x[p[corner]])
    twist = np.degrees(np.arctan2(x[1], x[0]) - np.pi / 4)
    # Newton by hand from the same start, exact vs warped tangent: error |x_k - x*| (max norm / block length)
    residual = jax.jit(lambda x: cj.assembly.residual(model, x, model.q0, 1.0))
    tangents = {t: jax.jit(lambda x, t=t: _dense_tangent(model, x, t)) for t in (cj.AutodiffTangent(), cj.CRFTangent())}
    errors = {}
    for t, K in tangents.items():
        x, e = model.x0, []
        for _ in range(12):
            e.append(float(jnp.max(jnp.abs(x - res.x))) / 4.0)
            x, _ = cj.assembly.apply_increment(model, x, model.q0, jnp.linalg.solve(K(x), -residual(x)))
        errors[type(t).__name__] = np.array(e)
    print(f"\ntwisted Hexa8 block ({twist:.1f} degrees), solve_static residuals: {np.array2string(hist, precision=2)}")
    for name, e in errors.items():
        print(f"  {name} Newton errors |x_k - x*| / L: {np.array2string(e[:9], precision=2)}")
    assert 20.0 < twist < 32.0
    # the solid path of AutodiffTangent (jax.jacfwd) equals the hand-derived consistent tangent at the twisted state
    g = model.solids[0]
    xe, X0e = res.x[g.nodes.array], model.x0[g.nodes.array]
    Ka, Kc, Kw = (jax.jit(jax.vmap(f))(xe, X0e, g.material) for f in (
        g.element.autodiff_tangent, g.element.consistent_tangent, g.element.warped_tangent))
    rel = lambda K: float(jnp.max(jnp.abs(K - Ka)) / jnp.max(jnp.abs(Ka)))  # noqa: E731
    print(f"  element tangents at the twisted state: |K_hand - K_jacfwd| / |K| = {rel(Kc):.1e}, warped {rel(Kw):.1e}")
    assert rel(Kc) < 1e-12 and rel(Kw) > 1e-4
    e = errors["AutodiffTangent"]
    assert e[6] < 1e-12
    # quadratic: e_{k+1} <= C e_k^2 with one bounded C from e_k < 1e-2 down to the round-off floor (1e-14)
    ratios = [e[k + 1] / e[k] ** 2 for k in range(10) if e[k] < 1e-2 and e[k + 1] > 1e-14]
    print(f"  exact tangent, e_(k+1) / e_k^2: {np.array2string(np.array(ratios), precision=2)}")
    assert len(ratios) >= 3 and max(ratios) < 2e3
    # the warped tangent (CRFTangent's solid path) converges linearly: e_(k+1) / e_k^2 grows without bound
    w = errors["CRFTangent"]
    assert w[8] > 1e-9 and w[8] / w[7] ** 2 > 1e5


# ----------------------------------------------------------------------------------------------------------------
# cantilever blocks 10:1:1: small tip load vs beam theory, large rotation vs a finer mesh and CR beams
# (one mixed scene, one compile: every block is independent)

E_BLOCK, L_BLOCK = 1.0e3, 10.0
EI_BLOCK = E_BLOCK / 12.0
SMALL = 1e-5 * L_BLOCK * 3.0 * EI_BLOCK / L_BLOCK**3  # Euler-Bernoulli tip deflection 1e-5 L
LARGE = 5.0 * EI_BLOCK / L_BLOCK**2 * np.array([-1.0, 0.0, -1.0]) / np.sqrt(2.0)  # P L^2 / EI = 5, pointing back


@pytest.fixture(scope="module")
def blocks():
    sc = cj.Scene()
    small = {}
    for k, (cell, n) in enumerate((("hexahedron", 1), ("hexahedron", 2), ("tetra10", 1), ("hexahedron20", 1))):
        small[(cell, n)] = cj.scenes.solid_cantilever(n, cell=cell, force=(0.0, 0.0, -SMALL), scene=sc, origin=(0, 2.0 * k, 0))[1:]
    large = {k: cj.scenes.solid_cantilever(1, cell="hexahedron20", force=LARGE, scene=sc, origin=(0, -2.0 * k, 0), axial=k)[1:]
             for k in (10, 20)}  # Hexa20 10 x 1 x 1 and the finer reference 20 x 1 x 1
    sec = cj.BeamSection.rectangle(E=E_BLOCK, nu=0.3, width=1.0, height=1.0)
    beam = sc.add_beam_line([0.0, -10.0, 0.0], [L_BLOCK, -10.0, 0.0], n=20, section=sec)
    sc.fix(beam[0])
    sc.add_load(beam[-1], force=LARGE)
    model = sc.build()
    res = cj.solve_static(model, steps=8)
    return model, res, small, large, beam


def _mean_displacement(model, res, tip, share):
    return np.sum(share[:, None] * (np.asarray(res.x)[tip] - np.asarray(model.x0)[tip]), axis=0)


def test_cantilever_block_converges_to_beam_theory(blocks):
    model, res, small, _, _ = blocks
    eb, timo = cj.scenes.timoshenko_tip_deflection(SMALL, L_BLOCK, 1.0, E_BLOCK, 0.3)
    ratio = {key: -_mean_displacement(model, res, *v)[2] / timo for key, v in small.items()}
    print("\ncantilever 10:1:1, tip deflection / Timoshenko:", {f"{c} n={n}": round(r, 4) for (c, n), r in ratio.items()},
          f"(Timoshenko / Euler-Bernoulli = {timo / eb:.4f})")
    # Hexa8 (fully integrated: shear locking) stiffens, and refinement removes most of it
    assert ratio[("hexahedron", 1)] < ratio[("hexahedron", 2)] < 1.0
    assert abs(1.0 - ratio[("hexahedron", 2)]) < 0.5 * abs(1.0 - ratio[("hexahedron", 1)])
    # quadratic elements are within 3 % on the coarsest mesh (measured: Tetra10 0.976, Hexa20 0.980; the finest
    # meshes of benchmarks/solid_convergence.py tend to 0.991: the fully clamped root is stiffer than Timoshenko's)
    for key in (("tetra10", 1), ("hexahedron20", 1)):
        assert abs(ratio[key] - 1.0) < 0.03


def test_block_bent_past_90_degrees_matches_finer_mesh_and_beams(blocks):
    model, res, _, large, beam = blocks
    x, X = np.asarray(res.x), np.asarray(model.x0)
    out = {}
    for k, (tip, share) in large.items():
        top, bottom = tip[np.argmax(X[tip, 2])], tip[np.argmin(X[tip, 2])]
        d = x[top] - x[bottom]
        out[k] = (_mean_displacement(model, res, tip, share), abs(np.degrees(np.arctan2(d[0], d[2]))))
    u_beam = x[beam[-1]] - X[beam[-1]]
    angle_beam = np.degrees(2.0 * np.arccos(np.clip(float(res.q[beam[-1], 0]), -1.0, 1.0)))
    print(f"\nblock bent by a dead tip force (P L^2 / EI = 5, 135 degrees): Hexa20 10x1x1 tip {out[10][0]}, rotation"
          f" {out[10][1]:.2f} deg; 20x1x1 {out[20][0]}, {out[20][1]:.2f} deg; 20 CR beams {u_beam}, {angle_beam:.2f} deg;"
          f" iterations per step {np.asarray(res.iterations)}")
    assert bool(np.all(res.converged))
    assert out[10][1] > 90.0 and out[20][1] > 90.0
    assert np.max(np.abs(out[10][0] - out[20][0])) < 0.01 * L_BLOCK  # coarse vs fine mesh
    assert np.max(np.abs(out[20][0] - u_beam)) < 0.015 * L_BLOCK  # solid vs CR beams (shear, Poisson: ~1 %)
    assert abs(out[20][1] - angle_beam) < 2.0


def test_write_vtk_reads_back(blocks, tmp_path):
    model, res, _, _, _ = blocks
    path = cj.io.write_vtk(tmp_path / "blocks.vtu", model, res)
    back = meshio.read(path)
    np.testing.assert_allclose(back.points, np.asarray(model.x0), rtol=0, atol=0)
    types = [c.type for c in back.cells]
    assert types == ["line"] + [cj.io.CELL_NAMES[g.name] for g in model.solids]
    np.testing.assert_array_equal(back.cells[0].data, model.beams.nodes.array)
    for block, g in zip(back.cells[1:], model.solids):
        np.testing.assert_array_equal(block.data, g.nodes.array)
    np.testing.assert_allclose(back.point_data["displacement"], np.asarray(res.x - model.x0), rtol=1e-15, atol=0)
    rot = back.point_data["rotation"]
    assert np.all(rot[model.dofs.point.array] == 0.0) and np.max(np.linalg.norm(rot, axis=1)) > 1.5  # beam tip > 90 deg
    written = cj.io.to_meshio(model, res.x, res.q)
    for name in ("strain", "stress", "von_mises"):
        for a, b in zip(back.cell_data[name], written.cell_data[name]):
            np.testing.assert_allclose(a, b, rtol=1e-15, atol=0)
    assert np.max(back.cell_data["von_mises"][-1]) > 0.0
    # a time series of the load path, and gmsh .msh input
    pvd = cj.io.write_pvd(tmp_path / "path", model, res.path)
    assert pvd.read_text().count("<DataSet") == 8 and len(list((tmp_path / "path_vtu").iterdir())) == 8
    mesh = meshes.box(2.0, 1.0, 1.0, 2, 1, 1, cell="tetra10")
    meshio.write(tmp_path / "box.msh", mesh, file_format="gmsh22", binary=False)
    again = cj.io.read_mesh(tmp_path / "box.msh")
    np.testing.assert_allclose(again.points, mesh.points)
    np.testing.assert_array_equal(again.cells_dict["tetra10"], mesh.cells[0].data)  # VTK order restored
    assert not list(tmp_path.glob(".*"))  # no temporary files left
