"""One gradient step, written once (Brax's `gradients.gradient_update_fn`): what PPO's minibatches and
DDPG's critic and actor steps share."""

from __future__ import annotations

from typing import Any, Callable

import jax
import optax


def gradient_step(loss_fn: Callable, optimizer: optax.GradientTransformation, params, opt_state, *args: Any):
  """One step of `optimizer` on ``loss_fn(params, *args) -> (loss, aux)``: (params, opt_state, loss, aux)."""
  (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, *args)
  updates, opt_state = optimizer.update(grads, opt_state, params)
  return optax.apply_updates(params, updates), opt_state, loss, aux
