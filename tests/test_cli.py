"""The command line: canonical scenes, JSON summary, figure, clean errors."""

import json

import pytest

from corojax import cli


def test_run_bend_45_json_and_plot(tmp_path, capsys):
    png = tmp_path / "bend.png"
    code = cli.main(["run", "bend-45", "--elements", "8", "--steps", "4", "--json", "--plot", str(png)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success"] and out["elements"] == 8
    tip = out["tip_position"]
    assert abs(tip[2] - 53.37) / 53.37 < 0.02  # Simo & Vu-Quoc: z = 53.37 at P = 600
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_list_and_bad_input(capsys):
    assert cli.main(["list"]) == 0
    assert "bend-45" in capsys.readouterr().out
    assert cli.main(["run", "cantilever-tip-load", "--elements", "0"]) == 2
    assert "positive integer" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["run", "no-such-scene"])


def test_simulate_pendulum_json_and_plot(tmp_path, capsys):
    png = tmp_path / "pendulum.png"
    code = cli.main(["simulate", "flexible-pendulum", "--elements", "3", "--t-end", "0.5", "--dt", "0.01",
                     "--json", "--plot", str(png)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success"] and out["reached_t"] == 0.5
    assert out["tip_final_position"][2] < -0.1  # it has swung down
    assert out["energy_drift"] < 1e-2
    assert png.stat().st_size > 10_000
    assert cli.main(["simulate", "flexible-pendulum", "--dt", "0.3", "--t-end", "1.0"]) == 2
    assert "whole number" in capsys.readouterr().err
