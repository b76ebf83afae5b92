"""Curves: one training run per (task, method, settings), resumable across jobs, read back as mean +- std over seeds.

A curve is an ordinary training run (``sgd_jax.train.train``: its seeds one vmapped program, evaluated every
``eval_every`` chunks with each seed's deterministic policy), so ``python -m sgd_jax.evaluate`` and TensorBoard work on
it as on any run. :func:`run_curve` skips a complete curve without building anything (its metrics reach the
budget), resumes a stopped one exactly, and stops one at its ``time_limit`` with a checkpoint. :func:`read_curve`
turns its ``metrics.jsonl`` into the points a figure plots: env steps per seed against the evaluation's success rate
and mean discounted sparse return (the paper's "cumulative reward"), mean and std over seeds and each seed's value.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from sgd_jax import loop

__all__ = [
    "BC_SHARED_A2C",
    "METRICS",
    "expert_line",
    "first_reaching",
    "is_complete",
    "read_curve",
    "rl_config",
    "run_curve",
]

#: A2C fields the cloned policy was trained with (its observation normaliser): an RL run from it keeps them
BC_SHARED_A2C = ("normalize_observations", "obs_clip")

#: what a curve plots, as the evaluation logs it (eval/KEY, eval/per_seed/KEY)
METRICS = ("success_rate", "discounted_return", "episode_length")


def _lines(run_dir: str | os.PathLike[str]) -> list[dict]:
    return loop.read_metrics(run_dir) if (Path(run_dir) / "metrics.jsonl").is_file() else []


def is_complete(run_dir: str | os.PathLike[str], total_steps: int) -> bool:
    """Whether the run's metrics reach `total_steps` (every seed's steps together, as the run counts them)."""
    lines = _lines(run_dir)
    return bool(lines) and int(lines[-1].get("units", 0)) >= total_steps


def rl_config(
    task: str,
    method: str,
    preset: str,
    *,
    env: dict,
    bc: str | os.PathLike[str],
    model: str | os.PathLike[str] | None,
    seeds: int,
    total_steps: int,
    a2c: dict | None = None,
    **train_fields: Any,
) -> Any:
    """The training run of `method` from the BC policy at `bc`, its reward reading the stage at `model` (None: the
    method reads none), `seeds` vmapped seeds and `total_steps` env steps over all of them; `a2c`: A2C fields over
    the preset's; `train_fields` are further ``train`` fields (``eval_every``, ``eval_episodes``, ``time_limit``)."""
    from sgd_jax import train

    section = {"init_policy": str(bc), "seeds": seeds, "total_steps": total_steps, **train_fields}
    reward = {"model_dir": str(model)} if model is not None else {}
    return train.make_config(task, method, preset, train=section, env=dict(env), a2c=dict(a2c or {}), reward=reward)


def run_curve(run_dir: str | os.PathLike[str], cfg: Any, *, progress: bool = True) -> dict:
    """Trains `cfg` (a `TrainConfig`) into `run_dir`, resuming it, or nothing when it is complete.

    A run already in `run_dir` must have been trained with `cfg` (its config.json compared as a resume compares it,
    the budget and time limit aside), complete or not: a curve of other settings (another set's BC policy or sub-goal
    model, other A2C fields) raises ValueError naming the differing keys, so a figure never reads it as its own.
    Returns {"complete", "units", "wall_s_this_call", "ran"}.
    """
    from sgd_jax import train
    from sgd_jax.loop.records import check_run_dir

    run_dir = Path(run_dir)
    if (run_dir / "config.json").is_file():
        try:
            check_run_dir(run_dir, train.run_config(cfg), resume=True, defaults=train.ADDED_SETTINGS)
        except ValueError as exc:
            raise ValueError(
                f"{exc} (a curve of other settings: write this one to another --out, or delete {run_dir})"
            ) from None
    if is_complete(run_dir, cfg.total_steps):
        return {"complete": True, "units": int(_lines(run_dir)[-1]["units"]), "wall_s_this_call": 0.0, "ran": False}
    t0 = time.perf_counter()
    result = train.train(cfg, run_dir, resume=(run_dir / "config.json").is_file(), progress=progress)
    return {
        "complete": result.units >= cfg.total_steps,
        "units": int(result.units),
        "wall_s_this_call": time.perf_counter() - t0,
        "ran": True,
    }


def _stats(values: list[list[float]]) -> dict:
    if not values:  # no evaluation yet
        return {"mean": [], "std": [], "per_seed": []}
    arr = np.asarray(values, dtype=np.float64)  # [points, seeds]
    return {"mean": arr.mean(axis=1).tolist(), "std": arr.std(axis=1).tolist(), "per_seed": arr.tolist()}


def read_curve(run_dir: str | os.PathLike[str], seeds: int) -> dict:
    """The evaluation points of a run: {"env_steps" (per seed), "wall_time" (s, summed over resumed calls),
    METRIC: {"mean", "std", "per_seed"} for each of :data:`METRICS`, "train_success_rate" (the success rate of the
    training episodes that finished in the evaluated chunk, seeds pooled; None where none finished: not the
    recent-episodes window, which stays unchanged over chunks in which no episode ends), "train_episodes" (how many
    finished there)}. `seeds`: the run's seed count."""
    points = [line for line in _lines(run_dir) if "eval/per_seed" in line]
    out: dict[str, Any] = {
        "env_steps": [int(line["units"]) // seeds for line in points],
        "wall_time": [float(line["wall_time"]) for line in points],
        "train_success_rate": [line.get("success_rate") if line.get("episodes") else None for line in points],
        "train_episodes": [int(line.get("episodes", 0)) for line in points],
    }
    for key in METRICS:
        out[key] = _stats([line["eval/per_seed"][key] for line in points])
    return out


def first_reaching(curve: dict, threshold: float = 0.5, key: str = "success_rate") -> dict | None:
    """The first evaluation point whose mean over seeds reaches `threshold`: {"env_steps", "wall_time"}, or None."""
    for i, value in enumerate(curve[key]["mean"]):
        if value >= threshold:
            return {"env_steps": curve["env_steps"][i], "wall_time": curve["wall_time"][i]}
    return None


def expert_line(tset: Any, discount: float) -> dict:
    """The expert's horizontal line: the success rate of the policy that recorded `tset` (over every episode it drew,
    its generator's `policy_success_rate` or `success_rate`; else the set's own) and its mean discounted sparse
    return, that success rate times the mean of gamma^(T-1) over the set's successful trajectories of T steps
    (the sets keep successes only; a failure returns 0)."""
    from sgd_jax.data import has_final_row

    steps = np.asarray(tset.lengths, dtype=np.int64) - (1 if has_final_row(tset) else 0)
    success = np.ones(len(steps), bool) if tset.success is None else np.asarray(tset.success, dtype=bool)
    gen = tset.generator if isinstance(tset.generator, dict) else {}
    rate = gen.get("policy_success_rate", gen.get("success_rate"))
    source = "generator" if rate is not None else "set"
    rate = float(np.mean(success)) if rate is None else float(rate)
    kept = discount ** (steps[success] - 1.0) if success.any() else np.zeros(1)
    return {
        "success_rate": rate,
        "discounted_return": rate * float(np.mean(kept)),
        "mean_steps_of_successes": float(np.mean(steps[success])) if success.any() else None,
        "success_rate_from": source,
        "discount": discount,
    }
