"""Thrower: goal and table hits terminate, exact flight, the cup holds at rest, exact snapshots, jit/vmap,
and the thrower_hard variant."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rollouts

import envs
from envs.thrower import Thrower
from mjx_starts import snapshot

N = 64
K = 20  # every rollout has this length, so the scan compiles once per file


@pytest.fixture(scope="module")
def env():
  return Thrower()


@pytest.fixture(scope="module")
def fns(env):
  return rollouts.compiled(env)  # rollout: actions [K, N, 7]


def _free_ball(env, state, pos, vel):
  """Take the ball out of the cup and put it at `pos` [N, 3] with velocity `vel` [N, 3]."""
  data = state.pipeline_state
  mocap = data.mocap_pos.at[:, env._ball_mocap].set(pos)
  info = {**state.info, "held": jnp.zeros_like(state.info["held"]), "ball_vel": vel}
  return state.replace(pipeline_state=data.replace(mocap_pos=mocap), info=info)


def test_sizes_and_dtypes(env, fns):
  reset, step, _ = fns
  s = reset(jax.random.split(jax.random.PRNGKey(0), N))
  assert s.obs.shape == (N, env.observation_size) == (N, 26)
  assert env.action_size == 7 and env.episode_length == 100 and env.backend == "mjx"
  s = step(s, jnp.zeros((N, 7)))
  for x in (s.obs, s.reward, s.done, *s.metrics.values()):
    assert x.dtype == jnp.float32
  assert s.reward.shape == s.done.shape == (N,)
  assert s.info["goal"].shape == (N, 3)


@pytest.mark.slow  # 4,096 resets compile and run (~15 s): CI runs it (make test-all), make test does not
def test_start_is_never_solved_and_goal_on_table(env, fns):
  reset, _, _ = fns
  s = reset(jax.random.split(jax.random.PRNGKey(1), 4096))
  assert np.all(np.asarray(s.done) == 0) and np.all(np.asarray(s.info["held"]) == 1)
  goal = np.asarray(s.info["goal"])
  np.testing.assert_allclose(goal[:, 2], env.table_z)
  assert np.all(np.abs(goal[:, :2] - np.asarray(env.goal_center)) <= env.goal_range + 1e-6)
  ball = np.asarray(s.pipeline_state.mocap_pos[:, env._ball_mocap])
  assert np.all(ball[:, 2] > env.hit_z + 0.2)  # the ball starts in the cup, high above the table


def test_goal_hit_terminates_with_reward_one(env, fns):
  reset, step, _ = fns
  s = reset(jax.random.split(jax.random.PRNGKey(2), N))
  above = s.info["goal"].at[:, 2].set(env.hit_z + 1e-3)
  s = _free_ball(env, s, above, jnp.zeros((N, 3)))
  s = step(s, jnp.zeros((N, 7)))
  np.testing.assert_array_equal(np.asarray(s.done), 1.0)
  np.testing.assert_array_equal(np.asarray(s.reward), 1.0)
  np.testing.assert_array_equal(np.asarray(s.metrics["success"]), 1.0)
  np.testing.assert_array_equal(np.asarray(s.metrics["table_hit"]), 0.0)
  # The hit is counted once: the landed ball stays put and pays nothing more.
  s2 = step(s, jnp.zeros((N, 7)))
  np.testing.assert_array_equal(np.asarray(s2.done), 1.0)
  np.testing.assert_array_equal(np.asarray(s2.reward), 0.0)
  np.testing.assert_array_equal(np.asarray(s2.pipeline_state.mocap_pos), np.asarray(s.pipeline_state.mocap_pos))


def test_table_hit_terminates_without_reward(env, fns):
  reset, step, _ = fns
  s = reset(jax.random.split(jax.random.PRNGKey(3), N))
  beside = s.info["goal"] + jnp.array([env.goal_half_size + 0.01, 0.0, 0.0])
  s = _free_ball(env, s, beside.at[:, 2].set(env.hit_z + 1e-3), jnp.zeros((N, 3)))
  a = jnp.full((N, 7), 0.5, jnp.float32)  # strongly typed, as the compiled step was: no second compile
  s = step(s, a)
  np.testing.assert_array_equal(np.asarray(s.done), 1.0)
  np.testing.assert_array_equal(np.asarray(s.metrics["table_hit"]), 1.0)
  np.testing.assert_array_equal(np.asarray(s.metrics["success"]), 0.0)
  np.testing.assert_allclose(np.asarray(s.reward), -env.ctrl_cost * 7 * 0.25, rtol=1e-6)


def test_torque_cost_sees_the_raw_action_while_the_motors_see_its_clamp(env, fns):
  reset, step, _ = fns
  s = reset(jax.random.split(jax.random.PRNGKey(5), N))
  a = jnp.tile(jnp.array([2.0, -3.0, 1.0, -1.0, 0.5, 1.5, -0.25]), (N, 1))
  s_raw, s_clamped = step(s, a), step(s, jnp.clip(a, -1.0, 1.0))
  for x, y in ((s_raw.pipeline_state.qpos, s_clamped.pipeline_state.qpos), (s_raw.obs, s_clamped.obs)):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
  assert np.all(np.asarray(s_raw.info["held"]) == 1)
  np.testing.assert_allclose(
    np.asarray(s_raw.reward), -env.ctrl_cost * (4 + 9 + 1 + 1 + 0.25 + 2.25 + 0.0625), rtol=1e-6
  )
  np.testing.assert_allclose(
    np.asarray(s_clamped.reward), -env.ctrl_cost * (1 + 1 + 1 + 1 + 0.25 + 1 + 0.0625), rtol=1e-6
  )


@pytest.mark.slow  # the 20-step Thrower rollout compiles for these three: CI runs them (make test-all)
def test_flight_is_ballistic_and_lands_at_the_exact_point(env, fns):
  reset, _, rollout = fns
  s = reset(jax.random.split(jax.random.PRNGKey(4), N))
  h, vx = 0.5, 0.8
  start = s.info["goal"].at[:, 2].set(env.hit_z + h).at[:, 0].add(-vx * np.sqrt(2 * h / 9.81))
  s = _free_ball(env, s, start, jnp.zeros((N, 3)).at[:, 0].set(vx))
  s, (_, _, _, reward, done, success) = rollout(s, jnp.zeros((K, N, 7)))
  ball = np.asarray(s.pipeline_state.mocap_pos[:, env._ball_mocap])
  np.testing.assert_allclose(ball[:, :2], np.asarray(s.info["goal"][:, :2]), atol=1e-5)
  np.testing.assert_allclose(ball[:, 2], env.hit_z, atol=1e-6)
  first = np.argmax(np.asarray(done), axis=0)
  assert np.all(first == int(np.ceil(np.sqrt(2 * h / 9.81) / env.dt)) - 1)
  np.testing.assert_array_equal(np.asarray(success).sum(0), 1.0)


@pytest.mark.slow  # the 20-step Thrower rollout compiles for these three: CI runs them (make test-all)
def test_cup_holds_ball_at_rest_and_tilting_drops_it(env, fns):
  reset, _, rollout = fns
  s = reset(jax.random.split(jax.random.PRNGKey(5), N))
  _, (_, _, obs, _, _, _) = rollout(s, jnp.zeros((K, N, 7)))
  obs = np.asarray(obs)
  np.testing.assert_array_equal(obs[:5, :, -1], 1.0)  # held for the first steps at rest
  np.testing.assert_array_equal(obs[:5, :, 17:20], obs[:5, :, 14:17])  # the ball is where the cup is
  # Rolling the wrist turns the cup over: the ball falls out and lands on the table.
  roll = jnp.broadcast_to(jnp.zeros((N, 7)).at[:, 6].set(1.0), (K, N, 7))
  s1, _ = rollout(s, roll)
  s2, (*_, done, _) = rollout(s1, roll)
  assert np.all(np.asarray(s2.info["held"]) == 0.0)
  assert np.all(np.asarray(done)[-1] == 1.0)


@pytest.mark.slow  # the 20-step Thrower rollout compiles for these three: CI runs them (make test-all)
def test_snapshot_restore_bit_exact(env, fns):
  reset, _, rollout = fns
  s0 = reset(jax.random.split(jax.random.PRNGKey(6), N))
  acts = 0.3 * jax.random.uniform(jax.random.PRNGKey(7), (2 * K, N, 7), minval=-1.0, maxval=1.0)
  s, _ = rollout(s0, acts[:K])
  snap = snapshot.take(env, s)
  template = reset(jax.random.split(jax.random.PRNGKey(8), N))
  restored = jax.jit(lambda t, sn: snapshot.restore(env, t, sn, batch_dims=1))(template, snap)
  _, ref = rollout(s, acts[K:])
  _, got = rollout(restored, acts[K:])
  for a, b in zip(ref, got):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  # Both in-cup and in-flight balls are covered by the comparison.
  held = np.asarray(ref[2][:, :, -1])
  assert held.min() == 0.0 and held.max() == 1.0


@pytest.mark.slow  # ~30-60 s (a second Thrower compiles): CI runs it (make test-all), make test does not
def test_thrower_hard_moves_the_goal_away_and_charges_gyms_torque_cost(env, fns):
  easy, hard = env, envs.make("thrower_hard")  # `env` is the registered "thrower": Thrower() with its defaults
  assert hard.episode_length == envs.make("thrower").episode_length == 100
  assert hard.ctrl_cost == 2e-3 and easy.ctrl_cost == 1e-3
  np.testing.assert_array_equal(np.asarray(hard.goal_center), np.float32([0.55, -0.10]))
  keys = jax.random.split(jax.random.PRNGKey(7), 4096)  # the shape test_start_is_never_solved compiled
  s_easy, s_hard = fns[0](keys), jax.jit(jax.vmap(hard.reset))(keys)
  g_easy, g_hard = np.asarray(s_easy.info["goal"][:, :2]), np.asarray(s_hard.info["goal"][:, :2])
  # Same keys, same noise: the hard goal is the easy one moved by the centre shift (-0.1, +0.05).
  np.testing.assert_allclose(g_hard - g_easy, np.broadcast_to([-0.1, 0.05], g_easy.shape), atol=1e-6)
  cup = np.asarray(s_hard.pipeline_state.mocap_pos[:, hard._ball_mocap, :2])  # the ball starts in the cup
  far_easy, far_hard = np.linalg.norm(g_easy - cup, axis=1), np.linalg.norm(g_hard - cup, axis=1)
  assert far_hard.mean() > far_easy.mean() + 0.09
  # A held ball pays exactly the torque cost: 2e-3 * |a|^2.
  s = jax.jit(jax.vmap(hard.step))(s_hard, jnp.full((4096, 7), 0.5))
  assert np.all(np.asarray(s.info["held"]) == 1)
  np.testing.assert_allclose(np.asarray(s.reward), -2e-3 * 7 * 0.25, rtol=1e-6)
