"""Reproduce the paper's sparse-reward figures (paper 5.1: Figure 2 FetchReach, Figure 3 Thrower).

    python -m mjx_starts.reproduce fig2|fig3|fig3_rules|fig2_rare|fig2_joints [--out runs] [--max-chunks N] [--resume]
                                   [--plot-only] [--only SUBSTRING] [--set key=value ...]

Each arm is one config of `configs/paper/` (`fig2_*.yaml`, `fig3_*.yaml`) and runs through
`runner.run` as one vmapped program over its seeds (and its `ratios:` sweep). Then the figure is drawn
in the paper's layout, mean success with a standard-error band across seeds, one line per ratio and
the baseline in the same axes (Figure 2: PPO | DDPG panels), to `<out>/<fig>.png`, and a markdown
table to `<out>/<fig>.md`: final success per arm, steps until the mean reaches 90 % success, the
share of seeds that reach 100 %, wall-clock and card.

Figure 3 keeps only seeds with a goal hit in their first 50,000 training steps (paper 5.1.2): a run
is kept when a chunk ending at or before 50,000 steps has `train_hits_original > 0` (goal hits of
training episodes that began at an original start, so buffered restarts of an earlier hit do not
count twice; metrics files without it fall back to `train_success`), and the table says how many
were kept of how many run. The paper reports 42 seeds after the filter, so each Figure 3 arm runs more:
`seeds_needed` of the hit rate measured for that arm over its first 50,000 steps
(`benchmarks/fig3_hit_rate.py`; the rate and the count are in each config's header), and the table
marks an arm that kept fewer than 42.

`--max-chunks N` runs N more chunks per arm, `--resume` continues from the checkpoints (so a long
sweep splits into calls), `--plot-only` draws from the metrics already in `<out>/`. The wall-clock
of each arm (compile included, summed over resumed calls) and the device kind go to
`<out>/<config name>/reproduce.json`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from importlib import resources
from typing import Optional

from mjx_starts import runtime

runtime.configure()  # XLA:CPU flags before JAX starts (see mjx_starts/runtime.py)

import numpy as np

from mjx_starts import config as config_lib, plots, rules

# The package data (pyproject.toml) this command reads, on disk in a checkout and in an installed wheel: the
# paper's configs (the repo's configs/paper/) and SB3's reference curves (the repo's docs/data/anchors/).
_DATA = resources.files("mjx_starts.experiments")
CONFIG_DIR = os.fspath(_DATA / "paper")
ANCHOR_DIR = os.fspath(_DATA / "anchors")
TARGET = 0.9  # "steps to reach 90 % success": first evaluation where the mean over seeds >= 0.9
FULL_ROUNDS = 5  # a seed "reaches 100 %" with success 1.0 in this many consecutive evaluations


@dataclasses.dataclass(frozen=True)
class Figure:
  """One paper figure: panels of config names (one arm each), the success metric and the seed filter."""

  name: str
  title: str
  metric: str
  panels: tuple  # ((panel title, (config name, ...)), ...)
  hit_within: Optional[int] = None  # keep only runs with a training goal hit within this many steps
  keep: Optional[int] = None  # seeds each arm should keep after the filter (the paper's count)
  anchors: tuple = ()  # ((panel title, algo), ...): SB3's curves on the real task, drawn in grey (`anchor_curve`)


FIGURES = {
  "fig2": Figure(
    "fig2",
    "FetchReach (paper Figure 2)",
    "eval_success",
    (
      ("PPO", ("fig2_fetch_reach_ppo_baseline", "fig2_fetch_reach_ppo_episodic")),
      ("DDPG", ("fig2_fetch_reach_ddpg_baseline", "fig2_fetch_reach_ddpg_episodic")),
    ),
    anchors=(("PPO", "ppo"), ("DDPG", "ddpg")),
  ),
  "fig3": Figure(
    "fig3",
    "Thrower, PPO (paper Figure 3)",
    "eval_any_success",
    (("PPO", ("fig3_thrower_ppo_baseline", "fig3_thrower_ppo_episodic")),),
    hit_within=50_000,
    keep=42,
  ),
  # Not a paper figure: Figure 3's protocol (the env, PPO, the seed filter) with the start rules beyond the
  # paper (docs/rules.md, issue 41) in place of the episodic buffer; seeds 7000-7063.
  "fig3_rules": Figure(
    "fig3_rules",
    "Thrower, PPO: start rules beyond the paper (Figure 3 protocol)",
    "eval_any_success",
    (("PPO", ("fig3_thrower_ppo_learnability", "fig3_thrower_ppo_novelty", "fig3_thrower_ppo_learnability_keep")),),
    hit_within=50_000,
  ),
  # Not a paper figure: Figure 2's protocol where the goal is rare (FetchReach at a 3 cm goal radius, the
  # dial's `fetch_reach_r030`: random actions touch the goal in 6.6 % of episodes; docs/dial.md).
  "fig2_rare": Figure(
    "fig2_rare",
    "FetchReach, goal radius 3 cm (Figure 2 protocol, rare goal)",
    "eval_success",
    (
      ("PPO", ("fig2_rare_fetch_reach_r030_ppo_baseline", "fig2_rare_fetch_reach_r030_ppo_episodic")),
      ("DDPG", ("fig2_rare_fetch_reach_r030_ddpg_baseline", "fig2_rare_fetch_reach_r030_ddpg_episodic")),
    ),
  ),
  # Not a paper figure: Figure 2's PPO protocol on our harder 4-joint FetchReach (docs/environments.md).
  "fig2_joints": Figure(
    "fig2_joints",
    "FetchReachJoints, PPO (Figure 2 protocol)",
    "eval_success",
    (("PPO", ("fig2_fetch_reach_joints_ppo_baseline", "fig2_fetch_reach_joints_ppo_episodic")),),
  ),
}


def arms(fig: Figure, only: str = "") -> list[str]:
  """The figure's config names (each arm's run folder too), those containing `only` if given."""
  return [name for _, names in fig.panels for name in names if only in name]


def load_config(name: str, overrides: tuple = ()):
  return config_lib.load(os.path.join(CONFIG_DIR, name + ".yaml"), overrides)


# --- the seed filter (paper 5.1.2) ------------------------------------------------------------------
def hit_runs(rows: list[dict], within: int) -> set:
  """(ratio, seed) of the runs with a goal hit from an original start in a chunk ending at or before
  `within` steps (`train_hits_original`, else `train_success` for older metrics files)."""
  return {
    (r["ratio"], r["seed"])
    for r in rows
    if r["steps"] <= within and r.get("train_hits_original", r.get("train_success", 0.0)) > 0
  }


def seeds_needed(hits: int, measured: int, keep: int = 42, confidence: float = 0.95, multiple: int = 8) -> int:
  """Seeds to run so that at least `keep` pass the seed filter, from `hits` of `measured` seeds that
  passed it in a measurement: the smallest multiple of `multiple` (a sweep then splits over 1, 2, 4 or
  8 devices) for which at least `keep` pass with probability `confidence`. The pass rate is uncertain
  after a few seeds, so the probability is the Beta-Binomial predictive one (uniform prior on the
  rate, updated with the measurement), not the Binomial at the measured rate."""
  import scipy.stats

  if not 0 < hits <= measured:
    raise ValueError(f"hits: got {hits} of {measured}; allowed: 1 to {measured} (no hit leaves nothing to plan on)")
  n = multiple
  while scipy.stats.betabinom.sf(keep - 1, n, hits + 1, measured - hits + 1) < confidence:
    n += multiple
  return n


def keep_runs(rows: list[dict], within: Optional[int]) -> list[dict]:
  if within is None:
    return rows
  kept = hit_runs(rows, within)
  return [r for r in rows if (r["ratio"], r["seed"]) in kept]


# --- the table's numbers ------------------------------------------------------------------------------
def summarize(rows: list[dict], metric: str) -> dict:
  """{ratio: stats} over the runs in `rows`, each a measure that can tell arms apart:

  - ``final`` / ``final_se``: the mean and standard error over seeds of the last evaluation;
  - ``auc`` / ``auc_se``: each seed's mean success over all its evaluations (the area under its success
    curve over the run's length, in [0, 1]), mean and standard error over seeds;
  - ``steps_to_target``: steps until the mean curve first reaches `TARGET` (None: never);
  - ``seed_target`` / ``seed_target_se`` / ``seed_target_n``: each seed's first evaluation at or above
    `TARGET`, mean and standard error over seeds, a seed that never gets there counted at its last
    evaluation's steps (censored, so the mean is a lower bound when ``seed_target_n`` < seeds);
  - ``full_share`` / ``full_seeds``: the share (count) of seeds with `FULL_ROUNDS` consecutive
    evaluations at 1.0, and ``learned`` / ``learned_se``: the steps of the first evaluation of such a
    streak, mean and standard error over those seeds (None when no seed has one).
  """
  out = {}
  for ratio, (steps, mean, se) in sorted(plots.mean_se(rows, metric).items()):
    series: dict = {}
    for r in rows:
      if r["ratio"] == ratio and metric in r:
        series.setdefault(r["seed"], []).append((r["chunk"], r["steps"], r[metric]))
    aucs, learned, to_target, reached_n = [], [], [], 0
    for s in series.values():
      s = sorted(s)
      values = [v for _, _, v in s]
      aucs.append(float(np.mean(values)))
      first = next((st for _, st, v in s if v >= TARGET - 1e-9), None)
      reached_n += first is not None
      to_target.append(s[-1][1] if first is None else first)
      at = _streak_start(values, FULL_ROUNDS)
      if at is not None:
        learned.append(s[at][1])
    reached = np.nonzero(mean >= TARGET - 1e-9)[0]
    out[ratio] = {
      "seeds": len(series),
      "final": float(mean[-1]),
      "final_se": float(se[-1]),
      "auc": float(np.mean(aucs)),
      "auc_se": _se(aucs),
      "steps_to_target": int(steps[reached[0]]) if len(reached) else None,
      "seed_target": float(np.mean(to_target)),
      "seed_target_se": _se(to_target),
      "seed_target_n": reached_n,
      "full_share": len(learned) / len(series),
      "full_seeds": len(learned),
      "learned": float(np.mean(learned)) if learned else None,
      "learned_se": _se(learned) if learned else None,
      "curve": (steps, mean, se),
    }
  return out


def _se(values) -> float:
  return float(np.std(values, ddof=1) / np.sqrt(len(values))) if len(values) > 1 else 0.0


def _streak_start(values, n: int):
  """Index of the first evaluation that begins `n` consecutive values at 1.0 (None: no such streak)."""
  cur = 0
  for i, v in enumerate(values):
    cur = cur + 1 if v >= 1.0 else 0
    if cur == n:
      return i - n + 1
  return None


# --- running ----------------------------------------------------------------------------------------
def run(
  fig: Figure,
  out: str,
  resume: bool = False,
  max_chunks: Optional[int] = None,
  only: str = "",
  overrides: tuple = (),
  progress: bool = True,
):
  """Train every arm of `fig` (each one vmapped program); records wall-clock and card per arm."""
  import jax

  from mjx_starts import runner

  for name in arms(fig, only):
    cfg = load_config(name, overrides)
    folder = os.path.join(out, cfg.name)
    record_path = os.path.join(folder, "reproduce.json")
    algo, *_ = runner.build(cfg)
    if resume and _last_chunk(os.path.join(folder, "metrics.jsonl")) >= algo.num_chunks:
      print(f"{cfg.name}: complete ({algo.num_chunks} chunks), skipped")
      continue
    t0 = time.time()
    folder, loop_s = runner.run(cfg, out, resume=resume, max_chunks=max_chunks, progress=progress)
    wall = time.time() - t0
    record = _read_json(record_path) if resume else {}
    record = {
      "wall_s": record.get("wall_s", 0.0) + wall,
      "loop_s": record.get("loop_s", 0.0) + loop_s,
      "calls": record.get("calls", 0) + 1,
      "device": jax.devices()[0].device_kind,
      "chunks": _last_chunk(os.path.join(folder, "metrics.jsonl")),
      "num_chunks": algo.num_chunks,
    }
    with open(record_path, "w") as f:
      json.dump(record, f, indent=1)
    print(f"{cfg.name}: {wall:.0f} s this call, {record['chunks']}/{algo.num_chunks} chunks")


def _last_chunk(metrics_path: str) -> int:
  if not os.path.exists(metrics_path):
    return 0
  return max((r["chunk"] for r in plots.load(metrics_path)), default=0)


def _read_json(path: str) -> dict:
  if not os.path.exists(path):
    return {}
  with open(path) as f:
    return json.load(f)


# --- the figure and the table -------------------------------------------------------------------------
def _line_label(cfg, ratio: float) -> str:
  if not rules.get(cfg.starts.buffer).has_buffer:
    return "baseline"
  keep = f" keep {cfg.starts.learn_keep:g}" if cfg.starts.buffer == "learnability" and cfg.starts.learn_keep else ""
  return f"{cfg.starts.buffer}{keep} {ratio:.0%}"


def draw(fig: Figure, out: str) -> tuple[str, str, list[dict]]:
  """Draw `<out>/<fig>.png` and write `<out>/<fig>.md` from the arms' metrics and the configs they ran
  with (`<out>/<arm>/config.yaml`); returns (png, md, table rows). Arms without metrics are left out
  (and named in the table)."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  table, missing = [], []
  mpl_fig, axes = plt.subplots(1, len(fig.panels), figsize=(5.5 * len(fig.panels), 4), squeeze=False)
  for ax, (panel, names) in zip(axes[0], fig.panels):
    lines = []
    for name in names:
      arm = _arm(fig, out, panel, name)
      if arm is None:
        missing.append(name)
        continue
      table += arm[0]
      lines += arm[1]
    _draw_panel(ax, fig, panel, names, lines)
  mpl_fig.suptitle(fig.title)
  mpl_fig.tight_layout()
  os.makedirs(out, exist_ok=True)
  png = os.path.join(out, f"{fig.name}.png")
  mpl_fig.savefig(png, dpi=120)
  plt.close(mpl_fig)

  md = os.path.join(out, f"{fig.name}.md")
  with open(md, "w") as f:
    f.write(markdown(fig, table, missing))
  return png, md, table


# A table row's statistics from `summarize`, in the row's order, and their value for a ratio with no kept seed.
_ROW_STATS = (
  ("seeds", 0), ("final", None), ("final_se", None), ("steps_to_target", None), ("seed_target", None),
  ("seed_target_se", None), ("seed_target_n", 0), ("full_share", None), ("full_seeds", 0), ("auc", None),
  ("auc_se", None), ("learned", None), ("learned_se", None),
)  # fmt: skip


def _arm(fig: Figure, out: str, panel: str, name: str):
  """One arm of `fig` from `<out>/<name>/`: (table rows, curves), one of each per ratio it ran (a curve
  only where seeds were kept: (ratio, label, legend entry, (steps, mean, se))); None without metrics."""
  path = os.path.join(out, name, "metrics.jsonl")
  if not os.path.exists(path):
    return None
  ran = os.path.join(out, name, "config.yaml")  # the config this arm ran with (runner writes it)
  cfg = config_lib.load(ran) if os.path.exists(ran) else load_config(name)
  rows = plots.load(path)
  run_seeds = {(r["ratio"], r["seed"]) for r in rows}
  record = _read_json(os.path.join(out, cfg.name, "reproduce.json"))
  stats = summarize(keep_runs(rows, fig.hit_within), fig.metric)
  table, curves = [], []
  for ratio in sorted({r for r, _ in run_seeds}):
    s = stats.get(ratio)
    label = _line_label(cfg, ratio)
    seeds_run = sum(1 for r, _ in run_seeds if r == ratio)
    table.append(
      {"arm": f"{panel} {label}", "config": cfg.name, "ratio": ratio, "seeds_run": seeds_run,
       **{k: s[k] if s else empty for k, empty in _ROW_STATS},
       "wall_s": record.get("wall_s"), "device": record.get("device")}
    )  # fmt: skip
    if s:
      shown = label if fig.hit_within is None else f"{label} ({s['seeds']}/{seeds_run} seeds)"
      curves.append((ratio, label, shown, s["curve"]))
  return table, curves


def _draw_panel(ax, fig: Figure, panel: str, names: tuple, lines: list):
  """One panel: each arm's curves (`_arm`) with their standard-error bands, SB3's reference curves where
  `fig.anchors` names the panel, and "not run" where no arm has metrics."""
  import matplotlib.ticker

  used = set()
  for ratio, label, shown, (x, m, se) in lines:
    k = round(ratio * 10)
    color = "black" if label == "baseline" else f"C{k % 10}"  # one color per ratio in all panels
    while color in used and color != "black":  # arms at the same ratio (e.g. two start rules): the next color
      k += 1
      color = f"C{k % 10}"
    used.add(color)
    ax.plot(x, m, label=shown, color=color)
    ax.fill_between(x, np.clip(m - se, 0, 1), np.clip(m + se, 0, 1), color=color, alpha=0.2)
  for algo in (a for p, a in fig.anchors if p == panel):
    curve = anchor_curve(algo)
    if curve is not None:
      x, m, n = curve
      label = f"SB3 {algo.upper()} on the real FetchReach-v4 ({n} seed{'s' if n > 1 else ''})"
      ax.plot(x, m, color="0.55", linestyle="--", marker=".", label=label)
  ax.set_title(panel)
  ax.set_xlabel("training steps")
  ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
  ax.set_ylabel("success rate" + (" (any of the evaluation episodes)" if fig.metric == "eval_any_success" else ""))
  ax.set_ylim(-0.02, 1.02)
  ax.grid(alpha=0.3)
  if ax.get_legend_handles_labels()[0]:
    ax.legend(loc="lower right", fontsize=8)
  if not lines:
    text = "not run:\n" + "\n".join(names)
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=8, color="gray")


def anchor_curve(algo: str, folder: str = ANCHOR_DIR):
  """Stable-Baselines3's greedy success on Gymnasium-Robotics' FetchReach-v4 (``real_<algo>_seed*.json``
  of `benchmarks/anchors/sb3.py`): (steps, mean over seeds, seeds) at the evaluations all seeds have,
  or None when there is none."""
  import glob

  runs = []
  for path in sorted(glob.glob(os.path.join(folder, f"real_{algo}_seed*.json"))):
    with open(path) as f:
      runs.append({e["step"]: e["success"] for e in json.load(f)["evals"]})
  if not runs:
    return None
  steps = sorted(set.intersection(*(set(r) for r in runs)))
  return np.array(steps), np.array([np.mean([r[st] for r in runs]) for st in steps]), len(runs)


def markdown(fig: Figure, table: list[dict], missing: list[str] = ()) -> str:
  lines = [
    f"## {fig.title}",
    "",
    f"Metric `{fig.metric}`; ± is the standard error across seeds. Final: the last evaluation. "
    "AUC: each seed's mean success over all evaluations (area under its curve, 0 to 1). "
    f"Steps to {TARGET:.0%}: first evaluation where the mean over seeds reaches it; per seed: each seed's "
    "first evaluation at it, mean ± standard error, a seed that never reaches it counted at the run's end "
    "(how many reach it in brackets). Reaching 100 %: "
    f"success 1.0 in {FULL_ROUNDS} consecutive evaluations; steps to 100 %: where that streak begins, "
    "over the seeds that reach it. Wall-clock: the arm's whole program (all its ratios), "
    "compile included.",
    "",
  ]
  if fig.hit_within is not None:
    lines += [
      f"Seed filter (paper 5.1.2): only seeds with a training goal hit within their first "
      f"{fig.hit_within:,} steps are kept; 'seeds' shows kept / run"
      + (f", marked where fewer than the paper's {fig.keep} were kept" if fig.keep else "")
      + ".",
      "",
    ]
  lines += [
    "| arm | seeds | final success | AUC | steps to 90 % | steps to 90 % per seed | seeds reaching 100 % "
    "| steps to 100 % | wall-clock | device |",
    "|---|---|---|---|---|---|---|---|---|---|",
  ]
  for t in table:
    seeds = f"{t['seeds']} / {t['seeds_run']}" if fig.hit_within is not None else f"{t['seeds']}"
    if fig.keep and t["seeds"] < fig.keep:
      seeds += f" (fewer than {fig.keep})"
    final = "–" if t["final"] is None else f"{t['final']:.3f} ± {t['final_se']:.3f}"
    reach = "never" if t["steps_to_target"] is None else f"{t['steps_to_target']:,}"
    per_seed = "–"
    if t["seed_target"] is not None:
      per_seed = f"{t['seed_target']:,.0f} ± {t['seed_target_se']:,.0f} ({t['seed_target_n']}/{t['seeds']})"
    if t["final"] is None:
      reach = "–"
    full = "–" if t["full_share"] is None else f"{t['full_share']:.0%} ({t['full_seeds']}/{t['seeds']})"
    auc = "–" if t["auc"] is None else f"{t['auc']:.3f} ± {t['auc_se']:.3f}"
    learned = "–" if t["learned"] is None else f"{t['learned']:,.0f} ± {t['learned_se']:,.0f}"
    wall = "–" if t["wall_s"] is None else f"{t['wall_s']:.0f} s"
    lines.append(
      f"| {t['arm']} | {seeds} | {final} | {auc} | {reach} | {per_seed} | {full} | {learned} | {wall} "
      f"| {t['device'] or '–'} |"
    )
  if missing:
    lines += ["", "No metrics yet for: " + ", ".join(missing)]
  return "\n".join(lines) + "\n"


def main(argv=None):
  parser = argparse.ArgumentParser(
    prog="python -m mjx_starts.reproduce", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
  )
  parser.add_argument("figure", choices=sorted(FIGURES))
  parser.add_argument("--out", default="runs", help="folder for run folders and the figure (default: runs)")
  parser.add_argument("--max-chunks", type=int, default=None, help="run at most this many more chunks per arm")
  parser.add_argument("--resume", action="store_true", help="continue each arm from its last checkpoint")
  parser.add_argument("--plot-only", action="store_true", help="draw the figure and table from existing metrics")
  parser.add_argument("--only", default="", help="run only the arms whose config name contains this")
  parser.add_argument(
    "--set",
    dest="overrides",
    action="append",
    default=[],
    metavar="KEY=VALUE",
    help="config override for every arm (e.g. num_seeds=2), repeatable",
  )
  parser.add_argument("--no-progress", action="store_true")
  args = parser.parse_args(argv)
  fig = FIGURES[args.figure]
  overrides = tuple(args.overrides)
  if any(o.split("=", 1)[0].strip() == "name" for o in overrides):
    parser.exit(2, "config error: name: cannot be set here (each arm runs in <out>/<its config name>)\n")
  try:  # an override may suit only the arms selected (ratios=[0.4] needs a buffer)
    for name in arms(fig, args.only):
      load_config(name, overrides)
  except config_lib.ConfigError as e:
    parser.exit(2, f"config error: {e}\n")
  if not args.plot_only:
    from mjx_starts import checkpoint, runner

    try:
      run(
        fig,
        args.out,
        resume=args.resume,
        max_chunks=args.max_chunks,
        only=args.only,
        overrides=overrides,
        progress=not args.no_progress,
      )
    except runner.NonFiniteError as e:
      parser.exit(3, f"stopped: {e}\n")
    except checkpoint.CheckpointError as e:  # as train.py: a checkpoint that cannot be resumed, in one line
      parser.exit(5, f"resume: {e}\n")
  png, md, _ = draw(fig, args.out)
  with open(md) as f:
    print(f.read())
  print(f"figure: {png}\ntable: {md}")


if __name__ == "__main__":
  main(sys.argv[1:])
