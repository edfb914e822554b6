"""The paper's Table I: roll out a quadcopter control sequence and compute F, F_z, F_zz at every step.

Quadcopter, N = 200, τ = 50 ms, p = 4, a fixed random control sequence in [600, 650]. Contenders run
side by side in one process, one thread each; symbolic build and JIT compilation are excluded from
the timings and reported separately. Usage: python benchmarks/derivatives.py [--reps 31] [--out results/paper]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bo_ddp_gym import RK4Flow, TaylorFlow  # noqa: E402
from bo_ddp_gym.integrators.build import vector_field_source  # noqa: E402
from bo_ddp_gym.models import Quadcopter  # noqa: E402

N, TAU, ORDER = 200, 0.05, 4
PAPER = {"Taylor (paper)": 2.81, "RK4 + JAX (paper)": 45.26, "RK4 + finite differences (paper)": 126.89}


def problem():
    model = Quadcopter()
    U = np.random.default_rng(0).uniform(600.0, 650.0, (N, 4))
    return model, U, np.full(N, TAU)


def taylor_contender(backend: str, control_features: bool = True):
    model, U, T = problem()
    flow = TaylorFlow(model, ORDER, backend=backend, control_features=control_features)

    def run():
        X = flow.rollout(model.x_start, U, T)
        return flow.derivatives(X[:-1], U, T)

    return run


def fd_contender():
    """RK4 + central finite differences, vectorized over all steps and perturbations in one batch."""
    model, U, T = problem()
    rk4 = RK4Flow(model)
    n, m = model.n, model.m
    nz = n + m + 1
    pairs = [(a, b) for a in range(nz) for b in range(a, nz)]

    def run():
        X = rk4.rollout(model.x_start, U, T)
        Z = np.concatenate([X[:-1], U, T[:, None]], axis=1)  # (N, nz)
        h = 1e-4 * np.maximum(1.0, np.abs(Z))
        E = np.eye(nz)
        deltas = [E[a] for a in range(nz)] + [-E[a] for a in range(nz)]
        for a, b in pairs:
            deltas += [E[a] + E[b], E[a] - E[b], -E[a] + E[b], -E[a] - E[b]]
        D = np.array(deltas)  # (P, nz)
        Zp = (Z[:, None, :] + D[None] * h[:, None, :]).reshape(-1, nz)
        Fp = rk4._step_checked(Zp[:, :n], Zp[:, n:n + m], np.maximum(Zp[:, -1], 0.0)).reshape(N, len(D), n)
        Fz = (Fp[:, :nz] - Fp[:, nz:2 * nz]).transpose(0, 2, 1) / (2 * h[:, None, :])
        Fzz = np.zeros((N, n, nz, nz))
        for p, (a, b) in enumerate(pairs):
            q = 2 * nz + 4 * p
            v = (Fp[:, q] - Fp[:, q + 1] - Fp[:, q + 2] + Fp[:, q + 3]) / (4 * h[:, a] * h[:, b])[:, None]
            Fzz[:, :, a, b] = Fzz[:, :, b, a] = v
        return X[1:], Fz, Fzz

    return run


def _rk4_generic(f, x, u, h):
    k1 = f(x, u)
    k2 = f(x + 0.5 * h * k1, u)
    k3 = f(x + 0.5 * h * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def torch_contender():
    import torch
    from torch.func import jacfwd, vmap

    torch.set_num_threads(1)
    model, U, T = problem()
    ns: dict = {"np": torch}
    exec(vector_field_source(model), ns)
    raw, n = ns["f"], model.n

    def f(x, u):
        vals = raw(*x.unbind(-1), *u.unbind(-1))
        return torch.stack([v if torch.is_tensor(v) else torch.full_like(x[..., 0], float(v)) for v in vals], -1)

    def step(z):
        return _rk4_generic(f, z[:n], z[n:-1], z[-1])

    d1 = vmap(jacfwd(step))
    d2 = vmap(jacfwd(jacfwd(step)))
    Ut, Tt = torch.tensor(U, dtype=torch.float64), torch.tensor(T, dtype=torch.float64)
    x0 = torch.tensor(model.x_start, dtype=torch.float64)

    def run():
        with torch.no_grad():
            xs = [x0]
            for k in range(N):
                xs.append(_rk4_generic(f, xs[-1], Ut[k], Tt[k]))
            X = torch.stack(xs)
            Z = torch.cat([X[:-1], Ut, Tt[:, None]], 1)
            return X[1:].numpy(), d1(Z).numpy(), d2(Z).numpy()

    return run


def jax_contender():
    """The jitted JAX contender in float64 — inside jax.enable_x64 contexts only (setup and every call), so
    that the process's JAX stays float32 for everything else (a global jax_enable_x64 broke sbx's learners
    in the same test process)."""
    import jax
    import jax.numpy as jnp

    with jax.enable_x64(True):
        model, U, T = problem()
        ns: dict = {"np": jnp}
        exec(vector_field_source(model), ns)
        raw, n = ns["f"], model.n

        def f(x, u):
            vals = raw(*[x[i] for i in range(n)], *[u[j] for j in range(model.m)])
            return jnp.stack([jnp.asarray(v, dtype=jnp.float64) for v in vals])

        def step(z):
            return _rk4_generic(f, z[:n], z[n:-1], z[-1])

        def scan_body(x, ut):
            xn = _rk4_generic(f, x, ut[:-1], ut[-1])
            return xn, xn

        UT = jnp.asarray(np.concatenate([U, T[:, None]], 1))
        x0 = jnp.asarray(model.x_start)

        @jax.jit
        def everything(x0, UT):
            _, Xn = jax.lax.scan(scan_body, x0, UT)
            X = jnp.concatenate([x0[None], Xn])
            Z = jnp.concatenate([X[:-1], UT], 1)
            return Xn, jax.vmap(jax.jacfwd(step))(Z), jax.vmap(jax.jacfwd(jax.jacfwd(step)))(Z)

    def run():
        with jax.enable_x64(True):   # ~2 µs per call against the ~ms the contender takes
            out = everything(x0, UT)
            jax.block_until_ready(out)
        return out

    return run


def first_build_seconds() -> float:
    """Symbolic build + C compile of the quadcopter at p = 4 in a fresh cache, in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        code = ("import time; t = time.perf_counter(); from bo_ddp_gym import TaylorFlow; "
                "from bo_ddp_gym.models import Quadcopter; f = TaylorFlow(Quadcopter(), 4); "
                "assert f.built_now; print(time.perf_counter() - t)")
        env = dict(os.environ, BODDP_CACHE_DIR=tmp)
        return float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                    check=True).stdout.split()[-1])


def cached_load_seconds() -> float:
    code = ("import time; t = time.perf_counter(); from bo_ddp_gym import TaylorFlow; "
            "from bo_ddp_gym.models import Quadcopter; f = TaylorFlow(Quadcopter(), 4); "
            "assert not f.built_now; print(time.perf_counter() - t)")
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout.split()[-1])


def time_interleaved(runs: dict, reps: dict) -> dict[str, list[float]]:
    """Time the contenders round-robin (one repetition of each in turn), so that a noisy neighbour on
    this shared machine slows all of them alike; each is warmed up first (JIT compilation, caches)."""
    for run in runs.values():
        run()
    times: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(max(reps.values())):
        for name, run in runs.items():
            if r < reps[name]:
                t0 = time.perf_counter()
                run()
                times[name].append(time.perf_counter() - t0)
    return times


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=31, help="repetitions of the fast contenders")
    parser.add_argument("--min-reps", type=int, default=10, help="repetitions of the slow ones (at least)")
    parser.add_argument("--out", type=Path, default=Path("results/paper"))
    parser.add_argument("--skip-build", action="store_true", help="do not time the first build")
    args = parser.parse_args(argv)

    TaylorFlow(Quadcopter(), ORDER)  # make sure the cache is warm before timing loads
    contenders = {
        "Taylor, compiled C (ours)": (taylor_contender, ("c",), args.reps),
        "Taylor, compiled C, differentiated in u (ours)": (taylor_contender, ("c", False), args.reps),
        "Taylor, numpy reference (ours)": (taylor_contender, ("numpy",), max(args.min_reps, args.reps // 3)),
        "RK4 + central FD (numpy, vectorized)": (fd_contender, (), max(args.min_reps, args.reps // 3)),
        "RK4 + torch.func (jacfwd, vmap)": (torch_contender, (), max(args.min_reps, args.reps // 3)),
        "RK4 + jax.jit(vmap(jacfwd(jacfwd)))": (jax_contender, (), args.reps),
    }
    runs, reps = {}, {}
    for name, (factory, fargs, n_reps) in contenders.items():
        try:
            runs[name], reps[name] = factory(*fargs), n_reps
        except ImportError as err:
            print(f"{name}: skipped ({err})")
    times = time_interleaved(runs, reps)
    rows, reference = {}, None
    for name, run in runs.items():
        ts, n_reps = times[name], reps[name]
        F, Fz, Fzz = (np.asarray(a) for a in run())
        if reference is None:
            reference = (F, Fz, Fzz)
        rel = float(np.linalg.norm(Fzz - reference[2]) / np.linalg.norm(reference[2]))
        rows[name] = {"median_s": float(np.median(ts)), "min_s": float(np.min(ts)), "reps": n_reps,
                      "rel_diff_Fzz_vs_taylor": rel}
        print(f"{name:40s} median {np.median(ts) * 1e3:9.2f} ms   min {np.min(ts) * 1e3:9.2f} ms   "
              f"(n={n_reps}, |ΔF_zz|/|F_zz| vs Taylor {rel:.1e})")
    base = rows["Taylor, compiled C (ours)"]["median_s"]
    for r in rows.values():
        r["ratio_to_taylor_c"] = r["median_s"] / base
    result = {"problem": {"model": "quadcopter", "N": N, "tau": TAU, "order": ORDER}, "rows": rows,
              "paper_seconds": PAPER, "cached_load_s": cached_load_seconds()}
    if not args.skip_build:
        result["first_build_s"] = first_build_seconds()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table1.json").write_text(json.dumps(result, indent=2))
    lines = ["| method | median [ms] | min [ms] | × Taylor C |", "|---|---:|---:|---:|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['median_s'] * 1e3:.2f} | {r['min_s'] * 1e3:.2f} | {r['ratio_to_taylor_c']:.1f} |")
    for name, s in PAPER.items():
        lines.append(f"| {name}, 3.8 GHz i7 | {s * 1e3:.0f} | | |")
    md = "\n".join(lines)
    (args.out / "table1.md").write_text(md + "\n")
    print()
    print(md)
    print(f"\ncached load {result['cached_load_s']:.2f} s", end="")
    print(f", first build (symbolic + C compile) {result['first_build_s']:.1f} s" if "first_build_s" in result else "")
    return result


if __name__ == "__main__":
    main()
