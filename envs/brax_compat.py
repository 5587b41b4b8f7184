"""Compatibility with the Brax release we pin: a replacement for ``jax.device_put_replicated``.

Brax 0.14's trainers (``ppo.train``, ``sac.train``) call ``jax.device_put_replicated(x, devices)``,
which JAX 0.10 removed. `install` puts `device_put_replicated` in its place when JAX lacks it (never
over JAX's own): one copy of each leaf per device, stacked on a new leading axis and sharded along it,
so shard ``i`` lives on ``devices[i]``. That is what Brax's ``pmap`` and its ``_unpmap`` (which reads
the first addressable shard) expect; a plain ``jnp.stack`` would put the whole stack on one device
and break ``_unpmap`` with several devices. Importing `envs` (or `mjx_starts`) calls `install_on_import`,
so Brax's trainers run on our envs from a user's script as they are: the replacement is installed when
``brax.training`` is imported (before any trainer runs), which keeps importing `envs` free of JAX.
"""

from __future__ import annotations

import sys

from envs import xla_cpu


def device_put_replicated(x, devices):
  """`x` (a pytree) replicated onto `devices`: each leaf [len(devices), ...], shard i on devices[i]."""
  import jax
  import jax.numpy as jnp
  import numpy as np

  devices = list(devices)
  mesh = jax.sharding.Mesh(np.array(devices), ("replica",))
  sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("replica"))

  def one(leaf):
    leaf = jnp.asarray(leaf)
    shards = [jax.device_put(leaf[None], d) for d in devices]
    return jax.make_array_from_single_device_arrays((len(devices),) + leaf.shape, sharding, shards)

  return jax.tree.map(one, x)


def install() -> None:
  """Give JAX `device_put_replicated` if it has none (JAX >= 0.10)."""
  import jax

  if not hasattr(jax, "device_put_replicated"):
    jax.device_put_replicated = device_put_replicated


class _InstallAfter(xla_cpu.WrappedLoader):
  """Runs another loader's `exec_module`, then `install`."""

  def exec_module(self, module):
    self._loader.exec_module(module)
    install()


def install_on_import() -> None:
  """`install` now if Brax's trainers are imported already, else when ``brax.training`` is."""
  if "brax.training" in sys.modules:
    install()
  else:
    xla_cpu.hook_import("brax.training", _InstallAfter)
