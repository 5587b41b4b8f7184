"""Flax networks of the agents: MLPs, PPO's policies and value net, DDPG's actor and critic."""

from __future__ import annotations

import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

ACTIVATIONS = ("tanh", "swish", "relu")
KERNEL_INITS = ("orthogonal", "lecun_uniform", "fan_in_uniform", "glorot_uniform")


def symmetric_uniform(limit: float):
  """Kernel initialiser U(-limit, limit) (Lillicrap et al. 2016's output layers: limit 3e-3)."""

  def init(key, shape, dtype=jnp.float32):
    return jax.random.uniform(key, shape, dtype, -limit, limit)

  return init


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


def dense(
  features: int, x, kernel_init: str, role: str = "hidden", out_scale: float = 1.0, out_uniform: float = 0.0, name=None
):
  """`nn.Dense(features, name=name)(x)`, called inside a compact module, initialised as `kernel_init` says
  for the layer's `role`: the one place that maps an init name to flax initialisers.

  Roles: ``hidden`` (orthogonal: gain sqrt(2)); ``output`` (orthogonal: gain `out_scale`; `out_uniform` > 0
  replaces the kernel init by U(-out_uniform, out_uniform)); ``input``, the critic's observation layer: as
  ``hidden``, except that under ``orthogonal`` and ``lecun_uniform`` it has flax's default LeCun-normal
  kernel (as it always had: the pinned runs of the paper's DDPG start from it). Biases start at zero except
  under ``fan_in_uniform`` (PyTorch's U(+-1/sqrt(fan_in)) for weights and biases).
  """
  limit = 1.0 / math.sqrt(x.shape[-1])
  bias = nn.initializers.zeros_init()
  if kernel_init == "fan_in_uniform":
    kernel = bias = symmetric_uniform(limit)
  elif kernel_init == "glorot_uniform":
    kernel = nn.initializers.glorot_uniform()
  elif role == "input":
    kernel = nn.initializers.lecun_normal()
  elif kernel_init == "orthogonal":
    kernel = orthogonal(out_scale if role == "output" else math.sqrt(2.0))
  else:
    kernel = nn.initializers.lecun_uniform()
  if role == "output" and out_uniform > 0:
    kernel = symmetric_uniform(out_uniform)
  return nn.Dense(features, kernel_init=kernel, bias_init=bias, name=name)(x)


class MLP(nn.Module):
  """`hidden` dense layers with `activation` (optionally layer-normed), then a linear output layer.

  `kernel_init` ``orthogonal``: orthogonal weights, gain sqrt(2) in the hidden layers and `out_scale`
  in the output layer (Baselines); ``lecun_uniform``: LeCun-uniform everywhere (Brax), `out_scale`
  unused; ``fan_in_uniform``: weights and biases U(-1/sqrt(fan_in), 1/sqrt(fan_in)) everywhere (PyTorch's
  `nn.Linear` default, so Stable-Baselines3's networks); ``glorot_uniform``: Glorot-uniform weights, zero
  biases everywhere (TensorFlow's `dense` default, so OpenAI Baselines' DDPG). `out_uniform` (> 0): the output kernel
  U(-out_uniform, out_uniform) instead, whatever `kernel_init` says. The dense layers are named
  ``Dense_0`` ... ``Dense_<len(hidden)>`` (the output layer last), so that code may find them by name.
  """

  hidden: Sequence[int]
  out: int
  activation: str = "tanh"
  layer_norm: bool = False
  out_scale: float = 1.0
  kernel_init: str = "orthogonal"
  out_uniform: float = 0.0

  @nn.compact
  def __call__(self, x):
    act = getattr(nn, self.activation)
    for i, h in enumerate(self.hidden):
      x = dense(h, x, self.kernel_init, "hidden", name=layer_name(i))
      if self.layer_norm:
        x = nn.LayerNorm()(x)
      x = act(x)
    return dense(
      self.out, x, self.kernel_init, "output", self.out_scale, self.out_uniform, layer_name(len(self.hidden))
    )


def layer_name(i: int) -> str:
  """The name of an MLP's `i`-th dense layer (its output layer is the last)."""
  return f"Dense_{i}"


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
  """DDPG actor: tanh-bounded actions, ReLU hidden layers.

  `layer_norm` (default on) so parameter noise perturbs it evenly (Plappert et al. 2018). Output
  layer: orthogonal with gain 0.01 (`out_init="default"`) or U(-3e-3, 3e-3) (``"uniform"``,
  Lillicrap et al. 2016 and Baselines).
  """

  hidden: Sequence[int]
  action_size: int
  layer_norm: bool = True
  out_init: str = "default"
  kernel_init: str = "orthogonal"

  @nn.compact
  def __call__(self, obs):
    uniform = 3e-3 if self.out_init == "uniform" else 0.0
    mlp = MLP(self.hidden, self.action_size, "relu", self.layer_norm, 0.01, self.kernel_init, uniform)
    return jnp.tanh(mlp(obs))


class Critic(nn.Module):
  """DDPG critic: the action enters at the second hidden layer (paper 5.1), or with the observation at
  the input (``action_layer=0``, Stable-Baselines3's critic).

  `layer_norm` on every hidden layer (Baselines with parameter noise); output layer orthogonal with
  gain 1 (``"default"``: initial Q std ~0.5 on normalised inputs) or U(-3e-3, 3e-3) (``"uniform"``:
  Q ~0 at the start, so the actor does not begin by following a random dQ/da). Layers: the observation
  layer ``Dense_0`` (with ``action_layer=1``), then an `MLP` ``MLP_0`` over the rest.
  """

  hidden: Sequence[int]
  layer_norm: bool = False
  out_init: str = "default"
  kernel_init: str = "orthogonal"
  action_layer: int = 1

  @nn.compact
  def __call__(self, obs, action):
    uniform = 3e-3 if self.out_init == "uniform" else 0.0
    rest = self.hidden if self.action_layer == 0 else self.hidden[1:]
    mlp = MLP(rest, 1, "relu", self.layer_norm, 1.0, self.kernel_init, uniform, name="MLP_0")
    if self.action_layer == 0:
      return mlp(jnp.concatenate([obs, action], axis=-1))[..., 0]
    x = dense(self.hidden[0], obs, self.kernel_init, "input", name=layer_name(0))
    if self.layer_norm:
      x = nn.LayerNorm()(x)
    return mlp(jnp.concatenate([nn.relu(x), action], axis=-1))[..., 0]

  def hidden_kernels(self, params) -> list:
    """The kernels of the hidden layers in `params` (this critic's variables; not the output layer's),
    e.g. for an L2 penalty; leaves may carry leading axes (stacked twin critics)."""
    p = params["params"]
    if self.action_layer == 0:
      return [p["MLP_0"][layer_name(i)]["kernel"] for i in range(len(self.hidden))]
    return [p[layer_name(0)]["kernel"]] + [p["MLP_0"][layer_name(i)]["kernel"] for i in range(len(self.hidden) - 1)]
