"""Element families: pure functions of one element (batching lives in :mod:`corojax.assembly`)."""

from . import beam, hexa, solid, tetra, tie

__all__ = ["beam", "hexa", "solid", "tetra", "tie"]
