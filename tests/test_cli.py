"""The command line: canonical scenes, JSON summary, figure, clean errors."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import corojax as cj
from corojax import cli


def test_run_bend_45_json_and_plot(tmp_path, capsys):
    import meshio

    png, vtu = tmp_path / "bend.png", tmp_path / "bend.vtu"
    code = cli.main(["run", "bend-45", "--elements", "8", "--steps", "4", "--json", "--plot", str(png), "--vtk", str(vtu),
                     "--progress"])
    assert code == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert "load levels: 100.0%" in captured.err  # the progress meter, on stderr (stdout stays pure JSON)
    assert out["success"] and out["elements"] == 8
    tip = out["tip_position"]
    assert abs(tip[2] - 53.37) / 53.37 < 0.02  # Simo & Vu-Quoc: z = 53.37 at P = 600
    # the clamp (node 0) holds the tip force P = 600 along z, and its moment about the root in the deformed shape
    assert list(out["reactions"]) == ["0"]
    root = np.asarray(out["reactions"]["0"])
    np.testing.assert_allclose(root[:3], [0.0, 0.0, -600.0], atol=1e-6)
    np.testing.assert_allclose(root[3:], -np.cross(tip, [0.0, 0.0, 600.0]), atol=1e-5)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the VTK file: 9 reference points, 8 lines, displacement (and rotation) fields reaching the summary's tip
    assert out["vtk"] == str(vtu)
    mesh = meshio.read(vtu)
    assert mesh.points.shape == (9, 3) and mesh.cells[0].type == "line" and len(mesh.cells[0].data) == 8
    assert "rotation" in mesh.point_data
    np.testing.assert_allclose(mesh.points[-1] + mesh.point_data["displacement"][-1], tip, rtol=1e-12)
    # the beams' section forces: the tip force alone at the free end, the clamp's moment at the root
    end_a, end_b = mesh.cell_data["section_forces_A"][0], mesh.cell_data["section_forces_B"][0]
    assert end_a.shape == end_b.shape == (8, 6)
    np.testing.assert_allclose(np.linalg.norm(end_b[-1, :3]), 600.0, rtol=1e-9)
    assert np.abs(end_b[-1, 3:]).max() < 1e-6
    np.testing.assert_allclose(np.linalg.norm(end_a[0, 3:]), np.linalg.norm(root[3:]), rtol=1e-9)


def test_list_and_bad_input(capsys):
    assert cli.main(["list"]) == 0
    assert "bend-45" in capsys.readouterr().out
    assert cli.main(["run", "cantilever-tip-load", "--elements", "0"]) == 2
    assert "positive integer" in capsys.readouterr().err
    assert cli.main(["run", "no-such-scene"]) == 2
    assert "unknown scene 'no-such-scene'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["frobnicate"])


@pytest.mark.slow
def test_simulate_pendulum_json_and_plot(tmp_path, capsys):
    png = tmp_path / "pendulum.png"
    # lumped mass: this checks the command's plumbing; its program compiles ~4x faster than the consistent one
    code = cli.main(["simulate", "flexible-pendulum", "--elements", "3", "--t-end", "0.5", "--dt", "0.01",
                     "--mass", "lumped", "--json", "--plot", str(png), "--vtk", str(tmp_path / "swing"), "--progress"])
    assert code == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert "simulate: 100.0%" in captured.err  # the progress meter of the compiled time loop
    # a ParaView series: the .pvd lists one .vtu per saved row (51), the last one at the final tip position
    pvd = tmp_path / "swing.pvd"
    assert out["vtk"] == str(pvd) and pvd.read_text().count("<DataSet") == 51
    import meshio

    last = meshio.read(tmp_path / "swing_vtu" / "swing_00050.vtu")
    np.testing.assert_allclose(last.points[-1] + last.point_data["displacement"][-1], out["tip_final_position"],
                               rtol=1e-12)
    assert out["success"] and out["reached_t"] == 0.5
    assert out["tip_final_position"][2] < -0.1  # it has swung down
    assert out["energy_drift"] < 1e-2
    assert png.stat().st_size > 10_000
    assert cli.main(["simulate", "flexible-pendulum", "--dt", "0.3", "--t-end", "1.0"]) == 2
    assert "whole number" in capsys.readouterr().err


def test_simulate_passes_the_scene_load_history(monkeypatch):
    """``corojax simulate right-angle-cantilever`` hands the scene's load pulse to the integration (scenes without
    one keep factor 1: ``load=None``); the integration itself is replaced here (the wiring, not the dynamics: those
    are in tests/test_dynamics_hht.py)."""
    seen = {}

    class Stop(Exception):
        pass

    def fake(model, t_end, dt, alpha, mass, **kwargs):
        seen.update(t_end=t_end, dt=dt, nodes=model.n_nodes, **kwargs)
        raise Stop

    monkeypatch.setattr(cli, "_integrate", fake)
    with pytest.raises(Stop):
        cli.main(["simulate", "right-angle-cantilever", "--elements", "2", "--no-cache"])
    assert seen["load"] is cj.scenes.right_angle_cantilever_load
    assert (seen["t_end"], seen["dt"], seen["nodes"]) == (30.0, 0.05, 5)
    with pytest.raises(Stop):
        cli.main(["simulate", "flexible-pendulum", "--no-cache"])
    assert seen["load"] is None
    assert float(cj.scenes.right_angle_cantilever_load(1.0)) == 50.0
    assert float(cj.scenes.right_angle_cantilever_load(2.5)) == 0.0


EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_run_scene_file_end_to_end_in_a_subprocess(tmp_path):
    """`corojax run FILE --json --plot` as a user runs it: the arc file is the 45-degree bend (8 elements). With no
    cache configured, the compiled programs land in the default persistent cache (``$XDG_CACHE_HOME/corojax/jax``)."""
    png = tmp_path / "arc.png"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}
    proc = subprocess.run(
        [sys.executable, "-m", "corojax.cli", "run", str(EXAMPLES / "arc_cantilever.toml"), "--json", "--plot", str(png)],
        capture_output=True, text=True, timeout=600,
        env={**env, "OPENBLAS_NUM_THREADS": "1", "XDG_CACHE_HOME": str(tmp_path / "cache")},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert any((tmp_path / "cache" / "corojax" / "jax").iterdir()), "no compiled program was stored"
    out = json.loads(proc.stdout)
    assert out["success"] and out["scene"] == "45-degree bend" and out["elements"] == 8 and out["tip_node"] == 8
    published = np.array([15.79, 47.23, 53.37])  # Simo & Vu-Quoc (1986) at P = 600, this package's axes
    assert np.linalg.norm(np.array(out["tip_position"]) - published) / np.linalg.norm(published) < 0.01
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_no_cache_turns_the_persistent_cache_off():
    import argparse

    import jax

    before = jax.config.jax_enable_compilation_cache
    try:
        cli._configure_cache(argparse.Namespace(command="run", no_cache=True))
        assert jax.config.jax_enable_compilation_cache is False
    finally:
        jax.config.update("jax_enable_compilation_cache", before)
    cli._configure_cache(argparse.Namespace(command="info"))  # compiles nothing: no cache option, nothing changed
    assert jax.config.jax_enable_compilation_cache is before


def test_run_and_info_space_frame(capsys):
    assert cli.main(["info", str(EXAMPLES / "space_frame.toml"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["nodes"], info["beams"], info["dofs"], info["free_dofs"]) == (30, 30, 180, 156)
    assert cli.main(["run", str(EXAMPLES / "space_frame.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success"] and out["tip_node"] == 15 and out["newton_iterations"][0] >= 1
    # per load level: no failed attempt, one increment each
    assert out["cutbacks"] == [0] * out["steps"] and out["load_increments"] == [1] * out["steps"]
    u = np.array(out["tip_displacement"])
    assert u[0] > 0 and u[1] > 0 and u[2] < 0  # the loaded corner moves with its load
    assert cli.main(["info", str(EXAMPLES / "post_in_block.toml"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["nodes"], info["beams"], info["hexa8_elements"], info["tie_links"]) == (25, 6, 4, 5)


def test_bad_scene_files_exit_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[sections.a]\nE = 1.0e7\nG = \n")
    typo = tmp_path / "typo.toml"
    typo.write_text('[[nodes]]\nx = [0.0, 0.0, 0.0]\n[[loads]]\nnode = 0\nforse = [1.0, 0.0, 0.0]\n')
    for path, expect in ((tmp_path / "missing.toml", "No such file"), (bad, "malformed TOML"), (typo, "unknown key(s) forse")):
        assert cli.main(["run", str(path)]) == 2
        err = capsys.readouterr().err
        assert expect in err and err.count("\n") == 1, err


def test_linear_kinematics_from_the_command_line_and_scene_files(tmp_path, capsys):
    """`--kinematics linear` and `[analysis] kinematics = "linear"`: the linear solve of the tip-loaded cantilever
    is PL^3/3EI to round-off (the co-rotational one differs by the geometric nonlinearity, O(delta/L)^2); the flag
    overrides the file; a bad value is a one-line error."""
    E, I, L = 1.0e7, 1.0 / 12.0, 10.0
    exact = 1e-4 * L  # the scene's default load P = 3e-4 EI / L^2
    assert cli.main(["run", "cantilever-tip-load", "--steps", "1", "--kinematics", "linear", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kinematics"] == "linear" and out["success"]
    assert abs(-out["tip_displacement"][2] / exact - 1.0) < 1e-10
    scene = tmp_path / "tip.toml"
    scene.write_text(f"""
[sections.s]
E = {E}
G = {E / 2.6}
A = 1.0
Iy = {I}
Iz = {I}
J = 0.14
[[lines]]
name = "beam"
start = [0.0, 0.0, 0.0]
end = [{L}, 0.0, 0.0]
n = 4
section = "s"
up = [0.0, 0.0, 1.0]
[[supports]]
node = "beam[0]"
dofs = "all"
[[loads]]
node = "beam[-1]"
force = [0.0, 0.0, {-3e-4 * E * I / L**2}]
[analysis]
type = "static"
steps = 1
kinematics = "linear"
""")
    assert cli.main(["run", str(scene), "--json"]) == 0
    linear = json.loads(capsys.readouterr().out)
    assert linear["kinematics"] == "linear" and abs(-linear["tip_displacement"][2] / exact - 1.0) < 1e-10
    assert cli.main(["run", str(scene), "--json", "--kinematics", "corotational"]) == 0
    corotational = json.loads(capsys.readouterr().out)
    assert corotational["kinematics"] == "corotational"
    assert 1e-12 < abs(-corotational["tip_displacement"][2] / exact - 1.0) < 1e-6
    scene.write_text(scene.read_text().replace('kinematics = "linear"', 'kinematics = "rigid"'))
    assert cli.main(["run", str(scene)]) == 2
    err = capsys.readouterr().err
    assert "kinematics" in err and err.count("\n") == 1, err
    # the torsion hint: from the file, the flag overriding it, a bad value a one-line error
    scene.write_text(scene.read_text().replace('kinematics = "rigid"', 'kinematics = "linear"\nframe_hint = "transported_y"'))
    assert cli.main(["run", str(scene), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frame_hint"] == "transported_y"
    assert cli.main(["run", str(scene), "--json", "--frame-hint", "average_y"]) == 0
    assert json.loads(capsys.readouterr().out)["frame_hint"] == "average_y"
    scene.write_text(scene.read_text().replace('frame_hint = "transported_y"', 'frame_hint = "chord"'))
    assert cli.main(["run", str(scene)]) == 2
    err = capsys.readouterr().err
    assert "frame_hint" in err and err.count("\n") == 1, err
    scene.write_text(scene.read_text().replace('frame_hint = "chord"', 'tangent = "secant"'))
    assert cli.main(["run", str(scene)]) == 2
    err = capsys.readouterr().err
    assert "tangent" in err and "secant" in err and err.count("\n") == 1, err


def _record_second_order(monkeypatch, name: str) -> list:
    """Replace ``corojax.<name>`` by a call that records its ``second_order`` and runs without it (the corrected
    solve's mechanics are tests/test_statics.py's, and its program compiles for 10-20 s); the list of flags seen."""
    import corojax

    calls = []
    solve = getattr(corojax, name)

    def recording(*args, second_order=False, **kwargs):
        calls.append(second_order)
        return solve(*args, **kwargs)

    monkeypatch.setattr(corojax, name, recording)
    return calls


def test_second_order_flag_and_its_misuse(capsys, monkeypatch):
    """`--second-order` reaches solve_static and the JSON summary; on a dynamic scene file it is a one-line error."""
    calls = _record_second_order(monkeypatch, "solve_static")
    assert cli.main(["run", "cantilever-tip-load", "--steps", "1", "--second-order", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert calls == [True] and out["second_order"] is True and out["success"]
    assert cli.main(["run", "cantilever-tip-load", "--steps", "1", "--json"]) == 0
    assert calls == [True, False] and json.loads(capsys.readouterr().out)["second_order"] is False
    assert cli.main(["run", str(EXAMPLES / "pendulum.toml"), "--second-order"]) == 2
    err = capsys.readouterr().err
    assert "--second-order applies to static and arc-length analyses" in err and err.count("\n") == 1, err


@pytest.mark.slow
def test_second_order_flag_reaches_arc_length(tmp_path, capsys, monkeypatch):
    """An arc-length scene file: `--second-order` (or the file's `second_order`) reaches arc_length and its JSON
    summary (one plain step of the 45-degree bend is run)."""
    calls = _record_second_order(monkeypatch, "arc_length")
    body = (EXAMPLES / "arc_cantilever.toml").read_text().split("[analysis]")[0]
    path = tmp_path / "arc.toml"
    path.write_text(body + "[analysis]\ntype = 'arc_length'\nds = 1.0\nmax_steps = 1\ntangent = 'crf'\n")
    assert cli.main(["run", str(path), "--second-order", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert calls == [True] and out["second_order"] is True and out["success"] and out["steps"] == 1
    path.write_text(path.read_text() + "second_order = true\n")
    assert cli.main(["run", str(path), "--json"]) == 0
    assert calls == [True, True] and json.loads(capsys.readouterr().out)["second_order"] is True
