"""Numbers in README.md and docs/ come from committed result files: every generated block is current."""
from pathlib import Path

import pytest

from experiments.blocks import BLOCK, BLOCKS, render

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("**/*.md"))]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_generated_blocks_match_the_committed_results(page):
    text = page.read_text()
    _, stale = render(text, ROOT / "results")
    assert not stale, f"{page.name}: blocks {stale} differ from results/; run `python -m experiments.blocks {page.name}`"


def test_the_readme_carries_the_blocks_and_an_edited_result_shows_up(tmp_path):
    import shutil

    names = {m.group("name") for page in PAGES for m in BLOCK.finditer(page.read_text())}
    assert {"table1", "table1-summary", "table2acc", "table3", "reseed", "warm-horizon", "rlquad-best",
            "headline-optimality", "headline-speed", "headline-rl", "dagger-car"} <= names
    text = (ROOT / "docs" / "models.md").read_text() + (ROOT / "docs" / "reproduce.md").read_text()
    results = tmp_path / "results"
    shutil.copytree(ROOT / "results", results, ignore=shutil.ignore_patterns("*.png", "*.zip", "monitor*"))
    table = results / "paper" / "table1.md"
    table.write_text(table.read_text().replace("| Taylor, compiled C (ours) | 1.", "| Taylor, compiled C (ours) | 9."))
    _, stale = render(text, results)
    assert "table1" in stale and "reproduce" in stale


def test_an_unknown_block_is_an_error():
    with pytest.raises(KeyError, match="unknown generated block 'nope'"):
        render("<!-- nope:start -->\nx\n<!-- nope:end -->\n")
    assert set(BLOCKS) >= {"reproduce", "rl", "rlquad", "rlrobust", "robustness"}
