"""Sample efficiency and compute of trained runs (issue 18.5): normalized score against env steps and against
CPU-seconds, per learner, with BO-DDP as the reference line; the plateau criterion and the CPU-hours of each run.

    python experiments/sample_efficiency.py results/rl/car/1/ppo results/dagger/car-1 --reference 7.33517 \
        [--mpc 7.33517] [--out results/sample_efficiency/car-1]

Each argument is a learner directory holding seed_* run directories (or one run directory). An SB3 run
(PPO/SAC/TD3: evaluations.npz and result.json of planners.rl.train) gives J from the paper's start at every
evaluation, the env steps of each, and CPU-seconds = its training process CPU time (`train_cpu_s`, recorded by
runs trained since 2026-12-21; else its training wall time, one thread, which a loaded machine inflates)
attributed to the evaluations in proportion to their steps; a DAgger run (rounds.json) gives J after every round against the
labels so far (each label is one visited env step) and CPU-seconds = the planner's label seconds plus the
fits so far (their process CPU time where the run recorded it, since 2026-12-22; else the solver's own clock
and the fits' wall time, one thread). The normalized score is J*/J with J* = --reference (BO-DDP's J from the paper's start; 1 at
the planner's optimum). Per learner the figure shows the median over seeds with the interquartile band;
the table lists the runs, the final score (median and range), the plateau criterion of
planners.rl.stats.plateau on each run's J curve, and the CPU-hours. Writes efficiency.json, efficiency.md
and efficiency.png.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np


def read_run(run: Path) -> dict:
    """{steps, J, cpu_s, algo, seed, cpu_total_s} of one run directory (SB3 or DAgger)."""
    result = json.loads((run / "result.json").read_text()) if (run / "result.json").exists() else {}
    if (run / "rounds.json").exists():
        from planners.rl.dagger import rounds_curve

        rounds = json.loads((run / "rounds.json").read_text())
        steps, J = rounds_curve(rounds)
        process = all("expert_process_cpu_s" in r and "fit_cpu_s" in r for r in rounds)
        if process:   # the labels' and fits' process CPU time (runs started since 2026-12-22)
            cpu = np.array([r["expert_process_cpu_s"] for r in rounds]) + np.cumsum([r["fit_cpu_s"] for r in rounds])
        else:
            cpu = np.array([r["expert_cpu_s"] for r in rounds]) + np.cumsum([r.get("fit_s", 0.0) for r in rounds])
        return {"run": str(run), "algo": "dagger", "seed": result.get("seed"), "steps": steps, "J": J, "cpu_s": cpu,
                "cpu_total_s": float(cpu[-1]), "timed_by": "process" if process else "labels",
                "finished": bool(result)}
    if not (run / "evaluations.npz").exists():
        raise ValueError(f"{run} has neither rounds.json (DAgger) nor evaluations.npz (an SB3 run)")
    with np.load(run / "evaluations.npz") as ev:
        steps = ev["timesteps"].astype(np.float64)
        J = -ev["results"].mean(axis=1)
    config = json.loads((run / "config.json").read_text()) if (run / "config.json").exists() else {}
    total_steps, seconds, timed_by = result.get("timesteps"), *training_seconds(result)
    if total_steps and seconds:
        cpu = seconds * steps / total_steps
    else:   # an unfinished run: no training time yet
        cpu = np.full_like(steps, np.nan)
    return {"run": str(run), "algo": config.get("algo", run.parent.name), "seed": config.get("seed"), "steps": steps,
            "J": J, "cpu_s": cpu, "cpu_total_s": float(seconds) if seconds else math.nan, "timed_by": timed_by,
            "finished": bool(result)}


def training_seconds(result: dict) -> tuple[float | None, str | None]:
    """The CPU-seconds of an SB3 run's training from its result.json and how they were timed: the process CPU
    time of every segment ("process"; train_cpu_known) where the run recorded it, else its training wall time
    ("wall": a one-thread run's CPU time plus whatever a loaded machine or a pause added); (None, None) when
    the run has not finished."""
    if result.get("train_cpu_known") and result.get("train_cpu_s"):
        return float(result["train_cpu_s"]), "process"
    if result.get("train_wall_s"):
        return float(result["train_wall_s"]), "wall"
    return None, None


def read_learner(path: Path, finished_only: bool = False) -> list[dict]:
    """The runs of a learner directory (its seed_* subdirectories, or the directory itself); with
    finished_only those that have finished (result.json) only."""
    seeds = sorted(p for p in path.glob("seed_*") if p.is_dir())
    runs = [read_run(p) for p in (seeds or [path])
            if ((p / "rounds.json").exists() or (p / "evaluations.npz").exists())
            and (not finished_only or (p / "result.json").exists())]
    if not runs:
        raise ValueError(f"no run with an evaluation curve under {path}")
    return runs


def _band(x_runs: list[np.ndarray], y_runs: list[np.ndarray], grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """(median, lower quartile, upper quartile, runs counted) over runs of y read step-wise (the last
    evaluation so far) onto grid, each run counted only up to where it trained (stats.reached), as the
    sweep's learning-curve median is: a run's final score is not carried past its end, and past the shortest
    run's end the statistics are of fewer runs (counted < len(x_runs); the figure draws them dashed)."""
    from planners.rl.stats import latest_at, reached

    Y = np.full((len(x_runs), grid.size), np.nan)
    for i, (x, y) in enumerate(zip(x_runs, y_runs)):
        ok = np.isfinite(x)
        if ok.any():
            Y[i] = np.where(reached(x[ok], grid), latest_at(x[ok], np.asarray(y)[ok], grid), np.nan)
    with np.errstate(all="ignore"):
        med, lo, hi = (np.nanpercentile(Y, q, axis=0) if np.isfinite(Y).any() else np.full(grid.size, np.nan)
                       for q in (50, 25, 75))
    return med, lo, hi, np.isfinite(Y).sum(axis=0)


def summarize(learners: dict, reference: float) -> list[dict]:
    from planners.rl.stats import normalized_score, plateau

    rows = []
    for name, runs in learners.items():
        finals = [float(normalized_score(r["J"][-1:], reference)[0]) for r in runs]
        flats = [plateau(r["steps"], r["J"])["flat"] for r in runs]
        cpu = [r["cpu_total_s"] for r in runs]
        rows.append({"learner": name, "runs": len(runs), "finished": sum(r["finished"] for r in runs),
                     "final_score_median": float(np.median(finals)), "final_score_min": float(np.min(finals)),
                     "final_score_max": float(np.max(finals)), "flat": int(sum(f is True for f in flats)),
                     "steps_max": float(max(r["steps"][-1] for r in runs)),
                     "cpu_hours": float(np.nansum(cpu) / 3600), "cpu_known": int(np.sum(np.isfinite(cpu))),
                     "timed_by": {k: n for k in ("process", "wall", "labels")
                                  if (n := sum(r["timed_by"] == k for r in runs))}})
    return rows


def _timed_by(counts: dict, runs: int) -> str:
    """'process' when every run was timed so, else the counts ('process 2, wall 3')."""
    if len(counts) == 1 and sum(counts.values()) == runs:
        return next(iter(counts))
    return ", ".join(f"{k} {n}" for k, n in counts.items()) or "-"


def write(learners: dict, rows: list[dict], reference: float, mpc: float | None, out: Path) -> None:
    from matplotlib.ticker import FuncFormatter, NullFormatter

    from planners.plotting import pyplot, save_figure
    from planners.rl.stats import normalized_score

    out.mkdir(parents=True, exist_ok=True)
    record = {"reference_J": reference, "mpc_J": mpc, "learners": rows,
              "runs": {name: [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in runs]
                       for name, runs in learners.items()}}
    (out / "efficiency.json").write_text(json.dumps(record, indent=1, default=float))
    lines = [f"Normalized score J*/J from the paper's start (J* = {reference:.6g}, BO-DDP's plan), per learner over its "
             "runs: the final score (median, range), how many runs pass the plateau criterion (every evaluation of "
             "the last 20 % of training within 2 % of the final one), the env steps and the CPU-hours spent, "
             "and how they were timed: *process*, the training's process CPU time (SB3 runs trained since "
             "2026-12-21; DAgger's labels and fits in runs started since 2026-12-22); *wall*, the training wall "
             "time of a one-thread run (a loaded machine inflates it); *labels*, DAgger's label seconds by the "
             "solver's own clock plus the fits' (one-thread wall time too).", "",
             "| learner | runs (finished) | final score: median [min, max] | flat | env steps | CPU-hours | timed by |",
             "|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        cpu = f"{r['cpu_hours']:.2f}" + ("" if r["cpu_known"] == r["runs"] else f" ({r['cpu_known']} runs known)")
        lines.append(f"| {r['learner']} | {r['runs']} ({r['finished']}) | {r['final_score_median']:.3f} "
                     f"[{r['final_score_min']:.3f}, {r['final_score_max']:.3f}] | {r['flat']} of {r['runs']} | "
                     f"{r['steps_max']:.3g} | {cpu} | {_timed_by(r['timed_by'], r['runs'])} |")
    total = sum(r["cpu_hours"] for r in rows)
    lines += ["", f"CPU-hours in these runs: {total:.2f}."]
    (out / "efficiency.md").write_text("\n".join(lines) + "\n")
    plt = pyplot()
    fig = plt.figure(figsize=(12, 5.1))
    grid_spec = fig.add_gridspec(2, 2, height_ratios=[1, 0.13])   # the bottom row: one legend for both panels
    axes = [fig.add_subplot(grid_spec[0, 0]), fig.add_subplot(grid_spec[0, 1])]
    for name, runs in learners.items():
        for ax, key in zip(axes, ("steps", "cpu_s")):
            xs = [r[key] for r in runs]
            finite = np.concatenate([x[np.isfinite(x) & (x > 0)] for x in xs])   # a seeded run's step-0
            if finite.size == 0:                                                   # evaluation is off a log axis
                continue
            grid = np.geomspace(finite.min(), finite.max(), 200)
            ys = [normalized_score(r["J"], reference) for r in runs]
            med, lo, hi, counted = _band(xs, ys, grid)
            final = next(r["final_score_median"] for r in rows if r["learner"] == name)   # a score near 0 is
            every = counted == len(runs)                                                   # on the axis
            line, = ax.plot(np.where(every, grid, np.nan), med,
                            label=f"{name} ({len(runs)} runs; final score {final:.3g})")
            if not every.all():   # past the shortest run's end (or before a run's first evaluation): fewer runs
                some = ~every                            # dashed from where the solid line ends
                some[1:] |= ~every[:-1]
                some[:-1] |= ~every[1:]
                ax.plot(np.where(some & (counted > 0), grid, np.nan), med, color=line.get_color(), ls="--", lw=1)
            ax.fill_between(grid, lo, hi, color=line.get_color(), alpha=0.2)
    for ax, xlabel in zip(axes, ("env steps (DAgger: labels)", "CPU-seconds (DAgger: planner labels + fits)")):
        ax.axhline(1.0, color="k", ls="--", lw=1, label="BO-DDP plan (J*)")
        if mpc is not None:
            ax.axhline(reference / mpc, color="k", ls=":", lw=1, label="BO-DDP MPC")
        ax.set_xscale("log")
        low, high = ax.get_xlim()   # matplotlib labels every minor tick of a span under two decades, and they
        ax.xaxis.set_minor_formatter(FuncFormatter(_minor_label) if math.log10(high / low) < 1.5   # overlap
                                     else NullFormatter())
        ax.set_ylim(0, 1.1)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("normalized score J*/J (paper's start)")
        ax.grid(alpha=0.3)
    # one legend for both panels, below them: inside either it covered a band (the quadcopter's DAgger CPU band)
    legend_ax = fig.add_subplot(grid_spec[1, :])
    legend_ax.axis("off")
    legend_ax.legend(*axes[0].get_legend_handles_labels(), loc="center", ncol=3, fontsize=8, frameon=False)
    axes[0].set_title("sample efficiency: median over runs, interquartile band (dashed: not every run reached there)",
                      fontsize=9)
    axes[1].set_title("compute efficiency")
    save_figure(fig, out / "efficiency.png")


def _minor_label(value: float, _pos: int) -> str:
    """A log axis' minor tick label at 2 and 5 times a power of ten (``"200"``, ``"5e+04"``), none elsewhere."""
    if value <= 0:
        return ""
    mantissa = value / 10.0 ** math.floor(math.log10(value))
    return f"{value:g}" if round(mantissa) in (2, 5) and abs(mantissa - round(mantissa)) < 1e-6 else ""


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("learners", nargs="+", type=Path, help="learner directories (seed_* inside) or run directories")
    parser.add_argument("--reference", type=float, required=True, help="BO-DDP's J from the paper's start (J*)")
    parser.add_argument("--mpc", type=float, default=None, help="BO-DDP MPC's J from the paper's start (a reference line)")
    parser.add_argument("--out", type=Path, default=Path("results/sample_efficiency"))
    parser.add_argument("--finished-only", action="store_true", help="leave out runs still training (no result.json)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.reference) and args.reference > 0):
        parser.error(f"--reference must be a finite J > 0, got {args.reference}")
    learners = {}
    for path in args.learners:
        try:
            runs = read_learner(path, args.finished_only)
        except ValueError as err:
            parser.error(str(err))
        algo = runs[0]["algo"]
        learners[algo if path.name == algo else f"{algo} ({path.name})"] = runs
    rows = summarize(learners, args.reference)
    write(learners, rows, args.reference, args.mpc, args.out)
    print((args.out / "efficiency.md").read_text())
    return rows


if __name__ == "__main__":
    main()
