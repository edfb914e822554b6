"""The `bo-ddp` command line: plan with BO-DDP, roll out, train, evaluate, reproduce, build kernels.

Exit codes (also in `bo-ddp --help`): 0 success (for `plan`: a converged plan written), 3 `plan` wrote a plan
that did not converge (the reason on stderr), 2 bad arguments, 1 any other failure.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_NOT_CONVERGED = 0, 1, 2, 3
EXIT_CODES = """exit codes:
  0  success (plan: the plan converged and was written)
  3  plan: a plan was written but did not converge (the reason is on stderr)
  2  bad arguments (nothing was run)
  1  any other failure"""


def _usage_error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _unwritable(path: str | None) -> str | None:
    """Why `path` cannot be written (checked before long work), or None."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        return f"{path} is a directory"
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        return f"the directory of {path} does not exist"
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        return f"{path} is not writable"
    existed = p.exists()
    try:  # root passes os.access on a read-only file system: try for real
        with open(p, "a"):
            pass
    except OSError as err:
        return f"{path} is not writable ({err.strerror})"
    if not existed:
        p.unlink()
    return None


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated floats, got {text!r}") from None


def _obstacles(text: str) -> list[list[float]]:
    """'cx,cy,r;cx,cy,r' (or cx,cy,cz,r for the quadcopter) → one list of floats per obstacle."""
    try:
        return [[float(v) for v in part.split(",")] for part in text.split(";") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'cx,cy,r;cx,cy,r' (floats; cx,cy,cz,r for 3-D), got {text!r}") from None


def parse_ratio(text: str) -> float:
    """A w_t/w_e ratio from text: a number, or inf / infinity / ∞ (w_e = 0)."""
    return math.inf if text.lower() in ("inf", "infinity", "∞") else float(text)


def _plan(args) -> int:
    from planners.constrained import solve_constrained
    from planners.plotting import plot_plan
    from planners.problem import PROBLEMS

    overrides = {}
    if args.horizon is not None:
        overrides["horizon"] = args.horizon
    if args.tau_max is not None:
        overrides["tau_max"] = args.tau_max   # τ₀ = τ_max/2 and the trust region follow
    if args.start is not None:
        overrides["x_start"] = args.start
    if args.target is not None:
        overrides["x_target"] = args.target
    if args.obstacles or args.constraint:
        overrides["obstacles"] = list(args.obstacles or []) + list(args.constraint or [])
    explicit = [v is not None for v in (args.we, args.wt, args.wf)]
    if any(explicit[:2]) and args.wt_we is not None:
        return _usage_error("give --wt-we or --we/--wt, not both")
    if args.max_iter < 1:
        return _usage_error(f"--max-iter must be >= 1, got {args.max_iter}")
    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        why = _unwritable(path)
        if why:
            return _usage_error(f"{flag}: {why}")
    default_ratio = 199.0 if args.system == "quadcopter" else 1.0
    ratio = default_ratio if args.wt_we is None else args.wt_we
    if any(explicit[:2]):  # one weight given: the other keeps the default ratio's value
        from bo_ddp_gym.tasks import _weights

        w_e0, w_t0 = _weights(default_ratio)
        overrides["w_e"] = w_e0 if args.we is None else args.we
        overrides["w_t"] = w_t0 if args.wt is None else args.wt
        ratio = None
    if args.wf is not None:
        overrides["w_f"] = args.wf
    try:
        factory = PROBLEMS.get(args.system) or _model_problem(args.system)
        problem = factory(ratio, order=args.order, **overrides)
    except (ValueError, TypeError) as err:
        return _usage_error(str(err))
    warm = (args.system == "quadcopter") if args.warm_start is None else args.warm_start
    t0 = time.perf_counter()
    try:
        res = solve_constrained(problem, warm_start=warm, max_iter=args.max_iter, verbose=args.verbose)  # solve()
    except ValueError as err:                                     # itself without obstacles
        return _usage_error(str(err))
    task = problem.task
    print(f"BO-DDP on {args.system}: w_e = {task.w_e:g}, w_t = {task.w_t:g}, w_f = {task.w_f:g}, N = {task.horizon}, "
          f"order {args.order}")
    print(f"  cost J          {res.cost:.6g}")
    print(f"  energy          {res.energy:.6g}")
    print(f"  time Σ τ        {res.time:.4f} s   ({int(np.sum(res.T == 0))} steps at τ = 0)")
    print(f"  |x_N − target|  {res.terminal_error:.3g}")
    print(f"  KKT residual    {res.kkt_residual:.2g}   (relative first-order gap; 0 at a constrained optimum)")
    print(f"  integration     {res.integration_error:.2g}   (end state against the plan with every step split in 16)")
    if task.obstacles:
        print(f"  constraints     {len(task.obstacles)}: max violation {res.violation:.2g} (r² − ‖p − center‖², −g(x), over "
              f"the step states; ≤ 1e-6 feasible), {len(res.outer)} augmented-Lagrangian rounds")
    ws = f" (+{res.warm_start.iterations} warm start)" if res.warm_start else ""
    print(f"  iterations      {res.iterations}{ws}   {'converged' if res.converged else 'NOT converged'}: {res.reason}")
    print(f"  solve time      {res.solve_time_s:.3f} s (+ {res.load_time_s:.2f} s loading kernels; wall "
          f"{time.perf_counter() - t0:.3f} s)")
    if args.json:
        out = {"system": args.system, "w_e": task.w_e, "w_t": task.w_t, "w_f": task.w_f, "cost": res.cost,
               "energy": res.energy, "time": res.time, "terminal_error": res.terminal_error,
               "iterations": res.iterations, "converged": res.converged, "reason": res.reason,
               "kkt_residual": res.kkt_residual, "integration_error": res.integration_error,
               "starts": res.starts, "solve_time_s": res.solve_time_s,
               "obstacles": [{"center": list(o.center), "radius": o.radius, "indices": list(o.indices)}
                             for o in task.obstacles if hasattr(o, "radius")],
               "constraints": [f"{o.expression} >= 0" for o in task.obstacles if hasattr(o, "expression")],
               "violation": None if math.isnan(res.violation) else res.violation,
               "load_time_s": res.load_time_s, "u": res.U.tolist(), "tau": res.T.tolist(), "x": res.X.tolist()}
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
        print(f"  wrote {args.json}")
    if args.plot:
        plot_plan(res, task, args.plot)
        print(f"  wrote {args.plot}")
    if res.integration_error > max(10 * res.terminal_error, 1e-3):
        print(f"warning: the Taylor steps are inaccurate for this plan (end state {res.integration_error:.2g} from the "
              "sub-stepped rollout): J is the discretized problem's, not the physical one; lower --tau-max or raise "
              "--order", file=sys.stderr)
    if not res.converged:
        print(f"warning: the plan did not converge: {res.reason}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def _model_problem(spec: str):
    """A problem factory (ratio, order, **task fields) for a model given as MODULE:CLASS."""
    from bo_ddp_gym.models import make_model
    from bo_ddp_gym.tasks import make_task
    from planners.problem import Problem

    model = make_model(spec)
    return lambda ratio, order=4, **fields: Problem.from_task(make_task(model, ratio, **fields), order=order)


def _parse_kwargs(items: list[str] | None) -> dict:
    """KEY=VALUE strings as a dict, values parsed as JSON where they are JSON (else kept as strings)."""
    options = {}
    for item in items or []:
        key, _, value = item.partition("=")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return options


def _make_env(env_id: str, kwargs: list[str], model: str | None = None):
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401  (registers the envs)

    options = _parse_kwargs(kwargs)
    if model is not None:
        from bo_ddp_gym.models import make_model

        options["model"] = make_model(model)
    return gym.make(env_id, **options)


def _policy(env, args):
    if args.policy == "bo-ddp":
        from planners.policy import BODDPPolicy

        return BODDPPolicy(env, mode=args.mode)
    if args.policy == "random":
        class Random:
            def predict(self, obs, state=None, episode_start=None, deterministic=True):
                return env.action_space.sample(), state
        env.action_space.seed(args.seed)
        return Random()
    raise SystemExit(f"error: unknown policy {args.policy!r} (bo-ddp or random)")


def _write_video(path: str, frames: list) -> None:
    if path.endswith(".mp4"):
        import imageio.v2 as imageio

        imageio.mimwrite(path, frames, fps=20, macro_block_size=16)
        return
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=50, loop=0)


def _episodes_env(args, flag: str, path: str | None):
    """(env, None) for rollout/demos, or (None, exit code) after a usage error (episodes, output path, env)."""
    if args.episodes < 1:
        return None, _usage_error(f"--episodes must be >= 1, got {args.episodes}")
    why = _unwritable(path)
    if why:
        return None, _usage_error(f"{flag}: {why}")
    try:
        return _make_env(args.env_id, args.env_kwarg, args.model), None
    except Exception as err:  # gymnasium's unknown-id and our ValueErrors
        return None, _usage_error(str(err))


def _rollout(args) -> int:
    from planners.rollouts import progress, rollout

    env, code = _episodes_env(args, "--render", args.render)
    if env is None:
        return code
    if args.render and not args.render.endswith((".gif", ".mp4")):
        print("error: --render writes a .gif or an .mp4", file=sys.stderr)
        return 2
    if args.render and args.render.endswith(".mp4"):
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            print("error: .mp4 needs the optional extra: pip install -e '.[video]'", file=sys.stderr)
            return 2
    if args.render:
        env = _make_env(args.env_id, (args.env_kwarg or []) + ['render_mode="rgb_array"'], args.model)
    policy = _policy(env, args)
    rows = []
    for ep in range(args.episodes):
        traj = rollout(env, policy, seed=args.seed + ep, render=bool(args.render) and ep == 0)
        rows.append(traj)
        if ep == 0 and args.render:
            _write_video(args.render, traj.frames)
        progress(ep + 1, args.episodes, "episodes")
    print(f"{args.env_id}, policy {args.policy}" + (f" ({args.mode})" if args.policy == "bo-ddp" else ""))
    print(f"{'episode':>7} {'return':>12} {'energy':>10} {'time [s]':>9} {'|x_N - x*|':>11} {'infer [ms/step]':>15}")
    for i, t in enumerate(rows):
        print(f"{i:7d} {t.episode_return:12.5g} {t.energy:10.4g} {t.time:9.4f} {t.terminal_error:11.3g} "
              f"{1000 * t.inference_time_s / t.length:15.3f}")
    R = np.array([t.episode_return for t in rows])
    print(f"{'mean':>7} {R.mean():12.5g} ± {R.std():.3g}")
    if args.render:
        print(f"wrote {args.render}")
    return 0


def _demos(args) -> int:
    from planners.rollouts import collect_demonstrations

    env, code = _episodes_env(args, "--out", args.out)
    if env is None:
        return code
    policy = _policy(env, args)
    data = collect_demonstrations(env, policy, args.episodes, args.seed, path=args.out, show_progress=True,
                                  options={"randomize_start": True} if args.randomize_start else None)
    print(f"wrote {args.out}: {len(data['actions'])} transitions from {args.episodes} episodes, "
          f"mean return {data['returns'].mean():.5g}")
    return 0


def _reproduce(args) -> int:
    try:
        from experiments import reproduce
    except ImportError:
        print("error: `bo-ddp reproduce` needs the project checkout (experiments/ and benchmarks/)", file=sys.stderr)
        return 2
    from pathlib import Path

    reproduce.main(args.targets, Path(args.out), args.quick)
    print(f"results in {args.out}/")
    return 0


def _train(args) -> int:
    from planners.rl.evaluate import evaluate_run
    from planners.rl.train import behaviour_cloning, train

    env_kwargs = _parse_kwargs(args.env_kwarg)
    if args.wt_we is not None:
        env_kwargs["w_t_over_w_e"] = args.wt_we
    t0 = time.perf_counter()
    if args.demos and not Path(args.demos).is_file():
        return _usage_error(f"--demos: no such file {args.demos}")
    if args.init_from and not (Path(args.init_from) / "config.json").is_file():
        return _usage_error(f"--init-from: {args.init_from} is not a run directory (no config.json)")
    if args.timesteps < 1:
        return _usage_error(f"--timesteps must be >= 1, got {args.timesteps}")
    if args.epochs < 1:
        return _usage_error(f"--epochs must be >= 1, got {args.epochs}")
    # options a learner would not use are refused, not dropped: a run must be what its command line says
    for option, given, algos, why in (
            ("--hyperparam", args.hyperparam, ("bc", "dagger"), "bc: --bc-policy and --epochs; dagger: its own options"),
            ("--init-from", args.init_from, ("bc", "dagger"), "it trains its policy from demonstrations or labels"),
            ("--demos", args.demos, ("ppo", "dagger"), "PPO is on-policy: no buffer to seed; dagger makes its own")):
        if given and args.algo in algos:
            return _usage_error(f"{option} does not apply to {args.algo} ({why})")
    if args.algo == "dagger":
        from planners.rl.dagger import check_settings, dagger

        try:
            expert_weights = _parse_kwargs(args.expert_weight) or None
            check_settings(args.rounds, args.episodes_per_round, args.beta, args.rollout_noise, args.workers,
                           args.gain_weight, args.fit_tube, args.warm_max_iter, expert_weights)
        except ValueError as e:   # named as the option: rollout_noise → --rollout-noise
            name = str(e).split(" must")[0]
            option = {"expert_weights": "expert_weight"}.get(name, name).replace("_", "-")
            return _usage_error(f"--{option}{str(e)[len(name):]}")
        res = dagger(args.env, args.out, rounds=args.rounds, episodes_per_round=args.episodes_per_round, seed=args.seed,
                     env_kwargs=env_kwargs, initial_episodes=args.initial_episodes, beta=args.beta, epochs=args.epochs,
                     workers=args.workers, backend=args.backend, gain_weight=args.gain_weight,
                     rollout_noise=args.rollout_noise, fit_tube=args.fit_tube, warm_max_iter=args.warm_max_iter,
                     expert_weights=expert_weights)
        print(f"dagger: {res['labels']} labels, expert {res['expert_cpu_s']:.1f} CPU-s")
    elif args.algo == "bc":
        if not args.demos:
            return _usage_error("bc needs --demos FILE.npz (see `bo-ddp demos`)")
        res = behaviour_cloning(args.env, args.demos, args.out, algo=args.bc_policy, seed=args.seed,
                                env_kwargs=env_kwargs, epochs=args.epochs)
    else:
        from planners.rl.train import DemosMismatch

        try:
            res = train(args.algo, args.env, args.out, args.timesteps, seed=args.seed, env_kwargs=env_kwargs,
                        init_from=args.init_from, demos=args.demos, progress_bar=not args.no_progress,
                        tensorboard=args.tensorboard, checkpoint_freq=args.checkpoint_freq, resume=args.resume,
                        hyperparams=_parse_kwargs(args.hyperparam) or None)
        except DemosMismatch as e:
            return _usage_error(f"--demos: {e}")
    ev = evaluate_run(args.out, episodes=5)
    print(f"{args.algo} on {args.env}: {res.get('timesteps', 0)} env steps in {time.perf_counter() - t0:.1f} s -> {args.out}")
    print(f"  evaluation (5 episodes, fixed start): return {ev['return_mean']:.5g} ± {ev['return_std']:.2g}, "
          f"terminal error {ev['terminal_error_mean']:.3g}, success {100 * ev['success_rate']:.0f}%")
    return 0


def _evaluate(args) -> int:
    from planners.rl.evaluate import evaluate_run

    run = Path(args.run_dir)
    if not run.is_dir():
        return _usage_error(f"no such run directory {args.run_dir}")
    if not (run / "config.json").is_file():
        return _usage_error(f"{args.run_dir} is not a run directory: it has no config.json (made by `bo-ddp train`)")
    if args.episodes < 1:
        return _usage_error(f"--episodes must be >= 1, got {args.episodes}")
    why = _unwritable(args.json)
    if why:
        return _usage_error(f"--json: {why}")
    report = {}
    for rand in (False, True):
        ev = evaluate_run(args.run_dir, episodes=args.episodes, randomize_start=rand)
        report["random" if rand else "fixed"] = {k: ev[k] for k in ("episodes", "return_mean", "return_std", "J_median",
                                                                   "J_iqm", "terminal_error_mean", "success_rate")}
        print(f"{'random' if rand else 'fixed':6s} start: return {ev['return_mean']:.5g} ± {ev['return_std']:.2g}  "
              f"energy {ev['energy_mean']:.4g}  time {ev['time_mean']:.4g} s  terminal error "
              f"{ev['terminal_error_mean']:.3g}  success {100 * ev['success_rate']:.0f}%  "
              f"{ev['inference_ms_per_step']:.2f} ms/step")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
        print(f"wrote {args.json}")
    return 0


def _minari(args) -> int:
    if not Path(args.source).is_file():
        return _usage_error(f"no such dataset file {args.source}")
    from planners.rl.datasets import to_minari

    ds = to_minari(args.source, args.id, args.env, _parse_kwargs(args.env_kwarg), root=args.root)
    print(f"wrote Minari dataset {args.id}: {ds.total_episodes} episodes, {ds.total_steps} steps")
    return 0


def _compare(args) -> int:
    try:
        from experiments import rl_vs_ddp
    except ImportError:
        print("error: `bo-ddp compare` needs the project checkout (experiments/)", file=sys.stderr)
        return 2
    rl_vs_ddp.main(args.rest[1:] if args.rest[:1] == ["--"] else args.rest)
    return 0


def _build(args) -> int:
    from bo_ddp_gym import TaylorFlow, make_model

    from bo_ddp_gym.integrators.taylor import MAX_ORDER

    if not 1 <= args.order <= MAX_ORDER:
        return _usage_error(f"--order must be in 1..{MAX_ORDER}, got {args.order}")
    try:
        model = make_model(args.model)
    except (ValueError, TypeError) as err:
        return _usage_error(str(err))
    t0 = time.perf_counter()
    flow = TaylorFlow(model, order=args.order)
    print(f"{flow!r}: {'built' if flow.built_now else 'loaded from cache'} in {time.perf_counter() - t0:.2f} s")
    return 0


# planners.rl.setup.TRAINABLE and the imitation learners, spelled out here so that the CLI loads without the
# `rl` extra (tests/test_rl.py checks that the two agree)
TRAIN_ALGOS = ("ppo", "sac", "td3", "sbx-sac", "sbx-td3", "sbx-tqc", "bc", "dagger")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bo-ddp", description="BO-DDP: energy/time-optimal planning with τ as a control",
                                     epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    plan = sub.add_parser("plan", help="solve a planning problem and print a summary", epilog=EXIT_CODES,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    plan.add_argument("system", help="car, quadcopter, cartpole, or your model as MODULE:CLASS (mypkg.boat:Boat, "
                                     "path/to/boat.py:Boat; planned on bo_ddp_gym.make_task's defaults)")
    plan.add_argument("--wt-we", type=parse_ratio, default=None, metavar="RATIO", help="w_t/w_e (inf: w_e = 0, w_t = 1)")
    plan.add_argument("--we", type=float, default=None)
    plan.add_argument("--wt", type=float, default=None)
    plan.add_argument("--wf", type=float, default=None)
    plan.add_argument("--horizon", type=int, default=None)
    plan.add_argument("--tau-max", type=float, default=None, help="longest step τ_max in s (default 0.1)")
    plan.add_argument("--start", type=_floats, default=None, help="comma-separated start state")
    plan.add_argument("--target", type=_floats, default=None, help="comma-separated target state")
    plan.add_argument("--obstacles", type=_obstacles, default=None, metavar="'CX,CY,R;...'",
                      help="circles (car: cx,cy,r) or spheres (quadcopter: cx,cy,cz,r) every step state avoids")
    plan.add_argument("--constraint", action="append", default=None, metavar="'G(x)'",
                      help="a state constraint G(x) >= 0 at every step state, a sympy expression of the model's "
                           "state names, e.g. 'y - 0.3*x**2 + 0.1' (repeatable)")
    plan.add_argument("--order", type=int, default=4, help="Taylor order p")
    plan.add_argument("--max-iter", type=int, default=1000)
    ws = plan.add_mutually_exclusive_group()
    ws.add_argument("--warm-start", dest="warm_start", action="store_true", default=None,
                    help="eq. (10) warm start first (default for the quadcopter)")
    ws.add_argument("--no-warm-start", dest="warm_start", action="store_false")
    plan.add_argument("--json", default=None, metavar="PATH")
    plan.add_argument("--plot", default=None, metavar="PATH")
    plan.add_argument("--verbose", action="store_true", help="print a table per iteration")
    plan.set_defaults(func=_plan)
    for name, helptext in (("rollout", "run a policy in an env and print a summary table"),
                           ("demos", "collect BO-DDP demonstrations into an .npz dataset")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("env_id")
        p.add_argument("--policy", default="bo-ddp", help="bo-ddp or random")
        p.add_argument("--mode", default="feedback", choices=["open_loop", "feedback", "mpc"])
        p.add_argument("--episodes", type=int, default=1)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE", help="passed to gym.make (JSON values)")
        p.add_argument("--model", default=None, metavar="MODULE:CLASS",
                       help="your model, for BODDP-Task-v0 (passed to gym.make as model=)")
        if name == "rollout":
            p.add_argument("--render", default=None, metavar="OUT.gif|OUT.mp4")
            p.set_defaults(func=_rollout)
        else:
            p.add_argument("--out", required=True)
            p.add_argument("--randomize-start", action="store_true")
            p.set_defaults(func=_demos)
    rep = sub.add_parser("reproduce", help="reproduce the paper's tables and figures (and go past them)")
    rep.add_argument("targets", nargs="+", choices=["table1", "table2", "table3", "fig2", "fig3", "fig4", "pareto",
                                                    "beyond", "all"])
    rep.add_argument("--quick", action="store_true", help="reduced version (what CI runs)")
    rep.add_argument("--out", default="results")
    rep.set_defaults(func=_reproduce)
    tr = sub.add_parser("train", help="train an SB3 agent (or behaviour-clone BO-DDP) on an env")
    tr.add_argument("algo", choices=TRAIN_ALGOS,
                    help="sbx-*: the JAX implementations (optional extra `sbx`)")
    tr.add_argument("--env", required=True)
    tr.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE", help="env keyword (JSON value)")
    tr.add_argument("--wt-we", type=parse_ratio, default=None)
    tr.add_argument("--hyperparam", action="append", metavar="KEY=VALUE",
                    help="override a YAML hyperparameter of ppo/sac/td3 (JSON value), e.g. learning_rate=lin_3e-4 "
                         "or target_kl=0.02 (repeatable; recorded in the run's config.json)")
    tr.add_argument("--timesteps", type=int, default=100_000)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--out", required=True)
    tr.add_argument("--demos", default=None, help="demonstrations .npz (bc; seeds SAC/TD3 buffers)")
    tr.add_argument("--init-from", default=None, help="a BC run directory to initialize the policy from")
    tr.add_argument("--bc-policy", default="ppo", choices=["ppo", "sac", "td3", "sbx-sac", "sbx-td3", "sbx-tqc"],
                    help="the learner whose policy network BC fits (the one --init-from will seed)")
    tr.add_argument("--checkpoint-freq", type=int, default=None)
    tr.add_argument("--resume", action="store_true",
                    help="continue from OUT/resume (saved at every evaluation) to --timesteps in all")
    tr.add_argument("--tensorboard", action="store_true")
    tr.add_argument("--no-progress", action="store_true")
    tr.add_argument("--rounds", type=int, default=8, help="dagger: rounds after the BC round")
    tr.add_argument("--episodes-per-round", type=int, default=20, help="dagger: learner episodes labelled per round")
    tr.add_argument("--initial-episodes", type=int, default=None, help="dagger: expert episodes of round 0")
    tr.add_argument("--beta", type=float, default=0.5, help="dagger: expert mixing β (round i uses β^i)")
    tr.add_argument("--epochs", type=int, default=200, help="bc: fitting epochs; dagger: per round")
    tr.add_argument("--workers", type=int, default=1, help="dagger: labelling worker processes")
    tr.add_argument("--gain-weight", type=float, default=0.0,
                    help="dagger: weight of the planner's feedback gains as extra supervision (Sobolev; 0: off)")
    tr.add_argument("--rollout-noise", type=float, default=0.0,
                    help="dagger: process noise σ of the labelled rollouts (noise injection, DART; 0: off)")
    tr.add_argument("--fit-tube", type=float, default=0.0,
                    help="dagger: fit only labels whose planned cost-to-go is <= F x round 0's largest (0: all)")
    tr.add_argument("--warm-max-iter", type=int, default=None,
                    help="dagger: iteration limit of the warm-started labels (default: the cold solves' 1000)")
    tr.add_argument("--expert-weight", action="append", metavar="KEY=VALUE",
                    help="dagger: the labelling planner's cost weight w_e, w_t or w_f in place of the env's (a "
                         "smoothed expert, e.g. w_e=0.01 at --wt-we inf; repeatable)")
    tr.add_argument("--backend", default="local", choices=["local", "ray"], help="dagger: where labelling runs")
    tr.set_defaults(func=_train)
    ev = sub.add_parser("evaluate", help="evaluate a run directory on fixed and randomized starts")
    ev.add_argument("run_dir")
    ev.add_argument("--episodes", type=int, default=10)
    ev.add_argument("--json", default=None, metavar="PATH",
                    help="write {fixed, random}: episodes, return mean/std, J median/IQM, terminal error, success rate")
    ev.set_defaults(func=_evaluate)
    mi = sub.add_parser("minari", help="export demonstrations (bo-ddp demos) or a DAgger dataset.npz as a Minari dataset")
    mi.add_argument("source", help="the .npz file")
    mi.add_argument("--id", required=True, help="dataset id, e.g. boddp/car/bo-ddp-demos-v0")
    mi.add_argument("--env", required=True, help="the env id the data came from")
    mi.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE")
    mi.add_argument("--root", default=None, help="datasets directory (default: Minari's, $MINARI_DATASETS_PATH)")
    mi.set_defaults(func=_minari)
    cmp_ = sub.add_parser("compare", help="the RL-vs-BO-DDP sweep (experiments/rl_vs_ddp.py; options pass through)")
    cmp_.add_argument("rest", nargs=argparse.REMAINDER)
    cmp_.set_defaults(func=_compare)
    build = sub.add_parser("build", help="generate and compile the Taylor-flow kernels of a model")
    build.add_argument("model", help="car, quadcopter, cartpole or MODULE:CLASS")
    build.add_argument("--order", type=int, default=4)
    build.set_defaults(func=_build)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
