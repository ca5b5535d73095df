"""Cost of an HHT run by mass model: trace, compile and run time separately, Newton iterations.

Scene: ``cj.scenes.flexible_pendulum(n)`` (hinged soft rod swinging under gravity), HHT alpha -0.1, dt 5 ms,
``--t-end`` seconds, a row saved every 10 steps. For each mass model (``ConsistentMass``, the default, and
``LumpedMass``) one ``jax.jit`` of ``cj.simulate`` is lowered (trace), compiled, then run ``--repeats`` times
(median reported, per step). Compile and run are reported apart because a short run is compile-bound.

    python benchmarks/hht_mass_models.py [--elements 4 16] [--t-end 2.0] [--repeats 3] [--out FILE]

Prints machine-tagged JSON (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import corojax as cj  # noqa: E402
from benchmarks._common import emit, machine  # noqa: E402

DT = 0.005


def measure(n: int, mass, t_end: float, repeats: int) -> dict:
    model = cj.scenes.flexible_pendulum(n=n).build()
    run = jax.jit(lambda m: cj.simulate(m, t_end, DT, integrator=cj.HHT(alpha=-0.1), mass=mass, save_every=10,
                                        throw=False))
    t0 = time.perf_counter()
    lowered = run.lower(model)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    times = []
    for _ in range(repeats):
        s = time.perf_counter()
        traj = compiled(model)
        jax.block_until_ready(traj.x)
        times.append(time.perf_counter() - s)
    steps = round(t_end / DT)
    return {
        "elements": n,
        "mass": type(mass).__name__,
        "steps": steps,
        "trace_s": t1 - t0,
        "compile_s": t2 - t1,
        "run_ms_per_step": 1e3 * statistics.median(times) / steps,
        "newton_iterations": int(jnp.sum(traj.iterations)),
        "status_ok": bool(jnp.all(traj.converged)),
        "tip_final": [float(v) for v in traj.x[-1, -1]],
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elements", type=int, nargs="+", default=[4, 16])
    parser.add_argument("--t-end", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    rows = [measure(n, mass, args.t_end, args.repeats) for n in args.elements
            for mass in (cj.ConsistentMass(), cj.LumpedMass())]
    report = {"benchmark": "hht_mass_models", "platform": machine(), "dt": DT, "t_end": args.t_end, "results": rows}
    emit(report, args.out)
    return report


if __name__ == "__main__":
    main()
