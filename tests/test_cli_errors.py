"""The one error policy of every command line (sgd_jax.cli.errors), the generated flags and the console scripts.

Bad input: exit status 2 and exactly one line `error: ...` on stderr; an environment problem: 3; a bug: its
traceback. Every input here is refused before anything compiles (cheap: unknown presets and fields, missing
directories, bad values), so the whole file takes seconds.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path
from types import SimpleNamespace

import pytest

import sgd_jax.cli
from envs_mjx import __main__ as envs_cli
from sgd_jax import data
from sgd_jax.cli import errors
from sgd_jax.cli import evaluate as evaluate_cli
from sgd_jax.cli import experts as experts_cli
from sgd_jax.cli import subgoals as subgoals_cli
from sgd_jax.cli import synthetic as synthetic_cli
from sgd_jax.cli import train as train_cli
from sgd_jax.cli import trajectories as trajectories_cli
from sgd_jax.cli.args import given_fields
from sgd_jax.core.errors import EnvironmentProblem, InputError
from sgd_jax.data.synthetic import PathConfig, paths

ROOT = Path(__file__).resolve().parents[1]
CLIS = {
    "train": train_cli,
    "evaluate": evaluate_cli,
    "experts": experts_cli,
    "subgoals": subgoals_cli,
    "trajectories": trajectories_cli,
    "synthetic": synthetic_cli,
}
#: Every command module of sgd_jax.cli (those above and any added later, e.g. pretrain): all but the helpers.
COMMAND_MODULES = sorted(m.name for m in pkgutil.iter_modules(sgd_jax.cli.__path__) if m.name not in ("args", "errors"))


def _status(main, argv) -> int:
    """`main(argv)`'s exit status, whether returned or raised by argparse as SystemExit."""
    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:
        return exc.code


@pytest.fixture
def tiny_set(tmp_path) -> Path:
    return data.save(paths(PathConfig(n_trajectories=3, mean_length=20, min_length=10), seed=0), tmp_path / "set")


# (command, argv with {tmp} and {set} placeholders, a word the message must hold)
BAD_INPUTS = [
    ("train", ["--task", "point_mass", "--preset", "huge", "--run-dir", "{tmp}/r"], "huge"),
    ("train", ["--task", "point_mass", "--preset", "tiny", "--a2c.bogus", "1"], "--a2c.bogus"),
    ("train", ["--task", "point_mass", "--seeds", "x"], "--seeds"),
    ("train", ["--task", "nope", "--env.episode_length", "5"], "nope"),
    ("train", ["--task", "point_mass", "--preset", "tiny", "--total-steps", "0", "--run-dir", "{tmp}/r"], "total_"),
    ("train", ["--task", "point_mass", "--preset", "tiny", "--seed", str(2**32), "--run-dir", "{tmp}/r"], "seed"),
    ("train", ["--task", "point_mass", "--preset", "tiny", "--a2c.learning-rate", "nan"], "finite"),
    ("evaluate", ["--run-dir", "{tmp}/missing", "--seed", "1e3"], "--seed"),
    ("evaluate", ["--run-dir", "{tmp}/missing"], "missing"),
    ("evaluate", ["--run-dir", "{tmp}/missing", "--episodes", "-1"], "--episodes"),
    ("evaluate", [], "--run-dir"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--n-goals", "0"], "n_goals"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--n-goals", "x"], "--n-goals"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--preset", "huge"], "huge"),
    ("subgoals", ["--trajectories", "{tmp}/missing", "--run-dir", "{tmp}/r"], "missing"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--svdd.quantile", "2"], "quantile"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--no-svdd", "--svdd.iterations", "5"], "svdd"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--bogus-field", "1"], "--bogus-field"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--hidden", "0"], "hidden"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--svdd.hidden", "8,-1"], "svdd.hidden"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--learning-rate", "-1"], "learning_rate"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--learning-rate", "nan"], "finite"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--svdd.learning-rate", "inf"], "finite"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--svdd.learning-rate", "0"], "svdd.learning"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--ce-weight", "0", "--casl-weight", "0"], "both"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--scan-unroll", "0"], "scan_unroll"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--dtw-unroll", "0"], "dtw_unroll"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--dtw-method", "space"], "dtw_method"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--seed", "-1"], "--seed"),
    ("subgoals", ["--trajectories", "{set}", "--run-dir", "{tmp}/r", "--seed", str(2**64)], "2**32 - 1"),
    ("trajectories", ["info", "{tmp}/missing"], "missing"),
    ("trajectories", ["import", "{tmp}/missing", "{tmp}/dst", "--task", "t"], "missing"),
    ("trajectories", ["frobnicate"], "frobnicate"),
    ("synthetic", ["--out", "{tmp}/s", "--regions", "0"], "n_regions"),
    ("synthetic", ["--out", "{set}"], "already exists"),
    ("synthetic", ["--out", "{tmp}/s", "--kind", "bogus"], "bogus"),
    ("experts", ["mpc", "--out", "{tmp}/m", "--preset", "tiny", "--episodes", "0"], "episodes"),
    ("experts", ["mpc", "--out", "{tmp}/m", "--preset", "huge"], "huge"),
    ("experts", ["mpc", "--out", "{tmp}/m", "--replan-every", "50", "--horizon", "10"], "replan_every"),
    ("experts", ["mpc", "--out", "{tmp}/m", "--bogus", "1"], "--bogus"),
    ("experts", ["mpc", "--out", "{tmp}/m", "--preset", "tiny", "--seed", str(10**20)], "--seed"),
    ("experts", ["mpc", "--out", "{tmp}/m", "--preset", "tiny", "--start-xy", "99,99"], "start_xy"),
    ("experts", ["train", "--task", "nope"], "nope"),
    ("experts", ["train", "--task", "point_mass", "--preset", "tiny", "--seeds", "0", "--run-dir", "{tmp}/r"], "seeds"),
    ("experts", ["export", "--run-dir", "{tmp}/missing", "--out", "{tmp}/p"], "missing"),
    ("experts", ["rollout", "--policy", "nope", "--episodes", "1", "--out", "{tmp}/s"], "nope"),
    ("experts", ["sets", "--out", "{tmp}/o", "--names", "nope"], "nope"),
]


@pytest.mark.parametrize(("command", "argv", "word"), BAD_INPUTS)
def test_bad_input_is_exit_2_with_one_line(tmp_path, tiny_set, capsys, command, argv, word):
    capsys.readouterr()
    argv = [a.format(tmp=tmp_path, set=tiny_set) for a in argv]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert _status(CLIS[command].main, argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert word in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "a refused input must write nothing"


def test_envs_mjx_bad_input_is_exit_2_with_one_line(capsys):
    assert envs_cli.main(["--task", "point_mass", "--episodes", "0"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")


@pytest.mark.parametrize(
    ("exc", "words"),
    [
        (InputError("RUN/config.json: not valid JSON"), ["RUN/config.json"]),
        (ValueError("bad value"), ["bad value"]),
        (json.JSONDecodeError("Expecting value", "{", 1), ["not valid JSON", "line 1"]),
        (FileExistsError("/d: already exists"), ["/d"]),
        (FileNotFoundError(2, "No such file or directory", "/x/y.json"), ["/x/y.json", "No such file"]),
        (NotADirectoryError(20, "Not a directory", "/x/file"), ["/x/file"]),
        (IsADirectoryError(21, "Is a directory", "/x/dir"), ["/x/dir"]),
        (PermissionError(13, "Permission denied", "/root/out"), ["/root/out", "Permission denied"]),
        (ValueError("first line\n  second line"), ["first line; second line"]),
    ],
)
def test_each_kind_of_input_error_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, exc, words):
    def fail(*args, **kwargs):
        raise exc

    monkeypatch.setattr(synthetic_cli, "save", fail)
    assert synthetic_cli.main(["--out", str(tmp_path / "s"), "--trajectories", "2"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert all(w in lines[0] for w in words), lines[0]


def test_an_environment_problem_is_exit_3(tmp_path, capsys, monkeypatch):
    def fail(*args, **kwargs):
        raise EnvironmentProblem("no OpenGL context could be created (MUJOCO_GL=egl)")

    monkeypatch.setattr(synthetic_cli, "save", fail)
    assert synthetic_cli.main(["--out", str(tmp_path / "s"), "--trajectories", "2"]) == 3
    assert capsys.readouterr().err.strip().splitlines() == ["error: no OpenGL context could be created (MUJOCO_GL=egl)"]


def test_evaluate_without_opengl_writes_its_json_then_exits_3(tmp_path, capsys, monkeypatch):
    """The video fails (VideoError, an EnvironmentProblem) after the evaluation JSON is written."""
    from sgd_jax.train import evaluate as train_evaluate

    summary = {"success_rate": 0.5, "return": 1.0, "dense_return": 2.0, "episode_length": 10.0, "episodes": 4}
    cfg = SimpleNamespace(task="point_mass", method="dense", eval_episodes=4)
    monkeypatch.setattr(train_evaluate, "load_run", lambda run_dir, step: (cfg, None, None, 800))
    monkeypatch.setattr(train_evaluate, "evaluate_state", lambda *a, **k: dict(summary))

    def no_gl(*args, **kwargs):
        raise train_evaluate.VideoError("no OpenGL context could be created (MUJOCO_GL=egl: GLError)")

    monkeypatch.setattr(train_evaluate, "render_video", no_gl)
    assert issubclass(train_evaluate.VideoError, EnvironmentProblem)
    run = tmp_path / "run"
    assert evaluate_cli.main(["--run-dir", str(run), "--video", str(tmp_path / "v.mp4")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: no OpenGL context") and "success 0.500" in err[0]
    assert json.loads((run / "eval" / "eval_800.json").read_text())["episodes"] == 4


@pytest.mark.parametrize("exc", [RuntimeError("a bug"), KeyError("train"), TypeError("a bug"), OSError(5, "I/O")])
def test_a_bug_keeps_its_traceback(tmp_path, capsys, monkeypatch, exc):
    def fail(*args, **kwargs):
        raise exc

    monkeypatch.setattr(synthetic_cli, "paths", fail)
    with pytest.raises(type(exc)):
        synthetic_cli.main(["--out", str(tmp_path / "s")])
    assert "error:" not in capsys.readouterr().err


def test_a_bug_in_each_command_propagates(tmp_path, monkeypatch):
    """Every command's main re-raises what is not an input or environment error (here: its config lookup)."""

    def boom(*args, **kwargs):
        raise KeyError("boom")

    monkeypatch.setattr(experts_cli.mpc, "preset", boom)
    with pytest.raises(KeyError):
        experts_cli.main(["mpc", "--out", str(tmp_path / "m")])
    monkeypatch.setattr(subgoals_cli.SubgoalConfig, "preset", boom)
    with pytest.raises(KeyError):
        subgoals_cli.main(["--trajectories", str(tmp_path), "--run-dir", str(tmp_path / "r")])
    monkeypatch.setattr(train_cli.train, "make_config", boom)
    with pytest.raises(KeyError):
        train_cli.main(["--task", "point_mass"])
    monkeypatch.setattr(trajectories_cli, "load", boom)
    with pytest.raises(KeyError):
        trajectories_cli.main(["info", str(tmp_path)])


def test_a_bug_shows_a_traceback_from_the_command_line(tmp_path):
    code = (
        "import sys; from sgd_jax.cli import synthetic as s\n"
        "def boom(*a, **k): raise RuntimeError('a genuine bug')\n"
        f"s.paths = boom; sys.exit(s.main(['--out', {str(tmp_path / 's')!r}]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "Traceback" in proc.stderr and "RuntimeError: a genuine bug" in proc.stderr


def test_traceback_env_shows_input_errors_too(tmp_path, monkeypatch):
    monkeypatch.setenv(errors.TRACEBACK_ENV, "1")
    with pytest.raises(ValueError, match="n_regions"):
        synthetic_cli.main(["--out", str(tmp_path / "s"), "--regions", "0"])


def test_every_command_is_wrapped_by_the_policy():
    assert set(CLIS) <= set(COMMAND_MODULES)
    for name in COMMAND_MODULES:
        main = importlib.import_module(f"sgd_jax.cli.{name}").main
        assert getattr(main, "__wrapped__", None) is not None, f"sgd_jax.cli.{name}.main lacks run_command"


def test_usage_errors_exit_2_in_one_line_and_help_exits_0(capsys):
    parser = errors.ArgumentParser(prog="prog")
    parser.add_argument("--n", type=int, required=True)
    with pytest.raises(SystemExit) as info:
        parser.parse_args([])
    assert info.value.code == 2
    assert capsys.readouterr().err == "error: prog: the following arguments are required: --n (see prog --help)\n"
    with pytest.raises(SystemExit) as info:
        subgoals_cli.main(["--help"])
    assert info.value.code == 0 and "--svdd.quantile" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------------------------------
# The generated flags


def test_subgoal_flags_come_from_the_configs():
    args = subgoals_cli.build_parser().parse_args(
        ["--trajectories", "t", "--run-dir", "r", "--hidden", "8,8", "--host-loop", "none", "--svdd.rep-dim", "4"]
    )
    assert given_fields(args, subgoals_cli.SubgoalConfig) == {"n_goals": 15, "hidden": (8, 8), "host_loop": None}
    assert given_fields(args, subgoals_cli.svdd.SVDDConfig, "svdd.") == {"rep_dim": 4}
    text = " ".join(subgoals_cli.build_parser().format_help().split())
    assert "trajectories per SGD iteration" in text  # SubgoalConfig's docstring Attributes: entry


def test_mpc_flags_come_from_its_config():
    parser = experts_cli.build_parser()
    args = parser.parse_args(["mpc", "--out", "o", "--samples", "8", "--replan_every", "3", "--start-xy", "0.01,0.02"])
    assert given_fields(args, experts_cli.mpc.MPCConfig) == {"samples": 8, "replan_every": 3, "start_xy": (0.01, 0.02)}
    assert experts_cli.mpc.preset("tiny", **given_fields(args, experts_cli.mpc.MPCConfig)).samples == 8


def test_expert_train_takes_the_train_flags():
    argv = ["train", "--task", "point_mass", "--total-steps", "100", "--a2c.num-envs", "4", "--env.episode_length", "9"]
    args = experts_cli.build_parser("point_mass").parse_args(argv)
    sections = train_cli.config_sections(args, "point_mass")
    assert sections["train"] == {"total_steps": 100} and sections["a2c"] == {"num_envs": 4}
    assert sections["network"] == {} and sections["env"] == {"episode_length": 9}


def test_readme_command_lines_parse():
    """Every command line the README shows parses with today's flags (nothing runs)."""
    shown = [
        (experts_cli, "mpc --preset tiny --out sets/ball_maze_mpc"),
        (experts_cli, "sets --out sets"),
        (experts_cli, "sets --out sets --names ant_target"),
        (experts_cli, "train --task ant_target --preset paper --run-dir runs/expert-ant_target"),
        (experts_cli, "train --task ant_target --preset default --total-steps 40000000 --time-limit 2400"),
        (experts_cli, "train --task ant_maze --preset paper --time-limit 370 --keep-checkpoints 1000"),
        (experts_cli, "export --run-dir runs/expert-ant_target --checkpoint best --out my_policies/ant_target"),
        (experts_cli, "export --run-dir RUN --checkpoint all --out OUT"),
        (experts_cli, "rollout --policy my_policies/ant_target.msgpack --episodes 250 --out sets/ant_target"),
        (synthetic_cli, "--out sets/synthetic"),
        (trajectories_cli, "info sets/synthetic"),
        (trajectories_cli, "import SRC_DIR sets/imported --task ant_maze"),
        (subgoals_cli, "--trajectories sets/synthetic --n-goals 5 --run-dir runs/subgoals --preset tiny"),
        (subgoals_cli, "--trajectories sets/ant_target --n-goals 10 --run-dir runs/sg"),
        (evaluate_cli, "--run-dir runs/ant_target-subgoal_svdd-default --episodes 64 --video out.mp4"),
    ]
    for module, line in shown:
        argv = line.split()
        task = argv[argv.index("--task") + 1] if module is experts_cli and argv[0] == "train" else None
        parser = module.build_parser(task) if module is experts_cli else module.build_parser()
        assert isinstance(parser.parse_args(argv), argparse.Namespace), line
    from sgd_jax.cli import learn as learn_cli

    for line in (
        "--task ball_maze --trajectories experiments/data/ball_maze_mpc48 --n-goals 4 --compare a2c --seeds 2 "
        "--budget 600000 --eval-episodes 32 --run-dir runs/learn_ball_maze",
        "--task ball_maze --env.obs_type state --trajectories sets/ball_maze_rl --n-goals 4 --compare a2c "
        "--budget 1000000 --no-task-defaults --run-dir runs/learn-ball_maze",
    ):
        argv = line.split()
        learn_cli.build_parser("ball_maze").parse_args(argv)
    for line in (
        "--task ant_target --method dense --preset default --run-dir runs/ant_target_dense",
        "--task ant_target --method subgoal_svdd --reward-kw model_dir=runs/subgoals --seeds 3",
        "--task ant_target --devices 2 --env.episode_length 20 --network.torso mlp",
    ):
        argv = line.split()
        train_cli.build_parser(train_cli.known_task(argv)).parse_args(argv)


def test_ci_runs_the_readmes_first_two_commands():
    """`.ci/run` runs exactly the README's first two commands (install + main job, the tests), in order."""
    import re

    blocks = re.findall(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    first, second = blocks[0].strip(), blocks[1].strip()
    assert first.startswith("python3 -m venv .venv && .venv/bin/pip install") and "\n" not in first
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert first in ci and second in ci and ci.index(first) < ci.index(second)


# ------------------------------------------------------------------------------------------------------------------
# Console scripts


def test_console_scripts_name_each_commands_main():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    targets = {}
    for name, target in scripts.items():
        module, _, attr = target.partition(":")
        targets[name] = getattr(importlib.import_module(module), attr)
        assert callable(targets[name]), name
    for name in COMMAND_MODULES:
        main = importlib.import_module(f"sgd_jax.cli.{name}").main
        assert main in targets.values(), f"no console script for sgd_jax.cli.{name}"
    assert envs_cli.main in targets.values()
    installed = Path(sys.executable).parent / "sgd-synthetic"
    if installed.exists():  # after `pip install -e .`: the script runs the same policy
        proc = subprocess.run([str(installed), "--regions", "x"], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2 and proc.stderr.startswith("error: sgd-synthetic: ")
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_shims_run_the_cli_mains():
    for module, cli in (
        ("sgd_jax.train.__main__", train_cli),
        ("sgd_jax.subgoals.__main__", subgoals_cli),
        ("sgd_jax.experts.__main__", experts_cli),
        ("sgd_jax.trajectories", trajectories_cli),
        ("sgd_jax.evaluate", evaluate_cli),
        ("sgd_jax.synthetic", synthetic_cli),
    ):
        assert importlib.import_module(module).main is cli.main, module
    assert os.environ.get(errors.TRACEBACK_ENV, "") in ("", "0"), "the suite expects the one-line policy"
