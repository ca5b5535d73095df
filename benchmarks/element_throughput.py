"""Throughput of the co-rotational beam element kernels: force and tangent evaluations per second versus the number of
elements, corojax (JAX, ``jax.jit(jax.vmap(...))``) against a plain NumPy vectorized implementation of the same
formulas (``benchmarks/_beam_numpy.py``).

Variants (``--variants``; one fresh subprocess per variant and size, so that its peak memory is its own):

- ``jax_force``: ``corojax.elements.beam.internal_force`` (eq. 7);
- ``jax_crf_tangent``: ``cj.CRFTangent().beam`` (hand-derived eq. 9 tangent alone);
- ``jax_crf_force_and_tangent``: ``cj.CRFTangent().beam_force_and_tangent`` (what a Newton pass evaluates);
- ``jax_force_chunked``, ``jax_crf_force_and_tangent_chunked``: the same two as
  ``jax.lax.map(..., batch_size=--kernel-batch)`` (not corojax's assembly, which vmaps over all elements: a measure
  of what evaluating the kernels in cache-sized batches would give; a plain vmap up to ``--kernel-batch``);
- ``jax_autodiff_force_and_tangent``: ``cj.AutodiffTangent().beam_force_and_tangent`` (``jax.jacfwd`` of the
  element force, the solver's default). Above ``--autodiff-batch`` elements it runs as
  ``jax.lax.map(..., batch_size=--autodiff-batch)``: unchunked, XLA's buffers for it grow by ~50 kB per element;
- ``jax_autodiff_unchunked``: the same under a plain ``vmap``, run only where XLA's estimate of its temporaries
  (``compiled.memory_analysis()``) is below ``--max-temp-gb``; above, only compiled and its estimate reported;
- ``jax_output_floor``: a trivial kernel writing arrays of the shapes of a force and a tangent (a floor: the cost of
  writing the outputs);
- ``numpy_force``, ``numpy_crf_force_and_tangent``: the NumPy reference (its tangent computes the force on the way,
  so it is the reference for both JAX tangent variants), in chunks of ``--numpy-chunk`` elements.

Inputs: ``n`` random deformed configurations of one beam (rest length 1, a 0.05 x 0.1 rectangle, E = 210 GPa):
random rest node orientations, a random rigid rotation and translation, axial strain uniform in +-3 %, local end
rotations of 0.03 rad standard deviation per component (``_beam_numpy.random_elements``), float64, every leaf of
``x``, ``q``, ``BeamReference`` and ``BeamSection`` with a leading axis of ``n`` (as the solver's assembly vmaps them).

Before any timing the NumPy force and CRF tangent are checked against corojax's on ``--check-elements`` random
elements (small and large local rotations): the largest difference per element relative to that element's largest
entry must be below 1e-10.

Each measurement: trace + lower and compile apart (``jax.jit(f).lower(*args).compile()``), a first call, then the
median of ``--repeats`` calls (wall and process CPU time: CPU / wall > 1 means XLA used both cores); peak resident
memory of the subprocess (``VmHWM``, compilation included; not ``getrusage``, whose ``ru_maxrss`` a child inherits
from its parent across ``fork``/``exec``) and the peak during the calls alone (the kernel's own memory: ``VmHWM``
after resetting it through ``/proc/self/clear_refs``, minus the RSS before the calls), XLA's buffer sizes
(``memory_analysis``) and cost estimate (``cost_analysis``: flops, bytes accessed). ``--one-core`` pins the
subprocesses to one CPU (a per-core comparison: the NumPy reference is single-threaded).

The machine may be shared: the separate-process rows then see different loads. Per size, one more subprocess
therefore times the force and CRF force + tangent kernels of both implementations in interleaved rounds
(``interleaved`` in the JSON; ``--no-interleaved`` skips it); the target is judged on those ratios.

    python benchmarks/element_throughput.py [--sizes 1000 10000 100000 1000000] [--repeats 5] [--out FILE] [--plot FILE]

Prints machine-tagged JSON (and writes it to ``--out``): rows per variant and size, the ratios of the JAX times to
the NumPy reference per size, and whether the target "element kernel within 2x of the NumPy vectorized reference per
element at 1e6 elements, or faster" holds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

import _beam_numpy as bn  # noqa: E402

SECTION = dict(E=2.1e11, nu=0.3, width=0.05, height=0.1)
JAX_VARIANTS = ("jax_force", "jax_force_chunked", "jax_crf_tangent", "jax_crf_force_and_tangent",
                "jax_crf_force_and_tangent_chunked", "jax_autodiff_force_and_tangent", "jax_autodiff_unchunked",
                "jax_output_floor")
NUMPY_VARIANTS = ("numpy_force", "numpy_crf_force_and_tangent")
VARIANTS = JAX_VARIANTS + NUMPY_VARIANTS
# JAX variant -> its NumPy reference
REFERENCE = {"jax_force": "numpy_force", "jax_force_chunked": "numpy_force",
             "jax_crf_tangent": "numpy_crf_force_and_tangent",
             "jax_crf_force_and_tangent": "numpy_crf_force_and_tangent",
             "jax_crf_force_and_tangent_chunked": "numpy_crf_force_and_tangent",
             "jax_autodiff_force_and_tangent": "numpy_crf_force_and_tangent",
             "jax_autodiff_unchunked": "numpy_crf_force_and_tangent"}
TARGET_VARIANTS = ("jax_force", "jax_crf_force_and_tangent")  # the kernels a CRF Newton pass runs


# ---- memory ----------------------------------------------------------------------------------------------------


def _status_mb(field: str) -> float | None:
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith(field)) / 1024.0
    except (OSError, StopIteration):
        return None


def _reset_peak() -> bool:
    """Reset VmHWM to the current RSS (Linux ``clear_refs``); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


# ---- inputs ----------------------------------------------------------------------------------------------------


def _section_values() -> dict:
    """The section's constants as floats, computed by corojax (so both implementations use the same numbers)."""
    import corojax as cj  # noqa: PLC0415

    sec = cj.BeamSection.rectangle(**SECTION)
    return {k: float(getattr(sec, k)) for k in ("E", "G", "A", "Iy", "Iz", "J", "density")}


def _jax_inputs(x, q, q_offset, L0, section: dict):
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    import corojax as cj  # noqa: PLC0415
    from corojax.elements import beam  # noqa: PLC0415

    n = x.shape[0]
    ref = jax.vmap(lambda length, offset: beam.BeamReference(length=length, q_offset=offset))(
        jnp.asarray(L0), jnp.asarray(q_offset))  # batched leaves (annotations are per element)
    sec = cj.BeamSection(**{k: jnp.full((n,), v) for k, v in section.items()})
    return jnp.asarray(x), jnp.asarray(q), ref, sec


# ---- agreement check -------------------------------------------------------------------------------------------


def _relative(a, b, axes):
    """Largest ``|a - b|`` per element over that element's largest ``|b|``."""
    return np.max(np.abs(a - b), axis=axes) / np.max(np.abs(b), axis=axes)


def check_agreement(n: int, chunk: int, tol: float = 1e-10) -> dict:
    """NumPy reference vs corojax (force and CRF tangent; CRF vs autodiff tangent for information) on ``n`` random
    elements, with the benchmark's local rotations (0.03 rad) and with large ones (0.5 rad: the closed-form
    branches of the log map and of Lambda's zeta); raises if a relative difference exceeds ``tol``."""
    import jax  # noqa: PLC0415

    import corojax as cj  # noqa: PLC0415
    from corojax.elements import beam  # noqa: PLC0415

    section = _section_values()
    force = jax.jit(jax.vmap(beam.internal_force))
    crf = jax.jit(jax.vmap(cj.CRFTangent().beam_force_and_tangent))
    auto = jax.jit(jax.vmap(cj.AutodiffTangent().beam))
    out = {"elements": n, "tolerance": tol,
           "measure": "max over elements of max|numpy - corojax| / max|corojax| (per element)"}
    for name, local_rotation, seed in (("local_rotation_0.03", 0.03, 101), ("local_rotation_0.5", 0.5, 102)):
        x, q, qo, L0 = bn.random_elements(n, seed=seed, local_rotation=local_rotation)
        args = _jax_inputs(x, q, qo, L0, section)
        f_j = np.asarray(force(*args))
        f_jc, K_j = (np.asarray(a) for a in crf(*args))
        K_a = np.asarray(auto(*args))
        f_n = bn.internal_force(x, q, qo, L0, section, chunk=chunk)
        f_nc, K_n = bn.crf_force_and_tangent(x, q, qo, L0, section, chunk=chunk)
        rf, rk = _relative(f_n, f_j, 1), _relative(K_n, K_j, (1, 2))
        out[name] = {
            "force_max_rel": float(rf.max()),
            "force_median_rel": float(np.median(rf)),
            "force_max_abs_over_global_max": float(np.abs(f_n - f_j).max() / np.abs(f_j).max()),
            "force_of_numpy_tangent_vs_numpy_force_max_abs": float(np.abs(f_nc - f_n).max()),
            "force_of_crf_vs_internal_force_max_abs_jax": float(np.abs(f_jc - f_j).max()),
            "crf_tangent_max_rel": float(rk.max()),
            "crf_vs_autodiff_tangent_max_rel (information: CRF is inexact by O(strain))":
                float(_relative(K_j, K_a, (1, 2)).max()),
            "max_force_N": float(np.abs(f_j).max()),
        }
        if not (rf.max() < tol and rk.max() < tol):
            raise SystemExit(f"NumPy reference disagrees with corojax ({name}): force {rf.max():.3g}, "
                             f"tangent {rk.max():.3g} (tolerance {tol:g})")
    return out


# ---- one measurement (in a fresh subprocess) -------------------------------------------------------------------


def _time_calls(call, repeats: int):
    """First call, then ``repeats`` calls: (first wall, [(wall, cpu)])."""
    t0 = time.perf_counter()
    r = call()
    first = time.perf_counter() - t0
    del r
    times = []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        r = call()
        times.append((time.perf_counter() - w0, time.process_time() - c0))
        del r
    return first, times


def child(variant: str, n: int, repeats: int, autodiff_batch: int, numpy_chunk: int, max_temp_gb: float,
          kernel_batch: int) -> dict:
    load_before = os.getloadavg()[0]
    out = {"variant": variant, "elements": n}
    if variant.startswith("numpy"):
        section = json.loads(os.environ["ELEMENT_THROUGHPUT_SECTION"])
        x, q, qo, L0 = bn.random_elements(n, seed=0)
        fn = bn.internal_force if variant == "numpy_force" else bn.crf_force_and_tangent
        out["numpy_chunk"] = numpy_chunk
        out["rss_before_calls_mb"] = _status_mb("VmRSS")
        out["peak_rss_before_calls_mb"] = _status_mb("VmHWM")
        reset = _reset_peak()
        first, times = _time_calls(lambda: fn(x, q, qo, L0, section, chunk=numpy_chunk), repeats)
    else:
        import jax  # noqa: PLC0415
        import jax.numpy as jnp  # noqa: PLC0415

        import corojax as cj  # noqa: PLC0415
        from corojax.elements import beam  # noqa: PLC0415

        section = json.loads(os.environ["ELEMENT_THROUGHPUT_SECTION"])
        args = _jax_inputs(*bn.random_elements(n, seed=0), section)
        if variant == "jax_force":
            fn = jax.vmap(beam.internal_force)
        elif variant == "jax_crf_tangent":
            fn = jax.vmap(cj.CRFTangent().beam)
        elif variant == "jax_crf_force_and_tangent":
            fn = jax.vmap(cj.CRFTangent().beam_force_and_tangent)
        elif variant in ("jax_force_chunked", "jax_crf_force_and_tangent_chunked"):
            one = beam.internal_force if variant == "jax_force_chunked" else cj.CRFTangent().beam_force_and_tangent
            if n > kernel_batch:
                def fn(*a):
                    return jax.lax.map(lambda e: one(*e), a, batch_size=kernel_batch)
                out["lax_map_batch_size"] = kernel_batch
            else:
                fn = jax.vmap(one)
                out["lax_map_batch_size"] = None
        elif variant == "jax_autodiff_unchunked":
            fn = jax.vmap(cj.AutodiffTangent().beam_force_and_tangent)
        elif variant == "jax_autodiff_force_and_tangent":
            one = cj.AutodiffTangent().beam_force_and_tangent
            if n > autodiff_batch:
                def fn(*a):
                    return jax.lax.map(lambda e: one(*e), a, batch_size=autodiff_batch)
                out["lax_map_batch_size"] = autodiff_batch
            else:
                fn = jax.vmap(one)
                out["lax_map_batch_size"] = None
        elif variant == "jax_output_floor":
            def fn(x, q, ref, sec):  # outputs of the shapes of (force, tangent), one multiply per entry
                s = x[:, 0, 0] * sec.E
                return (jnp.broadcast_to(s[:, None], (n, 12)) * jnp.arange(12.0),
                        jnp.broadcast_to(s[:, None, None], (n, 12, 12)) * jnp.arange(144.0).reshape(12, 12))
        else:
            raise ValueError(variant)
        t0 = time.perf_counter()
        lowered = jax.jit(fn).lower(*args)
        out["trace_lower_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        compiled = lowered.compile()
        out["compile_s"] = time.perf_counter() - t0
        ma = compiled.memory_analysis()
        if ma is not None:
            out["xla_argument_mb"] = ma.argument_size_in_bytes / 2**20
            out["xla_output_mb"] = ma.output_size_in_bytes / 2**20
            out["xla_temp_mb"] = ma.temp_size_in_bytes / 2**20
        try:
            ca = compiled.cost_analysis()
            ca = ca[0] if isinstance(ca, (list, tuple)) else ca
            out["xla_flops"] = ca.get("flops")
            out["xla_bytes_accessed"] = ca.get("bytes accessed")
        except Exception as e:  # noqa: BLE001 (an estimate only)
            out["xla_cost_analysis_error"] = repr(e)
        if variant == "jax_autodiff_unchunked" and out.get("xla_temp_mb", 0.0) > max_temp_gb * 1024:
            out["skipped"] = f"XLA temporaries {out['xla_temp_mb'] / 1024:.1f} GB > --max-temp-gb {max_temp_gb}"
            out["peak_rss_mb"] = _status_mb("VmHWM")
            return out
        out["rss_before_calls_mb"] = _status_mb("VmRSS")
        out["peak_rss_before_calls_mb"] = _status_mb("VmHWM")  # inputs, tracing and compilation
        reset = _reset_peak()
        first, times = _time_calls(lambda: jax.block_until_ready(compiled(*args)), repeats)
    peak_calls = _status_mb("VmHWM") if reset else None
    wall = [t[0] for t in times]
    cpu = [t[1] for t in times]
    median = statistics.median(wall)
    out.update({
        "first_call_s": first,
        "median_s": median,
        "min_s": min(wall),
        "all_s": wall,
        "cpu_over_wall": statistics.median(cpu) / median,
        "ns_per_element": median / n * 1e9,
        "elements_per_s": n / median,
        "peak_rss_mb": max(out["peak_rss_before_calls_mb"] or 0.0, peak_calls or 0.0),
        "peak_rss_during_calls_mb": peak_calls,
        "calls_rss_growth_mb": None if peak_calls is None else peak_calls - out["rss_before_calls_mb"],
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "affinity": sorted(os.sched_getaffinity(0)),
    })
    return out


INTERLEAVED = ("jax_force", "numpy_force", "jax_crf_force_and_tangent", "numpy_crf_force_and_tangent")


def child_interleaved(n: int, repeats: int, numpy_chunk: int) -> dict:
    """The force and CRF force+tangent kernels of JAX and NumPy in one process, timed in interleaved rounds (one
    call of each per round), so that their ratios see the same machine load."""
    import jax  # noqa: PLC0415

    import corojax as cj  # noqa: PLC0415
    from corojax.elements import beam  # noqa: PLC0415

    section = json.loads(os.environ["ELEMENT_THROUGHPUT_SECTION"])
    host = bn.random_elements(n, seed=0)
    args = _jax_inputs(*host, section)
    force = jax.jit(jax.vmap(beam.internal_force)).lower(*args).compile()
    crf = jax.jit(jax.vmap(cj.CRFTangent().beam_force_and_tangent)).lower(*args).compile()
    calls = {
        "jax_force": lambda: jax.block_until_ready(force(*args)),
        "numpy_force": lambda: bn.internal_force(*host, section, chunk=numpy_chunk),
        "jax_crf_force_and_tangent": lambda: jax.block_until_ready(crf(*args)),
        "numpy_crf_force_and_tangent": lambda: bn.crf_force_and_tangent(*host, section, chunk=numpy_chunk),
    }
    load_before = os.getloadavg()[0]
    for v in INTERLEAVED:  # first calls
        calls[v]()
    wall = {v: [] for v in INTERLEAVED}
    cpu = {v: [] for v in INTERLEAVED}
    for _ in range(repeats):
        for v in INTERLEAVED:
            w0, c0 = time.perf_counter(), time.process_time()
            r = calls[v]()
            wall[v].append(time.perf_counter() - w0)
            cpu[v].append(time.process_time() - c0)
            del r
    out = {"elements": n, "repeats": repeats, "numpy_chunk": numpy_chunk,
           "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
           "affinity": sorted(os.sched_getaffinity(0)), "peak_rss_mb": _status_mb("VmHWM")}
    for v in INTERLEAVED:
        out[v] = {"median_s": statistics.median(wall[v]), "min_s": min(wall[v]), "all_s": wall[v],
                  "cpu_over_wall": statistics.median(cpu[v]) / statistics.median(wall[v])}
    for j, r in (("jax_force", "numpy_force"), ("jax_crf_force_and_tangent", "numpy_crf_force_and_tangent")):
        out[f"{j} / {r}"] = {"median": out[j]["median_s"] / out[r]["median_s"], "min": out[j]["min_s"] / out[r]["min_s"]}
    return out


def run_child(variant: str, n: int, args, section: dict) -> dict:
    """One measurement in a fresh subprocess (``variant`` "interleaved": :func:`child_interleaved`)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", ELEMENT_THROUGHPUT_SECTION=json.dumps(section),
               PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    cmd = [sys.executable, os.path.abspath(__file__), "--child", variant, str(n), "--repeats", str(args.repeats),
           "--autodiff-batch", str(args.autodiff_batch), "--numpy-chunk", str(args.numpy_chunk),
           "--max-temp-gb", str(args.max_temp_gb), "--kernel-batch", str(args.kernel_batch)]
    preexec = (lambda: os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})) if args.one_core else None
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, preexec_fn=preexec)
    if done.returncode != 0:
        row = {"variant": variant, "elements": n, "error": done.stderr.strip().splitlines()[-5:],
               "returncode": done.returncode}
    else:
        row = json.loads(done.stdout.strip().splitlines()[-1])
    row["subprocess_s"] = time.perf_counter() - t0
    print(json.dumps(row), file=sys.stderr, flush=True)
    return row


# ---- report ----------------------------------------------------------------------------------------------------


def summarize(rows: list[dict], sizes: list[int], interleaved: list[dict]) -> tuple[dict, dict]:
    """Ratios of JAX to NumPy median times per size (separate processes, and from the interleaved rounds where
    measured) and the target's verdict at the largest size (on the interleaved ratios where measured: they see
    the same machine load)."""
    by = {(r["variant"], r["elements"]): r for r in rows if "median_s" in r}
    inter = {r["elements"]: r for r in interleaved if "error" not in r}
    ratios = {}
    for n in sizes:
        entry = {}
        for v, ref in REFERENCE.items():
            if (v, n) in by and (ref, n) in by:
                entry[f"{v} / {ref}"] = by[(v, n)]["median_s"] / by[(ref, n)]["median_s"]
        if n in inter:
            entry["interleaved"] = {k: v for k, v in inter[n].items() if " / " in k}
        ratios[str(n)] = entry
    n_max = max(sizes)
    target = {"statement": "Element kernel: within 2x of the NumPy vectorized reference per element at 1e6 elements, "
                           "or faster (ratio = JAX median time / NumPy median time <= 2)",
              "at_elements": n_max}
    if n_max != 1_000_000:
        target["note"] = "largest size measured is not 1e6"
    holds = []
    for v in REFERENCE:
        key = f"{v} / {REFERENCE[v]}"
        entry = ratios[str(n_max)]
        if key in entry.get("interleaved", {}):
            ratio, source = entry["interleaved"][key]["median"], "interleaved"
        elif key in entry:
            ratio, source = entry[key], "separate processes"
        else:
            continue
        ok = ratio <= 2.0
        target[key] = {"ratio": ratio, "from": source, "holds": ok}
        if v in TARGET_VARIANTS:
            holds.append(ok)
    target["holds_for_force_and_crf_force_and_tangent"] = bool(holds) and all(holds)
    return ratios, target


def plot(rows: list[dict], path: str, title: str) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    styles = {"jax_force": ("o-", "C0"), "jax_force_chunked": ("o:", "C4"), "numpy_force": ("o--", "C0"),
              "jax_crf_tangent": ("^-", "C2"), "jax_crf_force_and_tangent": ("s-", "C1"),
              "jax_crf_force_and_tangent_chunked": ("s:", "C5"), "numpy_crf_force_and_tangent": ("s--", "C1"),
              "jax_autodiff_force_and_tangent": ("D-", "C3"), "jax_autodiff_unchunked": ("x:", "C3"),
              "jax_output_floor": ("v:", "0.5")}
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for v, (style, color) in styles.items():
        pts = sorted((r["elements"], r["median_s"]) for r in rows if r["variant"] == v and "median_s" in r)
        if pts:
            ax.loglog(*zip(*pts), style, color=color, label=v.replace("_", " "))
    ax.set_xlabel("elements")
    ax.set_ylabel("seconds per call (median)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.savefig(path, dpi=120, bbox_inches="tight")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000, 1000000])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--variants", nargs="*", choices=VARIANTS, default=list(VARIANTS),
                        help="separate-process variants (none: only the interleaved rounds)")
    parser.add_argument("--autodiff-batch", type=int, default=8192,
                        help="lax.map batch size of the autodiff tangent above this many elements")
    parser.add_argument("--kernel-batch", type=int, default=16384,
                        help="lax.map batch size of the *_chunked force and CRF variants")
    parser.add_argument("--numpy-chunk", type=int, default=8192, help="elements per chunk of the NumPy reference")
    parser.add_argument("--max-temp-gb", type=float, default=5.0,
                        help="run the unchunked autodiff tangent only below this XLA temporary size")
    parser.add_argument("--check-elements", type=int, default=10000)
    parser.add_argument("--one-core", action="store_true", help="pin the measuring subprocesses to one CPU")
    parser.add_argument("--no-interleaved", action="store_true",
                        help="skip the interleaved JAX / NumPy rounds (force and CRF force + tangent) per size")
    parser.add_argument("--out", default=None, help="write the JSON here too")
    parser.add_argument("--plot", default=None, help="write a log-log figure (needs matplotlib)")
    parser.add_argument("--replot", default=None, metavar="JSON",
                        help="only draw --plot from a report written before (no measurements)")
    parser.add_argument("--child", nargs=2, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.replot:
        with open(args.replot) as f:
            report = json.load(f)
        plot(report["rows"], args.plot, _title(report))
        return
    if args.child:
        if args.child[0] == "interleaved":
            print(json.dumps(child_interleaved(int(args.child[1]), args.repeats, args.numpy_chunk)))
        else:
            print(json.dumps(child(args.child[0], int(args.child[1]), args.repeats, args.autodiff_batch,
                                   args.numpy_chunk, args.max_temp_gb, args.kernel_batch)))
        return

    sys.path.insert(0, ROOT)  # measure this checkout's corojax
    from _common import emit, machine  # noqa: PLC0415

    import corojax  # noqa: PLC0415

    t0 = time.perf_counter()
    agreement = check_agreement(args.check_elements, args.numpy_chunk)
    agreement["check_s"] = time.perf_counter() - t0
    print(json.dumps({"agreement": agreement}), file=sys.stderr, flush=True)
    section = _section_values()
    load = [os.getloadavg()]
    rows = []
    interleaved = []
    for n in args.sizes:
        for v in args.variants:
            rows.append(run_child(v, n, args, section))
            load.append(os.getloadavg())
        if not args.no_interleaved:
            interleaved.append(run_child("interleaved", n, args, section))
            load.append(os.getloadavg())
    ratios, target = summarize(rows, args.sizes, interleaved)
    report = {
        "benchmark": "element_throughput",
        **machine(numpy=np.__version__),
        "corojax_path": os.path.dirname(corojax.__file__),
        "one_core": args.one_core,
        "repeats": args.repeats,
        "autodiff_batch": args.autodiff_batch,
        "kernel_batch": args.kernel_batch,
        "numpy_chunk": args.numpy_chunk,
        "section": {**SECTION, **section},
        "inputs": "random_elements(n, seed=0): random rest node orientations, random rigid rotation and translation, "
                  "axial strain U(-3 %, 3 %), local end rotations N(0, 0.03 rad) per component; rest length 1",
        "agreement": agreement,
        "load_average_1min_during_run": {"min": min(l[0] for l in load), "max": max(l[0] for l in load),
                                         "samples": [round(l[0], 2) for l in load]},
        "rows": rows,
        "interleaved": interleaved,
        "ratios_to_numpy": ratios,
        "target": target,
    }
    emit(report, args.out)
    if args.plot:
        plot(rows, args.plot, _title(report))


def _title(report: dict) -> str:
    load = report["load_average_1min_during_run"]
    return (f"beam element kernels, float64, {report['cpus']} cores" + (" (pinned to one)" if report["one_core"] else "")
            + f", median of {report['repeats']}; NumPy dashed\n{report['date'][:10]}, shared machine: 1-min load "
            + f"average {load['min']:.1f}-{load['max']:.1f}")


if __name__ == "__main__":
    main()
