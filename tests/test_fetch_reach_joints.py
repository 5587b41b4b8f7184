"""FetchReachJoints: unsolved starts, reachable goals, the −1/0 distance rule, no terminations, exact
snapshots, jit/vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rollouts

import envs
from envs.fetch_reach_joints import FetchReachJoints
from mjx_starts import snapshot

N = 64
K = 20  # every random rollout has this length, so the rollout compiles once per file (longer ones chain it)


@pytest.fixture(scope="module")
def env():
  return FetchReachJoints()


@pytest.fixture(scope="module")
def fns(env):
  reset, _, rollout = rollouts.compiled(env, metrics=("distance",))  # + the distance, per step
  return reset, rollout


def _actions(key):
  return rollouts.random_actions(key, K, N, 4)


def _goal_joints(env, keys):
  """[n, 4]: the joint configuration each reset took its goal from (the rule of the env's docstring)."""
  draws = np.asarray(jax.vmap(env.goal_joint_draws)(keys))  # [n, D, 4]
  start = env.gripper_position(env.q_start)
  grips = np.array([[env.gripper_position(q) for q in d] for d in draws])  # native MuJoCo kinematics
  ok = np.linalg.norm(grips - start, axis=-1) > env.distance_threshold
  assert ok.any(axis=1).all()
  first = ok.argmax(axis=1)
  return draws[np.arange(len(draws)), first], grips[np.arange(len(draws)), first]


def test_registered_sizes_and_dtypes(fns):
  env = envs.make("fetch_reach_joints")
  assert isinstance(env, FetchReachJoints) and env.episode_length == 50
  assert env.observation_size == 14 and env.action_size == 4 and env.backend == "mjx"
  reset, rollout = fns
  s = reset(jax.random.split(jax.random.PRNGKey(0), N))
  assert s.obs.shape == (N, 14) and s.info["goal"].shape == (N, 3)
  s, _ = rollout(s, _actions(jax.random.PRNGKey(1)))
  for x in (s.obs, s.reward, s.done, *s.metrics.values()):
    assert x.dtype == jnp.float32
  assert s.reward.shape == s.done.shape == (N,)


@pytest.mark.slow  # 8,192 resets compile and run (~10 s): CI runs it (make test-all), make test does not
def test_start_never_solved(env, fns):
  reset, _ = fns
  s = reset(jax.random.split(jax.random.PRNGKey(3), 8192))
  grip, goal = np.asarray(s.obs[:, 8:11]), np.asarray(s.info["goal"])
  np.testing.assert_allclose(grip, np.broadcast_to(env.gripper_position(env.q_start), grip.shape), atol=1e-6)
  np.testing.assert_array_equal(np.asarray(s.obs[:, :4]), np.broadcast_to(np.asarray(env.q_start), (8192, 4)))
  dist = np.linalg.norm(grip - goal, axis=-1)
  assert dist.min() > env.distance_threshold
  assert np.all(np.asarray(s.metrics["success"]) == 0.0)
  assert len(np.unique(goal, axis=0)) == 8192  # a fresh goal per reset


@pytest.mark.slow  # the 8,192 resets of test_start_never_solved: CI runs it (make test-all), make test does not
def test_goals_are_gripper_positions_of_joint_configurations_in_range(env, fns):
  reset, _ = fns
  keys = jax.random.split(jax.random.PRNGKey(11), 8192)  # the batch of test_start_never_solved: one compile
  s = reset(keys)
  q, grip = _goal_joints(env, keys[:256])
  np.testing.assert_allclose(np.asarray(s.info["goal"][:256]), grip, atol=2e-6)
  lo, hi = env.mj_model.jnt_range[:, 0], env.mj_model.jnt_range[:, 1]
  assert np.all((q >= lo - 1e-6) & (q <= hi + 1e-6))
  assert np.all(np.abs(q - np.asarray(env.q_start)) <= env.goal_range + 1e-6)


@pytest.mark.slow  # compiles a program of its own: CI runs it (make test-all)
def test_goals_are_reached_by_moving_the_joints_to_their_configuration(env, fns):
  """Reachability in the env's own dynamics: a joint-space controller toward each goal's
  configuration ends within the threshold in every episode, and reward follows the distance rule."""
  reset, _ = fns
  keys = jax.random.split(jax.random.PRNGKey(12), N)
  q_goal, _ = _goal_joints(env, keys)
  q_goal = jnp.asarray(q_goal, jnp.float32)

  @jax.jit
  def run(s):
    def body(s, _):
      a = jnp.clip((q_goal - s.pipeline_state.qpos) / env.action_scale, -1.0, 1.0)
      s = jax.vmap(env.step)(s, a)
      return s, (s.obs[:, 8:11], s.info["goal"], s.reward, s.done, s.metrics["success"], s.metrics["distance"])

    return jax.lax.scan(body, s, None, length=env.episode_length)[1]

  grip, goal, reward, done, success, distance = map(np.asarray, run(reset(keys)))
  dist = np.linalg.norm(grip - goal, axis=-1)
  np.testing.assert_allclose(distance, dist, atol=1e-6)
  np.testing.assert_array_equal(success, (distance <= env.distance_threshold).astype(np.float32))
  np.testing.assert_array_equal(reward, success - 1.0)
  np.testing.assert_array_equal(reward, np.where(dist > 0.05, -1.0, 0.0))
  assert set(np.unique(reward)) == {-1.0, 0.0}
  assert np.all(done == 0.0)
  assert success[-1].min() == 1.0  # every goal reached and held


@pytest.mark.slow  # compiles a program of its own: CI runs it (make test-all)
def test_goal_fallback_is_not_solved():
  env = FetchReachJoints(goal_range=1e-3)  # every draw is within the threshold
  s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 16))
  goal = np.asarray(s.info["goal"])
  dist = np.linalg.norm(np.asarray(s.obs[:, 8:11]) - goal, axis=-1)
  assert dist.min() > 2 * env.distance_threshold
  assert np.allclose(goal, goal[0])  # the fixed fallback configuration's gripper position


def test_no_termination_over_long_random_rollout(env, fns):
  reset, rollout = fns
  s = reset(jax.random.split(jax.random.PRNGKey(5), N))
  _, (qpos, _, obs, reward, done, _, _) = rollouts.chained(
    rollout, s, jax.random.PRNGKey(6), 2 * env.episode_length, K, N, 4
  )
  assert np.all(np.asarray(done) == 0.0)  # the env never truncates: the restarts wrapper does
  assert np.all(np.isfinite(np.asarray(obs)))
  lo, hi = env.mj_model.jnt_range[:, 0], env.mj_model.jnt_range[:, 1]
  q = np.asarray(qpos)
  assert np.all((q >= lo - 0.02) & (q <= hi + 0.02))  # servo targets are clipped to the joint ranges
  assert set(np.unique(np.asarray(reward))) <= {-1.0, 0.0}


def test_snapshot_restore_bit_exact(env, fns):
  reset, rollout = fns
  s0 = reset(jax.random.split(jax.random.PRNGKey(7), N))
  s, _ = rollout(s0, _actions(jax.random.PRNGKey(8)))
  snap = snapshot.take(env, s)
  template = reset(jax.random.split(jax.random.PRNGKey(9), N))
  restored = jax.jit(lambda t, sn: snapshot.restore(env, t, sn, batch_dims=1))(template, snap)
  acts = _actions(jax.random.PRNGKey(10))
  _, ref = rollout(s, acts)
  _, got = rollout(restored, acts)
  for a, b in zip(ref, got):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
