"""`bo-ddp reproduce all --quick` runs end to end and writes well-formed artefacts."""
import json

import pytest

from planners.cli import main


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "all", "--quick", "--out", str(out)]) == 0
    return out


def test_reproduce_all_quick(quick_run):
    tmp_path = quick_run
    for target in ("table1", "table2", "table3", "fig2", "fig3", "fig4", "pareto", "beyond"):
        data = json.loads((tmp_path / f"{target}.json").read_text())
        assert data
    for png in ("fig2", "fig3a", "fig3b", "fig4a", "fig4b", "pareto"):
        blob = (tmp_path / f"{png}.png").read_bytes()
        assert blob[:4] == b"\x89PNG" and len(blob) > 10_000
    table2 = (tmp_path / "table2.md").read_text()
    assert "energy, paper" in table2 and "w_t/w_e = ∞" in table2 and table2.count("\n") >= 12
    rows = json.loads((tmp_path / "table2.json").read_text())["rows"]
    assert [r["ratio"] for r in rows][:4] == [0.0, 0.33, 1.0, 3.0]
    assert all(r["bo_ddp"]["J"] > 0 for r in rows)
    assert "| method |" in (tmp_path / "table1.md").read_text()


def test_reproduce_quick_has_the_nlp_and_jax_rows(quick_run):
    """The NLP optima (casadi, the `nlp` extra) and the JAX contender (the `bench` extra) are dropped from
    the tables when their packages are missing; CI installs both, so here they must be present."""
    pytest.importorskip("casadi", reason="the `nlp` extra is not installed: table2 has no NLP rows")
    pytest.importorskip("jax", reason="the `bench` extra is not installed: table1 has no JAX row")
    rows = json.loads((quick_run / "table2.json").read_text())["rows"]
    assert all("nlp" in r and r["nlp"]["J"] > 0 for r in rows)
    assert "energy, NLP" in (quick_run / "table2.md").read_text()
    assert "jax.jit" in (quick_run / "table1.md").read_text()
