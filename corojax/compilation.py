"""Opt-in persistent compilation cache: compiled programs are stored on disk and reused by later processes.

```python
import corojax as cj
cj.enable_compilation_cache()            # ~/.cache/corojax/jax, or pass a directory
```

or, without code, ``export JAX_COMPILATION_CACHE_DIR=~/.cache/corojax/jax`` before starting Python. The cache
is JAX's own (``jax_compilation_cache_dir``): a program is found again when its computation, shapes, dtypes, JAX
version and machine are the same. Programs that call back into Python (the sparse direct solver's host callback)
are compiled but not stored by JAX. The cache directory is trusted code: do not share it with untrusted users.
"""

from __future__ import annotations

import os

import jax

__all__ = ["enable_compilation_cache"]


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
