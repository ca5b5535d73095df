"""Cost of the beam tangent strategies: per element (force and tangent of strained elements, vmapped) and per
static solve (the 45-degree bend), with the tangent's agreement with ``jax.jacfwd``.

    python benchmarks/tangent_cost.py                                  # 10,000 elements; bend_45 with 8 and 64
    python benchmarks/tangent_cost.py --elements 100000 --bend 8 --out results.json

Strategies: ``autodiff`` (``cj.AutodiffTangent``: ``jax.jacfwd`` of the element force), ``exact``
(``cj.ExactTangent``: the same matrix assembled by the chain rule through the floating frame), ``crf``
(``cj.CRFTangent``, inexact away from rest). Element states: the 8 elements of a converged ``bend_45`` solve, tiled
to ``--elements`` and perturbed (positions by 5 % of a unit length, rotations by 0.3 rad, seed 0). Times are medians
of ``--repeats`` calls after a first, compiling one (``first_s``); ``max_rel_tangent_difference`` is the largest
per-element ``max|K - K_autodiff| / max|K_autodiff|``. The solves: 4 load steps, default tolerances and solver.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # this checkout's corojax

from _common import emit, machine, timed  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elements", type=int, default=10_000)
    parser.add_argument("--bend", type=int, nargs="+", default=[8, 64], help="elements of the bend_45 solves")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out")
    args = parser.parse_args()

    import jax  # noqa: PLC0415

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    import corojax as cj  # noqa: PLC0415
    from corojax import assembly  # noqa: PLC0415

    strategies = {name: cj.tangents.BY_NAME[name] for name in ("autodiff", "exact", "crf")}
    model = cj.scenes.bend_45(8).build()
    solution = cj.solve_static(model, steps=4)
    xe, qe = assembly._beam_state(model, solution.x, solution.q)
    reps = -(-args.elements // 8)

    def tile(a):
        return jnp.tile(a, (reps,) + (1,) * (a.ndim - 1))[: args.elements]

    rng = np.random.default_rng(0)
    xe = tile(xe) + 0.05 * jnp.asarray(rng.normal(size=(args.elements, 2, 3)))
    spins = jnp.asarray(0.3 * rng.normal(size=(args.elements, 2, 3)))
    qe = jax.vmap(jax.vmap(lambda q, s: cj.rotations.quat_mul(q, cj.rotations.quat_exp(s))))(tile(qe), spins)
    ref = jax.tree.map(tile, model.beams.reference)
    sec = jax.tree.map(tile, model.beams.section)

    rows, tangents = [], {}
    for name, strategy in strategies.items():
        kernel = jax.jit(jax.vmap(strategy.beam_force_and_tangent))
        (f, K), first, median = timed(lambda kernel=kernel: kernel(xe, qe, ref, sec), args.repeats)
        tangents[name] = K
        rows.append({"kind": "element", "tangent": name, "elements": args.elements, "first_s": first,
                     "median_s": median, "ns_per_element": 1e9 * median / args.elements})
    scale = jnp.max(jnp.abs(tangents["autodiff"]), axis=(1, 2))
    for row in rows:
        diff = jnp.max(jnp.abs(tangents[row["tangent"]] - tangents["autodiff"]), axis=(1, 2)) / scale
        row["max_rel_tangent_difference"] = float(jnp.max(diff))
    for n in args.bend:
        bend = cj.scenes.bend_45(n).build()
        for name, strategy in strategies.items():
            res, first, median = timed(lambda bend=bend, s=strategy: cj.solve_static(bend, steps=4, tangent=s), args.repeats)
            rows.append({"kind": "solve", "tangent": name, "bend_45_elements": n, "first_s": first, "median_s": median,
                         "newton_iterations": int(np.sum(np.asarray(res.iterations))),
                         "tip": np.asarray(res.x[-1]).tolist()})
    emit({"benchmark": "tangent_cost", "machine": machine(), "settings": vars(args), "rows": rows}, args.out)


if __name__ == "__main__":
    main()
