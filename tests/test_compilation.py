"""The opt-in persistent compilation cache: a second process finds the first one's compiled solve on disk."""

import json
import os
import subprocess
import sys

_SOLVE = """
import json, sys, jax
import corojax as cj
hits = []
jax.monitoring.register_event_listener(lambda name, **kw: hits.append(name) if "cache_hit" in name else None)
used = cj.enable_compilation_cache(sys.argv[1], min_compile_time_s=0.0)
res = cj.solve_static(cj.scenes.cantilever_tip_load(n=2).build(), steps=1)
print(json.dumps({"dir": used, "hits": len(hits), "tip": float(res.x[-1, 2])}))
"""


def test_second_process_reuses_the_compiled_solve(tmp_path):
    cache = tmp_path / "cache"
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", _SOLVE, str(cache)], capture_output=True, text=True, timeout=600,
                             env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        assert out.returncode == 0, out.stderr[-2000:]
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[0]["dir"] == str(cache) and any(cache.iterdir())
    assert runs[1]["hits"] > runs[0]["hits"]  # (a first process may already hit programs it compiled twice)
    assert runs[0]["tip"] == runs[1]["tip"]
