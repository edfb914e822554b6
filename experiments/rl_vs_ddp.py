"""RL against BO-DDP on the same reward: PPO, SAC, TD3 (SB3 or sbx), TQC, BC, BC-seeded SAC and DAgger vs BO-DDP open loop/feedback/MPC.

One restartable sweep: each (system, ratio, contender, seed) is a run directory under --out; a run whose
eval.json exists is skipped, and a learner killed mid-training continues from its last evaluation's
saved state (planners.rl.train, resume=True). Runs go to local worker processes (default) or, with
--backend ray, to a Ray cluster. Evaluation uses seeds disjoint from training, on the paper's fixed start
and on 50 random starts common to every contender; returns are −J (unshaped). Reported with rliable's
statistics (`table`). Writes comparison.json/.md, learning-curve and performance-profile PNGs.  python experiments/rl_vs_ddp.py [--quick] [--seeds 5] [--out results/rl]
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from planners.cli import parse_ratio  # noqa: E402
from planners.rl.setup import TRAINABLE  # noqa: E402

SYSTEMS = {"car": ("BODDP-Car-v0", [0.0, 1.0, math.inf]), "quadcopter": ("BODDP-Quadcopter-v0", [0.0, 199.0, math.inf])}
RL = TRAINABLE                                                   # SB3's PPO/SAC/TD3 and sbx's SAC/TD3/TQC
OFF_POLICY = tuple(a for a in RL if a != "ppo") + ("bc-sac",)
BC_SAC = "sbx-sac"   # the BC-seeded SAC: BC on sbx SAC's actor, then sbx SAC from it (faster per core than SB3's)
CONTENDERS = ("bo-ddp-open_loop", "bo-ddp-feedback", "bo-ddp-mpc") + RL + ("bc", "bc-sac", "dagger")
# What a sweep runs unless --contenders names others: SAC and TD3 in their JAX implementation (sbx; the same
# algorithms and YAML settings as SB3's, 1.3-1.5× faster per core: results/rl_throughput), SB3's SAC for the
# BC-seeded run (BC initialization needs its PyTorch actor); SB3's SAC/TD3 and sbx's TQC when named
DEFAULT_CONTENDERS = ("bo-ddp-open_loop", "bo-ddp-feedback", "bo-ddp-mpc", "ppo", "sbx-sac", "sbx-td3", "bc", "bc-sac",
                      "dagger")
HEADLINE = {("car", 1.0), ("quadcopter", 199.0)}   # issue 18's headline cells
TRAIN_SEEDS0, EVAL_SEED_FIXED, EVAL_SEED_RANDOM = 0, 50_000, 60_000
# Single-thread throughput measured on this project's 2-core machine (env steps per second of training,
# evaluation included; CPU-hours per DAgger run from the committed runs' expert and fitting time), used by
# --plan to state what a sweep costs before it runs, where the sweep has no finished run of that learner and
# system to measure (`rate`: their median then)
# (car: results/rl_throughput, one pinned core; the quadcopter's off-policy rates scaled by the car's SB3
# quadcopter/car ratio, 0.875)
RATES = {"car": {"ppo": 1000.0, "sac": 45.0, "td3": 63.0, "bc-sac": 65.0, "sbx-sac": 65.0, "sbx-td3": 84.0,
                 "sbx-tqc": 51.0},
         "quadcopter": {"ppo": 700.0, "sac": 39.0, "td3": 55.0, "bc-sac": 57.0, "sbx-sac": 57.0, "sbx-td3": 74.0,
                        "sbx-tqc": 45.0}}
# DAgger's CPU-hours per run in a cell with no finished run (a cell with one is priced by its own,
# measured_dagger_cpu_h). Measured: car 1, 10 runs, 0.12-0.34; quadcopter 199, the ten fit_tube seeds with one
# seed per core, 0.61-0.84. The quadcopter's stays at 1.9 (its first 16-round runs, 1.3-2.4) because a cell's
# labels can cost far more than the headline cell's: the car's at w_t/w_e = inf ~1.5 against 0.15 at 1
DAGGER_CPU_H = {"car": 0.2, "quadcopter": 1.9,
                ("car", math.inf): 1.5,   # a cell's own where known (its unchecked seed: results/dagger/car-inf-unchecked)
                # the quadcopter at ∞: its warm-started labels cost ~1.4 CPU-s each (w_e = 0: many end at the
                # iteration limit; results/dagger/label_check, quadcopter-inf), × ~37,000 labels in 16 rounds
                ("quadcopter", math.inf): 14.0}
# The DAgger variant options (experiments/dagger_study.py's VARIANTS, e.g. {"fit_tube": 2.0}) a cell's DAgger
# runs use on top of the study's settings; every seed of the cell with the same ones, its study seeds adopted
# from that variant's directory. Empty: the study's plain settings in every cell.
# The quadcopter at 199 fits inside the expert's tube of costs (fit_tube 2, results/dagger/quadcopter-199-tube2):
# the plain study's seed 7 diverged early and never succeeded, and no refit of all its labels helped while
# leaving out the off-tube ones did (docs/dagger.md); its ten seeds are also the cell's first trained with
# one code version (the plain study's seeds 0-3 predate the solver's 2026-12-17/18 cold-start defaults)
DAGGER_VARIANT: dict[tuple[str, float], dict] = {("quadcopter", 199.0): {"fit_tube": 2.0}}
# Runs the sweep leaves out by decision, with why (issue 18.3: "where the compute budget ends first, say so"):
# (system, ratio, contender) -> the reason the tables print. Planned and priced like the rest (--plan lists
# them apart), but not trained unless --contenders names the contender, and reported as not run, not missing.
# The quadcopter at w_t/w_e = inf: its labels are the project's dearest (w_e = 0: warm solves ~1.4 CPU-s, cold
# ~2.6-3.4; results/dagger/label_check), so a 16-round seed is ~14 CPU-hours with warm labels that still end
# ~0.4 % above the cold J (median; scratch measurement at the iteration limit 1000) and ~27 with cold ones,
# which issue 18.4's 1e-3 asks for: ~70-135 CPU-hours for the cell's 5 seeds, more than the whole sweep so far.
# The resume state is not committed, so a run spans sessions only where the next finds the same working tree
# (session 35's did). A smoothed expert is no way out here (scratch, session 36, 5 starts): at w_e = 0.001 its
# cold labels still take ~1,400-2,000 iterations (2.4-4.3 CPU-s, beside two training runs) and its plans,
# scored at inf, end ~55 % above the optimum's J (the car's w_e = 0.01 expert: +0.3 %, results/dagger/tau_labels).
DEFERRED: dict[tuple[str, float, str], str] = {
    ("quadcopter", math.inf, "dagger"): "its labels cost ~1.4 CPU-s warm and ~2.6-3.4 cold (results/dagger/"
    "label_check), ~14-27 CPU-hours per seed, more than this machine's sessions can finish in one run"}


def _ratio_name(r: float) -> str:
    return "inf" if math.isinf(r) else f"{r:g}"


def budgets(quick: bool, ppo_steps: int | None = None, off_policy_steps: int | None = None,
            headline: bool = True) -> dict:
    """Training budgets and the evaluation: the paper's start (deterministic: one episode) and `eval` random
    starts common to every contender (env seeds EVAL_SEED_RANDOM + i: common random numbers). Issue 18.3:
    PPO 5M env steps and SAC/TD3 200k in the headline cells, PPO 1M elsewhere (off-policy learners there
    only when asked for); ppo_steps / off_policy_steps override."""
    if quick:
        return {"ppo": 2048, **dict.fromkeys(OFF_POLICY, 600), "bc_demos": 3, "bc_epochs": 20, "eval": 3}
    ppo = ppo_steps or (5_000_000 if headline else 1_000_000)
    off = off_policy_steps or 200_000
    return {"ppo": ppo, **dict.fromkeys(OFF_POLICY, off), "bc_demos": 50, "bc_epochs": 300, "eval": 50}


def seeds_for(system: str, ratio: float, contender: str, seeds: int | None) -> int:
    """Training seeds of a cell (issue 18.5): ≥ 10 for PPO, BC and DAgger in the headline cells, 5 elsewhere
    and for the off-policy learners; 1 for the planner's own (deterministic) contenders; `seeds` overrides."""
    if contender.startswith("bo-ddp"):
        return 1
    if seeds is not None:
        return seeds
    return 10 if (system, ratio) in HEADLINE and contender in ("ppo", "bc", "dagger") else 5


def measured_rate(out: Path, system: str, contender: str) -> float | None:
    """The median training throughput (env steps per second, evaluation callbacks included) of the sweep's
    finished runs of `contender` on `system` (any ratio) from their result.json, or None when none has
    finished or none recorded its whole training time (train_wall_known)."""
    rates = []
    for f in Path(out).glob(f"{system}/*/{contender}/seed_*/result.json"):
        r = json.loads(f.read_text())
        if r.get("train_wall_known", True) and r.get("train_wall_s", 0) > 0 and r.get("timesteps"):
            rates.append(r["timesteps"] / r["train_wall_s"])
    return float(np.median(rates)) if rates else None


def measured_dagger_cpu_h(out: Path, system: str, ratio: float) -> float | None:
    """The median CPU-hours of the sweep's finished DAgger runs of one cell (eval.json's train_cpu_s where
    the labels ran in several processes, else the training wall time), or None when none has finished:
    a DAgger run's cost depends on the cell (car: ~0.2 CPU-hours at w_t/w_e = 1, ~1.5 at ∞)."""
    hours = []
    for f in Path(out).glob(f"{system}/{_ratio_name(ratio)}/dagger/seed_*/eval.json"):
        train = json.loads(f.read_text())["train"]
        s = _train_seconds(train)
        if s:
            hours.append(s / 3600)
    return float(np.median(hours)) if hours else None


def rate(job: dict) -> float:
    """The throughput a job is priced at: measured_rate over its sweep's finished runs (the BC-seeded SAC,
    before any of its runs has finished: sbx SAC's, the learner it trains after cloning), else RATES."""
    out = Path(job["dir"]).parents[3]
    name, system = job["contender"], job["system"]
    return (measured_rate(out, system, name) or (name == "bc-sac" and measured_rate(out, system, "sbx-sac"))
            or RATES[system][name])


def cpu_hours(job: dict, left: bool = False) -> float:
    """The estimated single-thread CPU-hours of a job (`rate`, DAGGER_CPU_H; evaluation ~1 min), a pending
    raise of its budget (raise_target) included; `left`: of a finished run, only that raise's."""
    name, system, b = job["contender"], job["system"], job["budgets"]
    if name.startswith("bo-ddp") or name == "bc":
        return 0.02 if name != "bo-ddp-mpc" else 0.05
    if name == "dagger":   # measured in the cell where it can be (the labels' cost differs by cell)
        return (measured_dagger_cpu_h(Path(job["dir"]).parents[3], system, job["ratio"])
                or DAGGER_CPU_H.get((system, job["ratio"]), DAGGER_CPU_H[system]))
    steps_per_s = rate(job)
    base = b[name] / steps_per_s / 3600 + 0.02
    done = _evaluated(job)
    target = pending_raise(job, done) if done is not None else None
    if target is None or _raise_blocks(job):   # the latter would only find itself blocked
        return base
    start = int(done["train"]["timesteps"]) if _continuable(job) else 0   # else --raise-retrain: from step 0
    extra = (target - start) / steps_per_s / 3600 + 0.02   # a pending raise
    return extra if left else base + extra


def job_env_kwargs(job: dict) -> dict:
    """The env settings of a job's cell: its w_t/w_e and the sweep's extra env kwargs."""
    return {"w_t_over_w_e": job["ratio"], **job.get("env_kwargs", {})}


def run_one(job: dict) -> dict:
    """Train (if needed) and evaluate one contender; idempotent on its directory."""
    from planners.rl.evaluate import evaluate_run, summarize

    out = Path(job["dir"])
    env_id, seed, b = job["env_id"], job["seed"], job["budgets"]
    budget = b.get(job["contender"])
    stale = stale_settings(job)
    if stale:   # neither retrained in place nor continued: its directory holds the old settings' run
        print(f"{out}: trained with other settings than the YAML's now ({stale}); not counted and not touched "
              "(move the directory aside to train it again)", flush=True)
        return {**{k: job[k] for k in ("system", "ratio", "contender", "seed")}, "stale": stale}
    if _adopted_elsewhere(job):   # adopted from a study seed of other settings than the cell's now
        print(f"{out}: adopted from another DAgger study seed than the cell's settings adopt now: adopted or "
              "trained again", flush=True)
        (out / "eval.json").unlink()
        (out / "off_nominal.json").unlink(missing_ok=True)
    if (out / "eval.json").exists():   # done, unless with another budget: a raised one continues the run
        done = json.loads((out / "eval.json").read_text())
        if done.get("budget") == budget:
            target = raise_target(job, done)
            if target is not None:
                return _raise(job, done, target)
            if not job["contender"].startswith("bo-ddp"):   # a run finished before the file existed
                _off_nominal(job, run_source(out))
            return done
    if job["contender"] == "dagger":   # the DAgger study's seed, where it has finished one and the sweep has not
        adopted = _from_dagger_study(job)
        if adopted is not None:
            return adopted
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = job_env_kwargs(job)
    name = job["contender"]
    n_eval = b["eval"]
    if name.startswith("bo-ddp"):
        import gymnasium as gym

        import bo_ddp_gym  # noqa: F401
        from planners.policy import BODDPPolicy
        from planners.rollouts import rollout

        env = gym.make(env_id, **env_kwargs)
        policy = BODDPPolicy(env, mode=name.split("-", 2)[2])   # mpc: the full-solve MPC (the reference)
        t0 = time.perf_counter()
        fixed = summarize([rollout(env, policy, seed=EVAL_SEED_FIXED)])
        rand = summarize([rollout(env, policy, seed=EVAL_SEED_RANDOM + i, options={"randomize_start": True})
                          for i in range(n_eval)])
        train = {"timesteps": 0, "train_wall_s": 0.0, "planning_s": time.perf_counter() - t0}
    else:
        from planners.rl.train import behaviour_cloning, train as train_rl

        if name in RL:
            train = train_rl(name, env_id, out, b[name], seed=seed, env_kwargs=env_kwargs, resume=True)
        elif name == "dagger":   # the settings of experiments/dagger_study.py; resumable by round
            from planners.rl.dagger import dagger

            train = dagger(env_id, out, seed=seed, env_kwargs=env_kwargs, workers=job.get("label_workers", 1),
                           eval_episodes=n_eval,
                           **_dagger_settings(job))
        else:
            learner = "ppo" if name == "bc" else BC_SAC   # whose network BC fits
            demos = out / DEMOS   # from the training env of the learner they seed (its rewards)
            c0 = time.process_time()   # the seeding's CPU: the demonstrations (and BC-SAC's BC fit)
            _demos(env_id, env_kwargs, b["bc_demos"], seed, demos, algo=learner)
            if name == "bc":   # its fit is its training (train_wall_s)
                seeding_cpu_s = time.process_time() - c0
                train = behaviour_cloning(env_id, demos, out, algo=learner, epochs=b["bc_epochs"], seed=seed,
                                          env_kwargs=env_kwargs)
            else:  # BC on SAC's actor, then SAC from it with a replay buffer seeded by the demonstrations
                bc = _bc_fit(job, demos, out / BC_DIR)
                seeding_cpu_s = time.process_time() - c0
                train = train_rl(learner, env_id, out, b["bc-sac"], seed=seed, env_kwargs=env_kwargs,
                                 init_from=bc, demos=demos, resume=True)
            train["seeding_cpu_s"] = seeding_cpu_s   # counted by cpu_hours_spent
        fixed = evaluate_run(out, episodes=1, seed=EVAL_SEED_FIXED)
        rand = evaluate_run(out, episodes=n_eval, seed=EVAL_SEED_RANDOM, randomize_start=True)
        _off_nominal(job, out)
    record = {**{k: job[k] for k in ("system", "ratio", "contender", "seed")}, "budget": budget, "train": train,
              "fixed_start": fixed, "random_start": rand}
    (out / "eval.json").write_text(json.dumps(record, indent=2, default=float))
    return record


RAISE_STAGE = "raise"   # under a run's resume/: a budget raise's records until the continued run is evaluated
DEMOS, BC_DIR = "demos.npz", "bc"   # a BC-seeded SAC run's demonstrations and BC fit, in its directory


def _bc_fit(job: dict, demos: Path, bc_dir: Path) -> Path:
    """BC on the BC-seeded SAC's actor (BC_SAC's network) from `demos`, into `bc_dir`: the policy its SAC
    starts from (run_one's and a --raise-retrain's seeding: the same procedure and seed, the same fit within
    one installation — not bit for bit across sessions: quadcopter 199 seed 0's retrain had the first run's
    epoch losses to 7 digits at the start (the same demonstrations and initialization) and drifted by round-off
    to a final 1.180e-4 against 1.186e-4; its clone's J from the paper's start was 4.95e5 against 3.21e7)."""
    from planners.rl.train import behaviour_cloning

    behaviour_cloning(job["env_id"], demos, bc_dir, algo=BC_SAC, epochs=job["budgets"]["bc_epochs"], seed=job["seed"],
                      env_kwargs=job_env_kwargs(job))
    return bc_dir


def _reseed(job: dict, stage: Path) -> tuple[Path, Path]:
    """A BC-seeded SAC run trained again from step 0 (--raise-retrain) is seeded again as run_one seeded it:
    BO-DDP demonstrations on the learner's training env with the run's seed, and BC on them, into the raise's
    stage (the run directory keeps the replaced run's BC record until the retrain is evaluated). Returns
    (BC run, demonstrations) for train()'s init_from and demos."""
    env_kwargs = job_env_kwargs(job)
    demos = stage / DEMOS
    _demos(job["env_id"], env_kwargs, job["budgets"]["bc_demos"], job["seed"], demos, algo=BC_SAC)
    return _bc_fit(job, demos, stage / BC_DIR), demos


def _continuable(job: dict) -> bool:
    """Whether the job's finished run still has the saved state a raise continues from (it is not in git)."""
    from planners.rl.train import resume_state

    return resume_state(job["dir"]).exists()


def _raise_blocks(job: dict) -> bool:
    """Whether a raise of the job's run would find itself blocked: no saved state, and no --raise-retrain."""
    return not job.get("raise_retrain") and not _continuable(job)


def raise_target(job: dict, done: dict) -> int | None:
    """Issue 18.3: a learner whose curve is not flat at the end must have its budget raised. With the sweep's
    --raise-budget F, a PPO/SAC/TD3/BC-SAC run finished at its cell's budget B whose curve fails the plateau
    criterion (flat_at_end) is continued to F·B env steps; None when there is nothing to raise: F unset or
    ≤ 1, not such a learner, flat or too short a curve to tell, or already trained to F·B (a run still not
    flat there is reported so; a larger F raises it again). DAgger (more rounds) and BC have no such budget."""
    F = job.get("raise_budget")
    name = job["contender"]
    if not F or F <= 1 or not (name in RL or name == "bc-sac"):
        return None
    target = int(round(F * job["budgets"][name]))
    steps = int(done["train"].get("timesteps", 0))
    if steps >= target or flat_at_end(Path(job["dir"]), up_to=steps) is not False:
        return None
    return target


def pending_raise(job: dict, done: dict) -> int | None:
    """raise_target, unless that raise was already found impossible (raise_blocked) and the sweep does not
    train such runs again (--raise-retrain): a raise still to run."""
    target = raise_target(job, done)
    blocked = done.get("raise_blocked", {}).get("to") == target and not job.get("raise_retrain")
    return None if target is None or blocked else target


RETRAIN_MARK = "retrain.json"   # in a raise's stage: the raise trains the run again from step 0 (its state was gone)


def _raise(job: dict, done: dict, target: int) -> dict:
    """Continue a finished learner that is not flat at the end to `target` env steps from the state saved at
    its end (out/resume), on its evaluation grid (every B/10 steps), then evaluate it again (the off-nominal
    cache is of the old weights, so it is rebuilt). The learning-rate schedule sees the longer run (SB3's
    progress runs over all `target` steps): a linear schedule that had decayed to 0 at B resumes at
    (1 − B/target) of its initial rate. Without the resume state (it is not in git) the run cannot be
    continued: eval.json records that (raise_blocked; an earlier raise stays in raise) and the table counts it,
    unless the sweep runs with --raise-retrain (job["raise_retrain"]): then the run is trained again from step 0
    to `target` with its seed (a new run at the raised budget, not a continuation: its curve is all new, its
    learning-rate schedule runs over `target` from the start); a BC-seeded SAC run is seeded again first, as
    run_one seeded it (_reseed: its demonstrations and BC fit, in the stage until the retrain is evaluated, then
    over the old run's), else it would be plain SAC. Its raise record says so ("retrained") and
    keeps what the replaced run was ("J_before", its J from the paper's start; "replaced_train_cpu_s", its
    training CPU, which the sweep's CPU-hours still count); RETRAIN_MARK in the stage carries that across an
    interruption, since the retrain's own checkpoints then make it look like a continuation. A run raised again
    (a larger F) keeps its earlier raise record under "earlier" (raises() reads the chain), so the CPU of a run
    an earlier retrain replaced is still counted and the run still counts as trained again.

    The continuation's records (its curve, config.json, result.json) are staged in out/resume/raise
    (RAISE_STAGE, out of git like the rest of the resume state) and moved over the finished run's only once
    the continued weights have been evaluated, just before eval.json is rewritten: a raise takes hours, and
    until it ends the run directory must keep describing the run that eval.json describes (a raise that
    rewrote evaluations.npz in place once got its half-raised curve committed beside the old eval.json).
    An interrupted raise resumes from the staged curve."""
    import os
    import shutil

    from planners.rl.evaluate import evaluate_run
    from planners.rl.train import RESUME, train as train_rl

    out, name, budget = Path(job["dir"]), job["contender"], job["budgets"][job["contender"]]
    stage = out / RESUME / RAISE_STAGE
    mark = stage / RETRAIN_MARK
    if _raise_blocks(job):
        done["raise_blocked"] = {"to": target, "why": "the run's resume state (out/resume) is not on this machine"}
        (out / "eval.json").write_text(json.dumps(done, indent=2, default=float))
        return done
    seeding = {}   # train()'s init_from and demos: a continuation resumes its seeded state and names none
    if not _continuable(job):   # --raise-retrain: a new run from step 0; records what it replaces, first
        stage.mkdir(parents=True, exist_ok=True)
        replaced = {"replaced_train_cpu_s": _train_seconds(done["train"]),
                    **({"replaced_seeding_cpu_s": done["train"]["seeding_cpu_s"]} if "seeding_cpu_s" in done["train"]
                       else {})}   # the replaced run's first seeding, where run_one timed it
        mark.write_text(json.dumps({"J_before": -float(done["fixed_start"]["return_mean"]), **replaced}))
        if name == "bc-sac":   # without its seeding it would be plain SAC (sessions 35-36's retrains were)
            c0 = time.process_time()
            seeding = dict(zip(("init_from", "demos"), _reseed(job, stage)))
            mark.write_text(json.dumps({**json.loads(mark.read_text()), "seeding_cpu_s": time.process_time() - c0}))
    elif name == "bc-sac" and mark.exists():   # a seeded retrain resumed after an interruption
        seeding = {"init_from": stage / BC_DIR, "demos": stage / DEMOS}
    env_kwargs = job_env_kwargs(job)
    train = train_rl(BC_SAC if name == "bc-sac" else name, job["env_id"], out, target, seed=job["seed"],
                     env_kwargs=env_kwargs, resume=True, eval_freq=max(budget // 10, 1000), records_dir=stage,
                     **seeding)
    train["raised_from"] = int(done["train"].get("timesteps", budget))
    if "seeding_cpu_s" in done["train"] and not mark.exists():   # a continuation keeps its run's seeding CPU
        train["seeding_cpu_s"] = done["train"]["seeding_cpu_s"]
    n_eval = job["budgets"]["eval"]
    done.pop("raise_blocked", None)
    retrain = json.loads(mark.read_text()) if mark.exists() else None
    raise_record = {"to": target, "from": train["raised_from"], **({"retrained": True, **retrain} if retrain else {}),
                    **({"earlier": done["raise"]} if raises(done) else {})}   # a second raise
    record = {**done, "train": train, "raise": raise_record,
              "fixed_start": evaluate_run(out, episodes=1, seed=EVAL_SEED_FIXED),
              "random_start": evaluate_run(out, episodes=n_eval, seed=EVAL_SEED_RANDOM, randomize_start=True)}
    (out / "off_nominal.json").unlink(missing_ok=True)   # the old weights' cache
    _off_nominal(job, out)
    for f in ("evaluations.npz", "config.json", "result.json"):   # the continued run's records, then its eval.json
        os.replace(stage / f, out / f)
    if seeding:   # a seeded retrain's BC fit and demonstrations replace the old run's, their paths with them
        shutil.rmtree(out / BC_DIR, ignore_errors=True)
        os.replace(stage / BC_DIR, out / BC_DIR)
        os.replace(stage / DEMOS, out / DEMOS)
        for config in (out / "config.json", out / BC_DIR / "config.json"):
            _moved_paths(config, stage, out)
    (out / "eval.json").write_text(json.dumps(record, indent=2, default=float))
    mark.unlink(missing_ok=True)   # a later raise of this run continues it
    return record


def _moved_paths(config: Path, old: Path, new: Path) -> None:
    """Rewrite the paths under `old` among a config.json's top-level strings to the same paths under `new`."""
    record = json.loads(config.read_text())
    for k, v in record.items():
        if isinstance(v, str) and Path(v).is_relative_to(old):
            record[k] = str(new / Path(v).relative_to(old))
    config.write_text(json.dumps(record, indent=2, default=str))


def _train_seconds(train: dict) -> float:
    """A run's training CPU-seconds from its eval.json "train" record (single-thread runs; the wall time
    where a run predates CPU accounting)."""
    return float(train.get("train_cpu_s", train.get("train_wall_s", 0.0)))


def raises(record: dict) -> list[dict]:
    """A finished run's budget raises from its eval.json record, the latest first: its "raise" record and the
    ones before it (a run raised again keeps the earlier raise under "earlier"); empty when never raised."""
    chain, r = [], record.get("raise", {})
    while "from" in r:
        chain.append(r)
        r = r.get("earlier", {})
    return chain


def seeding_seconds(record: dict) -> list[float]:
    """The timed seedings (demonstrations and BC fit, CPU-seconds) a finished run's eval.json record counts: its
    own (train) and its raises' (a seeded retrain's, a replaced run's)."""
    chain = [record["train"], *raises(record)]
    return [x[k] for x in chain for k in ("seeding_cpu_s", "replaced_seeding_cpu_s") if k in x]


def cpu_hours_spent(records: list[dict]) -> float:
    """The training and planning CPU-hours of finished runs' eval.json records (_train_seconds), the runs a
    --raise-retrain replaced included, at any of a run's raises, and a BC or BC-seeded run's demonstrations and
    BC fit (seeding_cpu_s: run_one's in "train", a seeded retrain's in its raise, a replaced run's as
    replaced_seeding_cpu_s; runs finished before run_one timed their seeding have none: their first seeding is
    not counted)."""
    return sum(_train_seconds(r["train"]) + r["train"].get("planning_s", 0.0) + sum(seeding_seconds(r))
               + sum(x.get("replaced_train_cpu_s", 0.0) for x in raises(r))
               for r in records) / 3600


def untimed_seedings(records: list[dict]) -> int:
    """How many of the BC and BC-seeded runs among finished runs' records have a first seeding (demonstrations,
    and BC-SAC's BC fit) that was never timed, so not in cpu_hours_spent: runs finished before run_one timed it,
    and the runs their seeded retrains replaced."""
    def timed(r: dict) -> bool:
        return "seeding_cpu_s" in r["train"] or any("replaced_seeding_cpu_s" in x for x in raises(r))

    return sum(r["contender"] in ("bc", "bc-sac") and not timed(r) for r in records)


def _untimed_note(records: list[dict]) -> str:
    """The summary's CPU line's clause on the seedings cpu_hours_spent cannot count (untimed_seedings), with
    the timed ones' median for scale; empty when every seeding is counted."""
    untimed, timed = untimed_seedings(records), [x for r in records for x in seeding_seconds(r)]
    if not untimed:
        return ""
    scale = f": the {len(timed)} timed took {np.median(timed):.0f} CPU-seconds (median)" if timed else ""
    return (f"; nor the first demonstrations and BC fit of {untimed} BC and BC-seeded run{'s' * (untimed > 1)}, "
            f"which predate their timing{scale}")


def _dagger_settings(job: dict) -> dict:
    """The DAgger settings of a sweep job: experiments/dagger_study.py's for the cell (tiny ones with quick)."""
    from experiments.dagger_study import ROUNDS, SETTINGS

    variant = DAGGER_VARIANT.get((job["system"], job["ratio"]), {})
    if job.get("quick"):
        return {"rounds": 1, "episodes_per_round": 2, "initial_episodes": 2, "epochs": 3, "net_arch": [32, 32],
                **variant}
    return dict(SETTINGS, rounds=ROUNDS[job["system"]], **variant)


def _dagger_mismatch(job: dict, config: dict) -> list[str]:
    """How a DAgger run's config.json differs from the settings this sweep trains the job's cell with
    (_dagger_settings; a variant option the run has and the cell does not counts too): empty when the same."""
    from experiments.dagger_study import VARIANTS

    want = _dagger_settings(job)
    return [f"{k} {config.get(k)!r} (now {want.get(k)!r})" for k in dict.fromkeys([*want, *VARIANTS])
            if config.get(k) != want.get(k)]


def _from_dagger_study(job: dict) -> dict | None:
    """A headline cell's DAgger run that the sweep has not finished itself is the DAgger study's seed
    (experiments/dagger_study.py, directory job["dagger_study"]/<system>-<ratio>/seed_<s>) when that seed has
    finished with the settings this sweep would use: the same algorithm, labels and evaluation starts (the study's fixed start and 50 random
    starts are this sweep's EVAL_SEED_FIXED and EVAL_SEED_RANDOM + i), so training it again would only
    duplicate ~0.2 (car) to ~2 (quadcopter) CPU-hours per seed. Its eval.json here is written from the
    study's final_eval.json and result.json (train.adopted_from names the study's directory, which holds
    rounds.json and the off-nominal file); None when there is no such seed (the sweep trains its own)."""
    from experiments import dagger_study
    from planners.rl.evaluate import summary_of

    study = job.get("dagger_study")
    if study is None:
        return None
    src = _study_seed(job)
    paths = {k: src / f"{k}.json" for k in ("config", "result", "final_eval")}
    if not all(p.exists() for p in paths.values()):
        return None
    config, ev = json.loads(paths["config"].read_text()), json.loads(paths["final_eval"].read_text())
    env_kwargs = job_env_kwargs(job)
    same = not _dagger_mismatch(job, config) and config.get("seed") == job["seed"] \
        and all(config["env_kwargs"].get(k) == v for k, v in env_kwargs.items()) \
        and (dagger_study.EVAL_FIXED, dagger_study.EVAL_RANDOM) == (EVAL_SEED_FIXED, EVAL_SEED_RANDOM) \
        and len(ev.get("J_random", [])) == job["budgets"]["eval"]
    if not same:
        return None
    ms = ev["inference_ms_per_step"]
    train = json.loads(paths["result"].read_text()) | {"adopted_from": str(src)}
    rounds = json.loads((src / "rounds.json").read_text())
    # CPU time: the run's own process CPU time where it recorded it (train_cpu_known, since 2026-12-22), else
    # the wall time with the labelling's wall time replaced by the labels' seconds (the study may label with
    # several worker processes)
    if not train.get("train_cpu_known"):
        train["train_cpu_s"] = train["train_wall_s"] - sum(r["label_wall_s"] for r in rounds) + train["expert_cpu_s"]
    record = {**{k: job[k] for k in ("system", "ratio", "contender", "seed")}, "budget": None, "train": train,
              "fixed_start": summary_of([-ev["J_fixed"]], [ev["terminal_error_fixed"]], ms),
              "random_start": summary_of([-J for J in ev["J_random"]], ev["terminal_error_random"], ms)}
    out = Path(job["dir"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "eval.json").write_text(json.dumps(record, indent=2, default=float))
    _off_nominal(job, src)
    return record


def dagger_study_dir(study: str | Path, system: str, ratio: float) -> Path:
    """The DAgger study directory (under `study`, e.g. results/dagger) whose seeds the cell adopts: the one of
    the cell's DAGGER_VARIANT (experiments/dagger_study.py's cell_dir)."""
    from experiments.dagger_study import cell_dir

    return cell_dir(study, system, ratio, DAGGER_VARIANT.get((system, ratio), {}))


def _study_seed(job: dict) -> Path:
    """Where the DAgger study keeps the job's seed for the cell's settings (under job["dagger_study"])."""
    return dagger_study_dir(job["dagger_study"], job["system"], job["ratio"]) / f"seed_{job['seed']}"


def _off_nominal(job: dict, out: Path) -> bool:
    """The learner on every off-nominal plant of experiments/rl_robustness.py, kept in out/off_nominal.json:
    the weights stay out of git, so this is what lets that study include the run in a later session."""
    from experiments import rl_robustness

    return rl_robustness.ensure_off_nominal(out, job["system"], quick=bool(job.get("quick")))


def _demos(env_id, env_kwargs, episodes, seed, path, algo: str = "ppo"):
    """BO-DDP feedback episodes from random starts on `algo`'s training env (its YAML env settings): the
    rewards that go into an off-policy learner's replay buffer must be the ones its own env pays (the
    car's TD3 entry shapes its rewards, its SAC and PPO entries do not)."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rl.setup import load_hyperparams
    from planners.rollouts import collect_demonstrations

    _, env_cfg = load_hyperparams(env_id, algo)
    env = gym.make(env_id, **{**env_cfg, **env_kwargs})  # the training env: its shaping, random starts
    collect_demonstrations(env, BODDPPolicy(env, mode="feedback"), episodes, seed, path=str(path),
                           options={"randomize_start": True})


def default_contenders(system: str, ratio: float, quick: bool = False) -> list[str]:
    """The contenders a sweep runs in a cell unless --contenders names others: DEFAULT_CONTENDERS, the
    off-policy learners in the headline cells (and --quick) only."""
    headline = (system, ratio) in HEADLINE
    return [c for c in DEFAULT_CONTENDERS if headline or quick or c not in OFF_POLICY]


def jobs_for(args) -> list[dict]:
    """Every (system, ratio, contender, seed) run of the sweep: outside the headline cells the off-policy
    learners only when --contenders names them (issue 18.3: "only if the budget allows")."""
    jobs = []
    named = args.contenders is not None
    study = getattr(args, "dagger_study", None)
    for system in args.systems:
        env_id, ratios = SYSTEMS[system]
        if args.quick:
            ratios = ratios[1:2]
        for ratio in ratios:
            if args.ratios is not None and ratio not in args.ratios:
                continue
            headline = (system, ratio) in HEADLINE
            b = budgets(args.quick, args.ppo_steps, args.off_policy_steps, headline)
            contenders = args.contenders if named else default_contenders(system, ratio, args.quick)
            for contender in contenders:
                # a deferred contender only where the invocation names it
                deferred = None if named else DEFERRED.get((system, ratio, contender))
                for i in range(seeds_for(system, ratio, contender, args.seeds)):
                    seed = TRAIN_SEEDS0 + i
                    d = args.out / system / _ratio_name(ratio) / contender / f"seed_{seed}"
                    env_kwargs = {"horizon": 30} if args.quick else {}
                    jobs.append({"system": system, "env_id": env_id, "ratio": ratio, "contender": contender,
                                 "seed": seed, "dir": str(d), "budgets": b, "env_kwargs": env_kwargs,
                                 "quick": args.quick, "dagger_study": None if study is None else str(study),
                                 "raise_budget": getattr(args, "raise_budget", None),
                                 "raise_retrain": getattr(args, "raise_retrain", False),
                                 "label_workers": getattr(args, "label_workers", 1), "deferred": deferred})
    return jobs


def stale_settings(job: dict) -> str | None:
    """Why a learner's run was trained with other settings than the job would train it with now (the YAML's
    entry for its algorithm, planners/rl/hyperparams, e.g. after a search replaced it), or None: such a run
    must not be pooled with runs of the new settings, nor continued with them (its resume state is of the old
    ones), so the sweep neither counts nor touches it. PPO/SAC/TD3 (SB3 and sbx) and BC-seeded SAC."""
    name = job["contender"]
    cfg = Path(job["dir"]) / "config.json"
    if name == "dagger" and cfg.exists():   # trained by the sweep itself
        return ", ".join(_dagger_mismatch(job, json.loads(cfg.read_text()))) or None
    if not (name in RL or name == "bc-sac") or not cfg.exists():
        return None
    from planners.rl.setup import load_hyperparams

    record = json.loads(cfg.read_text())
    algo = BC_SAC if name == "bc-sac" else name
    hp, env = load_hyperparams(job["env_id"], algo)
    got = dict(record.get("hyperparams", {}))
    if "use_sde" in got.get("policy_kwargs", {}) and "use_sde" not in hp.get("policy_kwargs", {}):
        # sbx added it to the policy_kwargs of the records made before 2026-12-18 (train() shared the dict)
        got["policy_kwargs"] = {k: v for k, v in got["policy_kwargs"].items() if k != "use_sde"}
    why = [f"{k} {got.get(k)!r} (now {hp.get(k)!r})" for k in sorted(set(hp) | set(got)) if hp.get(k) != got.get(k)]
    why += [f"{k} {record.get('env_kwargs', {}).get(k)!r} (now {v!r})" for k, v in env.items()
            if record.get("env_kwargs", {}).get(k) != v]
    if record.get("algo", algo) != algo:   # e.g. a BC-seeded SAC trained with SB3's SAC before it moved to sbx
        why.insert(0, f"algo {record['algo']!r} (now {algo!r})")
    return ", ".join(why) or None


def _evaluated(job: dict) -> dict | None:
    """The job's eval.json when its run has been evaluated at the job's budget with the settings it would be
    trained with now (stale_settings), else None."""
    path = Path(job["dir"]) / "eval.json"
    if not path.exists() or stale_settings(job) or _adopted_elsewhere(job):
        return None
    done = json.loads(path.read_text())
    return done if done.get("budget") == job["budgets"].get(job["contender"]) else None


def _adopted_elsewhere(job: dict) -> bool:
    """Whether the job's eval.json was adopted from a DAgger study seed (_from_dagger_study) that is not one
    the cell's settings adopt now: another variant's study (its directory's name, wherever the studies are
    kept), another seed, or a source trained with other settings than the cell's now. Such a record holds
    no run of its own, so the sweep adopts or trains again."""
    path = Path(job["dir"]) / "eval.json"
    src = json.loads(path.read_text())["train"].get("adopted_from") if path.exists() else None
    if src is None:
        return False
    want = dagger_study_dir(".", job["system"], job["ratio"]).name
    if (Path(src).parent.name, Path(src).name) != (want, f"seed_{job['seed']}"):
        return True
    cfg = Path(src) / "config.json"
    return cfg.exists() and bool(_dagger_mismatch(job, json.loads(cfg.read_text())))


def _done(job: dict) -> bool:
    """Whether the job's run has been evaluated at the job's budget and, with --raise-budget, raised where
    its curve asks for it and it can be (a blocked raise counts as done)."""
    done = _evaluated(job)
    return done is not None and pending_raise(job, done) is None


def plan_rows(jobs: list[dict]) -> dict:
    """What the sweep will cost, as data: per (system, ratio, contender) its runs, those done, the budget and
    the estimated CPU-hours; the total and what is still to run."""
    rows: dict = {}
    for j in jobs:
        key = (j["system"], _ratio_name(j["ratio"]), j["contender"])
        r = rows.setdefault(key, {"runs": 0, "done": 0, "cpu_h": 0.0, "budget": j["budgets"].get(j["contender"], ""),
                                  "deferred": j.get("deferred")})
        r["runs"] += 1
        r["done"] += int(_done(j))
        r["cpu_h"] += cpu_hours(j)
    return {"rows": [{"system": k[0], "ratio": k[1], "contender": k[2], **v} for k, v in rows.items()],
            "total_cpu_h": sum(r["cpu_h"] for r in rows.values() if not r["deferred"]),
            "left_cpu_h": sum(cpu_hours(j, left=True) for j in jobs if not _done(j) and not j.get("deferred")),
            "deferred_cpu_h": sum(cpu_hours(j, left=True) for j in jobs if not _done(j) and j.get("deferred"))}


def plan(jobs: list[dict], rows: dict | None = None) -> str:
    """What the sweep will cost (plan_rows) as a Markdown table: runs, budgets and estimated CPU-hours per
    cell and contender, done or not."""
    p = rows or plan_rows(jobs)
    lines = ["| system | w_t/w_e | contender | seeds | done | env steps per run | est. CPU-hours |", "|---|---|---|---:|---:|---:|---:|"]
    for r in p["rows"]:
        done = "not run (deferred)" if r.get("deferred") else r["done"]
        lines.append(f"| {r['system']} | {r['ratio']} | {r['contender']} | {r['runs']} | {done} | {r['budget']} | "
                     f"{r['cpu_h']:.1f} |")
    lines += ["", f"Estimated total: {p['total_cpu_h']:.1f} CPU-hours ({p['left_cpu_h']:.1f} still to run; the machine "
              "has 2 cores)."]
    deferred = [r for r in p["rows"] if r.get("deferred")]
    if deferred:
        lines.append(f"Not in that total, deferred ({p.get('deferred_cpu_h', 0.0):.1f} CPU-hours more): " + "; ".join(
            f"{r['system']} {r['ratio']} {r['contender']}: {r['deferred']}" for r in deferred) + ".")
    return "\n".join(lines) + "\n"


def missing_runs(jobs: list[dict]) -> str:
    """A Markdown note of the runs a partial table lacks, by cell and contender (with their seeds)."""
    cells: dict = {}
    for j in jobs:
        cells.setdefault((j["system"], _ratio_name(j["ratio"]), j["contender"]), []).append(j["seed"])
    parts = [f"{system} {ratio} {contender} (seeds {', '.join(map(str, seeds))})"
             for (system, ratio, contender), seeds in cells.items()]
    return (f"Not finished yet, so not in the table ({len(jobs)} runs, ~{sum(cpu_hours(j, left=True) for j in jobs):.0f} CPU-hours "
            "estimated): " + "; ".join(parts) + ".\n")


def deferred_runs(jobs: list[dict]) -> str:
    """A Markdown note of the runs left out by decision (DEFERRED), by cell and contender, with why."""
    cells: dict = {}
    for j in jobs:
        cells.setdefault((j["system"], _ratio_name(j["ratio"]), j["contender"], j.get("deferred")), []).append(j)
    parts = [f"{system} {ratio} {contender} ({len(js)} seeds, ~{sum(cpu_hours(j) for j in js):.0f} CPU-hours "
             f"estimated): {why}" for (system, ratio, contender, why), js in cells.items()]
    return ("Not run within the compute budget, by decision (experiments/rl_vs_ddp.py's DEFERRED; naming the "
            "contender, e.g. --contenders dagger, runs them): " + "; ".join(parts) + ".\n")


def run_all(jobs: list[dict], backend: str, workers: int) -> list[dict]:
    if backend == "ray":
        try:
            import ray
        except ImportError:
            raise SystemExit("--backend ray needs the optional extra: pip install -e '.[ray]'") from None
        if not ray.is_initialized():  # a local instance unless RAY_ADDRESS points at a cluster
            ray.init(num_cpus=None if os.environ.get("RAY_ADDRESS") else max(workers, 1), include_dashboard=False,
                     log_to_driver=False)
        remote = ray.remote(num_cpus=1)(run_one)
        return ray.get([remote.remote(j) for j in jobs])
    if workers <= 1:
        return [run_one(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_one, jobs))


def _curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """A learner's evaluation curve (env steps, cost J = −mean return from the paper's start) from its
    evaluations.npz (SB3's EvalCallback layout), or None for a run without one (the planner, BC)."""
    f = Path(run_dir) / "evaluations.npz"
    if not f.exists():
        return None
    d = np.load(f)
    return np.asarray(d["timesteps"], dtype=np.float64), -np.asarray(d["results"]).mean(axis=1)


def run_source(run_dir: str | Path) -> Path:
    """Where a sweep run's policy and training record live: its own directory, or the DAgger-study seed it
    was adopted from (eval.json's train.adopted_from; `_from_dagger_study`)."""
    run_dir = Path(run_dir)
    ev = run_dir / "eval.json"
    src = json.loads(ev.read_text())["train"].get("adopted_from") if ev.exists() else None
    return Path(src) if src else run_dir


def _dagger_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """A DAgger run's curve (aggregated labels, J from the paper's start after each round) from its
    rounds.json, or that of the DAgger-study seed it was adopted from; None for other runs."""
    f = run_source(run_dir) / "rounds.json"
    if not f.exists():
        return None
    from planners.rl.dagger import rounds_curve

    return rounds_curve(json.loads(f.read_text()))


def seed_median(curves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps, median J, seeds counted) of a learner's seeds, (t, J) per seed with t increasing: at every step
    where some seed was evaluated, the median over the seeds whose training reached that step of each one's
    latest evaluation at or before it. On the sweep's common grid (every budget/10 steps) that is the median of
    the seeds' evaluations at each grid point, of all seeds up to the shortest seed's end and then of the
    raised seeds alone (count < len(curves)); no grid is assumed, so a run's end-of-run evaluation off the grid
    (train._evaluate_at_end) counts where it lies. A run counts up to 5 % of its evaluation interval past its
    last evaluation, so runs of one budget whose ends differ by n_envs rounding count together to the last."""
    if not curves:
        raise ValueError("seed_median needs at least one curve")
    for t, J in curves:
        if len(t) == 0 or len(t) != len(J) or np.any(np.diff(t) <= 0):
            raise ValueError(f"a curve needs increasing steps and one J per step, got steps {np.asarray(t)[:5]}... "
                             f"({len(t)}) and {len(J)} J")
    steps = np.unique(np.concatenate([t for t, _ in curves]))
    steps = steps[steps >= max(t[0] for t, _ in curves)]   # where every seed has a first evaluation
    from planners.rl.stats import latest_at, reached

    counted = np.array([reached(t, steps) for t, _ in curves])              # (seeds, steps)
    Y = np.where(counted, [latest_at(t, J, steps) for t, J in curves], np.nan)
    return steps, np.nanmedian(Y, axis=0), counted.sum(axis=0)


def learning_curves(records: list[dict], jobs: list[dict], out: Path) -> None:
    """learning_curves.png: per cell, J from the paper's start over env steps of every learner; `jobs` are
    the evaluated runs of `records` (the ones the tables count)."""
    from planners.plotting import pyplot, save_figure
    from planners.rl.stats import iqm

    plt = pyplot()
    styles = contender_styles(plt)

    keys = sorted({(r["system"], r["ratio"]) for r in records}, key=lambda k: (k[0], k[1]))
    systems = sorted({k[0] for k in keys})   # one row per system, its ratios left to right
    cols = max(sum(k[0] == s for k in keys) for s in systems)
    # each panel's legend below it (inside, it covered the car-1 PPO seeds' curves and the quadcopter-199 SAC's)
    fig, grid = plt.subplots(len(systems), cols, figsize=(5.5 * cols, 5.6 * len(systems)), squeeze=False)
    place = {k: grid[systems.index(k[0])][[q for q in keys if q[0] == k[0]].index(k)] for k in keys}
    for ax in grid.flat:
        ax.set_visible(any(ax is a for a in place.values()))
    for (system, ratio), ax in place.items():
        for contender in RL + ("bc-sac",):
            # each seed's curve in full: a raised run's extension shows (a band over the common prefix alone
            # hid it); the median of all seeds, then (dashed) of the raised ones past the shortest seed
            curves = [c for j in jobs if (j["system"], j["ratio"], j["contender"]) == (system, ratio, contender)
                      for c in [_curve(j["dir"])] if c is not None]
            if not curves:
                continue
            t_med, J_med, count = seed_median(curves)
            everyone = count == len(curves)
            line, = ax.plot(t_med[everyone], J_med[everyone], lw=2, color=styles[contender][0],
                            label=f"{contender} (median of {len(curves)} seeds; thin: each seed)")
            if not everyone.all():   # past the shortest curve (raised runs, mostly: a median that selects on the
                k = max(int(everyone.sum()) - 1, 0)   # plateau rule, so it is drawn apart)
                ax.plot(t_med[k:], J_med[k:], lw=1.5, ls="--", color=line.get_color(),
                        label=f"{contender} past the shortest curve: median of the seeds evaluated there "
                              f"({count[k + 1]}" + ("" if count[k + 1] == count[-1] else f" down to {count[-1]}") + ")")
            for t, J in curves:
                ax.plot(t, J, color=line.get_color(), lw=0.7, alpha=0.45)
        for name, ls in (("bo-ddp-open_loop", "--"), ("bc", ":")):
            hit = [r for r in records if (r["system"], r["ratio"], r["contender"]) == (system, ratio, name)]
            if hit:
                J = iqm([-r["fixed_start"]["return_mean"] for r in hit])    # the table's statistic
                label = "BO-DDP J" if name.startswith("bo") else f"BC J (IQM of {len(hit)} seeds)"
                ax.axhline(J, color=styles[name][0], ls=ls, label=f"{label} = {J:.4g}")
        ax.set_yscale("log")
        ax.set_xscale("log")   # the off-policy learners' 200k-450k steps beside PPO's 5M+ (every curve starts at B/10)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("cost J = −return, fixed start")
        ax.set_title(f"{system}, w_t/w_e = {_ratio_name(ratio)}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False)
    save_figure(fig, out / "learning_curves.png")


def tail_plateau(run_dir: Path, up_to: int | None = None) -> dict | None:
    """Issue 18.3's plateau criterion (planners.rl.stats.plateau: the verdict "flat", the tail's spread, the
    issue's literal wording "best_near_final") on a learner's evaluation curve of J from the paper's start
    (over env steps; DAgger's over aggregated labels, round by round); None for runs without a curve (the
    planner, BC) or with fewer than two evaluations in the last 20 % of training (too short a curve to
    tell). `up_to`: the env steps of the evaluated record (a raise under way has evaluations past them,
    which do not belong to that record)."""
    from planners.rl.stats import plateau

    sb3 = _curve(run_dir)
    curve = sb3 or _dagger_curve(run_dir)
    if curve is None:
        return None
    t, J = curve
    if up_to and sb3 is not None:
        t, J = t[t <= up_to], J[t <= up_to]
    if t.size == 0:
        return None
    p = plateau(t, J)
    return None if p["flat"] is None else p   # plateau's own verdict on a tail too short to tell


def flat_at_end(run_dir: Path, up_to: int | None = None) -> bool | None:
    """Whether a learner's curve passes the plateau criterion at the end of training (tail_plateau's "flat");
    None where tail_plateau cannot tell."""
    p = tail_plateau(run_dir, up_to)
    return None if p is None else p["flat"]


def _scores(records: list[dict], J_star: np.ndarray) -> np.ndarray:
    """Normalized scores J*/J, shape (seeds, random starts), of a cell's records on the common starts."""
    from planners.rl.stats import normalized_score

    return np.array([normalized_score(-np.array(x["random_start"]["returns"]), J_star) for x in records])


def table(records: list[dict], reps: int = 2000) -> tuple[list[dict], str]:
    """One row per (system, ratio, contender), reported as rliable recommends (Agarwal et al. 2021): J from
    the paper's start as the interquartile mean over training seeds; the normalized score J*/J per random
    start (J* the BO-DDP open-loop plan's J from that same start, so 1 = the planner's optimum) as the IQM
    over seeds × starts with a 95 % stratified-bootstrap interval; success (terminal error < 0.1) over all
    seed-start pairs with a Wilson interval; and the probability that the contender scores above BO-DDP's
    feedback policy (Mann-Whitney over seeds, averaged over starts); for learners, how many runs pass the
    plateau criterion at the end of training (flat_at_end; a run that does not needs a larger budget). Means
    ± std are kept in the JSON only.
    reps: bootstrap repetitions of the intervals (--quick uses 200)."""
    from planners.rl.stats import interval_estimates, iqm, probability_of_improvement, wilson_interval

    rows = []
    groups: dict = {}
    for r in records:
        groups.setdefault((r["system"], r["ratio"], r["contender"]), []).append(r)
    for (system, ratio, contender), rs in groups.items():
        def stat(split, key):
            v = np.array([x[split][key] for x in rs])
            return float(v.mean()), float(v.std())
        ddp = groups.get((system, ratio, "bo-ddp-open_loop"))
        ddp_R = ddp[0]["fixed_start"]["return_mean"] if ddp else float("nan")
        R, Rs = stat("fixed_start", "return_mean")
        J_fixed = np.array([-x["fixed_start"]["return_mean"] for x in rs])
        row = {"system": system, "ratio": ratio, "contender": contender, "seeds": len(rs),
               "return_fixed": R, "return_fixed_std": Rs, "J_fixed_iqm": iqm(J_fixed),
               "J_fixed_range": [float(J_fixed.min()), float(J_fixed.max())],
               "J_fixed_by_seed": {str(x["seed"]): float(j) for x, j in sorted(zip(rs, J_fixed), key=lambda p: p[0]["seed"])},
               "gap_to_bo_ddp": iqm(J_fixed) / (-ddp_R) - 1 if ddp else None,
               "return_random": stat("random_start", "return_mean")[0],
               "return_random_std": stat("random_start", "return_mean")[1],
               "energy": stat("fixed_start", "energy_mean")[0], "time": stat("fixed_start", "time_mean")[0],
               "terminal_error": stat("fixed_start", "terminal_error_mean")[0],
               "success_fixed": stat("fixed_start", "success_rate")[0],
               "success_random": stat("random_start", "success_rate")[0],
               "env_steps": int(np.mean([x["train"].get("timesteps", 0) for x in rs])),
               "train_wall_s": float(np.mean([x["train"].get("train_wall_s", 0.0) for x in rs])),
               "inference_ms_per_step": stat("fixed_start", "inference_ms_per_step")[0]}
        flats = [x.get("flat_at_end") for x in rs if x.get("flat_at_end") is not None]
        row["flat_at_end"] = [sum(flats), len(flats)] if flats else None
        steps = [int(x["train"].get("timesteps", 0)) for x in rs]
        row["env_steps_range"] = [min(steps), max(steps)]
        row["raised"] = sum(bool(raises(x)) for x in rs)                      # budgets raised (raise_target)
        row["raise_blocked"] = sum("raise_blocked" in x for x in rs)            # to be raised, state gone
        row["retrained"] = sum(any(r.get("retrained") for r in raises(x)) for x in rs)   # raised by a new run
        errors = np.array([x["random_start"]["terminal_errors"] for x in rs])      # (seeds, starts)
        successes, n = int(np.sum(errors < 0.1)), int(errors.size)
        row["success_random_wilson95"] = list(wilson_interval(successes, n))
        row["random_starts"] = int(errors.shape[1])
        if ddp:
            J_star = -np.array(ddp[0]["random_start"]["returns"])
            scores = _scores(rs, J_star)
            row["score_random"] = interval_estimates({"s": scores}, reps=reps)["s"]
            fb = groups.get((system, ratio, "bo-ddp-feedback"))
            if fb and contender != "bo-ddp-feedback":
                row["p_better_than_feedback"] = probability_of_improvement(scores, _scores(fb, J_star), reps=reps)
        rows.append(row)
    lines = ["| system | w_t/w_e | contender | seeds | J, paper's start: IQM (range) | J / J_BO-DDP − 1 | "
             "score J*/J, random starts: IQM [95 % CI] | success, random starts [95 %] | P(above BO-DDP feedback) | "
             "env steps | flat at the end | train wall per run [s] | ms/step |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        gap = f"{r['gap_to_bo_ddp']:+.2g}" if r["gap_to_bo_ddp"] is not None else "-"
        sc = r.get("score_random")
        score = f"{sc['iqm']:.3f} [{sc['iqm_low']:.3f}, {sc['iqm_high']:.3f}]" if sc else "-"
        lo, hi = r["success_random_wilson95"]
        pi = r.get("p_better_than_feedback")
        poi = f"{pi['p']:.2f} [{pi['low']:.2f}, {pi['high']:.2f}]" if pi else "-"
        fl = r.get("flat_at_end")
        flat = f"{fl[0]} of {fl[1]}" if fl else "-"
        flat += f", {r['raised']} raised" if r.get("raised") else ""
        flat += f" ({r['retrained']} trained again from step 0)" if r.get("retrained") else ""
        flat += f", {r['raise_blocked']} not raisable (state gone)" if r.get("raise_blocked") else ""
        lo_s, hi_s = r.get("env_steps_range", [r["env_steps"]] * 2)
        steps = f"{lo_s}" if lo_s == hi_s else f"{lo_s}-{hi_s}"
        lines.append(f"| {r['system']} | {_ratio_name(r['ratio'])} | {r['contender']} | {r['seeds']} | "
                     f"{r['J_fixed_iqm']:.4g} ({r['J_fixed_range'][0]:.3g}-{r['J_fixed_range'][1]:.3g}) | {gap} | "
                     f"{score} | {100 * r['success_random']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] of "
                     f"{r['seeds'] * r['random_starts']} | {poi} | {steps} | {flat} | {r['train_wall_s']:.0f} | "
                     f"{r['inference_ms_per_step']:.2f} |")
    return rows, "\n".join(lines) + "\n"


def contender_styles(plt) -> dict[str, tuple]:
    """(colour, line style) per contender, the same in every panel of the comparison's figures (the axes'
    colour cycle would follow a contender's place among those a cell has): the planner's modes black and
    grey (they overlap where a learner is compared with them), each learner a tab10 colour other than grey."""
    styles = {"bo-ddp-open_loop": ("k", "-"), "bo-ddp-feedback": ("0.45", "--"), "bo-ddp-mpc": ("0.7", ":")}
    tab10 = [c for i, c in enumerate(plt.get_cmap("tab10").colors) if i != 7]
    return styles | dict(zip([c for c in CONTENDERS if c not in styles], [(c, "-") for c in tab10]))


def profiles(rows: list[dict], records: list[dict], out: Path) -> None:
    """Performance profiles (rliable): the fraction of (seed, random start) scores J*/J above τ, per cell; one
    row per system, its ratios left to right, each contender one colour in every panel and one legend below."""
    from planners.plotting import pyplot, save_figure
    from planners.rl.stats import performance_profile

    cells = sorted({(r["system"], r["ratio"]) for r in rows}, key=lambda k: (k[0], k[1]))
    systems = sorted({c[0] for c in cells})
    cols = max(sum(c[0] == s for c in cells) for s in systems)
    plt = pyplot()
    fig = plt.figure(figsize=(5 * cols, 3.8 * len(systems) + 0.8))
    grid_spec = fig.add_gridspec(len(systems) + 1, cols, height_ratios=[1] * len(systems) + [0.18])
    axes = [fig.add_subplot(grid_spec[systems.index(c[0]), [q for q in cells if q[0] == c[0]].index(c)])
            for c in cells]
    styles = contender_styles(plt)
    taus = np.linspace(0.0, 1.05, 106)
    shown = {}
    for ax, (system, ratio) in zip(axes, cells):
        ddp = [x for x in records if (x["system"], x["ratio"], x["contender"]) == (system, ratio, "bo-ddp-open_loop")]
        if not ddp:
            continue
        J_star = -np.array(ddp[0]["random_start"]["returns"])
        scores = {}
        for contender in CONTENDERS:
            rs = [x for x in records if (x["system"], x["ratio"], x["contender"]) == (system, ratio, contender)]
            if rs:
                scores[contender] = _scores(rs, J_star)
        for name, frac in performance_profile(scores, taus).items():
            shown[name], = ax.plot(taus, frac, color=styles[name][0], ls=styles[name][1], label=name)
        ax.set_xlabel("normalized score τ (J*/J)")
        ax.set_ylabel("fraction of runs × starts with score > τ")
        ax.set_title(f"{system}, w_t/w_e = {_ratio_name(ratio)}", fontsize=10)
        ax.grid(alpha=0.3)
    legend_ax = fig.add_subplot(grid_spec[len(systems), :])
    legend_ax.axis("off")
    names = [n for n in CONTENDERS if n in shown]   # none without the planner's runs (a sweep of one learner)
    if names:
        legend_ax.legend([shown[n] for n in names], names, loc="center", ncol=min(len(names), 6), fontsize=8,
                         frameon=False)
    save_figure(fig, out / "profiles.png")


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", nargs="+", default=list(SYSTEMS), choices=list(SYSTEMS))
    parser.add_argument("--contenders", nargs="+", default=None, choices=list(CONTENDERS),
                        help=f"default: {' '.join(DEFAULT_CONTENDERS)} in the headline cells, all but the off-policy "
                             "learners elsewhere")
    parser.add_argument("--ratios", type=parse_ratio, nargs="+", default=None,
                        help="only these w_t/w_e (e.g. 1 199 inf; default: every cell's)")
    parser.add_argument("--seeds", type=int, default=None, help="default: 10 for PPO, BC, DAgger in the headline "
                        "cells, 5 otherwise")
    parser.add_argument("--only-seeds", type=int, nargs="+", default=None, metavar="SEED",
                        help="run only these training seeds (the N of seed_N) of each selected cell, e.g. to run "
                             "seed 4 beside another sweep that is training seed 3 of the same cell; each must be "
                             "one of the cell's --seeds")
    parser.add_argument("--quick", action="store_true", help="a few thousand steps, one seed, N = 30")
    parser.add_argument("--backend", choices=["local", "ray"], default="local")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--label-workers", type=int, default=1,
                        help="labelling processes per DAgger run (its --workers; --workers runs jobs side by side)")
    parser.add_argument("--ppo-steps", type=int, default=None, help="default: 5M in the headline cells, 1M elsewhere")
    parser.add_argument("--off-policy-steps", type=int, default=None, help="SAC, TD3, BC-seeded SAC (default 200k)")
    parser.add_argument("--raise-budget", type=float, default=None, metavar="F",
                        help="continue every finished PPO/SAC/TD3/BC-SAC run whose learning curve is not flat at "
                             "the end (issue 18.3's plateau criterion) to F times its budget, from its saved state")
    parser.add_argument("--raise-retrain", action="store_true",
                        help="with --raise-budget: a run to be raised whose saved state is gone (it is not in git) "
                             "is trained again from step 0 to F times its budget with its seed, replacing the "
                             "finished run (recorded as retrained; its CPU still counted), instead of being "
                             "reported as not raisable")
    parser.add_argument("--plan-out", type=Path, default=None,
                        help="with --plan: also write DIR/plan.md and DIR/plan.json (the docs read them)")
    parser.add_argument("--plan", action="store_true", help="only print the runs and their estimated CPU-hours")
    parser.add_argument("--summarize", action="store_true",
                        help="only tabulate the runs that have finished (the rest are listed as missing)")
    parser.add_argument("--out", type=Path, default=Path("results/compare"),
                        help="the sweep's directory (results/rl holds the first, short-budget comparison)")
    parser.add_argument("--dagger-study", type=Path, default=Path("results/dagger"),
                        help="experiments/dagger_study.py's directory: its finished seeds are the sweep's DAgger "
                             "runs of their cells (not trained again)")
    args = parser.parse_args(argv)
    if args.raise_retrain and not args.raise_budget:
        parser.error("--raise-retrain needs --raise-budget F (the budget the runs are trained again to)")
    if args.quick:
        args.seeds = 1
    jobs = jobs_for(args)
    if args.only_seeds is not None:   # these training seeds of each selected cell, no others (tables: the whole sweep)
        have = {j["seed"] for j in jobs}
        unknown = sorted(set(args.only_seeds) - have)
        if unknown:
            raise SystemExit(f"--only-seeds {' '.join(map(str, unknown))}: not a training seed of any selected cell "
                             f"(they have seeds {', '.join(map(str, sorted(have)))}; --seeds sets how many)")
        jobs = [j for j in jobs if j["seed"] in args.only_seeds]
    if args.plan:
        rows = plan_rows(jobs)
        text = plan(jobs, rows)
        print(text)
        if args.plan_out:   # the committed plan (results/compare): the table and its numbers for the docs
            args.plan_out.mkdir(parents=True, exist_ok=True)
            (args.plan_out / "plan.md").write_text(text)
            (args.plan_out / "plan.json").write_text(json.dumps(rows, indent=1))
        return []
    t0 = time.perf_counter()
    todo = [j for j in jobs if not j.get("deferred")]
    print(f"{len(todo)} runs ({sum(_done(j) for j in todo)} already done"
          + (f"; {len(jobs) - len(todo)} deferred, not run: name the contender to run them" if len(todo) < len(jobs)
             else "") + ")", flush=True)
    if not args.summarize:
        run_all(todo, args.backend, args.workers)
    # the tables are always of the whole sweep in --out (every system, ratio and default contender, and
    # whatever this invocation ran besides), so that a partial invocation does not overwrite them with a part
    whole = jobs_for(argparse.Namespace(**{**vars(args), "systems": list(SYSTEMS), "ratios": None,
                                           "contenders": None, "seeds": 1 if args.quick else None}))
    known = {j["dir"] for j in whole}
    whole += [j for j in jobs if j["dir"] not in known]
    evaluated = [(j, _evaluated(j)) for j in whole]
    missing = [j for j, r in evaluated if r is None and not j.get("deferred")]
    deferred = [j for j, r in evaluated if r is None and j.get("deferred")]
    pending = [j for j, r in evaluated if r is not None and pending_raise(j, r) is not None]   # raises to run
    jobs = [j for j, r in evaluated if r is not None]
    if not jobs:
        raise SystemExit("no run of this sweep has finished yet: nothing to summarize")
    records = [r for _, r in evaluated if r is not None]
    for j, r in zip(jobs, records):
        r["flat_at_end"] = flat_at_end(Path(j["dir"]), up_to=r["train"].get("timesteps"))
    rows, md = table(records, reps=200 if args.quick else 2000)
    if missing:
        md += "\n" + missing_runs(missing)
    if deferred:
        md += "\n" + deferred_runs(deferred)
    stale = [(j, why) for j in missing for why in [stale_settings(j)] if why]
    if stale:
        md += ("\nTrained with other settings than the YAML's now, so neither counted nor continued (move the "
               "directory aside to train it again): " + "; ".join(
                   f"{j['system']} {_ratio_name(j['ratio'])} {j['contender']} seed {j['seed']} ({why})" for j, why in stale)
               + ".\n")

    def names(js: list[dict]) -> str:
        return ", ".join(f"{j['system']} {_ratio_name(j['ratio'])} {j['contender']} seed {j['seed']}" for j in js)

    # what this invocation's --raise-budget leaves to run: printed, not written into comparison.md, which
    # is of the whole sweep whatever the invocation (a --summarize without --raise-budget would drop it)
    gone = [j for j in pending if _raise_blocks(j)]
    pending = [j for j in pending if j not in gone]
    to_raise = ""
    if pending:
        to_raise += (f"\nNot flat at the end, so still to be continued to {args.raise_budget:g}× their budget "
                     f"(--raise-budget; tabulated at their budget until then): {names(pending)}.\n")
    if gone:   # never tried: a raise would find them not raisable (raise_blocked)
        to_raise += (f"\nNot flat at the end, but their saved state is not on this machine, so they cannot be "
                     f"continued to {args.raise_budget:g}× their budget (--raise-retrain trains them again from step 0): "
                     f"{names(gone)}.\n")
    spent = cpu_hours_spent(records)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "comparison.json").write_text(json.dumps(rows, indent=2, default=float))
    (args.out / "comparison.md").write_text(md + f"\nTraining and planning time of these runs: {spent:.2f} CPU-hours "
                                            f"(single-thread runs; evaluation not counted{_untimed_note(records)}).\n")
    learning_curves(records, jobs, args.out)
    profiles(rows, records, args.out)
    print(md + to_raise)
    print(f"sweep took {time.perf_counter() - t0:.0f} s; the runs' training time {spent:.2f} CPU-hours")
    return rows


if __name__ == "__main__":
    main()
