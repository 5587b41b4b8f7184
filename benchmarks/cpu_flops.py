"""What the CPU gives XLA in float32 matmuls: the ceiling for DDPG's gradient steps on the CPU.

  python benchmarks/cpu_flops.py             # one XLA device (large GEMMs use every core through Eigen)
  taskset -c 0 python benchmarks/cpu_flops.py  # pinned to one core

Times, on one XLA:CPU device, jitted chains of float32 matmuls: a large square GEMM
(n x n by n x n, the best case) and the shapes of a DDPG gradient step at batch 256 (256 x 64 by 64 x 64,
the 3 x 64 networks' hidden layers), each as a `lax.fori_loop` of dependent products so that XLA cannot
skip or merge them. Prints GFLOP/s (2 n^3 per n x n product), median of 5 timed calls after a warm-up.
`benchmarks/README.md`, "DDPG throughput (CPU)", compares them with our DDPG's ~53 MFLOP gradient steps.
"""

from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from mjx_starts import runtime  # noqa: E402

runtime.configure()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402


def gflops(m: int, k: int, n: int, reps: int) -> float:
  """GFLOP/s of `reps` dependent (m x k) @ (k x n) products (k == n) on one XLA device."""
  a = jax.random.normal(jax.random.PRNGKey(0), (m, k), jnp.float32) * 0.01
  w = jax.random.normal(jax.random.PRNGKey(1), (k, n), jnp.float32) / np.sqrt(k)

  @jax.jit
  def run(a, w):
    return jax.lax.fori_loop(0, reps, lambda _, x: jnp.tanh(x @ w), a)

  run(a, w).block_until_ready()
  times = []
  for _ in range(5):
    t0 = time.perf_counter()
    run(a, w).block_until_ready()
    times.append(time.perf_counter() - t0)
  return 2.0 * m * k * n * reps / np.median(times) / 1e9


def main():
  print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}, {len(jax.devices())} device(s)")
  for label, (m, k, n, reps) in {
    "GEMM 1024 x 1024 x 1024": (1024, 1024, 1024, 20),
    "GEMM 256 x 256 x 256": (256, 256, 256, 1000),
    "DDPG hidden layer 256 x 64 x 64": (256, 64, 64, 20000),
  }.items():
    print(f"{label}: {gflops(m, k, n, reps):.1f} GFLOP/s")


if __name__ == "__main__":
  main()
