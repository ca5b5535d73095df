"""The README's example runs and does what it says (the tip of the rolled-up beam is back at the root)."""

import pathlib
import re

import numpy as np


def test_readme_example_runs():
    text = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    res = scope["res"]  # the CRFTangent solve of the last line
    assert bool(res.success)
    assert np.linalg.norm(np.asarray(res.x[-1])) < 1e-6  # full circle: tip back at the root (length 1)
