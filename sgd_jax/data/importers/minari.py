"""Minari datasets (the offline-RL format that succeeded D4RL) into the one format, and sets back out as Minari.

A Minari episode of T steps holds T + 1 observations s_0..s_T, T actions, rewards, terminations and truncations,
and optional infos (T + 1 rows, the first from the reset). :func:`import_minari` maps each episode onto a
trajectory of T + 1 rows, the layout MPC sets use (:func:`sgd_jax.data.has_final_row`; ``extra["rows"]`` says so):

- ``obs`` float32: the observations, a Box as it is, a Dict as the concatenation (each key flattened) of the keys
  ``obs_keys`` names in that order (default: every key, in the dataset's order);
- ``action``: the T actions (float32 for a Box, int32 for Discrete) and a zero no-op padding row;
- ``reward`` (the dataset's float dtype), ``terminated``, ``truncated`` (bool): row t came with the step into s_t;
  row 0 is 0 / False;
- one field per info key with T + 1 numeric rows in every episode (nested keys joined by ``_``); an info that does
  not fit is skipped and named in ``generator["infos"]["skipped"]``; ``success`` (or ``is_success``) is not a field
  but the trajectory's success flag (any step's); ``xy`` comes from a Dict's 2-wide ``achieved_goal`` (the maze
  datasets' planar position) unless an info gives it;
- ``returns``: each trajectory's reward sum. A step flagged terminated or truncated that is not an episode's last
  ends a trajectory there; the next one starts from the state it reached.

:func:`export_minari` (in :mod:`sgd_jax.data.importers.minari_export`) writes the other way round. Minari is an
optional dependency (``pip install -e ".[minari]"``), imported inside these functions only.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sgd_jax.core.errors import EnvironmentProblem, InputError
from sgd_jax.data.conventions import FINAL_ROW_MARK
from sgd_jax.data.format import DTYPES, FIELD_NAME_RE, KNOWN_FIELDS, TrajectoryFormatError
from sgd_jax.data.trajectory_set import TrajectorySet

__all__ = ["INSTALL_HINT", "META_KEY", "ROWS", "import_minari", "minari_module", "open_minari"]

INSTALL_HINT = 'pip install -e ".[minari]"'
#: The key of a Minari dataset's metadata.json under which :func:`export_minari` records the set it came from.
META_KEY = "sgd_jax"
ROWS = (
    f"T + 1 per trajectory: states {FINAL_ROW_MARK} (a Minari episode's T + 1 observations); action[T] is padding "
    "(0, no-op); reward[t], terminated[t] and truncated[t] came with the step into s_t (0 / False in row 0); any "
    "other field is an info, row t beside observation t"
)
STEP_FIELDS = ("obs", "action", "reward", "terminated", "truncated")
SUCCESS_INFOS = ("success", "is_success")
USE_OTHER = (
    "states for sub-goal discovery (python -m sgd_jax.subgoals); recorded in another simulator, so neither its "
    "actions nor a policy cloned from them carry over to this project's task as they are"
)


def minari_module() -> Any:
    """The ``minari`` package, or an :class:`EnvironmentProblem` saying how to install it."""
    try:
        import minari
    except ImportError as exc:
        raise EnvironmentProblem(f"the Minari commands need the optional minari ({exc}): {INSTALL_HINT}") from None
    return minari


def open_minari(dataset_dir: str | os.PathLike[str]) -> tuple[Any, Path, dict[str, Any]]:
    """A Minari dataset folder (its root, holding ``data/``, or ``data/`` itself): the ``MinariDataset``, its data
    folder and its raw metadata. TrajectoryFormatError naming the folder if it is not one."""
    root = Path(dataset_dir).absolute()
    if not root.is_dir():
        raise TrajectoryFormatError(root, "no such directory (expected a Minari dataset, a folder with data/)")
    data = root / "data" if (root / "data" / "metadata.json").is_file() else root
    if not (data / "metadata.json").is_file():
        raise TrajectoryFormatError(root, "not a Minari dataset: no data/metadata.json (nor metadata.json) in it")
    try:
        meta = json.loads((data / "metadata.json").read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise TrajectoryFormatError(data / "metadata.json", f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or not {"observation_space", "action_space", "data_format"} <= meta.keys():
        raise TrajectoryFormatError(
            data / "metadata.json",
            "not a Minari dataset's metadata (needs observation_space, action_space and data_format)",
        )
    minari = minari_module()
    try:
        dataset = minari.MinariDataset(data)
    except ImportError as exc:
        raise EnvironmentProblem(f"{data}: its {meta['data_format']!r} storage cannot be read here: {exc}") from None
    except (ValueError, KeyError, AssertionError, OSError, NotImplementedError) as exc:
        raise TrajectoryFormatError(data, f"not a readable Minari dataset: {type(exc).__name__}: {exc}") from None
    return dataset, data, meta


def _shape_text(space: Any) -> str:
    return f"{type(space).__name__} {list(getattr(space, 'shape', None) or [])}"


def keys_found(space: Any) -> str:
    """``observation [27], achieved_goal [2], desired_goal [2]`` for a Dict space, else its type and shape."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        return ", ".join(f"{k} {list(getattr(s, 'shape', None) or [])}" for k, s in space.spaces.items())
    return _shape_text(space)


def obs_layout(space: Any, obs_keys: Sequence[str] | None, where: Path) -> tuple[list[dict[str, Any]], list[int]]:
    """The observation layout: per source key (None for a Box) its shape and columns; and the per-step obs shape."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        if obs_keys:
            raise InputError(f"{where}: --obs-keys picks keys of Dict observations; these are a {_shape_text(space)}")
        return [{"key": None, "shape": list(space.shape), "columns": [0, math.prod(space.shape)]}], list(space.shape)
    if not isinstance(space, spaces.Dict):
        raise TrajectoryFormatError(where, f"observations are a {type(space).__name__}; only Box or Dict of Box import")
    keys = list(obs_keys) if obs_keys else list(space.spaces)
    found = keys_found(space)
    if len(set(keys)) != len(keys) or not keys:
        raise InputError(f"{where}: --obs-keys {','.join(keys)!r} names a key twice or none; keys found: {found}")
    layout, start = [], 0
    for key in keys:
        sub = space.spaces.get(key)
        if sub is None or not isinstance(sub, spaces.Box):
            what = "no such key" if sub is None else f"a {type(sub).__name__}, not a Box (pick Boxes with --obs-keys)"
            raise InputError(f"{where}: observation key {key!r}: {what}; keys found: {found}")
        width = math.prod(sub.shape)
        layout.append({"key": key, "shape": list(sub.shape), "columns": [start, start + width]})
        start += width
    return layout, [start]


def _check_task_obs(task: str, shape: list[int], expected: Sequence[int], space: Any, keys: list[str], where: Path):
    """InputError naming the layout found and the task's shape unless they agree."""
    if list(shape) == list(expected):
        return
    if keys:
        found = f"(--obs-keys {','.join(keys)}) have shape {list(shape)}; keys found: {keys_found(space)}"
        fix = "pick keys that fit with --obs-keys, or import"
    else:
        found, fix = f"are a {_shape_text(space)}", "import"
    raise InputError(
        f"{where}: the observations {found}; task {task!r} observes {list(expected)}: {fix} under a task name of "
        "your own (its states then serve sub-goal discovery only)"
    )


def source_episodes(dataset: Any, where: Path) -> Iterable[Any]:
    """The dataset's episodes; a storage that fails to read one (a missing group, a bad file) names the dataset."""
    episodes = iter(dataset.iterate_episodes())
    while True:
        try:
            ep = next(episodes)
        except StopIteration:
            return
        except (KeyError, IndexError, OSError, ValueError, AssertionError) as exc:
            raise TrajectoryFormatError(where, f"an unreadable episode: {type(exc).__name__}: {exc}") from None
        yield ep


def action_kind(space: Any, where: Path) -> tuple[np.dtype, tuple[int, ...]]:
    """dtype and per-step shape of the stored actions (Discrete values are kept as they are, its start included);
    other spaces are refused."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        return np.dtype(np.float32), tuple(space.shape)
    if isinstance(space, spaces.Discrete):
        return np.dtype(np.int32), ()
    raise TrajectoryFormatError(where, f"actions are a {type(space).__name__}; only Box or Discrete import")


def _finite(name: str, arr: np.ndarray, episode: int, where: Path) -> np.ndarray:
    if arr.dtype.kind == "f":
        bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
        if bad.any():
            step = int(np.argmax(bad))
            what = "NaN" if np.isnan(arr[step]).any() else "inf"
            raise TrajectoryFormatError(where, f"episode {episode}: {name} contain {what} at step {step}")
    return arr


def _as(name: str, value: Any, dtype: Any, rows: int, episode: int, where: Path) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim == 0 or arr.shape[0] != rows:
        got = "a scalar" if arr.ndim == 0 else f"{arr.shape[0]} rows"
        raise TrajectoryFormatError(where, f"episode {episode}: {name} has {got}, expected {rows}")
    if arr.dtype.kind not in "biuf":
        raise TrajectoryFormatError(where, f"episode {episode}: {name} has dtype {arr.dtype}, not a number")
    with np.errstate(over="ignore", invalid="ignore"):
        return _finite(name, arr.astype(dtype, copy=False) if dtype is not None else arr, episode, where)


def _episode(ep: Any, layout: list[dict[str, Any]], act: tuple[np.dtype, tuple[int, ...]], where: Path):
    """One episode's arrays, checked: obs [T + 1, ...] float32, action [T, ...], reward [T], flags [T], infos."""
    n = len(ep.rewards)
    if n == 0:
        raise TrajectoryFormatError(where, f"episode {ep.id}: empty (0 steps, one observation)")
    if layout[0]["key"] is None:
        obs = _as("observations", ep.observations, np.float32, n + 1, ep.id, where)
    else:
        parts = [_as(f"observations[{part['key']!r}]", ep.observations[part["key"]], np.float32, n + 1, ep.id, where)
                 for part in layout]  # fmt: skip
        obs = np.concatenate([p.reshape(n + 1, -1) for p in parts], axis=1)
    action = _as("actions", ep.actions, act[0], n, ep.id, where)
    reward = _as("rewards", ep.rewards, None, n, ep.id, where)
    reward = reward if reward.dtype.kind == "f" else reward.astype(np.float64)
    flags = [_as(name, getattr(ep, name), bool, n, ep.id, where) for name in ("terminations", "truncations")]
    return {"id": int(ep.id), "obs": obs, "action": action, "reward": reward, "flags": flags,
            "infos": flat_infos(ep.infos), "source_obs": ep.observations}  # fmt: skip


def flat_infos(infos: Any, prefix: str = "") -> dict[str, Any]:
    """Nested info dicts flattened to ``"a/b" -> value``."""
    out: dict[str, Any] = {}
    for key, value in (infos or {}).items():
        if isinstance(value, Mapping):
            out.update(flat_infos(value, f"{prefix}{key}/"))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _field_name(key: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_]", "_", key)
    return name if FIELD_NAME_RE.match(name) else f"info_{name}"


def _info_problem(name: str, arrays: list[Any], rows: list[int]) -> str | None:
    """Why the info ``name`` (one value per episode) cannot be a field, or None."""
    if any(a is None for a in arrays):
        return "missing in some episodes"
    arrs = [np.asarray(a) for a in arrays]
    first = arrs[0]
    if first.dtype.name not in DTYPES:
        return f"dtype {first.dtype} is not numeric"
    for arr, n in zip(arrs, rows, strict=True):
        if arr.ndim == 0 or arr.shape[0] != n or arr.shape[1:] != first.shape[1:] or arr.dtype != first.dtype:
            return "not one row per observation of one shape and dtype in every episode"
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            return "holds NaN or inf"
    known = KNOWN_FIELDS.get(name)
    if known is not None:
        kinds = {"float32": "f", "int32": "iu"}
        if (known[1] is not None and first.shape[1:] != known[1]) or first.dtype.kind not in kinds[known[0][0]]:
            return f"the field {name!r} has a fixed meaning its values do not fit"
    return None


def _infos_plan(episodes: list[dict[str, Any]], layout: list[dict[str, Any]]) -> dict[str, Any]:
    """Which infos become fields, which one gives success, where ``xy`` comes from, and what was skipped."""
    rows = [ep["obs"].shape[0] for ep in episodes]
    keys = list(dict.fromkeys(k for ep in episodes for k in ep["infos"]))
    success_key = next((k for k in SUCCESS_INFOS if k in keys), None)
    fields: dict[str, str] = {}
    skipped: dict[str, str] = {}
    for key in keys:
        problem = _info_problem(_field_name(key), [ep["infos"].get(key) for ep in episodes], rows)
        name = _field_name(key)
        if key == success_key:
            if problem is not None:
                skipped[key], success_key = problem, None
        elif problem is None and (name in STEP_FIELDS or name in fields.values() or name == "lengths"):
            skipped[key] = f"its field name {name!r} is taken"
        elif problem is not None:
            skipped[key] = problem
        else:
            fields[key] = name
    goal = next((p for p in layout if p["key"] == "achieved_goal" and p["shape"] == [2]), None)
    xy_from = None
    if "xy" not in fields.values() and goal is not None:
        xy_from = "observations/achieved_goal"
    return {"fields": fields, "skipped": skipped, "success": success_key, "xy_from": xy_from}


def _segments(flags: list[np.ndarray]) -> list[tuple[int, int]]:
    """Step ranges [a, b): an episode cut after each flagged step but its last."""
    ends = np.flatnonzero((flags[0] | flags[1])[:-1]) + 1
    bounds = [0, *ends.tolist(), len(flags[0])]
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _trajectories(episodes: list[dict[str, Any]], plan: dict[str, Any]) -> tuple[list[dict], list, list, list]:
    """The trajectories (T + 1 rows each), their returns, success flags and source episode ids."""
    trajs, returns, success, source = [], [], [], []
    for ep in episodes:
        for a, b in _segments(ep["flags"]):
            pad = np.zeros((1, *ep["action"].shape[1:]), ep["action"].dtype)
            traj = {
                "obs": ep["obs"][a : b + 1],
                "action": np.concatenate([ep["action"][a:b], pad]),
                "reward": np.concatenate([np.zeros(1, ep["reward"].dtype), ep["reward"][a:b]]),
                "terminated": np.concatenate([[False], ep["flags"][0][a:b]]),
                "truncated": np.concatenate([[False], ep["flags"][1][a:b]]),
            }
            for key, name in plan["fields"].items():
                traj[name] = np.asarray(ep["infos"][key])[a : b + 1]
            if plan["xy_from"] is not None:
                traj["xy"] = np.asarray(ep["source_obs"]["achieved_goal"], np.float32)[a : b + 1]
            trajs.append(traj)
            returns.append(float(ep["reward"][a:b].sum(dtype=np.float64)))
            if plan["success"] is not None:
                success.append(bool(np.any(np.asarray(ep["infos"][plan["success"]])[a + 1 : b + 1])))
            source.append(ep["id"])
    return trajs, returns, success, source


def _task_fit(task_obs_shape: Any, task_action: Mapping[str, Any] | None, action: np.ndarray) -> dict[str, Any]:
    if task_obs_shape is None:
        return {"registered": False}
    fits = None
    if task_action is not None:
        if task_action.get("kind") == "discrete":
            fits = action.ndim == 1 and action.dtype.kind in "iu" and int(action.max()) < int(task_action["n"])
        else:
            fits = action.ndim == 2 and action.dtype.kind == "f" and action.shape[1] == task_action.get("size")
    return {"registered": True, "obs_fits": True, "actions_fit": fits, "task_action": dict(task_action or {})}


def import_minari(
    dataset_dir: str | os.PathLike[str],
    task: str,
    *,
    obs_keys: Sequence[str] | None = None,
    task_obs_shape: Sequence[int] | None = None,
    task_action: Mapping[str, Any] | None = None,
) -> TrajectorySet:
    """Imports a local Minari dataset's episodes as a trajectory set (the mapping: the module docstring).

    Args:
      dataset_dir: the dataset's folder (the one holding ``data/``, or ``data/`` itself). Nothing is downloaded.
      task: the task name to record.
      obs_keys: for Dict observations, the keys to concatenate, in order (default: all, in the dataset's order).
      task_obs_shape: the task's observation shape where the task is one of this project's (the command line
        passes it); observations of another shape are refused, naming the keys found.
      task_action: ``{"kind": "continuous", "size": A}`` or ``{"kind": "discrete", "n": K}``: whether the
        actions fit is recorded in ``generator["task_check"]`` (sub-goal discovery does not need them to).

    Returns:
      The set (validated): provenance in ``generator`` (``kind: "import"``, ``source_format: "minari"``).

    Raises:
      TrajectoryFormatError / InputError: naming the dataset and the problem (not a Minari dataset, an empty
        episode, NaN, observations that do not fit the task, an unknown key). EnvironmentProblem: no minari.
    """
    dataset, data, meta = open_minari(dataset_dir)
    layout, shape = obs_layout(dataset.observation_space, obs_keys, data)
    keys = [p["key"] for p in layout if p["key"] is not None]
    if task_obs_shape is not None:
        _check_task_obs(task, shape, task_obs_shape, dataset.observation_space, keys, data)
    act = action_kind(dataset.action_space, data)
    episodes = [_episode(ep, layout, act, data) for ep in source_episodes(dataset, data)]
    if not episodes:
        raise TrajectoryFormatError(data, "the dataset holds no episodes")
    plan = _infos_plan(episodes, layout)
    trajs, returns, success, source = _trajectories(episodes, plan)
    exported = meta.get(META_KEY) if isinstance(meta.get(META_KEY), dict) else None
    generator = _generator(dataset, data, meta, layout, keys, plan, episodes, source)
    generator["task_check"] = _task_fit(task_obs_shape, task_action, np.concatenate([t["action"] for t in trajs]))
    generator["use"] = _use(exported, task)
    obs_spec = {"shape": shape, "dtype": "float32", "kind": "pixels" if len(shape) == 3 else "state"}
    task_config: dict[str, Any] = {}
    if exported is not None and exported.get("task") == task:
        task_config = dict(exported.get("task_config") or {})
        original = exported.get("obs_spec") or {}
        obs_spec = dict(original) if not keys and original.get("shape") == shape else obs_spec
    if keys:
        obs_spec["minari_keys"] = layout
    return TrajectorySet.from_list(
        trajs,
        task=task,
        task_config=task_config,
        obs_spec=obs_spec,
        generator=generator,
        returns=None if exported is not None and exported.get("returns_known") is False else returns,
        success=success if plan["success"] is not None else None,
        extra={"rows": ROWS},
    )


def _use(exported: dict[str, Any] | None, task: str) -> str:
    """What the set is good for: this project's own exported set comes back as it was; anything else is states."""
    if exported is None or exported.get("task") != task:
        return USE_OTHER
    original = exported.get("generator") if isinstance(exported.get("generator"), dict) else {}
    if original.get("kind") == "import" and original.get("source_format") == "minari":
        return str(original.get("use", USE_OTHER))
    return "this project's own set, exported and imported back (its states and actions as they were)"


def _generator(dataset: Any, data: Path, meta: dict, layout: list, keys: list, plan: dict, episodes: list,
               source: list[int]) -> dict[str, Any]:  # fmt: skip
    """Where the set came from: the dataset, its spaces (Minari's serialised form), keys, infos and splits."""
    env_spec = getattr(dataset, "env_spec", None)
    splits = sum(len(_segments(ep["flags"])) > 1 for ep in episodes)
    sample = episodes[0]["source_obs"]
    dtypes: Iterable[str] = (
        [str(np.asarray(sample[p["key"]]).dtype) for p in layout] if keys else [str(np.asarray(sample).dtype)]
    )
    generator = {
        "kind": "import",
        "source_format": "minari",
        "source": str(data),
        "dataset_id": str(meta.get("dataset_id")),
        "minari_version": str(meta.get("minari_version")),
        "minari_installed": str(minari_module().__version__),
        "data_format": str(meta["data_format"]),
        "env_id": None if env_spec is None else str(env_spec.id),
        "observation_space": str(meta["observation_space"]),
        "action_space": str(meta["action_space"]),
        "obs_keys": keys or None,
        "source_obs_dtypes": sorted(set(dtypes)),
        "has_actions": bool(math.prod(action_kind(dataset.action_space, data)[1])),
        "episodes": len(episodes),
        "episodes_split": int(splits),
        "source_episodes": source,
        "success_from": None if plan["success"] is None else f"infos/{plan['success']}",
        "xy_from": plan["xy_from"],
        "infos": {"fields": plan["fields"], "skipped": plan["skipped"]},
    }
    if isinstance(meta.get(META_KEY), dict):
        generator["exported_from"] = meta[META_KEY]
    return generator
