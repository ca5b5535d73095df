"""Cost of a full nonlinear static solve versus model size (compile time reported separately).

Scene: a cantilever of N CR beam elements under a tip load that bends it by ~20% of its length (nonlinear
regime, a few Newton iterations). For each N: build time, first call (trace + compile + run), then the median of
repeated calls with new load values (no recompilation), Newton iterations, and time per iteration.

    python benchmarks/statics_scaling.py [--sizes 10 100 1000 10000 100000] [--tangent crf] [--plot FILE]

Prints machine-tagged JSON (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402
import numpy as np  # noqa: E402

import corojax as cj  # noqa: E402

TANGENTS = {"autodiff": cj.AutodiffTangent(), "crf": cj.CRFTangent(), "symmetric": cj.SymmetricCRFTangent()}


def build(n: int, load_scale: float):
    L = 10.0
    sec = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=1.0, height=1.0)
    p = load_scale * 0.6 * 3.0 * float(sec.E * sec.Iz) / L**2  # linear deflection 0.6 L
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [L, 0.0, 0.0], n=n, section=sec)
    sc.fix(ids[0])
    sc.add_load(ids[-1], force=(0.0, 0.0, -p))
    return sc.build()


def machine() -> dict:
    return {
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def run(n: int, tangent: str, repeats: int) -> dict:
    t0 = time.perf_counter()
    model = build(n, 1.0)
    t_build = time.perf_counter() - t0
    solver = cj.linalg.default_solver()
    kwargs = dict(steps=1, tangent=TANGENTS[tangent], linear_solver=solver, throw=False)
    t0 = time.perf_counter()
    res = cj.solve_static(model, **kwargs)
    res.x.block_until_ready()
    t_first = time.perf_counter() - t0
    times, iters = [], []
    for k in range(repeats):
        m = build(n, 1.0 + 0.01 * (k + 1))
        t0 = time.perf_counter()
        r = cj.solve_static(m, **kwargs)
        r.x.block_until_ready()
        times.append(time.perf_counter() - t0)
        iters.append(int(r.iterations.sum()))
    t_run = statistics.median(times)
    it = statistics.median(iters)
    return {
        "elements": n,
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
        "tip_deflection_over_L": float(model.x0[-1, 2] - res.x[-1, 2]) / 10.0,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000, 100000])
    parser.add_argument("--tangent", choices=sorted(TANGENTS), default="autodiff")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None, help="write the JSON here too")
    parser.add_argument("--plot", default=None, help="write a log-log plot (needs matplotlib)")
    args = parser.parse_args()
    rows = [run(n, args.tangent, args.repeats) for n in args.sizes]
    big = [r for r in rows if r["elements"] >= 1000]
    exponent = None
    if len(big) >= 2:
        exponent = float(np.polyfit(np.log([r["elements"] for r in big]), np.log([r["s_per_iteration"] for r in big]), 1)[0])
    report = {"benchmark": "statics_scaling", **machine(), "rows": rows, "growth_exponent_per_iteration_N>=1000": exponent}
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text)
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
