"""When a warm-started BO-DDP solve is to be checked against a cold one: the guard of DAgger's labels and MPC's re-plans.

A plan warm-started from the previous plan (shifted by the step taken and rolled out from the new state,
planners.realtime.warm_start_nominal) is cheap and almost always as good as a cold solve, but it can be
trapped: it converges to the local minimum the previous plan sat in, which from the new state can be far
worse (at w_t/w_e = ∞ a plan that misses the target, J up to 16× a cold solve's). WarmCheck says from the
two plans alone when that may have happened; the caller then solves cold from the state and keeps the
better plan (`better`). Used by planners.rl.dagger.expert_label (every label, on by default) and by
planners.policy.BODDPPolicy's MPC (mpc_check, off by default).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class WarmCheck:
    """When a warm-started plan is checked against a cold solve from its state: its J rose above the
    cost-to-go the previous plan predicted (its J less the stage cost paid since) by more than `cost_rise`
    (relative), or its terminal error ‖x_N − x_target‖ exceeds both `terminal_error` and `terminal_growth` ×
    the previous plan's. Either is what a warm start trapped in a worse local minimum looks like; the cold
    plan is kept when its J is lower (`better`).

    Measured on DAgger's labels by experiments/label_check.py (results/dagger/label_check: noisy expert
    rollouts, every other step perturbed by 0.3 of the action range as a poor learner would move; warm
    labels without the check, each beside a cold solve): on the car at w_t/w_e = ∞ (w_e = 0, bang-bang
    controls) 14 of 500 warm labels were trapped (J more than 1e-3 above the cold solve's, up to 16×) in 2
    traps that the chain of warm starts kept step after step; on the quadcopter at 199 one trap held 48 of
    100 labels (up to 5.8e4×); on the car at 1 none of 300. These defaults flag the first state of each of
    these traps, on 6-8 % of the labels, and of the quadcopter's at 0 (where warm solves from perturbed
    states fail outright: 90 of 100 labels of the unchecked chain, J up to 6e10×). They miss the
    quadcopter's at ∞: its trapped warm plans still reach the target, only up to 34 % slower, and their J
    never rose by 10 % (80 of 100 labels). An absolute terminal-error test alone does not do: the
    quadcopter's plans at 199 end ~0.1 from the target (BO-DDP's own terminal errors), so it would check
    every label there. On MPC's re-plans (benchmarks/mpc.py's `full+check`, results/mpc/check, 20
    noise seeds at σ 0.01 and 0.03) it fires on 2-6 % of the car's, under 1 % of the quadcopter's at 199
    and 11-17 % of its at ∞, where it lowers closed-loop J by ~14 %."""

    cost_rise: float = 0.1
    terminal_error: float = 1e-3
    terminal_growth: float = 10.0

    def __post_init__(self):
        for name in ("cost_rise", "terminal_error", "terminal_growth"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"WarmCheck.{name} must be a finite number > 0, got {value!r}")

    def cost_rose(self, J, J_previous, paid):
        """The cost signal: J above (1 + cost_rise) × the cost-to-go predicted from the previous plan,
        max(J_previous − paid, 0); scalars or arrays (experiments/label_check.py applies it to an aggregate)."""
        return J > (1.0 + self.cost_rise) * np.maximum(J_previous - paid, 0.0)

    def fires(self, plan, previous, paid: float) -> bool:
        """Whether `plan` (warm-started from `previous`, after paying stage cost `paid`) is to be checked."""
        return bool(self.cost_rose(plan.cost, previous.cost, paid)
                    or plan.terminal_error > max(self.terminal_error, self.terminal_growth * previous.terminal_error))


def better(warm, cold) -> tuple[object, bool]:
    """(plan, replaced): the cold plan where its J is lower than the warm one's, unless that would trade a
    feasible plan for an infeasible one (a constrained plan's `violation` > 1e-6; plans without obstacles
    have none and are compared by J alone); replaced says whether the cold plan was taken."""
    feasible_cold, feasible_warm = (not (getattr(p, "violation", math.nan) > 1e-6) for p in (cold, warm))
    if cold.cost < warm.cost and (feasible_cold or not feasible_warm):
        return cold, True
    return warm, False
