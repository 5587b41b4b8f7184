"""Start pools: ready starts that done envs take in order, a few rows redrawn per step (`restarts`).

A `Pool` holds `pool_size` starts: env states with their episodic step `t`, the steps `horizon` they
may run, their `Origin` and whether each is a restored buffered state. `take` hands the next rows to
the envs in a mask, in cursor order; `redraw` writes new starts into the next rows, round-robin from
the `fill` pointer. All functions are pure and shape-static, so they trace inside a `jit`/`vmap`.
"""

from __future__ import annotations

from typing import Any, Optional

import chex
import jax
import jax.numpy as jnp


@chex.dataclass(frozen=True)
class Origin:
  """Where an episode started: the episodic buffer's class/trajectory/step/version of its buffered
  state, or the flat buffer's slot `index` and the buffer's `writes` when it was sampled (`sampled_at`);
  -1 where they do not apply (t0 and sampled_at: 0)."""

  class_id: jax.Array
  traj_id: jax.Array
  t0: jax.Array
  version: jax.Array
  index: jax.Array
  sampled_at: jax.Array

  @staticmethod
  def original(shape) -> "Origin":
    m, z = -jnp.ones(shape, jnp.int32), jnp.zeros(shape, jnp.int32)
    return Origin(class_id=m, traj_id=m, t0=z, version=m, index=m, sampled_at=z)


@chex.dataclass(frozen=True)
class Pool:
  """`pool_size` ready starts: env states with their episodic step, horizon, origin and whether each
  is a restored buffered state (False: an original start)."""

  env: Any
  t: jax.Array
  horizon: jax.Array
  origin: Origin
  buffered: jax.Array  # [pool_size] bool
  cursor: jax.Array  # next unused row (mod pool_size)
  fill: jax.Array  # next row to redraw (mod pool_size), round-robin


def originals(env_states, T: int) -> Pool:
  """A pool of original starts `env_states` [pool_size, ...], each to run the time limit `T`."""
  p = jax.tree.leaves(env_states)[0].shape[0]
  return Pool(
    env=env_states,
    t=jnp.zeros(p, jnp.int32),
    horizon=jnp.full(p, T, jnp.int32),
    origin=Origin.original(p),
    buffered=jnp.zeros(p, bool),
    cursor=jnp.zeros((), jnp.int32),
    fill=jnp.zeros((), jnp.int32),
  )


def take(pool: Pool, mask, buffered_only: bool = False):
  """Rows for the envs in `mask` [N], taken in order from the pool's cursor; returns (rows, pool), rows
  as (env, t, horizon, origin, buffered), each [N, ...].

  With `buffered_only`, rows that hold no buffered state are skipped (the marked rows are taken in
  cursor order, cyclically); the rows' `buffered` flag is False for all only when no row is marked.
  Once every row is marked, both ways take the same rows.
  """
  rank = jnp.cumsum(mask) - 1
  p = pool.buffered.shape[0]
  if buffered_only:
    candidates = (pool.cursor + jnp.arange(p)) % p
    marked = jnp.cumsum(pool.buffered[candidates])
    count = marked[-1]
    pos = jnp.searchsorted(marked, rank % jnp.maximum(count, 1) + 1)  # the (rank+1)-th marked candidate
    rows = candidates[jnp.minimum(pos, p - 1)]
  else:
    rows = (pool.cursor + rank) % p
  picked = jax.tree.map(lambda x: x[rows], (pool.env, pool.t, pool.horizon, pool.origin, pool.buffered))
  return picked, pool.replace(cursor=(pool.cursor + jnp.sum(mask)) % p)


def redraw(pool: Pool, env, t, horizon, origin, buffered: Optional[jax.Array] = None) -> Pool:
  """The pool with its next k rows (round-robin from `fill`) replaced by k new starts [k, ...]; their
  `buffered` flags too where given (else kept), and `fill` advanced by k."""
  k, p = t.shape[0], pool.buffered.shape[0]
  rows = (pool.fill + jnp.arange(k)) % p
  names = ("env", "t", "horizon", "origin") + (() if buffered is None else ("buffered",))
  values = (env, t, horizon, origin) + (() if buffered is None else (buffered,))
  new = {n: jax.tree.map(lambda a, v: a.at[rows].set(v), getattr(pool, n), v) for n, v in zip(names, values)}
  return pool.replace(fill=(pool.fill + k) % p, **new)
