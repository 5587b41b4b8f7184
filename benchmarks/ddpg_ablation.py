"""DDPG on FetchReach: which settings learn on every seed, against Stable-Baselines3's DDPG and TD3.

Each variant is the Figure 2 DDPG baseline config (`configs/paper/fig2_fetch_reach_ddpg_baseline.yaml`)
with a few `ddpg.*` overrides (`VARIANTS`; each names every TD3/clipping key, so it does not depend on
what the YAML sets), `--seeds` seeds from `--seed` x `--steps` steps in one vmapped program, 20 greedy
evaluation episodes every 2,000 steps. Runs go to `--out/<variant>/` (resumable with `--resume`).

Seeds: 1000-1009 are the tuning seeds (every choice of a default was made on them); 2000-2019 the
evaluation seeds (nothing was chosen on them), also SB3's (`benchmarks/anchors/sb3.py --seeds 2000 ...`).

The table (`fresh_table`): per variant, the share of seeds at >= 90 % greedy success by 40k, 80k and
150k steps; steps to 90 % (mean over seeds, a seed that never got there counted at the run's end:
censored), on our 2k grid and on SB3's 10k grid (only the evaluations at multiples of 10,000, as SB3
evaluates); and the largest replay-batch `q_mean` of any chunk (every true value lies in [-100, 0]).
SB3's JSONs (`--sb3 DIR`) go into the same table on the 10k grid.

  python benchmarks/ddpg_ablation.py --variants td3_clip --seed 1000 --seeds 10 --steps 80000 --out runs/ddpg_tuning
  python benchmarks/ddpg_ablation.py --table-only --out runs/ddpg_eval --sb3 benchmarks/anchors/fresh_seeds
"""

import argparse
import json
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
  "paper_config": (),  # the config as committed
}
# Target clipping and TD3 (#31), on the 2026-12-17 defaults (SB3-style DDPG, `paper_config` then); each of
# these names where the action enters the critic (the YAML's default moved from 1 to 0 on 2026-12-18).
LAYER1 = ("ddpg.critic_action_layer=1",)  # the action at the critic's second layer (paper 5.1)
INPUT = ("ddpg.critic_action_layer=0",)  # the action at the critic's input, with the observation (SB3)
TD3_OFF = ddpg.TD3_OFF + LAYER1
CLIP = ("ddpg.clip_target=reward_range", "ddpg.reward_range=[-1, 0]")
TD3 = ("ddpg.twin_critics=true", "ddpg.target_noise=0.2", "ddpg.target_noise_clip=0.5", "ddpg.policy_delay=2") + LAYER1
FINE = ("ddpg.steps_per_update=10", "ddpg.updates_per_step=50")  # 100 env steps, 50 gradient steps (SB3's cycle)
VARIANTS.update(
  {
    "ddpg_2026_12_17": TD3_OFF,  # the DDPG defaults before #31
    "clip": TD3_OFF + CLIP,
    "td3": TD3 + ("ddpg.clip_target=none",),
    "td3_clip": TD3 + CLIP,
    "td3_clip_fine": TD3 + CLIP + FINE,
    "td3_clip_warmup5k": TD3 + CLIP + ("ddpg.warmup_steps=5000",),
    "td3_clip_noise03": TD3 + CLIP + ("ddpg.action_noise_std=0.3",),
    "clip_twin": ("ddpg.twin_critics=true", "ddpg.target_noise=0", "ddpg.policy_delay=1") + CLIP + LAYER1,
    # What SB3's TD3 does differently at the same replay ratio: no action penalty in the actor's loss, the
    # action at the critic's input. `td3_clip_action_at_input` is the Figure 2 config since 2026-12-18.
    "td3_clip_no_l2": TD3 + CLIP + ("ddpg.action_l2=0",),
    "td3_clip_action_at_input": TD3 + CLIP + INPUT,
    "td3_clip_sb3_nets": TD3 + CLIP + INPUT + ("ddpg.action_l2=0",),
  }
)


def _curves(rows):
  """{seed: [(steps, success), ...]} and {seed: max q_mean} from a run's metrics rows (ratio 0 only)."""
  curves, qmax = {}, {}
  for r in rows:
    curves.setdefault(r["seed"], []).append((r["steps"], r["eval_success"]))
    qmax[r["seed"]] = max(qmax.get(r["seed"], -1e9), r.get("q_mean", float("nan")))
  return curves, qmax


def _first(curve, level=0.9, grid=None):
  return next((s for s, v in sorted(curve) if v >= level and (grid is None or s % grid == 0)), None)


def _row(name, curves, last, qmax=None, fine=True):
  """One line of the fresh-seed table from {seed: [(steps, success)]} evaluated up to `last` steps."""
  n = len(curves)
  first = {s: _first(c) for s, c in curves.items()}
  on10k = {s: _first(c, grid=10_000) for s, c in curves.items()}
  share = lambda by, at: f"{sum(v is not None and v <= at for v in by.values())}/{n}" if last >= at else "–"
  cens = lambda by: sum(last if v is None else v for v in by.values()) / n / 1000
  q = f"{max(qmax.values()):+.1f}" if qmax else "–"
  ours = f"{cens(first):.1f}k" if fine else "–"
  return (
    f"| {name} | {min(curves)}-{max(curves)} | {share(on10k, 40_000)} | {share(on10k, 80_000)} | "
    f"{share(on10k, 150_000)} | {ours} | {cens(on10k):.1f}k | {last / 1000:.0f}k | {q} |"
  )


def fresh_table(out: str, names, sb3_dir=None, cut=None) -> str:
  """The fresh-seed table: our variants from `out`, SB3's DDPG and TD3 from the JSONs in `sb3_dir`; with
  `cut`, every curve ends at `cut` steps (so runs of different lengths are censored alike)."""
  lines = [
    "| agent | seeds | at 90 % by 40k | by 80k | by 150k | steps to 90 %, censored (2k grid) | "
    "(10k grid) | run to | max q_mean |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for name in names:
    folder = os.path.join(out, name)
    if not os.path.exists(os.path.join(folder, "metrics.jsonl")):
      continue
    rows = [r for r in steps_to.read(folder) if cut is None or r["steps"] <= cut]
    curves, qmax = _curves(rows)
    lines.append(_row(name, curves, max(r["steps"] for r in rows), qmax))
  if sb3_dir:
    for algo in ("ddpg", "td3"):
      curves, ends = {}, []
      for f in sorted(os.listdir(sb3_dir)):
        if not (f.startswith(f"ours_{algo}_seed") and f.endswith(".json")):
          continue
        rec = json.load(open(os.path.join(sb3_dir, f)))
        # A seed counts once its steps to 90 % are known, or once it ran all its steps without getting there.
        if rec["first_step_90"] is None and "raw_env_steps_per_s" not in rec:
          continue  # still running
        curves[rec["seed"]] = [(e["step"], e["success"]) for e in rec["evals"]]
        if rec["first_step_90"] is None:
          ends.append(rec["steps"])
      if curves:
        last = min(ends + [cut or 10**9]) if ends or cut else max(t for c in curves.values() for t, _ in c)
        curves = {s: [(t, v) for t, v in c if t <= last] for s, c in curves.items()}
        lines.append(_row(f"SB3 {algo.upper()}", curves, last, fine=False))
  return "\n".join(lines)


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
  parser.add_argument("--checkpoint-every", type=int, default=0, help="evaluations between checkpoints (0: none)")
  parser.add_argument("--table-only", action="store_true")
  parser.add_argument("--old-table", action="store_true", help="the 2026-12-16 table (seeds at 90 %%, per seed)")
  parser.add_argument("--sb3", default=None, help="a folder of SB3 JSONs (benchmarks/anchors/sb3.py --out)")
  parser.add_argument("--cut", type=int, default=None, help="end every curve at this many steps")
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
          f"checkpoint_every={args.checkpoint_every}",
        )
        + VARIANTS[name],
      )
      runner.run(cfg, args.out, resume=args.resume, progress=False)
  print(table(args.out, names) if args.old_table else fresh_table(args.out, names, args.sb3, args.cut))


if __name__ == "__main__":
  main()
