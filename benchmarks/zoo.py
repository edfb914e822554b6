"""The solver on systems it was not tuned on, from its defaults, against IPOPT (issue 19).

    python benchmarks/zoo.py [--systems pendulum acrobot ...] [--ratios 0.33 1 3 inf] [--out results/zoo]
                             [--nlp-wall 120] [--refresh-nlp]

Every case is system × w_t/w_e × start/target pair, solved by `solve(Problem(task, flow))` with nothing
but the task (no per-case options, U₀ and τ₀ the solver's defaults). The reference is the best IPOPT
optimum of `planners.nlp.solve_nlp` on exactly the same discretized problem from three initial guesses:
the solver's default guess (u_ref clipped into the box, τ_init), a guess off the symmetric point (u 10 % of
the box's half-width above its centre, τ_init), and BO-DDP's own plan. The first two do not depend on the
solver and are cached in `nlp/*.json` (delete or pass --refresh-nlp to redo them); the third is redone
whenever the plan changes. Rows of systems not run keep their earlier results (--systems runs a part).
Writes zoo.json, zoo.md (one table: system × ratio × case with BO-DDP J,
gap to IPOPT, iterations, time, converged) and gaps.png.

Systems: benchmarks/systems/*.py (pendulum, acrobot, double integrator, unicycle, planar quadrotor, two-link
arm) and the package's cart-pole and quadcopter with drag. The tasks are `make_task`'s defaults (N = 100,
τ_max = 0.1 s, w_f = 5000; the acrobot N = 400, τ_max = 25 ms, TASK_FIELDS), the quadcopter's
`quadcopter_task` (the paper's).
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

RATIOS = [0.33, 1.0, 3.0, math.inf]
PI = math.pi
# system: (model spec, model parameters, {case: (x_start, x_target)}); None = the model's default
SYSTEMS = {
    "pendulum": ("benchmarks.systems.pendulum:Pendulum", {}, {"A": None, "B": ([-PI / 4, 0.0], [PI, 0.0])}),
    "acrobot": ("benchmarks.systems.acrobot:Acrobot", {}, {"A": None, "B": ([0.3, 0.0, 0.0, 0.0], [PI, 0.0, 0.0, 0.0])}),
    "cartpole": ("cartpole", {}, {"A": None, "B": ([1.0, PI, 0.0, 0.0], [0.0] * 4)}),
    "double_integrator": ("benchmarks.systems.double_integrator:DoubleIntegrator", {},
                          {"A": None, "B": ([2.0, 1.0], [0.0, 0.0])}),
    "unicycle": ("benchmarks.systems.unicycle:Unicycle", {}, {"A": None, "B": ([0.0] * 3, [2.0, 1.0, PI / 2])}),
    "planar_quadrotor": ("benchmarks.systems.planar_quadrotor:PlanarQuadrotor", {},
                         {"A": None, "B": ([0.0] * 6, [-1.0, 2.0, 0.0, 0.0, 0.0, 0.0])}),
    "two_link_arm": ("benchmarks.systems.two_link_arm:TwoLinkArm", {},
                     {"A": None, "B": ([-0.5, 1.0, 0.0, 0.0], [1.0, 2.0, 0.0, 0.0])}),
    "quadcopter_drag": ("quadcopter", {"drag": (0.25, 0.25, 0.25)},
                        {"A": None, "B": ([0.0] * 12, [-1.0, 2.0, 1.0] + [0.0] * 9)}),
}


# task fields other than make_task's defaults, per system: the acrobot's swing-up is too fast for 0.1 s Taylor
# steps (its plans at N = 100 end ~0.8 from where the flow takes them), so it keeps the 10 s budget on 400 steps
TASK_FIELDS = {"acrobot": {"horizon": 400, "tau_max": 0.025}}


def make_case(system: str, ratio: float, case: str, **overrides):
    """The task of one case (bo_ddp_gym.tasks.Task); `overrides` replace its task fields (horizon, tau_max …)."""
    from bo_ddp_gym.models import make_model
    from bo_ddp_gym.tasks import make_task, quadcopter_task

    spec, params, cases = SYSTEMS[system]
    model = make_model(spec, **params)
    pair = cases[case]
    fields = dict(TASK_FIELDS.get(system, {}))
    if pair is not None:
        fields.update(x_start=pair[0], x_target=pair[1])
    fields.update(overrides)
    if system == "quadcopter_drag":
        return quadcopter_task(ratio, model=model, **fields)
    return make_task(model, w_t_over_w_e=ratio, **fields)


def _key(system: str, ratio: float, case: str) -> str:
    return f"{system}-{'inf' if math.isinf(ratio) else f'{ratio:g}'}-{case}"


def _nlp_record(r, problem) -> dict:
    from planners.optimality import integration_error

    return {"J": r.cost, "terminal_error": r.terminal_error, "time": r.time, "status": r.status,
            "iterations": r.iterations, "solve_time_s": r.solve_time_s,
            "integration_error": integration_error(problem, r.U, r.T)}


def _guess(task, name: str, plan):
    """(U0, T0) of an IPOPT initial guess by name (module docstring)."""
    if name == "default":
        return None, None
    if name == "offset":
        centre, half = 0.5 * (task.u_lower + task.u_upper), 0.5 * (task.u_upper - task.u_lower)
        return np.tile(centre + 0.1 * half, (task.horizon, 1)), None
    return plan.U, plan.T


GUESSES = ("default", "offset", "from_plan")


def nlp_reference(task, key: str, plan, cache_dir: Path, wall: float, refresh: bool,
                  guesses: tuple = GUESSES) -> dict:
    """IPOPT from the three guesses of the module docstring; the solver-independent two cached on disk.
    Each record carries the integration error of IPOPT's plan (planners.optimality.integration_error)."""
    from planners.nlp import solve_nlp

    cache_dir.mkdir(parents=True, exist_ok=True)
    path = cache_dir / f"{key}.json"
    cached = json.loads(path.read_text()) if path.exists() and not refresh else {}
    digest = hashlib.sha256(np.r_[plan.U.ravel(), plan.T].tobytes()).hexdigest()[:16]
    for name in guesses:
        stale = name == "from_plan" and cached.get(name, {}).get("plan") != digest
        if name not in cached or stale:
            U0, T0 = _guess(task, name, plan)
            cached[name] = _nlp_record(solve_nlp(task, U0=U0, T0=T0, max_wall_time=wall), plan.problem)
            if name == "from_plan":
                cached[name]["plan"] = digest
    best = best_nlp(cached)[0]
    if "integration_error" not in cached[best]:   # a record from before the check existed: redo that solve
        U0, T0 = _guess(task, best, plan)
        cached[best] = dict(_nlp_record(solve_nlp(task, U0=U0, T0=T0, max_wall_time=wall), plan.problem),
                            **({"plan": digest} if best == "from_plan" else {}))
    path.write_text(json.dumps(cached, indent=1))
    return cached


def best_nlp(ref: dict, tol: float = 0.05) -> tuple[str, dict]:
    """The lowest-J IPOPT result that reached the target (terminal error < tol); all of them if none did
    (a NaN J, IPOPT diverged or out of time, counts as +∞)."""
    def J(k: str) -> float:
        return ref[k]["J"] if math.isfinite(ref[k]["J"]) else math.inf

    usable = {k: v for k, v in ref.items() if v["terminal_error"] < tol} or ref
    name = min(usable, key=J)
    return name, usable[name]


def run_case(system: str, ratio: float, case: str, cache_dir: Path, wall: float, refresh: bool,
             guesses: tuple = GUESSES) -> dict:
    from bo_ddp_gym import TaylorFlow
    from planners.problem import Problem
    from planners.solver import solve

    task = make_case(system, ratio, case)
    problem = Problem(task, TaylorFlow(task.model, order=4))
    plan = solve(problem)
    ref = nlp_reference(task, _key(system, ratio, case), plan, cache_dir, wall, refresh, guesses)
    which, best = best_nlp(ref)
    row = {"system": system, "ratio": ratio, "case": case, "x_start": task.x_start.tolist(),
           "x_target": task.x_target.tolist(),
           "bo_ddp": {"J": plan.cost, "iterations": plan.iterations, "solve_time_s": plan.solve_time_s,
                      "converged": plan.converged, "reason": plan.reason, "terminal_error": plan.terminal_error,
                      "time": plan.time, "integration_error": plan.integration_error,
                      "starts": plan.starts},
           "nlp": {"J": best["J"], "guess": which, "all": {k: v["J"] for k, v in ref.items()},
                   "terminal_error": best["terminal_error"], "integration_error": best["integration_error"],
                   "status": best["status"]},
           "gap": plan.cost / best["J"] - 1 if math.isfinite(best["J"]) else math.nan}   # NaN: no IPOPT optimum
    if system == "double_integrator" and math.isinf(ratio):
        row["bang_bang_time"] = task.model.minimum_time(task.x_start - task.x_target)
    return row


def meets_target(ratio: float, gap: float, converged: bool) -> bool:
    """Issue 19's target for one case: converged, and within 0.1 % of IPOPT (0.5 % at ∞) or below it
    (a NaN gap, no IPOPT optimum, does not meet it)."""
    return bool(converged and gap <= (0.005 if math.isinf(ratio) else 0.001))


def targets_met(row: dict) -> bool:
    """meets_target for a zoo row."""
    return meets_target(row["ratio"], row["gap"], row["bo_ddp"]["converged"])


def inaccurate(rec: dict) -> bool:
    """The plan's Taylor steps are far from the flow (integration error > max(10 × terminal error, 1e-3))."""
    ie = rec.get("integration_error")
    return ie is not None and ie > max(10 * rec["terminal_error"], 1e-3)


def per_start_iterations(row: dict) -> float:
    """The mean iterations of one cold start (all of them when the solve had one)."""
    b = row["bo_ddp"]
    return b["iterations"] / max(len(b.get("starts") or []), 1)


def summarize(rows: list[dict]) -> dict:
    finite = [r for r in rows if not math.isinf(r["ratio"])]
    return {"cases": len(rows), "met": sum(targets_met(r) for r in rows),
            "converged": sum(r["bo_ddp"]["converged"] for r in rows),
            "median_iterations_finite": float(np.median([r["bo_ddp"]["iterations"] for r in finite])) if finite else None,
            "median_iterations_per_start_finite": float(np.median([per_start_iterations(r) for r in finite])) if finite else None,
            "worst_gap": float(np.nanmax([r["gap"] for r in rows])), "below_ipopt": sum(r["gap"] < 0 for r in rows),
            "no_ipopt_optimum": [f"{r['system']} {r['ratio']:g} {r['case']}" for r in rows if not math.isfinite(r["gap"])],
            "nlp_optimum_inaccurate": [f"{r['system']} {r['ratio']:g} {r['case']}" for r in rows if inaccurate(r["nlp"])],
            "bo_ddp_inaccurate": [f"{r['system']} {r['ratio']:g} {r['case']}" for r in rows if inaccurate(r["bo_ddp"])],
            "ipopt_unsolved": [f"{r['system']} {r['ratio']:g} {r['case']}" for r in rows
                               if r["nlp"].get("status") not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")]}


def table(rows: list[dict]) -> str:
    s = summarize(rows)
    its = ("no finite ratio run" if s["median_iterations_finite"] is None else
           f"median iterations at finite ratios {s['median_iterations_finite']:g} for the whole solve (target ≤ 200), "
           f"{s['median_iterations_per_start_finite']:.0f} per cold start")
    lines = [f"{s['met']} of {s['cases']} cases meet the target (converged, within 0.1 % of the best IPOPT optimum or "
             f"below it at finite w_t/w_e, 0.5 % at ∞); {s['converged']} converged, {s['below_ipopt']} below IPOPT; "
             f"{its}; worst gap {100 * s['worst_gap']:+.2f} %. "
             f"Integration error (end state against the plan with every step split in 16): marked † where it exceeds "
             f"max(10 × the terminal error, 1e-3), i.e. the discretized optimum is not the physical one. \"unsolved\": IPOPT "
             f"stopped without success (wall time or iteration limit) at its best guess.", "",
             "| system | w_t/w_e | case | BO-DDP J | IPOPT J (guess) | gap | iterations (per start) | time (s) | converged "
             "| integration error BO-DDP / IPOPT |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b, nl = r["bo_ddp"], r["nlp"]
        mark = "" if targets_met(r) else " ✗"
        ie = (f"{b['integration_error']:.1g}{' †' if inaccurate(b) else ''} / "
              f"{nl['integration_error']:.1g}{' †' if inaccurate(nl) else ''}")
        unsolved = "" if nl.get("status") in ("Solve_Succeeded", "Solved_To_Acceptable_Level", None) else ", unsolved"
        lines.append(f"| {r['system']} | {r['ratio']:g} | {r['case']} | {b['J']:.6g} | {nl['J']:.6g} "
                     f"({nl['guess']}{unsolved}) | {100 * r['gap']:+.3f} %{mark} | {b['iterations']} ({per_start_iterations(r):.0f}) | "
                     f"{b['solve_time_s']:.3g} | {'yes' if b['converged'] else 'no'} | {ie} |")
    di = [r for r in rows if "bang_bang_time" in r]
    if di:
        lines += ["", "Double integrator at ∞ against the closed-form bang-bang minimum time: " + "; ".join(
            f"case {r['case']}: BO-DDP time {r['bo_ddp']['time']:.4f} s, Pontryagin {r['bang_bang_time']:.4f} s"
            for r in di)]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> None:
    from planners.plotting import pyplot, save_figure

    plt = pyplot()
    systems = list(dict.fromkeys(r["system"] for r in rows))
    fig, ax = plt.subplots(figsize=(10, 4))
    for i, system in enumerate(systems):
        for r in (r for r in rows if r["system"] == system):
            x = i + {0.33: -0.3, 1.0: -0.1, 3.0: 0.1}.get(r["ratio"], 0.3) + (0.04 if r["case"] == "B" else -0.04)
            ax.plot(x, max(r["gap"], 1e-7), "o" if r["bo_ddp"]["converged"] else "x",
                    color={0.33: "tab:blue", 1.0: "tab:green", 3.0: "tab:orange"}.get(r["ratio"], "tab:red"), ms=5)
    for ratio, color in ((0.33, "tab:blue"), (1.0, "tab:green"), (3.0, "tab:orange"), (math.inf, "tab:red")):
        ax.plot([], [], "o", color=color, label=f"w_t/w_e = {ratio:g}")
    ax.plot([], [], "x", color="k", label="not converged")
    ax.axhline(1e-3, color="k", ls="--", lw=1, label="0.1 % target")
    ax.axhline(5e-3, color="k", ls=":", lw=1, label="0.5 % target (∞)")
    ax.set_yscale("log")
    ax.set_xticks(range(len(systems)), systems, rotation=20, fontsize=8)
    ax.set_ylabel("J / J_IPOPT − 1 (≤ 1e-7 drawn at 1e-7)")
    ax.set_title("BO-DDP from its defaults on the zoo: gap to the best IPOPT optimum per case (A left, B right)")
    ax.legend(fontsize=7, ncol=3)
    save_figure(fig, path)


def write(result: dict, out: Path) -> None:
    """zoo.json, zoo.md and gaps.png of a result {"rows", "summary", ...}."""
    (out / "zoo.json").write_text(json.dumps(result, indent=1))
    (out / "zoo.md").write_text(table(result["rows"]))
    plot(result["rows"], out / "gaps.png")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", nargs="+", choices=list(SYSTEMS), default=list(SYSTEMS))
    parser.add_argument("--ratios", nargs="+", type=float, default=RATIOS)
    parser.add_argument("--cases", nargs="+", default=["A", "B"])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "zoo")
    parser.add_argument("--nlp-wall", type=float, default=120.0, help="IPOPT wall-clock limit per guess (s)")
    parser.add_argument("--refresh-nlp", action="store_true", help="redo the cached IPOPT solves")
    parser.add_argument("--nlp-guesses", nargs="+", choices=GUESSES, default=list(GUESSES),
                        help="IPOPT initial guesses to run (the rest are used if cached)")
    parser.add_argument("--resummarize", action="store_true",
                        help="only rebuild the summary, table and figure from zoo.json and the IPOPT cache")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.resummarize:
        result = json.loads((args.out / "zoo.json").read_text())
        for r in result["rows"]:
            cached = json.loads((args.out / "nlp" / f"{_key(r['system'], r['ratio'], r['case'])}.json").read_text())
            r["nlp"]["status"] = cached[r["nlp"]["guess"]]["status"]
        result["summary"] = summarize(result["rows"])
        write(result, args.out)
        return result
    rows, t0 = [], time.perf_counter()
    for system in args.systems:
        for ratio in args.ratios:
            for case in args.cases:
                row = run_case(system, ratio, case, args.out / "nlp", args.nlp_wall, args.refresh_nlp,
                               tuple(args.nlp_guesses))
                rows.append(row)
                b = row["bo_ddp"]
                print(f"{_key(system, ratio, case):28s} J {b['J']:11.6g}  IPOPT {row['nlp']['J']:11.6g}  gap "
                      f"{100 * row['gap']:+8.3f} %  it {b['iterations']:5d}  {b['solve_time_s']:6.2f} s  "
                      f"{'ok' if targets_met(row) else 'MISS'}  ({b['reason'][:70]})", flush=True)
    previous = args.out / "zoo.json"
    if previous.exists():   # keep the rows of the systems not run now (the table is the union), in SYSTEMS order
        kept = [r for r in json.loads(previous.read_text())["rows"] if r["system"] not in args.systems]
        rows = sorted(kept + rows, key=lambda r: list(SYSTEMS).index(r["system"]) if r["system"] in SYSTEMS else 99)
    result = {"rows": rows, "summary": summarize(rows), "wall_s": time.perf_counter() - t0}
    write(result, args.out)
    print(table(rows))
    return result


if __name__ == "__main__":
    main()
