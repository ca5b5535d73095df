"""Results files: atomic writes, no pickle on read, clear errors for truncated or malformed files."""

import json
import os
import types
import zipfile

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import results, scene_file


def _static_result(steps=3, nodes=4):
    rng = np.random.default_rng(0)
    f = lambda *s: jnp.asarray(rng.normal(size=s))  # noqa: E731
    return cj.StaticResult(
        x=f(nodes, 3), q=f(nodes, 4), load_factor=f(), converged=jnp.ones(steps, bool), iterations=jnp.arange(steps),
        cutbacks=jnp.zeros(steps, int), residual_norms=f(steps, 5), status=cj.RESULTS.newton_failed,
        path=cj.StaticPath(load_factor=f(steps), x=f(steps, nodes, 3), q=f(steps, nodes, 4)),
        substeps=jnp.ones(steps, int),
    )


def _same(a, b):
    la, ta = jax.tree.flatten(a)
    lb, tb = jax.tree.flatten(b)
    assert ta == tb
    for u, v in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v))


@pytest.mark.parametrize("batch", [(), (2,)])
def test_static_result_round_trip_and_summary(tmp_path, batch):
    res = _static_result()
    if batch:  # a batch as vmap returns it: every leaf (the status too) with a leading axis
        res = jax.tree.map(lambda a: jnp.stack([a] * batch[0]), res)
    results.save(tmp_path / "r.npz", res, metadata={"scene": "test", "E": 1e7})
    back = results.load(tmp_path / "r.npz")
    assert isinstance(back, cj.StaticResult)
    _same(res, back)
    summary = json.loads((tmp_path / "r.json").read_text())
    assert summary["kind"] == "StaticResult" and summary["metadata"]["scene"] == "test"
    if batch:
        assert summary["status"] == ["newton_failed", "newton_failed"]
    else:
        assert summary["success"] is False and "Newton-Raphson" in summary["message"]
    assert sorted(os.listdir(tmp_path)) == ["r.json", "r.npz"]  # no temporary file left behind


def test_files_without_a_later_optional_field_still_load(tmp_path):
    # substeps came after format version 1's first files: a file without it loads with None, a missing required
    # field is still an error
    res = eqx.tree_at(lambda r: r.substeps, _static_result(), None, is_leaf=lambda v: v is None)
    results.save(tmp_path / "old.npz", res)
    header = json.loads(str(np.load(tmp_path / "old.npz")["__layout__"]))
    del header["layout"]["fields"]["substeps"]  # exactly what a file from before the field holds
    with np.load(tmp_path / "old.npz") as data:
        arrays = {k: data[k] for k in data.files if k != "__layout__"}
    np.savez(tmp_path / "old.npz", **arrays, __layout__=np.asarray(json.dumps(header)))
    back = results.load(tmp_path / "old.npz")
    assert back.substeps is None
    np.testing.assert_array_equal(np.asarray(back.cutbacks), np.asarray(res.cutbacks))
    results.save(tmp_path / "none.npz", res)  # None saved as None
    assert results.load(tmp_path / "none.npz").substeps is None
    del header["layout"]["fields"]["cutbacks"]
    np.savez(tmp_path / "bad.npz", **arrays, __layout__=np.asarray(json.dumps(header)))
    with pytest.raises(ValueError, match="StaticResult needs the fields"):
        results.load(tmp_path / "bad.npz")


def test_trajectory_round_trip(tmp_path):
    T, n = 3, 2
    z = lambda *s: jnp.linspace(0.0, 1.0, int(np.prod(s))).reshape(s)  # noqa: E731
    traj = cj.Trajectory(
        t=z(T), x=z(T, n, 3), q=z(T, n, 4), v=z(T, n, 3), w=z(T, n, 3), a=z(T, n, 3), alpha=z(T, n, 3), energy=z(T),
        energies={"kinetic": z(T), "strain": z(T)}, converged=jnp.ones(T, bool), iterations=jnp.zeros(T, int),
        cutbacks=jnp.zeros(T, int), status=cj.RESULTS.step_failed,
    )
    results.save(tmp_path / "t.npz", traj)
    back = results.load(tmp_path / "t.npz")
    _same(traj, back)
    assert back.status == cj.RESULTS.step_failed


def test_a_failed_write_leaves_the_old_file_intact(tmp_path, monkeypatch):
    results.save(tmp_path / "r.npz", _static_result())
    before = (tmp_path / "r.npz").read_bytes()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(OSError, match="disk full"):
        results.save(tmp_path / "r.npz", _static_result(steps=5))
    assert (tmp_path / "r.npz").read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["r.json", "r.npz"]


def test_a_failed_vtk_write_leaves_the_old_file_intact(tmp_path, monkeypatch):
    import meshio  # noqa: PLC0415

    model = cj.scenes.cantilever_tip_load(n=2).build()
    path = cj.io.write_vtk(tmp_path / "m.vtu", model)
    before = path.read_bytes()

    def half_then_fail(filename, mesh, *args, **kwargs):
        with open(filename, "w") as f:
            f.write("<VTKFile")  # a partial file, then the writer dies
        raise OSError("disk full")

    monkeypatch.setattr(meshio, "write", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        cj.io.write_vtk(path, model, types.SimpleNamespace(x=model.x0 + 1.0, q=model.q0))
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["m.vtu"]  # no temporary file left


def test_truncated_and_malformed_files_give_clear_errors(tmp_path):
    results.save(tmp_path / "r.npz", _static_result())
    data = (tmp_path / "r.npz").read_bytes()
    for cut in (0, 10, len(data) // 2, len(data) - 5):
        (tmp_path / "cut.npz").write_bytes(data[:cut])
        with pytest.raises(ValueError, match=r"cut.npz.*not a readable results file \(truncated or malformed\)"):
            results.load(tmp_path / "cut.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="not a readable results file"):
        results.load(tmp_path / "text.npz")
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="no corojax layout"):
        results.load(tmp_path / "plain.npz")
    np.savez(tmp_path / "bad.npz", x=np.zeros(3), __layout__=np.asarray("{not json"))
    with pytest.raises(ValueError, match="malformed layout"):
        results.load(tmp_path / "bad.npz")
    layout = json.dumps({"format_version": 1, "layout": {"class": "os.system", "fields": {}}})
    np.savez(tmp_path / "evil.npz", __layout__=np.asarray(layout))
    with pytest.raises(ValueError, match="unknown result class 'os.system'"):
        results.load(tmp_path / "evil.npz")
    with zipfile.ZipFile(tmp_path / "r.npz") as z:
        names = z.namelist()
    with zipfile.ZipFile(tmp_path / "r.npz") as z, zipfile.ZipFile(tmp_path / "missing.npz", "w") as out:
        for name in names:
            if name != "x.npy":
                out.writestr(name, z.read(name))
    with pytest.raises(ValueError, match="array '/x' is missing"):
        results.load(tmp_path / "missing.npz")


def test_pickled_arrays_are_refused(tmp_path):
    layout = json.dumps({"format_version": 1, "layout": "array"})
    np.savez(tmp_path / "obj.npz", **{"": np.asarray([{"a": 1}], dtype=object)}, __layout__=np.asarray(layout))
    with pytest.raises(ValueError, match="not a readable results file"):
        results.load(tmp_path / "obj.npz")
    with pytest.raises(ValueError, match="must end in .npz"):
        results.save(tmp_path / "r.pkl", _static_result())


@pytest.mark.skipif(os.name != "posix", reason="POSIX file modes")
def test_written_files_get_the_usual_mode_and_replaced_ones_keep_theirs(tmp_path):
    """Atomic writes go through mkstemp, whose files are 0o600: a new results, VTK or scene file gets what open()
    would give it (0o666 less the umask), a replaced one keeps its mode."""
    old = os.umask(0o022)
    try:
        model = cj.scenes.cantilever_tip_load(n=2).build()
        written = [tmp_path / "r.npz", tmp_path / "r.json", cj.io.write_vtk(tmp_path / "m.vtu", model)]
        results.save(tmp_path / "r.npz", _static_result())
        scene_file.write(cj.scenes.cantilever_tip_load(n=2), tmp_path / "s.toml")
        written.append(tmp_path / "s.toml")
        assert {oct(p.stat().st_mode & 0o777) for p in written} == {oct(0o644)}
        os.chmod(tmp_path / "r.npz", 0o640)
        results.save(tmp_path / "r.npz", _static_result(steps=5))
        assert (tmp_path / "r.npz").stat().st_mode & 0o777 == 0o640
        assert sorted(os.listdir(tmp_path)) == ["m.vtu", "r.json", "r.npz", "s.toml"]
    finally:
        os.umask(old)
