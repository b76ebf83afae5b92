"""benchmarks/end_to_end.py: the pipeline timed stage by stage, resumed across calls, and the time to a success
target read from the RL runs' own evaluations."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
sys.path.insert(0, str(Path(__file__).parent))

import end_to_end  # noqa: E402
from test_bc import scripted_set  # noqa: E402


def _metrics(path: Path, lines: list[dict]) -> None:
    path.mkdir(parents=True, exist_ok=True)
    (path / "metrics.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))


def test_the_curve_and_the_first_crossing_of_the_target(tmp_path):
    seeds = 3
    lines = [
        {"units": 300, "wall_time": 5.0},  # no evaluation in this chunk
        {"units": 600, "wall_time": 9.0, "eval/success_rate": 0.2, "eval/per_seed": {"success_rate": [0, 0.2, 0.4]}},
        {"units": 900, "wall_time": 12.5, "eval/success_rate": 0.5, "eval/per_seed": {"success_rate": [1, 0.5, 0]}},
        {"units": 1200, "wall_time": 20.0, "eval/success_rate": 0.9},
    ]
    _metrics(tmp_path / "rl", lines)
    points = end_to_end.curve(tmp_path / "rl", seeds)
    assert [p["env_steps_per_seed"] for p in points] == [200, 300, 400]
    assert [p["success_rate"] for p in points] == [0.2, 0.5, 0.9]
    assert points[1]["per_seed_success_rate"] == [1, 0.5, 0]
    hit = end_to_end.time_to(points, 0.5, stage_s=7.0)
    assert hit == {"env_steps_per_seed": 300, "rl_wall_time_s": 12.5, "time_to_target_s": 19.5, "at": "evaluation"}
    assert end_to_end.time_to(points, 0.95, stage_s=7.0) is None


@pytest.mark.parametrize(
    "extra, message",
    [
        ([], "no trajectory set there"),
        (["--record", "ant_target"], "writes PARENT/ant_target"),
        (["--env", "obs_type"], "KEY=VALUE"),
        (["--a2c", "no_such_field=1"], "expected FIELD=VALUE with FIELD one of"),
        (["--a2c", "learning_rate=fast"], "learning_rate='fast': expected"),
        (["--budget", "0"], "budget must be >= 1"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, extra, message):
    run = tmp_path / "run"
    argv = ["--task", "point_mass", "--trajectories", str(tmp_path / "missing"), "--n-goals", "3", "--preset", "tiny",
            "--run-dir", str(run), "--out", str(tmp_path / "out.json"), *extra]  # fmt: skip
    assert end_to_end.main(argv) == 2
    assert message in capsys.readouterr().err
    assert not run.exists() and not (tmp_path / "out.json").exists()


@pytest.mark.jit
def test_two_calls_one_run_segments_add_up_and_the_rerun_trains_nothing(tmp_path):
    set_dir = scripted_set(tmp_path / "set", discrete=False, episodes=24)
    run, out = tmp_path / "run", tmp_path / "out.json"
    argv = ["--task", "point_mass", "--trajectories", str(set_dir), "--n-goals", "3", "--preset", "tiny",
            "--budget", "400", "--seeds", "2", "--eval-episodes", "2", "--run-dir", str(run),
            "--out", str(out)]  # fmt: skip
    assert end_to_end.main(argv) == 0
    first = json.loads(out.read_text())
    assert first["complete"] and first["device_kind"] and len(first["segments"]) == 1
    assert set(first["stages"]) == {"subgoals", "bc"} and all(s["wall_s"] > 0 for s in first["stages"].values())
    for m in first["methods"].values():
        assert m["env_steps_per_seed"] == 400 and m["rl_wall_time_s"] > 0
        assert m["stages_s"] == pytest.approx(sum(first["stages"][k]["wall_s"] for k in m["stages"]))
        success = m["final"]["success_rate"]
        if success >= first["target"]:  # the tiny preset evaluates at the end only: the final evaluation times it
            assert m["time_to_target"]["at"] == "final"
            assert m["time_to_target"]["time_to_target_s"] == pytest.approx(m["stages_s"] + m["rl_wall_time_s"])
        else:
            assert m["time_to_target"] is None
    assert list(first["methods"]) == ["subgoal_svdd"]
    assert first["methods"]["subgoal_svdd"]["stages"] == ["bc", "subgoals"]
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # the curves beside the JSON
    png.unlink()
    assert end_to_end.main([*argv, "--plot-only"]) == 0 and png.is_file()  # redrawn, nothing trained
    assert json.loads(out.read_text()) == first
    assert end_to_end.main([*argv[:-1], str(tmp_path / "none.json"), "--plot-only"]) == 2
    assert first["overhead_s"] == pytest.approx(
        first["wall_s_all_segments"] - sum(s["wall_s"] for s in first["stages"].values())
        - sum(m["rl_wall_time_s"] for m in first["methods"].values())
    )  # fmt: skip

    assert end_to_end.main(argv) == 0  # complete: the second segment reuses every stage and trains nothing
    second = json.loads(out.read_text())
    assert len(second["segments"]) == 2 and second["segments"][1]["resumed"]
    assert all(s < 1.0 for s in second["segments"][1]["stages_s_this_call"].values())
    assert second["methods"]["subgoal_svdd"]["env_steps_per_seed"] == 400
    assert second["methods"]["subgoal_svdd"]["final"] == first["methods"]["subgoal_svdd"]["final"]
