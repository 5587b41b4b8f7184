"""Brax's own PPO and SAC with and without start buffers (`mjx_starts.brax_starts`), several seeds per arm.

Each run is Brax's unchanged ``ppo.train`` / ``sac.train``; the buffer arm passes
``wrap_env_fn=brax_starts.wrap_env_fn(cfg)``, the baseline Brax's own wrapper. Seeds run one after the
other (Brax's trainers are host loops, not vmappable). Per seed: the evaluation curve (Brax's
``Evaluator``: greedy actions, from the original starts only), steps to the first success and to 90 %
success; per arm the `mjx_starts.experiments.summary` table. Writes JSON (``--out``).

    python benchmarks/brax_starts.py --task ppo_point_mass_far --seeds 0 1 2 3 4 \\
        --out docs/data/brax/ppo_point_mass_far.json

Tasks (`TASKS`): the settings of each are below, beside the buffer each arm uses.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import time

from mjx_starts import runtime

# One host device: Brax splits num_envs and the minibatches over every device, so its settings mean one device.
runtime.configure({runtime.DEVICE_COUNT: "1"})

import jax  # noqa: E402

# Brax's trainers jit new closures at every call, so each seed would compile its programs again; the
# programs differ only in their inputs (keys), so JAX's persistent cache serves the seeds after the first.
jax.config.update(
  "jax_compilation_cache_dir", os.environ.get("JAX_COMPILATION_CACHE_DIR", "/tmp/jax_cache_brax_starts")
)
from brax.training.agents.ppo import networks as ppo_networks, train as brax_ppo  # noqa: E402
from brax.training.agents.sac import networks as sac_networks, train as brax_sac  # noqa: E402

import envs  # noqa: E402
from mjx_starts import brax_starts, restarts  # noqa: E402
from mjx_starts.experiments import summary

# The demo's PPO (configs/default.yaml) in Brax's terms: 30 envs x 64 steps per update (1,920), 30
# minibatches of one 64-step trajectory, 10 epochs, lr 1e-3, 2x64 tanh nets, Brax's tanh-normal head;
# entropy 0.02, the demo's until 2026-12-22 (the demo now has 0.05, tuned for our PPO: docs/baseline.md).
DEMO_PPO = dict(
  episode_length=50,
  num_envs=30,
  unroll_length=64,
  batch_size=1,
  num_minibatches=30,
  num_updates_per_batch=10,
  learning_rate=1e-3,
  entropy_cost=0.02,
  discounting=0.99,
  gae_lambda=0.95,
  normalize_observations=True,
  num_eval_envs=20,  # 40 % of them is whole: the evaluation env is wrapped too (its buffer is never used)
  deterministic_eval=True,
  network_factory=functools.partial(
    ppo_networks.make_ppo_networks,
    policy_hidden_layer_sizes=(64, 64),
    value_hidden_layer_sizes=(64, 64),
    activation=jax.nn.tanh,
  ),
)
# The Figure 3 PPO (configs/paper/fig3_thrower_ppo_episodic.yaml) at a CPU scale, on the clipped Thrower:
# 80 envs x 25 steps (2,000 per update), 40 minibatches of 50 steps (2 trajectories of 25), 10 epochs,
# lr 1e-3, entropy 0.02, 8 stochastic evaluation episodes (paper 5.1.2).
THROWER_PPO = dict(
  DEMO_PPO,
  episode_length=100,
  num_envs=80,
  unroll_length=25,
  batch_size=2,
  num_minibatches=40,
  num_eval_envs=8,
  deterministic_eval=False,
)
# Brax SAC, small nets (2x64); Brax takes `grad_updates_per_step` gradient steps per step of all envs:
# 16 envs and 8 updates of batch 256 is one gradient step per 2 env steps.
SAC = dict(
  num_envs=16,
  batch_size=256,
  grad_updates_per_step=8,
  min_replay_size=1000,
  max_replay_size=200_000,
  learning_rate=1e-3,
  discounting=0.98,
  reward_scaling=1.0,
  normalize_observations=True,
  num_eval_envs=16,
  deterministic_eval=True,
  network_factory=functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=(64, 64)),
)

# task -> (trainer, env, trainer settings, total steps, evaluations, the buffer arm's `starts:`)
TASKS = {
  "ppo_point_mass_far": (
    "ppo",
    "point_mass_far",
    DEMO_PPO,
    460_800,
    25,
    restarts.Config(buffer="flat", ratio=0.4, horizon=25, capacity=4096, store_every=4),
  ),
  # The dial's settings (docs/dial.md) at the dial's PPO budget and evaluation interval (403,200 steps, every
  # 9,600). PointMass: the buffer is the dial's flat one, uniform (Brax's PPO keeps no TD errors). FetchReach
  # (3 cm, 1.5 cm, 0.7 cm goals): learnability (docs/rules.md), which needs only the env's success.
  **{
    f"ppo_{setting}": (
      "ppo",
      setting,
      DEMO_PPO,
      403_200,
      43,
      restarts.Config(buffer=buffer, ratio=0.4, horizon=25, capacity=4096, store_every=4),
    )
    for setting, buffer in (
      *((f"point_mass_far_d{d}", "flat") for d in (22, 30, 40, 50)),
      *((f"fetch_reach_r{r}", "learnability") for r in ("030", "015", "007")),
    )
  },
  # The hard PointMazes (docs/baseline.md, the strongest-baseline table): the demo's PPO at the maze's episode
  # length, at the dial's maze budget and evaluation interval (every 19,200 steps: `benchmarks/dial.py`'s
  # point_maze base); the buffer the flat uniform one with its horizon half the episode, as dial.py's.
  **{
    f"ppo_point_maze_{maze}_hard": (
      "ppo",
      f"point_maze_{maze}_hard",
      dict(DEMO_PPO, episode_length=length),
      steps,
      steps // 19_200 + 1,
      restarts.Config(buffer="flat", ratio=0.4, horizon=length // 2, capacity=4096, store_every=4),
    )
    for maze, length, steps in (("umaze", 300, 384_000), ("medium", 600, 384_000))
  },
  "ppo_thrower": (
    "ppo",
    "thrower",
    THROWER_PPO,
    400_000,
    21,
    # 37.5 %, not the paper configs' 40 %: Brax wraps the evaluation env too, and 3 of its 8 envs is whole
    restarts.Config(buffer="episodic", ratio=0.375, num_main=50, num_sub=10, start_after=1000),
  ),
  "sac_fetch_reach": (
    "sac",
    "fetch_reach",
    dict(SAC, episode_length=50),
    80_000,
    17,
    restarts.Config(buffer="episodic", ratio=0.5, num_main=100, num_sub=10, start_after=10_000),
  ),
  "sac_point_mass_far": (
    "sac",
    "point_mass_far",
    dict(SAC, episode_length=50),
    80_000,
    17,
    restarts.Config(buffer="episodic", ratio=0.5, num_main=100, num_sub=10, start_after=1000),
  ),
  # The strongest-baseline table's SAC column (docs/baseline.md): the dial's settings at the dial's DDPG budget
  # (80,000 steps, an evaluation every 5,000), the hard PointMazes at their TD3 budget; the buffer arm the
  # flat uniform one of the PPO tasks above (Brax's SAC keeps no TD errors for the env either), at 37.5 %:
  # 6 of SAC's 16 envs (40 % is no whole number of them).
  **{
    f"sac_{setting}": (
      "sac",
      setting,
      dict(SAC, episode_length=length),
      80_000,
      17,
      restarts.Config(buffer="flat", ratio=0.375, horizon=length // 2, capacity=4096, store_every=4),
    )
    for setting, length in (
      ("point_mass_far_d22", 50),
      ("point_mass_far_d30", 50),
      ("point_mass_far_d40", 50),
      ("point_mass_far_d50", 50),
      ("point_maze_umaze_hard", 300),
      ("point_maze_medium_hard", 600),
      # the dial's FetchReach rows (docs/rules.md: run with `--starts buffer=learnability`, as the PPO tasks')
      ("fetch_reach_r030", 50),
      ("fetch_reach_r015", 50),
      ("fetch_reach_r007", 50),
    )
  },
}


def run(task: str, arm: str, seed: int, steps=None, evals=None, starts=None) -> dict:
  """One Brax training run of `task`'s `arm` ('baseline' or 'buffer'): its evaluation curve and wall-clock.

  Both arms train through `brax_starts.wrap_env_fn` with fresh original starts (the baseline at ratio
  0, no buffer), so the arms differ only by the buffer and both read success as our evaluation does
  (``success_at_end``). Brax's own ``AutoResetWrapper`` restarts each env at its first state and keeps
  the env's ``info``: on FetchReach one goal per env for the whole run, and on the Thrower a ball that
  stays ``landed``, so every later episode ends at once. `starts`: the buffer arm's `restarts.Config`
  (default: the task's).
  """
  trainer, env_name, kw, total, num_evals, cfg = TASKS[task]
  cfg = starts or cfg
  train = brax_ppo.train if trainer == "ppo" else brax_sac.train
  curve = []

  def progress(step, metrics):
    if "eval/episode_success_at_end" in metrics:
      share = float(metrics["eval/episode_success_at_end"])
      curve.append(
        {
          "steps": int(step),
          "eval_success": share,
          "eval_any_success": float(share > 0),  # the Thrower's rule: any of the evaluation episodes (paper 5.1.2)
          "eval_return": float(metrics["eval/episode_reward"]),
          "eval_buffered": float(metrics["eval/episode_starts_buffered_per_step"]),
        }
      )

  wrap = brax_starts.wrap_env_fn(cfg if arm == "buffer" else restarts.Config())
  t = time.time()
  train(
    envs.make(env_name),
    num_timesteps=steps or total,
    num_evals=evals or num_evals,
    wrap_env_fn=wrap,
    progress_fn=progress,
    seed=seed,
    **kw,
  )
  out = {"task": task, "arm": arm, "seed": seed, "wall_s": round(time.time() - t, 1), "curve": curve}
  return {**out, "starts": dataclasses.asdict(cfg)} if arm == "buffer" else out


def starts_config(task: str, overrides: list) -> restarts.Config:
  """The task's buffer `restarts.Config` with ``KEY=VALUE`` `overrides` (values read as YAML), checked."""
  import yaml

  fields = {}
  for item in overrides:
    key, sep, value = item.partition("=")
    if not sep:
      raise SystemExit(f"--starts: got {item!r}; allowed: KEY=VALUE, a field of restarts.Config")
    fields[key] = yaml.safe_load(value)
  try:
    return dataclasses.replace(TASKS[task][5], **fields)
  except (TypeError, ValueError) as e:
    raise SystemExit(f"--starts: {e}")


def table(task: str, runs: list) -> str:
  """The `mjx_starts.experiments.summary` table of `runs` of `task` (both arms)."""
  cfg = TASKS[task][5]
  rows = [dict(c, ratio=0.0 if r["arm"] == "baseline" else cfg.ratio, seed=r["seed"]) for r in runs for c in r["curve"]]
  metric = "eval_any_success" if "thrower" in task else "eval_success"
  buffer = next((r["starts"]["buffer"] for r in runs if "starts" in r), cfg.buffer)
  return summary.format_table(summary.arms(rows, metric=metric), buffer=buffer)


def main():
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--task", choices=sorted(TASKS))
  p.add_argument("--arms", nargs="+", default=["baseline", "buffer"], choices=["baseline", "buffer"])
  p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
  p.add_argument("--steps", type=int, help="override the task's total steps")
  p.add_argument("--evals", type=int, help="override the task's number of evaluations")
  p.add_argument("--out", help="write the runs and the table here (JSON)")
  p.add_argument(
    "--starts", nargs="+", default=[], metavar="KEY=VALUE",
    help="the buffer arm's starts: fields over the task's, e.g. buffer=learnability ratio_gate=success",
  )  # fmt: skip
  p.add_argument("--table", nargs="+", metavar="JSON", help="only print the table of runs written before (one task)")
  a = p.parse_args()
  if a.table:
    files = [json.load(open(f)) for f in a.table]
    print(table(files[0]["task"], [r for f in files for r in f["runs"]]))
    return
  if not a.task:
    p.error("--task is required (or --table)")
  runs, starts = [], starts_config(a.task, a.starts)
  for arm in a.arms:
    for seed in a.seeds:
      r = run(a.task, arm, seed, a.steps, a.evals, starts)
      runs.append(r)
      last = r["curve"][-1] if r["curve"] else {}
      print(f"{a.task} {arm} seed {seed}: {r['wall_s']} s, final {last}", flush=True)
      if a.out:
        json.dump({"task": a.task, "runs": runs}, open(a.out, "w"), indent=1)
  text = table(a.task, runs)
  print(text)
  if a.out:
    json.dump({"task": a.task, "runs": runs, "table": text}, open(a.out, "w"), indent=1)


if __name__ == "__main__":
  main()
