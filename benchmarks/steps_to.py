"""Per-seed steps to a greedy-success level, from the run folders of `train.py` or `reproduce`.

For each run folder and start ratio: how many seeds reach `--level` (default 0.9) in an evaluation,
each seed's first such step, their mean ± standard error with a seed that never got there counted at
the run's last step (censored), the same on a coarser evaluation grid (`--grid`, default 10,000 steps:
SB3's anchors evaluate every 10k), and the mean final success. The DDPG tables of docs/figure2.md and
docs/ddpg.md come from it:

  python benchmarks/steps_to.py runs/fig2_fetch_reach_ddpg_baseline runs/fig2_fetch_reach_ddpg_episodic
"""

import argparse
import collections
import json
import math
import os


def per_seed(rows, level: float = 0.9, metric: str = "eval_success") -> dict:
  """{ratio: [first step with `metric` >= level, or None, per seed in seed order]}."""
  by = collections.defaultdict(lambda: collections.defaultdict(list))
  for r in rows:
    by[r["ratio"]][r["seed"]].append(r)
  return {
    ratio: [next((r["steps"] for r in seeds[s] if r[metric] >= level), None) for s in sorted(seeds)]
    for ratio, seeds in sorted(by.items())
  }


def on_grid(steps, grid: int):
  """`steps` rounded up to the next multiple of `grid` (None stays None)."""
  return [None if s is None else grid * math.ceil(s / grid) for s in steps]


def mean_se(values) -> tuple[float, float]:
  n = len(values)
  m = sum(values) / n
  return m, (math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1) / n) if n > 1 else float("nan"))


def read(folder: str) -> list:
  return [json.loads(l) for l in open(os.path.join(folder, "metrics.jsonl"))]


def main():
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("folders", nargs="+", help="run folders (each with metrics.jsonl)")
  parser.add_argument("--level", type=float, default=0.9)
  parser.add_argument("--grid", type=int, default=10_000)
  args = parser.parse_args()
  fmt = lambda s: "–" if s is None else f"{s / 1000:.0f}k"
  print(
    f"| run | ratio | seeds at {args.level:.0%} | steps per seed | mean ± SE (censored) "
    f"| on a {args.grid // 1000}k grid | final |"
  )
  print("| --- | --- | --- | --- | --- | --- | --- |")
  for folder in args.folders:
    rows = read(folder)
    last = max(r["steps"] for r in rows)
    final = collections.defaultdict(dict)
    for r in rows:
      final[r["ratio"]][r["seed"]] = r["eval_success"]  # rows are in step order: the last one stays
    for ratio, got in per_seed(rows, args.level).items():
      m, se = mean_se([last if s is None else s for s in got])
      gm, gse = mean_se([last if s is None else s for s in on_grid(got, args.grid)])
      reached = sum(s is not None for s in got)
      fin = sum(final[ratio].values()) / len(final[ratio])
      print(
        f"| {os.path.basename(folder.rstrip('/'))} | {ratio:g} | {reached}/{len(got)} | {', '.join(map(fmt, got))} | "
        f"{m / 1000:.1f}k ± {se / 1000:.1f}k | {gm / 1000:.1f}k ± {gse / 1000:.1f}k | {fin:.2f} |"
      )


if __name__ == "__main__":
  main()
