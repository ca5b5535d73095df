"""Figures of corojax.plot (Agg backend): each writes a non-empty file and draws the right data. One cheap solve
(45-degree bend, 4 elements, 2 load levels) is shared; the animation uses a synthetic trajectory (a rigid swing
of the pendulum's nodes) instead of compiling a simulation."""

import json
import types

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

import corojax as cj  # noqa: E402
from corojax import plot  # noqa: E402


@pytest.fixture(scope="module")
def bend():
    model = cj.scenes.bend_45(n=4).build()
    return model, cj.solve_static(model, steps=2)


def _written(path):
    assert path.exists() and path.stat().st_size > 1000, path
    return path


def test_deformed_shape_has_equal_box_aspect(tmp_path, bend):
    model, res = bend
    fig = plot.deformed_shape(model, res, tmp_path / "bend.png")
    _written(tmp_path / "bend.png")
    ax = fig.axes[0]
    np.testing.assert_allclose(ax.get_box_aspect(), ax.get_box_aspect()[0])
    spans = [np.ptp(lim) for lim in (ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d())]
    np.testing.assert_allclose(spans, spans[0])
    # reference, one intermediate level, final: each a collection of the 4 elements
    assert [len(c.get_segments()) for c in ax.collections] == [4, 4, 4]


def test_deformed_shape_draws_solid_edges(tmp_path):
    sc = cj.Scene()
    sc.add_mesh(cj.meshes.box(2.0, 1.0, 1.0, 2, 1, 1, cell="hexahedron20"), material=cj.Material(E=1e3, nu=0.3))
    model = sc.build()
    assert model.beams is None
    x = np.asarray(model.x0) + [0.0, 0.0, 0.1]
    res = types.SimpleNamespace(x=x, path=types.SimpleNamespace(x=x[None]), converged=np.array([True]),
                                load_factor=1.0)
    fig = plot.deformed_shape(model, res, tmp_path / "block.png")
    _written(tmp_path / "block.png")
    ax = fig.axes[0]
    # 2 hexahedra: 20 edges (the shared face's 4 once), each through its mid-edge node
    assert [len(c.get_segments()) for c in ax.collections] == [40, 40]
    np.testing.assert_allclose(ax.get_box_aspect(), ax.get_box_aspect()[0])


def test_convergence_one_line_per_level(tmp_path, bend):
    model, res = bend
    fig = plot.convergence(res, tmp_path / "conv.png", model=model, title="bend")
    _written(tmp_path / "conv.png")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    levels = [line for line in ax.lines if line.get_label().startswith("level")]
    hist = np.asarray(res.residual_norms)
    assert len(levels) == hist.shape[0] == 2
    for line, row in zip(levels, hist):
        finite = np.isfinite(row)
        np.testing.assert_array_equal(line.get_xdata(), np.flatnonzero(finite))
        np.testing.assert_array_equal(line.get_ydata(), row[finite])
        assert finite.sum() >= 3  # the start, at least one iteration, the end
    tol_lines = [line for line in ax.lines if line.get_label().startswith("tol")]
    assert len(tol_lines) == 1 and 0.0 < tol_lines[0].get_ydata()[0] < hist[0, 0]


def test_convergence_refuses_arc_length_paths():
    import jax.numpy as jnp

    z = jnp.zeros(3)
    path = cj.ArcLengthPath(load_factor=z, x=jnp.zeros((3, 2, 3)), q=jnp.zeros((3, 2, 4)), converged=z > 0,
                            iterations=jnp.zeros(3, int), arc_length=z, n_steps=jnp.asarray(3),
                            status=cj.RESULTS.successful)
    with pytest.raises(ValueError, match="ArcLengthPath"):
        plot.convergence(path)


RECORDS = [  # (wall_s, error): front E, A, B, D; C dominated by B; A2 a copy of A; the last four are skipped
    dict(knob="elements", setting=4, wall_s=1.0, error=1e-1, name="A"),
    dict(knob="elements", setting=8, wall_s=2.0, error=1e-2, name="B"),
    dict(knob="tangent", setting="crf", wall_s=3.0, error=5e-2, name="C"),
    dict(knob="tangent", setting="autodiff", wall_s=4.0, error=1e-4, name="D"),
    dict(knob="steps", setting=1, wall_s=0.5, error=1.0, name="E"),
    dict(knob="steps", setting=2, wall_s=1.0, error=1e-1, name="A2"),
    dict(knob="steps", setting=16, wall_s=0.1, error=None, status="newton_failed"),
    dict(knob="steps", setting=32, wall_s=float("nan"), error=1e-3),
    dict(knob="tol", setting=1e-4, wall_s=1.0, error=0.0),
    dict(knob="tol", setting=1e-6, wall_s=1.0, error=-1.0),
]


@pytest.mark.parametrize("wrapped", [True, False])
def test_pareto_marks_the_non_dominated_points(tmp_path, wrapped):
    src = tmp_path / "records.json"
    src.write_text(json.dumps({"records": RECORDS} if wrapped else RECORDS))
    fig = plot.pareto(str(src), tmp_path / "pareto.png", title="hand-made")
    _written(tmp_path / "pareto.png")
    ax = fig.axes[0]
    assert ax.get_xscale() == ax.get_yscale() == "log"
    (front,) = [line for line in ax.lines if line.get_label() == "Pareto front"]
    assert front.get_drawstyle() == "steps-post"
    np.testing.assert_array_equal(front.get_xdata(), [0.5, 1.0, 2.0, 4.0])
    np.testing.assert_array_equal(front.get_ydata(), [1.0, 1e-1, 1e-2, 1e-4])
    groups = {line.get_label(): len(line.get_xdata()) for line in ax.lines if line is not front}
    assert groups == {"elements": 2, "tangent": 2, "steps": 2}  # the "tol" records are all skipped
    assert ax.get_legend().get_title().get_text().startswith("4 skipped")
    assert sorted(t.get_text() for t in ax.texts) == ["1", "4 / 2", "8", "autodiff", "crf"]  # A and A2 share


def test_pareto_with_nothing_to_plot_does_not_crash():
    fig = plot.pareto([dict(knob="a", setting=1, wall_s=1.0, error=float("inf"))])
    assert fig.axes[0].get_legend() is None
    assert "1 skipped" in fig.axes[0].texts[0].get_text()


def _swing(model, rows=7):
    """A rigid rotation of the model about the y axis through the origin: ``rows`` states over 0.3 s."""
    t = np.linspace(0.0, 0.3, rows)
    theta = 2.0 * t
    c, s = np.cos(theta), np.sin(theta)
    rot = np.zeros((rows, 3, 3))
    rot[:, 0, 0], rot[:, 0, 2], rot[:, 1, 1], rot[:, 2, 0], rot[:, 2, 2] = c, s, 1.0, -s, c
    x = np.einsum("tij,nj->tni", rot, np.asarray(model.x0))
    return types.SimpleNamespace(t=t, x=x)


def test_animate_writes_every_frame(tmp_path):
    from PIL import Image

    model = cj.scenes.flexible_pendulum(n=2).build()
    traj = _swing(model)
    out = plot.animate(model, traj, tmp_path / "swing.gif", fps=10, every=2, title="swing")
    assert out == tmp_path / "swing.gif"
    _written(out)
    with Image.open(out) as gif:
        assert gif.n_frames == 4  # rows 0, 2, 4, 6


def test_animate_names_a_missing_writer(tmp_path):
    from matplotlib import animation

    model = cj.scenes.flexible_pendulum(n=2).build()
    with pytest.raises(ValueError, match=".gif or .mp4"):
        plot.animate(model, _swing(model), tmp_path / "swing.avi")
    if not animation.writers.is_available("ffmpeg"):
        with pytest.raises(RuntimeError, match="ffmpeg"):
            plot.animate(model, _swing(model), tmp_path / "swing.mp4")


def test_cj_plot_is_reached_from_import_corojax_and_imports_matplotlib_lazily():
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415

    code = (
        "import sys, corojax as cj\n"
        "assert 'matplotlib' not in sys.modules, 'import corojax imported matplotlib'\n"
        "assert callable(cj.plot.deformed_shape) and 'corojax.plot' in sys.modules\n"
        "try:\n    cj.no_such_thing\nexcept AttributeError as e:\n    print('ok', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok") and "no_such_thing" in out.stdout
