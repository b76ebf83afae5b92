"""The pixel path of the learners (issue 17): frames rendered on the device from a ball_maze set's stored states.

One jitted rollout of the state env and of the pixel env (same keys, same actions) makes both the set (states,
actions) and the frames the pixel env really showed; every test reads them. Tiny sizes: 6 trajectories of 12 steps,
a handful of iterations.
"""

from __future__ import annotations

import dataclasses
import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from _eager import unoptimized

import envs_mjx
from envs_mjx.spec import obs_spec
from sgd_jax import data as tj
from sgd_jax import methods, train
from sgd_jax import subgoals as sg
from sgd_jax.agents import bc
from sgd_jax.cli import pretrain as pretrain_cli
from sgd_jax.cli import subgoals as subgoals_cli
from sgd_jax.cli import value as value_cli
from sgd_jax.core.types import Transition
from sgd_jax.data import observations
from sgd_jax.methods import subgoal_rewards
from sgd_jax.train.steps import newest_frames

N, T, K = 6, 12, 4  # trajectories, steps, frame stack
TINY = ["--preset", "tiny", "--n-goals", "3", "--first-relabel", "4", "--relabel-every", "2", "--final-iterations",
        "2", "--iterations-per-chunk", "2", "--max-rounds", "2", "--conv-fc", "16", "--eval-batch", "4",
        "--batch-size", "4"]  # fmt: skip
SVDD_TINY = ["--svdd.iterations", "2", "--svdd.iterations-per-chunk", "2", "--svdd.batch-size", "8",
             "--svdd.conv-fc", "16", "--svdd.rep-dim", "4"]  # fmt: skip


@pytest.fixture(scope="module")
def envs():
    """ball_maze on states (what its sets store) and on pixels (what a pixel policy sees)."""
    return envs_mjx.make("ball_maze"), envs_mjx.make("ball_maze", obs_type="pixels")


@pytest.fixture(scope="module")
def rollout(envs):
    """(states [N, T, 6], the pixel env's frames [N, T, 84, 84, 3], actions [N, T]) of N real episodes' first T
    steps, the state env and the pixel env driven alike (the physics does not depend on obs_type)."""
    state_env, pixel_env = envs
    actions = jax.random.randint(jax.random.PRNGKey(1), (T, N), 0, 5, jnp.int32)
    keys = jax.random.split(jax.random.PRNGKey(0), N)

    def run(env):
        def body(s, a):
            nxt = jax.vmap(env.step)(s, a)
            return nxt, s.obs  # the observation the action was taken at

        return jax.lax.scan(body, jax.vmap(env.reset)(keys), actions)[1]

    with unoptimized(disable_jit=False):  # 12 steps of 6 envs: XLA's passes cost more than they save (38 -> 29 s
        # alone), whichever test asks first (a jit-marked one would compile with them)
        states, frames = jax.jit(lambda: (run(state_env), run(pixel_env)))()
    swap = lambda x: np.swapaxes(np.asarray(x), 0, 1)
    return swap(states), swap(frames), swap(actions)


@pytest.fixture(scope="module")
def pixel_set(rollout, tmp_path_factory):
    """The rollout as a saved ball_maze trajectory set of states (an RL layout: (s_t, a_t) pairs)."""
    states, _, actions = rollout
    tset = tj.TrajectorySet(
        fields={"obs": states.reshape(N * T, 6), "action": actions.reshape(N * T)},
        lengths=np.full(N, T),
        task="ball_maze",
        obs_spec={"shape": [6], "dtype": "float32", "kind": "state"},
    )
    return tj.save(tset, tmp_path_factory.mktemp("sets") / "ball_maze_tiny")


@pytest.fixture(scope="module")
def pixel_model(pixel_set, tmp_path_factory):
    """A sub-goal run on the set's rendered frames (`python -m sgd_jax.subgoals --obs pixels`), with u_psi."""
    run = tmp_path_factory.mktemp("runs") / "subgoals"
    argv = ["--trajectories", str(pixel_set), "--run-dir", str(run), "--obs", "pixels", "--quiet", *TINY, *SVDD_TINY]
    with jax.disable_jit(False):
        assert subgoals_cli.main(argv) == 0
    return run


def test_rendered_batch_equals_the_pixel_envs_own_observations(rollout, envs):
    states, frames, _ = rollout
    state_env, pixel_env = envs
    obs_fn = observations.for_env((6,), "ball_maze", pixel_env)
    assert obs_fn.shape == (84, 84, 3) and obs_fn.stored_shape == (6,) and obs_fn.dtype == np.uint8
    with jax.disable_jit(False):  # as the learners call it: inside their jitted steps
        rendered = np.asarray(jax.jit(obs_fn)(jnp.asarray(states)))  # [N, T, 84, 84, 3] in one batch
    assert rendered.dtype == np.uint8
    # plumbing: from the same state arrays, the learners' transform (batched, reshaped) draws exactly the frames of
    # the pixel env's own renderer, frame by frame
    with jax.disable_jit(False):
        direct = np.asarray(jax.jit(jax.vmap(jax.vmap(pixel_env.render_state_obs)))(jnp.asarray(states)))
    np.testing.assert_array_equal(rendered, direct)
    # against the frames the pixel env showed in its steps: the same pixels, up to float rounding at the uint8
    # quantisation (its states come from its own steps, not the state env's): the two programs may fuse
    # differently (on some CPUs 2 of 1.5M values differ by one level); anything more is a rendering difference
    diff = np.abs(rendered.astype(np.int16) - frames.astype(np.int16))
    assert diff.max() <= 1 and np.count_nonzero(diff) <= 1e-5 * diff.size, (diff.max(), np.count_nonzero(diff))
    assert len({f.tobytes() for f in frames.reshape(-1, 84 * 84 * 3)}) > N  # the ball moved: not one frame a start
    # A set of frames already needs no transform; a state env gives states as stored.
    assert observations.for_env((84, 84, 3), "ball_maze", pixel_env) is None
    assert observations.for_env((6,), "ball_maze", state_env) is None


def test_subgoal_discovery_on_pixels_saves_a_pixel_model(pixel_model):
    meta = json.loads((pixel_model / "model.json").read_text())
    assert meta["obs_shape"] == [84, 84, 3]
    assert meta["obs"]["type"] == "pixels" and meta["obs"]["rendered_from"] == "state"
    assert meta["obs"]["stored_shape"] == [6] and meta["obs"]["task"] == "ball_maze"
    assert json.loads((pixel_model / "config.json").read_text())["obs"]["type"] == "pixels"
    model = sg.load_model(pixel_model)
    assert model.obs_type == "pixels" and model.rendered and model.svdd is not None
    assert model.obs_mean is None  # images are not standardised (the tiny preset's standardize is off anyway)
    assert np.load(pixel_model / "labels.npy").shape == (N * T,)
    assert json.loads((pixel_model / "history.json").read_text())["rounds"] >= 1


def test_reward_on_a_stacked_pixel_env_reads_the_newest_frame(pixel_model, rollout, envs):
    states, frames, _ = rollout
    state_env, pixel_env = envs
    sections = {"train": {"frame_stack": K}, "env": {"obs_type": "pixels"}, "reward": {"model_dir": str(pixel_model)}}
    cfg = train.make_config("ball_maze", "subgoal_svdd", "tiny", **sections)
    reward_fn, params = methods.make_reward(cfg.method, cfg, pixel_env, **cfg.reward)

    def transition(obs, next_obs):
        b = obs.shape[:2]
        return Transition(
            obs=obs, action=jnp.zeros(b, jnp.int32), raw_action=jnp.zeros(b, jnp.int32), reward=jnp.zeros(b),
            done=jnp.zeros(b), truncation=jnp.zeros(b), next_obs=next_obs, info={"success": jnp.zeros(b)},
        )  # fmt: skip

    def stacks(f, noise):  # [T', N, 84, 84, 3 K]: older frames replaced by noise, the newest last
        older = jax.random.randint(jax.random.PRNGKey(noise), (*f.shape[:-1], 3 * (K - 1)), 0, 256).astype(f.dtype)
        return jnp.concatenate([older, f], axis=-1)

    f = jnp.swapaxes(jnp.asarray(frames), 0, 1)  # [T, N, ...] as an unroll
    fn = lambda p, tr: reward_fn(p, newest_frames(tr, K))  # what the training program's update does
    stacked = transition(stacks(f[:-1], 1), stacks(f[1:], 2))
    seen = newest_frames(stacked, K)
    np.testing.assert_array_equal(seen.obs, f[:-1])  # what the reward reads: the newest frame, exactly
    np.testing.assert_array_equal(seen.next_obs, f[1:])
    r1 = np.asarray(fn(params, stacked))
    r2 = np.asarray(fn(params, transition(stacks(f[:-1], 3), stacks(f[1:], 4))))
    assert r1.shape == (T - 1, N) and np.isfinite(r1).all()
    np.testing.assert_array_equal(r1, r2)  # the older frames do not matter
    single = reward_fn(params, transition(f[:-1], f[1:]))
    np.testing.assert_array_equal(r1, np.asarray(single))
    # The same model on the state env renders the states it is given exactly as it was trained: the same rewards.
    state_cfg = dataclasses.replace(cfg, env={})
    state_fn, state_params = methods.make_reward(cfg.method, state_cfg, state_env, **cfg.reward)
    s = jnp.swapaxes(jnp.asarray(states), 0, 1)
    np.testing.assert_array_equal(np.asarray(state_fn(state_params, transition(s[:-1], s[1:]))), r1)


def test_bc_on_pixels_stacks_rendered_frames(pixel_set, rollout, envs):
    _, frames, _ = rollout
    tset = tj.load(pixel_set)
    cfg = train.make_config("ball_maze", "sparse", "tiny", train={"frame_stack": K}, env={"obs_type": "pixels"})
    env = envs[1]
    from sgd_jax.train.network import policy_network
    from sgd_jax.train.pretrain import check_set, set_observations

    assert check_set(tset, cfg, env, obs_spec(env))  # a set of states serves the pixel env: discrete actions
    obs_fn = set_observations(tset, cfg, env)
    bc_cfg = bc.BCConfig.preset("tiny", iterations_per_chunk=2, batch_size=4, val_fraction=0.2)
    tr, val, info = bc.prepare(
        tset, discrete=True, squash="tanh", discount=0.99, cfg=bc_cfg, seed=0, frame_stack=K, obs_fn=obs_fn
    )
    assert info["obs"]["type"] == "pixels" and info["obs"]["frame_stack"] == K
    assert tr.obs.shape == (T * (N - 1), 6 * K)  # stacks of stored states; the frames are rendered batch by batch
    got = np.asarray(val.inputs()).reshape(T, 84, 84, K, 3)  # the one held-out trajectory, in order
    i = info["val_trajectories"][0]
    for t in range(T):
        want = [frames[i, max(t - (K - 1 - j), 0)] for j in range(K)]  # t < K: the first frame repeated
        np.testing.assert_array_equal(np.moveaxis(got[t], 2, 0), np.stack(want))
    network, spec = policy_network(cfg, env)
    assert spec.shape == (84, 84, 3 * K) and tr.input_spec == spec  # what the policy sees, stacked frames
    learner = bc.make_learner(tr, val, network=network, a2c_cfg=cfg.a2c, cfg=bc_cfg)
    with jax.disable_jit(False):  # the orthogonal initialisers unjitted cost many seconds
        state = learner.init(jax.random.PRNGKey(0))
        losses = jax.jit(functools.partial(bc.evaluate_split, network=network, a2c_cfg=cfg.a2c, cfg=bc_cfg))
        held_out = losses(state.params, state.obs_stats, val)
    assert np.isfinite(float(held_out["loss"])) and float(held_out["nll"]) > 0


def test_value_on_pixels_learns_from_rendered_frames(pixel_set, envs):
    from sgd_jax.agents import value
    from sgd_jax.train.value import check_set

    tset = tj.load(pixel_set)
    pixel_env = envs[1]
    obs_fn = check_set(tset, "ball_maze", obs_spec(pixel_env), pixel_env, {"obs_type": "pixels"})
    value_cfg = value.ValueConfig.preset("tiny", batch_size=4, val_fraction=0.2)
    tr, val, info = value.prepare(tset, discount=0.99, cfg=value_cfg, seed=0, obs_fn=obs_fn)
    assert info["obs"]["type"] == "pixels" and tr.obs.shape == (T * (N - 1), 6)
    network = value.make_network(value_cfg, obs_fn.shape)
    init = functools.partial(value.init_state, network=network, optimizer=optax.adam(1e-3), cfg=value_cfg)
    with jax.disable_jit(False):
        state = jax.jit(init)(jax.random.PRNGKey(0), tr)
        prediction = value.predict(network, state.params, state.obs_stats, val.obs, value_cfg, val.obs_fn)
        direct = value.predict(network, state.params, state.obs_stats, val.inputs(), value_cfg)  # frames given
    assert prediction.shape == (T,) and np.isfinite(prediction).all()
    np.testing.assert_allclose(prediction, direct, rtol=1e-5, atol=1e-6)


def test_bad_input_names_the_problem(tmp_path, capsys, pixel_model):
    point = tj.TrajectorySet(
        fields={"obs": np.zeros((8, 2), np.float32), "action": np.zeros((8, 2), np.float32)},
        lengths=np.full(2, 4),
        task="point_mass",
    )
    point_dir = tj.save(point, tmp_path / "point")
    run = tmp_path / "run"
    cases = [
        (subgoals_cli.main, ["--trajectories", str(point_dir), "--run-dir", str(run), "--obs", "pixels"],
         "task 'point_mass' cannot render pixel observations from its stored states"),
        (value_cli.main, ["--task", "point_mass", "--trajectories", str(point_dir), "--run-dir", str(run), "--obs",
                          "pixels"], "'point_mass' cannot render its frames from the stored states"),
        (pretrain_cli.main, ["--task", "ant_target", "--trajectories", str(point_dir), "--run-dir", str(run),
                             "--obs", "pixels"], "task 'ant_target' has one kind of observation"),
        (pretrain_cli.main, ["--task", "ball_maze", "--trajectories", str(point_dir), "--run-dir", str(run),
                             "--obs", "pixels", "--env.obs_type", "state"], "--obs pixels and --env.obs_type state"),
    ]  # fmt: skip
    for main, argv, words in cases:
        capsys.readouterr()
        assert main(argv) == 2, argv
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], lines
    assert not run.exists()
    # The reward refuses a model whose observations the env cannot give, naming both sides and the fix.
    model = sg.load_model(pixel_model)
    pixel_env, state_env = envs_mjx.make("ball_maze", obs_type="pixels"), envs_mjx.make("ball_maze")
    state_model = dataclasses.replace(model, obs_shape=(6,), obs=None)
    with pytest.raises(
        ValueError, match=r"takes observations \(6,\) \(state\), the task gives \(84, 84, 3\).*--obs pixels"
    ):
        subgoal_rewards.model_inputs(state_model, pixel_env, task="ball_maze")
    stacked = dataclasses.replace(model, obs_shape=(84, 84, 3 * K))
    with pytest.raises(ValueError, match=r"newest of the policy's 4 stacked frames.*stacked frames cannot shape it"):
        subgoal_rewards.model_inputs(stacked, pixel_env, task="ball_maze", frame_stack=K)
    own_frames = dataclasses.replace(model, obs={"type": "pixels", "rendered_from": None})
    with pytest.raises(ValueError, match="--env.obs_type pixels"):
        subgoal_rewards.model_inputs(own_frames, state_env, task="ball_maze")
    assert subgoal_rewards.model_inputs(model, pixel_env, task="ball_maze", frame_stack=K) is None
    assert subgoal_rewards.model_inputs(model, state_env, task="ball_maze").shape == (84, 84, 3)


def test_the_pipeline_carries_pixels_to_the_subgoal_stage():
    from sgd_jax.pipeline.learn import LearnConfig

    pixels = LearnConfig(task="ball_maze", trajectories="sets/x", n_goals=4, env={"obs_type": "pixels"})
    settings = pixels.stage_settings()
    assert settings["subgoals"]["obs"] == "pixels" and settings["subgoals"]["env"] == {"obs_type": "pixels"}
    assert settings["bc"]["env"] == {"obs_type": "pixels"}  # BC renders from the same env options
    state = LearnConfig(task="ball_maze", trajectories="sets/x", n_goals=4).stage_settings()
    assert "obs" not in state["subgoals"] and "env" not in state["subgoals"]  # state stages keep their keys
