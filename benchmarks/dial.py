"""The difficulty dial: how much a start buffer gains against how rare the goal is (docs/dial.md).

  python benchmarks/dial.py                                   # the whole dial: every setting of envs.DIAL
  python benchmarks/dial.py --settings fetch_reach_r030 --seeds 6 --budget ppo=200000,ddpg=50000
  python benchmarks/dial.py --smoke                           # tiny: one setting per env, 2 seeds, 2-4 chunks
  python benchmarks/dial.py --report-only                     # table, JSON and figure from what has run

For each setting (a registry name of `envs.DIAL`) five arms train at a fixed budget, each arm one vmapped
program over its seeds through `mjx_starts.runner` (the trainer `train.py` and `reproduce` run):

- PPO baseline, PPO episodic 40 %, PPO flat TD-prioritized 40 %;
- DDPG (today's defaults: TD3's changes and the target clip) baseline, DDPG episodic 60 %.

The arms' hyperparameters are the shipped ones: FetchReach's PPO and DDPG are Figure 2's configs
(`configs/paper/fig2_fetch_reach_*`), PointMass's PPO is the demo's (`configs/default.yaml`) and its DDPG
Figure 2's DDPG; the episodic buffer is Figure 2's (100 classes of 10, buffered starts after 10,000
steps), the flat one the demo's (horizon 25, 4,096 states, every 4th visited state, TD-prioritized).
Every arm evaluates greedily (PPO: the mean action; Figure 2's PPO configs sample, so the dial sets
``ppo.deterministic_eval: true``), from the original starts only.

By name only, not in the default sweep: the hard PointMazes of the strongest-baseline table
(`--settings point_maze_umaze_hard`, `point_maze_medium_hard`: `SETTINGS`, docs/baseline.md) and a sixth
arm, PPO with the learnability rule (`--arms ppo_learnability_40`, docs/rules.md).

Per arm it reports steps to 90 % greedy success (each seed's first evaluation at >= 90 %, a seed that
never gets there counted at its last evaluation: a censored mean, ± standard error), the seeds reaching
90 %, and the AUC (each seed's mean success over its evaluations), from `mjx_starts.reproduce.summarize`;
per buffer arm its gain: the baseline's steps to 90 % over the buffer arm's, and the seeds learned (the
buffer arm's seeds at 90 % minus the baseline's). The random touch rate of each setting (the share of
4,096 uniform-random episodes that are ever within the goal radius: `benchmarks/env_speed.py --rates`)
goes to `<out>/rates.json`; the table to `<out>/dial.md`, everything to `<out>/dial.json`, and the
figure, gain and seeds learned against the touch rate, to `<out>/dial.png`.

Resumable: each (setting, arm) trains in `<out>/<setting>/<arm>/` with checkpoints every
`--checkpoint-every` evaluations, and when it is done its summary goes to `<out>/<setting>/<arm>.json`.
Rerunning the same command skips finished arms and continues an unfinished one from its last checkpoint;
a larger budget continues the arms from where they stopped; other seeds or settings start the arm afresh.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import sys
import time
import warnings
from typing import Optional

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from mjx_starts import runtime  # noqa: E402

runtime.configure()  # XLA:CPU flags before JAX starts

import yaml  # noqa: E402

import envs  # noqa: E402
from mjx_starts import config as config_lib, plots  # noqa: E402
from mjx_starts.experiments import reproduce

LEVEL = reproduce.TARGET  # 90 % greedy success
BUDGET = {"ppo": 400_000, "ddpg": 80_000}
SEEDS = 6  # even: the sweep splits over a 2-core CPU's two host devices
FIRST_SEED = 3000  # seeds not used for tuning anything (the DDPG was tuned on 1000-1009)

# The settings dial.py runs: the dial's (envs.DIAL) and, by name only (not in the default sweep), the hard
# PointMazes of the strongest-baseline table (docs/baseline.md, issue 39), which are not a dial of one env.
SETTINGS = {**envs.DIAL, "point_maze": {"point_maze_umaze_hard": {}, "point_maze_medium_hard": {}}}
SETTING_NAMES = tuple(name for settings in SETTINGS.values() for name in settings)

# The agents' base configs per env family (a key of SETTINGS), with what the dial changes in them.
BASES = {
  "fetch_reach": {
    "ppo": ("configs/paper/fig2_fetch_reach_ppo_baseline.yaml", ("ppo.deterministic_eval=true",)),
    "ddpg": ("configs/paper/fig2_fetch_reach_ddpg_baseline.yaml", ()),
  },
  "point_mass_far": {
    "ppo": ("configs/default.yaml", ("eval={every: 9600, episodes: 16}",)),
    "ddpg": ("configs/paper/fig2_fetch_reach_ddpg_baseline.yaml", ()),
  },
  # The PointMazes: the maze PPO (configs/point_maze.yaml: the demo's with Brax PPO's optimizer choices,
  # update and entropy 0.02, tuned on the UMaze's tuning seeds) and Figure 2's DDPG with TD3's changes, their
  # hyperparameters unchanged but for what the task forces: rewards of 0 and 1 (the critic's target clip
  # reads them), and evaluations of whole episodes (300 / 600 steps) every 19,200 steps (PPO: 10 updates of
  # 1,920; 20 episodes, as Brax's PPO runs here, since 2026-12-24, 16 before) or 10,000 (DDPG, 16), as more
  # frequent ones of such long episodes would cost more than training.
  "point_maze": {
    "ppo": ("configs/point_maze.yaml", ("eval={every: 19200, episodes: 20}",)),
    "ddpg": (
      "configs/paper/fig2_fetch_reach_ddpg_baseline.yaml",
      ("eval={every: 10000, episodes: 16}", "ddpg.reward_range=[0, 1]"),
    ),
  },
}
# What a buffer arm changes per family: the flat buffer's horizon is half the episode, as on the demo
# (25 of 50 steps), so a buffered start may run 150 of the UMaze's 300 steps (300 of the Medium's 600).
BUFFER_OVERRIDES = {
  "point_maze": {"point_maze_umaze_hard": ("starts.horizon=150",), "point_maze_medium_hard": ("starts.horizon=300",)},
}
EPISODIC = "starts={buffer: episodic, num_main: 100, num_sub: 10, start_after: 10000}"
FLAT_TD = "starts={buffer: flat, horizon: 25, prioritized: true, capacity: 4096, store_every: 4}"
# The learnability rule (docs/rules.md) with its defaults, storing as the flat buffer does
LEARNABILITY = "starts={buffer: learnability, horizon: 25, capacity: 4096, store_every: 4}"
# The novelty rule (docs/rules.md) with its defaults (cells of 0.1 over the first 2 qpos coordinates)
NOVELTY = "starts={buffer: novelty, horizon: 25, capacity: 4096, store_every: 4}"


@dataclasses.dataclass(frozen=True)
class Arm:
  name: str  # its folder and file name within a setting
  agent: str
  label: str
  overrides: tuple
  ratio: float


ARMS = (
  Arm("ppo_baseline", "ppo", "PPO baseline", ("starts={buffer: none}", "ratios=null"), 0.0),
  Arm("ppo_episodic_40", "ppo", "PPO episodic 40 %", (EPISODIC, "ratios=[0.4]"), 0.4),
  Arm("ppo_flat_td_40", "ppo", "PPO flat TD 40 %", (FLAT_TD, "ratios=[0.4]"), 0.4),
  Arm("ppo_learnability_40", "ppo", "PPO learnability 40 %", (LEARNABILITY, "ratios=[0.4]"), 0.4),
  Arm("ppo_novelty_40", "ppo", "PPO novelty 40 %", (NOVELTY, "ratios=[0.4]"), 0.4),
  Arm("ddpg_baseline", "ddpg", "DDPG baseline", ("starts={buffer: none}", "ratios=null"), 0.0),
  Arm("ddpg_episodic_60", "ddpg", "DDPG episodic 60 %", (EPISODIC, "ratios=[0.6]"), 0.6),
)
# Beyond the dial's five (run only when --arms names them; the table lists them, the summary, figure and
# estimate do not): DDPG's episodic arm with the replay by origin (`ddpg.origin_share`, docs/rules.md), and
# DDPG with the learnability and novelty rules.
EXTRA_ARMS = tuple(
  Arm(
    f"ddpg_episodic_60_origin{round(100 * share)}",
    "ddpg",
    f"DDPG episodic 60 % + replay by origin {share}",
    (EPISODIC, "ratios=[0.6]", f"ddpg.origin_share={share}"),
    0.6,
  )
  for share in (0.9,)
) + (
  # DDPG with the learnability and novelty rules at the episodic arm's 60 % (docs/rules.md)
  Arm("ddpg_learnability_60", "ddpg", "DDPG learnability 60 %", (LEARNABILITY, "ratios=[0.6]"), 0.6),
  Arm("ddpg_novelty_60", "ddpg", "DDPG novelty 60 %", (NOVELTY, "ratios=[0.6]"), 0.6),
  # learnability with the success-gated ratio (rules/success_gate.py, its defaults)
  Arm(
    "ppo_learnability_40_gate",
    "ppo",
    "PPO learnability 40 % + success gate",
    (LEARNABILITY, "ratios=[0.4]", "starts.ratio_gate=success"),
    0.4,
  ),
  Arm(
    "ddpg_learnability_60_gate",
    "ddpg",
    "DDPG learnability 60 % + success gate",
    (LEARNABILITY, "ratios=[0.6]", "starts.ratio_gate=success"),
    0.6,
  ),
  # learnability sparing a quarter of its slots for states solved at least once (`learn_keep`, docs/rules.md)
  Arm(
    "ppo_learnability_40_keep",
    "ppo",
    "PPO learnability 40 % keep 0.25",
    (LEARNABILITY, "ratios=[0.4]", "starts.learn_keep=0.25"),
    0.4,
  ),
  Arm(
    "ddpg_learnability_60_keep",
    "ddpg",
    "DDPG learnability 60 % keep 0.25",
    (LEARNABILITY, "ratios=[0.6]", "starts.learn_keep=0.25"),
    0.6,
  ),
)
ARM = {a.name: a for a in ARMS + EXTRA_ARMS}
# The dial's own five arms (the default sweep and the README's columns); the others (the learnability and
# novelty rules, DDPG's replay by origin) are run by name
DIAL_ARMS = ("ppo_baseline", "ppo_episodic_40", "ppo_flat_td_40", "ddpg_baseline", "ddpg_episodic_60")


def family(setting: str) -> str:
  """The base env (a key of `SETTINGS`) that `setting` belongs to."""
  for base, settings in SETTINGS.items():
    if setting in settings:
      return base
  raise ValueError(f"setting: got {setting!r}; allowed: {', '.join(SETTING_NAMES)}")


def arm_config(setting: str, arm: Arm, budget: int, seeds: int, first_seed: int, checkpoint_every: int):
  """The run config of `arm` at `setting`: its agent's base config with the arm's start buffer."""
  path, base_overrides = BASES[family(setting)][arm.agent]
  buffer_overrides = BUFFER_OVERRIDES.get(family(setting), {}).get(setting, ()) if arm.ratio > 0 else ()
  overrides = (
    *base_overrides,
    *arm.overrides,
    *buffer_overrides,
    f"name={arm.name}",
    f"env={setting}",
    f"total_steps={budget}",
    f"num_seeds={seeds}",
    f"seed={first_seed}",
    f"checkpoint_every={checkpoint_every}",
  )
  return config_lib.load(os.path.join(ROOT, path), overrides)


# --- the numbers ----------------------------------------------------------------------------------
def arm_stats(rows: list[dict]) -> dict:
  """Steps to 90 % per seed (censored mean ± SE, seeds reaching it) and AUC of one arm's metrics rows."""
  (ratio, s), *more = reproduce.summarize(rows, "eval_success").items()
  if more:
    raise ValueError(f"an arm runs one ratio; got {[ratio] + [r for r, _ in more]}")
  return {
    "seeds": s["seeds"],
    "reached": s["seed_target_n"],
    "steps_to_90": s["seed_target"],
    "steps_to_90_se": s["seed_target_se"],
    "auc": s["auc"],
    "auc_se": s["auc_se"],
    "final": s["final"],
    "last_step": int(max(r["steps"] for r in rows)),
  }


def gain(baseline: dict, buffered: dict) -> dict:
  """The buffer arm's gain over its baseline (both `arm_stats`): ``gain`` = baseline steps to 90 % over
  the buffer arm's (None when no seed of either reaches 90 %: both sit at the budget), ``censored`` when
  a seed of either arm never reached it (then the gain is a censored ratio: a lower bound when only the
  baseline is censored), and ``seeds_learned`` = the buffer arm's seeds at 90 % minus the baseline's."""
  learned = buffered["reached"] - baseline["reached"]
  censored = baseline["reached"] < baseline["seeds"] or buffered["reached"] < buffered["seeds"]
  if baseline["reached"] == 0 and buffered["reached"] == 0:
    return {"gain": None, "censored": True, "seeds_learned": learned}
  return {"gain": baseline["steps_to_90"] / buffered["steps_to_90"], "censored": censored, "seeds_learned": learned}


def gains(results: dict) -> dict:
  """{setting: {buffer arm: `gain`}} for every buffer arm whose baseline has run too."""
  out = {}
  for setting, arms in results.items():
    for name, stats in arms.items():
      base = f"{ARM[name].agent}_baseline"
      if ARM[name].ratio > 0 and base in arms:
        out.setdefault(setting, {})[name] = gain(arms[base]["stats"], stats["stats"])
  return out


def fmt_steps(v: float) -> str:
  return f"{v / 1000:.1f}k"


def fmt_gain(cell: dict) -> str:
  """A `gain` as the tables show it: the ratio, "(c)" when censored, or "none learned"."""
  if cell["gain"] is None:
    return "none learned"
  return f"{cell['gain']:.2f}" + (" (c)" if cell["censored"] else "")


def table(results: dict, rates: dict) -> str:
  """The dial's Markdown table: one row per (setting, arm), settings in the dial's order."""
  g = gains(results)
  lines = [
    "| setting | random touch rate | arm | seeds at 90 % | steps to 90 % (censored mean ± SE) | AUC | gain | "
    "seeds learned | wall-clock |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for setting in sorted(results, key=order):
    rate = rates.get(setting, {}).get("random", {}).get("touch")
    for arm in ARM.values():
      if arm.name not in results[setting]:
        continue
      r = results[setting][arm.name]
      s = r["stats"]
      cell = g.get(setting, {}).get(arm.name)
      if cell is None:
        shown_gain, shown_learned = "–", "–"
      else:
        shown_gain, shown_learned = fmt_gain(cell), f"{cell['seeds_learned']:+d}"
      lines.append(
        f"| {setting} | {'–' if rate is None else f'{rate:.2%}'} | {arm.label} | {s['reached']}/{s['seeds']} | "
        f"{fmt_steps(s['steps_to_90'])} ± {fmt_steps(s['steps_to_90_se'])} | {s['auc']:.3f} ± {s['auc_se']:.3f} | "
        f"{shown_gain} | {shown_learned} | {r['wall_s']:.0f} s |"
      )
  return "\n".join(lines) + "\n"


def order(setting: str) -> int:
  return SETTING_NAMES.index(setting)


# --- running ----------------------------------------------------------------------------------------
def _same_but_budget(folder: str, cfg) -> Optional[bool]:
  """Whether the run in `folder` had `cfg`'s config up to a budget no larger (None: no run there)."""
  path = os.path.join(folder, "config.yaml")
  if not os.path.exists(path):
    return None
  with open(path) as f:
    ran = yaml.safe_load(f)
  want = yaml.safe_load(yaml.safe_dump(config_lib.to_dict(cfg), sort_keys=False))  # as the runner wrote it
  return ran["total_steps"] <= want["total_steps"] and {**ran, "total_steps": 0} == {**want, "total_steps": 0}


def run_arm(out: str, setting: str, arm: Arm, budget: int, seeds: int, first_seed: int, checkpoint_every: int) -> dict:
  """Train `arm` at `setting` (or continue it) and write its summary to `<out>/<setting>/<arm>.json`."""
  import jax

  from mjx_starts import runner

  cfg = arm_config(setting, arm, budget, seeds, first_seed, checkpoint_every)
  setting_dir = os.path.join(out, setting)
  folder = os.path.join(setting_dir, arm.name)
  record_path = os.path.join(setting_dir, f"{arm.name}.json")
  record = _read_json(record_path)
  want = {"budget": budget, "seeds": seeds, "first_seed": first_seed}
  if record and all(record.get(k) == v for k, v in want.items()):
    print(f"{setting} {arm.name}: done, skipped", flush=True)
    return record
  same = _same_but_budget(folder, cfg)
  if same is False:
    print(f"{setting} {arm.name}: ran with other settings before; starting afresh", flush=True)
    shutil.rmtree(folder)
  resume = same is True
  spent = record.get("wall_s", 0.0) if resume else 0.0
  with warnings.catch_warnings(record=True) as caught:  # the runner may fall back to one device: count it
    warnings.simplefilter("always")
    algo, *_ = runner.build(cfg)
  one_device = any("on one device instead of" in str(w.message) for w in caught)
  for w in caught:
    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
  devices = 1 if one_device else runner.device_count(cfg, seeds)
  t0 = time.time()
  # The first chunk alone (it compiles), then the rest: the record keeps both for wall-clock estimates.
  first_s = None
  if not (resume and reproduce._last_chunk(os.path.join(folder, "metrics.jsonl")) > 0):
    runner.run(cfg, setting_dir, resume=False, max_chunks=1, progress=False)
    first_s = time.time() - t0
    resume = True
  if reproduce._last_chunk(os.path.join(folder, "metrics.jsonl")) < algo.num_chunks:
    runner.run(cfg, setting_dir, resume=resume, progress=False)
  wall = time.time() - t0
  rows = plots.load(os.path.join(folder, "metrics.jsonl"))
  record = {
    "setting": setting,
    "arm": arm.name,
    "agent": arm.agent,
    "ratio": arm.ratio,
    **want,
    "num_chunks": algo.num_chunks,
    "stats": arm_stats(rows),
    "wall_s": spent + wall,
    "first_chunk_s": first_s if first_s is not None else record.get("first_chunk_s"),
    "device": jax.devices()[0].device_kind,
    "devices": devices,
  }
  with open(record_path, "w") as f:
    json.dump(record, f, indent=1)
  s = record["stats"]
  print(
    f"{setting} {arm.name}: {s['reached']}/{s['seeds']} seeds at 90 %, steps to 90 % "
    f"{fmt_steps(s['steps_to_90'])} ± {fmt_steps(s['steps_to_90_se'])}, AUC {s['auc']:.3f}; {wall:.0f} s",
    flush=True,
  )
  return record


def touch_rates(out: str, settings: list, episodes: int) -> dict:
  """Random-policy touch and end rates per setting, measured once into `<out>/rates.json`."""
  path = os.path.join(out, "rates.json")
  rates = _read_json(path)
  todo = [s for s in settings if rates.get(s, {}).get("random", {}).get("episodes", 0) < episodes]
  if todo:
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    import env_speed

    rates.update(env_speed.success_rates(todo, episodes, policies=("random",)))
    os.makedirs(out, exist_ok=True)
    with open(path, "w") as f:
      json.dump(rates, f, indent=1)
  return rates


def collect(out: str) -> dict:
  """{setting: {arm: record}} of every finished arm under `out`."""
  results = {}
  for setting in SETTING_NAMES:
    for arm in ARM.values():
      record = _read_json(os.path.join(out, setting, f"{arm.name}.json"))
      if record:
        results.setdefault(setting, {})[arm.name] = record
  return results


def _read_json(path: str) -> dict:
  if not os.path.exists(path):
    return {}
  with open(path) as f:
    return json.load(f)


def summary(results: dict, rates: dict) -> str:
  """The README's table: one row per setting, each buffer arm's gain and seeds learned beside its baseline."""
  g = gains(results)
  shown = [a for a in ARMS if a.name in DIAL_ARMS or any(a.name in arms for arms in results.values())]
  head = ["setting", "random touch rate"]
  head += [arm.label + (" (seeds at 90 %, steps)" if arm.ratio == 0 else " (gain, seeds learned)") for arm in shown]
  lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
  for setting in sorted(results, key=order):
    rate = rates.get(setting, {}).get("random", {}).get("touch")
    cells = [setting, "–" if rate is None else f"{rate:.2%}"]
    for arm in shown:
      r = results[setting].get(arm.name)
      if r is None:
        cells.append("–")
      elif arm.ratio == 0:
        s = r["stats"]
        cells.append(f"{s['reached']}/{s['seeds']}, {fmt_steps(s['steps_to_90'])}")
      else:
        c = g.get(setting, {}).get(arm.name)
        cells.append("–" if c is None else f"{fmt_gain(c)}, {c['seeds_learned']:+d}")
    lines.append("| " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"


# --- the figure ---------------------------------------------------------------------------------------
# Points from other tasks (our PPO), drawn beside the dial: (label, random touch rate, gain or None,
# share of seeds learned = buffer's share minus baseline's, marker). Their criterion is 100 % greedy
# success (5 evaluations in a row for the Thrower), their budgets their own: docs/figure3.md and the demo.
OTHER_TASKS = (
  # `thrower` (clipped actions): 0.24 % random hits; 7/7 kept seeds each, episodic 40 % 2.3x sooner to 100 %.
  ("thrower, PPO episodic 40 % (Fig. 3 CPU)", 0.0024, 236.0 / 104.0, 0.0, "^"),
  # `thrower_hard`: 0.037 %; baseline 0/8 kept seeds at 100 % by 1M steps, episodic 40 % 5/7.
  ("thrower_hard, PPO episodic 40 % (Fig. 3 CPU)", 0.00037, None, 5 / 7 - 0 / 8, "v"),
  # The `make train` demo, `point_mass_far`: 0 of 20,000 random episodes touch (drawn at 1/20,000, an
  # upper bound); baseline 0/50 seeds at 100 %, flat TD 40 % 30/50 (benchmarks/demo.py, 10 x 5 seeds), with
  # the Gaussian head the demo had until 2026-12-22 (with today's tanh head: 1/6 and 4/6, docs/baseline.md).
  ("point_mass_far (demo), PPO flat TD 40 %, rate < 0.005 %", 1 / 20000, None, 30 / 50 - 0 / 50, "*"),
)


def draw(results: dict, rates: dict, path: str) -> None:
  """Gain (log) and the share of seeds learned against the random touch rate (log), one line per buffer
  arm and env, with the other tasks' points (`OTHER_TASKS`) in black."""
  import matplotlib
  import matplotlib.ticker

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  g = gains(results)
  fig, (ax_gain, ax_seeds) = plt.subplots(1, 2, figsize=(11, 5.2))
  markers = {"fetch_reach": "o", "point_mass_far": "s", "point_maze": "D"}
  for base in SETTINGS:
    for i, arm in enumerate(a for a in ARMS if a.ratio > 0):
      settings = [
        s for s in SETTINGS[base] if arm.name in g.get(s, {}) and rates.get(s, {}).get("random", {}).get("touch", 0) > 0
      ]
      pts = [(rates[s]["random"]["touch"], g[s][arm.name]) for s in settings]
      if not pts:
        continue
      color, label = f"C{i}", f"{arm.label}, {base}"
      x = [p for p, _ in pts]
      share = [c["seeds_learned"] / results[s][arm.name]["stats"]["seeds"] for s, (_, c) in zip(settings, pts)]
      ax_seeds.plot(x, share, color=color, marker=markers[base], label=label)
      shown = [(p, c) for p, c in pts if c["gain"] is not None]
      if shown:
        ax_gain.plot([p for p, _ in shown], [c["gain"] for _, c in shown], color=color, label=label)
        for p, c in shown:  # filled: every seed of both arms reached 90 %; hollow: a censored ratio
          ax_gain.plot(p, c["gain"], marker=markers[base], color=color, mfc=color if not c["censored"] else "white")
  for label, rate, gain_, share, marker in OTHER_TASKS:
    ax_seeds.plot(rate, share, marker=marker, color="black", ls="none", ms=8, label=label)
    if gain_ is not None:
      ax_gain.plot(rate, gain_, marker=marker, color="black", ls="none", ms=8, label=label)
  for ax in (ax_gain, ax_seeds):
    ax.set_xscale("log")
    ax.set_xlim(0.3, 3e-5)  # rarer goals to the right; the dial spans ~15 % to ~0.1 %, the demo < 0.005 %
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v * 100:g} %"))
    ax.set_xlabel("random-policy touch rate (share of episodes ever at the goal)")
    ax.grid(alpha=0.3, which="both")
  ax_gain.set_yscale("log")
  shown_gains = [c["gain"] for cells in g.values() for c in cells.values() if c["gain"] is not None]
  ax_gain.set_ylim(min([0.25, *shown_gains]) / 1.2, max([8.0, *shown_gains]) * 1.2)
  ax_gain.yaxis.set_major_locator(matplotlib.ticker.LogLocator(base=2.0))
  ax_gain.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
  ax_gain.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
  ax_gain.axhline(1.0, color="black", lw=0.8)
  ax_gain.set_ylabel("gain: baseline / buffer steps to 90 %")
  ax_gain.set_title("Steps to 90 % greedy success (hollow: censored)")
  ax_seeds.axhline(0.0, color="black", lw=0.8)
  ax_seeds.set_ylim(-1.05, 1.05)
  ax_seeds.set_ylabel("seeds learned: buffer's share - baseline's")
  ax_seeds.set_title("Share of seeds reaching 90 % within the budget")
  if ax_seeds.get_legend_handles_labels()[0]:  # below both panels, clear of the lines
    fig.legend(*ax_seeds.get_legend_handles_labels(), fontsize=7, loc="lower center", ncol=3)
  fig.suptitle("When does a start buffer help? (the difficulty dial)")
  fig.tight_layout(rect=(0, 0.14, 1, 1))
  fig.savefig(path, dpi=120)
  plt.close(fig)


def report(out: str, rates: dict) -> dict:
  """Write `<out>/dial.md`, `<out>/dial.json` and `<out>/dial.png` from the finished arms."""
  results = collect(out)
  os.makedirs(out, exist_ok=True)
  md = table(results, rates)
  with open(os.path.join(out, "dial.md"), "w") as f:
    f.write(md)
  with open(os.path.join(out, "dial_summary.md"), "w") as f:
    f.write(summary(results, rates))
  with open(os.path.join(out, "dial.json"), "w") as f:
    json.dump({"rates": rates, "arms": results, "gains": gains(results)}, f, indent=1)
  draw(results, rates, os.path.join(out, "dial.png"))
  print(md + f"table: {out}/dial.md, JSON: {out}/dial.json, figure: {out}/dial.png", flush=True)
  return results


def estimate(results: dict, seeds: int, budget: dict) -> tuple[float, int]:
  """(seconds, (env, arm) pairs costed): what the whole dial would take at `seeds` and `budget` on the
  machine that ran `results`. Per arm: its first chunk (compile included) plus its other chunks, their
  time per chunk and per run on a device
  scaled linearly to the new runs per device and chunks (vmapping more runs costs at most that on a CPU);
  an arm at a setting not run is costed as the mean of that arm's runs at the env's other settings, and
  an (env, arm) pair with no run at all is not costed."""
  per = {}
  for setting, arms in results.items():
    for name, r in arms.items():
      first = r["first_chunk_s"] or 0.0
      rest = (r["wall_s"] - first) / max(1, r["num_chunks"] - 1) / math.ceil(r["seeds"] / r["devices"])
      per_chunk = r["stats"]["last_step"] / r["num_chunks"]  # training steps per chunk
      per.setdefault((family(setting), name), []).append((first, rest, per_chunk, r["devices"]))
  total, costed = 0.0, 0
  for base, settings in envs.DIAL.items():  # the dial's settings and arms only, as the default sweep
    for arm in (ARM[a] for a in DIAL_ARMS):
      known = per.get((base, arm.name))
      if not known:
        continue
      first, rest, per_chunk, devices = (sum(v[i] for v in known) / len(known) for i in range(4))
      chunks = math.ceil(budget[arm.agent] / round(per_chunk))
      total += len(settings) * (first + rest * (chunks - 1) * math.ceil(seeds / round(devices)))
      costed += 1
  return total, costed


def parse_budget(text: str) -> dict:
  """``200000`` (every agent) or ``ppo=200000,ddpg=50000`` (the agents not named keep the default)."""
  if "=" not in text:
    return {agent: int(float(text)) for agent in BUDGET}
  out = dict(BUDGET)
  for part in text.split(","):
    agent, _, steps = part.partition("=")
    if agent.strip() not in BUDGET:
      raise ValueError(f"--budget: agent {agent!r}; allowed: {', '.join(BUDGET)}")
    out[agent.strip()] = int(float(steps))
  return out


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--settings", default="dial", help="comma-separated settings of envs.DIAL (default: all)")
  p.add_argument(
    "--arms", default=",".join(DIAL_ARMS), help=f"comma-separated arms of {', '.join(ARM)} (default: the dial's five)"
  )
  p.add_argument("--budget", default=None, help="training steps per run: N, or ppo=N,ddpg=M")
  p.add_argument("--seeds", type=int, default=None, help=f"seeds per arm (default {SEEDS})")
  p.add_argument("--first-seed", type=int, default=FIRST_SEED)
  p.add_argument("--checkpoint-every", type=int, default=10, help="evaluations between checkpoints")
  p.add_argument("--rate-episodes", type=int, default=4096, help="uniform-random episodes per touch rate")
  p.add_argument("--out", default=None, help="output folder (default runs/dial, --smoke: runs/dial_smoke)")
  p.add_argument("--smoke", action="store_true", help="one setting per env, 2 seeds, a few thousand steps")
  p.add_argument("--report-only", action="store_true", help="only the table, JSON and figure of what has run")
  args = p.parse_args(argv)

  if args.smoke:
    settings = [next(iter(s)) for s in envs.DIAL.values()] if args.settings == "dial" else None
    defaults = {"budget": {"ppo": 16000, "ddpg": 4000}, "seeds": 2, "out": "runs/dial_smoke", "rate_episodes": 512}
  else:
    settings, defaults = None, {"budget": BUDGET, "seeds": SEEDS, "out": "runs/dial", "rate_episodes": None}
  if settings is None:
    settings = list(envs.DIAL_NAMES) if args.settings == "dial" else args.settings.split(",")  # or SETTING_NAMES
  budget = parse_budget(args.budget) if args.budget else defaults["budget"]
  seeds = args.seeds or defaults["seeds"]
  out = args.out or defaults["out"]
  episodes = defaults["rate_episodes"] or args.rate_episodes
  arms = [ARM[a] for a in args.arms.split(",")]
  for s in settings:
    family(s)  # an unknown setting fails here, before anything trains

  rates = touch_rates(out, settings, episodes) if not args.report_only else _read_json(os.path.join(out, "rates.json"))
  t0 = time.time()
  if not args.report_only:
    import jax

    # A continued run compiles its arm's programs again; JAX's persistent cache serves them then.
    jax.config.update("jax_compilation_cache_dir", os.environ.get("JAX_COMPILATION_CACHE_DIR", "/tmp/jax_cache_dial"))
    for setting in settings:
      for arm in arms:
        run_arm(out, setting, arm, budget[arm.agent], seeds, args.first_seed, args.checkpoint_every)
    print(f"dial: {time.time() - t0:.0f} s this call", flush=True)
  results = report(out, rates)
  if results:
    est, costed = estimate(results, SEEDS, BUDGET)
    pairs = len(envs.DIAL) * len(DIAL_ARMS)
    print(
      f"estimate for the whole dial ({SEEDS} seeds, budget {BUDGET}) on this machine: {est / 3600:.1f} h "
      f"({costed} of its {pairs} (env, arm) pairs costed from their runs here; the others not at all)"
    )
  return 0


if __name__ == "__main__":
  sys.exit(main())
