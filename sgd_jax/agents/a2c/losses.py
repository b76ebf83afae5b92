"""A2C's advantages (n-step or GAE) and the actor-critic loss. Shapes: T = unroll length, B = envs (one seed).

Advantages (`compute_advantages`), for step t of an unroll with reward r_t, value V(s_t) and V(s'_t) of the *real*
next observation s'_t (the episode's last observation where it ended):

    delta_t = r_t + gamma * (1 - term_t) * V(s'_t) - V(s_t)
    A_t     = delta_t + gamma * lambda * (1 - done_t) * A_{t+1},     A_T = 0,     target_t = A_t + V(s_t)

where term_t marks a termination (success or failure: no bootstrap) and done_t any episode end (termination or
time-limit truncation: the recursion stops, since step t+1 belongs to the next episode). A truncated step therefore
bootstraps V(s'_t) of its real last observation. lambda = 1 gives A3C's n-step returns bootstrapped at the end of
the unroll; lambda < 1 gives GAE(lambda).

Loss (`loss_terms`), means over [T, B]:

    L = -mean(stop_grad(A_t) * log pi(a_t | s_t)) + value_coef * 0.5 * mean((target_t - V(s_t))^2)
        - entropy_coef * mean(H[pi(. | s_t)])

A method may choose the policy term's advantages itself (`Batch.policy_advantage`, from its reward_fn's `advantage`
attribute, see `sgd_jax.core.types`): A_t of the policy term is then `reward_scale * policy_advantage_t` (still
standardised with `normalize_advantages`), while the value targets stay the GAE targets above; without one, as for
every method that has no such attribute, the loss is exactly the one above.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from sgd_jax.agents.a2c.config import A2CConfig
from sgd_jax.agents.a2c.networks import ActorCritic, NetworkOutput
from sgd_jax.agents.a2c.stats import RunningStats, forward


@struct.dataclass
class _GAEInput:
    delta: jax.Array
    """[B] TD error of one step."""
    continues: jax.Array
    """[B] 1 - done: whether the next step belongs to the same episode."""


def _gae_step(next_advantage: jax.Array, step: _GAEInput, *, decay: float) -> tuple[jax.Array, jax.Array]:
    """One step of the reverse recursion A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}."""
    advantage = step.delta + decay * step.continues * next_advantage
    return advantage, advantage


def compute_advantages(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminations: jax.Array,
    dones: jax.Array,
    *,
    discount: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """GAE(lambda) advantages and value targets by a reverse `lax.scan` (see the module docstring).

    Args:
      rewards: r_t `[T, B]`.
      values: V(s_t) `[T, B]`.
      next_values: V(s'_t) `[T, B]` of the real next observation (the last observation where an episode ended).
      terminations: `[T, B]` 1 where the episode terminated at step t (no bootstrap), else 0.
      dones: `[T, B]` 1 where the episode ended at step t (termination or truncation), else 0.
      discount: gamma.
      gae_lambda: lambda (1.0: n-step returns).

    Returns:
      (advantages `[T, B]`, value targets `[T, B]`), float32.
    """
    shapes = {a.shape for a in (rewards, values, next_values, terminations, dones)}
    if len(shapes) != 1 or len(rewards.shape) != 2:
        raise ValueError(f"advantage inputs must all be [T, B], got shapes {sorted(shapes)}")
    f32 = jnp.float32
    delta = rewards.astype(f32) + discount * (1.0 - terminations.astype(f32)) * next_values - values
    steps = _GAEInput(delta=delta, continues=1.0 - dones.astype(f32))
    body = functools.partial(_gae_step, decay=discount * gae_lambda)
    _, advantages = jax.lax.scan(body, jnp.zeros_like(delta[0]), steps, reverse=True)
    return advantages, advantages + values


@struct.dataclass
class Batch:
    """One unroll of one seed, what the A2C update needs. Leading dims `[T, B]`."""

    obs: jax.Array
    """s_t `[T, B, *obs_shape]`."""
    next_obs: jax.Array
    """s'_t `[T, B, *obs_shape]`: the real next observation (the episode's last one where it ended)."""
    raw_action: jax.Array
    """The policy's raw sample `[T, B, A]` (int32 `[T, B]` for a categorical policy)."""
    reward: jax.Array
    """The training reward r_t `[T, B]` (what the method's reward_fn gave)."""
    termination: jax.Array
    """`[T, B]` 1 where the episode terminated (no bootstrap)."""
    done: jax.Array
    """`[T, B]` 1 where the episode ended (termination or truncation)."""
    policy_advantage: jax.Array | None = None
    """`[T, B]`, or None: the advantages the method gives the policy term instead of GAE's (in reward units: times
    `reward_scale`, as the rewards are); the value targets stay GAE's. None (the default): A2C's own advantages."""


@struct.dataclass
class LossTerms:
    """The loss and its parts (scalars)."""

    total: jax.Array
    policy: jax.Array
    """-mean(A * log pi)."""
    value: jax.Array
    """0.5 * mean((target - V)^2), before `value_coef`."""
    entropy: jax.Array
    """mean(H[pi]), before `entropy_coef`."""


def loss_terms(
    output: NetworkOutput,
    raw_action: jax.Array,
    advantages: jax.Array,
    targets: jax.Array,
    entropy_key: jax.Array,
    cfg: A2CConfig,
    *,
    policy_advantages: jax.Array | None = None,
) -> LossTerms:
    """The A2C loss from network outputs `[T, B]`, actions, advantages `[T, B]` and value targets `[T, B]`.

    `policy_advantages` `[T, B]`, if given, replace `advantages` in the policy term. Advantages and targets are
    treated as constants (gradients are stopped).
    """
    advantages = jax.lax.stop_gradient(advantages)
    targets = jax.lax.stop_gradient(targets)
    if policy_advantages is not None:
        advantages = jax.lax.stop_gradient(policy_advantages)
    if cfg.normalize_advantages:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    policy = -jnp.mean(advantages * output.dist.log_prob(raw_action))
    value = 0.5 * jnp.mean(jnp.square(targets - output.value))
    entropy = jnp.mean(output.dist.entropy(entropy_key))
    total = policy + cfg.value_coef * value - cfg.entropy_coef * entropy
    return LossTerms(total=total, policy=policy, value=value, entropy=entropy)


def loss(
    params: Any,
    obs_stats: RunningStats,
    batch: Batch,
    key: jax.Array,
    *,
    network: ActorCritic,
    cfg: A2CConfig,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The A2C loss of one unroll `batch` `[T, B]` and its diagnostics (scalars)."""
    output = forward(network, params, obs_stats, batch.obs, cfg)
    next_values = jax.lax.stop_gradient(forward(network, params, obs_stats, batch.next_obs, cfg).value)
    rewards = batch.reward * cfg.reward_scale
    advantages, targets = compute_advantages(
        rewards,
        jax.lax.stop_gradient(output.value),
        next_values,
        batch.termination,
        batch.done,
        discount=cfg.discount,
        gae_lambda=cfg.gae_lambda,
    )
    override = None if batch.policy_advantage is None else batch.policy_advantage * cfg.reward_scale
    terms = loss_terms(output, batch.raw_action, advantages, targets, key, cfg, policy_advantages=override)
    metrics = {
        "loss/total": terms.total,
        "loss/policy": terms.policy,
        "loss/value": terms.value,
        "entropy": terms.entropy,
        "value_mean": jnp.mean(output.value),
        "advantage_mean": jnp.mean(advantages),
        "advantage_std": jnp.std(advantages),
        "target_mean": jnp.mean(targets),
    }
    if override is not None:
        metrics["policy_advantage_mean"] = jnp.mean(override)
        metrics["policy_advantage_std"] = jnp.std(override)
    return terms.total, metrics
