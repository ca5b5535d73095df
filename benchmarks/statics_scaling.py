"""Cost of a full nonlinear static solve versus model size (compile time reported separately).

Scene (``--structure``): a comb of 10-element cantilevers or a grillage, in the nonlinear regime (see ``build``). For each N: build time, first call (trace + compile + run), then the median of
repeated calls with new load values (no recompilation), Newton iterations, and time per iteration.

    python benchmarks/statics_scaling.py [--sizes 10 100 1000 10000 100000] [--tangent crf] [--plot FILE]
    python benchmarks/statics_scaling.py --breakdown 100000 [--tangent crf] [--repeats 5]

``--breakdown N`` instead times the parts of one Newton iteration at one size, each as its own jitted call on a
bent state (medians of ``--repeats`` calls): the residual, the element forces alone (no scatter), the tangent
values (element tangents + assembly) and the element tangents alone, residual and tangent values together (one
pass of the kernels: what each Newton pass evaluates), the linear solve with the default solver
and with ``SparseDirect(refine=False)``, the state update; plus the compile time of the one-element force and
tangent functions (``jax.jit(...).lower(...).compile()``).

Prints machine-tagged JSON (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# measure the checkout this script is in, not whichever corojax the environment has installed (editable installs
# of another worktree come first otherwise: a script's sys.path starts with its own folder)
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402

import corojax as cj  # noqa: E402
from _common import emit, machine  # noqa: E402

TANGENTS = cj.tangents.BY_NAME


def build(n: int, load_scale: float, structure: str = "comb"):
    """A model of about ``n`` elements.

    ``comb``: ``n / 10`` cantilevers of 10 elements (length 1, section 0.05 x 0.05, E = 1e7), clamped side by side,
    each with a tip load that bends it by ~30% of its length: the conditioning does not change with ``n``, so
    every size needs the same Newton iterations and the time per iteration shows the cost of the kernels,
    assembly and sparse solve alone. ``grid``: a square grillage of beams in the x-y plane (spacing 1), clamped
    along x = 0, vertical loads on the opposite edge (a plate-like lattice; the sparse factorization has 2D fill).
    """
    sec = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.05, height=0.05)
    EI = float(sec.E * sec.Iz)
    sc = cj.Scene()
    if structure == "comb":
        for k in range(max(n // 10, 1)):
            ids = sc.add_beam_line([0.0, 0.2 * k, 0.0], [1.0, 0.2 * k, 0.0], n=10, section=sec)
            sc.fix(ids[0])
            sc.add_load(ids[-1], force=(0.0, 0.0, -load_scale * 0.4 * 3.0 * EI))
    else:
        m = max(int(round((np.sqrt(1 + 2 * n) - 1) / 2)), 1)  # 2 m (m + 1) elements
        ids = np.array([[sc.add_node([float(i), float(j), 0.0]) for j in range(m + 1)] for i in range(m + 1)])
        for i in range(m + 1):
            for j in range(m + 1):
                if i < m:
                    sc.add_beam(int(ids[i, j]), int(ids[i + 1, j]), sec)
                if j < m:
                    sc.add_beam(int(ids[i, j]), int(ids[i, j + 1]), sec)
        for j in range(m + 1):
            sc.fix(int(ids[0, j]))
            sc.add_load(int(ids[m, j]), force=(0.0, 0.0, -load_scale * 0.1 * 3.0 * EI / m**2))
    return sc.build()


def run(n: int, tangent: str, repeats: int, structure: str, steps: int) -> dict:
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    model = build(n, 1.0, structure)
    t_build = time.perf_counter() - t0
    solver = cj.linalg.default_solver()
    kwargs = dict(steps=steps, tangent=TANGENTS[tangent], linear_solver=solver, throw=False)
    t0 = time.perf_counter()
    res = cj.solve_static(model, **kwargs)
    res.x.block_until_ready()
    t_first = time.perf_counter() - t0
    times, iters = [], []
    for k in range(repeats):
        m = build(n, 1.0 + 0.01 * (k + 1), structure)
        t0 = time.perf_counter()
        r = cj.solve_static(m, **kwargs)
        r.x.block_until_ready()
        times.append(time.perf_counter() - t0)
        iters.append(int(r.iterations.sum()))
    t_run = statistics.median(times)
    it = statistics.median(iters)
    return {
        "elements": model.beams.count,
        "structure": structure,
        "steps": steps,
        "iterations_per_step": [int(i) for i in np.asarray(res.iterations)],
        "free_dofs": model.dofs.n_free,
        "tangent": tangent,
        "solver": type(solver).__name__,
        "success": bool(res.success),
        "build_s": round(t_build, 4),
        "first_call_s": round(t_first, 3),
        "compile_s_estimate": round(t_first - t_run, 3),
        "run_s_median": round(t_run, 4),
        "newton_iterations": it,
        "s_per_iteration": round(t_run / max(it, 1), 5),
        "max_deflection": float(np.max(np.abs(np.asarray(res.x[:, 2] - model.x0[:, 2])))),
        "run_s_all": [round(t, 4) for t in times],
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],  # before, after (shared cores)
    }


def _median_time(fn, args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))  # compile + warm up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _compile_time(fn, *args) -> float:
    t0 = time.perf_counter()
    jax.jit(fn).lower(*args).compile()
    return time.perf_counter() - t0


def breakdown(n: int, tangent: str, repeats: int, structure: str) -> dict:
    """Time the parts of one Newton iteration at one model size (see the module docstring)."""
    import equinox as eqx  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    from corojax import assembly  # noqa: PLC0415
    from corojax.elements import beam  # noqa: PLC0415

    model = build(n, 1.0, structure)
    tan = TANGENTS[tangent]
    # a bent state: the converged solution at full load
    res = cj.solve_static(model, steps=1, tangent=tan, throw=False,
                          linear_solver=cj.linalg.default_solver())
    x, q = res.x, res.q
    lam = jnp.asarray(1.0, model.dtype)
    conn = model.beams.nodes.array
    xe, qe = x[conn], q[conn]
    refs, secs = model.beams.reference, model.beams.section

    residual = eqx.filter_jit(assembly.residual)
    tangent_values = eqx.filter_jit(assembly.tangent_values)
    residual_and_tangent = eqx.filter_jit(assembly.residual_and_tangent)
    forces = jax.jit(jax.vmap(beam.internal_force))
    element_tangents = jax.jit(jax.vmap(tan.beam))
    r = residual(model, x, q, lam)
    values = tangent_values(model, x, q, lam, tan)
    out = {
        "residual_s": _median_time(residual, (model, x, q, lam), repeats),
        "element_forces_s": _median_time(forces, (xe, qe, refs, secs), repeats),
        "tangent_values_s": _median_time(lambda *a: tangent_values(*a, tan), (model, x, q, lam), repeats),
        "element_tangents_s": _median_time(element_tangents, (xe, qe, refs, secs), repeats),
        "residual_and_tangent_s": _median_time(
            lambda *a: residual_and_tangent(*a, tan), (model, x, q, lam), repeats),  # what a Newton pass evaluates
    }
    pattern = model.dofs.pattern()
    for name, solver in (("solve_default_s", cj.linalg.default_solver()),
                         ("solve_refine_false_s", cj.linalg.SparseDirect(refine=False))):
        state = solver.init(pattern)
        solve = eqx.filter_jit(lambda st, v, b, s=solver: s.solve(st, v, b))
        out[name] = _median_time(solve, (state, values, -r), repeats)
    du = jnp.full_like(r, 1e-6)
    out["apply_increment_s"] = _median_time(eqx.filter_jit(assembly.apply_increment), (model, x, q, du), repeats)
    one = (xe[0], qe[0], jax.tree.map(lambda a: a[0], refs), jax.tree.map(lambda a: a[0], secs))
    compile_s = {"force": _compile_time(beam.internal_force, *one), "tangent": _compile_time(tan.beam, *one)}
    if tangent != "autodiff":
        compile_s["autodiff_tangent"] = _compile_time(beam.autodiff_tangent, *one)
    return {
        "elements": model.beams.count,
        "structure": structure,
        "free_dofs": model.dofs.n_free,
        "nnz": int(pattern.nnz),
        "tangent": tangent,
        "repeats": repeats,
        **{k: round(v, 5) for k, v in out.items()},
        "compile_s": {k: round(v, 3) for k, v in compile_s.items()},
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000, 100000])
    parser.add_argument("--tangent", choices=sorted(TANGENTS), default="autodiff")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--structure", choices=["comb", "grid"], default="comb")
    parser.add_argument("--steps", type=int, default=2)
    parser.add_argument("--out", default=None, help="write the JSON here too")
    parser.add_argument("--plot", default=None, help="write a log-log plot (needs matplotlib)")
    parser.add_argument("--breakdown", type=int, default=None, metavar="N",
                        help="time the parts of one Newton iteration at N elements instead")
    args = parser.parse_args()
    if args.breakdown is not None:
        report = {"benchmark": "statics_scaling_breakdown", **machine(),
                  **breakdown(args.breakdown, args.tangent, args.repeats, args.structure)}
        emit(report, args.out)
        return
    rows = [run(n, args.tangent, args.repeats, args.structure, args.steps) for n in args.sizes]
    big = [r for r in rows if r["elements"] >= 1000]
    exponent = None
    if len(big) >= 2:
        exponent = float(np.polyfit(np.log([r["elements"] for r in big]), np.log([r["s_per_iteration"] for r in big]), 1)[0])
    report = {"benchmark": "statics_scaling", **machine(), "rows": rows, "growth_exponent_per_iteration_N>=1000": exponent}
    emit(report, args.out)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = [r["elements"] for r in rows]
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.loglog(n, [r["s_per_iteration"] for r in rows], "o-", label="run time per Newton iteration")
        ax.loglog(n, [r["first_call_s"] for r in rows], "s--", label="first call (compile + run)")
        ax.set_xlabel("elements")
        ax.set_ylabel("seconds")
        ax.set_title(f"nonlinear statics, {args.tangent} tangent")
        ax.legend()
        fig.savefig(args.plot, dpi=120, bbox_inches="tight")


if __name__ == "__main__":
    main()
