"""Element families: pure functions of one element (batching lives in :mod:`corojax.assembly`)."""

from . import beam

__all__ = ["beam"]
