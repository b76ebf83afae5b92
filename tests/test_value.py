"""The value baselines: V_hat (sgd_jax.agents.value, sgd_jax.train.value, `python -m sgd_jax.value`), and the methods
`value_reward` (THOR's K = infinity) and `aggrevated` (K = 1) with the A2C loss's method-chosen policy advantages.

V_hat here is linear (`hidden_sizes=()`), so by hand: V(s) = clip((s - mean) / std, +-obs_clip) . w + b.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_bc import _bc_policy

from sgd_jax import data, methods, train
from sgd_jax.agents import a2c, value
from sgd_jax.agents.value_model import ValueModel, load_model, reward_params_of, save_model
from sgd_jax.cli import train as train_cli
from sgd_jax.cli import value as value_cli
from sgd_jax.core import Transition
from sgd_jax.methods import value_rewards
from sgd_jax.train.steps import _policy_advantage
from sgd_jax.train.value import fit_value

GAMMA = 0.9
LINEAR = value.ValueConfig(hidden_sizes=())


def _set(lengths, success, *, final_row=False, obs_dim=2, seed=None):
    rng = np.random.default_rng(seed)
    trajs = []
    for i, n in enumerate(lengths):
        rows = n + (1 if final_row else 0)
        obs = rng.normal(size=(rows, obs_dim)) if seed is not None else np.full((rows, obs_dim), float(i))
        trajs.append({"obs": obs.astype(np.float32), "action": np.zeros((rows, 2), np.float32)})
    extra = {"rows": "T + 1 per trajectory: states s_0..s_T; action[T] is padding"} if final_row else {}
    return data.TrajectorySet.from_list(trajs, task="point_mass", success=success, extra=extra)


def _linear_model(w, b, stats_obs, *, gamma=GAMMA, obs_dim=2, task="point_mass") -> ValueModel:
    stats = value.fit_statistics(jnp.asarray(stats_obs, jnp.float32), LINEAR)
    params = {"params": {"Dense_0": {"kernel": jnp.asarray(w, jnp.float32)[:, None], "bias": jnp.float32([b])}}}
    return ValueModel(cfg=LINEAR, task=task, obs_shape=(obs_dim,), gamma=gamma, params=params, obs_stats=stats)


def _numpy_value(model: ValueModel, obs: np.ndarray) -> np.ndarray:
    s = model.obs_stats
    std = np.sqrt(np.maximum(np.asarray(s.m2) / float(s.count), 1e-6))
    x = np.clip((obs - np.asarray(s.mean)) / std, -LINEAR.obs_clip, LINEAR.obs_clip)
    v = x @ np.asarray(model.params["params"]["Dense_0"]["kernel"])[:, 0] + float(
        model.params["params"]["Dense_0"]["bias"][0]
    )
    return np.where(np.isfinite(obs).all(-1), v, 0.0)


# ------------------------------------------------------------------------------------------------------------------
# V_hat's targets and errors


def test_targets_by_hand():
    """A success of 3 steps, a failure of 2, a success of 1 step: gamma^(T-1-t), zeros, [1]; steps count from 0."""
    want = {0: [GAMMA**2, GAMMA, 1.0], 1: [0.0, 0.0], 2: [1.0]}
    for final_row in (False, True):  # an MPC-layout set's final row (the state reached) is no step
        tset = _set([3, 2, 1], [True, False, True], final_row=final_row)
        rows, targets = value.trajectory_rows(tset, GAMMA)
        assert [len(r) for r in rows] == [3, 2, 1]
        for i, w in want.items():
            np.testing.assert_allclose(targets[i], w, rtol=1e-6)
        train_split, val_split, info = value.prepare(tset, discount=GAMMA, cfg=value.ValueConfig(), seed=0)
        assert info["final_row_dropped"] is final_row and len(info["val_trajectories"]) == 1
        for split, ids in ((train_split, sorted(set(range(3)) - set(info["val_trajectories"]))), (val_split, None)):
            ids = ids if ids is not None else info["val_trajectories"]
            np.testing.assert_allclose(np.asarray(split.target), np.concatenate([want[i] for i in ids]), rtol=1e-6)
            np.testing.assert_array_equal(
                np.asarray(split.step), np.concatenate([np.arange(len(want[i])) for i in ids])
            )
            np.testing.assert_array_equal(
                np.asarray(split.obs)[:, 0], np.concatenate([[i] * len(want[i]) for i in ids])
            )
    # The held-out trajectories are behaviour cloning's (same seed, same val_fraction).
    from sgd_jax.agents import bc  # noqa: PLC0415

    assert info["val_trajectories"] == list(bc.split_trajectories(3, 0.1, seed=0)[1])


def test_error_by_step_bins_double():
    step = np.array([0, 0, 1, 2, 3, 4, 7, 8])
    target = np.array([1.0, 0.0, 0.5, 0.5, 0.5, 0.2, 0.2, 0.1])
    prediction = target + np.array([0.5, -0.5, 0.1, 0.2, -0.2, 0.0, 0.4, 0.3])
    out = value.error_by_step(prediction, target, step)
    assert [b["steps"] for b in out["by_step"]] == [[0, 0], [1, 1], [2, 3], [4, 7], [8, 15]]
    assert out["start"]["states"] == 2 and out["start"]["mae"] == pytest.approx(0.5)
    assert out["start"]["bias"] == pytest.approx(0.0) and out["start"]["target_std"] == pytest.approx(0.5)
    assert out["by_step"][2]["rmse"] == pytest.approx(0.2) and out["by_step"][3]["mae"] == pytest.approx(0.2)
    assert out["overall"]["states"] == 8


# ------------------------------------------------------------------------------------------------------------------
# The methods' per-step terms


def _batch() -> tuple[Transition, np.ndarray, np.ndarray]:
    """[T=4, B=2]: env 0 succeeds at t=1 and is truncated by the time limit at t=3; env 1 fails at t=2 (NaN state)."""
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(4, 2, 2)).astype(np.float32)
    next_obs = rng.normal(size=(4, 2, 2)).astype(np.float32)
    done, trunc, reward = (np.zeros((4, 2), np.float32) for _ in range(3))
    done[1, 0] = reward[1, 0] = 1.0  # success
    done[3, 0] = trunc[3, 0] = 1.0  # time limit: bootstrap V_hat of the real last observation
    done[2, 1] = 1.0  # failure
    next_obs[2, 1] = np.nan
    tr = Transition(
        obs=jnp.asarray(obs),
        action=jnp.zeros((4, 2, 2)),
        raw_action=jnp.zeros((4, 2, 2)),
        reward=jnp.asarray(reward),
        done=jnp.asarray(done),
        truncation=jnp.asarray(trunc),
        next_obs=jnp.asarray(next_obs),
        info={"success": jnp.asarray(reward)},
    )
    return tr, obs, next_obs


def test_one_step_terms_against_numpy():
    tr, obs, next_obs = _batch()
    model = _linear_model([0.7, -1.3], 0.25, np.random.default_rng(0).normal(1.0, 2.0, size=(64, 2)))
    v, v_next = _numpy_value(model, obs), _numpy_value(model, next_obs)
    terminal = (np.asarray(tr.done) > 0) & ~(np.asarray(tr.truncation) > 0)
    want = np.asarray(tr.reward) + GAMMA * np.where(terminal, 0.0, v_next) - v
    assert terminal.sum() == 2 and want[3, 0] == pytest.approx(GAMMA * v_next[3, 0] - v[3, 0])
    params = reward_params_of(model)
    shaped = value_rewards.make_value_reward(model, GAMMA)
    expert = value_rewards.make_aggrevated(model, GAMMA)
    np.testing.assert_allclose(np.asarray(shaped(params, tr)), want, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(expert(params, tr)), np.asarray(tr.reward))  # the critic's reward
    np.testing.assert_allclose(np.asarray(expert.advantage(params, tr)), want, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(_policy_advantage(expert, params, tr)), want, rtol=1e-5, atol=1e-6)
    assert _policy_advantage(shaped, params, tr) is None and not hasattr(shaped, "advantage")
    for fn in (shaped, expert):
        diag = fn.diagnostics(params, tr)
        np.testing.assert_allclose(np.asarray(diag["value"]), v, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(diag["one_step_advantage"]), want, rtol=1e-5, atol=1e-6)


def test_the_loss_takes_the_methods_policy_advantages():
    """The policy term uses the method's advantages; the value term keeps GAE's targets; None changes nothing."""
    rng = np.random.default_rng(1)
    logits = jnp.asarray(rng.normal(size=(4, 2, 5)), jnp.float32)
    output = a2c.networks.NetworkOutput(dist=a2c.networks.Categorical(logits=logits), value=jnp.zeros((4, 2)))
    actions = jnp.asarray(rng.integers(0, 5, size=(4, 2)), jnp.int32)
    gae, targets, mine = (jnp.asarray(rng.normal(size=(4, 2)), jnp.float32) for _ in range(3))
    cfg, key = a2c.A2CConfig(entropy_coef=0.0), jax.random.PRNGKey(0)
    base = a2c.loss_terms(output, actions, gae, targets, key, cfg)
    same = a2c.loss_terms(output, actions, gae, targets, key, cfg, policy_advantages=None)
    assert float(base.total) == float(same.total)
    got = a2c.loss_terms(output, actions, gae, targets, key, cfg, policy_advantages=mine)
    logp = np.asarray(output.dist.log_prob(actions))
    assert float(got.policy) == pytest.approx(-np.mean(np.asarray(mine) * logp), rel=1e-5)
    assert float(got.value) == float(base.value)


# ------------------------------------------------------------------------------------------------------------------
# The factories, training, the model file and the command line


def test_factories_refuse_what_does_not_fit(tmp_path):
    model_dir = tmp_path / "v"
    save_model(model_dir, _linear_model([1.0, 0.0], 0.0, np.zeros((4, 2)), gamma=0.99))
    policy, _, _ = _bc_policy(tmp_path)
    env = train.make_env("point_mass", {})
    for method in ("value_reward", "aggrevated"):
        cfg = train.make_config("point_mass", method, "tiny", train={"init_policy": str(policy)})
        with pytest.raises(ValueError, match="needs --reward-kw model_dir=RUN"):
            methods.make_reward(method, cfg, env)
        with pytest.raises(ValueError, match="unknown reward option"):
            methods.make_reward(method, cfg, env, model_dir=str(model_dir), bogus=1)
        with pytest.raises(ValueError, match="value.json: no such file"):
            methods.make_reward(method, cfg, env, model_dir=str(tmp_path))
        with pytest.raises(ValueError, match=r"gamma=0.99, this run has a2c.discount=0.9"):
            other = train.make_config(
                "point_mass", method, "tiny", train={"init_policy": str(policy)}, a2c={"discount": 0.9}
            )
            methods.make_reward(method, other, env, model_dir=str(model_dir))
        with pytest.raises(ValueError, match="--init-policy RUN"):
            methods.make_reward(method, train.make_config("point_mass", method, "tiny"), env, model_dir=str(model_dir))
        reward_fn, params = methods.make_reward(method, cfg, env, model_dir=str(model_dir))
        assert set(params) == {"params", "obs_stats"} and hasattr(reward_fn, "advantage") == (method == "aggrevated")
    loaded = load_model(model_dir)
    assert loaded.gamma == 0.99 and loaded.task == "point_mass" and loaded.obs_shape == (2,)


@pytest.mark.jit
def test_fit_value_writes_a_model_and_its_errors_by_step(tmp_path):
    tset = _set([5, 8, 3, 6, 7, 4, 9, 5, 6, 8], [True, False] * 5, seed=0)
    sets = data.save(tset, tmp_path / "set")
    summary = fit_value("point_mass", sets, tmp_path / "v", preset="tiny", discount=GAMMA, progress=False)
    model = load_model(tmp_path / "v")
    assert model.gamma == GAMMA and model.meta["trajectories"]["fingerprint"] == data.fingerprint(tset)
    written = json.loads((tmp_path / "v" / "eval.json").read_text())
    assert written["held_out"] == summary["held_out"] and written["held_out"]["start"]["states"] == 1
    assert written["held_out"]["by_step"][0]["steps"] == [0, 0] and written["train_start"]["states"] == 9
    lines = [json.loads(line) for line in (tmp_path / "v" / "metrics.jsonl").read_text().splitlines()]
    assert {"val/loss", "val/start_mae", "train/loss"} <= set(lines[0])


@pytest.mark.jit
@pytest.mark.parametrize("method", ["value_reward", "aggrevated"])
def test_methods_train_from_a_saved_policy(tmp_path, method):
    policy, params, _ = _bc_policy(tmp_path)
    save_model(
        tmp_path / "v", _linear_model([0.3, -0.2], 0.1, np.random.default_rng(0).normal(size=(32, 2)), gamma=0.99)
    )
    reward = {"model_dir": str(tmp_path / "v")}
    cfg = train.make_config("point_mass", method, "tiny", train={"init_policy": str(policy)}, reward=reward)
    fns, reward_params = train.build(cfg)
    state = fns.init(jax.random.PRNGKey(0))
    for got, want in zip(jax.tree.leaves(state.params), jax.tree.leaves(params), strict=True):
        np.testing.assert_array_equal(np.asarray(got)[0], np.asarray(want))
    result = train.train(cfg, tmp_path / "run", progress=False)
    assert result.units >= cfg.total_steps
    line = result.metrics
    assert {"shaping/value", "shaping/one_step_advantage", "loss/policy"} <= set(line)
    assert ("policy_advantage_mean" in line) == (method == "aggrevated")
    assert all(np.isfinite(v) for k, v in line.items() if isinstance(v, float))


def test_value_cli_refuses_bad_input_before_writing(tmp_path, capsys):
    sets = data.save(_set([3, 4, 5], [True, False, True]), tmp_path / "set")
    run = tmp_path / "v"
    base = ["--trajectories", str(sets), "--run-dir", str(run)]
    cases = [
        (["--task", "ant_target", *base], "the trajectory set is for task 'point_mass', not 'ant_target'"),
        (["--task", "point_mass", *base, "--value.val-fraction", "2"], "value.val_fraction"),
        (["--task", "point_mass", *base, "--discount", "1.5"], "discount must be in [0, 1]"),
        (["--task", "point_mass", *base, "--value.hidden-sizes", "0"], "value.hidden_sizes"),
        (["--task", "point_mass", *base, "--env.obs_type", "pixels"], "the task's env gives (84, 84, 3)"),
        (["--task", "nope", *base], "nope"),
    ]
    for argv, words in cases:
        capsys.readouterr()
        assert value_cli.main(argv) == 2, argv
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], lines
    assert not run.exists()
    # The README's command lines parse (nothing runs).
    readme = "--task ant_target --trajectories sets/ant_target --run-dir runs/value-ant_target"
    value_cli.build_parser("ant_target").parse_args(readme.split())
    for method in ("value_reward", "aggrevated"):
        argv = f"--task ant_target --method {method} --reward-kw model_dir=runs/v --init-policy runs/bc --seeds 3"
        train_cli.build_parser("ant_target").parse_args(argv.split())


@pytest.mark.jit  # eager flax convolutions are slow on a CPU
def test_space_to_depth_value_torso_is_the_same_model(tmp_path):
    """`ValueConfig.space_to_depth`: V_hat's A3C conv torso as stride-1 convolutions of pixel blocks holds the same
    parameters and gives the same values (a frame and a stack of 4); a model saved under one setting loads under the
    other, and a value stage's key leaves the setting out."""
    from sgd_jax.pipeline import stages

    rng = np.random.default_rng(0)
    for channels in (3, 12):
        frames = jnp.asarray(rng.integers(0, 256, (3, 84, 84, channels)), jnp.uint8)
        plain, blocks = (value.make_network(value.ValueConfig(space_to_depth=on), (84, 84, channels)) for on in (0, 1))
        assert (plain.space_to_depth, blocks.space_to_depth) == (False, True)
        params = jax.jit(plain.init)(jax.random.PRNGKey(1), frames[0])
        same = jax.tree.map(np.array_equal, params, jax.jit(blocks.init)(jax.random.PRNGKey(1), frames[0]))
        assert all(jax.tree.leaves(same)) and "bias" in params["params"]["A3CTorso_0"]["Conv_0"]
        params = jax.tree.map(lambda x: x + 0.01 * jnp.sign(x + 0.5), params)  # non-zero biases
        a, b = jax.jit(plain.apply)(params, frames), jax.jit(blocks.apply)(params, frames)
        assert a.shape == (3,) and float(jnp.std(a)) > 0
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-5, atol=1e-5)
    on = value.ValueConfig(space_to_depth=True)
    stats = value.fit_statistics(jnp.zeros((2, 84, 84, 12), jnp.uint8), on)
    save_model(tmp_path / "v", ValueModel(cfg=on, task="ball_maze", obs_shape=(84, 84, 12), gamma=GAMMA,
                                          params=params, obs_stats=stats))  # fmt: skip
    meta = json.loads((tmp_path / "v" / "value.json").read_text())
    meta["value"].pop("space_to_depth")  # a model saved before the setting existed
    (tmp_path / "v" / "value.json").write_text(json.dumps(meta))
    loaded = load_model(tmp_path / "v")
    assert loaded.cfg.space_to_depth is None
    assert value.make_network(loaded.cfg, loaded.obs_shape).space_to_depth == (jax.default_backend() != "cpu")
    resolved = stages._resolved("value", {"task": "ball_maze", "preset": "tiny", "value": {"space_to_depth": True}})
    assert "space_to_depth" not in resolved["value"] and "hidden_sizes" in resolved["value"]
