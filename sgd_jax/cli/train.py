"""The train CLI: argparse built from the config dataclasses' field docstrings.

    python -m sgd_jax.train --task ant_target --method dense --preset default [--seeds 3] [--run-dir DIR] [--resume]

(or `sgd-train ...`). The preset sets sizes; every `--FIELD` (TrainConfig), `--a2c.FIELD`, `--network.FIELD` and
`--env.FIELD` (the task's config) flag overrides them; `--reward-kw KEY=VALUE` passes options to the method's
reward factory. A bad config is one line `error: ...` naming the field, exit status 2, before anything compiles or
is written (`sgd_jax.cli.errors`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sgd_jax import train
from sgd_jax.agents.a2c import A2CConfig
from sgd_jax.agents.a2c.networks import NetworkConfig
from sgd_jax.cli.args import add_dataclass_args, given_fields
from sgd_jax.cli.errors import ArgumentParser, InputError, prog, run_command

__all__ = [
    "add_obs_flag",
    "add_train_flags",
    "build_parser",
    "config_from_args",
    "config_sections",
    "env_with_obs",
    "known_task",
    "main",
]

#: TrainConfig fields with a flag of their own in a command (not generated): the run's identity.
IDENTITY = ("task", "method", "preset")


def _reward_kw(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def known_task(argv: Sequence[str], command: str | None = None) -> str | None:
    """The `--task` of `argv` (before the full parse, which needs it for the `--env.FIELD` flags).

    Raises InputError naming the valid tasks for an unknown one.
    """
    pre = ArgumentParser(add_help=False, prog=command or prog("sgd_jax.train", "sgd-train"))
    pre.add_argument("--task", default=None)
    task = pre.parse_known_args(list(argv))[0].task
    if task is not None and task not in train.all_tasks():
        raise InputError(f"--task {task!r} is unknown; valid tasks: {', '.join(train.all_tasks())}")
    return task


def add_train_flags(parser: argparse.ArgumentParser, task: str | None, *, skip: tuple[str, ...] = ()) -> None:
    """The generated flags of a training run: `--FIELD` (TrainConfig), `--a2c.`, `--network.`, and the task's
    `--env.FIELD` when `task` is known."""
    add_dataclass_args(parser, train.TrainConfig, "", skip=skip, title="run (TrainConfig)")
    add_dataclass_args(parser, A2CConfig, "a2c.", title="a2c (A2CConfig)")
    add_dataclass_args(parser, NetworkConfig, "network.", title="network (NetworkConfig)")
    if task is not None:
        add_dataclass_args(parser, train.task_config_class(task), "env.", title=f"env ({task} config)")


def add_obs_flag(parser: argparse.ArgumentParser) -> None:
    """``--obs state|pixels``, the learners' observations (BC, V_hat): ``--env.obs_type`` under another name."""
    parser.add_argument(
        "--obs",
        choices=("state", "pixels"),
        default=None,
        help="the env's observations (its --env.obs_type): pixels renders the frames from a set of states, on the "
        "device, batch by batch",
    )


def env_with_obs(env: dict[str, Any], obs: str | None, task: str) -> dict[str, Any]:
    """The env options ``env`` with ``--obs`` (None: not given) as ``obs_type``; InputError if ``--env.obs_type``
    says otherwise or ``task`` has no ``obs_type`` option."""
    if obs is None:
        return env
    if "obs_type" not in {f.name for f in dataclasses.fields(train.task_config_class(task))}:
        raise InputError(f"--obs {obs}: task {task!r} has one kind of observation (its config has no obs_type)")
    if env.get("obs_type", obs) != obs:
        raise InputError(f"--obs {obs} and --env.obs_type {env['obs_type']} disagree: give one")
    return {**env, "obs_type": obs}


def config_sections(args: argparse.Namespace, task: str | None) -> dict[str, dict]:
    """The flags given, by `sgd_jax.train.make_config` section: train (less the run's identity), a2c, network, env."""
    run = {k: v for k, v in given_fields(args, train.TrainConfig).items() if k not in IDENTITY}
    env = given_fields(args, train.task_config_class(task), "env.") if task is not None else {}
    return {
        "train": run,
        "a2c": given_fields(args, A2CConfig, "a2c."),
        "network": given_fields(args, NetworkConfig, "network."),
        "env": env,
    }


def build_parser(task: str | None) -> argparse.ArgumentParser:
    """The train CLI's parser (the task's --env.FIELD flags when `task` is known)."""
    parser = ArgumentParser(
        prog=prog("sgd_jax.train", "sgd-train"),
        description="Train A2C on an sgd-jax task with a registered reward method. Presets set sizes; every field "
        "below overrides them.",
    )
    parser.add_argument("--run-dir", default=None, help="run directory (default runs/TASK-METHOD-PRESET)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its last checkpoint")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument(
        "--reward-kw",
        type=_reward_kw,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the method's reward factory (JSON values), repeatable",
    )
    add_train_flags(parser, task if task in train.all_tasks() else None)
    return parser


def config_from_args(args: argparse.Namespace) -> train.TrainConfig:
    """The TrainConfig of parsed CLI arguments: the preset, then every given flag."""
    values = vars(args)
    task = values.get("task", train.TrainConfig.task)
    method = values.get("method", train.TrainConfig.method)
    sections = config_sections(args, task if task in train.all_tasks() else None)
    sections["reward"] = dict(values.get("reward_kw", []))
    return train.make_config(task, method, values.get("preset", train.TrainConfig.preset), **sections)


@run_command
def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status (`sgd_jax.cli.errors`: 2 for a bad config, before anything compiles)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(known_task(argv)).parse_args(argv)
    cfg = config_from_args(args)
    run_dir = Path(args.run_dir or f"runs/{cfg.task}-{cfg.method}-{cfg.preset}")
    result = train.train(cfg, run_dir, resume=args.resume, progress=not args.quiet)
    # The last chunk's episodes (as before), then the window of the most recent finished episodes (up to 100 a
    # seed), which long episodes leave non-empty where the last chunk finished none.
    keys = ("units", "episodes", "success_rate", "return", "dense_return", "episode_length")
    summary = {k: result.metrics.get(k) for k in keys}
    summary.update({k: v for k, v in result.metrics.items() if k.startswith("recent/")})
    info = {"run_dir": str(result.run_dir), "chunks": result.chunks, "stopped_early": result.stopped_early, **summary}
    print(json.dumps(info), flush=True)
    return 0
