"""From demonstrations to a policy in one call: sub-goal discovery -> Deep SVDD -> behaviour cloning -> RL on the sparse
reward + the sub-goal reward (gated by u_psi: eq:1classextreward), optionally beside baselines at the same budget.

:func:`learn` runs the stages through :mod:`sgd_jax.pipeline.stages` under ``RUN/stages/`` (so a rerun reuses what is
complete, keyed by the set's fingerprint and the stage's settings, and continues what was stopped) and each RL run
through :mod:`sgd_jax.pipeline.curves` under ``RUN/rl-METHOD/`` (resumed exactly, stopped by ``time_limit``). It
writes ``RUN/learn.json`` (its config: a rerun must match it) and ``RUN/summary.json``: per method the deterministic
policy's success rate, episode length and discounted return over ``eval_episodes`` fresh episodes a seed, the time of
every stage, and where the artifacts are.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from sgd_jax import data
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.errors import InputError
from sgd_jax.core.files import read_json
from sgd_jax.core.jsonable import jsonable
from sgd_jax.pipeline import curves, stages

__all__ = ["CONFIG_FILE", "FINAL_EVAL_FILE", "TASK_A2C", "LearnConfig", "learn"]

CONFIG_FILE = "learn.json"

#: A2C fields that measured best for `learn` on (task, preset, obs_type: the env's `obs_type` option, "state" where
#: not given), under the preset's own and over-ridden by the caller's (`LearnConfig.a2c`);
#: `LearnConfig.task_defaults=False` leaves them out. ball_maze on states at the default preset (RESULTS.md, "On the
#: committed set"): from the committed 48 MPC trajectories, 3 seeds x 600k env steps on a 2-core
#: CPU, A3C's update (n-step returns over t_max = 20) kept the clone's sampled successes with the sub-goal reward
#: (1.00 on every seed, against `a2c`'s 0.03-0.06), where the preset's GAE(0.95) over 5-step unrolls lost them with
#: either reward (0.00-0.03) at the preset's step size and at a third of it.
TASK_A2C: dict[tuple[str, str, str], dict[str, Any]] = {
    ("ball_maze", "default", "state"): {"unroll_length": 20, "gae_lambda": 1.0},
}


@dataclasses.dataclass(frozen=True)
class LearnConfig:
    """What `learn` runs. Attributes:
    task: a registered task (``envs_mjx.register`` adds a user's own); trajectories: its set's directory;
    n_goals: n_g; method: the method trained (``subgoal_svdd``: eq:1classextreward; ``subgoal``: eq:extreward);
    compare: more methods at the same budget and from the same BC policy (e.g. ``("a2c",)``, the sparse baseline);
    preset: network, BC, V_hat and A2C sizes; subgoal_preset: the sub-goal schedule (default: `preset`);
    budget: env steps per seed (default: the preset's); seeds: seeds per method (one vmapped program);
    env: the task's options (e.g. ``{"obs_type": "state"}``); a2c: A2C fields of every RL run (e.g.
    ``{"unroll_length": 20, "gae_lambda": 1.0}``; not the observation normaliser's, which BC shares), over the
    task's measured defaults (`TASK_A2C`) unless task_defaults is False (then over the preset alone);
    eval_episodes: per seed, for BC's and the final
    evaluations; time_limit: seconds each RL run may train in this call (0: no limit); frame_stack: frames the
    policy sees, newest last (`TrainConfig.frame_stack`: BC clones stacks of the set's frames, every RL run steps
    the stacked env, the rewards read the newest frame; 1: none)."""

    task: str
    trajectories: str
    n_goals: int
    method: str = "subgoal_svdd"
    compare: tuple[str, ...] = ()
    preset: str = "default"
    subgoal_preset: str | None = None
    budget: int | None = None
    seeds: int = 1
    env: dict = dataclasses.field(default_factory=dict)
    a2c: dict = dataclasses.field(default_factory=dict)
    eval_episodes: int = 64
    time_limit: float = 0.0
    task_defaults: bool = True
    frame_stack: int = 1

    @property
    def obs_type(self) -> str:
        """What the env shows: the `env` option given, else the preset's (ball_maze at the paper preset: pixels)."""
        from sgd_jax.train.config import preset_overrides

        env = {**preset_overrides(self.preset, self.task)["env"], **self.env}
        return str(env.get("obs_type", "state"))

    @property
    def rl_a2c(self) -> dict[str, Any]:
        """The A2C fields every RL run gets over the preset: the task's measured defaults, then `a2c`."""
        key = (self.task, self.preset, self.obs_type)
        return {**(TASK_A2C.get(key, {}) if self.task_defaults else {}), **self.a2c}

    @property
    def methods(self) -> tuple[str, ...]:
        return (self.method, *[m for m in self.compare if m != self.method])

    def validate(self) -> None:
        from sgd_jax.methods import REWARDS

        unknown = [m for m in self.methods if m not in REWARDS]
        if unknown:
            raise InputError(f"unknown method(s) {unknown}: registered are {sorted(REWARDS)}")
        for name in ("n_goals", "seeds", "eval_episodes", "frame_stack"):
            if getattr(self, name) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.budget is not None and self.budget < 1:
            raise InputError(f"budget must be >= 1 env step per seed, got {self.budget}")
        if not self.time_limit >= 0:  # nan too
            raise InputError(f"time_limit must be >= 0, got {self.time_limit}")
        shared = sorted(set(self.a2c) & set(curves.BC_SHARED_A2C))
        if shared:
            raise InputError(f"a2c.{shared[0]} is shared with the BC stage and cannot be set for the RL runs alone")

    def stage_settings(self) -> dict[str, dict]:
        svdd = "subgoal_svdd" in self.methods
        out = {
            # the sub-goal model sees what the policy's env shows (frames where the preset gives pixels)
            "subgoals": stages.subgoal_settings(
                self.subgoal_preset or self.preset, self.n_goals, svdd, {**self.env, "obs_type": self.obs_type}
            ),
            "bc": stages.bc_settings(
                self.task, self.preset, self.env, self.eval_episodes, frame_stack=self.frame_stack
            ),
            "value": stages.value_settings(self.task, self.preset, self.env),
        }
        needed = stages.needed_kinds(self.methods)
        return {kind: s for kind, s in out.items() if kind in needed}


#: Record fields a resume may change: how long this call trains; how the A2C fields were asked for (the caller's
#: `a2c`, whether the task defaults apply): what RL trains with, `rl_a2c`, is compared.
_UNCOMPARED = ("time_limit", "a2c", "task_defaults")


def _check_run_dir(run_dir: Path, cfg: LearnConfig, resume: bool) -> None:
    record = run_dir / CONFIG_FILE
    mine = jsonable({**dataclasses.asdict(cfg), "rl_a2c": cfg.rl_a2c})
    if record.is_file():
        # a field added after that run was recorded holds its default there; a run recorded before the task
        # defaults existed trained with `a2c` alone
        recorded = read_json(record, "learn config")
        theirs = {**jsonable(dataclasses.asdict(LearnConfig(cfg.task, cfg.trajectories, cfg.n_goals))),
                  "rl_a2c": recorded.get("a2c", {}), **recorded}  # fmt: skip
        if not resume:
            raise InputError(f"{run_dir} already holds a learn run: continue it with --resume or choose another")
        diff = sorted(k for k in set(mine) | set(theirs) if k not in _UNCOMPARED and mine.get(k) != theirs.get(k))
        if diff:
            pairs = ", ".join(f"{k}={theirs.get(k)!r} vs {mine.get(k)!r}" for k in diff)
            hint = ""
            if "rl_a2c" in diff and cfg.task_defaults and cfg.rl_a2c != cfg.a2c:
                hint = (f"; this call adds the task's measured A2C fields {cfg.rl_a2c} (TASK_A2C): resume with "
                        f"--no-task-defaults and the --a2c.FIELD flags of the run's own rl_a2c")  # fmt: skip
            raise InputError(f"{run_dir} holds a learn run of another config (there vs here: {pairs}){hint}")
    elif run_dir.exists() and any(run_dir.iterdir()):
        raise InputError(f"{run_dir} exists and is not a learn run directory: choose another --run-dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(record, json.dumps(mine, indent=2) + "\n")


def _check_set(cfg: LearnConfig, tset: data.TrajectorySet) -> None:
    """The set against the task, its env options and every method (BC's own check), before anything is written."""
    from envs_mjx.spec import obs_spec
    from sgd_jax import train
    from sgd_jax.train.pretrain import check_set

    for method in cfg.methods:
        # a bad field: ValueError
        run_cfg = train.make_config(cfg.task, method, cfg.preset, env=dict(cfg.env), a2c=dict(cfg.rl_a2c),
                                    train={"frame_stack": cfg.frame_stack})  # fmt: skip
    env = train.make_env(cfg.task, run_cfg.env)
    try:
        check_set(tset, run_cfg, env, obs_spec(env))
    except ValueError as e:
        raise InputError(f"{cfg.trajectories}: {e}") from None


def _check_fit_splits(cfg: LearnConfig, tset: data.TrajectorySet) -> None:
    """The BC and V_hat stages' held-out splits (:func:`sgd_jax.agents.bc.check_splits`, with each stage's preset
    and seed), checked here, before the run directory is written, rather than by the stages."""
    from sgd_jax.agents.bc import BCConfig, check_splits
    from sgd_jax.agents.value import ValueConfig

    settings = cfg.stage_settings()
    for kind, config, what in (("bc", BCConfig, "behaviour cloning"), ("value", ValueConfig, "V_hat")):
        if kind in settings:
            s = settings[kind]
            try:
                check_splits(tset, config.preset(s["preset"]).val_fraction, s["seed"], what)
            except ValueError as e:
                raise InputError(f"{cfg.trajectories}: {e}") from None


def _check_subgoal_batch(cfg: LearnConfig, tset: data.TrajectorySet) -> None:
    """The sub-goal stage's own batch check (:func:`sgd_jax.subgoals.state.check_batch`), made here, before the run
    directory is written, rather than by the stage."""
    if "subgoals" not in cfg.stage_settings():
        return
    from sgd_jax.subgoals.config import SubgoalConfig
    from sgd_jax.subgoals.state import check_batch

    name = cfg.subgoal_preset or cfg.preset
    try:
        check_batch(tset.num_trajectories, SubgoalConfig.preset(name))
    except ValueError as e:
        tiny = SubgoalConfig.preset("tiny").batch_size
        hint = f"; or learn's --subgoal-preset tiny ({tiny})" if tset.num_trajectories >= tiny else ""
        raise InputError(f"{cfg.trajectories}: {e} (the {name!r} sub-goal preset){hint}") from None


def _say(msg: str, progress: bool) -> None:
    if progress:
        print(f"[learn] {msg}", file=sys.stderr, flush=True)


def _rl_config(cfg: LearnConfig, method: str, st: dict[str, stages.StageResult]) -> Any:
    from sgd_jax import train

    kind = stages.METHOD_STAGE.get(method)
    if cfg.budget is not None:
        total = cfg.budget * cfg.seeds
    else:  # the preset's budget is per run: scale it by the seeds like an explicit one
        preset = train.make_config(cfg.task, method, cfg.preset, env=dict(cfg.env), a2c=dict(cfg.rl_a2c))
        total = preset.total_steps * cfg.seeds
    return curves.rl_config(
        cfg.task, method, cfg.preset, env=dict(cfg.env), bc=st["bc"].path, model=st[kind].path if kind else None,
        seeds=cfg.seeds, total_steps=total, a2c=dict(cfg.rl_a2c), time_limit=cfg.time_limit,
        eval_episodes=cfg.eval_episodes, frame_stack=cfg.frame_stack,
    )  # fmt: skip


#: A complete RL run's final evaluation, kept in its directory: a rerun of `learn` reads it back rather than
#: evaluating the same checkpoint again (on pixels, 2 x 64 episodes of 2000 steps a method).
FINAL_EVAL_FILE = "final_eval.json"


def _final_eval(run: Path, episodes: int) -> dict:
    """The run's last policy over `episodes` fresh episodes a seed: its mode (deterministic) and, under
    "sampled", its sampled actions (as A3C acts and as it trained; on ball_maze the two differ widely). Read back
    from RUN/final_eval.json when that records the same checkpoint step and episode count."""
    from sgd_jax.train.evaluate import evaluate_state, load_run, open_training_run

    record = run / FINAL_EVAL_FILE
    if record.is_file():
        kept = read_json(record, "final evaluation")
        _, checkpointer = open_training_run(run, user="learn")
        try:
            latest = checkpointer.latest_step()
        finally:
            checkpointer.close()
        if kept.get("episodes") == episodes and kept.get("eval", {}).get("step") == latest:
            return kept["eval"]
    _, fns, state, step = load_run(run, user="learn")
    keys = ("success_rate", "episode_length", "discounted_return")
    out: dict[str, Any] = {"step": step}
    for deterministic in (True, False):
        res = evaluate_state(fns, state, episodes, deterministic=deterministic)
        part = {**{k: res[k] for k in keys}, "per_seed": [{k: s[k] for k in keys} for s in res["per_seed"]]}
        out.update(part if deterministic else {"sampled": part})
    atomic_write_text(record, json.dumps(jsonable({"episodes": episodes, "eval": out}), indent=2) + "\n")
    return out


def learn(cfg: LearnConfig, run_dir: str | os.PathLike[str], *, resume: bool = False, progress: bool = True) -> dict:
    """Runs the pipeline (the module docstring) into `run_dir`; returns what RUN/summary.json holds. Bad input
    (the set, the config, a run directory of another config) raises before anything is written."""
    cfg.validate()
    run_dir = Path(run_dir)
    tset = data.load(cfg.trajectories)
    _check_set(cfg, tset)
    if int(min(tset.lengths)) < cfg.n_goals:
        raise InputError(f"{cfg.trajectories}: its shortest trajectory has {int(min(tset.lengths))} states, fewer "
                         f"than n_goals = {cfg.n_goals}")  # fmt: skip
    _check_subgoal_batch(cfg, tset)
    _check_fit_splits(cfg, tset)
    _check_run_dir(run_dir, cfg, resume)
    settings = cfg.stage_settings()
    n = len(settings) + len(cfg.methods)
    times, st = {}, {}
    for i, (kind, s) in enumerate(settings.items(), 1):
        t0 = time.perf_counter()
        _say(f"stage {i}/{n}: {kind}", progress)
        st[kind] = stages.ensure(run_dir / "stages", kind, cfg.trajectories, s, progress=progress, tset=tset)
        times[kind] = time.perf_counter() - t0
        _say(f"stage {i}/{n}: {kind} {'built' if st[kind].built else 'reused'} in {times[kind]:.1f} s", progress)
    out: dict[str, Any] = {"task": cfg.task, "trajectories": cfg.trajectories, "rl_a2c": cfg.rl_a2c, "stages": {},
                           "methods": {}}  # fmt: skip
    out["stages"] = {k: {"path": str(v.path), "seconds_this_call": times[k]} for k, v in st.items()}
    out["bc"] = {k: st["bc"].summary["eval"][k] for k in curves.METRICS}
    if "eval_sampled" in st["bc"].summary:  # a BC stage built before BC evaluated its sampled actions has none
        out["bc"]["sampled"] = {k: st["bc"].summary["eval_sampled"][k] for k in curves.METRICS}
    for j, method in enumerate(cfg.methods, len(settings) + 1):
        _say(f"stage {j}/{n}: RL, {method}", progress)
        rl_dir = run_dir / f"rl-{method}"
        status = curves.run_curve(rl_dir, _rl_config(cfg, method, st), progress=progress)
        entry = {"run_dir": str(rl_dir), **status}
        if status["complete"]:
            entry["eval"] = _final_eval(rl_dir, cfg.eval_episodes)
        out["methods"][method] = entry
    out["complete"] = all(m["complete"] for m in out["methods"].values())
    atomic_write_text(run_dir / "summary.json", json.dumps(jsonable(out), indent=2) + "\n")
    return out
