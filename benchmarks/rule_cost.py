"""What a start rule costs per training chunk at the demo's size (issue 41: a new rule adds <= 10 % to a
training step, measured beside the flat buffer).

    python benchmarks/rule_cost.py [--seeds 2] [--warmup 2] [--repeats 7] [--rules flat_td,learnability,...]

Every rule trains the demo (`configs/default.yaml`: PPO, 30 envs x 64 steps, 10 iterations and one
evaluation per chunk) at ratio 0.4 with `--seeds` seeds vmapped, as `train.py` runs it; `none` is the same
program with no buffer (ratio 0). Each is first trained `--warmup` chunks (the buffers fill, buffered starts begin),
then its `jax.jit(jax.vmap(chunk))` is timed on that state, compile excluded. The rules are timed in turns,
one call of each per round, `--repeats` rounds, and each rule's median is reported with its ratio to the
flat TD-prioritized buffer (the demo's default) and to no buffer: a machine busy with other work slows every
rule of a round alike, so the ratios hold where the milliseconds do not.
"""

from mjx_starts import runtime

runtime.configure()

import argparse
import functools
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import envs  # noqa: E402
from mjx_starts import config as config_lib, ppo  # noqa: E402
from mjx_starts.experiments import timing  # noqa: E402

print = functools.partial(print, flush=True)

# Each rule as overrides of configs/default.yaml (whose starts are the flat TD-prioritized buffer).
RULES = {
  "none": ("starts.buffer=none", "ratios=null"),
  "flat_td": (),
  "flat_uniform": ("starts.prioritized=false",),
  "learnability": ("starts.buffer=learnability", "starts.prioritized=false"),
  # ranked at every step, as under Brax's trainers (and as the rule ran before 2026-12-22's per-rollout default)
  "learnability_step": ("starts.buffer=learnability", "starts.prioritized=false", "starts.learn_rescore=step"),
  "novelty": ("starts.buffer=novelty", "starts.prioritized=false"),
  "flat_td_gate": ("starts.ratio_gate=success",),
  "learnability_gate": ("starts.buffer=learnability", "starts.prioritized=false", "starts.ratio_gate=success"),
}


def build(rule: str, seeds: int, warmup: int):
  """The rule's jitted, vmapped chunk and its state after `warmup` chunks."""
  cfg = config_lib.load(os.path.join(ROOT, "configs", "default.yaml"), (f"num_seeds={seeds}", *RULES[rule]))
  algo = ppo.make(cfg, envs.make(cfg.env))
  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])
  ts = jax.jit(jax.vmap(algo.init))(keys, jnp.full(seeds, 0.0 if rule == "none" else 0.4))
  chunk = jax.jit(jax.vmap(algo.chunk))
  for _ in range(warmup):
    ts, _ = chunk(ts)
  return chunk, jax.block_until_ready(ts)


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--seeds", type=int, default=2)
  ap.add_argument("--warmup", type=int, default=2, help="chunks trained before timing (the buffers fill)")
  ap.add_argument("--repeats", type=int, default=7, help="rounds; each times one call of every rule")
  ap.add_argument("--rules", default=",".join(RULES), help=f"comma-separated, of: {', '.join(RULES)}")
  args = ap.parse_args(argv)
  rules = args.rules.split(",")
  unknown = [r for r in rules if r not in RULES]
  if unknown:
    ap.error(f"--rules: unknown {', '.join(unknown)}; allowed: {', '.join(RULES)}")

  built = {}
  for rule in rules:
    t = time.perf_counter()
    built[rule] = build(rule, args.seeds, args.warmup)
    print(f"built {rule} ({time.perf_counter() - t:.0f} s with its compile and {args.warmup} warm-up chunks)")
  times = {rule: [] for rule in rules}
  for i in range(args.repeats):
    for rule, (chunk, ts) in built.items():
      t = time.perf_counter()
      jax.block_until_ready(chunk(ts))
      times[rule].append(time.perf_counter() - t)
    print(f"round {i + 1}: " + ", ".join(f"{rule} {ts[-1] * 1e3:.0f} ms" for rule, ts in times.items()))

  med = {rule: statistics.median(ts) for rule, ts in times.items()}
  print(f"machine: {timing.cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, backend {jax.default_backend()}")
  print(f"the demo at ratio 0.4, {args.seeds} seeds x 30 envs x 64 steps x 10 iterations + 1 evaluation per chunk;")
  print(f"median of {args.repeats} rounds after {args.warmup} warm-up chunks")
  print("| rule | ms per chunk | / flat TD | / no buffer |")
  print("| --- | --- | --- | --- |")
  for rule in rules:
    vs_flat = f"{med[rule] / med['flat_td']:.3f}" if "flat_td" in med else "-"
    vs_none = f"{med[rule] / med['none']:.3f}" if "none" in med else "-"
    print(f"| {rule} | {med[rule] * 1e3:.1f} | {vs_flat} | {vs_none} |")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
