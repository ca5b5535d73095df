"""Benchmark of the sparse linear solvers considered for ``corojax.linalg`` on beam-chain tangents (CPU, float64).

Matrices: a chain of 3D Euler-Bernoulli beam elements (6 dofs per node, 12x12 element blocks, random element
orientations, small diagonal shift), symmetric positive definite (``spd``) or with a non-symmetric perturbation
of every element block on the same pattern (``nonsym``). For each size and method it reports, as JSON:
the median run time of a jitted solve (one call, dispatch included) and of ``jax.grad`` of ``w . x`` with respect
to the values and the rhs, the time per solve inside one compiled ``fori_loop`` (as in a Newton iteration), the
compile times (lowering + XLA compilation, measured apart from the runs), vmap over 4 value sets and over 8
right-hand sides, and the error against ``scipy.sparse.linalg.splu``. The methods of one matrix are timed in
interleaved rounds, so that they share the machine's noise. Index arrays are always jit
ARGUMENTS (closure constants make XLA constant-fold the library's sorts: see the reference measurements).

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/linear_solvers.py                       # defaults, about 1-2 minutes
    OPENBLAS_NUM_THREADS=1 python benchmarks/linear_solvers.py --sizes 600,6000 --reps 11 --methods all --out b.json
    OPENBLAS_NUM_THREADS=1 python benchmarks/linear_solvers.py --small                # Dense vs SparseDirect, small n
    OPENBLAS_NUM_THREADS=1 python benchmarks/linear_solvers.py --plot solvers.png
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spl  # noqa: E402

jax.config.update("jax_enable_x64", True)

from corojax import linalg as la  # noqa: E402

# ------------------------------------------------------------------------------------------------------------------
# Test matrices
# ------------------------------------------------------------------------------------------------------------------


def beam_local_stiffness(L=1.0, E=1.0, G=0.4, A=1e-2, Iy=1e-5, Iz=2e-5, J=1.5e-5) -> np.ndarray:
    """12x12 local stiffness of a 3D Euler-Bernoulli beam, dofs (u, v, w, rx, ry, rz) at both ends."""
    K = np.zeros((12, 12))
    K[np.ix_([0, 6], [0, 6])] += E * A / L * np.array([[1, -1], [-1, 1]])
    K[np.ix_([3, 9], [3, 9])] += G * J / L * np.array([[1, -1], [-1, 1]])
    for EI, iv, ir, s in ((E * Iz, 1, 5, 1.0), (E * Iy, 2, 4, -1.0)):
        idx = [iv, ir, iv + 6, ir + 6]
        K[np.ix_(idx, idx)] += EI / L**3 * np.array(
            [[12, 6 * L * s, -12, 6 * L * s], [6 * L * s, 4 * L * L, -6 * L * s, 2 * L * L],
             [-12, -6 * L * s, 12, -6 * L * s], [6 * L * s, 2 * L * L, -6 * L * s, 4 * L * L]]
        )
    return K


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def beam_chain_entries(n: int, nonsym: bool = False, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Repeated COO entries ``(rows, cols, vals)`` of an ``n``-dof beam chain (``n`` a multiple of 6)."""
    if n % 6 or n < 12:
        raise ValueError(f"n must be a multiple of 6 and >= 12, got {n}")
    rng = np.random.default_rng(seed)
    Kl = beam_local_stiffness()
    ne = n // 6 - 1
    T = np.stack([np.kron(np.eye(4), _rotation(rng)) for _ in range(ne)])  # (ne, 12, 12)
    Ke = np.einsum("eji,jk,ekl->eil", T, Kl, T)
    if nonsym:
        Ke = Ke + 0.05 * np.abs(Ke).max(axis=(1, 2), keepdims=True) * rng.standard_normal(Ke.shape)
    dofs = 6 * np.arange(ne)[:, None] + np.arange(12)[None, :]
    rows = np.broadcast_to(dofs[:, :, None], Ke.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, :], Ke.shape).ravel()
    d = np.arange(n)
    shift = np.full(n, 1e-3 * Kl.diagonal().mean())
    return np.concatenate([rows, d]), np.concatenate([cols, d]), np.concatenate([Ke.ravel(), shift])


def assembled(n: int, nonsym: bool) -> tuple[la.SparsityPattern, jax.Array]:
    """Pattern and assembled values of the beam chain."""
    r, c, v = beam_chain_entries(n, nonsym)
    pattern, slots = la.SparsityPattern.from_entries(r, c, n)
    values = jax.ops.segment_sum(jnp.asarray(v), jnp.asarray(slots), pattern.nnz)
    return pattern, values


# ------------------------------------------------------------------------------------------------------------------
# Candidate methods: each maps (pattern) -> (args_of_index_data, f(index_data, values, b) -> x)
# ------------------------------------------------------------------------------------------------------------------


def _klujax():
    import klujax  # noqa: PLC0415

    return klujax


def m_corojax(solver):
    def make(p):
        state = solver.init(p)
        return state, lambda st, v, b: solver.solve(st, v, b)

    return make


def m_klujax_solve_own_vjp(p):
    klujax = _klujax()

    @jax.custom_vjp
    def f(ij, v, b):
        return klujax.solve(ij[0], ij[1], v, b)

    def fwd(ij, v, b):
        x = klujax.solve(ij[0], ij[1], v, b)
        return x, (ij, v, x)

    def bwd(res, g):
        (r, c), v, x = res
        lam = klujax.solve(c, r, v, g)
        return (None, None), -lam[r] * x[c], lam

    f.defvjp(fwd, bwd)
    return (p.rows, p.cols), f


def m_klujax_solve_library_ad(p):
    klujax = _klujax()
    return (p.rows, p.cols), lambda ij, v, b: klujax.solve(ij[0], ij[1], v, b)


def _with_symbol(p, call):
    klujax = _klujax()
    symbolic = klujax.analyze(p.rows, p.cols, p.n)

    @jax.custom_vjp
    def f(ij, v, b):
        return call(klujax, ij, v, b, symbolic, False)

    def fwd(ij, v, b):
        x = f(ij, v, b)
        return x, (ij, v, x)

    def bwd(res, g):
        (r, c), v, x = res
        lam = call(klujax, (r, c), v, g, symbolic, True)
        return (None, None), -lam[r] * x[c], lam

    f.defvjp(fwd, bwd)
    f.keep_alive = symbolic  # the compiled program holds the raw address
    return (p.rows, p.cols), f


def m_klujax_solve_with_symbol(p):
    def call(klujax, ij, v, b, symbolic, t):
        fn = klujax.tsolve_with_symbol if t else klujax.solve_with_symbol
        return fn(ij[0], ij[1], v, b, symbolic)

    return _with_symbol(p, call)


def m_klujax_symbol_primitive(p):
    def call(klujax, ij, v, b, symbolic, t):
        prim = klujax.tsolve_with_symbol_f64 if t else klujax.solve_with_symbol_f64
        h = jnp.asarray(symbolic.raw, dtype=jnp.uint64)
        return prim.bind(ij[0], ij[1], v[None, :], b[None, :, None], h)[0, :, 0]

    return _with_symbol(p, call)


def m_scipy_splu(p):
    n = p.n

    def host(r, c, v, b, trans):
        a = sp.csc_matrix((np.asarray(v), (np.asarray(r), np.asarray(c))), shape=(n, n))
        return spl.splu(a).solve(np.asarray(b), trans="T" if trans else "N")

    def call(ij, v, b, trans):
        return jax.pure_callback(
            lambda r, c, vv, bb: host(r, c, vv, bb, trans), jax.ShapeDtypeStruct(b.shape, b.dtype),
            ij[0], ij[1], v, b, vmap_method="sequential",
        )

    @jax.custom_vjp
    def f(ij, v, b):
        return call(ij, v, b, False)

    def fwd(ij, v, b):
        x = call(ij, v, b, False)
        return x, (ij, v, x)

    def bwd(res, g):
        (r, c), v, x = res
        lam = call((r, c), v, g, True)
        return (None, None), -lam[r] * x[c], lam

    f.defvjp(fwd, bwd)
    return (p.rows, p.cols), f


def m_jax_experimental_spsolve(p):
    from jax.experimental.sparse.linalg import spsolve  # noqa: PLC0415

    # CSR: sort the CSC-ordered pattern by row; values are permuted inside the jitted function
    rows, cols = np.asarray(p.rows), np.asarray(p.cols)
    perm = np.lexsort((cols, rows))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=p.n))]).astype(np.int32)
    data = (jnp.asarray(perm.astype(np.int32)), jnp.asarray(cols[perm]), jnp.asarray(indptr))
    return data, lambda d, v, b: spsolve(v[d[0]], d[1], d[2], b)


METHODS = {
    "corojax.SparseDirect": m_corojax(la.SparseDirect()),
    "corojax.SparseDirect(refine=False)": m_corojax(la.SparseDirect(refine=False)),
    "corojax.SparseDirect(refine=False, singular_rtol=None)": m_corojax(la.SparseDirect(refine=False,
                                                                                         singular_rtol=None)),
    "corojax.Dense": m_corojax(la.Dense()),
    "klujax.solve + own custom_vjp": m_klujax_solve_own_vjp,
    "klujax.solve, library AD": m_klujax_solve_library_ad,
    "klujax.solve_with_symbol (public, lexsorts)": m_klujax_solve_with_symbol,
    "klujax solve_with_symbol_f64 primitive (no sort)": m_klujax_symbol_primitive,
    "scipy splu + pure_callback": m_scipy_splu,
    "jax.experimental.sparse spsolve": m_jax_experimental_spsolve,
}
DEFAULT_METHODS = [
    "corojax.SparseDirect",
    "corojax.SparseDirect(refine=False)",
    "corojax.Dense",
    "klujax.solve + own custom_vjp",
    "klujax solve_with_symbol_f64 primitive (no sort)",
    "scipy splu + pure_callback",
]
DENSE_MAX_N = 3000  # dense LU at 6000 takes about 9 s a solve here


# ------------------------------------------------------------------------------------------------------------------
# Timing
# ------------------------------------------------------------------------------------------------------------------


def _compile(fn, *args):
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - t0


def _median_ms(compiled, args, reps):
    jax.block_until_ready(compiled(*args))  # warm-up
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def bench_case(names, n, nonsym, reps, vmap=True, loop=5):
    """Timings of several methods on one matrix (interleaved, so they share the machine's noise): list of dicts."""
    pattern, values = assembled(n, nonsym)
    rng = np.random.default_rng(1)
    b = jnp.asarray(rng.standard_normal(n))
    w = jnp.asarray(rng.standard_normal(n))
    a = sp.csc_matrix((np.asarray(values), (np.asarray(pattern.rows), np.asarray(pattern.cols))), shape=(n, n))
    x_ref = spl.splu(a).solve(np.asarray(b))
    values4 = jnp.stack([values * (1 + 0.1 * k) for k in range(4)])
    rhs8 = jnp.stack([b * (k + 1) for k in range(8)])
    rows, runs = [], []  # runs: (row, key, compiled, args, scale); vmap runs are timed in fewer rounds
    for name in names:
        out = {"n": n, "matrix": "nonsym" if nonsym else "spd", "method": name, "nnz": pattern.nnz}
        rows.append(out)
        try:
            data, f = METHODS[name](pattern)
            compiled, out["compile_s"] = _compile(f, data, values, b)
            x = np.asarray(compiled(data, values, b))
            out["rel_err_vs_splu"] = float(np.abs(x - x_ref).max() / np.abs(x_ref).max())
            runs.append((out, "solve_ms", compiled, (data, values, b), 1.0))
            grad = jax.grad(lambda d, v, bb: jnp.dot(w, f(d, v, bb)), argnums=(1, 2))
            gcompiled, out["grad_compile_s"] = _compile(grad, data, values, b)
            runs.append((out, "grad_ms", gcompiled, (data, values, b), 1.0))
        except Exception as e:  # noqa: BLE001
            out["error"] = f"{type(e).__name__}: {str(e).splitlines()[0][:200]}"
            continue
        if loop:  # per solve inside one compiled loop, as in a Newton iteration (no per-call dispatch)
            def looped(d, v, bb, f=f):
                body = lambda i, acc: acc + f(d, v * (1.0 + 1e-3 * i), bb)  # noqa: E731
                return jax.lax.fori_loop(0, loop, body, jnp.zeros_like(bb))

            try:
                lc, _ = _compile(looped, data, values, b)
                runs.append((out, "in_loop_ms_per_solve", lc, (data, values, b), 1.0 / loop))
            except Exception as e:  # noqa: BLE001
                out["in_loop_ms_per_solve"] = f"failed: {type(e).__name__}"
        if vmap:
            for key, axes, args in (("vmap_values4_ms", (None, 0, None), (data, values4, b)),
                                    ("vmap_rhs8_ms", (None, None, 0), (data, values, rhs8))):
                try:
                    vc, _ = _compile(jax.vmap(f, in_axes=axes), *args)
                    runs.append((out, key, vc, args, 1.0))
                except Exception as e:  # noqa: BLE001
                    out[key] = f"unsupported: {type(e).__name__}: {str(e).splitlines()[0][:120]}"
    for _, _, compiled, args, _ in runs:
        jax.block_until_ready(compiled(*args))  # warm-up
    times = {id(r): [] for r in runs}
    for rep in range(reps):
        for r in runs:
            _, key, compiled, args, _ = r
            if key.startswith("vmap") and rep >= max(3, reps // 2):
                continue
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            times[id(r)].append(time.perf_counter() - t0)
    for r in runs:
        out, key, _, _, scale = r
        out[key] = round(1e3 * scale * float(np.median(times[id(r)])), 3)
    for out in rows:
        for k in ("compile_s", "grad_compile_s"):
            if k in out:
                out[k] = round(out[k], 3)
    return rows


def _version(dist: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def machine_tag() -> dict:
    """Where and when the numbers were taken."""
    return {
        "processor": platform.processor() or _cpu_model(),
        "machine": platform.machine(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "jax": jax.__version__,
        "klujax": _version("klujax"),
        "scipy": _version("scipy"),
        "jax_backend": jax.default_backend(),
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def plot(results, path):
    """Solve and grad time against n, one line per method (skipped if matplotlib is missing)."""
    try:
        import matplotlib  # noqa: PLC0415

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # noqa: PLC0415
    except ImportError:
        print("matplotlib not installed: no plot", file=sys.stderr)
        return
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
    methods = list(dict.fromkeys(r["method"] for r in results))
    colors = plt.cm.tab20(np.linspace(0, 1, max(len(methods), 2)))
    for ax, key in zip(axes, ("solve_ms", "grad_ms")):
        for method, color in zip(methods, colors):
            for matrix, style in (("spd", "-"), ("nonsym", "--")):
                pts = sorted((r["n"], r[key]) for r in results
                             if r["method"] == method and r["matrix"] == matrix and isinstance(r.get(key), float))
                if pts:
                    ax.loglog(*zip(*pts), style, color=color, marker="o", label=f"{method} ({matrix})")
        ax.set_xlabel("n (dofs)")
        ax.set_title(key)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("ms (median)")
    axes[1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"plot written to {path}", file=sys.stderr)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="600,6000,60000", help="comma-separated dof counts (multiples of 6)")
    ap.add_argument("--methods", default=None,
                    help="'all' or a comma-separated subset of: " + "; ".join(METHODS) + " (default: "
                    + "; ".join(DEFAULT_METHODS) + ")")
    ap.add_argument("--matrices", default="spd,nonsym", help="spd, nonsym or both")
    ap.add_argument("--reps", type=int, default=5, help="timed calls per measurement (median reported)")
    ap.add_argument("--loop", type=int, default=5, help="solves per compiled loop for in_loop_ms_per_solve (0: skip)")
    ap.add_argument("--small", action="store_true",
                    help="Dense vs SparseDirect at n = 12 ... 960 (the AutoSolver threshold)")
    ap.add_argument("--no-vmap", action="store_true", help="skip the vmap timings")
    ap.add_argument("--out", default=None, help="also write the JSON to this file")
    ap.add_argument("--plot", default=None, help="write a log-log plot (needs matplotlib)")
    args = ap.parse_args(argv)

    if args.small:
        sizes = [12, 30, 60, 120, 240, 480, 960]
        methods = ["corojax.Dense", "corojax.SparseDirect"]
    else:
        sizes = [int(s) for s in args.sizes.split(",")]
        methods = (DEFAULT_METHODS if args.methods is None else list(METHODS) if args.methods == "all"
                   else [m.strip() for m in args.methods.split(",")])
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        ap.error(f"unknown methods {unknown}")
    results = []
    for n in sizes:
        for matrix in args.matrices.split(","):
            names = [m for m in methods if not (m == "corojax.Dense" and n > DENSE_MAX_N)]
            for r in bench_case(names, n, matrix == "nonsym", args.reps, vmap=not args.no_vmap, loop=args.loop):
                results.append(r)
                print(json.dumps(r), file=sys.stderr, flush=True)
    report = {"machine": machine_tag(), "results": results}
    text = json.dumps(report, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text)
    if args.plot:
        plot(results, args.plot)


if __name__ == "__main__":
    main()
