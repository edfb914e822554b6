"""Are DAgger's warm-started labels the planner's optimum? Each visited state of noisy expert rollouts is
labelled warm-started without any check (as DAgger labelled before 2026-12-22) and by a cold solve beside it;
then planners.rl.dagger.WarmCheck is scored on those states: on which it fires, whether it fires at the first
state of every trap, and what its cold solves add to the labels' CPU time.

    python experiments/label_check.py [--cases car-inf car-1 quadcopter-199 car-inf-warm200] [--episodes 5 3 1 3]
        [--out results/dagger/label_check]

A case <system>-<ratio>-warm<M> caps the warm labels at M iterations (expert_label's warm_max_iter), the
chain following the capped labels as DAgger's would; the cold solves keep the full limit.
    python experiments/label_check.py --audit results/dagger/quadcopter-199-tube2 [--flagged 40 --unflagged 40]

Rollouts: random starts (env seeds 777 + e), the expert's action executed, perturbed on every other step
(probability 0.5) by Gaussian noise of 0.3 × the action range (clipped to the box), as a poor learner would
move; every state is labelled, the warm chain continuing from its own previous plan. A label is *trapped*
where its J is more than 1e-3 (relative) above the cold solve's; a *trap* is a run of trapped labels, its
*onset* the first. Writes per case <case>.json (every state: both J, terminal errors, CPU seconds) and
label_check.json / label_check.md (the summary). A case whose <case>.json exists is not run again (--force).

--audit checks a finished DAgger study's own labels (its seeds' dataset.npz, on the machine that trained it):
WarmCheck's cost signal is computed from each aggregate alone (consecutive labels' J and the rewards paid),
and a random sample of the flagged labels and of the others is solved cold (audit_<study>.json / .md).
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

ENV_IDS = {"car": "BODDP-Car-v0", "quadcopter": "BODDP-Quadcopter-v0"}
TRAPPED = 1e-3   # relative excess of a warm label's J over the cold solve's that counts as trapped
PERTURB, PROBABILITY, SEED = 0.3, 0.5, 777


def parse_case(case: str) -> tuple[str, float, int | None]:
    """'car-inf' → ('car', inf, None), 'quadcopter-199' → ('quadcopter', 199.0, None), 'car-inf-warm200' →
    ('car', inf, 200): the warm labels at most 200 iterations (expert_label's warm_max_iter); ValueError
    naming a bad case."""
    m = re.fullmatch(r"([^-]+)-([^-]+)(?:-warm(\d+))?", case)
    try:
        if m is None or m[1] not in ENV_IDS or (m[3] is not None and int(m[3]) < 1):
            raise ValueError
        return m[1], float(m[2]), None if m[3] is None else int(m[3])
    except ValueError:
        raise ValueError(f"a case is <system>-<w_t/w_e>[-warm<M>] with system in {sorted(ENV_IDS)} and M >= 1, "
                         f"got {case!r}") from None


def label_states(system: str, ratio: float, episodes: int, warm_max_iter: int | None = None) -> list[dict]:
    """One row per visited state of `episodes` noisy expert rollouts: the unchecked warm label (at most
    `warm_max_iter` iterations, the chain following those labels) and the cold one."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.rl.dagger import expert_label

    env = gym.make(ENV_IDS[system], w_t_over_w_e=ratio).unwrapped
    rng = np.random.default_rng(SEED)
    rows = []
    for e in range(episodes):
        obs, info = env.reset(seed=SEED + e, options={"randomize_start": True})
        previous, done, paid = None, False, None
        while not done:
            x, k = info["state"].copy(), env.k
            c0 = time.process_time()
            warm, plan = expert_label(env, x, k, env.x_target, previous, check=None, warm_max_iter=warm_max_iter)
            warm_cpu, c0 = time.process_time() - c0, time.process_time()
            cold, cold_plan = expert_label(env, x, k, env.x_target)
            rows.append({"episode": e, "k": k, "J_warm": warm.J, "J_cold": cold.J, "converged_warm": warm.converged,
                         "terminal_error_warm": plan.terminal_error, "terminal_error_cold": cold_plan.terminal_error,
                         "cpu_warm_s": warm_cpu, "cpu_cold_s": time.process_time() - c0, "paid": paid,
                         "J_previous": None if previous is None else previous.cost,
                         "terminal_error_previous": None if previous is None else previous.terminal_error})
            previous = plan
            action = warm.action.copy()
            if rng.random() < PROBABILITY:
                span = env._high - env._low
                action = np.clip(action + PERTURB * span * rng.standard_normal(action.shape), env._low, env._high)
            obs, reward, terminated, truncated, info = env.step(action)
            paid, done = -float(reward), terminated or truncated
        print(f"{system} {ratio:g}: episode {e + 1} of {episodes}, {len(rows)} states", flush=True)
    return rows


def score(rows: list[dict], check=None) -> dict:
    """The summary of one case's rows: trapped labels and traps, and `check` (default WarmCheck()) on them."""
    from planners.rl.dagger import WarmCheck

    check = WarmCheck() if check is None else check
    rel = np.array([(r["J_warm"] - r["J_cold"]) / abs(r["J_cold"]) for r in rows])
    trapped = rel > TRAPPED
    first = np.r_[True, [a["episode"] != b["episode"] for a, b in zip(rows, rows[1:])]]
    onset = trapped & (first | ~np.r_[False, trapped[:-1]])   # a trap continues only within its episode
    fires = np.array([r["J_previous"] is not None and check.fires(
        SimpleNamespace(cost=r["J_warm"], terminal_error=r["terminal_error_warm"]),
        SimpleNamespace(cost=r["J_previous"], terminal_error=r["terminal_error_previous"]), r["paid"]) for r in rows])
    warm_cpu = float(sum(r["cpu_warm_s"] for r in rows))
    cold_cpu = float(sum(r["cpu_cold_s"] for r, f in zip(rows, fires) if f))
    return {"states": len(rows), "trapped": int(trapped.sum()), "traps": int(onset.sum()),
            "worst_ratio": float(max(r["J_warm"] / r["J_cold"] for r in rows)),
            "cold_above_warm": int(np.sum(rel < -TRAPPED)),
            "warm_converged": float(np.mean([r["converged_warm"] for r in rows])),
            "terminal_error_warm_median": float(np.median([r["terminal_error_warm"] for r in rows])),
            "check_fires": float(fires.mean()), "check_catches_onsets": int(np.sum(fires & onset)),
            "check_catches_trapped": int(np.sum(fires & trapped)),
            "check_added_cpu": cold_cpu / warm_cpu if warm_cpu > 0 else math.nan,
            "warm_cpu_s_per_label": warm_cpu / len(rows),
            "cold_cpu_s_per_label": float(np.mean([r["cpu_cold_s"] for r in rows]))}


def flag_from_costs(data, check=None) -> np.ndarray:
    """WarmCheck's cost signal computed from an aggregate alone (dataset.npz of a DAgger run): label k of an
    episode is flagged where its J exceeds (1 + cost_rise) × (J_{k−1} − the stage cost paid on step k − 1)."""
    from planners.rl.dagger import WarmCheck

    check = WarmCheck() if check is None else check
    J, episode, rewards = data["expert_J"], data["episode"], data["rewards"]
    same = np.r_[False, episode[1:] == episode[:-1]]   # a first label has no predecessor: never flagged
    return same & np.r_[False, check.cost_rose(J[1:], J[:-1], -rewards[:-1])]


def audit(run: Path, flagged: int, unflagged: int, seed: int = 0) -> dict:
    """Cold solves beside a finished DAgger run's own labels (its dataset.npz, labelled without WarmCheck):
    up to `flagged` of the labels flag_from_costs flags and `unflagged` of the others, drawn at random;
    each is trapped where its J is more than TRAPPED above the cold J. Also whether each trapped label was
    among those the run fitted (its fit_tube)."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.rl.dagger import expert_label, tube_mask

    config = json.loads((run / "config.json").read_text())
    data = np.load(run / "dataset.npz")
    env = gym.make(config["env_id"], **config["eval_env_kwargs"]).unwrapped
    flags = flag_from_costs(data)
    fitted = (tube_mask(data["expert_J"], data["round"], config["fit_tube"]) if config.get("fit_tube")
              else np.ones(len(flags), bool))
    rng = np.random.default_rng(seed)
    out = {"run": str(run), "labels": int(len(flags)), "flagged": int(flags.sum()), "samples": {}}
    for name, pool, n in (("flagged", np.flatnonzero(flags), flagged), ("unflagged", np.flatnonzero(~flags), unflagged)):
        pick = np.sort(rng.choice(pool, size=min(n, len(pool)), replace=False))
        rows = []
        for i in pick:
            cold, _ = expert_label(env, data["states"][i], int(data["steps"][i]), data["targets"][i])
            rows.append({"index": int(i), "J_label": float(data["expert_J"][i]), "J_cold": cold.J,
                         "fitted": bool(fitted[i]), "round": int(data["round"][i])})
        trapped = [r for r in rows if (r["J_label"] - r["J_cold"]) / abs(r["J_cold"]) > TRAPPED]
        out["samples"][name] = {"solved": len(rows), "trapped": len(trapped),
                                "trapped_fitted": sum(r["fitted"] for r in trapped),
                                "worst_ratio": max((r["J_label"] / r["J_cold"] for r in rows), default=math.nan),
                                "rows": rows}
        print(f"{run}: {name} {len(trapped)} of {len(rows)} trapped", flush=True)
    f, u = out["samples"]["flagged"], out["samples"]["unflagged"]
    rate = lambda s: s["trapped"] / s["solved"] if s["solved"] else 0.0   # noqa: E731
    out["trapped_estimate"] = (rate(f) * out["flagged"] + rate(u) * (out["labels"] - out["flagged"])) / out["labels"]
    return out


def write_audit(audits: list[dict], out: Path, name: str) -> None:
    (out / f"audit_{name}.json").write_text(json.dumps(audits, indent=1))
    lines = [f"A finished DAgger study's own labels against cold solves (`python experiments/label_check.py --audit "
             f"results/dagger/{name}`; labelled before WarmCheck): per seed, the labels WarmCheck's cost signal "
             "flags from the aggregate alone, a random sample of the flagged and of the other labels solved cold, "
             "how many of each were trapped (J more than 1e-3 above the cold J), how many of the trapped the run "
             "fitted (inside its fit_tube), the worst label J / cold J among the fitted and among all solved, and "
             "the trapped share of all its labels that these samples estimate.",
             "", "| seed | labels | flagged | flagged: trapped / solved | others: trapped / solved | trapped fitted | "
             "worst J / cold J, fitted | worst J / cold J | trapped, estimate |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for a in audits:
        f, u = a["samples"]["flagged"], a["samples"]["unflagged"]
        worst = max(f["worst_ratio"], u["worst_ratio"])
        fitted = [r["J_label"] / r["J_cold"] for s in (f, u) for r in s["rows"] if r["fitted"]]
        lines.append(f"| {Path(a['run']).name.removeprefix('seed_')} | {a['labels']} | {a['flagged']} | "
                     f"{f['trapped']} / {f['solved']} | {u['trapped']} / {u['solved']} | "
                     f"{f['trapped_fitted'] + u['trapped_fitted']} of {f['trapped'] + u['trapped']} | "
                     f"{max(fitted, default=math.nan):.3g} | {worst:.3g} | {100 * a['trapped_estimate']:.2f} % |")
    (out / f"audit_{name}.md").write_text("\n".join(lines) + "\n")


def write(summary: dict, out: Path) -> None:
    (out / "label_check.json").write_text(json.dumps(summary, indent=1))
    lines = ["Warm-started DAgger labels without a check against cold solves on the states of noisy expert "
             f"rollouts (every other step perturbed by {PERTURB:g} of the action range), and "
             "planners.rl.dagger.WarmCheck's defaults scored on them (`python experiments/label_check.py`): "
             "*trapped*, warm J more than 1e-3 above the cold J; *traps*, runs of trapped labels; *onsets "
             "caught*, traps whose first state the check flags (it would then keep the cold plan, and the "
             "chain would continue from it); *CPU added*, the flagged states' cold solves over the warm labels' "
             "CPU time; *warm CPU-s*, per warm label. A case <system>-<w_t/w_e>-warm<M> caps the warm solves at "
             "M iterations (expert_label's warm_max_iter; the others have the cold solves' 1000).", "",
             "| case | states | trapped | traps | worst warm J / cold J | cold above warm | check fires on | "
             "onsets caught | CPU added | warm CPU-s |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for case, s in summary["cases"].items():
        lines.append(f"| {case} | {s['states']} | {s['trapped']} | {s['traps']} | {s['worst_ratio']:.3g} | "
                     f"{s['cold_above_warm']} | {100 * s['check_fires']:.1f} % | {s['check_catches_onsets']} of "
                     f"{s['traps']} | {100 * s['check_added_cpu']:.0f} % | {s['warm_cpu_s_per_label']:.2g} |")
    (out / "label_check.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=["car-inf", "car-1", "quadcopter-199"])
    parser.add_argument("--episodes", nargs="+", type=int, default=None,
                        help="rollouts per case (one number for all, or one per case; default 5, 3, 1)")
    parser.add_argument("--out", type=Path, default=Path("results/dagger/label_check"))
    parser.add_argument("--force", action="store_true", help="run a case again even if its <case>.json exists")
    parser.add_argument("--audit", type=Path, default=None,
                        help="instead: a DAgger study directory whose seeds' dataset.npz to audit (audit())")
    parser.add_argument("--flagged", type=int, default=40, help="--audit: flagged labels solved cold per seed")
    parser.add_argument("--unflagged", type=int, default=40, help="--audit: other labels solved cold per seed")
    args = parser.parse_args(argv)
    if min(args.flagged, args.unflagged) < 0:
        parser.error(f"--flagged and --unflagged must be >= 0, got {args.flagged} and {args.unflagged}")
    if args.audit is not None:
        runs = sorted((p for p in args.audit.glob("seed_*") if (p / "dataset.npz").exists()),
                      key=lambda p: int(p.name.removeprefix("seed_")))
        if not runs:
            parser.error(f"no seed_*/dataset.npz under {args.audit}")
        args.out.mkdir(parents=True, exist_ok=True)
        audits = [audit(run, args.flagged, args.unflagged, seed=i) for i, run in enumerate(runs)]
        write_audit(audits, args.out, args.audit.name)
        return {"audits": audits}
    try:
        cases = {c: parse_case(c) for c in args.cases}
    except ValueError as err:
        parser.error(str(err))
    episodes = args.episodes or [{"car-inf": 5, "car-1": 3}.get(c, 1) for c in args.cases]
    if len(episodes) == 1:
        episodes = episodes * len(cases)
    if len(episodes) != len(cases) or min(episodes) < 1:
        parser.error(f"--episodes takes one number >= 1 or one per case ({len(cases)}), got {episodes}")
    args.out.mkdir(parents=True, exist_ok=True)
    earlier = args.out / "label_check.json"   # the cases of earlier runs stay in the summary
    summary = {"perturb": PERTURB, "probability": PROBABILITY, "seed": SEED, "trapped_above": TRAPPED,
               "cases": json.loads(earlier.read_text())["cases"] if earlier.exists() else {}}
    for (case, (system, ratio, cap)), n in zip(cases.items(), episodes):
        path = args.out / f"{case}.json"
        cached = json.loads(path.read_text()) if path.exists() and not args.force else None
        if cached is not None and cached["episodes"] == n and cached["rows"]:
            rows = cached["rows"]
        else:
            rows = label_states(system, ratio, n, cap)
            path.write_text(json.dumps({"episodes": n, "rows": rows}, default=float))
        summary["cases"][case] = score(rows)
        print(f"{case}: {summary['cases'][case]}", flush=True)
    write(summary, args.out)
    return summary


if __name__ == "__main__":
    main()
