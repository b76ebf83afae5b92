"""Behaviour-cloning pre-training of a task's policy on a trajectory set, through the one loop, into an exported policy.

    python -m sgd_jax.pretrain --task ant_target --trajectories sets/ant_target --run-dir runs/bc-ant_target

`pretrain` checks the set against the task (observation shape, action space) before anything is written, fits the
policy the run's `TrainConfig` describes (`sgd_jax.agents.bc`), and writes into the run directory, beside the loop's
config.json, metrics.jsonl and checkpoints:

    policy.msgpack, policy.json   the best held-out policy in the exported-policy format (`sgd_jax.train.policy`):
                                  `python -m sgd_jax.train ... --init-policy RUN` starts RL from it
    eval.json                     the cloned policy's own success rate, episode length and discounted sparse return
                                  over `eval_episodes` episodes from fresh starts: its deterministic mode (`eval`)
                                  and its sampled actions (`eval_sampled`, as RL starts acting from it)

The paper's "imitation alone reaches at most the expert" is read against the set's own success rate
(`generator["success_rate"]`, reported beside it).

Pixels: with the env's `obs_type="pixels"` (`--env.obs_type pixels`, or `--obs pixels`) and a set of the task's
states, the policy clones from the frames its env would show at the set's states, rendered on the device batch by
batch (`sgd_jax.data.observations.for_env`; `bc.BCData.obs_fn`); with `frame_stack` k, stacks of k of them, the
trajectory's first frame repeated where t < k. eval.json's `data.obs` says which.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import jax
import numpy as np

from envs_mjx.spec import obs_spec
from sgd_jax import data, loop
from sgd_jax.agents import bc
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.jsonable import jsonable
from sgd_jax.data import observations
from sgd_jax.train.config import RUN_LENGTH_FIELDS, TrainConfig, make_config
from sgd_jax.train.episodes import summarise_eval
from sgd_jax.train.evaluate import rollout_fn
from sgd_jax.train.network import policy_network
from sgd_jax.train.policy import Policy, save_policy
from sgd_jax.train.program import build
from sgd_jax.train.tasks import make_env

POLICY_NAME = "policy"


def set_observations(tset: data.TrajectorySet, cfg: TrainConfig, env: Any) -> observations.ObsTransform | None:
    """How the policy's observations come from `tset`'s: as stored (None), or rendered from its states when the env
    shows frames (`sgd_jax.data.observations.for_env`); ValueError naming both sides otherwise."""
    return observations.for_env(tset.fields["obs"].shape[1:], cfg.task, env, cfg.env)


def check_set(tset: data.TrajectorySet, cfg: TrainConfig, env: Any, obs: jax.ShapeDtypeStruct) -> bool:
    """ValueError naming both sides unless `tset` holds (observation, action) pairs of `cfg.task`'s env (`obs`: its
    observation spec; a set of the task's states serves an env of frames, :func:`set_observations`); returns whether
    the actions are discrete."""
    if tset.task != cfg.task:
        raise ValueError(f"the trajectory set is for task {tset.task!r}, not {cfg.task!r}")
    if "action" not in tset.fields:
        raise ValueError("behaviour cloning needs actions: the trajectory set has no 'action' field")
    if tuple(tset.fields["obs"].shape[1:]) != tuple(obs.shape):
        set_observations(tset, cfg, env)
    actions = np.asarray(tset.fields["action"])
    num_actions = getattr(env, "num_actions", None)
    if num_actions is not None:
        if actions.ndim != 1 or actions.dtype.kind not in "iu":
            raise ValueError(f"{cfg.task} takes {num_actions} discrete actions: the set's actions must be integers [T]")
        if actions.size and (actions.min() < 0 or actions.max() >= num_actions):
            raise ValueError(
                f"the set's actions lie in [{actions.min()}, {actions.max()}], the task's in [0, {num_actions})"
            )
        return True
    if actions.ndim != 2 or actions.shape[1] != env.action_size or actions.dtype.kind != "f":
        raise ValueError(
            f"{cfg.task} takes {env.action_size} continuous actions: the set's actions are {actions.dtype} "
            f"{tuple(actions.shape[1:])}"
        )
    return False


def evaluate_policy(
    cfg: TrainConfig, params: Any, obs_stats: Any, episodes: int, seed: int, *, deterministic: bool = True
) -> dict[str, float]:
    """`episodes` episodes of a policy from fresh starts, its mode (`deterministic`) or its sampled actions: success
    rate, lengths, returns."""
    fns, _ = build(dataclasses.replace(cfg, init_policy=""))
    roll = rollout_fn(fns, episodes, deterministic=deterministic)
    batch = jax.tree.map(lambda x: jax.numpy.asarray(x)[None], (params, obs_stats))
    keys = jax.random.split(jax.random.PRNGKey(seed + 7919), 1)
    return summarise_eval(roll(batch[0], batch[1], keys))


def pretrain(
    task: str,
    trajectories: str | os.PathLike[str],
    run_dir: str | os.PathLike[str],
    *,
    preset: str = "default",
    bc_cfg: bc.BCConfig | None = None,
    seed: int = 0,
    eval_episodes: int = 64,
    resume: bool = False,
    progress: bool = True,
    **sections: dict,
) -> dict[str, Any]:
    """Clones `trajectories` into `task`'s policy (`preset`'s network, or `sections` overrides as
    `sgd_jax.train.make_config` takes them) in `run_dir`; returns the summary that eval.json holds."""
    bc_cfg = bc_cfg or bc.BCConfig.preset(preset)
    bc_cfg.validate()
    if eval_episodes < 1:
        raise ValueError(f"eval_episodes must be positive, got {eval_episodes}")
    tset = data.load(trajectories)
    train_section = {**sections.pop("train", {}), "eval_episodes": eval_episodes, "seed": seed}
    cfg = make_config(task, "sparse", preset, train=train_section, **sections)
    env = make_env(cfg.task, cfg.env)
    network, _ = policy_network(cfg, env)
    discrete = check_set(tset, cfg, env, obs_spec(env))  # the set holds single frames; BC stacks them
    obs_fn = set_observations(tset, cfg, env)  # None, or the frames rendered from the set's states
    train_split, val_split, info = bc.prepare(
        tset,
        discrete=discrete,
        squash=cfg.network.squash,
        discount=cfg.a2c.discount,
        cfg=bc_cfg,
        seed=seed,
        frame_stack=cfg.frame_stack,
        obs_fn=obs_fn,
    )
    learner = bc.make_learner(train_split, val_split, network=network, a2c_cfg=cfg.a2c, cfg=bc_cfg)
    source = {"path": str(Path(trajectories).absolute()), "fingerprint": data.fingerprint(tset)}
    policy_cfg = {k: v for k, v in cfg.to_dict().items() if k not in RUN_LENGTH_FIELDS}
    config = {"pretrain": {"bc": dataclasses.asdict(bc_cfg), "policy": policy_cfg, "trajectories": source}}
    result = loop.run(
        learner,
        run_dir=run_dir,
        total_units=bc_cfg.iterations,
        config=config,
        config_defaults={  # added since: older runs resume
            "pretrain.policy.network.space_to_depth": None,
            "pretrain.policy.a2c.value_warmup_updates": 0,
        },
        resume=resume,
        seed=seed,
        progress=progress,
        best_metric="-val/loss",
    )
    return _finish(result, cfg, tset, source, info, seed)


def _finish(result: loop.RunResult, cfg: TrainConfig, tset: Any, source: dict, info: dict, seed: int) -> dict:
    """Exports the best held-out policy, evaluates it, writes eval.json; returns the summary."""
    state = jax.device_get(result.state)
    evaluation = evaluate_policy(cfg, state.best_params, state.obs_stats, cfg.eval_episodes, seed)
    sampled = evaluate_policy(cfg, state.best_params, state.obs_stats, cfg.eval_episodes, seed, deterministic=False)
    summary = {
        "task": cfg.task,
        "trajectories": source,
        "iterations": int(state.step),
        "stopped_early": result.stopped_early,
        "best_val_loss": float(state.best_loss),
        "data": info,
        "expert": {k: tset.generator.get(k) for k in ("success_rate", "mean_length", "policy_success_rate")},
        "discount": cfg.a2c.discount,
        "eval": evaluation,
        "eval_sampled": sampled,
    }
    meta = {"kind": "bc", "run_dir": str(Path(result.run_dir).absolute()), **jsonable(summary)}
    path = save_policy(
        Policy(cfg=cfg, params=state.best_params, obs_stats=state.obs_stats, meta=meta),
        Path(result.run_dir) / POLICY_NAME,
        overwrite=True,
    )
    summary["policy"] = str(path)
    atomic_write_text(Path(result.run_dir) / "eval.json", json.dumps(jsonable(summary), indent=2) + "\n")
    return summary
