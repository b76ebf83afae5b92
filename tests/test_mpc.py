"""Tests for sgd_jax.experts.mpc: config checks, proposals, and a tiny jitted MPC solving the last gate."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np
import pytest

from envs_mjx import ball_maze as bm
from sgd_jax import data
from sgd_jax.cli import experts as cli
from sgd_jax.experts import mpc


def test_config_and_presets():
    assert mpc.preset("tiny").episodes == 4
    assert mpc.preset("paper").episodes == 400
    with pytest.raises(ValueError, match="unknown MPC preset 'huge'"):
        mpc.preset("huge")
    with pytest.raises(ValueError, match="replan_every"):
        mpc.preset("tiny", replan_every=50)
    with pytest.raises(ValueError, match="samples"):
        mpc.MPCConfig(samples=1).validate()
    with pytest.raises(ValueError, match="env_overrides"):
        mpc.MPCConfig(env_overrides=(("obs_type", "pixels"),)).validate()


def test_cli_rejects_bad_sizes(tmp_path, capsys):
    assert cli.main(["mpc", "--out", str(tmp_path / "set"), "--preset", "tiny", "--episodes", "0"]) == 2
    assert "episodes must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["mpc", "--out", str(tmp_path / "set"), "--preset", "huge"])


@pytest.mark.jit
def test_tilt_target_and_sticky_proposals():
    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    start = jp.array([4, -5], jp.int32)
    actions = np.asarray(jax.jit(jax.vmap(lambda k: mpc._tilt_target_actions(k, start, 12, 5)))(keys))
    assert actions.shape == (8, 12) and actions.dtype == np.int32
    tilt = np.asarray(start) + np.cumsum(bm.ACTION_TILT[actions], axis=1)
    assert (np.abs(tilt) <= 5).all()  # targets lie on the grid: the tilt never needs the clip
    assert (actions != 0).any(axis=1).all()  # every sequence moves the board
    sticky = np.asarray(jax.jit(jax.vmap(lambda k: mpc._sticky_actions(k, 30, 0.8, 5)))(keys))
    assert set(np.unique(sticky)) <= set(range(5))
    assert 0.6 < np.mean(sticky[:, 1:] == sticky[:, :-1]) < 0.95


@pytest.mark.jit(optimized=False)
def test_mpc_solves_the_last_gate(tmp_path):
    """Two episodes starting in ring 1, 30 degrees from wall 0's gate: the tiny MPC reaches the goal."""
    theta = np.radians(150.0)
    cfg = mpc.preset(
        "tiny",
        episodes=2,
        samples=8,
        horizon=8,
        max_steps=60,
        chunk_steps=30,
        start_xy=(float(bm.RING_CENTRES[1] * np.cos(theta)), float(bm.RING_CENTRES[1] * np.sin(theta))),
    )
    tset = mpc.generate_mpc_set(cfg, jax.random.PRNGKey(0), log=None)
    assert tset.success == (True, True) and tset.returns == (1.0, 1.0)
    assert tset.generator["kind"] == "mpc" and tset.generator["config"]["samples"] == 8
    assert (tset.lengths <= cfg.max_steps + 1).all()
    offsets = np.concatenate([[0], np.cumsum(tset.lengths)])
    for i in range(2):
        ring = tset.fields["ring"][offsets[i] : offsets[i + 1]]
        assert ring[0] == 1 and ring[-1] == 0 and (ring[:-1] == 1).all()  # ends on reaching the goal
        assert tset.fields["reward"][offsets[i + 1] - 1] == 1.0
        np.testing.assert_allclose(
            tset.fields["obs"][offsets[i] : offsets[i + 1], :2], tset.fields["xy"][offsets[i] : offsets[i + 1]]
        )
    assert tset.fields["action"].dtype == np.int32 and tset.fields["obs"].shape[1] == 6
    path = data.save(tset, tmp_path / "mpc_set")
    back = data.load(path)
    assert back.task == "ball_maze" and back.num_trajectories == 2
    assert dataclasses.asdict(mpc.MPCConfig())["horizon"] == mpc.MPCConfig.horizon
