"""The opt-in persistent compilation cache: a second process finds the first one's compiled solve on disk."""

import json
import os
import subprocess
import sys

_SOLVE = """
import json, sys, jax
import corojax as cj
hits = []
jax.monitoring.register_event_listener(lambda name, **kw: hits.append(name) if "cache_hit" in name else None)
used = cj.enable_compilation_cache(sys.argv[1], min_compile_time_s=0.0)
res = cj.solve_static(cj.scenes.cantilever_tip_load(n=2).build(), steps=1)
print(json.dumps({"dir": used, "hits": len(hits), "tip": float(res.x[-1, 2])}))
"""


def test_second_process_reuses_the_compiled_solve(tmp_path):
    cache = tmp_path / "cache"
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", _SOLVE, str(cache)], capture_output=True, text=True, timeout=600,
                             env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        assert out.returncode == 0, out.stderr[-2000:]
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[0]["dir"] == str(cache) and any(cache.iterdir())
    assert runs[1]["hits"] > runs[0]["hits"]  # (a first process may already hit programs it compiled twice)
    assert runs[0]["tip"] == runs[1]["tip"]


# --------------------------------------------------------------------------------------------------------------
# Memory-map guard: every compiled XLA:CPU program holds hundreds of memory mappings; when the process runs out
# of them (vm.max_map_count) XLA segfaults inside its compile. corojax clears JAX's caches before that.
# --------------------------------------------------------------------------------------------------------------

import warnings  # noqa: E402

import jax  # noqa: E402
import pytest  # noqa: E402

import corojax as cj  # noqa: E402
from corojax import compilation  # noqa: E402

_linux = pytest.mark.skipif(compilation.memory_maps() == (0, 0), reason="no /proc/self/maps (not Linux)")


@_linux
def test_memory_maps_count_the_process_mappings():
    import mmap  # noqa: PLC0415

    used, limit = compilation.memory_maps()
    assert 0 < used < limit
    hold = [mmap.mmap(-1, 4096, prot=mmap.PROT_READ if k % 2 else mmap.PROT_READ | mmap.PROT_WRITE) for k in range(200)]
    assert compilation.memory_maps()[0] >= used + 190  # alternating protections: the kernel cannot merge them
    del hold


def test_guard_fraction_must_lie_in_the_open_unit_interval():
    for bad in (0.0, 1.0, -0.5, 2.0):
        with pytest.raises(ValueError, match="fraction"):
            compilation.guard_memory_maps(bad)
    assert compilation._MapGuard.fraction == 0.5  # unchanged by the refusals


@_linux
def test_guard_clears_the_caches_at_the_next_solve_after_a_compile_passed_the_threshold():
    compiles = []

    def count(event, duration, **kwargs):
        if event == compilation._BACKEND_COMPILE_EVENT:
            compiles.append(event)

    jax.monitoring.register_event_duration_secs_listener(count)
    model = cj.scenes.cantilever_tip_load(n=3).build()
    try:
        first = cj.solve_static(model, steps=1)  # compiles (or reuses a program of another test)
        compilation.guard_memory_maps(1e-6)  # any process is above this
        n0 = len(compiles)
        jax.jit(lambda x: 2.0 * x + 1.0)(jax.numpy.arange(3.0))  # a compile: the listener notes the count
        assert len(compiles) > n0 and compilation._MapGuard.seen > 0
        jax.jit(lambda x: compilation.relieve_memory_maps() or x)(1.0)  # while tracing: nothing cleared
        assert compilation._MapGuard.seen > 0
        n1 = len(compiles)
        with pytest.warns(RuntimeWarning, match=r"cleared JAX's compilation caches: .* vm\.max_map_count"):
            again = cj.solve_static(model, steps=1)
        n2 = len(compiles)
        assert n2 > n1  # the cleared solve program compiled again
        assert compilation._MapGuard.seen > 0  # ... and those compiles are above the tiny threshold too
        compilation.guard_memory_maps(None)  # off: no clearing, no warning, no count
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            cj.solve_static(model, steps=1)
        assert compilation._MapGuard.seen == 0 and len(compiles) == n2  # nothing compiled again
    finally:
        compilation.guard_memory_maps(0.5)
        jax.monitoring.unregister_event_duration_listener(count)
    assert float(again.x[-1, 2]) == float(first.x[-1, 2])


# A process close to the limit: the mappings left for XLA are filled up to `limit - headroom` with anonymous
# pages, then two distinct solve programs are compiled (measured: +885, +781 mappings). Without the guard the
# second compile runs out and XLA crashes with a segfault; with it, the second solve first clears the first program.
_NEAR_THE_LIMIT = """
import mmap, sys
import scipy.linalg, scipy.sparse  # loaded before the fill (their import needs mappings too)
import corojax as cj
from corojax import compilation
compilation.guard_memory_maps(None if sys.argv[1] == "off" else 0.5)
used, limit = compilation.memory_maps()
hold = [mmap.mmap(-1, 4096, prot=mmap.PROT_READ if k % 2 else mmap.PROT_READ | mmap.PROT_WRITE)
        for k in range(limit - int(sys.argv[2]) - used)]
print("filled", compilation.memory_maps(), flush=True)
for n in range(1, 3):
    res = cj.solve_static(cj.scenes.cantilever_tip_load(n=n).build(), steps=1, linear_solver=cj.Dense())
    print(n, bool(res.converged), compilation.memory_maps()[0], flush=True)
print("done")
"""


def _near_the_limit(guard: str):
    # without the test run's persistent compilation cache (tests/conftest.py): reading and writing it takes
    # mappings of its own (measured: the first compile then ran out 995 mappings below the limit)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}
    return subprocess.run([sys.executable, "-c", _NEAR_THE_LIMIT, guard, "1000"], capture_output=True, text=True,
                          timeout=600, env={**env, "OPENBLAS_NUM_THREADS": "1"})


@pytest.mark.slow  # CI time (2026-12-22): a clean CI run took 34 min; the guard's clearing test stays
@_linux
def test_guard_keeps_a_process_near_the_memory_map_limit_alive():
    out = _near_the_limit("on")
    assert out.returncode == 0, out.stdout[-1000:] + out.stderr[-3000:]
    lines = out.stdout.strip().splitlines()
    assert lines[-1] == "done" and all(line.split()[1] == "True" for line in lines[1:-1])
    assert out.stderr.count("cleared JAX's compilation caches") >= 1


@pytest.mark.slow
@_linux
def test_without_the_guard_xla_crashes_near_the_memory_map_limit():
    out = _near_the_limit("off")
    assert out.returncode != 0 and "done" not in out.stdout  # measured 2026-12-14, jax 0.10.2: SIGSEGV (-11)
