"""`benchmarks/determinism.py`: the metrics comparison that decides `identical`, the steady rate, and two real
processes of one tiny run, which must agree bit for bit on a CPU."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import determinism  # noqa: E402


def _line(chunk, units, wall, loss, per_seed=(1.0,)):
    return {
        "chunk": chunk,
        "units": units,
        "wall_time": wall,
        "units_per_s": units / wall,
        "loss/total": loss,
        "per_seed": {"return": list(per_seed)},
    }


def test_compare_metrics_ignores_the_clocks_and_finds_the_first_bit_that_differs():
    a = [_line(1, 100, 10.0, 0.5), _line(2, 200, 11.0, 0.25)]
    same_but_slower = [_line(1, 100, 30.0, 0.5), _line(2, 200, 33.0, 0.25)]
    assert determinism.compare_metrics(a, same_but_slower) == []
    last_bit = [_line(1, 100, 10.0, 0.5), _line(2, 200, 11.0, 0.25 + 2**-54)]
    assert 0.25 + 2**-54 != 0.25
    diffs = determinism.compare_metrics(a, last_bit)
    assert diffs == [{"chunk": 2, "key": "loss/total", "first": "0.25", "other": json.dumps(0.25 + 2**-54)}]
    nested = [_line(1, 100, 10.0, 0.5), _line(2, 200, 11.0, 0.25, per_seed=(0.0,))]
    assert [d["key"] for d in determinism.compare_metrics(a, nested)] == ["per_seed.return"]
    short = determinism.compare_metrics(a, a[:1])
    assert short[0] == {"chunk": None, "key": "lines", "first": 2, "other": 1}


def test_steady_rate_leaves_the_first_chunk_and_evaluation_chunks_out():
    lines = [_line(1, 100, 50.0, 0.0), _line(2, 200, 51.0, 0.0), _line(3, 300, 52.0, 0.0)]
    assert determinism.steady_rate(lines) == pytest.approx(100.0)
    assert determinism.steady_rate(lines[:1]) is None
    evaluated = {**_line(4, 400, 62.0, 0.0), "eval/success_rate": 0.5}  # 10 s: the evaluation's episodes
    assert determinism.steady_rate([*lines, evaluated, _line(5, 500, 63.0, 0.0)]) == pytest.approx(100.0)


def test_a_failing_run_writes_what_it_has_and_exits_1(tmp_path):
    out, work = tmp_path / "d.json", tmp_path / "work"
    argv = ["--task", "no_such_task", "--variants", "default", "--work-dir", str(work), "--out", str(out)]
    assert determinism.main(argv) == 1
    result = json.loads(out.read_text())
    assert result["complete"] is False and "variant default run 0 failed" in result["error"]
    assert result["variants"] == {} and result["device"]["backend"] == "cpu"


def test_refuses_a_single_repeat(tmp_path):
    out = tmp_path / "d.json"
    with pytest.raises(SystemExit) as err:
        determinism.main(["--task", "point_mass", "--repeats", "1", "--out", str(out)])
    assert err.value.code == 2 and not out.exists()


def test_two_processes_of_one_tiny_run_agree_bit_for_bit(tmp_path):
    out = tmp_path / "d.json"
    argv = [
        "--task",
        "point_mass",
        "--preset",
        "tiny",
        "--total-steps",
        "3200",
        "--eval-every",
        "2",
        "--variants",
        "default",
        "--work-dir",
        str(tmp_path / "work"),
        "--out",
        str(out),
    ]
    assert determinism.main(argv) == 0
    result = json.loads(out.read_text())
    v = result["variants"]["default"]
    assert v["identical"] is True and v["differences"] == [[]] and v["xla_flags"] == []
    assert len(v["runs"]) == 2 and all(r["chunks"] >= 2 for r in v["runs"])
    assert v["steady_env_steps_per_s"] > 0 and v["rate_vs_default"] == 1.0
    assert result["device"]["backend"] == "cpu" and "eval/success_rate" in v["final_line"]
    assert result["complete"] is True and "error" not in result
