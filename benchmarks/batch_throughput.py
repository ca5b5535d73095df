"""Solves per second for batches of bend_45 variants: one compiled batch call vs a Python loop of single solves,
and the same batch on one process pinned to one core vs two processes pinned to one core each.

    python benchmarks/batch_throughput.py                      # B = 1, 10, 100, 1000 and the 1 vs 2 process run
    python benchmarks/batch_throughput.py --sizes 1 10 --scaling-batch 200 --out results.json --plot batch.png
    python benchmarks/batch_throughput.py --tangent crf autodiff --scaling-batch 0     # both tangents, no scaling

Variants: ``scenes.bend_45(n=8, load=P)`` with P spread over 300..600 (the published load levels), 4 load steps,
``--tangent`` (default ``crf``: ``cj.CRFTangent()``; ``autodiff``, ``symmetric``, ``exact``) and ``--solver`` (default
``auto``: the default solver, dense LU for these 48 dofs; ``dense``, ``sparse``, ``banded``: ``cj.linalg.Banded()``,
the band LU; one or more), the same settings for the loop and the batch. Why CRF by default: the batch amortizes the per-operation cost of the compiled Newton loop, which
dominates a single solve of 8 elements with the CRF tangent; the ``autodiff`` (``jax.jacfwd``) tangent costs as much per
element in a batch as alone (about 60 us per element and Newton pass, both ways), so its batch gains little
(measured in ``benchmarks/results/batch_throughput.json``). Times are medians of ``--repeats`` runs after a first
(compiling) call, whose time is reported apart as ``first_call_s``; ``*_cpu_s`` are the process CPU times of the
same runs (all threads; less disturbed than wall times when other jobs share the cores). The loop calls
``cj.solve_static`` once per variant on models built beforehand (one compiled program reused: only the per-call
dispatch and the unbatched run are timed). ``--chunk-size`` is passed to ``cj.batch.solve_static``.
``--pass-costs B`` also times the parts of one Newton pass per item (force kernel, residual, residual and tangent,
dense and band solves) in a ``B``-item ``vmap``: the floor under the batch time.

Scaling: the batch is split over two processes joined by ``jax.distributed`` (gloo collectives, 127.0.0.1),
each pinned with ``os.sched_setaffinity`` to its own core, against one process pinned to one core running the
whole batch; throughput = batch / wall time of the slowest process (the solve call itself, after compilation).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # this checkout's corojax

from _common import emit, machine, timed_runs  # noqa: E402


def loads(size: int):
    import numpy as np  # noqa: PLC0415

    return np.linspace(300.0, 600.0, size)


def build(P):
    import corojax as cj  # noqa: PLC0415

    return cj.scenes.bend_45(n=8, load=P).build()


def solver_options(tangent: str, solver: str) -> dict:
    """The keyword arguments of ``solve_static`` for ``--tangent`` and ``--solver`` (the same for batch and loop)."""
    import corojax as cj  # noqa: PLC0415

    solvers = {"auto": None, "dense": cj.Dense(), "sparse": cj.SparseDirect(), "banded": cj.linalg.Banded()}
    options = {"tangent": cj.tangents.BY_NAME[tangent]}
    if solvers[solver] is not None:
        options["linear_solver"] = solvers[solver]
    return options


def timed(fn, repeats: int) -> tuple[float, float, float]:
    """First call's wall time, then the median wall time and the median process CPU time of ``repeats`` calls."""
    return timed_runs(fn, repeats)[1:]


def batch_vs_loop(sizes, repeats: int, steps: int, tangent: str, solver: str, chunk_size) -> list[dict]:
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    import corojax as cj  # noqa: PLC0415

    options = solver_options(tangent, solver)
    rows = []
    for size in sizes:
        models = jax.vmap(build)(jnp.asarray(loads(size)))
        first, batch, batch_cpu = timed(
            lambda: cj.batch.solve_static(models, steps=steps, chunk_size=chunk_size, **options).x, repeats
        )
        singles = [build(float(P)) for P in loads(size)]
        loop_first, loop, loop_cpu = timed(
            lambda: [cj.solve_static(m, steps=steps, **options).x for m in singles], max(1, repeats // 2)
        )
        res = cj.batch.solve_static(models, steps=steps, chunk_size=chunk_size, **options)
        iterations = np.asarray(res.iterations).sum(axis=1)
        rows.append(
            {
                "tangent": tangent,
                "solver": solver,
                "batch": size,
                "first_call_s": first,
                "batch_s": batch,
                "batch_cpu_s": batch_cpu,
                "loop_s": loop,
                "loop_cpu_s": loop_cpu,
                "loop_first_call_s": loop_first,
                "solves_per_s_batch": size / batch,
                "solves_per_s_loop": size / loop,
                "speedup": loop / batch,
                "speedup_cpu": loop_cpu / batch_cpu,
                "newton_iterations_mean": float(iterations.mean()),
                "failed": int(cj.batch.failed(res).size),
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def worker(argv) -> None:
    """One process of the scaling run: ``--worker RANK NPROC PORT BATCH STEPS REPEATS TANGENT SOLVER``."""
    rank, nproc, port, size, steps, repeats = (int(a) for a in argv[:6])
    tangent, solver = argv[6:8]
    os.sched_setaffinity(0, {rank % os.cpu_count()})
    import jax  # noqa: PLC0415

    if nproc > 1:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(f"127.0.0.1:{port}", num_processes=nproc, process_id=rank)
    import jax.numpy as jnp  # noqa: PLC0415

    import corojax as cj  # noqa: PLC0415

    models = jax.vmap(build)(jnp.asarray(loads(size)))
    options = solver_options(tangent, solver)
    first, run, cpu = timed(
        lambda: cj.batch.solve_static(models, steps=steps, devices=jax.devices(), **options).x, repeats
    )
    print(json.dumps({"rank": rank, "first_call_s": first, "run_s": run, "cpu_s": cpu}), flush=True)


def scaling(size: int, steps: int, repeats: int, tangent: str, solver: str) -> dict:
    out = {"tangent": tangent, "solver": solver}
    for nproc in (1, 2):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        args = [str(a) for a in (nproc, port, size, steps, repeats, tangent, solver)]
        procs = [
            subprocess.Popen(
                [sys.executable, __file__, "--worker", str(rank), *args], stdout=subprocess.PIPE, text=True
            )
            for rank in range(nproc)
        ]
        reports = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
        wall = max(r["run_s"] for r in reports)
        out[f"{nproc}_process"] = {"run_s": wall, "solves_per_s": size / wall, "workers": reports}
    out["ratio"] = out["2_process"]["solves_per_s"] / out["1_process"]["solves_per_s"]
    out["batch"] = size
    return out


def plot(rows, path: str) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for tangent in dict.fromkeys(r["tangent"] for r in rows):
        sub = [r for r in rows if r["tangent"] == tangent]
        b = [r["batch"] for r in sub]
        ax.loglog(b, [r["solves_per_s_batch"] for r in sub], "o-", label=f"one batched call ({tangent})")
        ax.loglog(b, [r["solves_per_s_loop"] for r in sub], "s--", label=f"loop of single solves ({tangent})")
    ax.set_xlabel("variants of bend_45 (8 elements)")
    ax.set_ylabel("solves per second")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def pass_costs(size: int, tangent: str, repeats: int = 20) -> dict:
    """Per-item cost of the parts of one batched Newton pass over ``size`` variants (one ``vmap``, at the reference
    state, load factor 1/2): the beam force kernel alone, the assembled residual, the residual with the tangent values
    (``tangent``), and the linear solve of each solver; medians of ``repeats`` calls after a compiling one. The floor
    a batch of ``passes`` Newton passes cannot go below is ``passes`` times the residual."""
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    import corojax as cj  # noqa: PLC0415
    from corojax import assembly  # noqa: PLC0415
    from corojax.elements import beam  # noqa: PLC0415

    models = cj.batch.stack([build(P) for P in loads(size)])
    strategy = solver_options(tangent, "auto")["tangent"]

    def median_us(fn, *args):
        return 1e6 * timed(lambda: fn(*args), repeats)[1] / size

    def kernel(m):
        xe, qe = assembly._beam_state(m, m.x0, m.q0)
        return jax.vmap(beam.internal_force)(xe, qe, m.beams.reference, m.beams.section)

    half = jnp.asarray(0.5)
    both = jax.jit(jax.vmap(lambda m: assembly.residual_and_tangent(m, m.x0, m.q0, half, strategy)))
    out = {
        "batch": size,
        "tangent": tangent,
        "force_kernel_us": median_us(jax.jit(jax.vmap(kernel)), models),
        "residual_us": median_us(jax.jit(jax.vmap(lambda m: assembly.residual(m, m.x0, m.q0, half))), models),
        "residual_and_tangent_us": median_us(both, models),
    }
    r, values = both(models)
    pattern = cj.batch.item(models, 0).dofs.pattern()
    for name in ("dense", "banded"):
        solver = solver_options(tangent, name)["linear_solver"]
        state = solver.init(pattern)
        out[f"{name}_solve_us"] = median_us(jax.jit(jax.vmap(lambda v, b: solver.solve(state, v, b))), values, -r)
    return out


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(sys.argv[2:])
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 10, 100, 1000])
    parser.add_argument("--scaling-batch", type=int, default=1000, help="0 skips the 1 vs 2 process run")
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tangent", nargs="+", choices=["crf", "autodiff", "symmetric", "exact"], default=["crf"],
                        help="one or more; the scaling run uses the first")
    parser.add_argument("--solver", nargs="+", choices=["auto", "dense", "sparse", "banded"], default=["auto"],
                        help="one or more; the scaling run uses the first")
    parser.add_argument("--chunk-size", type=int, default=None,
                        help="cj.batch.solve_static's chunk_size (default: its default; 0: one vmap)")
    parser.add_argument("--pass-costs", type=int, default=0, metavar="B",
                        help="also time the parts of one Newton pass per item of a B-item vmap (0: skip)")
    parser.add_argument("--out")
    parser.add_argument("--plot")
    args = parser.parse_args()
    import corojax as cj  # noqa: PLC0415

    chunk_size = cj.batch.DEFAULT_CHUNK_SIZE if args.chunk_size is None else (args.chunk_size or None)
    rows = []
    for tangent in args.tangent:
        for solver in args.solver:
            rows += batch_vs_loop(args.sizes, args.repeats, args.steps, tangent, solver, chunk_size)
    report = {
        "benchmark": "batch_throughput",
        "machine": machine(),
        "settings": {"steps": args.steps, "repeats": args.repeats, "solver": args.solver, "chunk_size": chunk_size},
        "rows": rows,
    }
    if args.pass_costs:
        report["pass_costs"] = pass_costs(args.pass_costs, args.tangent[0])
    if args.scaling_batch:
        report["scaling"] = scaling(args.scaling_batch, args.steps, args.repeats, args.tangent[0], args.solver[0])
        report["scaling"]["load_average_after"] = os.getloadavg()
    emit(report, args.out)
    if args.plot:
        plot(report["rows"], args.plot)


if __name__ == "__main__":
    main()
