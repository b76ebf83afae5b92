"""RL experts: dense-reward A2C policies trained through the one loop, and trajectory sets recorded from them.

The paper's optimal trajectories come from A3C policies trained on a dense reward; its sub-optimal AntMaze set from
such a policy "stopped much before convergence" (an early checkpoint: `checkpoint=STEP`).

    python -m sgd_jax.experts.rl train --task ant_target --preset paper --run-dir runs/expert-ant_target
    python -m sgd_jax.experts.rl rollout --run-dir runs/expert-ant_target --episodes 250 [--checkpoint STEP] [--sample]

A trajectory holds the (s_t, a_t) pairs of one episode of seed 0's policy (obs, action as the env received it,
`xy = env.planar_position`, `ring` where the task has `info["ring"]`), with the sparse return and success per
trajectory and the dense returns in `extra["dense_returns"]`.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def train_expert(
    task: str,
    preset: str = "default",
    run_dir: str | os.PathLike[str] | None = None,
    *,
    resume: bool = False,
    progress: bool = True,
    **sections: dict,
):
    """Trains a dense-reward A2C expert for `task` at `preset` (overrides as `sgd_jax.train.make_config` takes them:
    `train={...}, a2c={...}, network={...}, env={...}`) into `run_dir` (default `runs/expert-TASK-PRESET`).

    Returns the `sgd_jax.loop.RunResult`.
    """
    from sgd_jax import train

    cfg = train.make_config(task, "dense", preset, **sections)
    run_dir = Path(run_dir or f"runs/expert-{task}-{preset}")
    return train.train(cfg, run_dir, resume=resume, progress=progress)


def _episodes_of(result: Any, n: int) -> list[dict[str, Any]]:
    """Host-side: trim each env's record `[L, N, ...]` (numpy) to its episode, `[T_i, ...]`."""
    import numpy as np

    rec = result.record
    out = []
    for i in range(n):
        steps = int(result.length[i])
        traj = {"obs": np.asarray(rec["obs"][:steps, i], np.float32), "action": np.asarray(rec["action"][:steps, i])}
        traj["xy"] = np.asarray(rec["xy"][:steps, i], np.float32)
        if "ring" in rec:
            traj["ring"] = np.asarray(rec["ring"][:steps, i], np.int32)
        out.append(traj)
    return out


def rollout_set(
    run_dir: str | os.PathLike[str],
    episodes: int,
    key: Any,
    checkpoint: int | str | None = None,
    *,
    deterministic: bool = True,
    seed_index: int = 0,
    batch_size: int = 64,
    out: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
):
    """Records `episodes` episodes of a trained run's policy as a `TrajectorySet` and saves it.

    Args:
      run_dir: the expert's run directory.
      episodes: how many trajectories.
      key: a raw PRNG key (episode starts, and the actions when sampled).
      checkpoint: the checkpoint step (default the latest; "best" for the best).
      deterministic: the policy's mode (True) or samples from it.
      seed_index: which of the run's seeds acts.
      batch_size: episodes simulated at once (bounds the device memory of the record).
      out: where to save the set (default `RUN_DIR/trajectories/step<STEP>-<mode>-<episodes>`).
      overwrite: replace an existing set at `out`.

    Returns:
      The set (also saved): fields obs, action, xy (and ring), sparse returns, success, dense returns in `extra`.
    """
    import jax
    import numpy as np

    from sgd_jax import evaluate, train, trajectories

    if episodes <= 0 or batch_size <= 0:
        raise ValueError(f"episodes and batch_size must be positive, got {episodes}, {batch_size}")
    cfg, fns, state, step = evaluate.load_run(run_dir, checkpoint)
    if not 0 <= seed_index < cfg.seeds:
        raise ValueError(f"seed_index must be in [0, {cfg.seeds}), got {seed_index}")
    one_seed = jax.tree.map(lambda x: x[seed_index], state)
    batch = min(batch_size, episodes)
    roll = jax.jit(
        functools.partial(
            train.policy_rollout, static=fns.static, num_episodes=batch, deterministic=deterministic, record=True
        )
    )
    trajs, returns, success, dense = [], [], [], []
    while len(trajs) < episodes:
        key, sub = jax.random.split(key)
        result = jax.device_get(roll(one_seed.params, one_seed.obs_stats, sub))
        take = min(batch, episodes - len(trajs))
        trajs += _episodes_of(result, take)
        returns += [float(r) for r in result.sparse_return[:take]]
        success += [bool(s) for s in result.success[:take]]
        dense += [float(r) for r in result.dense_return[:take]]
    task = fns.static.env.unwrapped
    obs_shape = list(np.shape(trajs[0]["obs"])[1:])
    tset = trajectories.TrajectorySet.from_list(
        trajs,
        task=cfg.task,
        task_config=dataclasses.asdict(task.config),
        obs_spec={"shape": obs_shape, "dtype": "float32", "kind": "pixels" if len(obs_shape) == 3 else "state"},
        generator={
            "kind": "a2c",
            "method": cfg.method,
            "run_dir": str(Path(run_dir).absolute()),
            "step": step,
            "deterministic": deterministic,
            "seed_index": seed_index,
        },
        returns=returns,
        success=success,
        extra={"dense_returns": dense},
    )
    mode = "mode" if deterministic else "sampled"
    target = Path(out) if out is not None else Path(run_dir) / "trajectories" / f"step{step}-{mode}-{episodes}"
    trajectories.save(tset, target, overwrite=overwrite)
    return tset


def main(argv: Sequence[str] | None = None) -> int:
    """`train` and `rollout` subcommands; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m sgd_jax.experts.rl", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    add_cli(sub)
    return run_cli(parser.parse_args(argv))


def add_cli(sub: Any) -> None:
    """Adds the `train` and `rollout` subcommands to an argparse subparsers object (for `sgd_jax.experts`)."""
    p = sub.add_parser("train", help="train a dense-reward A2C expert through sgd_jax.train")
    p.add_argument("--task", required=True, help="task name")
    p.add_argument("--preset", default="default", choices=("tiny", "default", "paper"), help="size preset")
    p.add_argument("--run-dir", default=None, help="run directory (default runs/expert-TASK-PRESET)")
    p.add_argument("--seeds", type=int, default=1, help="independent seeds (vmapped)")
    p.add_argument("--total-steps", type=int, default=None, help="env steps summed over envs and seeds")
    p.add_argument("--resume", action="store_true", help="continue the run from its last checkpoint")
    r = sub.add_parser("rollout", help="record a trajectory set from a trained expert")
    r.add_argument("--run-dir", required=True, help="the expert's run directory")
    r.add_argument("--episodes", type=int, required=True, help="number of trajectories")
    r.add_argument("--checkpoint", default=None, help="checkpoint step, 'latest' (default) or 'best'")
    r.add_argument("--sample", action="store_true", help="sample actions instead of the policy's mode")
    r.add_argument("--seed", type=int, default=0, help="PRNG seed")
    r.add_argument("--out", default=None, help="trajectory-set directory (default RUN_DIR/trajectories/...)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing set at --out")


def run_cli(args: argparse.Namespace) -> int:
    """Runs a parsed `train` or `rollout` subcommand."""
    try:
        if args.command == "train":
            train_section = {"seeds": args.seeds}
            if args.total_steps is not None:
                train_section["total_steps"] = args.total_steps
            result = train_expert(args.task, args.preset, args.run_dir, resume=args.resume, train=train_section)
            print(
                json.dumps(
                    {
                        "run_dir": str(result.run_dir),
                        "units": result.units,
                        **{k: result.metrics.get(k) for k in ("success_rate", "return", "dense_return")},
                    }
                )
            )
            return 0
        import jax

        from sgd_jax.trajectories import summary

        tset = rollout_set(
            args.run_dir,
            args.episodes,
            jax.random.PRNGKey(args.seed),
            args.checkpoint,
            deterministic=not args.sample,
            out=args.out,
            overwrite=args.overwrite,
        )
        print(json.dumps(summary(tset), indent=2))
        return 0
    except (ValueError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
