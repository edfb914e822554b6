"""DAgger with BO-DDP as the expert (Ross, Gordon & Bagnell 2011), the planner's natural form as a teacher.

Round 0 is behaviour cloning on BO-DDP demonstrations from random starts. Every later round rolls out the
current learner (in round i the expert's action is executed instead with probability β_i = β^i), labels
**every visited state** with the planner's action from that state (a solve of the remaining horizon,
warm-started from the label solve of the previous step rolled out closed loop from the state, as MPC
re-plans start), adds the labelled states to the
aggregate dataset and refits the policy on all of it. Labelling runs in worker processes (joblib/loky),
or on Ray with backend="ray".

The run directory has the layout of the other learners (model.zip, vecnormalize.pkl, policy.pt,
config.json, result.json), so `planners.rl.evaluate.evaluate_run` and `bo-ddp evaluate` work on it, plus
dataset.npz (the aggregate: observations, physical and normalized actions, the expert's J from each
state, the float64 states, step indices and targets, the executed actions (physical and normalized) with
their rewards, next observations and terminal flags, episode and round ids, and the labelling env's
reward_signature() as env_signature; `planners.rl.datasets.to_minari` exports it, and an off-policy
learner's replay buffer can be seeded with its executed transitions: `planners.rl.train.train(demos=)`) and
rounds.json (per round: labels, the expert's seconds, evaluation). The expert's seconds are the solver's
own clock summed over the labels (expert_cpu_s: a one-thread solve's wall time, which a loaded machine
inflates) and, in runs started since 2026-12-22, the labels' and fits' process CPU time (expert_process_cpu_s,
fit_cpu_s); result.json then has the run's train_cpu_s (this process's CPU time plus the labels' in worker
processes) with train_cpu_known.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from bo_ddp_gym.wrappers import to_normalized, to_physical
from planners.warmcheck import WarmCheck, better

EVAL_SEED_FIXED, EVAL_SEED_RANDOM = 50_000, 60_000
EXPERT_WEIGHTS = ("w_e", "w_t", "w_f")   # the cost weights of eq. (9) a smoothed expert may change


@dataclasses.dataclass
class Label:
    """The planner's action at one visited state, and what it cost to get."""

    action: np.ndarray     # physical [u, τ]
    J: float               # the planned cost-to-go from the state
    solve_time_s: float
    converged: bool
    gains: np.ndarray | None = None   # ∂[u, τ]/∂x (m+1, n): the plan's first DDP gain, 0 where the action is clipped
    cpu_s: float = math.nan   # process CPU seconds of the whole label (warm start, kernel loading, solves)
    checked: bool = False     # WarmCheck flagged the warm-started plan, so a cold solve was run too
    replaced: bool = False    # … and its plan was the better one: the warm start had been trapped


def expert_label(env, x: np.ndarray, k: int, target: np.ndarray, previous=None, max_iter: int = 1000,
                 check: WarmCheck | None = WarmCheck(), paid: float | None = None, warm_max_iter: int | None = None):
    """(Label, plan) of the planner at state x, step k of env's task: a solve of the remaining N − k steps,
    warm-started from `previous` (the plan of the label at step k − 1) when given: that plan shifted by one
    step and rolled out from x closed loop with its gains (planners.realtime.warm_start_nominal), so a
    state the learner moved off the planned path starts from the plan's own correction. Measured on 180
    learner-visited quadcopter states (w_t/w_e = 199): never above a cold solve's J by more than 1e-8
    (relative; 3 labels 0.1 % below it), 0.04 CPU-s per label against ~0.5-1 s cold; replaying the shifted
    controls open loop instead left 19 of them above the cold J by more than 1e-3, one by 1,300×.

    A warm start can also trap the label: at w_t/w_e = ∞ (w_e = 0, bang-bang controls) a warm-started solve
    converged to a plan that misses the target (J up to 16× a cold solve's). So a warm-started plan that
    `check` flags (WarmCheck: its J rose above the previous plan's prediction, or it ends much farther from
    the target; None: never) is checked against a cold solve from x, and the plan of lower J is the label
    (Label.checked, Label.replaced). `paid`: the stage cost paid on the step from the previous label's
    state to x (the env's −reward; default the previous plan's own first step's).

    warm_max_iter: at most this many iterations for the warm-started solve (default max_iter; a cold solve,
    the first label of an episode or a check's, always gets max_iter). Where the optimum is flat (w_e = 0)
    a warm solve can run to the limit: on the car at w_t/w_e = ∞ the warm labels that did not converge
    within 1000 iterations were a fifth of the labels and ~3/4 of their CPU time. Capping them does not pay
    there, measured (results/dagger/label_check, car-inf against car-inf-warm200): at 200 iterations the
    warm labels cost half the CPU (0.18 against 0.34 CPU-s each) but 17 % of them are trapped (J > 1e-3
    above the cold solve's; 2.8 % uncapped), in 7 traps of which WarmCheck flags the onset of 3, so the
    sweep does not use it (None)."""
    from planners.constrained import carried_multipliers, solve_constrained
    from planners.problem import Problem
    from planners.realtime import warm_start_nominal

    c0 = time.process_time()
    task = env.task
    remaining = task.horizon - k
    sub = task.remaining(remaining, x, target, getattr(env, "obstacles", None))  # the episode's layout
    problem = Problem(sub, env.planner_flow)
    if previous is not None and len(previous.T) != remaining + 1:
        previous = None

    def solve_from(previous):
        U0 = T0 = None
        if previous is not None:
            _, U0, T0 = warm_start_nominal(problem, previous, 1)
        warm = env.model.name == "quadcopter" and previous is None
        barrier = "auto" if previous is None else "off"
        more = carried_multipliers(previous, 1)   # {} without a previous constrained plan
        limit = max_iter if previous is None or warm_max_iter is None else warm_max_iter
        return solve_constrained(problem, U0=U0, T0=T0, max_iter=limit, warm_start=warm, barrier=barrier,
                                 **more)   # solve() itself when the task has no obstacles

    plan = solve_from(previous)
    seconds, checked, replaced = plan.solve_time_s + plan.load_time_s, False, False
    if paid is None and previous is not None and check is not None:
        paid = float(task.stage_cost(previous.U[0], previous.T[0]))
    if previous is not None and check is not None and check.fires(plan, previous, paid):
        cold = solve_from(None)
        seconds, checked = seconds + cold.solve_time_s + cold.load_time_s, True
        plan, replaced = better(plan, cold)   # never an infeasible plan for a feasible one
    raw = np.r_[plan.U[0], plan.T[0]]
    action = np.clip(raw, env._low, env._high)
    at_bound = (action <= env._low) | (action >= env._high)   # clipped or on the bound: the action does not move
    gains = np.where(at_bound[:, None], 0.0, plan.K[0])
    return Label(action, plan.cost, seconds, plan.converged, gains, time.process_time() - c0, checked, replaced), plan


def labelled_episodes(job: dict) -> list[dict]:
    """Worker: roll out `job["episodes"]` episodes (seeds seed0, seed0+1, …) of the learner in job["run_dir"]
    (None: the expert alone) mixed with the expert by β, labelling every visited state."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.rl.evaluate import SB3Agent

    env = gym.make(job["env_id"], **job["env_kwargs"]).unwrapped
    # the planner that labels: the env's own, or the same plant and task at other cost weights (expert_weights)
    expert_env = gym.make(job["env_id"], **job["expert_env_kwargs"]).unwrapped if job.get("expert_env_kwargs") \
        else env
    learner = SB3Agent(job["run_dir"]) if job["run_dir"] else None
    rng = np.random.default_rng(job["seed0"] + 7919)
    check = None if job.get("check") is None else WarmCheck(**job["check"])
    out = []
    for e in range(job["episodes"]):
        obs, info = env.reset(seed=job["seed0"] + e, options={"randomize_start": True})
        if expert_env is not env:   # the same start and target (the reset's draws do not depend on the weights)
            _, expert_info = expert_env.reset(seed=job["seed0"] + e, options={"randomize_start": True})
            if not (np.array_equal(expert_info["state"], info["state"])
                    and np.array_equal(expert_env.x_target, env.x_target)):
                raise RuntimeError(f"the expert's env ({job['expert_env_kwargs']}) did not reset to the env's start "
                                   "and target: its labels would be of another task")
        previous, rows, rewards, done, paid = None, [], [], False, None
        while not done:
            label, previous = expert_label(expert_env, info["state"], env.k, env.x_target, previous, check=check,
                                           paid=paid, warm_max_iter=job.get("warm_max_iter"))
            use_expert = learner is None or rng.random() < job["beta"]
            if use_expert:
                action = label.action
            else:
                a, _ = learner.predict(obs)
                action = to_physical(a, env._low, env._high)
            rows.append((obs, label, info["state"], env.k, env.x_target.copy(), action))
            obs, reward, terminated, truncated, info = env.step(action)
            rewards.append(reward)
            # the stage cost of that step at the expert's weights (WarmCheck's `paid`; −reward when the same)
            paid = -reward if expert_env is env else float(expert_env.task.stage_cost(action[:-1], action[-1]))
            done = terminated or truncated   # a learner step too: the next label starts from this plan, rolled
            # out closed loop from wherever the learner went (expert_label)
        low, high = env._low, env._high
        acts = np.array([row[1].action for row in rows])
        gains = np.array([row[1].gains for row in rows])
        executed = np.array([row[5] for row in rows])   # what was run: the learner's or the expert's action
        out.append({"observations": np.array([row[0] for row in rows], dtype=np.float32), "actions": acts,
                    "actions_normalized": to_normalized(acts, low, high).astype(np.float32),
                    "gains": gains, "gains_normalized": (2.0 / (high - low))[None, :, None] * gains,
                    "expert_J": np.array([row[1].J for row in rows]), "states": np.array([row[2] for row in rows]),
                    "steps": np.array([row[3] for row in rows]), "targets": np.array([row[4] for row in rows]),
                    "executed_actions": executed, "rewards": np.array(rewards),
                    "executed_actions_normalized": to_normalized(executed, low, high).astype(np.float32),
                    "terminals": np.arange(len(rows)) == len(rows) - 1,
                    "next_observations": np.array([row[0] for row in rows[1:]] + [obs], dtype=np.float32),
                    "expert_s": float(sum(row[1].solve_time_s for row in rows)),
                    "expert_process_s": float(sum(row[1].cpu_s for row in rows)), "pid": os.getpid(),
                    "cold_checks": int(sum(row[1].checked for row in rows)),
                    "cold_replaced": int(sum(row[1].replaced for row in rows)),
                    "converged": float(np.mean([row[1].converged for row in rows]))})
    return out


def _run_jobs(jobs: list[dict], backend: str, workers: int) -> list[dict]:
    if backend == "ray":
        import ray

        if not ray.is_initialized():  # a local instance unless RAY_ADDRESS points at a cluster
            ray.init(num_cpus=None if os.environ.get("RAY_ADDRESS") else max(workers, 1), include_dashboard=False,
                     log_to_driver=False)
        remote = ray.remote(labelled_episodes)
        results = ray.get([remote.remote(j) for j in jobs])
    elif backend == "local" and workers > 1:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=workers, backend="loky")(delayed(labelled_episodes)(j) for j in jobs)
    elif backend == "local":
        results = [labelled_episodes(j) for j in jobs]
    else:
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    return [ep for batch in results for ep in batch]


def check_settings(rounds: int, episodes_per_round: int, beta: float, rollout_noise: float = 0.0,
                   workers: int = 1, gain_weight: float = 0.0, fit_tube: float = 0.0,
                   warm_max_iter: int | None = None, expert_weights: dict | None = None) -> None:
    """Raise ValueError naming the first bad DAgger setting (`dagger` and `bo-ddp train dagger` both check
    with it, the CLI before any work)."""
    if rounds < 0:
        raise ValueError(f"rounds must be >= 0, got {rounds}")
    if episodes_per_round < 1:
        raise ValueError(f"episodes_per_round must be >= 1, got {episodes_per_round}")
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta must be in [0, 1], got {beta}")
    if not (math.isfinite(rollout_noise) and rollout_noise >= 0.0):
        raise ValueError(f"rollout_noise must be a finite number >= 0, got {rollout_noise}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not (math.isfinite(gain_weight) and gain_weight >= 0.0):
        raise ValueError(f"gain_weight must be a finite number >= 0, got {gain_weight}")
    if not (fit_tube == 0.0 or (math.isfinite(fit_tube) and fit_tube >= 1.0)):
        raise ValueError(f"fit_tube must be 0 (off) or a finite number >= 1, got {fit_tube}")
    if warm_max_iter is not None and (isinstance(warm_max_iter, bool) or not isinstance(warm_max_iter, int)
                                      or warm_max_iter < 1):
        raise ValueError(f"warm_max_iter must be None or an integer >= 1, got {warm_max_iter!r}")
    if expert_weights is not None:
        if not isinstance(expert_weights, dict) or not expert_weights or set(expert_weights) - set(EXPERT_WEIGHTS):
            raise ValueError(f"expert_weights must be None or a non-empty dict of {', '.join(EXPERT_WEIGHTS)}, "
                             f"got {expert_weights!r}")
        for k, v in expert_weights.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"expert_weights must be None or a non-empty dict of {', '.join(EXPERT_WEIGHTS)}, "
                                 f"each a finite number >= 0, got {k}={v!r}")


def tube_mask(expert_J: np.ndarray, rounds: np.ndarray, factor: float) -> np.ndarray:
    """Mask of the labels whose planned cost-to-go is at most `factor` × the largest of round 0's (the
    expert's own episodes from random starts: with factor >= 1 all of round 0 is inside)."""
    expert_J = np.asarray(expert_J, dtype=float)
    return expert_J <= factor * expert_J[np.asarray(rounds) == 0].max()


def new_learner(env_id: str, algo: str, env_kwargs: dict, net_arch: list | None, seed: int):
    """A fresh DAgger learner: `algo`'s YAML settings (planners/rl/hyperparams) with `net_arch` (None: the
    YAML's) on a one-env training VecEnv of `env_kwargs` (the merged ones dagger() records in config.json).
    Returns (venv, model, hyperparameters)."""
    from planners.rl.setup import load_hyperparams, make_vec_env
    from planners.rl.train import _build_model

    hp, _ = load_hyperparams(env_id, algo)
    if net_arch is not None:
        hp["policy_kwargs"] = {"net_arch": net_arch}
    venv = make_vec_env(env_id, env_kwargs, 1, seed, training=True)
    return venv, _build_model(algo, venv, hp, seed, None), hp


def dagger(env_id: str, out: str | Path, rounds: int = 8, episodes_per_round: int = 20, seed: int = 0,
           env_kwargs: dict | None = None, initial_episodes: int | None = None, beta: float = 0.5,
           epochs: int = 200, lr: float = 1e-3, algo: str = "ppo", workers: int = 1, backend: str = "local",
           eval_episodes: int = 20, net_arch: list | None = None, resume: bool = True,
           gain_weight: float = 0.0, rollout_noise: float = 0.0, fit_tube: float = 0.0,
           check: WarmCheck | None = WarmCheck(), warm_max_iter: int | None = None,
           expert_weights: dict | None = None) -> dict:
    """Train a policy by DAgger with BO-DDP labels; returns the result dict also written to result.json.

    Round 0 clones `initial_episodes` (default episodes_per_round) expert episodes from random starts;
    rounds 1..`rounds` add `episodes_per_round` learner episodes each (expert mixed in with β^i). After
    every round the policy is refit on the whole aggregate (`epochs` passes, continuing from its weights)
    and evaluated on the paper's start and on `eval_episodes` random starts (seeds disjoint from training).

    gain_weight > 0 adds the planner's feedback gains as supervision (Sobolev training, Czarnecki et al.
    2017): every label also carries K = ∂[u, τ]/∂x of its plan's first step, and the fit matches the
    policy's derivative along a random state direction per sample to K's (planners.rl.train.fit_policy).

    rollout_noise σ > 0 runs the labelled rollouts (expert and learner alike) on the plant with process
    noise x += σ·sqrt(τ)·ε (the env's `noise`), so that the aggregate covers the states a noisy plant
    visits, each still labelled with the planner's action from that state (noise injection, DART: Laskey
    et al., CoRL 2017); evaluation stays on the nominal plant. A policy trained on noise-free closed loops
    only sees the planner's own tube (measured: the quadcopter's DAgger succeeds at 10 % under σ = 0.01,
    the planner's MPC at 80 %, docs/comparison.md).

    fit_tube F >= 1 fits every round only on the labels whose planned cost-to-go is at most F × the largest
    of round 0's expert episodes (tube_mask; all labels stay in the aggregate): the labels of states an early,
    poor learner flew far from the planner's tube (measured on the quadcopter's seed 7, whose early rounds
    diverged: refitting its aggregate without the 8.5 % of labels outside 2× the expert's costs raised its
    success from 2 to 42 %, experiments/dagger_refit.py). 0: every label.

    check: when a warm-started label is checked against a cold solve (WarmCheck, expert_label; None: never).
    Runs started before 2026-12-22 had no check (their config.json has no "check" key); rounds.json counts
    the checked labels and those whose cold plan was better.

    warm_max_iter: the warm-started labels' iteration limit (expert_label; None: the cold solves' 1000),
    recorded in config.json when set.

    expert_weights {w_e, w_t, w_f}: the labels are the planner's with these cost weights of eq. (9) in place
    of the env's (the same plant, start, target, horizon and limits), while the learner is rolled out,
    rewarded and evaluated with the env's own — a smoothed expert: at w_t/w_e = ∞ (w_e = 0) the controls
    cost nothing, a plan leaves most of its steps at τ ≈ 0 with controls that act for no time (so its labels
    there are arbitrary: experiments/tau_labels.py), and a fifth of the car's labels stop unconverged at the
    iteration limit; a small w_e prices the controls on every step at a measured price (the car at ∞:
    w_e = 0.01's plans from the paper's start and two random starts cost 0.14-0.26 % more than the ∞ optimum
    when scored at ∞, w_e = 0.1's ~7 %), though its τ_k still jump from step to step. The labels' expert_J
    are the expert's costs-to-go. None: the env's own planner (recorded in config.json when set).

    Resumable by round: after every round the aggregate, the policy's weights and the counters are saved in
    out/resume (git-ignored); with `resume` a run directory holding such a state for the same configuration
    continues after its last finished round, and ends with the result an uninterrupted run gives (the
    labels of a round depend only on its seeds and the policy, each fit only on the data and its seed);
    asking a finished run for more rounds continues it with the extra rounds (raising the budget).
    """
    import torch

    from planners.rl.evaluate import evaluate_run
    from planners.rl.setup import load_hyperparams
    from planners.rl.train import fit_policy

    check_settings(rounds, episodes_per_round, beta, rollout_noise, workers, gain_weight, fit_tube, warm_max_iter,
                   expert_weights)
    if check is not None and not isinstance(check, WarmCheck):
        raise ValueError(f"check must be a WarmCheck or None, got {check!r}")
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _, env_cfg = load_hyperparams(env_id, algo)
    kwargs = {**env_cfg, **(env_kwargs or {})}
    kwargs.pop("reward_shaping", None)
    env_kwargs_eval = {k: v for k, v in kwargs.items() if k != "randomize_start"}
    venv, model, hp = new_learner(env_id, algo, kwargs, net_arch, seed)
    config = {"algo": "dagger", "policy_algo": algo, "env_id": env_id, "env_kwargs": kwargs, "seed": seed,
              "eval_env_kwargs": env_kwargs_eval, "rounds": rounds, "episodes_per_round": episodes_per_round,
              "initial_episodes": initial_episodes or episodes_per_round, "beta": beta, "epochs": epochs, "lr": lr,
              "net_arch": hp.get("policy_kwargs", {}).get("net_arch"), "workers": workers, "backend": backend,
              "check": None if check is None else dataclasses.asdict(check)}
    label_env_kwargs = dict(env_kwargs_eval)
    if rollout_noise:
        config["rollout_noise"] = float(rollout_noise)
        label_env_kwargs["noise"] = float(rollout_noise)
    if fit_tube:
        config["fit_tube"] = float(fit_tube)
    if warm_max_iter is not None:
        config["warm_max_iter"] = int(warm_max_iter)
    label_env = _make_env(env_id, label_env_kwargs)   # its box and reward signature go with the aggregate
    expert_env_kwargs = None
    if expert_weights is not None:   # the env's weights, those given replaced (w_t_over_w_e would conflict)
        config["expert_weights"] = {k: float(v) for k, v in sorted(expert_weights.items())}
        t = label_env.task
        expert_env_kwargs = {k: v for k, v in label_env_kwargs.items() if k not in ("w_t_over_w_e", *EXPERT_WEIGHTS)}
        expert_env_kwargs |= {"w_e": float(t.w_e), "w_t": float(t.w_t), "w_f": float(t.w_f)} | config["expert_weights"]
    state_jacobian = None
    if gain_weight:
        config["gain_weight"] = float(gain_weight)
        state_jacobian = _state_jacobian(env_id, env_kwargs_eval)   # ∂ observation / ∂ x
    keys = ("observations", "actions", "actions_normalized", "expert_J", "states", "steps", "targets",
            "executed_actions", "executed_actions_normalized", "rewards", "terminals", "next_observations", "gains",
            "gains_normalized")
    data: dict[str, list] = {k: [] for k in keys + ("episode", "round")}
    history, expert_s, episode_id, t_start, c_start = [], 0.0, 0, time.perf_counter(), time.process_time()
    first, earlier_s = 0, 0.0
    # process CPU seconds: the labels' (wherever they ran) and this process's own plus the labels run in other
    # processes (workers > 1, Ray); None once a segment did not record them (a state saved before 2026-12-22)
    expert_cpu, earlier_cpu, elsewhere_cpu = 0.0, 0.0, 0.0

    def run_cpu() -> float | None:   # the run's process CPU seconds so far (None: unknown)
        return None if earlier_cpu is None else earlier_cpu + time.process_time() - c_start + elsewhere_cpu
    state = _load_round_state(out, config, model) if resume else None
    if state is not None:
        data = {k: [v] for k, v in state["data"].items()}
        for key in ("gains", "gains_normalized"):   # a state saved before labels carried gains: unknown (NaN)
            if key not in data:
                M, n, m1 = len(state["data"]["actions"]), state["data"]["states"].shape[1], state["data"]["actions"].shape[1]
                data[key] = [np.full((M, m1, n), np.nan)]
        if "executed_actions_normalized" not in data:   # a state saved before 2026-12-21
            data["executed_actions_normalized"] = [to_normalized(state["data"]["executed_actions"], label_env._low,
                                                                 label_env._high).astype(np.float32)]
        history, expert_s, episode_id = state["history"], state["expert_s"], state["episode_id"]
        first, earlier_s = state["round"] + 1, state["elapsed_s"]
        expert_cpu, earlier_cpu = state.get("expert_process_s"), state.get("cpu_s")
        print(f"DAgger: resuming {out} after round {state['round']} ({history[-1]['labels']} labels)", flush=True)
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    seed_base = 1000 * (seed + 1)  # training episode seeds, disjoint from the evaluation seeds
    for r in range(first, rounds + 1):
        n_episodes = (initial_episodes or episodes_per_round) if r == 0 else episodes_per_round
        chunks = np.array_split(np.arange(n_episodes), max(1, min(workers, n_episodes)))
        jobs = [{"env_id": env_id, "env_kwargs": label_env_kwargs, "run_dir": str(out) if r > 0 else None,
                 "beta": beta ** r, "seed0": seed_base + 100 * r + int(c[0]), "episodes": len(c),
                 "check": config["check"], "warm_max_iter": warm_max_iter, "expert_env_kwargs": expert_env_kwargs}
                for c in chunks if len(c)]
        t0 = time.perf_counter()
        episodes = _run_jobs(jobs, backend, workers)
        label_wall = time.perf_counter() - t0
        for ep in episodes:
            for key in keys:
                data[key].append(ep[key])
            data["episode"].append(np.full(len(ep["actions"]), episode_id))
            data["round"].append(np.full(len(ep["actions"]), r))
            episode_id += 1
            expert_s += ep["expert_s"]
            if expert_cpu is not None:
                expert_cpu += ep["expert_process_s"]
            if ep["pid"] != os.getpid():   # its CPU time is not in this process's
                elsewhere_cpu += ep["expert_process_s"]
        obs = np.concatenate(data["observations"]).astype(np.float64)
        acts = np.concatenate(data["actions_normalized"])
        fit = tube_mask(np.concatenate(data["expert_J"]), np.concatenate(data["round"]), fit_tube) if fit_tube \
            else np.ones(len(obs), bool)
        sobolev = {}
        if gain_weight:
            sobolev = {"gains": np.concatenate(data["gains_normalized"])[fit], "state_jacobian": state_jacobian,
                       "gain_weight": float(gain_weight)}
        t0, c0 = time.perf_counter(), time.process_time()
        net, losses = fit_policy(model, algo, venv, obs[fit], acts[fit], epochs, lr, seed + r, **sobolev)
        fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
        model.save(out / "model.zip")
        venv.save(str(out / "vecnormalize.pkl"))
        torch.save(net.state_dict(), out / "policy.pt")
        fixed = evaluate_run(out, episodes=1, seed=EVAL_SEED_FIXED)
        rand = evaluate_run(out, episodes=eval_episodes, seed=EVAL_SEED_RANDOM, randomize_start=True)
        rec = {"round": r, "beta": beta ** r, "labels": int(len(obs)), "labels_fitted": int(np.sum(fit)), "new_labels": int(sum(len(e["actions"]) for e in episodes)),
               "label_wall_s": label_wall, "expert_cpu_s": expert_s, "fit_s": fit_s, "final_mse": losses[-1],
               "J_fixed": -fixed["return_mean"], "terminal_error_fixed": fixed["terminal_error_mean"],
               "J_random_median": float(np.median(-np.array(rand["returns"]))),
               "success_random": rand["success_rate"],
               "labels_converged": float(np.mean([e["converged"] for e in episodes])),
               # the new labels checked against a cold solve (WarmCheck flagged them), and of those
               # the ones whose cold plan was better (expert_label)
               "labels_cold_checked": int(sum(e["cold_checks"] for e in episodes)),
               "labels_cold_replaced": int(sum(e["cold_replaced"] for e in episodes))}
        if expert_cpu is not None:   # process CPU time (expert_cpu_s: the solver's own clock, wall time)
            rec |= {"expert_process_cpu_s": expert_cpu, "fit_cpu_s": fit_cpu}
        history.append(rec)
        (out / "rounds.json").write_text(json.dumps(history, indent=1))
        _save_round_state(out, config, model, data, history, r, expert_s, episode_id,
                          earlier_s + time.perf_counter() - t_start, expert_cpu, run_cpu())
        print(f"DAgger round {r}: {rec['labels']} labels, J {rec['J_fixed']:.5g} from the paper's start, random starts "
              f"median J {rec['J_random_median']:.5g}, success {100 * rec['success_random']:.0f}%  "
              f"(expert {expert_s:.0f} CPU-s so far)", flush=True)
    np.savez_compressed(out / "dataset.npz", **{k: np.concatenate(v) for k, v in data.items()},
                        env_signature=np.array(json.dumps(label_env.reward_signature())))
    result = {"algo": "dagger", "policy_algo": algo, "env_id": env_id, "seed": seed, "timesteps": 0,
              "labels": history[-1]["labels"], "expert_cpu_s": expert_s, "rounds": rounds,
              "train_wall_s": earlier_s + time.perf_counter() - t_start}
    if run_cpu() is not None and expert_cpu is not None:
        result |= {"train_cpu_s": run_cpu(), "train_cpu_known": True, "expert_process_cpu_s": expert_cpu}
    else:
        result["train_cpu_known"] = False
    (out / "result.json").write_text(json.dumps(result, indent=2))
    return result


def rounds_curve(rounds: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """A DAgger run's learning curve from its rounds.json records (`dagger` writes them): the aggregated
    labels after each round (its x axis, as env steps are a learner's) and J from the paper's start then,
    each (rounds + 1,). What its plateau criterion (planners.rl.stats.plateau) is read on."""
    return np.array([r["labels"] for r in rounds], dtype=float), np.array([r["J_fixed"] for r in rounds], dtype=float)


def _make_env(env_id: str, env_kwargs: dict):
    """The unwrapped env (its action box, reward signature, observation layout)."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    return gym.make(env_id, **env_kwargs).unwrapped


def _state_jacobian(env_id: str, env_kwargs: dict) -> np.ndarray:
    """∂ observation / ∂ x of the env's observations (for the gain supervision)."""
    from bo_ddp_gym.envs.batch import observation_state_jacobian

    env = _make_env(env_id, env_kwargs)
    L = env.layouts
    return observation_state_jacobian(env.task.n, None if L is None else L.indices,
                                      0 if L is None else len(L.nominal_radii))


def _save_round_state(out: Path, config: dict, model, data: dict, history: list, r: int, expert_s: float,
                      episode_id: int, elapsed_s: float, expert_process_s: float | None = None,
                      cpu_s: float | None = None) -> None:
    """out/resume after round r: the aggregate, the policy's weights, the counters (written to temporary
    names first, the state file last, so that a run killed while saving resumes from the round before);
    expert_process_s and cpu_s, the labels' and the run's process CPU seconds so far (None: unknown)."""
    import torch

    from planners.rl.train import RESUME

    folder = out / RESUME
    folder.mkdir(exist_ok=True)
    np.savez_compressed(folder / "dagger_data.tmp.npz", **{k: np.concatenate(v) for k, v in data.items()})
    torch.save(model.policy.state_dict(), folder / "dagger_policy.tmp.pt")
    (folder / "dagger_data.tmp.npz").replace(folder / "dagger_data.npz")
    (folder / "dagger_policy.tmp.pt").replace(folder / "dagger_policy.pt")
    state = {"round": r, "expert_s": expert_s, "episode_id": episode_id, "elapsed_s": elapsed_s,
             "expert_process_s": expert_process_s, "cpu_s": cpu_s,
             "config": json.loads(json.dumps(config, default=str)), "history": history}
    (folder / "dagger_state.tmp.json").write_text(json.dumps(state, indent=1))
    (folder / "dagger_state.tmp.json").replace(folder / "dagger_state.json")


def _load_round_state(out: Path, config: dict, model) -> dict | None:
    """The state _save_round_state left in `out` for this configuration (the weights loaded into `model`),
    or None (no state, or one of another configuration: that run starts over)."""
    import torch

    from planners.rl.train import RESUME

    folder = out / RESUME
    path = folder / "dagger_state.json"
    if not path.exists():
        return None
    state = json.loads(path.read_text())
    # local or Ray: the same jobs (workers split the episodes, so they count); more rounds than the saved
    # run's continue it (a budget raised to reach a plateau), fewer than it has already done are an error
    same = [{k: v for k, v in c.items() if k not in ("backend", "rounds")}
            for c in (state["config"], json.loads(json.dumps(config, default=str)))]
    if same[0] != same[1]:
        print(f"DAgger: {path} is of another configuration; starting over", flush=True)
        return None
    if state["round"] > config["rounds"]:
        raise ValueError(f"{out} already holds {state['round']} DAgger rounds after round 0; ask for rounds >= "
                         f"{state['round']} to continue it, or use another directory (got rounds={config['rounds']})")
    with np.load(folder / "dagger_data.npz") as npz:
        state["data"] = {k: npz[k] for k in npz.files}
    model.policy.load_state_dict(torch.load(folder / "dagger_policy.pt"))
    return state
