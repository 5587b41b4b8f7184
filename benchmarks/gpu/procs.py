"""Folders, the call's deadline, child processes and JSON files: what every GPU part shares.

A child runs in its own process group with a timeout and its output in a log, so a part goes on (and
writes its summary) when a child hangs or runs long.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable
NOISY = ("warp", "slow_operation", "Very slow", "****", "settotalmass", "warnings.warn(")


def env_dirs():
  out = os.environ.get("OUT") or os.path.join(ROOT, "runs", "gpu_out")
  work = os.environ.get("WORK") or os.path.join(ROOT, "runs", "gpu")
  state = os.environ.get("STATE") or os.path.join(ROOT, "runs", "gpu_state")
  return out, work, state


def deadline() -> float:
  return float(os.environ.get("DEADLINE") or time.time() + 570)


def left() -> float:
  return deadline() - time.time()


def now_iso() -> str:
  return time.strftime("%Y-%m-%dT%H:%M:%S%z")


# --- child processes ----------------------------------------------------------------------------------
def run_cmd(cmd: list, log_path: str, timeout: float, env: dict | None = None, echo: bool = True) -> dict:
  """Run `cmd` (its own process group) with its output appended to `log_path` and echoed (noise dropped);
  after `timeout` s the group gets SIGTERM, then SIGKILL. Returns rc, timed_out, wall_s and the command."""
  record = {"cmd": " ".join(cmd), "timeout_s": round(timeout, 1)}
  if timeout < 5:
    print(f"[gpu] skipped (only {timeout:.0f} s left): {record['cmd']}", flush=True)
    return {**record, "rc": None, "skipped": True, "timed_out": False, "wall_s": 0.0}
  print(f"[gpu] {now_iso()} $ {record['cmd']}  (timeout {timeout:.0f} s)", flush=True)
  t0 = time.time()
  timed_out = threading.Event()
  with open(log_path, "ab") as log:
    log.write(f"\n$ {record['cmd']}\n".encode())
    log.flush()
    proc = subprocess.Popen(
      cmd,
      cwd=ROOT,
      env={**os.environ, **(env or {})},
      stdout=subprocess.PIPE,
      stderr=subprocess.STDOUT,
      start_new_session=True,
    )

    def stop():
      timed_out.set()
      for sig, wait in ((signal.SIGTERM, 15), (signal.SIGKILL, 5)):
        try:
          os.killpg(proc.pid, sig)
        except ProcessLookupError:
          return
        try:
          proc.wait(wait)
          return
        except subprocess.TimeoutExpired:
          continue

    timer = threading.Timer(timeout, stop)
    timer.start()
    try:
      for line in proc.stdout:
        log.write(line)
        log.flush()
        text = line.decode(errors="replace")
        if echo and text.strip() and not any(n in text for n in NOISY):
          sys.stdout.write(text)
          sys.stdout.flush()
      proc.wait()
    finally:
      timer.cancel()
  wall = time.time() - t0
  rc = proc.returncode
  if timed_out.is_set():
    print(f"[gpu] timed out after {wall:.0f} s: {record['cmd']}", flush=True)
  return {**record, "rc": rc, "timed_out": timed_out.is_set(), "wall_s": round(wall, 1)}


def tail(path: str, n: int = 40) -> list:
  if not os.path.exists(path):
    return []
  with open(path, errors="replace") as f:
    lines = [l.rstrip("\n") for l in f if l.strip() and not any(x in l for x in NOISY)]
  return lines[-n:]


def read_json(path: str, default=None):
  try:
    with open(path) as f:
      return json.load(f)
  except (OSError, ValueError):
    return default


def write_json(path: str, obj):
  os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
  with open(path + ".tmp", "w") as f:
    json.dump(obj, f, indent=1, default=str)
  os.replace(path + ".tmp", path)
