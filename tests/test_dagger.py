"""DAgger with BO-DDP as the expert (issue 18.4): the aggregate grows, every label is the planner's action
from its state (and matches a cold solve), the run directory evaluates like any other learner."""
import dataclasses
import json
import math

import numpy as np
import pytest

from planners.rl.dagger import WarmCheck, dagger, expert_label


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("dagger")
    dagger("BODDP-Car-v0", out, rounds=2, episodes_per_round=2, seed=0, env_kwargs={"w_t_over_w_e": 1.0, "horizon": 15},
           epochs=5, eval_episodes=2, workers=2)
    return out


def test_the_aggregate_grows_every_round_and_the_run_directory_is_complete(run):
    rounds = json.loads((run / "rounds.json").read_text())
    assert [r["round"] for r in rounds] == [0, 1, 2] and [r["beta"] for r in rounds] == [1.0, 0.5, 0.25]
    assert [r["labels"] for r in rounds] == [30, 60, 90]  # 2 episodes × 15 steps per round
    assert all(b["expert_cpu_s"] > a["expert_cpu_s"] for a, b in zip(rounds, rounds[1:]))
    assert all(0 <= r["labels_cold_replaced"] <= r["labels_cold_checked"] <= r["new_labels"] for r in rounds)
    assert json.loads((run / "config.json").read_text())["check"] == dataclasses.asdict(WarmCheck())
    for name in ("model.zip", "vecnormalize.pkl", "policy.pt", "config.json", "result.json", "dataset.npz"):
        assert (run / name).exists(), name
    data = np.load(run / "dataset.npz")
    assert data["observations"].shape == (90, 9) and data["actions"].shape == (90, 3)
    np.testing.assert_array_equal(np.bincount(data["round"]), [30, 30, 30])
    assert json.loads((run / "result.json").read_text())["labels"] == 90


def test_every_label_is_the_planners_action_from_its_state_and_matches_a_cold_solve(run):
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    data = np.load(run / "dataset.npz")
    env = gym.make("BODDP-Car-v0", w_t_over_w_e=1.0, horizon=15).unwrapped
    for i in range(0, 90, 7):
        state, k, target = data["states"][i], int(data["steps"][i]), data["targets"][i]
        obs = np.concatenate([state, state - target, [(15 - k) / 15]]).astype(np.float32)
        np.testing.assert_array_equal(obs, data["observations"][i])  # the label belongs to this observation
        cold, _ = expert_label(env, state, k, target)  # no warm start
        assert data["expert_J"][i] == pytest.approx(cold.J, rel=1e-3)
        low, high = env._low, env._high
        np.testing.assert_allclose(data["actions_normalized"][i], 2 * (data["actions"][i] - low) / (high - low) - 1,
                                   atol=1e-6)


def test_a_dagger_run_evaluates_like_any_learner(run):
    from planners.rl.evaluate import evaluate_run

    ev = evaluate_run(run, episodes=2)
    assert np.isfinite(ev["return_mean"]) and ev["episodes"] == 2


def test_dagger_from_the_command_line(tmp_path, capsys):
    from planners.cli import main

    out = tmp_path / "d"
    assert main(["train", "dagger", "--env", "BODDP-Car-v0", "--wt-we", "1", "--rounds", "1", "--episodes-per-round",
                 "1", "--epochs", "2", "--seed", "3", "--out", str(out), "--env-kwarg", "horizon=10"]) == 0
    assert "dagger: 20 labels" in capsys.readouterr().out and (out / "dataset.npz").exists()


def test_evaluate_writes_the_json_report(run, tmp_path, capsys):
    from planners.cli import main

    path = tmp_path / "ev.json"
    assert main(["evaluate", str(run), "--episodes", "3", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    keys = {"episodes", "return_mean", "return_std", "J_median", "J_iqm", "terminal_error_mean", "success_rate"}
    assert set(report) == {"fixed", "random"} and all(set(v) == keys for v in report.values())
    assert report["random"]["episodes"] == 3 and report["fixed"]["J_median"] == pytest.approx(-report["fixed"]["return_mean"])


def test_statistics_against_known_values():
    from planners.rl.stats import interval_estimates, iqm, normalized_score, wilson_interval

    assert iqm([1, 2, 3, 4, 5, 6, 7, 100]) == 4.5  # the outlier is trimmed
    lo, hi = wilson_interval(49, 50)
    assert lo == pytest.approx(0.8950, abs=1e-4) and hi == pytest.approx(0.9965, abs=1e-4)  # textbook Wilson
    assert wilson_interval(0, 10)[0] == 0.0
    np.testing.assert_allclose(normalized_score([7.335, 14.67, np.inf, -1.0], 7.335), [1.0, 0.5, 0.0, 0.0])
    rng = np.random.default_rng(0)
    est = interval_estimates({"good": rng.uniform(0.8, 1.0, (10, 2)), "bad": rng.uniform(0.0, 0.2, (10, 2))}, reps=300)
    assert est["good"]["iqm_low"] <= est["good"]["iqm"] <= est["good"]["iqm_high"]
    assert est["bad"]["iqm_high"] < est["good"]["iqm_low"]


def test_probability_of_improvement_is_rliables_estimate_and_interval():
    """The vectorized Mann-Whitney estimate equals rliable's per-task scipy one (ties and identical tasks
    included), and the bootstrap interval through rliable brackets it; P(X > Y) = 1 − P(Y > X)."""
    from rliable import metrics

    from planners.rl.stats import mann_whitney_improvement, probability_of_improvement

    rng = np.random.default_rng(3)
    for n_x, n_y in ((10, 10), (5, 10), (3, 7)):
        x = np.round(rng.uniform(0, 1, (n_x, 50)), 1)            # rounded: many ties
        y = np.round(rng.uniform(0.1, 1, (n_y, 50)), 1)
        if n_x == n_y:
            x[:, 0] = y[:, 0]                                     # a task where both are identical (rliable: 0.5)
        assert mann_whitney_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
        assert mann_whitney_improvement(x, y) + mann_whitney_improvement(y, x) == pytest.approx(1.0, abs=1e-12)
    # round-off is a tie, not an improvement (the planner's MPC against its feedback law on the nominal plant)
    assert mann_whitney_improvement(np.ones((1, 50)) + 3e-12, np.ones((1, 50))) == 0.5
    assert mann_whitney_improvement(np.ones((1, 50)) + 1e-6, np.ones((1, 50))) == 1.0
    poi = probability_of_improvement(x, y, reps=200)
    assert poi["low"] <= poi["p"] <= poi["high"] and poi["p"] == pytest.approx(mann_whitney_improvement(x, y))


def test_demonstrations_and_dagger_data_export_as_minari_datasets(run, tmp_path, capsys):
    import gymnasium as gym
    import minari

    import bo_ddp_gym  # noqa: F401
    from planners.cli import main
    from planners.policy import BODDPPolicy
    from planners.rollouts import collect_demonstrations

    env = gym.make("BODDP-Car-v0", horizon=15, randomize_start=True)
    demos = tmp_path / "demos.npz"
    data = collect_demonstrations(env, BODDPPolicy(env), 2, 0, path=str(demos))
    root = tmp_path / "minari"
    for source, name in ((demos, "boddp/car/demos-v0"), (run / "dataset.npz", "boddp/car/dagger-v0")):
        assert main(["minari", str(source), "--id", name, "--env", "BODDP-Car-v0", "--env-kwarg", "horizon=15",
                     "--root", str(root)]) == 0
    import os

    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        demo_ds, dagger_ds = minari.load_dataset("boddp/car/demos-v0"), minari.load_dataset("boddp/car/dagger-v0")
    finally:
        os.environ.pop("MINARI_DATASETS_PATH")
    assert demo_ds.total_episodes == 2 and demo_ds.total_steps == 30
    ep = next(demo_ds.iterate_episodes())
    assert ep.observations.shape == (16, 9) and ep.actions.shape == (15, 3)
    assert ep.rewards.sum() == pytest.approx(data["returns"][0], rel=1e-9) and ep.terminations[-1]
    assert dagger_ds.total_episodes == 6 and dagger_ds.total_steps == 90
    dep = next(dagger_ds.iterate_episodes())
    labels = np.load(run / "dataset.npz")
    np.testing.assert_allclose(dep.actions, labels["actions"][:15], rtol=1e-6)  # the actions are the planner's labels
    assert "executed_action" in dep.infos and "expert_J" in dep.infos
    assert main(["minari", str(tmp_path / "none.npz"), "--id", "x/y-v0", "--env", "BODDP-Car-v0"]) == 2


def test_a_dagger_aggregate_seeds_a_replay_buffer_with_the_actions_it_executed(run, tmp_path):
    """A DAgger aggregate's actions are the planner's labels; its rewards and next observations come from the
    actions executed (the learner's or, with probability β_i, the expert's). A replay buffer seeded with it
    must get the executed ones; the aggregate carries its labelling env's signature like demonstrations do,
    and an aggregate without normalized executed actions is refused before anything is trained."""
    import gymnasium as gym
    from stable_baselines3.common.save_util import load_from_pkl

    from planners.rl.train import DemosMismatch, train

    data = np.load(run / "dataset.npz")
    env = gym.make("BODDP-Car-v0", w_t_over_w_e=1.0, horizon=15).unwrapped
    assert json.loads(str(data["env_signature"])) == json.loads(json.dumps(env.reward_signature()))
    executed = data["executed_actions_normalized"]
    np.testing.assert_allclose(executed, 2 * (data["executed_actions"] - env._low) / (env._high - env._low) - 1,
                               atol=1e-6)
    learner = data["round"] > 0
    assert not np.allclose(executed[learner], data["actions_normalized"][learner], atol=1e-3)  # the learner's own
    np.testing.assert_allclose(executed[~learner], data["actions_normalized"][~learner], atol=1e-6)  # round 0: expert
    kw = {"env_kwargs": {"w_t_over_w_e": 1.0, "horizon": 15}, "hyperparams": {"learning_starts": 10_000}}
    train("sac", "BODDP-Car-v0", tmp_path / "sac", 16, demos=run / "dataset.npz", **kw)
    buffer = load_from_pkl(tmp_path / "sac" / "resume" / "replay_buffer.pkl")
    np.testing.assert_allclose(buffer.actions[:90, 0], executed, atol=1e-6)
    np.testing.assert_allclose(buffer.rewards[:90, 0], data["rewards"], rtol=1e-6)
    np.savez(tmp_path / "old.npz", **{k: data[k] for k in data.files if k != "executed_actions_normalized"})
    with pytest.raises(DemosMismatch, match="planner's labels"):
        train("sac", "BODDP-Car-v0", tmp_path / "old", 16, demos=tmp_path / "old.npz", **kw)
    assert not (tmp_path / "old" / "config.json").exists()


def test_the_dagger_study_writes_a_report_with_intervals(tmp_path):
    from experiments import dagger_study

    summary = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1"])
    out = tmp_path / "car-1"
    assert (out / "study.md").exists() and (out / "rounds.png").read_bytes()[:4] == b"\x89PNG"
    assert summary["seeds"] == [0, 1] and len(summary["J_fixed"]) == 2
    r = summary["score"]["random"]
    assert 0 <= r["iqm_low"] <= r["iqm"] <= r["iqm_high"] <= 1
    lo, hi = summary["success_random_wilson95"]
    assert 0 <= lo <= summary["success_random"] <= hi <= 1
    assert np.mean(summary["success_per_seed"]) == pytest.approx(summary["success_random"])   # same starts per seed
    again = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1"])  # restart: nothing re-trained
    assert again["J_fixed"] == summary["J_fixed"]
    off = out / "seed_0" / "off_nominal.json"
    off.write_text(json.dumps(json.loads(off.read_text()) | {"a plant of the 1-round policy": {}}))
    more = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--rounds", "2", "--seeds", "1"])
    assert json.loads((out / "seed_0" / "result.json").read_text())["rounds"] == 2 and more["seeds"] == [0]
    assert "a plant of the 1-round policy" not in json.loads(off.read_text())   # re-evaluated, not the old cache
    # more rounds for a finished seed whose saved state is gone (a fresh checkout): kept, not retrained from 0
    import shutil

    shutil.rmtree(out / "seed_0" / "resume")
    before = (out / "seed_0" / "rounds.json").read_text()
    kept = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--rounds", "3", "--seeds", "1"])
    assert kept == {"seeds": [], "settings": kept["settings"], "not_continued": [0]}
    assert (out / "seed_0" / "rounds.json").read_text() == before
    summary = dagger_study.main(["--quick", "--out", str(tmp_path), "--rounds", "3", "--seeds", "1", "--summarize"])
    assert summary["not_continued"] == [0] and summary["seeds"] == []   # not pooled under settings it did not run
    dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--rounds", "3", "--seeds", "1", "--restart"])
    assert len(json.loads((out / "seed_0" / "rounds.json").read_text())) == 4   # round 0 and 3 more, from scratch
    gains = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--gain-weight", "1", "--seeds", "1"])
    assert gains["settings"]["gain_weight"] == 1.0 and (tmp_path / "car-1-gains1" / "study.md").exists()


def test_the_dagger_study_trains_only_the_seeds_asked_and_reports_all_finished(tmp_path):
    """One process per core (--only 1 here, --only 0 there) must not train the same seed twice."""
    from experiments import dagger_study

    first = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--only", "1"])
    out = tmp_path / "car-1"
    assert first["seeds"] == [1] and not (out / "seed_0").exists()
    report = (out / "study.md").read_text()   # a study with a gap in its seeds names them
    assert "1 training seeds (seeds 1)" in report and f"| success per seed | {100 * first['success_per_seed'][0]:.0f} % |" in report
    both = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--only", "0"])
    assert both["seeds"] == [0, 1] and both["J_fixed"][1] == first["J_fixed"][0]   # seed 1 reported, not retrained
    assert "2 training seeds (settings" in (out / "study.md").read_text()
    for bad in ("2", "a,b", "-1"):
        with pytest.raises(SystemExit):
            dagger_study.main(["--quick", "--out", str(tmp_path), "--only", bad])


def test_the_dagger_study_runs_another_ratio_with_a_smoothed_expert_in_its_own_directory(tmp_path):
    """--wt-we and --expert-weight: the car at inf with a w_e = 0.01 expert is its own study directory
    (never pooled with the plain cell's seeds), its runs record the expert's weights and are evaluated at inf."""
    from experiments import dagger_study

    summary = dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--seeds", "1",
                                 "--wt-we", "inf", "--expert-weight", "w_e=0.01"])
    out = tmp_path / "car-inf-expertwe0.01"
    config = json.loads((out / "seed_0" / "config.json").read_text())
    assert summary["settings"]["expert_weights"] == {"w_e": 0.01} == config["expert_weights"]
    assert config["eval_env_kwargs"]["w_t_over_w_e"] == math.inf and (out / "study.md").exists()
    assert "w_t/w_e = inf" in (out / "study.md").read_text()
    assert dagger_study.cell_dir(tmp_path, "car", 1.0, {"expert_weights": {"w_t": 2, "w_e": 0.5}}).name == \
        "car-1-expertwe0.5wt2"
    for bad in (["--expert-weight", "w_e=-1"], ["--wt-we", "-2"]):
        with pytest.raises(SystemExit):
            dagger_study.main(["--quick", "--out", str(tmp_path), *bad])


def test_the_plateau_criterion():
    from planners.rl.stats import plateau

    t = np.linspace(1e5, 1e6, 10)
    flat = plateau(t, [100, 50, 30, 20, 15, 12, 11, 10.15, 10.05, 10.0])   # tail 10.15, 10.05, 10.0: 1.5 %
    assert flat["flat"] and flat["spread"] == pytest.approx(0.015)
    improving = plateau(t, [100, 50, 30, 20, 15, 12, 11, 10.5, 10.0, 9.0])
    assert not improving["flat"] and improving["best_near_final"]   # the wording alone would pass it
    oscillating = plateau(t, [100, 50, 30, 20, 15, 12, 11, 10.0, 8.0, 10.0])
    assert not oscillating["flat"] and oscillating["best_in_tail"] == 8.0 and oscillating["spread"] == pytest.approx(0.2)
    assert not oscillating["best_near_final"] and flat["best_near_final"]
    assert plateau(t, [100, 50, 30, 20, 15, 12, 11, 9.79, 12.0, 10.0])["best_near_final"] is False   # 2.1 % below
    assert plateau(t, [100, 50, 30, 20, 15, 12, 11, 9.81, 12.0, 10.0])["best_near_final"] is True    # 1.9 % below
    # a tail of the final evaluation alone shows no plateau: "cannot tell", not "flat"
    short = plateau([1e5, 1e6], [50.0, 10.0])
    assert short["flat"] is None and short["best_near_final"] is None and short["spread"] == 0.0
    assert plateau([8e5, 1e6], [10.1, 10.0])["flat"] is True


def test_an_interrupted_dagger_run_resumes_after_its_last_round_and_ends_as_an_uninterrupted_one(run, tmp_path,
                                                                                                 monkeypatch):
    import torch

    import planners.rl.dagger as module

    calls = {"n": 0}
    original = module._run_jobs

    def dies_in_round_2(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt("killed in round 2")
        return original(*args, **kwargs)

    settings = dict(rounds=2, episodes_per_round=2, seed=0, env_kwargs={"w_t_over_w_e": 1.0, "horizon": 15}, epochs=5,
                    eval_episodes=2)
    monkeypatch.setattr(module, "_run_jobs", dies_in_round_2)
    with pytest.raises(KeyboardInterrupt):
        dagger("BODDP-Car-v0", tmp_path, workers=2, **settings)
    assert [r["round"] for r in json.loads((tmp_path / "rounds.json").read_text())] == [0, 1]
    saved = tmp_path / "resume" / "dagger_data.npz"   # as a state saved before executed actions were normalized
    old = dict(np.load(saved))
    np.savez_compressed(saved, **{k: v for k, v in old.items() if k != "executed_actions_normalized"})
    state_file = tmp_path / "resume" / "dagger_state.json"   # and before the CPU time was recorded
    state = json.loads(state_file.read_text())
    assert state["cpu_s"] > 0 and state["expert_process_s"] > 0
    state_file.write_text(json.dumps({k: v for k, v in state.items() if k not in ("cpu_s", "expert_process_s")}))
    monkeypatch.setattr(module, "_run_jobs", original)
    resumed_jobs = {"n": 0}

    def counting(*args, **kwargs):
        resumed_jobs["n"] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(module, "_run_jobs", counting)
    result = dagger("BODDP-Car-v0", tmp_path, workers=2, **settings)
    assert resumed_jobs["n"] == 1 and result["labels"] == 90            # only round 2 was labelled again
    assert result["train_cpu_known"] is False and "train_cpu_s" not in result    # rounds 0-1's CPU time unknown
    assert "expert_process_cpu_s" not in json.loads((tmp_path / "rounds.json").read_text())[-1]
    a, b = (json.loads((d / "rounds.json").read_text()) for d in (run, tmp_path))
    for x, y in zip(a, b):
        for key in ("labels", "J_fixed", "J_random_median", "final_mse"):
            assert x[key] == pytest.approx(y[key], rel=1e-9), (x["round"], key)
    wa, wb = (torch.load(d / "policy.pt") for d in (run, tmp_path))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    np.testing.assert_array_equal(np.load(run / "dataset.npz")["actions"], np.load(tmp_path / "dataset.npz")["actions"])
    np.testing.assert_allclose(np.load(run / "dataset.npz")["executed_actions_normalized"],
                               np.load(tmp_path / "dataset.npz")["executed_actions_normalized"], atol=1e-6)


def test_a_runs_cpu_time_counts_the_labels_in_worker_processes_once(run, tmp_path, monkeypatch):
    """train_cpu_s is this process's CPU time plus the labels' that ran in other processes: a label's CPU
    seconds are added where its episode came from another pid and not where it was labelled in-process."""
    import os

    import planners.rl.dagger as module

    rounds = json.loads((run / "rounds.json").read_text())   # workers=2: labelled in loky worker processes
    result = json.loads((run / "result.json").read_text())
    assert result["train_cpu_known"] and all(r["expert_process_cpu_s"] > 0 and r["fit_cpu_s"] > 0 for r in rounds)
    assert all(b["expert_process_cpu_s"] > a["expert_process_cpu_s"] for a, b in zip(rounds, rounds[1:]))
    assert result["train_cpu_s"] >= result["expert_process_cpu_s"] + sum(r["fit_cpu_s"] for r in rounds)
    original, extra = module.labelled_episodes, 1000.0
    settings = dict(rounds=0, episodes_per_round=1, seed=0, env_kwargs={"w_t_over_w_e": 1.0, "horizon": 5}, epochs=2,
                    eval_episodes=1, workers=1, resume=False)
    for pid, counted in ((os.getpid() + 1, True), (os.getpid(), False)):
        def labelled(job, pid=pid):
            eps = original(job)
            return [ep | {"expert_process_s": ep["expert_process_s"] + extra, "pid": pid} for ep in eps]

        monkeypatch.setattr(module, "labelled_episodes", labelled)
        res = dagger("BODDP-Car-v0", tmp_path / str(counted), **settings)
        assert res["expert_process_cpu_s"] > extra
        assert (res["train_cpu_s"] > extra) is counted, (pid, res)


def test_a_finished_run_asked_for_more_rounds_continues_it(run, tmp_path, monkeypatch):
    import torch

    import planners.rl.dagger as module

    settings = dict(episodes_per_round=2, seed=0, env_kwargs={"w_t_over_w_e": 1.0, "horizon": 15}, epochs=5,
                    eval_episodes=2, workers=2)
    dagger("BODDP-Car-v0", tmp_path, rounds=1, **settings)
    jobs = {"n": 0}
    original = module._run_jobs

    def counting(*args, **kwargs):
        jobs["n"] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(module, "_run_jobs", counting)
    result = dagger("BODDP-Car-v0", tmp_path, rounds=2, **settings)    # the budget raised by one round
    assert jobs["n"] == 1 and result["labels"] == 90 and result["rounds"] == 2
    a, b = (json.loads((d / "rounds.json").read_text()) for d in (run, tmp_path))
    assert [x["J_fixed"] for x in a] == pytest.approx([y["J_fixed"] for y in b], rel=1e-9)
    wa, wb = (torch.load(d / "policy.pt") for d in (run, tmp_path))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)                    # as if it had asked for 2 from the start
    with pytest.raises(ValueError, match="already holds 2 DAgger rounds"):
        dagger("BODDP-Car-v0", tmp_path, rounds=1, **settings)


def test_the_observation_jacobian_is_that_of_the_observation():
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from bo_ddp_gym.envs.batch import observation_state_jacobian

    for env in (gym.make("BODDP-Car-v0").unwrapped, gym.make("BODDP-CarObstacles-v0", randomize_obstacles=True).unwrapped):
        env.reset(seed=1)
        L = env.layouts
        S = observation_state_jacobian(env.task.n, None if L is None else L.indices, 0 if L is None else len(L.nominal_radii))
        x0 = env.state.copy()
        for i in range(env.task.n):
            h = 1e-3
            env.state = x0 + h * np.eye(env.task.n)[i]
            up = env._obs().astype(np.float64)
            env.state = x0 - h * np.eye(env.task.n)[i]
            down = env._obs().astype(np.float64)
            np.testing.assert_allclose((up - down) / (2 * h), S[:, i], atol=2e-3)


def test_a_labels_gains_predict_the_labels_at_nearby_states():
    """The gain attached to a label is the planner's own local feedback: the label re-solved from a slightly
    moved state differs by K·δ (to first order), an independent check of what the Sobolev loss fits."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    env = gym.make("BODDP-Car-v0", w_t_over_w_e=1.0, horizon=30).unwrapped
    env.reset(seed=3)
    x, k = env.state.copy(), 0
    label, _ = expert_label(env, x, k, env.x_target)
    assert label.gains.shape == (3, 4) and np.any(label.gains != 0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        delta = 1e-3 * rng.normal(size=4) * np.array([1, 1, 1, 1])
        moved, _ = expert_label(env, x + delta, k, env.x_target)
        free = (label.action > env._low) & (label.action < env._high)
        predicted = label.action + label.gains @ delta
        change = label.gains @ delta
        assert np.all(np.abs(moved.action - predicted)[free] <= 0.2 * np.abs(change)[free] + 1e-5), \
            (moved.action - label.action, change)


def test_gain_supervision_fits_the_slopes_and_generalizes_from_few_samples():
    """fit_policy with gains on a known smooth policy a(x) = tanh(W x + b) (its Jacobian the 'gains'), 40
    samples in the car's 4-D state: the slopes and the actions at held-out states come out closer than with
    the action loss alone (Sobolev training's point: a derivative label carries n values per sample)."""
    import torch

    from bo_ddp_gym.envs.batch import observation_state_jacobian, observations
    from planners.rl.setup import load_hyperparams, make_vec_env
    from planners.rl.train import _build_model, fit_policy, predicted_actions

    rng = np.random.default_rng(0)
    W, b = rng.normal(0, 0.8, (3, 4)), rng.normal(0, 0.2, 3)
    target = np.array([2.0, 3.0, 1.5708, 0.0])

    def policy(X):
        Z = np.tanh(X @ W.T + b)
        return Z, (1 - Z ** 2)[:, :, None] * W[None]          # a (M, 3) and ∂a/∂x (M, 3, 4)

    def obs(X):
        return observations(X, np.tile(target, (len(X), 1)), np.zeros(len(X), int), 100).astype(np.float64)

    X_train, X_test = rng.normal(0, 0.7, (40, 4)), rng.normal(0, 0.7, (400, 4))
    A, G = policy(X_train)
    S = observation_state_jacobian(4)
    result = {}
    for weight in (0.0, 1.0):
        hp, cfg = load_hyperparams("BODDP-Car-v0", "ppo")
        hp["policy_kwargs"] = {"net_arch": [64, 64]}
        torch.manual_seed(0)
        venv = make_vec_env("BODDP-Car-v0", {}, 1, 0, training=True)
        model = _build_model("ppo", venv, hp, 0, None)
        fit_policy(model, "ppo", venv, obs(X_train), A.astype(np.float32), 600, 3e-3, 0, batch=40,
                   gains=G if weight else None, state_jacobian=S, gain_weight=weight)
        with torch.no_grad():
            pred = predicted_actions(model, "ppo", torch.as_tensor(venv.normalize_obs(obs(X_test)), dtype=torch.float32))
        result[weight] = float(np.mean((pred.numpy() - policy(X_test)[0]) ** 2))
    assert result[1.0] < 0.6 * result[0.0], result




def test_a_weighted_fit_follows_the_weighted_labels_and_scales_out_the_weights():
    """Two groups of samples at the same observations with different labels: unweighted, the policy fits
    their mean; with weight 0 on one group, the other group's labels; weights 2·1 give the very fit of
    weights None (they are scaled to mean 1); bad weights are an error naming the shape."""
    import torch

    from planners.rl.setup import load_hyperparams, make_vec_env
    from planners.rl.train import _build_model, fit_policy, predicted_actions

    rng = np.random.default_rng(1)
    X = rng.normal(0, 1, (32, 9))   # the car's observation size
    obs = np.concatenate([X, X])
    acts = np.concatenate([np.full((32, 3), 0.6), np.full((32, 3), -0.2)]).astype(np.float32)

    def fit(weights):
        hp, _ = load_hyperparams("BODDP-Car-v0", "ppo")
        hp["policy_kwargs"] = {"net_arch": [32, 32]}
        torch.manual_seed(0)
        venv = make_vec_env("BODDP-Car-v0", {}, 1, 0, training=True)
        model = _build_model("ppo", venv, hp, 0, None)
        _, losses = fit_policy(model, "ppo", venv, obs, acts, 150, 3e-3, 0, batch=16, weights=weights)
        with torch.no_grad():
            pred = predicted_actions(model, "ppo", torch.as_tensor(venv.normalize_obs(obs[:32]), dtype=torch.float32))
        return pred.numpy(), losses

    plain, plain_losses = fit(None)
    np.testing.assert_allclose(plain, 0.2, atol=0.05)
    first_only, _ = fit(np.r_[np.ones(32), np.zeros(32)])
    np.testing.assert_allclose(first_only, 0.6, atol=0.05)
    assert fit(np.full(64, 2.0))[1] == plain_losses
    for bad in (np.ones(3), np.r_[np.ones(63), -1.0], np.zeros(64)):
        with pytest.raises(ValueError, match="weights must be 64"):
            fit(bad)


def test_the_refit_study_refits_a_finished_seed_on_its_aggregate(tmp_path):
    from experiments import dagger_refit, dagger_study

    dagger_study.main(["--quick", "--out", str(tmp_path), "--workers", "1", "--seeds", "1"])
    run = tmp_path / "car-1" / "seed_0"
    rows = dagger_refit.main([str(run), "--out", str(tmp_path / "refit"), "--variants", "scratch-100", "continue-100"])
    assert [r["variant"] for r in rows] == ["as trained (DAgger's own fits)", "scratch-100", "continue-100"]
    labels = len(np.load(run / "dataset.npz")["steps"])
    assert all(r["labels"] == labels and r["starts"] == 3 and 0 <= r["success"] <= 1 for r in rows[1:])
    assert rows[0]["J_fixed"] == json.loads((run / "final_eval.json").read_text())["J_fixed"]
    # the refits are policies of their own, each evaluated on the same starts
    assert rows[1]["J_fixed"] != rows[0]["J_fixed"] and rows[2]["J_fixed"] != rows[1]["J_fixed"]
    assert "| scratch-100 |" in (tmp_path / "refit" / "refit.md").read_text()
    again = dagger_refit.main([str(run), "--out", str(tmp_path / "refit"), "--variants", "scratch-100"])
    assert again[1] == rows[1]   # a finished variant is read back, not refitted
    np.testing.assert_allclose(dagger_refit.late_weights(np.array([0, 5, 10]), 4.0), [1.0, 3.0, 5.0])
    r = np.repeat(np.arange(17), 2)   # round 0 (the expert's) and the last half of rounds 1-16
    assert np.unique(r[dagger_refit.recent_rounds(r, 0.5)]).tolist() == [0, *range(9, 17)]
    (run / "dataset.npz").unlink()
    with pytest.raises(SystemExit):
        dagger_refit.main([str(run), "--out", str(tmp_path / "refit2")])


def test_the_gain_supervision_experiment_writes_its_table(tmp_path):
    from experiments import gain_supervision

    rows = gain_supervision.main(["--episodes", "1", "--weights", "0", "0.1", "--seeds", "1", "--out", str(tmp_path)])
    assert [r["weight"] for r in rows] == [0.0, 0.1] and all(np.isfinite(r["J_fixed"]) for r in rows)
    table = (tmp_path / "gain_supervision.md").read_text()
    assert "| 0.1 |" in table and "100 BO-DDP labels" in table


def test_a_label_after_a_learner_step_is_warm_started_and_matches_a_cold_solve():
    """After a step the expert did not take, the next label starts from the previous label's plan rolled
    out closed loop from the new state: the cold solve's J (1e-3), in fewer iterations."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    env = gym.make("BODDP-Quadcopter-v0", w_t_over_w_e=199.0, horizon=40).unwrapped
    env.reset(seed=5)
    label, plan = expert_label(env, env.state, 0, env.x_target)
    rng = np.random.default_rng(1)
    learner = np.clip(label.action * (1 + 0.01 * rng.normal(size=label.action.shape)), env._low, env._high)
    env.step(learner)                                   # a step off the planned one
    # the warm start alone (without the check, which may also run a cold solve)
    warm, warm_plan = expert_label(env, env.state, env.k, env.x_target, plan, check=None)
    cold, cold_plan = expert_label(env, env.state, env.k, env.x_target)
    assert warm.J == pytest.approx(cold.J, rel=1e-3)
    assert warm_plan.iterations < cold_plan.iterations


def test_warm_max_iter_caps_the_warm_solve_only(trapped_car_case):
    """expert_label's warm_max_iter limits the warm-started solve's iterations; the first label (cold) and a
    check's cold solve keep max_iter, so a capped trapped label is still replaced by the full cold plan."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    env = gym.make("BODDP-Quadcopter-v0", w_t_over_w_e=199.0, horizon=40).unwrapped
    env.reset(seed=5)
    _, first = expert_label(env, env.state, 0, env.x_target, warm_max_iter=1)     # no previous: cold, uncapped
    _, full = expert_label(env, env.state, 0, env.x_target)
    assert first.iterations == full.iterations > 1 and first.cost == full.cost
    env.step(np.clip(first.U[0].tolist() + [first.T[0] * 1.05], env._low, env._high))
    _, warm = expert_label(env, env.state, env.k, env.x_target, first, check=None)
    _, capped = expert_label(env, env.state, env.k, env.x_target, first, check=None, warm_max_iter=1)
    assert warm.iterations > 1 and capped.iterations == 1

    env, previous, x, k, target, paid = trapped_car_case
    cold, _ = expert_label(env, x, k, target)
    label, _ = expert_label(env, x, k, target, previous, paid=paid, warm_max_iter=1)
    assert label.checked and label.replaced and label.J == pytest.approx(cold.J, rel=1e-9)
    from experiments.label_check import parse_case
    assert parse_case("car-inf-warm200") == ("car", math.inf, 200) and parse_case("car-1") == ("car", 1.0, None)
    for bad in ("car-inf-warm0", "car-inf-cold5", "boat-1"):
        with pytest.raises(ValueError, match="a case is"):
            parse_case(bad)


def test_a_label_trapped_by_its_warm_start_is_checked_against_a_cold_solve(trapped_car_case):
    """A warm start can trap a label in a converged plan that misses the target (car, w_t/w_e = ∞, a state of a
    noisy expert rollout, tests/data/car_inf_trapped_label.npz: the previous label's plan, the stage cost paid
    and the state one step later): unchecked, its J is ~16× the cold solve's; checked (the default), the label
    is the cold plan's, while the next label warm-started from that plan is not re-solved."""
    env, previous, x, k, target, paid = trapped_car_case
    cold, _ = expert_label(env, x, k, target)
    trapped, plan = expert_label(env, x, k, target, previous, check=None, paid=paid)
    assert trapped.J > 5 * cold.J and plan.terminal_error > 0.05 and not trapped.checked   # the trap
    for only in ({"terminal_error": 1e9}, {"cost_rise": 1e9}):   # each of the two signals flags it alone
        label, _ = expert_label(env, x, k, target, previous, check=WarmCheck(**only), paid=paid)
        assert label.checked and label.replaced and label.J == pytest.approx(cold.J, rel=1e-9), only
    label, plan = expert_label(env, x, k, target, previous, paid=paid)
    assert label.checked and label.replaced and label.J == pytest.approx(cold.J, rel=1e-9)
    np.testing.assert_allclose(label.action, cold.action, rtol=1e-9, atol=1e-12)
    step = float(env.task.stage_cost(label.action[:-1], label.action[-1]))
    x_next = plan.X[1]   # the planned step taken: the next label, from the cold plan, needs no check
    on_plan, _ = expert_label(env, x_next, k + 1, target, plan, paid=step)
    assert not on_plan.checked and on_plan.J == pytest.approx(cold.J - step, rel=1e-3)
    with pytest.raises(ValueError, match="WarmCheck.cost_rise must be a finite number > 0, got -1"):
        WarmCheck(cost_rise=-1)
    with pytest.raises(ValueError, match="check must be a WarmCheck or None"):
        dagger("BODDP-Car-v0", "unused", check=1e-3)


def test_better_keeps_the_lower_cost_plan_but_never_trades_feasible_for_infeasible():
    """planners.warmcheck.better (DAgger's labels, the MPC's mpc_check): the cold plan where its J is lower,
    except an infeasible cold plan (violation > 1e-6) against a feasible warm one; plans without a
    violation (no obstacles) are compared by J alone."""
    from types import SimpleNamespace as P

    from planners.warmcheck import better

    warm, cold = P(cost=2.0), P(cost=1.0)
    assert better(warm, cold) == (cold, True) and better(cold, warm) == (cold, False)
    feasible, infeasible_cheap = P(cost=2.0, violation=0.0), P(cost=1.0, violation=1e-3)
    assert better(feasible, infeasible_cheap) == (feasible, False)
    assert better(P(cost=2.0, violation=1e-2), infeasible_cheap) == (infeasible_cheap, True)   # both infeasible
    # by J first: a feasible cold plan of higher J does not replace an infeasible warm one (as DAgger always did)
    assert better(infeasible_cheap, P(cost=1.5, violation=0.0)) == (infeasible_cheap, False)


def test_rollout_noise_labels_the_states_a_noisy_plant_visits(tmp_path):
    """rollout_noise σ (DART-style noise injection): the labelled rollouts run with process noise, so the
    recorded next state is not the model's step from the recorded state and action (it is without noise),
    every label is still the planner's action from its state, and the run is evaluated on the nominal plant."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    kw = {"w_t_over_w_e": 1.0, "horizon": 15}
    runs = {}
    for sigma in (0.0, 0.05):
        out = tmp_path / f"noise{sigma}"
        dagger("BODDP-Car-v0", out, rounds=0, initial_episodes=2, seed=0, env_kwargs=kw, epochs=2, eval_episodes=1,
               rollout_noise=sigma)
        runs[sigma] = (np.load(out / "dataset.npz"), json.loads((out / "config.json").read_text()))
    env = gym.make("BODDP-Car-v0", **kw).unwrapped
    residual = {}
    for sigma, (data, config) in runs.items():
        assert "noise" not in config["eval_env_kwargs"]
        same_episode = np.nonzero(data["episode"][1:] == data["episode"][:-1])[0]
        res = []
        for i in same_episode:
            a = data["executed_actions"][i]
            x_next = env.flow.rollout(data["states"][i], a[None, :-1], a[-1:])[-1]
            res.append(np.linalg.norm(data["states"][i + 1] - x_next))
        residual[sigma] = float(np.median(res))
    assert residual[0.0] < 1e-9 < 1e-4 < residual[0.05]
    assert runs[0.05][1]["rollout_noise"] == 0.05 and "rollout_noise" not in runs[0.0][1]
    data = runs[0.05][0]
    for i in (3, 17):   # labels at noisy states: the planner's action from there
        cold, _ = expert_label(env, data["states"][i], int(data["steps"][i]), data["targets"][i])
        assert data["expert_J"][i] == pytest.approx(cold.J, rel=1e-3)
    with pytest.raises(ValueError, match="rollout_noise"):
        dagger("BODDP-Car-v0", tmp_path / "bad", rounds=0, env_kwargs=kw, rollout_noise=-0.1)


def test_a_smoothed_expert_labels_with_its_weights_while_the_env_keeps_its_own(tmp_path):
    """expert_weights (a smoothed expert): every label is the planner's action and cost-to-go at the
    expert's weights (here w_e = 0.01 on the car at w_t/w_e = inf), not the env's, while the rollouts'
    rewards, the recorded reward signature and the evaluation stay the env's (w_e = 0: reward −τ)."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    kw = {"w_t_over_w_e": math.inf, "horizon": 15}
    out = tmp_path / "smooth"
    dagger("BODDP-Car-v0", out, rounds=0, initial_episodes=2, seed=0, env_kwargs=kw, epochs=2, eval_episodes=1,
           expert_weights={"w_e": 0.01})
    data, config = np.load(out / "dataset.npz"), json.loads((out / "config.json").read_text())
    assert config["expert_weights"] == {"w_e": 0.01} and config["eval_env_kwargs"]["w_t_over_w_e"] == math.inf
    assert json.loads(str(data["env_signature"]))["w_e"] == 0.0
    running = ~data["terminals"]
    np.testing.assert_allclose(data["rewards"][running], -data["executed_actions"][running, -1], rtol=1e-12)
    smooth = gym.make("BODDP-Car-v0", w_e=0.01, w_t=1.0, horizon=15).unwrapped
    own = gym.make("BODDP-Car-v0", **kw).unwrapped
    for i in (0, 4, 17):   # an episode's first (cold) label and warm-started ones
        args = (data["states"][i], int(data["steps"][i]), data["targets"][i])
        expert, _ = expert_label(smooth, *args)
        env_own, _ = expert_label(own, *args)
        assert data["expert_J"][i] == pytest.approx(expert.J, rel=1e-6)
        assert data["expert_J"][i] - env_own.J > 0.01   # the energy the smoothed expert also counts
    for bad in ({"w_x": 1.0}, {"w_e": -0.1}, {"w_e": math.nan}, {}):
        with pytest.raises(ValueError, match="expert_weights"):
            dagger("BODDP-Car-v0", tmp_path / "bad", rounds=0, env_kwargs=kw, expert_weights=bad)


def test_dagger_cli_rejects_bad_settings_naming_the_option(tmp_path, capsys):
    from planners.cli import main

    assert main(["train", "dagger", "--env", "BODDP-Car-v0", "--out", str(tmp_path / "d"), "--rollout-noise", "-1"]) == 2
    assert "--rollout-noise" in capsys.readouterr().err
    for option, value in (("--beta", "1.5"), ("--workers", "0"), ("--gain-weight", "nan"), ("--rounds", "-1"),
                          ("--episodes-per-round", "0"), ("--fit-tube", "0.5"), ("--warm-max-iter", "0"),
                          ("--expert-weight", "w_e=-1"), ("--expert-weight", "w_x=1")):   # one check (dagger.check_settings), named as the option
        assert main(["train", "dagger", "--env", "BODDP-Car-v0", "--out", str(tmp_path / "d"), option, value]) == 2
        assert f"{option} must" in capsys.readouterr().err and not (tmp_path / "d").exists()


def test_fit_tube_fits_only_the_labels_inside_the_expert_s_costs(tmp_path, monkeypatch):
    """fit_tube F: every round's fit gets exactly the labels whose planned cost-to-go is at most F × the
    largest of round 0's (the expert's), all of round 0 among them; the aggregate keeps every label."""
    import planners.rl.train as train_module
    from planners.rl.dagger import tube_mask

    np.testing.assert_array_equal(tube_mask([5.0, 10.0, 19.0, 21.0, 3.0], [0, 0, 1, 1, 2], 2.0),
                                  [True, True, True, False, True])   # ≤ 2 × round 0's largest (10)
    fitted, fit = [], train_module.fit_policy

    def recording_fit(model, algo, venv, obs, acts, *args, **kwargs):
        fitted.append(obs.copy())
        return fit(model, algo, venv, obs, acts, *args, **kwargs)

    monkeypatch.setattr(train_module, "fit_policy", recording_fit)
    out = tmp_path / "tube"
    dagger("BODDP-Car-v0", out, rounds=2, episodes_per_round=2, seed=0, env_kwargs={"w_t_over_w_e": 1.0, "horizon": 15},
           epochs=2, eval_episodes=1, fit_tube=1.0)
    data = np.load(out / "dataset.npz")
    rounds = json.loads((out / "rounds.json").read_text())
    inside = data["expert_J"] <= data["expert_J"][data["round"] == 0].max()
    assert len(data["round"]) == 90 and 30 < inside.sum() < 90   # every label kept; some outside the tube
    for r, obs in enumerate(fitted):   # round r fits the inside labels of rounds 0..r, in aggregate order
        mask = inside & (data["round"] <= r)
        np.testing.assert_array_equal(obs, data["observations"][mask].astype(np.float64))
        assert rounds[r]["labels_fitted"] == mask.sum()
    assert json.loads((out / "config.json").read_text())["fit_tube"] == 1.0


def test_the_label_check_counts_traps_by_episode_and_scores_the_check(tmp_path):
    """experiments/label_check.py's summary: trapped labels, traps (a run of trapped labels, restarting at an
    episode's start), and the WarmCheck flags computed by WarmCheck.fires itself, from a case file on disk."""
    from experiments import label_check

    def row(episode, J_warm, J_cold, J_previous, te=1e-5, te_previous=1e-5, paid=0.0):
        return {"episode": episode, "k": 0, "J_warm": J_warm, "J_cold": J_cold, "converged_warm": True,
                "terminal_error_warm": te, "terminal_error_cold": 1e-5, "cpu_warm_s": 1.0, "cpu_cold_s": 2.0,
                "paid": paid, "J_previous": J_previous, "terminal_error_previous": te_previous}

    rows = [row(0, 2.0, 2.0, None), row(0, 1.9, 1.9, 2.0, paid=0.1),
            row(0, 9.0, 1.8, 1.9, paid=0.1),              # a trap's onset: J 9 against 1.8 predicted → fires
            row(0, 8.9, 1.7, 9.0, paid=0.1),              # still trapped, J as the trapped plan predicted: silent
            row(1, 5.0, 1.0, None),                       # a new episode's first label, trapped: a second trap
            row(1, 4.9, 0.9, 5.0, paid=0.1, te=0.5),      # terminal error up from 1e-5: fires, not an onset
            row(1, 1.0, 1.0, 4.9, paid=0.1)]
    (tmp_path / "car-inf.json").write_text(json.dumps({"episodes": 2, "rows": rows}))
    summary = label_check.main(["--cases", "car-inf", "--episodes", "2", "--out", str(tmp_path)])
    s = summary["cases"]["car-inf"]
    assert (s["states"], s["trapped"], s["traps"]) == (7, 4, 2)
    assert s["check_fires"] == pytest.approx(2 / 7) and s["check_catches_onsets"] == 1
    assert s["check_catches_trapped"] == 2 and s["check_added_cpu"] == pytest.approx(2 * 2.0 / 7.0)
    assert s["worst_ratio"] == pytest.approx(4.9 / 0.9) and s["cold_above_warm"] == 0
    assert "| car-inf | 7 | 4 | 2 | 5.44 | 0 | 28.6 % | 1 of 2 | 57 % | 1 |" in (tmp_path / "label_check.md").read_text()
    (tmp_path / "car-1.json").write_text(json.dumps({"episodes": 1, "rows": rows[:2]}))
    again = label_check.main(["--cases", "car-1", "--episodes", "1", "--out", str(tmp_path)])
    assert list(again["cases"]) == ["car-inf", "car-1"] and again["cases"]["car-1"]["trapped"] == 0   # merged
    assert "| car-inf | 7 |" in (tmp_path / "label_check.md").read_text()
    with pytest.raises(SystemExit):
        label_check.main(["--cases", "boat-1", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        label_check.main(["--audit", str(tmp_path), "--flagged", "-1", "--out", str(tmp_path)])


def test_the_label_audit_finds_a_planted_trapped_label_in_a_runs_aggregate(run, tmp_path):
    """label_check.py --audit: WarmCheck's cost signal computed from an aggregate flags a label whose J jumped
    above its predecessor's prediction (here one planted ×10), and the cold solve beside it calls it trapped;
    the run's real labels (car at 1) are not."""
    import shutil

    from experiments import label_check

    seed = tmp_path / "study" / "seed_0"
    seed.mkdir(parents=True)
    shutil.copy(run / "config.json", seed / "config.json")
    tiny = {"expert_J": np.array([10.0, 9.95, 99.0]), "episode": np.array([0, 0, 1]), "rewards": np.full(3, -1.0)}
    # 9.95 after paying 1 from 10 is above 1.1 × 9; a new episode's first label is never flagged
    assert label_check.flag_from_costs(tiny).tolist() == [False, True, False]
    data = dict(np.load(run / "dataset.npz"))
    before = label_check.flag_from_costs(data)   # learner steps may raise J: the real labels flagged so
    i = next(j for j in range(1, 90) if data["episode"][j] == data["episode"][j - 1] and not before[j - 1:j + 2].any())
    data["expert_J"] = data["expert_J"].copy()
    data["expert_J"][i] *= 10.0
    np.savez(seed / "dataset.npz", **data)
    flags = label_check.flag_from_costs(data)
    assert np.flatnonzero(flags ^ before).tolist() == [i]
    result = label_check.main(["--audit", str(tmp_path / "study"), "--flagged", "90", "--unflagged", "4",
                               "--out", str(tmp_path / "out")])
    a = result["audits"][0]
    f, u = a["samples"]["flagged"], a["samples"]["unflagged"]
    assert a["flagged"] == f["solved"] == before.sum() + 1 and f["trapped"] == 1   # the planted label alone
    assert u["trapped"] == 0 and u["solved"] == 4
    assert f["worst_ratio"] == pytest.approx(10.0, rel=1e-3)
    assert a["trapped_estimate"] == pytest.approx(1 / len(flags))
    row = f"| 0 | 90 | {before.sum() + 1} | 1 / {before.sum() + 1} | 0 / 4 | 1 of 1 | 10 | 10 |"
    assert row in (tmp_path / "out" / "audit_study.md").read_text()


def test_the_tau_labels_experiment_scores_each_weighting_s_plan_at_inf(tmp_path):
    """experiments/tau_labels.py: the minimum-time plan, replayed in the env at inf, costs what the planner
    says (one model for both, to round-off), no other weighting's plan scores below it there, the smoothed
    plan's own J adds its energy, and the minimum-time plan parks more steps at τ ≈ 0 than the w_t/w_e = 1 one."""
    from experiments import tau_labels

    rows = tau_labels.main(["--out", str(tmp_path), "--horizon", "40"])
    inf, smooth, one = (rows[name] for name, _ in tau_labels.WEIGHTINGS)
    assert inf["J_at_inf"] == pytest.approx(inf["J_plan"], rel=1e-9) and len(inf["tau"]) == 40
    assert min(smooth["J_at_inf"], one["J_at_inf"]) >= inf["J_at_inf"] * (1 - 1e-6)
    assert smooth["J_plan"] > smooth["J_at_inf"] * (1 + 1e-3)   # its energy term, not round-off (~5 % at N = 40)
    assert inf["short_steps"] > one["short_steps"] and inf["total_time"] == pytest.approx(sum(inf["tau"]))
    assert (tmp_path / "tau_labels.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "tau_labels.md").read_text().count("\n| ") == 4   # heading and three weightings
    with pytest.raises(SystemExit):
        tau_labels.main(["--out", str(tmp_path), "--horizon", "1"])
