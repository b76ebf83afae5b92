"""The Ant tasks (ant_target, ant_maze): registry, observation, resets, termination, walls, wrappers."""

import math

import jax
import jax.numpy as jp
import numpy as np
import pytest
from _eager import eager

import envs_mjx
from envs_mjx.wrappers import wrap_for_training

TASKS = ["ant_target", "ant_maze"]
_CACHE: dict[str, dict] = {}
_JITTED: dict[str, dict] = {}
BATCH = 4  # every jitted step in this file runs on a batch of 4, so each task compiles its step once
ACTIONS = [jp.full((8,), 0.3)]  # weakly typed: the unjitted step's outputs must still carry the reset's types
NEXT_ACTION = jp.linspace(-1.0, 1.0, 8)  # a jitted step fed the unjitted step's output: no second program


def jitted(task: str) -> dict:
    """The task's env with a jitted `reset(key)` and a jitted vmapped `vstep(states [4], actions [4, 8])`, cached."""
    if task not in _JITTED:
        env = envs_mjx.make(task)
        _JITTED[task] = {"env": env, "reset": jax.jit(env.reset), "vstep": jax.jit(jax.vmap(env.step))}
    return _JITTED[task]


def stack(*states):
    """The states stacked on a batch axis, every leaf committed to the device: a reset's constants are uncommitted
    arrays and a step's outputs committed ones, which jit tells apart (a second program for the same step)."""
    device = jax.devices()[0]
    return jax.tree.map(lambda *x: jax.device_put(jp.stack(x), device), *states)


def batch_action(a):
    """`a` for every env of the batch, strongly typed (`astype`), as every jitted step in this file gets its actions:
    a weakly typed action (`jp.full(8, 0.3)`) would compile the step a second time."""
    return jp.stack([a] * BATCH).astype(jp.float32)


def unstack(states, i):
    return jax.tree.map(lambda x: x[i], states)


def unjitted_rollout(task: str) -> dict:
    """One env per task, reset and stepped once with jit disabled (the expensive part, ~100 s of a 2-core CPU a
    task, most of it compiling each primitive on first use; a second unjitted step would add ~17 s of dispatch;
    shared by several tests). ant_target's only: ant_maze is the same `_AntTask` (robot, reset, step,
    observation) plus walls and its own reward, which `jitted_rollout` checks compiled."""
    if task not in _CACHE:
        env = envs_mjx.make(task)
        with eager():  # also when a jit-marked test is the first to ask
            states = [env.reset(jax.random.PRNGKey(7))]
            for a in ACTIONS:
                states.append(env.step(states[-1], a))
        _CACHE[task] = {"env": env, "states": states, "actions": ACTIONS}
    return _CACHE[task]


def jitted_rollout(task: str) -> dict:
    """`unjitted_rollout`'s reset and two steps through the task's jitted functions (batch row 0)."""
    fns = jitted(task)
    states = [fns["reset"](jax.random.PRNGKey(7))]
    for a in ACTIONS:
        states.append(unstack(fns["vstep"](stack(*[states[-1]] * BATCH), batch_action(a)), 0))
    return {"env": fns["env"], "states": states, "actions": ACTIONS}


# -- registry and configs -----------------------------------------------------------------------------------------
def test_registry_lists_tasks_and_rejects_unknown_names():
    assert {"ant_target", "ant_maze", "ball_maze"} <= set(envs_mjx.list_tasks())
    with pytest.raises(ValueError, match=r"unknown task 'ant_mace'.*valid tasks: .*ant_maze"):
        envs_mjx.make("ant_mace")
    with pytest.raises(ValueError, match="valid tasks"):
        envs_mjx.default_config("nope")


def test_unknown_and_impossible_config_keys_are_named():
    with pytest.raises(ValueError, match=r"unknown config key\(s\) 'episode_len'.*valid keys: .*episode_length"):
        envs_mjx.make("ant_maze", episode_len=5)
    with pytest.raises(ValueError, match="episode_length"):
        envs_mjx.make("ant_target", episode_length=0)
    with pytest.raises(ValueError, match="success_radius"):
        envs_mjx.make("ant_target", success_radius=6.0)
    with pytest.raises(ValueError, match="wall_collision"):
        envs_mjx.make("ant_maze", wall_collision="mesh")


def test_default_configs_match_the_paper_setup():
    t, m = envs_mjx.default_config("ant_target"), envs_mjx.default_config("ant_maze")
    assert (t.episode_length, t.radius, t.arc_degrees, t.success_radius) == (500, 5.0, 45.0, 0.5)
    assert (m.episode_length, m.cell_size, m.wall_height, m.success_radius) == (1000, 2.0, 1.0, 1.0)
    with pytest.raises(dataclasses_frozen_error()):
        t.radius = 3.0  # configs are frozen


def dataclasses_frozen_error():
    import dataclasses

    return dataclasses.FrozenInstanceError


@pytest.mark.parametrize("task", TASKS)
def test_fuse_static_merges_the_hip_bodies_and_keeps_the_physics(task):
    """`fuse_static`: the 4 jointless hip bodies merged into the torso (10 bodies, as brax's MJX ant), the same
    geoms, mass and qpos layout, and in C MuJoCo the same trajectory under the same controls to double rounding;
    on by default (False: the model the committed experts were trained in)."""
    import mujoco

    plain, fused = envs_mjx.make(task, fuse_static=False).mj_model, envs_mjx.make(task).mj_model
    assert (plain.nbody, fused.nbody) == (14, 10) and plain.ngeom == fused.ngeom and plain.nq == fused.nq == 15
    names = [mujoco.mj_id2name(fused, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(fused.nbody)]
    assert "front_left_leg" not in names and "torso" in names
    assert math.isclose(plain.body_mass.sum(), fused.body_mass.sum(), rel_tol=1e-12)
    a, b = mujoco.MjData(plain), mujoco.MjData(fused)
    rng, contacts = np.random.default_rng(0), []
    for _ in range(200):  # 2 s of random torques: the ant lands and walks on its feet
        a.ctrl[:] = b.ctrl[:] = rng.uniform(-1.0, 1.0, 8)
        mujoco.mj_step(plain, a)
        mujoco.mj_step(fused, b)
        contacts.append((a.ncon, b.ncon))
    assert max(n for n, _ in contacts) >= 4 and all(n == m for n, m in contacts)  # the same contacts throughout
    np.testing.assert_allclose(b.qpos, a.qpos, atol=1e-9)
    np.testing.assert_allclose(b.qvel, a.qvel, atol=1e-8)
    assert envs_mjx.default_config(task).fuse_static


@pytest.mark.parametrize("task", TASKS)
def test_sizes_and_timestep(task):
    env = envs_mjx.make(task)
    assert env.observation_size == 29  # from jax.eval_shape: no unjitted reset is run
    assert env.action_size == 8
    assert math.isclose(float(env.dt), 0.05, rel_tol=1e-6)
    # the C model carries the solver options MJX runs (brax's mjx settings)
    assert (env.mj_model.opt.iterations, env.mj_model.opt.ls_iterations) == (1, 4)
    assert int(env.sys.opt.iterations) == 1 and int(env.sys.opt.ls_iterations) == 4


# -- unjitted: observation layout, step contract, jit agreement ---------------------------------------------------
@pytest.mark.parametrize("task", ["ant_target", pytest.param("ant_maze", marks=pytest.mark.jit(optimized=False))])
def test_observation_layout(task):
    roll = unjitted_rollout(task) if task == "ant_target" else jitted_rollout(task)
    for state in roll["states"]:
        ps, obs = state.pipeline_state, np.asarray(state.obs)
        assert obs.shape == (29,) and obs.dtype == np.float32
        np.testing.assert_allclose(obs[0:2], ps.qpos[0:2], rtol=1e-6)  # torso x, y
        np.testing.assert_allclose(obs[2:15], ps.qpos[2:], rtol=1e-6)  # brax ant's qpos[2:]
        np.testing.assert_allclose(obs[15:], ps.qvel, rtol=1e-6)  # brax ant's qvel
        np.testing.assert_allclose(roll["env"].planar_position(state), ps.qpos[0:2])
    s0, s1 = roll["states"][0], roll["states"][1]
    assert float(s0.reward) == 0.0 and float(s1.reward) == 0.0
    assert set(s0.metrics) == set(s1.metrics)
    terms = ("reward_progress", "reward_healthy", "reward_ctrl", "reward_success")
    assert {"dense_reward", "success", *terms} <= set(s1.metrics)
    total = sum(float(s1.metrics[k]) for k in terms)
    assert math.isclose(float(s1.metrics["dense_reward"]), total, rel_tol=1e-5, abs_tol=1e-6)


@pytest.mark.jit
@pytest.mark.parametrize("task", ["ant_target"])  # ant_maze: see `unjitted_rollout`
def test_jitted_and_unjitted_steps_agree(task):
    roll = unjitted_rollout(task)  # computed unjitted (in an earlier test, or here inside eager())
    fns = jitted(task)
    s0 = fns["reset"](jax.random.PRNGKey(7))
    np.testing.assert_allclose(s0.obs, roll["states"][0].obs, rtol=1e-5, atol=1e-6)
    for i, a in enumerate(roll["actions"]):
        batch = stack(*[roll["states"][i]] * BATCH)  # the same input state for both
        s_jit = unstack(fns["vstep"](batch, batch_action(a)), 0)
        np.testing.assert_allclose(s_jit.obs, roll["states"][i + 1].obs, rtol=1e-4, atol=1e-4)
        assert float(s_jit.done) == float(roll["states"][i + 1].done)
        # each step's output has the reset's structure, dtypes and weak types, jitted and unjitted (the unjitted
        # step also from the weakly typed `jp.full(8, 0.3)`): a jitted step fed its own output compiles no second
        # program
        want = [(x.dtype, x.shape, x.weak_type) for x in jax.tree.leaves(s0)]
        for out in (s_jit, roll["states"][i + 1]):
            assert jax.tree.structure(out) == jax.tree.structure(s0)
            assert [(x.dtype, x.shape, x.weak_type) for x in jax.tree.leaves(out)] == want, f"action {i}"
    nxt = fns["vstep"](stack(*[roll["states"][-1]] * BATCH), batch_action(NEXT_ACTION))  # from the step's output
    assert np.all(np.isfinite(np.asarray(nxt.obs))) and not np.array_equal(np.asarray(nxt.obs[0]), s_jit.obs)
    assert fns["vstep"]._cache_size() == 1  # from the reset and from a step's output: one program


def test_bad_action_shape_is_a_clear_error():
    roll = unjitted_rollout("ant_target")
    with pytest.raises(ValueError, match=r"AntTarget: action must have shape \(8,\), got \(7,\)"):
        roll["env"].step(roll["states"][0], jp.zeros(7))


# -- starts, success, failure terminals (jitted) ------------------------------------------------------------------
@pytest.mark.jit(optimized=False)
def test_ant_target_starts_on_the_arc_with_random_yaw():
    fns = jitted("ant_target")  # the single-env reset the agreement test compiled: 256 calls, no new program
    env = fns["env"]
    starts = [fns["reset"](k) for k in jax.random.split(jax.random.PRNGKey(0), 256)]
    states = jax.tree.map(lambda *x: np.stack(x), *starts)  # NumPy's stack: jp.stack of 256 compiles a program a leaf
    xy = np.asarray(env.planar_position(states))
    np.testing.assert_allclose(np.linalg.norm(xy, axis=1), 5.0, rtol=1e-5)
    angle = np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))
    assert angle.min() >= -22.5 - 1e-3 and angle.max() <= 22.5 + 1e-3
    assert angle.min() < -18 and angle.max() > 18  # spread over the whole arc
    q = np.asarray(states.pipeline_state.qpos[:, 3:7])
    yaw = np.degrees(2 * np.arctan2(q[:, 3], q[:, 0]))
    yaw = (yaw + 180) % 360 - 180
    assert yaw.min() < -150 and yaw.max() > 150
    np.testing.assert_allclose(states.metrics["distance"], 5.0, rtol=1e-5)


@pytest.mark.jit(optimized=False)
def test_ant_maze_geometry_and_geodesic_progress():
    fns = jitted("ant_maze")
    env = fns["env"]
    np.testing.assert_allclose(env.goal, [0.0, 4.0])
    assert env.path_length == pytest.approx(12.0)
    assert np.linalg.norm(env.goal) == pytest.approx(4.0)  # start at the origin
    prog = env.geodesic_progress(jp.array([[0.0, 0.0], [4.0, 2.0], [0.0, 4.0], [2.0, -0.5], [4.3, 4.1]]))
    np.testing.assert_allclose(prog, [0.0, 6.0, 12.0, 2.0, 8.0], atol=1e-5)
    assert len(env.wall_boxes) == 5  # 5 merged boxes cover the 17 wall cells
    summary = env.contact_summary()
    assert summary["floor_pairs"] == 4  # brax's foot-floor pairs
    assert summary["wall_pairs"] == 13 * summary["wall_geoms"]  # torso + 12 leg capsules against each wall geom
    s = fns["reset"](jax.random.PRNGKey(1))
    np.testing.assert_allclose(env.planar_position(s), [0.0, 0.0], atol=1e-6)


def _place(env, state, xy=None, z=None, qvel=None):
    ps = state.pipeline_state
    qpos = ps.qpos if xy is None else ps.qpos.at[0:2].set(jp.asarray(xy))
    qpos = qpos if z is None else qpos.at[2].set(z)
    ps = ps.replace(qpos=qpos, qvel=ps.qvel if qvel is None else qvel)
    return state.replace(pipeline_state=ps)


@pytest.mark.jit(optimized=False)
@pytest.mark.parametrize("task", TASKS)
def test_success_failure_and_nan_terminals(task):
    fns = jitted(task)
    env = fns["env"]
    s = fns["reset"](jax.random.PRNGKey(3))
    goal = (0.0, 0.0) if task == "ant_target" else (0.0, 4.0)
    nan_qvel = s.pipeline_state.qvel.at[0].set(jp.nan)
    cases = stack(
        _place(env, s, xy=goal),  # at the goal: success
        _place(env, s, z=1.6),  # torso far too high: unhealthy
        _place(env, s, qvel=nan_qvel),  # NaN physics
        s,  # a normal step
    )
    out = fns["vstep"](cases, jp.zeros((BATCH, 8)))
    np.testing.assert_array_equal(out.reward, [1.0, 0.0, 0.0, 0.0])  # sparse terminal reward
    np.testing.assert_array_equal(out.done, [1.0, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(out.metrics["success"], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out.metrics["nan"], [0.0, 0.0, 1.0, 0.0])
    # Reaching the goal pays the dense success bonus (else the healthy reward would pay to stay short of it).
    np.testing.assert_array_equal(out.metrics["reward_success"], [env.config.success_reward, 0.0, 0.0, 0.0])
    assert np.all(np.isfinite(out.obs)) and np.all(np.isfinite(out.metrics["dense_reward"]))


@pytest.mark.jit(optimized=False)
def test_walking_ant_cannot_pass_through_walls():
    """Pushed into the middle wall (both faces) and two borders (1 g on the torso) under random torques, the torso
    never enters a wall while it is below the wall tops (an ant high enough to clear a 1 m wall is unhealthy: its
    episode has ended)."""
    fns = jitted("ant_maze")
    env = fns["env"]
    s = fns["reset"](jax.random.PRNGKey(5))
    push = float(env.mj_model.body_mass.sum()) * 9.81

    def pushed(state, xy, force):
        ps = state.pipeline_state
        xfrc = ps.xfrc_applied.at[env._torso_id, 0:2].set(jp.asarray(force))
        return _place(env, state.replace(pipeline_state=ps.replace(xfrc_applied=xfrc)), xy=xy)

    state = stack(pushed(s, (1.0, 0.0), (0.0, push)), pushed(s, (4.0, 2.0), (push, 0.0)),
                  pushed(s, (2.0, 4.0), (0.0, -push)), pushed(s, (0.0, 0.0), (-push, 0.0)))  # fmt: skip
    key, trace = jax.random.PRNGKey(0), []
    for _ in range(60):
        key, k = jax.random.split(key)
        state = fns["vstep"](state, jax.random.uniform(k, (BATCH, 8), minval=-0.3, maxval=0.3))
        trace.append(np.asarray(state.pipeline_state.qpos[:, 0:3]))
    q = np.stack(trace)  # [T, 4, 3]: pushed north into the middle wall, east, north-side south, west border
    below = q[:, :, 2] <= 1.0
    torso_r, tol = 0.25, 0.05
    limits = [  # (env, coordinate, sign, the wall face it is pushed against)
        (0, 1, +1, 1.0),  # the middle wall's south face, y = 1
        (1, 0, +1, 5.0),  # the east border's inner face, x = 5
        (2, 1, -1, 3.0),  # the middle wall's north face, y = 3
        (3, 0, -1, -1.0),  # the west border's inner face, x = -1
    ]
    for e, axis, sign, face in limits:
        reach = sign * q[below[:, e], e, axis]
        assert reach.max() <= sign * face - torso_r + tol, f"env {e} entered the wall at {face}"
        assert reach.max() > sign * face - torso_r - tol, f"env {e} never pressed on the wall at {face}"


# -- wrappers -----------------------------------------------------------------------------------------------------
@pytest.mark.jit(optimized=False)
@pytest.mark.parametrize(("task", "mode"), [("point_mass", "fresh"), ("point_mass", "pool"), ("ant_target", "pool")])
def test_real_resets_draw_new_starts_and_keep_the_final_observation(task, mode):
    """The training wrapper's real resets (env-agnostic: both modes on point_mass, which compiles in seconds; the
    pool of MJX states on ant_target)."""
    env = wrap_for_training(envs_mjx.make(task), episode_length=3, reset_mode=mode, pool_size=32)
    cfg = env.unwrapped.config
    radius = cfg.radius if task == "ant_target" else cfg.start_radius  # every start is on this circle
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    step = jax.jit(env.step)
    zeros = jp.zeros((4, env.action_size))
    starts, prev = [np.asarray(state.obs[:, :2])], state
    for t in range(9):
        state = step(prev, zeros)
        if t % 3 == 2:  # every env's episode ends at steps 3, 6, 9 (time limit)
            assert np.all(np.asarray(state.done) == 1) and np.all(np.asarray(state.info["truncation"]) == 1)
            final_xy = np.asarray(state.info["final_obs"][:, :2])
            # the final observation continues the episode (small motion from the previous step) ...
            assert np.max(np.abs(final_xy - np.asarray(prev.obs[:, :2]))) < 0.3
            # ... while obs is already the next episode's start
            np.testing.assert_allclose(np.linalg.norm(state.obs[:, :2], axis=1), radius, rtol=1e-5)
            starts.append(np.asarray(state.obs[:, :2]))
        else:
            np.testing.assert_array_equal(state.info["final_obs"], state.obs)
        prev = state
    starts = np.stack(starts)  # [episodes, envs, 2]
    for e in range(4):  # successive episodes of one env start from different states
        assert len({tuple(np.round(p, 4)) for p in starts[:, e]}) == starts.shape[0]
    assert np.all(np.asarray(state.info["steps"]) == 3)


@pytest.mark.jit(optimized=False)
def test_brax_training_wrappers_run_on_the_tasks():
    from brax.envs.wrappers import training

    env = training.wrap(envs_mjx.make("ant_target"), episode_length=4)
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 3))
    step = jax.jit(env.step)
    for _ in range(5):
        state = step(state, jp.zeros((3, 8)))
    assert state.obs.shape == (3, 29)
    assert np.all(np.asarray(state.info["steps"]) == 1)  # brax's auto-reset restarted the counter after step 4
