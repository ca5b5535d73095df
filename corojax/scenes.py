"""Canonical scenes from the literature, built with the public :class:`~corojax.Scene` API.

Each function returns a Scene; its docstring gives the closed form or the published reference. The registry
``CANONICAL`` maps command-line names to these functions.
"""

from __future__ import annotations

import numpy as np

from .scene import Scene
from .sections import BeamSection

__all__ = [
    "cantilever_tip_load",
    "cantilever_end_moment",
    "cantilever_end_moment_solution",
    "bend_45",
    "BEND_45_REFERENCE",
    "euler_column",
    "toggle_frame",
    "CANONICAL",
]


def cantilever_tip_load(n: int = 4, *, length=10.0, load=None, section: BeamSection | None = None) -> Scene:
    """Straight cantilever along x (root at the origin, clamped), transverse tip force ``-P`` along z.

    Linear regime: tip deflection ``P L^3 / (3 E I)`` (exact at the nodes for cubic Hermite elements; the
    geometric nonlinearity adds a relative ``O((delta/L)^2)``). Default section 1 x 1, ``E = 1e7``, and ``P`` such
    that ``delta = 1e-4 L``.
    """
    sec = BeamSection.rectangle(E=1.0e7, nu=0.3, width=1.0, height=1.0) if section is None else section
    if load is None:
        load = 1e-4 * 3.0 * sec.E * sec.Iz / length**2
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [length, 0.0, 0.0], n=n, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, 0.0, -1.0 * load))
    return sc


def cantilever_end_moment(n: int = 10, *, turns=1.0, length=1.0, section: BeamSection | None = None) -> Scene:
    """Straight cantilever along x, clamped at the origin, world end moment ``(0, -M, 0)``, ``M = turns 2 pi EI/L``.

    It rolls up into ``turns`` full circles toward +z. For CR beams the answer is exact at the nodes: every
    element bends uniformly, so the nodes lie on the chord polygon of the circle of radius ``L / (2 pi turns)``
    (see :func:`cantilever_end_moment_solution`); node ``k`` is turned by ``2 pi turns k / n`` about ``-y``.
    Default section 0.1 x 0.1, ``E = 1e7``.
    """
    sec = BeamSection.rectangle(E=1.0e7, nu=0.0, width=0.1, height=0.1) if section is None else section
    moment = turns * 2.0 * np.pi * sec.E * sec.Iz / length
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [length, 0.0, 0.0], n=n, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], moment=(0.0, -1.0 * moment, 0.0))
    return sc


def cantilever_end_moment_solution(n: int, turns: float, length: float = 1.0) -> np.ndarray:
    """Closed-form node positions ``(n + 1, 3)`` of :func:`cantilever_end_moment` (the chord polygon).

    Each element turns by ``2 alpha = 2 pi turns / n`` and keeps its length ``L / n``; chord ``j`` points at the
    angle ``(2 j + 1) alpha`` from x toward z.
    """
    alpha = np.pi * turns / n
    angles = (2 * np.arange(n) + 1) * alpha
    seg = length / n * np.stack([np.cos(angles), np.zeros(n), np.sin(angles)], axis=1)
    return np.concatenate([np.zeros((1, 3)), np.cumsum(seg, axis=0)])


# Simo & Vu-Quoc (1986), tip coordinates at P = 300, 450, 600 in this scene's axes (root at the origin,
# initial tangent +y, bend toward +x, load along +z); the literature lists them in the same order.
BEND_45_REFERENCE = {300.0: (22.33, 58.84, 40.08), 450.0: (18.62, 52.32, 48.39), 600.0: (15.79, 47.23, 53.37)}


def bend_45(n: int = 8, *, load=600.0, radius=100.0) -> Scene:
    """Bathe-Bolourchi 45-degree bend: a circular arc of radius 100 in the x-y plane, tip load along z.

    Root clamped at the origin with initial tangent +y; the arc bends toward +x (centre ``(R, 0, 0)``), tip at
    ``(R (1 - cos 45), R sin 45, 0) = (29.29, 70.71, 0)``. Section 1 x 1, ``E = 1e7``, ``G = E / 2`` (nu = 0),
    St-Venant ``J = 0.1406`` (``GJ = 7.03e5``). Tip coordinates of Simo & Vu-Quoc (1986) are in
    ``BEND_45_REFERENCE``: ``(15.79, 47.23, 53.37)`` at P = 600.
    """
    sec = BeamSection.rectangle(E=1.0e7, nu=0.0, width=1.0, height=1.0)
    phi = np.linspace(0.0, np.pi / 4.0, n + 1)
    points = np.stack([radius * (1.0 - np.cos(phi)), radius * np.sin(phi), np.zeros_like(phi)], axis=1)
    sc = Scene()
    ids = sc.add_beam_polyline(points, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, 0.0, load))
    return sc


def euler_column(n: int = 10, *, length=1.0, imperfection=1e-3, section: BeamSection | None = None) -> Scene:
    """Cantilever column (clamped at the origin, free top at ``(0, 0, L)``) under an axial dead load.

    The load is scaled so that load factor 1 is Euler's critical load ``P_cr = pi^2 E I / (4 L^2)``; a lateral
    tip force ``imperfection * P_cr`` along x triggers the buckling mode. The equilibrium path (by
    :func:`corojax.arc_length`) rises toward ``lam = 1`` and, past buckling, follows the elastica, whose load
    grows only slowly (``P / P_cr ~ 1 + theta_tip^2 / 8``). Default section 0.02 x 0.02, ``E = 2.1e11``.
    """
    sec = BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.02, height=0.02) if section is None else section
    p_cr = np.pi**2 * sec.E * sec.Iz / (4.0 * length**2)
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [0.0, 0.0, length], n=n, section=sec, up=(1.0, 0.0, 0.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(imperfection * p_cr, 0.0, -1.0 * p_cr))
    return sc


def toggle_frame(n: int = 10, *, half_span=12.943, rise=0.386, load=100.0) -> Scene:
    """Williams' shallow toggle frame: two beams clamped at ``(-/+ half_span, 0, 0)`` meeting at an apex
    ``(0, 0, rise)`` loaded downward (``-load`` along z). Snap-through with a limit point (use
    :func:`corojax.arc_length`). Section ``E = 10.3e6``, 0.753 x 0.243 (``A = 0.183``, ``I = 9.0e-4``), inch-pound
    units as in Williams (1964).
    """
    sec = BeamSection.rectangle(E=10.3e6, nu=0.3, width=0.753, height=0.243)
    sc = Scene()
    left = sc.add_beam_line([-half_span, 0.0, 0.0], [0.0, 0.0, rise], n=n // 2, section=sec, up=(0.0, 0.0, 1.0))
    right = sc.add_beam_line(left[-1], [half_span, 0.0, 0.0], n=n - n // 2, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(left[0])
    sc.fix(right[-1])
    sc.add_load(left[-1], force=(0.0, 0.0, -1.0 * load))
    return sc


CANONICAL = {
    "cantilever-tip-load": cantilever_tip_load,
    "cantilever-end-moment": cantilever_end_moment,
    "bend-45": bend_45,
    "euler-column": euler_column,
    "toggle-frame": toggle_frame,
}
