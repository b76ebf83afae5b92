"""The A2C step: the optimiser (clipping, Adam or RMSProp) and one update of parameters and statistics."""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sgd_jax.agents.a2c.config import A2CConfig
from sgd_jax.agents.a2c.losses import Batch, loss
from sgd_jax.agents.a2c.networks import ActorCritic, param_labels
from sgd_jax.agents.a2c.stats import RunningStats, update_stats


def _adaptive(cfg: A2CConfig) -> optax.GradientTransformation:
    if cfg.optimizer == "adam":
        return optax.adam(cfg.learning_rate, eps=cfg.optimizer_eps)
    return optax.rmsprop(cfg.learning_rate, decay=cfg.rmsprop_decay, eps=cfg.optimizer_eps)


def _clipped(cfg: A2CConfig, opt: optax.GradientTransformation) -> optax.GradientTransformation:
    if cfg.max_grad_norm > 0:
        return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), opt)
    return opt


class _AfterState(NamedTuple):
    count: jax.Array
    """Updates seen, saturating at the warm-up's length."""
    inner: Any


def after_updates(inner: optax.GradientTransformation, n: int) -> optax.GradientTransformation:
    """`inner`, but its first `n` updates are dropped: they return zero updates and leave `inner`'s state as it
    was, so that when it starts, it starts as if fresh (Adam's moments and bias correction from its first step)."""

    def init(params: Any) -> _AfterState:
        return _AfterState(count=jnp.zeros((), jnp.int32), inner=inner.init(params))

    def update(updates: Any, state: _AfterState, params: Any = None) -> tuple[Any, _AfterState]:
        new_updates, new_inner = inner.update(updates, state.inner, params)
        on = state.count >= n
        new_updates = jax.tree.map(lambda u: jnp.where(on, u, jnp.zeros_like(u)), new_updates)
        new_inner = jax.tree.map(lambda new, old: jnp.where(on, new, old), new_inner, state.inner)
        return new_updates, _AfterState(count=jnp.minimum(state.count + 1, n), inner=new_inner)

    return optax.GradientTransformation(init, update)


def zero_policy_gradients(n: int) -> optax.GradientTransformation:
    """For its first `n` updates, the policy's gradients (`param_labels` "policy") are set to 0, the value's pass;
    then everything passes. Before the clipping, so that the value's gradient is clipped by its own norm then."""

    def init(params: Any) -> jax.Array:
        del params
        return jnp.zeros((), jnp.int32)

    def update(updates: Any, count: jax.Array, params: Any = None) -> tuple[Any, jax.Array]:
        del params
        on = count >= n
        out = jax.tree.map(
            lambda u, label: u if label == "value" else jnp.where(on, u, jnp.zeros_like(u)),
            updates,
            param_labels(updates),
        )
        return out, jnp.minimum(count + 1, n)

    return optax.GradientTransformation(init, update)


def make_optimizer(cfg: A2CConfig) -> optax.GradientTransformation:
    """Gradient clipping to `max_grad_norm` (if > 0) followed by Adam or RMSProp.

    With `cfg.value_warmup_updates` = N > 0, for the first N updates the policy's gradients are zeroed before the
    clipping (`zero_policy_gradients`: the value's are clipped by their own norm) and the policy's Adam / RMSProp
    ignores them (`after_updates` over the policy's parameters, `networks.param_labels`): the critic learns alone
    and the policy starts from a fresh optimiser state. After the warm-up the chain is A2C's usual one, one global
    clipping over all gradients, then the same element-wise Adam / RMSProp (the policy's with its own step count)."""
    if cfg.value_warmup_updates <= 0:
        return _clipped(cfg, _adaptive(cfg))
    n = int(cfg.value_warmup_updates)
    split = optax.multi_transform({"policy": after_updates(_adaptive(cfg), n), "value": _adaptive(cfg)}, param_labels)
    return optax.chain(zero_policy_gradients(n), _clipped(cfg, split))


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
    """One A2C step on one unroll `batch` `[T, B]`: observation statistics first (as brax does; not with
    `cfg.obs_stats="freeze"`), then the gradient.

    Returns the new parameters, optimiser state and statistics, and scalar diagnostics (losses, grad norm).
    """
    obs_stats = learned.obs_stats
    if cfg.normalize_observations and cfg.obs_stats != "freeze" and jnp.issubdtype(batch.obs.dtype, jnp.floating):
        obs_stats = update_stats(obs_stats, batch.obs)
    grad_fn = jax.grad(functools.partial(loss, network=network, cfg=cfg), has_aux=True)
    grads, metrics = grad_fn(learned.params, obs_stats, batch, key)
    updates, opt_state = optimizer.update(grads, learned.opt_state, learned.params)
    params = optax.apply_updates(learned.params, updates)
    metrics["grad_norm"] = optax.tree.norm(grads)
    return Learned(params=params, opt_state=opt_state, obs_stats=obs_stats), metrics
