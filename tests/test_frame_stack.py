"""FrameStackWrapper: the last k observations, newest last, restarted at every real reset (against NumPy)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from envs_mjx.wrappers import FrameStackWrapper, push_frame, stack_frames, wrap_for_training


def test_stack_and_push_by_hand():
    first = jnp.array([[1.0, 2.0]])
    stack = stack_frames(first, 3)
    np.testing.assert_array_equal(stack, [[1, 2, 1, 2, 1, 2]])
    np.testing.assert_array_equal(push_frame(stack, jnp.array([[7.0, 8.0]])), [[1, 2, 1, 2, 7, 8]])
    with pytest.raises(ValueError, match="frame_stack must be >= 1"):
        FrameStackWrapper(wrap_for_training(envs_mjx.make("point_mass")), 0)


@pytest.mark.jit
def test_stack_shifts_and_restarts_at_real_resets_against_numpy():
    k, envs, steps = 3, 4, 12
    task = envs_mjx.make("point_mass", episode_length=4)  # truncations every 4 steps, and some successes
    plain = wrap_for_training(task, reset_mode="fresh")
    stacked = wrap_for_training(task, reset_mode="fresh", frame_stack=k)
    keys = jax.random.split(jax.random.PRNGKey(3), envs)
    actions = jax.random.uniform(jax.random.PRNGKey(4), (steps, envs, 2), minval=-1.0, maxval=1.0)

    def run(env):
        def body(state, action):
            state = env.step(state, action)
            return state, (state.obs, state.info["final_obs"], state.done)

        state = env.reset(keys)
        return state.obs, jax.lax.scan(body, state, actions)[1]

    first, (obs, final, done) = jax.jit(lambda: run(plain))()
    first_k, (obs_k, final_k, done_k) = jax.jit(lambda: run(stacked))()
    np.testing.assert_array_equal(done, done_k)  # the stack changes nothing below it
    assert done.any() and not done.all()

    expect = np.concatenate([np.asarray(first)] * k, axis=-1)  # the NumPy reference
    np.testing.assert_array_equal(first_k, expect)
    c = first.shape[-1]
    for t in range(steps):
        pushed_final = np.concatenate([expect[:, c:], np.asarray(final[t])], axis=-1)
        pushed = np.concatenate([expect[:, c:], np.asarray(obs[t])], axis=-1)
        restarted = np.concatenate([np.asarray(obs[t])] * k, axis=-1)
        expect = np.where(np.asarray(done[t])[:, None], restarted, pushed)
        np.testing.assert_allclose(final_k[t], pushed_final, rtol=0, atol=0)
        np.testing.assert_allclose(obs_k[t], expect, rtol=0, atol=0)
        for i in np.flatnonzero(done[t]):  # right after a reset, nothing of the old episode is in the stack
            assert np.all(obs_k[t][i] == np.tile(obs[t][i], k))


def test_bc_stacks_a_sets_frames_like_the_wrapper():
    from sgd_jax.agents.bc import stacked_obs

    obs = np.arange(10, dtype=np.float32).reshape(5, 2)  # one trajectory of 5 rows, 2 features
    got = stacked_obs(obs, np.arange(5), 3)
    expect = [np.concatenate([obs[max(t - 2, 0)], obs[max(t - 1, 0)], obs[t]]) for t in range(5)]
    np.testing.assert_array_equal(got, expect)
    np.testing.assert_array_equal(stacked_obs(obs, np.arange(5), 1), obs)


@pytest.mark.jit
def test_training_with_a_stack_the_reward_sees_the_newest_frame(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_subgoal_rewards import _point_mass_model  # noqa: PLC0415

    from sgd_jax import train

    _point_mass_model(tmp_path / "model")  # a classifier of single [x, y] observations
    cfg = train.make_config(
        "point_mass", "subgoal_svdd", "tiny", train={"frame_stack": 3}, reward={"model_dir": str(tmp_path / "model")},
        env={"episode_length": 5},
    )  # fmt: skip
    fns, _ = train.build(cfg)
    assert fns.static.obs.shape == (6,)  # the policy's input: 3 frames of 2
    line = train.train(cfg, tmp_path / "run", progress=False).metrics  # the reward's shape check would refuse (6,)
    assert line["episodes"] > 0 and 0.0 <= line["shaping/potential"]
    keys = jax.random.split(jax.random.PRNGKey(0), cfg.seeds)
    state = train.train(cfg, tmp_path / "run", resume=True, progress=False).state
    res = fns.evaluate_fn(state.params, state.obs_stats, keys)  # evaluation stacks frames too
    assert res.success.shape == (cfg.seeds, cfg.eval_episodes)


def test_init_policy_with_another_frame_stack_is_refused(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_bc import _bc_policy  # noqa: PLC0415

    from sgd_jax import train

    path, _, _ = _bc_policy(tmp_path)  # a policy of single point_mass observations
    cfg = train.make_config("point_mass", "a2c", "tiny", train={"init_policy": str(path), "frame_stack": 2})
    with pytest.raises(ValueError, match="stack of 1 frames, this run has frame_stack 2"):
        train.build(cfg)
