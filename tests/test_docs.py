"""The front door and the pages behind it: every relative link and image resolves, every page is reachable
from the README or the docs index, the README stays short, and the docs figures are the results' own."""
import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)|<img[^>]*\ssrc=\"([^\"]+)\"")


def targets(page: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # code blocks are not links
    return [a or b for a, b in LINK.findall(text)]


def local(target: str) -> bool:
    return not re.match(r"^[a-z]+:", target) and not target.startswith("#")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_and_image_resolves(page):
    missing = [t for t in targets(page) if local(t) and not (page.parent / unquote(t.split("#")[0])).exists()]
    assert not missing, f"{page.name}: {missing}"


def test_every_page_is_reachable_from_the_readme_or_the_docs_index():
    seen, todo = set(), [ROOT / "README.md", ROOT / "docs" / "index.md"]
    while todo:
        page = todo.pop().resolve()
        if page in seen or page.suffix != ".md" or not page.exists():
            continue
        seen.add(page)
        todo += [page.parent / unquote(t.split("#")[0]) for t in targets(page) if local(t)]
    unreachable = [p.name for p in PAGES if p.resolve() not in seen]
    assert not unreachable


def test_the_readme_is_a_front_door():
    text = (ROOT / "README.md").read_text()
    assert len(text) <= 12_000, len(text)
    commands = re.findall(r"^python -m pip install.*$|^python -m pytest.*$", text, flags=re.M)
    ci = (ROOT / ".ci" / "run").read_text()
    assert len(commands) == 2 and all(c in ci for c in commands)  # CI runs exactly the README's commands


def test_docs_figures_are_copies_of_the_result_files():
    from experiments.blocks import FIGURES

    for dest, source in FIGURES.items():
        assert (ROOT / dest).read_bytes() == (ROOT / source).read_bytes(), f"run python -m experiments.blocks ({dest})"


def test_mkdocs_builds_the_site_strictly(tmp_path):
    pytest.importorskip("mkdocs", reason="the `docs` extra is not installed")
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (tmp_path / "site" / "solver" / "index.html").exists()


def test_the_readme_quick_start_runs_as_written():
    text = (ROOT / "README.md").read_text()
    quick = text[text.index("## Quick start"):]
    code = re.search(r"```python\n(.*?)```", quick, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README quick start", "exec"), namespace)
    assert namespace["plan"].cost == pytest.approx(7.33517, rel=1e-5) and namespace["envs"].num_envs == 1024
