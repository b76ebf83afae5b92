"""The training program: `make_train` (the jitted functions of one setup, `TrainFns`), `build` and `train`.

`make_train(cfg, env, reward_fn)` returns pure jitted functions (`TrainFns`): one A2C update is a `lax.scan` rollout
of `a2c.unroll_length` steps of `a2c.num_envs` envs (`envs_mjx.wrappers.wrap_for_training`: episode limit and real
resets), the method's `reward_fn(reward_params, transition)` applied to the whole unroll inside the jit, and
`sgd_jax.agents.a2c.update`; a chunk is `updates_per_chunk` updates in one `lax.scan`, vmapped over seeds. The host
loop (`sgd_jax.loop.run`) does everything impure: logs, checkpoints, evaluation, progress, resumption.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from envs_mjx.wrappers import wrap_for_training
from sgd_jax import loop, methods
from sgd_jax.agents import a2c
from sgd_jax.core.types import Transition
from sgd_jax.train.config import CHANGED_TASK_DEFAULTS, FAST_COMPILE, RUN_LENGTH_FIELDS, TrainConfig
from sgd_jax.train.episodes import policy_rollout, summarise_eval
from sgd_jax.train.network import empty_stats, policy_network, policy_template
from sgd_jax.train.policy import init_from_policy
from sgd_jax.train.state import EpisodeEnds, EvalResult, TrainState
from sgd_jax.train.steps import Static, rollout, seeds_chunk, seeds_init, summarise_chunk, update
from sgd_jax.train.tasks import make_env


def wrap_env(cfg: TrainConfig, env: Any) -> Any:
    """The training stack of `env`: vmap over envs, episode limit, real resets (`wrap_for_training`)."""
    return wrap_for_training(
        env,
        reset_mode=cfg.reset_mode,
        pool_size=cfg.pool_size,
        pool_refresh=cfg.pool_refresh,
        frame_stack=cfg.frame_stack,
    )


@dataclasses.dataclass(frozen=True)
class TrainFns:
    """The jitted functions of one training setup. States carry a leading seeds axis `[S]` unless noted."""

    cfg: TrainConfig
    static: Static
    init: Callable[[jax.Array], TrainState]
    """key -> seed-stacked TrainState (init_params, if given, for every seed)."""
    chunk: Callable[[TrainState, Any], tuple[TrainState, dict]]
    """(state, reward_params) -> (state, metrics name -> [S]); donates `state`."""
    update: Callable[[TrainState, Any], tuple[TrainState, dict]]
    """(one seed's state, reward_params) -> (state, scalar metrics)."""
    rollout: Callable[[TrainState, jax.Array], tuple[TrainState, Transition, EpisodeEnds]]
    """(one seed's state, key) -> (state, transitions [T, B, ...], episode ends [T, B])."""
    evaluate_fn: Callable[[Any, Any, jax.Array], EvalResult]
    """(params [S], obs_stats [S], keys [S, 2]) -> EvalResult [S, N] of `eval_episodes` deterministic episodes."""

    @property
    def units_per_chunk(self) -> int:
        return self.cfg.units_per_chunk

    def policy_template(self) -> tuple[Any, a2c.RunningStats]:
        """Abstract (params, obs_stats) of one seed (shapes and dtypes), traced from the network and the normaliser
        alone: no env reset, so loading a policy costs no trace of the batched training state."""
        return policy_template(self.static.network, self.static.obs)

    def evaluate(self, state: TrainState) -> dict:
        """Host-side: the deterministic policy of every seed, `eval_episodes` fresh episodes each, summarised (seeds
        pooled, and `per_seed`: each seed's success rate, discounted return and episode length)."""
        keys = jax.random.split(jax.random.PRNGKey(self.cfg.seed + 7919), self.cfg.seeds)
        result = jax.device_get(self.evaluate_fn(state.params, state.obs_stats, keys))
        out: dict = summarise_eval(result)
        # per seed (mean over its episodes), so a curve's spread over seeds is in metrics.jsonl ("eval/per_seed")
        out["per_seed"] = {
            "success_rate": np.mean(result.success, axis=1).tolist(),
            "discounted_return": np.mean(result.discounted_return, axis=1).tolist(),
            "episode_length": np.mean(result.length, axis=1).tolist(),
        }
        return out

    def learner(self, reward_params: Any = None) -> loop.Learner:
        """The `sgd_jax.loop.Learner` of this setup with the method's `reward_params` (an argument of the jit)."""
        return loop.Learner(
            name=f"a2c:{self.cfg.task}:{self.cfg.method}",
            init=self.init,
            chunk=_BoundChunk(chunk=self.chunk, reward_params=reward_params, shardings=self.static.shardings),
            units_per_chunk=self.units_per_chunk,
            unit_name="env_steps",
            host_metrics=summarise_chunk,
        )


@dataclasses.dataclass(frozen=True)
class _Init:
    """`key -> TrainState`: the jitted init, or the pure one when traced (`jax.eval_shape` of a resume's template:
    a jit compiled with `compiler_options` cannot be nested in another trace)."""

    pure: Callable
    compiled: Callable
    init: tuple[Any, Any]
    """(params, obs_stats) every seed starts from, each None for a fresh one."""

    def __call__(self, key: jax.Array) -> TrainState:
        if isinstance(key, jax.core.Tracer):
            return self.pure(key, self.init)
        return self.compiled(key, self.init)


@dataclasses.dataclass(frozen=True)
class _BoundChunk:
    """`state -> chunk(state, reward_params)`, positional (so every call hits the same compiled program)."""

    chunk: Callable
    reward_params: Any
    shardings: Any = None

    def __call__(self, state: TrainState) -> tuple[TrainState, dict]:
        if self.shardings is not None:  # e.g. a state restored from a checkpoint onto one device
            state = jax.device_put(state, self.shardings)
        return self.chunk(state, self.reward_params)


def _state_shardings(abstract: TrainState, num_envs: int, devices: list) -> Any:
    """Env-batched leaves `[S, B, ...]` sharded over `devices` along B; everything else replicated."""
    mesh = Mesh(np.array(devices), ("envs",))

    def one(leaf):
        if len(leaf.shape) >= 2 and leaf.shape[1] == num_envs:
            return NamedSharding(mesh, PartitionSpec(None, "envs"))
        return NamedSharding(mesh, PartitionSpec())

    return jax.tree.map(one, abstract)


def _check_init_params(network: Any, obs: jax.ShapeDtypeStruct, init_params: Any) -> None:
    """Raises ValueError unless `init_params` have the structure, shapes and dtypes of `network`'s parameters."""
    expected = jax.eval_shape(network.init, jax.ShapeDtypeStruct((2,), jnp.uint32), jnp.zeros(obs.shape, obs.dtype))
    got = jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), init_params)
    if jax.tree.structure(expected) != jax.tree.structure(got) or jax.tree.leaves(expected) != jax.tree.leaves(got):
        raise ValueError("init_params do not match the network's parameters (structure, shapes or dtypes)")


def _check_init_stats(obs: jax.ShapeDtypeStruct, stats: Any) -> None:
    """Raises ValueError unless `stats` have the shapes of the normaliser for observations `obs`."""
    want = jax.tree.map(jnp.shape, empty_stats(obs))
    got = jax.tree.map(jnp.shape, stats)
    if jax.tree.structure(want) != jax.tree.structure(got) or jax.tree.leaves(want) != jax.tree.leaves(got):
        raise ValueError(f"init_obs_stats do not match observations of shape {tuple(obs.shape)}")


def resolve_obs_stats(cfg: TrainConfig, *, started_from_stats: bool) -> TrainConfig:
    """`cfg` with `a2c.obs_stats="auto"` made concrete: "freeze" for a run that starts from saved observation
    statistics (a saved policy's), "refit" for one that starts from none."""
    if cfg.a2c.obs_stats != "auto":
        return cfg
    mode = "freeze" if started_from_stats else "refit"
    return dataclasses.replace(cfg, a2c=dataclasses.replace(cfg.a2c, obs_stats=mode))


def make_train(
    cfg: TrainConfig, env: Any, reward_fn: Callable, init_params: Any = None, init_obs_stats: Any = None
) -> TrainFns:
    """The jitted training functions for `env` (unbatched task) and `reward_fn(reward_params, transition)`.

    Validates everything before compiling (ValueError naming the field): config sizes, task/method names, the
    network against the observations (a pixel task needs the conv torso), num_envs against the device count.
    `init_params`, if given, replace the network's random initialisation (e.g. behaviour-cloned parameters), and
    `init_obs_stats` the empty observation normaliser (a saved policy's statistics, which RL then keeps as they are
    with `a2c.obs_stats` "auto" or "freeze", or refits with "refit"; a fresh run refits with "auto").
    """
    cfg.validate()
    network, obs = policy_network(cfg, env)
    static = Static(
        cfg=resolve_obs_stats(cfg, started_from_stats=init_obs_stats is not None),
        env=wrap_env(cfg, env),
        network=network,
        optimizer=a2c.make_optimizer(cfg.a2c),
        reward_fn=reward_fn,
        obs=obs,
    )
    if init_params is not None:
        _check_init_params(network, obs, init_params)
    if init_obs_stats is not None:
        _check_init_stats(obs, init_obs_stats)
    start = (init_params, init_obs_stats)
    init = functools.partial(seeds_init, static=static, obs=obs)
    if cfg.num_devices > 1:
        abstract = jax.eval_shape(init, jax.ShapeDtypeStruct((2,), jnp.uint32), start)
        devices = jax.devices()[: cfg.num_devices]
        static = dataclasses.replace(static, shardings=_state_shardings(abstract, cfg.a2c.num_envs, devices))
        init = functools.partial(seeds_init, static=static, obs=obs)
    jit_init = jax.jit(init, compiler_options=FAST_COMPILE)  # runs once
    eval_one = functools.partial(policy_rollout, static=static, num_episodes=cfg.eval_episodes)
    jit = functools.partial(jax.jit, compiler_options=FAST_COMPILE if cfg.fast_compile else None)
    return TrainFns(
        cfg=cfg,
        static=static,
        init=_Init(pure=init, compiled=jit_init, init=start),
        chunk=jit(functools.partial(seeds_chunk, static=static), donate_argnums=0),
        update=jit(functools.partial(update, static=static)),
        rollout=jit(functools.partial(rollout, static=static)),
        evaluate_fn=jit(jax.vmap(eval_one)),
    )


# --------------------------------------------------------------------------------------------------------------
# Library entry points


def build(cfg: TrainConfig, init_params: Any = None) -> tuple[TrainFns, Any]:
    """The env, reward and jitted functions of `cfg`: returns (TrainFns, reward_params).

    With `cfg.init_policy` (and no `init_params`), every seed starts from that saved policy's parameters and
    observation statistics, checked against the run first (`sgd_jax.train.policy.init_from_policy`).
    """
    cfg.validate()
    env = make_env(cfg.task, cfg.env)
    init_obs_stats = None
    if cfg.init_policy and init_params is None:
        init_params, init_obs_stats = init_from_policy(cfg, env)
    reward_fn, reward_params = methods.make_reward(cfg.method, cfg, env, **cfg.reward)
    return make_train(cfg, env, reward_fn, init_params, init_obs_stats), reward_params


def run_config(cfg: TrainConfig) -> dict:
    """What config.json holds: the TrainConfig without the `RUN_LENGTH_FIELDS` (a resumed run may train longer, on
    other devices), the task's full config, and under "runtime" (not compared at a resume) the batch layout."""
    d = cfg.to_dict()
    for name in RUN_LENGTH_FIELDS:
        d.pop(name)
    env = make_env(cfg.task, cfg.env)
    return {"train": d, "task_config": dataclasses.asdict(env.config), "runtime": cfg.layout()}


#: Settings added to the code after runs were recorded without them, at the value that trains as those runs did
#: (dotted keys of `run_config`): a resumed run whose config.json lacks one takes it at this value. Mostly the new
#: setting's default; for a task field whose default changed since (`CHANGED_TASK_DEFAULTS`: the Ant's
#: `fuse_static`), the old value, both in the task config and as an override: a run recorded before it resumes only
#: in the model it trained in (`--env.fuse-static false`), which `load_run_config` also gives its evaluations.
ADDED_SETTINGS = {
    "train.a2c.value_warmup_updates": 0,
    "train.network.space_to_depth": None,
    **{f"task_config.{name}": old for name, old in CHANGED_TASK_DEFAULTS.items()},
    **{f"train.env.{name}": old for name, old in CHANGED_TASK_DEFAULTS.items()},
}


def train(
    cfg: TrainConfig, run_dir: str | Path, *, resume: bool = False, progress: bool = True, init_params: Any = None
) -> loop.RunResult:
    """Trains `cfg` through `sgd_jax.loop.run` into `run_dir` (config.json, metrics.jsonl, tb/, checkpoints/)."""
    fns, reward_params = build(cfg, init_params)
    return loop.run(
        fns.learner(reward_params),
        run_dir=run_dir,
        total_units=cfg.total_steps,
        config=run_config(cfg),
        config_defaults=ADDED_SETTINGS,
        resume=resume,
        seed=cfg.seed,
        checkpoint_every=cfg.checkpoint_every,
        keep_checkpoints=cfg.keep_checkpoints,
        best_metric=cfg.best_metric_key,
        progress=progress,
        eval_fn=fns.evaluate if cfg.eval_every else None,
        eval_every=cfg.eval_every,
        time_limit_s=cfg.time_limit,
    )
