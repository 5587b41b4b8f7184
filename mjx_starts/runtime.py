"""Process setup that every entry point runs first: the XLA:CPU flags, and a quiet MJX import.

`configure()` must run before JAX creates its CPU backend (the first computation), so `train.py`,
`python -m mjx_starts.reproduce`, the benchmarks, `envs.render` and the test suite call it before
anything else. The flags, and why (measured on 2-core x86 machines, jaxlib 0.10.2):

- ``--xla_cpu_use_fusion_emitters=false``: vmapped MJX kinematics on XLA:CPU is ~10x slower per
  level of the body tree with the fusion emitters on.
- ``--xla_cpu_enable_concurrency_optimized_scheduler=false``: avoids a deadlock. jaxlib 0.10's LAPACK
  kernels (the Cholesky factorisation MJX runs in every step, the QR of orthogonal initialisers)
  split a batched call into tasks on XLA's intra-op thread pool and block the calling pool thread
  until those tasks finish. The pool has one thread per core. When the concurrency-optimised
  scheduler lets as many independent LAPACK calls run at once as the pool has threads (two on a
  2-core machine, as soon as a program is vmapped over two or more runs), every pool thread waits
  for tasks queued behind it and the program never finishes, at 0 % CPU. The default scheduler
  orders the program for memory and reuses buffers, which serialises these calls.
  `benchmarks/xla_cpu_hang.py` reproduces it in seconds and shows the native stacks; jaxlib 0.11.1+
  (the GPU machine's 0.11.2) no longer parallelises LAPACK batches this way.

A user's own ``XLA_FLAGS`` win: a flag already set there is left as it is. Both flags only affect the
CPU backend, so they are set on GPU machines too (where JAX's CPU client still exists).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys

CPU_FLAGS = {
  "xla_cpu_use_fusion_emitters": "false",
  "xla_cpu_enable_concurrency_optimized_scheduler": "false",
}


def xla_flags(existing: str = "", extra: dict | None = None) -> str:
  """`existing` XLA_FLAGS plus our CPU flags (and `extra`) that it does not set already."""
  flags = existing.split()
  named = {f.lstrip("-").split("=", 1)[0] for f in flags}
  for name, value in {**CPU_FLAGS, **(extra or {})}.items():
    if name not in named:
      flags.append(f"--{name}={value}")
  return " ".join(flags)


def configure(extra: dict | None = None) -> str:
  """Set ``XLA_FLAGS`` for this process (before JAX starts its backend) and import MJX quietly.

  Returns the flags in force. XLA reads them once per process, when JAX creates its first backend;
  after that a change has no effect.
  """
  os.environ["XLA_FLAGS"] = xla_flags(os.environ.get("XLA_FLAGS", ""), extra)
  _import_mjx_quietly()
  return os.environ["XLA_FLAGS"]


# MJX's optional Warp backend (GPU-only, not used here) prints these two lines when Warp is not
# installed; anything else it prints on import is passed through.
_WARP_ABSENT = ("Failed to import warp: No module named 'warp'", "Failed to import mujoco_warp: No module named 'warp'")


def _import_mjx_quietly():
  if "mujoco.mjx" in sys.modules:
    return
  out = io.StringIO()
  with contextlib.redirect_stdout(out):
    import mujoco.mjx  # noqa: F401
  for line in out.getvalue().splitlines():
    if line.strip() not in _WARP_ABSENT:
      print(line)
