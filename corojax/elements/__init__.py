"""Element families: pure functions of one element (batching lives in :mod:`corojax.assembly`)."""

from . import beam, solid, tetra

__all__ = ["beam", "solid", "tetra"]
