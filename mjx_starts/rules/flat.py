"""The flat start rule (paper 4.3.1): a FIFO of visited states, uniform or TD-prioritized.

Transitions carry the snapshot (`snap`) and episodic step (`t`) of each visited state and, on the first
step of an episode restored from the buffer, the slot it came from (`start_index`, with the buffer's
`writes` when it was sampled, `start_sampled_at`), so the agent's TD error of that step is written back as
the state's priority (PER's proportional scheme), and then every `store_every`-th visited state is added
with its TD error as its priority.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp

from mjx_starts import flat_buffer, snapshot, sum_tree
from mjx_starts.pools import Origin
from mjx_starts.rules.base import Rule


class FlatStarts(Rule):
  """Starts from a FIFO of visited states (`flat_buffer`), uniform or by priority; episodes from them run
  `horizon` steps (null: T). Fed by the agent (`feed`) or, under Brax, at every step (`feed_step`)."""

  has_buffer = True

  @classmethod
  def make_buffer(cls, cfg, T: int):
    return flat_buffer.make_flat(cfg.capacity, cfg.prioritized, cfg.alpha, cfg.eps, cfg.priority)

  @classmethod
  def refusal(cls, cfg) -> Optional[str]:
    if not cfg.prioritized:
      return None
    return (
      "starts.prioritized: got true; allowed: false (a uniform flat buffer), or starts.buffer 'episodic': a "
      "TD-prioritized flat buffer needs the agent's TD errors, which Brax's trainers do not hand to the env "
      "(mjx_starts' own ppo and ddpg do)"
    )

  @property
  def horizon(self) -> int:
    return self.cfg.horizon or self.T

  def item(self, snap):
    return {"snap": snap, "t": jnp.zeros((), jnp.int32)}

  def sample(self, buf, key, k: int):
    items, idx, _ = self.buffer.sample(buf, key, k)
    return self.starts(buf, items, idx)

  def starts(self, buf, items, idx):
    """(snap, t, horizon, origin) of the sampled `items` from the slots `idx` [k]."""
    k = idx.shape[0]
    origin = Origin.original(k).replace(index=idx.astype(jnp.int32), sampled_at=jnp.broadcast_to(buf.writes, (k,)))
    return items["snap"], items["t"], jnp.full(k, self.horizon, jnp.int32), origin

  def transition(self, state, pre) -> dict:
    first = (state.steps == 0) & state.from_buffer
    return {
      "snap": snapshot.take(self.env, pre),
      "start_index": jnp.where(first, state.origin.index, -1),
      "start_sampled_at": state.origin.sampled_at,
    }

  def refresh_priorities(self, buf, transitions, td_errors):
    """Write back the TD errors [L, N] of episodes' first steps from buffered states as those states'
    priorities; slots overwritten since they were sampled are left alone. A no-op unless the buffer is
    prioritized and `refresh_priorities` is on. Returns (buf, metrics): `priority_refreshes` when it applies."""
    cfg = self.cfg
    if not cfg.prioritized or not cfg.refresh_priorities:
      return buf, {}
    idx, at = transitions["start_index"].reshape(-1), transitions["start_sampled_at"].reshape(-1)
    new = self.buffer.update_priorities(buf, idx, td_errors.reshape(-1), sampled_at=at)
    written = jnp.sum((idx >= 0) & self.buffer.current(buf, idx, at)).astype(jnp.float32)
    return new, {"priority_refreshes": written}

  def add_visited(self, buf, transitions, td_errors):
    """Add every `store_every`-th step of a rollout's visited states [L, N], their TD errors as priorities
    (paper 4.3.1 stores the most recently visited states, with no selection)."""
    every = self.cfg.store_every

    def keep(x):
      x = x[::every]
      return x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])  # explicit: leaves may have empty axes

    items = {"snap": jax.tree.map(keep, transitions["snap"]), "t": keep(transitions["t"])}
    return self.store(buf, items, keep(td_errors) if self.cfg.prioritized else None)

  def store(self, buf, items, priorities=None):
    """Add `items` [B] (snap, t) to the buffer: the one write of `add_visited` and `feed_step`."""
    return self.buffer.add(buf, items, priorities)

  def feed(self, buf, transitions, td_errors):
    buf, metrics = self.refresh_priorities(buf, transitions, td_errors)
    return self.add_visited(buf, transitions, td_errors), metrics

  def feed_step(self, buf, pre, t, count):
    items = {"snap": snapshot.take(self.env, pre), "t": t}
    due = (count // t.shape[0]) % self.cfg.store_every == 0
    return jax.lax.cond(due, lambda b: self.store(b, items), lambda b: b, buf)

  def metrics(self, buf) -> dict:
    out = super().metrics(buf)
    if self.cfg.prioritized:
      out["priority_mean"] = sum_tree.total(buf.tree) / jnp.maximum(self.size(buf), 1)
      out["priority_max"] = buf.max_priority
    return out
