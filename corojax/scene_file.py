"""Scene files: a documented TOML format read with the standard library's ``tomllib`` (nothing is executed).

```toml
title = "portal frame"                 # optional
gravity = [0.0, 0.0, -9.81]            # optional, world axes

[sections.column]                      # a named section: a constructor ...
shape = "rectangle"                    # rectangle (E nu width height) | circle (E nu radius)
E = 2.1e11                             #   | tube (E nu outer_radius thickness); density optional
nu = 0.3
width = 0.2
height = 0.3
density = 7850.0
[sections.raw]                         # ... or the raw constants E G A Iy Iz J (density optional); any
E = 1.0e7                              # section may add rho_A rho_Ix rho_Iy rho_Iz (mass and rotary inertias
                                       # per length, instead of density times the geometry)
G = 5.0e6
A = 1.0
Iy = 0.08
Iz = 0.08
J = 0.14

[[nodes]]                              # explicit rotational nodes: x, optional q (unit, scalar first) and name
name = "base"
x = [0.0, 0.0, 0.0]
[[nodes]]                              # a block: x = [[...], ...] (q = [[...], ...] optional); point = true makes
point = true                           # point nodes (3 dofs: the nodes of solids); the block's name is a group
name = "block"                         # (NAME[k] is its k-th node)
x = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]

[[lines]]                              # n equal beams from start to end; start/end: coordinates or node refs
name = "left"
start = "base"
end = [0.0, 0.0, 3.0]
n = 6
section = "column"
up = [1.0, 0.0, 0.0]

[[polylines]]                          # one beam per segment; points: coordinates or node refs
[[arcs]]                               # circular arc: center, start (coordinates or ref), axis, angle in degrees, n
[[beams]]                              # single beams or blocks: nodes = [i, j] or connectivity = [[i, j], ...]

[materials.steel]                      # solid material: E, nu, density (optional)
E = 2.1e11
nu = 0.3
[[solids]]                             # element = tetra4 | tetra10 | hexa8 | hexa20; nodes = [refs] (one element,
element = "tetra4"                     #   VTK order) or connectivity = [[refs], ...]; material
nodes = ["block[0]", "block[1]", "block[2]", "block[3]"]
material = "steel"
[[ties]]                               # rigid tie of point nodes to a rotational node; stiffness optional
node = "base"
points = ["block[0]", "block[1]", "block[2]"]

[[supports]]                           # node (or nodes = [...]) and dofs: "all" or names among x y z rx ry rz;
node = "base"                          # optional displacement = [dx, dy, dz] and rotation = [ax, ay, az] (world
dofs = "all"                           # axes, scaled by the load factor in statics: a support that moves)
[[loads]]                              # dead nodal force and moment, world axes, scaled by the load factor
node = "left[-1]"
force = [1.0e3, 0.0, 0.0]
[[line_loads]]                         # dead uniform load per metre on a named line (or nodes = [refs] along
line = "left"                          #   beams), lumped at its nodes: Scene.add_line_load
force_per_length = [0.0, 0.0, -10.0]
[[follower_loads]]                     # force and moment that turn with the node (world axes at rest)
node = "left[-1]"
force = [0.0, 0.0, -1.0e2]
[[masses]]                             # point mass and optional inertia (3 principal moments or 3x3, node axes)
[[velocities]]                         # initial v (world) and w (node axes) of a node
[rigid_velocity]                       # velocity, angular_velocity, center: a rigid initial motion of all nodes

[analysis]                             # what `corojax run FILE` does
type = "static"                        # static: steps, tangent (exact | autodiff | crf | symmetric), tol, max_iterations,
                                       #   max_cutbacks, line_search_steps, second_order (true: Chebyshev correction)
report = "left[-1]"                    # node whose displacement is summarized (default: the last node)
kinematics = "corotational"            # or "linear" (small rotations), any type: Scene.build(kinematics=...)
frame_hint = "average_y"               # or "transported_y" (beams past a half turn each), any type: Scene.build(...)
# type = "arc_length": ds, max_steps, tangent, second_order
# type = "dynamic": t_end, dt, alpha, mass (consistent | lumped), damping = {mass = a0, stiffness = a1} (Rayleigh),
#   save_every
```

**Node references** (``node``, ``start``, ``end``, ``points`` entries, ``report``): an integer id (nodes are
numbered in the order the file creates them: ``[[nodes]]`` first, then lines, polylines, arcs, beams), a node
name, or ``"NAME[k]"``, the ``k``-th node (negative from the end) of a named node block, line, polyline or arc.

Unknown keys are errors (a typo is never ignored). :func:`read` returns the :class:`~corojax.Scene` and the
analysis table; ``Scene.from_toml`` / ``Scene.to_toml`` wrap :func:`read` / :func:`write`. :func:`write` stores the
scene's exact state (explicit nodes, connectivity blocks, raw section constants), so ``read(write(scene))`` builds
the same Model; every value must then be concrete (not traced).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ._atomic import atomic_write
from .elements.beam import FRAME_HINTS
from .model import DOF_NAMES, KINEMATICS
from .sections import INERTIA_FIELDS, BeamSection

__all__ = ["read", "write", "dumps", "ANALYSES"]

ANALYSES = {
    "static": {"steps", "tangent", "tol", "increment_tol", "max_iterations", "max_cutbacks", "line_search_steps",
               "second_order"},
    "arc_length": {"ds", "max_steps", "tangent", "tol", "max_iterations", "second_order"},
    "dynamic": {"t_end", "dt", "alpha", "mass", "damping", "save_every", "tol", "max_iterations"},
}
_TOP = {"title", "gravity", "sections", "materials", "nodes", "lines", "polylines", "arcs", "beams", "solids", "ties",
        "supports", "loads", "line_loads", "follower_loads", "masses", "velocities", "rigid_velocity", "analysis"}
_KEYS = {
    "nodes": ({"x"}, {"name", "q", "point"}),
    "lines": ({"start", "end", "section"}, {"name", "n", "up"}),
    "polylines": ({"points", "section"}, {"name", "up"}),
    "arcs": ({"center", "start", "axis", "angle", "section"}, {"name", "n", "up"}),
    "beams": ({"section"}, {"nodes", "connectivity", "up"}),
    "solids": ({"element", "material"}, {"nodes", "connectivity"}),
    "ties": ({"node", "points"}, {"stiffness"}),
    "supports": (set(), {"node", "nodes", "dofs", "displacement", "rotation"}),
    "loads": ({"node"}, {"force", "moment"}),
    "follower_loads": ({"node"}, {"force", "moment"}),
    "line_loads": ({"force_per_length"}, {"line", "nodes"}),
    "masses": ({"node", "mass"}, {"inertia"}),
    "velocities": ({"node"}, {"v", "w"}),
    "rigid_velocity": (set(), {"velocity", "angular_velocity", "center"}),
}
_SHAPES = {
    "rectangle": ({"E", "nu", "width", "height"}, BeamSection.rectangle),
    "circle": ({"E", "nu", "radius"}, BeamSection.circle),
    "tube": ({"E", "nu", "outer_radius", "thickness"}, BeamSection.tube),
}
_RAW = ("E", "G", "A", "Iy", "Iz", "J")
_MATERIAL = ("E", "nu", "density")


def _solid_types() -> dict[str, type]:
    from .elements.hexa import Hexa8, Hexa20  # noqa: PLC0415
    from .elements.tetra import Tetra4, Tetra10  # noqa: PLC0415

    return {"tetra4": Tetra4, "tetra10": Tetra10, "hexa8": Hexa8, "hexa20": Hexa20}
_REF = re.compile(r"^(?P<name>[^\[\]]+)\[(?P<k>-?\d+)\]$")


def _check_keys(table: Any, where: str, required: set, optional: set) -> dict:
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table, got {type(table).__name__}")
    missing = sorted(required - table.keys())
    if missing:
        raise ValueError(f"{where}: missing key(s) {', '.join(missing)}")
    unknown = sorted(table.keys() - required - optional)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(required | optional))}")
    return table


def _section(name: str, table: Any) -> BeamSection:
    where = f"[sections.{name}]"
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table")
    shape = table.get("shape")
    optional = {"density", *INERTIA_FIELDS}
    inertia = {k: float(table[k]) for k in INERTIA_FIELDS if k in table}
    if shape is None:
        _check_keys(table, where, set(_RAW), optional)
        return BeamSection(**{k: float(table[k]) for k in (*_RAW, "density") if k in table}, **inertia)
    if shape not in _SHAPES:
        raise ValueError(f"{where}: unknown shape {shape!r}; use one of {', '.join(_SHAPES)} or the raw constants")
    keys, make = _SHAPES[shape]
    _check_keys(table, where, keys | {"shape"}, optional)
    section = make(**{k: float(v) for k, v in table.items() if k != "shape" and k not in INERTIA_FIELDS})
    return section.with_inertia(**inertia) if inertia else section


def _material(name: str, table: Any):
    from .sections import Material  # noqa: PLC0415

    where = f"[materials.{name}]"
    _check_keys(table, where, {"E", "nu"}, {"density"})
    for k, v in table.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{where}: {k} must be a number, got {v!r}")
    return Material(**{k: float(v) for k, v in table.items()})


def _is_triple(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 3 and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)


class _Reader:
    def __init__(self, data: dict):
        from .scene import Scene  # noqa: PLC0415

        self.data = data
        self.scene = Scene()
        self.names: dict[str, int] = {}  # node name -> id
        self.groups: dict[str, list[int]] = {}  # line/polyline/arc name -> node ids

    def _name(self, table: dict, where: str) -> str | None:
        name = table.get("name")
        if name is None:
            return None
        if not isinstance(name, str) or not name or "[" in name:
            raise ValueError(f"{where}: name must be a non-empty string without brackets, got {name!r}")
        if name in self.names or name in self.groups:
            raise ValueError(f"{where}: the name {name!r} is used twice")
        return name

    def ref(self, value: Any, where: str) -> int:
        """Node id of a reference (int id, node name or NAME[k])."""
        if isinstance(value, bool):
            raise ValueError(f"{where}: a node reference is an id, a name or NAME[k], got {value!r}")
        if isinstance(value, int):
            if not 0 <= value < self.scene.n_nodes:
                raise ValueError(f"{where}: unknown node id {value} (the file has created {self.scene.n_nodes} nodes so far)")
            return value
        if isinstance(value, str):
            if value in self.names:
                return self.names[value]
            m = _REF.match(value)
            if m and m["name"] in self.groups:
                ids = self.groups[m["name"]]
                k = int(m["k"])
                if not -len(ids) <= k < len(ids):
                    raise ValueError(f"{where}: {value!r} is out of range ({m['name']} has {len(ids)} nodes)")
                return ids[k]
            raise ValueError(f"{where}: unknown node reference {value!r} (names so far: {', '.join(sorted({**self.names, **self.groups})) or 'none'})")
        raise ValueError(f"{where}: a node reference is an id, a name or NAME[k], got {value!r}")

    def point(self, value: Any, where: str):
        """A node reference (int) or a coordinate triple (returned as a float list)."""
        if isinstance(value, (list, tuple)):
            if len(value) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise ValueError(f"{where}: a point is 3 numbers or a node reference, got {value!r}")
            return [float(v) for v in value]
        return self.ref(value, where)

    def node_or_new(self, p) -> int:
        return p if isinstance(p, int) else self.scene.add_node(p)

    def sections(self) -> dict[str, BeamSection]:
        table = self.data.get("sections", {})
        if not isinstance(table, dict):
            raise ValueError("[sections] must be a table of named sections")
        return {name: _section(name, t) for name, t in table.items()}

    def items(self, key: str):
        entries = self.data.get(key, [])
        if isinstance(entries, dict) and key == "rigid_velocity":
            entries = [entries]
        if not isinstance(entries, list):
            raise ValueError(f"{key} must be an array of tables ([[{key}]])")
        required, optional = _KEYS[key]
        for k, t in enumerate(entries):
            where = f"[[{key}]] #{k + 1}" if key != "rigid_velocity" else "[rigid_velocity]"
            yield where, _check_keys(t, where, required, optional)

    def build(self):
        sc, data = self.scene, self.data
        unknown = sorted(data.keys() - _TOP)
        if unknown:
            raise ValueError(f"unknown top-level key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(_TOP))}")
        secs = self.sections()

        def section(where, t):
            name = t["section"]
            if name not in secs:
                raise ValueError(f"{where}: unknown section {name!r} (defined: {', '.join(sorted(secs)) or 'none'})")
            return secs[name]

        for where, t in self.items("nodes"):
            self._nodes(where, t)
        for where, t in self.items("lines"):
            name = self._name(t, where)
            a, b = self.point(t["start"], f"{where} start"), self.point(t["end"], f"{where} end")
            ids = sc.add_beam_line(a, b, n=t.get("n", 1), section=section(where, t), up=t.get("up", (0.0, 0.0, 1.0)))
            if name:
                self.groups[name] = ids
        for where, t in self.items("polylines"):
            pts = t["points"]
            if not isinstance(pts, list) or len(pts) < 2:
                raise ValueError(f"{where}: points must list at least 2 points")
            self._chain(where, t, [self.point(p, f"{where} point {k}") for k, p in enumerate(pts)], section(where, t))
        for where, t in self.items("arcs"):
            pts = self._arc_points(where, t)
            self._chain(where, t, pts, section(where, t))
        for where, t in self.items("beams"):
            if ("nodes" in t) == ("connectivity" in t):
                raise ValueError(f"{where}: give either nodes = [i, j] or connectivity = [[i, j], ...]")
            pairs = [t["nodes"]] if "nodes" in t else t["connectivity"]
            for k, pair in enumerate(pairs):
                if not isinstance(pair, list) or len(pair) != 2:
                    raise ValueError(f"{where}: element {k} must be a pair of node references, got {pair!r}")
                i, j = (self.ref(p, f"{where} element {k}") for p in pair)
                sc.add_beam(i, j, section=section(where, t), up=t.get("up", (0.0, 0.0, 1.0)))
        self._solids()
        for where, t in self.items("ties"):
            pts = t["points"]
            if not isinstance(pts, list) or not pts:
                raise ValueError(f"{where}: points must be a non-empty list of node references")
            points = [self.ref(p, f"{where} point {k}") for k, p in enumerate(pts)]
            try:
                sc.tie(self.ref(t["node"], where), points, stiffness=t.get("stiffness"))
            except ValueError as err:
                raise ValueError(f"{where}: {err}") from None
        for where, t in self.items("supports"):
            if ("node" in t) == ("nodes" in t):
                raise ValueError(f"{where}: give either node or nodes")
            for r in [t["node"]] if "node" in t else t["nodes"]:
                try:
                    sc.fix(self.ref(r, where), t.get("dofs", "all"), displacement=t.get("displacement"),
                           rotation=t.get("rotation"))
                except ValueError as err:
                    raise ValueError(f"{where}: {err}") from None
        for where, t in self.items("loads"):
            sc.add_load(self.ref(t["node"], where), force=t.get("force", (0.0, 0.0, 0.0)), moment=t.get("moment", (0.0, 0.0, 0.0)))
        for where, t in self.items("line_loads"):
            if ("line" in t) == ("nodes" in t):
                raise ValueError(f"{where}: give either line (the name of a line, polyline or arc) or nodes")
            if "line" in t:
                if t["line"] not in self.groups:
                    raise ValueError(f"{where}: unknown line {t['line']!r} (named lines, polylines and arcs: "
                                     f"{', '.join(sorted(self.groups)) or 'none'})")
                ids = self.groups[t["line"]]
            else:
                if not isinstance(t["nodes"], list):
                    raise ValueError(f"{where}: nodes must be a list of node references")
                ids = [self.ref(r, where) for r in t["nodes"]]
            try:
                sc.add_line_load(ids, t["force_per_length"])
            except ValueError as err:
                raise ValueError(f"{where}: {err}") from None
        for where, t in self.items("follower_loads"):
            try:
                sc.add_follower_load(self.ref(t["node"], where), force=t.get("force", (0.0, 0.0, 0.0)),
                                     moment=t.get("moment", (0.0, 0.0, 0.0)))
            except ValueError as err:
                raise ValueError(f"{where}: {err}") from None
        if "gravity" in data:
            sc.add_gravity(data["gravity"])
        for where, t in self.items("masses"):
            sc.add_mass(self.ref(t["node"], where), t["mass"], t.get("inertia"))
        for where, t in self.items("velocities"):
            sc.set_velocity(self.ref(t["node"], where), t.get("v", (0.0, 0.0, 0.0)), t.get("w", (0.0, 0.0, 0.0)))
        for _, t in self.items("rigid_velocity"):
            sc.set_rigid_velocity(**t)
        analysis = _analysis(data.get("analysis", {"type": "static"}))
        if "report" in analysis:
            analysis["report"] = self.ref(analysis["report"], "[analysis] report")
        if "title" in data:
            analysis["title"] = str(data["title"])
        return sc, analysis

    def _nodes(self, where, t):
        """One [[nodes]] table: a node (x a triple) or a block (x a list of triples), rotational or point nodes."""
        sc, x, point = self.scene, t["x"], t.get("point", False)
        if not isinstance(point, bool):
            raise ValueError(f"{where}: point must be true or false, got {point!r}")
        if point and "q" in t:
            raise ValueError(f"{where}: point nodes have no orientation; remove q or point = true")
        name = self._name(t, where)
        block = isinstance(x, list) and bool(x) and all(isinstance(v, list) for v in x)
        if not block:
            i = sc.add_point(x) if point else sc.add_node(x, t.get("q"))
            if name:
                self.names[name] = i
            return
        if not all(_is_triple(v) for v in x):
            raise ValueError(f"{where}: x must be 3 numbers or a list of 3-number lists")
        if point:
            ids = sc.add_points(np.asarray(x, dtype=np.float64))
        else:
            q = t.get("q")
            if q is not None and (not isinstance(q, list) or len(q) != len(x)):
                raise ValueError(f"{where}: q must list one quaternion per node ({len(x)})")
            ids = [sc.add_node(xi, None if q is None else q[k]) for k, xi in enumerate(x)]
        if name:
            self.groups[name] = list(ids)

    def _solids(self):
        table = self.data.get("materials", {})
        if not isinstance(table, dict):
            raise ValueError("[materials] must be a table of named solid materials")
        mats = {name: _material(name, t) for name, t in table.items()}
        kinds = _solid_types()
        for where, t in self.items("solids"):
            kind = t["element"]
            if kind not in kinds:
                raise ValueError(f"{where}: element must be one of {', '.join(kinds)}, got {kind!r}")
            if t["material"] not in mats:
                raise ValueError(f"{where}: unknown material {t['material']!r} (defined: {', '.join(sorted(mats)) or 'none'})")
            if ("nodes" in t) == ("connectivity" in t):
                raise ValueError(f"{where}: give either nodes = [...] (one element) or connectivity = [[...], ...]")
            rows = [t["nodes"]] if "nodes" in t else t["connectivity"]
            n = kinds[kind].n_nodes
            if not isinstance(rows, list) or not rows:
                raise ValueError(f"{where}: connectivity must be a non-empty list of elements")
            conn = []
            for k, row in enumerate(rows):
                if not isinstance(row, list) or len(row) != n:
                    raise ValueError(f"{where}: element {k} must list {n} node references ({kind}), got {row!r}")
                conn.append([self.ref(r, f"{where} element {k}") for r in row])
            try:
                self.scene.add_solids(kinds[kind], np.asarray(conn, dtype=np.int64), material=mats[t["material"]])
            except ValueError as err:
                raise ValueError(f"{where}: {err}") from None

    def _chain(self, where, t, points, sec):
        name = self._name(t, where)
        up = t.get("up", (0.0, 0.0, 1.0))
        if all(not isinstance(p, int) for p in points):
            ids = self.scene.add_beam_polyline(np.asarray(points), section=sec, up=up)
        else:
            ids = [self.node_or_new(p) for p in points]
            for i, j in zip(ids[:-1], ids[1:]):
                self.scene.add_beam(i, j, section=sec, up=up)
        if name:
            self.groups[name] = ids

    def _arc_points(self, where, t):
        c = np.asarray(self.point(t["center"], f"{where} center"), float)
        start = self.point(t["start"], f"{where} start")
        p0 = np.asarray(self.scene._position(start) if isinstance(start, int) else start, float)
        axis = np.asarray(t["axis"], float)
        if axis.shape != (3,) or not np.linalg.norm(axis) > 0:
            raise ValueError(f"{where}: axis must be a non-zero 3-vector")
        n = t.get("n", 8)
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"{where}: n must be a positive integer")
        angle = math.radians(float(t["angle"]))
        axis = axis / np.linalg.norm(axis)
        pts = [start if isinstance(start, int) else p0.tolist()]
        K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        for k in range(1, n + 1):
            a = angle * k / n
            R = np.eye(3) + math.sin(a) * K + (1.0 - math.cos(a)) * K @ K  # Rodrigues
            pts.append((c + R @ (p0 - c)).tolist())
        return pts


def _analysis(table: Any) -> dict:
    if not isinstance(table, dict):
        raise ValueError("[analysis] must be a table")
    kind = table.get("type", "static")
    if kind not in ANALYSES:
        raise ValueError(f"[analysis] type must be one of {', '.join(ANALYSES)}, got {kind!r}")
    _check_keys(table, f"[analysis] ({kind})", {"t_end", "dt"} if kind == "dynamic" else ({"ds"} if kind == "arc_length" else set()),
                ANALYSES[kind] | {"type", "report", "kinematics", "frame_hint"})
    if table.get("kinematics", "corotational") not in KINEMATICS:
        raise ValueError(f"[analysis] kinematics must be one of {', '.join(map(repr, KINEMATICS))}, "
                         f"got {table['kinematics']!r}")
    if table.get("frame_hint", "average_y") not in FRAME_HINTS:
        raise ValueError(f"[analysis] frame_hint must be one of {', '.join(map(repr, FRAME_HINTS))}, "
                         f"got {table['frame_hint']!r}")
    if not isinstance(table.get("second_order", False), bool):
        raise ValueError(f"[analysis] second_order must be true or false, got {table['second_order']!r}")
    if kind == "dynamic" and "damping" in table:
        _check_keys(table["damping"], "[analysis] damping", set(), {"mass", "stiffness"})
    return {"type": kind, **{k: v for k, v in table.items() if k != "type"}}


def read(source: str | os.PathLike) -> tuple[Any, dict]:
    """Read a scene file (a path, or TOML text when ``source`` holds a newline) -> ``(Scene, analysis)``.

    Raises ``ValueError`` naming the problem for malformed TOML, unknown keys, bad references or bad values, and
    ``FileNotFoundError`` for a missing file."""
    if isinstance(source, str) and "\n" in source:
        text, origin = source, "<text>"
    else:
        with open(source, "rb") as f:
            raw = f.read()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(f"{source}: not a UTF-8 text file ({err})") from None
        origin = os.fspath(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{origin}: malformed TOML: {err}") from None
    try:
        return _Reader(data).build()
    except ValueError as err:
        raise ValueError(f"{origin}: {err}") from None


# ---------------------------------------------------------------------------------------------------- writing
def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not math.isfinite(f):
            raise ValueError(f"scene files hold finite numbers only, got {f}")
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise ValueError(f"cannot write {type(v).__name__} to a scene file")


def _concrete(v: Any, what: str) -> np.ndarray:
    try:
        return np.asarray(v, dtype=np.float64)
    except Exception:  # noqa: BLE001  (tracers raise several error types)
        raise ValueError(f"to_toml: {what} is a traced value; scene files hold concrete numbers") from None


def _index_of(items: list, obj) -> int:
    """Index of ``obj`` in ``items`` by identity, appended first if absent (one table per distinct object)."""
    for k, item in enumerate(items):
        if item is obj:
            return k
    items.append(obj)
    return len(items) - 1


def dumps(scene, analysis: dict | None = None) -> str:
    """The TOML text of ``scene`` (exact state: explicit nodes, connectivity blocks, raw section constants)."""
    lines: list[str] = []
    analysis = dict(analysis or {})
    if "title" in analysis:
        lines.append(f"title = {_value(analysis.pop('title'))}")
    if scene._gravity:
        lines.append(f"gravity = {_value(sum(_concrete(g, 'gravity') for g in scene._gravity))}")
    sections: list[BeamSection] = []
    blocks = [(conn, _index_of(sections, sec), up) for conn, sec, up in scene._beam_blocks]
    for k, sec in enumerate(sections):
        lines += ["", f"[sections.s{k}]"]
        for field in (*_RAW, "density", *INERTIA_FIELDS):
            value = _concrete(getattr(sec, field), f"section constant {field}")
            if value.ndim:
                raise ValueError("to_toml: per-element section arrays are not supported in scene files; use one section per block")
            if field in INERTIA_FIELDS and np.isnan(value):
                continue  # unset: from density
            lines.append(f"{field} = {_value(float(value))}")
    materials: list = []
    solids = []
    names = {v: k for k, v in _solid_types().items()}
    for element, group in scene._solid_blocks.items():
        for conn, mat in group:
            solids.append((names[element], conn, _index_of(materials, mat)))
    for k, mat in enumerate(materials):
        lines += ["", f"[materials.m{k}]"]
        for field in _MATERIAL:
            value = _concrete(getattr(mat, field), f"material constant {field}")
            if value.ndim:
                raise ValueError("to_toml: per-element material arrays are not supported in scene files; use one material per block")
            lines.append(f"{field} = {_value(float(value))}")
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    for xb, qb, point in zip(scene._x_blocks, scene._q_blocks, scene._block_point):
        xb = _concrete(xb, "node positions")
        if point:  # one block of point nodes
            lines += ["", "[[nodes]]", "point = true", f"x = {_value(xb)}"]
            continue
        for x, q in zip(xb, _concrete(qb, "node quaternions")):
            lines += ["", "[[nodes]]", f"x = {_value(x)}"]
            if not np.array_equal(q, identity):
                lines.append(f"q = {_value(q)}")
    for conn, k, up in blocks:
        lines += ["", "[[beams]]", f"connectivity = {_value(np.asarray(conn))}", f'section = "s{k}"',
                  f"up = {_value(_concrete(up, 'up vector'))}"]
    for kind, conn, k in solids:
        lines += ["", "[[solids]]", f'element = "{kind}"', f"connectivity = {_value(np.asarray(conn))}",
                  f'material = "m{k}"']
    for node, pts, stiffness in scene._ties:
        lines += ["", "[[ties]]", f"node = {node}", f"points = {_value(np.asarray(pts))}"]
        if stiffness is not None:
            c = _concrete(stiffness, "tie stiffness")
            lines.append(f"stiffness = {_value(float(c) if c.ndim == 0 else c)}")
    for node, dofs in sorted(scene._fixed.items()):
        lines += ["", "[[supports]]", f"node = {node}", f"dofs = {_value(' '.join(DOF_NAMES[d] for d in sorted(dofs)))}"]
        d, r = scene._support_motion.get(node, (None, None))
        if d is not None:
            lines.append(f"displacement = {_value(_concrete(d, 'support displacement'))}")
        if r is not None:
            lines.append(f"rotation = {_value(_concrete(r, 'support rotation'))}")
    for node, f, m in scene._loads:
        lines += ["", "[[loads]]", f"node = {node}", f"force = {_value(_concrete(f, 'force'))}",
                  f"moment = {_value(_concrete(m, 'moment'))}"]
    for node, f, m in scene._followers:
        lines += ["", "[[follower_loads]]", f"node = {node}", f"force = {_value(_concrete(f, 'follower force'))}",
                  f"moment = {_value(_concrete(m, 'follower moment'))}"]
    for node, mass, J in scene._masses:
        lines += ["", "[[masses]]", f"node = {node}", f"mass = {_value(float(_concrete(mass, 'mass')))}",
                  f"inertia = {_value(_concrete(J, 'inertia'))}"]
    for node, (v, w) in sorted(scene._velocities.items()):
        lines += ["", "[[velocities]]", f"node = {node}", f"v = {_value(_concrete(v, 'velocity'))}",
                  f"w = {_value(_concrete(w, 'angular velocity'))}"]
    if analysis:
        lines += ["", "[analysis]"] + [f"{k} = {_value(v)}" for k, v in analysis.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def write(scene, path: str | os.PathLike, analysis: dict | None = None) -> None:
    """Write ``scene`` (and an analysis table) to ``path`` atomically (temporary file, then rename)."""
    text = dumps(scene, analysis)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
