"""`bo-ddp reproduce all --quick` runs end to end and writes well-formed artefacts."""
import json

from planners.cli import main


def test_reproduce_all_quick(tmp_path, capsys):
    assert main(["reproduce", "all", "--quick", "--out", str(tmp_path)]) == 0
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
