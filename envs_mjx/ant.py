"""The paper's two Ant tasks as MJX step functions: `ant_target` (reach the centre of a circle) and `ant_maze` (U-maze).

The robot is brax's ant (same bodies, joints, gears, masses and init pose), in `envs_mjx/assets/ant.xml`, which
`envs_mjx.ant_model.build_ant_model` edits per task with `mujoco.MjSpec` (solver options, collision bits, the maze's
walls, the target disc, the camera) before compiling. One change for the maze: brax lets only its feet collide
(every other geom has contype 0), which is fine on a floor but lets the torso and legs pass through walls. Here
collision bits are

  bit 0 (1): the floor      -- collides with the four feet only (brax's 4 foot-floor pairs),
  bit 1 (2): the maze walls -- collide with the torso sphere and all 12 leg capsules (each foot sphere lies inside
             its ankle capsule, so feet need no wall pairs of their own).

The walls are boxes (`envs_mjx.maze.maze_wall_geoms`) of the asset's "wall" class, or with "planes" collision the
border ring's four inner faces ("wall_face") and interior boxes, the ring drawn by non-colliding "wall_visual" boxes.
Wall contacts are frictionless (condim 1, set through the walls' geom priority): one constraint row per contact
instead of four, the largest single saving in MJX's solver. `AntMaze.contact_summary()` counts the pairs and
contacts the walls add.

Three more levers on the walls' cost are `AntMazeConfig` options, off by default (the walls of the world the
committed ant_maze experts were trained in; `benchmarks/ant_maze_physics.py` measures each):

  * `wall_collision="capsules"` (another world): each interior wall collides as two horizontal capsules
    (`envs_mjx.maze.wall_capsules`), so the legs and the torso meet it through MJX's closed-form capsule-capsule and
    sphere-capsule functions instead of the general convex capsule-box and sphere-box ones. The long faces move by
    at most 3.2 cm, the wall's free end becomes a half-round (its corners cut by up to 0.41 m), the rails reach
    1.75 m, and MJX gives one contact per capsule pair (two per capsule-box pair).
  * `max_wall_pairs=K` (MJX's `max_geom_pairs`: the same world only while it keeps every touching pair): every
    physics step MJX ranks each non-plane collision function's pairs by the gap between their bounding spheres and
    evaluates only the K nearest; pairs with a plane (the border faces, the floor) are never culled. A per-env test
    that skipped far pairs would save nothing in a batched program (both sides of a select are computed); only a
    smaller static count of evaluated pairs does, which is what this cull is. Against the 4 m middle wall its
    ranking (by the distance to the box's centre) often leaves a touching leg out: 12 ants pushed into the walls
    for 60 steps (`benchmarks/ant_maze_physics.py --cull-check`) lost a contact in 79 of the 249 env-steps with
    one at K=6 and in 34 at K=10: not a world-keeping lever here.
  * `hip_wall_contacts=False` (nearly the same world): the four hip segments, capsules welded to the torso from
    its centre to each hip joint, stop colliding with the walls. They lie inside the torso sphere and the thighs'
    round ends but for a sliver at most 8.2 mm thick; against a plane their two contact points are the torso's
    centre (always 0.17 m shallower than the torso's own contact) and the hip joint, where the thigh has the very
    same contact (so it counted twice). 20 of the 65 wall pairs go.

Observation (29 numbers, float32), the same for both tasks:

  | index | meaning                                                                   |
  |-------|---------------------------------------------------------------------------|
  | 0, 1  | torso x, y in the world frame (m): the sub-goal classifier needs position  |
  | 2     | torso z (m)                                                               |
  | 3-6   | torso orientation quaternion (w, x, y, z)                                 |
  | 7-14  | hinge angles (rad): hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3, hip_4, ankle_4 |
  | 15-17 | torso linear velocity x, y, z (m/s)                                       |
  | 18-20 | torso angular velocity x, y, z (rad/s)                                    |
  | 21-28 | hinge angular velocities (rad/s), same order as 7-14                      |

Indices 2-28 are exactly brax ant's 27-number observation (qpos[2:], qvel). Action: 8 torques in [-1, 1] (gear
150), in the actuator order of brax's ant: hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3.
Control step 0.05 s (5 physics steps of 0.01 s). Solver: Newton, 1 iteration, 4 line-search iterations (brax's mjx
settings), set on the `MjModel` itself so that `sys.mj_model` (MuJoCo C) and MJX run the same options.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from brax.envs.base import State
from brax.io import mjcf

from envs_mjx.ant_model import build_ant_model
from envs_mjx.base import MjxTask, check_action, collision_summary, physics_is_finite
from envs_mjx.maze import U_MAZE, find_cell, maze_cells, maze_path, maze_wall_geoms, merge_wall_boxes, simplify_polyline


def _yaw_quat(yaw: jax.Array) -> jax.Array:
    return jp.array([jp.cos(yaw / 2), 0.0, 0.0, jp.sin(yaw / 2)])


@dataclasses.dataclass(frozen=True)
class AntConfig:
    """Settings shared by the Ant tasks."""

    episode_length: int = 500
    """Time limit in control steps (0.05 s each), applied by the training wrapper."""
    ctrl_cost_weight: float = 0.5
    """Dense reward: weight of the control cost sum(action^2) (brax ant's 0.5)."""
    healthy_reward: float = 1.0
    """Dense reward: reward per step while healthy (brax ant's 1.0)."""
    progress_weight: float = 1.0
    """Dense reward: weight of the progress term (m/s toward the goal)."""
    success_reward: float = 200.0
    """Dense reward: bonus on the step that reaches the goal (which ends the episode). Without it the healthy reward
    pays an expert to stay alive short of the goal: at the A2C discount 0.99 staying on is worth up to
    healthy_reward / (1 - 0.99) = 100, so the bonus is twice that."""
    healthy_z_range: tuple[float, float] = (0.2, 1.0)
    """The episode ends (a failure) when the torso height leaves this range (m), as in brax's ant."""
    reset_noise_scale: float = 0.1
    """Uniform qpos noise half-width and qvel noise std at reset (brax ant's 0.1)."""
    solver_iterations: int = 1
    """Newton iterations per physics step (brax's mjx setting)."""
    ls_iterations: int = 4
    """Line-search iterations per Newton iteration (brax's mjx setting)."""
    fuse_static: bool = True
    """Merge the four jointless hip bodies into the torso at compile time (MuJoCo's `fusestatic`; 14 bodies -> 10,
    the kinematic tree one level shallower, as brax's MJX ant is built): the same rigid bodies, geoms, mass and
    qpos / qvel layout, MJX's tree passes one level fewer (ant_target 0.89x -> 1.00x brax ant's env-steps/s on one
    GPU). On by default since the committed experts were re-evaluated in it (their success unchanged within a few
    episodes of 128: `experiments/results/ant_fuse_static_experts_cpu/`); False is the model they were trained and
    their first sets recorded in (a `train` run recorded before this default resumes only with `--env.fuse-static false`
and is evaluated in that model; a `learn` run or figure of an Ant task recorded before starts afresh)."""

    def validate(self) -> None:
        """Raises ValueError naming the field of an impossible setting."""
        if self.episode_length <= 0:
            raise ValueError(f"episode_length must be positive, got {self.episode_length}")
        lo, hi = self.healthy_z_range
        if not lo < hi:
            raise ValueError(f"healthy_z_range must be (low, high) with low < high, got {self.healthy_z_range}")
        if self.reset_noise_scale < 0:
            raise ValueError(f"reset_noise_scale must be >= 0, got {self.reset_noise_scale}")
        if self.solver_iterations < 1 or self.ls_iterations < 1:
            raise ValueError("solver_iterations and ls_iterations must be >= 1")


class _AntTask(MjxTask):
    """What both Ant tasks share: the robot, reset noise, health/NaN termination, the 29-number observation."""

    _n_frames = 5

    def __init__(self, config: AntConfig, mj_model: mujoco.MjModel):
        self.config = config
        self.mj_model = mj_model
        sys = mjcf.load_model(mj_model)
        super().__init__(sys=sys, backend="mjx", n_frames=self._n_frames)
        self._init_q = jp.asarray(sys.init_q)
        self._torso_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "torso")

    # -- task-specific hooks -------------------------------------------------------------------------------------
    def _sample_start(self, rng: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Returns (xy [2], yaw []) of a new episode's start."""
        raise NotImplementedError

    def _progress(self, xy: jax.Array) -> jax.Array:
        """A scalar that increases toward the goal (m), for the dense reward."""
        raise NotImplementedError

    def _goal_distance(self, xy: jax.Array) -> jax.Array:
        raise NotImplementedError

    # -- the env contract ----------------------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        rng_start, rng_q, rng_qd = jax.random.split(rng, 3)
        xy, yaw = self._sample_start(rng_start)
        noise = self.config.reset_noise_scale
        q = self._init_q + jax.random.uniform(rng_q, (self.sys.q_size(),), minval=-noise, maxval=noise)
        q = q.at[0:2].set(xy)
        q = q.at[3:7].set(_yaw_quat(yaw))
        qd = noise * jax.random.normal(rng_qd, (self.sys.qd_size(),))
        pipeline_state = self.pipeline_init(q, qd)
        obs = self._get_obs(pipeline_state)
        zero = jp.zeros(())
        metrics = {name: zero for name in self._metric_names()}
        metrics["distance"] = self._goal_distance(xy)
        metrics["x"], metrics["y"] = xy[0], xy[1]
        return State(pipeline_state, obs, zero, zero, metrics, {})

    def _metric_names(self) -> tuple[str, ...]:
        return (
            "dense_reward", "reward_progress", "reward_healthy", "reward_ctrl", "reward_success",
            "success", "unhealthy", "nan", "distance", "x", "y",
        )  # fmt: skip

    def step(self, state: State, action: jax.Array) -> State:
        check_action(action, self.action_size, type(self).__name__)
        ps0 = state.pipeline_state
        # in the physics' own dtype, strongly typed: a weakly typed action (`jp.full(8, 0.3)`) would make the next
        # state's `ctrl` weakly typed, and a jitted step fed its own output would compile a second program
        action = jp.clip(jp.asarray(action, ps0.ctrl.dtype), -1.0, 1.0)
        ps = self.pipeline_step(ps0, action)
        finite = physics_is_finite(ps)
        xy0 = ps0.qpos[0:2]
        xy = jp.where(finite, ps.qpos[0:2], xy0)
        z = ps.qpos[2]
        lo, hi = self.config.healthy_z_range
        healthy = (z >= lo) & (z <= hi) & finite
        distance = self._goal_distance(xy)
        success = (distance <= self._success_radius) & finite

        cfg = self.config
        progress = (self._progress(xy) - self._progress(xy0)) / self.dt
        r_progress = cfg.progress_weight * progress
        r_healthy = cfg.healthy_reward * jp.ones(())
        r_ctrl = -cfg.ctrl_cost_weight * jp.sum(jp.square(action))
        r_success = cfg.success_reward * success.astype(jp.float32)
        dense = r_progress + r_healthy + r_ctrl + r_success

        obs = self._get_obs(ps)
        obs = jp.where(finite, obs, jp.zeros_like(obs))
        done = (success | ~healthy).astype(jp.float32)
        reward = success.astype(jp.float32)
        metrics = dict(
            dense_reward=jp.where(finite, dense, 0.0),
            reward_progress=jp.where(finite, r_progress, 0.0),
            reward_healthy=r_healthy,
            reward_ctrl=r_ctrl,
            reward_success=r_success,
            success=success.astype(jp.float32),
            unhealthy=(~healthy).astype(jp.float32),
            nan=(~finite).astype(jp.float32),
            distance=distance,
            x=xy[0],
            y=xy[1],
        )
        return state.replace(pipeline_state=ps, obs=obs, reward=reward, done=done, metrics=metrics)

    def _get_obs(self, pipeline_state) -> jax.Array:
        """The 29-number observation (see the module docstring), float32."""
        return jp.concatenate([pipeline_state.qpos, pipeline_state.qvel]).astype(jp.float32)

    def planar_position(self, state: State) -> jax.Array:
        """Torso (x, y) `[..., 2]` of a (possibly batched) state."""
        return state.pipeline_state.qpos[..., 0:2]


# ---------------------------------------------------------------------------------------------------------------
# ant_target
# ---------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class AntTargetConfig(AntConfig):
    """ant_target: reach the centre of a circle from a random point of an arc of it (paper, Section 4)."""

    episode_length: int = 500
    """Time limit in control steps (0.05 s each)."""
    radius: float = 5.0
    """Radius of the circle (m); the target is its centre, the world origin."""
    arc_degrees: float = 45.0
    """Angular width of the start arc (degrees)."""
    arc_center_degrees: float = 0.0
    """Angle of the arc's middle, measured from the world +x axis (degrees)."""
    success_radius: float = 0.5
    """Success when the torso is within this distance of the target (m)."""

    def validate(self) -> None:
        super().validate()
        if self.radius <= 0 or self.success_radius <= 0:
            raise ValueError("radius and success_radius must be positive")
        if self.success_radius >= self.radius:
            raise ValueError(f"success_radius ({self.success_radius}) must be below radius ({self.radius})")
        if not 0 <= self.arc_degrees <= 360:
            raise ValueError(f"arc_degrees must be in [0, 360], got {self.arc_degrees}")


class AntTarget(_AntTask):
    """The ant walks from a random point of a 45-degree arc of a 5 m circle to the circle's centre.

    Sparse reward +1 (and termination) within `success_radius` of the centre. Dense reward (for experts, in
    `metrics`): `progress_weight` * (decrease of the distance to the target) / dt + healthy - ctrl cost
    + `success_reward` on reaching it.
    """

    def __init__(self, config: AntTargetConfig | None = None):
        config = config or AntTargetConfig()
        config.validate()
        model = build_ant_model(
            name="ant_target",
            target=(0.0, 0.0, config.success_radius),
            iterations=config.solver_iterations,
            ls_iterations=config.ls_iterations,
            camera=(config.radius / 2, 0.0, 2.5 * config.radius),
            fuse_static=config.fuse_static,
        )
        super().__init__(config, model)
        self._success_radius = config.success_radius

    def _sample_start(self, rng: jax.Array) -> tuple[jax.Array, jax.Array]:
        rng_arc, rng_yaw = jax.random.split(rng)
        half = math.radians(self.config.arc_degrees) / 2
        centre = math.radians(self.config.arc_center_degrees)
        theta = centre + jax.random.uniform(rng_arc, (), minval=-half, maxval=half)
        xy = self.config.radius * jp.array([jp.cos(theta), jp.sin(theta)])
        yaw = jax.random.uniform(rng_yaw, (), minval=-jp.pi, maxval=jp.pi)
        return xy, yaw

    def _goal_distance(self, xy: jax.Array) -> jax.Array:
        return jp.sqrt(jp.sum(jp.square(xy)) + 1e-12)

    def _progress(self, xy: jax.Array) -> jax.Array:
        return -self._goal_distance(xy)


# ---------------------------------------------------------------------------------------------------------------
# ant_maze
# ---------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class AntMazeConfig(AntConfig):
    """ant_maze: the U-maze of Goal-GAN (Florensa, Held et al., ICML 2018) with 2 m cells and 1 m walls."""

    episode_length: int = 1000
    """Time limit in control steps (0.05 s each)."""
    cell_size: float = 2.0
    """Side of one maze cell (m): rllab's maze_size_scaling."""
    wall_height: float = 1.0
    """Height of the walls (m)."""
    success_radius: float = 1.0
    """Success when the torso is within this distance of the goal cell's centre (m)."""
    start_noise: float = 0.0
    """Half-width (m) of a uniform perturbation of the start position around the S cell's centre (0: exact)."""
    wall_collision: str = "planes"
    """How walls collide: "planes" (the closed border ring through its 4 inner faces, interior walls as boxes;
    exact inside the maze and cheaper in MJX), "boxes" (every merged wall box collides) or "capsules" (the ring as
    with "planes", each interior wall as 2 horizontal capsules, `envs_mjx.maze.wall_capsules`: another world, whose
    long faces are within 3.2 cm of the box's but whose free end is round; the committed ant_maze experts and sets
    were recorded with "planes")."""
    max_wall_contacts: int = 16
    """MJX keeps only this many of the deepest ant-wall contacts per physics step (its `max_contact_points`, per
    condim group: the 4 foot-floor contacts form their own group, never dropped since the value is 0 or >= 4);
    0 keeps all of them."""
    wall_condim: int = 1
    """Contact dimensionality of ant-wall contacts: 1 = frictionless (1 solver row each), 3 = with friction (4)."""
    max_wall_pairs: int = 0
    """MJX evaluates only this many of the ant-wall pairs of each collision function with no plane (those of the
    interior walls: 12 leg capsule-box pairs and 1 torso sphere-box pair by default), the nearest by the gap between
    bounding spheres, ranked per env every physics step (its `max_geom_pairs`); pair groups with a plane (border
    faces, floor) are never culled; 0 evaluates them all. The world is the same only as long as every pair in
    contact is among the nearest; a touching pair left out loses its contact that step, which happens often here:
    the pairs share one box, so they rank by the distance to its centre, not to its faces (see the module
    docstring)."""
    hip_wall_contacts: bool = True
    """Whether the four hip segments (the capsules welded to the torso, `envs_mjx.ant_model.HIP_GEOMS`) collide
    with the walls. False drops 20 of the 65 wall pairs: those segments lie inside the torso sphere and the thighs'
    round ends but for a sliver at most 8.2 mm thick, and their contacts against the border planes repeat the
    thighs' contact at each hip joint (counted twice with True) or lie 0.17 m above the torso's own."""

    def validate(self) -> None:
        super().validate()
        if self.cell_size <= 0 or self.wall_height <= 0 or self.success_radius <= 0:
            raise ValueError("cell_size, wall_height and success_radius must be positive")
        if self.start_noise < 0 or self.start_noise >= self.cell_size / 2:
            raise ValueError(f"start_noise must be in [0, cell_size / 2), got {self.start_noise}")
        if self.wall_collision not in ("planes", "boxes", "capsules"):
            raise ValueError(f"wall_collision must be 'planes', 'boxes' or 'capsules', got {self.wall_collision!r}")
        if self.max_wall_contacts < 0 or 0 < self.max_wall_contacts < 4:
            raise ValueError(
                f"max_wall_contacts must be 0 (keep all) or >= 4, got {self.max_wall_contacts}: MJX caps every condim "
                "group at it, and below 4 it would drop the 4 foot-floor contacts too"
            )
        if self.max_wall_pairs < 0:
            raise ValueError(f"max_wall_pairs must be >= 0, got {self.max_wall_pairs}")
        if self.max_wall_contacts and self.wall_condim == 3:
            raise ValueError("max_wall_contacts needs wall_condim=1 (with 3, floor and wall contacts share one group)")
        if self.wall_condim not in (1, 3):
            raise ValueError(f"wall_condim must be 1 or 3, got {self.wall_condim}")


class AntMaze(_AntTask):
    """The ant walks through the U-maze from S (row 1, column 1) to G (row 3, column 1).

    World frame (rllab's): S's centre is the origin, columns grow along +x and rows along +y, so with 2 m cells G is
    at (0, 4): 4 m from S in a straight line and 12 m along the U through the cell centres. The walls are few merged
    boxes (`merge_wall_boxes`), 1 m high, colliding with the torso, legs and feet. Sparse reward +1 (and
    termination) within `success_radius` of G. Dense reward (for experts, in `metrics`): `progress_weight` *
    (increase of the geodesic progress along the U's centre line) / dt + healthy - ctrl cost.
    """

    structure = U_MAZE

    def __init__(self, config: AntMazeConfig | None = None):
        config = config or AntMazeConfig()
        config.validate()
        s = config.cell_size
        start, goal = find_cell(self.structure, "S"), find_cell(self.structure, "G")
        centre = maze_cells(self.structure, s, start)
        boxes = merge_wall_boxes(self.structure)
        walls, self.num_wall_geoms = maze_wall_geoms(
            self.structure, centre, boxes, cell_size=s, wall_height=config.wall_height, collision=config.wall_collision
        )
        gx, gy = centre(*goal)
        model = build_ant_model(
            name="ant_maze",
            walls=walls,
            target=(gx, gy, config.success_radius),
            iterations=config.solver_iterations,
            ls_iterations=config.ls_iterations,
            camera=(s, s, 7.0 * s),
            wall_condim=config.wall_condim,
            max_contact_points=config.max_wall_contacts,
            max_geom_pairs=config.max_wall_pairs,
            hip_walls=config.hip_wall_contacts,
            fuse_static=config.fuse_static,
        )
        super().__init__(config, model)
        self.wall_boxes = [
            (
                centre(r0, c0)[0] - s / 2,
                centre(r0, c0)[1] - s / 2,
                centre(r1, c1)[0] + s / 2,
                centre(r1, c1)[1] + s / 2,
            )
            for r0, c0, r1, c1 in boxes
        ]
        self._success_radius = config.success_radius
        self._floor_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._goal = jp.array([gx, gy], dtype=jp.float32)
        self._set_centre_line(np.array([centre(r, c) for r, c in maze_path(self.structure, start, goal)]))

    def _set_centre_line(self, cells: np.ndarray) -> None:
        """The U's centre line through the cell centres `cells` `[K, 2]`, simplified, as segments for progress."""
        path = simplify_polyline(np.asarray(cells, dtype=np.float64))
        seg_len = np.linalg.norm(np.diff(path, axis=0), axis=1)
        self.centre_line = path
        self.path_length = float(seg_len.sum())
        self._seg_a = jp.asarray(path[:-1], dtype=jp.float32)
        self._seg_d = jp.asarray(np.diff(path, axis=0), dtype=jp.float32)
        self._seg_len = jp.asarray(seg_len, dtype=jp.float32)
        self._seg_cum = jp.asarray(np.concatenate([[0.0], np.cumsum(seg_len)[:-1]]), dtype=jp.float32)

    def contact_summary(self) -> dict[str, int]:
        """Collision pairs and contact slots MJX evaluates every physics step, floor and walls apart;
        `wall_pairs_evaluated`: the wall pairs left after the `max_wall_pairs` cull."""
        from mujoco.mjx._src import collision_driver

        cull = self.config.max_wall_pairs
        evaluated = 0
        for key, geoms in collision_driver._geom_groups(self.mj_model).items():
            planes = mujoco.mjtGeom.mjGEOM_PLANE in (int(key.types[0]), int(key.types[1]))
            wall = [g for g in geoms if self._floor_id not in g[:2]]
            evaluated += len(wall) if planes or not cull else min(len(wall), cull)
        summary = collision_summary(self.mj_model)
        return {**summary, "wall_geoms": self.num_wall_geoms, "wall_pairs_evaluated": evaluated}

    @property
    def goal(self) -> jax.Array:
        """The goal's world (x, y)."""
        return self._goal

    def _sample_start(self, rng: jax.Array) -> tuple[jax.Array, jax.Array]:
        rng_xy, rng_yaw = jax.random.split(rng)
        n = self.config.start_noise
        xy = jax.random.uniform(rng_xy, (2,), minval=-n, maxval=n)
        yaw = jax.random.uniform(rng_yaw, (), minval=-jp.pi, maxval=jp.pi)
        return xy, yaw

    def _goal_distance(self, xy: jax.Array) -> jax.Array:
        return jp.sqrt(jp.sum(jp.square(xy - self._goal)) + 1e-12)

    def geodesic_progress(self, xy: jax.Array) -> jax.Array:
        """Arc length (m) of the projection of `xy` `[..., 2]` onto the U's centre line (0 at S, 12 m at G)."""
        rel = xy[..., None, :] - self._seg_a  # [..., S, 2]
        t = jp.clip(jp.sum(rel * self._seg_d, -1) / jp.square(self._seg_len), 0.0, 1.0)  # [..., S]
        foot = self._seg_a + t[..., None] * self._seg_d
        dist2 = jp.sum(jp.square(xy[..., None, :] - foot), -1)
        best = jp.argmin(dist2, axis=-1)
        along = self._seg_cum + t * self._seg_len
        return jp.take_along_axis(along, best[..., None], axis=-1)[..., 0]

    def _progress(self, xy: jax.Array) -> jax.Array:
        return self.geodesic_progress(xy)
