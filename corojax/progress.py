"""Progress meters for the compiled loops (load levels of ``solve_static``, saved rows of ``simulate``).

Passed as ``progress_meter=`` (as in diffrax): :class:`NoProgressMeter` (default: nothing is compiled in),
:class:`TextProgressMeter` (a percentage on stderr) or :class:`TqdmProgressMeter` (a tqdm bar; needs ``tqdm``).
The compiled loop reports the fraction done once per load level or saved row through ``jax.debug.callback``, so
the meter costs one host call per chunk, not per Newton iteration or time step. The meter is a static part of the
compiled program: switching it on compiles another program, while two meters of the same kind share one. Under
``vmap`` the meter shows the least advanced item of the batch.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["AbstractProgressMeter", "NoProgressMeter", "TextProgressMeter", "TqdmProgressMeter"]

# the meter of the running call and its display state (a module global: XLA runs host callbacks on its own threads)
_active: list = []


class AbstractProgressMeter(eqx.Module):
    """How progress is shown. Subclasses implement the host-side ``_open``, ``_show`` and ``_close``."""

    enabled = True

    def _open(self, label: str):
        raise NotImplementedError

    def _show(self, handle, fraction: float) -> None:
        raise NotImplementedError

    def _close(self, handle) -> None:
        raise NotImplementedError


class NoProgressMeter(AbstractProgressMeter):
    """Show nothing (default); no callback is compiled in."""

    enabled = False


class TextProgressMeter(AbstractProgressMeter):
    """``label: 42.0%`` on stderr, rewritten in place, at most every ``minimum_increase`` of progress."""

    minimum_increase: float = eqx.field(static=True, default=0.02)

    def _open(self, label):
        return {"label": label, "last": -1.0}

    def _show(self, handle, fraction):
        if fraction - handle["last"] >= self.minimum_increase or fraction >= 1.0 > handle["last"]:
            handle["last"] = fraction
            sys.stderr.write(f"\r{handle['label']}: {100.0 * fraction:5.1f}%")
            sys.stderr.flush()

    def _close(self, handle):
        if handle["last"] >= 0.0:
            sys.stderr.write("\n")
            sys.stderr.flush()


class TqdmProgressMeter(AbstractProgressMeter):
    """A ``tqdm`` bar (``tqdm.auto``: a widget in Jupyter), in percent."""

    def _open(self, label):
        try:
            from tqdm.auto import tqdm
        except ImportError as err:  # pragma: no cover - depends on the environment
            raise ImportError("TqdmProgressMeter needs tqdm: pip install tqdm") from err
        return tqdm(total=100.0, desc=label, unit="%", bar_format="{l_bar}{bar}| {n:.1f}/100% [{elapsed}<{remaining}]")

    def _show(self, handle, fraction):
        handle.update(100.0 * fraction - handle.n)

    def _close(self, handle):
        handle.close()


def check(meter) -> None:
    """``ValueError`` unless ``meter`` is a corojax progress meter (the ``progress_meter=`` arguments)."""
    if not isinstance(meter, AbstractProgressMeter):
        raise ValueError(f"progress_meter must be a corojax progress meter (e.g. cj.TextProgressMeter()), got {meter!r}")


def _host_update(fraction) -> None:
    """Host side of the compiled callback: forward the (least advanced) fraction to the running meter."""
    if not _active:
        return
    meter, handle = _active[-1]
    f = float(np.min(np.asarray(fraction)))
    meter._show(handle, min(max(f, 0.0), 1.0))


def report(meter: AbstractProgressMeter, fraction) -> None:
    """In compiled code: report ``fraction`` (0..1) done. Nothing is traced for a disabled meter."""
    if meter.enabled:
        jax.debug.callback(_host_update, jnp.asarray(fraction))


@contextmanager
def running(meter: AbstractProgressMeter, label: str):
    """Host side: make ``meter`` the target of :func:`report` while a call runs (then close it)."""
    if not meter.enabled:
        yield
        return
    handle = meter._open(label)
    _active.append((meter, handle))
    try:
        yield
        jax.effects_barrier()  # every callback of the call has run
    finally:
        _active.pop()
        meter._close(handle)
