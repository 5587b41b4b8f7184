"""The native-MuJoCo replica of FetchReach (benchmarks/anchors/our_fetch_reach.py) steps like the MJX env."""

import importlib.util
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import envs

_PATH = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "anchors", "our_fetch_reach.py")
_spec = importlib.util.spec_from_file_location("our_fetch_reach", _PATH)
our_fetch_reach = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(our_fetch_reach)

T = 50
ATOL = 1e-4


@pytest.fixture(scope="module")
def mjx_env():
  env = envs.make("fetch_reach")
  reset = jax.jit(env.reset)
  step = jax.jit(env.step)

  @jax.jit
  def rollout(state, actions):  # actions [T, 4] -> per step (obs [13], reward, distance)
    def body(s, a):
      s = env.step(s, a)
      return s, (s.obs, s.reward, s.metrics["distance"])

    return jax.lax.scan(body, state, actions)[1]

  return env, reset, step, rollout


def _native_rollout(native, goal, actions):
  obs0 = native.reset(goal=goal)
  out = [native.step(a) for a in actions]
  obs = np.stack([o for o, _, _ in out])
  reward = np.array([r for _, r, _ in out], np.float32)
  dist = np.array([i["distance"] for _, _, i in out], np.float32)
  return obs0, obs, reward, dist


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_actions_match(mjx_env, seed):
  env, reset, _, rollout = mjx_env
  native = our_fetch_reach.NativeFetchReach()
  state = reset(jax.random.PRNGKey(seed))
  actions = np.asarray(jax.random.uniform(jax.random.PRNGKey(100 + seed), (T, 4), minval=-1.0, maxval=1.0))
  m_obs, m_reward, m_dist = map(np.asarray, rollout(state, jnp.asarray(actions)))
  obs0, n_obs, n_reward, n_dist = _native_rollout(native, np.asarray(state.info["goal"]), actions)
  np.testing.assert_allclose(obs0, np.asarray(state.obs), atol=ATOL)
  np.testing.assert_allclose(n_obs, m_obs, atol=ATOL)
  np.testing.assert_array_equal(n_reward, m_reward)
  np.testing.assert_allclose(n_dist, m_dist, atol=ATOL)
  assert np.abs(np.diff(m_obs[:, :3], axis=0)).max() > 0.01  # the gripper really moves

  # the comparison can fail: a perturbed action sequence, or the site position of the last substep's kinematics
  perturbed = actions.copy()
  perturbed[T // 2, :3] = np.clip(perturbed[T // 2, :3] + 0.5, -1, 1)
  _, p_obs, _, _ = _native_rollout(native, np.asarray(state.info["goal"]), perturbed)
  assert np.abs(p_obs[T // 2 :, :3] - m_obs[T // 2 :, :3]).max() > 10 * ATOL
  _native_rollout(native, np.asarray(state.info["goal"]), actions)
  lagged = native.data.site_xpos[native.model.site("grip").id]  # mj_step's kinematics: before the last integration
  assert np.abs(lagged - m_obs[-1, :3]).max() > 10 * ATOL
  mujoco.mj_kinematics(native.model, native.data)
  np.testing.assert_allclose(native.data.site_xpos[native.model.site("grip").id], m_obs[-1, :3], atol=ATOL)


def test_goal_seeking_rewards_match(mjx_env):
  """A closed-loop policy that reaches the goal: the -1 -> 0 reward switch happens on the same step."""
  env, reset, step, _ = mjx_env
  native = our_fetch_reach.NativeFetchReach()
  state = reset(jax.random.PRNGKey(7))
  obs = native.reset(goal=np.asarray(state.info["goal"]))
  noise = np.random.default_rng(0).normal(0.0, 0.3, (T, 4)).astype(np.float32)
  rewards = []
  for t in range(T):
    action = np.clip(np.concatenate([10.0 * (obs[10:] - obs[:3]), [0.0]]) + noise[t], -1, 1).astype(np.float32)
    state = step(state, jnp.asarray(action))
    obs, reward, info = native.step(action)
    np.testing.assert_allclose(obs, np.asarray(state.obs), atol=ATOL)
    assert reward == float(state.reward)
    assert abs(info["distance"] - float(state.metrics["distance"])) < ATOL
    rewards.append(reward)
  assert rewards[0] == -1.0 and rewards[-1] == 0.0


def test_sampled_goals_follow_the_rule():
  native = our_fetch_reach.NativeFetchReach()
  rng = np.random.default_rng(0)
  grip = native.reset(goal=np.zeros(3))[:3]
  goals = np.stack([native.sample_goal(rng, grip) for _ in range(5000)])
  offset = goals - grip
  assert np.linalg.norm(offset, axis=-1).min() > native.distance_threshold
  assert np.abs(offset).max() <= native.target_range + 1e-6
  assert np.abs(offset).max() > 0.9 * native.target_range
