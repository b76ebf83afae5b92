"""The registry of training rewards: a method name -> a factory of a pure `reward_fn(reward_params, transition)`.

The training loop (`sgd_jax/train.py`) calls, inside its jitted update, on the whole unroll:

    reward = reward_fn(reward_params, transition)       # transition leaves [T, B, ...] -> reward float32 [T, B]

`reward_params` is a pytree of arrays (a shaping model's parameters) or None; it is an argument of the jitted chunk,
never a constant closed over, so a new shaping model needs no recompilation. `transition` is a
`sgd_jax.train.Transition`: `obs`, `action`, `reward` (the task's sparse terminal reward), `done`, `truncation`,
`next_obs` (the real last observation where an episode ended) and `info` (the step's metrics, e.g.
`info["dense_reward"]`). A reward_fn must be elementwise over the leading dims.

A method is added by registering a factory, without touching the loop:

    def subgoal(cfg, env, **kw):            # cfg: the TrainConfig, env: the unbatched task, kw: --reward-kw K=V
        return reward_fn, reward_params
    REWARDS["subgoal"] = subgoal
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from sgd_jax.train import Transition

RewardFn = Callable[[Any, "Transition"], jax.Array]
RewardFactory = Callable[..., tuple[RewardFn, Any]]


def sparse_reward(reward_params: Any, transition: Transition) -> jax.Array:
    """The task's own reward: +1 on the step that reaches the goal, else 0 (`[...]`)."""
    del reward_params
    return transition.reward.astype(jnp.float32)


def dense_reward(reward_params: Any, transition: Transition) -> jax.Array:
    """The task's dense shaping signal `metrics["dense_reward"]` (`[...]`), used to train experts only."""
    del reward_params
    return transition.info["dense_reward"].astype(jnp.float32)


def _step_metrics(env: Any) -> set[str]:
    """Names of the metrics one step of `env` reports (by `jax.eval_shape`, nothing is run)."""
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    return set(jax.eval_shape(env.reset, key).metrics)


def sparse(cfg: Any, env: Any, **kw: Any) -> tuple[RewardFn, None]:
    """Factory of the `sparse` method (no parameters, no options)."""
    if kw:
        raise ValueError(f"method 'sparse' takes no reward options, got {sorted(kw)}")
    return sparse_reward, None


def dense(cfg: Any, env: Any, **kw: Any) -> tuple[RewardFn, None]:
    """Factory of the `dense` method; checks that the task reports `metrics["dense_reward"]`."""
    if kw:
        raise ValueError(f"method 'dense' takes no reward options, got {sorted(kw)}")
    if "dense_reward" not in _step_metrics(env):
        raise ValueError(f"method 'dense' needs a task with metrics['dense_reward']; {type(env).__name__} has none")
    return dense_reward, None


def subgoal(cfg: Any, env: Any, **kw: Any) -> tuple[RewardFn, Any]:
    """Factory of the `subgoal` method (eq:extreward); see `sgd_jax.subgoal_rewards.subgoal` for its options."""
    from sgd_jax import subgoal_rewards

    return subgoal_rewards.subgoal(cfg, env, **kw)


def subgoal_svdd(cfg: Any, env: Any, **kw: Any) -> tuple[RewardFn, Any]:
    """Factory of the `subgoal_svdd` method (eq:1classextreward); see `sgd_jax.subgoal_rewards.subgoal_svdd`."""
    from sgd_jax import subgoal_rewards

    return subgoal_rewards.subgoal_svdd(cfg, env, **kw)


#: method name -> factory(cfg, env, **kw) -> (reward_fn, reward_params). A plain dict: register by assignment.
REWARDS: dict[str, RewardFactory] = {"sparse": sparse, "dense": dense, "subgoal": subgoal, "subgoal_svdd": subgoal_svdd}


def make_reward(method: str, cfg: Any, env: Any, **kw: Any) -> tuple[RewardFn, Any]:
    """Builds the reward of `method`; raises ValueError naming `method` when it is not registered."""
    if method not in REWARDS:
        raise ValueError(f"method {method!r} is not registered; valid methods: {', '.join(sorted(REWARDS))}")
    return REWARDS[method](cfg, env, **kw)
