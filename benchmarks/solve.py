"""Acceptance of the solver on the paper's problems: BO-DDP vs its iLQR variant vs the NLP optimum.

Car: w_t/w_e ∈ {0, 0.33, 1, 3, ∞}, cold start (U₀ = 0, τ₀ = 50 ms, N = 100; the paper's initialization, one
start: not the solver's default multi-start over τ₀, benchmarks/zoo.py). Quadcopter:
{0, 9, 199, 999, ∞} with the warm start of eq. (10). The NLP (CasADi/IPOPT, `nlp` extra) solves exactly
the same discretized problem from two initial guesses (the default one and the BO-DDP plan) and keeps
the better. Times are medians of --reps solves (one thread). Because the w_e = 0 cases are chaotic in
the start, every case is also solved from --starts initial steps τ₀ spread over 40-60 ms (50 ms, the
paper's, included) and the median and worst gap over them are reported. Writes results/solve.json and .md.
Usage: python benchmarks/solve.py [--systems car quadcopter] [--reps 3] [--starts 5] [--max-iter 1000]
       [--reuse-nlp JSON]
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from planners.problem import car_problem, quadcopter_problem  # noqa: E402
from planners.solver import solve  # noqa: E402

RATIOS = {"car": [0.0, 0.33, 1.0, 3.0, math.inf], "quadcopter": [0.0, 9.0, 199.0, 999.0, math.inf]}
PAPER = {  # Tables II and III: (energy, time)
    "car": {0.0: (1.45, 9.88), 0.33: (1.80, 6.04), 1.0: (2.56, 4.78), 3.0: (4.50, 3.68), math.inf: (13.13, 3.07)},
    "quadcopter": {0.0: (106, 9.90), 9.0: (147, 9.70), 199.0: (402, 6.60), 999.0: (1381, 4.52), math.inf: (8310, 2.92)},
}


def start_spread(starts: int) -> list[float]:
    """τ₀ values for the robustness columns: `starts` points over 40-60 ms, always including 50 ms."""
    taus = set(np.round(np.linspace(0.04, 0.06, starts), 6)) if starts > 1 else set()
    return sorted(taus | {0.05})


def run_case(system: str, ratio: float, reps: int, max_iter: int, with_nlp: bool, nlp_wall: float = 60.0,
             reuse_nlp: dict | None = None, starts: int = 5) -> dict:
    problem = (car_problem if system == "car" else quadcopter_problem)(ratio)
    # the paper's initialization, one start (τ₀ given, so not the solver's cold multi-start over τ₀)
    kw = {"warm_start": system == "quadcopter", "max_iter": max_iter, "tau_starts": ()}
    if system == "car":
        kw["U0"] = np.zeros((problem.task.horizon, problem.task.m))
    runs = [solve(problem, **kw) for _ in range(reps)]
    best = runs[-1]
    ilqr = solve(problem, second_order=False, **kw)
    N = problem.task.horizon
    spread = {t0: (best if t0 == problem.task.tau_init else solve(problem, T0=np.full(N, t0), **kw))
              for t0 in start_spread(starts)}
    row = {"system": system, "ratio": ratio,
           "bo_ddp": {"J": best.cost, "energy": best.energy, "time": best.time, "iterations": best.iterations,
                      "solve_time_s": float(np.median([r.solve_time_s for r in runs])), "converged": best.converged,
                      "reason": best.reason, "terminal_error": best.terminal_error,
                      "kkt_residual": best.kkt_residual,
                      "zero_steps": int(np.sum(best.T == 0)),
                      "spread": {"tau0": list(spread), "J": [r.cost for r in spread.values()],
                                 "iterations": [r.iterations for r in spread.values()],
                                 "solve_time_s": [r.solve_time_s for r in spread.values()]}},
           "ilqr": {"J": ilqr.cost, "energy": ilqr.energy, "time": ilqr.time, "iterations": ilqr.iterations,
                    "solve_time_s": ilqr.solve_time_s, "converged": ilqr.converged},
           "paper": dict(zip(("energy", "time"), PAPER[system][ratio]))}
    if reuse_nlp is not None:  # the NLP optimum of this same problem from an earlier run
        row["nlp"] = dict(reuse_nlp, reused=True)
        _gaps(row, reuse_nlp["J"])
    elif with_nlp:
        from planners.nlp import solve_nlp

        tries = [solve_nlp(problem.task, order=problem.flow.order, max_wall_time=nlp_wall),
                 solve_nlp(problem.task, order=problem.flow.order, U0=best.U, T0=best.T, max_wall_time=nlp_wall)]
        nlp = min(tries, key=lambda t: t.cost if t.terminal_error < 0.5 else math.inf)
        row["nlp"] = {"J": nlp.cost, "energy": nlp.energy, "time": nlp.time, "iterations": nlp.iterations,
                      "solve_time_s": nlp.solve_time_s, "status": nlp.status,
                      "J_from_default_start": tries[0].cost, "J_from_bo_ddp": tries[1].cost}
        _gaps(row, nlp.cost)
    return row


def _gaps(row: dict, J_nlp: float) -> None:
    for key in ("bo_ddp", "ilqr"):
        row[key]["gap"] = row[key]["J"] / J_nlp - 1.0
    spread = row["bo_ddp"]["spread"]
    spread["gap"] = [J / J_nlp - 1.0 for J in spread["J"]]


def spread_cell(bo_ddp: dict) -> str:
    """"median / worst" gap over the τ₀ spread of a row's BO-DDP entry, "-" without at least two starts."""
    gaps = bo_ddp.get("spread", {}).get("gap")
    return f"{np.median(gaps):.1e} / {max(gaps):.1e}" if gaps and len(gaps) > 1 else "-"


def fmt_ratio(r: float) -> str:
    return "∞" if math.isinf(r) else f"{r:g}"


def markdown(rows: list[dict]) -> str:
    lines = []
    for system in ("car", "quadcopter"):
        sub = [r for r in rows if r["system"] == system]
        if not sub:
            continue
        lines += [f"**{system}**", "",
                  "| w_t/w_e | paper E / T | NLP J (E / T) | BO-DDP J | gap | it | time [s] | "
                  "gap over τ₀ 40-60 ms: median / worst | iLQR J | gap | it | time [s] |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sub:
            b, i, p, n = r["bo_ddp"], r["ilqr"], r["paper"], r.get("nlp")
            nlp = f"{n['J']:.5f} ({n['energy']:.4g} / {n['time']:.3f})" if n else "casadi not installed"
            gb = f"{b['gap']:.1e}" if n else "-"
            gi = f"{i['gap']:.1e}" if n else "-"
            conv = "" if b["converged"] else (" (polish cap)" if b["reason"].startswith("polish") else " (cap)")
            sp = spread_cell(b)
            sp += f" ({len(b['spread']['gap'])})" if sp != "-" else ""
            lines.append(f"| {fmt_ratio(r['ratio'])} | {p['energy']} / {p['time']} | {nlp} | {b['J']:.5f} | {gb} | "
                         f"{b['iterations']}{conv} | {b['solve_time_s']:.3f} | {sp} | {i['J']:.5f} | {gi} | "
                         f"{i['iterations']} | {i['solve_time_s']:.2f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", nargs="+", default=["car", "quadcopter"], choices=["car", "quadcopter"])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--starts", type=int, default=5, help="initial steps τ₀ over 40-60 ms for the spread columns")
    parser.add_argument("--max-iter", type=int, default=1000)
    parser.add_argument("--no-nlp", action="store_true")
    parser.add_argument("--nlp-wall", type=float, default=60.0, help="IPOPT wall-time limit per solve [s]")
    parser.add_argument("--reuse-nlp", type=Path, metavar="SOLVE_JSON",
                        help="take the NLP optima from an earlier run's solve.json instead of re-solving")
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    reused = {}
    if args.reuse_nlp is not None:
        reused = {(r["system"], r["ratio"]): r["nlp"] for r in json.loads(args.reuse_nlp.read_text()) if "nlp" in r}
    from planners.nlp import available

    with_nlp = available() and not args.no_nlp
    solve(car_problem(1.0), max_iter=2)  # load the compiled kernels before timing
    rows = []
    for system in args.systems:
        for ratio in RATIOS[system]:
            row = run_case(system, ratio, args.reps, args.max_iter, with_nlp, args.nlp_wall,
                           reuse_nlp=reused.get((system, ratio)), starts=args.starts)
            rows.append(row)
            b = row["bo_ddp"]
            gap = f" gap {b['gap']:+.1e}" if "gap" in b else ""
            print(f"{system:10s} {fmt_ratio(ratio):>5s}  BO-DDP J {b['J']:.6g}{gap}  {b['iterations']} it  "
                  f"{b['solve_time_s']:.3f} s   iLQR J {row['ilqr']['J']:.6g}" +
                  (f"   NLP J {row['nlp']['J']:.6g}" if "nlp" in row else ""), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "solve.json").write_text(json.dumps(rows, indent=2, default=float))
    (args.out / "solve.md").write_text(markdown(rows))
    print()
    print(markdown(rows))
    return rows


if __name__ == "__main__":
    main()
