"""mjx_starts: prioritized starting states for RL over batched MuJoCo MJX (Tavakoli et al.).

Import the pieces you need: ``from mjx_starts import sum_tree, buffers, snapshot, restarts``.
Importing the package sets the XLA:CPU flags when JAX has not started yet and keeps MJX's import quiet
(`envs.xla_cpu`, re-exported by `mjx_starts.runtime`), and gives JAX the ``device_put_replicated`` that
Brax's trainers call (`envs.brax_compat`).
"""

from importlib import metadata as _metadata

from mjx_starts import runtime as _runtime

_runtime.apply_on_import()

from envs import brax_compat as _brax_compat  # noqa: E402  (after the XLA flags)

_brax_compat.install_on_import()  # Brax 0.14's trainers call jax.device_put_replicated, which JAX 0.10 removed

try:
  __version__ = _metadata.version("mjx_starts")
except _metadata.PackageNotFoundError:  # run from a source tree that was never installed
  __version__ = "unknown"
