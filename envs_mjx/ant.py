"""The paper's two Ant tasks as MJX step functions: `ant_target` (reach the centre of a circle) and `ant_maze` (U-maze).

The robot is brax's ant (same bodies, joints, gears, masses and init pose) with one change for the maze: brax lets
only its feet collide (every other geom has contype 0), which is fine on a floor but lets the torso and legs pass
through walls. Here collision bits are

  bit 0 (1): the floor      -- collides with the four feet only (brax's 4 foot-floor pairs),
  bit 1 (2): the maze walls -- collide with the torso sphere and all 12 leg capsules (each foot sphere lies inside
             its ankle capsule, so feet need no wall pairs of their own).

Wall contacts are frictionless (condim 1, set through the walls' geom priority): one constraint row per contact
instead of four, the largest single saving in MJX's solver. `AntMaze.contact_summary()` counts the pairs and
contacts the walls add.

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

from envs_mjx.base import MjxTask, check_action, collision_summary, physics_is_finite

_FLOOR_BIT = 1
_WALL_BIT = 2

# brax's ant.xml, with collision bits made explicit (see the module docstring) and {walls} where the maze goes.
_ANT_XML = """
<mujoco model="{name}">
  <compiler angle="degree" coordinate="local" inertiafromgeom="true"/>
  <option timestep="0.01" iterations="{iterations}" ls_iterations="{ls_iterations}" solver="Newton">
    <flag eulerdamp="disable"/>
  </option>
  <custom>
    {custom}
    <numeric data="0.0 0.0 0.55 1.0 0.0 0.0 0.0 0.0 1.0 0.0 -1.0 0.0 -1.0 0.0 1.0" name="init_qpos"/>
  </custom>
  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom contype="0" conaffinity="0" condim="3" density="5.0" friction="1 0.5 0.5" rgba="0.4 0.33 0.26 1.0"/>
    <default class="body">
      <geom contype="{body_contype}" conaffinity="0"/>
    </default>
    <default class="foot">
      <geom contype="{foot_contype}" conaffinity="0"/>
    </default>
    <default class="wall">
      <geom contype="0" conaffinity="{wall_bit}" rgba="0.55 0.55 0.7 1" condim="{wall_condim}" priority="1"/>
    </default>
    <default class="wall_visual">
      <geom contype="0" conaffinity="0" rgba="0.55 0.55 0.7 1"/>
    </default>
  </default>
  <asset>
    <texture builtin="checker" height="100" name="texplane" rgb1="0 0 0" rgb2="0.8 0.8 0.8" type="2d" width="100"/>
    <material name="MatPlane" reflectance="0.5" shininess="1" specular="1" texrepeat="60 60" texture="texplane"/>
  </asset>
  <worldbody>
    <light cutoff="100" diffuse="1 1 1" dir="-0 0 -1.3" directional="true" exponent="1" pos="0 0 1.3"
           specular=".1 .1 .1"/>
    <geom conaffinity="{floor_bit}" condim="3" material="MatPlane" name="floor" pos="0 0 0" size="40 40 40"
          type="plane" rgba="0.5 0.5 0.5 1.0"/>
    <camera name="overview" pos="{cam_x} {cam_y} {cam_z}" xyaxes="1 0 0 0 1 0"/>
    {walls}
    {target}
    <body name="torso" pos="0 0 0.75">
      <camera name="track" mode="trackcom" pos="0 -3 0.3" xyaxes="1 0 0 0 0 1"/>
      <geom name="torso_geom" class="body" pos="0 0 0" size="0.25" type="sphere"/>
      <joint armature="0" damping="0" limited="false" margin="0.01" name="root" pos="0 0 0" type="free"/>
      <body name="front_left_leg" pos="0 0 0">
        <geom class="body" fromto="0.0 0.0 0.0 0.2 0.2 0.0" name="aux_1_geom" size="0.08" type="capsule"/>
        <body name="aux_1" pos="0.2 0.2 0">
          <joint axis="0 0 1" name="hip_1" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom class="body" fromto="0.0 0.0 0.0 0.2 0.2 0.0" name="left_leg_geom" size="0.08" type="capsule"/>
          <body pos="0.2 0.2 0">
            <joint axis="-1 1 0" name="ankle_1" pos="0.0 0.0 0.0" range="30 70" type="hinge"/>
            <geom class="body" fromto="0.0 0.0 0.0 0.4 0.4 0.0" name="left_ankle_geom" size="0.08" type="capsule"/>
            <geom class="foot" name="left_foot_geom" pos="0.4 0.4 0" size="0.08" type="sphere" mass="0"/>
          </body>
        </body>
      </body>
      <body name="front_right_leg" pos="0 0 0">
        <geom class="body" fromto="0.0 0.0 0.0 -0.2 0.2 0.0" name="aux_2_geom" size="0.08" type="capsule"/>
        <body name="aux_2" pos="-0.2 0.2 0">
          <joint axis="0 0 1" name="hip_2" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom class="body" fromto="0.0 0.0 0.0 -0.2 0.2 0.0" name="right_leg_geom" size="0.08" type="capsule"/>
          <body pos="-0.2 0.2 0">
            <joint axis="1 1 0" name="ankle_2" pos="0.0 0.0 0.0" range="-70 -30" type="hinge"/>
            <geom class="body" fromto="0.0 0.0 0.0 -0.4 0.4 0.0" name="right_ankle_geom" size="0.08" type="capsule"/>
            <geom class="foot" name="right_foot_geom" pos="-0.4 0.4 0" size="0.08" type="sphere" mass="0"/>
          </body>
        </body>
      </body>
      <body name="back_leg" pos="0 0 0">
        <geom class="body" fromto="0.0 0.0 0.0 -0.2 -0.2 0.0" name="aux_3_geom" size="0.08" type="capsule"/>
        <body name="aux_3" pos="-0.2 -0.2 0">
          <joint axis="0 0 1" name="hip_3" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom class="body" fromto="0.0 0.0 0.0 -0.2 -0.2 0.0" name="back_leg_geom" size="0.08" type="capsule"/>
          <body pos="-0.2 -0.2 0">
            <joint axis="-1 1 0" name="ankle_3" pos="0.0 0.0 0.0" range="-70 -30" type="hinge"/>
            <geom class="body" fromto="0.0 0.0 0.0 -0.4 -0.4 0.0" name="third_ankle_geom" size="0.08" type="capsule"/>
            <geom class="foot" name="third_foot_geom" pos="-0.4 -0.4 0" size="0.08" type="sphere" mass="0"/>
          </body>
        </body>
      </body>
      <body name="right_back_leg" pos="0 0 0">
        <geom class="body" fromto="0.0 0.0 0.0 0.2 -0.2 0.0" name="aux_4_geom" size="0.08" type="capsule"/>
        <body name="aux_4" pos="0.2 -0.2 0">
          <joint axis="0 0 1" name="hip_4" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom class="body" fromto="0.0 0.0 0.0 0.2 -0.2 0.0" name="rightback_leg_geom" size="0.08" type="capsule"/>
          <body pos="0.2 -0.2 0">
            <joint axis="1 1 0" name="ankle_4" pos="0.0 0.0 0.0" range="30 70" type="hinge"/>
            <geom class="body" fromto="0.0 0.0 0.0 0.4 -0.4 0.0" name="fourth_ankle_geom" size="0.08" type="capsule"/>
            <geom class="foot" name="fourth_foot_geom" pos="0.4 -0.4 0" size="0.08" type="sphere" mass="0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_4" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_4" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_1" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_1" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_2" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_2" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_3" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_3" gear="150"/>
  </actuator>
</mujoco>
"""

#: The maze of Florensa, Held et al. (Goal-GAN, ICML 2018): rows top to bottom, 1 = wall, border included.
U_MAZE = (
    (1, 1, 1, 1, 1),
    (1, "S", 0, 0, 1),
    (1, 1, 1, 0, 1),
    (1, "G", 0, 0, 1),
    (1, 1, 1, 1, 1),
)


def build_ant_model(
    *,
    name: str = "ant",
    walls_xml: str = "",
    target_xml: str = "",
    iterations: int = 1,
    ls_iterations: int = 4,
    camera: tuple[float, float, float] = (0.0, 0.0, 12.0),
    wall_condim: int = 1,
    max_contact_points: int = -1,
) -> mujoco.MjModel:
    """Compiles the ant (plus optional walls and a visual target) with the solver options MJX will run.

    MJX reads its `max_contact_points` numeric as `numeric_data[id]` (not through `numeric_adr`), so that numeric
    must come first in <custom>, before the 15-number `init_qpos`.
    """
    xml = _ANT_XML.format(
        name=name,
        custom=(f'<numeric data="{max_contact_points}" name="max_contact_points"/>' if max_contact_points > 0 else ""),
        iterations=iterations,
        ls_iterations=ls_iterations,
        body_contype=_WALL_BIT if walls_xml else 0,
        foot_contype=_FLOOR_BIT,
        wall_bit=_WALL_BIT,
        wall_condim=wall_condim,
        floor_bit=_FLOOR_BIT,
        walls=walls_xml,
        target=target_xml,
        cam_x=camera[0],
        cam_y=camera[1],
        cam_z=camera[2],
    )
    return mujoco.MjModel.from_xml_string(xml)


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
        action = jp.clip(action, -1.0, 1.0)
        ps0 = state.pipeline_state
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
        target = (
            f'<geom name="target" type="cylinder" pos="0 0 0.005" size="{config.success_radius} 0.005" '
            'contype="0" conaffinity="0" rgba="0.9 0.2 0.2 0.6"/>'
        )
        model = build_ant_model(
            name="ant_target",
            target_xml=target,
            iterations=config.solver_iterations,
            ls_iterations=config.ls_iterations,
            camera=(config.radius / 2, 0.0, 2.5 * config.radius),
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
def maze_cells(structure, cell_size: float, origin_cell: tuple[int, int]):
    """World-frame (x, y) of a cell's centre: column -> +x, row -> +y, the origin at `origin_cell` (rllab's layout)."""
    r0, c0 = origin_cell

    def centre(row: int, col: int) -> tuple[float, float]:
        return ((col - c0) * cell_size, (row - r0) * cell_size)

    return centre


def merge_wall_boxes(structure) -> list[tuple[int, int, int, int]]:
    """Covers the wall cells with few axis-aligned rectangles `(row0, col0, row1, col1)` (inclusive).

    Greedy: grow each uncovered wall cell right as far as possible, then down while the whole row span is wall.
    """
    rows, cols = len(structure), len(structure[0])
    is_wall = [[structure[r][c] == 1 for c in range(cols)] for r in range(rows)]
    covered = [[False] * cols for _ in range(rows)]
    boxes = []
    for r in range(rows):
        for c in range(cols):
            if not is_wall[r][c] or covered[r][c]:
                continue
            c1 = c
            while c1 + 1 < cols and is_wall[r][c1 + 1] and not covered[r][c1 + 1]:
                c1 += 1
            r1 = r
            while r1 + 1 < rows and all(is_wall[r1 + 1][k] and not covered[r1 + 1][k] for k in range(c, c1 + 1)):
                r1 += 1
            for rr in range(r, r1 + 1):
                for cc in range(c, c1 + 1):
                    covered[rr][cc] = True
            boxes.append((r, c, r1, c1))
    return boxes


def _find(structure, tag: str) -> tuple[int, int]:
    for r, row in enumerate(structure):
        for c, v in enumerate(row):
            if v == tag:
                return r, c
    raise ValueError(f"maze structure has no {tag!r} cell")


def maze_path(structure, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """The shortest 4-connected path of free cells from `start` to `goal` (breadth-first search), cells inclusive."""
    rows, cols = len(structure), len(structure[0])
    prev = {start: None}
    queue = [start]
    while queue:
        cell = queue.pop(0)
        if cell == goal:
            break
        r, c = cell
        for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if 0 <= nr < rows and 0 <= nc < cols and structure[nr][nc] != 1 and (nr, nc) not in prev:
                prev[(nr, nc)] = cell
                queue.append((nr, nc))
    if goal not in prev:
        raise ValueError("maze structure: the goal cannot be reached from the start")
    path, cell = [], goal
    while cell is not None:
        path.append(cell)
        cell = prev[cell]
    return path[::-1]


def simplify_polyline(points: np.ndarray) -> np.ndarray:
    """Drops the interior points of straight runs of a polyline `[K, 2]`."""
    keep = [0]
    for i in range(1, len(points) - 1):
        d0, d1 = points[i] - points[keep[-1]], points[i + 1] - points[i]
        if abs(d0[0] * d1[1] - d0[1] * d1[0]) > 1e-9:
            keep.append(i)
    keep.append(len(points) - 1)
    return points[keep]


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
    exact inside the maze and cheaper in MJX) or "boxes" (every merged wall box collides)."""
    max_wall_contacts: int = 16
    """MJX keeps only this many of the deepest ant-wall contacts per physics step (its `max_contact_points`, per
    condim group: the 4 foot-floor contacts form their own group and are never dropped); 0 keeps all of them."""
    wall_condim: int = 1
    """Contact dimensionality of ant-wall contacts: 1 = frictionless (1 solver row each), 3 = with friction (4)."""

    def validate(self) -> None:
        super().validate()
        if self.cell_size <= 0 or self.wall_height <= 0 or self.success_radius <= 0:
            raise ValueError("cell_size, wall_height and success_radius must be positive")
        if self.start_noise < 0 or self.start_noise >= self.cell_size / 2:
            raise ValueError(f"start_noise must be in [0, cell_size / 2), got {self.start_noise}")
        if self.wall_collision not in ("planes", "boxes"):
            raise ValueError(f"wall_collision must be 'planes' or 'boxes', got {self.wall_collision!r}")
        if self.max_wall_contacts < 0:
            raise ValueError(f"max_wall_contacts must be >= 0, got {self.max_wall_contacts}")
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
        s, h = config.cell_size, config.wall_height
        start, goal = _find(self.structure, "S"), _find(self.structure, "G")
        centre = maze_cells(self.structure, s, start)
        rows, cols = len(self.structure), len(self.structure[0])

        def box_xml(name: str, cls: str, r0: int, c0: int, r1: int, c1: int) -> str:
            (x0, y0), (x1, y1) = centre(r0, c0), centre(r1, c1)
            return (
                f'<geom name="{name}" class="{cls}" type="box" pos="{(x0 + x1) / 2} {(y0 + y1) / 2} {h / 2}" '
                f'size="{(x1 - x0 + s) / 2} {(y1 - y0 + s) / 2} {h / 2}"/>'
            )

        boxes = merge_wall_boxes(self.structure)
        walls = []
        if config.wall_collision == "boxes":
            walls += [box_xml(f"wall_{i}", "wall", *b) for i, b in enumerate(boxes)]
            self.num_wall_geoms = len(boxes)
        else:
            # The closed border ring is drawn as boxes but collides through its four inner faces (planes), exact for
            # anything inside the maze; interior walls (not on the ring) stay colliding boxes.
            if not all(self.structure[r][c] == 1 for r in range(rows) for c in range(cols)
                       if r in (0, rows - 1) or c in (0, cols - 1)):  # fmt: skip
                raise ValueError("wall_collision='planes' needs a maze whose border ring is all walls")
            walls += [box_xml(f"wall_visual_{i}", "wall_visual", *b) for i, b in enumerate(boxes)]
            (x_lo, y_lo), (x_hi, y_hi) = centre(0, 0), centre(rows - 1, cols - 1)
            x_lo, y_lo, x_hi, y_hi = x_lo + s / 2, y_lo + s / 2, x_hi - s / 2, y_hi - s / 2
            for name, pos, axis in (
                ("west", (x_lo, 0.0), "1 0 0"), ("east", (x_hi, 0.0), "-1 0 0"),
                ("south", (0.0, y_lo), "0 1 0"), ("north", (0.0, y_hi), "0 -1 0"),
            ):  # fmt: skip
                walls.append(
                    f'<geom name="border_{name}" class="wall" type="plane" pos="{pos[0]} {pos[1]} {h / 2}" '
                    f'zaxis="{axis}" size="{h / 2} {h / 2} 0.1" rgba="0 0 0 0"/>'
                )
            interior = [
                tuple(1 if v == 1 and 0 < r < rows - 1 and 0 < c < cols - 1 else 0 for c, v in enumerate(row))
                for r, row in enumerate(self.structure)
            ]
            inner = merge_wall_boxes(interior)
            walls += [box_xml(f"wall_{i}", "wall", *b) for i, b in enumerate(inner)]
            self.num_wall_geoms = 4 + len(inner)
        gx, gy = centre(*goal)
        target = (
            f'<geom name="target" type="cylinder" pos="{gx} {gy} 0.005" size="{config.success_radius} 0.005" '
            'contype="0" conaffinity="0" rgba="0.9 0.2 0.2 0.6"/>'
        )
        model = build_ant_model(
            name="ant_maze",
            walls_xml="\n    ".join(walls),
            target_xml=target,
            iterations=config.solver_iterations,
            ls_iterations=config.ls_iterations,
            camera=(s, s, 7.0 * s),
            wall_condim=config.wall_condim,
            max_contact_points=config.max_wall_contacts,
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
        self._goal = jp.array([gx, gy], dtype=jp.float32)
        path = np.array([centre(r, c) for r, c in maze_path(self.structure, start, goal)], dtype=np.float64)
        path = simplify_polyline(path)
        seg_len = np.linalg.norm(np.diff(path, axis=0), axis=1)
        self.centre_line = path
        self.path_length = float(seg_len.sum())
        self._seg_a = jp.asarray(path[:-1], dtype=jp.float32)
        self._seg_d = jp.asarray(np.diff(path, axis=0), dtype=jp.float32)
        self._seg_len = jp.asarray(seg_len, dtype=jp.float32)
        self._seg_cum = jp.asarray(np.concatenate([[0.0], np.cumsum(seg_len)[:-1]]), dtype=jp.float32)

    def contact_summary(self) -> dict[str, int]:
        """Collision pairs and contact slots MJX evaluates every physics step, floor and walls apart."""
        return {**collision_summary(self.mj_model), "wall_geoms": self.num_wall_geoms}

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
