"""The one host-side training loop of sgd-jax, generic over the learner (A2C, the sub-goal classifier, ...).

A learner is a pure, jitted `chunk(state) -> (state, metrics)` plus an `init(key) -> state`; `run` owns everything
impure around it: the run directory, logs, TensorBoard, checkpoints, evaluation, progress and resumption.

Run directory::

    config.json        the run's config; `resume=True` refuses a different one (naming the differing keys)
    metrics.jsonl      one JSON object per chunk: chunk, units (e.g. env_steps), wall_time, units_per_s, metrics
    tb/                TensorBoard events (tensorboardX), every numeric metric at step = units
    checkpoints/<units>/   orbax checkpoints: the last `keep_checkpoints`, plus the best by `best_metric`

A resumed run continues exactly where the last checkpoint left it: the state is restored bit for bit,
metrics.jsonl is cut back to that checkpoint's chunk (lines a killed run wrote after it are dropped, then
recomputed) and TensorBoard purges the events past it. `resume=True` on a directory without a checkpoint starts a
fresh run and says so on stderr. Nothing is written before the first state exists: a learner whose `init` fails
(bad input) leaves no run directory behind, and a resume that fails leaves the previous contents untouched. One
process at a time per run directory (`sgd_jax.core.locks`): a second `run` on a directory in use fails at once,
naming it, before it reads or writes anything.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import jax
import numpy as np

from sgd_jax.core.jsonable import jsonable
from sgd_jax.core.locks import exclusive
from sgd_jax.loop.checkpoint import Checkpointer
from sgd_jax.loop.records import check_run_dir, log_scalars, progress_line, truncate_metrics, write_run_config


@dataclasses.dataclass(frozen=True)
class Learner:
    """What `run` trains: pure jitted functions plus optional host-side hooks."""

    name: str
    init: Callable[[jax.Array], Any]
    """key -> state (a flax.struct dataclass pytree)."""
    chunk: Callable[[Any], tuple[Any, dict]]
    """Jitted pure: state -> (state, metrics: dict of arrays)."""
    units_per_chunk: int
    """How many units one chunk advances (env steps, SGD iterations)."""
    unit_name: str = "env_steps"
    host_metrics: Callable[[Any, dict], dict] | None = None
    """Host-side: (state, chunk metrics as numpy) -> JSON-able metrics (default: the mean of every array)."""
    on_chunk: Callable[[Any, dict], tuple[Any, dict]] | None = None
    """Host-side hook after each chunk: (state, metrics) -> (possibly new state, extra metrics)."""
    should_stop: Callable[[Any, dict], bool] | None = None
    """Host-side early stop: (state, this chunk's metrics line) -> stop now (e.g. sub-goal labels converged)."""


@dataclasses.dataclass(frozen=True)
class RunResult:
    """What `run` returns."""

    state: Any
    """The final state (on device)."""
    units: int
    chunks: int
    metrics: dict
    """The last metrics line."""
    best: float | None
    """The best value of `best_metric` seen (None without one)."""
    best_units: int | None
    run_dir: Path
    stopped_early: bool


# --------------------------------------------------------------------------------------------------------------
# Config and metrics files


def default_host_metrics(state: Any, metrics: dict) -> dict:
    """Every metric array reduced to its mean (a float)."""
    del state
    return {k: float(np.mean(v)) for k, v in metrics.items()}


# --------------------------------------------------------------------------------------------------------------
# The loop


@dataclasses.dataclass
class _Best:
    """Host-side best tracking: `best_metric` is maximised, or minimised when it starts with '-'."""

    metric: str | None
    value: float | None = None
    units: int | None = None

    def improves(self, line: dict) -> bool:
        if self.metric is None:
            return False
        value = line.get(self.metric.lstrip("-"))
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            return False
        score = -value if self.metric.startswith("-") else value
        if self.value is None or score > (-self.value if self.metric.startswith("-") else self.value):
            self.value, self.units = float(value), int(line["units"])
            return True
        return False


_FRESH = {"chunk": 0, "units": 0, "wall_time": 0.0}


def _start(
    learner: Learner, run_dir: Path, key: jax.Array, best: _Best, resume: bool
) -> tuple[Any, dict, Checkpointer | None]:
    """The first state and the host counters it was saved with, read or built before anything is written.

    On a resume, the latest checkpoint's (restored against `jax.eval_shape(learner.init, key)`, nothing is run);
    without one (or on a fresh run), `learner.init(key)`, built and run here, so a learner that cannot start fails
    before the run directory exists. Returns the open checkpointer of an existing checkpoints/ (None if none).
    """
    directory = run_dir / "checkpoints"
    checkpointer = Checkpointer(directory) if resume and directory.is_dir() else None
    try:
        step = None if checkpointer is None else checkpointer.latest_step()
        if step is None:
            if resume:
                print(f"no checkpoint in {run_dir}: starting a fresh run", file=sys.stderr, flush=True)
            return learner.init(key), dict(_FRESH), checkpointer
        state, meta = checkpointer.restore(step, jax.eval_shape(learner.init, key))
    except BaseException:
        if checkpointer is not None:
            checkpointer.close()
        raise
    best.value, best.units = meta.get("best_value"), meta.get("best_units")
    return jax.device_put(state), meta, checkpointer


class _Outputs:
    """The impure side of one run: metrics.jsonl, TensorBoard, checkpoints and their retention, progress."""

    def __init__(
        self,
        learner: Learner,
        run_dir: Path,
        *,
        units: int,
        total_units: int,
        keep: int,
        best: _Best,
        checkpointer: Checkpointer,
        progress: bool,
    ):
        from tensorboardX import SummaryWriter  # heavy import, only when a run starts

        self.learner, self.total_units, self.keep, self.best = learner, total_units, keep, best
        self.checkpointer, self.progress = checkpointer, progress
        self.saved = checkpointer.steps()
        self.log = open(run_dir / "metrics.jsonl", "a", encoding="utf-8")  # noqa: SIM115 (closed in close())
        self.writer = SummaryWriter(str(run_dir / "tb"), purge_step=units if units else None)
        self.last_print, self.rates, self.first = -math.inf, [], True

    def record(self, line: dict) -> None:
        self.log.write(json.dumps(line) + "\n")
        self.log.flush()
        log_scalars(self.writer, line, line["units"])

    def checkpoint(self, state: Any, line: dict) -> None:
        """Saves `state` at `line["units"]`; keeps the last `keep` checkpoints and the best one."""
        units = line["units"]
        self.saved.append(units)
        keep = self.saved[-self.keep :] + ([self.best.units] if self.best.units is not None else [])
        self.checkpointer.prune(keep)  # also waits for the previous (asynchronous) save
        self.saved = [s for s in self.saved if s in keep]
        meta = {
            "chunk": line["chunk"],
            "units": units,
            "wall_time": line["wall_time"],
            "best_value": self.best.value,
            "best_units": self.best.units,
            "unit_name": self.learner.unit_name,
        }
        self.checkpointer.save(units, state, meta)

    def show(self, line: dict, last: bool) -> None:
        if not self.first:  # the first chunk of a process includes compilation
            self.rates = (self.rates + [line["units_per_s"]])[-10:]
        self.first = False
        now = time.perf_counter()
        if self.progress and (now - self.last_print >= 1.0 or last):
            rate = float(np.mean(self.rates)) if self.rates else None
            name, unit = self.learner.name, self.learner.unit_name
            print(
                progress_line(name, unit, line, self.total_units, rate, self.best.metric), file=sys.stderr, flush=True
            )
            self.last_print = now

    def close(self) -> None:
        self.checkpointer.close()
        self.writer.close()
        self.log.close()


def _chunk_line(
    learner: Learner, state: Any, chunk: int, units: int, eval_fn, eval_every: int, final: bool
) -> tuple[Any, dict]:
    """Runs one chunk and its host hooks; returns the new state and its metrics line (without timings).

    The evaluation runs every `eval_every` chunks and on the run's `final` chunk (the one reaching `total_units`), so a
    run's last evaluation is of its final policy whatever the budget (a chunk stopped by a time limit is not final).
    """
    state, raw = learner.chunk(state)
    raw = jax.device_get(raw)
    extra: dict = {}
    if learner.on_chunk is not None:
        state, extra = learner.on_chunk(state, raw)
    host_metrics = learner.host_metrics or default_host_metrics
    line = {"chunk": chunk, "units": units, **jsonable(host_metrics(state, raw)), **jsonable(extra)}
    if eval_fn is not None and eval_every and (chunk % eval_every == 0 or final):
        line.update({f"eval/{k}": v for k, v in jsonable(eval_fn(state)).items()})
    return state, line


def _check_run_sizes(
    learner: Learner, total_units: int, checkpoint_every: int, keep: int, eval_every: int, time_limit_s: float
) -> None:
    """ValueError naming the first impossible size of a run (before anything is created)."""
    sizes = {
        "total_units": total_units,
        "checkpoint_every": checkpoint_every,
        "keep_checkpoints": keep,
        "units_per_chunk": learner.units_per_chunk,
    }
    for name, value in sizes.items():
        if int(value) <= 0:
            raise ValueError(f"{name} must be positive, got {value}")
    if eval_every < 0:
        raise ValueError(f"eval_every must be >= 0, got {eval_every}")
    if not time_limit_s >= 0:
        raise ValueError(f"time_limit_s must be >= 0, got {time_limit_s}")


def _train(
    learner: Learner,
    state: Any,
    out: _Outputs,
    *,
    chunk: int,
    units: int,
    elapsed: float,
    total_units: int,
    t_call: float,
    checkpoint_every: int,
    eval_fn: Callable[[Any], dict] | None,
    eval_every: int,
    time_limit_s: float,
) -> tuple[Any, int, int, dict, bool]:
    """The chunks of one process: (final state, chunks, units, last metrics line, stopped early)."""
    best = out.best
    line: dict = {}
    stopped = False
    while units < total_units and not stopped:
        t_start = time.perf_counter()
        chunk, units = chunk + 1, units + learner.units_per_chunk
        state, line = _chunk_line(learner, state, chunk, units, eval_fn, eval_every, units >= total_units)
        chunk_s = time.perf_counter() - t_start
        line["wall_time"], line["units_per_s"] = elapsed + chunk_s, learner.units_per_chunk / chunk_s
        if time_limit_s and time.perf_counter() - t_call >= time_limit_s and units < total_units:
            line["stopped_by_time_limit"] = True
        out.record(line)
        stopped = learner.should_stop is not None and bool(learner.should_stop(state, line))
        stopped = stopped or bool(line.get("stopped_by_time_limit"))
        last = units >= total_units or stopped
        if best.improves(line) or last or chunk % checkpoint_every == 0:
            out.checkpoint(state, line)
        elapsed += time.perf_counter() - t_start
        out.show(line, last)
    return state, chunk, units, line, stopped


def run(
    learner: Learner,
    *,
    run_dir: str | os.PathLike[str],
    total_units: int,
    config: dict,
    config_defaults: Mapping[str, Any] | None = None,
    resume: bool = False,
    seed: int = 0,
    checkpoint_every: int = 1,
    keep_checkpoints: int = 3,
    best_metric: str | None = None,
    progress: bool = True,
    eval_fn: Callable[[Any], dict] | None = None,
    eval_every: int = 0,
    time_limit_s: float = 0.0,
) -> RunResult:
    """Trains `learner` until `total_units` units (or `should_stop`), writing the run directory (module docstring).

    Args:
      learner: what to train.
      run_dir: the run directory (created).
      total_units: stop once this many units are done (a whole number of chunks, rounded up).
      config: the run's config, JSON-able; written to config.json, compared on resume.
      config_defaults: settings added to the code since runs were recorded without them, as dotted keys of `config`, at
        the default that trains as those runs did (or None): on resume, such a setting the old config.json lacks
        and `config` holds at that value is not a difference.
      resume: continue from the latest checkpoint in `run_dir`; without one, a fresh run starts, saying so in one
        line on stderr ("no checkpoint in RUN_DIR: starting a fresh run"), so a job that always passes resume
        (a wall-clock allowance, a retried job) starts and continues with one command line.
      seed: the key of `learner.init` is `jax.random.PRNGKey(seed)`.
      checkpoint_every: save every this many chunks (and always after the last one and at a new best).
      keep_checkpoints: how many of the latest checkpoints to keep (the best one is kept besides).
      best_metric: a metrics-line key to keep the best checkpoint by (maximised; prefix '-' to minimise).
      progress: print a progress line to stderr (at most one a second, and the last).
      eval_fn: host-side `state -> dict` evaluation, logged under "eval/".
      eval_every: evaluate every this many chunks and on the final one (0: never).
      time_limit_s: stop, with a checkpoint, after the first chunk that ends this many seconds after this call
        started (0: no limit); a later `resume=True` continues exactly (a job's wall-clock allowance).

    Returns:
      A `RunResult`. Raises ValueError / FileExistsError before any compilation for a bad run dir or config.
      Nothing is written until the first state exists (`learner.init` ran, or a checkpoint was restored): a run
      that cannot start leaves no run directory, and a resume that cannot start leaves the old one untouched.
    """
    _check_run_sizes(learner, total_units, checkpoint_every, keep_checkpoints, eval_every, time_limit_s)
    t_call = time.perf_counter()
    run_dir = Path(run_dir).absolute()
    with exclusive("run", run_dir, wait=False, what="the run directory"):  # held until the last checkpoint
        old_config = check_run_dir(
            run_dir, config, resume, config_defaults
        )  # nothing is written until the first state exists
        best = _Best(best_metric)
        state, meta, checkpointer = _start(learner, run_dir, jax.random.PRNGKey(seed), best, resume)
        write_run_config(run_dir, config, old_config)
        if checkpointer is None:
            checkpointer = Checkpointer(run_dir / "checkpoints")
        chunk, units, elapsed = int(meta["chunk"]), int(meta["units"]), float(meta["wall_time"])
        truncate_metrics(run_dir / "metrics.jsonl", chunk)
        out = _Outputs(
            learner,
            run_dir,
            units=units,
            total_units=total_units,
            keep=keep_checkpoints,
            best=best,
            checkpointer=checkpointer,
            progress=progress,
        )
        try:
            state, chunk, units, line, stopped = _train(
                learner, state, out, chunk=chunk, units=units, elapsed=elapsed, total_units=total_units, t_call=t_call,
                checkpoint_every=checkpoint_every, eval_fn=eval_fn, eval_every=eval_every, time_limit_s=time_limit_s,
            )  # fmt: skip
        finally:
            out.close()
    return RunResult(
        state=state,
        units=units,
        chunks=chunk,
        metrics=line,
        best=best.value,
        best_units=best.units,
        run_dir=run_dir,
        stopped_early=stopped,
    )
