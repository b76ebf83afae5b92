"""python -m sgd_jax.learn: the one command end to end (tiny, point_mass), reruns, bad input refused before writing."""

import json
import sys
from pathlib import Path

import pytest

from sgd_jax.cli import learn as learn_cli

sys.path.insert(0, str(Path(__file__).parent))
from test_bc import scripted_set  # noqa: E402

TINY = ["--task", "point_mass", "--n-goals", "3", "--preset", "tiny", "--budget", "400", "--seeds", "2",
        "--eval-episodes", "2", "--quiet"]  # fmt: skip


@pytest.mark.jit(optimized=False)
def test_learn_end_to_end_then_a_rerun_trains_nothing(tmp_path, capsys, monkeypatch):
    set_dir = scripted_set(tmp_path / "set", discrete=False, episodes=24)
    run = tmp_path / "run"
    argv = [*TINY, "--trajectories", str(set_dir), "--run-dir", str(run), "--compare", "a2c"]
    assert learn_cli.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["stages"]) == {"subgoals", "bc"} and out["complete"]
    assert 0.0 <= out["bc"]["sampled"]["success_rate"] <= 1.0  # BC's sampled actions, as RL starts from them
    assert set(out["methods"]) == {"subgoal_svdd", "a2c"}
    for entry in out["methods"].values():
        assert entry["ran"] and entry["units"] == 800 and len(entry["eval"]["per_seed"]) == 2
        assert 0.0 <= entry["eval"]["success_rate"] <= 1.0
        assert len(entry["eval"]["sampled"]["per_seed"]) == 2  # the sampled policy's evaluation beside the mode's
    model = json.loads((Path(out["stages"]["subgoals"]["path"]) / "model.json").read_text())
    assert model.get("delta") is not None  # subgoal_svdd's stage fits u_psi
    assert json.loads((run / "summary.json").read_text())["methods"].keys() == out["methods"].keys()

    assert learn_cli.main(argv) == 2  # an existing run without --resume
    assert "--resume" in capsys.readouterr().err
    for method in out["methods"]:  # the final evaluation is kept with its run
        kept = json.loads((run / f"rl-{method}" / "final_eval.json").read_text())
        assert kept["episodes"] == 2 and kept["eval"] == out["methods"][method]["eval"]
    from sgd_jax.train import evaluate

    with monkeypatch.context() as m:
        m.setattr(evaluate, "evaluate_state", lambda *a, **k: pytest.fail("a complete run was evaluated again"))
        assert learn_cli.main([*argv, "--resume"]) == 0  # complete: every stage reused, no RL step, no evaluation
    again = json.loads(capsys.readouterr().out)
    assert not any(entry["ran"] for entry in again["methods"].values())
    assert again["methods"]["a2c"]["eval"] == out["methods"]["a2c"]["eval"]
    other = [*argv, "--resume", "--n-goals", "2"]
    assert learn_cli.main(other) == 2 and "n_goals=3 vs 2" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--n-goals", "500"], "fewer than n_goals = 500"),
        (["--method", "nope"], "unknown method"),
        (["--budget", "0"], "budget must be >= 1"),
        (["--task", "ball_maze"], "not 'ball_maze'"),
        (["--a2c.unroll-length", "0"], "a2c.unroll_length must be positive"),
        ([], "the set has 4 trajectories, fewer than batch_size = 8"),
    ],
)
def test_bad_input_is_refused_before_anything_is_written(tmp_path, capsys, extra, message):
    set_dir = scripted_set(tmp_path / "set", discrete=False, episodes=4)
    run = tmp_path / "run"
    assert learn_cli.main([*TINY, "--trajectories", str(set_dir), "--run-dir", str(run), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not run.exists()


def test_a_set_without_a_step_in_a_split_or_a_nan_time_limit_writes_nothing(tmp_path, capsys):
    """BC's and V_hat's held-out splits are checked before the run directory is written (here: one-row
    trajectories whose row is the final state, so no (state, action) step); --time-limit nan is a usage error."""
    from test_bc import _set

    from sgd_jax import data

    set_dir = data.save(_set([0] * 4, [True] * 4, final_row=True), tmp_path / "set")
    run = tmp_path / "run"
    base = ["--task", "point_mass", "--preset", "tiny", "--n-goals", "1", "--trajectories", str(set_dir)]
    for method in ("a2c", "value_reward"):  # value_reward adds the V_hat stage: refused by the first check alike
        assert learn_cli.main([*base, "--method", method, "--run-dir", str(run)]) == 2
        err = capsys.readouterr().err
        assert "behaviour cloning needs a (state, action) step in both splits" in err and len(err.splitlines()) == 1
        assert not run.exists()
    try:
        status = learn_cli.main([*TINY, "--trajectories", str(set_dir), "--run-dir", str(run), "--time-limit", "nan"])
    except SystemExit as exc:
        status = exc.code
    assert status == 2 and "expected a finite number" in capsys.readouterr().err and not run.exists()


def test_a2c_fields_reach_every_rl_run_and_the_normaliser_stays_bc_s(tmp_path):
    from sgd_jax.core.errors import InputError
    from sgd_jax.pipeline import curves
    from sgd_jax.pipeline.learn import LearnConfig, _check_run_dir

    cfg = curves.rl_config("point_mass", "a2c", "tiny", env={}, bc="bc", model=None, seeds=2, total_steps=800,
                           a2c={"unroll_length": 20, "gae_lambda": 1.0})  # fmt: skip
    assert (cfg.a2c.unroll_length, cfg.a2c.gae_lambda, cfg.a2c.num_envs) == (20, 1.0, 8)  # the rest: the preset's
    with pytest.raises(InputError, match="a2c.obs_clip is shared with the BC stage"):
        LearnConfig(task="point_mass", trajectories="x", n_goals=2, a2c={"obs_clip": 5.0}).validate()
    # a run recorded before LearnConfig had `a2c` resumes with no A2C fields, and refuses others
    run = tmp_path / "run"
    run.mkdir()
    old = {"task": "point_mass", "trajectories": "x", "n_goals": 2, "method": "subgoal_svdd", "compare": [],
           "preset": "default", "subgoal_preset": None, "budget": None, "seeds": 1, "env": {}, "eval_episodes": 64,
           "time_limit": 0.0}  # fmt: skip
    (run / "learn.json").write_text(json.dumps(old))
    _check_run_dir(run, LearnConfig(task="point_mass", trajectories="x", n_goals=2), resume=True)
    (run / "learn.json").write_text(json.dumps(old))
    with pytest.raises(InputError, match=r"a2c=\{\} vs \{'unroll_length': 20\}"):
        _check_run_dir(run, LearnConfig(task="point_mass", trajectories="x", n_goals=2, a2c={"unroll_length": 20}),
                       resume=True)  # fmt: skip


def test_task_defaults_sit_between_the_preset_and_the_callers_fields(tmp_path):
    from sgd_jax.core.errors import InputError
    from sgd_jax.pipeline import curves
    from sgd_jax.pipeline.learn import TASK_A2C, LearnConfig, _check_run_dir, _rl_config
    from sgd_jax.pipeline.stages import StageResult

    measured = TASK_A2C[("ball_maze", "default", "state")]
    cfg = LearnConfig(task="ball_maze", trajectories="x", n_goals=4)
    assert cfg.rl_a2c == measured and cfg.a2c == {}
    assert LearnConfig(task="ball_maze", trajectories="x", n_goals=4, preset="paper").rl_a2c == {}  # not measured
    assert LearnConfig(task="ball_maze", trajectories="x", n_goals=4, task_defaults=False).rl_a2c == {}
    pixels = LearnConfig(task="ball_maze", trajectories="x", n_goals=4, env={"obs_type": "pixels"})
    assert pixels.rl_a2c == {}  # measured on states only
    assert LearnConfig(task="ball_maze", trajectories="x", n_goals=4, env={"obs_type": "state"}).rl_a2c == measured
    mine = LearnConfig(task="ball_maze", trajectories="x", n_goals=4, a2c={"gae_lambda": 0.9, "learning_rate": 5e-4})
    assert mine.rl_a2c == {**measured, "gae_lambda": 0.9, "learning_rate": 5e-4}  # the caller's fields win
    stage = StageResult(path=tmp_path / "bc", record={}, built=False)
    run_cfg = _rl_config(mine, "a2c", {"bc": stage})
    preset = curves.rl_config("ball_maze", "a2c", "default", env={}, bc="bc", model=None, seeds=1, total_steps=1)
    assert measured["unroll_length"] == 20 and measured["gae_lambda"] == 1.0
    assert (run_cfg.a2c.unroll_length, run_cfg.a2c.gae_lambda, run_cfg.a2c.learning_rate) == (20, 0.9, 5e-4)
    assert run_cfg.a2c.num_envs == preset.a2c.num_envs and run_cfg.a2c.entropy_coef == preset.a2c.entropy_coef
    # the record holds what RL trains with; a ball_maze run recorded before the task defaults refuses them, by name
    run = tmp_path / "run"
    _check_run_dir(run, cfg, resume=False)
    assert json.loads((run / "learn.json").read_text())["rl_a2c"] == measured
    _check_run_dir(run, cfg, resume=True)
    old = json.loads((run / "learn.json").read_text())
    del old["rl_a2c"], old["task_defaults"]
    (run / "learn.json").write_text(json.dumps(old))
    with pytest.raises(InputError, match=r"rl_a2c=\{\} vs \{'unroll_length': 20.*resume with --no-task-defaults"):
        _check_run_dir(run, cfg, resume=True)
    _check_run_dir(run, LearnConfig(task="ball_maze", trajectories="x", n_goals=4, task_defaults=False), resume=True)
    # the same fields asked for another way train the same: resumed (the record compares rl_a2c, not how)
    explicit = LearnConfig(task="ball_maze", trajectories="x", n_goals=4, task_defaults=False, a2c=dict(measured))
    _check_run_dir(tmp_path / "run2", cfg, resume=False)
    _check_run_dir(tmp_path / "run2", explicit, resume=True)
    with pytest.raises(InputError, match=r"rl_a2c="):  # and a changed field is refused
        _check_run_dir(tmp_path / "run2", LearnConfig(task="ball_maze", trajectories="x", n_goals=4,
                                                     a2c={"learning_rate": 3e-4}), resume=True)  # fmt: skip


def test_the_committed_demonstrations_are_a_valid_solved_ball_maze_set():
    """`experiments/data/ball_maze_mpc48` (the README's learn example): 48 MPC episodes on ball_maze states, each
    ending at the goal, accepted by learn's own checks against today's task; its fingerprint pins its contents."""
    import numpy as np

    from sgd_jax import data
    from sgd_jax.pipeline.learn import LearnConfig, _check_set

    path = Path(__file__).resolve().parents[1] / "experiments" / "data" / "ball_maze_mpc48"
    tset = data.load(path)
    assert tset.task == "ball_maze" and len(tset.lengths) == 48 and tuple(tset.fields["obs"].shape[1:]) == (6,)
    ends = np.cumsum(tset.lengths) - 1
    assert np.all(tset.fields["reward"][ends] == 1.0) and tset.fields["reward"].sum() == 48  # every one solved
    _check_set(LearnConfig(task="ball_maze", trajectories=str(path), n_goals=4), tset)
    assert data.fingerprint(tset) == "8c073600fc495df9b2121522b5dd7f69ab222e91a27fc363dddf76058ebcdc81"


def test_the_no_task_defaults_flag_reaches_the_config(monkeypatch, capsys):
    seen = []

    def fake_learn(cfg, run_dir, resume, progress):
        seen.append(cfg)
        return {"bc": {"success_rate": 0.0}, "methods": {}}

    monkeypatch.setattr(learn_cli, "learn", fake_learn)
    base = ["--task", "ball_maze", "--trajectories", "x", "--n-goals", "4", "--run-dir", "r", "--quiet"]
    assert learn_cli.main(base) == 0 and learn_cli.main([*base, "--no-task-defaults"]) == 0
    assert learn_cli.main([*base, "--a2c.learning-rate", "5e-4"]) == 0
    capsys.readouterr()
    assert seen[0].task_defaults and seen[0].rl_a2c["unroll_length"] == 20
    assert not seen[1].task_defaults and seen[1].rl_a2c == {}
    assert seen[2].a2c == {"learning_rate": 5e-4} and seen[2].rl_a2c["learning_rate"] == 5e-4


@pytest.mark.jit(optimized=False)
def test_frame_stack_reaches_bc_and_every_rl_run(tmp_path, capsys):
    """`--frame-stack 2`: BC clones stacks of the set's states, the RL runs step the stacked env from that policy,
    and the sub-goal reward (trained on single states) reads the newest frame of the stack."""
    set_dir = scripted_set(tmp_path / "set", discrete=False, episodes=24)
    run = tmp_path / "run"
    argv = [*TINY, "--seeds", "1", "--trajectories", str(set_dir), "--run-dir", str(run), "--compare", "a2c",
            "--frame-stack", "2"]  # fmt: skip
    assert learn_cli.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["complete"]
    bc_dir = Path(out["stages"]["bc"]["path"])
    assert json.loads((bc_dir / "stage.json").read_text())["settings"]["train"] == {"frame_stack": 2}
    assert json.loads((bc_dir / "config.json").read_text())["pretrain"]["policy"]["frame_stack"] == 2
    for method in ("subgoal_svdd", "a2c"):
        cfg = json.loads((run / f"rl-{method}" / "config.json").read_text())["train"]
        assert cfg["frame_stack"] == 2 and cfg["init_policy"] == str(bc_dir)
    # a rerun with another stack is another config, refused before anything is written
    assert learn_cli.main([*argv[:-1], "3", "--resume"]) == 2
    assert "frame_stack=2 vs 3" in capsys.readouterr().err


def test_the_sub_goal_stage_sees_what_the_presets_env_shows():
    """ball_maze at the paper preset is a pixel env even without `--env.obs_type`: its sub-goal model learns from the
    frames (the same stage as with the flag), so the reward never meets a state model on a pixel env."""
    from sgd_jax.pipeline.learn import LearnConfig

    implicit = LearnConfig("ball_maze", "set", 4, preset="paper")
    explicit = LearnConfig("ball_maze", "set", 4, preset="paper", env={"obs_type": "pixels"})
    assert implicit.obs_type == "pixels" and implicit.stage_settings()["subgoals"]["obs"] == "pixels"
    assert implicit.stage_settings()["subgoals"] == explicit.stage_settings()["subgoals"]
    on_states = LearnConfig("ball_maze", "set", 4, preset="paper", env={"obs_type": "state"})
    assert on_states.obs_type == "state" and "obs" not in on_states.stage_settings()["subgoals"]
    assert "obs" not in LearnConfig("ball_maze", "set", 4).stage_settings()["subgoals"]  # the default preset: states
