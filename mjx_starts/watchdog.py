"""A watchdog for the host loop: no compiled chunk may hang silently.

The host waits for each chunk inside `guard(limit_s, what)`. If the chunk has not returned after
`limit_s` seconds, a background thread prints what the host was waiting for, the XLA flags in force,
the devices and the last good checkpoint, and ends the process with exit code `EXIT_CODE`. A hung
XLA program cannot be interrupted from Python, so ending the process is the only way out; the
checkpoints already written stay as they are (each is complete before the next chunk starts).

`limit(first_chunk_s, configured)` is the rule the runner uses: a configured limit applies to every
chunk; without one, the first chunk (which also compiles) may take `FLOOR_S`, and later chunks
max(`FLOOR_S`, `FACTOR` x the first chunk's time).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from typing import Callable, Optional

EXIT_CODE = 4
FLOOR_S = 15 * 60.0
FACTOR = 20.0


def limit(first_chunk_s: Optional[float], configured: Optional[float]) -> float:
  """Seconds the next chunk may take (see the module docstring)."""
  if configured is not None:
    return float(configured)
  if first_chunk_s is None:
    return FLOOR_S
  return max(FLOOR_S, FACTOR * first_chunk_s)


def _devices() -> str:
  try:
    import jax

    return ", ".join(f"{d.platform}:{d.device_kind}" for d in jax.devices())
  except Exception as e:  # noqa: BLE001 - a report must not fail while reporting
    return f"unknown ({type(e).__name__})"


@contextlib.contextmanager
def guard(limit_s: float, what: str, details: Callable[[], str] = lambda: "", exit: Callable[[int], None] = os._exit):
  """Run the body; if it is still running after `limit_s` s, report and end the process.

  `details()` adds lines to the report (e.g. the last checkpoint); `exit` is `os._exit` (tests may
  pass another function).
  """
  finished = threading.Event()

  def watch():
    if finished.wait(limit_s):
      return
    lines = [
      f"watchdog: {what} has not returned after {limit_s:.0f} s; stopping the run.",
      f"  XLA_FLAGS: {os.environ.get('XLA_FLAGS', '(unset)')}",
      f"  devices: {_devices()}",
    ]
    extra = details()
    if extra:
      lines.append(f"  {extra}")
    lines.append(
      "  A compiled program at 0 % CPU is a deadlock inside XLA (see mjx_starts/runtime.py); "
      "a slow one needs a larger `chunk_timeout`."
    )
    sys.stderr.write("\n".join(lines) + "\n")
    sys.stderr.flush()
    exit(EXIT_CODE)

  thread = threading.Thread(target=watch, name="mjx_starts-watchdog", daemon=True)
  thread.start()
  try:
    yield
  finally:
    finished.set()
