"""Tests for sgd_jax.data (the on-disk trajectory-set format) and its CLI, `python -m sgd_jax.trajectories`.

NumPy only, tiny sizes.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from sgd_jax.cli.trajectories import main
from sgd_jax.data import (
    PaddedBatch,
    TrajectoryFormatError,
    TrajectorySet,
    fingerprint,
    import_state_folder,
    load,
    padded,
    save,
    summary,
    validate,
)
from sgd_jax.data import checks as data_checks

LENGTHS = (3, 5, 2)  # offsets 0, 3, 8, 10


def make_trajs(lengths: tuple[int, ...] = LENGTHS, *, discrete: bool = False, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for i, t in enumerate(lengths):
        action = rng.integers(0, 5, size=t).astype(np.int32) if discrete else rng.normal(size=(t, 2)).astype(np.float32)
        out.append(
            {
                "obs": rng.normal(size=(t, 4)).astype(np.float32),
                "action": action,
                "xy": rng.normal(size=(t, 2)).astype(np.float32),
                "ring": np.full(t, i, np.int32),
                "done": np.arange(t) == t - 1,
            }
        )
    return out


def make_set(lengths: tuple[int, ...] = LENGTHS, *, discrete: bool = False) -> TrajectorySet:
    n = len(lengths)
    return TrajectorySet.from_list(
        make_trajs(lengths, discrete=discrete),
        task="ball_maze",
        task_config={"rings": 3, "size": [1.0, 2.0]},
        generator={"kind": "mpc", "params": {"horizon": 10}},
        returns=[float(i) - 0.5 for i in range(n)],
        success=[i % 2 == 0 for i in range(n)],
        extra={"note": "test"},
    )


def assert_sets_equal(a: TrajectorySet, b: TrajectorySet) -> None:
    assert sorted(a.fields) == sorted(b.fields)
    for name in a.fields:
        assert a.fields[name].dtype == b.fields[name].dtype, name
        np.testing.assert_array_equal(np.asarray(a.fields[name]), np.asarray(b.fields[name]), err_msg=name)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    assert a.lengths.dtype == b.lengths.dtype == np.int64
    for key in ("task", "task_config", "obs_spec", "generator", "returns", "success", "extra"):
        assert getattr(a, key) == getattr(b, key), key


def raises_format(match_file: str | Path, *words: str) -> Callable[[TrajectoryFormatError], None]:
    """Checks an error message names the full file path and contains the words."""

    def check(err: TrajectoryFormatError) -> None:
        msg = str(err)
        assert str(match_file) in msg, msg
        for word in words:
            assert word in msg, (word, msg)

    return check


def listing(d: Path) -> list[str]:
    return sorted(os.listdir(d))


# ------------------------------------------------------------------------------------------------
# Round trip, views, padding, summary


@pytest.mark.parametrize("mmap", [True, False])
@pytest.mark.parametrize("discrete", [False, True])
def test_round_trip(tmp_path: Path, mmap: bool, discrete: bool) -> None:
    tset = make_set(discrete=discrete)
    written = save(tset, tmp_path / "set")
    assert written == (tmp_path / "set").absolute()
    assert listing(tmp_path) == ["set"]
    assert listing(written) == sorted(
        ["meta.json", "lengths.npy", "obs.npy", "action.npy", "xy.npy", "ring.npy", "done.npy"]
    )
    loaded = load(written, mmap=mmap)
    assert_sets_equal(tset, loaded)
    assert loaded.obs_spec == {"shape": [4], "dtype": "float32", "kind": "state"}
    assert loaded.fields["action"].dtype == (np.int32 if discrete else np.float32)
    for arr in loaded.fields.values():
        assert isinstance(arr, np.memmap) == mmap
    meta = json.loads((written / "meta.json").read_text())
    assert meta["format"] == "sgd-jax-trajectories" and meta["version"] == 1
    assert meta["num_trajectories"] == 3
    assert meta["fields"]["xy"] == {"dtype": "float32", "shape": [2]}
    assert meta["fields"]["ring"] == {"dtype": "int32", "shape": []}


def test_handwritten_set_loads(tmp_path: Path) -> None:
    """The module docstring's numpy-only recipe produces a set that load() accepts."""
    d = tmp_path / "my_set"
    obs = [np.zeros((50, 4), np.float32), np.ones((70, 4), np.float32)]
    act = [np.zeros((50, 2), np.float32), np.zeros((70, 2), np.float32)]
    os.makedirs(d)
    np.save(d / "obs.npy", np.concatenate(obs))
    np.save(d / "action.npy", np.concatenate(act))
    np.save(d / "lengths.npy", np.array([50, 70], dtype=np.int64))
    meta = {
        "format": "sgd-jax-trajectories",
        "version": 1,
        "task": "point_maze",
        "task_config": {},
        "obs_spec": {"shape": [4], "dtype": "float32", "kind": "state"},
        "generator": {"kind": "handwritten"},
        "num_trajectories": 2,
        "returns": [1.0, 0.5],
        "success": [True, False],
        "fields": {"obs": {"dtype": "float32", "shape": [4]}, "action": {"dtype": "float32", "shape": [2]}},
        "extra": {},
    }
    (d / "meta.json").write_text(json.dumps(meta))
    (d / "README.txt").write_text("non-.npy files are ignored")
    tset = load(d)
    assert tset.num_trajectories == 2 and tset.total_steps == 120
    np.testing.assert_array_equal(tset.trajectory(1)["obs"], obs[1])


def test_views_offsets_split_subset() -> None:
    trajs = make_trajs()
    tset = make_set()
    assert tset.num_trajectories == 3
    assert tset.total_steps == 10
    np.testing.assert_array_equal(tset.offsets, [0, 3, 8, 10])
    assert not tset.offsets.flags.writeable and not tset.lengths.flags.writeable
    for i, traj in enumerate(trajs):
        view = tset.trajectory(i)
        assert sorted(view) == sorted(traj)
        for name in traj:
            np.testing.assert_array_equal(view[name], traj[name])
        assert np.shares_memory(view["obs"], tset.fields["obs"])
    np.testing.assert_array_equal(tset.trajectory(-1)["xy"], trajs[-1]["xy"])
    with pytest.raises(IndexError):
        tset.trajectory(3)
    parts = tset.split("obs")
    assert [p.shape for p in parts] == [(3, 4), (5, 4), (2, 4)]
    for part, traj in zip(parts, trajs, strict=True):
        np.testing.assert_array_equal(part, traj["obs"])
    sub = tset.subset([2, 0])
    np.testing.assert_array_equal(sub.lengths, [2, 3])
    np.testing.assert_array_equal(sub.trajectory(0)["obs"], trajs[2]["obs"])
    np.testing.assert_array_equal(sub.trajectory(1)["action"], trajs[0]["action"])
    assert sub.returns == (tset.returns[2], tset.returns[0])
    assert sub.success == (tset.success[2], tset.success[0])
    assert "num_trajectories=3" in repr(tset)


def hand_padded(trajs: list[dict], name: str, t_max: int, pad: object) -> np.ndarray:
    first = np.asarray(trajs[0][name])
    out = np.full((len(trajs), t_max, *first.shape[1:]), pad, dtype=first.dtype)
    for i, traj in enumerate(trajs):
        out[i, : len(traj[name])] = traj[name]
    return out


@pytest.mark.parametrize("discrete", [False, True])
def test_padded_matches_hand_built(discrete: bool) -> None:
    trajs = make_trajs(discrete=discrete)
    batch = padded(make_set(discrete=discrete))
    assert isinstance(batch, PaddedBatch)
    assert batch.max_len == 5
    expected_mask = np.array(
        [[1, 1, 1, 0, 0], [1, 1, 1, 1, 1], [1, 1, 0, 0, 0]],
        dtype=bool,
    )
    np.testing.assert_array_equal(batch.mask, expected_mask)
    assert batch.mask.dtype == np.bool_
    np.testing.assert_array_equal(batch.lengths, LENGTHS)
    assert batch.lengths.dtype == np.int32
    pads = {"obs": 0.0, "xy": 0.0, "ring": -1, "done": False, "action": -1 if discrete else 0.0}
    for name, pad in pads.items():
        expected = hand_padded(trajs, name, 5, pad)
        assert batch.data[name].dtype == expected.dtype, name
        np.testing.assert_array_equal(batch.data[name], expected, err_msg=name)
    assert batch.data["ring"][0, 3] == -1 and batch.data["obs"][2, 4, 0] == 0.0


def test_padded_options(tmp_path: Path) -> None:
    tset = load(save(make_set(), tmp_path / "s"), mmap=True)
    batch = padded(tset, fields=["obs"], max_len=7)
    assert list(batch.data) == ["obs"]
    assert batch.data["obs"].shape == (3, 7, 4) and batch.mask.shape == (3, 7)
    assert not batch.mask[:, 5:].any()
    np.testing.assert_array_equal(batch.data["obs"][1, :5], tset.trajectory(1)["obs"])
    with pytest.raises(ValueError, match="shorter than trajectory 1"):
        padded(tset, max_len=4)
    with pytest.raises(KeyError, match="nope"):
        padded(tset, fields=["nope"])


def test_summary() -> None:
    s = summary(make_set())
    assert s["num_trajectories"] == 3 and s["total_steps"] == 10
    assert s["length_mean"] == pytest.approx(10 / 3)
    assert (s["length_min"], s["length_max"]) == (2, 5)
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["return_mean"] == pytest.approx(0.5)
    assert s["has_actions"] is True and s["task"] == "ball_maze" and s["generator_kind"] == "mpc"
    json.dumps(s)  # JSON-able


# ------------------------------------------------------------------------------------------------
# from_list


def test_from_list_casts_and_normalises() -> None:
    trajs = [
        {"obs": np.ones((2, 3)), "action": np.zeros((2, 1))},  # float64 -> float32
        {"obs": np.ones((4, 3)), "action": np.zeros((4, 1))},
    ]
    tset = TrajectorySet.from_list(
        trajs,
        task="t",
        task_config={"k": np.float32(0.5), "t": (1, 2)},
        returns=np.array([1.0, 2.0]),
        success=np.array([True, False]),
    )
    assert tset.fields["obs"].dtype == np.float32 and tset.fields["action"].dtype == np.float32
    assert tset.task_config == {"k": 0.5, "t": [1, 2]}  # what a JSON round trip gives back
    assert tset.returns == (1.0, 2.0) and tset.success == (True, False)
    assert all(type(s) is bool for s in tset.success)
    discrete = TrajectorySet.from_list([{"obs": np.ones((2, 3)), "action": np.array([1, 2], np.int64)}], task="t")
    assert discrete.fields["action"].dtype == np.int32


@pytest.mark.parametrize(
    ("trajs", "words"),
    [
        ([], ["empty"]),
        ([{"action": np.zeros((2, 1))}], ["obs", "missing"]),
        ([{"obs": np.ones((2, 3))}], ["action", "missing"]),
        ([{"obs": np.ones((2, 3)), "action": np.zeros((3, 1))}], ["trajectory 0", "3 steps"]),
        (
            [{"obs": np.ones((2, 3)), "action": np.zeros((2, 1))}, {"obs": np.ones((2, 3))}],
            ["trajectory 1", "fields"],
        ),
        (
            [
                {"obs": np.ones((2, 3)), "action": np.zeros((2, 1))},
                {"obs": np.ones((2, 4)), "action": np.zeros((2, 1))},
            ],
            ["trajectory 1", "per-step shape"],
        ),
        ([{"obs": np.ones((0, 3)), "action": np.zeros((0, 1))}], ["non-positive"]),
        ([{"obs": np.full((2, 3), np.nan), "action": np.zeros((2, 1))}], ["NaN", "trajectory 0, step 0"]),
        (
            [{"obs": np.ones((2, 3)), "action": np.zeros((2, 1)), "bad-name": np.zeros(2)}],
            ["invalid field name"],
        ),
    ],
)
def test_from_list_errors(trajs: list[dict], words: list[str]) -> None:
    with pytest.raises(TrajectoryFormatError) as info:
        TrajectorySet.from_list(trajs, task="t")
    raises_format("<in-memory trajectory set>", *words)(info.value)


# ------------------------------------------------------------------------------------------------
# save: validation before writing, atomicity, overwrite


def _replace(tset: TrajectorySet, **changes: object) -> TrajectorySet:
    base = {
        "fields": dict(tset.fields),
        "lengths": tset.lengths,
        "task": tset.task,
        "returns": tset.returns,
        "success": tset.success,
    }
    base.update(changes)
    return TrajectorySet(**base)


def _with_field(name: str, value: np.ndarray) -> Callable[[TrajectorySet], TrajectorySet]:
    return lambda t: _replace(t, fields={**t.fields, name: value})


def _nan_obs(t: TrajectorySet) -> TrajectorySet:
    obs = np.array(t.fields["obs"])
    obs[4, 1] = np.nan
    return _replace(t, fields={**t.fields, "obs": obs})


def _inf_action(t: TrajectorySet) -> TrajectorySet:
    action = np.array(t.fields["action"])
    action[9, 0] = -np.inf
    return _replace(t, fields={**t.fields, "action": action})


def _empty(t: TrajectorySet) -> TrajectorySet:
    fields = {k: v[:0] for k, v in t.fields.items()}
    return _replace(t, fields=fields, lengths=np.zeros(0, np.int64), returns=None, success=None)


SAVE_CASES: dict[str, tuple[Callable[[TrajectorySet], TrajectorySet], str, list[str]]] = {
    "nan": (_nan_obs, "obs.npy", ["NaN", "trajectory 1, step 1"]),
    "inf": (_inf_action, "action.npy", ["inf", "trajectory 2, step 1"]),
    "mismatched_leading": (_with_field("xy", np.zeros((9, 2), np.float32)), "xy.npy", ["leading dimension"]),
    "lengths_not_summing": (lambda t: _replace(t, lengths=[3, 5, 3]), "obs.npy", ["sum(lengths) = 11"]),
    "empty": (_empty, "lengths.npy", ["empty"]),
    "non_positive": (
        lambda t: _replace(t, lengths=[3, 7, 0]),
        "lengths.npy",
        ["non-positive", "trajectory 2"],
    ),
    "float_lengths": (lambda t: _replace(t, lengths=[3.0, 5.0, 2.0]), "lengths.npy", ["integer"]),
    "unknown_dtype": (_with_field("c", np.zeros(10, np.complex64)), "c.npy", ["unknown dtype"]),
    "object_dtype": (_with_field("o", np.array([None] * 10, dtype=object)), "o.npy", ["unknown dtype"]),
    "xy_wrong_shape": (_with_field("xy", np.zeros((10, 3), np.float32)), "xy.npy", ["per-step shape [2]"]),
    "ring_wrong_dtype": (_with_field("ring", np.zeros(10, np.int64)), "ring.npy", ["int32"]),
    "missing_action": (
        lambda t: _replace(t, fields={k: v for k, v in t.fields.items() if k != "action"}),
        "action.npy",
        ["missing required field"],
    ),
    "nan_return": (lambda t: _replace(t, returns=[1.0, float("nan"), 0.0]), "meta.json", ["returns"]),
    "returns_length": (lambda t: _replace(t, returns=[1.0]), "meta.json", ["returns", "1 entries"]),
    "non_json_config": (
        lambda t: _replace(t, task_config={"s": {1, 2}}),
        "meta.json",
        ["task_config", "JSON"],
    ),
    "empty_task": (lambda t: _replace(t, task=""), "meta.json", ["task"]),
}


@pytest.mark.parametrize("case", sorted(SAVE_CASES))
def test_save_invalid_writes_nothing(tmp_path: Path, case: str) -> None:
    breaker, file, words = SAVE_CASES[case]
    target = tmp_path / "out" / "set"
    with pytest.raises(TrajectoryFormatError) as info:
        save(breaker(make_set()), target)
    raises_format(target.absolute() / file, *words)(info.value)
    assert listing(tmp_path) == []  # no target, no parent created, no temp dirs


def test_validate_public() -> None:
    tset = make_set()
    validate(tset)
    with pytest.raises(TrajectoryFormatError, match="min_length=4"):
        validate(tset, min_length=4)
    with pytest.raises(TrajectoryFormatError) as info:
        validate(_nan_obs(tset), where="/some/dir")
    assert "/some/dir/obs.npy" in str(info.value)


def test_save_no_overwrite_keeps_old(tmp_path: Path) -> None:
    target = tmp_path / "set"
    old = make_set()
    save(old, target)
    with pytest.raises(FileExistsError, match="already exists"):
        save(make_set(lengths=(4, 4)), target)
    assert_sets_equal(old, load(target))
    assert listing(tmp_path) == ["set"]


def test_save_overwrite_replaces(tmp_path: Path) -> None:
    target = tmp_path / "set"
    save(make_set(), target)
    new = make_set(lengths=(4, 1, 6, 2))
    save(new, target, overwrite=True)
    assert_sets_equal(new, load(target))
    assert listing(tmp_path) == ["set"]
    # Overwriting a set with a (memory-mapped) subset of itself.
    sub = load(target, mmap=True).subset([1, 2])
    save(sub, target, overwrite=True)
    assert_sets_equal(sub, load(target))
    assert listing(tmp_path) == ["set"]
    # An empty directory may be overwritten too.
    (tmp_path / "empty").mkdir()
    save(new, tmp_path / "empty", overwrite=True)
    assert load(tmp_path / "empty").num_trajectories == 4


def test_save_overwrite_refuses_non_set(tmp_path: Path) -> None:
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("do not delete")
    with pytest.raises(FileExistsError, match="not a trajectory set"):
        save(make_set(), precious, overwrite=True)
    assert (precious / "thesis.tex").read_text() == "do not delete"
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileExistsError, match="not a directory"):
        save(make_set(), tmp_path / "file", overwrite=True)
    assert listing(tmp_path) == ["file", "precious"]


def _failing_rename(monkeypatch: pytest.MonkeyPatch, fail_on_call: int) -> None:
    real = os.rename
    calls = {"n": 0}

    def rename(src: object, dst: object) -> None:
        calls["n"] += 1
        if calls["n"] == fail_on_call:
            raise OSError("simulated failure")
        real(src, dst)

    monkeypatch.setattr(os, "rename", rename)


def test_save_failure_mid_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _failing_rename(monkeypatch, fail_on_call=1)
    with pytest.raises(OSError, match="simulated"):
        save(make_set(), tmp_path / "set")
    assert listing(tmp_path) == []


def test_save_failure_during_overwrite_restores_old(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "set"
    old = make_set()
    save(old, target)
    _failing_rename(monkeypatch, fail_on_call=2)  # 1: old set moved away, 2: new set moved in -> fails
    with pytest.raises(OSError, match="simulated"):
        save(make_set(lengths=(4, 4)), target, overwrite=True)
    monkeypatch.undo()
    assert listing(tmp_path) == ["set"]
    assert_sets_equal(old, load(target))


# ------------------------------------------------------------------------------------------------
# load: every failure mode, on hand-broken sets


def _edit_meta(fn: Callable[[dict], None]) -> Callable[[Path], None]:
    def breaker(d: Path) -> None:
        meta = json.loads((d / "meta.json").read_text())
        fn(meta)
        (d / "meta.json").write_text(json.dumps(meta))

    return breaker


def _edit_array(name: str, fn: Callable[[np.ndarray], np.ndarray]) -> Callable[[Path], None]:
    def breaker(d: Path) -> None:
        arr = np.load(d / f"{name}.npy")
        np.save(d / f"{name}.npy", fn(arr))

    return breaker


def _set_value(index: tuple[int, ...], value: float) -> Callable[[np.ndarray], np.ndarray]:
    def fn(arr: np.ndarray) -> np.ndarray:
        arr = arr.copy()
        arr[index] = value
        return arr

    return fn


def _truncate(name: str, keep: int) -> Callable[[Path], None]:
    def breaker(d: Path) -> None:
        raw = (d / f"{name}.npy").read_bytes()
        (d / f"{name}.npy").write_bytes(raw[:keep])

    return breaker


def _write_empty_set(d: Path) -> None:
    for name in ("obs", "action", "xy", "ring", "done"):
        _edit_array(name, lambda a: a[:0])(d)
    np.save(d / "lengths.npy", np.zeros(0, np.int64))

    def fn(meta: dict) -> None:
        meta.update(num_trajectories=0, returns=[], success=[])

    _edit_meta(fn)(d)


def _unlink(name: str) -> Callable[[Path], None]:
    return lambda d: (d / name).unlink()


def _drop_obs_entirely(d: Path) -> None:
    (d / "obs.npy").unlink()
    _edit_meta(lambda m: m["fields"].pop("obs"))(d)


# name -> (breaker(set_dir), file named in the message ("" = the directory itself), words in the message)
LOAD_CASES: dict[str, tuple[Callable[[Path], None], str, list[str]]] = {
    "missing_dir": (shutil.rmtree, "", ["no such directory"]),
    "missing_meta": (_unlink("meta.json"), "meta.json", ["missing"]),
    "bad_json": (
        lambda d: (d / "meta.json").write_text('{"format": "sgd-jax-'),
        "meta.json",
        ["invalid JSON"],
    ),
    "nan_in_json": (
        lambda d: (d / "meta.json").write_text((d / "meta.json").read_text().replace("-0.5", "NaN")),
        "meta.json",
        ["invalid JSON", "NaN"],
    ),
    "json_not_object": (lambda d: (d / "meta.json").write_text("[1, 2]"), "meta.json", ["JSON object"]),
    "wrong_format": (_edit_meta(lambda m: m.update(format="other")), "meta.json", ["wrong format"]),
    "bad_version": (_edit_meta(lambda m: m.update(version=2)), "meta.json", ["unsupported version 2"]),
    "string_version": (_edit_meta(lambda m: m.update(version="1")), "meta.json", ["unsupported version"]),
    "missing_key": (_edit_meta(lambda m: m.pop("task")), "meta.json", ["missing key", "task"]),
    "unknown_key": (_edit_meta(lambda m: m.update(extras={})), "meta.json", ["unknown key", "extras"]),
    "bad_field_spec": (
        _edit_meta(lambda m: m["fields"]["xy"].update(shape="2")),
        "meta.json",
        ["shape", "list"],
    ),
    "unknown_dtype_in_meta": (
        _edit_meta(lambda m: m["fields"]["done"].update(dtype="complex64")),
        "meta.json",
        ["unknown dtype", "complex64"],
    ),
    "missing_lengths": (_unlink("lengths.npy"), "lengths.npy", ["missing"]),
    "missing_field_file": (_unlink("xy.npy"), "xy.npy", ["missing file"]),
    "required_field_absent": (_drop_obs_entirely, "obs.npy", ["missing required field"]),
    "stray_npy": (lambda d: np.save(d / "stray.npy", np.zeros(10)), "stray.npy", ["not listed"]),
    "truncated_data": (_truncate("action", -3), "action.npy", ["truncated"]),
    "truncated_header": (_truncate("obs", 20), "obs.npy", ["header"]),
    "not_npy": (lambda d: (d / "xy.npy").write_bytes(b"hello world" * 20), "xy.npy", ["not a readable .npy"]),
    "pickled": (
        lambda d: np.save(d / "xy.npy", np.array([None] * 10, dtype=object), allow_pickle=True),
        "xy.npy",
        ["pickled"],
    ),
    "dtype_vs_meta": (
        _edit_array("obs", lambda a: a.astype(np.float64)),
        "obs.npy",
        ["dtype float64", "float32"],
    ),
    "ring_dtype_consistent_but_wrong": (
        lambda d: (
            _edit_array("ring", lambda a: a.astype(np.int64))(d),
            _edit_meta(lambda m: m["fields"]["ring"].update(dtype="int64"))(d),
        ),
        "ring.npy",
        ["int32"],
    ),
    "shape_vs_meta": (
        _edit_array("action", lambda a: np.zeros((10, 3), np.float32)),
        "action.npy",
        ["shape"],
    ),
    "leading_dimension": (_edit_array("xy", lambda a: a[:-1]), "xy.npy", ["leading dimension 9", "= 10"]),
    "lengths_not_summing": (
        lambda d: np.save(d / "lengths.npy", np.array([3, 5, 3])),
        "obs.npy",
        ["leading dimension 10", "sum(lengths) = 11"],
    ),
    "lengths_2d": (_edit_array("lengths", lambda a: a.reshape(3, 1)), "lengths.npy", ["1-D"]),
    "lengths_float": (_edit_array("lengths", lambda a: a.astype(np.float64)), "lengths.npy", ["integer"]),
    "lengths_non_positive": (
        lambda d: np.save(d / "lengths.npy", np.array([3, 7, 0])),
        "lengths.npy",
        ["non-positive length 0", "trajectory 2"],
    ),
    "empty_set": (_write_empty_set, "lengths.npy", ["empty"]),
    "num_trajectories": (
        _edit_meta(lambda m: m.update(num_trajectories=4)),
        "meta.json",
        ["num_trajectories"],
    ),
    "returns_length": (_edit_meta(lambda m: m.update(returns=[1.0])), "meta.json", ["returns", "1 entries"]),
    "success_length": (_edit_meta(lambda m: m.update(success=[True])), "meta.json", ["success", "1 entries"]),
    "success_not_bool": (
        _edit_meta(lambda m: m.update(success=[1, 0, 1])),
        "meta.json",
        ["success", "boolean"],
    ),
    "obs_spec_mismatch": (
        _edit_meta(lambda m: m["obs_spec"].update(shape=[5])),
        "meta.json",
        ["obs_spec shape [5]"],
    ),
    "nan_in_obs": (
        _edit_array("obs", _set_value((4, 2), np.nan)),
        "obs.npy",
        ["NaN", "trajectory 1, step 1"],
    ),
    "inf_in_xy": (_edit_array("xy", _set_value((9, 0), np.inf)), "xy.npy", ["inf", "trajectory 2, step 1"]),
}


@pytest.mark.parametrize("mmap", [True, False])
@pytest.mark.parametrize("case", sorted(LOAD_CASES))
def test_load_rejects(tmp_path: Path, case: str, mmap: bool) -> None:
    breaker, file, words = LOAD_CASES[case]
    d = save(make_set(), tmp_path / "set")
    breaker(d)
    with pytest.raises(TrajectoryFormatError) as info:
        load(d, mmap=mmap)
    raises_format(d / file if file else d, *words)(info.value)


def test_load_not_a_directory(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(TrajectoryFormatError, match="not a directory"):
        load(tmp_path / "f")


def test_load_min_length_and_require(tmp_path: Path) -> None:
    d = save(make_set(), tmp_path / "set")
    assert load(d, min_length=2).num_trajectories == 3
    with pytest.raises(TrajectoryFormatError) as info:
        load(d, min_length=3)
    raises_format(d / "lengths.npy", "trajectory 2 has length 2", "shorter than min_length=3")(info.value)
    with pytest.raises(TrajectoryFormatError) as info:
        load(d, require=("obs", "action", "reward"))
    raises_format(d / "reward.npy", "missing required field")(info.value)
    assert load(d, require=("obs", "action", "xy")).fields["xy"].shape == (10, 2)


def test_nan_scan_is_chunked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(data_checks, "_FINITE_CHECK_CHUNK", 8)  # 2 rows of obs per chunk
    d = save(make_set(), tmp_path / "set")
    _edit_array("obs", _set_value((9, 3), np.nan))(d)  # last chunk: trajectory 2, step 1
    seen: list[int] = []
    real_isfinite = np.isfinite

    def spy(x: np.ndarray, *args: object, **kwargs: object) -> np.ndarray:
        seen.append(int(np.size(x)))
        return real_isfinite(x, *args, **kwargs)

    monkeypatch.setattr(np, "isfinite", spy)
    with pytest.raises(TrajectoryFormatError, match=r"NaN .*trajectory 2, step 1 \(row 9\)"):
        load(d, mmap=True)
    assert seen and max(seen) <= 8


def test_error_pickles() -> None:
    err = TrajectoryFormatError("/x/obs.npy", "contains NaN")
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err) == "/x/obs.npy: contains NaN"
    assert again.path == "/x/obs.npy" and again.problem == "contains NaN"
    assert isinstance(again, ValueError)


# ------------------------------------------------------------------------------------------------
# Importer for the paper's states-only folders


def write_state_folder(d: Path, numbers: tuple[int, ...] = (1, 10, 2, 3), obs_dim: int = 3) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    for k in numbers:
        np.save(d / f"traj{k}.npy", np.full((k + 1, obs_dim), float(k)))  # float64, as upstream writes
    return d


def test_import_state_folder_natural_order(tmp_path: Path) -> None:
    src = write_state_folder(tmp_path / "src")
    (src / "notes.txt").write_text("ignored by the pattern")
    tset = import_state_folder(src, "ant_maze", action_dim=8)
    assert [int(o[0, 0]) for o in tset.split("obs")] == [1, 2, 3, 10]
    np.testing.assert_array_equal(tset.lengths, [2, 3, 4, 11])
    assert tset.fields["obs"].dtype == np.float32
    assert tset.fields["action"].shape == (20, 0) and tset.fields["action"].dtype == np.float32
    assert not tset.has_actions
    assert tset.generator["kind"] == "import" and tset.generator["has_actions"] is False
    assert tset.generator["source"] == str(src.absolute())
    assert tset.generator["files"] == ["traj1.npy", "traj2.npy", "traj3.npy", "traj10.npy"]
    assert tset.generator["action_dim"] == 8
    assert tset.returns is None and tset.success is None
    assert tset.obs_spec == {"shape": [3], "dtype": "float32", "kind": "state"}

    d = save(tset, tmp_path / "set")
    loaded = load(d, require=("obs",))
    assert_sets_equal(tset, loaded)
    with pytest.raises(TrajectoryFormatError) as info:
        load(d)  # default require=("obs", "action")
    raises_format(d / "action.npy", "no actions", "require=('obs',)")(info.value)
    s = summary(loaded)
    assert s["has_actions"] is False and s["success_rate"] is None and s["return_mean"] is None
    assert padded(loaded).data["action"].shape == (4, 11, 0)
    assert import_state_folder(src, "ant_maze", pattern="traj1*.npy").num_trajectories == 2


def _bad_1d(d: Path) -> str:
    np.save(d / "traj5.npy", np.zeros(4))
    return "traj5.npy"


def _bad_nan(d: Path) -> str:
    arr = np.zeros((4, 3))
    arr[2, 1] = np.nan
    np.save(d / "traj5.npy", arr)
    return "traj5.npy"


def _bad_overflow(d: Path) -> str:
    np.save(d / "traj5.npy", np.full((4, 3), 1e300))  # finite as float64, inf as float32
    return "traj5.npy"


def _bad_dim(d: Path) -> str:
    np.save(d / "traj5.npy", np.zeros((4, 5)))
    return "traj5.npy"


def _bad_pickle(d: Path) -> str:
    np.save(d / "traj5.npy", np.array([np.zeros(3), np.zeros(4)], dtype=object), allow_pickle=True)
    return "traj5.npy"


def _bad_empty(d: Path) -> str:
    np.save(d / "traj5.npy", np.zeros((0, 3)))
    return "traj5.npy"


@pytest.mark.parametrize(
    ("breaker", "words"),
    [
        (_bad_1d, ["2-D", "shape [4]"]),
        (_bad_nan, ["NaN", "step 2"]),
        (_bad_overflow, ["inf"]),
        (_bad_dim, ["mismatched obs_dim 5", "traj1.npy has obs_dim 3"]),
        (_bad_pickle, ["pickled"]),
        (_bad_empty, ["empty"]),
    ],
)
def test_import_rejects_bad_file(tmp_path: Path, breaker: Callable[[Path], str], words: list[str]) -> None:
    src = write_state_folder(tmp_path / "src")
    bad = breaker(src)
    with pytest.raises(TrajectoryFormatError) as info:
        import_state_folder(src, "t")
    raises_format(src.absolute() / bad, *words)(info.value)


def test_import_rejects_missing_or_empty_folder(tmp_path: Path) -> None:
    with pytest.raises(TrajectoryFormatError, match="no such directory"):
        import_state_folder(tmp_path / "nope", "t")
    (tmp_path / "empty").mkdir()
    with pytest.raises(TrajectoryFormatError, match="no files match"):
        import_state_folder(tmp_path / "empty", "t")
    with pytest.raises(ValueError, match="action_dim"):
        import_state_folder(write_state_folder(tmp_path / "src"), "t", action_dim=0)


# ------------------------------------------------------------------------------------------------
# CLI


def test_cli_import_and_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = write_state_folder(tmp_path / "src")
    dst = tmp_path / "sets" / "imported"
    assert main(["import", str(src), str(dst), "--task", "ant_maze", "--action-dim", "8"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["written"] == str(dst.absolute()) and out["num_trajectories"] == 4
    assert load(dst, require=("obs",)).generator["action_dim"] == 8

    assert main(["info", str(dst)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["num_trajectories"] == 4 and info["length_max"] == 11 and info["has_actions"] is False

    # Importing onto an existing set fails without --overwrite, and keeps the old set.
    assert main(["import", str(src), str(dst), "--task", "other"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert load(dst, require=("obs",)).task == "ant_maze"
    assert main(["import", str(src), str(dst), "--task", "other", "--overwrite"]) == 0
    assert load(dst, require=("obs",)).task == "other"


def test_cli_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "no such directory" in err and str(tmp_path / "missing") in err

    src = write_state_folder(tmp_path / "src")
    _bad_nan(src)
    assert main(["import", str(src), str(tmp_path / "dst"), "--task", "t"]) == 2
    captured = capsys.readouterr()
    assert "traj5.npy" in captured.err and "NaN" in captured.err and captured.out == ""
    assert listing(tmp_path) == ["src"]  # nothing written, no temp dirs

    d = save(make_set(), tmp_path / "set")
    assert main(["info", str(d), "--min-length", "3"]) == 2
    assert "shorter than min_length" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["import", str(src)])  # usage error: argparse exits with status 2


def test_cli_subset_takes_the_named_trajectories_and_records_where_from(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = save(make_set((3, 5, 2, 4, 6)), tmp_path / "set")
    full = load(src)

    def written(dst: Path, picked: list[int]) -> dict:
        part = load(dst)
        assert part.lengths.tolist() == [full.lengths[i] for i in picked]
        for name in full.fields:  # row for row the source's trajectories, in the order asked
            np.testing.assert_array_equal(part.fields[name], np.concatenate([full.split(name)[i] for i in picked]))
        assert part.success == tuple(full.success[i] for i in picked)
        assert part.returns == tuple(full.returns[i] for i in picked)
        assert part.task == full.task and part.generator == full.generator
        origin = part.extra["subset_of"]
        assert origin["fingerprint"] == fingerprint(full) and origin["num_trajectories"] == 5
        assert origin["indices"] == picked and origin["path"] == str(src)
        return origin

    assert main(["subset", str(src), str(tmp_path / "first2"), "--first", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["num_trajectories"] == 2
    assert written(tmp_path / "first2", [0, 1])["first"] == 2
    assert main(["subset", str(src), str(tmp_path / "picked"), "--indices", "4,0,2"]) == 0
    assert json.loads(capsys.readouterr().out)["subset_of"]["indices"] == [4, 0, 2]
    written(tmp_path / "picked", [4, 0, 2])
    assert main(["subset", str(src), str(tmp_path / "drawn"), "--sample", "3", "--seed", "7"]) == 0
    drawn = json.loads(capsys.readouterr().out)["subset_of"]["indices"]
    assert len(set(drawn)) == 3 and drawn == sorted(drawn) and written(tmp_path / "drawn", drawn)["seed"] == 7
    assert main(["subset", str(src), str(tmp_path / "again"), "--sample", "3", "--seed", "7"]) == 0
    assert load(tmp_path / "again").lengths.tolist() == load(tmp_path / "drawn").lengths.tolist()
    assert main(["subset", str(src), str(tmp_path / "all"), "--first", "5"]) == 0
    assert fingerprint(load(tmp_path / "all")) == fingerprint(full)  # the whole set is the same data


@pytest.mark.parametrize(
    "flags, words",
    [
        (["--first", "0"], ["--first 0", "5 trajectories", "1..5"]),
        (["--first", "6"], ["--first 6", "5 trajectories"]),
        (["--sample", "9"], ["--sample 9", "5 trajectories"]),
        (["--indices", "0,5"], ["[5] out of range", "0..4"]),
        (["--indices", "-1"], ["[-1] out of range"]),
        (["--indices", "1,2,1"], ["[1] listed more than once"]),
        (["--indices", "0,x"], ["--indices '0,x'", "comma-separated"]),
    ],
)
def test_cli_subset_rejects_impossible_picks_writing_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], words: list[str]
) -> None:
    src = save(make_set((3, 5, 2, 4, 6)), tmp_path / "set")
    assert main(["subset", str(src), str(tmp_path / "out"), *flags]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.startswith("error: ")
    for word in words:
        assert word in captured.err, (word, captured.err)
    assert listing(tmp_path) == ["set"]


def test_cli_subset_keeps_what_is_there(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = save(make_set((3, 5, 2, 4, 6)), tmp_path / "set")
    old = save(make_set(), tmp_path / "old")
    assert main(["subset", str(src), str(old), "--first", "2"]) == 2
    assert "already exists" in capsys.readouterr().err and load(old).num_trajectories == 3
    assert main(["subset", str(src), str(src), "--first", "2", "--overwrite"]) == 2
    assert "the set it is read from" in capsys.readouterr().err and load(src).num_trajectories == 5
    assert main(["subset", str(src), str(old), "--first", "2", "--overwrite"]) == 0
    assert load(old).num_trajectories == 2
    with pytest.raises(SystemExit):
        main(["subset", str(src), str(tmp_path / "x"), "--first", "1", "--sample", "1"])  # one way to pick


def test_cli_as_module_and_quiet_import(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONWARNINGS": "error::RuntimeWarning"}
    quiet = subprocess.run(
        [sys.executable, "-c", "import sgd_jax.trajectories"], capture_output=True, text=True, env=env
    )
    assert quiet.returncode == 0 and quiet.stdout == "" and quiet.stderr == ""
    d = save(make_set(), tmp_path / "set")
    ok = subprocess.run(
        [sys.executable, "-m", "sgd_jax.trajectories", "info", str(d)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["task"] == "ball_maze"
    bad = subprocess.run(
        [sys.executable, "-m", "sgd_jax.trajectories", "info", str(tmp_path / "nope")],
        capture_output=True,
        text=True,
        env=env,
    )
    assert bad.returncode == 2 and "no such directory" in bad.stderr and bad.stdout == ""
