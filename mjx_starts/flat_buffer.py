"""The flat start-state buffer (paper 4.3.1): a FIFO of the most recently added items, sampled uniformly or
in proportion to a priority (Schaul et al.'s proportional scheme over a `sum_tree`).

flashbax's shape: module-level pure functions over an explicit `FlatState` (``flat_init``, ``flat_add``,
``flat_sample``, ``flat_update_priorities``, ``flat_current``, ...) take their options as keywords;
``validate_flat_args`` checks the options once, and ``make_flat`` (also ``buffers.flat``) binds them into a
`FlatBuffer` namespace. Every function is fixed-shape and safe under ``jax.jit`` and ``jax.vmap``.

A priority formula is a named module-level function ``f(delta, alpha, eps) -> p`` listed in `PRIORITIES`;
a new one is a function and a line there (the config's ``starts.priority`` names it).
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple, Optional

import chex
import jax
import jax.numpy as jnp

from mjx_starts import sum_tree
from mjx_starts.buffer_util import check_like, leading, stack_like, validate

PyTree = Any

__all__ = [
  "FlatState",
  "FlatBuffer",
  "FLAT_ARGS",
  "PRIORITIES",
  "td_priority",
  "validate_flat_args",
  "flat_init",
  "flat_add",
  "flat_write",
  "flat_sample",
  "flat_update_priorities",
  "flat_current",
  "flat_size",
  "flat_can_sample",
  "make_flat",
]


@chex.dataclass
class FlatState:
  """State of a flat buffer of ``capacity`` slots.

  items: the item pytree with leaves [capacity, ...]. pos: int32, the next slot to write (the
  oldest once full). count: int32, filled slots (saturates at capacity). writes: int32, items
  added so far (wraps around at 2**31; only differences are used). max_priority: float32,
  the largest stored priority seen (1.0 initially). tree: a ``sum_tree.SumTree`` over the
  stored priorities (prioritized buffers), else None.
  """

  items: PyTree
  pos: jax.Array
  count: jax.Array
  writes: jax.Array
  max_priority: jax.Array
  tree: Optional[sum_tree.SumTree]


class FlatBuffer(NamedTuple):
  """The pure functions of a flat buffer, its options bound (see ``make_flat``)."""

  init: Callable[[PyTree], FlatState]
  add: Callable[..., FlatState]
  sample: Callable[[FlatState, jax.Array, int], tuple]
  update_priorities: Callable[..., FlatState]
  size: Callable[[FlatState], jax.Array]
  can_sample: Callable[[FlatState], jax.Array]
  priority: Callable[[jax.Array], jax.Array]
  current: Callable[[FlatState, jax.Array, jax.Array], jax.Array]


def td_priority(delta: jax.Array, alpha: float, eps: float) -> jax.Array:
  """``(|delta| + eps) ** alpha`` of TD errors ``delta`` [...] (PER's proportional scheme; paper 4.3.1)."""
  return (jnp.abs(jnp.asarray(delta, jnp.float32)) + jnp.float32(eps)) ** jnp.float32(alpha)


PRIORITIES = {"td": td_priority}
"""The priority formulas by name: ``f(delta, alpha, eps) -> p``, what a prioritized buffer stores."""

FLAT_ARGS = {
  "capacity": dict(low=1),
  "alpha": dict(low=0.0),
  "eps": dict(above=0.0),
  "priority": dict(choices=PRIORITIES),
}
"""The allowed values of the flat buffer's options, as `schema.field` bounds (the `starts:` section uses them)."""


def validate_flat_args(capacity: int, alpha: float, eps: float, priority: str = "td") -> None:
  """Raise ``ValueError`` unless the flat buffer's options lie in `FLAT_ARGS`."""
  values = {"capacity": capacity, "alpha": alpha, "eps": eps, "priority": priority}
  validate("flat", FLAT_ARGS, values, {"eps": " (a zero priority could never be sampled)"})


def flat_init(example_item: PyTree, capacity: int, prioritized: bool) -> FlatState:
  """An empty buffer of ``capacity`` slots for items like ``example_item`` (no batch axis)."""
  return FlatState(
    items=stack_like(example_item, (capacity,)),
    pos=jnp.zeros((), jnp.int32),
    count=jnp.zeros((), jnp.int32),
    writes=jnp.zeros((), jnp.int32),
    max_priority=jnp.ones((), jnp.float32),
    tree=sum_tree.init(capacity) if prioritized else None,
  )


def written_slots(state: FlatState, b: int, capacity: int) -> tuple[int, jax.Array]:
  """(skip, slots): adding a batch of `b` (static) items to `state` drops its first `skip` (overwritten within
  the batch itself) and writes the rest into `slots` [b - skip] int32, in batch order."""
  skip = max(b - capacity, 0)
  return skip, (state.pos + skip + jnp.arange(b - skip, dtype=jnp.int32)) % capacity


def flat_add(state: FlatState, items: PyTree, priorities=None, *, capacity: int, priority: Callable) -> FlatState:
  """Write ``items`` (leaves [B, ...]) over the oldest slots in batch order; ``priorities``: raw TD errors [B]
  stored as ``priority(delta)``, or None for the largest priority seen. Only the last ``capacity`` of B
  survive. A uniform buffer (no ``state.tree``) ignores ``priorities``."""
  b = leading("flat.add", "items", items)
  check_like("flat.add", "items", items, state.items, 1, (b,))
  if priorities is not None and tuple(jnp.shape(priorities)) != (b,):
    raise ValueError(f"flat.add: priorities has shape {tuple(jnp.shape(priorities))}; expected ({b},)")
  skip, slots = written_slots(state, b, capacity)
  if skip:
    items = jax.tree.map(lambda x: x[skip:], items)
    if priorities is not None:
      priorities = jnp.asarray(priorities)[skip:]
  k = b - skip
  state = flat_write(state, items, slots, b, capacity=capacity)
  if state.tree is None:
    return state
  p = jnp.broadcast_to(state.max_priority, (k,)) if priorities is None else priority(jnp.reshape(priorities, (k,)))
  return state.replace(
    tree=sum_tree.set(state.tree, slots, p), max_priority=jnp.maximum(state.max_priority, jnp.max(p))
  )


def flat_write(state: FlatState, items: PyTree, slots, b: int, *, capacity: int) -> FlatState:
  """Write ``items`` (leaves [k, ...]) into the distinct ``slots`` [k] and advance ``pos``, ``count`` and
  ``writes`` by ``b`` (static), the whole batch of an add, the ``b - k`` it overwrote within itself included:
  `flat_add`'s write, which a rule that chooses its own slots (learnability's ``learn_keep``) shares."""
  new_items = jax.tree.map(
    lambda buf, x: buf.at[slots].set(x.astype(buf.dtype), unique_indices=True), state.items, items
  )
  return state.replace(
    items=new_items,
    pos=(state.pos + b) % capacity,
    count=jnp.minimum(state.count + b, capacity),
    writes=state.writes + jnp.int32(b),
  )


def flat_sample(state: FlatState, key: jax.Array, n: int) -> tuple[PyTree, jax.Array, jax.Array]:
  """``n`` (static) draws: (items leaves [n, ...], idx [n] int32, probs [n] float32, each slot's probability
  per draw). Uniform over filled slots, or stratified by priority and then permuted."""
  if state.tree is not None:
    k_draw, k_perm = jax.random.split(key)
    idx = jax.random.permutation(k_perm, sum_tree.sample(state.tree, k_draw, n))
    probs = sum_tree.get(state.tree, idx) / sum_tree.total(state.tree)
  else:
    size = jnp.maximum(state.count, 1)
    idx = jax.random.randint(key, (n,), 0, size, jnp.int32)
    probs = jnp.broadcast_to(1.0 / size.astype(jnp.float32), (n,))
  return jax.tree.map(lambda buf: buf[idx], state.items), idx, probs


def flat_current(state: FlatState, idx, sampled_at, *, capacity: int) -> jax.Array:
  """bool [K]: whether slot ``idx`` [K] still holds what it held when the buffer had ``sampled_at`` [K] writes."""
  idx = jnp.asarray(idx, jnp.int32)
  since = state.writes - jnp.asarray(sampled_at, jnp.int32)  # wrapping int32: exact below 2**31
  pos_then = (state.pos - since % capacity) % capacity
  # The j-th write after sampling (0-based) went to slot (pos_then + j) mod capacity.
  return (since >= 0) & (since <= (idx - pos_then) % capacity)


def flat_update_priorities(
  state: FlatState, idx, td_errors, sampled_at=None, *, capacity: int, priority: Callable
) -> FlatState:
  """Store ``priority(td_errors)`` [K] at slots ``idx`` [K]: the last duplicate wins; empty, negative and (with
  ``sampled_at`` [K]) since-overwritten slots are skipped. A no-op for a uniform buffer."""
  shape = tuple(jnp.shape(idx))
  for name, x in (("td_errors", td_errors), ("sampled_at", sampled_at)):
    if x is not None and tuple(jnp.shape(x)) != shape:
      raise ValueError(
        f"flat.update_priorities: {name} has shape {tuple(jnp.shape(x))}; expected {shape} (that of idx)"
      )
  if state.tree is None:
    return state
  idx = jnp.asarray(idx, jnp.int32).reshape(-1)
  keep = (idx >= 0) & (idx < state.count)
  if sampled_at is not None:
    keep &= flat_current(state, idx, jnp.reshape(sampled_at, idx.shape), capacity=capacity)
  idx = jnp.where(keep, idx, -1)
  tree = sum_tree.set(state.tree, idx, priority(jnp.reshape(td_errors, idx.shape)))
  # What was stored: a duplicate overwritten within the call was never a priority.
  seen = jnp.max(jnp.where(idx >= 0, sum_tree.get(tree, idx), 0.0), initial=0.0)
  return state.replace(tree=tree, max_priority=jnp.maximum(state.max_priority, seen))


def flat_size(state: FlatState) -> jax.Array:
  """Filled slots (int32)."""
  return state.count


def flat_can_sample(state: FlatState) -> jax.Array:
  """Whether a slot is filled (bool)."""
  return state.count > 0


def make_flat(
  capacity: int = 20_000, prioritized: bool = False, alpha: float = 0.4, eps: float = 1e-6, priority: str = "td"
) -> FlatBuffer:
  """A FIFO buffer of the ``capacity`` most recently added items (paper 4.3.1).

  Sampling is uniform over filled slots, or (``prioritized``) proportional to the stored priority, by
  default ``p = (|delta| + eps) ** alpha`` of Schaul et al.'s proportional scheme (``priority`` names a
  formula of `PRIORITIES`; alpha 0.4, eps 1e-6 as the paper's Figure 4; no importance weights, since biased
  starts do not bias the MDP's transitions).

  - ``init(example_item) -> state``: ``example_item`` has no batch axis.
  - ``add(state, items, priorities=None) -> state``: ``items`` leaves [B, ...] overwrite the
    oldest slots in batch order. Items must have the example item's structure and, after B, its
    leaf shapes (a ``ValueError`` at trace time names the field and both shapes). ``priorities``
    are raw TD errors ``delta`` [B] (stored as ``p``); None stores the maximum priority seen so
    far (1.0 in a fresh buffer). B may exceed ``capacity``: then only the last ``capacity`` items
    survive, exactly as if added one by one. A uniform buffer ignores ``priorities``.
  - ``sample(state, key, n) -> (items, idx, probs)``: ``n`` static; items leaves [n, ...],
    ``idx`` [n] int32 slots, ``probs`` [n] float32 the probability each slot had per draw
    (``1/size``, or ``p_i / sum p`` from the same float32 tree the draw used). Prioritized draws
    are stratified (one per equal stratum of the total mass) and then randomly permuted, so
    order carries no information. Never returns an empty slot once ``can_sample``; before that
    the output is meaningless (check ``can_sample``).
  - ``update_priorities(state, idx, td_errors, sampled_at=None) -> state``: ``idx`` [K],
    ``td_errors`` [K]; duplicates: the last occurrence wins (and only the winner counts towards
    the maximum priority); indices of empty slots and negative indices are ignored. With
    ``sampled_at`` [K] (``state.writes`` when each index was sampled), an index whose slot has
    been overwritten since is ignored; without it, a stale index updates the new occupant, as
    in PER, where priorities are written back right after sampling. A no-op for a uniform buffer.
  - ``size(state)``: filled slots; ``can_sample(state)``: ``size > 0``.
  - ``priority(delta)``: the stored value, ``(|delta| + eps) ** alpha`` by default.
  - ``current(state, idx, sampled_at) -> bool [K]``: whether slot ``idx`` still holds the item it
    held when the buffer had ``sampled_at`` writes (exact while fewer than 2**31 items were
    added in between).
  """
  capacity = int(capacity)
  validate_flat_args(capacity, alpha, eps, priority)
  formula = functools.partial(PRIORITIES[priority], alpha=alpha, eps=eps)
  bound = dict(capacity=capacity, priority=formula)
  return FlatBuffer(
    init=functools.partial(flat_init, capacity=capacity, prioritized=bool(prioritized)),
    add=functools.partial(flat_add, **bound),
    sample=flat_sample,
    update_priorities=functools.partial(flat_update_priorities, **bound),
    size=flat_size,
    can_sample=flat_can_sample,
    priority=formula,
    current=functools.partial(flat_current, capacity=capacity),
  )


flat = make_flat
