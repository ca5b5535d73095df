"""Test configuration: float64 on, strict dtype promotion, rank promotion raises (see shared/style.md).

jaxtyping shape checks run through the jaxtyping pytest plugin (``--jaxtyping-packages`` in pyproject.toml).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

# The longest files (mostly compile time) go first, so that with `-n 2 --dist loadfile` the two workers do not end
# with one long file running alone (xdist keeps this order only with --no-loadscope-reorder, set in
# pyproject.toml; by default it sorts files by their number of tests). Order of the rest unchanged.
_LONG_FIRST = (
    "test_dynamics_hht.py",
    "test_diffrax.py",
    "test_dynamics_midpoint.py",
    "test_notebooks.py",
    "test_solid_scene.py",
    "test_gradients.py",
    "test_batch.py",
    "test_dynamics.py",
    "test_validation.py",
    "test_float32.py",
    "test_properties.py",
)


# Tests marked `slow` (long horizons or a compiled program of their own; ~10 min together on 2 cores) are kept
# out of the default run by `-m 'not slow'` in pyproject.toml; `pytest -m slow` runs them:
#   test_diffrax.py::test_gradient_matches_finite_differences, test_dynamics_hht.py::
#   test_stiffness_damping_leaves_rigid_spin_alone, ::test_slow_load_ramp_reaches_static_solution,
#   test_dynamics_midpoint.py::test_midpoint_order_two, test_dynamics_hht.py::
#   test_prescribed_hub_spin_up_stretches_the_beam, test_diffrax.py::test_rates_match_initial_acceleration[consistent]


def pytest_collection_modifyitems(session, config, items):
    rank = {name: k for k, name in enumerate(_LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: file order kept otherwise
