"""Memory and time of reverse-mode gradients through HHT versus the number of steps (``cj.CheckpointAdjoint``).

A flexible pendulum of 2 elements (1 m, hinged, released at 0.3 rad below the horizontal), lumped mass (the
memory question does not depend on the mass model; the lumped one compiles ~4x faster), HHT alpha = -0.1
with fixed steps; the functional is the mean squared distance of the tip path (100 saved rows) to a reference
path, differentiated by ``jax.value_and_grad`` with respect to ``(E, angle)``. For every
``(steps, levels)`` a fresh subprocess compiles the gradient once (compile time apart), then times calls and
reports its peak resident set size (``resource.getrusage``, which includes compilation), the RSS growth during
the gradient calls and XLA's own buffer estimate of the compiled program (``memory_analysis``: temporaries, the
memory that reverse mode needs for the stored step linearizations). ``levels = 0`` stores every step (no
checkpoints) for comparison.

    python benchmarks/hht_gradient_memory.py [--steps 1000 10000] [--levels 2 0] [--out FILE]

Prints machine-tagged JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROWS, DT = 100, 1e-3


def child(steps: int, levels: int) -> dict:
    """One measurement in this process (run by the parent in a fresh subprocess)."""
    import resource  # noqa: PLC0415
    import time  # noqa: PLC0415

    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    sys.path.insert(0, os.path.dirname(HERE))
    import corojax as cj  # noqa: PLC0415

    def rss_mb():
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024.0

    hht = cj.HHT(alpha=-0.1, adjoint=cj.CheckpointAdjoint(levels=levels))
    t_end = steps * DT

    def misfit(theta):
        traj = cj.simulate(cj.scenes.flexible_pendulum(n=2, E=theta[0], angle=theta[1]).build(), t_end, DT, integrator=hht, save_every=steps // ROWS,
                           mass=cj.LumpedMass())
        reference = jnp.stack([jnp.cos(traj.t), jnp.zeros_like(traj.t), -jnp.sin(traj.t)], axis=1)
        return jnp.mean(jnp.sum((traj.x[:, -1] - reference) ** 2, axis=-1))

    theta = jnp.asarray([5.0e6, 0.3])
    t0 = time.perf_counter()
    compiled = jax.jit(jax.value_and_grad(misfit)).lower(theta).compile()
    compile_s = time.perf_counter() - t0
    analysis = compiled.memory_analysis()
    rss_before = rss_mb()
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        value, grad = jax.block_until_ready(compiled(theta))
        times.append(time.perf_counter() - t0)
    primal = jax.jit(misfit).lower(theta).compile()
    jax.block_until_ready(primal(theta))
    t0 = time.perf_counter()
    jax.block_until_ready(primal(theta))
    primal_s = time.perf_counter() - t0
    return {
        "steps": steps,
        "levels": levels,
        "misfit": float(value),
        "gradient": [float(g) for g in grad],
        "finite": bool(jnp.all(jnp.isfinite(grad))),
        "compile_s": compile_s,
        "gradient_s": min(times),
        "misfit_only_s": primal_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "rss_growth_during_gradient_mb": rss_mb() - rss_before,
        "xla_temp_mb": None if analysis is None else analysis.temp_size_in_bytes / 2**20,
        "xla_output_mb": None if analysis is None else analysis.output_size_in_bytes / 2**20,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--levels", type=int, nargs="+", default=[2, 0])
    parser.add_argument("--child", type=int, nargs=2, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(*args.child)))
        return
    sys.path.insert(0, HERE)
    from _common import emit, machine  # noqa: PLC0415

    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    runs = []
    for levels in args.levels:
        for steps in args.steps:
            if steps % ROWS:
                raise SystemExit(f"--steps must be multiples of {ROWS}, got {steps}")
            done = subprocess.run([sys.executable, __file__, "--child", str(steps), str(levels)], env=env,
                                  capture_output=True, text=True, check=True)
            runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
            print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    emit({"benchmark": "hht_gradient_memory", "platform": machine(), "rows": ROWS, "dt": DT,
          "elements": 2, "runs": runs}, args.out)


if __name__ == "__main__":
    main()
