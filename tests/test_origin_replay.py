"""Replay by origin (`mjx_starts.origin_replay`, DDPG's `ddpg.origin_share`): the batch's count of
original-start rows is the rule's, each part is drawn from its own transitions, the fallbacks while a part
is empty, the uniform FIFO's batch bit for bit while no buffered transition is stored, the config's check;
and (slow) DDPG with it: bit-identical to today's agent at ratio 0, and at least the share in every batch
once buffered episodes fill the replay."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tiny

import envs
from mjx_starts import config, ddpg, flat_buffer, origin_replay
from mjx_starts.origin_replay import ORIGIN_FIELD


def _items(origins, first=0):
  """Transitions whose `obs` is their write index (first, first + 1, ...) and whose origin is `origins` [B]."""
  b = len(origins)
  return {
    "obs": jnp.arange(first, first + b, dtype=jnp.float32)[:, None],
    ORIGIN_FIELD: jnp.asarray(origins, jnp.float32),
  }


_add = jax.jit(origin_replay.origin_add, static_argnames="capacity")
_sample = jax.jit(origin_replay.origin_sample, static_argnames=("n", "share", "capacity"))


def _filled(capacity, origins, chunk=None):
  """A replay of `capacity` after adding `origins` (in chunks of `chunk`)."""
  state = origin_replay.origin_init({"obs": jnp.zeros(1), ORIGIN_FIELD: jnp.zeros(())}, capacity)
  chunk = chunk or len(origins)
  for i in range(0, len(origins), chunk):
    state = _add(state, _items(origins[i : i + chunk], i), capacity=capacity)
  return state


@pytest.mark.parametrize(
  "n_original, n_buffered, n, share, rows",
  [
    (40, 60, 16, 0.5, 8),  # the share binds: 8 rows, where the replay's own share would give round(6.4) = 6
    (70, 30, 16, 0.5, 11),  # the replay's own share is larger: round(11.2) = 11
    (40, 60, 16, 0.9, 15),  # ceil(14.4)
    (40, 60, 16, 0.25, 6),  # ceil(4) = 4 < round(6.4)
    (40, 60, 256, 0.6, 154),  # ceil(153.6)
    (40, 60, 16, 0.0, 6),  # no share: the replay's own
    (40, 60, 16, 1.0, 16),
    (50, 0, 16, 0.5, 16),  # no buffered transition: every row original
    (0, 50, 16, 0.5, 0),  # no original one: every row buffered
    (0, 0, 16, 0.5, 16),  # empty
  ],
)
def test_split_is_the_rule(n_original, n_buffered, n, share, rows):
  got = origin_replay.origin_split(np.int32(n_original), np.int32(n_buffered), n, share)
  assert got.dtype == jnp.int32 and int(got) == rows


def test_batch_counts_and_parts():
  """Counted from the stored items: the batch's first origin_split rows are original-start transitions, the
  others buffered ones, for shares that bind and that do not; every drawn row holds what its slot holds."""
  rng = np.random.default_rng(0)
  origins = (rng.random(300) < 0.6).astype(np.float32)  # 60 % buffered
  n_orig, n_buf = int((origins == 0).sum()), int(origins.sum())
  state = _filled(512, origins, chunk=100)
  assert tuple(map(int, origin_replay.origin_counts(state))) == (n_orig, n_buf)
  for share in (0.3, 0.9):  # the replay's own share (26 of 64 rows) binds, then the share (58)
    for seed in range(3):
      batch, idx = _sample(state, jax.random.PRNGKey(seed), n=64, share=share, capacity=512)
      written = np.asarray(batch["obs"][:, 0]).astype(int)  # the write index of each row
      np.testing.assert_array_equal(written, np.asarray(idx))
      flags = origins[written]
      np.testing.assert_array_equal(np.asarray(batch[ORIGIN_FIELD]), flags)
      want = max(math.ceil(share * 64 - 1e-9), round(64 * n_orig / 300))
      assert int((flags == 0).sum()) == want, (share, seed)
      assert np.all(flags[:want] == 0) and np.all(flags[want:] == 1)


def test_each_part_is_uniform_over_its_transitions():
  """6,400 draws (fixed seed) from 20 original and 30 buffered transitions at share 0.5: every transition of
  each part is drawn, each within 30 % of its part's mean count, and the two parts split 50/50 exactly."""
  origins = np.array([0] * 20 + [1] * 30, np.float32)
  np.random.default_rng(1).shuffle(origins)
  state = _filled(64, origins)
  keys = jax.random.split(jax.random.PRNGKey(3), 100)
  _, idx = jax.jit(jax.vmap(lambda k: origin_replay.origin_sample(state, k, 64, share=0.5, capacity=64)))(keys)
  counts = np.bincount(np.asarray(idx).ravel(), minlength=64)
  assert counts[50:].sum() == 0  # never an empty slot
  for part in (0, 1):
    c = counts[:50][origins == part]
    assert c.sum() == 3200
    mean = 3200 / len(c)
    assert c.min() > 0.7 * mean and c.max() < 1.3 * mean, (part, c.min(), c.max(), mean)


def test_wrapped_fifo_keeps_the_trees_of_what_it_holds():
  """120 transitions in batches of 24 into 40 slots (the FIFO wraps twice): the trees mark exactly the
  stored transitions' origins, slot for slot, and the counts are theirs; one batch of 64 keeps its last 40,
  as flat_add does."""
  from mjx_starts import sum_tree

  rng = np.random.default_rng(2)
  origins = (rng.random(120) < 0.5).astype(np.float32)
  for state in (_filled(40, origins, chunk=24), _filled(40, origins[:64])):
    stored = np.asarray(state.flat.items[ORIGIN_FIELD])
    np.testing.assert_array_equal(np.asarray(sum_tree.leaves(state.buffered))[:40], stored)
    np.testing.assert_array_equal(np.asarray(sum_tree.leaves(state.original))[:40], 1.0 - stored)
    assert tuple(map(int, origin_replay.origin_counts(state))) == (int((stored == 0).sum()), int(stored.sum()))
  np.testing.assert_array_equal(stored, np.roll(origins[24:64], 24))  # slot s holds write 24 + (s - 24) % 40


def test_without_buffered_transitions_the_batch_is_the_uniform_fifos():
  """All original (ratio 0, or before the first buffered start), wrapped or not: rows and items equal
  `flat_sample` of the same FIFO with the same key."""
  for n_items in (300, 700):
    state = _filled(512, np.zeros(n_items, np.float32), chunk=100)
    for seed in range(3):
      key = jax.random.PRNGKey(seed)
      batch, idx = _sample(state, key, n=32, share=0.7, capacity=512)
      want, want_idx, _ = flat_buffer.flat_sample(state.flat, key, 32)
      np.testing.assert_array_equal(np.asarray(idx), np.asarray(want_idx))
      np.testing.assert_array_equal(np.asarray(batch["obs"]), np.asarray(want["obs"]))


def test_vmapped_replays_sample_as_each_alone():
  a = _filled(64, np.array([0, 1] * 20, np.float32))
  b = _filled(64, np.array([1, 1, 0] * 10, np.float32))
  both = jax.tree.map(lambda x, y: jnp.stack([x, y]), a, b)
  keys = jax.random.split(jax.random.PRNGKey(0), 2)
  draw = lambda s, k: origin_replay.origin_sample(s, k, 16, share=0.75, capacity=64)[1]
  idx = jax.jit(jax.vmap(draw))(both, keys)
  for i, s in enumerate((a, b)):
    np.testing.assert_array_equal(np.asarray(idx[i]), np.asarray(_sample(s, keys[i], n=16, share=0.75, capacity=64)[1]))


def test_options_and_items_are_checked():
  with pytest.raises(ValueError, match="origin replay buffer share must be >= 0.0 and <= 1.0, got 1.5"):
    origin_replay.make_origin(10, 1.5)
  with pytest.raises(ValueError, match="origin replay buffer capacity must be >= 1, got 0"):
    origin_replay.make_origin(0, 0.5)
  with pytest.raises(ValueError, match="needs a 'from_buffer' field"):
    origin_replay.make_origin(10, 0.5).init({"obs": jnp.zeros(1)})


@pytest.mark.parametrize("value", ["1.5", "-0.1", ".nan"])
def test_config_names_the_field_and_its_range(value):
  with pytest.raises(config.ConfigError, match=r"^ddpg.origin_share: got .*; allowed: a number in \[0, 1\]"):
    config.load(None, tiny.DDPG_SMALL + (f"ddpg.origin_share={value}",))
  assert config.load(None, tiny.DDPG_SMALL).ddpg.origin_share == 0.0  # the default: the uniform replay


def _train(overrides, seeds=(0, 1)):
  cfg = config.load(None, overrides)
  algo = ddpg.make(cfg, envs.make(cfg.env))
  keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
  return jax.jit(jax.vmap(algo.train))(keys)


@pytest.mark.slow  # compiles four short DDPG runs
@pytest.mark.parametrize(
  "overrides", [tiny.DDPG_SMALL, tiny.DDPG_EPISODIC + ("starts.ratio=0",)], ids=["none", "episodic_ratio0"]
)
def test_ddpg_at_ratio_0_is_todays_agent_bit_for_bit(overrides):
  """No buffered start, so every transition is an original-start one: with origin_share 0.5 the agent draws
  the uniform replay's batches (origin_share 0, the agent the pins guard), so every metric of every chunk
  (losses, Q, noise, evaluation) is the same bit for bit. The parameters agree to float32 rounding: the two
  are different XLA programs (the origin trees and two more metrics), and XLA may fuse a sum differently
  (measured: 1 of 192 entries of one kernel 1 ulp apart after 800 steps, on the 2-core AMD EPYC)."""
  ts0, m0 = _train(overrides)
  ts1, m1 = _train(overrides + ("ddpg.origin_share=0.5",))
  assert set(m1) - set(m0) == {"batch_original", "replay_original"}
  for k in m0:
    np.testing.assert_array_equal(np.asarray(m0[k]), np.asarray(m1[k]), err_msg=k)
  np.testing.assert_array_equal(np.asarray(m1["replay_original"]), 1.0)
  for a, b in zip(jax.tree.leaves((ts0.params, ts0.target)), jax.tree.leaves((ts1.params, ts1.target))):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)
  np.testing.assert_array_equal(np.asarray(ts0.replay.items["obs"]), np.asarray(ts1.replay.flat.items["obs"]))


@pytest.mark.slow  # compiles two short DDPG runs
def test_ddpg_batches_keep_the_share_once_buffered_episodes_fill_the_replay():
  """DDPG_EPISODIC (a quarter of the slots from the episodic buffer), 4 chunks: the replay holds buffered
  transitions by the end, and every chunk's mean batch share of original-start rows is >= origin_share
  (0.9: ceil(14.4) = 15 of 16 rows) and = the replay's own share rounded where that is more."""
  overrides = tiny.DDPG_EPISODIC + ("total_steps=1600", "starts.start_after=0", "ddpg.origin_share=0.9")
  _, m = _train(overrides)
  replay, batch = np.asarray(m["replay_original"]), np.asarray(m["batch_original"])
  assert replay[:, -1].max() < 0.9, replay  # buffered transitions are there: the share binds
  assert batch.min() >= 15 / 16 - 1e-6, batch
