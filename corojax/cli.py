"""``corojax`` command line: run canonical scenes and scene files (:mod:`corojax.scene_file`).

    corojax list                               canonical scenes with one-line descriptions
    corojax run bend-45 --elements 16 --json   a canonical scene (static solve)
    corojax run examples/space_frame.toml      a scene file: static, arc-length or dynamic as its [analysis] says
    corojax info examples/space_frame.toml     counts of nodes, elements and dofs
    corojax simulate flexible-pendulum         a dynamic canonical scene (HHT)

Exit codes: 0 success, 1 the solver failed (result reported), 2 bad input (one line on stderr, no traceback):
unknown scene, missing or unreadable file, malformed TOML, invalid scene.

``run`` and ``simulate`` keep their compiled programs in JAX's persistent compilation cache
(:func:`corojax.enable_compilation_cache`), so a second run of the same scene and sizes skips XLA's compile:
``$JAX_COMPILATION_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/corojax/jax`` or ``~/.cache/corojax/jax`` (about
1 MB per program; delete the folder to clear it). ``--no-cache`` turns it off. Programs with a progress meter
(``--progress``, or stderr a terminal) call back into Python and are not stored by JAX.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

__all__ = ["main"]


def _tangent(name):
    import corojax as cj

    strategies = cj.tangents.BY_NAME
    if name not in strategies:  # a scene file's [analysis] tangent (the flag is checked by argparse)
        raise ValueError(f"[analysis] tangent must be one of {', '.join(map(repr, strategies))}, got {name!r}")
    return strategies[name]


def _frame_hint(model):
    """The beams' torsion hint (None without beams)."""
    return None if model.beams is None else model.beams.reference.frame_hint


def _n_elements(model) -> int:
    """Beams and solid elements of a model."""
    return (model.beams.count if model.beams is not None else 0) + sum(g.count for g in model.solids)


def _static_report(label: str, model, result, steps: int, tangent: str, second_order: bool, tip: int, seconds: float,
                   args) -> int:
    """Print (or JSON-dump) a static solve's summary; the exit code."""
    import numpy as np

    x_tip = np.asarray(result.x[tip])
    u_tip = x_tip - np.asarray(model.x0[tip])
    summary = {
        "scene": label,
        "nodes": model.n_nodes,
        "elements": _n_elements(model),
        "free_dofs": model.dofs.n_free,
        "steps": steps,
        "tangent": tangent,
        "second_order": second_order,
        "kinematics": model.kinematics,
        "frame_hint": _frame_hint(model),
        "success": bool(result.success),
        "message": result.message,
        "load_factor": float(result.load_factor),
        "newton_iterations": [int(i) for i in np.asarray(result.iterations)],
        "cutbacks": [int(i) for i in np.asarray(result.cutbacks)],
        "load_increments": [int(i) for i in np.asarray(result.substeps)],
        "tip_node": tip,
        "tip_position": x_tip.tolist(),
        "tip_displacement": u_tip.tolist(),
        "reactions": _reactions(model, result),
        "wall_time_s": round(seconds, 3),
    }
    if args.plot:
        from corojax import plot

        plot.deformed_shape(model, result, args.plot, title=label)
        summary["plot"] = args.plot
    _vtk(args, summary, model, state=result)
    status = "converged" if summary["success"] else f"FAILED: {summary['message']}"
    return _emit(summary, args, [
        f"{label}: {summary['elements']} elements, {summary['free_dofs']} free dofs, {steps} load steps",
        f"  {status} at load factor {summary['load_factor']:.6g}; Newton iterations per step {summary['newton_iterations']}",
        f"  node {tip}: position {np.array2string(x_tip, precision=6)}  displacement {np.array2string(u_tip, precision=6)}",
    ])


def _reactions(model, result) -> dict:
    """``{node: [Fx, Fy, Fz, Mx, My, Mz]}`` (world axes) of every supported node at the solve's final state."""
    import numpy as np

    from corojax import postprocess

    R = np.asarray(postprocess.reactions(model, result.x, result.q, result.load_factor))
    return {str(i): R[i].tolist() for i in np.flatnonzero(postprocess.fixed_dofs(model).any(axis=1))}


def _vtk(args, summary: dict, model, state=None, series=None) -> None:
    """``--vtk FILE``: the final ``state`` as one VTK file, or a ``series`` (x, q and t or load_factor over the
    saved rows) as a ParaView ``.pvd`` collection; the written path goes into ``summary["vtk"]``."""
    if not getattr(args, "vtk", None):
        return
    from corojax import io

    path = io.write_vtk(args.vtk, model, state) if series is None else io.write_pvd(args.vtk, model, series)
    summary["vtk"] = str(path)


def _emit(summary: dict, args, lines: list[str]) -> int:
    """Print ``summary`` as JSON (``--json``) or as ``lines`` plus the wall time, the figure and the VTK output;
    the exit code."""
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print("\n".join(lines))
        print(f"  wall time {summary['wall_time_s']} s (compile included)")
        if args.plot:
            print(f"  figure written to {args.plot}")
        if "vtk" in summary:
            print(f"  VTK written to {summary['vtk']}")
    return 0 if summary["success"] else 1


def _dynamic_report(label: str, model, traj, settings: dict, tip: int, seconds: float, args) -> int:
    """Print (or JSON-dump) a time integration's summary; the exit code."""
    import numpy as np

    E = np.asarray(traj.energy)
    scale = max(float(np.max(np.abs(np.asarray(v)))) for v in traj.energies.values())
    reached = np.asarray(traj.converged)
    last = int(np.nonzero(reached)[0][-1])
    summary = {
        "scene": label,
        "elements": _n_elements(model),
        "free_dofs": model.dofs.n_free,
        **settings,
        "success": bool(traj.success),
        "message": traj.message,
        "reached_t": float(traj.t[last]),
        "newton_iterations": int(np.sum(np.asarray(traj.iterations))),
        "cutbacks": int(np.sum(np.asarray(traj.cutbacks))),
        "tip_node": tip,
        "tip_final_position": np.asarray(traj.x[last, tip]).tolist(),
        "energy_drift": float(np.max(np.abs(E[: last + 1] - E[0])) / scale) if scale > 0 else 0.0,
        "wall_time_s": round(seconds, 3),
    }
    if args.plot:
        from corojax import plot

        plot.trajectory(model, traj, args.plot, node=tip, title=label)
        summary["plot"] = args.plot
    _vtk(args, summary, model, series=_Rows(traj.x[: last + 1], traj.q[: last + 1], t=traj.t[: last + 1]))
    status = "completed" if summary["success"] else f"FAILED at t = {summary['reached_t']:.6g}: {summary['message']}"
    return _emit(summary, args, [
        f"{label}: {summary['elements']} elements, {summary['free_dofs']} free dofs, "
        f"t_end {settings['t_end']} s, dt {settings['dt']} s, {settings['integrator']}, {settings['mass']} mass",
        f"  {status}; {summary['newton_iterations']} Newton iterations, {summary['cutbacks']} step cut-backs",
        f"  node {tip} final position {np.array2string(np.asarray(summary['tip_final_position']), precision=6)}",
        f"  energy drift max|E - E0| / max|part| = {summary['energy_drift']:.2e}",
    ])


def _meter(args):
    """A text progress meter on stderr with ``--progress`` or when stderr is a terminal; else none."""
    import corojax as cj

    show = getattr(args, "progress", False) or sys.stderr.isatty()
    return cj.TextProgressMeter() if show else cj.NoProgressMeter()


class _Rows:
    """Saved states for :func:`corojax.io.write_pvd`: ``x`` (T, n, 3), ``q`` (T, n, 4) and times ``t`` or load
    factors."""

    def __init__(self, x, q, t=None, load_factor=None):
        self.x, self.q, self.t, self.load_factor = x, q, t, load_factor


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    out.x.block_until_ready()
    return out, time.perf_counter() - t0


def _integrate(model, t_end: float, dt: float, alpha: float, mass: str, damping=None, save_every: int = 1,
               meter=None, load=None):
    import corojax as cj

    meter = cj.NoProgressMeter() if meter is None else meter
    mass_model = cj.ConsistentMass() if mass == "consistent" else cj.LumpedMass()
    settings = {"t_end": t_end, "dt": dt, "integrator": f"HHT(alpha={alpha})", "mass": mass,
                "kinematics": model.kinematics, "frame_hint": _frame_hint(model)}
    run = lambda: cj.simulate(  # noqa: E731
        model, t_end, dt, integrator=cj.HHT(alpha=alpha), mass=mass_model, damping=damping, save_every=save_every,
        throw=False, progress_meter=meter, load=load,
    )
    return settings, *_timed(run)


def _run(args) -> int:
    import os

    import corojax as cj
    from corojax import scenes

    if args.scene not in scenes.CANONICAL:
        if args.scene.endswith(".toml") or os.path.sep in args.scene or os.path.exists(args.scene):
            return _run_file(args)
        raise ValueError(f"unknown scene {args.scene!r}: give a canonical scene ({', '.join(sorted(scenes.CANONICAL))}) or a .toml file")
    kwargs = {} if args.elements is None else {"n": args.elements}
    model = scenes.CANONICAL[args.scene](**kwargs).build(kinematics=args.kinematics or "corotational",
                                                         frame_hint=args.frame_hint or "average_y")
    steps = 10 if args.steps is None else args.steps
    tangent = args.tangent or "exact"
    result, seconds = _timed(lambda: cj.solve_static(model, steps=steps, tangent=_tangent(tangent), throw=False,
                                                     progress_meter=_meter(args), second_order=args.second_order))
    return _static_report(args.scene, model, result, steps, tangent, args.second_order, model.n_nodes - 1, seconds,
                          args)


def _run_file(args) -> int:
    import corojax as cj

    if args.elements is not None:
        raise ValueError("--elements applies to canonical scenes; a scene file sets its own mesh")
    scene = cj.Scene.from_toml(args.scene)
    analysis = dict(scene.analysis)
    label = analysis.pop("title", args.scene)
    file_kinematics = analysis.pop("kinematics", "corotational")
    file_hint = analysis.pop("frame_hint", "average_y")
    model = scene.build(kinematics=args.kinematics or file_kinematics, frame_hint=args.frame_hint or file_hint)
    tip = analysis.pop("report", model.n_nodes - 1)
    kind = analysis.pop("type")
    if args.second_order and kind == "dynamic":
        raise ValueError(f"--second-order applies to static and arc-length analyses; this file's [analysis] type is "
                         f"{kind!r}")
    if kind == "dynamic":
        damping = analysis.get("damping")
        settings, traj, seconds = _integrate(
            model, float(analysis["t_end"]), float(analysis["dt"]), float(analysis.get("alpha", -0.1)),
            analysis.get("mass", "consistent"), None if damping is None else cj.RayleighDamping(**damping),
            int(analysis.get("save_every", 1)), _meter(args),
        )
        return _dynamic_report(label, model, traj, settings, tip, seconds, args)
    file_tangent = analysis.pop("tangent", "exact")
    tangent = args.tangent or file_tangent
    analysis["second_order"] = bool(args.second_order or analysis.get("second_order", False))
    if kind == "arc_length":
        path, seconds = _timed(lambda: cj.arc_length(model, tangent=_tangent(tangent), throw=False, **analysis))
        return _arc_report(label, model, path, tip, analysis["second_order"], seconds, args)
    steps = int(analysis.pop("steps", 10)) if args.steps is None else args.steps
    result, seconds = _timed(lambda: cj.solve_static(model, steps=steps, tangent=_tangent(tangent), throw=False,
                                                     progress_meter=_meter(args), **analysis))
    return _static_report(label, model, result, steps, tangent, analysis["second_order"], tip, seconds, args)


def _arc_report(label: str, model, path, tip: int, second_order: bool, seconds: float, args) -> int:
    import numpy as np

    n = int(path.n_steps)
    lam = np.asarray(path.load_factor)[:n]
    u = np.asarray(path.x)[:n, tip] - np.asarray(model.x0[tip])
    summary = {
        "scene": label,
        "elements": _n_elements(model),
        "free_dofs": model.dofs.n_free,
        "success": bool(path.success),
        "message": path.message,
        "steps": n,
        "second_order": second_order,
        "max_load_factor": float(lam.max()) if n else 0.0,
        "final_load_factor": float(lam[-1]) if n else 0.0,
        "tip_node": tip,
        "tip_displacement": u.tolist(),
        "load_factor": lam.tolist(),
        "wall_time_s": round(seconds, 3),
    }
    if args.plot:
        from corojax import plot

        plot.load_displacement(lam, np.linalg.norm(u, axis=1), args.plot, title=label, xlabel=f"|u| of node {tip}")
        summary["plot"] = args.plot
    _vtk(args, summary, model, series=_Rows(path.x[:n], path.q[:n], load_factor=path.load_factor[:n]))
    status = "completed" if summary["success"] else f"FAILED: {summary['message']}"
    return _emit(summary, args, [
        f"{label}: {summary['elements']} elements, {summary['free_dofs']} free dofs, arc-length continuation",
        f"  {status}; {n} steps, largest load factor {summary['max_load_factor']:.6g}, last {summary['final_load_factor']:.6g}",
    ])


def _simulate(args) -> int:
    from corojax import scenes

    factory, t_end, dt = scenes.DYNAMIC[args.scene]
    t_end = args.t_end if args.t_end is not None else t_end
    dt = args.dt if args.dt is not None else dt
    kwargs = {} if args.elements is None else {"n": args.elements}
    model = factory(**kwargs).build(kinematics=args.kinematics, frame_hint=args.frame_hint or "average_y")
    settings, traj, seconds = _integrate(model, t_end, dt, args.alpha, args.mass, meter=_meter(args),
                                         load=scenes.DYNAMIC_LOADS.get(args.scene))
    return _dynamic_report(args.scene, model, traj, settings, model.n_nodes - 1, seconds, args)


def _info(args) -> int:
    import corojax as cj

    scene = cj.Scene.from_toml(args.file)
    model = scene.build()
    info = {
        "file": args.file,
        "title": scene.analysis.get("title"),
        "nodes": model.n_nodes,
        "beams": model.beams.count if model.beams is not None else 0,
        **{f"{g.name.lower()}_elements": g.count for g in model.solids},
        "tie_links": model.ties.nodes.array.shape[0] if model.ties is not None else 0,
        "dofs": model.dofs.n_dofs,
        "free_dofs": model.dofs.n_free,
        "analysis": scene.analysis.get("type"),
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        width = max(map(len, info))
        for k, v in info.items():
            print(f"{k:{width}s} {v}")
    return 0


def _configure_cache(args) -> None:
    """``run`` / ``simulate``: turn on JAX's persistent compilation cache (:func:`corojax.enable_compilation_cache`)
    unless JAX already has a cache directory (``$JAX_COMPILATION_CACHE_DIR`` or the caller's configuration, used as
    it is); ``--no-cache`` turns any cache off. ``list`` and ``info`` compile nothing."""
    if args.command not in ("run", "simulate"):
        return
    import jax

    if args.no_cache:
        jax.config.update("jax_enable_compilation_cache", False)
    elif not jax.config.jax_compilation_cache_dir:
        import corojax as cj

        cj.enable_compilation_cache()


def main(argv=None) -> int:
    from corojax.elements.beam import FRAME_HINTS
    from corojax.model import KINEMATICS
    from corojax.scenes import CANONICAL, DYNAMIC
    from corojax.tangents import BY_NAME

    parser = argparse.ArgumentParser(prog="corojax", description="Differentiable co-rotational FE in JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a canonical scene (static solve) or a scene file (its [analysis])")
    run.add_argument("scene", help=f"a canonical scene ({', '.join(sorted(CANONICAL))}) or a .toml scene file")
    run.add_argument("--elements", type=int, default=None, help="number of elements (canonical scenes)")
    run.add_argument("--steps", type=int, default=None, help="load steps (default 10, or the file's)")
    run.add_argument("--tangent", choices=list(BY_NAME), default=None, help="default exact")
    run.add_argument("--kinematics", choices=KINEMATICS, default=None,
                     help="default corotational (or the file's); linear: small rotations only")
    run.add_argument("--second-order", action="store_true",
                     help="Chebyshev's second-order correction of each Newton step (static and arc-length; or "
                     "the file's second_order): fewer load steps on fine meshes, about twice the compile time")
    run.add_argument("--json", action="store_true", help="print a JSON summary")
    run.add_argument("--plot", metavar="FILE", default=None, help="write a PNG of the deformed shape")
    run.add_argument("--progress", action="store_true", help="show the load levels done on stderr (default: when"
                     " stderr is a terminal)")
    run.add_argument("--vtk", metavar="FILE", default=None,
                     help="write the final state as VTK (.vtu); an arc-length path as a ParaView .pvd series")
    sim = sub.add_parser("simulate", help="run a dynamic scene (HHT time integration)")
    sim.add_argument("scene", choices=sorted(DYNAMIC))
    sim.add_argument("--elements", type=int, default=None, help="number of elements")
    sim.add_argument("--t-end", type=float, default=None, help="end time in s (scene default if omitted)")
    sim.add_argument("--dt", type=float, default=None, help="time step in s (scene default if omitted)")
    sim.add_argument("--alpha", type=float, default=-0.1, help="HHT alpha in [-1/3, 0]")
    sim.add_argument("--mass", choices=["consistent", "lumped"], default="consistent")
    sim.add_argument("--kinematics", choices=KINEMATICS, default="corotational",
                     help="linear: small rotations only")
    sim.add_argument("--json", action="store_true", help="print a JSON summary")
    sim.add_argument("--plot", metavar="FILE", default=None, help="write a PNG of the tip path and the energies")
    sim.add_argument("--vtk", metavar="FILE", default=None, help="write the saved states as a ParaView .pvd series")
    sim.add_argument("--progress", action="store_true", help="show the time done on stderr (default: when stderr"
                     " is a terminal)")
    for p in (run, sim):
        p.add_argument("--frame-hint", choices=FRAME_HINTS, default=None,
                       help="the beams' torsion hint (default average_y, Chrono's, or the file's); transported_y: "
                       "one element may bend past a half turn, slower with the consistent mass")
        p.add_argument("--no-cache", action="store_true",
                       help="do not keep the compiled programs on disk (default: JAX's persistent compilation "
                       "cache in $JAX_COMPILATION_CACHE_DIR or ~/.cache/corojax/jax, reused by the next run)")
    sub.add_parser("list", help="list the canonical scenes")
    info = sub.add_parser("info", help="counts of nodes, elements and dofs of a scene file")
    info.add_argument("file")
    info.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    try:
        _configure_cache(args)
        if args.command == "list":
            for name, fn in sorted(CANONICAL.items()):
                print(f"{name:28s} {(fn.__doc__ or '').strip().splitlines()[0]}")
            for name, (fn, _, _) in sorted(DYNAMIC.items()):
                print(f"{name:28s} (simulate) {(fn.__doc__ or '').strip().splitlines()[0]}")
            return 0
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "info":
            return _info(args)
        return _run(args)
    except (ValueError, ImportError, OSError) as err:
        print(f"corojax: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
