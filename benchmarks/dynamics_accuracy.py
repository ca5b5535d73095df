"""Speed-accuracy trade of the time integrators on the flexible pendulum (compile time reported apart).

Scene: ``cj.scenes.flexible_pendulum(n)`` released from horizontal, ``--mass`` (consistent by default), undamped, over ``--t-end``
seconds, saved at ``--rows`` equally spaced times. Error: the largest distance of the tip from a reference
trajectory (Tsit5 at ``--ref-rtol``) over the saved times, relative to the length; energy drift: the largest
``|E(t) - E(0)|`` relative to ``m g L / 2``. For every integrator and setting: the first call (trace + compile +
run), the median of ``--repeats`` further calls (run only, nothing recompiles: ``dt`` is traced, and the
tolerances are passed to diffrax as arrays, so one program serves every tolerance of a solver), the solver steps
(accepted; rejected apart) and the time per step.

    python benchmarks/dynamics_accuracy.py [--n 4] [--t-end 1] [--mass consistent|lumped]
        [--hht-dt 4e-3 2e-3 1e-3 5e-4] [--midpoint-dt 4e-3 2e-3 1e-3 5e-4]
        [--tsit5-rtol 1e-4 1e-6 1e-8] [--kvaerno5-rtol 1e-4 1e-6] [--out FILE] [--plot FILE]

``cj.Midpoint`` (the momentum-conserving midpoint rule) runs at the ``--midpoint-dt`` steps, like HHT.

Prints machine-tagged JSON (and writes it to ``--out``); ``--plot`` writes a log-log plot of error against run time.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import corojax as cj  # noqa: E402
from _common import emit, machine, timed as _timed  # noqa: E402


def _diffrax(solver, rtol: float, atol_factor: float) -> cj.Diffrax:
    # array tolerances are dynamic leaves for eqx.filter_jit: every tolerance reuses one compiled program
    ctrl = diffrax.PIDController(rtol=jnp.asarray(rtol), atol=jnp.asarray(rtol * atol_factor))
    return cj.Diffrax(solver, ctrl)


def timed(model, t_end, dt, save_every, integrator, repeats, mass=None):
    """``cj.simulate`` (``throw=False``) timed by ``_common.timed``: (trajectory, first call s, median s)."""
    return _timed(
        lambda: cj.simulate(model, t_end, dt, integrator=integrator, save_every=save_every, mass=mass, throw=False),
        repeats,
    )


def row(name, setting, traj, first, run, ref, scale, length, repeats, fixed_steps=None):
    """One table row; for the fixed-step integrators (HHT, Midpoint) ``iterations`` are Newton iterations and the
    steps are ``t_end / dt``."""
    counted = int(traj.iterations.sum())
    steps = counted if fixed_steps is None else fixed_steps
    e = np.asarray(traj.energy)
    tip = np.asarray(traj.x[:, -1])
    return {
        "integrator": name,
        "setting": setting,
        "success": bool(traj.success),
        "message": traj.message,
        "steps": steps,
        "rejected_steps": int(traj.cutbacks.sum()) if fixed_steps is None else None,
        "step_cutbacks": int(traj.cutbacks.sum()) if fixed_steps is not None else None,
        "newton_iterations": counted if fixed_steps is not None else None,
        "first_call_s": round(first, 3),
        "run_s_median": round(run, 4),
        "repeats": repeats,
        "compile_s_estimate": round(first - run, 3),
        "s_per_step": round(run / max(steps, 1), 6),
        "tip_error_rel": float(np.max(np.linalg.norm(tip - ref, axis=-1)) / length),
        "energy_drift_rel": float(np.max(np.abs(e - e[0])) / scale),
        "max_quat_norm_error": float(np.max(np.abs(np.linalg.norm(np.asarray(traj.q), axis=-1) - 1.0))),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=4, help="elements of the pendulum")
    parser.add_argument("--t-end", type=float, default=1.0)
    parser.add_argument("--rows", type=int, default=50, help="saved times (besides t = 0)")
    parser.add_argument("--hht-dt", type=float, nargs="*", default=[4e-3, 2e-3, 1e-3, 5e-4])
    parser.add_argument("--hht-alpha", type=float, nargs="*", default=[0.0, -0.1])
    parser.add_argument("--midpoint-dt", type=float, nargs="*", default=[4e-3, 2e-3, 1e-3, 5e-4])
    parser.add_argument("--mass", choices=["consistent", "lumped"], default="consistent")
    parser.add_argument("--tsit5-rtol", type=float, nargs="*", default=[1e-4, 1e-6, 1e-8])
    parser.add_argument("--kvaerno5-rtol", type=float, nargs="*", default=[1e-4, 1e-6])
    parser.add_argument("--atol-factor", type=float, default=1e-3, help="atol = rtol * this")
    parser.add_argument("--ref-rtol", type=float, default=1e-11)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", default=None, help="write the JSON here too")
    parser.add_argument("--plot", default=None, help="write a log-log plot (needs matplotlib)")
    args = parser.parse_args()

    length = 1.0
    model = cj.scenes.flexible_pendulum(n=args.n, length=length).build()
    mass = cj.ConsistentMass() if args.mass == "consistent" else cj.LumpedMass()
    scale = float(jnp.sum(cj.assembly.node_mass(model)) * jnp.linalg.norm(model.gravity) * length / 2)
    out_dt = args.t_end / args.rows

    rows = []
    # the reference compiles the Tsit5 program that every Tsit5 row then reuses: its compile is reported here
    ref_traj, ref_first, ref_run = timed(model, args.t_end, out_dt, 1,
                                         _diffrax(diffrax.Tsit5(), args.ref_rtol, 1e-2), 1, mass)
    ref = np.asarray(ref_traj.x[:, -1])

    for rtol in args.tsit5_rtol:
        traj, first, run = timed(model, args.t_end, out_dt, 1, _diffrax(diffrax.Tsit5(), rtol, args.atol_factor),
                                 args.repeats, mass)
        rows.append(row("diffrax Tsit5", {"rtol": rtol, "atol": rtol * args.atol_factor}, traj, first, run, ref,
                        scale, length, args.repeats))
        print(json.dumps(rows[-1]), flush=True)
    fixed_step = [(f"HHT alpha={alpha:g}", cj.HHT(alpha=alpha), args.hht_dt) for alpha in args.hht_alpha]
    fixed_step.append(("Midpoint", cj.Midpoint(), args.midpoint_dt))
    for name, integ, dts in fixed_step:
        for dt in dts:
            save_every = int(round(out_dt / dt))
            traj, first, run = timed(model, args.t_end, dt, save_every, integ, args.repeats, mass)
            rows.append(row(name, {"dt": dt}, traj, first, run, ref, scale, length, args.repeats,
                            fixed_steps=int(round(args.t_end / dt))))
            print(json.dumps(rows[-1]), flush=True)
    for rtol in args.kvaerno5_rtol:
        traj, first, run = timed(model, args.t_end, out_dt, 1, _diffrax(diffrax.Kvaerno5(), rtol, args.atol_factor),
                                 min(args.repeats, 1), mass)
        rows.append(row("diffrax Kvaerno5", {"rtol": rtol, "atol": rtol * args.atol_factor}, traj, first, run, ref,
                        scale, length, min(args.repeats, 1)))
        print(json.dumps(rows[-1]), flush=True)

    report = {
        "benchmark": "dynamics_accuracy",
        **machine(diffrax=diffrax.__version__),
        "scene": f"flexible_pendulum(n={args.n}), {args.mass} mass, undamped",
        "t_end": args.t_end,
        "saved_rows": args.rows,
        "free_dofs": model.dofs.n_free,
        "reference": {"solver": "Tsit5", "rtol": args.ref_rtol, "atol": args.ref_rtol * 1e-2,
                      "steps": int(ref_traj.iterations.sum()), "first_call_s": round(ref_first, 3),
                      "run_s": round(ref_run, 3), "tsit5_compile_s_estimate": round(ref_first - ref_run, 3)},
        "notes": "compile_s_estimate = first call - median of later calls; for Tsit5/Kvaerno5 only the first "
                 "tolerance pays the compile (tolerances are traced), and each HHT alpha (and Midpoint) its first dt; "
                 "for HHT and Midpoint, steps = t_end / dt and newton_iterations count the Newton iterations.",
        "rows": rows,
    }
    emit(report, args.out)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4.5))
        for name in dict.fromkeys(r["integrator"] for r in rows):
            sel = [r for r in rows if r["integrator"] == name and r["success"]]
            if not sel:
                continue
            ax.loglog([r["run_s_median"] for r in sel], [max(r["tip_error_rel"], 1e-16) for r in sel], "o-",
                      label=name)
            for r in sel:
                label = ", ".join(f"{k}={v:g}" for k, v in r["setting"].items() if k != "atol")
                ax.annotate(label, (r["run_s_median"], max(r["tip_error_rel"], 1e-16)), fontsize=7)
        ax.set_xlabel("run time (s, compile excluded)")
        ax.set_ylabel("max tip error / L")
        ax.set_title(f"flexible pendulum, n={args.n}, {args.t_end:g} s")
        ax.legend()
        fig.savefig(args.plot, dpi=120, bbox_inches="tight")


if __name__ == "__main__":
    main()
