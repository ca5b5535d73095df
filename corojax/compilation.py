"""Opt-in persistent compilation cache: compiled programs are stored on disk and reused by later processes.

```python
import corojax as cj
cj.enable_compilation_cache()            # ~/.cache/corojax/jax, or pass a directory
```

or, without code, ``export JAX_COMPILATION_CACHE_DIR=~/.cache/corojax/jax`` before starting Python. The cache
is JAX's own (``jax_compilation_cache_dir``): a program is found again when its computation, shapes, dtypes, JAX
version and machine are the same. Programs that call back into Python (the sparse direct solver's host callback)
are compiled but not stored by JAX. The cache directory is trusted code: do not share it with untrusted users.

**Memory maps.** Each compiled XLA:CPU program keeps its machine code in hundreds of separate memory mappings
(measured 2026-12-14, jax 0.10.2: ~660 per ``solve_static`` program of ``bend_45``), and Linux caps the mappings
of a process (``vm.max_map_count``, 65,530 by default). When they run out, LLVM cannot allocate ("LLVM
compilation error: Cannot allocate memory") and XLA crashes the process with a segmentation fault: with the
default limit, after ~100 distinct solve programs in one process (a long notebook, a parameter study over mesh
sizes, a test worker). So corojax watches the count after every compile and, once it passes half the limit,
clears JAX's compilation caches (``jax.clear_caches()``, which frees the mappings of programs no longer referenced)
at the start of its next solve, with a ``RuntimeWarning``; programs compile again on their next call.
:func:`guard_memory_maps` changes the fraction or turns the guard off; raising the limit
(``sysctl -w vm.max_map_count=262144``, as root) keeps more programs.
"""

from __future__ import annotations

import gc
import os
import warnings

import jax
from jax._src.core import trace_state_clean as _trace_state_clean  # no public equivalent in jax 0.10

__all__ = ["enable_compilation_cache", "guard_memory_maps", "memory_maps"]


def enable_compilation_cache(directory: str | os.PathLike | None = None, *, min_compile_time_s: float = 0.5) -> str:
    """Store compiled programs that took at least ``min_compile_time_s`` to compile in ``directory`` (default
    ``$XDG_CACHE_HOME/corojax/jax`` or ``~/.cache/corojax/jax``). Call it before the first solve. Returns the
    directory used."""
    if directory is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        directory = os.path.join(base, "corojax", "jax")
    directory = os.fspath(directory)
    os.makedirs(directory, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", directory)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return directory


# --------------------------------------------------------------------------------------------------------------
# Memory-map guard (see the module docstring)
# --------------------------------------------------------------------------------------------------------------

_BACKEND_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"  # jax._src.dispatch.BACKEND_COMPILE_EVENT
# a program loaded from the persistent compilation cache (enable_compilation_cache) holds its mappings as well
_CACHE_RETRIEVAL_EVENT = "/jax/compilation_cache/cache_retrieval_time_sec"  # jax._src.compiler


class _MapGuard:
    fraction: float | None = 0.5  # clear the caches once the mappings pass this fraction of vm.max_map_count
    seen: int = 0  # mappings counted after the compile that passed the threshold; 0 = nothing to do


def memory_maps() -> tuple[int, int]:
    """``(used, limit)``: the memory mappings this process holds (lines of ``/proc/self/maps``) and the kernel's
    per-process limit (``/proc/sys/vm/max_map_count``); ``(0, 0)`` where ``/proc`` does not tell (not Linux)."""
    try:
        with open("/proc/self/maps", "rb") as f:
            used = f.read().count(b"\n")
        with open("/proc/sys/vm/max_map_count") as f:
            limit = int(f.read())
    except (OSError, ValueError):
        return 0, 0
    return used, limit


def guard_memory_maps(fraction: float | None = 0.5) -> None:
    """Clear JAX's compilation caches at the start of a corojax solve once the process holds more than
    ``fraction`` of the memory mappings Linux allows it (default 0.5); ``None`` turns the guard off."""
    if fraction is not None and not 0.0 < float(fraction) < 1.0:
        raise ValueError(f"guard_memory_maps: fraction must lie in (0, 1) or be None, got {fraction!r}")
    _MapGuard.fraction = None if fraction is None else float(fraction)
    _MapGuard.seen = 0


def _after_compile(event: str, duration: float, **kwargs) -> None:
    """``jax.monitoring`` listener: after each backend compile (or program loaded from the persistent cache),
    note when the mappings passed the threshold."""
    if event not in (_BACKEND_COMPILE_EVENT, _CACHE_RETRIEVAL_EVENT) or _MapGuard.fraction is None:
        return
    used, limit = memory_maps()
    if limit and used > _MapGuard.fraction * limit:
        _MapGuard.seen = used


def relieve_memory_maps() -> None:
    """Called at the start of every corojax solve: if a compile since the last call left the process above the
    guard's threshold, clear JAX's caches (outside any compile) and warn with the counts. Does nothing while a
    JAX transformation traces (a solve inside the user's ``jit``/``vmap``/``grad``): the next top-level solve clears."""
    if not _MapGuard.seen or _MapGuard.fraction is None or not _trace_state_clean():
        return
    before = _MapGuard.seen
    _MapGuard.seen = 0
    jax.clear_caches()
    gc.collect()
    after, limit = memory_maps()
    warnings.warn(
        f"corojax cleared JAX's compilation caches: this process held {before:,} memory mappings of the "
        f"{limit:,} Linux allows (vm.max_map_count), each compiled program holds hundreds, and XLA crashes with a "
        f"segmentation fault when they run out (now {after:,}); programs compile again on their next call. Raise "
        "the limit (sysctl -w vm.max_map_count=262144) or change the threshold with "
        "corojax.compilation.guard_memory_maps().",
        RuntimeWarning,
        stacklevel=3,
    )


jax.monitoring.register_event_duration_secs_listener(_after_compile)
