"""Matplotlib figures (optional dependency: ``pip install corojax[plot]``)."""

from __future__ import annotations

import numpy as np

__all__ = ["deformed_shape", "trajectory", "load_displacement"]


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError("figures need matplotlib: pip install 'corojax[plot]'") from err
    return plt


def deformed_shape(model, result, path=None, *, title=None, show_path=True):
    """3D figure of the reference shape (grey) and the deformed shape(s) of a static result.

    **Arguments:** ``model`` (Model), ``result`` (StaticResult), ``path`` (file to write, e.g. ``.png``; optional),
    ``show_path`` (draw the intermediate converged load levels in light blue).
    **Returns:** the matplotlib Figure.
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    conn = model.beams.nodes.array
    x0 = np.asarray(model.x0)
    lines = [(x0, dict(color="0.6", lw=1.5, label="reference"))]
    if show_path:
        for xs in np.asarray(result.path.x)[np.asarray(result.converged)][:-1]:
            lines.append((xs, dict(color="tab:blue", alpha=0.25, lw=1.0, label=None)))
    lines.append((np.asarray(result.x), dict(color="tab:blue", lw=2.0, label=f"load factor {float(result.load_factor):.3g}")))
    for xs, style in lines:
        label = style.pop("label")
        for k, (i, j) in enumerate(conn):
            ax.plot(*np.stack([xs[i], xs[j]]).T, label=label if k == 0 else None, **style)
    allx = np.concatenate([x0, np.asarray(result.x)])
    centre = 0.5 * (allx.max(0) + allx.min(0))
    half = 0.5 * float(np.max(allx.max(0) - allx.min(0))) or 1.0
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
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
