"""Scripts under experiments/ that a newcomer runs on their own runs."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_plot_metrics_draws_a_run_and_names_bad_input(tmp_path, capsys):
    plot_metrics = load_script("plot_metrics")
    run = tmp_path / "run"
    run.mkdir()
    rows = [{"units": 1000 * i, "success_rate": i / 10} for i in range(1, 11)]
    rows[4]["eval/success_rate"] = 0.3  # evaluation rows are sparse
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "curve.png"
    argv = [str(run), "--keys", "success_rate", "eval/success_rate", "--mark", "5000", "--out", str(out)]
    assert plot_metrics.main(argv) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.png", "run"]  # no temporary left behind
    assert [r["units"] for r in plot_metrics.read_metrics(run / "metrics.jsonl")] == [r["units"] for r in rows]

    assert plot_metrics.main([str(run), "--keys", "sucess_rate", "--out", str(tmp_path / "a.png")]) == 2
    assert "no row has ['sucess_rate']; keys present: eval/success_rate, success_rate, units" in capsys.readouterr().err
    (run / "metrics.jsonl").write_text('{"units": 1}\n{broken\n')
    assert plot_metrics.main([str(run), "--out", str(tmp_path / "b.png")]) == 2
    assert "metrics.jsonl:2: not a JSON line" in capsys.readouterr().err
    assert plot_metrics.main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "c.png")]) == 2
    assert "no such metrics file" in capsys.readouterr().err
    assert not any((tmp_path / n).exists() for n in ("a.png", "b.png", "c.png"))
    with pytest.raises(ValueError, match="no metrics rows"):
        (run / "metrics.jsonl").write_text("\n")
        plot_metrics.read_metrics(run)


@pytest.mark.jit
def test_bc_baseline_evaluates_a_finished_a2c_run_once(tmp_path, monkeypatch):
    """A rerun reports the first evaluation of a finished run instead of evaluating it again (on a GPU two
    evaluations of one checkpoint with the same keys can differ by an episode: RESULTS.md, the AntMaze section)."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from test_bc import scripted_set

    bcb = load_script("bc_baseline")
    monkeypatch.setitem(bcb.SETS, "pm", ("point_mass", {}))
    args = bcb.parse(["--out", str(tmp_path / "out"), "--preset", "tiny", "--budget", "400", "--seeds", "2",
                      "--eval-episodes", "2"])  # fmt: skip
    set_dir = scripted_set(tmp_path / "set", discrete=False, episodes=24)
    policy = bcb.clone(args, "pm", set_dir, tmp_path / "bc")["policy"]
    first = bcb.a2c(args, "pm", Path(policy), tmp_path / "a2c")
    assert first["complete"] and len(first["eval"]["success_rate_per_seed"]) == 2
    assert (tmp_path / "a2c" / "final_eval.json").is_file()

    def no_build(*_a, **_k):
        raise AssertionError("a finished run was evaluated again")

    monkeypatch.setattr(bcb.train, "build", no_build)
    again = bcb.a2c(args, "pm", Path(policy), tmp_path / "a2c")
    assert again["eval"] == first["eval"]
