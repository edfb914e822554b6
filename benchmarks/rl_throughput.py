"""Training throughput of the learners: env steps per second of SB3 (PyTorch) against sbx (JAX), one thread.

    python benchmarks/rl_throughput.py [--env BODDP-Car-v0] [--reps 3] [--steps 2000] [--out results/rl_throughput]

What the comparison's compute plan rests on (issue 18: the sweep must fit a stated CPU budget, and SB3's
SAC is the slowest part of it). Each learner is built from the project's YAML hyperparameters (the same for
its SB3 and sbx versions; off-policy: one gradient step per env step) on the training env (planners.rl.setup.make_vec_env), warmed up past `learning_starts` and its JIT compilation,
then timed over --steps env steps of training (PPO: 16 × that, as its steps are cheap); the contenders run
interleaved, rep after rep, so that a noisy machine affects them alike, and the table reports the median.
The process pins itself to one core: with the XLA flags alone JAX's runtime still spread over a free
core (user time 1.24× wall, sbx's SAC 108 env steps/s unpinned against 71 pinned), and a sweep runs one
learner per core. Writes rl_throughput.json (with each learner's cost-setting hyperparameters as measured,
`settings`) and rl_throughput.md; `stale_settings` names the learners whose YAML entry has changed since.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PAIRS = [("ppo", None), ("sac", "sbx-sac"), ("td3", "sbx-td3"), (None, "sbx-tqc")]   # (SB3, sbx) of one algorithm
# the hyperparameters that set a learner's cost per env step (the rest change what it learns, not its speed)
COST_KEYS = ("n_envs", "n_steps", "n_epochs", "batch_size", "train_freq", "gradient_steps", "policy_kwargs")


def settings(algo: str, env_id: str) -> dict:
    """The cost-setting hyperparameters (COST_KEYS) of `algo`'s YAML entry for env_id today."""
    from planners.rl.setup import load_hyperparams

    hp = load_hyperparams(env_id, algo)[0]
    return {k: hp[k] for k in COST_KEYS if k in hp}


def describe(s: dict) -> str:
    """A settings dict in a table cell: "batch 128, 128×128" (PPO adds n_envs × n_steps, epochs)."""
    parts = []
    if "n_steps" in s:
        parts.append(f"{s.get('n_envs', 1)} × {s['n_steps']} steps, {s.get('n_epochs', 10)} epochs")
    if "batch_size" in s:
        parts.append(f"batch {s['batch_size']}")
    arch = (s.get("policy_kwargs") or {}).get("net_arch")
    if isinstance(arch, dict):
        parts.append(", ".join(f"{k} {'×'.join(map(str, v))}" for k, v in arch.items()))
    elif arch:
        parts.append("×".join(map(str, arch)))
    for k in ("train_freq", "gradient_steps"):
        if k in s:
            parts.append(f"{k} {s[k]}")
    return ", ".join(parts) or "—"


def stale_settings(result: dict) -> list[str]:
    """The learners of a throughput record whose cost-setting hyperparameters differ from the YAML's today
    (or were not recorded): their rates describe settings the project no longer trains with."""
    recorded = result.get("settings", {})
    return [n for n in result["steps_per_s"] if recorded.get(n) != settings(n, result["env_id"])]


def build(algo: str, env_id: str, seed: int = 0):
    """The learner of `algo` with the YAML's hyperparameters on its training env, and the steps it needs
    before it learns (off-policy: learning_starts)."""
    from planners.rl.setup import load_hyperparams, make_vec_env
    from planners.rl.train import _build_model

    hp, env_cfg = load_hyperparams(env_id, algo)
    venv = make_vec_env(env_id, env_cfg, int(hp.get("n_envs", 1)), seed, training=True, normalize=hp.get("normalize"))
    return _build_model(algo, venv, hp, seed, None), int(hp.get("learning_starts", 0))


def measure(model, steps: int) -> float:
    """Env steps per second of `steps` more training steps."""
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="BODDP-Car-v0")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps per rep (PPO: 16×)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "rl_throughput")
    parser.add_argument("--algos", nargs="+", help="only these learners (default: every SB3 and sbx one)")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    try:
        import sbx  # noqa: F401
        names = [a for pair in PAIRS for a in pair if a is not None]
    except ImportError:
        print("sbx is not installed (pip install -e '.[sbx]'): SB3 only")
        names = [a for a, _ in PAIRS if a is not None]
    if args.algos:
        unknown = sorted(set(args.algos) - set(names))
        if unknown:
            parser.error(f"--algos: {unknown} not among the measurable learners {names}")
        names = [n for n in names if n in args.algos]
    models = {}
    for name in names:
        model, starts = build(name, args.env)
        model.learn(starts + max(args.steps // 10, 64))   # past learning_starts and the first (JIT) updates
        models[name] = model
    rates = {name: [] for name in names}
    for rep in range(args.reps):
        for name in names:
            steps = 16 * args.steps if name == "ppo" else args.steps
            rates[name].append(measure(models[name], steps))
        print(f"rep {rep + 1}/{args.reps}: " + ", ".join(f"{n} {rates[n][-1]:.0f}" for n in names), flush=True)
    result = {"env_id": args.env, "date": time.strftime("%Y-%m-%d"), "reps": args.reps, "steps": args.steps,
              "steps_per_s": {n: {"median": float(np.median(r)), "all": r} for n, r in rates.items()},
              "settings": {n: settings(n, args.env) for n in names}}
    write(result, args.out)
    return result


def write(result: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "rl_throughput.json").write_text(json.dumps(result, indent=1))
    med = {n: r["median"] for n, r in result["steps_per_s"].items()}
    lines = [f"Training throughput on {result['env_id']}, one core (pinned), measured {result['date']} "
             f"(`python benchmarks/rl_throughput.py`): env steps per second, median of {result['reps']} interleaved "
             "reps, the project's YAML hyperparameters as they were then (off-policy: one gradient step per env step; "
             "an algorithm's SB3 and sbx learners share their entry).", "",
             "| algorithm | SB3 (PyTorch) | sbx (JAX) | sbx / SB3 | settings measured |", "|---|---:|---:|---:|---|"]
    recorded = result.get("settings", {})
    for sb3, jax in PAIRS:
        a = med.get(sb3) if sb3 else None
        b = med.get(jax) if jax else None
        label = (sb3 or jax.split("-", 1)[1]).upper()
        cell = (lambda v: f"{v:.0f}" if v is not None else "—")
        ratio = f"{b / a:.2f}×" if a and b else "—"
        entry = recorded.get(sb3) or recorded.get(jax)
        lines.append(f"| {label} | {cell(a)} | {cell(b)} | {ratio} | {describe(entry) if entry else 'not recorded'} |")
    (out / "rl_throughput.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
