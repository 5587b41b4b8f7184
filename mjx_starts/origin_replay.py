"""Replay by origin: a FIFO of transitions that knows which episodes began at an original start, and keeps a
share of each batch from those.

With a start buffer, part of the episodes an off-policy agent collects begin at buffered states (part-way
along a trajectory, often near the goal), and a uniform replay batch holds them in proportion: the
original-start episodes, the ones the agent is evaluated on, are crowded out (docs/dial.md measured it
for DDPG at FetchReach). Here every stored transition carries ``from_buffer`` (1.0: its episode began at
a restored buffered state, as the restarter's transitions flag it), and a batch of ``n`` takes

    n_original = max(ceil(share * n), round(n * p)),   p = the replay's share of original-start transitions

rows from the original-start transitions and the rest from the buffered ones, each part uniform over its
transitions: at least `share` of every batch, and the replay's own share where that is larger (a uniform
batch's share in expectation). While one part is empty the whole batch comes from the other; before the
first buffered start, or at ratio 0, that batch is the uniform FIFO's, bit for bit (same key, same rows).

flashbax's shape, as `flat_buffer`: module-level pure functions over an explicit `OriginState`
(``origin_init``, ``origin_add``, ``origin_sample``, ``origin_split``, ``origin_counts``) with their options
as keywords, ``validate_origin_args``, and ``make_origin`` binding them into an `OriginReplay`. The
transitions live in a uniform `flat_buffer` FIFO; two `sum_tree`s with one 0/1 leaf per slot (original,
buffered) count each part and find its k-th transition, so a draw is exact and uniform within its part
at O(n log capacity). Fixed-shape, safe under ``jax.jit`` and ``jax.vmap``.
"""

from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp

from mjx_starts import flat_buffer, sum_tree
from mjx_starts.buffer_util import leading, validate

PyTree = Any

__all__ = [
  "ORIGIN_FIELD",
  "ORIGIN_ARGS",
  "OriginState",
  "OriginReplay",
  "validate_origin_args",
  "origin_init",
  "origin_add",
  "origin_counts",
  "origin_split",
  "origin_sample",
  "make_origin",
]

ORIGIN_FIELD = "from_buffer"
"""The item field that says a transition's origin: 1.0 (or True) where its episode began at a buffered start."""

ORIGIN_ARGS = {"capacity": dict(low=1), "share": dict(low=0.0, high=1.0)}
"""The allowed values of the options, as `schema.field` bounds."""


@chex.dataclass
class OriginState:
  """flat: the transitions, a uniform `flat_buffer.FlatState` (items hold `ORIGIN_FIELD`). original, buffered:
  `sum_tree.SumTree`s with leaf 1 at the slots whose transition began at an original (buffered) start."""

  flat: flat_buffer.FlatState
  original: sum_tree.SumTree
  buffered: sum_tree.SumTree


class OriginReplay(NamedTuple):
  """The pure functions of a replay by origin, its options bound (see ``make_origin``)."""

  init: Callable[[PyTree], OriginState]
  add: Callable[[OriginState, PyTree], OriginState]
  sample: Callable[[OriginState, jax.Array, int], tuple]
  size: Callable[[OriginState], jax.Array]
  counts: Callable[[OriginState], tuple]


def validate_origin_args(capacity: int, share: float) -> None:
  """Raise ``ValueError`` unless the options lie in `ORIGIN_ARGS`."""
  validate("origin replay", ORIGIN_ARGS, {"capacity": capacity, "share": share}, {})


def origin_init(example_item: PyTree, capacity: int) -> OriginState:
  """An empty replay of ``capacity`` transitions like ``example_item`` (no batch axis; a dict with `ORIGIN_FIELD`)."""
  if not isinstance(example_item, dict) or ORIGIN_FIELD not in example_item:
    raise ValueError(f"origin replay: the example item needs a {ORIGIN_FIELD!r} field (the transition's origin)")
  return OriginState(
    flat=flat_buffer.flat_init(example_item, capacity, prioritized=False),
    original=sum_tree.init(capacity),
    buffered=sum_tree.init(capacity),
  )


def origin_add(state: OriginState, items: PyTree, *, capacity: int) -> OriginState:
  """Write ``items`` (leaves [B, ...], `ORIGIN_FIELD` [B]) over the oldest slots in batch order, as
  `flat_buffer.flat_add`, and mark each written slot in the tree of its origin (and clear it in the other)."""
  b = leading("origin.add", "items", items)
  skip, slots = flat_buffer.written_slots(state.flat, b, capacity)
  buffered = (jnp.reshape(items[ORIGIN_FIELD], (b,))[skip:] > 0).astype(jnp.float32)
  return OriginState(
    flat=flat_buffer.flat_add(state.flat, items, capacity=capacity, priority=flat_buffer.td_priority),
    original=sum_tree.set(state.original, slots, 1.0 - buffered),
    buffered=sum_tree.set(state.buffered, slots, buffered),
  )


def origin_counts(state: OriginState) -> tuple[jax.Array, jax.Array]:
  """(original, buffered): the stored transitions of each origin, int32 (exact below 2**24)."""
  return (
    sum_tree.total(state.original).astype(jnp.int32),
    sum_tree.total(state.buffered).astype(jnp.int32),
  )


def origin_split(n_original, n_buffered, n: int, share: float) -> jax.Array:
  """The rows of an `n`-row batch drawn from original-start transitions, int32: ``max(ceil(share * n),
  round(n * p))`` with ``p = n_original / (n_original + n_buffered)``; `n` while no buffered transition is
  stored, 0 while no original one is."""
  least = min(math.ceil(share * n - 1e-9), n)  # 1e-9: a share of k / n asks for k rows, not k + 1
  total = jnp.maximum(n_original + n_buffered, 1).astype(jnp.float32)
  natural = jnp.round(n * n_original.astype(jnp.float32) / total).astype(jnp.int32)
  rows = jnp.maximum(jnp.int32(least), natural)
  return jnp.where(n_buffered == 0, n, jnp.where(n_original == 0, 0, rows)).astype(jnp.int32)


def _uniform(tree: sum_tree.SumTree, count, key, n: int, capacity: int) -> jax.Array:
  """[n] int32: slots drawn uniformly among the tree's `count` marked leaves (the k-th marked leaf for k ~
  U{0..count-1}, found by the tree's descent); meaningless where `count` is 0."""
  k = jax.random.randint(key, (n,), 0, jnp.maximum(count, 1), jnp.int32)
  return jnp.minimum(sum_tree.find(tree, k.astype(jnp.float32) + 0.5), capacity - 1)


def origin_sample(state: OriginState, key: jax.Array, n: int, *, share: float, capacity: int) -> tuple:
  """``n`` (static) draws: (items leaves [n, ...], idx [n] int32). The first ``origin_split`` rows are uniform over
  the original-start transitions, the others uniform over the buffered ones (`ORIGIN_FIELD` of the returned
  items says which each row is). Needs a non-empty replay."""
  n_original, n_buffered = origin_counts(state)
  # The original part draws with `key` itself: while every stored transition is an original-start one
  # (no buffered start yet, or ratio 0) the k-th marked slot is slot k, so the batch is the uniform
  # FIFO's `flat_sample(state.flat, key, n)`, bit for bit.
  k_original, k_buffered = key, jax.random.fold_in(key, 1)
  from_original = jnp.arange(n) < origin_split(n_original, n_buffered, n, share)
  idx = jnp.where(
    from_original,
    _uniform(state.original, n_original, k_original, n, capacity),
    _uniform(state.buffered, n_buffered, k_buffered, n, capacity),
  )
  return jax.tree.map(lambda buf: buf[idx], state.flat.items), idx


def make_origin(capacity: int, share: float) -> OriginReplay:
  """The replay by origin of ``capacity`` transitions keeping at least ``share`` of each batch from
  original-start ones, its options checked once and bound."""
  validate_origin_args(capacity, share)
  return OriginReplay(
    init=lambda example: origin_init(example, capacity),
    add=lambda state, items: origin_add(state, items, capacity=capacity),
    sample=lambda state, key, n: origin_sample(state, key, n, share=share, capacity=capacity),
    size=lambda state: flat_buffer.flat_size(state.flat),
    counts=origin_counts,
  )
