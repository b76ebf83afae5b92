"""Exported expert policies (params + obs stats): export, load, rollout from them, bad files; the time limit."""

import json
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

from sgd_jax import data, loop, train
from sgd_jax.cli import experts as experts_cli
from sgd_jax.cli import train as train_cli
from sgd_jax.experts import rl
from sgd_jax.train import policy as policy_format


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A tiny point_mass dense run stopped by its time limit after one chunk, then resumed to the end."""
    run = tmp_path_factory.mktemp("expert") / "run"
    argv = ["train", "--task", "point_mass", "--preset", "tiny", "--run-dir", str(run)]
    jax.config.update("jax_disable_jit", False)
    try:
        assert experts_cli.main(argv + ["--time-limit", "1e-9"]) == 0
        first = loop.read_metrics(run)
        assert experts_cli.main(argv + ["--resume"]) == 0
    finally:
        jax.config.update("jax_disable_jit", True)
    return run, first


@pytest.mark.jit
def test_time_limit_stops_with_a_checkpoint_and_resume_matches_an_uninterrupted_run(tiny_run, tmp_path):
    run, first = tiny_run
    assert len(first) == 1 and first[0]["stopped_by_time_limit"] is True
    resumed = loop.read_metrics(run)
    assert [line["units"] for line in resumed] == [200, 400, 600, 800]
    straight = tmp_path / "straight"
    assert (
        train_cli.main(
            ["--task", "point_mass", "--method", "dense", "--preset", "tiny", "--run-dir", str(straight), "--quiet"]
        )
        == 0
    )
    assert loop.read_metrics(straight)[-1]["loss/total"] == resumed[-1]["loss/total"]
    assert json.loads((run / "config.json").read_text())["runtime"]["devices"] == 1
    with pytest.raises(ValueError, match="time_limit"):
        train.make_config("point_mass", "dense", "tiny", train={"time_limit": -1.0})


@pytest.mark.jit
def test_export_load_rollout_round_trip(tiny_run, tmp_path, capsys):
    run, _ = tiny_run
    out = tmp_path / "policies" / "pm"
    assert experts_cli.main(["export", "--run-dir", str(run), "--out", str(out), "--eval-episodes", "4"]) == 0
    exported = json.loads(capsys.readouterr().out)
    assert exported["step"] == 800 and exported["eval"]["episodes"] == 4
    assert (out.parent / "pm.msgpack").stat().st_size < 100_000 and (out.parent / "pm.json").is_file()

    policy = policy_format.load_policy(out.parent / "pm.msgpack")
    from_run = train.evaluate.policy_from_run(run)
    for a, b in zip(
        jax.tree.leaves((policy.params, policy.obs_stats)),
        jax.tree.leaves((from_run.params, from_run.obs_stats)),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert policy.cfg == from_run.cfg and policy.meta["env_steps"] == 800

    key = jax.random.PRNGKey(3)
    a = rl.rollout_policy(policy, 3, key, batch_size=2)
    b = rl.rollout_set(run, 3, key, batch_size=2, out=tmp_path / "from_run")
    np.testing.assert_array_equal(a.fields["obs"], b.fields["obs"])
    assert a.generator["success_rate"] == float(np.mean(a.success)) and a.generator["mean_length"] > 0
    only = rl.rollout_policy(policy, 3, key, deterministic=False, batch_size=2, successful_only=True)
    assert only.num_trajectories == 3 and all(only.success) and only.generator["episodes_attempted"] >= 4
    assert 0.0 < only.generator["policy_success_rate"] <= 1.0
    with pytest.raises(ValueError, match="successful ones not reached"):
        rl.rollout_policy(policy, 3, key, batch_size=2, successful_only=True, max_attempts=0)

    sets = tmp_path / "set"
    argv = ["rollout", "--policy", str(out.parent / "pm.msgpack"), "--episodes", "2", "--out", str(sets)]
    assert experts_cli.main(argv) == 0
    assert json.loads(capsys.readouterr().out)["num_trajectories"] == 2
    assert experts_cli.main(argv) == 2  # exists: refused, nothing replaced
    assert "already exists" in capsys.readouterr().err
    with pytest.raises(FileExistsError):
        policy_format.save_policy(policy, out)


@pytest.mark.jit
def test_export_several_checkpoints_in_one_call(tiny_run, tmp_path, capsys):
    run, _ = tiny_run
    out = tmp_path / "cands" / "pm"
    argv = ["export", "--run-dir", str(run), "--out", str(out), "--eval-episodes", "4"]
    assert experts_cli.main(argv + ["--checkpoint", "800", "400"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [item["step"] for item in listed] == [400, 800]
    assert sorted(p.name for p in out.parent.iterdir()) == [
        "pm_step400.json",
        "pm_step400.msgpack",
        "pm_step800.json",
        "pm_step800.msgpack",
    ]
    # The same parameters as the one-checkpoint path; the evaluation equals a separate export's.
    early = policy_format.load_policy(out.parent / "pm_step400.msgpack")
    from_run = train.evaluate.policy_from_run(run, 400)
    for a, b in zip(jax.tree.leaves(early.params), jax.tree.leaves(from_run.params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert experts_cli.main(argv[:-2] + ["--eval-episodes", "4", "--checkpoint", "400"]) == 0
    assert json.loads(capsys.readouterr().out)["eval"] == early.meta["eval"]
    # "all", with one target already there: refused before anything is written.
    assert experts_cli.main(argv + ["--checkpoint", "all"]) == 2
    assert "pm_step400.msgpack: a policy exists" in capsys.readouterr().err
    assert not (out.parent / "pm_step600.json").exists()
    assert experts_cli.main(argv + ["--checkpoint", "nope"]) == 2
    assert "checkpoint must be a step" in capsys.readouterr().err


def test_bad_policy_files_fail_clearly(tmp_path, capsys):
    with pytest.raises(ValueError, match="no committed expert policy 'nope'"):
        policy_format.load_policy("nope")
    with pytest.raises(ValueError, match="no such policy file"):
        policy_format.load_policy(tmp_path / "missing.msgpack")
    blob = tmp_path / "bad.msgpack"
    blob.write_bytes(b"not msgpack at all")
    with pytest.raises(ValueError, match=r"bad.json: no such file \(expected an exported policy's config\)"):
        policy_format.load_policy(blob)
    (tmp_path / "bad.json").write_text("{broken")
    with pytest.raises(ValueError, match=r"bad.json: not a valid exported policy's config \(JSON error at line 1"):
        policy_format.load_policy(blob)
    cfg = train.make_config("point_mass", "dense", "tiny")
    (tmp_path / "bad.json").write_text(json.dumps({"config": cfg.to_dict(), "meta": {}}))
    with pytest.raises(ValueError, match=r"bad.msgpack: not a valid exported policy \(msgpack"):
        policy_format.load_policy(blob)
    assert experts_cli.main(["rollout", "--policy", str(blob), "--episodes", "1", "--out", str(tmp_path / "s")]) == 2
    assert "bad.msgpack: not a valid exported policy" in capsys.readouterr().err and not (tmp_path / "s").exists()
    with pytest.raises(ValueError, match="unknown set"):
        rl.regenerate_sets(tmp_path / "sets", ["nope"])


def test_committed_policies_load_and_describe_themselves():
    committed = sorted(policy_format.PARAMS_DIR.glob("*.msgpack"))
    assert committed, "no committed expert policy"
    for blob in committed:
        policy = policy_format.load_policy(blob.stem)
        assert policy.cfg.method == "dense" and policy.meta["env_steps"] > 0
        # how long it trained is meta["env_steps"]; no stale run-length setting beside it
        written = json.loads(blob.with_suffix(".json").read_text())["config"]
        assert not set(train.RUN_LENGTH_FIELDS) & set(written)
        for key in ("eval", "eval_sampled"):
            assert 0.0 <= policy.meta[key]["success_rate"] <= 1.0 and policy.meta[key]["episodes"] > 0
    names = {blob.stem for blob in committed}
    assert {policy for policy, _, _ in rl.PAPER_SETS.values()} <= names, "every paper set has its committed policy"


def test_sets_refuse_before_writing_anything(tmp_path, monkeypatch):
    """A missing policy or an existing set is refused before any set is rolled out, so nothing is half-written."""
    only = tmp_path / "params"
    only.mkdir()
    for suffix in (".msgpack", ".json"):
        shutil.copy(policy_format.PARAMS_DIR / f"ant_target{suffix}", only / f"ant_target{suffix}")
    monkeypatch.setattr(policy_format, "PARAMS_DIR", only)
    out = tmp_path / "sets"
    with pytest.raises(ValueError, match="no committed expert policy 'ant_maze_early'; committed: ant_target"):
        rl.regenerate_sets(out, ["ant_target", "ant_maze_suboptimal"])
    assert not out.exists()
    (out / "ant_target").mkdir(parents=True)
    (out / "ant_target" / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="ant_target: already exists"):
        rl.regenerate_sets(out, ["ant_target"])
    assert (out / "ant_target" / "keep.txt").read_text() == "mine"


def test_policy_template_is_one_seed_of_the_training_state():
    """Loading a policy checks it against `policy_template()`, traced without the env: it must match the state's."""
    fns, _ = train.build(train.make_config("point_mass", "dense", "tiny", train={"seeds": 2}))
    state = jax.eval_shape(fns.init, jax.random.PRNGKey(0))
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), (state.params, state.obs_stats))
    template = fns.policy_template()
    assert jax.tree.structure(template) == jax.tree.structure(one)
    assert jax.tree.leaves(template) == jax.tree.leaves(one)


def test_each_paper_set_is_drawn_as_its_entry_says(tmp_path, monkeypatch):
    """`PAPER_SETS`: the optimal ball_maze set (`ball_maze_rl`) is the fast expert under its mode, the others sample
    their policies' actions; every set keeps only successful episodes and gets its own key."""
    assert rl.PAPER_SETS["ball_maze_rl"] == ("ball_maze_fast", 400, True)
    assert not any(mode for name, (_, _, mode) in rl.PAPER_SETS.items() if name != "ball_maze_rl")
    calls = []

    def fake_rollout(policy, episodes, key, *, deterministic, successful_only, batch_size, out, overwrite):
        calls.append((Path(out).name, policy.cfg.task, episodes, deterministic, successful_only, np.asarray(key)))
        traj = {"obs": np.zeros((3, 6), np.float32), "action": np.zeros((3,), np.int32)}
        return data.TrajectorySet.from_list([traj], task=policy.cfg.task, success=[True])

    monkeypatch.setattr(rl, "rollout_policy", fake_rollout)
    rl.regenerate_sets(tmp_path, ["ball_maze_rl", "ball_maze_rl_slow"], episodes=2)
    assert [c[:5] for c in calls] == [
        ("ball_maze_rl", "ball_maze", 2, True, True),
        ("ball_maze_rl_slow", "ball_maze", 2, False, True),
    ]
    assert not np.array_equal(calls[0][5], calls[1][5])


def test_a_set_recorded_before_its_entry_changed_is_refused(tmp_path):
    """`check_paper_set`: a `ball_maze_rl` drawn the old way (the first expert, sampled) is refused with the command
    that records the new one, by the figure runners' set check too, unless `--set` named it; the new one passes."""
    from sgd_jax.pipeline import figures

    fast = policy_format.load_policy("ball_maze_fast").meta["env_steps"]
    slow = policy_format.load_policy("ball_maze").meta["env_steps"]
    traj = {"obs": np.zeros((3, 6), np.float32), "action": np.zeros((3,), np.int32)}
    for name, env_steps, deterministic in [("ball_maze_rl", slow, False), ("ball_maze_rl_slow", slow, False)]:
        gen = {"kind": "a2c", "env_steps": env_steps, "deterministic": deterministic}
        data.save(
            data.TrajectorySet.from_list([traj], task="ball_maze", success=[True], generator=gen), tmp_path / name
        )
    with pytest.raises(ValueError, match=r"ball_maze_rl: not the set `ball_maze_rl` is now \('ball_maze_fast'.*"
                       r"--names ball_maze_rl --overwrite"):  # fmt: skip
        rl.check_paper_set(tmp_path / "ball_maze_rl", "ball_maze_rl")
    rl.check_paper_set(tmp_path / "ball_maze_rl_slow", "ball_maze_rl_slow")  # drawn as its entry says
    dirs = {"ball_maze": tmp_path / "ball_maze_rl"}
    with pytest.raises(SystemExit, match="error: ball_maze's trajectory set .*ball_maze_rl: not the set"):
        figures.check_sets(dirs, ["ball_maze"], {"ball_maze": "ball_maze_rl"})
    figures.check_sets(dirs, ["ball_maze"], {})  # given by --set: the user's choice
    gen = {"kind": "a2c", "env_steps": fast, "deterministic": True}
    data.save(data.TrajectorySet.from_list([traj], task="ball_maze", success=[True], generator=gen),
              tmp_path / "ball_maze_rl", overwrite=True)  # fmt: skip
    figures.check_sets(dirs, ["ball_maze"], {"ball_maze": "ball_maze_rl"})


def test_a_malformed_paper_set_is_named_not_a_traceback(tmp_path):
    (tmp_path / "ball_maze_rl").mkdir()
    (tmp_path / "ball_maze_rl" / "meta.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"meta.json: not a valid trajectory set's metadata \(JSON error at line 1"):
        rl.check_paper_set(tmp_path / "ball_maze_rl", "ball_maze_rl")
