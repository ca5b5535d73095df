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


def _simulate(args) -> int:
    import numpy as np

    import corojax as cj
    from corojax import scenes

    factory, t_end, dt = scenes.DYNAMIC[args.scene]
    t_end = args.t_end if args.t_end is not None else t_end
    dt = args.dt if args.dt is not None else dt
    kwargs = {} if args.elements is None else {"n": args.elements}
    model = factory(**kwargs).build()
    mass = cj.ConsistentMass() if args.mass == "consistent" else cj.LumpedMass()
    t0 = time.perf_counter()
    traj = cj.simulate(model, t_end, dt, integrator=cj.HHT(alpha=args.alpha), mass=mass, throw=False)
    traj.x.block_until_ready()
    t1 = time.perf_counter()
    E = np.asarray(traj.energy)
    scale = max(float(np.max(np.abs(np.asarray(v)))) for v in traj.energies.values())
    tip = model.n_nodes - 1
    reached = np.asarray(traj.converged)
    last = int(np.nonzero(reached)[0][-1])
    summary = {
        "scene": args.scene,
        "elements": model.beams.count,
        "free_dofs": model.dofs.n_free,
        "t_end": t_end,
        "dt": dt,
        "integrator": f"HHT(alpha={args.alpha})",
        "mass": args.mass,
        "success": bool(traj.success),
        "message": traj.message,
        "reached_t": float(traj.t[last]),
        "newton_iterations": int(np.sum(np.asarray(traj.iterations))),
        "cutbacks": int(np.sum(np.asarray(traj.cutbacks))),
        "tip_node": tip,
        "tip_final_position": np.asarray(traj.x[last, tip]).tolist(),
        "energy_drift": float(np.max(np.abs(E[: last + 1] - E[0])) / scale) if scale > 0 else 0.0,
        "wall_time_s": round(t1 - t0, 3),
    }
    if args.plot:
        from corojax import plot

        plot.trajectory(model, traj, args.plot, title=args.scene)
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{args.scene}: {summary['elements']} elements, {summary['free_dofs']} free dofs, "
              f"t_end {t_end} s, dt {dt} s, {summary['integrator']}, {args.mass} mass")
        status = "completed" if summary["success"] else f"FAILED at t = {summary['reached_t']:.6g}: {summary['message']}"
        print(f"  {status}; {summary['newton_iterations']} Newton iterations, {summary['cutbacks']} step cut-backs")
        print(f"  tip node {tip} final position {np.array2string(np.asarray(summary['tip_final_position']), precision=6)}")
        print(f"  energy drift max|E - E0| / max|part| = {summary['energy_drift']:.2e}")
        print(f"  wall time {summary['wall_time_s']} s (compile included)")
        if args.plot:
            print(f"  figure written to {args.plot}")
    return 0 if summary["success"] else 1


def main(argv=None) -> int:
    from corojax.scenes import CANONICAL, DYNAMIC

    parser = argparse.ArgumentParser(prog="corojax", description="Differentiable co-rotational FE in JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a canonical scene (static solve)")
    run.add_argument("scene", choices=sorted(CANONICAL))
    run.add_argument("--elements", type=int, default=None, help="number of elements")
    run.add_argument("--steps", type=int, default=10, help="load steps")
    run.add_argument("--tangent", choices=["autodiff", "crf", "symmetric"], default="autodiff")
    run.add_argument("--json", action="store_true", help="print a JSON summary")
    run.add_argument("--plot", metavar="FILE", default=None, help="write a PNG of the deformed shape")
    sim = sub.add_parser("simulate", help="run a dynamic scene (HHT time integration)")
    sim.add_argument("scene", choices=sorted(DYNAMIC))
    sim.add_argument("--elements", type=int, default=None, help="number of elements")
    sim.add_argument("--t-end", type=float, default=None, help="end time in s (scene default if omitted)")
    sim.add_argument("--dt", type=float, default=None, help="time step in s (scene default if omitted)")
    sim.add_argument("--alpha", type=float, default=-0.1, help="HHT alpha in [-1/3, 0]")
    sim.add_argument("--mass", choices=["consistent", "lumped"], default="consistent")
    sim.add_argument("--json", action="store_true", help="print a JSON summary")
    sim.add_argument("--plot", metavar="FILE", default=None, help="write a PNG of the tip path and the energies")
    sub.add_parser("list", help="list the canonical scenes")
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            for name, fn in sorted(CANONICAL.items()):
                print(f"{name:28s} {(fn.__doc__ or '').strip().splitlines()[0]}")
            for name, (fn, _, _) in sorted(DYNAMIC.items()):
                print(f"{name:28s} (simulate) {(fn.__doc__ or '').strip().splitlines()[0]}")
            return 0
        if args.command == "simulate":
            return _simulate(args)
        return _run(args)
    except (ValueError, ImportError) as err:
        print(f"corojax: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
