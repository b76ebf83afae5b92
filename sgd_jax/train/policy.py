"""The exported-policy format: one seed's trained policy (`Policy`) as `NAME.msgpack` (flax-serialised parameters
and observation statistics) beside `NAME.json` (the run's TrainConfig and provenance).

Training starts from a saved policy with `TrainConfig.init_policy` (`python -m sgd_jax.train ... --init-policy
PATH`): `init_from_policy` loads it (a `.msgpack` path, a directory holding `policy.msgpack` such as a
`python -m sgd_jax.pretrain` run, or a committed expert's name) and checks it against the run before anything
compiles. The committed expert policies lie in `PARAMS_DIR` (`sgd_jax/experts/params/`) and load by name.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import jax
from flax import serialization

from envs_mjx.spec import obs_spec
from sgd_jax.core.atomic import atomic_write_bytes, atomic_write_text
from sgd_jax.core.conv import SAME_MODEL_FIELDS
from sgd_jax.core.files import read_json, read_msgpack
from sgd_jax.train.config import RUN_LENGTH_FIELDS, TrainConfig
from sgd_jax.train.network import policy_network, policy_template
from sgd_jax.train.tasks import make_env

PARAMS_DIR = Path(__file__).parent.parent / "experts" / "params"
"""The committed expert policies: `NAME.msgpack` (parameters and observation statistics of one seed) beside
`NAME.json` (the run's TrainConfig and where the policy came from)."""

POLICY_FILE = "policy.msgpack"
"""The policy a directory holds (a behaviour-cloning run writes `RUN/policy.msgpack` and `RUN/policy.json`)."""


@dataclasses.dataclass(frozen=True)
class Policy:
    """One seed's trained policy: what a rollout needs and nothing else (no optimiser or env state)."""

    cfg: Any
    """The run's `sgd_jax.train.TrainConfig` (task, env overrides, network)."""
    params: Any
    """Actor-critic parameters (one seed)."""
    obs_stats: Any
    """Observation normaliser statistics (one seed), `sgd_jax.agents.a2c.RunningStats`."""
    meta: dict
    """Provenance: run dir, checkpoint step, env steps trained, the evaluation at export."""


def save_policy(policy: Policy, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Writes `PATH.msgpack` (flax-serialised params and obs stats) and `PATH.json` (config, provenance).

    `path` may end in `.msgpack` or have no suffix. Both files are written to temporaries and renamed, so a failure
    leaves no half-written policy. Returns the `.msgpack` path.
    """
    target = Path(path)
    if target.suffix == ".msgpack":
        target = target.with_suffix("")
    blob, meta = target.with_name(target.name + ".msgpack"), target.with_name(target.name + ".json")
    if not overwrite and (blob.exists() or meta.exists()):
        raise FileExistsError(f"{blob}: a policy exists there; pass overwrite=True (--overwrite) to replace it")
    blob.parent.mkdir(parents=True, exist_ok=True)
    data = serialization.to_bytes({"params": policy.params, "obs_stats": policy.obs_stats})
    config = {k: v for k, v in policy.cfg.to_dict().items() if k not in RUN_LENGTH_FIELDS}
    text = json.dumps({"config": config, "meta": policy.meta}, indent=2, sort_keys=True) + "\n"
    atomic_write_bytes(blob, data)
    atomic_write_text(meta, text)
    return blob


def resolve_policy_path(name_or_path: str | os.PathLike[str]) -> Path:
    """A committed policy's name (`ant_target`, `ant_maze`, `ant_maze_early`, `ball_maze`), a `.msgpack` path (the
    suffix may be left out), or a directory holding `policy.msgpack`."""
    text = str(name_or_path)
    committed = PARAMS_DIR / f"{text}.msgpack"
    if Path(text).is_dir():
        path = Path(text) / POLICY_FILE
        if not path.is_file():
            raise ValueError(f"{text}: a directory without {POLICY_FILE} (a python -m sgd_jax.pretrain run holds one)")
        return path
    if "/" not in text and not text.endswith(".msgpack"):
        if not committed.is_file():
            names = sorted(p.stem for p in PARAMS_DIR.glob("*.msgpack"))
            raise ValueError(f"no committed expert policy {text!r}; committed: {', '.join(names) or 'none'}")
        return committed
    path = Path(text if text.endswith(".msgpack") else text + ".msgpack")
    if not path.is_file():
        raise ValueError(f"{path}: no such policy file")
    return path


def load_policy(name_or_path: str | os.PathLike[str]) -> Policy:
    """Loads a policy written by `save_policy` (or a committed one by name), checking its shapes."""
    blob = resolve_policy_path(name_or_path)
    meta_path = blob.with_suffix(".json")
    info = read_json(meta_path, "exported policy's config")
    try:
        cfg = TrainConfig.from_dict(info["config"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{meta_path}: not a valid exported policy's config ({type(exc).__name__}: {exc})") from None
    network, obs = policy_network(cfg, make_env(cfg.task, cfg.env))
    params_t, stats_t = policy_template(network, obs)
    raw = read_msgpack(blob, "exported policy")
    try:
        params = serialization.from_state_dict(params_t, raw["params"])
        stats = serialization.from_state_dict(stats_t, raw["obs_stats"])
    except Exception as exc:  # noqa: BLE001 - flax raises many types for a file of another structure
        raise ValueError(f"{blob}: not a valid exported policy ({type(exc).__name__}: {exc})") from None
    for got, want in ((params, params_t), (stats, stats_t)):
        shapes = [tuple(jax.numpy.shape(x)) for x in jax.tree.leaves(got)]
        if shapes != [x.shape for x in jax.tree.leaves(want)]:
            raise ValueError(f"{blob}: parameter shapes do not match the network its config describes")
    params = jax.tree.map(lambda x, t: jax.numpy.asarray(x, t.dtype), params, params_t)
    stats = jax.tree.map(lambda x, t: jax.numpy.asarray(x, t.dtype), stats, stats_t)
    return Policy(cfg=cfg, params=params, obs_stats=stats, meta=dict(info.get("meta", {})))


def _differences(a: Any, b: Any) -> list[str]:
    """Names of the fields of dataclass `a` whose values differ in `b`, other than those that choose how the same
    model is computed (`SAME_MODEL_FIELDS`: a policy saved under one value starts a run under another)."""
    return [
        f.name
        for f in dataclasses.fields(a)
        if f.name not in SAME_MODEL_FIELDS and getattr(a, f.name) != getattr(b, f.name)
    ]


def check_compatible(policy: Policy, cfg: TrainConfig, env: Any, source: str) -> None:
    """ValueError, one line naming both sides, unless `policy` can start the run `cfg` on the unbatched `env`:
    the same task, observation shape and dtype, action space, network and observation normalisation."""
    where = f"--init-policy {source}"
    if policy.cfg.task != cfg.task:
        raise ValueError(f"{where}: the policy is for task {policy.cfg.task!r}, this run's task is {cfg.task!r}")
    theirs, ours = obs_spec(make_env(policy.cfg.task, policy.cfg.env)), obs_spec(env)
    if (tuple(theirs.shape), theirs.dtype) != (tuple(ours.shape), ours.dtype):
        raise ValueError(
            f"{where}: the policy takes observations {tuple(theirs.shape)} {theirs.dtype}, this run's task gives "
            f"{tuple(ours.shape)} {ours.dtype}"
        )
    if policy.cfg.frame_stack != cfg.frame_stack:
        raise ValueError(
            f"{where}: the policy sees a stack of {policy.cfg.frame_stack} frames, this run has frame_stack "
            f"{cfg.frame_stack}"
        )
    fields = _differences(policy.cfg.network, cfg.network)
    if fields:
        pairs = ", ".join(f"{n}={getattr(policy.cfg.network, n)!r} vs {getattr(cfg.network, n)!r}" for n in fields)
        raise ValueError(f"{where}: the policy's network differs from this run's (policy vs run: {pairs})")
    for name in ("normalize_observations", "obs_clip"):
        if getattr(policy.cfg.a2c, name) != getattr(cfg.a2c, name):
            raise ValueError(
                f"{where}: the policy ran with a2c.{name}={getattr(policy.cfg.a2c, name)!r}, this run has "
                f"{getattr(cfg.a2c, name)!r}"
            )


def init_from_policy(cfg: TrainConfig, env: Any) -> tuple[Any, Any]:
    """(params, obs_stats) of `cfg.init_policy`, checked against the run (`check_compatible`)."""
    policy = load_policy(cfg.init_policy)
    check_compatible(policy, cfg, env, cfg.init_policy)
    return policy.params, policy.obs_stats
