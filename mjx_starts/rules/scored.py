"""The shared base of the start rules that score stored states themselves (learnability, novelty): the flat
rule's FIFO of visited states, stored uniformly, with per-slot side arrays beside it, and draws in
proportion to the subclass's `probabilities`. It needs no TD error, so Brax's trainers run it.

Its buffer state is ``{"flat": FlatState, **side}``. A subclass gives `init_side` (its arrays), `written`
(what the slots a write overwrites start with) and `probabilities` ([capacity] per draw); storing, feeding
and sampling are here. A subclass may cache its draw's probabilities: refresh them in `store`, read them in
`draw_probabilities`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_starts import flat_buffer
from mjx_starts.rules.flat import FlatStarts


class ScoredStarts(FlatStarts):
  has_buffer = True

  @classmethod
  def make_buffer(cls, cfg, T: int):
    return flat_buffer.make_flat(cfg.capacity, False, cfg.alpha, cfg.eps, cfg.priority)  # uniform storage

  @classmethod
  def refusal(cls, cfg):
    return None  # no TD errors needed: Brax's trainers run it

  def init_side(self) -> dict:
    """The side arrays of an empty buffer."""
    raise NotImplementedError

  def written(self, buf, slots, items, skip: int) -> dict:
    """The side arrays after `items` [B] were written into `slots` [B - skip] (the first `skip` dropped)."""
    raise NotImplementedError

  def probabilities(self, buf):
    """[capacity] float32: each slot's probability per draw."""
    raise NotImplementedError

  def init_buffer(self, example_item):
    return {"flat": self.buffer.init(example_item), **self.init_side()}

  def size(self, buf):
    return self.buffer.size(buf["flat"])

  def store(self, buf, items, priorities=None):
    """Add `items` [B] to the FIFO (uniformly: `priorities` are ignored) and update the side arrays."""
    b = jax.tree.leaves(items)[0].shape[0]
    skip, slots = flat_buffer.written_slots(buf["flat"], b, self.cfg.capacity)
    side = self.written(buf, slots, items, skip)
    return {**buf, **side, "flat": self.buffer.add(buf["flat"], items)}

  def draw_probabilities(self, buf):
    """[capacity] float32: the probabilities `sample` draws by (default: `probabilities`, fresh)."""
    return self.probabilities(buf)

  def feed(self, buf, transitions, td_errors):
    return self.add_visited(buf, transitions, td_errors), {}

  def sample(self, buf, key, k: int):
    flat = buf["flat"]
    idx = jax.random.choice(key, self.cfg.capacity, (k,), p=self.draw_probabilities(buf)).astype(jnp.int32)
    return self.starts(flat, jax.tree.map(lambda x: x[idx], flat.items), idx)
