"""corojax against OpenSees (``openseespy``, 3D corotational beams) on the same static problems, side by side.

Problems (each built once as a corojax Scene; the OpenSees model is made from the built Model: the same nodes,
connectivity, section constants, supports and world-axis dead loads):

- ``end_moment``: ``cj.scenes.cantilever_end_moment(n, turns=0.25)`` (L = 1, section 0.1 x 0.1, E = 1e7), the end
  moment that rolls the cantilever into a quarter circle, at ``--sizes`` elements (default 10, 100, 1000).
  Closed form: the nodes lie on the circle of radius ``R = 2 L / pi``; the tip at ``(R, 0, R)``
  (:func:`quarter_circle_tip`). Error: ``|tip - (R, 0, R)| / L``; ``node_error``: the largest node distance from
  ``cj.scenes.cantilever_end_moment_solution`` over L.
- ``bend_45``: ``cj.scenes.bend_45(8, load=P)`` (Bathe-Bolourchi), P = 300, 450, 600, each solved from P = 0.
  Reference: the tip coordinates of Simo & Vu-Quoc (1986) in ``cj.scenes.BEND_45_REFERENCE`` (4 digits). Error:
  ``|tip - tip_ref| / |tip_ref|`` (as in ``tests/test_statics.py``).

Convergence tests. corojax: ``solve_static(tol=--tol, max_iterations=--max-iterations)`` (defaults 1e-8 and 25,
its own float64 defaults): ``|r| <= tol |f_ref|`` (2-norm over the free dofs, ``|f_ref|`` the norm of the full
reference load) or an increment at the round-off level (``<= 100 eps``), AND the last increment ``<= 1e-6`` (max
norm, translations over the model's length scale: 1 for ``end_moment``, 76.5 for ``bend_45``). OpenSees has no
such combined test; one row per test of ``--opensees-tests``, each with ``max_iterations`` per load step:
``NormUnbalance`` at ``tol |f_ref|`` (2-norm of the unbalanced forces and moments: corojax's residual half, without
its round-off escape, so OpenSees fails where the residual cannot get below ``tol |f_ref|`` in float64) and
``NormDispIncr`` at ``--increment-tol`` (default 1e-6: the 2-norm of the whole increment, translations in model
units, rotations in radians; corojax's increment half, stricter on translations where the length scale is above
1, and no residual check). ``tip_distance_to_corojax`` on the OpenSees rows: ``|tip_os - tip_cj|`` (the corojax
equal-step row). OpenSees model: ``elasticBeamColumn`` elements with ``geomTransf('Corotational', ..., 0, 0, 1)``
(both sections are square, so the orientation vector only names the axes), ``ndm=3, ndf=6``,
``LoadControl(1 / N)``, ``Newton`` (tangent formed every iteration), ``BandGeneral`` system with ``RCM``
numbering, ``Plain`` constraints; ``analyze(1)`` N times, the Newton iterations summed over the steps from
``testIter()``.

Load steps. For each code the smallest number N of equal load steps that converges, from the ladder ``--ladder``
(1, 2, 3, 5, 10, 20, 50, 100, 200, 500), then bisected between the last failure and the first success (an N
between them can fail again: convergence need not be monotone in N; the reported N converged, the N - 1 below it
failed where ``bisected`` is true). corojax's equal-step mode is ``solve_static(steps=N, max_cutbacks=0)`` (no
load-increment halving, the same rule as ``LoadControl``). The second corojax row is the same with Crisfield's energy
line search on (``line_search_steps=--line-search-steps``, default 8), the third with Chebyshev's second-order
correction of each Newton step (``second_order=True``). The fourth (``mode`` "default cut-back")
searches the same way with solve_static's default cut-back, ``max_cutbacks=10`` (an attempt that fails halves the
load increment, at most 10 times per level, and it doubles again after each success that does not directly follow
a failure): ``steps`` is then the number of load levels requested, ``cutbacks`` the failed attempts, and
``load_increments_taken`` the increments that converged (``StaticResult.substeps`` summed); ``iterations`` counts
those of the failed attempts too.

Times: OpenSees ``wall_s`` is the median of ``--repeats`` complete runs at the chosen N (model definition plus
``analyze``; ``analysis_s`` the ``analyze`` part alone); corojax ``first_call_s`` is the first call at N (trace,
compile, run; ``first_call_compiled`` is false where an earlier row had compiled the same program: bend_45 at
another load), ``wall_s`` the median of ``--repeats`` further calls (no recompilation). ``s_per_iteration`` is
``wall_s`` (OpenSees: ``analysis_s``) over the Newton iterations. The machine's cores may be shared with other
jobs: the 1-minute load average is recorded before and after each row.

    python benchmarks/compare_opensees.py [--sizes 10 100 1000] [--loads 300 450 600] [--repeats 3]
        [--only end_moment bend_45] [--opensees-tests NormUnbalance NormDispIncr] [--out FILE] [--plot FILE.png]

Needs ``openseespy`` (``pip install -e ".[peers]"``). Without it (or with ``COROJAX_BENCH_NO_OPENSEES=1`` in the
environment, which makes the script behave as if it were absent) it prints one message to stderr and exits with
status 0 without running anything (no corojax half either: the point of the script is the side-by-side). Prints
machine-tagged JSON (and writes it to ``--out``, default ``benchmarks/results/compare_opensees.json``).
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import importlib.util
import math
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
_HERE = os.path.dirname(os.path.abspath(__file__))
# measure the checkout this script is in, not whichever corojax the environment has installed
sys.path.insert(0, os.path.dirname(_HERE))
sys.path.insert(0, _HERE)  # _common, also when this file is imported by the tests

import numpy as np  # noqa: E402

ABSENT_ENV = "COROJAX_BENCH_NO_OPENSEES"
ABSENT_MESSAGE = (
    "compare_opensees.py: openseespy is not available ({reason}); nothing was run. "
    'Install the optional extra with `pip install -e ".[peers]"` (or `pip install openseespy`) to compare.'
)
DEFAULT_LADDER = (1, 2, 3, 5, 10, 20, 50, 100, 200, 500)


def quarter_circle_tip(length: float = 1.0) -> np.ndarray:
    """Closed-form tip of a cantilever of length ``L`` rolled into a quarter circle by an end moment
    ``M = pi E I / (2 L)`` about ``-y`` (root at the origin, initially along +x): ``(R, 0, R)``, ``R = 2 L / pi``."""
    radius = 2.0 * length / math.pi
    return np.array([radius, 0.0, radius])


def import_openseespy():
    """``(module, None)``, or ``(None, reason)`` when openseespy cannot be imported.

    openseespy 3.7.1.x wheels for Linux ship ``openseespylinux/lib/libblas.so.3`` (and the libgfortran, libquadmath,
    libgomp and liblapack it needs) but the extension module does not find them (``libblas.so.3: cannot open
    shared object file``, re-raised as ``RuntimeError: Failed to import openseespy on Linux.``) unless they are
    loaded first with ``RTLD_GLOBAL``: on a failed import the wheel's own libraries are loaded and the import is
    tried once more.
    """
    if os.environ.get(ABSENT_ENV):
        return None, f"{ABSENT_ENV} is set"
    if importlib.util.find_spec("openseespy") is None:
        return None, "no module named 'openseespy'"
    try:
        import openseespy.opensees as ops  # noqa: PLC0415

        return ops, None
    except Exception as err:  # noqa: BLE001  (openseespylinux turns the ImportError into a RuntimeError)
        first = f"{type(err).__name__}: {err}"
    spec = importlib.util.find_spec("openseespylinux")
    libs = []
    if spec is not None and spec.submodule_search_locations:
        for root in spec.submodule_search_locations:
            libs += sorted(glob.glob(os.path.join(root, "lib", "*.so*")))
    if not libs:
        return None, f"import failed ({first}) and the wheel has no openseespylinux/lib/*.so* to preload"
    # libblas.so.3 needs the wheel's libgfortran.so.4 (which needs its libquadmath.so.0): load in dependency
    # order by retrying what failed until nothing more loads
    pending, error = list(libs), None
    while pending:
        failed = []
        for lib in pending:
            try:
                ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
            except OSError as err:
                failed.append(lib)
                error = err
        if len(failed) == len(pending):
            return None, f"import failed ({first}); preloading the wheel's {failed} failed: {error}"
        pending = failed
    try:
        import openseespy.opensees as ops  # noqa: PLC0415

        return ops, None
    except Exception as err:  # noqa: BLE001
        return None, f"import failed ({first}); after preloading {libs}: {type(err).__name__}: {err}"


def _load_average() -> float:
    return round(os.getloadavg()[0], 2)


# ----------------------------------------------------------------------------------------------------------------
# the problems


def problems(args):
    """``[(name, setting, scene factory, closed form / reference info)]``."""
    import corojax as cj  # noqa: PLC0415

    out = []
    if "end_moment" in args.only:
        for n in args.sizes:
            out.append(("end_moment", {"elements": n, "turns": 0.25},
                        lambda n=n: cj.scenes.cantilever_end_moment(n, turns=0.25, length=1.0)))
    if "bend_45" in args.only:
        for p in args.loads:
            out.append(("bend_45", {"elements": 8, "load": p}, lambda p=p: cj.scenes.bend_45(8, load=p)))
    return out


def accuracy(name: str, setting: dict, x: np.ndarray, x0: np.ndarray) -> dict:
    """Error of the converged node positions ``x`` against the closed form / literature (see the module docstring)."""
    import corojax as cj  # noqa: PLC0415

    tip = x[-1]
    if name == "end_moment":
        exact = cj.scenes.cantilever_end_moment_solution(setting["elements"], setting["turns"], 1.0)
        return {"tip": [float(v) for v in tip],
                "tip_error": float(np.linalg.norm(tip - quarter_circle_tip(1.0))),  # over L = 1
                "node_error": float(np.max(np.linalg.norm(x - exact, axis=1)))}
    ref = np.asarray(cj.scenes.BEND_45_REFERENCE[float(setting["load"])])
    return {"tip": [float(v) for v in tip], "tip_error": float(np.linalg.norm(tip - ref) / np.linalg.norm(ref)),
            "tip_travel": float(np.linalg.norm(tip - x0[-1]))}


# ----------------------------------------------------------------------------------------------------------------
# OpenSees


def _fixed_dofs(model) -> np.ndarray:
    """``(n_nodes, 6)`` 1 where the dof is supported."""
    fixed = np.ones(6 * model.n_nodes, dtype=int)
    fixed[np.asarray(model.dofs.free.array)] = 0
    return fixed.reshape(-1, 6)


def opensees_run(ops, model, steps: int, test: str, tol: float, increment_tol: float, max_iterations: int) -> dict:
    """Define ``model`` in OpenSees and analyze it in ``steps`` equal load steps: converged, iterations, times, x."""
    t0 = time.perf_counter()
    ops.wipe()
    ops.logFile(os.devnull, "-noEcho")  # OpenSees prints every failed step of the search otherwise
    ops.model("basic", "-ndm", 3, "-ndf", 6)
    x0 = np.asarray(model.x0, dtype=np.float64)
    for i, p in enumerate(x0):
        ops.node(i + 1, *map(float, p))
    for i, row in enumerate(_fixed_dofs(model)):
        if row.any():
            ops.fix(i + 1, *map(int, row))
    ops.geomTransf("Corotational", 1, 0.0, 0.0, 1.0)
    conn = np.asarray(model.beams.nodes.array)
    sec = {k: np.broadcast_to(np.asarray(getattr(model.beams.section, k), dtype=np.float64), (len(conn),))
           for k in ("A", "E", "G", "J", "Iy", "Iz")}
    for e, (a, b) in enumerate(conn):
        ops.element("elasticBeamColumn", e + 1, int(a) + 1, int(b) + 1, float(sec["A"][e]), float(sec["E"][e]),
                    float(sec["G"][e]), float(sec["J"][e]), float(sec["Iy"][e]), float(sec["Iz"][e]), 1)
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    force, moment = np.asarray(model.force, np.float64), np.asarray(model.moment, np.float64)
    loads = np.concatenate([force, moment], axis=1)
    for i in np.flatnonzero(np.any(loads != 0.0, axis=1)):
        ops.load(int(i) + 1, *map(float, loads[i]))
    free = np.asarray(model.dofs.free.array)
    f_ref = float(np.linalg.norm(loads.reshape(-1)[free])) or 1.0
    ops.system("BandGeneral")
    ops.numberer("RCM")
    ops.constraints("Plain")
    if test == "NormUnbalance":
        ops.test("NormUnbalance", tol * f_ref, max_iterations, 0)
    else:
        ops.test("NormDispIncr", increment_tol, max_iterations, 0)
    ops.algorithm("Newton")
    ops.integrator("LoadControl", 1.0 / steps)
    ops.analysis("Static")
    t1 = time.perf_counter()
    iterations, done, norm_at_failure = 0, 0, None
    for _ in range(steps):
        ok = ops.analyze(1)
        iterations += int(ops.testIter())
        if ok != 0:
            norms = list(ops.testNorm())
            norm_at_failure = float(norms[-1]) if norms else None  # the test's norm after its last iteration
            break
        done += 1
    t2 = time.perf_counter()
    x = np.array([ops.nodeCoord(i + 1) for i in range(model.n_nodes)]) + np.array(
        [ops.nodeDisp(i + 1)[:3] for i in range(model.n_nodes)])
    ops.wipe()
    return {"converged": done == steps, "steps_done": done, "iterations": iterations,
            "norm_at_failure": norm_at_failure, "test_tolerance": tol * f_ref if test == "NormUnbalance" else increment_tol,
            "define_s": t1 - t0,
            "analysis_s": t2 - t1, "wall_s": t2 - t0, "x": x}


# ----------------------------------------------------------------------------------------------------------------
# corojax


def corojax_run(model, steps: int, tol: float, max_iterations: int, max_cutbacks: int,
                line_search_steps: int = 0, second_order: bool = False) -> dict:
    import corojax as cj  # noqa: PLC0415

    t0 = time.perf_counter()
    res = cj.solve_static(model, steps=steps, tol=tol, max_iterations=max_iterations, max_cutbacks=max_cutbacks,
                          line_search_steps=line_search_steps, second_order=second_order, throw=False)
    res.x.block_until_ready()
    wall = time.perf_counter() - t0
    return {"converged": bool(res.success), "steps_done": int(np.asarray(res.converged).sum()),
            "iterations": int(np.asarray(res.iterations).sum()), "cutbacks": int(np.asarray(res.cutbacks).sum()),
            "substeps": int(np.asarray(res.substeps).sum()),
            "iterations_per_step": [int(i) for i in np.asarray(res.iterations)], "wall_s": wall,
            "x": np.asarray(res.x, dtype=np.float64)}


def smallest_steps(run, ladder) -> tuple[int | None, list, bool]:
    """The smallest N of ``ladder`` for which ``run(N)`` converges, then bisected down between the last failure
    and it: ``(N or None, [(N, converged)] tried, bisected)``."""
    tried, fail, found = [], 0, None
    for n in ladder:
        ok = run(n)["converged"]
        tried.append((n, ok))
        if ok:
            found = n
            break
        fail = n
    if found is None:
        return None, tried, False
    lo, hi = fail, found  # lo failed (0: nothing below), hi converged
    while hi - lo > 1:
        mid = (lo + hi) // 2
        ok = run(mid)["converged"]
        tried.append((mid, ok))
        lo, hi = (lo, mid) if ok else (mid, hi)
    return hi, tried, hi - 1 == lo and lo > 0


def _round(v, digits=5):
    return None if v is None else round(float(v), digits)


_COMPILED: set = set()  # (problem, elements, steps, max_cutbacks, line search, second order) compiled in this process

EQUAL, SEARCHED = "equal steps (max_cutbacks=0)", "equal steps + line search"
SECOND = "equal steps + second-order correction"
CUT_BACK = "default cut-back (max_cutbacks=10)"


def compare(name, setting, factory, ops, args) -> list[dict]:
    """The OpenSees rows, the corojax equal-step rows (plain, with the line search, with the second-order correction)
    and the corojax default row of one problem."""
    model = factory().build()
    rows = []
    base = {"problem": name, **setting, "free_dofs": int(model.dofs.n_free)}

    # OpenSees, each convergence test: smallest N, then repeats at N
    for test in args.opensees_tests:
        load0 = _load_average()

        def run(n, test=test):
            return opensees_run(ops, model, n, test, args.tol, args.increment_tol, args.max_iterations)

        last = {}

        def run(n, run=run, last=last):
            last.update(out := run(n))
            return out

        n_os, tried, bisected = smallest_steps(run, args.ladder)
        row = {**base, "code": "opensees", "mode": f"LoadControl, equal steps, test {test}", "steps_tried": tried,
               "bisected": bisected, "steps": n_os, "converged": n_os is not None}
        if n_os is not None:
            runs = [run(n_os) for _ in range(max(args.repeats, 1))]
            r = runs[0]
            wall = statistics.median(o["wall_s"] for o in runs)
            analysis = statistics.median(o["analysis_s"] for o in runs)
            row.update({"load_increments_taken": n_os, "iterations": r["iterations"], "wall_s": _round(wall),
                        "analysis_s": _round(analysis),
                        "define_s": _round(statistics.median(o["define_s"] for o in runs)),
                        "s_per_iteration": _round(analysis / max(r["iterations"], 1), 6),
                        "wall_s_all": [_round(o["wall_s"]) for o in runs],
                        **accuracy(name, setting, r["x"], np.asarray(model.x0))})
        else:  # why the last (largest) N failed: the test's norm at the end of its failed step, and its tolerance
            row.update({"failed_at_step": last["steps_done"] + 1, "norm_at_failure": last["norm_at_failure"],
                        "test_tolerance": last["test_tolerance"]})
        row["load_average_1min"] = [load0, _load_average()]
        rows.append(row)
        print(f"  opensees  {name} {setting} {test}: steps {n_os} tried {tried} wall {row.get('wall_s')} s",
              file=sys.stderr, flush=True)

    # corojax: equal steps (no cut-back), the same with the line search and with the second-order correction, then
    # with the default cut-back
    modes = ((EQUAL, 0, 0, False), (SEARCHED, 0, args.line_search_steps, False), (SECOND, 0, 0, True),
             (CUT_BACK, 10, 0, False))
    for mode, cut, search, second in modes:
        load0 = _load_average()
        kwargs = dict(tol=args.tol, max_iterations=args.max_iterations, max_cutbacks=cut, line_search_steps=search,
                      second_order=second)
        first_calls = {}

        def run(n, kwargs=kwargs, first_calls=first_calls, cut=cut, search=search, second=second):
            key = (name, setting["elements"], n, cut, search, second)  # bend_45 at another load: the same program
            out = corojax_run(model, n, **kwargs)
            if n not in first_calls:
                first_calls[n] = (out["wall_s"], key not in _COMPILED)
                _COMPILED.add(key)
            return out

        n_cj, tried, bisected = smallest_steps(run, args.ladder)
        row = {**base, "code": "corojax", "mode": mode, "steps_tried": tried, "bisected": bisected,
               "steps": n_cj, "converged": n_cj is not None}
        if search:
            row["line_search_steps"] = search
        if n_cj is not None:
            runs = [run(n_cj) for _ in range(max(args.repeats, 1))]
            r = runs[0]
            wall = statistics.median(o["wall_s"] for o in runs)
            row.update({"load_increments_taken": r["substeps"], "cutbacks": r["cutbacks"],
                        "iterations": r["iterations"], "iterations_per_step": r["iterations_per_step"],
                        "first_call_s": _round(first_calls[n_cj][0], 3),
                        "first_call_compiled": first_calls[n_cj][1], "wall_s": _round(wall),
                        "s_per_iteration": _round(wall / max(r["iterations"], 1), 6),
                        "wall_s_all": [_round(o["wall_s"]) for o in runs],
                        **accuracy(name, setting, r["x"], np.asarray(model.x0))})
        row["load_average_1min"] = [load0, _load_average()]
        rows.append(row)
        print(f"  corojax   {name} {setting} {mode}: steps {n_cj} tried {tried} wall {row.get('wall_s')} s "
              f"first {row.get('first_call_s')} s", file=sys.stderr, flush=True)
    cj_tip = next((r.get("tip") for r in rows if r["code"] == "corojax"), None)  # the equal-step row
    for r in rows:
        if r["code"] == "opensees" and r.get("tip") and cj_tip:
            r["tip_distance_to_corojax"] = float(np.linalg.norm(np.subtract(r["tip"], cj_tip)))
    return rows


def plot(rows: list[dict], path: str) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    labels = []
    for r in rows:
        lab = f"{r['problem']}\n{r['elements']} el" + (f", P={r['load']:g}" if "load" in r else "")
        if lab not in labels:
            labels.append(lab)
    series = {f"OpenSees ({t})": ("opensees", f"LoadControl, equal steps, test {t}")
              for t in ("NormUnbalance", "NormDispIncr") if any(r["mode"].endswith(t) for r in rows)}
    series["corojax (equal steps)"] = ("corojax", EQUAL)
    series["corojax (equal steps + line search)"] = ("corojax", SEARCHED)
    series["corojax (equal steps + second-order correction)"] = ("corojax", SECOND)
    series["corojax (cut-back on)"] = ("corojax", CUT_BACK)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    width = 0.8 / len(series)
    for k, (name, (code, mode)) in enumerate(series.items()):
        sel = [r for r in rows if r["code"] == code and r["mode"] == mode]
        xs = np.arange(len(sel)) + (k - (len(series) - 1) / 2) * width
        for ax, key in zip(axes, ("load_increments_taken", "iterations", "wall_s")):
            ax.bar(xs, [r.get(key) or 0 for r in sel], width, label=name)
    for ax, title in zip(axes, ("load increments taken (equal steps: the fewest that converge; no bar: none did)", "Newton iterations, total",
                                "wall time [s] (corojax: compile excluded)")):
        ax.set_xticks(np.arange(len(labels)))
        ax.set_xticklabels(labels, fontsize=7)
        ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=["end_moment", "bend_45"], default=["end_moment", "bend_45"])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000], help="end_moment elements")
    parser.add_argument("--loads", type=float, nargs="+", default=[300.0, 450.0, 600.0], help="bend_45 tip loads")
    parser.add_argument("--ladder", type=int, nargs="+", default=list(DEFAULT_LADDER),
                        help="equal load step counts tried, in order")
    parser.add_argument("--tol", type=float, default=1e-8, help="residual tolerance relative to |f_ref|")
    parser.add_argument("--increment-tol", type=float, default=1e-6,
                        help="OpenSees NormDispIncr tolerance (2-norm of the increment)")
    parser.add_argument("--opensees-tests", nargs="+", choices=["NormUnbalance", "NormDispIncr"],
                        default=["NormUnbalance", "NormDispIncr"], help="OpenSees convergence tests, one row each")
    parser.add_argument("--max-iterations", type=int, default=25, help="Newton iterations per load step")
    parser.add_argument("--line-search-steps", type=int, default=8, help="corojax's line-search row")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs at the chosen step count")
    parser.add_argument("--out", default=os.path.join(_HERE, "results", "compare_opensees.json"),
                        help="write the JSON here too ('' not to)")
    parser.add_argument("--plot", default=None, help="write a bar chart here (needs matplotlib)")
    args = parser.parse_args(argv)

    ops, reason = import_openseespy()
    if ops is None:
        print(ABSENT_MESSAGE.format(reason=reason), file=sys.stderr)
        return 0

    import jax  # noqa: PLC0415

    from _common import emit, machine  # noqa: PLC0415

    try:
        from importlib.metadata import version  # noqa: PLC0415

        os_version = version("openseespy")
    except Exception:  # noqa: BLE001
        os_version = "unknown"
    t0 = time.perf_counter()
    rows = []
    for name, setting, factory in problems(args):
        rows += compare(name, setting, factory, ops, args)
    report = {"benchmark": "compare_opensees", **machine(openseespy=os_version), "jax_backend": jax.default_backend(),
              "tol": args.tol, "increment_tol": args.increment_tol,
              "opensees_tests": args.opensees_tests, "max_iterations": args.max_iterations,
              "line_search_steps": args.line_search_steps, "ladder": args.ladder, "repeats": args.repeats,
              "total_s": round(time.perf_counter() - t0, 1),
              "error": {"end_moment": "|tip - (R, 0, R)| / L, R = 2 L / pi (node_error: max node distance from the "
                                      "chord-polygon closed form / L)",
                        "bend_45": "|tip - tip_ref| / |tip_ref|, tip_ref: Simo & Vu-Quoc (1986)"},
              "rows": rows}
    emit(report, args.out or None)
    if args.plot:
        plot(rows, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
