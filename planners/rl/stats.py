"""Statistics for comparing learners and the planner (one module every experiment uses).

Point estimates and intervals that a claim can rest on (Agarwal et al., "Deep RL at the edge of the
statistical precipice", NeurIPS 2021, and their rliable library): the interquartile mean (IQM) over runs,
stratified-bootstrap confidence intervals, performance profiles and the probability of improvement, and
Wilson intervals for success rates. Scores here are normalized J*/J (1 = the planner's optimum, higher is
better, 0 for a diverged episode), so that tasks with different cost scales can be pooled.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats as _st


def iqm(values) -> float:
    """The interquartile mean: the mean of the middle 50 % (scipy's trim_mean at 25 %)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        raise ValueError("iqm of an empty sample")
    return float(_st.trim_mean(v, 0.25))


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval for a binomial proportion (well-behaved at 0 % and 100 %)."""
    if n <= 0:
        raise ValueError(f"n must be >= 1, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n={n}], got {successes}")
    z = _st.norm.ppf(0.5 + confidence / 2)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends (round-off gives ±1e-17)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return float(lo), float(hi)


def normalized_score(J, J_star) -> np.ndarray:
    """J*/J elementwise (1 at the planner's optimum, → 0 as J grows; 0 where J is not finite or ≤ 0)."""
    J = np.asarray(J, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.asarray(J_star, dtype=np.float64) / J
    return np.where(np.isfinite(s) & (J > 0), s, 0.0)


def interval_estimates(scores: dict, reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> dict:
    """{name: {"iqm", "iqm_low", "iqm_high", "median", "mean"}} from scores {name: array (runs, tasks)},
    with rliable's stratified bootstrap (tasks are strata) for the IQM interval."""
    from rliable import library as rly
    from rliable import metrics

    arrays = {k: np.atleast_2d(np.asarray(v, dtype=np.float64)) for k, v in scores.items()}
    np.random.seed(seed)  # rliable draws from numpy's global generator
    point, ci = rly.get_interval_estimates(arrays, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps,
                                           confidence_interval_size=confidence)
    return {k: {"iqm": float(point[k][0]), "iqm_low": float(ci[k][0, 0]), "iqm_high": float(ci[k][1, 0]),
                "median": float(np.median(arrays[k])), "mean": float(np.mean(arrays[k]))} for k in arrays}


def mann_whitney_improvement(x: np.ndarray, y: np.ndarray, tie_tol: float = 1e-9) -> float:
    """P(X_m > Y_m) averaged over tasks m: rliable.metrics.probability_of_improvement's estimate (the
    Mann-Whitney U of each task's runs over n_x·n_y, ties counted half), vectorized. rliable's calls scipy
    once per task, and its bootstrap calls that once per resample: with 50 random starts as tasks and 2000
    resamples, 100,000 scipy calls per pair of contenders (~2 min each here), where this takes ~50 ms.
    Scores closer than tie_tol count as ties: the planner's open loop, feedback and MPC reach the same
    optimum on the nominal plant to round-off (J*/J = 1 ± 1e-12), which an exact comparison would call
    "better" at every start (P = 1). x (runs_x, tasks), y (runs_y, tasks)."""
    diff = np.asarray(x, dtype=np.float64)[:, None, :] - np.asarray(y, dtype=np.float64)[None, :, :]
    return float(np.mean(np.mean((diff > tie_tol) + 0.5 * (np.abs(diff) <= tie_tol), axis=(0, 1))))


def probability_of_improvement(x, y, reps: int = 2000, seed: int = 0) -> dict:
    """P(X > Y) over runs (rliable's Mann-Whitney estimate, averaged over tasks, mann_whitney_improvement)
    with rliable's stratified-bootstrap interval; x, y arrays (runs, tasks) of normalized scores."""
    from rliable import library as rly

    pair = {"x,y": (np.atleast_2d(np.asarray(x, dtype=np.float64)), np.atleast_2d(np.asarray(y, dtype=np.float64)))}
    np.random.seed(seed)
    point, ci = rly.get_interval_estimates(pair, mann_whitney_improvement, reps=reps)
    low, high = np.ravel(ci["x,y"])
    return {"p": float(np.ravel(point["x,y"])[0]), "low": float(low), "high": float(high)}


def performance_profile(scores: dict, taus: np.ndarray) -> dict:
    """{name: fraction of (run, task) scores > τ for each τ}: the score distribution (rliable's profile
    without its bootstrap)."""
    return {k: np.array([(np.asarray(v) > t).mean() for t in taus]) for k, v in scores.items()}


def latest_at(t: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """A learning curve read step-wise: at each step of `at`, y at the latest evaluation t ≤ that step (t
    increasing), NaN before the first; past the last evaluation its value stays. Shapes (n,), (n,), (k,) → (k,)."""
    t, y, at = np.asarray(t, dtype=np.float64), np.asarray(y, dtype=np.float64), np.asarray(at, dtype=np.float64)
    idx = np.searchsorted(t, at, side="right") - 1
    return np.where(idx >= 0, y[np.clip(idx, 0, None)], np.nan)


def reached(t: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Which steps of `at` a run whose evaluations are at `t` (increasing) trained to: those up to its last
    evaluation and 5 % of its evaluation interval past it, so that runs of one budget whose ends differ by
    n_envs rounding (a few hundred steps) count together to the last. Shapes (n,), (k,) -> bool (k,)."""
    t, at = np.asarray(t, dtype=np.float64), np.asarray(at, dtype=np.float64)
    end = t[-1] + 0.05 * (float(np.median(np.diff(t))) if t.size > 1 else 0.0)
    return at <= end


def plateau(timesteps, J, fraction: float = 0.2, tol: float = 0.02) -> dict:
    """Issue 18's plateau criterion on a learning curve of J (lower is better) over env steps, read strictly:
    every evaluation of the last `fraction` of training lies within `tol` (relative) of the final one. (The
    issue's wording — the best evaluation of the tail within 2 % of the final one — alone would pass a curve
    that is still improving, whose final point is its best.) A run that fails was stopped while still
    improving or oscillating, and its budget must be raised. "best_near_final" is the issue's wording read
    literally (the tail's best evaluation within `tol` of the final one), reported beside the verdict.
    A tail of one evaluation (the final one alone) cannot show a plateau: "flat" and "best_near_final" are
    then None, not True."""
    t, j = np.asarray(timesteps, dtype=np.float64), np.asarray(J, dtype=np.float64)
    if t.size == 0 or t.shape != j.shape:
        raise ValueError(f"timesteps and J must be non-empty and of one shape, got {t.shape} and {j.shape}")
    tail = j[t >= t[-1] - fraction * t[-1]]
    final = float(j[-1])
    spread = float(np.max(np.abs(tail - final)) / abs(final)) if final != 0 else 0.0
    best = float(np.min(tail))
    near = (final - best) / abs(final) <= tol if final != 0 else True
    enough = tail.size >= 2
    return {"flat": bool(spread <= tol) if enough else None, "final": final, "best_in_tail": best,
            "spread": spread, "best_near_final": bool(near) if enough else None}
