"""Tests for envs_mjx.ball_maze: geometry, walls and gates, rewards, rendering, the env contract (jit mostly off)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jp
import numpy as np
import pytest
from _eager import eager

import envs_mjx
from envs_mjx import ball_maze as bm

BATCH = 16  # envs in the shared jitted rollout chunk
CHUNK = 4  # control steps per chunk call


@pytest.fixture(scope="module")
def env() -> bm.BallMaze:
    return envs_mjx.make("ball_maze")


@pytest.fixture(scope="module")
def chunk(env):
    """A jitted `CHUNK`-step rollout of `BATCH` envs: (states [B], actions [CHUNK, B]) -> (states, per-step
    (ring, xy, reward, done, obs) [CHUNK, B, ...]). One compile shared by every physics test of this module."""

    def body(s, a):
        s = jax.vmap(env.step)(s, a)
        return s, (s.info["ring"], s.info["ball_xy"], s.reward, s.done, s.obs)

    return jax.jit(lambda states, actions: jax.lax.scan(body, states, actions))


@pytest.fixture(scope="module")
def make_states(env):
    """Jitted batched `state_at`: (xy [B, 2], tilt [B, 2], vel [B, 2]) -> states [B] (unjitted, one vmapped
    `mjx.forward` costs more than this compile on a 2-core CPU)."""
    return jax.jit(jax.vmap(env.state_at))


def states_at(make_states, xy, tilt=None, vel=None):
    """`BATCH` start states at board-frame positions `xy` `[n, 2]` (tilts, velocities `[n, 2]`), padded by repeating
    the last row."""
    n = len(xy)
    tilt = np.zeros((n, 2)) if tilt is None else tilt
    vel = np.zeros((n, 2)) if vel is None else vel
    idx = np.minimum(np.arange(BATCH), n - 1)
    return make_states(*(jp.asarray(np.asarray(a, np.float32)[idx]) for a in (xy, tilt, vel)))


def polar(r, theta):
    return np.stack([r * np.cos(theta), r * np.sin(theta)], axis=-1)


# ---------------------------------------------------------------------------------------------------------------
# Config, geometry, pure helpers
# ---------------------------------------------------------------------------------------------------------------
def test_bad_config_raises():
    with pytest.raises(ValueError, match="unknown config key.*'tilt'"):
        envs_mjx.make_config("ball_maze", tilt=1.0)
    with pytest.raises(ValueError, match="obs_type"):
        envs_mjx.make_config("ball_maze", obs_type="rgb")
    with pytest.raises(ValueError, match="wall_condim"):
        envs_mjx.make_config("ball_maze", wall_condim=2)
    with pytest.raises(ValueError, match="max_wall_contacts needs wall_condim=1"):
        envs_mjx.make_config("ball_maze", wall_condim=3, max_wall_contacts=4)
    cfg = envs_mjx.default_config("ball_maze")
    assert cfg.episode_length == 2000 and cfg.tilt_step_deg == 1.0 and cfg.max_tilt_deg == 5.0


def test_geometry_gates_and_tolerance(env):
    cfg = env.config
    # Every gate's clear chord is at least gate_clearance ball diameters; wall 3 keeps its literal width.
    assert len(env.gates) == 13
    for g in env.gates:
        assert g.clear_chord >= cfg.gate_clearance * 2 * bm.BALL_RADIUS - 1e-9
    wall3 = [g for g in env.gates if g.wall == 3]
    assert all(abs(math.degrees(2 * g.half_gap) - 14.9) < 0.2 for g in wall3)
    # The capsule chains stay within wall_tolerance of the nominal bands (faces checked along each chord).
    for seg in env.segments:
        wall = (*bm.WALLS, bm.RIM)[seg.wall]
        a, b = seg.endpoints()
        mid = np.linalg.norm(0.5 * (a + b))
        for r_axis in (np.linalg.norm(a), mid):
            assert r_axis - seg.radius >= wall.r_in - cfg.wall_tolerance - 1e-9
            assert r_axis + seg.radius <= wall.r_out + cfg.wall_tolerance + 1e-9
    # Only ball-floor and ball-wall pairs; MJX keeps max_wall_contacts wall contacts.
    summary = env.contact_summary()
    assert summary["floor_pairs"] == 1 and summary["wall_pairs"] == env.num_wall_geoms
    assert summary["wall_contacts"] == cfg.max_wall_contacts
    assert env.mj_model.nv == 6 and env.mj_model.nmocap == 1


def test_ring_index_and_potential(env):
    radii = np.array([0.0, 0.0286, 0.0485, 0.0685, 0.0895])
    xy = jp.asarray(polar(radii, np.full(5, 0.3)), jp.float32)
    np.testing.assert_array_equal(np.asarray(env.ring_index(xy)), [0, 1, 2, 3, 4])
    # Through a gate the potential is continuous at walls 2 and 3 (their gates sit 45 deg from the next wall's),
    # drops by 0.25 at wall 1 (wall 0's one gate is 135 deg away) and by 1 into the goal.
    for w, drop in ((0, 1.0), (1, 0.25), (2, 0.0), (3, 0.0)):
        theta = math.radians(bm.WALLS[w].gates_deg[0])
        r_mid = bm.WALLS[w].r_mid
        pots = env.potential(jp.asarray(polar(np.array([r_mid + 1e-4, r_mid - 1e-4]), np.full(2, theta))))[0]
        assert abs(float(pots[0]) - float(pots[1]) - drop) < 1e-2
        assert abs(float(pots[0]) - (w + 1)) < 1e-2
    assert float(env.potential(jp.zeros(2))[0]) == 0.0


def test_state_structure_and_dtypes(env):
    """reset and step give the same pytree, shapes and dtypes, with no weak types (no recompiles in jitted loops)."""
    key = jax.ShapeDtypeStruct((2,), jp.uint32)
    s0 = jax.eval_shape(env.reset, key)
    s1 = jax.eval_shape(env.step, s0, jax.ShapeDtypeStruct((), jp.int32))
    assert jax.tree.structure(s0) == jax.tree.structure(s1)
    for a, b in zip(jax.tree.leaves(s0), jax.tree.leaves(s1), strict=True):
        assert (a.shape, a.dtype, a.weak_type) == (b.shape, b.dtype, False)
    assert s1.obs.shape == (6,) and s1.obs.dtype == jp.float32
    assert s1.info["ring"].dtype == jp.int32 and s1.info["ball_xy"].shape == (2,)
    for name in ("dense_reward", "progress_ring", "progress_angle", "success", "nan", "off_board"):
        assert s1.metrics[name].shape == ()
    assert env.observation_size == 6 and env.num_actions == 5


def test_bad_action_raises(env):
    state = jax.eval_shape(env.reset, jax.ShapeDtypeStruct((2,), jp.uint32))
    for bad in (jax.ShapeDtypeStruct((1,), jp.int32), jax.ShapeDtypeStruct((), jp.float32)):
        with pytest.raises(ValueError, match="BallMaze: action must be an integer scalar"):
            jax.eval_shape(env.step, state, bad)


# ---------------------------------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------------------------------
def test_pixels_brightest_pixel_is_the_ball():
    env = envs_mjx.make("ball_maze", obs_type="pixels")
    h, size = env.config.view_half_width, env.config.image_size
    pix = 2 * h / size
    rng = np.random.default_rng(0)
    render = jax.vmap(env.render_pixels)
    xy = np.concatenate([rng.uniform(-0.09, 0.09, (30, 2)), polar(np.array([0.0895]), np.array([1.0]))])
    frames = np.asarray(render(jp.asarray(xy, jp.float32)))
    assert frames.shape == (31, size, size, 3) and frames.dtype == np.uint8
    for f, (x, y) in zip(frames, xy, strict=True):
        brightness = f.astype(int).sum(-1)
        row, col = int((h - y) // pix), int((x + h) // pix)
        assert brightness[row, col] == brightness.max()
    # Whole-frame shading gives the same image (up to rounding); the background is the precomputed wall mask.
    shade_all = lambda p: env._shade(env._background, env._pixel_x, env._pixel_y, p)  # render_window=False's path
    frames_full = np.asarray(jax.vmap(shade_all)(jp.asarray(xy, jp.float32)))
    assert np.abs(frames_full.astype(int) - frames).max() <= 1
    far = np.asarray(env.render_pixels(jp.array([5.0, 5.0])))
    np.testing.assert_array_equal(far, env.background)
    assert env.observation_shape == (size, size, 3)


# ---------------------------------------------------------------------------------------------------------------
# Physics (jitted: one unjitted control step costs ~10 s on 2 cores)
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.jit
def test_tilt_rolls_downhill_and_centre_gives_one(env, chunk, make_states):
    """+tilt_y rolls the ball toward +x, +tilt_x toward -y, a flat board keeps it still; a ball rolling into the
    goal gets +1 and its episode ends."""
    r4 = bm.RING_CENTRES[4]
    xy = np.array([[0.0, r4], [r4, 0.0], [0.0, -bm.RING_CENTRES[3]], [-0.0195, 0.0]])
    vel = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.15, 0.0]])  # ball 3: in wall 0's gate, rolling inward
    states = states_at(make_states, xy, vel=vel)
    actions = np.zeros((CHUNK, BATCH), np.int32)
    actions[:2, 0], actions[:2, 1] = 3, 1  # ball 0: tilt_y += 1 deg twice; ball 1: tilt_x += 1 deg twice
    _, (ring, _, reward, done, obs) = chunk(states, jp.asarray(actions))
    obs, ring, reward, done = (np.asarray(x) for x in (obs, ring, reward, done))
    assert obs[-1, 0, 2] > 1e-3 and abs(obs[-1, 0, 3]) < 0.2 * obs[-1, 0, 2]  # ball 0 moves toward +x
    assert obs[-1, 1, 3] < -1e-3 and abs(obs[-1, 1, 2]) < 0.2 * abs(obs[-1, 1, 3])  # ball 1 moves toward -y
    np.testing.assert_allclose(obs[-1, :2, 4:], np.radians([[0, 2], [2, 0]]), atol=1e-6)
    np.testing.assert_allclose(obs[:, 2, :4], np.tile(np.asarray(states.obs)[2, :4], (CHUNK, 1)), atol=1e-6)
    assert ring[0, 3] == 0 and reward[0, 3] == 1.0 and done[0, 3] == 1.0
    assert (reward[:, :3] == 0).all() and (done[:, :3] == 0).all()


@pytest.mark.jit
@pytest.mark.slow
def test_jitted_and_unjitted_steps_agree(env, chunk, make_states):
    """One unjitted control step (5 MJX steps op by op: ~60 s of CPU on 2 cores, most of it compiling each primitive
    on first use) matches the jitted chunk's first step."""
    states = states_at(make_states, np.array([[0.0, bm.RING_CENTRES[4]]]), vel=np.array([[0.05, -0.02]]))
    _, (_, _, _, _, obs) = chunk(states, jp.full((CHUNK, BATCH), 3, jp.int32))
    with eager():
        s1 = env.step(jax.tree.map(lambda x: x[0], states), jp.int32(3))
    np.testing.assert_allclose(np.asarray(s1.obs), np.asarray(obs[0, 0]), rtol=1e-4, atol=1e-6)


@pytest.mark.jit
def test_every_gate_is_passable(env, chunk, make_states):
    """A ball before each gate (on the outer ring's centre line, at the gate's angle), the board tilted 3 deg toward
    the centre: it goes through to the next ring inward (the goal, for wall 0's gate) within 1 s."""
    gates = env.gates
    n = len(gates)
    theta = np.array([g.centre for g in gates])
    r0 = np.array([bm.RING_CENTRES[g.wall + 1] for g in gates])
    # Downhill toward -r_hat: tilt_y rolls the ball toward +x, tilt_x toward -y.
    tilt = math.radians(3.0) * np.stack([np.sin(theta), -np.cos(theta)], axis=-1)
    states = states_at(make_states, polar(r0, theta), tilt)
    rings = []
    for _ in range(32 // CHUNK):
        states, (ring, _, _, _, _) = chunk(states, jp.zeros((CHUNK, BATCH), jp.int32))
        rings.append(np.asarray(ring))
    rings = np.concatenate(rings)  # [T, B]
    for b in range(n):
        assert rings[:, b].min() == gates[b].wall, (b, gates[b], rings[:, b])


@pytest.mark.jit
def test_ball_crosses_walls_only_at_gates_and_stays_on_board(env, chunk, make_states):
    """Sticky random actions (tilts within limits) for 1200 steps x 16 envs: the ring index changes by one at a
    time, only at a gate of the wall crossed, and the ball never leaves the board or goes NaN."""
    rng = np.random.default_rng(1)
    theta = rng.uniform(0, 2 * np.pi, BATCH)
    states = states_at(make_states, polar(np.full(BATCH, bm.RING_CENTRES[4]), theta))
    prev_ring = np.asarray(states.info["ring"])
    prev_xy = np.asarray(states.info["ball_xy"])
    action = rng.integers(0, 5, BATCH)
    half_gap = {g.wall: g.half_gap for g in env.gates}
    centres = {w: np.array([g.centre for g in env.gates if g.wall == w]) for w in range(4)}
    crossings = 0
    for _ in range(1200 // CHUNK):
        acts = []
        for _ in range(CHUNK):
            action = np.where(rng.random(BATCH) < 0.15, rng.integers(0, 5, BATCH), action)
            acts.append(action)
        states, (ring, xy, _, done, _) = chunk(states, jp.asarray(np.array(acts), jp.int32))
        ring, xy, done = np.asarray(ring), np.asarray(xy), np.asarray(done)
        assert not done.any(), "an episode ended: success, NaN or the ball left the board"
        for t in range(CHUNK):
            assert (np.abs(ring[t] - prev_ring) <= 1).all()
            for b in np.flatnonzero(ring[t] != prev_ring):
                wall = min(ring[t, b], prev_ring[b])  # the wall between the two rings
                mid = 0.5 * (xy[t, b] + prev_xy[b])
                off = np.abs((np.arctan2(mid[1], mid[0]) - centres[wall] + np.pi) % (2 * np.pi) - np.pi).min()
                assert off < half_gap[wall], (b, wall, np.degrees(off))
                crossings += 1
            prev_ring, prev_xy = ring[t], xy[t]
        assert (np.linalg.norm(xy, axis=-1) < bm.RIM.r_in).all()
    assert crossings >= 4  # the test saw the ball go through gates
    assert np.isfinite(np.asarray(states.pipeline_state.qpos)).all()
