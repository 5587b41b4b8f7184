"""The success-gated ratio (beyond the paper; after reverse curricula's success-gated schedules, Florensa et
al. 2017, RFCL 2024): the share of buffered starts follows how well the agent does from the original starts,
so that a start buffer cannot hold an agent below what it would reach without one.

Two running success rates, each an exponential average over finished training episodes with weight `rate`
per episode: `original` (episodes begun at an original start) and `buffered` (begun at a buffered one), and
a slow average of `original` (weight `rate` / 10) that tells whether original-start success still rises.
The effective ratio is ``ratio * gate``, with

    gate = clip(1 - original / target, 0, 1) * factor

- the first term falls linearly to 0 as original-start success nears `target` (0.9): a task solved from
  its own starts gets no buffered starts, and one that is not gets the configured ratio at first;
- `factor` (starts at 1) shrinks by (1 - rate) per finished buffered episode while the buffered starts are
  mastered (`buffered` >= target) and original-start success is flat (fast - slow average < `rate` / 10),
  and grows back toward 1 at the same pace otherwise: mastering the buffered starts that do not carry over
  is a sign they crowd out the original ones (the failure measured in docs/dial.md).

Pure functions over `GateState`; the restarter updates it at every step from the env's ``success`` metric
(`update`) and scales the ratio by `value` when ``starts.ratio_gate`` is ``success``.
"""

from __future__ import annotations

from typing import Optional

import chex
import jax
import jax.numpy as jnp


@chex.dataclass(frozen=True)
class GateState:
  original: jax.Array  # running success rate of original-start episodes
  original_slow: jax.Array  # the same, averaged 10x more slowly
  buffered: jax.Array  # running success rate of buffered-start episodes
  factor: jax.Array  # the mastery factor in [0, 1]


def init() -> GateState:
  z = jnp.zeros((), jnp.float32)
  return GateState(original=z, original_slow=z, buffered=z, factor=jnp.ones((), jnp.float32))


def _average(mean, done, success, rate):
  """`mean` moved toward the success [N] of the `done` [N] episodes: weight 1 - (1 - rate)^n for n of them."""
  n = done.sum()
  batch = jnp.where(n > 0, (success * done).sum() / jnp.maximum(n, 1), mean)
  return mean + (1.0 - (1.0 - rate) ** n) * (batch - mean)


def update(g: GateState, done, from_buffer, success, *, target: float, rate: float) -> GateState:
  """`g` after one step: `done` [N] bool, `from_buffer` [N] bool (the ended episodes' origin), `success` [N]."""
  done, success = done.astype(jnp.float32), success.astype(jnp.float32)
  buffered = done * from_buffer
  original = done - buffered
  g_orig = _average(g.original, original, success, rate)
  g_slow = _average(g.original_slow, original, success, rate / 10)
  g_buf = _average(g.buffered, buffered, success, rate)
  flat = (g_orig - g_slow) < rate / 10
  keep = (1.0 - rate) ** buffered.sum()
  shrink = (g_buf >= target) & flat
  factor = jnp.where(shrink, g.factor * keep, 1.0 - (1.0 - g.factor) * keep)
  return GateState(original=g_orig, original_slow=g_slow, buffered=g_buf, factor=factor)


def value(g: GateState, *, target: float) -> jax.Array:
  """The gate in [0, 1] that scales the configured ratio."""
  return jnp.clip(1.0 - g.original / target, 0.0, 1.0) * g.factor


def step(g: Optional[GateState], done, from_buffer, success, *, target: float, rate: float) -> Optional[GateState]:
  """`update`, or None without a gate (`g` None)."""
  return None if g is None else update(g, done, from_buffer, success, target=target, rate=rate)


def scaled(g: Optional[GateState], ratio, *, target: float):
  """The ratio in effect: `ratio` scaled by `value`, or `ratio` itself without a gate (`g` None)."""
  if g is None:
    return ratio
  return jnp.asarray(ratio, jnp.float32) * value(g, target=target)


def metrics(g: Optional[GateState], ratio, *, target: float) -> dict:
  """The gated ratio (`start_ratio`) and the gate's success rates and factor; {} without a gate."""
  if g is None:
    return {}
  return {"start_ratio": scaled(g, ratio, target=target), "gate_success_original": g.original,
          "gate_success_buffered": g.buffered, "gate_factor": g.factor}  # fmt: skip
