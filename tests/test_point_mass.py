"""`point_mass_far`, the `make train` demo: a fixed start far from a fixed goal, walls, sparse reward.

One compiled rollout serves every test: four groups of episodes from fresh resets, for the env's time
limit T, under zero-mean noise (a clipped unit normal), a proportional controller toward the goal, a
push into the corner (-1, 1) for 40 steps, then along +x, and full force along +x.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

import envs

ENV = envs.make("point_mass_far")
START, GOAL = np.asarray(ENV._start), np.asarray(ENV._goal)
N_RANDOM, N_PUSH, N_WALL, N_FULL = 4000, 16, 4, 4


@functools.lru_cache(maxsize=1)
def _rollout():
  """Per group: the reset states and [T, n] rewards, done, success, qpos [T, n, 2], qvel [T, n, 2]."""
  n = N_RANDOM + N_PUSH + N_WALL + N_FULL
  group = np.repeat([0, 1, 2, 3], [N_RANDOM, N_PUSH, N_WALL, N_FULL])

  def policy(obs, t, key):
    noise = jnp.clip(jax.random.normal(key, obs.shape[:1] + (2,)), -1.0, 1.0)
    push = jnp.clip(4.0 * (obs[:, 4:6] - obs[:, 0:2]) - obs[:, 2:4], -1.0, 1.0)
    wall = jnp.where(t < 40, jnp.array([-1.0, 1.0]), jnp.array([1.0, 0.0])) * jnp.ones_like(push)
    full = jnp.array([1.0, 0.0]) * jnp.ones_like(push)
    return jnp.select([group[:, None] == 0, group[:, None] == 1, group[:, None] == 2], [noise, push, wall], full)

  def run(key):
    k0, k1 = jax.random.split(key)
    s0 = jax.vmap(ENV.reset)(jax.random.split(k0, n))

    def body(s, tk):
      t, k = tk
      s = jax.vmap(ENV.step)(s, policy(s.obs, t, k))
      d = s.pipeline_state
      return s, (s.reward, s.done, s.metrics["success"], d.qpos, d.qvel)

    T = ENV.episode_length
    _, out = jax.lax.scan(body, s0, (jnp.arange(T), jax.random.split(k1, T)))
    return s0, out

  s0, out = jax.jit(run)(jax.random.PRNGKey(1))
  out = [np.asarray(x) for x in out]
  bounds = np.cumsum([0, N_RANDOM, N_PUSH, N_WALL, N_FULL])
  return s0, [[x[:, a:b] for x in out] for a, b in zip(bounds[:-1], bounds[1:])]


def test_start_is_fixed_and_the_goal_far_from_it():
  s0, _ = _rollout()
  q, goal = np.asarray(s0.pipeline_state.qpos), np.asarray(s0.info["goal"])
  np.testing.assert_array_equal(goal, np.broadcast_to(GOAL, goal.shape))
  assert np.all(np.abs(q - START) <= 0.05 + 1e-6) and q.std(0).min() > 0.01  # fresh draws, in a small box
  assert np.linalg.norm(GOAL - START) >= 0.8
  assert np.all(np.asarray(s0.metrics["success"]) == 0)


def test_zero_mean_noise_never_reaches_the_goal_and_never_ends_the_episode():
  """Zero-mean noise (a clipped unit normal) never reaches the goal in 4,000 episodes; no episode
  terminates, the mass stays inside the walls, and the reward is -1 outside the threshold, 0 inside."""
  reward, done, success, qpos, _ = _rollout()[1][0]
  assert success.max() == 0.0
  assert done.max() == 0.0 and np.abs(qpos).max() <= 1.0
  assert (reward == -1.0).all()


def test_a_straight_push_reaches_the_goal_and_stays():
  reward, _, success, _, _ = _rollout()[1][1]
  np.testing.assert_array_equal(success[-1], np.ones(N_PUSH))
  np.testing.assert_array_equal(reward, success - 1.0)  # -1 outside the threshold, 0 inside
  assert (reward[-1] == 0).all() and (reward[0] == -1).all()


def test_walls_stop_the_mass_without_ending_the_episode():
  reward, done, _, qpos, qvel = _rollout()[1][2]
  np.testing.assert_allclose(qpos[39], np.tile([-1.0, 1.0], (N_WALL, 1)))  # held in the corner (-1, 1)
  np.testing.assert_array_equal(qvel[39], np.zeros((N_WALL, 2)))
  assert done.max() == 0.0 and (reward == -1.0).all()
  assert (qvel[40, :, 0] > 0).all() and (qpos[40, :, 0] > -1.0).all()  # and leaves the wall again


def test_full_force_arrives_within_steps_25_to_28():
  """The docstring's figure: pushing along +x at full force from the start box (x in -0.85..-0.75), the
  mass is first within 0.1 of the goal after step 25-28 of T = 50 (26 from the box's centre)."""
  _, _, success, _, _ = _rollout()[1][3]
  first = np.argmax(success > 0, axis=0)
  assert success.max(0).all() and first.min() >= 24 and first.max() <= 27, first
