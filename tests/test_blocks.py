"""Numbers in README.md and docs/ come from committed result files: every generated block is current."""
import math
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


@pytest.mark.parametrize("table", sorted(p for p in (ROOT / "results" / "rl_robustness" / "trained").iterdir()
                                          if p.is_dir()), ids=lambda p: p.name)
def test_the_trained_off_nominal_tables_read_the_sweeps_current_runs(table, monkeypatch):
    # a raise or a retrain rebuilds a run's off_nominal.json and a finishing seed adds one: the committed
    # table must have been made from the runs as they are committed (it was stale from session 31 to 33)
    from experiments.rl_robustness import stale

    monkeypatch.chdir(ROOT)   # the recorded run directories are relative to the repository
    diffs = stale(table)
    assert not diffs, "\n".join(diffs) + f"\nrun the command of docs/comparison.md with --out {table.relative_to(ROOT)}"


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


def test_the_tuning_table_names_searches_of_dashed_algorithms_and_unfinished_ones(tmp_path):
    """results/tuning/<algo>-<system>-<ratio>: an sbx learner's search (sbx-sac-car-1) gets its row, and a
    search with no completed trial yet is listed with its pruned/failed counts instead of crashing the page."""
    import json
    import shutil

    from experiments.blocks import tuning_summary

    results = tmp_path / "results"
    (results / "compare").mkdir(parents=True)
    shutil.copy(ROOT / "results" / "compare" / "comparison.json", results / "compare")
    src = ROOT / "results" / "tuning" / "ppo-car-1"
    best = json.loads((src / "search.json").read_text())["best"]["number"]
    done = results / "tuning" / "sbx-sac-car-1"
    (done / "trials" / f"trial_{best}").mkdir(parents=True)
    shutil.copy(src / "search.json", done)
    shutil.copy(src / "trials" / f"trial_{best}" / "config.json", done / "trials" / f"trial_{best}")
    (results / "tuning" / "sbx-td3-car-1").mkdir()
    (results / "tuning" / "sbx-td3-car-1" / "search.json").write_text(
        json.dumps({"best": None, "trials": [{"state": "PRUNED"}, {"state": "FAIL"}]}))
    running = results / "tuning" / "sbx-sac-quadcopter-199"   # a search still running: not on the page yet
    shutil.copytree(done, running)
    record = json.loads((running / "search.json").read_text()) | {"trials_asked": 12, "finished": False}
    (running / "search.json").write_text(json.dumps(record))
    table = tuning_summary(results)
    assert "| SBX-SAC, car at w_t/w_e = 1 | 19 / 21 / 0 | 300,000 | 10 | 13.78 | 11.73 (7.3352) |" in table
    assert "| SBX-TD3, car at w_t/w_e = 1 | 0 / 1 / 1 |" in table
    assert "quadcopter" not in table
    (running / "search.json").write_text(json.dumps(record | {"finished": True}))
    assert "| SBX-SAC, quadcopter at w_t/w_e = 199 | 19 / 21 / 0 |" in tuning_summary(results)
    record["trials"][3]["repeat_of"] = 0   # a restart re-ran trial 0's settings: the row says so
    (running / "search.json").write_text(json.dumps(record | {"finished": True}))
    assert "| 19 / 21 / 0 (1 repeats earlier settings) |" in tuning_summary(results)


def test_the_rl_headline_counts_raised_and_unraisable_runs(tmp_path):
    """A cell whose runs were raised (--raise-budget; trained again with --raise-retrain) or could not be (state
    gone) says so in its flat column."""
    import json
    import shutil

    from experiments.blocks import headline_rl

    results = tmp_path / "results"
    shutil.copytree(ROOT / "results" / "compare", results / "compare", ignore=shutil.ignore_patterns("car", "quadcopter", "*.png"))
    rows = json.loads((results / "compare" / "comparison.json").read_text())
    ppo = next(r for r in rows if (r["system"], r["ratio"], r["contender"]) == ("car", 1.0, "ppo"))
    ppo.update(flat_at_end=[2, 5], raised=2, retrained=1, raise_blocked=2)
    (results / "compare" / "comparison.json").write_text(json.dumps(rows))
    table = [x for x in headline_rl(results).splitlines() if x.startswith("| ")]
    quad = next(i for i, x in enumerate(table) if x.startswith("| quadcopter, w_t/w_e = 199 |"))
    assert table[1].startswith("| car, w_t/w_e = 1 |")   # each cell is named on its first row only
    assert all(x.startswith("|  |") for x in table[2:quad] + table[quad + 1:])
    line = next(x for x in table[1:quad] if x.split(" | ")[1] == "PPO")
    assert line.endswith("| 2 of 5, 2 raised (1 trained again), 2 not raisable |")


def test_the_stay_put_block_counts_the_seeds_at_the_cost_of_the_episode_that_never_moves(tmp_path):
    import json

    from experiments.blocks import stay_put
    from planners.rl.evaluate import null_episode_cost

    null = null_episode_cost("BODDP-Quadcopter-v0", {"w_t_over_w_e": 199.0})
    seeds = {"10": 1680.0, "0": 1.01 * null, "1": 0.97 * null, "2": 1.2 * null}   # by seed, as the sweep's table
    rows = [{"system": "quadcopter", "ratio": 199.0, "contender": "sbx-td3", "J_fixed_by_seed": seeds},
            {"system": "quadcopter", "ratio": 199.0, "contender": "bo-ddp-open_loop", "J_fixed_by_seed": {"0": 1680.0}}]
    (tmp_path / "compare").mkdir()
    (tmp_path / "compare" / "comparison.json").write_text(json.dumps(rows))
    stale = tmp_path / "compare" / "quadcopter" / "199" / "sbx-td3" / "seed_3"   # on disk, not in the table
    stale.mkdir(parents=True)
    (stale / "eval.json").write_text(json.dumps({"fixed_start": {"return_mean": -null}}))
    lines = stay_put(tmp_path).splitlines()
    assert len(lines) == 3   # header, rule, one learner: the planner and the empty car cell are left out
    assert lines[2].startswith(f"| quadcopter, w_t/w_e = 199 | {null:,.0f} | sbx-td3 | 2 of 4 | ")
    assert lines[2].endswith(f"| {1.01 * null:.3g}, {0.97 * null:.3g}, {1.2 * null:.3g}, 1.68e+03 |")


def test_the_headline_table_says_how_many_seeds_never_move_as_the_stay_put_block_counts_them():
    import re

    from experiments.blocks import _never_move, headline_rl, stay_put

    assert _never_move({"J_fixed_by_seed": {"0": 100.0, "1": 104.0, "2": 50.0}}, 100.0, "sbx-td3") == "; 2 never move"
    assert _never_move({"J_fixed_by_seed": {"0": 96.0, "1": 50.0}}, 100.0, "ppo") == "; 1 never moves"
    assert _never_move({"J_fixed_by_seed": {"0": 50.0}}, 100.0, "ppo") == ""
    assert _never_move({"J_fixed_by_seed": {"0": 100.0}}, 100.0, "bo-ddp-mpc") == ""   # not a learner
    results = Path(__file__).resolve().parents[1] / "results"
    counts = {}   # the stay-put block's count per (cell, learner)
    cell = None
    for line in stay_put(results).splitlines()[2:]:
        f = [x.strip() for x in line.strip("|").split("|")]
        cell = f[0] or cell
        counts[(cell, f[2])] = int(f[3].split(" of ")[0])
    labels = {"PPO": "ppo", "SAC (sbx)": "sbx-sac", "TD3 (sbx)": "sbx-td3", "BC-seeded SAC": "bc-sac", "BC": "bc"}
    cell, seen = None, 0
    for line in headline_rl(results).splitlines()[2:]:
        if not line.startswith("|"):
            break
        f = [x.strip() for x in line.strip("|").split("|")]
        cell = f[0] or cell
        if f[1] in labels:
            m = re.search(r"; (\d+) never moves?$", f[-1])
            assert (int(m.group(1)) if m else 0) == counts[(cell, labels[f[1]])], line
            seen += 1
    assert seen == len(counts)


def test_the_raises_block_compares_each_raised_seed_at_its_budget_and_after(tmp_path):
    import json

    from experiments.blocks import raises

    cell = tmp_path / "compare" / "quadcopter" / "199" / "ppo"
    rows = [{"system": "car", "ratio": 0.0, "contender": "ppo", "J_fixed_by_seed": {"1": 1.0, "2": 1.0}},   # not a headline cell
            {"system": "quadcopter", "ratio": 199.0, "contender": "ppo", "J_fixed_by_seed": {"0": 1.0, "2": 1.0, "6": 1.0, "10": 1.0, "11": 1.0, "12": 1.0}}]
    other = tmp_path / "compare" / "car" / "0" / "ppo" / "seed_1"
    _curve(other, [500_000, 1_000_000, 1_500_000], [9.0, 7.0, 6.0])
    (other / "eval.json").write_text(json.dumps({"fixed_start": {"return_mean": -6.0}, "train": {"timesteps": 1_500_000},
                                                 "raise": {"from": 1_000_000, "to": 1_500_000,   # raised twice
                                                           "earlier": {"from": 500_000, "to": 1_000_000}}}))
    again = tmp_path / "compare" / "car" / "0" / "ppo" / "seed_2"   # trained again, then raised from there
    _curve(again, [1_000_000, 1_500_000], [8.0, 5.0])
    (again / "eval.json").write_text(json.dumps({"fixed_start": {"return_mean": -5.0}, "train": {"timesteps": 1_500_000},
                                                 "raise": {"from": 1_000_000, "to": 1_500_000, "earlier": {
                                                     "from": 500_000, "to": 1_000_000, "retrained": True, "J_before": 9.0}}}))
    (tmp_path / "compare").mkdir(exist_ok=True)
    (tmp_path / "compare" / "comparison.json").write_text(json.dumps(rows))
    steps = [1_000_000, 5_000_000, 6_000_000, 6_500_000, 7_000_000, 7_500_000]
    for seed, J, after in ((0, [9e6, 4e6, 2.01e6, 2.0e6, 2.0e6, 2.0e6], 2.0e6),   # better, flat after
                           (2, [9e6, 8e6, 1e7, 7e6, 2e7, 1.2e7], 1.3e7),         # worse, not flat
                           (10, [9e6, 5e6], 5e6),                                 # not raised
                           (6, [9e6, 3e6, 2e6, 2e6, 2e6, 2e6], 2e6),             # trained again (--raise-retrain)
                           (3, [9e6, 1e6, 1e6, 1e6, 1e6, 1e6], 1e6),             # raised, not in the table
                           (11, [9e6, 5e6, 4e6, 4e6, 4e6, 4e6], 4e6),            # raised from 1M and from 1.5M:
                           (12, [8e6, 5e6, 4e6, 4e6, 4e6, 4e6], 4e6)):           # the spans in step order
        run = cell / f"seed_{seed}"
        _curve(run, steps[:len(J)], J)
        raised = len(J) > 2
        record = {"fixed_start": {"return_mean": -after}, "train": {"timesteps": 7_500_000 if raised else 5_000_000}}
        if raised:
            record["raise"] = {"from": 5_013_504, "to": 7_500_000}
        if seed in (11, 12):
            record["raise"]["from"] = {11: 1_000_000, 12: 1_500_000}[seed]
        if seed == 6:   # its curve is the new run's: at the old budget it is the replaced run's J that counts
            record["raise"].update(retrained=True, J_before=5e6)
        (run / "eval.json").write_text(json.dumps(record))
    lines = raises(tmp_path).splitlines()
    assert len(lines) == 4 and lines[2] == ("| car, w_t/w_e = 0 | ppo | 2 of 2 | 1M → 1.5M | 1 (raised again): 7 → 6, "
                                                 "2 (trained again, then raised again): 8 → 5 | 2 | 0 |")
    # a run continued first and trained again after names its raises in that order
    from experiments.blocks import _raise_marks

    assert _raise_marks([{"retrained": True}, {}]) == "raised, then trained again"
    assert _raise_marks([{}, {}, {"retrained": True}]) == "trained again, then raised again, then raised again"
    assert _raise_marks([{}]) == "" and _raise_marks([{"retrained": True}]) == "trained again"
    assert lines[3] == ("| quadcopter, w_t/w_e = 199 | ppo | 5 of 6 | 1M → 7.5M, 1.5M → 7.5M, 5M → 7.5M | 0: 4e+06 → 2e+06, "
                        "2: 8e+06 → 1.3e+07, 6 (trained again): 5e+06 → 2e+06, 11: 9e+06 → 4e+06, 12: 8e+06 → 4e+06 | 4 | 4 |")


def test_the_raises_summary_counts_raised_retrained_lower_flat_and_flat_at_the_episode_that_never_moves(tmp_path):
    import json

    from experiments.blocks import _null_cost, raises_summary

    null = _null_cost("quadcopter", 199.0)
    rows = [{"system": "quadcopter", "ratio": 199.0, "contender": "ppo", "J_fixed_by_seed": dict.fromkeys("0123", 1.0)},
            {"system": "quadcopter", "ratio": 199.0, "contender": "sbx-td3", "J_fixed_by_seed": {"0": 1.0}}]
    (tmp_path / "compare").mkdir()
    (tmp_path / "compare" / "comparison.json").write_text(json.dumps(rows))
    steps = [1_000_000, 2_000_000, 3_000_000, 4_000_000, 5_000_000]
    runs = {("ppo", 0): ([3 * null, 2 * null] + [null] * 3, {}),                        # lower, flat at the null cost
            ("ppo", 1): ([1e6, 3e6, 5e6, 4e6, 6e6], {"retrained": True, "J_before": 2e6}),  # trained again, higher
            ("ppo", 2): ([1e6, 5e5], None),                                              # not raised
            ("ppo", 3): ([9e5, 1e5, 1e5, 1e5, 1e5], {}),                                 # as low as before, flat
            ("sbx-td3", 0): ([9e5, 3e5, 2e5, 1e5, 5e4], {"earlier": {"retrained": True, "from": 1, "to": 2}})}
    for (learner, seed), (J, raise_) in runs.items():
        run = tmp_path / "compare" / "quadcopter" / "199" / learner / f"seed_{seed}"
        _curve(run, steps[:len(J)], J)
        record = {"fixed_start": {"return_mean": -J[-1]}, "train": {"timesteps": steps[len(J) - 1]}}
        if raise_ is not None:
            record["raise"] = {"from": 2_000_000, "to": 5_000_000, **raise_}
        (run / "eval.json").write_text(json.dumps(record))
    assert raises_summary(tmp_path) == ("Of the sweep's 5 PPO/SAC/TD3/BC-SAC runs, 4 were raised (2 of them trained again "
                                        "from step 0 at least once); 2 of the 4 ended lower than at their budget and 2 "
                                        "are flat after, 1 of those 2 at the cost of the episode that never moves.\n")


def test_the_headline_table_writes_env_steps_shortly():
    from experiments.blocks import _steps

    assert [_steps(n) for n in (5_500_359, 5_013_504, 200_000, 50_000, 1_500, 900)] == \
        ["5.5M", "5.01M", "200k", "50k", "1.5k", "900"]


def test_the_plateau_readings_block_reads_the_criterion_two_ways(tmp_path):
    """Per learner cell: the verdict (every tail evaluation within 2 % of the final), the issue's literal
    words (the tail's best within 2 %), the tail's spread; evaluations past the record's env steps (a raise
    under way) left out; runs without enough tail evaluations not counted."""
    import json

    from experiments.blocks import plateau_readings

    rows = [{"system": "car", "ratio": 1.0, "contender": "ppo", "J_fixed_by_seed": {"0": 1, "1": 1, "2": 1, "3": 1, "4": 1}},
            {"system": "car", "ratio": 1.0, "contender": "bo-ddp", "J_fixed_by_seed": {"0": 1}},
            {"system": "car", "ratio": 0.0, "contender": "ppo", "J_fixed_by_seed": {"0": 1}},   # too short to tell:
            {"system": "car", "ratio": 0.0, "contender": "sbx-sac", "J_fixed_by_seed": {"0": 1}}]   # SAC names the cell
    for learner, J in (("ppo", [9, 5]), ("sbx-sac", [9, 5, 4, 4.0, 4.0, 4.0])):
        run = tmp_path / "compare" / "car" / "0" / learner / "seed_0"
        _curve(run, [200_000, 400_000, 600_000, 800_000, 900_000, 1_000_000][:len(J)], J)
        (run / "eval.json").write_text(json.dumps({"train": {"timesteps": 1_000_000}}))
    (tmp_path / "compare").mkdir(exist_ok=True)
    (tmp_path / "compare" / "comparison.json").write_text(json.dumps(rows))
    steps = [200_000, 400_000, 600_000, 800_000, 900_000, 1_000_000, 1_100_000]
    for seed, J, end in ((0, [9, 5, 4, 10.1, 10.05, 10.0, 30.0], 1_000_000),   # flat (1 %); a raise's 30 past its end
                         (1, [9, 5, 4, 12.0, 11.0, 10.0], 1_000_000),          # improving: the words pass it
                         (2, [9, 5, 4, 10.0, 5.0, 10.0], 1_000_000),           # oscillating: neither
                         (3, [9, 5], 400_000),                                  # one tail evaluation: not counted
                         (4, [9, 5, 4, 10.3, 9.9, 10.0], 1_000_000)):          # best 1 % below, spread 3 %
        run = tmp_path / "compare" / "car" / "1" / "ppo" / f"seed_{seed}"
        _curve(run, steps[:len(J)], J)
        (run / "eval.json").write_text(json.dumps({"train": {"timesteps": end}}))
    lines = plateau_readings(tmp_path).splitlines()
    assert lines[2] == "| car, w_t/w_e = 1 | ppo | 4 | 1 | 3 | 11.5 % (1-50 %) |"
    assert lines[3] == "| car, w_t/w_e = 0 | sbx-sac | 1 | 1 | 1 | 0 % (0-0 %) |"
    assert len(lines) == 6 and lines[-1] == "Over all 5 runs: 2 flat; 4 pass the issue's words (the flat ones among them)."


def test_the_comparison_in_short_block_names_each_cell_s_contenders_and_any_learner_below_the_plan(tmp_path):
    """Per cell: the plan's J, DAgger's and BC's gaps (a deferred DAgger said so), the model-free learner with
    the lowest J IQM (not the first listed), its seeds that never move; a learner below the plan named; the
    plateau totals over the sweep's runs; the CPU-hours from the sweep's table."""
    import json

    from experiments.blocks import comparison_in_short

    def row(ratio, contender, J, gap, seeds, success=1.0, steps=0, by_seed=None):
        return {"system": "car", "ratio": ratio, "contender": contender, "J_fixed_iqm": J, "gap_to_bo_ddp": gap,
                "seeds": seeds, "success_random": success, "env_steps": steps,
                "J_fixed_by_seed": by_seed or {str(i): J for i in range(seeds)}}

    null = 77337.0055013617   # the car at 1: the episode of tau = 0 steps (null_episode_cost)
    rows = [row(1.0, "bo-ddp-open_loop", 7.0, 0.0, 1), row(1.0, "dagger", 7.07, 0.01, 10),
            row(1.0, "bc", 7.0, -1e-12, 4),   # a tie with the plan, not below it
            row(1.0, "ppo", 14.0, 1.0, 2, 0.5, 5_000_000, {"0": 14.0, "1": 14.0}),
            row(1.0, "sbx-td3", 7000.0, 999.0, 3, 0.0, 300_000),
            row(1.0, "sbx-sac", 10.5, 0.5, 2, 0.9, 450_000, {"0": 10.5, "1": null}),   # the lowest IQM; one never moves
            row(math.inf, "bo-ddp-open_loop", 3.0, 0.0, 1), row(math.inf, "bc", 2.97, -0.01, 5, 0.2)]   # BC below
    (tmp_path / "compare").mkdir()
    (tmp_path / "compare" / "comparison.json").write_text(json.dumps(rows))
    (tmp_path / "compare" / "plan.json").write_text(json.dumps({"rows": [
        {"system": "car", "ratio": "inf", "contender": "dagger", "deferred": "too dear"}]}))
    (tmp_path / "compare" / "comparison.md").write_text("| table |\n\nTraining and planning time of these runs: "
                                                         "12.34 CPU-hours (single-thread runs).\n")
    for seed, J in (("0", [9, 5, 4, 10.1, 10.05, 10.0]), ("1", [9, 5, 4, 12.0, 11.0, 10.0])):
        run = tmp_path / "compare" / "car" / "1" / "ppo" / f"seed_{seed}"
        _curve(run, [200_000, 400_000, 600_000, 800_000, 900_000, 1_000_000], J)
        (run / "eval.json").write_text(json.dumps({"train": {"timesteps": 1_000_000}}))
    for learner, seeds in (("sbx-td3", "012"), ("sbx-sac", "01")):
        for seed in seeds:   # too short a curve to tell
            run = tmp_path / "compare" / "car" / "1" / learner / f"seed_{seed}"
            _curve(run, [300_000], [1.0])
            (run / "eval.json").write_text(json.dumps({"train": {"timesteps": 300_000}}))
    lines = comparison_in_short(tmp_path).splitlines()
    assert lines[0] == ("- **car, w_t/w_e = 1**: BO-DDP's plan J 7; DAgger +1.00 % (10 seeds, success 100 %); "
                        "BC +0.00 % (4 seeds, success 100 %); the best "
                        "model-free learner SAC (sbx) +50.00 % (2 seeds, success 90 %; 1 never moves), 450k env steps.")
    assert lines[1] == ("- **car, w_t/w_e = ∞**: BO-DDP's plan J 3; DAgger not run (deferred by decision, below); "
                        "BC -1.00 % (5 seeds, success 20 %).")
    assert lines[2] == "- A learner below the plan's J (IQM from the paper's start): BC on the car at ∞ (-1.00 %)."
    assert lines[3].startswith("- Plateau (issue 18.3): 1 of 2 PPO/SAC/TD3/BC-SAC runs flat at the end, 2 by the")
    assert lines[4] == "- Compute: 12.3 CPU-hours of training and planning (issue 18 planned ~25)." and len(lines) == 5


def _curve(run, steps, J):
    import numpy as np

    run.mkdir(parents=True)
    np.savez(run / "evaluations.npz", timesteps=np.asarray(steps), results=-np.asarray(J, dtype=float)[:, None],
             ep_lengths=np.ones((len(steps), 1)))


def test_the_prose_blocks_quote_the_runs_they_compare(tmp_path):
    """The RL page's off-policy tuning and shaping sentences come from the runs: the entry a search replaced at
    the evaluations either side of the search's budget, and the shaped run's J over each unshaped seed's."""
    import json
    import shutil

    from experiments.blocks import offpolicy_tuning, shaping_quad

    results = tmp_path / "results"
    (results / "compare").mkdir(parents=True)
    shutil.copy(ROOT / "results" / "compare" / "comparison.json", results / "compare")
    search = results / "tuning" / "sbx-sac-car-1"
    (search / "trials" / "trial_3").mkdir(parents=True)
    (search / "search.json").write_text(json.dumps({"best": {"number": 3, "J_fixed": 73.352}, "trials": []}))
    (search / "trials" / "trial_3" / "config.json").write_text(json.dumps({"timesteps": 50000}))
    old = results / "rl_long" / "car-1" / "sbx-sac-untuned" / "seed_0"
    _curve(old, [20000, 40000, 60000, 200000], [9e6, 7.7e5, 1.8e5, 10.0])
    text = offpolicy_tuning(results)
    assert "best trial 3 ends at J = 73 from the paper's start after 50,000 env steps, 10× BO-DDP's 7.335" in text
    assert "J = 7.7e5 (40k steps) and 1.8e5 (60k steps) of its run" in text
    shutil.rmtree(old)
    _curve(old, [40000, 50000, 60000], [7.7e5, 5e5, 1.8e5])
    assert "J = 5.0e5 (50k steps) of its run" in offpolicy_tuning(results)   # an evaluation at the search's budget
    _curve(results / "rl_long" / "quadcopter-199" / "ppo-shaped" / "seed_0", [1000, 2000], [5e5, 4e6])
    _curve(results / "compare" / "quadcopter" / "199" / "ppo" / "seed_0", [1000, 2000, 3000], [1.0, 2e5, 3.0])
    _curve(results / "compare" / "quadcopter" / "199" / "ppo" / "seed_1", [1000, 2000], [1.0, 8e6])
    _curve(results / "compare" / "quadcopter" / "199" / "ppo" / "seed_2", [1000, 2000], [1.0, 9e6])
    for seed in (0, 1):
        (results / "compare" / "quadcopter" / "199" / "ppo" / f"seed_{seed}" / "eval.json").write_text("{}")
    text = shaping_quad(results)
    assert "J = 4.0e6 from the paper's start at the end, best 5.0e5 at 0.001M" in text
    assert "seed 0 2.0e5 (20×), seed 1 8.0e6 (0.5×)." in text   # seed 2 is still training: not counted


def test_the_dagger_misses_table_splits_near_misses_from_real_ones(tmp_path):
    import json

    from experiments.blocks import dagger_misses

    d = tmp_path / "dagger" / "quadcopter-199"
    (d / "seed_0").mkdir(parents=True)
    (d / "seed_10").mkdir()
    (d / "reference.json").write_text(json.dumps({"terminal_error_random": [0.09, 0.08, 0.095, 0.05]}))
    (d / "seed_0" / "final_eval.json").write_text(json.dumps({"terminal_error_random": [0.1, 0.3, 0.095, 0.119]}))
    (d / "seed_10" / "final_eval.json").write_text(json.dumps({"terminal_error_random": [0.09, 0.08, 0.095, 0.05]}))
    rows = [x for x in dagger_misses(tmp_path).splitlines() if x.startswith("| ") and x[2].isdigit()]
    # 0.1 is a miss (the criterion is strict), 0.119 a near one, 0.3 a real one; seeds sorted as numbers
    assert rows == ["| 0 | 3 | 2 | 0.30 | +0.0395 |", "| 10 | 0 | 0 | — | +0.0000 |"]
    # a seed that misses everywhere is summarized (how many, range, median), not listed start by start
    planner = [0.09] * 8
    (d / "reference.json").write_text(json.dumps({"terminal_error_random": planner}))
    (d / "seed_0" / "final_eval.json").write_text(json.dumps({"terminal_error_random": [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 4.0, 0.11]}))
    (d / "seed_10" / "final_eval.json").write_text(json.dumps({"terminal_error_random": planner}))
    rows = [x for x in dagger_misses(tmp_path).splitlines() if x.startswith("| 0 ")]
    assert rows == ["| 0 | 8 | 1 | 7 from 0.20 to 4.00, median 0.50 | +0.3600 |"]


def test_the_dagger_cost_line_reads_every_finished_seed(tmp_path):
    import json

    from experiments.blocks import dagger_cost

    assert "No DAgger seed" in dagger_cost(tmp_path)
    d = tmp_path / "dagger" / "quadcopter-199"
    for seed, (wall, expert) in enumerate([(3600, 1800), (10800, 3600), (3600, 1800)]):
        (d / f"seed_{seed}").mkdir(parents=True)
        (d / f"seed_{seed}" / "result.json").write_text(json.dumps({"train_wall_s": wall, "expert_cpu_s": expert}))
    (d / "seed_3").mkdir()   # unfinished: no result.json
    # the mean seed (not the median, 1.0), the labels' share of all the time (not the mean of the shares, 44 %)
    assert dagger_cost(tmp_path) == ("A quadcopter DAgger seed costs ~1.7 CPU-hours (3 runs: 1.0-3.0; the planner's "
                                     "labels 40% of it, the rest rollouts and fits).\n")


def test_the_sweep_dagger_table_reads_each_finished_seed_in_seed_order(tmp_path):
    import json

    from experiments.blocks import dagger_sweep_seeds

    cell = tmp_path / "compare" / "quadcopter" / "0"
    (cell / "bo-ddp-open_loop" / "seed_0").mkdir(parents=True)
    (cell / "bo-ddp-open_loop" / "seed_0" / "eval.json").write_text(json.dumps({"fixed_start": {"return_mean": -100.39}}))

    def seed(n, Js, cpu_s, success, converged=1.0):
        run = cell / "dagger" / f"seed_{n}"
        run.mkdir(parents=True)
        rounds = [{"labels": 1000 * (r + 1), "J_fixed": j, "labels_converged": converged, "final_mse": 2e-4}
                  for r, j in enumerate(Js)]
        (run / "rounds.json").write_text(json.dumps(rounds))
        (run / "result.json").write_text(json.dumps({"seed": n, "rounds": len(Js) - 1, "labels": 1000 * len(Js),
                                                     "train_wall_s": 1500.0, "train_cpu_s": cpu_s,
                                                     "train_cpu_known": cpu_s is not None}))
        (run / "eval.json").write_text(json.dumps({"train": {"algo": "dagger"}, "random_start": {"success_rate": success}}))

    seed(10, [1.2e5, 7.1e5, 300.0, 101.0, 100.9], 3600.0, 0.96)        # tail (labels ≥ 4000): 101.0, 100.9: flat
    seed(2, [3.5e7, 150.0, 101.0, 120.0, 100.8], None, 1.0, 0.75)      # 120 in the tail: 19 % off, not flat
    (cell / "dagger" / "seed_3").mkdir()                                  # unfinished: no result.json
    rows = dagger_sweep_seeds(tmp_path, (("quadcopter", "0"),)).splitlines()[2:4]    # after the header and rule
    assert rows == ["| quadcopter, 0 | 2 | 4 | 5,000 | 3.5e7 → 3.5e7 → 100.8 (100.39) | no | 100 % | 75 % | 0.0002 "
                    "| - | 25 |",
                    "|  | 10 | 4 | 5,000 | 1.2e5 → 7.1e5 → 100.9 (100.39) | yes | 96 % | 100 % | 0.0002 | 1.00 | 25 |"]
    # the default cells: those with the sweep's own DAgger seeds, outside the headline cells, ratios by value
    from experiments.blocks import sweep_dagger_cells

    for c in ("car/inf", "car/1", "car/0", "quadcopter/199", "car/10", "car/2"):
        (tmp_path / "compare" / c / "dagger" / "seed_0").mkdir(parents=True)
        (tmp_path / "compare" / c / "dagger" / "seed_0" / "rounds.json").write_text("[]")
    (tmp_path / "compare" / "quadcopter" / "inf" / "dagger" / "seed_0").mkdir(parents=True)   # no rounds.json
    assert sweep_dagger_cells(tmp_path) == (("car", "0"), ("car", "2"), ("car", "10"), ("car", "inf"),
                                            ("quadcopter", "0"))
    assert dagger_sweep_seeds(tmp_path).splitlines()[2:4] == rows


def test_the_learner_versus_planner_lines_name_every_plant_where_a_learner_is_below_a_mode(tmp_path):
    import json

    from experiments.blocks import learners_vs_planner

    def row(plant, contender, J, seeds=None, mean=None):   # mean: the pooled mean J, when not J (one seed collapsed)
        r = {"plant": plant, "contender": contender, "J_iqm": J, "return_mean": -(J if mean is None else mean),
             "success_rate": 0.5, "terminal_error_iqm": 0.05 if contender.startswith("bo-ddp") else 0.2,
             "terminal_error_mean": 0.2 if mean is None else 3.0}   # the collapsed seed's error owns the mean too
        return r | ({"training_seeds": seeds} if seeds else {})

    rows = [row("nominal", "bo-ddp-open_loop", 10), row("nominal", "bo-ddp-feedback", 10),
            row("nominal", "bo-ddp-mpc", 10), row("nominal", "ppo", 12, 3),
            row("noise", "bo-ddp-open_loop", 50), row("noise", "bo-ddp-feedback", 30), row("noise", "bo-ddp-mpc", 20),
            row("noise", "ppo", 40, 3, mean=4000), row("noise", "dagger", 19, 2)]
    d = tmp_path / "rl_robustness" / "trained" / "car-1"
    d.mkdir(parents=True)
    (d / "rl_robustness.json").write_text(json.dumps(rows))
    lines = learners_vs_planner(tmp_path, "car-1").splitlines()
    assert lines[0].startswith("- **noise**: ppo (3 seeds): J IQM 40 below the plan's open-loop 50; "
                               "success 50 %, terminal error IQM 0.2 (the MPC's 0.05);")
    assert "dagger (2 seeds): J IQM 19 below the plan's open-loop 50, feedback 30, mpc 20;" in lines[0]
    assert lines[1] == "- No learner's J IQM is below any BO-DDP mode's on: nominal."
    assert lines[2] == "- Below the MPC's J: dagger (noise)."


def test_the_seed_runs_table_reads_each_run_and_marks_the_unfinished(tmp_path):
    import json

    from experiments.blocks import dagger_seed_runs

    run = tmp_path / "a" / "seed_7"
    run.mkdir(parents=True)
    (run / "final_eval.json").write_text(json.dumps({"J_fixed": 1818.6, "terminal_error_random": [0.05, 0.3, 0.2, 0.09]}))
    (run / "rounds.json").write_text(json.dumps([{"round": r, "labels": 1000 * (r + 1), "J_fixed": j}
                                                 for r, j in enumerate([9e3, 5e3, 3e3, 2e3, 1700.0, 1818.6])]))
    # a sweep run: its eval.json (the sweep's format) instead of final_eval.json
    sweep = tmp_path / "c" / "seed_4"
    sweep.mkdir(parents=True)
    (sweep / "eval.json").write_text(json.dumps({"fixed_start": {"return_mean": -102.3},
                                                 "random_start": {"terminal_errors": [0.02, 0.05, 0.2]}}))
    (sweep / "rounds.json").write_text(json.dumps([{"round": r, "labels": 1000 * (r + 1), "J_fixed": j}
                                                   for r, j in enumerate([9e3, 300.0, 108.6, 104.1, 102.3])]))
    rows = dagger_seed_runs(tmp_path, (("one", "a/seed_7"), ("two", "b/seed_7"), ("three", "c/seed_4"))).splitlines()[2:]
    # 2 of 4 starts below 0.1; the tail (the last 20 % of 6000 labels: rounds 4-5) spreads 6.5 %: not flat;
    # the sweep run's tail (rounds 3-4 of 5000 labels: 104.1, 102.3) spreads 1.8 %: flat (round 2's 108.6 is out)
    assert rows == ["| one | 5 | 1818.6 | 50 % | 0.145 | no |", "| two | not finished | | | | |",
                    "| three | 4 | 102.3 | 67 % | 0.050 | yes |"]


def test_the_side_by_side_rounds_table_aligns_rounds_and_reads_each_runs_final_evaluation(tmp_path):
    import json

    from experiments.blocks import dagger_rounds_side_by_side

    def rounds(run, Js, converged):
        run.mkdir(parents=True)
        (run / "rounds.json").write_text(json.dumps([{"round": r, "J_fixed": j, "labels_converged": c,
                                                      "final_mse": 0.01 * (r + 1)}
                                                     for r, (j, c) in enumerate(zip(Js, converged))]))
    rounds(tmp_path / "sweep" / "seed_0", [254.91, 514.2, 179.44], [0.97, 0.84, 0.71])
    (tmp_path / "sweep" / "seed_0" / "eval.json").write_text(json.dumps(
        {"fixed_start": {"return_mean": -179.44}, "random_start": {"terminal_errors": [0.05, 0.2, 0.3, 0.01]}}))
    rounds(tmp_path / "study" / "seed_0", [25.95], [0.977])   # under way: no final evaluation yet
    rows = dagger_rounds_side_by_side(tmp_path, (("a", "sweep/seed_0"), ("b", "study/seed_0"))).splitlines()
    assert rows[0] == "| round | a: J, labels converged, fit MSE | b: J, labels converged, fit MSE |"
    assert rows[2:] == ["| 0 | 254.9, 97 %, 0.01 | 25.95, 98 %, 0.01 |", "| 1 | 514.2, 84 %, 0.02 |  |",
                        "| 2 | 179.4, 71 %, 0.03 |  |",
                        "| final policy: J from the paper's start, success over the random starts | J 179.4, "
                        "success 50 % of 4 | not finished |"]


def test_the_dagger_targets_line_checks_both_cells_and_names_a_seed_that_never_succeeds(tmp_path):
    import json
    import shutil

    from experiments.blocks import _dagger_targets

    rows = [{"system": "car", "ratio": 1.0, "contender": "dagger", "gap_to_bo_ddp": 0.005, "success_random": 1.0,
             "seeds": 10},
            {"system": "quadcopter", "ratio": 199.0, "contender": "dagger", "gap_to_bo_ddp": 0.001,
             "success_random": 0.84, "seeds": 3}]
    cell = tmp_path / "dagger" / "quadcopter-199"
    cell.mkdir(parents=True)
    (cell / "study.json").write_text(json.dumps({"success_per_seed": [0.9, 0.0, 0.82]}))
    (cell / "reference.json").write_text(json.dumps({"terminal_error_random": [0.08, 0.095]}))
    text = _dagger_targets(rows, tmp_path)
    assert "car at 1 (J within 2 %, success ≥ 98 %): **met** over 10 seeds" in text
    assert "**missed** over 3 seeds — J +0.10 %, success 84 %, 11 points short" in text
    assert "1 of the 3 seeds never succeeds, the others reach 82-90 %" in text and "0.080-0.095" in text
    assert "next: `--fit-tube`" in text
    # a cell whose seeds the sweep adopted from a variant's study (fit_tube) is judged by that study
    tube = tmp_path / "dagger" / "quadcopter-199-tube2"
    shutil.copytree(cell, tube)
    (tube / "study.json").write_text(json.dumps({"success_per_seed": [0.0, 0.96, 0.94]}))
    run = tmp_path / "compare" / "quadcopter" / "199" / "dagger" / "seed_0"
    run.mkdir(parents=True)
    (run / "eval.json").write_text(json.dumps({"train": {"adopted_from": "results/dagger/quadcopter-199-tube2/seed_0"}}))
    text = _dagger_targets(rows, tmp_path)
    assert "the others reach 94-96 %" in text and "every seed trained with fit_tube (this study: quadcopter-199-tube2)" in text
    # met by the point estimate with an interval reaching below the target: said; met outright: not
    rows[1] |= {"success_random": 0.956, "seeds": 10, "success_random_wilson95": [0.934, 0.971]}
    rows[0]["success_random_wilson95"] = [0.99, 1.0]
    text = _dagger_targets(rows, tmp_path)
    assert ("quadcopter at 199 (J within 10 %, success ≥ 95 %): **met** over 10 seeds — J +0.10 %, success 96 % "
            "[95 % interval 93.4-97.1 %: its lower end is below the target") in text
    assert "(every seed fit inside the expert's tube)" in text
    assert text.count("lower end") == 1 and "points short" not in text
    # a check on fresh starts (experiments/success_check.py) of the adopted study: its intervals and verdict
    check = tmp_path / "success_check" / "quadcopter-199-tube2"
    check.mkdir(parents=True)
    for wilson, boot, verdict in (([0.953, 0.97], [0.941, 0.98], "the seed-to-seed spread still reaches below"),
                                  ([0.951, 0.97], [0.952, 0.98], "both intervals clear the target"),
                                  ([0.94, 0.97], [0.93, 0.98], "both intervals reach below the target")):
        (check / "check.json").write_text(json.dumps({"episodes_per_seed": 200, "success_pooled": 0.962,
                                                      "success_wilson95": wilson, "success_seed_bootstrap95": boot}))
        text = _dagger_targets(rows, tmp_path)
        assert ("[95 % interval 93.4-97.1 %; on 200 fresh starts per seed 96.2 %, Wilson "
                f"{100 * wilson[0]:.1f}-97.0 %, over seeds {100 * boot[0]:.1f}-98.0 %: {verdict}") in text
        assert "lower end" not in text


def test_the_same_start_check_compares_round_0_of_the_seeds_in_both_studies(tmp_path):
    import json

    from experiments.blocks import dagger_same_start

    def study(name, seeds):
        for s, (J, mse) in seeds.items():
            d = tmp_path / "dagger" / name / f"seed_{s}"
            d.mkdir(parents=True)
            (d / "rounds.json").write_text(json.dumps([{"J_fixed": J, "final_mse": mse}, {"J_fixed": 1.0, "final_mse": 0}]))
            (d / "final_eval.json").write_text("{}")
    study("a", {0: (5.0, 1e-3), 1: (7.0, 2e-3), 10: (9.0, 1e-3), 3: (4.0, 1e-3), 4: (4.0, 1e-3)})
    study("b", {0: (5.0, 1e-3), 1: (7.5, 2e-3), 10: (9.0, 1.1e-3), 4: (4.0, 1e-3)})   # seed 3 only in a
    (tmp_path / "dagger" / "b" / "seed_4" / "final_eval.json").unlink()   # seed 4 still training in b
    text = dagger_same_start(tmp_path, "a", "b")
    rows = [line.split(" | ") for line in text.splitlines()[2:]]
    assert [(r[0].strip("| "), r[-1].strip("| ")) for r in rows] == [("0", "yes"), ("1", "no"), ("10", "no")]
    assert "No seed is in both" in dagger_same_start(tmp_path, "a", "none")
