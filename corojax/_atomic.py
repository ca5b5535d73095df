"""Atomic file writes shared by :mod:`corojax.io`, :mod:`corojax.results` and :mod:`corojax.scene_file`."""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path


def _create_temporary(path: Path) -> str:
    """Create an empty file next to ``path`` (same suffix) with the mode ``open()`` gives a new file (``0o666`` less
    the umask, applied by the kernel; ``mkstemp`` would make it ``0o600``) and return its name."""
    for _ in range(100):
        tmp = os.path.join(path.parent, f".{path.stem}.{secrets.token_hex(4)}{path.suffix}")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"no free temporary name next to {path}")


def atomic_write(path: str | os.PathLike, write) -> Path:
    """``write(tmp)`` to a temporary file ``tmp`` (a str, same folder and suffix as ``path``), flush it to disk,
    give it the mode of the file it replaces (a new file keeps the mode ``open()`` would give), then rename it onto
    ``path``. On any failure the temporary file is removed and an existing ``path`` is left as it was. Returns
    ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _create_temporary(path)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        if path.exists():
            os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path
