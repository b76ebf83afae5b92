"""The pipeline: stages (computed once per set and settings, resumed, reused), curves, fig_baselines end to end."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from sgd_jax import data
from sgd_jax.pipeline import curves, stages

sys.path.insert(0, str(Path(__file__).parent))
from experiment_scripts import load_experiment  # noqa: E402
from test_bc import scripted_set  # noqa: E402


def _fake(calls):
    def build(tset, path, run, settings, resume, progress):
        calls.append((run.name, resume))
        run.mkdir(parents=True, exist_ok=True)
        (run / "config.json").write_text("{}")
        if settings.get("fail"):
            raise RuntimeError("stopped")
        return {"n": tset.num_trajectories}

    return build


def test_a_subgoal_stage_key_leaves_out_what_gives_the_same_model():
    """`space_to_depth` (the conv program, not the model) is not in the resolved configs a stage key covers: the
    stages built before it existed keep their keys."""
    resolved = stages._resolved("subgoals", {"preset": "tiny", "n_goals": 4})
    assert "space_to_depth" not in resolved["subgoals"] and "space_to_depth" not in resolved["svdd"]
    assert resolved["subgoals"]["n_goals"] == 4 and "conv_fc" in resolved["subgoals"]


def test_an_ant_stage_key_covers_the_ant_model():
    """A task field whose default changed (`CHANGED_TASK_DEFAULTS`: the Ant's `fuse_static`) is resolved into the
    stage's env, so an Ant stage built in the model with the hips separate (its recorded evaluations in that
    model) is not reused under the fused default; tasks without the field keep their keys."""
    assert stages._resolved("bc", {"task": "ant_target", "preset": "tiny"})["env"] == {"fuse_static": True}
    separate = {"task": "ant_target", "preset": "tiny", "env": {"fuse_static": False}}
    assert stages._resolved("bc", separate)["env"] == {"fuse_static": False}
    assert stages._resolved("bc", {"task": "ball_maze", "preset": "tiny"})["env"] == {}


def test_stage_key_is_canonical_and_names_set_and_settings():
    a = stages.stage_key("bc", {"task": "t", "env": {"b": 1, "a": (1, 2)}}, "f1")
    assert a == stages.stage_key("bc", {"env": {"a": [1, 2], "b": 1}, "task": "t"}, "f1")  # key order, tuples
    assert len({a, stages.stage_key("bc", {"task": "u"}, "f1"), stages.stage_key("bc", {"task": "t"}, "f2"),
                stages.stage_key("value", {"task": "t", "env": {"b": 1, "a": (1, 2)}}, "f1")}) == 4  # fmt: skip


def test_ensure_builds_once_resumes_a_stopped_stage_and_reuses(tmp_path, monkeypatch):
    set_dir = scripted_set(tmp_path / "set", discrete=True, episodes=4)
    calls = []
    monkeypatch.setitem(stages.KINDS, "bc", _fake(calls))
    with pytest.raises(RuntimeError):
        stages.ensure(tmp_path / "st", "bc", set_dir, {"task": "point_mass", "fail": True}, progress=False)
    stopped = stages.ensure  # a stopped stage (config.json, no stage.json) resumes under the same settings
    with pytest.raises(RuntimeError):
        stopped(tmp_path / "st", "bc", set_dir, {"task": "point_mass", "fail": True}, progress=False)
    assert [r for _, r in calls] == [False, True]
    first = stages.ensure(tmp_path / "st", "bc", set_dir, {"task": "point_mass"}, progress=False)
    again = stages.ensure(tmp_path / "st", "bc", set_dir, {"task": "point_mass"}, progress=False)
    assert first.built and not again.built and again.summary == {"n": 4} and len(calls) == 3
    record = json.loads((first.path / stages.STAGE_FILE).read_text())
    assert record["trajectories"]["fingerprint"] == data.fingerprint(data.load(set_dir))
    assert record["settings"] == {"task": "point_mass"} and first.path.name == f"bc-{record['key']}"
    other = scripted_set(tmp_path / "set2", discrete=True, episodes=5)  # another set: another stage
    assert stages.ensure(tmp_path / "st", "bc", other, {"task": "point_mass"}, progress=False).path != first.path
    with pytest.raises(ValueError, match="unknown stage kind"):
        stages.ensure(tmp_path / "st", "nope", set_dir, {})


def test_read_curve_against_numpy(tmp_path):
    lines = [
        {"units": 600, "wall_time": 1.0, "loss": 0.1},  # no evaluation: not a point
        {"units": 1200, "wall_time": 2.0, "eval/per_seed": {"success_rate": [0.0, 0.5, 1.0],
         "discounted_return": [0.0, 0.2, 0.4], "episode_length": [50.0, 30.0, 10.0]}},
        {"units": 2400, "wall_time": 4.5, "eval/per_seed": {"success_rate": [1.0, 0.5, 1.0],
         "discounted_return": [0.5, 0.3, 0.4], "episode_length": [9.0, 30.0, 8.0]},
         "episodes": 4, "success_rate": 0.25, "recent/episodes": 9, "recent/success_rate": 0.75},
    ]  # fmt: skip
    lines[1].update({"episodes": 0, "success_rate": None, "recent/episodes": 5, "recent/success_rate": 1.0})
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    curve = curves.read_curve(tmp_path, seeds=3)
    assert curve["env_steps"] == [400, 800] and curve["wall_time"] == [2.0, 4.5]
    # the evaluated chunk's own finished training episodes, not the (stale) recent-episodes window
    assert curve["train_success_rate"] == [None, 0.25] and curve["train_episodes"] == [0, 4]
    per = np.array([lines[1]["eval/per_seed"]["success_rate"], lines[2]["eval/per_seed"]["success_rate"]])
    np.testing.assert_allclose(curve["success_rate"]["mean"], per.mean(axis=1))
    np.testing.assert_allclose(curve["success_rate"]["std"], per.std(axis=1))
    assert curves.first_reaching(curve, 0.5) == {"env_steps": 400, "wall_time": 2.0}
    assert curves.first_reaching(curve, 0.9) is None
    assert curves.is_complete(tmp_path, 2400) and not curves.is_complete(tmp_path, 2401)


def test_expert_line_by_hand(tmp_path):
    set_dir = scripted_set(tmp_path / "set", discrete=True, episodes=6)
    tset = data.load(set_dir)
    line = curves.expert_line(tset, 0.9)
    steps = np.asarray(tset.lengths)
    assert line["success_rate"] == 1.0  # the scripted generator's
    assert np.isclose(line["discounted_return"], np.mean(0.9 ** (steps - 1.0)))


@pytest.mark.jit(optimized=False)
def test_fig_baselines_tiny_point_mass_then_resumes_nothing(tmp_path, capsys):
    set_dir = scripted_set(tmp_path / "set", discrete=False, episodes=24)
    fig = load_experiment("fig_baselines")
    argv = ["--out", str(tmp_path / "out"), "--tasks", "point_mass", "--set", f"point_mass={set_dir}", "--preset",
            "tiny", "--subgoal-preset", "tiny", "--budget", "point_mass=800", "--seeds", "2", "--eval-every", "1",
            "--eval-episodes", "2"]  # fmt: skip
    assert fig.main(argv) == 0
    result = json.loads((tmp_path / "out" / "fig_baselines.json").read_text())
    res = result["tasks"]["point_mass"]
    assert set(res["methods"]) == {"subgoal", "value_reward", "aggrevated", "a2c"}
    for entry in res["methods"].values():
        assert entry["status"] == "complete" and entry["curve"]["env_steps"] == [200, 400, 600, 800]  # 5 x 5 x 8
        assert len(entry["curve"]["success_rate"]["per_seed"][0]) == 2
    assert (tmp_path / "out" / "fig_baselines.png").is_file() and res["budget_env_steps_per_seed"] == 800
    capsys.readouterr()
    assert fig.main(argv) == 0  # everything is complete: stages reused, no curve trains
    out = capsys.readouterr().out
    assert out.count('"ran": false') == 4 and "reused" in out and "built" not in out
    # the same OUT with other A2C fields: the complete curves are other settings' and are refused, not read as these
    curves_dir = tmp_path / "out" / "curves"
    metrics = {m: (curves_dir / f"point_mass-{m}" / "metrics.jsonl").read_text() for m in res["methods"]}
    with pytest.raises(ValueError, match=r"a2c\.learning_rate.*a curve of other settings"):
        fig.main([*argv, "--a2c", "learning_rate=0.0123"])
    assert metrics == {m: (curves_dir / f"point_mass-{m}" / "metrics.jsonl").read_text() for m in metrics}


def test_a_preset_whose_values_change_makes_another_stage(monkeypatch):
    import dataclasses

    from sgd_jax.subgoals import config as sg_config

    settings = {"preset": "tiny", "n_goals": 3, "svdd": False}
    before = stages.stage_dir("root", "subgoals", settings, "fp")
    assert stages.stage_dir("root", "subgoals", dict(settings), "fp") == before
    changed = dataclasses.replace(sg_config.PRESETS["tiny"], bias=not sg_config.PRESETS["tiny"].bias)
    monkeypatch.setitem(sg_config.PRESETS, "tiny", changed)
    assert stages.stage_dir("root", "subgoals", settings, "fp") != before


def test_read_curve_before_any_evaluation(tmp_path):
    (tmp_path / "metrics.jsonl").write_text(json.dumps({"units": 600, "wall_time": 1.0}) + "\n")
    curve = curves.read_curve(tmp_path, seeds=3)
    assert curve["env_steps"] == [] and curve["success_rate"] == {"mean": [], "std": [], "per_seed": []}
    assert curves.first_reaching(curve) is None


def test_two_processes_wanting_one_stage_build_it_once(tmp_path, monkeypatch):
    """The second caller waits on the first one's lock (threads hold separate locks, as processes do), then reuses
    its stage."""
    import threading
    import time

    set_dir = scripted_set(tmp_path / "set", discrete=True, episodes=4)
    calls, started = [], threading.Event()
    build = _fake(calls)

    def slow(*a):
        started.set()
        time.sleep(0.5)  # long enough for the second caller to find the stage being built
        return build(*a)

    monkeypatch.setitem(stages.KINDS, "bc", slow)
    results = {}

    def want(name):
        results[name] = stages.ensure(tmp_path / "st", "bc", set_dir, {"task": "point_mass"}, progress=False)

    first = threading.Thread(target=want, args=("first",))
    first.start()
    assert started.wait(30)
    want("second")  # starts while the first builds: it must wait, not build again in the same directory
    first.join(30)
    assert len(calls) == 1 and results["first"].built and not results["second"].built
    assert results["second"].path == results["first"].path and results["second"].summary == {"n": 4}


def test_fig_baselines_lists_its_curves_and_writes_nothing(tmp_path, capsys):
    fig = load_experiment("fig_baselines")
    assert fig.main(["--out", str(tmp_path / "out"), "--tasks", "point_mass", "--list-curves"]) == 0
    listed = capsys.readouterr().out.split()
    assert listed == [f"point_mass/{m}" for m in fig.METHODS] and not (tmp_path / "out").exists()
