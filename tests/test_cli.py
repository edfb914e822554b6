import json

import numpy as np

from planners.cli import main


def test_plan_cli_writes_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    rc = main(["plan", "car", "--wt-we", "1", "--horizon", "30", "--json", str(out), "--plot", str(png)])
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert "cost J" in text and "converged" in text
    assert set(data) >= {"cost", "energy", "time", "terminal_error", "iterations", "converged", "solve_time_s",
                         "u", "tau", "x"}
    assert np.array(data["u"]).shape == (30, 2) and np.array(data["x"]).shape == (31, 4)
    assert data["time"] == __import__("pytest").approx(sum(data["tau"]))
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert rc in (0, 1) and (rc == 0) == data["converged"]


def test_plan_cli_rejects_bad_input(capsys):
    assert main(["plan", "car", "--horizon", "0"]) == 2
    assert "horizon must be an integer >= 1" in capsys.readouterr().err
    assert main(["plan", "car", "--wt-we", "1", "--we", "2"]) == 2
    assert main(["plan", "car", "--start", "0,0,0"]) == 2
    assert "x_start must have shape (4,)" in capsys.readouterr().err


def test_rollout_and_demos_cli(tmp_path, capsys):
    gif, npz = tmp_path / "run.gif", tmp_path / "d.npz"
    assert main(["rollout", "BODDP-Car-v0", "--episodes", "2", "--env-kwarg", "horizon=15", "--render", str(gif)]) == 0
    out = capsys.readouterr().out
    assert "mean" in out and "return" in out and gif.read_bytes()[:3] == b"GIF"
    assert main(["demos", "BODDP-Car-v0", "--episodes", "2", "--env-kwarg", "horizon=15", "--out", str(npz)]) == 0
    assert np.load(npz)["actions"].shape == (30, 3)
    assert main(["rollout", "BODDP-Boat-v0"]) == 2


def test_rollout_renders_mp4_with_the_video_extra(tmp_path):
    import pytest

    pytest.importorskip("imageio_ffmpeg", reason="the optional `video` extra is not installed")
    mp4 = tmp_path / "run.mp4"
    assert main(["rollout", "BODDP-Car-v0", "--env-kwarg", "horizon=10", "--render", str(mp4)]) == 0
    assert mp4.stat().st_size > 1000 and mp4.read_bytes()[4:8] == b"ftyp"
