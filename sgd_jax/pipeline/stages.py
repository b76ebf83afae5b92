"""Stages: what runs need from a trajectory set (a BC policy, V_hat, a sub-goal model), computed once and reused.

A stage is its kind (:data:`KINDS`: ``bc``, ``value``, ``subgoals``), its settings (a JSON object holding everything
that decides what it computes: the task and its env options, the preset, the config overrides, the seed) and the
set it reads, identified by :func:`sgd_jax.data.fingerprint` (its contents, not its path). Its directory is
``ROOT/KIND-KEY``, KEY the first 12 hex digits of the SHA-256 of the three and of the full configs the settings'
preset resolves to, so other settings, another set or a preset whose values changed make another stage, never a
stale reuse. :func:`ensure`:

- builds a stage that does not exist yet (the kind's own run: ``sgd_jax.train.pretrain``, ``sgd_jax.train.value``,
  ``sgd_jax.subgoals.discover``, through the one loop);
- resumes one that was stopped (a run directory without ``stage.json``: the loop's ``--resume``, exact);
- skips one whose ``stage.json`` records the same kind, settings and fingerprint, returning what it recorded;

``stage.json`` (written last, atomically) holds the kind, the key, the settings, the set's path and fingerprint, the
run's summary (the kind's ``eval.json`` or scores), the device and the wall time of the call that finished it.
Processes may share a stage root: one builds a stage at a time (`sgd_jax.core.locks`), and another that wants the
same stage meanwhile waits for it, then reuses it (two figure runners in one OUT share their BC policy).

The figure runners (``experiments/fig_*.py``) and the one-command pipeline use this module alike.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from sgd_jax import data
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.conv import SAME_MODEL_FIELDS
from sgd_jax.core.files import read_json
from sgd_jax.core.jsonable import jsonable
from sgd_jax.core.locks import exclusive

__all__ = [
    "KINDS",
    "METHOD_STAGE",
    "STAGE_FILE",
    "StageResult",
    "bc_settings",
    "ensure",
    "needed_kinds",
    "stage_dir",
    "stage_key",
    "subgoal_settings",
    "value_settings",
]

STAGE_FILE = "stage.json"


def _bc(tset: data.TrajectorySet, path: str, run: Path, s: Mapping[str, Any], resume: bool, progress: bool) -> dict:
    from sgd_jax.agents.bc import BCConfig
    from sgd_jax.train.pretrain import pretrain

    sections = {k: dict(s[k]) for k in ("env", "network", "a2c", "train") if s.get(k)}
    return pretrain(
        s["task"],
        path,
        run,
        preset=s["preset"],
        bc_cfg=BCConfig.preset(s["preset"], **dict(s.get("bc", {}))),
        seed=int(s.get("seed", 0)),
        eval_episodes=int(s.get("eval_episodes", 64)),
        resume=resume,
        progress=progress,
        **sections,
    )


def _value(tset: data.TrajectorySet, path: str, run: Path, s: Mapping[str, Any], resume: bool, progress: bool) -> dict:
    from sgd_jax.agents.value import ValueConfig
    from sgd_jax.train.value import fit_value

    return fit_value(
        s["task"],
        path,
        run,
        preset=s["preset"],
        value_cfg=ValueConfig.preset(s["preset"], **dict(s.get("value", {}))),
        discount=s.get("discount"),
        seed=int(s.get("seed", 0)),
        env=dict(s.get("env", {})),
        resume=resume,
        progress=progress,
    )


def _subgoals(
    tset: data.TrajectorySet, path: str, run: Path, s: Mapping[str, Any], resume: bool, progress: bool
) -> dict:
    from sgd_jax.data import observations
    from sgd_jax.subgoals import svdd
    from sgd_jax.subgoals.config import SubgoalConfig
    from sgd_jax.subgoals.discover import discover

    cfg = SubgoalConfig.preset(s["preset"], n_goals=int(s["n_goals"]), **dict(s.get("subgoals", {})))
    svdd_cfg = None if s.get("svdd") is False else svdd.SVDDConfig.preset(s["preset"], **dict(s.get("svdd") or {}))
    obs_fn = observations.for_set(tset, s.get("obs", "state"), s.get("env"))
    out = discover(
        tset, run, cfg, svdd_cfg, trajectories=path, preset=s["preset"], seed=int(s.get("seed", 0)), resume=resume,
        progress=progress, obs_fn=obs_fn,
    )  # fmt: skip
    return out["scores"]


def _resolved(kind: str, s: Mapping[str, Any]) -> dict:
    """What a stage's settings expand to (the presets' full configs), so that a preset whose values change makes
    another stage rather than reusing one built under the old values."""
    if kind == "subgoals":
        from sgd_jax.subgoals import svdd
        from sgd_jax.subgoals.config import SubgoalConfig

        cfg = SubgoalConfig.preset(s["preset"], n_goals=int(s["n_goals"]), **dict(s.get("subgoals", {})))
        sv = None if s.get("svdd") is False else svdd.SVDDConfig.preset(s["preset"], **dict(s.get("svdd") or {}))

        def model(config: Any) -> dict:  # the program's choices that give the same model do not name the stage
            return {k: v for k, v in dataclasses.asdict(config).items() if k not in SAME_MODEL_FIELDS}

        return {"subgoals": model(cfg), "svdd": None if sv is None else model(sv)}
    from sgd_jax import train

    run = train.make_config(
        s["task"],
        "sparse",
        s["preset"],
        env=dict(s.get("env", {})),
        network=dict(s.get("network", {})),
        a2c=dict(s.get("a2c", {})),
        train=dict(s.get("train", {})),
    )
    out: dict[str, Any] = {
        "network": {k: v for k, v in dataclasses.asdict(run.network).items() if k not in SAME_MODEL_FIELDS},
        "a2c": dataclasses.asdict(run.a2c),
        "env": train.pin_changed_defaults(s["task"], run.env),  # the overrides and the Ant's model
    }
    if s.get("train"):  # a stage of train fields (BC's frame stack) resolves them; one without keeps its old key
        out["train"] = {k: getattr(run, k) for k in sorted(s["train"])}
    if kind == "bc":
        from sgd_jax.agents.bc import BCConfig

        out["bc"] = dataclasses.asdict(BCConfig.preset(s["preset"], **dict(s.get("bc", {}))))
    else:
        from sgd_jax.agents.value import ValueConfig

        value_cfg = ValueConfig.preset(s["preset"], **dict(s.get("value", {})))
        out["value"] = {k: v for k, v in dataclasses.asdict(value_cfg).items() if k not in SAME_MODEL_FIELDS}
    return out


#: kind -> builder `(set, its path, run dir, settings, resume, progress) -> summary`. Settings each kind reads:
#: bc: task, preset, env, network, a2c, train (TrainConfig fields: ``frame_stack``), bc (BCConfig overrides), seed,
#: eval_episodes; value: task, preset, env,
#: value (ValueConfig overrides), discount, seed; subgoals: preset, n_goals, subgoals (SubgoalConfig overrides),
#: svdd (SVDDConfig overrides, or false: no u_psi), seed, obs ("pixels": learn from the frames rendered from the
#: set's states, `sgd_jax.data.observations.for_set`; absent: "state") and env (the task options they are
#: rendered with).
KINDS: dict[str, Callable[..., dict]] = {"bc": _bc, "value": _value, "subgoals": _subgoals}
#: RL method -> the stage whose directory its reward reads (its ``reward.model_dir``); a method not named here
#: (``a2c``, ``sparse``, ``dense``) reads none. Every method also starts from the ``bc`` stage's policy.
METHOD_STAGE: dict[str, str] = {
    "subgoal": "subgoals",
    "subgoal_svdd": "subgoals",
    "value_reward": "value",
    "aggrevated": "value",
}


def needed_kinds(methods) -> set[str]:
    """The stages training `methods` needs: BC's policy always, and each method's reward model."""
    return {"bc"} | {METHOD_STAGE[m] for m in methods if m in METHOD_STAGE}


def bc_settings(
    task: str, preset: str, env: Mapping[str, Any], eval_episodes: int, seed: int = 0, frame_stack: int = 1
) -> dict:
    """The ``bc`` stage's settings: the task, its env options, the preset, the seed and BC's evaluation episodes;
    with ``frame_stack`` k > 1 the policy sees stacks of k frames (``train: {frame_stack: k}``; a policy of single
    frames keeps the settings, and so the stage, it had before stacks existed)."""
    out = {"task": task, "preset": preset, "env": dict(env), "seed": seed, "eval_episodes": int(eval_episodes)}
    return {**out, "train": {"frame_stack": int(frame_stack)}} if frame_stack > 1 else out


def value_settings(task: str, preset: str, env: Mapping[str, Any], seed: int = 0) -> dict:
    """The ``value`` stage's settings (V_hat): the task, its env options, the preset and the seed."""
    return {"task": task, "preset": preset, "env": dict(env), "seed": seed}


def subgoal_settings(
    preset: str, n_goals: int, svdd: bool, env: Mapping[str, Any] | None = None, seed: int = 0
) -> dict:
    """The ``subgoals`` stage's settings: the schedule's preset, n_g, u_psi trained with it (``svdd``: its preset's
    Deep SVDD) or not, the seed; with a pixel env (``env["obs_type"] == "pixels"``) the model sees the frames the
    pixel policy sees (``obs`` and ``env`` join the settings; a state env's settings do not carry them)."""
    out = {"preset": preset, "n_goals": int(n_goals), "svdd": {} if svdd else False, "seed": seed}
    if env and env.get("obs_type") == "pixels":
        out.update(obs="pixels", env=dict(env))
    return out


_RESOLVED = ("bc", "value", "subgoals")


@dataclasses.dataclass(frozen=True)
class StageResult:
    """A stage that is complete: its directory, its `stage.json` record, and whether this call built it."""

    path: Path
    record: dict
    built: bool

    @property
    def summary(self) -> dict:
        return self.record["result"]


def _canonical(settings: Mapping[str, Any]) -> dict:
    return json.loads(json.dumps(jsonable(dict(settings)), sort_keys=True))


def stage_key(
    kind: str, settings: Mapping[str, Any], fingerprint: str, resolved: Mapping[str, Any] | None = None
) -> str:
    """12 hex digits naming (kind, settings, set, and what the settings resolve to where given): equal inputs,
    equal key (key order and tuples do not matter)."""
    head = {"kind": kind, "settings": _canonical(settings), "set": fingerprint}
    if resolved is not None:
        head["resolved"] = _canonical(resolved)
    return hashlib.sha256(json.dumps(head, sort_keys=True).encode()).hexdigest()[:12]


def stage_dir(root: str | os.PathLike[str], kind: str, settings: Mapping[str, Any], fingerprint: str) -> Path:
    """Where the stage lives: ROOT/KIND-KEY (the key covers the settings' resolved configs for the known kinds)."""
    resolved = _resolved(kind, settings) if kind in _RESOLVED and "preset" in settings else None
    return Path(root) / f"{kind}-{stage_key(kind, settings, fingerprint, resolved)}"


def _device() -> str:
    import jax

    return str(jax.devices()[0].device_kind)


def ensure(
    root: str | os.PathLike[str],
    kind: str,
    trajectories: str | os.PathLike[str],
    settings: Mapping[str, Any],
    *,
    progress: bool = True,
    tset: data.TrajectorySet | None = None,
) -> StageResult:
    """The stage `kind` of the set at `trajectories` with `settings` under `root`: skipped when complete, resumed
    when stopped, built otherwise (see the module docstring). `tset`: the set already loaded from `trajectories`."""
    if kind not in KINDS:
        raise ValueError(f"unknown stage kind {kind!r}: one of {sorted(KINDS)}")
    tset = tset if tset is not None else data.load(trajectories)
    fingerprint = data.fingerprint(tset)
    settings = _canonical(settings)
    path = stage_dir(root, kind, settings, fingerprint)
    with exclusive("stage", path, wait=True, what="building the stage"):  # another process may build it
        record_file = path / STAGE_FILE
        if record_file.is_file():
            record = read_json(record_file, "stage record")
            if (record.get("kind"), record.get("settings"), record.get("trajectories", {}).get("fingerprint")) != (
                kind,
                settings,
                fingerprint,
            ):
                raise ValueError(f"{record_file}: records another stage than (kind {kind!r}, these settings, this set)")
            return StageResult(path, record, built=False)
        resume = (path / "config.json").is_file()
        t0 = time.perf_counter()
        summary = KINDS[kind](tset, str(trajectories), path, settings, resume, progress)
        record = {
            "kind": kind,
            "key": path.name.split("-", 1)[1],
            "settings": settings,
            "trajectories": {"path": str(Path(trajectories).absolute()), "fingerprint": fingerprint},
            "result": jsonable(summary),
            "device": _device(),
            "wall_s_last_call": time.perf_counter() - t0,
            "resumed": resume,
        }
        atomic_write_text(record_file, json.dumps(record, indent=2) + "\n")
        return StageResult(path, record, built=True)
