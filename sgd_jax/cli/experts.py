"""`python -m sgd_jax.experts {mpc,train,export,rollout,sets} ...` (`--help` on each): expert policies and sets.

(or `sgd-experts ...`). `mpc` takes every MPCConfig field as a flag (`--episodes`, `--samples`, `--horizon`,
`--replan-every`, ...; the preset's values unless given); `train` takes the train command's generated flags
(`--FIELD`, `--a2c.FIELD`, `--network.FIELD`, `--env.FIELD`) less `--method` (always dense). Errors follow
:mod:`sgd_jax.cli.errors`: a bad input is one line `error: ...`, exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from typing import Any

import jax

from sgd_jax import data
from sgd_jax.cli.args import add_dataclass_args, given_fields, seed
from sgd_jax.cli.errors import ArgumentParser, prog, run_command
from sgd_jax.cli.train import IDENTITY, add_train_flags, config_sections, known_task
from sgd_jax.experts import mpc
from sgd_jax.experts.rl import (
    PAPER_SETS,
    export_policies,
    one_target,
    regenerate_sets,
    rollout_policy,
    rollout_set,
    train_expert,
)
from sgd_jax.train.policy import load_policy


def _add_mpc(sub) -> None:
    p = sub.add_parser("mpc", help="ball_maze trajectories from the sampling-based MPC expert")
    p.add_argument("--out", required=True, help="trajectory-set directory to write")
    p.add_argument("--preset", default="default", choices=("tiny", "default", "paper"), help="size preset")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--overwrite", action="store_true", help="replace an existing set at --out")
    add_dataclass_args(p, mpc.MPCConfig, "", title="MPC (MPCConfig: the preset's values unless given)")


def _run_mpc(args: argparse.Namespace) -> int:
    cfg = mpc.preset(args.preset, **given_fields(args, mpc.MPCConfig))
    print(f"MPC config: {json.dumps(dataclasses.asdict(cfg))}", file=sys.stderr, flush=True)
    tset = mpc.generate_mpc_set(cfg, jax.random.PRNGKey(args.seed))
    written = data.save(tset, args.out, overwrite=args.overwrite)
    info = {
        "written": str(written),
        **data.summary(tset),
        "success_rate": tset.generator["success_rate"],
        "mean_length": tset.generator["mean_length"],
        "seconds": tset.generator["seconds"],
    }
    print(json.dumps(info, indent=2), file=sys.stderr)
    return 0


def _add_train(sub: Any, task: str | None) -> None:
    p = sub.add_parser("train", help="train a dense-reward A2C expert through sgd_jax.train")
    p.add_argument("--task", required=True, help="task name")
    p.add_argument("--preset", default="default", choices=("tiny", "default", "paper"), help="size preset")
    p.add_argument("--run-dir", default=None, help="run directory (default runs/expert-TASK-PRESET)")
    p.add_argument("--resume", action="store_true", help="continue the run from its last checkpoint")
    add_train_flags(p, task, skip=IDENTITY)


def add_cli(sub: Any, task: str | None = None) -> None:
    """Adds the `train`, `export`, `rollout` and `sets` subcommands to an argparse subparsers object (`train`'s
    `--env.FIELD` flags are those of `task` when it is known)."""
    _add_train(sub, task)
    e = sub.add_parser("export", help="write a trained run's policy (params + obs stats, small) for rollouts")
    e.add_argument("--run-dir", required=True, help="the expert's run directory")
    e.add_argument(
        "--checkpoint",
        nargs="+",
        default=None,
        help="checkpoint step(s), 'latest' (default), 'best' or 'all'; several are written as OUT_stepN",
    )
    e.add_argument("--out", required=True, help="policy path (OUT.msgpack and OUT.json are written)")
    e.add_argument("--eval-episodes", type=int, default=64, help="episodes of the evaluation recorded with it")
    e.add_argument("--overwrite", action="store_true", help="replace an existing policy")
    r = sub.add_parser("rollout", help="record a trajectory set from a trained run or an exported policy")
    src = r.add_mutually_exclusive_group(required=True)
    src.add_argument("--run-dir", help="the expert's run directory")
    src.add_argument("--policy", help="an exported policy: a committed name (ant_target, ...) or a .msgpack path")
    r.add_argument("--episodes", type=int, required=True, help="number of trajectories")
    r.add_argument("--checkpoint", default=None, help="with --run-dir: checkpoint step, 'latest' (default), 'best'")
    r.add_argument("--sample", action="store_true", help="sample actions instead of the policy's mode")
    r.add_argument("--seed", type=seed, default=0, help="PRNG seed")
    r.add_argument("--out", default=None, help="trajectory-set directory (default RUN_DIR/trajectories/...)")
    r.add_argument("--batch-size", type=int, default=64, help="episodes simulated at once")
    r.add_argument("--successful-only", action="store_true", help="keep only episodes that reach the goal")
    r.add_argument("--overwrite", action="store_true", help="replace an existing set at --out")
    s = sub.add_parser("sets", help="regenerate the paper's RL trajectory sets from the committed policies")
    s.add_argument("--out", required=True, help="directory; each set goes to OUT/NAME")
    s.add_argument("--names", nargs="+", default=None, help=f"sets to write (default all: {', '.join(PAPER_SETS)})")
    s.add_argument("--episodes", type=int, default=None, help="trajectories per set (default: the paper's)")
    s.add_argument("--seed", type=seed, default=0, help="PRNG seed")
    s.add_argument("--batch-size", type=int, default=64, help="episodes simulated at once")
    s.add_argument("--overwrite", action="store_true", help="replace existing sets")


def _train(args: argparse.Namespace) -> int:
    sections = config_sections(args, args.task)
    result = train_expert(args.task, args.preset, args.run_dir, resume=args.resume, **sections)
    print(
        json.dumps(
            {
                "run_dir": str(result.run_dir),
                "units": result.units,
                "stopped_early": result.stopped_early,
                **{k: result.metrics.get(k) for k in ("success_rate", "return", "dense_return")},
            }
        )
    )
    return 0


def _export(args: argparse.Namespace) -> int:
    results = export_policies(
        args.run_dir, args.checkpoint, args.out, eval_episodes=args.eval_episodes, overwrite=args.overwrite
    )
    print(json.dumps(results[0] if one_target(args.checkpoint) else results, indent=2))
    return 0


def _sets(args: argparse.Namespace) -> int:
    result = regenerate_sets(
        args.out,
        args.names,
        seed=args.seed,
        episodes=args.episodes,
        batch_size=args.batch_size,
        overwrite=args.overwrite,
    )
    print(json.dumps(result, indent=2))
    return 0


def _rollout(args: argparse.Namespace) -> int:
    key = jax.random.PRNGKey(args.seed)
    if args.policy is not None:
        if args.out is None:
            raise ValueError("--out is required with --policy")
        tset = rollout_policy(
            load_policy(args.policy),
            args.episodes,
            key,
            deterministic=not args.sample,
            batch_size=args.batch_size,
            successful_only=args.successful_only,
            out=args.out,
            overwrite=args.overwrite,
        )
    else:
        tset = rollout_set(
            args.run_dir,
            args.episodes,
            key,
            args.checkpoint,
            deterministic=not args.sample,
            batch_size=args.batch_size,
            out=args.out,
            overwrite=args.overwrite,
        )
    info = data.summary(tset)
    info.pop("fields", None)
    print(json.dumps({**info, "mean_length": tset.generator["mean_length"]}, indent=2))
    return 0


COMMANDS = {"mpc": _run_mpc, "train": _train, "export": _export, "sets": _sets, "rollout": _rollout}


def build_parser(task: str | None = None) -> argparse.ArgumentParser:
    """The experts CLI's parser (`train`'s `--env.FIELD` flags when `task` is known)."""
    parser = ArgumentParser(prog=prog("sgd_jax.experts", "sgd-experts"), description="Generate expert trajectories.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_mpc(sub)
    add_cli(sub, task)
    return parser


@run_command
def main(argv: Sequence[str] | None = None) -> int:
    """Dispatches the expert subcommands; returns the exit status (`sgd_jax.cli.errors`: 2 for bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # the subcommand comes first (the top parser has no options of its own); only `train` has --task / --env.FIELD
    task = known_task(argv, f"{prog('sgd_jax.experts', 'sgd-experts')} train") if argv[:1] == ["train"] else None
    args = build_parser(task).parse_args(argv)
    return COMMANDS[args.command](args)
