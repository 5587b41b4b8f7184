"""Property tests of mjx_starts.sum_tree: exact sums, last-wins writes, proportional sampling."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings, strategies as hst

from mjx_starts import sum_tree

FEW = settings(max_examples=15, deadline=None, derandomize=True)


def reference_leaves(cap, writes):
  """Leaves after ``writes`` [(idx list, value list)], applied one by one (last wins), float64."""
  ref = np.zeros(cap, np.float64)
  for idx, vals in writes:
    for i, v in zip(idx, vals):
      if 0 <= i < cap:
        ref[i] = np.float32(max(v, 0.0))
  return ref


PAD = 12  # every write batch is padded to PAD with index -1 (dropped), so jit compiles once per cap

writes_strategy = hst.sampled_from([1, 2, 5, 8, 33]).flatmap(
  lambda cap: hst.tuples(
    hst.just(cap),
    hst.lists(
      hst.integers(1, PAD).flatmap(
        lambda b: hst.tuples(
          hst.lists(hst.integers(-2, cap + 2), min_size=b, max_size=b),
          # XLA:CPU flushes subnormals to zero; priorities are never that small.
          hst.lists(hst.floats(0.0, 1e6, width=32, allow_subnormal=False), min_size=b, max_size=b),
        )
      ),
      min_size=1,
      max_size=5,
    ),
  )
)


_jit_set = jax.jit(sum_tree.set, static_argnames="method")


def test_init_shapes_and_rounding():
  for cap, padded in [(1, 1), (2, 2), (5, 8), (8, 8), (9, 16), (20_000, 32_768)]:
    tree = sum_tree.init(cap)
    assert tree.nodes.shape == (2 * padded,) and tree.nodes.dtype == jnp.float32
    assert sum_tree.capacity(tree) == padded
    assert float(sum_tree.total(tree)) == 0.0
  with pytest.raises(ValueError):
    sum_tree.init(0)


@FEW
@given(writes_strategy)
def test_total_exact_after_any_sets(case):
  cap, writes = case
  trees = {m: sum_tree.init(cap) for m in ("path", "rebuild", "auto")}
  for idx, vals in writes:
    idx = jnp.array(idx + [-1] * (PAD - len(idx)), jnp.int32)
    vals = jnp.array(vals + [1.0] * (PAD - len(vals)), jnp.float32)
    trees = {m: _jit_set(t, idx, vals, method=m) for m, t in trees.items()}
  padded = sum_tree.capacity(trees["path"])
  ref = reference_leaves(padded, writes)
  for tree in trees.values():
    np.testing.assert_array_equal(np.asarray(sum_tree.leaves(tree)), ref.astype(np.float32))
    # Bit-identical to a fresh rebuild: no drift, whatever the write history.
    np.testing.assert_array_equal(np.asarray(tree.nodes), np.asarray(sum_tree.rebuild(tree).nodes))
    np.testing.assert_allclose(float(sum_tree.total(tree)), ref.sum(), rtol=1e-6)
    assert float(tree.nodes[0]) == 0.0


def test_duplicates_last_wins():
  tree = sum_tree.init(8)
  tree = sum_tree.set(tree, jnp.array([3, 3, 5, 3, 5]), jnp.array([1.0, 2.0, 7.0, 4.0, 0.5]))
  np.testing.assert_array_equal(np.asarray(sum_tree.leaves(tree)), [0, 0, 0, 4, 0, 0.5, 0, 0])
  big = jnp.zeros(4096, jnp.int32).at[-1].set(1)
  vals = jnp.arange(4096, dtype=jnp.float32)
  tree = jax.jit(sum_tree.set)(sum_tree.init(4), big, vals)
  np.testing.assert_array_equal(np.asarray(sum_tree.leaves(tree)), [4094.0, 4095.0, 0, 0])


def test_out_of_range_writes_dropped_and_get_clamps():
  tree = sum_tree.set(sum_tree.init(4), jnp.array([-1, 4, 100, 2]), jnp.array([9.0, 9.0, 9.0, 3.0]))
  np.testing.assert_array_equal(np.asarray(sum_tree.leaves(tree)), [0, 0, 3, 0])
  np.testing.assert_array_equal(np.asarray(sum_tree.get(tree, jnp.array([2, -5, 99]))), [3, 0, 0])
  tree = sum_tree.set(tree, jnp.array([1]), jnp.array([-2.0]))  # negative values clamp to 0
  assert float(sum_tree.get(tree, 1)) == 0.0


def test_sample_shape_dtype_sorted():
  tree = sum_tree.set(sum_tree.init(100), jnp.arange(100), jnp.linspace(0.0, 1.0, 100))
  idx = jax.jit(sum_tree.sample, static_argnums=2)(tree, jax.random.key(0), 257)
  assert idx.shape == (257,) and idx.dtype == jnp.int32
  assert bool(jnp.all(jnp.diff(idx) >= 0))
  assert int(idx.min()) >= 1  # leaf 0 holds 0.0


def test_sampling_frequencies_match_leaves():
  values = np.array([5.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.5, 10.0, 2.0, 0.0, 7.0], np.float32)
  tree = sum_tree.set(sum_tree.init(len(values)), jnp.arange(len(values)), jnp.asarray(values))
  keys = jax.random.split(jax.random.key(42), 400)
  draw = jax.jit(jax.vmap(lambda k: sum_tree.sample(tree, k, 64)))
  counts = np.bincount(np.asarray(draw(keys)).ravel(), minlength=16)
  assert counts[len(values) :].sum() == 0
  assert np.all(counts[: len(values)][values == 0] == 0)
  nz = values > 0
  expected = values[nz] / values.sum() * counts.sum()
  assert scipy.stats.chisquare(counts[: len(values)][nz], expected).pvalue > 1e-3
  # Stratified: within one run, a leaf spanning L strata is drawn L +- 2 times (i.i.d.: +- sqrt L).
  per_run = np.asarray(draw(keys[:1]))[0]
  np.testing.assert_allclose(
    np.bincount(per_run, minlength=16)[: len(values)][nz], values[nz] / values.sum() * 64, atol=2.0
  )


@pytest.mark.parametrize(
  "values",
  [
    # A tiny leaf next to a huge one: the total rounds the tiny one away.
    {0: 1e30, 1: 1e-30},
    {6: 1e-30, 7: 1e30},
    # Last nonzero leaf followed by zeros: the top stratum edge must not step into the zeros.
    {0: 1.0, 1: 1e-8},
    {0: 3.0, 1: 0.1, 2: 0.2, 4: 0.7},
    # A single nonzero leaf in the middle.
    {5: 1e-37},
  ],
)
def test_zero_leaves_never_returned_edges(values):
  cap = 8
  leaves = np.zeros(cap, np.float32)
  for i, v in values.items():
    leaves[i] = v
  tree = sum_tree.set(sum_tree.init(cap), jnp.arange(cap), jnp.asarray(leaves))
  total = float(sum_tree.total(tree))
  nxt = np.nextafter(np.float32(total), np.float32(np.inf))
  u = jnp.array(
    [0.0, total, nxt, 2 * total + 1, np.float32(total) * 0.5, np.float32(total) * (1 - 2**-24), -1.0]
    + list(np.cumsum(leaves, dtype=np.float32)),
    jnp.float32,
  )
  found = np.asarray(sum_tree.find(tree, u))
  assert np.all(leaves[found] > 0), (found, leaves[found])
  for n in (1, 3, 4096):
    idx = np.asarray(sum_tree.sample(tree, jax.random.key(n), n))
    assert np.all(leaves[idx] > 0)


def test_find_matches_numpy_search():
  leaves = np.array([0, 2, 0, 0, 1, 3, 0, 2], np.float32)
  tree = sum_tree.set(sum_tree.init(8), jnp.arange(8), jnp.asarray(leaves))
  u = np.array([0.0, 1.9, 2.0, 2.5, 3.0, 5.99, 6.0, 7.99], np.float32)
  expected = np.searchsorted(np.cumsum(leaves), u, side="right")
  np.testing.assert_array_equal(np.asarray(sum_tree.find(tree, jnp.asarray(u))), expected)


def test_vmap_equals_separate_trees():
  caps, b = 20, 6
  rng = np.random.default_rng(0)
  idx = jnp.asarray(rng.integers(0, caps, (8, b)), jnp.int32)
  idx = idx.at[:, -1].set(idx[:, 0])  # a duplicate in every batch
  vals = jnp.asarray(rng.uniform(0, 5, (8, b)), jnp.float32)
  keys = jax.random.split(jax.random.key(1), 8)
  trees = jax.vmap(lambda _: sum_tree.init(caps))(jnp.arange(8))
  for method in ("path", "rebuild"):
    set_ = jax.jit(functools.partial(sum_tree.set, method=method))
    sample = jax.jit(sum_tree.sample, static_argnums=2)
    vt = jax.jit(jax.vmap(set_))(trees, idx, vals)
    vs = jax.jit(jax.vmap(lambda t, k: sum_tree.sample(t, k, 16)))(vt, keys)
    vg = jax.vmap(sum_tree.get)(vt, idx)
    for i in range(8):
      one = set_(sum_tree.init(caps), idx[i], vals[i])
      np.testing.assert_array_equal(np.asarray(vt.nodes[i]), np.asarray(one.nodes))
      np.testing.assert_array_equal(np.asarray(vs[i]), np.asarray(sample(one, keys[i], 16)))
      np.testing.assert_array_equal(np.asarray(vg[i]), np.asarray(sum_tree.get(one, idx[i])))
      assert float(jax.vmap(sum_tree.total)(vt)[i]) == float(sum_tree.total(one))


def test_jit_of_every_op():
  tree = jax.jit(sum_tree.init, static_argnums=0)(12)
  tree = jax.jit(sum_tree.set)(tree, jnp.array([1, 11]), jnp.array([2.0, 6.0]))
  assert float(jax.jit(sum_tree.total)(tree)) == 8.0
  np.testing.assert_array_equal(np.asarray(jax.jit(sum_tree.get)(tree, jnp.array([11, 1]))), [6, 2])
  idx = jax.jit(sum_tree.sample, static_argnums=2)(tree, jax.random.key(3), 4)
  np.testing.assert_array_equal(np.asarray(idx), [1, 11, 11, 11])
  leaf = jax.jit(sum_tree.find)(tree, jnp.float32(1.999))
  assert int(leaf) == 1
