"""Fitting V_hat, the value baselines' expert value, on a trajectory set, through the one loop, into a model.

    python -m sgd_jax.value --task ant_target --trajectories sets/ant_target --run-dir runs/value-ant_target

`fit_value` checks the set against the task (its name, the observation shape) before anything is written, regresses
V_hat on the set's discounted sparse returns (`sgd_jax.agents.value`: gamma^(T-1-t) along a success, 0 along a
failure), and writes into the run directory, beside the loop's config.json, metrics.jsonl and checkpoints:

    value.json, value.msgpack   the best held-out V_hat with its gamma and the set's fingerprint
                                (`sgd_jax.agents.value_model`): `--method value_reward|aggrevated --reward-kw
                                model_dir=RUN` of `python -m sgd_jax.train` loads it
    eval.json                   V_hat's held-out error overall, at the trajectories' first states and by time step
                                from the start (`sgd_jax.agents.value.error_by_step`), and the training split's
                                error at its first states beside it

gamma is the RL run's `a2c.discount`: the preset's (0.99) unless `discount` is given. With the env's
`obs_type="pixels"` (`--env.obs_type pixels`, or `--obs pixels`) and a set of the task's states, V_hat learns from
the frames the env would show at the set's states, rendered on the device batch by batch
(`sgd_jax.data.observations.for_env`); value.json's `meta.obs` and eval.json's `data.obs` say so.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import jax

from envs_mjx.spec import obs_spec
from sgd_jax import data, loop
from sgd_jax.agents import value
from sgd_jax.agents.value_model import ValueModel, save_model
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.jsonable import jsonable
from sgd_jax.data import observations
from sgd_jax.train.config import make_config
from sgd_jax.train.tasks import make_env


def check_set(
    tset: data.TrajectorySet, task: str, obs: jax.ShapeDtypeStruct, env: Any = None, env_options: dict | None = None
) -> observations.ObsTransform | None:
    """ValueError naming both sides unless `tset` holds `task`'s observations (`obs`: the env's spec) or, with the
    unbatched `env`, states its frames can be rendered from (returned: `sgd_jax.data.observations.for_env`)."""
    if tset.task != task:
        raise ValueError(f"the trajectory set is for task {tset.task!r}, not {task!r}")
    got = tuple(tset.fields["obs"].shape[1:])
    if got == tuple(obs.shape):
        return None
    if env is None:
        raise ValueError(
            f"the set's observations are {got}, the task's env gives {tuple(obs.shape)} (set the env's options "
            f"with --env.FIELD, e.g. --env.obs_type state)"
        )
    return observations.for_env(got, task, env, env_options)


def fit_value(
    task: str,
    trajectories: str | os.PathLike[str],
    run_dir: str | os.PathLike[str],
    *,
    preset: str = "default",
    value_cfg: value.ValueConfig | None = None,
    discount: float | None = None,
    seed: int = 0,
    env: dict | None = None,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Fits V_hat of `task` (its env options `env`) on `trajectories` in `run_dir`; returns what eval.json holds."""
    value_cfg = value_cfg or value.ValueConfig.preset(preset)
    value_cfg.validate()
    cfg = make_config(task, "sparse", preset, env=dict(env or {}))
    gamma = float(cfg.a2c.discount if discount is None else discount)
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"discount must be in [0, 1], got {gamma}")
    task_env = make_env(cfg.task, cfg.env)
    obs = obs_spec(task_env)
    tset = data.load(trajectories)
    obs_fn = check_set(tset, cfg.task, obs, task_env, cfg.env)
    train_split, val_split, info = value.prepare(tset, discount=gamma, cfg=value_cfg, seed=seed, obs_fn=obs_fn)
    network = value.make_network(value_cfg, tuple(obs.shape))
    learner = value.make_learner(train_split, val_split, network=network, cfg=value_cfg)
    source = {"path": str(Path(trajectories).absolute()), "fingerprint": data.fingerprint(tset)}
    config = {
        "value": {
            "task": cfg.task,
            "env": dict(cfg.env),
            "discount": gamma,
            "config": dataclasses.asdict(value_cfg),
            "trajectories": source,
        }
    }
    result = loop.run(
        learner,
        run_dir=run_dir,
        total_units=value_cfg.iterations,
        config=config,
        config_defaults={"value.config.space_to_depth": None},  # added since: a run recorded before it resumes
        resume=resume,
        seed=seed,
        progress=progress,
        best_metric="-val/loss",
    )
    splits = {"train": train_split, "val": val_split}
    return _finish(result, network, value_cfg, splits, cfg.task, tuple(obs.shape), gamma, source, info)


def _finish(
    result: loop.RunResult, network: value.ValueNet, value_cfg: value.ValueConfig, splits: dict, task: str,
    obs_shape: tuple[int, ...], gamma: float, source: dict, info: dict,
) -> dict[str, Any]:  # fmt: skip
    """Saves the best held-out V_hat, measures its errors by time step, writes eval.json; returns the summary."""
    state = jax.device_get(result.state)

    def errors(split: value.ValueData) -> dict[str, Any]:
        prediction = value.predict(network, state.best_params, state.obs_stats, split.obs, value_cfg, split.obs_fn)
        return value.error_by_step(prediction, split.target, split.step)

    held_out = errors(splits["val"])
    summary = {
        "task": task,
        "trajectories": source,
        "discount": gamma,
        "iterations": int(state.step),
        "stopped_early": result.stopped_early,
        "best_val_loss": float(state.best_loss),
        "data": info,
        "held_out": held_out,
        "train_start": errors(splits["train"])["start"],
    }
    meta = {
        "run_dir": str(Path(result.run_dir).absolute()),
        "trajectories": source,
        "held_out": held_out,
        "obs": info["obs"],
    }
    model = ValueModel(
        cfg=value_cfg,
        task=task,
        obs_shape=obs_shape,
        gamma=gamma,
        params=state.best_params,
        obs_stats=state.obs_stats,
        meta=jsonable(meta),
    )
    summary["model"] = str(save_model(result.run_dir, model))
    atomic_write_text(Path(result.run_dir) / "eval.json", json.dumps(jsonable(summary), indent=2) + "\n")
    return summary
