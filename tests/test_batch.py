"""Batches of variants in one compiled call (corojax.batch): values, failure isolation, compile once, devices."""

import os
import socket
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import statics


def _moment_model(turns):
    return cj.scenes.cantilever_end_moment(n=4, turns=turns).build()


def test_batch_matches_single_solves_and_a_failed_item_spoils_nothing():
    turns = jnp.array([0.25, 0.5, 4.0])  # four turns in two load steps without cutbacks: fails
    models = jax.vmap(_moment_model)(turns)
    assert cj.batch.batch_size(models) == 3
    res = cj.batch.solve_static(models, steps=2, max_cutbacks=0, max_iterations=8)
    assert res.x.shape == (3, 5, 3)
    np.testing.assert_array_equal(cj.batch.failed(res), [2])
    assert not bool(res.converged[2, -1])
    assert np.isfinite(np.asarray(res.x)).all()  # the failed item keeps its last converged state
    for k in (0, 1):  # the converged items reach the closed form of the CR chord polygon
        exact = cj.scenes.cantilever_end_moment_solution(4, float(turns[k]))
        np.testing.assert_allclose(res.x[k, -1], exact[-1], atol=1e-8)


def test_chunked_batch_equals_one_vmap_and_isolates_failures():
    turns = jnp.array([0.25, 4.0, 0.5, 0.3, 0.2])  # item 1 fails (as above)
    models = jax.vmap(_moment_model)(turns)
    kwargs = dict(steps=2, max_cutbacks=0, max_iterations=8)
    whole = cj.batch.solve_static(models, chunk_size=None, **kwargs)
    chunked = cj.batch.solve_static(models, chunk_size=2, **kwargs)  # 3 chunks of 2, one padding item
    assert chunked.x.shape == whole.x.shape == (5, 5, 3)
    np.testing.assert_array_equal(cj.batch.failed(chunked), [1])
    np.testing.assert_array_equal(chunked.iterations, whole.iterations)
    np.testing.assert_allclose(chunked.x, whole.x, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="chunk_size"):
        cj.batch.solve_static(models, chunk_size=0)


def test_stack_equals_vmapped_build_and_rejects_another_topology():
    values = [0.25, 0.5]
    stacked = cj.batch.stack([_moment_model(t) for t in values])
    mapped = jax.vmap(_moment_model)(jnp.array(values))
    for a, b in zip(jax.tree.leaves(stacked), jax.tree.leaves(mapped)):
        np.testing.assert_allclose(a, b, rtol=1e-15)
    np.testing.assert_allclose(cj.batch.item(stacked, 1).moment, _moment_model(0.5).moment, rtol=1e-15)
    other = cj.scenes.cantilever_end_moment(n=5).build()
    with pytest.raises(ValueError, match="another topology"):
        cj.batch.stack([_moment_model(0.25), other])
    with pytest.raises(ValueError, match="not a batched model"):
        cj.batch.batch_size(_moment_model(0.25))
    with pytest.raises(ValueError, match="throw"):
        cj.batch.solve_static(stacked, throw=True)


def test_batch_compiles_once_for_new_values(monkeypatch):
    traces = []
    real = statics.solve_static

    def counting(model, *args, **kwargs):
        traces.append(1)
        return real(model, *args, **kwargs)

    monkeypatch.setattr(statics, "solve_static", counting)
    for values in ([0.1, 0.2], [0.3, 0.15]):
        res = cj.batch.solve_static(jax.vmap(_moment_model)(jnp.array(values)), steps=1)
        assert cj.batch.failed(res).size == 0
    assert len(traces) == 1


@pytest.mark.slow  # CI time (2026-12-15: 67-73 s in a clean CI run of 28 min); see tests/conftest.py
def test_batch_simulate_varies_stiffness():
    def build(E):
        return cj.scenes.flexible_pendulum(n=2, E=E).build()

    Es = jnp.array([5e6, 2e7, -1e7])  # the last one is invalid: traced, so checked inside the compiled program
    traj = cj.batch.simulate(jax.vmap(build)(Es), 0.05, 5e-3, mass=cj.LumpedMass())
    assert traj.x.shape[:2] == (3, 11)
    assert cj.batch.failed(traj).tolist() == [2]
    assert np.asarray(traj.status == cj.RESULTS.invalid_model).tolist() == [False, False, True]
    assert not np.asarray(traj.converged[2]).any()
    single = cj.simulate(build(2e7), 0.05, 5e-3, mass=cj.LumpedMass())
    np.testing.assert_allclose(traj.x[1], single.x, rtol=0, atol=1e-12)


_SHARDED = """
import jax, jax.numpy as jnp, numpy as np, corojax as cj
build = lambda P: cj.scenes.cantilever_tip_load(n=2, load=P).build()
models = jax.vmap(build)(jnp.array([1.0, 2.0, 3.0, 4.0]))
plain = cj.batch.solve_static(models, steps=1)
split = cj.batch.solve_static(models, steps=1, devices=jax.devices())
odd = cj.batch.solve_static(cj.batch.item(models, slice(0, 3)), steps=1, devices=jax.devices())
print(len(jax.devices()), len(split.x.sharding.device_set),
      float(np.abs(np.asarray(split.x) - np.asarray(plain.x)).max()),
      float(np.abs(np.asarray(odd.x) - np.asarray(plain.x)[:3]).max()))
"""


def _run(code, env_extra, *args):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", **env_extra)
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_batch_split_across_two_local_devices():
    proc = _run(_SHARDED, {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"})
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-2000:]
    n_dev, n_used, diff, diff_odd = out.strip().splitlines()[-1].split()
    assert (n_dev, n_used) == ("2", "2")
    assert float(diff) < 1e-14 and float(diff_odd) < 1e-14  # same program per item; round-off of other batch widths


_PROCESS = """
import sys, jax
jax.config.update("jax_cpu_collectives_implementation", "gloo")
jax.distributed.initialize(coordinator_address="127.0.0.1:" + sys.argv[2], num_processes=2, process_id=int(sys.argv[1]))
import jax.numpy as jnp, numpy as np, corojax as cj
from jax.experimental import multihost_utils
build = lambda P: cj.scenes.cantilever_tip_load(n=2, load=P).build()
models = jax.vmap(build)(jnp.array([1.0, 2.0, 3.0, 4.0]))
res = cj.batch.solve_static(models, steps=1, devices=jax.devices())
tip = np.asarray(multihost_utils.process_allgather(res.x, tiled=True))[:, -1, 2]
print(len(jax.devices()), len(jax.local_devices()), *tip)
"""


@pytest.mark.slow
def test_batch_split_across_two_local_processes():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = str(s.getsockname()[1])
    procs = [_run(_PROCESS, {}, str(k), port) for k in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    tips = [float(cj.solve_static(cj.scenes.cantilever_tip_load(n=2, load=P).build(), steps=1).x[-1, 2]) for P in (1.0, 2.0, 3.0, 4.0)]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-2000:]
        fields = out.strip().splitlines()[-1].split()
        assert fields[:2] == ["2", "1"]  # two devices in all, one per process
        np.testing.assert_allclose([float(v) for v in fields[2:]], tips, rtol=1e-12)
