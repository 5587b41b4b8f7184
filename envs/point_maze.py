"""PointMaze: Gymnasium-Robotics' ``PointMaze_{UMaze,Medium,Large}-v3`` (sparse reward) as an MJX env.

A force-actuated ball must reach a goal in a walled maze (maps and the hard variants' cells:
``envs/maze.py``). What is matched to Gymnasium-Robotics 1.4.2 (``maze/point_maze.py``, ``maze/maze_v4.py``,
``maze/point.py``, ``assets/point/point.xml``; measured side by side by
``benchmarks/anchors/point_maze_real.py``):

- physics (``point_maze.xml``): a 4.189 kg ball (radius 0.1; its wall contacts form within 0.002, so the
  model's ball is 0.102 with no margin, as MJX needs), slide damping 1, gear 100 (100 N at full action),
  10 ms Euler steps, one physics step per env step (``frame_skip`` 1: 100 env steps per second; the real
  docstring's "10 Hz" is not what its code does), walls of 1 m cells;
- step: the action clipped to [-1, 1]; the ball's velocity clipped to [-5, 5] per axis *before* the
  physics step (so the observed velocity can exceed 5 by one step's change, as in the real env);
- reset: the goal in a uniformly drawn free cell, the start in a uniformly drawn free cell other than
  the goal's (the real env redraws while the start cell's centre is within 0.5 of the goal, which
  excludes exactly the goal's cell), each at the cell centre plus U(-0.25, 0.25)^2; velocity 0;
- reward: 1.0 when the ball is within ``goal_radius`` 0.45 of the goal after the step (``d <= 0.45``),
  0.0 otherwise; no terminations (the real env's ``continuing_task=True``; its ``reset_target=False``
  keeps the goal where it is once reached); the time limits 300 / 600 / 800 steps are the registry's
  ``episode_length``, enforced by the restarts wrapper, not here;
- observation ``[6]`` float32, the real dict flattened as our FetchReach does (``observation`` then
  ``desired_goal``): ball position (2), ball velocity (2), goal (2). The real ``achieved_goal`` is the
  ball position, ``obs[:2]``.

Hard variants (``start_cell``, ``goal_cell``; the registry's ``point_maze_*_hard``): the start and the
goal each in one fixed cell (``maze.HARD_CELLS``, the farthest pair along the corridors) with the same
U(-0.25, 0.25)^2 noise, which is what the real env's ``reset(options={"reset_cell": ..., "goal_cell":
...})`` draws.

``state.info``: ``goal [2]``. ``state.metrics``: ``success`` (1.0 when within the goal radius after this
step, the real ``info["success"]``; episode success = its value at the last step) and ``distance``.
MJX collides the ball with its 4 nearest wall cells only (``point_maze.xml``), which is every wall it
can touch. A reset runs MJX's kinematics, not a whole ``mjx.forward``: a reset ball is at rest with its
centre at least 0.25 m from every wall, so forward's forces, contacts and accelerations would all be
zero, and each step begins with a whole forward (on the 2-core CPU a batched reset compiles in 3 s
instead of 13 s).
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from mujoco import mjx

from envs import maze as maze_lib, placement


class PointMaze(Env):
  """Reach a goal in a maze with a force-actuated ball; reward 1 within 0.45 of it, else 0."""

  def __init__(
    self,
    maze: str = "umaze",
    start_cell: Optional[tuple] = None,
    goal_cell: Optional[tuple] = None,
    goal_radius: float = 0.45,
    position_noise: float = 0.25,
    velocity_limit: float = 5.0,
    frame_skip: int = 1,
  ):
    walls = maze_lib.grid(maze)
    for name, cell in (("start_cell", start_cell), ("goal_cell", goal_cell)):
      if cell is not None and walls[tuple(cell)]:
        raise ValueError(f"{name}: {tuple(cell)} is a wall cell of {maze!r}")
    self.maze = maze
    self.mj_model = maze_lib.mj_model(maze)
    self.sys = placement.put_model(self.mj_model)
    self.goal_radius = goal_radius
    self.position_noise = position_noise
    self.velocity_limit = velocity_limit
    self.n_substeps = frame_skip
    self.dt = float(self.mj_model.opt.timestep) * frame_skip
    self.episode_length = maze_lib.EPISODE_LENGTH[maze]
    self.camera = "top"
    self.cells_xy = jnp.asarray(maze_lib.cell_xy(maze, maze_lib.free_cells(maze)), jnp.float32)
    self._start = None if start_cell is None else jnp.asarray(maze_lib.cell_xy(maze, start_cell), jnp.float32)
    self._goal = None if goal_cell is None else jnp.asarray(maze_lib.cell_xy(maze, goal_cell), jnp.float32)

  # --- brax.envs.base.Env
  @property
  def observation_size(self) -> int:
    return 6

  @property
  def action_size(self) -> int:
    return 2

  @property
  def backend(self) -> str:
    return "mjx"

  def reset(self, rng: jax.Array) -> State:
    """Goal and start cells (uniform, the start's never the goal's; or the fixed ones), each with noise."""
    k_goal, k_start, k_noise = jax.random.split(rng, 3)
    n = self.cells_xy.shape[0]
    goal_idx = jax.random.randint(k_goal, (), 0, n)
    start_idx = jax.random.randint(k_start, (), 0, n - 1)
    start_idx = start_idx + (start_idx >= goal_idx)  # uniform over the other cells
    goal = self.cells_xy[goal_idx] if self._goal is None else self._goal
    start = self.cells_xy[start_idx] if self._start is None else self._start
    noise = jax.random.uniform(k_noise, (2, 2), jnp.float32, -self.position_noise, self.position_noise)
    goal, start = goal + noise[0], start + noise[1]
    data = mjx.make_data(self.sys)
    data = data.replace(qpos=start, mocap_pos=data.mocap_pos.at[0, :2].set(goal))
    data = mjx.kinematics(self.sys, data)  # the rest of mjx.forward is zero here: no contact, no velocity
    dist = jnp.linalg.norm(start - goal)
    zero = jnp.zeros((), jnp.float32)
    metrics = {"success": (dist <= self.goal_radius).astype(jnp.float32), "distance": dist}
    return State(data, self._obs(data, goal), zero, zero, metrics, {"goal": goal})

  def step(self, state: State, action: jax.Array) -> State:
    data = state.pipeline_state
    goal = state.info["goal"]
    ctrl = jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
    qvel = jnp.clip(data.qvel, -self.velocity_limit, self.velocity_limit)
    data = data.replace(qvel=qvel, ctrl=ctrl)
    data = jax.lax.fori_loop(0, self.n_substeps, lambda _, d: mjx.step(self.sys, d), data)
    dist = jnp.linalg.norm(data.qpos - goal).astype(jnp.float32)
    success = (dist <= self.goal_radius).astype(jnp.float32)
    metrics = {**state.metrics, "success": success, "distance": dist}  # keys a wrapper added pass through
    return state.replace(
      pipeline_state=data,
      obs=self._obs(data, goal),
      reward=success,
      done=jnp.zeros((), jnp.float32),
      metrics=metrics,
    )

  def _obs(self, data: mjx.Data, goal: jax.Array) -> jax.Array:
    return jnp.concatenate([data.qpos, data.qvel, goal]).astype(jnp.float32)

  def cell(self, qpos: jax.Array) -> jax.Array:
    """The maze cell ``[..., 2]`` (row, column, int32) holding ball positions ``qpos [..., 2]``."""
    h, w = maze_lib.grid(self.maze).shape
    row = jnp.floor((h / 2 * maze_lib.CELL - qpos[..., 1]) / maze_lib.CELL)
    col = jnp.floor((qpos[..., 0] + w / 2 * maze_lib.CELL) / maze_lib.CELL)
    return jnp.stack([row, col], -1).astype(jnp.int32)
