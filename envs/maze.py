"""Maze layouts of Gymnasium-Robotics' PointMaze (v3) and the MuJoCo model of a maze; numpy and mujoco only.

A map is a list of strings, one per row ``i`` (top to bottom), ``#`` a wall cell and ``.`` a free one;
column ``j`` runs left to right. Cell ``(i, j)``'s centre is at ``x = (j + 0.5) - W / 2``,
``y = H / 2 - (i + 0.5)`` (cells of 1 m, the maze centred on the origin, ``H`` rows, ``W`` columns):
Gymnasium-Robotics' ``Maze.cell_rowcol_to_xy`` with ``maze_size_scaling = 1``. The maps are the ones of
its ``maps.py`` (``U_MAZE``, ``MEDIUM_MAZE``, ``LARGE_MAZE``, which come from D4RL), written here as
strings; ``tests/test_point_maze.py`` pins every cell.

`HARD_CELLS` are the fixed ``(start, goal)`` cells of the hard variants: the pair of free cells farthest
apart along the maze's corridors (`farthest_pair`; the path counts cell-to-cell moves):

- UMaze: start (3, 1), goal (1, 1), the two ends of the U, 6 moves (2 m apart through the wall);
- Medium: start (1, 1), goal (6, 5), 11 moves (Gymnasium-Robotics' ``MEDIUM_MAZE_DIVERSE_G`` has its
  reset cell at (1, 1) and a goal cell at (6, 5));
- Large: start (7, 1), goal (7, 10), the bottom corners, 19 moves.

This module imports no JAX (and MuJoCo only in `mj_model`), so the native replica in ``benchmarks/anchors/``
builds the same model.
"""

from __future__ import annotations

import collections
import os
import xml.etree.ElementTree as ET

import numpy as np

XML = os.path.join(os.path.dirname(os.path.abspath(__file__)), "point_maze.xml")
CELL = 1.0  # maze_size_scaling
WALL_HEIGHT = 0.4  # maze_height (x maze_size_scaling)

MAPS = {
  "umaze": [
    "#####",
    "#...#",
    "###.#",
    "#...#",
    "#####",
  ],
  "medium": [
    "########",
    "#..##..#",
    "#..#...#",
    "##...###",
    "#..#...#",
    "#.#..#.#",
    "#...#..#",
    "########",
  ],
  "large": [
    "############",
    "#....#.....#",
    "#.##.#.#.#.#",
    "#......#...#",
    "#.####.###.#",
    "#..#.#.....#",
    "##.#.#.#.###",
    "#..#...#...#",
    "############",
  ],
}
# Gymnasium-Robotics' time limits (max_episode_steps of PointMaze_UMaze-v3, _Medium-v3, _Large-v3)
EPISODE_LENGTH = {"umaze": 300, "medium": 600, "large": 800}
HARD_CELLS = {"umaze": ((3, 1), (1, 1)), "medium": ((1, 1), (6, 5)), "large": ((7, 1), (7, 10))}


def grid(maze: str) -> np.ndarray:
  """The map as a bool array ``[H, W]``, True where a wall is."""
  if maze not in MAPS:
    raise ValueError(f"maze: got {maze!r}; allowed: {', '.join(MAPS)}")
  return np.array([[c == "#" for c in row] for row in MAPS[maze]])


def free_cells(maze: str) -> np.ndarray:
  """The free cells ``[n, 2]`` (row, column), in row-major order."""
  return np.argwhere(~grid(maze))


def cell_xy(maze: str, cells) -> np.ndarray:
  """World ``(x, y)`` of cell centres: ``cells [..., 2]`` (row, column) -> ``[..., 2]``."""
  h, w = grid(maze).shape
  cells = np.asarray(cells, np.float64)
  return np.stack([(cells[..., 1] + 0.5) * CELL - w / 2 * CELL, h / 2 * CELL - (cells[..., 0] + 0.5) * CELL], -1)


def xy_cell(maze: str, xy) -> np.ndarray:
  """The cell ``[..., 2]`` (row, column) holding world point ``xy [..., 2]`` (Gymnasium's ``cell_xy_to_rowcol``)."""
  h, w = grid(maze).shape
  xy = np.asarray(xy, np.float64)
  return np.stack(
    [np.floor((h / 2 * CELL - xy[..., 1]) / CELL), np.floor((xy[..., 0] + w / 2 * CELL) / CELL)], -1
  ).astype(int)


def path_lengths(maze: str, start) -> dict:
  """Moves between cells (4-neighbours) from ``start`` to every free cell reachable from it."""
  walls = grid(maze)
  start = tuple(int(v) for v in start)
  dist = {start: 0}
  queue = collections.deque([start])
  while queue:
    i, j = queue.popleft()
    for n in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
      if not walls[n] and n not in dist:
        dist[n] = dist[(i, j)] + 1
        queue.append(n)
  return dist


def farthest_pair(maze: str) -> tuple:
  """``(moves, pairs)``: the longest shortest path between two free cells and every pair ``(a, b)``, a < b,
  at that length."""
  cells = [tuple(int(v) for v in c) for c in free_cells(maze)]
  paths = {c: path_lengths(maze, c) for c in cells}
  longest = max(max(p.values()) for p in paths.values())
  return longest, [(a, b) for a in cells for b, n in paths[a].items() if n == longest and a < b]


def mjcf(maze: str, xml: str = XML) -> str:
  """The MJCF of `maze`: ``point_maze.xml`` plus one box per wall cell (1 x 1 x 0.4 m, standing on z = 0 as
  Gymnasium-Robotics' blocks do) and a top-down camera ``top`` that frames the whole maze."""
  tree = ET.parse(xml)
  world = tree.find("worldbody")
  walls = grid(maze)
  h, w = walls.shape
  for i, j in np.argwhere(walls):
    x, y = cell_xy(maze, (i, j))
    ET.SubElement(
      world,
      "geom",
      name=f"wall_{i}_{j}",
      type="box",
      pos=f"{x:g} {y:g} {WALL_HEIGHT / 2 * CELL:g}",
      size=f"{0.5 * CELL:g} {0.5 * CELL:g} {WALL_HEIGHT / 2 * CELL:g}",
      rgba="0.7 0.5 0.3 1",
    )
  ET.SubElement(world, "camera", name="top", pos=f"0 0 {1.25 * max(h, w) * CELL:g}", xyaxes="1 0 0 0 1 0")
  return ET.tostring(tree.getroot(), encoding="unicode")


def mj_model(maze: str, xml: str = XML):
  """The compiled ``mujoco.MjModel`` of `maze` (`mjcf`)."""
  import mujoco

  return mujoco.MjModel.from_xml_string(mjcf(maze, xml))
