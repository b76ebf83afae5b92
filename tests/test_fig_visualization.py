"""experiments/fig_visualization.py at a tiny size: a synthetic set with known regions and an `xy` field, the tiny
sub-goal preset; the figure's JSON carries the stage's own scores, and a rerun reuses the stage."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from sgd_jax import data
from sgd_jax.data import synthetic
from sgd_jax.pipeline import stages

sys.path.insert(0, str(Path(__file__).parent))
from experiment_scripts import load_experiment  # noqa: E402


@pytest.mark.jit
def test_fig_visualization_scores_the_stage_and_reuses_it(tmp_path, capsys):
    fig = load_experiment("fig_visualization")
    set_dir = tmp_path / "paths"
    tset = synthetic.paths(synthetic.PathConfig(n_trajectories=12, n_regions=4, mean_length=60, height=1.0), seed=0)
    data.save(tset, set_dir)
    out = tmp_path / "out"
    argv = ["--out", str(out), "--tasks", "ball_maze", "--set", f"ball_maze={set_dir}", "--subgoal-preset", "tiny"]
    assert fig.main(argv) == 0
    assert "stage subgoals built" in capsys.readouterr().out
    result = json.loads((out / "fig_visualization.json").read_text())
    entry = result["tasks"]["ball_maze"]
    stage = Path(entry["stage"]["path"])
    settings = {"preset": "tiny", "n_goals": 4, "svdd": False, "seed": 0}
    assert stage == stages.stage_dir(out / "stages", "subgoals", settings, data.fingerprint(tset))
    assert entry["set"] == {"path": str(set_dir), "fingerprint": data.fingerprint(tset)} and entry["n_goals"] == 4
    assert entry["scores"] == json.loads((stage / "scores.json").read_text())
    scores = entry["scores"]
    assert scores["truth_field"] == "region"
    for name in ("labels_vs_truth", "classifier_vs_truth"):
        assert 0.0 <= scores[name]["nmi"] <= 1.0 and 0.25 <= scores[name]["best_match_accuracy"] <= 1.0
    assert scores["labels_monotonicity"]["nondecreasing"] == 1.0
    assert result["device"] and (out / "fig_visualization.png").stat().st_size > 10_000
    # a rerun reuses the stage (nothing retrained) and writes the same scores
    mtime = (stage / "model.msgpack").stat().st_mtime_ns
    assert fig.main(argv) == 0
    assert "stage subgoals reused" in capsys.readouterr().out
    assert (stage / "model.msgpack").stat().st_mtime_ns == mtime
    again = json.loads((out / "fig_visualization.json").read_text())["tasks"]["ball_maze"]
    assert again["scores"] == entry["scores"] and again["stage"]["built"] is False
    # overrides join the stage's settings, so they make another stage
    other = fig.stage_settings(fig.parse([*argv, "--subgoal", "bias=true"]), "ball_maze")
    assert other["subgoals"] == {"bias": True}
    with pytest.raises(SystemExit, match="FIELD=VALUE"):
        fig.stage_settings(fig.parse([*argv, "--subgoal", "nope=1"]), "ball_maze")
    with pytest.raises(SystemExit, match="does not exist"):
        fig.main(["--out", str(out), "--tasks", "ant_target", "--set", f"ant_target={tmp_path / 'none'}"])
