"""Learning curves as in the paper's figures: mean with a standard-error band across seeds."""

from __future__ import annotations

import collections
import json

import numpy as np


def load(path: str) -> list[dict]:
  with open(path) as f:
    return [json.loads(l) for l in f if l.strip()]


def mean_se(rows: list[dict], metric: str, group: str = "ratio"):
  """{group value: (steps [C], mean [C], standard error [C])} over the seeds of each group."""
  by = collections.defaultdict(lambda: collections.defaultdict(list))
  steps = collections.defaultdict(dict)
  for r in rows:
    if metric in r:
      by[r[group]][r["chunk"]].append(r[metric])
      steps[r[group]][r["chunk"]] = r["steps"]
  out = {}
  for g, chunks in by.items():
    cs = sorted(chunks)
    vals = [np.asarray(chunks[c]) for c in cs]
    mean = np.array([v.mean() for v in vals])
    se = np.array([v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0 for v in vals])
    out[g] = (np.array([steps[g][c] for c in cs]), mean, se)
  return out


def curves(metrics_path: str, out_png: str, metrics=None, title: str = "", labels=None):
  """Draw each metric (default: eval_success where present, and eval_return) against training steps."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  rows = load(metrics_path)
  if metrics is None:
    metrics = [m for m in ("eval_success", "eval_return") if any(m in r for r in rows)]
  fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4), squeeze=False)
  for ax, metric in zip(axes[0], metrics):
    for g, (x, m, se) in sorted(mean_se(rows, metric).items()):
      name = (labels or {}).get(g, "baseline" if g == 0 else f"ratio {g:.0%}")
      ax.plot(x, m, label=name)
      ax.fill_between(x, m - se, m + se, alpha=0.25)
    ax.set_xlabel("training steps")
    ax.set_ylabel(metric.replace("_", " "))
    ax.grid(alpha=0.3)
    ax.legend()
  fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(out_png, dpi=110)
  plt.close(fig)
  return out_png
