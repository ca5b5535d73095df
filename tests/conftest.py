"""Test configuration: float64 on, strict dtype promotion, rank promotion raises (see shared/style.md).

jaxtyping shape checks run through the jaxtyping pytest plugin (``--jaxtyping-packages`` in pyproject.toml).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

# The longest files (mostly compile time) first. NOTE: under `-n 2 --dist loadfile` xdist re-sorts files by their
# number of tests unless `--no-loadscope-reorder` is given, so this order only holds for runs without xdist. With
# `--no-loadscope-reorder` (tried 2026-12-14) a worker crashed twice in two full runs with a segfault inside XLA's
# compile of a solve_static / arc_length program in test_statics.py, which then ran after the long dynamics files in
# the same process (test_statics.py alone passes): suspected heap corruption from an earlier test, not yet found,
# so the option is not used.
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


# Tests marked `slow` (long horizons or a compiled program of their own; ~12 min together on 2 cores) are kept
# out of the default run by `-m 'not slow'` in pyproject.toml; `pytest -m slow` runs them:
#   test_diffrax.py::test_gradient_matches_finite_differences, test_dynamics_hht.py::
#   test_stiffness_damping_leaves_rigid_spin_alone, ::test_slow_load_ramp_reaches_static_solution,
#   test_dynamics_midpoint.py::test_midpoint_order_two, test_dynamics_hht.py::
#   test_prescribed_hub_spin_up_stretches_the_beam, test_diffrax.py::test_rates_match_initial_acceleration[consistent],
#   test_dynamics.py::test_time_response_matches_modes (2026-12-14: room for the HHT gradient tests)
#   test_gradients_dynamics.py::test_stiffness_damping_gradient_matches_central_differences (c_K; ~4 min compile)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: k for k, name in enumerate(_LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: file order kept otherwise


# One persistent compilation cache per test run, shared by the xdist workers of that run (PYTEST_XDIST_TESTRUNUID is
# the same in all of them): many files compile the same programs (bend_45 solves, the canonical dynamics scenes), and
# a program one worker compiled is then loaded by the other, or by a later test of the same worker that jits a new
# wrapper of the same computation. The cache is content-addressed (computation, shapes, dtypes, JAX version, flags),
# so a hit is the program a compile would give. COROJAX_TEST_COMPILATION_CACHE=0 turns it off (e.g. to time compiles).
def _enable_run_compilation_cache():
    if os.environ.get("COROJAX_TEST_COMPILATION_CACHE", "1") == "0":
        return
    import tempfile

    run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"pid{os.getpid()}"
    directory = os.path.join(tempfile.gettempdir(), f"corojax-pytest-jax-cache-{run}")
    os.makedirs(directory, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", directory)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


_enable_run_compilation_cache()
