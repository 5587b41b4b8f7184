"""Reproduce the XLA:CPU deadlock of jaxlib 0.10 in seconds, and show which flags avoid it.

    python benchmarks/xla_cpu_hang.py            # each case in a child process, a table of results
    python benchmarks/xla_cpu_hang.py --stacks   # also the native stacks of a hung child (needs gdb)

The program: eight independent QR factorisations, vmapped over a batch (as `jax.vmap` over seeds
makes of an orthogonal initialiser). jaxlib 0.10's LAPACK kernels split a batched call into tasks on
XLA's intra-op pool (one thread per core) and block the calling pool thread until they finish; when
the concurrency-optimised scheduler runs as many such calls at once as the pool has threads, each
thread waits for tasks queued behind the others, and the program never returns, at 0 % CPU. A child
counts as hung when it uses no CPU time for `--idle` seconds. The case `no-lapack` runs the same
program with our LAPACK-free orthogonalisation (`mjx_starts.networks.orthogonal`).
Seen on 2-core x86 machines (Intel Xeon with AVX-512 and AMD EPYC), jaxlib 0.10.2: see
benchmarks/README.md, "XLA:CPU deadlock".
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

CHILD = r"""
import sys, time
import jax, jax.numpy as jnp
from mjx_starts.networks import orthogonal
lapack = sys.argv[1].startswith("lapack")
chol = "cholesky" in sys.argv[1]  # MJX's factorisation of the mass matrix (potrf + trsm) instead of a QR
sharded = sys.argv[1].endswith("sharded")  # the outer batch split over every host device, as runner.py does

def program(key):
  total = 0.0
  for i, k in enumerate(jax.random.split(key, 8)):
    if chol:
      a = jax.random.normal(k, (32, 32))
      m = a @ a.T + 32 * jnp.eye(32)
      total += jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(m), jnp.ones(32)).sum()
    elif lapack:
      total += jnp.linalg.qr(jax.random.normal(k, (32 + i, 32)))[0].sum()
    else:
      total += orthogonal()(k, (32 + i, 32)).sum()
  return total

f = jax.jit(jax.vmap(jax.vmap(program)))
n = len(jax.devices()) if sharded else 1
keys = jax.random.split(jax.random.PRNGKey(0), 16 * n).reshape(2 * n, 8, 2)
if sharded:
  from jax.sharding import Mesh, NamedSharding, PartitionSpec as P
  keys = jax.device_put(keys, NamedSharding(Mesh(jax.devices(), ("d",)), P("d")))
t = time.time()
for i in range(50):
  jax.block_until_ready(f(keys + i))
print(f"finished in {time.time() - t:.1f} s")
"""

FUSION = "--xla_cpu_use_fusion_emitters=false"
SCHED = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
DEVICES = f"--xla_force_host_platform_device_count={os.cpu_count()}"  # the program sharded over them
CASES = [  # (name, XLA_FLAGS, program)
  ("fusion-off (old default)", FUSION, "lapack"),
  ("fusion-off + scheduler-off (ours)", f"{FUSION} {SCHED}", "lapack"),
  ("fusion-on", "", "lapack"),
  ("fusion-off + eigen single-thread", f"{FUSION} --xla_cpu_multi_thread_eigen=false", "lapack"),
  ("fusion-off, no-lapack", FUSION, "no-lapack"),
  ("ours, one host device per core", f"{FUSION} {SCHED} {DEVICES}", "lapack-sharded"),
  ("ours, a device per core, Cholesky", f"{FUSION} {SCHED} {DEVICES}", "lapack-cholesky-sharded"),
  ("ours, one device, Cholesky", f"{FUSION} {SCHED}", "lapack-cholesky"),
  ("ours + scheduler-on, a device per core", f"{FUSION} {DEVICES}", "lapack-sharded"),
]


def cpu_seconds(pid: int) -> float:
  with open(f"/proc/{pid}/stat") as f:
    fields = f.read().rsplit(")", 1)[1].split()
  return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_case(flags: str, program: str, idle: float, limit: float, stacks: bool) -> tuple[str, float]:
  env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu", MJX_STARTS_NO_XLA_FLAGS="1")
  proc = subprocess.Popen(
    [sys.executable, "-c", CHILD, program], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
  )
  t0, last, still_since = time.time(), -1.0, time.time()
  while proc.poll() is None:
    time.sleep(0.5)
    try:
      cpu = cpu_seconds(proc.pid)
    except OSError:
      break
    if cpu != last:
      last, still_since = cpu, time.time()
    if time.time() - still_since > idle or time.time() - t0 > limit:
      if stacks:
        print(_lapack_waits(proc.pid))
      proc.kill()
      proc.wait()
      return f"HUNG (no CPU time for {idle:.0f} s, {last:.1f} s CPU used)", time.time() - t0
  out = proc.stdout.read().strip().splitlines()
  return (out[-1] if proc.returncode == 0 and out else f"exit {proc.returncode}"), time.time() - t0


def _lapack_waits(pid: int) -> str:
  """One line per thread of `pid` blocked under a LAPACK kernel (gdb), e.g. on a hung child."""
  out = subprocess.run(
    ["gdb", "-p", str(pid), "-batch", "-ex", "thread apply all bt 16"], capture_output=True, text=True
  ).stdout
  lines, thread, frames = [], None, []
  for line in out.splitlines() + ["Thread end"]:
    if line.startswith("Thread "):
      if thread and any("lapack_" in f for f in frames):
        kernel = next(f for f in frames if "lapack_" in f)
        waits = "BlockingCounter::Wait" if any("BlockingCounter::Wait" in f for f in frames) else "?"
        batch = "ParallelBatchMap" if any("ParallelBatchMap" in f for f in frames) else "?"
        lines.append(f"    thread {thread!r}: {kernel} -> {batch} -> {waits}")
      thread, frames = line.split('"')[1] if '"' in line else line, []
    else:
      frames.append(next((w for w in line.split() if "lapack_" in w or "::" in w), ""))
  return "\n".join(lines) if lines else "    (no thread under a LAPACK kernel)"


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--idle", type=float, default=8.0, help="seconds without CPU progress that count as a hang")
  ap.add_argument("--limit", type=float, default=180.0, help="seconds per case at most")
  ap.add_argument("--repeats", type=int, default=2, help="child processes per case (the race is not certain)")
  ap.add_argument("--stacks", action="store_true", help="print the LAPACK frames of hung children (gdb)")
  ap.add_argument("--only", default="", help="run only the cases whose name contains this")
  args = ap.parse_args()
  import jaxlib

  print(f"jaxlib {jaxlib.__version__}, {os.cpu_count()} CPU cores")
  for name, flags, program in [c for c in CASES if args.only in c[0]]:
    for _ in range(args.repeats):
      result, wall = run_case(flags, program, args.idle, args.limit, args.stacks)
      print(f"{name:36s} {result:50s} ({wall:.0f} s wall)", flush=True)


if __name__ == "__main__":
  main()
