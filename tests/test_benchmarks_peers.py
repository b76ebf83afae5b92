"""The benchmarks' peer helpers: the compile counter that proves a timed span did not compile, the dense-reward
wrapper that hands brax PPO our dense reward, the shared evaluator of `time_to_return.py`, and the work statement."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import _brax_compat  # noqa: E402
import time_to_return  # noqa: E402
import train_throughput  # noqa: E402
from _common import CompileLog  # noqa: E402

from sgd_jax import train  # noqa: E402


@pytest.mark.jit
def test_compile_log_counts_a_compile_and_none_for_a_cached_call():
    fn = jax.jit(lambda x: jnp.sin(x) * 3.0 + 1.0)
    x, y = jnp.ones((3,)), jnp.ones((5,))
    with CompileLog() as outer:
        with CompileLog() as log:
            jax.block_until_ready(fn(x))
            first = log.cut()
            jax.block_until_ready(fn(x))
            cached = log.cut()
            jax.block_until_ready(fn(y))  # a new shape compiles again
            new_shape = log.cut()
    assert first["backend_compiles"] == 1 and first["traces"] >= 1 and first["compile_s"] > 0
    assert "jit(<lambda>)" in first["compiled"]
    assert cached == {"backend_compiles": 0, "traces": 0, "lowerings": 0, "compile_s": 0.0, "compiled": {}}
    assert new_shape["backend_compiles"] == 1
    assert log.total["backend_compiles"] == 2 and outer.total["backend_compiles"] == 2  # nested logs both count
    with CompileLog() as after:  # a closed log no longer counts
        jax.block_until_ready(jax.jit(lambda v: v - 2.0)(x))
    assert log.total["backend_compiles"] == 2 and after.total["backend_compiles"] == 1


def test_dense_reward_wrapper_hands_the_dense_reward():
    task = train.make_env("point_mass", {})
    env = _brax_compat.DenseReward(task)
    state = env.reset(jax.random.PRNGKey(0))
    assert float(state.reward) == float(state.metrics["dense_reward"]) == 0.0
    action = -state.obs[:2] / jnp.linalg.norm(state.obs[:2])  # straight toward the goal: progress > 0
    raw = task.step(task.reset(jax.random.PRNGKey(0)), action)
    state = env.step(state, action)
    assert float(raw.reward) == 0.0 and float(raw.metrics["dense_reward"]) > 0  # sparse 0, dense positive
    np.testing.assert_array_equal(state.reward, raw.metrics["dense_reward"])
    np.testing.assert_array_equal(state.obs, raw.obs)
    assert float(state.done) == float(raw.done) and env.config.episode_length == task.config.episode_length


@pytest.mark.jit
def test_shared_evaluator_sums_the_dense_reward_of_each_episode():
    task = train.make_env("point_mass", {"episode_length": 12})
    evaluator = time_to_return.Evaluator(task, episodes=3, seed=4)

    def act(params, obs):
        return params * jnp.ones((obs.shape[0], task.action_size))

    scores = evaluator(act, jnp.float32(-0.5))
    returns = scores["return"]
    assert returns.shape == (3,) and scores["success"].shape == (3,)
    again = evaluator(act, jnp.float32(-0.5))
    np.testing.assert_array_equal(returns, again["return"])  # same starts every evaluation
    keys = jax.random.split(jax.random.PRNGKey(4), 3)
    for i, expected in enumerate(returns):
        state, total, alive, success = task.reset(keys[i]), 0.0, True, 0.0
        for _ in range(12):
            state = task.step(state, jnp.full((task.action_size,), -0.5))
            total += float(state.metrics["dense_reward"]) if alive else 0.0
            success = max(success, float(state.metrics["success"] > 0)) if alive else success
            alive = alive and float(state.done) == 0.0
        assert expected == pytest.approx(total, rel=1e-5, abs=1e-6)
        assert scores["success"][i] == success


def test_time_to_success_is_the_first_point_that_reaches_each_rate():
    curve = time_to_return.Curve(evaluator=None, compiles=None)
    for steps, ret, rate in ((0, 500.0, 0.0), (10, 450.0, 0.6), (20, 420.0, 0.95)):
        curve.points.append(
            {"env_steps": steps, "wall_s_incl_compile": steps + 1.0, "wall_s_excl_compile": steps + 0.5,
             "return": ret, "success_rate": rate}
        )  # fmt: skip
    out = curve.summary([400.0, 600.0], [0.5, 0.9, 0.99])
    assert out["time_to_target"]["400"]["env_steps"] == 0 and out["time_to_target"]["600"] is None
    assert out["time_to_success"]["0.5"]["env_steps"] == 10 and out["time_to_success"]["0.9"]["env_steps"] == 20
    assert out["time_to_success"]["0.99"] is None


def test_work_per_env_step_follows_the_settings():
    cfg = train_throughput.a2c_config("ant_target", 4096, 5, 20, "pool")
    work = train_throughput.work_per_env_step(cfg, _brax_compat.PPOSettings(num_envs=4096, unroll_length=5))
    assert work["env_steps"] == 2048 * 5 * 32 == 327_680
    assert work["brax_ppo"]["gradient_steps"] == 32 * 4 == 128
    assert work["brax_ppo"]["transitions_per_gradient_step"] == 10_240
    assert work["a2c"]["gradient_steps"] == 16 and work["a2c"]["transitions_per_gradient_step"] == 20_480
    small = train_throughput.work_per_env_step(
        train_throughput.a2c_config("ant_target", 64, 10, 20, "pool"), _brax_compat.PPOSettings(64, 10)
    )
    assert small["env_steps"] == 32 * 10 * 32 and small["a2c"]["gradient_steps"] == 16


@pytest.mark.jit(optimized=False)
def test_update_profile_times_every_part_without_compiling_in_a_timed_call(tmp_path):
    import json

    import update_profile

    out = tmp_path / "profile.json"
    argv = ["--task", "point_mass", "--num-envs", "4", "--unroll", "3", "--updates-per-chunk", "2", "--repeats", "2"]
    with jax.disable_jit(False):
        assert update_profile.main([*argv, "--trace", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    traced = result["chunk"]["trace"]  # one call of each span under the profiler, none of them compiling
    assert set(traced) == {"rollouts", "replayed_actions", "policy_on_recorded_obs", "chunk", "compiles"}
    assert traced["compiles"]["backend_compiles"] == 0 and all(traced[n]["lines"] for n in traced if n != "compiles")
    assert set(result["parts"]) == {"dispatch", *update_profile.PARTS}  # point_mass: float states, normalised
    for name in update_profile.PARTS:
        part = result["parts"][name]
        assert part["repeats"] == 2 and part["floor"]["repeats"] == 2
        assert part["ms"] == pytest.approx(1e3 * (part["median_s"] - part["floor"]["median_s"]))
        assert part["compiles"]["first_call"]["backend_compiles"] >= 1  # jitted afresh: its first call compiled
    assert result["parts"]["update"]["share_of_update"] in (1.0, None)  # None: no time left above the floor
    assert result["steady_compiles"] == 0 and result["chunk"]["chunk"]["compiles"]["first_call"]["backend_compiles"]
    assert result["chunk"]["updates_per_chunk"] == 2 and result["num_envs"] == 4 and result["device"]
    c = result["chunk"]  # the env alone and the rollouts on the seed axis, timed beside the chunk on the same card
    for name in ("rollouts_on_seed_axis", "raw_env", "replayed_actions", "policy_on_recorded_obs"):
        assert c[name]["repeats"] == 3 and c[name]["compiles"]["timed_calls"]["backend_compiles"] == 0
    assert c["rollouts_vs_replay"] == pytest.approx(c["replayed_actions"]["median_s"] / c["rollouts"]["median_s"])
    assert result["complete"] and result["sections_done"] == ["parts", "chunk"]
    assert set(result["wall_s"]) == {"build", "parts", "chunk"} and min(result["wall_s"].values()) > 0
    stopped = tmp_path / "stopped.json"  # stopped in its second section: the first is kept, marked incomplete

    def stop(*_):
        raise KeyboardInterrupt

    with jax.disable_jit(False), pytest.MonkeyPatch.context() as mp:
        mp.setattr(update_profile, "profile_update", stop)
        with pytest.raises(KeyboardInterrupt):
            update_profile.main([*argv, "--sections", "chunk", "parts", "--out", str(stopped)])
    kept = json.loads(stopped.read_text())
    assert kept["sections"] == ["chunk", "parts"] and kept["sections_done"] == ["chunk"] and not kept["complete"]
    assert "parts" not in kept and set(kept["chunk"]) == set(c) - {"trace"} and kept["steady_compiles"] == 0
    with pytest.raises(SystemExit):  # a section that does not exist is refused by the parser
        update_profile.main([*argv, "--sections", "rollouts", "--out", str(tmp_path / "bad.json")])
    with pytest.raises(SystemExit):  # a size that cannot run is refused by the parser
        update_profile.main([*argv[:2], "--repeats", "0", "--out", str(tmp_path / "bad.json")])
    assert not (tmp_path / "bad.json").exists()


@pytest.mark.jit
def test_update_profile_replay_steps_the_env_the_rollouts_stepped():
    """The replayed actions are the rollouts' own: stepping the env with them from the same state ends where the
    rollouts end (so `replayed_actions` times the same physics without the policy)."""
    import functools

    import update_profile

    cfg = train_throughput.a2c_config("point_mass", 4, 3, 2, "pool")
    fns, _ = train.build(cfg)
    one = jax.tree.map(lambda x: x[0], fns.init(jax.random.PRNGKey(0)))
    key = jax.random.PRNGKey(3)
    actions, obs = jax.jit(functools.partial(update_profile._rollout_actions, fns=fns, updates=2))(one, key)
    assert obs.shape == (2 * 3, 4, 2)  # what the policy saw at each of those steps (point_mass: x, y)
    np.testing.assert_array_equal(np.asarray(obs[0]), np.asarray(one.env_state.obs))
    replayed = jax.jit(functools.partial(update_profile._replay, env=fns.static.env))(one.env_state, actions)
    rolled = jax.jit(functools.partial(train_throughput._rollout_chunk, fns=fns, updates=2))(one, key).env_state
    assert actions.shape[:2] == (2 * 3, 4)
    assert jax.tree.structure(replayed) == jax.tree.structure(rolled)
    for got, want in zip(jax.tree.leaves(replayed), jax.tree.leaves(rolled), strict=True):  # the whole env state
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


@pytest.mark.jit
def test_kernel_summary_sums_the_traced_call_by_event_name():
    """One jitted call under the profiler: its events summed by name per line (the CPU client's threads stand in
    for a device plane here), each line's total the sum of its names' totals, ranked by time."""
    from _trace import kernel_summary

    fn = jax.jit(lambda x: jax.lax.scan(lambda c, _: (jnp.tanh(c @ c.T) @ c, None), x, None, length=4)[0])
    x = jnp.ones((64, 64)) / 64.0
    jax.block_until_ready(fn(x))
    out = kernel_summary(fn, (x,), top=3)
    assert out["wall_s"] > 0 and out["lines"]
    busiest = max(out["lines"].values(), key=lambda line: line["total_ms"])
    assert busiest["events"] >= 1 and len(busiest["top"]) <= 3
    totals = [e["total_ms"] for e in busiest["top"]]
    assert totals == sorted(totals, reverse=True) and sum(e["count"] for e in busiest["top"]) <= busiest["events"]
    if busiest["distinct"] <= 3:  # every name shown: the line's total is their sum
        assert sum(totals) == pytest.approx(busiest["total_ms"])
    assert not any(e["name"].startswith("end: ") for line in out["lines"].values() for e in line["top"])
