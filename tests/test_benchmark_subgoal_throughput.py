"""`benchmarks/subgoal_throughput.py --mode profile`: one sub-goal iteration cut into nested prefixes, timed."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import subgoal_throughput  # noqa: E402


@pytest.mark.jit
def test_profile_times_every_prefix_of_an_iteration(tmp_path):
    out = tmp_path / "profile.json"
    argv = ["--case", "state", "--small", "--mode", "profile", "--profile-iterations", "3", "--out", str(out)]
    subgoal_throughput.main(argv)
    result = json.loads(out.read_text())
    assert result["argv"] == argv and "xla_flags" in result
    (row,) = result["rows"]
    assert row["case"] == "state" and row["mode"] == "profile" and row["iterations_per_call"] == 3
    pieces = subgoal_throughput.PROFILE_PIECES
    assert set(row["ms"]) == set(pieces) and all(row["ms"][p] > 0 for p in pieces)
    assert all(row["first_call_s"][p] > 0 for p in pieces)
    # each piece is its prefix less the one before; the optimiser is the step less the gradient
    assert row["pieces_ms"]["draw"] == pytest.approx(row["ms"]["draw"])
    assert row["pieces_ms"]["grad"] == pytest.approx(row["ms"]["grad"] - row["ms"]["loss"])
    assert row["pieces_ms"]["optimizer"] == pytest.approx(row["ms"]["step"] - row["ms"]["grad"])
    assert "rendered" not in row  # stored inputs: nothing rendered
    with pytest.raises(SystemExit):
        subgoal_throughput.main([*argv[:-2], "--profile-iterations", "0", "--out", str(tmp_path / "bad.json")])
    assert not (tmp_path / "bad.json").exists()
