"""Canonical scenes from the literature, built with the public :class:`~corojax.Scene` API.

Each function returns a Scene; its docstring gives the closed form or the published reference. The registry
``CANONICAL`` maps command-line names to these functions.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .scene import Scene
from .sections import BeamSection, Material

__all__ = [
    "cantilever_tip_load",
    "cantilever_end_moment",
    "cantilever_end_moment_solution",
    "bend_45",
    "BEND_45_REFERENCE",
    "euler_column",
    "toggle_frame",
    "lee_frame",
    "LEE_FRAME_LIMIT_LOAD",
    "deep_arch",
    "DEEP_ARCH_LIMIT_LOAD",
    "beck_column",
    "BECK_FLUTTER_LOAD",
    "lateral_buckling",
    "LATERAL_BUCKLING_LOAD",
    "cantilever_free_vibration",
    "CANTILEVER_BETA_L",
    "flexible_pendulum",
    "right_angle_cantilever",
    "right_angle_cantilever_load",
    "solid_cantilever",
    "timoshenko_tip_deflection",
    "CANONICAL",
    "DYNAMIC",
    "DYNAMIC_LOADS",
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


def cantilever_end_moment(
    n: int = 10, *, turns=1.0, length=1.0, section: BeamSection | None = None, up=(0.0, 0.0, 1.0)
) -> Scene:
    """Straight cantilever along x, clamped at the origin, world end moment ``(0, -M, 0)``, ``M = turns 2 pi EI/L``.

    It rolls up into ``turns`` full circles toward +z. For CR beams the answer is exact at the nodes: every
    element bends uniformly, so the nodes lie on the chord polygon of the circle of radius ``L / (2 pi turns)``
    (see :func:`cantilever_end_moment_solution`); node ``k`` is turned by ``2 pi turns k / n`` about ``-y``.
    Default section 0.1 x 0.1, ``E = 1e7``. ``up``: the beams' up vector, ``(0, 0, 1)`` (bending about the
    elements' local z axis, ``I = Iz``) or ``(0, 1, 0)`` (about their local y axis, ``I = Iy``).
    """
    sec = BeamSection.rectangle(E=1.0e7, nu=0.0, width=0.1, height=0.1) if section is None else section
    about_local_y = abs(float(up[1])) > abs(float(up[2]))
    moment = turns * 2.0 * np.pi * sec.E * (sec.Iy if about_local_y else sec.Iz) / length
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [length, 0.0, 0.0], n=n, section=sec, up=tuple(float(u) for u in up))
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


# Lee's frame: the limit load P L^2 / EI of Schweizerhof and Wriggers (1986), the value the literature quotes
LEE_FRAME_LIMIT_LOAD = 18.55


def lee_frame(n: int = 10, *, length=120.0, section: BeamSection | None = None) -> Scene:
    """Lee's frame (Lee, Manuel and Rossow 1968), the classical snap-through and snap-back benchmark: a column
    from the pinned base ``(0, 0, 0)`` up to the elbow ``(0, L, 0)`` and a beam from the elbow to the pinned end
    ``(L, L, 0)``, ``n`` elements per member (the beam's split at the load point: ``round(n / 5)`` and the rest),
    rigidly joined; a downward force (-y) at ``(L / 5, L, 0)``, scaled so that the load factor is ``P L^2 / EI``.

    The pins leave the in-plane rotation (about z) free and hold the out-of-plane dofs (``x y z rx ry``); the frame
    stays in its plane. Default section: ``L = 120``, ``E = 720``, 3 wide (out of plane) by 2 high (in plane):
    ``A = 6``, ``I = 2`` in plane (``BeamSection.rectangle``, nu = 0.3); ``section``: one section of scalars for
    both members (``EI = E Iz`` scales the load). Follow the path with
    :func:`corojax.arc_length`: the load rises to the limit point ``P L^2 / EI ~ 18.55``
    (``LEE_FRAME_LIMIT_LOAD``), then falls with a snap-back of the load point's vertical displacement, through
    zero to a second limit point below zero.

    Measured (``arc_length``, parabolic peak through the three path points around it): limit load 18.659, 18.582,
    18.563 with 10, 20, 40 elements per member (the error falls 4x per halving: extrapolated 18.557); second limit
    point -9.61, -9.46, -9.41.
    """
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"lee_frame needs at least 2 elements per member, got n={n!r}")
    sec = BeamSection.rectangle(E=720.0, nu=0.3, width=3.0, height=2.0) if section is None else section
    L = float(length)
    EI = sec.E * sec.Iz
    sc = Scene()
    column = sc.add_beam_line([0.0, 0.0, 0.0], [0.0, L, 0.0], n=n, section=sec, up=(-1.0, 0.0, 0.0))
    k = max(1, round(n / 5))
    near = sc.add_beam_line(column[-1], [L / 5.0, L, 0.0], n=k, section=sec, up=(0.0, 1.0, 0.0))
    far = sc.add_beam_line(near[-1], [L, L, 0.0], n=n - k, section=sec, up=(0.0, 1.0, 0.0))
    sc.fix(column[0], "x y z rx ry")
    sc.fix(far[-1], "x y z rx ry")
    sc.add_load(near[-1], force=(0.0, -EI / L**2, 0.0))
    return sc


# The deep hinged-clamped arch: the limit load P R^2 / EI of DaDeppo and Schmidt (1975), inextensible elastica
DEEP_ARCH_LIMIT_LOAD = 8.97


def deep_arch(n: int = 40, *, radius=100.0, opening=215.0, section: BeamSection | None = None) -> Scene:
    """DaDeppo and Schmidt's deep circular arch: radius ``R``, ``opening`` degrees (215) symmetric about the y axis,
    crown at ``(0, R, 0)``, ``n`` equal straight elements along the arc (``n`` even: a node at the crown). The end
    at ``-x`` is hinged (the in-plane rotation, about z, free; ``x y z rx ry`` held), the end at ``+x`` clamped; a
    downward force (-y) at the crown, scaled so that the load factor is ``P R^2 / EI``.

    Default section: ``E = 1.5e6``, 2 deep (in plane) by 1 (out of plane), ``BeamSection.rectangle(width=2,
    height=1)`` with the up vector out of the plane: ``EI = E Iy = 1e6``, ``EA = 3e6`` (``R / r = 173``);
    ``section``: one section of scalars (``EI = E Iy`` scales the load). Follow the path with
    :func:`corojax.arc_length`: the load rises to the limit point ``P R^2 / EI ~ 8.97`` (``DEEP_ARCH_LIMIT_LOAD``),
    with the crown moved down by about 1.15 R and toward the hinge by about 0.6 R, then falls (snap-through).

    Measured (``arc_length``, parabolic peak through the three path points around it): limit load 9.121, 9.009,
    8.980 with 20, 40, 80 elements (the error falls 3.9x per halving: extrapolated 8.971).
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 2 or n % 2:
        raise ValueError(f"deep_arch needs an even number of elements (a node at the crown), at least 2, got n={n!r}")
    if not 0.0 < float(opening) < 360.0:
        raise ValueError(f"deep_arch opening must lie strictly between 0 and 360 degrees, got {opening!r}")
    sec = BeamSection.rectangle(E=1.5e6, nu=0.3, width=2.0, height=1.0) if section is None else section
    R = float(radius)
    half = math.radians(float(opening)) / 2.0
    phi = np.linspace(-half, half, n + 1)
    points = np.stack([R * np.sin(phi), R * np.cos(phi), np.zeros_like(phi)], axis=1)
    sc = Scene()
    ids = sc.add_beam_polyline(points, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0], "x y z rx ry")
    sc.fix(ids[-1])
    sc.add_load(ids[n // 2], force=(0.0, -1.0 * sec.E * sec.Iy / R**2, 0.0))
    return sc


# Beck's column: the flutter load P L^2 / EI of a clamped-free column under a tangential follower force (Beck 1952)
BECK_FLUTTER_LOAD = 20.05


def beck_column(n: int = 20, *, length=1.0, section: BeamSection | None = None) -> Scene:
    """Beck's column: clamped at the origin, free top at ``(0, 0, L)``, a compressive follower force at the top that
    stays tangent to the column (``Scene.add_follower_load``), scaled so that the load factor is ``P L^2 / EI``. The
    straight column never buckles statically (a dead load would at ``pi^2 / 4``): its first two bending frequencies
    approach each other and merge into a complex pair, flutter, at ``P L^2 / EI = 20.05`` (``BECK_FLUTTER_LOAD``;
    Beck 1952, for an inextensible column without rotary inertia). Find it from the eigenvalues of ``M^-1 K`` at the
    loaded equilibrium (``K`` the tangent with the follower load stiffness, non-symmetric).

    Default section: 0.05 along x (the flutter plane: ``EI = E Iz``, ``up = (1, 0, 0)``) by 0.1 along y (4x stiffer),
    ``E = 1e7``, density 1000, made as Beck's model: 1000x the rectangle's area (nearly inextensible) and no rotary
    inertia of the bending (``rho_Iy = rho_Iz = 0``; ``rho_A`` that of the rectangle). ``section``: one section of
    scalars (``E Iz`` scales the load).

    Measured (``tests/test_follower_loads.py``, consistent mass): flutter at 20.386, 20.135, 20.072 with 10, 20, 40
    elements (the error falls 4x per halving: extrapolated 20.051).
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"beck_column needs at least 1 element, got n={n!r}")
    if section is None:
        r = BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.05, density=1000.0)
        section = BeamSection(E=r.E, G=r.G, A=1e3 * r.A, Iy=r.Iy, Iz=r.Iz, J=r.J, density=r.density)
        section = section.with_inertia(rho_A=r.density * r.A, rho_Iy=0.0, rho_Iz=0.0)
    L = float(length)
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [0.0, 0.0, L], n=n, section=section, up=(1.0, 0.0, 0.0))
    sc.fix(ids[0])
    sc.add_follower_load(ids[-1], force=(0.0, 0.0, -1.0 * section.E * section.Iz / L**2))
    return sc


# Michell and Prandtl's (1899) lateral-torsional buckling load P L^2 / sqrt(E Iy G J) of a cantilever under a dead
# tip force at the centroid: 2 j, with j the first zero of the Bessel function J_{-1/4} (Timoshenko and Gere, 4.013)
LATERAL_BUCKLING_LOAD = 4.0126


def lateral_buckling(n: int = 16, *, length=1.0, section: BeamSection | None = None) -> Scene:
    """A narrow cantilever that buckles sideways and twists (Michell 1899, Prandtl 1899): clamped at the origin,
    along x to ``(L, 0, 0)``, up ``(0, 0, 1)`` (the deep, stiff plane is x-z: ``E Iz``), a dead force down (-z) at
    the tip's centroid, scaled so that the load factor is ``P L^2 / sqrt(E Iy G J)``. The cantilever bends in its
    stiff plane until, at ``P L^2 / sqrt(E Iy G J) = 4.0126`` (``LATERAL_BUCKLING_LOAD``), the tangent at that
    equilibrium turns singular: the lowest mode deflects along y and twists about x. The classical load solves the
    twist equation ``phi'' + lambda^2 s^2 phi = 0`` (``s`` from the tip, ``phi'(0) = 0``, ``phi(1) = 0``) and
    neglects the deflection in the stiff plane before buckling.

    Default section (made as that model): ``E = G = 1``, ``Iy = J = 1``, ``Iz = A L^2 = 1e4``: the stiff plane and
    the axis 1e4x stiffer than the sideways bending and the torsion. ``section``: one section of scalars
    (``sqrt(E Iy G J)`` scales the load).

    Measured (``tests/test_beam_benchmarks.py``; the lowest eigenvalue of ExactTangent's symmetric part at the
    equilibrium, found by regula falsi): 4.1665, 4.0513, 4.0226 with 4, 8, 16 elements (the error falls 4x per halving:
    extrapolated 4.0130); the tangents of ``CRFTangent`` (with or without ``K_GH``) and ``SymmetricCRFTangent`` give the
    same load to 3e-7. With ``Iz = 100`` the 16-element load rises 1.09 %: the pre-buckling deflection.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"lateral_buckling needs at least 1 element, got n={n!r}")
    L = float(length)
    sec = BeamSection(E=1.0, G=1.0, A=1e4 / L**2, Iy=1.0, Iz=1e4, J=1.0) if section is None else section
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [L, 0.0, 0.0], n=n, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, 0.0, -1.0 * jnp.sqrt(sec.E * sec.Iy * sec.G * sec.J) / L**2))
    return sc


# roots of cos(bL) cosh(bL) = -1: clamped-free Euler-Bernoulli beam, omega_n = (bL)^2 sqrt(EI / (rho A L^4))
CANTILEVER_BETA_L = (1.8751040687119611, 4.6940911329741746, 7.8547574382376126, 10.995540734875467)


def _cantilever_mode(s: np.ndarray, k: int, length: float):
    """Closed-form clamped-free mode ``k`` (1-based) and its slope at ``s`` (normalized to tip value 2)."""
    b = CANTILEVER_BETA_L[k - 1] / length
    bl = b * length
    sigma = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
    phi = np.cosh(b * s) - np.cos(b * s) - sigma * (np.sinh(b * s) - np.sin(b * s))
    dphi = b * (np.sinh(b * s) + np.sin(b * s) - sigma * (np.cosh(b * s) - np.cos(b * s)))
    return phi, dphi


def cantilever_free_vibration(
    n: int = 20, *, mode: int = 1, amplitude=1e-3, length=1.0, section: BeamSection | None = None
) -> Scene:
    """Clamped-free beam along x released from its reference shape with the initial velocity of the closed-form
    bending mode ``mode`` (deflection along y), ``v(s) = amplitude * omega_k * phi_k(s) / 2`` (so the tip swings
    with amplitude ``amplitude * length`` in the linear regime) and the matching angular velocities ``phi_k'``.

    Closed form (Euler-Bernoulli): ``omega_k = (beta_k L)^2 sqrt(E Iz / (rho A L^4))`` with ``beta_k L`` in
    :data:`CANTILEVER_BETA_L` (1.8751, 4.6941, 7.8548, ...); the consistent mass includes the section's rotary
    inertia (Rayleigh beam), which lowers the frequencies by ``O((k r / L)^2)``. Default section: steel strip
    20 mm wide (z) x 10 mm high (y), ``E = 210 GPa``, ``rho = 7800``.
    """
    if not isinstance(mode, int) or not 1 <= mode <= len(CANTILEVER_BETA_L):
        raise ValueError(f"mode must be an integer in [1, {len(CANTILEVER_BETA_L)}], got {mode!r}")
    sec = BeamSection.rectangle(E=2.1e11, nu=0.3, width=0.02, height=0.01, density=7800.0) if section is None else section
    sc = Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [length, 0.0, 0.0], n=n, section=sec, up=(0.0, 1.0, 0.0))
    sc.fix(ids[0])
    omega = CANTILEVER_BETA_L[mode - 1] ** 2 * np.sqrt(float(sec.E * sec.Iz) / (float(sec.density * sec.A) * length**4))
    s = np.linspace(0.0, length, n + 1)
    phi, dphi = _cantilever_mode(s, mode, length)
    scale = 0.5 * amplitude * length * omega
    for node, p, dp in zip(ids[1:], phi[1:], dphi[1:]):
        sc.set_velocity(node, v=(0.0, scale * p, 0.0), w=(0.0, 0.0, scale * dp))
    return sc


def flexible_pendulum(
    n: int = 10, *, length=1.0, radius=0.02, E=5.0e6, density=1100.0, gravity=9.81, angle=0.0
) -> Scene:
    """A soft rod (circular section) hinged at the origin about the world y axis, released from rest along +x
    turned ``angle`` (rad) below the horizontal, and swinging under gravity (``-z``). Every float may be traced
    (a Scene built from ``jax.grad``/``vmap`` parameters).

    Defaults (a rubber-like rod, 1 m, radius 2 cm, ``E = 5 MPa``, ``rho = 1100``): pendulum frequency of the rigid
    rod ``sqrt(3 g / 2 L) = 3.84`` rad/s, first flexible (hinged-free) frequency ~10 rad/s, axial ~100 rad/s: the
    rod bends visibly while it swings, a classic test of energy conservation with large overall rotations.
    The hinge fixes ``x y z rx rz`` of node 0 (rotation about y free).
    """
    sec = BeamSection.circle(E=E, nu=0.5, radius=radius, density=density)
    sc = Scene()
    if isinstance(angle, (int, float)):
        tip = [length * math.cos(angle), 0.0, -length * math.sin(angle) if angle else 0.0]
    else:  # an array, e.g. traced
        tip = jnp.stack([length * jnp.cos(angle), jnp.zeros_like(angle), -length * jnp.sin(angle)])
    ids = sc.add_beam_line([0.0, 0.0, 0.0], tip, n=n, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0], "x y z rx rz")
    sc.add_gravity((0.0, 0.0, -gravity))
    return sc


def right_angle_cantilever(n: int = 10, *, length=10.0) -> Scene:
    """Simo and Vu-Quoc's right-angle cantilever (1988), a classical large-rotation dynamics benchmark: two
    members of ``length`` 10 (``n`` elements each), clamped at the origin, the first along y to the elbow
    ``(0, L, 0)``, the second along -x to the free tip ``(-L, L, 0)``; a unit out-of-plane force (+z) at the elbow,
    to be scaled in time by :func:`right_angle_cantilever_load` (``cj.simulate(..., load=...)``), after which the
    frame flies free (undamped, no gravity).

    Section: ``EA = 1e6``, ``EI = GJ = 1e3`` (``GA = 1e6`` of the original is not used: Euler-Bernoulli beams),
    ``rho A = 1``, ``rho I = diag(20, 10, 10)``, the inertia given apart from the stiffness geometry
    (:meth:`BeamSection.with_inertia`). The original integrates to ``t = 30`` with ``dt = 0.25``. Measured here
    (10 elements per member): HHT ``alpha = 0`` (the trapezoidal rule, not unconditionally stable on nonlinear
    rods) with ``dt = 0.25`` fails near ``t = 26``; ``alpha = -0.05`` runs through; ``alpha = 0`` with ``dt =
    0.05`` keeps the energy after the pulse (``tests/test_dynamics_hht.py``).
    """
    sec = BeamSection(E=1e6, G=5e5, A=1.0, Iy=1e-3, Iz=1e-3, J=2e-3).with_inertia(
        rho_A=1.0, rho_Ix=20.0, rho_Iy=10.0, rho_Iz=10.0
    )
    sc = Scene()
    first = sc.add_beam_line([0.0, 0.0, 0.0], [0.0, length, 0.0], n=n, section=sec, up=(1.0, 0.0, 0.0))
    sc.add_beam_line(first[-1], [-length, length, 0.0], n=n, section=sec, up=(0.0, 1.0, 0.0))
    sc.fix(first[0], "all")
    sc.add_load(first[-1], force=(0.0, 0.0, 1.0))
    return sc


def right_angle_cantilever_load(t):
    """The elbow force of :func:`right_angle_cantilever` at time ``t``: a triangle pulse ``50 t`` up to ``t = 1``,
    ``50 (2 - t)`` down to ``t = 2``, zero after (traceable)."""
    return jnp.where(t < 1.0, 50.0 * t, jnp.where(t < 2.0, 50.0 * (2.0 - t), 0.0))


CANONICAL = {
    "cantilever-tip-load": cantilever_tip_load,
    "cantilever-end-moment": cantilever_end_moment,
    "bend-45": bend_45,
    "euler-column": euler_column,
    "toggle-frame": toggle_frame,
}

# dynamic scenes for ``corojax simulate``: name -> (factory, default end time (s), default time step (s))
DYNAMIC = {
    "flexible-pendulum": (flexible_pendulum, 4.0, 0.005),
    "cantilever-free-vibration": (cantilever_free_vibration, 0.25, 2.5e-4),
    "right-angle-cantilever": (right_angle_cantilever, 30.0, 0.05),
}

# the load factors in time of the dynamic scenes whose loads vary (``corojax simulate`` passes them as ``load``);
# the others keep their loads at factor 1
DYNAMIC_LOADS = {"right-angle-cantilever": right_angle_cantilever_load}


def solid_cantilever(
    n: int = 1,
    *,
    cell: str = "hexahedron",
    length=10.0,
    width=1.0,
    force=(0.0, 0.0, -1.0e-4),
    material: Material | None = None,
    scene: Scene | None = None,
    origin=(0.0, 0.0, 0.0),
    axial: int | None = None,
):
    """Solid cantilever block ``length x width x width`` along x (``10 n x n x n`` cells of
    :func:`corojax.meshes.box`, ``cell`` any of its types; ``axial`` cells along x instead of ``10 n``), every node of the root face clamped, the tip face
    loaded by a uniform dead traction of resultant ``force`` (consistent nodal loads,
    :func:`corojax.meshes.face_weights`). Default material ``E = 1e3, nu = 0.3``. The root face's centre is at
    ``origin``; the block is added to ``scene`` when given (several blocks in one model), else to a new Scene.

    **Returns:** ``(scene, tip_nodes, tip_weights)``: the tip face's node ids and their shares of the face
    (weights summing to 1: ``sum w_a u_a`` is the face's mean displacement).
    """
    from . import meshes

    material = Material(E=1.0e3, nu=0.3) if material is None else material
    o = np.asarray(origin, dtype=np.float64)
    mesh = meshes.box(length, width, width, 10 * n if axial is None else axial, n, n, cell=cell, origin=o + [0.0, -0.5 * width, -0.5 * width])
    sc = Scene() if scene is None else scene
    ids = sc.add_mesh(mesh, material=material)
    x = mesh.points[:, 0] - o[0]
    for i in np.flatnonzero(np.isclose(x, 0.0)):
        sc.fix(int(ids[i]))
    w = meshes.face_weights(mesh, np.isclose(x, length))
    tip = np.flatnonzero(w != 0.0)
    share = w[tip] / np.sum(w)
    f = np.asarray(force, dtype=np.float64)
    for i, s_i in zip(tip, share):
        sc.add_load(int(ids[i]), force=s_i * f)
    return sc, ids[tip], share


def timoshenko_tip_deflection(P, length, width, E, nu) -> tuple[float, float]:
    """Tip deflection of a square cantilever under a tip shear force: ``(Euler-Bernoulli P L^3 / (3 E I),
    Timoshenko P L^3 / (3 E I) + P L / (k G A))`` with Cowper's ``k = 10 (1 + nu) / (12 + 11 nu)``."""
    I = width**4 / 12.0
    G = E / (2.0 * (1.0 + nu))
    k = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)
    eb = P * length**3 / (3.0 * E * I)
    return eb, eb + P * length / (k * G * width**2)
