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
