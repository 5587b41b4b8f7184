"""DDPG on FetchReach: which of the differences to Stable-Baselines3 and OpenAI Baselines matter.

Each variant is the Figure 2 DDPG baseline config (`configs/paper/fig2_fetch_reach_ddpg_baseline.yaml`:
10 envs x 50 steps, 250 gradient steps of batch 256 per iteration) with a few `ddpg.*` overrides,
`--seeds` seeds x `--steps` steps in one vmapped program, 20 greedy evaluation episodes every 2,000
steps. Reported per variant: each seed's first step with >= 90 % greedy success (also rounded up to
SB3's 10,000-step evaluation grid, for the comparison with `benchmarks/anchors/sb3.py`), the mean over
the seeds that got there, and how many did. Runs go to `--out/<variant>/` (resumable with `--resume`).

  python benchmarks/ddpg_ablation.py [--variants a,b,...] [--seeds 3] [--steps 100000] [--out runs/ddpg_ablation]
  python benchmarks/ddpg_ablation.py --table-only    # the table from the runs on disk
"""

import argparse
import os

import steps_to  # benchmarks/steps_to.py, beside this script

from mjx_starts import runtime

runtime.configure()

from mjx_starts import config, ddpg, runner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "configs", "paper", "fig2_fetch_reach_ddpg_baseline.yaml")

# What the earlier DDPG ran: Baselines' adaptive parameter noise on a layer-normed, orthogonally
# initialised actor, nothing else of Baselines' conditioning.
EARLIER = ddpg.PARAM_NOISE_OVERRIDES
GAUSS = ("ddpg.exploration=gaussian",)
SB3 = ("ddpg.warmup_random=true", "ddpg.layer_norm=none", "ddpg.obs_clip=5")  # SB3's VecNormalize clip: 5
VARIANTS = {
  "earlier": EARLIER,
  "gaussian": EARLIER + GAUSS,
  "gaussian+warmup+no_ln+uniform_out": EARLIER + GAUSS + SB3[:2] + ("ddpg.out_init=uniform",),
  "param+fan_in": EARLIER + SB3[:1] + ("ddpg.kernel_init=fan_in_uniform", "ddpg.obs_clip=5"),
  "baselines_all": EARLIER
  + (
    "ddpg.layer_norm=both",
    "ddpg.kernel_init=glorot_uniform",
    "ddpg.out_init=uniform",
    "ddpg.critic_l2=0.01",
    "ddpg.obs_clip=5",
    "ddpg.obs_std_floor=0.1",
    "ddpg.time_limit=terminal",
  ),
  "sb3_orthogonal_action_at_input": EARLIER + GAUSS + SB3 + ("ddpg.critic_action_layer=0",),
  "sb3_fan_in_action_at_layer1": EARLIER + GAUSS + SB3 + ("ddpg.kernel_init=fan_in_uniform",),
  "sb3_all": EARLIER + GAUSS + SB3 + ("ddpg.kernel_init=fan_in_uniform", "ddpg.critic_action_layer=0"),
  "sb3_all+action_l2": EARLIER
  + GAUSS
  + SB3
  + ("ddpg.kernel_init=fan_in_uniform", "ddpg.critic_action_layer=0", "ddpg.action_l2=1.0"),
  "paper_config": (),  # the config as committed: sb3_fan_in_action_at_layer1 + action_l2 1.0
}


def table(out: str, names) -> str:
  lines = [
    "| variant | seeds at 90 % | steps to 90 % per seed | on a 10k grid | mean (reached) |",
    "| --- | --- | --- | --- | --- |",
  ]
  for name in names:
    path = os.path.join(out, name, "metrics.jsonl")
    if not os.path.exists(path):
      continue
    rows = steps_to.read(os.path.dirname(path))
    last = max(r["steps"] for r in rows)
    got = [s for seeds in steps_to.per_seed(rows).values() for s in seeds]
    reached = [s for s in got if s is not None]
    fmt = lambda s: "–" if s is None else f"{s / 1000:.0f}k"
    grid = steps_to.on_grid(got, 10_000)
    mean = f"{sum(reached) / len(reached) / 1000:.1f}k" if reached else "–"
    lines.append(
      f"| {name} | {len(reached)}/{len(got)} (to {last / 1000:.0f}k) | {', '.join(map(fmt, got))} | "
      f"{', '.join(map(fmt, grid))} | {mean} |"
    )
  return "\n".join(lines)


def main():
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--variants", default=",".join(VARIANTS))
  parser.add_argument("--seeds", type=int, default=3)
  parser.add_argument("--seed", type=int, default=0, help="first seed")
  parser.add_argument("--steps", type=int, default=100_000)
  parser.add_argument("--out", default=os.path.join(ROOT, "runs", "ddpg_ablation"))
  parser.add_argument("--resume", action="store_true")
  parser.add_argument("--table-only", action="store_true")
  args = parser.parse_args()
  names = args.variants.split(",")
  unknown = [n for n in names if n not in VARIANTS]
  if unknown:
    parser.error(f"--variants: unknown {unknown}; allowed: {', '.join(VARIANTS)}")
  if not args.table_only:
    for name in names:
      cfg = config.load(
        CONFIG,
        (
          f"name={name}",
          f"num_seeds={args.seeds}",
          f"seed={args.seed}",
          f"total_steps={args.steps}",
          "eval.episodes=20",
          "checkpoint_every=0",
        )
        + VARIANTS[name],
      )
      runner.run(cfg, args.out, resume=args.resume, progress=False)
  print(table(args.out, names))


if __name__ == "__main__":
  main()
