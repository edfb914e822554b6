"""Receding-horizon BO-DDP: re-plan time and closed-loop J of the full-solve MPC against real-time iterations (issue 16).

    python benchmarks/mpc.py [--seeds 20] [--contenders full rti-1 rti-3 rti-20@0.8x] [--out results/mpc]
                             [--cases quadcopter-inf ...] [--noises 0 0.01] [--no-profile]

Cases: the car at w_t/w_e ∈ {1, ∞}, the quadcopter at {199, ∞}, process noise σ ∈ {0, 0.01}; the paper's
start, one episode at σ = 0 (it is deterministic) and --seeds episodes at σ = 0.01 (noise seeds 0 …,
the same draws for every contender: common random numbers). Contenders, all BODDPPolicy(mode="mpc") with
one cold plan at step 0:

- full: every re-plan solved by planners.solver.solve from the shifted plan, at most 20 iterations
  (mpc_max_iter's default: the MPC this benchmark measures against);
- rti-K: planners.realtime.real_time_iteration, at most K iterations per re-plan (real_time=True);
- rti-K@Dms / rti-K@Fx: at most K iterations within a deadline per re-plan (mpc_time_budget_ms) of D ms, or
  of F × the system's p90 target (rti-20@0.8x: 0.8 ms for the car, 4 ms for the quadcopter);
- full+check: full, each warm re-plan guarded by planners.warmcheck.WarmCheck (mpc_check): where it fires,
  the re-plan is solved cold from the state too and the better plan kept; the table counts the re-plans
  checked and those the cold plan replaced (a warm start that was trapped), and the re-plan times
  include the cold solves.

Re-plan times are the policy's planning_times of steps 1 … N−1 (never the cold plan at step 0), pooled over the episodes
of a case (median, p90, max); closed-loop J is the episode's −return, and the gap of a contender is its
mean J over the seeds relative to full's, with a paired bootstrap 95 % interval over the seeds. One
thread; contenders run side by side (interleaved per episode) so that a noisy machine affects them alike.
Writes mpc.json and mpc.md.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

CASE_NAMES = {"car-1": ("BODDP-Car-v0", 1.0), "car-inf": ("BODDP-Car-v0", math.inf),
              "quadcopter-199": ("BODDP-Quadcopter-v0", 199.0), "quadcopter-inf": ("BODDP-Quadcopter-v0", math.inf)}
CASES = list(CASE_NAMES.values())
NOISES = [0.0, 0.01]
CONTENDERS = ["full", "rti-1", "rti-3", "rti-20@0.8x"]
TARGET_P90_MS = {"BODDP-Car-v0": 1.0, "BODDP-Quadcopter-v0": 5.0}   # issue 16
TARGET_J_GAP = 0.01


def make_policy(env, contender: str):
    """The BODDPPolicy of a contender name: 'full', 'rti-K' (K iterations per re-plan), 'rti-K@Dms' (at
    most K iterations within a deadline of D ms per re-plan) or 'rti-K@Fx' (a deadline of F × the system's
    p90 target, TARGET_P90_MS)."""
    from planners.policy import BODDPPolicy

    if contender == "full":
        return BODDPPolicy(env, mode="mpc")
    if contender == "full+check":
        from planners.warmcheck import WarmCheck

        return BODDPPolicy(env, mode="mpc", mpc_check=WarmCheck())
    match = re.fullmatch(r"rti-(\d+)(?:@(\d+(?:\.\d*)?)(ms|x))?", contender)
    if match is None:
        raise ValueError(f"contender must be 'full', 'full+check', 'rti-K', 'rti-K@Dms' or 'rti-K@Fx', "
                         f"got {contender!r}")
    budget = None if match[2] is None else float(match[2])
    if match[3] == "x":
        budget *= TARGET_P90_MS[env.spec.id]
    return BODDPPolicy(env, mode="mpc", real_time=True, mpc_max_iter=int(match[1]), mpc_time_budget_ms=budget)


def paired_gap(J: np.ndarray, J_ref: np.ndarray, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """(gap, low, high): mean(J)/mean(J_ref) − 1 with a paired bootstrap 95 % interval over the episodes."""
    gap = float(J.mean() / J_ref.mean() - 1)
    if len(J) < 2:
        return gap, gap, gap
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(J), size=(reps, len(J)))
    boot = J[idx].mean(1) / J_ref[idx].mean(1) - 1
    return gap, float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))


def run_case(env_id: str, ratio: float, noise: float, seeds: int, contenders: list[str]) -> dict:
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.rollouts import rollout

    env = gym.make(env_id, w_t_over_w_e=ratio, noise=noise)
    policies = {c: make_policy(env, c) for c in contenders}
    J = {c: [] for c in contenders}
    times = {c: [] for c in contenders}
    episodes = range(seeds) if noise > 0 else range(1)
    for s in episodes:
        for c, policy in policies.items():
            policy.planning_times.clear()
            traj = rollout(env, policy, seed=s)
            J[c].append(-traj.episode_return)
            times[c] += policy.planning_times[-(traj.length - 1):]  # the re-plans (a cold plan is cached after
            #                                                          the first episode, and not counted)
    out = {"env_id": env_id, "ratio": ratio, "noise": noise, "episodes": len(episodes), "contenders": {}}
    ref = np.array(J[contenders[0]])
    for c in contenders:
        t = 1e3 * np.array(times[c])
        gap, lo, hi = paired_gap(np.array(J[c]), ref)
        out["contenders"][c] = {"J": J[c], "J_mean": float(np.mean(J[c])), "gap": gap, "gap_ci": [lo, hi],
                                "replan_ms": {"median": float(np.median(t)), "p90": float(np.percentile(t, 90)),
                                              "max": float(t.max()), "count": int(t.size)}}
        if policies[c].mpc_check is not None:   # the re-plans the check sent to a cold solve, over the episodes
            out["contenders"][c].update(checked=policies[c].checked_replans, replaced=policies[c].replaced_replans)
    return out


def profile_case(env_id: str, ratio: float, noise: float, iterations: int = 1, seed: int = 0) -> dict:
    """Where an rti-K re-plan's time goes, over one episode: the flow's derivatives, the backward passes,
    the forward passes (line search and warm start), the cost evaluations, and the rest (building the
    re-plan's Task and Problem, the stage derivatives and τ bounds, the result, Python), in ms per re-plan
    with call counts."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    import planners.realtime as realtime
    from planners.rollouts import rollout

    env = gym.make(env_id, w_t_over_w_e=ratio, noise=noise)
    policy = make_policy(env, f"rti-{iterations}")
    rollout(env, policy, seed=seed)  # the cold plan and the kernels loaded outside the measurement
    spent = {"derivatives": 0.0, "backward": 0.0, "forward": 0.0, "cost": 0.0}
    calls = dict.fromkeys(spent, 0)

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - t0
                calls[name] += 1
        return wrapper

    original_passes = realtime._passes
    flow = policy.problem.flow
    original_derivatives = flow.derivatives

    def passes(backend, flow_):
        backward, forward = original_passes(backend, flow_)
        return timed("backward", backward), timed("forward", forward)

    original_line_search = realtime._line_search

    def line_search(problem, backend):
        cost, step_sizes = original_line_search(problem, backend)
        return timed("cost", cost), lambda *args: timed("forward", step_sizes(*args))

    realtime._passes = passes
    realtime._line_search = line_search
    flow.derivatives = timed("derivatives", original_derivatives)
    try:
        policy.planning_times.clear()
        t0 = time.perf_counter()
        rollout(env, policy, seed=seed)
        episode = time.perf_counter() - t0
    finally:
        realtime._passes = original_passes
        realtime._line_search = original_line_search
        del flow.derivatives
    replans = len(policy.planning_times)
    total = sum(policy.planning_times)
    out = {"env_id": env_id, "ratio": ratio, "noise": noise, "iterations": iterations, "replans": replans,
           "replan_ms": 1e3 * total / replans, "episode_s": episode, "parts": {}}
    for name in spent:
        out["parts"][name] = {"ms_per_replan": 1e3 * spent[name] / replans, "calls_per_replan": calls[name] / replans,
                              "share": spent[name] / total}
    rest = total - sum(spent.values())
    out["parts"]["rest"] = {"ms_per_replan": 1e3 * rest / replans, "calls_per_replan": math.nan, "share": rest / total}
    return out


def meets(case: dict, contender: str) -> bool:
    """Issue 16's targets for a contender at a case: p90 re-plan time and mean J within 1 % of full's."""
    row = case["contenders"][contender]
    return row["replan_ms"]["p90"] <= TARGET_P90_MS[case["env_id"]] and row["gap"] <= TARGET_J_GAP


def _label(case: dict) -> str:
    """'car 1', 'quadcopter inf': a case's (or profile row's) system and ratio, as the tables name it."""
    return f"{'car' if 'Car' in case['env_id'] else 'quadcopter'} {case['ratio']:g}"


def write(result: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "mpc.json").write_text(json.dumps(result, indent=1))
    cont = result["contenders"]
    lines = [f"Measured {result['date']} (`python benchmarks/mpc.py`), one thread; re-plan times in ms over all re-plans "
             f"of a case (the cold plan at step 0 excluded); J the closed-loop cost (−return), mean over "
             f"{result['seeds']} noise seeds at each σ > 0 (one episode at σ = 0); gap: mean J against full's, paired "
             f"bootstrap 95 % interval. Targets (issue 16): p90 ≤ {TARGET_P90_MS['BODDP-Car-v0']:g} ms (car), "
             f"≤ {TARGET_P90_MS['BODDP-Quadcopter-v0']:g} ms (quadcopter), gap ≤ {100 * TARGET_J_GAP:g} %.", "",
             "| case | σ | " + " | ".join(f"{c} J | {c} median / p90 / max ms" + ("" if c == "full" else f" | {c} gap")
                                        for c in cont) + " |",
             "|---|---:|" + "".join("---:|---:|" + ("" if c == "full" else "---:|") for c in cont)]
    for case in result["cases"]:
        cells = []
        for c in cont:
            row = case["contenders"][c]
            t = row["replan_ms"]
            mark = "" if not c.startswith("rti") else (" ✓" if meets(case, c) else " ✗")   # issue 16's targets
            cells.append(f"{row['J_mean']:.6g} | {t['median']:.2f} / {t['p90']:.2f} / {t['max']:.2f}")
            if c != "full":
                lo, hi = row["gap_ci"]
                cells.append(f"{100 * row['gap']:+.2f} % [{100 * lo:+.2f}, {100 * hi:+.2f}]{mark}")
        lines.append(f"| {_label(case)} | {case['noise']:g} | " + " | ".join(cells) + " |")
    met = {c: sum(meets(case, c) for case in result["cases"]) for c in cont if c.startswith("rti")}
    if met:
        lines += ["", "Cases at both targets: " + ", ".join(f"{c} {k} of {len(result['cases'])}" for c, k in met.items())
                  + " (✓ / ✗ per case)."]
    checked = [c for c in cont if "checked" in result["cases"][0]["contenders"][c]]
    if checked:
        lines += ["", "Re-plans the warm-start check (planners.warmcheck.WarmCheck) sent to a cold solve, and those "
                      "the cold plan replaced (its planned J lower: the warm re-plan, at most mpc_max_iter "
                      "iterations, had been trapped or had not converged), over all re-plans of the case:", "",
                  "| case | σ | " + " | ".join(f"{c} checked | {c} replaced" for c in checked) + " |",
                  "|---|---:|" + "---:|---:|" * len(checked)]
        for case in result["cases"]:
            cells = []
            for c in checked:
                row = case["contenders"][c]
                n = row["replan_ms"]["count"]
                cells += [f"{row['checked']} of {n}", f"{row['replaced']} of {n}"]
            lines.append(f"| {_label(case)} | {case['noise']:g} | " + " | ".join(cells) + " |")
    if result.get("profile"):
        parts = list(result["profile"][0]["parts"])
        lines += ["", "Where an rti-1 re-plan's time goes (one episode at σ = 0.01, seed 0, timers around each call; "
                      "the timers add a little): ms per re-plan, share, calls per re-plan.", "",
                  "| case | re-plan ms | " + " | ".join(parts) + " |", "|---|---:|" + "---:|" * len(parts)]
        for row in result["profile"]:
            cells = []
            for name in parts:
                part = row["parts"][name]
                calls = "" if math.isnan(part["calls_per_replan"]) else f", {part['calls_per_replan']:.1f}×"
                cells.append(f"{part['ms_per_replan']:.3f} ({100 * part['share']:.0f} %{calls})")
            lines.append(f"| {_label(row)} | {row['replan_ms']:.3f} | " + " | ".join(cells) + " |")
    (out / "mpc.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="noise seeds per case at σ = 0.01 (closed-loop J at "
                        "w_t/w_e = ∞ is heavy-tailed: 10 seeds left ±15-20 % intervals)")
    parser.add_argument("--contenders", nargs="+", default=CONTENDERS,
                        help="'full' first, then rti-K entries or full+check")
    parser.add_argument("--quick", action="store_true", help="the car at w_t/w_e = 1 only (what the tests run)")
    parser.add_argument("--cases", nargs="+", choices=list(CASE_NAMES), default=None,
                        help="a subset of the cases by name (default: all four)")
    parser.add_argument("--noises", nargs="+", type=float, default=NOISES, help="process noise levels σ ≥ 0")
    parser.add_argument("--no-profile", action="store_true", help="skip the rti-1 time profile")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "mpc")
    args = parser.parse_args(argv)
    if args.contenders[0] != "full":
        parser.error("the first contender must be 'full' (the reference of the gaps)")
    if any(not math.isfinite(v) or v < 0 for v in args.noises):
        parser.error(f"--noises must be finite and >= 0, got {args.noises}")
    cases = CASES[:1] if args.quick else CASES if args.cases is None else [CASE_NAMES[c] for c in args.cases]
    rows = []
    t0 = time.perf_counter()
    for env_id, ratio in cases:
        for noise in args.noises:
            row = run_case(env_id, ratio, noise, args.seeds, args.contenders)
            rows.append(row)
            print(f"{env_id} {ratio:g} σ={noise:g}: " + "  ".join(
                f"{c} J {r['J_mean']:.6g} ({100 * r['gap']:+.2f} %) p90 {r['replan_ms']['p90']:.2f} ms"
                for c, r in row["contenders"].items()), flush=True)
    profile = [] if args.no_profile else [profile_case(env_id, ratio, 0.01) for env_id, ratio in cases]
    result = {"date": time.strftime("%Y-%m-%d"), "machine": platform.processor() or platform.machine(),
              "seeds": args.seeds, "contenders": args.contenders, "cases": rows, "profile": profile,
              "wall_s": time.perf_counter() - t0}
    write(result, args.out)
    return result


if __name__ == "__main__":
    main()
