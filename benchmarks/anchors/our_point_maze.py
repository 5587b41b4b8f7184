"""Our PointMaze (``envs/point_maze.py``) replayed in plain numpy + native MuJoCo, no JAX.

`NativePointMaze` builds the same model (``envs.maze.mj_model``: ``envs/point_maze.xml`` plus the maze's wall
boxes) and applies the MJX env's rules one for one, so that the real env (``point_maze_real.py``, in
``.venv-anchors``: Gymnasium-Robotics 1.4.2, mujoco 3.3.7) can be measured beside it:

- reset: ``mj_resetData``; the goal at a uniformly drawn free cell's centre, the start at another free
  cell's, each plus U(-0.25, 0.25)^2 (or the fixed cells given), drawn from a numpy ``Generator`` (same
  distribution, not the same numbers as ``jax.random``); ``mj_forward``.
- step: the action clipped to [-1, 1]; ``qvel`` clipped to [-5, 5]; ``frame_skip`` calls of ``mj_step``.
- reward: 1.0 if the ball is within 0.45 of the goal after the step, else 0.0; no terminations.
- observation ``[6]`` float32: ball position (2), velocity (2), goal (2).

Native MuJoCo collides the ball with every wall box, MJX with its 4 nearest (``max_geom_pairs``);
``tests/test_point_maze.py`` checks the MJX env and this replica give the same trajectories.
"""

from __future__ import annotations

import os
import sys

import mujoco
import numpy as np

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
if ROOT not in sys.path:
  sys.path.insert(0, ROOT)

from envs import maze as maze_lib  # noqa: E402  (numpy and mujoco only)


class NativePointMaze:
  """One PointMaze on native MuJoCo: `reset(rng, start=, goal=) -> obs`, `step(action) -> (obs, reward, info)`."""

  observation_size = 6
  action_size = 2

  def __init__(
    self,
    maze: str = "umaze",
    start_cell=None,
    goal_cell=None,
    goal_radius: float = 0.45,
    position_noise: float = 0.25,
    velocity_limit: float = 5.0,
    frame_skip: int = 1,
  ):
    self.maze = maze
    self.model = maze_lib.mj_model(maze)
    self.data = mujoco.MjData(self.model)
    self.cells_xy = maze_lib.cell_xy(maze, maze_lib.free_cells(maze))
    self.start_cell, self.goal_cell = start_cell, goal_cell
    self.goal_radius = goal_radius
    self.position_noise = position_noise
    self.velocity_limit = velocity_limit
    self.frame_skip = frame_skip
    self.dt = float(self.model.opt.timestep) * frame_skip
    self.episode_length = maze_lib.EPISODE_LENGTH[maze]
    self.goal = np.zeros(2)

  def reset(self, rng: np.random.Generator = None, start=None, goal=None) -> np.ndarray:
    """A fresh episode; `start`/`goal` (world ``(x, y)``) given exactly, else drawn as the MJX env draws them:
    a cell centre (the fixed cell, or a uniform free cell; the start's never the goal's) plus noise."""
    noise = lambda: rng.uniform(-self.position_noise, self.position_noise, 2)
    if goal is None:
      fixed = self.goal_cell is not None
      goal = (maze_lib.cell_xy(self.maze, self.goal_cell) if fixed else rng.choice(self.cells_xy)) + noise()
    if start is None:
      if self.start_cell is not None:
        start = maze_lib.cell_xy(self.maze, self.start_cell) + noise()
      else:
        others = self.cells_xy[np.linalg.norm(self.cells_xy - goal, axis=-1) > 0.5]  # all but the goal's cell
        start = rng.choice(others) + noise()
    self.goal = np.asarray(goal, np.float64)
    mujoco.mj_resetData(self.model, self.data)
    self.data.qpos[:] = start
    self.data.mocap_pos[0, :2] = self.goal
    mujoco.mj_forward(self.model, self.data)
    return self.obs()

  def obs(self) -> np.ndarray:
    return np.concatenate([self.data.qpos, self.data.qvel, self.goal]).astype(np.float32)

  def step(self, action):
    self.data.ctrl[:] = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
    self.data.qvel[:] = np.clip(self.data.qvel, -self.velocity_limit, self.velocity_limit)
    for _ in range(self.frame_skip):
      mujoco.mj_step(self.model, self.data)
    dist = float(np.linalg.norm(self.data.qpos - self.goal))
    success = float(dist <= self.goal_radius)
    return self.obs(), success, {"is_success": success, "distance": dist}
