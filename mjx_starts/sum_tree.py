"""A fixed-shape sum tree on device: batched writes and stratified proportional sampling.

Used by the prioritized flat start buffer (paper 4.3.1, proportional prioritization of Schaul et
al. 2016). The tree is a heap array ``nodes`` of shape ``[2 * cap]`` float32, where ``cap`` is the
requested capacity rounded up to a power of two: ``nodes[1]`` is the root (the total),
``nodes[k]`` has children ``nodes[2k]`` and ``nodes[2k + 1]``, the leaves are ``nodes[cap:]`` and
``nodes[0]`` is unused (kept at 0). Every function is pure, fixed-shape, and safe under ``jax.jit``
and ``jax.vmap`` (a vmapped tree is a batch of independent trees). The padded capacity is read from
the array's static shape, never from traced state.

Decisions:
- No float32 drift: every internal node is always recomputed as the float32 sum of its two children,
  never updated by deltas, so a tree after any sequence of ``set`` calls is bit-identical to
  ``rebuild`` of its leaves.
- Duplicate indices in one ``set``: the last occurrence wins, deterministically.
- ``sample`` never returns a leaf whose value is zero (so never an unwritten slot, and never a leaf
  past the caller's capacity, which nobody writes), including at stratum edges where float rounding
  would otherwise step into an empty subtree; it needs ``total(tree) > 0``.
- Leaf values are clamped below at 0; indices outside ``[0, cap)`` are dropped by ``set`` and
  clamped by ``get``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = [
  "SumTree",
  "init",
  "set",
  "get",
  "total",
  "sample",
  "find",
  "leaves",
  "capacity",
  "rebuild",
]


PATH_MIN_RATIO = 1024  # "auto" set: the path update wins on CPU from cap / B of about this on


class SumTree(NamedTuple):
  """Heap-ordered sums: ``nodes`` [2 * cap] float32; leaves at ``nodes[cap:]``; root ``nodes[1]``."""

  nodes: jax.Array


def _padded(capacity: int) -> int:
  if int(capacity) < 1:
    raise ValueError(f"sum_tree capacity must be >= 1, got {capacity}")
  return 1 << (int(capacity) - 1).bit_length()


def init(capacity: int) -> SumTree:
  """An all-zero tree holding ``capacity`` leaves (rounded up to a power of two)."""
  return SumTree(jnp.zeros((2 * _padded(capacity),), jnp.float32))


def capacity(tree: SumTree) -> int:
  """The padded (power-of-two) number of leaves, a static Python int."""
  return tree.nodes.shape[-1] // 2


def leaves(tree: SumTree) -> jax.Array:
  """The leaf values, [cap] float32."""
  return tree.nodes[capacity(tree) :]


def total(tree: SumTree) -> jax.Array:
  """The sum of all leaves (the root), a float32 scalar."""
  return tree.nodes[1]


def get(tree: SumTree, idx: jax.Array) -> jax.Array:
  """Leaf values at ``idx`` (any shape, int); out-of-range indices are clamped."""
  cap = capacity(tree)
  return tree.nodes[cap + jnp.clip(idx, 0, cap - 1)]


def _levels(leaf_values: jax.Array) -> jax.Array:
  """The heap array [2 * cap] of pairwise sums over ``leaf_values`` [cap]."""
  levels = [leaf_values]
  while levels[-1].shape[0] > 1:
    levels.append(levels[-1][0::2] + levels[-1][1::2])
  return jnp.concatenate([jnp.zeros((1,), jnp.float32)] + levels[::-1])


def rebuild(tree: SumTree) -> SumTree:
  """Recompute every internal node from the leaves (what ``set`` guarantees to equal, bit-for-bit)."""
  return SumTree(_levels(leaves(tree)))


def _last_wins(cap: int, idx: jax.Array) -> jax.Array:
  """Positions of ``idx`` [B] to write: invalid ones and all but the last duplicate map to ``cap``.

  O(cap) scratch: a scatter-max of batch positions (max commutes, so it is deterministic).
  """
  valid = (idx >= 0) & (idx < cap)
  safe = jnp.where(valid, idx, cap)
  pos = jnp.arange(idx.shape[0], dtype=jnp.int32)
  last = jnp.full((cap + 1,), -1, jnp.int32).at[safe].max(pos)
  return jnp.where(valid & (last[safe] == pos), safe, cap)


def _last_wins_sorted(cap: int, idx: jax.Array) -> jax.Array:
  """As ``_last_wins`` in O(B log B), independent of cap: a stable sort groups duplicates."""
  safe = jnp.where((idx >= 0) & (idx < cap), idx, cap)
  order = jnp.argsort(safe, stable=True)
  s = safe[order]
  last = jnp.concatenate([s[1:] != s[:-1], jnp.ones((1,), bool)])
  return jnp.full(idx.shape, cap, jnp.int32).at[order].set(jnp.where(last, s, cap), unique_indices=True)


def set(tree: SumTree, idx: jax.Array, values: jax.Array, *, method: str = "auto") -> SumTree:
  """Write ``values`` [B] at leaves ``idx`` [B]; duplicates: the last occurrence wins.

  Parents are recomputed from their children, never patched by deltas (no float32 drift), so
  the result is bit-identical to ``rebuild`` whatever ``method`` (static) does:
  ``"rebuild"`` recomputes every level from the leaves (O(cap), one fused add per level);
  ``"path"`` recomputes only the written leaves' ancestors, level by level (O(B log B + B log
  cap), a sort and one small gather/scatter per level); ``"auto"`` (default) takes ``"path"``
  only on a CPU backend when ``cap >= PATH_MIN_RATIO * B``, where it measured faster on 2 CPU
  cores (benchmarks/README.md), and ``"rebuild"`` otherwise (on an H100, rebuilding was never slower
  than patching the path).
  """
  cap = capacity(tree)
  idx = jnp.asarray(idx, jnp.int32).reshape(-1)
  values = jnp.broadcast_to(jnp.asarray(values, jnp.float32).reshape(-1), idx.shape)
  values = jnp.maximum(values, 0.0)
  depth = cap.bit_length() - 1
  if method == "auto":
    on_cpu = jax.default_backend() == "cpu"
    method = "path" if on_cpu and cap >= PATH_MIN_RATIO * idx.shape[0] else "rebuild"
  if method == "rebuild":
    target = _last_wins(cap, idx)
    return SumTree(_levels(leaves(tree).at[target].set(values, mode="drop")))
  if method != "path":
    raise ValueError(f"unknown sum_tree.set method {method!r}")
  target = _last_wins_sorted(cap, idx)
  nodes = tree.nodes.at[cap + target].set(values, mode="drop")  # dropped: cap + cap
  node = jnp.where(target < cap, target + cap, 0)
  for _ in range(depth):
    node = node // 2
    # Every writer of one parent writes the same sum of its (already final) children.
    nodes = nodes.at[node].set(jnp.where(node > 0, nodes[2 * node] + nodes[2 * node + 1], 0.0))
  return SumTree(nodes)


def sample(tree: SumTree, key: jax.Array, n: int) -> jax.Array:
  """Stratified proportional sampling: ``n`` leaf indices, [n] int32, SORTED ascending.

  The total is cut into ``n`` equal strata and one uniform point is drawn in each, then found by
  a descent from the root. Each index has marginal probability ``leaf / total`` once the output
  is randomly permuted, which callers must do before use (sorted starts would bunch similar
  states on neighbouring envs). At every node the descent only enters a child with a positive
  sum, so a zero leaf is never returned even when rounding puts the point at a stratum or tree
  edge. Requires ``total(tree) > 0`` (otherwise the result is meaningless: index ``cap - 1``).
  """
  u = (jnp.arange(n, dtype=jnp.float32) + jax.random.uniform(key, (n,), jnp.float32)) / n
  return find(tree, u * total(tree))


def find(tree: SumTree, u: jax.Array) -> jax.Array:
  """The leaf [...] int32 where the running sum of leaves crosses ``u`` [...] (the descent).

  Goes right when ``u >= left`` and the right child is positive, or when the left child is zero;
  so it only enters subtrees with a positive sum and never ends on a zero leaf (given
  ``total > 0``), whatever rounding does to ``u``. Monotone in ``u``.
  """
  cap = capacity(tree)
  nodes = tree.nodes
  node = jnp.ones(jnp.shape(u), jnp.int32)
  for _ in range(cap.bit_length() - 1):
    left, right = nodes[2 * node], nodes[2 * node + 1]
    go_right = (left <= 0.0) | ((u >= left) & (right > 0.0))
    u = jnp.where(go_right, u - left, u)
    node = 2 * node + go_right.astype(jnp.int32)
  return node - cap
