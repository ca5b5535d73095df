"""Matplotlib figures (optional dependency: ``pip install corojax[plot]``).

Every function draws off-screen (matplotlib's Agg backend unless another one was chosen first), writes ``path``
when given, and returns the Figure (:func:`animate`: the written path, or the Animation). Models are drawn as
straight segments: one per beam element, and the edges of every solid element (through the mid-edge nodes of
Tetra10 and Hexa20), in world axes and model length units.
"""

from __future__ import annotations

import json
import os
import pathlib

import numpy as np

__all__ = ["deformed_shape", "trajectory", "load_displacement", "convergence", "pareto", "animate"]


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError("figures need matplotlib: pip install 'corojax[plot]'") from err
    return plt


def _solid_edges() -> dict[str, np.ndarray]:
    """Element type name -> ``(m, 2)`` local node pairs drawn for one element (VTK node orders)."""
    from .elements.hexa import HEXA20_EDGES
    from .elements.tetra import TETRA10_EDGES

    def through_mid(edges, first):  # corner - mid-edge node - corner
        return [pair for k, (i, j) in enumerate(edges) for pair in ((i, first + k), (first + k, j))]

    return {
        "Tetra4": np.array(TETRA10_EDGES),
        "Tetra10": np.array(through_mid(TETRA10_EDGES, 4)),
        "Hexa8": np.array(HEXA20_EDGES),
        "Hexa20": np.array(through_mid(HEXA20_EDGES, 8)),
    }


def _segments(model) -> tuple[np.ndarray, np.ndarray]:
    """What draws ``model``: ``(k, 2)`` node ids of its segments (beam elements and solid edges, each once) and
    the ids of the nodes on no segment (e.g. of an element type without an edge table here), drawn as dots."""
    edges = _solid_edges()
    pairs = []
    if model.beams is not None:
        pairs.append(np.asarray(model.beams.nodes.array).reshape(-1, 2))
    for group in model.solids:
        conn = np.asarray(group.nodes.array)
        if group.name in edges:
            pairs.append(conn[:, edges[group.name]].reshape(-1, 2))
    seg = np.unique(np.sort(np.concatenate(pairs), axis=1), axis=0) if pairs else np.zeros((0, 2), dtype=int)
    used = np.zeros(model.n_nodes, dtype=bool)
    used[seg.reshape(-1)] = True
    return seg, np.flatnonzero(~used)


def _equal_axes(ax, points: np.ndarray) -> None:
    """Equal cube limits around ``points`` ``(..., 3)`` and a cubic box: one length unit is as long on every axis."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = (pts.min(0), pts.max(0)) if len(pts) else (np.zeros(3), np.zeros(3))
    centre = 0.5 * (hi + lo)
    half = 0.5 * float(np.max(hi - lo)) or 1.0
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def _draw(ax, x, seg, dots, **style):
    """Add the segments (a ``Line3DCollection``) and dots of the state ``x`` ``(n_nodes, 3)``; returns both."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    label = style.pop("label", None)
    lines = Line3DCollection(x[seg], colors=style.get("color"), linewidths=style.get("lw", 1.0),
                             alpha=style.get("alpha"), label=label if len(seg) else None)
    ax.add_collection3d(lines)
    (points,) = ax.plot(*x[dots].T, "o", ms=3, color=style.get("color"), alpha=style.get("alpha"),
                        label=None if len(seg) else label)
    return lines, points


def deformed_shape(model, result, path=None, *, title=None, show_path=True):
    """3D figure of the reference shape (grey) and the deformed shape(s) of a static result: beams as their
    elements, solids as their element edges, on equal axes (one length unit as long on x, y and z).

    **Arguments:** ``model`` (Model), ``result`` (StaticResult), ``path`` (file to write, e.g. ``.png``; optional),
    ``show_path`` (draw the intermediate converged load levels in light blue).
    **Returns:** the matplotlib Figure.
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    seg, dots = _segments(model)
    x0 = np.asarray(model.x0)
    states = [(x0, dict(color="0.6", lw=1.5, label="reference"))]
    if show_path:
        for xs in np.asarray(result.path.x)[np.asarray(result.converged)][:-1]:
            states.append((xs, dict(color="tab:blue", alpha=0.25, lw=1.0)))
    label = f"load factor {float(result.load_factor):.3g}"
    states.append((np.asarray(result.x), dict(color="tab:blue", lw=2.0, label=label)))
    for xs, style in states:
        _draw(ax, xs, seg, dots, **style)
    _equal_axes(ax, np.stack([xs for xs, _ in states]))
    ax.legend(loc="upper left")
    if title:
        ax.set_title(title)
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


def trajectory(model, traj, path=None, *, node=None, title=None):
    """Two panels: the path of one node (default: the last) in its two most-moving world coordinates, and the
    energy parts of the trajectory over time.

    **Arguments:** ``model``, ``traj`` (:class:`corojax.Trajectory`), ``path`` (file to write; optional), ``node``.
    **Returns:** the matplotlib Figure.
    """
    plt = _pyplot()
    node = model.n_nodes - 1 if node is None else node
    x = np.asarray(traj.x[:, node])
    t = np.asarray(traj.t)
    span = x.max(axis=0) - x.min(axis=0)
    i, j = np.sort(np.argsort(span)[-2:])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(x[:, i], x[:, j], lw=1.0)
    ax1.plot(x[0, i], x[0, j], "o", color="k", ms=4)
    ax1.set_xlabel("xyz"[i])
    ax1.set_ylabel("xyz"[j])
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_title(f"path of node {node}")
    for name, values in traj.energies.items():
        ax2.plot(t, np.asarray(values), lw=1.0, label=name)
    ax2.plot(t, np.asarray(traj.energy), "k", lw=1.5, label="total")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("energy [J]")
    ax2.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def load_displacement(load_factor, displacement, path=None, *, title=None, xlabel="displacement"):
    """Load factor against a displacement measure along a path (e.g. :func:`corojax.arc_length`).

    **Arguments:** ``load_factor`` ``(k,)``, ``displacement`` ``(k,)``, ``path`` (file to write; optional).
    **Returns:** the matplotlib Figure.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(np.asarray(displacement), np.asarray(load_factor), "o-", ms=3, lw=1.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("load factor")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def convergence(result, path=None, *, model=None, tol=None, title=None):
    """Newton convergence of a static solve: the residual norm ``|r|`` (2-norm over the free dofs, force units)
    against the iteration, log scale, one line per load level (dashed where the level was not reached).

    Each line is a row of ``result.residual_norms``: ``|r|`` before each Newton iteration of the level's last
    sub-step (earlier, cut-back attempts are not kept), then after the last iteration; NaN padding is dropped.
    An :class:`~corojax.ArcLengthPath` keeps only iteration counts, no per-iteration residuals, and is refused.

    **Arguments:**
    - ``result``: a :class:`~corojax.StaticResult` of one model (not a batch).
    - ``path``: file to write (e.g. ``.png``); optional.
    - ``model``: the solved Model; when given, the residual tolerance ``tol |f_ref|`` is drawn (dotted; a level
      converges below it, or at a round-off-sized increment, once the increment test passes too).
    - ``tol``: the ``tol`` passed to :func:`~corojax.solve_static` (default: the dtype's default).
    - ``title``: optional.

    **Returns:** the matplotlib Figure.
    """
    from .statics import ArcLengthPath, StaticResult, _force_scale, default_tolerances

    if isinstance(result, ArcLengthPath):
        raise ValueError("convergence needs a per-iteration residual history, which an ArcLengthPath (arc_length) "
                         "does not keep (only iteration counts): plot result.iterations, or solve_static's result")
    if not isinstance(result, StaticResult):
        raise ValueError(f"convergence expects a StaticResult from solve_static, got {type(result).__name__}")
    hist = np.asarray(result.residual_norms, dtype=float)
    if hist.ndim != 2:
        raise ValueError(f"residual_norms has shape {hist.shape}: a batch of results; pass one item, e.g. "
                         "jax.tree.map(lambda a: a[k], result)")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    steps = hist.shape[0]
    converged = np.asarray(result.converged)
    colors = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, max(steps, 1)))
    for k, row in enumerate(hist):
        keep = np.isfinite(row)
        if not keep.any():
            continue  # a level after a failure: never attempted
        it = np.flatnonzero(keep)
        ax.plot(it, row[keep], "o-" if converged[k] else "o--", ms=3, lw=1.2, color=colors[k],
                label=f"level {k + 1}/{steps}" + ("" if converged[k] else " (not reached)"))
    if model is not None:
        tol_abs = default_tolerances(model.dtype, tol)[0] * float(_force_scale(model))
        ax.axhline(tol_abs, color="k", ls=":", lw=1.0, label=f"tol |f_ref| = {tol_abs:.2g}")
    ax.set_yscale("log")
    ax.set_xlabel("Newton iteration")
    ax.set_ylabel("|r| (free dofs)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=1 + steps // 12)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def _records(records) -> list[dict]:
    """A list of dicts, from itself, a report dict with ``"records"``, or a JSON file holding either."""
    if isinstance(records, (str, os.PathLike)):
        records = json.loads(pathlib.Path(records).read_text())
    if isinstance(records, dict):
        if "records" not in records:
            raise ValueError("a records object needs a top-level 'records' list")
        records = records["records"]
    if not isinstance(records, (list, tuple)) or not all(isinstance(r, dict) for r in records):
        raise ValueError("records must be a list of dicts (or a JSON file of one, or of an object with 'records')")
    return list(records)


def _positive(value) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) and v > 0.0 else None


def _pareto_front(x, y) -> np.ndarray:
    """Indices of the non-dominated points of ``(x, y)`` (both minimized; no other point is at least as small in
    both and smaller in one), sorted by ``x``; of identical points the first is kept."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    order = np.lexsort((y, x))  # by x, then y
    front, best = [], np.inf
    for i in order:
        if y[i] < best:
            front.append(i)
            best = y[i]
    return np.asarray(front, dtype=int)


_LABELS = {"wall_s": "run time [s] (compiled)", "first_call_s": "first call [s] (compile included)",
           "error": "relative error"}


def pareto(records, path=None, *, x="wall_s", y="error", group="knob", label="setting", title=None, ax=None):
    """Speed-accuracy plot: ``y`` (default the error) against ``x`` (default the run time), log-log, one marker
    and colour per value of ``record[group]``, each point annotated with ``record[label]``, and the Pareto front
    (the points no other record beats in both) as a step line.

    Records whose ``x`` or ``y`` is missing, ``None``, non-finite or not positive (e.g. a failed solve) are
    skipped and counted in the legend's title. Points within 7 % of each other share one annotation.

    **Arguments:**
    - ``records``: a list of dicts, or a JSON file (path) of such a list or of an object with a ``"records"``
      list (what ``benchmarks/speed_accuracy.py`` writes).
    - ``path``: file to write (e.g. ``.png``); optional.
    - ``x``, ``y``, ``group``, ``label``: record keys.
    - ``title``: optional; ``ax``: draw into these axes instead of a new figure (e.g. one panel per problem).

    **Returns:** the matplotlib Figure.
    """
    plt = _pyplot()
    rows = _records(records)
    pts, skipped = [], 0
    for r in rows:
        xv, yv = _positive(r.get(x)), _positive(r.get(y))
        if xv is None or yv is None:
            skipped += 1
        else:
            pts.append((xv, yv, r))
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 4.8))
    else:
        fig = ax.figure
    markers = "osD^vP<>Xh*p"
    groups = list(dict.fromkeys(str(r.get(group)) for r in rows))  # styles by order in all records, skipped too
    colors = plt.get_cmap("tab10").colors
    notes = []  # [x, y, texts, colours]: points within 7 % in x and y (e.g. a default setting in every group) share one
    for g, name in enumerate(groups):
        sel = [(xv, yv, r) for xv, yv, r in pts if str(r.get(group)) == name]
        if not sel:
            continue
        ax.plot([p[0] for p in sel], [p[1] for p in sel], markers[g % len(markers)], ls="none", ms=6,
                color=colors[g % len(colors)], alpha=0.85, label=name)
        for xv, yv, r in sel:
            v = r.get(label)
            near = [n for n in notes if abs(np.log10(n[0] / xv)) < 0.03 and abs(np.log10(n[1] / yv)) < 0.03]
            if not near:
                near = [[xv, yv, [], set()]]
                notes.append(near[0])
            note = near[0]
            note[2].append(f"{v:g}" if isinstance(v, float) else str(v))
            note[3].add(colors[g % len(colors)])
    prev = None  # a label close to the previous one (left to right) goes below its point if that one went above
    for xv, yv, texts, note_colors in sorted(notes, key=lambda n: n[0]):
        close = prev is not None and abs(np.log10(xv / prev[0])) < 0.2 and abs(np.log10(yv / prev[1])) < 0.05
        below = close and not prev[2]
        ax.annotate(" / ".join(dict.fromkeys(texts)), (xv, yv), textcoords="offset points",
                    xytext=(4, -9 if below else 3), fontsize=6.5,
                    color=note_colors.pop() if len(note_colors) == 1 else "0.2")
        prev = (xv, yv, below)
    skipped_text = f"{skipped} skipped (no finite positive {x}, {y})" if skipped else None
    if pts:
        xs, ys = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        front = _pareto_front(xs, ys)
        ax.plot(xs[front], ys[front], drawstyle="steps-post", color="k", lw=1.0, alpha=0.6, label="Pareto front")
        ax.legend(fontsize=7, title=skipped_text, title_fontsize=7)
    else:
        ax.text(0.5, 0.5, "no records to plot" + (f": {skipped_text}" if skipped else ""), transform=ax.transAxes,
                ha="center", va="center")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if pts and xs.max() < 100.0 * xs.min():  # under two decades: plain numbers, minor ticks 2 and 5 labelled too
        from matplotlib.ticker import FuncFormatter

        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    ax.set_xlabel(_LABELS.get(x, x))
    ax.set_ylabel(_LABELS.get(y, y))
    ax.grid(alpha=0.3, which="both")
    if title:
        ax.set_title(title)
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


def animate(model, traj, path=None, *, fps=20, every=1, title=None):
    """Animation of a trajectory in 3D: the reference shape in grey, the moving shape in blue (beams as their
    elements, solids as their element edges), on fixed equal axes that cover the whole motion, the time in the
    corner.

    **Arguments:**
    - ``model``: the Model; ``traj``: its :class:`~corojax.Trajectory` (``traj.t`` ``(T,)`` in s, ``traj.x``
      ``(T, n_nodes, 3)`` world positions; any object with these two fields).
    - ``path``: ``.gif`` (matplotlib's ``PillowWriter``) or ``.mp4`` (``FFMpegWriter``, needs the ``ffmpeg``
      program); ``None`` returns the unsaved Animation.
    - ``fps``: frames per second; ``every``: draw every ``every``-th saved row (rows ``0, every, 2 every, ...``).
    - ``title``: optional.

    **Returns:** ``path`` once written, else the ``matplotlib.animation.FuncAnimation``.
    """
    plt = _pyplot()
    from matplotlib import animation

    if not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    writer = None
    if path is not None:
        suffix = pathlib.Path(path).suffix.lower()
        if suffix == ".gif":
            writer = animation.PillowWriter(fps=fps)
        elif suffix == ".mp4":
            if not animation.writers.is_available("ffmpeg"):
                raise RuntimeError("writing .mp4 needs matplotlib's 'ffmpeg' writer (FFMpegWriter), which is not "
                                   "available: install the ffmpeg program, or write a .gif (PillowWriter)")
            writer = animation.FFMpegWriter(fps=fps)
        else:
            raise ValueError(f"animate writes .gif or .mp4 files, got {path!r}")
    xs = np.asarray(traj.x, dtype=float)
    if xs.ndim != 3 or xs.shape[1:] != (model.n_nodes, 3):
        raise ValueError(f"traj.x must have shape (T, {model.n_nodes}, 3), got {xs.shape}")
    xs = xs[::every]
    t = np.asarray(traj.t, dtype=float)[::every]
    seg, dots = _segments(model)
    x0 = np.asarray(model.x0)
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    _draw(ax, x0, seg, dots, color="0.6", lw=1.0, label="reference")
    lines, points = _draw(ax, xs[0], seg, dots, color="tab:blue", lw=2.0, label="deformed")
    _equal_axes(ax, np.concatenate([x0[None], xs]))
    ax.legend(loc="upper left", fontsize=8)
    clock = ax.text2D(0.98, 0.95, "", transform=ax.transAxes, ha="right", fontsize=9)
    if title:
        ax.set_title(title)

    def frame(k):
        lines.set_segments(xs[k][seg])
        points.set_data_3d(*xs[k][dots].T)
        clock.set_text(f"t = {t[k]:.4g} s")
        return lines, points, clock

    anim = animation.FuncAnimation(fig, frame, frames=len(xs), interval=1000.0 / fps, blit=False, repeat=False)
    if writer is None:
        return anim
    anim.save(path, writer=writer, dpi=80)
    plt.close(fig)
    return path
