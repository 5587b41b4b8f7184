"""Time the prioritized flat start buffer against flashbax's prioritised flat buffer.

    python benchmarks/buffers.py            # capacities 2^14..2^20, batches 256..4096
    python benchmarks/buffers.py --quick    # a small subset (about a minute on 2 CPU cores)

Each op is jitted on its own (state donated, as a training loop would) and timed by
``mjx_starts.experiments.timing.median_seconds`` (the median of ``--repeats`` calls after a warm-up); ``fused``
is add + sample + update_priorities inside one jit, which is how training uses the buffer. The item
is a small MJX-like snapshot (qpos, qvel, qacc_warmstart [9], ctrl [4], goal [3], time, t: 35
float32 + 1 int32). flashbax (a benchmark-only dependency, ``pip install flashbax==0.1.3
--no-deps``) is timed in the same run when it imports. A second table compares the two drift-free
ways ``sum_tree.set`` recomputes parents (``path`` vs ``rebuild``).
"""

from __future__ import annotations

import argparse
import os
import platform

from mjx_starts import runtime  # noqa: E402

runtime.configure()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from mjx_starts import buffers, sum_tree  # noqa: E402
from mjx_starts.experiments import timing

try:
  import flashbax  # noqa: E402
except Exception as err:  # noqa: BLE001 - any import failure means "skip flashbax"
  flashbax, FBX_ERROR = None, f"{type(err).__name__}: {err}"
else:
  FBX_ERROR = None

EXAMPLE = {
  "qpos": jnp.zeros(9),
  "qvel": jnp.zeros(9),
  "qacc_warmstart": jnp.zeros(9),
  "ctrl": jnp.zeros(4),
  "goal": jnp.zeros(3),
  "time": jnp.zeros(()),
  "t": jnp.zeros((), jnp.int32),
}
ALPHA, EPS = 0.4, 1e-6


def batch_items(key, b):
  keys = jax.random.split(key, len(EXAMPLE))
  return {k: jax.random.normal(kk, (b,) + v.shape).astype(v.dtype) for kk, (k, v) in zip(keys, EXAMPLE.items())}


def jit_donating(fn):
  """jit with the state (first argument) donated, so updates happen in place."""
  return jax.jit(fn, donate_argnums=0)


class Stateful:
  """Holds a donated state across timed calls."""

  def __init__(self, state):
    self.state = state


def time_ops(init, add, sample, update, fused, fill_calls, repeats, key):
  """Median times of one buffer's ops; `add(state)`, `update(state, idx)` and `fused(state, key)`
  return (state, ...) with the batch bound, `sample(state, key)` returns (items, idx)."""
  holder = Stateful(init(EXAMPLE))
  for i in range(fill_calls):  # fill the buffer once
    holder.state = add(holder.state, i)
  res = {"init": timing.median_seconds(init, lambda: (EXAMPLE,), repeats)}

  def step_add():
    holder.state = add(holder.state, 0)
    return holder.state

  def step_update():
    holder.state = update(holder.state, idx)
    return holder.state

  def step_fused(k):
    holder.state, out = fused(holder.state, k)
    return out

  res["add"] = timing.median_seconds(step_add, lambda: (), repeats)
  keys = iter(jax.random.split(key, 10 * repeats + 10))
  res["sample"] = timing.median_seconds(lambda k: sample(holder.state, k), lambda: (next(keys),), repeats)
  idx = sample(holder.state, next(keys))[1]
  res["update"] = timing.median_seconds(step_update, lambda: (), repeats)
  res["fused"] = timing.median_seconds(step_fused, lambda: (next(keys),), repeats)
  return res


def bench_ours(cap, b, repeats, key):
  buf = buffers.flat(cap, prioritized=True, alpha=ALPHA, eps=EPS)
  items = batch_items(key, b)
  td = jax.random.normal(key, (b,))
  add = jax.jit(buf.add, donate_argnums=0)
  update = jax.jit(buf.update_priorities, donate_argnums=0)

  @jit_donating
  def fused(s, k, it, d):
    s = buf.add(s, it, d)
    out, idx, probs = buf.sample(s, k, b)
    return buf.update_priorities(s, idx, d * probs), out

  return time_ops(
    jax.jit(buf.init),
    lambda s, i: add(s, items, td + i),
    jax.jit(lambda s, k: buf.sample(s, k, b)[:2]),
    lambda s, idx: update(s, idx, td),
    lambda s, k: fused(s, k, items, td),
    max(1, cap // b),
    repeats,
    key,
  )


def bench_flashbax(cap, b, repeats, key):
  buf = flashbax.make_prioritised_flat_buffer(
    max_length=cap, min_length=1, sample_batch_size=b, add_batch_size=b, priority_exponent=ALPHA, device="cpu"
  )
  items = batch_items(key, b)
  pri = jnp.abs(jax.random.normal(key, (b,))) + EPS
  add = jax.jit(buf.add, donate_argnums=0)
  update = jax.jit(buf.set_priorities, donate_argnums=0)

  @jit_donating
  def fused(s, k, it, p):
    s = buf.add(s, it)
    out = buf.sample(s, k)
    return buf.set_priorities(s, out.indices, p * out.probabilities + EPS), out.experience

  return time_ops(
    jax.jit(buf.init),
    lambda s, i: add(s, items),
    jax.jit(lambda s, k: (lambda o: (o.experience, o.indices))(buf.sample(s, k))),
    lambda s, idx: update(s, idx, pri),
    lambda s, k: fused(s, k, items, pri),
    max(1, cap // b),
    repeats,
    key,
  )


def bench_tree_set(cap, b, repeats, key):
  idx = jax.random.randint(key, (b,), 0, cap)
  vals = jax.random.uniform(key, (b,))
  out = {}
  for method in ("path", "rebuild"):
    fn = jax.jit(lambda t, i, v, m=method: sum_tree.set(t, i, v, method=m), donate_argnums=0)
    holder = Stateful(sum_tree.init(cap))

    def step():
      holder.state = fn(holder.state, idx, vals)
      return holder.state

    out[method] = timing.median_seconds(step, lambda: (), repeats)
  return out


def fmt_us(s):
  return f"{s * 1e6:9.0f}"


def main():
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--quick", action="store_true", help="capacities 2^14, 2^16; batch 256")
  ap.add_argument("--log2-caps", type=int, nargs="+", default=None)
  ap.add_argument("--batches", type=int, nargs="+", default=None)
  ap.add_argument("--repeats", type=int, default=None)
  ap.add_argument("--no-flashbax", action="store_true")
  args = ap.parse_args()
  caps = args.log2_caps or ([14, 16] if args.quick else [14, 16, 18, 20])
  batches = args.batches or ([256] if args.quick else [256, 1024, 4096])
  repeats = args.repeats or (10 if args.quick else 30)
  use_fbx = flashbax is not None and not args.no_flashbax

  print(
    f"jax {jax.__version__} on {jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}, "
    f"{os.cpu_count()} cores); median of {repeats}; microseconds per call"
  )
  if flashbax is None:
    print(f"flashbax not importable ({FBX_ERROR}); timing ours only")
  ops = ("init", "add", "sample", "update", "fused")
  head = f"{'capacity':>9} {'batch':>6} " + " ".join(f"{o:>9}" for o in ops)
  if use_fbx:
    head += "   " + " ".join(f"{'fbx ' + o:>10}" for o in ops) + "   ours/fbx: " + " ".join(f"{o:>6}" for o in ops)
  print(head)
  key = jax.random.key(0)
  for lc in caps:
    for b in batches:
      if b > 2**lc:
        continue
      ours = bench_ours(2**lc, b, repeats, key)
      line = f"{'2^' + str(lc):>9} {b:>6} " + " ".join(fmt_us(ours[o]) for o in ops)
      if use_fbx:
        fbx = bench_flashbax(2**lc, b, repeats, key)
        line += (
          "   "
          + " ".join(f"{fbx[o] * 1e6:10.0f}" for o in ops)
          + "             "
          + " ".join(f"{ours[o] / fbx[o]:6.2f}" for o in ops)
        )
      print(line, flush=True)

  print("\nsum_tree.set, parents recomputed (bit-identical results): path vs full rebuild, us")
  print(f"{'capacity':>9} {'batch':>6} {'path':>9} {'rebuild':>9} {'path/rebuild':>13}")
  for lc in caps:
    for b in batches:
      t = bench_tree_set(2**lc, b, repeats, key)
      print(
        f"{'2^' + str(lc):>9} {b:>6} {fmt_us(t['path'])} {fmt_us(t['rebuild'])} {t['path'] / t['rebuild']:13.2f}",
        flush=True,
      )


if __name__ == "__main__":
  main()
