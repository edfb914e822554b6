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
    assert rc in (0, 3) and (rc == 0) == data["converged"]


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


def test_plan_exit_codes_converged_not_converged_and_unwritable_output(tmp_path, capsys):
    from planners.cli import EXIT_NOT_CONVERGED

    assert EXIT_NOT_CONVERGED not in (0, 1, 2)
    assert main(["plan", "car", "--wt-we", "inf", "--json", str(tmp_path / "inf.json")]) == 0  # the paper's ∞ case
    assert json.loads((tmp_path / "inf.json").read_text())["converged"] is True
    capsys.readouterr()
    assert main(["plan", "car", "--max-iter", "2", "--json", str(tmp_path / "short.json")]) == EXIT_NOT_CONVERGED
    err = capsys.readouterr().err
    assert "did not converge: " in err and "iteration limit" in err and (tmp_path / "short.json").exists()
    started = __import__("time").perf_counter()
    assert main(["plan", "quadcopter", "--json", str(tmp_path / "no" / "such" / "dir.json")]) == 2
    assert __import__("time").perf_counter() - started < 5  # refused before solving
    assert "--json: the directory of" in capsys.readouterr().err
    assert main(["plan", "car", "--plot", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_help_documents_the_exit_codes(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "exit codes" in out and "3  plan: a plan was written but did not converge" in out


def test_other_commands_refuse_bad_arguments_with_exit_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    cases = [(["rollout", "BODDP-Car-v0", "--episodes", "0"], "--episodes must be >= 1"),
             (["demos", "BODDP-Car-v0", "--episodes", "0", "--out", str(tmp_path / "d.npz")], "--episodes must be"),
             (["evaluate", str(tmp_path / "missing")], "no such run directory"),
             (["evaluate", str(tmp_path / "empty")], "has no config.json"),
             (["train", "bc", "--env", "BODDP-Car-v0", "--demos", str(tmp_path / "none.npz"), "--out", str(tmp_path / "r")],
              "--demos: no such file"),
             (["build", "car", "--order", "0"], "--order must be in 1..8")]
    for argv, message in cases:
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv
