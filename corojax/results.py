"""Results files: a solver result saved as ``.npz`` (arrays) plus a ``.json`` summary next to it.

Writing is atomic (a temporary file in the same folder, then ``os.replace``), so a crash never leaves a half-written
file under the final name. Reading never executes code: ``np.load(allow_pickle=False)``, the layout is JSON text,
and only the result classes listed in ``_CLASSES`` can be rebuilt. A truncated or malformed file raises
``ValueError`` naming the file and what is wrong.

```python
res = cj.solve_static(model)
cj.results.save("bend.npz", res)           # bend.npz + bend.json
res2 = cj.results.load("bend.npz")         # a StaticResult again
```
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._atomic import atomic_write
from .dynamics import Trajectory
from .statics import RESULTS, ArcLengthPath, StaticPath, StaticResult

__all__ = ["save", "load", "FORMAT_VERSION"]

FORMAT_VERSION = 1
_CLASSES = {c.__name__: c for c in (StaticResult, StaticPath, ArcLengthPath, Trajectory)}
_LAYOUT = "__layout__"


def _flatten(obj, prefix: str, arrays: dict):
    """Layout (JSON-able) of ``obj``; its arrays go into ``arrays`` under slash-separated names."""
    if isinstance(obj, eqx.Enumeration) or type(obj).__name__ == "EnumerationItem":
        arrays[prefix] = np.asarray(obj._value)
        return {"status": list(RESULTS._name_to_item)}
    if isinstance(obj, eqx.Module):
        name = type(obj).__name__
        if name not in _CLASSES:
            raise ValueError(f"results.save: cannot save a {name} (saves {', '.join(_CLASSES)})")
        fields = {f.name: _flatten(getattr(obj, f.name), f"{prefix}/{f.name}", arrays) for f in dataclasses.fields(obj)}
        return {"class": name, "fields": fields}
    if isinstance(obj, dict):
        return {"dict": {k: _flatten(v, f"{prefix}/{k}", arrays) for k, v in obj.items()}}
    if obj is None:  # an optional field left out
        return "none"
    arrays[prefix] = np.asarray(obj)
    return "array"


def _unflatten(layout, prefix: str, arrays, where: str):
    if layout == "array":
        return jnp.asarray(arrays[prefix])
    if layout == "none":
        return None
    if not isinstance(layout, dict):
        raise ValueError(f"{where}: malformed layout entry {layout!r} at {prefix!r}")
    if "status" in layout:
        names = layout["status"]
        saved = np.asarray(arrays[prefix])
        if not np.issubdtype(saved.dtype, np.integer) or saved.size and (saved.min() < 0 or saved.max() >= len(names)):
            raise ValueError(f"{where}: status {prefix!r} holds values outside the saved status names")
        unknown = [n for n in names if n not in RESULTS._name_to_item]
        if unknown:
            raise ValueError(f"{where}: unknown status names {unknown} (written by another corojax version?)")
        table = np.asarray([int(RESULTS._name_to_item[n]._value) for n in names], np.int32)
        return eqx.tree_at(lambda s: s._value, RESULTS.successful, jnp.asarray(table[saved]))
    if "dict" in layout:
        return {k: _unflatten(v, f"{prefix}/{k}", arrays, where) for k, v in layout["dict"].items()}
    cls = _CLASSES.get(layout.get("class"))
    if cls is None:
        raise ValueError(f"{where}: unknown result class {layout.get('class')!r} (reads {', '.join(_CLASSES)})")
    fields = layout.get("fields")
    expected = [f.name for f in dataclasses.fields(cls)]
    # fields added in later versions have defaults: a file written before them may lack them
    required = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
    if not isinstance(fields, dict) or not set(required) <= set(fields) or not set(fields) <= set(expected):
        raise ValueError(f"{where}: {cls.__name__} needs the fields {expected}, the file has {fields and list(fields)}")
    # set the fields without __init__: a batched (vmap-ped) result has leading axes its annotations do not name
    obj = object.__new__(cls)
    for f in dataclasses.fields(cls):
        value = _unflatten(fields[f.name], f"{prefix}/{f.name}", arrays, where) if f.name in fields else f.default
        object.__setattr__(obj, f.name, value)
    return obj


def _summary(result) -> dict:
    status = np.asarray(result.status._value)
    out = {"format_version": FORMAT_VERSION, "kind": type(result).__name__}
    if status.ndim == 0:
        out.update(success=bool(status == int(RESULTS.successful._value)), message=RESULTS[result.status])
    else:
        names = list(RESULTS._name_to_item)
        out["status"] = [names[int(s)] for s in status.reshape(-1)]
    return out


def save(path, result, *, metadata: dict | None = None) -> None:
    """Write ``result`` (a :class:`~corojax.StaticResult`, :class:`~corojax.ArcLengthPath` or
    :class:`~corojax.Trajectory`, batched or not) to ``path`` (``.npz``) and a JSON summary (kind, status, message,
    array shapes, ``metadata``) to the same name with ``.json``; both atomically."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"results.save: the file name must end in .npz, got {str(path)!r}")
    arrays: dict = {}
    layout = _flatten(result, "", arrays)
    arrays = {k.lstrip("/"): v for k, v in arrays.items()}
    layout_text = json.dumps({"format_version": FORMAT_VERSION, "layout": layout})
    summary = _summary(result)
    summary["arrays"] = {k: list(v.shape) for k, v in arrays.items()}
    if metadata is not None:
        summary["metadata"] = metadata
    summary_text = json.dumps(summary, indent=2, allow_nan=False, default=float)
    atomic_write(path, lambda tmp: np.savez(tmp, **arrays, **{_LAYOUT: np.asarray(layout_text)}))
    atomic_write(path.with_suffix(".json"), lambda tmp: Path(tmp).write_bytes(summary_text.encode()))


def load(path):
    """Read a result written by :func:`save` (the ``.npz``; the ``.json`` summary is for people and tools).

    Raises ``ValueError`` for a file that is truncated, not an ``.npz``, holds pickled objects, or lacks the
    corojax layout."""
    path = Path(path)
    where = f"results.load({str(path)!r})"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        raise ValueError(f"{where}: not a readable results file (truncated or malformed): {e}") from None
    if _LAYOUT not in arrays:
        raise ValueError(f"{where}: no corojax layout in the file (not written by corojax.results.save)")
    try:
        header = json.loads(str(arrays.pop(_LAYOUT)))
        layout, version = header["layout"], header["format_version"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise ValueError(f"{where}: malformed layout ({e})") from None
    if version != FORMAT_VERSION:
        raise ValueError(f"{where}: format version {version}, this corojax reads {FORMAT_VERSION}")
    try:
        return _unflatten(layout, "", {"/" + k: v for k, v in arrays.items()}, where)
    except KeyError as e:
        raise ValueError(f"{where}: array {e} is missing") from None
