"""Acting in the batched env with auto-resets: the rollout both agents share (env -> restarts -> agent)."""

from __future__ import annotations

from typing import Callable

import jax


def collect(restarter, act: Callable, rs, buf, train_steps, ratio, key, length: int):
  """`length` steps of all envs under `act(obs, key) -> (action, aux)`, with reset-by-scatter.

  Returns (rs, buf, train_steps, transitions) with transitions stacked [length, num_envs, ...]:
  the restarter's transition fields plus `aux` (whatever `act` returns beside the action, e.g. the
  log-probability PPO needs). `train_steps` counts env steps over all envs (it gates `start_after`).
  """

  def body(carry, k):
    rs, buf, n = carry
    action, aux = act(rs.env.obs, k)
    rs, tr, buf = restarter.step(rs, action, buf, ratio, n)
    tr["aux"] = aux
    return (rs, buf, n + restarter.num_envs), tr

  (rs, buf, train_steps), transitions = jax.lax.scan(body, (rs, buf, train_steps), jax.random.split(key, length))
  return rs, buf, train_steps, transitions


def episode_metrics(transitions) -> dict:
  """Training-episode statistics of a rollout, over the episodes that finished in it.

  `train_episode_return` and `train_success` average every finished episode, buffered ones included.
  A buffered episode starts part-way (horizon T - t), so its return is less negative and its success
  more likely than an original one's, and the two averages rise with the buffered share alone. The
  `*_original` fields average only the episodes that began at an original start: these compare across
  ratios (0 where none finished; `train_episodes_original` says how many did)."""
  done = transitions["done"]
  original = done * (1.0 - transitions["from_buffer"])
  n_done, n_original = jax.numpy.maximum(done.sum(), 1.0), jax.numpy.maximum(original.sum(), 1.0)
  out = {
    "train_episode_return": (transitions["episode_return"] * done).sum() / n_done,
    "train_episodes": done.sum(),
    "train_episode_return_original": (transitions["episode_return"] * original).sum() / n_original,
    "train_episodes_original": original.sum(),
    "buffered_step_share": transitions["from_buffer"].mean(),
  }
  if "success" in transitions["metrics"]:
    success = transitions["metrics"]["success"]
    out["train_success"] = (success * done).sum() / n_done
    # Successes of episodes from original starts, a count: the signal of the paper's Thrower seed filter.
    out["train_hits_original"] = (success * original).sum()
    out["train_success_original"] = out["train_hits_original"] / n_original
  return out
