"""What the episodic start buffer holds during a Figure 2 PPO run (docs/figure2.md).

    python benchmarks/episodic_fill.py [--seeds 2] [--steps 40000] [--ratio 0.4] [--every 10000]

Trains `configs/paper/fig2_fetch_reach_ppo_episodic.yaml` at one ratio and prints, every `--every`
steps and per seed: main trajectories stored and how many touched the goal (return > -T, i.e. at
least one step in the goal region), their best return, the same for sub trajectories, and the
training success (last step in the goal) and goal hits from original starts of the last chunk.
"""

from mjx_starts import runtime

runtime.configure()

import argparse

import numpy as np

import envs
from mjx_starts import runner
from mjx_starts.experiments import reproduce


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--seeds", type=int, default=2)
  ap.add_argument("--steps", type=int, default=40_000)
  ap.add_argument("--ratio", type=float, default=0.4)
  ap.add_argument("--every", type=int, default=10_000, help="training steps between reports")
  args = ap.parse_args(argv)
  overrides = (f"num_seeds={args.seeds}", f"total_steps={args.steps}", "eval.every=2000", f"ratios=[{args.ratio}]")
  cfg = reproduce.load_config("fig2_fetch_reach_ppo_episodic", overrides)
  algo, init, chunk, _ = runner.build(cfg)
  floor = -float(envs.make(cfg.env).episode_length)  # reward -1 in each of T steps: never in the goal
  ts = init()
  for i in range(algo.num_chunks):
    ts, m = chunk(ts)
    steps = int(np.asarray(m["steps"])[0])
    if steps % args.every:
      continue
    occupied, ret = np.asarray(ts.start_buffer.occupied), np.asarray(ts.start_buffer.ret)
    for s in range(occupied.shape[0]):
      mains, subs = ret[s][:, 0][occupied[s][:, 0]], ret[s][:, 1:][occupied[s][:, 1:]]
      best_sub = f"{subs.max():.0f}" if subs.size else "-"
      print(
        f"steps {steps:>7,} seed {s}: mains {mains.size} (touched the goal {np.sum(mains > floor)}, best "
        f"{mains.max():.0f}) | subs {subs.size} (touched {np.sum(subs > floor)}, best {best_sub}) | train "
        f"success {float(np.asarray(m['train_success'])[s]):.3f}, hits from original starts "
        f"{float(np.asarray(m['train_hits_original'])[s]):.2f}",
        flush=True,
      )
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
