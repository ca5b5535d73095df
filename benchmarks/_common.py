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


def timed(call, repeats: int):
    """``call()`` once (compiling where new), then ``repeats`` times: (first result, first call s, median s)."""
    import jax  # noqa: PLC0415

    t0 = time.perf_counter()
    out = jax.block_until_ready(call())
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(call())
        runs.append(time.perf_counter() - t0)
    return out, first, statistics.median(runs) if runs else first
