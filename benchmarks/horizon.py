"""The paper's car and quadcopter at horizons N = 50 … 1600 with the time budget held at 10 s (issue 19).

    python benchmarks/horizon.py [--systems car quadcopter] [--horizons 50 100 200 400 800 1600] [--out results/horizon]

τ_max = 10 s / N, so N·τ_max stays the paper's 10 s; τ₀ = τ_max/2 and the trust region (τ_max/20 for the
car, τ_max/50 for the quadcopter) follow from τ_max in the task factories. Every ratio of the paper's
tables, solved with the solver's defaults (no per-case options: the quadcopter without the warm start
of eq. 10). Reports J, iterations (all cold starts together and the chosen start's), converged, and
the time per iteration and step. Writes horizon.json, horizon.md and horizon.png.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

RATIOS = {"car": [0.0, 0.33, 1.0, 3.0, math.inf], "quadcopter": [0.0, 9.0, 199.0, 999.0, math.inf]}
HORIZONS = [50, 100, 200, 400, 800, 1600]
BUDGET_S = 10.0
_FLOWS: dict = {}


def run(system: str, ratio: float, horizon: int) -> dict:
    from bo_ddp_gym import TaylorFlow
    from bo_ddp_gym.tasks import TASKS
    from planners.problem import Problem
    from planners.solver import solve

    task = TASKS[system](ratio, horizon=horizon, tau_max=BUDGET_S / horizon)
    if system not in _FLOWS:   # one flow per system for all its horizons and ratios
        _FLOWS[system] = TaylorFlow(task.model, order=4)
    plan = solve(Problem(task, _FLOWS[system]))
    chosen = min((s for s in plan.starts if s["converged"]), key=lambda s: s["J"], default=None) if plan.starts else None
    it_chosen = chosen["iterations"] if chosen else plan.iterations
    return {"system": system, "ratio": ratio, "horizon": horizon, "J": plan.cost, "iterations": plan.iterations,
            "iterations_chosen_start": it_chosen, "converged": plan.converged, "reason": plan.reason,
            "solve_time_s": plan.solve_time_s, "ms_per_iteration": 1e3 * plan.solve_time_s / max(plan.iterations, 1),
            "us_per_step_iteration": 1e6 * plan.solve_time_s / max(plan.iterations, 1) / horizon,
            "terminal_error": plan.terminal_error, "time": plan.time, "starts": plan.starts}




def table(rows: list[dict]) -> str:
    lines = [f"Time budget N·τ_max = {BUDGET_S:g} s; solver defaults. Each cell: J / iterations of all cold starts "
             "(of the start kept) / converged.", ""]
    horizons = sorted({r["horizon"] for r in rows})
    for system in dict.fromkeys(r["system"] for r in rows):
        lines += [f"**{system}**", "", "| w_t/w_e | " + " | ".join(f"N = {n}" for n in horizons) + " |",
                  "|---" * (len(horizons) + 1) + "|"]
        for ratio in dict.fromkeys(r["ratio"] for r in rows if r["system"] == system):
            cells = []
            for n in horizons:
                r = next((r for r in rows if r["system"] == system and r["ratio"] == ratio and r["horizon"] == n), None)
                cells.append("" if r is None else f"{r['J']:.5g} / {r['iterations']} ({r['iterations_chosen_start']}) / "
                             f"{'yes' if r['converged'] else '**no**'}")
            lines.append(f"| {ratio:g} | " + " | ".join(cells) + " |")
        per = [r["us_per_step_iteration"] for r in rows if r["system"] == system and r["horizon"] >= 400]
        if per:
            lines += ["", f"Cost per iteration at N ≥ 400: median {np.median(per):.3g} µs per step (linear in N).", ""]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> None:
    from planners.plotting import pyplot, save_figure

    plt = pyplot()
    systems = list(dict.fromkeys(r["system"] for r in rows))
    fig, axes = plt.subplots(2, len(systems), figsize=(5 * len(systems), 7), squeeze=False)
    for j, system in enumerate(systems):
        for ratio in dict.fromkeys(r["ratio"] for r in rows if r["system"] == system):
            rs = sorted((r for r in rows if r["system"] == system and r["ratio"] == ratio), key=lambda r: r["horizon"])
            N = [r["horizon"] for r in rs]
            line, = axes[0, j].plot(N, [r["iterations_chosen_start"] for r in rs], "o-", label=f"w_t/w_e = {ratio:g}")
            bad = [r for r in rs if not r["converged"]]
            axes[0, j].plot([r["horizon"] for r in bad], [r["iterations_chosen_start"] for r in bad], "x", color="k", ms=9)
            axes[1, j].plot(N, [r["J"] / rs[-1]["J"] for r in rs], "o-", color=line.get_color())
        axes[0, j].set_title(f"{system}: iterations of the start kept\n(x: not converged)", fontsize=10)
        axes[1, j].set_title(f"{system}: J / J(N = {max(r['horizon'] for r in rows)})", fontsize=10)
        axes[1, j].ticklabel_format(axis="y", useOffset=False)
        for ax in axes[:, j]:
            ax.set_xscale("log")
            ax.set_xlabel("horizon N (τ_max = 10 s / N)")
        axes[0, j].legend(fontsize=7)
    save_figure(fig, path)


def write(rows: list[dict], out: Path) -> None:
    """horizon.md and horizon.png (horizon.json is written as the rows come)."""
    (out / "horizon.md").write_text(table(rows))
    plot(rows, out / "horizon.png")


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", nargs="+", choices=list(RATIOS), default=list(RATIOS))
    parser.add_argument("--horizons", nargs="+", type=int, default=HORIZONS)
    parser.add_argument("--ratios", nargs="+", type=float, default=None, help="default: the paper's for each system")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "horizon")
    parser.add_argument("--replot", action="store_true", help="only redraw the table and figure from horizon.json")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        rows = json.loads((args.out / "horizon.json").read_text())
        write(rows, args.out)
        return rows
    rows = []
    for system in args.systems:
        for ratio in args.ratios or RATIOS[system]:
            for n in args.horizons:
                r = run(system, ratio, n)
                rows.append(r)
                print(f"{system:10s} {ratio:6g} N {n:5d}  J {r['J']:10.6g}  it {r['iterations']:5d} "
                      f"({r['iterations_chosen_start']:4d})  {r['solve_time_s']:7.2f} s  "
                      f"{'ok' if r['converged'] else 'NOT CONVERGED'}  ({r['reason'][:60]})", flush=True)
                (args.out / "horizon.json").write_text(json.dumps(rows, indent=1))
    write(rows, args.out)
    print(table(rows))
    return rows


if __name__ == "__main__":
    main()
