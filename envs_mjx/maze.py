"""Maze layouts for the Ant tasks: cell structures, wall boxes, the shortest path and the wall geoms that
`envs_mjx.ant_model.build_ant_model` adds to the ant's MjSpec."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

#: The maze of Florensa, Held et al. (Goal-GAN, ICML 2018): rows top to bottom, 1 = wall, border included.
U_MAZE = (
    (1, 1, 1, 1, 1),
    (1, "S", 0, 0, 1),
    (1, 1, 1, 0, 1),
    (1, "G", 0, 0, 1),
    (1, 1, 1, 1, 1),
)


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


def find_cell(structure, tag: str) -> tuple[int, int]:
    """The (row, column) of the first cell marked `tag` ("S", "G")."""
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
class WallGeom:
    """One wall geom of the maze, added to the ant's world body by `envs_mjx.ant_model.build_ant_model`."""

    name: str
    cls: str
    """Its default class in `envs_mjx/assets/ant.xml`: "wall" (a colliding box), "wall_face" (a colliding plane,
    not drawn), "wall_capsule" (a colliding capsule) or "wall_visual" (a box that is drawn only)."""
    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    zaxis: tuple[float, float, float] | None = None
    """A plane's normal (it faces +z of its frame) or a capsule's axis; None keeps the geom's frame aligned with the
    world's."""


#: Capsules per interior wall with `collision="capsules"` (`wall_capsules`).
RAILS = 2


def wall_box(
    name: str, cls: str, corners: tuple[tuple[float, float], tuple[float, float]], s: float, h: float
) -> WallGeom:
    """A wall box geom spanning the cells whose centres are `corners` (cell side `s`, height `h`)."""
    (x0, y0), (x1, y1) = corners
    return WallGeom(name, cls, ((x0 + x1) / 2, (y0 + y1) / 2, h / 2), ((x1 - x0 + s) / 2, (y1 - y0 + s) / 2, h / 2))


def wall_capsules(
    name: str, structure: Any, centre: Any, cells: tuple[int, int, int, int], s: float, h: float
) -> list[WallGeom]:
    """`RAILS` horizontal capsules ("rails") standing in for the wall box over `cells` `(row0, col0, row1, col1)`.

    The rails lie along the box's long side, on its centre line, with the radius R of half its thickness, at heights
    h (2k + 1) / (2 RAILS): the box's two long faces are matched exactly at those heights and to within
    R - sqrt(R^2 - (h / (2 RAILS))^2) between them and at the floor and the top (3.2 cm for the U-maze's 2 m thick,
    1 m high wall), and the rails reach up to h (1 - 1 / (2 RAILS)) + R (1.75 m there). An end of the box that
    meets another wall keeps the rails' straight part up to it (their round caps end inside that wall); a free end
    becomes a half-round of radius R in plan at the rails' heights (rounder between and above them), which cuts the
    box's two corners there by up to R (sqrt(2) - 1) (0.41 m for the U-maze).
    """
    r0, c0, r1, c1 = cells
    (x0, y0), (x1, y1) = centre(r0, c0), centre(r1, c1)
    x0, y0, x1, y1 = x0 - s / 2, y0 - s / 2, x1 + s / 2, y1 + s / 2
    rows, cols = len(structure), len(structure[0])

    def is_wall(r: int, c: int) -> bool:
        return 0 <= r < rows and 0 <= c < cols and structure[r][c] == 1

    along_x = x1 - x0 >= y1 - y0
    if along_x:
        lo, hi, mid, radius = x0, x1, (y0 + y1) / 2, (y1 - y0) / 2
        closed_lo = all(is_wall(r, c0 - 1) for r in range(r0, r1 + 1))
        closed_hi = all(is_wall(r, c1 + 1) for r in range(r0, r1 + 1))
    else:  # rows grow along +y
        lo, hi, mid, radius = y0, y1, (x0 + x1) / 2, (x1 - x0) / 2
        closed_lo = all(is_wall(r0 - 1, c) for c in range(c0, c1 + 1))
        closed_hi = all(is_wall(r1 + 1, c) for c in range(c0, c1 + 1))
    lo, hi = lo + (0.0 if closed_lo else radius), hi - (0.0 if closed_hi else radius)
    if hi - lo <= 1e-9:
        raise ValueError(f"wall_collision='capsules' needs interior walls longer than thick, got cells {cells}")
    axis = (1.0, 0.0, 0.0) if along_x else (0.0, 1.0, 0.0)
    rails = []
    for k in range(RAILS):
        z = h * (2 * k + 1) / (2 * RAILS)
        pos = ((lo + hi) / 2, mid, z) if along_x else (mid, (lo + hi) / 2, z)
        rails.append(WallGeom(f"{name}_rail_{k}", "wall_capsule", pos, (radius, (hi - lo) / 2, 0.0), axis))
    return rails


def maze_wall_geoms(
    structure: Any, centre: Any, boxes: list, *, cell_size: float, wall_height: float, collision: str
) -> tuple[list[WallGeom], int]:
    """The maze's wall geoms and how many of them collide: `collision` "boxes" (every merged box), "planes" (the
    border ring through its four inner faces, interior walls as boxes) or "capsules" (the ring's faces as planes,
    each interior wall as `RAILS` capsules: `wall_capsules`)."""
    s, h = cell_size, wall_height
    rows, cols = len(structure), len(structure[0])

    def box(name: str, cls: str, r0: int, c0: int, r1: int, c1: int) -> WallGeom:
        return wall_box(name, cls, (centre(r0, c0), centre(r1, c1)), s, h)

    if collision == "boxes":
        return [box(f"wall_{i}", "wall", *b) for i, b in enumerate(boxes)], len(boxes)
    # The closed border ring is drawn as boxes but collides through its four inner faces (planes), exact for
    # anything inside the maze; interior walls (not on the ring) stay colliding boxes.
    if not all(structure[r][c] == 1 for r in range(rows) for c in range(cols)
               if r in (0, rows - 1) or c in (0, cols - 1)):  # fmt: skip
        raise ValueError(f"wall_collision={collision!r} needs a maze whose border ring is all walls")
    interior = [
        tuple(1 if v == 1 and 0 < r < rows - 1 and 0 < c < cols - 1 else 0 for c, v in enumerate(row))
        for r, row in enumerate(structure)
    ]
    inner = merge_wall_boxes(interior)
    if collision == "capsules":  # the drawn boxes are the ring's alone: the rails are drawn as they collide
        ring = [tuple(1 if v == 1 and not interior[r][c] else 0 for c, v in enumerate(row))
                for r, row in enumerate(structure)]  # fmt: skip
        boxes = merge_wall_boxes(ring)
    walls = [box(f"wall_visual_{i}", "wall_visual", *b) for i, b in enumerate(boxes)]
    (x_lo, y_lo), (x_hi, y_hi) = centre(0, 0), centre(rows - 1, cols - 1)
    x_lo, y_lo, x_hi, y_hi = x_lo + s / 2, y_lo + s / 2, x_hi - s / 2, y_hi - s / 2
    for name, pos, axis in (
        ("west", (x_lo, 0.0), (1.0, 0.0, 0.0)), ("east", (x_hi, 0.0), (-1.0, 0.0, 0.0)),
        ("south", (0.0, y_lo), (0.0, 1.0, 0.0)), ("north", (0.0, y_hi), (0.0, -1.0, 0.0)),
    ):  # fmt: skip
        walls.append(WallGeom(f"border_{name}", "wall_face", (*pos, h / 2), (h / 2, h / 2, 0.1), axis))
    if collision == "capsules":
        for i, b in enumerate(inner):
            walls += wall_capsules(f"wall_{i}", structure, centre, b, s, h)
        return walls, 4 + RAILS * len(inner)
    walls += [box(f"wall_{i}", "wall", *b) for i, b in enumerate(inner)]
    return walls, 4 + len(inner)
