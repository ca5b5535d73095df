"""The notebooks run top to bottom and their own checks pass (their code cells are executed in one namespace,
headless, from the notebooks folder; no Jupyter needed). Each takes a few minutes, mostly compilation."""

import json
import pathlib

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
# the longest run with `pytest -m slow` (CI time): parameter_identification and speed_vs_accuracy (100 s and 72 s on
# the loaded 2-core machine, 2026-12-14), design_optimization and dynamics (69 s and 53 s in a clean CI run,
# 2026-12-15, whose 28 min were too close to CI's 30); quickstart and batch_simulation stay
_SLOW = {"parameter_identification", "speed_vs_accuracy", "design_optimization", "dynamics"}


@pytest.mark.parametrize(
    "path", [pytest.param(p, marks=pytest.mark.slow) if p.stem in _SLOW else p for p in NOTEBOOKS], ids=lambda p: p.stem
)
def test_notebook_runs(path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(path.parent)
    cells = json.loads(path.read_text())["cells"]
    scope = {"__name__": "__main__"}
    for k, cell in enumerate(cells):
        if cell["cell_type"] == "code":
            exec(compile("".join(cell["source"]), f"{path.name}[cell {k}]", "exec"), scope)
    import matplotlib.pyplot as plt

    plt.close("all")
