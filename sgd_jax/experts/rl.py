"""RL experts: dense-reward A2C policies trained through the one loop, and trajectory sets recorded from them.

The paper's optimal trajectories come from A3C policies trained on a dense reward; its sub-optimal AntMaze set from
such a policy "stopped much before convergence" (an early checkpoint: `checkpoint=STEP`).

    python -m sgd_jax.experts train --task ant_target --preset paper --run-dir runs/expert-ant_target
    python -m sgd_jax.experts rollout --run-dir runs/expert-ant_target --episodes 250 [--checkpoint STEP] [--sample]
    python -m sgd_jax.experts export --run-dir runs/expert-ant_target --out sgd_jax/experts/params/ant_target
    python -m sgd_jax.experts sets --out sets        # every paper set from the committed policies, in minutes

(the command line lives in `sgd_jax.cli.experts`; the exported-policy format in `sgd_jax.train.policy`).

ball_maze experts act on states (`obs_type="state"`, 6 numbers) unless told otherwise: its sets store states, and
the pixel frames are a pure function of them (`BallMaze.render_pixels(xy)`), as for the MPC set.

A trajectory holds the (s_t, a_t) pairs of one episode of seed 0's policy (obs, action as the env received it,
`xy = env.planar_position`, `ring` where the task has `info["ring"]`), with the sparse return and success per
trajectory and the dense returns in `extra["dense_returns"]`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from sgd_jax import data, loop, train
from sgd_jax.core.files import read_json
from sgd_jax.loop import Checkpointer
from sgd_jax.train import evaluate
from sgd_jax.train.evaluate import policy_from_run
from sgd_jax.train.policy import Policy, load_policy, resolve_policy_path, save_policy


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
    if task == "ball_maze":
        sections = {**sections, "env": {"obs_type": "state", **sections.get("env", {})}}
    # An expert is for succeeding: keep the checkpoint of the best success rate (the dense return also grows with
    # time survived, so its best need not succeed most).
    sections = {**sections, "train": {"best_metric": "success_rate", **sections.get("train", {})}}
    cfg = train.make_config(task, "dense", preset, **sections)
    run_dir = Path(run_dir or f"runs/expert-{task}-{preset}")
    return train.train(cfg, run_dir, resume=resume, progress=progress)


def _episodes_of(result: Any, n: int) -> list[dict[str, Any]]:
    """Host-side: trim each env's record `[L, N, ...]` (numpy) to its episode, `[T_i, ...]`."""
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


PAPER_SETS = {
    # set name: (committed policy, episodes, actions: the policy's mode (True) or sampled as A3C acts (False))
    "ant_target": ("ant_target", 250, False),
    "ant_maze_optimal": ("ant_maze", 400, False),
    "ant_maze_suboptimal": ("ant_maze_early", 400, False),
    # the optimal ball_maze expert (the paper's "A3C" set, `fig:oncl` and `fig:expert_comp`): `ball_maze_fast` under
    # its mode, faster than the MPC set (80.5 against 81.9 steps a trajectory; sampled, 82.4: `ball_maze_rl_sampled`)
    "ball_maze_rl": ("ball_maze_fast", 400, True),
    "ball_maze_rl_sampled": ("ball_maze_fast", 400, False),
    # the first RL expert's set (391 steps a trajectory), `ball_maze_rl` of every result recorded before 2026-12-24
    "ball_maze_rl_slow": ("ball_maze", 400, False),
}
"""The RL trajectory sets `python -m sgd_jax.experts sets` regenerates (the MPC set of ball_maze is `mpc`'s): each
from its committed policy, its actions sampled (as A3C acts) or the policy's mode as the entry says, successful
episodes only; the policy's own success rate over every episode drawn is in each set's
`generator["policy_success_rate"]`, the way its actions were drawn in `generator["deterministic"]`."""


def check_paper_set(path: str | os.PathLike[str], name: str) -> None:
    """Raises ValueError when the set at `path`, recorded as the paper set `name`, was drawn from another policy or
    another way than `PAPER_SETS[name]` says: a set recorded before its entry changed (`ball_maze_rl` was the first
    expert's sampled set before 2026-12-24), which a figure would otherwise read as the new one. Its generator's
    `env_steps` (the policy's training length) and `deterministic` are compared with the committed policy's."""
    policy_name, _, deterministic = PAPER_SETS[name]
    generator = read_json(Path(path) / data.META_FILE, "trajectory set's metadata").get("generator") or {}
    committed = read_json(resolve_policy_path(policy_name).with_suffix(".json"), "exported policy's config")["meta"]
    got = (generator.get("env_steps"), generator.get("deterministic"))
    if generator.get("kind") != "a2c" or got != (committed["env_steps"], deterministic):
        raise ValueError(
            f"{path}: not the set `{name}` is now ({policy_name!r}, {committed['env_steps']} env steps, "
            f"{'its mode' if deterministic else 'sampled'}); it was drawn from a policy of {got[0]} env steps "
            f"(deterministic={got[1]}), e.g. before the set's entry changed: record it again with `python -m "
            f"sgd_jax.experts sets --out {Path(path).parent} --names {name} --overwrite`"
        )


def _draw_episodes(
    roll: Any, policy: Policy, key: Any, episodes: int, batch: int, *, successful_only: bool, limit: int
) -> dict[str, Any]:
    """Batches of `roll` until `episodes` are kept (only successful ones with `successful_only`, at most `limit`)."""
    trajs, returns, success, dense = [], [], [], []
    attempted = attempted_success = 0
    while len(trajs) < episodes:
        if successful_only and attempted >= limit:
            raise ValueError(
                f"only {len(trajs)} of {attempted} episodes succeeded (policy success rate "
                f"{attempted_success / max(attempted, 1):.3f}); {episodes} successful ones not reached in {limit}"
            )
        key, sub = jax.random.split(key)
        result = jax.device_get(roll(policy.params, policy.obs_stats, sub))
        keep = [i for i in range(batch) if not successful_only or bool(result.success[i])]
        attempted, attempted_success = attempted + batch, attempted_success + int(np.sum(result.success))
        keep = keep[: episodes - len(trajs)]
        episodes_now = _episodes_of(result, batch)
        trajs += [episodes_now[i] for i in keep]
        returns += [float(result.sparse_return[i]) for i in keep]
        success += [bool(result.success[i]) for i in keep]
        dense += [float(result.dense_return[i]) for i in keep]
    return {
        "trajs": trajs,
        "returns": returns,
        "success": success,
        "dense": dense,
        "attempted": attempted,
        "attempted_success": attempted_success,
    }


def _as_set(policy: Policy, task: Any, drawn: dict[str, Any], *, deterministic: bool, successful_only: bool):
    """The drawn episodes as a `TrajectorySet` whose metadata records the policy and how the episodes were drawn."""
    trajs, success, attempted = drawn["trajs"], drawn["success"], drawn["attempted"]
    obs_shape = list(np.shape(trajs[0]["obs"])[1:])
    return data.TrajectorySet.from_list(
        trajs,
        task=policy.cfg.task,
        task_config=dataclasses.asdict(task.config),
        obs_spec={"shape": obs_shape, "dtype": "float32", "kind": "pixels" if len(obs_shape) == 3 else "state"},
        generator={
            "kind": "a2c",
            "method": policy.cfg.method,
            **policy.meta,
            "deterministic": deterministic,
            "successful_only": successful_only,
            "episodes_attempted": attempted,
            "policy_success_rate": drawn["attempted_success"] / attempted,
            "success_rate": float(np.mean(success)),
            "mean_length": float(np.mean([len(t["obs"]) for t in trajs])),
        },
        returns=drawn["returns"],
        success=success,
        extra={"dense_returns": drawn["dense"]},
    )


def rollout_policy(
    policy: Policy,
    episodes: int,
    key: Any,
    *,
    deterministic: bool = True,
    batch_size: int = 64,
    successful_only: bool = False,
    max_attempts: int | None = None,
    out: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
):
    """Records `episodes` episodes of `policy` as a `TrajectorySet` (saved to `out` when given).

    Args:
      policy: a `Policy` (`policy_from_run`, `load_policy`).
      episodes: how many trajectories.
      key: a raw PRNG key (episode starts, and the actions when sampled).
      deterministic: the policy's mode (True) or samples from it.
      batch_size: episodes simulated at once (bounds the device memory of the record).
      successful_only: keep only episodes that reach the goal (sub-goal discovery aligns every trajectory's last
        state with the last sub-goal), drawing batches until `episodes` are kept.
      max_attempts: with `successful_only`, give up (ValueError) after this many episodes (default 20 x episodes).
      out: where to save the set (nothing is written when None).
      overwrite: replace an existing set at `out`.

    Returns:
      The set: fields obs, action, xy (and ring), sparse returns, success, dense returns in `extra`; its
      `generator` records the policy's provenance, the success rate and the mean episode length.
    """
    if episodes <= 0 or batch_size <= 0:
        raise ValueError(f"episodes and batch_size must be positive, got {episodes}, {batch_size}")
    if out is not None and not overwrite and Path(out).exists():
        raise FileExistsError(f"{out}: already exists; pass overwrite=True (--overwrite) to replace it")
    fns, _ = train.build(policy.cfg)
    batch = min(batch_size, episodes)
    roll = jax.jit(
        functools.partial(
            train.policy_rollout, static=fns.static, num_episodes=batch, deterministic=deterministic, record=True
        )
    )
    limit = max_attempts if max_attempts is not None else 20 * episodes
    drawn = _draw_episodes(roll, policy, key, episodes, batch, successful_only=successful_only, limit=limit)
    tset = _as_set(
        policy, fns.static.env.unwrapped, drawn, deterministic=deterministic, successful_only=successful_only
    )
    if out is not None:
        data.save(tset, out, overwrite=overwrite)
    return tset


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
    """Records `episodes` episodes of a trained run's policy (seed `seed_index` at `checkpoint`: the latest by
    default, "best", or a step) and saves the set to `out` (default `RUN_DIR/trajectories/step<STEP>-<mode>-<N>`).
    See `rollout_policy` for the rest."""
    policy = policy_from_run(run_dir, checkpoint, seed_index)
    mode = "mode" if deterministic else "sampled"
    default = Path(run_dir) / "trajectories" / f"step{policy.meta['step']}-{mode}-{episodes}"
    target = Path(out) if out is not None else default
    return rollout_policy(
        policy, episodes, key, deterministic=deterministic, batch_size=batch_size, out=target, overwrite=overwrite
    )


def regenerate_sets(
    out_dir: str | os.PathLike[str],
    names: Sequence[str] | None = None,
    *,
    seed: int = 0,
    episodes: int | None = None,
    batch_size: int = 64,
    overwrite: bool = False,
) -> dict[str, dict]:
    """Writes the paper's RL trajectory sets (`PAPER_SETS`) from the committed policies into `out_dir/NAME`.

    `episodes` overrides every set's size (a quick look). Returns each set's summary (success rate, lengths).
    """
    names = list(PAPER_SETS) if not names else list(names)
    unknown = [n for n in names if n not in PAPER_SETS]
    if unknown:
        raise ValueError(f"unknown set(s) {unknown}; valid: {', '.join(PAPER_SETS)}")
    if episodes is not None and episodes <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    # Every set's policy and target are checked before any rollout, so a refused call writes nothing.
    for name in names:
        resolve_policy_path(PAPER_SETS[name][0])
    if not overwrite:
        taken = [str(Path(out_dir) / n) for n in names if (Path(out_dir) / n).exists()]
        if taken:
            raise FileExistsError(f"{', '.join(taken)}: already exists; pass overwrite=True (--overwrite) to replace")
    policies = {name: load_policy(PAPER_SETS[name][0]) for name in names}
    out = {}
    for i, name in enumerate(names):
        policy_name, count, deterministic = PAPER_SETS[name]
        policy = policies[name]
        key = jax.random.fold_in(jax.random.PRNGKey(seed), i)
        target = Path(out_dir) / name
        tset = rollout_policy(
            policy,
            episodes or count,
            key,
            deterministic=deterministic,
            successful_only=True,
            batch_size=batch_size,
            out=target,
            overwrite=overwrite,
        )
        out[name] = {"policy": policy_name, "out": str(target), **data.summary(tset)}
        out[name].pop("fields", None)
        print(json.dumps({name: out[name]}), file=sys.stderr, flush=True)
    return out


def one_target(checkpoints: Sequence[int | str] | None) -> bool:
    """Whether an export of `checkpoints` writes one policy to OUT itself (else OUT_stepN for each)."""
    return not checkpoints or (len(checkpoints) == 1 and checkpoints[0] != "all")


def _export_targets(
    checkpointer: Checkpointer, checkpoints: Sequence[int | str] | None, out: Any, *, overwrite: bool
) -> tuple[list[int], list[Path]]:
    """The steps to export and each one's target path, checked (existing policies refused) before any write."""
    wanted = list(checkpoints) if checkpoints else ["latest"]
    if "all" in wanted:
        wanted = checkpointer.steps()
        if not wanted:
            raise ValueError(f"{checkpointer.directory}: no checkpoints")
    steps = sorted({evaluate.resolve_step(checkpointer, c) for c in wanted})
    base = Path(out)
    if base.suffix == ".msgpack":
        base = base.with_suffix("")
    targets = [base] if one_target(checkpoints) else [base.with_name(f"{base.name}_step{s}") for s in steps]
    if not overwrite:
        for target in targets:
            for suffix in (".msgpack", ".json"):
                if target.with_name(target.name + suffix).exists():
                    raise FileExistsError(f"{target}{suffix}: a policy exists there; pass --overwrite to replace it")
    return steps, targets


def export_policies(
    run_dir: str | os.PathLike[str],
    checkpoints: Sequence[int | str] | None,
    out: str | os.PathLike[str],
    *,
    eval_episodes: int = 64,
    overwrite: bool = False,
) -> list[dict]:
    """Exports seed 0's policy at each of `checkpoints` (steps, "latest", "best" or "all"; None: latest).

    A single requested checkpoint goes to `out`; several (or "all") go to `OUT_stepN` each. The env, network and
    the two evaluation rollouts (the policy's mode, and sampled actions as most sets record them) are built and
    compiled once for all of them.
    Every target is checked before anything is written, so an existing policy (without `overwrite`) or an unknown
    step fails with nothing written. Returns each policy's path and meta.
    """
    if eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be positive, got {eval_episodes}")
    run_dir = Path(run_dir)
    cfg, checkpointer = evaluate.open_training_run(run_dir, user="experts export")  # the kind checked, read only
    try:
        steps, targets = _export_targets(checkpointer, checkpoints, out, overwrite=overwrite)
        fns, _ = train.build(cfg)
        template = jax.eval_shape(fns.init, jax.random.PRNGKey(cfg.seed))
        mode_fn = evaluate.rollout_fn(fns, eval_episodes)
        sampled_fn = evaluate.rollout_fn(fns, eval_episodes, deterministic=False)
        keys = jax.random.split(jax.random.PRNGKey(cfg.seed + 104729), 1)
        metrics = loop.read_metrics(run_dir)
        results = []
        for step, target in zip(steps, targets, strict=True):
            state, _ = checkpointer.restore(step, template)
            one = jax.device_get(jax.tree.map(lambda x: x[0], (state.params, state.obs_stats)))
            batch = jax.tree.map(lambda x: jax.numpy.asarray(x)[None], one)
            meta = {
                "run_dir": str(run_dir.absolute()),
                "step": int(step),
                "seed_index": 0,
                "env_steps": int(step),
                "eval": train.summarise_eval(jax.device_get(mode_fn(batch[0], batch[1], keys))),  # the mode
                "eval_sampled": train.summarise_eval(jax.device_get(sampled_fn(batch[0], batch[1], keys))),
            }
            upto = [line for line in metrics if line.get("units", 0) <= step]
            if upto:
                meta["wall_time_s"] = upto[-1].get("wall_time")
            policy = Policy(cfg=cfg, params=one[0], obs_stats=one[1], meta=meta)
            path = save_policy(policy, target, overwrite=overwrite)
            results.append({"policy": str(path), **meta})
            print(
                f"exported step {step}: success {meta['eval']['success_rate']:.3f} (mode), "
                f"{meta['eval_sampled']['success_rate']:.3f} (sampled) -> {path}",
                file=sys.stderr,
                flush=True,
            )
        return results
    finally:
        checkpointer.close()
