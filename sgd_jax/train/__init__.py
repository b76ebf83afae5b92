"""A2C training: TrainConfig and its presets, the task lookup, the jitted rollout/update/chunk, `make_train`,
evaluation, the exported-policy format.

    python -m sgd_jax.train --task ant_target --method dense --preset default [--seeds 3] [--run-dir DIR] [--resume]

`make_train(cfg, env, reward_fn)` returns pure jitted functions (`TrainFns`): one A2C update is a `lax.scan` rollout
of `a2c.unroll_length` steps of `a2c.num_envs` envs (`envs_mjx.wrappers.wrap_for_training`: episode limit and real
resets), the method's `reward_fn(reward_params, transition)` applied to the whole unroll inside the jit, and
`sgd_jax.agents.a2c.update`; a chunk is `updates_per_chunk` updates in one `lax.scan`, vmapped over seeds. The host
loop (`sgd_jax.loop.run`) does everything impure: logs, checkpoints, evaluation, progress, resumption.

Units: env steps are control steps summed over envs and seeds (`--total-steps` counts them that way too, so
`--seeds 3 --total-steps 3000000` trains each seed for 1M steps). Episode statistics (success rate, sparse and dense
return, length, the last value of every task metric) are over the episodes that finished in the chunk, read from
`info["final_metrics"]`, pooled over seeds (`per_seed` lists them by seed).

Modules: `config` (TrainConfig, presets, `make_config`, `load_run_config`), `tasks` (the task lookup), `state` (the
typed pytrees), `steps` (rollout, update, chunk, init), `episodes` (evaluation rollouts), `program` (`make_train`,
`build`, `train`), `evaluate` (a run's checkpoint: evaluation and video), `policy` (the exported-policy format).
The CLI is `sgd_jax.cli.train`.
"""

from envs_mjx.spec import obs_spec
from envs_mjx.wrappers import RESET_MODES
from sgd_jax.core.config import PRESETS
from sgd_jax.train import evaluate, policy
from sgd_jax.train.config import (
    CHANGED_TASK_DEFAULTS,
    FAST_COMPILE,
    PRESET_SECTIONS,
    RUN_LENGTH_FIELDS,
    TrainConfig,
    load_run_config,
    make_config,
    pin_changed_defaults,
    preset_overrides,
)
from sgd_jax.train.episodes import policy_rollout, summarise_eval
from sgd_jax.train.program import ADDED_SETTINGS, TrainFns, build, make_train, run_config, train, wrap_env
from sgd_jax.train.state import EpisodeEnds, EpisodeTotals, EvalResult, TrainState
from sgd_jax.train.steps import (
    Static,
    chunk,
    fresh_policy,
    init_state,
    rollout,
    seeds_chunk,
    seeds_init,
    summarise_chunk,
    update,
)
from sgd_jax.train.tasks import all_tasks, make_env, task_config_class

__all__ = [
    "ADDED_SETTINGS",
    "CHANGED_TASK_DEFAULTS",
    "FAST_COMPILE",
    "PRESETS",
    "PRESET_SECTIONS",
    "RESET_MODES",
    "RUN_LENGTH_FIELDS",
    "EpisodeEnds",
    "EpisodeTotals",
    "EvalResult",
    "Static",
    "TrainConfig",
    "TrainFns",
    "TrainState",
    "all_tasks",
    "build",
    "chunk",
    "evaluate",
    "fresh_policy",
    "init_state",
    "load_run_config",
    "make_config",
    "pin_changed_defaults",
    "make_env",
    "make_train",
    "obs_spec",
    "policy",
    "policy_rollout",
    "preset_overrides",
    "rollout",
    "run_config",
    "seeds_chunk",
    "seeds_init",
    "summarise_chunk",
    "summarise_eval",
    "task_config_class",
    "train",
    "update",
    "wrap_env",
]
