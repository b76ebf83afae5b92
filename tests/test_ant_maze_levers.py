"""ant_maze's wall-cost levers (issue 23), each an `AntMazeConfig` option off by default: `wall_collision="capsules"`,
`max_wall_pairs`, `hip_wall_contacts=False`. They build, count the pairs they claim, step, and the ones that claim
to keep the world give the default's trajectory; the capsule wall still stops a pushed ant.

Every variant keeps 16 wall contacts and 4 floor contacts (`max_wall_contacts`), so one default reset serves all of
them; each variant compiles one jitted rollout (about 15 s on a 2-core CPU).
"""

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest

import envs_mjx
from envs_mjx.ant_model import HIP_GEOMS

LEVERS = {
    "default": {},
    "capsules": {"wall_collision": "capsules"},
    "pairs": {"max_wall_pairs": 6},
    "no_hips": {"hip_wall_contacts": False},
}
STEPS = 40  # control steps of every rollout (2 s)
SAME_STEPS = 5  # control steps over which the world-keeping levers must match the default
_ROLLOUTS: dict[str, np.ndarray] = {}


def _geom_ids(model: mujoco.MjModel, prefix: str) -> list[int]:
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)]
    return [g for g, n in enumerate(names) if n.startswith(prefix)]


# -- building: what each option changes in the model --------------------------------------------------------------
def test_levers_are_off_by_default_and_checked():
    cfg = envs_mjx.default_config("ant_maze")
    assert (cfg.wall_collision, cfg.max_wall_pairs, cfg.hip_wall_contacts) == ("planes", 0, True)
    model = envs_mjx.make("ant_maze").mj_model
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, i) for i in range(model.nnumeric)]
    assert "max_geom_pairs" not in names  # the default walls are the pinned ones (tests/test_mjcf_assets.py)
    with pytest.raises(ValueError, match="max_wall_pairs"):
        envs_mjx.make_config("ant_maze", max_wall_pairs=-1)
    with pytest.raises(ValueError, match="capsules"):
        envs_mjx.make_config("ant_maze", wall_collision="capsule")
    for cap in (-1, 1, 3):  # below 4 the top-k would cut the foot-floor group too
        with pytest.raises(ValueError, match="max_wall_contacts must be 0 .* or >= 4"):
            envs_mjx.make_config("ant_maze", max_wall_contacts=cap)
    assert envs_mjx.make_config("ant_maze", max_wall_contacts=4).max_wall_contacts == 4


def test_each_lever_counts_the_pairs_it_claims():
    summary = {name: envs_mjx.make("ant_maze", **ov).contact_summary() for name, ov in LEVERS.items()}
    assert summary["default"]["wall_pairs"] == summary["default"]["wall_pairs_evaluated"] == 13 * 5
    # capsules: 4 border planes + 2 rails for the middle wall, each against the torso and the 12 leg capsules
    assert summary["capsules"]["wall_geoms"] == 6 and summary["capsules"]["wall_pairs"] == 13 * 6
    # the cull evaluates 6 of the 12 capsule-box pairs; plane pairs and the single sphere-box pair are kept
    assert summary["pairs"]["wall_pairs"] == 65 and summary["pairs"]["wall_pairs_evaluated"] == 65 - 12 + 6
    # without the 4 hip segments: 9 ant geoms against 5 walls
    assert summary["no_hips"]["wall_pairs"] == 9 * 5
    for s in summary.values():  # the solver sees 16 wall rows and 16 floor rows in every variant
        assert (s["floor_pairs"], s["solver_rows"]) == (4, 32)
    model = envs_mjx.make("ant_maze", max_wall_pairs=6).mj_model
    assert model.numeric_data[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "max_geom_pairs")] == 6
    hips = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in HIP_GEOMS]
    assert all(envs_mjx.make("ant_maze").mj_model.geom_contype[hips] == 2)
    assert all(envs_mjx.make("ant_maze", hip_wall_contacts=False).mj_model.geom_contype[hips] == 0)


def _rail_gap(model: mujoco.MjModel, points: np.ndarray) -> np.ndarray:
    """Distance from `points` `[N, 3]` to the union of the middle wall's rails (> 0 outside), `[N]`."""
    out = []
    for g in _geom_ids(model, "wall_0_rail"):
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, model.geom_quat[g])
        axis, (radius, half) = mat.reshape(3, 3)[:, 2], model.geom_size[g][:2]
        rel = points - model.geom_pos[g]
        t = np.clip(rel @ axis, -half, half)
        out.append(np.linalg.norm(rel - t[:, None] * axis, axis=1) - radius)
    return np.min(out, axis=0)


def test_capsule_wall_keeps_the_long_faces_and_rounds_the_free_end():
    """The middle wall is the box x in [-1, 3], y in [1, 3], 1 m high; its rails' surface lies within 3.2 cm behind
    the box's long faces over the wall's height, meets its free end face at the rails' heights and cuts the end's
    corners by R (sqrt(2) - 1) = 0.41 m."""
    model = envs_mjx.make("ant_maze", wall_collision="capsules").mj_model
    rails = _geom_ids(model, "wall_0_rail")
    assert len(rails) == 2 and all(model.geom_type[rails] == mujoco.mjtGeom.mjGEOM_CAPSULE)
    assert all(model.geom_conaffinity[rails] == 2) and all(model.geom_condim[rails] == 1)
    boxes = model.geom_type == mujoco.mjtGeom.mjGEOM_BOX
    assert not any(model.geom_conaffinity[boxes]), "no box collides: the drawn boxes are the border ring's"
    x, z = np.meshgrid(np.linspace(-1.0, 2.0, 31), np.linspace(0.0, 1.0, 21))
    for y in (1.0, 3.0):  # the long faces
        gap = _rail_gap(model, np.stack([x.ravel(), np.full(x.size, y), z.ravel()], axis=1))
        assert gap.min() >= -1e-9 and gap.max() <= 0.0319
    heights = np.array([[3.0, 2.0, 0.25], [3.0, 2.0, 0.75]])
    np.testing.assert_allclose(_rail_gap(model, heights), 0.0, atol=1e-9)  # the free end's face, at their heights
    assert _rail_gap(model, np.array([[3.0, 1.0, 0.25]]))[0] == pytest.approx(np.sqrt(2) - 1, abs=1e-6)


# -- stepping (jitted) --------------------------------------------------------------------------------------------
def _cases(env, state):
    """Four envs pushed (1 g on the torso) into the middle wall's south face, its free end, its north face and the
    east border, each at another yaw: [4] states."""
    push = float(env.mj_model.body_mass.sum()) * 9.81
    cases = (
        ((2.0, 0.0), (0.0, push)),
        ((3.6, 2.0), (-push, 0.0)),
        ((1.0, 4.0), (0.0, -push)),
        ((4.0, 2.0), (push, 0.0)),
    )
    out = []
    for i, (xy, force) in enumerate(cases):
        ps = state.pipeline_state
        yaw = 0.6 * i
        qpos = ps.qpos.at[0:2].set(jp.asarray(xy)).at[3:7].set(jp.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]))
        xfrc = ps.xfrc_applied.at[env._torso_id, 0:2].set(jp.asarray(force))
        out.append(state.replace(pipeline_state=ps.replace(qpos=qpos, xfrc_applied=xfrc)))
    return jax.tree.map(lambda *x: jp.stack(x), *out)


def rollout(name: str) -> np.ndarray:
    """qpos `[STEPS, 4, 15]` of lever `name`'s env from `_cases`, under the same random torques, cached."""
    if name not in _ROLLOUTS:
        env = envs_mjx.make("ant_maze", **LEVERS[name])
        if "reset" not in _ROLLOUTS:  # every lever's state has the default's shapes (16 + 4 contacts)
            _ROLLOUTS["reset"] = jax.jit(envs_mjx.make("ant_maze").reset)(jax.random.PRNGKey(5))
        actions = jax.random.uniform(jax.random.PRNGKey(0), (STEPS, 4, 8), minval=-0.3, maxval=0.3)
        vstep = jax.vmap(env.step)

        def body(states, action):
            states = vstep(states, action)
            return states, states.pipeline_state.qpos

        run = jax.jit(lambda states, actions: jax.lax.scan(body, states, actions)[1])

        _ROLLOUTS[name] = np.asarray(run(_cases(env, _ROLLOUTS["reset"]), actions))
    return _ROLLOUTS[name]


@pytest.mark.jit(optimized=False)  # every rollout of this file compiles the same way: default and levers alike
@pytest.mark.parametrize("name", ["pairs", "no_hips"])
def test_world_keeping_levers_follow_the_default(name):
    """Pressed on the walls, the cull (6 nearest capsule-box pairs: here it keeps every touching one) and the
    hip-less ant follow the default to 1e-3 (m, rad) over 5 control steps; all four press on their walls."""
    base, lever = rollout("default"), rollout(name)
    assert np.all(np.isfinite(lever))
    np.testing.assert_allclose(lever[:SAME_STEPS], base[:SAME_STEPS], atol=1e-3)


@pytest.mark.jit(optimized=False)
def test_capsule_wall_stops_a_pushed_ant():
    """Pushed into the rails' south face, round end and north face, the torso sphere (radius 0.25 m) never sinks
    more than 5 cm into the rails, and each of the three presses on them; the fourth stays inside the east border.
    (Round, the wall's end lets a pushed ant slide around it, which the box's square corners do not.)"""
    q = rollout("capsules")  # [T, 4, 15]
    assert np.all(np.isfinite(q))
    model = envs_mjx.make("ant_maze", wall_collision="capsules").mj_model
    gap = _rail_gap(model, q[:, :3, 0:3].reshape(-1, 3)).reshape(STEPS, 3)  # torso centres of the three
    assert gap.min() >= 0.25 - 0.05, "a torso entered the capsule wall"
    assert np.all(gap.min(axis=0) <= 0.25 + 0.15), "an ant never pressed on the capsule wall"
    assert q[:, 3, 0].max() <= 5.0 - 0.25 + 0.05
