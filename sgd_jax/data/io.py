"""Trajectory sets on disk: :func:`load` (read and fully validate a set directory) and :func:`save` (write one).

Each file goes through the project's one atomic writer (:mod:`sgd_jax.core.atomic`); a whole set is written into a
hidden temporary directory next to the target, its entries fsynced, and the directory renamed into place, so a
reader sees the old set or the new one, never a half-written one.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from sgd_jax.core.atomic import atomic_write, atomic_write_text
from sgd_jax.data.checks import check_lengths
from sgd_jax.data.format import (
    DTYPES,
    FIELD_NAME_RE,
    FORMAT,
    LENGTHS_FILE,
    META_FILE,
    META_OPTIONAL_KEYS,
    META_REQUIRED_KEYS,
    REQUIRED_FIELDS,
    VERSION,
    TrajectoryFormatError,
    Where,
)
from sgd_jax.data.trajectory_set import TrajectorySet, check_set, validate

__all__ = ["load", "load_array", "save"]


# --------------------------------------------------------------------------------------------------
# Loading


def _reject_constant(token: str) -> Any:
    raise ValueError(f"non-standard JSON constant {token}")


def _read_meta(w: Where) -> dict[str, Any]:
    assert w.root is not None
    path = w.root / META_FILE
    if not path.is_file():
        raise w.error(META_FILE, "missing meta.json (not a trajectory set?)")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise w.error(META_FILE, f"invalid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise w.error(META_FILE, f"invalid meta: expected a JSON object, got {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise w.error(META_FILE, f"wrong format {meta.get('format')!r}, expected {FORMAT!r}")
    version = meta.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version != VERSION:
        raise w.error(META_FILE, f"unsupported version {version!r} (this reader supports version {VERSION})")
    missing = sorted(META_REQUIRED_KEYS - meta.keys())
    if missing:
        raise w.error(META_FILE, f"missing key(s) {missing}")
    unknown = sorted(meta.keys() - META_REQUIRED_KEYS - META_OPTIONAL_KEYS)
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
        if not FIELD_NAME_RE.match(name) or name == "lengths":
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


def load_array(path: Path, *, mmap: bool) -> np.ndarray:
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
    w = Where(root)
    meta = _read_meta(w)
    lengths = _read_lengths(w, meta["num_trajectories"])
    specs: dict[str, dict[str, Any]] = meta["fields"]
    _check_listing(w, specs, require)
    fields = {name: _read_field(root / f"{name}.npy", spec, mmap=mmap) for name, spec in specs.items()}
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
    check_set(tset, w, min_length=min_length, require=require)
    return tset


def _read_lengths(w: Where, num_trajectories: int) -> np.ndarray:
    """Reads and checks ``lengths.npy`` against meta.json's ``num_trajectories``."""
    assert w.root is not None
    if not (w.root / LENGTHS_FILE).is_file():
        raise w.error(LENGTHS_FILE, "missing file: every set has lengths.npy (int64 [N])")
    lengths = load_array(w.root / LENGTHS_FILE, mmap=False)
    check_lengths(lengths, w)
    if num_trajectories != lengths.shape[0]:
        raise w.error(
            META_FILE,
            f"'num_trajectories' is {num_trajectories}, but lengths.npy has {lengths.shape[0]}",
        )
    return lengths


def _check_listing(w: Where, specs: dict[str, dict[str, Any]], require: Iterable[str]) -> None:
    """Every required field is listed, every listed field has its file, and no .npy file is unlisted."""
    assert w.root is not None
    for name in (*REQUIRED_FIELDS, *require):
        if name not in specs:
            raise w.error(f"{name}.npy", f"missing required field '{name}' (not listed in meta.json's 'fields')")
    for name in specs:
        if not (w.root / f"{name}.npy").is_file():
            raise w.error(f"{name}.npy", f"missing file for field '{name}' listed in meta.json")
    for entry in sorted(os.listdir(w.root)):
        if entry.endswith(".npy") and entry != LENGTHS_FILE and entry[: -len(".npy")] not in specs:
            raise w.error(entry, "stray .npy file not listed in meta.json's 'fields'")


def _read_field(file: Path, spec: dict[str, Any], *, mmap: bool) -> np.ndarray:
    """Reads one field's array and checks it against its meta.json entry ``{"dtype": ..., "shape": ...}``."""
    arr = load_array(file, mmap=mmap)
    if arr.dtype.name != spec["dtype"]:
        raise TrajectoryFormatError(file, f"dtype {arr.dtype.name} does not match meta.json's {spec['dtype']}")
    if arr.ndim == 0 or list(arr.shape[1:]) != spec["shape"]:
        raise TrajectoryFormatError(
            file, f"shape {list(arr.shape)} does not match meta.json's per-step shape {spec['shape']}"
        )
    return arr


# --------------------------------------------------------------------------------------------------
# Saving


def _fsync_dir(path: Path) -> None:
    """Flushes a directory's entries (the names just created or renamed in it) to disk, where the platform can."""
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
    """Writes the set's files into ``directory`` (a fresh temporary one: :func:`save` renames it into place)."""
    for name, arr in tset.fields.items():
        atomic_write(directory / f"{name}.npy", lambda f, a=arr: np.save(f, a, allow_pickle=False))
    atomic_write(directory / LENGTHS_FILE, lambda f: np.save(f, np.asarray(tset.lengths, np.int64), allow_pickle=False))
    atomic_write_text(directory / META_FILE, json.dumps(_meta_dict(tset), indent=2, allow_nan=False) + "\n")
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
