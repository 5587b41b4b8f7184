"""Process setup that every entry point runs first, and the runner's guard for sharded CPU programs.

The XLA:CPU flags and the quiet MJX import live at the ground floor, in `envs.xla_cpu` (its docstring
says which flags and why), so that `envs` needs nothing from this library; this module re-exports them
under the names entry points use (``runtime.configure()``), beside what only the runner needs:

The deadlock that the scheduler flag avoids has a second form with one host device per core: with a
program split over several host devices, each device's part holds a pool thread, and a batched LAPACK
call that splits into pool tasks (jaxlib 0.10's QR, `jnp.linalg.qr`) waits for tasks no free thread
can run, whatever the scheduler (`benchmarks/xla_cpu_hang.py`: 10/10 hung). The Cholesky factorisation
and the triangular solves that MJX runs do not hang so (10/10 finished). `unsafe_lapack` names the
kernels of a lowered program outside those, and the runner keeps such a program on one device (DDPG
on FetchReach, 6 seeds on 2 cores, runs 2.25x faster split: `benchmarks/ddpg_speed.py --one-device-too`).
"""

from __future__ import annotations

import re

from envs.xla_cpu import (
  CPU_DEVICES_ENV,
  CPU_FLAGS,
  DEVICE_COUNT,
  OPT_OUT,
  apply_on_import,
  backend_started,
  configure,
  cpu_devices,
  default_flags,
  jaxlib_version,
  missing_flags,
  quiet_mjx_import,
  warn_if_missing,
  xla_flags,
)

__all__ = [  # re-exported from envs.xla_cpu, under the names the entry points use
  "CPU_DEVICES_ENV",
  "CPU_FLAGS",
  "DEVICE_COUNT",
  "OPT_OUT",
  "apply_on_import",
  "backend_started",
  "configure",
  "cpu_devices",
  "default_flags",
  "jaxlib_version",
  "missing_flags",
  "quiet_mjx_import",
  "warn_if_missing",
  "xla_flags",
  "SHARDING_SAFE_LAPACK",
  "unsafe_lapack",
]

# LAPACK kernels that finished 10/10 with a program split over host devices (`benchmarks/xla_cpu_hang.py`,
# the Cholesky cases; MJX's mass-matrix factorisation and solves). Any other may deadlock there.
SHARDING_SAFE_LAPACK = frozenset(f"lapack_{t}{k}_ffi" for t in "sdcz" for k in ("potrf", "trsm"))


def unsafe_lapack(hlo_text: str) -> list[str]:
  """The LAPACK kernels called in a lowered program's text that may deadlock it when it is split over
  several host devices under jaxlib < 0.11.1 (none from 0.11.1 on, whose LAPACK batches do not block
  pool threads)."""
  version = jaxlib_version()
  if version is not None and version >= (0, 11, 1):
    return []
  return sorted(set(re.findall(r"\b(lapack_\w+)", hlo_text)) - SHARDING_SAFE_LAPACK)
