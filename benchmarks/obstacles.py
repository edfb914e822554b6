"""BO-DDP around obstacles against IPOPT under the same constraints (issue 15).

    python benchmarks/obstacles.py [--reps 3] [--out results/obstacles] [--quick]

Cases: the car with two circles on its unconstrained w_t/w_e = 1 path (at its states 33 and 66) at
w_t/w_e ∈ {1, 3}, the quadcopter with one sphere on its unconstrained w_t/w_e = 199 path (at its state 50)
at 199, and at w_t/w_e = ∞ each with one obstacle on its unconstrained minimum-time path (which misses the
others). BO-DDP runs from its default initialization (planners.constrained.solve_constrained, the
augmented Lagrangian, with the solver's defaults, no per-case options), beside it the alternative the issue
asked to measure it against (planners.constrained.solve_state_barrier: a log-barrier on the clearances,
from the plan that does not move); the reference is the best of three IPOPT solves of the same
constrained NLP (planners.nlp.solve_nlp: from its default guess, and warm from each BO-DDP plan, which
gives IPOPT's optimum in that plan's homotopy class), counted only if it converged and respects the
obstacles to 1e-6. Reported: J, the gap to IPOPT (and, where a plan passes the car's circles on other
sides than IPOPT's best, the gap to IPOPT's optimum in its own class), the largest violation
r² − ‖p − center‖² over the step states, outer and inner iterations, and the median time of --reps
solves; beside them the unconstrained plan. Targets (issue 15): car at 1
and 3 within 0.5 % of IPOPT in ≤ 0.5 s, quadcopter at 199 within 0.5 % in ≤ 2 s, ∞ within 1 %, every step
state feasible to 1e-6. Also the car's energy-time front over the paper's ratios with and without the
obstacles. Writes obstacles.json, obstacles.md, obstacles.png (the plans) and front.png.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bo_ddp_gym.tasks import CAR_OBSTACLES as _CAR, QUADCOPTER_OBSTACLES as _QUAD  # noqa: E402

CAR_OBSTACLES, QUAD_OBSTACLES = list(_CAR), list(_QUAD)   # the envs' default layouts (on the unconstrained paths)
# The minimum-time plans (w_t/w_e = ∞) take other paths, which those miss: there the obstacle sits on the
# unconstrained ∞ plan instead (its state 33 for the car, 50 for the quadcopter)
CAR_OBSTACLES_INF = [(0.844, 1.631, 0.2)]
QUAD_OBSTACLES_INF = [(0.057, 0.771, 1.101, 0.3)]
CASES = [("car", 1.0), ("car", 3.0), ("car", math.inf), ("quadcopter", 199.0), ("quadcopter", math.inf)]
TARGETS = {("car", False): (0.005, 0.5), ("quadcopter", False): (0.005, 2.0), ("car", True): (0.01, math.inf),
           ("quadcopter", True): (0.01, math.inf)}   # (gap, seconds) by (system, ratio is ∞)
FEASIBILITY = 1e-6
FRONT_RATIOS = [0.0, 0.33, 1.0, 3.0, math.inf]


def problem(system: str, ratio: float, obstacles: bool = True):
    from planners.problem import car_problem, quadcopter_problem

    make = car_problem if system == "car" else quadcopter_problem
    return make(ratio, obstacles=layout(system, ratio) if obstacles else ())


def layout(system: str, ratio: float) -> list:
    """The obstacles of a case (module docstring)."""
    if system == "car":
        return CAR_OBSTACLES_INF if math.isinf(ratio) else CAR_OBSTACLES
    return QUAD_OBSTACLES_INF if math.isinf(ratio) else QUAD_OBSTACLES


def run_case(system: str, ratio: float, reps: int, with_nlp: bool, nlp_wall: float) -> dict:
    from planners.constrained import solve_constrained, solve_state_barrier
    from planners.solver import solve

    p, free_p = problem(system, ratio), problem(system, ratio, obstacles=False)
    free = solve(free_p)
    plans = {}
    for key, method in (("bo_ddp", solve_constrained), ("barrier", solve_state_barrier)):
        times, plan = [], None
        for _ in range(reps):
            t0 = time.perf_counter()
            plan = method(p)
            times.append(time.perf_counter() - t0)
        plans[key] = plan
        plans[key + "_time"] = float(np.median(times))
    row = {"system": system, "ratio": ratio,
           "free": {"J": free.cost, "min_clearance": float(p.task.clearances(free.X[1:]).min()), "X": free.X.tolist()}}
    for key in ("bo_ddp", "barrier"):
        plan = plans[key]
        row[key] = {"J": plan.cost, "violation": plan.violation, "converged": plan.converged, "outer": len(plan.outer),
                    "iterations": plan.iterations, "time_s": plans[key + "_time"], "energy": plan.energy,
                    "time": plan.time, "reason": plan.reason, "X": plan.X.tolist(),
                    "sides": sides(p.task, plan.X)}
    if with_nlp:
        from planners.nlp import solve_nlp

        al, bar = plans["bo_ddp"], plans["barrier"]
        runs = {"default": solve_nlp(p.task, max_wall_time=nlp_wall),   # warm: IPOPT stays next to the guess
                "from BO-DDP": solve_nlp(p.task, U0=al.U, T0=al.T, max_wall_time=nlp_wall, warm=True),
                "from the barrier plan": solve_nlp(p.task, U0=bar.U, T0=bar.T, max_wall_time=nlp_wall, warm=True)}
        ok = {k: r for k, r in runs.items() if r.success and p.task.clearances(r.X[1:]).min() >= -FEASIBILITY}
        row["nlp_runs"] = {k: {"J": r.cost, "success": r.success, "status": r.status, "time_s": r.solve_time_s,
                               "min_clearance": float(p.task.clearances(r.X[1:]).min()), "sides": sides(p.task, r.X)}
                           for k, r in runs.items()}
        if ok:
            key = min(ok, key=lambda k: ok[k].cost)
            best = ok[key]
            row["nlp"] = {"J": best.cost, "guess": key, "X": best.X.tolist(), "sides": sides(p.task, best.X)}
            for name, guess in (("bo_ddp", "from BO-DDP"), ("barrier", "from the barrier plan")):
                row[name]["gap"] = row[name]["J"] / best.cost - 1
                if guess in ok:   # IPOPT's optimum in the plan's own homotopy class (started next to it)
                    row[name]["class_gap"] = row[name]["J"] / ok[guess].cost - 1
                    row[name]["same_class_as_best"] = row[name]["sides"] == row["nlp"]["sides"]
    return row


def sides(task, X) -> list:
    """Which side of each obstacle a path passes: the sign pattern of its closest approach relative to the
    segment start → target (+1 left of it, −1 right), per obstacle: a label of the homotopy class."""
    X = np.asarray(X)
    out = []
    for ob in task.obstacles:
        if len(ob.indices) != 2:   # around a ball in 3-D every way is homotopic to every other: no classes
            continue
        idx = list(ob.indices)
        k = int(np.argmin(np.linalg.norm(X[:, idx] - np.asarray(ob.center)[:2], axis=1)))
        a, b = task.x_start[idx], task.x_target[idx]
        d, r = b - a, X[k, idx] - np.asarray(ob.center)[:2]
        out.append(int(np.sign(d[0] * r[1] - d[1] * r[0])))
    return out


def meets(row: dict) -> bool:
    """The issue's target for the default solver: within the gap of IPOPT's best optimum, or, where it lands in
    another homotopy class than that optimum, of IPOPT's optimum in its own class (the docs show both)."""
    gap_target, time_target = TARGETS[(row["system"], math.isinf(row["ratio"]))]
    b = row["bo_ddp"]
    gap = b.get("gap") if b.get("same_class_as_best", True) else b.get("class_gap")
    return (gap is not None and gap <= gap_target and b["violation"] <= FEASIBILITY and b["converged"]
            and b["time_s"] <= time_target)


def front() -> list[dict]:
    """Energy and time of the car's plans over FRONT_RATIOS with and without the obstacles."""
    from planners.constrained import solve_constrained
    from planners.solver import solve

    from planners.problem import car_problem

    rows = []
    for ratio in FRONT_RATIOS:   # the two circles at every ratio (not the ∞ case's layout)
        free, plan = solve(car_problem(ratio)), solve_constrained(car_problem(ratio, obstacles=CAR_OBSTACLES))
        rows.append({"ratio": ratio, "free": [free.energy, free.time], "obstacles": [plan.energy, plan.time],
                     "violation": plan.violation})
    return rows


def _fmt(r: float) -> str:
    return "∞" if math.isinf(r) else f"{r:g}"


def write(result: dict, out: Path) -> None:
    from planners.plotting import pyplot, save_figure

    out.mkdir(parents=True, exist_ok=True)
    (out / "obstacles.json").write_text(json.dumps(result, indent=1, default=float))
    lines = [f"Measured {result['date']} (`python benchmarks/obstacles.py`), one thread, median of {result['reps']} "
             "solves. BO-DDP: `solve_constrained` (the augmented Lagrangian, the default) from its default "
             "initialization; barrier: `solve_state_barrier` (the alternative: a log-barrier on the clearances from "
             "the plan that does not move). IPOPT: the best of three solves of the same constrained NLP (its default "
             "guess; warm from each BO-DDP plan, which gives IPOPT's optimum in that plan's homotopy class, shown as "
             "'class gap'). Violation: max r² − ‖p − center‖² over the step states (≤ 1e-6: feasible). Sides: the "
             "side of each circle the path passes (+ left, − right of the line start → target).", "",
             "| case | unconstrained J | BO-DDP J (sides) | gap [class gap] | violation | outer / inner it | time [s] | "
             "barrier J (sides) | gap | it | time [s] | IPOPT best J (guess) | target |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]

    def signs(v: list) -> str:
        return f" ({''.join('+' if x > 0 else '−' for x in v)})" if v else ""

    def gap_text(b: dict) -> str:
        if "gap" not in b:
            return "—"
        text = f"{100 * b['gap']:+.3f} %"
        return text + (f" [{100 * b['class_gap']:+.3f} %]" if "class_gap" in b and not b.get("same_class_as_best", True)
                       else "")

    for row in result["cases"]:
        b, w = row["bo_ddp"], row["barrier"]
        nlp = f"{row['nlp']['J']:.6g} ({row['nlp']['guess']})" if "nlp" in row else "—"
        g, t = TARGETS[(row["system"], math.isinf(row["ratio"]))]
        target = f"≤ {100 * g:g} %" + ("" if math.isinf(t) else f", ≤ {t:g} s")
        lines.append(f"| {row['system']} {_fmt(row['ratio'])} | {row['free']['J']:.6g} | {b['J']:.6g}{signs(b['sides'])} | "
                     f"{gap_text(b)} | {b['violation']:.1e} | {b['outer']} / {b['iterations']} | {b['time_s']:.2f} | "
                     f"{w['J']:.6g}{signs(w['sides'])}{'' if w['converged'] else ' (not converged)'} | {gap_text(w)} | "
                     f"{w['iterations']} | {w['time_s']:.2f} | {nlp} | {target} {'✓' if meets(row) else '✗'} |")
    lines += ["", f"Cases at the target: {sum(meets(r) for r in result['cases'])} of {len(result['cases'])}."]
    if result.get("front"):
        lines += ["", "The car's energy-time front (energy / time of the plans) without and with the two circles:", "",
                  "| w_t/w_e | without | with | violation |", "|---|---:|---:|---:|"]
        for f in result["front"]:
            lines.append(f"| {_fmt(f['ratio'])} | {f['free'][0]:.3f} / {f['free'][1]:.3f} s | "
                         f"{f['obstacles'][0]:.3f} / {f['obstacles'][1]:.3f} s | {f['violation']:.1e} |")
    (out / "obstacles.md").write_text("\n".join(lines) + "\n")

    plt = pyplot()
    cars = [r for r in result["cases"] if r["system"] == "car"]
    quads = [r for r in result["cases"] if r["system"] == "quadcopter"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    def obstacles_of(ax, row, color, a=0, b=1):
        for ob in layout(row["system"], row["ratio"]):
            ax.add_patch(plt.Circle((ob[a], ob[b]), ob[-1], facecolor="0.6", alpha=0.35, edgecolor=color, lw=1.5))

    for ax, rows, (a, b), title in ((axes[0], cars, (0, 1), "car (x-y)"),
                                    (axes[1], quads, (0, 1), "quadcopter (x-y shadow of the path and sphere)")):
        for i, row in enumerate(rows):
            X, F = np.array(row["bo_ddp"]["X"]), np.array(row["free"]["X"])
            ax.plot(F[:, a], F[:, b], "--", color=colors[i], alpha=0.6, label=f"{_fmt(row['ratio'])}: without")
            ax.plot(X[:, a], X[:, b], "-", color=colors[i], label=f"{_fmt(row['ratio'])}: with (BO-DDP)")
            if "barrier" in row and row["barrier"]["sides"] != row["bo_ddp"]["sides"]:
                W = np.array(row["barrier"]["X"])
                ax.plot(W[:, a], W[:, b], ":", color=colors[i], lw=2.2,
                        label=f"{_fmt(row['ratio'])}: barrier, other class (J {row['barrier']['J']:.4g})")
            if "nlp" in row:
                N = np.array(row["nlp"]["X"])
                ax.plot(N[::5, a], N[::5, b], "x", color=colors[i], ms=4)
            obstacles_of(ax, row, colors[i], a, b)
        ax.set_aspect("equal")
        ax.set_xlabel("xyz"[a] + " [m]")
        ax.set_ylabel("xyz"[b] + " [m]")
        ax.set_title(title + "; x: IPOPT", fontsize=10)
        if rows:
            ax.legend(fontsize=7, title="w_t/w_e (obstacle outlines in the case's color)", title_fontsize=7,
                      loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)   # below: the paths fill the axes
    ax = axes[2]
    for i, row in enumerate(result["cases"]):
        p = problem(row["system"], row["ratio"])
        for key, style in (("free", "--"), ("bo_ddp", "-")):
            X = np.array(row[key]["X"])[1:]
            gap = np.min([np.linalg.norm(X[:, list(o.indices)] - np.array(o.center), axis=1) - o.radius
                          for o in p.task.obstacles], axis=0)
            ax.plot(np.arange(1, len(X) + 1), gap, style, color=colors[i % len(colors)],
                    label=f"{row['system']} {_fmt(row['ratio'])}" if key == "bo_ddp" else None)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylim(-0.3, 1.0)
    ax.set_xlabel("step k")
    ax.set_ylabel("distance to the nearest obstacle's surface [m]")
    ax.set_title("every case: with obstacles (solid) ≥ 0, without (dashed) dips below", fontsize=10)
    ax.legend(fontsize=7)
    save_figure(fig, out / "obstacles.png")
    if result.get("front"):
        fig, ax = plt.subplots(figsize=(6, 4.5))
        F = np.array([f["free"] for f in result["front"]])
        O = np.array([f["obstacles"] for f in result["front"]])
        ax.plot(F[:, 1], F[:, 0], "o--", label="without obstacles")
        ax.plot(O[:, 1], O[:, 0], "s-", label="with the two circles")
        for f in result["front"]:
            ax.annotate(_fmt(f["ratio"]), (f["obstacles"][1], f["obstacles"][0]), fontsize=8)
        ax.set_xlabel("time T [s]")
        ax.set_ylabel("energy E")
        ax.set_yscale("log")
        ax.set_title("car: energy-time front (labels: w_t/w_e)")
        ax.legend()
        save_figure(fig, out / "front.png")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--no-nlp", action="store_true")
    parser.add_argument("--nlp-wall", type=float, default=120.0)
    parser.add_argument("--quick", action="store_true", help="the car at w_t/w_e = 1 only, no front (the tests)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "obstacles")
    args = parser.parse_args(argv)
    from planners.nlp import available

    with_nlp = available() and not args.no_nlp
    rows = []
    for system, ratio in (CASES[:1] if args.quick else CASES):
        row = run_case(system, ratio, args.reps, with_nlp, args.nlp_wall)
        rows.append(row)
        b = row["bo_ddp"]
        print(f"{system} {_fmt(ratio)}: J {b['J']:.6g} (free {row['free']['J']:.6g})"
              + (f", IPOPT {row['nlp']['J']:.6g}, gap {100 * b['gap']:+.3f} %" if "nlp" in row else "")
              + f", violation {b['violation']:.1e}, {b['time_s']:.2f} s", flush=True)
    result = {"date": time.strftime("%Y-%m-%d"), "reps": args.reps, "cases": rows,
              "front": [] if args.quick else front()}
    write(result, args.out)
    return result


if __name__ == "__main__":
    main()
