"""Speed-accuracy table: one knob at a time from a default setting, each error against a reference solution, run
time apart from compilation.

Problems (``problem`` of each record):

- ``bend_45``: ``cj.scenes.bend_45`` (tip load 600). Default: 8 elements, ``ExactTangent``, 4 load steps,
  ``tol = 1e-8`` (``increment_tol = 1e-6``), float64, co-rotational kinematics. Knobs: ``elements`` 4 / 8 / 16 /
  32, ``tangent``, ``steps`` 1 / 2 / 4 / 8 / 16, ``tol`` 1e-4 ... 1e-10 (``increment_tol = 100 tol``, the default
  ratio), ``dtype``, ``newton`` plain / line search (``line_search_steps=8``) / second order
  (``second_order=True``), ``kinematics`` corotational / linear (``Scene.build(kinematics=...)``), at the full load
  (large rotations) and at 1 % of it (``problem`` ``bend_45_small``, its own 64-element CR reference; only the
  kinematics rows), where the linear model is accurate to O(load). Error: ``|tip - tip_ref| / |tip_ref - tip_0|`` (relative to the tip's travel), reference 64 elements,
  float64, ``tol = 1e-12``; ``solver_error``: the same against the 8-element solve at ``tol = 1e-10`` (what the
  solver settings cost, without the mesh's error).
- ``pendulum``: ``cj.scenes.flexible_pendulum(n=4)`` released horizontal, 0.5 s, 25 saved rows. Knobs: HHT
  (``alpha = --hht-alpha``, default 0) at ``dt`` 4 / 2 / 1 / 0.5 ms with lumped and with consistent mass,
  ``cj.Diffrax(diffrax.Tsit5())`` (consistent mass) at ``rtol`` 1e-4 / 1e-6 / 1e-8 (``atol = 1e-3 rtol``). Error:
  the largest tip distance from the reference over the saved rows, over the length; reference Tsit5 at
  ``rtol = 1e-10`` with the row's mass model (``error_vs_consistent``: against the consistent-mass reference, which
  adds the mass models' difference to the lumped rows).
- ``solid_block``: the 10:1:1 cantilever block of ``benchmarks/solid_convergence.py`` (linear regime), each element
  type at ``n`` = 1, 2 (``10 n x n x n`` cells), and Hexa8 / Hexa20 with linear kinematics (knob ``"Hexa8,
  linear"``, ...; field ``kinematics``). Error: ``|w - w_ref| / w_ref`` of the face-mean tip deflection, reference
  Hexa20 at ``n = 3`` (co-rotational); ``ratio_timoshenko`` as in that benchmark.

Each record: ``problem``, ``knob``, ``setting``, ``error`` (``None`` when the solve failed), ``wall_s`` (median of
``--repeats`` calls after the first), ``first_call_s`` (trace + compile + run where the program is new: every
statics setting and solid mesh is its own program; the HHT rows of one mass model share one (``dt`` is traced) and
the Tsit5 rows reuse the reference's), ``iterations`` (Newton) and/or ``steps`` (time steps), ``status`` (a
``RESULTS`` name), ``default`` (the default setting, repeated in every knob of its problem).

    python benchmarks/speed_accuracy.py [--quick] [--repeats 5] [--only bend_45 pendulum solid_block]
        [--knobs kinematics ...] [--out FILE] [--plot FILE.png]

``--knobs`` runs only the named knobs of ``bend_45`` (with the default row) and, for ``kinematics``, only the
kinematics rows of ``solid_block`` (``pendulum`` has no such knob: it is skipped); the references are always
computed.

``--quick`` runs a reduced set (two values per knob, lighter references). ``--plot`` draws one panel per problem
with ``corojax.plot.pareto``. Prints machine-tagged JSON (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# measure the checkout this script is in, not whichever corojax the environment has installed
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import corojax as cj  # noqa: E402
import dynamics_accuracy  # noqa: E402
import solid_convergence  # noqa: E402
from _common import emit, machine, timed  # noqa: E402

TANGENTS = cj.tangents.BY_NAME
DTYPES = {"float64": jnp.float64, "float32": jnp.float32}
NEWTON = {"plain": {}, "line search": {"line_search_steps": 8}, "second order": {"second_order": True}}
STATUS_NAMES = ("successful", "newton_failed", "singular_tangent", "nonfinite_residual", "invalid_model",
                "step_failed", "max_steps_reached", "integration_failed")


def status_name(result) -> str:
    return next(n for n in STATUS_NAMES if bool(result.status == getattr(cj.RESULTS, n)))


def log(record: dict) -> None:
    keys = ("problem", "knob", "setting", "error", "wall_s", "first_call_s", "status")
    print("  ".join(f"{k}={record.get(k)}" for k in keys), file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------------------------------
# statics: the 45-degree bend


def bend_solve(n: int, tangent: str, steps: int, tol: float | None, dtype: str, repeats: int,
               kinematics: str = "corotational", load: float = 600.0, newton: str = "plain"):
    model = cj.scenes.bend_45(n=n, load=load).build(dtype=DTYPES[dtype], kinematics=kinematics)
    kw = dict(steps=steps, tangent=TANGENTS[tangent], tol=tol, increment_tol=None if tol is None else 100.0 * tol,
              throw=False, **NEWTON[newton])
    res, first, run = timed(lambda: cj.solve_static(model, **kw), repeats)
    return model, res, first, run


def bend(args, load_factor: float = 1.0) -> tuple[list[dict], dict]:
    quick = args.quick
    problem = "bend_45" if load_factor == 1.0 else "bend_45_small"
    load = 600.0 * load_factor
    default = dict(elements=8, tangent="exact", steps=4, tol=1e-8, dtype="float64", kinematics="corotational",
                   newton="plain")
    knobs = {
        "elements": [4, 8] if quick else [4, 8, 16, 32],
        "tangent": ["exact", "crf"] if quick else ["exact", "autodiff", "crf", "symmetric"],
        "steps": [2, 4] if quick else [1, 2, 4, 8, 16],
        "tol": [1e-4, 1e-8] if quick else [1e-4, 1e-6, 1e-8, 1e-10],
        "dtype": ["float64", "float32"],
        "newton": list(NEWTON),
        "kinematics": ["corotational", "linear"],
    }
    if load_factor != 1.0:  # the small-load variant: only the kinematics rows
        knobs = {"kinematics": knobs["kinematics"]}
    if args.knobs:
        knobs = {k: v for k, v in knobs.items() if k in args.knobs}
    n_ref = 32 if quick else 64
    t0 = time.perf_counter()
    ref_model, ref, _, _ = bend_solve(n_ref, "exact", 8, 1e-12, "float64", 0, load=load)
    ref_s = time.perf_counter() - t0
    tip_ref = np.asarray(ref.x[-1], dtype=np.float64)
    travel = float(np.linalg.norm(tip_ref - np.asarray(ref_model.x0[-1])))
    cache, records = {}, []
    for knob, values in knobs.items():
        for value in values:
            s = {**default, knob: value}
            if s["dtype"] == "float32" and knob == "dtype":
                s["tol"] = None  # the dtype's own default (1.2e-4): float32 cannot reach 1e-8
            key = tuple(s.values())
            if key not in cache:
                _, res, first, run = bend_solve(s["elements"], s["tangent"], s["steps"], s["tol"], s["dtype"],
                                                args.repeats, s["kinematics"], load, s["newton"])
                cache[key] = (res, first, run)
            res, first, run = cache[key]
            tip = np.asarray(res.x[-1], dtype=np.float64)
            ok = bool(res.success)
            records.append({
                "problem": problem, "knob": knob, "setting": value,
                "error": float(np.linalg.norm(tip - tip_ref)) / travel if ok else None,
                "wall_s": round(run, 5), "first_call_s": round(first, 3),
                "iterations": int(np.asarray(res.iterations).sum()), "status": status_name(res),
                "default": s == default, "tip": [float(v) for v in tip], "_setting": s,
            })
            log(records[-1])
    # the solver's own share of the error, at 8 elements: against the 8-element solve at the tightest tol
    tight = next((r for r in records if r["knob"] == "tol" and r["setting"] == min(knobs.get("tol", [0.0]))), None)
    for r in records:
        s = r.pop("_setting")
        r["solver_error"] = (float(np.linalg.norm(np.asarray(r["tip"]) - np.asarray(tight["tip"]))) / travel
                             if r["error"] is not None and s["elements"] == 8 and tight is not None else None)
    info = {
        "default": default,
        "load": load,
        "knobs_run": list(knobs),
        "reference": {"elements": n_ref, "steps": 8, "tol": 1e-12, "increment_tol": 1e-10, "dtype": "float64",
                      "kinematics": "corotational", "tip": [float(v) for v in tip_ref], "tip_travel": travel,
                      "solve_s": round(ref_s, 3)},
        "error": "|tip - tip_ref| / |tip_ref - tip_0|",
        "solver_error": (f"|tip - tip(8 elements, tol {min(knobs['tol']):g})| / |tip_ref - tip_0| (8-element rows)"
                         if "tol" in knobs else None),
    }
    if load in cj.scenes.BEND_45_REFERENCE:
        published = np.asarray(cj.scenes.BEND_45_REFERENCE[load])
        info["reference"]["distance_to_published_tip_rel"] = float(np.linalg.norm(tip_ref - published)) / travel
    return records, info


def bend_small(args) -> tuple[list[dict], dict]:
    """``bend_45`` at 1 % of its load (tip rotation ~0.01 rad): the kinematics knob where linear is accurate."""
    return bend(args, load_factor=1e-2)


# ----------------------------------------------------------------------------------------------------------------
# dynamics: the flexible pendulum


def pendulum(args) -> tuple[list[dict], dict]:
    quick = args.quick
    t_end, rows, length = 0.5, 25, 1.0
    out_dt = t_end / rows
    model = cj.scenes.flexible_pendulum(n=4, length=length).build()
    hht_dt = [4e-3, 2e-3] if quick else [4e-3, 2e-3, 1e-3, 5e-4]
    rtols = [1e-4, 1e-6] if quick else [1e-4, 1e-6, 1e-8]
    ref_rtol = 1e-8 if quick else 1e-10
    masses = {"lumped": cj.LumpedMass(), "consistent": cj.ConsistentMass()}
    refs, reference = {}, {}
    for name, mass in masses.items():  # each mass model against its own converged trajectory
        traj, first, _ = dynamics_accuracy.timed(
            model, t_end, out_dt, 1, dynamics_accuracy._diffrax(diffrax.Tsit5(), ref_rtol, 1e-2), 0, mass)
        refs[name] = np.asarray(traj.x[:, -1])
        reference[name] = {"solver": "Tsit5", "rtol": ref_rtol, "atol": 1e-2 * ref_rtol,
                           "steps": int(np.asarray(traj.iterations).sum()), "first_call_s": round(first, 3)}

    def tip_error(tip, ref):  # (rows, 3) tip positions
        return float(np.max(np.linalg.norm(np.asarray(tip) - ref, axis=-1))) / length

    def record(knob, setting, mass, traj, first, run, steps, iterations):
        ok = bool(traj.success)
        return {"problem": "pendulum", "knob": knob, "setting": setting, "mass": mass,
                "error": tip_error(traj.x[:, -1], refs[mass]) if ok else None,
                "error_vs_consistent": tip_error(traj.x[:, -1], refs["consistent"]) if ok else None,
                "wall_s": round(run, 4), "first_call_s": round(first, 3), "steps": steps, "iterations": iterations,
                "status": status_name(traj), "default": False}

    records = []
    hht = cj.HHT(alpha=args.hht_alpha)
    for name, mass in masses.items():
        for dt in hht_dt:
            traj, first, run = dynamics_accuracy.timed(model, t_end, dt, int(round(out_dt / dt)), hht,
                                                       min(args.repeats, 2), mass)
            records.append(record(f"HHT dt [s], {name}", dt, name, traj, first, run, int(round(t_end / dt)),
                                  int(np.asarray(traj.iterations).sum())))
            log(records[-1])
    for rtol in rtols:
        integ = dynamics_accuracy._diffrax(diffrax.Tsit5(), rtol, 1e-3)
        traj, first, run = dynamics_accuracy.timed(model, t_end, out_dt, 1, integ, min(args.repeats, 2),
                                                   masses["consistent"])
        records.append(record("Tsit5 rtol, consistent", rtol, "consistent", traj, first, run,
                              int(np.asarray(traj.iterations).sum()), None))
        log(records[-1])
    info = {
        "scene": "flexible_pendulum(n=4), released horizontal, undamped", "t_end": t_end, "saved_rows": rows,
        "hht_alpha": args.hht_alpha, "reference": reference,
        "lumped_vs_consistent_reference": tip_error(refs["lumped"], refs["consistent"]),
        "error": "max over saved rows |tip - tip_ref| / L, tip_ref: the Tsit5 reference of the row's mass model "
                 "(error_vs_consistent: against the consistent-mass reference, the mass model's difference included)",
        "steps": "HHT: t_end / dt (iterations: Newton iterations); Tsit5: accepted steps",
    }
    return records, info


# ----------------------------------------------------------------------------------------------------------------
# solids: the 10:1:1 cantilever block


def solid_block(args) -> tuple[list[dict], dict]:
    quick = args.quick
    cells = {"Hexa8": "hexahedron", "Hexa20": "hexahedron20"} if quick else solid_convergence.CELLS
    levels = [1] if quick else [1, 2]
    n_ref = 2 if quick else 3
    ref = solid_convergence.run_case("hexahedron20", n_ref, 1)
    cases = [(name, cell, "corotational") for name, cell in cells.items()]
    linear_cells = {"Hexa8": "hexahedron", "Hexa20": "hexahedron20"}
    cases += [(f"{name}, linear", cell, "linear") for name, cell in linear_cells.items()]
    if args.knobs and "kinematics" in args.knobs:  # only the kinematics comparison
        cases = [c for c in cases if c[1] in linear_cells.values()]
    records = []
    for name, cell, kinematics in cases:
        for n in levels:
            row = solid_convergence.run_case(cell, n, args.repeats, kinematics)
            records.append({
                "problem": "solid_block", "knob": name, "setting": f"n={n}", "kinematics": kinematics,
                "error": abs(row["tip_deflection"] - ref["tip_deflection"]) / ref["tip_deflection"],
                "wall_s": round(row["run_s"], 5), "first_call_s": round(row["first_call_s"], 3),
                "iterations": row["iterations"], "status": "successful", "default": False,
                "elements": row["elements"], "free_dofs": row["free_dofs"],
                "ratio_timoshenko": row["ratio_timoshenko"],
            })
            log(records[-1])
    info = {
        "scene": "solid_convergence.py block 10:1:1, tip deflection 1e-5 L (linear regime), one load step",
        "reference": {"element": "Hexa20", "n": n_ref, "free_dofs": ref["free_dofs"],
                      "tip_deflection": ref["tip_deflection"], "ratio_timoshenko": ref["ratio_timoshenko"],
                      "first_call_s": round(ref["first_call_s"], 3)},
        "error": "|w - w_ref| / w_ref (face-mean tip deflection)",
    }
    return records, info


PROBLEMS = {"bend_45": bend, "bend_45_small": bend_small, "pendulum": pendulum, "solid_block": solid_block}
PANELS = {  # problem -> (y key, title, y label) of each panel
    "bend_45": [
        ("error", "45-degree bend: tip error vs 64 elements\n(default: 8 elements, exact tangent, 4 steps, tol 1e-8, float64)",
         "tip error / tip travel"),
        ("solver_error", "45-degree bend: the solver's share (8 elements)", "tip error vs 8 elements at tol 1e-10 / travel"),
    ],
    "bend_45_small": [("error", "45-degree bend at 1 % load: linear vs co-rotational (8 elements)",
                       "tip error / tip travel")],
    "pendulum": [("error", "flexible pendulum, 4 elements, 0.5 s",
                  "max tip error / L (vs Tsit5 rtol 1e-10, same mass)")],
    "solid_block": [("error", "solid block 10:1:1 (setting: 10n x n x n cells)",
                     "tip deflection error (vs Hexa20, n = 3)")],
}


def plot(records: list[dict], path: str, problems) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import corojax.plot  # noqa: F401

    panels = [(name, *panel) for name in problems for panel in PANELS[name]]
    cols = 2 if len(panels) > 1 else 1
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 5.0 * rows), squeeze=False)
    for ax, (name, y, title, ylabel) in zip(axes.flat, panels):
        # the default setting is in every knob of its problem: one "default" label at its point
        rows = [dict(r, label="default" if r["default"] else r["setting"]) for r in records if r["problem"] == name]
        cj.plot.pareto(rows, y=y, label="label", ax=ax, title=title)
        ax.set_ylabel(ylabel)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a reduced set: two values per knob")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls after the first (dynamics: at most 2)")
    parser.add_argument("--only", nargs="+", choices=sorted(PROBLEMS), default=list(PROBLEMS))
    parser.add_argument("--hht-alpha", type=float, default=0.0)
    parser.add_argument("--knobs", nargs="+", default=None,
                        help="only these bend_45 knobs (and, for kinematics, the solid_block kinematics rows)")
    parser.add_argument("--out", default=None, help="write the JSON here too")
    parser.add_argument("--plot", default=None, help="write the Pareto plots here (needs matplotlib)")
    args = parser.parse_args()
    t0 = time.perf_counter()
    records, problems = [], {}
    for name in args.only:
        if args.knobs and name == "pendulum":
            continue
        rows, info = PROBLEMS[name](args)
        records += rows
        problems[name] = info
    report = {"benchmark": "speed_accuracy", **machine(diffrax=diffrax.__version__), "quick": args.quick,
              "repeats": args.repeats, "knobs": args.knobs, "total_s": round(time.perf_counter() - t0, 1), "problems": problems,
              "records": records}
    emit(report, args.out)
    if args.plot:
        plot(records, args.plot, args.only)


if __name__ == "__main__":
    main()
