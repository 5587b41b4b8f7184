"""Timing compiled JAX calls: the one rule every benchmark of this repo follows.

- `median_seconds(fn, make_args, repeats)`: one warm-up call (it compiles), then `repeats` timed
  calls; each call ends with `jax.block_until_ready` on its output, and the result is the median.
  The median, not the minimum: on a shared machine the best of a few calls reports a moment when
  nobody else ran, the median what a run of that program sees.
- `wall_seconds(fn)`: one call timed end to end (compile included), for the wall-clock of a whole
  run.
- `cpu_name()`: the host CPU's model name, for the machine line a timing is printed with.

Use them to check the speed of your own env inside `lax.scan` (an env can step far slower there than
from a Python loop).
"""

from __future__ import annotations

import platform
import statistics
import time
from typing import Any, Callable

import jax


def median_seconds(fn: Callable[..., Any], make_args: Callable[[], tuple] = tuple, repeats: int = 5) -> float:
  """Median seconds of ``fn(*make_args())`` over ``repeats`` calls, after one untimed warm-up call.

  Args:
    fn: the call to time, usually a jitted function; its output is blocked on.
    make_args: returns the arguments of one call; it runs before each call, outside the timing (its
      result blocked on too), so a call that donates or consumes its inputs gets fresh ones.
    repeats: timed calls (>= 1).

  Returns:
    The median wall seconds of one call.
  """
  if repeats < 1:
    raise ValueError(f"repeats must be >= 1, got {repeats}")
  jax.block_until_ready(fn(*make_args()))
  times = []
  for _ in range(repeats):
    args = jax.block_until_ready(make_args())
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    times.append(time.perf_counter() - start)
  return statistics.median(times)


def wall_seconds(fn: Callable[[], Any]) -> tuple[float, Any]:
  """One call of ``fn()`` timed end to end, compile included, its output blocked on.

  Returns:
    (seconds, output).
  """
  start = time.perf_counter()
  out = jax.block_until_ready(fn())
  return time.perf_counter() - start, out


def cpu_name() -> str:
  """The CPU's model name (``/proc/cpuinfo``; elsewhere `platform.processor()`, or "unknown")."""
  try:
    with open("/proc/cpuinfo") as f:
      for line in f:
        if line.startswith("model name"):
          return line.split(":", 1)[1].strip()
  except OSError:
    pass
  return platform.processor() or "unknown"
