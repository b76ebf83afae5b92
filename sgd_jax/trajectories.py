"""The one on-disk format for sets of expert trajectories of varying length: write, validate, load, pad.

Format (version 1)
==================

A *trajectory set* is one directory. It holds:

``meta.json``
    A UTF-8 JSON object (strict JSON: no ``NaN``/``Infinity``) with these keys, and no others:

    ``format`` (str)
        Always ``"sgd-jax-trajectories"``.
    ``version`` (int)
        Always ``1`` for this format. A reader refuses versions it does not know.
    ``task`` (str)
        Non-empty task name, e.g. ``"ball_maze"``.
    ``task_config`` (object)
        Free-form configuration of the task the trajectories were recorded in.
    ``obs_spec`` (object)
        Describes ``obs``, e.g. ``{"shape": [obs_dim], "dtype": "float32", "kind": "state"}``. If it
        has ``shape`` / ``dtype`` they must agree with the ``obs`` array.
    ``generator`` (object)
        Who generated the set and how, free-form, e.g. ``{"kind": "mpc", "params": {...}}``. Sets
        imported from a states-only folder say ``{"kind": "import", "source": ..., "has_actions": false}``.
    ``num_trajectories`` (int)
        N, the number of trajectories; equals ``len(lengths.npy)``.
    ``returns`` (list of N numbers, or null)
        Per-trajectory return (finite), or ``null`` when unknown (e.g. imported sets).
    ``success`` (list of N booleans, or null)
        Per-trajectory success flag, or ``null`` when unknown.
    ``fields`` (object)
        ``name -> {"dtype": <numpy dtype name>, "shape": <per-step shape, list of ints>}`` for every
        per-step field, i.e. for every ``<name>.npy`` in the directory except ``lengths.npy``.
    ``extra`` (object, optional)
        Anything else, free-form.

``lengths.npy``
    ``int64 [N]``: the length T_i >= 1 of each trajectory, in order.

``<name>.npy``, one per entry of ``fields``
    A plain (non-pickled) NumPy ``.npy`` array ``[sum_i T_i, *shape]``: the per-step values of all
    trajectories concatenated along time, trajectory 0 first. Trajectory ``i`` is rows
    ``offsets[i]:offsets[i + 1]`` with ``offsets = [0, cumsum(lengths)]``. Float fields hold no NaN/inf.

Field names match ``[A-Za-z_][A-Za-z0-9_]*`` and are not ``lengths``. Allowed dtypes: ``bool``,
``int8/16/32/64``, ``uint8/16/32/64``, ``float16/32/64``. Fields with a fixed meaning:

- ``obs``: float32, per-step shape ``[obs_dim]`` for state tasks (any non-empty shape) -- states. Required.
- ``action``: float32 ``[*action_shape]``, or int32 ``[]`` for discrete actions. Required; a zero-width
  float32 ``[0]`` marks a set without actions.
- ``xy``: float32 ``[2]`` -- planar position, for sub-goal maps. Optional.
- ``ring``: int32 ``[]`` -- ball_maze's true ring index. Optional.

Any other named field with the same leading length may be added (rewards, dones, ...). A set recorded
without actions (e.g. imported from the paper's public code, one state array per trajectory) stores
``action`` as ``float32 [sum T, 0]``; :func:`load` refuses it unless ``require`` leaves out ``"action"``.
Other files in the directory (a README, say) are ignored; ``.npy`` files not listed in ``fields`` are an
error. Readers accept any integer dtype for ``lengths.npy``.

Writing a compatible set with NumPy alone::

    import json, os
    import numpy as np

    obs = [np.zeros((50, 4), np.float32), np.ones((70, 4), np.float32)]
    act = [np.zeros((50, 2), np.float32), np.zeros((70, 2), np.float32)]
    os.makedirs("my_set")
    np.save("my_set/obs.npy", np.concatenate(obs))
    np.save("my_set/action.npy", np.concatenate(act))
    np.save("my_set/lengths.npy", np.array([50, 70], dtype=np.int64))
    meta = {
        "format": "sgd-jax-trajectories", "version": 1, "task": "point_maze", "task_config": {},
        "obs_spec": {"shape": [4], "dtype": "float32", "kind": "state"},
        "generator": {"kind": "handwritten"}, "num_trajectories": 2,
        "returns": [1.0, 0.5], "success": [True, False],
        "fields": {"obs": {"dtype": "float32", "shape": [4]}, "action": {"dtype": "float32", "shape": [2]}},
        "extra": {},
    }
    with open("my_set/meta.json", "w") as f:
        json.dump(meta, f)

This module writes sets atomically (:func:`save`), validates them completely on load (:func:`load`,
raising :class:`TrajectoryFormatError` naming the file and the problem), pads them into ``[N, T_max]``
batches (:func:`padded`), imports the paper's states-only folders (:func:`import_state_folder`) and has a
small CLI::

    python -m sgd_jax.trajectories import SRC_DIR DST_DIR --task NAME [--pattern GLOB] [--overwrite]
    python -m sgd_jax.trajectories info DIR
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "DTYPES",
    "FORMAT",
    "LENGTHS_FILE",
    "META_FILE",
    "REQUIRED_FIELDS",
    "VERSION",
    "PaddedBatch",
    "TrajectoryFormatError",
    "TrajectorySet",
    "import_state_folder",
    "load",
    "main",
    "padded",
    "save",
    "summary",
    "validate",
]

FORMAT = "sgd-jax-trajectories"
VERSION = 1
META_FILE = "meta.json"
LENGTHS_FILE = "lengths.npy"
REQUIRED_FIELDS: tuple[str, ...] = ("obs", "action")
DTYPES: frozenset[str] = frozenset(
    "bool int8 int16 int32 int64 uint8 uint16 uint32 uint64 float16 float32 float64".split()
)

# Fields with a fixed meaning: allowed dtypes and (if fixed) per-step shape.
_KNOWN_FIELDS: dict[str, tuple[tuple[str, ...], tuple[int, ...] | None]] = {
    "obs": (("float32",), None),
    "action": (("float32", "int32"), None),
    "xy": (("float32",), (2,)),
    "ring": (("int32",), ()),
}
_META_REQUIRED_KEYS = frozenset(
    "format version task task_config obs_spec generator num_trajectories returns success fields".split()
)
_META_OPTIONAL_KEYS = frozenset({"extra"})
_FIELD_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_IN_MEMORY = "<in-memory trajectory set>"
# The NaN/inf scan reads at most this many elements at a time (bounded memory on memory-mapped fields).
_FINITE_CHECK_CHUNK = 1 << 22
_INT32 = np.iinfo(np.int32)


class TrajectoryFormatError(ValueError):
    """A trajectory set, on disk or in memory, breaks the format.

    Attributes:
      path: the offending file (full path; ``<in-memory trajectory set>/<file>`` for unsaved sets).
      problem: what is wrong with it.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.problem))


@dataclasses.dataclass(frozen=True)
class _Where:
    """Where a set lives (a directory, or nowhere yet), to name files in error messages."""

    root: Path | None

    def file(self, name: str) -> str:
        return str(self.root / name) if self.root is not None else f"{_IN_MEMORY}/{name}"

    def error(self, name: str, problem: str) -> TrajectoryFormatError:
        return TrajectoryFormatError(self.file(name), problem)


def _to_json_value(value: Any) -> Any:
    """Normalises a JSON-able value (NumPy scalars/arrays, tuples) to what a JSON round trip gives back."""

    def default(obj: Any) -> Any:
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")

    try:
        return json.loads(json.dumps(value, default=default))
    except (TypeError, ValueError):
        return value  # left as is; the validator reports it


def _to_tuple(values: Any, convert: Any) -> Any:
    if values is None or isinstance(values, str | bytes | Mapping):
        return values
    try:
        items = list(values)
    except TypeError:
        return values
    return tuple(convert(v.item() if isinstance(v, np.generic) else v) for v in items)


def _as_float(v: Any) -> Any:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else v


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class TrajectorySet:
    """N trajectories of varying length, every per-step field concatenated along time.

    Construction does not validate (it is cheap, and lets :func:`load` hand over memory-mapped arrays);
    :meth:`from_list`, :func:`save` and :func:`load` do, through :func:`validate`.

    Attributes:
      fields: name -> array ``[sum T, *per_step_shape]``; always has ``obs`` and ``action``.
      lengths: int64 ``[N]``, read-only; T_i >= 1 for each trajectory.
      task: task name.
      task_config: free-form task configuration (JSON object).
      obs_spec: description of ``obs``, e.g. ``{"shape": [obs_dim], "dtype": "float32", "kind": "state"}``.
      generator: who generated the set and how (JSON object), e.g. ``{"kind": "mpc", ...}``.
      returns: per-trajectory return, length N, or None when unknown.
      success: per-trajectory success flag, length N, or None when unknown.
      extra: anything else (JSON object).
    """

    fields: dict[str, np.ndarray]
    lengths: np.ndarray
    task: str
    task_config: dict[str, Any] = dataclasses.field(default_factory=dict)
    obs_spec: dict[str, Any] = dataclasses.field(default_factory=dict)
    generator: dict[str, Any] = dataclasses.field(default_factory=dict)
    returns: tuple[float, ...] | None = None
    success: tuple[bool, ...] | None = None
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        setattr_ = functools.partial(object.__setattr__, self)
        setattr_("fields", dict(self.fields))
        lengths = np.asarray(self.lengths)
        lengths = lengths.astype(np.int64) if lengths.dtype.kind in "iu" else lengths.copy()
        lengths.setflags(write=False)
        setattr_("lengths", lengths)
        for name in ("task_config", "obs_spec", "generator", "extra"):
            setattr_(name, _to_json_value(getattr(self, name)))
        setattr_("returns", _to_tuple(self.returns, _as_float))
        setattr_("success", _to_tuple(self.success, lambda v: v))

    def __repr__(self) -> str:
        specs = ", ".join(f"{k}: {v['dtype']}{v['shape']}" for k, v in self.field_specs.items())
        return (
            f"TrajectorySet(task={self.task!r}, num_trajectories={self.num_trajectories}, "
            f"total_steps={self.total_steps}, fields={{{specs}}})"
        )

    @property
    def num_trajectories(self) -> int:
        """N, the number of trajectories."""
        return int(self.lengths.shape[0])

    @property
    def total_steps(self) -> int:
        """sum_i T_i, the leading dimension of every field."""
        return int(self.lengths.sum())

    @functools.cached_property
    def offsets(self) -> np.ndarray:
        """int64 ``[N + 1]``, read-only: trajectory i is rows ``offsets[i]:offsets[i + 1]`` of every field."""
        offsets = np.zeros(self.lengths.shape[0] + 1, dtype=np.int64)
        np.cumsum(self.lengths, out=offsets[1:])
        offsets.setflags(write=False)
        return offsets

    @property
    def field_specs(self) -> dict[str, dict[str, Any]]:
        """name -> ``{"dtype": str, "shape": list[int]}`` (per-step shape), as in meta.json's ``fields``."""
        return {
            name: {"dtype": arr.dtype.name, "shape": [int(d) for d in arr.shape[1:]]}
            for name, arr in self.fields.items()
        }

    @property
    def has_actions(self) -> bool:
        """False for states-only sets, whose ``action`` field has zero width (``[sum T, 0]``)."""
        action = self.fields.get("action")
        return action is not None and int(np.prod(action.shape[1:], dtype=np.int64)) > 0

    def _index(self, i: int) -> int:
        n = self.num_trajectories
        index = int(i)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(f"trajectory index {i} out of range for a set of {n} trajectories")
        return index

    def trajectory(self, i: int) -> dict[str, np.ndarray]:
        """Trajectory ``i`` (negative counts from the end): name -> view ``[T_i, *per_step_shape]``."""
        index = self._index(i)
        start, stop = int(self.offsets[index]), int(self.offsets[index + 1])
        return {name: arr[start:stop] for name, arr in self.fields.items()}

    def split(self, field: str) -> list[np.ndarray]:
        """One field cut into trajectories: N views, the i-th ``[T_i, *per_step_shape]``."""
        arr = self.fields[field]
        return [arr[int(a) : int(b)] for a, b in zip(self.offsets[:-1], self.offsets[1:], strict=True)]

    def subset(self, indices: Sequence[int] | np.ndarray) -> TrajectorySet:
        """A new set (copied arrays) of the trajectories ``indices``, in that order; same meta."""
        picked = [self._index(i) for i in np.asarray(indices, dtype=np.int64).reshape(-1)]
        if not picked:
            raise ValueError("subset needs at least one trajectory index")
        rows = np.concatenate([np.arange(self.offsets[i], self.offsets[i + 1]) for i in picked])
        return dataclasses.replace(
            self,
            fields={name: np.asarray(arr[rows]) for name, arr in self.fields.items()},
            lengths=self.lengths[picked],
            returns=None if self.returns is None else tuple(self.returns[i] for i in picked),
            success=None if self.success is None else tuple(self.success[i] for i in picked),
        )

    @classmethod
    def from_list(
        cls,
        trajectories: Iterable[Mapping[str, ArrayLike]],
        *,
        task: str,
        task_config: Mapping[str, Any] | None = None,
        obs_spec: Mapping[str, Any] | None = None,
        generator: Mapping[str, Any] | None = None,
        returns: Sequence[float] | None = None,
        success: Sequence[bool] | None = None,
        extra: Mapping[str, Any] | None = None,
    ) -> TrajectorySet:
        """Builds and validates a set from one dict per trajectory.

        Args:
          trajectories: N dicts, all with the same keys, each ``name -> array [T_i, *per_step_shape]``;
            must include ``obs`` and ``action`` (``np.zeros((T_i, 0), np.float32)`` when there are none).
            Fixed-meaning fields are cast to their dtype: ``obs``/``xy`` to float32, float ``action`` to
            float32 and integer ``action`` to int32, ``ring`` to int32.
          task, task_config, obs_spec, generator, returns, success, extra: the set's meta (see the
            module docstring). ``obs_spec`` defaults to ``{"shape": obs per-step shape, "dtype":
            "float32", "kind": "state"}``.

        Raises:
          TrajectoryFormatError: the trajectories do not make a valid set (names the field/trajectory).
        """
        w = _Where(None)
        trajectories = list(trajectories)
        if not trajectories:
            raise w.error(LENGTHS_FILE, "empty trajectory set: no trajectories given")
        names = list(trajectories[0].keys())
        if "obs" not in names:
            raise w.error("obs.npy", "missing required field 'obs' in trajectory 0")
        per_traj: dict[str, list[np.ndarray]] = {name: [] for name in names}
        lengths = []
        for i, traj in enumerate(trajectories):
            if set(traj.keys()) != set(names):
                raise w.error(
                    f"{sorted(set(traj.keys()) ^ set(names))[0]}.npy",
                    f"trajectory {i} has fields {sorted(traj.keys())}, but trajectory 0 has {sorted(names)}",
                )
            steps = None
            for name in ["obs"] + [n for n in names if n != "obs"]:
                arr = np.asarray(traj[name])
                if arr.ndim == 0:
                    raise w.error(f"{name}.npy", f"trajectory {i}: field '{name}' is a scalar, not [T, ...]")
                if steps is None:
                    steps = arr.shape[0]
                elif arr.shape[0] != steps:
                    raise w.error(
                        f"{name}.npy",
                        f"trajectory {i}: field '{name}' has {arr.shape[0]} steps but 'obs' has {steps}",
                    )
                first = per_traj[name][0] if per_traj[name] else arr
                if arr.shape[1:] != first.shape[1:]:
                    raise w.error(
                        f"{name}.npy",
                        f"trajectory {i}: field '{name}' has per-step shape {list(arr.shape[1:])}, "
                        f"but trajectory 0 has {list(first.shape[1:])}",
                    )
                per_traj[name].append(arr)
            lengths.append(steps)
        fields = {name: _canonical_dtype(name, np.concatenate(arrs), w) for name, arrs in per_traj.items()}
        if obs_spec is None:
            obs_spec = {
                "shape": list(fields["obs"].shape[1:]),
                "dtype": fields["obs"].dtype.name,
                "kind": "state",
            }
        tset = cls(
            fields=fields,
            lengths=np.asarray(lengths, dtype=np.int64),
            task=task,
            task_config=dict(task_config or {}),
            obs_spec=dict(obs_spec),
            generator=dict(generator or {}),
            returns=returns,
            success=success,
            extra=dict(extra or {}),
        )
        _validate(tset, w, min_length=1, require=())
        return tset


def _canonical_dtype(name: str, arr: np.ndarray, w: _Where) -> np.ndarray:
    """Casts a fixed-meaning field to its dtype where that is lossless in kind (float -> float32, ...)."""
    if name not in _KNOWN_FIELDS:
        return arr
    allowed = _KNOWN_FIELDS[name][0]
    kind = arr.dtype.kind
    if kind == "f" and "float32" in allowed:
        with np.errstate(over="ignore"):  # overflow to inf is reported by the NaN/inf scan
            return arr.astype(np.float32, copy=False)
    if kind in "iu" and "int32" in allowed:
        if arr.size and (arr.min() < _INT32.min or arr.max() > _INT32.max):
            raise w.error(f"{name}.npy", f"integer field '{name}' has values outside the int32 range")
        return arr.astype(np.int32, copy=False)
    if kind in "iu" and allowed == ("float32",):
        return arr.astype(np.float32)
    return arr  # the validator reports the dtype


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class PaddedBatch:
    """A set padded to a common length, for batched (jit-friendly) consumers.

    Padding: 0 for floats and unsigned ints, -1 for signed ints, False for bools.

    Attributes:
      data: name -> array ``[N, T_max, *per_step_shape]``.
      mask: bool ``[N, T_max]``; True on real steps (``mask[i, t] == t < lengths[i]``).
      lengths: int32 ``[N]``.
    """

    data: dict[str, np.ndarray]
    mask: np.ndarray
    lengths: np.ndarray

    @property
    def max_len(self) -> int:
        """T_max, the padded time dimension."""
        return int(self.mask.shape[1])

    def __repr__(self) -> str:
        shapes = ", ".join(f"{k}: {v.dtype.name}{list(v.shape)}" for k, v in self.data.items())
        return f"PaddedBatch(mask={list(self.mask.shape)}, data={{{shapes}}})"


def _pad_value(dtype: np.dtype) -> Any:
    if dtype.kind == "b":
        return False
    if dtype.kind == "i":
        return -1
    return 0


def padded(tset: TrajectorySet, *, fields: Iterable[str] | None = None, max_len: int | None = None) -> PaddedBatch:
    """Pads every trajectory of ``tset`` to ``max_len`` steps.

    Args:
      tset: the set.
      fields: names to pad (default: all fields).
      max_len: T_max (default: the longest trajectory). Must be >= the longest trajectory.

    Returns:
      A :class:`PaddedBatch` with ``data[name]`` ``[N, T_max, *per_step_shape]``, ``mask`` bool
      ``[N, T_max]`` and ``lengths`` int32 ``[N]``.

    Raises:
      KeyError: an unknown field name.
      ValueError: ``max_len`` shorter than the longest trajectory.
    """
    names = list(tset.fields) if fields is None else list(fields)
    unknown = [n for n in names if n not in tset.fields]
    if unknown:
        raise KeyError(f"unknown field(s) {unknown}; the set has {sorted(tset.fields)}")
    lengths = tset.lengths
    longest = int(lengths.max())
    t_max = longest if max_len is None else int(max_len)
    if t_max < longest:
        i = int(np.argmax(lengths))
        raise ValueError(f"max_len={t_max} is shorter than trajectory {i} (length {longest})")
    mask = np.arange(t_max)[None, :] < lengths[:, None]
    data = {}
    for name in names:
        arr = tset.fields[name]
        out = np.full((lengths.shape[0], t_max, *arr.shape[1:]), _pad_value(arr.dtype), dtype=arr.dtype)
        out[mask] = arr  # row-major order of mask == trajectory-then-step order of the concatenation
        data[name] = out
    return PaddedBatch(data=data, mask=mask, lengths=lengths.astype(np.int32))


def summary(tset: TrajectorySet) -> dict[str, Any]:
    """JSON-able overview: task, counts, length mean/min/max, success rate, mean return, fields.

    ``success_rate`` / ``return_mean`` are None when the set does not record success / returns.
    """
    lengths = tset.lengths
    return {
        "task": tset.task,
        "num_trajectories": tset.num_trajectories,
        "total_steps": tset.total_steps,
        "length_mean": float(lengths.mean()),
        "length_min": int(lengths.min()),
        "length_max": int(lengths.max()),
        "success_rate": None if tset.success is None else float(np.mean(np.asarray(tset.success, dtype=bool))),
        "return_mean": None if tset.returns is None else float(np.mean(np.asarray(tset.returns, dtype=float))),
        "has_actions": tset.has_actions,
        "generator_kind": tset.generator.get("kind") if isinstance(tset.generator, dict) else None,
        "fields": tset.field_specs,
    }


# --------------------------------------------------------------------------------------------------
# Validation


def validate(
    tset: TrajectorySet,
    *,
    min_length: int = 1,
    require: Iterable[str] = REQUIRED_FIELDS,
    where: str | os.PathLike[str] | None = None,
) -> None:
    """Checks that ``tset`` is a valid set; the same checks :func:`load` runs after reading the files.

    Args:
      tset: the set.
      min_length: every trajectory must have at least this many steps.
      require: fields that must be present with data (non-zero per-step size). ``obs`` and ``action``
        must always exist; leaving ``"action"`` out accepts a states-only set (zero-width ``action``).
      where: directory to name in error messages (default: ``<in-memory trajectory set>``).

    Raises:
      TrajectoryFormatError: the first problem found, naming the file and the problem.
    """
    root = None if where is None else Path(where).absolute()
    _validate(tset, _Where(root), min_length=min_length, require=tuple(require))


def _validate(tset: TrajectorySet, w: _Where, *, min_length: int, require: Iterable[str]) -> None:
    lengths = tset.lengths
    _check_lengths(lengths, w)
    n = int(lengths.shape[0])
    _check_meta_values(tset, w, n)
    fields = tset.fields
    for name in REQUIRED_FIELDS:
        if name not in fields:
            raise w.error(f"{name}.npy", f"missing required field '{name}' (every set has 'obs' and 'action')")
    total = int(lengths.sum())
    for name, arr in fields.items():
        _check_field(name, arr, total, w)
    _check_obs_spec(tset.obs_spec, fields["obs"], w)
    for name in require:
        if name not in fields:
            raise w.error(f"{name}.npy", f"missing required field '{name}'")
        if int(np.prod(fields[name].shape[1:], dtype=np.int64)) == 0:
            if name == "action":
                raise w.error(
                    "action.npy",
                    "the set has no actions (zero-width action field, e.g. a states-only import): behaviour "
                    "cloning would train on nothing; pass require=('obs',) to load it for states only",
                )
            raise w.error(f"{name}.npy", f"required field '{name}' has no data (zero-width per-step shape)")
    short = np.flatnonzero(lengths < min_length)
    if short.size:
        i = int(short[0])
        raise w.error(
            LENGTHS_FILE,
            f"trajectory {i} has length {int(lengths[i])}, shorter than min_length={min_length} "
            f"({short.size} of {n} trajectories are too short)",
        )
    offsets = tset.offsets
    for name, arr in fields.items():
        if arr.dtype.kind == "f":
            _check_finite(name, arr, offsets, w)


def _check_lengths(lengths: np.ndarray, w: _Where) -> None:
    if lengths.ndim != 1:
        raise w.error(LENGTHS_FILE, f"lengths must be a 1-D array [N], got shape {list(lengths.shape)}")
    if lengths.dtype.kind not in "iu":
        raise w.error(LENGTHS_FILE, f"lengths must be an integer array (int64), got dtype {lengths.dtype}")
    if lengths.shape[0] == 0:
        raise w.error(LENGTHS_FILE, "empty trajectory set: lengths has no entries (N = 0)")
    bad = np.flatnonzero(lengths <= 0)
    if bad.size:
        i = int(bad[0])
        raise w.error(LENGTHS_FILE, f"non-positive length {int(lengths[i])} for trajectory {i}")


def _check_json_object(value: Any, key: str, w: _Where) -> None:
    if not isinstance(value, dict):
        raise w.error(META_FILE, f"'{key}' must be a JSON object (dict), got {type(value).__name__}")
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise w.error(META_FILE, f"'{key}' is not strict-JSON serialisable: {exc}") from None


def _check_meta_values(tset: TrajectorySet, w: _Where, n: int) -> None:
    if not isinstance(tset.task, str) or not tset.task:
        raise w.error(META_FILE, f"'task' must be a non-empty string, got {tset.task!r}")
    for key in ("task_config", "obs_spec", "generator", "extra"):
        _check_json_object(getattr(tset, key), key, w)
    if tset.returns is not None:
        if not isinstance(tset.returns, tuple):
            raise w.error(META_FILE, f"'returns' must be a list of N numbers or null, got {tset.returns!r}")
        if len(tset.returns) != n:
            raise w.error(META_FILE, f"'returns' has {len(tset.returns)} entries, but the set has {n} trajectories")
        for i, r in enumerate(tset.returns):
            if not isinstance(r, float) or not np.isfinite(r):
                raise w.error(META_FILE, f"'returns'[{i}] must be a finite number, got {r!r}")
    if tset.success is not None:
        if not isinstance(tset.success, tuple):
            raise w.error(META_FILE, f"'success' must be a list of N booleans or null, got {tset.success!r}")
        if len(tset.success) != n:
            raise w.error(META_FILE, f"'success' has {len(tset.success)} entries, but the set has {n} trajectories")
        for i, s in enumerate(tset.success):
            if not isinstance(s, bool):
                raise w.error(META_FILE, f"'success'[{i}] must be a boolean, got {s!r}")


def _check_field(name: Any, arr: Any, total: int, w: _Where) -> None:
    file = f"{name}.npy"
    if not isinstance(name, str) or not _FIELD_NAME_RE.match(name) or name == "lengths":
        raise w.error(file, f"invalid field name {name!r} (must match [A-Za-z_][A-Za-z0-9_]* and not be 'lengths')")
    if not isinstance(arr, np.ndarray):
        raise w.error(file, f"field '{name}' must be a numpy array, got {type(arr).__name__}")
    if arr.dtype.name not in DTYPES:
        raise w.error(file, f"unknown dtype {arr.dtype} for field '{name}' (allowed: {', '.join(sorted(DTYPES))})")
    if arr.ndim == 0:
        raise w.error(file, f"field '{name}' is 0-d; fields are [sum T, *per_step_shape]")
    if arr.shape[0] != total:
        raise w.error(
            file,
            f"leading dimension {arr.shape[0]} of field '{name}' != sum(lengths) = {total} (mismatched length)",
        )
    known = _KNOWN_FIELDS.get(name)
    if known is not None:
        dtypes, shape = known
        if arr.dtype.name not in dtypes:
            raise w.error(file, f"field '{name}' must have dtype {' or '.join(dtypes)}, got {arr.dtype.name}")
        if shape is not None and tuple(arr.shape[1:]) != shape:
            raise w.error(
                file,
                f"field '{name}' must have per-step shape {list(shape)}, got shape {list(arr.shape[1:])}",
            )
    if name == "obs" and (arr.ndim < 2 or int(np.prod(arr.shape[1:], dtype=np.int64)) == 0):
        raise w.error(file, f"'obs' must have a non-empty per-step shape [obs_dim, ...], got shape {list(arr.shape)}")


def _check_obs_spec(obs_spec: dict[str, Any], obs: np.ndarray, w: _Where) -> None:
    if "shape" in obs_spec and obs_spec["shape"] != list(obs.shape[1:]):
        raise w.error(
            META_FILE,
            f"obs_spec shape {obs_spec['shape']} does not match obs.npy's per-step shape {list(obs.shape[1:])}",
        )
    if "dtype" in obs_spec and obs_spec["dtype"] != obs.dtype.name:
        raise w.error(
            META_FILE, f"obs_spec dtype {obs_spec['dtype']!r} does not match obs.npy's dtype {obs.dtype.name}"
        )


def _check_finite(name: str, arr: np.ndarray, offsets: np.ndarray, w: _Where) -> None:
    """Raises on the first NaN/inf of a float field, reading it in bounded-size chunks (memmap-friendly)."""
    per_row = int(np.prod(arr.shape[1:], dtype=np.int64))
    if per_row == 0:
        return
    rows = max(1, _FINITE_CHECK_CHUNK // per_row)
    for start in range(0, arr.shape[0], rows):
        chunk = np.asarray(arr[start : start + rows]).reshape(-1, per_row)
        finite = np.isfinite(chunk).all(axis=1)
        if not finite.all():
            row = start + int(np.argmin(finite))
            i = int(np.searchsorted(offsets, row, side="right")) - 1
            what = "NaN" if np.isnan(chunk[row - start]).any() else "inf"
            raise w.error(
                f"{name}.npy",
                f"float field '{name}' contains {what} (non-finite) at trajectory {i}, "
                f"step {row - int(offsets[i])} (row {row})",
            )


# --------------------------------------------------------------------------------------------------
# Loading


def _reject_constant(token: str) -> Any:
    raise ValueError(f"non-standard JSON constant {token}")


def _read_meta(w: _Where) -> dict[str, Any]:
    assert w.root is not None
    path = w.root / META_FILE
    if not path.is_file():
        raise w.error(META_FILE, "missing meta.json (not a trajectory set?)")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError) as exc:
        raise w.error(META_FILE, f"invalid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise w.error(META_FILE, f"invalid meta: expected a JSON object, got {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise w.error(META_FILE, f"wrong format {meta.get('format')!r}, expected {FORMAT!r}")
    version = meta.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version != VERSION:
        raise w.error(META_FILE, f"unsupported version {version!r} (this reader supports version {VERSION})")
    missing = sorted(_META_REQUIRED_KEYS - meta.keys())
    if missing:
        raise w.error(META_FILE, f"missing key(s) {missing}")
    unknown = sorted(meta.keys() - _META_REQUIRED_KEYS - _META_OPTIONAL_KEYS)
    if unknown:
        raise w.error(META_FILE, f"unknown key(s) {unknown} (free-form data goes under 'extra')")
    num = meta["num_trajectories"]
    if not isinstance(num, int) or isinstance(num, bool):
        raise w.error(META_FILE, f"'num_trajectories' must be an integer, got {num!r}")
    for key in ("returns", "success"):
        if meta[key] is not None and not isinstance(meta[key], list):
            raise w.error(META_FILE, f"'{key}' must be a list or null, got {type(meta[key]).__name__}")
    specs = meta["fields"]
    if not isinstance(specs, dict):
        raise w.error(META_FILE, f"'fields' must be a JSON object, got {type(specs).__name__}")
    for name, spec in specs.items():
        if not _FIELD_NAME_RE.match(name) or name == "lengths":
            raise w.error(META_FILE, f"invalid field name {name!r} in 'fields'")
        if not isinstance(spec, dict) or set(spec) != {"dtype", "shape"}:
            raise w.error(META_FILE, f"fields[{name!r}] must be {{'dtype': str, 'shape': [int, ...]}}, got {spec!r}")
        if not isinstance(spec["dtype"], str) or spec["dtype"] not in DTYPES:
            raise w.error(
                META_FILE,
                f"unknown dtype {spec['dtype']!r} for field {name!r} (allowed: {', '.join(sorted(DTYPES))})",
            )
        shape = spec["shape"]
        if not isinstance(shape, list) or not all(
            isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape
        ):
            raise w.error(META_FILE, f"fields[{name!r}]['shape'] must be a list of non-negative ints, got {shape!r}")
    return meta


def _load_array(path: Path, *, mmap: bool) -> np.ndarray:
    """Reads one plain .npy array, checking its header against the file size first (catches truncation)."""
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                shape = dtype = None
            data_start = f.tell()
    except (ValueError, OSError, EOFError) as exc:
        raise TrajectoryFormatError(path, f"not a readable .npy file (bad or truncated header): {exc}") from None
    if dtype is not None:
        if dtype.hasobject:
            raise TrajectoryFormatError(path, f"object (pickled) array of dtype {dtype}; only plain arrays allowed")
        need = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        have = path.stat().st_size - data_start
        if have < need:
            raise TrajectoryFormatError(
                path,
                f"truncated array: header says shape {list(shape)} {dtype.name} ({need} data bytes), file has {have}",
            )
    try:
        arr = np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise TrajectoryFormatError(path, f"unreadable .npy file (truncated or corrupt?): {exc}") from None
    if not isinstance(arr, np.ndarray):
        raise TrajectoryFormatError(path, "not a single .npy array (an .npz archive?)")
    return arr


def load(
    path: str | os.PathLike[str],
    *,
    min_length: int = 1,
    mmap: bool = True,
    require: Iterable[str] = REQUIRED_FIELDS,
) -> TrajectorySet:
    """Reads and fully validates a trajectory set directory.

    Args:
      path: the set's directory.
      min_length: every trajectory must have at least this many steps.
      mmap: memory-map the field arrays (read-only ``np.memmap``) instead of reading them into memory.
        The NaN/inf scan still runs, in bounded-size chunks.
      require: fields that must exist with data (see :func:`validate`); ``("obs",)`` accepts states-only
        sets.

    Returns:
      The :class:`TrajectorySet`.

    Raises:
      TrajectoryFormatError: naming the offending file (full path) and the problem.
    """
    root = Path(path).absolute()
    if not root.exists():
        raise TrajectoryFormatError(root, "no such directory (expected a trajectory-set directory)")
    if not root.is_dir():
        raise TrajectoryFormatError(root, "not a directory (a trajectory set is a directory holding meta.json)")
    w = _Where(root)
    meta = _read_meta(w)
    if not (root / LENGTHS_FILE).is_file():
        raise w.error(LENGTHS_FILE, "missing file: every set has lengths.npy (int64 [N])")
    lengths = _load_array(root / LENGTHS_FILE, mmap=False)
    _check_lengths(lengths, w)
    if meta["num_trajectories"] != lengths.shape[0]:
        raise w.error(
            META_FILE,
            f"'num_trajectories' is {meta['num_trajectories']}, but lengths.npy has {lengths.shape[0]}",
        )
    specs: dict[str, dict[str, Any]] = meta["fields"]
    for name in (*REQUIRED_FIELDS, *require):
        if name not in specs:
            raise w.error(f"{name}.npy", f"missing required field '{name}' (not listed in meta.json's 'fields')")
    for name in specs:
        if not (root / f"{name}.npy").is_file():
            raise w.error(f"{name}.npy", f"missing file for field '{name}' listed in meta.json")
    for entry in sorted(os.listdir(root)):
        if entry.endswith(".npy") and entry != LENGTHS_FILE and entry[: -len(".npy")] not in specs:
            raise w.error(entry, "stray .npy file not listed in meta.json's 'fields'")
    fields = {}
    for name, spec in specs.items():
        file = root / f"{name}.npy"
        arr = _load_array(file, mmap=mmap)
        if arr.dtype.name != spec["dtype"]:
            raise TrajectoryFormatError(file, f"dtype {arr.dtype.name} does not match meta.json's {spec['dtype']}")
        if arr.ndim == 0 or list(arr.shape[1:]) != spec["shape"]:
            raise TrajectoryFormatError(
                file, f"shape {list(arr.shape)} does not match meta.json's per-step shape {spec['shape']}"
            )
        fields[name] = arr
    tset = TrajectorySet(
        fields=fields,
        lengths=lengths,
        task=meta["task"],
        task_config=meta["task_config"],
        obs_spec=meta["obs_spec"],
        generator=meta["generator"],
        returns=meta["returns"],
        success=meta["success"],
        extra=meta.get("extra", {}),
    )
    _validate(tset, w, min_length=min_length, require=require)
    return tset


# --------------------------------------------------------------------------------------------------
# Saving


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # platforms that cannot open directories
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_file(path: Path, write: Any) -> None:
    with open(path, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


def _meta_dict(tset: TrajectorySet) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": VERSION,
        "task": tset.task,
        "task_config": tset.task_config,
        "obs_spec": tset.obs_spec,
        "generator": tset.generator,
        "num_trajectories": tset.num_trajectories,
        "returns": None if tset.returns is None else list(tset.returns),
        "success": None if tset.success is None else list(tset.success),
        "fields": tset.field_specs,
        "extra": tset.extra,
    }


def _write_set(tset: TrajectorySet, directory: Path) -> None:
    for name, arr in tset.fields.items():
        _write_file(directory / f"{name}.npy", lambda f, a=arr: np.save(f, a, allow_pickle=False))
    _write_file(directory / LENGTHS_FILE, lambda f: np.save(f, np.asarray(tset.lengths, np.int64), allow_pickle=False))
    text = json.dumps(_meta_dict(tset), indent=2, allow_nan=False) + "\n"
    _write_file(directory / META_FILE, lambda f: f.write(text.encode("utf-8")))
    _fsync_dir(directory)


def _check_replaceable(target: Path) -> None:
    """overwrite=True only ever deletes a previous trajectory set (or an empty directory)."""
    if target.is_symlink() or not target.is_dir():
        raise FileExistsError(f"{target}: exists and is a symlink or not a directory; refusing to overwrite it")
    if not (target / META_FILE).is_file() and any(target.iterdir()):
        raise FileExistsError(f"{target}: exists and is not a trajectory set (no meta.json); refusing to overwrite it")


def save(tset: TrajectorySet, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Validates ``tset`` and writes it atomically as a set directory at ``path``.

    The set is written into a hidden temporary directory next to ``path``, fsynced, then renamed into
    place; with ``overwrite=True`` an existing set is renamed away, the new one renamed in, and the old one
    deleted. On any failure nothing is left at ``path`` (or the old set stays there) and no temporary
    directory remains. States-only sets (zero-width ``action``) may be saved.

    Args:
      tset: the set.
      path: the target directory (its parents are created).
      overwrite: replace an existing set at ``path`` (only a set directory or an empty directory).

    Returns:
      The absolute path written.

    Raises:
      TrajectoryFormatError: ``tset`` is invalid (nothing is written).
      FileExistsError: ``path`` exists and ``overwrite`` is False, or it is not a set to overwrite.
    """
    target = Path(path).absolute()
    validate(tset, require=(), where=target)
    exists = target.exists() or target.is_symlink()
    if exists:
        if not overwrite:
            raise FileExistsError(f"{target}: already exists (pass overwrite=True to replace it)")
        _check_replaceable(target)
    parent = target.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=parent))
    try:
        _write_set(tset, tmp)
        if exists:
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=parent))
            old.rmdir()  # reserve a unique name, then move the old set there
            os.rename(target, old)
            try:
                os.rename(tmp, target)
            except BaseException:
                os.rename(old, target)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, target)
        _fsync_dir(parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


# --------------------------------------------------------------------------------------------------
# Import from the paper's public code (one [T_i, obs_dim] state array per trajectory, no actions)


def _natural_key(name: str) -> tuple[list[Any], str]:
    """Sort key that orders digit runs numerically: traj2 < traj10."""
    parts: list[Any] = re.split(r"(\d+)", name)
    parts[1::2] = [int(p) for p in parts[1::2]]
    parts[0::2] = [p.lower() for p in parts[0::2]]
    return parts, name


def import_state_folder(
    src_dir: str | os.PathLike[str],
    task: str,
    *,
    pattern: str = "*.npy",
    action_dim: int | None = None,
) -> TrajectorySet:
    """Imports a folder of per-trajectory state arrays (the layout of github.com/sujoyp/subgoal-discovery).

    Files matching ``pattern`` are taken in natural order (``traj2`` before ``traj10``; the upstream code
    uses plain ``sorted``, which puts ``traj10`` first). Each must be a plain 2-D numeric ``.npy`` array
    ``[T_i, obs_dim]`` with T_i >= 1, the same ``obs_dim`` for all, finite after casting to float32.
    The source has no actions, so ``action`` is stored as float32 zeros ``[T_i, 0]`` and the generator
    records ``{"kind": "import", "source": ..., "pattern": ..., "has_actions": False, "files": [...]}``.

    Args:
      src_dir: the folder.
      task: the task name to record.
      pattern: glob pattern, relative to ``src_dir``.
      action_dim: the task's action width, recorded in ``generator["action_dim"]`` for consumers that
        build a policy; the stored actions stay zero-width.

    Returns:
      A states-only :class:`TrajectorySet` (``load`` it back with ``require=("obs",)``).

    Raises:
      TrajectoryFormatError: naming the bad file (or the folder, if nothing matches).
    """
    src = Path(src_dir).absolute()
    if not src.is_dir():
        raise TrajectoryFormatError(src, "no such directory to import from")
    if action_dim is not None and (isinstance(action_dim, bool) or not isinstance(action_dim, int) or action_dim < 1):
        raise ValueError(f"action_dim must be a positive int or None, got {action_dim!r}")
    files = sorted(
        (p for p in src.glob(pattern) if p.is_file()),
        key=lambda p: _natural_key(p.relative_to(src).as_posix()),
    )
    if not files:
        raise TrajectoryFormatError(src, f"empty: no files match {pattern!r}")
    trajectories = []
    first: Path | None = None
    for path in files:
        arr = _load_array(path, mmap=False)
        if arr.ndim != 2:
            raise TrajectoryFormatError(path, f"expected a 2-D state array [T, obs_dim], got shape {list(arr.shape)}")
        if arr.dtype.kind not in "iuf":
            raise TrajectoryFormatError(path, f"expected a numeric state array, got dtype {arr.dtype}")
        if arr.shape[0] == 0 or arr.shape[1] == 0:
            raise TrajectoryFormatError(path, f"empty state array of shape {list(arr.shape)}")
        if first is None:
            first = path
        elif arr.shape[1] != trajectories[0]["obs"].shape[1]:
            raise TrajectoryFormatError(
                path,
                f"mismatched obs_dim {arr.shape[1]}: {first.name} has obs_dim {trajectories[0]['obs'].shape[1]}",
            )
        with np.errstate(over="ignore"):  # overflow to inf is reported just below
            states = arr.astype(np.float32)
        finite = np.isfinite(states).all(axis=1)
        if not finite.all():
            step = int(np.argmin(finite))
            what = "NaN" if np.isnan(states[step]).any() else "inf"
            raise TrajectoryFormatError(path, f"contains {what} (non-finite, as float32) at step {step}")
        trajectories.append({"obs": states, "action": np.zeros((states.shape[0], 0), np.float32)})
    generator: dict[str, Any] = {
        "kind": "import",
        "source": str(src),
        "pattern": pattern,
        "has_actions": False,
        "files": [p.relative_to(src).as_posix() for p in files],
    }
    if action_dim is not None:
        generator["action_dim"] = action_dim
    obs_dim = int(trajectories[0]["obs"].shape[1])
    return TrajectorySet.from_list(
        trajectories,
        task=task,
        obs_spec={"shape": [obs_dim], "dtype": "float32", "kind": "state"},
        generator=generator,
    )


# --------------------------------------------------------------------------------------------------
# CLI


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point: ``import SRC DST --task NAME`` and ``info DIR``. Returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m sgd_jax.trajectories", description="Import and inspect sgd-jax trajectory sets."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_import = sub.add_parser("import", help="import a folder of per-trajectory state .npy files (no actions)")
    p_import.add_argument("src", help="folder of [T_i, obs_dim] .npy state arrays")
    p_import.add_argument("dst", help="trajectory-set directory to write")
    p_import.add_argument("--task", required=True, help="task name to record")
    p_import.add_argument("--pattern", default="*.npy", help="glob pattern inside SRC (default: *.npy)")
    p_import.add_argument("--action-dim", type=int, default=None, help="the task's action width, recorded only")
    p_import.add_argument("--overwrite", action="store_true", help="replace an existing set at DST")
    p_info = sub.add_parser("info", help="validate a set and print its summary as JSON")
    p_info.add_argument("dir", help="trajectory-set directory")
    p_info.add_argument("--min-length", type=int, default=1, help="fail if a trajectory is shorter")
    args = parser.parse_args(argv)
    try:
        if args.command == "import":
            tset = import_state_folder(args.src, args.task, pattern=args.pattern, action_dim=args.action_dim)
            written = save(tset, args.dst, overwrite=args.overwrite)
            print(json.dumps({"written": str(written), **summary(tset)}, indent=2))
        else:
            tset = load(args.dir, min_length=args.min_length, require=("obs",))
            print(json.dumps(summary(tset), indent=2))
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
