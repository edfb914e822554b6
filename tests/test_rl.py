"""RL plumbing: training, behaviour cloning, evaluation and the comparison sweep run end to end (--quick).
Nothing here asserts RL performance."""
import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from planners.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_train_and_evaluate_cli(tmp_path, capsys):
    out = tmp_path / "ppo"
    assert main(["train", "ppo", "--env", "BODDP-Car-v0", "--timesteps", "2048", "--seed", "1", "--out", str(out),
                 "--no-progress"]) == 0
    for name in ("model.zip", "vecnormalize.pkl", "config.json", "result.json", "evaluations.npz"):
        assert (out / name).exists(), name
    assert json.loads((out / "config.json").read_text())["hyperparams"]["gamma"] == 1.0
    import pickle

    def return_discount(run):   # the discount of the return whose spread VecNormalize scales the rewards by
        return pickle.loads((run / "vecnormalize.pkl").read_bytes()).gamma

    assert return_discount(out) == 1.0
    curve, end = np.load(out / "evaluations.npz"), json.loads((out / "result.json").read_text())["timesteps"]
    assert curve["timesteps"][-1] == end and curve["timesteps"][-2] < end   # off the grid: evaluated at the end too
    from planners.rl.evaluate import evaluate_run

    final = evaluate_run(out, episodes=1)["return_mean"]   # the saved policy from the paper's start
    assert curve["results"][-1] == pytest.approx(np.full(curve["results"].shape[1], final), rel=1e-5)
    assert main(["evaluate", str(out), "--episodes", "2"]) == 0
    assert "random start" in capsys.readouterr().out
    other = tmp_path / "ppo-lr"   # --hyperparam overrides the YAML's entries, and the run records them
    assert main(["train", "ppo", "--env", "BODDP-Car-v0", "--timesteps", "512", "--out", str(other), "--no-progress",
                 "--hyperparam", "learning_rate=lin_1e-4", "--hyperparam", "n_steps=128", "--hyperparam", "gamma=0.95"]) == 0
    hp = json.loads((other / "config.json").read_text())["hyperparams"]
    assert hp["learning_rate"] == "lin_1e-4" and hp["n_steps"] == 128 and hp["gamma"] == 0.95
    assert return_discount(other) == 0.95   # the learner's gamma, as rl-zoo3 sets VecNormalize's
    from planners.rl.setup import make_vec_env
    from planners.rl.train import discount

    assert discount("ppo", {}) == 0.99 and discount("sbx-sac", {"gamma": 0.5}) == 0.5   # SB3's default, else the YAML's
    venv = make_vec_env("BODDP-Car-v0", {}, 1, 0, training=True, normalize={"gamma": 0.5, "clip_reward": 3.0}, gamma=0.9)
    assert venv.gamma == 0.5 and venv.clip_reward == 3.0   # `normalize` overrides the learner's discount
    # an option the learner would not use is refused by name, not silently dropped
    demos = tmp_path / "d.npz"
    demos.write_bytes(b"")
    for argv, option in ((["bc", "--demos", str(demos), "--hyperparam", "n_steps=8"], "--hyperparam"),
                         (["dagger", "--init-from", str(out)], "--init-from"),
                         (["ppo", "--demos", str(demos)], "--demos"),
                         (["bc", "--demos", str(demos), "--epochs", "0"], "--epochs")):
        assert main(["train", *argv, "--env", "BODDP-Car-v0", "--out", str(tmp_path / "x")]) == 2
        assert option in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    import gymnasium as gym

    from planners import BODDPPolicy, collect_demonstrations

    env = gym.make("BODDP-Car-v0", horizon=10)
    collect_demonstrations(env, BODDPPolicy(env), 1, 0, path=str(demos))
    assert main(["train", "bc", "--env", "BODDP-Car-v0", "--env-kwarg", "horizon=10", "--demos", str(demos),
                 "--epochs", "3", "--out", str(tmp_path / "bc")]) == 0
    assert len(np.load(tmp_path / "bc" / "bc_losses.npy")) == 3   # --epochs reaches the clone's fit


def test_the_curve_s_last_evaluation_is_of_the_trained_policy(tmp_path):
    """SB3 evaluates during rollout collection, before that step's gradient updates: where the grid lands on
    the last step, that evaluation is done again after them, so the curve ends with the saved policy's J."""
    from planners.rl.evaluate import evaluate_run
    from planners.rl.train import train

    hp = {"learning_starts": 20, "batch_size": 16, "buffer_size": 1000}
    train("sac", "BODDP-Car-v0", tmp_path / "sac", 100, hyperparams=hp, env_kwargs={"horizon": 20}, eval_freq=50)
    curve = np.load(tmp_path / "sac" / "evaluations.npz")
    assert curve["timesteps"].tolist() == [50, 100]
    final = evaluate_run(tmp_path / "sac", episodes=1, seed=10_000)["return_mean"]   # train()'s evaluation env seed
    assert curve["results"][-1].astype(float) == pytest.approx(np.full(curve["results"].shape[1], final), rel=1e-6)


def test_bc_learns_the_demonstrations(tmp_path):
    import gymnasium as gym

    from planners import BODDPPolicy, collect_demonstrations
    from planners.rl.evaluate import SB3Agent
    from planners.rl.train import behaviour_cloning

    env = gym.make("BODDP-Car-v0", horizon=20, reward_shaping="potential", randomize_start=True)
    demos = tmp_path / "d.npz"
    data = collect_demonstrations(env, BODDPPolicy(env), 4, 0, path=str(demos), options={"randomize_start": True})
    assert np.all(np.abs(data["actions_normalized"]) <= 1 + 1e-6)
    behaviour_cloning("BODDP-Car-v0", demos, tmp_path / "bc", epochs=150, env_kwargs={"horizon": 20})
    agent = SB3Agent(tmp_path / "bc")
    pred = np.array([agent.predict(o)[0] for o in data["observations"]])
    err_bc = np.mean((pred - data["actions_normalized"]) ** 2)
    err_mean = np.mean((data["actions_normalized"].mean(0) - data["actions_normalized"]) ** 2)
    assert err_bc < 0.5 * err_mean  # fits the expert better than its mean action does
    # the clone seeds PPO whole; a PPO of another width is refused by name (copying only the parameters
    # whose shapes happen to match, e.g. log_std, would start from a policy that is not the clone)
    import torch

    from planners.rl.train import train

    kw = {"env_kwargs": {"horizon": 20}, "eval_freq": 10_000}
    train("ppo", "BODDP-Car-v0", tmp_path / "seeded", 32, init_from=tmp_path / "bc",
          hyperparams={"n_steps": 32, "batch_size": 32, "learning_rate": 0.0}, **kw)
    clone, seeded = torch.load(tmp_path / "bc" / "policy.pt"), SB3Agent(tmp_path / "seeded").model.policy.state_dict()
    action_path = [k for k in clone if "value_net" not in k]
    assert "action_net.weight" in action_path and "log_std" in action_path
    for k in action_path:
        torch.testing.assert_close(seeded[k], clone[k], rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"does not match the PPO policy's action path: mlp_extractor.policy_net.0.weight"):
        train("ppo", "BODDP-Car-v0", tmp_path / "other", 32, init_from=tmp_path / "bc",
              hyperparams={"n_steps": 32, "batch_size": 32, "policy_kwargs": {"net_arch": [16, 16]}}, **kw)


def test_the_sweep_s_demonstrations_pay_the_rewards_of_the_learner_they_seed(tmp_path):
    """A BC-seeded learner's replay buffer gets the planner's episodes with the rewards that learner's own
    training env pays: of two YAML entries that shape differently the two files differ, and each equals a
    replay of its actions on its learner's env."""
    import gymnasium as gym

    from experiments.rl_vs_ddp import _demos
    from planners.rl.setup import load_hyperparams

    env_id, kw = "BODDP-Car-v0", {"horizon": 8, "w_t_over_w_e": 1.0}
    shaping = {a: load_hyperparams(env_id, a)[1].get("reward_shaping") for a in ("sbx-sac", "sbx-td3", "ppo")}
    shaped = next(a for a, v in shaping.items() if v)
    plain = next(a for a, v in shaping.items() if not v)   # (StopIteration: the YAML no longer has such a pair)
    _demos(env_id, kw, 1, 5, tmp_path / "shaped.npz", algo=shaped)
    _demos(env_id, kw, 1, 5, tmp_path / "plain.npz", algo=plain)
    a, b = np.load(tmp_path / "shaped.npz"), np.load(tmp_path / "plain.npz")
    np.testing.assert_allclose(a["actions"], b["actions"])   # the same planner episodes
    assert not np.allclose(a["rewards"], b["rewards"])       # paid differently
    for algo, data in ((shaped, a), (plain, b)):
        env = gym.make(env_id, **{**load_hyperparams(env_id, algo)[1], **kw})
        env.reset(seed=5, options={"randomize_start": True})
        replay = [env.step(u)[1] for u in data["actions"]]
        np.testing.assert_allclose(data["rewards"], replay, rtol=1e-12)


def test_the_critic_warm_up_holds_the_actor_still_then_lets_it_learn(tmp_path):
    """actor_warmup W: for W env steps sbx SAC's critic learns and its actor's weights stay bit for bit; the
    actor moves once W has passed; a resumed run keeps the warm-up; learners whose actor rate cannot be
    scheduled apart from the critic's (SB3's, sbx's TD3) are refused by name."""
    pytest.importorskip("sbx")
    import jax

    from planners.rl.evaluate import SB3Agent
    from planners.rl.train import RESUME, train

    def params(run, part):
        return jax.tree_util.tree_map(np.array, getattr(SB3Agent(run).model.policy, part).params)

    def same(a, b):
        return all(jax.tree_util.tree_leaves(jax.tree_util.tree_map(np.array_equal, a, b)))

    kw = {"env_kwargs": {"horizon": 20}, "eval_freq": 10_000, "seed": 3}
    hp = {"learning_starts": 20, "batch_size": 16, "buffer_size": 1000}
    train("sbx-sac", "BODDP-Car-v0", tmp_path / "start", 20, hyperparams=hp, **kw)   # no gradient step yet
    start_actor, start_qf = params(tmp_path / "start", "actor_state"), params(tmp_path / "start", "qf_state")
    train("sbx-sac", "BODDP-Car-v0", tmp_path / "held", 120, hyperparams=hp | {"actor_warmup": 120}, **kw)
    assert same(params(tmp_path / "held", "actor_state"), start_actor)            # 100 gradient steps: actor still
    assert not same(params(tmp_path / "held", "qf_state"), start_qf)              # ... the critic learned
    train("sbx-sac", "BODDP-Car-v0", tmp_path / "free", 120, hyperparams=hp | {"actor_warmup": 60}, **kw)
    assert not same(params(tmp_path / "free", "actor_state"), start_actor)        # after step 60 it learns
    # resumed past its checkpoint at step 80, the warm-up (to 100 of 160) still holds the actor
    train("sbx-sac", "BODDP-Car-v0", tmp_path / "resumed", 80, hyperparams=hp | {"actor_warmup": 100}, **kw,
          checkpoint_freq=80)
    assert (tmp_path / "resumed" / RESUME / "state.json").exists()
    before = params(tmp_path / "resumed", "actor_state")
    train("sbx-sac", "BODDP-Car-v0", tmp_path / "resumed", 95, hyperparams=hp | {"actor_warmup": 100}, **kw,
          resume=True)
    assert same(params(tmp_path / "resumed", "actor_state"), before)
    for algo in ("sbx-td3", "sac"):
        with pytest.raises(ValueError, match=f"actor_warmup needs .*{algo!r} has none"):
            train(algo, "BODDP-Car-v0", tmp_path / algo, 30, hyperparams={"learning_starts": 10, "actor_warmup": 10},
                  **kw)


@pytest.mark.parametrize("algo", ["sbx-sac", "sbx-td3"])
def test_bc_clones_into_an_sbx_actor_that_seeds_its_learner(tmp_path, algo):
    """planners.rl.bc_jax: BC on the JAX actor fits the planner's demonstrations like the PyTorch BC does, and
    `train(algo, init_from=BC run)` starts from exactly those weights and observation statistics; a PyTorch
    BC policy cannot seed an sbx learner (nor the reverse), and the error names the --bc-policy to use."""
    pytest.importorskip("sbx")
    import gymnasium as gym

    from planners import BODDPPolicy, collect_demonstrations
    from planners.rl.evaluate import SB3Agent
    from planners.rl.train import behaviour_cloning, train

    env = gym.make("BODDP-Car-v0", horizon=20, randomize_start=True)
    demos = tmp_path / "d.npz"
    data = collect_demonstrations(env, BODDPPolicy(env), 4, 0, path=str(demos), options={"randomize_start": True})
    res = behaviour_cloning("BODDP-Car-v0", demos, tmp_path / "bc", algo=algo, epochs=150, env_kwargs={"horizon": 20})
    assert res["policy_algo"] == algo and not (tmp_path / "bc" / "policy.pt").exists()
    bc = SB3Agent(tmp_path / "bc")
    pred = np.array([bc.predict(o)[0] for o in data["observations"]])
    err_bc = np.mean((pred - data["actions_normalized"]) ** 2)
    err_mean = np.mean((data["actions_normalized"].mean(0) - data["actions_normalized"]) ** 2)
    assert err_bc < 0.5 * err_mean   # fits the expert better than its mean action does
    kw = {"env_kwargs": {"horizon": 20}, "hyperparams": {"learning_starts": 10_000}, "eval_freq": 10_000}
    train(algo, "BODDP-Car-v0", tmp_path / "seeded", 64, init_from=tmp_path / "bc", **kw)   # no update yet
    import jax

    seeded = SB3Agent(tmp_path / "seeded")
    same = jax.tree_util.tree_map(np.array_equal, seeded.model.policy.actor_state.params, bc.model.policy.actor_state.params)
    assert all(jax.tree_util.tree_leaves(same))
    # the observation statistics stay the BC data's (the clone's input map), unless asked to run on
    assert seeded.vecnorm.obs_rms.count == bc.vecnorm.obs_rms.count
    np.testing.assert_array_equal(seeded.vecnorm.obs_rms.mean, bc.vecnorm.obs_rms.mean)
    assert json.loads((tmp_path / "seeded" / "config.json").read_text())["obs_stats"] == "frozen at the BC run's"
    train(algo, "BODDP-Car-v0", tmp_path / "seeded", 96, init_from=tmp_path / "bc", resume=True, **kw)
    assert SB3Agent(tmp_path / "seeded").vecnorm.obs_rms.count == bc.vecnorm.obs_rms.count   # frozen across a resume
    # continued without naming its seeding, as a budget raise continues it: the statistics stay frozen (they
    # come back from the saved state) and config.json says so, and still names the BC run it was seeded from
    train(algo, "BODDP-Car-v0", tmp_path / "seeded", 128, resume=True, **kw)
    assert SB3Agent(tmp_path / "seeded").vecnorm.obs_rms.count == bc.vecnorm.obs_rms.count
    continued = json.loads((tmp_path / "seeded" / "config.json").read_text())
    assert continued["obs_stats"] == "frozen at the BC run's" and continued["init_from"] == str(tmp_path / "bc")
    train(algo, "BODDP-Car-v0", tmp_path / "running", 64, init_from=tmp_path / "bc",
          **(kw | {"hyperparams": kw["hyperparams"] | {"freeze_obs_stats": False}}))
    running = SB3Agent(tmp_path / "running")   # its count: the BC data's plus the first reset and 64 steps since
    assert running.vecnorm.obs_rms.count == pytest.approx(bc.vecnorm.obs_rms.count + 1 + 64)
    from planners.rl.evaluate import evaluate_run

    curve = np.load(tmp_path / "seeded" / "evaluations.npz")   # step 0: the clone itself, before any training;
    assert curve["timesteps"].tolist() == [0, 64, 96, 128]   # then each segment's end, off the 10k evaluation grid
    clone = evaluate_run(tmp_path / "bc", episodes=1, seed=10_000)   # train()'s evaluation env seed
    assert np.mean(curve["results"][0]) == pytest.approx(clone["return_mean"], rel=1e-6)
    behaviour_cloning("BODDP-Car-v0", demos, tmp_path / "bc_torch", algo="sac", epochs=2, env_kwargs={"horizon": 20})
    with pytest.raises(ValueError, match=f"holds a sac policy, which cannot seed {algo}.*--bc-policy {algo}"):
        train(algo, "BODDP-Car-v0", tmp_path / "mixed", 64, init_from=tmp_path / "bc_torch", **kw)
    with pytest.raises(ValueError, match=f"holds a {algo} policy, which cannot seed sac"):
        train("sac", "BODDP-Car-v0", tmp_path / "mixed2", 64, init_from=tmp_path / "bc", **kw)


def test_demonstrations_seed_a_replay_buffer_only_from_the_learners_env(tmp_path, capsys):
    """The rewards an off-policy learner's buffer is seeded with must be those of its own env: demonstrations
    of another ratio or reward shaping are refused (naming the field, before anything is trained), other
    dynamics (a noisy plant) or a file without a signature are warned about."""
    import gymnasium as gym

    from planners import BODDPPolicy, collect_demonstrations
    from planners.rl.setup import make_vec_env
    from planners.rl.train import DemosMismatch, check_demos_env, train

    env = gym.make("BODDP-Car-v0", horizon=10)
    demos = tmp_path / "d.npz"
    collect_demonstrations(env, BODDPPolicy(env), 1, 0, path=str(demos))
    data = np.load(demos)
    assert json.loads(str(data["env_signature"])) == json.loads(json.dumps(env.unwrapped.reward_signature()))
    same = make_vec_env("BODDP-Car-v0", {"horizon": 10}, 2, 0, training=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_demos_env(demos, data, same)   # the env they were recorded in: silent
    for kwargs, named in (({"w_t_over_w_e": 3.0}, "w_t 1.0 (this learner's env: 3.0)"),
                          ({"reward_shaping": "potential"}, "reward_shaping None (this learner's env: 'potential')"),
                          ({"horizon": 12}, "horizon 10 (this learner's env: 12)"),
                          ({"obstacles": [(0.5, 0.5, 0.2)]}, "obstacles [] (this learner's env: ['Obstacle(center=(0.5, 0.5)")):
        with pytest.raises(DemosMismatch, match=re.escape(named)):
            check_demos_env(demos, data, make_vec_env("BODDP-Car-v0", {"horizon": 10} | kwargs, 1, 0, training=True))
    with pytest.warns(UserWarning, match=r"other dynamics.*noise"):
        check_demos_env(demos, data, make_vec_env("BODDP-Car-v0", {"horizon": 10, "noise": 0.01}, 1, 0, training=True))
    np.savez(tmp_path / "old.npz", **{k: data[k] for k in data.files if k != "env_signature"})
    with pytest.warns(UserWarning, match="records no env_signature"):
        check_demos_env(tmp_path / "old.npz", np.load(tmp_path / "old.npz"), same)
    # train() refuses before training (no model, no result), and the CLI says so as a usage error
    with pytest.raises(DemosMismatch, match="w_t 1.0"):
        train("sac", "BODDP-Car-v0", tmp_path / "sac", 64, env_kwargs={"horizon": 10, "w_t_over_w_e": 3.0}, demos=demos)
    assert not (tmp_path / "sac" / "result.json").exists() and not (tmp_path / "sac" / "config.json").exists()
    assert main(["train", "sac", "--env", "BODDP-Car-v0", "--env-kwarg", "horizon=10", "--wt-we", "3", "--demos",
                 str(demos), "--timesteps", "64", "--out", str(tmp_path / "cli")]) == 2
    assert "--demos: the demonstrations" in capsys.readouterr().err
    # behaviour cloning learns actions, not rewards: another task is warned about and recorded, shaping is not
    from planners.rl.train import behaviour_cloning

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        behaviour_cloning("BODDP-Car-v0", demos, tmp_path / "bc", epochs=1, env_kwargs={"horizon": 10})
        behaviour_cloning("BODDP-Car-v0", demos, tmp_path / "bc_shaped", epochs=1,
                          env_kwargs={"horizon": 10, "reward_shaping": "potential"})
    assert json.loads((tmp_path / "bc" / "config.json").read_text())["demos_other_task"] == ""
    with pytest.warns(UserWarning, match=re.escape("another task than this clone's env: w_t 1.0 (this learner's env: 3.0)")):
        behaviour_cloning("BODDP-Car-v0", demos, tmp_path / "bc3", epochs=1, env_kwargs={"horizon": 10, "w_t_over_w_e": 3.0})
    assert "w_t 1.0" in json.loads((tmp_path / "bc3" / "config.json").read_text())["demos_other_task"]


def test_compare_quick_writes_artefacts_and_restarts(tmp_path):
    from experiments import rl_vs_ddp

    args = ["--quick", "--systems", "car", "--out", str(tmp_path), "--workers", "1"]
    rows = rl_vs_ddp.main(args)
    assert {r["contender"] for r in rows} == set(rl_vs_ddp.DEFAULT_CONTENDERS)
    md = (tmp_path / "comparison.md").read_text()
    assert sum(line.startswith("|") for line in md.splitlines()) == len(rows) + 2 and "CPU-hours" in md
    by = {r["contender"]: r for r in rows}
    assert by["dagger"]["seeds"] == 1 and by["bo-ddp-mpc"]["score_random"]["iqm"] > 0.5
    assert (tmp_path / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"
    for r in rows:
        assert np.isfinite(r["return_fixed"]) and 0 <= r["success_fixed"] <= 1
        assert r["random_starts"] == 3 and 0 <= r["success_random_wilson95"][0] <= r["success_random"]
        sc = r["score_random"]
        assert sc["iqm_low"] <= sc["iqm"] <= sc["iqm_high"]
    by = {r["contender"]: r for r in rows}
    assert by["bo-ddp-open_loop"]["score_random"]["iqm"] == pytest.approx(1.0)   # J*/J* on every common start
    assert "p" in by["ppo"]["p_better_than_feedback"] and "p_better_than_feedback" not in by["bo-ddp-feedback"]
    assert by["bo-ddp-open_loop"]["flat_at_end"] is None and "flat at the end" in (tmp_path / "comparison.md").read_text()
    assert (tmp_path / "profiles.png").read_bytes()[:4] == b"\x89PNG"
    stamp = {p: p.stat().st_mtime for p in tmp_path.rglob("eval.json")}
    rl_vs_ddp.main(args)  # finished runs are skipped, not redone
    assert stamp == {p: p.stat().st_mtime for p in tmp_path.rglob("eval.json")}
    # a partial sweep's table: the finished runs only, the rest named
    (tmp_path / "car" / "1" / "ppo" / "seed_0" / "eval.json").unlink()
    partial = rl_vs_ddp.main(args + ["--summarize"])
    assert {r["contender"] for r in partial} == set(rl_vs_ddp.DEFAULT_CONTENDERS) - {"ppo"}
    # the table is of the whole sweep in --out (the quadcopter's quick runs were never run here: missing)
    n_quad = sum(j["system"] == "quadcopter" for j in rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["quadcopter"], contenders=None, seeds=1, quick=True, ppo_steps=None, off_policy_steps=None,
        out=tmp_path, ratios=None)))
    assert f"Not finished yet, so not in the table ({1 + n_quad} runs" in (tmp_path / "comparison.md").read_text()
    assert "car 1 ppo (seeds 0)" in (tmp_path / "comparison.md").read_text()
    assert not (tmp_path / "car" / "1" / "ppo" / "seed_0" / "eval.json").exists()  # nothing was trained
    plan = rl_vs_ddp.plan(rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=None, seeds=None, quick=False, ppo_steps=None, off_policy_steps=None, out=tmp_path,
        ratios=None)))
    assert "| car | 1 | ppo | 10 | 0 | 5000000 |" in plan and "| car | 0 | sbx-sac |" not in plan   # issue 18's budgets
    assert "| car | 1 | sbx-sac | 5 | 0 | 200000 |" in plan and "| car | 1 | sac |" not in plan      # SB3's only by name
    assert "Estimated total" in plan
    out = tmp_path / "plan"   # --plan-out: the table and the same numbers as JSON (what the docs' summary reads)
    rl_vs_ddp.main(["--plan", "--systems", "car", "--out", str(tmp_path), "--plan-out", str(out)])
    data = json.loads((out / "plan.json").read_text())
    row = next(r for r in data["rows"] if (r["ratio"], r["contender"]) == ("1", "ppo"))
    assert row["runs"] == 10 and row["budget"] == 5000000
    assert f"| car | 1 | ppo | 10 | 0 | 5000000 | {row['cpu_h']:.1f} |" in (out / "plan.md").read_text()
    assert data["total_cpu_h"] == pytest.approx(sum(r["cpu_h"] for r in data["rows"]))
    assert f"Estimated total: {data['total_cpu_h']:.1f} CPU-hours" in (out / "plan.md").read_text()


def test_the_plan_prices_runs_at_the_throughput_of_the_finished_ones(tmp_path):
    from experiments import rl_vs_ddp

    jobs = rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["ppo"], seeds=None, quick=False, ppo_steps=None, off_policy_steps=None,
        out=tmp_path, ratios=[0.0]))
    assert rl_vs_ddp.cpu_hours(jobs[0]) == pytest.approx(1e6 / rl_vs_ddp.RATES["car"]["ppo"] / 3600 + 0.02)
    for seed, (steps, wall, known) in enumerate([(5e6, 2500.0, True), (1e6, 1000.0, True), (1e6, 10.0, False)]):
        d = tmp_path / "car" / "1" / "ppo" / f"seed_{seed}"   # finished runs of another ratio
        d.mkdir(parents=True)
        (d / "result.json").write_text(json.dumps({"timesteps": steps, "train_wall_s": wall, "train_wall_known": known}))
    # the median of 2000 and 1000 steps/s; a run whose training time is incomplete is not a measurement
    assert rl_vs_ddp.cpu_hours(jobs[0]) == pytest.approx(1e6 / 1500.0 / 3600 + 0.02)
    assert rl_vs_ddp.measured_rate(tmp_path, "quadcopter", "ppo") is None
    dagger = [j for j in rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["dagger"], seeds=None, quick=False, ppo_steps=None, off_policy_steps=None,
        out=tmp_path, ratios=[1.0, math.inf]))]
    assert rl_vs_ddp.cpu_hours(dagger[-1]) == rl_vs_ddp.DAGGER_CPU_H[("car", math.inf)]   # the cell's own
    assert rl_vs_ddp.cpu_hours(dagger[0]) == rl_vs_ddp.DAGGER_CPU_H["car"] != rl_vs_ddp.DAGGER_CPU_H[("car", math.inf)]
    d = tmp_path / "car" / "inf" / "dagger" / "seed_0"
    d.mkdir(parents=True)
    (d / "eval.json").write_text(json.dumps({"train": {"train_wall_s": 7200.0}}))
    assert rl_vs_ddp.cpu_hours(dagger[-1]) == pytest.approx(2.0)                      # that cell's measurement
    assert rl_vs_ddp.cpu_hours(dagger[0]) == rl_vs_ddp.DAGGER_CPU_H["car"]            # not another cell's


def test_a_deferred_cell_is_priced_apart_not_run_and_reported_as_not_run_not_missing(tmp_path, monkeypatch):
    """DEFERRED (the quadcopter at inf's DAgger): the whole sweep neither runs it nor counts it in the plan's
    total, the plan and the table say why; naming the contender runs it like any other; DAgger jobs take the
    sweep's --label-workers as their labelling processes."""
    from experiments import rl_vs_ddp
    from planners.rl import dagger as dagger_module

    key = ("quadcopter", math.inf, "dagger")
    assert key in rl_vs_ddp.DEFERRED

    def jobs(contenders):
        return rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
            systems=["quadcopter"], contenders=contenders, seeds=None, quick=False, ppo_steps=None,
            off_policy_steps=None, out=tmp_path, ratios=[math.inf], label_workers=2))

    whole = jobs(None)
    deferred = [j for j in whole if j["deferred"]]
    assert {j["contender"] for j in deferred} == {"dagger"} and len(deferred) == 5
    assert all(j["deferred"] is None for j in jobs(["dagger"]))          # named: an ordinary run
    rows = rl_vs_ddp.plan_rows(whole)
    dag = next(r for r in rows["rows"] if r["contender"] == "dagger")
    assert dag["deferred"] and dag["cpu_h"] == pytest.approx(5 * rl_vs_ddp.DAGGER_CPU_H[("quadcopter", math.inf)])
    others = sum(r["cpu_h"] for r in rows["rows"] if not r["deferred"])
    assert rows["total_cpu_h"] == pytest.approx(others) and rows["deferred_cpu_h"] == pytest.approx(dag["cpu_h"])
    assert rows["left_cpu_h"] < rows["total_cpu_h"] + 1e-9
    text = rl_vs_ddp.plan(whole, rows)
    assert "| quadcopter | inf | dagger | 5 | not run (deferred) |" in text and "deferred (70.0 CPU-hours more)" in text
    note = rl_vs_ddp.deferred_runs(deferred)
    assert "quadcopter inf dagger (5 seeds, ~70 CPU-hours" in note and rl_vs_ddp.DEFERRED[key] in note

    ran = []
    monkeypatch.setattr(rl_vs_ddp, "run_all", lambda js, backend, workers: ran.extend(js))
    with pytest.raises(SystemExit, match="nothing to summarize"):
        rl_vs_ddp.main(["--systems", "quadcopter", "--ratios", "inf", "--out", str(tmp_path)])
    assert ran and not any(j["contender"] == "dagger" for j in ran)
    ran.clear()
    with pytest.raises(SystemExit):
        rl_vs_ddp.main(["--systems", "quadcopter", "--ratios", "inf", "--contenders", "dagger", "--out",
                        str(tmp_path), "--label-workers", "2"])
    assert [j["contender"] for j in ran] == ["dagger"] * 5 and {j["label_workers"] for j in ran} == {2}

    def fake_dagger(*args, workers, **kwargs):
        raise RuntimeError(f"workers={workers}")
    monkeypatch.setattr(dagger_module, "dagger", fake_dagger)
    with pytest.raises(RuntimeError, match="workers=2"):
        rl_vs_ddp.run_one(ran[0])


def test_a_run_trained_with_other_settings_than_the_yaml_is_neither_counted_nor_touched(tmp_path, capsys):
    """A finished run whose config.json differs from the YAML entry its job would train with now (a search
    replaced it) is left out of the tables and not continued in place; every committed run matches."""
    import shutil

    from experiments import rl_vs_ddp

    committed = ROOT / "results" / "compare"
    for d in sorted(committed.glob("*/*/*/seed_*")):   # the committed sweep: all of today's settings
        job = {"contender": d.parent.name, "dir": str(d), "env_id": rl_vs_ddp.SYSTEMS[d.parents[2].name][0],
               "system": d.parents[2].name, "ratio": rl_vs_ddp.parse_ratio(d.parents[1].name)}
        assert rl_vs_ddp.stale_settings(job) is None, d
    run = tmp_path / "car" / "1" / "ppo" / "seed_1"
    shutil.copytree(committed / "car" / "1" / "ppo" / "seed_1", run)
    job, = rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["ppo"], seeds=2, quick=False, ppo_steps=None, off_policy_steps=None,
        out=tmp_path, ratios=[1.0]))[1:]
    assert rl_vs_ddp.stale_settings(job) is None and rl_vs_ddp._evaluated(job) is not None
    config = json.loads((run / "config.json").read_text())
    config["hyperparams"]["policy_kwargs"]["use_sde"] = False   # what sbx added to older records: not a change
    (run / "config.json").write_text(json.dumps(config))
    assert rl_vs_ddp.stale_settings(job) is None
    config["hyperparams"]["learning_rate"] = "lin_1e-3"
    (run / "config.json").write_text(json.dumps(config))
    assert "learning_rate 'lin_1e-3' (now 'lin_3e-4')" in rl_vs_ddp.stale_settings(job)
    assert rl_vs_ddp._evaluated(job) is None and not rl_vs_ddp._done(job)
    before = {f.name: f.stat().st_mtime_ns for f in run.iterdir()}
    assert rl_vs_ddp.run_one(job)["stale"].startswith("learning_rate")
    assert {f.name: f.stat().st_mtime_ns for f in run.iterdir()} == before and "not touched" in capsys.readouterr().out
    config["hyperparams"]["learning_rate"], config["algo"] = "lin_3e-4", "sac"   # the same settings, another learner
    (run / "config.json").write_text(json.dumps(config))
    assert rl_vs_ddp.stale_settings(job) == "algo 'sac' (now 'ppo')"


def test_raise_budget_continues_a_run_that_is_not_flat_and_only_that(tmp_path, capsys):
    from experiments import rl_vs_ddp

    args = ["--quick", "--systems", "car", "--contenders", "ppo", "--out", str(tmp_path), "--workers", "1"]
    rl_vs_ddp.main(args)
    run = tmp_path / "car" / "1" / "ppo" / "seed_0"
    steps = json.loads((run / "eval.json").read_text())["train"]["timesteps"]
    jobs = rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["ppo"], seeds=1, quick=True, ppo_steps=None, off_policy_steps=None,
        out=tmp_path, ratios=None, raise_budget=2.0))

    t = (np.array([0.2, 0.4, 0.6, 0.85, 0.9, 1.0]) * steps).astype(int)

    def plant(J, t=t):   # a learning curve over the run's steps, J from the paper's start
        np.savez(run / "evaluations.npz", timesteps=t, results=-np.repeat(np.array(J)[:, None], 5, 1),
                 ep_lengths=np.ones((6, 5)))   # (the sweep's evaluations: 5 episodes each)

    plant([30, 12, 11, 10.01, 10.0, 10.0])   # flat at the end: nothing to raise
    assert rl_vs_ddp._done(jobs[0]) and rl_vs_ddp.cpu_hours(jobs[0], left=True) == rl_vs_ddp.cpu_hours(jobs[0])
    plant([30, 12, 11, 10.9, 10.5, 10.0])    # still improving (9 % in the last 20 %): its budget is raised
    flat_later = np.concatenate([t, [int(1.3 * steps), int(1.5 * steps)]]), [30, 12, 11, 10.9, 10.5, 10.0, 10.0, 10.0]
    np.savez(run / "evaluations.npz", timesteps=flat_later[0], results=-np.repeat(np.array(flat_later[1])[:, None], 5, 1),
             ep_lengths=np.ones((8, 5)))   # a raise under way: its evaluations past the record do not count
    assert rl_vs_ddp.flat_at_end(run) is True and rl_vs_ddp.flat_at_end(run, up_to=steps) is False
    assert not rl_vs_ddp._done(jobs[0])
    plant([30, 12, 11, 10.9, 10.5, 10.0])
    assert not rl_vs_ddp._done(jobs[0]) and "still to run" in rl_vs_ddp.plan(jobs)
    rl_vs_ddp.main(args + ["--summarize"])
    summarized = (tmp_path / "comparison.md").read_text()
    capsys.readouterr()
    partial = rl_vs_ddp.main(args + ["--summarize", "--raise-budget", "2"])   # tabulated at its budget until then
    assert [r["env_steps"] for r in partial if r["contender"] == "ppo"] == [steps]
    assert "still to be continued to 2× their budget" in capsys.readouterr().out   # said, and not in the tables,
    assert (tmp_path / "comparison.md").read_text() == summarized   # which are the sweep's whatever the flags
    stale = json.loads((run / "off_nominal.json").read_text())   # the old weights' cache must not survive
    for v in stale.values():
        v["return_mean"] = 123.0
    (run / "off_nominal.json").write_text(json.dumps(stale))
    # a raise killed after its first evaluation: the finished run's records are as they were (a raise takes
    # hours; a half-raised curve beside the old eval.json must not be there to commit), the curve is staged
    from planners.rl import train as train_module

    records = ("evaluations.npz", "config.json", "result.json", "eval.json", "off_nominal.json")
    committed = {f: (run / f).read_bytes() for f in records}

    def changed() -> list[str]:
        return [f for f in records if (run / f).read_bytes() != committed[f]]

    real_train = train_module.train

    class Killed(Exception):
        pass

    def killed_after_one_evaluation(*a, **kw):
        from stable_baselines3.common.callbacks import BaseCallback

        class Kill(BaseCallback):
            def _on_step(self) -> bool:
                assert changed() == []
                raise Killed

        return real_train(*a, **kw, after_eval=Kill())

    train_module.train = killed_after_one_evaluation
    try:
        with pytest.raises(Killed):
            rl_vs_ddp.main(args + ["--raise-budget", "2"])
    finally:
        train_module.train = real_train
    assert changed() == []
    staged = run / "resume" / rl_vs_ddp.RAISE_STAGE / "evaluations.npz"
    assert np.load(staged)["timesteps"][:6].tolist() == t.tolist() and np.load(staged)["timesteps"][-1] > steps
    target = 2 * rl_vs_ddp.budgets(True)["ppo"]
    saved = json.loads((run / "resume" / "state.json").read_text())["num_timesteps"]   # where it continues
    assert steps <= saved < target
    rows = rl_vs_ddp.main(args + ["--raise-budget", "2"])   # the raise again, from its saved state, to the end
    assert not staged.exists() and not (run / "resume" / rl_vs_ddp.RAISE_STAGE / "result.json").exists()
    record = json.loads((run / "eval.json").read_text())
    assert record["raise"] == {"to": target, "from": steps} and record["train"]["timesteps"] >= target
    assert json.loads((run / "result.json").read_text())["resumed_from"] == saved   # the killed raise's state
    curve = np.load(run / "evaluations.npz")["timesteps"]
    assert curve[:6].tolist() == t.tolist() and curve[-1] > steps   # the planted curve, continued
    rebuilt = json.loads((run / "off_nominal.json").read_text())   # for the continued weights
    assert rebuilt.keys() == stale.keys() and all(v["return_mean"] != 123.0 for v in rebuilt.values())
    ppo = next(r for r in rows if r["contender"] == "ppo")
    assert ppo["J_fixed_by_seed"] == {"0": -record["fixed_start"]["return_mean"]}   # the raised run's, by seed
    assert ppo["raised"] == 1 and ppo["env_steps_range"][1] >= target and "1 raised" in (tmp_path / "comparison.md").read_text()
    stamp = (run / "eval.json").stat().st_mtime
    rl_vs_ddp.main(args + ["--raise-budget", "2"])   # trained to 2x: not raised again, flat or not
    assert (run / "eval.json").stat().st_mtime == stamp
    # without its saved state a run cannot be continued: recorded, counted, and not attempted again
    import shutil

    shutil.rmtree(run / "resume")
    plant([30, 12, 11, 10.9, 10.5, 10.0], (t * record["train"]["timesteps"] / steps).astype(int))   # not flat
    rows = rl_vs_ddp.main(args + ["--raise-budget", "4"])
    record = json.loads((run / "eval.json").read_text())
    assert record["raise_blocked"]["to"] == 4 * rl_vs_ddp.budgets(True)["ppo"] and record["raise"]["to"] == target
    assert "1 raised, 1 not raisable" in (tmp_path / "comparison.md").read_text()
    assert rl_vs_ddp._done({**jobs[0], "raise_budget": 4.0})   # nothing left to run for it


def _finished_quick_run_not_flat(tmp_path, contender: str):
    """A quick car-1 sweep run of `contender`, its curve rewritten to fail the plateau rule and its resume state
    removed (a run to raise whose state is gone): (sweep args, run dir, its eval.json, its steps, curve steps)."""
    import shutil

    from experiments import rl_vs_ddp

    args = ["--quick", "--systems", "car", "--contenders", contender, "--out", str(tmp_path), "--workers", "1"]
    rl_vs_ddp.main(args)
    run = tmp_path / "car" / "1" / contender / "seed_0"
    old = json.loads((run / "eval.json").read_text())
    steps = old["train"]["timesteps"]
    t = (np.array([0.2, 0.4, 0.6, 0.85, 0.9, 1.0]) * steps).astype(int)
    np.savez(run / "evaluations.npz", timesteps=t, results=-np.repeat(np.array([30, 12, 11, 10.9, 10.5, 10.0])[:, None],
             5, 1), ep_lengths=np.ones((6, 5)))   # not flat at the end
    shutil.rmtree(run / "resume")
    return args, run, old, steps, t


def _raise_killed_at_evaluation(args: list, calls: int, check=None, **train_kw) -> None:
    """Run the sweep `args` with --raise-budget 2 --raise-retrain, its train() killed (an exception, as a kill
    would stop it) at its `calls`-th evaluation; `check(kw)` first sees train()'s keyword arguments."""
    from stable_baselines3.common.callbacks import BaseCallback

    from experiments import rl_vs_ddp
    from planners.rl import train as train_module

    real_train = train_module.train

    class Killed(Exception):
        pass

    class Kill(BaseCallback):
        n = 0

        def _on_step(self) -> bool:
            Kill.n += 1
            if Kill.n == calls:
                raise Killed
            return True

    def killed(*a, **kw):
        if check is not None:
            check(kw)
        return real_train(*a, **kw, after_eval=Kill(), **train_kw)

    train_module.train = killed
    try:
        with pytest.raises(Killed):
            rl_vs_ddp.main(args + ["--raise-budget", "2", "--raise-retrain"])
    finally:
        train_module.train = real_train


def test_raise_retrain_trains_a_run_whose_state_is_gone_again_from_step_0(tmp_path, capsys):
    """--raise-retrain: a run to be raised whose resume state is gone is trained again from step 0 to the raised
    budget with its seed, recorded as such (the replaced run's J and CPU kept), also across an interruption."""
    from experiments import rl_vs_ddp

    args, run, old, steps, t = _finished_quick_run_not_flat(tmp_path, "ppo")
    with pytest.raises(SystemExit):
        rl_vs_ddp.main(args + ["--raise-retrain"])   # needs --raise-budget
    capsys.readouterr()
    rl_vs_ddp.main(args + ["--summarize", "--raise-budget", "2"])   # not "still to be continued": it cannot be
    text = capsys.readouterr().out
    assert "still to be continued" not in text and "cannot be continued to 2× their budget" in text
    rl_vs_ddp.main(args + ["--summarize", "--raise-budget", "2", "--raise-retrain"])   # it can be trained again
    assert "still to be continued" in capsys.readouterr().out
    never_tried = rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["ppo"], seeds=1, quick=True, ppo_steps=None, off_policy_steps=None,
        out=tmp_path, ratios=None, raise_budget=2.0, raise_retrain=False))[0]   # no state: it would be blocked
    assert rl_vs_ddp.cpu_hours(never_tried) == rl_vs_ddp.cpu_hours({**never_tried, "raise_budget": None})
    rl_vs_ddp.main(args + ["--raise-budget", "2"])   # without --raise-retrain: not raisable
    assert "raise_blocked" in json.loads((run / "eval.json").read_text())
    job = rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["ppo"], seeds=1, quick=True, ppo_steps=None, off_policy_steps=None,
        out=tmp_path, ratios=None, raise_budget=2.0, raise_retrain=True))[0]
    target = 2 * rl_vs_ddp.budgets(True)["ppo"]
    assert not rl_vs_ddp._done(job) and rl_vs_ddp.cpu_hours(job, left=True) > target / rl_vs_ddp.rate(job) / 3600
    _raise_killed_at_evaluation(args, 2)   # at the second evaluation: after the first checkpoint
    assert (run / "resume" / "state.json").exists()   # the retrain's own checkpoint: it now looks continuable
    rows = rl_vs_ddp.main(args + ["--raise-budget", "2", "--raise-retrain"])   # continued, still a retrain
    record = json.loads((run / "eval.json").read_text())
    assert "raise_blocked" not in record and record["train"]["timesteps"] >= target
    assert record["raise"] == {"to": target, "from": steps, "retrained": True,
                               "J_before": -old["fixed_start"]["return_mean"],
                               "replaced_train_cpu_s": old["train"]["train_cpu_s"]}
    assert not (run / "resume" / rl_vs_ddp.RAISE_STAGE / rl_vs_ddp.RETRAIN_MARK).exists()
    assert 0 < json.loads((run / "result.json").read_text())["resumed_from"] < target   # continued the killed one
    curve = np.load(run / "evaluations.npz")["timesteps"]
    assert curve[0] < t[0] or curve.tolist()[:6] != t.tolist()   # a curve of its own, not the replaced one's
    ppo = next(r for r in rows if r["contender"] == "ppo")
    text = (tmp_path / "comparison.md").read_text()
    assert ppo["retrained"] == 1 and "1 raised (1 trained again from step 0)" in text
    new = record["train"]["train_cpu_s"] + record["train"].get("planning_s", 0.0)   # the replaced run counts too
    assert rl_vs_ddp.cpu_hours_spent([record]) == pytest.approx((new + old["train"]["train_cpu_s"]) / 3600)
    # raised a second time (still not flat; its state is there now): a continuation that keeps the first raise,
    # so the run the retrain replaced is still counted, and the run still counts as trained again
    first, steps = record["raise"], record["train"]["timesteps"]
    np.savez(run / "evaluations.npz", timesteps=(t * steps / t[-1]).astype(int), results=-np.repeat(
        np.array([30, 12, 11, 10.9, 10.5, 10.0])[:, None], 5, 1), ep_lengths=np.ones((6, 5)))
    rows = rl_vs_ddp.main(args + ["--raise-budget", "3"])
    again = json.loads((run / "eval.json").read_text())
    assert again["raise"] == {"to": 3 * rl_vs_ddp.budgets(True)["ppo"], "from": steps, "earlier": first}
    assert rl_vs_ddp.raises(again) == [again["raise"], first]
    assert rl_vs_ddp.cpu_hours_spent([again]) == pytest.approx(
        (again["train"]["train_cpu_s"] + again["train"].get("planning_s", 0.0) + old["train"]["train_cpu_s"]) / 3600)
    assert next(r for r in rows if r["contender"] == "ppo")["retrained"] == 1


def test_the_sweep_takes_a_finished_dagger_study_seed_instead_of_training_it_again(tmp_path, monkeypatch):
    import shutil

    from experiments import rl_vs_ddp

    base = ["--quick", "--systems", "car", "--contenders", "dagger", "--workers", "1"]
    rl_vs_ddp.main(base + ["--out", str(tmp_path / "own"), "--dagger-study", str(tmp_path / "none")])
    own = tmp_path / "own" / "car" / "1" / "dagger" / "seed_0"
    assert (own / "model.zip").exists() and "adopted_from" not in json.loads((own / "eval.json").read_text())["train"]
    # a DAgger-study seed of the same settings, with evaluations of its own (distinct numbers on purpose)
    study = tmp_path / "study" / "car-1" / "seed_0"
    shutil.copytree(own, study)
    ev = {"J_fixed": 11.0, "terminal_error_fixed": 0.05, "J_random": [12.0, 13.0, 14.0],
          "terminal_error_random": [0.05, 0.2, 0.01], "inference_ms_per_step": 0.3}
    (study / "final_eval.json").write_text(json.dumps(ev))
    rows = rl_vs_ddp.main(base + ["--out", str(tmp_path / "swept"), "--dagger-study", str(tmp_path / "study")])
    run = tmp_path / "swept" / "car" / "1" / "dagger" / "seed_0"
    assert sorted(p.name for p in run.iterdir()) == ["eval.json"]          # nothing trained
    rec = json.loads((run / "eval.json").read_text())
    assert rec["train"]["adopted_from"] == str(study) and rec["train"]["train_cpu_s"] > 0
    (swept_job,) = rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["dagger"], seeds=1, quick=True, ppo_steps=None, off_policy_steps=None,
        out=tmp_path / "swept", ratios=None, dagger_study=tmp_path / "moved"))
    assert rl_vs_ddp._done(swept_job)   # studies kept elsewhere now: the record still is the cell's seed
    assert rec["fixed_start"]["return_mean"] == -11.0 and rec["random_start"]["returns"] == [-12.0, -13.0, -14.0]
    assert rec["random_start"]["success_rate"] == pytest.approx(2 / 3)
    (row,) = [r for r in rows if r["contender"] == "dagger"]
    assert row["J_fixed_iqm"] == 11.0
    labels, J = rl_vs_ddp._dagger_curve(run)   # the plateau criterion reads the study's rounds
    rounds = json.loads((study / "rounds.json").read_text())
    assert labels.tolist() == [r["labels"] for r in rounds] and J.tolist() == [r["J_fixed"] for r in rounds]
    # a run the sweep has finished itself stays its own
    before = (own / "eval.json").read_text()
    rl_vs_ddp.main(base + ["--out", str(tmp_path / "own"), "--dagger-study", str(tmp_path / "study")])
    assert (own / "eval.json").read_text() == before
    # another configuration (more fitting epochs) is not the sweep's run: trained here instead
    config = json.loads((study / "config.json").read_text())
    (study / "config.json").write_text(json.dumps(config | {"epochs": config["epochs"] + 1}))
    rl_vs_ddp.main(base + ["--out", str(tmp_path / "other"), "--dagger-study", str(tmp_path / "study")])
    other = tmp_path / "other" / "car" / "1" / "dagger" / "seed_0"
    assert (other / "model.zip").exists() and "adopted_from" not in json.loads((other / "eval.json").read_text())["train"]
    (study / "config.json").write_text(json.dumps(config))
    # a cell with a DAgger variant adopts from the variant's directory (dagger_study.cell_dir) and nowhere else:
    # the plain seed adopted above is dropped, the variant's seed taken; a variant seed with the plain settings
    # is not adopted, nor is the sweep's own run of the plain settings counted (stale)
    swept = ["--out", str(tmp_path / "swept"), "--dagger-study", str(tmp_path / "study")]
    monkeypatch.setattr(rl_vs_ddp, "DAGGER_VARIANT", {("car", 1.0): {"fit_tube": 2.0}})
    (job,) = rl_vs_ddp.jobs_for(rl_vs_ddp.argparse.Namespace(
        systems=["car"], contenders=["dagger"], seeds=1, quick=True, ppo_steps=None, off_policy_steps=None,
        out=tmp_path / "swept", ratios=None, dagger_study=tmp_path / "study"))
    assert rl_vs_ddp._adopted_elsewhere(job) and not rl_vs_ddp._done(job)
    tube = tmp_path / "study" / "car-1-tube2" / "seed_0"
    shutil.copytree(study, tube)
    assert rl_vs_ddp._from_dagger_study(job) is None   # its config says fit_tube off
    (tube / "config.json").write_text(json.dumps(config | {"fit_tube": 2.0}))
    (tube / "final_eval.json").write_text(json.dumps(ev | {"J_fixed": 10.5}))
    rows = rl_vs_ddp.main(base + swept)
    rec = json.loads((run / "eval.json").read_text())
    assert rec["train"]["adopted_from"] == str(tube) and rec["fixed_start"]["return_mean"] == -10.5
    assert rl_vs_ddp._done(job) and [r["J_fixed_iqm"] for r in rows if r["contender"] == "dagger"] == [10.5]
    own_job = {**job, "dir": str(own)}
    assert rl_vs_ddp.stale_settings(own_job) == "fit_tube None (now 2.0)" and not rl_vs_ddp._done(own_job)
    monkeypatch.setattr(rl_vs_ddp, "DAGGER_VARIANT", {})   # and a plain cell does not adopt a variant's run
    (study / "config.json").write_text(json.dumps(config | {"fit_tube": 2.0}))
    assert rl_vs_ddp._from_dagger_study(job) is None and rl_vs_ddp._adopted_elsewhere(job)


def test_the_sweep_reports_whether_each_learning_curve_is_flat_at_its_end(tmp_path):
    """flat_at_end reads a run's evaluations.npz (SB3's EvalCallback layout: returns, so J = −mean) and applies
    the plateau criterion; runs without a curve, or with one evaluation in the last 20 %, are not judged."""
    from experiments import rl_vs_ddp

    def run(name, timesteps, J):
        d = tmp_path / name
        d.mkdir()
        np.savez(d / "evaluations.npz", timesteps=np.array(timesteps), results=-np.array(J, dtype=float)[:, None])
        return d

    steps = [1e6, 2e6, 3e6, 4e6, 4.5e6, 5e6]
    assert rl_vs_ddp.flat_at_end(run("flat", steps, [30, 12, 11, 10.1, 10.05, 10.0])) is True
    assert rl_vs_ddp.flat_at_end(run("improving", steps, [30, 12, 11, 10.9, 10.5, 10.0])) is False   # 9 % in the tail
    assert rl_vs_ddp.flat_at_end(run("short", [1e6, 5e6], [30, 10])) is None
    assert rl_vs_ddp.flat_at_end(tmp_path / "no_curve") is None
    # DAgger's curve: J after each round over the aggregated labels (rounds.json)
    for name, J in (("dagger_flat", [30, 12, 11, 10.1, 10.05, 10.0]), ("dagger_improving", [30, 12, 11, 10.9, 10.5, 10.0])):
        (tmp_path / name).mkdir()
        (tmp_path / name / "rounds.json").write_text(json.dumps([{"labels": 1000 * (i + 1), "J_fixed": j}
                                                                 for i, j in enumerate(J)]))
    assert rl_vs_ddp.flat_at_end(tmp_path / "dagger_flat") is True
    assert rl_vs_ddp.flat_at_end(tmp_path / "dagger_improving") is False


def test_bad_algo_and_missing_hyperparameters():
    from planners.rl.setup import load_hyperparams
    from planners.rl.train import train

    with pytest.raises(ValueError, match="algo must be one of"):
        train("dqn", "BODDP-Car-v0", "/tmp/never", 10)
    with pytest.raises(ValueError, match="no hyperparameters for 'BODDP-CartPole-v0'"):
        load_hyperparams("BODDP-CartPole-v0", "ppo")


def test_the_off_nominal_learner_row_summarizes_training_seeds_by_their_iqm(monkeypatch):
    """One collapsed seed owns the pooled mean; the IQM over training seeds (each seed's mean J over the
    evaluation starts) and the range say what a typical seed does, as the headline table does."""
    from experiments import rl_robustness

    J = {"a": [10.0, 10.0], "b": [11.0, 13.0], "c": [12.0, 12.0], "d": [13.0, 13.0], "e": [3.8e4, 3.8e4]}

    err = {"a": 0.02, "b": 0.05, "c": 0.04, "d": 0.06, "e": 4.0}   # the collapsed seed never gets near the target

    def fake(run_dir, plant_kw, seeds, tol):
        R = -np.array(J[run_dir])
        return {"returns": R, "return_mean": R.mean(), "terminal_error_mean": err[run_dir], "success_rate": 1.0,
                "inference_ms_per_step": 0.3}

    monkeypatch.setattr(rl_robustness, "learner_on_plant", fake)
    row = rl_robustness.evaluate_learner(list(J), {}, [0, 1], 0.1)
    assert row["J_seeds"] == [10.0, 12.0, 12.0, 13.0, 3.8e4]
    assert row["J_iqm"] == pytest.approx(37.0 / 3)                    # the middle three of five seeds
    assert (row["J_min"], row["J_max"]) == (10.0, 3.8e4)
    assert row["return_mean"] == pytest.approx(-np.mean(sum(J.values(), [])))   # pooled: 7611.5
    assert row["terminal_error_iqm"] == pytest.approx(0.05)                   # middle three: 0.04, 0.05, 0.06
    assert (row["terminal_error_min"], row["terminal_error_max"]) == (0.02, 4.0)
    assert row["terminal_error_mean"] == pytest.approx(0.834)                 # the mean the collapsed seed owns


def test_rl_robustness_quick_evaluates_every_contender_on_every_plant(tmp_path):
    from experiments import rl_robustness

    rows = rl_robustness.main(["--quick", "--out", str(tmp_path), "--workers", "1"])
    plants = [name for name, _ in rl_robustness.plants(True)]
    names = rl_robustness.PLANNERS + rl_robustness.LEARNERS
    assert [(r["plant"], r["contender"]) for r in rows] == [(p, c) for p in plants for c in names]
    assert all(np.isfinite(r["return_mean"]) and r["episodes"] >= 2 for r in rows)
    # the nominal plant is the planner's own model: open loop, feedback and MPC all realize the plan
    nominal = {r["contender"]: r for r in rows if r["plant"] == plants[0]}
    assert nominal["bo-ddp-open_loop"]["return_mean"] == pytest.approx(nominal["bo-ddp-feedback"]["return_mean"], rel=1e-9)
    saved = json.loads((tmp_path / "rl_robustness.json").read_text())
    assert len(saved) == len(rows) and (tmp_path / "rl_robustness.png").stat().st_size > 10_000
    md = (tmp_path / "rl_robustness.md").read_text()
    assert sum(line.startswith("|") for line in md.splitlines()) == len(rows) + 2
    assert "made with this table at a 1-minute load average of " in md   # the inference column says how busy the machine was
    assert all(r["J_iqm"] == pytest.approx(-r["return_mean"]) for r in rows)   # one training seed: its own J
    assert nominal["bo-ddp-feedback"]["J_iqm_over_feedback_minus_1"] == 0.0
    (tmp_path / "rl_robustness.png").unlink()   # --replot redraws the figure from the JSON alone
    assert rl_robustness.main(["--replot", "--out", str(tmp_path)]) == saved
    assert (tmp_path / "rl_robustness.png").stat().st_size > 10_000
    mismatch = [kw["plant"] for _, kw in rl_robustness.plants(False, "quadcopter") if "plant" in kw]
    assert {"mass": 0.468 * 1.05} in mismatch and not any("plant" in kw for _, kw in rl_robustness.plants(False, "car"))
    assert all(r["inference_ms_per_step"] > 0 for r in rows)
    # --runs: the same learners evaluated from their run directories, nothing trained; a learner without a
    # finished run is named; --dagger-runs supplies DAgger's from a DAgger-study layout
    import shutil

    cell = tmp_path / "car" / "1"
    study = tmp_path / "study" / "car-1" / "seed_0"
    shutil.copytree(cell / "dagger" / "seed_0", study)
    (study / "final_eval.json").write_text("{}")
    shutil.rmtree(cell / "dagger")
    (cell / "bc" / "seed_0" / "eval.json").unlink()
    # every learner the sweep trains in the cell is taken, the off-policy ones of a headline cell too (here a
    # copy of the PPO run stands in for a finished SAC run)
    assert {"sbx-sac", "sbx-td3", "bc-sac"} <= set(rl_robustness.sweep_learners("car", 1.0))
    assert not {"sbx-sac", "sbx-td3", "bc-sac"} & set(rl_robustness.sweep_learners("car", 0.0))
    shutil.copytree(cell / "ppo" / "seed_0", cell / "sbx-sac" / "seed_0")
    again = rl_robustness.main(["--quick", "--out", str(tmp_path / "again"), "--runs", str(tmp_path),
                                "--dagger-runs", str(tmp_path / "study")])
    assert {r["contender"] for r in again} == set(rl_robustness.PLANNERS) | {"ppo", "sbx-sac", "dagger"}
    before = {(r["plant"], r["contender"]): r["return_mean"] for r in rows}
    before.update({(p, "sbx-sac"): J for (p, c), J in before.items() if c == "ppo"})
    assert all(r["return_mean"] == pytest.approx(before[r["plant"], r["contender"]], rel=1e-9) for r in again)
    assert "not in the table: bc, sbx-td3, bc-sac." in (tmp_path / "again" / "rl_robustness.md").read_text()
    # the table records what it read, and says when the runs have moved on since
    assert rl_robustness.stale(tmp_path / "again") == []
    made = json.loads((tmp_path / "again" / rl_robustness.RUNS).read_text())
    assert [r["dir"] for r in made["learners"]["dagger"]] == [str(study)] and made["args"]["quick"] is True
    cache = cell / "sbx-sac" / "seed_0" / rl_robustness.OFF_NOMINAL
    cache.write_text(cache.read_text() + " ")                                  # a raise rebuilt the run's file
    assert rl_robustness.stale(tmp_path / "again") == [f"{tmp_path / 'again'}: {cell / 'sbx-sac' / 'seed_0'}/"
                                                       f"{rl_robustness.OFF_NOMINAL} changed since the table was made"]
    shutil.copytree(cell / "ppo" / "seed_0", cell / "ppo" / "seed_1")              # a seed finished
    assert any("ppo read 1 runs, today's are 2" in d for d in rl_robustness.stale(tmp_path / "again"))
    shutil.rmtree(cell / "ppo" / "seed_1")
    shutil.rmtree(cell / "sbx-sac")
    direct = rl_robustness.main(["--quick", "--out", str(tmp_path / "direct"), "--runs", str(tmp_path),
                                 "--dagger-runs", str(tmp_path / "study" / "car-1")])   # a study's own directory
    assert [r["return_mean"] for r in direct if r["contender"] == "dagger"] == \
        [r["return_mean"] for r in again if r["contender"] == "dagger"]
    with pytest.raises(SystemExit):
        rl_robustness.main(["--quick", "--dagger-runs", str(tmp_path)])
    # weights are not kept in git: the sweep left every plant's evaluation in the run's off_nominal.json,
    # from which the study is redone without them; a finished run with neither is left out and counted
    ppo_run = cell / "ppo" / "seed_0"
    cached = json.loads((ppo_run / rl_robustness.OFF_NOMINAL).read_text())
    assert len(cached) == len(plants)
    for name in ("model.zip", "vecnormalize.pkl", "policy.pt"):
        (ppo_run / name).unlink(missing_ok=True)
    assert not rl_robustness._weights(ppo_run)
    (study / rl_robustness.OFF_NOMINAL).unlink()
    for name in ("model.zip", "vecnormalize.pkl", "policy.pt"):
        (study / name).unlink(missing_ok=True)
    later = rl_robustness.main(["--quick", "--out", str(tmp_path / "later"), "--runs", str(tmp_path),
                                "--dagger-runs", str(tmp_path / "study")])
    assert {r["contender"] for r in later} == set(rl_robustness.PLANNERS) | {"ppo"}
    assert [r["return_mean"] for r in later if r["contender"] == "ppo"] == \
        [r["return_mean"] for r in again if r["contender"] == "ppo"]
    assert "Finished runs left out" in (tmp_path / "later" / "rl_robustness.md").read_text()
    with pytest.raises(FileNotFoundError, match="no weights and no cached evaluation"):
        rl_robustness.learner_on_plant(study, {"noise": 0.5}, [1, 2], 0.1)


def test_rl_zoo3_conf_files_are_generated_from_the_project_hyperparameters():
    from planners.rl.zoo import ALGOS, ZOO_DIR, conf_text

    for algo in ALGOS:
        assert (ZOO_DIR / f"{algo}.yml").read_text() == conf_text(algo), f"run python -m planners.rl.zoo ({algo})"


def test_rl_zoo3_trains_with_the_project_conf_file(tmp_path):
    import subprocess
    import sys

    pytest.importorskip("rl_zoo3", reason="rl-zoo3 is not installed")
    from planners.rl.zoo import ZOO_DIR

    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "BODDP-Car-v0", "--gym-packages",
           "bo_ddp_gym", "--conf-file", str(ZOO_DIR / "ppo.yml"), "-n", "512", "--log-folder", str(tmp_path),
           "--eval-freq", "-1", "--seed", "0"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    saved = list(tmp_path.glob("ppo/BODDP-Car-v0_*/BODDP-Car-v0.zip"))
    config = list(tmp_path.glob("ppo/BODDP-Car-v0_*/BODDP-Car-v0/config.yml"))
    text = config[0].read_text()
    assert saved and config and "NormalizedAction" in text and "reward_shaping" in text and "randomize_start" in text


def test_tuning_quick_is_restartable_and_writes_its_record(tmp_path):
    pytest.importorskip("optuna", reason="optuna is not installed")
    from experiments import tune

    args = ["--quick", "--trials", "2", "--steps", "512", "--random-starts", "2", "--out", str(tmp_path)]
    study = tune.main(args)
    assert len(study.trials) == 2
    record = json.loads((tmp_path / "search.json").read_text())
    assert len(record["trials"]) == 2 and record["best"]["J"] > 0
    for t in record["trials"]:  # the objective is mean J over the paper's start and the 2 random tuning starts
        assert t["J"] == pytest.approx((t["J_fixed"] + 2 * t["J_random_mean"]) / 3, rel=1e-9)
        assert t["J_random_mean"] != pytest.approx(t["J_fixed"], rel=1e-6)
    assert (tmp_path / "search.csv").read_text().count("\n") == 3 and (tmp_path / "search.png").exists()
    assert record["trials_asked"] == 2 and record["finished"]
    tune.write(study, tmp_path, 5)   # as the record reads after each trial of a longer search: not finished
    assert json.loads((tmp_path / "search.json").read_text())["finished"] is False
    assert len(tune.main(args).trials) == 2  # restarted: the finished trials are not run again
    import optuna

    killed = optuna.load_study(study_name=tmp_path.name, storage=f"sqlite:///{tmp_path / 'study.db'}")
    killed.ask()   # a trial a killed search left RUNNING
    args[args.index("--trials") + 1] = "3"
    trials = tune.main(args).trials
    states = [t.state.name for t in trials]
    assert states[2] == "FAIL" and len(states) == 4 and states[3] in ("COMPLETE", "PRUNED")
    assert [t["state"] for t in json.loads((tmp_path / "search.json").read_text())["trials"]] == states
    assert trials[3].params not in (trials[0].params, trials[1].params)   # the restart samples afresh


def test_the_off_policy_yaml_entries_are_their_finished_searches_best_trials():
    """planners/rl/hyperparams/*.yml's off-policy entries say they are a search's best trial: every setting the
    best trial trained with (its config.json) is the entry's, shaping included, for each finished sbx search
    committed in results/tuning (a search still running is not yet in the YAML)."""
    from planners.rl.setup import load_hyperparams

    searches = [f for f in sorted((ROOT / "results" / "tuning").glob("sbx-*/search.json"))
                if json.loads(f.read_text()).get("finished", True)]
    assert len(searches) >= 3
    for f in searches:
        algo, system, _ = f.parent.name.rsplit("-", 2)
        best = json.loads(f.read_text())["best"]["number"]
        trial = json.loads((f.parent / "trials" / f"trial_{best}" / "config.json").read_text())
        hp, env = load_hyperparams({"car": "BODDP-Car-v0", "quadcopter": "BODDP-Quadcopter-v0"}[system], algo)
        for key, value in trial["hyperparams"].items():
            if key == "policy_kwargs":   # older trial records also hold what the model added (use_sde)
                value = {k: v for k, v in value.items() if k != "use_sde"}
            assert hp.get(key) == value, f"{f.parent.name}: {key} is {hp.get(key)!r} in the YAML, {value!r} in trial {best}"
        assert env["reward_shaping"] == trial["env_kwargs"]["reward_shaping"], f.parent.name


def test_a_search_counts_different_settings_and_records_repeats(tmp_path):
    """Training is deterministic, so a trial that re-runs an earlier trial's settings measures nothing new: it
    is recorded as a repeat and --trials asks for that many different settings."""
    pytest.importorskip("optuna", reason="optuna is not installed")
    import optuna

    from experiments import tune

    study = optuna.create_study(study_name="s", storage=f"sqlite:///{tmp_path / 'study.db'}")
    for params, value in (({"lr": 1e-3}, 1.0), ({"lr": 2e-3}, 0.5), ({"lr": 1e-3}, 1.0)):
        study.enqueue_trial(params)
        trial = study.ask()
        trial.suggest_float("lr", 1e-4, 1e-2, log=True)
        study.tell(trial, value)
    assert tune.repeated_trials(study) == {2: 0} and tune.distinct_settings(study) == 2
    tune.write(study, tmp_path, 3)
    record = json.loads((tmp_path / "search.json").read_text())
    assert record["finished"] is False and record["trials"][2]["repeat_of"] == 0
    assert "repeat_of" not in record["trials"][0]


def test_a_search_with_no_completed_trial_reports_so_instead_of_raising(tmp_path, capsys):
    """Optuna's study.best_value raises while no trial has completed (all pruned or failed): the search's end
    of run must say so, not crash after the record was written."""
    optuna = pytest.importorskip("optuna", reason="optuna is not installed")
    from experiments import tune

    study = optuna.create_study(study_name=tmp_path.name, storage=f"sqlite:///{tmp_path / 'study.db'}")
    study.ask()   # left RUNNING by a killed search: closed as FAIL on restart
    tune.main(["--quick", "--trials", "0", "--out", str(tmp_path)])
    assert "no trial completed yet" in capsys.readouterr().out
    assert json.loads((tmp_path / "search.json").read_text())["best"] is None


def test_the_off_policy_search_spaces_differ_where_the_algorithms_do():
    """SAC-type learners also search the entropy weight's start (SB3's 1.0 against normalized per-step
    rewards of ~1e-2 is what stalled them, issue 18); TD3 has none but searches its exploration noise; PPO
    keeps its own space."""
    optuna = pytest.importorskip("optuna", reason="optuna is not installed")
    from experiments import tune

    base = {"reward_shaping": "none", "clip_reward": 10.0, "width": 64, "learning_rate": 3e-4, "batch_size": 256,
            "learning_starts": 1000, "tau": 0.005}
    hp, env = tune.sample(optuna.trial.FixedTrial({**base, "ent_coef": "auto_0.01"}), "sbx-sac")
    assert hp["ent_coef"] == "auto_0.01" and env["reward_shaping"] is None and hp["policy_kwargs"]["net_arch"] == [64, 64]
    hp, _ = tune.sample(optuna.trial.FixedTrial({**base, "action_noise_std": 0.2}), "sbx-td3")
    assert "ent_coef" not in hp and hp["learning_rate"] == 3e-4 and hp["action_noise_std"] == 0.2
    assert "action_noise_std" not in tune.sample(optuna.trial.FixedTrial({**base, "ent_coef": "auto"}), "sbx-sac")[0]
    with pytest.raises(ValueError):   # FixedTrial refuses a parameter it was not given: SAC asks for ent_coef
        tune.sample(optuna.trial.FixedTrial(base), "sac")


def test_every_yaml_number_is_a_number():
    """PyYAML reads 1.0e9 (no sign in the exponent) as the string '1.0e9': every numeric setting of every
    entry must load as a number (learning rates may be rl-zoo3's "lin_<v>")."""
    import yaml

    from planners.rl.setup import HYPERPARAMS_DIR

    for path in sorted(HYPERPARAMS_DIR.glob("*.yml")):
        for algo, hp in yaml.safe_load(path.read_text()).items():
            if algo == "env":
                continue
            for key in ("learning_rate", "gamma", "batch_size", "buffer_size", "learning_starts", "tau", "ent_coef",
                        "action_noise_std", "n_steps", "n_epochs", "gae_lambda", "clip_range"):
                v = hp.get(key)
                ok = v is None or isinstance(v, (int, float)) or (isinstance(v, str) and (
                    v.startswith("lin_") and float(v[4:]) > 0 or key == "ent_coef" and v.startswith("auto")))
                assert ok, f"{path.name} {algo}.{key} = {v!r}"
            for key, v in hp.get("normalize", {}).items():
                assert isinstance(v, (int, float, bool)), f"{path.name} {algo}.normalize.{key} = {v!r}"


def test_an_algorithm_entry_can_override_the_env_section(tmp_path, monkeypatch):
    from planners.rl import setup

    hp, env = setup.load_hyperparams("BODDP-Car-v0", "ppo")
    assert env["reward_shaping"] is None and env["randomize_start"] is True and "env_kwargs" not in hp
    (tmp_path / "X-v0.yml").write_text("a: {lr: 1, env_kwargs: {reward_shaping: null}}\nb: {lr: 2}\n"
                                       "env: {reward_shaping: potential, randomize_start: true}\n")
    monkeypatch.setattr(setup, "HYPERPARAMS_DIR", tmp_path)
    assert setup.load_hyperparams("X-v0", "a") == ({"lr": 1}, {"reward_shaping": None, "randomize_start": True})
    assert setup.load_hyperparams("X-v0", "b")[1] == {"reward_shaping": "potential", "randomize_start": True}


@pytest.mark.parametrize("algo", ["ppo", "sac", "sbx-sac"])
def test_an_interrupted_training_run_resumes_where_it_stopped(tmp_path, algo):
    """A run stopped after its second evaluation (as a kill would stop it, one checkpoint interval later)
    continues from out/resume to the full budget: the step count adds up, the learning curve keeps the
    first segment's evaluations, and SAC gets its replay buffer back."""
    from stable_baselines3.common.callbacks import BaseCallback

    from planners.rl.train import train

    if algo.startswith("sbx-"):
        pytest.importorskip("sbx", reason="the `sbx` extra is not installed")

    class StopAfterTwo(BaseCallback):
        def _on_step(self) -> bool:
            return self.n_calls < 2

    hp = {"ppo": {"n_envs": 2, "n_steps": 128, "batch_size": 64, "n_epochs": 1},
          "sac": {"n_envs": 1, "learning_starts": 100, "batch_size": 32},
          "sbx-sac": {"n_envs": 1, "learning_starts": 100, "batch_size": 32}}[algo]
    kw = dict(env_kwargs={"horizon": 10}, eval_freq=512, n_eval_episodes=1, hyperparams=hp, seed=3)
    first = train(algo, "BODDP-Car-v0", tmp_path, 2048, after_eval=StopAfterTwo(), **kw)
    assert 1024 <= first["timesteps"] < 2048 and first["resumed_from"] == 0
    state = json.loads((tmp_path / "resume" / "state.json").read_text())
    assert state["num_timesteps"] == first["timesteps"]
    if algo != "ppo":
        assert (tmp_path / "resume" / "replay_buffer.pkl").stat().st_size > 0
    before = np.load(tmp_path / "evaluations.npz")["timesteps"].tolist()
    second = train(algo, "BODDP-Car-v0", tmp_path, 2048, resume=True, **kw)
    assert second["resumed_from"] == first["timesteps"] and second["timesteps"] >= 2048
    # the training time counts both segments (state.json carries it), and a 0-step continuation adds ~nothing
    assert second["train_wall_known"] and second["train_wall_s"] == pytest.approx(
        state["train_wall_s"] + second["segment_wall_s"], rel=1e-12)
    assert state["train_wall_s"] == pytest.approx(first["train_wall_s"], rel=1e-12)
    # and so does the process CPU time (immune to pauses): the first segment's, then more
    assert state["train_cpu_s"] == pytest.approx(first["train_cpu_s"], rel=1e-12) and first["train_cpu_s"] > 0
    assert second["train_cpu_known"] and second["segment_cpu_s"] > 0
    assert second["train_cpu_s"] == pytest.approx(state["train_cpu_s"] + second["segment_cpu_s"], rel=1e-12)
    ended = json.loads((tmp_path / "resume" / "state.json").read_text())
    assert ended["train_cpu_s"] == pytest.approx(second["train_cpu_s"], rel=1e-12)
    (tmp_path / "resume" / "state.json").write_text(json.dumps({k: v for k, v in ended.items() if k != "train_cpu_s"}))
    third = train(algo, "BODDP-Car-v0", tmp_path, 2048, resume=True, **kw)
    assert third["train_wall_known"] and not third["train_cpu_known"]   # a state saved before it was recorded
    assert third["train_wall_s"] == pytest.approx(second["train_wall_s"] + third["segment_wall_s"], rel=1e-12)
    assert third["segment_wall_s"] < 0.5 * second["segment_wall_s"]
    after = np.load(tmp_path / "evaluations.npz")["timesteps"].tolist()
    assert after[:len(before)] == before and len(after) > len(before) and after == sorted(after)
    fresh = train(algo, "BODDP-Car-v0", tmp_path / "fresh", 1024, resume=True, **kw)   # nothing to resume: a new run
    assert fresh["resumed_from"] == 0
    from planners.rl.setup import load_hyperparams   # config.json records the settings, not what the model added

    recorded = json.loads((tmp_path / "fresh" / "config.json").read_text())["hyperparams"]["policy_kwargs"]
    assert recorded == load_hyperparams("BODDP-Car-v0", algo)[0]["policy_kwargs"]
    if algo.startswith("sbx-"):   # the JAX model is evaluated like the others, and BC weights cannot seed it
        import sbx

        from planners.rl.evaluate import SB3Agent, evaluate_run

        assert isinstance(SB3Agent(tmp_path).model, sbx.SAC)
        ev = evaluate_run(tmp_path, episodes=2, seed=0)
        assert ev["episodes"] == 2 and np.isfinite(ev["return_mean"])
        with pytest.raises(ValueError, match="holds a sbx-sac policy, which cannot seed sac"):
            train("sac", "BODDP-Car-v0", tmp_path / "bc_init", 100, init_from=tmp_path, **kw)
        import jax

        jax.config.update("jax_enable_x64", True)   # what a float64 JAX user (or benchmark) might have set
        try:
            with pytest.raises(RuntimeError, match="jax_enable_x64 is on"):
                train(algo, "BODDP-Car-v0", tmp_path / "x64", 100, **kw)
        finally:
            jax.config.update("jax_enable_x64", False)


def test_the_cli_offers_every_trainable_algorithm():
    from planners.cli import TRAIN_ALGOS
    from planners.rl.setup import TRAINABLE

    assert TRAIN_ALGOS == TRAINABLE + ("bc", "dagger")
    for env_id in ("BODDP-Car-v0", "BODDP-Quadcopter-v0"):   # every algorithm has hyperparameters for both envs
        from planners.rl.setup import load_hyperparams

        assert all(load_hyperparams(env_id, a)[0] for a in TRAINABLE)


def test_sample_efficiency_reads_sb3_and_dagger_runs_and_reports_scores_and_cpu(tmp_path):
    from experiments import sample_efficiency

    root = Path(__file__).resolve().parents[1] / "results"
    rows = sample_efficiency.main([str(root / "rl" / "car" / "1" / "ppo"), str(root / "dagger" / "car-1"),
                                   "--reference", "7.33517", "--out", str(tmp_path)])
    by = {r["learner"]: r for r in rows}
    assert set(by) == {"ppo", "dagger (car-1)"}
    finals = [json.loads((d / "rounds.json").read_text())[-1]["J_fixed"] for d in sorted((root / "dagger" / "car-1").glob("seed_*"))]
    assert by["dagger (car-1)"]["runs"] == len(finals)
    assert by["dagger (car-1)"]["final_score_median"] == pytest.approx(np.median(7.33517 / np.array(finals)), rel=1e-9)
    ppo_wall = sum(json.loads((d / "result.json").read_text())["train_wall_s"]
                   for d in (root / "rl" / "car" / "1" / "ppo").glob("seed_*"))
    assert by["ppo"]["cpu_hours"] == pytest.approx(ppo_wall / 3600, rel=1e-9)
    assert (tmp_path / "efficiency.png").exists() and "| ppo |" in (tmp_path / "efficiency.md").read_text()
    with pytest.raises(SystemExit):
        sample_efficiency.main([str(tmp_path / "missing"), "--reference", "7.3"])
    # a run still training (no result.json yet) is left out with --finished-only
    import shutil

    study = tmp_path / "study"
    shutil.copytree(root / "dagger" / "car-1", study)
    (study / "seed_0" / "result.json").unlink()
    part = sample_efficiency.main([str(study), "--reference", "7.33517", "--out", str(tmp_path / "p"), "--finished-only"])
    assert part[0]["runs"] == part[0]["finished"] == len(finals) - 1
    every = sample_efficiency.main([str(study), "--reference", "7.33517", "--out", str(tmp_path / "e")])
    assert every[0]["runs"] == len(finals) and every[0]["finished"] == len(finals) - 1


def test_the_efficiency_band_counts_each_run_only_where_it_trained():
    """A run's final score is not carried past its end: past the shorter run's end (3, within 5 % of an
    evaluation interval) the median is the longer run's alone and says so by its count."""
    from experiments.sample_efficiency import _band

    grid = np.array([1.0, 2.0, 3.0, 3.04, 4.0, 6.0])
    med, lo, hi, counted = _band([np.array([1.0, 2.0, 3.0]), np.arange(1.0, 7.0)],
                                 [np.array([0.1, 0.2, 0.9]), np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])], grid)
    assert counted.tolist() == [2, 2, 2, 2, 1, 1]
    assert med.tolist() == pytest.approx([0.1, 0.2, 0.6, 0.6, 0.4, 0.6])
    assert lo[-1] == hi[-1] == pytest.approx(0.6)


def test_sample_efficiency_counts_process_cpu_time_where_a_run_recorded_it(tmp_path):
    import shutil

    from experiments import sample_efficiency

    src = Path(__file__).resolve().parents[1] / "results" / "rl" / "car" / "1" / "ppo"
    learner = tmp_path / "ppo"
    shutil.copytree(src, learner)
    seeds = sorted(learner.glob("seed_*"))
    walls = [json.loads((d / "result.json").read_text())["train_wall_s"] for d in seeds]
    result = json.loads((seeds[0] / "result.json").read_text())   # one run recorded its CPU time, below its wall
    result.update(train_cpu_s=0.5 * walls[0], train_cpu_known=True)
    (seeds[0] / "result.json").write_text(json.dumps(result))
    unknown = json.loads((seeds[1] / "result.json").read_text())  # a CPU time not known for every segment
    unknown.update(train_cpu_s=1.0, train_cpu_known=False)
    (seeds[1] / "result.json").write_text(json.dumps(unknown))
    rows = sample_efficiency.main([str(learner), "--reference", "7.33517", "--out", str(tmp_path / "out")])
    assert rows[0]["cpu_hours"] == pytest.approx((0.5 * walls[0] + sum(walls[1:])) / 3600, rel=1e-12)
    assert rows[0]["timed_by"] == {"process": 1, "wall": len(seeds) - 1}
    assert f"| process 1, wall {len(seeds) - 1} |" in (tmp_path / "out" / "efficiency.md").read_text()
    run = sample_efficiency.read_run(seeds[0])
    assert run["cpu_s"][-1] == pytest.approx(0.5 * walls[0] * run["steps"][-1] / result["timesteps"])
    assert sample_efficiency._timed_by({"wall": len(seeds)}, len(seeds)) == "wall"


def test_sample_efficiency_times_a_dagger_run_by_process_cpu_where_every_round_recorded_it(tmp_path):
    import shutil

    from experiments import sample_efficiency

    src = Path(__file__).resolve().parents[1] / "results" / "dagger" / "car-1" / "seed_0"
    run = tmp_path / "seed_0"
    shutil.copytree(src, run, ignore=shutil.ignore_patterns("resume", "*.npz", "*.zip", "*.pt", "*.pkl"))
    rounds = json.loads((run / "rounds.json").read_text())
    labels_s = rounds[-1]["expert_cpu_s"] + sum(r.get("fit_s", 0.0) for r in rounds)
    assert sample_efficiency.read_run(run)["cpu_total_s"] == pytest.approx(labels_s, rel=1e-12)
    for i, r in enumerate(rounds):   # process CPU time below the solver's clock, as on a loaded machine
        r.update(expert_process_cpu_s=0.5 * r["expert_cpu_s"], fit_cpu_s=0.25 * r.get("fit_s", 0.0) + i)
    (run / "rounds.json").write_text(json.dumps(rounds))
    got = sample_efficiency.read_run(run)
    assert got["timed_by"] == "process"
    np.testing.assert_allclose(got["cpu_s"], [0.5 * r["expert_cpu_s"] for r in rounds]
                               + np.cumsum([r["fit_cpu_s"] for r in rounds]), rtol=1e-12)
    del rounds[0]["fit_cpu_s"]   # a round without it (a run resumed from an older state): the solver's clock
    (run / "rounds.json").write_text(json.dumps(rounds))
    got = sample_efficiency.read_run(run)
    assert got["timed_by"] == "labels" and got["cpu_total_s"] == pytest.approx(labels_s, rel=1e-12)


@pytest.mark.parametrize("env_id, ratio", [("BODDP-Car-v0", 1.0), ("BODDP-Quadcopter-v0", 199.0)])
def test_the_episode_that_never_moves_costs_the_terminal_penalty_of_its_start(env_id, ratio):
    import gymnasium as gym

    from planners.rl.evaluate import null_episode_cost

    env = gym.make(env_id, w_t_over_w_e=ratio).unwrapped
    _, info = env.reset(seed=50_000)
    d = info["state"] - env.x_target
    expected = env.task.w_f * float(d @ d)
    assert null_episode_cost(env_id, {"w_t_over_w_e": ratio}) == pytest.approx(expected, rel=1e-12)
    # the unshaped J whatever the caller's shaping; another start, another penalty
    assert null_episode_cost(env_id, {"w_t_over_w_e": ratio, "reward_shaping": "potential"}) == \
        pytest.approx(expected, rel=1e-12)
    _, info = env.reset(seed=7, options={"randomize_start": True})
    d = info["state"] - env.x_target
    assert null_episode_cost(env_id, {"w_t_over_w_e": ratio, "randomize_start": True}, seed=7) == \
        pytest.approx(env.task.w_f * float(d @ d), rel=1e-12)


def test_the_efficiency_figure_labels_minor_ticks_at_2_and_5_only():
    from experiments.sample_efficiency import _minor_label

    assert [_minor_label(v, 0) for v in (200.0, 500.0, 2000.0, 5e4)] == ["200", "500", "2000", "50000"]
    assert [_minor_label(v, 0) for v in (300.0, 400.0, 700.0, 900.0, 0.0)] == [""] * 5


def test_the_success_check_evaluates_every_finished_seed_on_fresh_starts(tmp_path):
    from experiments import success_check
    from planners.rl.evaluate import evaluate_run
    from planners.rl.train import train

    learner = tmp_path / "learner"
    for seed in (0, 1):
        train("ppo", "BODDP-Car-v0", learner / f"seed_{seed}", 32, seed=seed, env_kwargs={"horizon": 20},
              eval_freq=10_000, hyperparams={"n_steps": 32, "batch_size": 32})
        (learner / f"seed_{seed}" / "final_eval.json").write_text("{}")
    (learner / "seed_2").mkdir()   # still training: not checked
    record = success_check.main([str(learner), "--episodes", "3", "--out", str(tmp_path / "out")])
    assert [s["seed"] for s in record["seeds"]] == ["seed_0", "seed_1"]
    direct = evaluate_run(learner / "seed_1", episodes=3, seed=success_check.SEED, randomize_start=True)
    assert record["seeds"][1]["J_iqm"] == pytest.approx(direct["J_iqm"], rel=1e-12)   # env seeds 80000+
    assert record["seeds"][1]["success_rate"] == direct["success_rate"]
    rates = [s["success_rate"] for s in record["seeds"]]
    assert record["success_pooled"] == pytest.approx(np.mean(rates))
    lo, hi = record["success_wilson95"]
    assert lo <= record["success_pooled"] <= hi
    assert (tmp_path / "out" / "check.md").read_text().count("| seed_") == 2
    planned = success_check.main([str(learner), "--episodes", "2", "--planner", "--out", str(tmp_path / "p")])
    import gymnasium as gym

    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    env = gym.make("BODDP-Car-v0", horizon=20)   # the learner's evaluation env: the plan from the same start
    first = rollout(env, BODDPPolicy(env, mode="open_loop"), seed=success_check.SEED, options={"randomize_start": True})
    ref = json.loads((tmp_path / "p" / "planner.json").read_text())
    assert ref["J"][0] == pytest.approx(-first.episode_return, rel=1e-9)
    assert planned["seeds"][0]["J_iqm_gap"] == pytest.approx(planned["seeds"][0]["J_iqm"] / np.mean(ref["J"]) - 1)
    assert "BO-DDP's plan from the same starts" in (tmp_path / "p" / "check.md").read_text()
    assert success_check.seed_bootstrap(np.array([0.9, 0.9, 0.9])) == pytest.approx((0.9, 0.9))
    lo, hi = success_check.seed_bootstrap(np.array([0.0, 1.0] * 5))
    assert 0.1 < lo < 0.5 < hi < 0.9
    (learner / "seed_0" / "model.zip").unlink()   # the weights are gone: said by name, not skipped
    with pytest.raises(SystemExit):
        success_check.main([str(learner), "--episodes", "3", "--out", str(tmp_path / "out")])
    with pytest.raises(ValueError, match="seed_0 have no model.zip"):
        success_check.finished_seeds(learner)


def test_the_long_runs_summary_reads_every_run_and_checks_the_plateau(tmp_path):
    from experiments import long_runs

    for name, J in (("flat", [30.0, 12.0, 10.1, 10.0, 10.05]), ("rising", [30.0, 12.0, 10.0, 14.0, 19.0])):
        run = tmp_path / "car-1" / name / "seed_0"
        run.mkdir(parents=True)
        np.savez(run / "evaluations.npz", timesteps=np.arange(1, 6) * 1000, results=-np.array(J)[:, None])
    rows = {r["variant"]: r for r in long_runs.main(["--root", str(tmp_path)])}
    assert rows["flat"]["flat"] is True and rows["rising"]["flat"] is False
    assert rows["rising"]["best_J"] == 10.0 and rows["rising"]["last_J"] == 19.0
    assert "| car-1 | rising | seed_0 | 5,000 |" in (tmp_path / "long_runs.md").read_text()
    assert (tmp_path / "long_runs.png").read_bytes()[:4] == b"\x89PNG"


def test_the_throughput_benchmark_builds_each_learner_from_the_yaml_and_tabulates_ratios(tmp_path):
    from benchmarks import rl_throughput

    from planners.rl.setup import load_hyperparams

    model, starts = rl_throughput.build("sac", "BODDP-Car-v0")
    hp = load_hyperparams("BODDP-Car-v0", "sac")[0]   # the YAML's sac entry, whatever a search last put there
    assert starts == hp["learning_starts"] and model.batch_size == hp["batch_size"] and model.gamma == 1.0
    assert model.policy.net_arch == hp["policy_kwargs"]["net_arch"]
    fake = {"env_id": "BODDP-Car-v0", "date": "today", "reps": 2, "steps": 10,
            "steps_per_s": {"ppo": {"median": 1000.0}, "sac": {"median": 50.0}, "sbx-sac": {"median": 75.0},
                            "td3": {"median": 80.0}, "sbx-tqc": {"median": 40.0}}}
    rl_throughput.write(fake, tmp_path)
    md = (tmp_path / "rl_throughput.md").read_text()
    assert "| SAC | 50 | 75 | 1.50× |" in md and "| TD3 | 80 | — | — |" in md and "| TQC | — | 40 | — |" in md
    assert json.loads((tmp_path / "rl_throughput.json").read_text())["steps_per_s"]["sac"]["median"] == 50.0
    assert "| SAC | 50 | 75 | 1.50× | not recorded |" in md
    assert rl_throughput.stale_settings(fake) == list(fake["steps_per_s"])    # nothing recorded: all stale
    fake["settings"] = {n: rl_throughput.settings(n, "BODDP-Car-v0") for n in fake["steps_per_s"]}
    assert rl_throughput.stale_settings(fake) == []
    rl_throughput.write(fake, tmp_path)
    arch = "×".join(map(str, hp["policy_kwargs"]["net_arch"]))
    assert f"| SAC | 50 | 75 | 1.50× | batch {hp['batch_size']}, {arch} |" in (tmp_path / "rl_throughput.md").read_text()
    fake["settings"]["sac"] = {**fake["settings"]["sac"], "batch_size": hp["batch_size"] + 1}
    assert rl_throughput.stale_settings(fake) == ["sac"]


def test_training_leaves_no_directory_in_the_temp_dir(tmp_path, monkeypatch):
    """SB3's default logger makes an empty tempdir/SB3-<date> directory on every learn() (537 of them had
    gathered in /tmp on this machine); train() logs nowhere unless asked for TensorBoard."""
    import tempfile

    from planners.rl.train import train

    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    hp = {"n_envs": 1, "n_steps": 64, "batch_size": 32, "n_epochs": 1}
    result = train("ppo", "BODDP-Car-v0", tmp_path / "run", 128, env_kwargs={"horizon": 8}, hyperparams=hp,
                   eval_freq=64, n_eval_episodes=1)
    assert result["timesteps"] >= 128 and (tmp_path / "run" / "evaluations.npz").exists()
    assert [d.name for d in temp.iterdir() if d.name.startswith("SB3-")] == []


def test_only_seeds_runs_the_named_seeds_of_a_cell_and_still_tabulates_the_whole_sweep(tmp_path, monkeypatch):
    """--only-seeds 3 4 hands the runner seed_3 and seed_4 of the cell and nothing else (so that a second sweep
    can train one seed beside a first one training another), the summary still looks at every seed of the whole
    sweep, and a seed outside the cell's --seeds is an error naming it."""
    from experiments import rl_vs_ddp

    ran, looked = [], []
    monkeypatch.setattr(rl_vs_ddp, "run_all", lambda jobs, backend, workers: ran.extend(jobs))
    monkeypatch.setattr(rl_vs_ddp, "_evaluated", lambda job: looked.append(job["dir"]))
    base = ["--systems", "car", "--ratios", "inf", "--contenders", "dagger", "--seeds", "5", "--out", str(tmp_path)]
    with pytest.raises(SystemExit, match="no run of this sweep has finished"):
        rl_vs_ddp.main(base + ["--only-seeds", "3", "4"])
    assert [Path(j["dir"]).name for j in ran] == ["seed_3", "seed_4"]
    assert all(j["system"] == "car" and j["ratio"] == math.inf and j["contender"] == "dagger" for j in ran)
    cell = tmp_path / "car" / "inf" / "dagger"
    assert {str(cell / f"seed_{s}") for s in range(5)} <= set(looked)      # the whole sweep is summarized
    ran.clear()
    with pytest.raises(SystemExit, match="--only-seeds 7: not a training seed"):
        rl_vs_ddp.main(base + ["--only-seeds", "3", "7"])
    assert ran == []


def test_the_learning_curve_median_counts_the_raised_seeds_past_the_shortest():
    from experiments.rl_vs_ddp import seed_median

    grid = np.arange(1, 11) * 100_000.0
    short = (grid, np.linspace(10.0, 1.0, 10))                       # 1M steps
    raised = (np.r_[grid, 1_100_000, 1_200_000, 1_250_752], np.r_[np.full(10, 20.0), 5.0, 4.0, 3.0])
    other = (np.r_[grid, 1_100_000], np.r_[np.full(10, 30.0), 6.0])  # raised, stopped earlier
    t, J, n = seed_median([short, raised, other])
    # all three seeds up to 1M (the median is the short seed's value only where it lies between the others)
    assert np.array_equal(t[:10], grid) and np.all(n[:10] == 3) and np.array_equal(J[:10], np.full(10, 20.0))
    # past it only the raised seeds, each counted while its training lasted; the end-of-run point off the grid
    assert np.array_equal(t[10:], [1_100_000, 1_200_000, 1_250_752]) and list(n[10:]) == [2, 1, 1]
    assert J[10] == 5.5 and J[11] == 4.0 and J[12] == 3.0
    # a seed evaluated off another's grid contributes its latest evaluation at or before each step
    t2, J2, n2 = seed_median([(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0])),
                              (np.array([1.0, 2.5, 3.0]), np.array([5.0, 7.0, 9.0]))])
    assert list(t2) == [1.0, 2.0, 2.5, 3.0] and list(J2) == [3.0, 3.5, 4.5, 6.0] and list(n2) == [2, 2, 2, 2]
    with pytest.raises(ValueError, match="increasing steps"):
        seed_median([(np.array([1.0, 1.0]), np.array([2.0, 3.0]))])
    # runs of one budget whose ends differ by n_envs rounding are counted together to the later end
    a = (np.array([100_000.0, 200_000.0]), np.array([4.0, 2.0]))
    b = (np.array([100_160.0, 200_160.0]), np.array([6.0, 8.0]))
    t3, J3, n3 = seed_median([a, b])
    assert list(n3) == [2, 2, 2] and list(J3) == [5.0, 4.0, 5.0] and t3[-1] == 200_160.0


def test_the_off_nominal_figure_draws_seeds_that_all_ended_alike(tmp_path):
    """Five TD3 seeds at the episode that never moves share one J and one terminal error; their IQM can land a
    round-off outside their range, and the figure's whiskers (IQM to min and max) must not go negative."""
    from experiments import rl_robustness

    same = [3.7416573867739418] * 5
    rows = []
    for contender, err in (("bo-ddp-feedback", [0.09]), ("sbx-td3", same)):
        rows.append({"system": "quadcopter", "ratio": 199.0, "plant": "nominal", "contender": contender,
                     "return_mean": -7.0e4,
                     **rl_robustness._over_seeds("J", [7.0e4 + 1e-11 * i for i in range(len(err))]),
                     **rl_robustness._over_seeds("terminal_error", err)})
    td3 = rows[1]
    assert td3["terminal_error_iqm"] != td3["terminal_error_min"]     # the round-off the clip is for
    rl_robustness.plot(rows, 0.1, tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_the_performance_profiles_draw_each_contender_in_one_colour_in_every_cell(tmp_path, monkeypatch):
    """One row per system, one legend: a contender's colour must not depend on which others a cell has (the
    car at 1 has off-policy learners the car at 0 lacks; colour by position in a cell gave DAgger two)."""
    from experiments import rl_vs_ddp
    from planners import plotting

    def rec(system, ratio, contender, J):
        return {"system": system, "ratio": ratio, "contender": contender, "random_start": {"returns": [-J, -J]}}

    records = [rec("car", 0.0, "bo-ddp-open_loop", 1.0), rec("car", 0.0, "dagger", 1.1),
               rec("car", 1.0, "bo-ddp-open_loop", 1.0), rec("car", 1.0, "ppo", 2.0), rec("car", 1.0, "sbx-sac", 9.0),
               rec("car", 1.0, "dagger", 1.2), rec("quadcopter", 199.0, "bo-ddp-open_loop", 1.0),
               rec("quadcopter", 199.0, "dagger", 1.0)]
    rows = [{"system": s, "ratio": r} for s, r in {(x["system"], x["ratio"]) for x in records}]
    figures = []
    monkeypatch.setattr(plotting, "save_figure", lambda fig, path: figures.append(fig))
    rl_vs_ddp.profiles(rows, records, tmp_path)
    fig, = figures
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 3 and len({ax.get_subplotspec().rowspan.start for ax in panels}) == 2   # car, quadcopter
    colour = {}
    for ax in panels:
        for line in ax.get_lines():
            colour.setdefault(line.get_label(), set()).add(line.get_color())
    assert set(colour) == {"bo-ddp-open_loop", "dagger", "ppo", "sbx-sac"}
    assert all(len(c) == 1 for c in colour.values()), colour
    legend, = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert [t.get_text() for t in legend.get_texts()] == ["bo-ddp-open_loop", "ppo", "sbx-sac", "dagger"]


def test_raise_retrain_seeds_a_bc_seeded_run_again_before_training_it_from_step_0(tmp_path):
    """A BC-seeded SAC run trained again from step 0 by --raise-retrain is seeded again as the sweep seeded it
    (the quadcopter-199 retrains of sessions 35-36 were not: plain SAC, withdrawn): the same demonstrations and
    BC fit for its seed, the clone evaluated at step 0, observation statistics frozen at the BC data's; staged
    until the retrain is evaluated, then over the old run's with their paths; also across an interruption."""
    from experiments import rl_vs_ddp
    from planners.rl.evaluate import SB3Agent

    args, run, old, steps, t = _finished_quick_run_not_flat(tmp_path, "bc-sac")
    bc_text = (run / "bc" / "result.json").read_text()
    bc_before = json.loads(bc_text)
    demos_before = dict(np.load(run / "demos.npz"))
    (run / "demos.npz").unlink()   # neither is in git: the retrain must make them again
    stage = run / "resume" / rl_vs_ddp.RAISE_STAGE
    seen = []

    def seeded_from_the_stage(kw: dict) -> None:
        assert kw["init_from"] == stage / "bc" and kw["demos"] == stage / "demos.npz"
        assert (run / "bc" / "result.json").read_text() == bc_text   # the old run's record, until the retrain ends
        seen.append(kw)

    # killed at the first evaluation (step 1000 of 1200), after a checkpoint at step 500
    _raise_killed_at_evaluation(args, 1, seeded_from_the_stage, checkpoint_freq=500)
    assert len(seen) == 1
    assert (run / "resume" / "state.json").exists() and json.loads((run / "eval.json").read_text()) == old
    rl_vs_ddp.main(args + ["--raise-budget", "2", "--raise-retrain"])   # resumed: still the seeded retrain
    record = json.loads((run / "eval.json").read_text())
    target = 2 * rl_vs_ddp.budgets(True)["bc-sac"]
    assert "raise_blocked" not in record and record["train"]["timesteps"] >= target and record["raise"]["retrained"]
    assert 0 < json.loads((run / "result.json").read_text())["resumed_from"] < target   # continued the killed one
    seeding = record["raise"]["seeding_cpu_s"]   # its demonstrations and BC fit, counted in the sweep's CPU
    first = old["train"]["seeding_cpu_s"]   # and the replaced run's, which run_one timed
    assert seeding > 0 and record["raise"]["replaced_seeding_cpu_s"] == first > 0
    assert "seeding_cpu_s" not in record["train"] and rl_vs_ddp.cpu_hours_spent([record]) == pytest.approx(
        (record["train"]["train_cpu_s"] + old["train"]["train_cpu_s"] + seeding + first) / 3600)
    config = json.loads((run / "config.json").read_text())
    assert config["init_from"] == str(run / "bc") and config["demos"] == str(run / "demos.npz")
    assert config["obs_stats"] == "frozen at the BC run's"
    bc_after = json.loads((run / "bc" / "result.json").read_text())
    assert bc_after["final_mse"] == pytest.approx(bc_before["final_mse"], rel=1e-6)   # the same fit for the seed
    assert json.loads((run / "bc" / "config.json").read_text())["demos"] == str(run / "demos.npz")
    demos_after = np.load(run / "demos.npz")
    np.testing.assert_allclose(demos_after["actions"], demos_before["actions"], rtol=1e-9)   # the same demos
    assert SB3Agent(run).vecnorm.obs_rms.count == SB3Agent(run / "bc").vecnorm.obs_rms.count   # frozen throughout
    curve = np.load(run / "evaluations.npz")
    assert curve["timesteps"][0] == 0   # the clone, before any training, as the seeded run's curve starts
    assert not stage.exists() or not any(stage.iterdir())


def test_the_sweep_counts_a_bc_seeded_runs_demonstrations_and_fit_in_its_cpu_hours(tmp_path):
    """BC's demonstrations and BC-SAC's demonstrations and BC fit are CPU the comparison spends (about 80 CPU-s a
    quadcopter seed): run_one times them (train["seeding_cpu_s"]), cpu_hours_spent counts them, and a raise that
    continues the run keeps them in its new train record."""
    from experiments import rl_vs_ddp

    rows = {}
    for contender in ("bc", "bc-sac"):
        rl_vs_ddp.main(["--quick", "--systems", "car", "--contenders", contender, "--out", str(tmp_path),
                        "--workers", "1"])
        rows[contender] = json.loads((tmp_path / "car" / "1" / contender / "seed_0" / "eval.json").read_text())
    for record in rows.values():
        train = record["train"]
        assert train["seeding_cpu_s"] > 0
        assert rl_vs_ddp.cpu_hours_spent([record]) == pytest.approx(
            (rl_vs_ddp._train_seconds(train) + train["seeding_cpu_s"]) / 3600)
    run = tmp_path / "car" / "1" / "bc-sac" / "seed_0"
    old, steps = rows["bc-sac"], rows["bc-sac"]["train"]["timesteps"]
    t = (np.array([0.2, 0.4, 0.6, 0.85, 0.9, 1.0]) * steps).astype(int)
    np.savez(run / "evaluations.npz", timesteps=t, results=-np.repeat(np.array([30, 12, 11, 10.9, 10.5, 10.0])[:, None],
             5, 1), ep_lengths=np.ones((6, 5)))   # not flat at the end; its state is kept: a continuation
    rl_vs_ddp.main(["--quick", "--systems", "car", "--contenders", "bc-sac", "--out", str(tmp_path), "--workers", "1",
                    "--raise-budget", "2"])
    record = json.loads((run / "eval.json").read_text())
    assert record["raise"] == {"to": 2 * rl_vs_ddp.budgets(True)["bc-sac"], "from": steps}   # not a retrain
    assert record["train"]["seeding_cpu_s"] == old["train"]["seeding_cpu_s"]
    assert rl_vs_ddp.cpu_hours_spent([record]) == pytest.approx(
        (record["train"]["train_cpu_s"] + old["train"]["seeding_cpu_s"]) / 3600)
    args = ["--quick", "--systems", "car", "--contenders", "bc", "bc-sac", "--out", str(tmp_path), "--summarize"]
    rl_vs_ddp.main(args)
    assert "evaluation not counted)." in (tmp_path / "comparison.md").read_text()   # every seeding counted
    bc = tmp_path / "car" / "1" / "bc" / "seed_0" / "eval.json"   # a run from before run_one timed its seeding
    untimed = json.loads(bc.read_text())
    del untimed["train"]["seeding_cpu_s"]
    bc.write_text(json.dumps(untimed))
    rl_vs_ddp.main(args)
    timed = rows["bc-sac"]["train"]["seeding_cpu_s"]   # the one seeding still timed: the BC-SAC run's
    assert rl_vs_ddp.seeding_seconds(json.loads((run / "eval.json").read_text())) == [timed]
    assert (f"nor the first demonstrations and BC fit of 1 BC and BC-seeded run, which predate their timing: the 1 "
            f"timed took {timed:.0f} CPU-seconds (median))") in (tmp_path / "comparison.md").read_text()
