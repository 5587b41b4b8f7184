"""The interface of a start rule: what a start-buffer kind stores, how it picks starts, how it records and
is fed visited states, and its metrics. `Rule` is that interface with the behaviour of no start buffer,
so a rule overrides only what it does (`mjx_starts.rules` lists the rules by their config name)."""

from __future__ import annotations

from typing import Any, Optional

import jax
import jax.numpy as jnp

PyTree = Any


class Rule:
  """A start rule bound to the ``starts:`` config `cfg`, an env, its time limit `T` and a buffer namespace.

  The restarter (`mjx_starts.restarts.Restarter`) calls, per env step: `transition` (what a transition
  carries for the rule), `record` (after the step: e.g. finished trajectories offered to the buffer),
  `ready` and `sample` (the buffered starts of the pools' refresh). Per rollout, an agent calls `feed`
  with its TD errors; a trainer that hands none to its env (Brax's) calls `feed_step` at every step
  instead. `metrics` are read at a chunk's end. Every method is traced: pure, fixed-shape.
  """

  has_buffer = False  # whether the rule keeps a buffer and samples starts from it
  needs_success = False  # whether the rule reads the env's ``success`` metric (`outcome`)

  def __init__(self, cfg, env, T: int, buffer=None):
    self.cfg, self.env, self.T, self.buffer = cfg, env, int(T), buffer

  @classmethod
  def make_buffer(cls, cfg, T: int):
    """The buffer namespace `cfg` configures (None: the rule keeps none)."""
    return None

  @classmethod
  def refusal(cls, cfg) -> Optional[str]:
    """Why Brax's trainers (`mjx_starts.brax_starts`) cannot run this rule with `cfg`, as "field: got ...;
    allowed: ..."; None when they can."""
    return None

  def item(self, snap) -> PyTree:
    """The buffer's example item, from the `snapshot.Snapshot` of one unbatched env state."""
    return snap

  def init_buffer(self, example_item) -> PyTree:
    """An empty buffer state (a placeholder scalar without a buffer)."""
    return jnp.zeros(()) if self.buffer is None else self.buffer.init(example_item)

  def size(self, buf) -> jax.Array:
    """Stored items (int32): states or trajectories."""
    return self.buffer.size(buf)

  def ready(self, buf) -> jax.Array:
    """Whether enough is stored for buffered starts (`min_fill`); `start_after` is the restarter's."""
    return self.size(buf) >= self.cfg.min_fill

  def sample(self, buf, key, k: int):
    """`k` (static) starts: (snap, t, horizon, origin), a Snapshot [k], their episodic steps t [k] int32, the
    steps each may run [k] int32 and their `pools.Origin` [k]."""
    raise NotImplementedError

  def init_record(self, env_state, n: int) -> PyTree:
    """What the restarter's `State.traj` holds for `n` envs (a template: batched env states)."""
    return None

  def transition(self, state, pre) -> dict:
    """Fields a step's transition carries for the rule, from the restart state and the env states acted in."""
    return {}

  def record(self, state, pre, reward, done, buf):
    """After a step (`state.steps` already counted): (state, buf); `pre` the env states acted in, `reward`
    [N], `done` [N] bool."""
    return state, buf

  def outcome(self, state, done, success, buf):
    """After `record`, where the env reports success: `success` [N] float32 (the ``success`` metric at the
    step), `done` [N] bool; `state.origin` and `from_buffer` still describe the episodes that just ended.
    Returns buf (the learnability rule counts each episode's success at the state it began from)."""
    return buf

  def feed(self, buf, transitions, td_errors):
    """What the buffer takes from an agent's rollout [L, N] and its TD errors [L, N]: (buf, metrics)."""
    return buf, {}

  def feed_step(self, buf, pre, t, count):
    """What the buffer takes at one step of a trainer without TD errors: the env states acted in `pre` [N],
    their episodic steps `t` [N] and the env steps so far on this device `count` (before this step)."""
    return buf

  def metrics(self, buf) -> dict:
    """Buffer statistics at a chunk's end."""
    if self.buffer is None:
      return {}
    return {"buffer_fill": self.size(buf).astype(jnp.float32)}
