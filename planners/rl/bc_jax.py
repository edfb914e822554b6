"""Behaviour cloning for sbx's (JAX) actors: the twin of `planners.rl.train.fit_policy` for the sbx learners.

Why: sbx's SAC trains faster per core than SB3's (benchmarks/rl_throughput.py), and the BC-seeded SAC is
one of the comparison's costliest contenders (issue 18.3's compute budget). The fit is the PyTorch one's: the actor's deterministic action (SAC/TQC: tanh of the
Gaussian mean, the distribution's mode; TD3: the actor's output) regressed on the demonstrations'
normalized actions (M, m+1) by mean squared error, Adam with its step size cosine-annealed from `lr` to 0,
minibatches in the same numpy-seeded order; observations normalized with the data's own statistics.
Gain supervision (Sobolev) is PyTorch-only.
"""
from __future__ import annotations

import numpy as np

# sbx learners whose actor returns a distribution (its mode is the deterministic action) / an action
DISTRIBUTION_ACTORS = ("sbx-sac", "sbx-tqc")
DETERMINISTIC_ACTORS = ("sbx-td3",)


def _deterministic(algo: str):
    """(actor apply_fn, params, x) → the deterministic normalized action, (B, m+1)."""
    if algo in DISTRIBUTION_ACTORS:
        return lambda apply_fn, params, x: apply_fn(params, x).mode()
    if algo in DETERMINISTIC_ACTORS:
        return lambda apply_fn, params, x: apply_fn(params, x)
    raise ValueError(f"no sbx actor for {algo!r}; one of {DISTRIBUTION_ACTORS + DETERMINISTIC_ACTORS}")


def predicted_actions(model, algo: str, x: np.ndarray) -> np.ndarray:
    """The sbx model's deterministic normalized actions (B, m+1) for normalized observations x (B, d)."""
    state = model.policy.actor_state
    return np.asarray(_deterministic(algo)(state.apply_fn, state.params, np.asarray(x, dtype=np.float32)))


def fit_actor(model, algo: str, venv, obs: np.ndarray, acts: np.ndarray, epochs: int, lr: float, seed: int,
              batch: int = 256, decay: bool = True) -> list[float]:
    """Regress the sbx actor's deterministic action on `acts` (normalized, (M, m+1)) at `obs` (raw, (M, d)):
    `venv`'s observation statistics are set to the data's, frozen; the fitted weights replace the actor's in
    `model` (TD3: its target actor's too), with a fresh optimizer state. Returns the per-epoch last-batch
    losses, like fit_policy."""
    import jax
    import jax.numpy as jnp
    import optax

    venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = obs.mean(0), obs.var(0) + 1e-8, len(obs)
    x = jnp.asarray(venv.normalize_obs(obs), dtype=jnp.float32)
    y = jnp.asarray(np.clip(acts, -1, 1), dtype=jnp.float32)
    state = model.policy.actor_state
    act = _deterministic(algo)
    steps = epochs * ((len(x) + batch - 1) // batch)
    tx = optax.adam(optax.cosine_decay_schedule(lr, max(steps, 1)) if decay else lr)
    params, opt_state = state.params, tx.init(state.params)

    @jax.jit
    def update(params, opt_state, xb, yb):
        loss, grads = jax.value_and_grad(lambda p: jnp.mean((act(state.apply_fn, p, xb) - yb) ** 2))(params)
        updates, opt_state = tx.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss

    losses = []
    rng = np.random.default_rng(seed)
    for _ in range(epochs):
        perm = rng.permutation(len(x))
        for i in range(0, len(x), batch):
            idx = perm[i:i + batch]
            params, opt_state, loss = update(params, opt_state, x[idx], y[idx])
        losses.append(float(loss))
    set_actor(model, params)
    return losses


def set_actor(model, params) -> None:
    """Put actor weights into an sbx model (its actor optimizer restarts; TD3's target actor gets them too)."""
    state = model.policy.actor_state
    new = state.replace(params=params, opt_state=state.tx.init(params))
    if hasattr(new, "target_params"):
        new = new.replace(target_params=params)
    model.policy.actor_state = new


def copy_actor(model, bc_model, bc_dir) -> None:
    """Seed `model`'s actor with a BC run's (`bc_model`, loaded from `bc_dir`): the architectures must match."""
    import jax

    own, theirs = model.policy.actor_state.params, bc_model.policy.actor_state.params
    shapes = (lambda tree: jax.tree_util.tree_map(lambda a: tuple(a.shape), tree))
    if jax.tree_util.tree_structure(own) != jax.tree_util.tree_structure(theirs) or shapes(own) != shapes(theirs):
        raise ValueError(f"the BC policy of {bc_dir} ({shapes(theirs)}) does not match this learner's actor "
                         f"({shapes(own)}): clone with the learner's own network (the same YAML entry)")
    set_actor(model, theirs)
