"""Flax networks of the agents: MLPs, PPO's Gaussian policy and value net, DDPG's actor and critic."""
from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax.numpy as jnp


class MLP(nn.Module):
  """`hidden` dense layers with `activation` (optionally layer-normed), then a linear output layer."""

  hidden: Sequence[int]
  out: int
  activation: str = "tanh"
  layer_norm: bool = False
  out_scale: float = 1.0

  @nn.compact
  def __call__(self, x):
    act = getattr(nn, self.activation)
    for h in self.hidden:
      x = nn.Dense(h, kernel_init=nn.initializers.orthogonal(jnp.sqrt(2.0)))(x)
      if self.layer_norm:
        x = nn.LayerNorm()(x)
      x = act(x)
    return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


class GaussianPolicy(nn.Module):
  """Mean from an MLP, log standard deviation a free parameter (state-independent), as Baselines' PPO."""

  hidden: Sequence[int]
  action_size: int
  init_log_std: float = 0.0

  @nn.compact
  def __call__(self, obs):
    mean = MLP(self.hidden, self.action_size, out_scale=0.01)(obs)
    log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
    return mean, jnp.broadcast_to(log_std, mean.shape)


class Value(nn.Module):
  hidden: Sequence[int]

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden, 1, out_scale=1.0)(obs)[..., 0]


def gaussian_log_prob(x, mean, log_std):
  return jnp.sum(-0.5 * ((x - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def gaussian_entropy(log_std):
  return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)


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
