"""Greedy success vs env steps for the SB3 anchor runs: one line per (env, algo), mean over seeds, each seed thin.

  .venv-anchors/bin/python benchmarks/anchors/plot.py docs/data/anchors/*_seed*.json --out docs/data/anchors/sb3.png

Also prints a markdown table: per run, the first evaluation step at >= 90 % greedy success, the final
success and the training throughput (env steps/s).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

LABELS = {"real": "Gymnasium-Robotics FetchReach-v4", "ours": "ours (envs/fetch_reach.py, native MuJoCo)"}


def load(paths):
  groups = defaultdict(list)
  for path in paths:
    with open(path) as f:
      r = json.load(f)
    groups[(r["env"], r["algo"])].append(r)
  return groups


def table(groups) -> str:
  rows = [
    "| env | algo | seed | evals to | first >= 90 % | final success | train env steps/s | raw env steps/s |",
    "| --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for (env, algo), runs in sorted(groups.items()):
    for r in sorted(runs, key=lambda r: r["seed"]):
      last = r["evals"][-1]
      rate = r.get("train_steps_per_s")
      raw = r.get("raw_env_steps_per_s")
      rows.append(
        f"| {env} | {algo} | {r['seed']} | {last['step']:,} | "
        f"{'-' if r['first_step_90'] is None else format(r['first_step_90'], ',')} | {last['success']:.2f} | "
        f"{'-' if rate is None else f'{rate:.0f}'} | {'-' if raw is None else f'{raw:.0f}'} |"
      )
  return "\n".join(rows)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("jsons", nargs="+")
  p.add_argument("--out", default="docs/data/anchors/sb3.png")
  args = p.parse_args(argv)
  groups = load(args.jsons)
  fig, ax = plt.subplots(figsize=(7, 4.2))
  for i, ((env, algo), runs) in enumerate(sorted(groups.items())):
    color = f"C{i}"
    for r in runs:
      steps = [e["step"] for e in r["evals"]]
      ax.plot(steps, [e["success"] for e in r["evals"]], color=color, lw=0.8, alpha=0.45)
    n = min(len(r["evals"]) for r in runs)  # mean over the evaluations every seed has reached
    steps = [e["step"] for e in runs[0]["evals"][:n]]
    mean = np.mean([[e["success"] for e in r["evals"][:n]] for r in runs], axis=0)
    ax.plot(steps, mean, color=color, lw=2.2, label=f"SB3 {algo.upper()}, {LABELS.get(env, env)} ({len(runs)} seeds)")
  ax.axhline(0.9, color="grey", lw=0.6, ls=":")
  ax.set_xlabel("env steps")
  ax.set_ylabel("greedy success rate (20 episodes)")
  ax.set_ylim(-0.03, 1.03)
  ax.set_title("Stable-Baselines3 on FetchReach (sparse, no HER): mean over seeds, seeds thin", fontsize=10)
  ax.legend(fontsize=8, loc="lower right")
  ax.grid(alpha=0.3)
  fig.tight_layout()
  fig.savefig(args.out, dpi=120)
  print(table(groups))
  print(f"wrote {args.out}")


if __name__ == "__main__":
  main()
