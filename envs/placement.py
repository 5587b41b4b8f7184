"""Where an env's MJX model lives: this process's first device.

`mjx.put_model` without a device picks `jax.devices()[0]`, the first device of *all* processes. Under
`jax.distributed` that is process 0's device, which no other process can read, so every program of theirs
that closes over the model fails to lower ("Closing over jax.Array that spans non-addressable devices").
`put_model` places it on `jax.local_devices()[0]` instead: the same device in one process, this process's
own in several (a program sharded over a global mesh then copies the constant to each device, as jit
does with any closed-over array).
"""

import jax
from mujoco import mjx


def put_model(mj_model) -> mjx.Model:
  """`mjx.put_model` onto this process's first device."""
  return mjx.put_model(mj_model, device=jax.local_devices()[0])
