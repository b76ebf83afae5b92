"""brax's ant, from `envs_mjx/assets/ant.xml`, edited with `mujoco.MjSpec` (walls, target, solver options) and
compiled with the options MJX will run.

The asset is brax's ant.xml with the collision bits made explicit (see `envs_mjx.ant`'s docstring) and default
classes for the walls and the target; everything a task varies is set here, on the spec, before it compiles.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco

from envs_mjx.maze import WallGeom

ASSET = Path(__file__).with_name("assets") / "ant.xml"

_FLOOR_BIT = 1
_WALL_BIT = 2
#: Default classes of the asset whose geoms collide with the ant (the wall bit) and take `wall_condim`.
_COLLIDING_WALL_CLASSES = ("wall", "wall_face", "wall_capsule")
#: The four hip segments: capsules welded to the torso (no joint between them), from its centre to each hip joint.
HIP_GEOMS = ("aux_1_geom", "aux_2_geom", "aux_3_geom", "aux_4_geom")
#: Half-height (m) of the visual target disc, which rests on the floor.
_TARGET_HALF_HEIGHT = 0.005


def build_ant_model(
    *,
    name: str = "ant",
    walls: Sequence[WallGeom] = (),
    target: tuple[float, float, float] | None = None,
    iterations: int = 1,
    ls_iterations: int = 4,
    camera: tuple[float, float, float] = (0.0, 0.0, 12.0),
    wall_condim: int = 1,
    max_contact_points: int = -1,
    max_geom_pairs: int = -1,
    hip_walls: bool = True,
    fuse_static: bool = True,
) -> mujoco.MjModel:
    """Compiles the ant (plus optional walls and a visual target) with the solver options MJX will run.

    Args:
      name: the model's name.
      walls: wall geoms to add to the world body, in order (`envs_mjx.maze.maze_wall_geoms`); with any, the torso
        and leg geoms (class "body") collide with the walls.
      target: `(x, y, radius)` of a visual target disc on the floor, or None.
      iterations, ls_iterations: Newton and line-search iterations.
      camera: position of the top-down "overview" camera.
      wall_condim: contact dimensionality of the colliding walls.
      max_contact_points: MJX's contact cap per condim group; <= 0: no cap (the numeric is removed).
      max_geom_pairs: MJX's pair cull: per collision function other than a plane's, only this many pairs (the
        nearest by bounding-sphere gap) are evaluated; <= 0: every pair (the numeric is removed).
      hip_walls: with walls, whether the four hip segments (`HIP_GEOMS`) collide with them too.
      fuse_static: MuJoCo's `fusestatic` compiler option: the four jointless hip bodies (`front_left_leg`, ...) are
        merged into the torso, their geoms kept (14 bodies -> 10, the kinematic tree one level shallower, as brax's
        MJX ant is built). The same rigid bodies and the same qpos / qvel layout; another compiled model.

    MJX reads its `max_contact_points` and `max_geom_pairs` numerics as `numeric_data[id]` (not through
    `numeric_adr`), so those one-number numerics must come first in <custom>, before the 15-number `init_qpos`: the
    asset holds them there, and they are set or removed here, never added after `init_qpos`.
    """
    spec = mujoco.MjSpec.from_file(str(ASSET))
    spec.modelname = name
    spec.compiler.fusestatic = fuse_static
    spec.option.iterations = iterations
    spec.option.ls_iterations = ls_iterations
    for numeric, value in (("max_contact_points", max_contact_points), ("max_geom_pairs", max_geom_pairs)):
        if value > 0:
            spec.numeric(numeric).data = [value]
        else:
            spec.delete(spec.numeric(numeric))
    _set_collision_bits(spec, walls=bool(walls), wall_condim=wall_condim, hip_walls=hip_walls)
    spec.camera("overview").pos = camera
    for wall in walls:
        spec.worldbody.add_geom(
            default=spec.find_default(wall.cls), name=wall.name, pos=wall.pos, size=wall.size, zaxis=wall.zaxis
        )
    if target is not None:
        x, y, radius = target
        spec.worldbody.add_geom(
            default=spec.find_default("target"), name="target", pos=[x, y, _TARGET_HALF_HEIGHT],
            size=[radius, _TARGET_HALF_HEIGHT, 0.0],
        )  # fmt: skip
    return spec.compile()


def _set_collision_bits(spec: mujoco.MjSpec, *, walls: bool, wall_condim: int, hip_walls: bool) -> None:
    """Floor bit on the floor and the feet; wall bit on the walls and, with walls, on the torso and legs (the hip
    segments only with `hip_walls`)."""
    spec.geom("floor").conaffinity = _FLOOR_BIT
    for geom in spec.geoms:
        if geom.classname.name == "foot":
            geom.contype = _FLOOR_BIT
        elif geom.classname.name == "body":
            geom.contype = _WALL_BIT if walls and (hip_walls or geom.name not in HIP_GEOMS) else 0
    for cls in _COLLIDING_WALL_CLASSES:
        spec.find_default(cls).geom.conaffinity = _WALL_BIT
        spec.find_default(cls).geom.condim = wall_condim
