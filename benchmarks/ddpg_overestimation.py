"""How far DDPG's critic is from the returns its policy actually gets, from a run's last checkpoint.

For each seed of a run folder written by `train.py` or `benchmarks/ddpg_ablation.py` (with checkpoints):
`--episodes` fresh starts of the env; the greedy actor drives each for `--window` + `--horizon` steps (the
env does not truncate itself; the time limit is a truncation the critic bootstraps through, so its
target is this infinite-horizon value). At each of the first `--window` steps (an episode's states, as
the replay holds them): the critic's Q(s_t, mu(s_t)), and the discounted return observed from there,
G_t = sum_k gamma^k r_{t+k} over `--horizon` steps (the tail beyond is at most 100 gamma^horizon: 1.8 at
400). Reported per seed: mean Q, mean G, mean Q - G (> 0: overestimation), the share of Q > 0 (no
return here is positive), and the greedy success at step 50.

  python benchmarks/ddpg_overestimation.py runs/ddpg_eval/td3_clip [--step 80000]
"""

import argparse
import json
import os

from mjx_starts import runtime

runtime.configure()

import jax
import jax.numpy as jnp
import numpy as np

import envs
from mjx_starts import checkpoint, config, runner


def measure(algo, env, gamma, ts, key, episodes: int, window: int, horizon: int) -> dict:
  """Q(s_t, mu(s_t)) and the observed discounted return G_t for t < window, `episodes` greedy rollouts."""
  state = jax.vmap(env.reset)(jax.random.split(key, episodes))

  def body(state, _):
    a = algo.act(ts.params, ts.obs_stats, state.obs)
    q = algo.value(ts.params, ts.obs_stats, state.obs, a)
    state = jax.vmap(env.step)(state, a)
    return state, (q, state.reward, state.metrics["success"])

  _, (q, r, success) = jax.lax.scan(body, state, None, window + horizon)  # [window + horizon, episodes]
  discount = gamma ** jnp.arange(horizon, dtype=jnp.float32)
  g = jax.vmap(lambda t: jnp.tensordot(discount, jax.lax.dynamic_slice_in_dim(r, t, horizon), 1))(jnp.arange(window))
  q = q[:window]
  return {
    "q_mean": q.mean(),
    "return_mean": g.mean(),
    "gap_mean": (q - g).mean(),
    "q_positive_share": (q > 0).mean(),
    "success_at_T": success[int(env.episode_length) - 1].mean(),
  }


def main():
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("folder", help="a run folder with config.yaml and checkpoints/")
  parser.add_argument("--step", type=int, default=None, help="the checkpoint's chunk step (default: the last)")
  parser.add_argument("--episodes", type=int, default=64)
  parser.add_argument("--window", type=int, default=50)
  parser.add_argument("--horizon", type=int, default=400)
  parser.add_argument("--json", default=None)
  args = parser.parse_args()
  cfg = config.load(os.path.join(args.folder, "config.yaml"))
  algo, init, _, labels = runner.build(cfg)
  ckpt = os.path.join(args.folder, "checkpoints")
  chunks = checkpoint.steps(ckpt)
  if not chunks:
    raise SystemExit(f"{ckpt}: no checkpoint (run with checkpoint_every > 0)")
  chunk = chunks[-1]
  if args.step is not None:
    per_chunk = algo.steps_per_iter * algo.iters_per_chunk
    chunk = args.step // per_chunk
    if chunk not in chunks:
      raise SystemExit(f"--step {args.step}: no checkpoint at chunk {chunk}; have chunks {chunks}")
  ts, _ = checkpoint.restore(ckpt, init(), step=chunk)
  env = envs.make(cfg.env)
  fn = jax.jit(
    jax.vmap(lambda t, k: measure(algo, env, cfg.ddpg.gamma, t, k, args.episodes, args.window, args.horizon))
  )
  keys = jax.random.split(jax.random.PRNGKey(12345), len(labels))
  out = jax.device_get(fn(ts, keys))
  step = chunk * algo.steps_per_iter * algo.iters_per_chunk
  print(f"{args.folder} at {step} steps: per seed, Q(s, mu(s)) vs the discounted return observed from s")
  print("| seed | greedy success | mean Q | mean return | mean Q - return | share Q > 0 |")
  print("| --- | --- | --- | --- | --- | --- |")
  rows = []
  for i, label in enumerate(labels):
    row = {"seed": label["seed"], "step": step, **{k: float(v[i]) for k, v in out.items()}}
    rows.append(row)
    print(
      f"| {row['seed']} | {row['success_at_T']:.2f} | {row['q_mean']:.1f} | {row['return_mean']:.1f} | "
      f"{row['gap_mean']:+.1f} | {row['q_positive_share']:.2f} |"
    )
  gaps = np.array([r["gap_mean"] for r in rows])
  print(f"all seeds: mean Q - return {gaps.mean():+.1f} (min {gaps.min():+.1f}, max {gaps.max():+.1f})")
  if args.json:
    with open(args.json, "w") as f:
      json.dump(rows, f, indent=1)


if __name__ == "__main__":
  main()
