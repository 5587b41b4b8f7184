"""FetchReach: unsolved starts, the −1/0 distance rule, no terminations, exact snapshots, jit/vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rollouts

from envs.fetch_reach import FetchReach
from mjx_starts import snapshot

N = 64
K = 20  # every random rollout has this length, so the rollout compiles once per file (longer ones chain it)


@pytest.fixture(scope="module")
def env():
  return FetchReach()


@pytest.fixture(scope="module")
def fns(env):
  return rollouts.compiled(env)  # rollout: per-step (qpos, qvel, obs, reward, done, success)


def _actions(key):
  return rollouts.random_actions(key, K, N, 4)


def test_sizes_and_dtypes(env, fns):
  reset, _, rollout = fns
  s = reset(jax.random.split(jax.random.PRNGKey(0), N))
  assert s.obs.shape == (N, env.observation_size) == (N, 13)
  assert env.action_size == 4 and env.episode_length == 50 and env.backend == "mjx"
  s, _ = rollout(s, _actions(jax.random.PRNGKey(1)))
  for x in (s.obs, s.reward, s.done, *s.metrics.values()):
    assert x.dtype == jnp.float32
  assert s.reward.shape == s.done.shape == (N,)
  assert s.info["goal"].shape == (N, 3)


def test_start_never_solved():
  env = FetchReach()
  keys = jax.random.split(jax.random.PRNGKey(3), 20000)
  s = jax.jit(jax.vmap(env.reset))(keys)
  grip, goal = s.obs[:, :3], s.info["goal"]
  dist = np.linalg.norm(np.asarray(grip - goal), axis=-1)
  assert dist.min() > env.distance_threshold
  assert np.all(np.asarray(s.metrics["success"]) == 0.0)
  offset = np.asarray(goal - grip)
  assert np.all(np.abs(offset) <= env.target_range + 1e-6)
  # Uniform in the cube: every octant is used, the spread is that of U(-0.15, 0.15).
  assert abs(offset.std() - 0.3 / np.sqrt(12)) < 0.005


@pytest.mark.slow  # compiles another env's reset: CI runs it (make test-all)
def test_goal_fallback_is_not_solved():
  env = FetchReach(num_goal_draws=1, target_range=0.01)  # every draw is within the threshold
  s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 256))
  dist = np.linalg.norm(np.asarray(s.obs[:, :3] - s.info["goal"]), axis=-1)
  assert dist.min() > env.distance_threshold


def test_reward_is_distance_rule_and_never_done(env, fns):
  reset, _, rollout = fns
  s = reset(jax.random.split(jax.random.PRNGKey(4), N))

  # Move greedily toward the goal so that both reward values occur.
  def greedy(s, _):
    a = jnp.clip((s.info["goal"] - s.obs[:, :3]) / env.action_scale, -1, 1)
    a = jnp.concatenate([a, jnp.ones((N, 1))], axis=-1)
    s = jax.vmap(env.step)(s, a)
    return s, (s.obs[:, :3], s.info["goal"], s.reward, s.done, s.metrics["success"])

  _, (grip, goal, reward, done, success) = jax.jit(lambda s: jax.lax.scan(greedy, s, None, length=20))(s)
  dist = np.linalg.norm(np.asarray(grip - goal), axis=-1)
  expected = np.where(dist > 0.05, -1.0, 0.0)
  np.testing.assert_array_equal(np.asarray(reward), expected)
  np.testing.assert_array_equal(np.asarray(success), expected + 1.0)
  assert set(np.unique(np.asarray(reward))) == {-1.0, 0.0}
  assert np.all(np.asarray(done) == 0.0)
  assert np.asarray(success)[-1].mean() > 0.9  # the greedy policy reaches every goal


def test_no_termination_or_truncation_over_long_random_rollout(env, fns):
  reset, _, rollout = fns
  s = reset(jax.random.split(jax.random.PRNGKey(5), N))
  _, (qpos, _, obs, reward, done, _) = rollouts.chained(
    rollout, s, jax.random.PRNGKey(6), 2 * env.episode_length, K, N, 4
  )
  assert np.all(np.asarray(done) == 0.0)  # the env never truncates: the restarts wrapper does
  assert np.all(np.isfinite(np.asarray(obs)))
  assert np.all(np.abs(np.asarray(qpos[..., :3])) <= 0.25 + 0.02)  # workspace clip holds


def test_snapshot_restore_bit_exact(env, fns):
  reset, _, rollout = fns
  s0 = reset(jax.random.split(jax.random.PRNGKey(7), N))
  warm = _actions(jax.random.PRNGKey(8))
  s, _ = rollout(s0, warm)
  snap = snapshot.take(env, s)
  template = reset(jax.random.split(jax.random.PRNGKey(9), N))
  restored = jax.jit(lambda t, sn: snapshot.restore(env, t, sn, batch_dims=1))(template, snap)
  acts = _actions(jax.random.PRNGKey(10))
  _, ref = rollout(s, acts)
  _, got = rollout(restored, acts)
  for a, b in zip(ref, got):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_blocked_gripper_ignores_the_finger_action(env):
  """a[3] = +1 and -1 give bit-identical trajectories; the finger entries of the observation read 0, as
  Gym's pinned fingers do (its layout: grip 0:3, fingers 3:5, grip velocity x dt 5:8, fingers 8:10)."""

  @jax.jit
  def run(sign):
    state = env.reset(jax.random.PRNGKey(0))
    acts = jax.random.uniform(jax.random.PRNGKey(1), (20, 4), minval=-1.0, maxval=1.0)
    acts = acts.at[:, 3].set(sign)

    def body(s, a):
      s = env.step(s, a)
      return s, s.obs

    return jax.lax.scan(body, state, acts)[1]

  opened, closed = np.asarray(run(1.0)), np.asarray(run(-1.0))
  np.testing.assert_array_equal(opened, closed)
  assert np.all(opened[:, 3:5] == 0.0) and np.all(opened[:, 8:10] == 0.0)


# Gymnasium-Robotics' FetchReach-v4 (1.4.2, MuJoCo 3.3.7), per-step gripper displacement along the moved
# axis (m), from docs/data/anchors/fetch_reach_real.json (`benchmarks/anchors/fetch_reach_real.py`): the mean
# of the [-1,0,0,0] and [0,0,1,0] runs held for 5 steps, and [1,0,0,0] once then zeros.
REAL_HELD = (0.0305, 0.0334, 0.0330, 0.0330, 0.0330)
REAL_ONCE = (0.0302, 0.0026)


@pytest.fixture(scope="module")
def displacements(env):
  """`displacements(actions [5, 4])` -> (per-step gripper displacement [5, 3], final state), one compile."""

  @jax.jit
  def run(actions):
    state = env.reset(jax.random.PRNGKey(0))

    def body(s, a):
      s = env.step(s, a)
      return s, s.obs[:3]

    final, grips = jax.lax.scan(body, state, actions)
    return jnp.diff(jnp.concatenate([state.obs[None, :3], grips]), axis=0), final

  return lambda actions: jax.tree.map(np.asarray, run(jnp.asarray(actions, jnp.float32)))


def test_step_response_matches_the_real_fetch_reach(displacements):
  """Within 5 % of the real env at each of the first 5 steps of a held full action, on every axis and
  both signs; one full action then zeros moves it as the real one does (within 5 % and 0.5 mm)."""
  for axis in range(3):
    for sign in (1.0, -1.0):
      a = np.zeros(4)
      a[axis] = sign
      d, _ = displacements([a] * 5)
      np.testing.assert_allclose(sign * d[:, axis], REAL_HELD, rtol=0.05)
      assert np.all(np.delete(d, axis, axis=1) == 0.0)
  d, _ = displacements([[1, 0, 0, 0]] + [[0, 0, 0, 0]] * 4)
  np.testing.assert_allclose(d[0, 0], REAL_ONCE[0], rtol=0.05)
  assert abs(d[1, 0] - REAL_ONCE[1]) < 5e-4 and np.all(np.abs(d[2:, 0]) < 5e-4)


def test_observation_reads_the_state_after_the_step(env, displacements):
  """The gripper position is the site's after the last substep (``mjx.forward`` of the returned state),
  the velocity entries are ``qvel x dt``, and the start is Gym's initial gripper position."""
  from mujoco import mjx

  _, state = displacements([[1, -0.5, 0.3, 0]] * 5)
  data = jax.jit(mjx.forward)(env.sys, state.pipeline_state)
  site = np.asarray(data.site_xpos[env.mj_model.site("grip").id])
  np.testing.assert_allclose(np.asarray(state.obs[:3]), site, atol=1e-6)
  np.testing.assert_allclose(np.asarray(state.obs[5:8]), np.asarray(data.qvel[:3]) * env.dt, atol=1e-7)
  dist = np.linalg.norm(site - np.asarray(state.info["goal"]))
  np.testing.assert_allclose(float(state.metrics["distance"]), dist, atol=1e-6)
  start = np.asarray(jax.jit(env.reset)(jax.random.PRNGKey(0)).obs[:3])
  np.testing.assert_allclose(start, (1.3418, 0.7491, 0.5347), atol=1e-6)
