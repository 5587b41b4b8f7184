"""Start sources from a config: the buffer namespace and the `Restarter`, shared by PPO and DDPG."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_starts import buffers, restarts
from mjx_starts.restarts import Config as Starts


def make(cfg: Starts, env, num_envs: int):
  """(restarter, buffer) for `env` with `num_envs` envs; `buffer` is None without a start buffer."""
  buffer = None
  if cfg.buffer == "flat":
    buffer = buffers.flat(cfg.capacity, prioritized=cfg.prioritized, alpha=cfg.alpha, eps=cfg.eps)
  elif cfg.buffer == "episodic":
    buffer = buffers.episodic(
      cfg.num_main, cfg.num_sub, int(env.episode_length), eps=cfg.episodic_eps, admission=cfg.admission
    )
  return restarts.Restarter(env, cfg, num_envs, buffer), buffer


def init_buffer(restarter, buffer):
  """An empty buffer state for `restarter`'s items (an empty placeholder without a buffer)."""
  if buffer is None:
    return jnp.zeros(())
  return buffer.init(restarter.example_item())


def feed_flat(cfg: Starts, buffer, buf_state, transitions, td_errors):
  """Add the visited states of a rollout [L, N] to the flat buffer with their TD errors as priorities.

  Every `store_every`-th step is kept, so the buffer spans a longer window of training (paper 4.3.1
  stores the most recently visited states, with no selection).
  """
  if cfg.buffer != "flat":
    return buf_state

  def keep(x):
    x = x[:: cfg.store_every]
    return x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])  # explicit: leaves may have empty axes

  items = {"snap": jax.tree.map(keep, transitions["snap"]), "t": keep(transitions["t"])}
  return buffer.add(buf_state, items, keep(td_errors) if cfg.prioritized else None)


def refresh_priorities(cfg: Starts, buffer, buf_state, transitions, td_errors):
  """Write back the TD errors of episodes' first steps from flat-buffer states as those states' priorities.

  PER's proportional scheme (Schaul et al. 2016; paper 4.3.1) recomputes a sampled item's priority
  when its TD error is next computed; for a start state that is the first transition of the episode
  it started, `td_errors` [L, N] of the rollout `transitions` [L, N]. Slots overwritten since they were
  sampled are left alone (`sampled_at`). A no-op unless the flat buffer is prioritized and
  `refresh_priorities` is on. Returns (buffer state, metrics): `priority_refreshes`, the number of
  priorities written back, when it applies.
  """
  if cfg.buffer != "flat" or not cfg.prioritized or not cfg.refresh_priorities:
    return buf_state, {}
  idx, at = transitions["start_index"].reshape(-1), transitions["start_sampled_at"].reshape(-1)
  new = buffer.update_priorities(buf_state, idx, td_errors.reshape(-1), sampled_at=at)
  written = jnp.sum((idx >= 0) & buffer.current(buf_state, idx, at)).astype(jnp.float32)
  return new, {"priority_refreshes": written}


def feed(cfg: Starts, buffer, buf_state, transitions, td_errors):
  """What a start buffer takes from a rollout [L, N] and its TD errors [L, N]: first the refreshed
  priorities of the buffered starts (`refresh_priorities`), then the visited states (`feed_flat`).
  Returns (buffer state, metrics of `refresh_priorities`)."""
  buf_state, metrics = refresh_priorities(cfg, buffer, buf_state, transitions, td_errors)
  return feed_flat(cfg, buffer, buf_state, transitions, td_errors), metrics


def buffer_metrics(cfg: Starts, buffer, buf_state) -> dict:
  """Fill and, for prioritized flat buffers, priority statistics."""
  if buffer is None:
    return {}
  out = {"buffer_fill": buffer.size(buf_state).astype(jnp.float32)}
  if cfg.buffer == "flat" and cfg.prioritized:
    from mjx_starts import sum_tree

    size = jnp.maximum(buffer.size(buf_state), 1)
    out["priority_mean"] = sum_tree.total(buf_state.tree) / size
    out["priority_max"] = buf_state.max_priority
  return out
