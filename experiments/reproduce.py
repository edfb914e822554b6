"""`bo-ddp reproduce {table1,table2,table3,fig2,fig3,fig4,pareto,beyond,all} [--quick] [--out results/]`

Every number and picture of the paper from this implementation, plus the points past it. Each target
writes <target>.json (every number), <target>.md (a table) and PNGs into --out. --quick runs a reduced
version (fewer repetitions, shorter horizons, no quadcopter NLP) that the test suite runs end to end.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from experiments import beyond_paper, paper_figures

TARGETS = ("table1", "table2", "table3", "fig2", "fig3", "fig4", "pareto", "beyond")


def _has_casadi() -> bool:
    from planners.nlp import available

    return available()


def _fmt(r: float) -> str:
    return "∞" if math.isinf(r) else f"{r:g}"


def table_md(rows: list[dict], system: str) -> str:
    """The paper's Table II/III layout: one column per ratio; paper, BO-DDP and NLP rows."""
    from benchmarks.solve import spread_cell

    head = "| | " + " | ".join(f"w_t/w_e = {_fmt(r['ratio'])}" for r in rows) + " |"
    lines = [head, "|---" * (len(rows) + 1) + "|"]

    def line(label, fn):
        lines.append(f"| {label} | " + " | ".join(fn(r) for r in rows) + " |")

    line("energy, paper", lambda r: f"{r['paper']['energy']:g}")
    line("energy, BO-DDP", lambda r: f"{r['bo_ddp']['energy']:.4g}")
    line("energy, NLP", lambda r: f"{r['nlp']['energy']:.4g}" if "nlp" in r else "not run")
    line("time [s], paper", lambda r: f"{r['paper']['time']:g}")
    line("time [s], BO-DDP", lambda r: f"{r['bo_ddp']['time']:.3f}")
    line("time [s], NLP", lambda r: f"{r['nlp']['time']:.3f}" if "nlp" in r else "not run")
    line("J, BO-DDP", lambda r: f"{r['bo_ddp']['J']:.6g}")
    line("J, NLP", lambda r: f"{r['nlp']['J']:.6g}" if "nlp" in r else "not run")
    line("gap BO-DDP/NLP − 1", lambda r: f"{r['bo_ddp']['gap']:+.1e}" if "gap" in r["bo_ddp"] else "-")
    line("gap over τ₀ 40-60 ms: median / worst", lambda r: spread_cell(r["bo_ddp"]))
    line("J, iLQR variant", lambda r: f"{r['ilqr']['J']:.6g}")
    line("iterations BO-DDP / iLQR", lambda r: f"{r['bo_ddp']['iterations']} / {r['ilqr']['iterations']}")
    line("solve time [s] BO-DDP", lambda r: f"{r['bo_ddp']['solve_time_s']:.3f}")
    return f"**{system}**\n\n" + "\n".join(lines) + "\n"


def _table(system: str, out: Path, quick: bool) -> dict:
    from benchmarks import solve as solve_bench
    from planners.problem import car_problem
    from planners.solver import solve

    solve(car_problem(1.0), max_iter=2)  # load the compiled kernels before anything is timed
    rows = []
    for ratio in solve_bench.RATIOS[system]:
        with_nlp = _has_casadi() and (system == "car" or not quick)
        rows.append(solve_bench.run_case(system, ratio, reps=1 if quick else 3, max_iter=200 if quick else 1000,
                                         with_nlp=with_nlp, nlp_wall=20 if quick else 90,
                                         starts=1 if quick else 5))
    (out / f"{'table2' if system == 'car' else 'table3'}.md").write_text(table_md(rows, system))
    return {"rows": rows}


def run_target(target: str, out: Path, quick: bool) -> dict:
    if target == "table1":
        from benchmarks import derivatives

        args = ["--reps", "3" if quick else "31", "--min-reps", "2" if quick else "10", "--out", str(out)]
        args += ["--skip-build"] if quick else []
        return derivatives.main(args)
    if target == "table2":
        return _table("car", out, quick)
    if target == "table3":
        return _table("quadcopter", out, quick)
    if target == "fig2":
        return paper_figures.fig2(out, sequences=10 if quick else 40)
    if target == "fig3":
        return paper_figures.fig3(out, max_iter=200 if quick else 1000)
    if target == "fig4":
        return paper_figures.fig4(out, max_iter=100 if quick else 1000)
    if target == "pareto":
        return beyond_paper.pareto(out, points=3 if quick else 9, with_nlp=_has_casadi(),
                                   horizon=40 if quick else None, max_iter=200 if quick else 1000,
                                   nlp_systems=("car",) if quick else ("car", "quadcopter"))
    if target == "beyond":
        fixed = beyond_paper.fixed_rate(out, ratios=(1.0,) if quick else (0.0, 1.0, 3.0))
        warm = beyond_paper.warm_horizon(out)
        md = ["| w_t/w_e | plan J | uneven plan on exact plant | fixed 50 Hz + feedback J | terminal error uneven → fixed |",
              "|---|---|---|---|---|"]
        md += [f"| {_fmt(r['ratio'])} | {r['plan_J']:.5g} | {r['uneven_exact_J']:.5g} | {r['fixed_rate_J']:.5g} "
               f"({100 * (r['fixed_rate_J'] / r['plan_J'] - 1):+.1f}%) | {r['uneven_terminal_error']:.2g} → "
               f"{r['fixed_rate_terminal_error']:.2g} |" for r in fixed]
        md += ["", "| w_t/w_e | cold: it, s | coarse N/2 → N: it on N, total s | from neighbour ratio: it, s |",
               "|---|---|---|---|"]
        md += [f"| {_fmt(r['ratio'])} | {r['cold_iterations']}, {r['cold_s']:.3f} | {r['coarse_warm_iterations']}, "
               f"{r['coarse_total_s']:.3f} | {r['neighbour_warm_iterations']}, {r['neighbour_s']:.3f} |" for r in warm]
        (out / "beyond.md").write_text("\n".join(md) + "\n")
        return {"fixed_rate": fixed, "warm_horizon": warm}
    raise ValueError(f"unknown target {target!r}; known: {TARGETS + ('all',)}")


def main(targets: list[str], out: Path, quick: bool) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    todo = list(TARGETS) if "all" in targets else targets
    results = {}
    for i, target in enumerate(todo, 1):
        t0 = time.perf_counter()
        print(f"[{i}/{len(todo)}] {target} ...", flush=True)
        results[target] = run_target(target, out, quick)
        (out / f"{target}.json").write_text(json.dumps(results[target], indent=2, default=float))
        print(f"[{i}/{len(todo)}] {target} done in {time.perf_counter() - t0:.1f} s", flush=True)
    return results
