"""The difficulty dial (envs.DIAL, benchmarks/dial.py): every setting keeps the no-solved-start rule, the
settings are ordered by difficulty as declared, and the dial's table and gain arithmetic on hand-made curves."""

import importlib
import math
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs

BENCHMARKS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks")


@pytest.fixture(scope="module")
def dial():
  if BENCHMARKS not in sys.path:
    sys.path.append(BENCHMARKS)
  return importlib.import_module("dial")


def test_the_dial_names_registered_settings_of_its_base_envs():
  assert list(envs.DIAL) == ["fetch_reach", "point_mass_far"]
  assert envs.DIAL_NAMES == tuple(n for s in envs.DIAL.values() for n in s)
  for base, settings in envs.DIAL.items():
    assert len(settings) >= 4
    for name in settings:
      assert name in envs.NAMES and name.startswith(base)


N = 1024  # episodes per setting
RESET_KEY, ACTION_KEY = jax.random.split(jax.random.PRNGKey(7))
_STARTS = {}


def starts(name):
  """(env, `N` starts of setting `name` from the same keys as every other setting's), made once per name."""
  if name not in _STARTS:
    env = envs.make(name)
    _STARTS[name] = env, jax.jit(jax.vmap(env.reset))(jax.random.split(RESET_KEY, N))
  return _STARTS[name]


# FetchReach's four resets of 1,024 compile for ~5 s each: CI runs them (make test-all), make test does not.
@pytest.mark.parametrize(
  "name", [pytest.param(n, marks=pytest.mark.slow) if n.startswith("fetch_reach") else n for n in envs.DIAL_NAMES]
)
def test_no_start_is_solved(name):
  """A batch of resets: the goal is never within the goal radius at the start (the paper's modification)."""
  env, s = starts(name)
  if name.startswith("fetch_reach"):
    dist, radius = s.metrics["distance"], env.distance_threshold
  else:
    dist, radius = jnp.linalg.norm(s.pipeline_state.qpos - s.info["goal"], axis=-1), env._threshold
  assert float(jnp.max(s.metrics["success"])) == 0.0
  assert float(jnp.min(dist)) > radius
  if name.startswith("point_mass"):  # and for every start of the box, not only these: the geometry's bound
    gap = float(jnp.linalg.norm(env._goal - env._start)) - math.sqrt(2) * (env._start_noise + env._goal_noise)
    assert gap > radius


def test_the_settings_get_harder_in_the_declared_order():
  """FetchReach: the same goals, a smaller goal radius; PointMass: the same radius, the goal farther off."""
  fetch = [envs.make(n) for n in envs.DIAL["fetch_reach"]]
  assert all(e.target_range == fetch[0].target_range for e in fetch)
  radii = [e.distance_threshold for e in fetch]
  assert radii == sorted(radii, reverse=True) and len(set(radii)) == len(radii)
  mass = [envs.make(n) for n in envs.DIAL["point_mass_far"]]
  assert all(e._threshold == mass[0]._threshold and bool(jnp.all(e._start == mass[0]._start)) for e in mass)
  far = [float(jnp.linalg.norm(e._goal - e._start)) for e in mass]
  assert far == sorted(far) and len(set(far)) == len(far)


def radius_and_distance(env, s):
  """The goal radius of `env` and the gripper's / mass's distance from the goal in states `s` [n]."""
  if hasattr(env, "distance_threshold"):
    return env.distance_threshold, s.metrics["distance"]
  return env._threshold, jnp.linalg.norm(s.pipeline_state.qpos - s.info["goal"], axis=-1)


def touch_counts(names):
  """Per setting, the episodes of `N` uniform-random ones that are ever at the goal, with common random
  numbers: the same reset and action keys for every setting. The settings' starts are concatenated and
  stepped in one program by the first setting's env (the settings differ only in the goal radius, which
  the counts read from the distance, or in where the goal is, which the state carries)."""
  dial_envs, dial_starts = zip(*(starts(name) for name in names))
  s = jax.tree.map(lambda *x: jnp.concatenate(x), *dial_starts)
  env, n = dial_envs[0], N

  @jax.jit
  def closest(s):
    def body(c, k):
      s, best = c
      a = jax.random.uniform(k, (n, env.action_size), minval=-1.0, maxval=1.0)
      s = jax.vmap(env.step)(s, jnp.tile(a, (len(names), 1)))
      return (s, jnp.minimum(best, radius_and_distance(env, s)[1])), None

    best = jnp.full(n * len(names), jnp.inf)
    return jax.lax.scan(body, (s, best), jax.random.split(ACTION_KEY, env.episode_length))[0][1]

  best = closest(s).reshape(len(names), n)
  return [int(jnp.sum(b <= radius_and_distance(e, dial_starts[0])[0])) for b, e in zip(best, dial_envs)]


@pytest.mark.parametrize("base", [pytest.param("fetch_reach", marks=pytest.mark.slow), "point_mass_far"])
def test_touch_rates_fall_in_the_declared_order(base):
  """~15 % of random episodes touch the goal at the env's easiest setting, below 0.5 % at its hardest
  (FetchReach's in the slow suite: its scan of 4 x 1,024 episodes compiles for ~15 s)."""
  counts = touch_counts(list(envs.DIAL[base]))
  assert counts == sorted(counts, reverse=True) and len(set(counts)) == len(counts), counts
  assert counts[0] > 0.1 * N and counts[-1] < 0.005 * N, counts


# --- the dial's arithmetic ------------------------------------------------------------------------------
def rows(curves: dict, every: int = 10_000) -> list[dict]:
  """Metrics rows as `runner.run` writes them: {seed: [eval_success per evaluation]}, one ratio."""
  return [
    {"chunk": c + 1, "seed": seed, "ratio": 0.0, "steps": float((c + 1) * every), "eval_success": v}
    for seed, values in curves.items()
    for c, v in enumerate(values)
  ]


BASELINE = {0: [0.0, 0.5, 0.9, 1.0], 1: [0.0, 0.0, 0.0, 0.95], 2: [0.0, 0.0, 0.1, 0.2]}  # 30k, 40k, never (40k)
BUFFERED = {0: [0.9, 1.0, 1.0, 1.0], 1: [0.5, 1.0, 1.0, 1.0], 2: [0.0, 0.9, 1.0, 1.0]}  # 10k, 20k, 20k


def test_arm_stats_on_hand_made_curves(dial):
  s = dial.arm_stats(rows(BASELINE))
  assert s["seeds"] == 3 and s["reached"] == 2 and s["last_step"] == 40_000
  assert s["steps_to_90"] == pytest.approx((30_000 + 40_000 + 40_000) / 3)  # the censored seed at its last step
  assert s["steps_to_90_se"] == pytest.approx(np.std([30_000, 40_000, 40_000], ddof=1) / math.sqrt(3))
  aucs = [np.mean(v) for v in BASELINE.values()]
  assert s["auc"] == pytest.approx(np.mean(aucs)) and s["auc_se"] == pytest.approx(np.std(aucs, ddof=1) / math.sqrt(3))
  assert s["final"] == pytest.approx((1.0 + 0.95 + 0.2) / 3)


def test_gain_and_seeds_learned(dial):
  base, buf = dial.arm_stats(rows(BASELINE)), dial.arm_stats(rows(BUFFERED))
  g = dial.gain(base, buf)
  assert g["gain"] == pytest.approx((110_000 / 3) / (50_000 / 3))  # 2.2
  assert g["censored"] and g["seeds_learned"] == 1
  assert dial.gain(buf, buf) == {"gain": 1.0, "censored": False, "seeds_learned": 0}
  never = dial.arm_stats(rows({0: [0.0, 0.1], 1: [0.0, 0.0]}))
  assert dial.gain(never, never) == {"gain": None, "censored": True, "seeds_learned": 0}


def test_table_rows_and_gains(dial):
  def record(arm, curves):
    return {"arm": arm, "stats": dial.arm_stats(rows(curves)), "wall_s": 12.3}

  results = {
    "fetch_reach_r015": {
      "ppo_baseline": record("ppo_baseline", BASELINE),
      "ppo_episodic_40": record("ppo_episodic_40", BUFFERED),
      "ddpg_episodic_60": record("ddpg_episodic_60", BUFFERED),  # its baseline has not run: no gain
    }
  }
  assert dial.gains(results) == {
    "fetch_reach_r015": {"ppo_episodic_40": {"gain": pytest.approx(2.2), "censored": True, "seeds_learned": 1}}
  }
  rates = {"fetch_reach_r015": {"random": {"touch": 61 / 4096}}}
  lines = dial.table(results, rates).splitlines()
  assert lines[2] == ("| fetch_reach_r015 | 1.49% | PPO baseline | 2/3 | 36.7k ± 3.3k | 0.304 ± 0.155 | – | – | 12 s |")
  assert lines[3] == (
    "| fetch_reach_r015 | 1.49% | PPO episodic 40 % | 3/3 | 16.7k ± 3.3k | 0.858 ± 0.073 | 2.20 (c) | +1 | 12 s |"
  )
  assert lines[4].endswith("| DDPG episodic 60 % | 3/3 | 16.7k ± 3.3k | 0.858 ± 0.073 | – | – | 12 s |")
  # The README's table: one row per setting, the arms that have not run (or lack a baseline) as "–".
  row = dial.summary(results, rates).splitlines()[2]
  assert row == "| fetch_reach_r015 | 1.49% | 2/3, 36.7k | 2.20 (c), +1 | – | – | – |"


def test_budget_and_arm_configs(dial):
  assert dial.parse_budget("1e5") == {"ppo": 100_000, "ddpg": 100_000}
  assert dial.parse_budget("ddpg=30000") == {"ppo": dial.BUDGET["ppo"], "ddpg": 30_000}
  with pytest.raises(ValueError, match="agent"):
    dial.parse_budget("sac=1")
  with pytest.raises(ValueError, match="setting"):
    dial.family("fetch_reach")
  cfg = dial.arm_config("point_mass_far_d30", dial.ARM["ppo_flat_td_40"], 40_000, 6, 3000, 10)
  assert (cfg.env, cfg.agent, cfg.total_steps, cfg.num_seeds, cfg.seed) == (
    "point_mass_far_d30",
    "ppo",
    40_000,
    6,
    3000,
  )
  assert cfg.starts.buffer == "flat" and cfg.starts.prioritized and cfg.ratios == (0.4,)
  assert (cfg.ppo.distribution, cfg.ppo.entropy_coef) == ("tanh_normal", 0.05)  # the demo's head
  cfg = dial.arm_config("fetch_reach_r007", dial.ARM["ppo_baseline"], 40_000, 6, 3000, 10)
  assert cfg.starts.buffer == "none" and cfg.ratios is None and cfg.ppo.deterministic_eval
  assert cfg.ppo.distribution == "gaussian"  # Figure 2's config: the paper's head
  cfg = dial.arm_config("fetch_reach_r007", dial.ARM["ddpg_episodic_60"], 40_000, 6, 3000, 10)
  assert cfg.agent == "ddpg" and cfg.starts.buffer == "episodic" and cfg.ratios == (0.6,) and cfg.ddpg.twin_critics


@pytest.mark.slow
def test_smoke_run_writes_the_table_and_resumes(tmp_path):
  """`dial.py --smoke` on one setting and two arms end to end; the same command again trains nothing."""
  import subprocess

  cmd = [
    sys.executable,
    os.path.join(BENCHMARKS, "dial.py"),
    "--smoke",
    "--settings",
    "point_mass_far_d22",
    "--arms",
    "ppo_baseline,ppo_flat_td_40",
    "--out",
    str(tmp_path),
  ]
  first = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
  assert first.returncode == 0, first.stderr[-3000:]
  for name in (
    "dial.md",
    "dial_summary.md",
    "dial.json",
    "dial.png",
    "rates.json",
    "point_mass_far_d22/ppo_flat_td_40.json",
  ):
    assert (tmp_path / name).exists(), name
  again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
  assert again.returncode == 0, again.stderr[-3000:]
  assert again.stdout.count("done, skipped") == 2
  assert "| point_mass_far_d22 | " in (tmp_path / "dial.md").read_text()


def test_maze_settings_run_by_name_with_their_task_forced_keys_and_leave_the_dial_alone(dial):
  """The hard PointMazes are dial.py settings outside envs.DIAL: the default sweep and the README's five
  columns stay the dial's; their arms keep the agents' hyperparameters but for the rewards of 0 and 1
  (DDPG's target clip), the evaluation interval and episodes, and the flat buffer's horizon of half the episode."""
  assert set(dial.SETTINGS["point_maze"]) <= set(envs.MAZE_NAMES) and not set(dial.SETTINGS["point_maze"]) & set(
    envs.DIAL_NAMES
  )
  assert dial.family("point_maze_medium_hard") == "point_maze"
  assert dial.DIAL_ARMS == tuple(
    a for a in dial.ARM if not any(rule in a for rule in ("learnability", "novelty", "origin"))
  )
  from envs import maze as maze_lib

  for maze, horizon in (("point_maze_umaze_hard", 150), ("point_maze_medium_hard", 300)):
    base = dial.arm_config(maze, dial.ARM["ppo_baseline"], 384_000, 6, 7000, 10)
    assert (base.env, base.starts.buffer, base.ratios, base.eval.every, base.eval.episodes) == (
      maze,
      "none",
      None,
      19200,
      20,
    )
    p = base.ppo  # the maze PPO: the demo's with Brax PPO's optimizer choices, its update and entropy 0.02
    assert (p.distribution, p.entropy_coef, p.num_envs, p.clip_eps, p.max_grad_norm) == (
      "tanh_normal",
      0.02,
      30,
      0.3,
      None,
    )
    assert (p.adam_eps, p.kernel_init) == (1e-8, "lecun_uniform")
    assert (p.gae_segment, p.recompute_advantages, p.obs_stats_update, p.truncation, p.advantage, p.obs_clip) == (
      64, True, "before", "mask", "td_lambda", 1e6,
    )  # fmt: skip
    assert maze_lib.EPISODE_LENGTH[maze.split("_")[2]] == 2 * horizon
    flat = dial.arm_config(maze, dial.ARM["ppo_flat_td_40"], 384_000, 6, 7000, 10)
    assert (flat.starts.buffer, flat.starts.prioritized, flat.starts.horizon, flat.ratios) == (
      "flat",
      True,
      horizon,
      (0.4,),
    )
    learn = dial.arm_config(maze, dial.ARM["ppo_learnability_40"], 384_000, 6, 7000, 10)
    assert (learn.starts.buffer, learn.starts.horizon, learn.starts.capacity) == ("learnability", horizon, 4096)
    novelty = dial.arm_config(maze, dial.ARM["ppo_novelty_40"], 384_000, 6, 7000, 10)
    assert (novelty.starts.buffer, novelty.starts.horizon, novelty.starts.novelty_cell) == ("novelty", horizon, 0.1)
    td3 = dial.arm_config(maze, dial.ARM["ddpg_baseline"], 100_000, 6, 7000, 10)
    assert td3.ddpg.reward_range == (0, 1) and td3.ddpg.clip_target == "reward_range" and td3.ddpg.twin_critics
    assert (td3.eval.every, td3.starts.horizon) == (10000, None)
  # the dial's own settings keep the demo's horizon of 25
  assert dial.arm_config("point_mass_far_d40", dial.ARM["ppo_flat_td_40"], 40_000, 6, 3000, 10).starts.horizon == 25
