"""A2C, the synchronous A3C: advantages (n-step or GAE), the actor-critic loss, the optimiser, observation statistics.

Everything here is a pure function of arrays; the rollout that produces a `Batch` and the loop around it live in
`sgd_jax/train.py`. Shapes: T = unroll length, B = envs (one seed; seeds are vmapped outside).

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
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sgd_jax.networks import ActorCritic, NetworkOutput

OPTIMIZERS = ("adam", "rmsprop")


@dataclasses.dataclass(frozen=True)
class A2CConfig:
    """A2C hyperparameters (one seed)."""

    num_envs: int = 64
    """Parallel envs per seed (vmapped; sharded over devices when there are several)."""
    unroll_length: int = 5
    """Env steps per env between two updates (A3C's t_max)."""
    discount: float = 0.99
    """Discount gamma."""
    gae_lambda: float = 0.95
    """GAE lambda; 1.0 gives A3C's n-step returns."""
    learning_rate: float = 3e-4
    """Optimiser step size."""
    optimizer: str = "adam"
    """"adam" or "rmsprop" (A3C's, decay `rmsprop_decay`)."""
    rmsprop_decay: float = 0.99
    """RMSProp's squared-gradient decay (A3C's alpha)."""
    optimizer_eps: float = 1e-5
    """Epsilon of Adam / RMSProp."""
    max_grad_norm: float = 0.5
    """Gradients are clipped to this global norm (0 disables clipping)."""
    value_coef: float = 0.5
    """Weight of the value loss 0.5 * (target - V)^2."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before the advantages."""
    normalize_observations: bool = True
    """Normalise state observations with running mean and variance (pixel observations are scaled to [0, 1])."""
    obs_clip: float = 10.0
    """Normalised observations are clipped to [-obs_clip, obs_clip]."""
    normalize_advantages: bool = False
    """Standardise the advantages of each batch (mean 0, std 1) in the policy loss."""

    def validate(self, prefix: str = "a2c") -> None:
        """Raises ValueError naming the field (`a2c.FIELD`) of an impossible setting."""
        for name in ("num_envs", "unroll_length"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"{prefix}.{name} must be positive, got {getattr(self, name)}")
        for name in ("learning_rate", "optimizer_eps", "obs_clip"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{prefix}.{name} must be positive, got {getattr(self, name)}")
        for name in ("discount", "gae_lambda", "rmsprop_decay"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(f"{prefix}.{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("max_grad_norm", "value_coef", "entropy_coef"):
            if float(getattr(self, name)) < 0:
                raise ValueError(f"{prefix}.{name} must be >= 0, got {getattr(self, name)}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"{prefix}.optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")


# --------------------------------------------------------------------------------------------------------------
# Observation statistics (running mean and variance, as brax's `running_statistics`)


@struct.dataclass
class RunningStats:
    """Running mean and variance of observations `[obs_dim]` (Chan et al.'s parallel update)."""

    count: jax.Array
    """Number of observations seen, float32 `[]`."""
    mean: jax.Array
    """Mean, float32 `[*obs_shape]`."""
    m2: jax.Array
    """Sum of squared deviations from the mean, float32 `[*obs_shape]`."""


def init_stats(obs_shape: tuple[int, ...]) -> RunningStats:
    """Empty statistics for observations of shape `obs_shape`."""
    zeros = jnp.zeros(obs_shape, jnp.float32)
    return RunningStats(count=jnp.zeros((), jnp.float32), mean=zeros, m2=zeros)


def update_stats(stats: RunningStats, obs: jax.Array) -> RunningStats:
    """Adds observations `[..., *obs_shape]` (any leading dims) to `stats`."""
    x = obs.reshape((-1,) + stats.mean.shape).astype(jnp.float32)
    n = jnp.asarray(x.shape[0], jnp.float32)
    batch_mean = jnp.mean(x, axis=0)
    batch_m2 = jnp.sum(jnp.square(x - batch_mean), axis=0)
    count = stats.count + n
    delta = batch_mean - stats.mean
    mean = stats.mean + delta * (n / count)
    m2 = stats.m2 + batch_m2 + jnp.square(delta) * (stats.count * n / count)
    return RunningStats(count=count, mean=mean, m2=m2)


def normalize(stats: RunningStats, obs: jax.Array, clip: float) -> jax.Array:
    """(obs - mean) / std, clipped to [-clip, clip]; `obs` `[..., *obs_shape]`. Identity-like before any update."""
    var = stats.m2 / jnp.maximum(stats.count, 1.0)
    std = jnp.sqrt(jnp.maximum(var, 1e-6))
    std = jnp.where(stats.count > 1.0, std, jnp.ones_like(std))
    return jnp.clip((obs - stats.mean) / std, -clip, clip)


def forward(
    network: ActorCritic, params: Any, obs_stats: RunningStats, obs: jax.Array, cfg: A2CConfig
) -> NetworkOutput:
    """The actor-critic on raw observations `[..., *obs_shape]` (state vectors normalised with `obs_stats`)."""
    if cfg.normalize_observations and jnp.issubdtype(obs.dtype, jnp.floating):
        obs = normalize(obs_stats, obs, cfg.obs_clip)
    return network.apply(params, obs)


# --------------------------------------------------------------------------------------------------------------
# Advantages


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


# --------------------------------------------------------------------------------------------------------------
# Loss and update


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
) -> LossTerms:
    """The A2C loss from network outputs `[T, B]`, actions, advantages `[T, B]` and value targets `[T, B]`.

    Advantages and targets are treated as constants (gradients are stopped).
    """
    advantages = jax.lax.stop_gradient(advantages)
    targets = jax.lax.stop_gradient(targets)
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
    terms = loss_terms(output, batch.raw_action, advantages, targets, key, cfg)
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
    return terms.total, metrics


def make_optimizer(cfg: A2CConfig) -> optax.GradientTransformation:
    """Gradient clipping to `max_grad_norm` (if > 0) followed by Adam or RMSProp."""
    if cfg.optimizer == "adam":
        opt = optax.adam(cfg.learning_rate, eps=cfg.optimizer_eps)
    else:
        opt = optax.rmsprop(cfg.learning_rate, decay=cfg.rmsprop_decay, eps=cfg.optimizer_eps)
    if cfg.max_grad_norm > 0:
        return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), opt)
    return opt


@struct.dataclass
class Learned:
    """What an A2C update changes."""

    params: Any
    opt_state: Any
    obs_stats: RunningStats


def update(
    learned: Learned,
    batch: Batch,
    key: jax.Array,
    *,
    network: ActorCritic,
    optimizer: optax.GradientTransformation,
    cfg: A2CConfig,
) -> tuple[Learned, dict[str, jax.Array]]:
    """One A2C step on one unroll `batch` `[T, B]`: observation statistics first (as brax does), then the gradient.

    Returns the new parameters, optimiser state and statistics, and scalar diagnostics (losses, grad norm).
    """
    obs_stats = learned.obs_stats
    if cfg.normalize_observations and jnp.issubdtype(batch.obs.dtype, jnp.floating):
        obs_stats = update_stats(obs_stats, batch.obs)
    grad_fn = jax.grad(functools.partial(loss, network=network, cfg=cfg), has_aux=True)
    grads, metrics = grad_fn(learned.params, obs_stats, batch, key)
    updates, opt_state = optimizer.update(grads, learned.opt_state, learned.params)
    params = optax.apply_updates(learned.params, updates)
    metrics["grad_norm"] = optax.tree.norm(grads)
    return Learned(params=params, opt_state=opt_state, obs_stats=obs_stats), metrics
