"""Meshes in and results out, through meshio: ``.vtu`` files and ``.pvd`` time series that ParaView opens.

Written fields (per point, all nodes):

- ``displacement`` ``(n, 3)``: ``x - x0`` in world axes;
- ``rotation`` ``(n, 3)``: rotation vector (axis times angle, world axes) of the node's rotation since the
  reference state, ``q q0^-1``; zero for point nodes.

Per cell (solid elements; zero on beams): ``strain`` and ``stress`` ``(e, 6)`` at the element centroid in world
axes, components ``[xx, yy, zz, xy, yz, xz]`` (tensor shears: ParaView's symmetric-tensor order), from
:meth:`~corojax.elements.solid.AbstractSolid.strain_stress`; ``von_mises`` ``(e,)``. Per cell (beams; zero on
solids): ``section_forces_A`` and ``section_forces_B`` ``(e, 6)``, the axial force, shears, torque and bending
moments ``(N, V2, V3, T, M2, M3)`` at the beam's two ends in its axes (:func:`corojax.section_forces`).

Cell blocks: beams as ``line`` cells, then one block per solid group (``tetra``, ``tetra10``, ``hexahedron``,
``hexahedron20``: meshio's names, VTK node orders). Writes are atomic: a temporary file in the target folder,
then ``os.replace``, so a reader never sees a half-written file.
"""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import rotations as rot
from ._atomic import atomic_write
from .model import Model
from .postprocess import section_forces

__all__ = ["write_vtk", "write_pvd", "read_mesh", "to_meshio", "CELL_NAMES"]

CELL_NAMES = {"Tetra4": "tetra", "Tetra10": "tetra10", "Hexa8": "hexahedron", "Hexa20": "hexahedron20"}
"""meshio cell type of each solid element type."""

_VOIGT = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))


def _state(model: Model, result):
    if result is None:
        return model.x0, model.q0
    return result.x, result.q


def _voigt(t: Float[Array, "e 3 3"]) -> Float[Array, "e 6"]:
    return jnp.stack([t[:, i, j] for i, j in _VOIGT], axis=1)


def _von_mises(s: Float[Array, "e 3 3"]) -> Float[Array, " e"]:
    dev = s - jnp.trace(s, axis1=1, axis2=2)[:, None, None] * jnp.eye(3, dtype=s.dtype)[None] / 3.0
    return jnp.sqrt(1.5 * jnp.sum(dev * dev, axis=(1, 2)))


@eqx.filter_jit
def _fields(model: Model, x, q):
    """Rotation vectors (n, 3) and per solid group (strain (e, 6), stress (e, 6), von Mises (e,)), one compile."""
    groups = []
    for g in model.solids:
        conn = g.nodes.array
        eps, sig = jax.vmap(g.element.strain_stress)(x[conn], model.x0[conn], g.material)
        groups.append((_voigt(eps), _voigt(sig), _von_mises(sig)))
    dq = jax.vmap(lambda a, b: rot.quat_mul(a, rot.quat_conj(b)))(q, model.q0)
    beams = None if model.beams is None else section_forces(model, x, q).local
    return jax.vmap(rot.quat_log)(dq), groups, beams


def to_meshio(model: Model, x: Float[Array, "nodes 3"] | None = None, q: Float[Array, "nodes 4"] | None = None):
    """A ``meshio.Mesh`` of the model at state ``(x, q)`` (default: the reference state): points at the reference
    positions ``x0``, the fields of the module docstring."""
    import meshio

    x = model.x0 if x is None else jnp.asarray(x, model.dtype)
    q = model.q0 if q is None else jnp.asarray(q, model.dtype)
    rotation, groups, beam_forces = _fields(model, x, q)
    cells, strain, stress, mises, end_a, end_b = [], [], [], [], [], []
    if model.beams is not None:
        k = model.beams.count
        cells.append(("line", model.beams.nodes.array))
        strain.append(np.zeros((k, 6)))
        stress.append(np.zeros((k, 6)))
        mises.append(np.zeros(k))
        end_a.append(np.asarray(beam_forces[:, 0], np.float64))
        end_b.append(np.asarray(beam_forces[:, 1], np.float64))
    for g, (eps, sig, vm) in zip(model.solids, groups):
        cells.append((CELL_NAMES[g.name], g.nodes.array))
        strain.append(np.asarray(eps))
        stress.append(np.asarray(sig))
        mises.append(np.asarray(vm))
        end_a.append(np.zeros((g.count, 6)))
        end_b.append(np.zeros((g.count, 6)))
    return meshio.Mesh(
        np.asarray(model.x0, dtype=np.float64),
        cells,
        point_data={"displacement": np.asarray(x - model.x0, np.float64), "rotation": np.asarray(rotation, np.float64)},
        cell_data={"strain": strain, "stress": stress, "von_mises": mises, "section_forces_A": end_a,
                   "section_forces_B": end_b},
    )


def write_vtk(path, model: Model, result=None) -> Path:
    """Write the model at ``result``'s final state (anything with ``x`` ``(n, 3)`` and ``q`` ``(n, 4)``, e.g. a
    :class:`~corojax.StaticResult`; default: the reference state) as one VTK file (``.vtu`` unless the suffix
    names another meshio format). Returns the path."""
    import meshio

    if not isinstance(model, Model):
        raise ValueError(f"write_vtk expects a Model from Scene.build(), got {type(model).__name__}")
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".vtu")
    x, q = _state(model, result)
    if jnp.shape(x) != (model.n_nodes, 3) or jnp.shape(q) != (model.n_nodes, 4):
        raise ValueError(
            f"write_vtk: the state must have x ({model.n_nodes}, 3) and q ({model.n_nodes}, 4), got"
            f" {jnp.shape(x)} and {jnp.shape(q)} (pass one state, not a path)"
        )
    mesh = to_meshio(model, x, q)
    atomic_write(path, lambda tmp: meshio.write(tmp, mesh))
    return path


def write_pvd(path, model: Model, series) -> Path:
    """Write a time series: ``path`` (``.pvd``) indexing one ``.vtu`` per state in the folder ``<stem>_vtu``.

    ``series``: a :class:`~corojax.Trajectory` (times ``t``), a :class:`~corojax.StaticPath` or
    :class:`~corojax.ArcLengthPath` (the load factor as the time), each with ``x`` ``(T, n, 3)`` and ``q``
    ``(T, n, 4)``. Returns the ``.pvd`` path."""
    path = Path(path).with_suffix(".pvd")
    times = getattr(series, "t", None)
    if times is None:
        times = series.load_factor
    times = np.asarray(times, dtype=np.float64)
    xs, qs = series.x, series.q
    if jnp.ndim(xs) != 3 or times.shape != (jnp.shape(xs)[0],):
        raise ValueError(f"write_pvd: series must hold T states x (T, n, 3) and T times, got {jnp.shape(xs)}, {times.shape}")
    folder = path.parent / f"{path.stem}_vtu"
    entries = []
    for k, t in enumerate(times):
        name = f"{path.stem}_{k:05d}.vtu"
        write_vtk(folder / name, model, _State(xs[k], qs[k]))
        entries.append(f'    <DataSet timestep="{t:.17g}" group="" part="0" file="{folder.name}/{name}"/>')
    text = "\n".join(
        ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "  <Collection>"]
        + entries
        + ["  </Collection>", "</VTKFile>", ""]
    )
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return path


class _State:
    __slots__ = ("x", "q")

    def __init__(self, x, q):
        self.x, self.q = x, q


def read_mesh(path):
    """Read a mesh file (gmsh ``.msh``, ``.vtu``, or any format meshio reads) as a ``meshio.Mesh`` for
    :meth:`corojax.Scene.add_mesh`; meshio converts gmsh's node orders to VTK's."""
    import meshio

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"read_mesh: no such file {str(path)!r}")
    return meshio.read(path)
