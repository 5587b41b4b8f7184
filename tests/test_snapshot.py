"""Restoring a snapshot reproduces the original trajectory bit for bit."""

import jax
import numpy as np
import pytest

import envs
from mjx_starts import snapshot

K_BEFORE, K_AFTER = 15, 25


def _rollout(env, state, actions):
  def body(s, a):
    s = env.step(s, a)
    return s, (s.pipeline_state.qpos, s.pipeline_state.qvel, s.obs, s.reward, s.done)

  return jax.lax.scan(body, state, actions)[1]


def _replays(env, variants):
  """The original trajectory after K_BEFORE steps, and its replays from snapshots restored into another
  start, one per variant: a tuple of snapshot parts to leave out ("info" or data field names), which
  then keep the template's values. All trajectories run in one vmapped rollout (one compile)."""

  def run(key):
    k1, k2, k3 = jax.random.split(key, 3)
    actions = jax.random.uniform(k3, (K_BEFORE + K_AFTER, env.action_size), minval=-1, maxval=1)
    mid = jax.lax.scan(lambda s, a: (env.step(s, a), None), env.reset(k1), actions[:K_BEFORE])[0]
    template = env.reset(k2)
    snap, blank = snapshot.take(env, mid), snapshot.take(env, template)
    starts = [mid]
    for drop in variants:
      partial = snap.replace(
        data={f: (blank if f in drop else snap).data[f] for f in snap.data},
        info=(blank if "info" in drop else snap).info,
      )
      starts.append(snapshot.restore(env, template, partial))
    starts = jax.tree.map(lambda *xs: jax.numpy.stack(xs), *starts)
    trajs = jax.vmap(lambda s: _rollout(env, s, actions[K_BEFORE:]))(starts)
    return [jax.tree.map(lambda x: x[i], trajs) for i in range(len(variants) + 1)]

  original, *replays = jax.jit(run)(jax.random.PRNGKey(3))
  return original, replays


def _assert_same(original, replayed):
  for name, a, b in zip(("qpos", "qvel", "obs", "reward", "done"), original, replayed):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)


def _differs(original, replayed):
  return any(not np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(original, replayed))


def test_point_mass_restore_is_bit_exact_and_needs_the_episode_state():
  original, (full, no_info) = _replays(envs.make("point_mass"), [(), ("info",)])
  _assert_same(original, full)
  # Without the env's own episode state (its goal lives in info) the rewards differ.
  assert _differs(original, no_info)


@pytest.mark.slow  # ~20 s of CPU compiling MJX steps with wall contacts (58 s loaded): CI runs it, make test does not
def test_point_maze_restore_is_bit_exact():
  """PointMaze's wall contacts go through the constraint solver, warm-started from qacc_warmstart."""
  original, (full,) = _replays(envs.make("point_maze_umaze"), [()])
  _assert_same(original, full)


@pytest.mark.slow  # ~35-70 s of compiling Brax's halfcheetah: CI runs it (make test-all), make test does not
def test_brax_halfcheetah_restore_is_bit_exact_and_needs_warmstart_and_link_state():
  original, (full, no_warm, no_x) = _replays(envs.make("halfcheetah"), [(), ("qacc_warmstart",), ("x", "xd")])
  _assert_same(original, full)
  # Without qacc_warmstart the constraint solver starts from another guess and the state drifts.
  assert _differs(original, no_warm)
  # Without Brax's x the first reward (forward velocity from the previous x) is wrong.
  assert original[3][0] != no_x[3][0]
