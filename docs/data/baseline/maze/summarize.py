"""The hard PointMazes' rows of docs/baseline.md from the runs: per arm, seeds at 90 % greedy success and each
seed's first evaluation at >= 90 % ("-": never), the censored mean (a seed that never got there counted at
the budget), final and best success; with an output path, the curves (steps, greedy success per evaluation;
our runs also their entropy, original-start training success and buffered step share) as JSON, added to
the arms already there.

  python docs/data/baseline/maze/summarize.py runs/maze docs/data/baseline/maze/curves.json

Reads `<runs>/<setting>/<arm>/metrics.jsonl` (benchmarks/dial.py) and `<runs>/brax_<maze>_hard_*.json`
(benchmarks/brax_starts.py --out)."""

import glob
import json
import os
import sys

SETTINGS = ("point_maze_umaze_hard", "point_maze_medium_hard")
EXTRA = ("entropy", "train_success_original", "buffered_step_share")


def first_at(curve, level=0.9):
  return next((s for s, v in curve if v >= level), None)


def collect(runs):
  out = {}
  for setting in SETTINGS:
    for path in sorted(glob.glob(os.path.join(runs, setting, "*", "metrics.jsonl"))):
      rows = [json.loads(line) for line in open(path)]
      seeds = sorted({r["seed"] for r in rows})
      mine = {s: [r for r in rows if r["seed"] == s] for s in seeds}
      out[f"{setting}/ours/{path.split(os.sep)[-2]}"] = {
        "seeds": seeds,
        "curves": {s: [(int(r["steps"]), r["eval_success"]) for r in mine[s]] for s in seeds},
        "extra": {
          s: {k: [round(r[k], 4) for r in mine[s]] for k in EXTRA if k in r}
          for s, r in ((s, mine[s][0]) for s in seeds)
        },
      }
    short = setting.removeprefix("point_maze_")
    for path in sorted(glob.glob(os.path.join(runs, f"brax_{short}_*.json"))):
      data = json.load(open(path))
      for arm in ("baseline", "buffer"):
        done = [r for r in data["runs"] if r["arm"] == arm]
        if done:
          name = os.path.basename(path)[: -len(".json")]
          out[f"{setting}/brax/{name}/{arm}"] = {
            "seeds": [r["seed"] for r in done],
            "curves": {r["seed"]: [(c["steps"], c["eval_success"]) for c in r["curve"]] for r in done},
            "wall_s": {r["seed"]: r["wall_s"] for r in done},
            "starts": done[0].get("starts"),
          }
  return out


def line(name, arm):
  curves = [arm["curves"][s] for s in arm["seeds"]]
  per = [first_at(c) for c in curves]
  budget = max(c[-1][0] for c in curves)
  mean = sum(budget if p is None else p for p in per) / len(per)
  return (
    f"{name}: seeds {arm['seeds'][0]}-{arm['seeds'][-1]}, "
    + f"{sum(p is not None for p in per)}/{len(per)} at 90 %; per seed "
    + " ".join("-" if p is None else f"{p / 1000:.0f}k" for p in per)
    + f" (censored mean {mean / 1000:.0f}k, budget {budget / 1000:.0f}k); final "
    + " ".join(f"{c[-1][1]:.2f}" for c in curves)
    + "; best "
    + " ".join(f"{max(v for _, v in c):.2f}" for c in curves)
  )


if __name__ == "__main__":
  arms = collect(sys.argv[1])
  for name, arm in arms.items():
    print(line(name, arm))
  if len(sys.argv) > 2:  # the curves JSON gains (or replaces) these arms and keeps those of earlier runs
    kept = json.load(open(sys.argv[2])) if os.path.exists(sys.argv[2]) else {}
    with open(sys.argv[2], "w") as f:
      json.dump({**kept, **arms}, f)
