"""``benchmarks/compare_opensees.py`` without openseespy: one clear message, exit status 0, nothing run or written;
and the closed form its end-moment error is measured against."""

import os
import subprocess
import sys

import numpy as np

import _benchmarks
import corojax as cj

_PATH = _benchmarks.BENCHMARKS / "compare_opensees.py"


def _load():
    return _benchmarks.load("compare_opensees")


def test_without_openseespy_prints_one_message_and_exits_0(tmp_path):
    out = tmp_path / "compare.json"
    env = {**os.environ, "COROJAX_BENCH_NO_OPENSEES": "1"}
    proc = subprocess.run([sys.executable, str(_PATH), "--out", str(out)], env=env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "openseespy is not available" in lines[0] and "COROJAX_BENCH_NO_OPENSEES is set" in lines[0]
    assert 'pip install -e ".[peers]"' in lines[0]
    assert not out.exists()


def test_quarter_circle_closed_form():
    bench = _load()
    # R = 2 L / pi: tip at (R, 0, R)
    np.testing.assert_allclose(bench.quarter_circle_tip(1.0), [0.6366197723675814, 0.0, 0.6366197723675814],
                               rtol=1e-15)
    np.testing.assert_allclose(bench.quarter_circle_tip(3.0), 3.0 * bench.quarter_circle_tip(1.0), rtol=1e-15)
    # the chord polygon corojax is exact on tends to it (chords of length L / n on a circle of radius
    # L / (2 n sin(pi / 4n))): the tip is sqrt(2) (L / (2 n sin(pi / 4n)) - R) away
    for n in (10, 1000):
        polygon_tip = cj.scenes.cantilever_end_moment_solution(n, 0.25, 1.0)[-1]
        r_polygon = 1.0 / (2 * n * np.sin(np.pi / (4 * n)))
        gap = np.linalg.norm(polygon_tip - bench.quarter_circle_tip(1.0))
        np.testing.assert_allclose(gap, np.sqrt(2.0) * (r_polygon - 2.0 / np.pi), rtol=1e-6)
    # the errors the script reports: zero at the closed forms
    x = cj.scenes.cantilever_end_moment_solution(10, 0.25, 1.0)
    acc = bench.accuracy("end_moment", {"elements": 10, "turns": 0.25}, x, x)
    assert acc["node_error"] == 0.0
    ref = np.array(cj.scenes.BEND_45_REFERENCE[600.0])
    acc = bench.accuracy("bend_45", {"elements": 8, "load": 600.0}, np.stack([np.zeros(3), ref]), np.zeros((2, 3)))
    assert acc["tip_error"] == 0.0


def test_smallest_steps_search():
    bench = _load()
    needed = 37
    n, tried, bisected = bench.smallest_steps(lambda k: {"converged": k >= needed}, [1, 2, 5, 10, 20, 50, 100])
    assert (n, bisected) == (needed, True)
    assert tried[:6] == [(1, False), (2, False), (5, False), (10, False), (20, False), (50, True)]
    assert bench.smallest_steps(lambda k: {"converged": True}, [1, 2]) == (1, [(1, True)], False)
    assert bench.smallest_steps(lambda k: {"converged": False}, [1, 2])[0] is None
