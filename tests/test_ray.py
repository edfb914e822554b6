"""The distributed path (issue 18.8): a tiny sweep and a DAgger labelling round on a local Ray instance."""
import json

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="the `ray` extra is not installed")


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_a_tiny_sweep_runs_on_ray(tmp_path):
    from experiments import rl_vs_ddp

    rows = rl_vs_ddp.main(["--quick", "--systems", "car", "--contenders", "bo-ddp-open_loop", "ppo", "--backend", "ray",
                           "--out", str(tmp_path)])
    assert {r["contender"] for r in rows} == {"bo-ddp-open_loop", "ppo"}
    assert all(np.isfinite(r["return_fixed"]) for r in rows)
    assert len(list(tmp_path.glob("car/*/*/seed_0/eval.json"))) == 2


def test_dagger_labels_on_ray_equal_local_labels(tmp_path):
    from planners.rl.dagger import dagger

    kw = dict(rounds=1, episodes_per_round=2, seed=0, env_kwargs={"w_t_over_w_e": 1.0, "horizon": 8}, epochs=3,
              eval_episodes=1, workers=2)
    dagger("BODDP-Car-v0", tmp_path / "ray", backend="ray", **kw)
    dagger("BODDP-Car-v0", tmp_path / "local", backend="local", **kw)
    a, b = np.load(tmp_path / "ray" / "dataset.npz"), np.load(tmp_path / "local" / "dataset.npz")
    np.testing.assert_array_equal(a["states"][:16], b["states"][:16])  # round 0: the expert's own episodes
    np.testing.assert_allclose(a["actions"][:16], b["actions"][:16], rtol=1e-12)
    assert json.loads((tmp_path / "ray" / "config.json").read_text())["backend"] == "ray"
