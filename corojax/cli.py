"""``corojax`` command line: run canonical scenes.

Exit codes: 0 success, 1 the solver failed (result reported), 2 bad input (message, no traceback).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

__all__ = ["main"]


def _tangent(name):
    import corojax as cj

    return {"autodiff": cj.AutodiffTangent(), "crf": cj.CRFTangent(), "symmetric": cj.SymmetricCRFTangent()}[name]


def _run(args) -> int:
    import numpy as np

    import corojax as cj
    from corojax import scenes

    factory = scenes.CANONICAL[args.scene]
    kwargs = {}
    if args.elements is not None:
        kwargs["n"] = args.elements
    scene = factory(**kwargs)
    model = scene.build()
    t0 = time.perf_counter()
    result = cj.solve_static(model, steps=args.steps, tangent=_tangent(args.tangent), throw=False)
    result.x.block_until_ready()
    t1 = time.perf_counter()
    tip = model.n_nodes - 1
    x_tip = np.asarray(result.x[tip])
    u_tip = x_tip - np.asarray(model.x0[tip])
    summary = {
        "scene": args.scene,
        "nodes": model.n_nodes,
        "elements": model.beams.count,
        "free_dofs": model.dofs.n_free,
        "steps": args.steps,
        "tangent": args.tangent,
        "success": bool(result.success),
        "message": result.message,
        "load_factor": float(result.load_factor),
        "newton_iterations": [int(i) for i in np.asarray(result.iterations)],
        "tip_node": tip,
        "tip_position": x_tip.tolist(),
        "tip_displacement": u_tip.tolist(),
        "wall_time_s": round(t1 - t0, 3),
    }
    if args.plot:
        from corojax import plot

        plot.deformed_shape(model, result, args.plot, title=args.scene)
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{args.scene}: {summary['elements']} elements, {summary['free_dofs']} free dofs, {args.steps} load steps")
        status = "converged" if summary["success"] else f"FAILED: {summary['message']}"
        print(f"  {status} at load factor {summary['load_factor']:.6g}; Newton iterations per step {summary['newton_iterations']}")
        print(f"  tip node {tip}: position {np.array2string(x_tip, precision=6)}  displacement {np.array2string(u_tip, precision=6)}")
        print(f"  wall time {summary['wall_time_s']} s (compile included)")
        if args.plot:
            print(f"  figure written to {args.plot}")
    return 0 if summary["success"] else 1


def main(argv=None) -> int:
    from corojax.scenes import CANONICAL

    parser = argparse.ArgumentParser(prog="corojax", description="Differentiable co-rotational FE in JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a canonical scene (static solve)")
    run.add_argument("scene", choices=sorted(CANONICAL))
    run.add_argument("--elements", type=int, default=None, help="number of elements")
    run.add_argument("--steps", type=int, default=10, help="load steps")
    run.add_argument("--tangent", choices=["autodiff", "crf", "symmetric"], default="autodiff")
    run.add_argument("--json", action="store_true", help="print a JSON summary")
    run.add_argument("--plot", metavar="FILE", default=None, help="write a PNG of the deformed shape")
    sub.add_parser("list", help="list the canonical scenes")
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            for name, fn in sorted(CANONICAL.items()):
                print(f"{name:24s} {(fn.__doc__ or '').strip().splitlines()[0]}")
            return 0
        return _run(args)
    except (ValueError, ImportError) as err:
        print(f"corojax: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
