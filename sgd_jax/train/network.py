"""The actor-critic a training config builds for a task, and its parameters' abstract shapes (nothing is run)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from envs_mjx.spec import obs_spec
from sgd_jax.agents import a2c
from sgd_jax.agents.a2c.networks import ActorCritic, make_network
from sgd_jax.train.config import TrainConfig


def policy_network(cfg: TrainConfig, env: Any) -> tuple[ActorCritic, jax.ShapeDtypeStruct]:
    """The run's `ActorCritic` for the unbatched task `env`, and one (frame-stacked) observation's shape and dtype."""
    obs = stacked_spec(obs_spec(env), cfg.frame_stack)
    network = make_network(
        cfg.network,
        obs_shape=tuple(obs.shape),
        action_size=env.action_size,
        num_actions=getattr(env, "num_actions", None),
    )
    return network, obs


def stacked_spec(obs: jax.ShapeDtypeStruct, k: int) -> jax.ShapeDtypeStruct:
    """One observation of `obs`'s spec after a stack of `k` frames on its last axis."""
    return jax.ShapeDtypeStruct((*obs.shape[:-1], obs.shape[-1] * k), obs.dtype)


def empty_stats(obs: jax.ShapeDtypeStruct) -> a2c.RunningStats:
    """A fresh normaliser: per feature for vector observations, one scalar for images (which are not normalised)."""
    return a2c.init_stats(obs.shape if len(obs.shape) == 1 else (1,))


def policy_template(network: ActorCritic, obs: jax.ShapeDtypeStruct) -> tuple[Any, a2c.RunningStats]:
    """Abstract (params, obs_stats) of one seed's policy: shapes and dtypes, traced from the network alone."""

    def fresh(key: jax.Array) -> tuple[Any, a2c.RunningStats]:
        return network.init(key, jnp.zeros(obs.shape, obs.dtype)), empty_stats(obs)

    return jax.eval_shape(fresh, jax.ShapeDtypeStruct((2,), jnp.uint32))
