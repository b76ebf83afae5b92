"""`python -m sgd_jax.value`: V_hat, a value function fitted on a trajectory set (`sgd_jax.train.value`).

    python -m sgd_jax.value --task ant_target --trajectories sets/ant_target --run-dir runs/value-ant_target
    python -m sgd_jax.train --task ant_target --method value_reward --init-policy runs/bc-ant_target \\
        --reward-kw model_dir=runs/value-ant_target

V_hat regresses each state's discounted sparse return in the set (gamma^(T-1-t) along a success, 0 along a
failure), with `--discount` the RL run's `--a2c.discount` (the preset's 0.99 by default; the methods refuse a model
of another gamma). `--value.FIELD` sets the network and the regression; `--env.FIELD` the task's options (the
observations must be the set's, or, with `--obs pixels` (`--env.obs_type pixels`, ball_maze), frames rendered from
its states). The held-out error by time step from the trajectories' starts is in RUN/eval.json.
"""

from __future__ import annotations

import json
import sys

from sgd_jax.agents.value import ValueConfig
from sgd_jax.cli.args import add_dataclass_args, given_fields, seed
from sgd_jax.cli.errors import ArgumentParser, prog, run_command
from sgd_jax.cli.train import add_obs_flag, env_with_obs, known_task
from sgd_jax.core.config import PRESETS
from sgd_jax.core.values import finite_float
from sgd_jax.train import all_tasks, task_config_class
from sgd_jax.train.value import fit_value

COMMAND, SCRIPT = "sgd_jax.value", "sgd-value"


def build_parser(task: str | None) -> ArgumentParser:
    """The value CLI's parser (the task's --env.FIELD flags when `task` is known)."""
    parser = ArgumentParser(prog=prog(COMMAND, SCRIPT), description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True, help=f"the task: {', '.join(all_tasks())}")
    parser.add_argument(
        "--trajectories", required=True, help="the trajectory set (a directory in sgd_jax.data's format)"
    )
    parser.add_argument("--run-dir", required=True, help="run directory (value.json, value.msgpack, eval.json, ...)")
    parser.add_argument("--preset", default="default", choices=PRESETS, help="sizes of the network and the regression")
    parser.add_argument(
        "--discount",
        type=finite_float,
        default=None,
        help="gamma of the targets: the RL run's --a2c.discount (default 0.99)",
    )
    parser.add_argument("--seed", type=seed, default=0, help="PRNG seed (initialisation, held-out split, batches)")
    add_obs_flag(parser)
    parser.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its last checkpoint")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_dataclass_args(parser, ValueConfig, "value.", title="V_hat (ValueConfig; the preset's by default)")
    if task is not None and task in all_tasks():
        add_dataclass_args(parser, task_config_class(task), "env.", title=f"env ({task} config)")
    return parser


@run_command
def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 for bad input, before anything is written)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(known_task(argv, prog(COMMAND, SCRIPT))).parse_args(argv)
    env = env_with_obs(
        {k[len("env.") :]: v for k, v in vars(args).items() if k.startswith("env.")}, args.obs, args.task
    )
    value_cfg = ValueConfig.preset(args.preset, **given_fields(args, ValueConfig, "value."))
    summary = fit_value(
        args.task,
        args.trajectories,
        args.run_dir,
        preset=args.preset,
        value_cfg=value_cfg,
        discount=args.discount,
        seed=args.seed,
        env=env,
        resume=args.resume,
        progress=not args.quiet,
    )
    held_out = summary["held_out"]
    pick = lambda part: {k: part[k] for k in ("mae", "rmse", "target_std")} if part else None
    line = {
        "model": summary["model"],
        "iterations": summary["iterations"],
        "best_val_loss": summary["best_val_loss"],
        "discount": summary["discount"],
        "held_out": pick(held_out["overall"]),
        "held_out_start": pick(held_out["start"]),
    }
    print(json.dumps(line), flush=True)
    return 0
