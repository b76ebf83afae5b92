"""Bad input refused at its root (issue 14), one test group per class:

1. a file that does not parse is named, with the kind of file it should have been (config.json, model.json,
   .msgpack, a checkpoint);
2. a directory of the wrong kind is refused, saying what it is and what the reader takes;
3. what the validator accepts, the code runs: a big-endian set is converted on load and trains; images smaller
   than the conv torso takes are refused before anything is written;
4. nothing is written before the first state exists: a failed start leaves no run directory, a failed resume leaves
   the previous one untouched;
5. resume on a directory without a checkpoint starts a fresh run, saying so in one line.

Jit stays disabled (tests/conftest.py): every run here is a few SGD iterations on a tiny synthetic set.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization, struct

import envs_mjx
from sgd_jax import data as tj
from sgd_jax import loop, train
from sgd_jax import subgoals as sg
from sgd_jax.core.files import InputFileError, dir_kind, read_json, read_msgpack
from sgd_jax.data import synthetic
from sgd_jax.experts import rl
from sgd_jax.methods import subgoal_rewards
from sgd_jax.subgoals import svdd
from sgd_jax.train import evaluate

CFG = sg.SubgoalConfig.preset("tiny", n_goals=3, hidden=(8,), batch_size=2, iterations_per_chunk=2)
SUBGOAL_CONFIG = {"subgoals": dataclasses.asdict(CFG), "seed": 0}


def _paths() -> tj.TrajectorySet:
    return synthetic.paths(synthetic.PathConfig(n_trajectories=4, n_regions=3, mean_length=10, min_length=5))


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under `root` and its bytes (None for a directory)."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


@struct.dataclass
class _Counter:
    x: jax.Array


def _counter(init=None, **kw) -> loop.Learner:
    return loop.Learner(
        name="counter",
        init=init or (lambda key: _Counter(x=jnp.zeros((), jnp.float32))),
        chunk=lambda s: (_Counter(x=s.x + 1.0), {"x": s.x + 1.0}),
        units_per_chunk=1,
        unit_name="iterations",
        **kw,
    )


def _run_counter(run_dir: Path, total: int = 2, **kw) -> loop.RunResult:
    return loop.run(_counter(), run_dir=run_dir, total_units=total, config={"a": 1}, progress=False, **kw)


@pytest.fixture(scope="module")
def subgoal_run(tmp_path_factory) -> Path:
    """A real (tiny) sub-goal run: the loop's records and model.json + model.msgpack, as the CLI leaves them."""
    run = tmp_path_factory.mktemp("subgoals") / "run"
    data = sg.prepare_data(_paths(), CFG)
    result = loop.run(sg.make_learner(data, CFG), run_dir=run, total_units=2, config=SUBGOAL_CONFIG, progress=False)
    sg.save_model(run, sg.SubgoalModel(cfg=CFG, obs_shape=tuple(data.obs.shape[2:]), params=result.state.params))
    return run


def _subgoal_reward(model_dir: Path):
    return subgoal_rewards.subgoal(
        train.TrainConfig(task="point_mass"), envs_mjx.make("point_mass"), model_dir=model_dir
    )


# ----------------------------------------------------------------------------------------------------------
# 1. A file that does not parse is named, with what it should have been


def test_the_shared_reader_names_the_path_and_the_kind(tmp_path):
    bad = tmp_path / "config.json"
    bad.write_text('{"train": {"task": "point_mass",, }}')
    want = rf"^{re.escape(str(bad))}: not a valid training-run config \(JSON error at line 1 column 33: "
    with pytest.raises(InputFileError, match=want):
        read_json(bad, "training-run config")
    bad.write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"config.json: not a valid run config \(expected a JSON object, got list\)"):
        read_json(bad, "run config")
    with pytest.raises(ValueError, match=r"nothing.json: no such file \(expected a run config\)"):
        read_json(tmp_path / "nothing.json", "run config")
    with pytest.raises(ValueError, match=r": is a directory \(expected a run config file\)"):
        read_json(tmp_path, "run config")
    blob = tmp_path / "p.msgpack"
    blob.write_bytes(serialization.msgpack_serialize({"a": np.zeros(2)}) + b"junk")
    with pytest.raises(InputFileError, match=r"p.msgpack: not a valid policy \(msgpack: ExtraData"):
        read_msgpack(blob, "policy")


def test_json_nested_too_deeply_is_named_not_a_recursion_error(tmp_path):
    deep = "[" * 100_000 + "]" * 100_000
    (tmp_path / "c.json").write_text(deep)
    with pytest.raises(InputFileError, match=r"c.json: not a valid run config \(JSON nested too deeply"):
        read_json(tmp_path / "c.json", "run config")
    good = tj.save(synthetic.paths(synthetic.PathConfig(n_trajectories=2, mean_length=8, min_length=6)), tmp_path / "s")
    (good / "meta.json").write_text(deep)
    with pytest.raises(ValueError, match=r"meta.json: invalid JSON: maximum recursion depth"):
        tj.load(good)


def test_a_corrupt_run_config_is_named_on_resume_and_on_evaluate(tmp_path):
    run = tmp_path / "run"
    _run_counter(run)
    (run / "config.json").write_text('{"a": 1, "b": }')
    before = _snapshot(run)
    with pytest.raises(InputFileError, match=rf"{re.escape(str(run))}/config.json: not a valid run config \(JSON"):
        _run_counter(run, total=4, resume=True)
    cfg = train.make_config("point_mass", "dense", "tiny")  # the A2C learner, through train.train
    with pytest.raises(InputFileError, match=r"run/config.json: not a valid run config \(JSON error at line 1"):
        train.train(cfg, run, resume=True, progress=False)
    assert _snapshot(run) == before
    for read in (train.load_run_config, evaluate.load_run):
        with pytest.raises(InputFileError, match=r"run/config.json: not a valid training-run config \(JSON error"):
            read(run)
    (run / "config.json").write_text(json.dumps({"train": {"task": "point_mass", "no_such_field": 1}}))
    with pytest.raises(InputFileError, match=r"config.json: not a valid training-run config \(ValueError: unknown"):
        train.load_run_config(run)
    good = dataclasses.asdict(train.make_config("point_mass", "dense", "tiny"))
    cases = [("a2c", "entropy_coef", None, "float"), ("a2c", "num_envs", [1], "int"),
             ("a2c", "learning_rate", "abc", "float"), (None, "seeds", True, "int")]  # fmt: skip
    for section, name, bad, want in cases:  # a field of the wrong JSON type is named with its file
        broken = json.loads(json.dumps(good))
        (broken[section] if section else broken)[name] = bad
        (run / "config.json").write_text(json.dumps({"train": broken}))
        field = f"{'A2CConfig' if section else 'TrainConfig'}.{name}: expected {want}, got {bad!r}"
        with pytest.raises(InputFileError, match=r"config.json: not a valid training-run config .*" + re.escape(field)):
            evaluate.load_run(run)
    assert _snapshot(run) == {**before, "config.json": (run / "config.json").read_bytes()}  # nothing created


def test_a_corrupt_subgoal_model_or_checkpoint_is_named(subgoal_run, tmp_path):
    model = tmp_path / "model"
    shutil.copytree(subgoal_run, model)
    assert sg.load_model(model).cfg == CFG
    good = (model / "model.json").read_bytes()
    (model / "model.json").write_text('{"format": "sgd-jax-subgoal-model", "version": 1,')
    with pytest.raises(InputFileError, match=r"model/model.json: not a valid sub-goal model description \(JSON"):
        _subgoal_reward(model)
    (model / "model.json").write_bytes(good)
    blob = (model / "model.msgpack").read_bytes()
    (model / "model.msgpack").write_bytes(blob + b"\x00")
    with pytest.raises(InputFileError, match=r"model.msgpack: not a valid sub-goal model's parameters \(msgpack"):
        _subgoal_reward(model)
    (model / "model.msgpack").write_bytes(blob)
    other = sg.make_network(dataclasses.replace(CFG, hidden=(4,)), (3,)).init(jax.random.PRNGKey(0), jnp.zeros(3))
    sg.save_model(model, sg.SubgoalModel(cfg=CFG, obs_shape=(3,), params=other))  # hidden (8,) in model.json
    with pytest.raises(InputFileError, match="model.msgpack: the classifier parameters do not match the network"):
        sg.load_model(model)
    meta = sorted((model / "checkpoints").glob("*/meta/metadata"))[-1]
    meta.write_text("{")
    before = _snapshot(model)
    learner = sg.make_learner(sg.prepare_data(_paths(), CFG), CFG)
    with pytest.raises(ValueError, match=rf"checkpoints/{meta.parent.parent.name}: not a readable checkpoint"):
        loop.run(learner, run_dir=model, total_units=4, config=SUBGOAL_CONFIG, resume=True, progress=False)
    assert _snapshot(model) == before


# ----------------------------------------------------------------------------------------------------------
# 2. A directory of the wrong kind is refused


def test_readers_refuse_a_directory_of_another_kind(subgoal_run, tmp_path):
    assert dir_kind(subgoal_run) == "sub-goal run"
    want = "is a sub-goal run, not a training run; evaluate takes a training run directory"
    with pytest.raises(InputFileError, match=want):
        evaluate.load_run(subgoal_run)
    with pytest.raises(InputFileError, match="is a sub-goal run, not a training run; experts export takes"):
        rl.export_policies(subgoal_run, None, tmp_path / "out" / "policy")
    assert not (tmp_path / "out").exists()

    empty = tmp_path / "empty"
    empty.mkdir()
    want = "empty: is an empty directory, not a sub-goal run; --reward-kw model_dir= takes a sub-goal run directory"
    with pytest.raises(InputFileError, match=want):
        _subgoal_reward(empty)
    tset_dir = tj.save(_paths(), tmp_path / "set")
    with pytest.raises(InputFileError, match="set: is a trajectory set, not a sub-goal run"):
        _subgoal_reward(tset_dir)
    unfinished = tmp_path / "unfinished"
    shutil.copytree(subgoal_run, unfinished, ignore=shutil.ignore_patterns("model.*"))
    with pytest.raises(InputFileError, match="model.json: no such file: the sub-goal run has not finished"):
        _subgoal_reward(unfinished)

    cfg = train.make_config("point_mass", "dense", "tiny")
    fresh = tmp_path / "training"
    fresh.mkdir()
    (fresh / "config.json").write_text(json.dumps({"train": cfg.to_dict()}))
    with pytest.raises(InputFileError, match="training: is a training run, not a sub-goal run"):
        _subgoal_reward(fresh)
    with pytest.raises(InputFileError, match="training: a training run with no checkpoints yet"):
        evaluate.load_run(fresh)
    assert sorted(p.name for p in fresh.iterdir()) == ["config.json"]  # reading made no checkpoints/


# ----------------------------------------------------------------------------------------------------------
# 3. What the validator accepts, the code runs


def test_a_big_endian_set_is_converted_on_load_and_trains(tmp_path):
    tset = _paths()
    tset = dataclasses.replace(tset, fields={**tset.fields, "count": np.arange(tset.total_steps, dtype=np.int16)})
    path = tj.save(tset, tmp_path / "set")
    for name, arr in tset.fields.items():  # rewrite every field, and the lengths, big-endian
        np.save(path / f"{name}.npy", arr.astype(arr.dtype.newbyteorder(">")))
    np.save(path / "lengths.npy", tset.lengths.astype(">i8"))
    loaded = tj.load(path, require=("obs",))
    for name, arr in loaded.fields.items():
        assert arr.dtype.isnative and arr.dtype.name == tset.fields[name].dtype.name, name
        np.testing.assert_array_equal(arr, tset.fields[name])
    assert loaded.lengths.dtype.isnative
    result = loop.run(
        sg.make_learner(sg.prepare_data(loaded, CFG), CFG),
        run_dir=tmp_path / "run",
        total_units=2,
        config=SUBGOAL_CONFIG,
        progress=False,
    )
    assert np.isfinite(result.metrics["loss"])
    assert svdd.prepare_states(loaded).dtype == jnp.float32

    big = {**tset.fields, "obs": tset.fields["obs"].astype(">f4")}
    swapped = tj.TrajectorySet(fields=big, lengths=tset.lengths, task="synthetic")
    assert swapped.fields["obs"].dtype.isnative  # an in-memory set converts on construction too
    swapped.fields["obs"] = tset.fields["obs"].astype(">f4")  # set behind its back: the validator refuses it
    with pytest.raises(tj.TrajectoryFormatError, match=r"obs.npy: field 'obs' is >f4 \(not the machine's byte order"):
        tj.validate(swapped, require=("obs",))


def test_images_smaller_than_the_conv_torso_are_refused_before_anything_is_written(tmp_path, capsys):
    from sgd_jax.cli import subgoals as subgoals_cli

    assert sg.networks.conv_min_size() == 20
    network = sg.make_network(CFG, (20, 24, 3))
    jax.eval_shape(network.init, jax.random.PRNGKey(0), jax.ShapeDtypeStruct((1, 20, 24, 3), jnp.float32))
    small = synthetic.pixel_like(8, min_length=3, max_length=4, n_regions=3, size=16)  # 8: the tiny batch size
    want = r"images of per-step shape \(16, 16, 3\) are smaller than the conv torso takes .* at least 20x20 pixels"
    with pytest.raises(ValueError, match=want):
        sg.prepare_data(small, CFG)
    with pytest.raises(ValueError, match=want):
        svdd.prepare_states(small, svdd.SVDDConfig.preset("tiny"))
    with pytest.raises(ValueError, match=r"\(19, 40, 3\) are smaller"):
        sg.is_image((19, 40, 3))
    path = tj.save(small, tmp_path / "set")
    run = tmp_path / "runs" / "small"
    argv = ["--trajectories", str(path), "--n-goals", "3", "--run-dir", str(run), "--preset", "tiny", "--quiet"]
    try:
        status = subgoals_cli.main(argv)
    except SystemExit as exc:  # (a command may exit rather than return its status)
        status = exc.code
    assert status not in (0, None)
    assert re.search(want, capsys.readouterr().err)
    assert not (tmp_path / "runs").exists()


# ----------------------------------------------------------------------------------------------------------
# 4. Nothing is written before the input is known to be good


@pytest.mark.parametrize("error", [ValueError("bad input"), ZeroDivisionError("division by zero")])
def test_a_failed_start_leaves_no_run_directory(tmp_path, error):
    def init(key):
        raise error

    run = tmp_path / "a" / "run"
    with pytest.raises(type(error)):
        loop.run(_counter(init), run_dir=run, total_units=2, config={"a": 1}, progress=False)
    with pytest.raises(type(error)):  # on resume as well (nothing to resume: init runs)
        loop.run(_counter(init), run_dir=run, total_units=2, config={"a": 1}, resume=True, progress=False)
    assert not (tmp_path / "a").exists()


def test_a_failed_resume_leaves_the_run_directory_untouched(tmp_path):
    run = tmp_path / "run"
    _run_counter(run)
    before = _snapshot(run)

    def other_state(key):
        return {"y": jnp.zeros(3)}

    with pytest.raises(ValueError, match="has a different state structure"):
        loop.run(_counter(other_state), run_dir=run, total_units=4, config={"a": 1}, resume=True, progress=False)
    with pytest.raises(ValueError, match="the config differs from the run's config.json in: a"):
        loop.run(_counter(), run_dir=run, total_units=4, config={"a": 2}, resume=True, progress=False)
    with pytest.raises(FileExistsError, match="already holds a run"):
        _run_counter(run)
    assert _snapshot(run) == before
    shutil.rmtree(run / "checkpoints", ignore_errors=False)
    (run / "config.json").unlink()
    (run / "metrics.jsonl").unlink()
    (run / "checkpoints").mkdir()  # checkpoints/ alone still marks a run a fresh start must not take over
    with pytest.raises(FileExistsError, match="already holds a run"):
        _run_counter(run)
    assert _snapshot(run)["checkpoints"] is None


# ----------------------------------------------------------------------------------------------------------
# 5. Resume without a checkpoint


def test_resume_without_a_checkpoint_starts_fresh_and_says_so(tmp_path, capsys):
    run = tmp_path / "run"
    result = _run_counter(run, resume=True)
    assert capsys.readouterr().err == f"no checkpoint in {run}: starting a fresh run\n"
    assert result.units == 2 and float(result.state.x) == 2.0
    again = _run_counter(run, total=3, resume=True)  # a checkpoint now: it continues, silently
    assert capsys.readouterr().err == "" and again.units == 3 and float(again.state.x) == 3.0
    shutil.rmtree(run / "checkpoints")  # killed before its first checkpoint: config.json and metrics remain
    result = _run_counter(run, resume=True)
    assert capsys.readouterr().err == f"no checkpoint in {run}: starting a fresh run\n"
    assert [line["units"] for line in loop.read_metrics(run)] == [1, 2]
