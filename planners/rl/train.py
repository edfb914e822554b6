"""Train PPO / SAC / TD3 on a bo_ddp_gym env, or clone BO-DDP demonstrations (behaviour cloning).

A run directory holds: model.zip, vecnormalize.pkl (observation statistics, beside the model), config.json,
monitor.monitor.csv (episodes of all training envs), evaluations.npz (the evaluation callback's learning curve), checkpoints/,
resume/ (the latest full state, from which `train(..., resume=True)` continues) and result.json.
"""
from __future__ import annotations

import copy
import json
import time
import warnings
from pathlib import Path

import numpy as np

from planners.rl.setup import ALGOS, JAX_ALGOS, TRAINABLE, load_hyperparams, make_vec_env, schedule


def algo_class(algo: str):
    """The model class of `algo`: SB3's PPO/SAC/TD3, or sbx's SAC/TD3/TQC for "sbx-…" (JAX on one CPU thread:
    XLA_FLAGS is set before sbx imports jax, unless the process has set it or imported jax already)."""
    if algo in JAX_ALGOS:
        import os

        os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
        try:
            import sbx
        except ImportError:
            raise ImportError(f"{algo} needs the optional extra `sbx`: pip install -e '.[sbx]'") from None
        import jax

        if jax.config.jax_enable_x64:   # sbx's networks and optimizers are float32: x64 breaks them mid-training
            raise RuntimeError(f"{algo} needs JAX in float32, but jax_enable_x64 is on in this process: use "
                               "`with jax.enable_x64(True):` where float64 is needed instead of the global flag")
        return {"sbx-sac": sbx.SAC, "sbx-td3": sbx.TD3, "sbx-tqc": sbx.TQC}[algo]
    from stable_baselines3 import PPO, SAC, TD3

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {TRAINABLE}, got {algo!r}")
    return {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]


def discount(algo: str, hp: dict) -> float:
    """The learner's γ: the hyperparameters' `gamma`, else the algorithm class's own default (SB3's and
    sbx's 0.99), read from its signature so that it cannot drift from the library's."""
    import inspect

    if "gamma" in hp:
        return float(hp["gamma"])
    return float(inspect.signature(algo_class(algo).__init__).parameters["gamma"].default)


def _build_model(algo: str, venv, hp: dict, seed: int, tensorboard: str | None):
    import torch

    torch.set_num_threads(1)
    hp = copy.deepcopy(hp)   # the algorithms may add to nested dicts (sbx: policy_kwargs["use_sde"]); the
    #                          caller's hp is what config.json records
    hp.pop("n_envs", None)
    hp.pop("normalize", None)
    hp.pop("actor_warmup", None)   # applied by train() (warm_up_critic), which knows the run's length
    hp.pop("freeze_obs_stats", None)   # applied by train() to a BC-seeded run's statistics (_load_bc)
    policy = hp.pop("policy", "MlpPolicy")
    for key in ("learning_rate", "clip_range"):
        if key in hp:
            hp[key] = schedule(hp[key])
    if algo in ("td3", "sbx-td3"):
        from stable_baselines3.common.noise import NormalActionNoise

        std = hp.pop("action_noise_std", 0.1)
        n = venv.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(n), std * np.ones(n))
    return algo_class(algo)(policy, venv, seed=seed, verbose=0, device="cpu", tensorboard_log=tensorboard, **hp)


# learners whose actor and critic learning rates are set apart every training step (sbx's SAC and TQC; sbx's
# TD3 takes qf_learning_rate but never updates a rate after construction, so a schedule would do nothing)
WARMUP_ALGOS = ("sbx-sac", "sbx-tqc")


class WarmupRate:
    """The actor's learning rate under a critic warm-up: 0 while the run has taken at most `steps` of its
    `total` env steps, then `base`'s (an SB3 schedule of the progress remaining, 1 → 0 over the run)."""

    def __init__(self, base, steps: int, total: int) -> None:
        self.base, self.steps, self.total = base, int(steps), int(total)

    def __call__(self, progress_remaining: float) -> float:
        taken = round((1.0 - progress_remaining) * self.total)   # SB3's num_timesteps when it trains
        return 0.0 if taken <= self.steps else float(self.base(progress_remaining))


def warm_up_critic(model, algo: str, steps: int, total: int) -> None:
    """Hold the actor still for the first `steps` env steps of a `total`-step run while the critic learns:
    the actor's learning rate is 0 until then and the YAML's after (the critic's stays at the YAML's initial
    rate throughout, and the entropy weight's optimizer keeps it, as sbx builds them). Why: a BC-seeded
    actor updated from the first gradient step follows an untrained critic and loses its clone (measured:
    the car's clone at J = 7.84 from the paper's start, J = 3.1e5 after 20k SAC steps); with the actor
    frozen the critic first learns the clone's values from the demonstrations and the clone's own
    transitions (the critic warm-up of jump-start and offline-to-online RL). SB3's load rebuilds the
    schedule from `learning_rate`, so train() applies it again to a resumed model (whose run may now be
    longer: the warm-up stays `steps` env steps)."""
    if algo not in WARMUP_ALGOS:
        raise ValueError(f"actor_warmup needs a learner whose actor learning rate follows a schedule apart from "
                         f"its critic's, one of {WARMUP_ALGOS}; {algo!r} has none")
    if steps < 0:
        raise ValueError(f"actor_warmup must be >= 0 env steps, got {steps}")
    base = model.lr_schedule.base if isinstance(model.lr_schedule, WarmupRate) else model.lr_schedule
    if model.initial_qf_learning_rate is None:
        model.initial_qf_learning_rate = float(base(1.0))
    model.lr_schedule = WarmupRate(base, steps, total)


RESUME = "resume"   # the run directory's subfolder with the latest resumable state (model, statistics, buffer)


def resume_state(out: str | Path) -> Path:
    """The file whose presence makes run directory `out` resumable (out/resume/state.json, written last)."""
    return Path(out) / RESUME / "state.json"


def _resume_callback(out: Path, venv, freq: int, wall=None, cpu=None):
    """An SB3 callback that saves everything a run needs to continue (model.zip with its optimizer,
    vecnormalize.pkl, the replay buffer of SAC/TD3, state.json with the step count, `wall()` and `cpu()`, the
    training wall and process-CPU seconds so far over all segments) into out/resume every `freq` env steps,
    each file written to a temporary name and renamed, state.json last."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ResumeCheckpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last = 0

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= freq:
                self.last = self.num_timesteps
                save_resume_state(self.model, venv, out, None if wall is None else wall(),
                                  None if cpu is None else cpu())
            return True

    return ResumeCheckpoint()


def save_resume_state(model, venv, out: Path, train_wall_s: float | None = None,
                      train_cpu_s: float | None = None) -> None:
    """Write out/resume atomically enough that an interrupted write leaves the previous state usable;
    train_wall_s and train_cpu_s (the training wall and process-CPU seconds of every segment so far) go into
    state.json beside the step count."""
    import os

    d = out / RESUME
    d.mkdir(parents=True, exist_ok=True)
    model.save(d / "model.tmp.zip")
    venv.save(str(d / "vecnormalize.tmp.pkl"))
    files = [("model.tmp.zip", "model.zip"), ("vecnormalize.tmp.pkl", "vecnormalize.pkl")]
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        model.save_replay_buffer(d / "replay_buffer.tmp.pkl")
        files.append(("replay_buffer.tmp.pkl", "replay_buffer.pkl"))
    for tmp, final in files:
        os.replace(d / tmp, d / final)
    state = {"num_timesteps": int(model.num_timesteps)}
    if train_wall_s is not None:
        state["train_wall_s"] = float(train_wall_s)
    if train_cpu_s is not None:
        state["train_cpu_s"] = float(train_cpu_s)
    (d / "state.tmp.json").write_text(json.dumps(state))
    os.replace(d / "state.tmp.json", d / "state.json")


def train(algo: str, env_id: str, out: str | Path, timesteps: int, seed: int = 0, env_kwargs: dict | None = None,
          eval_freq: int | None = None, n_eval_episodes: int = 5, init_from: str | Path | None = None,
          demos: str | Path | None = None, progress_bar: bool = False, tensorboard: bool = False,
          checkpoint_freq: int | None = None, hyperparams: dict | None = None, after_eval=None,
          resume: bool = False, records_dir: str | Path | None = None) -> dict:
    """Train `algo` for `timesteps` env steps; `init_from` a BC run seeds the policy (and, for SAC/TD3,
    `demos` seeds the replay buffer; the seeded policy is evaluated before training, at step 0 of the curve); `hyperparams` override the YAML's entries (e.g. {"n_envs": 8,
    "learning_rate": "lin_3e-4", "normalize": {"clip_reward": 1e9}}). Returns the result dict also
    written to result.json. `after_eval`: an SB3 callback run after every evaluation (its parent's
    last_mean_reward is the unshaped return from the paper's start); returning False stops training.

    Resumable runs: every evaluation (or every `checkpoint_freq` steps) the run's full state is saved in
    out/resume (model with optimizer, observation/return statistics, SAC/TD3's replay buffer, the step
    count). With `resume=True` a run whose out/resume exists continues from there to `timesteps` in all
    (the learning-rate schedules see the whole run; evaluations.npz keeps the earlier evaluations),
    so a sweep killed at any point loses at most one checkpoint interval. The continuation is not
    bit-identical to an uninterrupted run (the envs restart from fresh episodes).

    `records_dir`: where the run's records (evaluations.npz, config.json, result.json) are written instead
    of `out` (the weights still go to `out`). A budget raise stages them there (experiments/rl_vs_ddp.py's
    _raise), so that the finished run's committed records stay as they were until the continued run has been
    evaluated, instead of a curve rewritten at every evaluation for hours beside an eval.json that does not
    describe it. On resume the earlier curve is read from records_dir where it has one, else from `out`."""
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    if algo not in TRAINABLE:
        raise ValueError(f"algo must be one of {TRAINABLE}, got {algo!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    records = Path(records_dir) if records_dir is not None else out
    records.mkdir(parents=True, exist_ok=True)
    hp, env_cfg = load_hyperparams(env_id, algo)
    hp.update(hyperparams or {})
    kwargs = {**env_cfg, **(env_kwargs or {})}
    freeze_obs = init_from is not None and bool(hp.get("freeze_obs_stats", True))   # a BC-seeded run's statistics
    n_envs = int(hp.get("n_envs", 1))
    normalize = hp.get("normalize")
    venv = make_vec_env(env_id, kwargs, n_envs, seed, training=True, monitor_dir=str(out), normalize=normalize,
                        gamma=discount(algo, hp))   # VecNormalize's return discount: the learner's γ
    demo_data = None
    if demos is not None and algo != "ppo":   # before anything is trained or saved
        demo_data = np.load(demos)
        check_demos_env(Path(demos), demo_data, venv)
        transition_actions(Path(demos), demo_data)
    eval_kwargs = {k: v for k, v in kwargs.items() if k not in ("reward_shaping", "randomize_start")}
    eval_env = make_vec_env(env_id, eval_kwargs, 1, seed + 10_000, training=False, normalize=normalize)
    state_file = resume_state(out)
    resumed_from, wall_before, cpu_before = 0, 0.0, 0.0   # the earlier segments' seconds (None: unknown)
    if resume and state_file.exists():
        state = json.loads(state_file.read_text())
        resumed_from = int(state["num_timesteps"])
        wall_before, cpu_before = state.get("train_wall_s"), state.get("train_cpu_s")
        previous = out / "result.json"
        if wall_before is None and previous.exists():   # a state saved before the time was recorded there
            done = json.loads(previous.read_text())
            if done.get("timesteps") == resumed_from and done.get("train_wall_known", True):
                wall_before = float(done["train_wall_s"])
        model = algo_class(algo).load(out / RESUME / "model.zip", env=venv, device="cpu",
                                       tensorboard_log=str(out / "tb") if tensorboard else None)
        stats = VecNormalize.load(str(out / RESUME / "vecnormalize.pkl"), venv.venv)
        venv.obs_rms, venv.ret_rms = stats.obs_rms, stats.ret_rms
        if (out / RESUME / "replay_buffer.pkl").exists():
            model.load_replay_buffer(out / RESUME / "replay_buffer.pkl")
    else:
        model = _build_model(algo, venv, hp, seed, str(out / "tb") if tensorboard else None)
        if init_from is not None:
            _load_bc(model, algo, venv, Path(init_from), freeze_obs=freeze_obs)
        if demo_data is not None:   # the off-policy learners' replay buffer
            _seed_replay_buffer(model, Path(demos), demo_data)
    if hp.get("actor_warmup"):   # also on a resumed model, whose run may be longer now: the warm-up's steps stay
        warm_up_critic(model, algo, int(hp["actor_warmup"]), timesteps)
    freq = eval_freq or max(timesteps // 10, 1000)
    evaluation = EvalCallback(eval_env, n_eval_episodes=n_eval_episodes, eval_freq=max(freq // n_envs, 1),
                              log_path=str(records), best_model_save_path=None, deterministic=True, verbose=0,
                              callback_after_eval=after_eval)
    curve = records / "evaluations.npz"

    def save_curve() -> None:   # the evaluations so far, in EvalCallback's layout
        np.savez(curve, timesteps=evaluation.evaluations_timesteps,
                 results=evaluation.evaluations_results, ep_lengths=evaluation.evaluations_length)

    earlier_curve = curve if curve.exists() else out / "evaluations.npz"
    if resumed_from and earlier_curve.exists():   # keep the curve of the earlier segment(s)
        earlier = np.load(earlier_curve)
        keep = earlier["timesteps"] <= resumed_from
        evaluation.evaluations_timesteps = earlier["timesteps"][keep].tolist()
        evaluation.evaluations_results = earlier["results"][keep].tolist()
        evaluation.evaluations_length = earlier["ep_lengths"][keep].tolist()
    elif init_from is not None:   # the seeded policy before any training: the curve shows what training does to it
        _append_evaluation(model, venv, eval_env, evaluation, n_eval_episodes)
        save_curve()
    t0, c0 = time.perf_counter(), time.process_time()

    def elapsed() -> float:   # training seconds over every segment so far
        return (wall_before or 0.0) + time.perf_counter() - t0

    def elapsed_cpu() -> float:   # the process's CPU seconds (every thread) over every segment so far: unlike
        return (cpu_before or 0.0) + time.process_time() - c0   # wall time, immune to pauses and other load

    callbacks = [evaluation, _resume_callback(out, venv, checkpoint_freq or freq, elapsed, elapsed_cpu)]
    if checkpoint_freq:
        callbacks.append(CheckpointCallback(max(checkpoint_freq // n_envs, 1), str(out / "checkpoints")))
    if not tensorboard:   # SB3's own logger would make an empty tempdir/SB3-<date> directory on every learn()
        from stable_baselines3.common.logger import Logger

        model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=max(timesteps - resumed_from, 0), callback=callbacks, progress_bar=progress_bar,
                reset_num_timesteps=not resumed_from)
    wall = time.perf_counter() - t0
    total, total_cpu = (wall_before or 0.0) + wall, elapsed_cpu()   # at the end of training
    _evaluate_at_end(model, venv, eval_env, evaluation, n_eval_episodes)
    save_resume_state(model, venv, out, total, total_cpu)
    if evaluation.evaluations_timesteps:   # also when this segment evaluated nothing (a 0-step continuation)
        save_curve()
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    from planners.rl.setup import FrozenRunningMeanStd

    seeding = {"init_from": str(init_from) if init_from else None, "demos": str(demos) if demos else None}
    if resumed_from and init_from is None and demos is None:   # a continuation keeps the seeding it started from
        seeding = _earlier_seeding(records, out) or seeding
    config = {"algo": algo, "env_id": env_id, "env_kwargs": kwargs, "eval_env_kwargs": eval_kwargs, "seed": seed,
              "timesteps": timesteps, "hyperparams": {k: v for k, v in hp.items()}, **seeding,
              # what the statistics are, not what this call asked for: a resumed run's come from its saved state
              "obs_stats": "frozen at the BC run's" if isinstance(venv.obs_rms, FrozenRunningMeanStd) else "running"}
    (records / "config.json").write_text(json.dumps(config, indent=2, default=str))
    # train_wall_s counts every segment of a resumed run (the time since its last checkpoint before a kill
    # is lost); train_wall_known is False when a segment's time was never recorded (older runs); the same for
    # train_cpu_s, the process CPU time (recorded since session 20: runs resumed from older states lack it)
    result = {"algo": algo, "env_id": env_id, "seed": seed, "timesteps": int(model.num_timesteps),
              "train_wall_s": total, "train_wall_known": wall_before is not None,
              "train_cpu_s": total_cpu, "train_cpu_known": cpu_before is not None,
              "segment_cpu_s": total_cpu - (cpu_before or 0.0),
              "segment_wall_s": wall, "steps_per_s": (model.num_timesteps - resumed_from) / max(wall, 1e-9),
              "resumed_from": resumed_from}
    (records / "result.json").write_text(json.dumps(result, indent=2))
    return result


def _evaluate_at_end(model, venv, eval_env, evaluation, n_eval_episodes: int) -> None:
    """The curve's evaluation at the run's last step is of the trained policy, the one saved and evaluated
    for eval.json, so that the plateau criterion's "final" evaluation (planners.rl.stats.plateau) is its:
    appended when the evaluation grid did not land on the last step (a budget that is not a multiple of the
    evaluation interval, or a raise that continues the grid), and done again when it did, since SB3
    evaluates during rollout collection, before the gradient updates that follow (measured: the car's and
    the quadcopter's SAC/TD3 curves at 300k were 0.1-19 % from their eval.json at the same step). Outside
    training time."""
    done = evaluation.evaluations_timesteps
    if model.num_timesteps == 0 or (done and done[-1] > model.num_timesteps):
        return
    if done and done[-1] == model.num_timesteps:   # the grid's evaluation there preceded the last updates
        del done[-1], evaluation.evaluations_results[-1], evaluation.evaluations_length[-1]
    _append_evaluation(model, venv, eval_env, evaluation, n_eval_episodes)


def _append_evaluation(model, venv, eval_env, evaluation, n_eval_episodes: int) -> None:
    """Evaluate the policy as it is now (the training statistics synced into the evaluation env) and append
    it to the EvalCallback's curve at the model's current step."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    sync_envs_normalization(venv, eval_env)
    returns, lengths = evaluate_policy(model, eval_env, n_eval_episodes=n_eval_episodes, deterministic=True,
                                       return_episode_rewards=True)
    evaluation.evaluations_timesteps.append(int(model.num_timesteps))
    evaluation.evaluations_results.append(list(returns))
    evaluation.evaluations_length.append(list(lengths))


def _earlier_seeding(records: Path, out: Path) -> dict | None:
    """The BC seeding ("init_from", "demos") in the config.json of the run a continuation resumes (its records
    dir's, else the run's own): a run seeded at step 0 and continued later (a budget raise calls train() with
    neither) is still a BC-seeded run. None without such a file."""
    for config in (records / "config.json", out / "config.json"):
        if config.exists():
            earlier = json.loads(config.read_text())
            return {"init_from": earlier.get("init_from"), "demos": earlier.get("demos")}
    return None


def _load_bc(model, algo: str, venv, bc_dir: Path, freeze_obs: bool = True) -> None:
    """Copy a BC (or DAgger) run's policy weights and its observation statistics: a PyTorch policy's action
    path whole (an architecture that differs there is an error naming the parameters; PPO's value net is
    copied where its shapes match), an sbx actor whole (planners.rl.bc_jax). A PyTorch BC policy cannot seed an sbx
    learner, nor the reverse: the error names the --bc-policy to clone with. With `freeze_obs` the
    statistics stay the BC data's for the whole run (planners.rl.setup.frozen_statistics: otherwise
    training's own states move them and the clone's inputs with them)."""
    from planners.rl.setup import frozen_statistics

    from stable_baselines3.common.vec_env import VecNormalize

    config = json.loads((bc_dir / "config.json").read_text()) if (bc_dir / "config.json").exists() else {}
    source = config.get("policy_algo", config.get("algo"))
    if source is not None and (source in JAX_ALGOS) != (algo in JAX_ALGOS):
        raise ValueError(f"init_from: {bc_dir} holds a {source} policy, which cannot seed {algo}: clone with "
                         f"`bo-ddp train bc --bc-policy {algo}` (or behaviour_cloning(..., algo={algo!r}))")
    if algo in JAX_ALGOS:
        from planners.rl.bc_jax import copy_actor

        copy_actor(model, algo_class(source if source in JAX_ALGOS else algo).load(bc_dir / "model.zip", device="cpu"),
                   bc_dir)
    else:
        import torch

        state = torch.load(bc_dir / "policy.pt", map_location="cpu")
        target = model.policy.actor if hasattr(model.policy, "actor") else model.policy
        own = target.state_dict()
        # the action path must come over whole (a partial copy, e.g. only PPO's log_std, would start from a
        # policy that is not the clone, silently); a PPO value net is copied only where its shapes match
        missing = [f"{k} {tuple(v.shape)} (source {tuple(state[k].shape) if k in state else 'absent'})"
                   for k, v in own.items() if _action_path(k) and (k not in state or state[k].shape != v.shape)]
        if missing:
            raise ValueError(f"init_from: the policy in {bc_dir} does not match the {type(model).__name__} policy's "
                             f"action path: {', '.join(missing)}; seed it from a policy of the learner's own "
                             f"network (policy_kwargs.net_arch)")
        own.update({k: v for k, v in state.items() if k in own and own[k].shape == v.shape})
        target.load_state_dict(own)
        if hasattr(model, "actor_target"):
            model.actor_target.load_state_dict(model.actor.state_dict())
    stats = VecNormalize.load(str(bc_dir / "vecnormalize.pkl"), venv.venv)
    venv.obs_rms = frozen_statistics(stats.obs_rms) if freeze_obs else stats.obs_rms


def _action_path(key: str) -> bool:
    """Whether a PyTorch policy parameter maps observations to actions (not PPO's value function)."""
    return "value_net" not in key and not key.startswith("vf_features_extractor")


# The fields of an env's reward_signature() that define its rewards (a mismatch is an error) and those that
# define only its transitions (a warning: e.g. clean demonstrations seeding a learner on a noisy plant)
REWARD_FIELDS = ("model", "w_e", "w_t", "w_f", "u_ref", "horizon", "tau_max", "tau_min", "reward_shaping", "obstacles",
                 "randomize_obstacles")
TRANSITION_FIELDS = ("params", "plant", "noise", "integrator", "order")


class DemosMismatch(ValueError):
    """Demonstrations whose rewards are not those of the env of the learner they would seed."""


def demos_env_differences(data, venv, *field_groups: tuple) -> list[str] | None:
    """Per group of `field_groups`, its fields of the file's env_signature that differ from venv's
    reward_signature(), as "name theirs (this learner's env: ours)" joined by "; " ("" when none differ);
    None when the file has no signature."""
    if "env_signature" not in data.files:
        return None
    theirs = json.loads(str(data["env_signature"]))
    ours = venv.env_method("reward_signature", indices=[0])[0]
    ours = json.loads(json.dumps(ours))   # the same JSON round trip as the file's (tuples → lists)
    return ["; ".join(f"{k} {theirs.get(k)!r} (this learner's env: {ours.get(k)!r})" for k in fields
                      if theirs.get(k) != ours.get(k)) for fields in field_groups]


def check_demos_env(demos: Path, data, venv) -> None:
    """Raise DemosMismatch (a ValueError) when the demonstrations' rewards are not those of the learner's env
    (another ratio, reward shaping, horizon …: the file's env_signature against venv's reward_signature(),
    naming each field); warn when only their dynamics differ, or when the file carries no signature."""
    differences = demos_env_differences(data, venv, REWARD_FIELDS, TRANSITION_FIELDS)
    if differences is None:
        warnings.warn(f"{demos} records no env_signature (made before 2026-12-21 or by another tool): its rewards "
                      "cannot be checked against this learner's env", stacklevel=3)
        return
    rewards, dynamics = differences
    if rewards:
        raise DemosMismatch(f"the demonstrations {demos} were recorded in an env with other rewards than this "
                            f"learner's: {rewards}; record them in the learner's env (its YAML env settings and "
                            "w_t/w_e; bo-ddp demos --env-kwarg KEY=VALUE)")
    if dynamics:
        warnings.warn(f"the demonstrations {demos} come from other dynamics than this learner's env: {dynamics}",
                      stacklevel=3)


def transition_actions(demos: Path, data) -> np.ndarray:
    """The normalized actions that produced a file's rewards and next observations: a demonstrations file's
    actions_normalized, a DAgger aggregate's executed_actions_normalized. A DAgger aggregate's
    actions_normalized are the planner's labels at the visited states, not the actions run from them (the
    learner's, or the expert's with probability β_i), so they cannot pair with its rewards; an aggregate
    saved before the executed actions were normalized (2026-12-21) is refused rather than guessed at."""
    if "executed_actions" not in data.files:
        return data["actions_normalized"]
    if "executed_actions_normalized" not in data.files:
        raise DemosMismatch(f"{demos} is a DAgger aggregate without executed_actions_normalized (saved before "
                            "2026-12-21): its actions are the planner's labels, not the actions that produced its "
                            "rewards, so it cannot seed a replay buffer; train DAgger again or use bo-ddp demos")
    return data["executed_actions_normalized"]


def _seed_replay_buffer(model, demos: Path, data) -> None:
    """Add the transitions of `data` (the loaded file `demos`, in the agent's normalized action space) to an
    off-policy buffer (train() has checked that they come from the learner's env: check_demos_env; and which
    actions go with the rewards: transition_actions)."""
    obs, nxt, acts, rews, dones = (data["observations"], data["next_observations"], transition_actions(demos, data),
                                   data["rewards"], data["terminals"])
    for i in range(len(acts)):
        model.replay_buffer.add(obs[i:i + 1], nxt[i:i + 1], acts[i:i + 1], rews[i:i + 1], dones[i:i + 1],
                                [{"TimeLimit.truncated": False}])


def policy_network(model, algo: str):
    """The network that maps observations to actions: SB3's policy (PPO) or its actor (SAC, TD3)."""
    return model.policy.actor if hasattr(model.policy, "actor") else model.policy


def predicted_actions(model, algo: str, x):
    """The deterministic normalized action of the policy for normalized observations x (a torch tensor)."""
    net = policy_network(model, algo)
    if algo == "ppo":
        return model.policy.get_distribution(x).distribution.mean
    return net(x, deterministic=True) if algo == "sac" else net(x)


def fit_policy(model, algo: str, venv, obs: np.ndarray, acts: np.ndarray, epochs: int, lr: float, seed: int,
               batch: int = 256, decay: bool = True, gains: np.ndarray | None = None,
               state_jacobian: np.ndarray | None = None, gain_weight: float = 0.0,
               weights: np.ndarray | None = None) -> tuple:
    """Regress the policy's deterministic action on `acts` (normalized, (M, m+1)) at `obs` (raw, (M, d)):
    the observation statistics of `venv` (VecNormalize) are set to the data's own, frozen; Adam on the mean
    squared error, its learning rate annealed from `lr` to 0 over the fit (cosine) when `decay`, so that the
    weights end at a minimum of the data's loss rather than wherever the last minibatches left them
    (measured: without it DAgger's J from the paper's start jumped by ~15 % between rounds). Returns
    (network, per-epoch last-batch losses). Used by BC and by every DAgger round.

    `weights` (M,), ≥ 0: a weighted mean squared error, the weights scaled to mean 1 over the data so that
    the learning rate means the same as without them (e.g. more weight on an episode's last steps, whose
    actions the terminal error depends on most: experiments/dagger_refit.py).

    Gain supervision (Sobolev training): with gains G (M, m+1, n) — the expert's ∂a_norm/∂x per sample, NaN
    where unknown — and state_jacobian S = ∂obs/∂x (d, n), the loss adds gain_weight × the mean Huber loss
    (δ = 1: the largest gains, ~400 at the car's last steps, do not dominate) of the policy's directional derivative along one random state direction v per sample and step,
    (π(o + εw) − π(o − εw))/2ε with w = D·S·v (D the observation normalization), against G·v; v ~ N(0, σ_x²)
    with σ_x the states' spread in the data, so that w is of unit scale (a stochastic projection of the
    Jacobian match, as in Czarnecki et al. 2017: two extra forward passes per batch, not n)."""
    import torch

    venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = obs.mean(0), obs.var(0) + 1e-8, len(obs)
    x = torch.as_tensor(venv.normalize_obs(obs), dtype=torch.float32)
    y = torch.as_tensor(np.clip(acts, -1, 1), dtype=torch.float32)
    if weights is not None:
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (len(obs),) or not np.all(np.isfinite(weights)) or np.any(weights < 0) \
                or weights.sum() <= 0:
            raise ValueError(f"weights must be {len(obs)} finite non-negative numbers, not all 0; got shape "
                             f"{weights.shape}, min {np.min(weights) if weights.size else 'none'}")
        sample_w = torch.as_tensor(weights / weights.mean(), dtype=torch.float32)[:, None]   # (M, 1)
    net = policy_network(model, algo)
    use_gains = gains is not None and gain_weight > 0
    if use_gains:
        known = torch.as_tensor(np.all(np.isfinite(gains), axis=(1, 2)), dtype=torch.float32)
        G = torch.as_tensor(np.nan_to_num(gains), dtype=torch.float32)                       # (M, m+1, n)
        DS = torch.as_tensor(state_jacobian / np.sqrt(venv.obs_rms.var + venv.epsilon)[:, None],
                             dtype=torch.float32)                                             # (d, n)
        sigma = torch.as_tensor(np.sqrt(venv.obs_rms.var[:state_jacobian.shape[1]]) + 1e-8, dtype=torch.float32)
        eps, gen = 1e-2, torch.Generator().manual_seed(int(seed))
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    steps = epochs * ((len(x) + batch - 1) // batch)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(steps, 1)) if decay else None
    losses = []
    rng = np.random.default_rng(seed)
    for _ in range(epochs):
        perm = rng.permutation(len(x))
        for i in range(0, len(x), batch):
            idx = torch.as_tensor(perm[i:i + batch])
            err = (predicted_actions(model, algo, x[idx]) - y[idx]) ** 2
            loss = torch.mean(err if weights is None else sample_w[idx] * err)
            if use_gains:
                v = torch.randn(len(idx), DS.shape[1], generator=gen) * sigma                 # (B, n)
                w = v @ DS.T                                                                  # (B, d)
                slope = (predicted_actions(model, algo, x[idx] + eps * w)
                         - predicted_actions(model, algo, x[idx] - eps * w)) / (2 * eps)       # (B, m+1)
                target = torch.einsum("bij,bj->bi", G[idx], v)
                miss = torch.nn.functional.huber_loss(slope, target, reduction="none", delta=1.0)
                loss = loss + gain_weight * torch.mean(known[idx, None] * miss)
            opt.zero_grad()
            loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
        losses.append(loss.item())
    return net, losses


def behaviour_cloning(env_id: str, demos: str | Path, out: str | Path, algo: str = "ppo", epochs: int = 200,
                      seed: int = 0, env_kwargs: dict | None = None, lr: float = 1e-3) -> dict:
    """Fit the SB3 `algo` policy network to BO-DDP demonstrations (by hand: the `imitation` package would
    downgrade gymnasium/SB3), or an sbx learner's actor (`algo` sbx-sac/sbx-td3/sbx-tqc, planners.rl.bc_jax),
    so that `train(algo, ..., init_from=out)` starts from it. Observations are normalized with the dataset's
    own statistics (stored in vecnormalize.pkl, like a trained run), actions mapped to the agent's [-1, 1]
    box. PyTorch policies are also saved as policy.pt; an sbx actor lives in model.zip."""
    import torch

    if algo not in TRAINABLE:
        raise ValueError(f"algo must be one of {TRAINABLE}, got {algo!r}")
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    hp, env_cfg = load_hyperparams(env_id, algo)
    kwargs = {**env_cfg, **(env_kwargs or {})}
    venv = make_vec_env(env_id, kwargs, 1, seed, training=True)
    data = np.load(demos)
    # a clone learns the expert's actions, not its rewards: reward shaping does not matter, the task does
    other_task, = demos_env_differences(data, venv, tuple(f for f in REWARD_FIELDS if f != "reward_shaping")
                                        + TRANSITION_FIELDS) or [None]
    if other_task:
        warnings.warn(f"the demonstrations {demos} were planned for another task than this clone's env: "
                      f"{other_task}; the clone imitates that task's optimal actions (config.json records it)",
                      stacklevel=2)
    obs, acts = data["observations"].astype(np.float64), data["actions_normalized"].astype(np.float32)
    model = _build_model(algo, venv, hp, seed, None)
    t0 = time.perf_counter()
    if algo in JAX_ALGOS:
        from planners.rl.bc_jax import fit_actor

        losses = fit_actor(model, algo, venv, obs, acts, epochs, lr, seed)
    else:
        net, losses = fit_policy(model, algo, venv, obs, acts, epochs, lr, seed)
        torch.save(net.state_dict(), out / "policy.pt")
    wall = time.perf_counter() - t0
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    config = {"algo": "bc", "policy_algo": algo, "env_id": env_id, "env_kwargs": kwargs, "seed": seed,
              "demos": str(demos), "epochs": epochs, "demos_other_task": other_task,
              "eval_env_kwargs": {k: v for k, v in kwargs.items() if k not in ("reward_shaping", "randomize_start")}}
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    result = {"algo": "bc", "policy_algo": algo, "env_id": env_id, "seed": seed, "timesteps": 0,
              "demo_transitions": int(len(obs)), "train_wall_s": wall, "final_mse": losses[-1]}
    (out / "result.json").write_text(json.dumps(result, indent=2))
    np.save(out / "bc_losses.npy", np.array(losses))
    return result
