"""ball_maze: MERL's circular ball-in-maze game (BiMGame) as an MJX step function, with a pure-JAX pixel renderer.

Tilt a round board to roll a steel ball from the outermost ring, through gated walls, to the centre.

Geometry (board frame, metres; from MERL's published board measurements)
========================================================================

  | wall | radius band (in, out) | gates (centre angles)  | nominal width | mid-radius |
  |------|-----------------------|------------------------|---------------|------------|
  | 0    | 0.0160 - 0.0212       | 180 deg                | ~49 deg       | 0.0186     |
  | 1    | 0.036  - 0.041        | 45 + k * 90 deg        | ~21 deg       | 0.0385     |
  | 2    | 0.056  - 0.061        | k * 90 deg             | ~14.5 deg     | 0.0585     |
  | 3    | 0.076  - 0.082        | 45 + k * 90 deg        | ~11 deg       | 0.079      |
  | rim  | 0.097  - 0.127        | closed                 |               |            |

Board radius 0.128 m; ball radius 6.35 mm, mass 8.4 g. The ball's *ring* is the number of walls whose mid-radius lies
inside the ball centre's radius: ring 0 is the goal disk, rings 1-4 the channels between walls (centre lines 0.0286,
0.0485, 0.0685, 0.0895 m). The ball starts at rest at a uniformly random angle on ring 4's centre line. Angles are
measured in the board's x-y plane from +x toward +y.

Gates: taken literally the widths leave the 12.7 mm ball under 0.3 mm a side at walls 0 and 1, so every gate's clear
chord (the gap between the two wall ends) is made at least `gate_clearance` (1.15) ball diameters; this widens the
gates of walls 0-2 and keeps wall 3's.

Walls as capsules
-----------------
Each wall is a chain of *capsule* chords lying in the board plane at the height of the ball's centre (sphere-capsule
collision is closed-form in MJX; sphere-box goes through MJX's convex path and costs far more). A chord of angular span
phi sags r (1 - cos(phi / 2)) inside its arc; the chord radius is set so that both faces of the wall deviate from the
nominal band by at most half the sag, and each wall arc gets the fewest chords that keep that deviation within
`wall_tolerance` (default 0.5 mm, which is about a fifth of the 2.3 mm play the ball has in a channel). The capsule
radius is half the band's thickness (15 mm for the rim, whose outer face nothing touches). With the defaults the board
has 80 wall capsules (`BallMaze.num_wall_geoms`: 8, 12, 16 and 20 for walls 0-3, 24 for the rim). The ball can
neither tunnel through a capsule (it moves < 4 mm per physics step) nor jump over one (the capsule's axis is at its
centre's height: every wall normal is horizontal).

Physics: the board is a mocap body (nv = 6: the free ball only) holding the floor (a plane: one sphere-plane contact,
with friction, so the ball rolls) and the wall capsules (frictionless, condim 1: one solver row each). Only ball-floor
and ball-wall pairs exist (ball contype 1 / conaffinity 0, board geoms contype 0 / conaffinity 1). MJX keeps only the
`max_wall_contacts` deepest ball-wall contacts (its `max_contact_points` custom numeric, per condim group: the floor
contact is in its own group). Newton solver, 1 iteration, 4 line-search iterations (brax's MJX settings). The MJCF
is `envs_mjx/assets/ball_maze.xml`; `envs_mjx.board.build_model` adds the walls and the config's settings by MjSpec.

Actions and dynamics
--------------------
Five discrete actions (an int32 scalar; values outside 0-4 are clipped into range):

  | action | effect                                                                      |
  |--------|-----------------------------------------------------------------------------|
  | 0      | no-op                                                                       |
  | 1      | tilt_x += tilt_step (rotation about the board's x axis: +y side up, ball rolls toward -y) |
  | 2      | tilt_x -= tilt_step (ball rolls toward +y)                                  |
  | 3      | tilt_y += tilt_step (rotation about the board's y axis: -x side up, ball rolls toward +x) |
  | 4      | tilt_y -= tilt_step (ball rolls toward -x)                                  |

Each tilt angle is clipped to +/- `max_tilt_deg`. The board's orientation is R = Rx(tilt_x) Ry(tilt_y) about its
centre. One control step is `control_dt` (1/30 s) split into `physics_substeps` (5) physics steps over which the
tilt moves linearly from the old to the new angles.

Observations
------------
`obs_type="state"`: 6 float32 numbers, board frame: ball x, y (m), ball vx, vy (m/s), tilt_x, tilt_y (rad).
`obs_type="pixels"`: one `[84, 84, 3]` uint8 RGB top-down frame in the board frame (the camera tilts with the
board), rendered by `render_pixels` inside `step`: a precomputed image of the floor and walls (rasterised in NumPy
from the capsules the physics uses) and the ball as a shaded disc whose brightest pixel is the one holding its
centre. Row 0 is the board's +y edge, column 0 its -x edge; the frame spans +/- `view_half_width` (0.1 m).

Rewards, metrics, termination
-----------------------------
`reward` is the sparse +1 on the step that reaches ring 0 (success; the episode ends). The dense progress signal
(for experts): potential = ring + (angular distance to the nearest gate of the next wall inward) / (its largest
possible value), 0 in ring 0; `metrics["dense_reward"]` = previous potential - current (positive is progress),
split into `progress_ring` and `progress_angle`. The episode also ends when the ball leaves the board (board-frame
radius > 0.128 m, or its centre below the board plane or more than 0.05 m above it: `metrics["off_board"]`) or on a
NaN (`metrics["nan"]`); the time limit (`episode_length`, default 2000 steps, 66.7 s) comes from the training
wrapper. `info["ring"]` (int32) and `info["ball_xy"]` (float32 [2]) describe the state the step reached; under
`RealResetWrapper` they restart with a new episode, and `info["final_info"]` keeps the finished episode's values.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jp
import numpy as np
from brax.base import Motion, Transform
from brax.envs.base import State
from brax.io import mjcf
from brax.mjx import pipeline as brax_mjx_pipeline
from brax.mjx.base import State as BraxMjxState
from mujoco import mjx

from envs_mjx.base import MjxTask, collision_summary, physics_is_finite
from envs_mjx.board import (
    ACTION_TILT,
    BALL_MASS,
    BALL_RADIUS,
    BOARD_RADIUS,
    NUM_ACTIONS,
    OBS_NAMES,
    OBS_TYPES,
    RIM,
    RING_CENTRES,
    WALL_HEIGHT,
    WALL_SHAPES,
    WALLS,
    Gate,
    Segment,
    Wall,
    build_geometry,
    build_model,
    quat_tilt,
    rasterise_walls,
    tilt_matrix,
    tilt_quat,
    wrap_angle,
)


# ---------------------------------------------------------------------------------------------------------------
# Config
# ---------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class BallMazeConfig:
    """ball_maze: MERL's circular ball-in-maze game (BiMGame); see the module docstring for the geometry."""

    episode_length: int = 2000
    """Time limit in control steps (1/30 s each: 66.7 s), applied by the training wrapper."""
    obs_type: str = "state"
    """"state": 6 float32 numbers (ball x, y, vx, vy in the board frame, tilt_x, tilt_y); "pixels": an
    `[image_size, image_size, 3]` uint8 top-down RGB frame in the board frame."""
    tilt_step_deg: float = 1.0
    """Tilt change of one action about one board axis (degrees); MERL's simulator uses 0.5."""
    max_tilt_deg: float = 5.0
    """Each tilt angle is clipped to +/- this (degrees)."""
    control_dt: float = 1.0 / 30.0
    """Duration of one control step (s)."""
    physics_substeps: int = 5
    """Physics steps per control step; the tilt is interpolated linearly over them."""
    unroll_substeps: bool = False
    """Unroll the physics substeps (a Python loop traced `physics_substeps` times) instead of a `lax.scan`."""
    gate_clearance: float = 1.15
    """Every gate's clear chord (gap between the wall ends) is at least this many ball diameters."""
    wall_tolerance: float = 0.0005
    """Largest radial deviation (m) of a wall's capsule chords from its nominal band; sets the number of capsules
    per wall arc (0.5 mm: 80 capsules; 1 mm: 55). Both faces of a channel can move in by this much, and a channel
    has 2.1-2.3 mm of play around the ball, so at most 1 mm."""
    wall_shape: str = "capsule"
    """Collision shape of the wall chords: "capsule" (closed-form sphere-capsule collision in MJX) or "box" (MJX's
    convex path, far slower; kept for comparison). Both span the chord and the same band thickness."""
    max_wall_contacts: int = 4
    """MJX keeps only this many of the deepest ball-wall contacts per physics step (its `max_contact_points`, per
    condim group; the ball touches at most 2-3 capsules at once); 0 keeps one per wall capsule."""
    wall_condim: int = 1
    """Contact dimensionality of ball-wall contacts: 1 = frictionless (1 solver row), 3 = with friction (4 rows)."""
    floor_friction: float = 0.5
    """Sliding friction of the ball on the board (rolling needs > 2/7 tan(max tilt) = 0.025)."""
    ball_damping: float = 0.0
    """Linear and angular damping of the ball's free joint (N s/m, N m s/rad): rolling resistance, 0 by default."""
    solver_iterations: int = 1
    """Newton iterations per physics step (brax's MJX setting)."""
    ls_iterations: int = 4
    """Line-search iterations per Newton iteration (brax's MJX setting)."""
    image_size: int = 84
    """Side of the pixel observation (pixels)."""
    render_window: bool = True
    """Shade only a small window around the ball and paste it into the precomputed frame (the same image as
    shading all 84 x 84 pixels, much cheaper on a CPU); False shades every pixel."""
    view_half_width: float = 0.1
    """The pixel frame spans +/- this (m) in board x and y: the rim's inner edge (0.097 m) and a little of it."""

    def validate(self) -> None:
        """Raises ValueError naming the field of an impossible setting."""
        if self.episode_length <= 0:
            raise ValueError(f"episode_length must be positive, got {self.episode_length}")
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {self.obs_type!r}")
        if not 0 < self.tilt_step_deg <= self.max_tilt_deg:
            raise ValueError(f"tilt_step_deg must be in (0, max_tilt_deg], got {self.tilt_step_deg}")
        if not 0 < self.max_tilt_deg <= 30:
            raise ValueError(f"max_tilt_deg must be in (0, 30], got {self.max_tilt_deg}")
        if self.control_dt <= 0:
            raise ValueError(f"control_dt must be positive, got {self.control_dt}")
        if self.physics_substeps < 1:
            raise ValueError(f"physics_substeps must be >= 1, got {self.physics_substeps}")
        if self.gate_clearance <= 1.0:
            raise ValueError(f"gate_clearance must be > 1 ball diameter, got {self.gate_clearance}")
        if not 0 < self.wall_tolerance <= 0.001:
            raise ValueError(
                f"wall_tolerance must be in (0, 0.001] m (a channel has 2.1-2.3 mm of play), got {self.wall_tolerance}"
            )
        if self.wall_shape not in WALL_SHAPES:
            raise ValueError(f"wall_shape must be one of {WALL_SHAPES}, got {self.wall_shape!r}")
        if self.max_wall_contacts < 0:
            raise ValueError(f"max_wall_contacts must be >= 0, got {self.max_wall_contacts}")
        if self.wall_condim not in (1, 3):
            raise ValueError(f"wall_condim must be 1 or 3, got {self.wall_condim}")
        if self.max_wall_contacts and self.wall_condim == 3:
            raise ValueError("max_wall_contacts needs wall_condim=1 (with 3, floor and wall contacts share one group)")
        if self.floor_friction <= 0:
            raise ValueError(f"floor_friction must be positive, got {self.floor_friction}")
        if self.ball_damping < 0:
            raise ValueError(f"ball_damping must be >= 0, got {self.ball_damping}")
        if self.solver_iterations < 1 or self.ls_iterations < 1:
            raise ValueError("solver_iterations and ls_iterations must be >= 1")
        if self.image_size < 16:
            raise ValueError(f"image_size must be >= 16, got {self.image_size}")
        if not RIM.r_in <= self.view_half_width <= BOARD_RADIUS:
            raise ValueError(f"view_half_width must be in [{RIM.r_in}, {BOARD_RADIUS}], got {self.view_half_width}")


# ---------------------------------------------------------------------------------------------------------------
# The task
# ---------------------------------------------------------------------------------------------------------------
class BallMaze(MjxTask):
    """The ball-in-maze game; see the module docstring for geometry, actions, observations and rewards.

    Public helpers (pure, vmappable): `render_pixels(ball_xy)`, `ring_index(xy)`, `potential(xy)`,
    `planar_position(state)`, `tilt(state)`; `contact_summary()` counts MJX's collision pairs and contacts.
    """

    num_actions = NUM_ACTIONS

    def __init__(self, config: BallMazeConfig | None = None):
        config = config or BallMazeConfig()
        config.validate()
        self.config = config
        self.segments, self.gates = build_geometry(config.gate_clearance, config.wall_tolerance)
        self.num_wall_geoms = len(self.segments)
        self.mj_model = build_model(config, self.segments)
        sys = mjcf.load_model(self.mj_model)
        # n_frames is what brax reports as dt; `step` runs its own substep loop (the tilt moves inside it).
        super().__init__(sys=sys, backend="mjx", n_frames=config.physics_substeps)
        self._tilt_step = math.radians(config.tilt_step_deg)
        self._max_tilt = math.radians(config.max_tilt_deg)
        self._action_tilt = jp.asarray(ACTION_TILT * self._tilt_step)
        self._wall_mid = jp.asarray([w.r_mid for w in WALLS], dtype=jp.float32)
        # Gate centres of each wall, padded by repetition to 4: [4, 4]; the largest gate distance per wall [4].
        self._gate_angles = jp.asarray(
            [[math.radians(w.gates_deg[k % len(w.gates_deg)]) for k in range(4)] for w in WALLS], dtype=jp.float32
        )
        self._gate_norm = jp.asarray([math.pi / len(w.gates_deg) for w in WALLS], dtype=jp.float32)
        # Render: floor / goal / wall colours, precomputed in NumPy.
        size, h = config.image_size, config.view_half_width
        cover = rasterise_walls(self.segments, size, h)
        centres = -h + 2 * h * (np.arange(size) + 0.5) / size
        px, py = np.meshgrid(centres, -centres, indexing="xy")
        goal = (np.hypot(px, py) < WALLS[0].r_in)[..., None]
        floor = np.where(goal, np.array([40, 110, 60]), np.array([35, 35, 60]))
        wall_rgb = np.array([150, 150, 160])
        self.background = np.round(floor * (1 - cover[..., None]) + wall_rgb * cover[..., None]).astype(np.uint8)
        self._background = jp.asarray(self.background, dtype=jp.float32)
        self._pixel_x = jp.asarray(px, dtype=jp.float32)
        self._pixel_y = jp.asarray(py, dtype=jp.float32)
        self._pixel_size = 2 * h / size
        # Window side: covers the anti-aliased disc (radius + 0.5 px) wherever its centre falls within a pixel.
        self._window = min(size, 2 * math.ceil(BALL_RADIUS / self._pixel_size + 0.5) + 2)

    # -- pure helpers ---------------------------------------------------------------------------------------------
    def ring_index(self, xy: jax.Array) -> jax.Array:
        """The ball's ring (0 = goal disk ... 4 = outer channel), int32 `[...]`, from board-frame `xy` `[..., 2]`."""
        r = jp.linalg.norm(xy, axis=-1)
        return jp.sum(r[..., None] > self._wall_mid, axis=-1).astype(jp.int32)

    def gate_distance(self, xy: jax.Array) -> jax.Array:
        """Angular distance (rad) from `xy` `[..., 2]` to the nearest gate of the next wall inward, `[...]`."""
        ring = self.ring_index(xy)
        wall = jp.clip(ring - 1, 0, len(WALLS) - 1)
        theta = jp.arctan2(xy[..., 1], xy[..., 0])
        gates = self._gate_angles[wall]  # [..., 4]
        return jp.min(jp.abs(wrap_angle(theta[..., None] - gates)), axis=-1)

    def potential(self, xy: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Progress potential (lower is closer to the goal) and its two terms, each float32 `[...]`.

        potential = ring + gate_distance / (pi / number of gates of the next wall inward); 0 in ring 0. Through a
        gate it is continuous at walls 2 and 3 (their gates sit 45 degrees from the next wall's), drops by 0.25 at
        wall 1 (wall 0's one gate is 135 degrees away) and by 1 into the goal.
        """
        ring = self.ring_index(xy)
        wall = jp.clip(ring - 1, 0, len(WALLS) - 1)
        angle = jp.where(ring > 0, self.gate_distance(xy) / self._gate_norm[wall], 0.0)
        ring_f = ring.astype(jp.float32)
        return ring_f + angle, ring_f, angle

    def render_pixels(self, ball_xy: jax.Array) -> jax.Array:
        """The top-down frame with the ball at board-frame `ball_xy` `[2]` (m): uint8 `[S, S, 3]` (S = image_size).

        Pure and vmappable. The ball is an anti-aliased disc shaded brightest at its centre (255 there, falling to
        170 at its edge), so the pixel holding the ball's centre is the brightest (up to uint8 rounding ties).
        """
        if not self.config.render_window:
            return self._shade(self._background, self._pixel_x, self._pixel_y, ball_xy)
        size, win, pix = self.config.image_size, self._window, self._pixel_size
        h = self.config.view_half_width
        col = jp.round((ball_xy[0] + h) / pix - 0.5).astype(jp.int32)
        row = jp.round((h - ball_xy[1]) / pix - 0.5).astype(jp.int32)
        r0 = jp.clip(row - win // 2, 0, size - win)
        c0 = jp.clip(col - win // 2, 0, size - win)
        xs = -h + (c0 + jp.arange(win, dtype=jp.float32) + 0.5) * pix
        ys = h - (r0 + jp.arange(win, dtype=jp.float32) + 0.5) * pix
        background = jax.lax.dynamic_slice(self._background, (r0, c0, 0), (win, win, 3))
        patch = self._shade(background, xs[None, :], ys[:, None], ball_xy)
        return jax.lax.dynamic_update_slice(jp.asarray(self.background), patch, (r0, c0, 0))

    def render_state_obs(self, obs: jax.Array) -> jax.Array:
        """The frame the ``obs_type="pixels"`` env shows where the ``obs_type="state"`` env observes ``obs``
        ``[len(OBS_NAMES)]`` (x, y, vx, vy, tilt_x, tilt_y; the frame depends on x, y alone): uint8 ``[S, S, 3]``.
        Pure and vmappable: learners render a state set's frames with it (``sgd_jax.data.observations``)."""
        return self.render_pixels(obs[..., :2])

    def _shade(self, background: jax.Array, px: jax.Array, py: jax.Array, ball_xy: jax.Array) -> jax.Array:
        """Composites the ball over `background` `[H, W, 3]` (float32) at pixel centres `px`, `py` (m) -> uint8."""
        d2 = jp.square(px - ball_xy[0]) + jp.square(py - ball_xy[1])  # [H, W] m^2
        d = jp.sqrt(d2) / self._pixel_size
        alpha = jp.clip(BALL_RADIUS / self._pixel_size + 0.5 - d, 0.0, 1.0)[..., None]
        shade = (255.0 - 85.0 * jp.clip(d2 / (BALL_RADIUS * BALL_RADIUS), 0.0, 1.0))[..., None]
        return jp.round(background * (1.0 - alpha) + shade * alpha).astype(jp.uint8)

    def tilt(self, state: State) -> jax.Array:
        """The board's (tilt_x, tilt_y) (rad) `[..., 2]` of a (possibly batched) state."""
        return quat_tilt(state.pipeline_state.mocap_quat[..., 0, :])

    def _board_frame(self, pipeline_state, tilt: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Ball position `[3]` and linear velocity `[3]` in the board frame."""
        rot = tilt_matrix(tilt)
        pos = rot.T @ pipeline_state.qpos[0:3]
        vel = rot.T @ pipeline_state.qvel[0:3]
        return pos, vel

    def planar_position(self, state: State) -> jax.Array:
        """Ball board-frame (x, y) `[..., 2]` of a (possibly batched) state."""
        if state.pipeline_state.qpos.ndim > 1:
            return jax.vmap(self.planar_position)(state)
        pos, _ = self._board_frame(state.pipeline_state, self.tilt(state))
        return pos[0:2]

    # -- the env contract ---------------------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        theta = jax.random.uniform(rng, (), minval=0.0, maxval=2 * jp.pi)
        r = RING_CENTRES[4]
        return self.state_at(jp.stack([r * jp.cos(theta), r * jp.sin(theta)]))

    def state_at(self, ball_xy: jax.Array, tilt: jax.Array | None = None, ball_vel: jax.Array | None = None) -> State:
        """A start state with the ball on the board at board-frame `ball_xy` `[2]` (m), moving at board-frame
        `ball_vel` `[2]` (m/s, default at rest, not spinning) on a board tilted by `tilt` `[2]` (rad, default flat).

        Pure (`reset` is `state_at` at a random angle on ring 4's centre line); for tests and experts.
        """
        ball_xy = jp.asarray(ball_xy, dtype=jp.float32)
        tilt = jp.zeros(2, jp.float32) if tilt is None else jp.asarray(tilt, dtype=jp.float32)
        vel = jp.zeros(2, jp.float32) if ball_vel is None else jp.asarray(ball_vel, dtype=jp.float32)
        rot = tilt_matrix(tilt)
        pos = rot @ jp.concatenate([ball_xy, jp.full((1,), BALL_RADIUS, jp.float32)])
        q = jp.concatenate([pos, jp.array([1.0, 0.0, 0.0, 0.0], jp.float32)])
        qd = jp.concatenate([rot @ jp.concatenate([vel, jp.zeros(1, jp.float32)]), jp.zeros(3, jp.float32)])
        pipeline_state = self._init_physics(q, qd, tilt_quat(tilt))
        pos_b, vel_b = self._board_frame(pipeline_state, tilt)
        xy = pos_b[0:2]
        obs = self._get_obs(xy, vel_b[0:2], tilt)
        zero = jp.zeros((), dtype=jp.float32)
        pot, ring_f, _ = self.potential(xy)
        metrics = {name: zero for name in self._metric_names()}
        metrics.update(potential=pot, ring=ring_f, x=xy[0], y=xy[1])
        info = {"ring": self.ring_index(xy), "ball_xy": xy}
        return State(pipeline_state, obs, zero, zero, metrics, info)

    def _init_physics(self, q: jax.Array, qd: jax.Array, quat: jax.Array):
        """brax's `mjx.pipeline.init` with the board's mocap orientation set before `mjx.forward`."""
        data = mjx.make_data(self.sys)
        data = data.replace(qpos=q, qvel=qd, mocap_quat=quat[None].astype(data.mocap_quat.dtype))
        data = mjx.forward(self.sys, data)
        x = Transform(pos=data.xpos[1:], rot=data.xquat[1:])
        cvel = Motion(vel=data.cvel[1:, 3:], ang=data.cvel[1:, :3])
        offset = Transform.create(pos=data.xpos[1:, :] - data.subtree_com[self.sys.body_rootid[1:]])
        xd = offset.vmap().do(cvel)
        data_args = dict(data.__dict__)
        data_args["contact"] = brax_mjx_pipeline._reformat_contact(self.sys, data.contact)
        return BraxMjxState(q=data.qpos, qd=data.qvel, x=x, xd=xd, **data_args)

    @staticmethod
    def _metric_names() -> tuple[str, ...]:
        return (
            "dense_reward", "progress_ring", "progress_angle", "potential", "ring",
            "success", "off_board", "nan", "x", "y",
        )  # fmt: skip

    def _physics(self, pipeline_state, tilt0: jax.Array, tilt1: jax.Array):
        """`physics_substeps` MJX steps with the board's tilt moving linearly from `tilt0` to `tilt1`."""
        n = self.config.physics_substeps
        fractions = jp.arange(1, n + 1, dtype=jp.float32) / n
        no_ctrl = jp.zeros((0,), dtype=jp.float32)

        def substep(ps, frac):
            quat = tilt_quat(tilt0 + (tilt1 - tilt0) * frac)
            ps = ps.replace(mocap_quat=quat[None].astype(ps.mocap_quat.dtype))
            return self._pipeline.step(self.sys, ps, no_ctrl, self._debug), None

        return jax.lax.scan(substep, pipeline_state, fractions, unroll=n if self.config.unroll_substeps else 1)[0]

    def step(self, state: State, action: jax.Array) -> State:
        action = check_discrete_action(action, type(self).__name__)
        ps0 = state.pipeline_state
        tilt0 = self.tilt(state)
        tilt1 = jp.clip(tilt0 + self._action_tilt[jp.clip(action, 0, NUM_ACTIONS - 1)], -self._max_tilt, self._max_tilt)
        ps = self._physics(ps0, tilt0, tilt1)
        finite = physics_is_finite(ps)
        pos, vel = self._board_frame(ps, tilt1)
        xy0 = state.info["ball_xy"]
        xy = jp.where(finite, pos[0:2], xy0)
        r = jp.linalg.norm(pos[0:2])
        off_board = (r > BOARD_RADIUS) | (pos[2] < 0.0) | (pos[2] > 0.05)
        off_board = off_board & finite
        ring = self.ring_index(xy)
        success = (ring == 0) & finite & ~off_board

        pot0, ring0, angle0 = self.potential(xy0)
        pot, ring_f, angle = self.potential(xy)
        obs = self._get_obs(xy, vel[0:2], tilt1)
        obs = jp.where(finite, obs, jp.zeros_like(obs))
        done = (success | off_board | ~finite).astype(jp.float32)
        metrics = dict(
            dense_reward=pot0 - pot,
            progress_ring=ring0 - ring_f,
            progress_angle=angle0 - angle,
            potential=pot,
            ring=ring_f,
            success=success.astype(jp.float32),
            off_board=off_board.astype(jp.float32),
            nan=(~finite).astype(jp.float32),
            x=xy[0],
            y=xy[1],
        )
        info = {**state.info, "ring": ring, "ball_xy": xy}
        return state.replace(
            pipeline_state=ps, obs=obs, reward=success.astype(jp.float32), done=done, metrics=metrics, info=info
        )

    def _get_obs(self, xy: jax.Array, vxy: jax.Array, tilt: jax.Array) -> jax.Array:
        if self.config.obs_type == "pixels":
            return self.render_pixels(xy)
        return jp.concatenate([xy, vxy, tilt]).astype(jp.float32)

    @property
    def action_size(self) -> int:
        """The number of discrete actions (the model has no actuators: the board is a mocap body)."""
        return NUM_ACTIONS

    def contact_summary(self) -> dict[str, int]:
        """Collision pairs and contact slots MJX evaluates every physics step, floor and walls apart."""
        counts = collision_summary(self.mj_model)
        cap = self.config.max_wall_contacts
        kept = min(counts["wall_contacts"], cap) if cap else counts["wall_contacts"]
        return {**counts, "wall_contacts": kept, "wall_geoms": self.num_wall_geoms}


def check_discrete_action(action: jax.Array, name: str) -> jax.Array:
    """Raises a ValueError naming the task unless `action` is an integer scalar; returns it as int32."""
    action = jp.asarray(action)
    if action.shape != () or not jp.issubdtype(action.dtype, jp.integer):
        raise ValueError(
            f"{name}: action must be an integer scalar in 0..{NUM_ACTIONS - 1}, got shape {tuple(action.shape)} "
            f"dtype {action.dtype}"
        )
    return action.astype(jp.int32)


__all__ = [
    "ACTION_TILT",
    "BALL_MASS",
    "BALL_RADIUS",
    "BOARD_RADIUS",
    "NUM_ACTIONS",
    "OBS_NAMES",
    "OBS_TYPES",
    "RIM",
    "RING_CENTRES",
    "WALLS",
    "WALL_HEIGHT",
    "WALL_SHAPES",
    "BallMaze",
    "BallMazeConfig",
    "Gate",
    "Segment",
    "Wall",
    "build_geometry",
    "build_model",
    "check_discrete_action",
    "quat_tilt",
    "rasterise_walls",
    "tilt_matrix",
    "tilt_quat",
    "wrap_angle",
]
