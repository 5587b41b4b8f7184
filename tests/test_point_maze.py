"""PointMaze (envs/point_maze.py, envs/maze.py): Gymnasium-Robotics' maps cell for cell, the hard variants'
cells, resets, the sparse reward within 0.45, walls that hold, and the MJX env against its native replica
(benchmarks/anchors/our_point_maze.py, which benchmarks/anchors/point_maze_real.py measures against the real
env in `make anchors`).

One compiled UMaze rollout of T steps serves the stepping tests; its batch holds, side by side, the balls
placed next to a goal, the balls pushed into walls and the balls under random actions.
"""

import functools
import importlib.util
import os

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import maze

_PATH = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "anchors", "our_point_maze.py")
_spec = importlib.util.spec_from_file_location("our_point_maze", _PATH)
our_point_maze = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(our_point_maze)

# Gymnasium-Robotics 1.4.2, maze/maps.py: U_MAZE, MEDIUM_MAZE, LARGE_MAZE (1 = wall), rows top to bottom
REAL_MAPS = {
  "umaze": ["11111", "10001", "11101", "10001", "11111"],
  "medium": ["11111111", "10011001", "10010001", "11000111", "10010001", "10100101", "10001001", "11111111"],
  "large": [
    "111111111111",
    "100001000001",
    "101101010101",
    "100000010001",
    "101111011101",
    "100101000001",
    "110101010111",
    "100100010001",
    "111111111111",
  ],
}
T = 100
ENV = envs.make("point_maze_umaze")
GOAL = np.array([1.0, 1.0], np.float32)  # centre of cell (1, 3)
# (start, constant action): into the west wall of cell (3, 1), into the inner wall below (1, 1), into the
# top-left corner of (1, 1), into the top-right corner of (1, 3)
PUSHES = [((-1.0, -1.0), (-1.0, 0.0)), ((-1.0, 1.0), (0.0, -1.0)), ((-1.0, 1.0), (-1.0, 1.0)), ((1.0, 1.0), (1.0, 1.0))]
N_NEAR, N_PUSH, N_RANDOM = 2, len(PUSHES), 4
N_RESETS = 700


@functools.lru_cache(maxsize=1)
def _resets():
  """`N_RESETS` reset states of UMaze, from keys split off PRNGKey(0), and the same again."""
  reset = jax.jit(jax.vmap(ENV.reset))
  keys = jax.random.split(jax.random.PRNGKey(0), N_RESETS)
  return keys, reset(keys), reset(keys)


@pytest.mark.parametrize("name", sorted(REAL_MAPS))
def test_maps_are_gymnasium_robotics_cell_for_cell(name):
  expected = np.array([[c == "1" for c in row] for row in REAL_MAPS[name]])
  np.testing.assert_array_equal(maze.grid(name), expected)
  assert envs.make(f"point_maze_{name}").mj_model.ngeom == 3 + expected.sum()  # floor, ball, target + walls


def test_cell_centres_and_episode_lengths():
  np.testing.assert_allclose(maze.cell_xy("umaze", [(1, 1), (3, 3)]), [[-1.0, 1.0], [1.0, -1.0]])
  np.testing.assert_allclose(maze.cell_xy("large", (7, 10)), [4.5, -3.0])
  cells = maze.free_cells("medium")
  np.testing.assert_array_equal(maze.xy_cell("medium", maze.cell_xy("medium", cells) + 0.49), cells)
  assert [len(maze.free_cells(m)) for m in ("umaze", "medium", "large")] == [7, 26, 46]
  for name, length in {"umaze": 300, "medium": 600, "large": 800}.items():
    assert envs.make(f"point_maze_{name}").episode_length == length
    assert envs.make(f"point_maze_{name}_hard").episode_length == length


@pytest.mark.parametrize("name", sorted(REAL_MAPS))
def test_hard_cells_are_the_farthest_pair_along_the_corridors(name):
  start, goal = maze.HARD_CELLS[name]
  moves, pairs = maze.farthest_pair(name)
  assert tuple(sorted((start, goal))) in pairs
  assert maze.path_lengths(name, start)[goal] == moves == {"umaze": 6, "medium": 11, "large": 19}[name]
  kwargs = envs._REGISTRY[f"point_maze_{name}_hard"][3]
  assert (kwargs["start_cell"], kwargs["goal_cell"]) == (start, goal)
  with pytest.raises(ValueError, match="wall cell"):
    envs.make(f"point_maze_{name}", goal_cell=(0, 0))


def _cells(xy):
  return maze.xy_cell("umaze", np.asarray(xy))


def _noise(xy):
  return np.abs(np.asarray(xy) - maze.cell_xy("umaze", _cells(xy))).max()


def test_reset_draws_goal_and_start_cells_as_the_real_env():
  """Goal in any free cell, the start in another, each at its centre + U(-0.25, 0.25)^2; velocity 0; the
  hard variant's cells fixed. The same key gives the same state."""
  keys, s, again = _resets()
  chex.assert_shape(s.obs, (N_RESETS, 6))
  qpos, goal = np.asarray(s.pipeline_state.qpos), np.asarray(s.info["goal"])
  np.testing.assert_array_equal(np.asarray(s.obs), np.concatenate([qpos, np.zeros_like(qpos), goal], 1))
  start_cells, goal_cells = _cells(qpos), _cells(goal)
  np.testing.assert_array_equal(np.asarray(ENV.cell(jnp.asarray(qpos))), start_cells)  # the env's own cell map
  assert not maze.grid("umaze")[tuple(start_cells.T)].any() and not maze.grid("umaze")[tuple(goal_cells.T)].any()
  assert not (start_cells == goal_cells).all(1).any()
  assert len({tuple(c) for c in goal_cells}) == 7 and len({tuple(c) for c in start_cells}) == 7
  assert 0.2 < _noise(qpos) <= 0.25 and 0.2 < _noise(goal) <= 0.25
  assert np.asarray(s.metrics["success"]).max() == 0.0  # a start cell 1 m from the goal's: never solved
  chex.assert_trees_all_equal(s, again)

  hard = envs.make("point_maze_umaze_hard")
  h = jax.jit(jax.vmap(hard.reset))(keys[:64])
  assert (_cells(h.pipeline_state.qpos) == (3, 1)).all() and (_cells(h.info["goal"]) == (1, 1)).all()
  assert np.asarray(h.pipeline_state.qpos).std(0).min() > 0.1  # noise, not one fixed point


def _placed_states():
  """A batch of states [N_NEAR + N_PUSH + N_RANDOM]: two balls 0.44 and 0.46 from `GOAL`, the pushes'
  starts, then fresh resets; and the actions [T, batch, 2] they get."""
  n = N_NEAR + N_PUSH + N_RANDOM
  s = jax.tree.map(lambda x: x[:n], _resets()[1])
  starts = [GOAL + [0.0, -0.44], GOAL + [-0.46, 0.0]] + [p for p, _ in PUSHES]
  qpos = jnp.concatenate([jnp.asarray(starts, jnp.float32), s.pipeline_state.qpos[len(starts) :]])
  goal = jnp.concatenate([jnp.broadcast_to(GOAL, (len(starts), 2)), s.info["goal"][len(starts) :]])
  data = s.pipeline_state.replace(qpos=qpos, qvel=jnp.zeros_like(qpos))
  s = s.replace(pipeline_state=data, info={"goal": goal})
  fixed = jnp.asarray([[0.0, 0.0]] * N_NEAR + [a for _, a in PUSHES], jnp.float32)
  noise = jax.random.uniform(jax.random.PRNGKey(4), (T, N_RANDOM, 2), minval=-1.0, maxval=1.0)
  return s, jnp.concatenate([jnp.broadcast_to(fixed, (T,) + fixed.shape), noise], 1)


@functools.lru_cache(maxsize=1)
def _rollout():
  """(states, actions, per step [T, batch, ...]: qpos, qvel, obs, reward, done, success), run twice."""

  @jax.jit
  def run(s, actions):
    def body(s, a):
      s = jax.vmap(ENV.step)(s, a)
      d = s.pipeline_state
      return s, (d.qpos, d.qvel, s.obs, s.reward, s.done, s.metrics["success"])

    return jax.lax.scan(body, s, actions)[1]

  s, actions = _placed_states()
  return s, actions, [np.asarray(x) for x in run(s, actions)], [np.asarray(x) for x in run(s, actions)]


def test_reward_is_exactly_one_within_the_goal_radius_and_nothing_ends():
  _, _, (qpos, _, obs, reward, done, success), _ = _rollout()
  chex.assert_shape(obs, (T, N_NEAR + N_PUSH + N_RANDOM, 6))
  assert reward.dtype == done.dtype == success.dtype == np.float32
  near = slice(0, N_NEAR)
  np.testing.assert_array_equal(reward[:, near], np.array([[1.0, 0.0]] * T, np.float32))  # still balls, d 0.44, 0.46
  np.testing.assert_array_equal(success, reward)
  assert set(np.unique(reward)) <= {0.0, 1.0} and done.max() == 0.0
  dist = np.linalg.norm(qpos - obs[..., 4:6], axis=-1)
  np.testing.assert_array_equal(reward, (dist <= 0.45).astype(np.float32))


def test_a_full_push_never_passes_a_wall():
  """Full force into a wall or a corner for T steps: each ball stays in its cell, its centre never nearer
  a wall face than the contact distance (0.102) less 1 cm of the soft contact's give, and it ends held
  against the wall."""
  _, _, (qpos, qvel, *_), _ = _rollout()
  push = qpos[:, N_NEAR : N_NEAR + N_PUSH]  # [T, N_PUSH, 2]
  cells = np.stack([_cells(p) for p, _ in PUSHES])  # (3, 1), (1, 1), (1, 1), (1, 3)
  assert (_cells(push) == cells).all()
  assert np.abs(push - maze.cell_xy("umaze", cells)).max() <= 0.5 - 0.102 + 0.01
  held = [[-1.4, -1.0], [-1.0, 0.6], [-1.4, 1.4], [1.4, 1.4]]  # west wall, inner wall, two corners
  np.testing.assert_allclose(push[-1], held, atol=0.01)
  assert np.abs(qvel).max() <= 5.0 + 100 / 4.18879 * 0.01 + 1e-4  # clipped to 5 before each step


def test_steps_are_deterministic_and_match_the_native_replica():
  """MJX (float32) against native MuJoCo (float64), step for step. Positions agree within 1e-5 (worst seen:
  1.5e-6); velocities within 1e-3: a ball pressed into a wall rests on a soft contact whose float32 force
  differs from the float64 one, and the velocity it leaves differs by up to 2.05e-4 (an AMD EPYC at XLA
  levels 0 and default, and CI's machine, where 2e-4 failed), 5x under the bound; 1e-3 is still 0.02 % of the
  5.0 velocity clip, so a wrong wall, gain or frame skip breaks it by orders of magnitude."""
  s, actions, first, second = _rollout()
  for a, b in zip(first, second):
    np.testing.assert_array_equal(a, b)
  qpos, _, obs, reward, *_ = first
  native = our_point_maze.NativePointMaze("umaze")
  for k in range(N_NEAR + N_PUSH + N_RANDOM):
    native.reset(start=np.asarray(s.pipeline_state.qpos[k]), goal=np.asarray(s.info["goal"][k]))
    out = [native.step(a) for a in np.asarray(actions[:, k])]
    native_obs = np.stack([o for o, _, _ in out])
    np.testing.assert_allclose(native_obs[:, :2], obs[:, k, :2], atol=1e-5)  # position
    np.testing.assert_allclose(native_obs[:, 2:4], obs[:, k, 2:4], atol=1e-3)  # velocity
    np.testing.assert_array_equal(native_obs[:, 4:], obs[:, k, 4:])  # goal
    np.testing.assert_array_equal(np.array([r for _, r, _ in out], np.float32), reward[:, k])
