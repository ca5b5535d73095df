"""Solid cantilever block (10:1:1) under a small tip shear: convergence to beam theory and cost, per element type.

For each element type (Tetra4, Tetra10, Hexa8, Hexa20) and mesh level ``n`` (``10 n x n x n`` cells of
``corojax.meshes.box``; tetrahedral meshes split each cell into 6): free dofs, the face-mean tip deflection
relative to Timoshenko's ``P L^3 / (3 E I) + P L / (k G A)`` (and to Euler-Bernoulli), the first call of
``solve_static`` (trace + compile + run) and the median of repeated calls (run only), Newton iterations. Linear
regime: tip deflection ``1e-5 L``. A 3-D block with a fully clamped root does not tend exactly to Timoshenko's
value (root warping restrained, Poisson's effect at the clamp): the finest Hexa20 result is reported beside it.

    python benchmarks/solid_convergence.py [--levels 1 2 3] [--repeats 3] [--out FILE]

Prints machine-tagged JSON (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402

import corojax as cj  # noqa: E402
from _common import emit, machine  # noqa: E402

CELLS = {"Tetra4": "tetra", "Tetra10": "tetra10", "Hexa8": "hexahedron", "Hexa20": "hexahedron20"}
E, NU, LENGTH, WIDTH = 1.0e3, 0.3, 10.0, 1.0


def tip_load() -> float:
    """Tip force giving an Euler-Bernoulli deflection of 1e-5 L."""
    return 1e-5 * LENGTH * 3.0 * E * WIDTH**4 / 12.0 / LENGTH**3


def run_case(cell: str, n: int, repeats: int, kinematics: str = "corotational") -> dict:
    P = tip_load()
    t0 = time.perf_counter()
    sc, tip, share = cj.scenes.solid_cantilever(n, cell=cell, length=LENGTH, width=WIDTH, force=(0.0, 0.0, -P),
                                                material=cj.Material(E=E, nu=NU))
    model = sc.build(kinematics=kinematics)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = cj.solve_static(model, steps=1)
    jax.block_until_ready(res.x)
    t_first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(cj.solve_static(model, steps=1).x)
        runs.append(time.perf_counter() - t0)
    w = -float(np.sum(share * (np.asarray(res.x)[tip, 2] - np.asarray(model.x0)[tip, 2])))
    eb, timo = cj.scenes.timoshenko_tip_deflection(P, LENGTH, WIDTH, E, NU)
    return {
        "n": n,
        "elements": sum(g.count for g in model.solids),
        "free_dofs": model.dofs.n_free,
        "tip_deflection": w,
        "ratio_timoshenko": w / timo,
        "ratio_euler_bernoulli": w / eb,
        "iterations": int(res.iterations[0]),
        "build_s": t_build,
        "first_call_s": t_first,
        "run_s": statistics.median(runs),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--max-dofs", type=int, default=12000, help="skip meshes with more free dofs")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    eb, timo = cj.scenes.timoshenko_tip_deflection(tip_load(), LENGTH, WIDTH, E, NU)
    table = {}
    for name, cell in CELLS.items():
        rows = []
        for n in args.levels:
            sc, _, _ = cj.scenes.solid_cantilever(n, cell=cell, length=LENGTH, width=WIDTH)
            dofs = sc.build().dofs.n_free
            if dofs > args.max_dofs:
                break
            rows.append(run_case(cell, n, args.repeats))
            print(f"{name} n={n}: {rows[-1]}", file=sys.stderr)
        table[name] = rows
    out = {
        "benchmark": "solid_convergence",
        "machine": machine(),
        "setup": {"E": E, "nu": NU, "length": LENGTH, "width": WIDTH, "tip_force": tip_load(),
                  "euler_bernoulli": eb, "timoshenko": timo},
        "results": table,
    }
    emit(out, args.out, indent=1)


if __name__ == "__main__":
    main()
