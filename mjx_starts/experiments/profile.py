"""Where a compiled call's device time goes: `jax.profiler` traces read back in-process, no TensorBoard.

`device_profile(fn, calls)` runs ``fn()`` `calls` times under `jax.profiler.trace` and reads the trace
with `jax.profiler.ProfileData`: on a GPU, the kernels and copies of the device planes' stream lines,
grouped by the HLO instruction that launched them (the ``hlo_op`` stat; the kernel name without one);
on the CPU, the thunks of the host plane that carry an ``hlo_op`` (nested there: a ``while`` thunk's time
includes its body's, so the busy seconds count a loop twice). Per group: the summed duration, the
number of events and the module. Also per call: the wall seconds, the device-busy seconds (the events'
summed durations; on a GPU below the wall when the call waits on the host, e.g. a data-dependent
``while`` loop that copies its condition back every round) and the events per call (on a GPU, roughly
kernel launches).

Map an ``hlo_op`` back to the JAX code that made it with the optimized HLO (``XLA_FLAGS=--xla_dump_to=DIR``
or ``compiled.as_text()``): the instruction's ``metadata={op_name=...}`` names the traced function.
"""

from __future__ import annotations

import collections
import glob
import os
import re
import tempfile
import time
from typing import Any, Callable

import jax


def _stats(event) -> dict:
  try:
    return dict(event.stats)
  except Exception:  # a stat whose value the reader cannot convert
    return {}


def _device_events(planes):
  """(plane name, line name, event) of the events that device time is made of."""
  planes = list(planes)  # ProfileData.planes iterates once
  gpu = [p for p in planes if p.name.startswith("/device:")]
  for plane in gpu:
    for line in plane.lines:
      # a GPU plane also has summary lines ("XLA Modules", "XLA Ops", "Steps") over the stream lines
      if line.name.startswith("Stream") or line.name.startswith("TPU"):
        for e in line.events:
          yield plane.name, line.name, e
  if gpu:
    return
  for plane in planes:
    if plane.name.startswith("/host:CPU"):
      for line in plane.lines:
        for e in line.events:
          if "hlo_op" in _stats(e):
            yield plane.name, line.name, e


def summarize(profile_data, calls: int, wall_s: float, top: int = 40) -> dict:
  """The summary of `device_profile` from a `jax.profiler.ProfileData` of `calls` calls."""
  groups = collections.defaultdict(lambda: [0.0, 0, ""])
  busy, events, lines = 0.0, 0, set()
  for plane, line, e in _device_events(profile_data.planes):
    st = _stats(e)
    name = str(st.get("hlo_op") or e.name)[:120]
    g = groups[name]
    g[0] += e.duration_ns * 1e-9
    g[1] += 1
    g[2] = str(st.get("hlo_module", g[2]))[:80]
    busy += e.duration_ns * 1e-9
    events += 1
    lines.add(f"{plane} {line}")
  ranked = sorted(groups.items(), key=lambda kv: -kv[1][0])
  return {
    "calls": calls,
    "wall_s_per_call": wall_s / calls,
    "busy_s_per_call": busy / calls,
    "events_per_call": events / calls,
    "lines": sorted(lines),
    "top": [
      {
        "op": name,
        "s_per_call": s / calls,
        "events_per_call": n / calls,
        "share_of_busy": s / busy if busy else 0.0,
        "module": mod,
      }
      for name, (s, n, mod) in ranked[:top]
    ],  # fmt: skip
  }


def device_profile(fn: Callable[[], Any], calls: int = 3, top: int = 40, trace_dir: str | None = None) -> dict:
  """``fn()`` (compiled already: call it once before) run `calls` times under the profiler; the summary
  (see the module docstring). `trace_dir` keeps the raw trace (``*.xplane.pb``) there."""
  from jax.profiler import ProfileData

  owned = trace_dir is None
  trace_dir = tempfile.mkdtemp(prefix="profile_") if owned else trace_dir
  with jax.profiler.trace(trace_dir):
    t0 = time.perf_counter()
    for _ in range(calls):
      jax.block_until_ready(fn())
    wall = time.perf_counter() - t0
  path = max(glob.glob(os.path.join(trace_dir, "**", "*.xplane.pb"), recursive=True), key=os.path.getmtime)
  out = summarize(ProfileData.from_file(path), calls, wall, top)
  out["trace"] = None if owned else path
  return out


def format_summary(name: str, s: dict, rows: int = 25) -> str:
  """A few lines of text for a `device_profile` summary."""
  head = (
    f"{name}: {s['wall_s_per_call'] * 1e3:.1f} ms a call, device busy {s['busy_s_per_call'] * 1e3:.1f} ms, "
    f"{s['events_per_call']:.0f} events a call"
  )
  body = [
    f"  {t['s_per_call'] * 1e3:8.2f} ms {t['share_of_busy']:6.1%} {t['events_per_call']:8.1f}x  {t['op']}"
    + (f"  <- {t['source'][-150:]}" if t.get("source") else "")
    for t in s["top"][:rows]
  ]
  return "\n".join([head] + body)


_INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+) = .*?metadata=\{([^}]*)\}")
_META = re.compile(r'(op_name|source_file|source_line)=("[^"]*"|\d+)')


def attach_sources(summary: dict, hlo_text: str) -> dict:
  """`summary` (of `device_profile`) with each top entry's JAX source from the optimized HLO `hlo_text`
  (``compiled.as_text()``): ``source`` = the instruction's op_name and file:line where the HLO has them."""
  meta = {}
  for line in hlo_text.splitlines():
    m = _INSTRUCTION.match(line)
    if m:
      fields = {k: v.strip('"') for k, v in _META.findall(m.group(2))}
      where = os.path.basename(fields.get("source_file", ""))
      meta[m.group(1)] = f"{fields.get('op_name', '')} ({where}:{fields.get('source_line', '')})"
  for t in summary["top"]:
    t["source"] = meta.get(t["op"], "")
  return summary
