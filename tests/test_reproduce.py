"""The paper-reproduction machinery at tiny scale: configs, the seed filter, the table and the figure."""

import glob
import json
import os
import sys

import numpy as np
import pytest

from mjx_starts import config
from mjx_starts.experiments import reproduce

PAPER = reproduce.CONFIG_DIR
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _write(out, name, series, key="eval_success", extra=None, step=10_000):
  """metrics.jsonl for `name` from {(ratio, seed): [metric per chunk]} (+ {(ratio, seed): {key: [...]}})."""
  os.makedirs(os.path.join(out, name), exist_ok=True)
  with open(os.path.join(out, name, "metrics.jsonl"), "w") as f:
    for (ratio, seed), values in series.items():
      for c, v in enumerate(values):
        row = {"chunk": c + 1, "seed": seed, "ratio": ratio, "steps": step * (c + 1), key: v}
        for k, vs in ((extra or {}).get((ratio, seed)) or {}).items():
          row[k] = vs[c]
        f.write(json.dumps(row) + "\n")


def test_every_paper_config_loads():
  names = sorted(os.path.basename(p)[:-5] for p in glob.glob(os.path.join(PAPER, "fig[23]_*.yaml")))
  assert names == sorted(n for f in reproduce.FIGURES.values() for n in reproduce.arms(f))
  for path in glob.glob(os.path.join(PAPER, "*.yaml")):
    cfg = config.load(path)
    assert cfg.name == os.path.basename(path)[:-5]


def test_paper_settings():
  ppo = config.load(os.path.join(PAPER, "fig2_fetch_reach_ppo_episodic.yaml"))
  assert (ppo.num_seeds, ppo.ratios, ppo.ppo.learning_rate, ppo.eval.episodes) == (10, (0.1, 0.2, 0.4, 0.6), 1e-4, 20)
  assert (ppo.ppo.deterministic_eval, ppo.ppo.value_clip) == (False, False)  # PPO's evaluation samples (paper)
  assert (ppo.starts.buffer, ppo.starts.num_main, ppo.starts.num_sub, ppo.starts.start_after) == (
    "episodic",
    100,
    10,
    10_000,
  )
  assert (ppo.total_steps, ppo.eval.every) == (300_000, 4000)  # the paper's 1 episode / 200 steps, pooled
  for r in ppo.ratios:  # the slot ratios are exact
    assert (r * ppo.ppo.num_envs) == round(r * ppo.ppo.num_envs)
  ddpg = config.load(os.path.join(PAPER, "fig2_fetch_reach_ddpg_episodic.yaml"))
  assert (ddpg.agent, ddpg.num_seeds, ddpg.eval.every, ddpg.eval.episodes, ddpg.ratios) == (
    "ddpg",
    5,
    2000,
    10,
    ppo.ratios,
  )
  # The conditioning that learns FetchReach (README "DDPG"), not Baselines' parameter noise.
  d = ddpg.ddpg
  assert (d.exploration, d.warmup_random, d.kernel_init, d.critic_action_layer, d.action_l2) == (
    "gaussian",
    True,
    "fan_in_uniform",
    0,
    1.0,
  )
  assert config.load(os.path.join(PAPER, "fig2_fetch_reach_ppo_baseline.yaml")).starts.buffer == "none"
  thr = config.load(os.path.join(PAPER, "fig3_thrower_ppo_episodic.yaml"))
  assert (thr.env, thr.total_steps, thr.ppo.learning_rate, thr.ppo.entropy_coef) == (
    "thrower_hard",
    2_500_000,
    1e-3,
    0.02,
  )
  assert thr.ppo.distribution == "gaussian_raw"
  assert (thr.starts.num_main, thr.starts.num_sub, thr.starts.start_after, thr.eval.episodes) == (50, 10, 1000, 8)
  assert not thr.ppo.deterministic_eval
  assert thr.ppo.num_envs * thr.ppo.unroll_length == thr.eval.every == 2000


def test_rare_goal_figure2_is_figure2_but_env_budget_evaluation_and_seeds():
  """fig2_rare's arms are Figure 2's, changed only where their headers say (issue 30)."""
  changed = {"name", "env", "seed", "total_steps", "checkpoint_every"}
  for agent in ("ppo", "ddpg"):
    for arm in ("baseline", "episodic"):
      paper = config.to_dict(config.load(os.path.join(PAPER, f"fig2_fetch_reach_{agent}_{arm}.yaml")))
      rare = config.to_dict(config.load(os.path.join(PAPER, f"fig2_rare_fetch_reach_r030_{agent}_{arm}.yaml")))
      assert (rare["env"], rare["seed"], rare["total_steps"]) == (
        "fetch_reach_r030",
        4000,
        {"ppo": 400_000, "ddpg": 80_000}[agent],
      )
      if agent == "ppo":  # greedy evaluation, as the dial that chose the setting
        assert (paper["ppo"].pop("deterministic_eval"), rare["ppo"].pop("deterministic_eval")) == (False, True)
      assert {k: v for k, v in rare.items() if k not in changed} == {k: v for k, v in paper.items() if k not in changed}
  assert reproduce.arms(reproduce.FIGURES["fig2_rare"]) == [
    f"fig2_rare_fetch_reach_r030_{a}_{b}" for a in ("ppo", "ddpg") for b in ("baseline", "episodic")
  ]


def test_fig3_rules_arms_are_figure3s_episodic_arm_but_the_rule_and_seeds():
  """fig3_rules (docs/rules.md, issue 41): each arm is Figure 3's episodic arm with only its start rule (the ratio
  and the start after 1,000 steps kept), its name and its fresh seeds changed; the figure keeps Figure 3's seed
  filter and metric, and the GPU parts run exactly its arms."""
  if os.path.join(ROOT, "benchmarks", "gpu") not in sys.path:
    sys.path.append(os.path.join(ROOT, "benchmarks", "gpu"))
  import driver  # benchmarks/gpu/driver.py: imports no JAX at module level

  fig3, rules = reproduce.FIGURES["fig3"], reproduce.FIGURES["fig3_rules"]
  assert (rules.metric, rules.hit_within) == (fig3.metric, fig3.hit_within)
  assert tuple(reproduce.arms(rules)) == driver.FIGURE_ARMS["fig3_rules"] == driver.FIG3_RULE_ARMS
  episodic = config.to_dict(config.load(os.path.join(PAPER, "fig3_thrower_ppo_episodic.yaml")))
  for name, buffer, keep in zip(reproduce.arms(rules), ("learnability", "novelty", "learnability"), (0.0, 0.0, 0.25)):
    arm = config.to_dict(config.load(os.path.join(PAPER, name + ".yaml")))
    assert arm["starts"]["learn_keep"] == keep
    assert (arm["name"], arm["seed"], arm["num_seeds"]) == (name, 7000, 64)
    assert (arm["starts"]["buffer"], arm["starts"]["ratio"], arm["starts"]["start_after"]) == (buffer, 0.4, 1000)
    assert (arm["starts"]["horizon"], arm["starts"]["capacity"], arm["starts"]["store_every"]) == (50, 4096, 4)
    same = {"name", "seed", "num_seeds", "starts"}
    assert {k: v for k, v in arm.items() if k not in same} == {k: v for k, v in episodic.items() if k not in same}


def test_seed_filter_keeps_runs_with_an_early_training_hit(tmp_path):
  out = str(tmp_path)
  hits = {
    (0.0, 0): [0, 0.1, 0, 0, 0, 0],  # hit in the chunk ending exactly at 50,000: kept
    (0.0, 1): [0, 0, 0.5, 0.5, 0, 0],  # first hit at 75,000: dropped
    (0.0, 2): [0.2, 0, 0, 0, 0, 0],  # kept
    (0.4, 2): [0, 0, 0, 0, 0, 0],
  }  # the same seed at another ratio never hits: dropped
  series = {k: [0.0] * 6 for k in hits}
  _write(
    out, "x", series, key="eval_any_success", extra={k: {"train_success": v} for k, v in hits.items()}, step=25_000
  )
  rows = reproduce.plots.load(os.path.join(out, "x", "metrics.jsonl"))
  assert reproduce.hit_runs(rows, 50_000) == {(0.0, 0), (0.0, 2)}
  assert {(r["ratio"], r["seed"]) for r in reproduce.keep_runs(rows, 50_000)} == {(0.0, 0), (0.0, 2)}
  assert reproduce.hit_runs(rows, 75_000) == {(0.0, 0), (0.0, 1), (0.0, 2)}
  assert len(reproduce.keep_runs(rows, None)) == len(rows)


def test_fig2_table_and_png_from_hand_made_metrics(tmp_path):
  out = str(tmp_path)
  _write(out, "fig2_fetch_reach_ppo_baseline", {(0.0, 0): [0, 0, 1, 0, 1, 1], (0.0, 1): [0, 1, 1, 1, 1, 1]})
  _write(
    out,
    "fig2_fetch_reach_ppo_episodic",
    {
      (0.1, 0): [0, 0, 0, 0, 0, 0],
      (0.1, 1): [0, 0, 0, 0, 0, 1],
      (0.6, 0): [1, 1, 1, 1, 1, 1],
      (0.6, 1): [0, 1, 1, 1, 1, 1],
      (0.6, 2): [0, 0, 0, 1, 1, 0],
    },
  )
  with open(os.path.join(out, "fig2_fetch_reach_ppo_baseline", "reproduce.json"), "w") as f:
    json.dump({"wall_s": 12.3, "device": "cpu"}, f)
  reproduce.main(["fig2", "--plot-only", "--out", out])
  assert os.path.getsize(os.path.join(out, "fig2.png")) > 10_000
  _, _, table = reproduce.draw(reproduce.FIGURES["fig2"], out)
  by = {t["arm"]: t for t in table}
  assert list(by) == ["PPO baseline", "PPO episodic 10%", "PPO episodic 60%"]
  assert (by["PPO baseline"]["final"], by["PPO baseline"]["steps_to_target"], by["PPO baseline"]["full_share"]) == (
    1.0,
    30_000,
    0.5,
  )
  assert (
    by["PPO episodic 10%"]["final"],
    by["PPO episodic 10%"]["final_se"],
    by["PPO episodic 10%"]["steps_to_target"],
  ) == (0.5, 0.5, None)
  assert by["PPO episodic 60%"]["steps_to_target"] == 40_000
  assert by["PPO episodic 60%"]["final"] == pytest.approx(2 / 3)
  assert by["PPO episodic 60%"]["final_se"] == pytest.approx(1 / 3)
  assert by["PPO episodic 60%"]["full_seeds"] == 2
  # per-seed measures with standard errors: AUC = mean success over evaluations; the 100 % streak's start
  assert (by["PPO baseline"]["auc"], by["PPO baseline"]["auc_se"]) == pytest.approx((2 / 3, 1 / 6))
  assert (by["PPO baseline"]["learned"], by["PPO baseline"]["learned_se"]) == (20_000, 0.0)
  assert (by["PPO episodic 10%"]["auc"], by["PPO episodic 10%"]["learned"]) == (pytest.approx(1 / 12), None)
  assert (by["PPO episodic 60%"]["learned"], by["PPO episodic 60%"]["learned_se"]) == (15_000, pytest.approx(5_000))
  md = open(os.path.join(out, "fig2.md")).read()
  # per seed to 90 %: baseline 30k and 20k; 10 %: never (censored at 60k) and 60k; 60 %: 10k, 20k, 40k
  assert (by["PPO baseline"]["seed_target"], by["PPO baseline"]["seed_target_se"]) == pytest.approx((25_000, 5_000))
  assert (by["PPO episodic 10%"]["seed_target"], by["PPO episodic 10%"]["seed_target_n"]) == (60_000, 1)
  assert by["PPO episodic 60%"]["seed_target_se"] == pytest.approx(np.std([10e3, 20e3, 40e3], ddof=1) / np.sqrt(3))
  assert (
    "| PPO baseline | 2 | 1.000 ± 0.000 | 0.667 ± 0.167 | 30,000 | 25,000 ± 5,000 (2/2) | 50% (1/2) | 20,000 ± 0 "
    "| 12 s | cpu |" in md
  )
  assert (
    "| PPO episodic 10% | 2 | 0.500 ± 0.500 | 0.083 ± 0.083 | never | 60,000 ± 0 (1/2) | 0% (0/2) | – | – | – |" in md
  )
  assert (
    "| PPO episodic 60% | 3 | 0.667 ± 0.333 | 0.722 ± 0.200 | 40,000 | 23,333 ± 8,819 (3/3) | 67% (2/3) "
    "| 15,000 ± 5,000 | – | – |" in md
  )
  assert "No metrics yet for: fig2_fetch_reach_ddpg_baseline, fig2_fetch_reach_ddpg_episodic" in md


def test_an_override_for_the_selected_arms_only_is_accepted(tmp_path, capsys):
  # `ratios` is an error for a baseline config: with --only it must reach only the episodic arm, and the
  # figure is drawn from the configs the arms ran with, not from the overrides again.
  out = str(tmp_path)
  _write(out, "fig2_fetch_reach_ppo_episodic", {(0.4, 0): [0, 1, 1, 1, 1, 1]})
  reproduce.main(["fig2", "--plot-only", "--out", out, "--only", "ppo_episodic", "--set", "ratios=[0.4]"])
  assert "| PPO episodic 40% | 1 | 1.000 ± 0.000 | 0.833 ± 0.000 | 20,000 |" in capsys.readouterr().out
  with pytest.raises(SystemExit) as e:
    reproduce.main(["fig2", "--plot-only", "--out", out, "--set", "ratios=[0.4]"])
  assert e.value.code == 2 and "starts.ratio" in capsys.readouterr().err
  with pytest.raises(SystemExit) as e:
    reproduce.main(["fig2", "--plot-only", "--out", out, "--set", "name=x"])
  assert e.value.code == 2 and "name: cannot be set" in capsys.readouterr().err


def test_a_checkpoint_error_ends_reproduce_in_one_line_as_train_does(tmp_path, capsys, monkeypatch):
  from mjx_starts import checkpoint

  def broken(*args, **kwargs):
    raise checkpoint.CheckpointError("checkpoint x/2 is unreadable")

  monkeypatch.setattr(reproduce, "run", broken)
  with pytest.raises(SystemExit) as e:
    reproduce.main(["fig2", "--out", str(tmp_path), "--only", "ppo_baseline", "--resume", "--no-progress"])
  assert e.value.code == 5 and capsys.readouterr().err == "resume: checkpoint x/2 is unreadable\n"


def test_fig3_filters_seeds_before_the_statistics(tmp_path):
  out = str(tmp_path)
  evals = {(0.0, 0): [0, 0, 1, 1, 1, 1], (0.0, 1): [0, 0, 0, 0, 0, 0], (0.0, 2): [0, 1, 1, 1, 1, 1]}
  hits = {(0.0, 0): [0, 0.1, 0, 0, 0, 0], (0.0, 1): [0, 0, 0.5, 0, 0, 0], (0.0, 2): [0.2, 0, 0, 0, 0, 0]}
  _write(
    out,
    "fig3_thrower_ppo_baseline",
    evals,
    key="eval_any_success",
    extra={k: {"train_success": v} for k, v in hits.items()},
    step=25_000,
  )
  _write(
    out,
    "fig3_thrower_ppo_episodic",
    {(0.4, s): [0, 1, 1, 1, 1, 1] for s in range(4)},
    key="eval_any_success",
    extra={(0.4, s): {"train_success": [0.0, 0.0, 0, 0, 0, 0] if s == 3 else [0.5] * 6} for s in range(4)},
    step=25_000,
  )
  png, md, table = reproduce.draw(reproduce.FIGURES["fig3"], out)
  assert os.path.exists(png)
  base, epi = table
  assert (base["seeds"], base["seeds_run"], base["final"], base["steps_to_target"], base["full_seeds"]) == (
    2,
    3,
    1.0,
    75_000,
    1,
  )
  assert (epi["seeds"], epi["seeds_run"], epi["final"], epi["steps_to_target"], epi["full_share"]) == (
    3,
    4,
    1.0,
    50_000,
    1.0,
  )
  text = open(md).read()
  assert (
    "| PPO baseline | 2 / 3 (fewer than 42) | 1.000 ± 0.000 | 0.750 ± 0.083 | 75,000 | 62,500 ± 12,500 (2/2) "
    "| 50% (1/2) | 50,000 ± 0 |" in text
  )
  assert (
    "| PPO episodic 40% | 3 / 4 (fewer than 42) | 1.000 ± 0.000 | 0.833 ± 0.000 | 50,000 | 50,000 ± 0 (3/3) "
    "| 100% (3/3) | 50,000 ± 0 |" in text
  )


@pytest.mark.heavy
def test_run_path_tiny_end_to_end(tmp_path):
  """Both Thrower arms through runner.run at toy size, then a resumed call that has nothing left to do."""
  out = str(tmp_path)
  tiny = [
    "--set",
    "num_seeds=2",
    "--set",
    "total_steps=40",
    "--set",
    "eval.every=20",
    "--set",
    "eval.episodes=1",
    "--set",
    "ppo.num_envs=5",
    "--set",
    "ppo.unroll_length=4",
    "--set",
    "ppo.num_minibatches=2",
    "--set",
    "ppo.update_epochs=1",
    "--set",
    "starts.start_after=0",
    "--no-progress",
  ]
  reproduce.main(["fig3", "--out", out, "--max-chunks", "1"] + tiny)
  rec = json.load(open(os.path.join(out, "fig3_thrower_ppo_episodic", "reproduce.json")))
  assert (rec["chunks"], rec["num_chunks"], rec["calls"]) == (1, 2, 1)
  reproduce.main(["fig3", "--out", out, "--resume"] + tiny)
  rec = json.load(open(os.path.join(out, "fig3_thrower_ppo_episodic", "reproduce.json")))
  assert (rec["chunks"], rec["calls"]) == (2, 2) and rec["wall_s"] > 0 and rec["device"]
  rows = reproduce.plots.load(os.path.join(out, "fig3_thrower_ppo_baseline", "metrics.jsonl"))
  assert sorted((r["chunk"], r["seed"]) for r in rows) == [(1, 0), (1, 1), (2, 0), (2, 1)]
  assert all("train_success" in r and "eval_any_success" in r for r in rows)
  assert os.path.exists(os.path.join(out, "fig3.png")) and os.path.exists(os.path.join(out, "fig3.md"))


def test_seed_filter_counts_only_hits_from_original_starts():
  # Seed 0 hit only from buffered starts (train_success > 0 but no original-start hit): dropped.
  rows = [
    {"ratio": 0.4, "seed": 0, "steps": 10_000, "train_success": 0.3, "train_hits_original": 0.0},
    {"ratio": 0.4, "seed": 1, "steps": 10_000, "train_success": 0.3, "train_hits_original": 0.25},
    {"ratio": 0.4, "seed": 2, "steps": 60_000, "train_success": 0.3, "train_hits_original": 1.0},
  ]
  assert reproduce.hit_runs(rows, within=50_000) == {(0.4, 1)}


def test_fig3_table_shows_kept_of_run_and_marks_only_arms_short_of_42(tmp_path):
  out = str(tmp_path)
  for name, kept in (("fig3_thrower_ppo_baseline", 42), ("fig3_thrower_ppo_episodic", 41)):
    runs = {(0.0 if "baseline" in name else 0.4, s): [0, 1] for s in range(50)}
    hits = {k: {"train_hits_original": [1.0 if k[1] < kept else 0.0, 0.0]} for k in runs}
    _write(out, name, runs, key="eval_any_success", extra=hits, step=25_000)
  _, md, table = reproduce.draw(reproduce.FIGURES["fig3"], out)
  assert [(t["seeds"], t["seeds_run"]) for t in table] == [(42, 50), (41, 50)]
  text = open(md).read()
  assert "| PPO baseline | 42 / 50 | 1.000 ± 0.000 |" in text
  assert "| PPO episodic 40% | 41 / 50 (fewer than 42) | 1.000 ± 0.000 |" in text


def test_seeds_needed_keeps_42_with_probability_095_under_the_measured_rate():
  import scipy.stats

  assert reproduce.seeds_needed(16, 16) == 56  # 48 seeds keep 42 only with probability < 0.95
  for hits, measured in ((8, 8), (6, 8), (11, 16), (3, 16)):
    n = reproduce.seeds_needed(hits, measured)
    p = lambda m: scipy.stats.betabinom.sf(41, m, hits + 1, measured - hits + 1)
    assert n % 8 == 0 and p(n) >= 0.95 > p(n - 8), (hits, measured, n)
  with pytest.raises(ValueError, match="no hit"):
    reproduce.seeds_needed(0, 8)


def test_fig3_configs_run_the_seeds_their_measured_hit_rate_needs():
  """Each Figure 3 config's header states the hit rate measured for its arm (benchmarks/fig3_hit_rate.py);
  num_seeds is what it takes to keep the paper's 42 seeds after the filter."""
  import re

  for name in reproduce.arms(reproduce.FIGURES["fig3"]):
    path = os.path.join(PAPER, name + ".yaml")
    header = open(path).read()
    m = re.search(r"measured hit rate: (\d+)/(\d+) seeds", header, re.IGNORECASE)
    assert m, f"{name}: no measured hit rate in the header"
    hits, measured = int(m.group(1)), int(m.group(2))
    cfg = config.load(path)
    assert cfg.num_seeds == reproduce.seeds_needed(hits, measured) > 42, name


def test_anchor_curve_is_the_mean_over_seeds_at_their_common_evaluations(tmp_path):
  for seed, evals in enumerate([{0: 0.0, 10: 0.5, 20: 1.0}, {0: 0.0, 10: 0.0, 20: 0.5, 30: 1.0}]):
    with open(tmp_path / f"real_ppo_seed{seed}.json", "w") as f:
      json.dump({"evals": [{"step": k, "success": v} for k, v in evals.items()]}, f)
  steps, mean, n = reproduce.anchor_curve("ppo", str(tmp_path))
  assert (steps.tolist(), mean.tolist(), n) == ([0, 10, 20], [0.0, 0.25, 0.75], 2)
  assert reproduce.anchor_curve("ddpg", str(tmp_path)) is None


def test_the_wheel_carries_every_config_a_figure_runs_and_the_curves_it_draws():
  """pyproject.toml's package data of mjx_starts.experiments covers each figure's configs and SB3's curves
  (`anchor_curve`), read through the package; its package list covers every package of the repo's two
  (a plain list once left mjx_starts.rules out of the wheel)."""
  import fnmatch
  from importlib import resources
  from pathlib import Path

  tomllib = pytest.importorskip("tomllib")
  root = Path(__file__).resolve().parent.parent
  setup = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
  data = resources.files("mjx_starts.experiments")
  needed = [f"paper/{name}.yaml" for fig in reproduce.FIGURES.values() for name in reproduce.arms(fig)]
  needed += [f"anchors/{p.name}" for p in (data / "anchors").iterdir() if fnmatch.fnmatch(p.name, "real_*_seed*.json")]
  assert len(needed) == 15 + 3 and all((data / n).is_file() for n in needed), needed
  patterns = setup["package-data"]["mjx_starts.experiments"]
  assert [n for n in needed if not any(fnmatch.fnmatch(n, p) for p in patterns)] == []
  packages = sorted(
    ".".join(p.parent.relative_to(root).parts)
    for top in ("mjx_starts", "envs")
    for p in (root / top).rglob("__init__.py")
  )
  assert "mjx_starts.rules" in packages and "mjx_starts.experiments" in packages
  include = setup["packages"]["find"]["include"]
  assert [p for p in packages if not any(fnmatch.fnmatch(p, i) for i in include)] == []
