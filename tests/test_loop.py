"""The host loop: run directory, retention, resume refusals, zero-size checkpoints, kill-and-resume, recompilation."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from sgd_jax import loop, train
from sgd_jax.loop import Checkpointer, records

_TIMING = ("wall_time", "units_per_s")


@struct.dataclass
class _Counter:
    x: jax.Array
    key: jax.Array


def _counter_chunk(state: _Counter):
    """x goes 1, 2, 3, ...; score peaks at x = 3."""
    key, sub = jax.random.split(state.key)
    x = state.x + 1.0
    return _Counter(x=x, key=key), {"score": -jnp.square(x - 3.0), "noise": jax.random.uniform(sub)}


def _counter_learner(**hooks) -> loop.Learner:
    return loop.Learner(
        name="counter",
        init=lambda key: _Counter(x=jnp.zeros((), jnp.float32), key=key),
        chunk=jax.jit(_counter_chunk),
        units_per_chunk=10,
        unit_name="iterations",
        **hooks,
    )


def _strip(lines):
    return [{k: v for k, v in line.items() if k not in _TIMING} for line in lines]


def test_run_dir_layout_metrics_and_retention(tmp_path):
    result = loop.run(
        _counter_learner(),
        run_dir=tmp_path,
        total_units=60,
        config={"a": 1, "b": {"c": 2}},
        keep_checkpoints=2,
        best_metric="score",
        progress=False,
    )
    assert result.units == 60 and result.chunks == 6 and result.best == 0.0 and result.best_units == 30
    assert json.loads((tmp_path / "config.json").read_text()) == {"a": 1, "b": {"c": 2}}
    lines = loop.read_metrics(tmp_path)
    assert [line["units"] for line in lines] == [10, 20, 30, 40, 50, 60]
    assert all({"chunk", "units", "wall_time", "units_per_s", "score", "noise"} <= set(line) for line in lines)
    assert list((tmp_path / "tb").glob("events.out.tfevents.*"))
    # the last 2 and the best (units 30) are kept
    assert Checkpointer(tmp_path / "checkpoints").steps() == [30, 50, 60]


def test_resume_refuses_a_different_config_and_fresh_runs_refuse_old_dirs(tmp_path):
    loop.run(
        _counter_learner(), run_dir=tmp_path, total_units=20, config={"lr": 1, "net": {"width": 8}}, progress=False
    )
    with pytest.raises(ValueError, match=r"net\.width, seed_extra"):
        loop.run(
            _counter_learner(),
            run_dir=tmp_path,
            total_units=40,
            config={"lr": 1, "net": {"width": 9}, "seed_extra": 0},
            resume=True,
            progress=False,
        )
    with pytest.raises(FileExistsError, match="--resume"):
        loop.run(_counter_learner(), run_dir=tmp_path, total_units=40, config={"lr": 1}, progress=False)
    with pytest.raises(ValueError, match="total_units"):
        loop.run(_counter_learner(), run_dir=tmp_path / "new", total_units=0, config={}, progress=False)


def test_resume_takes_a_setting_added_since_at_its_default(tmp_path):
    """A run whose config.json predates a setting resumes when the setting is at its default, not otherwise."""
    loop.run(_counter_learner(), run_dir=tmp_path, total_units=20, config={"net": {"width": 8}}, progress=False)
    defaults = {"net.width": 4, "net.warmup": 0}
    newer = {"net": {"width": 8, "warmup": 0}}
    result = loop.run(
        _counter_learner(), run_dir=tmp_path, total_units=40, config=newer, config_defaults=defaults, resume=True,
        progress=False,
    )  # fmt: skip
    assert result.units == 40
    assert json.loads((tmp_path / "config.json").read_text()) == {"net": {"width": 8}}  # the run's own record stays
    for config in ({"net": {"width": 8, "warmup": 5}}, {"net": {"width": 4, "warmup": 0}}):  # not at its default;
        with pytest.raises(ValueError, match="cannot resume"):  # or a setting the old run had, changed
            loop.run(
                _counter_learner(), run_dir=tmp_path, total_units=60, config=config, config_defaults=defaults,
                resume=True, progress=False,
            )  # fmt: skip


@pytest.mark.jit
def test_train_resumes_a_run_recorded_before_value_warmup_existed(tmp_path):
    cfg = train.make_config("point_mass", "dense", "tiny", train={"total_steps": 400})
    train.train(cfg, tmp_path, progress=False)
    path = tmp_path / "config.json"
    old = json.loads(path.read_text())
    del old["train"]["a2c"]["value_warmup_updates"]  # as a run of an earlier version wrote it
    path.write_text(json.dumps(old))
    result = train.train(dataclasses.replace(cfg, total_steps=800), tmp_path, resume=True, progress=False)
    assert result.units == 800
    changed = dataclasses.replace(cfg, total_steps=1200, a2c=dataclasses.replace(cfg.a2c, value_warmup_updates=3))
    with pytest.raises(ValueError, match="value_warmup_updates"):
        train.train(changed, tmp_path, resume=True, progress=False)


def test_an_ant_run_recorded_with_the_hips_separate_resumes_only_in_that_model(tmp_path):
    """`fuse_static` became the Ant default after runs were recorded without the field (in the model with the hip
    bodies separate): such a run resumes with `--env.fuse-static false` and is refused, by name, in the fused
    default; its evaluations and exports (`load_run_config`) run in the model it trained in."""
    from sgd_jax.loop.records import check_run_dir

    fused = train.make_config("ant_target", "dense", "tiny")
    separate = train.make_config("ant_target", "dense", "tiny", env={"fuse_static": False})
    assert train.run_config(fused)["task_config"]["fuse_static"] is True
    old = train.run_config(fused)
    del old["task_config"]["fuse_static"]  # as a run of an earlier version wrote it: no such field, env {}
    assert old["train"]["env"] == {}
    (tmp_path / "config.json").write_text(json.dumps(old))
    assert check_run_dir(tmp_path, train.run_config(separate), resume=True, defaults=train.ADDED_SETTINGS) is not None
    with pytest.raises(ValueError, match=r"cannot resume.*task_config\.fuse_static"):
        check_run_dir(tmp_path, train.run_config(fused), resume=True, defaults=train.ADDED_SETTINGS)
    assert train.load_run_config(tmp_path).env == {"fuse_static": False}
    old["task_config"]["fuse_static"] = False  # recorded after the field existed, before the default changed
    (tmp_path / "config.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match=r"task_config\.fuse_static"):
        check_run_dir(tmp_path, train.run_config(fused), resume=True, defaults=train.ADDED_SETTINGS)
    assert check_run_dir(tmp_path, train.run_config(separate), resume=True, defaults=train.ADDED_SETTINGS) is not None
    assert train.load_run_config(tmp_path).env == {"fuse_static": False}
    (tmp_path / "config.json").write_text(json.dumps(train.run_config(fused)))  # a run of today's default
    assert train.load_run_config(tmp_path).env == {"fuse_static": True}
    with pytest.raises(ValueError, match=r"task_config\.fuse_static"):
        check_run_dir(tmp_path, train.run_config(separate), resume=True, defaults=train.ADDED_SETTINGS)


@pytest.mark.jit
def test_value_warmup_trains_two_seeds_and_resumes_exactly(tmp_path):
    """The split optimiser state (warm-up on) checkpoints and restores: 400 + resumed 400 equals 800 at once."""
    cfg = train.make_config(
        "point_mass", "dense", "tiny", train={"total_steps": 1600, "seeds": 2}, a2c={"value_warmup_updates": 6}
    )
    whole = train.train(cfg, tmp_path / "whole", progress=False)
    train.train(dataclasses.replace(cfg, total_steps=800), tmp_path / "cut", progress=False)
    resumed = train.train(cfg, tmp_path / "cut", resume=True, progress=False)
    assert resumed.units == whole.units == 1600
    for a, b in zip(jax.tree.leaves(whole.state.params), jax.tree.leaves(resumed.state.params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    strip = [
        {k: v for k, v in line.items() if k not in ("wall_time", "units_per_s")}
        for line in loop.read_metrics(tmp_path / "whole")
    ]
    again = [
        {k: v for k, v in line.items() if k not in ("wall_time", "units_per_s")}
        for line in loop.read_metrics(tmp_path / "cut")
    ]
    assert strip == again


def test_hooks_on_chunk_and_should_stop(tmp_path):
    def on_chunk(state, metrics):
        return state.replace(x=state.x + 10.0), {"hooked": float(state.x)}

    learner = _counter_learner(on_chunk=on_chunk, should_stop=lambda state, line: line["chunk"] == 2)
    result = loop.run(learner, run_dir=tmp_path, total_units=100, config={}, progress=False)
    assert result.stopped_early and result.chunks == 2 and float(result.state.x) == 22.0
    assert [line["hooked"] for line in loop.read_metrics(tmp_path)] == [1.0, 12.0]
    assert Checkpointer(tmp_path / "checkpoints").latest_step() == 20  # a stop still checkpoints


def test_evaluation_every_eval_every_chunks_and_on_the_final_chunk(tmp_path):
    def eval_fn(state):
        return {"x": float(state.x)}

    run = dict(config={}, progress=False, eval_fn=eval_fn, eval_every=3)
    loop.run(_counter_learner(), run_dir=tmp_path / "a", total_units=70, **run)
    evals = [(line["chunk"], line["eval/x"]) for line in loop.read_metrics(tmp_path / "a") if "eval/x" in line]
    assert evals == [(3, 3.0), (6, 6.0), (7, 7.0)]  # the 7th chunk ends the run: its policy is the one reported
    # a chunk stopped by a time limit is not final: no evaluation there, and the resumed run evaluates as one would
    loop.run(_counter_learner(), run_dir=tmp_path / "b", total_units=70, time_limit_s=1e-9, **run)
    assert not any("eval/x" in line for line in loop.read_metrics(tmp_path / "b"))
    loop.run(_counter_learner(), run_dir=tmp_path / "b", total_units=70, resume=True, **run)
    assert [(line["chunk"], line["eval/x"]) for line in loop.read_metrics(tmp_path / "b") if "eval/x" in line] == evals


def test_zero_size_leaves_round_trip_through_orbax(tmp_path):
    """A real MJX Data holds dozens of empty arrays: they are filtered on save and rebuilt from the template."""
    import mujoco
    from mujoco import mjx

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    data = mjx.make_data(model)
    tree = {
        "data": data,
        "empty": jnp.zeros((0, 3), jnp.int32),
        "key": jax.random.PRNGKey(3),
        "flag": jnp.array([True, False]),
    }
    leaves = jax.tree.leaves(tree)
    assert sum(leaf.size == 0 for leaf in leaves) >= 5
    ckpt = Checkpointer(tmp_path, async_save=False)
    ckpt.save(7, tree, {"note": "x"})
    restored, meta = ckpt.restore(7, jax.eval_shape(lambda: tree))
    ckpt.close()
    assert meta["note"] == "x"
    assert jax.tree.structure(restored) == jax.tree.structure(tree)
    for a, b in zip(jax.tree.leaves(restored), leaves, strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ValueError, match="different state structure"):
        Checkpointer(tmp_path).restore(7, jax.eval_shape(lambda: {"other": jnp.zeros(2)}))


# -- the A2C learner (jit) --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_fns():
    """One compiled A2C setup on the trivial env, shared by the tests below (compiled once)."""
    cfg = train.make_config("point_mass", "dense", "tiny")
    return train.build(cfg)


class _Killed(Exception):
    pass


def _kill_at(chunk: int):
    def should_stop(state, line):
        if line["chunk"] == chunk:
            raise _Killed(f"killed after chunk {chunk}'s metrics line, before its checkpoint")
        return False

    return should_stop


@pytest.mark.jit
def test_second_chunk_call_does_not_recompile(tiny_fns):
    fns, reward_params = tiny_fns
    state = fns.init(jax.random.PRNGKey(0))
    weak = [jax.tree_util.keystr(p) for p, x in jax.tree_util.tree_flatten_with_path(state)[0] if x.weak_type]
    assert not weak, f"weakly typed leaves would recompile the chunk: {weak}"
    before = jax.tree.map(lambda x: (x.shape, x.dtype), state)
    state, _ = fns.chunk(state, reward_params)
    assert jax.tree.map(lambda x: (x.shape, x.dtype), state) == before
    state, _ = fns.chunk(state, reward_params)
    assert fns.chunk._cache_size() == 1


@pytest.mark.jit
def test_kill_and_resume_equals_uninterrupted_run_bit_for_bit(tmp_path, tiny_fns):
    fns, reward_params = tiny_fns
    learner = fns.learner(reward_params)
    units = fns.units_per_chunk
    kw = dict(total_units=4 * units, config={"task": "point_mass"}, checkpoint_every=2, progress=False, seed=5)
    full = loop.run(learner, run_dir=tmp_path / "full", **kw)

    cut = tmp_path / "cut"
    with pytest.raises(_Killed):
        loop.run(dataclasses.replace(learner, should_stop=_kill_at(3)), run_dir=cut, **kw)
    assert len(loop.read_metrics(cut)) == 3  # chunk 3 was logged ...
    assert Checkpointer(cut / "checkpoints").steps() == [2 * units]  # ... but not checkpointed
    # same seed, same config: the same metrics bit for bit
    assert _strip(loop.read_metrics(cut)) == _strip(loop.read_metrics(tmp_path / "full"))[:3]

    resumed = loop.run(learner, run_dir=cut, resume=True, **kw)
    assert resumed.units == full.units == 4 * units
    assert _strip(loop.read_metrics(cut)) == _strip(loop.read_metrics(tmp_path / "full"))
    for a, b in zip(jax.tree.leaves(resumed.state), jax.tree.leaves(full.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # params, optimiser, env states, keys
    assert fns.chunk._cache_size() == 1  # the restored state did not recompile the chunk


def test_progress_line_eta_never_negative():
    # The last chunk may overshoot the total (1.0048M of 1M): the ETA is then zero, not negative.
    line = records.progress_line("a2c", "env_steps", {"units": 1_004_800}, 1_000_000, 4720.0, None)
    assert "ETA 0m00s" in line and "(100.5%)" in line
    assert "ETA 3m31s" in records.progress_line("a2c", "env_steps", {"units": 0}, 1_000_000, 4720.0, None)
    assert "ETA ?" in records.progress_line("a2c", "env_steps", {"units": 0}, 10, None, None)


def test_a_run_directory_in_use_by_another_process_is_refused_before_anything_is_written(tmp_path):
    import subprocess
    import sys

    from sgd_jax.core.errors import InputError
    from sgd_jax.core.locks import exclusive

    run_dir = tmp_path / "run"
    holder = subprocess.Popen(  # another process holds the run directory until told to stop
        [sys.executable, "-c", "import sys; from sgd_jax.core.locks import exclusive\n"
         f"with exclusive('run', {str(run_dir.absolute())!r}, wait=False, what='x'):\n"
         "    print('held', flush=True); sys.stdin.readline()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(InputError, match=r"in use by another process") as err:
            loop.run(_counter_learner(), run_dir=run_dir, total_units=20, config={}, progress=False)
        assert str(run_dir) in str(err.value) and not run_dir.exists()  # named, nothing written
    finally:
        holder.communicate("\n", timeout=60)
    loop.run(_counter_learner(), run_dir=run_dir, total_units=20, config={}, progress=False)  # released: it runs
    assert len(records.read_metrics(run_dir)) == 2
    with exclusive("run", run_dir, wait=False, what="x"):  # the lock is per purpose: a stage lock is another one
        with exclusive("stage", run_dir, wait=False, what="x"):
            pass
