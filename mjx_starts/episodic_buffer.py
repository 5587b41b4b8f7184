"""The episodic start-state buffer (paper 4.3.2): whole trajectories in classes, kept by their returns and
sampled by Eq. 1.

flashbax's shape: module-level pure functions over an explicit `EpisodicState` (``episodic_init``,
``episodic_add_trajectories``, ``episodic_sample``, ...) take their options explicitly;
``validate_episodic_args`` checks the options once, and ``episodic`` (also ``buffers.episodic``) binds them
into an `EpisodicBuffer` namespace. Every function is fixed-shape and safe under ``jax.jit`` and
``jax.vmap``.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple, Optional

import chex
import jax
import jax.numpy as jnp

from mjx_starts.buffer_util import check_like as _check_like, stack_like as _stack_like, validate as _validate

__all__ = [
  "EpisodicState",
  "EpisodicBuffer",
  "episodic",
  "ADMISSIONS",
  "EPISODIC_ARGS",
  "TRAJECTORY_FIELDS",
  "validate_episodic_args",
  "episodic_init",
  "episodic_add_trajectories",
  "episodic_sample",
  "episodic_probabilities",
  "episodic_size",
  "episodic_can_sample",
]

PyTree = Any


# --------------------------------------------------------------------------------------------
# Episodic buffer (paper 4.3.2)
# --------------------------------------------------------------------------------------------
# Module-level pure functions over an explicit `EpisodicState`; `episodic` validates the options
# once and binds them. Sizes are read from the state's shapes: M classes, 1 + S slots, T steps.


@chex.dataclass
class EpisodicState:
  """State of an episodic buffer: ``M = num_main`` classes of ``1 + S`` slots (``S = num_sub``).

  Slot 0 of a class holds its main trajectory, slots 1..S its sub trajectories; row position
  ``t`` of a slot is episodic step ``t`` (0..T-1, ``T = max_len``).
  states: item pytree, leaves [M, 1+S, T, ...]. rewards: [M, 1+S, T] float32, reward of the step
  taken from position t (0 past ``length``). prefix: [M, 1+S, T] float32, cumulative reward over
  [0, t). length: [M, 1+S] int32. ret: [M, 1+S] float32, the undiscounted return G over
  [0, length). version: [M, 1+S] int32, incremented at every write or clear of a slot.
  occupied: [M, 1+S] bool.
  """

  states: PyTree
  rewards: jax.Array
  prefix: jax.Array
  length: jax.Array
  ret: jax.Array
  version: jax.Array
  occupied: jax.Array


class EpisodicBuffer(NamedTuple):
  """The pure functions of an episodic buffer, its options bound (see ``episodic``)."""

  init: Callable[[PyTree], EpisodicState]
  add_trajectories: Callable[[EpisodicState, dict], EpisodicState]
  sample: Callable[[EpisodicState, jax.Array, int], tuple]
  size: Callable[[EpisodicState], jax.Array]
  can_sample: Callable[[EpisodicState], jax.Array]
  probabilities: Callable[[EpisodicState], tuple]


ADMISSIONS = ("beats_lowest", "beats_or_ties_lowest", "free_only")

TRAJECTORY_FIELDS = ("states", "rewards", "length", "valid", "class_id", "traj_id", "t0", "version")
_INT_FIELDS = ("length", "class_id", "traj_id", "t0", "version")

EPISODIC_ARGS = {
  "num_main": dict(low=1),
  "num_sub": dict(low=0),
  "max_len": dict(low=1),
  "eps": dict(above=0.0),
  "admission": dict(choices=ADMISSIONS),
}
"""The allowed values of `episodic`'s options, as `schema.field` bounds (the `starts:` config section uses them)."""


def validate_episodic_args(num_main: int, num_sub: int, max_len: int, eps: float, admission: str) -> None:
  """Raise ``ValueError`` unless `episodic`'s options lie in `EPISODIC_ARGS`."""
  values = {"num_main": num_main, "num_sub": num_sub, "max_len": max_len, "eps": eps, "admission": admission}
  _validate("episodic", EPISODIC_ARGS, values, {})


def _eq1(returns: jax.Array, mask: jax.Array, eps: float, axis: int = -1) -> jax.Array:
  """Eq. 1 of the paper: P = (G - d + eps) / sum, d = min(0, min G) over ``mask``; 0 off mask."""
  big = jnp.finfo(jnp.float32).max
  d = jnp.minimum(0.0, jnp.min(jnp.where(mask, returns, big), axis=axis, keepdims=True))
  w = jnp.where(mask, returns - d + jnp.float32(eps), 0.0)
  z = jnp.sum(w, axis=axis, keepdims=True)
  return w / jnp.where(z > 0, z, 1.0)


def _draw(key: jax.Array, probs: jax.Array) -> jax.Array:
  """One index per row of ``probs`` [..., K] by inverse CDF; only entries with probs > 0."""
  cdf = jnp.cumsum(probs, axis=-1)
  u = jax.random.uniform(key, probs.shape[:-1] + (1,), jnp.float32) * cdf[..., -1:]
  i = jnp.sum(cdf <= u, axis=-1)  # first entry whose cdf exceeds u: it has probs > 0
  # u may round up to the total: fall back to the last entry with probs > 0.
  last_pos = jnp.max(jnp.where(probs > 0, jnp.arange(probs.shape[-1]), -1), axis=-1)
  return jnp.maximum(jnp.minimum(i, last_pos), 0).astype(jnp.int32)


def episodic_init(example_item: PyTree, num_main: int, num_sub: int, max_len: int) -> EpisodicState:
  """An empty episodic buffer.

  Args:
    example_item: one stored state (any pytree, no batch axis).
    num_main: M, the number of classes.
    num_sub: S, sub-trajectory slots per class.
    max_len: T, the env's time limit.

  Returns:
    An ``EpisodicState`` with every slot empty; ``states`` leaves [M, 1+S, T, ...].
  """
  slots = (num_main, 1 + num_sub)
  zeros = jnp.zeros(slots + (max_len,), jnp.float32)
  return EpisodicState(
    states=_stack_like(example_item, slots + (max_len,)),
    rewards=zeros,
    prefix=zeros,
    length=jnp.zeros(slots, jnp.int32),
    ret=jnp.zeros(slots, jnp.float32),
    version=jnp.zeros(slots, jnp.int32),
    occupied=jnp.zeros(slots, bool),
  )


def _class_best(state) -> jax.Array:
  """The best stored return of each class [M] (-inf for an empty class): its Eq. 1 priority. ``state``:
  an ``EpisodicState`` or the ``_Slots`` of one (anything with ``occupied`` and ``ret`` [M, 1+S])."""
  return jnp.max(jnp.where(state.occupied, state.ret, -jnp.inf), axis=1)


def _beats(admission: str, new_return: jax.Array, lowest: jax.Array) -> jax.Array:
  """Whether a trajectory of ``new_return`` may replace the lowest stored one, under ``admission``."""
  if admission == "beats_lowest":
    return new_return > lowest
  if admission == "beats_or_ties_lowest":
    return new_return >= lowest
  return jnp.zeros_like(new_return > lowest)


def _check_trajectories(state: EpisodicState, trajs: dict) -> int:
  """Trace-time shape checks of ``trajs`` against the stored states; returns the batch size B."""
  where = "episodic.add_trajectories"
  max_len = state.rewards.shape[-1]
  missing = [f for f in TRAJECTORY_FIELDS if f not in trajs]
  if missing:
    raise ValueError(f"{where}: trajs lacks {', '.join(missing)}; expected the fields {', '.join(TRAJECTORY_FIELDS)}")
  if jnp.ndim(trajs["valid"]) != 1:
    raise ValueError(f"{where}: trajs['valid'] has shape {tuple(jnp.shape(trajs['valid']))}; expected (B,)")
  batch = int(jnp.shape(trajs["valid"])[0])
  for f in _INT_FIELDS:
    if tuple(jnp.shape(trajs[f])) != (batch,):
      raise ValueError(f"{where}: trajs['{f}'] has shape {tuple(jnp.shape(trajs[f]))}; expected ({batch},)")
  if tuple(jnp.shape(trajs["rewards"])) != (batch, max_len):
    raise ValueError(
      f"{where}: trajs['rewards'] has shape {tuple(jnp.shape(trajs['rewards']))}; "
      f"expected ({batch}, {max_len}) (B, max_len)"
    )
  _check_like(where, "trajs['states']", trajs["states"], state.states, 3, (batch, max_len))
  return batch


def _rows(state: EpisodicState, entries: dict) -> dict:
  """What each entry [K] would be stored as, read from ``state`` as it is before the call.

  A sub's row reads its parent's rewards over [0, t0). Reading them before the call is exact for every
  entry that can be stored: one whose parent slot was written or cleared earlier in the call has a new
  version there and is rejected (``_storable``), so a storable entry's parent holds what it held before.

  Returns a dict: parent (class, slot) [K] int32 each, clipped into range; is_sub, parent_in_range [K]
  bool; t0 [K] int32 (0 for a main, the unclipped start otherwise: ``_storable`` checks it); start [K]
  int32 (t0 clipped to [0, T-1]); rewards [K, T] float32 (0 past the length), prefix [K, T] float32,
  length [K] int32 (start + own length, clipped to T) and ret [K] float32 (sum of rewards).
  """
  num_main, slots = state.length.shape
  max_len = state.rewards.shape[-1]
  class_id, traj_id = entries["class_id"], entries["traj_id"]
  is_sub = class_id >= 0
  parent = (jnp.clip(class_id, 0, num_main - 1), jnp.clip(traj_id, 0, slots - 1))
  t0 = jnp.where(is_sub, entries["t0"], 0)
  start = jnp.clip(t0, 0, max_len - 1)
  length = start + jnp.clip(entries["length"], 0, max_len - start)
  position = jnp.arange(max_len)
  own_position = jnp.clip(position - start[:, None], 0, max_len - 1)
  own = jnp.take_along_axis(entries["rewards"], own_position, axis=1)
  rewards = jnp.where(position < start[:, None], state.rewards[parent], own)
  rewards = jnp.where(position < length[:, None], rewards, 0.0).astype(jnp.float32)
  return {
    "parent": parent,
    "is_sub": is_sub,
    "parent_in_range": (class_id < num_main) & (traj_id >= 0) & (traj_id < slots) & (t0 >= 0),
    "t0": t0,
    "start": start,
    "rewards": rewards,
    "prefix": jnp.cumsum(rewards, axis=1) - rewards,
    "length": length,
    "ret": jnp.sum(rewards, axis=1),
  }


class _Slots(NamedTuple):
  """The per-slot bookkeeping of an episodic buffer [M, 1+S]: what admission reads and writes."""

  occupied: jax.Array
  version: jax.Array
  length: jax.Array
  ret: jax.Array


def _storable(slots: _Slots, row: dict, valid: jax.Array, version: jax.Array) -> jax.Array:
  """Whether one entry may be stored now: it is valid and non-empty and, for a sub, its parent slot is
  occupied at the version it was sampled at, with its start inside the parent's length."""
  parent = (row["parent"][0], row["parent"][1])
  parent_ok = (
    row["parent_in_range"]
    & slots.occupied[parent]
    & (slots.version[parent] == version)
    & (row["t0"] < slots.length[parent])
  )
  return valid & (row["length"] >= 1) & (~row["is_sub"] | parent_ok)


def _destination(
  slots: _Slots, is_sub: jax.Array, parent_class: jax.Array, new_return: jax.Array, admission: str
) -> tuple[jax.Array, jax.Array, jax.Array]:
  """Where a trajectory of ``new_return`` goes, and whether ``admission`` lets it in.

  A main (``is_sub`` False) goes to the first free class, else to the class of the lowest best return;
  a sub goes to the first free sub slot of ``parent_class``, else to its lowest-return sub slot.
  Replacing needs ``_beats``. Returns (class_id, slot, admitted): int32, int32 and bool scalars.
  """
  best = _class_best(slots)
  free_classes = ~slots.occupied[:, 0]
  lowest_class = jnp.argmin(jnp.where(free_classes, jnp.inf, best))
  main_class = jnp.where(jnp.any(free_classes), jnp.argmax(free_classes), lowest_class)
  main_admitted = jnp.any(free_classes) | _beats(admission, new_return, best[lowest_class])
  if slots.length.shape[1] > 1:
    sub_returns = slots.ret[parent_class, 1:]
    free_subs = ~slots.occupied[parent_class, 1:]
    lowest_sub = jnp.argmin(jnp.where(free_subs, jnp.inf, sub_returns))
    sub_slot = 1 + jnp.where(jnp.any(free_subs), jnp.argmax(free_subs), lowest_sub)
    sub_admitted = jnp.any(free_subs) | _beats(admission, new_return, slots.ret[parent_class, 1 + lowest_sub])
  else:
    sub_slot, sub_admitted = jnp.int32(0), jnp.bool_(False)
  class_id = jnp.where(is_sub, parent_class, main_class)
  slot = jnp.where(is_sub, sub_slot, 0)
  return class_id, slot, jnp.where(is_sub, sub_admitted, main_admitted)


def _may_be_admitted(slots: _Slots, rows: dict, entries: dict, admission: str) -> jax.Array:
  """[K] bool: False for the entries that admission rejects whatever it admits before them in the same
  call, read from the bookkeeping before the call (``_admit`` need not visit them).

  Within a call a class is never freed, the lowest best return over the classes and the lowest return
  over a class's sub slots never fall (a trajectory replaces the lowest only when it beats it), and a
  slot's version only grows: every write or clear adds one, and a new main clears its whole class. So a
  main is rejected if no class is free and it does not beat the lowest best return now; a sub if its
  parent's version is below the one it was sampled at now, or equal to it but the parent is empty now,
  its start past the parent's length now, or no sub slot of its class is free and it does not beat the
  lowest of them now (if the class is cleared later, its parent's version grows, which rejects it too).
  A sub whose recorded version is above its parent's is kept: later writes could reach it."""
  width = slots.length.shape[1]
  best = _class_best(slots)
  free_classes = ~slots.occupied[:, 0]
  lowest = jnp.min(jnp.where(free_classes, jnp.inf, best))
  main_ok = jnp.any(free_classes) | _beats(admission, rows["ret"], lowest)
  if width > 1:
    parent = (rows["parent"][0], rows["parent"][1])
    free_subs = ~slots.occupied[:, 1:]
    lowest_sub = jnp.min(jnp.where(free_subs, jnp.inf, slots.ret[:, 1:]), axis=1)
    c, version, now = parent[0], entries["version"], slots.version[parent]
    room = jnp.any(free_subs, axis=1)[c] | _beats(admission, rows["ret"], lowest_sub[c])
    same = (version == now) & slots.occupied[parent] & (rows["t0"] < slots.length[parent]) & room
    sub_ok = rows["parent_in_range"] & ((version > now) | same)
  else:
    sub_ok = jnp.zeros_like(main_ok)
  return entries["valid"] & (rows["length"] >= 1) & jnp.where(rows["is_sub"], sub_ok, main_ok)


def _admit(slots: _Slots, rows: dict, entries: dict, count: jax.Array, admission: str) -> tuple[_Slots, jax.Array]:
  """Admission of the first ``count`` entries [K], one by one: the new bookkeeping and each entry's
  destination, a flat slot index ``class * (1+S) + slot`` [K] int32 (-1: not stored).

  A ``lax.while_loop`` over the ``count`` entries only, with the bookkeeping as its carry: the rows
  themselves are written afterwards, once (``_store``). Under ``vmap`` the loop runs as many rounds as
  the largest count of the batch, and selects only this small carry."""
  width = slots.length.shape[1]
  new_class_mask = jnp.arange(width) > 0

  def body(carry):
    i, slots, dest = carry
    row = jax.tree.map(lambda x: x[i], rows)
    storable = _storable(slots, row, entries["valid"][i], entries["version"][i])
    class_id, slot, admitted = _destination(slots, row["is_sub"], row["parent"][0], row["ret"], admission)
    admitted = storable & admitted
    cleared = new_class_mask & (admitted & ~row["is_sub"])  # a new main starts a new class: its subs go
    occupied = slots.occupied.at[class_id].set(slots.occupied[class_id] & ~cleared)
    version = slots.version.at[class_id].add(cleared.astype(jnp.int32))
    at = (class_id, slot)
    slots = _Slots(
      occupied=occupied.at[at].set(occupied[at] | admitted),
      version=version.at[at].add(admitted.astype(jnp.int32)),
      length=slots.length.at[at].set(jnp.where(admitted, row["length"], slots.length[at])),
      ret=slots.ret.at[at].set(jnp.where(admitted, row["ret"], slots.ret[at])),
    )
    dest = dest.at[i].set(jnp.where(admitted, class_id * width + slot, -1).astype(jnp.int32))
    return i + 1, slots, dest

  k = entries["valid"].shape[0]
  _, slots, dest = jax.lax.while_loop(
    lambda c: c[0] < count, body, (jnp.int32(0), slots, jnp.full((k,), -1, jnp.int32))
  )
  return slots, dest


ROWS_PER_PASS = 8
"""Rows the episodic buffer copies in per pass of `episodic_add_trajectories`: one pass always, more only
in a call that stores more (then a loop of passes). A row is T snapshots, so a pass over every entry of a
batch (80 envs) would copy T x 80 snapshots per env step whether or not any episode ended."""


def _store(state: EpisodicState, rows: dict, states: PyTree, order: jax.Array, dest: jax.Array) -> dict:
  """The rows of the admitted entries written into ``state``'s states, rewards and prefix. An entry
  written over later in the same call (same destination) is skipped, so each slot gets its last writer,
  as if written one by one. Returns the three new fields.

  A row's states: positions [0, start) its parent's (as before the call, see ``_rows``), then the
  entry's own from its first one (``states`` leaves [B, T, ...], the batch in its given order; entry i
  of the call is batch entry ``order[i]``). States are copied ``ROWS_PER_PASS`` rows per pass, in entry
  order: a pass reads no slot an earlier pass wrote, since a storable entry's parent was not written
  before it in the call (``_rows``). Rewards and prefixes (T floats a row) go in one scatter.
  """
  num_main, width = state.length.shape
  max_len = state.rewards.shape[-1]
  k = dest.shape[0]
  later = jnp.arange(k)[None, :] > jnp.arange(k)[:, None]
  written = (dest >= 0) & ~jnp.any(later & (dest[None, :] == dest[:, None]), axis=1)
  past_end = num_main * width  # indices from here on are dropped by the scatters

  def scatter(stored, target, new):
    flat = stored.reshape((num_main * width,) + stored.shape[2:])
    flat = flat.at[target].set(new.astype(stored.dtype), mode="drop", unique_indices=True)
    return flat.reshape(stored.shape)

  target = jnp.where(written, dest, past_end + jnp.arange(k, dtype=jnp.int32))
  new_rewards, new_prefix = _materialized((rows["rewards"], rows["prefix"]))
  out = {"rewards": scatter(state.rewards, target, new_rewards), "prefix": scatter(state.prefix, target, new_prefix)}

  w = min(ROWS_PER_PASS, k)
  num_written = jnp.sum(written.astype(jnp.int32))
  writers = jnp.argsort(~written, stable=True)  # [K] the written entries first, in entry order
  writers = jnp.concatenate([writers, jnp.zeros((-k) % w, writers.dtype)])

  def one_pass(stored_states, inputs, j):
    rows, states, order, dest, writers, num_written = inputs
    position = jnp.arange(max_len)
    rank = j * w + jnp.arange(w, dtype=jnp.int32)
    e = jax.lax.dynamic_slice(writers, (j * w,), (w,))
    tgt = jnp.where(rank < num_written, dest[e], past_end + jnp.arange(w, dtype=jnp.int32))
    start = rows["start"][e][:, None]
    from_parent = position < start  # [w, T]
    own_position = jnp.clip(position - start, 0, max_len - 1)
    parent = (rows["parent"][0][e], rows["parent"][1][e])

    def splice(stored, own):
      own = own[order[e][:, None], own_position].astype(stored.dtype)  # [w, T, ...]
      select = from_parent.reshape(from_parent.shape + (1,) * (own.ndim - 2))
      return jnp.where(select, stored[parent], own)

    new_rows = _materialized(jax.tree.map(splice, stored_states, states))
    return jax.tree.map(lambda stored, new: scatter(stored, tgt, new), stored_states, new_rows)

  inputs = ({"start": rows["start"], "parent": rows["parent"]}, states, order, dest, writers, num_written)
  first = one_pass(state.states, inputs, jnp.int32(0))
  out["states"] = _more_passes(0)(one_pass, first, inputs, w)
  return out


def _materialized(rows):
  """`rows` unchanged, computed in full before anything that uses them: the rows a scatter writes into the
  store, when they were read from that store (a sub's prefix from its parent). Without the barrier XLA's GPU
  backend fuses that read into the scatter, which then cannot write in place: it copied the whole store
  (5.9 GB at Figure 3's 168 seeds) at every env step and every pass. The values are the same bits."""
  return jax.lax.optimization_barrier(rows)


@functools.lru_cache(maxsize=None)
def _more_passes(batch_dims: int):
  """``passes(one_pass, stored, inputs, w)``: the passes after the first, ``stored = one_pass(stored, j)``
  for j = 1, 2, ... while ``j * w < num_written`` (``inputs[-1]``), over ``batch_dims`` leading batch axes
  of every array (``one_pass`` is vmapped over them).

  Under ``vmap`` a ``lax.while_loop`` whose condition is batched runs while any member's holds and
  selects every member's carry between its old and new value after each round: here the carry is the
  stored states, so each round would copy the whole store and select over it (XLA cannot scatter in
  place into a buffer the select still reads). A pass past a member's own count writes nothing (all its
  targets are out of range, dropped), so this function's batching rule runs the loop on the batch's
  largest count with no select: the same values, and the store updated in place. Nested ``vmap``s
  each add a batch axis (``_more_passes(batch_dims + 1)``)."""

  def run(one_pass, stored, inputs, w):
    step = one_pass
    for _ in range(batch_dims):
      step = jax.vmap(step, in_axes=(0, 0, None))
    num_written = inputs[-1]
    return jax.lax.while_loop(
      lambda c: jnp.any(c[0] * w < num_written),
      lambda c: (c[0] + 1, step(c[1], inputs, c[0])),
      (jnp.int32(1), stored),
    )[1]

  def passes(one_pass, stored, inputs, w):
    f = jax.custom_batching.custom_vmap(lambda stored, inputs: run(one_pass, stored, inputs, w))

    @f.def_vmap
    def rule(axis_size, in_batched, stored, inputs):
      front = lambda x, b: x if b else jnp.broadcast_to(x, (axis_size,) + jnp.shape(x))
      stored, inputs = jax.tree.map(front, (stored, inputs), tuple(in_batched))
      out = _more_passes(batch_dims + 1)(one_pass, stored, inputs, w)
      return out, jax.tree.map(lambda _: True, out)

    return f(stored, inputs)

  return passes


def _entries(trajs: dict, order) -> dict:
  """The bookkeeping fields of `trajs` (rewards, valid and ``_INT_FIELDS``) in the order `order` (indices,
  or ``slice(None)``: batch order), typed."""
  entries = {f: jnp.asarray(trajs[f])[order] for f in ("rewards", "valid") + _INT_FIELDS}
  for f in _INT_FIELDS:
    entries[f] = entries[f].astype(jnp.int32)
  entries["valid"] = entries["valid"].astype(bool)
  return entries


def _candidates(state: EpisodicState, slots: _Slots, trajs: dict, considered: int, admission: str):
  """(order [considered], count, entries, rows): the entries that admission visits, those of the first
  `considered` valid ones that ``_may_be_admitted`` keeps, first and in batch order (``count`` of them),
  then the others; ``entries`` and ``rows`` (``_entries``, ``_rows``) in that order."""
  batched = _entries(trajs, slice(None))  # every entry, in batch order
  valid = batched["valid"]
  all_rows = _rows(state, batched)
  first = valid & (jnp.cumsum(valid.astype(jnp.int32)) <= considered)  # the entries this call considers
  candidate = first & _may_be_admitted(slots, all_rows, batched, admission)
  order = jnp.argsort(~candidate, stable=True)[:considered]  # the candidates first, in batch order
  count = jnp.sum(candidate.astype(jnp.int32))
  return order, count, jax.tree.map(lambda x: x[order], batched), jax.tree.map(lambda x: x[order], all_rows)


def episodic_add_trajectories(
  state: EpisodicState, trajs: dict, admission: str = "beats_lowest", max_adds: Optional[int] = None
) -> EpisodicState:
  """Admit a batch of finished trajectories, one by one in batch order (paper 4.3.2).

  A sub trajectory is stored augmented: positions [0, t0) are its parent's states and rewards,
  [t0, t0 + length) its own; its length is t0 + length (clipped to T) and its return the parent's
  reward over [0, t0) plus its own. It is rejected when the parent slot's version changed since
  sampling (parent replaced or its class cleared), when the parent is empty, or when t0 is outside
  the parent's [0, length). Entries of total length 0 are ignored.

  Admission: a main goes to the first free class, a sub to the first free sub slot of its class;
  when none is free, ``"beats_lowest"`` replaces the lowest-return one there if the new return is
  strictly greater (ties keep the old one), ``"beats_or_ties_lowest"`` also replaces on ties,
  ``"free_only"`` never replaces. At the main level a class counts by its best return (its Eq. 1
  priority), so a class whose subs improved on its main is kept. Writing a main clears its class's
  subs (a new class). The lowest index wins ties in "first free" and "lowest".

  Cost: the admission decisions run one entry at a time over the slots' bookkeeping only, and only over
  the valid entries that the bookkeeping before the call does not already reject (``_may_be_admitted``;
  a loop of as many rounds as there are such entries, none when no trajectory ended); the admitted
  rows are then copied in, each slot from its last writer, ``ROWS_PER_PASS`` rows per pass (one pass
  unless more are admitted). The result is that of writing the entries one by one.

  Args:
    state: the buffer.
    trajs: a dict batched on a leading axis B: states (leaves [B, T, ...], the finished episode's
      own states from its first one), rewards [B, T], length [B] int32, valid [B] bool (others are
      ignored), class_id [B] int32 (-1: a main trajectory from an original start, else the class
      its start was sampled from), traj_id [B] (the parent's slot in that class), t0 [B] (episodic
      step of the start in the parent), version [B] (the parent slot's version when sampled;
      class_id, traj_id, t0 and version as ``episodic_sample`` returns them).
    admission: one of ``ADMISSIONS``.
    max_adds: static bound on the valid entries considered per call (the first ones in batch
      order); None considers all B.

  Returns:
    The new state. Deterministic: entries are processed in batch order.

  Raises:
    ValueError: at trace time, when a field is missing or has a shape unlike the stored states'
      (the message names the field, the expected and the given shape).
  """
  batch = _check_trajectories(state, trajs)
  considered = batch if max_adds is None else min(int(max_adds), batch)
  slots = _Slots(occupied=state.occupied, version=state.version, length=state.length, ret=state.ret)
  order, count, entries, rows = _candidates(state, slots, trajs, considered, admission)
  slots, dest = _admit(slots, rows, entries, count, admission)
  return state.replace(
    **_store(state, rows, trajs["states"], order, dest),
    length=slots.length,
    ret=slots.ret,
    version=slots.version,
    occupied=slots.occupied,
  )


def episodic_probabilities(state: EpisodicState, eps: float = 1e-8) -> tuple[jax.Array, jax.Array]:
  """The Eq. 1 distributions: over classes by their best returns (d over classes) [M], and over
  the slots of each class by their returns (d within the class) [M, 1+S]; 0 for empty ones."""
  p_class = _eq1(_class_best(state), state.occupied[:, 0], eps)
  p_traj = _eq1(state.ret, state.occupied, eps, axis=1)
  return p_class, p_traj


def episodic_sample(state: EpisodicState, key: jax.Array, n: int, eps: float = 1e-8) -> tuple[PyTree, jax.Array, dict]:
  """Draw ``n`` start states: a class by Eq. 1, a slot in it by Eq. 1, then a step uniformly.

  Args:
    state: the buffer (meaningless output before ``episodic_can_sample``).
    key: a PRNG key.
    n: the number of draws (static).
    eps: Eq. 1's epsilon.

  Returns:
    (items, t, info). items: leaves [n, ...]. t: [n] int32, the episodic step, uniform in
    [0, length). info, each [n]: class_id, traj_id and version (feed back with t0 = t to
    ``episodic_add_trajectories``), h = T - t (the sub episode's horizon), prefix_return (reward
    over [0, t)), return (the slot's G), p_class, p_traj and prob = p_class * p_traj / length (the
    probability of that exact state).
  """
  num_main, max_len = state.length.shape[0], state.rewards.shape[-1]
  key_class, key_slot, key_step = jax.random.split(key, 3)
  p_class, p_traj = episodic_probabilities(state, eps)
  class_id = _draw(key_class, jnp.broadcast_to(p_class, (n, num_main)))
  slot = _draw(key_slot, p_traj[class_id])
  length = jnp.maximum(state.length[class_id, slot], 1)
  u = jax.random.uniform(key_step, (n,), jnp.float32)
  t = jnp.minimum((u * length).astype(jnp.int32), length - 1)
  items = jax.tree.map(lambda x: x[class_id, slot, t], state.states)
  p_class, p_traj = p_class[class_id], p_traj[class_id, slot]
  info = {
    "class_id": class_id,
    "traj_id": slot,
    "version": state.version[class_id, slot],
    "h": max_len - t,
    "prefix_return": state.prefix[class_id, slot, t],
    "return": state.ret[class_id, slot],
    "p_class": p_class,
    "p_traj": p_traj,
    "prob": p_class * p_traj / length.astype(jnp.float32),
  }
  return items, t, info


def episodic_size(state: EpisodicState) -> jax.Array:
  """The number of stored trajectories (int32)."""
  return jnp.sum(state.occupied.astype(jnp.int32))


def episodic_can_sample(state: EpisodicState) -> jax.Array:
  """Whether at least one trajectory is stored (bool)."""
  return jnp.any(state.occupied)


def episodic(
  num_main: int,
  num_sub: int,
  max_len: int,
  eps: float = 1e-8,
  admission: str = "beats_lowest",
  max_adds: Optional[int] = None,
) -> EpisodicBuffer:
  """A hierarchical, return-selected buffer of whole trajectories (paper 4.3.2).

  ``num_main`` classes, each one main trajectory (run from an original start) plus up to
  ``num_sub`` sub trajectories branched from states of that class; ``max_len`` = the time limit T.
  Validates the options and binds them to the module's pure functions:

  - ``init(example_item) -> state``: ``episodic_init``.
  - ``add_trajectories(state, trajs) -> state``: ``episodic_add_trajectories`` (its docstring lists
    the fields of ``trajs``), with ``admission`` and ``max_adds``.
  - ``sample(state, key, n) -> (items, t, info)``: ``episodic_sample`` with ``eps``.
  - ``size(state)``: stored trajectories; ``can_sample(state)``: size >= 1.
  - ``probabilities(state) -> (p_class [M], p_traj [M, 1+S])``: ``episodic_probabilities``.
  """
  num_main, num_sub, max_len = int(num_main), int(num_sub), int(max_len)
  validate_episodic_args(num_main, num_sub, max_len, eps, admission)
  return EpisodicBuffer(
    init=functools.partial(episodic_init, num_main=num_main, num_sub=num_sub, max_len=max_len),
    add_trajectories=functools.partial(episodic_add_trajectories, admission=admission, max_adds=max_adds),
    sample=functools.partial(episodic_sample, eps=eps),
    size=episodic_size,
    can_sample=episodic_can_sample,
    probabilities=functools.partial(episodic_probabilities, eps=eps),
  )
