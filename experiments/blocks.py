"""Generated blocks: the numbers in README.md (and docs/) are written from the committed result files.

A block is the text between `<!-- NAME:start -->` and `<!-- NAME:end -->`; `BLOCKS[NAME](results)` renders
it from the files under `results/`. Prose that quotes a measured number does so inside a block, so it
cannot drift from the results it cites (tests/test_blocks.py checks every block of every page).

    python -m experiments.blocks README.md docs/*.md      # rewrite the blocks in place
    python -m experiments.blocks --check README.md        # exit 1 and name the stale blocks
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Callable, NamedTuple

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- (?P<name>[\w-]+):start -->\n)(?P<body>.*?)(<!-- (?P=name):end -->)", re.S)


HEADLINE_CELLS = (("car", 1.0), ("quadcopter", 199.0))   # issue 18's headline cells, as the README lists them
MODEL_FREE = ("ppo", "sbx-sac", "sbx-td3", "bc-sac")   # the sweep's RL learners (BC and DAgger imitate the planner)
LEARNER_NAMES = {"dagger": "DAgger", "ppo": "PPO", "sbx-sac": "SAC (sbx)", "sbx-td3": "TD3 (sbx)",
                 "bc-sac": "BC-seeded SAC", "bc": "BC"}   # the sweep's learners, in the headline table's order
TIE = 1e-9   # relative gaps to the plan within this count as ties (as the probability of improvement does)


def _md(path: Path, drop_title: bool = False) -> str:
    """A committed Markdown table, without a leading bold title line."""
    lines = path.read_text().strip("\n").splitlines()
    if drop_title and lines and lines[0].startswith("**"):
        lines = lines[1:]
        while lines and not lines[0].strip():
            lines = lines[1:]
    return "\n".join(lines) + "\n"


def _json(path: Path):
    return json.loads(path.read_text())


def dagger_noise_car(results: Path) -> str:
    """DAgger from noise-free rollouts against DAgger with noise injection (rollout σ = 0.03), one training
    seed each, on the off-nominal plants of experiments/rl_robustness.py, beside BO-DDP's feedback and MPC."""
    base = results / "rl_robustness" / "dagger_noise"
    plain, noisy = (_json(base / d / "rl_robustness.json") for d in ("car-1", "car-1-noise0.03"))

    def cell(rows, plant, contender):
        r = next(x for x in rows if x["plant"] == plant and x["contender"].startswith(contender))
        return f"{-r['return_mean']:.4g} / {100 * r['success_rate']:.0f} %"

    lines = ["| plant | BO-DDP feedback | BO-DDP MPC | DAgger, noise-free rollouts | DAgger, rollouts at σ = 0.03 |",
             "|---|---|---|---|---|"]
    for plant in dict.fromkeys(x["plant"] for x in plain):
        lines.append(f"| {plant} | {cell(plain, plant, 'bo-ddp-feedback')} | {cell(plain, plant, 'bo-ddp-mpc')} | "
                     f"{cell(plain, plant, 'dagger')} | {cell(noisy, plant, 'dagger')} |")
    episodes = plain[0]["episodes"]
    return (f"Car, w_t/w_e = 1: J (mean over {episodes} episodes) / success (terminal error < 0.1); one DAgger "
            "training seed per column (results/dagger_noise, 8 rounds each).\n\n" + "\n".join(lines) + "\n")


def _sig(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}"


def table1_summary(results: Path) -> str:
    """The Table I sentence: our kernel against jitted JAX, from results/paper/table1.json."""
    t = _json(results / "paper" / "table1.json")
    rows = t["rows"]
    ours = rows["Taylor, compiled C (ours)"]
    jax = rows["RK4 + jax.jit(vmap(jacfwd(jacfwd)))"]
    return (f"Taylor C {1e3 * ours['median_s']:.2f} ms (median of {ours['reps']}, min {1e3 * ours['min_s']:.2f}) "
            f"against jitted JAX {1e3 * jax['median_s']:.2f} ms: the Taylor method is "
            f"**{jax['median_s'] / ours['median_s']:.1f}× faster than JAX** here (the target was 5×); first build "
            f"{t['first_build_s']:.0f} s, a cached load {t['cached_load_s']:.2f} s.\n")


def reseed_ablation(results: Path) -> str:
    """Iterations and gaps with and without the zero-step reseeding, from results/ablations.json."""
    rows = _json(results / "ablations.json")["reseed"]
    on = ", ".join(f"{r['with']['iterations']}" for r in rows)
    off = ", ".join(f"{r['without']['iterations']}" for r in rows)
    gaps = [abs(r["without"]["J"] / r["nlp_J"] - 1) for r in rows]
    ratios = ", ".join(_sig(r["ratio"], 2) for r in rows)
    fallback = sum(r["without"]["interior_point_fallback"] for r in rows)
    how = f", {fallback} of {len(rows)} only through the interior-point fallback" if fallback else ""
    return (f"Measured on the car at ratios {ratios} (`python benchmarks/ablations.py`): with it "
            f"{on} iterations, without it {off}; without it the plans still reach the optimum (gaps "
            f"{_sig(min(gaps), 2)} … {_sig(max(gaps), 2)}{how}), so reseeding buys iterations, not the answer.\n")


def stopping_ablation(results: Path) -> str:
    """The w_e = 0 stopping test against the old polish cap, from results/ablations.json."""
    rows = _json(results / "ablations.json")["stopping"]
    lines = ["| case | polish stops on | J | gap to IPOPT | iterations | converged | time [s] (median) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['system']} ∞ | {r['variant']} | {r['J']:.8g} | {r['gap']:+.1e} | {r['iterations']} | "
                     f"{'yes' if r['converged'] else 'no'} | {r['solve_time_s']:.3f} |")
    return "\n".join(lines) + "\n"


def warm_horizon_summary(results: Path) -> str:
    """The warm-started horizon sentence, from results/paper/beyond.json."""
    rows = _json(results / "paper" / "beyond.json")["warm_horizon"]
    it = [r["coarse_warm_iterations"] for r in rows]
    cold = [r["cold_iterations"] for r in rows]
    frac = [r["coarse_total_s"] / r["cold_s"] for r in rows]
    nb = [r["neighbour_warm_iterations"] for r in rows]
    return (f"**Warm-started horizon**: a coarse N/2 solve whose steps are split in two starts the full problem "
            f"{min(it)}-{max(it)} iterations from its optimum (cold: {min(cold)}-{max(cold)}); including the coarse "
            f"solve the total is {min(frac):.2f}-{max(frac):.2f}× of a cold solve. Starting from the neighbouring "
            f"ratio is not reliably better ({', '.join(str(i) for i in nb)} iterations).\n")


def best_learners(results: Path, system: str, folder: str) -> str:
    """Per ratio, the learned contenders ranked by median fixed-start return (from comparison.json)."""
    rows = [r for r in _json(results / folder / "comparison.json") if r["system"] == system]
    out = []
    for ratio in sorted({r["ratio"] for r in rows}):
        learned = sorted((r for r in rows if r["ratio"] == ratio and not r["contender"].startswith("bo-ddp")),
                         key=lambda r: -r["return_fixed"])
        ranking = ", ".join(f"{r['contender']} {_sig(-r['return_fixed'], 3)}" for r in learned)
        label = "∞" if math.isinf(ratio) else _sig(ratio, 3)
        out.append(f"- w_t/w_e = {label}: {ranking}")
    return "Learned contenders by mean J from the fixed start, best first:\n\n" + "\n".join(out) + "\n"


def _fmt_ratio(r: float) -> str:
    return "∞" if math.isinf(r) else _sig(r, 3)


def headline_optimality(results: Path) -> str:
    """One row per (system, ratio): the paper's J-equivalent points, IPOPT's and BO-DDP's J, the gap and time."""
    lines = ["| system | w_t/w_e | paper E / T | BO-DDP E / T | IPOPT J | BO-DDP J | gap to IPOPT | converged | "
             "BO-DDP [s] | IPOPT [s] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, folder in (("car", "car"), ("quadcopter", "quad")):
        for row in _json(results / folder / "solve.json"):
            b, n, p = row["bo_ddp"], row["nlp"], row["paper"]
            lines.append(f"| {name} | {_fmt_ratio(row['ratio'])} | {p['energy']:.4g} / {p['time']:.3g} | "
                         f"{b['energy']:.4g} / {b['time']:.3g} | {n['J']:.6g} | {b['J']:.6g} | {b['gap']:+.1e} | "
                         f"{'yes' if b['converged'] else 'no'} | {b['solve_time_s']:.3f} | {n['solve_time_s']:.1f} |")
    return "\n".join(lines) + "\n"


def headline_speed(results: Path) -> str:
    """Table I's two main contenders and the env throughput."""
    t = _json(results / "paper" / "table1.json")["rows"]
    ours, jax = t["Taylor, compiled C (ours)"], t["RK4 + jax.jit(vmap(jacfwd(jacfwd)))"]
    envs = _json(results / "env_step.json")["envs"]
    lines = ["| what | ours | reference | ratio |", "|---|---|---|---|",
             f"| F, F_z, F_zz along a quadcopter trajectory (Table I, N = 200) | {1e3 * ours['median_s']:.2f} ms "
             f"(Taylor, C) | {1e3 * jax['median_s']:.2f} ms (RK4 + jitted JAX) | {jax['median_s'] / ours['median_s']:.1f}× |"]
    for env_id, r in envs.items():
        lines.append(f"| {env_id} env steps/s | {r['native_1024']:,.0f} (native vector env, K = 1024) | "
                     f"{r['single_raw']:,.0f} (one env) | {r['native_1024_over_single']:.0f}× |")
    return "\n".join(lines) + "\n"


def headline_rl(results: Path) -> str:
    """The sweep's two headline cells (results/compare/comparison.json): per contender the seeds, J from
    the paper's start (IQM over seeds, gap to the plan), the normalized score over the common random starts
    and success, with what training each learner had and whether its curves are flat at the end (and how many
    of its seeds never move: J within STAY_PUT_TOL of the episode of τ = 0 steps, the stay-put block's count,
    whose flat curve is no plateau of learning)."""
    rows = _json(results / "compare" / "comparison.json")
    names = {"bo-ddp-open_loop": "BO-DDP plan", "bo-ddp-mpc": "BO-DDP MPC", **LEARNER_NAMES}
    lines = ["| cell | contender | seeds | J from the paper's start (IQM; gap to the plan) | score J*/J, 50 random "
             "starts (IQM [95 % CI]) | success [95 %] | training | flat at the end |",
             "|---|---|---:|---|---|---|---|---|"]
    for system, ratio in HEADLINE_CELLS:
        cell = f"{system}, w_t/w_e = {_fmt_ratio(ratio)}"   # named on the cell's first row only (the README's size)
        null = _null_cost(system, ratio)
        for name, label in names.items():
            r = _cell_row(rows, system, ratio, name)
            if r is None:
                continue
            sc, (lo, hi), fl = r["score_random"], r["success_random_wilson95"], r.get("flat_at_end")
            raised = r.get("raised", 0)   # runs continued past their budget because not flat (--raise-budget)
            blocked = r.get("raise_blocked", 0)   # runs that were to be raised but whose saved state is gone
            again = r.get("retrained", 0)   # of the raised: trained again from step 0 (--raise-retrain)
            g = r["gap_to_bo_ddp"]
            gap = "" if name == "bo-ddp-open_loop" else f"; {_gap(g)}"
            training = (f"{_steps(r['env_steps'])} env steps" if r["env_steps"] else "BO-DDP labels" if name == "dagger"
                        else "-" if name.startswith("bo-ddp") else "BO-DDP demonstrations")
            lines.append(f"| {cell} | {label} | {r['seeds']} | {r['J_fixed_iqm']:.5g}{gap} | "
                         f"{sc['iqm']:.3f} [{sc['iqm_low']:.3f}, {sc['iqm_high']:.3f}] | {100 * r['success_random']:.0f} % "
                         f"[{100 * lo:.0f}, {100 * hi:.0f}] | {training} | "
                         f"{f'{fl[0]} of {fl[1]}' if fl else '-'}{f', {raised} raised' if raised else ''}"
                         f"{f' ({again} trained again)' if again else ''}"
                         f"{f', {blocked} not raisable' if blocked else ''}{_never_move(r, null, name)} |")
            cell = ""
    lines += ["", _dagger_targets(rows, results)]
    return "\n".join(lines) + "\n"


STAY_PUT_TOL = 0.05   # a seed's J within 5 % of the episode that never moves


def stay_put(results: Path, tol: float = STAY_PUT_TOL) -> str:
    """Which learners of the headline cells learned not to move: per cell the cost of the episode that never
    moves (every τ = 0: J = w_f‖x₀ − x_target‖², planners.rl.evaluate.null_episode_cost) and, per learner of
    the sweep, how many seeds end from the paper's start within `tol` of it, with every seed's J. The seeds
    are the sweep table's (results/compare/comparison.json, J_fixed_by_seed): the runs it pools, so a run
    trained with stale settings, or not finished, is left out here as it is there."""
    rows = _json(results / "compare" / "comparison.json")
    lines = [f"| cell | J of the episode that never moves | learner | seeds at it (J within {100 * tol:.0f} %) | "
             "J per seed from the paper's start |", "|---|---:|---|---:|---|"]
    for system, ratio in HEADLINE_CELLS:
        null = _null_cost(system, ratio)
        cell = f"{system}, w_t/w_e = {_fmt_ratio(ratio)}"
        for learner in ("ppo", "sbx-sac", "sbx-td3", "bc-sac", "bc"):
            row = _cell_row(rows, system, ratio, learner)
            if row is None:
                continue
            J = [J for _, J in sorted(row["J_fixed_by_seed"].items(), key=lambda s: int(s[0]))]
            at = _at_null(row, null, tol)
            lines.append(f"| {cell} | {null:,.0f} | {learner} | {at} of {len(J)} | "
                         + ", ".join(f"{j:.3g}" for j in J) + " |")
            cell = ""
    return "\n".join(lines) + "\n"


def _sweep_learner_runs(results: Path):
    """The sweep table's learner rows (PPO, SAC, TD3, BC-SAC), cell by cell in the table's order: yields
    (cell label; learner; its row; [(seed, run dir)] over the row's seeds, J_fixed_by_seed, in seed order)."""
    rows = _json(results / "compare" / "comparison.json")
    for system, ratio in dict.fromkeys((r["system"], r["ratio"]) for r in rows):   # every cell, once, in order
        cell = f"{system}, w_t/w_e = {_fmt_ratio(ratio)}"
        for learner in ("ppo", "sbx-sac", "sbx-td3", "bc-sac"):
            row = _cell_row(rows, system, ratio, learner)
            if row is None:
                continue
            runs = [(seed, results / "compare" / system / f"{ratio:g}" / learner / f"seed_{seed}")
                    for seed in sorted(row["J_fixed_by_seed"], key=int)]
            yield cell, learner, row, runs


def _raise_marks(chain: list[dict]) -> str:
    """How a raised run came to its budget, for the raises block (`chain`: its raises, the latest first): ""
    for one continuation, "trained again" for one retrain (--raise-retrain), "raised again" for continuations
    only, else each raise in order, e.g. "trained again, then raised again" or "raised, then trained again"."""
    kinds = [r.get("retrained", False) for r in reversed(chain)]   # oldest first
    if len(kinds) == 1:
        return "trained again" if kinds[0] else ""
    if not any(kinds):
        return "raised again"
    return ", then ".join("trained again" if k else ("raised" if i == 0 else "raised again")
                          for i, k in enumerate(kinds))


class Raised(NamedTuple):
    """One raised run of the sweep, as the raises blocks read it (_raised_runs)."""
    label: str          # its seed, with its raises named in order (_raise_marks)
    before: float       # J from the paper's start at the last evaluation of its budget
    after: float        # J after the raise (eval.json)
    latest: dict        # its latest raise record
    flat: bool | None   # flat at the end after the raise (experiments.rl_vs_ddp.flat_at_end)
    retrained: bool     # trained again from step 0 (--raise-retrain) in any of its raises


def _raised_runs(results: Path):
    """The sweep's raised runs, per learner row of the sweep table (_sweep_learner_runs, its order): yields
    (cell label, learner, row, raised) with `raised` the row's raised seeds as Raised records. The J "at the
    budget" is the run's curve (evaluations.npz) at or before raise.from; for a run trained again from step 0 with --raise-retrain, the
    replaced run's J (raise.J_before). A run raised a second time shows its latest raise."""
    from experiments.rl_vs_ddp import flat_at_end, raises as raise_chain

    for cell, learner, row, runs in _sweep_learner_runs(results):
        done = []
        for seed, run in runs:
            record = _json(run / "eval.json")
            chain = raise_chain(record)   # its raises, the latest first
            if not chain:
                continue
            latest = chain[0]
            if latest.get("retrained"):   # a new run from step 0 (--raise-retrain): the old one's J
                before = [latest["J_before"]]
            else:
                before = [J for t, J in _curve(run).items() if t <= latest["from"]]
            marks = _raise_marks(chain)
            label = seed + (f" ({marks})" if marks else "")
            done.append(Raised(label, before[-1], -record["fixed_start"]["return_mean"], latest,
                               flat_at_end(run, up_to=int(record["train"]["timesteps"])),
                               any(r.get("retrained", False) for r in chain)))
        yield cell, learner, row, done


def raises(results: Path) -> str:
    """What the budget raises of the sweep did, cell by cell in the table's order (issue 18.3: a run not flat
    at the end of its budget is continued, `--raise-budget`): per learner of the sweep table (its seeds,
    J_fixed_by_seed), the runs raised, each one's J from the paper's start at its budget and after the raise
    (_raised_runs), how many ended lower, and how many are flat after (the plateau criterion,
    experiments.rl_vs_ddp.flat_at_end). A run raised a second time shows its latest raise (from the earlier
    one's end), its raises named in order (_raise_marks)."""
    lines = ["| cell | learner | raised | env steps | J from the paper's start: at the budget → raised, per seed | "
             "lower after | flat after |", "|---|---|---:|---|---|---:|---:|"]
    last = None
    for cell, learner, row, done in _raised_runs(results):
        if not done:
            continue
        spans = [f"{_steps(a)} → {_steps(b)}"   # the budgets, in step order (a run raised twice: its latest)
                 for a, b in sorted({(round(r.latest['from'], -5), r.latest['to']) for r in done})]
        cell, last = ("" if cell == last else cell), cell   # a cell named on its first row only
        lines.append(f"| {cell} | {learner} | {len(done)} of {len(row['J_fixed_by_seed'])} | {', '.join(spans)} | "
                     + ", ".join(f"{r.label}: {r.before:.3g} → {r.after:.3g}" for r in done)
                     + f" | {sum(r.after < r.before for r in done)} | {sum(r.flat is True for r in done)} |")
    return "\n".join(lines) + "\n"


def raises_summary(results: Path, tol: float = STAY_PUT_TOL) -> str:
    """The raises block in one sentence, for the comparison page (the run-by-run table is on docs/raises.md):
    of the sweep table's PPO/SAC/TD3/BC-SAC runs, how many were raised (how many of those trained again from
    step 0 at least once), how many ended lower than at their budget, how many are flat after, and how many
    of the flat ones sit at the cost of the episode that never moves (within `tol`, as the stay-put block
    counts it): a plateau there is a policy that stopped doing anything."""
    runs = raised = retrained = lower = flat = still = 0
    for cell, learner, row, done in _raised_runs(results):
        runs += len(row["J_fixed_by_seed"])
        raised += len(done)
        retrained += sum(r.retrained for r in done)
        lower += sum(r.after < r.before for r in done)
        flat_J = [r.after for r in done if r.flat is True]
        flat += len(flat_J)
        if flat_J:
            still += _count_at_null(flat_J, _null_cost(row["system"], row["ratio"]), tol)
    return (f"Of the sweep's {runs} PPO/SAC/TD3/BC-SAC runs, {raised} were raised ({retrained} of them trained again "
            f"from step 0 at least once); {lower} of the {raised} ended lower than at their budget and {flat} are flat "
            f"after, {still} of those {flat} at the cost of the episode that never moves.\n")


def _gap(g: float) -> str:
    """A relative gap J/J* − 1 as the tables print it: a percentage, or a factor when above 10×."""
    return f"{round(100 * g, 2) + 0.0:+.2f} %" if abs(g) < 10 else f"×{1 + g:.3g}"


def comparison_in_short(results: Path) -> str:
    """The comparison page's front door, from the sweep's table (results/compare/comparison.json) and its
    CPU-hours line (results/compare/comparison.md): per cell the plan's J from the paper's start, DAgger's
    and BC's gap to it and the best model-free learner's (lowest J IQM), with success over the random
    starts; then whether any learner's J is below the plan's anywhere (issue 18.6), the plateau readings'
    totals and the compute spent."""
    rows = _json(results / "compare" / "comparison.json")
    deferred = {(r["system"], r["ratio"], r["contender"]) for r in _json(results / "compare" / "plan.json")["rows"]
                if r.get("deferred")}
    lines = []
    for system, ratio in dict.fromkeys((r["system"], r["ratio"]) for r in rows):
        plan = _cell_row(rows, system, ratio, "bo-ddp-open_loop")
        if plan is None:
            continue
        null = _null_cost(system, ratio)

        def say(r):   # a learner's gap to the plan, its seeds and success, and how many of them never move
            return (f"{LEARNER_NAMES[r['contender']]} {_gap(r['gap_to_bo_ddp'])} ({r['seeds']} seeds, success "
                    f"{100 * r['success_random']:.0f} %{_never_move(r, null, r['contender'])})")

        parts = []
        for name in ("dagger", "bc"):
            r = _cell_row(rows, system, ratio, name)
            if r is not None:
                parts.append(say(r))
            elif (system, f"{ratio:g}", name) in deferred:
                parts.append(f"{LEARNER_NAMES[name]} not run (deferred by decision, below)")
        free = [r for name in MODEL_FREE if (r := _cell_row(rows, system, ratio, name)) is not None]
        if free:
            best = min(free, key=lambda r: r["J_fixed_iqm"])
            parts.append(f"the best model-free learner {say(best)}"
                         + (f", {_steps(best['env_steps'])} env steps" if best.get("env_steps") else ""))
        lines.append(f"- **{system}, w_t/w_e = {_fmt_ratio(ratio)}**: BO-DDP's plan J {plan['J_fixed_iqm']:.5g}; "
                     + "; ".join(parts) + ".")
    below = [f"{LEARNER_NAMES.get(r['contender'], r['contender'])} on the {r['system']} at {_fmt_ratio(r['ratio'])} "
             f"({_gap(r['gap_to_bo_ddp'])})" for r in rows
             if r["contender"] in LEARNER_NAMES and r["gap_to_bo_ddp"] < -TIE]
    lines.append("- A learner below the plan's J (IQM from the paper's start): "
                 + (", ".join(below) if below else "none, in any cell") + ".")
    n, flat, near = _plateau_totals(results)
    lines.append(f"- Plateau (issue 18.3): {flat} of {n} PPO/SAC/TD3/BC-SAC runs flat at the end, {near} by the "
                 "issue's looser words; the budgets of those not flat were raised where this machine's time allowed.")
    spent = re.search(r"Training and planning time of these runs: ([\d.]+) CPU-hours",
                      (results / "compare" / "comparison.md").read_text())
    if spent:
        lines.append(f"- Compute: {float(spent.group(1)):.1f} CPU-hours of training and planning (issue 18 planned ~25).")
    return "\n".join(lines) + "\n"


def _plateau_table(results: Path):
    """Per sweep learner row (_sweep_learner_runs): (cell, learner, tail_plateau readings of its runs that
    have one)."""
    from experiments.rl_vs_ddp import tail_plateau

    for cell, learner, _, runs in _sweep_learner_runs(results):
        yield cell, learner, [p for _, run in runs if (p := tail_plateau(
            run, up_to=int(_json(run / "eval.json")["train"]["timesteps"]))) is not None]


def _plateau_totals(results: Path) -> tuple[int, int, int]:
    """(runs read, flat, passing the issue's words) over every sweep learner run (_plateau_table)."""
    return _totals([p for *_, ps in _plateau_table(results) for p in ps])


def _totals(readings: list[dict]) -> tuple[int, int, int]:
    """(runs, flat, passing the issue's words) of tail_plateau readings."""
    return len(readings), sum(p["flat"] for p in readings), sum(p["best_near_final"] for p in readings)


def plateau_readings(results: Path) -> str:
    """Issue 18.3's plateau criterion read two ways on every sweep run of PPO/SAC/TD3/BC-SAC, cell by cell in
    the table's order: the verdict the tables use (rl_vs_ddp.tail_plateau's "flat": every evaluation of
    the last 20 % of training within 2 % of the final one) beside the issue's words read literally ("the best
    evaluation of the last 20 % within 2 % of the final one", which a curve still improving also passes),
    and the tail's spread (the largest relative distance of a tail evaluation from the final one) over
    seeds, so a reader sees how far from flat the runs are."""
    from statistics import median

    lines = ["| cell | learner | runs | flat: every tail evaluation within 2 % of the final | the issue's words: "
             "the tail's best within 2 % of the final | tail spread, median (range) |", "|---|---|---:|---:|---:|---|"]
    last, everyone = None, []
    for cell, learner, readings in _plateau_table(results):
        everyone += readings
        if not readings:
            continue
        spreads = [p["spread"] for p in readings]
        _, flat, near = _totals(readings)
        cell, last = ("" if cell == last else cell), cell
        lines.append(f"| {cell} | {learner} | {len(readings)} | {flat} | {near} | {100 * median(spreads):.3g} % "
                     f"({100 * min(spreads):.3g}-{100 * max(spreads):.3g} %) |")
    n, flat, near = _totals(everyone)
    return "\n".join(lines) + f"\n\nOver all {n} runs: {flat} flat; {near} pass the issue's words (the flat ones among them).\n"


def _null_cost(system: str, ratio: float) -> float:
    """J of the episode that never moves in a headline cell (planners.rl.evaluate.null_episode_cost)."""
    from planners.rl.evaluate import null_episode_cost

    env_id = {"car": "BODDP-Car-v0", "quadcopter": "BODDP-Quadcopter-v0"}[system]
    return null_episode_cost(env_id, {"w_t_over_w_e": ratio})


def _count_at_null(Js, null: float, tol: float = STAY_PUT_TOL) -> int:
    """How many of the costs `Js` lie within `tol` of `null`, the cost of the episode that never moves."""
    return sum(abs(J / null - 1.0) <= tol for J in Js)


def _at_null(row: dict, null: float, tol: float = STAY_PUT_TOL) -> int:
    """How many of a table row's seeds end from the paper's start within `tol` of `null`, the cost of the
    episode that never moves (J_fixed_by_seed)."""
    return _count_at_null(row["J_fixed_by_seed"].values(), null, tol)


def _never_move(row: dict, null: float, name: str) -> str:
    """The headline table's note on a learner row whose seeds learned not to move ("; 4 never move")."""
    if name.startswith("bo-ddp"):
        return ""
    k = _at_null(row, null)
    return f"; {k} never move{'s' if k == 1 else ''}" if k else ""


def _steps(n: float) -> str:
    """Env steps as the README's table shows them: 5.5M, 200k, 900."""
    return f"{n / 1e6:.3g}M" if n >= 1e6 else f"{n / 1e3:.3g}k" if n >= 1e3 else f"{n:.0f}"


def _cell_row(rows: list[dict], system: str, ratio: float, contender: str) -> dict | None:
    """The sweep table's row of one contender in one cell, or None."""
    return next((r for r in rows if (r["system"], r["ratio"], r["contender"]) == (system, ratio, contender)), None)


def _adopted_study(results: Path, system: str, ratio: float) -> Path:
    """The DAgger study directory whose seeds the sweep's cell adopted (eval.json's train.adopted_from, e.g.
    results/dagger/quadcopter-199-tube2 for a cell run with fit_tube), else the cell's plain study."""
    name = "inf" if math.isinf(ratio) else f"{ratio:g}"
    sources = {Path(_json(f)["train"].get("adopted_from", "")).parent.name
               for f in (results / "compare" / system / name / "dagger").glob("seed_*/eval.json")}
    sources.discard("")
    return results / "dagger" / (sources.pop() if len(sources) == 1 else f"{system}-{name}")


def _fresh_starts(check: dict, target: float) -> str:
    """A success check on fresh starts (results/success_check/<study>/check.json) against a success target:
    the pooled rate, its Wilson interval, the bootstrap over seeds, and which of the two clear the target."""
    (wl, wh), (bl, bh) = check["success_wilson95"], check["success_seed_bootstrap95"]
    verdict = ("both intervals clear the target" if min(wl, bl) >= target else
               "the seed-to-seed spread still reaches below the target" if wl >= target else
               "both intervals reach below the target")
    return (f"on {check['episodes_per_seed']} fresh starts per seed {100 * check['success_pooled']:.1f} %, Wilson "
            f"{100 * wl:.1f}-{100 * wh:.1f} %, over seeds {100 * bl:.1f}-{100 * bh:.1f} %: {verdict}")


def _dagger_targets(rows: list[dict], results: Path) -> str:
    """Issue 18's DAgger targets checked against the sweep's headline cells (gap of the IQM J from the paper's
    start, success over the random starts), with the planner's own terminal errors where a miss is near them."""
    targets = {("car", 1.0): (0.02, 0.98), ("quadcopter", 199.0): (0.10, 0.95)}
    parts = []
    for (system, ratio), (gap_max, success_min) in targets.items():
        r = _cell_row(rows, system, ratio, "dagger")
        if r is None:
            parts.append(f"{system} at {_fmt_ratio(ratio)}: no DAgger run finished yet")
            continue
        ok_gap, ok_success = r["gap_to_bo_ddp"] <= gap_max, r["success_random"] >= success_min
        verdict = "met" if ok_gap and ok_success else "missed"
        text = (f"{system} at {_fmt_ratio(ratio)} (J within {100 * gap_max:.0f} %, success ≥ {100 * success_min:.0f} %): "
                f"**{verdict}** over {r['seeds']} seeds — J {100 * r['gap_to_bo_ddp']:+.2f} %, success "
                f"{100 * r['success_random']:.0f} %")
        cell = _adopted_study(results, system, ratio)
        ci = r.get("success_random_wilson95")
        check = results / "success_check" / cell.name / "check.json"   # experiments/success_check.py
        if ok_success and ci is not None and ci[0] < success_min:   # met by the point estimate only
            text += (f" [95 % interval {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %"
                     + (f"; {_fresh_starts(_json(check), success_min)}]" if check.exists() else
                        f": its lower end is below the target, so {r['seeds']} seeds × their random starts do not "
                        "tell this success rate from one just short of it]"))
        if ok_success and "-tube" in cell.name:
            text += " (every seed fit inside the expert's tube)"
        if not ok_success:
            text += f", {100 * (success_min - r['success_random']):.0f} points short"
            if (cell / "study.json").exists():   # a seed that never succeeds, apart from the near misses
                per_seed = _json(cell / "study.json")["success_per_seed"]
                failed, rest = [x for x in per_seed if x == 0], [x for x in per_seed if x > 0]
                if failed and rest:
                    text += (f"; {len(failed)} of the {len(per_seed)} seeds never succeed{'s' if len(failed) == 1 else ''}"
                             f", the others reach {100 * min(rest):.0f}-{100 * max(rest):.0f} %")
            if (cell / "reference.json").exists():
                e = _json(cell / "reference.json")["terminal_error_random"]
                tried = ("16 rounds instead of 8, refits, and every seed trained with fit_tube (this study: "
                         f"{cell.name})" if "-tube" in cell.name else "16 rounds instead of 8, refits; next: `--fit-tube`")
                text += (f"; the planner itself ends {min(e):.3f}-{max(e):.3f} from the target, so the criterion asks "
                         f"the learner to end within ~0.01 of where the planner ends (tried: {tried}; the comparison "
                         "page has the rest)")
        parts.append(text)
    return "DAgger's targets (issue 18): " + "; ".join(parts) + "."


def _finished_searches(results: Path, pattern: str = "*") -> list[Path]:
    """results/tuning/<pattern>/search.json of the searches that have ended (experiments/tune.py records
    `finished`; a record made before it did is of a search that was committed when it ended)."""
    return [f for f in sorted((results / "tuning").glob(f"{pattern}/search.json")) if _json(f).get("finished", True)]


def tuning_summary(results: Path) -> str:
    """One row per hyperparameter search (results/tuning/<algo>-<system>-<ratio>/search.json and its trials'
    config.json): trials by state, env steps per trial, the best trial's objective and J from the paper's
    start against the planner's J* there (the sweep's plan row), and its settings."""
    lines = ["| search | trials: completed / pruned / failed | env steps per trial | best trial | its mean J over the "
             "tuning starts | its J from the paper's start (BO-DDP J*) | best settings |",
             "|---|---|---:|---:|---:|---|---|"]
    rows = _json(results / "compare" / "comparison.json")
    for search in _finished_searches(results):
        record, name = _json(search), search.parent.name
        algo, system, ratio = name.rsplit("-", 2)   # algo may hold a dash: sbx-sac-car-1
        states = [t["state"] for t in record["trials"]]
        best = record["best"]
        if best is None:   # no trial completed yet
            lines.append(f"| {algo.upper()}, {system} at w_t/w_e = {ratio} | 0 / {states.count('PRUNED')} / "
                         f"{states.count('FAIL')} | | | | | |")
            continue
        config = _json(search.parent / "trials" / f"trial_{best['number']}" / "config.json")
        plan = _cell_row(rows, system, float(ratio), "bo-ddp-open_loop")
        J_star = f" ({plan['J_fixed_iqm']:.5g})" if plan else ""
        settings = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in best["params"].items())
        repeats = sum("repeat_of" in t for t in record["trials"])   # re-ran earlier settings: not counted
        lines.append(f"| {algo.upper()}, {system} at w_t/w_e = {ratio} | {states.count('COMPLETE')} / "
                     f"{states.count('PRUNED')} / {states.count('FAIL')}"
                     + (f" ({repeats} repeat{'s' * (repeats == 1)} earlier settings)" if repeats else "")
                     + f" | {config['timesteps']:,} | {best['number']} | "
                     f"{best['J']:.4g} | {best['J_fixed']:.4g}{J_star} | {settings} |")
    return "\n".join(lines) + "\n"


def _curve(run: Path) -> dict[int, float]:
    """A learner run's evaluations (evaluations.npz): env steps → mean J (= −return) from the paper's start."""
    import numpy as np

    e = np.load(run / "evaluations.npz")
    return {int(t): float(-np.mean(r)) for t, r in zip(e["timesteps"], e["results"])}


def _g(v: float) -> str:
    """A J in prose: 2388, 7.7e5."""
    if v < 1e4:
        return f"{v:.0f}"
    mantissa, exponent = f"{v:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def offpolicy_tuning(results: Path) -> str:
    """The off-policy searches' best trials against the planner's J* and, where one was run, the entry they
    replaced at the same env steps (its run in results/rl_long/<cell>/<algo>-untuned; the evaluations either
    side where it has none there): the comparison page's prose."""
    rows = _json(results / "compare" / "comparison.json")
    lines = []
    for search in _finished_searches(results, "sbx-*"):
        record, name = _json(search), search.parent.name
        algo, system, ratio = name.rsplit("-", 2)
        if record["best"] is None:
            continue
        best = record["best"]
        steps = _json(search.parent / "trials" / f"trial_{best['number']}" / "config.json")["timesteps"]
        plan = _cell_row(rows, system, float(ratio), "bo-ddp-open_loop")
        text = (f"- {algo.upper()}, {system} at w_t/w_e = {ratio}: best trial {best['number']} ends at J = "
                f"{_g(best['J_fixed'])} from the paper's start after {steps:,} env steps")
        if plan:
            text += f", {best['J_fixed'] / plan['J_fixed_iqm']:.0f}× BO-DDP's {plan['J_fixed_iqm']:.4g}"
        old = results / "rl_long" / f"{system}-{ratio}" / f"{algo}-untuned" / "seed_0"
        if (old / "evaluations.npz").exists():
            curve = _curve(old)
            below, above = [t for t in curve if t < steps], [t for t in curve if t > steps]
            near = [steps] if steps in curve else [max(below)] * bool(below) + [min(above)] * bool(above)
            text += ("; the entry it replaced was at J = " + " and ".join(f"{_g(curve[t])} ({t // 1000}k steps)"
                                                                          for t in near)
                     + f" of its run (`results/rl_long/{system}-{ratio}/{algo}-untuned`)")
        lines.append(text + ".")
    return "\n".join(lines) + "\n"


def shaping_quad(results: Path) -> str:
    """The quadcopter's shaped PPO run (results/rl_long/quadcopter-199/ppo-shaped) against the sweep's unshaped
    seeds at the shaped run's last step: the RL notes' shaping paragraph."""
    shaped = _curve(results / "rl_long" / "quadcopter-199" / "ppo-shaped" / "seed_0")
    end = max(shaped)
    best = min(shaped, key=shaped.get)
    sweep = results / "compare" / "quadcopter" / "199" / "ppo"
    plain = {p.name: _curve(p)[end] for p in sorted(sweep.glob("seed_*"))   # finished seeds only (eval.json):
             if (p / "eval.json").exists() and end in _curve(p)}            # a fresh checkout's block
    text = (f"Shaped (seed 0, {end / 1e6:g}M steps): J = {_g(shaped[end])} from the paper's start at the end, best "
            f"{_g(shaped[best])} at {best / 1e6:g}M, worst evaluation {_g(max(shaped.values()))}. The sweep's unshaped "
            f"seeds after the same {end / 1e6:g}M steps (J, and the shaped run's J over it): "
            + ", ".join(f"seed {k.split('_')[1]} {_g(v)} ({shaped[end] / v:.2g}×)" for k, v in plain.items()))
    return text + ".\n"


def dagger_misses(results: Path, cell: str = "quadcopter-199", tol: float = 0.1, near: float = 0.02) -> str:
    """Where a DAgger cell's successes are lost: per finished seed, the random starts whose terminal error is
    at or above `tol`, how many of those are within `near` of it (a miss by a hair, where the planner's own
    error from the same start is just under `tol`) and the median of learner − planner terminal error."""
    import numpy as np

    d = results / "dagger" / cell
    planner = np.array(_json(d / "reference.json")["terminal_error_random"])
    lines = [f"Misses of the success criterion (terminal error < {tol:g}) by seed, over the {len(planner)} random "
             f"starts (BO-DDP's own terminal errors there: {planner.min():.3f}-{planner.max():.3f}):", "",
             "| seed | misses | of which below " + f"{tol + near:g}" + " | the others' errors | learner − planner "
             "terminal error: median |", "|---:|---:|---:|---|---:|"]
    for seed in sorted((p for p in d.glob("seed_*") if (p / "final_eval.json").exists()),
                       key=lambda p: int(p.name.split("_")[1])):
        learner = np.array(_json(seed / "final_eval.json")["terminal_error_random"])
        miss = learner[learner >= tol]
        others = np.sort(miss[miss >= tol + near])
        far = (", ".join(f"{e:.2f}" for e in others) or "—") if len(others) <= 6 else \
            f"{len(others)} from {others[0]:.2f} to {others[-1]:.2f}, median {np.median(others):.2f}"
        lines.append(f"| {seed.name.split('_')[1]} | {len(miss)} | {int(np.sum(miss < tol + near))} | {far} | "
                     f"{np.median(learner - planner):+.4f} |")
    return "\n".join(lines) + "\n"


def dagger_cost(results: Path, cell: str = "quadcopter-199") -> str:
    """What one DAgger seed of a cell costs (results/dagger/<cell>/seed_*/result.json): the training seconds
    (labels, the planner's share of them, and the fits) per finished seed, mean and range, in CPU-hours."""
    import numpy as np

    runs = [_json(p) for p in sorted((results / "dagger" / cell).glob("seed_*/result.json"))]
    if not runs:
        return f"No DAgger seed of {cell} has finished.\n"
    wall = np.array([r["train_wall_s"] for r in runs]) / 3600
    expert = np.array([r["expert_cpu_s"] for r in runs]) / 3600
    return (f"A {cell.split('-')[0]} DAgger seed costs ~{wall.mean():.1f} CPU-hours ({len(runs)} "
            f"{'run' if len(runs) == 1 else 'runs'}: {wall.min():.1f}-{wall.max():.1f}; the planner's labels "
            f"{np.sum(expert) / np.sum(wall):.0%} of it, the rest rollouts and fits).\n")


def sweep_dagger_cells(results: Path) -> tuple[tuple[str, str], ...]:
    """The cells outside issue 18's headline ones (rl_vs_ddp.HEADLINE, whose DAgger seeds are the studies')
    with DAgger seeds of the sweep's own (results/compare/<system>/<ratio>/dagger/seed_*/rounds.json), as
    (system, ratio directory) by system, then ratio."""
    from experiments.rl_vs_ddp import HEADLINE

    found = {(f.parents[3].name, f.parents[2].name)
             for f in (results / "compare").glob("*/*/dagger/seed_*/rounds.json")}
    return tuple(sorted((c for c in found if (c[0], float(c[1])) not in HEADLINE),
                        key=lambda c: (c[0], float(c[1]))))


def dagger_sweep_seeds(results: Path, cells: tuple[tuple[str, str], ...] | None = None) -> str:
    """The DAgger seeds the sweep trained itself (results/compare/<system>/<ratio>/dagger/seed_*: rounds.json,
    result.json, eval.json) in `cells` (default: sweep_dagger_cells), one row per finished seed: its rounds
    and labels, J from the paper's start after round 0, at its highest and after the last round (the
    planner's J beside it), issue 18.3's plateau rule on that curve as the sweep's table counts it
    (flat_at_end), success over the sweep's 50 random starts, the last round's share of converged labels and
    its fit error (mean squared, normalized actions), and what the seed cost: process CPU-hours (labels in
    worker processes included) where recorded, and wall minutes."""
    import numpy as np

    from experiments.rl_vs_ddp import flat_at_end   # the sweep table's own plateau count, seed by seed

    def j(v: float) -> str:          # 5 significant digits near the planner's J, short exponents far off it
        return _sig(v, 5) if v < 1e4 else _g(v)

    lines = ["| cell | seed | rounds | labels | J, paper's start: round 0 → highest → last (planner) | flat | "
             "success, 50 random starts | last round: labels converged | fit MSE | CPU-hours | wall [min] |",
             "|---|---:|---:|---:|---|---|---:|---:|---:|---:|---:|"]
    for system, ratio in sweep_dagger_cells(results) if cells is None else cells:
        cell = results / "compare" / system / ratio
        planner = cell / "bo-ddp-open_loop" / "seed_0" / "eval.json"
        J_star = -_json(planner)["fixed_start"]["return_mean"] if planner.exists() else float("nan")
        name = f"{system}, {_fmt_ratio(float(ratio))}"
        seeds = sorted((cell / "dagger").glob("seed_*/result.json"), key=lambda p: int(p.parent.name[5:]))
        for f in seeds:
            run = f.parent
            rounds, res, ev = (_json(run / n) for n in ("rounds.json", "result.json", "eval.json"))
            J = np.array([r["J_fixed"] for r in rounds])
            flat = {True: "yes", False: "no", None: "-"}[flat_at_end(run)]
            last = rounds[-1]
            cpu = f"{res['train_cpu_s'] / 3600:.2f}" if res.get("train_cpu_known") else "-"
            lines.append(f"| {name} | {res['seed']} | {res['rounds']} | {res['labels']:,} | {j(J[0])} → "
                         f"{j(J.max())} → {j(J[-1])} ({j(J_star)}) | {flat} | "
                         f"{100 * ev['random_start']['success_rate']:.0f} % | "
                         f"{100 * last['labels_converged']:.0f} % | {last['final_mse']:.2g} | {cpu} | "
                         f"{res['train_wall_s'] / 60:.0f} |")
            name = ""
    return ("\n".join(lines) + "\n\nCPU-hours: the run's processes, its labelling workers included (- where the "
            "run predates that record); success over the sweep's 50 common random starts; the planner's J is its "
            "open-loop plan's from the paper's start.\n")


QUAD0_RAISE = (("the sweep's run (16 rounds)", "compare/quadcopter/0/dagger/seed_4"),
               ("the same run raised to 24 rounds", "dagger_raised/quadcopter-0/seed_4"))


CAR0_RAISE = tuple(row for seed in (3, 4) for row in (
    (f"seed {seed}: the sweep's run (8 rounds)", f"compare/car/0/dagger/seed_{seed}"),
    (f"seed {seed}: trained again, today's labels (8 rounds)", f"dagger_raised/car-0/retrained_seed_{seed}"),
    (f"seed {seed}: that run raised to 12 rounds", f"dagger_raised/car-0/seed_{seed}")))


CAR_INF_SMOOTH = (("the sweep's seed 0 (the env's own expert, w_e = 0)", "compare/car/inf/dagger/seed_0"),
                  ("seed 0 with the smoothed expert w_e = 0.01", "dagger/car-inf-expertwe0.01/seed_0"))


def dagger_rounds_side_by_side(results: Path, runs=CAR_INF_SMOOTH, tol: float = 0.1) -> str:
    """DAgger runs of one cell round by round (each run directory's rounds.json): J from the paper's start
    (deterministic, so comparable between runs whatever their in-training evaluations), the share of the
    round's new labels that converged and the fit's final error; then each finished run's success over its
    random starts (_final_eval: a study's final_eval.json or the sweep's eval.json, the same 50 starts)."""
    import numpy as np

    rounds = [_json(results / rel / "rounds.json") if (results / rel / "rounds.json").exists() else []
              for _, rel in runs]
    head = "| round | " + " | ".join(f"{name}: J, labels converged, fit MSE" for name, _ in runs) + " |"
    lines = [head, "|---:|" + "---|" * len(runs)]
    for r in range(max(len(x) for x in rounds)):
        cells = [f"{_sig(x[r]['J_fixed'], 4)}, {100 * x[r]['labels_converged']:.0f} %, {x[r]['final_mse']:.2g}"
                 if r < len(x) else "" for x in rounds]
        lines.append(f"| {r} | " + " | ".join(cells) + " |")
    finals = []
    for _, rel in runs:
        final = _final_eval(results / rel)
        finals.append("not finished" if final is None else
                      f"J {_sig(final[0], 4)}, success {100 * np.mean(np.asarray(final[1]) < tol):.0f} % "
                      f"of {len(final[1])}")
    lines.append("| final policy: J from the paper's start, success over the random starts | "
                 + " | ".join(finals) + " |")
    return "\n".join(lines) + "\n"


SEED7_RUNS = (("the study's run (16 rounds)", "dagger/quadcopter-199/seed_7"),
              ("the same run raised to 24 rounds", "dagger_raised/quadcopter-199/seed_7"),
              ("trained again with fit_tube 2 (16 rounds)", "dagger/quadcopter-199-tube2/seed_7"))


def _final_eval(run: Path) -> tuple[float, list] | None:
    """(J from the paper's start, terminal errors over the random starts) of a finished DAgger run: a study's
    final_eval.json (the study's starts) or the sweep's eval.json (its common starts); None if unfinished."""
    if (run / "final_eval.json").exists():
        ev = _json(run / "final_eval.json")
        return ev["J_fixed"], ev["terminal_error_random"]
    if (run / "eval.json").exists():
        ev = _json(run / "eval.json")
        return -ev["fixed_start"]["return_mean"], ev["random_start"]["terminal_errors"]
    return None


def dagger_seed_runs(results: Path, runs=SEED7_RUNS, tol: float = 0.1) -> str:
    """One DAgger seed trained in other ways (each run directory's rounds.json and its final evaluation,
    _final_eval): rounds, J from the paper's start, success over the 50 random starts, plateau. Also a sweep
    seed that was not flat and the same run continued for more rounds (issue 18.3's raise)."""
    import numpy as np

    from planners.rl.dagger import rounds_curve
    from planners.rl.stats import plateau

    lines = ["| run | rounds | J from the paper's start | success over the 50 random starts | terminal error, median "
             "| flat at the end |", "|---|---:|---:|---:|---:|---|"]
    for name, rel in runs:
        d = results / rel
        final = _final_eval(d)
        if final is None:
            lines.append(f"| {name} | not finished | | | | |")
            continue
        J_fixed, err = final[0], np.asarray(final[1])
        rounds = _json(d / "rounds.json")
        flat = plateau(*rounds_curve(rounds))["flat"]
        lines.append(f"| {name} | {rounds[-1]['round']} | {J_fixed:.6g} | {100 * np.mean(err < tol):.0f} % | "
                     f"{np.median(err):.3f} | {'too short to tell' if flat is None else 'yes' if flat else 'no'} |")
    return "\n".join(lines) + "\n"


def dagger_same_start(results: Path, a: str = "quadcopter-199", b: str = "quadcopter-199-tube2") -> str:
    """Whether two DAgger studies' seeds began from the same round 0 (results/dagger/<a>, <b>: rounds.json).
    Round 0 (behaviour cloning on the expert's episodes from random starts) does not depend on the variant
    options (fit_tube keeps all of round 0's labels), so for a seed in both studies a different round 0
    means its expert or fit changed between the two runs (another code version), not the variant."""
    rows = []
    for rounds_a in sorted((results / "dagger" / a).glob("seed_*/rounds.json"), key=lambda f: int(f.parent.name[5:])):
        rounds_b = results / "dagger" / b / rounds_a.parent.name / "rounds.json"
        if not (rounds_b.parent / "final_eval.json").exists():   # finished seeds only (the committed ones)
            continue
        r0a, r0b = _json(rounds_a)[0], _json(rounds_b)[0]
        same = r0a["J_fixed"] == r0b["J_fixed"] and r0a["final_mse"] == r0b["final_mse"]
        rows.append(f"| {rounds_a.parent.name[5:]} | {r0a['J_fixed']:.6g} | {r0b['J_fixed']:.6g} | "
                    f"{'yes' if same else 'no'} |")
    if not rows:
        return f"No seed is in both {a} and {b} yet.\n"
    return "\n".join([f"| seed | round 0: J from the paper's start, {a} | the same, {b} | the same round 0 |",
                      "|---:|---:|---:|---|", *rows]) + "\n"


def learners_vs_planner(results: Path, cell: str) -> str:
    """Issue 18.6's "if a learner beats BO-DDP anywhere, say so", from a trained off-nominal table
    (results/rl_robustness/trained/<cell>/rl_robustness.json): per plant, every learner whose J (the IQM
    over its training seeds, so that one collapsed seed neither hides nor makes a win) is below that of a
    BO-DDP mode (open loop, feedback, MPC) on the same plant, with its success and terminal error there;
    then the plants where none is."""
    rows = _json(results / "rl_robustness" / "trained" / cell / "rl_robustness.json")
    if any("J_iqm" not in r or "terminal_error_iqm" not in r for r in rows):
        raise ValueError(f"results/rl_robustness/trained/{cell}: made before the table had the J and terminal-error "
                         "IQMs over training seeds; remake it (experiments/rl_robustness.py --runs ..., "
                         "docs/comparison.md)")
    modes = ("open_loop", "feedback", "mpc")
    plants = list(dict.fromkeys(r["plant"] for r in rows))
    lines, clean, under_mpc = [], [], []
    for plant in plants:
        here = [r for r in rows if r["plant"] == plant]
        planner = {r["contender"].removeprefix("bo-ddp-"): r["J_iqm"] for r in here
                   if r["contender"].startswith("bo-ddp-")}
        found = []
        for r in here:
            if r["contender"].startswith("bo-ddp-"):
                continue
            J = r["J_iqm"]
            below = [m for m in modes if m in planner and J < planner[m]]
            if "mpc" in below:
                under_mpc.append(f"{r['contender']} ({plant})")
            if below:
                seeds = f" ({r['training_seeds']} seeds)" if r.get("training_seeds") else ""
                found.append(f"{r['contender']}{seeds}: J IQM {J:.4g} below the plan's " + ", ".join(
                    f"{m.replace('_', '-')} {planner[m]:.4g}" for m in below)
                    + f"; success {100 * r['success_rate']:.0f} %, terminal error IQM {r['terminal_error_iqm']:.3g}"
                    + (f" (the MPC's {next(x['terminal_error_iqm'] for x in here if x['contender'] == 'bo-ddp-mpc'):.3g})"
                       if "mpc" in planner else ""))
        if found:
            lines.append(f"- **{plant}**: " + "; ".join(found) + ".")
        else:
            clean.append(plant)
    if clean:
        lines.append(f"- No learner's J IQM is below any BO-DDP mode's on: {', '.join(clean)}.")
    lines.append(f"- Below the MPC's J: {', '.join(under_mpc) if under_mpc else 'no learner on any plant'}.")
    return "\n".join(lines) + "\n"


def plan_summary(results: Path) -> str:
    """Where the comparison's estimated CPU-hours go (results/compare/plan.json, `rl_vs_ddp.py --plan
    --plan-out results/compare`): the total against issue 18's ~25 CPU-hours, the headline cells' PPO, the
    quadcopter's DAgger and the off-policy learners."""
    p = _json(results / "compare" / "plan.json")
    rows, total, left = p["rows"], p["total_cpu_h"], p["left_cpu_h"]

    def part(keep) -> float:
        return sum(r["cpu_h"] for r in rows if keep(r) and not r.get("deferred"))

    ppo = part(lambda r: r["contender"] == "ppo" and (r["system"], r["ratio"]) in (("car", "1"), ("quadcopter", "199")))
    dagger = part(lambda r: r["contender"] == "dagger" and r["system"] == "quadcopter")
    off = part(lambda r: r["contender"] in ("sbx-sac", "sbx-td3", "sac", "td3", "sbx-tqc", "bc-sac"))
    deferred = [r for r in rows if r.get("deferred")]
    cells = len({r["ratio"] for r in rows if r["contender"] == "dagger" and r["system"] == "quadcopter"
                 and not r.get("deferred")})
    text = (f"The plan comes to {total:.0f} CPU-hours ({left:.0f} still to run), {total / 25:.1f} times the issue's "
            f"~25: PPO at 5M steps × 10 seeds in the two headline cells is {ppo:.0f} of them, DAgger on the "
            f"quadcopter (its {cells} planned cells) {dagger:.0f}, SAC, TD3 and BC-seeded SAC in the headline cells "
            f"{off:.0f}.")
    if deferred:
        text += (f" Left out by decision and not in that total (~{p['deferred_cpu_h']:.0f} CPU-hours "
                 "more): " + "; ".join(f"{r['system']} {r['ratio']} {r['contender']} ({r['deferred']})"
                                       for r in deferred) + ".")
    return text + "\n"


def zoo_summary(results: Path) -> str:
    """The zoo's outcome in one paragraph: targets met, the misses by name and gap, the flagged plans."""
    from benchmarks.zoo import targets_met

    z = _json(results / "zoo" / "zoo.json")
    s, rows = z["summary"], z["rows"]

    def why(r: dict) -> str:
        gap = "no IPOPT optimum" if math.isnan(r["gap"]) else f"{100 * r['gap']:+.2f} %"
        return f"{r['system']} {_fmt_ratio(r['ratio'])} {r['case']} ({gap}{'' if r['bo_ddp']['converged'] else ', not converged'})"

    misses = [why(r) for r in rows if not targets_met(r)]
    text = (f"**{s['met']} of {s['cases']} cases meet the target** ({s['converged']} converged; {s['below_ipopt']} end "
            f"below the best IPOPT optimum). Median iterations at finite ratios: "
            f"{s['median_iterations_finite']:g} for a whole solve (all cold starts), "
            f"{s['median_iterations_per_start_finite']:.0f} per start (target ≤ 200).")
    if misses:
        text += f" Misses: {'; '.join(misses)}."
    if s.get("ipopt_unsolved"):
        text += (f" IPOPT stopped without success (wall time or iterations) at its best guess at "
                 f"{len(s['ipopt_unsolved'])} case{'s' if len(s['ipopt_unsolved']) != 1 else ''}: "
                 f"{', '.join(s['ipopt_unsolved'])}; there the reference is weak.")
    if s.get("nlp_optimum_inaccurate"):
        text += (f" IPOPT's optimum is not the physical one (integration error †) at "
                 f"{len(s['nlp_optimum_inaccurate'])} case{'s' if len(s['nlp_optimum_inaccurate']) != 1 else ''}: "
                 f"{', '.join(s['nlp_optimum_inaccurate'])}.")
    return text + "\n"


def rl_throughput(results: Path) -> str:
    """The learners' training throughput (benchmarks/rl_throughput.py) with a line naming the learners whose
    YAML entry has changed since it was measured: their rates are for settings no longer trained with."""
    from benchmarks.rl_throughput import stale_settings

    d = results / "rl_throughput"
    text = _md(d / "rl_throughput.md")
    stale = stale_settings(_json(d / "rl_throughput.json"))
    if stale:
        text += (f"\n**Stale for {', '.join(stale)}**: their YAML entries' batch size, networks or update schedule "
                 "have changed since this was measured (the last column is what was measured); re-run "
                 "`python benchmarks/rl_throughput.py` on an idle machine.\n")
    return text


def mpc_heavy_tail(results: Path) -> str:
    """The quadcopter at w_t/w_e = ∞ under noise σ = 0.01 over 100 noise seeds (results/mpc/quadcopter_inf_100seeds)
    beside the 20-seed figures of the main MPC table: closed-loop J and its gap to the full-solve MPC only (that
    run's re-plan times were taken on a loaded machine and are not the table's)."""
    case = _json(results / "mpc" / "quadcopter_inf_100seeds" / "mpc.json")["cases"][0]
    small = next((c for c in _json(results / "mpc" / "mpc.json")["cases"] if c["env_id"] == case["env_id"]
                  and c["ratio"] == case["ratio"] and c["noise"] == case["noise"]), None)
    seeds = small["episodes"] if small else "—"
    lines = [f"Quadcopter, w_t/w_e = ∞, σ = {case['noise']:g}: mean closed-loop J over {case['episodes']} noise seeds "
             f"(the same draws for every contender) and its gap to the full-solve MPC, paired bootstrap 95 % interval; "
             f"beside it the {seeds}-seed figure of the table above.", "",
             f"| contender | J ({case['episodes']} seeds) | gap | gap, {seeds} seeds |", "|---|---:|---:|---:|"]
    for name, row in case["contenders"].items():
        lo, hi = row["gap_ci"]
        other = small["contenders"].get(name) if small else None
        was = "—" if other is None else (f"{100 * other['gap']:+.2f} % [{100 * other['gap_ci'][0]:+.2f}, "
                                         f"{100 * other['gap_ci'][1]:+.2f}]")
        gap = "(reference)" if name == "full" else f"{100 * row['gap']:+.2f} % [{100 * lo:+.2f}, {100 * hi:+.2f}]"
        lines.append(f"| {name} | {row['J_mean']:.4f} | {gap} | {'(reference)' if name == 'full' else was} |")
    return "\n".join(lines) + "\n"


BLOCKS: dict[str, Callable[[Path], str]] = {
    "zoo": lambda r: _md(r / "zoo" / "zoo.md"),
    "zoo-summary": zoo_summary,
    "zoo-variants": lambda r: _md(r / "zoo" / "variants.md"),
    "horizon": lambda r: _md(r / "horizon" / "horizon.md"),
    "mpc": lambda r: _md(r / "mpc" / "mpc.md"),
    "mpc-heavy-tail": mpc_heavy_tail,
    "mpc-check": lambda r: _md(r / "mpc" / "check" / "mpc.md"),
    "rl-throughput": rl_throughput,
    "offpolicy-tuning": offpolicy_tuning,
    "shaping-quad": shaping_quad,
    "dagger-quad-misses": dagger_misses,
    "dagger-quad-cost": dagger_cost,
    "dagger-quad-seed7": dagger_seed_runs,
    "dagger-sweep-seeds": dagger_sweep_seeds,
    "dagger-quad0-raise": lambda r: dagger_seed_runs(r, QUAD0_RAISE),
    "dagger-car0-raise": lambda r: dagger_seed_runs(r, CAR0_RAISE),
    "dagger-car-inf-smooth": dagger_rounds_side_by_side,
    "dagger-car-inf-smooth-study": lambda r: _md(r / "dagger" / "car-inf-expertwe0.01" / "study.md"),
    "tau-labels": lambda r: _md(r / "dagger" / "tau_labels" / "tau_labels.md"),
    "dagger-quad-tube2": lambda r: _md(r / "dagger" / "quadcopter-199-tube2" / "study.md"),
    "dagger-quad-tube2-misses": lambda r: dagger_misses(r, cell="quadcopter-199-tube2"),
    "dagger-quad-same-start": dagger_same_start,
    "dagger-quad-fresh-starts": lambda r: _md(r / "success_check" / "quadcopter-199-tube2" / "check.md"),
    "dagger-label-check": lambda r: _md(r / "dagger" / "label_check" / "label_check.md"),
    "dagger-label-audit": lambda r: _md(r / "dagger" / "label_check" / "audit_quadcopter-199-tube2.md"),
    "dagger-refit": lambda r: "\n".join(_md(f) for f in sorted((r / "dagger_refit").glob("*/refit.md"))),
    "learners-vs-planner-car": lambda r: learners_vs_planner(r, "car-1"),
    "learners-vs-planner-quad": lambda r: learners_vs_planner(r, "quadcopter-199"),
    "obstacles": lambda r: _md(r / "obstacles" / "obstacles.md"),
    "state-constraints": lambda r: _md(r / "obstacles" / "state_constraints.md"),
    "obstacle-margin": lambda r: _md(r / "obstacles" / "margin.md"),
    "mpc-acceptance": lambda r: _md(r / "mpc" / "acceptance.md"),
    "discretization": lambda r: _md(r / "zoo" / "discretization.md"),
    "zoo-fine": lambda r: _md(r / "zoo" / "zoo_fine.md"),
    "table2acc": lambda r: _md(r / "car" / "solve.md", drop_title=True),
    "table3": lambda r: _md(r / "quad" / "solve.md", drop_title=True),
    "table1": lambda r: _md(r / "paper" / "table1.md"),
    "table1-summary": table1_summary,
    "reseed": reseed_ablation,
    "stopping": stopping_ablation,
    "robustness": lambda r: _md(r / "robustness" / "robustness.md"),
    "envstep": lambda r: _md(r / "env_step.md"),
    "rl-defaults": lambda r: _md(r / "rl_defaults" / "defaults.md"),
    "rl-long": lambda r: _md(r / "rl_long" / "long_runs.md"),
    "gain-supervision": lambda r: _md(r / "dagger" / "gain_supervision" / "gain_supervision.md"),
    "compare-plan": lambda r: _md(r / "compare" / "plan.md"),
    "compare": lambda r: _md(r / "compare" / "comparison.md"),
    "dagger-car": lambda r: _md(r / "dagger" / "car-1" / "study.md"),
    "dagger-quad": lambda r: _md(r / "dagger" / "quadcopter-199" / "study.md"),
    "efficiency-car": lambda r: _md(r / "sample_efficiency" / "car-1" / "efficiency.md"),
    "efficiency-quad": lambda r: _md(r / "sample_efficiency" / "quadcopter-199" / "efficiency.md"),
    "rl": lambda r: _md(r / "rl" / "comparison.md"),
    "rl-best": lambda r: best_learners(r, "car", "rl"),
    "rlquad": lambda r: _md(r / "rl_quadcopter" / "comparison.md"),
    "rlquad-best": lambda r: best_learners(r, "quadcopter", "rl_quadcopter"),
    "rlrobust": lambda r: _md(r / "rl_robustness" / "rl_robustness.md"),
    "rlrobust-trained-car": lambda r: _md(r / "rl_robustness" / "trained" / "car-1" / "rl_robustness.md"),
    "rlrobust-trained-quad": lambda r: _md(r / "rl_robustness" / "trained" / "quadcopter-199" / "rl_robustness.md"),
    "dagger-noise-car": dagger_noise_car,
    "reproduce": lambda r: "Table II (car), as the paper lays it out, with the NLP optimum as a third row:\n\n"
                           + _md(r / "paper" / "table2.md", drop_title=True)
                           + "\nTable III (quadcopter):\n\n" + _md(r / "paper" / "table3.md", drop_title=True)
                           + "\nTable I (`results/paper/table1.md`):\n\n" + _md(r / "paper" / "table1.md")
                           + "\nPast the paper — fixed-rate (50 Hz) execution of the uneven car plan, tracked with the "
                             "DDP feedback on the exact plant; and a warm-started time horizon (U and 𝒯 from a coarser "
                             "N/2 solve with each step split in two, or from the neighbouring ratio):\n\n"
                           + _md(r / "paper" / "beyond.md"),
    "warm-horizon": warm_horizon_summary,
    "headline-optimality": headline_optimality,
    "headline-speed": headline_speed,
    "headline-rl": headline_rl,
    "stay-put": stay_put,
    "raises": raises,
    "raises-summary": raises_summary,
    "plateau-readings": plateau_readings,
    "comparison-in-short": comparison_in_short,
    "tuning": tuning_summary,
    "compare-plan-summary": plan_summary,
}

# figures the docs show, copied from the result files that experiments write (docs/ must be self-contained
# for `mkdocs build --strict`); `python -m experiments.blocks` refreshes them, tests/test_blocks.py checks them
FIGURES = {"docs/img/dagger_car-1_rounds.png": "results/dagger/car-1/rounds.png",
           "docs/img/zoo_gaps.png": "results/zoo/gaps.png",
           "docs/img/dagger_quadcopter-199_rounds.png": "results/dagger/quadcopter-199/rounds.png",
           "docs/img/dagger_quadcopter-199-tube2_rounds.png": "results/dagger/quadcopter-199-tube2/rounds.png",
           "docs/img/horizon.png": "results/horizon/horizon.png",
           "docs/img/obstacles.png": "results/obstacles/obstacles.png",
           "docs/img/obstacles_front.png": "results/obstacles/front.png",
           "docs/img/rl_defaults_learning_curves.png": "results/rl_defaults/learning_curves.png",
           "docs/img/rl_long.png": "results/rl_long/long_runs.png",
           "docs/img/compare_learning_curves.png": "results/compare/learning_curves.png",
           "docs/img/compare_profiles.png": "results/compare/profiles.png",
           "docs/img/rl_quadcopter_learning_curves.png": "results/rl_quadcopter/learning_curves.png",
           "docs/img/rl_robustness_rl_robustness.png": "results/rl_robustness/rl_robustness.png",
           "docs/robustness.png": "results/robustness/robustness.png",
           "docs/img/efficiency_car-1.png": "results/sample_efficiency/car-1/efficiency.png",
           "docs/img/efficiency_quadcopter-199.png": "results/sample_efficiency/quadcopter-199/efficiency.png",
           "docs/img/rl_robustness_trained_car-1.png": "results/rl_robustness/trained/car-1/rl_robustness.png",
           "docs/img/rl_robustness_trained_quadcopter-199.png":
               "results/rl_robustness/trained/quadcopter-199/rl_robustness.png"}


def sync_figures(root: Path = ROOT) -> list[str]:
    """Copy every figure of FIGURES whose source differs; returns the copied destinations."""
    import shutil

    copied = []
    for dest, source in FIGURES.items():
        d, s_ = root / dest, root / source
        if s_.exists() and (not d.exists() or d.read_bytes() != s_.read_bytes()):
            d.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(s_, d)
            copied.append(dest)
    return copied


def render(text: str, results: Path = ROOT / "results") -> tuple[str, list[str]]:
    """(text with every known block regenerated, names of blocks whose content changed). Unknown block
    names raise KeyError: a page must not carry a block nobody can regenerate."""
    changed: list[str] = []

    def fill(m: re.Match) -> str:
        name = m.group("name")
        if name not in BLOCKS:
            raise KeyError(f"unknown generated block {name!r}; known: {sorted(BLOCKS)}")
        body = BLOCKS[name](results)
        if body != m.group("body"):
            changed.append(name)
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(fill, text), changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="+", type=Path)
    parser.add_argument("--check", action="store_true", help="only report stale blocks (exit 1 if any)")
    parser.add_argument("--results", type=Path, default=ROOT / "results")
    args = parser.parse_args(argv)
    stale = []
    for page in args.pages:
        new, changed = render(page.read_text(), args.results)
        stale += [f"{page}: {name}" for name in changed]
        if changed and not args.check:
            page.write_text(new)
    if not args.check:
        stale += [f"figure {d}" for d in sync_figures()]
    for line in stale:
        print(("stale " if args.check else "updated ") + line)
    return 1 if (stale and args.check) else 0


if __name__ == "__main__":
    sys.exit(main())
