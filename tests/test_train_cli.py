"""The train and evaluate CLIs end to end (tiny presets), config errors, the reward registry, the brax shim."""

import importlib
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from _eager import xla_flags_with

from sgd_jax import loop, methods, train
from sgd_jax.cli import evaluate as evaluate_cli
from sgd_jax.cli import train as train_cli
from sgd_jax.loop import Checkpointer

ROOT = Path(__file__).resolve().parents[1]
_COMPILES: list[float] = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, duration, **kw: _COMPILES.append(duration) if event.endswith("backend_compile_duration") else None
)


@pytest.mark.jit
def test_cli_tiny_point_mass_two_seeds_then_evaluate_video_rollout_and_resume(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["--task", "point_mass", "--method", "dense", "--preset", "tiny", "--seeds", "2", "--run-dir", str(run)]
    argv += ["--eval-every", "2"]
    assert train_cli.main(argv) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    cfg = train.load_run_config(run)
    assert cfg.seeds == 2 and cfg.units_per_chunk == 5 * 5 * 8 * 2  # updates x unroll x envs x seeds
    lines = loop.read_metrics(run)
    assert [line["units"] for line in lines] == [400, 800] and summary["units"] == 800
    assert len(lines[-1]["per_seed"]["success_rate"]) == 2
    assert {"success_rate", "return", "dense_return", "episode_length", "loss/total", "entropy"} <= set(lines[-1])
    assert "eval/success_rate" not in lines[0]  # evaluated every 2 chunks
    per_seed = lines[-1]["eval/per_seed"]  # each seed's own evaluation, for curves' spread over seeds
    assert {k: len(v) for k, v in per_seed.items()} == {"success_rate": 2, "discounted_return": 2, "episode_length": 2}
    for key in per_seed:  # the same number of episodes a seed: the pooled mean is the mean of the seeds'
        assert np.isclose(np.mean(per_seed[key]), lines[-1][f"eval/{key}"])

    video = tmp_path / "episode.mp4"
    assert evaluate_cli.main(["--run-dir", str(run), "--episodes", "3", "--video", str(video)]) == 0
    err = capsys.readouterr().err
    report = json.loads((run / "eval" / "eval_800.json").read_text())
    assert report["episodes"] == 6 and len(report["per_seed"]) == 2 and 0.0 <= report["success_rate"] <= 1.0
    assert "success" in err and ("PNG frames" in err or video.exists())

    from sgd_jax.experts.rl import rollout_set

    tset = rollout_set(run, 3, jax.random.PRNGKey(1), batch_size=2)
    assert tset.num_trajectories == 3 and set(tset.fields) == {"obs", "action", "xy"}
    assert (run / "trajectories" / "step800-mode-3" / "meta.json").is_file()
    np.testing.assert_allclose(tset.fields["obs"], tset.fields["xy"])  # point_mass observes its position

    assert train_cli.main(argv + ["--resume", "--total-steps", "1200", "--quiet"]) == 0
    assert [line["units"] for line in loop.read_metrics(run)] == [400, 800, 1200]


@pytest.mark.jit(optimized=False)  # what the CLI does with the Ant, not how XLA compiles it
def test_cli_tiny_ant_target(tmp_path, capsys):
    """The one test that touches the Ant: the tiny preset, jitted, end to end."""
    run = tmp_path / "ant"
    argv = ["--task", "ant_target", "--method", "dense", "--preset", "tiny", "--run-dir", str(run), "--quiet"]
    # 20-step episodes: 100 steps an env end 5 episodes each at the time limit, whatever the ants learn.
    assert train_cli.main(argv + ["--env.episode_length", "20"]) == 0
    lines = loop.read_metrics(run)
    assert len(lines) == 4 and lines[-1]["units"] == 800
    assert all(np.isfinite(line["loss/total"]) for line in lines)
    assert lines[-1]["episodes"] > 0 and "final/distance" in lines[-1]
    assert Checkpointer(run / "checkpoints").latest_step() == 800


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--a2c.num_envs", "0"], "a2c.num_envs"),
        (["--a2c.unroll-length", "-1"], "a2c.unroll_length"),
        (["--total-steps", "0"], "total_steps"),
        (["--seeds", "0"], "seeds"),
        (["--network.squash", "sigmoid"], "network.squash"),
        (["--method", "nope"], "method"),
        (["--env.obs_type", "pixels", "--network.torso", "mlp"], "network.torso"),
        (["--task", "nope"], "task"),
    ],
)
def test_bad_configs_fail_before_compiling_naming_the_field(tmp_path, capsys, args, field):
    compiles = len(_COMPILES)
    argv = ["--task", "point_mass", "--method", "dense", "--preset", "tiny", "--run-dir", str(tmp_path / "r"), *args]
    assert train_cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and field in err, err
    assert len(_COMPILES) == compiles, "a bad config must fail before anything compiles"
    assert not (tmp_path / "r").exists()


def test_num_envs_not_divisible_by_device_count_fails():
    code = (
        "import sys; from sgd_jax.cli import train; "
        "sys.exit(train.main(['--task', 'point_mass', '--preset', 'tiny', '--a2c.num_envs', '3', '--run-dir', 'x']))"
    )
    flags = xla_flags_with("--xla_force_host_platform_device_count=2")
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "a2c.num_envs (3) must be divisible by the device count (2)" in proc.stderr


def test_help_is_built_from_field_docstrings(capsys):
    with pytest.raises(SystemExit) as exit_info:
        train_cli.main(["--task", "point_mass", "--help"])
    assert exit_info.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "A2C updates per jitted chunk" in out  # TrainConfig.updates_per_chunk
    assert "--a2c.learning_rate" in out and "Optimiser step size" in out
    assert "--env.obs_type" in out  # the task's own config fields
    assert "--network.torso" in out


def test_reward_registry_is_a_plain_dict():
    assert {"sparse", "dense"} <= set(methods.REWARDS)
    with pytest.raises(ValueError, match="valid methods"):
        methods.make_reward("nope", None, None)
    try:
        methods.REWARDS["test_constant"] = lambda cfg, env, **kw: ((lambda params, tr: tr.reward * 0.0 + params), 2.0)
        cfg = train.make_config("point_mass", "test_constant", "tiny")
        assert cfg.method == "test_constant"
    finally:
        del methods.REWARDS["test_constant"]


def test_brax_shim_still_needed(monkeypatch):
    """Fails the day brax releases its fix of issue 671 (or jax brings the function back): then drop the shim."""
    # imported as the benchmarks import it (a module in sys.modules: its dataclasses resolve their annotations there)
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    compat = importlib.import_module("_brax_compat")
    from brax.training.agents.ppo import train as ppo_train

    current = getattr(jax, "device_put_replicated", None)
    assert current is None or current.__module__ == "_brax_compat", "jax has device_put_replicated again"
    assert "device_put_replicated" in inspect.getsource(ppo_train), "brax no longer needs the shim"
    replicated = compat.device_put_replicated({"a": np.arange(3)}, jax.local_devices()[:1])
    assert replicated["a"].shape == (1, 3)
