"""Batches: many variants of one scene (same topology, other values) in one compiled call.

A *batched model* is a :class:`~corojax.Model` whose array leaves carry one extra leading axis of size ``B``,
one entry per variant. Make one with :func:`stack` (a list of built models) or by mapping a scene builder:

```python
def build(P):                                   # any float a Scene method takes may be traced
    return cj.scenes.bend_45(n=8, load=P).build()

models = jax.vmap(build)(jnp.linspace(300.0, 600.0, 1000))    # or cj.batch.stack([build(P) for P in ...])
res = cj.batch.solve_static(models, steps=4)                 # one compiled program for all 1000
res.x[:, -1], res.status                                     # (B, 3) tip positions, (B,) statuses
cj.batch.failed(res)                                         # indices of items that did not converge
```

Every item runs to completion on its own: a failed item (divergence, singular tangent) is reported in its own
``status`` entry and does not spoil the others (the batch functions never raise on solver failure).

**Tangent.** In a batch the per-call overhead that hides a single solve's element cost is gone, so the cheaper
``tangent=cj.CRFTangent()`` wins over the default :class:`~corojax.ExactTangent` despite its extra iterations
(1,000 ``bend_45`` solves with ``linear_solver=cj.linalg.Banded()``: 0.99 s against 1.78 s, 2026-12-24).

**Devices.** ``devices=`` splits the batch across devices with ``jax.shard_map`` over a one-axis mesh named
``"batch"``: each device runs the vmapped solve on its own slice, no communication. On one CPU, make several
devices with ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` (set before JAX is imported) or
``jax.config.update("jax_num_cpu_devices", 2)``, and pin each to its own core (one XLA CPU device already
uses every core, so unpinned devices gain little). Across processes or hosts, call
``jax.distributed.initialize(...)`` in every process first and pass ``devices=jax.devices()`` (all devices of
all processes), with the same batched model built in every process; see ``benchmarks/batch_throughput.py``.
A batch size that is not a multiple of the device count is padded with copies of the first item, and the
padding is dropped from the result.

**Dense linear algebra under vmap (jaxlib 0.10.2, CPU): a deadlock to know about.** jaxlib's LAPACK kernels
(LU, Cholesky, triangular solves, ``eigh``) split a large batched call into tasks on XLA's intra-op thread pool and
wait for them. When as many such calls run at the same time as the pool has threads (two on a 2-core machine), no
thread is left to run the tasks and the program hangs with no CPU load (native stacks: both pool threads in
``jax::ParallelBatchMap`` waiting on a ``BlockingCounter``; diagnosed 2026-12-25). corojax's forward programs call
LAPACK one step after the other (each Newton correction, :func:`corojax.modes`), so their calls do not overlap, and
none of its batched programs hung in our trials (100 repeated calls of a 4-item ``solve_static`` with ``cj.Dense()``
and of its ``jax.grad``). A ``vmap`` over a program with independent dense solves can hang. A first version of
:func:`corojax.linear_buckling` (20 elements, 4 items, 100 calls per trial) hung under its own forward-mode
derivative (whose triangular solves ran beside the primal ones) and even without one in 1 of 2 trials (an LU beside
the Cholesky). The released one has one chain of LAPACK calls, and derivatives made of matrix products: no hang in 7
of 7 trials (the vmapped ``jax.jvp`` in 5, no derivative in 2) and in one trial of 60 calls of the vmapped
``jax.value_and_grad``; but a ``linear_buckling`` beside the ``jax.jvp`` of another in one vmapped program (two
independent chains) hung in 3 of 3, as the first version did in 8 of 8. Ways around it:
``linear_solver=cj.linalg.Banded()`` (no LAPACK), ``jax.lax.map`` instead of ``jax.vmap`` (each call then has a batch
of one and runs inline), or ``NPROC=1`` in the environment before JAX starts (one pool thread, no intra-op
parallelism).

**Chunks.** A batch (or a device's slice) of more than ``chunk_size`` items (default 100) runs as equal
``vmap``-ped chunks one after the other in the same program, so that a chunk's arrays stay in cache (16 % less
time per item than one ``vmap`` over 1000 ``bend_45`` solves; ``DEFAULT_CHUNK_SIZE``). ``chunk_size=None`` maps
all items at once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .compilation import relieve_memory_maps
from .model import Model

__all__ = ["stack", "batch_size", "item", "failed", "map_model", "solve_static", "simulate"]


def stack(models: Sequence[Model]) -> Model:
    """Stack built models of one topology into a batched model (leading axis ``B = len(models)``).

    Raises ``ValueError`` when the models differ in topology (element counts, connectivity, supports, dtype).
    """
    models = list(models)
    if not models:
        raise ValueError("stack needs at least one model")
    for k, m in enumerate(models):
        if not isinstance(m, Model):
            raise ValueError(f"stack expects Models from Scene.build(); item {k} is {type(m).__name__}")
    arrays0, static0 = eqx.partition(models[0], eqx.is_array)
    leaves0, treedef0 = jax.tree.flatten(arrays0)
    columns = [[leaf] for leaf in leaves0]
    for k, m in enumerate(models[1:], start=1):
        arrays, static = eqx.partition(m, eqx.is_array)
        leaves, treedef = jax.tree.flatten(arrays)
        if treedef != treedef0 or static != static0:
            raise ValueError(
                f"stack: model {k} has another topology than model 0 (element groups, connectivity, supports "
                "or dof numbering differ); a batch shares one topology and varies only values"
            )
        for j, (a, b) in enumerate(zip(leaves0, leaves)):
            if a.shape != b.shape or a.dtype != b.dtype:
                raise ValueError(
                    f"stack: model {k} has a leaf of shape {b.shape} {b.dtype} where model 0 has {a.shape} {a.dtype}"
                )
            columns[j].append(b)
    stacked = [jnp.stack(col) for col in columns]
    return eqx.combine(jax.tree.unflatten(treedef0, stacked), static0)


def batch_size(model: Model) -> int:
    """The leading axis ``B`` shared by every array leaf of a batched model (``ValueError`` otherwise)."""
    leaves = jax.tree.leaves(eqx.filter(model, eqx.is_array))
    sizes = {leaf.shape[0] if leaf.ndim else None for leaf in leaves}
    if len(sizes) != 1 or None in sizes:
        raise ValueError(
            "not a batched model: every array leaf needs the same leading batch axis (use cj.batch.stack or "
            f"jax.vmap of a function that builds the model); leading sizes found: {sorted(map(str, sizes))}"
        )
    return int(sizes.pop())


def item(tree: Any, i: int) -> Any:
    """Entry ``i`` of a batched model or result (every array leaf indexed along its leading axis)."""
    return jax.tree.map(lambda a: a[i] if eqx.is_array(a) else a, tree)


def failed(result: Any) -> np.ndarray:
    """Indices of the items of a batched result whose ``status`` is not ``successful``."""
    from .statics import RESULTS  # noqa: PLC0415

    return np.flatnonzero(np.asarray(result.status != RESULTS.successful))


# Items per vmapped chunk (map_model's default chunk_size). Measured (CPU time per item, batch of 1000 bend_45
# solves, 8 elements, CRF tangent, 2 shared cores, 2026-12-14): one vmap over all 1000 2.83 ms; chunks of 250:
# 2.50, 125: 2.33, 100: 2.37, 40: 2.35, 20: 2.51 ms. The working set of a Newton pass over 1000 items (element
# matrices, dense tangents: ~20 MB) does not stay in cache; below ~40 items per chunk the per-operation overhead
# of the compiled loop (~150 operations per pass, paid once per chunk) shows.
DEFAULT_CHUNK_SIZE = 100


def map_model(
    fn: Callable[[Model], Any],
    model: Model,
    *,
    devices: Sequence[jax.Device] | None = None,
    chunk_size: int | None = DEFAULT_CHUNK_SIZE,
) -> Any:
    """``fn`` applied to every item of a batched model in one compiled program: ``jit(vmap(fn))``, or with
    ``devices`` each device maps its own slice (``shard_map`` over the ``"batch"`` axis).

    ``fn`` takes one (unbatched) Model and returns a pytree of arrays; the result has a leading ``B`` axis.
    Compiled programs are cached on ``fn`` (by equality: pass the same function, or an ``equinox.Module``) and
    on the model's topology and shapes.

    ``chunk_size``: a batch (or a device's slice of it) of more than ``chunk_size`` items is mapped in equal
    chunks of at most that many items, one after the other (``lax.map`` over ``vmap``-ped chunks; the last one
    padded with copies of the first item, dropped from the result), so that the arrays of one chunk stay in cache
    (see ``DEFAULT_CHUNK_SIZE``); the items of a chunk also wait only for the slowest of their chunk in the
    solvers' loops. ``None``: one ``vmap`` over all items. Results agree with unchunked ones to round-off (XLA
    vectorizes arrays of other widths differently: measured 5e-14 on tip positions of 100).
    """
    size = batch_size(model)
    if chunk_size is not None and (not isinstance(chunk_size, int) or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive integer or None, got {chunk_size!r}")
    arrays, static = eqx.partition(model, eqx.is_array)
    relieve_memory_maps()
    if devices is None:
        return _vmapped(fn, arrays, static, chunk_size)
    devices = list(devices)
    pad = (-size) % len(devices)
    if pad:
        arrays = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[:1], pad, axis=0)]), arrays)
    mesh = Mesh(np.asarray(devices), ("batch",))
    arrays = jax.device_put(arrays, NamedSharding(mesh, PartitionSpec("batch")))
    out = _sharded(fn, arrays, static, mesh, chunk_size)
    if pad:
        out = jax.tree.map(lambda a: a[:size], out)
    return out


def _map_items(fn, arrays, static, chunk_size):
    """``vmap(fn)`` over the leading axis of ``arrays``, in chunks of at most ``chunk_size`` items."""
    one = jax.vmap(lambda a: fn(eqx.combine(a, static)))
    size = jax.tree.leaves(arrays)[0].shape[0]
    if chunk_size is None or size <= chunk_size:
        return one(arrays)
    chunks = -(-size // chunk_size)
    width = -(-size // chunks)  # equal chunks, the least padding
    pad = chunks * width - size
    if pad:
        arrays = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[:1], pad, axis=0)]), arrays)
    arrays = jax.tree.map(lambda a: a.reshape(chunks, width, *a.shape[1:]), arrays)
    out = jax.lax.map(one, arrays)
    return jax.tree.map(lambda a: a.reshape(chunks * width, *a.shape[2:])[:size], out)


@eqx.filter_jit
def _vmapped(fn, arrays, static, chunk_size):
    return _map_items(fn, arrays, static, chunk_size)


@eqx.filter_jit
def _sharded(fn, arrays, static, mesh, chunk_size):
    spec = PartitionSpec("batch")

    def local(a):
        return _map_items(fn, a, static, chunk_size)

    # check_vma=False: equinox's while_loops and scans inside the solvers carry no varying-axis annotations
    return jax.shard_map(local, mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False)(arrays)


class _Call(eqx.Module):
    """``func(model, *args, throw=False, **kwargs)``; hashable, so repeated batch calls reuse one program."""

    func: Callable = eqx.field(static=True)
    args: tuple
    kwargs: tuple  # sorted (name, value) pairs

    def __call__(self, model):
        return self.func(model, *self.args, throw=False, **dict(self.kwargs))


def solve_static(
    model: Model,
    steps: int = 10,
    *,
    devices: Sequence[jax.Device] | None = None,
    chunk_size: int | None = DEFAULT_CHUNK_SIZE,
    **kwargs,
):
    """:func:`corojax.solve_static` for every item of a batched model, in one compiled call.

    Takes the keyword arguments of :func:`corojax.solve_static` except ``throw`` (a batch never raises on solver
    failure: read ``status`` per item, or :func:`failed`), and ``devices``, ``chunk_size`` of :func:`map_model`.
    Returns a :class:`~corojax.StaticResult` whose leaves have a leading ``B`` axis.
    """
    from .statics import solve_static as single  # noqa: PLC0415

    _no_throw(kwargs)
    call = _Call(single, (steps,), tuple(sorted(kwargs.items())))
    return map_model(call, model, devices=devices, chunk_size=chunk_size)


def simulate(
    model: Model,
    t_end: float,
    dt: float,
    *,
    devices: Sequence[jax.Device] | None = None,
    chunk_size: int | None = DEFAULT_CHUNK_SIZE,
    **kwargs,
):
    """:func:`corojax.simulate` for every item of a batched model, in one compiled call (``throw``, ``devices``
    and ``chunk_size`` as in :func:`solve_static`). Returns a :class:`~corojax.Trajectory` whose leaves have a
    leading ``B`` axis."""
    from .dynamics import simulate as single  # noqa: PLC0415

    _no_throw(kwargs)
    call = _Call(single, (t_end, dt), tuple(sorted(kwargs.items())))
    return map_model(call, model, devices=devices, chunk_size=chunk_size)


def _no_throw(kwargs):
    if "throw" in kwargs:
        raise ValueError("batch solves never raise on solver failure; drop `throw` and read `status` per item")
