"""DDPG's dense-reward check: ours on Brax's MJX inverted_pendulum beside SB3's on Gymnasium's InvertedPendulum-v5.

  python train.py --config configs/inverted_pendulum_ddpg.yaml --out runs            # ours, 3 seeds x 30k
  .venv-anchors/bin/python benchmarks/anchors/sb3.py --env pendulum --algo ddpg --seeds 0 1 2 \\
      --steps 30000 --eval-every 2500 --eval-episodes 10 --out docs/data/anchors            # SB3, the same
  python benchmarks/dense_check.py runs/inverted_pendulum_ddpg/metrics.jsonl \\
      docs/data/anchors/pendulum_ddpg_seed*.json --out docs/dense_pendulum.png

Both evaluate greedy episodes (up to 1,000 steps, +1 per step while the pole stands) from the env's own
starts. Prints, per agent, the greedy return at each common evaluation step (mean over seeds and each
seed), the first step where each seed reaches 1,000, and draws both curves on one plot.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from mjx_starts import plots  # noqa: E402

FULL = 1000.0


def ours(path: str) -> dict:
  """{seed: {step: greedy return}} from our run's metrics.jsonl."""
  out: dict = {}
  for r in plots.load(path):
    if "eval_return" in r:
      out.setdefault(r["seed"], {})[int(r["steps"])] = float(r["eval_return"])
  return out


def sb3(paths: list[str]) -> dict:
  out = {}
  for p in paths:
    with open(p) as f:
      r = json.load(f)
    out[r["seed"]] = {int(e["step"]): float(e["return"]) for e in r["evals"]}
  return out


def first_full(curve: dict):
  return next((s for s in sorted(curve) if curve[s] >= FULL - 1e-6), None)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("ours", help="our run's metrics.jsonl")
  p.add_argument("sb3", nargs="+", help="SB3's pendulum_ddpg_seed*.json")
  p.add_argument("--out", default="docs/dense_pendulum.png")
  args = p.parse_args(argv)
  agents = {
    "ours (Brax MJX inverted_pendulum)": ours(args.ours),
    "SB3 DDPG (Gymnasium InvertedPendulum-v5)": sb3(args.sb3),
  }

  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, ax = plt.subplots(figsize=(7, 4))
  for (name, runs), color in zip(agents.items(), ("tab:orange", "tab:gray")):
    steps = sorted(set.intersection(*(set(c) for c in runs.values())))
    mean = np.array([np.mean([c[s] for c in runs.values()]) for s in steps])
    for c in runs.values():
      xs = sorted(c)
      ax.plot(xs, [c[x] for x in xs], color=color, alpha=0.3, lw=0.8)
    ax.plot(steps, mean, color=color, lw=2, label=f"{name}, {len(runs)} seeds")
    print(f"\n{name}: greedy return, mean over {len(runs)} seeds (each seed)")
    print("| steps | mean | per seed |\n| --- | --- | --- |")
    for s, m in zip(steps, mean):
      print(f"| {s} | {m:.1f} | {' '.join(f'{runs[k][s]:.0f}' for k in sorted(runs))} |")
    print("first evaluation at 1,000, per seed:", [first_full(runs[k]) for k in sorted(runs)])
  ax.set_xlabel("env steps")
  ax.set_ylabel("greedy return (1,000 = never falls)")
  ax.set_title("DDPG, inverted pendulum: ours vs Stable-Baselines3")
  ax.grid(alpha=0.3)
  ax.legend()
  fig.tight_layout()
  fig.savefig(args.out, dpi=110)
  print(f"\nwrote {args.out}")


if __name__ == "__main__":
  main()
