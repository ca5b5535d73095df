"""The documentation site builds with ``mkdocs build --strict`` (no warnings: broken links, missing pages,
docstrings mkdocstrings cannot render), with the API reference and the notebooks as pages."""

import importlib.util
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).parents[1]

pytest.importorskip("mkdocs")
pytest.importorskip("mkdocstrings_handlers.python")
pytest.importorskip("mkdocs_jupyter")


def test_docs_build_strict(tmp_path):
    site = tmp_path / "site"
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site), "--config-file",
         str(ROOT / "mkdocs.yml")],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "WARNING" not in proc.stderr
    api = (site / "api" / "index.html").read_text()
    spec = importlib.util.spec_from_file_location("corojax_docs_hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    for name in hooks.public_names():  # every name of corojax.__all__ has its own entry
        assert f'id="corojax.{name}"' in api, name
    notebook = (site / "notebooks" / "quickstart" / "index.html").read_text()
    assert "45-degree bend" in notebook and "solve_static" in notebook
    for nb in (ROOT / "notebooks").glob("*.ipynb"):
        assert (site / "notebooks" / nb.stem / "index.html").exists(), nb.name
    shutil.rmtree(site)
