"""Figure 3's seed filter, measured: the share of seeds of each Thrower arm with a goal hit from an
original start in their first 50,000 training steps, and the seeds each arm must run to keep 42.

  python benchmarks/fig3_hit_rate.py [--seeds 8] [--first-seed 1000] [--out /tmp/fig3_hits]

Each arm of `configs/paper/fig3_*.yaml` runs as in the figure for its first 50,000 steps (the filter's
window), with seeds the figure does not use, one evaluation episode instead of 8 (evaluation keys are
split off either way, so training is unchanged) and no checkpoints. The seed filter is
`mjx_starts.reproduce.hit_runs`. From the hits of an arm, the seeds to run are the smallest multiple
of 8 that keeps at least 42 with probability 0.95 under the rate's uncertainty after the measurement
(`mjx_starts.reproduce.seeds_needed`).
"""

import argparse
import os

from mjx_starts import runtime

runtime.configure()  # XLA:CPU flags before JAX starts (mjx_starts/runtime.py)

from mjx_starts import plots, runner
from mjx_starts.experiments import reproduce, timing


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--seeds", type=int, default=8)
  ap.add_argument("--first-seed", type=int, default=1000)
  ap.add_argument("--out", default="/tmp/fig3_hits")
  args = ap.parse_args()
  fig = reproduce.FIGURES["fig3"]
  for name in reproduce.arms(fig):
    cfg = reproduce.load_config(
      name,
      (
        f"num_seeds={args.seeds}",
        f"seed={args.first_seed}",
        f"total_steps={fig.hit_within}",
        "eval.episodes=1",
        "checkpoint_every=0",
      ),
    )
    wall, (folder, _) = timing.wall_seconds(lambda: runner.run(cfg, args.out, progress=False))
    rows = plots.load(os.path.join(folder, "metrics.jsonl"))
    hits = len(reproduce.hit_runs(rows, fig.hit_within))
    need = reproduce.seeds_needed(hits, args.seeds, fig.keep) if hits else None
    print(
      f"{name}: {hits}/{args.seeds} seeds hit within {fig.hit_within:,} steps; "
      f"seeds to keep {fig.keep} with probability 0.95: {need}; {wall:.0f} s",
      flush=True,
    )


if __name__ == "__main__":
  main()
