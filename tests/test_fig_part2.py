"""The figure runners of the paper's fig:subgoals, fig:oncl and fig:expert_comp, end to end at toy scale on
point_mass (the pure-JAX task): their JSON, their resuming (a second call trains nothing) and their errors."""

import json
import sys
from pathlib import Path

import jax
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from experiment_scripts import load_experiment  # noqa: E402
from test_bc import scripted_set  # noqa: E402

TINY = ["--preset", "tiny", "--subgoal-preset", "tiny", "--budget", "point_mass=200", "--seeds", "2",
        "--eval-every", "1", "--eval-episodes", "2", "--tasks", "point_mass"]  # fmt: skip


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("sets")
    with jax.disable_jit(False):
        return scripted_set(root / "a", discrete=False, episodes=24), scripted_set(
            root / "b", discrete=False, episodes=12
        )


def _check_curves(res: dict, names: set[str]) -> None:
    assert set(res["curves"]) == names and res["budget_env_steps_per_seed"] == 200
    for entry in res["curves"].values():
        assert entry["status"] == "complete" and entry["curve"]["env_steps"] == [200]
        assert len(entry["curve"]["success_rate"]["per_seed"]) == 1  # points
        assert all(len(p) == 2 for p in entry["curve"]["success_rate"]["per_seed"])  # seeds
        assert set(entry["final"]) == {"success_rate", "discounted_return", "episode_length"}


@pytest.mark.jit(optimized=False)
def test_the_three_figures_tiny_point_mass_then_resume_nothing(tmp_path, capsys, sets):
    """The programs the figures share (the n_g = 3 curves of all three, the BC stages of both sets) compile once:
    the suite's persistent compilation cache (tests/conftest.py) serves the later ones."""
    a, b = sets
    out = tmp_path / "out"  # one results directory: the figures share the stages they have in common
    runs = {
        "fig_subgoals": [*TINY, "--out", str(out), "--set", f"point_mass={a}"],
        "fig_oncl": [*TINY, "--out", str(out), "--set", f"point_mass={a}"],
        "fig_expert_comp": [
            *TINY,
            "--out",
            str(out),
            "--set",
            f"point_mass:optimal={a}",
            "--set",
            f"point_mass:suboptimal={b}",
        ],  # fmt: skip
    }
    for name, argv in runs.items():
        assert load_experiment(name).main(argv) == 0
        assert (out / f"{name}.png").is_file()
    first = capsys.readouterr().out

    sub = json.loads((out / "fig_subgoals.json").read_text())
    assert sub["figure"] == "fig:subgoals" and sub["device"] and sub["settings"]["seeds"] == 2
    res = sub["tasks"]["point_mass"]
    _check_curves(res, {"n2", "n3"})
    assert {e["n_goals"] for e in res["curves"].values()} == {2, 3}
    assert {e["method"] for e in res["curves"].values()} == {"subgoal_svdd"}
    assert res["experts"]["point_mass"]["success_rate"] == 1.0 and set(res["bc"]["point_mass"]) >= {"success_rate"}

    oncl = json.loads((out / "fig_oncl.json").read_text())["tasks"]["point_mass"]
    _check_curves(oncl, {"subgoal_svdd", "subgoal", "value_reward"})
    for entry in oncl["curves"].values():  # where the agent ends: here point_mass' final `success`
        dist = entry["final_success"]
        assert dist["values"] == [0, 1] and len(dist["per_seed"]) == 2
        assert all(abs(sum(p) - 1.0) < 1e-6 for p in dist["per_seed"]) and dist["step"] == 400
        assert len(dist["sampled"]["per_seed"]) == 2 and abs(sum(dist["sampled"]["mean"]) - 1.0) < 1e-6
        assert len(entry["final_success_mean_curve"]) == 1
    assert (out / "curves" / "point_mass-subgoal" / "final_success.json").is_file()
    assert len({Path(e["run_dir"]).name for e in oncl["curves"].values()}) == 3

    comp = json.loads((out / "fig_expert_comp.json").read_text())["tasks"]["point_mass"]
    _check_curves(comp, {"optimal", "suboptimal"})
    assert set(comp["experts"]) == {"point_mass:optimal", "point_mass:suboptimal"} == set(comp["bc"])
    assert comp["sets"]["point_mass:optimal"]["num_trajectories"] == 24
    assert comp["sets"]["point_mass:suboptimal"]["num_trajectories"] == 12
    assert "reused" in first  # e.g. the BC stage of set a, built by fig_subgoals, serves fig_oncl

    for name, argv in runs.items():  # everything is complete: stages reused, no curve trains
        assert load_experiment(name).main(argv) == 0
    again = capsys.readouterr().out
    assert again.count('"ran": false') == 7 and '"ran": true' not in again and "built" not in again


def test_bad_budget_set_and_only_are_named(tmp_path, sets):
    fig = load_experiment("fig_subgoals")
    base = ["--out", str(tmp_path / "o"), "--tasks", "point_mass", "--set", f"point_mass={sets[0]}"]
    cases = [
        (["--budget", "nowhere=5"], "--budget 'nowhere=5': expected TASK=VALUE with TASK one of"),
        (["--budget", "point_mass=lots"], "--budget for point_mass: 'lots' is not a whole number"),
        (["--budget", "point_mass=0"], "--budget for point_mass must be positive, got 0"),
        (["--set", "ball_maze"], "--set 'ball_maze': expected KEY=VALUE with KEY one of"),
        (["--set", f"point_mass={tmp_path / 'none'}"], "point_mass's trajectory set"),
        (["--only", "point_mass/n7"], "--only ['point_mass/n7']: expected TASK/CURVE"),
        (["--a2c", "unroll_length=x"], "--a2c unroll_length='x': expected INT"),
        (["--a2c", "normalize_advantages=maybe"], "--a2c normalize_advantages='maybe': expected BOOL"),
        (["--a2c", "obs_clip=5"], "--a2c obs_clip is shared with the BC stage"),
        (["--a2c", "nope=1"], "--a2c 'nope=1': expected FIELD=VALUE with FIELD one of"),
    ]
    for extra, message in cases:
        with pytest.raises(SystemExit, match=None) as err:
            fig.main(base + extra)
        assert message in str(err.value), (extra, err.value)
    comp = load_experiment("fig_expert_comp")
    with pytest.raises(SystemExit) as err:
        comp.main(["--out", str(tmp_path / "o"), "--tasks", "point_mass", "--set", f"point_mass={sets[0]}"])
    assert "expected KEY=VALUE with KEY one of ['ant_maze:optimal'" in str(err.value)
    with pytest.raises(SystemExit) as err:  # the default sets of point_mass are not under --sets
        comp.main(["--out", str(tmp_path / "o"), "--tasks", "point_mass", "--sets", str(tmp_path)])
    assert "point_mass:optimal's trajectory set" in str(err.value) and "does not exist" in str(err.value)
    assert not (tmp_path / "o" / "curves").exists()
    with pytest.raises(SystemExit) as err:  # fig_baselines' own main: refused before OUT is made
        load_experiment("fig_baselines").main(["--out", str(tmp_path / "fb"), "--a2c", "gae_lambda=high"])
    assert "--a2c gae_lambda='high': expected FLOAT" in str(err.value) and not (tmp_path / "fb").exists()


def test_a2c_fields_reach_every_curve_config():
    import argparse

    from sgd_jax.pipeline import figures

    p = argparse.ArgumentParser()
    figures.add_run_args(p)
    args = p.parse_args(["--preset", "tiny", "--seeds", "2", "--a2c", "unroll-length=20", "--a2c", "gae_lambda=1.0",
                         "--a2c", "normalize_advantages=true"])  # fmt: skip
    cfg = figures.curve_config(args, "point_mass", "a2c", 400, {}, "bc", None)
    a = cfg.a2c
    assert (a.unroll_length, a.gae_lambda, a.normalize_advantages, a.num_envs) == (20, 1.0, True, 8)  # num_envs: tiny
    assert cfg.total_steps == 800 and cfg.init_policy == "bc"


def test_pixels_puts_ball_maze_on_frames_in_every_stage_and_curve():
    """`--pixels`: ball_maze's stages learn from rendered frames, its BC and curves see a stack of
    `--frame-stack` frames on the pixel env; a task that cannot render stays on its states, and without the flag
    every setting is the one it was (so stages and curves built before the flag keep their keys)."""
    from sgd_jax.pipeline import figures, stages

    fig_oncl = load_experiment("fig_oncl")
    fb = load_experiment("fig_baselines")
    pix = fb.parse(["--out", "o", "--preset", "tiny", "--pixels", "--frame-stack", "3"])
    plain = fb.parse(["--out", "o", "--preset", "tiny"])
    st = fb.stage_settings(pix, "ball_maze")
    assert st["bc"]["env"]["obs_type"] == "pixels" and st["bc"]["train"] == {"frame_stack": 3}
    assert st["value"]["env"]["obs_type"] == "pixels"
    assert st["subgoals"]["obs"] == "pixels" and st["subgoals"]["env"]["obs_type"] == "pixels"
    built = {"bc": stages.StageResult(Path("bc"), {}, False), "subgoals": stages.StageResult(Path("m"), {}, False)}
    cfg = fb.curve_config(pix, "ball_maze", "subgoal", 400, built)
    assert cfg.env["obs_type"] == "pixels" and cfg.frame_stack == 3 and cfg.reward["model_dir"] == "m"
    assert fb.stage_settings(pix, "ant_target") == fb.stage_settings(plain, "ant_target")  # no frames to render
    before = fb.stage_settings(plain, "ball_maze")
    assert (
        before["bc"]["env"] == {"obs_type": "state"} and "train" not in before["bc"] and "obs" not in before["subgoals"]
    )
    assert (
        fb.curve_config(plain, "ball_maze", "a2c", 400, {"bc": stages.StageResult(Path("bc"), {}, False)}).frame_stack
        == 1
    )
    # the part-2 runners' panels alike
    args = figures.parse(fig_oncl.FIGURE, ["--out", "o", "--preset", "tiny", "--pixels"])
    env = figures.task_env(args, "ball_maze", fig_oncl.FIGURE.env["ball_maze"])
    assert env["obs_type"] == "pixels" and figures.frame_stack(args, env) == 4
    assert figures.frame_stack(args, figures.task_env(args, "ant_target", {})) == 1
    # a pixel curve never shares a directory with the state curve of the same name
    assert figures.curve_dir(args, "ball_maze", "subgoal").name == "ball_maze-subgoal-pixels"
    assert figures.curve_dir(args, "ant_target", "subgoal").name == "ant_target-subgoal"
    assert figures.curve_dir(plain, "ball_maze", "a2c").name == "ball_maze-a2c"
    with pytest.raises(SystemExit, match="--frame-stack must be >= 1"):
        fb.main(["--out", "o", "--pixels", "--frame-stack", "0"])
