"""Structured solid meshes for tests and examples: a box and a cylinder, as ``meshio.Mesh`` objects.

Cells follow the VTK node orders that meshio and :meth:`corojax.Scene.add_mesh` use: ``"hexahedron"`` (Hexa8),
``"hexahedron20"``, ``"tetra"`` (Tetra4) and ``"tetra10"``. Tetrahedral meshes split every hexahedral cell into
six tetrahedra around its main diagonal (Kuhn's subdivision, conforming across cells). Quadratic nodes sit at the
edge midpoints. Only the points that cells use are kept (no face or body centres).
"""

from __future__ import annotations

import itertools

import numpy as np
from jaxtyping import Float, Int

__all__ = ["box", "cylinder", "face_weights", "structured_cells", "CELL_TYPES"]

CELL_TYPES = ("hexahedron", "hexahedron20", "tetra", "tetra10")

# corner offsets of a unit cell, VTK hexahedron order
_HEX_CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
_HEX20_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7))
_TET10_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))


def _kuhn_tetrahedra() -> np.ndarray:
    """The six tetrahedra (6, 4, 3) of the unit cube along the diagonal (0,0,0)-(1,1,1), all right-handed."""
    tets = []
    for perm in itertools.permutations(range(3)):
        v = [np.zeros(3, dtype=np.int64)]
        for axis in perm:
            v.append(v[-1] + np.eye(3, dtype=np.int64)[axis])
        t = np.array(v)
        if np.linalg.det((t[1:] - t[0]).astype(float)) < 0:
            t = t[[0, 2, 1, 3]]
        tets.append(t)
    return np.array(tets)


def _cells(cell: str) -> np.ndarray:
    """Node offsets of the cells of one unit cube on the doubled lattice (c, nodes, 3): corners at even offsets."""
    if cell in ("hexahedron", "hexahedron20"):
        corners = 2 * _HEX_CORNERS[None]
        edges = _HEX20_EDGES
    elif cell in ("tetra", "tetra10"):
        corners = 2 * _kuhn_tetrahedra()
        edges = _TET10_EDGES
    else:
        raise ValueError(f"cell must be one of {CELL_TYPES}, got {cell!r}")
    if cell in ("hexahedron20", "tetra10"):
        mids = np.stack([(corners[:, i] + corners[:, j]) // 2 for i, j in edges], axis=1)
        corners = np.concatenate([corners, mids], axis=1)
    return corners


def structured_cells(nx: int, ny: int, nz: int, cell: str) -> tuple[Float[np.ndarray, "p 3"], Int[np.ndarray, "c k"]]:
    """Lattice coordinates in ``[0, 1]^3`` (p, 3) and cells (c, k) of an ``nx x ny x nz`` grid of unit cubes."""
    for name, v in (("nx", nx), ("ny", ny), ("nz", nz)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    offsets = _cells(cell)  # (c, k, 3) on the doubled lattice
    shape = np.array([2 * nx + 1, 2 * ny + 1, 2 * nz + 1])
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    base = 2 * np.stack([i, j, k], axis=-1).reshape(-1, 1, 1, 3)  # (cubes, 1, 1, 3)
    lattice = (base + offsets[None]).reshape(-1, offsets.shape[1], 3)  # (cells, k, 3)
    flat = np.ravel_multi_index(tuple(lattice.reshape(-1, 3).T), tuple(shape)).reshape(lattice.shape[:2])
    used, cells = np.unique(flat, return_inverse=True)
    coords = np.stack(np.unravel_index(used, tuple(shape)), axis=1) / (shape - 1)
    return coords, cells.reshape(flat.shape)


def box(lx, ly, lz, nx: int, ny: int, nz: int, cell: str = "hexahedron", origin=(0.0, 0.0, 0.0)):
    """A box ``[0, lx] x [0, ly] x [0, lz]`` (shifted by ``origin``) of ``nx x ny x nz`` hexahedral cells, each
    split into 6 tetrahedra for ``cell="tetra"`` / ``"tetra10"``.

    **Returns:** a ``meshio.Mesh`` with one cell block of type ``cell``.
    """
    import meshio

    coords, cells = structured_cells(nx, ny, nz, cell)
    points = coords * np.array([lx, ly, lz], dtype=np.float64) + np.asarray(origin, dtype=np.float64)
    return meshio.Mesh(points, [(cell, cells)])


def cylinder(radius, length, n_radial: int, n_axial: int, cell: str = "hexahedron"):
    """A solid circular cylinder of ``radius`` along z from 0 to ``length``: a ``2 n_radial x 2 n_radial`` square
    grid of the cross-section mapped onto the disk (``(u, v) -> (u sqrt(1 - v^2/2), v sqrt(1 - u^2/2))``, which
    maps the square's boundary onto the circle), ``n_axial`` cells along the axis. Quadratic nodes follow the map,
    so their edges are curved. **Returns:** a ``meshio.Mesh``.
    """
    import meshio

    coords, cells = structured_cells(2 * n_radial, 2 * n_radial, n_axial, cell)
    u, v = 2.0 * coords[:, 0] - 1.0, 2.0 * coords[:, 1] - 1.0
    x = u * np.sqrt(1.0 - 0.5 * v**2)
    y = v * np.sqrt(1.0 - 0.5 * u**2)
    points = np.stack([radius * x, radius * y, length * coords[:, 2]], axis=1)
    return meshio.Mesh(points, [(cell, cells)])


def _face_tables(element) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Faces of an element type: (local node ids on the face, origin, ds, dt) with xi = origin + s ds + t dt."""
    nat = element.nodes_natural
    if element.n_nodes in (8, 20):  # hexahedra: xi_k = +-1, (s, t) in [-1, 1]^2
        faces = []
        for k in range(3):
            i, j = [d for d in range(3) if d != k]
            for c in (-1.0, 1.0):
                origin = np.zeros(3)
                origin[k] = c
                faces.append((np.flatnonzero(np.isclose(nat[:, k], c)), origin, np.eye(3)[i], np.eye(3)[j]))
        return faces
    # tetrahedra: (s, t) in the unit triangle
    e = np.eye(3)
    L0 = 1.0 - nat.sum(axis=1)
    return [
        (np.flatnonzero(np.isclose(nat[:, 0], 0.0)), np.zeros(3), e[1], e[2]),
        (np.flatnonzero(np.isclose(nat[:, 1], 0.0)), np.zeros(3), e[0], e[2]),
        (np.flatnonzero(np.isclose(nat[:, 2], 0.0)), np.zeros(3), e[0], e[1]),
        (np.flatnonzero(np.isclose(L0, 0.0)), e[0], e[1] - e[0], e[2] - e[0]),
    ]


def _face_rule(quad: bool, n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    t, w = np.polynomial.legendre.leggauss(n)
    if quad:
        s, r = np.meshgrid(t, t, indexing="ij")
        return np.stack([s.ravel(), r.ravel()], axis=1), np.outer(w, w).ravel()
    t, w = 0.5 * (t + 1.0), 0.5 * w  # collapsed Gauss on the unit triangle
    a, b = np.meshgrid(t, t, indexing="ij")
    wa, wb = np.meshgrid(w, w, indexing="ij")
    return np.stack([a.ravel(), ((1 - a) * b).ravel()], axis=1), (wa * wb * (1 - a)).ravel()


def face_weights(mesh, on_surface: np.ndarray) -> Float[np.ndarray, " p"]:
    """``int N_a dA`` (p,) of every mesh point over the boundary faces whose points all satisfy ``on_surface``
    ``(p,)`` bool: the consistent nodal loads of a unit uniform traction on that surface (multiply by the
    traction vector). Boundary faces are the faces of one cell only. Quadratic faces get their negative corner
    shares (Hexa20, zero for Tetra10), which the consistent load needs."""
    import jax
    import jax.numpy as jnp

    from .elements.hexa import Hexa8, Hexa20
    from .elements.tetra import Tetra4, Tetra10

    types = {"tetra": Tetra4, "tetra10": Tetra10, "hexahedron": Hexa8, "hexahedron20": Hexa20}
    points = np.asarray(mesh.points, dtype=np.float64)
    on_surface = np.asarray(on_surface, dtype=bool)
    faces, counts = [], {}
    for block in mesh.cells:
        if block.type not in types:
            continue
        element = types[block.type]()
        cells = np.asarray(block.data)
        for local, origin, ds, dt in _face_tables(element):
            pts, wts = _face_rule(len(local) in (4, 8))
            xi = origin[None] + pts[:, :1] * ds[None] + pts[:, 1:] * dt[None]
            with jax.ensure_compile_time_eval():
                N = np.asarray(jax.vmap(element.shape_functions)(jnp.asarray(xi)))
                dN = np.asarray(jax.vmap(element.shape_derivatives)(jnp.asarray(xi)))
            for cell in cells:
                key = tuple(sorted(cell[local].tolist()))
                counts[key] = counts.get(key, 0) + 1
                faces.append((key, cell, local, ds, dt, wts, N, dN))
    out = np.zeros(len(points))
    for key, cell, local, ds, dt, wts, N, dN in faces:
        if counts[key] != 1 or not np.all(on_surface[cell[local]]):
            continue
        J = np.einsum("ai,gaj->gij", points[cell], dN)
        area = np.linalg.norm(np.cross(J @ ds, J @ dt), axis=1)
        np.add.at(out, cell, np.einsum("g,ga->a", wts * area, N))
    return out
