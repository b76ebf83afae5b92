"""`python -m sgd_jax.learn`: from a trajectory set to a policy in one command (`sgd_jax.pipeline.learn`).

    python -m sgd_jax.learn --task ball_maze --env.obs_type state --trajectories sets/ball_maze_mpc --n-goals 4 \\
        --run-dir runs/learn-ball_maze [--compare a2c] [--preset default] [--budget STEPS] [--seeds N] [--resume] \\
        [--a2c.learning-rate 3e-4 ...] [--no-task-defaults] [--frame-stack K]

Sub-goal discovery -> Deep SVDD -> behaviour cloning -> RL on the sparse + gated sub-goal reward
(`--method subgoal_svdd`, eq:1classextreward), each stage a sub-directory of RUN/stages/ that a rerun reuses when
complete (keyed by the set's fingerprint and the stage's settings) and continues when stopped; `--compare a2c`
trains the BC + sparse baseline beside it at the same budget. Every RL run's A2C fields are the preset's, then the
task's measured ones (`sgd_jax.pipeline.learn.TASK_A2C`; ball_maze on states at the default preset: t_max 20,
lambda 1; `--no-task-defaults` leaves them out), then the `--a2c.FIELD` flags given. Prints the
progress of every stage and, at the end, each method's success rate, episode length and discounted return
(RUN/summary.json).
"""

from __future__ import annotations

import json
import sys

from sgd_jax.agents.a2c import A2CConfig
from sgd_jax.cli.args import add_dataclass_args, given_fields
from sgd_jax.cli.errors import ArgumentParser, prog, run_command
from sgd_jax.cli.train import known_task
from sgd_jax.core.config import PRESETS
from sgd_jax.core.values import finite_float
from sgd_jax.pipeline.curves import BC_SHARED_A2C
from sgd_jax.pipeline.learn import LearnConfig, learn
from sgd_jax.train import all_tasks, task_config_class

__all__ = ["build_parser", "main"]


def build_parser(task: str | None) -> ArgumentParser:
    p = ArgumentParser(prog=prog("sgd_jax.learn", "sgd-learn"), description=__doc__.split("\n")[0])
    p.add_argument("--task", required=True, help=f"the task: {', '.join(all_tasks())}")
    p.add_argument("--trajectories", required=True, help="the demonstrations (a set in sgd_jax.data's format)")
    p.add_argument("--n-goals", type=int, required=True, help="n_g, the number of sub-goals")
    p.add_argument("--run-dir", required=True, help="run directory (stages/, rl-METHOD/, summary.json)")
    p.add_argument("--method", default="subgoal_svdd", help="the method trained (subgoal_svdd, subgoal, ...)")
    p.add_argument("--compare", nargs="*", default=[], help="more methods at the same budget (e.g. a2c)")
    p.add_argument("--preset", default="default", choices=PRESETS, help="network, BC and A2C sizes")
    p.add_argument("--subgoal-preset", default=None, choices=PRESETS, help="sub-goal schedule (default: --preset)")
    p.add_argument("--budget", type=int, default=None, help="env steps per seed (default: the preset's)")
    p.add_argument("--seeds", type=int, default=1, help="seeds per method (one vmapped program)")
    p.add_argument("--eval-episodes", type=int, default=64, help="evaluation episodes a seed (BC and final)")
    p.add_argument("--time-limit", type=finite_float, default=0.0, help="seconds each RL run may train in this call")
    p.add_argument("--frame-stack", type=int, default=1, help="frames the policy sees, newest last (BC and RL alike)")
    p.add_argument(
        "--no-task-defaults",
        action="store_true",
        help="the preset's A2C values alone, without the task's measured ones (sgd_jax.pipeline.learn.TASK_A2C)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    title = "a2c (every RL run; a flag not given keeps the task's measured value, else the preset's)"
    add_dataclass_args(p, A2CConfig, "a2c.", skip=BC_SHARED_A2C, title=title)
    if task is not None and task in all_tasks():
        add_dataclass_args(p, task_config_class(task), "env.", title=f"env ({task} config)")
    return p


def _line(method: str, entry: dict) -> str:
    ev = entry.get("eval")
    if ev is None:
        return f"{method}: stopped at {entry['units']} env steps (rerun with --resume to continue)"
    sampled = ev["sampled"]
    return (f"{method}: success rate {ev['success_rate']:.2f} (sampled actions {sampled['success_rate']:.2f}), "
            f"episode length {ev['episode_length']:.0f} ({sampled['episode_length']:.0f}), discounted return "
            f"{ev['discounted_return']:.4f} ({sampled['discounted_return']:.4f})")  # fmt: skip


@run_command
def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 for bad input, before anything is written)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(known_task(argv, prog("sgd_jax.learn", "sgd-learn"))).parse_args(argv)
    env = {k[len("env.") :]: v for k, v in vars(args).items() if k.startswith("env.") and v is not None}
    a2c = given_fields(args, A2CConfig, "a2c.")
    cfg = LearnConfig(
        task=args.task, trajectories=args.trajectories, n_goals=args.n_goals, method=args.method,
        compare=tuple(args.compare), preset=args.preset, subgoal_preset=args.subgoal_preset, budget=args.budget,
        seeds=args.seeds, env=env, a2c=a2c, eval_episodes=args.eval_episodes, time_limit=args.time_limit,
        task_defaults=not args.no_task_defaults, frame_stack=args.frame_stack,
    )  # fmt: skip
    out = learn(cfg, args.run_dir, resume=args.resume, progress=not args.quiet)
    print(json.dumps(out, indent=2))
    bc = out["bc"]
    sampled = f" (sampled actions {bc['sampled']['success_rate']:.2f})" if "sampled" in bc else ""
    print(f"BC policy: success rate {bc['success_rate']:.2f}{sampled}", file=sys.stderr)
    for method, entry in out["methods"].items():
        print(_line(method, entry), file=sys.stderr)
    print(f"artifacts: {args.run_dir} (summary.json, stages/, rl-*/)", file=sys.stderr)
    return 0
