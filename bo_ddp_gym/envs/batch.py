"""One environment step's semantics, written over a batch of K envs.

`TimedControlEnv` (K = 1) and `TimedControlVectorEnv` (K envs, one compiled flow call per step) both
call these functions, so the reward, rule (11), clipping, noise, shaping, termination and divergence
logic exists once. Shapes: states (K, n), actions (K, m+1) = [u, τ], targets (K, n), step counts (K,).
"""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
from gymnasium import spaces

from bo_ddp_gym.tasks import Task

DIVERGENCE_PENALTY = 1e6
COLLISION_PENALTY = 1e4   # added to the step's cost and the terminal cost at the collision state (task obstacles)
COLLISION_TOL = 1e-6      # a collision: ‖p − center‖² − r² < −COLLISION_TOL (the planner's feasibility tolerance)
DIVERGENCE_LIMIT = 1e6
RESET_OPTIONS = ("randomize_start", "state", "target", "obstacles")


def action_box(task: Task) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The physical action box [u_lower, 0] … [u_upper, τ_max] (float64) and the slack that float32
    rounding of its bounds needs before an action counts as clipped."""
    low = np.concatenate([task.u_lower, [0.0]])
    high = np.concatenate([task.u_upper, [task.tau_max]])
    return low, high, 1e-6 * np.maximum(1.0, np.abs(high))


def single_spaces(task: Task, layout_dims: tuple[int, int] | None = None) -> tuple[spaces.Box, spaces.Box]:
    """(action space, observation space) of one env: float32 boxes, the observation [x, x − x*, left], and
    with randomized obstacles (layout_dims = (J obstacles, d position states)) per obstacle [c − p, r]."""
    low, high, _ = action_box(task)
    n = task.n
    obs_high = np.concatenate([np.full(2 * n, np.inf), [1.0]]).astype(np.float32)
    obs_low = np.concatenate([np.full(2 * n, -np.inf), [0.0]]).astype(np.float32)
    if layout_dims is not None:
        J, d = layout_dims
        obs_high = np.concatenate([obs_high, np.full(J * (d + 1), np.inf, dtype=np.float32)])
        obs_low = np.concatenate([obs_low, np.tile(np.r_[np.full(d, -np.inf), 0.0], J).astype(np.float32)])
    return (spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32),
            spaces.Box(obs_low, obs_high, dtype=np.float32))


def check_actions(action, low: np.ndarray, high: np.ndarray, slack: np.ndarray,
                  num_envs: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Validated actions clipped to the box [low, high], as (K, m+1) float64, and per env whether the
    action lay outside the box by more than `slack` (float32 rounding of the bounds).

    num_envs None: one env's action of shape (m+1,); else a batch (num_envs, m+1), and errors name the
    env index. Raises TypeError for non-real dtypes, ValueError for wrong shapes and NaN/inf."""
    raw = np.asarray(action)
    name = "action" if num_envs is None else "actions"
    if raw.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be an array of real numbers, got dtype {raw.dtype}: {action!r}")
    a = raw.astype(np.float64)
    shape = low.shape if num_envs is None else (num_envs,) + low.shape
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape} ([u..., tau]{'' if num_envs is None else ' per env'}), "
                         f"got {a.shape}")
    a = a.reshape(-1, low.size)
    finite = np.isfinite(a).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        where = "" if num_envs is None else f" (env {i}: actions[{i}])"
        raise ValueError(f"{name} must be finite{where}, got {a[i] if num_envs is not None else a[0]}")
    clipped = ((a < low - slack) | (a > high + slack)).any(axis=1)
    return np.minimum(np.maximum(a, low), high), clipped


def observations(states: np.ndarray, targets: np.ndarray, k: np.ndarray, horizon: int,
                 layout_features: np.ndarray | None = None) -> np.ndarray:
    """[x, x − x_target, steps left / N] per env, float32, shape (K, 2n+1); with randomized obstacles their
    entries (layouts.Layouts.features, (K, J·(d+1))) follow."""
    left = (horizon - np.asarray(k)) / horizon
    parts = [states, states - targets, left.reshape(-1, 1)]
    if layout_features is not None:
        parts.append(layout_features)
    return np.concatenate(parts, axis=1).astype(np.float32)


def observation_state_jacobian(n: int, layout_indices: list | None = None, obstacles: int = 0) -> np.ndarray:
    """∂ observation / ∂ x of `observations` (obs_dim, n): I for x, I for x − x_target, 0 for the steps left,
    and with randomized obstacles −1 on the position states for each c − p entry, 0 for each radius."""
    rows = [np.eye(n), np.eye(n), np.zeros((1, n))]
    for _ in range(obstacles):
        d = len(layout_indices)
        rel = np.zeros((d + 1, n))
        rel[np.arange(d), layout_indices] = -1.0
        rows.append(rel)
    return np.concatenate(rows, axis=0)


def distances(states: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """‖x − x_target‖ per env, (K,)."""
    d = states - targets
    return np.sqrt(np.einsum("ki,ki->k", d, d))


@dataclasses.dataclass
class Transition:
    """The outcome of one step of K envs. states: the new states (a diverged env keeps its old one)."""

    states: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    diverged: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    energy: np.ndarray
    collided: np.ndarray | None = None   # (K,) bool: the new state lies inside one of the task's obstacles


def advance(task: Task, flow, states: np.ndarray, actions: np.ndarray, k_next: np.ndarray, targets: np.ndarray,
            noise: np.ndarray, draw: Callable[[np.ndarray], np.ndarray], shaping: str | None,
            layouts=None) -> Transition:
    """One step of eq. (8) for K envs from validated, clipped actions (K, m+1).

    τ ≤ τ_min becomes 0 (rule 11); x⁺ = F(x, u, τ) in one call of the flow for the whole batch; process
    noise σ·sqrt(τ)·ε on the envs that move (draw(moving) returns ε, (K, n), only those rows are used);
    reward −(w_e·(u−u_ref)ᵀ(u−u_ref)·τ + w_t·τ), and −w_f·‖x_N − x_target‖² at step N (k_next = N), plus
    the potential shaping Φ(x⁺) − Φ(x) with Φ = −w_f·‖x − x_target‖², Φ = 0 at the terminal state. A
    non-finite state or one beyond ±DIVERGENCE_LIMIT ends that env with −DIVERGENCE_PENALTY. A step state
    inside an obstacle (the task's, or each env's own in `layouts`, a layouts.Layouts) ends that env with
    COLLISION_PENALTY."""
    u = actions[:, :-1]
    tau = task.apply_tau_rule(actions[:, -1])
    x_next = flow._step_checked(states, np.ascontiguousarray(u), tau)
    if np.any(noise > 0):
        moving = tau > 0
        if moving.any():
            eps = draw(moving)
            x_next = np.where(moving[:, None], x_next + noise * np.sqrt(tau)[:, None] * eps, x_next)
    energy = task.energy(u, tau)
    stage = task.w_e * energy + task.w_t * tau
    diverged = ~np.isfinite(x_next).all(axis=1) | (np.abs(x_next).max(axis=1) > DIVERGENCE_LIMIT)
    if diverged.any():  # a diverged env keeps its old state; its reward is the penalty
        x_next = np.where(diverged[:, None], states, x_next)
    terminal = k_next >= task.horizon
    d_next = x_next - targets
    cost_next = task.w_f * np.einsum("ki,ki->k", d_next, d_next)
    reward = -stage - np.where(terminal, cost_next, 0.0)
    if shaping == "potential":
        d = states - targets
        reward = reward + (np.where(terminal, 0.0, -cost_next) + task.w_f * np.einsum("ki,ki->k", d, d))
    collided = np.zeros(len(x_next), dtype=bool)
    if task.obstacles:  # a step state inside an obstacle ends the episode: the cost so far, the terminal cost
        clear = task.clearances(x_next) if layouts is None else layouts.clearances(x_next)  # there, and the penalty
        collided = ~diverged & (clear < -COLLISION_TOL).any(axis=1)
        reward = np.where(collided, -stage - cost_next - COLLISION_PENALTY, reward)
    reward = np.where(diverged, -DIVERGENCE_PENALTY, reward)
    return Transition(states=x_next, reward=reward, terminated=terminal | diverged | collided, diverged=diverged, u=u,
                      tau=tau, energy=energy, collided=collided)


def _check_magnitude(name: str, x: np.ndarray) -> None:
    """States beyond the divergence limit end an episode at once (and overflow the float32 observation)."""
    big = np.abs(x) > DIVERGENCE_LIMIT
    if np.any(big):
        i = int(np.argmax(big))
        raise ValueError(f"{name} must lie within ±{DIVERGENCE_LIMIT:g} (the divergence limit), got {name}[{i}] = {x[i]:g}")


def state_option(task: Task, name: str, value, default: np.ndarray) -> np.ndarray:
    """A validated state given as a reset option (shape (n,), finite, within the divergence limit)."""
    if value is None:
        return default.copy()
    arr = np.array(value, dtype=np.float64)
    if arr.shape != (task.n,):
        raise ValueError(f"options['{name}'] must have shape ({task.n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"options['{name}'] must be finite, got {arr}")
    _check_magnitude(f"options['{name}']", arr)
    return arr


def check_reset_options(options) -> dict:
    """The reset options as a dict, with unknown keys and a non-boolean randomize_start rejected."""
    if options is not None and not isinstance(options, dict):
        raise TypeError(f"options must be a dict or None, got {type(options).__name__}: {options!r}")
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; known: {sorted(RESET_OPTIONS)}")
    if "randomize_start" in options and not isinstance(options["randomize_start"], (bool, np.bool_)):
        raise TypeError(f"options['randomize_start'] must be True or False, got {options['randomize_start']!r}")
    return options


def initial_state(task: Task, options: dict, randomize_default: bool, rng_factory) -> tuple[np.ndarray, np.ndarray]:
    """(start state, target) of a new episode from checked reset options: options['state'], else a draw
    from the uniform box x_start ± start_spread when randomizing (rng_factory() gives the env's
    generator, asked for only then), else x_start; the target is options['target'] or the task's."""
    target = state_option(task, "target", options.get("target"), task.x_target)
    if options.get("state") is not None:
        state = state_option(task, "state", options["state"], task.x_start)
    elif options.get("randomize_start", randomize_default):
        spread = task.start_spread
        state = task.x_start + rng_factory().uniform(-spread, spread, task.n)
    else:
        state = task.x_start.copy()
    return state, target


def check_construction(task: Task, noise, randomize_start) -> np.ndarray:
    """The per-state noise σ (n,) from a scalar or (n,) value, after checking the env's arguments."""
    n = task.n
    sigma = np.asarray(noise)
    if sigma.dtype.kind not in "fiu":
        raise TypeError(f"noise must be a real number or array, got {noise!r}")
    if sigma.ndim > 1 or (sigma.ndim == 1 and sigma.shape != (n,)):
        raise ValueError(f"noise must be a scalar or have shape ({n},) (one sigma per state), got shape {sigma.shape}")
    sigma = np.broadcast_to(sigma.astype(np.float64), (n,)).copy()
    if not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
        raise ValueError(f"noise must be finite and >= 0, got {noise!r}")
    if not isinstance(randomize_start, (bool, np.bool_)):
        raise TypeError(f"randomize_start must be True or False, got {randomize_start!r}")
    for name, x in (("start", task.x_start), ("target", task.x_target)):
        _check_magnitude(name, x)
    return sigma
