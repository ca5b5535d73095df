"""Test configuration: float64 on, strict dtype promotion, rank promotion raises (see shared/style.md).

jaxtyping shape checks run through the jaxtyping pytest plugin (``--jaxtyping-packages`` in pyproject.toml).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")
