"""Starting-state buffers (paper 4.3): a flat FIFO buffer and an episodic, return-selected buffer.

Both are factories returning a NamedTuple of pure functions over an explicit state pytree
(optax / flashbax style). Sizes and options are static (closed over by the factory, validated once);
the state holds only arrays. Items are arbitrary pytrees (e.g. simulator snapshots), stored with
extra leading axes. Every function is fixed-shape and safe under ``jax.jit`` and ``jax.vmap``
(vmap the state and the key to run one buffer per seed).
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple, Optional

import chex
import jax
import jax.numpy as jnp

from mjx_starts import sum_tree

__all__ = ["FlatState", "FlatBuffer", "flat", "EpisodicState", "EpisodicBuffer", "episodic"]

PyTree = Any


def _stack_like(example: PyTree, shape: tuple) -> PyTree:
  """Zeros with ``shape`` prepended to every leaf of ``example``."""
  return jax.tree.map(lambda x: jnp.zeros(shape + jnp.shape(x), jnp.asarray(x).dtype), example)


def _check_like(where: str, name: str, given: PyTree, stored: PyTree, skip: int, lead: tuple) -> None:
  """Raise ``ValueError`` unless ``given`` has the structure of ``stored`` and each leaf the shape
  ``lead`` + the stored leaf's shape past its first ``skip`` (storage) axes. Runs at trace time."""
  given_paths, given_def = jax.tree_util.tree_flatten_with_path(given)
  stored_paths, stored_def = jax.tree_util.tree_flatten_with_path(stored)
  if given_def != stored_def:
    raise ValueError(f"{where}: {name} has the structure {given_def}; expected {stored_def} "
                     "(that of the example item given to init)")
  for (path, x), (_, ref) in zip(given_paths, stored_paths):
    expected = tuple(lead) + tuple(jnp.shape(ref)[skip:])
    if tuple(jnp.shape(x)) != expected:
      raise ValueError(f"{where}: {name}{jax.tree_util.keystr(path)} has shape {tuple(jnp.shape(x))}; "
                       f"expected {expected}")


def _leading(where: str, name: str, tree: PyTree) -> int:
  """The leading (batch) size of the first leaf of ``tree``; a ``ValueError`` if it has none."""
  leaves = jax.tree.leaves(tree)
  if not leaves or jnp.ndim(leaves[0]) < 1:
    raise ValueError(f"{where}: {name} needs a leading batch axis")
  return int(jnp.shape(leaves[0])[0])


# --------------------------------------------------------------------------------------------
# Flat buffer (paper 4.3.1)
# --------------------------------------------------------------------------------------------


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
  """The pure functions of a flat buffer (see ``flat``)."""

  init: Callable[[PyTree], FlatState]
  add: Callable[..., FlatState]
  sample: Callable[[FlatState, jax.Array, int], tuple]
  update_priorities: Callable[..., FlatState]
  size: Callable[[FlatState], jax.Array]
  can_sample: Callable[[FlatState], jax.Array]
  priority: Callable[[jax.Array], jax.Array]
  current: Callable[[FlatState, jax.Array, jax.Array], jax.Array]


def flat(capacity: int = 20_000, prioritized: bool = False, alpha: float = 0.4,
         eps: float = 1e-6) -> FlatBuffer:
  """A FIFO buffer of the ``capacity`` most recently added items (paper 4.3.1).

  Sampling is uniform over filled slots, or (``prioritized``) proportional to the stored
  priority ``p = (|delta| + eps) ** alpha`` of Schaul et al.'s proportional scheme (paper 4.3.1;
  alpha 0.4, eps 1e-6 as the paper's Figure 4; no importance weights, since biased starts do not bias the
  MDP's transitions).

  - ``init(example_item) -> state``: ``example_item`` has no batch axis.
  - ``add(state, items, priorities=None) -> state``: ``items`` leaves [B, ...] overwrite the
    oldest slots in batch order. Items must have the example item's structure and, after B, its
    leaf shapes (a ``ValueError`` at trace time names the field and both shapes). ``priorities`` are raw TD errors ``delta`` [B] (stored as
    ``p``); None stores the maximum priority seen so far (1.0 in a fresh buffer). B may exceed
    ``capacity``: then only the last ``capacity`` items survive, exactly as if added one by one.
    A uniform buffer ignores ``priorities``.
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
  - ``priority(delta)``: ``(|delta| + eps) ** alpha``, the stored value.
  - ``current(state, idx, sampled_at) -> bool [K]``: whether slot ``idx`` still holds the item it
    held when the buffer had ``sampled_at`` writes (exact while fewer than 2**31 items were
    added in between).
  """
  capacity = int(capacity)
  if capacity < 1:
    raise ValueError(f"flat buffer capacity must be >= 1, got {capacity}")
  if not alpha >= 0:
    raise ValueError(f"alpha must be >= 0, got {alpha}")
  if not eps > 0:
    raise ValueError(f"eps must be > 0 (a zero priority could never be sampled), got {eps}")

  def priority(delta):
    return (jnp.abs(jnp.asarray(delta, jnp.float32)) + jnp.float32(eps)) ** jnp.float32(alpha)

  def init(example_item):
    return FlatState(
        items=_stack_like(example_item, (capacity,)),
        pos=jnp.zeros((), jnp.int32),
        count=jnp.zeros((), jnp.int32),
        writes=jnp.zeros((), jnp.int32),
        max_priority=jnp.ones((), jnp.float32),
        tree=sum_tree.init(capacity) if prioritized else None,
    )

  def add(state, items, priorities=None):
    b = _leading("flat.add", "items", items)
    _check_like("flat.add", "items", items, state.items, 1, (b,))
    if priorities is not None and tuple(jnp.shape(priorities)) != (b,):
      raise ValueError(f"flat.add: priorities has shape {tuple(jnp.shape(priorities))}; expected ({b},)")
    skip = max(b - capacity, 0)  # static: items overwritten within this very batch
    if skip:
      items = jax.tree.map(lambda x: x[skip:], items)
      if priorities is not None:
        priorities = jnp.asarray(priorities)[skip:]
    k = b - skip
    slots = (state.pos + skip + jnp.arange(k, dtype=jnp.int32)) % capacity
    new_items = jax.tree.map(
        lambda buf, x: buf.at[slots].set(x.astype(buf.dtype), unique_indices=True),
        state.items, items)
    state = state.replace(
        items=new_items,
        pos=(state.pos + b) % capacity,
        count=jnp.minimum(state.count + b, capacity),
        writes=state.writes + jnp.int32(b),
    )
    if not prioritized:
      return state
    if priorities is None:
      p = jnp.broadcast_to(state.max_priority, (k,))
    else:
      p = priority(jnp.reshape(priorities, (k,)))
    return state.replace(
        tree=sum_tree.set(state.tree, slots, p),
        max_priority=jnp.maximum(state.max_priority, jnp.max(p)),
    )

  def sample(state, key, n):
    if prioritized:
      k_draw, k_perm = jax.random.split(key)
      idx = jax.random.permutation(k_perm, sum_tree.sample(state.tree, k_draw, n))
      probs = sum_tree.get(state.tree, idx) / sum_tree.total(state.tree)
    else:
      size = jnp.maximum(state.count, 1)
      idx = jax.random.randint(key, (n,), 0, size, jnp.int32)
      probs = jnp.broadcast_to(1.0 / size.astype(jnp.float32), (n,))
    items = jax.tree.map(lambda buf: buf[idx], state.items)
    return items, idx, probs

  def update_priorities(state, idx, td_errors, sampled_at=None):
    shape = tuple(jnp.shape(idx))
    for name, x in (("td_errors", td_errors), ("sampled_at", sampled_at)):
      if x is not None and tuple(jnp.shape(x)) != shape:
        raise ValueError(f"flat.update_priorities: {name} has shape {tuple(jnp.shape(x))}; "
                         f"expected {shape} (that of idx)")
    if not prioritized:
      return state
    idx = jnp.asarray(idx, jnp.int32).reshape(-1)
    keep = (idx >= 0) & (idx < state.count)
    if sampled_at is not None:
      keep &= current(state, idx, jnp.reshape(sampled_at, idx.shape))
    idx = jnp.where(keep, idx, -1)
    tree = sum_tree.set(state.tree, idx, priority(jnp.reshape(td_errors, idx.shape)))
    # What was stored: a duplicate overwritten within the call was never a priority.
    seen = jnp.max(jnp.where(idx >= 0, sum_tree.get(tree, idx), 0.0), initial=0.0)
    return state.replace(tree=tree, max_priority=jnp.maximum(state.max_priority, seen))

  def current(state, idx, sampled_at):
    idx = jnp.asarray(idx, jnp.int32)
    since = state.writes - jnp.asarray(sampled_at, jnp.int32)  # wrapping int32: exact below 2**31
    pos_then = (state.pos - since % capacity) % capacity
    # The j-th write after sampling (0-based) went to slot (pos_then + j) mod capacity.
    return (since >= 0) & (since <= (idx - pos_then) % capacity)

  def size(state):
    return state.count

  def can_sample(state):
    return state.count > 0

  return FlatBuffer(init=init, add=add, sample=sample, update_priorities=update_priorities,
                    size=size, can_sample=can_sample, priority=priority, current=current)


# --------------------------------------------------------------------------------------------
# Episodic buffer (paper 4.3.2)
# --------------------------------------------------------------------------------------------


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
  """The pure functions of an episodic buffer (see ``episodic``)."""

  init: Callable[[PyTree], EpisodicState]
  add_trajectories: Callable[[EpisodicState, dict], EpisodicState]
  sample: Callable[[EpisodicState, jax.Array, int], tuple]
  size: Callable[[EpisodicState], jax.Array]
  can_sample: Callable[[EpisodicState], jax.Array]
  probabilities: Callable[[EpisodicState], tuple]


ADMISSIONS = ("beats_lowest", "beats_or_ties_lowest", "free_only")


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


def episodic(num_main: int, num_sub: int, max_len: int, eps: float = 1e-8,
             admission: str = "beats_lowest", max_adds: Optional[int] = None) -> EpisodicBuffer:
  """A hierarchical, return-selected buffer of whole trajectories (paper 4.3.2).

  ``num_main`` classes, each one main trajectory (run from an original start) plus up to
  ``num_sub`` sub trajectories branched from states of that class; ``max_len`` = the time limit T.

  ``add_trajectories(state, trajs)``: ``trajs`` is a dict batched on a leading axis B (shapes are
    checked at trace time: a ``ValueError`` names the field, the expected and the given shape):
    states [B, T, ...] the finished episode's own states from its first one; rewards [B, T];
    length [B] int32; valid [B] bool (others are ignored); class_id [B] int32 (-1: a main
    trajectory from an original start, else the class its start was sampled from); traj_id [B]
    (slot of the parent within that class); t0 [B] (episodic step of the start in the parent);
    version [B] (parent slot's version when sampled; all from ``sample``'s info).
    A sub trajectory is stored augmented (paper 4.3.2): positions [0, t0) are the parent's states
    and rewards, [t0, t0 + length) its own; its length is t0 + length (clipped to T) and its
    return the parent's reward over [0, t0) plus its own. It is rejected when the parent slot's
    version changed since sampling (parent replaced or its class cleared), when the parent is
    empty, or when t0 is outside the parent's [0, length). Entries of total length 0 are ignored.
    Admission (``admission``): a main goes to the first free class, a sub to the first free sub
    slot of its class; when none is free, ``"beats_lowest"`` (default) replaces the lowest-return
    one there if the new return is strictly greater (ties keep the old one),
    ``"beats_or_ties_lowest"`` also replaces on ties, ``"free_only"`` never replaces. At the main
    level a class counts by its best return (its Eq. 1 priority), so a class whose subs improved
    on its main is kept. Writing a main clears its class's subs (a new class). Lowest-index wins
    ties in "first free" and "lowest". Entries are processed one by one in batch order
    (``lax.scan``), so results are deterministic; at most ``max_adds`` (static; default None = B,
    all of them) valid entries per call are considered, the first ones in batch order.

  ``sample(state, key, n) -> (items, t, info)``: a class by Eq. 1 over class best returns (d over
    classes), a slot within it by Eq. 1 over its stored returns (d within the class), then a
    position t uniform in [0, length). items: leaves [n, ...]; t [n] int32; info: class_id,
    traj_id, version (feed back with t0 = t to ``add_trajectories``), h = T - t (the sub
    episode's horizon), prefix_return (reward over [0, t)), return (the slot's G), p_class,
    p_traj and prob = p_class * p_traj / length (probability of that exact state). Meaningless
    before ``can_sample``.
  ``size(state)``: stored trajectories; ``can_sample``: size >= 1.
  ``probabilities(state) -> (p_class [M], p_traj [M, 1+S])``: the Eq. 1 distributions.
  """
  m, s_sub, T = int(num_main), int(num_sub), int(max_len)
  if m < 1 or s_sub < 0 or T < 1:
    raise ValueError(f"need num_main >= 1, num_sub >= 0, max_len >= 1; got {m}, {s_sub}, {T}")
  if admission not in ADMISSIONS:
    raise ValueError(f"admission must be one of {ADMISSIONS}, got {admission!r}")
  if not eps > 0:
    raise ValueError(f"eps must be > 0, got {eps}")
  slots = 1 + s_sub

  def beats(new, low):
    if admission == "beats_lowest":
      return new > low
    if admission == "beats_or_ties_lowest":
      return new >= low
    return jnp.zeros_like(new > low)

  def init(example_item):
    z = jnp.zeros((m, slots, T), jnp.float32)
    return EpisodicState(
        states=_stack_like(example_item, (m, slots, T)),
        rewards=z, prefix=z,
        length=jnp.zeros((m, slots), jnp.int32),
        ret=jnp.zeros((m, slots), jnp.float32),
        version=jnp.zeros((m, slots), jnp.int32),
        occupied=jnp.zeros((m, slots), bool),
    )

  def class_best(st):
    return jnp.max(jnp.where(st.occupied, st.ret, -jnp.inf), axis=1)

  def add_one(st, e):
    is_sub = e["class_id"] >= 0
    pc = jnp.clip(e["class_id"], 0, m - 1)
    ps = jnp.clip(e["traj_id"], 0, slots - 1)
    t0 = jnp.where(is_sub, e["t0"], 0)
    parent_ok = ((e["class_id"] < m) & (e["traj_id"] >= 0) & (e["traj_id"] < slots)
                 & st.occupied[pc, ps] & (st.version[pc, ps] == e["version"])
                 & (t0 >= 0) & (t0 < st.length[pc, ps]))
    t0 = jnp.clip(t0, 0, T - 1)
    own = jnp.clip(e["length"], 0, T - t0)
    length = t0 + own
    ok = e["valid"] & (length >= 1) & (~is_sub | parent_ok)

    pos = jnp.arange(T)
    from_parent = pos < t0
    own_pos = jnp.clip(pos - t0, 0, T - 1)

    def assemble(parent, mine):
      sel = from_parent.reshape((T,) + (1,) * (mine.ndim - 1))
      return jnp.where(sel, parent[pc, ps], mine[own_pos].astype(parent.dtype))

    row_states = jax.tree.map(assemble, st.states, e["states"])
    row_rew = jnp.where(from_parent, st.rewards[pc, ps], e["rewards"][own_pos])
    row_rew = jnp.where(pos < length, row_rew, 0.0).astype(jnp.float32)
    row_prefix = jnp.cumsum(row_rew) - row_rew
    g = jnp.sum(row_rew)

    # Main level: the classes, each worth its best return.
    best = class_best(st)
    main_free = ~st.occupied[:, 0]
    low_c = jnp.argmin(jnp.where(main_free, jnp.inf, best))
    main_c = jnp.where(jnp.any(main_free), jnp.argmax(main_free), low_c)
    main_admit = jnp.any(main_free) | beats(g, best[low_c])
    # Sub level: the class's sub slots.
    if s_sub:
      sub_free = ~st.occupied[pc, 1:]
      low_s = jnp.argmin(jnp.where(sub_free, jnp.inf, st.ret[pc, 1:]))
      sub_s = 1 + jnp.where(jnp.any(sub_free), jnp.argmax(sub_free), low_s)
      sub_admit = jnp.any(sub_free) | beats(g, st.ret[pc, 1 + low_s])
    else:
      sub_s, sub_admit = jnp.int32(0), jnp.bool_(False)

    c = jnp.where(is_sub, pc, main_c)
    s = jnp.where(is_sub, sub_s, 0)
    admit = ok & jnp.where(is_sub, sub_admit, main_admit)

    def put(buf, row):
      return buf.at[c, s].set(jnp.where(admit, row, buf[c, s]))

    clear = admit & ~is_sub  # a new main starts a new class: drop the old class's subs
    sub_mask = (jnp.arange(slots) > 0) & clear
    occupied = st.occupied.at[c].set(st.occupied[c] & ~sub_mask)
    version = st.version.at[c].add(sub_mask.astype(jnp.int32))
    st = st.replace(
        states=jax.tree.map(put, st.states, row_states),
        rewards=put(st.rewards, row_rew),
        prefix=put(st.prefix, row_prefix),
        length=put(st.length, length),
        ret=put(st.ret, g),
        version=version.at[c, s].add(admit.astype(jnp.int32)),
        occupied=occupied.at[c, s].set(occupied[c, s] | admit),
    )
    return st, None

  def check(st, trajs):
    """Trace-time shape checks of ``trajs`` against the stored states; returns B."""
    where = "episodic.add_trajectories"
    fields = ("states", "rewards", "length", "valid", "class_id", "traj_id", "t0", "version")
    missing = [f for f in fields if f not in trajs]
    if missing:
      raise ValueError(f"{where}: trajs lacks {', '.join(missing)}; expected the fields {', '.join(fields)}")
    if jnp.ndim(trajs["valid"]) != 1:
      raise ValueError(f"{where}: trajs['valid'] has shape {tuple(jnp.shape(trajs['valid']))}; expected (B,)")
    b = int(jnp.shape(trajs["valid"])[0])
    for f in ("length", "class_id", "traj_id", "t0", "version"):
      if tuple(jnp.shape(trajs[f])) != (b,):
        raise ValueError(f"{where}: trajs['{f}'] has shape {tuple(jnp.shape(trajs[f]))}; expected ({b},)")
    if tuple(jnp.shape(trajs["rewards"])) != (b, T):
      raise ValueError(f"{where}: trajs['rewards'] has shape {tuple(jnp.shape(trajs['rewards']))}; "
                       f"expected ({b}, {T}) (B, max_len)")
    _check_like(where, "trajs['states']", trajs["states"], st.states, 3, (b, T))
    return b

  def add_trajectories(st, trajs):
    b = check(st, trajs)
    k = b if max_adds is None else min(int(max_adds), b)
    valid = jnp.asarray(trajs["valid"], bool)
    order = jnp.argsort(~valid, stable=True)[:k]  # valid entries first, in batch order
    fields = ("states", "rewards", "length", "valid", "class_id", "traj_id", "t0", "version")
    xs = {f: jax.tree.map(lambda x: jnp.asarray(x)[order], trajs[f]) for f in fields}
    for f in ("length", "class_id", "traj_id", "t0", "version"):
      xs[f] = xs[f].astype(jnp.int32)
    xs["valid"] = xs["valid"].astype(bool)
    st, _ = jax.lax.scan(add_one, st, xs)
    return st

  def probabilities(st):
    p_class = _eq1(class_best(st), st.occupied[:, 0], eps)
    p_traj = _eq1(st.ret, st.occupied, eps, axis=1)
    return p_class, p_traj

  def sample(st, key, n):
    k_c, k_s, k_t = jax.random.split(key, 3)
    p_class, p_traj = probabilities(st)
    c = _draw(k_c, jnp.broadcast_to(p_class, (n, m)))
    s = _draw(k_s, p_traj[c])
    length = jnp.maximum(st.length[c, s], 1)
    u = jax.random.uniform(k_t, (n,), jnp.float32)
    t = jnp.minimum((u * length).astype(jnp.int32), length - 1)
    items = jax.tree.map(lambda x: x[c, s, t], st.states)
    pc, ps = p_class[c], p_traj[c, s]
    info = {
        "class_id": c, "traj_id": s, "version": st.version[c, s], "h": T - t,
        "prefix_return": st.prefix[c, s, t], "return": st.ret[c, s],
        "p_class": pc, "p_traj": ps, "prob": pc * ps / length.astype(jnp.float32),
    }
    return items, t, info

  def size(st):
    return jnp.sum(st.occupied.astype(jnp.int32))

  def can_sample(st):
    return jnp.any(st.occupied)

  return EpisodicBuffer(init=init, add_trajectories=add_trajectories, sample=sample,
                        size=size, can_sample=can_sample, probabilities=probabilities)
