"""PPO's action distributions over pre-squash ("raw") actions, as namespaces of pure functions.

All are a diagonal normal N(loc, scale) over raw actions; they differ in how a raw action becomes an
env action and so in what their density and entropy are:

- ``gaussian``: the raw action is clipped to [-1, 1] before the env sees it. Density and entropy are
  the normal's; clipping is ignored, so a growing scale raises the entropy without bound while the
  clipped actions stop depending on it.
- ``gaussian_raw``: the same normal, but the env gets the raw action unclipped, as OpenAI Baselines'
  PPO hands it to Gym (openai/baselines#121: the agent does not clip; MuJoCo clamps ``ctrl`` while
  the reward sees the raw action). Every env here clamps its action itself, so the physics is the
  same as ``gaussian``'s; what differs is a reward that charges the action (Thrower's torque cost):
  charged on the raw action, a large scale costs ``ctrl_cost * (loc^2 + scale^2)`` per dimension, so
  an entropy bonus no longer grows the scale for free.
- ``tanh_normal``: the action is ``tanh(raw)`` (Haarnoja et al. 2018; Brax PPO's default). The
  log-density carries the change of variables, ``log p(a) = log N(raw) - sum log(1 - tanh(raw)^2)``,
  and the entropy is the normal's plus ``E[log(1 - tanh(raw)^2)]``, estimated from one sample: it is
  at most ``log 2`` per action dimension in expectation, so an entropy bonus cannot push the scale up
  forever.

Shapes: ``loc``, ``scale`` and raw actions are ``[..., action_size]``; log-probabilities and
entropies ``[...]``.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

NAMES = ("gaussian", "gaussian_raw", "tanh_normal")


class Distribution(NamedTuple):
  sample: Callable  # sample(loc, scale, key) -> raw
  log_prob: Callable  # log_prob(loc, scale, raw) -> log-density of the env action made from raw
  entropy: Callable  # entropy(loc, scale, key) -> entropy of the env action (an estimate for tanh)
  squash: Callable  # squash(raw) -> env action (in [-1, 1] except for gaussian_raw)
  mode: Callable  # mode(loc) -> deterministic env action


def normal_log_prob(loc, scale, x):
  return jnp.sum(-0.5 * jnp.square((x - loc) / scale) - jnp.log(scale) - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def normal_entropy(scale):
  return jnp.sum(jnp.log(scale) + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)


def tanh_log_det(x):
  """``log |d tanh(x) / dx| = log(1 - tanh(x)^2)``, per dimension, stable for large |x|."""
  return 2.0 * (jnp.log(2.0) - x - jax.nn.softplus(-2.0 * x))


def _sample(loc, scale, key):
  return loc + scale * jax.random.normal(key, loc.shape)


def _clip(x):
  return jnp.clip(x, -1.0, 1.0)


gaussian = Distribution(
  sample=_sample,
  log_prob=normal_log_prob,
  entropy=lambda loc, scale, key: normal_entropy(jnp.broadcast_to(scale, loc.shape)),
  squash=_clip,
  mode=_clip,
)

gaussian_raw = gaussian._replace(squash=lambda x: x, mode=lambda x: x)

tanh_normal = Distribution(
  sample=_sample,
  log_prob=lambda loc, scale, raw: normal_log_prob(loc, scale, raw) - jnp.sum(tanh_log_det(raw), axis=-1),
  entropy=lambda loc, scale, key: normal_entropy(scale) + jnp.sum(tanh_log_det(_sample(loc, scale, key)), axis=-1),
  squash=jnp.tanh,
  mode=jnp.tanh,
)


def get(name: str) -> Distribution:
  if name not in NAMES:
    raise ValueError(f"distribution: got {name!r}; allowed: {', '.join(NAMES)}")
  return {"gaussian": gaussian, "gaussian_raw": gaussian_raw, "tanh_normal": tanh_normal}[name]
