"""Bring your own system (issue 14): the model contract, make_task, BODDP-Task-v0, generic frames, the CLI."""
import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import sympy

import bo_ddp_gym  # noqa: F401
from bo_ddp_gym import DynamicsModel, TaylorFlow, make_task
from bo_ddp_gym.models import make_model
from planners import Problem, solve
from planners.cli import main as cli


@dataclasses.dataclass(frozen=True)
class UniParams:
    speed: float = 1.0


class Unicycle(DynamicsModel):
    """ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω (a model no project file defines)."""

    name = "unicycle_test"
    state_names = ("x", "y", "theta")
    control_names = ("v", "omega")
    Params = UniParams

    def _vector_field(self, x, u):
        return [u[0] * sympy.cos(x[2]), u[0] * sympy.sin(x[2]), u[1]]

    x_start = property(lambda self: np.zeros(3))
    x_target = property(lambda self: np.array([1.0, 1.0, 0.0]))
    u_lower = property(lambda self: np.array([-self.params.speed, -2.0]))
    u_upper = property(lambda self: np.array([self.params.speed, 2.0]))


class Drone3(Unicycle):
    name = "drone3_test"
    state_names = ("x", "y", "z")
    control_names = ("vx", "vy", "vz")

    def _vector_field(self, x, u):
        return list(u)

    x_target = property(lambda self: np.array([1.0, -1.0, 0.5]))
    u_lower = property(lambda self: -np.ones(3))
    u_upper = property(lambda self: np.ones(3))


class Oscillator(Unicycle):
    name = "oscillator_test"
    state_names = ("q", "p")
    control_names = ("f",)

    def _vector_field(self, x, u):
        return [x[1], -x[0] + u[0]]

    x_start = property(lambda self: np.array([1.0, 0.0]))
    x_target = property(lambda self: np.zeros(2))
    u_lower = property(lambda self: -np.ones(1))
    u_upper = property(lambda self: np.ones(1))


def test_the_model_contract_is_enforced():
    @dataclasses.dataclass
    class Loose:
        k: float = 1.0

    with pytest.raises(TypeError, match=r"Params must be a frozen dataclass"):
        type("Bad", (Unicycle,), {"Params": Loose})()
    with pytest.raises(TypeError, match=r"must implement _vector_field"):
        type("NoField", (DynamicsModel,), {"name": "n", "state_names": ("a",), "control_names": ("b",)})()
    with pytest.raises(TypeError, match=r"state_names must be a non-empty tuple of identifiers"):
        type("BadNames", (Unicycle,), {"state_names": ("x", "not a name")})()
    with pytest.raises(ValueError, match=r"state and control names overlap"):
        type("Overlap", (Unicycle,), {"control_names": ("x", "omega")})()
    with pytest.raises(dataclasses.FrozenInstanceError):
        Unicycle().params.speed = 2.0  # the kernel cannot go stale


def test_make_task_defaults_every_field_but_the_model_and_any_keyword_overrides():
    model = Unicycle()
    t = make_task(model)
    assert (t.horizon, t.w_e, t.w_t, t.w_f, t.tau_max, t.tau_min) == (100, 1.0, 1.0, 5000.0, 0.1, 1e-4)
    assert t.tau_init == 0.05 and t.tau_trust == 0.005
    np.testing.assert_array_equal(t.x_start, model.x_start)
    np.testing.assert_array_equal(t.x_target, model.x_target)
    np.testing.assert_array_equal(t.u_ref, np.zeros(2))
    np.testing.assert_array_equal(t.start_spread, np.zeros(3))
    t = make_task(model, w_e=2.0, w_t=0.5, horizon=40, tau_max=0.025, start_spread=[0.1, 0.1, 0.0])
    assert (t.w_e, t.w_t, t.horizon, t.tau_init, t.tau_trust) == (2.0, 0.5, 40, 0.0125, 0.025 / 20)
    assert make_task(model, float("inf")).w_e == 0.0
    with pytest.raises(ValueError, match="give either w_t_over_w_e or"):
        make_task(model, 1.0, w_e=1.0)
    with pytest.raises(TypeError, match=r"unknown Task field\(s\) \['speed'\]"):
        make_task(model, speed=3)
    with pytest.raises(TypeError, match="model must be a bo_ddp_gym.DynamicsModel"):
        make_task("unicycle")
    from planners import car_problem

    assert car_problem(horizon=400, tau_max=0.025).task.tau_init == 0.0125  # τ₀ follows τ_max now


def test_a_new_model_plans_to_the_nlp_optimum_and_its_env_returns_minus_j():
    pytest.importorskip("casadi", reason="the `nlp` extra is not installed")
    from planners.nlp import solve_nlp

    task = make_task(Unicycle(), w_t_over_w_e=1.0)
    plan = solve(Problem.from_task(task))
    assert plan.converged
    nlp = min((solve_nlp(task), solve_nlp(task, U0=plan.U, T0=plan.T)), key=lambda r: r.cost)
    assert plan.cost / nlp.cost - 1 < 1e-6
    for env in (gym.make("BODDP-Task-v0", task=task), gym.make("BODDP-Task-v0", model=Unicycle(), w_t_over_w_e=1.0)):
        env.reset(seed=0)
        ret = sum(env.step(np.r_[u, t])[1] for u, t in zip(plan.U, plan.T))
        assert ret == pytest.approx(-plan.cost, rel=1e-9)
    vec = gym.make_vec("BODDP-Task-v0", num_envs=2, task=task)
    assert vec.reset(seed=0)[0].shape == (2, 7)
    with pytest.raises(ValueError, match="needs task="):
        gym.make("BODDP-Task-v0")
    with pytest.raises(ValueError, match="give either task= or model="):
        gym.make("BODDP-Task-v0", task=task, horizon=10)


@pytest.mark.parametrize("model, projection", [(Unicycle(), None), (Drone3(), "3d"), (Oscillator(), None)])
def test_any_model_renders_a_generic_frame(model, projection):
    env = gym.make("BODDP-Task-v0", model=model, horizon=5, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8 and frame.std() > 1.0
    renderer = env.unwrapped._renderer
    assert (renderer.ax.name == "3d") == (projection == "3d")
    labels = renderer.ax.get_legend_handles_labels()[1]
    assert ("q" in labels) == isinstance(model, Oscillator) and ("path" in labels) != isinstance(model, Oscillator)


def test_non_differentiable_points_raise_instead_of_returning_nan(tmp_path, monkeypatch):
    monkeypatch.setenv("BODDP_CACHE_DIR", str(tmp_path))
    model = type("Root", (Oscillator,), {"name": "root_test",
                                          "_vector_field": lambda self, x, u: [sympy.sqrt(x[0]), u[0]]})()
    flow = TaylorFlow(model, order=2)
    with pytest.raises(ValueError, match=r"root_test: the flow or its derivatives are not finite at x = \[0\. 1\.\]"):
        flow.derivatives(np.array([0.0, 1.0]), np.array([0.0]), 0.05)
    F, Fz, _ = flow.derivatives(np.array([4.0, 1.0]), np.array([0.0]), 0.05)
    assert np.isfinite(Fz).all()


def test_models_load_from_module_and_file_and_plan_through_the_cli(tmp_path, capsys):
    src = tmp_path / "uni_model.py"
    src.write_text("import numpy as np, sympy, dataclasses\nfrom bo_ddp_gym import DynamicsModel\n"
                   "class Uni(DynamicsModel):\n    name = 'uni_file_test'\n    state_names = ('x', 'y', 'th')\n"
                   "    control_names = ('v', 'w')\n"
                   "    def _vector_field(self, x, u):\n        return [u[0]*sympy.cos(x[2]), u[0]*sympy.sin(x[2]), u[1]]\n"
                   "    x_start = property(lambda s: np.zeros(3))\n    x_target = property(lambda s: np.array([1.0, 1, 0]))\n"
                   "    u_lower = property(lambda s: np.array([-1.0, -2]))\n    u_upper = property(lambda s: np.array([1.0, 2]))\n")
    assert type(make_model(f"{src}:Uni")).__name__ == "Uni"
    assert type(make_model("tests.test_byo_model:Unicycle")).__name__ == "Unicycle"
    out = tmp_path / "p.json"
    assert cli(["plan", f"{src}:Uni", "--json", str(out)]) == 0
    api = solve(Problem.from_task(make_task(make_model(f"{src}:Uni"))))
    import json

    assert json.loads(out.read_text())["cost"] == pytest.approx(api.cost, rel=1e-12)
    for bad, message in ((f"{src}:Nope", "has no DynamicsModel subclass named Nope"), ("boat", "unknown model 'boat'"),
                         ("no.such.module:Boat", "cannot import no.such.module"),
                         (str(tmp_path / "missing.py") + ":X", "no such file")):
        assert cli(["plan", bad]) == 2
        assert message in capsys.readouterr().err
    assert cli(["rollout", "BODDP-Task-v0", "--model", f"{src}:Uni", "--env-kwarg", "horizon=10"]) == 0


def test_a_model_file_with_postponed_annotations_and_params_loads(tmp_path):
    """A model file written as a package module is (`from __future__ import annotations` and a frozen
    Params dataclass): dataclasses resolves the annotations through sys.modules, so the file must be
    registered there while it runs (it was not: AttributeError inside dataclasses)."""
    src = tmp_path / "spring_file_model.py"
    src.write_text("from __future__ import annotations\nimport dataclasses\nimport numpy as np, sympy\n"
                   "from bo_ddp_gym import DynamicsModel\n"
                   "@dataclasses.dataclass(frozen=True)\nclass SpringParams:\n    k: float = 2.0\n"
                   "class Spring(DynamicsModel):\n    name = 'spring_file_test'\n    state_names = ('q', 'v')\n"
                   "    control_names = ('f',)\n    Params = SpringParams\n"
                   "    def _vector_field(self, x, u):\n        return [x[1], -sympy.Float(self.params.k) * x[0] + u[0]]\n"
                   "    x_start = property(lambda s: np.zeros(2))\n    x_target = property(lambda s: np.array([1.0, 0]))\n"
                   "    u_lower = property(lambda s: np.array([-1.0]))\n    u_upper = property(lambda s: np.array([1.0]))\n")
    model = make_model(f"{src}:Spring", k=3.0)
    assert model.params.k == 3.0 and type(model).__module__ == "spring_file_model"
    import pickle

    assert pickle.loads(pickle.dumps(model)) == model   # pickle finds the class by its module's name


def test_a_plan_whose_steps_are_all_rejected_at_a_minimum_is_converged():
    """The damped pendulum swing-up at ratio 1 ends with every step rejected while μ climbs to μ_max (the
    remaining decrease is below round-off): converged when no projected-gradient step lowers J."""

    class Swing(Oscillator):
        name = "swing_test"
        state_names = ("theta", "omega")
        control_names = ("torque",)

        def _vector_field(self, x, u):
            return [x[1], -9.81 * sympy.sin(x[0]) - 0.1 * x[1] + u[0]]

        x_start = property(lambda self: np.zeros(2))
        x_target = property(lambda self: np.array([np.pi, 0.0]))
        u_lower = property(lambda self: np.array([-3.0]))
        u_upper = property(lambda self: np.array([3.0]))

    from planners.optimality import descent_probe

    problem = Problem.from_task(make_task(Swing(), w_t_over_w_e=1.0))
    plan = solve(problem, tau_starts=())   # the start from τ_max/2 is the one that ends this way
    assert plan.converged and plan.reason.startswith("no acceptable step at a first-order minimum"), plan.reason
    assert descent_probe(problem, plan.U, plan.T, plan.X) < 5e-6 and plan.terminal_error < 0.01


@dataclasses.dataclass(frozen=True)
class SpringParams:
    k: float = 1.0


class Spring(Oscillator):
    """q̈ = −k q + f: a model whose dynamics depend on a parameter."""

    name = "spring_test"
    Params = SpringParams

    def _vector_field(self, x, u):
        return [x[1], -self.params.k * x[0] + u[0]]


def test_bring_your_own_env_takes_a_mismatched_plant():
    """BODDP-Task-v0 (single and vector) simulates plant= parameters while the task and the planner's
    model stay nominal, as the paper's envs do: the plan's controls return −J on the nominal plant only."""
    from planners.policy import BODDPPolicy

    task = make_task(Spring(), w_t_over_w_e=1.0, horizon=20)
    plan = solve(Problem.from_task(task))
    returns = {}
    for name, kw in (("nominal", {}), ("stiff", {"plant": {"k": 1.5}})):
        env = gym.make("BODDP-Task-v0", task=task, **kw)
        env.reset(seed=0)
        returns[name] = sum(env.step(np.r_[u, t])[1] for u, t in zip(plan.U, plan.T))
        vec = gym.make_vec("BODDP-Task-v0", num_envs=2, task=task, **kw)
        vec.reset(seed=0)
        vec_return = sum(vec.step(np.tile(np.r_[u, t], (2, 1)))[1] for u, t in zip(plan.U, plan.T))
        np.testing.assert_allclose(vec_return, returns[name], rtol=1e-9)
    assert returns["nominal"] == pytest.approx(-plan.cost, rel=1e-9)
    assert abs(returns["stiff"] / returns["nominal"] - 1) > 1e-3
    stiff = gym.make("BODDP-Task-v0", task=task, plant={"k": 1.5})
    assert stiff.unwrapped.flow.model.params.k == 1.5 and stiff.unwrapped.task.model.params.k == 1.0
    assert BODDPPolicy(stiff, mode="feedback").problem.flow.model.params.k == 1.0   # plans on the nominal model
