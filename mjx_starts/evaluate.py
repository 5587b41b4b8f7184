"""Evaluation from the original start distribution only (never from buffered starts), inside the compiled program."""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp


def evaluate(env, act: Callable, key, num_episodes: int) -> dict:
  """Run `num_episodes` episodes from fresh `env.reset` draws, vectorised, for the env's time limit T.

  `act(obs, key) -> action`. Returns mean `eval_return`, mean `eval_length` and, where the env
  reports a `success` metric, `eval_success` (share of episodes whose last step succeeded) and
  `eval_any_success` (1 if any of them did: the Thrower rule, paper 5.1.2).
  """
  k_reset, k_act = jax.random.split(key)
  state = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
  has_success = "success" in state.metrics
  T = int(env.episode_length)

  def body(carry, k):
    state, alive, ret, length, success = carry
    state = jax.vmap(env.step)(state, act(state.obs, k))
    ret = ret + jnp.where(alive > 0, state.reward, 0.0)  # an ended episode's env may go NaN: 0 * NaN is NaN
    length = length + alive
    ended = alive * ((state.done > 0) | (length >= T))
    if has_success:
      success = jnp.where(ended > 0, state.metrics["success"], success)
    alive = alive * (1.0 - (state.done > 0))
    return (state, alive, ret, length, success), None

  z = jnp.zeros(num_episodes)
  (_, _, ret, length, success), _ = jax.lax.scan(body, (state, z + 1, z, z, z), jax.random.split(k_act, T))
  out = {"eval_return": ret.mean(), "eval_length": length.mean()}
  if has_success:
    out["eval_success"] = success.mean()
    out["eval_any_success"] = success.max()
  return out
