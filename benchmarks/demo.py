"""The `make train` demo, measured: fresh runs of the default config under other seeds, one table.

  python benchmarks/demo.py --seeds 2000 3000 4000 5000 6000      # 5 runs, one after another
  python benchmarks/demo.py --random 20000                        # only the random-policy reach rate

Each run is its own process, `python train.py [--config C] seed=S name=demo_S --no-progress`, run one
at a time and timed end to end (the "command" column: process start, imports, compile, training,
the table and curves.png); "training" is train.py's own `done in` figure (compiled chunks, compile
included). Per run and arm it prints, from the run's metrics.jsonl (`mjx_starts.experiments.summary`): final
success (mean over the run's seeds), seeds at >= 90 % at the end, and per seed the steps to the first
successful evaluation. `--random N` first measures how often N episodes of the Gaussian head's initial policy (a
clipped unit normal) and of uniform actions are ever at the goal and end there, from the env's starts.
"""

import argparse
import os
import re
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from mjx_starts import config, plots  # noqa: E402
from mjx_starts.experiments import summary


def random_reach(env_name: str, n: int, seed: int = 0) -> dict:
  """{policy: (share of episodes ever at the goal, share ending there)} over `n` episodes of T steps."""
  import jax
  import jax.numpy as jnp

  import envs

  env = envs.make(env_name)
  policies = {
    "clipped normal (Gaussian head's start)": lambda k: jnp.clip(jax.random.normal(k, (n, env.action_size)), -1, 1),
    "uniform": lambda k: jax.random.uniform(k, (n, env.action_size), minval=-1, maxval=1),
  }
  out = {}
  for name, policy in policies.items():

    def run(key):
      k0, k1 = jax.random.split(key)
      s = jax.vmap(env.reset)(jax.random.split(k0, n))

      def body(carry, k):
        s, touched = carry
        s = jax.vmap(env.step)(s, policy(k))
        return (s, jnp.maximum(touched, s.metrics["success"])), None

      (s, touched), _ = jax.lax.scan(body, (s, jnp.zeros(n)), jax.random.split(k1, env.episode_length))
      return touched.mean(), s.metrics["success"].mean()

    touched, final = jax.jit(run)(jax.random.PRNGKey(seed))
    out[name] = (float(touched), float(final))
  return out


def one_run(cfg_path: str, seed: int, out: str) -> dict:
  name = f"demo_{seed}"
  cmd = [
    sys.executable,
    "train.py",
    "--config",
    cfg_path,
    "--out",
    out,
    "--no-progress",
    f"seed={seed}",
    f"name={name}",
  ]
  t0 = time.time()
  proc = subprocess.run(cmd, capture_output=True, text=True)
  command_s = time.time() - t0
  if proc.returncode:
    raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
  training_s = float(re.search(r"done in (\d+) s", proc.stdout).group(1))
  arms = summary.arms(plots.load(os.path.join(out, name, "metrics.jsonl")))
  return {"arms": arms, "training_s": training_s, "command_s": command_s}


def main():
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--config", default="configs/default.yaml")
  parser.add_argument(
    "--seeds", type=int, nargs="*", default=[], help="first seed of each run (a run's seeds: S..S+num_seeds-1)"
  )
  parser.add_argument("--out", default="runs")
  parser.add_argument("--random", type=int, default=0, help="episodes for the random-policy reach rate (0: skip)")
  args = parser.parse_args()
  cfg = config.load(args.config)
  if args.random:
    for name, (touched, final) in random_reach(cfg.env, args.random).items():
      print(
        f"{cfg.env}, {name}, {args.random} episodes: at the goal at some step {touched:.2%}, at the end {final:.2%}"
      )
  if not args.seeds:
    return
  print("| seeds | arm | final success | seeds >= 90 % at end | first success, per seed | training (s) | command (s) |")
  print("| --- | --- | --- | --- | --- | --- | --- |")
  for seed in args.seeds:
    r = one_run(args.config, seed, args.out)
    for a in r["arms"]:
      arm = "baseline" if a.ratio == 0 else f"{cfg.starts.buffer} {a.ratio:.0%}"
      seeds = f"{a.seeds[0]}-{a.seeds[-1]}"
      print(
        f"| {seeds} | {arm} | {a.final:.2f} | {a.succeeded}/{len(a.seeds)} | {summary.steps_text(a.first)} | "
        f"{r['training_s']:.0f} | {r['command_s']:.0f} |",
        flush=True,
      )


if __name__ == "__main__":
  main()
