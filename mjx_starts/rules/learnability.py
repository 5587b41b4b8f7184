"""The learnability start rule (beyond the paper; Rutherford et al. 2024, "sampling for learnability", with
Prioritized Level Replay's rank prioritisation and staleness, Jiang et al. 2021): a FIFO of visited states,
each start drawn by how learnable it is.

Per stored state the rule counts the episodes begun there (`tries`) and those that ended in success
(`wins`): the env's ``success`` metric at an episode's last step, the same signal our evaluation reads.
p = wins / tries is the state's success rate and p(1-p) its learnability: highest at p = 1/2, 0 for a start
the agent always or never solves. A state not tried yet scores 1/4, the highest, so new states get tried.

- **Drop**: a state tried at least `learn_min_tries` times that was always or never solved is not drawn
  again (until its slot is overwritten); while every stored state is dropped, starts are uniform.
- **Rank**: the eligible states are ranked by learnability (ties share the better rank), and a state of
  rank r has weight r^(-1/`learn_temperature`) (PLR's rank prioritisation with temperature beta).
- **Staleness**: with weight `learn_staleness` (PLR's rho), the draw is mixed with one in proportion to
  how long a state's score has gone without an update (record steps since its last finished episode).

It reads only what the env reports, no TD error, so it runs the same under our agents and under Brax's
trainers (`brax_starts.wrap_env_fn`), which give the env none. States are stored as the flat rule stores
them: every `store_every`-th visited state, from the agent's rollout or (under Brax) at each step.
A try counts only while its slot still holds the state the episode began at (`flat_buffer.current`; with
`learn_keep`, the slot's own write stamp).

**Keeping what was solved** (`learn_keep`, default 0: a plain FIFO). A FIFO forgets a state by age alone: on
Figure 3's Thrower a rollout writes 500 states into 4,096 slots, so a state lives ~8 rollouts, and the few
stored just before a rare lucky throw are overwritten before a draw ever tries them (docs/rules.md). With
`learn_keep` = k, up to round(k x capacity) slots (never more than capacity minus the write) are protected: the
stored states solved at least once and not dropped, the most learnable first (p(1-p), then p). A write fills
the empty slots first, then the oldest unprotected ones (`kept_slots`), so a protected state stays until it
is dropped (always solved after `learn_min_tries`) or more learnable states outrank it.

**When the draw is re-ranked** (`learn_rescore`): ranking sorts all `capacity` scores, ~1.5 ms a step for
4,096 slots and 2 seeds on a 2-core CPU, about a third of the demo's training step, where draws happen at
every step. With ``rollout`` (the default) the probabilities are computed once per write of the buffer,
which our agents make once per rollout (`feed`), and kept in the buffer state (``probs``); the episodes
that end within a rollout count from the next one. Starts already wait in the restarter's pools for up to
``pool_size / refresh`` steps, so the draw was never fresher than that. With ``step`` the draw is ranked
from the counts of that very step, as the rule was first written. Brax's trainers feed no rollout (the
wrapper stores a state at every step), so under `brax_starts.wrap_env_fn` the rule always runs ``step``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_starts import flat_buffer
from mjx_starts.rules.scored import ScoredStarts


class LearnabilityStarts(ScoredStarts):
  needs_success = True

  def init_side(self):
    c = self.cfg.capacity
    return {
      "tries": jnp.zeros(c, jnp.float32),
      "wins": jnp.zeros(c, jnp.float32),
      "stamp": jnp.zeros(c, jnp.int32),  # `clock` at the slot's last update (written or tried)
      "clock": jnp.zeros((), jnp.int32),  # record steps so far
      **({"probs": jnp.zeros(c, jnp.float32)} if self.per_rollout else {}),  # the draw, as of the last write
      **({"written_at": jnp.zeros(c, jnp.int32)} if self.keeps else {}),  # the FIFO's `writes` after each slot's write
    }

  @property
  def per_rollout(self) -> bool:
    return self.cfg.learn_rescore == "rollout"

  @property
  def keeps(self) -> bool:
    return self.cfg.learn_keep > 0

  def store(self, buf, items, priorities=None):
    buf = self._store_keeping(buf, items) if self.keeps else super().store(buf, items, priorities)
    return {**buf, "probs": self.probabilities(buf)} if self.per_rollout else buf

  def _store_keeping(self, buf, items):
    """Write `items` [B] into `kept_slots` (module docstring): the FIFO's count and writes advance as a FIFO's
    would, each written slot is stamped with the writes after it."""
    c = self.cfg.capacity
    batch = jax.tree.leaves(items)[0].shape[0]
    b = min(batch, c)  # only the last `capacity` survive, as in the FIFO
    items = jax.tree.map(lambda x: x[batch - b :], items)
    flat = buf["flat"]
    keep = min(round(self.cfg.learn_keep * c), c - b)
    age = flat.writes - buf["written_at"]  # writes since each slot's own (int32 differences wrap exactly)
    slots = kept_slots(buf["tries"], buf["wins"], age, flat.count, b, keep=keep, min_tries=self.cfg.learn_min_tries)
    flat = flat_buffer.flat_write(flat, items, slots, batch, capacity=c)
    side = self.written(buf, slots, items, 0)
    return {**buf, **side, "written_at": buf["written_at"].at[slots].set(flat.writes), "flat": flat}

  def _current(self, buf, idx, sampled_at):
    """Whether slot `idx` still holds what it held at `sampled_at` (the FIFO's writes when it was drawn)."""
    if self.keeps:  # not rewritten since: the slot's write is at least as old as the draw (wrap-safe differences)
      writes = buf["flat"].writes
      return (writes - buf["written_at"][idx]) >= (writes - sampled_at)
    return self.buffer.current(buf["flat"], idx, sampled_at)

  def draw_probabilities(self, buf):
    return buf["probs"] if self.per_rollout else self.probabilities(buf)

  def written(self, buf, slots, items, skip):
    """The slots written start with no tries."""
    return {
      "tries": buf["tries"].at[slots].set(0.0),
      "wins": buf["wins"].at[slots].set(0.0),
      "stamp": buf["stamp"].at[slots].set(buf["clock"]),
    }

  # --- outcomes: an episode's success counted at the state it began from ---------------------------
  def outcome(self, state, done, success, buf):
    o = state.origin
    valid = done & state.from_buffer & (o.index >= 0)
    valid &= self._current(buf, jnp.maximum(o.index, 0), o.sampled_at)
    idx = jnp.where(valid, o.index, self.cfg.capacity)  # out of range: dropped by the scatter
    win = jnp.where(valid, success, 0.0).astype(jnp.float32)
    clock = buf["clock"] + 1
    return {
      **buf,
      "tries": buf["tries"].at[idx].add(valid.astype(jnp.float32), mode="drop"),
      "wins": buf["wins"].at[idx].add(win, mode="drop"),
      "stamp": buf["stamp"].at[idx].set(clock, mode="drop"),
      "clock": clock,
    }

  # --- sampling -------------------------------------------------------------------------------------
  def probabilities(self, buf):
    """[capacity] float32: each slot's probability per draw (module docstring)."""
    return learnability_probabilities(
      buf["tries"],
      buf["wins"],
      buf["stamp"],
      buf["clock"],
      self.size(buf),
      min_tries=self.cfg.learn_min_tries,
      temperature=self.cfg.learn_temperature,
      staleness=self.cfg.learn_staleness,
    )

  def metrics(self, buf) -> dict:
    stored = jnp.arange(self.cfg.capacity) < self.size(buf)
    n = jnp.maximum(stored.sum(), 1).astype(jnp.float32)
    tried = stored & (buf["tries"] > 0)
    p = buf["wins"] / jnp.maximum(buf["tries"], 1.0)
    dropped = stored & _dropped(buf["tries"], buf["wins"], self.cfg.learn_min_tries)
    return {
      "buffer_fill": self.size(buf).astype(jnp.float32),
      "learn_tried_share": tried.sum() / n,
      "learn_dropped_share": dropped.sum() / n,
      "learn_success_mean": jnp.where(tried, p, 0.0).sum() / jnp.maximum(tried.sum(), 1),
    }


def _dropped(tries, wins, min_tries: int):
  return (tries >= min_tries) & ((wins == 0) | (wins == tries))


def kept_slots(tries, wins, age, count, b: int, *, keep: int, min_tries: int):
  """The `b` (static) slots [b] int32 a write of `learn_keep` fills, in the order it fills them: the empty ones
  (index `count` on) first, then the filled ones by `age` (writes since each slot's own write, oldest first, then
  the lower index), leaving out the `keep` (static) protected: the filled slots solved at least once and not
  dropped, the most learnable first (the higher p(1-p), then the higher p, then the lower index). Needs
  b <= capacity - keep."""
  c = tries.shape[0]
  idx = jnp.arange(c, dtype=jnp.int32)
  filled = idx < count
  p = wins / jnp.maximum(tries, 1.0)
  candidate = filled & (wins > 0) & ~_dropped(tries, wins, min_tries)
  protected = jnp.zeros(c, bool)
  if keep > 0:
    best_first = ((~candidate).astype(jnp.int32), -p * (1.0 - p), -p, idx)  # sorted lexicographically
    protected = protected.at[jax.lax.sort(best_first, num_keys=4)[3][:keep]].set(True) & candidate
  band = jnp.where(filled, jnp.where(protected, 2, 1), 0)  # 0 empty, 1 overwritable, 2 protected
  fill_first = (band, jnp.where(filled, -age, 0), idx)  # the band, then the oldest, then the lower index
  return jax.lax.sort(fill_first, num_keys=3)[2][:b].astype(jnp.int32)


def learnability_probabilities(
  tries, wins, stamp, clock, size, *, min_tries: int, temperature: float, staleness: float
):
  """Draw probabilities [C] of the learnability rule from per-slot `tries`, `wins` [C] float32, `stamp` [C]
  int32 (the `clock` of each slot's last update) and the filled `size`: the rank of p(1-p) among the
  eligible slots (not dropped, filled) with weight rank^(-1/temperature), mixed with `staleness` of a draw
  in proportion to `clock - stamp`. Uniform over the filled slots while none is eligible."""
  c = tries.shape[0]
  stored = jnp.arange(c) < size
  p = wins / jnp.maximum(tries, 1.0)
  score = jnp.where(tries > 0, p * (1.0 - p), 0.25)
  eligible = stored & ~_dropped(tries, wins, min_tries)
  score = jnp.where(eligible, score, -1.0)
  rank = jnp.searchsorted(jnp.sort(-score), -score, side="left") + 1  # 1 + how many score strictly higher
  h = jnp.where(eligible, rank.astype(jnp.float32) ** (-1.0 / temperature), 0.0)
  p_score = h / jnp.maximum(h.sum(), 1e-30)
  stale = jnp.where(eligible, (clock - stamp).astype(jnp.float32), 0.0)
  p_stale = jnp.where(stale.sum() > 0, stale / jnp.maximum(stale.sum(), 1e-30), p_score)
  mixed = (1.0 - staleness) * p_score + staleness * p_stale
  uniform = stored / jnp.maximum(stored.sum(), 1)
  return jnp.where(eligible.any(), mixed, uniform).astype(jnp.float32)
