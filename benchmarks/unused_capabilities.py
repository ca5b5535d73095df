"""Does an unused capability cost a scene anything? Compiled program size (HLO instructions), compile time and run
time of the same solves, (1) across code versions: a checkout from before solids, ties, dynamics of solids and
linear kinematics existed against the current one, and (2) within one version: optional terms (damping, a static
solve's mass) with and without a use.

    python benchmarks/unused_capabilities.py --out now.json
    PYTHONPATH=/path/to/old/checkout python benchmarks/unused_capabilities.py --out old.json   # an older corojax
    python benchmarks/unused_capabilities.py --compare old.json now.json                       # the table

Cases (those the imported corojax supports):
- ``bend_45``: ``solve_static(steps=4)`` of the 45-degree bend (8 elements), default (autodiff) and CRF tangents;
- ``end_moment``: ``solve_static(steps=2)`` of a 10-element cantilever rolled into a circle;
- ``bend_45_dense``: the bend with density 1 (a static solve must not build a mass: the same program);
- ``bend_45_crf_K_GH``: the CRF tangent with the optional ``K_GH`` term (``geometric_H=True``, a static choice:
  compiled only when asked for);
- ``bend_45_follower``: the bend's tip load as a follower load (``Scene.add_follower_load``: only scenes with
  follower loads compile them, so ``bend_45`` keeps its program);
- ``bend_45_gravity``: density 1 and gravity (``gravity`` is an array leaf, differentiable even when zero, so the
  weight is in every static program: this case shows that it is the same program as ``bend_45``);
- ``weight_alone``: the nodal weights by themselves (their share of a static program);
- ``pendulum``: ``simulate`` of the flexible pendulum (HHT, 20 steps) without damping, with
  ``RayleighDamping(0.0, 0.0)`` (zero coefficients known at trace time: the damping terms must not be compiled)
  and with non-zero damping (they are).

Each program is lowered with ``jax.jit(...).lower(model)``; ``hlo_instructions`` counts the instructions of the
optimized HLO (``compiled.as_text()``), ``compile_s`` is lowering plus compiling, ``run_s`` the median of
``--repeats`` runs of the compiled program.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit, machine  # noqa: E402


def _hlo_instructions(text: str) -> int:
    """Instructions of an HLO module's text (lines holding an assignment ``%name = ...``)."""
    return sum(1 for line in text.splitlines() if " = " in line and line.lstrip().startswith(("%", "ROOT")))


def measure(fn, model, repeats: int) -> dict:
    import jax  # noqa: PLC0415

    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(model)
    compiled = lowered.compile()
    compile_s = time.perf_counter() - t0
    runs = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(model))
        runs.append(time.perf_counter() - t0)
    return {
        "hlo_instructions": _hlo_instructions(compiled.as_text()),
        "compile_s": compile_s,
        "run_s": statistics.median(runs),
        "check": float(jax.numpy.sum(jax.numpy.abs(out))),
    }


def cases():
    """(name, model builder, function of the model) for what the imported corojax supports."""
    import corojax as cj  # noqa: PLC0415

    out = [
        ("bend_45", lambda: cj.scenes.bend_45(n=8).build(), lambda m: cj.solve_static(m, steps=4, throw=False).x),
        ("bend_45_crf", lambda: cj.scenes.bend_45(n=8).build(),
         lambda m: cj.solve_static(m, steps=4, tangent=cj.CRFTangent(), throw=False).x),
        ("end_moment", lambda: cj.scenes.cantilever_end_moment(10, turns=1.0).build(),
         lambda m: cj.solve_static(m, steps=2, throw=False).x),
    ]

    def dense_bend():
        sc = cj.scenes.bend_45(n=8)
        model = sc.build()
        import equinox as eqx  # noqa: PLC0415
        import jax.numpy as jnp  # noqa: PLC0415

        sec = model.beams.section
        return eqx.tree_at(lambda m: m.beams.section, model, eqx.tree_at(lambda s: s.density, sec, jnp.ones_like(sec.density)))

    out.append(("bend_45_dense", dense_bend, lambda m: cj.solve_static(m, steps=4, throw=False).x))
    if "geometric_H" in getattr(cj.CRFTangent, "__dataclass_fields__", {}):
        out.append(("bend_45_crf_K_GH", lambda: cj.scenes.bend_45(n=8).build(),
                    lambda m: cj.solve_static(m, steps=4, tangent=cj.CRFTangent(geometric_H=True), throw=False).x))

    if hasattr(cj.Scene, "add_follower_load"):

        def follower_bend():
            sc = cj.scenes.bend_45(n=8)
            (node, force, _), = sc._loads
            sc._loads.clear()
            sc.add_follower_load(node, force=force)
            return sc.build()

        # the tip load turning with the tip: the follower force and its load stiffness in the program
        out.append(("bend_45_follower", follower_bend, lambda m: cj.solve_static(m, steps=4, throw=False).x))

    def heavy_bend():
        sc = cj.scenes.bend_45(n=8)
        sc.add_gravity((0.0, 0.0, -9.81))
        model = dense_bend()
        import equinox as eqx  # noqa: PLC0415

        return eqx.tree_at(lambda m: m.gravity, model, sc.build().gravity)

    out.append(("bend_45_gravity", heavy_bend, lambda m: cj.solve_static(m, steps=4, throw=False).x))
    if hasattr(cj, "assembly") and hasattr(cj.assembly, "weight"):
        out.append(("weight_alone", heavy_bend, cj.assembly.weight))  # what the weight adds to a program
    if hasattr(cj, "simulate") and hasattr(cj.scenes, "flexible_pendulum"):
        pend = lambda: cj.scenes.flexible_pendulum().build()  # noqa: E731
        out += [
            ("pendulum", pend, lambda m: cj.simulate(m, 0.2, 0.01, throw=False).x),
            ("pendulum_zero_damping", pend,
             lambda m: cj.simulate(m, 0.2, 0.01, damping=cj.RayleighDamping(0.0, 0.0), throw=False).x),
            ("pendulum_damped", pend,
             lambda m: cj.simulate(m, 0.2, 0.01, damping=cj.RayleighDamping(0.01, 1e-4), throw=False).x),
        ]
    return out


def run(repeats: int, only) -> dict:
    import corojax as cj  # noqa: PLC0415

    rows = []
    for name, build, fn in cases():
        if only and name not in only:
            continue
        try:
            row = {"case": name, **measure(fn, build(), repeats)}
        except Exception as err:  # noqa: BLE001  (an older version may lack an option: say so)
            row = {"case": name, "error": f"{type(err).__name__}: {err}"[:300]}
        rows.append(row)
        print(row, file=sys.stderr)
    return {
        "benchmark": "unused_capabilities",
        "corojax": os.path.dirname(cj.__file__),
        "machine": machine(),
        "settings": {"repeats": repeats},
        "rows": rows,
    }


def compare(old_path: str, new_path: str) -> dict:
    import json  # noqa: PLC0415

    old, new = (json.load(open(p)) for p in (old_path, new_path))
    by_case = {r["case"]: r for r in old["rows"] if "error" not in r}
    table = []
    for r in new["rows"]:
        o = by_case.get(r["case"])
        if o is None or "error" in r:
            continue
        table.append({
            "case": r["case"],
            "hlo_instructions": [o["hlo_instructions"], r["hlo_instructions"]],
            "compile_s": [round(o["compile_s"], 2), round(r["compile_s"], 2)],
            "run_ms": [round(1e3 * o["run_s"], 3), round(1e3 * r["run_s"], 3)],
            "run_ratio_new_over_old": round(r["run_s"] / o["run_s"], 3),
            "same_answer": abs(o["check"] - r["check"]) <= 1e-9 * max(1.0, abs(o["check"])),
        })
    return {"benchmark": "unused_capabilities_compare", "old": old["corojax"], "new": new["corojax"], "rows": table}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--only", nargs="*", help="case names")
    p.add_argument("--out", help="write the JSON here too")
    p.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"), help="tabulate two earlier outputs")
    args = p.parse_args(argv)
    if args.compare:
        emit(compare(*args.compare), args.out)
        return
    import jax  # noqa: PLC0415

    jax.config.update("jax_enable_x64", True)
    emit(run(args.repeats, args.only), args.out)


if __name__ == "__main__":
    main()
