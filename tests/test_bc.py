"""Behaviour cloning (sgd_jax.agents.bc, sgd_jax.train.pretrain), training from a saved policy (--init-policy), the
`a2c` baseline, and the episode statistics every method logs (discounted return, the recent-episodes window)."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from sgd_jax import data, methods, train
from sgd_jax.agents import bc
from sgd_jax.agents.a2c.networks import TanhGaussian
from sgd_jax.cli import pretrain as pretrain_cli
from sgd_jax.train import policy as policy_format
from sgd_jax.train.pretrain import pretrain
from sgd_jax.train.state import EpisodeEnds
from sgd_jax.train.steps import fresh_recent, push_recent

GAMMA = 0.9


def _set(lengths, success, *, final_row=False, action_dim=2):
    trajs = []
    for i, n in enumerate(lengths):
        rows = n + (1 if final_row else 0)
        obs = np.full((rows, 2), float(i), np.float32)
        trajs.append({"obs": obs, "action": np.zeros((rows, action_dim), np.float32)})
    extra = {"rows": "T + 1 per trajectory: states s_0..s_T; action[T] is padding"} if final_row else {}
    return data.TrajectorySet.from_list(trajs, task="point_mass", success=success, extra=extra)


def test_value_targets_by_hand():
    """A success of 3 steps, a failure of 2, a success of 1 step: gamma^(T-1-t), zeros, [1]."""
    got = bc.value_targets(_set([3, 2, 1], [True, False, True]), GAMMA)
    want = [[GAMMA**2, GAMMA, 1.0], [0.0, 0.0], [1.0]]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-6)
    # An MPC-layout set stores s_0..s_T: the last row (the state reached, a padding action) is no (s, a) pair.
    mpc = _set([3, 2], [True, True], final_row=True)
    assert data.has_final_row(mpc) and not data.has_final_row(_set([3], [True]))
    got = bc.value_targets(mpc, GAMMA)
    np.testing.assert_allclose(got[0], [GAMMA**2, GAMMA, 1.0], rtol=1e-6)
    train_split, val_split, info = bc.prepare(
        mpc, discrete=False, squash="tanh", discount=GAMMA, cfg=bc.BCConfig(val_fraction=0.5), seed=0
    )
    assert info["final_row_dropped"] and train_split.obs.shape[0] + val_split.obs.shape[0] == 5


def test_stored_actions_at_the_bounds_have_finite_density():
    actions = np.array([[1.0, -1.0], [0.5, 0.999], [0.0, -0.2]], np.float32)
    for clip in (1e-3, 1e-6):
        raw, share = bc.raw_actions(actions, discrete=False, squash="tanh", clip=clip)
        assert np.isfinite(raw).all() and share == pytest.approx(2 / 6 if clip == 1e-6 else 3 / 6)
        np.testing.assert_allclose(np.abs(raw[0]), np.arctanh(np.float64(np.float32(1 - clip))), rtol=1e-5)
        dist = TanhGaussian(mean=jnp.zeros((3, 2)), log_std=jnp.zeros((3, 2)))
        assert np.isfinite(np.asarray(dist.log_prob(jnp.asarray(raw)))).all()
    raw, share = bc.raw_actions(actions, discrete=False, squash="clip", clip=1e-3)
    np.testing.assert_array_equal(raw, actions)  # a clipped Gaussian's raw target is the action itself
    assert share == pytest.approx(2 / 6)
    ints, share = bc.raw_actions(np.array([0, 4, 2]), discrete=True, squash="tanh", clip=1e-3)
    assert ints.dtype == np.int32 and share == 0.0


def test_split_is_by_trajectory_and_seeded():
    a, b = bc.split_trajectories(20, 0.1, seed=3)
    assert len(b) == 2 and sorted(np.concatenate([a, b])) == list(range(20))
    np.testing.assert_array_equal(b, bc.split_trajectories(20, 0.1, seed=3)[1])
    assert len(bc.split_trajectories(3, 0.1, seed=0)[1]) == 1  # at least one held out
    with pytest.raises(ValueError, match="at least 2"):
        bc.split_trajectories(1, 0.1, seed=0)
    with pytest.raises(ValueError, match="bc.val_fraction"):
        bc.BCConfig(val_fraction=1.0).validate()
    with pytest.raises(ValueError, match="unknown BC preset 'huge'"):
        bc.BCConfig.preset("huge")


def scripted_set(path, *, discrete: bool, episodes: int = 24):
    """Optimal point_mass demonstrations: straight at the origin (continuous: 0.9 x the unit vector; discrete: the
    axis move that shrinks the larger coordinate), recorded with the env's own (jitted) step."""
    env = envs_mjx.make("point_mass", discrete=discrete)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    trajs = []
    for i in range(episodes):
        state = reset(jax.random.PRNGKey(i))
        obs, actions = [], []
        for _ in range(env.config.episode_length):
            x, y = np.asarray(state.obs)
            if discrete:
                action = np.int32((1 if x < 0 else 2) if abs(x) >= abs(y) else (3 if y < 0 else 4))
            else:
                action = (-0.9 * np.array([x, y]) / max(np.hypot(x, y), 1e-6)).astype(np.float32)
            obs.append(np.asarray(state.obs))
            actions.append(action)
            state = step(state, jnp.asarray(action))
            if float(state.done):
                break
        assert float(state.metrics["success"]) == 1.0
        trajs.append({"obs": np.stack(obs), "action": np.stack(actions)})
    tset = data.TrajectorySet.from_list(
        trajs, task="point_mass", success=[True] * episodes, generator={"kind": "scripted", "success_rate": 1.0}
    )
    return data.save(tset, path)


@pytest.mark.jit
@pytest.mark.parametrize("discrete", [False, True])
def test_bc_reaches_the_scripted_expert(tmp_path, discrete):
    sets = scripted_set(tmp_path / "set", discrete=discrete)
    env = {"discrete": discrete}
    summary = pretrain("point_mass", sets, tmp_path / "bc", preset="tiny", env=env, progress=False, eval_episodes=32)
    assert summary["eval"]["success_rate"] >= 0.9, summary["eval"]  # the expert succeeds every time
    assert 0.0 <= summary["eval_sampled"]["success_rate"] <= 1.0 and summary["eval_sampled"]["episodes"] == 32
    lines = [json.loads(line) for line in (tmp_path / "bc" / "metrics.jsonl").read_text().splitlines()]
    assert lines[-1]["val/best_loss"] < lines[0]["val/loss"]  # the held-out loss fell
    assert summary["data"]["trajectories"] == {"train": 22, "val": 2}
    policy = policy_format.load_policy(tmp_path / "bc")  # the run directory resolves to its policy.msgpack
    assert policy.meta["kind"] == "bc" and policy.meta["trajectories"]["fingerprint"] == data.fingerprint(
        data.load(sets)
    )
    assert json.loads((tmp_path / "bc" / "eval.json").read_text())["eval"] == summary["eval"]


def _bc_policy(tmp_path):
    """A saved (untrained) point_mass policy in the exported format, with non-trivial observation statistics."""
    cfg = train.make_config("point_mass", "sparse", "tiny")
    fns, _ = train.build(cfg)
    with jax.disable_jit(False):  # the orthogonal initialisers unjitted cost ~17 s; compiled ~1 s
        params = jax.jit(fns.static.network.init)(jax.random.PRNGKey(0), jnp.zeros(fns.static.obs.shape))
    stats = bc.set_statistics(jnp.asarray(np.random.default_rng(0).normal(size=(50, 2)), jnp.float32), cfg.a2c)
    policy = policy_format.Policy(cfg=cfg, params=params, obs_stats=stats, meta={"kind": "test"})
    return policy_format.save_policy(policy, tmp_path / "policy"), params, stats


def test_init_policy_mismatches_are_named(tmp_path):
    path, _, _ = _bc_policy(tmp_path)
    with pytest.raises(ValueError, match=r"policy is for task 'point_mass', this run's task is 'ant_target'"):
        train.build(train.make_config("ant_target", "sparse", "tiny", train={"init_policy": str(path)}))
    with pytest.raises(ValueError, match=r"takes observations \(2,\) float32, this run's task gives \(84, 84, 3\)"):
        cfg = train.make_config(
            "point_mass", "sparse", "tiny", train={"init_policy": str(path)}, env={"obs_type": "pixels"}
        )
        train.build(cfg)
    with pytest.raises(ValueError, match=r"policy_hidden_sizes=\(32, 32\) vs \(16,\)"):
        cfg = train.make_config(
            "point_mass", "sparse", "tiny", train={"init_policy": str(path)}, network={"policy_hidden_sizes": (16,)}
        )
        train.build(cfg)
    with pytest.raises(ValueError, match="no such policy file"):
        train.build(train.make_config("point_mass", "sparse", "tiny", train={"init_policy": str(tmp_path / "x")}))
    with pytest.raises(ValueError, match="method 'a2c' is A2C pre-trained"):
        train.build(train.make_config("point_mass", "a2c", "tiny"))
    assert "a2c" in methods.REWARDS


@pytest.mark.jit
def test_a2c_trains_from_a_saved_policy_and_starts_from_its_statistics(tmp_path):
    path, params, stats = _bc_policy(tmp_path)
    cfg = train.make_config("point_mass", "a2c", "tiny", train={"init_policy": str(path), "seeds": 2})
    fns, _ = train.build(cfg)
    state = fns.init(jax.random.PRNGKey(0))
    for seed in range(2):
        pairs = zip(jax.tree.leaves((state.params, state.obs_stats)), jax.tree.leaves((params, stats)), strict=True)
        for got, want in pairs:
            np.testing.assert_array_equal(np.asarray(got)[seed], np.asarray(want))
    assert float(state.obs_stats.count[0]) == 50.0  # the saved statistics, not an empty normaliser
    result = train.train(cfg, tmp_path / "run", progress=False)
    assert result.units >= cfg.total_steps
    line = result.metrics
    assert {"discounted_return", "recent/episodes", "recent/success_rate", "recent/discounted_return"} <= set(line)
    written = json.loads((tmp_path / "run" / "config.json").read_text())
    assert written["train"]["init_policy"] == str(path) and written["train"]["method"] == "a2c"


@pytest.mark.jit
def test_discounted_return_is_gamma_to_the_length(tmp_path):
    """With +1 at the goal only, an episode's discounted return is success * gamma^(T-1)."""
    cfg = train.make_config("point_mass", "sparse", "tiny", a2c={"num_envs": 16, "unroll_length": 60})
    fns, _ = train.build(cfg)
    state = jax.tree.map(lambda x: x[0], fns.init(jax.random.PRNGKey(1)))
    _, _, ends = fns.rollout(state, jax.random.PRNGKey(2))
    ended = np.asarray(ends.length) > 0
    assert ended.any()
    gamma = cfg.a2c.discount
    want = np.asarray(ends.success) * gamma ** (np.asarray(ends.length) - 1.0)
    np.testing.assert_allclose(np.asarray(ends.discounted_return)[ended], want[ended], rtol=1e-5)


def test_recent_window_against_numpy():
    """The ring buffer holds the last K finished episodes, in time-major order, whatever finishes per unroll."""
    rng = np.random.default_rng(0)
    size, history = 4, []
    recent = fresh_recent()
    recent = jax.tree.map(lambda x: x[:size] if x.ndim else x, recent)
    for _ in range(5):
        done = rng.random((3, 5)) < 0.4
        values = rng.normal(size=(3, 5)).astype(np.float32)
        zeros = np.zeros((3, 5), np.float32)
        ends = EpisodeEnds(
            sparse_return=jnp.asarray(values * done),
            dense_return=jnp.asarray(zeros),
            length=jnp.asarray(done.astype(np.int32) * 7),
            discounted_return=jnp.asarray(zeros),
            success=jnp.asarray(done.astype(np.float32)),
        )
        recent = push_recent(recent, ends, jnp.asarray(done.astype(np.float32)))
        history += list(values[done])
        count = len(history)
        assert int(recent.count) == count
        want = np.zeros(size, np.float32)
        for i in range(max(0, count - size), count):
            want[i % size] = history[i]
        np.testing.assert_allclose(np.asarray(recent.sparse_return), want, rtol=1e-6)


def test_pretrain_cli_refuses_bad_input_before_writing(tmp_path, capsys):
    sets = data.save(_set([3, 4, 5], [True, True, True]), tmp_path / "set")
    run = tmp_path / "bc"
    assert pretrain_cli.main(["--task", "ant_target", "--trajectories", str(sets), "--run-dir", str(run)]) == 2
    assert "the trajectory set is for task 'point_mass', not 'ant_target'" in capsys.readouterr().err
    argv = ["--task", "point_mass", "--trajectories", str(sets), "--run-dir", str(run), "--env.discrete", "true"]
    assert pretrain_cli.main(argv) == 2
    assert "discrete actions" in capsys.readouterr().err
    assert pretrain_cli.main(argv[:-2] + ["--bc.val-fraction", "2"]) == 2
    assert "bc.val_fraction" in capsys.readouterr().err
    # trajectories of one row each, that row the final state (s_0 only, no step): no (state, action) pair to clone
    final_only = data.save(_set([0, 0, 0, 0], [True] * 4, final_row=True), tmp_path / "final_only")
    assert pretrain_cli.main(["--task", "point_mass", "--trajectories", str(final_only), "--run-dir", str(run)]) == 2
    err = capsys.readouterr().err
    assert "the training split's 3 trajectories hold none" in err and "final state" in err and "1-1 rows" in err
    assert "Traceback" not in err
    assert not run.exists()


def test_episode_max_against_numpy():
    from sgd_jax.train.steps import _episode_max  # noqa: PLC0415 - the helper under test

    rng = np.random.default_rng(1)
    values = rng.integers(0, 5, size=(7, 3)).astype(np.float32)
    done = (rng.random((7, 3)) < 0.3).astype(np.float32)
    start = np.array([2.0, 0.0, 4.0], np.float32)
    carry, best = _episode_max(jnp.asarray(start), jnp.asarray(values), jnp.asarray(done))
    want_best, running = np.zeros_like(values), start.copy()
    for t in range(7):
        running = np.maximum(running, values[t])
        want_best[t] = running
        running = np.where(done[t] > 0, 0.0, running)
    np.testing.assert_array_equal(np.asarray(best), want_best)
    np.testing.assert_array_equal(np.asarray(carry), running)


@pytest.mark.parametrize("mode", ["auto", "refit"])
def test_a_run_from_a_saved_policy_keeps_its_statistics_unless_told_to_refit(tmp_path, mode):
    """`a2c.obs_stats="auto"` (the default) freezes a run started from a saved policy: refitting a clone's statistics
    from RL's states moves the clone with no gradient step (RESULTS.md); "refit" adds every batch."""
    path, _, stats = _bc_policy(tmp_path)
    cfg = train.make_config("point_mass", "a2c", "tiny", train={"init_policy": str(path)}, a2c={"obs_stats": mode})
    fns, reward_params = train.build(cfg)
    assert fns.static.cfg.a2c.obs_stats == ("freeze" if mode == "auto" else "refit")
    state, _ = fns.chunk(fns.init(jax.random.PRNGKey(0)), reward_params)
    count = np.asarray(state.obs_stats.count)
    if mode == "auto":
        np.testing.assert_array_equal(np.asarray(state.obs_stats.mean)[0], np.asarray(stats.mean))
        assert np.all(count == 50.0)
    else:
        assert np.all(count == 50.0 + cfg.updates_per_chunk * cfg.a2c.unroll_length * cfg.a2c.num_envs)
    fresh, _ = train.build(train.make_config("point_mass", "sparse", "tiny"))
    assert fresh.static.cfg.a2c.obs_stats == "refit"  # a fresh run has nothing to keep
