"""brax as the benchmarks' peer: brax PPO with brax's ant settings, brax's own MJX ant, a dense-reward wrapper, and
a SHIM for brax 0.14.2's training agents, which call `jax.device_put_replicated` (jax removed it).

SHIM (benchmarks only), brax issue 671: `brax.training.agents.{ppo,sac,apg}.train` and
`brax.training.pmap.bcast_local_devices` call `jax.device_put_replicated(x, devices)`; current jax raises
AttributeError. The fix is on brax's main branch but unreleased. `install()` defines the missing function with
`jax.device_put` and a `NamedSharding` (one copy of each leaf per device, stacked on a new leading axis, as the
removed function did), only if jax lacks it. `tests/test_train_cli.py::test_brax_shim_still_needed` fails the day
brax releases the fix: then delete `device_put_replicated` and `install`.

The peer (`PPOSettings`, `train_ppo`, `DenseReward`, `brax_ant`) is used by `benchmarks/train_throughput.py` and
`benchmarks/time_to_return.py`; nothing in `sgd_jax` imports this file.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State, Wrapper
from jax.sharding import Mesh, NamedSharding, PartitionSpec

#: brax's ant example's PPO networks (hidden sizes; swish).
BRAX_POLICY, BRAX_VALUE = (32, 32, 32, 32), (256, 256, 256, 256, 256)


def device_put_replicated(x: Any, devices: Sequence[jax.Device]) -> Any:
    """Each leaf of `x` stacked `len(devices)` times on a new leading axis, one slice per device."""
    devices = list(devices)
    sharding = NamedSharding(Mesh(np.array(devices), ("replica",)), PartitionSpec("replica"))

    def put(leaf: Any) -> jax.Array:
        leaf = jnp.asarray(leaf)
        return jax.device_put(jnp.broadcast_to(leaf[None], (len(devices),) + leaf.shape), sharding)

    return jax.tree.map(put, x)


def install() -> bool:
    """Defines `jax.device_put_replicated` if jax lacks it; returns whether it did."""
    if hasattr(jax, "device_put_replicated"):
        return False
    jax.device_put_replicated = device_put_replicated
    return True


# -- the peer -------------------------------------------------------------------------------------------------------


class DenseReward(Wrapper):
    """The task with `reward` = `metrics["dense_reward"]` (its shaping signal, what our A2C's `dense` method trains
    on), at reset and at every step; observations, `done` and metrics unchanged. For brax PPO, which trains on
    `state.reward`."""

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        return state.replace(reward=state.metrics["dense_reward"].astype(jnp.float32))

    def step(self, state: State, action: jax.Array) -> State:
        state = self.env.step(state, action)
        return state.replace(reward=state.metrics["dense_reward"].astype(jnp.float32))


def brax_ant() -> Any:
    """brax's own ant on the MJX backend (its reward; brax runs it with episodes of 1000 steps)."""
    from brax import envs as brax_envs

    return brax_envs.get_environment("ant", backend="mjx")


#: brax's episode length for its ant.
BRAX_ANT_EPISODE_LENGTH = 1000


@dataclasses.dataclass(frozen=True)
class PPOSettings:
    """brax PPO with brax's ant example's settings, for `num_envs` envs (brax's own `AutoResetWrapper`)."""

    num_envs: int
    """Parallel envs (one device)."""
    unroll_length: int = 5
    """Env steps per env in one collected sequence."""
    num_minibatches: int = 32
    """Minibatches a training step's data is split into (one gradient step each, per pass)."""
    num_updates_per_batch: int = 4
    """Passes over a training step's data."""
    learning_rate: float = 3e-4
    entropy_cost: float = 1e-2
    discounting: float = 0.97
    reward_scaling: float = 10.0
    policy_hidden_sizes: tuple[int, ...] = BRAX_POLICY
    value_hidden_sizes: tuple[int, ...] = BRAX_VALUE

    @property
    def batch_size(self) -> int:
        """Sequences per minibatch: half the envs, as brax's ant example."""
        return max(self.num_envs // 2, 1)

    @property
    def env_steps_per_training_step(self) -> int:
        """Env steps collected per training step (brax's `env_step_per_training_step`)."""
        return self.batch_size * self.unroll_length * self.num_minibatches

    @property
    def gradient_steps_per_training_step(self) -> int:
        return self.num_minibatches * self.num_updates_per_batch

    @property
    def minibatch_transitions(self) -> int:
        return self.batch_size * self.unroll_length

    def to_dict(self) -> dict:
        return {
            **dataclasses.asdict(self),
            "batch_size": self.batch_size,
            "env_steps_per_training_step": self.env_steps_per_training_step,
            "gradient_steps_per_training_step": self.gradient_steps_per_training_step,
            "minibatch_transitions": self.minibatch_transitions,
        }


def train_ppo(
    env: Any,
    settings: PPOSettings,
    *,
    num_timesteps: int,
    num_evals: int,
    episode_length: int,
    progress_fn: Callable[[int, dict], None],
    policy_params_fn: Callable[[int, Any, Any], None] = lambda *args: None,
    seed: int = 0,
) -> tuple[Any, Any, dict]:
    """`brax.training.agents.ppo.train` on `env` (unbatched) with `settings`, brax's evaluations off.

    brax splits `num_timesteps` into `num_evals - 1` epochs (one jitted call each, rounded up to whole training
    steps) and calls `progress_fn(env_steps, metrics)` (`training/sps`: that epoch's env-steps/s) and
    `policy_params_fn(env_steps, make_policy, params)` after each. Returns brax's (make_policy, params, metrics).
    """
    install()
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    network_factory = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=settings.policy_hidden_sizes,
        value_hidden_layer_sizes=settings.value_hidden_sizes,
    )
    return ppo.train(
        environment=env,
        num_timesteps=num_timesteps,
        num_evals=num_evals,
        run_evals=False,
        episode_length=episode_length,
        num_envs=settings.num_envs,
        unroll_length=settings.unroll_length,
        batch_size=settings.batch_size,
        num_minibatches=settings.num_minibatches,
        num_updates_per_batch=settings.num_updates_per_batch,
        normalize_observations=True,
        learning_rate=settings.learning_rate,
        entropy_cost=settings.entropy_cost,
        discounting=settings.discounting,
        reward_scaling=settings.reward_scaling,
        network_factory=network_factory,
        progress_fn=progress_fn,
        policy_params_fn=policy_params_fn,
        seed=seed,
    )
