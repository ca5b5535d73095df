"""Atomic file writes shared by :mod:`corojax.io`, :mod:`corojax.results` and :mod:`corojax.scene_file`."""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path


def _default_mode() -> int:
    """``0o666`` less the process umask: the mode ``open()`` would give a new file."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write(path: str | os.PathLike, write) -> Path:
    """``write(tmp)`` to a temporary file ``tmp`` (a str, same folder and suffix as ``path``), flush it to disk,
    give it the mode of the file it replaces (a new file: ``0o666`` less the umask, as ``open()`` would, not
    ``mkstemp``'s ``0o600``), then rename it onto ``path``. On any failure the temporary file is removed and an
    existing ``path`` is left as it was. Returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        try:
            mode = stat.S_IMODE(os.stat(path).st_mode)
        except FileNotFoundError:
            mode = _default_mode()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path
