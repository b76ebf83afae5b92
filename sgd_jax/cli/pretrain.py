"""`python -m sgd_jax.pretrain`: behaviour cloning of a trajectory set into a task's policy (`sgd_jax.train.pretrain`).

    python -m sgd_jax.pretrain --task ant_target --trajectories sets/ant_target --run-dir runs/bc-ant_target
    python -m sgd_jax.train --task ant_target --method a2c --init-policy runs/bc-ant_target ...

The policy's network and normalisation come from `--preset` and the `--network.FIELD` / `--a2c.FIELD` / `--env.FIELD`
flags, exactly as `python -m sgd_jax.train` reads them, so the RL run that starts from it (`--init-policy RUN`)
must use the same ones (it is refused otherwise, naming both sides). `--bc.FIELD` sets the cloning itself.
`--obs pixels` (ball_maze; the same as `--env.obs_type pixels`) clones a pixel policy from a set of states: the
frames its env would show are rendered from the set's states batch by batch (with `--frame-stack k`, stacks of k).
"""

from __future__ import annotations

import json
import sys

from sgd_jax.agents.a2c import A2CConfig
from sgd_jax.agents.a2c.networks import NetworkConfig
from sgd_jax.agents.bc import BCConfig
from sgd_jax.cli.args import add_dataclass_args, given_fields, seed
from sgd_jax.cli.errors import ArgumentParser, prog, run_command
from sgd_jax.cli.train import add_obs_flag, env_with_obs, known_task
from sgd_jax.core.config import PRESETS
from sgd_jax.train import all_tasks, task_config_class
from sgd_jax.train.pretrain import pretrain


def build_parser(task: str | None) -> ArgumentParser:
    """The pretrain CLI's parser (the task's --env.FIELD flags when `task` is known)."""
    parser = ArgumentParser(prog=prog("sgd_jax.pretrain", "sgd-pretrain"), description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True, help=f"the task: {', '.join(all_tasks())}")
    parser.add_argument(
        "--trajectories", required=True, help="the trajectory set (a directory in sgd_jax.data's format)"
    )
    parser.add_argument("--run-dir", required=True, help="run directory (policy.msgpack, eval.json, metrics, ...)")
    parser.add_argument("--preset", default="default", choices=PRESETS, help="sizes of the network and of BC")
    parser.add_argument("--seed", type=seed, default=0, help="PRNG seed (initialisation, held-out split, batches)")
    parser.add_argument("--eval-episodes", type=int, default=64, help="episodes of the cloned policy's evaluation")
    parser.add_argument(
        "--frame-stack", type=int, default=1, help="frames the policy sees (newest last), as train's --frame-stack"
    )
    add_obs_flag(parser)
    parser.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its last checkpoint")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_dataclass_args(parser, BCConfig, "bc.", title="behaviour cloning (BCConfig; the preset's by default)")
    add_dataclass_args(parser, A2CConfig, "a2c.", title="a2c (A2CConfig: the normalisation the policy runs with)")
    add_dataclass_args(parser, NetworkConfig, "network.", title="network (NetworkConfig)")
    if task is not None and task in all_tasks():
        add_dataclass_args(parser, task_config_class(task), "env.", title=f"env ({task} config)")
    return parser


@run_command
def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 for bad input, before anything is written)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(known_task(argv, prog("sgd_jax.pretrain", "sgd-pretrain"))).parse_args(argv)
    values = vars(args)
    env = {k[len("env.") :]: v for k, v in values.items() if k.startswith("env.")}
    env = env_with_obs(env, args.obs, args.task)
    bc_cfg = BCConfig.preset(args.preset, **given_fields(args, BCConfig, "bc."))
    summary = pretrain(
        args.task,
        args.trajectories,
        args.run_dir,
        preset=args.preset,
        bc_cfg=bc_cfg,
        seed=args.seed,
        eval_episodes=args.eval_episodes,
        resume=args.resume,
        progress=not args.quiet,
        a2c=given_fields(args, A2CConfig, "a2c."),
        network=given_fields(args, NetworkConfig, "network."),
        env=env,
        train={"frame_stack": args.frame_stack},
    )
    evaluation = summary["eval"]
    print(
        json.dumps(
            {
                "policy": summary["policy"],
                "iterations": summary["iterations"],
                "best_val_loss": summary["best_val_loss"],
                "action_components_at_clip": summary["data"]["action_components_at_clip"],
                **{k: evaluation[k] for k in ("success_rate", "episode_length", "discounted_return", "episodes")},
                "sampled_success_rate": summary["eval_sampled"]["success_rate"],
                "expert_success_rate": summary["expert"]["success_rate"],
            }
        ),
        flush=True,
    )
    return 0
