"""The end-of-run table `train.py` prints: per arm (start ratio), how far its seeds got.

Read from a run's `metrics.jsonl` rows (one per run of the sweep and evaluation point, in step order):
an arm is one start ratio, its seeds the runs with that ratio. For each arm: the final evaluation
success averaged over seeds, how many seeds end at or above `level`, and per seed the training steps
at the first evaluation with any success and at the first one at or above `level` (None: never).
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Optional


@dataclasses.dataclass(frozen=True)
class Arm:
  ratio: float
  seeds: tuple  # seed numbers, ascending
  final: float  # mean over seeds of the last evaluation's success
  succeeded: int  # seeds whose last evaluation's success is >= level
  first: tuple  # per seed: steps at the first evaluation with success > 0, or None
  reached: tuple  # per seed: steps at the first evaluation with success >= level, or None


def arms(rows: list[dict], level: float = 0.9, metric: str = "eval_success") -> list[Arm]:
  """One `Arm` per ratio, ascending; [] when the rows carry no `metric` (an env without success)."""
  by = collections.defaultdict(lambda: collections.defaultdict(list))
  for r in rows:
    if metric in r:
      by[r["ratio"]][r["seed"]].append(r)
  out = []
  for ratio, runs in sorted(by.items()):
    seeds = sorted(runs)
    curves = [sorted(runs[s], key=lambda r: r["steps"]) for s in seeds]
    finals = [c[-1][metric] for c in curves]

    def first(curve, ok):
      return next((int(r["steps"]) for r in curve if ok(r[metric])), None)

    out.append(
      Arm(
        ratio=float(ratio),
        seeds=tuple(seeds),
        final=sum(finals) / len(finals),
        succeeded=sum(f >= level for f in finals),
        first=tuple(first(c, lambda v: v > 0) for c in curves),
        reached=tuple(first(c, lambda v: v >= level) for c in curves),
      )
    )
  return out


def steps_text(values: tuple) -> str:
  """Steps per seed as `12k 40k -` (None: never)."""
  return " ".join("-" if v is None else f"{v / 1000:.0f}k" for v in values)


def format_table(table: list[Arm], level: float = 0.9, buffer: Optional[str] = None) -> str:
  """The arms as a Markdown table; `buffer` names the start buffer in the arms' labels."""
  pct = f"{level:.0%}"
  lines = [
    f"| arm | final success | seeds at >= {pct} (end) | first success, per seed | {pct}, per seed |",
    "| --- | --- | --- | --- | --- |",
  ]
  for a in table:
    name = "baseline" if a.ratio == 0 else f"{buffer + ' ' if buffer else ''}buffer {a.ratio:.0%}"
    lines.append(
      f"| {name} | {a.final:.2f} | {a.succeeded}/{len(a.seeds)} | {steps_text(a.first)} | {steps_text(a.reached)} |"
    )
  return "\n".join(lines)
