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


def _class_best(state: EpisodicState) -> jax.Array:
  """The best stored return of each class [M] (-inf for an empty class): its Eq. 1 priority."""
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


def _stored_row(state: EpisodicState, entry: dict) -> tuple[dict, jax.Array]:
  """The row one finished trajectory would be stored as, augmented with its parent's prefix.

  Args:
    state: the buffer.
    entry: one entry of ``trajs`` (no batch axis): states leaves [T, ...], rewards [T], and int32
      or bool scalars length, valid, class_id, traj_id, t0, version.

  Returns:
    (row, storable). row: states (leaves [T, ...]; positions [0, t0) the parent's, then the
    entry's own), rewards [T] float32 (0 past the length), prefix [T] float32, length int32
    (t0 + own length, clipped to T) and ret float32 (sum of rewards). storable: bool, the entry is
    valid and non-empty and, for a sub trajectory, its parent slot is occupied at the version it
    was sampled at with t0 inside its length.
  """
  num_main, slots = state.length.shape
  max_len = state.rewards.shape[-1]
  is_sub = entry["class_id"] >= 0
  parent = (jnp.clip(entry["class_id"], 0, num_main - 1), jnp.clip(entry["traj_id"], 0, slots - 1))
  t0 = jnp.where(is_sub, entry["t0"], 0)
  parent_ok = (
    (entry["class_id"] < num_main)
    & (entry["traj_id"] >= 0)
    & (entry["traj_id"] < slots)
    & state.occupied[parent]
    & (state.version[parent] == entry["version"])
    & (t0 >= 0)
    & (t0 < state.length[parent])
  )
  t0 = jnp.clip(t0, 0, max_len - 1)
  length = t0 + jnp.clip(entry["length"], 0, max_len - t0)
  storable = entry["valid"] & (length >= 1) & (~is_sub | parent_ok)

  position = jnp.arange(max_len)
  from_parent = position < t0
  own_position = jnp.clip(position - t0, 0, max_len - 1)

  def splice(stored, own):
    select = from_parent.reshape((max_len,) + (1,) * (own.ndim - 1))
    return jnp.where(select, stored[parent], own[own_position].astype(stored.dtype))

  rewards = jnp.where(from_parent, state.rewards[parent], entry["rewards"][own_position])
  rewards = jnp.where(position < length, rewards, 0.0).astype(jnp.float32)
  row = {
    "states": jax.tree.map(splice, state.states, entry["states"]),
    "rewards": rewards,
    "prefix": jnp.cumsum(rewards) - rewards,
    "length": length,
    "ret": jnp.sum(rewards),
  }
  return row, storable


def _destination(
  state: EpisodicState, entry_class: jax.Array, new_return: jax.Array, admission: str
) -> tuple[jax.Array, jax.Array, jax.Array]:
  """Where a trajectory of ``new_return`` goes, and whether ``admission`` lets it in.

  ``entry_class`` is the entry's class_id: -1 for a main, which goes to the first free class,
  else to the class of the lowest best return; a sub goes to the first free sub slot of its
  class, else to its lowest-return sub slot. Replacing needs ``_beats``. Returns (class_id, slot,
  admitted): int32, int32 and bool scalars.
  """
  is_sub = entry_class >= 0
  parent_class = jnp.clip(entry_class, 0, state.length.shape[0] - 1)
  best = _class_best(state)
  free_classes = ~state.occupied[:, 0]
  lowest_class = jnp.argmin(jnp.where(free_classes, jnp.inf, best))
  main_class = jnp.where(jnp.any(free_classes), jnp.argmax(free_classes), lowest_class)
  main_admitted = jnp.any(free_classes) | _beats(admission, new_return, best[lowest_class])
  if state.length.shape[1] > 1:
    sub_returns = state.ret[parent_class, 1:]
    free_subs = ~state.occupied[parent_class, 1:]
    lowest_sub = jnp.argmin(jnp.where(free_subs, jnp.inf, sub_returns))
    sub_slot = 1 + jnp.where(jnp.any(free_subs), jnp.argmax(free_subs), lowest_sub)
    sub_admitted = jnp.any(free_subs) | _beats(admission, new_return, state.ret[parent_class, 1 + lowest_sub])
  else:
    sub_slot, sub_admitted = jnp.int32(0), jnp.bool_(False)
  class_id = jnp.where(is_sub, parent_class, main_class)
  slot = jnp.where(is_sub, sub_slot, 0)
  return class_id, slot, jnp.where(is_sub, sub_admitted, main_admitted)


def _write(
  state: EpisodicState, class_id: jax.Array, slot: jax.Array, admitted: jax.Array, new_class: jax.Array, row: dict
) -> EpisodicState:
  """Store ``row`` at (class_id, slot) where ``admitted``; a ``new_class`` (an admitted main) first
  clears the class's sub slots. Every slot written or cleared gets a new version."""

  def put(stored, new):
    return stored.at[class_id, slot].set(jnp.where(admitted, new, stored[class_id, slot]))

  cleared = (jnp.arange(state.length.shape[1]) > 0) & new_class
  occupied = state.occupied.at[class_id].set(state.occupied[class_id] & ~cleared)
  version = state.version.at[class_id].add(cleared.astype(jnp.int32))
  return state.replace(
    states=jax.tree.map(put, state.states, row["states"]),
    rewards=put(state.rewards, row["rewards"]),
    prefix=put(state.prefix, row["prefix"]),
    length=put(state.length, row["length"]),
    ret=put(state.ret, row["ret"]),
    version=version.at[class_id, slot].add(admitted.astype(jnp.int32)),
    occupied=occupied.at[class_id, slot].set(occupied[class_id, slot] | admitted),
  )


def _add_one(state: EpisodicState, entry: dict, admission: str) -> tuple[EpisodicState, None]:
  """Admit one finished trajectory (a ``lax.scan`` body over the batch)."""
  row, storable = _stored_row(state, entry)
  class_id, slot, admitted = _destination(state, entry["class_id"], row["ret"], admission)
  admitted = storable & admitted
  return _write(state, class_id, slot, admitted, admitted & (entry["class_id"] < 0), row), None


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
    The new state. Deterministic: entries are processed in order by a ``lax.scan``.

  Raises:
    ValueError: at trace time, when a field is missing or has a shape unlike the stored states'
      (the message names the field, the expected and the given shape).
  """
  batch = _check_trajectories(state, trajs)
  considered = batch if max_adds is None else min(int(max_adds), batch)
  valid = jnp.asarray(trajs["valid"], bool)
  order = jnp.argsort(~valid, stable=True)[:considered]  # valid entries first, in batch order
  entries = {f: jax.tree.map(lambda x: jnp.asarray(x)[order], trajs[f]) for f in TRAJECTORY_FIELDS}
  for f in _INT_FIELDS:
    entries[f] = entries[f].astype(jnp.int32)
  entries["valid"] = entries["valid"].astype(bool)
  state, _ = jax.lax.scan(functools.partial(_add_one, admission=admission), state, entries)
  return state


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
