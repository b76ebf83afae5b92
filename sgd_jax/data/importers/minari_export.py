"""A trajectory set written as a Minari dataset (HDF5 storage), which ``minari.load_dataset`` reads back.

Each trajectory of R rows becomes one episode of R - 1 steps: its R observations are the episode's (Minari stores
T + 1 for T steps) and its first R - 1 actions the episode's. For a set with a final row (an MPC set, or one
imported from Minari: :func:`sgd_jax.data.has_final_row`) the action dropped is the no-op padding; for an RL set
(rows (s_t, a_t) without the state the last step reached) it is the last action, whose outcome the set does not
hold: the metadata says so (``dropped_last_actions``). Rewards: the ``reward`` field where there is one (rows 1..T
of a final-row set), else each trajectory's return on its last step, else zeros. Terminations and truncations: the
``terminated`` / ``truncated`` fields of a final-row set, else the last step terminated if the trajectory succeeded
and truncated otherwise. Every other field becomes an info (one row per observation), and the success flags an info
``success`` true on the last row of a successful trajectory. The set's own meta (task, configs, generator, the
fingerprint) goes under ``metadata.json``'s key ``"sgd_jax"``, so an import restores it.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from sgd_jax.core.errors import InputError
from sgd_jax.data.conventions import fingerprint, has_final_row
from sgd_jax.data.format import FORMAT, VERSION
from sgd_jax.data.importers.minari import META_KEY, minari_module
from sgd_jax.data.trajectory_set import TrajectorySet

__all__ = ["DATA_FORMAT", "SUMMARY_KEYS", "dataset_id_for", "export_minari", "load_hint"]

#: The storage written: HDF5 (h5py, ~11 MB), not Arrow (pyarrow, ~170 MB).
DATA_FORMAT = "hdf5"
#: The keys of the export's record that its summary repeats.
SUMMARY_KEYS = ("final_row", "dropped_last_actions", "rewards_from", "flags_from", "infos")
_ID_RE = re.compile(r"(?:[-_\w][-_\w/]*[-_\w]+/)?[-_\w]+?-v\d+")


def dataset_id_for(out: Path, dataset_id: str | None) -> str:
    """The id to record: ``dataset_id`` if given (``(namespace/)name-vN``), else OUT_DIR's name (``-v0`` added if it
    has no version)."""
    if dataset_id is None:
        name = out.name if re.fullmatch(r".+-v\d+", out.name) else f"{out.name}-v0"
        if _ID_RE.fullmatch(name):
            return name
        raise InputError(f"{out}: its name makes no Minari dataset id; pass --dataset-id (namespace/)name-vN")
    if not _ID_RE.fullmatch(dataset_id):
        raise InputError(f"--dataset-id {dataset_id!r}: expected (namespace/)name-vN, e.g. ant_target-v0")
    return dataset_id


def load_hint(out: Path, dataset_id: str) -> dict[str, str]:
    """How to read the dataset back: ``minari.load_dataset(id)`` under ``MINARI_DATASETS_PATH`` where OUT_DIR ends in
    the id's path, and ``minari.MinariDataset(OUT_DIR/data)`` always."""
    parts = tuple(dataset_id.split("/"))
    hint = {"minari.MinariDataset": str(out / "data")}
    if out.parts[-len(parts) :] == parts:
        hint["MINARI_DATASETS_PATH"] = str(out.parents[len(parts) - 1])
        hint["minari.load_dataset"] = dataset_id
    return hint


def _recorded_space(tset: TrajectorySet, which: str) -> Any:
    """The source's space recorded by an import from Minari (deserialised), or None."""
    text = tset.generator.get(which) if tset.generator.get("source_format") == "minari" else None
    if not isinstance(text, str):
        return None
    from minari.serialization import deserialize_space

    try:
        return deserialize_space(text)
    except (ValueError, KeyError, TypeError, NotImplementedError):
        return None


def _bounds(space: Any, layout: list[dict[str, Any]] | None, shape: tuple[int, ...]) -> tuple[Any, Any]:
    """The observation bounds: the recorded source Box's (or its selected Dict keys', concatenated), else +-inf."""
    from gymnasium import spaces

    try:
        if isinstance(space, spaces.Box) and not layout:
            low, high = space.low, space.high
        elif isinstance(space, spaces.Dict) and layout:
            low = np.concatenate([space.spaces[p["key"]].low.reshape(-1) for p in layout])
            high = np.concatenate([space.spaces[p["key"]].high.reshape(-1) for p in layout])
        else:
            raise KeyError
        return np.asarray(low, np.float32).reshape(shape), np.asarray(high, np.float32).reshape(shape)
    except (KeyError, ValueError, AttributeError):
        return np.full(shape, -np.inf, np.float32), np.full(shape, np.inf, np.float32)


def _spaces(tset: TrajectorySet) -> tuple[Any, Any]:
    """The exported observation space (float32 Box) and action space (the recorded one where it fits; else a Box
    in [-1, 1] if every action lies there, as this project's tasks clip to it, else unbounded; Discrete(max + 1))."""
    from gymnasium import spaces

    obs_shape = tuple(tset.fields["obs"].shape[1:])
    low, high = _bounds(_recorded_space(tset, "observation_space"), tset.obs_spec.get("minari_keys"), obs_shape)
    obs_space = spaces.Box(low, high, obs_shape, np.float32)
    action = np.asarray(tset.fields["action"])
    recorded = _recorded_space(tset, "action_space")
    if action.dtype.kind in "iu":
        if isinstance(recorded, spaces.Discrete):
            return obs_space, recorded
        return obs_space, spaces.Discrete(int(action.max()) + 1 if action.size else 1)
    shape = tuple(action.shape[1:])
    if isinstance(recorded, spaces.Box) and tuple(recorded.shape) == shape:
        return obs_space, spaces.Box(recorded.low.astype(np.float32), recorded.high.astype(np.float32), shape)
    bound = 1.0 if action.size == 0 or float(np.abs(action).max()) <= 1.0 else np.inf
    return obs_space, spaces.Box(-bound, bound, shape, np.float32)


def _plan(tset: TrajectorySet) -> dict[str, Any]:
    """Where rewards and flags come from, and which fields become infos."""
    final = has_final_row(tset)
    fields = tset.fields
    reward = fields.get("reward")
    scalar_reward = reward is not None and reward.ndim == 1 and reward.dtype.kind in "biuf"
    if scalar_reward:
        rewards_from = "field reward, rows 1..T" if final else "field reward, rows 0..T-1"
    else:
        rewards_from = "returns (on each trajectory's last step)" if tset.returns is not None else "none (zeros)"
    flags = final and all(fields.get(n) is not None and fields[n].ndim == 1 for n in ("terminated", "truncated"))
    used = {"obs", "action", *(["reward"] if scalar_reward else []), *(["terminated", "truncated"] if flags else [])}
    infos = [name for name in fields if name not in used]
    return {
        "final_row": final,
        "reward_field": scalar_reward,
        "rewards_from": rewards_from,
        "flags_from": "fields terminated, truncated" if flags else "success (terminated if it succeeded, or truncated)",
        "flag_fields": flags,
        "infos": infos,
        "success_info": tset.success is not None and "success" not in fields,
    }


def _episode(tset: TrajectorySet, i: int, plan: dict[str, Any]) -> dict[str, Any]:
    """Trajectory ``i`` as a Minari episode's arrays."""
    traj = tset.trajectory(i)
    rows = int(tset.lengths[i])
    n = rows - 1
    if plan["reward_field"]:
        r = np.asarray(traj["reward"])
        rewards = r[1:] if plan["final_row"] else r[:n]
        rewards = rewards if rewards.dtype.kind == "f" else rewards.astype(np.float64)
    else:
        rewards = np.zeros(n, np.float64)
        if tset.returns is not None:
            rewards[-1] = tset.returns[i]
    if plan["flag_fields"]:
        term, trunc = (np.asarray(traj[k][1:], bool) for k in ("terminated", "truncated"))
    else:
        term, trunc = np.zeros(n, bool), np.zeros(n, bool)
        succeeded = bool(tset.success[i]) if tset.success is not None else False
        (term if succeeded else trunc)[-1] = True
    infos = {name: np.asarray(traj[name]) for name in plan["infos"]}
    if plan["success_info"]:
        infos["success"] = np.zeros(rows, bool)
        infos["success"][-1] = bool(tset.success[i])
    return {
        "observations": np.asarray(traj["obs"]),
        "actions": np.asarray(traj["action"][:n]),
        "rewards": rewards,
        "terminations": term,
        "truncations": trunc,
        "infos": infos or None,
    }


def _metadata(tset: TrajectorySet, dataset_id: str, plan: dict[str, Any], minari: Any) -> dict[str, Any]:
    dropped = not plan["final_row"] and tset.has_actions
    own = {
        "format": FORMAT,
        "version": VERSION,
        "task": tset.task,
        "task_config": tset.task_config,
        "obs_spec": tset.obs_spec,
        "generator": tset.generator,
        "extra": tset.extra,
        "fingerprint": fingerprint(tset),
        "final_row": plan["final_row"],
        "dropped_last_actions": dropped,
        "rewards_from": plan["rewards_from"],
        "flags_from": plan["flags_from"],
        "returns_known": tset.returns is not None or plan["reward_field"],
        "success_known": tset.success is not None,
        "infos": plan["infos"] + (["success"] if plan["success_info"] else []),
    }
    return {
        "dataset_id": dataset_id,
        "minari_version": str(minari.__version__),
        "algorithm_name": f"sgd-jax set ({tset.generator.get('kind', 'unknown')})",
        "description": (
            f"{tset.num_trajectories} trajectories of the sgd-jax task {tset.task!r}, exported by "
            "`python -m sgd_jax.trajectories export-minari`"
            + ("; each trajectory's last action (its outcome not recorded) is dropped" if dropped else "")
        ),
        META_KEY: own,
    }


def export_minari(
    tset: TrajectorySet, out_dir: str | os.PathLike[str], *, dataset_id: str | None = None
) -> dict[str, Any]:
    """Writes ``tset`` as a Minari dataset at ``out_dir`` (``out_dir/data/``: metadata.json, main_data.hdf5).

    The dataset is written into a hidden temporary folder next to ``out_dir`` and renamed into place: on any failure
    nothing is left. The mapping is the module docstring's.

    Args:
      tset: the set; every trajectory needs at least 2 rows (one step).
      out_dir: the folder to create; it must not exist.
      dataset_id: the Minari id ``(namespace/)name-vN`` (default: ``out_dir``'s name, ``-v0`` added if needed).

    Returns:
      A JSON-able summary: where, the id, episodes, steps, how to load it back, and the mapping used.

    Raises:
      FileExistsError: ``out_dir`` exists. InputError / TrajectoryFormatError: a bad id, a one-row trajectory.
      EnvironmentProblem: minari is not installed.
    """
    minari = minari_module()
    from minari.data_collector import EpisodeBuffer
    from minari.dataset.minari_storage import MinariStorage

    out = Path(out_dir).absolute()
    if out.exists() or out.is_symlink():
        raise FileExistsError(f"{out}: already exists (a Minari dataset is written to a new folder)")
    dataset_id = dataset_id_for(out, dataset_id)
    short = np.flatnonzero(tset.lengths < 2)
    if short.size:
        raise InputError(
            f"trajectory {int(short[0])} has one row ({short.size} of {tset.num_trajectories} do): a Minari episode "
            "needs a step, two observations"
        )
    plan = _plan(tset)
    metadata = _metadata(tset, dataset_id, plan, minari)
    obs_space, action_space = _spaces(tset)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        storage = MinariStorage.new(
            tmp / "data", observation_space=obs_space, action_space=action_space, data_format=DATA_FORMAT,
            jpeg_encoding=False,
        )  # fmt: skip
        storage.update_metadata(metadata)
        episodes = (EpisodeBuffer(id=i, **_episode(tset, i, plan)) for i in range(tset.num_trajectories))
        storage.update_episodes(episodes)
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {
        "written": str(out),
        "dataset_id": dataset_id,
        "data_format": DATA_FORMAT,
        "episodes": tset.num_trajectories,
        "steps": int(tset.total_steps - tset.num_trajectories),
        "load": load_hint(out, dataset_id),
        **{k: v for k, v in metadata[META_KEY].items() if k in SUMMARY_KEYS},
    }
