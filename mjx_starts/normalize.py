"""Running observation statistics (parallel Welford), as pure functions over a small state."""

from __future__ import annotations

from typing import Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp

CLIP = 10.0  # normalised observations are clipped to [-CLIP, CLIP], as OpenAI Baselines


@chex.dataclass(frozen=True)
class Stats:
  mean: jax.Array
  var: jax.Array
  count: jax.Array


def init(size: int) -> Stats:
  # count is strongly typed, as a restored one is, so a resumed run reuses the compiled chunk.
  return Stats(mean=jnp.zeros(size), var=jnp.ones(size), count=jnp.asarray(1e-4, jnp.float32))


def update(stats: Stats, x: jax.Array) -> Stats:
  """Fold a batch `x` [..., size] into the statistics."""
  x = x.reshape(-1, x.shape[-1])
  n = x.shape[0]
  mean, var = jnp.mean(x, 0), jnp.var(x, 0)
  total = stats.count + n
  delta = mean - stats.mean
  new_mean = stats.mean + delta * n / total
  m2 = stats.var * stats.count + var * n + delta**2 * stats.count * n / total
  return Stats(mean=new_mean, var=m2 / total, count=total)


def apply(stats: Stats, x: jax.Array, enabled: bool = True, clip: float = CLIP, std_floor: float = 0.0) -> jax.Array:
  """``clip((x - mean) / std, -clip, clip)`` with ``std = sqrt(var + 1e-8)``, or, given `std_floor`
  > 0, ``std = max(sqrt(var), std_floor)`` (Baselines' DDPG: floor 0.1, clip 5); `x` unchanged when
  not `enabled`."""
  if not enabled:
    return x
  std = jnp.maximum(jnp.sqrt(stats.var), std_floor) if std_floor > 0 else jnp.sqrt(stats.var + 1e-8)
  return jnp.clip((x - stats.mean) / std, -clip, clip)


class Normalizer(NamedTuple):
  """`apply` and `update` with an agent's ``normalize_obs`` switch bound (see `make`)."""

  apply: Callable[[Stats, jax.Array], jax.Array]
  update: Callable[[Stats, jax.Array], Stats]


def make(enabled: bool, clip: float = CLIP, std_floor: float = 0.0) -> Normalizer:
  """``apply(stats, obs)``: normalised and clipped obs (`apply`'s `clip`, `std_floor`), or obs as
  given when not ``enabled``; ``update(stats, x)``: `update`, or the statistics unchanged when not
  ``enabled``."""

  def apply_bound(stats: Stats, obs: jax.Array) -> jax.Array:
    return apply(stats, obs, enabled, clip, std_floor)

  def update_bound(stats: Stats, x: jax.Array) -> Stats:
    return update(stats, x) if enabled else stats

  return Normalizer(apply=apply_bound, update=update_bound)
