"""docs/byo_model.md runs as written: its file blocks are saved, its Python blocks run in order in one
namespace, its `bo-ddp` lines run through the CLI (exit 0), all in a fresh directory (issue 14)."""
import os
import re
import shlex
import sys
from pathlib import Path

import pytest

from planners.cli import main as cli

PAGE = Path(__file__).resolve().parents[1] / "docs" / "byo_model.md"
FENCE = re.compile(r"```(python|bash)\n(.*?)```", re.S)


def blocks(text: str) -> list[tuple[str, str]]:
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(text)]


def test_the_bring_your_own_model_page_runs_as_written(tmp_path, monkeypatch, capsys):
    pytest.importorskip("casadi", reason="the page's NLP check needs the `nlp` extra")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("BODDP_CACHE_DIR", os.environ.get("BODDP_CACHE_DIR", str(Path.home() / ".cache" / "bo_ddp_gym")))
    namespace: dict = {"__name__": "tutorial"}
    ran = {"file": 0, "python": 0, "bash": 0}
    for lang, code in blocks(PAGE.read_text()):
        first = code.splitlines()[0]
        if lang == "python" and first.startswith("# file: "):
            (tmp_path / first[len("# file: "):].strip()).write_text(code)
            ran["file"] += 1
        elif lang == "python":
            exec(compile(code, f"{PAGE.name} block {sum(ran.values())}", "exec"), namespace)
            ran["python"] += 1
        else:
            for line in code.splitlines():
                if line.strip():
                    argv = shlex.split(line)
                    assert argv[0] == "bo-ddp", line
                    assert cli(argv[1:]) == 0, line
                    ran["bash"] += 1
    assert ran == {"file": 1, "python": 5, "bash": 3}
    assert (tmp_path / "pendulum.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "plan.png").exists()
    sys.modules.pop("pendulum", None)


def test_the_page_shows_the_frame_it_makes():
    assert (PAGE.parent / "frames" / "pendulum.png").exists()
