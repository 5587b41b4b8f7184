"""Compiled batched rollouts shared by the env tests (FetchReach, FetchReachJoints, Thrower).

Each file builds one `compiled(env)` and calls its K-step `rollout` on one batch shape, so the scan
compiles once per file; longer rollouts chain K-step calls (`chained`).
"""

import jax
import jax.numpy as jnp


def compiled(env, metrics=()):
  """(reset, step, rollout), each `jit(vmap(...))` over a batch of N envs.

  `rollout(state, actions [K, N, A]) -> (state, per-step (qpos, qvel, obs, reward, done, success,
  *metrics[name]))`, each output [K, N, ...]; `metrics` names extra entries of `state.metrics`.
  """
  reset = jax.jit(jax.vmap(env.reset))
  step = jax.jit(jax.vmap(env.step))

  @jax.jit
  def rollout(state, actions):
    def body(s, a):
      s = jax.vmap(env.step)(s, a)
      d = s.pipeline_state
      return s, (d.qpos, d.qvel, s.obs, s.reward, s.done, s.metrics["success"], *(s.metrics[m] for m in metrics))

    return jax.lax.scan(body, state, actions)

  return reset, step, rollout


def random_actions(key, k: int, n: int, size: int):
  """[k, n, size] actions uniform in [-1, 1]."""
  return jax.random.uniform(key, (k, n, size), minval=-1.0, maxval=1.0)


def chained(rollout, state, key, steps: int, k: int, n: int, size: int):
  """`rollout` of `steps` (a multiple of k) random actions as k-step calls: (final state, outputs [steps, ...])."""
  outs = []
  for sub in jax.random.split(key, steps // k):
    state, out = rollout(state, random_actions(sub, k, n, size))
    outs.append(out)
  return state, jax.tree.map(lambda *xs: jnp.concatenate(xs), *outs)


def wrapped_random(wrapped, key, n: int, steps: int, out):
  """A `brax_starts.wrap_env_fn` env `wrapped` reset for `n` envs and stepped `steps` times with uniform
  random actions, compiled once: (final state, per-step `out(before, after)` stacked [steps, ...])."""

  @jax.jit
  def run(key):
    k0, k1 = jax.random.split(key)
    state = wrapped.reset(jax.random.split(k0, n))

    def body(s, k):
      new = wrapped.step(s, jax.random.uniform(k, (n, wrapped.action_size), minval=-1, maxval=1))
      return new, out(s, new)

    return jax.lax.scan(body, state, jax.random.split(k1, steps))

  return run(key)
