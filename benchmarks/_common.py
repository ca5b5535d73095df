"""Shared pieces of the benchmark scripts: the machine tag and the JSON report (printed, optionally written)."""

from __future__ import annotations

import datetime
import json
import os
import platform
import statistics
import time


def machine(**versions) -> dict:
    """Where and when the numbers were taken: CPU, Python, JAX (plus ``versions``), load average, UTC date."""
    import jax  # noqa: PLC0415

    return {
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        **versions,
        "load_average": os.getloadavg(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def emit(report: dict, out: str | None = None, indent: int = 2) -> str:
    """Print ``report`` as JSON and, with ``out``, write it there atomically (temporary file, then rename)."""
    text = json.dumps(report, indent=indent)
    print(text)
    if out:
        tmp = f"{out}.tmp{os.getpid()}"
        with open(tmp, "w") as f:
            f.write(text + "\n")
        os.replace(tmp, out)
    return text


def timed_runs(call, repeats: int):
    """``call()`` once (compiling where new), then ``repeats`` times: (first result, first call s, median wall s,
    median process CPU s over all threads; the first call's values where ``repeats`` is 0). The one timer of the
    benchmark scripts."""
    import jax  # noqa: PLC0415

    t0, c0 = time.perf_counter(), time.process_time()
    out = jax.block_until_ready(call())
    first, first_cpu = time.perf_counter() - t0, time.process_time() - c0
    runs, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(call())
        runs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    if not runs:
        return out, first, first, first_cpu
    return out, first, statistics.median(runs), statistics.median(cpu)


def timed(call, repeats: int):
    """:func:`timed_runs` without the CPU time: (first result, first call s, median wall s)."""
    return timed_runs(call, repeats)[:3]
