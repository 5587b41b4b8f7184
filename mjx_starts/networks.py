"""Flax networks of the agents: MLPs, PPO's policies and value net, DDPG's actor and critic."""

from __future__ import annotations

import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

ACTIVATIONS = ("tanh", "swish", "relu")
KERNEL_INITS = ("orthogonal", "lecun_uniform")


def orthogonal(scale: float = 1.0):
  """Orthogonal kernel initialiser (as OpenAI Baselines' PPO uses), computed without LAPACK.

  Draws a Gaussian matrix and orthonormalises its columns by Gram-Schmidt, run twice for float32
  accuracy, inside a `fori_loop`: the same distribution as a QR with the signs of R's diagonal made
  positive (flax's `orthogonal`), but no QR custom call, whose batched form under `vmap` deadlocked
  XLA:CPU with jaxlib 0.10 (see mjx_starts/runtime.py).
  """

  def init(key, shape, dtype=jnp.float32):
    rows, cols = math.prod(shape[:-1]), shape[-1]
    n, m = max(rows, cols), min(rows, cols)
    q = _orthonormal_columns(jax.random.normal(key, (n, m), jnp.float32))
    q = q if rows >= cols else q.T
    return (scale * q).reshape(shape).astype(dtype)

  return init


def _orthonormal_columns(a):
  """Columns of `a` [n, m] (n >= m) made orthonormal, in order (Gram-Schmidt, two passes)."""

  def column(j, q):
    v = a[:, j]
    for _ in range(2):
      v = v - q @ (q.T @ v)  # columns >= j of q are still zero
    return q.at[:, j].set(v / jnp.linalg.norm(v))

  return jax.lax.fori_loop(0, a.shape[1], column, jnp.zeros_like(a))


class MLP(nn.Module):
  """`hidden` dense layers with `activation` (optionally layer-normed), then a linear output layer.

  `kernel_init` ``orthogonal``: orthogonal weights, gain sqrt(2) in the hidden layers and `out_scale`
  in the output layer (Baselines); ``lecun_uniform``: LeCun-uniform everywhere (Brax), `out_scale`
  unused.
  """

  hidden: Sequence[int]
  out: int
  activation: str = "tanh"
  layer_norm: bool = False
  out_scale: float = 1.0
  kernel_init: str = "orthogonal"

  @nn.compact
  def __call__(self, x):
    act = getattr(nn, self.activation)
    if self.kernel_init == "orthogonal":
      hidden_init, out_init = orthogonal(math.sqrt(2.0)), orthogonal(self.out_scale)
    else:
      hidden_init = out_init = nn.initializers.lecun_uniform()
    for h in self.hidden:
      x = nn.Dense(h, kernel_init=hidden_init)(x)
      if self.layer_norm:
        x = nn.LayerNorm()(x)
      x = act(x)
    return nn.Dense(self.out, kernel_init=out_init)(x)


class GaussianPolicy(nn.Module):
  """Mean from an MLP, log standard deviation a free parameter (state-independent), as Baselines' PPO.

  Returns (loc, scale), both [..., action_size].
  """

  hidden: Sequence[int]
  action_size: int
  init_log_std: float = 0.0
  activation: str = "tanh"
  kernel_init: str = "orthogonal"

  @nn.compact
  def __call__(self, obs):
    mean = MLP(self.hidden, self.action_size, self.activation, out_scale=0.01, kernel_init=self.kernel_init)(obs)
    log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
    return mean, jnp.broadcast_to(jnp.exp(log_std), mean.shape)


class StateDependentPolicy(nn.Module):
  """Loc and scale both from one MLP, ``scale = softplus(raw) + min_std`` (Brax PPO's policy head).

  Returns (loc, scale), both [..., action_size].
  """

  hidden: Sequence[int]
  action_size: int
  activation: str = "swish"
  kernel_init: str = "lecun_uniform"
  min_std: float = 1e-3

  @nn.compact
  def __call__(self, obs):
    out = MLP(self.hidden, 2 * self.action_size, self.activation, out_scale=0.01, kernel_init=self.kernel_init)(obs)
    loc, raw_scale = jnp.split(out, 2, axis=-1)
    return loc, nn.softplus(raw_scale) + self.min_std


class Value(nn.Module):
  hidden: Sequence[int]
  activation: str = "tanh"
  kernel_init: str = "orthogonal"

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden, 1, self.activation, out_scale=1.0, kernel_init=self.kernel_init)(obs)[..., 0]


class Actor(nn.Module):
  """DDPG actor: tanh-bounded actions; layer norm so parameter noise perturbs it evenly (Plappert 2018)."""

  hidden: Sequence[int]
  action_size: int

  @nn.compact
  def __call__(self, obs):
    return jnp.tanh(MLP(self.hidden, self.action_size, activation="relu", layer_norm=True, out_scale=0.01)(obs))


class Critic(nn.Module):
  """DDPG critic: the action enters at the second hidden layer (paper 5.1)."""

  hidden: Sequence[int]

  @nn.compact
  def __call__(self, obs, action):
    x = nn.relu(nn.Dense(self.hidden[0])(obs))
    x = jnp.concatenate([x, action], axis=-1)
    return MLP(self.hidden[1:], 1, activation="relu")(x)[..., 0]
