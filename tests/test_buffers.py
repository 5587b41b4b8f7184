"""Tests of mjx_starts.buffers: the flat FIFO buffer (paper 4.3.1) and the episodic buffer (4.3.2)."""

import functools
import hashlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings, strategies as hst

from mjx_starts import buffers, episodic_buffer, sum_tree

FEW = settings(max_examples=10, deadline=None, derandomize=True)


def item(i):
  """A small snapshot-like pytree, batched over ``i`` [B]."""
  i = jnp.asarray(i)
  return {"qpos": jnp.stack([i, -i, 2 * i], -1).astype(jnp.float32), "t": i.astype(jnp.int32)}


EXAMPLE = {"qpos": jnp.zeros(3, jnp.float32), "t": jnp.int32(0)}


# ------------------------------------------------------------------------------------------
# Flat buffer
# ------------------------------------------------------------------------------------------


def jitted(buf):
  return (jax.jit(buf.add), jax.jit(buf.sample, static_argnums=2), jax.jit(buf.update_priorities))


@FEW
@given(hst.lists(hst.sampled_from([1, 3, 7, 12]), min_size=1, max_size=6), hst.booleans())
def test_fifo_overwrite_order(batch_sizes, prioritized):
  cap = 5
  buf = buffers.flat(cap, prioritized=prioritized)
  state, ref, n = buf.init(EXAMPLE), [], 0
  for b in batch_sizes:
    state = jax.jit(buf.add)(state, item(jnp.arange(n, n + b)))
    for k in range(n, n + b):  # one by one: slot k % cap holds item k
      ref.append(k)
    n += b
  expect = np.full(cap, 0)
  for k in ref:
    expect[k % cap] = k
  filled = min(n, cap)
  np.testing.assert_array_equal(np.asarray(state.items["t"])[:filled], expect[:filled])
  np.testing.assert_array_equal(np.asarray(state.items["qpos"])[:filled, 1], -expect[:filled])
  assert int(buf.size(state)) == filled and int(state.pos) == n % cap
  if prioritized:  # leaves past the user's capacity stay zero (cap 5 pads to 8)
    leaves = np.asarray(sum_tree.leaves(state.tree))
    assert np.all(leaves[cap:] == 0) and np.all(leaves[:filled] == 1.0)


@pytest.mark.parametrize("prioritized", [False, True])
def test_sample_never_returns_empty_slot(prioritized):
  buf = buffers.flat(10, prioritized=prioritized)
  add, sample, _ = jitted(buf)
  state = buf.init(EXAMPLE)
  assert not bool(buf.can_sample(state))
  state = add(state, item(jnp.arange(3) + 7), jnp.array([0.5, 2.0, 0.0]))
  assert bool(buf.can_sample(state))
  items, idx, probs = sample(state, jax.random.key(0), 3000)
  assert idx.shape == (3000,) and idx.dtype == jnp.int32
  assert set(np.unique(np.asarray(idx))) == {0, 1, 2}
  np.testing.assert_array_equal(np.asarray(items["t"]), np.asarray(idx) + 7)
  if not prioritized:
    np.testing.assert_array_equal(np.asarray(probs), np.full(3000, np.float32(1) / 3))


def test_prioritized_probs_exact():
  buf = buffers.flat(64, prioritized=True, alpha=0.4, eps=1e-6)
  add, sample, _ = jitted(buf)
  deltas = np.random.default_rng(0).normal(size=50).astype(np.float32)
  deltas[3] = 0.0
  state = add(buf.init(EXAMPLE), item(jnp.arange(50)), jnp.asarray(deltas))
  _, idx, probs = sample(state, jax.random.key(1), 256)
  p = (np.abs(deltas.astype(np.float64)) + 1e-6) ** 0.4
  np.testing.assert_allclose(np.asarray(probs), p[np.asarray(idx)] / p.sum(), rtol=2e-6)
  # Exactly the float32 numbers the draw used: stored priority over the tree's total.
  stored = buf.priority(jnp.asarray(deltas))
  np.testing.assert_array_equal(np.asarray(sum_tree.leaves(state.tree))[:50], np.asarray(stored))
  np.testing.assert_array_equal(np.asarray(probs), np.asarray(stored[idx] / sum_tree.total(state.tree)))
  # Randomly permuted, not sorted.
  assert not bool(jnp.all(jnp.diff(idx) >= 0))


def test_prioritized_frequencies_chi_square():
  buf = buffers.flat(8, prioritized=True, alpha=1.0, eps=1e-6)
  deltas = jnp.array([1.0, 0.0, 4.0, 2.0, 8.0])
  state = buf.add(buf.init(EXAMPLE), item(jnp.arange(5)), deltas)
  keys = jax.random.split(jax.random.key(7), 200)
  _, idx, _ = jax.jit(jax.vmap(lambda k: buf.sample(state, k, 32)))(keys)
  counts = np.bincount(np.asarray(idx).ravel(), minlength=8)
  assert counts[5:].sum() == 0
  p = np.asarray(buf.priority(deltas), np.float64)
  assert scipy.stats.chisquare(counts[:5], p / p.sum() * counts.sum()).pvalue > 1e-3


def test_default_priority_is_max_seen_and_updates():
  buf = buffers.flat(8, prioritized=True, alpha=0.5, eps=0.0 + 1e-6)
  add, _, update = jitted(buf)
  state = add(buf.init(EXAMPLE), item(jnp.arange(2)))  # no TD errors: priority 1.0
  np.testing.assert_array_equal(np.asarray(sum_tree.leaves(state.tree))[:2], [1.0, 1.0])
  state = add(state, item(jnp.arange(2, 4)), jnp.array([16.0, 0.0]))
  p16 = float(buf.priority(16.0))
  assert float(state.max_priority) == p16
  state = add(state, item(jnp.arange(4, 5)))
  assert float(sum_tree.get(state.tree, 4)) == p16
  # Duplicates: last wins; indices of empty slots (>= size) are ignored.
  state = update(state, jnp.array([0, 0, 7, 1]), jnp.array([100.0, 9.0, 50.0, 0.0]))
  leaves = np.asarray(sum_tree.leaves(state.tree))
  assert leaves[0] == float(buf.priority(9.0)) and leaves[7] == 0.0
  assert leaves[1] == float(buf.priority(0.0))
  assert float(state.max_priority) == p16  # the 100 at index 0 lost to the later 9
  state = update(state, jnp.array([2]), jnp.array([400.0]))
  assert float(state.max_priority) == float(buf.priority(400.0))


def test_uniform_buffer_ignores_priorities():
  buf = buffers.flat(4)
  state = buf.add(buf.init(EXAMPLE), item(jnp.arange(3)), jnp.array([1.0, 2.0, 3.0]))
  assert state.tree is None
  assert buf.update_priorities(state, jnp.array([0]), jnp.array([5.0])) is state


def test_flat_rejects_bad_config():
  with pytest.raises(ValueError):
    buffers.flat(0)
  with pytest.raises(ValueError):
    buffers.flat(4, prioritized=True, eps=0.0)


@pytest.mark.parametrize("prioritized", [False, True])
def test_flat_vmap_equals_separate(prioritized):
  buf = buffers.flat(6, prioritized=prioritized)
  keys = jax.random.split(jax.random.key(3), 4)
  data = jnp.arange(4 * 4).reshape(4, 4)
  deltas = jax.random.normal(jax.random.key(4), (4, 4))

  def run(d, td, key):
    s = buf.init(EXAMPLE)
    s = buf.add(s, item(d), td)
    s = buf.add(s, item(d + 100), None)
    items, idx, probs = buf.sample(s, key, 5)
    s = buf.update_priorities(s, idx, td[: 5 - 1].repeat(2)[:5])
    return s, items, idx, probs, buf.size(s), buf.can_sample(s)

  vout = jax.jit(jax.vmap(run))(data, deltas, keys)
  for i in range(4):
    one = jax.jit(run)(data[i], deltas[i], keys[i])
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(vout)):
      np.testing.assert_array_equal(np.asarray(b[i]), np.asarray(a))


# ------------------------------------------------------------------------------------------
# Episodic buffer
# ------------------------------------------------------------------------------------------

T = 6


PAD_B = 6  # batches are padded with invalid entries to one size: one compile per buffer config


def trajs(entries, pad=True):
  """Batch of finished episodes. Each entry: dict(base, rewards, length, class_id=-1, ...)."""
  if pad:
    entries = list(entries) + [dict(valid=False, base=-999)] * (PAD_B - len(entries))
  b = len(entries)
  states, rewards = np.zeros((b, T, 2), np.float32), np.zeros((b, T), np.float32)
  for k, e in enumerate(entries):
    states[k, :, 0] = e.get("base", 0) + np.arange(T)
    states[k, :, 1] = k
    r = np.asarray(e.get("rewards", [0.0]), np.float32)
    rewards[k, : len(r)] = r
  col = lambda name, default, dt: jnp.array([e.get(name, default) for e in entries], dt)
  return {
    "states": {"x": jnp.asarray(states)},
    "rewards": jnp.asarray(rewards),
    "length": col("length", T, jnp.int32),
    "valid": col("valid", True, bool),
    "class_id": col("class_id", -1, jnp.int32),
    "traj_id": col("traj_id", 0, jnp.int32),
    "t0": col("t0", 0, jnp.int32),
    "version": col("version", 0, jnp.int32),
  }


EPI_EXAMPLE = {"x": jnp.zeros(2, jnp.float32)}


@functools.lru_cache(maxsize=None)
def _epi(num_main, num_sub, kw):
  epi = buffers.episodic(num_main, num_sub, T, **dict(kw))
  return epi, jax.jit(epi.add_trajectories)


def make_epi(num_main=3, num_sub=2, **kw):
  epi, add = _epi(num_main, num_sub, tuple(sorted(kw.items())))
  return epi, epi.init(EPI_EXAMPLE), add


def main(ret, base=0, length=T, **kw):
  return dict(rewards=[ret] + [0.0] * (length - 1), base=base, length=length, **kw)


def test_main_admission_replaces_lowest_ties_do_not():
  epi, st, add = make_epi(num_main=2)
  st = add(st, trajs([main(3.0), main(5.0)]))
  np.testing.assert_array_equal(np.asarray(st.ret[:, 0]), [3.0, 5.0])
  st = add(st, trajs([main(3.0, base=10)]))  # tie with the lowest: kept out
  np.testing.assert_array_equal(np.asarray(st.ret[:, 0]), [3.0, 5.0])
  assert float(st.states["x"][0, 0, 0, 0]) == 0.0
  st = add(st, trajs([main(4.0, base=10)]))  # beats 3: replaces class 0
  np.testing.assert_array_equal(np.asarray(st.ret[:, 0]), [4.0, 5.0])
  assert float(st.states["x"][0, 0, 0, 0]) == 10.0
  st = add(st, trajs([main(-1.0), main(6.0), main(5.5)]))  # in order: -1 out, 6 -> c0, 5.5 -> c1
  np.testing.assert_array_equal(np.asarray(st.ret[:, 0]), [6.0, 5.5])
  np.testing.assert_array_equal(np.asarray(st.version[:, 0]), [3, 2])
  assert int(epi.size(st)) == 2


def test_admission_options():
  for admission, expect in [("beats_or_ties_lowest", [3.0, 5.0, 10.0]), ("free_only", [3.0, 5.0, 0.0])]:
    epi, st, add = make_epi(num_main=2, admission=admission)
    st = add(st, trajs([main(3.0), main(5.0), main(3.0, base=10), main(9.0, base=20)]))
    got = [float(st.ret[0, 0]), float(st.ret[1, 0]), float(st.states["x"][0, 0, 0, 0])]
    if admission == "beats_or_ties_lowest":
      # tie 3 replaces class 0 (base 10), then 9 replaces the lowest (3 again, class 0).
      expect = [9.0, 5.0, 20.0]
    assert got == expect, admission
  with pytest.raises(ValueError):
    buffers.episodic(2, 2, T, admission="always")


def test_sub_trajectory_augmented_and_stays_in_class():
  epi, st, add = make_epi()
  parent_rewards = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0]
  st = add(st, trajs([main(0.0), dict(rewards=parent_rewards, base=100)]))
  v = int(st.version[1, 0])
  # Branch from class 1's main at t0 = 2 with 3 own steps.
  sub = dict(rewards=[0.5, 0.25, 0.125], base=200, length=3, class_id=1, traj_id=0, t0=2, version=v)
  st = add(st, trajs([sub]))
  assert bool(st.occupied[1, 1]) and not bool(st.occupied[0, 1])
  assert int(st.length[1, 1]) == 5
  assert float(st.ret[1, 1]) == 1.0 + 2.0 + 0.5 + 0.25 + 0.125
  np.testing.assert_array_equal(np.asarray(st.states["x"][1, 1, :5, 0]), [100, 101, 200, 201, 202])
  np.testing.assert_array_equal(np.asarray(st.rewards[1, 1]), [1, 2, 0.5, 0.25, 0.125, 0])
  np.testing.assert_array_equal(np.asarray(st.prefix[1, 1]), [0, 1, 3, 3.5, 3.75, 3.875])
  # A sub of that sub (t0 = 4, inside the augmented part) keeps the chain: class 1 again.
  subsub = dict(rewards=[10.0], base=300, length=1, class_id=1, traj_id=1, t0=4, version=int(st.version[1, 1]))
  st = add(st, trajs([subsub]))
  assert bool(st.occupied[1, 2]) and int(st.length[1, 2]) == 5
  assert float(st.ret[1, 2]) == 3.75 + 10.0
  np.testing.assert_array_equal(np.asarray(st.states["x"][1, 2, :5, 0]), [100, 101, 200, 201, 300])


def test_sub_admission_lowest_and_ties():
  epi, st, add = make_epi(num_main=1, num_sub=2)
  st = add(st, trajs([main(1.0)]))
  v = int(st.version[0, 0])
  sub = lambda r, base: dict(
    rewards=[r], base=base, length=1, class_id=0, traj_id=0, t0=1, version=v
  )  # return = 1 (parent's step 0) + r
  st = add(st, trajs([sub(2.0, 10), sub(4.0, 20), sub(2.0, 30), sub(3.0, 40), sub(0.0, 50)]))
  # 3 and 5 fill the slots; 3 (tie) is out; 4 replaces 3 (slot 1); 1 is out.
  np.testing.assert_array_equal(np.asarray(st.ret[0]), [1.0, 4.0, 5.0])
  np.testing.assert_array_equal(np.asarray(st.states["x"][0, 1:, 1, 0]), [40.0, 20.0])
  np.testing.assert_array_equal(np.asarray(st.version[0]), [1, 3, 2])


def test_replacing_main_clears_subs_and_stale_parents_rejected():
  epi, st, add = make_epi(num_main=1, num_sub=2)
  st = add(st, trajs([main(1.0)]))
  v_main = int(st.version[0, 0])
  st = add(st, trajs([dict(rewards=[1.0], length=1, class_id=0, traj_id=0, t0=1, version=v_main)]))
  v_sub = int(st.version[0, 1])
  assert bool(st.occupied[0, 1])
  st = add(st, trajs([main(7.0, base=50)]))  # a new main replaces the class
  np.testing.assert_array_equal(np.asarray(st.occupied[0]), [True, False, False])
  assert int(epi.size(st)) == 1
  # Branches sampled before the replacement, from the old main or the old sub: rejected.
  stale = [
    dict(rewards=[100.0], length=1, class_id=0, traj_id=0, t0=1, version=v_main),
    dict(rewards=[100.0], length=1, class_id=0, traj_id=1, t0=1, version=v_sub),
  ]
  st2 = add(st, trajs(stale))
  assert int(epi.size(st2)) == 1
  for a, b in zip(jax.tree.leaves(st), jax.tree.leaves(st2)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  # The same branch with the current version is accepted.
  fresh = dict(rewards=[100.0], length=1, class_id=0, traj_id=0, t0=1, version=int(st.version[0, 0]))
  assert int(epi.size(add(st, trajs([fresh])))) == 2


def test_invalid_entries_and_bad_branches_ignored():
  epi, st, add = make_epi(num_main=2, num_sub=1)
  st = add(st, trajs([main(1.0, length=3)]))
  v = int(st.version[0, 0])
  bad = [
    main(9.0, valid=False),
    main(9.0, length=0),
    dict(rewards=[5.0], length=1, class_id=0, traj_id=0, t0=3, version=v),  # t0 >= len
    dict(rewards=[5.0], length=1, class_id=1, traj_id=0, t0=0, version=0),  # empty parent
    dict(rewards=[5.0], length=1, class_id=5, traj_id=0, t0=0, version=v),  # no such class
    dict(rewards=[5.0], length=1, class_id=0, traj_id=3, t0=0, version=v),
  ]  # no such slot
  st2 = add(st, trajs(bad))
  assert int(epi.size(st2)) == 1
  # A branch longer than the time limit is clipped to T.
  long = dict(rewards=[1.0] * T, length=T, class_id=0, traj_id=0, t0=2, version=v)
  st3 = add(st, trajs([long]))
  assert int(st3.length[0, 1]) == T and float(st3.ret[0, 1]) == 1.0 + 4.0


def test_max_adds_bound():
  epi, st, add = make_epi(4, 0, max_adds=2)
  st = add(st, trajs([main(1.0, valid=False), main(2.0), main(3.0), main(4.0)]))
  np.testing.assert_array_equal(np.asarray(st.ret[:, 0]), [2.0, 3.0, 0.0, 0.0])
  np.testing.assert_array_equal(np.asarray(st.occupied[:, 0]), [True, True, False, False])


def _reference_add(state, trajs, admission, max_adds):
  """The episodic buffer's admission as first written: a `lax.scan` over every entry, each storing its
  whole row at once. `episodic_add_trajectories` must equal it bit for bit."""
  num_main, slots = state.length.shape
  max_len = state.rewards.shape[-1]

  def stored_row(state, entry):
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
    from_parent, own_position = position < t0, jnp.clip(position - t0, 0, max_len - 1)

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

  def add_one(state, entry):
    row, storable = stored_row(state, entry)
    slot_state = episodic_buffer._Slots(state.occupied, state.version, state.length, state.ret)
    is_sub = entry["class_id"] >= 0
    parent_class = jnp.clip(entry["class_id"], 0, num_main - 1)
    class_id, slot, admitted = episodic_buffer._destination(slot_state, is_sub, parent_class, row["ret"], admission)
    admitted = storable & admitted
    new_class = admitted & (entry["class_id"] < 0)

    def put(stored, new):
      return stored.at[class_id, slot].set(jnp.where(admitted, new, stored[class_id, slot]))

    cleared = (jnp.arange(slots) > 0) & new_class
    occupied = state.occupied.at[class_id].set(state.occupied[class_id] & ~cleared)
    version = state.version.at[class_id].add(cleared.astype(jnp.int32))
    state = state.replace(
      states=jax.tree.map(put, state.states, row["states"]),
      rewards=put(state.rewards, row["rewards"]),
      prefix=put(state.prefix, row["prefix"]),
      length=put(state.length, row["length"]),
      ret=put(state.ret, row["ret"]),
      version=version.at[class_id, slot].add(admitted.astype(jnp.int32)),
      occupied=occupied.at[class_id, slot].set(occupied[class_id, slot] | admitted),
    )
    return state, None

  batch = trajs["valid"].shape[0]
  considered = batch if max_adds is None else min(max_adds, batch)
  order = jnp.argsort(~trajs["valid"], stable=True)[:considered]
  entries = {f: jax.tree.map(lambda x: x[order], trajs[f]) for f in trajs}
  return jax.lax.scan(add_one, state, entries)[0]


@functools.lru_cache(maxsize=None)
def _both_adds(admission, max_adds, rows_per_pass):
  epi = buffers.episodic(3, 2, T, admission=admission, max_adds=max_adds)
  ref = jax.jit(functools.partial(_reference_add, admission=admission, max_adds=max_adds))

  def add(state, trajs):  # traced with its own rows per pass (read at trace time)
    saved, episodic_buffer.ROWS_PER_PASS = episodic_buffer.ROWS_PER_PASS, rows_per_pass
    try:
      return epi.add_trajectories(state, trajs)
    finally:
      episodic_buffer.ROWS_PER_PASS = saved

  return epi, jax.jit(add), ref, jax.jit(epi.sample, static_argnums=2), jax.jit(jax.vmap(add))


@FEW
@given(
  seed=hst.integers(0, 2**31 - 1),
  admission=hst.sampled_from(buffers.ADMISSIONS),
  max_adds=hst.sampled_from([None, 3]),
  rows_per_pass=hst.sampled_from([1, 3, 8]),
)
def test_episodic_add_equals_one_by_one_writes(seed, admission, max_adds, rows_per_pass):
  """Property: admitting a batch (decisions over the bookkeeping, then the rows copied in passes) equals
  writing its entries one by one, bit for bit, over rounds of mains and branches from the last round's
  samples (fresh, stale, out of range), with general float rewards and many entries per slot."""
  epi, add, ref, sample, vadd = _both_adds(admission, max_adds, rows_per_pass)
  rng = np.random.RandomState(seed)
  st = epi.init({"x": jnp.zeros(2, jnp.float32), "n": jnp.zeros((), jnp.int32)})
  info = t = None
  for round_ in range(5):
    b = 8
    batch = {
      "states": {
        "x": jnp.asarray(rng.normal(size=(b, T, 2)).astype(np.float32)),
        "n": jnp.asarray(rng.randint(0, 100, size=(b, T)), jnp.int32),
      },
      "rewards": jnp.asarray(rng.normal(size=(b, T)).astype(np.float32)),
      "length": jnp.asarray(rng.randint(0, T + 2, size=b), jnp.int32),
      "valid": jnp.asarray(rng.rand(b) < 0.7),
      "class_id": jnp.full(b, -1, jnp.int32),
      "traj_id": jnp.zeros(b, jnp.int32),
      "t0": jnp.zeros(b, jnp.int32),
      "version": jnp.zeros(b, jnp.int32),
    }
    if info is not None:
      sub = jnp.asarray(rng.rand(b) < 0.6)
      stale = jnp.asarray(rng.randint(0, 4, size=b) == 0).astype(jnp.int32)
      batch["class_id"] = jnp.where(sub, info["class_id"], -1)
      batch["traj_id"] = jnp.where(sub, info["traj_id"], 0)
      batch["t0"] = jnp.where(sub, t + jnp.asarray(rng.randint(-1, 2, size=b), jnp.int32), 0)
      batch["version"] = jnp.where(sub, info["version"] - stale, 0)
    got, want = add(st, batch), ref(st, batch)
    for (path, a), b_ in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(want)):
      np.testing.assert_array_equal(
        np.asarray(a), np.asarray(b_), err_msg=f"round {round_}: {jax.tree_util.keystr(path)}"
      )
    # vmapped beside a batch that stores nothing: the loops run as long as the longer one needs
    none = dict(batch, valid=jnp.zeros_like(batch["valid"]))
    pair = vadd(jax.tree.map(lambda x: jnp.stack([x, x]), st), jax.tree.map(lambda *x: jnp.stack(x), batch, none))
    for a, b_, c in zip(jax.tree.leaves(pair), jax.tree.leaves(got), jax.tree.leaves(st)):
      np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b_))
      np.testing.assert_array_equal(np.asarray(a[1]), np.asarray(c))
    st = got
    _, t, info = sample(st, jax.random.key(seed % 1000 + round_), 8)


def test_episodic_add_under_nested_vmap_equals_each_alone_and_selects_over_no_store():
  """Under vmap, nested too, the passes after the first write the store in place: each member of a 2 x 2
  batch equals its own add bit for bit while the members write 0, 1 or 3 rows (one row per pass, so 0 to 2
  more passes), and the compiled program has no select over a store-sized array (a batched while loop over
  the store would copy it and select over it every pass, the whole store per env step)."""
  epi, add, _, _, _ = _both_adds("beats_lowest", None, 1)
  rng = np.random.RandomState(7)
  st = epi.init({"x": jnp.zeros(2, jnp.float32), "n": jnp.zeros((), jnp.int32)})

  def batch(stored):
    b = 8
    return {
      "states": {
        "x": jnp.asarray(rng.normal(size=(b, T, 2)).astype(np.float32)),
        "n": jnp.asarray(rng.randint(0, 100, size=(b, T)), jnp.int32),
      },
      "rewards": jnp.asarray(rng.normal(size=(b, T)).astype(np.float32)),
      "length": jnp.asarray(rng.randint(1, T + 1, size=b), jnp.int32),
      "valid": jnp.arange(b) < stored,
      "class_id": jnp.full(b, -1, jnp.int32),
      "traj_id": jnp.zeros(b, jnp.int32),
      "t0": jnp.zeros(b, jnp.int32),
      "version": jnp.zeros(b, jnp.int32),
    }

  stack = lambda *x: jnp.stack(x)
  rows = [[batch(0), batch(3)], [batch(8), batch(1)]]
  batches = jax.tree.map(stack, *[jax.tree.map(stack, *r) for r in rows])
  states = jax.tree.map(lambda x: jnp.broadcast_to(x, (2, 2) + x.shape), st)
  got = jax.jit(jax.vmap(jax.vmap(add)))(states, batches)
  for i in range(2):
    for j in range(2):
      want = add(st, rows[i][j])
      assert int(epi.size(want)) == min([0, 3, 8, 1][2 * i + j], 3)  # 3 classes, no subs offered
      for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(want)):
        where = f"{i}, {j}: {jax.tree_util.keystr(path)}"
        np.testing.assert_array_equal(np.asarray(a[i, j]), np.asarray(b), err_msg=where)
  one = jax.tree.map(lambda x: x[0], (states, batches))
  text = jax.jit(jax.vmap(add)).lower(*one).compile().as_text()
  store = (f"[2,3,3,{T},2]", f"[2,9,{T},2]", f"[2,3,3,{T}]", f"[2,9,{T}]")
  selects = [l for l in text.splitlines() if " select(" in l and any(f"32{d}" in l.split("=")[1][:40] for d in store)]
  assert not selects, selects[:2]


def test_episodic_admission_visits_only_entries_the_bookkeeping_does_not_reject():
  """`_may_be_admitted`, read before a call: with every class full (best returns 1, 2, 3), mains that do
  not beat 1 and subs that are stale, start past their parent's length or do not beat the lowest sub of a
  full class are not visited; a main that beats 1, a fresh sub with a free slot or that beats the lowest
  sub are, and so is a sub sampled at a version above its parent's (later writes could reach it)."""
  epi, st, add = make_epi(num_main=3, num_sub=1)
  st = add(st, trajs([main(1.0), main(2.0), main(3.0)]))
  v = lambda c: int(st.version[c, 0])
  sub = lambda c, r, **kw: dict(rewards=[r], length=1, class_id=c, traj_id=0, t0=kw.pop("t0", 1), **kw)
  st = add(st, trajs([sub(2, 0.5, version=v(2))]))  # class 2: its one sub slot holds G = 3 + 0.5
  low = float(st.ret[2, 1])
  entries = [
    (main(1.0), False),
    (main(0.5), False),
    (main(1.5), True),
    (sub(0, 0.0, version=v(0)), True),  # free sub slot in class 0
    (sub(0, 0.0, version=v(0) - 1), False),  # stale
    (sub(0, 0.0, version=v(0), t0=T), False),  # past the parent's length
    (sub(0, 0.0, version=v(0) + 1), True),  # above the parent's version: kept
    (sub(2, low - 3.0 - 0.25, version=v(2)), False),  # class 2 full, below its lowest sub
    (sub(2, low - 3.0 + 0.25, version=v(2)), True),  # beats it
  ]
  batch = trajs([e for e, _ in entries], pad=False)
  slots = episodic_buffer._Slots(occupied=st.occupied, version=st.version, length=st.length, ret=st.ret)
  rows = episodic_buffer._rows(st, batch)
  got = episodic_buffer._may_be_admitted(slots, rows, batch, "beats_lowest")
  np.testing.assert_array_equal(np.asarray(got), [want for _, want in entries])


def test_eq1_probabilities_negative_returns_and_eps_floor():
  eps = 1e-8
  epi, st, add = make_epi(num_main=3, num_sub=2, eps=eps)
  st = add(st, trajs([main(-3.0), main(-1.0), main(2.0)]))
  sub = lambda c, r: dict(rewards=[r], length=1, class_id=c, traj_id=0, t0=1, version=int(st.version[c, 0]))
  st = add(st, trajs([sub(1, 2.0), sub(1, -4.0)]))  # class 1: returns -1, 1, -5
  p_class, p_traj = epi.probabilities(st)
  best = np.array([-3.0, 1.0, 2.0])
  w = best - best.min() + eps
  np.testing.assert_allclose(np.asarray(p_class), w / w.sum(), rtol=1e-6)
  assert 0 < float(p_class[0]) < 1e-8  # the eps floor keeps the worst class drawable
  g = np.array([-1.0, 1.0, -5.0])
  w1 = g - g.min() + eps
  np.testing.assert_allclose(np.asarray(p_traj[1]), w1 / w1.sum(), rtol=1e-6)
  np.testing.assert_array_equal(np.asarray(p_traj[0]), [1.0, 0.0, 0.0])
  # Positive returns only: d = 0, so P is proportional to G + eps (no offset).
  epi2, st2, add2 = make_epi(num_main=3, num_sub=0, eps=eps)
  st2 = add2(st2, trajs([main(1.0), main(3.0)]))
  np.testing.assert_allclose(
    np.asarray(epi2.probabilities(st2)[0]), np.array([1 + eps, 3 + eps, 0]) / (4 + 2 * eps), rtol=1e-6
  )
  # All returns zero: uniform through the eps floor.
  st3 = add2(epi2.init(EPI_EXAMPLE), trajs([main(0.0), main(0.0), main(0.0)]))
  np.testing.assert_allclose(np.asarray(epi2.probabilities(st3)[0]), [1 / 3] * 3, rtol=1e-6)


def test_episodic_sample_consistency_and_frequencies():
  epi, st, add = make_epi(num_main=3, num_sub=2)
  st = add(st, trajs([main(1.0, base=0, length=4), main(3.0, base=10)]))
  sub = dict(rewards=[2.0, 0.0], base=20, length=2, class_id=1, traj_id=0, t0=3, version=int(st.version[1, 0]))
  st = add(st, trajs([sub]))  # class 1: G = 3 (main), 5 (sub), length 6 and 5
  assert bool(epi.can_sample(st)) and not bool(epi.can_sample(epi.init(EPI_EXAMPLE)))
  n = 20_000
  items, t, info = jax.jit(epi.sample, static_argnums=2)(st, jax.random.key(5), n)
  c, s, t = np.asarray(info["class_id"]), np.asarray(info["traj_id"]), np.asarray(t)
  assert t.dtype == np.int32 and t.shape == (n,)
  assert np.all(np.asarray(st.occupied)[c, s])
  assert np.all(t < np.asarray(st.length)[c, s]) and np.all(t >= 0)
  np.testing.assert_array_equal(np.asarray(info["h"]), T - t)
  np.testing.assert_array_equal(np.asarray(items["x"]), np.asarray(st.states["x"])[c, s, t])
  np.testing.assert_array_equal(np.asarray(info["prefix_return"]), np.asarray(st.prefix)[c, s, t])
  np.testing.assert_array_equal(np.asarray(info["version"]), np.asarray(st.version)[c, s])
  np.testing.assert_array_equal(np.asarray(info["return"]), np.asarray(st.ret)[c, s])
  p_class, p_traj = (np.asarray(p) for p in epi.probabilities(st))
  np.testing.assert_array_equal(np.asarray(info["p_class"]), p_class[c])
  np.testing.assert_array_equal(np.asarray(info["p_traj"]), p_traj[c, s])

  # Frequencies (fixed seed): classes by Eq. 1 on best returns, slots within class 1, t uniform.
  def chi2(counts, p):
    p = np.asarray(p, np.float64)
    return scipy.stats.chisquare(counts, p / p.sum() * counts.sum()).pvalue

  cc = np.bincount(c, minlength=3)
  assert cc[2] == 0 and chi2(cc[:2], p_class[:2]) > 1e-3
  s1 = np.bincount(s[c == 1], minlength=3)
  assert s1[2] == 0 and chi2(s1[:2], p_traj[1, :2]) > 1e-3
  t_main0 = np.bincount(t[(c == 0) & (s == 0)], minlength=T)
  assert np.all(t_main0[4:] == 0)
  assert scipy.stats.chisquare(t_main0[:4]).pvalue > 1e-3
  prob = np.asarray(info["prob"])
  np.testing.assert_allclose(prob, p_class[c] * p_traj[c, s] / np.asarray(st.length)[c, s], rtol=1e-6)


def test_episodic_jit_and_vmap_equal_separate():
  epi = buffers.episodic(2, 1, T)
  batches = [trajs([main(r, base=10 * r), main(r + 1, base=5, length=3)], pad=False) for r in (1.0, 4.0, -2.0)]
  stacked = jax.tree.map(lambda *x: jnp.stack(x), *batches)
  keys = jax.random.split(jax.random.key(9), 3)

  def run(tr, key):
    st = epi.add_trajectories(epi.init(EPI_EXAMPLE), tr)
    items, t, info = epi.sample(st, key, 7)
    sub = {
      "states": jax.tree.map(lambda x: x[:1], tr["states"]),
      "rewards": tr["rewards"][:1],
      "length": jnp.array([2]),
      "valid": jnp.array([True]),
      "class_id": info["class_id"][:1],
      "traj_id": info["traj_id"][:1],
      "t0": t[:1],
      "version": info["version"][:1],
    }
    st = epi.add_trajectories(st, sub)
    return st, items, t, info, epi.size(st), epi.can_sample(st)

  vout = jax.jit(jax.vmap(run))(stacked, keys)
  for i in range(3):
    one = jax.jit(run)(batches[i], keys[i])
    assert int(one[4]) == 3  # the branch was admitted
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(vout)):
      np.testing.assert_array_equal(np.asarray(b[i]), np.asarray(a))


def _fixed_sequence(admission, max_adds):
  """Four rounds of (add a batch, sample 8) on a 3 x (1 + 2) buffer, from fixed numpy and JAX seeds.

  Rewards are multiples of 1/2, so returns and prefixes are exact in float32 whatever the order of
  summation; each round's batch mixes new mains, branches from the last round's samples (some of
  them stale or out of range) and invalid entries. Returns every state and sample, in order.
  """
  epi = buffers.episodic(3, 2, T, admission=admission, max_adds=max_adds)
  add, sample = jax.jit(epi.add_trajectories), jax.jit(epi.sample, static_argnums=2)
  rng = np.random.RandomState(7)
  st, t, info, out = epi.init(EPI_EXAMPLE), None, None, []
  for round_ in range(4):
    b = 8
    batch = {
      "states": {"x": jnp.asarray(rng.normal(size=(b, T, 2)).astype(np.float32))},
      "rewards": jnp.asarray(rng.randint(-2, 3, size=(b, T)).astype(np.float32) / 2),
      "length": jnp.asarray(rng.randint(0, T + 2, size=b), jnp.int32),
      "valid": jnp.asarray(rng.rand(b) < 0.8),
      "class_id": jnp.full(b, -1, jnp.int32),
      "traj_id": jnp.zeros(b, jnp.int32),
      "t0": jnp.zeros(b, jnp.int32),
      "version": jnp.zeros(b, jnp.int32),
    }
    if info is not None:  # the first 5 entries branch from the last samples; one of them stale
      batch["class_id"] = batch["class_id"].at[:5].set(info["class_id"][:5])
      batch["traj_id"] = batch["traj_id"].at[:5].set(info["traj_id"][:5])
      batch["t0"] = batch["t0"].at[:5].set(t[:5])
      batch["version"] = batch["version"].at[:5].set(info["version"][:5].at[4].add(-1))
    st = add(st, batch)
    items, t, info = sample(st, jax.random.key(round_), 8)
    out.append((st, items, t, info))
  return epi, out


def _digest(tree):
  h = hashlib.sha256()
  for leaf in jax.tree.leaves(tree):
    a = np.asarray(leaf)
    h.update(f"{a.dtype}{a.shape}".encode())
    h.update(np.ascontiguousarray(a).tobytes())
  return h.hexdigest()


@pytest.mark.parametrize(
  "admission, max_adds, expect",
  [
    (
      "beats_lowest",
      None,
      {
        "ret": [[2.5, 2.5, 2.5], [0.0, 1.0, 0.5], [1.0, 0.0, 0.0]],
        "length": [[6, 3, 3], [1, 1, 2], [2, 1, 0]],
        "version": [[3, 4, 4], [1, 4, 2], [1, 2, 1]],
        "samples": [
          ([2, 1, 1, 1, 1, 2, 2, 1], [0, 0, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 1, 1, 0]),
          ([1, 0, 2, 0, 0, 2, 1, 0], [2, 0, 0, 0, 0, 0, 0, 0], [1, 1, 1, 3, 2, 1, 0, 3]),
          ([1, 1, 0, 1, 1, 0, 2, 0], [2, 1, 0, 2, 1, 2, 0, 1], [1, 0, 2, 0, 0, 2, 1, 1]),
          ([0, 0, 0, 0, 1, 2, 1, 0], [0, 1, 1, 1, 1, 0, 1, 0], [1, 0, 2, 2, 0, 0, 0, 1]),
        ],
        "digest": "81bd92563a125996313938d097eda3d674b2c4d485f4f71d89963e84f0914e48",
      },
    ),
    (
      "beats_or_ties_lowest",
      4,
      {
        "ret": [[-1.5, 0.0, 0.0], [0.0, 1.5, 0.5], [1.0, 0.0, 0.0]],
        "length": [[4, 0, 0], [1, 2, 2], [2, 1, 1]],
        "version": [[1, 1, 1], [1, 4, 2], [1, 2, 2]],
        "samples": [
          ([2, 1, 1, 1, 1, 2, 2, 1], [0, 0, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 1, 1, 0]),
          ([2, 1, 2, 1, 1, 2, 2, 1], [0, 2, 0, 0, 2, 0, 0, 0], [1, 0, 1, 0, 0, 1, 0, 0]),
          ([2, 2, 1, 2, 2, 1, 2, 1], [0, 0, 1, 0, 0, 2, 0, 1], [1, 0, 0, 0, 0, 1, 1, 1]),
          ([1, 1, 1, 1, 2, 2, 2, 1], [1, 1, 1, 1, 0, 0, 0, 1], [0, 0, 1, 1, 1, 0, 0, 0]),
        ],
        "digest": "4e5f1003f95c29b560172d38c720997d9f20a473a2bd94a06f06d564a8a1004c",
      },
    ),
  ],
)
def test_episodic_fixed_sequence_gives_exactly_the_pinned_arrays(admission, max_adds, expect):
  """Regression pin: a fixed sequence of adds and samples gives these exact arrays (dtypes included).

  The summaries are readable; the digest covers every leaf of every state and sample. A change here
  is a change of behaviour, not a refactor.
  """
  _, out = _fixed_sequence(admission, max_adds)
  st, _, t, info = out[-1]
  got = {
    "ret": np.asarray(st.ret).tolist(),
    "length": np.asarray(st.length).tolist(),
    "version": np.asarray(st.version).tolist(),
    "samples": [
      (np.asarray(i["class_id"]).tolist(), np.asarray(i["traj_id"]).tolist(), np.asarray(tt).tolist())
      for _, _, tt, i in out
    ],
    "digest": _digest(out),
  }
  assert got == expect


# ------------------------------------------------------------------------------------------
# Shape checks and stale indices
# ------------------------------------------------------------------------------------------


def test_flat_add_names_the_field_and_shapes_of_items_unlike_the_example():
  buf = buffers.flat(8, prioritized=True)
  state = buf.init(EXAMPLE)
  good = item(jnp.arange(4))
  cases = [
    ({**good, "qpos": jnp.zeros((4, 1))}, r"flat.add: items\['qpos'\] has shape \(4, 1\); expected \(4, 3\)"),
    ({**good, "t": jnp.zeros(5, jnp.int32)}, r"items\['t'\] has shape \(5,\); expected \(4,\)"),
    ({"qpos": good["qpos"]}, r"flat.add: items has the structure .*; expected"),
  ]
  for items, message in cases:
    with pytest.raises(ValueError, match=message):
      jax.jit(buf.add)(state, items)
  with pytest.raises(ValueError, match=r"priorities has shape \(4, 1\); expected \(4,\)"):
    buf.add(state, good, jnp.zeros((4, 1)))
  with pytest.raises(ValueError, match=r"td_errors has shape \(3,\); expected \(2,\)"):
    buf.update_priorities(state, jnp.zeros(2, jnp.int32), jnp.zeros(3))
  assert int(buf.add(state, good).count) == 4


def test_episodic_add_names_the_field_and_shapes_of_bad_batches():
  epi, st, add = make_epi()
  good = trajs([main(1.0)])
  cases = [
    (
      {**good, "rewards": good["rewards"][:, :-1]},
      rf"trajs\['rewards'\] has shape \({PAD_B}, {T - 1}\); expected \({PAD_B}, {T}\)",
    ),
    (
      {**good, "states": {"x": jnp.zeros((PAD_B, T + 1, 2))}},
      rf"trajs\['states'\]\['x'\] has shape \({PAD_B}, {T + 1}, 2\); expected \({PAD_B}, {T}, 2\)",
    ),
    (
      {**good, "states": {"x": jnp.zeros((PAD_B, T, 3))}},
      rf"trajs\['states'\]\['x'\] has shape \({PAD_B}, {T}, 3\); expected \({PAD_B}, {T}, 2\)",
    ),
    (
      {**good, "length": jnp.zeros(PAD_B + 1, jnp.int32)},
      rf"trajs\['length'\] has shape \({PAD_B + 1},\); expected \({PAD_B},\)",
    ),
    ({**good, "states": {"y": jnp.zeros((PAD_B, T, 2))}}, r"trajs\['states'\] has the structure"),
    ({k: v for k, v in good.items() if k != "version"}, r"trajs lacks version"),
  ]
  for bad, message in cases:
    with pytest.raises(ValueError, match="episodic.add_trajectories: " + message):
      jax.jit(epi.add_trajectories)(st, bad)
  assert int(epi.size(add(st, good))) == 1


@FEW
@given(hst.lists(hst.integers(1, 9), min_size=1, max_size=8), hst.integers(0, 7))
def test_current_is_exact_and_stale_write_backs_are_skipped(batch_sizes, when):
  """`current(state, idx, sampled_at)` against a one-by-one model of which write filled each slot."""
  cap = 5
  buf = buffers.flat(cap, prioritized=True)
  state, n, filled_by = buf.init(EXAMPLE), 0, {}
  snapshots = []
  for b in batch_sizes:
    snapshots.append((state, dict(filled_by)))
    state = buf.add(state, item(jnp.arange(n, n + b)))
    for w in range(n, n + b):
      filled_by[w % cap] = w
    n += b
  assert int(state.writes) == n
  then, filled_then = snapshots[when % len(snapshots)]
  idx = jnp.arange(cap, dtype=jnp.int32)
  at = jnp.full(cap, then.writes)
  cur = np.asarray(buf.current(state, idx, at))
  for s in range(cap):
    if s in filled_then:
      assert cur[s] == (filled_by[s] == filled_then[s]), (s, filled_by, filled_then)
  new = buf.update_priorities(state, idx, jnp.full(cap, 7.0), sampled_at=at)
  leaves = np.asarray(sum_tree.leaves(new.tree))[:cap]
  old = np.asarray(sum_tree.leaves(state.tree))[:cap]
  written = np.array([s in filled_then and s < int(state.count) and cur[s] for s in range(cap)])
  np.testing.assert_array_equal(leaves, np.where(written, float(buf.priority(7.0)), old))
