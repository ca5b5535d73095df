"""Cost of the implicit gradient of a static equilibrium against one Newton iteration (target: at most 3x).

Scene: the comb of ``benchmarks/statics_scaling.py`` (``n / 10`` cantilevers of 10 elements, each bent by ~30% of
its length). For each size: solve once, then time at the converged state, each as its own jitted function
(medians of ``--repeats`` calls, the functions timed in interleaved rounds, compile time reported apart):

- ``newton_iteration``: one iteration as ``solve_static`` runs it: tangent values (``--tangent``, default the
  exact autodiff tangent), the solve with the Newton variant of the default solver, the state update and the
  residual of the new state;
- ``implicit_grad``: ``jax.grad`` with respect to every float leaf of the Model (``eqx.filter_grad``) of the sum of
  the tip deflections of :func:`corojax.implicit.equilibrium` at the converged state: the assembly of the exact
  tangent, the residual's linearization, one transposed solve with the default solver (with refinement), the
  residual's VJP. This is what ``jax.grad`` of a function of ``solve_static`` adds to the solve;
- ``implicit_jvp``: one forward-mode direction (all ``E`` scaled together), what ``jax.jvp`` adds;
- ``solve``: the whole ``solve_static`` (for scale; divided by its Newton iterations it gives the cost of an
  iteration inside the compiled loop, without a call's dispatch: ``implicit_grad_over_iteration_in_solve``).

    python benchmarks/gradient_cost.py [--sizes 10 100 1000] [--repeats 7] [--tangent autodiff|crf] [--out FILE]

Prints machine-tagged JSON (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import corojax as cj  # noqa: E402
from _common import emit, machine  # noqa: E402
from corojax import assembly  # noqa: E402
from corojax.implicit import equilibrium  # noqa: E402
from corojax.linalg import default_solver  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from statics_scaling import build  # noqa: E402

TANGENTS = cj.tangents.BY_NAME


def _timed_compile(fn, *args):
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - t0


def measure(n: int, repeats: int, tangent) -> dict:
    model = build(n, 1.0)
    solver = default_solver()
    t0 = time.perf_counter()
    res = cj.solve_static(model, steps=4)
    jax.block_until_ready(res.x)
    first_solve = time.perf_counter() - t0
    x, q, lam = res.x, res.q, res.load_factor
    tips = jnp.asarray([i for i in range(model.n_nodes) if (i + 1) % 11 == 0])  # last node of each cantilever
    state = solver.init(model.dofs.pattern())
    newton_solver = solver.for_newton()

    def newton_iteration(model, x, q):
        values = assembly.tangent_values(model, x, q, lam, tangent)
        r = assembly.residual(model, x, q, lam)
        du = newton_solver.solve(state, values, -r)
        xn, qn = assembly.apply_increment(model, x, q, du)
        return xn, qn, assembly.residual(model, xn, qn, lam)

    def objective(model, x, q):
        xe, _ = equilibrium(model, x, q, lam, solver)
        return jnp.sum(xe[tips, 2])

    def implicit_grad(model, x, q):
        return eqx.filter_grad(objective)(model, x, q)

    def implicit_jvp(model, x, q):
        dmodel = jax.tree.map(jnp.zeros_like, model)
        dmodel = eqx.tree_at(lambda m: m.beams.section.E, dmodel, model.beams.section.E)
        return jax.jvp(lambda m: objective(m, x, q), (model,), (dmodel,))[1]

    def solve(model):
        return cj.solve_static(model, steps=4, throw=False).x

    fns = {
        "newton_iteration": (newton_iteration, (model, x, q)),
        "implicit_grad": (implicit_grad, (model, x, q)),
        "implicit_jvp": (implicit_jvp, (model, x, q)),
        "solve": (solve, (model,)),
    }
    compiled, compile_s = {}, {}
    for name, (fn, args) in fns.items():
        compiled[name], compile_s[name] = _timed_compile(fn, *args)
        jax.block_until_ready(compiled[name](*args))  # warm
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, (_, args) in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(compiled[name](*args))
            times[name].append(time.perf_counter() - t0)
    med = {name: statistics.median(v) for name, v in times.items()}
    it = med["newton_iteration"]
    return {
        "elements": int(model.beams.count),
        "free_dofs": int(model.dofs.n_free),
        "newton_iterations_of_solve": int(res.iterations.sum()),
        "ms": {name: 1e3 * v for name, v in med.items()},
        "implicit_grad_over_iteration": med["implicit_grad"] / it,
        "implicit_jvp_over_iteration": med["implicit_jvp"] / it,
        "solve_over_iteration": med["solve"] / it,
        # the iterations inside the compiled solve run without a call's dispatch: the stricter comparison
        "implicit_grad_over_iteration_in_solve": med["implicit_grad"] / (med["solve"] / int(res.iterations.sum())),
        "compile_s": compile_s,
        "first_solve_s": first_solve,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--tangent", choices=sorted(TANGENTS), default="autodiff")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = []
    for n in args.sizes:
        rows.append(measure(n, args.repeats, TANGENTS[args.tangent]))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    out = {
        "benchmark": "gradient_cost",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "platform": machine(),
        "tangent_of_the_newton_iteration": args.tangent,
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "results": rows,
    }
    emit(out, args.out)


if __name__ == "__main__":
    main()
