"""What the env tests share: jitted, vmapped reset and step, a fixed-length random rollout (so it compiles
once per file), and longer rollouts chained from it."""

import jax
import jax.numpy as jnp


def per_step(s):
  """What a rollout records at each step: (qpos, qvel, obs, reward, done, success)."""
  d = s.pipeline_state
  return d.qpos, d.qvel, s.obs, s.reward, s.done, s.metrics["success"]


def env_fns(env, record=per_step):
  """(reset, step, rollout): ``jit(vmap(env.reset))``, ``jit(vmap(env.step))`` and
  ``rollout(state, actions [K, N, action_size]) -> (state, record(state) after each step, stacked [K])``."""

  @jax.jit
  def rollout(state, actions):
    def body(s, a):
      s = jax.vmap(env.step)(s, a)
      return s, record(s)

    return jax.lax.scan(body, state, actions)

  return jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step)), rollout


def random_actions(key, shape):
  """Uniform actions in [-1, 1] of `shape` ([K, N, action_size])."""
  return jax.random.uniform(key, shape, minval=-1.0, maxval=1.0)


def chained(rollout, state, key, steps, shape):
  """`rollout` of `steps` (a multiple of K = shape[0]) random actions of `shape` as K-step calls: (final
  state, outputs [steps, ...])."""
  outs = []
  for k in jax.random.split(key, steps // shape[0]):
    state, out = rollout(state, random_actions(k, shape))
    outs.append(out)
  return state, jax.tree.map(lambda *xs: jnp.concatenate(xs), *outs)
